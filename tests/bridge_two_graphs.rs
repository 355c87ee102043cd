//! Two graphs on this machine (two `GESTICULATE_PREFIX`es, as two hosts would be), joined
//! by two bridges over `tcp/127.0.0.1:PORT`, each graph under its own supervisor:
//! skeletons from graph A are retargeted in graph B and the poses come back to A; A's
//! generator serves B's sink; `say --wait` in A returns once B's sink has finished; a
//! sample's capture time in B is A's within a millisecond. The bridge of B starts first
//! and waits for A's; A's bridge is killed with SIGKILL, restarted by its supervisor, and
//! the flow resumes without anything stale. Bad input gets one-line errors.

mod support;

use std::collections::HashMap;
use std::path::Path;
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use gesticulate_runtime::bus::Bus;
use gesticulate_runtime::clock::monotonic_ns;
use gesticulate_runtime::msg::Skeleton;
use gesticulate_runtime::services::{self, Delivery};
use gesticulate_runtime::UtteranceEnd;
use support::{free_port, gesticulate, lines_of, wait_for_line, StopOnDrop, PATIENCE};

/// `gesticulate run FILE` on the graph of `prefix`, its log lines on a channel (and on
/// the test's stderr).
fn run_graph(prefix: &str, file: &Path) -> (StopOnDrop, crossbeam_channel::Receiver<String>) {
    let mut child: Child = gesticulate(prefix, &["run", file.to_str().unwrap()])
        // The supervisor's pids and restarts are info lines.
        .env("RUST_LOG", "info")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let raw = lines_of(child.stderr.take().unwrap());
    let (tx, lines) = crossbeam_channel::unbounded();
    let tag = prefix.to_string();
    std::thread::spawn(move || {
        for line in raw {
            eprintln!("[{tag}] {line}");
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    (StopOnDrop::new(child), lines)
}

/// A skeleton's joints as bits: the same sample on both sides of the link.
fn fingerprint(s: &Skeleton) -> Vec<u32> {
    s.position
        .iter()
        .flatten()
        .chain(&s.confidence)
        .map(|v| v.to_bits())
        .collect()
}

#[test]
fn two_graphs_share_skeletons_poses_units_and_speech_through_two_bridges() {
    let (a, _ga) = support::graph("brga");
    let (b, _gb) = support::graph("brgb");
    let dir = tempfile::tempdir().unwrap();
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let model = gesticulate_generator::default_model_path();
    let graph_a = dir.path().join("a.toml");
    std::fs::write(
        &graph_a,
        format!(
            r#"
[[node]]
name = "skeleton"
role = "skeleton"
args = ["--source", "synthetic", "--rate", "30"]
restart = "always"

[[node]]
name = "generate"
role = "generate"
args = ["--model", "{model}"]
restart = "always"

[[node]]
name = "bridge"
role = "bridge"
args = ["--listen", "{endpoint}", "--export", "skeleton", "--export", "units",
        "--import", "pose", "--import", "speech", "--import", "robot"]
restart = "always"
max_restarts = 10
"#,
            model = model.display()
        ),
    )
    .unwrap();
    let graph_b = dir.path().join("b.toml");
    std::fs::write(
        &graph_b,
        format!(
            r#"
[[node]]
name = "bridge"
role = "bridge"
args = ["--connect", "{endpoint}", "--import", "skeleton", "--import", "units",
        "--export", "pose", "--export", "speech", "--export", "robot"]
restart = "always"

[[node]]
name = "retarget"
role = "retarget"
restart = "always"

[[node]]
name = "sink"
role = "sink"
args = ["--robot", "sim:{sim}"]
restart = "always"
"#,
            sim = dir.path().join("sim").display()
        ),
    )
    .unwrap();

    // B's bridge first: it has nobody to connect to, says so, and keeps trying.
    let (mut run_b, b_log) = run_graph(&b, &graph_b);
    wait_for_line(
        &b_log,
        &format!("no bridge answers at {endpoint} yet; retrying"),
        PATIENCE,
    );
    let (mut run_a, a_log) = run_graph(&a, &graph_a);
    let bridge_a = support::pid_in(&wait_for_line(&a_log, "started bridge (pid", PATIENCE));

    let bus_a = Bus::on_graph(&a, "bridge_test_a").unwrap();
    let bus_b = Bus::on_graph(&b, "bridge_test_b").unwrap();
    let skeletons_a = bus_a
        .subscriber(&services::SKELETON, Delivery::Lossless)
        .unwrap();
    let poses_a = bus_a
        .subscriber(&services::POSE, Delivery::Lossless)
        .unwrap();
    let skeletons_b = bus_b
        .subscriber(&services::SKELETON, Delivery::Lossless)
        .unwrap();

    // Skeletons of A retargeted in B: poses arrive back in A.
    let first_pose = poses_a
        .next_timeout(PATIENCE)
        .unwrap()
        .expect("poses from graph B arrive in graph A");
    assert!(first_pose.joints.iter().all(|j| j.is_finite()));

    // The same sample's capture time on both sides, within a millisecond; the poses'
    // capture times (re-based twice, there and back) are A's skeletons'.
    while skeletons_a.next().unwrap().is_some() {}
    while skeletons_b.next().unwrap().is_some() {}
    while poses_a.next().unwrap().is_some() {}
    let (mut seen_a, mut seen_b) = (Vec::new(), Vec::new());
    let end = Instant::now() + Duration::from_secs(2);
    while Instant::now() < end {
        while let Some(s) = skeletons_a.next().unwrap() {
            seen_a.push(s);
        }
        while let Some(s) = skeletons_b.next().unwrap() {
            seen_b.push(s);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    // Only samples whose joints no other sample of A shares identify one capture.
    let mut by_joints: HashMap<Vec<u32>, Option<u64>> = HashMap::new();
    for s in seen_a.iter().filter(|s| s.tracked == 1) {
        by_joints
            .entry(fingerprint(s))
            .and_modify(|c| *c = None)
            .or_insert(Some(s.header.capture_ns));
    }
    let pairs: Vec<(u64, u64)> = seen_b
        .iter()
        .filter_map(|s| Some(((*by_joints.get(&fingerprint(s))?)?, s.header.capture_ns)))
        .collect();
    assert!(
        pairs.len() >= 20,
        "{} of {} skeletons of B matched in A",
        pairs.len(),
        seen_b.len()
    );
    for (in_a, in_b) in &pairs {
        let diff = in_a.abs_diff(*in_b);
        assert!(diff < 1_000_000, "capture times {in_a} in A, {in_b} in B");
    }
    let captures_a: Vec<u64> = seen_a.iter().map(|s| s.header.capture_ns).collect();
    let mut poses = 0;
    let (earliest, latest) = (
        *captures_a.iter().min().unwrap(),
        *captures_a.iter().max().unwrap(),
    );
    while let Some(p) = poses_a.next().unwrap() {
        // A pose of a skeleton captured before the window began has no partner here.
        if !(earliest..=latest).contains(&p.header.capture_ns) {
            continue;
        }
        let nearest = captures_a
            .iter()
            .map(|c| c.abs_diff(p.header.capture_ns))
            .min()
            .unwrap();
        // Two crossings (A to B, then back), each re-based within the 1 ms bound above.
        assert!(
            nearest < 2_000_000,
            "a pose's capture time is {nearest} ns from A's"
        );
        poses += 1;
    }
    assert!(poses > 10, "{poses} poses came back");

    // Units of A's generator, asked in B: the units the model gives for that seed.
    let client = bus_b.units_client().unwrap();
    let mut units = Vec::new();
    client
        .request(12, 7, Duration::from_secs(10), &mut units)
        .expect("units from graph A's generator");
    let mut local = gesticulate_generator::Generator::load(&model).unwrap();
    assert_eq!(units, local.generate(12, 7).unwrap());

    // `say --wait` in A: the sink of B speaks, the robot's Done event comes back.
    let said = gesticulate(
        &a,
        &["say", "--duration", "1.5", "--wait", "hello over there"],
    )
    .output()
    .unwrap();
    assert!(
        said.status.success(),
        "say --wait: {}",
        String::from_utf8_lossy(&said.stderr)
    );

    // SIGKILL of A's bridge: its supervisor restarts it, B's reconnects, poses flow
    // again, and nothing from before the kill is delivered late.
    let killed_at = monotonic_ns();
    // SAFETY: kill(2) with a valid signal on a pid our own child supervisor started.
    assert_eq!(unsafe { libc::kill(bridge_a, libc::SIGKILL) }, 0);
    let restarted = wait_for_line(&a_log, "restarted bridge", PATIENCE);
    let restarted_at = Instant::now();
    assert!(
        !restarted.contains(&format!("pid {bridge_a})")),
        "{restarted}"
    );
    let resumed = loop {
        if let Some(p) = poses_a.next_timeout(Duration::from_millis(100)).unwrap() {
            if p.header.capture_ns > killed_at {
                break restarted_at.elapsed();
            }
            // Poses from before the kill are only those the old bridge published.
            assert!(
                p.header.publish_ns < killed_at,
                "a pose captured before the kill was published after it"
            );
        }
        assert!(
            restarted_at.elapsed() < Duration::from_secs(10),
            "no pose in A after the bridge restarted"
        );
    };
    eprintln!("flow resumed {resumed:?} after the restart");
    assert!(
        resumed < Duration::from_secs(2),
        "flow resumed {resumed:?} after the restart"
    );
    // Everything that arrives now is fresh.
    let end = Instant::now() + Duration::from_secs(1);
    while Instant::now() < end {
        if let Some(p) = poses_a.next_timeout(Duration::from_millis(50)).unwrap() {
            assert!(
                p.header.capture_ns > killed_at,
                "a stale pose after the restart"
            );
            let age = monotonic_ns().saturating_sub(p.header.capture_ns);
            assert!(age < 500_000_000, "a pose {age} ns old");
        }
    }
    assert!(
        run_a.child().try_wait().unwrap().is_none(),
        "graph A stopped"
    );
    assert!(
        run_b.child().try_wait().unwrap().is_none(),
        "graph B stopped"
    );
}

/// `gesticulate stop` in graph A reaches the sink of graph B, which speaks and gestures,
/// through the bridges that carry B's robot events to A: the utterance ends stopped and
/// the robot rests. The stop does not come back into A, and the release crosses too.
#[test]
fn a_stop_in_one_graph_brings_the_other_graphs_speaking_sink_to_rest() {
    let (a, _ga) = support::graph("brgsa");
    let (b, _gb) = support::graph("brgsb");
    let dir = tempfile::tempdir().unwrap();
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let model = gesticulate_generator::default_model_path();
    let graph_a = dir.path().join("a.toml");
    std::fs::write(
        &graph_a,
        format!(
            r#"
[[node]]
name = "bridge"
role = "bridge"
args = ["--listen", "{endpoint}", "--import", "robot"]
restart = "always"
"#
        ),
    )
    .unwrap();
    let graph_b = dir.path().join("b.toml");
    std::fs::write(
        &graph_b,
        format!(
            r#"
[[node]]
name = "bridge"
role = "bridge"
args = ["--connect", "{endpoint}", "--export", "robot"]
restart = "always"

[[node]]
name = "generate"
role = "generate"
args = ["--model", "{model}"]
restart = "always"

[[node]]
name = "sink"
role = "sink"
args = ["--robot", "sim:{sim}", "--no-video", "--no-imitate"]
restart = "always"
"#,
            model = model.display(),
            sim = dir.path().join("sim").display()
        ),
    )
    .unwrap();
    let (_run_a, a_log) = run_graph(&a, &graph_a);
    let (_run_b, b_log) = run_graph(&b, &graph_b);
    wait_for_line(&a_log, "handshake with graph", PATIENCE);
    wait_for_line(&b_log, "handshake with graph", PATIENCE);

    let bus_b = Bus::on_graph(&b, "stop_test_b").unwrap();
    let events_b = bus_b
        .subscriber(&services::ROBOT, Delivery::Lossless)
        .unwrap();
    let mut units = Vec::new();
    bus_b
        .units_client()
        .unwrap()
        .request(1, 0, PATIENCE, &mut units)
        .expect("graph B's generator serves units");
    let say = StopOnDrop::new(
        gesticulate(
            &b,
            &[
                "say",
                "--duration",
                "20",
                "--wait",
                "--timeout",
                "60",
                "Over there.",
            ],
        )
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap(),
    );
    let id = support::wait_for_gestures(&events_b, 8);

    let stopped = gesticulate(&a, &["stop"]).output().unwrap();
    assert!(stopped.status.success(), "{stopped:?}");
    let done = support::wait_for_done(&events_b, id);
    assert_eq!(
        UtteranceEnd::from_u8(done.status),
        Some(UtteranceEnd::Stopped)
    );
    assert!(
        support::wait_for_rest(&events_b).len() > 1,
        "a move to rest"
    );
    wait_for_line(&b_log, "Stop from graph", PATIENCE);
    let said = say.into_child().wait_with_output().unwrap();
    assert!(
        !said.status.success(),
        "say --wait in B returned as if finished"
    );

    gesticulate(&a, &["stop", "--release"]).output().unwrap();
    wait_for_line(&b_log, "Release from graph", PATIENCE);
    let again = gesticulate(&b, &["say", "--duration", "1", "--wait", "again"])
        .output()
        .unwrap();
    assert!(
        again.status.success(),
        "say after the release: {}",
        String::from_utf8_lossy(&again.stderr)
    );
    // A's stop and release never came back into A.
    let echoed: Vec<String> = a_log
        .try_iter()
        .filter(|l| l.contains("from graph") && l.contains("of this graph told"))
        .collect();
    assert!(echoed.is_empty(), "{echoed:?}");
}

#[test]
fn bad_input_gets_one_line_errors() {
    let (prefix, _g) = support::graph("brgbad");
    support::assert_one_line_error(
        &prefix,
        &["bridge", "--export", "psoe"],
        &["unknown service `psoe`", "gesticulate/pose"],
    );
    let listen = format!("tcp/0.0.0.0:{}", free_port());
    support::assert_one_line_error(
        &prefix,
        &["bridge", "--export", "pose", "--listen", &listen],
        &[&listen, "not loopback", "TLS", "login", "--insecure"],
    );
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("zenoh.json5");
    std::fs::write(&config, "{ transport: { unicast: [ oops\n").unwrap();
    support::assert_one_line_error(
        &prefix,
        &[
            "bridge",
            "--export",
            "pose",
            "--zenoh-config",
            config.to_str().unwrap(),
        ],
        &["zenoh.json5", "not a Zenoh config"],
    );
}

#[test]
fn a_connect_to_nothing_retries_and_says_so() {
    let (prefix, _g) = support::graph("brgnone");
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let mut bridge = StopOnDrop::new(
        gesticulate(
            &prefix,
            &["bridge", "--import", "pose", "--connect", &endpoint],
        )
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap(),
    );
    let lines = lines_of(bridge.child().stderr.take().unwrap());
    wait_for_line(
        &lines,
        &format!("no bridge answers at {endpoint} yet; retrying"),
        PATIENCE,
    );
    assert!(
        bridge.child().try_wait().unwrap().is_none(),
        "it keeps trying"
    );
    // SIGTERM stops it cleanly.
    // SAFETY: kill(2) with a valid signal on our own child's pid.
    unsafe { libc::kill(bridge.child().id() as i32, libc::SIGTERM) };
    assert!(bridge.wait().success());
}

/// Camera frames cross as JPEG when asked (`--camera-jpeg`), at the size they were sent,
/// close to their pixels, with the capture time re-based.
#[test]
fn camera_frames_cross_as_jpeg() {
    use gesticulate_runtime::msg::{CameraHeader, PixelFormat};
    let (a, _ga) = support::graph("brgcama");
    let (b, _gb) = support::graph("brgcamb");
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let bus_a = Bus::on_graph(&a, "camera_test_a").unwrap();
    let bus_b = Bus::on_graph(&b, "camera_test_b").unwrap();
    let mut frames_a = bus_a.frame_publisher(160 * 120 * 3).unwrap();
    let frames_b = bus_b.frame_subscriber().unwrap();
    let _export = support::spawn(
        &a,
        &[
            "bridge",
            "--listen",
            &endpoint,
            "--export",
            "camera",
            "--camera-jpeg",
            "90",
        ],
    );
    let _import = support::spawn(
        &b,
        &["bridge", "--connect", &endpoint, "--import", "camera"],
    );
    let header = CameraHeader {
        width: 160,
        height: 120,
        stride: 160 * 3,
        pixel_format: PixelFormat::Bgr8 as u32,
        ..Default::default()
    };
    let end = Instant::now() + PATIENCE;
    let (sent, frame) = loop {
        assert!(Instant::now() < end, "no camera frame crossed");
        let mut h = header;
        h.header.capture_ns = monotonic_ns();
        frames_a
            .publish(h, |w| {
                // A grey gradient: JPEG keeps it within a few levels.
                for i in 0..160 * 120 {
                    let v = (i % 160) as u8;
                    w.put(&[v, v, v])?;
                }
                Ok(())
            })
            .unwrap();
        if let Some(f) = frames_b.latest_timeout(Duration::from_millis(50)).unwrap() {
            break (h.header.capture_ns, f);
        }
    };
    let got = frame.header();
    assert_eq!((got.width, got.height, got.stride), (160, 120, 480));
    // The newest frame sent may be a later one than `sent`: within the last 50 ms.
    assert!(
        got.header.capture_ns.abs_diff(sent) < 100_000_000,
        "{got:?}"
    );
    let worst = frame
        .data()
        .chunks_exact(3)
        .enumerate()
        .map(|(i, p)| p[1].abs_diff((i % 160) as u8))
        .max()
        .unwrap();
    assert!(worst < 24, "JPEG off by {worst} levels");
}
