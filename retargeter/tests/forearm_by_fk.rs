//! The arms judged by where they point, not by formula: Pepper's own forward kinematics
//! (`runtime::pepper::chain`) of the retargeted angles against the person's limbs, for
//! beat poses (upper arm near hanging, forearm anywhere the robot reaches in front of
//! the body), and the joints' continuity as the hand sweeps through elbow height.

mod common;

use common::*;
use gesticulate_retargeter::{ArmMethod, RetargetConfig, Retargeter};
use gesticulate_runtime::msg::Skeleton;
use gesticulate_runtime::pepper::chain::{self, ArmAngles, ArmPoints, Side};
use gesticulate_runtime::pepper::{PepperJoint as J, PEPPER_JOINTS};
use gesticulate_runtime::skeleton::SkeletonJoint;
use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const CASES: usize = 200;
/// Beat poses: the upper arm within this of hanging.
const BEAT_UPPER_ARM_DEG: f64 = 35.0;

fn direction(a: Point3<f64>, b: Point3<f64>) -> Vector3<f64> {
    (b - a).normalize()
}

fn degrees_between(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.cross(b).norm().atan2(a.dot(b)).to_degrees()
}

/// A person whose arms are where Pepper's arms are at `left` and `right` (the robot's
/// torso frame is the person's body frame), standing 1 m up.
fn person_from_robot(left: &ArmPoints, right: &ArmPoints) -> Skeleton {
    let f = |p: Point3<f64>| [p.x as f32, p.y as f32, p.z as f32 + 1.0];
    let mid = nalgebra::center(&left.shoulder, &right.shoulder);
    let at = |dz: f64| f(Point3::new(mid.x, 0.0, mid.z + dz));
    from_body_points(&[
        (SkeletonJoint::Head, at(0.25)),
        (SkeletonJoint::Neck, at(0.03)),
        (SkeletonJoint::Torso, at(-0.3)),
        (SkeletonJoint::LeftShoulder, f(left.shoulder)),
        (SkeletonJoint::LeftElbow, f(left.elbow)),
        (SkeletonJoint::LeftHand, f(left.wrist)),
        (SkeletonJoint::RightShoulder, f(right.shoulder)),
        (SkeletonJoint::RightElbow, f(right.elbow)),
        (SkeletonJoint::RightHand, f(right.wrist)),
    ])
}

/// A random reachable beat pose of one arm, left arm's signs: upper arm within
/// [`BEAT_UPPER_ARM_DEG`] of hanging, the hand in front of the shoulders' plane. With
/// `sagittal`, ShoulderRoll stays at its lower limit: the upper arm as near the
/// sagittal plane as Pepper's arm hangs (the URDF's elbow sits 0.015 m outboard, so
/// about 5 degrees out of it).
fn beat_pose(rng: &mut ChaCha8Rng, side: Side, sagittal: bool) -> (ArmAngles, ArmPoints) {
    let range = |j: J| {
        let l = j.limit();
        (l.lower as f64, l.upper as f64)
    };
    loop {
        let (roll_lo, _) = range(J::LShoulderRoll);
        let (yaw_lo, yaw_hi) = range(J::LElbowYaw);
        let (eroll_lo, eroll_hi) = range(J::LElbowRoll);
        let spread = BEAT_UPPER_ARM_DEG.to_radians();
        let a = ArmAngles {
            shoulder_pitch: std::f64::consts::FRAC_PI_2 + rng.random_range(-spread..spread),
            shoulder_roll: if sagittal {
                roll_lo
            } else {
                rng.random_range(roll_lo..spread)
            },
            elbow_yaw: rng.random_range(yaw_lo..yaw_hi),
            elbow_roll: rng.random_range(eroll_lo..eroll_hi),
            wrist_yaw: 0.0,
        };
        let p = chain::arm_points(&a, side);
        let hanging = degrees_between(&direction(p.shoulder, p.elbow), &-Vector3::z());
        if hanging <= BEAT_UPPER_ARM_DEG && p.wrist.x > p.shoulder.x {
            return (a, p);
        }
    }
}

/// The worst forearm error (degrees) of `method` over [`CASES`] beat poses a side, each
/// held for a second at 30 Hz (near a singular pose the angle is blended in over frames).
fn worst_forearm_error(method: ArmMethod, sagittal: bool, seed: u64) -> [f64; 2] {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut worst = [0f64; 2];
    for _ in 0..CASES {
        let (_, lp) = beat_pose(&mut rng, Side::Left, sagittal);
        let (_, rp) = beat_pose(&mut rng, Side::Right, sagittal);
        let s = person_from_robot(&lp, &rp);
        let mut r = Retargeter::new(RetargetConfig {
            arm_method: method,
            ..Default::default()
        });
        let pose = (0..30).map(|_| r.retarget(&s, None)).last().unwrap();
        for (i, (side, person)) in [(Side::Left, lp), (Side::Right, rp)]
            .into_iter()
            .enumerate()
        {
            let robot = chain::arm_points(&ArmAngles::from_pose(&pose, side), side);
            let e = degrees_between(
                &direction(robot.elbow, robot.wrist),
                &direction(person.elbow, person.wrist),
            );
            worst[i] = worst[i].max(e);
        }
    }
    worst
}

#[test]
fn geometric_puts_the_forearm_within_5_degrees_in_beat_poses() {
    let worst = worst_forearm_error(ArmMethod::Geometric, false, 14);
    eprintln!("geometric: worst forearm error left, right {worst:?} degrees");
    assert!(
        worst.iter().all(|e| *e < 5.0),
        "worst left, right: {worst:?}"
    );
}

#[test]
fn paper_puts_the_forearm_within_25_degrees_with_the_upper_arm_sagittal() {
    let worst = worst_forearm_error(ArmMethod::Paper, true, 15);
    eprintln!("paper: worst forearm error left, right {worst:?} degrees");
    assert!(
        worst.iter().all(|e| *e < 25.0),
        "worst left, right: {worst:?}"
    );
}

/// Arm joints of both sides, in pose order.
const ARM_JOINTS: [J; 10] = [
    J::LShoulderPitch,
    J::LShoulderRoll,
    J::LElbowYaw,
    J::LElbowRoll,
    J::LWristYaw,
    J::RShoulderPitch,
    J::RShoulderRoll,
    J::RElbowYaw,
    J::RElbowRoll,
    J::RWristYaw,
];

fn largest_step(poses: &[[f32; PEPPER_JOINTS]]) -> (f32, &'static str) {
    let mut worst = (0f32, "");
    for w in poses.windows(2) {
        for j in ARM_JOINTS {
            let step = (w[1][j.index()] - w[0][j.index()]).abs();
            if step > worst.0 {
                worst = (step, j.name());
            }
        }
    }
    worst
}

#[test]
fn the_hand_swept_through_elbow_height_moves_every_arm_joint_smoothly() {
    let deg = |d: f64| d.to_radians();
    let dir = |elevation: f64, azimuth_out: f64| {
        let (e, a) = (deg(elevation), deg(azimuth_out));
        [
            (e.cos() * a.cos()) as f32,
            (e.cos() * a.sin()) as f32,
            e.sin() as f32,
        ]
    };
    // Upper arms hanging, a little forward, back or out; forearms swept from 50 degrees
    // below the elbow to 50 above in 1 degree steps, straight ahead, across the body
    // and a little out (left arm's view; the right is its mirror image).
    let uppers = [
        unit([0.0, 0.0, -1.0]),
        unit([0.26, 0.0, -0.97]),
        unit([-0.17, 0.0, -0.98]),
        unit([0.0, 0.17, -0.98]),
    ];
    for method in [ArmMethod::Geometric, ArmMethod::Paper] {
        let mut largest = (0f32, "");
        for upper in uppers {
            for azimuth in [-40.0, -20.0, 0.0, 20.0] {
                let mut r = Retargeter::new(RetargetConfig {
                    arm_method: method,
                    ..Default::default()
                });
                let poses: Vec<_> = (-50..=50)
                    .map(|e| r.retarget(&symmetric(upper, dir(e as f64, azimuth)), None))
                    .collect();
                // The first pose comes from the rest pose; the sweep starts after it.
                let (step, joint) = largest_step(&poses[1..]);
                if step > largest.0 {
                    largest = (step, joint);
                }
                assert!(
                    step <= 0.2,
                    "{method:?}, upper arm {upper:?}, azimuth {azimuth}: {joint} steps {step} rad"
                );
            }
        }
        eprintln!("{method:?}: largest step {} rad ({})", largest.0, largest.1);
    }
}
