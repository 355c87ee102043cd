//! Typed publish/subscribe: the design's fixed-size messages, one topic each.

use std::fmt::Debug;
use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;

use super::error::{
    loan_err, publisher_err, pubsub_service_err, receive_err, send_err, subscriber_err,
};
use super::node_loop::{wait_until, Wakeable};
use super::{names, Bus, BusError, Ipc};
use crate::clock::monotonic_ns;
use crate::msg::{Hands, Header, Pose, RobotCommand, Skeleton};
use crate::services::{self, Delivery, Topic};

/// Messages that travel on pub/sub services: fixed-size, with a [`Header`].
pub trait Message: Debug + Copy + ZeroCopySend + 'static {
    fn header(&self) -> &Header;
    fn header_mut(&mut self) -> &mut Header;
}

macro_rules! message {
    ($($t:ty),*) => {$(
        impl Message for $t {
            fn header(&self) -> &Header { &self.header }
            fn header_mut(&mut self) -> &mut Header { &mut self.header }
        }
    )*};
}
message!(Skeleton, Hands, Pose, RobotCommand);

impl Bus {
    fn pubsub<T: Message>(
        &self,
        topic: &Topic<T>,
    ) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, T, ()>, BusError>
    {
        self.node
            .service_builder(&names::service_name(topic.name)?)
            .publish_subscribe::<T>()
            .enable_safe_overflow(true)
            .subscriber_max_buffer_size(topic.max_buffer)
            .subscriber_max_borrowed_samples(services::MAX_BORROWED)
            .history_size(0)
            .max_subscribers(services::MAX_PORTS)
            .max_publishers(services::MAX_PUBLISHERS)
            .max_nodes(services::MAX_NODES)
            .open_or_create()
            .map_err(pubsub_service_err(topic.name))
    }

    /// A publisher of `topic`.
    pub fn publisher<T: Message>(&self, topic: &Topic<T>) -> Result<Publisher<T>, BusError> {
        let port = self
            .pubsub(topic)?
            .publisher_builder()
            .max_loaned_samples(2)
            .create()
            .map_err(publisher_err(topic.name))?;
        Ok(Publisher {
            port,
            notifier: self.notifier(topic.name)?,
            seq: 0,
            name: topic.name,
        })
    }

    /// A subscriber of `topic` with the delivery this reader needs.
    pub fn subscriber<T: Message>(
        &self,
        topic: &Topic<T>,
        delivery: Delivery,
    ) -> Result<Subscriber<T>, BusError> {
        let port = self
            .pubsub(topic)?
            .subscriber_builder()
            .buffer_size(delivery.buffer(topic.max_buffer))
            .create()
            .map_err(subscriber_err(topic.name))?;
        Ok(Subscriber {
            port,
            listener: self.listener(topic.name)?,
            name: topic.name,
        })
    }
}

/// Publishes one topic; sets each message's sequence number and publish time.
pub struct Publisher<T: Message> {
    port: iceoryx2::port::publisher::Publisher<Ipc, T, ()>,
    notifier: Notifier<Ipc>,
    seq: u64,
    name: &'static str,
}

impl<T: Message> Publisher<T> {
    /// Loans a sample, writes `msg` into it, sends it and wakes the subscribers. A
    /// `capture_ns` of 0 is stamped with now (the message is its own capture).
    pub fn publish(&mut self, mut msg: T) -> Result<Header, BusError> {
        let now = monotonic_ns();
        let h = msg.header_mut();
        h.seq = self.seq;
        h.publish_ns = now;
        if h.capture_ns == 0 {
            h.capture_ns = now;
        }
        let header = *h;
        let sample = self.port.loan_uninit().map_err(loan_err(self.name))?;
        sample
            .write_payload(msg)
            .send()
            .map_err(send_err(self.name))?;
        self.seq += 1;
        let _ = self.notifier.notify();
        Ok(header)
    }
}

/// Reads one topic.
pub struct Subscriber<T: Message> {
    port: iceoryx2::port::subscriber::Subscriber<Ipc, T, ()>,
    listener: Listener<Ipc>,
    name: &'static str,
}

impl<T: Message> Subscriber<T> {
    /// The next message in order, if any.
    pub fn next(&self) -> Result<Option<T>, BusError> {
        self.port
            .receive()
            .map(|s| s.map(|s| *s.payload()))
            .map_err(receive_err(self.name))
    }

    /// The newest message, dropping older ones still buffered.
    pub fn latest(&self) -> Result<Option<T>, BusError> {
        let mut newest = None;
        while let Some(m) = self.next()? {
            newest = Some(m);
        }
        Ok(newest)
    }

    /// Waits up to `timeout` for the next message (for tools and tests; nodes use
    /// [`Bus::run`]).
    pub fn next_timeout(&self, timeout: Duration) -> Result<Option<T>, BusError> {
        wait_until(&self.listener, timeout, || self.next())
    }
}

impl<T: Message> Wakeable for Subscriber<T> {
    fn listener(&self) -> &Listener<Ipc> {
        &self.listener
    }
}
