//! A synthetic talking person: a parametric motion, seeded, for tests and benchmarks.
//!
//! The person stands facing the sensor, forearms raised in front as people hold them when
//! they talk, and makes beat gestures (short down-and-up strokes of one or both hands, at
//! irregular intervals) and head nods. Bone lengths stay constant. The motion is a pure
//! function of (seed, time): the same seed gives the same person, frame for frame, in any
//! order of evaluation.

use std::f32::consts::PI;

use gesticulate_runtime::msg::Skeleton;
use gesticulate_runtime::skeleton::SkeletonJoint;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{Next, SkeletonSource, SourceFrame};

type V3 = [f32; 3];

fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn scale(a: V3, k: f32) -> V3 {
    [a[0] * k, a[1] * k, a[2] * k]
}

/// Upper arm, shoulder to elbow (m).
pub const UPPER_ARM: f32 = 0.28;
/// Forearm, elbow to palm centre (m).
pub const FOREARM: f32 = 0.30;
/// Length of one beat stroke (s).
const BEAT_S: f64 = 0.3;

/// One beat in a one-second window: when, how deep, which hands, with a nod or not.
#[derive(Debug, Clone, Copy)]
struct Beat {
    start_s: f64,
    depth: f32,
    left: bool,
    right: bool,
    nod: bool,
}

/// The seeded motion.
#[derive(Debug, Clone)]
pub struct SyntheticMotion {
    seed: u64,
    /// Distance from the sensor (m).
    pub distance: f32,
    /// Height of the sensor above the floor (m): the skeleton frame's origin is the
    /// sensor, so the floor is at `z = -sensor_height`.
    pub sensor_height: f32,
    phases: [f32; 4],
}

impl SyntheticMotion {
    pub fn new(seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let phases = std::array::from_fn(|_| rng.random_range(0.0..2.0 * PI));
        Self {
            seed,
            distance: 2.0,
            sensor_height: 1.0,
            phases,
        }
    }

    /// The beat of window `k` (seconds k .. k+1): each window has one, placed so its
    /// stroke ends inside the window.
    fn beat(&self, k: i64) -> Beat {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(k as u64);
        let start = rng.random_range(0.0..1.0 - BEAT_S);
        let depth = rng.random_range(0.25f32..0.6);
        let hands = rng.random_range(0..4u8);
        let nod = rng.random_bool(0.4);
        Beat {
            start_s: k as f64 + start,
            depth,
            left: hands != 2,
            right: hands != 1,
            nod,
        }
    }

    /// A smooth bump 0 -> 1 -> 0 over one stroke.
    fn stroke(beat: &Beat, t: f64) -> f32 {
        let dt = t - beat.start_s;
        if (0.0..BEAT_S).contains(&dt) {
            (PI * (dt / BEAT_S) as f32).sin().powi(2)
        } else {
            0.0
        }
    }

    /// The person at time `t` (s).
    pub fn skeleton_at(&self, t: f64) -> Skeleton {
        let tf = t as f32;
        let beat = self.beat(t.floor() as i64);
        let stroke = Self::stroke(&beat, t);
        let [p0, p1, p2, p3] = self.phases;

        // Person's axes in the skeleton frame: they face the sensor.
        let forward: V3 = [-1.0, 0.0, 0.0];
        let up: V3 = [0.0, 0.0, 1.0];
        let down: V3 = [0.0, 0.0, -1.0];
        // Weight shifts sway the body sideways a little.
        let sway = 0.02 * (2.0 * PI * 0.15 * tf + p0).sin();
        let base: V3 = [self.distance, sway, -self.sensor_height];

        let torso = add(base, [0.0, 0.0, 1.15]);
        let neck = add(base, [0.0, 0.0, 1.45]);
        let pitch =
            if beat.nod { 0.25 * stroke } else { 0.0 } + 0.05 * (2.0 * PI * 0.23 * tf + p1).sin();
        let yaw = 0.3 * (2.0 * PI * 0.07 * tf + p2).sin();
        let head = add(
            neck,
            add(
                scale(forward, 0.2 * pitch.sin()),
                scale(up, 0.2 * pitch.cos()),
            ),
        );

        let mut s = Skeleton::untracked();
        s.tracked = 1;
        let mut set = |j: SkeletonJoint, p: V3| s.set_joint(j, Some(p), 1.0);
        set(SkeletonJoint::Torso, torso);
        set(SkeletonJoint::Neck, neck);
        set(SkeletonJoint::Head, head);

        // side: -1 for the person's left (negative y), +1 for their right.
        for (side, shoulder_j, elbow_j, hand_j, hip_j, knee_j, foot_j, beating, phase) in [
            (
                -1.0f32,
                SkeletonJoint::LeftShoulder,
                SkeletonJoint::LeftElbow,
                SkeletonJoint::LeftHand,
                SkeletonJoint::LeftHip,
                SkeletonJoint::LeftKnee,
                SkeletonJoint::LeftFoot,
                beat.left,
                p3,
            ),
            (
                1.0,
                SkeletonJoint::RightShoulder,
                SkeletonJoint::RightElbow,
                SkeletonJoint::RightHand,
                SkeletonJoint::RightHip,
                SkeletonJoint::RightKnee,
                SkeletonJoint::RightFoot,
                beat.right,
                p3 + 1.7,
            ),
        ] {
            let out: V3 = [0.0, side, 0.0];
            let shoulder = add(neck, [0.0, 0.18 * side, -0.03]);
            let hit = if beating { beat.depth * stroke } else { 0.0 };
            // Shoulder pitch forward from hanging, abduction outward, elbow flexion.
            let drift = (2.0 * PI * 0.2 * tf + phase).sin();
            let arm_pitch = 0.3 + 0.08 * drift + 0.1 * hit;
            let abduction = 0.15 + 0.05 * (2.0 * PI * 0.11 * tf + phase).sin();
            let flexion = 1.25 + 0.2 * drift - hit;
            let dir = |angle: f32| {
                let sagittal = add(scale(down, angle.cos()), scale(forward, angle.sin()));
                add(
                    scale(sagittal, abduction.cos()),
                    scale(out, abduction.sin()),
                )
            };
            let elbow = add(shoulder, scale(dir(arm_pitch), UPPER_ARM));
            let hand = add(elbow, scale(dir(arm_pitch + flexion), FOREARM));
            let hip = add(base, [0.0, 0.1 * side, 0.95]);
            let knee = add(base, [-0.02, 0.1 * side, 0.5]);
            let foot = add(base, [0.0, 0.11 * side, 0.08]);
            for (j, p) in [
                (shoulder_j, shoulder),
                (elbow_j, elbow),
                (hand_j, hand),
                (hip_j, hip),
                (knee_j, knee),
                (foot_j, foot),
            ] {
                s.set_joint(j, Some(p), 1.0);
            }
        }
        s.head_orientation = [yaw, pitch, 0.0];
        s.source_time = tf;
        s
    }
}

/// The synthetic motion as a source, at a fixed rate, optionally for a number of frames.
pub struct SyntheticSource {
    motion: SyntheticMotion,
    rate_hz: f64,
    frames: Option<u64>,
    n: u64,
}

impl SyntheticSource {
    pub fn new(seed: u64, rate_hz: f64, frames: Option<u64>) -> Self {
        Self {
            motion: SyntheticMotion::new(seed),
            rate_hz: rate_hz.max(1e-3),
            frames,
            n: 0,
        }
    }
}

impl SkeletonSource for SyntheticSource {
    fn next_frame(&mut self) -> anyhow::Result<Next> {
        if self.frames.is_some_and(|max| self.n >= max) {
            return Ok(Next::End);
        }
        let t = self.n as f64 / self.rate_hz;
        self.n += 1;
        Ok(Next::Frame(SourceFrame {
            skeleton: self.motion.skeleton_at(t),
            due_s: Some(t),
            hands: None,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dist(a: V3, b: V3) -> f32 {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    }

    fn j(s: &Skeleton, j: SkeletonJoint) -> V3 {
        s.joint(j).unwrap()
    }

    #[test]
    fn same_seed_same_motion_other_seed_other_motion() {
        let a = SyntheticMotion::new(7);
        let b = SyntheticMotion::new(7);
        let c = SyntheticMotion::new(8);
        assert_eq!(a.skeleton_at(3.21).position, b.skeleton_at(3.21).position);
        let differs = (0..60).any(|i| {
            let t = i as f64 / 30.0;
            a.skeleton_at(t).position != c.skeleton_at(t).position
        });
        assert!(differs);
    }

    #[test]
    fn body_is_plausible_and_bones_keep_their_length() {
        use SkeletonJoint::*;
        let m = SyntheticMotion::new(1);
        for i in 0..300 {
            let s = m.skeleton_at(i as f64 / 30.0);
            assert!(SkeletonJoint::ALL.iter().all(|&x| s.joint(x).is_some()));
            assert!(j(&s, Head)[2] > j(&s, Neck)[2] && j(&s, Neck)[2] > j(&s, Torso)[2]);
            assert!(j(&s, LeftShoulder)[1] < 0.0 && j(&s, RightShoulder)[1] > 0.0);
            assert!(j(&s, LeftFoot)[2] < j(&s, LeftKnee)[2]);
            for (a, b, len) in [
                (LeftShoulder, LeftElbow, UPPER_ARM),
                (LeftElbow, LeftHand, FOREARM),
                (RightShoulder, RightElbow, UPPER_ARM),
                (RightElbow, RightHand, FOREARM),
            ] {
                assert!((dist(j(&s, a), j(&s, b)) - len).abs() < 1e-4);
            }
            // Hands in front of the body (towards the sensor), between hip and head, and
            // in a 60° camera's view like the rest of the upper body.
            let k = gesticulate_runtime::msg::Intrinsics::from_fov(640, 480, 60f32.to_radians());
            for h in [LeftHand, RightHand] {
                assert!(j(&s, h)[0] < j(&s, Torso)[0]);
                assert!(j(&s, h)[2] > j(&s, LeftHip)[2] - 0.15 && j(&s, h)[2] < j(&s, Head)[2]);
            }
            for x in [
                Head,
                Neck,
                Torso,
                LeftShoulder,
                RightShoulder,
                LeftHand,
                RightHand,
                LeftHip,
            ] {
                let [u, v] = k.project(j(&s, x)).unwrap();
                assert!(
                    (0.0..640.0).contains(&u) && (0.0..480.0).contains(&v),
                    "{x:?} at {u},{v}"
                );
            }
        }
    }

    #[test]
    fn hands_beat_and_head_nods() {
        use SkeletonJoint::*;
        let m = SyntheticMotion::new(3);
        let hand_z: Vec<f32> = (0..300)
            .map(|i| j(&m.skeleton_at(i as f64 / 30.0), RightHand)[2])
            .collect();
        // A beat: the hand drops several centimetres and comes back within a stroke.
        let drops = hand_z
            .windows(9)
            .filter(|w| w[0] - w[4] > 0.03 && w[8] - w[4] > 0.03)
            .count();
        assert!(drops >= 3, "{drops} beats in 10 s");
        let pitches: Vec<f32> = (0..300)
            .map(|i| m.skeleton_at(i as f64 / 30.0).head_orientation[1])
            .collect();
        assert!(pitches.iter().any(|&p| p > 0.15), "no nod");
    }

    #[test]
    fn source_runs_at_its_rate_for_its_frames() {
        let mut s = SyntheticSource::new(1, 30.0, Some(3));
        let mut due = vec![];
        while let Next::Frame(f) = s.next_frame().unwrap() {
            due.push(f.due_s.unwrap());
        }
        assert_eq!(due, [0.0, 1.0 / 30.0, 2.0 / 30.0]);
    }
}
