//! TLS for `tcps://` (NAOqi 2.9 listens on port 9503), with rustls and the ring provider.
//!
//! **What is verified.** A Pepper ships a self-signed certificate that no CA vouches for
//! and whose name is not the address you reach it by, so the usual checks (a CA chain, the
//! name) cannot apply; libqi's own client accepts any certificate for that reason. This
//! client instead checks the certificate's SHA-256 [`Fingerprint`] against what the caller
//! says it trusts ([`CertificateCheck`]): one pinned fingerprint, or the caller's own policy
//! (trust on first use, as SSH does with `known_hosts`: gesticulate's `known_robots`). The
//! check runs inside the handshake, so a refused certificate ends the connection before
//! anything, the login least of all, is sent over it. The handshake signatures are checked
//! too (the peer must hold the key of the certificate it shows). [`CertificateCheck::AcceptAny`]
//! keeps libqi's behaviour (encrypted, not authenticated: a machine posing as the robot
//! learns the password) for callers that choose it out loud.

use std::fmt;
use std::net::TcpStream;
use std::sync::{Arc, Mutex};

use rustls::client::danger::{HandshakeSignatureValid, ServerCertVerified, ServerCertVerifier};
use rustls::crypto::{verify_tls12_signature, verify_tls13_signature, CryptoProvider};
use rustls::pki_types::{CertificateDer, ServerName, UnixTime};
use rustls::{
    CertificateError, ClientConfig, ClientConnection, DigitallySignedStruct, SignatureScheme,
};

/// The SHA-256 digest of a certificate (its DER bytes), written `sha256:` and 64 hex digits.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct Fingerprint(pub [u8; 32]);

impl Fingerprint {
    /// The fingerprint of a DER-encoded certificate.
    pub fn of(certificate_der: &[u8]) -> Fingerprint {
        let digest = ring::digest::digest(&ring::digest::SHA256, certificate_der);
        let mut bytes = [0u8; 32];
        bytes.copy_from_slice(digest.as_ref());
        Fingerprint(bytes)
    }
}

impl fmt::Display for Fingerprint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("sha256:")?;
        self.0.iter().try_for_each(|b| write!(f, "{b:02x}"))
    }
}

impl fmt::Debug for Fingerprint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(self, f)
    }
}

/// Why a fingerprint did not parse.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("fingerprint {text:?}: expected sha256: and 64 hex digits (colons between bytes allowed, as `openssl x509 -fingerprint -sha256` prints)")]
pub struct BadFingerprint {
    pub text: String,
}

impl std::str::FromStr for Fingerprint {
    type Err = BadFingerprint;

    /// `sha256:HEX`, the hex in either case, with or without colons between the bytes
    /// (the prefix is case-insensitive, so OpenSSL's `SHA256` reads too).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || BadFingerprint {
            text: crate::shortened(s, 120),
        };
        let hex = s
            .get(..7)
            .filter(|p| p.eq_ignore_ascii_case("sha256:"))
            .map(|_| &s[7..])
            .ok_or_else(bad)?;
        let digits: Vec<u8> = hex.bytes().filter(|&b| b != b':').collect();
        if digits.len() != 64 {
            return Err(bad());
        }
        let mut bytes = [0u8; 32];
        for (slot, pair) in bytes.iter_mut().zip(digits.chunks(2)) {
            let pair = std::str::from_utf8(pair).map_err(|_| bad())?;
            *slot = u8::from_str_radix(pair, 16).map_err(|_| bad())?;
        }
        Ok(Fingerprint(bytes))
    }
}

/// A caller's decision about the certificate a robot presents (trust on first use is one).
pub trait CertificatePolicy: Send + Sync {
    /// Inside the handshake, before anything is sent: `Err(reason)` refuses the
    /// certificate and ends the connection.
    fn check(&self, presented: &Fingerprint) -> Result<(), String>;
    /// After the handshake proved the peer holds the certificate's key, before the login:
    /// where a first use is recorded. `Err(reason)` ends the connection unused.
    fn accepted(&self, presented: &Fingerprint) -> Result<(), String> {
        let _ = presented;
        Ok(())
    }
}

/// Which certificates a `tcps` connection accepts.
#[derive(Clone)]
pub enum CertificateCheck {
    /// Any certificate (libqi's behaviour): encrypted, not authenticated.
    AcceptAny,
    /// Exactly the certificate of this fingerprint.
    Pinned(Fingerprint),
    /// The caller's policy decides.
    Policy(Arc<dyn CertificatePolicy>),
}

impl fmt::Debug for CertificateCheck {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CertificateCheck::AcceptAny => f.write_str("AcceptAny"),
            CertificateCheck::Pinned(p) => write!(f, "Pinned({p})"),
            CertificateCheck::Policy(_) => f.write_str("Policy(..)"),
        }
    }
}

impl CertificateCheck {
    fn check(&self, presented: &Fingerprint) -> Result<(), String> {
        match self {
            CertificateCheck::AcceptAny => Ok(()),
            CertificateCheck::Pinned(pin) if pin == presented => Ok(()),
            CertificateCheck::Pinned(pin) => Err(format!(
                "the robot presented the certificate {presented}, not the pinned {pin}"
            )),
            CertificateCheck::Policy(policy) => policy.check(presented),
        }
    }

    fn accepted(&self, presented: &Fingerprint) -> Result<(), String> {
        match self {
            CertificateCheck::Policy(policy) => policy.accepted(presented),
            _ => Ok(()),
        }
    }
}

/// Checks the robot's certificate by its fingerprint ([`CertificateCheck`]) and the
/// handshake's signatures by that certificate's key; remembers what it saw and why it
/// refused, for the caller's error.
#[derive(Debug)]
struct RobotCertificateVerifier {
    provider: Arc<CryptoProvider>,
    check: CertificateCheck,
    presented: Mutex<Option<Fingerprint>>,
    refusal: Mutex<Option<String>>,
}

impl ServerCertVerifier for RobotCertificateVerifier {
    fn verify_server_cert(
        &self,
        end_entity: &CertificateDer<'_>,
        _intermediates: &[CertificateDer<'_>],
        _server_name: &ServerName<'_>,
        _ocsp_response: &[u8],
        _now: UnixTime,
    ) -> Result<ServerCertVerified, rustls::Error> {
        let presented = Fingerprint::of(end_entity.as_ref());
        if let Ok(mut slot) = self.presented.lock() {
            *slot = Some(presented);
        }
        match self.check.check(&presented) {
            Ok(()) => Ok(ServerCertVerified::assertion()),
            Err(reason) => {
                if let Ok(mut slot) = self.refusal.lock() {
                    *slot = Some(reason);
                }
                Err(rustls::Error::InvalidCertificate(
                    CertificateError::ApplicationVerificationFailure,
                ))
            }
        }
    }

    fn verify_tls12_signature(
        &self,
        message: &[u8],
        cert: &CertificateDer<'_>,
        dss: &DigitallySignedStruct,
    ) -> Result<HandshakeSignatureValid, rustls::Error> {
        verify_tls12_signature(
            message,
            cert,
            dss,
            &self.provider.signature_verification_algorithms,
        )
    }

    fn verify_tls13_signature(
        &self,
        message: &[u8],
        cert: &CertificateDer<'_>,
        dss: &DigitallySignedStruct,
    ) -> Result<HandshakeSignatureValid, rustls::Error> {
        verify_tls13_signature(
            message,
            cert,
            dss,
            &self.provider.signature_verification_algorithms,
        )
    }

    fn supported_verify_schemes(&self) -> Vec<SignatureScheme> {
        self.provider
            .signature_verification_algorithms
            .supported_schemes()
    }
}

/// Why a handshake did not give a usable connection.
#[derive(Debug, thiserror::Error)]
pub enum HandshakeError {
    /// The certificate check said no (nothing was sent over the channel).
    #[error("certificate refused: {0}")]
    Refused(String),
    #[error("TLS: {0}")]
    Io(#[from] std::io::Error),
}

/// Runs the TLS handshake on `socket` (ring, TLS 1.2 and 1.3) with `host` as the server
/// name (an IP address or a name; the name is not what is checked), accepting the
/// certificate only as `check` says. Returns the connection and the certificate's
/// fingerprint.
pub fn handshake(
    socket: &mut TcpStream,
    host: &str,
    check: &CertificateCheck,
) -> Result<(ClientConnection, Fingerprint), HandshakeError> {
    // ring, as chosen for this crate (no aws-lc-rs build); rustls 0.23.48 deprecated its
    // default provider only for lacking post-quantum key exchange, which robots lack too.
    #[allow(deprecated)]
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    let verifier = Arc::new(RobotCertificateVerifier {
        provider: provider.clone(),
        check: check.clone(),
        presented: Mutex::new(None),
        refusal: Mutex::new(None),
    });
    let config = ClientConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .map_err(std::io::Error::other)?
        .dangerous()
        .with_custom_certificate_verifier(verifier.clone())
        .with_no_client_auth();
    let name = ServerName::try_from(host.to_string())
        .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidInput, e))?;
    let mut conn = ClientConnection::new(Arc::new(config), name).map_err(std::io::Error::other)?;
    while conn.is_handshaking() {
        if let Err(e) = conn.complete_io(socket) {
            // The alert telling the robot why has been queued: send it, then say why.
            let _ = conn.complete_io(socket);
            let refusal = verifier.refusal.lock().ok().and_then(|mut r| r.take());
            return Err(match refusal {
                Some(reason) => HandshakeError::Refused(reason),
                None => HandshakeError::Io(e),
            });
        }
    }
    let presented = verifier
        .presented
        .lock()
        .ok()
        .and_then(|p| *p)
        .ok_or_else(|| std::io::Error::other("the robot presented no certificate"))?;
    check
        .accepted(&presented)
        .map_err(HandshakeError::Refused)?;
    Ok((conn, presented))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fingerprints_read_as_written_and_as_openssl_prints_them() {
        let f = Fingerprint::of(b"a certificate");
        let text = f.to_string();
        assert!(
            text.starts_with("sha256:") && text.len() == 7 + 64,
            "{text}"
        );
        assert_eq!(text.parse::<Fingerprint>().unwrap(), f);
        let openssl = format!(
            "SHA256:{}",
            f.0.iter()
                .map(|b| format!("{b:02X}"))
                .collect::<Vec<_>>()
                .join(":")
        );
        assert_eq!(openssl.parse::<Fingerprint>().unwrap(), f);
        // SHA-256 of the empty string, a known value.
        assert_eq!(
            Fingerprint::of(b"").to_string(),
            "sha256:e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855"
        );
        for bad in [
            "",
            "sha256:",
            "md5:00",
            &text[..text.len() - 1],
            "sha256:zz",
        ] {
            let e = bad.parse::<Fingerprint>().unwrap_err().to_string();
            assert!(e.contains("64 hex digits"), "{e}");
        }
    }

    #[test]
    fn a_pin_accepts_its_certificate_only() {
        let ours = Fingerprint::of(b"ours");
        let theirs = Fingerprint::of(b"theirs");
        let pinned = CertificateCheck::Pinned(ours);
        assert!(pinned.check(&ours).is_ok());
        let e = pinned.check(&theirs).unwrap_err();
        assert!(
            e.contains(&ours.to_string()) && e.contains(&theirs.to_string()),
            "{e}"
        );
        assert!(CertificateCheck::AcceptAny.check(&theirs).is_ok());
    }
}
