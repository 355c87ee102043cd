//! Recordings on disk: the project's skeleton CSV, the Kinect formats it imports and the
//! MCAP files `gesticulate record` writes, read through one door ([`load_recording`])
//! that can tell them apart by their content.

use std::path::Path;

use gesticulate_runtime::mcap_io::{self, McapIoError};
use gesticulate_runtime::{services, Hands, Skeleton};

use crate::csv::{CsvError, SkeletonFrame};
use crate::hands_csv::{self, HandsFileError};
use crate::import::{self, ImportError};

/// A recording's frames and, when it has them, what it saw of the hands (one row a
/// frame, or a hands CSV's rows on frame times).
#[derive(Debug, Clone)]
pub struct Recording {
    pub format: Format,
    pub frames: Vec<SkeletonFrame>,
    /// `None`: the format carries no hands (and no hands CSV lies beside it).
    pub hands: Option<Vec<(f64, Hands)>>,
}

/// A recording's format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Format {
    /// The project's skeleton CSV (`t,head_x,...`).
    #[value(name = "skeleton-csv")]
    SkeletonCsv,
    /// Kinect v2 CSV, no header, 100 ns ticks (LabanotationSuite).
    #[value(name = "kinect2-csv")]
    #[serde(rename = "kinect2-csv")]
    Kinect2Csv,
    /// Kinect v2 TSV with a metadata header (Krajjat).
    #[value(name = "kinect2-tsv")]
    #[serde(rename = "kinect2-tsv")]
    Kinect2Tsv,
    /// Kinect v1 MSRC-12, space separated.
    #[value(name = "msrc12")]
    #[serde(rename = "msrc12")]
    Msrc12,
    /// MCAP (as `gesticulate record` writes): its `gesticulate/skeleton` channel.
    #[value(name = "mcap")]
    #[serde(rename = "mcap")]
    Mcap,
}

impl Format {
    /// Tells the format from a file's first line that is not blank; `None` when it looks
    /// like none of them.
    pub fn detect(text: &str) -> Option<Format> {
        let first = text.lines().find(|l| !l.trim().is_empty())?.trim();
        if first.starts_with("t,head_x") {
            Some(Format::SkeletonCsv)
        } else if first.contains('\t') {
            Some(Format::Kinect2Tsv)
        } else if first.contains(',') {
            Some(Format::Kinect2Csv)
        } else if first.contains(' ') {
            Some(Format::Msrc12)
        } else {
            None
        }
    }
}

/// Why a recording could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    #[error("cannot read recording {file}: {error}")]
    Read { file: String, error: std::io::Error },
    #[error("{file}: empty file")]
    Empty { file: String },
    #[error("{file}: cannot tell the recording's format from its first line; pass --format (skeleton-csv, kinect2-csv, kinect2-tsv, msrc12, mcap)")]
    UnknownFormat { file: String },
    #[error("{file}: not an MCAP file (no MCAP magic number at its start)")]
    NotMcap { file: String },
    #[error("{file}: no frames (a header and nothing after it)")]
    NoFrames { file: String },
    #[error(transparent)]
    Mcap(#[from] McapIoError),
    #[error(transparent)]
    Csv(#[from] CsvError),
    #[error(transparent)]
    Import(#[from] ImportError),
    #[error(transparent)]
    Hands(#[from] HandsFileError),
}

impl RecordingError {
    /// The line a parse error points at.
    pub fn line(&self) -> Option<usize> {
        match self {
            RecordingError::Csv(e) => e.line(),
            RecordingError::Import(e) => Some(e.line),
            RecordingError::Empty { .. } | RecordingError::UnknownFormat { .. } => Some(1),
            RecordingError::NoFrames { .. }
            | RecordingError::Read { .. }
            | RecordingError::NotMcap { .. }
            | RecordingError::Hands(_)
            | RecordingError::Mcap(_) => None,
        }
    }
}

/// Parses a recording's text (`file` names it in errors); detects the format when `None`.
pub fn parse_recording(
    text: &str,
    file: &str,
    format: Option<Format>,
) -> Result<Vec<SkeletonFrame>, RecordingError> {
    parse_recording_with_hands(text, file, format).map(|r| r.frames)
}

/// [`parse_recording`], with the hands of the formats that carry them (Kinect v2).
pub fn parse_recording_with_hands(
    text: &str,
    file: &str,
    format: Option<Format>,
) -> Result<Recording, RecordingError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    if text.trim().is_empty() && format != Some(Format::SkeletonCsv) {
        return Err(RecordingError::Empty { file: file.into() });
    }
    let format = match format {
        Some(f) => f,
        None => Format::detect(text)
            .ok_or_else(|| RecordingError::UnknownFormat { file: file.into() })?,
    };
    let (frames, hands) = match format {
        Format::SkeletonCsv => (crate::csv::read_rows(text.as_bytes(), file)?, None),
        Format::Kinect2Csv => {
            let (frames, hands) = import::parse_kinect2_csv_with_hands(text, file)?;
            (frames, Some(hands))
        }
        Format::Kinect2Tsv => {
            let (frames, hands) = import::parse_kinect2_tsv_with_hands(text, file)?;
            (frames, Some(hands))
        }
        Format::Msrc12 => (import::parse_msrc12(text, file)?, None),
        Format::Mcap => return Err(RecordingError::NotMcap { file: file.into() }),
    };
    if frames.is_empty() {
        return Err(RecordingError::NoFrames { file: file.into() });
    }
    Ok(Recording {
        format,
        frames,
        hands,
    })
}

/// Loads a recording file in any of the formats; detects the format when `None`.
pub fn load_recording(
    path: impl AsRef<Path>,
    format: Option<Format>,
) -> Result<Vec<SkeletonFrame>, RecordingError> {
    load_recording_with_hands(path, format).map(|r| r.frames)
}

/// [`load_recording`] with the recording's hands: a Kinect v2 file's own, or for a
/// skeleton CSV the hands CSV `import` wrote beside it (`<stem>.hands.csv`), whose times
/// must be frame times.
pub fn load_recording_with_hands(
    path: impl AsRef<Path>,
    format: Option<Format>,
) -> Result<Recording, RecordingError> {
    let path = path.as_ref();
    let file = path.display().to_string();
    // An MCAP file is read once, by the MCAP reader; only its magic number before.
    let read_error = |error| RecordingError::Read {
        file: file.clone(),
        error,
    };
    if format.is_none_or(|f| f == Format::Mcap)
        && mcap_io::file_is_mcap(path).map_err(read_error)?
    {
        return Ok(Recording {
            format: Format::Mcap,
            frames: mcap_frames(&mcap_io::read_messages(path)?, path)?,
            hands: None,
        });
    }
    let bytes = std::fs::read(path).map_err(read_error)?;
    // Invalid UTF-8 becomes replacement characters, which then fail on their line.
    let mut recording =
        parse_recording_with_hands(&String::from_utf8_lossy(&bytes), &file, format)?;
    let beside = hands_csv::hands_path_beside(path);
    if recording.format == Format::SkeletonCsv && beside.is_file() {
        recording.hands = Some(read_hands_for(&beside, &recording.frames, &file)?);
    }
    Ok(recording)
}

/// Reads a hands CSV and checks its times against the frames of `skeletons`.
pub fn read_hands_for(
    hands_path: &Path,
    frames: &[SkeletonFrame],
    skeletons: &str,
) -> Result<Vec<(f64, Hands)>, HandsFileError> {
    let rows = hands_csv::read_hands_csv(hands_path)?;
    let times: Vec<f64> = frames.iter().map(|f| f.t).collect();
    hands_csv::check_times(&rows, &times, &hands_path.display().to_string(), skeletons)?;
    Ok(rows)
}

/// The skeletons of an MCAP recording's messages (read from `path`), timed from the
/// first ([`mcap_io::timed`]).
pub fn mcap_frames(
    messages: &[mcap_io::RecordedMessage],
    path: &Path,
) -> Result<Vec<SkeletonFrame>, RecordingError> {
    Ok(
        mcap_io::timed::<Skeleton>(messages, path, services::SKELETON.name)?
            .into_iter()
            .map(|(t, skeleton)| SkeletonFrame { t, skeleton })
            .collect(),
    )
}

/// Mean frame rate (Hz) of a recording, from its first and last times.
pub fn mean_rate(frames: &[SkeletonFrame]) -> Option<f64> {
    let (first, last) = (frames.first()?, frames.last()?);
    let span = last.t - first.t;
    (frames.len() > 1 && span > 0.0).then(|| (frames.len() - 1) as f64 / span)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn detects_each_format_from_its_first_line() {
        assert_eq!(
            Format::detect("t,head_x,head_y\n"),
            Some(Format::SkeletonCsv)
        );
        assert_eq!(Format::detect("\nFrameID\t1\n"), Some(Format::Kinect2Tsv));
        assert_eq!(
            Format::detect("1,0.1,0.2,2.0,2,\n"),
            Some(Format::Kinect2Csv)
        );
        assert_eq!(Format::detect("1 0 0 0 0\r\n"), Some(Format::Msrc12));
        assert_eq!(Format::detect("hello\n"), None);
        assert_eq!(Format::detect(""), None);
    }

    #[test]
    fn empty_and_unknown_files_are_errors_naming_the_file() {
        let e = parse_recording("  \n", "e.csv", None).unwrap_err();
        assert!(
            e.to_string().contains("e.csv") && e.to_string().contains("empty"),
            "{e}"
        );
        let e = parse_recording("", "e.csv", Some(Format::SkeletonCsv)).unwrap_err();
        assert_eq!(e.line(), Some(1));
        let e = parse_recording("hello", "h.txt", None).unwrap_err();
        assert!(matches!(e, RecordingError::UnknownFormat { .. }));
        // A header alone is no recording; a byte-order mark before it is skipped.
        let header = format!("\u{feff}{}\n", crate::csv::skeleton_csv_header());
        let e = parse_recording(&header, "h.csv", None).unwrap_err();
        assert!(matches!(e, RecordingError::NoFrames { .. }), "{e}");
    }

    #[test]
    fn format_names_on_the_command_line() {
        use clap::ValueEnum;
        let names: Vec<String> = Format::value_variants()
            .iter()
            .map(|f| f.to_possible_value().unwrap().get_name().to_string())
            .collect();
        assert_eq!(
            names,
            [
                "skeleton-csv",
                "kinect2-csv",
                "kinect2-tsv",
                "msrc12",
                "mcap"
            ]
        );
    }

    #[test]
    fn an_mcap_recording_replays_its_skeletons_timed_by_capture() {
        use gesticulate_runtime::mcap_io::McapWriter;
        use gesticulate_runtime::skeleton::SkeletonJoint;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("session.mcap");
        let mut w = McapWriter::create(&path).unwrap();
        for k in 0..3u64 {
            let mut s = Skeleton::untracked();
            s.tracked = 1;
            s.header.capture_ns = 5_000_000_000 + k * 33_000_000;
            s.set_joint(
                SkeletonJoint::Head,
                Some([2.0, 0.0, 1.6 + k as f32 * 0.01]),
                1.0,
            );
            w.write_message(services::SKELETON.name, &s, 9_000_000_000 + k)
                .unwrap();
            // Other services in the file are skipped.
            w.write_message(
                services::POSE.name,
                &gesticulate_runtime::Pose::default(),
                1,
            )
            .unwrap();
        }
        w.finish().unwrap();
        let frames = load_recording(&path, None).unwrap();
        assert_eq!(frames.len(), 3);
        assert_eq!(frames[0].t, 0.0);
        assert!((frames[2].t - 0.066).abs() < 1e-9, "{}", frames[2].t);
        assert_eq!(
            frames[2].skeleton.joint(SkeletonJoint::Head),
            Some([2.0, 0.0, 1.62])
        );
        assert_eq!(
            frames[2].skeleton.joint(SkeletonJoint::Neck),
            None,
            "untracked stays so"
        );

        // A text file said to be MCAP, and an MCAP file without skeletons, say so.
        let csv = dir.path().join("a.csv");
        std::fs::write(&csv, "t,head_x\n").unwrap();
        let e = load_recording(&csv, Some(Format::Mcap))
            .unwrap_err()
            .to_string();
        assert!(e.contains("a.csv") && e.contains("not an MCAP"), "{e}");
        let poses_only = dir.path().join("poses.mcap");
        let mut w = McapWriter::create(&poses_only).unwrap();
        w.write_message(
            services::POSE.name,
            &gesticulate_runtime::Pose::default(),
            1,
        )
        .unwrap();
        w.finish().unwrap();
        let e = load_recording(&poses_only, None).unwrap_err().to_string();
        assert!(
            e.contains("poses.mcap") && e.contains("gesticulate/skeleton"),
            "{e}"
        );
    }
}
