//! The retargeter: one skeleton (and optionally the hand classifier's view) in, one
//! Pepper pose out, always finite and inside the robot's limits.

use gesticulate_runtime::msg::{HandObservation, Hands, Skeleton};
use gesticulate_runtime::pepper::{
    clamp_joint, ArmAngles, PepperJoint, Side, PEPPER_JOINTS, REST_POSE,
};
use gesticulate_runtime::skeleton::SkeletonJoint;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::config::{ArmMethod, HeadYawProxy, RetargetConfig};
use crate::filter::OneEuro;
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
    filters: [OneEuro; PEPPER_JOINTS],
    last_time_s: Option<f64>,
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
            filters: [OneEuro::new(); PEPPER_JOINTS],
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
            let (lo, hi) = self.hand_range();
            for j in [PepperJoint::LHand, PepperJoint::RHand] {
                pose[j.index()] = if hi > lo {
                    self.rng.random_range(lo..=hi)
                } else {
                    lo
                };
            }
        }
        if self.config.smoothing.enabled && skeleton.tracked != 0 {
            self.smooth(skeleton, &mut pose);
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

    fn smooth(&mut self, skeleton: &Skeleton, pose: &mut [f32; PEPPER_JOINTS]) {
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
        let cfg = self.config.smoothing;
        for j in PepperJoint::ALL {
            // Finger opening is random by design; filtering it would only shrink it.
            if matches!(j, PepperJoint::LHand | PepperJoint::RHand) {
                continue;
            }
            let i = j.index();
            pose[i] = self.filters[i].filter(pose[i] as f64, dt, &cfg) as f32;
        }
    }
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
