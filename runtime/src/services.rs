//! The design's services: names, message types and delivery.
//!
//! | service | kind | delivery |
//! |---|---|---|
//! | `gesticulate/skeleton` | pub/sub [`Skeleton`] | control nodes newest; recorder a second |
//! | `gesticulate/camera` | pub/sub BGR8 bytes + [`crate::msg::CameraHeader`] | newest only |
//! | `gesticulate/hands` | pub/sub [`Hands`] | newest |
//! | `gesticulate/pose` | pub/sub [`Pose`] | newest for the robot; recorder a second |
//! | `gesticulate/units` | request/response | every request answered |
//! | `gesticulate/speech` | request/response | never lost |
//! | `gesticulate/robot` | pub/sub [`RobotCommand`] | recorder a second |
//! | `gesticulate/stop` | event ([`crate::bus::StopCommand`]) | every sink wakes on it |

use std::marker::PhantomData;

use crate::msg::{Hands, Pose, RobotCommand, Skeleton};

/// Most subscribers (or clients, listeners) a service admits: the graph's readers, the
/// recorder and a few tools (`echo`, `stats`) at once.
pub const MAX_PORTS: usize = 16;
/// Most publishers (or servers): one live one, plus a restarted one while the dead one's
/// resources are still being cleaned.
pub const MAX_PUBLISHERS: usize = 4;
/// Most nodes attached to a service.
pub const MAX_NODES: usize = 32;
/// Samples a subscriber may hold at once.
pub const MAX_BORROWED: usize = 2;
/// Camera readers: each costs a frame of shared memory.
pub const MAX_FRAME_SUBSCRIBERS: usize = 6;

/// A pub/sub service carrying `T`.
#[derive(Debug)]
pub struct Topic<T> {
    /// The service name.
    pub name: &'static str,
    /// Largest subscriber buffer of the service: about a second of messages, what the
    /// recorder asks for so that it loses nothing while it writes.
    pub max_buffer: usize,
    _message: PhantomData<fn() -> T>,
}

impl<T> Topic<T> {
    const fn new(name: &'static str, max_buffer: usize) -> Self {
        Self {
            name,
            max_buffer,
            _message: PhantomData,
        }
    }
}

pub const SKELETON: Topic<Skeleton> = Topic::new("gesticulate/skeleton", 64);
pub const HANDS: Topic<Hands> = Topic::new("gesticulate/hands", 64);
pub const POSE: Topic<Pose> = Topic::new("gesticulate/pose", 64);
/// The robot topic also carries utterance events, which `demo` and `say --wait` must not
/// miss: its readers use [`Delivery::Lossless`].
pub const ROBOT: Topic<RobotCommand> = Topic::new("gesticulate/robot", 128);
pub const CAMERA: &str = "gesticulate/camera";
pub const UNITS: &str = "gesticulate/units";
pub const SPEECH: &str = "gesticulate/speech";
/// The emergency stop: an event service alone (no data behind it to wait for), outside
/// [`ALL`] because no launch-file port reads or writes it: every sink and bridge listens.
pub const STOP: &str = "gesticulate/stop";

/// Every service of the design.
pub const ALL: [&str; 7] = [
    SKELETON.name,
    CAMERA,
    HANDS.name,
    POSE.name,
    UNITS,
    SPEECH,
    ROBOT.name,
];

/// The event service that wakes a request/response client when its answer is there.
pub fn response_event(service: &str) -> String {
    format!("{service}/response")
}

/// How a reader wants a topic delivered.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Delivery {
    /// Control paths: only the newest sample matters; stale ones are dropped on purpose.
    Newest,
    /// Recorder and event readers: a buffer of the topic's `max_buffer` (about a second),
    /// so nothing is lost while the reader keeps up on average.
    Lossless,
}

impl Delivery {
    pub(crate) fn buffer(self, max_buffer: usize) -> usize {
        match self {
            Delivery::Newest => 1,
            Delivery::Lossless => max_buffer,
        }
    }
}
