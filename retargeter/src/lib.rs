//! Human skeleton to Pepper joints (the paper's section 3.1): kinematics and filters, no
//! image work and no files. The wrist yaws come ready-made on `gesticulate/hands` (the
//! glove classifier and the markerless source are in the publishers).
//!
//! - [`kinematics`]: pure functions, one per joint group (arms by the paper's equations
//!   or by the exact inverse of Pepper's chain; head), on nalgebra. The chain itself
//!   (the URDF's offsets, forward kinematics, the stick figure) is the runtime's
//!   [`gesticulate_runtime::pepper`], shared with the markerless source and the sink.
//! - [`Retargeter`]: frame-to-frame state (held values, seeded and eased finger opening,
//!   the motion filters of [`filter`]: soft limits, One Euro, a speed cap; limits), and
//!   [`HandSources`], the choice among the hands' sources.
//! - [`quality`]: how clean a retargeted motion is (speeds against the URDF's limits)
//!   and whether the gestures survived (against the unfiltered angles).
//! - [`mirror`]: imitation as a mirror (the person's right drives the robot's left).
//! - [`node`]: the `retarget` node on the bus (the role and its offline form are the
//!   binary's).

pub mod config;
pub mod filter;
pub mod kinematics;
pub mod mirror;
pub mod node;
pub mod quality;
mod retargeter;

pub use config::{ArmMethod, HeadYawProxy, RetargetConfig, SmoothingConfig};
pub use retargeter::{retarget_frames, HandSources, Retargeter};
