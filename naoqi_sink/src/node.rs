//! The sink: speech requests in, safe joint commands out.
//!
//! [`Sink`] is the logic, driven by plain calls (`accept`, `on_pose`, `tick`) with the
//! time passed in, a units source and an outbox for `gesticulate/robot` messages, so it is
//! tested without a bus; [`run`] binds it to the bus and the 20 ms loop.
//!
//! - Requests are served one after the other; a request is refused when the text is
//!   empty or `queue_limit` utterances are already playing or waiting.
//! - An utterance: `ceil(duration / unit)` slots, `candidates` units asked per slot (at
//!   most 256 a request), the smoothest chosen, time-sliced from the robot's pose to rest,
//!   filtered, then trajectory and speech started together. With `beats` on and an
//!   estimator that times the words (`espeak`, `wav`: the rhythm comes from the same
//!   espeak-ng runs as the duration), the same candidates are planned on the words'
//!   stressed syllables instead ([`crate::beats::plan_beats`]); the robot gets the text
//!   with its NAOqi tags, espeak-ng only its words, and malformed tags are refused. Every
//!   keyframe is published on `gesticulate/robot` as it falls due (`send_ns` = when the
//!   robot is to be there), between `UtteranceStarted` and `UtteranceDone`.
//! - On a robot whose voice reports bookmarks (NAOqi), a beat plan is kept in step with
//!   the voice itself ([`crate::voice`]): the robot is sent the text with a bookmark
//!   before each word, and each bookmark the voice reaches says where it is on the plan's
//!   clock; when the next beat would be more than [`crate::voice::REANCHOR_S`] off the
//!   voice, the rest of the plan is re-timed on the voice's clock and sent from where the
//!   robot is. The voice's rate over an utterance scales the plans of the next ones. A
//!   voice that sends no bookmark leaves the gestures on the plan (logged once).
//! - The speech the robot actually speaks rules: when it ends early the gestures are
//!   trimmed and the robot goes to rest; when it is still going on as the gestures would
//!   fade into rest, `extend_s` more are planned from where the robot is, as often as
//!   needed (up to `SPEECH_GRACE_S`).
//! - Imitation: with no utterance playing, the newest `gesticulate/pose` goes to the
//!   robot through the same filter. A speech request preempts it.
//! - Losses: no pose for `lost_pose_s` while imitating, or a robot error: hold for
//!   `hold_s`, then go to rest at `rest_speed`. On exit the same.
//! - Restarts: the robot outlives the sink. What a sink accepted and plays is kept in the
//!   graph's state file ([`crate::persist`]) as it changes; a sink started after one that
//!   died ([`Sink::recover`]) takes the ids on, plays what waited, and resumes the
//!   utterance in progress from where the robot is (the rest of its plan, filtered from
//!   the robot's pose) while the robot still speaks, then ends it with its done event; an
//!   utterance already over gets its done event at once.
//! - Stop (`gesticulate stop`, [`Sink::stop`]): the robot holds at once (motion, then
//!   speech, stopped on the robot), the utterance in progress and those waiting end with
//!   done events that say stopped, and the robot goes to rest at `rest_speed` through the
//!   filter. Then nothing moves it (speech requests are refused, poses ignored) until a
//!   release (`gesticulate stop --release`). Latched in the state file: a sink restarted
//!   after a stop, or started on a graph stopped before, stays stopped.

use std::collections::VecDeque;
use std::path::Path;
use std::time::Duration;

use gesticulate_runtime::bus::StopCommand;
use gesticulate_runtime::pepper::REST_POSE;
use gesticulate_runtime::{
    Header, Pose, RobotCommand, RobotEventKind, SpeechRequest, SpeechResponse, Unit, UtteranceEnd,
};

use crate::beats::{plan_beats, BeatSettings};
use crate::config::SinkConfig;
use crate::duration::Estimators;
use crate::follow::trajectory_at;
use crate::persist::{
    boot_id, remaining_plan, SavedQueued, SavedTrajectory, SavedUtterance, SpeechBeats, StateFile,
};
use crate::rhythm::TaggedText;
use crate::robot::{Robot, RobotError, VoiceMark};
use crate::safety::{
    filter_step, filter_trajectory, filter_trajectory_holding, safe_pose, Filtered, JointPose,
};
use crate::slicing::{choose_units, rest_trajectory, time_slice, SliceSettings};
use crate::timing::{unit_requests, units_needed};
use crate::voice::{insert_bookmarks, Following, RATE_RANGE};

/// Longest step a streamed command is sized for, seconds: after a gap in the poses the
/// first command moves no more than this much motion's worth.
const MAX_STREAM_STEP_S: f32 = 0.1;
/// How close (rad) to rest counts as at rest.
const AT_REST: f32 = 1e-3;
/// Seconds past its trajectory an utterance waits for the speech to end.
const SPEECH_GRACE_S: f64 = 30.0;
/// Gestures left when speech ends, below which they are played out rather than trimmed.
const TRIM_MIN_S: f64 = 0.5;
/// Why a speech request is refused while stopped (at most `MAX_REASON` bytes).
pub const STOPPED_REASON: &str =
    "stopped by `gesticulate stop`; `gesticulate stop --release` lets it move";
/// Seconds between attempts to reach a robot that failed.
const RETRY_S: f64 = 1.0;
/// How long before the fade into rest the sink decides whether to extend: one 20 ms
/// cycle, so the new trajectory starts before the old one begins to fall.
const EXTEND_LEAD_NS: u64 = 20_000_000;
/// Seconds past the estimated end of the speech before it counts as outlasting the
/// estimate: the last unit's fade into rest overlaps the last words by design, and the
/// robot reports the end of `say` a little late.
const EXTEND_SLACK_S: f64 = 0.2;
/// How long past the first bookmark's planned time (at the slowest rate followed) the
/// sink waits for it before taking the voice to send none, s.
const FIRST_BOOKMARK_WAIT_S: f64 = 1.5;

/// Where `gesticulate/robot` messages go.
pub trait Outbox {
    fn publish(&mut self, message: RobotCommand);
}

impl Outbox for Vec<RobotCommand> {
    fn publish(&mut self, message: RobotCommand) {
        self.push(message);
    }
}

/// The generator: `(count, seed)` to `count` units.
pub trait UnitsSource {
    fn units(&mut self, count: u32, seed: u64) -> anyhow::Result<Vec<Unit>>;
    /// A stop is waiting to be obeyed: planning gives up rather than start anything.
    fn interrupted(&self) -> bool {
        false
    }
}

impl<F: FnMut(u32, u64) -> anyhow::Result<Vec<Unit>>> UnitsSource for F {
    fn units(&mut self, count: u32, seed: u64) -> anyhow::Result<Vec<Unit>> {
        self(count, seed)
    }
}

#[derive(Debug, Clone)]
struct Queued {
    id: u64,
    text: String,
    duration_s: f32,
    units: u32,
    capture_ns: u64,
    /// Its rhythm's beats and pauses: planned on them (none: the units in a row).
    beats: Option<SpeechBeats>,
}

/// A trajectory the robot is carrying out.
#[derive(Debug, Clone)]
struct Playing {
    /// Utterance id; 0 for a move to rest.
    id: u64,
    capture_ns: u64,
    filtered: Filtered,
    start_ns: u64,
    /// Keyframes published so far.
    published: usize,
    /// The utterance's own gestures are over and this is its move back to rest.
    resting_tail: bool,
    /// When the gestures begin to fade into rest: if the robot is still speaking then,
    /// more gestures follow instead (none: never, or already decided).
    extend_at_ns: Option<u64>,
    /// Extensions so far (each `extend_s` of gestures).
    extensions: u32,
    /// The voice this trajectory keeps in step with (none: it follows its plan alone).
    voice: Option<Box<VoiceFollow>>,
}

/// A beat plan kept in step with the robot's voice by its bookmarks ([`crate::voice`]).
#[derive(Debug, Clone)]
struct VoiceFollow {
    following: Following,
    /// Where the trajectory on the robot started from.
    from: JointPose,
    /// The voice's rate the plan was scaled by ([`Sink::voice_rate`]).
    plan_rate: f64,
    speech_started_ns: u64,
    /// No bookmark heard by then: the voice sends none.
    first_deadline_ns: u64,
}

impl Playing {
    fn end_ns(&self) -> u64 {
        self.start_ns + (self.filtered.trajectory.duration() as f64 * 1e9) as u64
    }
}

/// The utterance being spoken, from its start to its done event (across its
/// extensions and its move back to rest), as kept in the state file.
#[derive(Debug, Clone)]
struct Speaking {
    id: u64,
    text: String,
    capture_ns: u64,
    started_ns: u64,
    /// The expected end of the speech, pushed later as the speech outlasts it.
    speech_end_ns: u64,
    /// The voice's rate against the estimate, as its bookmarks measure it (none: not
    /// measured).
    voice_rate: Option<f64>,
}

/// What the sink does when no utterance plays.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Mode {
    Idle,
    Imitating {
        last_pose_ns: u64,
    },
    /// Holding still after a loss, until `until_ns`, then resting.
    Holding {
        until_ns: u64,
    },
}

/// An utterance's (or extension's) trajectory, filtered, before it is started.
struct Planned {
    filtered: Filtered,
    /// Its poses before the fade into rest.
    gesture_poses: usize,
    /// Its beats, s (none: not planned on beats).
    beats: Vec<f32>,
}

/// The sink's state.
pub struct Sink {
    config: SinkConfig,
    estimators: Estimators,
    slicing: SliceSettings,
    beat_settings: BeatSettings,
    /// A rhythm failed already (later failures are logged at debug: espeak-ng missing
    /// would warn at every utterance).
    rhythm_failed: bool,
    robot: Box<dyn Robot>,
    queue: VecDeque<Queued>,
    playing: Option<Playing>,
    mode: Mode,
    next_id: u64,
    seed_base: u64,
    last_command: JointPose,
    last_command_ns: u64,
    /// After a robot error: no new attempt before this time.
    retry_at_ns: u64,
    speaking: Option<Speaking>,
    /// Where what the sink accepted and plays is kept across restarts (none: nowhere).
    state: Option<StateFile>,
    /// The last imitation command was changed by the self-collision check (logged when
    /// this changes, not every command).
    avoiding_collision: bool,
    /// Stopped by `gesticulate stop` and not released: nothing moves the robot.
    stopped: bool,
    /// The robot's voice against the estimates, voice seconds per estimated second, as
    /// the bookmarks of the last utterance measured it: the next plans are scaled by it.
    voice_rate: f64,
    /// The bookmarks taken from the robot this cycle (kept: the cycle allocates nothing).
    marks: Vec<VoiceMark>,
    /// A voice sent no bookmark already (later ones are logged at debug).
    bookmarks_missing_logged: bool,
}

fn event(
    kind: RobotEventKind,
    id: u64,
    joints: JointPose,
    capture_ns: u64,
    send_ns: u64,
    clamped: u32,
) -> RobotCommand {
    RobotCommand {
        header: Header {
            seq: 0,
            capture_ns,
            publish_ns: 0,
        },
        send_ns,
        utterance_id: id,
        joints,
        clamped,
        kind: kind as u8,
        status: 0,
        _pad: [0; 2],
    }
}

fn at_rest(pose: &JointPose) -> bool {
    pose.iter()
        .zip(&REST_POSE)
        .all(|(a, b)| (a - b).abs() <= AT_REST)
}

fn secs(ns: u64) -> f64 {
    ns as f64 / 1e9
}

impl Sink {
    /// A sink driving `robot` (already prepared).
    pub fn new(config: SinkConfig, robot: Box<dyn Robot>, now_ns: u64) -> Sink {
        let seed_base = config.seed.unwrap_or(now_ns);
        Sink {
            estimators: config.estimators(),
            slicing: config.slice_settings(),
            beat_settings: config.beat,
            rhythm_failed: false,
            config,
            robot,
            queue: VecDeque::new(),
            playing: None,
            mode: Mode::Idle,
            next_id: 1,
            seed_base,
            last_command: REST_POSE,
            last_command_ns: now_ns,
            retry_at_ns: 0,
            speaking: None,
            state: None,
            avoiding_collision: false,
            stopped: false,
            voice_rate: 1.0,
            marks: Vec::with_capacity(64),
            bookmarks_missing_logged: false,
        }
    }

    /// Keeps what the sink accepts and plays in `state`, and takes on what an earlier sink
    /// of this graph left there (it died): its ids, its waiting utterances, and the
    /// utterance in progress, resumed from where the robot is or, if it is over, ended
    /// with its done event now.
    pub fn recover(&mut self, state: StateFile, now_ns: u64, out: &mut dyn Outbox) {
        // The robot's clock set before anything is sent: a trajectory resumed below is
        // timed from now, not from 0 (the readback then took it to have ended long ago and
        // reported every joint on its way as stopped short). A failure shows on the loop's
        // next tick.
        if let Err(e) = self.robot.tick(now_ns) {
            tracing::debug!("robot tick before recovery: {e}");
        }
        if let Ok(pose) = self.robot.current_pose() {
            // A restart while imitating streams on from where the robot is, not from rest.
            self.last_command = safe_pose(&pose).0;
            self.last_command_ns = now_ns;
        }
        let saved = state.load().unwrap_or_else(|e| {
            tracing::warn!("{e}");
            Default::default()
        });
        self.state = Some(state);
        if let Some(rate) = saved.voice_rate.filter(|r| r.is_finite()) {
            self.voice_rate = rate.clamp(RATE_RANGE.0, RATE_RANGE.1);
            tracing::info!(
                "the robot's voice was measured at {:.2} times the estimate: utterances are \
                 planned at its pace",
                self.voice_rate
            );
        }
        let stopped = saved.stopped;
        let ids = saved
            .queue
            .iter()
            .map(|q| q.id)
            .chain(saved.playing.as_ref().map(|p| p.id));
        self.next_id = ids.fold(self.next_id.max(saved.next_id), |n, id| n.max(id + 1));
        if !saved.queue.is_empty() {
            tracing::info!(
                waiting = saved.queue.len(),
                "an earlier sink of this graph left utterances waiting: they play next"
            );
        }
        self.queue.extend(saved.queue.into_iter().map(|q| Queued {
            id: q.id,
            text: q.text,
            duration_s: q.duration_s,
            units: q.units,
            capture_ns: q.capture_ns,
            beats: q.beats,
        }));
        if stopped {
            tracing::warn!(
                "this graph's sink was stopped (`gesticulate stop`) and not released: it stays stopped"
            );
            if let Some(u) = saved.playing {
                self.speaking = Some(Speaking {
                    id: u.id,
                    text: u.text,
                    capture_ns: u.capture_ns,
                    started_ns: u.started_ns,
                    speech_end_ns: u.speech_end_ns,
                    voice_rate: None,
                });
            }
            // Whatever the dead sink left moving or speaking is stopped again.
            return self.stop(now_ns, out);
        }
        if let Some(u) = saved.playing {
            self.resume(u, saved.boot_id == boot_id(), now_ns, out);
        }
        self.persist();
    }

    /// Carries on with utterance `u` that an earlier sink started (see [`Sink::recover`]).
    fn resume(&mut self, u: SavedUtterance, same_boot: bool, now_ns: u64, out: &mut dyn Outbox) {
        self.speaking = Some(Speaking {
            id: u.id,
            text: u.text.clone(),
            capture_ns: u.capture_ns,
            started_ns: u.started_ns,
            speech_end_ns: u.speech_end_ns,
            voice_rate: None,
        });
        if !same_boot {
            tracing::info!(id = u.id, "utterance of an earlier boot: done");
            return self.utterance_done(u.id, u.capture_ns, self.last_command, now_ns, out);
        }
        let speaking = match self
            .robot
            .resume_speech(u.speech_end_ns)
            .and_then(|()| self.robot.speech_done())
        {
            Ok(done) => !done,
            Err(e) => {
                tracing::warn!(id = u.id, "cannot tell whether the robot still speaks: {e}");
                now_ns < u.speech_end_ns
            }
        };
        let start = self.last_command;
        let rest = remaining_plan(&u.plan, secs(now_ns.saturating_sub(u.plan_start_ns)) as f32);
        tracing::info!(
            id = u.id,
            speaking,
            gestures_left_s = rest.duration(),
            "resuming the utterance an earlier sink of this graph left"
        );
        if !speaking && !u.resting_tail {
            // The speech is over: its gestures are cut, as a trim would, and it ends at rest.
            let _ = self.robot.stop_motion();
            if !self.start_rest(now_ns, u.id, u.capture_ns, out) {
                self.utterance_done(u.id, u.capture_ns, start, now_ns, out);
            }
            return;
        }
        let mut filtered = filter_trajectory(&start, &rest, self.config.speed_cap);
        if !filtered.trajectory.poses.is_empty() {
            // The dead sink's trajectory may still run on the robot: this one takes over,
            // from where the robot has got to.
            filtered = match self.refit_from_robot(filtered) {
                Ok((f, _)) => f,
                Err(e) => return self.robot_failed(e, now_ns, out),
            };
            if let Err(e) = self.robot.start_trajectory(&filtered.trajectory) {
                return self.robot_failed(e, now_ns, out);
            }
        }
        let extend_at_ns = match (u.resting_tail, u.extend_at_ns) {
            (true, _) => None,
            // Gestures over while the robot still speaks: more of them, now.
            (false, None) if filtered.trajectory.poses.is_empty() => Some(now_ns),
            (false, at) => at,
        };
        self.mode = Mode::Idle;
        self.playing = Some(Playing {
            id: u.id,
            capture_ns: u.capture_ns,
            filtered,
            start_ns: now_ns,
            published: 0,
            resting_tail: u.resting_tail,
            extend_at_ns,
            extensions: u.extensions,
            voice: None,
        });
    }

    /// Writes what is accepted and playing to the state file (if any).
    fn persist(&self) {
        let Some(state) = &self.state else { return };
        let playing = match (&self.speaking, &self.playing) {
            (Some(s), Some(p)) if p.id == s.id => Some(SavedUtterance {
                id: s.id,
                text: s.text.clone(),
                capture_ns: s.capture_ns,
                started_ns: s.started_ns,
                speech_end_ns: s.speech_end_ns,
                plan: SavedTrajectory::from(&p.filtered.trajectory),
                plan_start_ns: p.start_ns,
                resting_tail: p.resting_tail,
                extend_at_ns: p.extend_at_ns,
                extensions: p.extensions,
            }),
            // Speaking with no trajectory (it could not start): nothing to resume but
            // the done event.
            (Some(s), _) => Some(SavedUtterance {
                id: s.id,
                text: s.text.clone(),
                capture_ns: s.capture_ns,
                started_ns: s.started_ns,
                speech_end_ns: s.speech_end_ns,
                plan: SavedTrajectory::default(),
                plan_start_ns: s.started_ns,
                resting_tail: true,
                extend_at_ns: None,
                extensions: 0,
            }),
            (None, _) => None,
        };
        let queue = self
            .queue
            .iter()
            .map(|q| SavedQueued {
                id: q.id,
                text: q.text.clone(),
                duration_s: q.duration_s,
                units: q.units,
                capture_ns: q.capture_ns,
                beats: q.beats.clone(),
            })
            .collect();
        let (next_id, stopped) = (self.next_id, self.stopped);
        let voice_rate = (self.voice_rate != 1.0).then_some(self.voice_rate);
        if let Err(e) = state.update(|s| {
            s.next_id = next_id;
            s.stopped = stopped;
            s.voice_rate = voice_rate;
            s.playing = playing;
            s.queue = queue;
        }) {
            tracing::warn!("{e}");
        }
    }

    /// Publishes utterance `id`'s done event, then forgets it (in that order: a sink
    /// killed in between publishes it again on restart, rather than never).
    fn utterance_done(
        &mut self,
        id: u64,
        capture_ns: u64,
        pose: JointPose,
        now_ns: u64,
        out: &mut dyn Outbox,
    ) {
        self.utterance_ended(id, capture_ns, pose, now_ns, UtteranceEnd::Finished, out);
    }

    /// [`Sink::utterance_done`] with how the utterance ended.
    fn utterance_ended(
        &mut self,
        id: u64,
        capture_ns: u64,
        pose: JointPose,
        now_ns: u64,
        end: UtteranceEnd,
        out: &mut dyn Outbox,
    ) {
        let mut done = event(
            RobotEventKind::UtteranceDone,
            id,
            pose,
            capture_ns,
            now_ns,
            0,
        );
        done.status = end as u8;
        out.publish(done);
        tracing::info!(id, ?end, "utterance done");
        let measured = self
            .speaking
            .as_ref()
            .filter(|s| s.id == id && end == UtteranceEnd::Finished)
            .and_then(|s| s.voice_rate);
        if let Some(rate) = measured {
            if (rate - self.voice_rate).abs() > 0.05 {
                tracing::info!(
                    id,
                    "the robot's voice takes {rate:.2} times the estimate: the next \
                     utterances are planned at its pace"
                );
            }
            self.voice_rate = rate;
        }
        if self.playing.as_ref().is_some_and(|p| p.id == id) {
            self.playing = None;
        }
        if self.speaking.as_ref().is_some_and(|s| s.id == id) {
            self.speaking = None;
        }
        self.persist();
    }

    pub fn robot(&mut self) -> &mut dyn Robot {
        self.robot.as_mut()
    }

    /// Whether an utterance (not a move to rest) plays or waits.
    pub fn busy(&self) -> bool {
        !self.queue.is_empty() || self.playing.as_ref().is_some_and(|p| p.id != 0)
    }

    /// Whether a stop holds the robot (until [`Sink::release`]).
    pub fn stopped(&self) -> bool {
        self.stopped
    }

    /// Obeys a command of `gesticulate/stop`.
    pub fn on_stop(&mut self, command: StopCommand, now_ns: u64, out: &mut dyn Outbox) {
        match command {
            StopCommand::Stop => self.stop(now_ns, out),
            StopCommand::Release => self.release(),
        }
    }

    /// `gesticulate stop`: hold at once (the robot's motion, then its speech, stopped),
    /// end the utterance in progress and those waiting (done events that say stopped),
    /// go to rest at `rest_speed` through the filter, and move for nothing else until
    /// [`Sink::release`]. A stop while stopped holds and rests again.
    pub fn stop(&mut self, now_ns: u64, out: &mut dyn Outbox) {
        let held = self.robot.stop_motion();
        let silenced = self.robot.stop_speech();
        self.stopped = true;
        tracing::warn!(
            "stopped: holding, then going to rest; `gesticulate stop --release` lets the robot move again"
        );
        let pose = self.last_command;
        let stopped = UtteranceEnd::Stopped;
        if let Some(p) = self.playing.take() {
            if p.id != 0 {
                self.utterance_ended(p.id, p.capture_ns, pose, now_ns, stopped, out);
            }
        }
        if let Some(s) = self.speaking.take() {
            self.utterance_ended(s.id, s.capture_ns, pose, now_ns, stopped, out);
        }
        while let Some(q) = self.queue.pop_front() {
            self.utterance_ended(q.id, q.capture_ns, pose, now_ns, stopped, out);
        }
        self.mode = Mode::Idle;
        self.persist();
        if let Err(e) = held.and(silenced) {
            // Held and rested once the robot answers again.
            return self.robot_failed(e, now_ns, out);
        }
        self.go_to_rest(now_ns, out);
    }

    /// Lets the robot move again after a stop: speech requests are taken and imitation
    /// follows the next pose (the robot waits at rest until then).
    pub fn release(&mut self) {
        if !self.stopped {
            return;
        }
        self.stopped = false;
        self.persist();
        tracing::info!("released: the robot may move again");
    }

    /// Whether the sink is streaming poses to the robot.
    pub fn imitating(&self) -> bool {
        matches!(self.mode, Mode::Imitating { .. }) && self.playing.is_none()
    }

    /// Answers a speech request: accepted with id, duration and units, or refused.
    pub fn accept(&mut self, request: &SpeechRequest, now_ns: u64) -> SpeechResponse {
        if self.stopped {
            return SpeechResponse::refused(STOPPED_REASON);
        }
        let text = request.text().trim();
        if text.is_empty() {
            return SpeechResponse::refused("the text is empty");
        }
        let waiting =
            self.queue.len() + usize::from(self.playing.as_ref().is_some_and(|p| p.id != 0));
        if waiting >= self.config.queue_limit as usize {
            return SpeechResponse::refused(&format!(
                "busy: {waiting} utterances playing or waiting (queue_limit {})",
                self.config.queue_limit
            ));
        }
        // The robot gets the text as it is; espeak-ng and the estimates only its words.
        let tagged = match TaggedText::parse(text) {
            Ok(t) => t,
            Err(e) => return SpeechResponse::refused(&format!("malformed NAOqi tag: {e}")),
        };
        let timed = self.estimators.estimate_timed(
            &tagged,
            request.duration(),
            request.wav_path().map(Path::new),
            self.config.beats,
        );
        let estimate = timed.estimate;
        if let Some(why) = &estimate.fallback_reason {
            tracing::warn!("duration by the rate estimator: {why}");
        }
        if let Some(e) = &timed.rhythm_error {
            if std::mem::replace(&mut self.rhythm_failed, true) {
                tracing::debug!("no rhythm for the beats: {e}");
            } else {
                tracing::warn!(
                    "no rhythm for the beats, the gestures are planned without them: {e} \
                     (logged once; later failures at debug)"
                );
            }
        }
        let beats = timed.rhythm.as_ref().map(SpeechBeats::from);
        let units = units_needed(estimate.seconds, self.config.pose_rate_hz).max(1);
        let id = self.next_id;
        self.next_id += 1;
        tracing::info!(
            id,
            duration_s = estimate.seconds,
            source = ?estimate.source,
            units,
            text,
            "utterance accepted"
        );
        let queued = Queued {
            id,
            text: text.to_string(),
            duration_s: estimate.seconds,
            units,
            capture_ns: now_ns,
            beats,
        };
        // The answer says how long the robot's own voice will take, at the pace measured
        // on it. The queue keeps the estimate itself, scaled when the utterance starts by
        // the pace of that moment.
        let (expected_s, expected_units) = self.at_voice_pace(&queued);
        self.queue.push_back(queued);
        // Kept before the answer goes out: an accepted utterance is never lost to a crash.
        self.persist();
        SpeechResponse::accepted(id, expected_s, expected_units)
    }

    /// `q`'s speech length (s) and units at the pace measured on the robot's voice: the
    /// pace its beats are planned at. Only an utterance timed word by word is planned on
    /// the voice; the others keep their estimate.
    fn at_voice_pace(&self, q: &Queued) -> (f32, u32) {
        if q.beats.is_some() && self.voice_rate != 1.0 {
            let speech_s = q.duration_s * self.voice_rate as f32;
            (
                speech_s,
                units_needed(speech_s, self.config.pose_rate_hz).max(1),
            )
        } else {
            (q.duration_s, q.units)
        }
    }

    /// A retargeted pose arrived: streamed to the robot when nothing else plays.
    pub fn on_pose(&mut self, pose: &Pose, now_ns: u64, out: &mut dyn Outbox) {
        if !self.config.imitate || self.stopped || self.busy() || now_ns < self.retry_at_ns {
            return;
        }
        // The person is back: a move to rest gives way to imitation.
        let took_over = self.playing.take().is_some();
        if took_over {
            let _ = self.robot.stop_motion();
        }
        // Imitation starts from where the robot is, not from the last command sent: it
        // may be between keyframes, or still on a trajectory a sink killed before this
        // one left running. The safety filter checks the motion from there, which is the
        // motion the robot makes.
        if took_over || !matches!(self.mode, Mode::Imitating { .. }) {
            match self.robot.current_pose() {
                Ok(here) => self.last_command = safe_pose(&here).0,
                Err(e) => return self.robot_failed(e, now_ns, out),
            }
        }
        self.mode = Mode::Imitating {
            last_pose_ns: now_ns,
        };
        let dt = (secs(now_ns.saturating_sub(self.last_command_ns)) as f32).min(MAX_STREAM_STEP_S);
        let step = filter_step(&self.last_command, &pose.joints, dt, self.config.speed_cap);
        let (command, clamped) = (step.command, step.changed);
        if step.avoided_collision != self.avoiding_collision {
            self.avoiding_collision = step.avoided_collision;
            if step.avoided_collision {
                tracing::info!("imitation: the pose asked for would collide with the body; stopping short or deflecting");
            } else {
                tracing::info!("imitation: the pose asked for is clear of the body again");
            }
        }
        match self.robot.set_pose(&command, self.config.speed_cap) {
            Ok(()) => {
                self.last_command = command;
                self.last_command_ns = now_ns;
                let capture = pose.header.capture_ns;
                out.publish(event(
                    RobotEventKind::Command,
                    0,
                    command,
                    capture,
                    now_ns,
                    clamped,
                ));
            }
            Err(e) => self.robot_failed(e, now_ns, out),
        }
    }

    /// The 20 ms step: advances the robot, publishes due keyframes, ends utterances,
    /// starts the next one, watches for a lost upstream.
    pub fn tick(&mut self, now_ns: u64, units: &mut dyn UnitsSource, out: &mut dyn Outbox) {
        if let Err(e) = self.robot.tick(now_ns) {
            self.robot_failed(e, now_ns, out);
        }
        // Due keyframes first: they were reached before a re-anchor replaces the rest.
        self.publish_due(now_ns, out);
        self.follow_voice(now_ns, out);
        self.extend_if_speaking(now_ns, units, out);
        self.finish_if_done(now_ns, out);
        if self.playing.is_none() && now_ns >= self.retry_at_ns {
            if let Some(next) = self.queue.pop_front() {
                self.start_utterance(next, now_ns, units, out);
            }
        }
        match self.mode {
            Mode::Imitating { last_pose_ns }
                if self.playing.is_none()
                    && secs(now_ns.saturating_sub(last_pose_ns))
                        > self.config.lost_pose_s as f64 =>
            {
                tracing::warn!(
                    "no pose for {:.1} s while imitating: holding, then going to rest",
                    self.config.lost_pose_s
                );
                let _ = self.robot.stop_motion();
                self.hold(now_ns);
            }
            Mode::Holding { until_ns } if self.playing.is_none() && now_ns >= until_ns => {
                self.mode = Mode::Idle;
                self.go_to_rest(now_ns, out);
            }
            _ => {}
        }
    }

    fn hold(&mut self, now_ns: u64) {
        self.mode = Mode::Holding {
            until_ns: now_ns + (self.config.hold_s.max(0.0) as f64 * 1e9) as u64,
        };
    }

    /// A robot call failed: drop what plays (its Done is published), hold, then rest
    /// once the robot answers again.
    fn robot_failed(&mut self, e: RobotError, now_ns: u64, out: &mut dyn Outbox) {
        tracing::warn!("robot: {e}; holding, then going to rest");
        if let Some(p) = self.playing.take() {
            if p.id != 0 {
                self.utterance_done(p.id, p.capture_ns, self.last_command, now_ns, out);
            }
        } else if let Some(s) = self.speaking.take() {
            self.utterance_done(s.id, s.capture_ns, self.last_command, now_ns, out);
        }
        self.retry_at_ns = now_ns + (RETRY_S * 1e9) as u64;
        self.hold(now_ns);
    }

    fn publish_due(&mut self, now_ns: u64, out: &mut dyn Outbox) {
        let Some(p) = &mut self.playing else { return };
        let t = &p.filtered.trajectory;
        while p.published < t.poses.len() {
            let due = p.start_ns + (t.times[p.published] as f64 * 1e9) as u64;
            if due > now_ns {
                break;
            }
            let pose = t.poses[p.published];
            let clamped = p.filtered.clamped[p.published];
            out.publish(event(
                RobotEventKind::Command,
                p.id,
                pose,
                p.capture_ns,
                due,
                clamped,
            ));
            self.last_command = pose;
            self.last_command_ns = due;
            p.published += 1;
        }
    }

    fn finish_if_done(&mut self, now_ns: u64, out: &mut dyn Outbox) {
        let Some(p) = &self.playing else { return };
        let (id, capture, end_ns, resting_tail) = (p.id, p.capture_ns, p.end_ns(), p.resting_tail);
        let trajectory_s = p.filtered.trajectory.duration() as f64;
        if now_ns < end_ns {
            // The robot finished speaking before the gestures (the estimate was long):
            // trim them, and go to rest gently, so the robot never gestures in silence.
            if id == 0 || resting_tail || secs(end_ns - now_ns) < TRIM_MIN_S {
                return;
            }
            match self.robot.speech_done() {
                Ok(false) => return,
                Ok(true) => {
                    tracing::info!(
                        id,
                        "speech ended {:.1} s before the gestures: trimming them",
                        secs(end_ns - now_ns)
                    );
                    let _ = self.robot.stop_motion();
                    if self.start_rest(now_ns, id, capture, out) {
                        return;
                    }
                    // Already at rest: the utterance is done now.
                }
                Err(e) => return self.robot_failed(e, now_ns, out),
            }
        }
        if id != 0 {
            let speech_done = match self.robot.speech_done() {
                Ok(done) => done,
                Err(e) => return self.robot_failed(e, now_ns, out),
            };
            let overdue = secs(now_ns - end_ns) > SPEECH_GRACE_S.max(trajectory_s);
            if !speech_done && !overdue {
                return;
            }
            if overdue {
                tracing::warn!(id, "speech never reported done; ending the utterance");
            }
            // The filter may have kept the end from reaching rest: finish gently.
            if !resting_tail
                && !at_rest(&self.last_command)
                && self.start_rest(now_ns, id, capture, out)
            {
                return;
            }
            let pose = self.robot.current_pose().unwrap_or(self.last_command);
            self.utterance_done(id, capture, pose, now_ns, out);
        }
        self.playing = None;
        self.mode = Mode::Idle;
    }

    /// Asks `source` for `units` slots' worth of candidates (seeded by utterance `id` and
    /// `part`: 0 for the utterance, then one per extension), chooses the smoothest, and
    /// time-slices and filters them from `start`; with `beats` (and the speech's
    /// `duration_s`), plans them on the beats instead ([`plan_beats`], which needs no more
    /// units than the slicer: its phrases play them at most 1.5 times slower). None when
    /// the generator fails.
    fn plan(
        &self,
        start: &JointPose,
        units: u32,
        id: u64,
        part: u32,
        beats: Option<(&SpeechBeats, f32)>,
        source: &mut dyn UnitsSource,
    ) -> Option<Planned> {
        let wanted = units as usize * self.config.candidates as usize;
        let mut candidates = Vec::with_capacity(wanted);
        for (k, count) in unit_requests(wanted as u32).into_iter().enumerate() {
            if source.interrupted() {
                return None;
            }
            let seed = self
                .seed_base
                .wrapping_add(id.wrapping_mul(1 << 20))
                .wrapping_add(u64::from(part) << 12)
                .wrapping_add(k as u64);
            match source.units(count, seed) {
                Ok(units) => candidates.extend(units),
                Err(e) => {
                    tracing::error!(id, "no units from the generator: {e:#}");
                    return None;
                }
            }
        }
        let mut beat_times = Vec::new();
        let sliced = match beats {
            Some((beats, duration_s)) if !candidates.is_empty() => {
                let planned = plan_beats(
                    start,
                    &candidates,
                    &beats.onsets_s,
                    &beats.pauses_s,
                    duration_s,
                    &self.slicing,
                    &self.beat_settings,
                );
                let at: Vec<String> = planned.beats.iter().map(|b| format!("{b:.3}")).collect();
                tracing::info!(
                    id,
                    beats = planned.beats.len(),
                    onsets = beats.onsets_s.len(),
                    at_s = at.join(" "),
                    "gestures planned on the beats of the words{}",
                    if planned.beats.is_empty() {
                        " (none fits: the units in a row)"
                    } else {
                        ""
                    }
                );
                beat_times = planned.beats;
                planned.sliced
            }
            _ => {
                let chosen = choose_units(&candidates, units as usize, start);
                if chosen.is_empty() {
                    return None;
                }
                time_slice(start, &chosen, &self.slicing)
            }
        };
        if sliced.trajectory.poses.is_empty() {
            return None;
        }
        let filtered = filter_trajectory_holding(
            start,
            &sliced.trajectory,
            &sliced.holds,
            self.config.speed_cap,
        );
        if filtered.clamped_total() > 0 {
            tracing::info!(
                id,
                clamped = filtered.clamped_total(),
                avoided_collisions = filtered.avoided_collisions,
                "safety filter changed values"
            );
        }
        Some(Planned {
            filtered,
            gesture_poses: sliced.gesture_poses,
            beats: beat_times,
        })
    }

    /// When to decide on extending a trajectory started at `start_ns`: as `filtered`'s
    /// gestures (its first `gesture_poses` poses) begin to fade into rest, but not before
    /// `EXTEND_SLACK_S` past `speech_s`, the estimated speech (none for an extension,
    /// where the speech has outlasted its estimate already). None when extending is off.
    fn extend_at(
        &self,
        filtered: &Filtered,
        gesture_poses: usize,
        start_ns: u64,
        speech_s: Option<f32>,
    ) -> Option<u64> {
        let fade_s = f64::from(
            *filtered
                .trajectory
                .times
                .get(gesture_poses.checked_sub(1)?)?,
        );
        let speech_end_s = speech_s.map_or(0.0, |s| f64::from(s) + EXTEND_SLACK_S);
        (self.config.extend_s > 0.0).then(|| start_ns + (fade_s.max(speech_end_s) * 1e9) as u64)
    }

    fn start_utterance(
        &mut self,
        q: Queued,
        now_ns: u64,
        source: &mut dyn UnitsSource,
        out: &mut dyn Outbox,
    ) {
        let start = match self.robot.current_pose() {
            Ok(p) => safe_pose(&p).0,
            Err(e) => {
                self.queue.push_front(q);
                return self.robot_failed(e, now_ns, out);
            }
        };
        // A voice measured slower or faster than the estimates: the plan at its pace.
        let plan_rate = self.voice_rate;
        let (speech_s, units) = self.at_voice_pace(&q);
        let beats = q.beats.as_ref().map(|b| b.scaled(plan_rate as f32));
        let planned = match self.plan(
            &start,
            units,
            q.id,
            0,
            beats.as_ref().map(|b| (b, speech_s)),
            source,
        ) {
            Some(planned) => planned,
            // A stop came while planning: the utterance waits, and the stop ends it.
            None if source.interrupted() => return self.queue.push_front(q),
            None => {
                tracing::warn!(id = q.id, "speaking without gestures");
                let rest =
                    rest_trajectory(&start, self.config.rest_speed, self.config.pose_rate_hz);
                Planned {
                    filtered: filter_trajectory(&start, &rest, self.config.speed_cap),
                    gesture_poses: 0,
                    beats: Vec::new(),
                }
            }
        };
        let (filtered, here) = match self.refit_from_robot(planned.filtered) {
            Ok(f) => f,
            Err(e) => {
                self.queue.push_front(q);
                return self.robot_failed(e, now_ns, out);
            }
        };
        if let Err(e) = self.robot.start_trajectory(&filtered.trajectory) {
            self.queue.push_front(q);
            return self.robot_failed(e, now_ns, out);
        }
        // A voice that tells where it is gets a bookmark before each word.
        let bookmarked = beats
            .as_ref()
            .filter(|b| planned.gesture_poses > 0 && !b.words.is_empty())
            .filter(|_| self.robot.hears_bookmarks())
            .map(|b| insert_bookmarks(&q.text, &b.words));
        let said = bookmarked.as_ref().map_or(q.text.as_str(), |b| &b.text);
        if let Err(e) = self.robot.start_speech(said, speech_s) {
            tracing::warn!(id = q.id, "speech did not start: {e}");
        }
        tracing::info!(
            id = q.id,
            units = if planned.gesture_poses > 0 { units } else { 0 },
            beats = planned.beats.len(),
            bookmarks = bookmarked.as_ref().map_or(0, |b| b.plan_s.len()),
            poses = filtered.trajectory.poses.len(),
            trajectory_s = filtered.trajectory.duration(),
            speech_s,
            "utterance started"
        );
        out.publish(event(
            RobotEventKind::UtteranceStarted,
            q.id,
            start,
            q.capture_ns,
            now_ns,
            0,
        ));
        self.mode = Mode::Idle;
        self.speaking = Some(Speaking {
            id: q.id,
            text: q.text.clone(),
            capture_ns: q.capture_ns,
            started_ns: now_ns,
            speech_end_ns: now_ns + (f64::from(speech_s.max(0.0)) * 1e9) as u64,
            voice_rate: None,
        });
        let voice = bookmarked.map(|b| {
            let first_s = f64::from(b.plan_s.first().copied().unwrap_or(0.0));
            let wait_s = first_s * RATE_RANGE.1 + FIRST_BOOKMARK_WAIT_S;
            Box::new(VoiceFollow {
                following: Following::new(
                    &b,
                    filtered.trajectory.clone(),
                    &planned.beats,
                    planned.gesture_poses,
                    speech_s,
                ),
                from: here,
                plan_rate,
                speech_started_ns: now_ns,
                first_deadline_ns: now_ns + (wait_s * 1e9) as u64,
            })
        });
        self.playing = Some(Playing {
            id: q.id,
            capture_ns: q.capture_ns,
            extend_at_ns: self.extend_at(&filtered, planned.gesture_poses, now_ns, Some(speech_s)),
            filtered,
            start_ns: now_ns,
            published: 0,
            resting_tail: false,
            extensions: 0,
            voice,
        });
        self.persist();
    }

    /// Takes the bookmarks the robot's voice reached and, when the voice has drifted from
    /// the plan, re-times the rest of the utterance on the voice's clock and sends it from
    /// where the robot is now ([`crate::voice`]). A voice that sends no bookmark in time
    /// leaves the plan as it is.
    fn follow_voice(&mut self, now_ns: u64, out: &mut dyn Outbox) {
        self.marks.clear();
        self.robot.voice_marks(&mut self.marks);
        let Some(mut p) = self.playing.take() else {
            return;
        };
        let result = self.keep_in_step(&mut p, now_ns);
        self.playing = Some(p);
        match result {
            Ok(true) => self.persist(),
            Ok(false) => {}
            Err(e) => self.robot_failed(e, now_ns, out),
        }
    }

    /// [`Sink::follow_voice`] for `p` (taken out of `self.playing`); true when it was
    /// re-anchored.
    fn keep_in_step(&mut self, p: &mut Playing, now_ns: u64) -> Result<bool, RobotError> {
        let Some(v) = p.voice.as_deref_mut() else {
            return Ok(false);
        };
        let started_ns = v.speech_started_ns;
        let heard = self
            .marks
            .iter()
            .map(|m| (m.number, secs(m.at_ns.saturating_sub(started_ns))));
        let voice_now_s = secs(now_ns.saturating_sub(started_ns));
        let retimed = v.following.hear(heard, voice_now_s);
        let clock = &v.following.clock;
        // The voice's rate moves only with a bookmark: refitted when some came, not every
        // cycle.
        if let Some(s) = self
            .speaking
            .as_mut()
            .filter(|s| s.id == p.id && !self.marks.is_empty())
        {
            s.voice_rate = clock.rate_against_estimate(v.plan_rate);
        }
        if !clock.heard_any() {
            if now_ns >= v.first_deadline_ns {
                let waited_s = secs(now_ns - started_ns);
                if std::mem::replace(&mut self.bookmarks_missing_logged, true) {
                    tracing::debug!(id = p.id, "no bookmark from the voice: on the plan");
                } else {
                    tracing::warn!(
                        id = p.id,
                        "the robot's voice sent no bookmark in {waited_s:.1} s: the gestures \
                         follow the plan, not the voice (logged once; later ones at debug)"
                    );
                }
                p.voice = None;
            }
            return Ok(false);
        }
        let Some(retimed) = retimed else {
            return Ok(false);
        };
        // Where the robot is, and what it does until the new trajectory takes over, as the
        // one it follows has them: asking it would take a round trip, and stopping it
        // first would show as a halt.
        let elapsed_s = secs(now_ns.saturating_sub(p.start_ns));
        let here = trajectory_at(&v.from, &p.filtered.trajectory, elapsed_s);
        let (rest, gesture_poses) = retimed.after(&p.filtered.trajectory, &v.from, elapsed_s);
        let filtered = filter_trajectory(&here, &rest, self.config.speed_cap);
        // A new angleInterpolation on the same joints takes over from the one running.
        self.robot.start_trajectory(&filtered.trajectory)?;
        tracing::info!(
            id = p.id,
            rate = format!("{:.2}", retimed.rate),
            drift_s = format!("{:+.2}", retimed.drift_s),
            "the voice is off the plan: re-anchoring the rest of the utterance on it"
        );
        v.from = here;
        let speech_left_s = retimed.speech_left_s;
        p.extend_at_ns =
            self.extend_at(&filtered, gesture_poses, now_ns, Some(speech_left_s as f32));
        p.filtered = filtered;
        p.start_ns = now_ns;
        p.published = 0;
        if let Some(s) = self.speaking.as_mut().filter(|s| s.id == p.id) {
            s.speech_end_ns = now_ns + (speech_left_s * 1e9) as u64;
        }
        Ok(true)
    }

    /// The speech outlasts its estimate: just before the gestures fade into rest, while
    /// the robot still speaks, `extend_s` more of them continue from where the robot is,
    /// and again after those, until the speech ends (then the trim above cuts the rest)
    /// or the extensions reach `SPEECH_GRACE_S`.
    fn extend_if_speaking(
        &mut self,
        now_ns: u64,
        source: &mut dyn UnitsSource,
        out: &mut dyn Outbox,
    ) {
        let Some(p) = &mut self.playing else { return };
        let Some(at) = p.extend_at_ns else { return };
        if now_ns + EXTEND_LEAD_NS < at {
            return;
        }
        p.extend_at_ns = None;
        let (id, capture_ns, extensions) = (p.id, p.capture_ns, p.extensions + 1);
        // A move to rest (id 0) never has a decision due: only utterances are extended.
        if f64::from(extensions) * f64::from(self.config.extend_s) > SPEECH_GRACE_S {
            return;
        }
        match self.robot.speech_done() {
            Ok(false) => {}
            Ok(true) => return,
            Err(e) => return self.robot_failed(e, now_ns, out),
        }
        let start = match self.robot.current_pose() {
            Ok(pose) => safe_pose(&pose).0,
            Err(e) => return self.robot_failed(e, now_ns, out),
        };
        let units = units_needed(self.config.extend_s, self.config.pose_rate_hz).max(1);
        let Some(Planned {
            filtered,
            gesture_poses,
            ..
        }) = self.plan(&start, units, id, extensions, None, source)
        else {
            return;
        };
        let filtered = match self.refit_from_robot(filtered) {
            Ok((f, _)) => f,
            Err(e) => return self.robot_failed(e, now_ns, out),
        };
        if let Err(e) = self.robot.start_trajectory(&filtered.trajectory) {
            return self.robot_failed(e, now_ns, out);
        }
        tracing::info!(
            id,
            units,
            extension = extensions,
            "the speech outlasts its estimate: extending the gestures"
        );
        self.playing = Some(Playing {
            id,
            capture_ns,
            extend_at_ns: self.extend_at(&filtered, gesture_poses, now_ns, None),
            filtered,
            start_ns: now_ns,
            published: 0,
            resting_tail: false,
            extensions,
            voice: None,
        });
        // The speech lasts at least as long as the gestures now planned for it.
        let extended_to = now_ns + (f64::from(self.config.extend_s) * 1e9) as u64;
        if let Some(s) = &mut self.speaking {
            s.speech_end_ns = s.speech_end_ns.max(extended_to);
        }
        self.persist();
    }

    /// Stops what the robot does and filters `planned` again from where it is then.
    /// Planning waits for the generator (seconds, when it is being restarted) while the
    /// robot goes on moving: a trajectory planned from the pose read before would start
    /// with a jump from where the robot has got to since.
    fn refit_from_robot(&mut self, planned: Filtered) -> Result<(Filtered, JointPose), RobotError> {
        let _ = self.robot.stop_motion();
        let here = safe_pose(&self.robot.current_pose()?).0;
        let mut refit = filter_trajectory(&here, &planned.trajectory, self.config.speed_cap);
        for (total, before) in refit.clamped.iter_mut().zip(&planned.clamped) {
            *total = (*total).max(*before);
        }
        refit.avoided_collisions = refit.avoided_collisions.max(planned.avoided_collisions);
        Ok((refit, here))
    }

    /// Starts a gentle move to rest as utterance `id` (0: no utterance). False when the
    /// robot is already there or could not be reached.
    fn start_rest(&mut self, now_ns: u64, id: u64, capture_ns: u64, out: &mut dyn Outbox) -> bool {
        let start = match self.robot.current_pose() {
            Ok(p) => safe_pose(&p).0,
            Err(e) => {
                self.robot_failed(e, now_ns, out);
                return false;
            }
        };
        if at_rest(&start) {
            return false;
        }
        let trajectory = rest_trajectory(&start, self.config.rest_speed, self.config.pose_rate_hz);
        let filtered = filter_trajectory(&start, &trajectory, self.config.rest_speed);
        if let Err(e) = self.robot.start_trajectory(&filtered.trajectory) {
            self.robot_failed(e, now_ns, out);
            return false;
        }
        self.playing = Some(Playing {
            id,
            capture_ns,
            filtered,
            start_ns: now_ns,
            published: 0,
            resting_tail: true,
            extend_at_ns: None,
            extensions: 0,
            voice: None,
        });
        if id != 0 {
            self.persist();
        }
        true
    }

    fn go_to_rest(&mut self, now_ns: u64, out: &mut dyn Outbox) {
        if self.start_rest(now_ns, 0, now_ns, out) {
            tracing::info!("going to rest");
        }
    }

    /// On exit: ends what plays and drops what waits (publishing their Done), holds,
    /// goes to rest, and restores the robot. `sleep_until` advances time (the real clock
    /// in the node, a simulated one in tests).
    pub fn shutdown(
        &mut self,
        clock: &dyn gesticulate_runtime::clock::Clock,
        out: &mut dyn Outbox,
    ) -> Result<(), RobotError> {
        let now = clock.now_ns();
        let _ = self.robot.stop_motion();
        if let Some(p) = self.playing.take() {
            if p.id != 0 {
                self.utterance_done(p.id, p.capture_ns, self.last_command, now, out);
            }
        }
        if let Some(s) = self.speaking.take() {
            self.utterance_done(s.id, s.capture_ns, self.last_command, now, out);
        }
        while let Some(q) = self.queue.pop_front() {
            tracing::warn!(id = q.id, "exiting: utterance dropped");
            self.utterance_done(q.id, q.capture_ns, self.last_command, now, out);
        }
        let cycle = crate::sim::CYCLE_NS;
        let hold_until = now + (self.config.hold_s.max(0.0) as f64 * 1e9) as u64;
        let mut t = now;
        while t < hold_until {
            t += cycle;
            clock.sleep_until(t);
            self.robot.tick(t)?;
        }
        self.retry_at_ns = 0;
        self.mode = Mode::Idle;
        if self.start_rest(t, 0, t, out) {
            tracing::info!("exiting: going to rest");
            let end = self.playing.as_ref().map(Playing::end_ns).unwrap_or(t);
            while t < end + cycle {
                t += cycle;
                clock.sleep_until(t);
                self.robot.tick(t)?;
                self.publish_due(t, out);
            }
            self.playing = None;
        }
        self.robot.release()
    }
}

/// A units source over the bus.
struct BusUnits<'a> {
    client: &'a gesticulate_runtime::bus::UnitsClient,
    timeout: Duration,
    stop: &'a gesticulate_runtime::bus::StopListener,
}

impl UnitsSource for BusUnits<'_> {
    fn units(&mut self, count: u32, seed: u64) -> anyhow::Result<Vec<Unit>> {
        let mut out = Vec::with_capacity(count as usize);
        self.client.request(count, seed, self.timeout, &mut out)?;
        Ok(out)
    }

    fn interrupted(&self) -> bool {
        self.stop.asked()
    }
}

/// Obeys what `gesticulate/stop` asked since the last look, if anything: the sink
/// node's first act on every wake-up (and `gesticulate bench`'s stop row's).
pub fn obey_stop(
    stop: &gesticulate_runtime::bus::StopListener,
    sink: &mut Sink,
    now_ns: u64,
    out: &mut dyn Outbox,
) {
    if let Some(command) = stop.take() {
        sink.on_stop(command, now_ns, out);
    }
}

struct BusOutbox<'a> {
    publisher: &'a mut gesticulate_runtime::bus::Publisher<RobotCommand>,
}

impl Outbox for BusOutbox<'_> {
    fn publish(&mut self, message: RobotCommand) {
        if let Err(e) = self.publisher.publish(message) {
            tracing::warn!("cannot publish on gesticulate/robot: {e}");
        }
    }
}

/// Runs the sink node until SIGINT/SIGTERM, then brings the robot to rest.
pub fn run(config: SinkConfig, url: &crate::backend::RobotUrl) -> anyhow::Result<()> {
    use anyhow::Context;
    use gesticulate_runtime::bus::{Bus, Flow, Wake};
    use gesticulate_runtime::clock::{Clock, SystemClock};
    use gesticulate_runtime::services::{self, Delivery};

    config.validate()?;
    let bus = Bus::new("sink")?;
    // iceoryx2 installs its SIGTERM/SIGINT handler at its first wait: now, so that a stop
    // asked while the robot is being prepared ends in the shutdown that restores it,
    // rather than in the default action (death, the robot left as prepared).
    bus.sleep(Duration::ZERO);
    // The ports first: a failure there (a service a crashed node left half made) ends
    // the sink before it has changed anything on the robot.
    let stop = bus.stop_listener()?;
    let speech = bus.speech_server()?;
    let units = bus.units_client()?;
    let poses = bus.subscriber(&services::POSE, Delivery::Newest)?;
    // The sim writes the person it imitates beside the robot.
    let skeletons = match url {
        crate::backend::RobotUrl::Sim { .. } => {
            Some(bus.subscriber(&services::SKELETON, Delivery::Newest)?)
        }
        _ => None,
    };
    let mut publisher = bus.publisher(&services::ROBOT)?;
    let state = StateFile::for_graph(&config.robot);
    let opened = crate::backend::open_robot(
        url,
        config.dry_run,
        &config.robot_access()?,
        Some(state.clone()),
    )
    .context("cannot open the robot")?;
    if let Some(o) = &opened.sim_outputs {
        tracing::info!(
            pose_csv = %o.pose_csv.display(),
            speech_csv = %o.speech_csv.display(),
            human_csv = %o.human_csv.display(),
            "sim writes"
        );
    }
    let human_feed = opened.human_feed.clone();
    let mut robot = opened.robot;
    tracing::info!(robot = robot.name(), "preparing the robot");
    robot.prepare().context("cannot prepare the robot")?;

    let clock = SystemClock;
    let units_timeout = Duration::from_secs_f32(config.units_timeout_s.max(0.1));
    let mut sink = Sink::new(config, robot, clock.now_ns());
    sink.recover(
        state,
        clock.now_ns(),
        &mut BusOutbox {
            publisher: &mut publisher,
        },
    );
    tracing::info!("sink ready: serving gesticulate/speech");

    let stopped = bus.run(
        &[&stop, &speech, &poses],
        Some(Duration::from_millis(20)),
        |wake| {
            let now = clock.now_ns();
            let mut out = BusOutbox {
                publisher: &mut publisher,
            };
            // Before anything else of this wake-up: nothing moves after a stop.
            obey_stop(&stop, &mut sink, now, &mut out);
            speech.serve_pending(|request| sink.accept(request, now))?;
            if let Some(pose) = poses.latest()? {
                sink.on_pose(&pose, now, &mut out);
            }
            if let (Some(feed), Some(sub)) = (&human_feed, &skeletons) {
                if let Some(s) = sub.latest()? {
                    *feed.lock().unwrap_or_else(|e| e.into_inner()) = Some(s);
                }
            }
            if wake == Wake::Tick {
                let mut source = BusUnits {
                    client: &units,
                    timeout: units_timeout,
                    stop: &stop,
                };
                sink.tick(now, &mut source, &mut out);
                // A stop that came while the tick waited for the generator.
                obey_stop(&stop, &mut sink, clock.now_ns(), &mut out);
            }
            Ok(Flow::Continue)
        },
    )?;
    tracing::info!(?stopped, "sink stopping: holding, then going to rest");
    let mut out = BusOutbox {
        publisher: &mut publisher,
    };
    sink.shutdown(&clock, &mut out)
        .context("while going to rest on exit")?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::LogRobot;
    use gesticulate_runtime::clock::SimClock;
    use gesticulate_runtime::pepper::PepperJoint;
    use gesticulate_runtime::UNIT_POSES;

    /// Units of a beat gesture around a raised right forearm, varying with the seed.
    fn beat_units(count: u32, seed: u64) -> anyhow::Result<Vec<Unit>> {
        Ok((0..count)
            .map(|i| {
                let mut u = Unit::default();
                let phase = (seed as f32 * 0.37 + i as f32 * 0.9).sin();
                for k in 0..UNIT_POSES {
                    let mut p = REST_POSE;
                    p[PepperJoint::RShoulderPitch.index()] = 0.9 + 0.15 * phase + 0.03 * k as f32;
                    p[PepperJoint::RElbowRoll.index()] = 1.0 + 0.1 * phase;
                    u.poses[k] = p;
                }
                u
            })
            .collect())
    }

    #[test]
    fn imitation_starts_from_where_the_robot_is_not_from_the_last_command() {
        // A trajectory the sink did not send (a killed sink's, still running) has taken the
        // robot's right arm forward; the first imitated pose is filtered from there.
        let dir = tempfile::tempdir().unwrap();
        let mut sink = sink_with_log(dir.path(), SinkConfig::default());
        let mut forward = REST_POSE;
        forward[PepperJoint::RShoulderPitch.index()] = 0.3;
        let left_running = crate::robot::Trajectory {
            times: vec![1.0],
            poses: vec![forward],
        };
        sink.robot.start_trajectory(&left_running).unwrap();
        sink.robot.tick(1_500_000_000).unwrap();
        assert_eq!(sink.last_command, REST_POSE);
        let pose = Pose {
            joints: forward,
            ..Default::default()
        };
        let mut out = Vec::new();
        sink.on_pose(&pose, 1_520_000_000, &mut out);
        let sent = out.last().expect("a command");
        assert_eq!(
            sent.joints, forward,
            "no motion: the robot is there already"
        );
    }

    fn sink_with_log(dir: &Path, config: SinkConfig) -> Sink {
        let robot = LogRobot::create(&dir.join("cmd.csv")).unwrap();
        Sink::new(config, Box::new(robot), 0)
    }

    fn run_for(sink: &mut Sink, from_ns: u64, seconds: f64, out: &mut Vec<RobotCommand>) -> u64 {
        let mut t = from_ns;
        let end = from_ns + (seconds * 1e9) as u64;
        let mut source = beat_units;
        while t < end {
            t += crate::sim::CYCLE_NS;
            sink.tick(t, &mut source, out);
        }
        t
    }

    /// A log robot whose speech ends after `speech_s`, whatever the estimate said (a real
    /// robot whose voice is faster or slower than the estimate).
    struct TimedSpeech {
        inner: LogRobot,
        speech_s: f64,
        started_ns: Option<u64>,
        now_ns: u64,
        /// Its voice's bookmarks (none: it reports none).
        bookmarking: Option<Bookmarking>,
    }

    impl crate::robot::Robot for TimedSpeech {
        fn name(&self) -> String {
            "timed-speech".into()
        }
        fn prepare(&mut self) -> Result<(), RobotError> {
            self.inner.prepare()
        }
        fn current_pose(&mut self) -> Result<[f32; 14], RobotError> {
            self.inner.current_pose()
        }
        fn start_trajectory(&mut self, t: &crate::robot::Trajectory) -> Result<(), RobotError> {
            self.inner.start_trajectory(t)
        }
        fn set_pose(&mut self, p: &[f32; 14], f: f32) -> Result<(), RobotError> {
            self.inner.set_pose(p, f)
        }
        fn start_speech(&mut self, text: &str, expected_s: f32) -> Result<(), RobotError> {
            self.started_ns = Some(self.now_ns);
            if let Some(b) = &mut self.bookmarking {
                b.start(text);
            }
            self.inner.start_speech(text, expected_s)
        }
        fn hears_bookmarks(&self) -> bool {
            self.bookmarking.as_ref().is_some_and(|b| b.voice.hears)
        }
        fn voice_marks(&mut self, marks: &mut Vec<VoiceMark>) {
            if let (Some(b), Some(started)) = (&mut self.bookmarking, self.started_ns) {
                b.reached(
                    secs(self.now_ns.saturating_sub(started)),
                    self.now_ns,
                    marks,
                );
            }
        }
        fn speech_done(&mut self) -> Result<bool, RobotError> {
            Ok(self
                .started_ns
                .is_some_and(|s| secs(self.now_ns.saturating_sub(s)) >= self.speech_s))
        }
        fn resume_speech(&mut self, _: u64) -> Result<(), RobotError> {
            Ok(())
        }
        fn stop_motion(&mut self) -> Result<(), RobotError> {
            self.inner.stop_motion()
        }
        fn stop_speech(&mut self) -> Result<(), RobotError> {
            self.started_ns.get_or_insert(self.now_ns);
            self.speech_s = 0.0;
            self.inner.stop_speech()
        }
        fn tick(&mut self, now_ns: u64) -> Result<(), RobotError> {
            self.now_ns = now_ns;
            self.inner.tick(now_ns)
        }
        fn release(&mut self) -> Result<(), RobotError> {
            self.inner.release()
        }
    }

    fn timed_speech_sink(dir: &Path, speech_s: f64, config: SinkConfig) -> Sink {
        let robot = TimedSpeech {
            inner: LogRobot::create(&dir.join("cmd.csv")).unwrap(),
            speech_s,
            started_ns: None,
            now_ns: 0,
            bookmarking: None,
        };
        Sink::new(config, Box::new(robot), 0)
    }

    /// The send time of the first message of `kind`, seconds.
    fn first_at(out: &[RobotCommand], kind: RobotEventKind) -> f64 {
        secs(
            out.iter()
                .find(|m| m.kind == kind as u8)
                .expect("an event")
                .send_ns,
        )
    }

    #[test]
    fn gestures_are_trimmed_when_the_speech_ends_early() {
        let dir = tempfile::tempdir().unwrap();
        let mut sink = timed_speech_sink(dir.path(), 2.0, SinkConfig::default());
        // Planned for 6 s of speech; the voice is done after 2 s.
        sink.accept(&request("a sentence", Some(6.0)), 0);
        let mut out = Vec::new();
        run_for(&mut sink, 0, 12.0, &mut out);
        let done = out
            .iter()
            .find(|m| m.kind == RobotEventKind::UtteranceDone as u8)
            .expect("the utterance ends");
        let started = out
            .iter()
            .find(|m| m.kind == RobotEventKind::UtteranceStarted as u8)
            .unwrap();
        let took = secs(done.send_ns - started.send_ns);
        assert!(
            took < 5.0,
            "trimmed: done after {took:.1} s, not the planned 6 s"
        );
        assert!(at_rest(&done.joints), "ends at rest");
    }

    #[test]
    fn gestures_are_extended_while_the_speech_goes_on() {
        let dir = tempfile::tempdir().unwrap();
        let config = SinkConfig {
            seed: Some(3),
            ..Default::default()
        };
        // Planned for 2 s of speech; the voice takes 5.
        let mut sink = timed_speech_sink(dir.path(), 5.0, config);
        sink.accept(&request("a long sentence", Some(2.0)), 0);
        let mut out = Vec::new();
        run_for(&mut sink, 0, 12.0, &mut out);
        let started = first_at(&out, RobotEventKind::UtteranceStarted);
        let done = first_at(&out, RobotEventKind::UtteranceDone) - started;
        assert!(
            (5.0..7.5).contains(&done),
            "the gestures last as long as the speech: done after {done:.2} s"
        );
        let commands: Vec<&RobotCommand> = out
            .iter()
            .filter(|m| m.kind == RobotEventKind::Command as u8)
            .collect();
        // Still gesturing, not resting, between the estimate's end and the speech's.
        let moving_late = commands.iter().any(|m| {
            let t = secs(m.send_ns) - started;
            (3.0..4.5).contains(&t) && !at_rest(&m.joints)
        });
        assert!(moving_late, "gestures go on past the 2 s estimate");
        // One utterance, every command inside the limits, times increasing, ends at rest.
        let mut last = 0;
        for m in &commands {
            assert_eq!(m.utterance_id, 1);
            assert!(m.send_ns >= last, "keyframes in time order");
            last = m.send_ns;
            for j in PepperJoint::ALL {
                let v = m.joints[j.index()];
                assert!(v >= j.limit().lower && v <= j.limit().upper, "{j:?} = {v}");
            }
        }
        let done_msg = out
            .iter()
            .find(|m| m.kind == RobotEventKind::UtteranceDone as u8)
            .unwrap();
        assert!(at_rest(&done_msg.joints), "ends at rest");
        assert_eq!(
            out.iter()
                .filter(|m| m.kind == RobotEventKind::UtteranceStarted as u8)
                .count(),
            1,
            "an extension is the same utterance"
        );
    }

    #[test]
    fn no_extension_when_it_is_off_or_the_speech_matches() {
        for (speech_s, extend_s) in [(5.0, 0.0), (2.0, 2.0)] {
            let dir = tempfile::tempdir().unwrap();
            let config = SinkConfig {
                extend_s,
                ..Default::default()
            };
            let mut sink = timed_speech_sink(dir.path(), speech_s, config);
            sink.accept(&request("a sentence", Some(2.0)), 0);
            let mut out = Vec::new();
            run_for(&mut sink, 0, 12.0, &mut out);
            let started = first_at(&out, RobotEventKind::UtteranceStarted);
            let last_gesture = out
                .iter()
                .filter(|m| m.kind == RobotEventKind::Command as u8 && !at_rest(&m.joints))
                .map(|m| secs(m.send_ns) - started)
                .fold(0.0, f64::max);
            assert!(
                last_gesture < 2.2,
                "speech {speech_s} s, extend_s {extend_s}: gestures until {last_gesture:.2} s"
            );
        }
    }

    fn request(text: &str, duration: Option<f32>) -> SpeechRequest {
        SpeechRequest::new(text, duration, None).unwrap()
    }

    #[test]
    fn a_ten_second_utterance_plays_38_units_within_limits_and_ends_at_rest() {
        let dir = tempfile::tempdir().unwrap();
        let mut sink = sink_with_log(
            dir.path(),
            SinkConfig {
                seed: Some(7),
                ..Default::default()
            },
        );
        let r = sink.accept(&request("Hello there.", Some(10.0)), 0);
        assert_eq!((r.accepted, r.id, r.units, r.duration_s), (1, 1, 38, 10.0));
        let mut out = Vec::new();
        run_for(&mut sink, 0, 12.0, &mut out);
        let kinds: Vec<_> = out
            .iter()
            .map(|m| RobotEventKind::from_u8(m.kind).unwrap())
            .collect();
        assert_eq!(kinds[0], RobotEventKind::UtteranceStarted);
        assert_eq!(*kinds.last().unwrap(), RobotEventKind::UtteranceDone);
        let commands: Vec<_> = out
            .iter()
            .filter(|m| m.kind == RobotEventKind::Command as u8)
            .collect();
        assert_eq!(commands.len(), 38 * 4);
        assert!(commands.iter().all(|c| c.utterance_id == 1));
        let span = secs(commands.last().unwrap().send_ns - out[0].send_ns);
        assert!((span - 38.0 * 4.0 / 15.0).abs() < 0.03, "{span}");
        for c in &commands {
            for j in PepperJoint::ALL {
                let (v, l) = (c.joints[j.index()], j.limit());
                assert!(v.is_finite() && v >= l.lower && v <= l.upper);
            }
        }
        assert_eq!(commands.last().unwrap().joints, REST_POSE);
        assert!(!sink.busy());
    }

    #[test]
    fn requests_are_refused_when_empty_or_over_the_queue_limit() {
        let dir = tempfile::tempdir().unwrap();
        let mut sink = sink_with_log(
            dir.path(),
            SinkConfig {
                queue_limit: 2,
                ..Default::default()
            },
        );
        let empty = sink.accept(&request("   ", None), 0);
        assert_eq!(empty.accepted, 0);
        assert!(empty.reason().contains("empty"));
        assert_eq!(sink.accept(&request("one", Some(1.0)), 0).id, 1);
        assert_eq!(sink.accept(&request("two", Some(1.0)), 0).id, 2);
        let busy = sink.accept(&request("three", Some(1.0)), 0);
        assert_eq!(busy.accepted, 0);
        assert!(busy.reason().contains("busy"), "{}", busy.reason());
        // One after the other: the second starts when the first is done.
        let mut out = Vec::new();
        run_for(&mut sink, 0, 4.0, &mut out);
        let events: Vec<_> = out
            .iter()
            .filter(|m| m.kind != RobotEventKind::Command as u8)
            .map(|m| (m.kind, m.utterance_id))
            .collect();
        assert_eq!(events, vec![(1, 1), (2, 1), (1, 2), (2, 2)]);
    }

    #[test]
    fn imitation_streams_filtered_poses_and_a_speech_request_preempts_it() {
        let dir = tempfile::tempdir().unwrap();
        let mut sink = sink_with_log(dir.path(), SinkConfig::default());
        let mut out = Vec::new();
        let mut pose = Pose {
            joints: REST_POSE,
            ..Default::default()
        };
        pose.joints[PepperJoint::LShoulderPitch.index()] = -2.0;
        pose.joints[PepperJoint::HeadYaw.index()] = f32::NAN;
        pose.header.capture_ns = 42;
        sink.on_pose(&pose, 20_000_000, &mut out);
        assert!(sink.imitating());
        let c = out[0];
        assert_eq!((c.utterance_id, c.header.capture_ns), (0, 42));
        assert_eq!(c.clamped, 2);
        // 20 ms at half of 7.34 rad/s.
        let moved = REST_POSE[2] - c.joints[2];
        assert!((moved - 0.5 * 7.33998 * 0.02).abs() < 1e-4, "{moved}");
        sink.accept(&request("now I talk", Some(1.0)), 30_000_000);
        sink.on_pose(&pose, 35_000_000, &mut out);
        assert_eq!(out.len(), 1, "no imitation while an utterance waits");
        run_for(&mut sink, 40_000_000, 0.1, &mut out);
        assert!(!sink.imitating());
        assert_eq!(out[1].kind, RobotEventKind::UtteranceStarted as u8);
        // The utterance starts from where imitation left the robot.
        assert_eq!(out[1].joints, c.joints);
    }

    #[test]
    fn a_lost_upstream_holds_then_rests() {
        let dir = tempfile::tempdir().unwrap();
        let mut sink = sink_with_log(dir.path(), SinkConfig::default());
        let mut out = Vec::new();
        let mut pose = Pose {
            joints: REST_POSE,
            ..Default::default()
        };
        pose.joints[PepperJoint::RShoulderPitch.index()] = 0.5;
        let mut t = 0;
        for _ in 0..50 {
            t += 20_000_000;
            sink.on_pose(&pose, t, &mut out);
            sink.tick(t, &mut beat_units, &mut out);
        }
        assert!(sink.imitating());
        let streamed = out.len();
        run_for(&mut sink, t, 10.0, &mut out);
        assert!(!sink.imitating());
        let rest_moves = &out[streamed..];
        assert!(!rest_moves.is_empty());
        // Nothing for the first lost_pose_s + hold_s, then gently to rest.
        let first = secs(rest_moves[0].send_ns - t);
        assert!(first > 1.5, "{first}");
        assert_eq!(rest_moves.last().unwrap().joints, REST_POSE);
        for w in rest_moves.windows(2) {
            let dt = secs(w[1].send_ns - w[0].send_ns) as f32;
            let step = (w[1].joints[8] - w[0].joints[8]).abs();
            assert!(step <= 7.33998 * 0.15 * dt * 1.001 + 1e-6);
        }
    }

    #[test]
    fn exit_drops_the_queue_and_goes_to_rest() {
        let dir = tempfile::tempdir().unwrap();
        let mut sink = sink_with_log(dir.path(), SinkConfig::default());
        sink.accept(&request("first", Some(5.0)), 0);
        sink.accept(&request("second", Some(5.0)), 0);
        let mut out = Vec::new();
        let t = run_for(&mut sink, 0, 1.0, &mut out);
        let clock = SimClock::new(t);
        sink.shutdown(&clock, &mut out).unwrap();
        let done: Vec<u64> = out
            .iter()
            .filter(|m| m.kind == RobotEventKind::UtteranceDone as u8)
            .map(|m| m.utterance_id)
            .collect();
        assert_eq!(done, vec![1, 2]);
        assert_eq!(out.last().unwrap().joints, REST_POSE);
        let rows = gesticulate_runtime::csv::read_pose_csv(dir.path().join("cmd.csv")).unwrap();
        assert_eq!(rows.last().unwrap().joints, REST_POSE);
    }

    /// A sink on a log robot keeping its state in `state`, recovering what is there at
    /// `now_ns` (the robot starts where `pose` says, as a robot that outlived a sink).
    fn recovering_sink(
        dir: &Path,
        state: &StateFile,
        now_ns: u64,
        out: &mut Vec<RobotCommand>,
    ) -> Sink {
        let robot = LogRobot::create(&dir.join(format!("cmd{now_ns}.csv"))).unwrap();
        let config = SinkConfig {
            seed: Some(7),
            extend_s: 0.0,
            ..Default::default()
        };
        let mut sink = Sink::new(config, Box::new(robot), now_ns);
        sink.recover(state.clone(), now_ns, out);
        sink
    }

    fn dones(out: &[RobotCommand]) -> Vec<u64> {
        out.iter()
            .filter(|m| m.kind == RobotEventKind::UtteranceDone as u8)
            .map(|m| m.utterance_id)
            .collect()
    }

    #[test]
    fn a_restarted_sink_resumes_the_utterance_in_progress_and_ends_it() {
        let dir = tempfile::tempdir().unwrap();
        let state = StateFile::at(dir.path().join("state/sink.json"));
        let mut out = Vec::new();
        let mut first = recovering_sink(dir.path(), &state, 0, &mut out);
        assert_eq!(
            first.accept(&request("a long sentence", Some(6.0)), 0).id,
            1
        );
        let killed_at = run_for(&mut first, 0, 2.0, &mut out);
        let saved = state
            .load()
            .unwrap()
            .playing
            .expect("the utterance is kept");
        assert_eq!((saved.id, saved.text.as_str()), (1, "a long sentence"));
        assert_eq!(saved.speech_end_ns, saved.started_ns + 6_000_000_000);
        // Killed: no shutdown, no done event.
        drop(first);
        assert!(dones(&out).is_empty());

        let mut out = Vec::new();
        let mut second = recovering_sink(dir.path(), &state, killed_at, &mut out);
        assert!(second.busy(), "the utterance goes on, not imitation");
        run_for(&mut second, killed_at, 8.0, &mut out);
        assert_eq!(dones(&out), vec![1], "done once, for the same id");
        let commands: Vec<&RobotCommand> = out
            .iter()
            .filter(|m| m.kind == RobotEventKind::Command as u8)
            .collect();
        let gesturing = commands
            .iter()
            .filter(|m| m.utterance_id == 1 && !at_rest(&m.joints))
            .count();
        assert!(
            gesturing > 20,
            "the gestures went on: {gesturing} keyframes"
        );
        let last_gesture = commands.iter().map(|m| m.send_ns).max().unwrap();
        assert!(
            secs(last_gesture) > 5.5,
            "to the planned end, not cut: {:.2} s",
            secs(last_gesture)
        );
        assert_eq!(commands.last().unwrap().joints, REST_POSE, "ends at rest");
        // The resumed keyframes are the rest of the dead sink's plan (once the filter has
        // brought the robot onto it).
        let from_the_plan = commands
            .iter()
            .filter(|m| saved.plan.poses.contains(&m.joints))
            .count();
        assert!(from_the_plan > 10, "{from_the_plan} keyframes of the plan");
        assert!(!state.path().exists(), "nothing left to keep");
        assert_eq!(
            second.accept(&request("next", Some(1.0)), 0).id,
            2,
            "ids go on"
        );
    }

    #[test]
    fn an_utterance_over_by_the_restart_gets_its_done_event_once() {
        let dir = tempfile::tempdir().unwrap();
        let state = StateFile::at(dir.path().join("sink.json"));
        let mut out = Vec::new();
        let mut first = recovering_sink(dir.path(), &state, 0, &mut out);
        first.accept(&request("short", Some(1.0)), 0);
        let t = run_for(&mut first, 0, 0.5, &mut out);
        drop(first);
        let mut out = Vec::new();
        let restart = t + 20_000_000_000;
        let mut second = recovering_sink(dir.path(), &state, restart, &mut out);
        run_for(&mut second, restart, 5.0, &mut out);
        assert_eq!(dones(&out), vec![1]);
        assert!(!second.busy());
        assert!(!state.path().exists());
    }

    #[test]
    fn utterances_waiting_at_a_crash_play_after_the_restart() {
        let dir = tempfile::tempdir().unwrap();
        let state = StateFile::at(dir.path().join("sink.json"));
        let mut out = Vec::new();
        let mut first = recovering_sink(dir.path(), &state, 0, &mut out);
        first.accept(&request("one", Some(1.0)), 0);
        first.accept(&request("two", Some(1.0)), 0);
        let t = run_for(&mut first, 0, 0.3, &mut out);
        drop(first);
        let mut out = Vec::new();
        let mut second = recovering_sink(dir.path(), &state, t, &mut out);
        run_for(&mut second, t, 6.0, &mut out);
        assert_eq!(dones(&out), vec![1, 2]);
        let started: Vec<u64> = out
            .iter()
            .filter(|m| m.kind == RobotEventKind::UtteranceStarted as u8)
            .map(|m| m.utterance_id)
            .collect();
        assert_eq!(started, vec![2], "the first resumed, the second started");
    }

    fn done_statuses(out: &[RobotCommand]) -> Vec<(u64, Option<UtteranceEnd>)> {
        out.iter()
            .filter(|m| m.kind == RobotEventKind::UtteranceDone as u8)
            .map(|m| (m.utterance_id, UtteranceEnd::from_u8(m.status)))
            .collect()
    }

    /// A pose with the right arm raised, as a person imitated.
    fn raised_arm() -> Pose {
        let mut pose = Pose {
            joints: REST_POSE,
            ..Default::default()
        };
        pose.joints[PepperJoint::RShoulderPitch.index()] = 0.3;
        pose
    }

    #[test]
    fn a_stop_ends_every_utterance_rests_and_holds_off_until_released() {
        let dir = tempfile::tempdir().unwrap();
        let mut sink = sink_with_log(dir.path(), SinkConfig::default());
        sink.accept(&request("first", Some(5.0)), 0);
        sink.accept(&request("second", Some(5.0)), 0);
        let mut out = Vec::new();
        let t = run_for(&mut sink, 0, 1.0, &mut out);
        assert!(sink.robot().current_pose().map(|p| !at_rest(&p)).unwrap());
        let before = out.len();
        sink.on_stop(StopCommand::Stop, t, &mut out);
        assert!(sink.stopped());
        assert!(sink.robot().speech_done().unwrap(), "the speech is cut");
        let stopped = Some(UtteranceEnd::Stopped);
        assert_eq!(done_statuses(&out), vec![(1, stopped), (2, stopped)]);
        // Refused and ignored while stopped; the robot goes to rest meanwhile.
        let refused = sink.accept(&request("third", Some(1.0)), t);
        assert_eq!(refused.accepted, 0);
        assert!(refused.reason().contains("gesticulate stop --release"));
        let t = run_for(&mut sink, t, 0.5, &mut out);
        sink.on_pose(&raised_arm(), t, &mut out);
        assert!(!sink.imitating(), "no imitation while stopped");
        let t = run_for(&mut sink, t, 8.0, &mut out);
        let rest_moves: Vec<&RobotCommand> = out[before..]
            .iter()
            .filter(|m| m.kind == RobotEventKind::Command as u8)
            .collect();
        assert!(rest_moves.len() > 2, "a move to rest, not a jump");
        assert!(rest_moves.iter().all(|m| m.utterance_id == 0));
        assert_eq!(rest_moves.last().unwrap().joints, REST_POSE);
        for w in rest_moves.windows(2) {
            let dt = secs(w[1].send_ns - w[0].send_ns) as f32;
            for j in 0..REST_POSE.len() {
                let step = (w[1].joints[j] - w[0].joints[j]).abs();
                let limit = PepperJoint::ALL[j].limit().max_velocity * sink.config.rest_speed;
                assert!(
                    step <= limit * dt * 1.001 + 1e-6,
                    "joint {j}: {step} in {dt} s"
                );
            }
        }
        // Released: speech and imitation are taken again.
        sink.on_stop(StopCommand::Release, t, &mut out);
        assert!(!sink.stopped());
        let r = sink.accept(&request("again", Some(1.0)), t);
        assert_eq!((r.accepted, r.id), (1, 3));
        run_for(&mut sink, t, 4.0, &mut out);
        assert_eq!(
            done_statuses(&out).last(),
            Some(&(3, Some(UtteranceEnd::Finished)))
        );
    }

    #[test]
    fn a_stop_while_imitating_ends_the_imitation_at_rest() {
        let dir = tempfile::tempdir().unwrap();
        let mut sink = sink_with_log(dir.path(), SinkConfig::default());
        let mut out = Vec::new();
        let mut t = 0;
        for _ in 0..40 {
            t += 20_000_000;
            sink.on_pose(&raised_arm(), t, &mut out);
            sink.tick(t, &mut beat_units, &mut out);
        }
        assert!(sink.imitating());
        sink.on_stop(StopCommand::Stop, t, &mut out);
        assert!(!sink.imitating());
        assert!(done_statuses(&out).is_empty(), "no utterance to end");
        for _ in 0..300 {
            t += 20_000_000;
            sink.on_pose(&raised_arm(), t, &mut out);
            sink.tick(t, &mut beat_units, &mut out);
        }
        assert_eq!(
            out.last().unwrap().joints,
            REST_POSE,
            "at rest, not imitating"
        );
    }

    #[test]
    fn a_sink_restarted_after_a_stop_stays_stopped_until_released() {
        let dir = tempfile::tempdir().unwrap();
        let state = StateFile::at(dir.path().join("sink.json"));
        let mut out = Vec::new();
        let mut first = recovering_sink(dir.path(), &state, 0, &mut out);
        first.accept(&request("one", Some(3.0)), 0);
        let t = run_for(&mut first, 0, 0.5, &mut out);
        first.stop(t, &mut out);
        assert!(state.load().unwrap().stopped, "the stop is kept");
        // Killed: a new sink takes over, stopped.
        drop(first);
        let mut out = Vec::new();
        let mut second = recovering_sink(dir.path(), &state, t, &mut out);
        assert!(second.stopped());
        assert_eq!(second.accept(&request("two", Some(1.0)), t).accepted, 0);
        second.release();
        assert!(!state.load().unwrap().stopped);
        assert_eq!(second.accept(&request("two", Some(1.0)), t).id, 2);
        assert!(!second.stopped());
    }

    #[test]
    fn a_stop_that_comes_while_planning_leaves_the_utterance_to_the_stop() {
        struct Interrupted;
        impl UnitsSource for Interrupted {
            fn units(&mut self, count: u32, seed: u64) -> anyhow::Result<Vec<Unit>> {
                beat_units(count, seed)
            }
            fn interrupted(&self) -> bool {
                true
            }
        }
        let dir = tempfile::tempdir().unwrap();
        let mut sink = sink_with_log(dir.path(), SinkConfig::default());
        sink.accept(&request("hello", Some(1.0)), 0);
        let mut out = Vec::new();
        sink.tick(20_000_000, &mut Interrupted, &mut out);
        assert!(out.is_empty(), "nothing started: {out:?}");
        assert!(sink.robot().speech_done().unwrap(), "no speech started");
        sink.stop(20_000_000, &mut out);
        assert_eq!(done_statuses(&out), vec![(1, Some(UtteranceEnd::Stopped))]);
    }

    #[test]
    fn without_a_generator_the_speech_still_plays() {
        let dir = tempfile::tempdir().unwrap();
        let mut sink = sink_with_log(dir.path(), SinkConfig::default());
        sink.accept(&request("hello", Some(1.0)), 0);
        let mut out = Vec::new();
        let mut failing =
            |_: u32, _: u64| -> anyhow::Result<Vec<Unit>> { anyhow::bail!("no generator") };
        let mut t = 0;
        for _ in 0..100 {
            t += 20_000_000;
            sink.tick(t, &mut failing, &mut out);
        }
        assert_eq!(out[0].kind, RobotEventKind::UtteranceStarted as u8);
        assert!(out
            .iter()
            .any(|m| m.kind == RobotEventKind::UtteranceDone as u8));
    }

    fn espeak_config() -> SinkConfig {
        SinkConfig {
            estimator: crate::duration::EstimatorKind::Espeak,
            seed: Some(11),
            extend_s: 0.0,
            ..Default::default()
        }
    }

    /// Utterance 1's commands as a trajectory from its start (times in s), and its start
    /// pose.
    fn commanded(out: &[RobotCommand]) -> (JointPose, crate::robot::Trajectory) {
        let started = out
            .iter()
            .find(|m| m.kind == RobotEventKind::UtteranceStarted as u8)
            .expect("started");
        let (times, poses) = out
            .iter()
            .filter(|m| m.kind == RobotEventKind::Command as u8 && m.utterance_id == 1)
            .map(|m| (secs(m.send_ns - started.send_ns) as f32, m.joints))
            .unzip();
        (started.joints, crate::robot::Trajectory { times, poses })
    }

    #[test]
    fn with_espeak_the_gestures_beat_on_the_stressed_syllables_and_end_with_the_voice() {
        use crate::beats::{beat_align_score, kinematic_beats, shifted_beats, MeasureSettings};
        let dir = tempfile::tempdir().unwrap();
        let text = VOICED_TEXT;
        let (r, beats) = espeak_timing(dir.path(), text);
        assert!(beats.onsets_s.len() >= 6, "{beats:?}");
        let mut sink = timed_speech_sink(dir.path(), f64::from(r.duration_s), espeak_config());
        sink.accept(&request(text, None), 0);
        let mut out = Vec::new();
        run_for(&mut sink, 0, f64::from(r.duration_s) + 3.0, &mut out);
        assert_eq!(dones(&out), vec![1]);
        let (start, trajectory) = commanded(&out);
        for pose in &trajectory.poses {
            for j in PepperJoint::ALL {
                let (v, l) = (pose[j.index()], j.limit());
                assert!(v.is_finite() && v >= l.lower && v <= l.upper, "{j:?} = {v}");
            }
        }
        assert_eq!(*trajectory.poses.last().unwrap(), REST_POSE, "ends at rest");
        let end = trajectory.duration();
        assert!(
            (end - r.duration_s).abs() < 0.05,
            "at rest with the voice: {end:.2} s, voice {:.2} s",
            r.duration_s
        );
        let measure = MeasureSettings::default();
        let motion = kinematic_beats(&start, &trajectory, &measure);
        let score = beat_align_score(&motion, &beats.onsets_s, measure.sigma_s);
        let offsets = [0.3f32, 0.55, 0.8, 1.1, 1.4, 1.7, 2.0, 2.3];
        let shifted = offsets
            .iter()
            .map(|&o| {
                let speech = shifted_beats(&beats.onsets_s, o, r.duration_s);
                beat_align_score(&motion, &speech, measure.sigma_s)
            })
            .sum::<f32>()
            / offsets.len() as f32;
        eprintln!(
            "beats: score {score:.2}, shifted {shifted:.2}, {} motion beats",
            motion.len()
        );
        assert!(
            score > shifted + 0.2,
            "aligned {score:.2} against shifted {shifted:.2}"
        );
    }

    #[test]
    fn with_the_rate_estimator_or_beats_off_the_units_play_in_a_row() {
        let dir = tempfile::tempdir().unwrap();
        let mut sink = sink_with_log(dir.path(), SinkConfig::default());
        assert_eq!(sink.accept(&request("Hello there.", None), 0).accepted, 1);
        assert!(sink.queue[0].beats.is_none());
        let off = SinkConfig {
            beats: false,
            ..espeak_config()
        };
        let mut sink = sink_with_log(dir.path(), off);
        assert_eq!(sink.accept(&request("Hello there.", None), 0).accepted, 1);
        assert!(sink.queue[0].beats.is_none());
        // espeak-ng missing: the rate estimate, no beats, and the utterance still plays.
        let mut missing = espeak_config();
        missing.espeak.program = dir.path().join("no-such-espeak");
        let mut sink = sink_with_log(dir.path(), missing);
        let r = sink.accept(&request("Hello there.", None), 0);
        assert_eq!(r.accepted, 1);
        assert!(sink.queue[0].beats.is_none());
        assert!(sink.rhythm_failed);
        let mut out = Vec::new();
        run_for(&mut sink, 0, 4.0, &mut out);
        assert_eq!(dones(&out), vec![1]);
    }

    #[test]
    fn malformed_tags_are_refused_and_good_ones_reach_the_robot() {
        let dir = tempfile::tempdir().unwrap();
        let mut sink = sink_with_log(dir.path(), espeak_config());
        for bad in [
            "hello \\pau=abc\\ there",
            "hello \\pau=500 there",
            "\\shout\\ hi",
        ] {
            let r = sink.accept(&request(bad, None), 0);
            assert_eq!(r.accepted, 0, "{bad}");
            assert!(
                r.reason().starts_with("malformed NAOqi tag"),
                "{}",
                r.reason()
            );
            assert!(!r.reason().contains('\n'));
        }
        let text = "Hello \\pau=600\\ there, \\rspd=80\\ my friend.";
        assert_eq!(sink.accept(&request(text, None), 0).accepted, 1);
        assert_eq!(sink.queue[0].text, text, "the robot gets the tags");
        let beats = sink.queue[0].beats.clone().expect("a rhythm");
        assert!(
            beats.pauses_s.iter().any(|(s, e)| e - s >= 0.55),
            "the pause tag is a pause: {beats:?}"
        );
    }

    #[test]
    fn punctuation_alone_and_a_kilobyte_of_text_play_without_trouble() {
        let dir = tempfile::tempdir().unwrap();
        let mut sink = sink_with_log(dir.path(), espeak_config());
        assert!(sink
            .accept(&request("   ", None), 0)
            .reason()
            .contains("empty"));
        let r = sink.accept(&request("?!...", None), 0);
        assert_eq!(r.accepted, 1, "{}", r.reason());
        let sentence = "We talk about gestures and how robots learn them by watching people. ";
        let long: String = sentence.repeat(1024 / sentence.len() + 1)[..1024].to_string();
        let r = sink.accept(&request(&long, None), 0);
        assert_eq!(r.accepted, 1, "{}", r.reason());
        assert!(r.duration_s > 30.0, "{}", r.duration_s);
        let beats = sink.queue[1].beats.clone().expect("a rhythm");
        assert!(beats.onsets_s.len() > 50, "{}", beats.onsets_s.len());
        let mut out = Vec::new();
        run_for(&mut sink, 0, f64::from(r.duration_s) + 6.0, &mut out);
        assert_eq!(dones(&out), vec![1, 2]);
        for m in &out {
            for j in PepperJoint::ALL {
                let (v, l) = (m.joints[j.index()], j.limit());
                assert!(v.is_finite() && v >= l.lower && v <= l.upper, "{j:?} = {v}");
            }
        }
        assert_eq!(out.last().unwrap().joints, REST_POSE);
    }

    #[test]
    fn the_beats_of_waiting_utterances_are_kept_across_a_restart() {
        let dir = tempfile::tempdir().unwrap();
        let state = StateFile::at(dir.path().join("sink.json"));
        let mut first = sink_with_log(dir.path(), espeak_config());
        first.recover(state.clone(), 0, &mut Vec::new());
        first.accept(&request("Hello there, my friend.", None), 0);
        let saved = state.load().unwrap().queue[0].beats.clone();
        assert!(saved.is_some_and(|b| !b.onsets_s.is_empty()));
        drop(first);
        let mut second = sink_with_log(dir.path(), espeak_config());
        second.recover(state.clone(), 0, &mut Vec::new());
        assert_eq!(second.queue[0].beats, state.load().unwrap().queue[0].beats);
    }

    /// The voice of a [`TimedSpeech`] robot that reports its bookmarks: it starts
    /// `delay_s` after `say` and reaches the k-th bookmark of its text at
    /// `delay_s + rate * words_s[k]`, the words' starts as the sink planned them (with
    /// `rate` 1.3: 30 % slower).
    struct Bookmarking {
        voice: Voice,
        words_s: Vec<f32>,
        /// Bookmark numbers of the text being said, in order.
        marks: Vec<u32>,
        /// Every text it was given.
        said: Said,
        next: usize,
    }

    #[derive(Debug, Clone, Copy)]
    struct Voice {
        rate: f64,
        delay_s: f64,
        /// Says it reports bookmarks.
        hears: bool,
        /// Does report them (a voice may read them and never say so).
        reports: bool,
    }

    impl Bookmarking {
        fn start(&mut self, text: &str) {
            self.marks = crate::rhythm::parse_tts_tags(text)
                .unwrap()
                .iter()
                .filter_map(|t| match t {
                    crate::rhythm::TtsToken::Mark { id } => Some(*id),
                    _ => None,
                })
                .collect();
            self.said.borrow_mut().push(text.to_string());
            self.next = 0;
        }

        /// The bookmarks reached `elapsed_s` into the speech, at `now_ns`.
        fn reached(&mut self, elapsed_s: f64, now_ns: u64, marks: &mut Vec<VoiceMark>) {
            let Voice {
                rate,
                delay_s,
                reports,
                ..
            } = self.voice;
            while reports && self.next < self.marks.len().min(self.words_s.len()) {
                if elapsed_s < delay_s + rate * f64::from(self.words_s[self.next]) {
                    break;
                }
                marks.push(VoiceMark {
                    number: self.marks[self.next],
                    at_ns: now_ns,
                });
                self.next += 1;
            }
        }
    }

    /// The sink's answer to `text` with the espeak-ng estimator, and the rhythm it plans on.
    fn espeak_timing(dir: &Path, text: &str) -> (SpeechResponse, SpeechBeats) {
        let mut probe = sink_with_log(dir, espeak_config());
        let r = probe.accept(&request(text, None), 0);
        assert_eq!(r.accepted, 1, "{}", r.reason());
        let beats = probe.queue[0].beats.clone();
        (r, beats.expect("a rhythm from espeak-ng"))
    }

    const VOICED_TEXT: &str =
        "Today we will talk about gestures, and how robots learn them by watching people speak.";

    /// A sink whose robot's voice takes `rate` times the espeak-ng estimate of
    /// [`VOICED_TEXT`], after `delay_s`; the text accepted, and its estimated rhythm.
    fn voiced_sink(dir: &Path, voice: Voice, text: &str) -> (Sink, SpeechBeats, f32, Said) {
        let (r, beats) = espeak_timing(dir, text);
        let voice_s = voice.delay_s + voice.rate * f64::from(r.duration_s);
        let said = Said::default();
        let robot = TimedSpeech {
            inner: LogRobot::create(&dir.join("cmd.csv")).unwrap(),
            speech_s: voice_s,
            started_ns: None,
            now_ns: 0,
            bookmarking: Some(Bookmarking {
                voice,
                words_s: beats.words.iter().map(|w| w.1).collect(),
                marks: Vec::new(),
                said: said.clone(),
                next: 0,
            }),
        };
        let mut sink = Sink::new(espeak_config(), Box::new(robot), 0);
        assert_eq!(sink.accept(&request(text, None), 0).accepted, 1);
        (sink, beats, r.duration_s, said)
    }

    type Said = std::rc::Rc<std::cell::RefCell<Vec<String>>>;

    const SLOWER: Voice = Voice {
        rate: 1.3,
        delay_s: 0.1,
        hears: true,
        reports: true,
    };

    /// Runs `sink` until utterance 1 has started; its planned beats (s from its start)
    /// and the poses the plan has at them.
    fn started_beats(sink: &mut Sink, out: &mut Vec<RobotCommand>) -> (u64, Vec<(f32, JointPose)>) {
        let t = run_for(sink, 0, 0.05, out);
        let v = sink
            .playing
            .as_ref()
            .and_then(|p| p.voice.as_ref())
            .map(|v| &v.following)
            .expect("following the voice");
        let beats = &v.events_s[..v.events_s.len() - 1];
        let plan = &v.plan;
        let at = |b: f32| {
            let k = plan
                .times
                .iter()
                .position(|&t| (t - b).abs() < 1e-4)
                .expect("a beat is a keyframe");
            (b, plan.poses[k])
        };
        (t, beats.iter().map(|&b| at(b)).collect())
    }

    /// When utterance 1's commands first reach `pose`, s from its start.
    fn reached(out: &[RobotCommand], pose: &JointPose) -> Option<f64> {
        let started = out
            .iter()
            .find(|m| m.kind == RobotEventKind::UtteranceStarted as u8)?;
        out.iter()
            .filter(|m| m.kind == RobotEventKind::Command as u8 && m.utterance_id == 1)
            .find(|m| m.joints.iter().zip(pose).all(|(a, b)| (a - b).abs() < 1e-4))
            .map(|m| secs(m.send_ns - started.send_ns))
    }

    #[test]
    fn the_beats_follow_a_voice_thirty_percent_slower_than_the_estimate() {
        let dir = tempfile::tempdir().unwrap();
        let (delay_s, rate) = (SLOWER.delay_s, SLOWER.rate);
        let (mut sink, rhythm, estimate_s, said) = voiced_sink(dir.path(), SLOWER, VOICED_TEXT);
        let mut out = Vec::new();
        let (t, beats) = started_beats(&mut sink, &mut out);
        assert!(beats.len() >= 4, "{} beats", beats.len());
        let following = &sink
            .playing
            .as_ref()
            .and_then(|p| p.voice.as_deref())
            .unwrap()
            .following;
        let (bookmarks, plan) = (following.clock.bookmarks(), following.plan.clone());
        assert_eq!(bookmarks, rhythm.words.len(), "a bookmark before each word");
        let text = said.borrow()[0].clone();
        assert_eq!(text.matches("\\mrk=").count(), bookmarks, "{text}");
        run_for(&mut sink, t, f64::from(estimate_s) * rate + 3.0, &mut out);
        assert_eq!(dones(&out), vec![1]);
        // Every keyframe of the plan is played, or passed within 0.05 rad on the way to a
        // re-anchor's hand-over (it takes over 0.1 s on).
        let played: Vec<JointPose> = out
            .iter()
            .filter(|m| m.kind == RobotEventKind::Command as u8 && m.utterance_id == 1)
            .map(|m| m.joints)
            .collect();
        for (t, pose) in plan.times.iter().zip(&plan.poses) {
            let gap = crate::voice::path_gap(pose, &played);
            assert!(
                gap <= 0.05,
                "planned keyframe at {t:.2} s passed {gap} rad away"
            );
        }
        let mut far_from_the_estimate = 0;
        for (b, pose) in &beats {
            let voice = delay_s + rate * f64::from(*b);
            let at = reached(&out, pose).expect("the beat's pose is reached");
            eprintln!("beat planned {b:.2} s, voice says {voice:.2} s, robot there at {at:.2} s");
            assert!(
                (at - voice).abs() <= 0.3,
                "beat at {at:.2} s, its syllable at {voice:.2} s"
            );
            if (f64::from(*b) - voice).abs() > 0.3 {
                far_from_the_estimate += 1;
            }
        }
        assert!(
            far_from_the_estimate >= 2,
            "the voice drifts from the estimate"
        );
        // At rest with the voice, not with the estimate.
        let rest_at = out
            .iter()
            .rfind(|m| m.kind == RobotEventKind::Command as u8 && m.joints != REST_POSE)
            .map(|m| secs(m.send_ns))
            .unwrap();
        let voice_end = delay_s + rate * f64::from(estimate_s);
        assert!(rest_at > f64::from(estimate_s) + 0.5, "{rest_at:.2} s");
        assert!(
            rest_at <= voice_end + 0.3,
            "{rest_at:.2} s, voice ends at {voice_end:.2} s"
        );
        for m in &out {
            for j in PepperJoint::ALL {
                let (v, l) = (m.joints[j.index()], j.limit());
                assert!(v.is_finite() && v >= l.lower && v <= l.upper, "{j:?} = {v}");
            }
        }
        // The voice's pace is kept for the next utterance, and across a restart.
        assert!((sink.voice_rate - rate).abs() < 0.1, "{}", sink.voice_rate);
        let state = StateFile::at(dir.path().join("state/sink.json"));
        sink.state = Some(state.clone());
        sink.persist();
        let robot = LogRobot::create(&dir.path().join("after.csv")).unwrap();
        let mut restarted = Sink::new(espeak_config(), Box::new(robot), 0);
        restarted.recover(state, 0, &mut out);
        assert_eq!(restarted.voice_rate, sink.voice_rate);
        // And the answer to the next request says how long that voice will take.
        let reply = restarted.accept(&request(VOICED_TEXT, None), 0);
        let expected = estimate_s * restarted.voice_rate as f32;
        assert!(
            (reply.duration_s - expected).abs() < 0.01,
            "{} s, at the voice's pace {expected} s",
            reply.duration_s
        );
        assert_eq!(
            reply.units,
            units_needed(expected, restarted.config.pose_rate_hz).max(1)
        );
    }

    #[test]
    fn a_voice_that_sends_no_bookmark_leaves_the_gestures_on_the_plan() {
        let dir = tempfile::tempdir().unwrap();
        let mute = Voice {
            rate: 1.0,
            delay_s: 0.0,
            reports: false,
            ..SLOWER
        };
        let (mut sink, _, estimate_s, _) = voiced_sink(dir.path(), mute, VOICED_TEXT);
        let mut out = Vec::new();
        let (t, beats) = started_beats(&mut sink, &mut out);
        let t = run_for(&mut sink, t, 3.0, &mut out);
        assert!(
            sink.playing.as_ref().is_some_and(|p| p.voice.is_none()),
            "given up waiting for bookmarks"
        );
        assert!(sink.bookmarks_missing_logged);
        run_for(&mut sink, t, f64::from(estimate_s) + 3.0, &mut out);
        assert_eq!(dones(&out), vec![1]);
        for (b, pose) in &beats {
            let at = reached(&out, pose).expect("the beat's pose is reached");
            assert!(
                (at - f64::from(*b)).abs() < 0.03,
                "on the plan: {at:.2} s for {b:.2} s"
            );
        }
        assert_eq!(sink.voice_rate, 1.0, "nothing measured");
    }

    #[test]
    fn robots_that_cannot_report_bookmarks_get_the_text_as_written() {
        let dir = tempfile::tempdir().unwrap();
        let deaf = Voice {
            hears: false,
            ..SLOWER
        };
        let (mut sink, _, _, said) = voiced_sink(dir.path(), deaf, VOICED_TEXT);
        run_for(&mut sink, 0, 0.05, &mut Vec::new());
        assert!(sink.playing.as_ref().is_some_and(|p| p.voice.is_none()));
        assert_eq!(said.borrow().as_slice(), [VOICED_TEXT]);
        let (mut sink, _, _, said) = voiced_sink(dir.path(), SLOWER, VOICED_TEXT);
        run_for(&mut sink, 0, 0.05, &mut Vec::new());
        let marked = said.borrow()[0].clone();
        let tagged = crate::rhythm::TaggedText::parse(&marked).unwrap();
        assert_eq!(
            tagged.plain(),
            TaggedText::parse(VOICED_TEXT).unwrap().plain()
        );
        assert!(
            marked.starts_with("\\mrk=1\\Today \\mrk=2\\we "),
            "{marked}"
        );
    }

    #[test]
    fn a_word_espeak_ng_cannot_say_is_spoken_around() {
        // espeak-ng says nothing for "⿕⿕"; the robot still gets
        // the whole text, the words said get their bookmarks, and the utterance plays out.
        let dir = tempfile::tempdir().unwrap();
        let text = "Say ⿕⿕ now, Pepper, and wave to everybody here.";
        let (mut sink, rhythm, estimate_s, said) = voiced_sink(dir.path(), SLOWER, text);
        assert!(rhythm.words.len() >= 7, "{:?}", rhythm.words);
        let mut out = Vec::new();
        run_for(
            &mut sink,
            0,
            f64::from(estimate_s) * SLOWER.rate + 3.0,
            &mut out,
        );
        assert_eq!(dones(&out), vec![1]);
        let marked = said.borrow()[0].clone();
        assert_eq!(
            marked.matches("\\mrk=").count(),
            rhythm.words.len(),
            "{marked}"
        );
        assert!(marked.contains("⿕⿕"), "{marked}");
        assert_eq!(
            TaggedText::parse(&marked).unwrap().plain(),
            TaggedText::parse(text).unwrap().plain()
        );
        assert_eq!(out.last().unwrap().joints, REST_POSE);
    }
}
