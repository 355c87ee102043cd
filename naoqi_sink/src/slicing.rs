//! Time-slicing: units of movement, one after the other, become one trajectory that
//! starts from the robot's current pose, lasts as long as the speech (rounded up to whole
//! units) and ends in the rest pose.
//!
//! Two things smooth the junctions between units, both chosen here:
//! 1. **Choice among candidates**: the sink asks the generator for `candidates` units per
//!    slot and takes, slot by slot, the one whose first pose is closest to where the
//!    previous one ended. Distance is the time the slowest joint needs to cover its gap
//!    at full speed (so the 0..1 hand opening and the radians of the arms compare fairly).
//!    Generating is cheap (microseconds a unit), a bigger jump is not.
//! 2. **Blending what is left**: the remaining jump at a junction, beyond the step the
//!    neighbouring motion would make anyway, is removed by shifting the `blend_poses`
//!    poses on each side toward each other with a linear ramp (half each side).
//!
//! The first poses cross-fade from the current pose and the last ones into the rest pose
//! (smoothstep weights), over windows long enough for the speed cap, so the safety filter
//! after this rarely needs to act.

use gesticulate_runtime::pepper::{PepperJoint, REST_POSE};
use gesticulate_runtime::{Unit, PEPPER_JOINTS, UNIT_POSES};

use crate::robot::Trajectory;
use crate::safety::{sanitize_speed_cap, JointPose};
use crate::self_collision;

/// Settings of the time-slicer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SliceSettings {
    pub pose_rate_hz: f32,
    /// Poses on each side of a junction that share its blend, 0 ..= 2 (half a unit).
    pub blend_poses: usize,
    /// Fraction of each joint's max velocity the cross-fades are sized for.
    pub speed_cap: f32,
}

impl Default for SliceSettings {
    fn default() -> Self {
        Self {
            pose_rate_hz: crate::timing::DEFAULT_POSE_RATE_HZ,
            blend_poses: 2,
            speed_cap: 0.5,
        }
    }
}

/// Time the slowest joint needs to go from `a` to `b` at full speed, seconds.
pub fn jump_time(a: &JointPose, b: &JointPose) -> f32 {
    PepperJoint::ALL
        .iter()
        .map(|j| {
            let d = (b[j.index()] - a[j.index()]).abs() / j.limit().max_velocity;
            if d.is_nan() {
                f32::INFINITY
            } else {
                d
            }
        })
        .fold(0.0, f32::max)
}

/// Picks `needed` units from `candidates`, split into `needed` equal groups (slot `i`
/// takes from group `i`; the last group also gets any remainder): in each, the unit whose
/// first pose is nearest ([`jump_time`]) to the end of the previous pick (the `start`
/// pose for the first slot). With fewer candidates than slots, slots reuse them in order.
pub fn choose_units(candidates: &[Unit], needed: usize, start: &JointPose) -> Vec<Unit> {
    choose_units_by(candidates, needed, start, |played, unit| {
        jump_time(&played[1], &unit.poses[0])
    })
}

/// As [`choose_units`], taking in each group the unit of least `cost` after the last two
/// poses played (`[before last, last]`; the `start` pose twice for the first slot).
pub fn choose_units_by(
    candidates: &[Unit],
    needed: usize,
    start: &JointPose,
    cost: impl Fn(&[JointPose; 2], &Unit) -> f32,
) -> Vec<Unit> {
    if candidates.is_empty() || needed == 0 {
        return Vec::new();
    }
    if candidates.len() < needed {
        return (0..needed)
            .map(|i| candidates[i % candidates.len()])
            .collect();
    }
    let per_slot = candidates.len() / needed;
    let mut out = Vec::with_capacity(needed);
    let mut played = [*start, *start];
    for slot in 0..needed {
        let from = slot * per_slot;
        let to = if slot + 1 == needed {
            candidates.len()
        } else {
            from + per_slot
        };
        // Each candidate's cost once: it may check the unit against the body.
        let best = candidates[from..to]
            .iter()
            .map(|u| (cost(&played, u), u))
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map_or(candidates[from], |(_, u)| *u);
        played = [best.poses[UNIT_POSES - 2], best.poses[UNIT_POSES - 1]];
        out.push(best);
    }
    out
}

pub(crate) fn smoothstep(x: f32) -> f32 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

pub(crate) fn lerp_pose(a: &JointPose, b: &JointPose, w: f32) -> JointPose {
    let mut out = [0.0; PEPPER_JOINTS];
    for i in 0..PEPPER_JOINTS {
        out[i] = a[i] + (b[i] - a[i]) * w;
    }
    out
}

/// Poses a cross-fade between `a` and `b` needs so no joint exceeds the capped velocity:
/// smoothstep's peak speed is 1.5 times its mean, and the poses faded between move
/// too, so the window is sized at twice the mean. At least one unit.
pub(crate) fn fade_poses(a: &JointPose, b: &JointPose, settings: &SliceSettings) -> usize {
    let cap = sanitize_speed_cap(settings.speed_cap).max(0.01);
    let dt = 1.0 / settings.pose_rate_hz.max(1.0);
    let at_full_speed = jump_time(a, b);
    if !at_full_speed.is_finite() {
        return UNIT_POSES;
    }
    let needed = (2.0 * at_full_speed / cap / dt).ceil() as usize;
    needed.max(UNIT_POSES)
}

/// Replaces non-finite values by the previous pose's value (the start pose's for the
/// first), so blending never spreads a NaN to neighbours; the safety filter would catch
/// it, but as a hold, not as motion.
pub(crate) fn finite_poses(start: &JointPose, units: &[Unit]) -> Vec<JointPose> {
    let mut prev = *start;
    let mut out = Vec::with_capacity(units.len() * UNIT_POSES);
    for unit in units {
        for pose in &unit.poses {
            let mut p = *pose;
            for i in 0..PEPPER_JOINTS {
                if !p[i].is_finite() {
                    p[i] = prev[i];
                }
            }
            out.push(p);
            prev = p;
        }
    }
    out
}

/// Removes the excess jump at the junction before pose `j` (see the module doc).
pub(crate) fn blend_junction(poses: &mut [JointPose], j: usize, width: usize) {
    if width == 0 || j < 2 || j + 1 >= poses.len() {
        return;
    }
    for i in 0..PEPPER_JOINTS {
        let jump = poses[j][i] - poses[j - 1][i];
        let usual = ((poses[j - 1][i] - poses[j - 2][i]) + (poses[j + 1][i] - poses[j][i])) / 2.0;
        let excess = jump - usual;
        for m in 0..width {
            let w = excess / 2.0 * (width - m) as f32 / width as f32;
            if let Some(before) = j.checked_sub(1 + m) {
                poses[before][i] += w;
            }
            if let Some(after) = poses.get_mut(j + m) {
                after[i] -= w;
            }
        }
    }
}

/// A time-sliced utterance: the trajectory, and where in it the gestures give way to the
/// fade into rest.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Sliced {
    pub trajectory: Trajectory,
    /// Poses before the fade into rest: the sink extends the gestures from the last of
    /// them when the speech outlasts its estimate.
    pub gesture_poses: usize,
    /// Keyframes that hold still (sorted): the end of a stroke held, a pause. The filter
    /// keeps the robot where the keyframe before left it
    /// ([`crate::safety::filter_trajectory_holding`]).
    pub holds: Vec<usize>,
}

/// The trajectory of an utterance: `units` one after the other at the pose rate (pose
/// `k` at `(k + 1) / rate` s, so `4 * units.len()` poses lasting `units.len()` unit
/// durations), starting from `start` and ending exactly at [`REST_POSE`]. Pure; the result
/// still goes through [`crate::safety::filter_trajectory`].
pub fn time_slice(start: &JointPose, units: &[Unit], settings: &SliceSettings) -> Sliced {
    let mut poses = finite_poses(start, units);
    let n = poses.len();
    if n == 0 {
        return Sliced::default();
    }
    let width = settings.blend_poses.min(UNIT_POSES / 2);
    for j in (UNIT_POSES..n).step_by(UNIT_POSES) {
        blend_junction(&mut poses, j, width);
    }
    // Fade in from the current pose.
    let fade_in = fade_poses(start, &poses[0], settings).min(n);
    for (k, pose) in poses.iter_mut().enumerate().take(fade_in) {
        let w = smoothstep((k + 1) as f32 / fade_in as f32);
        *pose = lerp_pose(start, pose, w);
    }
    // Fade out into rest: the window starts where the motion still is.
    let fade_out = fade_poses(&poses[n.saturating_sub(UNIT_POSES)], &REST_POSE, settings).min(n);
    for (m, pose) in poses[n - fade_out..].iter_mut().enumerate() {
        let w = smoothstep((m + 1) as f32 / fade_out as f32);
        *pose = lerp_pose(pose, &REST_POSE, w);
    }
    poses[n - 1] = REST_POSE;
    let dt = 1.0 / settings.pose_rate_hz as f64;
    Sliced {
        trajectory: Trajectory {
            times: (1..=n).map(|k| (k as f64 * dt) as f32).collect(),
            poses,
        },
        gesture_poses: n - fade_out,
        holds: Vec::new(),
    }
}

/// A gentle move from `start` to [`REST_POSE`] at `speed_fraction` of each joint's max
/// velocity (smoothstep, so the peak is that fraction), at least half a second, sampled
/// at the pose rate. Used after an utterance, on a lost upstream and on exit. It goes the
/// way round the body ([`self_collision::route`]) where the straight way passes through
/// it: the robot must reach rest, not stop short of it on the safety filter.
pub fn rest_trajectory(start: &JointPose, speed_fraction: f32, pose_rate_hz: f32) -> Trajectory {
    let settings = SliceSettings {
        pose_rate_hz,
        blend_poses: 0,
        speed_cap: speed_fraction,
    };
    let rate = pose_rate_hz.max(1.0);
    let waypoints = self_collision::route(start, &REST_POSE);
    let legs: Vec<usize> = std::iter::once(start)
        .chain(&waypoints)
        .zip(&waypoints)
        .map(|(a, b)| fade_poses(a, b, &settings))
        .collect();
    // The half-second floor is for the whole move, stretched over its legs.
    let floor = (rate * 0.5).ceil() as usize;
    let total: usize = legs.iter().sum();
    let stretch = (floor as f32 / total.max(1) as f32).max(1.0);
    let mut t = Trajectory::default();
    let mut from = *start;
    for (to, steps) in waypoints.iter().zip(legs) {
        let steps = (steps as f32 * stretch).ceil() as usize;
        for k in 1..=steps {
            let w = smoothstep(k as f32 / steps as f32);
            t.times.push((t.times.len() + 1) as f32 / rate);
            // The leg's end exactly, not as rounded by the blend.
            t.poses.push(if k == steps {
                *to
            } else {
                lerp_pose(&from, to, w)
            });
        }
        from = *to;
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::safety::filter_trajectory;

    fn unit_at(offset: f32) -> Unit {
        let mut u = Unit::default();
        for (k, pose) in u.poses.iter_mut().enumerate() {
            *pose = REST_POSE;
            pose[PepperJoint::LShoulderPitch.index()] = 0.5 + offset + 0.05 * k as f32;
            pose[PepperJoint::RElbowRoll.index()] = 0.8 + offset;
        }
        u
    }

    #[test]
    fn ten_seconds_of_units_make_a_trajectory_of_that_length_ending_at_rest() {
        let units: Vec<Unit> = (0..38).map(|i| unit_at(0.02 * (i % 5) as f32)).collect();
        let t = time_slice(&REST_POSE, &units, &SliceSettings::default()).trajectory;
        assert_eq!(t.poses.len(), 38 * 4);
        assert_eq!(t.times.len(), t.poses.len());
        assert!((t.duration() - 38.0 * 4.0 / 15.0).abs() < 1e-4);
        assert!(t.duration() >= 10.0 && t.duration() < 10.0 + 4.0 / 15.0);
        assert_eq!(*t.poses.last().unwrap(), REST_POSE);
        assert!(t.times[0] > 0.0 && t.times.windows(2).all(|w| w[1] > w[0]));
        // Sized fades and blends: the filter has nothing to do.
        let f = filter_trajectory(&REST_POSE, &t, 0.5);
        assert_eq!(f.clamped_total(), 0, "{:?}", f.clamped);
    }

    #[test]
    fn the_gestures_end_where_the_fade_into_rest_begins() {
        let units = vec![unit_at(0.1); 8];
        let no_blend = SliceSettings {
            blend_poses: 0,
            ..Default::default()
        };
        let sliced = time_slice(&REST_POSE, &units, &no_blend);
        let n = sliced.trajectory.poses.len();
        let g = sliced.gesture_poses;
        assert!(
            g > 0 && g <= n - UNIT_POSES,
            "at least a unit fades: {g} of {n}"
        );
        // Before it the poses are the units' own; from it on they head for rest.
        assert_eq!(
            sliced.trajectory.poses[g - 1],
            units[0].poses[(g - 1) % UNIT_POSES]
        );
        assert_ne!(sliced.trajectory.poses[g], units[0].poses[g % UNIT_POSES]);
        assert_eq!(time_slice(&REST_POSE, &[], &no_blend).gesture_poses, 0);
    }

    #[test]
    fn trajectory_starts_near_the_current_pose() {
        let mut start = REST_POSE;
        start[PepperJoint::LShoulderPitch.index()] = 1.2;
        let units = vec![unit_at(0.0); 6];
        let no_blend = SliceSettings {
            blend_poses: 0,
            ..Default::default()
        };
        let t = time_slice(&start, &units, &no_blend).trajectory;
        let first = t.poses[0][PepperJoint::LShoulderPitch.index()];
        // One pose in, the arm has only just left the start.
        assert!((first - 1.2).abs() < 0.1, "{first}");
        // The middle is the units' motion (junction blends off here).
        let mid = t.poses[10][PepperJoint::LShoulderPitch.index()];
        assert!((mid - units[2].poses[2][PepperJoint::LShoulderPitch.index()]).abs() < 1e-5);
    }

    #[test]
    fn junction_blend_removes_the_jump() {
        let mut a = unit_at(0.0);
        let mut b = unit_at(0.6);
        for (k, p) in a.poses.iter_mut().enumerate() {
            p[PepperJoint::HeadYaw.index()] = 0.01 * k as f32;
        }
        for (k, p) in b.poses.iter_mut().enumerate() {
            p[PepperJoint::HeadYaw.index()] = 0.5 + 0.01 * k as f32;
        }
        let mut poses = finite_poses(&REST_POSE, &[a, b]);
        let jump_before = poses[4][0] - poses[3][0];
        blend_junction(&mut poses, 4, 2);
        let steps: Vec<f32> = poses.windows(2).map(|w| w[1][0] - w[0][0]).collect();
        assert!((jump_before - 0.47).abs() < 1e-5);
        // The junction's step is the usual 0.01; the excess is spread over 4 steps.
        assert!((steps[3] - 0.01).abs() < 1e-5, "{steps:?}");
        assert!(steps.iter().all(|s| s.abs() < 0.15), "{steps:?}");
    }

    #[test]
    fn candidates_are_chosen_for_the_smallest_jump() {
        // Slot 0 from {far, near}, slot 1 from {near-to-previous-end, far}.
        let far = unit_at(0.9);
        let near = unit_at(0.0);
        let near_end = near.poses[3];
        let mut follow = unit_at(0.0);
        follow.poses[0] = near_end;
        let chosen = choose_units(&[far, near, follow, far], 2, &near.poses[0]);
        assert_eq!(chosen, vec![near, follow]);
        // Not enough candidates: reuse in order.
        assert_eq!(choose_units(&[far], 3, &REST_POSE), vec![far; 3]);
        assert!(choose_units(&[], 3, &REST_POSE).is_empty());
    }

    #[test]
    fn nan_in_units_holds_the_previous_value() {
        let mut u = unit_at(0.0);
        u.poses[1][3] = f32::NAN;
        let t = time_slice(&REST_POSE, &[u, unit_at(0.0)], &SliceSettings::default()).trajectory;
        assert!(t.poses.iter().flatten().all(|v| v.is_finite()));
    }

    #[test]
    fn rest_trajectory_is_gentle_and_ends_at_rest() {
        let mut start = REST_POSE;
        start[PepperJoint::RShoulderPitch.index()] = -1.0;
        let t = rest_trajectory(&start, 0.1, 15.0);
        assert_eq!(*t.poses.last().unwrap(), REST_POSE);
        let f = filter_trajectory(&start, &t, 0.1);
        assert_eq!(f.clamped_total(), 0);
        // 2.56 rad at 0.73 rad/s peak: over 5 s.
        assert!(t.duration() > 5.0, "{}", t.duration());
        assert!(rest_trajectory(&REST_POSE, 0.1, 15.0).duration() >= 0.5);
    }
}
