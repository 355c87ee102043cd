//! A sink killed (SIGKILL) and restarted by the supervisor, against the libqi stand-in
//! robot (`fake_naoqi.py`, a process that outlives the sink as a real robot does): the
//! utterance it was playing goes on to its end and its done event (`say --wait`
//! succeeds), and the robot's own Autonomous Life and speaking-movement settings are
//! what it is left with when the graph stops, not the "disabled" the dead sink left.

#[path = "../naoqi_sink/qi/tests/peer/mod.rs"]
mod peer;
mod support;

use std::path::Path;
use std::process::Stdio;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use gesticulate_runtime::pepper::REST_POSE;
use gesticulate_runtime::PEPPER_JOINTS;
use peer::{floats, wait_for, FakeNaoqi};
use serde_json::Value as Json;
use support::StopOnDrop;

/// The pid of the child of `parent` running role `role` (read from /proc).
fn node_pid(parent: u32, role: &str) -> Option<u32> {
    for entry in std::fs::read_dir("/proc").ok()?.flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
            continue;
        };
        // The fields after the command name, which is in parentheses.
        let after = stat.rsplit_once(')').map(|(_, a)| a).unwrap_or("");
        let ppid = after.split_whitespace().nth(1).and_then(|p| p.parse().ok());
        if ppid != Some(parent) {
            continue;
        }
        let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
        let mut args = cmdline.split(|b| *b == 0);
        if args.nth(1) == Some(role.as_bytes()) {
            return Some(pid);
        }
    }
    None
}

/// A running `gesticulate run`, its log forwarded to the test's and counted.
struct Graph {
    process: StopOnDrop,
    ready: Arc<AtomicUsize>,
    /// Lines of the sink's readback saying the robot stopped short of its commands.
    stopped_short: Arc<AtomicUsize>,
}

impl Graph {
    fn pid(&mut self) -> u32 {
        self.process.child().id()
    }

    /// Waits until a sink (other than `not`) serves speech requests, `n` times since the
    /// start; its pid.
    fn wait_sink(&mut self, n: usize, not: Option<u32>) -> u32 {
        let graph = self.pid();
        wait_for(support::PATIENCE, "the sink to be ready", || {
            (self.ready.load(Ordering::SeqCst) >= n).then_some(())
        });
        wait_for(support::PATIENCE, "the sink's pid", || {
            node_pid(graph, "sink").filter(|p| Some(*p) != not)
        })
    }
}

/// `gesticulate run` of a graph of the generator and a sink on `robot`, on a graph of its
/// own, its sink state in `dir/state`.
fn start_graph(prefix: &str, dir: &Path, robot: &str) -> Graph {
    let launch = dir.join("graph.toml");
    let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("generator/models/default.onnx");
    std::fs::write(
        &launch,
        format!(
            r#"
[[node]]
name = "generate"
role = "generate"
args = ["--model", "{}"]
restart = "on-failure"

[[node]]
name = "sink"
role = "sink"
args = ["--robot", "{robot}", "--estimator", "rate", "--no-imitate"]
restart = "on-failure"
"#,
            model.display()
        ),
    )
    .unwrap();
    let mut process = StopOnDrop::new(
        support::gesticulate(prefix, &["run", launch.to_str().unwrap()])
            .env("GESTICULATE_STATE_DIR", dir.join("state"))
            .env("RUST_LOG", "info")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let ready = Arc::new(AtomicUsize::new(0));
    let stopped_short = Arc::new(AtomicUsize::new(0));
    let lines = support::lines_of(process.child().stderr.take().unwrap());
    let (counter, short) = (ready.clone(), stopped_short.clone());
    std::thread::spawn(move || {
        for line in lines {
            eprintln!("{line}");
            if line.starts_with("[sink]") && line.contains("sink ready") {
                counter.fetch_add(1, Ordering::SeqCst);
            }
            if line.starts_with("[sink]") && line.contains("stopped short") {
                short.fetch_add(1, Ordering::SeqCst);
            }
        }
    });
    Graph {
        process,
        ready,
        stopped_short,
    }
}

fn sigkill(pid: u32) {
    // SAFETY: kill(2) with a valid signal on a pid this test found as its graph's node.
    assert_eq!(unsafe { libc::kill(pid as i32, libc::SIGKILL) }, 0);
}

fn t(call: &Json) -> f64 {
    call["t"].as_f64().unwrap()
}

/// The robot's monotonic clock (Python's time.monotonic, CLOCK_MONOTONIC), seconds.
fn now_s() -> f64 {
    gesticulate_runtime::clock::monotonic_ns() as f64 / 1e9
}

/// The last keyframe of an angleInterpolation, in joint order.
fn last_keyframe(call: &Json) -> [f64; PEPPER_JOINTS] {
    let mut pose = [0.0; PEPPER_JOINTS];
    for (j, angles) in call["args"][1].as_array().unwrap().iter().enumerate() {
        pose[j] = *floats(angles).last().unwrap();
    }
    pose
}

const LONG_SENTENCE: &str = "Every time I speak, a generative network trained on human motion \
    gives me new units of movement, and I play them one after the other, smoothly and \
    safely, for exactly as long as my sentence lasts.";

#[test]
fn a_sink_killed_mid_sentence_finishes_it_and_the_robot_is_restored() {
    let Some(python) = peer::python() else { return };
    // 36 words at 150 a minute: a voice of about 14 s.
    let fake = FakeNaoqi::start_with(&python, "tcp://127.0.0.1:0", &["--say-wpm", "150"]);
    let (prefix, _guard) = support::graph("gtrst");
    let dir = tempfile::tempdir().unwrap();
    let mut graph = start_graph(&prefix, dir.path(), &fake.url);
    let first = graph.wait_sink(1, None);

    let say = support::gesticulate(&prefix, &["say", "--wait", LONG_SENTENCE])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    fake.wait_calls("ALTextToSpeech", "say", 1);
    fake.wait_calls("ALMotion", "angleInterpolation", 1);
    // Mid-sentence: a few seconds into a 14 s voice.
    std::thread::sleep(Duration::from_secs(3));
    let killed_at = now_s();
    sigkill(first);
    graph.wait_sink(2, Some(first));

    let waited = Instant::now();
    let said_done = say.wait_with_output().unwrap();
    assert!(
        said_done.status.success(),
        "say --wait ends with the utterance's done event: {}",
        String::from_utf8_lossy(&said_done.stderr)
    );
    assert!(waited.elapsed() < Duration::from_secs(40));
    assert_eq!(
        fake.calls_of("ALTextToSpeech", "say").len(),
        1,
        "said once, not again"
    );
    let speech_end = wait_for(support::PATIENCE, "the voice to end", || {
        fake.calls_of("ALTextToSpeech", "say")[0]["t_end"].as_f64()
    });

    // The restarted sink went on gesturing while the robot spoke, and ended at rest.
    let motions: Vec<Json> = fake
        .calls()
        .into_iter()
        .filter(|c| {
            c["service"] == "ALMotion"
                && (c["method"] == "angleInterpolation" || c["method"] == "setAngles")
        })
        .collect();
    let after_restart: Vec<&Json> = motions.iter().filter(|c| t(c) > killed_at).collect();
    assert!(
        after_restart
            .iter()
            .any(|c| c["method"] == "angleInterpolation" && t(c) < speech_end - 1.0),
        "gestures after the restart, before the speech ended"
    );
    assert!(
        after_restart.iter().all(|c| c["method"] != "setAngles"),
        "no imitation in the middle of the sentence"
    );
    let last = motions.last().unwrap();
    assert_eq!(last["method"], "angleInterpolation");
    let end = last_keyframe(last);
    for j in 0..PEPPER_JOINTS {
        assert!(
            (end[j] - REST_POSE[j] as f64).abs() < 2e-3,
            "ends at rest: {end:?}"
        );
    }

    // The stand-in follows every command: a sink that resumed on it, timing what it sent
    // from the right clock, sees nothing stopped short.
    assert_eq!(
        graph.stopped_short.load(Ordering::SeqCst),
        0,
        "readback false alarms"
    );

    // Stopped (SIGTERM): the robot's own settings are back.
    terminate(graph);
    let life = fake.calls_of("ALAutonomousLife", "setState");
    assert_eq!(life.last().unwrap()["args"][0], "solitary", "{life:?}");
    let speaking = fake.calls_of("ALSpeakingMovement", "setEnabled");
    assert_eq!(speaking.last().unwrap()["args"][0], true);
    assert_no_state_left(dir.path());
}

#[test]
fn autonomous_life_is_restored_after_a_sink_crash() {
    let Some(python) = peer::python() else { return };
    let fake = FakeNaoqi::start(&python, "tcp://127.0.0.1:0");
    let (prefix, _guard) = support::graph("gtlife");
    let dir = tempfile::tempdir().unwrap();
    let mut graph = start_graph(&prefix, dir.path(), &fake.url);
    let first = graph.wait_sink(1, None);
    sigkill(first);
    graph.wait_sink(2, Some(first));
    // The restarted sink found the robot disabled, as the dead one left it.
    let states: Vec<Json> = fake.calls_of("ALAutonomousLife", "getState");
    assert!(states.len() >= 2);
    terminate(graph);
    let life = fake.calls_of("ALAutonomousLife", "setState");
    assert_eq!(life[0]["args"][0], "disabled");
    assert_eq!(
        life.last().unwrap()["args"][0],
        "solitary",
        "the robot's own state, not the dead sink's: {life:?}"
    );
    let speaking = fake.calls_of("ALSpeakingMovement", "setEnabled");
    assert_eq!(speaking.last().unwrap()["args"][0], true, "{speaking:?}");
    assert_no_state_left(dir.path());
}

/// Once restored, nothing of the sink's state is left.
fn assert_no_state_left(dir: &Path) {
    let left: Vec<_> = std::fs::read_dir(dir.join("state"))
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path())
        .collect();
    assert!(left.is_empty(), "state left: {left:?}");
}

/// SIGTERM, as Ctrl-C or a service manager would; waits for the graph to stop.
fn terminate(graph: Graph) {
    let mut child = graph.process.into_child();
    // SAFETY: kill(2) with a valid signal on our own child, not yet reaped.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    assert!(child.wait().unwrap().success(), "the graph stops cleanly");
}
