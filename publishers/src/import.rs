//! Importers of the real Kinect recordings (pure: text in, skeleton frames out).
//!
//! Every importer converts its sensor's camera space into the skeleton frame and its joint
//! set into the design's 15 joints, the same way:
//!
//! - Frame: Kinect camera space (v1 and v2 alike) has X to the sensor's left, Y up, Z away
//!   from the sensor, metres. The skeleton frame has x away, y to the sensor's left, z up,
//!   so `skeleton = [Kinect Z, Kinect X, Kinect Y]` (a cyclic permutation: both frames are
//!   right-handed). Checked on every recording in `../shared/data/`: the person's
//!   `ShoulderLeft` has negative Kinect X, so their left shoulder lands at negative y, as
//!   REP 103 says it must for a person facing the sensor.
//! - Joints (the design's "Importers' joint mapping"): neck = v2 SpineShoulder / v1
//!   ShoulderCenter, torso = v2 SpineMid / v1 Spine, hand = the Kinect Hand joint (palm
//!   centre), foot = Ankle.
//! - Tracking: a joint at exactly (0, 0, 0), with a NaN, a tracking state 0 (v2 CSV) or a
//!   w of 0 (v1) is untracked. Frames before the first tracked one are skipped; an
//!   untracked frame after it is kept as a gap (`tracked = 0`), nothing interpolated.
//! - Time: `t` is seconds from the first kept frame.
//!
//! Confidence: 1 for a tracked joint, 0.5 for a v2 "inferred" one (state 1).
//!
//! Hands: a Kinect v2 file with `HandTip` and `Thumb` joints (the 25-joint files) also
//! gives each frame's wrist yaw ([`kinect2_hands`]), the `_with_hands` parsers return
//! them beside the frames; a file without them (the Krajjat talk's 21 joints) gives
//! hands that are not seen (confidence 0), never a guessed yaw.

use gesticulate_runtime::msg::{HandSource, Hands, Skeleton};
use gesticulate_runtime::pepper::Side;
use gesticulate_runtime::skeleton::{SkeletonJoint, SKELETON_JOINTS};
use nalgebra::Vector3;

use crate::camera_pose::hands::{hand_observation, ArmLandmarks};
use crate::csv::SkeletonFrame;

/// Frames with what the sensor saw of the hands, one hands row a frame (same times).
pub type FramesAndHands = (Vec<SkeletonFrame>, Vec<(f64, Hands)>);

/// Least confidence of a hand tip or thumb that counts: only a tracked one (state 2).
/// Kinect v2 infers hand tips it cannot see by putting them on the forearm's line, which
/// would read as a confident, wrong yaw.
pub const MIN_HAND_POINT_CONFIDENCE: f32 = 1.0;

/// The Kinect v2 joints of one hand's reading, the person's left then right:
/// shoulder, other shoulder, elbow, wrist, thumb, hand tip.
const KINECT2_HAND_JOINTS: [[&str; 6]; 2] = [
    [
        "ShoulderLeft",
        "ShoulderRight",
        "ElbowLeft",
        "WristLeft",
        "ThumbLeft",
        "HandTipLeft",
    ],
    [
        "ShoulderRight",
        "ShoulderLeft",
        "ElbowRight",
        "WristRight",
        "ThumbRight",
        "HandTipRight",
    ],
];

/// Both hands of one Kinect v2 frame from its joints (`joint(name)`: camera space and
/// confidence, `None` when the file has no such joint): the wrist yaw by Pepper's chain as
/// the markerless source measures it ([`hand_observation`]), the thumb standing for the
/// index side and the hand tip for the hand's axis (both orient the palm's plane the same
/// way as index and pinky do). A hand whose thumb or tip is not tracked
/// ([`MIN_HAND_POINT_CONFIDENCE`]), or whose arm is not seen, is not seen.
fn kinect2_hands(joint: impl Fn(&str) -> Option<KinectJoint>) -> Hands {
    let mut out = Hands::default();
    for (slot, (names, side)) in KINECT2_HAND_JOINTS
        .iter()
        .zip([Side::Left, Side::Right])
        .enumerate()
    {
        let Some(points) = names.iter().map(|n| joint(n)).collect::<Option<Vec<_>>>() else {
            continue;
        };
        let confidence = points.iter().map(|k| k.confidence).fold(1.0, f32::min);
        let hand_points_tracked = points[4..]
            .iter()
            .all(|k| k.confidence >= MIN_HAND_POINT_CONFIDENCE);
        if confidence <= 0.0 || !hand_points_tracked {
            continue;
        }
        let at = |k: usize| Vector3::from(kinect_to_skeleton_frame(points[k].position));
        let arm = ArmLandmarks {
            shoulder: at(0),
            other_shoulder: at(1),
            elbow: at(2),
            wrist: at(3),
            index: at(4),
            pinky: at(5),
        };
        if let Some(h) = hand_observation(&arm, side, confidence, HandSource::HandJoints) {
            out.hands[slot] = h;
        }
    }
    out
}

/// Kinect v2 SDK joints (`JointType`), in SDK order.
pub const KINECT2_JOINTS: [&str; 25] = [
    "SpineBase",
    "SpineMid",
    "Neck",
    "Head",
    "ShoulderLeft",
    "ElbowLeft",
    "WristLeft",
    "HandLeft",
    "ShoulderRight",
    "ElbowRight",
    "WristRight",
    "HandRight",
    "HipLeft",
    "KneeLeft",
    "AnkleLeft",
    "FootLeft",
    "HipRight",
    "KneeRight",
    "AnkleRight",
    "FootRight",
    "SpineShoulder",
    "HandTipLeft",
    "ThumbLeft",
    "HandTipRight",
    "ThumbRight",
];

/// Kinect v1 SDK joints (`NUI_SKELETON_POSITION_INDEX`), in SDK order.
pub const KINECT1_JOINTS: [&str; 20] = [
    "HipCenter",
    "Spine",
    "ShoulderCenter",
    "Head",
    "ShoulderLeft",
    "ElbowLeft",
    "WristLeft",
    "HandLeft",
    "ShoulderRight",
    "ElbowRight",
    "WristRight",
    "HandRight",
    "HipLeft",
    "KneeLeft",
    "AnkleLeft",
    "FootLeft",
    "HipRight",
    "KneeRight",
    "AnkleRight",
    "FootRight",
];

/// The Kinect v2 joint of each skeleton joint, in skeleton order.
pub const KINECT2_MAPPING: [&str; SKELETON_JOINTS] = [
    "Head",
    "SpineShoulder",
    "SpineMid",
    "ShoulderLeft",
    "ElbowLeft",
    "HandLeft",
    "ShoulderRight",
    "ElbowRight",
    "HandRight",
    "HipLeft",
    "KneeLeft",
    "AnkleLeft",
    "HipRight",
    "KneeRight",
    "AnkleRight",
];

/// The Kinect v1 joint of each skeleton joint, in skeleton order.
pub const KINECT1_MAPPING: [&str; SKELETON_JOINTS] = [
    "Head",
    "ShoulderCenter",
    "Spine",
    "ShoulderLeft",
    "ElbowLeft",
    "HandLeft",
    "ShoulderRight",
    "ElbowRight",
    "HandRight",
    "HipLeft",
    "KneeLeft",
    "AnkleLeft",
    "HipRight",
    "KneeRight",
    "AnkleRight",
];

/// A line of a recording that breaks its format.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}:{line}: {problem}")]
pub struct ImportError {
    pub file: String,
    /// 1-based line number.
    pub line: usize,
    pub problem: Problem,
}

/// How a line broke its format.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Problem {
    #[error("empty file")]
    Empty,
    #[error("{found} fields, expected {expected}")]
    Fields { found: usize, expected: usize },
    #[error("field `{field}`: `{text}` is not a number")]
    NotANumber { field: String, text: String },
    #[error("field `{field}`: {value} is not finite")]
    NotFinite { field: String, value: f64 },
    #[error("field `{field}`: tracking state `{text}` is not 0, 1 or 2")]
    TrackingState { field: String, text: String },
    #[error("no header line starting with `Timestamp` (Kinect v2 TSV)")]
    NoHeader,
    #[error("the header has no column `{column}`")]
    MissingColumn { column: String },
    #[error("field `{field}`: {value} is implausible ({bound})")]
    Implausible {
        field: String,
        value: f64,
        bound: &'static str,
    },
    #[error("time {t} s does not come after the previous line's {previous} s")]
    TimeNotIncreasing { t: f64, previous: f64 },
    #[error("time {t} s is {span} s after the first line's: longer than any recording (at most {MAX_SPAN_S} s)")]
    TimeSpan { t: f64, span: f64 },
    #[error("no frames (lines with a tracked joint)")]
    NoFrames,
}

/// Longest a recording may last (s): a day. A line whose time lies further from the
/// first is corrupt, and resampling such a span would make billions of poses.
pub const MAX_SPAN_S: f64 = 86_400.0;
/// Largest |coordinate| of a Kinect joint (m): the sensor sees a few metres, and a value
/// past f32's range would silently become an untracked joint.
pub const MAX_POSITION_M: f64 = 1e3;

/// The times of a recording's lines, checked as they come: strictly increasing, and
/// within [`MAX_SPAN_S`] of the first.
#[derive(Default)]
struct Times {
    first: Option<f64>,
    previous: Option<f64>,
}

impl Times {
    fn check(&mut self, p: &LineParser, t: f64) -> Result<f64, ImportError> {
        if let Some(previous) = self.previous.filter(|&previous| t <= previous) {
            return Err(p.error(Problem::TimeNotIncreasing { t, previous }));
        }
        let first = *self.first.get_or_insert(t);
        let span = t - first;
        if span > MAX_SPAN_S {
            return Err(p.error(Problem::TimeSpan { t, span }));
        }
        self.previous = Some(t);
        Ok(t)
    }
}

/// Position of the index of each skeleton joint in `names` (panics only on a bad table).
fn mapping_indices(names: &[&str], mapping: &[&str; SKELETON_JOINTS]) -> [usize; SKELETON_JOINTS] {
    std::array::from_fn(|i| {
        names
            .iter()
            .position(|n| *n == mapping[i])
            .expect("mapping names a joint of the table")
    })
}

/// Kinect camera space -> skeleton frame (see the module doc).
pub fn kinect_to_skeleton_frame([x, y, z]: [f64; 3]) -> [f32; 3] {
    [z as f32, x as f32, y as f32]
}

/// One Kinect joint of one line: camera-space position and confidence (0 untracked).
#[derive(Debug, Clone, Copy)]
struct KinectJoint {
    position: [f64; 3],
    confidence: f32,
}

impl KinectJoint {
    fn new(position: [f64; 3], confidence: f32) -> Self {
        let untracked = position == [0.0; 3] || position.iter().any(|v| v.is_nan());
        Self {
            position,
            confidence: if untracked { 0.0 } else { confidence },
        }
    }
}

/// Builds frames from (time s, mapped joints) rows: skips frames before tracking starts,
/// keeps gaps, makes time relative to the first kept frame. No tracked frame at all is an
/// error at `last_line`.
fn assemble(
    rows: Vec<(f64, [KinectJoint; SKELETON_JOINTS], Hands)>,
    file: &str,
    last_line: usize,
) -> Result<FramesAndHands, ImportError> {
    let mut frames = Vec::with_capacity(rows.len());
    let mut hands_rows = Vec::with_capacity(rows.len());
    let mut t0 = None;
    for (t, joints, hands) in rows {
        let mut skeleton = Skeleton::untracked();
        for (joint, k) in SkeletonJoint::ALL.into_iter().zip(joints) {
            skeleton.set_joint(
                joint,
                Some(kinect_to_skeleton_frame(k.position)),
                k.confidence,
            );
        }
        let tracked = skeleton.confidence.iter().any(|&c| c > 0.0);
        if !tracked && t0.is_none() {
            continue;
        }
        let t0 = *t0.get_or_insert(t);
        skeleton.tracked = u8::from(tracked);
        let t = t - t0;
        skeleton.source_time = t as f32;
        frames.push(SkeletonFrame { t, skeleton });
        hands_rows.push((t, hands));
    }
    if frames.is_empty() {
        return Err(ImportError {
            file: file.to_string(),
            line: last_line.max(1),
            problem: Problem::NoFrames,
        });
    }
    Ok((frames, hands_rows))
}

/// The lines of a text that are not blank, with their 1-based numbers, `\r` stripped
/// (and a byte-order mark before the first).
fn lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.strip_prefix('\u{feff}')
        .unwrap_or(text)
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim_end_matches('\r')))
        .filter(|(_, l)| !l.trim().is_empty())
}

/// Parses a line's fields, naming the line in errors.
struct LineParser<'a> {
    file: &'a str,
    line: usize,
}

impl LineParser<'_> {
    fn error(&self, problem: Problem) -> ImportError {
        ImportError {
            file: self.file.to_string(),
            line: self.line,
            problem,
        }
    }

    fn fields(&self, found: usize, expected: usize) -> Result<(), ImportError> {
        if found == expected {
            Ok(())
        } else {
            Err(self.error(Problem::Fields { found, expected }))
        }
    }

    /// A number; NaN is allowed (it marks an untracked joint) unless `finite`.
    fn number(
        &self,
        text: &str,
        field: impl Fn() -> String,
        finite: bool,
    ) -> Result<f64, ImportError> {
        let text = text.trim();
        let value: f64 = text.parse().map_err(|_| {
            self.error(Problem::NotANumber {
                field: field(),
                text: text.chars().take(40).collect(),
            })
        })?;
        if value.is_infinite() || (finite && value.is_nan()) {
            return Err(self.error(Problem::NotFinite {
                field: field(),
                value,
            }));
        }
        Ok(value)
    }

    fn position(
        &self,
        texts: &[&str],
        joint: &str,
        axes: [&str; 3],
    ) -> Result<[f64; 3], ImportError> {
        let mut p = [0.0; 3];
        for (k, v) in p.iter_mut().enumerate() {
            *v = self.coordinate(texts[k], || format!("{joint}{}", axes[k]))?;
        }
        Ok(p)
    }

    /// A coordinate (m): a number, NaN (untracked) or within [`MAX_POSITION_M`].
    fn coordinate(&self, text: &str, field: impl Fn() -> String) -> Result<f64, ImportError> {
        let v = self.number(text, &field, false)?;
        if v.abs() > MAX_POSITION_M {
            return Err(self.error(Problem::Implausible {
                field: field(),
                value: v,
                bound: "a position beyond 1 km of the sensor",
            }));
        }
        Ok(v)
    }
}

fn empty_error(file: &str) -> ImportError {
    ImportError {
        file: file.to_string(),
        line: 1,
        problem: Problem::Empty,
    }
}

/// Kinect v2 CSV (`laban/`): no header; a line is the timestamp in 100 ns ticks, then for
/// each of the 25 SDK joints `x,y,z,state` (2 tracked, 1 inferred, 0 not tracked), with
/// or without a trailing comma.
pub fn parse_kinect2_csv(text: &str, file: &str) -> Result<Vec<SkeletonFrame>, ImportError> {
    parse_kinect2_csv_with_hands(text, file).map(|(frames, _)| frames)
}

/// [`parse_kinect2_csv`], with each frame's hands from its HandTip and Thumb joints.
pub fn parse_kinect2_csv_with_hands(text: &str, file: &str) -> Result<FramesAndHands, ImportError> {
    const FIELDS: usize = 1 + 4 * 25;
    let index = mapping_indices(&KINECT2_JOINTS, &KINECT2_MAPPING);
    let mut rows = Vec::new();
    let (mut times, mut last_line) = (Times::default(), 0);
    for (line, l) in lines(text) {
        let p = LineParser { file, line };
        last_line = line;
        let l = l.trim_end();
        let fields: Vec<&str> = l.strip_suffix(',').unwrap_or(l).split(',').collect();
        p.fields(fields.len(), FIELDS)?;
        let t = times.check(&p, p.number(fields[0], || "timestamp".into(), true)? * 1e-7)?;
        // Every joint is checked, mapped or not: a corrupt line is corrupt.
        let mut all = [KinectJoint::new([0.0; 3], 0.0); 25];
        for (k, (joint, name)) in all.iter_mut().zip(KINECT2_JOINTS).enumerate() {
            let f = &fields[1 + 4 * k..5 + 4 * k];
            let position = p.position(f, name, [".x", ".y", ".z"])?;
            let confidence = match f[3].trim() {
                "2" => 1.0,
                "1" => 0.5,
                "0" => 0.0,
                other => {
                    return Err(p.error(Problem::TrackingState {
                        field: format!("{name}.state"),
                        text: other.chars().take(40).collect(),
                    }))
                }
            };
            *joint = KinectJoint::new(position, confidence);
        }
        let hands = kinect2_hands(|name| {
            KINECT2_JOINTS
                .iter()
                .position(|n| *n == name)
                .map(|k| all[k])
        });
        rows.push((t, index.map(|k| all[k]), hands));
    }
    if rows.is_empty() {
        return Err(empty_error(file));
    }
    assemble(rows, file, last_line)
}

/// Kinect v2 TSV (`krajjat/`): `key<TAB>value` metadata lines, then a header line
/// `Timestamp<TAB>Head_X<TAB>Head_Y...` naming joints, then one line a frame, timestamp
/// in seconds. The columns are found by name, so their order and extra joints do not
/// matter; every joint of the mapping must be there.
pub fn parse_kinect2_tsv(text: &str, file: &str) -> Result<Vec<SkeletonFrame>, ImportError> {
    parse_kinect2_tsv_with_hands(text, file).map(|(frames, _)| frames)
}

/// [`parse_kinect2_tsv`], with each frame's hands from its HandTip and Thumb columns when
/// it has them (every joint counts as tracked: the format has no states); without them
/// the hands are not seen.
pub fn parse_kinect2_tsv_with_hands(text: &str, file: &str) -> Result<FramesAndHands, ImportError> {
    let mut it = lines(text);
    let mut last_line = 0;
    let (header_line, header) = loop {
        match it.next() {
            Some((n, l)) if l.trim_start().starts_with("Timestamp\t") => break (n, l),
            Some((n, _)) => last_line = n,
            None if last_line == 0 => return Err(empty_error(file)),
            None => {
                return Err(ImportError {
                    file: file.to_string(),
                    line: last_line,
                    problem: Problem::NoHeader,
                })
            }
        }
    };
    let columns: Vec<&str> = header.split('\t').map(str::trim).collect();
    let hp = LineParser {
        file,
        line: header_line,
    };
    // A joint's X, Y and Z columns, or the first of them the header lacks.
    let column_of = |name: &str| -> Result<[usize; 3], String> {
        let mut cols = [0; 3];
        for (k, axis) in ["X", "Y", "Z"].iter().enumerate() {
            let column = format!("{name}_{axis}");
            cols[k] = columns.iter().position(|c| *c == column).ok_or(column)?;
        }
        Ok(cols)
    };
    let mut index = [[0usize; 3]; SKELETON_JOINTS];
    for (slot, name) in index.iter_mut().zip(KINECT2_MAPPING) {
        *slot = column_of(name).map_err(|column| hp.error(Problem::MissingColumn { column }))?;
    }
    let hand_columns: Vec<(&str, [usize; 3])> = KINECT2_HAND_JOINTS
        .iter()
        .flatten()
        .filter_map(|n| Some((*n, column_of(n).ok()?)))
        .collect();
    let mut rows = Vec::new();
    let mut values = Vec::with_capacity(columns.len());
    let (mut times, mut last_line) = (Times::default(), header_line);
    for (line, l) in it {
        let p = LineParser { file, line };
        last_line = line;
        let fields: Vec<&str> = l.split('\t').collect();
        p.fields(fields.len(), columns.len())?;
        let t = times.check(&p, p.number(fields[0], || "Timestamp".into(), true)?)?;
        // Every column is checked, mapped or not: a corrupt line is corrupt.
        values.clear();
        for (text, column) in fields.iter().zip(&columns).skip(1) {
            values.push(p.coordinate(text, || column.to_string())?);
        }
        let at = |cols: [usize; 3]| KinectJoint::new(cols.map(|c| values[c - 1]), 1.0);
        let joints = index.map(at);
        let hands = kinect2_hands(|name| {
            hand_columns
                .iter()
                .find(|(n, _)| *n == name)
                .map(|(_, cols)| at(*cols))
        });
        rows.push((t, joints, hands));
    }
    assemble(rows, file, last_line)
}

/// Kinect v1 MSRC-12 (`msrc12-beat/`): space separated; a line is the timestamp in
/// microseconds, then for each of the 20 SDK joints `x y z w` (w 1, or 0 with all zeros
/// before tracking starts).
pub fn parse_msrc12(text: &str, file: &str) -> Result<Vec<SkeletonFrame>, ImportError> {
    const FIELDS: usize = 1 + 4 * 20;
    let index = mapping_indices(&KINECT1_JOINTS, &KINECT1_MAPPING);
    let mut rows = Vec::new();
    let (mut times, mut last_line) = (Times::default(), 0);
    for (line, l) in lines(text) {
        let p = LineParser { file, line };
        last_line = line;
        let fields: Vec<&str> = l.split_whitespace().collect();
        p.fields(fields.len(), FIELDS)?;
        let t = times.check(&p, p.number(fields[0], || "timestamp".into(), true)? * 1e-6)?;
        let mut all = [KinectJoint::new([0.0; 3], 0.0); 20];
        for (k, (joint, name)) in all.iter_mut().zip(KINECT1_JOINTS).enumerate() {
            let f = &fields[1 + 4 * k..5 + 4 * k];
            let position = p.position(f, name, [".x", ".y", ".z"])?;
            let w = p.number(f[3], || format!("{name}.w"), false)?;
            let confidence = if w.is_nan() || w == 0.0 { 0.0 } else { 1.0 };
            *joint = KinectJoint::new(position, confidence);
        }
        rows.push((t, index.map(|k| all[k]), Hands::default()));
    }
    if rows.is_empty() {
        return Err(empty_error(file));
    }
    assemble(rows, file, last_line).map(|(frames, _)| frames)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v2_line(ticks: u64, zero_head: bool) -> String {
        let mut s = ticks.to_string();
        for (i, name) in KINECT2_JOINTS.iter().enumerate() {
            let (x, y, z, state) = match *name {
                "Head" if zero_head => (0.0, 0.0, 0.0, 0),
                "Head" => (0.0, 0.6, 2.5, 2),
                "ShoulderLeft" => (-0.2, 0.4, 2.5, 2),
                "ShoulderRight" => (0.2, 0.4, 2.5, 1),
                _ => (0.01 * i as f64, 0.1, 2.5, 2),
            };
            s.push_str(&format!(",{x},{y},{z},{state}"));
        }
        s.push(',');
        s
    }

    #[test]
    fn kinect2_csv_converts_frame_and_confidence() {
        let text = format!(
            "{}\n{}\n",
            v2_line(1_000_000, false),
            v2_line(1_333_333, true)
        );
        let f = parse_kinect2_csv(&text, "a.csv").unwrap();
        assert_eq!(f.len(), 2);
        assert_eq!(f[0].t, 0.0);
        assert!((f[1].t - 0.0333333).abs() < 1e-6);
        let s = &f[0].skeleton;
        assert_eq!(s.joint(SkeletonJoint::Head), Some([2.5, 0.0, 0.6]));
        assert_eq!(s.joint(SkeletonJoint::LeftShoulder), Some([2.5, -0.2, 0.4]));
        assert_eq!(s.confidence[SkeletonJoint::RightShoulder.index()], 0.5);
        assert_eq!(f[1].skeleton.joint(SkeletonJoint::Head), None);
        assert_eq!(f[1].skeleton.tracked, 1);
    }

    #[test]
    fn frames_before_tracking_are_skipped_and_gaps_kept() {
        let zeros = |t: u64| format!("{t}{}", " 0 0 0 0".repeat(20));
        let tracked = |t: u64| format!("{t}{}", " 0.1 0.2 2.0 1".repeat(20));
        let text = [zeros(0), tracked(33_000), zeros(66_000), tracked(99_000)].join("\r\n");
        let f = parse_msrc12(&text, "m.csv").unwrap();
        assert_eq!(f.len(), 3);
        assert_eq!(f[0].t, 0.0);
        assert_eq!(
            [
                f[0].skeleton.tracked,
                f[1].skeleton.tracked,
                f[2].skeleton.tracked
            ],
            [1, 0, 1]
        );
        assert!(f[1].skeleton.position.iter().flatten().all(|v| v.is_nan()));
        assert!((f[2].t - 0.066).abs() < 1e-9);
    }

    #[test]
    fn tsv_finds_columns_by_name_and_reports_missing_ones() {
        let mut header = vec!["Timestamp".to_string()];
        for j in KINECT2_MAPPING.iter().rev() {
            for a in ["X", "Y", "Z"] {
                header.push(format!("{j}_{a}"));
            }
        }
        let row: Vec<String> = std::iter::once("0.5".to_string())
            .chain((1..header.len()).map(|i| format!("{}", i as f64 * 0.01)))
            .collect();
        let text = format!("Date\tx\n{}\n{}", header.join("\t"), row.join("\t"));
        let f = parse_kinect2_tsv(&text, "k.tsv").unwrap();
        assert_eq!(f.len(), 1);
        // AnkleRight is first after the timestamp: columns 1..=3 -> x = Z, y = X, z = Y.
        assert_eq!(
            f[0].skeleton.joint(SkeletonJoint::RightFoot),
            Some([0.03, 0.01, 0.02])
        );
        let without_head = text.replace("Head_Y", "Hed_Y");
        let e = parse_kinect2_tsv(&without_head, "k.tsv").unwrap_err();
        assert_eq!(
            (e.line, e.problem),
            (
                2,
                Problem::MissingColumn {
                    column: "Head_Y".into()
                }
            )
        );
        let e = parse_kinect2_tsv("a\tb\nc\td\n", "k.tsv").unwrap_err();
        assert_eq!((e.line, e.problem), (2, Problem::NoHeader));
    }

    #[test]
    fn malformed_lines_name_file_and_line() {
        let good = v2_line(0, false);
        let (next, third) = (v2_line(1000, false), v2_line(2000, false));
        let cases = [
            (String::new(), 1, "empty file"),
            (format!("{good}\n{}", &next[..next.len() / 2]), 2, "fields"),
            (
                format!("{good}\n{next}\n{}", third.replacen(",0.6,", ",x0.6,", 1)),
                3,
                "is not a number",
            ),
            (
                format!("{good}\n{}", next.replacen(",2,", ",7,", 1)),
                2,
                "tracking state",
            ),
            (
                format!("{good}\n{}", next.replacen(",0.6,", ",inf,", 1)),
                2,
                "not finite",
            ),
        ];
        for (text, line, what) in cases {
            let e = parse_kinect2_csv(&text, "bad.csv").unwrap_err();
            let msg = e.to_string();
            assert_eq!(e.line, line, "{msg}");
            assert!(
                msg.starts_with(&format!("bad.csv:{line}: ")) && msg.contains(what),
                "{msg}"
            );
        }
        let e = parse_msrc12("1 2 3\n", "m.csv").unwrap_err();
        assert_eq!(
            e.problem,
            Problem::Fields {
                found: 3,
                expected: 81
            }
        );
    }

    #[test]
    fn times_must_increase_within_a_day_and_a_file_needs_frames() {
        let cases = [
            (
                vec![v2_line(10, false), v2_line(5, false)],
                2,
                "does not come after",
            ),
            (
                vec![v2_line(10, false), v2_line(10, false)],
                2,
                "does not come after",
            ),
            (
                vec![v2_line(10, false), v2_line(u64::MAX, false)],
                2,
                "longer than any recording",
            ),
            (
                vec![v2_line(10, true)
                    .replace(",2,", ",0,")
                    .replace(",1,", ",0,")],
                1,
                "no frames",
            ),
            (
                vec![v2_line(10, false).replacen(",0.6,", ",3.5e38,", 1)],
                1,
                "implausible",
            ),
        ];
        for (lines, line, what) in cases {
            let e = parse_kinect2_csv(&lines.join("\n"), "t.csv").unwrap_err();
            let msg = e.to_string();
            assert!(
                e.line == line && msg.starts_with("t.csv:") && msg.contains(what),
                "{msg}"
            );
        }
        // A header-only TSV and MSRC-12 lines going back in time.
        let e = parse_kinect2_tsv(&tsv_header(), "h.tsv").unwrap_err();
        assert_eq!((e.line, e.problem), (1, Problem::NoFrames));
        let row = |t: u64| format!("{t}{}", " 0.1 0.2 2.0 1".repeat(20));
        let e = parse_msrc12(&[row(33), row(0)].join("\n"), "m.csv").unwrap_err();
        assert!(
            matches!(e.problem, Problem::TimeNotIncreasing { .. }),
            "{e}"
        );
    }

    #[test]
    fn a_byte_order_mark_is_skipped() {
        let text = format!(
            "\u{feff}{}\n{}\n",
            v2_line(89810293609, false),
            v2_line(89810626942, false)
        );
        assert_eq!(parse_kinect2_csv(&text, "b.csv").unwrap().len(), 2);
    }

    /// A person facing the sensor, left forearm forward, the left hand as in a
    /// handshake (thumb up) or palm down (thumb inward), the right arm its mirror; hand
    /// tips in state `tip_state`.
    fn v2_hands_line(ticks: u64, palm_down: bool, tip_state: u8) -> String {
        let mut s = ticks.to_string();
        let thumb_left = if palm_down {
            (-0.17, 0.1, 2.18)
        } else {
            (-0.22, 0.15, 2.18)
        };
        for name in KINECT2_JOINTS {
            let (x, y, z) = match name.strip_suffix("Right") {
                Some(left) => {
                    let (x, y, z) = v2_left_arm(&format!("{left}Left"), thumb_left);
                    (-x, y, z)
                }
                None => v2_left_arm(name, thumb_left),
            };
            let state = if name.starts_with("HandTip") {
                tip_state
            } else {
                2
            };
            s.push_str(&format!(",{x},{y},{z},{state}"));
        }
        s
    }

    fn v2_left_arm(name: &str, thumb: (f64, f64, f64)) -> (f64, f64, f64) {
        match name {
            "ShoulderLeft" => (-0.2, 0.4, 2.5),
            "ElbowLeft" => (-0.22, 0.12, 2.5),
            "WristLeft" => (-0.22, 0.1, 2.25),
            "HandLeft" => (-0.22, 0.1, 2.2),
            "HandTipLeft" => (-0.22, 0.1, 2.12),
            "ThumbLeft" => thumb,
            "Head" => (0.0, 0.65, 2.5),
            _ => (0.0, 0.0, 2.5),
        }
    }

    #[test]
    fn kinect2_hand_joints_give_wrist_yaws_and_an_inferred_tip_none() {
        let text = format!(
            "{}\n{}\n{}\n",
            v2_hands_line(0, false, 2),
            v2_hands_line(333_333, true, 2),
            v2_hands_line(666_666, true, 1)
        );
        let (frames, hands) = parse_kinect2_csv_with_hands(&text, "h.csv").unwrap();
        assert_eq!(frames.len(), 3);
        assert_eq!(
            hands.iter().map(|(t, _)| *t).collect::<Vec<_>>(),
            frames.iter().map(|f| f.t).collect::<Vec<_>>()
        );
        let [shake, down] = [hands[0].1, hands[1].1];
        for h in [shake, down] {
            for o in h.hands {
                assert_eq!(o.source, HandSource::HandJoints as u8);
                assert_eq!(o.confidence, 1.0);
            }
            // The right arm is the left's mirror: the mirrored joint value.
            assert!(
                (h.hands[0].wrist_yaw + h.hands[1].wrist_yaw).abs() < 1e-4,
                "{h:?}"
            );
        }
        // A handshake is the hand's neutral turn; palm down is a quarter turn from it.
        assert!(shake.hands[0].wrist_yaw.abs() < 0.3, "{shake:?}");
        let turn = (down.hands[0].wrist_yaw - shake.hands[0].wrist_yaw).abs();
        assert!((turn - std::f32::consts::FRAC_PI_2).abs() < 0.3, "{turn}");
        // An inferred hand tip (state 1) is not seen.
        assert!(hands[2].1.hands.iter().all(|o| o.confidence == 0.0));
    }

    #[test]
    fn a_tsv_without_hand_joints_imports_with_its_wrists_unseen() {
        let row: Vec<String> = std::iter::once("0.5".to_string())
            .chain((1..=3 * KINECT2_MAPPING.len()).map(|i| format!("{}", i as f64 * 0.01)))
            .collect();
        let text = format!("{}\n{}\n", tsv_header(), row.join("\t"));
        let (frames, hands) = parse_kinect2_tsv_with_hands(&text, "k.tsv").unwrap();
        assert_eq!((frames.len(), hands.len()), (1, 1));
        assert_eq!(hands[0].1, Hands::default());
    }

    fn tsv_header() -> String {
        let mut header = vec!["Timestamp".to_string()];
        for j in KINECT2_MAPPING {
            for a in ["X", "Y", "Z"] {
                header.push(format!("{j}_{a}"));
            }
        }
        header.join("\t")
    }

    proptest::proptest! {
        #[test]
        fn parsers_never_panic(text in "[0-9a-zA-Z.,\\t \\r\\n-]{0,600}") {
            let _ = parse_kinect2_csv(&text, "p");
            let _ = parse_kinect2_tsv(&text, "p");
            let _ = parse_msrc12(&text, "p");
        }

        #[test]
        fn parsers_never_panic_on_any_text(text in "\\PC{0,300}") {
            let _ = parse_kinect2_csv(&text, "p");
            let _ = parse_kinect2_tsv(&text, "p");
            let _ = parse_msrc12(&text, "p");
        }

        #[test]
        fn a_cut_file_parses_or_names_a_line(cut in 0usize..4000) {
            let text = format!("{}\n{}\n", v2_line(0, false), v2_line(333_333, false));
            let cut = (0..=cut.min(text.len())).rev().find(|&c| text.is_char_boundary(c)).unwrap();
            if let Err(e) = parse_kinect2_csv(&text[..cut], "p") {
                proptest::prop_assert!(e.line >= 1 && e.line <= 2);
            }
        }
    }
}
