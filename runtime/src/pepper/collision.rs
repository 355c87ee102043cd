//! The body's collision shapes: capsules and spheres in the chain's link frames, and
//! where a pose puts them (for the sink's self-collision check).
//!
//! The URDF's collision geometry is meshes (`pepper_meshes`) that the project does not
//! ship, so the body is described here as a conservative envelope: each shape encloses
//! its part of the robot with a margin of a few millimetres to a few centimetres, so two
//! shapes apart means the parts are apart. Lengths come from the URDF's joint origins and
//! sensor frames (which mark the shell's surface: the hand's and head's touch sensors,
//! the tablet, the bumpers); widths from Pepper's published size (1210 mm tall, 480 mm
//! wide, 425 mm deep: SoftBank Robotics' datasheet) and the URDF's finger and thumb
//! origins. Where an arm passes close to the body the margin is thin on purpose, so a
//! pose the robot really takes (arms hanging at rest, raised straight forward) keeps
//! its shapes apart; the figures say so where it applies.
//!
//! Shapes of adjacent parts overlap at the joint between them by construction (see
//! [`adjacent`]); a self-collision check skips those pairs.

use nalgebra::{Isometry3, Point3};

use super::chain::{arm_frames, head_frame, ArmAngles, Side};
use super::{PepperJoint, PEPPER_JOINTS};

/// A convex shape: a sphere, or a capsule (every point within `radius` of the segment
/// `a`-`b`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    Sphere {
        centre: Point3<f64>,
        radius: f64,
    },
    Capsule {
        a: Point3<f64>,
        b: Point3<f64>,
        radius: f64,
    },
}

impl Shape {
    /// The shape moved by a rigid transform (its link's frame into the torso frame).
    pub fn transformed(&self, t: &Isometry3<f64>) -> Shape {
        match *self {
            Shape::Sphere { centre, radius } => Shape::Sphere {
                centre: t * centre,
                radius,
            },
            Shape::Capsule { a, b, radius } => Shape::Capsule {
                a: t * a,
                b: t * b,
                radius,
            },
        }
    }

    /// The mirror image across the link's x-z plane: a left link's shape as the right
    /// link has it.
    pub fn mirrored(&self) -> Shape {
        let m = |p: Point3<f64>| Point3::new(p.x, -p.y, p.z);
        match *self {
            Shape::Sphere { centre, radius } => Shape::Sphere {
                centre: m(centre),
                radius,
            },
            Shape::Capsule { a, b, radius } => Shape::Capsule {
                a: m(a),
                b: m(b),
                radius,
            },
        }
    }

    /// The core segment and radius (a sphere is a capsule of zero length), what a
    /// distance query takes.
    pub fn segment(&self) -> (Point3<f64>, Point3<f64>, f64) {
        match *self {
            Shape::Sphere { centre, radius } => (centre, centre, radius),
            Shape::Capsule { a, b, radius } => (a, b, radius),
        }
    }
}

/// A part of the body with a shape of its own.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BodyPart {
    /// The chest and back (the torso link's shell between hips and neck).
    Chest,
    /// The tablet on the chest.
    Tablet,
    /// The hips and the upper leg, down to the knee.
    Hips,
    /// The wheeled base under the knee.
    Base,
    Head,
    UpperArm(Side),
    Forearm(Side),
    Hand(Side),
}

/// Number of shapes of the body.
pub const BODY_SHAPES: usize = 11;

/// The chest, torso frame: a vertical capsule between the hip joint (0.139 below the
/// torso origin) and the neck (0.1699 above), on the line between the shoulders'
/// x (-0.057) and the tablet's (0.084). Radius 0.10: the shoulder joints sit 0.15 out,
/// so an upper arm of radius 0.04 hanging at rest clears it by about 1 cm.
pub const CHEST: Shape = Shape::Capsule {
    a: Point3::new(-0.03, 0.0, -0.07),
    b: Point3::new(-0.03, 0.0, 0.10),
    radius: 0.10,
};

/// The tablet, torso frame: a bar across the chest through the URDF's Tablet frame
/// (0.0839 forward, 0.0625 up) covering a 10.1-inch screen (about 0.243 x 0.15 m, tilted
/// 30 degrees back), 0.12 to each side of the middle. The upper arms raised straight
/// forward pass its ends with about 5 mm to spare, the thin margin that lets that pose
/// through.
pub const TABLET: Shape = Shape::Capsule {
    a: Point3::new(0.084, -0.065, 0.0625),
    b: Point3::new(0.084, 0.065, 0.0625),
    radius: 0.055,
};

/// The hips and upper leg, torso frame: a vertical capsule from HipRoll (0.139 below the
/// torso origin) to KneePitch (0.486 below), radius 0.12; the hands hanging at rest
/// (0.18 out) clear it by about 2 cm. HipRoll, HipPitch and KneePitch are not driven
/// (NAOqi holds them near zero while gesturing), so it is fixed to the torso.
pub const HIPS: Shape = Shape::Capsule {
    a: Point3::new(0.0, 0.0, -0.139),
    b: Point3::new(0.0, 0.0, -0.486),
    radius: 0.12,
};

/// The base, torso frame: a sphere centred on the floor (base_footprint, 0.82 below the
/// torso origin) under the circle through the three bumpers (URDF: 0.129 forward and
/// 0.227 to each side, 0.251 back; centre 0.007 forward, radius 0.258), radius 0.30:
/// it holds the bumpers at their height and the 480 x 425 mm footprint.
pub const BASE: Shape = Shape::Sphere {
    centre: Point3::new(0.007, 0.0, -0.82),
    radius: 0.30,
};

/// The head, Head frame: a sphere on the Head link's centre of mass, radius 0.12 (its
/// front, middle and rear touch sensors on top of the shell are 0.10-0.11 from it, the
/// face camera 0.10).
pub const HEAD: Shape = Shape::Sphere {
    centre: Point3::new(0.00312, 0.0, 0.11152),
    radius: 0.12,
};

/// The left upper arm, LBicep frame: shoulder joint to elbow (LElbowYaw's origin), radius
/// 0.04 (Pepper's upper arm is about 8 cm thick).
pub const LEFT_UPPER_ARM: Shape = Shape::Capsule {
    a: Point3::new(0.0, 0.0, 0.0),
    b: Point3::new(0.1812, 0.015, 0.00013),
    radius: 0.04,
};

/// The left forearm, LForeArm frame: elbow to wrist (LWristYaw's origin), radius 0.04.
pub const LEFT_FOREARM: Shape = Shape::Capsule {
    a: Point3::new(0.0, 0.0, 0.0),
    b: Point3::new(0.15, 0.0, 0.0),
    radius: 0.04,
};

/// The left hand, l_wrist frame: from the palm (LHand's origin, 0.025) along the hand,
/// radius 0.045, reaching 0.145 from the wrist: the fingers' first joints sit 0.074 to
/// 0.087 out and 0.027 to 0.031 to each side, with three phalanges of 0.018 each; the
/// thumb's base is 0.041 off the axis and the back of the hand (HandTouchBack) 0.030.
pub const LEFT_HAND: Shape = Shape::Capsule {
    a: Point3::new(0.025, 0.0, 0.0),
    b: Point3::new(0.10, 0.0, 0.0),
    radius: 0.045,
};

/// Whether two parts are joined (their shapes overlap at the joint by construction, so a
/// collision check skips the pair).
pub fn adjacent(a: BodyPart, b: BodyPart) -> bool {
    use BodyPart::*;
    let joined = |x: BodyPart, y: BodyPart| match (x, y) {
        (Chest, Tablet | Hips | Head) | (Hips, Base) => true,
        (UpperArm(s), Forearm(t)) | (Forearm(s), Hand(t)) => s == t,
        _ => false,
    };
    joined(a, b) || joined(b, a)
}

/// Every part's shape in its own link's frame, with where `pose` (used as given) puts
/// that frame in the torso frame: what a collision library takes (shapes built once,
/// moved per pose). The torso's parts have the identity.
pub fn body_parts(pose: &[f32; PEPPER_JOINTS]) -> [(BodyPart, Shape, Isometry3<f64>); BODY_SHAPES] {
    let head = head_frame(
        pose[PepperJoint::HeadYaw.index()] as f64,
        pose[PepperJoint::HeadPitch.index()] as f64,
    );
    let arm = |side: Side| {
        let f = arm_frames(&ArmAngles::from_pose(pose, side), side);
        [
            (BodyPart::UpperArm(side), f.bicep),
            (BodyPart::Forearm(side), f.forearm),
            (BodyPart::Hand(side), f.wrist),
        ]
        .map(|(part, frame)| (part, local_shape(part), frame))
    };
    let [lu, lf, lh] = arm(Side::Left);
    let [ru, rf, rh] = arm(Side::Right);
    let torso = |part| (part, local_shape(part), Isometry3::identity());
    [
        torso(BodyPart::Chest),
        torso(BodyPart::Tablet),
        torso(BodyPart::Hips),
        torso(BodyPart::Base),
        (BodyPart::Head, HEAD, head),
        lu,
        lf,
        lh,
        ru,
        rf,
        rh,
    ]
}

/// A part's shape in its own link's frame (the torso's parts: in the torso frame).
pub fn local_shape(part: BodyPart) -> Shape {
    let side = |s: Shape, side: Side| match side {
        Side::Left => s,
        Side::Right => s.mirrored(),
    };
    match part {
        BodyPart::Chest => CHEST,
        BodyPart::Tablet => TABLET,
        BodyPart::Hips => HIPS,
        BodyPart::Base => BASE,
        BodyPart::Head => HEAD,
        BodyPart::UpperArm(s) => side(LEFT_UPPER_ARM, s),
        BodyPart::Forearm(s) => side(LEFT_FOREARM, s),
        BodyPart::Hand(s) => side(LEFT_HAND, s),
    }
}

/// Every shape of the body placed for `pose` (used as given), in the torso frame.
pub fn body_shapes(pose: &[f32; PEPPER_JOINTS]) -> [(BodyPart, Shape); BODY_SHAPES] {
    body_parts(pose).map(|(part, shape, frame)| (part, shape.transformed(&frame)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pepper::chain::arm_points;
    use crate::pepper::{mirror_pose, REST_POSE};
    use nalgebra::Vector3;

    /// Distance between the closest points of two segments (Ericson, Real-Time Collision
    /// Detection, 5.1.9).
    fn segment_distance(p1: Point3<f64>, q1: Point3<f64>, p2: Point3<f64>, q2: Point3<f64>) -> f64 {
        let (d1, d2, r) = (q1 - p1, q2 - p2, p1 - p2);
        let (a, e, f) = (d1.norm_squared(), d2.norm_squared(), d2.dot(&r));
        let eps = 1e-12;
        let (s, t) = if a <= eps && e <= eps {
            (0.0, 0.0)
        } else if a <= eps {
            (0.0, (f / e).clamp(0.0, 1.0))
        } else {
            let c = d1.dot(&r);
            if e <= eps {
                ((-c / a).clamp(0.0, 1.0), 0.0)
            } else {
                let b = d1.dot(&d2);
                let denom = a * e - b * b;
                let mut s = if denom > eps {
                    ((b * f - c * e) / denom).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let mut t = (b * s + f) / e;
                if t < 0.0 {
                    t = 0.0;
                    s = (-c / a).clamp(0.0, 1.0);
                } else if t > 1.0 {
                    t = 1.0;
                    s = ((b - c) / a).clamp(0.0, 1.0);
                }
                (s, t)
            }
        };
        ((p1 + d1 * s) - (p2 + d2 * t)).norm()
    }

    /// Gap between two shapes' surfaces (negative when they overlap).
    fn gap(x: &Shape, y: &Shape) -> f64 {
        let (a1, b1, r1) = x.segment();
        let (a2, b2, r2) = y.segment();
        segment_distance(a1, b1, a2, b2) - r1 - r2
    }

    fn shape(shapes: &[(BodyPart, Shape)], part: BodyPart) -> Shape {
        shapes.iter().find(|(p, _)| *p == part).unwrap().1
    }

    /// Pairs of parts whose shapes overlap, adjacent pairs left out.
    fn colliding(pose: &[f32; PEPPER_JOINTS]) -> Vec<(BodyPart, BodyPart, f64)> {
        let shapes = body_shapes(pose);
        let mut out = Vec::new();
        for (i, (p, x)) in shapes.iter().enumerate() {
            for (q, y) in &shapes[i + 1..] {
                let g = gap(x, y);
                if !adjacent(*p, *q) && g <= 0.0 {
                    out.push((*p, *q, g));
                }
            }
        }
        out
    }

    #[test]
    fn the_segment_distance_is_right_on_plain_cases() {
        let p = |x, y, z| Point3::new(x, y, z);
        // Crossing at right angles 1 apart; parallel and offset; a point and a segment.
        let d = segment_distance(
            p(-1.0, 0.0, 0.0),
            p(1.0, 0.0, 0.0),
            p(0.0, -1.0, 1.0),
            p(0.0, 1.0, 1.0),
        );
        assert!((d - 1.0).abs() < 1e-12);
        let d = segment_distance(
            p(0.0, 0.0, 0.0),
            p(1.0, 0.0, 0.0),
            p(2.0, 0.0, 0.0),
            p(3.0, 0.0, 0.0),
        );
        assert!((d - 1.0).abs() < 1e-12);
        let d = segment_distance(
            p(0.0, 0.0, 0.0),
            p(0.0, 0.0, 0.0),
            p(-1.0, 2.0, 0.0),
            p(1.0, 2.0, 0.0),
        );
        assert!((d - 2.0).abs() < 1e-12);
    }

    #[test]
    fn at_rest_no_two_parts_touch() {
        assert_eq!(colliding(&REST_POSE), vec![]);
        // And the arms are clear of the chest and the hips with room to spare.
        let shapes = body_shapes(&REST_POSE);
        for side in [Side::Left, Side::Right] {
            for part in [
                BodyPart::UpperArm(side),
                BodyPart::Forearm(side),
                BodyPart::Hand(side),
            ] {
                for body in [BodyPart::Chest, BodyPart::Tablet, BodyPart::Hips] {
                    let g = gap(&shape(&shapes, part), &shape(&shapes, body));
                    assert!(g > 0.005, "{part:?} and {body:?}: {g}");
                }
            }
        }
    }

    #[test]
    fn adjacent_parts_overlap_at_their_joint() {
        let shapes = body_shapes(&REST_POSE);
        for (i, (p, x)) in shapes.iter().enumerate() {
            for (q, y) in &shapes[i + 1..] {
                if adjacent(*p, *q) {
                    assert!(gap(x, y) < 0.0, "{p:?} and {q:?}");
                }
            }
        }
        assert!(adjacent(
            BodyPart::Hand(Side::Left),
            BodyPart::Forearm(Side::Left)
        ));
        assert!(!adjacent(
            BodyPart::Hand(Side::Left),
            BodyPart::Forearm(Side::Right)
        ));
    }

    #[test]
    fn arms_raised_straight_forward_pass_beside_the_tablet() {
        use PepperJoint::*;
        let mut pose = REST_POSE;
        for (j, v) in [
            (LShoulderPitch, 0.0),
            (LShoulderRoll, 0.00873),
            (LElbowYaw, 0.0),
            (LElbowRoll, -0.00873),
        ] {
            pose[j.index()] = v;
            pose[j.mirror().index()] = if j.mirror_flips_sign() { -v } else { v };
        }
        assert_eq!(colliding(&pose), vec![]);
    }

    #[test]
    fn a_forearm_bent_across_the_body_hits_the_chest() {
        use PepperJoint::*;
        // Arm down, elbow bent a right angle with no yaw: the forearm points inwards.
        let mut pose = REST_POSE;
        pose[LElbowYaw.index()] = 0.0;
        pose[LElbowRoll.index()] = -1.56;
        let hits = colliding(&pose);
        assert!(
            hits.iter()
                .any(|(p, q, _)| (*p, *q) == (BodyPart::Chest, BodyPart::Forearm(Side::Left))),
            "{hits:?}"
        );
        // The mirrored pose: the right forearm.
        let hits = colliding(&mirror_pose(&pose));
        assert!(hits
            .iter()
            .any(|(_, q, _)| *q == BodyPart::Forearm(Side::Right)
                || *q == BodyPart::Hand(Side::Right)));
    }

    #[test]
    fn shapes_follow_the_chain() {
        use PepperJoint::*;
        let mut pose = REST_POSE;
        pose[RShoulderPitch.index()] = -1.0;
        pose[RElbowRoll.index()] = 1.0;
        pose[HeadYaw.index()] = 0.8;
        let shapes = body_shapes(&pose);
        let rest = body_shapes(&REST_POSE);
        let p = arm_points(&ArmAngles::from_pose(&pose, Side::Right), Side::Right);
        let Shape::Capsule { a, b, .. } = shape(&shapes, BodyPart::Forearm(Side::Right)) else {
            panic!("a forearm is a capsule");
        };
        assert!((a - p.elbow).norm() < 1e-12 && (b - p.wrist).norm() < 1e-12);
        let Shape::Capsule { a, .. } = shape(&shapes, BodyPart::Hand(Side::Right)) else {
            panic!("a hand is a capsule");
        };
        assert!((a - p.hand).norm() < 1e-12);
        // What moved: the right arm and the head; not the left arm or the torso.
        let moved = |part| shape(&shapes, part) != shape(&rest, part);
        assert!(moved(BodyPart::UpperArm(Side::Right)) && moved(BodyPart::Head));
        assert!(!moved(BodyPart::Hand(Side::Left)) && !moved(BodyPart::Chest));
        // The right arm raised forward and up: its hand is well above the shoulder.
        let (_, hand, _) = shape(&shapes, BodyPart::Hand(Side::Right)).segment();
        assert!(hand.z > 0.2, "{hand:?}");
        // Mirror images: the left arm at the mirrored pose is the right one reflected.
        let mirrored = body_shapes(&mirror_pose(&pose));
        let (la, lb, _) = shape(&mirrored, BodyPart::Forearm(Side::Left)).segment();
        let reflect = |q: Point3<f64>| q.coords.component_mul(&Vector3::new(1.0, -1.0, 1.0));
        assert!((la.coords - reflect(p.elbow)).norm() < 1e-12);
        assert!((lb.coords - reflect(p.wrist)).norm() < 1e-12);
    }
}
