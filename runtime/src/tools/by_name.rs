//! Services chosen by name (full or last part), and what the tools refuse.

use std::path::PathBuf;
use std::time::Duration;

use crate::bus::{self};
use crate::services::{self};

/// A service a tool can subscribe to or publish on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Service {
    Skeleton,
    Camera,
    Hands,
    Pose,
    Robot,
}

impl Service {
    /// Every pub/sub service, in the design's order.
    pub const ALL: [Service; 5] = [
        Service::Skeleton,
        Service::Camera,
        Service::Hands,
        Service::Pose,
        Service::Robot,
    ];

    /// What `record` takes when no service is named (camera frames only on request).
    pub const RECORDED_BY_DEFAULT: [Service; 4] = [
        Service::Skeleton,
        Service::Hands,
        Service::Pose,
        Service::Robot,
    ];

    pub const fn name(self) -> &'static str {
        match self {
            Service::Skeleton => services::SKELETON.name,
            Service::Camera => services::CAMERA,
            Service::Hands => services::HANDS.name,
            Service::Pose => services::POSE.name,
            Service::Robot => services::ROBOT.name,
        }
    }

    /// Looks a service up by its full name or its last part.
    pub fn resolve(name: &str) -> Result<Service, ToolError> {
        bus::validate_service_name(name).map_err(ToolError::BadName)?;
        let full = if name.contains('/') {
            name.to_string()
        } else {
            format!("gesticulate/{name}")
        };
        if let Some(s) = Self::ALL.into_iter().find(|s| s.name() == full) {
            return Ok(s);
        }
        let known = Self::ALL.map(Service::name).join(", ");
        if full == services::UNITS || full == services::SPEECH {
            return Err(ToolError::RequestResponse { name: full, known });
        }
        Err(ToolError::UnknownService {
            name: name.to_string(),
            known,
        })
    }
}

/// Bad input to a tool.
#[derive(Debug, thiserror::Error)]
pub enum ToolError {
    #[error("{0}")]
    BadName(bus::BusError),
    #[error("unknown service `{name}`; known: {known}")]
    UnknownService { name: String, known: String },
    #[error("`{name}` is request/response: only its client sees the answers; tools read the pub/sub services: {known}")]
    RequestResponse { name: String, known: String },
    #[error("`{0}` holds no messages")]
    EmptyRecording(PathBuf),
    #[error("--{flag} must be a positive number of seconds, not {value}")]
    BadSeconds { flag: &'static str, value: f64 },
}

pub(super) fn seconds(
    flag: &'static str,
    value: Option<f64>,
) -> Result<Option<Duration>, ToolError> {
    match value {
        None => Ok(None),
        Some(v) if v.is_finite() && v > 0.0 => Ok(Some(Duration::from_secs_f64(v))),
        Some(value) => Err(ToolError::BadSeconds { flag, value }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn services_resolve_by_full_or_short_name() {
        assert_eq!(Service::resolve("gesticulate/pose").unwrap(), Service::Pose);
        assert_eq!(Service::resolve("skeleton").unwrap(), Service::Skeleton);
        let e = Service::resolve("gesticulate/nope")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("unknown service `gesticulate/nope`") && e.contains("gesticulate/robot"),
            "{e}"
        );
        let e = Service::resolve("units").unwrap_err().to_string();
        assert!(e.contains("request/response"), "{e}");
        let e = Service::resolve(&"x".repeat(10_000))
            .unwrap_err()
            .to_string();
        assert!(e.contains("longer than"), "{e}");
    }
}
