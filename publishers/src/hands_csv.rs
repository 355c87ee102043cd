//! The hands CSV: per frame each hand's wrist yaw, confidence, palm-up flag and source,
//! the form in which `gesticulate import` keeps what a recording saw of the hands (beside
//! the skeleton CSV, `<stem>.hands.csv`) and `gesticulate retarget --hands` reads them.
//! Pure text in and out, plus thin file helpers.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use gesticulate_runtime::msg::{DominantColour, HandObservation, HandSource, Hands};

/// Header of a hands CSV: per hand the robot's wrist yaw (rad, that joint's signs), the
/// confidence (0 = not seen: the wrist holds), whether the palm faces up, and who saw it
/// (`gloves`, `landmarks`, `hand_joints`).
pub const HANDS_CSV_HEADER: &str = "t,left_wrist_yaw,left_confidence,left_palm_up,left_source,right_wrist_yaw,right_confidence,right_palm_up,right_source";

/// The header before hands carried a source: those rows are the gloves'.
pub const GLOVES_HANDS_CSV_HEADER: &str =
    "t,left_wrist_yaw,left_confidence,left_palm_up,right_wrist_yaw,right_confidence,right_palm_up";

/// Largest difference (s) between a hands row's time and its skeleton frame's.
pub const TIME_TOLERANCE_S: f64 = 5e-4;

/// A hands CSV that cannot be read or does not belong to its skeletons.
#[derive(Debug, thiserror::Error)]
pub enum HandsFileError {
    #[error("cannot read hands CSV {file}: {error}")]
    Read { file: String, error: std::io::Error },
    #[error("cannot write hands CSV {file}: {error}")]
    Write { file: String, error: std::io::Error },
    #[error("{file}:{line}: expected the header `{HANDS_CSV_HEADER}`")]
    Header { file: String, line: usize },
    #[error("{file}:{line}: {found} columns, expected {expected}")]
    Columns {
        file: String,
        line: usize,
        found: usize,
        expected: usize,
    },
    #[error("{file}:{line}: column {column}: `{text}` is not a number")]
    NotANumber {
        file: String,
        line: usize,
        column: usize,
        text: String,
    },
    #[error(
        "{file}:{line}: column {column}: `{text}` is not a source (gloves, landmarks, hand_joints)"
    )]
    Source {
        file: String,
        line: usize,
        column: usize,
        text: String,
    },
    #[error("{file}:{line}: times must not decrease")]
    TimeOrder { file: String, line: usize },
    #[error("{file}:{line}: time {t} s matches no skeleton frame of {skeletons} (the hands CSV belongs to another recording)")]
    TimesMismatch {
        file: String,
        line: usize,
        t: f64,
        skeletons: String,
    },
}

/// `talk.csv` -> `talk.hands.csv`: where `import` writes a skeleton CSV's hands.
pub fn hands_path_beside(skeleton_csv: &Path) -> PathBuf {
    let stem = skeleton_csv
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    skeleton_csv.with_file_name(format!("{stem}.hands.csv"))
}

/// Parses a hands CSV (either header) into time-stamped observations, row by row.
pub fn parse_hands_csv(text: &str, file: &str) -> Result<Vec<(f64, Hands)>, HandsFileError> {
    let mut out: Vec<(f64, Hands)> = Vec::new();
    let mut lines = text
        .strip_prefix('\u{feff}')
        .unwrap_or(text)
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let with_source = match lines.next() {
        Some((_, h)) if h.trim() == HANDS_CSV_HEADER => true,
        Some((_, h)) if h.trim() == GLOVES_HANDS_CSV_HEADER => false,
        other => {
            return Err(HandsFileError::Header {
                file: file.into(),
                line: other.map_or(1, |(i, _)| i + 1),
            })
        }
    };
    let per_hand = if with_source { 4 } else { 3 };
    let expected = 1 + 2 * per_hand;
    for (i, l) in lines {
        let line = i + 1;
        let cols: Vec<&str> = l.split(',').map(str::trim).collect();
        if cols.len() != expected {
            return Err(HandsFileError::Columns {
                file: file.into(),
                line,
                found: cols.len(),
                expected,
            });
        }
        let number = |c: usize| -> Result<f64, HandsFileError> {
            cols[c].parse().map_err(|_| HandsFileError::NotANumber {
                file: file.into(),
                line,
                column: c + 1,
                text: cols[c].chars().take(40).collect(),
            })
        };
        let t = number(0)?;
        if out.last().is_some_and(|(before, _)| t < *before) || !t.is_finite() {
            return Err(HandsFileError::TimeOrder {
                file: file.into(),
                line,
            });
        }
        let mut hands = Hands::default();
        for (slot, hand) in hands.hands.iter_mut().enumerate() {
            let c = 1 + slot * per_hand;
            let source = if with_source {
                HandSource::from_name(cols[c + 3]).ok_or_else(|| HandsFileError::Source {
                    file: file.into(),
                    line,
                    column: c + 4,
                    text: cols[c + 3].chars().take(40).collect(),
                })?
            } else {
                HandSource::Gloves
            };
            *hand = observation(number(c)?, number(c + 1)?, number(c + 2)?, source);
        }
        out.push((t, hands));
    }
    Ok(out)
}

fn observation(yaw: f64, confidence: f64, palm_up: f64, source: HandSource) -> HandObservation {
    let palm_up = palm_up != 0.0 && !palm_up.is_nan();
    HandObservation {
        wrist_yaw: yaw as f32,
        confidence: if confidence.is_finite() && yaw.is_finite() {
            confidence.clamp(0.0, 1.0) as f32
        } else {
            0.0
        },
        dominant: if palm_up {
            DominantColour::Palm as u8
        } else {
            DominantColour::None as u8
        },
        palm_up: u8::from(palm_up),
        source: source as u8,
        ..Default::default()
    }
}

/// The text of a hands CSV (with the source columns).
pub fn format_hands_csv(rows: &[(f64, Hands)]) -> String {
    let mut text = format!("{HANDS_CSV_HEADER}\n");
    for (t, hands) in rows {
        let _ = write!(text, "{t}");
        for h in &hands.hands {
            let seen = h.confidence > 0.0 && h.wrist_yaw.is_finite();
            let (yaw, confidence) = if seen {
                (h.wrist_yaw, h.confidence)
            } else {
                (0.0, 0.0)
            };
            let source = HandSource::from_u8(h.source).name();
            let _ = write!(text, ",{yaw},{confidence},{},{source}", h.palm_up.min(1));
        }
        text.push('\n');
    }
    text
}

/// Writes a hands CSV.
pub fn write_hands_csv(path: &Path, rows: &[(f64, Hands)]) -> Result<(), HandsFileError> {
    std::fs::write(path, format_hands_csv(rows)).map_err(|error| HandsFileError::Write {
        file: path.display().to_string(),
        error,
    })
}

/// Reads a hands CSV file.
pub fn read_hands_csv(path: &Path) -> Result<Vec<(f64, Hands)>, HandsFileError> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|error| HandsFileError::Read {
        file: file.clone(),
        error,
    })?;
    parse_hands_csv(&String::from_utf8_lossy(&bytes), &file)
}

/// Checks that every hands row lies on a skeleton frame's time (both sorted), within
/// [`TIME_TOLERANCE_S`]: a hands CSV of another recording, or of the same one cut
/// differently, would otherwise turn the wrists at the wrong moments.
pub fn check_times(
    rows: &[(f64, Hands)],
    frame_times: &[f64],
    file: &str,
    skeletons: &str,
) -> Result<(), HandsFileError> {
    let mut k = 0;
    for (row, (t, _)) in rows.iter().enumerate() {
        while k < frame_times.len() && frame_times[k] < t - TIME_TOLERANCE_S {
            k += 1;
        }
        if k == frame_times.len() || (frame_times[k] - t).abs() > TIME_TOLERANCE_S {
            return Err(HandsFileError::TimesMismatch {
                file: file.into(),
                // The header is line 1.
                line: row + 2,
                t: *t,
                skeletons: skeletons.into(),
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_errors_name_the_file_and_line() {
        let mut h = Hands::default();
        h.hands[0] = observation(0.5, 1.0, 1.0, HandSource::HandJoints);
        h.hands[1] = observation(-0.2, 0.5, 0.0, HandSource::Gloves);
        let rows = vec![(0.0, h), (0.1, Hands::default())];
        let text = format_hands_csv(&rows);
        let back = parse_hands_csv(&text, "h.csv").unwrap();
        assert_eq!(back, rows);
        assert_eq!(back[0].1.hands[0].source, HandSource::HandJoints as u8);

        let gloves = format!("{GLOVES_HANDS_CSV_HEADER}\n0.0,0.5,1,1,-0.2,0.5,0\n");
        let g = parse_hands_csv(&gloves, "g.csv").unwrap();
        assert_eq!(g[0].1.hands[0].source, HandSource::Gloves as u8);
        assert_eq!(g[0].1.hands[0].palm_up, 1);
        let bad = format!("{GLOVES_HANDS_CSV_HEADER}\n0.0,0.5,1,1,x,0.5,0\n");
        let e = parse_hands_csv(&bad, "h.csv").unwrap_err().to_string();
        assert!(e.starts_with("h.csv:2: column 5"), "{e}");
        assert!(parse_hands_csv("t,a\n", "h.csv").is_err());
        let back = format!("{GLOVES_HANDS_CSV_HEADER}\n1,0,0,0,0,0,0\n0.5,0,0,0,0,0,0\n");
        assert!(matches!(
            parse_hands_csv(&back, "h.csv"),
            Err(HandsFileError::TimeOrder { line: 3, .. })
        ));
        let source = format!("{HANDS_CSV_HEADER}\n0,0,1,0,socks,0,0,0,gloves\n");
        let e = parse_hands_csv(&source, "s.csv").unwrap_err().to_string();
        assert!(
            e.contains("s.csv:2: column 5") && e.contains("socks"),
            "{e}"
        );
    }

    #[test]
    fn times_off_the_skeletons_are_an_error_naming_the_file() {
        let rows: Vec<(f64, Hands)> = [0.0, 0.1, 0.2].map(|t| (t, Hands::default())).into();
        check_times(&rows, &[0.0, 0.05, 0.1, 0.15, 0.2], "h.csv", "s.csv").unwrap();
        let e = check_times(&rows, &[0.0, 0.1, 0.25], "h.csv", "s.csv")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("h.csv:4:") && e.contains("s.csv"), "{e}");
        assert!(check_times(&rows, &[0.0, 0.1], "h.csv", "s.csv").is_err());
    }

    #[test]
    fn the_hands_file_sits_beside_the_skeletons() {
        assert_eq!(
            hands_path_beside(Path::new("out/talk.csv")),
            Path::new("out/talk.hands.csv")
        );
    }
}
