//! Camera frames, zero-copy: a publisher writes a frame straight into shared memory, a
//! reader reads it in place, always the newest.

use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;

use super::error::{
    loan_err, publisher_err, pubsub_service_err, receive_err, send_err, subscriber_err,
};
use super::node_loop::{wait_until, Wakeable};
use super::writer::write_loan;
use super::{names, Bus, BusError, ByteWriter, Ipc};
use crate::clock::monotonic_ns;
use crate::msg::{CameraHeader, Header};
use crate::services;

type FrameFactory =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, [u8], CameraHeader>;

impl Bus {
    fn frames(&self) -> Result<FrameFactory, BusError> {
        let name = services::CAMERA;
        self.node
            .service_builder(&names::service_name(name)?)
            .publish_subscribe::<[u8]>()
            .user_header::<CameraHeader>()
            .enable_safe_overflow(true)
            // Newest only: a slow reader skips frames, never queues them. One buffer slot
            // and one borrowed sample per subscriber keep a 1080p publisher's shared
            // memory to a few frames instead of iceoryx2's default dozens.
            .subscriber_max_buffer_size(1)
            .subscriber_max_borrowed_samples(1)
            .history_size(0)
            .max_subscribers(services::MAX_FRAME_SUBSCRIBERS)
            .max_publishers(services::MAX_PUBLISHERS)
            .max_nodes(services::MAX_NODES)
            .open_or_create()
            .map_err(pubsub_service_err(name))
    }

    /// A publisher of camera frames of at most `max_frame_bytes` bytes each.
    pub fn frame_publisher(&self, max_frame_bytes: usize) -> Result<FramePublisher, BusError> {
        let name = services::CAMERA;
        let port = self
            .frames()?
            .publisher_builder()
            .initial_max_slice_len(max_frame_bytes.max(1))
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .max_loaned_samples(1)
            .create()
            .map_err(publisher_err(name))?;
        Ok(FramePublisher {
            port,
            notifier: self.notifier(name)?,
            seq: 0,
        })
    }

    /// A subscriber of camera frames (always the newest).
    pub fn frame_subscriber(&self) -> Result<FrameSubscriber, BusError> {
        let name = services::CAMERA;
        let port = self
            .frames()?
            .subscriber_builder()
            .buffer_size(1)
            .create()
            .map_err(subscriber_err(name))?;
        Ok(FrameSubscriber {
            port,
            listener: self.listener(name)?,
        })
    }
}

/// Publishes camera frames zero-copy: the frame is written straight into shared memory.
pub struct FramePublisher {
    port: iceoryx2::port::publisher::Publisher<Ipc, [u8], CameraHeader>,
    notifier: Notifier<Ipc>,
    seq: u64,
}

impl FramePublisher {
    /// Loans `header.height * header.stride` bytes, lets `fill` write the frame into them
    /// through a [`ByteWriter`], and sends it. The loan is not zeroed first (that would
    /// cost a pass over the frame): `fill` writes every byte, front to back, and a frame
    /// it left incomplete is refused ([`BusError::Incomplete`]), never sent. A writer that
    /// needs the whole frame as `&mut [u8]` takes [`ByteWriter::zeroed_rest`] (a pass of
    /// zeroes first); a decoder that writes in place from outside Rust can take
    /// [`ByteWriter::rest_uninit`] and then promise, in `unsafe`, what it wrote
    /// ([`ByteWriter::advance`]). A `capture_ns` of 0 is stamped with now.
    pub fn publish(
        &mut self,
        mut header: CameraHeader,
        fill: impl FnOnce(&mut ByteWriter) -> anyhow::Result<()>,
    ) -> anyhow::Result<Header> {
        let name = services::CAMERA;
        let len = header.height as usize * header.stride as usize;
        let loan = self.port.loan_slice_uninit(len).map_err(loan_err(name))?;
        let mut sample = write_loan(loan, name, fill)?;
        let now = monotonic_ns();
        header.header.seq = self.seq;
        header.header.publish_ns = now;
        if header.header.capture_ns == 0 {
            header.header.capture_ns = now;
        }
        *sample.user_header_mut() = header;
        sample.send().map_err(send_err(name))?;
        self.seq += 1;
        let _ = self.notifier.notify();
        Ok(header.header)
    }
}

/// A received camera frame, read in place in shared memory.
pub struct Frame {
    sample: iceoryx2::sample::Sample<Ipc, [u8], CameraHeader>,
}

impl Frame {
    pub fn header(&self) -> &CameraHeader {
        self.sample.user_header()
    }
    /// The BGR8 bytes, `height * stride` of them.
    pub fn data(&self) -> &[u8] {
        self.sample.payload()
    }
}

/// Reads camera frames, always the newest.
pub struct FrameSubscriber {
    port: iceoryx2::port::subscriber::Subscriber<Ipc, [u8], CameraHeader>,
    listener: Listener<Ipc>,
}

impl FrameSubscriber {
    /// The newest frame, if one arrived since the last call. Drop the frame before the
    /// next call: a reader borrows one frame at a time.
    ///
    /// One receive is enough and the only safe choice: the reader's buffer holds one
    /// frame and a new one replaces it, so what is there is the newest. Draining in a
    /// loop would hold that frame while receiving one that landed meanwhile, which the
    /// service's single borrow refuses (`ExceedsMaxBorrows`).
    pub fn latest(&self) -> Result<Option<Frame>, BusError> {
        self.port
            .receive()
            .map(|sample| sample.map(|sample| Frame { sample }))
            .map_err(receive_err(services::CAMERA))
    }

    /// Waits up to `timeout` for a frame (tools and tests).
    pub fn latest_timeout(&self, timeout: Duration) -> Result<Option<Frame>, BusError> {
        wait_until(&self.listener, timeout, || self.latest())
    }
}

impl Wakeable for FrameSubscriber {
    fn listener(&self) -> &Listener<Ipc> {
        &self.listener
    }
}
