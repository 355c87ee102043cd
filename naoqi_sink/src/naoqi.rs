//! The real Pepper: [`Robot`] over the qi protocol ([`gesticulate_qi`]).
//!
//! A whole utterance's trajectory is one ALMotion `angleInterpolation` (names, one angle
//! list and one time list per joint, absolute), and speech one ALTextToSpeech `say`; both
//! block on the robot until done, so both are sent without waiting and their replies are
//! collected by the connection's reader thread (`say`'s reply is [`Robot::speech_done`]).
//! Imitation streams `setAngles`. NAOqi's own speaking gestures (ALSpeakingMovement) and
//! Autonomous Life are switched off in [`Robot::prepare`] and put back in
//! [`Robot::release`]; what they were is kept in the sink's state file
//! ([`crate::persist`]) before the first change, so that a sink restarted after a crash
//! puts back the robot's own settings, not the "disabled" the dead one left. A lost
//! connection is re-opened on the next call (and the preparation redone).
//!
//! A speech a dead sink started ([`Robot::resume_speech`]) is followed through ALMemory's
//! `ALTextToSpeech/TextDone` (0 while the robot speaks), read at most every
//! `SPEECH_POLL_NS`; a robot without ALMemory is taken to speak until the expected end.
//!
//! Over `tcps` the robot's certificate is checked inside the TLS handshake, before the
//! password is sent: pinned (`--robot-fingerprint`) or trusted on first use
//! ([`crate::known_robots`]). While prepared, the joints are read back at 5 Hz on the
//! same connection without waiting, and a robot that stops short of what it was sent (a
//! NAOqi reflex) is logged once per event ([`crate::readback`]).
//!
//! The voice's bookmarks (`\mrk=N\`, which the sink puts before the words) are followed
//! through ALMemory's `ALTextToSpeech/CurrentBookMark`, subscribed to on each link as
//! NAOqi's own clients do ([`Session::subscribe`]); each event is taken at the next
//! [`Robot::tick`] and stamped with the sink's clock ([`Robot::voice_marks`]). A robot
//! whose ALMemory will not subscribe is driven without them, on the plan.
//!
//! With `dry_run` the robot is connected and its pose read, but nothing that moves it is
//! sent: each command is logged instead, and speech counts as done when the trajectory
//! it goes with would have ended (by the sink's clock, from [`Robot::tick`]).

use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use gesticulate_runtime::pepper::JOINT_NAMES;
use gesticulate_runtime::PEPPER_JOINTS;

use crate::known_robots::{self, TrustOnFirstUse};
use crate::persist::{RobotOriginals, StateFile};
use crate::readback::{FollowEvent, Readback, Tolerances, READBACK_INTERVAL_NS};
use crate::robot::{Robot, RobotError, SimulatedSpeech, Trajectory, VoiceMark};
use gesticulate_qi::auth::Credentials;
use gesticulate_qi::session::CALL_TIMEOUT;
use gesticulate_qi::{
    CertificateCheck, Endpoint, Fingerprint, PendingCall, QiError, Secret, ServiceProxy, Session,
    Signature, Subscription, Value,
};

/// `wakeUp` may take a few seconds on the robot.
const WAKE_UP_TIMEOUT: Duration = Duration::from_secs(30);
/// Streamed `setAngles` replies not yet seen before the next one waits for the oldest.
const MAX_POSES_IN_FLIGHT: usize = 32;
/// How often a resumed speech asks ALMemory whether the robot still speaks.
const SPEECH_POLL_NS: u64 = 200_000_000;
/// ALMemory's key for "the last text is done" (1) or "a text is being said" (0).
const TEXT_DONE_KEY: &str = "ALTextToSpeech/TextDone";
/// ALMemory's key for the last bookmark (`\mrk=N\`) the voice reached.
const BOOKMARK_KEY: &str = "ALTextToSpeech/CurrentBookMark";

/// Environment variable the robot's password is read from.
pub const PASSWORD_ENV: &str = "GESTICULATE_ROBOT_PASSWORD";

/// What the sink is given to reach a `tcps` robot safely: where the password is, and
/// which certificate is the robot's (see [`crate::known_robots`]).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RobotAccess {
    /// The password's file (else the environment variable [`PASSWORD_ENV`]).
    pub password_file: Option<PathBuf>,
    /// The known_robots file (else [`known_robots::default_path_from_env`]).
    pub known_robots: Option<PathBuf>,
    /// The one certificate accepted (then known_robots is neither read nor written).
    pub robot_fingerprint: Option<Fingerprint>,
}

impl RobotAccess {
    /// How a `tcps` robot's certificate is checked: the pinned fingerprint, or trust on
    /// first use in known_robots.
    pub fn certificate_check(&self, endpoint: &Endpoint) -> Result<CertificateCheck, RobotError> {
        if let Some(pin) = self.robot_fingerprint {
            return Ok(CertificateCheck::Pinned(pin));
        }
        let file = match &self.known_robots {
            Some(f) => f.clone(),
            None => known_robots::default_path_from_env()
                .map_err(|e| RobotError::Other(e.to_string()))?,
        };
        Ok(CertificateCheck::Policy(Arc::new(TrustOnFirstUse::new(
            file, endpoint,
        ))))
    }
}

/// How to reach the robot.
#[derive(Debug, Clone)]
pub struct NaoqiOptions {
    /// `tcp://HOST:9559` or `tcps://[USER@]HOST:9503`.
    pub url: String,
    /// The password for `tcps` (see [`Secret::from_file_or_env`]).
    pub password: Option<Secret>,
    /// Connect and read, never move.
    pub dry_run: bool,
    /// Which certificate a `tcps` robot must present before the password is sent
    /// ([`RobotAccess::certificate_check`]); a `tcp` robot has none.
    pub certificate: CertificateCheck,
}

impl NaoqiOptions {
    /// Options for `url`: when it is `tcps`, the password read from `access`'s file or the
    /// environment variable [`PASSWORD_ENV`], and the certificate checked as `access` says.
    pub fn new(url: &str, access: &RobotAccess, dry_run: bool) -> Result<NaoqiOptions, RobotError> {
        let endpoint = Endpoint::parse(url).map_err(robot_error)?;
        let (password, certificate) = if endpoint.tls {
            (
                Secret::from_file_or_env(access.password_file.as_deref(), PASSWORD_ENV)?,
                access.certificate_check(&endpoint)?,
            )
        } else {
            (None, CertificateCheck::AcceptAny)
        };
        Ok(NaoqiOptions {
            url: url.to_string(),
            password,
            dry_run,
            certificate,
        })
    }
}

/// The services the sink uses.
struct Link {
    // Kept for the connection's lifetime; the proxies share its connection.
    _session: Session,
    motion: ServiceProxy,
    speech: ServiceProxy,
    speaking_movement: Option<ServiceProxy>,
    autonomous_life: Option<ServiceProxy>,
    memory: Option<ServiceProxy>,
    /// The voice's bookmarks (none: ALMemory would not subscribe, or is not there).
    bookmarks: Option<Subscription>,
}

impl Link {
    fn is_alive(&self) -> bool {
        self.motion.is_alive() && self.speech.is_alive()
    }
}

/// Which service a call goes to.
#[derive(Debug, Clone, Copy)]
enum Svc {
    Motion,
    Speech,
    SpeakingMovement,
    AutonomousLife,
    Memory,
}

/// A Pepper (or anything serving ALMotion and ALTextToSpeech) over qi.
pub struct NaoqiRobot {
    endpoint: Endpoint,
    credentials: Option<Credentials>,
    certificate: CertificateCheck,
    dry_run: bool,
    link: Option<Link>,
    /// A link was up once: a new one is a reconnect (and redoes the preparation).
    connected_once: bool,
    prepared: bool,
    /// What [`Robot::prepare`] changed, to put back in [`Robot::release`].
    restore: Option<RobotOriginals>,
    /// Where the originals are kept across the sink's restarts.
    state: Option<StateFile>,
    /// A speech a dead sink started: its expected end (sink clock), and the last answer
    /// of ALMemory (when asked, whether done).
    adopted_speech: Option<AdoptedSpeech>,
    motion: Option<PendingCall>,
    speech: Option<PendingCall>,
    poses: VecDeque<PendingCall>,
    now_ns: u64,
    /// The dry run's speech: as long as its estimate.
    dry_speech: SimulatedSpeech,
    /// What was sent against what the joints read back ([`crate::readback`]).
    readback: Readback,
    /// The joints' reading on its way, and when it was asked for (sink clock).
    reading: Option<(PendingCall, u64)>,
    /// When the next reading is due.
    next_reading_ns: u64,
    /// A reading failed and was logged (later failures are not, until one succeeds).
    reading_failed: bool,
}

#[derive(Debug, Clone, Copy)]
struct AdoptedSpeech {
    expected_end_ns: u64,
    asked: Option<(u64, bool)>,
}

fn robot_error(e: QiError) -> RobotError {
    match e {
        QiError::BadUrl { url, reason } => RobotError::Connect { url, reason },
        QiError::Connect { endpoint, reason } => RobotError::Connect {
            url: endpoint,
            reason,
        },
        QiError::Auth { endpoint, reason } => RobotError::Connect {
            url: endpoint,
            reason: format!("login refused: {reason}"),
        },
        QiError::CertificateRefused { endpoint, reason } => RobotError::Connect {
            url: endpoint,
            reason: format!("certificate refused, nothing sent (no login): {reason}"),
        },
        QiError::ConnectionLost(why) => RobotError::ConnectionLost(why),
        QiError::CallFailed { call, reason } => RobotError::CallFailed { call, reason },
        e
        @ (QiError::Timeout { .. } | QiError::NoSuchMethod { .. } | QiError::NoSuchService(_)) => {
            RobotError::CallFailed {
                call: "naoqi".into(),
                reason: e.to_string(),
            }
        }
        e => RobotError::Other(e.to_string()),
    }
}

fn joint_names() -> Value {
    Value::strings(&JOINT_NAMES)
}

impl NaoqiRobot {
    /// Connects (and logs in on `tcps`). In dry-run mode also reads and logs the pose.
    pub fn connect(options: NaoqiOptions) -> Result<NaoqiRobot, RobotError> {
        let endpoint = Endpoint::parse(&options.url).map_err(robot_error)?;
        let credentials = match (&options.password, endpoint.tls) {
            (Some(p), true) => Some(endpoint.login(p.clone())),
            (None, true) => {
                return Err(RobotError::Connect {
                    url: endpoint.to_string(),
                    reason: format!(
                        "tcps needs a password: set {PASSWORD_ENV} or give a password file"
                    ),
                })
            }
            _ => None,
        };
        let mut robot = NaoqiRobot {
            endpoint,
            credentials,
            certificate: options.certificate,
            dry_run: options.dry_run,
            link: None,
            connected_once: false,
            prepared: false,
            restore: None,
            state: None,
            adopted_speech: None,
            motion: None,
            speech: None,
            poses: VecDeque::new(),
            now_ns: 0,
            dry_speech: SimulatedSpeech::default(),
            readback: Readback::new(Tolerances::default()),
            reading: None,
            next_reading_ns: 0,
            reading_failed: false,
        };
        robot.ensure_link()?;
        if robot.dry_run {
            let pose = robot.current_pose()?;
            tracing::info!(robot = %robot.endpoint, ?pose, "dry run: connected, current pose read; no motion will be sent");
        }
        Ok(robot)
    }

    /// Keeps the robot's original settings in `state` (see the module's doc).
    pub fn keeping_originals_in(mut self, state: StateFile) -> NaoqiRobot {
        self.state = Some(state);
        self
    }

    /// The originals an earlier sink of this graph kept and did not restore (it died).
    fn kept_originals(&self) -> Option<RobotOriginals> {
        let state = self.state.as_ref()?;
        match state.load() {
            Ok(s) => s.robot_originals,
            Err(e) => {
                tracing::warn!("{e}");
                None
            }
        }
    }

    fn keep_originals(&self, originals: Option<&RobotOriginals>) -> Result<(), RobotError> {
        let Some(state) = &self.state else {
            return Ok(());
        };
        state
            .update(|s| s.robot_originals = originals.cloned())
            .map_err(|e| RobotError::Other(e.to_string()))
    }

    fn open_link(&self) -> Result<Link, RobotError> {
        let session =
            Session::connect(&self.endpoint, self.credentials.as_ref(), &self.certificate)
                .map_err(robot_error)?;
        let optional = |name: &str| match session.service(name) {
            Ok(s) => Ok(Some(s)),
            Err(QiError::NoSuchService(_)) => {
                tracing::warn!(service = name, "not on this robot; left as it is");
                Ok(None)
            }
            Err(e) => Err(robot_error(e)),
        };
        // A dry run never speaks: no voice to follow, and nothing asked of the robot but
        // its pose.
        let bookmarks = match (!self.dry_run).then(|| session.subscribe(BOOKMARK_KEY)) {
            None => None,
            Some(Ok(s)) => Some(s),
            Some(Err(e)) => {
                tracing::warn!(
                    key = BOOKMARK_KEY,
                    "cannot follow the voice's bookmarks ({e}): the gestures follow the plan alone"
                );
                None
            }
        };
        Ok(Link {
            bookmarks,
            motion: session.service("ALMotion").map_err(robot_error)?,
            speech: session.service("ALTextToSpeech").map_err(robot_error)?,
            speaking_movement: optional("ALSpeakingMovement")?,
            autonomous_life: optional("ALAutonomousLife")?,
            memory: optional("ALMemory")?,
            _session: session,
        })
    }

    /// Makes sure a live link exists, reconnecting (and re-preparing) after a loss.
    fn ensure_link(&mut self) -> Result<(), RobotError> {
        if self.link.as_ref().is_some_and(Link::is_alive) {
            return Ok(());
        }
        let reconnecting = self.connected_once;
        if self.link.take().is_some() {
            tracing::warn!(robot = %self.endpoint, "connection lost; reconnecting");
        }
        self.motion = None;
        self.speech = None;
        self.poses.clear();
        self.reading = None;
        self.readback.stopped();
        self.link = Some(self.open_link()?);
        self.connected_once = true;
        if reconnecting && self.prepared {
            self.prepare_link()?;
        }
        Ok(())
    }

    fn service(&self, svc: Svc) -> Result<&ServiceProxy, RobotError> {
        let link = self
            .link
            .as_ref()
            .ok_or_else(|| RobotError::ConnectionLost("not connected".into()))?;
        let s = match svc {
            Svc::Motion => Some(&link.motion),
            Svc::Speech => Some(&link.speech),
            Svc::SpeakingMovement => link.speaking_movement.as_ref(),
            Svc::AutonomousLife => link.autonomous_life.as_ref(),
            Svc::Memory => link.memory.as_ref(),
        };
        s.ok_or_else(|| RobotError::Other(format!("{svc:?} is not on this robot")))
    }

    fn has(&self, svc: Svc) -> bool {
        self.service(svc).is_ok()
    }

    /// Sends `name(args)`, reconnecting once if the connection turns out lost.
    fn send(
        &mut self,
        svc: Svc,
        name: &str,
        parameters: Option<&str>,
        args: &[Value],
    ) -> Result<PendingCall, RobotError> {
        self.ensure_link()?;
        match self.service(svc)?.call_async(name, parameters, args) {
            Err(QiError::ConnectionLost(_)) => {
                self.ensure_link()?;
                self.service(svc)?
                    .call_async(name, parameters, args)
                    .map_err(robot_error)
            }
            other => other.map_err(robot_error),
        }
    }

    fn call(
        &mut self,
        svc: Svc,
        name: &str,
        parameters: Option<&str>,
        args: &[Value],
        timeout: Duration,
    ) -> Result<Value, RobotError> {
        self.send(svc, name, parameters, args)?
            .wait(timeout)
            .map_err(robot_error)
    }

    /// The preparation proper (also redone after a reconnect): Autonomous Life off first
    /// (disabling it may move the robot to a posture), speaking gestures off, then wake
    /// up and stiffen the joints we drive. The robot's settings are read, and kept in the
    /// state file, before the first change; when an earlier sink of this graph kept some
    /// and died before restoring them, those are the robot's own, not what it shows now.
    fn prepare_link(&mut self) -> Result<(), RobotError> {
        if self.restore.is_none() {
            self.restore = match self.kept_originals() {
                Some(kept) => {
                    tracing::info!(
                        autonomous_life = ?kept.autonomous_life_state,
                        speaking_movement = ?kept.speaking_movement_enabled,
                        "an earlier sink changed the robot and did not restore it: restoring its settings on exit"
                    );
                    Some(kept)
                }
                None => {
                    let originals = self.read_originals()?;
                    self.keep_originals(Some(&originals))?;
                    Some(originals)
                }
            };
        }
        if self.has(Svc::AutonomousLife)
            && self.autonomous_life_state()?.as_deref() != Some("disabled")
        {
            self.call(
                Svc::AutonomousLife,
                "setState",
                Some("(s)"),
                &[Value::String("disabled".into())],
                WAKE_UP_TIMEOUT,
            )?;
        }
        if self.has(Svc::SpeakingMovement) {
            self.call(
                Svc::SpeakingMovement,
                "setEnabled",
                Some("(b)"),
                &[Value::Bool(false)],
                CALL_TIMEOUT,
            )?;
        }
        self.call(Svc::Motion, "wakeUp", Some("()"), &[], WAKE_UP_TIMEOUT)?;
        self.call(
            Svc::Motion,
            "setStiffnesses",
            Some("(mm)"),
            &[joint_names(), Value::Float(1.0)],
            CALL_TIMEOUT,
        )?;
        Ok(())
    }

    /// ALAutonomousLife's state now (`None` on a robot without the service, or when the
    /// answer is not a string).
    fn autonomous_life_state(&mut self) -> Result<Option<String>, RobotError> {
        if !self.has(Svc::AutonomousLife) {
            return Ok(None);
        }
        let state = self.call(
            Svc::AutonomousLife,
            "getState",
            Some("()"),
            &[],
            CALL_TIMEOUT,
        )?;
        Ok(state.as_str().map(str::to_string))
    }

    /// The robot's Autonomous Life state and speaking-movement switch as they are now.
    fn read_originals(&mut self) -> Result<RobotOriginals, RobotError> {
        let mut originals = RobotOriginals {
            autonomous_life_state: self.autonomous_life_state()?,
            ..RobotOriginals::default()
        };
        if self.has(Svc::SpeakingMovement) {
            let enabled = self.call(
                Svc::SpeakingMovement,
                "isEnabled",
                Some("()"),
                &[],
                CALL_TIMEOUT,
            )?;
            originals.speaking_movement_enabled = enabled.as_bool();
        }
        Ok(originals)
    }

    /// Whether the speech a dead sink started has ended: ALMemory's answer, asked at most
    /// every `SPEECH_POLL_NS`, or the expected end without ALMemory.
    fn adopted_speech_done(&mut self, mut adopted: AdoptedSpeech) -> Result<bool, RobotError> {
        if !self.has(Svc::Memory) {
            return Ok(self.now_ns >= adopted.expected_end_ns);
        }
        let done = match adopted.asked {
            Some((at, done)) if self.now_ns < at + SPEECH_POLL_NS => return Ok(done),
            _ => {
                let v = self.call(
                    Svc::Memory,
                    "getData",
                    Some("(s)"),
                    &[Value::String(TEXT_DONE_KEY.into())],
                    CALL_TIMEOUT,
                )?;
                let done = v
                    .undynamic()
                    .as_f64()
                    .map(|x| x != 0.0)
                    .or(v.undynamic().as_bool());
                done.ok_or_else(|| RobotError::CallFailed {
                    call: format!("ALMemory.getData({TEXT_DONE_KEY})"),
                    reason: format!("not a number: {v:?}"),
                })?
            }
        };
        adopted.asked = Some((self.now_ns, done));
        self.adopted_speech = (!done).then_some(adopted);
        Ok(done)
    }

    fn check_poses(&mut self) -> Result<(), RobotError> {
        while let Some(front) = self.poses.front() {
            match front.poll() {
                None => break,
                Some(r) => {
                    self.poses.pop_front();
                    r.map_err(robot_error)?;
                }
            }
        }
        Ok(())
    }
}

impl NaoqiRobot {
    /// Reads the joints back at [`READBACK_INTERVAL_NS`] on the live connection without
    /// waiting (the reply is collected on a later tick) and logs once per event when the
    /// robot stops short of what it was sent ([`crate::readback`]). Never fails the
    /// command path: a failed reading is logged once and the next one tried.
    fn read_back(&mut self, now_ns: u64) {
        self.readback.advance(now_ns);
        if let Some((pending, asked_ns)) = &self.reading {
            let Some(result) = pending.poll() else { return };
            let asked_ns = *asked_ns;
            self.reading = None;
            match result.map_err(robot_error).and_then(|v| parse_angles(&v)) {
                Ok(sensed) => {
                    self.reading_failed = false;
                    if let Some(event) = self.readback.on_reading(asked_ns, &sensed) {
                        log_follow_event(&event, &self.endpoint);
                    }
                }
                Err(e) => self.reading_failed(&e),
            }
        }
        if now_ns < self.next_reading_ns || !self.link.as_ref().is_some_and(Link::is_alive) {
            return;
        }
        self.next_reading_ns = now_ns + READBACK_INTERVAL_NS;
        let asked = self.service(Svc::Motion).and_then(|motion| {
            motion
                .call_async("getAngles", Some("(mb)"), &sensed_angles_args())
                .map_err(robot_error)
        });
        match asked {
            Ok(pending) => self.reading = Some((pending, now_ns)),
            Err(e) => self.reading_failed(&e),
        }
    }

    fn reading_failed(&mut self, e: &RobotError) {
        if !self.reading_failed {
            tracing::warn!(robot = %self.endpoint, "cannot read the joints back ({e}): whether the robot follows is not known until a reading succeeds");
        }
        self.reading_failed = true;
    }
}

/// Logs what the readback found, once per event.
fn log_follow_event(event: &FollowEvent, robot: &Endpoint) {
    match event {
        FollowEvent::StoppedShort(shortfalls) => {
            let joints = shortfalls
                .iter()
                .map(ToString::to_string)
                .collect::<Vec<_>>()
                .join(", ");
            tracing::warn!(
                %robot,
                "the robot stopped short of what it was sent (rad; a NAOqi reflex such as its collision protection may have stopped it): {joints}"
            );
        }
        FollowEvent::FollowsAgain => {
            tracing::info!(%robot, "the robot follows what it is sent again");
        }
    }
}

/// A bookmark's number from a `CurrentBookMark` event (an int, inside a dynamic).
fn bookmark_number(value: &Value) -> Option<u32> {
    let n = value.undynamic().as_f64()?;
    (n.fract() == 0.0 && (0.0..=f64::from(u32::MAX)).contains(&n)).then_some(n as u32)
}

/// `getAngles`' arguments: every joint, sensed (not the last command).
fn sensed_angles_args() -> [Value; 2] {
    [joint_names(), Value::Bool(true)]
}

/// A pose from `getAngles`' reply.
fn parse_angles(v: &Value) -> Result<[f32; PEPPER_JOINTS], RobotError> {
    let items = v.as_slice().unwrap_or(&[]);
    let mut pose = [0.0; PEPPER_JOINTS];
    if items.len() != PEPPER_JOINTS {
        return Err(RobotError::CallFailed {
            call: "ALMotion.getAngles".into(),
            reason: format!("{} angles for {PEPPER_JOINTS} joints", items.len()),
        });
    }
    for (slot, item) in pose.iter_mut().zip(items) {
        *slot = item.as_f64().ok_or_else(|| RobotError::CallFailed {
            call: "ALMotion.getAngles".into(),
            reason: "an angle is not a number".into(),
        })? as f32;
    }
    Ok(pose)
}

/// `angleInterpolation`'s arguments: names, per-joint angle lists, per-joint time lists,
/// absolute.
pub fn angle_interpolation_args(trajectory: &Trajectory) -> [Value; 4] {
    let list_of_lists =
        |per_joint: Vec<Value>| Value::List(Signature::List(Box::new(Signature::Float)), per_joint);
    let angles = (0..PEPPER_JOINTS)
        .map(|j| Value::floats(&trajectory.poses.iter().map(|p| p[j]).collect::<Vec<_>>()))
        .collect();
    let times = (0..PEPPER_JOINTS)
        .map(|_| Value::floats(&trajectory.times))
        .collect();
    [
        joint_names(),
        list_of_lists(angles),
        list_of_lists(times),
        Value::Bool(true),
    ]
}

/// Checks what the sink hands over before it goes to a robot: ALMotion rejects (or worse,
/// misreads) a trajectory whose times do not strictly increase.
fn validate(trajectory: &Trajectory) -> Result<(), RobotError> {
    let bad = |why: &str| Err(RobotError::Other(format!("trajectory not sent: {why}")));
    if trajectory.times.is_empty() || trajectory.times.len() != trajectory.poses.len() {
        return bad("times and poses differ in number or are empty");
    }
    let increasing = trajectory.times[0] > 0.0
        && trajectory.times.iter().all(|t| t.is_finite())
        && trajectory.times.windows(2).all(|w| w[1] > w[0]);
    if !increasing {
        return bad("times must be > 0 and strictly increase");
    }
    if trajectory.poses.iter().flatten().any(|a| !a.is_finite()) {
        return bad("a joint angle is not finite");
    }
    Ok(())
}

impl Robot for NaoqiRobot {
    fn name(&self) -> String {
        let dry = if self.dry_run { " (dry run)" } else { "" };
        format!("naoqi {}{dry}", self.endpoint)
    }

    fn prepare(&mut self) -> Result<(), RobotError> {
        if self.dry_run {
            tracing::info!("dry run: would disable Autonomous Life and ALSpeakingMovement, wakeUp, setStiffnesses(joints, 1.0)");
            self.prepared = true;
            return Ok(());
        }
        self.ensure_link()?;
        self.prepare_link()?;
        self.readback.stopped();
        self.prepared = true;
        Ok(())
    }

    fn current_pose(&mut self) -> Result<[f32; PEPPER_JOINTS], RobotError> {
        let v = self.call(
            Svc::Motion,
            "getAngles",
            Some("(mb)"),
            &sensed_angles_args(),
            CALL_TIMEOUT,
        )?;
        parse_angles(&v)
    }

    fn start_trajectory(&mut self, trajectory: &Trajectory) -> Result<(), RobotError> {
        validate(trajectory)?;
        if self.dry_run {
            tracing::info!(
                poses = trajectory.poses.len(),
                duration_s = trajectory.duration(),
                first = ?trajectory.poses.first(),
                last = ?trajectory.poses.last(),
                "dry run: would send ALMotion.angleInterpolation(joints, angles, times, true)"
            );
            return Ok(());
        }
        let args = angle_interpolation_args(trajectory);
        self.motion = Some(self.send(Svc::Motion, "angleInterpolation", Some("(mmmb)"), &args)?);
        self.readback.sent_trajectory(trajectory, self.now_ns);
        Ok(())
    }

    fn set_pose(
        &mut self,
        pose: &[f32; PEPPER_JOINTS],
        speed_fraction: f32,
    ) -> Result<(), RobotError> {
        if pose.iter().any(|a| !a.is_finite()) || !(speed_fraction > 0.0 && speed_fraction <= 1.0) {
            return Err(RobotError::Other(
                "pose not sent: non-finite angle or speed fraction outside (0, 1]".into(),
            ));
        }
        if self.dry_run {
            tracing::debug!(
                ?pose,
                speed_fraction,
                "dry run: would send ALMotion.setAngles"
            );
            return Ok(());
        }
        self.check_poses()?;
        if self.poses.len() >= MAX_POSES_IN_FLIGHT {
            if let Some(oldest) = self.poses.pop_front() {
                oldest.wait(CALL_TIMEOUT).map_err(robot_error)?;
            }
        }
        let args = [
            joint_names(),
            Value::floats(pose),
            Value::Float(speed_fraction),
        ];
        let pending = self.send(Svc::Motion, "setAngles", Some("(mmf)"), &args)?;
        self.poses.push_back(pending);
        self.readback.sent_pose(*pose, speed_fraction, self.now_ns);
        Ok(())
    }

    fn start_speech(&mut self, text: &str, expected_s: f32) -> Result<(), RobotError> {
        if self.dry_run {
            tracing::info!(text, "dry run: would send ALTextToSpeech.say");
            self.dry_speech.start(self.now_ns, expected_s);
            return Ok(());
        }
        self.adopted_speech = None;
        // Bookmarks of a speech before this one, not taken yet, are not this one's.
        if let Some(bookmarks) = self.link.as_ref().and_then(|l| l.bookmarks.as_ref()) {
            while let Ok(Some(_)) = bookmarks.try_recv() {}
        }
        self.speech = Some(self.send(
            Svc::Speech,
            "say",
            Some("(s)"),
            &[Value::String(text.to_string())],
        )?);
        Ok(())
    }

    fn resume_speech(&mut self, expected_end_ns: u64) -> Result<(), RobotError> {
        if self.dry_run {
            self.dry_speech.resume(expected_end_ns);
            return Ok(());
        }
        self.speech = None;
        self.adopted_speech = Some(AdoptedSpeech {
            expected_end_ns,
            asked: None,
        });
        Ok(())
    }

    fn hears_bookmarks(&self) -> bool {
        !self.dry_run && self.link.as_ref().is_some_and(|l| l.bookmarks.is_some())
    }

    fn voice_marks(&mut self, marks: &mut Vec<VoiceMark>) {
        let Some(bookmarks) = self.link.as_ref().and_then(|l| l.bookmarks.as_ref()) else {
            return;
        };
        // A lost connection ends the loop; the next call reconnects and subscribes again.
        while let Ok(Some(value)) = bookmarks.try_recv() {
            match bookmark_number(&value) {
                Some(number) => marks.push(VoiceMark {
                    number,
                    at_ns: self.now_ns,
                }),
                None => tracing::debug!(?value, "a bookmark event that is not a bookmark number"),
            }
        }
    }

    fn speech_done(&mut self) -> Result<bool, RobotError> {
        if self.dry_run {
            return Ok(self.dry_speech.done(self.now_ns));
        }
        let Some(pending) = &self.speech else {
            return match self.adopted_speech {
                Some(adopted) => self.adopted_speech_done(adopted),
                None => Ok(true),
            };
        };
        match pending.poll() {
            None => Ok(false),
            Some(result) => {
                self.speech = None;
                result.map(|_| true).map_err(robot_error)
            }
        }
    }

    fn stop_motion(&mut self) -> Result<(), RobotError> {
        if self.dry_run {
            tracing::info!("dry run: would send ALMotion.killTasksUsingResources(joints)");
            return Ok(());
        }
        self.call(
            Svc::Motion,
            "killTasksUsingResources",
            None,
            &[joint_names()],
            CALL_TIMEOUT,
        )?;
        self.motion = None;
        self.readback.stopped();
        Ok(())
    }

    fn stop_speech(&mut self) -> Result<(), RobotError> {
        if self.dry_run {
            tracing::info!("dry run: would send ALTextToSpeech.stopAll()");
            self.dry_speech.stop(self.now_ns);
            return Ok(());
        }
        self.call(Svc::Speech, "stopAll", Some("()"), &[], CALL_TIMEOUT)?;
        // `say` returns once stopped: the pending call and an adopted speech are over.
        self.speech = None;
        self.adopted_speech = None;
        Ok(())
    }

    fn tick(&mut self, now_ns: u64) -> Result<(), RobotError> {
        self.now_ns = now_ns;
        if !self.dry_run && self.prepared {
            self.read_back(now_ns);
        }
        if let Some(result) = self.motion.as_ref().and_then(PendingCall::poll) {
            self.motion = None;
            result.map_err(robot_error)?;
        }
        self.check_poses()
    }

    fn release(&mut self) -> Result<(), RobotError> {
        let Some(restore) = self.restore.take() else {
            return Ok(());
        };
        self.prepared = false;
        let mut first_error = None;
        if let Some(enabled) = restore.speaking_movement_enabled {
            if let Err(e) = self.call(
                Svc::SpeakingMovement,
                "setEnabled",
                Some("(b)"),
                &[Value::Bool(enabled)],
                CALL_TIMEOUT,
            ) {
                first_error.get_or_insert(e);
            }
        }
        if let Some(state) = restore
            .autonomous_life_state
            .clone()
            .filter(|s| s != "disabled")
        {
            if let Err(e) = self.call(
                Svc::AutonomousLife,
                "setState",
                Some("(s)"),
                &[Value::String(state)],
                WAKE_UP_TIMEOUT,
            ) {
                first_error.get_or_insert(e);
            }
        }
        match first_error {
            // Kept for the next sink of this graph to try again.
            Some(e) => {
                self.restore = Some(restore);
                Err(e)
            }
            None => self.keep_originals(None),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolation_args_are_per_joint_lists() {
        let t = Trajectory {
            times: vec![0.5, 1.0],
            poses: vec![[0.1; PEPPER_JOINTS], [0.2; PEPPER_JOINTS]],
        };
        let [names, angles, times, absolute] = angle_interpolation_args(&t);
        assert_eq!(names.as_slice().unwrap().len(), PEPPER_JOINTS);
        assert_eq!(names.as_slice().unwrap()[0].as_str(), Some("HeadYaw"));
        let angles = angles.as_slice().unwrap();
        assert_eq!(angles.len(), PEPPER_JOINTS);
        assert_eq!(angles[3], Value::floats(&[0.1, 0.2]));
        assert_eq!(times.as_slice().unwrap()[13], Value::floats(&[0.5, 1.0]));
        assert_eq!(absolute, Value::Bool(true));
    }

    #[test]
    fn bad_trajectories_are_refused() {
        let ok = Trajectory {
            times: vec![0.5, 1.0],
            poses: vec![[0.0; PEPPER_JOINTS]; 2],
        };
        assert!(validate(&ok).is_ok());
        let mut t = ok.clone();
        t.times = vec![0.5, 0.5];
        assert!(validate(&t).is_err());
        let mut t = ok.clone();
        t.times[0] = 0.0;
        assert!(validate(&t).is_err());
        let mut t = ok.clone();
        t.poses[1][4] = f32::NAN;
        assert!(validate(&t).is_err());
        assert!(validate(&Trajectory::default()).is_err());
    }

    #[test]
    fn bookmark_events_are_whole_numbers_or_nothing() {
        let dynamic = |v| Value::Dynamic(Box::new(v));
        assert_eq!(bookmark_number(&dynamic(Value::Int32(7))), Some(7));
        assert_eq!(bookmark_number(&Value::UInt32(u32::MAX)), Some(u32::MAX));
        for junk in [
            Value::Int32(-1),
            Value::Double(2.5),
            Value::Double(f64::NAN),
            Value::Int64(1 << 40),
            Value::String("3".into()),
            Value::Void,
        ] {
            assert_eq!(bookmark_number(&dynamic(junk.clone())), None, "{junk:?}");
        }
    }

    #[test]
    fn the_robot_can_move_to_the_sink_thread() {
        fn assert_send<T: Send>() {}
        assert_send::<NaoqiRobot>();
    }

    #[test]
    fn tcps_without_password_fails_before_connecting() {
        let options = NaoqiOptions {
            url: "tcps://127.0.0.1:1".into(),
            password: None,
            dry_run: false,
            certificate: CertificateCheck::AcceptAny,
        };
        let err = NaoqiRobot::connect(options).err().unwrap().to_string();
        assert!(err.contains("password"), "{err}");
    }
}
