//! Knowing when the robot did not follow: the NAOqi backend reads the joints back at a
//! low rate ([`READBACK_INTERVAL_NS`]) and compares them with what it sent. NAOqi's
//! reflexes (its self-collision and external-collision protections, a joint blocked by an
//! arm or a hand) stop a joint short of its command without saying so; the gesture then
//! freezes or is cut. A joint counts as stopped short when it is still (it moved less
//! than [`Tolerances::still_rad`] since the last reading) and farther than
//! [`Tolerances::short_rad`] from every pose the commands wanted over the last
//! [`Tolerances::lag_ns`] (the motors' lag), the commands modelled as ALMotion follows
//! them ([`crate::follow`]). One event is logged once: when it starts (the joints and by
//! how much), and when the robot follows again.
//!
//! Pure: the backend feeds it what it sent, the clock and the readings.

use std::collections::VecDeque;
use std::fmt;

use gesticulate_runtime::pepper::PepperJoint;

use crate::follow::{step_toward, Follower};
use crate::robot::Trajectory;
use crate::safety::JointPose;

/// How often the joints are read back: 5 Hz, little beside the 50 Hz of commands.
pub const READBACK_INTERVAL_NS: u64 = 200_000_000;
/// How much of the commanded past is kept (more than any lag allowed).
const HISTORY_NS: u64 = 2_000_000_000;

/// What counts as not following.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerances {
    /// Farther than this from what was commanded (rad; the hands' 0..1 alike): short.
    /// Pepper's joints hold their commands within a few hundredths of a radian.
    pub short_rad: f32,
    /// How far back the commands are taken to be still on their way (the motors' lag).
    pub lag_ns: u64,
    /// Moved less than this since the previous reading: still (stopped, not lagging).
    pub still_rad: f32,
}

impl Default for Tolerances {
    fn default() -> Self {
        Tolerances {
            short_rad: 0.1,
            lag_ns: 300_000_000,
            still_rad: 0.02,
        }
    }
}

/// Where the commands wanted the robot, modelled as ALMotion moves it, over the recent
/// past.
#[derive(Debug, Clone)]
pub struct Expected {
    follower: Follower,
    model: JointPose,
    at_ns: u64,
    history: VecDeque<(u64, JointPose)>,
}

impl Expected {
    /// The robot at `pose` at `now_ns`, holding it.
    pub fn new(pose: JointPose, now_ns: u64) -> Expected {
        Expected {
            follower: Follower::new(pose),
            model: pose,
            at_ns: now_ns,
            history: VecDeque::from([(now_ns, pose)]),
        }
    }

    /// Moves the model on to `now_ns`.
    pub fn advance(&mut self, now_ns: u64) {
        if now_ns <= self.at_ns {
            return;
        }
        let dt_s = (now_ns - self.at_ns) as f64 / 1e9;
        let (wanted, speed_fraction) = self.follower.wanted_at(now_ns);
        step_toward(&mut self.model, &wanted, dt_s, speed_fraction);
        self.at_ns = now_ns;
        self.history.push_back((now_ns, self.model));
        while self
            .history
            .front()
            .is_some_and(|(t, _)| *t + HISTORY_NS < now_ns)
        {
            self.history.pop_front();
        }
    }

    /// A trajectory sent at `now_ns` (from where the model is).
    pub fn start_trajectory(&mut self, trajectory: &Trajectory, now_ns: u64) {
        self.advance(now_ns);
        self.follower
            .start_trajectory(self.model, trajectory, now_ns);
    }

    /// A streamed pose sent at `now_ns`.
    pub fn stream(&mut self, target: JointPose, speed_fraction: f32, now_ns: u64) {
        self.advance(now_ns);
        self.follower.stream(target, speed_fraction);
    }

    /// The range of each joint's modelled pose over `[t_ns - lag_ns, t_ns]` (the pose
    /// in effect at the start of the window included).
    pub fn envelope(&self, t_ns: u64, lag_ns: u64) -> (JointPose, JointPose) {
        let start = t_ns.saturating_sub(lag_ns);
        let before = self.history.iter().rev().find(|(t, _)| *t <= start);
        let within = self
            .history
            .iter()
            .filter(|(t, _)| *t > start && *t <= t_ns);
        let mut poses = before.into_iter().chain(within).map(|(_, p)| p).peekable();
        let first = *poses.peek().copied().unwrap_or(&self.model);
        poses.fold((first, first), |(mut lo, mut hi), p| {
            for i in 0..p.len() {
                lo[i] = lo[i].min(p[i]);
                hi[i] = hi[i].max(p[i]);
            }
            (lo, hi)
        })
    }
}

/// One joint short of its command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shortfall {
    pub joint: PepperJoint,
    /// Where it is (sensed).
    pub sensed: f32,
    /// The nearest of what it was sent over the lag window.
    pub sent: f32,
}

impl Shortfall {
    pub fn short_by(&self) -> f32 {
        (self.sent - self.sensed).abs()
    }
}

impl fmt::Display for Shortfall {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{:?} {:.2} short (at {:.2}, sent {:.2})",
            self.joint,
            self.short_by(),
            self.sensed,
            self.sent
        )
    }
}

/// The joints that are still (against `previous`) and farther than the tolerance from
/// the `[lo, hi]` range they were sent over the lag window.
pub fn shortfalls(
    lo: &JointPose,
    hi: &JointPose,
    sensed: &JointPose,
    previous: &JointPose,
    tolerances: &Tolerances,
) -> Vec<Shortfall> {
    PepperJoint::ALL
        .into_iter()
        .filter_map(|joint| {
            let i = joint.index();
            let sent = sensed[i].clamp(lo[i], hi[i]);
            let still = (sensed[i] - previous[i]).abs() <= tolerances.still_rad;
            let short = Shortfall {
                joint,
                sensed: sensed[i],
                sent,
            };
            (still && short.short_by() > tolerances.short_rad).then_some(short)
        })
        .collect()
}

/// What a reading told, once per event.
#[derive(Debug, Clone, PartialEq)]
pub enum FollowEvent {
    /// These joints stopped short (they were following before).
    StoppedShort(Vec<Shortfall>),
    /// Every joint is back within the tolerance of its command.
    FollowsAgain,
}

/// The comparison of what was sent with what is read back.
#[derive(Debug, Clone, Default)]
pub struct Readback {
    tolerances: Tolerances,
    /// What was sent; none until a command after a stop (the robot holds where it is,
    /// which the next reading says).
    expected: Option<Expected>,
    /// The last reading.
    sensed: Option<JointPose>,
    /// The joints of the event in progress.
    short: [bool; gesticulate_runtime::PEPPER_JOINTS],
}

impl Readback {
    pub fn new(tolerances: Tolerances) -> Readback {
        Readback {
            tolerances,
            ..Readback::default()
        }
    }

    /// The model, started from the last reading (or `fallback` before any).
    fn expected(&mut self, fallback: JointPose, now_ns: u64) -> &mut Expected {
        let start = self.sensed.unwrap_or(fallback);
        self.expected
            .get_or_insert_with(|| Expected::new(start, now_ns))
    }

    /// A pose streamed at `now_ns`.
    pub fn sent_pose(&mut self, target: JointPose, speed_fraction: f32, now_ns: u64) {
        self.expected(target, now_ns)
            .stream(target, speed_fraction, now_ns);
    }

    /// A trajectory sent at `now_ns`.
    pub fn sent_trajectory(&mut self, trajectory: &Trajectory, now_ns: u64) {
        let fallback = trajectory.poses.first().copied().unwrap_or_default();
        self.expected(fallback, now_ns)
            .start_trajectory(trajectory, now_ns);
    }

    /// The motion was stopped, or the robot moved on its own (a wake-up, a reconnect):
    /// nothing is expected until the next command, and an event in progress ends.
    pub fn stopped(&mut self) {
        self.expected = None;
        self.sensed = None;
        self.short = Default::default();
    }

    /// Moves the model of the commands on to `now_ns`.
    pub fn advance(&mut self, now_ns: u64) {
        if let Some(e) = &mut self.expected {
            e.advance(now_ns);
        }
    }

    /// A reading of the joints taken at `t_ns`: an event when one starts or ends.
    pub fn on_reading(&mut self, t_ns: u64, sensed: &JointPose) -> Option<FollowEvent> {
        let previous = self.sensed.replace(*sensed)?;
        let expected = self.expected.as_ref()?;
        let (lo, hi) = expected.envelope(t_ns, self.tolerances.lag_ns);
        let was_short = self.short.iter().any(|&s| s);
        for joint in PepperJoint::ALL {
            let i = joint.index();
            let back =
                (sensed[i] - sensed[i].clamp(lo[i], hi[i])).abs() <= self.tolerances.short_rad;
            if back {
                self.short[i] = false;
            }
        }
        let new: Vec<Shortfall> = shortfalls(&lo, &hi, sensed, &previous, &self.tolerances)
            .into_iter()
            .filter(|s| !self.short[s.joint.index()])
            .collect();
        for s in &new {
            self.short[s.joint.index()] = true;
        }
        if !new.is_empty() {
            Some(FollowEvent::StoppedShort(new))
        } else if was_short && !self.short.iter().any(|&s| s) {
            Some(FollowEvent::FollowsAgain)
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gesticulate_runtime::pepper::REST_POSE;

    const MS: u64 = 1_000_000;
    const YAW: usize = 0;

    fn with_yaw(yaw: f32) -> JointPose {
        let mut p = REST_POSE;
        p[YAW] = yaw;
        p
    }

    /// A readback that streamed HeadYaw to `target` at 0 ms, ticked every 20 ms to `until`.
    fn streamed(target: f32, until_ms: u64) -> Readback {
        let mut r = Readback::new(Tolerances::default());
        assert_eq!(r.on_reading(0, &REST_POSE), None, "no command yet");
        r.sent_pose(with_yaw(target), 0.5, 0);
        for t in (20..=until_ms).step_by(20) {
            r.advance(t * MS);
        }
        r
    }

    #[test]
    fn a_joint_stopped_short_is_one_event_until_it_follows_again() {
        let mut r = streamed(0.5, 2_000);
        // Blocked at 0.2: the first reading there is a move, the next one still.
        assert_eq!(r.on_reading(1_000 * MS, &with_yaw(0.2)), None);
        let Some(FollowEvent::StoppedShort(s)) = r.on_reading(1_200 * MS, &with_yaw(0.2)) else {
            panic!("no event")
        };
        assert_eq!(s.len(), 1);
        assert_eq!(s[0].joint, PepperJoint::HeadYaw);
        assert!((s[0].short_by() - 0.3).abs() < 1e-5, "{}", s[0]);
        assert!(
            s[0].to_string().starts_with("HeadYaw 0.30 short"),
            "{}",
            s[0]
        );
        // Still short: no second line.
        assert_eq!(r.on_reading(1_400 * MS, &with_yaw(0.2)), None);
        assert_eq!(r.on_reading(1_600 * MS, &with_yaw(0.21)), None);
        // Freed, it reaches the command: the event ends, once.
        assert_eq!(
            r.on_reading(1_800 * MS, &with_yaw(0.49)),
            Some(FollowEvent::FollowsAgain)
        );
        assert_eq!(r.on_reading(2_000 * MS, &with_yaw(0.5)), None);
    }

    #[test]
    fn a_lagging_joint_on_its_way_is_not_short() {
        // HeadYaw's max speed is 7.3 rad/s: at 0.5 of it the model is at 1.5 in 0.41 s.
        let mut r = streamed(1.5, 1_400);
        // Behind the model but within what it was sent over the lag window.
        assert_eq!(r.on_reading(200 * MS, &with_yaw(0.3)), None);
        // Far behind, but moving toward it: lag, not a reflex.
        assert_eq!(r.on_reading(800 * MS, &with_yaw(0.6)), None);
        assert_eq!(r.on_reading(1_000 * MS, &with_yaw(0.9)), None);
        // Then still there: short.
        assert!(matches!(
            r.on_reading(1_200 * MS, &with_yaw(0.9)),
            Some(FollowEvent::StoppedShort(_))
        ));
        // Near enough its command is following.
        let mut r = streamed(0.5, 2_000);
        r.on_reading(1_000 * MS, &with_yaw(0.45));
        assert_eq!(r.on_reading(1_200 * MS, &with_yaw(0.45)), None);
    }

    #[test]
    fn a_trajectory_is_compared_with_where_it_was_at_that_time() {
        let mut r = Readback::new(Tolerances::default());
        r.on_reading(0, &REST_POSE);
        let trajectory = Trajectory {
            times: vec![1.0, 2.0],
            poses: vec![with_yaw(0.5), with_yaw(0.5)],
        };
        r.sent_trajectory(&trajectory, 0);
        for t in (20..=2_000).step_by(20) {
            r.advance(t * MS);
        }
        // Half way up the ramp at 0.5 s: 0.25 wanted; the robot there is following.
        r.on_reading(400 * MS, &with_yaw(0.2));
        assert_eq!(r.on_reading(500 * MS, &with_yaw(0.22)), None);
        // Held at 0.25 while the trajectory wants 0.5: short.
        r.on_reading(1_400 * MS, &with_yaw(0.25));
        assert!(matches!(
            r.on_reading(1_600 * MS, &with_yaw(0.25)),
            Some(FollowEvent::StoppedShort(_))
        ));
    }

    #[test]
    fn after_a_stop_nothing_is_expected_until_the_next_command() {
        let mut r = streamed(0.5, 2_000);
        r.stopped();
        assert_eq!(r.on_reading(1_000 * MS, &with_yaw(0.2)), None);
        assert_eq!(r.on_reading(1_200 * MS, &with_yaw(0.2)), None);
        // The next command starts from where the robot was read.
        r.sent_pose(with_yaw(0.2), 0.5, 1_300 * MS);
        r.advance(1_400 * MS);
        assert_eq!(r.on_reading(1_400 * MS, &with_yaw(0.2)), None);
    }

    #[test]
    fn the_envelope_spans_the_lag_window() {
        let mut e = Expected::new(with_yaw(0.0), 0);
        e.stream(with_yaw(1.0), 1.0, 0);
        for t in (20..=1_000).step_by(20) {
            e.advance(t * MS);
        }
        let (lo, hi) = e.envelope(100 * MS, 60 * MS);
        assert!(
            lo[YAW] > 0.0 && hi[YAW] > lo[YAW] && hi[YAW] < 1.0,
            "{} {}",
            lo[YAW],
            hi[YAW]
        );
        let (lo, hi) = e.envelope(1_000 * MS, 300 * MS);
        assert_eq!((lo[YAW], hi[YAW]), (1.0, 1.0));
    }
}
