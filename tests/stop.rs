//! `gesticulate stop` on a graph of real processes: the generator, a sink on the sim and
//! `say --wait`. A stop while the robot speaks and gestures ends the utterance (its done
//! event says stopped, and `say --wait` says so), brings the sim to rest through a move
//! of the sink's, and keeps it there: speech is refused until `gesticulate stop
//! --release`, after which `say` works again. A stop with no sink is fine; with no
//! graph at all, a one-line error.

mod support;

use std::process::Stdio;

use gesticulate_runtime::bus::Bus;
use gesticulate_runtime::services::{self, Delivery};
use gesticulate_runtime::UtteranceEnd;
use support::{gesticulate, StopOnDrop, PATIENCE};

#[test]
fn stop_brings_a_speaking_sink_to_rest_until_released() {
    let (prefix, _g) = support::graph("stopsim");
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("sim");
    let bus = Bus::on_graph(&prefix, "stop_test").unwrap();
    let events = bus
        .subscriber(&services::ROBOT, Delivery::Lossless)
        .unwrap();
    let model = gesticulate_generator::default_model_path();
    let _generate = support::spawn(&prefix, &["generate", "--model", model.to_str().unwrap()]);
    let mut sink = support::spawn(
        &prefix,
        &[
            "sink",
            "--robot",
            &format!("sim:{}", sim.display()),
            "--no-video",
            "--no-imitate",
        ],
    );
    // The generator answers before anything is said: the utterance gestures.
    let mut units = Vec::new();
    bus.units_client()
        .unwrap()
        .request(1, 0, PATIENCE, &mut units)
        .expect("the generator serves units");

    let say = StopOnDrop::new(
        gesticulate(
            &prefix,
            &[
                "say",
                "--duration",
                "20",
                "--wait",
                "--timeout",
                "60",
                "A long sentence that the stop cuts short.",
            ],
        )
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap(),
    );
    let id = support::wait_for_gestures(&events, 8);

    let stopped = gesticulate(&prefix, &["stop"]).output().unwrap();
    let stdout = String::from_utf8_lossy(&stopped.stdout);
    assert!(stopped.status.success(), "{stopped:?}");
    assert!(stdout.contains("stop sent to 1 "), "{stdout}");
    let done = support::wait_for_done(&events, id);
    assert_eq!(
        UtteranceEnd::from_u8(done.status),
        Some(UtteranceEnd::Stopped)
    );
    let to_rest = support::wait_for_rest(&events);
    assert!(to_rest.len() > 1, "a move to rest, not a jump");
    let said = say.into_child().wait_with_output().unwrap();
    let said_err = String::from_utf8_lossy(&said.stderr);
    assert!(!said.status.success(), "say --wait: {said_err}");
    assert!(
        said_err.contains(&format!("utterance {id} was stopped")),
        "{said_err}"
    );

    // Stopped: nothing is said until released.
    support::assert_one_line_error(
        &prefix,
        &["say", "--duration", "1", "while stopped"],
        &["refused", "gesticulate stop --release"],
    );
    let released = gesticulate(&prefix, &["stop", "--release"])
        .output()
        .unwrap();
    assert!(released.status.success(), "{released:?}");
    let again = gesticulate(&prefix, &["say", "--duration", "1", "--wait", "again"])
        .output()
        .unwrap();
    assert!(
        again.status.success(),
        "say after the release: {}",
        String::from_utf8_lossy(&again.stderr)
    );

    // SIGTERM: the sim writes its files; it rested long before the 20 s of gestures.
    // SAFETY: kill(2) with a valid signal on our own child's pid.
    unsafe { libc::kill(sink.child().id() as i32, libc::SIGTERM) };
    assert!(sink.wait().success());
    assert!(
        support::sim_rested_early(&sim, 19.0, 3),
        "sim_pose.csv shows no rest before the planned end"
    );
}

#[test]
fn a_stop_without_a_sink_is_fine_and_without_a_graph_an_error() {
    let (prefix, _g) = support::graph("stopnone");
    support::assert_one_line_error(&prefix, &["stop"], &["no node", &prefix, "no sink"]);
    let _node = Bus::on_graph(&prefix, "stop_test_node").unwrap();
    let out = gesticulate(&prefix, &["stop"]).output().unwrap();
    assert!(out.status.success(), "{out:?}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("nothing was stopped"), "{stdout}");
}
