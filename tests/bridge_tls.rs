//! Two bridges over Zenoh's TLS with a user/password login, as a non-loopback link needs
//! (ARCHITECTURE.md, "Security"): with the right password a skeleton crosses; with a
//! wrong one the listener refuses the login and nothing crosses; a listener whose
//! certificate the connecting side does not trust is refused in the TLS handshake, before
//! any login is sent. The two refusals are named in the connecting bridge's log.
//!
//! The certificates are test data made by `tests/support/tls/make.sh` (see its README).

mod support;

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

use gesticulate_runtime::bus::Bus;
use gesticulate_runtime::clock::monotonic_ns;
use gesticulate_runtime::msg::Skeleton;
use gesticulate_runtime::services::{self, Delivery};
use support::{free_port, gesticulate, lines_of, wait_for_line, StopOnDrop, PATIENCE};

const USER: &str = "robot-host";
const PASSWORD: &str = "a test password";

fn tls_file(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/support/tls")
        .join(name)
        .display()
        .to_string()
}

/// The listening side's Zenoh config: its certificate and key, and who may log in.
fn listener_config(dir: &Path) -> PathBuf {
    let dictionary = dir.join("users.txt");
    std::fs::write(&dictionary, format!("{USER}:{PASSWORD}\n")).unwrap();
    let config = dir.join("listen.json5");
    std::fs::write(
        &config,
        format!(
            r#"{{
  transport: {{
    link: {{ tls: {{ listen_certificate: "{cert}", listen_private_key: "{key}" }} }},
    auth: {{ usrpwd: {{ dictionary_file: "{dictionary}" }} }},
  }},
}}"#,
            cert = tls_file("server.pem"),
            key = tls_file("server-key.pem"),
            dictionary = dictionary.display(),
        ),
    )
    .unwrap();
    config
}

/// The connecting side's Zenoh config: the CA it trusts and its login.
fn connector_config(dir: &Path, ca: &str, password: &str) -> PathBuf {
    let config = dir.join("connect.json5");
    std::fs::write(
        &config,
        format!(
            r#"{{
  transport: {{
    link: {{ tls: {{ root_ca_certificate: "{ca}" }} }},
    auth: {{ usrpwd: {{ user: "{USER}", password: "{password}" }} }},
  }},
}}"#,
            ca = tls_file(ca),
        ),
    )
    .unwrap();
    config
}

/// A skeleton as the sensor host would publish it.
fn skeleton() -> Skeleton {
    let mut s = Skeleton {
        tracked: 1,
        ..Default::default()
    };
    s.header.capture_ns = monotonic_ns();
    s
}

struct Link {
    _listener: StopOnDrop,
    connector: StopOnDrop,
    connector_log: crossbeam_channel::Receiver<String>,
    bus_a: Bus,
    bus_b: Bus,
    _graphs: [gesticulate_runtime::bus::LeftoversGuard; 2],
    _dir: tempfile::TempDir,
}

/// Graph A's bridge listens on TLS and exports skeletons; graph B's connects with `ca`
/// as its root and `password` as its login, and imports them.
fn link(tag: &str, ca: &str, password: &str) -> Link {
    let (a, ga) = support::graph(&format!("{tag}a"));
    let (b, gb) = support::graph(&format!("{tag}b"));
    let dir = tempfile::tempdir().unwrap();
    let endpoint = format!("tls/127.0.0.1:{}", free_port());
    let listen = listener_config(dir.path());
    let connect = connector_config(dir.path(), ca, password);
    let bus_a = Bus::on_graph(&a, "tls_test_a").unwrap();
    let bus_b = Bus::on_graph(&b, "tls_test_b").unwrap();
    let listener = support::spawn(
        &a,
        &[
            "bridge",
            "--listen",
            &endpoint,
            "--export",
            "skeleton",
            "--zenoh-config",
            listen.to_str().unwrap(),
        ],
    );
    let mut connector = StopOnDrop::new(
        gesticulate(
            &b,
            &[
                "bridge",
                "--connect",
                &endpoint,
                "--import",
                "skeleton",
                "--zenoh-config",
                connect.to_str().unwrap(),
            ],
        )
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap(),
    );
    let connector_log = lines_of(connector.child().stderr.take().unwrap());
    Link {
        _listener: listener,
        connector,
        connector_log,
        bus_a,
        bus_b,
        _graphs: [ga, gb],
        _dir: dir,
    }
}

/// Publishes skeletons in A for `for_how_long` (or until one arrives in B); whether one
/// crossed.
fn crosses(link: &Link, for_how_long: Duration) -> bool {
    let mut publisher = link.bus_a.publisher(&services::SKELETON).unwrap();
    let received = link
        .bus_b
        .subscriber(&services::SKELETON, Delivery::Lossless)
        .unwrap();
    let end = Instant::now() + for_how_long;
    while Instant::now() < end {
        publisher.publish(skeleton()).unwrap();
        if received
            .next_timeout(Duration::from_millis(50))
            .unwrap()
            .is_some()
        {
            return true;
        }
    }
    false
}

#[test]
fn with_tls_and_the_right_login_a_skeleton_crosses() {
    let link = link("tlsok", "ca.pem", PASSWORD);
    assert!(crosses(&link, PATIENCE), "no skeleton crossed over TLS");
}

#[test]
fn a_wrong_password_is_refused_and_named() {
    let mut link = link("tlspw", "ca.pem", "not the password");
    assert!(!crosses(&link, Duration::from_secs(3)));
    wait_for_line(&link.connector_log, "refused the login", PATIENCE);
    assert!(
        link.connector.child().try_wait().unwrap().is_none(),
        "it keeps trying"
    );
}

#[test]
fn an_untrusted_certificate_is_refused_before_any_login() {
    let mut link = link("tlsca", "other-ca.pem", PASSWORD);
    assert!(!crosses(&link, Duration::from_secs(3)));
    let line = wait_for_line(&link.connector_log, "certificate", PATIENCE);
    assert!(line.contains("not trusted"), "{line}");
    assert!(line.contains("other-ca.pem"), "{line}");
    assert!(
        link.connector.child().try_wait().unwrap().is_none(),
        "it keeps trying"
    );
    // SIGTERM still stops a bridge that keeps failing its handshakes.
    // SAFETY: kill(2) with a valid signal on our own child's pid.
    unsafe { libc::kill(link.connector.child().id() as i32, libc::SIGTERM) };
    let end = Instant::now() + PATIENCE;
    while link.connector.child().try_wait().unwrap().is_none() {
        assert!(Instant::now() < end, "the bridge ignored SIGTERM");
        std::thread::sleep(Duration::from_millis(50));
    }
}
