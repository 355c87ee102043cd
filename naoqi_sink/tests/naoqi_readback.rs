//! Knowing when the robot did not follow: the stand-in robot plays a NAOqi reflex
//! (`--stop-short HeadYaw=0.2`: the joint stops there whatever it is sent), and the NAOqi
//! backend, reading the joints back as it drives the robot, logs it once per event.

#[path = "../qi/tests/peer/mod.rs"]
mod peer;

use std::io::Write;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use gesticulate_naoqi_sink::naoqi::{NaoqiOptions, NaoqiRobot};
use gesticulate_naoqi_sink::robot::Robot;
use gesticulate_qi::CertificateCheck;
use gesticulate_runtime::pepper::{PepperJoint, REST_POSE};
use peer::{wait_for, FakeNaoqi};

/// The log lines written while a test runs.
#[derive(Clone, Default)]
struct Log(Arc<Mutex<Vec<u8>>>);

impl Write for Log {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.lock().unwrap().extend_from_slice(buf);
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Log {
    fn lines_with(&self, text: &str) -> Vec<String> {
        String::from_utf8_lossy(&self.0.lock().unwrap())
            .lines()
            .filter(|l| l.contains(text))
            .map(str::to_string)
            .collect()
    }
}

/// Ticks the robot as the sink does (its clock from `start`) until `until` holds.
fn drive(robot: &mut NaoqiRobot, start: Instant, what: &str, mut until: impl FnMut() -> bool) {
    wait_for(Duration::from_secs(20), what, || {
        robot.tick(start.elapsed().as_nanos() as u64).unwrap();
        until().then_some(())
    })
}

const STOPPED_SHORT: &str = "stopped short of what it was sent";
const FOLLOWS_AGAIN: &str = "follows what it is sent again";

#[test]
fn a_joint_a_reflex_stops_short_is_logged_once_per_event() {
    let Some(python) = peer::python() else { return };
    let fake = FakeNaoqi::start_with(
        &python,
        "tcp://127.0.0.1:0",
        &["--stop-short", "HeadYaw=0.2"],
    );
    let log = Log::default();
    let writer = log.clone();
    let subscriber = tracing_subscriber::fmt()
        .with_writer(move || writer.clone())
        .with_ansi(false)
        .finish();
    tracing::subscriber::with_default(subscriber, || {
        let options = NaoqiOptions {
            url: fake.url.clone(),
            password: None,
            dry_run: false,
            certificate: CertificateCheck::AcceptAny,
        };
        let mut robot = NaoqiRobot::connect(options).unwrap();
        robot.prepare().unwrap();
        let start = Instant::now();
        let readings = || fake.calls_of("ALMotion", "getAngles").len();
        let head_yaw = |yaw: f32| {
            let mut pose = REST_POSE;
            pose[PepperJoint::HeadYaw.index()] = yaw;
            pose
        };
        drive(&mut robot, start, "a first reading", || readings() >= 1);
        // Sent 0.5, held at 0.2 by the reflex: one line, however many readings follow.
        robot.set_pose(&head_yaw(0.5), 0.5).unwrap();
        drive(&mut robot, start, "the line", || {
            !log.lines_with(STOPPED_SHORT).is_empty()
        });
        let seen = readings();
        drive(&mut robot, start, "five more readings", || {
            readings() >= seen + 5
        });
        let lines = log.lines_with(STOPPED_SHORT);
        assert_eq!(lines.len(), 1, "{lines:?}");
        // Held at the reflex's 0.20; what it was sent is where the command had got to
        // when the reading showed it still (0.50 once the motors' lag has passed; a
        // loaded machine reads it earlier), so only its sign and side are fixed.
        assert!(
            lines[0].contains("HeadYaw 0.") && lines[0].contains(" short (at 0.20, sent 0."),
            "{}",
            lines[0]
        );
        assert!(
            !lines[0].contains("Shoulder"),
            "only the blocked joint: {}",
            lines[0]
        );

        // Sent where it can go, it follows again (said once); sent past the reflex
        // again, that is a new event and a new line.
        robot.set_pose(&head_yaw(0.1), 0.5).unwrap();
        drive(&mut robot, start, "following again", || {
            !log.lines_with(FOLLOWS_AGAIN).is_empty()
        });
        robot.set_pose(&head_yaw(0.6), 0.5).unwrap();
        drive(&mut robot, start, "the second event", || {
            log.lines_with(STOPPED_SHORT).len() >= 2
        });
        let seen = readings();
        drive(&mut robot, start, "five more readings", || {
            readings() >= seen + 5
        });
        assert_eq!(log.lines_with(STOPPED_SHORT).len(), 2);
        assert_eq!(log.lines_with(FOLLOWS_AGAIN).len(), 1);
    });
    // The readings asked for the sensors, not the last command.
    let reading = &fake.calls_of("ALMotion", "getAngles")[1];
    assert_eq!(reading["args"][1], true, "{reading}");
}
