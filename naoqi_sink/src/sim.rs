//! `sim` and `log`: robots without a robot.
//!
//! - [`SimRobot`] is a simulated Pepper: it follows commands at ALMotion's 20 ms cycle,
//!   no joint faster than the URDF's maximum velocity, and writes what it did, as it does
//!   it, in files a video can be drawn from afterwards ([`SimOutputs`]): the pose of every
//!   cycle (`DIR/sim_pose.csv`), what it said and when (`DIR/sim_speech.csv`) and the
//!   person it was imitating (`DIR/sim_human.csv`). [`read_sim_outputs`] reads them back,
//!   also after the sim was killed mid-line.
//! - [`LogRobot`] writes the commands themselves as a pose CSV, each keyframe of a
//!   trajectory when it falls due (so a preempted trajectory's unplayed rest is not in
//!   the file) and each streamed pose when it is sent.
//!
//! Both speak for as long as the trajectory started with the speech lasts.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use gesticulate_runtime::csv::{self, CsvError, CsvRow, CsvWriter, PoseFrame, SkeletonFrame};
use gesticulate_runtime::pepper::REST_POSE;
use gesticulate_runtime::skeleton::SkeletonJoint;
use gesticulate_runtime::Skeleton;

use crate::follow::{step_toward, Follower};
use crate::robot::{Robot, RobotError, SimulatedSpeech, Trajectory};
use crate::safety::JointPose;

/// ALMotion's control cycle, nanoseconds.
pub const CYCLE_NS: u64 = 20_000_000;
/// Cycles between two rows of the person imitated (a video frame's worth: 25 a second).
pub const HUMAN_EVERY_CYCLES: u64 = 2;

/// The person being imitated, which the sink hands the sim to write beside the robot.
pub type HumanFeed = Arc<Mutex<Option<Skeleton>>>;

/// Names of the sim's output files inside its directory.
pub const SIM_POSE_CSV: &str = "sim_pose.csv";
pub const SIM_SPEECH_CSV: &str = "sim_speech.csv";
pub const SIM_HUMAN_CSV: &str = "sim_human.csv";

/// A CSV of the runtime's formats written row by row.
struct RowLog<T: CsvRow> {
    writer: Option<CsvWriter<BufWriter<File>, T>>,
    path: PathBuf,
}

type PoseLog = RowLog<PoseFrame>;

impl<T: CsvRow> RowLog<T> {
    fn create(path: &Path) -> Result<RowLog<T>, RobotError> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)?;
        }
        let file = File::create(path)
            .map_err(|e| RobotError::Other(format!("cannot create {}: {e}", path.display())))?;
        Ok(RowLog {
            writer: Some(CsvWriter::new(
                BufWriter::new(file),
                path.display().to_string(),
            )),
            path: path.to_path_buf(),
        })
    }

    fn write_row(&mut self, row: &T) -> Result<(), RobotError> {
        if let Some(w) = &mut self.writer {
            w.write_row(row)
                .map_err(|e| RobotError::Other(e.to_string()))?;
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<(), RobotError> {
        if let Some(w) = self.writer.take() {
            w.finish().map_err(|e| RobotError::Other(e.to_string()))?;
        }
        Ok(())
    }
}

impl PoseLog {
    fn write(&mut self, t: f64, joints: &JointPose) -> Result<(), RobotError> {
        self.write_row(&PoseFrame { t, joints: *joints })
    }
}

impl<T: CsvRow> Drop for RowLog<T> {
    fn drop(&mut self) {
        let _ = self.finish();
    }
}

/// Files a [`SimRobot`] writes.
#[derive(Debug, Clone, PartialEq)]
pub struct SimOutputs {
    pub dir: PathBuf,
    /// The robot's pose at every 20 ms cycle (pose CSV).
    pub pose_csv: PathBuf,
    /// Each sentence said, with the times it started and ended ([`SpeechRow`]).
    pub speech_csv: PathBuf,
    /// The person imitated while the robot streamed their pose, every other cycle; a row
    /// without joints (skeleton CSV's gap) when there is none or the robot stops
    /// following them.
    pub human_csv: PathBuf,
}

impl SimOutputs {
    /// The files of a sim writing into `dir`.
    pub fn in_dir(dir: &Path) -> SimOutputs {
        SimOutputs {
            dir: dir.to_path_buf(),
            pose_csv: dir.join(SIM_POSE_CSV),
            speech_csv: dir.join(SIM_SPEECH_CSV),
            human_csv: dir.join(SIM_HUMAN_CSV),
        }
    }
}

/// One sentence of `sim_speech.csv` (header `start,end,text`): times in seconds of the
/// sim's clock (as the pose CSV's `t`), the text quoted as CSV quotes it (`"` doubled),
/// with line breaks written as spaces so a row is one line.
#[derive(Debug, Clone, PartialEq)]
pub struct SpeechRow {
    pub start: f64,
    pub end: f64,
    pub text: String,
}

/// The header line of `sim_speech.csv`.
pub const SPEECH_CSV_HEADER: &str = "start,end,text";

impl SpeechRow {
    /// The row as a line of the file (without the newline).
    pub fn to_line(&self) -> String {
        let one_line: String = self
            .text
            .chars()
            .map(|c| if c == '\n' || c == '\r' { ' ' } else { c })
            .collect();
        format!(
            "{},{},\"{}\"",
            self.start,
            self.end,
            one_line.replace('"', "\"\"")
        )
    }

    /// Parses a line of the file; `None` when it is not a row of this format.
    pub fn parse(line: &str) -> Option<SpeechRow> {
        let (start, rest) = line.split_once(',')?;
        let (end, quoted) = rest.split_once(',')?;
        let inner = quoted.strip_prefix('"')?.strip_suffix('"')?;
        // Inside the quotes, every `"` comes doubled.
        if inner.replace("\"\"", "").contains('"') {
            return None;
        }
        let (start, end) = (start.parse::<f64>().ok()?, end.parse::<f64>().ok()?);
        (start.is_finite() && end.is_finite() && start <= end).then(|| SpeechRow {
            start,
            end,
            text: inner.replace("\"\"", "\""),
        })
    }
}

/// What a sim wrote, read back.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SimRecord {
    pub poses: Vec<PoseFrame>,
    pub speech: Vec<SpeechRow>,
    pub human: Vec<SkeletonFrame>,
}

/// What was wrong with the files of a sim.
#[derive(Debug, thiserror::Error)]
pub enum SimRecordError {
    #[error("{file}: {cause}")]
    Read { file: String, cause: std::io::Error },
    #[error(transparent)]
    Csv(#[from] CsvError),
    #[error("{file}:{line}: not a row of `{SPEECH_CSV_HEADER}`")]
    Speech { file: String, line: usize },
}

/// The text of `path` up to its last complete line: a sim killed while writing leaves a
/// partial last line, which is dropped rather than failing the whole file.
fn complete_lines(path: &Path) -> Result<String, SimRecordError> {
    let mut text = std::fs::read_to_string(path).map_err(|cause| SimRecordError::Read {
        file: path.display().to_string(),
        cause,
    })?;
    text.truncate(text.rfind('\n').map_or(0, |i| i + 1));
    Ok(text)
}

/// Rows of a CSV of the runtime's formats; a file without even its header is empty.
fn read_row_log<T: CsvRow>(path: &Path) -> Result<Vec<T>, SimRecordError> {
    let text = complete_lines(path)?;
    if text.trim().is_empty() {
        return Ok(Vec::new());
    }
    Ok(csv::read_rows(
        text.as_bytes(),
        &path.display().to_string(),
    )?)
}

fn read_speech(path: &Path) -> Result<Vec<SpeechRow>, SimRecordError> {
    let text = complete_lines(path)?;
    let file = || path.display().to_string();
    let mut lines = text.lines().enumerate();
    match lines.next() {
        None => return Ok(Vec::new()),
        Some((_, header)) if header.trim() == SPEECH_CSV_HEADER => {}
        Some(_) => {
            return Err(SimRecordError::Speech {
                file: file(),
                line: 1,
            })
        }
    }
    lines
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            SpeechRow::parse(l).ok_or(SimRecordError::Speech {
                file: file(),
                line: i + 1,
            })
        })
        .collect()
}

/// Reads the files a sim wrote into `outputs.dir`. The pose CSV must be there; the
/// speech and the person may be missing (a sim of an older version, or one that never
/// spoke).
pub fn read_sim_outputs(outputs: &SimOutputs) -> Result<SimRecord, SimRecordError> {
    let optional = |path: &Path| path.exists();
    Ok(SimRecord {
        poses: read_row_log(&outputs.pose_csv)?,
        speech: if optional(&outputs.speech_csv) {
            read_speech(&outputs.speech_csv)?
        } else {
            Vec::new()
        },
        human: if optional(&outputs.human_csv) {
            read_row_log(&outputs.human_csv)?
        } else {
            Vec::new()
        },
    })
}

/// `skeleton` as a row of the person's CSV: joints a reader would refuse (further than
/// the format's bound, which only a corrupt source sends) are left out.
fn human_row(t: f64, skeleton: Option<&Skeleton>) -> SkeletonFrame {
    let mut row = Skeleton::untracked();
    if let Some(s) = skeleton {
        for j in SkeletonJoint::ALL {
            let p = s
                .joint(j)
                .filter(|p| p.iter().all(|v| f64::from(v.abs()) <= csv::MAX_POSITION_M));
            row.set_joint(j, p, 1.0);
        }
        row.tracked = u8::from(row.confidence.iter().any(|&c| c > 0.0));
    }
    SkeletonFrame { t, skeleton: row }
}

/// A simulated Pepper.
pub struct SimRobot {
    pose: JointPose,
    follower: Follower,
    /// Time of the last simulated cycle; `None` before the first tick.
    sim_ns: Option<u64>,
    t0_ns: u64,
    cycles: u64,
    poses: PoseLog,
    speech_log: BufWriter<File>,
    humans: RowLog<SkeletonFrame>,
    /// Whether the last row of the person's CSV had a person in it.
    human_shown: bool,
    human: HumanFeed,
    speech: SimulatedSpeech,
    outputs: SimOutputs,
}

impl SimRobot {
    /// A Pepper standing at rest, writing into `dir` (created if missing).
    pub fn create(dir: &Path) -> Result<SimRobot, RobotError> {
        std::fs::create_dir_all(dir)
            .map_err(|e| RobotError::Other(format!("cannot create {}: {e}", dir.display())))?;
        let outputs = SimOutputs::in_dir(dir);
        let poses = PoseLog::create(&outputs.pose_csv)?;
        let humans = RowLog::create(&outputs.human_csv)?;
        let mut speech_log = BufWriter::new(File::create(&outputs.speech_csv).map_err(|e| {
            RobotError::Other(format!(
                "cannot create {}: {e}",
                outputs.speech_csv.display()
            ))
        })?);
        writeln!(speech_log, "{SPEECH_CSV_HEADER}")?;
        Ok(SimRobot {
            pose: REST_POSE,
            follower: Follower::new(REST_POSE),
            sim_ns: None,
            t0_ns: 0,
            cycles: 0,
            poses,
            speech_log,
            humans,
            human_shown: false,
            human: Arc::new(Mutex::new(None)),
            speech: SimulatedSpeech::default(),
            outputs,
        })
    }

    pub fn outputs(&self) -> &SimOutputs {
        &self.outputs
    }

    /// Where the sink puts the person being imitated (or `None`), for the person's CSV.
    pub fn human_feed(&self) -> HumanFeed {
        self.human.clone()
    }

    fn now(&self) -> u64 {
        self.sim_ns.unwrap_or(0)
    }

    fn t(&self, ns: u64) -> f64 {
        ns.saturating_sub(self.t0_ns) as f64 / 1e9
    }

    fn cycle(&mut self, at_ns: u64) -> Result<(), RobotError> {
        let (wanted, speed) = self.follower.wanted_at(at_ns);
        step_toward(&mut self.pose, &wanted, CYCLE_NS as f64 / 1e9, speed);
        let t = self.t(at_ns);
        self.poses.write(t, &self.pose)?;
        if self.cycles.is_multiple_of(HUMAN_EVERY_CYCLES) {
            // The person counts while the robot follows them, not while it gestures.
            let human = if matches!(self.follower.motion(), crate::follow::Motion::Stream { .. }) {
                *self.human.lock().unwrap_or_else(|e| e.into_inner())
            } else {
                None
            };
            let row = human_row(t, human.as_ref());
            let shown = row.skeleton.tracked != 0;
            // A gap is written once, when the person goes, not every frame they are away.
            if shown || self.human_shown {
                self.humans.write_row(&row)?;
            }
            self.human_shown = shown;
        }
        self.cycles += 1;
        Ok(())
    }
}

impl Robot for SimRobot {
    fn name(&self) -> String {
        format!("sim {}", self.outputs.dir.display())
    }

    fn prepare(&mut self) -> Result<(), RobotError> {
        Ok(())
    }

    fn current_pose(&mut self) -> Result<JointPose, RobotError> {
        Ok(self.pose)
    }

    fn start_trajectory(&mut self, trajectory: &Trajectory) -> Result<(), RobotError> {
        self.follower
            .start_trajectory(self.pose, trajectory, self.now());
        Ok(())
    }

    fn set_pose(&mut self, pose: &JointPose, speed_fraction: f32) -> Result<(), RobotError> {
        self.follower.stream(*pose, speed_fraction);
        Ok(())
    }

    fn start_speech(&mut self, text: &str, expected_s: f32) -> Result<(), RobotError> {
        self.speech.start(self.now(), expected_s);
        // The simulated voice ends when its expected duration is up: the end is known now,
        // and the row is on disk even if the sim is killed mid-sentence.
        let start = self.t(self.now());
        let end = self.t(self.speech.until_ns());
        let row = SpeechRow {
            start,
            end,
            text: text.to_string(),
        };
        writeln!(self.speech_log, "{}", row.to_line())?;
        self.speech_log.flush()?;
        Ok(())
    }

    fn speech_done(&mut self) -> Result<bool, RobotError> {
        Ok(self.speech.done(self.now()))
    }

    fn resume_speech(&mut self, expected_end_ns: u64) -> Result<(), RobotError> {
        self.speech.resume(expected_end_ns);
        Ok(())
    }

    fn stop_motion(&mut self) -> Result<(), RobotError> {
        self.follower.stop(self.pose);
        Ok(())
    }

    /// The simulated voice falls silent now (`sim_speech.csv` keeps the sentence's row
    /// as it was started).
    fn stop_speech(&mut self) -> Result<(), RobotError> {
        self.speech.stop(self.now());
        Ok(())
    }

    /// Simulates every 20 ms cycle up to `now_ns` (the first tick starts the clock).
    fn tick(&mut self, now_ns: u64) -> Result<(), RobotError> {
        let Some(mut sim) = self.sim_ns else {
            self.sim_ns = Some(now_ns);
            self.t0_ns = now_ns;
            return self.cycle(now_ns);
        };
        while sim + CYCLE_NS <= now_ns {
            sim += CYCLE_NS;
            self.sim_ns = Some(sim);
            self.cycle(sim)?;
        }
        Ok(())
    }

    fn release(&mut self) -> Result<(), RobotError> {
        self.poses.finish()?;
        self.humans.finish()?;
        self.speech_log.flush()?;
        Ok(())
    }
}

/// Commands written to a pose CSV.
pub struct LogRobot {
    follower: Follower,
    now_ns: u64,
    t0_ns: Option<u64>,
    /// Keyframes of the running trajectory already written.
    written: usize,
    rows: PoseLog,
    speech: SimulatedSpeech,
}

impl LogRobot {
    pub fn create(path: &Path) -> Result<LogRobot, RobotError> {
        Ok(LogRobot {
            follower: Follower::new(REST_POSE),
            now_ns: 0,
            t0_ns: None,
            written: 0,
            rows: PoseLog::create(path)?,
            speech: SimulatedSpeech::default(),
        })
    }

    pub fn path(&self) -> &Path {
        &self.rows.path
    }

    fn t(&self, ns: u64) -> f64 {
        ns.saturating_sub(self.t0_ns.unwrap_or(ns)) as f64 / 1e9
    }

    fn write_due(&mut self) -> Result<(), RobotError> {
        let crate::follow::Motion::Trajectory {
            trajectory,
            start_ns,
            ..
        } = self.follower.motion().clone()
        else {
            return Ok(());
        };
        while let (Some(&t), Some(pose)) = (
            trajectory.times.get(self.written),
            trajectory.poses.get(self.written),
        ) {
            let due = start_ns + (t as f64 * 1e9) as u64;
            if due > self.now_ns {
                break;
            }
            let row_t = self.t(due);
            self.rows.write(row_t, pose)?;
            self.written += 1;
        }
        Ok(())
    }
}

impl Robot for LogRobot {
    fn name(&self) -> String {
        format!("log {}", self.rows.path.display())
    }

    fn prepare(&mut self) -> Result<(), RobotError> {
        Ok(())
    }

    /// The robot is taken to be where the commands want it.
    fn current_pose(&mut self) -> Result<JointPose, RobotError> {
        Ok(self.follower.wanted_at(self.now_ns).0)
    }

    fn start_trajectory(&mut self, trajectory: &Trajectory) -> Result<(), RobotError> {
        let from = self.follower.wanted_at(self.now_ns).0;
        self.follower
            .start_trajectory(from, trajectory, self.now_ns);
        self.written = 0;
        self.write_due()
    }

    fn set_pose(&mut self, pose: &JointPose, speed_fraction: f32) -> Result<(), RobotError> {
        self.follower.stream(*pose, speed_fraction);
        let t = self.t(self.now_ns);
        self.rows.write(t, pose)
    }

    fn start_speech(&mut self, text: &str, expected_s: f32) -> Result<(), RobotError> {
        tracing::info!(text, "log: say");
        self.speech.start(self.now_ns, expected_s);
        Ok(())
    }

    fn speech_done(&mut self) -> Result<bool, RobotError> {
        Ok(self.speech.done(self.now_ns))
    }

    fn resume_speech(&mut self, expected_end_ns: u64) -> Result<(), RobotError> {
        self.speech.resume(expected_end_ns);
        Ok(())
    }

    fn stop_motion(&mut self) -> Result<(), RobotError> {
        let here = self.follower.wanted_at(self.now_ns).0;
        self.follower.stop(here);
        Ok(())
    }

    fn stop_speech(&mut self) -> Result<(), RobotError> {
        tracing::info!("log: speech stopped");
        self.speech.stop(self.now_ns);
        Ok(())
    }

    fn tick(&mut self, now_ns: u64) -> Result<(), RobotError> {
        self.now_ns = now_ns;
        self.t0_ns.get_or_insert(now_ns);
        self.write_due()
    }

    fn release(&mut self) -> Result<(), RobotError> {
        self.rows.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gesticulate_runtime::csv::read_pose_csv;
    use gesticulate_runtime::pepper::PepperJoint;

    fn wave() -> Trajectory {
        let mut t = Trajectory::default();
        for k in 1..=30 {
            let mut p = REST_POSE;
            p[PepperJoint::LShoulderPitch.index()] = 1.56 - 0.05 * k as f32;
            t.times.push(k as f32 / 15.0);
            t.poses.push(p);
        }
        t
    }

    #[test]
    fn sim_follows_at_20_ms_and_writes_what_it_did() {
        let dir = tempfile::tempdir().unwrap();
        let mut sim = SimRobot::create(dir.path()).unwrap();
        let t0 = 5_000_000_000u64;
        sim.tick(t0).unwrap();
        sim.start_trajectory(&wave()).unwrap();
        sim.start_speech("hello \"there\"", 1.0).unwrap();
        assert!(!sim.speech_done().unwrap());
        sim.tick(t0 + 3_000_000_000).unwrap();
        assert!(sim.speech_done().unwrap());
        let end = sim.current_pose().unwrap()[PepperJoint::LShoulderPitch.index()];
        assert!((end - 0.06).abs() < 1e-4, "{end}");
        sim.release().unwrap();
        let rows = read_pose_csv(&sim.outputs().pose_csv).unwrap();
        assert_eq!(rows.len(), 151);
        assert!(rows
            .windows(2)
            .all(|w| ((w[1].t - w[0].t) - 0.02).abs() < 1e-9));
        // Never faster than the URDF's max velocity.
        for w in rows.windows(2) {
            for j in PepperJoint::ALL {
                let v = (w[1].joints[j.index()] - w[0].joints[j.index()]).abs() / 0.02;
                assert!(v <= j.limit().max_velocity * 1.001);
            }
        }
        let speech = std::fs::read_to_string(&sim.outputs().speech_csv).unwrap();
        assert_eq!(speech, "start,end,text\n0,1,\"hello \"\"there\"\"\"\n");
        let record = read_sim_outputs(sim.outputs()).unwrap();
        assert_eq!(record.poses, rows);
        assert_eq!(
            record.speech,
            [SpeechRow {
                start: 0.0,
                end: 1.0,
                text: "hello \"there\"".into()
            }]
        );
        // It never followed a person.
        assert!(record.human.is_empty());
    }

    fn person(x: f32) -> Skeleton {
        let mut s = Skeleton::untracked();
        s.set_joint(SkeletonJoint::Torso, Some([x, 0.0, 1.0]), 1.0);
        s.set_joint(SkeletonJoint::Head, Some([x, 0.0, 1.6]), 1.0);
        // A corrupt source's joint, which the CSV's reader would refuse.
        s.set_joint(SkeletonJoint::LeftFoot, Some([1e6, 0.0, 0.0]), 1.0);
        s.tracked = 1;
        s
    }

    #[test]
    fn the_person_is_written_while_followed_and_a_gap_once_when_not() {
        let dir = tempfile::tempdir().unwrap();
        let mut sim = SimRobot::create(dir.path()).unwrap();
        let feed = sim.human_feed();
        sim.tick(0).unwrap();
        *feed.lock().unwrap() = Some(person(2.0));
        sim.set_pose(&REST_POSE, 0.5).unwrap();
        // Cycles 1..=10 (0.02 .. 0.2 s): rows on the even ones.
        sim.tick(200_000_000).unwrap();
        sim.start_trajectory(&wave()).unwrap();
        sim.tick(400_000_000).unwrap();
        sim.release().unwrap();
        let human = read_sim_outputs(sim.outputs()).unwrap().human;
        let times: Vec<f64> = human
            .iter()
            .map(|r| (r.t * 100.0).round() / 100.0)
            .collect();
        assert_eq!(times, [0.04, 0.08, 0.12, 0.16, 0.2, 0.24]);
        let shown = &human[0].skeleton;
        assert_eq!(shown.joint(SkeletonJoint::Torso), Some([2.0, 0.0, 1.0]));
        assert_eq!(shown.joint(SkeletonJoint::LeftFoot), None);
        // The trajectory took over between 0.2 and 0.24 s: one gap row, then nothing.
        assert_eq!(human[5].skeleton.tracked, 0);
    }

    #[test]
    fn speech_rows_round_trip_on_one_line() {
        let row = SpeechRow {
            start: 1.5,
            end: 4.25,
            text: "say \"hi\",\nthen, go".into(),
        };
        let line = row.to_line();
        assert_eq!(line, "1.5,4.25,\"say \"\"hi\"\", then, go\"");
        let back = SpeechRow::parse(&line).unwrap();
        assert_eq!(
            (back.start, back.end, back.text.as_str()),
            (1.5, 4.25, "say \"hi\", then, go")
        );
        for bad in [
            "1,2,hi",
            "1,2,\"a\"b\"",
            "x,2,\"a\"",
            "3,2,\"a\"",
            "1,inf,\"a\"",
        ] {
            assert_eq!(SpeechRow::parse(bad), None, "{bad}");
        }
    }

    #[test]
    fn files_cut_mid_line_read_back_to_their_last_whole_line() {
        let dir = tempfile::tempdir().unwrap();
        let outputs = SimOutputs::in_dir(dir.path());
        let header = csv::pose_csv_header();
        let joints = ["0"; 14].join(",");
        std::fs::write(
            &outputs.pose_csv,
            format!("{header}\n0,{joints}\n0.02,0.1,0."),
        )
        .unwrap();
        std::fs::write(&outputs.speech_csv, "start,end,text\n0,1,\"hel").unwrap();
        let record = read_sim_outputs(&outputs).unwrap();
        assert_eq!(record.poses.len(), 1);
        assert!(record.speech.is_empty() && record.human.is_empty());
        // A bad line that is not the last is an error naming the file and line.
        std::fs::write(&outputs.speech_csv, "start,end,text\nnonsense\n0,1,\"a\"\n").unwrap();
        let e = read_sim_outputs(&outputs).unwrap_err().to_string();
        assert!(e.contains("sim_speech.csv:2"), "{e}");
    }

    #[test]
    fn sim_streams_at_the_given_fraction() {
        let dir = tempfile::tempdir().unwrap();
        let mut sim = SimRobot::create(dir.path()).unwrap();
        sim.tick(0).unwrap();
        let mut target = REST_POSE;
        target[0] = 1.0;
        sim.set_pose(&target, 0.1).unwrap();
        sim.tick(100_000_000).unwrap();
        let moved = sim.current_pose().unwrap()[0];
        assert!((moved - 5.0 * 0.02 * 0.733998).abs() < 1e-4, "{moved}");
        sim.stop_motion().unwrap();
        sim.tick(200_000_000).unwrap();
        assert_eq!(sim.current_pose().unwrap()[0], moved);
    }

    #[test]
    fn log_writes_keyframes_as_they_fall_due() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cmd.csv");
        let mut log = LogRobot::create(&path).unwrap();
        log.tick(1_000).unwrap();
        log.start_trajectory(&wave()).unwrap();
        log.tick(1_000 + 1_000_000_000).unwrap();
        log.stop_motion().unwrap();
        log.tick(1_000 + 5_000_000_000).unwrap();
        log.set_pose(&REST_POSE, 0.5).unwrap();
        log.release().unwrap();
        let rows = read_pose_csv(&path).unwrap();
        // 15 keyframes due in the first second, then the streamed pose at 5 s.
        assert_eq!(rows.len(), 16);
        assert!((rows[0].t - 1.0 / 15.0).abs() < 1e-6);
        assert_eq!(rows[15].t, 5.0);
        assert_eq!(rows[15].joints, REST_POSE);
    }
}
