//! `gesticulate retarget`: the retargeter's node, or, with `--input`/`--output`, a
//! recording retargeted offline with no services: the publishers read the recording (any
//! format `import` reads), the retargeter's pure core maps it, a hands CSV gives the
//! wrist yaws.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use gesticulate_retargeter::{ArmMethod, RetargetConfig, Retargeter};
use gesticulate_runtime::config::load_section;
use gesticulate_runtime::csv::PoseFrame;
use gesticulate_runtime::msg::{DominantColour, HandObservation, Hands, Skeleton};

/// Arguments of `gesticulate retarget`.
#[derive(Debug, Clone, clap::Args)]
pub struct RetargetArgs {
    /// Config file (TOML, one section a role); this role reads `[retarget]`.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Retarget this recording offline (skeleton CSV or any format `import` reads)
    /// instead of running the node.
    #[arg(long, requires = "output")]
    pub input: Option<PathBuf>,
    /// Pose CSV to write (offline).
    #[arg(long, requires = "input")]
    pub output: Option<PathBuf>,
    /// Arm mapping (overrides the config).
    #[arg(long, value_enum)]
    pub method: Option<ArmMethod>,
    /// Seed of the random finger opening (overrides the config).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Hands CSV for the wrist yaws (offline; see the docs of `HANDS_CSV_HEADER`).
    #[arg(long, requires = "input")]
    pub hands: Option<PathBuf>,
    /// Smooth the output with a One Euro filter (overrides the config).
    #[arg(long)]
    pub smooth: bool,
    /// Imitate as a mirror: the robot's left follows the person's right (overrides the
    /// config's `mirror`; the default is same-side).
    #[arg(long)]
    pub mirror: bool,
}

/// Runs `gesticulate retarget`: offline with `--input`/`--output`, else the node.
pub fn retarget(args: RetargetArgs) -> anyhow::Result<()> {
    let mut cfg: RetargetConfig = load_section(args.config.as_deref(), "retarget")?;
    if let Some(m) = args.method {
        cfg.arm_method = m;
    }
    if let Some(s) = args.seed {
        cfg.seed = s;
    }
    if args.smooth {
        cfg.smoothing.enabled = true;
    }
    if args.mirror {
        cfg.mirror = true;
    }
    match (args.input, args.output) {
        (Some(input), Some(output)) => retarget_file(&input, &output, args.hands.as_deref(), cfg),
        _ => gesticulate_retargeter::node::run_node(cfg),
    }
}

/// Reads the recording (and the hands CSV), retargets it, writes the pose CSV.
fn retarget_file(
    input: &Path,
    output: &Path,
    hands: Option<&Path>,
    cfg: RetargetConfig,
) -> anyhow::Result<()> {
    let frames = gesticulate_publishers::recording::load_recording(input, None)?;
    let hands = match hands {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))?;
            parse_hands_csv(&text, &path.display().to_string())?
        }
        None => Vec::new(),
    };
    let poses = retarget_recording(frames.iter().map(|f| (f.t, &f.skeleton)), &hands, cfg);
    gesticulate_runtime::csv::write_pose_csv(output, &poses)?;
    tracing::info!("{} poses written to {}", poses.len(), output.display());
    Ok(())
}

/// Header of a hands CSV: per hand the robot's wrist yaw (rad, that joint's signs), the
/// classifier's confidence (0 = not seen) and whether only palm colour was seen.
pub const HANDS_CSV_HEADER: &str =
    "t,left_wrist_yaw,left_confidence,left_palm_up,right_wrist_yaw,right_confidence,right_palm_up";

/// A hands CSV that cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum HandsFileError {
    #[error("{file}:{line}: expected the header `{HANDS_CSV_HEADER}`")]
    Header { file: String, line: usize },
    #[error("{file}:{line}: {found} columns, expected 7")]
    Columns {
        file: String,
        line: usize,
        found: usize,
    },
    #[error("{file}:{line}: column {column}: `{text}` is not a number")]
    NotANumber {
        file: String,
        line: usize,
        column: usize,
        text: String,
    },
    #[error("{file}:{line}: times must not decrease")]
    TimeOrder { file: String, line: usize },
}

/// Parses a hands CSV (see [`HANDS_CSV_HEADER`]) into time-stamped observations.
pub fn parse_hands_csv(text: &str, file: &str) -> Result<Vec<(f64, Hands)>, HandsFileError> {
    let mut out: Vec<(f64, Hands)> = Vec::new();
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    match lines.next() {
        Some((_, h)) if h.trim() == HANDS_CSV_HEADER => {}
        other => {
            return Err(HandsFileError::Header {
                file: file.into(),
                line: other.map_or(1, |(i, _)| i + 1),
            })
        }
    }
    for (i, l) in lines {
        let line = i + 1;
        let cols: Vec<&str> = l.split(',').map(str::trim).collect();
        if cols.len() != 7 {
            return Err(HandsFileError::Columns {
                file: file.into(),
                line,
                found: cols.len(),
            });
        }
        let mut v = [0f64; 7];
        for (c, text) in cols.iter().enumerate() {
            v[c] = text.parse().map_err(|_| HandsFileError::NotANumber {
                file: file.into(),
                line,
                column: c + 1,
                text: text.to_string(),
            })?;
        }
        if out.last().is_some_and(|(t, _)| v[0] < *t) || !v[0].is_finite() {
            return Err(HandsFileError::TimeOrder {
                file: file.into(),
                line,
            });
        }
        let hand = |yaw: f64, conf: f64, palm_up: f64| HandObservation {
            wrist_yaw: yaw as f32,
            confidence: if conf.is_finite() {
                conf.clamp(0.0, 1.0) as f32
            } else {
                0.0
            },
            dominant: if palm_up != 0.0 {
                DominantColour::Palm as u8
            } else {
                DominantColour::None as u8
            },
            palm_up: u8::from(palm_up != 0.0),
            ..Default::default()
        };
        let hands = Hands {
            hands: [hand(v[1], v[2], v[3]), hand(v[4], v[5], v[6])],
            ..Default::default()
        };
        out.push((v[0], hands));
    }
    Ok(out)
}

/// Retargets a recording frame by frame; each frame uses the newest hands row at or
/// before its time. Finger opening is drawn from `config.seed`, as online.
pub fn retarget_recording<'a>(
    frames: impl IntoIterator<Item = (f64, &'a Skeleton)>,
    hands: &[(f64, Hands)],
    config: RetargetConfig,
) -> Vec<PoseFrame> {
    let mut r = Retargeter::new(config);
    let mut next_hands = 0;
    let mut current: Option<&Hands> = None;
    frames
        .into_iter()
        .map(|(t, skeleton)| {
            while next_hands < hands.len() && hands[next_hands].0 <= t {
                current = Some(&hands[next_hands].1);
                next_hands += 1;
            }
            PoseFrame {
                t,
                joints: r.retarget(skeleton, current),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hands_csv_round_trip_and_errors() {
        let text = format!("{HANDS_CSV_HEADER}\n0.0,0.5,1,1,-0.2,0.5,0\n0.1,0,0,0,0,0,0\n");
        let rows = parse_hands_csv(&text, "h.csv").unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0].1.hands[0].wrist_yaw, 0.5);
        assert_eq!(rows[0].1.hands[0].palm_up, 1);
        assert_eq!(rows[0].1.hands[1].confidence, 0.5);
        let bad = format!("{HANDS_CSV_HEADER}\n0.0,0.5,1,1,x,0.5,0\n");
        let e = parse_hands_csv(&bad, "h.csv").unwrap_err().to_string();
        assert!(e.starts_with("h.csv:2: column 5"), "{e}");
        assert!(parse_hands_csv("t,a\n", "h.csv").is_err());
        let back = format!("{HANDS_CSV_HEADER}\n1,0,0,0,0,0,0\n0.5,0,0,0,0,0,0\n");
        assert!(matches!(
            parse_hands_csv(&back, "h.csv"),
            Err(HandsFileError::TimeOrder { line: 3, .. })
        ));
    }
}
