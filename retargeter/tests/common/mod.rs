//! Skeletons for tests: a person standing `DISTANCE` in front of the sensor, facing it,
//! described in their own body frame (x forward, y their left, z up).
#![allow(dead_code)]

use gesticulate_runtime::msg::Skeleton;
use gesticulate_runtime::skeleton::SkeletonJoint;

pub const DISTANCE: f32 = 2.5;
pub const UPPER_ARM: f32 = 0.28;
pub const FOREARM: f32 = 0.26;

/// A body-frame point in the skeleton (sensor) frame: forward is the sensor's -x, the
/// person's left the sensor's -y.
pub fn to_sensor(p: [f32; 3]) -> [f32; 3] {
    [DISTANCE - p[0], -p[1], p[2]]
}

pub fn unit(v: [f32; 3]) -> [f32; 3] {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    [v[0] / n, v[1] / n, v[2] / n]
}

fn along(from: [f32; 3], dir: [f32; 3], len: f32) -> [f32; 3] {
    let d = unit(dir);
    [
        from[0] + d[0] * len,
        from[1] + d[1] * len,
        from[2] + d[2] * len,
    ]
}

/// Body-frame points of a standing person, arms given as directions (body frame):
/// (left upper arm, left forearm, right upper arm, right forearm), and the neck-to-head
/// direction.
pub fn person(arms: [[f32; 3]; 4], head_dir: [f32; 3]) -> Skeleton {
    let ls = [0.0, 0.18, 1.42];
    let rs = [0.0, -0.18, 1.42];
    let neck = [0.0, 0.0, 1.45];
    let le = along(ls, arms[0], UPPER_ARM);
    let re = along(rs, arms[2], UPPER_ARM);
    let points = [
        (SkeletonJoint::Head, along(neck, head_dir, 0.2)),
        (SkeletonJoint::Neck, neck),
        (SkeletonJoint::Torso, [0.0, 0.0, 1.15]),
        (SkeletonJoint::LeftShoulder, ls),
        (SkeletonJoint::LeftElbow, le),
        (SkeletonJoint::LeftHand, along(le, arms[1], FOREARM)),
        (SkeletonJoint::RightShoulder, rs),
        (SkeletonJoint::RightElbow, re),
        (SkeletonJoint::RightHand, along(re, arms[3], FOREARM)),
        (SkeletonJoint::LeftHip, [0.0, 0.1, 0.95]),
        (SkeletonJoint::LeftKnee, [0.0, 0.1, 0.5]),
        (SkeletonJoint::LeftFoot, [0.0, 0.1, 0.05]),
        (SkeletonJoint::RightHip, [0.0, -0.1, 0.95]),
        (SkeletonJoint::RightKnee, [0.0, -0.1, 0.5]),
        (SkeletonJoint::RightFoot, [0.0, -0.1, 0.05]),
    ];
    from_body_points(&points)
}

/// A tracked skeleton from body-frame points.
pub fn from_body_points(points: &[(SkeletonJoint, [f32; 3])]) -> Skeleton {
    let mut s = Skeleton::untracked();
    s.tracked = 1;
    for (j, p) in points {
        s.set_joint(*j, Some(to_sensor(*p)), 1.0);
    }
    s
}

/// Both arms the same way, the right one mirrored (body-frame y negated).
pub fn symmetric(upper: [f32; 3], forearm: [f32; 3]) -> Skeleton {
    let m = |v: [f32; 3]| [v[0], -v[1], v[2]];
    person([upper, forearm, m(upper), m(forearm)], [0.0, 0.0, 1.0])
}

/// The skeleton seen in a mirror: left and right swapped, y negated, head yaw and roll
/// negated (the retargeter's own mirror mode).
pub fn mirrored(s: &Skeleton) -> Skeleton {
    gesticulate_retargeter::mirror::mirrored_skeleton(s)
}
