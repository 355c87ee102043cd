//! Latency and throughput benchmarks: `gesticulate bench`.
//!
//! - [`harness`]: a hop between two processes (this binary re-executed as the peer) over
//!   iceoryx2 (the bus's, and [`raw_iox`]: iceoryx2's own API as the reference), a Unix
//!   socket, TCP or Zenoh ([`zenoh_link`]), woken by events or by busy-polling.
//! - [`report`]: percentiles, ratios to iceoryx2, the machine, table and JSON; the
//!   end-to-end figure of a launched graph ([`report::end_to_end`]).
//! - [`graph`]: the launched graph of `launch/bench.toml`, end to end and per hop.
//! - [`plot`]: latency against payload size as SVG.
//! - [`compute`]: the per-message work of the retargeter, hand classifier, generator, sink.
//! - [`stop`]: from a notified `gesticulate stop` to the sink's first hold command.
pub mod cli;
pub mod compute;
pub mod graph;
pub mod harness;
pub mod iox;
pub mod link;
pub mod os;
pub mod payload;
pub mod plan;
pub mod plot;
pub mod raw_iox;
pub mod report;
pub mod stop;
pub mod zenoh_link;

pub use report::{end_to_end, EndToEnd};
