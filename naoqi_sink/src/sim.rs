//! `sim` and `log`: robots without a robot.
//!
//! - [`SimRobot`] is a simulated Pepper: it follows commands at ALMotion's 20 ms cycle,
//!   no joint faster than the URDF's maximum velocity, and writes what it did: the pose of
//!   every cycle (`DIR/sim_pose.csv`), a video of its stick figure next to the person it
//!   imitates (`DIR/sim.mp4`, or `DIR/sim.avi`), and what it said (`DIR/sim_speech.csv`).
//! - [`LogRobot`] writes the commands themselves as a pose CSV, each keyframe of a
//!   trajectory when it falls due (so a preempted trajectory's unplayed rest is not in
//!   the file) and each streamed pose when it is sent.
//!
//! Both speak for as long as the trajectory started with the speech lasts.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use gesticulate_runtime::csv::{CsvWriter, PoseFrame};
use gesticulate_runtime::pepper::REST_POSE;
use gesticulate_runtime::Skeleton;

use crate::follow::{step_toward, Follower};
use crate::robot::{Robot, RobotError, SimulatedSpeech, Trajectory};
use crate::safety::JointPose;
use crate::video::{draw_frame, VideoFile};

/// ALMotion's control cycle, nanoseconds.
pub const CYCLE_NS: u64 = 20_000_000;
/// Video frames a second (one every other cycle).
pub const VIDEO_FPS: f64 = 25.0;

/// The person being imitated, shared with the sink so the video can show them.
pub type HumanFeed = Arc<Mutex<Option<Skeleton>>>;

/// Names of the sim's output files inside its directory.
pub const SIM_POSE_CSV: &str = "sim_pose.csv";
pub const SIM_SPEECH_CSV: &str = "sim_speech.csv";

struct PoseLog {
    writer: Option<CsvWriter<BufWriter<File>, PoseFrame>>,
    path: PathBuf,
}

impl PoseLog {
    fn create(path: &Path) -> Result<PoseLog, RobotError> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)?;
        }
        let file = File::create(path)
            .map_err(|e| RobotError::Other(format!("cannot create {}: {e}", path.display())))?;
        Ok(PoseLog {
            writer: Some(CsvWriter::new(
                BufWriter::new(file),
                path.display().to_string(),
            )),
            path: path.to_path_buf(),
        })
    }

    fn write(&mut self, t: f64, joints: &JointPose) -> Result<(), RobotError> {
        if let Some(w) = &mut self.writer {
            w.write_row(&PoseFrame { t, joints: *joints })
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

impl Drop for PoseLog {
    fn drop(&mut self) {
        let _ = self.finish();
    }
}

/// Files a [`SimRobot`] writes.
#[derive(Debug, Clone, PartialEq)]
pub struct SimOutputs {
    pub dir: PathBuf,
    pub pose_csv: PathBuf,
    /// `None` when video writing is off or no codec could be opened.
    pub video: Option<PathBuf>,
    pub speech_csv: PathBuf,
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
    video: Option<VideoFile>,
    speech_log: BufWriter<File>,
    human: HumanFeed,
    caption: String,
    speech: SimulatedSpeech,
    outputs: SimOutputs,
}

impl SimRobot {
    /// A Pepper standing at rest, writing into `dir` (created if missing).
    pub fn create(dir: &Path, with_video: bool) -> Result<SimRobot, RobotError> {
        std::fs::create_dir_all(dir)
            .map_err(|e| RobotError::Other(format!("cannot create {}: {e}", dir.display())))?;
        let pose_csv = dir.join(SIM_POSE_CSV);
        let speech_csv = dir.join(SIM_SPEECH_CSV);
        let poses = PoseLog::create(&pose_csv)?;
        let mut speech_log = BufWriter::new(File::create(&speech_csv).map_err(|e| {
            RobotError::Other(format!("cannot create {}: {e}", speech_csv.display()))
        })?);
        writeln!(speech_log, "t,text")?;
        let video = if with_video {
            match VideoFile::create(dir, VIDEO_FPS) {
                Ok(v) => Some(v),
                Err(e) => {
                    tracing::warn!("sim: no video: {e}");
                    None
                }
            }
        } else {
            None
        };
        let outputs = SimOutputs {
            dir: dir.to_path_buf(),
            pose_csv,
            video: video.as_ref().map(|v| v.path().to_path_buf()),
            speech_csv,
        };
        Ok(SimRobot {
            pose: REST_POSE,
            follower: Follower::new(REST_POSE),
            sim_ns: None,
            t0_ns: 0,
            cycles: 0,
            poses,
            video,
            speech_log,
            human: Arc::new(Mutex::new(None)),
            caption: String::new(),
            speech: SimulatedSpeech::default(),
            outputs,
        })
    }

    pub fn outputs(&self) -> &SimOutputs {
        &self.outputs
    }

    /// Where the sink puts the person being imitated (or `None`) for the video.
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
        if !self.caption.is_empty() && self.speech.done(at_ns) {
            self.caption.clear();
        }
        if self.cycles.is_multiple_of(2) {
            if let Some(video) = &mut self.video {
                let human =
                    if matches!(self.follower.motion(), crate::follow::Motion::Stream { .. }) {
                        *self.human.lock().unwrap_or_else(|e| e.into_inner())
                    } else {
                        None
                    };
                let caption = format!("t = {t:6.2} s  {}", self.caption);
                let frame = draw_frame(&self.pose, human.as_ref(), &caption)
                    .map_err(|e| RobotError::Other(format!("sim video: {e}")))?;
                video
                    .write(&frame)
                    .map_err(|e| RobotError::Other(e.to_string()))?;
            }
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
        let t = self.t(self.now());
        let quoted = text.replace('"', "\"\"");
        writeln!(self.speech_log, "{t},\"{quoted}\"")?;
        self.speech_log.flush()?;
        self.speech.start(self.now(), expected_s);
        self.caption = if text.chars().count() > 60 {
            format!("\"{}...\"", text.chars().take(57).collect::<String>())
        } else {
            format!("\"{text}\"")
        };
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
        self.speech_log.flush()?;
        if let Some(v) = &mut self.video {
            v.finish().map_err(|e| RobotError::Other(e.to_string()))?;
        }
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
        let mut sim = SimRobot::create(dir.path(), true).unwrap();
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
        assert_eq!(speech, "t,text\n0,\"hello \"\"there\"\"\"\n");
        assert!(sim.outputs().video.as_ref().unwrap().exists());
    }

    #[test]
    fn sim_streams_at_the_given_fraction() {
        let dir = tempfile::tempdir().unwrap();
        let mut sim = SimRobot::create(dir.path(), false).unwrap();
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
