//! The project's two text formats: the skeleton CSV and the pose CSV.
//!
//! - Skeleton CSV: header `t,head_x,head_y,head_z,neck_x,...,right_foot_z` (the 15
//!   skeleton joints x 3, in the design's order), one row a frame, `t` in seconds, positions
//!   in metres in the skeleton frame; an untracked joint is `nan` in all three columns, and
//!   a row whose joints are all `nan` is a frame inside a tracking gap.
//! - Pose CSV: header `t,HeadYaw,HeadPitch,...,RHand` (the 14 Pepper joints), one row a
//!   pose, radians (Hand 0 closed .. 1 open).
//!
//! Parsed by hand (the format is fixed and small). Every error names the file and line, so
//! a bad recording is found, not guessed at. Readers also come as iterators over any
//! `BufRead` and writers over any `Write`, so callers can stream.

use std::fmt::Write as _;
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::marker::PhantomData;
use std::path::Path;

use crate::msg::Skeleton;
use crate::pepper::{PepperJoint, PEPPER_JOINTS};
use crate::skeleton::{SkeletonJoint, SKELETON_JOINTS};

/// One skeleton of a skeleton CSV: its time (s) and the skeleton (pixels and header unset).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SkeletonFrame {
    pub t: f64,
    pub skeleton: Skeleton,
}

/// One pose of a pose CSV: its time (s) and the 14 joint values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseFrame {
    pub t: f64,
    pub joints: [f32; PEPPER_JOINTS],
}

/// What went wrong reading or writing a CSV file.
#[derive(Debug, thiserror::Error)]
pub enum CsvError {
    /// The file could not be opened, read or written.
    #[error("{file}: {error}")]
    Io { file: String, error: std::io::Error },
    /// A line does not follow the format.
    #[error("{file}:{line}: {problem}")]
    Parse {
        file: String,
        /// 1-based line number.
        line: usize,
        problem: CsvProblem,
    },
}

impl CsvError {
    /// The line of a parse error.
    pub fn line(&self) -> Option<usize> {
        match self {
            CsvError::Parse { line, .. } => Some(*line),
            CsvError::Io { .. } => None,
        }
    }
}

/// How a line broke the format.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CsvProblem {
    #[error("empty file: expected the header `{expected}`")]
    Empty { expected: String },
    #[error("the header is not this format's: expected `{expected}`, found `{found}`")]
    Header { expected: String, found: String },
    #[error("{found} columns, expected {expected}")]
    Columns { found: usize, expected: usize },
    #[error("column `{column}`: `{text}` is not a number")]
    NotANumber { column: String, text: String },
    #[error("column `{column}`: {value} is not finite")]
    NotFinite { column: String, value: f64 },
    #[error("column `{column}`: {value} is implausible ({bound})")]
    Implausible {
        column: String,
        value: f64,
        bound: &'static str,
    },
    #[error("time {t} s does not come after the previous line's {previous} s")]
    TimeNotIncreasing { t: f64, previous: f64 },
}

/// Largest |t| of a row (s): a recording is far shorter than this; a larger time is a
/// corrupt line, which resampling would turn into billions of poses.
pub const MAX_TIME_S: f64 = 1e7;
/// Largest |coordinate| of a skeleton joint (m): sensors see a few metres, and a value
/// past f32's range would silently become an untracked joint.
pub const MAX_POSITION_M: f64 = 1e3;
/// Largest |joint value| of a pose (rad): Pepper's joints move within +-2.1 rad.
pub const MAX_JOINT_RAD: f64 = 10.0;

/// A row type of one of the two formats: its columns and its conversion to numbers.
pub trait CsvRow: Sized {
    /// Column names, `t` first.
    fn columns() -> Vec<String>;
    /// Builds a row from its values (as many as `columns()`, `t` finite).
    fn from_values(values: &[f64]) -> Self;
    /// The row's values, in column order.
    fn to_values(&self, out: &mut Vec<f64>);
    /// Whether a NaN value is allowed in column `i` (`t` never).
    fn allows_nan(i: usize) -> bool {
        i > 0
    }
    /// The largest magnitude a value of column `i` may have, and why (`t` first).
    fn bound(i: usize) -> (f64, &'static str) {
        match i {
            0 => (MAX_TIME_S, "a time beyond 1e7 s"),
            _ => Self::value_bound(),
        }
    }
    /// The largest magnitude of a value that is not `t`, and why.
    fn value_bound() -> (f64, &'static str);
}

impl CsvRow for SkeletonFrame {
    fn columns() -> Vec<String> {
        let mut c = vec!["t".to_string()];
        for j in SkeletonJoint::ALL {
            for axis in ["x", "y", "z"] {
                c.push(format!("{}_{axis}", j.name()));
            }
        }
        c
    }

    fn from_values(values: &[f64]) -> Self {
        let mut skeleton = Skeleton::untracked();
        for j in SkeletonJoint::ALL {
            let v = &values[1 + 3 * j.index()..4 + 3 * j.index()];
            let p = [v[0] as f32, v[1] as f32, v[2] as f32];
            // A joint with any nan column is untracked as a whole.
            skeleton.set_joint(j, Some(p), 1.0);
        }
        skeleton.tracked = u8::from(skeleton.confidence.iter().any(|&c| c > 0.0));
        skeleton.source_time = values[0] as f32;
        SkeletonFrame {
            t: values[0],
            skeleton,
        }
    }

    fn value_bound() -> (f64, &'static str) {
        (MAX_POSITION_M, "a position beyond 1 km of the sensor")
    }

    fn to_values(&self, out: &mut Vec<f64>) {
        out.push(self.t);
        for j in SkeletonJoint::ALL {
            match self.skeleton.joint(j) {
                Some(p) => out.extend(p.iter().map(|&v| v as f64)),
                None => out.extend([f64::NAN; 3]),
            }
        }
    }
}

impl CsvRow for PoseFrame {
    fn columns() -> Vec<String> {
        let mut c = vec!["t".to_string()];
        c.extend(PepperJoint::ALL.iter().map(|j| j.name().to_string()));
        c
    }

    fn from_values(values: &[f64]) -> Self {
        let mut joints = [0.0; PEPPER_JOINTS];
        for (j, v) in joints.iter_mut().zip(&values[1..]) {
            *j = *v as f32;
        }
        PoseFrame {
            t: values[0],
            joints,
        }
    }

    fn value_bound() -> (f64, &'static str) {
        (MAX_JOINT_RAD, "a joint angle beyond 10 rad")
    }

    fn to_values(&self, out: &mut Vec<f64>) {
        out.push(self.t);
        out.extend(self.joints.iter().map(|&v| v as f64));
    }
}

/// Streams the rows of a CSV of row type `T` from a reader.
pub struct CsvReader<R, T> {
    reader: R,
    file: String,
    columns: Vec<String>,
    line_no: usize,
    line: String,
    values: Vec<f64>,
    header_read: bool,
    failed: bool,
    /// The previous row's time, which the next must exceed.
    previous_t: Option<f64>,
    _row: PhantomData<T>,
}

/// UTF-8's byte-order mark, which some editors put at the start of a text file.
const BOM: &str = "\u{feff}";

impl<R: BufRead, T: CsvRow> CsvReader<R, T> {
    /// A reader over `reader`; `file` names it in errors.
    pub fn new(reader: R, file: impl Into<String>) -> Self {
        Self {
            reader,
            file: file.into(),
            columns: T::columns(),
            line_no: 0,
            line: String::new(),
            values: Vec::with_capacity(64),
            header_read: false,
            failed: false,
            previous_t: None,
            _row: PhantomData,
        }
    }

    fn parse_error(&self, problem: CsvProblem) -> CsvError {
        CsvError::Parse {
            file: self.file.clone(),
            line: self.line_no.max(1),
            problem,
        }
    }

    /// Reads the next line that is not blank; `None` at the end of the file.
    fn next_line(&mut self) -> Result<Option<()>, CsvError> {
        loop {
            self.line.clear();
            let mut bytes = Vec::new();
            let n = self
                .reader
                .read_until(b'\n', &mut bytes)
                .map_err(|error| CsvError::Io {
                    file: self.file.clone(),
                    error,
                })?;
            if n == 0 {
                return Ok(None);
            }
            self.line_no += 1;
            // Invalid UTF-8 becomes replacement characters, which then fail as text.
            let text = String::from_utf8_lossy(&bytes);
            let text = match self.line_no {
                1 => text.strip_prefix(BOM).unwrap_or(&text),
                _ => &text,
            };
            self.line.push_str(text);
            if !self.line.trim().is_empty() {
                return Ok(Some(()));
            }
        }
    }

    fn read_header(&mut self) -> Result<(), CsvError> {
        let expected = self.columns.join(",");
        if self.next_line()?.is_none() {
            return Err(self.parse_error(CsvProblem::Empty { expected }));
        }
        let found: Vec<&str> = self.line.trim().split(',').map(str::trim).collect();
        if found != self.columns {
            let found = self.line.trim().chars().take(120).collect();
            return Err(self.parse_error(CsvProblem::Header { expected, found }));
        }
        Ok(())
    }

    fn parse_row(&mut self) -> Result<T, CsvError> {
        self.values.clear();
        let line = self.line.trim();
        let found = line.split(',').count();
        if found != self.columns.len() {
            return Err(self.parse_error(CsvProblem::Columns {
                found,
                expected: self.columns.len(),
            }));
        }
        for (i, text) in line.split(',').enumerate() {
            let text = text.trim();
            let value: f64 = match text.parse() {
                Ok(v) => v,
                Err(_) => {
                    return Err(self.parse_error(CsvProblem::NotANumber {
                        column: self.columns[i].clone(),
                        text: text.chars().take(40).collect(),
                    }))
                }
            };
            if value.is_infinite() || (value.is_nan() && !T::allows_nan(i)) {
                return Err(self.parse_error(CsvProblem::NotFinite {
                    column: self.columns[i].clone(),
                    value,
                }));
            }
            let (bound, reason) = T::bound(i);
            if value.abs() > bound {
                return Err(self.parse_error(CsvProblem::Implausible {
                    column: self.columns[i].clone(),
                    value,
                    bound: reason,
                }));
            }
            self.values.push(value);
        }
        let t = self.values[0];
        if let Some(previous) = self.previous_t.filter(|&p| t <= p) {
            return Err(self.parse_error(CsvProblem::TimeNotIncreasing { t, previous }));
        }
        self.previous_t = Some(t);
        Ok(T::from_values(&self.values))
    }

    fn next_row(&mut self) -> Result<Option<T>, CsvError> {
        if !self.header_read {
            self.header_read = true;
            self.read_header()?;
        }
        match self.next_line()? {
            None => Ok(None),
            Some(()) => self.parse_row().map(Some),
        }
    }
}

impl<R: BufRead, T: CsvRow> Iterator for CsvReader<R, T> {
    type Item = Result<T, CsvError>;

    /// The next row; after an error the iterator ends.
    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        let r = self.next_row().transpose();
        if matches!(r, Some(Err(_))) {
            self.failed = true;
        }
        r
    }
}

/// Writes rows of type `T` to a writer, header first.
pub struct CsvWriter<W, T> {
    writer: W,
    file: String,
    line: String,
    values: Vec<f64>,
    header_written: bool,
    _row: PhantomData<T>,
}

impl<W: Write, T: CsvRow> CsvWriter<W, T> {
    /// A writer into `writer`; `file` names it in errors.
    pub fn new(writer: W, file: impl Into<String>) -> Self {
        Self {
            writer,
            file: file.into(),
            line: String::new(),
            values: Vec::with_capacity(64),
            header_written: false,
            _row: PhantomData,
        }
    }

    fn io(&self, error: std::io::Error) -> CsvError {
        CsvError::Io {
            file: self.file.clone(),
            error,
        }
    }

    fn write_header(&mut self) -> Result<(), CsvError> {
        self.header_written = true;
        let header = T::columns().join(",");
        writeln!(self.writer, "{header}").map_err(|e| self.io(e))
    }

    /// Writes one row (and the header before the first).
    pub fn write_row(&mut self, row: &T) -> Result<(), CsvError> {
        if !self.header_written {
            self.write_header()?;
        }
        self.values.clear();
        row.to_values(&mut self.values);
        self.line.clear();
        for (i, v) in self.values.iter().enumerate() {
            if i > 0 {
                self.line.push(',');
            }
            if v.is_nan() {
                self.line.push_str("nan");
            } else if i == 0 {
                let _ = write!(self.line, "{v}");
            } else {
                // Values came from f32: print them as f32, the shortest exact form.
                let _ = write!(self.line, "{}", *v as f32);
            }
        }
        self.line.push('\n');
        let line = std::mem::take(&mut self.line);
        let r = self.writer.write_all(line.as_bytes());
        self.line = line;
        r.map_err(|e| self.io(e))
    }

    /// Writes the header if no row was written, flushes, and returns the writer.
    pub fn finish(mut self) -> Result<W, CsvError> {
        if !self.header_written {
            self.write_header()?;
        }
        self.writer.flush().map_err(|e| self.io(e))?;
        Ok(self.writer)
    }
}

/// Streaming reader of a skeleton CSV.
pub type SkeletonCsvReader<R> = CsvReader<R, SkeletonFrame>;
/// Streaming writer of a skeleton CSV.
pub type SkeletonCsvWriter<W> = CsvWriter<W, SkeletonFrame>;
/// Streaming reader of a pose CSV.
pub type PoseCsvReader<R> = CsvReader<R, PoseFrame>;
/// Streaming writer of a pose CSV.
pub type PoseCsvWriter<W> = CsvWriter<W, PoseFrame>;

fn open(path: &Path) -> Result<BufReader<std::fs::File>, CsvError> {
    std::fs::File::open(path)
        .map(BufReader::new)
        .map_err(|error| CsvError::Io {
            file: path.display().to_string(),
            error,
        })
}

fn create(path: &Path) -> Result<BufWriter<std::fs::File>, CsvError> {
    std::fs::File::create(path)
        .map(BufWriter::new)
        .map_err(|error| CsvError::Io {
            file: path.display().to_string(),
            error,
        })
}

/// Reads every row of type `T` from a reader; `file` names it in errors.
pub fn read_rows<T: CsvRow>(reader: impl BufRead, file: &str) -> Result<Vec<T>, CsvError> {
    CsvReader::<_, T>::new(reader, file).collect()
}

/// Writes rows of type `T` (header first) to a writer; `file` names it in errors.
pub fn write_rows<T: CsvRow>(writer: impl Write, file: &str, rows: &[T]) -> Result<(), CsvError> {
    let mut w = CsvWriter::<_, T>::new(writer, file);
    for r in rows {
        w.write_row(r)?;
    }
    w.finish().map(|_| ())
}

/// Reads a skeleton CSV file.
pub fn read_skeleton_csv(path: impl AsRef<Path>) -> Result<Vec<SkeletonFrame>, CsvError> {
    let path = path.as_ref();
    read_rows(open(path)?, &path.display().to_string())
}

/// Writes a skeleton CSV file.
pub fn write_skeleton_csv(
    path: impl AsRef<Path>,
    frames: &[SkeletonFrame],
) -> Result<(), CsvError> {
    let path = path.as_ref();
    write_rows(create(path)?, &path.display().to_string(), frames)
}

/// Reads a pose CSV file.
pub fn read_pose_csv(path: impl AsRef<Path>) -> Result<Vec<PoseFrame>, CsvError> {
    let path = path.as_ref();
    read_rows(open(path)?, &path.display().to_string())
}

/// Writes a pose CSV file.
pub fn write_pose_csv(path: impl AsRef<Path>, poses: &[PoseFrame]) -> Result<(), CsvError> {
    let path = path.as_ref();
    write_rows(create(path)?, &path.display().to_string(), poses)
}

/// The skeleton CSV's header line (without newline).
pub fn skeleton_csv_header() -> String {
    SkeletonFrame::columns().join(",")
}

/// The pose CSV's header line (without newline).
pub fn pose_csv_header() -> String {
    PoseFrame::columns().join(",")
}

const _: () = assert!(SKELETON_JOINTS == 15 && PEPPER_JOINTS == 14);

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(t: f64, offset: f32) -> SkeletonFrame {
        let mut skeleton = Skeleton::untracked();
        for j in SkeletonJoint::ALL {
            let i = j.index() as f32;
            skeleton.set_joint(j, Some([2.0 + offset, 0.1 * i - 0.7, 1.7 - 0.1 * i]), 1.0);
        }
        skeleton.tracked = 1;
        skeleton.source_time = t as f32;
        SkeletonFrame { t, skeleton }
    }

    #[test]
    fn skeleton_header_names_every_joint_axis() {
        let h = skeleton_csv_header();
        assert!(h.starts_with("t,head_x,head_y,head_z,neck_x,"));
        assert!(h.ends_with(",right_foot_x,right_foot_y,right_foot_z"));
        assert_eq!(h.split(',').count(), 46);
        let p = pose_csv_header();
        assert!(p.starts_with("t,HeadYaw,HeadPitch,LShoulderPitch"));
        assert!(p.ends_with(",RWristYaw,RHand"));
    }

    #[test]
    fn skeleton_round_trip_keeps_values_and_untracked_joints() {
        let mut a = frame(0.0, 0.0);
        a.skeleton.set_joint(SkeletonJoint::LeftHand, None, 0.0);
        let mut gap = frame(1.0 / 30.0, 0.1);
        gap.skeleton = Skeleton::untracked();
        let frames = vec![a, gap, frame(0.1, 0.2)];
        let mut bytes = Vec::new();
        write_rows(&mut bytes, "mem", &frames).unwrap();
        let text = String::from_utf8(bytes.clone()).unwrap();
        assert!(text.lines().nth(1).unwrap().contains("nan,nan,nan"));
        let back: Vec<SkeletonFrame> = read_rows(&bytes[..], "mem").unwrap();
        assert_eq!(back.len(), 3);
        assert_eq!(back[0].t, 0.0);
        assert_eq!(back[1].t, 1.0 / 30.0);
        assert_eq!(back[0].skeleton.joint(SkeletonJoint::LeftHand), None);
        assert_eq!(
            back[0].skeleton.joint(SkeletonJoint::Head),
            frames[0].skeleton.joint(SkeletonJoint::Head)
        );
        assert_eq!(back[1].skeleton.tracked, 0);
        assert_eq!(back[2].skeleton.position, frames[2].skeleton.position);
    }

    #[test]
    fn pose_round_trip() {
        let poses = vec![
            PoseFrame {
                t: 0.0,
                joints: [0.25; PEPPER_JOINTS],
            },
            PoseFrame {
                t: 0.0666,
                joints: std::array::from_fn(|i| i as f32 * -0.1),
            },
        ];
        let mut bytes = Vec::new();
        write_rows(&mut bytes, "mem", &poses).unwrap();
        let back: Vec<PoseFrame> = read_rows(&bytes[..], "mem").unwrap();
        assert_eq!(back, poses);
    }

    fn error_of<T: CsvRow + std::fmt::Debug>(text: &str) -> (usize, CsvProblem, String) {
        let e = read_rows::<T>(text.as_bytes(), "x.csv").unwrap_err();
        let msg = e.to_string();
        match e {
            CsvError::Parse { line, problem, .. } => (line, problem, msg),
            other => panic!("not a parse error: {other}"),
        }
    }

    #[test]
    fn malformed_input_names_file_and_line() {
        let header = pose_csv_header();
        let row = "0.1,0,0,0,0,0,0,0,0,0,0,0,0,0,0";
        let (line, p, msg) = error_of::<PoseFrame>("");
        assert_eq!(line, 1);
        assert!(matches!(p, CsvProblem::Empty { .. }));
        assert!(msg.starts_with("x.csv:1:"), "{msg}");

        let (line, p, _) = error_of::<PoseFrame>(&format!("{header}\n{row}\n0.2,0,0\n"));
        assert_eq!(line, 3);
        assert_eq!(
            p,
            CsvProblem::Columns {
                found: 3,
                expected: 15
            }
        );

        let bad = row.replace("0.1,0,0", "0.1,abc,0");
        let (line, p, msg) = error_of::<PoseFrame>(&format!("{header}\n{row}\n\n{bad}"));
        assert_eq!(line, 4);
        assert!(matches!(p, CsvProblem::NotANumber { ref column, .. } if column == "HeadYaw"));
        assert!(msg.contains("x.csv:4:") && msg.contains("abc"), "{msg}");

        let (line, p, _) = error_of::<SkeletonFrame>(&format!("{header}\n{row}\n"));
        assert_eq!(line, 1);
        assert!(matches!(p, CsvProblem::Header { .. }));

        let (line, p, _) = error_of::<PoseFrame>(&format!("{header}\nnan{}", &row[3..]));
        assert_eq!(line, 2);
        assert!(matches!(p, CsvProblem::NotFinite { .. }));
    }

    #[test]
    fn implausible_values_and_times_that_do_not_increase_name_line_and_column() {
        let header = skeleton_csv_header();
        let row = |t: &str, v: &str| format!("{t},{v}{}", ",1".repeat(44));
        let text = format!("{header}\n{}\n{}\n", row("0", "1"), row("0.1", "3.5e38"));
        let (line, p, msg) = error_of::<SkeletonFrame>(&text);
        assert_eq!(line, 3, "{msg}");
        assert!(
            matches!(p, CsvProblem::Implausible { ref column, .. } if column == "head_x"),
            "{msg}"
        );
        // inf is refused the same way, nan stays an untracked joint.
        let text = format!("{header}\n{}\n", row("0", "inf"));
        assert!(matches!(
            error_of::<SkeletonFrame>(&text).1,
            CsvProblem::NotFinite { .. }
        ));
        let text = format!("{header}\n{}\n", row("0", "nan"));
        let rows: Vec<SkeletonFrame> = read_rows(text.as_bytes(), "x.csv").unwrap();
        assert_eq!(rows[0].skeleton.joint(SkeletonJoint::Head), None);
        for times in [["0.5", "0.5"], ["0.5", "0.2"]] {
            let text = format!("{header}\n{}\n{}\n", row(times[0], "1"), row(times[1], "1"));
            let (line, p, _) = error_of::<SkeletonFrame>(&text);
            assert_eq!(line, 3);
            assert!(matches!(p, CsvProblem::TimeNotIncreasing { .. }));
        }
        let text = format!("{header}\n{}\n", row("1.8e19", "1"));
        assert!(matches!(
            error_of::<SkeletonFrame>(&text).1,
            CsvProblem::Implausible { .. }
        ));
        let text = format!("{}\n0,{}\n", pose_csv_header(), ["1e30"; 14].join(","));
        assert!(matches!(
            error_of::<PoseFrame>(&text).1,
            CsvProblem::Implausible { .. }
        ));
    }

    #[test]
    fn a_byte_order_mark_is_skipped() {
        let text = format!(
            "\u{feff}{}\n0.5,{}\n",
            pose_csv_header(),
            ["0.5"; 14].join(",")
        );
        let rows: Vec<PoseFrame> = read_rows(text.as_bytes(), "m").unwrap();
        assert_eq!(rows.len(), 1);
    }

    #[test]
    fn crlf_and_trailing_blank_lines_are_accepted() {
        let text = format!(
            "{}\r\n0.5,{}\r\n\r\n",
            pose_csv_header(),
            ["0.5"; 14].join(",")
        );
        let rows: Vec<PoseFrame> = read_rows(text.as_bytes(), "m").unwrap();
        assert_eq!(rows.len(), 1);
        assert_eq!(rows[0].joints, [0.5; 14]);
    }

    proptest::proptest! {
        #[test]
        fn arbitrary_input_never_panics(text in ".{0,400}", cut in 0usize..2000) {
            let _ = read_rows::<SkeletonFrame>(text.as_bytes(), "p");
            let _ = read_rows::<PoseFrame>(text.as_bytes(), "p");
            // A valid file cut anywhere either parses or fails with a line.
            let mut bytes = Vec::new();
            write_rows(&mut bytes, "m", &[frame(0.0, 0.0), frame(0.5, 0.1)]).unwrap();
            let cut = cut.min(bytes.len());
            if let Err(e) = read_rows::<SkeletonFrame>(&bytes[..cut], "p") {
                proptest::prop_assert!(e.line().is_some());
            }
        }
    }
}
