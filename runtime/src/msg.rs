//! Message types of the design, sent zero-copy over iceoryx2.
//!
//! Every type is `#[repr(C)]`, fixed-size and self-contained (no pointers), so a
//! publisher writes it straight into shared memory and a subscriber reads it in place.
//! Each starts with a [`Header`]: the capture time of the sensor data it derives from
//! travels unchanged down the pipeline, so any process can tell end-to-end latency.

use iceoryx2::prelude::ZeroCopySend;

use crate::pepper::PEPPER_JOINTS;
use crate::skeleton::SKELETON_JOINTS;

/// Common header of every message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[type_name("gesticulate::Header")]
#[repr(C)]
pub struct Header {
    /// Per-publisher sequence number, from 0.
    pub seq: u64,
    /// Monotonic time (ns, `CLOCK_MONOTONIC`, the same in every process of the host) at
    /// which the sensor data this message derives from was captured.
    pub capture_ns: u64,
    /// Monotonic time (ns) at which this message was published.
    pub publish_ns: u64,
}

/// Value of an unknown float field.
pub const UNKNOWN: f32 = f32::NAN;

/// One skeleton frame: 15 joints in the skeleton frame (see [`crate::skeleton`]).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("gesticulate::Skeleton")]
#[repr(C)]
pub struct Skeleton {
    pub header: Header,
    /// Joint positions, metres; NaN for an untracked joint.
    pub position: [[f32; 3]; SKELETON_JOINTS],
    /// Per-joint confidence in [0, 1]; 0 for an untracked joint.
    pub confidence: [f32; SKELETON_JOINTS],
    /// Image pixel (u, v) of each joint in the camera's image, NaN when unknown.
    pub pixel: [[f32; 2]; SKELETON_JOINTS],
    /// Head orientation (yaw, pitch, roll; radians; yaw positive turning to the person's
    /// left) when the source measures one, NaN otherwise.
    pub head_orientation: [f32; 3],
    /// 1 when a person is tracked in this frame, 0 inside a tracking gap.
    pub tracked: u8,
    pub _pad: [u8; 3],
    /// Time of the frame in its source recording (s), NaN for live sources.
    pub source_time: f32,
}

impl Default for Skeleton {
    fn default() -> Self {
        Self::untracked()
    }
}

impl Skeleton {
    /// A frame with no person in it.
    pub const fn untracked() -> Self {
        Self {
            header: Header {
                seq: 0,
                capture_ns: 0,
                publish_ns: 0,
            },
            position: [[UNKNOWN; 3]; SKELETON_JOINTS],
            confidence: [0.0; SKELETON_JOINTS],
            pixel: [[UNKNOWN; 2]; SKELETON_JOINTS],
            head_orientation: [UNKNOWN; 3],
            tracked: 0,
            _pad: [0; 3],
            source_time: UNKNOWN,
        }
    }

    /// The position of a joint when it is tracked and finite.
    pub fn joint(&self, joint: crate::skeleton::SkeletonJoint) -> Option<[f32; 3]> {
        let i = joint.index();
        let p = self.position[i];
        (self.tracked != 0 && self.confidence[i] > 0.0 && p.iter().all(|v| v.is_finite()))
            .then_some(p)
    }

    /// Sets a joint, or marks it untracked when `position` is `None` or not finite.
    pub fn set_joint(
        &mut self,
        joint: crate::skeleton::SkeletonJoint,
        position: Option<[f32; 3]>,
        confidence: f32,
    ) {
        let i = joint.index();
        match position {
            Some(p) if p.iter().all(|v| v.is_finite()) && confidence > 0.0 => {
                self.position[i] = p;
                self.confidence[i] = confidence.min(1.0);
            }
            _ => {
                self.position[i] = [UNKNOWN; 3];
                self.confidence[i] = 0.0;
            }
        }
    }

    /// The head orientation when the source gave one.
    pub fn head_orientation(&self) -> Option<[f32; 3]> {
        self.head_orientation
            .iter()
            .all(|v| v.is_finite())
            .then_some(self.head_orientation)
    }
}

/// Pixel formats of camera frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum PixelFormat {
    /// 8-bit blue, green, red, interleaved (OpenCV's native order).
    Bgr8 = 1,
}

/// Pinhole camera intrinsics, pixels.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("gesticulate::Intrinsics")]
#[repr(C)]
pub struct Intrinsics {
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
}

impl Intrinsics {
    /// A pinhole model for an image of `width` x `height` with a horizontal field of view.
    pub fn from_fov(width: u32, height: u32, horizontal_fov_rad: f32) -> Self {
        let fx = width as f32 / 2.0 / (horizontal_fov_rad / 2.0).tan();
        Self {
            fx,
            fy: fx,
            cx: width as f32 / 2.0,
            cy: height as f32 / 2.0,
        }
    }

    /// Projects a point of the skeleton frame (x away from the camera, y left, z up) to
    /// image pixels (u right, v down); `None` behind the camera.
    pub fn project(&self, p: [f32; 3]) -> Option<[f32; 2]> {
        let [x, y, z] = p;
        (x > 1e-3).then(|| [self.cx - self.fx * y / x, self.cy - self.fy * z / x])
    }

    /// Whether these intrinsics are set (all zero means unknown).
    pub fn is_known(&self) -> bool {
        self.fx > 0.0 && self.fy > 0.0
    }
}

/// User header of a camera frame; the payload is `height * stride` bytes.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("gesticulate::CameraHeader")]
#[repr(C)]
pub struct CameraHeader {
    pub header: Header,
    pub width: u32,
    pub height: u32,
    /// Bytes per row.
    pub stride: u32,
    /// A [`PixelFormat`] as u32.
    pub pixel_format: u32,
    pub intrinsics: Intrinsics,
}

/// Which glove colour dominates a hand's window.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum DominantColour {
    None = 0,
    /// Green: the palm faces the camera.
    Palm = 1,
    /// Red: the back of the hand faces the camera.
    Back = 2,
}

impl DominantColour {
    pub fn from_u8(v: u8) -> Self {
        match v {
            1 => Self::Palm,
            2 => Self::Back,
            _ => Self::None,
        }
    }
}

/// What the hand classifier saw of one hand.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("gesticulate::HandObservation")]
#[repr(C)]
pub struct HandObservation {
    /// Wrist yaw for the robot (rad), valid when `confidence > 0`.
    pub wrist_yaw: f32,
    /// Confidence in [0, 1]; 0 means "no information, keep the last yaw".
    pub confidence: f32,
    /// Pixels of the dominant colour.
    pub pixel_count: u32,
    /// Pixels of palm (green) and back (red) colour.
    pub palm_pixels: u32,
    pub back_pixels: u32,
    /// Area of the window searched, pixels.
    pub window_area: u32,
    /// A [`DominantColour`] as u8.
    pub dominant: u8,
    /// 1 when only palm colour is seen (palm up).
    pub palm_up: u8,
    /// A [`HandSource`] as u8: who saw this hand (the retargeter prefers gloves).
    pub source: u8,
    pub _pad: [u8; 1],
}

/// Where a hand observation comes from, in the retargeter's order of preference: the
/// gloves' colours are measured for this purpose, landmarks are a model's guess of the
/// hand's shape, and a depth sensor's hand tip and thumb are a few noisy pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Default)]
#[repr(u8)]
pub enum HandSource {
    /// The glove colour classifier (0, so a zeroed observation is a glove's).
    #[default]
    Gloves = 0,
    /// The markerless source's hand landmarks (wrist, index, pinky).
    Landmarks = 1,
    /// The sensor's own hand joints (Kinect v2's HandTip and Thumb).
    HandJoints = 2,
}

impl HandSource {
    pub const ALL: [HandSource; 3] = [Self::Gloves, Self::Landmarks, Self::HandJoints];

    /// An unknown value reads as the least preferred source.
    pub fn from_u8(v: u8) -> Self {
        match v {
            0 => Self::Gloves,
            1 => Self::Landmarks,
            _ => Self::HandJoints,
        }
    }

    /// The name in files and JSON.
    pub fn name(self) -> &'static str {
        match self {
            Self::Gloves => "gloves",
            Self::Landmarks => "landmarks",
            Self::HandJoints => "hand_joints",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|s| s.name() == name)
    }
}

/// Both hands; index 0 is the person's left.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("gesticulate::Hands")]
#[repr(C)]
pub struct Hands {
    pub header: Header,
    pub hands: [HandObservation; 2],
}

/// A Pepper pose: 14 joint values in the order of [`crate::pepper::PepperJoint`].
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("gesticulate::Pose")]
#[repr(C)]
pub struct Pose {
    pub header: Header,
    pub joints: [f32; PEPPER_JOINTS],
}

/// Poses in a unit of movement.
pub const UNIT_POSES: usize = 4;
/// Values in a unit of movement (the model's output width).
pub const UNIT_VALUES: usize = UNIT_POSES * PEPPER_JOINTS;
/// Most units one request may ask for (about 68 s of speech at 15 Hz).
pub const MAX_UNITS_PER_REQUEST: usize = 256;

/// A request for units of movement.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[type_name("gesticulate::UnitsRequest")]
#[repr(C)]
pub struct UnitsRequest {
    /// How many units, 1 ..= [`MAX_UNITS_PER_REQUEST`].
    pub count: u32,
    pub _pad: u32,
    /// Seed of the noise; the same seed gives the same units.
    pub seed: u64,
}

/// One unit of movement: 4 poses x 14 joints, pose-major, radians.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("gesticulate::Unit")]
#[repr(C)]
pub struct Unit {
    pub poses: [[f32; PEPPER_JOINTS]; UNIT_POSES],
}

/// Longest text of a speech request, bytes.
pub const MAX_SPEECH_TEXT: usize = 1024;
/// Longest WAV path of a speech request, bytes.
pub const MAX_SPEECH_PATH: usize = 256;
/// Longest reason of a refused speech request, bytes.
pub const MAX_REASON: usize = 256;

/// A request to say something.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("gesticulate::SpeechRequest")]
#[repr(C)]
pub struct SpeechRequest {
    pub text_len: u32,
    pub wav_path_len: u32,
    /// Known duration (s), or NaN to let the sink estimate it.
    pub duration_s: f32,
    pub _pad: u32,
    pub text: [u8; MAX_SPEECH_TEXT],
    pub wav_path: [u8; MAX_SPEECH_PATH],
}

/// Why a fixed-size text field could not hold a string.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TextTooLong {
    #[error("{what} is {len} bytes, at most {max} fit")]
    TooLong {
        what: &'static str,
        len: usize,
        max: usize,
    },
}

fn copy_text<const N: usize>(
    what: &'static str,
    s: &str,
    out: &mut [u8; N],
) -> Result<u32, TextTooLong> {
    if s.len() > N {
        return Err(TextTooLong::TooLong {
            what,
            len: s.len(),
            max: N,
        });
    }
    out[..s.len()].copy_from_slice(s.as_bytes());
    Ok(s.len() as u32)
}

fn read_text(bytes: &[u8], len: u32) -> &str {
    let len = (len as usize).min(bytes.len());
    // Text was written from a &str; a torn or foreign message degrades to its valid prefix.
    match std::str::from_utf8(&bytes[..len]) {
        Ok(s) => s,
        Err(e) => std::str::from_utf8(&bytes[..e.valid_up_to()]).unwrap_or(""),
    }
}

impl SpeechRequest {
    /// Builds a request; fails when the text or path do not fit.
    pub fn new(
        text: &str,
        duration_s: Option<f32>,
        wav_path: Option<&str>,
    ) -> Result<Self, TextTooLong> {
        let mut r = Self {
            text_len: 0,
            wav_path_len: 0,
            duration_s: duration_s.unwrap_or(f32::NAN),
            _pad: 0,
            text: [0; MAX_SPEECH_TEXT],
            wav_path: [0; MAX_SPEECH_PATH],
        };
        r.text_len = copy_text("speech text", text, &mut r.text)?;
        if let Some(p) = wav_path {
            r.wav_path_len = copy_text("WAV path", p, &mut r.wav_path)?;
        }
        Ok(r)
    }

    pub fn text(&self) -> &str {
        read_text(&self.text, self.text_len)
    }

    pub fn wav_path(&self) -> Option<&str> {
        (self.wav_path_len > 0).then(|| read_text(&self.wav_path, self.wav_path_len))
    }

    pub fn duration(&self) -> Option<f32> {
        (self.duration_s.is_finite() && self.duration_s >= 0.0).then_some(self.duration_s)
    }
}

/// The sink's answer to a speech request.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("gesticulate::SpeechResponse")]
#[repr(C)]
pub struct SpeechResponse {
    /// 1 accepted, 0 refused.
    pub accepted: u8,
    pub _pad: [u8; 3],
    pub reason_len: u32,
    /// Id of the utterance (its `utterance_id` on `gesticulate/robot`).
    pub id: u64,
    /// Estimated duration (s) of the speech.
    pub duration_s: f32,
    /// Units planned for it.
    pub units: u32,
    pub reason: [u8; MAX_REASON],
}

impl SpeechResponse {
    pub fn accepted(id: u64, duration_s: f32, units: u32) -> Self {
        Self {
            accepted: 1,
            _pad: [0; 3],
            reason_len: 0,
            id,
            duration_s,
            units,
            reason: [0; MAX_REASON],
        }
    }

    /// A refusal; an over-long reason is cut at a character boundary.
    pub fn refused(reason: &str) -> Self {
        let mut r = Self::accepted(0, 0.0, 0);
        r.accepted = 0;
        let mut end = reason.len().min(MAX_REASON);
        while !reason.is_char_boundary(end) {
            end -= 1;
        }
        r.reason[..end].copy_from_slice(&reason.as_bytes()[..end]);
        r.reason_len = end as u32;
        r
    }

    pub fn reason(&self) -> &str {
        read_text(&self.reason, self.reason_len)
    }
}

/// What a `gesticulate/robot` message reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum RobotEventKind {
    /// A joint command sent to the robot.
    Command = 0,
    /// An utterance started (speech and gestures).
    UtteranceStarted = 1,
    /// An utterance is done (speech spoken, robot back at rest or handed on).
    UtteranceDone = 2,
}

impl RobotEventKind {
    pub fn from_u8(v: u8) -> Option<Self> {
        match v {
            0 => Some(Self::Command),
            1 => Some(Self::UtteranceStarted),
            2 => Some(Self::UtteranceDone),
            _ => None,
        }
    }
}

/// How an utterance ended: the `status` of its `UtteranceDone` event.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum UtteranceEnd {
    /// Spoken and gestured to its end (or ended by the sink's exit or a robot error).
    Finished = 0,
    /// Cut short by `gesticulate stop`: the robot held and went to rest.
    Stopped = 1,
}

impl UtteranceEnd {
    pub fn from_u8(v: u8) -> Option<Self> {
        match v {
            0 => Some(Self::Finished),
            1 => Some(Self::Stopped),
            _ => None,
        }
    }
}

/// A joint command actually sent to the robot, or an utterance event.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("gesticulate::RobotCommand")]
#[repr(C)]
pub struct RobotCommand {
    pub header: Header,
    /// Monotonic time (ns) the command went to the robot.
    pub send_ns: u64,
    /// Utterance the command belongs to (0 for imitation).
    pub utterance_id: u64,
    pub joints: [f32; PEPPER_JOINTS],
    /// Joint values the safety filter had to change for this command.
    pub clamped: u32,
    /// A [`RobotEventKind`] as u8.
    pub kind: u8,
    /// For `UtteranceDone`, an [`UtteranceEnd`] as u8; 0 for every other kind.
    pub status: u8,
    pub _pad: [u8; 2],
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::SkeletonJoint;

    #[test]
    fn speech_request_round_trip_and_limits() {
        let r = SpeechRequest::new("hola, ¿qué tal?", Some(1.5), Some("/tmp/a.wav")).unwrap();
        assert_eq!(r.text(), "hola, ¿qué tal?");
        assert_eq!(r.wav_path(), Some("/tmp/a.wav"));
        assert_eq!(r.duration(), Some(1.5));
        let long = "a".repeat(MAX_SPEECH_TEXT + 1);
        assert!(SpeechRequest::new(&long, None, None).is_err());
        assert_eq!(
            SpeechRequest::new("x", None, None).unwrap().duration(),
            None
        );
    }

    #[test]
    fn refusal_reason_is_cut_on_a_char_boundary() {
        let reason = "é".repeat(MAX_REASON);
        let r = SpeechResponse::refused(&reason);
        assert!(r.reason().len() <= MAX_REASON);
        assert!(r.reason().chars().all(|c| c == 'é'));
    }

    #[test]
    fn untracked_joint_is_none() {
        let mut s = Skeleton::untracked();
        s.tracked = 1;
        s.set_joint(SkeletonJoint::Head, Some([2.0, 0.0, 1.7]), 1.0);
        s.set_joint(SkeletonJoint::Neck, Some([f32::NAN, 0.0, 1.5]), 1.0);
        assert_eq!(s.joint(SkeletonJoint::Head), Some([2.0, 0.0, 1.7]));
        assert_eq!(s.joint(SkeletonJoint::Neck), None);
        s.tracked = 0;
        assert_eq!(s.joint(SkeletonJoint::Head), None);
    }

    #[test]
    fn projection_puts_left_of_sensor_left_in_image() {
        let k = Intrinsics::from_fov(640, 480, 60f32.to_radians());
        let centre = k.project([2.0, 0.0, 0.0]).unwrap();
        assert!((centre[0] - 320.0).abs() < 1e-3 && (centre[1] - 240.0).abs() < 1e-3);
        let left_up = k.project([2.0, 0.5, 0.5]).unwrap();
        assert!(left_up[0] < 320.0 && left_up[1] < 240.0);
        assert!(k.project([-1.0, 0.0, 0.0]).is_none());
    }
}
