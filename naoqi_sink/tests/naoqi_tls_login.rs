//! `NaoqiRobot` over TLS and login (NAOqi 2.9, `tcps://`): the TLS-terminating peer of
//! `qi/tests/peer/tls.rs` checks the login and relays to `fake_naoqi.py`. The robot's
//! certificate is trusted on first use (`known_robots`) or pinned: a changed one is refused
//! before the password is sent. Every test keeps its known_robots in a temporary folder of
//! its own (an XDG_CONFIG_HOME of its own), never the user's.

#[path = "../qi/tests/peer/mod.rs"]
mod peer;
#[path = "../qi/tests/peer/tls.rs"]
mod tls;

use std::path::{Path, PathBuf};

use gesticulate_naoqi_sink::cli::{robot_fingerprint_report, RobotFingerprintArgs};
use gesticulate_naoqi_sink::known_robots;
use gesticulate_naoqi_sink::naoqi::{NaoqiOptions, NaoqiRobot, RobotAccess};
use gesticulate_naoqi_sink::robot::{Robot, RobotError};
use gesticulate_qi::Secret;
use peer::FakeNaoqi;
use tls::{
    every_login_correct, start_presenting, start_terminator, RobotCertificate, TlsPeer, PASSWORD,
    USER,
};

/// The upstream port of a TLS stand-in that must never relay (nothing listens there).
const NO_UPSTREAM: u16 = 1;

/// A test's own configuration folder (its XDG_CONFIG_HOME) and password file.
struct Home {
    dir: tempfile::TempDir,
}

impl Home {
    fn new() -> Home {
        let home = Home {
            dir: tempfile::tempdir().unwrap(),
        };
        std::fs::write(home.password_file(), format!("{PASSWORD}\n")).unwrap();
        home
    }

    fn password_file(&self) -> PathBuf {
        self.dir.path().join("password")
    }

    /// Where known_robots is with XDG_CONFIG_HOME at this folder.
    fn known_robots(&self) -> PathBuf {
        known_robots::default_path(Some(self.dir.path().join("config").into()), None).unwrap()
    }

    fn access(&self) -> RobotAccess {
        RobotAccess {
            password_file: Some(self.password_file()),
            known_robots: Some(self.known_robots()),
            robot_fingerprint: None,
        }
    }
}

fn url(port: u16) -> String {
    format!("tcps://{USER}@127.0.0.1:{port}")
}

fn options(port: u16, password: &str, home: &Home) -> NaoqiOptions {
    NaoqiOptions {
        password: Some(Secret::new(password)),
        ..NaoqiOptions::new(&url(port), &home.access(), false).unwrap()
    }
}

/// A connection refused for its certificate, before any login reached `peer`.
fn assert_refused_before_login(result: Result<NaoqiRobot, RobotError>, peer: &TlsPeer) -> String {
    let err = result.err().expect("refused");
    let text = err.to_string();
    assert!(matches!(err, RobotError::Connect { .. }), "{err:?}");
    assert!(text.contains("certificate refused, nothing sent"), "{text}");
    assert!(!text.contains(PASSWORD), "{text}");
    assert!(peer.refused_before_login(), "{:?}", peer.logins);
    text
}

#[test]
fn logs_in_over_tls_and_drives_the_stand_in() {
    let Some(python) = peer::python() else { return };
    let home = Home::new();
    let fake = FakeNaoqi::start(&python, "tcp://127.0.0.1:0");
    let (port, logins) = start_terminator(fake.port());
    let mut robot = NaoqiRobot::connect(options(port, PASSWORD, &home)).unwrap();
    assert_eq!(robot.name(), format!("naoqi tcps://nao@127.0.0.1:{port}"));
    robot.prepare().unwrap();
    robot.start_speech("over TLS", 1.0).unwrap();
    let say = fake.wait_calls("ALTextToSpeech", "say", 1);
    assert_eq!(say[0]["args"][0], "over TLS");
    // A reply larger than one TLS record (ALMotion's metaObject) came through whole.
    let pose = robot.current_pose().unwrap();
    assert_eq!(pose[2], 1.5);
    assert!(every_login_correct(&logins), "{logins:?}");
}

#[test]
fn a_wrong_password_is_refused_and_never_shown() {
    let Some(python) = peer::python() else { return };
    let home = Home::new();
    let fake = FakeNaoqi::start(&python, "tcp://127.0.0.1:0");
    let (port, logins) = start_terminator(fake.port());
    let options = options(port, "let me in", &home);
    assert!(!format!("{options:?}").contains("let me in"));
    let err = NaoqiRobot::connect(options).err().expect("refused");
    let text = err.to_string();
    assert!(matches!(err, RobotError::Connect { .. }), "{err:?}");
    assert!(text.contains("wrong user or password"), "{text}");
    assert!(!text.contains("let me in"), "{text}");
    assert_eq!(logins.lock().unwrap()[0].1.as_deref(), Some("let me in"));
    assert!(fake.calls().is_empty());
}

#[test]
fn the_first_certificate_is_recorded_and_a_changed_one_gets_no_password() {
    let Some(python) = peer::python() else { return };
    let home = Home::new();
    let fake = FakeNaoqi::start(&python, "tcp://127.0.0.1:0");
    let robot_peer = start_presenting(fake.port(), RobotCertificate::First);
    let first = RobotCertificate::First.fingerprint();

    // First use: recorded under 127.0.0.1:PORT, and the login goes through.
    NaoqiRobot::connect(options(robot_peer.port, PASSWORD, &home)).unwrap();
    let recorded = std::fs::read_to_string(home.known_robots()).unwrap();
    let line = format!("127.0.0.1:{} {first}", robot_peer.port);
    assert!(recorded.lines().any(|l| l == line), "{recorded}");
    assert!(every_login_correct(&robot_peer.logins));
    // Again: known, passes, the file is unchanged.
    NaoqiRobot::connect(options(robot_peer.port, PASSWORD, &home)).unwrap();
    assert_eq!(
        std::fs::read_to_string(home.known_robots()).unwrap(),
        recorded
    );
    // What the robot was asked (not its own record of a dropped connection's signal
    // links coming undone, which may land later).
    let asked = || {
        fake.calls()
            .iter()
            .filter(|c| c["method"] != "subscriberSignal")
            .count()
    };
    let calls_before = asked();

    // Another machine answers at that address with another certificate.
    robot_peer.present(RobotCertificate::Second);
    robot_peer.logins.lock().unwrap().clear();
    let known = home.known_robots();
    let text = assert_refused_before_login(
        NaoqiRobot::connect(options(robot_peer.port, PASSWORD, &home)),
        &robot_peer,
    );
    for part in [
        first.to_string(),
        RobotCertificate::Second.fingerprint().to_string(),
        known.display().to_string(),
        "remove line".to_string(),
    ] {
        assert!(text.contains(&part), "{part} not in {text}");
    }
    // Refusing records nothing, and the robot behind got no call.
    assert_eq!(std::fs::read_to_string(&known).unwrap(), recorded);
    assert_eq!(asked(), calls_before, "nothing relayed to the robot");
}

#[test]
fn a_pinned_fingerprint_passes_its_robot_only() {
    let Some(python) = peer::python() else { return };
    let home = Home::new();
    let fake = FakeNaoqi::start(&python, "tcp://127.0.0.1:0");
    let robot_peer = start_presenting(fake.port(), RobotCertificate::First);
    let pinned = |port| {
        let access = RobotAccess {
            robot_fingerprint: Some(RobotCertificate::First.fingerprint()),
            ..home.access()
        };
        NaoqiOptions::new(&url(port), &access, false).unwrap()
    };
    NaoqiRobot::connect(pinned(robot_peer.port)).unwrap();
    assert!(every_login_correct(&robot_peer.logins));
    let impostor = start_presenting(NO_UPSTREAM, RobotCertificate::Second);
    let text = assert_refused_before_login(NaoqiRobot::connect(pinned(impostor.port)), &impostor);
    assert!(text.contains("pinned"), "{text}");
    // A pin replaces known_robots: nothing was recorded.
    assert!(!home.known_robots().exists());
}

#[test]
fn robot_fingerprint_prints_the_certificate_without_logging_in() {
    let home = Home::new();
    let peer = start_presenting(NO_UPSTREAM, RobotCertificate::Second);
    let args = RobotFingerprintArgs {
        url: format!("tcps://127.0.0.1:{}", peer.port),
        known_robots: Some(home.known_robots()),
    };
    let report = robot_fingerprint_report(&args).unwrap();
    let first_line = report.lines().next().unwrap();
    assert_eq!(
        first_line,
        RobotCertificate::Second.fingerprint().to_string()
    );
    assert!(report.contains("not in"), "{report}");
    assert!(!home.known_robots().exists(), "nothing recorded");
    assert!(peer.refused_before_login());
}

#[test]
fn password_comes_from_a_file() {
    let home = Home::new();
    let options = NaoqiOptions::new("tcps://nao@127.0.0.1:9503", &home.access(), true).unwrap();
    assert_eq!(
        options.password.as_ref().map(Secret::expose),
        Some(PASSWORD)
    );
    assert!(!format!("{options:?}").contains(PASSWORD));
    // A plain tcp robot needs none, and none is read.
    let access = RobotAccess {
        password_file: Some(Path::new("/absent").to_path_buf()),
        ..home.access()
    };
    let plain = NaoqiOptions::new("tcp://127.0.0.1:9559", &access, false).unwrap();
    assert!(plain.password.is_none());
}
