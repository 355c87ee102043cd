//! Canonical human poses give the Pepper angles one expects, with both arm methods.

mod common;

use std::f32::consts::{FRAC_PI_2, FRAC_PI_6};

use common::*;
use gesticulate_retargeter::{ArmMethod, RetargetConfig, Retargeter};
use gesticulate_runtime::msg::Skeleton;
use gesticulate_runtime::pepper::chain::{self, ArmAngles, Side};
use gesticulate_runtime::pepper::{PepperJoint as J, PEPPER_JOINTS, REST_POSE};
use nalgebra::Point3;

const DOWN: [f32; 3] = [0.0, 0.0, -1.0];
const UP: [f32; 3] = [0.0, 0.0, 1.0];
const FORWARD: [f32; 3] = [1.0, 0.0, 0.0];
const OUT_LEFT: [f32; 3] = [0.0, 1.0, 0.0];
const IN_RIGHT: [f32; 3] = [0.0, -1.0, 0.0];

/// The default settings without the motion filter: these tests check what one frame
/// retargets to, not how the filter eases into it (`smoothing_is_on_by_default...` does).
fn unfiltered() -> RetargetConfig {
    let mut config = RetargetConfig::default();
    config.smoothing.enabled = false;
    config
}

fn run(method: ArmMethod, s: &Skeleton) -> [f32; PEPPER_JOINTS] {
    let mut r = Retargeter::new(RetargetConfig {
        arm_method: method,
        ..unfiltered()
    });
    r.retarget(s, None)
}

fn near(pose: &[f32; PEPPER_JOINTS], j: J, want: f32, tol: f32) {
    let got = pose[j.index()];
    assert!(
        (got - want).abs() <= tol,
        "{}: got {got}, want {want} +- {tol}",
        j.name()
    );
}

/// Angle (rad) between the robot's left upper arm / forearm and the wanted directions.
fn direction_errors(pose: &[f32; PEPPER_JOINTS], upper: [f32; 3], forearm: [f32; 3]) -> (f32, f32) {
    let p = chain::arm_points(&ArmAngles::from_pose(pose, Side::Left), Side::Left);
    let d = |a: Point3<f64>, b: Point3<f64>| {
        unit([
            (b[0] - a[0]) as f32,
            (b[1] - a[1]) as f32,
            (b[2] - a[2]) as f32,
        ])
    };
    let ang = |a: [f32; 3], b: [f32; 3]| {
        let b = unit(b);
        (a[0] * b[0] + a[1] * b[1] + a[2] * b[2])
            .clamp(-1.0, 1.0)
            .acos()
    };
    (
        ang(d(p.shoulder, p.elbow), upper),
        ang(d(p.elbow, p.wrist), forearm),
    )
}

fn assert_mirrored_sides(pose: &[f32; PEPPER_JOINTS]) {
    for (l, r) in [
        (J::LShoulderPitch, J::RShoulderPitch),
        (J::LShoulderRoll, J::RShoulderRoll),
        (J::LElbowYaw, J::RElbowYaw),
        (J::LElbowRoll, J::RElbowRoll),
    ] {
        let sign = if l == J::LShoulderPitch { 1.0 } else { -1.0 };
        assert!(
            (pose[l.index()] - sign * pose[r.index()]).abs() < 1e-4,
            "{} vs {}",
            l.name(),
            r.name()
        );
    }
}

#[test]
fn arms_hanging() {
    let s = symmetric(DOWN, DOWN);
    for method in [ArmMethod::Paper, ArmMethod::Geometric] {
        let p = run(method, &s);
        near(&p, J::LShoulderPitch, FRAC_PI_2, 0.03);
        // Straight down needs a roll a hair inside the body; the limit stops it at 0.0087.
        near(&p, J::LShoulderRoll, J::LShoulderRoll.limit().lower, 1e-6);
        assert!(
            p[J::LElbowRoll.index()] > -0.3,
            "{method:?}: nearly straight elbow"
        );
        assert_mirrored_sides(&p);
    }
    // The paper's ElbowYaw, measured about the upper arm, is undefined for a straight
    // arm: it holds (here the rest pose's value).
    near(
        &run(ArmMethod::Paper, &s),
        J::LElbowYaw,
        REST_POSE[J::LElbowYaw.index()],
        1e-6,
    );
    let g = run(ArmMethod::Geometric, &s);
    let (eu, ef) = direction_errors(&g, DOWN, DOWN);
    assert!(
        eu < 0.1 && ef < 0.1,
        "{eu} {ef}: within the roll limit's reach"
    );
}

#[test]
fn t_pose() {
    // Slightly forward of the side, so pitch is defined: pitch 0, roll ~ 80 degrees.
    let ten = 10f32.to_radians();
    let arm = [ten.sin(), ten.cos(), 0.0];
    let s = symmetric(arm, arm);
    let paper = run(ArmMethod::Paper, &s);
    near(&paper, J::LShoulderPitch, 0.0, 1e-4);
    near(&paper, J::LShoulderRoll, FRAC_PI_2 - ten, 1e-4);
    near(&paper, J::LElbowRoll, J::LElbowRoll.limit().upper, 1e-6);
    let geo = run(ArmMethod::Geometric, &s);
    near(&geo, J::LShoulderPitch, 0.0, 0.01);
    // The URDF's elbow sits 0.015 m outboard of the bicep axis: roll is that much less.
    near(&geo, J::LShoulderRoll, FRAC_PI_2 - ten - 0.0826, 0.01);
    let (eu, ef) = direction_errors(&geo, arm, arm);
    assert!(eu < 0.01 && ef < 0.01, "{eu} {ef}");
    assert_mirrored_sides(&geo);
    // Exactly to the side: roll at its reachable maximum, directions still matched.
    let s = symmetric(OUT_LEFT, OUT_LEFT);
    let geo = run(ArmMethod::Geometric, &s);
    assert!(geo[J::LShoulderRoll.index()] > 1.45);
    let (eu, ef) = direction_errors(&geo, OUT_LEFT, OUT_LEFT);
    assert!(eu < 0.01 && ef < 0.01, "{eu} {ef}");
    near(
        &run(ArmMethod::Paper, &s),
        J::LShoulderRoll,
        J::LShoulderRoll.limit().upper,
        1e-6,
    );
}

#[test]
fn arms_forward() {
    let s = symmetric(FORWARD, FORWARD);
    for method in [ArmMethod::Paper, ArmMethod::Geometric] {
        let p = run(method, &s);
        near(&p, J::LShoulderPitch, 0.0, 0.01);
        near(&p, J::LShoulderRoll, J::LShoulderRoll.limit().lower, 1e-6);
        assert_mirrored_sides(&p);
    }
    // The paper's ElbowYaw is undefined for a forearm with no lateral or vertical part:
    // it holds (here the rest pose's value).
    near(
        &run(ArmMethod::Paper, &s),
        J::LElbowYaw,
        REST_POSE[J::LElbowYaw.index()],
        1e-6,
    );
}

#[test]
fn arms_raised() {
    let s = symmetric(UP, UP);
    for method in [ArmMethod::Paper, ArmMethod::Geometric] {
        let p = run(method, &s);
        near(&p, J::LShoulderPitch, -FRAC_PI_2, 0.03);
        assert_mirrored_sides(&p);
    }
}

#[test]
fn elbow_bent_90_degrees() {
    // Upper arm down, forearm forward.
    let s = symmetric(DOWN, FORWARD);
    let geo = run(ArmMethod::Geometric, &s);
    near(&geo, J::LShoulderPitch, FRAC_PI_2, 0.03);
    near(&geo, J::LElbowYaw, -FRAC_PI_2, 0.1);
    // Pepper's elbow origin is bent 0.157 rad already: the roll is that much smaller.
    near(&geo, J::LElbowRoll, -(FRAC_PI_2 - 0.157), 0.1);
    let (eu, ef) = direction_errors(&geo, DOWN, FORWARD);
    assert!(eu < 0.1 && ef < 0.02, "{eu} {ef}");
    assert_mirrored_sides(&geo);
    let paper = run(ArmMethod::Paper, &s);
    near(&paper, J::LElbowRoll, J::LElbowRoll.limit().lower, 1e-6);
    // Upper arm down, forearm across the body: ElbowYaw 0 in both readings.
    let s = symmetric(DOWN, IN_RIGHT);
    for method in [ArmMethod::Paper, ArmMethod::Geometric] {
        let p = run(method, &s);
        near(&p, J::LElbowYaw, 0.0, 0.1);
        near(&p, J::LElbowRoll, J::LElbowRoll.limit().lower, 0.1);
    }
}

#[test]
fn arm_pointing_back_is_told_apart_by_both_methods() {
    let back_down = unit([-0.5, 0.0, -0.866]);
    let front_down = unit([0.5, 0.0, -0.866]);
    for method in [ArmMethod::Geometric, ArmMethod::Paper] {
        let back = run(method, &symmetric(back_down, back_down));
        let front = run(method, &symmetric(front_down, front_down));
        // Pointing back 30 degrees needs pitch 2.094, a hair past the limit (2.086).
        near(&back, J::LShoulderPitch, FRAC_PI_2 + FRAC_PI_6, 0.03);
        near(&front, J::LShoulderPitch, FRAC_PI_2 - FRAC_PI_6, 0.03);
    }
}

#[test]
fn head_bowed() {
    let a = 0.3f32;
    let s = person([DOWN, DOWN, DOWN, DOWN], [a.sin(), 0.0, a.cos()]);
    let p = run(ArmMethod::Geometric, &s);
    near(&p, J::HeadPitch, a, 1e-4);
    near(&p, J::HeadYaw, 0.0, 1e-6);
    // Looking up is negative.
    let s = person(
        [DOWN, DOWN, DOWN, DOWN],
        [-(0.2f32.sin()), 0.0, 0.2f32.cos()],
    );
    near(&run(ArmMethod::Geometric, &s), J::HeadPitch, -0.2, 1e-4);
}

#[test]
fn head_turned_by_orientation() {
    let mut s = symmetric(DOWN, DOWN);
    s.head_orientation = [0.5, 0.0, 0.0];
    let cfg = RetargetConfig {
        head_yaw_gain: 0.8,
        head_pitch_yaw_gain: 0.2,
        ..unfiltered()
    };
    let p = Retargeter::new(cfg).retarget(&s, None);
    near(&p, J::HeadYaw, 0.4, 1e-5);
    near(&p, J::HeadPitch, 0.08, 1e-5);
    // Without an orientation the default proxy holds yaw at 0.
    s.head_orientation = [f32::NAN; 3];
    let p = Retargeter::new(cfg).retarget(&s, None);
    near(&p, J::HeadYaw, 0.0, 1e-6);
}

#[test]
fn untracked_joints_hold_their_last_value() {
    let mut r = Retargeter::new(unfiltered());
    let first = r.retarget(&symmetric(FORWARD, FORWARD), None);
    let mut s = symmetric(DOWN, DOWN);
    s.set_joint(gesticulate_runtime::SkeletonJoint::LeftElbow, None, 0.0);
    let second = r.retarget(&s, None);
    for j in [
        J::LShoulderPitch,
        J::LShoulderRoll,
        J::LElbowYaw,
        J::LElbowRoll,
    ] {
        assert_eq!(second[j.index()], first[j.index()], "{}", j.name());
    }
    near(&second, J::RShoulderPitch, FRAC_PI_2, 0.03);
    // A frame with nobody in it holds everything.
    let third = r.retarget(&Skeleton::untracked(), None);
    assert_eq!(third, second);
    // Before any frame, the rest pose.
    let mut fresh = Retargeter::new(unfiltered());
    assert_eq!(fresh.retarget(&Skeleton::untracked(), None), REST_POSE);
}

#[test]
fn hand_opening_is_random_seeded_and_in_range() {
    let cfg = RetargetConfig {
        hand_opening_min: 0.3,
        hand_opening_max: 0.6,
        seed: 42,
        ..unfiltered()
    };
    let s = symmetric(DOWN, DOWN);
    let draws = |cfg: RetargetConfig| {
        let mut r = Retargeter::new(cfg);
        (0..50)
            .map(|_| r.retarget(&s, None)[J::LHand.index()])
            .collect::<Vec<_>>()
    };
    let a = draws(cfg);
    assert_eq!(a, draws(cfg), "same seed, same draws");
    assert_ne!(a, draws(RetargetConfig { seed: 7, ..cfg }));
    assert!(a.iter().all(|v| (0.3..=0.6).contains(v)));
    assert!(
        a.windows(2).any(|w| w[0] != w[1]),
        "a fresh value each frame"
    );
}

/// Where the back of the left hand faces for a yaw stated in the person's forearm link
/// (the meaning of a yaw on `gesticulate/hands`), body frame.
fn person_back(upper: [f32; 3], forearm: [f32; 3], yaw: f64) -> nalgebra::Vector3<f64> {
    use nalgebra::{UnitQuaternion, Vector3};
    let v = |a: [f32; 3]| Vector3::new(a[0] as f64, a[1] as f64, a[2] as f64);
    let link =
        chain::person_forearm_link(&v(upper), &v(forearm), &Vector3::y(), &Vector3::z()).unwrap();
    link * (UnitQuaternion::from_axis_angle(&Vector3::x_axis(), yaw) * Vector3::z())
}

#[test]
fn the_wrist_turns_the_back_of_the_hand_where_the_source_says() {
    use gesticulate_runtime::msg::{DominantColour, HandObservation, Hands};
    let bent = unit([0.3, 0.0, -1.0]);
    for (method, upper, forearm) in [
        (ArmMethod::Geometric, DOWN, FORWARD),
        (ArmMethod::Paper, DOWN, FORWARD),
        (ArmMethod::Geometric, DOWN, bent),
        (
            ArmMethod::Paper,
            unit([0.3, 0.0, -1.0]),
            unit([1.0, 0.3, 0.2]),
        ),
    ] {
        let s = symmetric(upper, forearm);
        let cfg = RetargetConfig {
            arm_method: method,
            ..unfiltered()
        };
        let mut r = Retargeter::new(cfg);
        // A twin without hands: the arm joints must not depend on the wrist.
        let mut twin = Retargeter::new(cfg);
        let plain = r.retarget(&s, None);
        twin.retarget(&s, None);
        let mut last = plain;
        for yaw in [-1.4, -0.5, 0.0, 0.8] {
            let seen = HandObservation {
                wrist_yaw: yaw as f32,
                confidence: 1.0,
                dominant: DominantColour::Palm as u8,
                ..Default::default()
            };
            let hands = Hands {
                hands: [seen, HandObservation::default()],
                ..Default::default()
            };
            let p = r.retarget(&s, Some(&hands));
            let without = twin.retarget(&s, None);
            let robot = chain::arm_points(&ArmAngles::from_pose(&p, Side::Left), Side::Left);
            let want = person_back(upper, forearm, yaw);
            // The robot's forearm is the person's (within the method's accuracy): its
            // back of the hand faces the same way about it.
            assert!(
                robot.hand_back.dot(&want) > 0.95,
                "{method:?} {yaw}: {:?} vs {want:?}",
                robot.hand_back
            );
            near(&p, J::RWristYaw, plain[J::RWristYaw.index()], 1e-6);
            for j in [
                J::LShoulderPitch,
                J::LShoulderRoll,
                J::LElbowYaw,
                J::LElbowRoll,
            ] {
                near(&p, j, without[j.index()], 1e-6);
            }
            last = p;
        }
        assert_ne!(last[J::LWristYaw.index()], plain[J::LWristYaw.index()]);
        // No hands: the yaw holds.
        let held = r.retarget(&s, None);
        near(&held, J::LWristYaw, last[J::LWristYaw.index()], 0.0);
    }
}

#[test]
fn smoothing_is_on_by_default_and_damps_jitter() {
    let a = symmetric(DOWN, FORWARD);
    let b = symmetric(unit([0.1, 0.0, -1.0]), FORWARD);
    let jitter = |cfg: RetargetConfig| {
        let mut r = Retargeter::new(cfg);
        let mut poses = Vec::new();
        for i in 0..60 {
            let mut s = if i % 2 == 0 { a } else { b };
            s.header.capture_ns = i * 33_333_333;
            poses.push(r.retarget(&s, None)[J::LShoulderPitch.index()]);
        }
        (poses[58] - poses[59]).abs()
    };
    let mut cfg = RetargetConfig::default();
    cfg.smoothing.enabled = false;
    let raw = jitter(cfg);
    let smooth = jitter(RetargetConfig::default());
    assert!(raw > 0.05, "{raw}");
    assert!(smooth < raw / 3.0, "{smooth} vs {raw}");
}

#[test]
fn mirror_mode_moves_the_robots_left_with_the_persons_right() {
    use gesticulate_runtime::msg::{HandObservation, Hands};
    use gesticulate_runtime::pepper::mirror_pose;
    // Left arm hanging with the forearm forward, right arm raised forward and out, head
    // turned to the person's left, a wrist yaw seen on the left hand only.
    let mut s = person(
        [
            DOWN,
            FORWARD,
            unit([0.6, -0.3, -0.3]),
            unit([0.5, -0.5, 0.3]),
        ],
        [0.1, 0.0, 1.0],
    );
    s.head_orientation = [0.4, 0.0, 0.0];
    let hands = Hands {
        hands: [
            HandObservation {
                wrist_yaw: 0.8,
                confidence: 1.0,
                ..Default::default()
            },
            HandObservation::default(),
        ],
        ..Default::default()
    };
    for method in [ArmMethod::Geometric, ArmMethod::Paper] {
        let cfg = RetargetConfig {
            arm_method: method,
            hand_opening_min: 0.5,
            hand_opening_max: 0.5,
            ..unfiltered()
        };
        let same = Retargeter::new(cfg).retarget(&s, Some(&hands));
        let mirrored = Retargeter::new(RetargetConfig {
            mirror: true,
            ..cfg
        })
        .retarget(&s, Some(&hands));
        let want = mirror_pose(&same);
        for j in J::ALL {
            near(&mirrored, j, want[j.index()], 2e-3);
        }
        // The robot's left does what the person's right does: it is raised.
        assert!(
            same[J::LShoulderPitch.index()] - mirrored[J::LShoulderPitch.index()] > 0.8,
            "{method:?}"
        );
        near(&mirrored, J::HeadYaw, -0.4, 1e-5);
        assert!((mirrored[J::RWristYaw.index()] + same[J::LWristYaw.index()]).abs() < 1e-3);
    }
}
