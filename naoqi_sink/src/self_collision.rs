//! Self-collision: whether a pose, or the motion from one command to the next, brings a
//! part of Pepper's body into another, and the nearest motion that does not.
//!
//! The body is `runtime::pepper::collision`'s capsules and spheres; the queries are
//! parry3d's, on parry shapes built once in each link's frame and moved per pose
//! (nalgebra's link frames converted to parry's glam poses here, at the boundary):
//! bounding spheres skip pairs far apart, and the gap of a near pair is parry's distance
//! between the two shapes' cores (a capsule's segment, a sphere's centre as a point) less
//! their radii, which is exact for capsules and spheres and keeps its sign when they
//! overlap (parry's own capsule contact needs its `alloc` feature and allocates; this does
//! neither). Checked pairs: every
//! pair not joined by construction ([`adjacent`]) of which one part moves: an arm against
//! the torso, the tablet, the hips, the base, the head; an arm against the other arm; the
//! hand against its own upper arm; the head against the torso's parts.
//!
//! A command is kept [`MARGIN_M`] clear. NAOqi moves each joint from one command to the
//! next (a keyframe's interpolation, a streamed target approached at the capped speed), so
//! the whole segment between them is checked, not its end: sampled by conservative
//! advancement, each step no longer than the pair's slack (or half the margin) allows, from
//! a bound of how far any point of a part moves per radian of each joint ([`reach`]).
//! Between samples, a pair clear at both ends therefore stays at least three quarters of
//! the margin apart, whatever the shapes do.
//!
//! A robot that starts with two parts closer than the margin may move only in ways that
//! bring no such pair closer than it was, and the pairs that overlap no deeper in all: its
//! way out is open, its way in is not.

use std::sync::LazyLock;

use gesticulate_runtime::pepper::collision::{adjacent, body_parts, BodyPart, Shape, BODY_SHAPES};
use gesticulate_runtime::pepper::PepperJoint;
use nalgebra::Isometry3;
use parry3d::bounding_volume::{BoundingSphere, BoundingVolume};
use parry3d::math::{Pose, Rotation, Vector};
use parry3d::query;
use parry3d::shape::{Ball, Capsule, Segment, Shape as ParryShape};

use crate::safety::JointPose;

/// How far apart every checked pair of parts is kept, metres. The shapes already enclose
/// the shell; this covers rounding and what NAOqi's interpolation does between samples,
/// and leaves the poses the robot takes close to its body (upper arms about 1 cm from the
/// chest at rest, arms raised forward about 5 mm from the tablet's ends) allowed.
pub const MARGIN_M: f32 = 0.003;

/// Pairs further apart than this are not measured exactly (their bounding spheres say they
/// are at least this far), metres.
const NEAR_M: f32 = 0.05;

/// Number of checked pairs of parts.
pub const PAIRS: usize = 44;

/// What moves a part: nothing (the torso's parts), the head, or one arm.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mover {
    Torso,
    Head,
    Arm(usize),
}

impl Mover {
    fn of(part: BodyPart) -> Mover {
        use gesticulate_runtime::pepper::chain::Side;
        match part {
            BodyPart::Chest | BodyPart::Tablet | BodyPart::Hips | BodyPart::Base => Mover::Torso,
            BodyPart::Head => Mover::Head,
            BodyPart::UpperArm(s) | BodyPart::Forearm(s) | BodyPart::Hand(s) => {
                Mover::Arm(usize::from(s == Side::Right))
            }
        }
    }

    /// Index into [`travel`]'s result.
    fn index(self) -> usize {
        match self {
            Mover::Torso => 0,
            Mover::Head => 1,
            Mover::Arm(k) => 2 + k,
        }
    }

    fn of_joint(joint: PepperJoint) -> Mover {
        match joint.index() {
            0 | 1 => Mover::Head,
            2..=7 => Mover::Arm(0),
            _ => Mover::Arm(1),
        }
    }
}

/// Farthest any point of the parts a joint moves lies from that joint's axis, metres (so
/// a turn of `d` radians moves no point more than `reach * d`), in any pose: the
/// shoulder's joints carry the whole arm (shoulder to elbow 0.182, elbow to wrist 0.15,
/// the hand's capsule to 0.10 past the wrist, radius 0.045: 0.477); the elbow's the
/// forearm and hand (0.295 plus the upper arm's 0.015 offset); WristYaw turns the hand
/// about its own axis (its radius); the head's joints the head's sphere (centre 0.112
/// from the neck, radius 0.12). The hand's opening moves no shape. A test checks these
/// against the chain.
pub fn reach(joint: PepperJoint) -> f32 {
    use PepperJoint::*;
    match joint {
        HeadYaw | HeadPitch => 0.24,
        LShoulderPitch | LShoulderRoll | RShoulderPitch | RShoulderRoll => 0.49,
        LElbowYaw | LElbowRoll | RElbowYaw | RElbowRoll => 0.32,
        LWristYaw | RWristYaw => 0.05,
        LHand | RHand => 0.0,
    }
}

/// One part as parry has it, in its link's frame: its core (a capsule's segment, a
/// sphere's centre as a ball of no radius, placed by `offset`), its radius, and its
/// bounding sphere.
struct Part {
    core: Core,
    offset: Pose,
    radius: f32,
    bound: BoundingSphere,
    mover: Mover,
}

enum Core {
    Point(Ball),
    Segment(Segment),
}

impl Core {
    fn as_shape(&self) -> &dyn ParryShape {
        match self {
            Core::Point(b) => b,
            Core::Segment(s) => s,
        }
    }
}

/// The body's parry shapes and the pairs checked, built once.
struct Body {
    parts: [Part; BODY_SHAPES],
    pairs: [(usize, usize); PAIRS],
}

fn vector(p: &nalgebra::Point3<f64>) -> Vector {
    Vector::new(p.x as f32, p.y as f32, p.z as f32)
}

/// A nalgebra rigid transform as parry's pose.
fn to_pose(t: &Isometry3<f64>) -> Pose {
    let q = t.rotation.quaternion();
    let v = &t.translation.vector;
    Pose::from_parts(
        Vector::new(v.x as f32, v.y as f32, v.z as f32),
        Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32),
    )
}

static BODY: LazyLock<Body> = LazyLock::new(|| {
    let placed = body_parts(&gesticulate_runtime::pepper::REST_POSE);
    let parts = placed.map(|(part, shape, _)| {
        let (core, offset, radius, whole): (Core, Pose, f32, Box<dyn ParryShape>) = match shape {
            Shape::Sphere { centre, radius } => (
                Core::Point(Ball::new(0.0)),
                Pose::from_translation(vector(&centre)),
                radius as f32,
                Box::new(Ball::new(radius as f32)),
            ),
            Shape::Capsule { a, b, radius } => (
                Core::Segment(Segment::new(vector(&a), vector(&b))),
                Pose::IDENTITY,
                radius as f32,
                Box::new(Capsule::new(vector(&a), vector(&b), radius as f32)),
            ),
        };
        Part {
            core,
            bound: whole.compute_bounding_sphere(&offset),
            offset,
            radius,
            mover: Mover::of(part),
        }
    });
    let mut pairs = [(0, 0); PAIRS];
    let mut n = 0;
    for i in 0..BODY_SHAPES {
        for j in i + 1..BODY_SHAPES {
            let moves = parts[i].mover != Mover::Torso || parts[j].mover != Mover::Torso;
            if moves && !adjacent(placed[i].0, placed[j].0) {
                pairs[n] = (i, j);
                n += 1;
            }
        }
    }
    assert_eq!(n, PAIRS, "the checked pairs of the body");
    Body { parts, pairs }
});

/// The gap between the surfaces of every checked pair at `pose` (negative: they overlap by
/// that much), metres; a pair further apart than 5 cm reads 5 cm.
pub type Gaps = [f32; PAIRS];

/// The gaps of every checked pair at `pose`.
pub fn gaps(pose: &JointPose) -> Gaps {
    let body = &*BODY;
    let placed = body_parts(pose);
    let frames: [Pose; BODY_SHAPES] = std::array::from_fn(|i| to_pose(&placed[i].2));
    let bounds: [BoundingSphere; BODY_SHAPES] =
        std::array::from_fn(|i| body.parts[i].bound.transform_by(&frames[i]));
    let mut out = [NEAR_M; PAIRS];
    for (g, &(i, j)) in out.iter_mut().zip(&body.pairs) {
        let (a, b) = (&body.parts[i], &body.parts[j]);
        if !bounds[i].loosened(NEAR_M).intersects(&bounds[j]) {
            continue;
        }
        // Points and segments are always measured; were one not, the pair counts as
        // overlapping (the safe reading).
        let cores = query::distance(
            &(frames[i] * a.offset),
            a.core.as_shape(),
            &(frames[j] * b.offset),
            b.core.as_shape(),
        )
        .map_or(f32::NEG_INFINITY, |d| d.distance);
        *g = (cores - a.radius - b.radius).min(NEAR_M);
    }
    out
}

/// The smallest gap between two parts of the body at `pose`, metres (negative: overlap).
pub fn clearance(pose: &JointPose) -> f32 {
    gaps(pose).into_iter().fold(NEAR_M, f32::min)
}

/// Whether two parts of the body overlap at `pose` (no margin).
pub fn collides(pose: &JointPose) -> bool {
    clearance(pose) < 0.0
}

/// The pair of parts of a gap in [`gaps`].
pub fn pair(k: usize) -> (BodyPart, BodyPart) {
    let placed = body_parts(&gesticulate_runtime::pepper::REST_POSE);
    let (i, j) = BODY.pairs[k];
    (placed[i].0, placed[j].0)
}

/// The pose `t` of the way from `from` to `to` (each joint between its two ends, `to`
/// itself at 1).
pub fn lerp(from: &JointPose, to: &JointPose, t: f32) -> JointPose {
    if t >= 1.0 {
        return *to;
    }
    std::array::from_fn(|i| {
        let (a, b) = (from[i], to[i]);
        (a + (b - a) * t).clamp(a.min(b), a.max(b))
    })
}

/// How far any point of the parts each mover carries can travel from `from` to `to`,
/// metres, by mover ([`Mover::index`]).
fn travel(from: &JointPose, to: &JointPose) -> [f32; 4] {
    let mut d = [0.0f32; 4];
    for joint in PepperJoint::ALL {
        let i = joint.index();
        d[Mover::of_joint(joint).index()] += (to[i] - from[i]).abs() * reach(joint);
    }
    d
}

/// Where the straight joint-space motion from `from` to `to` first brings a pair closer
/// than allowed: the fraction of the way of the first sample that does, or None when the
/// motion is safe. Allowed: [`MARGIN_M`] apart, or for a pair already closer at `from`
/// without touching, no closer than it was there; the pairs that overlap at `from` no
/// deeper in all (summed: one may sink a little while the others come out, the way out
/// of a pose inside the body). Holding still is always safe.
pub fn first_unsafe(from: &JointPose, to: &JointPose) -> Option<f32> {
    unsafe_stretch(from, to).map(|s| s.hit)
}

/// Where a motion goes wrong: the fraction of the way of the first sample that is not
/// safe, and of the last that was (0: the start).
#[derive(Debug, Clone, Copy)]
struct UnsafeStretch {
    last_safe: f32,
    hit: f32,
}

/// [`first_unsafe`], with the last safe sample before it: the motion to that sample is the
/// same samples again (a check of a prefix of the way takes steps of the same length, from
/// the same start), so stopping short needs to search only between the two.
fn unsafe_stretch(from: &JointPose, to: &JointPose) -> Option<UnsafeStretch> {
    let body = &*BODY;
    let d = travel(from, to);
    let relative: [f32; PAIRS] = std::array::from_fn(|k| {
        let (i, j) = body.pairs[k];
        d[body.parts[i].mover.index()] + d[body.parts[j].mover.index()]
    });
    if relative.iter().all(|&r| r <= 0.0) {
        return None;
    }
    let start = gaps(from);
    let floor = start.map(|g| g.min(MARGIN_M));
    let depth = overlap(&start, &start);
    let mut here = start;
    let mut t = 0.0f32;
    while t < 1.0 {
        // The longest step no pair can close its slack (at least half the margin) in.
        let step = (0..PAIRS)
            .filter(|&k| relative[k] > 0.0)
            .map(|k| (here[k] - floor[k]).max(MARGIN_M / 2.0) / relative[k])
            .fold(f32::INFINITY, f32::min);
        let last_safe = t;
        t = if t + step >= 1.0 { 1.0 } else { t + step };
        here = gaps(&lerp(from, to, t));
        let closer = (0..PAIRS).any(|k| start[k] >= 0.0 && here[k] < floor[k]);
        if closer || overlap(&start, &here) > depth {
            return Some(UnsafeStretch { last_safe, hit: t });
        }
    }
    None
}

/// How deep the pairs that overlap at `start` overlap in `here`, summed, metres.
fn overlap(start: &Gaps, here: &Gaps) -> f32 {
    start
        .iter()
        .zip(here)
        .filter(|(s, _)| **s < 0.0)
        .map(|(_, g)| (-g).max(0.0))
        .sum()
}

/// Whether the motion from `from` to `to` is safe ([`first_unsafe`]).
pub fn motion_is_safe(from: &JointPose, to: &JointPose) -> bool {
    first_unsafe(from, to).is_none()
}

/// Halvings of a fraction when looking for how far a motion may go: a thirty-second of the
/// stretch searched, which for stopping short is one step of the check (a few
/// millimetres of travel) and for the last move of a deflection a thirty-second of what
/// was left of one command's motion.
const BISECTIONS: u32 = 5;

/// The farthest pose along `a` to `b` (as [`lerp`]) that the motion from `from` may reach
/// safely, searched between the fractions `lo` (thought safe: checked, and 0 taken
/// instead when it is not; `a` itself must be reachable) and `hi` (known not).
fn farthest(from: &JointPose, a: &JointPose, b: &JointPose, lo: f32, mut hi: f32) -> JointPose {
    let mut lo = if lo > 0.0 && motion_is_safe(from, &lerp(a, b, lo)) {
        lo
    } else {
        0.0
    };
    for _ in 0..BISECTIONS {
        let mid = 0.5 * (lo + hi);
        if motion_is_safe(from, &lerp(a, b, mid)) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lerp(a, b, lo)
}

/// The command to send after `prev` instead of `wanted` (both inside the joint limits,
/// `wanted` within the velocity allowed from `prev`): `wanted` itself when the motion is
/// safe, else the nearest safe motion found: stop short along the way and hold, then
/// deflect (every joint that can still move all the way on its own does, in the order of
/// the pose, then the rest as far as it safely can). Hands open and close regardless (their
/// opening moves no shape). Every value lies between `prev`'s and `wanted`'s, so the limits
/// and speed `wanted` kept still hold. Returns the command and whether it differs from
/// `wanted`.
pub fn avoid(prev: &JointPose, wanted: &JointPose) -> (JointPose, bool) {
    let Some(stretch) = unsafe_stretch(prev, wanted) else {
        return (*wanted, false);
    };
    let mut from_prev = *prev;
    for hand in [PepperJoint::LHand, PepperJoint::RHand] {
        from_prev[hand.index()] = wanted[hand.index()];
    }
    // Stop short: as far along the way as is safe.
    let mut q = farthest(prev, &from_prev, wanted, stretch.last_safe, stretch.hit);
    // Deflect: each joint that still can goes the whole way.
    for joint in PepperJoint::ALL {
        let i = joint.index();
        if q[i].to_bits() == wanted[i].to_bits() {
            continue;
        }
        let mut r = q;
        r[i] = wanted[i];
        if motion_is_safe(prev, &r) {
            q = r;
        }
    }
    // And what is left, together, as far as it can (`wanted` itself is not safe).
    if q != *wanted {
        q = farthest(prev, &q, wanted, 0.0, 1.0);
    }
    (q, q != *wanted)
}

/// How far out each shoulder rolls, at least, on a detour of [`route`], rad: the upper
/// arm a hand's width from the chest and hips.
const DETOUR_SHOULDER_ROLL: f32 = 0.3;

/// `pose` with both elbows straight (as far as their limits let them): the forearm then
/// lies along the upper arm, so turning the elbow's yaw or the shoulder swings the hand
/// through no more than the arm's own width.
fn elbows_straight(pose: &JointPose) -> JointPose {
    let mut p = *pose;
    // Pepper's left ElbowRoll bends negative, the right positive: straight is the
    // limit nearest 0 on each side.
    p[PepperJoint::LElbowRoll.index()] = PepperJoint::LElbowRoll.limit().upper;
    p[PepperJoint::RElbowRoll.index()] = PepperJoint::RElbowRoll.limit().lower;
    p
}

/// `pose` with both upper arms rolled out from the body by at least
/// [`DETOUR_SHOULDER_ROLL`].
fn shoulders_out(pose: &JointPose) -> JointPose {
    let mut p = *pose;
    let (left, right) = (
        PepperJoint::LShoulderRoll.index(),
        PepperJoint::RShoulderRoll.index(),
    );
    p[left] = p[left].max(DETOUR_SHOULDER_ROLL);
    p[right] = p[right].min(-DETOUR_SHOULDER_ROLL);
    p
}

/// `pose` with the head where `head` has it.
fn head_as(pose: &JointPose, head: &JointPose) -> JointPose {
    let mut p = *pose;
    for joint in [PepperJoint::HeadYaw, PepperJoint::HeadPitch] {
        p[joint.index()] = head[joint.index()];
    }
    p
}

/// The poses to pass through, in order, on a way from `from` to `to` (`to` last, `from`
/// not included) that brings no two parts of the body together, each leg a straight
/// joint-space motion [`motion_is_safe`] allows. The straight way when it is safe; else a
/// detour: straighten the elbows, move the arms, bend them again, with the upper arms
/// rolled out from the body first if that is what it takes; the head moving with the
/// arms, or after them, or before them.
///
/// Why: [`avoid`] keeps each step safe by stopping short, so a straight move that passes
/// through the body (a hand turned through the hips on its way to rest, the elbow's yaw
/// swinging a bent forearm) ends short of where it was going, and the robot would stay
/// there. This is the way round. The head has its own turn because a head turned against
/// an arm raised beside it closes on that arm whichever way the arm goes, until the arm
/// has come away. When no detour is safe either, the straight way (the filter then does
/// what it can).
pub fn route(from: &JointPose, to: &JointPose) -> Vec<JointPose> {
    let straight_out = |p: &JointPose| shoulders_out(&elbows_straight(p));
    let arm_ways = [
        vec![*to],
        vec![elbows_straight(from), elbows_straight(to), *to],
        vec![
            shoulders_out(from),
            straight_out(from),
            straight_out(to),
            *to,
        ],
    ];
    arm_ways
        .into_iter()
        .flat_map(|legs| {
            let head_last = legs.iter().map(|p| head_as(p, from)).chain([*to]).collect();
            let head_first = std::iter::once(head_as(from, to))
                .chain(legs.iter().map(|p| head_as(p, to)))
                .collect();
            [legs, head_last, head_first]
        })
        .find(|legs: &Vec<JointPose>| {
            std::iter::once(from)
                .chain(legs.iter())
                .zip(legs.iter())
                .all(|(a, b)| motion_is_safe(a, b))
        })
        .unwrap_or_else(|| vec![*to])
}

#[cfg(test)]
mod tests {
    use super::*;
    use gesticulate_runtime::pepper::collision::body_shapes;
    use gesticulate_runtime::pepper::REST_POSE;
    use gesticulate_runtime::PEPPER_JOINTS;
    use proptest::prelude::*;

    #[test]
    fn the_rest_pose_is_clear_by_more_than_the_margin() {
        let g = gaps(&REST_POSE);
        for (k, g) in g.iter().enumerate() {
            assert!(*g > MARGIN_M, "{:?}: {g}", pair(k));
        }
        assert!(!collides(&REST_POSE));
    }

    #[test]
    fn holding_still_is_safe_even_inside_the_body() {
        let mut inside = REST_POSE;
        inside[PepperJoint::LElbowYaw.index()] = 0.0;
        inside[PepperJoint::LElbowRoll.index()] = -1.56;
        assert!(collides(&inside));
        assert!(motion_is_safe(&inside, &inside));
        assert_eq!(avoid(&inside, &inside), (inside, false));
    }

    #[test]
    fn a_head_turned_against_a_raised_arm_turns_on_its_own() {
        // Found by CI's proptest: the left arm straight up, the head turned hard right and
        // back, 7 mm from the upper arm. Head and arms moving together closed that gap
        // below the margin on every detour, so the move to rest stopped short.
        let from: JointPose = [
            -1.718, -0.706858, -2.08567, 0.3158, -2.08567, -1.56207, -1.82387, 0.02, -2.08567,
            -1.56207, -2.08567, 0.00872665, -1.82387, 0.02,
        ];
        assert!(clearance(&from) >= MARGIN_M);
        assert!(!motion_is_safe(&from, &REST_POSE));
        let legs = route(&from, &REST_POSE);
        assert_eq!(legs.last(), Some(&REST_POSE));
        let mut at = from;
        for leg in &legs {
            assert!(motion_is_safe(&at, leg), "{at:?} to {leg:?}");
            at = *leg;
        }
        // The head turns on a leg of its own, the arms held.
        let head_alone = std::iter::once(&from)
            .chain(&legs)
            .zip(&legs)
            .any(|(a, b)| (2..PEPPER_JOINTS).all(|i| a[i] == b[i]) && a[..2] != b[..2]);
        assert!(head_alone, "{legs:?}");
    }

    fn limits() -> impl Strategy<Value = JointPose> {
        let joint = |j: PepperJoint| j.limit().lower..=j.limit().upper;
        proptest::array::uniform14(0.0f32..1.0).prop_map(move |u| {
            std::array::from_fn(|i| {
                let l = joint(PepperJoint::ALL[i]);
                l.start() + (l.end() - l.start()) * u[i]
            })
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]

        #[test]
        fn no_point_moves_further_than_its_reach(pose in limits(), j in 0usize..PEPPER_JOINTS) {
            // A small turn of one joint: every shape's core moves at most reach x angle
            // less its radius (the radius is part of the reach).
            let joint = PepperJoint::ALL[j];
            let d = 1e-3f32;
            let mut moved = pose;
            moved[j] = (pose[j] + d).min(joint.limit().upper);
            let turn = (moved[j] - pose[j]) as f64;
            let before = body_shapes(&pose);
            let after = body_shapes(&moved);
            for ((_, s0), (_, s1)) in before.iter().zip(&after) {
                let (a0, b0, r) = s0.segment();
                let (a1, b1, _) = s1.segment();
                let most = (f64::from(reach(joint)) - r).max(0.0) * turn * 1.01 + 1e-9;
                prop_assert!((a1 - a0).norm() <= most, "{joint:?}: {} > {most}", (a1 - a0).norm());
                prop_assert!((b1 - b0).norm() <= most, "{joint:?}: {} > {most}", (b1 - b0).norm());
            }
        }
    }
}

/// An independent check for tests: the runtime's shapes placed in the torso frame
/// ([`body_shapes`](gesticulate_runtime::pepper::collision::body_shapes), not the link
/// frames the check above moves its shapes by), every pair not joined measured as whole
/// capsules and balls by parry's distance query (GJK, not the cores' distance), and the
/// motion between commands sampled on a fixed fine grid rather than by advancement.
#[cfg(test)]
pub mod independent {
    use gesticulate_runtime::pepper::collision::{adjacent, body_shapes, BodyPart, Shape};
    use parry3d::math::{Pose, Vector};
    use parry3d::query;
    use parry3d::shape::{Ball, Capsule, Shape as ParryShape};

    use super::{lerp, JointPose};

    fn v(p: &nalgebra::Point3<f64>) -> Vector {
        Vector::new(p.x as f32, p.y as f32, p.z as f32)
    }

    /// A part as a whole parry solid, placed in the torso frame.
    enum Solid {
        Ball(Pose, Ball),
        Capsule(Capsule),
    }

    impl Solid {
        fn of(shape: &Shape) -> Solid {
            match *shape {
                Shape::Sphere { centre, radius } => {
                    Solid::Ball(Pose::from_translation(v(&centre)), Ball::new(radius as f32))
                }
                Shape::Capsule { a, b, radius } => {
                    Solid::Capsule(Capsule::new(v(&a), v(&b), radius as f32))
                }
            }
        }

        fn placed(&self) -> (Pose, &dyn ParryShape) {
            match self {
                Solid::Ball(pose, ball) => (*pose, ball),
                Solid::Capsule(capsule) => (Pose::IDENTITY, capsule),
            }
        }
    }

    /// Gap of every pair of parts not joined, at `pose`: parry's distance between the
    /// whole capsules and balls (0 when they touch or overlap).
    pub fn gaps(pose: &JointPose) -> Vec<((BodyPart, BodyPart), f32)> {
        let shapes = body_shapes(pose);
        let solids: Vec<Solid> = shapes.iter().map(|(_, s)| Solid::of(s)).collect();
        let mut out = Vec::new();
        for (i, (p, _)) in shapes.iter().enumerate() {
            for (j, (q, _)) in shapes.iter().enumerate().skip(i + 1) {
                if adjacent(*p, *q) {
                    continue;
                }
                let ((p1, s1), (p2, s2)) = (solids[i].placed(), solids[j].placed());
                let d = query::distance(&p1, s1, &p2, s2)
                    .expect("parry measures balls and capsules")
                    .distance;
                out.push(((*p, *q), d));
            }
        }
        out
    }

    /// Whether two parts touch or overlap at `pose`.
    pub fn overlaps(pose: &JointPose) -> bool {
        gaps(pose).iter().any(|(_, g)| *g <= 0.0)
    }

    /// Poses on the straight joint-space motion from `from` to `to`, no joint turning more
    /// than 2 mrad between two of them (1 mm at the arm's full reach), `to` included,
    /// `from` not.
    pub fn along(from: &JointPose, to: &JointPose) -> Vec<JointPose> {
        let most = from
            .iter()
            .zip(to)
            .map(|(a, b)| (b - a).abs())
            .fold(0.0f32, f32::max);
        let n = (most / 0.002).ceil().max(1.0) as usize;
        (1..=n)
            .map(|k| lerp(from, to, k as f32 / n as f32))
            .collect()
    }

    /// What the commands sent one after the other from `start` do, measured at the
    /// commands and on [`along`]'s grid between them.
    pub struct Walk {
        /// Per pair, the smallest gap less what the filter allows (the margin, or the
        /// start's gap when smaller, less a quarter margin between samples), the least
        /// over pairs; negative means a pair came closer than allowed. A pair touching at
        /// the start is held to nothing here (its depth is not measured).
        pub worst: f32,
        /// The first pose where a pair came closer than allowed.
        pub first: Option<JointPose>,
        /// Poses where two parts touch or overlap.
        pub colliding: usize,
    }

    /// Walks the commands once, for every figure of [`Walk`].
    pub fn walk(start: &JointPose, commands: &[JointPose]) -> Walk {
        let allowed: Vec<f32> = gaps(start)
            .iter()
            .map(|(_, g)| {
                if *g <= 0.0 {
                    f32::NEG_INFINITY
                } else {
                    g.min(super::MARGIN_M) - super::MARGIN_M / 4.0 - 1e-5
                }
            })
            .collect();
        let mut out = Walk {
            worst: f32::INFINITY,
            first: None,
            colliding: 0,
        };
        let mut prev = *start;
        for c in commands {
            for q in along(&prev, c) {
                let gaps = gaps(&q);
                out.colliding += usize::from(gaps.iter().any(|(_, g)| *g <= 0.0));
                for ((_, g), a) in gaps.iter().zip(&allowed) {
                    out.worst = out.worst.min(g - a);
                    if g < a && out.first.is_none() {
                        out.first = Some(q);
                    }
                }
            }
            prev = *c;
        }
        out
    }

    /// [`Walk::worst`] and [`Walk::first`].
    pub fn worst(start: &JointPose, commands: &[JointPose]) -> (f32, Option<JointPose>) {
        let w = walk(start, commands);
        (w.worst, w.first)
    }

    /// [`Walk::colliding`].
    pub fn colliding_points(start: &JointPose, commands: &[JointPose]) -> usize {
        walk(start, commands).colliding
    }
}
