//! The qi messaging protocol (libqi, NAOqi's bus), client side, from scratch.
//!
//! Layers, each usable alone: [`message`] (the 28-byte header and framing),
//! [`signature`] (type signatures such as `(mmf)`), [`value`] (the binary codec that
//! libqi's `binarycodec.cpp` defines), [`auth`] (capability maps, login, [`auth::Secret`]),
//! [`tls`] (rustls client for `tcps://`), [`session`] (a connection with a reader thread,
//! the ServiceDirectory lookup, `metaObject` and method calls).
pub mod auth;
#[doc(hidden)]
pub mod hostile;
pub mod message;
pub mod session;
pub mod signature;
pub mod tls;
pub mod value;

pub use auth::Secret;
pub use message::{Message, MessageKind};
pub use session::{Endpoint, PendingCall, QiError, ServiceProxy, Session};
pub use signature::Signature;
pub use value::Value;

/// `text` cut to its first `max_chars` characters (with how long it was), for messages
/// that quote what a peer sent: a hostile peer's string can be megabytes long.
pub(crate) fn shortened(text: &str, max_chars: usize) -> String {
    match text.char_indices().nth(max_chars) {
        Some((cut, _)) => format!("{}... ({} bytes)", &text[..cut], text.len()),
        None => text.to_string(),
    }
}
