//! Settings of the glove-colour classifier (`[hands]`): the two glove colours and the
//! window searched around each hand.

use serde::{Deserialize, Serialize};

/// An HSV range in OpenCV's 8-bit scale (H 0..180, S and V 0..255). A lower hue above
/// the upper one wraps through 0 (red sits on both ends of the hue circle).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HsvRange {
    pub lower: [u8; 3],
    pub upper: [u8; 3],
}

impl HsvRange {
    /// Whether the hue range wraps through 0.
    pub fn wraps(&self) -> bool {
        self.lower[0] > self.upper[0]
    }

    /// Whether an HSV triple is inside (the same test OpenCV's `inRange` makes).
    pub fn contains(&self, hsv: [u8; 3]) -> bool {
        let hue = if self.wraps() {
            hsv[0] >= self.lower[0] || hsv[0] <= self.upper[0]
        } else {
            hsv[0] >= self.lower[0] && hsv[0] <= self.upper[0]
        };
        hue && (1..3).all(|i| hsv[i] >= self.lower[i] && hsv[i] <= self.upper[i])
    }
}

/// Settings of the glove-colour classifier; the `[hands]` section of a config file (the
/// section of the `hands` role, which publishes `gesticulate/hands`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GloveConfig {
    /// Palm glove colour (green in the paper).
    pub palm: HsvRange,
    /// Back-of-hand glove colour (red in the paper).
    pub back: HsvRange,
    /// Half the side of the window searched around a hand, in metres at the hand's
    /// depth; turned into pixels with the camera's focal length.
    pub window_half_size_m: f32,
    /// Windows smaller than this half size (px) are too small to judge: confidence 0.
    pub min_window_half_size_px: f32,
    /// Fraction of the window a glove side squarely facing the camera fills: the paper's
    /// normalising constant N is this times the window's area, and a side seen at this
    /// size reads as facing the camera (eq:hands' max/N = 1). The default, 0.35, is a
    /// glove 8 cm in radius (a hand's size, and the synthetic camera's) in the default
    /// 24 cm window.
    pub full_fraction: f32,
    /// Below this fraction of the window in either colour, the hand shows no colour.
    pub min_colour_fraction: f32,
    /// Palm up when back pixels are at most this fraction of palm pixels.
    pub palm_up_max_back_ratio: f32,
    /// Windows cut by the image border to less than this fraction of their area are
    /// treated as outside the image.
    pub min_visible_fraction: f32,
}

impl Default for GloveConfig {
    fn default() -> Self {
        Self {
            palm: HsvRange {
                lower: [40, 80, 50],
                upper: [85, 255, 255],
            },
            back: HsvRange {
                lower: [170, 100, 60],
                upper: [10, 255, 255],
            },
            window_half_size_m: 0.12,
            min_window_half_size_px: 6.0,
            full_fraction: 0.35,
            min_colour_fraction: 0.01,
            palm_up_max_back_ratio: 0.05,
            min_visible_fraction: 0.5,
        }
    }
}
