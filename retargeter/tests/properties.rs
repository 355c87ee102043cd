//! Property tests: limits over random skeletons, mirror symmetry, and the geometric
//! method inverting Pepper's forward kinematics.

mod common;

use common::*;
use gesticulate_retargeter::{ArmMethod, HeadYawProxy, RetargetConfig, Retargeter};
use gesticulate_runtime::msg::{HandObservation, Hands, Skeleton};
use gesticulate_runtime::pepper::chain::{self, ArmAngles, Side};
use gesticulate_runtime::pepper::{mirror_pose, PepperJoint, PEPPER_JOINTS};
use gesticulate_runtime::skeleton::SkeletonJoint;
use proptest::prelude::*;

fn inside_limits(pose: &[f32; PEPPER_JOINTS]) -> Result<(), TestCaseError> {
    for j in PepperJoint::ALL {
        let (v, l) = (pose[j.index()], j.limit());
        prop_assert!(
            v.is_finite() && v >= l.lower && v <= l.upper,
            "{} = {v}",
            j.name()
        );
    }
    Ok(())
}

fn any_value() -> impl Strategy<Value = f32> {
    prop_oneof![
        8 => -3.0f32..3.0,
        1 => Just(f32::NAN),
        1 => Just(0.0f32),
        1 => Just(1e30f32),
    ]
}

fn any_skeleton() -> impl Strategy<Value = Skeleton> {
    (
        proptest::collection::vec(
            (
                [any_value(), any_value(), any_value()],
                prop::bool::weighted(0.9),
            ),
            15,
        ),
        [any_value(), any_value(), any_value()],
        prop::bool::weighted(0.9),
    )
        .prop_map(|(joints, orientation, tracked)| {
            let mut s = Skeleton::untracked();
            s.tracked = tracked as u8;
            for (j, (p, ok)) in SkeletonJoint::ALL.into_iter().zip(joints) {
                // Bypass set_joint's checks on purpose: a source may send anything.
                s.position[j.index()] = p;
                s.confidence[j.index()] = if ok { 1.0 } else { 0.0 };
            }
            s.head_orientation = orientation;
            s
        })
}

fn any_hand() -> impl Strategy<Value = HandObservation> {
    (any_value(), 0.0f32..1.0, 0u8..4, 0u8..2).prop_map(|(yaw, confidence, dominant, palm_up)| {
        HandObservation {
            wrist_yaw: yaw,
            confidence,
            dominant,
            palm_up,
            ..Default::default()
        }
    })
}

fn any_config() -> impl Strategy<Value = RetargetConfig> {
    (
        prop_oneof![Just(ArmMethod::Paper), Just(ArmMethod::Geometric)],
        -3.0f32..3.0,
        -3.0f32..3.0,
        prop_oneof![Just(HeadYawProxy::Zero), Just(HeadYawProxy::Shoulders)],
        any::<bool>(),
        any::<u64>(),
    )
        .prop_map(|(arm_method, k1, k2, head_yaw_proxy, smooth, seed)| {
            let mut c = RetargetConfig {
                arm_method,
                head_yaw_gain: k1,
                head_pitch_yaw_gain: k2,
                head_yaw_proxy,
                hand_opening_min: -1.0,
                hand_opening_max: 2.0,
                seed,
                ..Default::default()
            };
            c.smoothing.enabled = smooth;
            c
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn limits_never_exceeded(
        config in any_config(),
        frames in proptest::collection::vec((any_skeleton(), proptest::option::of([any_hand(), any_hand()])), 1..6),
    ) {
        let mut r = Retargeter::new(config);
        for (s, hands) in frames {
            let hands = hands.map(|h| Hands { hands: h, ..Default::default() });
            inside_limits(&r.retarget(&s, hands.as_ref()))?;
        }
    }

    #[test]
    fn mirrored_skeleton_gives_mirrored_angles(
        method in prop_oneof![Just(ArmMethod::Paper), Just(ArmMethod::Geometric)],
        dirs in proptest::array::uniform4(proptest::array::uniform3(-1.0f32..1.0)),
        head in proptest::array::uniform3(-0.3f32..0.3),
        yaw in -1.0f32..1.0,
    ) {
        prop_assume!(dirs.iter().all(|d| d.iter().map(|v| v * v).sum::<f32>() > 0.05));
        let mut s = person(dirs, [head[0], head[1], 1.0]);
        s.head_orientation = [yaw, 0.0, 0.0];
        let cfg = RetargetConfig {
            arm_method: method,
            hand_opening_min: 0.5,
            hand_opening_max: 0.5,
            ..Default::default()
        };
        let a = Retargeter::new(cfg).retarget(&s, None);
        let b = Retargeter::new(cfg).retarget(&mirrored(&s), None);
        let m = mirror_pose(&a);
        for j in PepperJoint::ALL {
            prop_assert!((b[j.index()] - m[j.index()]).abs() < 2e-3, "{}: {} vs {}", j.name(), b[j.index()], m[j.index()]);
        }
    }

    /// Random reachable robot arm poses, turned into a human skeleton by forward
    /// kinematics and retargeted back, give the same upper-arm and forearm directions
    /// (and the same angles where they are unique).
    #[test]
    fn geometric_inverts_forward_kinematics(
        left in (-2.0f64..2.0, 0.05f64..1.35, -2.0f64..2.0, -1.5f64..-0.05),
        right in (-2.0f64..2.0, 0.05f64..1.35, -2.0f64..2.0, -1.5f64..-0.05),
    ) {
        let to_angles = |(p, r, y, e): (f64, f64, f64, f64)| ArmAngles {
            shoulder_pitch: p, shoulder_roll: r, elbow_yaw: y, elbow_roll: e, wrist_yaw: 0.0,
        };
        let (la, ra) = (to_angles(left), to_angles(right));
        let lp = chain::arm_points(&la, Side::Left);
        let rp = chain::arm_points(&ra, Side::Right);
        let f = |v: [f64; 3]| [v[0] as f32, v[1] as f32, v[2] as f32];
        let mid = [0.5 * (lp.shoulder[0] + rp.shoulder[0]), 0.0, 0.5 * (lp.shoulder[2] + rp.shoulder[2])];
        // The robot's torso frame is the person's body frame; stand them 1 m up.
        let lift = |p: [f64; 3]| f([p[0], p[1], p[2] + 1.0]);
        let points = [
            (SkeletonJoint::Head, lift([mid[0], 0.0, mid[2] + 0.25])),
            (SkeletonJoint::Neck, lift([mid[0], 0.0, mid[2] + 0.03])),
            (SkeletonJoint::Torso, lift([mid[0], 0.0, mid[2] - 0.3])),
            (SkeletonJoint::LeftShoulder, lift(lp.shoulder.into())),
            (SkeletonJoint::LeftElbow, lift(lp.elbow.into())),
            (SkeletonJoint::LeftHand, lift(lp.wrist.into())),
            (SkeletonJoint::RightShoulder, lift(rp.shoulder.into())),
            (SkeletonJoint::RightElbow, lift(rp.elbow.into())),
            (SkeletonJoint::RightHand, lift(rp.wrist.into())),
        ];
        let s = from_body_points(&points);
        // Held for a second: near a singular pose the yaw is blended in over frames.
        let mut r = Retargeter::new(RetargetConfig::default());
        let pose = (0..30).map(|_| r.retarget(&s, None)).last().unwrap();
        for (side, wanted, pts) in [(Side::Left, la, lp), (Side::Right, ra, rp)] {
            let got_angles = ArmAngles::from_pose(&pose, side);
            let got = chain::arm_points(&got_angles, side);
            let dir = |a: nalgebra::Point3<f64>, b: nalgebra::Point3<f64>| {
                let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
                let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                [d[0] / n, d[1] / n, d[2] / n]
            };
            let angle = |a: [f64; 3], b: [f64; 3]| (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]).clamp(-1.0, 1.0).acos();
            let upper = angle(dir(got.shoulder, got.elbow), dir(pts.shoulder, pts.elbow));
            let fore = angle(dir(got.elbow, got.wrist), dir(pts.elbow, pts.wrist));
            prop_assert!(upper < 2f64.to_radians() && fore < 2f64.to_radians(),
                "{side:?}: upper arm off by {upper}, forearm by {fore}; {wanted:?} -> {got_angles:?}");
            // Unique where the elbow is bent and the upper arm is off the pitch axis.
            let u = dir(pts.shoulder, pts.elbow);
            if wanted.elbow_roll < -0.15 && u[0].hypot(u[2]) > 0.1 {
                for (g, w) in [
                    (got_angles.shoulder_pitch, wanted.shoulder_pitch),
                    (got_angles.shoulder_roll, wanted.shoulder_roll),
                    (got_angles.elbow_yaw, wanted.elbow_yaw),
                    (got_angles.elbow_roll, wanted.elbow_roll),
                ] {
                    prop_assert!((g - w).abs() < 1e-3, "{side:?}: {wanted:?} -> {got_angles:?}");
                }
            }
        }
    }
}
