//! The inspection and recording tools: list, echo, stats, record, play — the habits of
//! `ros2 topic list/echo/hz` and `ros2 bag record/play`.
//!
//! A service is chosen by its full name (`gesticulate/pose`) or its last part (`pose`).
//! The pure parts (service lookup, rate and latency, replay pacing) take plain values;
//! the commands bind them to the bus.
//!
//! One job per file: [`by_name`], [`ports`], [`jpeg`], and one file per command.

mod by_name;
mod echo;
mod jpeg;
mod list;
mod play;
mod ports;
mod record;
mod stats;

use by_name::seconds;
pub use by_name::{Service, ToolError};
pub use echo::{echo, EchoArgs};
pub use jpeg::{decode_jpeg, encode_jpeg};
pub use list::{list, ListArgs};
pub use play::{play, replay, PlayArgs, Replayed};
use ports::print_line;
pub use ports::{AnyPublisher, AnySubscriber, CameraForm, Received};
pub use record::{record, recorded_services, RecordArgs};
pub use stats::{stats, Latency, StatsArgs, StatsReport, StreamStats};
