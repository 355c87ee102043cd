//! What the examples share: the session with the robot named on their command line.

use gesticulate_qi::{CertificateCheck, Endpoint, Secret, Session};

/// Connects to `url`. Only a `tcps` robot (NAOqi 2.9) asks for a login: the password
/// comes from `QI_PASSWORD` (never from the command line), and the robot's certificate
/// must be the one whose fingerprint `QI_FINGERPRINT` gives (`sha256:HEX`; the
/// `fingerprint` example prints what a robot presents), so the password goes to that
/// robot only.
pub fn robot_session(url: &str) -> Result<Session, Box<dyn std::error::Error>> {
    let endpoint = Endpoint::parse(url)?;
    if !endpoint.tls {
        return Ok(Session::connect(
            &endpoint,
            None,
            &CertificateCheck::AcceptAny,
        )?);
    }
    let Ok(pin) = std::env::var("QI_FINGERPRINT") else {
        return Err(format!(
            "{endpoint}: set QI_FINGERPRINT=sha256:HEX to the robot's certificate (the fingerprint example prints what it presents), so the password goes to that robot only"
        )
        .into());
    };
    let check = CertificateCheck::Pinned(pin.parse()?);
    let credentials =
        Secret::from_file_or_env(None, "QI_PASSWORD")?.map(|password| endpoint.login(password));
    Ok(Session::connect(&endpoint, credentials.as_ref(), &check)?)
}
