//! The last step before any backend: every command inside Pepper's joint limits, every
//! step within a capped fraction of each joint's maximum velocity, never NaN, and no
//! command, nor the motion to it from the one before, bringing a part of the body into
//! another ([`crate::self_collision`]).
//!
//! Pure functions, so the guarantee is tested once (property tests below) and holds for
//! every backend: the planner may be wrong, the generator may emit anything, and the
//! robot still only receives safe commands.

use gesticulate_runtime::pepper::{clamp_pose, PepperJoint};
use gesticulate_runtime::PEPPER_JOINTS;

use crate::robot::Trajectory;
use crate::self_collision;

/// A pose of Pepper's 14 joints.
pub type JointPose = [f32; PEPPER_JOINTS];

/// Shortest time step the filter accepts between two commands, seconds (ALMotion's
/// cycle): a time that is not finite or does not increase is moved to the previous
/// time plus this.
pub const MIN_STEP_S: f32 = 0.02;

/// Latest time a command may have, seconds (a day): later ones are broken, and below it
/// f32 still resolves [`MIN_STEP_S`].
pub const MAX_TIME_S: f32 = 86_400.0;

/// A speed cap as used by the filter: a fraction of the motor maximum in [0, 1]; NaN is
/// 0 (no motion), the safe reading of a broken setting.
pub fn sanitize_speed_cap(speed_cap: f32) -> f32 {
    if speed_cap.is_nan() {
        0.0
    } else {
        speed_cap.clamp(0.0, 1.0)
    }
}

/// The largest change of `joint` allowed in `dt_s` seconds under `speed_cap`.
pub fn max_step(joint: PepperJoint, dt_s: f32, speed_cap: f32) -> f32 {
    let dt = if dt_s.is_finite() { dt_s.max(0.0) } else { 0.0 };
    joint.limit().max_velocity * sanitize_speed_cap(speed_cap) * dt
}

/// A pose made safe to start from: inside the position limits, NaN replaced by the rest
/// pose's value. Returns the pose and how many values changed.
pub fn safe_pose(pose: &JointPose) -> (JointPose, u32) {
    let mut p = *pose;
    let changed = clamp_pose(&mut p) as u32;
    (p, changed)
}

/// A command the filter lets through.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    pub command: JointPose,
    /// Values that differ from the target.
    pub changed: u32,
    /// The self-collision check changed the command (it stopped short or deflected).
    pub avoided_collision: bool,
}

/// One command after `prev` (which must itself be safe, e.g. from [`safe_pose`]):
/// `target` limited to the joint range, then to the capped velocity over `dt_s`, then to
/// the nearest motion from `prev` that brings no two parts of the body together
/// ([`self_collision::avoid`]). A NaN target value holds the previous value.
pub fn filter_step(prev: &JointPose, target: &JointPose, dt_s: f32, speed_cap: f32) -> Step {
    let mut limited = [0.0; PEPPER_JOINTS];
    for joint in PepperJoint::ALL {
        let i = joint.index();
        let l = joint.limit();
        let wanted = target[i];
        let in_range = if wanted.is_nan() {
            prev[i]
        } else {
            wanted.clamp(l.lower, l.upper)
        };
        let step = max_step(joint, dt_s, speed_cap);
        // prev and in_range are both inside [lower, upper], so the result is too; the
        // outer clamp only guards against rounding at the range's ends.
        limited[i] = in_range
            .clamp(prev[i] - step, prev[i] + step)
            .clamp(l.lower, l.upper);
    }
    let (command, avoided_collision) = self_collision::avoid(prev, &limited);
    let changed = command
        .iter()
        .zip(target)
        .filter(|(v, wanted)| v.to_bits() != wanted.to_bits())
        .count() as u32;
    Step {
        command,
        changed,
        avoided_collision,
    }
}

/// A trajectory after the filter.
#[derive(Debug, Clone, PartialEq)]
pub struct Filtered {
    pub trajectory: Trajectory,
    /// Values changed in each command (same length as the trajectory).
    pub clamped: Vec<u32>,
    /// Times that had to be moved (not finite, or not increasing).
    pub times_fixed: u32,
    /// Commands the self-collision check changed.
    pub avoided_collisions: u32,
}

impl Filtered {
    /// Joint values changed over the whole trajectory.
    pub fn clamped_total(&self) -> u64 {
        self.clamped.iter().map(|&c| c as u64).sum()
    }
}

/// Filters a whole trajectory that starts from `start` (the robot's pose when it
/// begins): times made strictly increasing and > 0, each command passed through
/// [`filter_step`] from the previous one. `start` is first made safe with [`safe_pose`].
pub fn filter_trajectory(start: &JointPose, trajectory: &Trajectory, speed_cap: f32) -> Filtered {
    filter_trajectory_holding(start, trajectory, &[], speed_cap)
}

/// [`filter_trajectory`], where the keyframes at `holds` (sorted indices) hold still: each
/// is the command before it again, whatever pose it names.
///
/// Why: a hold repeats the pose before it (a stroke's end held, so the hands stop on the
/// beat; a pause). Where the filter could not reach that pose (the self-collision check
/// turned the stroke aside, or the speed cap left it short), going on toward it during
/// the hold would keep the hands moving through the beat, and the stop would come a hold
/// late or not at all.
pub fn filter_trajectory_holding(
    start: &JointPose,
    trajectory: &Trajectory,
    holds: &[usize],
    speed_cap: f32,
) -> Filtered {
    let (mut prev, _) = safe_pose(start);
    let n = trajectory.poses.len();
    let mut out = Trajectory {
        times: Vec::with_capacity(n),
        poses: Vec::with_capacity(n),
    };
    let mut clamped = Vec::with_capacity(n);
    let mut times_fixed = 0;
    let mut avoided_collisions = 0;
    let mut prev_t = 0.0f32;
    for (k, target) in trajectory.poses.iter().enumerate() {
        let wanted_t = trajectory.times.get(k).copied().unwrap_or(f32::NAN);
        let t = if wanted_t.is_finite() && wanted_t > prev_t && wanted_t <= MAX_TIME_S {
            wanted_t
        } else {
            times_fixed += 1;
            prev_t + MIN_STEP_S
        };
        let target = if holds.binary_search(&k).is_ok() {
            &prev
        } else {
            target
        };
        let step = filter_step(&prev, target, t - prev_t, speed_cap);
        out.times.push(t);
        out.poses.push(step.command);
        clamped.push(step.changed);
        avoided_collisions += u32::from(step.avoided_collision);
        prev = step.command;
        prev_t = t;
    }
    Filtered {
        trajectory: out,
        clamped,
        times_fixed,
        avoided_collisions,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gesticulate_runtime::pepper::REST_POSE;
    use proptest::prelude::*;

    fn any_value() -> impl Strategy<Value = f32> {
        prop_oneof![
            8 => -4.0f32..4.0,
            1 => Just(f32::NAN),
            1 => Just(f32::INFINITY),
            1 => Just(f32::NEG_INFINITY),
            1 => any::<f32>(),
        ]
    }

    fn any_pose() -> impl Strategy<Value = JointPose> {
        proptest::array::uniform14(any_value())
    }

    fn any_time() -> impl Strategy<Value = f32> {
        prop_oneof![
            8 => 0.0f32..20.0,
            1 => Just(f32::NAN),
            1 => Just(-1.0f32),
            1 => any::<f32>(),
        ]
    }

    fn any_trajectory() -> impl Strategy<Value = Trajectory> {
        proptest::collection::vec((any_time(), any_pose()), 0..40).prop_map(|mut v| {
            // Mostly increasing times, with the odd broken one left in.
            v.sort_by(|a, b| a.0.total_cmp(&b.0));
            Trajectory {
                times: v.iter().map(|x| x.0).collect(),
                poses: v.iter().map(|x| x.1).collect(),
            }
        })
    }

    fn any_cap() -> impl Strategy<Value = f32> {
        prop_oneof![8 => 0.0f32..1.0, 1 => Just(f32::NAN), 1 => Just(5.0f32), 1 => Just(-1.0f32)]
    }

    fn assert_safe(start: &JointPose, f: &Filtered, cap: f32) {
        let (mut prev, _) = safe_pose(start);
        let mut prev_t = 0.0;
        for (t, pose) in f.trajectory.times.iter().zip(&f.trajectory.poses) {
            assert!(t.is_finite() && *t > prev_t, "time {t} after {prev_t}");
            for j in PepperJoint::ALL {
                let (v, l) = (pose[j.index()], j.limit());
                assert!(v.is_finite(), "{j:?} is {v}");
                assert!(v >= l.lower && v <= l.upper, "{j:?} = {v} outside limits");
                let allowed = max_step(j, t - prev_t, cap);
                let moved = (v - prev[j.index()]).abs();
                assert!(
                    moved <= allowed * (1.0 + 1e-4) + 1e-5,
                    "{j:?} moved {moved} > {allowed} in {} s",
                    t - prev_t
                );
            }
            prev = *pose;
            prev_t = *t;
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(400))]

        #[test]
        fn every_command_is_inside_limits_and_velocity(
            start in any_pose(), traj in any_trajectory(), cap in any_cap()
        ) {
            let f = filter_trajectory(&start, &traj, cap);
            prop_assert_eq!(f.trajectory.poses.len(), traj.poses.len());
            prop_assert_eq!(f.clamped.len(), traj.poses.len());
            assert_safe(&start, &f, cap);
        }

        #[test]
        fn the_count_is_the_values_changed(
            start in any_pose(), traj in any_trajectory(), cap in any_cap()
        ) {
            let f = filter_trajectory(&start, &traj, cap);
            for (k, (out, inp)) in f.trajectory.poses.iter().zip(&traj.poses).enumerate() {
                let changed = out.iter().zip(inp).filter(|(a, b)| a.to_bits() != b.to_bits()).count();
                prop_assert_eq!(f.clamped[k] as usize, changed);
            }
        }

        #[test]
        fn a_safe_trajectory_passes_unchanged_and_filtering_is_idempotent(
            start in any_pose(), traj in any_trajectory(), cap in 0.05f32..1.0
        ) {
            let once = filter_trajectory(&start, &traj, cap);
            let twice = filter_trajectory(&start, &once.trajectory, cap);
            prop_assert_eq!(twice.clamped_total(), 0);
            prop_assert_eq!(twice.times_fixed, 0);
            prop_assert_eq!(&twice.trajectory, &once.trajectory);
        }

        #[test]
        fn a_step_reaches_a_reachable_target(
            target in proptest::array::uniform14(-0.05f32..0.05), cap in 0.1f32..1.0
        ) {
            // Small offsets from rest, a second to get there: nothing is clamped.
            let mut t = REST_POSE;
            for (v, d) in t.iter_mut().zip(target) { *v += d; }
            let mut inside = t;
            clamp_pose(&mut inside);
            let step = filter_step(&REST_POSE, &inside, 1.0, cap);
            // Unless the way there comes too close to the body (the arms hang about 1 cm
            // from the chest and 2 cm from the hips): then the collision check changed it.
            prop_assert_eq!(
                step.avoided_collision,
                !self_collision::motion_is_safe(&REST_POSE, &inside)
            );
            if !step.avoided_collision {
                prop_assert_eq!(step.changed, 0);
                prop_assert_eq!(step.command, inside);
            }
        }
    }

    #[test]
    fn a_jump_is_limited_to_the_capped_velocity() {
        let mut target = REST_POSE;
        target[PepperJoint::LShoulderPitch.index()] = -1.5;
        let Step {
            command: out,
            changed,
            ..
        } = filter_step(&REST_POSE, &target, 0.1, 0.5);
        assert_eq!(changed, 1);
        let step = 7.33998 * 0.5 * 0.1;
        let v = out[PepperJoint::LShoulderPitch.index()];
        assert!((v - (1.56 - step)).abs() < 1e-5, "{v}");
    }

    #[test]
    fn nan_holds_and_out_of_range_is_clamped() {
        let mut target = REST_POSE;
        target[0] = f32::NAN;
        target[PepperJoint::LHand.index()] = 7.0;
        let Step {
            command: out,
            changed,
            ..
        } = filter_step(&REST_POSE, &target, 10.0, 1.0);
        assert_eq!(changed, 2);
        assert_eq!(out[0], REST_POSE[0]);
        assert_eq!(out[PepperJoint::LHand.index()], 0.98);
    }

    #[test]
    fn a_zero_or_nan_cap_never_moves() {
        let target = [0.3; PEPPER_JOINTS];
        for cap in [0.0, f32::NAN, -2.0] {
            let out = filter_step(&REST_POSE, &target, 1.0, cap).command;
            assert_eq!(out, REST_POSE);
        }
    }

    #[test]
    fn broken_times_are_repaired() {
        let traj = Trajectory {
            times: vec![0.0, 1.0, f32::NAN, 0.5],
            poses: vec![REST_POSE; 4],
        };
        let f = filter_trajectory(&REST_POSE, &traj, 0.5);
        assert_eq!(f.times_fixed, 3);
        assert_eq!(f.trajectory.times[1], 1.0);
        assert!(f.trajectory.times.windows(2).all(|w| w[1] > w[0]));
        assert_eq!(f.clamped_total(), 0);
    }

    // ---------------------------------------------------------------------------------
    // Self-collision, checked by an independent query over the commands and the motion
    // between them (`self_collision::independent`).

    use crate::self_collision::independent;

    /// A pose of the left arm (shoulder pitch, shoulder roll, elbow yaw, elbow roll) and
    /// the right arm as its mirror image when `both`, the rest elsewhere.
    fn arms(left: [f32; 4], both: bool) -> JointPose {
        use PepperJoint::*;
        let mut pose = REST_POSE;
        for (j, v) in [LShoulderPitch, LShoulderRoll, LElbowYaw, LElbowRoll]
            .into_iter()
            .zip(left)
        {
            pose[j.index()] = v;
            if both {
                pose[j.mirror().index()] = if j.mirror_flips_sign() { -v } else { v };
            }
        }
        pose
    }

    /// The left hand pressed into the belly (a person's hand on their stomach).
    fn hand_through_the_torso() -> JointPose {
        arms([0.9, 0.00873, -0.4, -1.56], false)
    }

    /// Both forearms bent across each other in front of the chest.
    fn crossed_forearms() -> JointPose {
        arms([0.7, 0.00873, 0.0, -1.56], true)
    }

    /// The left hand brought down onto the head: of arms raised and bent in over it, the
    /// one whose hand goes deepest into the head.
    fn hand_into_the_head() -> JointPose {
        use gesticulate_runtime::pepper::chain::Side;
        use gesticulate_runtime::pepper::collision::BodyPart;
        let head_gap = |p: &JointPose| {
            independent::gaps(p)
                .iter()
                .find(|(pair, _)| *pair == (BodyPart::Head, BodyPart::Hand(Side::Left)))
                .map_or(f32::INFINITY, |(_, g)| *g)
        };
        let mut best = REST_POSE;
        for pitch in [-1.6f32, -1.3, -1.0] {
            for roll in [0.00873f32, 0.15] {
                for yaw in [-1.6f32, -1.2, -0.8, 0.0, 0.8] {
                    let p = arms([pitch, roll, yaw, -1.56], false);
                    if head_gap(&p) < head_gap(&best) {
                        best = p;
                    }
                }
            }
        }
        best
    }

    /// A keyframe trajectory from rest to `target` in `seconds`, at 25 poses a second
    /// (the slicer's rate), then held for half a second.
    fn towards(target: &JointPose, seconds: f32) -> Trajectory {
        let n = (seconds * 25.0) as usize;
        let hold = 12;
        let times = (1..=n + hold).map(|k| k as f32 / 25.0).collect();
        let poses = (1..=n + hold)
            .map(|k| self_collision::lerp(&REST_POSE, target, (k as f32 / n as f32).min(1.0)))
            .collect();
        Trajectory { times, poses }
    }

    /// Asks for `target` as a trajectory and as streamed imitation: neither sends a
    /// command, or a motion between commands, that brings two parts together.
    fn never_sent(target: JointPose) {
        assert!(
            independent::overlaps(&target),
            "the test's pose must collide"
        );
        let f = filter_trajectory(&REST_POSE, &towards(&target, 1.5), 0.5);
        assert_eq!(
            independent::colliding_points(&REST_POSE, &f.trajectory.poses),
            0
        );
        assert!(f.avoided_collisions > 0);
        assert_ne!(f.trajectory.poses.last(), Some(&target));
        // Imitation: the target streamed at 30 Hz for two seconds.
        let mut prev = REST_POSE;
        let mut sent = Vec::new();
        for _ in 0..60 {
            let step = filter_step(&prev, &target, 1.0 / 30.0, 0.5);
            sent.push(step.command);
            prev = step.command;
        }
        assert_eq!(independent::colliding_points(&REST_POSE, &sent), 0);
        assert_ne!(prev, target);
        let (worst, at) = independent::worst(&REST_POSE, &sent);
        assert!(worst >= 0.0, "{worst} at {at:?}");
    }

    #[test]
    fn a_hand_through_the_torso_is_never_sent() {
        never_sent(hand_through_the_torso());
    }

    #[test]
    fn crossed_forearms_are_never_sent() {
        never_sent(crossed_forearms());
    }

    #[test]
    fn a_hand_into_the_head_is_never_sent() {
        never_sent(hand_into_the_head());
    }

    #[test]
    fn a_trajectory_through_the_body_is_stopped_or_deflected() {
        // The left forearm bent square and turned about the upper arm from pointing
        // forward to pointing back: both ends are clear, the way between sweeps it
        // through the hips.
        let from = arms([1.2, 0.2, -2.0, -1.3], false);
        let to = arms([1.2, 0.2, 2.0, -1.3], false);
        assert!(!independent::overlaps(&from) && !independent::overlaps(&to));
        assert!(independent::colliding_points(&from, &[to]) > 0);
        let start = filter_trajectory(&REST_POSE, &towards(&from, 2.0), 1.0);
        assert_eq!(start.avoided_collisions, 0);
        assert_eq!(start.trajectory.poses.last(), Some(&from));
        // One keyframe a second later: NAOqi would interpolate through the body.
        let f = filter_trajectory(
            &from,
            &Trajectory {
                times: vec![1.0, 2.0],
                poses: vec![to, to],
            },
            1.0,
        );
        assert!(f.avoided_collisions > 0);
        assert_eq!(independent::colliding_points(&from, &f.trajectory.poses), 0);
        assert_ne!(f.trajectory.poses[0], to);
    }

    #[test]
    fn a_robot_inside_its_body_may_get_out_but_not_deeper() {
        let inside = hand_through_the_torso();
        let deeper = arms([0.9, 0.00873, -0.2, -1.56], false);
        let out = REST_POSE;
        assert!(independent::overlaps(&inside));
        let into = filter_trajectory(&inside, &towards_from(&inside, &deeper), 1.0);
        assert!(into.avoided_collisions > 0);
        // The pairs that overlap at the start no deeper in all, at any command.
        let depth = |pose: &JointPose| -> f32 {
            let start = self_collision::gaps(&inside);
            let here = self_collision::gaps(pose);
            (0..self_collision::PAIRS)
                .filter(|&k| start[k] < 0.0)
                .map(|k| (-here[k]).max(0.0))
                .sum()
        };
        let before = depth(&inside);
        assert!(before > 0.0);
        for pose in &into.trajectory.poses {
            assert!(depth(pose) <= before, "{} > {before}", depth(pose));
        }
        let (worst, at) = independent::worst(&inside, &into.trajectory.poses);
        assert!(worst >= 0.0, "{worst} at {at:?}");
        // The way back to rest is open: it gets out.
        let away = filter_trajectory(&inside, &towards_from(&inside, &out), 1.0);
        let last = away.trajectory.poses.last().unwrap();
        assert!(depth(last) < before / 2.0, "{} of {before}", depth(last));
    }

    fn towards_from(from: &JointPose, to: &JointPose) -> Trajectory {
        let n = 40;
        Trajectory {
            times: (1..=n).map(|k| k as f32 / 25.0).collect(),
            poses: (1..=n)
                .map(|k| self_collision::lerp(from, to, k as f32 / n as f32))
                .collect(),
        }
    }

    #[test]
    fn a_forearm_swung_through_the_hips_goes_round_to_rest() {
        // From a run of the sink: the right elbow's yaw at -1.85 with the forearm bent;
        // turned straight to rest's 1.22 the hand passes through the hips.
        let start = [
            1.33, 0.17, 0.05, 0.83, 1.96, -0.23, -1.19, 0.85, 1.11, -0.08, -1.85, 0.78, -0.65, 0.52,
        ];
        assert!(!self_collision::motion_is_safe(&start, &REST_POSE));
        let rest = crate::slicing::rest_trajectory(&start, 0.15, 25.0);
        let f = filter_trajectory(&start, &rest, 0.15);
        assert_eq!(f.avoided_collisions, 0);
        assert_eq!(f.trajectory.poses.last(), Some(&REST_POSE));
    }

    #[test]
    fn rest_and_arms_raised_forward_pass_unchanged() {
        let forward = arms([0.0, 0.00873, 0.0, -0.00873], true);
        assert!(!independent::overlaps(&forward));
        let there = towards(&forward, 2.0);
        let mut both = there.clone();
        let back = towards_from(&forward, &REST_POSE);
        let last = *both.times.last().unwrap();
        both.times.extend(back.times.iter().map(|t| t + last));
        both.poses.extend(back.poses);
        let f = filter_trajectory(&REST_POSE, &both, 1.0);
        assert_eq!(f.avoided_collisions, 0);
        assert_eq!(f.clamped_total(), 0);
        assert_eq!(f.trajectory, both);
        let held = filter_step(&REST_POSE, &REST_POSE, 0.02, 0.5);
        assert_eq!((held.command, held.avoided_collision), (REST_POSE, false));
    }

    /// Poses anywhere inside the joint limits (what the generator may emit).
    fn pose_in_limits() -> impl Strategy<Value = JointPose> {
        proptest::array::uniform14(0.0f32..=1.0).prop_map(|u| {
            std::array::from_fn(|i| {
                let l = PepperJoint::ALL[i].limit();
                l.lower + (l.upper - l.lower) * u[i]
            })
        })
    }

    /// Trajectories between such poses, as the slicer makes them: 25 poses a second, each
    /// leg to the next pose a few tenths of a second to a second.
    fn generated_trajectory() -> impl Strategy<Value = Trajectory> {
        proptest::collection::vec((pose_in_limits(), 5usize..25), 1..5).prop_map(|legs| {
            let mut t = Trajectory {
                times: Vec::new(),
                poses: Vec::new(),
            };
            let mut from = REST_POSE;
            for (to, n) in legs {
                for k in 1..=n {
                    t.times.push((t.times.len() + 1) as f32 / 25.0);
                    t.poses
                        .push(self_collision::lerp(&from, &to, k as f32 / n as f32));
                }
                from = to;
            }
            t
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]

        #[test]
        fn no_command_collides_over_random_poses(
            start in any_pose(), traj in any_trajectory(), cap in any_cap()
        ) {
            // From any start (one inside the body may not get deeper), to anything.
            let f = filter_trajectory(&start, &traj, cap);
            let (from, _) = safe_pose(&start);
            let walk = independent::walk(&from, &f.trajectory.poses);
            prop_assert!(walk.worst >= 0.0, "{} at {:?}", walk.worst, walk.first);
            if !independent::overlaps(&from) {
                prop_assert_eq!(walk.colliding, 0);
            }
        }

        #[test]
        fn no_command_collides_over_generated_poses(
            traj in generated_trajectory(), cap in 0.1f32..1.0
        ) {
            let f = filter_trajectory(&REST_POSE, &traj, cap);
            prop_assert_eq!(independent::colliding_points(&REST_POSE, &f.trajectory.poses), 0);
            let twice = filter_trajectory(&REST_POSE, &f.trajectory, cap);
            prop_assert_eq!(twice.avoided_collisions, 0);
            prop_assert_eq!(&twice.trajectory, &f.trajectory);
        }

        #[test]
        fn the_move_to_rest_reaches_rest_from_anywhere_clear(start in pose_in_limits()) {
            // Straight, about one in ten of these passes through the body (an elbow's yaw
            // swinging the forearm through the hips): the filter stopped it short and the
            // robot stayed there. The move goes round, so the filter has nothing to do.
            prop_assume!(self_collision::clearance(&start) >= self_collision::MARGIN_M);
            let rest = crate::slicing::rest_trajectory(&start, 0.15, 25.0);
            let f = filter_trajectory(&start, &rest, 0.15);
            prop_assert_eq!(f.avoided_collisions, 0);
            prop_assert_eq!(f.clamped_total(), 0);
            prop_assert_eq!(f.trajectory.poses.last(), Some(&REST_POSE));
            prop_assert_eq!(independent::colliding_points(&start, &f.trajectory.poses), 0);
        }
    }
}
