//! TLS and login (NAOqi 2.9, `tcps://`), which the libqi stand-in cannot serve: the
//! TLS-terminating peer of `peer/tls.rs` checks the login the client presents and relays
//! the plain qi stream to `fake_naoqi.py`. The robot's certificate is checked by its
//! fingerprint inside the handshake: a different one ends the connection before the
//! login is sent.

mod peer;
#[path = "peer/tls.rs"]
mod tls;

use gesticulate_qi::{
    presented_certificate, CertificateCheck, Credentials, Endpoint, QiError, Secret, Session, Value,
};
use peer::FakeNaoqi;
use tls::{
    every_login_correct, start_presenting, start_terminator, RobotCertificate, PASSWORD, USER,
};

fn login(port: u16, password: &str) -> (Endpoint, Credentials) {
    let endpoint = Endpoint::parse(&format!("tcps://{USER}@127.0.0.1:{port}")).unwrap();
    let credentials = endpoint.login(Secret::new(password));
    (endpoint, credentials)
}

/// The upstream port of a TLS stand-in that must never relay (nothing listens there).
const NO_UPSTREAM: u16 = 1;

/// The check that accepts the stand-in's (first) certificate.
fn pinned_first() -> CertificateCheck {
    CertificateCheck::Pinned(RobotCertificate::First.fingerprint())
}

#[test]
fn logs_in_over_tls_and_calls_the_stand_in() {
    let Some(python) = peer::python() else { return };
    let fake = FakeNaoqi::start(&python, "tcp://127.0.0.1:0");
    let (port, logins) = start_terminator(fake.port());
    let (endpoint, credentials) = login(port, PASSWORD);
    let session = Session::connect(&endpoint, Some(&credentials), &pinned_first()).unwrap();
    assert_eq!(
        session.endpoint().to_string(),
        format!("tcps://nao@127.0.0.1:{port}")
    );
    assert_eq!(
        session.certificate(),
        Some(RobotCertificate::First.fingerprint())
    );
    let tts = session.service("ALTextToSpeech").unwrap();
    // The stand-in speaks until it is stopped: start the call, do not wait for it.
    let _speaking = tts
        .call_async("say", Some("(s)"), &[Value::String("over TLS".into())])
        .unwrap();
    let say = fake.wait_calls("ALTextToSpeech", "say", 1);
    assert_eq!(say[0]["args"][0], "over TLS");
    // A reply larger than one TLS record (ALMotion's metaObject) came through whole.
    let motion = session.service("ALMotion").unwrap();
    assert!(motion.has_method("angleInterpolation") && motion.has_method("getAngles"));
    assert!(every_login_correct(&logins), "{logins:?}");
}

#[test]
fn a_wrong_password_is_refused_and_never_shown() {
    let Some(python) = peer::python() else { return };
    let fake = FakeNaoqi::start(&python, "tcp://127.0.0.1:0");
    let (port, logins) = start_terminator(fake.port());
    let (endpoint, credentials) = login(port, "let me in");
    assert!(!format!("{credentials:?}").contains("let me in"));
    let err = Session::connect(&endpoint, Some(&credentials), &pinned_first())
        .err()
        .expect("refused");
    let text = err.to_string();
    assert!(matches!(err, QiError::Auth { .. }), "{err:?}");
    assert!(text.contains("wrong user or password"), "{text}");
    assert!(!text.contains("let me in"), "{text}");
    assert_eq!(logins.lock().unwrap()[0].1.as_deref(), Some("let me in"));
    assert!(fake.calls().is_empty());
}

#[test]
fn a_certificate_other_than_the_pinned_one_gets_no_password() {
    // No robot behind it: the connection must end before the stand-in would relay.
    let impostor = start_presenting(NO_UPSTREAM, RobotCertificate::Second);
    let (endpoint, credentials) = login(impostor.port, PASSWORD);
    let err = Session::connect(&endpoint, Some(&credentials), &pinned_first())
        .err()
        .expect("refused");
    let text = err.to_string();
    assert!(matches!(err, QiError::CertificateRefused { .. }), "{err:?}");
    for fingerprint in [RobotCertificate::First, RobotCertificate::Second] {
        assert!(
            text.contains(&fingerprint.fingerprint().to_string()),
            "{text}"
        );
    }
    assert!(!text.contains(PASSWORD), "{text}");
    // The stand-in saw a connection end before any authenticate message.
    assert!(impostor.refused_before_login(), "{:?}", impostor.logins);
}

#[test]
fn the_presented_certificate_is_read_without_logging_in() {
    let peer = start_presenting(NO_UPSTREAM, RobotCertificate::Second);
    let endpoint = Endpoint::parse(&format!("tcps://127.0.0.1:{}", peer.port)).unwrap();
    assert_eq!(
        presented_certificate(&endpoint).unwrap(),
        RobotCertificate::Second.fingerprint()
    );
    assert!(peer.refused_before_login());
    let plain = Endpoint::parse("tcp://127.0.0.1:9559").unwrap();
    assert!(presented_certificate(&plain)
        .unwrap_err()
        .to_string()
        .contains("tcps"));
}
