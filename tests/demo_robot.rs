//! The whole demo graph driving a robot over the qi protocol: the official libqi
//! (PyPI `qi`, `fake_naoqi.py`) stands in for NAOqi, with a voice slower than the sink's
//! estimate: one that reports the bookmarks the sink puts before the words, whose beats
//! the gestures must follow, and one that never does, to whose end the gestures must be
//! extended.

#[path = "../naoqi_sink/qi/tests/peer/mod.rs"]
mod peer;
mod support;

use std::process::{Command, Stdio};

use gesticulate_naoqi_sink::rhythm::TaggedText;
use gesticulate_runtime::pepper::{PepperJoint, JOINT_NAMES};
use peer::{floats, strings, FakeNaoqi};

const EXE: &str = env!("CARGO_BIN_EXE_gesticulate");
/// The sentence of `demo --short`.
const SHORT_SENTENCE: &str = "Hello! I learned to gesture by watching people.";

/// `gesticulate demo --short ARGS --output OUT` on a graph of its own; its output and log.
fn demo(args: &[&str], out: &std::path::Path, graph: &str) -> (std::process::Output, String) {
    let run = Command::new(EXE)
        .env("GESTICULATE_STATE_DIR", support::state_dir())
        .args(["demo", "--short"])
        .args(args)
        .arg("--output")
        .arg(out)
        .env(
            "GESTICULATE_PREFIX",
            format!("gt{graph}{}_", std::process::id()),
        )
        .stdout(Stdio::null())
        .output()
        .unwrap();
    let log = String::from_utf8_lossy(&run.stderr).into_owned();
    (run, log)
}

#[test]
fn the_demo_drives_a_libqi_robot_and_extends_gestures_to_a_slow_voice() {
    let Some(python) = peer::python() else { return };
    // The short sentence is estimated at about 3.3 s; this voice takes 6, and never says
    // where it is.
    let fake = FakeNaoqi::start_with(
        &python,
        "tcp://127.0.0.1:0",
        &["--say-seconds", "6", "--no-bookmarks"],
    );
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo-out");
    let (run, log) = demo(&["--robot", &fake.url], &out, "robot");
    assert!(run.status.success(), "the demo completes:\n{log}");
    assert!(
        log.contains("extending the gestures"),
        "the gestures were extended:\n{log}"
    );
    assert_eq!(
        log.matches("sent no bookmark").count(),
        1,
        "a voice without bookmarks is logged once:\n{log}"
    );

    // The robot was prepared, imitated the person, spoke and gestured, and was restored.
    let said = fake.calls_of("ALTextToSpeech", "say");
    assert_eq!(said.len(), 1);
    // With a bookmark before each word (this voice ignores them), the words as written.
    let text = said[0]["args"][0].as_str().unwrap();
    assert!(text.starts_with("\\mrk=1\\Hello!"), "{text}");
    let words = |t: &str| TaggedText::parse(t).unwrap().plain();
    assert_eq!(words(text), words(SHORT_SENTENCE));
    assert!(
        fake.calls_of("ALMotion", "setAngles").len() > 10,
        "imitation streamed"
    );
    let interpolations = fake.calls_of("ALMotion", "angleInterpolation");
    assert!(
        interpolations.len() >= 2,
        "the utterance and at least one extension: {}",
        interpolations.len()
    );
    let names: Vec<String> = JOINT_NAMES.iter().map(|s| s.to_string()).collect();
    for call in &interpolations {
        let args = &call["args"];
        assert_eq!(strings(&args[0]), names);
        assert_eq!(args[3], true, "absolute angles");
        for (joint, angles) in PepperJoint::ALL.iter().zip(args[1].as_array().unwrap()) {
            let l = joint.limit();
            for a in floats(angles) {
                assert!(
                    a >= l.lower as f64 - 1e-6 && a <= l.upper as f64 + 1e-6,
                    "{joint:?} = {a}"
                );
            }
        }
        for times in args[2].as_array().unwrap() {
            let t = floats(times);
            assert!(
                t[0] > 0.0 && t.windows(2).all(|w| w[1] > w[0]),
                "times increase"
            );
        }
    }
    for call in fake.calls_of("ALMotion", "setAngles") {
        let args = &call["args"];
        for (joint, a) in PepperJoint::ALL.iter().zip(floats(&args[1])) {
            let l = joint.limit();
            assert!(
                a >= l.lower as f64 - 1e-6 && a <= l.upper as f64 + 1e-6,
                "{joint:?} = {a}"
            );
        }
    }
    let life = fake.calls_of("ALAutonomousLife", "setState");
    assert_eq!(life.first().unwrap()["args"][0], "disabled");
    assert_eq!(
        life.last().unwrap()["args"][0],
        "solitary",
        "restored on exit"
    );
    let speaking = fake.calls_of("ALSpeakingMovement", "setEnabled");
    assert_eq!(
        speaking.last().unwrap()["args"][0],
        true,
        "restored on exit"
    );

    // The demo's own outputs are there as with the simulated robot.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("latency.json")).unwrap()).unwrap();
    assert_eq!(summary["utterances"].as_array().unwrap().len(), 1);
    assert!(out.join("demo.avi").exists() && out.join("robot.csv").exists());
}

#[test]
fn a_dry_run_demo_reads_the_robot_but_never_moves_it_or_speaks() {
    let Some(python) = peer::python() else { return };
    let fake = FakeNaoqi::start(&python, "tcp://127.0.0.1:0");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo-out");
    let (run, log) = demo(&["--dry-run", "--robot", &fake.url], &out, "dry");
    assert!(run.status.success(), "the dry run completes:\n{log}");
    assert!(
        !fake.calls_of("ALMotion", "getAngles").is_empty(),
        "the pose was read"
    );
    for (service, method) in [
        ("ALMotion", "angleInterpolation"),
        ("ALMotion", "setAngles"),
        ("ALMotion", "wakeUp"),
        ("ALMotion", "setStiffnesses"),
        ("ALTextToSpeech", "say"),
    ] {
        assert!(
            fake.calls_of(service, method).is_empty(),
            "a dry run never calls {service}.{method}"
        );
    }
}
