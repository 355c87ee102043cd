//! gesticulate across hosts: `gesticulate bridge` carries the graph's own services over
//! Zenoh, so a sensor on one machine drives a robot beside another.
//!
//! A bridge runs in each graph that shares services. What it exports it reads from the
//! local bus and puts on Zenoh under `<namespace>/<service>`; what it imports it takes
//! off Zenoh and publishes (or serves) locally, with the message types unchanged.
//!
//! The pure core: [`wire`] (the bytes on the link and the message-layout fingerprint),
//! [`peers`] (the handshake, clock offsets, re-based capture times, what is dropped and
//! why), [`plan`] (services, delivery, keys, endpoints and the security rule). The node:
//! [`cli`] (arguments, config, the Zenoh config) and `node` (the session and threads).

pub mod cli;
pub mod diagnose;
mod node;
pub mod peers;
pub mod plan;
pub mod wire;
