//! The hand-colour classifier of the paper (section 3.1, eq. 5): the person wears gloves,
//! green on the palm and red on the back; the share of each colour in a window around
//! the hand's image position tells how far the wrist is turned.
//!
//! OpenCV does the image work: HSV conversion, `inRange` thresholds and `countNonZero`.
//! The counts say how squarely the palm or the back faces the camera (eq. 5,
//! [`palm_facing_from_counts`]); with the skeleton's arm, Pepper's chain turns that into
//! the wrist yaw that points the palm the same way ([`left_wrist_yaw_for_glove`]), so
//! `gesticulate/hands` carries joint values in the frame of the person's forearm and the
//! retargeter re-solves them for the forearm the robot really has. [`node`] binds it to the bus; [`config`] holds the
//! `[hands]` section. (The markerless source's glove-free hands are
//! [`crate::camera_pose::hands`].)

pub mod config;
pub mod node;

// `cvcore`, not `core`: iceoryx2's `ZeroCopySend` derive expands to `core::any`, which a
// `use opencv::core` in scope would capture.
use opencv::core as cvcore;
use opencv::core::{Mat, MatTrait, MatTraitConst};
use opencv::imgproc;

use gesticulate_runtime::msg::{DominantColour, HandObservation, Hands, Intrinsics, Skeleton};
use gesticulate_runtime::pepper::{chain, clamp_joint, PepperJoint};
use gesticulate_runtime::skeleton::SkeletonJoint;
use nalgebra::Vector3;

pub use crate::image::{BgrView, ImageError};
pub use config::{GloveConfig, HsvRange};

/// How squarely the palm faces the camera, from the window's colour counts: the
/// paper's `eq:hands` read as a physical quantity. With `max` the pixel count of the
/// outstanding colour and `n` the normalising constant N, +max/N when the palm
/// outstands (a tie goes to the palm) and -max/N when the back does, capped to [-1, 1]:
/// +1 the palm squarely to the camera, -1 the back, 0 edge-on. That is the paper's sign
/// convention (positive with the palm shown); its back branch, (max - N)/N, is 0 for the
/// back squarely shown and is read as -max/N, so that both ends are the squarely shown
/// sides. The paper's scale by maxWγ is left to the chain: the angle between the palm
/// and the camera is acos of this ([`left_wrist_yaw_for_glove`]). No colour at all (or N
/// not positive) gives (0, None).
pub fn palm_facing_from_counts(palm: u32, back: u32, n: f32) -> (f32, DominantColour) {
    let usable_n = n > 0.0 && n.is_finite();
    if (palm == 0 && back == 0) || !usable_n {
        return (0.0, DominantColour::None);
    }
    if palm >= back {
        ((palm as f32 / n).min(1.0), DominantColour::Palm)
    } else {
        (-(back as f32 / n).min(1.0), DominantColour::Back)
    }
}

/// [`palm_facing_from_counts`] of an observation [`classify_hand`] made with `cfg`.
pub fn palm_facing(obs: &HandObservation, cfg: &GloveConfig) -> f32 {
    let n = cfg.full_fraction * obs.window_area as f32;
    palm_facing_from_counts(obs.palm_pixels, obs.back_pixels, n).0
}

/// A person's left arm (or a right one mirrored into a left) in the sensor's frame, the
/// camera at the origin, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GloveArm {
    pub shoulder: Vector3<f64>,
    /// The other shoulder: the shoulders' line gives "outward".
    pub other_shoulder: Vector3<f64>,
    pub elbow: Vector3<f64>,
    pub hand: Vector3<f64>,
}

impl GloveArm {
    /// One arm of a skeleton, as a left arm (the right one mirrored); `None` when a joint
    /// is missing.
    pub fn from_skeleton(s: &Skeleton, right: bool) -> Option<Self> {
        use SkeletonJoint::*;
        let (sh, other, el, ha) = if right {
            (RightShoulder, LeftShoulder, RightElbow, RightHand)
        } else {
            (LeftShoulder, RightShoulder, LeftElbow, LeftHand)
        };
        let get = |j| {
            s.joint(j).map(|p| {
                let v = Vector3::from(p).cast::<f64>();
                if right {
                    chain::mirror_y(&v)
                } else {
                    v
                }
            })
        };
        Some(Self {
            shoulder: get(sh)?,
            other_shoulder: get(other)?,
            elbow: get(el)?,
            hand: get(ha)?,
        })
    }
}

/// The LWristYaw, in the frame of the person's forearm ([`chain::person_forearm_link`],
/// the meaning of a yaw on `gesticulate/hands`), that turns the palm the way the glove
/// says it faces: at acos(`facing`) from the direction to the camera, about the forearm
/// (of the two ways round, the one nearer the wrist's middle); with `palm_up` (only palm
/// colour seen), up, as far as the forearm leaves "up" room (a hanging forearm cannot
/// turn its palm up; there it stays towards the camera). So the sign of eq:hands lives
/// in the chain: a palm shown turns the robot's palm to the camera, a back its back.
/// `None` when the arm is degenerate or the hand is at the camera.
pub fn left_wrist_yaw_for_glove(arm: &GloveArm, facing: f64, palm_up: bool) -> Option<f64> {
    let link = chain::person_forearm_link(
        &(arm.elbow - arm.shoulder),
        &(arm.hand - arm.elbow),
        &(arm.shoulder - arm.other_shoulder),
        &Vector3::z(),
    )?;
    let along = link * Vector3::x();
    let square = |v: Vector3<f64>| v - along * along.dot(&v);
    let camera = square(-arm.hand).try_normalize(1e-9)?;
    let yaw_for_palm = |normal: Vector3<f64>| chain::wrist_yaw_towards(&link, &-normal);
    if palm_up {
        let up = square(Vector3::z());
        let room = up.norm().min(1.0);
        let normal = up + camera * (1.0 - room);
        return yaw_for_palm(normal.try_normalize(1e-9).unwrap_or(camera));
    }
    let f = facing.clamp(-1.0, 1.0);
    let across = along.cross(&camera) * (1.0 - f * f).sqrt();
    [camera * f + across, camera * f - across]
        .into_iter()
        .filter_map(yaw_for_palm)
        .min_by(|a, b| a.abs().total_cmp(&b.abs()))
}

/// The pixels of an HSV image inside a range (255) or not (0).
pub fn colour_mask(
    hsv: &impl cvcore::ToInputArray,
    range: &HsvRange,
) -> Result<Mat, opencv::Error> {
    let s = |v: [u8; 3]| cvcore::Scalar::new(v[0] as f64, v[1] as f64, v[2] as f64, 0.0);
    let mut mask = Mat::default();
    if range.wraps() {
        let (mut high, mut low) = (Mat::default(), Mat::default());
        let top = [180, range.upper[1], range.upper[2]];
        let bottom = [0, range.lower[1], range.lower[2]];
        cvcore::in_range(hsv, &s(range.lower), &s(top), &mut high)?;
        cvcore::in_range(hsv, &s(bottom), &s(range.upper), &mut low)?;
        cvcore::bitwise_or(&high, &low, &mut mask, &cvcore::no_array())?;
    } else {
        cvcore::in_range(hsv, &s(range.lower), &s(range.upper), &mut mask)?;
    }
    Ok(mask)
}

/// Palm and back masks of a whole BGR image.
pub fn glove_masks(
    bgr: &impl cvcore::ToInputArray,
    cfg: &GloveConfig,
) -> Result<(Mat, Mat), opencv::Error> {
    let mut hsv = Mat::default();
    imgproc::cvt_color(bgr, &mut hsv, imgproc::COLOR_BGR2HSV, 0)?;
    Ok((colour_mask(&hsv, &cfg.palm)?, colour_mask(&hsv, &cfg.back)?))
}

/// The frame dimmed, with palm pixels painted green and back pixels red: what the
/// thresholds pick. Also returns the two pixel counts.
pub fn calibration_overlay(bgr: &Mat, cfg: &GloveConfig) -> Result<(Mat, u32, u32), opencv::Error> {
    let (palm, back) = glove_masks(bgr, cfg)?;
    let mut out = Mat::default();
    bgr.convert_to(&mut out, -1, 0.4, 0.0)?;
    out.set_to(&cvcore::Scalar::new(0.0, 255.0, 0.0, 0.0), &palm)?;
    out.set_to(&cvcore::Scalar::new(0.0, 0.0, 255.0, 0.0), &back)?;
    let counts = (
        cvcore::count_non_zero(&palm)? as u32,
        cvcore::count_non_zero(&back)? as u32,
    );
    Ok((out, counts.0, counts.1))
}

/// Half the side (px) of the window around a hand at `depth_m` from the camera.
pub fn window_half_size_px(intrinsics: &Intrinsics, depth_m: f32, cfg: &GloveConfig) -> f32 {
    if depth_m > 1e-3 && intrinsics.is_known() {
        cfg.window_half_size_m * intrinsics.fx / depth_m
    } else {
        0.0
    }
}

/// Classifies one hand's window: the window of half side `window_half_size_px` around
/// `centre_px` is cut to the image, thresholded and counted; the dominant colour and
/// palm-up follow eq:hands with N = `full_fraction` x the window's visible area
/// ([`palm_facing`] reads how squarely). The window alone cannot say which way the
/// forearm points, so `wrist_yaw` is left 0: [`classify_hands`] turns the facing into a
/// yaw with the arm. A window outside the image (or mostly), too small, or with no
/// colour gives confidence 0 (the counts are still reported).
pub fn classify_hand(
    image: &BgrView<'_>,
    centre_px: [f32; 2],
    window_half_size_px: f32,
    cfg: &GloveConfig,
) -> Result<HandObservation, ImageError> {
    let mut obs = HandObservation::default();
    let half = window_half_size_px;
    let usable = half.is_finite()
        && half >= cfg.min_window_half_size_px
        && centre_px.iter().all(|v| v.is_finite());
    if !usable {
        return Ok(obs);
    }
    let (w, h) = (image.width as f32, image.height as f32);
    let (x0, x1) = ((centre_px[0] - half).round(), (centre_px[0] + half).round());
    let (y0, y1) = ((centre_px[1] - half).round(), (centre_px[1] + half).round());
    let full_area = (x1 - x0) * (y1 - y0);
    let (cx0, cx1) = (x0.clamp(0.0, w), x1.clamp(0.0, w));
    let (cy0, cy1) = (y0.clamp(0.0, h), y1.clamp(0.0, h));
    let visible = (cx1 - cx0) * (cy1 - cy0);
    if full_area.is_nan()
        || full_area <= 0.0
        || visible < cfg.min_visible_fraction * full_area
        || visible < 1.0
    {
        return Ok(obs);
    }
    let mat = image.as_mat()?;
    let rect = cvcore::Rect::new(
        cx0 as i32,
        cy0 as i32,
        (cx1 - cx0) as i32,
        (cy1 - cy0) as i32,
    );
    let window = Mat::roi(&mat, rect)?;
    let (palm_mask, back_mask) = glove_masks(&window, cfg)?;
    let palm = cvcore::count_non_zero(&palm_mask)? as u32;
    let back = cvcore::count_non_zero(&back_mask)? as u32;
    obs.palm_pixels = palm;
    obs.back_pixels = back;
    obs.window_area = visible as u32;
    obs.pixel_count = palm.max(back);
    if (obs.pixel_count as f32) < cfg.min_colour_fraction * visible {
        return Ok(obs);
    }
    let n = cfg.full_fraction * visible;
    let (_, dominant) = palm_facing_from_counts(palm, back, n);
    obs.dominant = dominant as u8;
    obs.palm_up = u8::from(
        dominant == DominantColour::Palm && back as f32 <= cfg.palm_up_max_back_ratio * palm as f32,
    );
    obs.confidence = ((palm + back) as f32 / n).clamp(0.0, 1.0);
    Ok(obs)
}

/// Classifies both hands of a skeleton in a frame. The window centre is the hand's
/// pixel from the skeleton, or its position projected with the camera's intrinsics; its
/// size scales with the hand's depth. Each hand's facing becomes the robot's wrist yaw
/// for that hand (its own joint's signs; the right arm is mirrored into a left one and
/// back) with the arm's shoulders, elbow and hand ([`left_wrist_yaw_for_glove`]); a hand
/// whose arm the skeleton lacks has confidence 0, since a yaw without the forearm says
/// nothing physical. Index 0 is the person's left.
pub fn classify_hands(
    image: &BgrView<'_>,
    intrinsics: &Intrinsics,
    skeleton: &Skeleton,
    cfg: &GloveConfig,
) -> Result<Hands, ImageError> {
    let mut out = Hands::default();
    out.header.capture_ns = skeleton.header.capture_ns;
    if skeleton.tracked == 0 {
        return Ok(out);
    }
    for (i, joint) in [SkeletonJoint::LeftHand, SkeletonJoint::RightHand]
        .into_iter()
        .enumerate()
    {
        let Some(position) = skeleton.joint(joint) else {
            continue;
        };
        let pixel = skeleton.pixel[joint.index()];
        let centre = if pixel.iter().all(|v| v.is_finite()) {
            Some(pixel)
        } else if intrinsics.is_known() {
            intrinsics.project(position)
        } else {
            None
        };
        let Some(centre) = centre else { continue };
        let half = window_half_size_px(intrinsics, position[0], cfg);
        let mut obs = classify_hand(image, centre, half, cfg)?;
        let right = joint == SkeletonJoint::RightHand;
        let yaw = GloveArm::from_skeleton(skeleton, right).and_then(|arm| {
            left_wrist_yaw_for_glove(&arm, palm_facing(&obs, cfg) as f64, obs.palm_up != 0)
        });
        match yaw {
            Some(y) if obs.confidence > 0.0 => {
                let y = if right { -y } else { y };
                let joint = if right {
                    PepperJoint::RWristYaw
                } else {
                    PepperJoint::LWristYaw
                };
                obs.wrist_yaw = clamp_joint(joint, y as f32);
            }
            _ => obs.confidence = 0.0,
        }
        out.hands[i] = obs;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn facing_reads_eq_hands_with_the_papers_sign() {
        assert_eq!(
            palm_facing_from_counts(0, 0, 100.0),
            (0.0, DominantColour::None)
        );
        let (f, d) = palm_facing_from_counts(50, 10, 100.0);
        assert!((f - 0.5).abs() < 1e-6 && d == DominantColour::Palm);
        let (f, d) = palm_facing_from_counts(10, 50, 100.0);
        assert!((f + 0.5).abs() < 1e-6 && d == DominantColour::Back);
        assert_eq!(palm_facing_from_counts(0, 100, 100.0).0, -1.0, "all back");
        assert_eq!(palm_facing_from_counts(500, 0, 100.0).0, 1.0);
        assert_eq!(
            palm_facing_from_counts(30, 30, 100.0).1,
            DominantColour::Palm
        );
    }

    /// The back of the hand (wrist frame z) for a yaw in the person's forearm link.
    fn back_for(arm: &GloveArm, yaw: f64) -> Vector3<f64> {
        let link = chain::person_forearm_link(
            &(arm.elbow - arm.shoulder),
            &(arm.hand - arm.elbow),
            &(arm.shoulder - arm.other_shoulder),
            &Vector3::z(),
        )
        .unwrap();
        link * (nalgebra::UnitQuaternion::from_axis_angle(&Vector3::x_axis(), yaw) * Vector3::z())
    }

    #[test]
    fn the_glove_turns_the_palm_to_the_camera_or_up() {
        // A left arm 2 m in front of the sensor (sensor frame: the person's forward is
        // -x, their left -y), upper arm hanging, forearm `forearm` (sensor frame).
        let arm = |forearm: Vector3<f64>| {
            let shoulder = Vector3::new(2.0, -0.18, 0.0);
            let elbow = shoulder - Vector3::z() * 0.28;
            GloveArm {
                shoulder,
                other_shoulder: Vector3::new(2.0, 0.18, 0.0),
                elbow,
                hand: elbow + forearm.normalize() * 0.26,
            }
        };
        let down = arm(Vector3::new(-0.2, 0.0, -1.0));
        let to_camera = (-down.hand).normalize();
        let palm = -back_for(&down, left_wrist_yaw_for_glove(&down, 1.0, false).unwrap());
        assert!(palm.dot(&to_camera) > 0.95, "{palm:?}");
        let back = back_for(&down, left_wrist_yaw_for_glove(&down, -1.0, false).unwrap());
        assert!(back.dot(&to_camera) > 0.95, "{back:?}");
        // Half turned: 60 degrees off the camera.
        let half = -back_for(&down, left_wrist_yaw_for_glove(&down, 0.5, false).unwrap());
        assert!((half.dot(&to_camera) - 0.5).abs() < 0.05, "{half:?}");
        let forward = arm(Vector3::new(-1.0, 0.0, 0.0));
        let palm = -back_for(
            &forward,
            left_wrist_yaw_for_glove(&forward, 1.0, true).unwrap(),
        );
        assert!(palm.z > 0.99, "palm up: {palm:?}");
    }

    #[test]
    fn wrapping_hue_range() {
        let r = HsvRange {
            lower: [170, 100, 60],
            upper: [10, 255, 255],
        };
        assert!(r.contains([175, 200, 200]) && r.contains([5, 200, 200]));
        assert!(!r.contains([90, 200, 200]) && !r.contains([5, 50, 200]));
    }

    #[test]
    fn bad_frame_size_is_an_error() {
        let data = vec![0u8; 10];
        let img = BgrView {
            data: &data,
            width: 4,
            height: 4,
            stride: 12,
        };
        assert!(matches!(img.as_mat(), Err(ImageError::FrameSize { .. })));
    }
}
