//! `gesticulate retarget`: the retargeter's node, or, with `--input`/`--output`, a
//! recording retargeted offline with no services: the publishers read the recording (any
//! format `import` reads) and its hands (a Kinect v2 file's hand joints, the hands CSV
//! `import` wrote beside a skeleton CSV, or `--hands`), the retargeter's pure core maps
//! it. `--report` prints how clean the motion is and whether the gestures survived.

use std::path::{Path, PathBuf};

use gesticulate_publishers::recording::{load_recording_with_hands, read_hands_for};
use gesticulate_retargeter::{ArmMethod, RetargetConfig};
use gesticulate_runtime::config::load_section;
use gesticulate_runtime::csv::PoseFrame;
use gesticulate_runtime::msg::{Hands, Skeleton};

/// Arguments of `gesticulate retarget`.
#[derive(Debug, Clone, clap::Args)]
pub struct RetargetArgs {
    /// Config file (TOML, one section a role); this role reads `[retarget]`.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Retarget this recording offline (skeleton CSV or any format `import` reads)
    /// instead of running the node; with --output and/or --report.
    #[arg(long)]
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
    /// Hands CSV for the wrist yaws (offline), instead of the recording's own; its times
    /// must be frame times of the recording.
    #[arg(long, requires = "input")]
    pub hands: Option<PathBuf>,
    /// Filter the output (soft limits, One Euro, speed cap): on by default; overrides the
    /// config.
    #[arg(long, conflicts_with = "raw")]
    pub smooth: bool,
    /// Imitate as a mirror: the robot's left follows the person's right (overrides the
    /// config's `mirror`; the default is same-side).
    #[arg(long)]
    pub mirror: bool,
    /// The unfiltered angles (the "person's own angle"): smoothing off.
    #[arg(long)]
    pub raw: bool,
    /// Print the motion's figures (offline): each arm joint's p99 speed against its URDF
    /// limit, and ShoulderPitch/ElbowRoll against the unfiltered angles low-passed at
    /// 2 Hz (correlation, lag, spread kept).
    #[arg(long, requires = "input")]
    pub report: bool,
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
    if args.raw {
        cfg.smoothing.enabled = false;
    }
    match args.input {
        Some(input) => {
            anyhow::ensure!(
                args.output.is_some() || args.report,
                "retarget --input needs --output FILE (the pose CSV) or --report"
            );
            retarget_file(
                &input,
                args.output.as_deref(),
                args.hands.as_deref(),
                args.report,
                cfg,
            )
        }
        None => gesticulate_retargeter::node::run_node(cfg),
    }
}

/// Reads the recording (and its hands, or `hands`), retargets it, writes the pose CSV
/// and/or prints the report.
fn retarget_file(
    input: &Path,
    output: Option<&Path>,
    hands: Option<&Path>,
    report: bool,
    cfg: RetargetConfig,
) -> anyhow::Result<()> {
    let recording = load_recording_with_hands(input, None)?;
    let frames = &recording.frames;
    let hands = match hands {
        Some(path) => read_hands_for(path, frames, &input.display().to_string())?,
        None => recording.hands.unwrap_or_default(),
    };
    let poses = retarget_recording(frames.iter().map(|f| (f.t, &f.skeleton)), &hands, cfg);
    if let Some(output) = output {
        gesticulate_runtime::csv::write_pose_csv(output, &poses)?;
        tracing::info!("{} poses written to {}", poses.len(), output.display());
    }
    if report {
        let mut person = cfg;
        person.smoothing.enabled = false;
        let raw = retarget_recording(frames.iter().map(|f| (f.t, &f.skeleton)), &hands, person);
        let timed = |p: &[PoseFrame]| p.iter().map(|f| (f.t, f.joints)).collect::<Vec<_>>();
        let figures = gesticulate_retargeter::quality::compare(&timed(&poses), &timed(&raw))
            .ok_or_else(|| anyhow::anyhow!("{}: too few frames for a report", input.display()))?;
        println!(
            "{} (smoothing {}):\n{figures}",
            input.display(),
            if cfg.smoothing.enabled { "on" } else { "off" }
        );
    }
    Ok(())
}

/// Retargets a recording frame by frame ([`gesticulate_retargeter::retarget_frames`]) into
/// pose CSV rows.
pub fn retarget_recording<'a>(
    frames: impl IntoIterator<Item = (f64, &'a Skeleton)>,
    hands: &[(f64, Hands)],
    config: RetargetConfig,
) -> Vec<PoseFrame> {
    gesticulate_retargeter::retarget_frames(frames, hands, config)
        .into_iter()
        .map(|(t, joints)| PoseFrame { t, joints })
        .collect()
}
