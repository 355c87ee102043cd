//! The `retarget` and `hands` nodes as processes of the real binary: skeletons (and
//! frames) in, poses (and hands) out, capture times carried through.

mod support;

use std::time::{Duration, Instant};

use gesticulate_runtime::bus::Bus;
use gesticulate_runtime::msg::{
    CameraHeader, DominantColour, Header, Intrinsics, PixelFormat, Skeleton,
};
use gesticulate_runtime::pepper::chain::{arm_points, ArmAngles, Side};
use gesticulate_runtime::pepper::PepperJoint;
use gesticulate_runtime::services::{self, Delivery};
use gesticulate_runtime::skeleton::SkeletonJoint;
use nalgebra::Vector3;
use support::spawn;

/// A person 2 m away, facing the sensor, left arm raised straight up, right arm down.
fn skeleton(capture_ns: u64) -> Skeleton {
    let mut s = Skeleton::untracked();
    s.tracked = 1;
    s.header.capture_ns = capture_ns;
    // The camera sits at the origin, level with the person's shoulders.
    let body = |f: f32, l: f32, u: f32| [2.0 - f, -l, u - 1.45];
    for (j, p) in [
        (SkeletonJoint::Head, body(0.0, 0.0, 1.65)),
        (SkeletonJoint::Neck, body(0.0, 0.0, 1.45)),
        (SkeletonJoint::Torso, body(0.0, 0.0, 1.15)),
        (SkeletonJoint::LeftShoulder, body(0.0, 0.18, 1.42)),
        (SkeletonJoint::LeftElbow, body(0.0, 0.18, 1.70)),
        (SkeletonJoint::LeftHand, body(0.0, 0.18, 1.96)),
        (SkeletonJoint::RightShoulder, body(0.0, -0.18, 1.42)),
        (SkeletonJoint::RightElbow, body(0.0, -0.18, 1.14)),
        (SkeletonJoint::RightHand, body(0.0, -0.18, 0.88)),
    ] {
        s.set_joint(j, Some(p), 1.0);
    }
    s
}

fn deadline() -> Instant {
    Instant::now() + Duration::from_secs(30)
}

#[test]
fn retarget_and_hands_nodes() {
    let (prefix, _graph) = support::graph("gret");
    let bus = Bus::on_graph(&prefix, "retargeter-test").unwrap();
    let mut skeletons = bus.publisher(&services::SKELETON).unwrap();
    let poses = bus.subscriber(&services::POSE, Delivery::Newest).unwrap();
    let hands = bus.subscriber(&services::HANDS, Delivery::Newest).unwrap();
    let mut frames = bus.frame_publisher(320 * 240 * 3).unwrap();
    let _retarget = spawn(&prefix, &["retarget"]);
    let _hands = spawn(&prefix, &["hands"]);

    // Poses: the capture time of the skeleton they come from, the arm raised.
    let capture = 1_000_000_007u64;
    let end = deadline();
    let pose = loop {
        assert!(Instant::now() < end, "no pose from the retarget node");
        skeletons.publish(skeleton(capture)).unwrap();
        std::thread::sleep(Duration::from_millis(30));
        if let Some(p) = poses.latest().unwrap() {
            if p.header.capture_ns == capture {
                break p;
            }
        }
    };
    let raised = pose.joints[PepperJoint::LShoulderPitch.index()];
    assert!(
        (raised + std::f32::consts::FRAC_PI_2).abs() < 0.05,
        "LShoulderPitch {raised}"
    );
    assert!(pose.joints[PepperJoint::RShoulderPitch.index()] > 1.5);

    // Hands: a green glove drawn where the skeleton's left hand projects.
    let k = Intrinsics::from_fov(320, 240, 60f32.to_radians());
    let s = skeleton(capture + 1);
    let at = k
        .project(s.position[SkeletonJoint::LeftHand.index()])
        .unwrap();
    let mut header = CameraHeader {
        header: Header::default(),
        width: 320,
        height: 240,
        stride: 960,
        pixel_format: PixelFormat::Bgr8 as u32,
        intrinsics: k,
    };
    let end = deadline();
    let seen = loop {
        assert!(Instant::now() < end, "no hands from the hands node");
        skeletons.publish(s).unwrap();
        std::thread::sleep(Duration::from_millis(20));
        header.header.capture_ns = 0;
        frames
            .publish(header, |bytes| {
                for i in 0..bytes.len() / 3 {
                    let (x, y) = ((i % 320) as f32, (i / 320) as f32);
                    let glove = (x - at[0]).abs() < 6.0 && (y - at[1]).abs() < 6.0;
                    bytes.put(if glove {
                        &[40, 170, 30]
                    } else {
                        &[120, 118, 115]
                    })?;
                }
                Ok(())
            })
            .unwrap();
        std::thread::sleep(Duration::from_millis(30));
        if let Some(h) = hands.latest().unwrap() {
            if h.header.capture_ns == capture + 1 && h.hands[0].confidence > 0.0 {
                break h;
            }
        }
    };
    let left = seen.hands[0];
    assert_eq!(DominantColour::from_u8(left.dominant), DominantColour::Palm);
    assert_eq!(left.palm_up, 1);
    assert!(left.wrist_yaw > 0.0);
    assert_eq!(seen.hands[1].confidence, 0.0, "no glove at the right hand");
}

/// A person 2 m away facing the sensor (level with their shoulders), both arms alike
/// and mirrored: upper arms hanging, forearms `forearm` (body frame: x forward, y the
/// person's left, z up; given for the left arm). Returns the skeleton and the body-frame
/// positions of the left and right hands.
fn glove_person(capture_ns: u64, forearm: [f32; 3]) -> (Skeleton, [[f32; 3]; 2]) {
    let n = (forearm[0].powi(2) + forearm[1].powi(2) + forearm[2].powi(2)).sqrt();
    let f = forearm.map(|v| v / n);
    let mut s = Skeleton::untracked();
    s.tracked = 1;
    s.header.capture_ns = capture_ns;
    let to_sensor = |p: [f32; 3]| [2.0 - p[0], -p[1], p[2] - 1.45];
    let mut hands = [[0.0; 3]; 2];
    let joints = [
        [
            SkeletonJoint::LeftShoulder,
            SkeletonJoint::LeftElbow,
            SkeletonJoint::LeftHand,
        ],
        [
            SkeletonJoint::RightShoulder,
            SkeletonJoint::RightElbow,
            SkeletonJoint::RightHand,
        ],
    ];
    for (i, (side, [sj, ej, hj])) in [1.0f32, -1.0].into_iter().zip(joints).enumerate() {
        let shoulder = [0.0, 0.18 * side, 1.42];
        let elbow = [0.0, 0.18 * side, 1.14];
        let hand = [
            elbow[0] + 0.26 * f[0],
            elbow[1] + 0.26 * f[1] * side,
            elbow[2] + 0.26 * f[2],
        ];
        hands[i] = hand;
        s.set_joint(sj, Some(to_sensor(shoulder)), 1.0);
        s.set_joint(ej, Some(to_sensor(elbow)), 1.0);
        s.set_joint(hj, Some(to_sensor(hand)), 1.0);
    }
    for (j, p) in [
        (SkeletonJoint::Head, [0.0, 0.0, 1.65]),
        (SkeletonJoint::Neck, [0.0, 0.0, 1.45]),
        (SkeletonJoint::Torso, [0.0, 0.0, 1.15]),
    ] {
        s.set_joint(j, Some(to_sensor(p)), 1.0);
    }
    (s, hands)
}

/// The robot's palm normals (its own FK, torso frame), left and right.
fn palm_normals(pose: &[f32; 14]) -> [Vector3<f64>; 2] {
    [Side::Left, Side::Right]
        .map(|side| -arm_points(&ArmAngles::from_pose(pose, side), side).hand_back)
}

/// The glove classifier and the retargeter (default method) as the real nodes, fed by
/// the synthetic camera showing both palms, then both backs, with the arms down (elbows
/// a little bent, so ElbowYaw is defined) and with the forearms forward. By the robot's
/// own forward kinematics its palms face the camera (arms down) or up (forearms
/// forward) when the person's palms are shown, and the other way when the backs are;
/// left and right mirror each other.
#[test]
fn gloves_turn_the_robots_palms_as_the_persons() {
    let (prefix, _graph) = support::graph("gglove");
    let bus = Bus::on_graph(&prefix, "glove-test").unwrap();
    let mut skeletons = bus.publisher(&services::SKELETON).unwrap();
    let poses = bus.subscriber(&services::POSE, Delivery::Newest).unwrap();
    let _retarget = spawn(&prefix, &["retarget"]);
    let _hands = spawn(&prefix, &["hands"]);
    let camera_body = Vector3::new(2.0, 0.0, 1.45);

    let arm_down = [0.35, 0.0, -1.0]; // about 20 degrees forward of hanging
    let forearm_forward = [1.0, 0.0, -0.1];
    let mut scenario = 0u64;
    for (palm_fraction, shown) in [("1", 1.0), ("0", -1.0)] {
        let camera = spawn(
            &prefix,
            &[
                "camera",
                "--source",
                "synthetic",
                "--palm-fraction",
                palm_fraction,
                "--width",
                "320",
                "--height",
                "240",
            ],
        );
        for (forearm, palm_up) in [(arm_down, false), (forearm_forward, true)] {
            scenario += 1;
            // Captures 2 s apart: an older scenario's hands are never paired with this one.
            let capture = scenario * 2_000_000_000;
            let (s, hand_positions) = glove_person(capture, forearm);
            let wanted = hand_positions.map(|h| {
                let towards = if palm_up {
                    Vector3::z()
                } else {
                    (camera_body - Vector3::new(h[0], h[1], h[2]).cast::<f64>()).normalize()
                };
                towards * shown
            });
            let end = deadline();
            let mut last = None;
            loop {
                assert!(
                    Instant::now() < end,
                    "scenario {scenario} (forearm {forearm:?}, shown {shown}): \
                     palms and their facing {last:?}, wanted {wanted:?}"
                );
                skeletons.publish(s).unwrap();
                std::thread::sleep(Duration::from_millis(40));
                let Some(p) = poses.latest().unwrap() else {
                    continue;
                };
                if p.header.capture_ns != capture {
                    continue;
                }
                let normals = palm_normals(&p.joints);
                let facing = [normals[0].dot(&wanted[0]), normals[1].dot(&wanted[1])];
                last = Some((normals, facing));
                if facing.iter().all(|d| *d > 0.8) {
                    let (l, r) = (normals[0], normals[1]);
                    let mirrored = Vector3::new(r.x, -r.y, r.z);
                    assert!(
                        (l - mirrored).norm() < 0.05,
                        "scenario {scenario}: {l:?} vs {r:?}"
                    );
                    break;
                }
            }
        }
        drop(camera);
    }
}
