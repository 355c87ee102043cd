//! The retargeter: one skeleton (and optionally the hand classifier's view) in, one
//! Pepper pose out, always finite and inside the robot's limits.

use gesticulate_runtime::msg::{HandObservation, HandSource, Hands, Skeleton};
use gesticulate_runtime::pepper::{
    clamp_joint, ArmAngles, PepperJoint, Side, PEPPER_JOINTS, REST_POSE,
};
use gesticulate_runtime::skeleton::SkeletonJoint;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::config::{ArmMethod, HeadYawProxy, RetargetConfig};
use crate::filter::{soft_limit, JointFilter};
use crate::kinematics::{self, ArmDirections, BodyFrame};
use crate::mirror;

/// Maps skeletons onto Pepper's joints, frame after frame. Keeps the last good value of
/// every joint, so a joint the skeleton lost holds still instead of jumping.
#[derive(Debug, Clone)]
pub struct Retargeter {
    config: RetargetConfig,
    /// The last pose returned (clamped, finite); the rest pose before the first frame.
    last: [f32; PEPPER_JOINTS],
    /// Arm angles as last written, left arm's signs: what the kinematics hold on to in
    /// singular poses.
    arm_state: [ArmAngles; 2],
    rng: ChaCha8Rng,
    filters: [JointFilter; PEPPER_JOINTS],
    /// Finger opening of the left and right hand.
    hands_opening: [HandOpening; 2],
    last_time_s: Option<f64>,
}

/// One hand's random opening: a target held for an interval, eased into from the last.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct HandOpening {
    from: f32,
    to: f32,
    /// Time since the target was drawn (s), and how long it holds.
    elapsed_s: f64,
    interval_s: f64,
    started: bool,
}

impl HandOpening {
    /// The opening `dt` seconds after the last call; draws a new target when the
    /// interval is over (and on the first call, which starts at its target).
    fn step(
        &mut self,
        dt: f64,
        range: (f32, f32),
        cfg: &RetargetConfig,
        rng: &mut ChaCha8Rng,
    ) -> f32 {
        let (lo, hi) = range;
        let draw = |rng: &mut ChaCha8Rng| {
            let target = if hi > lo {
                rng.random_range(lo..=hi)
            } else {
                lo
            };
            let mean = (cfg.hand_opening_interval_s as f64).max(0.0);
            let interval = if mean.is_finite() {
                mean * rng.random_range(0.75..=1.25)
            } else {
                0.0
            };
            (target, interval)
        };
        if !self.started {
            let (target, interval) = draw(rng);
            *self = Self {
                from: target,
                to: target,
                elapsed_s: 0.0,
                interval_s: interval,
                started: true,
            };
            return target;
        }
        self.elapsed_s += dt;
        if self.elapsed_s >= self.interval_s {
            let now = self.value(cfg);
            let (target, interval) = draw(rng);
            self.from = now;
            self.to = target;
            self.elapsed_s = 0.0;
            self.interval_s = interval;
        }
        self.value(cfg).clamp(lo, hi)
    }

    fn value(&self, cfg: &RetargetConfig) -> f32 {
        let ease = (cfg.hand_opening_ease_s as f64).min(self.interval_s);
        let u = if ease > 0.0 && ease.is_finite() {
            (self.elapsed_s / ease).clamp(0.0, 1.0)
        } else {
            1.0
        };
        let smoothstep = u * u * (3.0 - 2.0 * u);
        (self.from as f64 + (self.to - self.from) as f64 * smoothstep) as f32
    }
}

impl Retargeter {
    pub fn new(config: RetargetConfig) -> Self {
        let mut last = REST_POSE;
        for j in PepperJoint::ALL {
            last[j.index()] = clamp_joint(j, last[j.index()]);
        }
        Self {
            config,
            last,
            arm_state: [
                ArmAngles::from_pose(&last, Side::Left),
                ArmAngles::from_pose(&last, Side::Right),
            ],
            rng: ChaCha8Rng::seed_from_u64(config.seed),
            filters: [JointFilter::new(); PEPPER_JOINTS],
            hands_opening: [HandOpening::default(); 2],
            last_time_s: None,
        }
    }

    pub fn config(&self) -> &RetargetConfig {
        &self.config
    }

    /// The last pose returned.
    pub fn last_pose(&self) -> [f32; PEPPER_JOINTS] {
        self.last
    }

    /// Retargets one frame. `hands` (index 0 the person's left) sets the wrist yaws;
    /// without it the wrist yaws hold. With `mirror` set, the person's mirror image is
    /// retargeted.
    pub fn retarget(&mut self, skeleton: &Skeleton, hands: Option<&Hands>) -> [f32; PEPPER_JOINTS] {
        let mirrored = self.config.mirror.then(|| {
            (
                mirror::mirrored_skeleton(skeleton),
                hands.map(mirror::mirrored_hands),
            )
        });
        let (skeleton, hands) = match &mirrored {
            Some((s, h)) => (s, h.as_ref()),
            None => (skeleton, hands),
        };
        let mut pose = self.last;
        let dt = if skeleton.tracked != 0 {
            self.frame_interval(skeleton)
        } else {
            0.0
        };
        let frame = (skeleton.tracked != 0)
            .then(|| BodyFrame::from_skeleton(skeleton))
            .flatten();
        if skeleton.tracked != 0 {
            for (i, side) in [Side::Left, Side::Right].into_iter().enumerate() {
                let observation = hands.map(|h| h.hands[i]).filter(|o| o.confidence > 0.0);
                self.arm(
                    skeleton,
                    frame.as_ref(),
                    side,
                    observation.as_ref(),
                    &mut pose,
                );
            }
            self.head(skeleton, frame.as_ref(), &mut pose);
            let range = self.hand_range();
            for (opening, j) in self
                .hands_opening
                .iter_mut()
                .zip([PepperJoint::LHand, PepperJoint::RHand])
            {
                pose[j.index()] = opening.step(dt, range, &self.config, &mut self.rng);
            }
        }
        if self.config.smoothing.enabled && skeleton.tracked != 0 {
            self.smooth(dt, &mut pose);
        }
        for j in PepperJoint::ALL {
            let v = pose[j.index()];
            pose[j.index()] = if v.is_finite() {
                clamp_joint(j, v)
            } else {
                self.last[j.index()]
            };
        }
        self.last = pose;
        pose
    }

    fn hand_range(&self) -> (f32, f32) {
        let limit = PepperJoint::LHand.limit();
        let fix = |v: f32| {
            if v.is_finite() {
                v.clamp(limit.lower, limit.upper)
            } else {
                limit.lower
            }
        };
        let (a, b) = (
            fix(self.config.hand_opening_min),
            fix(self.config.hand_opening_max),
        );
        (a.min(b), a.max(b))
    }

    /// One arm: the arm method's angles, then the wrist. A hand source's yaw says where
    /// the back of the person's hand faces relative to their forearm
    /// (`chain::person_forearm_link`); [`kinematics::robot_wrist_yaw`] turns that
    /// direction into the WristYaw of the forearm the robot really has, by its own chain,
    /// so the robot shows its palm where the person shows theirs whatever the method.
    /// Palm up is part of that direction (the classifier points it up), so ElbowYaw is
    /// not touched: the paper's "LEγ is modified when palms are up" is read as the wrist's
    /// work, since turning ElbowYaw with a hanging upper arm swings the forearm sideways
    /// and does not turn the palm up.
    fn arm(
        &mut self,
        skeleton: &Skeleton,
        frame: Option<&BodyFrame>,
        side: Side,
        hand: Option<&HandObservation>,
        pose: &mut [f32; PEPPER_JOINTS],
    ) {
        let slot = side as usize;
        let directions = frame.and_then(|f| ArmDirections::from_skeleton(skeleton, f, side));
        if let Some(d) = directions {
            let as_left = match side {
                Side::Left => d,
                Side::Right => d.mirrored(),
            };
            let previous = self.arm_state[slot];
            let angles = match self.config.arm_method {
                ArmMethod::Paper => kinematics::paper_left_arm(&as_left, &previous),
                ArmMethod::Geometric => kinematics::geometric_left_arm(&as_left, &previous),
            };
            if angles_finite(&angles) {
                self.arm_state[slot] = angles;
            }
            let person_yaw = hand.filter(|h| h.wrist_yaw.is_finite()).map(|h| {
                // The source gives that hand's own joint signs; the kinematics work as left.
                let yaw = h.wrist_yaw as f64;
                match side {
                    Side::Left => yaw,
                    Side::Right => -yaw,
                }
            });
            let state = &mut self.arm_state[slot];
            if let Some(yaw) =
                person_yaw.and_then(|y| kinematics::robot_wrist_yaw(&as_left, y, state))
            {
                state.wrist_yaw = yaw;
            }
        }
        self.arm_state[slot].write_to(pose, side);
    }

    fn head(
        &mut self,
        skeleton: &Skeleton,
        frame: Option<&BodyFrame>,
        pose: &mut [f32; PEPPER_JOINTS],
    ) {
        let human_yaw = match skeleton.head_orientation() {
            Some([yaw, _, _]) => yaw as f64,
            None => match self.config.head_yaw_proxy {
                HeadYawProxy::Zero => 0.0,
                HeadYawProxy::Shoulders => {
                    frame.and_then(BodyFrame::yaw_from_sensor).unwrap_or(0.0)
                }
            },
        };
        let neck_to_head = frame.and_then(|f| {
            let h = kinematics::joint(skeleton, SkeletonJoint::Head)?;
            let n = kinematics::joint(skeleton, SkeletonJoint::Neck)?;
            kinematics::normalize(&f.to_body(&(h - n)))
        });
        let c = &self.config;
        let head = kinematics::paper_head(
            human_yaw,
            neck_to_head,
            self.last[PepperJoint::HeadPitch.index()] as f64,
            c.head_yaw_gain as f64,
            c.head_pitch_yaw_gain as f64,
            c.head_pitch_offset as f64,
        );
        pose[PepperJoint::HeadYaw.index()] = head.yaw as f32;
        pose[PepperJoint::HeadPitch.index()] = head.pitch as f32;
    }

    /// Seconds since the previous tracked frame, by the skeleton's capture time (or its
    /// source time); the fallback rate's interval when neither tells.
    fn frame_interval(&mut self, skeleton: &Skeleton) -> f64 {
        let t = if skeleton.header.capture_ns != 0 {
            Some(skeleton.header.capture_ns as f64 * 1e-9)
        } else if skeleton.source_time.is_finite() {
            Some(skeleton.source_time as f64)
        } else {
            None
        };
        let fallback = 1.0 / (self.config.smoothing.fallback_rate_hz as f64).max(1e-3);
        let dt = match (t, self.last_time_s) {
            (Some(now), Some(before)) if now > before => now - before,
            _ => fallback,
        };
        self.last_time_s = t.or(self.last_time_s.map(|b| b + dt));
        dt
    }

    /// Soft limits, One Euro and the speed cap on every joint but the hands, whose eased
    /// opening is slow by construction (and filtering it would only shrink it).
    fn smooth(&mut self, dt: f64, pose: &mut [f32; PEPPER_JOINTS]) {
        let cfg = self.config.smoothing;
        let fraction = if cfg.max_speed_fraction.is_finite() {
            cfg.max_speed_fraction.max(0.0) as f64
        } else {
            0.0
        };
        for j in PepperJoint::ALL {
            if matches!(j, PepperJoint::LHand | PepperJoint::RHand) {
                continue;
            }
            let i = j.index();
            let limit = j.limit();
            let eased = soft_limit(
                pose[i] as f64,
                limit.lower as f64,
                limit.upper as f64,
                cfg.soft_limit_margin as f64,
            );
            let max_speed = fraction * limit.max_velocity as f64;
            pose[i] = self.filters[i].filter(eased, dt, max_speed, &cfg) as f32;
        }
    }
}

/// The newest observation of each hand from each source, and the choice among them: per
/// hand, the most preferred source ([`HandSource`]'s order: gloves, landmarks, the
/// sensor's hand joints) that saw it recently enough.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct HandSources {
    /// `[source][hand]`: the observation and its capture time (ns).
    newest: [[Option<(u64, HandObservation)>; 2]; 3],
}

impl HandSources {
    /// Keeps each hand of `hands` that carries information (confidence above 0).
    pub fn update(&mut self, hands: &Hands) {
        for (slot, h) in hands.hands.iter().enumerate() {
            if h.confidence > 0.0 {
                let source = HandSource::from_u8(h.source) as usize;
                self.newest[source][slot] = Some((hands.header.capture_ns, *h));
            }
        }
    }

    /// Per hand the preferred observation within `max_age_ns` of `capture_ns`; `None`
    /// when no source saw either hand.
    pub fn choose(&self, capture_ns: u64, max_age_ns: u64) -> Option<Hands> {
        let mut out = Hands::default();
        let mut any = false;
        for slot in 0..2 {
            let chosen = self.newest.iter().find_map(|by_hand| {
                by_hand[slot].filter(|(t, _)| t.abs_diff(capture_ns) <= max_age_ns)
            });
            if let Some((t, h)) = chosen {
                out.hands[slot] = h;
                out.header.capture_ns = out.header.capture_ns.max(t);
                any = true;
            }
        }
        any.then_some(out)
    }
}

/// Retargets a recording's frames (time s, skeleton) in order, offline: each frame gets
/// the newest `hands` row at or before its time; one retargeter throughout, so its state
/// (held values, filters, finger opening from `config.seed`) follows the recording as it
/// would live.
pub fn retarget_frames<'a>(
    frames: impl IntoIterator<Item = (f64, &'a Skeleton)>,
    hands: &[(f64, Hands)],
    config: RetargetConfig,
) -> Vec<(f64, [f32; PEPPER_JOINTS])> {
    let mut r = Retargeter::new(config);
    let mut next_hands = 0;
    let mut current: Option<&Hands> = None;
    frames
        .into_iter()
        .map(|(t, skeleton)| {
            while next_hands < hands.len() && hands[next_hands].0 <= t {
                current = Some(&hands[next_hands].1);
                next_hands += 1;
            }
            (t, r.retarget(skeleton, current))
        })
        .collect()
}

fn angles_finite(a: &ArmAngles) -> bool {
    [
        a.shoulder_pitch,
        a.shoulder_roll,
        a.elbow_yaw,
        a.elbow_roll,
        a.wrist_yaw,
    ]
    .iter()
    .all(|v| v.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;
    use gesticulate_runtime::skeleton::SkeletonJoint;

    /// A person standing still, seen at `t` seconds.
    fn still(t: f64) -> Skeleton {
        let mut s = Skeleton::untracked();
        s.tracked = 1;
        for (j, p) in [
            (SkeletonJoint::Head, [2.0, 0.0, 0.65]),
            (SkeletonJoint::Neck, [2.0, 0.0, 0.45]),
            (SkeletonJoint::Torso, [2.0, 0.0, 0.15]),
            (SkeletonJoint::LeftShoulder, [2.0, -0.18, 0.42]),
            (SkeletonJoint::LeftElbow, [2.0, -0.2, 0.15]),
            (SkeletonJoint::LeftHand, [1.8, -0.2, 0.1]),
            (SkeletonJoint::RightShoulder, [2.0, 0.18, 0.42]),
            (SkeletonJoint::RightElbow, [2.0, 0.2, 0.15]),
            (SkeletonJoint::RightHand, [1.8, 0.2, 0.1]),
        ] {
            s.set_joint(j, Some(p), 1.0);
        }
        s.header.capture_ns = (t * 1e9) as u64 + 1;
        s
    }

    #[test]
    fn the_hands_get_a_new_opening_about_once_a_second_eased() {
        let cfg = RetargetConfig::default();
        let mut r = Retargeter::new(cfg);
        let rate = 30.0;
        let openings: Vec<f32> = (0..(20.0 * rate) as usize)
            .map(|i| r.retarget(&still(i as f64 / rate), None)[PepperJoint::LHand.index()])
            .collect();
        assert!(openings
            .iter()
            .all(|v| (cfg.hand_opening_min..=cfg.hand_opening_max).contains(v)));
        // A new target starts an ease: count the frames where a still hand starts moving.
        let moving: Vec<bool> = openings.windows(2).map(|w| w[0] != w[1]).collect();
        let starts = moving.windows(2).filter(|w| !w[0] && w[1]).count() + usize::from(moving[0]);
        assert!((12..=28).contains(&starts), "{starts} targets in 20 s");
        // Eased: no frame-to-frame step larger than a smoothstep over 0.5 s of the whole
        // range allows (1.5 x range / 15 frames).
        let range = cfg.hand_opening_max - cfg.hand_opening_min;
        let worst = openings
            .windows(2)
            .map(|w| (w[1] - w[0]).abs())
            .fold(0.0, f32::max);
        assert!(worst <= 1.5 * range / 15.0 + 1e-4, "step {worst}");
        assert!(worst > 0.0);
        // The two hands do not change together.
        let mut r = Retargeter::new(cfg);
        let both: Vec<[f32; PEPPER_JOINTS]> = (0..90)
            .map(|i| r.retarget(&still(i as f64 / rate), None))
            .collect();
        assert!(both
            .iter()
            .any(|p| p[PepperJoint::LHand.index()] != p[PepperJoint::RHand.index()]));
    }

    fn seen(yaw: f32, source: HandSource) -> HandObservation {
        HandObservation {
            wrist_yaw: yaw,
            confidence: 1.0,
            source: source as u8,
            ..Default::default()
        }
    }

    #[test]
    fn gloves_win_then_landmarks_then_hand_joints_per_hand_while_fresh() {
        let mut sources = HandSources::default();
        assert_eq!(sources.choose(0, 100), None);
        let message = |t: u64, hands: [HandObservation; 2]| Hands {
            header: gesticulate_runtime::msg::Header {
                capture_ns: t,
                ..Default::default()
            },
            hands,
        };
        // The sensor's hand joints see both hands; the gloves only the left.
        sources.update(&message(
            1_000,
            [
                seen(0.3, HandSource::HandJoints),
                seen(-0.3, HandSource::HandJoints),
            ],
        ));
        sources.update(&message(
            1_010,
            [seen(0.9, HandSource::Gloves), HandObservation::default()],
        ));
        let chosen = sources.choose(1_020, 100).unwrap();
        assert_eq!(chosen.hands[0].wrist_yaw, 0.9);
        assert_eq!(chosen.hands[1].wrist_yaw, -0.3);
        // Landmarks outrank hand joints.
        sources.update(&message(
            1_030,
            [
                HandObservation::default(),
                seen(-0.7, HandSource::Landmarks),
            ],
        ));
        assert_eq!(sources.choose(1_040, 100).unwrap().hands[1].wrist_yaw, -0.7);
        // The gloves went stale: the next source takes over.
        sources.update(&message(
            1_500,
            [
                seen(0.2, HandSource::HandJoints),
                seen(-0.2, HandSource::HandJoints),
            ],
        ));
        let chosen = sources.choose(1_500, 100).unwrap();
        assert_eq!(chosen.hands[0].wrist_yaw, 0.2);
        assert_eq!(chosen.hands[1].wrist_yaw, -0.2);
        assert_eq!(sources.choose(5_000, 100), None);
    }
}
