//! The hand-colour classifier on synthetic glove frames drawn with OpenCV: the facing it
//! reads against the paper's formula (eq:hands) applied to the rendered colour fractions.

use gesticulate_publishers::glove::{
    self, classify_hand, classify_hands, palm_facing, palm_facing_from_counts, BgrView, GloveConfig,
};
use gesticulate_runtime::msg::{DominantColour, Intrinsics, Skeleton};
use gesticulate_runtime::skeleton::SkeletonJoint;
use opencv::core::{self as cvcore, Mat, MatTraitConst, MatTraitConstManual, Point, Rect, Scalar};
use opencv::imgproc;

const W: i32 = 640;
const H: i32 = 480;
const GREEN: (f64, f64, f64) = (40.0, 170.0, 30.0); // BGR of a green glove
const RED: (f64, f64, f64) = (30.0, 20.0, 190.0); // BGR of a red glove

fn bgr(c: (f64, f64, f64)) -> Scalar {
    Scalar::new(c.0, c.1, c.2, 0.0)
}

/// A frame with a cluttered background: grey wall, a skin-coloured face, a blue shirt.
fn background() -> Mat {
    let mut m =
        Mat::new_rows_cols_with_default(H, W, cvcore::CV_8UC3, bgr((120.0, 118.0, 115.0))).unwrap();
    imgproc::circle(
        &mut m,
        Point::new(320, 80),
        50,
        bgr((140.0, 170.0, 220.0)),
        -1,
        imgproc::LINE_8,
        0,
    )
    .unwrap();
    imgproc::rectangle(
        &mut m,
        Rect::new(220, 140, 200, 300),
        bgr((160.0, 60.0, 30.0)),
        -1,
        imgproc::LINE_8,
        0,
    )
    .unwrap();
    m
}

/// A shape drawn both on the frame and on a mask, so its rendered pixels can be counted.
enum Shape {
    Rect(Rect),
    Disc(Point, i32),
}

fn draw(frame: &mut Mat, shape: &Shape, colour: (f64, f64, f64)) -> u32 {
    let mut mask =
        Mat::new_rows_cols_with_default(H, W, cvcore::CV_8UC1, Scalar::all(0.0)).unwrap();
    for (img, c) in [(&mut *frame, bgr(colour)), (&mut mask, Scalar::all(255.0))] {
        match shape {
            Shape::Rect(r) => imgproc::rectangle(img, *r, c, -1, imgproc::LINE_8, 0).unwrap(),
            Shape::Disc(p, radius) => {
                imgproc::circle(img, *p, *radius, c, -1, imgproc::LINE_8, 0).unwrap()
            }
        }
    }
    cvcore::count_non_zero(&mask).unwrap() as u32
}

fn image(m: &Mat) -> BgrView<'_> {
    BgrView {
        data: m.data_bytes().unwrap(),
        width: W as u32,
        height: H as u32,
        stride: (W * 3) as u32,
    }
}

const CENTRE: [f32; 2] = [500.0, 300.0];
const HALF: f32 = 40.0; // an 80 x 80 window, 6400 px

/// A glove: a green part and a red part of the given pixel areas, inside the window.
fn glove(palm_side: i32, back_side: i32, as_discs: bool) -> (Mat, u32, u32) {
    let mut m = background();
    let (cx, cy) = (CENTRE[0] as i32, CENTRE[1] as i32);
    let palm_shape = if as_discs {
        Shape::Disc(Point::new(cx - 18, cy), palm_side / 2)
    } else {
        Shape::Rect(Rect::new(
            cx - 39,
            cy - palm_side / 2,
            palm_side.min(39),
            palm_side,
        ))
    };
    let back_shape = if as_discs {
        Shape::Disc(Point::new(cx + 18, cy), back_side / 2)
    } else {
        Shape::Rect(Rect::new(
            cx + 1,
            cy - back_side / 2,
            back_side.min(39),
            back_side,
        ))
    };
    let palm = if palm_side > 0 {
        draw(&mut m, &palm_shape, GREEN)
    } else {
        0
    };
    let back = if back_side > 0 {
        draw(&mut m, &back_shape, RED)
    } else {
        0
    };
    (m, palm, back)
}

fn expected(palm: u32, back: u32, cfg: &GloveConfig) -> (f32, DominantColour) {
    let n = cfg.full_fraction * (2.0 * HALF) * (2.0 * HALF);
    palm_facing_from_counts(palm, back, n)
}

#[test]
fn palm_back_and_mixed_gloves_follow_the_formula() {
    let cfg = GloveConfig::default();
    let cases = [
        (56, 0, false),  // palm only
        (0, 56, false),  // back only
        (40, 20, false), // mostly palm
        (20, 40, false), // mostly back
        (36, 36, false), // even
        (44, 0, true),
        (0, 36, true),
        (30, 24, true),
        (16, 34, true),
    ];
    for (p, b, discs) in cases {
        let (frame, palm, back) = glove(p, b, discs);
        let obs = classify_hand(&image(&frame), CENTRE, HALF, &cfg).unwrap();
        let (facing, dominant) = expected(palm, back, &cfg);
        assert!(obs.confidence > 0.0, "{p} {b}");
        let got = palm_facing(&obs, &cfg);
        assert!(
            (got - facing).abs() < 0.08,
            "{p} {b}: facing {got} vs formula {facing}"
        );
        assert_eq!(DominantColour::from_u8(obs.dominant), dominant, "{p} {b}");
        assert_eq!(
            obs.palm_up == 1,
            back == 0 && palm > 0,
            "{p} {b}: palm up only with palm alone"
        );
    }
}

#[test]
fn the_palm_back_switch_is_where_the_formula_puts_it() {
    let cfg = GloveConfig::default();
    let mut switched = 0;
    let mut previous = None;
    // Turn the hand: the palm shrinks as the back grows.
    for palm_side in (10..=50).rev().step_by(4) {
        let back_side = 60 - palm_side;
        let (frame, palm, back) = glove(palm_side, back_side, false);
        let obs = classify_hand(&image(&frame), CENTRE, HALF, &cfg).unwrap();
        let (facing, dominant) = expected(palm, back, &cfg);
        let got = DominantColour::from_u8(obs.dominant);
        assert_eq!(got, dominant, "palm {palm} px, back {back} px");
        assert!((palm_facing(&obs, &cfg) - facing).abs() < 0.08);
        if previous.is_some_and(|p| p != got) {
            switched += 1;
            assert!(
                back >= palm,
                "switch to back only once back outnumbers palm"
            );
        }
        previous = Some(got);
    }
    assert_eq!(switched, 1, "one switch from palm to back");
}

#[test]
fn no_colour_outside_or_too_small_gives_zero_confidence() {
    let cfg = GloveConfig::default();
    let plain = background();
    let obs = classify_hand(&image(&plain), CENTRE, HALF, &cfg).unwrap();
    assert_eq!(obs.confidence, 0.0);
    assert_eq!(DominantColour::from_u8(obs.dominant), DominantColour::None);
    let (frame, _, _) = glove(50, 0, false);
    let img = image(&frame);
    for (centre, half) in [
        ([-200.0, 100.0], HALF),
        ([W as f32 + 10.0, 100.0], HALF),
        ([10.0, 10.0], HALF), // three quarters of the window outside
        (CENTRE, 3.0),
        ([f32::NAN, 100.0], HALF),
        (CENTRE, f32::NAN),
    ] {
        let obs = classify_hand(&img, centre, half, &cfg).unwrap();
        assert_eq!(obs.confidence, 0.0, "{centre:?} {half}");
    }
    // The same glove where it is: seen.
    assert!(classify_hand(&img, CENTRE, HALF, &cfg).unwrap().confidence > 0.0);
}

#[test]
fn window_scales_with_depth_and_right_hand_is_mirrored() {
    let cfg = GloveConfig::default();
    let (frame, _, _) = glove(56, 0, false);
    let k = Intrinsics::from_fov(W as u32, H as u32, 60f32.to_radians());
    let mut s = Skeleton::untracked();
    s.tracked = 1;
    for (j, depth) in [
        (SkeletonJoint::LeftHand, 2.0f32),
        (SkeletonJoint::RightHand, 4.0),
    ] {
        s.set_joint(j, Some([depth, -0.5, 0.0]), 1.0);
        s.pixel[j.index()] = CENTRE;
    }
    let hands = classify_hands(&image(&frame), &k, &s, &cfg).unwrap();
    let [l, r] = hands.hands;
    let half = |d: f32| glove::window_half_size_px(&k, d, &cfg);
    assert!((l.window_area as f32 - (2.0 * half(2.0)).powi(2)).abs() < 4.0 * half(2.0) + 4.0);
    assert!(
        l.window_area > 3 * r.window_area,
        "{} vs {}",
        l.window_area,
        r.window_area
    );
    // Hands without arms: the colour is counted, but a yaw needs the forearm.
    assert!(l.palm_pixels > 0 && l.confidence == 0.0 && r.confidence == 0.0);
    // No pixel given: the position is projected with the intrinsics.
    let mut s2 = s;
    s2.pixel = [[f32::NAN; 2]; 15];
    let at = k.project([2.0, -0.5, 0.0]).unwrap();
    let moved = classify_hands(&image(&frame), &k, &s2, &cfg).unwrap();
    let direct = classify_hand(&image(&frame), at, half(2.0), &cfg).unwrap();
    let counts = |o: &gesticulate_runtime::msg::HandObservation| {
        (o.palm_pixels, o.back_pixels, o.window_area, o.dominant)
    };
    assert_eq!(counts(&moved.hands[0]), counts(&direct));
}

#[test]
fn calibration_overlay_paints_both_masks() {
    let cfg = GloveConfig::default();
    let (frame, palm, back) = glove(40, 30, false);
    let (overlay, p, b) = glove::calibration_overlay(&frame, &cfg).unwrap();
    assert_eq!((p, b), (palm, back));
    let px = |x: i32, y: i32| *overlay.at_2d::<cvcore::Vec3b>(y, x).unwrap();
    assert_eq!(px(CENTRE[0] as i32 - 20, CENTRE[1] as i32).0, [0, 255, 0]);
    assert_eq!(px(CENTRE[0] as i32 + 10, CENTRE[1] as i32).0, [0, 0, 255]);
    assert_eq!(px(5, 5).0, [48, 47, 46], "the rest dimmed");
}
