//! The demo, in its short form, end to end: the real graph of `launch/demo.toml` runs as
//! processes; every output must exist and be well formed. And the same with one node
//! killed mid-run: the supervisor restarts it and the demo still completes.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use opencv::prelude::*;
use opencv::videoio;

mod support;

const EXE: &str = env!("CARGO_BIN_EXE_gesticulate");

fn check_outputs(out: &Path) {
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("latency.json")).unwrap()).unwrap();
    let frames = summary["video_frames"].as_u64().unwrap();
    assert!(frames > 15, "a few seconds of video: {frames} frames");

    // The video reads back with OpenCV, with the frame count the demo reports.
    let mut cap =
        videoio::VideoCapture::from_file_def(out.join("demo.avi").to_str().unwrap()).unwrap();
    assert!(cap.is_opened().unwrap());
    let mut n = 0;
    let mut frame = Mat::default();
    while cap.read(&mut frame).unwrap() {
        assert_eq!((frame.cols(), frame.rows()), (1280, 536));
        n += 1;
    }
    assert_eq!(n, frames, "frames in demo.avi");

    // The robot's trajectory as pose CSV, inside Pepper's limits.
    let poses = gesticulate_runtime::csv::read_pose_csv(out.join("robot.csv")).unwrap();
    assert!(poses.len() > 50, "{} poses", poses.len());
    for p in &poses {
        for j in gesticulate_runtime::PepperJoint::ALL {
            let v = p.joints[j.index()];
            let l = j.limit();
            assert!(v.is_finite() && v >= l.lower && v <= l.upper, "{j:?} = {v}");
        }
    }
    assert_eq!(poses.len() as u64, summary["commands"].as_u64().unwrap());

    // One utterance, with its units.
    let utterances = summary["utterances"].as_array().unwrap();
    assert_eq!(utterances.len(), 1);
    assert!(utterances[0]["units"].as_u64().unwrap() >= 1);
    assert!(summary["end_to_end_imitation"]["p50_ns"].as_u64().unwrap() > 0);

    // The sim's own record, enough to measure the gestures against the speech from the
    // outputs alone: its pose every cycle and when the sentence was said, on one clock.
    let sim = out.join("sim");
    let rows = gesticulate_runtime::csv::read_pose_csv(sim.join("sim_pose.csv")).unwrap();
    let speech_csv = std::fs::read_to_string(sim.join("sim_speech.csv")).unwrap();
    let mut lines = speech_csv.lines();
    assert_eq!(
        lines.next(),
        Some(gesticulate_naoqi_sink::sim::SPEECH_CSV_HEADER)
    );
    let said: Vec<_> = lines
        .map(|l| gesticulate_naoqi_sink::sim::SpeechRow::parse(l).unwrap_or_else(|| panic!("{l}")))
        .collect();
    assert_eq!(said.len(), 1, "{speech_csv}");
    assert!(said[0].text.starts_with("Hello!"), "{speech_csv}");
    let (first, last) = (rows.first().unwrap().t, rows.last().unwrap().t);
    assert!(
        first <= said[0].start && said[0].end <= last,
        "the sentence {:.2}..{:.2} s within the poses' {first:.2}..{last:.2} s",
        said[0].start,
        said[0].end
    );
    // The sim's cycle: a row every 20 ms.
    let mut steps: Vec<f64> = rows.windows(2).map(|w| w[1].t - w[0].t).collect();
    steps.sort_by(f64::total_cmp);
    let median = steps[steps.len() / 2];
    assert!((median - 0.02).abs() < 0.002, "median step {median} s");

    // The MCAP recording holds the services' channels.
    let messages = gesticulate_runtime::mcap_io::read_messages(&out.join("demo.mcap")).unwrap();
    let channels: std::collections::BTreeSet<String> =
        messages.iter().map(|m| m.channel.clone()).collect();
    for ch in [
        "gesticulate/skeleton",
        "gesticulate/pose",
        "gesticulate/robot",
        "gesticulate/hands",
    ] {
        assert!(channels.contains(ch), "channel {ch} in {channels:?}");
    }
}

#[test]
fn short_demo_writes_every_output() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo-out");
    let (prefix, _graph) = support::graph("gtdemo");
    let status = Command::new(EXE)
        .env("GESTICULATE_STATE_DIR", support::state_dir())
        .args(["demo", "--short", "--output"])
        .arg(&out)
        .env("GESTICULATE_PREFIX", &prefix)
        .status()
        .unwrap();
    assert!(status.success());
    check_outputs(&out);
    let left = support::leftovers(&prefix);
    assert!(left.is_empty(), "the demo left {left:?}");
}

/// The newest pid the supervisor reported for `node`, from its "started NODE (pid N)" lines.
fn newest_pid(log: &[String], node: &str) -> Option<i32> {
    let marker = format!("started {node} (pid ");
    log.iter().rev().find_map(|line| {
        let rest = &line[line.find(&marker)? + marker.len()..];
        rest.split(')').next()?.parse().ok()
    })
}

#[test]
fn demo_completes_when_a_node_is_killed_mid_run() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo-out");
    let (prefix, _graph) = support::graph("gtkill");
    let mut child = Command::new(EXE)
        .env("GESTICULATE_STATE_DIR", support::state_dir())
        .args(["demo", "--short", "--imitate", "5", "--output"])
        .arg(&out)
        .env("GESTICULATE_PREFIX", &prefix)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // A reader thread drains the log, so the demo never blocks on a full pipe while this
    // thread waits; every line is kept for the failure messages.
    let (lines_tx, lines) = crossbeam_channel::unbounded();
    let stderr = BufReader::new(child.stderr.take().unwrap());
    std::thread::spawn(move || {
        for line in stderr.lines().map_while(Result::ok) {
            eprintln!("{line}");
            if lines_tx.send(line).is_err() {
                break;
            }
        }
    });
    let mut log: Vec<String> = Vec::new();
    let mut kill_at: Option<Instant> = None;
    let mut kill_errors = Vec::new();
    let mut killed = None;
    let started = Instant::now();
    loop {
        match lines.recv_timeout(Duration::from_millis(50)) {
            Ok(line) => log.push(line),
            Err(crossbeam_channel::RecvTimeoutError::Timeout) => {}
            Err(crossbeam_channel::RecvTimeoutError::Disconnected) => break,
        }
        // Kill the retargeter a second into imitation, when the robot follows the person.
        if kill_at.is_none() && log.last().is_some_and(|l| l.contains("the robot imitates")) {
            kill_at = Some(Instant::now() + Duration::from_secs(1));
        }
        if killed.is_none() && kill_at.is_some_and(|t| Instant::now() >= t) {
            // The newest pid: if that process is gone already, wait for its replacement.
            let pid = newest_pid(&log, "retarget").expect("the retargeter was started");
            // SAFETY: kill(2) with a valid signal on a pid read from the supervisor's log.
            if unsafe { libc::kill(pid, libc::SIGKILL) } == 0 {
                killed = Some(pid);
            } else {
                kill_errors.push(format!("pid {pid}: {}", std::io::Error::last_os_error()));
                kill_at = Some(Instant::now() + Duration::from_millis(200));
                assert!(
                    kill_errors.len() < 25,
                    "cannot kill the retargeter: {kill_errors:?}\n{}",
                    log.join("\n")
                );
            }
        }
        assert!(
            started.elapsed() < Duration::from_secs(300),
            "demo took too long:\n{}",
            log.join("\n")
        );
    }
    let status = child.wait().unwrap();
    let log = log.join("\n");
    let pid = killed.unwrap_or_else(|| panic!("the retargeter was never killed:\n{log}"));
    assert!(
        status.success(),
        "the demo completes despite the killed node:\n{log}"
    );
    assert!(
        log.contains(&format!(
            "retarget exited: killed by signal {}",
            libc::SIGKILL
        )),
        "the supervisor saw retarget (pid {pid}) die:\n{log}"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("latency.json")).unwrap()).unwrap();
    assert!(summary["node_restarts"].as_u64().unwrap() >= 1);
    check_outputs(&out);
    // The killed node's shared memory too.
    let left = support::leftovers(&prefix);
    assert!(left.is_empty(), "the demo left {left:?}");
}
