//! The URDF's arm and head chains and their forward kinematics, from the joint origins and
//! axes of `robot/pepper.urdf` (ros-naoqi `pepper_description`).
//!
//! Frame: the robot's `torso` link; x forward, y to the robot's left, z up; metres.
//! The left arm's chain, as the URDF has it:
//!
//! | joint | parent origin (m) | origin rotation | axis | child link |
//! |---|---|---|---|---|
//! | LShoulderPitch | torso (-0.057, 0.14974, 0.08682) | - | y | LShoulder |
//! | LShoulderRoll | 0 | - | z | LBicep |
//! | LElbowYaw | bicep (0.1812, 0.015, 0.00013) | pitch -0.157079 | x | LElbow |
//! | LElbowRoll | 0 | - | z | LForeArm |
//! | LWristYaw | forearm (0.15, 0, 0) | - | x | l_wrist |
//! | LHand | wrist (0.025, 0, 0) | - | x | l_gripper |
//!
//! The right arm is the left mirrored across the sagittal plane (the URDF's right-side
//! origins are the left's with y negated, and its roll and yaw limits are negated), so
//! one chain serves both: the right arm's frames are the left chain's, evaluated at the
//! mirrored angles and reflected across that plane (which keeps them right-handed: a
//! reflection on both sides of a rotation is a rotation). The head: HeadYaw (z) at
//! (-0.038, 0, 0.1699), then HeadPitch (y) at the same point.

use nalgebra::{Isometry3, Point3, Quaternion, Scalar, UnitQuaternion, Vector3};

use super::{PepperJoint, PEPPER_JOINTS};

/// LShoulderPitch/Roll joint position in the torso frame.
pub const LEFT_SHOULDER: Vector3<f64> = Vector3::new(-0.057, 0.14974, 0.08682);
/// LElbowYaw origin in the bicep (shoulder roll) frame: the upper arm.
pub const UPPER_ARM: Vector3<f64> = Vector3::new(0.1812, 0.015, 0.00013);
/// Pitch of the LElbowYaw origin's rotation (rpy "0 -0.157079 0").
pub const ELBOW_YAW_ORIGIN_PITCH: f64 = -0.157079;
/// LWristYaw origin in the forearm (elbow roll) frame: the forearm.
pub const FOREARM: Vector3<f64> = Vector3::new(0.15, 0.0, 0.0);
/// LHand origin in the wrist frame.
pub const HAND: Vector3<f64> = Vector3::new(0.025, 0.0, 0.0);
/// HeadYaw/HeadPitch joint position in the torso frame.
pub const NECK: Vector3<f64> = Vector3::new(-0.038, 0.0, 0.1699);
/// Centre of the head (the Head link's centre of mass) in the head frame.
pub const HEAD_CENTRE: Vector3<f64> = Vector3::new(0.00312, 0.0, 0.11152);
/// The face (CameraTop's origin) in the head frame; shows where the head looks.
pub const FACE: Vector3<f64> = Vector3::new(0.08601, 0.0, 0.16284);

/// Which arm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Side {
    Left,
    Right,
}

impl Side {
    /// Pose indices of (ShoulderPitch, ShoulderRoll, ElbowYaw, ElbowRoll, WristYaw, Hand).
    pub const fn joints(self) -> [PepperJoint; 6] {
        use PepperJoint::*;
        match self {
            Side::Left => [
                LShoulderPitch,
                LShoulderRoll,
                LElbowYaw,
                LElbowRoll,
                LWristYaw,
                LHand,
            ],
            Side::Right => [
                RShoulderPitch,
                RShoulderRoll,
                RElbowYaw,
                RElbowRoll,
                RWristYaw,
                RHand,
            ],
        }
    }

    /// A left-arm vector as this side has it (the right side's is mirrored).
    pub fn from_left(self, v: &Vector3<f64>) -> Vector3<f64> {
        match self {
            Side::Left => *v,
            Side::Right => mirror_y(v),
        }
    }
}

/// Mirrors a vector across the sagittal (x-z) plane.
pub fn mirror_y<T: Scalar + Copy + std::ops::Neg<Output = T>>(v: &Vector3<T>) -> Vector3<T> {
    Vector3::new(v.x, -v.y, v.z)
}

/// A rigid transform reflected across the sagittal plane on both sides (`M T M` with `M`
/// the reflection y -> -y): a left link's frame becomes the mirror-image right link's.
/// For the rotation this negates the quaternion's x and z parts (it is the conjugation
/// by a half turn about y).
pub fn mirror_isometry(t: &Isometry3<f64>) -> Isometry3<f64> {
    let q = t.rotation.quaternion();
    Isometry3::from_parts(
        mirror_y(&t.translation.vector).into(),
        UnitQuaternion::new_unchecked(Quaternion::new(q.w, -q.i, q.j, -q.k)),
    )
}

fn about_x(t: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), t)
}

fn about_y(t: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::y_axis(), t)
}

fn about_z(t: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), t)
}

/// Angles of one arm's chain, in the left arm's signs (the right arm's NAOqi values
/// with roll and yaw negated).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ArmAngles {
    pub shoulder_pitch: f64,
    pub shoulder_roll: f64,
    pub elbow_yaw: f64,
    pub elbow_roll: f64,
    pub wrist_yaw: f64,
}

impl ArmAngles {
    /// Reads one side's angles out of a pose, in the left arm's signs.
    pub fn from_pose(pose: &[f32; PEPPER_JOINTS], side: Side) -> Self {
        let j = side.joints();
        let a = Self {
            shoulder_pitch: pose[j[0].index()] as f64,
            shoulder_roll: pose[j[1].index()] as f64,
            elbow_yaw: pose[j[2].index()] as f64,
            elbow_roll: pose[j[3].index()] as f64,
            wrist_yaw: pose[j[4].index()] as f64,
        };
        match side {
            Side::Left => a,
            Side::Right => a.mirrored(),
        }
    }

    /// Writes the angles into one side of a pose (NAOqi signs of that side).
    pub fn write_to(&self, pose: &mut [f32; PEPPER_JOINTS], side: Side) {
        let a = match side {
            Side::Left => *self,
            Side::Right => self.mirrored(),
        };
        let j = side.joints();
        pose[j[0].index()] = a.shoulder_pitch as f32;
        pose[j[1].index()] = a.shoulder_roll as f32;
        pose[j[2].index()] = a.elbow_yaw as f32;
        pose[j[3].index()] = a.elbow_roll as f32;
        pose[j[4].index()] = a.wrist_yaw as f32;
    }

    /// The same arm configuration seen in a mirror (rolls and yaws negated).
    pub fn mirrored(&self) -> Self {
        Self {
            shoulder_pitch: self.shoulder_pitch,
            shoulder_roll: -self.shoulder_roll,
            elbow_yaw: -self.elbow_yaw,
            elbow_roll: -self.elbow_roll,
            wrist_yaw: -self.wrist_yaw,
        }
    }
}

/// Rotation of the bicep frame (after ShoulderPitch and ShoulderRoll) in the torso frame.
pub fn upper_arm_rotation(shoulder_pitch: f64, shoulder_roll: f64) -> UnitQuaternion<f64> {
    about_y(shoulder_pitch) * about_z(shoulder_roll)
}

/// Rotation of the elbow frame before ElbowYaw (the bicep frame turned by the fixed
/// origin pitch of LElbowYaw).
pub fn elbow_base_rotation(shoulder_pitch: f64, shoulder_roll: f64) -> UnitQuaternion<f64> {
    upper_arm_rotation(shoulder_pitch, shoulder_roll) * about_y(ELBOW_YAW_ORIGIN_PITCH)
}

/// The link frames of one arm in the torso frame: where each link's own geometry (its
/// collision shape, an offset along it) is placed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmFrames {
    pub side: Side,
    /// LBicep/RBicep (after ShoulderRoll), origin at the shoulder.
    pub bicep: Isometry3<f64>,
    /// LForeArm/RForeArm (after ElbowRoll), origin at the elbow; x along the forearm,
    /// z ElbowRoll's axis.
    pub forearm: Isometry3<f64>,
    /// l_wrist/r_wrist (after WristYaw), origin at the wrist; the back of the hand faces
    /// its z (the URDF's HandTouchBack sensor sits there).
    pub wrist: Isometry3<f64>,
}

/// Points of one arm, torso frame, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmPoints {
    pub shoulder: Point3<f64>,
    pub elbow: Point3<f64>,
    pub wrist: Point3<f64>,
    pub hand: Point3<f64>,
    /// Where the back of the hand faces (unit vector; the URDF's HandTouchBack sensor
    /// sits at +z of the wrist frame).
    pub hand_back: Vector3<f64>,
}

impl ArmFrames {
    /// The arm's joint positions.
    pub fn points(&self) -> ArmPoints {
        let origin = |t: &Isometry3<f64>| Point3::from(t.translation.vector);
        ArmPoints {
            shoulder: origin(&self.bicep),
            elbow: origin(&self.forearm),
            wrist: origin(&self.wrist),
            hand: self.wrist * Point3::from(self.side.from_left(&HAND)),
            hand_back: self.wrist.rotation * Vector3::z(),
        }
    }
}

/// The left arm's chain for angles in the left arm's signs.
fn left_frames(a: &ArmAngles) -> ArmFrames {
    let bicep = Isometry3::from_parts(
        LEFT_SHOULDER.into(),
        upper_arm_rotation(a.shoulder_pitch, a.shoulder_roll),
    );
    let elbow_base =
        bicep * Isometry3::from_parts(UPPER_ARM.into(), about_y(ELBOW_YAW_ORIGIN_PITCH));
    let forearm = elbow_base * (about_x(a.elbow_yaw) * about_z(a.elbow_roll));
    let wrist = forearm * Isometry3::from_parts(FOREARM.into(), about_x(a.wrist_yaw));
    ArmFrames {
        side: Side::Left,
        bicep,
        forearm,
        wrist,
    }
}

/// Forward kinematics of one arm's link frames; `angles` in the left arm's signs (see
/// [`ArmAngles::from_pose`]).
pub fn arm_frames(angles: &ArmAngles, side: Side) -> ArmFrames {
    let left = left_frames(angles);
    match side {
        Side::Left => left,
        Side::Right => ArmFrames {
            side,
            bicep: mirror_isometry(&left.bicep),
            forearm: mirror_isometry(&left.forearm),
            wrist: mirror_isometry(&left.wrist),
        },
    }
}

/// Forward kinematics of one arm's points; `angles` in the left arm's signs.
pub fn arm_points(angles: &ArmAngles, side: Side) -> ArmPoints {
    arm_frames(angles, side).points()
}

/// The forearm link's rotation (torso frame) for a forearm along `forearm` bending
/// about `bend_axis`, as the chain defines that link: x along the forearm, z ElbowRoll's
/// axis (for a left arm bent at the elbow, forearm x upper arm). `bend_axis` need not be
/// square to the forearm; `None` when either is (nearly) zero or they are parallel.
pub fn forearm_rotation(
    forearm: &Vector3<f64>,
    bend_axis: &Vector3<f64>,
) -> Option<UnitQuaternion<f64>> {
    let x = forearm.try_normalize(1e-9)?;
    let z = (bend_axis - x * x.dot(bend_axis)).try_normalize(1e-9)?;
    let basis = nalgebra::Matrix3::from_columns(&[x, z.cross(&x), z]);
    Some(UnitQuaternion::from_rotation_matrix(
        &nalgebra::Rotation3::from_matrix_unchecked(basis),
    ))
}

/// The inverse of the chain's last joint: the WristYaw that turns the back of the hand
/// (the wrist frame's z) towards `back`, for a forearm link with rotation `forearm`
/// (torso frame). WristYaw turns about the forearm's x, and at zero the back of the hand
/// faces the forearm link's z. Any component of `back` along the forearm is ignored;
/// `None` when nothing else is left. The value is in the signs of the side whose
/// forearm frame is given (the right arm's own frame gives RWristYaw).
pub fn wrist_yaw_towards(forearm: &UnitQuaternion<f64>, back: &Vector3<f64>) -> Option<f64> {
    let b = forearm.inverse_transform_vector(back);
    // Rx(yaw) turns z to (0, -sin yaw, cos yaw).
    (b.y.hypot(b.z) > 1e-9).then(|| (-b.y).atan2(b.z))
}

/// Below this |sin| of a person's elbow bend, [`person_forearm_link`] leans its bending
/// axis towards the outward reference (fully at a straight arm).
pub const STRAIGHT_ARM_SIN: f64 = 0.35;

/// The forearm link (as [`forearm_rotation`] builds it) of a person's **left** arm, or a
/// right one mirrored into a left: x along `forearm` (elbow to wrist), z the elbow's
/// bending axis, forearm x upper arm. A nearly straight arm has no bending axis; below
/// [`STRAIGHT_ARM_SIN`] it blends into `outward` (the side away from the body, e.g. the
/// other shoulder to this one), which is where the bending axis lies for an arm hanging
/// and bent forward, so the two agree where they meet; `up` stands in when `outward` is
/// along the forearm. Any right-handed frame (the sensor's, the body's); `None` when
/// the directions are degenerate.
///
/// It is the frame in which the hand sources state a wrist yaw: a yaw `w` on
/// `gesticulate/hands` means the back of the hand faces `link * Rx(w) * z`, the robot's
/// WristYaw for a forearm posed as the person's; the retargeter turns that direction
/// into its own WristYaw with [`wrist_yaw_towards`] on the forearm it really has.
pub fn person_forearm_link(
    upper: &Vector3<f64>,
    forearm: &Vector3<f64>,
    outward: &Vector3<f64>,
    up: &Vector3<f64>,
) -> Option<UnitQuaternion<f64>> {
    let x = forearm.try_normalize(1e-9)?;
    let u = upper.try_normalize(1e-9)?;
    let square = |v: &Vector3<f64>| (v - x * x.dot(v)).try_normalize(1e-9);
    let straight_reference = square(outward).or_else(|| square(up))?;
    let bend = x.cross(&u);
    let weight = (bend.norm() / STRAIGHT_ARM_SIN).min(1.0);
    let reference = match bend.try_normalize(1e-9) {
        Some(axis) => square(&(axis * weight + straight_reference * (1.0 - weight)))
            .unwrap_or(straight_reference),
        None => straight_reference,
    };
    forearm_rotation(&x, &reference)
}

/// Points of the head, torso frame, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadPoints {
    pub neck: Point3<f64>,
    pub head: Point3<f64>,
    pub face: Point3<f64>,
}

/// The Head link's frame in the torso frame (after HeadYaw and HeadPitch), origin at the
/// neck joint.
pub fn head_frame(head_yaw: f64, head_pitch: f64) -> Isometry3<f64> {
    Isometry3::from_parts(NECK.into(), about_z(head_yaw) * about_y(head_pitch))
}

/// Forward kinematics of the head.
pub fn head_points(head_yaw: f64, head_pitch: f64) -> HeadPoints {
    let frame = head_frame(head_yaw, head_pitch);
    HeadPoints {
        neck: Point3::from(NECK),
        head: frame * Point3::from(HEAD_CENTRE),
        face: frame * Point3::from(FACE),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_pose_points_the_arm_forward() {
        let p = arm_points(&ArmAngles::default(), Side::Left);
        assert!(
            (p.elbow - Point3::new(0.1242, 0.16474, 0.08695)).norm() < 1e-6,
            "{:?}",
            p.elbow
        );
        // The forearm at zero is tilted up by the elbow origin's 0.157 rad pitch.
        let f = (p.wrist - p.elbow).normalize();
        assert!((f.z - 0.157079f64.sin()).abs() < 1e-6);
    }

    #[test]
    fn positive_pitch_lowers_and_positive_roll_opens_the_left_arm() {
        let down = arm_points(
            &ArmAngles {
                shoulder_pitch: 1.0,
                ..Default::default()
            },
            Side::Left,
        );
        assert!(down.elbow.z < LEFT_SHOULDER.z - 0.1);
        let out = arm_points(
            &ArmAngles {
                shoulder_roll: 1.0,
                ..Default::default()
            },
            Side::Left,
        );
        assert!(out.elbow.y > LEFT_SHOULDER.y + 0.1);
    }

    #[test]
    fn rest_pose_puts_the_back_of_the_left_hand_outwards() {
        let back = arm_points(
            &ArmAngles::from_pose(&super::super::REST_POSE, Side::Left),
            Side::Left,
        )
        .hand_back;
        assert!(
            back.y > 0.7,
            "the back of the left hand faces out: {back:?}"
        );
    }

    #[test]
    fn head_pitch_positive_looks_down_and_yaw_positive_looks_left() {
        let h = head_points(0.0, 0.5);
        assert!(h.face.z < head_points(0.0, 0.0).face.z);
        let h = head_points(0.5, 0.0);
        assert!(h.face.y > 0.03);
    }

    /// The right arm's chain built directly from the URDF's right-side joints (origins
    /// with y negated, the same axes), at NAOqi's right-arm values.
    fn urdf_right_chain(pose: &[f32; PEPPER_JOINTS]) -> [Isometry3<f64>; 3] {
        use PepperJoint::*;
        let v = |j: PepperJoint| pose[j.index()] as f64;
        let bicep = Isometry3::from_parts(
            Vector3::new(-0.057, -0.14974, 0.08682).into(),
            about_y(v(RShoulderPitch)) * about_z(v(RShoulderRoll)),
        );
        let elbow = bicep
            * Isometry3::from_parts(
                Vector3::new(0.1812, -0.015, 0.00013).into(),
                about_y(-0.157079),
            );
        let forearm = elbow * (about_x(v(RElbowYaw)) * about_z(v(RElbowRoll)));
        let wrist = forearm
            * Isometry3::from_parts(Vector3::new(0.15, 0.0, 0.0).into(), about_x(v(RWristYaw)));
        [bicep, forearm, wrist]
    }

    #[test]
    fn the_mirrored_left_chain_is_the_urdfs_right_chain() {
        let pose = [
            0.3, 0.1, 0.4, 0.5, -0.7, -0.9, 0.2, 0.5, 1.2, -0.2, 0.6, 0.3, -0.4, 0.7,
        ];
        let f = arm_frames(&ArmAngles::from_pose(&pose, Side::Right), Side::Right);
        for (got, want) in [f.bicep, f.forearm, f.wrist]
            .iter()
            .zip(urdf_right_chain(&pose))
        {
            assert!((got.translation.vector - want.translation.vector).norm() < 1e-12);
            assert!(
                got.rotation.angle_to(&want.rotation) < 1e-9,
                "{got} vs {want}"
            );
        }
    }

    #[test]
    fn wrist_yaw_towards_inverts_the_wrist_joint_on_both_sides() {
        for side in [Side::Left, Side::Right] {
            for yaw in [-1.8, -0.6, 0.0, 0.4, 1.7] {
                let angles = ArmAngles {
                    shoulder_pitch: 0.7,
                    shoulder_roll: 0.3,
                    elbow_yaw: -1.1,
                    elbow_roll: -0.8,
                    wrist_yaw: yaw,
                };
                let f = arm_frames(&angles, side);
                let back = f.points().hand_back;
                let got = wrist_yaw_towards(&f.forearm.rotation, &back).unwrap();
                // The side's own frame gives that side's NAOqi value.
                let want = match side {
                    Side::Left => yaw,
                    Side::Right => -yaw,
                };
                assert!((got - want).abs() < 1e-9, "{side:?} {yaw}: {got}");
            }
        }
    }

    #[test]
    fn forearm_rotation_rebuilds_the_chains_forearm_link() {
        let angles = ArmAngles {
            shoulder_pitch: 0.2,
            shoulder_roll: 0.5,
            elbow_yaw: -0.6,
            elbow_roll: -1.2,
            wrist_yaw: 0.0,
        };
        let f = arm_frames(&angles, Side::Left);
        let p = f.points();
        // The bending axis of a bent left arm is forearm x upper arm, up to the elbow
        // origin's tilt: give the link's own z, slightly off square, and the upper arm.
        let z = f.forearm.rotation * Vector3::z();
        let along = (p.wrist - p.elbow).normalize();
        let r = forearm_rotation(&(p.wrist - p.elbow), &(z + 0.3 * along)).unwrap();
        assert!(r.angle_to(&f.forearm.rotation) < 1e-9);
        let bend = along.cross(&(p.elbow - p.shoulder).normalize());
        assert!(bend.normalize().dot(&z) > 0.95, "{bend:?} vs {z:?}");
        assert!(forearm_rotation(&along, &along).is_none());
        assert!(forearm_rotation(&Vector3::zeros(), &z).is_none());
    }
}
