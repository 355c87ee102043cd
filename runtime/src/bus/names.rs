//! Names on the bus: the graph's prefix (its iceoryx2 configuration) and service names.

use iceoryx2::prelude::*;
use iceoryx2::service::service_name::ServiceNameError;

use super::BusError;

/// Environment variable that isolates a graph's shared memory from others (tests set
/// it per test, so parallel tests never see each other's services).
pub const PREFIX_ENV: &str = "GESTICULATE_PREFIX";
const DEFAULT_PREFIX: &str = "gstc_";

/// The iceoryx2 configuration of this graph (the prefix from [`PREFIX_ENV`]).
pub fn iceoryx_config() -> Result<Config, BusError> {
    config_for(&std::env::var(PREFIX_ENV).unwrap_or_else(|_| DEFAULT_PREFIX.to_string()))
}

/// The iceoryx2 configuration of the graph of `prefix`.
pub fn config_for(prefix: &str) -> Result<Config, BusError> {
    let mut config = Config::default();
    config.global.prefix = FileName::new(prefix.as_bytes()).map_err(|source| BusError::Prefix {
        prefix: prefix.to_string(),
        source,
    })?;
    Ok(config)
}

/// `name` as iceoryx2's service name.
pub(crate) fn service_name(name: &str) -> Result<ServiceName, BusError> {
    ServiceName::new(name).map_err(|source| BusError::ServiceName {
        name: name.to_string(),
        why: match source {
            ServiceNameError::ExceedsMaximumLength => {
                format!("longer than {} bytes", ServiceName::max_len())
            }
            _ => "empty, or with a character iceoryx2 refuses".to_string(),
        },
        source,
    })
}

/// Checks a service name the way iceoryx2 will, so tools can reject it up front.
pub fn validate_service_name(name: &str) -> Result<(), BusError> {
    service_name(name).map(|_| ())
}
