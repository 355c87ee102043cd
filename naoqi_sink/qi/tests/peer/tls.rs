//! A TLS-terminating stand-in for NAOqi 2.9 (`tcps://`), which the libqi stand-in cannot
//! serve: a rustls server with the self-signed certificate of this folder checks
//! `auth_user` / `auth_token` in the client's authenticate capability map, refuses a
//! wrong login as NAOqi does (`__qi_auth_state` 1 and a reason), and otherwise relays the
//! plain qi stream to `fake_naoqi.py`.
//!
//! It presents the robot's certificate (`robot-cert.pem`) or a second one
//! (`robot-cert-2.pem`, [`RobotCertificate`]), and records connections that end before any
//! login arrives ([`TlsPeer::refused_before_login`]).
//!
//! Included by the tests that use it (`#[path = ".../peer/tls.rs"] mod tls;`, beside
//! `mod peer;`), as only they need rustls.
// Each test uses part of it.
#![allow(dead_code)]

use std::io::{ErrorKind, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use gesticulate_qi::auth::{self, AUTH_ERROR_KEY, AUTH_STATE_KEY, STATE_ERROR};
use gesticulate_qi::message::{read_message, Message, MessageKind};
use gesticulate_qi::value::{decode_all, encode_to_vec};
use gesticulate_qi::{Signature, Value};
use rustls::pki_types::pem::PemObject;
use rustls::pki_types::{CertificateDer, PrivateKeyDer};
use rustls::{ServerConfig, ServerConnection, StreamOwned};

pub const USER: &str = "nao";
pub const PASSWORD: &str = "correct horse battery";

/// Which of this folder's certificates the stand-in presents: the robot's, or a second
/// one (a robot reinstalled, or a machine answering in its place).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RobotCertificate {
    First,
    Second,
}

impl RobotCertificate {
    fn files(self) -> (&'static str, &'static str) {
        match self {
            RobotCertificate::First => ("robot-cert.pem", "robot-key.pem"),
            RobotCertificate::Second => ("robot-cert-2.pem", "robot-key-2.pem"),
        }
    }

    /// The certificate's SHA-256 fingerprint, as the client computes it.
    pub fn fingerprint(self) -> gesticulate_qi::Fingerprint {
        let cert =
            CertificateDer::from_pem_file(crate::peer::peer_dir().join(self.files().0)).unwrap();
        gesticulate_qi::Fingerprint::of(cert.as_ref())
    }
}

fn server_config(certificate: RobotCertificate) -> Arc<ServerConfig> {
    let dir = crate::peer::peer_dir();
    let (cert_file, key_file) = certificate.files();
    let cert = CertificateDer::from_pem_file(dir.join(cert_file)).unwrap();
    let key = PrivateKeyDer::from_pem_file(dir.join(key_file)).unwrap();
    #[allow(deprecated)]
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    let config = ServerConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .unwrap()
        .with_no_client_auth()
        .with_single_cert(vec![cert], key)
        .unwrap();
    Arc::new(config)
}

/// The login each connection presented.
pub type Logins = Arc<Mutex<Vec<(Option<String>, Option<String>)>>>;

/// A running TLS stand-in: its port, the logins it saw, and each connection that ended
/// before a login arrived (why, e.g. the client's alert refusing the certificate).
pub struct TlsPeer {
    pub port: u16,
    pub logins: Logins,
    pub without_login: Arc<Mutex<Vec<String>>>,
    config: Arc<Mutex<Arc<ServerConfig>>>,
}

impl TlsPeer {
    /// Presents `certificate` from the next connection on (the robot reinstalled, or
    /// another machine answering at its address).
    pub fn present(&self, certificate: RobotCertificate) {
        *self.config.lock().unwrap() = server_config(certificate);
    }

    /// Whether a connection came and ended without an authenticate message, and none
    /// sent one (waits for the stand-in's side of a connection the client ended).
    pub fn refused_before_login(&self) -> bool {
        crate::peer::wait_for(Duration::from_secs(10), "a connection to end", || {
            (!self.without_login.lock().unwrap().is_empty()).then_some(())
        });
        self.logins.lock().unwrap().is_empty()
    }
}

/// Listens for TLS on loopback with the robot's certificate; returns its port and the
/// logins it saw.
pub fn start_terminator(upstream_port: u16) -> (u16, Logins) {
    let peer = start_presenting(upstream_port, RobotCertificate::First);
    (peer.port, peer.logins)
}

/// Listens for TLS on loopback presenting `certificate`, relaying to `upstream_port`.
pub fn start_presenting(upstream_port: u16, certificate: RobotCertificate) -> TlsPeer {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let logins: Logins = Arc::default();
    let without_login: Arc<Mutex<Vec<String>>> = Arc::default();
    let (seen, ended) = (logins.clone(), without_login.clone());
    let config = Arc::new(Mutex::new(server_config(certificate)));
    let presented = config.clone();
    std::thread::spawn(move || {
        for client in listener.incoming().flatten() {
            let config = presented.lock().unwrap().clone();
            let (seen, ended) = (seen.clone(), ended.clone());
            std::thread::spawn(move || {
                let _ = serve(client, config, upstream_port, &seen, &ended);
            });
        }
    });
    TlsPeer {
        port,
        logins,
        without_login,
        config,
    }
}

fn serve(
    client: TcpStream,
    config: Arc<ServerConfig>,
    upstream_port: u16,
    seen: &Logins,
    without_login: &Mutex<Vec<String>>,
) -> std::io::Result<()> {
    let mut tls = StreamOwned::new(
        ServerConnection::new(config).map_err(std::io::Error::other)?,
        client,
    );
    // The handshake runs within this first read: a client refusing the certificate
    // ends the connection here, before any message.
    let first = match read_message(&mut tls) {
        Ok(m) => m,
        Err(e) => {
            without_login.lock().unwrap().push(e.to_string());
            return Ok(());
        }
    };
    assert_eq!(
        (first.kind, first.address.service, first.address.action),
        (MessageKind::Call, 0, 8)
    );
    let caps = decode_all(&auth::capability_signature(), &first.payload).unwrap();
    let text = |k: &str| caps.get(k).and_then(Value::as_str).map(str::to_string);
    let (user, token) = (text(auth::AUTH_USER_KEY), text(auth::AUTH_TOKEN_KEY));
    seen.lock().unwrap().push((user.clone(), token.clone()));
    if user.as_deref() != Some(USER) || token.as_deref() != Some(PASSWORD) {
        let refusal = Value::Map(
            Signature::String,
            Signature::Dynamic,
            vec![
                (
                    Value::String(AUTH_STATE_KEY.into()),
                    Value::Dynamic(Box::new(Value::UInt32(STATE_ERROR))),
                ),
                (
                    Value::String(AUTH_ERROR_KEY.into()),
                    Value::Dynamic(Box::new(Value::String("wrong user or password".into()))),
                ),
            ],
        );
        let mut reply = Message::new(
            MessageKind::Reply,
            first.address,
            encode_to_vec(&auth::capability_signature(), &refusal).unwrap(),
        );
        reply.flags = 0;
        tls.write_all(&reply.encode())?;
        tls.flush()?;
        tls.conn.send_close_notify();
        let _ = tls.flush();
        return Ok(());
    }
    // Logged in: relay the plain qi stream, starting with the authenticate call.
    let mut upstream = TcpStream::connect(("127.0.0.1", upstream_port))?;
    upstream.write_all(&first.encode())?;
    let (tx, rx) = crossbeam_channel::unbounded::<Vec<u8>>();
    let mut up_reader = upstream.try_clone()?;
    std::thread::spawn(move || {
        let mut buf = [0u8; 16384];
        while let Ok(n) = up_reader.read(&mut buf) {
            if n == 0 || tx.send(buf[..n].to_vec()).is_err() {
                break;
            }
        }
    });
    tls.sock.set_read_timeout(Some(Duration::from_millis(5)))?;
    let mut buf = [0u8; 16384];
    loop {
        loop {
            match rx.try_recv() {
                Ok(bytes) => {
                    tls.write_all(&bytes)?;
                    tls.flush()?;
                }
                Err(crossbeam_channel::TryRecvError::Empty) => break,
                Err(crossbeam_channel::TryRecvError::Disconnected) => return Ok(()),
            }
        }
        match tls.read(&mut buf) {
            Ok(0) => return Ok(()),
            Ok(n) => upstream.write_all(&buf[..n])?,
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
            Err(e) => return Err(e),
        }
    }
}

/// Whether there was a connection and every one presented the right login.
pub fn every_login_correct(logins: &Logins) -> bool {
    let logins = logins.lock().unwrap();
    !logins.is_empty()
        && logins
            .iter()
            .all(|(u, t)| u.as_deref() == Some(USER) && t.as_deref() == Some(PASSWORD))
}
