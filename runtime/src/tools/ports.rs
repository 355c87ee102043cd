//! What the tools subscribe and publish with: any pub/sub service, its messages as JSON.

use std::io::Write;

use super::{decode_jpeg, encode_jpeg, Service};
use crate::bus::{
    self, Bus, FramePublisher, FrameSubscriber, Message, Publisher, Subscriber, Wakeable,
};
use crate::clock::monotonic_ns;
use crate::json::{self, JsonMessage};
use crate::msg::{CameraHeader, Hands, Header, Pose, RobotCommand, Skeleton};
use crate::services::{self, Delivery};

/// How camera frames are turned into JSON.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CameraForm {
    /// The frame's header only (echo, stats).
    HeaderOnly,
    /// The frame as JPEG in `foxglove.CompressedImage` form, of this quality (1-100).
    Jpeg { quality: u8 },
}

/// One received message: its header, its JSON form, and when it arrived.
#[derive(Debug, Clone)]
pub struct Received {
    pub header: Header,
    pub json: String,
    pub receipt_ns: u64,
}

/// A subscriber of any pub/sub service, chosen at run time.
pub enum AnySubscriber {
    Skeleton(Subscriber<Skeleton>),
    Hands(Subscriber<Hands>),
    Pose(Subscriber<Pose>),
    Robot(Subscriber<RobotCommand>),
    Camera(FrameSubscriber, CameraForm),
}

fn next_json<T: Message + JsonMessage>(
    sub: &Subscriber<T>,
) -> Result<Option<Received>, bus::BusError> {
    Ok(sub.next()?.map(|m| Received {
        header: *m.header(),
        json: m.to_json(),
        receipt_ns: monotonic_ns(),
    }))
}

impl AnySubscriber {
    /// Subscribes to `service`; camera frames are always the newest, whatever `delivery`.
    pub fn open(
        bus: &Bus,
        service: Service,
        delivery: Delivery,
        camera: CameraForm,
    ) -> anyhow::Result<Self> {
        Ok(match service {
            Service::Skeleton => Self::Skeleton(bus.subscriber(&services::SKELETON, delivery)?),
            Service::Hands => Self::Hands(bus.subscriber(&services::HANDS, delivery)?),
            Service::Pose => Self::Pose(bus.subscriber(&services::POSE, delivery)?),
            Service::Robot => Self::Robot(bus.subscriber(&services::ROBOT, delivery)?),
            Service::Camera => Self::Camera(bus.frame_subscriber()?, camera),
        })
    }

    /// What the node loop waits on.
    pub fn source(&self) -> &dyn Wakeable {
        match self {
            Self::Skeleton(s) => s,
            Self::Hands(s) => s,
            Self::Pose(s) => s,
            Self::Robot(s) => s,
            Self::Camera(s, _) => s,
        }
    }

    /// The schema name and JSON Schema of the messages [`AnySubscriber::next`] gives.
    pub fn schema(&self) -> (&'static str, serde_json::Value) {
        match self {
            Self::Skeleton(_) => (Skeleton::SCHEMA_NAME, Skeleton::json_schema()),
            Self::Hands(_) => (Hands::SCHEMA_NAME, Hands::json_schema()),
            Self::Pose(_) => (Pose::SCHEMA_NAME, Pose::json_schema()),
            Self::Robot(_) => (RobotCommand::SCHEMA_NAME, RobotCommand::json_schema()),
            Self::Camera(_, CameraForm::HeaderOnly) => {
                (CameraHeader::SCHEMA_NAME, CameraHeader::json_schema())
            }
            Self::Camera(_, CameraForm::Jpeg { .. }) => (
                json::COMPRESSED_IMAGE_SCHEMA_NAME,
                json::compressed_image_schema(),
            ),
        }
    }

    /// The next message in order (camera: the newest frame), if any.
    pub fn next(&self) -> anyhow::Result<Option<Received>> {
        Ok(match self {
            Self::Skeleton(s) => next_json(s)?,
            Self::Hands(s) => next_json(s)?,
            Self::Pose(s) => next_json(s)?,
            Self::Robot(s) => next_json(s)?,
            Self::Camera(s, form) => match s.latest()? {
                None => None,
                Some(frame) => {
                    let receipt_ns = monotonic_ns();
                    let header = *frame.header();
                    let json = match form {
                        CameraForm::HeaderOnly => header.to_json(),
                        CameraForm::Jpeg { quality } => {
                            let jpeg = encode_jpeg(&header, frame.data(), *quality)?;
                            json::compressed_image_json(
                                header.header.capture_ns,
                                &jpeg,
                                &header.intrinsics,
                            )
                        }
                    };
                    Some(Received {
                        header: header.header,
                        json,
                        receipt_ns,
                    })
                }
            },
        })
    }
}

/// A publisher of any pub/sub service, fed with recorded JSON (camera frames as JPEG).
pub enum AnyPublisher {
    Skeleton(Publisher<Skeleton>),
    Hands(Publisher<Hands>),
    Pose(Publisher<Pose>),
    Robot(Publisher<RobotCommand>),
    Camera(FramePublisher),
}

fn publish_json<T: Message + JsonMessage>(
    p: &mut Publisher<T>,
    value: &serde_json::Value,
) -> anyhow::Result<()> {
    let mut m = T::from_json(value)?;
    // A fresh capture time: the publisher stamps 0 with now.
    m.header_mut().capture_ns = 0;
    p.publish(m)?;
    Ok(())
}

impl AnyPublisher {
    /// A publisher of `service`.
    pub fn open(bus: &Bus, service: Service) -> anyhow::Result<Self> {
        Ok(match service {
            Service::Skeleton => Self::Skeleton(bus.publisher(&services::SKELETON)?),
            Service::Hands => Self::Hands(bus.publisher(&services::HANDS)?),
            Service::Pose => Self::Pose(bus.publisher(&services::POSE)?),
            Service::Robot => Self::Robot(bus.publisher(&services::ROBOT)?),
            // Sized for VGA; the loan grows for bigger frames.
            Service::Camera => Self::Camera(bus.frame_publisher(640 * 480 * 3)?),
        })
    }

    /// Publishes a message from its JSON form with a fresh capture time.
    pub fn publish_json(&mut self, value: &serde_json::Value) -> anyhow::Result<()> {
        match self {
            Self::Skeleton(p) => publish_json(p, value),
            Self::Hands(p) => publish_json(p, value),
            Self::Pose(p) => publish_json(p, value),
            Self::Robot(p) => publish_json(p, value),
            Self::Camera(p) => {
                let image = json::parse_compressed_image(value).map_err(|e| anyhow::anyhow!(e))?;
                let (header, bgr) = decode_jpeg(&image.jpeg, image.intrinsics)?;
                p.publish(header, |frame| Ok(frame.put(&bgr)?))?;
                Ok(())
            }
        }
    }
}

/// Writes a line to stdout; false once stdout is closed (e.g. `| head`).
pub(super) fn print_line(line: &str) -> bool {
    let mut out = std::io::stdout().lock();
    writeln!(out, "{line}").and_then(|_| out.flush()).is_ok()
}
