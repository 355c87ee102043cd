//! Imitation as a mirror (`[retarget] mirror`): the person seen in a mirror, so the
//! robot's left follows the person's right. Mirroring the input rather than the output
//! keeps every rule of the retargeter (holds, singularities, the wrist through the
//! chain) as it is for a same-side person.

use gesticulate_runtime::msg::{Hands, Skeleton};
use gesticulate_runtime::skeleton::SkeletonJoint;

/// The skeleton reflected across the sensor's x-z plane (y negated), its left and right
/// joints swapped, the head's yaw and roll negated: the person's mirror image, whose
/// left arm does what the person's right does.
pub fn mirrored_skeleton(s: &Skeleton) -> Skeleton {
    let mut m = *s;
    for j in SkeletonJoint::ALL {
        let (from, to) = (j.index(), j.mirror().index());
        let p = s.position[from];
        m.position[to] = [p[0], -p[1], p[2]];
        m.confidence[to] = s.confidence[from];
        m.pixel[to] = s.pixel[from];
    }
    let [yaw, pitch, roll] = s.head_orientation;
    m.head_orientation = [-yaw, pitch, -roll];
    m
}

/// The hands of [`mirrored_skeleton`]: swapped, each wrist yaw negated (it is in its own
/// joint's signs, and the two wrists' signs are mirror images).
pub fn mirrored_hands(h: &Hands) -> Hands {
    let mut m = *h;
    m.hands = [h.hands[1], h.hands[0]];
    for o in &mut m.hands {
        o.wrist_yaw = -o.wrist_yaw;
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use gesticulate_runtime::msg::HandObservation;

    #[test]
    fn mirroring_twice_is_the_identity() {
        let mut s = Skeleton::untracked();
        s.tracked = 1;
        s.set_joint(SkeletonJoint::LeftHand, Some([2.0, -0.3, 0.1]), 0.8);
        s.head_orientation = [0.4, 0.1, -0.2];
        let m = mirrored_skeleton(&s);
        assert_eq!(m.joint(SkeletonJoint::RightHand), Some([2.0, 0.3, 0.1]));
        assert_eq!(m.joint(SkeletonJoint::LeftHand), None);
        assert_eq!(m.head_orientation, [-0.4, 0.1, 0.2]);
        // Untracked joints are NaN, which no == matches: compare what prints.
        assert_eq!(format!("{:?}", mirrored_skeleton(&m)), format!("{s:?}"));
        let h = Hands {
            hands: [
                HandObservation {
                    wrist_yaw: 0.7,
                    confidence: 1.0,
                    ..Default::default()
                },
                HandObservation::default(),
            ],
            ..Default::default()
        };
        let mh = mirrored_hands(&h);
        assert_eq!(mh.hands[1].wrist_yaw, -0.7);
        assert_eq!(mh.hands[0].confidence, 0.0);
        assert_eq!(mirrored_hands(&mh), h);
    }
}
