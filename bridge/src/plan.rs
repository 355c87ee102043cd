//! What a bridge is asked to do, checked before anything opens: which services cross and
//! how each is delivered, the Zenoh keys, the endpoints, and the rule that a listener on
//! the network needs TLS and a login (or `--insecure` said out loud).

use std::net::IpAddr;
use std::time::Duration;

use gesticulate_runtime::services;

/// A service a bridge can carry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Bridged {
    Skeleton,
    Camera,
    Hands,
    Pose,
    Robot,
    Units,
    Speech,
}

/// How a service crosses the link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Crossing {
    /// Control paths: express, dropped under congestion, the newest wins on arrival.
    Newest,
    /// Camera frames: the newest, and only while a remote reader exists.
    Frames,
    /// Robot commands and utterance events: nothing dropped on the way.
    Reliable,
    /// Request/response as a Zenoh query: every request answered, or a clear error.
    Query,
}

impl Bridged {
    pub const ALL: [Bridged; 7] = [
        Bridged::Skeleton,
        Bridged::Camera,
        Bridged::Hands,
        Bridged::Pose,
        Bridged::Robot,
        Bridged::Units,
        Bridged::Speech,
    ];

    /// The service's own name on the bus.
    pub const fn name(self) -> &'static str {
        match self {
            Bridged::Skeleton => services::SKELETON.name,
            Bridged::Camera => services::CAMERA,
            Bridged::Hands => services::HANDS.name,
            Bridged::Pose => services::POSE.name,
            Bridged::Robot => services::ROBOT.name,
            Bridged::Units => services::UNITS,
            Bridged::Speech => services::SPEECH,
        }
    }

    pub const fn crossing(self) -> Crossing {
        match self {
            Bridged::Skeleton | Bridged::Hands | Bridged::Pose => Crossing::Newest,
            Bridged::Camera => Crossing::Frames,
            Bridged::Robot => Crossing::Reliable,
            Bridged::Units | Bridged::Speech => Crossing::Query,
        }
    }

    /// Looks a service up by its full name (`gesticulate/pose`) or its last part.
    pub fn resolve(name: &str) -> Result<Bridged, PlanError> {
        let full = if name.contains('/') {
            name.to_string()
        } else {
            format!("gesticulate/{name}")
        };
        Self::ALL
            .into_iter()
            .find(|s| s.name() == full)
            .ok_or_else(|| PlanError::UnknownService {
                name: name.to_string(),
                known: Self::ALL.map(Bridged::name).join(", "),
            })
    }
}

/// What is wrong with a bridge's arguments or config.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PlanError {
    #[error("unknown service `{name}` to bridge; known: {known}")]
    UnknownService { name: String, known: String },
    #[error("nothing to bridge: give --export SERVICE or --import SERVICE")]
    Nothing,
    #[error("`{0}` is both exported and imported: this bridge would send back what it brings in")]
    BothWays(&'static str),
    #[error(
        "namespace `{0}` must be one or more `/`-separated parts of letters, digits, `_` and `-`"
    )]
    Namespace(String),
    #[error("endpoint `{0}` is not PROTOCOL/HOST:PORT (tcp/10.0.0.5:7447, tls/robot.local:7447)")]
    Endpoint(String),
    #[error("endpoint `{0}`: only tcp/ and tls/ are built in")]
    Protocol(String),
    #[error("--camera-jpeg {0}: the quality is 1 to 100")]
    JpegQuality(u8),
    #[error("--listen {endpoint} is not loopback: a listener on the network needs {missing} in --zenoh-config, or --insecure")]
    Insecure { endpoint: String, missing: String },
    #[error("{what} must be more than 0 ms")]
    ZeroDuration { what: &'static str },
}

/// A Zenoh endpoint as the bridge checks it: its protocol and host.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Endpoint {
    /// As given, handed to Zenoh unchanged.
    pub text: String,
    pub protocol: String,
    pub host: String,
}

impl Endpoint {
    pub fn parse(text: &str) -> Result<Endpoint, PlanError> {
        let bad = || PlanError::Endpoint(text.to_string());
        // Zenoh's metadata (`?iface=..`) and config (`#..`) follow the address.
        let address = text.split(['?', '#']).next().unwrap_or_default();
        let (protocol, locator) = address.split_once('/').ok_or_else(bad)?;
        let (host, port) = locator.rsplit_once(':').ok_or_else(bad)?;
        let host = host.trim_start_matches('[').trim_end_matches(']');
        if host.is_empty() || port.parse::<u16>().is_err() {
            return Err(bad());
        }
        if !matches!(protocol, "tcp" | "tls") {
            return Err(PlanError::Protocol(text.to_string()));
        }
        Ok(Endpoint {
            text: text.to_string(),
            protocol: protocol.to_string(),
            host: host.to_string(),
        })
    }

    /// Only this host can reach it.
    pub fn is_loopback(&self) -> bool {
        self.host == "localhost" || self.host.parse::<IpAddr>().is_ok_and(|ip| ip.is_loopback())
    }
}

/// What the Zenoh config file provides towards a secure listener.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ZenohSecurity {
    /// `transport/link/tls/listen_certificate` and `listen_private_key` are set.
    pub tls_certificate: bool,
    /// `transport/auth/usrpwd` has a user and password, or a dictionary file.
    pub login: bool,
}

/// Everything a bridge was asked, before it is checked.
#[derive(Debug, Clone, Default)]
pub struct Request {
    pub export: Vec<String>,
    pub import: Vec<String>,
    pub listen: Vec<String>,
    pub connect: Vec<String>,
    pub namespace: String,
    pub scout: bool,
    pub insecure: bool,
    pub camera_jpeg: Option<u8>,
    pub stale_after_ms: u64,
    pub request_timeout_ms: u64,
}

/// A checked bridge: what it carries, where it listens and connects.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Plan {
    pub exports: Vec<Bridged>,
    pub imports: Vec<Bridged>,
    pub namespace: String,
    pub listen: Vec<Endpoint>,
    pub connect: Vec<Endpoint>,
    pub scout: bool,
    /// JPEG quality of camera frames on the wire; `None` sends them raw.
    pub camera_jpeg: Option<u8>,
    /// Samples longer than this on their way are dropped, never published late.
    pub stale_after: Duration,
    /// How long a request crossing the link waits for its remote server.
    pub request_timeout: Duration,
    /// `gesticulate/stop` crosses both ways: whenever robot events do (one side runs the
    /// robot), so a stop on either host stops every sink of both graphs.
    pub carries_stop: bool,
}

/// Quality of camera frames on a link that leaves this host, unless told otherwise.
pub const DEFAULT_NETWORK_JPEG: u8 = 80;

fn services(names: &[String]) -> Result<Vec<Bridged>, PlanError> {
    let mut out = names
        .iter()
        .map(|n| Bridged::resolve(n))
        .collect::<Result<Vec<_>, _>>()?;
    out.sort();
    out.dedup();
    Ok(out)
}

fn valid_namespace(ns: &str) -> bool {
    !ns.is_empty()
        && ns.split('/').all(|part| {
            !part.is_empty()
                && part
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        })
}

/// The Zenoh key of `service` in `namespace`: `<namespace>/<service>`.
pub fn key(namespace: &str, service: Bridged) -> String {
    format!("{namespace}/{}", service.name())
}

/// The Zenoh key of `gesticulate/stop` in `namespace`.
pub fn stop_key(namespace: &str) -> String {
    format!("{namespace}/{}", services::STOP)
}

/// Where the bridges of `namespace` answer the handshake, one key per graph.
pub fn hello_key(namespace: &str, graph: Option<u64>) -> String {
    match graph {
        Some(g) => format!("{namespace}/gesticulate/bridge/hello/{g:016x}"),
        None => format!("{namespace}/gesticulate/bridge/hello/*"),
    }
}

/// Checks `request` against the Zenoh config's security settings.
pub fn plan(request: &Request, security: ZenohSecurity) -> Result<Plan, PlanError> {
    let exports = services(&request.export)?;
    let imports = services(&request.import)?;
    if exports.is_empty() && imports.is_empty() {
        return Err(PlanError::Nothing);
    }
    if let Some(both) = exports.iter().find(|s| imports.contains(s)) {
        return Err(PlanError::BothWays(both.name()));
    }
    if !valid_namespace(&request.namespace) {
        return Err(PlanError::Namespace(request.namespace.clone()));
    }
    let endpoints = |list: &[String]| {
        list.iter()
            .map(|e| Endpoint::parse(e))
            .collect::<Result<Vec<_>, _>>()
    };
    let listen = endpoints(&request.listen)?;
    let connect = endpoints(&request.connect)?;
    if !request.insecure {
        for e in listen.iter().filter(|e| !e.is_loopback()) {
            let mut missing = Vec::new();
            if e.protocol != "tls" {
                missing.push("a tls/ endpoint");
            }
            if !security.tls_certificate {
                missing.push("TLS (transport/link/tls listen_certificate and listen_private_key)");
            }
            if !security.login {
                missing.push("a login (transport/auth/usrpwd)");
            }
            if !missing.is_empty() {
                return Err(PlanError::Insecure {
                    endpoint: e.text.clone(),
                    missing: missing.join(" and "),
                });
            }
        }
    }
    let camera_jpeg = match request.camera_jpeg {
        Some(q) if !(1..=100).contains(&q) => return Err(PlanError::JpegQuality(q)),
        Some(q) => Some(q),
        None => listen
            .iter()
            .chain(&connect)
            .any(|e| !e.is_loopback())
            .then_some(DEFAULT_NETWORK_JPEG),
    };
    let millis = |what, ms: u64| match ms {
        0 => Err(PlanError::ZeroDuration { what }),
        ms => Ok(Duration::from_millis(ms)),
    };
    let carries_stop = exports.contains(&Bridged::Robot) || imports.contains(&Bridged::Robot);
    Ok(Plan {
        carries_stop,
        exports,
        imports,
        namespace: request.namespace.clone(),
        listen,
        connect,
        scout: request.scout,
        camera_jpeg,
        stale_after: millis("stale_after_ms", request.stale_after_ms)?,
        request_timeout: millis("request_timeout_ms", request.request_timeout_ms)?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn request(export: &[&str], import: &[&str]) -> Request {
        Request {
            export: export.iter().map(|s| s.to_string()).collect(),
            import: import.iter().map(|s| s.to_string()).collect(),
            namespace: "default".into(),
            stale_after_ms: 500,
            request_timeout_ms: 5_000,
            ..Default::default()
        }
    }

    #[test]
    fn services_resolve_by_either_name_and_unknown_ones_are_named() {
        assert_eq!(Bridged::resolve("pose").unwrap(), Bridged::Pose);
        assert_eq!(
            Bridged::resolve("gesticulate/units").unwrap(),
            Bridged::Units
        );
        let e = Bridged::resolve("psoe").unwrap_err().to_string();
        assert!(
            e.contains("`psoe`") && e.contains("gesticulate/speech"),
            "{e}"
        );
        assert_eq!(Bridged::Units.crossing(), Crossing::Query);
        assert_eq!(Bridged::Robot.crossing(), Crossing::Reliable);
        assert_eq!(
            key("lab/robot1", Bridged::Pose),
            "lab/robot1/gesticulate/pose"
        );
        assert_eq!(
            hello_key("default", Some(255)),
            "default/gesticulate/bridge/hello/00000000000000ff"
        );
    }

    #[test]
    fn a_plan_carries_something_one_way_in_a_valid_namespace() {
        let p = plan(
            &request(&["skeleton", "pose", "pose"], &["units"]),
            ZenohSecurity::default(),
        )
        .unwrap();
        assert_eq!(p.exports, [Bridged::Skeleton, Bridged::Pose]);
        assert_eq!(p.camera_jpeg, None);
        assert!(!p.carries_stop, "no robot events, no stop");
        for (export, import) in [(&["robot"][..], &[][..]), (&[], &["robot"])] {
            let p = plan(&request(export, import), ZenohSecurity::default()).unwrap();
            assert!(p.carries_stop, "the stop goes with robot events");
        }
        assert_eq!(
            plan(&request(&[], &[]), ZenohSecurity::default()),
            Err(PlanError::Nothing)
        );
        assert_eq!(
            plan(
                &request(&["pose"], &["gesticulate/pose"]),
                ZenohSecurity::default()
            ),
            Err(PlanError::BothWays("gesticulate/pose"))
        );
        for bad in ["", "a//b", "a/*", "sp ace", "/a"] {
            let mut r = request(&["pose"], &[]);
            r.namespace = bad.into();
            assert!(
                matches!(
                    plan(&r, ZenohSecurity::default()),
                    Err(PlanError::Namespace(_))
                ),
                "{bad}"
            );
        }
        let mut r = request(&["pose"], &[]);
        r.namespace = "lab/robot-1".into();
        assert!(plan(&r, ZenohSecurity::default()).is_ok());
    }

    #[test]
    fn endpoints_are_checked_and_loopback_is_told_apart() {
        let e = Endpoint::parse("tcp/127.0.0.1:7447").unwrap();
        assert!(e.is_loopback());
        assert!(Endpoint::parse("tcp/[::1]:7447").unwrap().is_loopback());
        assert!(Endpoint::parse("tls/localhost:7447").unwrap().is_loopback());
        assert!(!Endpoint::parse("tcp/0.0.0.0:7447").unwrap().is_loopback());
        assert!(!Endpoint::parse("tcp/10.0.0.5:7447?iface=eth0")
            .unwrap()
            .is_loopback());
        assert!(matches!(
            Endpoint::parse("127.0.0.1:7447"),
            Err(PlanError::Endpoint(_))
        ));
        assert!(matches!(
            Endpoint::parse("tcp/127.0.0.1:port"),
            Err(PlanError::Endpoint(_))
        ));
        assert!(matches!(
            Endpoint::parse("udp/127.0.0.1:7447"),
            Err(PlanError::Protocol(_))
        ));
    }

    #[test]
    fn a_network_listener_needs_tls_and_a_login_or_insecure() {
        let mut r = request(&["pose"], &[]);
        r.listen = vec!["tcp/0.0.0.0:7447".into()];
        let e = plan(&r, ZenohSecurity::default()).unwrap_err().to_string();
        assert!(
            e.contains("tcp/0.0.0.0:7447") && e.contains("TLS") && e.contains("login"),
            "{e}"
        );
        r.listen = vec!["tls/0.0.0.0:7447".into()];
        let tls_only = ZenohSecurity {
            tls_certificate: true,
            login: false,
        };
        let e = plan(&r, tls_only).unwrap_err().to_string();
        assert!(e.contains("login") && !e.contains("TLS ("), "{e}");
        let secure = ZenohSecurity {
            tls_certificate: true,
            login: true,
        };
        let p = plan(&r, secure).unwrap();
        // Frames leaving the host go as JPEG unless told otherwise.
        assert_eq!(p.camera_jpeg, Some(DEFAULT_NETWORK_JPEG));
        r.listen = vec!["tcp/0.0.0.0:7447".into()];
        r.insecure = true;
        r.camera_jpeg = Some(50);
        assert_eq!(
            plan(&r, ZenohSecurity::default()).unwrap().camera_jpeg,
            Some(50)
        );
        r.camera_jpeg = Some(0);
        assert_eq!(
            plan(&r, ZenohSecurity::default()),
            Err(PlanError::JpegQuality(0))
        );
        // Connecting out needs no listener rule; loopback listeners none either.
        let mut r = request(&["pose"], &[]);
        r.listen = vec!["tcp/127.0.0.1:7447".into()];
        r.connect = vec!["tcp/10.0.0.5:7447".into()];
        assert!(plan(&r, ZenohSecurity::default()).is_ok());
    }
}
