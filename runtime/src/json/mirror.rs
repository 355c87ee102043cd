//! The serde mirrors of the messages: joints keyed by name, NaN as `null`, each message
//! converted to and from its mirror.

use std::collections::HashMap;
use std::marker::PhantomData;

use serde::de::Error as _;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::msg::{
    CameraHeader, DominantColour, HandObservation, HandSource, Hands, Header, Intrinsics,
    PixelFormat, Pose, RobotCommand, RobotEventKind, Skeleton, SpeechRequest, SpeechResponse, Unit,
    UnitsRequest, UtteranceEnd, MAX_REASON, UNIT_POSES,
};
use crate::pepper::{JOINT_NAMES as PEPPER_JOINT_NAMES, PEPPER_JOINTS};
use crate::skeleton::{SKELETON_JOINTS, SKELETON_JOINT_NAMES};

/// An `f32` whose unknown value (NaN) is `null`.
#[derive(Debug, Clone, Copy)]
struct F(f32);

impl Serialize for F {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        if self.0.is_finite() {
            s.serialize_f32(self.0)
        } else {
            s.serialize_none()
        }
    }
}

impl<'de> Deserialize<'de> for F {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Option::<f32>::deserialize(d).map(|v| F(v.unwrap_or(f32::NAN)))
    }
}

fn fs<const N: usize>(v: [f32; N]) -> [F; N] {
    v.map(F)
}

fn unfs<const N: usize>(v: [F; N]) -> [f32; N] {
    v.map(|f| f.0)
}

/// Names of the entries of a fixed array, for [`Named`].
trait Names<const N: usize> {
    const NAMES: [&'static str; N];
}

#[derive(Debug)]
struct SkeletonNames;
impl Names<SKELETON_JOINTS> for SkeletonNames {
    const NAMES: [&'static str; SKELETON_JOINTS] = SKELETON_JOINT_NAMES;
}

#[derive(Debug)]
struct PepperNames;
impl Names<PEPPER_JOINTS> for PepperNames {
    const NAMES: [&'static str; PEPPER_JOINTS] = PEPPER_JOINT_NAMES;
}

/// A fixed array written as an object keyed by entry name, in array order.
#[derive(Debug)]
struct Named<T, K, const N: usize>([T; N], PhantomData<K>);

impl<T, K, const N: usize> Named<T, K, N> {
    fn new(values: [T; N]) -> Self {
        Self(values, PhantomData)
    }
}

impl<T: Serialize, K: Names<N>, const N: usize> Serialize for Named<T, K, N> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut map = s.serialize_map(Some(N))?;
        for (name, value) in K::NAMES.iter().zip(&self.0) {
            map.serialize_entry(name, value)?;
        }
        map.end()
    }
}

impl<'de, T: Deserialize<'de>, K: Names<N>, const N: usize> Deserialize<'de> for Named<T, K, N> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let mut map = HashMap::<String, T>::deserialize(d)?;
        let mut values = Vec::with_capacity(N);
        for name in K::NAMES {
            values.push(
                map.remove(name)
                    .ok_or_else(|| D::Error::custom(format!("missing joint `{name}`")))?,
            );
        }
        if let Some(extra) = map.keys().next() {
            return Err(D::Error::custom(format!(
                "unknown joint `{extra}` (known: {})",
                K::NAMES.join(", ")
            )));
        }
        let values: [T; N] = values
            .try_into()
            .map_err(|_| D::Error::custom("wrong number of joints"))?;
        Ok(Self::new(values))
    }
}

type SkeletonJoints<T> = Named<T, SkeletonNames, SKELETON_JOINTS>;
type PepperJoints<T> = Named<T, PepperNames, PEPPER_JOINTS>;

/// A field that is named when its value is known and a bare number otherwise, so an
/// unexpected value still round-trips.
#[derive(Debug, Serialize, Deserialize)]
#[serde(untagged)]
enum NamedOrRaw<E> {
    Named(E),
    Raw(u32),
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct HeaderJson {
    seq: u64,
    capture_ns: u64,
    publish_ns: u64,
}

impl From<&Header> for HeaderJson {
    fn from(h: &Header) -> Self {
        Self {
            seq: h.seq,
            capture_ns: h.capture_ns,
            publish_ns: h.publish_ns,
        }
    }
}

impl From<HeaderJson> for Header {
    fn from(h: HeaderJson) -> Self {
        Self {
            seq: h.seq,
            capture_ns: h.capture_ns,
            publish_ns: h.publish_ns,
        }
    }
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct JointJson {
    position: [F; 3],
    confidence: F,
    pixel: [F; 2],
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct OrientationJson {
    yaw: F,
    pitch: F,
    roll: F,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SkeletonJson {
    header: HeaderJson,
    tracked: bool,
    source_time: F,
    head_orientation: OrientationJson,
    joints: SkeletonJoints<JointJson>,
}

impl From<&Skeleton> for SkeletonJson {
    fn from(s: &Skeleton) -> Self {
        let [yaw, pitch, roll] = fs(s.head_orientation);
        Self {
            header: (&s.header).into(),
            tracked: s.tracked != 0,
            source_time: F(s.source_time),
            head_orientation: OrientationJson { yaw, pitch, roll },
            joints: Named::new(std::array::from_fn(|i| JointJson {
                position: fs(s.position[i]),
                confidence: F(s.confidence[i]),
                pixel: fs(s.pixel[i]),
            })),
        }
    }
}

impl From<SkeletonJson> for Skeleton {
    fn from(j: SkeletonJson) -> Self {
        let mut s = Skeleton::untracked();
        s.header = j.header.into();
        s.tracked = j.tracked as u8;
        s.source_time = j.source_time.0;
        s.head_orientation = [
            j.head_orientation.yaw.0,
            j.head_orientation.pitch.0,
            j.head_orientation.roll.0,
        ];
        for (i, joint) in j.joints.0.into_iter().enumerate() {
            s.position[i] = unfs(joint.position);
            s.confidence[i] = joint.confidence.0;
            s.pixel[i] = unfs(joint.pixel);
        }
        s
    }
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum DominantJson {
    None,
    Palm,
    Back,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct HandJson {
    wrist_yaw: F,
    confidence: F,
    pixel_count: u32,
    palm_pixels: u32,
    back_pixels: u32,
    window_area: u32,
    dominant: NamedOrRaw<DominantJson>,
    palm_up: bool,
    /// Recordings made before hands carried a source are the gloves'.
    #[serde(default = "gloves")]
    source: NamedOrRaw<SourceJson>,
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum SourceJson {
    Gloves,
    Landmarks,
    HandJoints,
}

fn gloves() -> NamedOrRaw<SourceJson> {
    NamedOrRaw::Named(SourceJson::Gloves)
}

impl From<&HandObservation> for HandJson {
    fn from(h: &HandObservation) -> Self {
        let dominant = match DominantColour::from_u8(h.dominant) {
            _ if h.dominant > 2 => NamedOrRaw::Raw(h.dominant.into()),
            DominantColour::None => NamedOrRaw::Named(DominantJson::None),
            DominantColour::Palm => NamedOrRaw::Named(DominantJson::Palm),
            DominantColour::Back => NamedOrRaw::Named(DominantJson::Back),
        };
        Self {
            wrist_yaw: F(h.wrist_yaw),
            confidence: F(h.confidence),
            pixel_count: h.pixel_count,
            palm_pixels: h.palm_pixels,
            back_pixels: h.back_pixels,
            window_area: h.window_area,
            dominant,
            palm_up: h.palm_up != 0,
            source: match HandSource::from_u8(h.source) {
                _ if h.source > 2 => NamedOrRaw::Raw(h.source.into()),
                HandSource::Gloves => NamedOrRaw::Named(SourceJson::Gloves),
                HandSource::Landmarks => NamedOrRaw::Named(SourceJson::Landmarks),
                HandSource::HandJoints => NamedOrRaw::Named(SourceJson::HandJoints),
            },
        }
    }
}

impl From<HandJson> for HandObservation {
    fn from(h: HandJson) -> Self {
        let dominant = match h.dominant {
            NamedOrRaw::Named(DominantJson::None) => DominantColour::None as u8,
            NamedOrRaw::Named(DominantJson::Palm) => DominantColour::Palm as u8,
            NamedOrRaw::Named(DominantJson::Back) => DominantColour::Back as u8,
            NamedOrRaw::Raw(v) => v.min(u8::MAX.into()) as u8,
        };
        Self {
            wrist_yaw: h.wrist_yaw.0,
            confidence: h.confidence.0,
            pixel_count: h.pixel_count,
            palm_pixels: h.palm_pixels,
            back_pixels: h.back_pixels,
            window_area: h.window_area,
            dominant,
            palm_up: h.palm_up as u8,
            source: match h.source {
                NamedOrRaw::Named(SourceJson::Gloves) => HandSource::Gloves as u8,
                NamedOrRaw::Named(SourceJson::Landmarks) => HandSource::Landmarks as u8,
                NamedOrRaw::Named(SourceJson::HandJoints) => HandSource::HandJoints as u8,
                NamedOrRaw::Raw(v) => v.min(u8::MAX.into()) as u8,
            },
            _pad: [0; 1],
        }
    }
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct HandsJson {
    header: HeaderJson,
    /// The person's left hand (index 0).
    left: HandJson,
    right: HandJson,
}

impl From<&Hands> for HandsJson {
    fn from(h: &Hands) -> Self {
        Self {
            header: (&h.header).into(),
            left: (&h.hands[0]).into(),
            right: (&h.hands[1]).into(),
        }
    }
}

impl From<HandsJson> for Hands {
    fn from(j: HandsJson) -> Self {
        Self {
            header: j.header.into(),
            hands: [j.left.into(), j.right.into()],
        }
    }
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct PoseJson {
    header: HeaderJson,
    joints: PepperJoints<F>,
}

impl From<&Pose> for PoseJson {
    fn from(p: &Pose) -> Self {
        Self {
            header: (&p.header).into(),
            joints: Named::new(fs(p.joints)),
        }
    }
}

impl From<PoseJson> for Pose {
    fn from(j: PoseJson) -> Self {
        Self {
            header: j.header.into(),
            joints: unfs(j.joints.0),
        }
    }
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum RobotKindJson {
    Command,
    UtteranceStarted,
    UtteranceDone,
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum UtteranceEndJson {
    Finished,
    Stopped,
}

/// Robot messages written before the status existed read as finished.
fn finished() -> NamedOrRaw<UtteranceEndJson> {
    NamedOrRaw::Named(UtteranceEndJson::Finished)
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RobotCommandJson {
    header: HeaderJson,
    kind: NamedOrRaw<RobotKindJson>,
    #[serde(default = "finished")]
    status: NamedOrRaw<UtteranceEndJson>,
    send_ns: u64,
    utterance_id: u64,
    joints: PepperJoints<F>,
    clamped: u32,
}

impl From<&RobotCommand> for RobotCommandJson {
    fn from(c: &RobotCommand) -> Self {
        let kind = match RobotEventKind::from_u8(c.kind) {
            Some(RobotEventKind::Command) => NamedOrRaw::Named(RobotKindJson::Command),
            Some(RobotEventKind::UtteranceStarted) => {
                NamedOrRaw::Named(RobotKindJson::UtteranceStarted)
            }
            Some(RobotEventKind::UtteranceDone) => NamedOrRaw::Named(RobotKindJson::UtteranceDone),
            None => NamedOrRaw::Raw(c.kind.into()),
        };
        let status = match UtteranceEnd::from_u8(c.status) {
            Some(UtteranceEnd::Finished) => finished(),
            Some(UtteranceEnd::Stopped) => NamedOrRaw::Named(UtteranceEndJson::Stopped),
            None => NamedOrRaw::Raw(c.status.into()),
        };
        Self {
            header: (&c.header).into(),
            kind,
            status,
            send_ns: c.send_ns,
            utterance_id: c.utterance_id,
            joints: Named::new(fs(c.joints)),
            clamped: c.clamped,
        }
    }
}

impl From<RobotCommandJson> for RobotCommand {
    fn from(j: RobotCommandJson) -> Self {
        let kind = match j.kind {
            NamedOrRaw::Named(RobotKindJson::Command) => RobotEventKind::Command as u8,
            NamedOrRaw::Named(RobotKindJson::UtteranceStarted) => {
                RobotEventKind::UtteranceStarted as u8
            }
            NamedOrRaw::Named(RobotKindJson::UtteranceDone) => RobotEventKind::UtteranceDone as u8,
            NamedOrRaw::Raw(v) => v.min(u8::MAX.into()) as u8,
        };
        let status = match j.status {
            NamedOrRaw::Named(UtteranceEndJson::Finished) => UtteranceEnd::Finished as u8,
            NamedOrRaw::Named(UtteranceEndJson::Stopped) => UtteranceEnd::Stopped as u8,
            NamedOrRaw::Raw(v) => v.min(u8::MAX.into()) as u8,
        };
        Self {
            header: j.header.into(),
            send_ns: j.send_ns,
            utterance_id: j.utterance_id,
            joints: unfs(j.joints.0),
            clamped: j.clamped,
            kind,
            status,
            _pad: [0; 2],
        }
    }
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct IntrinsicsJson {
    fx: F,
    fy: F,
    cx: F,
    cy: F,
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum PixelFormatJson {
    Bgr8,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct CameraHeaderJson {
    header: HeaderJson,
    width: u32,
    height: u32,
    stride: u32,
    pixel_format: NamedOrRaw<PixelFormatJson>,
    intrinsics: IntrinsicsJson,
}

impl From<&CameraHeader> for CameraHeaderJson {
    fn from(c: &CameraHeader) -> Self {
        Self {
            header: (&c.header).into(),
            width: c.width,
            height: c.height,
            stride: c.stride,
            pixel_format: if c.pixel_format == PixelFormat::Bgr8 as u32 {
                NamedOrRaw::Named(PixelFormatJson::Bgr8)
            } else {
                NamedOrRaw::Raw(c.pixel_format)
            },
            intrinsics: IntrinsicsJson {
                fx: F(c.intrinsics.fx),
                fy: F(c.intrinsics.fy),
                cx: F(c.intrinsics.cx),
                cy: F(c.intrinsics.cy),
            },
        }
    }
}

impl From<CameraHeaderJson> for CameraHeader {
    fn from(j: CameraHeaderJson) -> Self {
        Self {
            header: j.header.into(),
            width: j.width,
            height: j.height,
            stride: j.stride,
            pixel_format: match j.pixel_format {
                NamedOrRaw::Named(PixelFormatJson::Bgr8) => PixelFormat::Bgr8 as u32,
                NamedOrRaw::Raw(v) => v,
            },
            intrinsics: Intrinsics {
                fx: j.intrinsics.fx.0,
                fy: j.intrinsics.fy.0,
                cx: j.intrinsics.cx.0,
                cy: j.intrinsics.cy.0,
            },
        }
    }
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct UnitsRequestJson {
    count: u32,
    seed: u64,
}

impl From<&UnitsRequest> for UnitsRequestJson {
    fn from(r: &UnitsRequest) -> Self {
        Self {
            count: r.count,
            seed: r.seed,
        }
    }
}

impl From<UnitsRequestJson> for UnitsRequest {
    fn from(j: UnitsRequestJson) -> Self {
        Self {
            count: j.count,
            _pad: 0,
            seed: j.seed,
        }
    }
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct UnitJson {
    poses: [PepperJoints<F>; UNIT_POSES],
}

impl From<&Unit> for UnitJson {
    fn from(u: &Unit) -> Self {
        Self {
            poses: u.poses.map(|p| Named::new(fs(p))),
        }
    }
}

impl From<UnitJson> for Unit {
    fn from(j: UnitJson) -> Self {
        Self {
            poses: j.poses.map(|p| unfs(p.0)),
        }
    }
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SpeechRequestJson {
    text: String,
    wav_path: Option<String>,
    duration_s: F,
}

impl From<&SpeechRequest> for SpeechRequestJson {
    fn from(r: &SpeechRequest) -> Self {
        Self {
            text: r.text().to_string(),
            wav_path: r.wav_path().map(str::to_string),
            duration_s: F(r.duration_s),
        }
    }
}

impl TryFrom<SpeechRequestJson> for SpeechRequest {
    type Error = crate::msg::TextTooLong;
    fn try_from(j: SpeechRequestJson) -> Result<Self, Self::Error> {
        let mut r = SpeechRequest::new(&j.text, None, j.wav_path.as_deref())?;
        r.duration_s = j.duration_s.0;
        Ok(r)
    }
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SpeechResponseJson {
    accepted: bool,
    id: u64,
    duration_s: F,
    units: u32,
    reason: String,
}

impl From<&SpeechResponse> for SpeechResponseJson {
    fn from(r: &SpeechResponse) -> Self {
        Self {
            accepted: r.accepted != 0,
            id: r.id,
            duration_s: F(r.duration_s),
            units: r.units,
            reason: r.reason().to_string(),
        }
    }
}

impl TryFrom<SpeechResponseJson> for SpeechResponse {
    type Error = crate::msg::TextTooLong;
    fn try_from(j: SpeechResponseJson) -> Result<Self, Self::Error> {
        if j.reason.len() > MAX_REASON {
            return Err(crate::msg::TextTooLong::TooLong {
                what: "refusal reason",
                len: j.reason.len(),
                max: MAX_REASON,
            });
        }
        let mut r = SpeechResponse::refused(&j.reason);
        r.accepted = j.accepted as u8;
        r.id = j.id;
        r.duration_s = j.duration_s.0;
        r.units = j.units;
        Ok(r)
    }
}
