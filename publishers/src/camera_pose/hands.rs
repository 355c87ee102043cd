//! Hands without gloves: wrist yaw and palm-up from the wrist, index and pinky landmarks.
//!
//! The glove classifier reads how much palm or back faces the camera; here the palm's
//! normal is measured directly and turned into the robot's wrist yaw by Pepper's own
//! chain (`gesticulate_runtime::pepper::chain`): the forearm link is built from the
//! landmarks as the chain defines it ([`person_forearm_link`]: x along the forearm, z
//! the elbow's bending axis, leaning on the shoulders' line for a nearly straight arm),
//! and the chain's [`wrist_yaw_towards`] gives the WristYaw that turns the back of the
//! hand (the wrist frame's z) to where the landmarks say it faces.
//!
//! The right arm is mirrored into a left one, measured with the same function, and its
//! yaw mirrored back into RWristYaw's signs, so each observation carries the robot's own
//! joint value, as the glove classifier's do. Index 0 is the person's left.

use gesticulate_runtime::msg::{DominantColour, HandObservation, HandSource, Hands};
use gesticulate_runtime::pepper::chain::{self, person_forearm_link, wrist_yaw_towards};
use gesticulate_runtime::pepper::{clamp_joint, PepperJoint, Side};
use nalgebra::Vector3;

use super::landmarks::{index, passes, reject, unit, PoseLandmarks};

/// The palm is up when its normal's vertical part is at least this (about 50 degrees
/// from straight up).
const PALM_UP_MIN_Z: f32 = 0.64;

/// One arm's landmarks (world, skeleton-frame axes), as a left arm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmLandmarks {
    pub shoulder: Vector3<f32>,
    /// The other shoulder: the shoulders' line gives "outward".
    pub other_shoulder: Vector3<f32>,
    pub elbow: Vector3<f32>,
    pub wrist: Vector3<f32>,
    pub index: Vector3<f32>,
    pub pinky: Vector3<f32>,
}

impl ArmLandmarks {
    /// The same arm seen in a mirror (y negated): a right arm becomes a left one.
    pub fn mirrored(&self) -> Self {
        let m = |p: Vector3<f32>| chain::mirror_y(&p);
        Self {
            shoulder: m(self.shoulder),
            other_shoulder: m(self.other_shoulder),
            elbow: m(self.elbow),
            wrist: m(self.wrist),
            index: m(self.index),
            pinky: m(self.pinky),
        }
    }
}

/// What a left hand's landmarks say.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PalmReading {
    /// LWristYaw for this hand (rad, not clamped).
    pub wrist_yaw: f32,
    /// The palm's unit normal (out of the palm), skeleton-frame axes.
    pub palm_normal: Vector3<f32>,
}

/// The wrist yaw of a left arm (or a mirrored right one); `None` when the landmarks
/// are degenerate (coincident points, the hand edge-on along the forearm).
pub fn left_palm(arm: &ArmLandmarks) -> Option<PalmReading> {
    let forearm = unit(&(arm.wrist - arm.elbow))?;
    // A left hand's back faces (index - wrist) x (pinky - wrist).
    let back = unit(&(arm.index - arm.wrist).cross(&(arm.pinky - arm.wrist)))?;
    let back_across = unit(&reject(&back, &forearm))?;
    // The forearm link as the chain has it, and the chain's wrist joint turned back.
    let forearm_link = person_forearm_link(
        &(arm.elbow - arm.shoulder).cast(),
        &forearm.cast(),
        &(arm.shoulder - arm.other_shoulder).cast(),
        &Vector3::z(),
    )?;
    let wrist_yaw = wrist_yaw_towards(&forearm_link, &back_across.cast())? as f32;
    Some(PalmReading {
        wrist_yaw,
        palm_normal: -back,
    })
}

/// Both hands of a frame, as the glove classifier reports them: wrist yaw (the robot's
/// value for that hand, within its limits), palm up, which side faces the camera, and a
/// confidence that is the least visibility of the landmarks used. A hand whose
/// landmarks are not visible enough, or no person, gives confidence 0.
pub fn hands_from_landmarks(
    lm: &PoseLandmarks,
    visibility_threshold: f32,
    presence_threshold: f32,
) -> Hands {
    use index::*;
    let mut out = Hands::default();
    if !passes(lm.presence, presence_threshold) {
        return out;
    }
    let sides = [
        (
            LEFT_SHOULDER,
            RIGHT_SHOULDER,
            LEFT_ELBOW,
            LEFT_WRIST,
            LEFT_INDEX,
            LEFT_PINKY,
            PepperJoint::LWristYaw,
        ),
        (
            RIGHT_SHOULDER,
            LEFT_SHOULDER,
            RIGHT_ELBOW,
            RIGHT_WRIST,
            RIGHT_INDEX,
            RIGHT_PINKY,
            PepperJoint::RWristYaw,
        ),
    ];
    for (slot, (s, o, e, w, i, p, joint)) in sides.into_iter().enumerate() {
        let confidence = [s, o, e, w, i, p]
            .iter()
            .map(|&k| lm.body[k].visibility)
            .fold(f32::INFINITY, f32::min);
        if !passes(confidence, visibility_threshold) {
            continue;
        }
        let at = |k: usize| Vector3::from(lm.body[k].world);
        let arm = ArmLandmarks {
            shoulder: at(s),
            other_shoulder: at(o),
            elbow: at(e),
            wrist: at(w),
            index: at(i),
            pinky: at(p),
        };
        let side = if joint == PepperJoint::RWristYaw {
            Side::Right
        } else {
            Side::Left
        };
        if let Some(h) = hand_observation(&arm, side, confidence, HandSource::Landmarks) {
            out.hands[slot] = h;
        }
    }
    out
}

/// One hand's observation, as the glove classifier reports it, from that arm's points
/// (skeleton-frame axes, the person's own side; a right arm is mirrored here): the
/// robot's wrist yaw for that hand (within its limits), palm up, which side faces the
/// camera, `confidence` (capped at 1) and `source`. `None` when the points are
/// degenerate.
pub fn hand_observation(
    arm: &ArmLandmarks,
    side: Side,
    confidence: f32,
    source: HandSource,
) -> Option<HandObservation> {
    let (reading, joint) = match side {
        Side::Left => (left_palm(arm)?, PepperJoint::LWristYaw),
        Side::Right => (left_palm(&arm.mirrored())?, PepperJoint::RWristYaw),
    };
    // Mirroring keeps x and z, so the normal's facing and height read the same.
    let normal = reading.palm_normal;
    let palm_up = normal.z >= PALM_UP_MIN_Z;
    // The camera is towards -x from the person.
    let facing = if palm_up || normal.x < 0.0 {
        DominantColour::Palm
    } else {
        DominantColour::Back
    };
    let yaw = match side {
        Side::Left => reading.wrist_yaw,
        Side::Right => -reading.wrist_yaw,
    };
    Some(HandObservation {
        wrist_yaw: clamp_joint(joint, yaw),
        confidence: confidence.min(1.0),
        dominant: facing as u8,
        palm_up: u8::from(palm_up),
        source: source as u8,
        ..HandObservation::default()
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f32::consts::FRAC_PI_2;

    /// A left arm hanging, the forearm bent forward (towards the camera, -x), the hand
    /// turned by `yaw` about the forearm from "palm towards the body".
    fn left_arm(yaw: f32) -> ArmLandmarks {
        let shoulder = Vector3::new(0.0, -0.18, 0.45);
        let elbow = Vector3::new(0.0, -0.18, 0.17);
        // Forearm 60 degrees forward from hanging.
        let (s60, c60) = 60f32.to_radians().sin_cos();
        let forearm = Vector3::new(-s60, 0.0, -c60);
        let wrist = elbow + forearm * 0.25;
        // At yaw 0 the back of the left hand faces outward (-y, the person's left), so
        // the palm faces the body; the index lies on the camera side... the thumb side.
        let back0 = -Vector3::y();
        let side0 = forearm.cross(&back0);
        let (sy, cy) = yaw.sin_cos();
        // Turn about the forearm by yaw (right-hand rule).
        let back = back0 * cy + side0 * sy;
        let side = side0 * cy - back0 * sy;
        let along = |d: f32, across: f32| wrist + forearm * d + side * across;
        // Index and pinky on either side of the hand's axis; (index - wrist) x
        // (pinky - wrist) must point out of the back.
        let mut arm = ArmLandmarks {
            shoulder,
            other_shoulder: Vector3::new(0.0, 0.18, 0.45),
            elbow,
            wrist,
            index: along(0.08, 0.03),
            pinky: along(0.07, -0.03),
        };
        if (arm.index - wrist).cross(&(arm.pinky - wrist)).dot(&back) < 0.0 {
            std::mem::swap(&mut arm.index, &mut arm.pinky);
        }
        arm
    }

    #[test]
    fn the_palm_turned_about_the_forearm_gives_that_wrist_yaw() {
        for yaw in [-1.2f32, -0.5, 0.0, 0.3, 1.0, 1.6] {
            let r = left_palm(&left_arm(yaw)).unwrap();
            assert!((r.wrist_yaw - yaw).abs() < 1e-3, "{yaw}: {}", r.wrist_yaw);
        }
    }

    #[test]
    fn the_bending_axis_is_the_outward_side_for_a_forward_forearm() {
        // At yaw 0 the back of the hand faces outward: the person's left, -y.
        let r = left_palm(&left_arm(0.0)).unwrap();
        assert!(r.palm_normal.y > 0.99, "{:?}", r.palm_normal);
    }

    #[test]
    fn a_straight_arm_still_reads_and_agrees_in_sign() {
        let mut arm = left_arm(0.6);
        // Straighten: the elbow on the shoulder-wrist line.
        arm.elbow = (arm.shoulder + arm.wrist) / 2.0;
        let r = left_palm(&arm).unwrap();
        assert!(r.wrist_yaw > 0.0 && r.wrist_yaw < 1.2, "{}", r.wrist_yaw);
    }

    #[test]
    fn a_mirrored_right_arm_gives_the_mirrored_joint_value() {
        use crate::camera_pose::landmarks::{Landmark, BODY_LANDMARKS};
        let left = left_arm(0.7);
        let right = left.mirrored();
        let mut body = [Landmark {
            visibility: 0.9,
            presence: 0.9,
            ..Landmark::default()
        }; BODY_LANDMARKS];
        let mut put = |i: usize, p: Vector3<f32>| body[i].world = p.into();
        put(index::LEFT_SHOULDER, left.shoulder);
        put(index::LEFT_ELBOW, left.elbow);
        put(index::LEFT_WRIST, left.wrist);
        put(index::LEFT_INDEX, left.index);
        put(index::LEFT_PINKY, left.pinky);
        put(index::RIGHT_SHOULDER, right.shoulder);
        put(index::RIGHT_ELBOW, right.elbow);
        put(index::RIGHT_WRIST, right.wrist);
        put(index::RIGHT_INDEX, right.index);
        put(index::RIGHT_PINKY, right.pinky);
        let lm = PoseLandmarks {
            body,
            presence: 0.9,
            hips_centre: [0.0; 2],
            above_head: [0.0; 2],
        };
        let h = hands_from_landmarks(&lm, 0.5, 0.5);
        assert!((h.hands[0].wrist_yaw - 0.7).abs() < 1e-3);
        assert!((h.hands[1].wrist_yaw + 0.7).abs() < 1e-3);
        assert!((h.hands[0].confidence - 0.9).abs() < 1e-6);
        assert_eq!(h.hands[0].source, HandSource::Landmarks as u8);
        assert_eq!(h.hands[0].dominant, h.hands[1].dominant);
        // Hidden landmarks: no information for that hand.
        let mut hidden = lm.clone();
        hidden.body[index::RIGHT_PINKY].visibility = 0.2;
        let h = hands_from_landmarks(&hidden, 0.5, 0.5);
        assert_eq!(h.hands[1].confidence, 0.0);
        assert!(h.hands[0].confidence > 0.0);
        let mut gone = lm;
        gone.presence = 0.1;
        assert_eq!(hands_from_landmarks(&gone, 0.5, 0.5), Hands::default());
    }

    #[test]
    fn a_palm_turned_up_reads_palm_up_and_yaw_is_clamped() {
        // Forearm forward and level, palm up: back of the hand faces down.
        let arm = ArmLandmarks {
            shoulder: Vector3::new(0.0, -0.18, 0.45),
            other_shoulder: Vector3::new(0.0, 0.18, 0.45),
            elbow: Vector3::new(0.0, -0.18, 0.17),
            wrist: Vector3::new(-0.25, -0.18, 0.17),
            // Palm up, left hand: thumb (index side) outward (-y).
            index: Vector3::new(-0.33, -0.21, 0.17),
            pinky: Vector3::new(-0.32, -0.15, 0.17),
        };
        let r = left_palm(&arm).unwrap();
        assert!(r.palm_normal.z > 0.99, "{:?}", r.palm_normal);
        // Back of the hand down from outward is a quarter turn.
        assert!(
            (r.wrist_yaw.abs() - FRAC_PI_2).abs() < 1e-3,
            "{}",
            r.wrist_yaw
        );
        assert!(clamp_joint(PepperJoint::LWristYaw, 3.0) < 3.0);
    }
}
