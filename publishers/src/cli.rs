//! Command-line entry points of the sensor backends and the glove classifier. Each role
//! reads its section of `--config` (`[skeleton]`, `[camera]`, `[hands]`); flags override
//! the file.

use std::path::PathBuf;

use anyhow::Context as _;
use gesticulate_runtime::config::load_section;

use crate::glove::{self, GloveConfig};
use crate::node::{
    run_camera, run_skeleton, CameraModel, CameraPlan, CameraSourceKind, SkeletonPlan,
    SkeletonSourceKind, DEFAULT_CAMERA,
};
use crate::recording::{load_recording_with_hands, Format};
use crate::render::{GlovePattern, GloveStyle};
use crate::source::allow::{sender_filter, AllowList};

/// The `[skeleton]` section of a config file.
#[derive(Debug, Clone, Default, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SkeletonConfig {
    pub source: Option<SkeletonSourceKind>,
    pub input: Option<PathBuf>,
    pub format: Option<Format>,
    pub speed: Option<f64>,
    #[serde(rename = "loop")]
    pub looping: Option<bool>,
    pub as_fast_as_possible: Option<bool>,
    pub listen: Option<String>,
    pub allow: Option<Vec<String>>,
    pub seed: Option<u64>,
    pub rate: Option<f64>,
    pub frames: Option<u64>,
    pub width: Option<u32>,
    pub height: Option<u32>,
    pub hfov_deg: Option<f32>,
    /// `camera-pose` source: model, distance, thresholds.
    pub camera_pose: Option<crate::camera_pose::CameraPoseConfig>,
}

/// Arguments of `gesticulate skeleton`.
#[derive(Debug, Clone, clap::Args)]
pub struct SkeletonArgs {
    /// Config file (TOML, one section a role).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Backend: replay a recording, listen for UDP JSON datagrams, or synthesise a
    /// talking person.
    #[arg(long, value_enum)]
    pub source: Option<SkeletonSourceKind>,
    /// Recording to replay (skeleton CSV, Kinect v2 CSV/TSV, MSRC-12, MCAP).
    #[arg(long)]
    pub input: Option<PathBuf>,
    /// Format of --input (detected from its content when left out).
    #[arg(long, value_enum)]
    pub format: Option<Format>,
    /// Replay speed (2 plays twice as fast).
    #[arg(long)]
    pub speed: Option<f64>,
    /// Start the recording again when it ends.
    #[arg(long = "loop")]
    pub looping: bool,
    /// Publish without pacing (benchmarks).
    #[arg(long)]
    pub as_fast_as_possible: bool,
    /// Address the udp source listens on (default 127.0.0.1:9870, this machine only).
    #[arg(long)]
    pub listen: Option<String>,
    /// Senders the udp source takes: an IP or a CIDR block, repeatable or comma-separated;
    /// required to listen beyond loopback. It filters, it does not authenticate.
    #[arg(long, value_name = "IP|CIDR")]
    pub allow: Vec<String>,
    /// Seed of the synthetic motion.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Frame rate of the synthetic source (Hz).
    #[arg(long)]
    pub rate: Option<f64>,
    /// Stop after this many skeletons.
    #[arg(long)]
    pub frames: Option<u64>,
    /// Camera image width the joints' pixels refer to.
    #[arg(long)]
    pub width: Option<u32>,
    /// Camera image height.
    #[arg(long)]
    pub height: Option<u32>,
    /// Camera horizontal field of view (degrees).
    #[arg(long)]
    pub hfov_deg: Option<f32>,
    /// camera-pose: the BlazePose landmark model (default: the shipped lite one).
    #[arg(long)]
    pub pose_model: Option<PathBuf>,
    /// camera-pose: distance of the person from the camera, metres.
    #[arg(long)]
    pub distance_m: Option<f32>,
}

/// Where the udp source listens unless told: this machine only (ARCHITECTURE.md,
/// "Security").
pub const DEFAULT_UDP_LISTEN: &str = "127.0.0.1:9870";

/// Merges config and flags into the node's plan (flags win).
pub fn skeleton_plan(args: &SkeletonArgs) -> anyhow::Result<SkeletonPlan> {
    let c: SkeletonConfig = load_section(args.config.as_deref(), "skeleton")?;
    let source = args.source.or(c.source).context(
        "choose a skeleton source: --source replay|udp|synthetic|camera-pose (or `source` in [skeleton])",
    )?;
    let as_fast = args.as_fast_as_possible || c.as_fast_as_possible.unwrap_or(false);
    let speed = args.speed.or(c.speed).unwrap_or(1.0);
    anyhow::ensure!(
        speed.is_finite() && speed > 0.0,
        "--speed must be positive, not {speed}"
    );
    let rate_hz = args.rate.or(c.rate).unwrap_or(30.0);
    anyhow::ensure!(
        rate_hz.is_finite() && rate_hz > 0.0,
        "--rate must be positive, not {rate_hz}"
    );
    let listen_text = args
        .listen
        .clone()
        .or(c.listen)
        .unwrap_or_else(|| DEFAULT_UDP_LISTEN.into());
    let listen: std::net::SocketAddr = listen_text.parse().with_context(|| {
        format!("--listen `{listen_text}` is not an address like {DEFAULT_UDP_LISTEN}")
    })?;
    let allow = AllowList::parse(if args.allow.is_empty() {
        c.allow.as_deref().unwrap_or_default()
    } else {
        &args.allow
    })?;
    if source == SkeletonSourceKind::Udp {
        // Refused here, so `run --check` names it before anything starts.
        sender_filter(listen, &allow)?;
    }
    Ok(SkeletonPlan {
        source,
        input: args.input.clone().or(c.input),
        format: args.format.or(c.format),
        speed: (!as_fast).then_some(speed),
        looping: args.looping || c.looping.unwrap_or(false),
        listen,
        allow,
        seed: args.seed.or(c.seed).unwrap_or(0),
        rate_hz,
        frames: args.frames.or(c.frames),
        camera: camera_model(
            args.width.or(c.width),
            args.height.or(c.height),
            args.hfov_deg.or(c.hfov_deg),
        )?,
        camera_pose: {
            let mut pose = c.camera_pose.unwrap_or_default();
            if let Some(model) = &args.pose_model {
                pose.model = model.clone();
            }
            if let Some(d) = args.distance_m {
                pose.distance_m = d;
            }
            pose
        },
    })
}

fn camera_model(
    width: Option<u32>,
    height: Option<u32>,
    hfov_deg: Option<f32>,
) -> anyhow::Result<CameraModel> {
    let m = CameraModel {
        width: width.unwrap_or(DEFAULT_CAMERA.width),
        height: height.unwrap_or(DEFAULT_CAMERA.height),
        hfov_deg: hfov_deg.unwrap_or(DEFAULT_CAMERA.hfov_deg),
    };
    anyhow::ensure!(m.width > 0 && m.height > 0, "image size must not be 0");
    anyhow::ensure!(
        m.hfov_deg > 1.0 && m.hfov_deg < 179.0,
        "hfov_deg must be between 1 and 179, not {}",
        m.hfov_deg
    );
    Ok(m)
}

/// Runs `gesticulate skeleton`.
pub fn skeleton(args: SkeletonArgs) -> anyhow::Result<()> {
    run_skeleton(&skeleton_plan(&args)?)
}

/// The `[camera]` section of a config file.
#[derive(Debug, Clone, Default, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    pub source: Option<CameraSourceKind>,
    pub input: Option<String>,
    pub width: Option<u32>,
    pub height: Option<u32>,
    pub hfov_deg: Option<f32>,
    pub palm_fraction: Option<f32>,
    pub glove_seed: Option<u64>,
    pub gloves: Option<GloveStyle>,
    pub frames: Option<u64>,
    pub as_fast_as_possible: Option<bool>,
}

/// Arguments of `gesticulate camera`.
#[derive(Debug, Clone, clap::Args)]
pub struct CameraArgs {
    /// Config file (TOML, one section a role).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Backend: OpenCV VideoCapture, or gloves rendered at the skeletons' hands.
    #[arg(long, value_enum)]
    pub source: Option<CameraSourceKind>,
    /// opencv: a device index (`0`), a video file, or a GStreamer pipeline (with `!`).
    #[arg(long)]
    pub input: Option<String>,
    /// Image width (synthetic; asked of an opencv device).
    #[arg(long)]
    pub width: Option<u32>,
    /// Image height.
    #[arg(long)]
    pub height: Option<u32>,
    /// Horizontal field of view (degrees) of the intrinsics sent with each frame.
    #[arg(long)]
    pub hfov_deg: Option<f32>,
    /// synthetic: both gloves show this fraction of palm (1 palm, 0 back), fixed.
    #[arg(long)]
    pub palm_fraction: Option<f32>,
    /// synthetic: seed of the gloves' slow turning (used when no --palm-fraction).
    #[arg(long)]
    pub glove_seed: Option<u64>,
    /// Stop after this many frames.
    #[arg(long)]
    pub frames: Option<u64>,
    /// opencv file input: read without pacing at the file's frame rate.
    #[arg(long)]
    pub as_fast_as_possible: bool,
}

/// Merges config and flags into the node's plan (flags win).
pub fn camera_plan(args: &CameraArgs) -> anyhow::Result<CameraPlan> {
    let c: CameraConfig = load_section(args.config.as_deref(), "camera")?;
    let source = args
        .source
        .or(c.source)
        .context("choose a camera source: --source opencv|synthetic (or `source` in [camera])")?;
    let width = args.width.or(c.width);
    let height = args.height.or(c.height);
    let pattern = match args.palm_fraction.or(c.palm_fraction) {
        Some(f) => {
            anyhow::ensure!(
                (0.0..=1.0).contains(&f),
                "--palm-fraction must be in [0, 1], not {f}"
            );
            GlovePattern::Fixed(f)
        }
        None => GlovePattern::Seeded(args.glove_seed.or(c.glove_seed).unwrap_or(0)),
    };
    Ok(CameraPlan {
        source,
        input: args.input.clone().or(c.input),
        size_given: width.is_some() && height.is_some(),
        camera: camera_model(width, height, args.hfov_deg.or(c.hfov_deg))?,
        pattern,
        style: c.gloves.unwrap_or_default(),
        frames: args.frames.or(c.frames),
        as_fast_as_possible: args.as_fast_as_possible || c.as_fast_as_possible.unwrap_or(false),
    })
}

/// Runs `gesticulate camera`.
pub fn camera(args: CameraArgs) -> anyhow::Result<()> {
    run_camera(&camera_plan(&args)?)
}

/// Arguments of `gesticulate hands`.
#[derive(Debug, Clone, clap::Args)]
pub struct HandsArgs {
    /// Config file (TOML, one section a role); this role reads `[hands]`.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Show what the thresholds pick in one image (--input FRAME.png --output MASKS.png)
    /// instead of running the node.
    #[arg(long, requires_all = ["input", "output"])]
    pub calibrate: bool,
    /// Image to calibrate on.
    #[arg(long, requires = "calibrate")]
    pub input: Option<PathBuf>,
    /// Where to write the frame with both masks painted over it.
    #[arg(long, requires = "calibrate")]
    pub output: Option<PathBuf>,
}

/// Runs `gesticulate hands`: the glove classifier's node, or `--calibrate`.
pub fn hands(args: HandsArgs) -> anyhow::Result<()> {
    let cfg: GloveConfig = load_section(args.config.as_deref(), "hands")?;
    if args.calibrate {
        let (input, output) = (
            args.input.unwrap_or_default(),
            args.output.unwrap_or_default(),
        );
        return glove::node::calibrate(&input, &output, &cfg);
    }
    glove::node::run_node(cfg)
}

/// Arguments of `gesticulate import`.
#[derive(Debug, Clone, clap::Args)]
pub struct ImportArgs {
    /// Config file (TOML, one section a role; import has none of its own).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Format of --input (a recording's is detected from its content when left out;
    /// `video` runs the camera-pose source over a video file).
    #[arg(long, value_enum)]
    pub format: Option<ImportFormat>,
    /// The recording to convert.
    #[arg(long)]
    pub input: PathBuf,
    /// The skeleton CSV to write.
    #[arg(long)]
    pub output: PathBuf,
}

/// What `gesticulate import` reads: a recording format, or a video.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ImportFormat {
    SkeletonCsv,
    Kinect2Csv,
    Kinect2Tsv,
    Msrc12,
    /// MCAP from `gesticulate record`: its skeletons.
    Mcap,
    /// A video file: BlazePose on every frame (markerless, offline).
    Video,
}

impl ImportFormat {
    fn recording(self) -> Option<Format> {
        match self {
            ImportFormat::SkeletonCsv => Some(Format::SkeletonCsv),
            ImportFormat::Kinect2Csv => Some(Format::Kinect2Csv),
            ImportFormat::Kinect2Tsv => Some(Format::Kinect2Tsv),
            ImportFormat::Msrc12 => Some(Format::Msrc12),
            ImportFormat::Mcap => Some(Format::Mcap),
            ImportFormat::Video => None,
        }
    }
}

/// Runs `gesticulate import`: any recording format (or a video) -> the project's
/// skeleton CSV.
pub fn import(args: ImportArgs) -> anyhow::Result<()> {
    // The `[skeleton]` section holds the camera-pose settings a video import uses.
    let config: SkeletonConfig = load_section(args.config.as_deref(), "skeleton")?;
    if args.format == Some(ImportFormat::Video) {
        let pose = config.camera_pose.unwrap_or_default();
        pose.validate()?;
        let n = crate::camera_pose::import_video(&args.input, &args.output, &pose)?;
        println!(
            "{}: {n} frames -> {}",
            args.input.display(),
            args.output.display()
        );
        return Ok(());
    }
    let recording =
        load_recording_with_hands(&args.input, args.format.and_then(ImportFormat::recording))?;
    let frames = &recording.frames;
    crate::csv::write_skeleton_csv(&args.output, frames)?;
    let tracked = frames.iter().filter(|f| f.skeleton.tracked != 0).count();
    let span = frames.last().map_or(0.0, |f| f.t);
    println!(
        "{}: {} frames ({tracked} tracked) over {span:.1} s -> {}",
        args.input.display(),
        frames.len(),
        args.output.display()
    );
    // What the sensor saw of the hands goes beside, so file pipelines keep it; a stale
    // hands file of an earlier import would not match these frames, so it goes.
    let beside = crate::hands_csv::hands_path_beside(&args.output);
    match &recording.hands {
        Some(hands) => {
            crate::hands_csv::write_hands_csv(&beside, hands)?;
            let seen = |slot: usize| {
                hands
                    .iter()
                    .filter(|(_, h)| h.hands[slot].confidence > 0.0)
                    .count()
            };
            println!(
                "hands: left seen in {} frames, right in {} -> {}",
                seen(0),
                seen(1),
                beside.display()
            );
        }
        None if beside.is_file() => std::fs::remove_file(&beside)
            .with_context(|| format!("cannot remove the stale {}", beside.display()))?,
        None => {}
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Skel {
        #[command(flatten)]
        a: SkeletonArgs,
    }

    #[derive(Parser)]
    struct Cam {
        #[command(flatten)]
        a: CameraArgs,
    }

    #[test]
    fn flags_override_the_config_file() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = dir.path().join("g.toml");
        std::fs::write(
            &cfg,
            "[skeleton]\nsource = \"replay\"\ninput = \"a.csv\"\nspeed = 2.0\nloop = true\nformat = \"kinect2-tsv\"\n\
             [camera]\nsource = \"synthetic\"\npalm_fraction = 0.5\nwidth = 320\nheight = 240\n\
             gloves = { radius_m = 0.1 }\n",
        )
        .unwrap();
        let c = cfg.to_str().unwrap();
        let p = skeleton_plan(&Skel::parse_from(["x", "--config", c, "--speed", "3"]).a).unwrap();
        assert_eq!(p.source, SkeletonSourceKind::Replay);
        assert_eq!(p.speed, Some(3.0));
        assert!(p.looping);
        assert_eq!(p.format, Some(Format::Kinect2Tsv));
        let p = skeleton_plan(&Skel::parse_from(["x", "--config", c, "--as-fast-as-possible"]).a)
            .unwrap();
        assert_eq!(p.speed, None);
        let p =
            camera_plan(&Cam::parse_from(["x", "--config", c, "--palm-fraction", "1"]).a).unwrap();
        assert_eq!(p.pattern, GlovePattern::Fixed(1.0));
        assert_eq!((p.camera.width, p.camera.height), (320, 240));
        assert_eq!(p.style.radius_m, 0.1);
    }

    #[test]
    fn unknown_keys_and_missing_source_are_errors() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = dir.path().join("g.toml");
        std::fs::write(&cfg, "[skeleton]\nsped = 2.0\n").unwrap();
        let e = skeleton_plan(&Skel::parse_from(["x", "--config", cfg.to_str().unwrap()]).a)
            .unwrap_err()
            .to_string();
        assert!(e.contains("sped") && e.contains("g.toml"), "{e}");
        let e = skeleton_plan(&Skel::parse_from(["x"]).a)
            .unwrap_err()
            .to_string();
        assert!(e.contains("--source"), "{e}");
    }
}
