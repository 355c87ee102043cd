//! `gesticulate stop` on a robot speaking through NAOqi: the sink, driving
//! `qi/tests/peer/fake_naoqi.py` (the official libqi serving stand-in ALMotion and
//! ALTextToSpeech, recording every call), holds the robot (ALMotion
//! `killTasksUsingResources`, then ALTextToSpeech `stopAll`) and then sends a move to rest,
//! in that order, and ends the utterance with a done event that says stopped.

#[path = "../qi/tests/peer/mod.rs"]
mod peer;

use std::time::Duration;

use gesticulate_naoqi_sink::config::SinkConfig;
use gesticulate_naoqi_sink::naoqi::{NaoqiOptions, NaoqiRobot};
use gesticulate_naoqi_sink::node::Sink;
use gesticulate_naoqi_sink::robot::Robot;
use gesticulate_qi::CertificateCheck;
use gesticulate_runtime::clock::monotonic_ns;
use gesticulate_runtime::pepper::{PepperJoint, REST_POSE};
use gesticulate_runtime::{
    RobotCommand, RobotEventKind, SpeechRequest, Unit, UtteranceEnd, UNIT_POSES,
};
use peer::{floats, FakeNaoqi};

/// Units with the right arm raised forward: a gesture well away from rest.
fn raised_units(count: u32, _seed: u64) -> anyhow::Result<Vec<Unit>> {
    let mut pose = REST_POSE;
    pose[PepperJoint::RShoulderPitch.index()] = 0.6;
    pose[PepperJoint::RElbowRoll.index()] = 1.0;
    Ok((0..count)
        .map(|_| Unit {
            poses: [pose; UNIT_POSES],
        })
        .collect())
}

fn call_name(call: &serde_json::Value) -> String {
    format!(
        "{}.{}",
        call["service"].as_str().unwrap(),
        call["method"].as_str().unwrap()
    )
}

#[test]
fn a_stop_holds_the_robot_then_sends_it_to_rest() {
    let Some(python) = peer::python() else { return };
    let fake = FakeNaoqi::start(&python, "tcp://127.0.0.1:0");
    let mut robot = NaoqiRobot::connect(NaoqiOptions {
        url: fake.url.clone(),
        password: None,
        dry_run: false,
        certificate: CertificateCheck::AcceptAny,
    })
    .unwrap();
    robot.prepare().unwrap();
    let config = SinkConfig {
        seed: Some(1),
        ..Default::default()
    };
    let mut sink = Sink::new(config, Box::new(robot), monotonic_ns());
    let request = SpeechRequest::new("A sentence the stop cuts short.", Some(6.0), None).unwrap();
    assert_eq!(sink.accept(&request, monotonic_ns()).accepted, 1);
    let mut out: Vec<RobotCommand> = Vec::new();
    let mut units = raised_units;
    sink.tick(monotonic_ns(), &mut units, &mut out);
    // `say` and the gesture's angleInterpolation both block on the stand-in until stopped.
    fake.wait_calls("ALTextToSpeech", "say", 1);
    fake.wait_calls("ALMotion", "angleInterpolation", 1);
    // A second of the gesture, at the sink's 20 ms cycle: the arm is on its way.
    for _ in 0..50 {
        std::thread::sleep(Duration::from_millis(20));
        sink.tick(monotonic_ns(), &mut units, &mut out);
    }

    sink.stop(monotonic_ns(), &mut out);
    assert!(sink.stopped());
    let done: Vec<&RobotCommand> = out
        .iter()
        .filter(|m| m.kind == RobotEventKind::UtteranceDone as u8)
        .collect();
    assert_eq!(done.len(), 1);
    assert_eq!(
        UtteranceEnd::from_u8(done[0].status),
        Some(UtteranceEnd::Stopped)
    );
    let rest = fake
        .wait_calls("ALMotion", "angleInterpolation", 2)
        .remove(1);

    // The order the robot was told: the utterance, then hold (motion, then speech),
    // then the move to rest.
    let order: Vec<String> = fake.calls().iter().map(call_name).collect();
    let say = order
        .iter()
        .position(|c| c == "ALTextToSpeech.say")
        .unwrap();
    let after = |name: &str, from: usize| {
        from + order[from..]
            .iter()
            .position(|c| c == name)
            .unwrap_or_else(|| panic!("no {name} after call {from}: {order:?}"))
    };
    let kill = after("ALMotion.killTasksUsingResources", say);
    let silence = after("ALTextToSpeech.stopAll", kill);
    let to_rest = after("ALMotion.angleInterpolation", silence);
    assert!(
        say < kill && kill < silence && silence < to_rest,
        "{order:?}"
    );
    // The gesture's call returns once killed (the stand-in notes it then).
    peer::wait_for(Duration::from_secs(10), "the gesture to be killed", || {
        (fake.calls_of("ALMotion", "angleInterpolation")[0]["stopped"] == true).then_some(())
    });

    // The move to rest ends at rest, from where the robot held.
    let angle_lists = rest["args"][1].as_array().unwrap();
    for (joint, angles) in angle_lists.iter().enumerate() {
        let last = *floats(angles).last().unwrap();
        assert!(
            (last - f64::from(REST_POSE[joint])).abs() < 1e-4,
            "joint {joint} ends at {last}"
        );
    }
    let held_shoulder = floats(&angle_lists[PepperJoint::RShoulderPitch.index()])[0];
    assert!(
        held_shoulder < f64::from(REST_POSE[PepperJoint::RShoulderPitch.index()]) - 1e-3,
        "it starts from the gesture, not from rest: {held_shoulder}"
    );
    // Nothing moves the robot while stopped.
    assert_eq!(sink.accept(&request, monotonic_ns()).accepted, 0);
}
