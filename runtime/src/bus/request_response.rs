//! Request/response: every request answered. The units the generator serves to the sink
//! and the speech the sink serves to `say`; each side wakes the other through an event
//! service (iceoryx2's request/response wakes nobody by itself).

use std::fmt::Debug;
use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;

use super::error::{
    client_err, loan_err, receive_err, request_err, rr_service_err, send_err, server_err,
};
use super::node_loop::{wait_until, Wakeable};
use super::{names, Bus, BusError, Ipc};
use crate::msg::{SpeechRequest, SpeechResponse, Unit, UnitsRequest};
use crate::services;

impl Bus {
    fn units_service(&self) -> Result<RrFactory<UnitsRequest, [Unit]>, BusError> {
        let name = services::UNITS;
        answer_every_request(
            self.node
                .service_builder(&names::service_name(name)?)
                .request_response::<UnitsRequest, [Unit]>(),
        )
        .open_or_create()
        .map_err(rr_service_err(name))
    }

    fn speech_service(&self) -> Result<RrFactory<SpeechRequest, SpeechResponse>, BusError> {
        let name = services::SPEECH;
        answer_every_request(
            self.node
                .service_builder(&names::service_name(name)?)
                .request_response::<SpeechRequest, SpeechResponse>(),
        )
        .open_or_create()
        .map_err(rr_service_err(name))
    }

    /// A client of `name`: its port, the event that wakes the server, and the
    /// `<name>/response` event the server wakes it with.
    fn client<Req, Resp>(
        &self,
        name: &'static str,
        factory: &RrFactory<Req, Resp>,
    ) -> Result<Client<Req, Resp>, BusError>
    where
        Req: RequestPayload,
        Resp: ResponsePayload + ?Sized,
    {
        Ok(Client {
            name,
            port: factory
                .client_builder()
                .create()
                .map_err(client_err(name))?,
            request_notifier: self.notifier(name)?,
            response_listener: self.listener(&services::response_event(name))?,
        })
    }

    /// The server side of [`Bus::client`], around a port made by the caller.
    fn server<Req, Resp>(
        &self,
        name: &'static str,
        port: iceoryx2::port::server::Server<Ipc, Req, (), Resp, ()>,
    ) -> Result<Server<Req, Resp>, BusError>
    where
        Req: RequestPayload,
        Resp: ResponsePayload + ?Sized,
    {
        Ok(Server {
            name,
            port,
            request_listener: self.listener(name)?,
            response_notifier: self.notifier(&services::response_event(name))?,
        })
    }

    /// A client of the generator's `gesticulate/units`.
    pub fn units_client(&self) -> Result<UnitsClient, BusError> {
        self.client(services::UNITS, &self.units_service()?)
    }

    /// The generator's server of `gesticulate/units`.
    pub fn units_server(&self) -> Result<UnitsServer, BusError> {
        let name = services::UNITS;
        let port = self
            .units_service()?
            .server_builder()
            .initial_max_slice_len(crate::msg::MAX_UNITS_PER_REQUEST)
            .allocation_strategy(AllocationStrategy::Static)
            .create()
            .map_err(server_err(name))?;
        self.server(name, port)
    }

    /// A client of the sink's `gesticulate/speech` (what `say` uses).
    pub fn speech_client(&self) -> Result<SpeechClient, BusError> {
        self.client(services::SPEECH, &self.speech_service()?)
    }

    /// The sink's server of `gesticulate/speech`.
    pub fn speech_server(&self) -> Result<SpeechServer, BusError> {
        let name = services::SPEECH;
        let port = self
            .speech_service()?
            .server_builder()
            .create()
            .map_err(server_err(name))?;
        self.server(name, port)
    }
}

/// What a request/response service's requests are: small values copied into shared
/// memory.
pub trait RequestPayload: Debug + ZeroCopySend + Copy {}
impl<T: Debug + ZeroCopySend + Copy> RequestPayload for T {}

/// What its responses are: a value or a slice, written in shared memory.
pub trait ResponsePayload: Debug + IceoryxSend {}
impl<T: Debug + IceoryxSend + ?Sized> ResponsePayload for T {}

/// A request/response service's factory, as the bus opens it.
type RrFactory<Req, Resp> =
    iceoryx2::service::port_factory::request_response::PortFactory<Ipc, Req, (), Resp, ()>;

/// What every request/response service of the graph is opened with: every request is
/// answered, so nothing is dropped on overflow, and a few may be in flight per client.
fn answer_every_request<Req, Resp>(
    builder: iceoryx2::service::builder::request_response::Builder<Req, (), Resp, (), Ipc>,
) -> iceoryx2::service::builder::request_response::Builder<Req, (), Resp, (), Ipc>
where
    Req: RequestPayload,
    Resp: ResponsePayload + ?Sized,
{
    builder
        .enable_safe_overflow_for_requests(false)
        .enable_safe_overflow_for_responses(false)
        .max_active_requests_per_client(4)
        .max_response_buffer_size(4)
        .max_servers(services::MAX_PUBLISHERS)
        .max_clients(services::MAX_PORTS)
        .max_nodes(services::MAX_NODES)
}

/// A client of a request/response service: it wakes the server when it asks, and is
/// woken by the server's answer (iceoryx2's request/response wakes nobody by itself).
pub struct Client<Req, Resp>
where
    Req: RequestPayload,
    Resp: ResponsePayload + ?Sized,
{
    name: &'static str,
    port: iceoryx2::port::client::Client<Ipc, Req, (), Resp, ()>,
    request_notifier: Notifier<Ipc>,
    response_listener: Listener<Ipc>,
}

type Pending<Req, Resp> = iceoryx2::pending_response::PendingResponse<Ipc, Req, (), Resp, ()>;

impl<Req, Resp> Client<Req, Resp>
where
    Req: RequestPayload,
    Resp: ResponsePayload + ?Sized,
{
    /// Sends `request` and waits up to `timeout` for `take` to get the answer out of the
    /// pending response (iceoryx2 receives a slice and a value through different
    /// methods, so the caller receives). A client created just now may not be connected
    /// to the server yet: the send is retried until a server is there to take it, so a
    /// request is never lost to start-up order.
    fn call<T>(
        &self,
        request: Req,
        timeout: Duration,
        mut take: impl FnMut(&Pending<Req, Resp>) -> Result<Option<T>, BusError>,
    ) -> Result<T, BusError> {
        let name = self.name;
        let timed_out = || BusError::Timeout {
            service: name.to_string(),
            timeout,
        };
        let deadline = Instant::now() + timeout;
        let pending = loop {
            let pending = self.port.send_copy(request).map_err(request_err(name))?;
            if pending.number_of_server_connections() > 0 {
                break pending;
            }
            if Instant::now() >= deadline {
                return Err(timed_out());
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        let _ = self.request_notifier.notify();
        let left = deadline.saturating_duration_since(Instant::now());
        wait_until(&self.response_listener, left, || take(&pending))?.ok_or_else(timed_out)
    }
}

/// Asks the generator for units of movement.
pub type UnitsClient = Client<UnitsRequest, [Unit]>;

impl UnitsClient {
    /// Requests `count` units (at most [`crate::msg::MAX_UNITS_PER_REQUEST`]) for `seed`
    /// and appends them to `out`; waits up to `timeout` for the answer.
    pub fn request(
        &self,
        count: u32,
        seed: u64,
        timeout: Duration,
        out: &mut Vec<Unit>,
    ) -> Result<(), BusError> {
        let request = UnitsRequest {
            count,
            _pad: 0,
            seed,
        };
        self.call(request, timeout, |pending| {
            Ok(pending
                .receive()
                .map_err(receive_err(self.name))?
                .map(|response| out.extend_from_slice(response.payload())))
        })
    }
}

/// Sends speech requests to the sink.
pub type SpeechClient = Client<SpeechRequest, SpeechResponse>;

impl SpeechClient {
    /// Sends `request` and waits up to `timeout` for the sink's answer. Returns only once
    /// the sink has the request (accepted or refused): a speech request is never lost.
    pub fn request(
        &self,
        request: &SpeechRequest,
        timeout: Duration,
    ) -> Result<SpeechResponse, BusError> {
        self.call(*request, timeout, |pending| {
            Ok(pending
                .receive()
                .map_err(receive_err(self.name))?
                .map(|response| *response.payload()))
        })
    }
}

/// The server of a request/response service: woken by its clients' requests, it wakes
/// them when it has answered.
pub struct Server<Req, Resp>
where
    Req: RequestPayload,
    Resp: ResponsePayload + ?Sized,
{
    name: &'static str,
    port: iceoryx2::port::server::Server<Ipc, Req, (), Resp, ()>,
    request_listener: Listener<Ipc>,
    response_notifier: Notifier<Ipc>,
}

type Active<Req, Resp> = iceoryx2::active_request::ActiveRequest<Ipc, Req, (), Resp, ()>;

impl<Req, Resp> Server<Req, Resp>
where
    Req: RequestPayload,
    Resp: ResponsePayload + ?Sized,
{
    /// Answers every pending request with `answer`, then wakes the clients once.
    /// Returns how many were answered.
    fn answer_all<E: From<BusError>>(
        &self,
        mut answer: impl FnMut(Active<Req, Resp>) -> Result<(), E>,
    ) -> Result<usize, E> {
        let mut answered = 0;
        while let Some(active) = self.port.receive().map_err(receive_err(self.name))? {
            answer(active)?;
            answered += 1;
        }
        if answered > 0 {
            let _ = self.response_notifier.notify();
        }
        Ok(answered)
    }
}

impl<Req, Resp> Wakeable for Server<Req, Resp>
where
    Req: RequestPayload,
    Resp: ResponsePayload + ?Sized,
{
    fn listener(&self) -> &Listener<Ipc> {
        &self.request_listener
    }
}

/// Serves `gesticulate/units`.
pub type UnitsServer = Server<UnitsRequest, [Unit]>;

impl UnitsServer {
    /// Answers every pending request: `fill(request, out)` writes `request.count` units
    /// (clamped to 1 ..= MAX_UNITS_PER_REQUEST) straight into the response in shared
    /// memory. Returns how many requests were answered.
    pub fn serve_pending(
        &self,
        mut fill: impl FnMut(&UnitsRequest, &mut [Unit]) -> anyhow::Result<()>,
    ) -> anyhow::Result<usize> {
        let name = self.name;
        self.answer_all(|active| {
            let req = *active.payload();
            let count = (req.count as usize).clamp(1, crate::msg::MAX_UNITS_PER_REQUEST);
            let mut response = active
                .loan_slice_uninit(count)
                .map_err(loan_err(name))?
                .write_from_fn(|_| Unit::default());
            fill(&req, response.payload_mut())?;
            response.send().map_err(send_err(name))?;
            Ok(())
        })
    }
}

/// Serves `gesticulate/speech` (the sink).
pub type SpeechServer = Server<SpeechRequest, SpeechResponse>;

impl SpeechServer {
    /// Answers every pending request with `answer(request)`.
    pub fn serve_pending(
        &self,
        mut answer: impl FnMut(&SpeechRequest) -> SpeechResponse,
    ) -> Result<usize, BusError> {
        let name = self.name;
        self.answer_all(|active| {
            let response = answer(active.payload());
            active.send_copy(response).map_err(send_err(name))?;
            Ok(())
        })
    }
}
