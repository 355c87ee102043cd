//! What the sink keeps outside its process, so that a sink killed and restarted by the
//! supervisor carries on where the dead one was: the robot outlives the sink.
//!
//! One small JSON file per graph and robot ([`StateFile::for_graph`]): named by the graph's
//! `GESTICULATE_PREFIX` and the robot URL, in `$GESTICULATE_STATE_DIR`, else
//! `$XDG_RUNTIME_DIR/gesticulate`, else `gesticulate-<uid>` in the temp dir (a folder only
//! its user may open). It holds:
//! - the robot's **original** Autonomous Life state and speaking-movement switch, written
//!   before the sink first changes them, so that a restarted sink restores those rather
//!   than the "disabled" the dead one left; removed only once they are restored;
//! - the utterance in progress (id, text, when it started and is expected to end, the
//!   trajectory the robot carries out and when it started), so that a restarted sink
//!   resumes its gestures from where the robot is and ends it with its done event;
//! - the utterances accepted and waiting, and the next utterance id, so that ids go on
//!   across restarts (a `say --wait` for utterance 3 is never answered by another 3);
//! - whether `gesticulate stop` stopped the sink and no release came since: an emergency
//!   stop is latched, so a sink restarted after one (or the graph run again) stays
//!   stopped, whatever the boot, until `gesticulate stop --release`.
//!
//! Times are `CLOCK_MONOTONIC` nanoseconds, the sink's own clock: the same in every
//! process of the host, and never stepped when the wall clock is set (NTP, a person, the
//! robot's time sync), so "how far into the plan" stays right across a restart. It does
//! not survive a reboot, so the file names the boot ([`boot_id`]) and an utterance of
//! another boot counts as over; the robot's originals are kept whatever the boot.
//!
//! Writes are atomic (a temporary file in the same folder, then `rename`): a sink killed
//! mid-write leaves the previous state whole. There is no `fsync`: a process's death
//! loses nothing written, and after a power loss the monotonic times mean nothing anyway.

use std::path::{Path, PathBuf};

use gesticulate_runtime::PEPPER_JOINTS;

use crate::robot::Trajectory;

/// Overrides where state files go (tests, the soak).
pub const STATE_DIR_ENV: &str = "GESTICULATE_STATE_DIR";
/// Largest state file read: an utterance's trajectory is a few hundred poses (~100 KB of
/// JSON); anything far larger is not ours.
const MAX_STATE_BYTES: u64 = 16 << 20;

/// The robot's own settings the sink changes while it runs, as found before the first
/// change (`None`: the robot has no such service, or it was not read).
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct RobotOriginals {
    pub autonomous_life_state: Option<String>,
    pub speaking_movement_enabled: Option<bool>,
}

/// A trajectory as stored: `poses[i]` is reached `times[i]` s after the plan started.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SavedTrajectory {
    pub times: Vec<f32>,
    pub poses: Vec<[f32; PEPPER_JOINTS]>,
}

impl From<&Trajectory> for SavedTrajectory {
    fn from(t: &Trajectory) -> Self {
        SavedTrajectory {
            times: t.times.clone(),
            poses: t.poses.clone(),
        }
    }
}

/// An accepted utterance not yet started.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SavedQueued {
    pub id: u64,
    pub text: String,
    pub duration_s: f32,
    pub units: u32,
    pub capture_ns: u64,
    /// Where its gestures' beats may land and where its voice pauses (s from the start),
    /// when it is planned on its beats (absent in older files: planned without).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beats: Option<SpeechBeats>,
}

/// What the beat planner needs of an utterance's rhythm ([`crate::rhythm::SpeechRhythm`]).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SpeechBeats {
    /// Onsets of the stressed syllables of content words, s, sorted.
    pub onsets_s: Vec<f32>,
    /// The voice's pauses, (start, end) s.
    pub pauses_s: Vec<(f32, f32)>,
    /// Each word's start: (byte in the text, s), where a bookmark goes and when the
    /// voice should reach it (absent in older files: no bookmarks).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub words: Vec<(usize, f32)>,
}

impl SpeechBeats {
    /// The same speech said `factor` times as slowly (a voice's measured rate).
    pub fn scaled(&self, factor: f32) -> SpeechBeats {
        SpeechBeats {
            onsets_s: self.onsets_s.iter().map(|t| t * factor).collect(),
            pauses_s: self
                .pauses_s
                .iter()
                .map(|(a, b)| (a * factor, b * factor))
                .collect(),
            words: self.words.iter().map(|&(b, t)| (b, t * factor)).collect(),
        }
    }
}

impl From<&crate::rhythm::SpeechRhythm> for SpeechBeats {
    fn from(r: &crate::rhythm::SpeechRhythm) -> Self {
        SpeechBeats {
            onsets_s: r.beat_candidates(),
            pauses_s: r.pauses.iter().map(|p| (p.start_s, p.end_s)).collect(),
            words: r
                .words
                .iter()
                .map(|w| (w.byte_range.start, w.start_s))
                .collect(),
        }
    }
}

/// The utterance the robot is speaking and gesturing.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SavedUtterance {
    pub id: u64,
    pub text: String,
    pub capture_ns: u64,
    /// When speech and gestures started (monotonic ns).
    pub started_ns: u64,
    /// When the speech is expected to end: the estimate, pushed later each time the
    /// speech outlasted it (monotonic ns). A robot that cannot tell whether it still
    /// speaks is taken to speak until then.
    pub speech_end_ns: u64,
    /// The trajectory the robot carries out now (the utterance's, an extension, or its
    /// move back to rest), and when it started (monotonic ns).
    pub plan: SavedTrajectory,
    pub plan_start_ns: u64,
    /// The plan is the utterance's move back to rest.
    pub resting_tail: bool,
    /// When to decide on extending the gestures, if still to be decided.
    pub extend_at_ns: Option<u64>,
    pub extensions: u32,
}

/// Everything in a state file.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct SinkState {
    /// The kernel boot the monotonic times belong to.
    pub boot_id: String,
    /// The next utterance id (0: none given yet).
    pub next_id: u64,
    pub robot_originals: Option<RobotOriginals>,
    pub playing: Option<SavedUtterance>,
    pub queue: Vec<SavedQueued>,
    /// Stopped by `gesticulate stop` and not released: a sink started now stays stopped.
    pub stopped: bool,
    /// The pace the robot's voice was measured at against espeak-ng's estimate (none:
    /// not measured, or the estimate's own): a restarted sink plans at it from its first
    /// utterance, not only once it has heard a whole one.
    pub voice_rate: Option<f64>,
}

impl SinkState {
    /// Nothing worth keeping: the file can go.
    pub fn is_empty(&self) -> bool {
        self.robot_originals.is_none()
            && self.playing.is_none()
            && self.queue.is_empty()
            && !self.stopped
            && self.voice_rate.is_none()
    }
}

/// What went wrong with a state file.
#[derive(Debug, thiserror::Error)]
pub enum StateError {
    #[error("sink state {path}: {cause}")]
    Io {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("sink state {path}: not a sink state ({reason}); it is ignored")]
    Corrupt { path: PathBuf, reason: String },
}

/// This boot's id (`/proc/sys/kernel/random/boot_id`), empty where there is none.
pub fn boot_id() -> String {
    std::fs::read_to_string("/proc/sys/kernel/random/boot_id")
        .map(|s| s.trim().to_string())
        .unwrap_or_default()
}

/// The folder of state files (see the module's doc).
pub fn state_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os(STATE_DIR_ENV).filter(|d| !d.is_empty()) {
        return PathBuf::from(dir);
    }
    if let Some(dir) = std::env::var_os("XDG_RUNTIME_DIR").filter(|d| !d.is_empty()) {
        return Path::new(&dir).join("gesticulate");
    }
    // SAFETY: getuid(2) has no preconditions and cannot fail.
    let uid = unsafe { libc::getuid() };
    std::env::temp_dir().join(format!("gesticulate-{uid}"))
}

/// The file name of the graph `prefix`'s sink on `robot_url`: both, made file-safe,
/// and a hash of the URL so that two URLs made alike never share a file.
pub fn state_file_name(prefix: &str, robot_url: &str) -> String {
    let safe = |s: &str| -> String {
        s.chars()
            .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
            .take(64)
            .collect()
    };
    // FNV-1a: stable across builds and platforms, unlike std's hasher.
    let hash = robot_url.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    });
    format!("sink-{}-{}-{hash:016x}.json", safe(prefix), safe(robot_url))
}

/// A sink's state file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StateFile {
    path: PathBuf,
}

impl StateFile {
    pub fn at(path: PathBuf) -> StateFile {
        StateFile { path }
    }

    /// The state file of this graph (its `GESTICULATE_PREFIX`) and `robot_url`.
    pub fn for_graph(robot_url: &str) -> StateFile {
        let prefix = std::env::var(gesticulate_runtime::bus::PREFIX_ENV).unwrap_or_default();
        StateFile::at(state_dir().join(state_file_name(&prefix, robot_url)))
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The state, empty when there is no file. A file that is not a sink state is an
    /// error (the caller logs it and goes on as with none).
    pub fn load(&self) -> Result<SinkState, StateError> {
        let io = |source| StateError::Io {
            path: self.path.clone(),
            cause: source,
        };
        let file = match std::fs::File::open(&self.path) {
            Ok(f) => f,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(SinkState::default()),
            Err(e) => return Err(io(e)),
        };
        let len = file.metadata().map_err(io)?.len();
        if len > MAX_STATE_BYTES {
            return Err(StateError::Corrupt {
                path: self.path.clone(),
                reason: format!("{len} bytes, more than {MAX_STATE_BYTES}"),
            });
        }
        serde_json::from_reader(std::io::BufReader::new(file)).map_err(|e| StateError::Corrupt {
            path: self.path.clone(),
            reason: e.to_string(),
        })
    }

    /// Writes `state` atomically, or removes the file when there is nothing to keep.
    pub fn store(&self, state: &SinkState) -> Result<(), StateError> {
        let io = |source| StateError::Io {
            path: self.path.clone(),
            cause: source,
        };
        if state.is_empty() {
            return match std::fs::remove_file(&self.path) {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(io(e)),
                _ => Ok(()),
            };
        }
        let dir = self.path.parent().unwrap_or(Path::new("."));
        create_private_dir(dir).map_err(io)?;
        let mut state = state.clone();
        state.boot_id = boot_id();
        let text = serde_json::to_vec(&state).map_err(|e| io(std::io::Error::other(e)))?;
        let tmp = self
            .path
            .with_extension(format!("tmp{}", std::process::id()));
        std::fs::write(&tmp, text).map_err(io)?;
        std::fs::rename(&tmp, &self.path).map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            io(e)
        })
    }

    /// Loads, changes with `f`, stores. A state that cannot be read counts as empty (it is
    /// replaced).
    pub fn update(&self, f: impl FnOnce(&mut SinkState)) -> Result<(), StateError> {
        let mut state = self.load().unwrap_or_else(|e| {
            tracing::warn!("{e}");
            SinkState::default()
        });
        f(&mut state);
        self.store(&state)
    }
}

/// Creates `dir` (and its parents) readable by its user only.
fn create_private_dir(dir: &Path) -> std::io::Result<()> {
    use std::os::unix::fs::DirBuilderExt;
    match std::fs::DirBuilder::new()
        .recursive(true)
        .mode(0o700)
        .create(dir)
    {
        Err(e) if e.kind() != std::io::ErrorKind::AlreadyExists => Err(e),
        _ => Ok(()),
    }
}

/// The part of `plan` still to come `elapsed_s` after it started, timed from now: the
/// keyframes not yet due. Empty when the plan is over.
pub fn remaining_plan(plan: &SavedTrajectory, elapsed_s: f32) -> Trajectory {
    let mut out = Trajectory::default();
    for (t, pose) in plan.times.iter().zip(&plan.poses) {
        let left = t - elapsed_s;
        if left.is_finite() && left > 0.0 {
            out.times.push(left);
            out.poses.push(*pose);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan() -> SavedTrajectory {
        SavedTrajectory {
            times: vec![0.5, 1.0, 1.5, 2.0],
            poses: (0..4).map(|i| [i as f32 * 0.1; PEPPER_JOINTS]).collect(),
        }
    }

    #[test]
    fn the_rest_of_a_plan_is_timed_from_now() {
        let rest = remaining_plan(&plan(), 1.2);
        assert_eq!(rest.times.len(), 2);
        assert!((rest.times[0] - 0.3).abs() < 1e-6 && (rest.times[1] - 0.8).abs() < 1e-6);
        assert_eq!(rest.poses[0], [0.2; PEPPER_JOINTS]);
        assert!(remaining_plan(&plan(), 2.0).poses.is_empty());
        assert_eq!(remaining_plan(&plan(), 0.0).poses.len(), 4);
    }

    #[test]
    fn names_differ_by_graph_and_url_and_are_file_safe() {
        let a = state_file_name("gdemo1_", "tcp://10.0.0.2:9559");
        assert!(!a.contains('/') && !a.contains(':'), "{a}");
        assert_ne!(a, state_file_name("gdemo2_", "tcp://10.0.0.2:9559"));
        assert_ne!(a, state_file_name("gdemo1_", "tcp://10.0.0.2_9559"));
    }

    #[test]
    fn a_state_round_trips_and_an_empty_one_removes_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let file = StateFile::at(dir.path().join("deep/er/s.json"));
        assert_eq!(file.load().unwrap(), SinkState::default());
        let state = SinkState {
            next_id: 4,
            robot_originals: Some(RobotOriginals {
                autonomous_life_state: Some("solitary".into()),
                speaking_movement_enabled: Some(true),
            }),
            playing: Some(SavedUtterance {
                id: 3,
                text: "hello".into(),
                capture_ns: 1,
                started_ns: 2,
                speech_end_ns: 3,
                plan: plan(),
                plan_start_ns: 2,
                resting_tail: false,
                extend_at_ns: Some(5),
                extensions: 0,
            }),
            ..Default::default()
        };
        file.store(&state).unwrap();
        let back = file.load().unwrap();
        assert_eq!(back.boot_id, boot_id());
        assert_eq!(
            SinkState {
                boot_id: String::new(),
                ..back
            },
            state
        );
        file.update(|s| {
            s.playing = None;
            s.robot_originals = None;
        })
        .unwrap();
        assert!(!file.path().exists(), "nothing left to keep");
    }

    #[test]
    fn a_file_that_is_not_a_state_is_an_error_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.json");
        std::fs::write(&path, "{\"next_id\": \"three\"").unwrap();
        let e = StateFile::at(path).load().unwrap_err().to_string();
        assert!(e.contains("s.json") && !e.contains('\n'), "{e}");
        let file = StateFile::at(dir.path().join("s.json"));
        file.update(|s| s.next_id = 2).unwrap();
        assert!(!file.path().exists(), "replaced by an empty state");
    }
}
