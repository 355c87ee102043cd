//! Why a link does not come up, in words a user can act on: Zenoh says that a listener's
//! certificate was refused, or that the listener closed the link in answer to our
//! login, only at debug level and in its own terms. The bridge watches Zenoh's log
//! (`gesticulate_runtime::log::watch`) and names the cause in its own retry message.

use std::sync::Mutex;

/// What stopped the latest attempt to connect to an endpoint.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LinkProblem {
    /// The TLS handshake refused the listener's certificate (rustls' reason, such as
    /// `UnknownIssuer`): nothing of ours was sent over it.
    UntrustedCertificate { endpoint: String, reason: String },
    /// The listener closed the link in answer to our OpenSyn, the message that carries
    /// the user/password login: a refused login.
    LoginRefused { endpoint: String },
}

const CONNECT_FAILED: &str = "Unable to connect to configured peer ";

/// The problem a Zenoh log message reports, if it is one of those named here.
pub fn from_zenoh_message(message: &str) -> Option<LinkProblem> {
    let rest = &message[message.find(CONNECT_FAILED)? + CONNECT_FAILED.len()..];
    let (endpoint, cause) = rest.split_once('!')?;
    let endpoint = endpoint.to_string();
    if let Some(at) = cause.find("invalid peer certificate: ") {
        let reason = cause[at + "invalid peer certificate: ".len()..]
            .split(|c: char| c.is_whitespace() || c == ',')
            .next()
            .unwrap_or("")
            .to_string();
        return Some(LinkProblem::UntrustedCertificate { endpoint, reason });
    }
    if cause.contains("in response to an OpenSyn") {
        return Some(LinkProblem::LoginRefused { endpoint });
    }
    None
}

impl LinkProblem {
    pub fn endpoint(&self) -> &str {
        match self {
            LinkProblem::UntrustedCertificate { endpoint, .. }
            | LinkProblem::LoginRefused { endpoint } => endpoint,
        }
    }

    /// The cause, for the bridge's retry message; `root_ca` is the Zenoh config's
    /// `transport/link/tls/root_ca_certificate`, if set.
    pub fn explain(&self, root_ca: Option<&str>) -> String {
        match self {
            LinkProblem::UntrustedCertificate { reason, .. } => format!(
                "its TLS certificate is not trusted ({reason}) by {}; the link stops in the \
                 handshake, before any login is sent",
                root_ca.map_or_else(
                    || "the system's roots (no root_ca_certificate in the Zenoh config)".into(),
                    |f| format!("root_ca_certificate {f}")
                )
            ),
            LinkProblem::LoginRefused { .. } => "it refused the login (it closed the link in \
                 answer to our user/password): check transport/auth/usrpwd in the Zenoh config \
                 against the listener's dictionary"
                .to_string(),
        }
    }
}

static LATEST: Mutex<Option<LinkProblem>> = Mutex::new(None);

/// The watcher given to the logger: records the latest problem Zenoh reports.
pub fn watch_zenoh(_target: &str, message: &str) {
    if let Some(problem) = from_zenoh_message(message) {
        if let Ok(mut latest) = LATEST.lock() {
            *latest = Some(problem);
        }
    }
}

/// The latest problem reported, taken (so an old one is not repeated after a success).
pub fn take_latest() -> Option<LinkProblem> {
    LATEST.lock().ok()?.take()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zenohs_messages_name_the_endpoint_and_the_cause() {
        let cert = "Unable to connect to configured peer tls/127.0.0.1:17447! Can not create \
            a new TLS link bound to IpAddress(V4(Ipv4Addr([127, 0, 0, 1]))): invalid peer \
            certificate: UnknownIssuer at /src/unicast.rs:378.. Retry in 500ms.";
        assert_eq!(
            from_zenoh_message(cert),
            Some(LinkProblem::UntrustedCertificate {
                endpoint: "tls/127.0.0.1:17447".into(),
                reason: "UnknownIssuer".into()
            })
        );
        let login = "Unable to connect to configured peer tls/10.0.0.2:7447! Received a close \
            message (reason GENERIC) in response to an OpenSyn on: TransportLinkUnicast { .. }";
        let problem = from_zenoh_message(login).unwrap();
        assert_eq!(problem.endpoint(), "tls/10.0.0.2:7447");
        assert!(problem.explain(None).contains("refused the login"));
        assert_eq!(
            from_zenoh_message(
                "Unable to connect to configured peer tcp/1.2.3.4:5! Connection refused"
            ),
            None
        );
        assert_eq!(from_zenoh_message("Try to connect: tls/127.0.0.1:1"), None);
    }

    #[test]
    fn an_untrusted_certificate_names_the_ca_file() {
        let p = LinkProblem::UntrustedCertificate {
            endpoint: "tls/h:1".into(),
            reason: "UnknownIssuer".into(),
        };
        let text = p.explain(Some("/etc/ca.pem"));
        assert!(
            text.contains("not trusted (UnknownIssuer) by root_ca_certificate /etc/ca.pem"),
            "{text}"
        );
        assert!(p.explain(None).contains("system's roots"));
    }
}
