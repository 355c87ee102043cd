//! Skeletons from an external tracker as JSON datagrams over UDP (OpenNI/NiTE, a
//! MediaPipe script, another machine).
//!
//! # Schema
//!
//! One datagram is one skeleton, a UTF-8 JSON object:
//!
//! ```json
//! {
//!   "t": 12.345,
//!   "joints": {
//!     "head": [2.0, 0.0, 1.62],
//!     "neck": [2.0, 0.0, 1.45],
//!     "left_hand": [1.7, -0.25, 1.1],
//!     "right_hand": null
//!   },
//!   "confidence": { "head": 0.9 },
//!   "head_orientation": [0.1, -0.05, 0.0]
//! }
//! ```
//!
//! - `joints` (required): positions in metres in the skeleton frame (x away from the
//!   sensor, y to the sensor's left, z up; a person facing the sensor has their left side
//!   at negative y), keyed by the joint names of the skeleton CSV: `head`, `neck`,
//!   `torso`, `left_shoulder`, `left_elbow`, `left_hand`, `right_shoulder`, `right_elbow`,
//!   `right_hand`, `left_hip`, `left_knee`, `left_foot`, `right_hip`, `right_knee`,
//!   `right_foot` (left and right are the person's own). A joint left out or `null` is
//!   untracked; an empty object means no person in view.
//! - `confidence` (optional): per joint, in [0, 1]; 1 when not given. 0 makes the joint
//!   untracked.
//! - `t` (optional): the sender's time stamp (s), kept as the message's `source_time`
//!   (an `f32`). The capture time is when the datagram arrived.
//! - `head_orientation` (optional): yaw, pitch, roll in radians, yaw positive turning to
//!   the person's left.
//!
//! Unknown keys and unknown joint names are refused (a typo would otherwise silently
//! untrack a joint), and so is a datagram that cannot be a person seen by a sensor: a
//! joint more than [`MAX_JOINT_DISTANCE_M`] from the sensor or not finite, a confidence
//! outside [0, 1], a `t` that is not a finite `f32`, or more than [`MAX_DATAGRAM`]
//! bytes (refused whole, never parsed cut short). A refused datagram is skipped and
//! counted; the source keeps listening. Refusals are logged at most once a second
//! ([`REFUSAL_LOG_INTERVAL`]), with how many there were since the last line, so a
//! sender of garbage cannot fill the log.

use std::collections::BTreeMap;
use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use gesticulate_runtime::msg::Skeleton;
use gesticulate_runtime::skeleton::SkeletonJoint;

use super::allow::{sender_filter, AllowList};
use super::{Next, SkeletonSource, SourceFrame};

/// Largest datagram accepted (a full skeleton is about 1 KB).
pub const MAX_DATAGRAM: usize = 8192;

/// How far from the sensor a joint may be. Depth sensors (Kinect, OpenNI/NiTE) track
/// people up to 4.5–8 m away and MediaPipe's world coordinates are within a metre or two
/// of the hips; 20 m is well past any of them, and whatever is beyond it (1.2e29 m, an
/// overflowed float) is a broken sender, not a person.
pub const MAX_JOINT_DISTANCE_M: f32 = 20.0;

/// At most one log line about refused datagrams per this interval.
pub const REFUSAL_LOG_INTERVAL: Duration = Duration::from_secs(1);

#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Datagram {
    #[serde(default)]
    t: Option<f64>,
    joints: BTreeMap<String, Option<[f32; 3]>>,
    #[serde(default)]
    confidence: BTreeMap<String, f32>,
    #[serde(default)]
    head_orientation: Option<[f32; 3]>,
}

/// Why a datagram was refused.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum DatagramError {
    #[error("not a skeleton datagram: {0}")]
    Json(String),
    #[error("unknown joint `{0}` (joints are named as in the skeleton CSV, e.g. `left_hand`)")]
    UnknownJoint(String),
    #[error(
        "joint `{joint}` at {position:?} is not within {MAX_JOINT_DISTANCE_M} m of the sensor"
    )]
    ImplausiblePosition { joint: String, position: [f32; 3] },
    #[error("confidence {confidence} of joint `{joint}` is not in [0, 1]")]
    BadConfidence { joint: String, confidence: f32 },
    #[error("time stamp `t` {0} is not a finite number of seconds")]
    BadTime(f64),
    #[error("datagram of more than {MAX_DATAGRAM} bytes")]
    TooLarge,
    #[error("the sender is not on the --allow list")]
    NotAllowed,
}

/// Whether `p` can be a joint a sensor sees: finite and within [`MAX_JOINT_DISTANCE_M`].
fn plausible(p: [f32; 3]) -> bool {
    p.iter().all(|v| v.is_finite())
        && p.iter().map(|v| v * v).sum::<f32>() <= MAX_JOINT_DISTANCE_M * MAX_JOINT_DISTANCE_M
}

/// Parses one datagram into a skeleton (pixels and header unset).
pub fn parse_datagram(bytes: &[u8]) -> Result<Skeleton, DatagramError> {
    let d: Datagram =
        serde_json::from_slice(bytes).map_err(|e| DatagramError::Json(e.to_string()))?;
    let mut s = Skeleton::untracked();
    for (name, &confidence) in &d.confidence {
        SkeletonJoint::from_name(name).ok_or_else(|| DatagramError::UnknownJoint(name.clone()))?;
        if !(0.0..=1.0).contains(&confidence) {
            return Err(DatagramError::BadConfidence {
                joint: name.clone(),
                confidence,
            });
        }
    }
    let source_time = match d.t {
        // Finite as the f32 it is kept as: 1e300 s is finite only as an f64.
        Some(t) if !(t as f32).is_finite() => return Err(DatagramError::BadTime(t)),
        Some(t) => t as f32,
        None => f32::NAN,
    };
    for (name, position) in &d.joints {
        let joint = SkeletonJoint::from_name(name)
            .ok_or_else(|| DatagramError::UnknownJoint(name.clone()))?;
        if let Some(p) = *position {
            if !plausible(p) {
                return Err(DatagramError::ImplausiblePosition {
                    joint: name.clone(),
                    position: p,
                });
            }
        }
        let confidence = d.confidence.get(name).copied().unwrap_or(1.0);
        s.set_joint(joint, *position, confidence);
    }
    s.tracked = u8::from(s.confidence.iter().any(|&c| c > 0.0));
    if let Some(o) = d.head_orientation {
        if o.iter().all(|v| v.is_finite()) {
            s.head_orientation = o;
        }
    }
    s.source_time = source_time;
    Ok(s)
}

/// Decides when refused datagrams are logged: the first at once, then at most one line
/// per interval, each with the count of refusals since the previous line. Pure: the
/// caller passes the time.
#[derive(Debug)]
pub struct RefusalLog {
    interval: Duration,
    last_line: Option<Instant>,
    unlogged: u64,
}

impl RefusalLog {
    pub fn new(interval: Duration) -> Self {
        Self {
            interval,
            last_line: None,
            unlogged: 0,
        }
    }

    fn due(&self, now: Instant) -> bool {
        self.last_line
            .is_none_or(|last| now.saturating_duration_since(last) >= self.interval)
    }

    fn take(&mut self, now: Instant) -> u64 {
        self.last_line = Some(now);
        std::mem::take(&mut self.unlogged)
    }

    /// Counts one refusal at `now`; `Some(n)` when a line is due now, `n` the refusals
    /// it reports (this one included).
    pub fn refused(&mut self, now: Instant) -> Option<u64> {
        self.unlogged += 1;
        self.due(now).then(|| self.take(now))
    }

    /// `Some(n)` when refusals are still unlogged and a line is due (for a quiet moment
    /// after a burst, so its count is not held back until the next refusal).
    pub fn flush(&mut self, now: Instant) -> Option<u64> {
        (self.unlogged > 0 && self.due(now)).then(|| self.take(now))
    }
}

/// Listens for skeleton datagrams.
pub struct UdpSource {
    socket: UdpSocket,
    /// One byte more than [`MAX_DATAGRAM`]: a datagram that fills it was longer than the
    /// limit (the kernel cut it) and is refused rather than parsed cut short.
    buf: Vec<u8>,
    refused: u64,
    log: RefusalLog,
    /// The latest refusal, for the next log line.
    latest: Option<(SocketAddr, DatagramError)>,
    /// The senders taken (`None`: anyone, on a loopback listener).
    senders: Option<AllowList>,
}

impl UdpSource {
    /// Binds `listen`, taking datagrams only from `allow` (which an address other than
    /// loopback requires, see [`sender_filter`]); `poll` is how long one `next_frame` waits
    /// for a datagram.
    pub fn bind(listen: SocketAddr, allow: &AllowList, poll: Duration) -> anyhow::Result<Self> {
        let senders = sender_filter(listen, allow)?;
        let socket = UdpSocket::bind(listen)
            .map_err(|e| anyhow::anyhow!("cannot listen for skeletons on udp://{listen}: {e}"))?;
        socket.set_read_timeout(Some(poll.max(Duration::from_millis(1))))?;
        Ok(Self {
            socket,
            buf: vec![0; MAX_DATAGRAM + 1],
            refused: 0,
            log: RefusalLog::new(REFUSAL_LOG_INTERVAL),
            latest: None,
            senders,
        })
    }

    /// The address actually bound (port 0 picks a free one).
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// Datagrams refused so far.
    pub fn refused(&self) -> u64 {
        self.refused
    }

    fn refuse(&mut self, from: SocketAddr, e: DatagramError) {
        self.refused += 1;
        self.latest = Some((from, e));
        if let Some(n) = self.log.refused(Instant::now()) {
            self.log_refusals(n);
        }
    }

    fn log_refusals(&mut self, n: u64) {
        if let Some((from, e)) = &self.latest {
            if n == 1 {
                tracing::warn!("refused a datagram from {from}: {e}");
            } else {
                tracing::warn!(
                    "refused {n} datagrams since the last warning; the latest from {from}: {e}"
                );
            }
        }
    }
}

impl SkeletonSource for UdpSource {
    fn next_frame(&mut self) -> anyhow::Result<Next> {
        match self.socket.recv_from(&mut self.buf) {
            Ok((n, from)) => {
                let allowed = self.senders.as_ref().is_none_or(|a| a.allows(from.ip()));
                let parsed = if !allowed {
                    Err(DatagramError::NotAllowed)
                } else if n > MAX_DATAGRAM {
                    Err(DatagramError::TooLarge)
                } else {
                    parse_datagram(&self.buf[..n])
                };
                match parsed {
                    Ok(skeleton) => Ok(Next::Frame(SourceFrame {
                        skeleton,
                        due_s: None,
                        hands: None,
                    })),
                    Err(e) => {
                        self.refuse(from, e);
                        Ok(Next::Idle)
                    }
                }
            }
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock
                        | std::io::ErrorKind::TimedOut
                        | std::io::ErrorKind::Interrupted
                ) =>
            {
                if let Some(n) = self.log.flush(Instant::now()) {
                    self.log_refusals(n);
                }
                Ok(Next::Idle)
            }
            Err(e) => Err(anyhow::anyhow!("receiving skeleton datagrams: {e}")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A source on a free loopback port taking `allow`'s senders.
    fn on_loopback(allow: &AllowList) -> UdpSource {
        UdpSource::bind(
            "127.0.0.1:0".parse().unwrap(),
            allow,
            Duration::from_millis(200),
        )
        .unwrap()
    }

    #[test]
    fn parses_the_documented_example() {
        let text = br#"{"t": 12.345, "joints": {"head": [2.0, 0.0, 1.62], "neck": [2.0, 0.0, 1.45],
            "left_hand": [1.7, -0.25, 1.1], "right_hand": null},
            "confidence": {"head": 0.9}, "head_orientation": [0.1, -0.05, 0.0]}"#;
        let s = parse_datagram(text).unwrap();
        assert_eq!(s.tracked, 1);
        assert_eq!(s.joint(SkeletonJoint::Head), Some([2.0, 0.0, 1.62]));
        assert_eq!(s.confidence[SkeletonJoint::Head.index()], 0.9);
        assert_eq!(s.joint(SkeletonJoint::RightHand), None);
        assert_eq!(s.joint(SkeletonJoint::Torso), None);
        assert_eq!(s.head_orientation(), Some([0.1, -0.05, 0.0]));
        assert_eq!(s.source_time, 12.345);
    }

    #[test]
    fn refuses_typos_and_garbage() {
        assert_eq!(
            parse_datagram(br#"{"joints": {"lefthand": [1, 0, 1]}}"#),
            Err(DatagramError::UnknownJoint("lefthand".into()))
        );
        assert!(matches!(
            parse_datagram(br#"{"joints": {}, "extra": 1}"#),
            Err(DatagramError::Json(_))
        ));
        assert!(matches!(
            parse_datagram(b"\xff\x00"),
            Err(DatagramError::Json(_))
        ));
        let empty = parse_datagram(br#"{"joints": {}}"#).unwrap();
        assert_eq!(empty.tracked, 0);
    }

    #[test]
    fn implausible_positions_times_and_confidences_are_refused() {
        let refused = |text: &str| parse_datagram(text.as_bytes()).unwrap_err();
        assert!(matches!(
            refused(r#"{"joints": {"head": [1.2e29, 0, 1.6]}}"#),
            DatagramError::ImplausiblePosition { .. }
        ));
        // 1e39 overflows an f32 to infinity.
        assert!(matches!(
            refused(r#"{"joints": {"head": [1e39, 0, 1.6]}}"#),
            DatagramError::ImplausiblePosition { .. }
        ));
        assert!(matches!(
            refused(r#"{"joints": {"head": [15, 15, 1.6]}}"#),
            DatagramError::ImplausiblePosition { .. }
        ));
        assert!(matches!(
            refused(r#"{"t": 1e300, "joints": {}}"#),
            DatagramError::BadTime(_)
        ));
        for c in ["1.5", "-0.1", "1e39"] {
            let text =
                format!(r#"{{"joints": {{"head": [2, 0, 1.6]}}, "confidence": {{"head": {c}}}}}"#);
            assert!(
                matches!(refused(&text), DatagramError::BadConfidence { .. }),
                "{c}"
            );
        }
        // At the bounds: still a person.
        let s = parse_datagram(
            br#"{"t": 1.7e9, "joints": {"head": [19.9, 0, 1.6], "neck": null},
                "confidence": {"head": 1, "neck": 0}}"#,
        )
        .unwrap();
        assert_eq!(s.joint(SkeletonJoint::Head), Some([19.9, 0.0, 1.6]));
        assert_eq!(s.tracked, 1);
    }

    #[test]
    fn refusals_are_logged_at_most_once_an_interval_with_their_count() {
        let t0 = Instant::now();
        let at = |ms: u64| t0 + Duration::from_millis(ms);
        let mut log = RefusalLog::new(Duration::from_secs(1));
        assert_eq!(log.flush(at(0)), None);
        assert_eq!(log.refused(at(0)), Some(1));
        // 4,170 in the next second: no line...
        for i in 0..4170 {
            assert_eq!(log.refused(at(1 + i * 999 / 4170)), None);
        }
        assert_eq!(log.flush(at(999)), None);
        // ...then one line with all of them.
        assert_eq!(log.flush(at(1000)), Some(4170));
        assert_eq!(log.flush(at(5000)), None);
        assert_eq!(log.refused(at(5000)), Some(1));
        assert_eq!(log.refused(at(5500)), None);
        assert_eq!(log.refused(at(6000)), Some(2));
        // A clock that steps back is not a reason to log more.
        assert_eq!(log.refused(at(5999)), None);
    }

    /// Random bytes, datagrams over the limit (cut by the kernel to the buffer) and
    /// implausible skeletons: all refused and counted, none published, and the source
    /// still receives the good datagram after them.
    #[test]
    fn hostile_datagrams_are_refused_and_the_source_keeps_running() {
        let mut src = on_loopback(&AllowList::default());
        let addr = src.local_addr().unwrap();
        let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut random_bytes = |n: usize| -> Vec<u8> {
            (0..n)
                .map(|_| {
                    state ^= state << 13;
                    state ^= state >> 7;
                    state ^= state << 17;
                    state as u8
                })
                .collect()
        };
        let good = br#"{"joints": {"torso": [2.5, 0.1, 1.1]}}"#;
        // A valid skeleton padded past the limit: whole it would parse; it must not be
        // parsed at all, neither whole nor cut.
        let mut oversized = br#"{"joints": {"torso": [2.5, 0.1, 1.1]}}"#.to_vec();
        oversized.resize(MAX_DATAGRAM + 1, b' ');
        let mut huge = good.to_vec();
        huge.resize(60_000, b' ');
        let mut hostile: Vec<Vec<u8>> = (0..20).map(|i| random_bytes(1 + i * 97)).collect();
        hostile.push(oversized);
        hostile.push(huge);
        hostile.push(br#"{"joints": {"head": [1.2e29, 0, 1.6]}}"#.to_vec());
        hostile.push(br#"{"joints": {"head": [2, 0, 1.6]}, "confidence": {"head": 7}}"#.to_vec());
        hostile.push(br#"{"t": 1e300, "joints": {"head": [2, 0, 1.6]}}"#.to_vec());
        // One at a time, so the socket's receive buffer never overflows and drops one.
        for (i, d) in hostile.iter().enumerate() {
            tx.send_to(d, addr).unwrap();
            assert!(
                matches!(src.next_frame().unwrap(), Next::Idle),
                "hostile datagram {i} was published"
            );
        }
        tx.send_to(good, addr).unwrap();
        assert_eq!(src.refused(), hostile.len() as u64);
        match src.next_frame().unwrap() {
            Next::Frame(f) => assert_eq!(
                f.skeleton.joint(SkeletonJoint::Torso),
                Some([2.5, 0.1, 1.1])
            ),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_datagram_of_exactly_the_limit_is_read_whole() {
        let mut src = on_loopback(&AllowList::default());
        let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
        let mut d = br#"{"joints": {"torso": [2.5, 0.1, 1.1]}}"#.to_vec();
        d.resize(MAX_DATAGRAM, b' ');
        tx.send_to(&d, src.local_addr().unwrap()).unwrap();
        assert!(matches!(src.next_frame().unwrap(), Next::Frame(_)));
    }

    #[test]
    fn receives_over_a_real_socket() {
        let mut src = on_loopback(&AllowList::default());
        let addr = src.local_addr().unwrap();
        let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
        tx.send_to(b"nonsense", addr).unwrap();
        tx.send_to(br#"{"joints": {"torso": [2.5, 0.1, 1.1]}}"#, addr)
            .unwrap();
        assert!(matches!(src.next_frame().unwrap(), Next::Idle));
        assert_eq!(src.refused(), 1);
        match src.next_frame().unwrap() {
            Next::Frame(f) => {
                assert_eq!(
                    f.skeleton.joint(SkeletonJoint::Torso),
                    Some([2.5, 0.1, 1.1])
                );
                assert!(f.due_s.is_none());
            }
            other => panic!("{other:?}"),
        }
        assert!(matches!(src.next_frame().unwrap(), Next::Idle));
    }

    #[test]
    fn a_sender_not_allowed_is_refused_and_counted() {
        // Two loopback senders: 127.0.0.2 is allowed, 127.0.0.1 is not.
        let allow = AllowList::parse(&["127.0.0.2"]).unwrap();
        let mut src = on_loopback(&allow);
        let addr = src.local_addr().unwrap();
        let good = br#"{"joints": {"torso": [2.5, 0.1, 1.1]}}"#;
        let stranger = UdpSocket::bind("127.0.0.1:0").unwrap();
        stranger.send_to(good, addr).unwrap();
        assert!(matches!(src.next_frame().unwrap(), Next::Idle));
        assert_eq!(src.refused(), 1);
        let friend = UdpSocket::bind("127.0.0.2:0").unwrap();
        friend.send_to(good, addr).unwrap();
        assert!(matches!(src.next_frame().unwrap(), Next::Frame(_)));
        assert_eq!(src.refused(), 1);
    }

    #[test]
    fn a_listener_beyond_loopback_needs_an_allow_list() {
        let e = UdpSource::bind(
            "0.0.0.0:0".parse().unwrap(),
            &AllowList::default(),
            Duration::from_millis(10),
        )
        .err()
        .expect("refused");
        assert!(e.to_string().contains("--allow"), "{e}");
        assert!(UdpSource::bind(
            "0.0.0.0:0".parse().unwrap(),
            &AllowList::parse(&["127.0.0.1"]).unwrap(),
            Duration::from_millis(10),
        )
        .is_ok());
    }
}
