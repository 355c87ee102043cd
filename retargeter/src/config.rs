//! Settings of the retargeter (`[retarget]`).

use serde::{Deserialize, Serialize};

/// How the arms are mapped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum ArmMethod {
    /// The paper's equations (section 3.1), in NAOqi's signs, each read where its frame
    /// is degenerate so the limb points where the person's does (see
    /// `kinematics::paper_left_arm`).
    Paper,
    /// The exact inverse of Pepper's arm chain: the robot's upper arm and forearm point
    /// along the human's wherever the robot can reach.
    #[default]
    Geometric,
}

/// Where the head yaw comes from when the skeleton carries no head orientation
/// (positions alone carry none: neck and head lie on the yaw axis).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum HeadYawProxy {
    /// Hold the head yaw at 0.
    #[default]
    Zero,
    /// The yaw of the person's shoulder line relative to the sensor: people turn head
    /// and shoulders together, so a body turn stands for a head turn.
    Shoulders,
}

/// How the retargeter cleans its output before it is learned or sent: a One Euro filter
/// (Casiez et al., CHI 2012) against the sensor's jitter, soft limits so a joint slows
/// into its range's end instead of hitting it, and a speed cap at a share of the motor's
/// URDF velocity, so what leaves is motion a person makes and the robot can follow.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SmoothingConfig {
    /// On by default: live imitation and `dataset` both want the person's motion, not the
    /// sensor's noise. Off gives the unfiltered angles (the "person's own angle" that
    /// `retarget --report` compares with).
    pub enabled: bool,
    /// Cut-off (Hz) at rest: lower removes more jitter, adds lag when slow.
    pub min_cutoff_hz: f32,
    /// Speed coefficient (Hz per rad/s): higher follows fast motion with less lag.
    pub beta: f32,
    /// Cut-off (Hz) of the derivative's own low-pass.
    pub derivative_cutoff_hz: f32,
    /// Frame rate assumed when frames carry no usable time.
    pub fallback_rate_hz: f32,
    /// Largest speed of each joint, as a share of its URDF velocity limit.
    pub max_speed_fraction: f32,
    /// Width (rad) of the band inside each limit where a joint eases into it: identity
    /// below the band, then an exponential approach that reaches the limit only at
    /// infinity, so a value past the limit still moves the joint a little.
    pub soft_limit_margin: f32,
}

impl Default for SmoothingConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            min_cutoff_hz: 1.5,
            beta: 0.5,
            derivative_cutoff_hz: 1.0,
            fallback_rate_hz: 30.0,
            max_speed_fraction: 0.45,
            soft_limit_margin: 0.05,
        }
    }
}

/// Settings of [`crate::Retargeter`]; the `[retarget]` section of a config file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RetargetConfig {
    pub arm_method: ArmMethod,
    /// K1 of the paper's eq. 6: HeadYaw = K1 x the human's head yaw. The paper gives no
    /// value; 1 copies the person.
    pub head_yaw_gain: f32,
    /// K2 of the paper's eq. 7: HeadPitch gets + |K2 x HeadYaw| (Pepper's head is an
    /// ellipsoid; turning it looks up unless pitched down a little). No value in the paper.
    pub head_pitch_yaw_gain: f32,
    /// Added to the head pitch (rad): Kinect's head joint sits a little in front of the
    /// neck on most people, which reads as a bowed head.
    pub head_pitch_offset: f32,
    pub head_yaw_proxy: HeadYawProxy,
    /// Imitate as a mirror: the robot's left arm follows the person's right (and the
    /// head turns the other way), as facing someone who mirrors you. Off: same side.
    pub mirror: bool,
    /// Range of the random finger opening (the paper's; 0 closed .. 1 open); clamped to
    /// the Hand joint's limits.
    pub hand_opening_min: f32,
    pub hand_opening_max: f32,
    /// Mean time (s) between finger-opening targets, so the hand motors get a new goal
    /// about once a second rather than every frame; each interval is drawn from
    /// 0.75..1.25 of it, so the two hands do not change together.
    pub hand_opening_interval_s: f32,
    /// Time (s) to ease (smoothstep) from one target to the next, at most the interval.
    pub hand_opening_ease_s: f32,
    /// Seed of the finger-opening draws.
    pub seed: u64,
    pub smoothing: SmoothingConfig,
}

impl Default for RetargetConfig {
    fn default() -> Self {
        Self {
            arm_method: ArmMethod::Geometric,
            head_yaw_gain: 1.0,
            head_pitch_yaw_gain: 0.15,
            head_pitch_offset: 0.0,
            head_yaw_proxy: HeadYawProxy::Zero,
            mirror: false,
            hand_opening_min: 0.2,
            hand_opening_max: 0.9,
            hand_opening_interval_s: 1.0,
            hand_opening_ease_s: 0.5,
            seed: 0,
            smoothing: SmoothingConfig::default(),
        }
    }
}
