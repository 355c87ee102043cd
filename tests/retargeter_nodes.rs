//! The `retarget` and `hands` nodes as processes of the real binary: skeletons (and
//! frames) in, poses (and hands) out, capture times carried through.

mod support;

use std::time::{Duration, Instant};

use gesticulate_runtime::bus::Bus;
use gesticulate_runtime::msg::{
    CameraHeader, DominantColour, Header, Intrinsics, PixelFormat, Skeleton,
};
use gesticulate_runtime::pepper::PepperJoint;
use gesticulate_runtime::services::{self, Delivery};
use gesticulate_runtime::skeleton::SkeletonJoint;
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
