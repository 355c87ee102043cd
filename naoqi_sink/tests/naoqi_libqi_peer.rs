//! `NaoqiRobot` against the official libqi: `qi/tests/peer/fake_naoqi.py` serves stand-in ALMotion,
//! ALTextToSpeech, ALSpeakingMovement and ALAutonomousLife over the real protocol (PyPI
//! `qi` 3.1.5 in `.venv-qi`, made by `scripts/qi-peer-setup`) and records every call.

#[path = "../qi/tests/peer/mod.rs"]
mod peer;

use std::time::Duration;

use gesticulate_naoqi_sink::naoqi::{NaoqiOptions, NaoqiRobot};
use gesticulate_naoqi_sink::robot::{Robot, RobotError, Trajectory};
use gesticulate_qi::{CertificateCheck, Endpoint, Session};
use gesticulate_runtime::pepper::{PepperJoint, JOINT_NAMES, REST_POSE};
use gesticulate_runtime::PEPPER_JOINTS;
use peer::{floats, strings, wait_for, FakeNaoqi};

fn options(url: &str, dry_run: bool) -> NaoqiOptions {
    NaoqiOptions {
        url: url.to_string(),
        password: None,
        dry_run,
        certificate: CertificateCheck::AcceptAny,
    }
}

/// Three poses around the rest pose, inside every joint's limits.
fn gesture() -> Trajectory {
    let mut raised = REST_POSE;
    raised[PepperJoint::RShoulderPitch.index()] = 0.4;
    raised[PepperJoint::RElbowRoll.index()] = 1.0;
    raised[PepperJoint::HeadYaw.index()] = 0.2;
    Trajectory {
        times: vec![0.4, 0.8, 1.2],
        poses: vec![REST_POSE, raised, REST_POSE],
    }
}

fn within_limits(joint: usize, angle: f64) -> bool {
    let l = PepperJoint::ALL[joint].limit();
    angle >= l.lower as f64 - 1e-6 && angle <= l.upper as f64 + 1e-6
}

#[test]
fn drives_the_libqi_stand_in() {
    let Some(python) = peer::python() else { return };
    let fake = FakeNaoqi::start(&python, "tcp://127.0.0.1:0");
    let mut robot = NaoqiRobot::connect(options(&fake.url, false)).unwrap();
    assert!(robot.name().starts_with("naoqi tcp://127.0.0.1:"));

    robot.prepare().unwrap();
    let pose = robot.current_pose().unwrap();
    assert_eq!(pose[PepperJoint::LShoulderPitch.index()], 1.5);
    assert_eq!(pose[PepperJoint::LHand.index()], 0.6);

    // angleInterpolation and say both block on the robot (the stand-in blocks until
    // told to stop): neither may be waited for.
    let trajectory = gesture();
    robot.start_trajectory(&trajectory).unwrap();
    robot.start_speech("Hello, I am Pepper", 1.5).unwrap();
    fake.wait_calls("ALTextToSpeech", "say", 1);
    assert!(!robot.speech_done().unwrap(), "say has not returned yet");
    robot.tick(0).unwrap();

    // Ending the speech on the robot side shows up as speech_done.
    let session = Session::connect(
        &Endpoint::parse(&fake.url).unwrap(),
        None,
        &CertificateCheck::AcceptAny,
    )
    .unwrap();
    let tts = session.service("ALTextToSpeech").unwrap();
    tts.call("stopAll", Some("()"), &[], Duration::from_secs(5))
        .unwrap();
    wait_for(Duration::from_secs(10), "speech_done", || {
        robot.speech_done().unwrap().then_some(())
    });

    robot.stop_motion().unwrap();
    let streamed = {
        let mut p = REST_POSE;
        p[PepperJoint::LElbowYaw.index()] = -1.0;
        p
    };
    robot.set_pose(&streamed, 0.3).unwrap();
    fake.wait_calls("ALMotion", "setAngles", 1);
    robot.tick(1).unwrap();
    robot.release().unwrap();

    // What the robot was told, in order.
    let calls = fake.calls();
    let order: Vec<String> = calls
        .iter()
        .map(|c| {
            format!(
                "{}.{}",
                c["service"].as_str().unwrap(),
                c["method"].as_str().unwrap()
            )
        })
        .collect();
    let at = |m: &str| {
        order
            .iter()
            .position(|o| o == m)
            .unwrap_or_else(|| panic!("{m} not called: {order:?}"))
    };
    assert!(at("ALAutonomousLife.setState") < at("ALMotion.wakeUp"));
    assert!(at("ALSpeakingMovement.setEnabled") < at("ALMotion.angleInterpolation"));
    assert!(at("ALMotion.setStiffnesses") < at("ALMotion.angleInterpolation"));

    let life = fake.calls_of("ALAutonomousLife", "setState");
    assert_eq!(life[0]["args"][0], "disabled");
    assert_eq!(
        life.last().unwrap()["args"][0],
        "solitary",
        "restored on release"
    );
    let speaking = fake.calls_of("ALSpeakingMovement", "setEnabled");
    assert_eq!(speaking[0]["args"][0], false);
    assert_eq!(
        speaking.last().unwrap()["args"][0],
        true,
        "restored on release"
    );
    let stiff = &fake.calls_of("ALMotion", "setStiffnesses")[0]["args"];
    assert_eq!(strings(&stiff[0]), JOINT_NAMES);
    assert_eq!(stiff[1].as_f64(), Some(1.0));

    let interpolation = fake
        .wait_calls("ALMotion", "angleInterpolation", 1)
        .remove(0);
    assert_eq!(interpolation["timed_out"], false, "stopped by stop_motion");
    let args = &interpolation["args"];
    assert_eq!(strings(&args[0]), JOINT_NAMES);
    let angle_lists = args[1].as_array().unwrap();
    let time_lists = args[2].as_array().unwrap();
    assert_eq!(
        (angle_lists.len(), time_lists.len()),
        (PEPPER_JOINTS, PEPPER_JOINTS)
    );
    for joint in 0..PEPPER_JOINTS {
        let angles = floats(&angle_lists[joint]);
        assert_eq!(angles.len(), trajectory.poses.len());
        for (i, a) in angles.iter().enumerate() {
            assert!(within_limits(joint, *a), "{} = {a}", JOINT_NAMES[joint]);
            assert!((a - trajectory.poses[i][joint] as f64).abs() < 1e-6);
        }
        let times = floats(&time_lists[joint]);
        let expected: Vec<f64> = trajectory.times.iter().map(|&t| t as f64).collect();
        assert!(
            times
                .iter()
                .zip(&expected)
                .all(|(a, b)| (a - b).abs() < 1e-6),
            "{times:?}"
        );
        assert!(times.windows(2).all(|w| w[1] > w[0]));
    }
    assert_eq!(args[3], true, "absolute angles");
    assert_eq!(
        fake.calls_of("ALMotion", "killTasksUsingResources").len(),
        1
    );

    let say = &fake.calls_of("ALTextToSpeech", "say")[0];
    assert_eq!(say["args"][0], "Hello, I am Pepper");
    assert_eq!(say["timed_out"], false);

    let set = &fake.calls_of("ALMotion", "setAngles")[0]["args"];
    assert_eq!(strings(&set[0]), JOINT_NAMES);
    let angles = floats(&set[1]);
    assert!((angles[PepperJoint::LElbowYaw.index()] + 1.0).abs() < 1e-6);
    assert!(angles.iter().enumerate().all(|(j, a)| within_limits(j, *a)));
    assert!((set[2].as_f64().unwrap() - 0.3).abs() < 1e-6);
}

#[test]
fn dry_run_reads_but_never_moves() {
    let Some(python) = peer::python() else { return };
    let fake = FakeNaoqi::start(&python, "tcp://127.0.0.1:0");
    let mut robot = NaoqiRobot::connect(options(&fake.url, true)).unwrap();
    assert!(robot.name().ends_with("(dry run)"));
    robot.prepare().unwrap();
    robot.tick(1_000_000_000).unwrap();
    robot.start_trajectory(&gesture()).unwrap();
    robot.start_speech("not said", 1.0).unwrap();
    assert!(
        !robot.speech_done().unwrap(),
        "counts as speaking while the gesture would run"
    );
    robot.tick(1_000_000_000 + 1_300_000_000).unwrap();
    assert!(robot.speech_done().unwrap());
    robot.set_pose(&REST_POSE, 0.2).unwrap();
    robot.stop_motion().unwrap();
    robot.release().unwrap();
    let methods: Vec<String> = fake
        .calls()
        .iter()
        .map(|c| c["method"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(methods, ["getAngles"], "only the pose was read");
}

#[test]
fn reconnects_after_the_robot_restarts() {
    let Some(python) = peer::python() else { return };
    let mut first = FakeNaoqi::start(&python, "tcp://127.0.0.1:0");
    let url = first.url.clone();
    let mut robot = NaoqiRobot::connect(options(&url, false)).unwrap();
    robot.prepare().unwrap();
    first.kill();
    // The next call sees the loss (or reconnects at once if the reader saw it first).
    let lost = robot.current_pose();
    assert!(
        matches!(
            lost,
            Err(RobotError::ConnectionLost(_)) | Err(RobotError::Connect { .. })
        ),
        "{lost:?}"
    );
    let second = FakeNaoqi::start(&python, &url);
    let pose = wait_for(Duration::from_secs(10), "reconnect", || {
        robot.current_pose().ok()
    });
    assert_eq!(pose[PepperJoint::RShoulderPitch.index()], 1.5);
    // Preparation was redone on the new connection, restore values kept from the first.
    assert_eq!(
        second.calls_of("ALAutonomousLife", "setState")[0]["args"][0],
        "disabled"
    );
    assert_eq!(
        second.calls_of("ALSpeakingMovement", "setEnabled")[0]["args"][0],
        false
    );
    robot.release().unwrap();
    assert_eq!(
        second
            .calls_of("ALAutonomousLife", "setState")
            .last()
            .unwrap()["args"][0],
        "solitary"
    );
}
