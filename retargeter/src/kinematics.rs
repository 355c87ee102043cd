//! Human skeleton to Pepper joint angles: pure functions, one per joint group.
//!
//! Everything here works in a **body frame** built from the person's shoulders and
//! spine, with the robot's axes: x the person's forward, y the person's left, z up along
//! the spine. The skeleton frame has x away from the sensor and y to the sensor's left,
//! and the person faces the sensor, so their forward is the sensor's -x and their left
//! the sensor's -y; the body frame takes care of that and of a tilted sensor or a
//! leaning person, so angles are relative to the torso, as the robot's are.

use std::f64::consts::{FRAC_PI_2, PI};

use gesticulate_runtime::msg::Skeleton;
use gesticulate_runtime::pepper::chain::{self, ArmAngles, Side};
use gesticulate_runtime::skeleton::SkeletonJoint;
use nalgebra::{UnitQuaternion, Vector3};

/// Below this length (unit vectors) a direction's component is treated as missing.
const DEGENERATE: f64 = 0.035; // ~2 degrees

/// A skeleton joint's position, in f64 for the kinematics.
pub fn joint(s: &Skeleton, j: SkeletonJoint) -> Option<Vector3<f64>> {
    s.joint(j).map(|p| Vector3::from(p).cast())
}

/// The unit vector along `a`, or `None` when `a` is (nearly) zero or not finite.
pub fn normalize(a: &Vector3<f64>) -> Option<Vector3<f64>> {
    let n = a.norm();
    (n.is_finite() && n > 1e-9).then(|| a / n)
}

/// Angle between two vectors (radians, 0..=pi); NaN-free for unit inputs.
fn angle_between(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    // atan2 of |a x b| and a.b is accurate near 0 and pi, where acos is not.
    a.cross(b).norm().atan2(a.dot(b))
}

/// Wraps an angle into (-pi, pi].
fn wrap_angle(a: f64) -> f64 {
    let mut w = (a + PI).rem_euclid(2.0 * PI) - PI;
    if w <= -PI {
        w += 2.0 * PI;
    }
    w
}

/// An orthonormal body frame, its axes expressed in the skeleton (sensor) frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyFrame {
    pub forward: Vector3<f64>,
    pub left: Vector3<f64>,
    pub up: Vector3<f64>,
}

impl BodyFrame {
    /// Builds the frame: left from the right shoulder to the left one, up from the torso
    /// to the neck (or the hips' midpoint to the shoulders' midpoint, or the sensor's z),
    /// made orthogonal to left; forward = left x up. `None` without both shoulders.
    pub fn from_skeleton(s: &Skeleton) -> Option<Self> {
        let get = |j| joint(s, j);
        let ls = get(SkeletonJoint::LeftShoulder)?;
        let rs = get(SkeletonJoint::RightShoulder)?;
        let left = normalize(&(ls - rs))?;
        let mid_shoulders = (ls + rs) * 0.5;
        let spine = match (get(SkeletonJoint::Torso), get(SkeletonJoint::Neck)) {
            (Some(t), Some(n)) => Some(n - t),
            (Some(t), None) => Some(mid_shoulders - t),
            _ => match (get(SkeletonJoint::LeftHip), get(SkeletonJoint::RightHip)) {
                (Some(l), Some(r)) => Some(mid_shoulders - (l + r) * 0.5),
                _ => None,
            },
        };
        let orthogonal_up = |v: Vector3<f64>| normalize(&(v - left * v.dot(&left)));
        let up = spine
            .and_then(orthogonal_up)
            .or_else(|| orthogonal_up(Vector3::z()))?;
        Some(Self {
            forward: left.cross(&up),
            left,
            up,
        })
    }

    /// A skeleton-frame vector in body coordinates.
    pub fn to_body(&self, v: &Vector3<f64>) -> Vector3<f64> {
        Vector3::new(v.dot(&self.forward), v.dot(&self.left), v.dot(&self.up))
    }

    /// Yaw of the body relative to facing the sensor (rad, positive turned to the
    /// person's left), from the horizontal part of the forward axis.
    pub fn yaw_from_sensor(&self) -> Option<f64> {
        // Facing the sensor, forward is the sensor's -x; turning left takes it to -y...
        // seen from above, a left turn of the person is a counter-clockwise turn.
        let (fx, fy) = (self.forward.x, self.forward.y);
        (fx.hypot(fy) > DEGENERATE).then(|| wrap_angle(fy.atan2(fx) - PI))
    }
}

/// One human arm as unit directions in the body frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmDirections {
    /// Shoulder to elbow.
    pub upper: Vector3<f64>,
    /// Elbow to hand.
    pub forearm: Vector3<f64>,
}

impl ArmDirections {
    /// The person's left or right arm; `None` when a joint is missing or two coincide.
    pub fn from_skeleton(s: &Skeleton, frame: &BodyFrame, side: Side) -> Option<Self> {
        let (sj, ej, hj) = match side {
            Side::Left => (
                SkeletonJoint::LeftShoulder,
                SkeletonJoint::LeftElbow,
                SkeletonJoint::LeftHand,
            ),
            Side::Right => (
                SkeletonJoint::RightShoulder,
                SkeletonJoint::RightElbow,
                SkeletonJoint::RightHand,
            ),
        };
        let get = |j| joint(s, j);
        let (sh, el, ha) = (get(sj)?, get(ej)?, get(hj)?);
        Some(Self {
            upper: normalize(&frame.to_body(&(el - sh)))?,
            forearm: normalize(&frame.to_body(&(ha - el)))?,
        })
    }

    /// The mirror image across the sagittal plane: a right arm seen as a left one.
    pub fn mirrored(&self) -> Self {
        Self {
            upper: chain::mirror_y(&self.upper),
            forearm: chain::mirror_y(&self.forearm),
        }
    }
}

/// Below this support (the length of the components an angle is measured from, for
/// unit vectors) the angle is undefined and the previous value holds.
const HOLD_BELOW: f64 = 0.0175; // sin 1 degree
/// From this support up the angle is measured outright; between the two it is blended
/// with the previous value by how well it is defined, so noise near a singularity (a
/// nearly straight elbow, an upper arm along the pitch axis) moves the joint at most
/// about 1 / `FULL_FROM` times as fast as the limb moves, instead of flipping it. Below
/// the 0.157 rad bend of Pepper's elbow origin, so the geometric method measures a
/// straight human arm (its forearm is that bend away from the robot's singular line).
const FULL_FROM: f64 = 0.139; // sin 8 degrees

/// How well an angle measured from components of length `support` is defined: 0 (hold)
/// .. 1 (measured).
fn definedness(support: f64) -> f64 {
    ((support - HOLD_BELOW) / (FULL_FROM - HOLD_BELOW)).clamp(0.0, 1.0)
}

/// An angle clamped into a joint's range `[lo, hi]` (inside (-pi, pi]) as a point on the
/// circle: one outside the range goes to the limit nearer it round the circle, the pose
/// nearest the one asked for.
fn clamp_circular(angle: f64, (lo, hi): (f64, f64)) -> f64 {
    let a = wrap_angle(angle);
    if (lo..=hi).contains(&a) {
        a
    } else if wrap_angle(a - hi).abs() <= wrap_angle(a - lo).abs() {
        hi
    } else {
        lo
    }
}

/// A joint's new value: `measured` (any angle; brought into `range` by
/// [`clamp_circular`]) approached from `previous` (inside `range`) by the share `weight`,
/// through the joint's own range, since the joint cannot pass through the angles it
/// cannot reach.
fn blend_in_range(measured: f64, previous: f64, weight: f64, range: (f64, f64)) -> f64 {
    let target = clamp_circular(measured, range);
    let previous = previous.clamp(range.0, range.1);
    previous + weight * (target - previous)
}

/// The paper's arm equations (section 3.1) for a left arm, in NAOqi's signs, each read
/// where its frame is degenerate so that the robot's limb points where the person's does,
/// and continuous in the input. Clamped to the left arm's limits (ElbowYaw is measured
/// about the upper arm the robot will really have); `previous` supplies the angles the
/// equations leave undefined.
///
/// - `eq:alpha_shoulder_roll`: ShoulderRoll = arccos(LRS . LSE) - pi/2 with LRS the unit
///   vector from the **left shoulder to the right** one: the arm along the body or
///   pointing forward gives 0 and out to the side pi/2, NAOqi's signs with no further
///   change (it equals arcsin of the upper arm's lateral component). Taken as written.
/// - `eq:elbow pitch`: sin(LSβ) = ‖A‖ / ‖LSE‖ with ‖A‖ = LSE_z, read with ‖LSE‖ the length
///   of the upper arm's projection on the sagittal plane (1 when the arm is in it, as the
///   paper's derivation assumes) and the quadrant from the forward component: LSβ =
///   atan2(LSE_z, LSE_x), negated for NAOqi (positive lowers the arm). Literal arcsin
///   folds an arm pointing back onto the front and ignores the roll; this reading is
///   exact for the paper's own roll. Undefined for an arm straight out to the side (the
///   projection vanishes): held, blended by the projection's length.
/// - ElbowRoll "as the shoulder roll, rotated by -pi": the angle at the elbow between the
///   vectors to the shoulder and to the hand (pi when straight), minus pi: 0 straight,
///   -pi/2 bent at a right angle. Taken as written.
/// - `eq:elbow_yaw`: LEγ = rangeConv(atan(LEH_z / LEH_y)) with LEH's y and z read **in
///   the upper arm's own frame** (the bicep frame after the pitch and roll above), not
///   the body's: the paper's reading is that frame for an upper arm pointing forward,
///   and in the body frame it is degenerate exactly in the commonest talking pose
///   (upper arm hanging, forearm forward: the forearm has no y or z there, so a few
///   degrees above or below the elbow flip it by pi). rangeConv maps [pi/2, pi] to
///   [-pi/2, 0], a shift by -pi; the same shift over the whole circle is
///   atan2(-LEH_z, -LEH_y). Undefined for a straight arm (no y or z left): held, blended
///   by |sin| of the bend.
///
/// Where it still differs from [`geometric_left_arm`]: Pepper's real offsets (the elbow
/// 0.015 m outboard of the bicep axis, the 0.157 rad bend of the elbow's origin) are
/// ignored, as the paper ignores them: the forearm lands within about 10 degrees.
pub fn paper_left_arm(arm: &ArmDirections, previous: &ArmAngles) -> ArmAngles {
    use gesticulate_runtime::PepperJoint as J;
    let clamp = |v: f64, j: J| {
        let (lo, hi) = left_limit(j);
        v.clamp(lo, hi)
    };
    let u = arm.upper;
    let left_to_right = -Vector3::y();
    let shoulder_roll = clamp(
        angle_between(&left_to_right, &u) - FRAC_PI_2,
        J::LShoulderRoll,
    );
    let shoulder_pitch = blend_in_range(
        -u.z.atan2(u.x),
        previous.shoulder_pitch,
        definedness(u.x.hypot(u.z)),
        left_limit(J::LShoulderPitch),
    );
    let to_shoulder = -u;
    let elbow_roll = clamp(
        angle_between(&to_shoulder, &arm.forearm) - PI,
        J::LElbowRoll,
    );
    let g = chain::upper_arm_rotation(shoulder_pitch, shoulder_roll)
        .inverse_transform_vector(&arm.forearm);
    let elbow_yaw = blend_in_range(
        (-g.z).atan2(-g.y),
        previous.elbow_yaw,
        definedness(g.y.hypot(g.z)),
        left_limit(J::LElbowYaw),
    );
    ArmAngles {
        shoulder_pitch,
        shoulder_roll,
        elbow_yaw,
        elbow_roll,
        wrist_yaw: previous.wrist_yaw,
    }
}

/// Limits of the left arm's joints, as (lower, upper), from the runtime's table.
fn left_limit(j: gesticulate_runtime::PepperJoint) -> (f64, f64) {
    let l = j.limit();
    (l.lower as f64, l.upper as f64)
}

/// The exact inverse of Pepper's left arm chain (see [`chain`]): angles whose forward
/// kinematics put the robot's shoulder-to-elbow line along `arm.upper` and its
/// elbow-to-wrist line along `arm.forearm`, for every direction the robot can reach.
/// Angles are clamped to the left arm's limits inside, since the forearm must be solved
/// relative to the upper arm the robot will really have. `previous` supplies the angles
/// that are free in singular poses (ShoulderPitch with the upper arm along the pitch
/// axis, out to the side; ElbowYaw with the forearm along the elbow's base axis): near
/// them the measured angle is blended with the previous one by how well it is defined,
/// so the output stays continuous.
///
/// Where this differs from [`paper_left_arm`]: roll is solved together with pitch from
/// the URDF's real upper-arm offset instead of ignoring it, and ElbowYaw and ElbowRoll
/// account for the 0.157 rad bend in Pepper's elbow origin.
pub fn geometric_left_arm(arm: &ArmDirections, previous: &ArmAngles) -> ArmAngles {
    use gesticulate_runtime::PepperJoint as J;
    let (roll_lo, roll_hi) = left_limit(J::LShoulderRoll);
    let (pitch_lo, pitch_hi) = left_limit(J::LShoulderPitch);
    let (eyaw_lo, eyaw_hi) = left_limit(J::LElbowYaw);
    let (eroll_lo, eroll_hi) = left_limit(J::LElbowRoll);

    // Upper arm: Ry(pitch) Rz(roll) d = u, d the URDF's shoulder-to-elbow offset.
    let u = arm.upper;
    let d = chain::UPPER_ARM.normalize();
    let planar = d.x.hypot(d.y);
    let phase = d.y.atan2(d.x);
    // u_y = planar * sin(roll + phase): the other root is outside the roll limits.
    let roll = ((u.y / planar).clamp(-1.0, 1.0).asin() - phase).clamp(roll_lo, roll_hi);
    let v = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll) * d;
    // Ry(pitch) turns (x, z) by -pitch: pitch = angle(v) - angle(u) in the x-z plane.
    // An arm reaching back past the pitch limit goes to the nearer limit.
    let pitch = blend_in_range(
        v.z.atan2(v.x) - u.z.atan2(u.x),
        previous.shoulder_pitch,
        definedness(u.x.hypot(u.z).min(v.x.hypot(v.z))),
        (pitch_lo, pitch_hi),
    );

    // Forearm in the elbow's base frame: Rx(yaw) Rz(roll) x = g.
    let base = chain::elbow_base_rotation(pitch, roll);
    let g = base.inverse_transform_vector(&arm.forearm);
    let elbow_roll = (-g.x.clamp(-1.0, 1.0).acos()).clamp(eroll_lo, eroll_hi);
    // g_y = sin(roll) cos(yaw), g_z = sin(roll) sin(yaw), with sin(roll) < 0.
    let elbow_yaw = blend_in_range(
        (-g.z).atan2(-g.y),
        previous.elbow_yaw,
        definedness(g.y.hypot(g.z)),
        (eyaw_lo, eyaw_hi),
    );
    ArmAngles {
        shoulder_pitch: pitch,
        shoulder_roll: roll,
        elbow_yaw,
        elbow_roll,
        wrist_yaw: previous.wrist_yaw,
    }
}

/// The robot's LWristYaw that turns the back of its hand where a hand source says the
/// person's faces: `person_yaw` is a yaw in the person's forearm link
/// ([`chain::person_forearm_link`] of `arm`, body frame, outward the body's left), the
/// meaning of a yaw on `gesticulate/hands`; the direction it gives is turned into the
/// WristYaw of the robot's own forearm at `robot` by the chain's
/// [`chain::wrist_yaw_towards`]. The sign of eq:hands therefore lives in the chain: the
/// palm faces the camera in the robot's FK when it did in the person's. Clamped to the
/// wrist's limit nearer the direction asked for; `None` when the arm is
/// degenerate or the direction lies along the robot's forearm.
pub fn robot_wrist_yaw(arm: &ArmDirections, person_yaw: f64, robot: &ArmAngles) -> Option<f64> {
    let person =
        chain::person_forearm_link(&arm.upper, &arm.forearm, &Vector3::y(), &Vector3::z())?;
    let back =
        person * (UnitQuaternion::from_axis_angle(&Vector3::x_axis(), person_yaw) * Vector3::z());
    let forearm = chain::arm_frames(robot, Side::Left).forearm.rotation;
    let yaw = chain::wrist_yaw_towards(&forearm, &back)?;
    let (lo, hi) = left_limit(gesticulate_runtime::PepperJoint::LWristYaw);
    Some(clamp_circular(yaw, (lo, hi)))
}

/// Head angles (radians, NAOqi signs), unclamped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadAngles {
    pub yaw: f64,
    pub pitch: f64,
}

/// The paper's head equations (eqs. 6-7): HeadYaw = K1 x the human's head yaw;
/// HeadPitch = the angle of the neck-to-head vector from the spine in the sagittal plane
/// (the paper's "rotated by -pi/2" arctan: 0 upright, positive with the head forward,
/// i.e. bowed, NAOqi's looking down) + |K2 x HeadYaw| + `pitch_offset`.
/// `neck_to_head` is in the body frame; `None` keeps `previous_pitch` before the yaw term.
pub fn paper_head(
    human_yaw: f64,
    neck_to_head: Option<Vector3<f64>>,
    previous_pitch: f64,
    k1: f64,
    k2: f64,
    pitch_offset: f64,
) -> HeadAngles {
    let yaw = k1 * human_yaw;
    let pitch = match neck_to_head {
        Some(v) if v.x.hypot(v.z) > 1e-6 => v.x.atan2(v.z) + (k2 * yaw).abs() + pitch_offset,
        _ => previous_pitch,
    };
    HeadAngles { yaw, pitch }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit(x: f64, y: f64, z: f64) -> Vector3<f64> {
        Vector3::new(x, y, z).normalize()
    }

    #[test]
    fn paper_equations_on_plain_vectors() {
        use gesticulate_runtime::PepperJoint as J;
        let held = ArmAngles {
            elbow_yaw: -0.7,
            shoulder_pitch: 0.3,
            ..Default::default()
        };
        let hanging = ArmDirections {
            upper: unit(0.0, 0.0, -1.0),
            forearm: unit(0.0, 0.0, -1.0),
        };
        let a = paper_left_arm(&hanging, &held);
        assert!((a.shoulder_pitch - FRAC_PI_2).abs() < 1e-9);
        assert_eq!(a.shoulder_roll, left_limit(J::LShoulderRoll).0);
        assert_eq!(a.elbow_roll, left_limit(J::LElbowRoll).1, "straight");
        assert_eq!(a.elbow_yaw, -0.7, "a straight arm's ElbowYaw holds");
        // Pointing back and down: pitch past pi/2, not folded onto the front.
        let back = ArmDirections {
            upper: unit(-0.4, 0.0, -0.9165),
            forearm: unit(-0.4, 0.0, -0.9165),
        };
        let pitch = paper_left_arm(&back, &held).shoulder_pitch;
        assert!(
            (pitch - (PI - 0.9165f64.atan2(0.4))).abs() < 1e-9,
            "{pitch}"
        );
        // Out to the side: pitch undefined, held; roll at its limit.
        let side = ArmDirections {
            upper: unit(0.0, 1.0, 0.0),
            forearm: unit(0.0, 1.0, 1.0),
        };
        let a = paper_left_arm(&side, &held);
        assert_eq!(a.shoulder_pitch, 0.3);
        assert!((a.elbow_roll + PI / 4.0).abs() < 1e-9);
        // Upper arm forward: the upper arm's frame is the body's, as in the paper.
        let forward = ArmDirections {
            upper: unit(1.0, 0.0, 0.0),
            forearm: unit(0.0, -1.0, 1.0),
        };
        // Forearm up and inwards: atan2(z, y) = 3 pi/4, shifted by -pi.
        let a = paper_left_arm(&forward, &held);
        assert!((a.elbow_yaw + PI / 4.0).abs() < 0.01, "{a:?}");
    }

    #[test]
    fn paper_elbow_yaw_does_not_flip_around_elbow_height() {
        // Upper arm hanging, forearm forward with the hand 10 degrees below and above the
        // elbow: the paper's body-frame reading gave +pi/2 and -pi/2.
        let t = 10f64.to_radians();
        let yaws = [-t, t].map(|e| {
            let arm = ArmDirections {
                upper: unit(0.0, 0.0, -1.0),
                forearm: unit(e.cos(), 0.0, e.sin()),
            };
            paper_left_arm(&arm, &ArmAngles::default()).elbow_yaw
        });
        for y in yaws {
            assert!((y + FRAC_PI_2).abs() < 0.01, "{yaws:?}");
        }
    }

    #[test]
    fn geometric_round_trip_on_one_pose() {
        let angles = ArmAngles {
            shoulder_pitch: 0.4,
            shoulder_roll: 0.6,
            elbow_yaw: -0.8,
            elbow_roll: -1.0,
            wrist_yaw: 0.0,
        };
        let p = chain::arm_points(&angles, Side::Left);
        let arm = ArmDirections {
            upper: (p.elbow - p.shoulder).normalize(),
            forearm: (p.wrist - p.elbow).normalize(),
        };
        let back = geometric_left_arm(&arm, &ArmAngles::default());
        for (x, y) in [
            (back.shoulder_pitch, angles.shoulder_pitch),
            (back.shoulder_roll, angles.shoulder_roll),
            (back.elbow_yaw, angles.elbow_yaw),
            (back.elbow_roll, angles.elbow_roll),
        ] {
            assert!((x - y).abs() < 1e-9, "{back:?}");
        }
    }

    #[test]
    fn head_bowed_and_turned() {
        let h = paper_head(
            0.0,
            Some(Vector3::new(0.3f64.sin(), 0.0, 0.3f64.cos())),
            0.0,
            1.0,
            0.2,
            0.0,
        );
        assert!((h.pitch - 0.3).abs() < 1e-9 && h.yaw == 0.0);
        let h = paper_head(0.5, Some(Vector3::z()), 0.0, 0.8, 0.2, 0.0);
        assert!((h.yaw - 0.4).abs() < 1e-9 && (h.pitch - 0.08).abs() < 1e-9);
        assert_eq!(paper_head(0.0, None, 0.25, 1.0, 0.0, 0.0).pitch, 0.25);
    }

    #[test]
    fn body_yaw_is_zero_facing_the_sensor() {
        let f = BodyFrame {
            forward: -Vector3::x(),
            left: -Vector3::y(),
            up: Vector3::z(),
        };
        assert!(f.yaw_from_sensor().unwrap().abs() < 1e-12);
        // Turned 0.3 rad to the person's left: seen from above, counter-clockwise.
        let (s, c) = 0.3f64.sin_cos();
        let g = BodyFrame {
            forward: Vector3::new(-c, -s, 0.0),
            left: Vector3::new(s, -c, 0.0),
            up: Vector3::z(),
        };
        assert!((g.yaw_from_sensor().unwrap() - 0.3).abs() < 1e-12);
    }
}
