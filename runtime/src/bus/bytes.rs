//! Raw-bytes pub/sub services of any name: each message a byte slice with a [`Header`] as
//! user header. For tools and benchmarks that need iceoryx2's zero-copy path without a
//! message type of the design (the latency benchmark measures hops with it).

use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;

use super::error::{
    loan_err, publisher_err, pubsub_service_err, receive_err, send_err, subscriber_err, wait_err,
};
use super::node_loop::Wakeable;
use super::writer::write_loan;
use super::{names, Bus, BusError, ByteWriter, Ipc};
use crate::clock::monotonic_ns;
use crate::msg::Header;

/// Publishes byte messages on one service.
pub struct BytesPublisher {
    port: iceoryx2::port::publisher::Publisher<Ipc, [u8], Header>,
    notifier: Notifier<Ipc>,
    seq: u64,
    name: String,
}

/// Reads a [`BytesPublisher`]'s service.
pub struct BytesSubscriber {
    port: iceoryx2::port::subscriber::Subscriber<Ipc, [u8], Header>,
    listener: Listener<Ipc>,
    name: String,
}

/// A received byte message, read in place in shared memory.
pub struct BytesSample {
    sample: iceoryx2::sample::Sample<Ipc, [u8], Header>,
}

impl BytesSample {
    pub fn header(&self) -> &Header {
        self.sample.user_header()
    }
    pub fn data(&self) -> &[u8] {
        self.sample.payload()
    }
}

type BytesFactory =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, [u8], Header>;

impl Bus {
    fn bytes_service(&self, name: &str) -> Result<BytesFactory, BusError> {
        self.node
            .service_builder(&names::service_name(name)?)
            .publish_subscribe::<[u8]>()
            .user_header::<Header>()
            .enable_safe_overflow(true)
            .subscriber_max_buffer_size(2)
            .subscriber_max_borrowed_samples(1)
            .history_size(0)
            .max_subscribers(2)
            .max_publishers(1)
            .max_nodes(4)
            .open_or_create()
            .map_err(pubsub_service_err(name))
    }

    /// A publisher of byte messages of at most `max_bytes` on service `name`.
    pub fn bytes_publisher(
        &self,
        name: &str,
        max_bytes: usize,
    ) -> Result<BytesPublisher, BusError> {
        let port = self
            .bytes_service(name)?
            .publisher_builder()
            .initial_max_slice_len(max_bytes.max(1))
            .max_loaned_samples(1)
            .create()
            .map_err(publisher_err(name))?;
        Ok(BytesPublisher {
            port,
            notifier: self.notifier(name)?,
            seq: 0,
            name: name.to_string(),
        })
    }

    /// A subscriber of the byte messages of service `name`.
    pub fn bytes_subscriber(&self, name: &str) -> Result<BytesSubscriber, BusError> {
        let port = self
            .bytes_service(name)?
            .subscriber_builder()
            .create()
            .map_err(subscriber_err(name))?;
        Ok(BytesSubscriber {
            port,
            listener: self.listener(name)?,
            name: name.to_string(),
        })
    }
}

impl BytesPublisher {
    /// Loans `len` bytes, lets `fill` write them in shared memory through a [`ByteWriter`],
    /// sends them and, when `notify`, wakes the subscribers (busy-polling readers need no
    /// wake-up). A message `fill` left incomplete is refused ([`BusError::Incomplete`]),
    /// never sent. Returns how many subscribers received it.
    pub fn publish(
        &mut self,
        len: usize,
        capture_ns: u64,
        notify: bool,
        fill: impl FnOnce(&mut ByteWriter),
    ) -> Result<usize, BusError> {
        let loan = self
            .port
            .loan_slice_uninit(len)
            .map_err(loan_err(&self.name))?;
        let mut sample = write_loan(loan, &self.name, |writer| {
            fill(writer);
            Ok::<(), BusError>(())
        })?;
        let now = monotonic_ns();
        *sample.user_header_mut() = Header {
            seq: self.seq,
            capture_ns: if capture_ns == 0 { now } else { capture_ns },
            publish_ns: now,
        };
        let recipients = sample.send().map_err(send_err(&self.name))?;
        self.seq += 1;
        if notify {
            let _ = self.notifier.notify();
        }
        Ok(recipients)
    }
}

impl BytesSubscriber {
    /// The next message, if one is there.
    pub fn receive(&self) -> Result<Option<BytesSample>, BusError> {
        self.port
            .receive()
            .map(|s| s.map(|sample| BytesSample { sample }))
            .map_err(receive_err(&self.name))
    }

    /// Whether a message is waiting (without taking it).
    pub fn has_samples(&self) -> bool {
        self.port.has_samples().unwrap_or(false)
    }

    /// Blocks until woken by a publisher or `timeout` passes; returns the notifications
    /// taken (0 on timeout, and also on a spurious wake-up: iceoryx2's events are not a
    /// queue, so a wait may end early with nothing taken).
    pub fn wait(&self, timeout: Duration) -> Result<u64, BusError> {
        self.listener
            .timed_wait(|_| {}, super::node_loop::listener_timeout(timeout))
            .map_err(wait_err(&self.name))
    }
}

impl Wakeable for BytesSubscriber {
    fn listener(&self) -> &Listener<Ipc> {
        &self.listener
    }
}
