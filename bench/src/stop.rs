//! How fast `gesticulate stop` takes hold: from the moment the stop is notified on
//! `gesticulate/stop` to the sink's first hold command to its robot backend
//! (`stop_motion`), with the sink imitating a person streamed at 30 Hz meanwhile.
//!
//! Three threads on a graph of their own, over the real bus: a pose publisher (the other
//! traffic), the sink core on a log robot in a node loop that does what the sink node's
//! does first on every wake-up ([`obey_stop`]), and this thread, which releases, waits
//! for imitation, notifies a stop and reads the time the robot was told to hold.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use gesticulate_naoqi_sink::config::SinkConfig;
use gesticulate_naoqi_sink::node::{obey_stop, Outbox, Sink};
use gesticulate_naoqi_sink::robot::{Robot, RobotError, Trajectory};
use gesticulate_naoqi_sink::sim::LogRobot;
use gesticulate_runtime::bus::{
    Bus, Flow, LeftoversGuard, StopCommand, StopOrigin, StopSignal, Wake,
};
use gesticulate_runtime::pepper::{PepperJoint, REST_POSE};
use gesticulate_runtime::services::{self, Delivery};
use gesticulate_runtime::{Pose, RobotCommand, PEPPER_JOINTS};
use hdrhistogram::Histogram;

use crate::graph::{unique_prefix, OutDir};
use crate::os::monotonic_ns;
use crate::plan::Profile;
use crate::report::{Compute, Percentiles};

/// The row's name in the report.
pub const NAME: &str = "stop: notified -> first hold (log robot, imitating)";

/// Stops timed: `(warmup, recorded)`. Each costs a release and some imitation first.
fn stops(profile: Profile) -> (u64, u64) {
    match profile {
        Profile::Full => (5, 200),
        Profile::Quick => (3, 40),
        Profile::Tiny => (1, 3),
    }
}

/// What the sink thread and this one share.
#[derive(Default)]
struct Probe {
    /// Set by this thread just before it notifies a stop; the next hold is timed.
    armed: AtomicBool,
    /// When the robot was told to hold (0: not yet).
    held_ns: AtomicU64,
    imitating: AtomicBool,
    done: AtomicBool,
}

/// A log robot that notes when it is first told to hold once armed.
struct TimedHold {
    inner: LogRobot,
    probe: Arc<Probe>,
}

impl Robot for TimedHold {
    fn name(&self) -> String {
        self.inner.name()
    }
    fn prepare(&mut self) -> Result<(), RobotError> {
        self.inner.prepare()
    }
    fn current_pose(&mut self) -> Result<[f32; PEPPER_JOINTS], RobotError> {
        self.inner.current_pose()
    }
    fn start_trajectory(&mut self, trajectory: &Trajectory) -> Result<(), RobotError> {
        self.inner.start_trajectory(trajectory)
    }
    fn set_pose(&mut self, pose: &[f32; PEPPER_JOINTS], speed: f32) -> Result<(), RobotError> {
        self.inner.set_pose(pose, speed)
    }
    fn start_speech(&mut self, text: &str, expected_s: f32) -> Result<(), RobotError> {
        self.inner.start_speech(text, expected_s)
    }
    fn speech_done(&mut self) -> Result<bool, RobotError> {
        self.inner.speech_done()
    }
    fn resume_speech(&mut self, expected_end_ns: u64) -> Result<(), RobotError> {
        self.inner.resume_speech(expected_end_ns)
    }
    fn stop_motion(&mut self) -> Result<(), RobotError> {
        if self.probe.armed.swap(false, Ordering::SeqCst) {
            self.probe.held_ns.store(monotonic_ns(), Ordering::SeqCst);
        }
        self.inner.stop_motion()
    }
    fn stop_speech(&mut self) -> Result<(), RobotError> {
        self.inner.stop_speech()
    }
    fn tick(&mut self, now_ns: u64) -> Result<(), RobotError> {
        self.inner.tick(now_ns)
    }
    fn release(&mut self) -> Result<(), RobotError> {
        self.inner.release()
    }
}

/// Robot messages go nowhere: only the hold is timed.
struct Discard;

impl Outbox for Discard {
    fn publish(&mut self, _message: RobotCommand) {}
}

/// The sink's node loop, as the sink node runs it, until `probe.done`.
fn sink_loop(prefix: &str, log: std::path::PathBuf, probe: Arc<Probe>) -> anyhow::Result<()> {
    let bus = Bus::on_graph(prefix, "bench_stop_sink")?;
    let stop = bus.stop_listener()?;
    let poses = bus.subscriber(&services::POSE, Delivery::Newest)?;
    let robot = TimedHold {
        inner: LogRobot::create(&log)?,
        probe: probe.clone(),
    };
    let mut sink = Sink::new(SinkConfig::default(), Box::new(robot), monotonic_ns());
    let mut no_units = |_: u32, _: u64| -> anyhow::Result<Vec<gesticulate_runtime::Unit>> {
        bail!("no speech in this benchmark")
    };
    bus.run(&[&stop, &poses], Some(Duration::from_millis(20)), |wake| {
        let now = monotonic_ns();
        obey_stop(&stop, &mut sink, now, &mut Discard);
        if let Some(pose) = poses.latest()? {
            sink.on_pose(&pose, now, &mut Discard);
        }
        if wake == Wake::Tick {
            sink.tick(now, &mut no_units, &mut Discard);
        }
        probe.imitating.store(sink.imitating(), Ordering::SeqCst);
        Ok(if probe.done.load(Ordering::SeqCst) {
            Flow::Stop
        } else {
            Flow::Continue
        })
    })?;
    Ok(())
}

/// A person's raised right arm at 30 Hz, until `probe.done`.
fn pose_loop(prefix: &str, probe: Arc<Probe>) -> anyhow::Result<()> {
    let bus = Bus::on_graph(prefix, "bench_stop_poses")?;
    let mut publisher = bus.publisher(&services::POSE)?;
    let mut pose = Pose {
        joints: REST_POSE,
        ..Default::default()
    };
    let mut k = 0u32;
    while !probe.done.load(Ordering::SeqCst) {
        pose.joints[PepperJoint::RShoulderPitch.index()] = 0.8 + 0.2 * (k as f32 * 0.1).sin();
        pose.header.capture_ns = monotonic_ns();
        publisher.publish(pose)?;
        k += 1;
        std::thread::sleep(Duration::from_millis(33));
    }
    Ok(())
}

/// Waits up to 10 s for `ready`.
fn wait(what: &str, ready: impl Fn() -> bool) -> anyhow::Result<()> {
    let deadline = Instant::now() + Duration::from_secs(10);
    while !ready() {
        if Instant::now() > deadline {
            bail!("{what}: not within 10 s");
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    Ok(())
}

/// The stop's latency row.
pub fn run(profile: Profile) -> anyhow::Result<Compute> {
    let prefix = unique_prefix();
    let _leftovers = LeftoversGuard(prefix.clone());
    let out = OutDir(std::env::temp_dir().join(&prefix));
    std::fs::create_dir_all(&out.0).with_context(|| format!("creating {}", out.0.display()))?;
    let probe = Arc::new(Probe::default());
    let sink = {
        let (prefix, probe, log) = (prefix.clone(), probe.clone(), out.0.join("cmd.csv"));
        std::thread::spawn(move || sink_loop(&prefix, log, probe))
    };
    let poses = {
        let (prefix, probe) = (prefix.clone(), probe.clone());
        std::thread::spawn(move || pose_loop(&prefix, probe))
    };
    let measured = measure(&prefix, &probe, stops(profile));
    probe.done.store(true, Ordering::SeqCst);
    let joined = [sink.join(), poses.join()];
    let time = measured?;
    for j in joined {
        j.map_err(|_| anyhow::anyhow!("a thread of the stop benchmark panicked"))??;
    }
    Ok(Compute {
        name: NAME.to_owned(),
        time,
        per_second: None,
    })
}

fn measure(
    prefix: &str,
    probe: &Probe,
    (warmup, recorded): (u64, u64),
) -> anyhow::Result<Percentiles> {
    let bus = Bus::on_graph(prefix, "bench_stop_tool")?;
    let notifier = bus.stop_notifier()?;
    let signal = |command| StopSignal {
        command,
        origin: StopOrigin::Local,
    };
    let mut histogram = Histogram::<u64>::new_with_bounds(1, 100_000_000_000, 3)
        .expect("1..100 s at 3 significant digits is a valid histogram");
    for i in 0..warmup + recorded {
        notifier.send(signal(StopCommand::Release))?;
        wait("imitation after a release", || {
            probe.imitating.load(Ordering::SeqCst)
        })?;
        // Imitating for a while, as a person would be when the stop comes.
        std::thread::sleep(Duration::from_millis(100));
        probe.held_ns.store(0, Ordering::SeqCst);
        probe.armed.store(true, Ordering::SeqCst);
        let notified = monotonic_ns();
        notifier.send(signal(StopCommand::Stop))?;
        wait("the hold after a stop", || {
            probe.held_ns.load(Ordering::SeqCst) != 0
        })?;
        let took = probe
            .held_ns
            .load(Ordering::SeqCst)
            .saturating_sub(notified);
        if i >= warmup {
            histogram.saturating_record(took.max(1));
        }
    }
    Ok(Percentiles::of(&histogram))
}
