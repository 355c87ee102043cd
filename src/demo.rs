//! `gesticulate demo`: the whole pipeline on one command.
//!
//! It launches the real process graph of `launch/demo.toml` (replay source, synthetic
//! gloves camera, hand classifier, retargeter, generator, sink, recorder) under the
//! supervisor, lets the robot imitate the recorded person for a few seconds, then sends
//! three sentences as speech requests and waits for each utterance's done event. While it
//! runs it watches the services like any other subscriber and composes the video; at the
//! end it stops the graph and writes everything to `demo-out/`.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context;
use gesticulate_runtime::bus::Bus;
use gesticulate_runtime::csv::PoseFrame;
use gesticulate_runtime::launch::{Graph, LaunchFile, Registry, RunningGraph, SupervisorEvent};
use gesticulate_runtime::msg::{RobotCommand, RobotEventKind, Skeleton, SpeechRequest};
use gesticulate_runtime::services::{self, Delivery};

use crate::video::demo::VideoComposer;

/// The sentences of the full demo: short, medium, long.
pub(crate) const SENTENCES: [&str; 3] = [
    "Hello! I am Pepper.",
    "I learned these gestures by watching people talk, and now I make up my own.",
    "Every time I speak, a generative network trained on human motion gives me new units of \
     movement, and I play them one after the other, smoothly and safely, for exactly as long \
     as my sentence lasts.",
];
/// The sentence of `--short`.
const SHORT_SENTENCE: &str = "Hello! I learned to gesture by watching people.";

/// Frames a second of the demo video.
const VIDEO_FPS: f64 = 15.0;

/// Arguments of `gesticulate demo`.
#[derive(Debug, Clone, clap::Args)]
pub struct DemoArgs {
    /// Robot to drive: `sim` (default), `tcp://HOST:9559` (NAOqi 2.5), `tcps://HOST:9503`
    /// (NAOqi 2.9; password from GESTICULATE_ROBOT_PASSWORD).
    #[arg(long, default_value = "sim")]
    pub robot: String,
    /// A shorter run of the same graph (a few seconds of imitation, one sentence).
    #[arg(long)]
    pub short: bool,
    /// Where the outputs go.
    #[arg(long, default_value = "demo-out")]
    pub output: PathBuf,
    /// The recording the replay source plays (default: the embedded one).
    #[arg(long)]
    pub input: Option<PathBuf>,
    /// The generator model (default: the shipped one).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// The launch file of the graph.
    #[arg(long)]
    pub launch: Option<PathBuf>,
    /// Seconds of imitation before the robot speaks.
    #[arg(long)]
    pub imitate: Option<f64>,
    /// With a real robot: connect and read its pose, log what would be sent, never move
    /// it or make it speak (the sink's `--dry-run`). The way to try a robot first.
    #[arg(long)]
    pub dry_run: bool,
}

/// Files of the project found from wherever the binary runs on the machine that built it.
fn project_file(relative: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(relative)
}

/// What one utterance did.
#[derive(Debug, Clone, serde::Serialize)]
struct UtteranceReport {
    text: String,
    id: u64,
    duration_s: f32,
    units: u32,
    /// Request sent to done event, seconds.
    wall_s: f64,
}

pub fn demo(args: DemoArgs, registry: &Registry) -> anyhow::Result<()> {
    let out = args.output.clone();
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    let out = out.canonicalize()?;
    let input = args
        .input
        .clone()
        .unwrap_or_else(|| project_file("data/laban-Ges02_balancinghands.csv"));
    let model = args
        .model
        .clone()
        .unwrap_or_else(gesticulate_generator::default_model_path);
    let launch = args
        .launch
        .clone()
        .unwrap_or_else(|| project_file("launch/demo.toml"));
    for (what, path) in [
        ("recording", &input),
        ("model", &model),
        ("launch file", &launch),
    ] {
        anyhow::ensure!(
            path.exists(),
            "the demo's {what} {} does not exist",
            path.display()
        );
    }
    // The demo's graph gets shared memory of its own, so it never meets another graph.
    if std::env::var_os(gesticulate_runtime::bus::PREFIX_ENV).is_none() {
        std::env::set_var(
            gesticulate_runtime::bus::PREFIX_ENV,
            format!("gdemo{}_", std::process::id()),
        );
    }
    // The simulated robot writes its pose, speech and person CSVs beside the demo's
    // outputs, and its video is drawn from them (`sim/sim.mp4`).
    let robot_url = if args.robot == "sim" {
        format!("sim:{}", out.join("sim").display())
    } else {
        args.robot.clone()
    };
    let sets = [
        ("robot", robot_url),
        ("recording", input.display().to_string()),
        ("model", model.display().to_string()),
        ("out", out.display().to_string()),
    ]
    .map(|(k, v)| (k.to_string(), v));
    let mut file = LaunchFile::load(&launch, &sets)?;
    for sink in file.node.iter_mut().filter(|n| n.role == "sink") {
        if args.dry_run {
            sink.args.push("--dry-run".into());
        }
        // The demo draws the sim's video once the graph has stopped. Drawn by the sink as
        // it stops, after its move to rest, it could take longer than the graph's grace:
        // the sink was killed mid-draw and the demo drew it again anyway.
        if args.robot == "sim" {
            sink.args.push("--no-video".into());
        }
    }
    let exe = std::env::current_exe()?;

    let bus = Bus::new("demo")?;
    let skeletons = bus.subscriber(&services::SKELETON, Delivery::Newest)?;
    let robot = bus.subscriber(&services::ROBOT, Delivery::Lossless)?;
    let frames = bus.frame_subscriber()?;
    let speech = bus.speech_client()?;

    tracing::info!("starting the graph of {}", launch.display());
    let graph = RunningGraph::start(Graph::new(file, registry)?, exe)?;
    let mut session = Session {
        video: VideoComposer::create(&out, VIDEO_FPS)?,
        commands: Vec::new(),
        last_skeleton: None,
        last_command: None,
        caption: String::new(),
        next_frame: Instant::now(),
        started: Instant::now(),
    };
    let imitate = args.imitate.unwrap_or(if args.short { 3.0 } else { 8.0 });
    let run = (|| -> anyhow::Result<Vec<UtteranceReport>> {
        // 1. Imitation: wait until the robot follows the person, then watch it.
        session.caption = "imitating the person".into();
        let first = Instant::now();
        while !session
            .commands
            .iter()
            .any(|c| c.kind == RobotEventKind::Command as u8)
        {
            anyhow::ensure!(
                first.elapsed() < Duration::from_secs(60),
                "no robot command within 60 s: the graph did not come up (see the log above)"
            );
            session.pump(&bus, &skeletons, &robot, &frames)?;
        }
        tracing::info!(
            "the robot imitates the person ({:.1} s to the first command); watching for {imitate:.1} s",
            first.elapsed().as_secs_f64()
        );
        let until = Instant::now() + Duration::from_secs_f64(imitate);
        while Instant::now() < until {
            session.pump(&bus, &skeletons, &robot, &frames)?;
        }
        // 2. Speech: each sentence is estimated, generated, sliced and played.
        let sentences: Vec<&str> = if args.short {
            vec![SHORT_SENTENCE]
        } else {
            SENTENCES.to_vec()
        };
        let mut reports = Vec::new();
        for text in sentences {
            let sent = Instant::now();
            let response = speech
                .request(
                    &SpeechRequest::new(text, None, None)?,
                    Duration::from_secs(30),
                )
                .context("the sink did not take the speech request")?;
            anyhow::ensure!(
                response.accepted != 0,
                "the sink refused \"{text}\": {}",
                response.reason()
            );
            tracing::info!(
                "saying \"{text}\" ({:.1} s, {} units, utterance {})",
                response.duration_s,
                response.units,
                response.id
            );
            session.caption = text.to_string();
            let mut still_due = reports
                .is_empty()
                .then(|| sent + Duration::from_secs_f64(response.duration_s as f64 / 2.0));
            let limit = Duration::from_secs_f64(response.duration_s as f64 + 30.0);
            while !session.commands.iter().any(|c| {
                c.kind == RobotEventKind::UtteranceDone as u8 && c.utterance_id == response.id
            }) {
                anyhow::ensure!(
                    sent.elapsed() < limit,
                    "utterance {} did not finish within {limit:?}",
                    response.id
                );
                session.pump(&bus, &skeletons, &robot, &frames)?;
                if still_due.is_some_and(|t| Instant::now() >= t) {
                    session.video.save_still(&out.join("still.png"))?;
                    still_due = None;
                }
            }
            reports.push(UtteranceReport {
                text: text.to_string(),
                id: response.id,
                duration_s: response.duration_s,
                units: response.units,
                wall_s: sent.elapsed().as_secs_f64(),
            });
        }
        session.caption.clear();
        // A moment at rest to close the video.
        let until = Instant::now() + Duration::from_secs(1);
        while Instant::now() < until {
            session.pump(&bus, &skeletons, &robot, &frames)?;
        }
        Ok(reports)
    })();
    tracing::info!("stopping the graph");
    let events = graph.stop();
    // The demo's own node was the graph's last: with it gone, nothing of the graph stays
    // in shared memory.
    drop((skeletons, robot, frames, speech, bus));
    gesticulate_runtime::bus::remove_graph_leftovers(&gesticulate_runtime::bus::iceoryx_config()?);
    let reports = run?;
    let frames_written = session.video.finish()?;
    // The sim's video, from the files the sim wrote (the sink was told not to draw it).
    if args.robot == "sim" {
        let video = crate::video::sim::ensure_sim_video(&out.join("sim"))?;
        tracing::info!("the simulated robot's video: {}", video.display());
    }
    write_outputs(&out, &session.commands, &reports, &events, frames_written)
}

/// The demo's view of the running graph.
struct Session {
    video: VideoComposer,
    commands: Vec<RobotCommand>,
    last_skeleton: Option<Skeleton>,
    last_command: Option<[f32; 14]>,
    caption: String,
    next_frame: Instant,
    started: Instant,
}

impl Session {
    /// Takes what arrived, and draws a video frame when one is due; sleeps until the next
    /// frame is due (or a message arrives) so it never spins.
    fn pump(
        &mut self,
        bus: &Bus,
        skeletons: &gesticulate_runtime::bus::Subscriber<Skeleton>,
        robot: &gesticulate_runtime::bus::Subscriber<RobotCommand>,
        frames: &gesticulate_runtime::bus::FrameSubscriber,
    ) -> anyhow::Result<()> {
        if let Some(s) = skeletons.latest()? {
            self.last_skeleton = Some(s);
        }
        while let Some(c) = robot.next()? {
            if c.kind == RobotEventKind::Command as u8 {
                self.last_command = Some(c.joints);
            }
            self.commands.push(c);
        }
        let now = Instant::now();
        if now >= self.next_frame {
            let frame = frames.latest()?;
            self.video.draw(
                frame.as_ref().map(|f| (f.header(), f.data())),
                self.last_skeleton.as_ref(),
                self.last_command.as_ref(),
                &self.caption,
                self.started.elapsed().as_secs_f64(),
            )?;
            self.next_frame += Duration::from_secs_f64(1.0 / VIDEO_FPS);
            if self.next_frame < now {
                // Fell behind (a slow machine): keep the video's clock, skip no frames.
                self.next_frame = now + Duration::from_secs_f64(1.0 / VIDEO_FPS);
            }
        }
        let wait = self.next_frame.saturating_duration_since(Instant::now());
        anyhow::ensure!(
            bus.sleep(wait.min(Duration::from_millis(20))),
            "interrupted"
        );
        Ok(())
    }
}

/// p50, p99 and max of a set of nanosecond figures.
fn percentiles(mut v: Vec<u64>) -> Option<(u64, u64, u64)> {
    if v.is_empty() {
        return None;
    }
    v.sort_unstable();
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    Some((at(0.5), at(0.99), *v.last().unwrap()))
}

fn write_outputs(
    out: &Path,
    commands: &[RobotCommand],
    reports: &[UtteranceReport],
    events: &[SupervisorEvent],
    frames_written: u64,
) -> anyhow::Result<()> {
    let sent: Vec<&RobotCommand> = commands
        .iter()
        .filter(|c| c.kind == RobotEventKind::Command as u8)
        .collect();
    let t0 = sent.first().map(|c| c.send_ns).unwrap_or(0);
    let poses: Vec<PoseFrame> = sent
        .iter()
        .map(|c| PoseFrame {
            t: (c.send_ns.saturating_sub(t0)) as f64 * 1e-9,
            joints: c.joints,
        })
        .collect();
    gesticulate_runtime::csv::write_pose_csv(out.join("robot.csv"), &poses)?;
    // End to end: from the capture of the sensor data (or of the speech request) to the
    // command going to the robot.
    let imitation: Vec<u64> = sent
        .iter()
        .filter(|c| c.utterance_id == 0 && c.header.capture_ns > 0)
        .map(|c| c.send_ns.saturating_sub(c.header.capture_ns))
        .collect();
    let clamped: u64 = sent.iter().map(|c| c.clamped as u64).sum();
    let restarts = events
        .iter()
        .filter(|e| matches!(e, SupervisorEvent::Restarted { .. }))
        .count();
    let latency = percentiles(imitation.clone());
    let summary = serde_json::json!({
        "commands": sent.len(),
        "commands_clamped": clamped,
        "video_frames": frames_written,
        "video_fps": VIDEO_FPS,
        "node_restarts": restarts,
        "end_to_end_imitation": latency.map(|(p50, p99, max)| serde_json::json!({
            "n": imitation.len(), "p50_ns": p50, "p99_ns": p99, "max_ns": max,
        })),
        "utterances": reports,
    });
    std::fs::write(
        out.join("latency.json"),
        serde_json::to_string_pretty(&summary)? + "\n",
    )?;

    println!("demo outputs in {}:", out.display());
    for f in [
        "demo.avi",
        "still.png",
        "robot.csv",
        "demo.mcap",
        "latency.json",
    ] {
        println!("  {}", out.join(f).display());
    }
    println!();
    println!("{:<60} {:>8} {:>6}", "sentence", "dur (s)", "units");
    for r in reports {
        let mut text = r.text.clone();
        if text.chars().count() > 57 {
            text = text.chars().take(56).collect::<String>() + "…";
        }
        println!("{text:<60} {:>8.1} {:>6}", r.duration_s, r.units);
    }
    match latency {
        Some((p50, p99, _)) => println!(
            "\nend-to-end latency (capture -> robot command, imitation): p50 {:.2} ms, p99 {:.2} ms over {} commands",
            p50 as f64 / 1e6,
            p99 as f64 / 1e6,
            imitation.len()
        ),
        None => println!("\nend-to-end latency: no imitation commands"),
    }
    println!(
        "commands sent: {}, joint values clamped by the safety filter: {clamped}",
        sent.len()
    );
    if restarts > 0 {
        println!("nodes restarted by the supervisor: {restarts}");
    }
    Ok(())
}
