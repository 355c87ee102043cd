//! The interface every robot backend implements: `naoqi` (a real Pepper over the qi
//! protocol), `sim` (a simulated Pepper) and `log` (commands to files).
//!
//! The sink's core plans trajectories and filters them; a backend only carries them out,
//! so the same safety filter stands in front of every backend.

use gesticulate_runtime::PEPPER_JOINTS;

/// A joint trajectory on one time grid: `poses[i]` is reached at `times[i]` seconds from
/// the moment it is started. Times strictly increase and the first is > 0.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Trajectory {
    pub times: Vec<f32>,
    pub poses: Vec<[f32; PEPPER_JOINTS]>,
}

impl Trajectory {
    /// Duration of the trajectory, seconds.
    pub fn duration(&self) -> f32 {
        self.times.last().copied().unwrap_or(0.0)
    }
}

/// The speech of a robot that cannot speak: it lasts the estimate the sink passed, so
/// the sink's timing (trim, extend, done) behaves as with a voice that matches it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SimulatedSpeech {
    until_ns: u64,
}

impl SimulatedSpeech {
    pub fn start(&mut self, now_ns: u64, expected_s: f32) {
        let seconds = if expected_s.is_finite() {
            expected_s.max(0.0)
        } else {
            0.0
        };
        self.until_ns = now_ns + (f64::from(seconds) * 1e9) as u64;
    }

    /// A speech started by an earlier process, taken to last until `until_ns`.
    pub fn resume(&mut self, until_ns: u64) {
        self.until_ns = until_ns;
    }

    pub fn done(&self, now_ns: u64) -> bool {
        now_ns >= self.until_ns
    }

    /// The speech is cut off at `now_ns`.
    pub fn stop(&mut self, now_ns: u64) {
        self.until_ns = self.until_ns.min(now_ns);
    }

    /// When the speech ends.
    pub fn until_ns(&self) -> u64 {
        self.until_ns
    }
}

/// A bookmark (`\mrk=N\`) the robot's voice reached, and when the sink heard of it
/// (its clock, to within a 20 ms cycle).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct VoiceMark {
    pub number: u32,
    pub at_ns: u64,
}

/// What went wrong talking to a robot.
#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    #[error("cannot connect to {url}: {reason}")]
    Connect { url: String, reason: String },
    #[error("connection to the robot lost: {0}")]
    ConnectionLost(String),
    #[error("the robot refused {call}: {reason}")]
    CallFailed { call: String, reason: String },
    #[error("{0}")]
    Io(#[from] std::io::Error),
    #[error("{0}")]
    Other(String),
}

/// A robot the sink drives. Calls return at once unless they say otherwise; the sink
/// calls [`Robot::tick`] at ALMotion's 20 ms cycle, so backends that simulate or log
/// advance there.
pub trait Robot {
    /// Backend name for logs (`naoqi tcp://…`, `sim`, `log`).
    fn name(&self) -> String;
    /// Stiffness on, wake up, NAOqi's own speaking movements and Autonomous Life off.
    fn prepare(&mut self) -> Result<(), RobotError>;
    /// The robot's current joint angles (sensed where the backend can).
    fn current_pose(&mut self) -> Result<[f32; PEPPER_JOINTS], RobotError>;
    /// Starts a whole trajectory without waiting for it (one `angleInterpolation`).
    fn start_trajectory(&mut self, trajectory: &Trajectory) -> Result<(), RobotError>;
    /// Streams one pose (imitation: one `setAngles`) at a fraction of the max speed.
    fn set_pose(
        &mut self,
        pose: &[f32; PEPPER_JOINTS],
        speed_fraction: f32,
    ) -> Result<(), RobotError>;
    /// Starts saying `text`; returns at once. `expected_s` is the sink's estimate of how
    /// long it takes: a robot that speaks for real ignores it, one that cannot (sim, log,
    /// dry run) takes it as the speech's length ([`SimulatedSpeech`]).
    fn start_speech(&mut self, text: &str, expected_s: f32) -> Result<(), RobotError>;
    /// Whether the robot's voice reports reaching the bookmarks in its text (NAOqi's
    /// `ALTextToSpeech/CurrentBookMark`): the sink then puts them before the words and
    /// keeps the gestures in step with them ([`crate::voice`]). Robots that cannot speak
    /// have no voice to follow.
    fn hears_bookmarks(&self) -> bool {
        false
    }
    /// Moves the bookmarks the voice reached since the last call into `marks` (a buffer
    /// the sink keeps, so the 20 ms cycle allocates nothing).
    fn voice_marks(&mut self, marks: &mut Vec<VoiceMark>) {
        let _ = marks;
    }
    /// Whether the speech last started (or resumed) has ended.
    fn speech_done(&mut self) -> Result<bool, RobotError>;
    /// Takes on a speech an earlier sink started and could not see to its end (it was
    /// killed): [`Robot::speech_done`] then tells when it ends, from the robot where it can
    /// tell (NAOqi's `ALTextToSpeech/TextDone`), else at `expected_end_ns` (the sink's
    /// clock).
    fn resume_speech(&mut self, expected_end_ns: u64) -> Result<(), RobotError>;
    /// Stops the trajectory in progress (the robot holds where it is).
    fn stop_motion(&mut self) -> Result<(), RobotError>;
    /// Stops the speech in progress (`gesticulate stop`): [`Robot::speech_done`] is
    /// true from then on.
    fn stop_speech(&mut self) -> Result<(), RobotError>;
    /// Advances backends that simulate or log; `now_ns` is the sink's clock.
    fn tick(&mut self, now_ns: u64) -> Result<(), RobotError> {
        let _ = now_ns;
        Ok(())
    }
    /// Restores what [`Robot::prepare`] changed; called on exit.
    fn release(&mut self) -> Result<(), RobotError>;
}
