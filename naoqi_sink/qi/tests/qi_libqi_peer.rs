//! The client against the official libqi: `peer/fake_naoqi.py` serves stand-in NAOqi
//! services over the real protocol (PyPI `qi` 3.1.5 in `.venv-qi`, made by
//! `scripts/qi-peer-setup`) and records every call.

mod peer;

use std::time::Duration;

use gesticulate_qi::{CertificateCheck, Endpoint, QiError, Session, Value};
use peer::FakeNaoqi;

#[test]
fn lists_the_service_directory() {
    let Some(python) = peer::python() else { return };
    let fake = FakeNaoqi::start(&python, "tcp://127.0.0.1:0");
    let session = Session::connect(
        &Endpoint::parse(&fake.url).unwrap(),
        None,
        &CertificateCheck::AcceptAny,
    )
    .unwrap();
    let services = session.services().unwrap();
    let names: Vec<&str> = services.iter().map(|s| s.name.as_str()).collect();
    // libqi's own directory first (service 1), then what the stand-in registered.
    assert_eq!(names.first(), Some(&"ServiceDirectory"), "{names:?}");
    assert_eq!(services[0].service_id, 1);
    for name in ["ALMotion", "ALTextToSpeech", "ALMemory"] {
        assert!(names.contains(&name), "{name} missing from {names:?}");
    }
    assert!(services.iter().all(|s| !s.endpoints.is_empty()));
}

#[test]
fn errors_are_errors() {
    let Some(python) = peer::python() else { return };
    let fake = FakeNaoqi::start(&python, "tcp://127.0.0.1:0");
    let session = Session::connect(
        &Endpoint::parse(&fake.url).unwrap(),
        None,
        &CertificateCheck::AcceptAny,
    )
    .unwrap();
    let motion = session.service("ALMotion").unwrap();
    let err = motion
        .call(
            "fail",
            Some("(s)"),
            &[Value::String("too fast".into())],
            Duration::from_secs(5),
        )
        .unwrap_err();
    match err {
        QiError::CallFailed { call, reason } => {
            assert_eq!(call, "ALMotion.fail(s)");
            assert!(reason.contains("ALMotion refused: too fast"), "{reason}");
        }
        other => panic!("{other:?}"),
    }
    assert!(matches!(
        session.service("ALNothing"),
        Err(QiError::NoSuchService(_))
    ));
    assert!(matches!(
        motion.call("fly", None, &[], Duration::from_secs(1)),
        Err(QiError::NoSuchMethod { .. })
    ));
    // A wrong argument type is refused before anything is sent.
    assert!(matches!(
        motion.call(
            "fail",
            Some("(s)"),
            &[Value::Float(1.0)],
            Duration::from_secs(1)
        ),
        Err(QiError::Codec { .. })
    ));
    // The session still works after all that.
    let v = motion
        .call(
            "getAngles",
            Some("(mb)"),
            &[Value::strings(&["HeadYaw"]), Value::Bool(true)],
            Duration::from_secs(5),
        )
        .unwrap();
    assert_eq!(v, Value::floats(&[0.0]));
}
