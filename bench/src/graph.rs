//! End to end: the graph of `launch/bench.toml` (synthetic skeletons -> retargeter ->
//! sink's log backend, with the generator) run as the real processes, watched from the
//! bus. Latency is read from the messages' own headers: `send_ns - capture_ns` of each
//! imitation command for the whole chain, `publish_ns - capture_ns` of each message for
//! the chain up to the hop that published it.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use anyhow::Context;
use hdrhistogram::Histogram;
use serde::Serialize;

use gesticulate_runtime::bus::{Bus, LeftoversGuard, Message};
use gesticulate_runtime::launch::{Graph, LaunchFile, Registry, RunningGraph};
use gesticulate_runtime::msg::{Header, RobotCommand, RobotEventKind};
use gesticulate_runtime::services::{self, Delivery};

use crate::harness::set_prefix;
use crate::report::{end_to_end, EndToEnd, Percentiles};

/// The benchmark graph, built into the binary so `gesticulate bench` runs from anywhere.
const LAUNCH_TEXT: &str = include_str!("../../launch/bench.toml");
const LAUNCH_PATH: &str = "launch/bench.toml";
/// How long the graph may take to send its first robot command.
pub const FIRST_COMMAND_TIMEOUT: Duration = Duration::from_secs(60);
/// Longest wait for the next robot command before the other topics are drained.
const POLL_SLICE: Duration = Duration::from_millis(5);

/// One run of the graph.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GraphPlan {
    /// The synthetic source's rate (Hz).
    pub rate_hz: f64,
    /// How long commands are collected once the first one came.
    pub collect: Duration,
}

/// The latency up to one hop of the graph: `publish_ns - capture_ns` of its messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct GraphHop {
    /// The topic's last path element: `skeleton`, `pose` or `robot`.
    pub hop: &'static str,
    #[serde(flatten)]
    pub latency: Percentiles,
}

/// What one run of the graph measured.
#[derive(Debug, Clone, PartialEq)]
pub struct GraphOutcome {
    pub end_to_end: EndToEnd,
    pub hops: Vec<GraphHop>,
}

/// The messages of a run, as headers and command pairs: the pure part of the measurement.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct Collected {
    pub skeleton: Vec<Header>,
    pub pose: Vec<Header>,
    pub robot: Vec<Header>,
    /// `(header.capture_ns, send_ns)` of imitation commands.
    pub commands: Vec<(u64, u64)>,
}

impl Collected {
    /// Keeps what a robot message tells: its header, and its pair when it is an
    /// imitation command (kind Command, utterance 0).
    pub fn add_robot(&mut self, c: &RobotCommand) {
        self.robot.push(c.header);
        if is_imitation_command(c) {
            self.commands.push((c.header.capture_ns, c.send_ns));
        }
    }

    /// The figures: end to end at `rate_hz`, with the achieved command rate over
    /// `elapsed`, and the latency up to each hop.
    pub fn outcome(&self, rate_hz: f64, elapsed: Duration) -> GraphOutcome {
        let mut e = end_to_end(Some(rate_hz), &self.commands);
        let secs = elapsed.as_secs_f64();
        e.achieved_hz = (secs > 0.0).then(|| self.commands.len() as f64 / secs);
        GraphOutcome {
            end_to_end: e,
            hops: vec![
                hop_latency("skeleton", &self.skeleton),
                hop_latency("pose", &self.pose),
                hop_latency("robot", &self.robot),
            ],
        }
    }
}

/// Whether `c` is a joint command of imitation (not speech, not an utterance event).
pub fn is_imitation_command(c: &RobotCommand) -> bool {
    c.kind == RobotEventKind::Command as u8 && c.utterance_id == 0
}

/// Latency percentiles of `publish_ns - capture_ns` over `headers` (reversed pairs are
/// left out).
pub fn hop_latency(hop: &'static str, headers: &[Header]) -> GraphHop {
    let mut histogram = Histogram::<u64>::new_with_bounds(1, 100_000_000_000, 3)
        .expect("1..100 s at 3 significant digits is a valid histogram");
    for h in headers {
        if let Some(latency) = h.publish_ns.checked_sub(h.capture_ns) {
            histogram.saturating_record(latency.max(1));
        }
    }
    GraphHop {
        hop,
        latency: Percentiles::of(&histogram),
    }
}

/// A prefix no other graph of this or another bench process uses.
pub(crate) fn unique_prefix() -> String {
    static NEXT: AtomicU32 = AtomicU32::new(0);
    format!(
        "gbench{}g{}_",
        std::process::id(),
        NEXT.fetch_add(1, Ordering::Relaxed)
    )
}

/// Removes the run's output directory (the sink's command log) when the run ends.
pub(crate) struct OutDir(pub(crate) PathBuf);

impl Drop for OutDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Launches the benchmark graph in shared memory of its own, waits for its first robot
/// command, collects for `plan.collect` and stops it.
pub fn run(plan: &GraphPlan, registry: &Registry) -> anyhow::Result<GraphOutcome> {
    let prefix = unique_prefix();
    // Dropped last, after the graph and this process's ports.
    let _leftovers = LeftoversGuard(prefix.clone());
    let out = OutDir(std::env::temp_dir().join(&prefix));
    std::fs::create_dir_all(&out.0).with_context(|| format!("creating {}", out.0.display()))?;
    let sets = [
        ("rate".to_owned(), format!("{}", plan.rate_hz)),
        ("out".to_owned(), out.0.display().to_string()),
    ];
    let file = LaunchFile::parse(LAUNCH_TEXT, Path::new(LAUNCH_PATH), &sets)?;
    // The graph's nodes inherit the prefix; this process's bus reads it.
    set_prefix(&prefix);
    let bus = Bus::new("bench-graph")?;
    let skeletons = bus.subscriber(&services::SKELETON, Delivery::Lossless)?;
    let poses = bus.subscriber(&services::POSE, Delivery::Lossless)?;
    let robot = bus.subscriber(&services::ROBOT, Delivery::Lossless)?;
    let exe = std::env::current_exe().context("finding this binary to start the graph")?;
    let graph =
        RunningGraph::start(Graph::new(file, registry)?, exe).context("starting the graph")?;

    let result = collect(plan, &skeletons, &poses, &robot);
    graph.stop();
    result
}

/// The benchmark graph split in two at the pose, as across two hosts: the sensor side
/// (source, retargeter, a bridge exporting poses) and the robot side (a bridge importing
/// them, the generator, the sink), two graphs of their own joined by two bridges over
/// loopback TCP. Each node is told its graph's prefix, so a restart lands in the right one.
const SPLIT_SENSOR: &str = r#"
[[node]]
name = "skeleton"
role = "skeleton"
args = ["--source", "synthetic", "--rate", "${rate}"]
env = { GESTICULATE_PREFIX = "${prefix}" }

[[node]]
name = "retarget"
role = "retarget"
env = { GESTICULATE_PREFIX = "${prefix}" }

[[node]]
name = "bridge"
role = "bridge"
args = ["--listen", "${endpoint}", "--export", "pose"]
env = { GESTICULATE_PREFIX = "${prefix}" }
"#;
const SPLIT_ROBOT: &str = r#"
[[node]]
name = "bridge"
role = "bridge"
args = ["--connect", "${endpoint}", "--import", "pose"]
env = { GESTICULATE_PREFIX = "${prefix}" }

[[node]]
name = "generate"
role = "generate"
env = { GESTICULATE_PREFIX = "${prefix}" }

[[node]]
name = "sink"
role = "sink"
args = ["--robot", "log:${out}/commands.csv"]
env = { GESTICULATE_PREFIX = "${prefix}" }
"#;

/// [`run`] on the graph split in two by bridges: capture (on the sensor side's clock,
/// re-based by the bridge) to the robot command on the other side.
pub fn run_split(plan: &GraphPlan, registry: &Registry) -> anyhow::Result<GraphOutcome> {
    let (sensor, robot_side) = (unique_prefix(), unique_prefix());
    let _leftovers = (
        LeftoversGuard(sensor.clone()),
        LeftoversGuard(robot_side.clone()),
    );
    let out = OutDir(std::env::temp_dir().join(&robot_side));
    std::fs::create_dir_all(&out.0).with_context(|| format!("creating {}", out.0.display()))?;
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .context("finding a free TCP port on loopback")?
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let sets = |prefix: &str| {
        [
            ("rate".to_owned(), format!("{}", plan.rate_hz)),
            ("out".to_owned(), out.0.display().to_string()),
            ("endpoint".to_owned(), endpoint.clone()),
            ("prefix".to_owned(), prefix.to_owned()),
        ]
    };
    let file = |text, name, prefix: &str| {
        LaunchFile::parse(text, Path::new(name), &sets(prefix))
            .and_then(|f| Graph::new(f, registry))
    };
    let sensor_graph = file(SPLIT_SENSOR, "split-sensor.toml", &sensor)?;
    let robot_graph = file(SPLIT_ROBOT, "split-robot.toml", &robot_side)?;
    let bus_sensor = Bus::on_graph(&sensor, "bench-split-sensor")?;
    let bus_robot = Bus::on_graph(&robot_side, "bench-split-robot")?;
    let skeletons = bus_sensor.subscriber(&services::SKELETON, Delivery::Lossless)?;
    let poses = bus_robot.subscriber(&services::POSE, Delivery::Lossless)?;
    let robot = bus_robot.subscriber(&services::ROBOT, Delivery::Lossless)?;
    let exe = std::env::current_exe().context("finding this binary to start the graph")?;
    let robot_running =
        RunningGraph::start(robot_graph, exe.clone()).context("starting the robot side")?;
    let sensor_running =
        RunningGraph::start(sensor_graph, exe).context("starting the sensor side")?;
    let result = collect(plan, &skeletons, &poses, &robot);
    sensor_running.stop();
    robot_running.stop();
    result
}

/// Waits for the first imitation command, then collects for `plan.collect`.
fn collect<S, P>(
    plan: &GraphPlan,
    skeletons: &gesticulate_runtime::bus::Subscriber<S>,
    poses: &gesticulate_runtime::bus::Subscriber<P>,
    robot: &gesticulate_runtime::bus::Subscriber<RobotCommand>,
) -> anyhow::Result<GraphOutcome>
where
    S: Message,
    P: Message,
{
    let started = Instant::now();
    let first = loop {
        if let Some(c) = robot.next_timeout(Duration::from_millis(100))? {
            if is_imitation_command(&c) {
                break c;
            }
        }
        anyhow::ensure!(
            started.elapsed() < FIRST_COMMAND_TIMEOUT,
            "no robot command within {FIRST_COMMAND_TIMEOUT:?}: the graph did not come up \
            (see the log above)"
        );
    };
    // Messages before the first command are start-up: drop them.
    while skeletons.next()?.is_some() || poses.next()?.is_some() {}
    let mut collected = Collected::default();
    collected.add_robot(&first);
    let from = Instant::now();
    while from.elapsed() < plan.collect {
        if let Some(c) = robot.next_timeout(POLL_SLICE)? {
            collected.add_robot(&c);
        }
        while let Some(c) = robot.next()? {
            collected.add_robot(&c);
        }
        while let Some(s) = skeletons.next()? {
            collected.skeleton.push(*s.header());
        }
        while let Some(p) = poses.next()? {
            collected.pose.push(*p.header());
        }
    }
    Ok(collected.outcome(plan.rate_hz, from.elapsed()))
}

/// How fast the supervisor brings a killed node back: what one restart took.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Restart {
    /// SIGKILL to the first message the replacement published.
    pub kill_to_stream_ns: u64,
    /// SIGKILL to the supervisor noticing the death and starting the replacement
    /// (its back-off included).
    pub kill_to_respawn_ns: u64,
}

/// Kills the synthetic skeleton source of a one-node graph with SIGKILL `times` times and
/// measures how long the stream is gone each time. The supervisor runs on this thread, so
/// the pid it started is known exactly.
pub fn restarts(times: usize, registry: &Registry) -> anyhow::Result<Vec<Restart>> {
    use gesticulate_runtime::launch::{Supervisor, SupervisorEvent};
    let prefix = unique_prefix();
    // Dropped last, after the graph and this process's ports.
    let _leftovers = LeftoversGuard(prefix.clone());
    let text = "[[node]]\nname = \"skeleton\"\nrole = \"skeleton\"\n\
                args = [\"--source\", \"synthetic\", \"--rate\", \"100\"]\n\
                restart = \"always\"\nmax_restarts = 100\n";
    let file = LaunchFile::parse(text, Path::new("restart-bench.toml"), &[])?;
    set_prefix(&prefix);
    let bus = Bus::new("bench-restart")?;
    let skeletons = bus.subscriber(&services::SKELETON, Delivery::Newest)?;
    let exe = std::env::current_exe().context("finding this binary to start the graph")?;
    let mut supervisor = Supervisor::new(Graph::new(file, registry)?, exe);
    let mut out = Vec::with_capacity(times);
    let result = (|| -> anyhow::Result<()> {
        for _ in 0..times {
            // Wait for the stream, then kill its publisher.
            let started = Instant::now();
            loop {
                supervisor.poll()?;
                if skeletons.next_timeout(POLL_SLICE)?.is_some() {
                    break;
                }
                anyhow::ensure!(
                    started.elapsed() < FIRST_COMMAND_TIMEOUT,
                    "the skeleton source did not publish"
                );
            }
            let pid = supervisor
                .pid("skeleton")
                .context("the source is not running")?;
            let events_before = supervisor.events.len();
            let killed_ns = gesticulate_runtime::clock::monotonic_ns();
            // SAFETY: kill(2) on the pid of a child this supervisor started.
            unsafe { libc::kill(pid as i32, libc::SIGKILL) };
            let mut respawn_ns = None;
            loop {
                supervisor.poll()?;
                if respawn_ns.is_none()
                    && supervisor.events[events_before..]
                        .iter()
                        .any(|e| matches!(e, SupervisorEvent::Restarted { .. }))
                {
                    respawn_ns = Some(gesticulate_runtime::clock::monotonic_ns());
                }
                if let Some(s) = skeletons.next_timeout(Duration::from_millis(1))? {
                    // Only a message published after the kill is the replacement's.
                    if s.header.publish_ns > killed_ns && respawn_ns.is_some() {
                        out.push(Restart {
                            kill_to_stream_ns: s.header.publish_ns - killed_ns,
                            kill_to_respawn_ns: respawn_ns.unwrap_or(killed_ns) - killed_ns,
                        });
                        break;
                    }
                }
                anyhow::ensure!(
                    Duration::from_nanos(gesticulate_runtime::clock::monotonic_ns() - killed_ns)
                        < FIRST_COMMAND_TIMEOUT,
                    "the killed source never came back"
                );
            }
        }
        Ok(())
    })();
    supervisor.shutdown(Duration::from_secs(3));
    result.map(|_| out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(capture_ns: u64, publish_ns: u64) -> Header {
        Header {
            seq: 0,
            capture_ns,
            publish_ns,
        }
    }

    fn command(
        kind: RobotEventKind,
        utterance_id: u64,
        capture_ns: u64,
        send_ns: u64,
    ) -> RobotCommand {
        RobotCommand {
            header: header(capture_ns, send_ns),
            send_ns,
            utterance_id,
            joints: [0.0; 14],
            clamped: 0,
            kind: kind as u8,
            status: 0,
            _pad: [0; 2],
        }
    }

    #[test]
    fn only_imitation_commands_count_end_to_end() {
        let mut c = Collected::default();
        c.add_robot(&command(RobotEventKind::Command, 0, 1_000, 3_000));
        c.add_robot(&command(RobotEventKind::Command, 7, 1_000, 900_000));
        c.add_robot(&command(
            RobotEventKind::UtteranceStarted,
            7,
            1_000,
            900_000,
        ));
        assert_eq!(c.commands, vec![(1_000, 3_000)]);
        assert_eq!(c.robot.len(), 3);
        let o = c.outcome(30.0, Duration::from_secs(2));
        assert_eq!(o.end_to_end.n, 1);
        assert_eq!(o.end_to_end.rate_hz, Some(30.0));
        assert_eq!(o.end_to_end.achieved_hz, Some(0.5));
        let names: Vec<_> = o.hops.iter().map(|h| h.hop).collect();
        assert_eq!(names, ["skeleton", "pose", "robot"]);
        assert_eq!(o.hops[2].latency.n, 3);
    }

    #[test]
    fn hop_latency_is_publish_minus_capture_and_skips_reversed_headers() {
        let headers = [header(100, 600), header(100, 1_100), header(500, 400)];
        let h = hop_latency("pose", &headers);
        assert_eq!(h.latency.n, 2);
        assert!(
            h.latency.p50_ns >= 500 && h.latency.max_ns <= 1_001,
            "{h:?}"
        );
    }

    #[test]
    fn the_built_in_launch_file_takes_the_rate_and_the_output_directory() {
        let sets = [
            ("rate".to_owned(), "1000".to_owned()),
            ("out".to_owned(), "/tmp/x".to_owned()),
        ];
        let file = LaunchFile::parse(LAUNCH_TEXT, Path::new(LAUNCH_PATH), &sets).unwrap();
        let args: Vec<String> = file.node.iter().flat_map(|n| n.args.clone()).collect();
        assert!(args.contains(&"1000".to_owned()), "{args:?}");
        assert!(
            args.contains(&"log:/tmp/x/commands.csv".to_owned()),
            "{args:?}"
        );
    }
}
