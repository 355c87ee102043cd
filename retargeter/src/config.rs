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

/// One Euro filter settings (Casiez et al., CHI 2012).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SmoothingConfig {
    /// Off by default, so the paper's unfiltered behaviour is the default.
    pub enabled: bool,
    /// Cut-off (Hz) at rest: lower removes more jitter, adds lag when slow.
    pub min_cutoff_hz: f32,
    /// Speed coefficient: higher follows fast motion with less lag.
    pub beta: f32,
    /// Cut-off (Hz) of the derivative's own low-pass.
    pub derivative_cutoff_hz: f32,
    /// Frame rate assumed when frames carry no usable time.
    pub fallback_rate_hz: f32,
}

impl Default for SmoothingConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            min_cutoff_hz: 1.0,
            beta: 0.3,
            derivative_cutoff_hz: 1.0,
            fallback_rate_hz: 30.0,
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
    /// Range of the random finger opening drawn each frame (0 closed .. 1 open); clamped
    /// to the Hand joint's limits.
    pub hand_opening_min: f32,
    pub hand_opening_max: f32,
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
            seed: 0,
            smoothing: SmoothingConfig::default(),
        }
    }
}
