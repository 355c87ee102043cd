//! The typed bus: gesticulate's services over iceoryx2 shared memory.
//!
//! Every data service is paired with an event service of the same name: iceoryx2's
//! pub/sub wakes nobody by itself, so a publisher notifies after `send` and a subscriber's
//! listener sits in the node loop's WaitSet. Nothing here busy-waits.
//!
//! Delivery is a choice per service (see [`crate::services`]): control paths take the
//! newest sample (buffer 1, oldest dropped on overflow), the recorder asks for a second's
//! worth of buffer, speech and units are request/response and answer every request.
//!
//! One job per file: [`error`] (what failed), [`names`] (prefix and service names),
//! [`topics`] (typed pub/sub), [`frames`] (camera frames), [`writer`] (initialising writes
//! into loaned memory), [`request_response`] (units and speech), [`bytes`] (raw byte
//! services), [`stop`] (the emergency stop), [`node_loop`] (`Bus::run` and waiting), [`wakeup`] (a worker thread waking
//! its node's loop), [`admin`] (the graph's nodes, services and leftovers).
//!
//! ```no_run
//! use gesticulate_runtime::{bus::{Bus, Flow, Wake}, services, Pose};
//! # fn main() -> anyhow::Result<()> {
//! let bus = Bus::new("example")?;
//! let poses = bus.subscriber(&services::POSE, services::Delivery::Newest)?;
//! bus.run(&[&poses], None, |wake| {
//!     if let Wake::Data = wake {
//!         if let Some(pose) = poses.latest()? {
//!             println!("{:?}", pose.joints);
//!         }
//!     }
//!     Ok(Flow::Continue)
//! })?;
//! # Ok(()) }
//! ```

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;

use crate::services;

pub mod admin;
pub mod bytes;
pub mod error;
pub mod frames;
pub mod names;
pub mod node_loop;
pub mod request_response;
pub mod stop;
pub mod topics;
pub mod wakeup;
pub mod writer;

pub use admin::{
    cleanup_stale_resources, graph_files, list_nodes, list_services, remove_graph_leftovers,
    remove_prefix_leftovers, LeftoversGuard, NodeEntry,
};
pub use bytes::{BytesPublisher, BytesSample, BytesSubscriber};
pub use error::BusError;
use error::{event_service_err, listener_err, notifier_err};
pub use frames::{Frame, FramePublisher, FrameSubscriber};
pub use names::{config_for, iceoryx_config, validate_service_name, PREFIX_ENV};
pub use node_loop::{Flow, Stopped, Wake, Wakeable};
pub use request_response::{
    Client, RequestPayload, ResponsePayload, Server, SpeechClient, SpeechServer, UnitsClient,
    UnitsServer,
};
pub use stop::{StopCommand, StopListener, StopNotifier, StopOrigin, StopSignal};
pub use topics::{Message, Publisher, Subscriber};
pub use wakeup::{ThreadWaker, ThreadWakeup, WakeNotifier};
pub use writer::{ByteWriter, Overflow};

/// The iceoryx2 service flavour every process uses: inter-process, shared memory.
type Ipc = ipc::Service;

/// One process's connection to the bus: an iceoryx2 node.
pub struct Bus {
    node: Node<Ipc>,
    config: Config,
}

impl Bus {
    /// Creates this process's node. iceoryx2 cleans dead nodes' stale resources as the node
    /// is created (`cleanup_dead_nodes_on_creation`, on by default), so a crashed
    /// predecessor never blocks a restart; a second cleanup here would only widen the
    /// window in which two starting processes clean at once (iceoryx2 #1578, #1880).
    pub fn new(node_name: &str) -> Result<Self, BusError> {
        Self::with_config(node_name, iceoryx_config()?)
    }

    /// [`Bus::new`] on the graph of `prefix` instead of [`PREFIX_ENV`]'s: for threads of one
    /// process on graphs of their own (tests), where an environment variable is shared.
    pub fn on_graph(prefix: &str, node_name: &str) -> Result<Self, BusError> {
        Self::with_config(node_name, config_for(prefix)?)
    }

    fn with_config(node_name: &str, config: Config) -> Result<Self, BusError> {
        let name = NodeName::new(node_name).map_err(|source| BusError::NodeName {
            node: node_name.to_string(),
            source,
        })?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(&config)
            .create::<Ipc>()
            .map_err(|source| BusError::Node {
                node: node_name.to_string(),
                source,
            })?;
        Ok(Self { node, config })
    }

    /// The iceoryx2 configuration in use.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The event service paired with the data service `name`.
    fn event(
        &self,
        name: &str,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<Ipc>, BusError> {
        self.node
            .service_builder(&names::service_name(name)?)
            .event()
            .max_listeners(services::MAX_PORTS)
            .max_notifiers(services::MAX_PORTS)
            .max_nodes(services::MAX_NODES)
            .open_or_create()
            .map_err(event_service_err(name))
    }

    /// What wakes the readers of `name`.
    fn notifier(&self, name: &str) -> Result<Notifier<Ipc>, BusError> {
        self.event(name)?
            .notifier_builder()
            .create()
            .map_err(notifier_err(name))
    }

    /// What a reader of `name` sleeps on.
    fn listener(&self, name: &str) -> Result<Listener<Ipc>, BusError> {
        self.event(name)?
            .listener_builder()
            .create()
            .map_err(listener_err(name))
    }
}
