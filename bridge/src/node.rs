//! The bridge node: one Zenoh session and the local bus. Exported topics are read in the
//! node loop and put on the link; each imported service has a thread of its own (with its
//! own bus node: iceoryx2's ports stay on the thread that made them) that takes samples
//! off the link, checks them against the handshake's peers and publishes them here.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::Context;
use tracing::{error, info, warn};
use zenoh::handlers::{FifoChannel, RingChannel};
use zenoh::qos::{CongestionControl, Priority};
use zenoh::query::ConsolidationMode;
use zenoh::sample::Locality;
use zenoh::{Session, Wait};

use gesticulate_runtime::bus::{
    Bus, FramePublisher, FrameSubscriber, Message, Publisher, StopListener, StopOrigin, StopSignal,
    Subscriber, Wakeable,
};
use gesticulate_runtime::bus::{Flow, Wake};
use gesticulate_runtime::clock::monotonic_ns;
use gesticulate_runtime::msg::{
    CameraHeader, PixelFormat, SpeechRequest, SpeechResponse, UnitsRequest, MAX_UNITS_PER_REQUEST,
};
use gesticulate_runtime::services::{self, Delivery, Topic};
use gesticulate_runtime::tools::{decode_jpeg, encode_jpeg};

use crate::peers::{self, Drop as Dropped, GraphId, Learnt, Peers};
use crate::plan::{hello_key, key, stop_key, Bridged, Crossing, Plan};
use crate::wire::{self, SampleHeader, Wire};

/// How often the node loop looks at its threads and the link.
const TICK: Duration = Duration::from_millis(100);
/// How long the handshake waits for answers.
const HELLO_TIMEOUT: Duration = Duration::from_millis(500);
/// Handshakes while no peer is known, and once one is (clock estimates kept fresh).
const HELLO_SEARCHING: Duration = Duration::from_millis(200);
const HELLO_KNOWN: Duration = Duration::from_secs(1);
/// Exchanges with a peer met for the first time, back to back (at most
/// `peers::KEPT_EXCHANGES` are kept).
const FIRST_EXCHANGES: usize = 4;
/// How often "no peer yet" and counts of dropped samples are said.
const REPORT_EVERY: Duration = Duration::from_secs(3);
/// Camera frames are published here sized for VGA; the loan grows for bigger ones.
const FRAME_BYTES: usize = 640 * 480 * 3;

/// What the threads of one bridge share.
#[derive(Clone)]
struct Shared {
    session: Session,
    peers: Arc<Mutex<Peers>>,
    stop: Arc<AtomicBool>,
    failure: Arc<Mutex<Option<anyhow::Error>>>,
    plan: Arc<Plan>,
    /// The Zenoh config's root CA file, named when a listener's certificate is refused.
    root_ca: Option<String>,
}

impl Shared {
    fn own(&self) -> GraphId {
        self.peers.lock().expect("peers lock").own()
    }

    fn stopping(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }

    /// Runs `body` on a thread of its own; its error stops the bridge.
    fn spawn(
        &self,
        name: String,
        body: impl FnOnce(Shared) -> anyhow::Result<()> + Send + 'static,
    ) -> anyhow::Result<JoinHandle<()>> {
        let shared = self.clone();
        std::thread::Builder::new()
            .name(name.clone())
            .spawn(move || {
                if let Err(e) = body(shared.clone()).with_context(|| name.clone()) {
                    shared
                        .failure
                        .lock()
                        .expect("failure lock")
                        .get_or_insert(e);
                    shared.stop.store(true, Ordering::Relaxed);
                }
            })
            .context("cannot start a bridge thread")
    }
}

/// This graph's id: the machine and the shared-memory prefix.
fn own_graph() -> GraphId {
    let machine = std::fs::read_to_string("/etc/machine-id")
        .ok()
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_default();
    let prefix = std::env::var(gesticulate_runtime::bus::PREFIX_ENV).unwrap_or_default();
    peers::graph_id(&machine, &prefix)
}

fn short(service: Bridged) -> &'static str {
    service.name().rsplit('/').next().unwrap_or("service")
}

/// Runs the bridge until SIGINT/SIGTERM or a failure.
pub fn run(plan: &Plan, config: zenoh::Config) -> anyhow::Result<()> {
    let own = own_graph();
    // Zenoh reports a refused certificate or login only at debug level: watched, so the
    // retry message below can name it.
    gesticulate_runtime::log::watch("zenoh", crate::diagnose::watch_zenoh);
    let root_ca = config
        .get_json("transport/link/tls/root_ca_certificate")
        .ok()
        .and_then(|v| {
            let v = v.trim();
            Some(v.strip_prefix('"')?.strip_suffix('"')?.to_string())
        });
    let session = zenoh::open(config)
        .wait()
        .map_err(|e| anyhow::anyhow!("cannot open the Zenoh session: {e}"))?;
    let listen: Vec<&str> = plan.listen.iter().map(|e| e.text.as_str()).collect();
    let connect: Vec<&str> = plan.connect.iter().map(|e| e.text.as_str()).collect();
    info!(
        "bridge of graph {own:016x} in namespace `{}`: exports [{}], imports [{}]; listens on [{}], connects to [{}]",
        plan.namespace,
        plan.exports.iter().map(|s| s.name()).collect::<Vec<_>>().join(", "),
        plan.imports.iter().map(|s| s.name()).collect::<Vec<_>>().join(", "),
        listen.join(", "),
        connect.join(", "),
    );
    let shared = Shared {
        session: session.clone(),
        peers: Arc::new(Mutex::new(Peers::new(own, wire::layout_fingerprint()))),
        stop: Arc::new(AtomicBool::new(false)),
        failure: Arc::new(Mutex::new(None)),
        plan: Arc::new(plan.clone()),
        root_ca,
    };
    let _answer = answer_hellos(&shared)?;
    let mut threads = vec![shared.spawn("bridge handshake".into(), handshake)?];
    for &service in &plan.imports {
        threads.push(
            shared.spawn(format!("import of {}", service.name()), move |s| {
                import(s, service)
            })?,
        );
    }
    if plan.carries_stop {
        threads.push(shared.spawn("import of gesticulate/stop".into(), import_stop)?);
    }
    for &service in plan
        .exports
        .iter()
        .filter(|s| s.crossing() == Crossing::Query)
    {
        threads.push(
            shared.spawn(format!("export of {}", service.name()), move |s| {
                export_requests(s, service)
            })?,
        );
    }
    let result = export_topics(&shared);
    shared.stop.store(true, Ordering::Relaxed);
    for t in threads {
        let _ = t.join();
    }
    let _ = session.close().wait();
    result?;
    let failure = shared.failure.lock().expect("failure lock").take();
    failure.map_or(Ok(()), Err)
}

/// Answers other bridges' handshakes with our layout and clock (or refuses theirs).
fn answer_hellos(shared: &Shared) -> anyhow::Result<zenoh::query::Queryable<()>> {
    let peers = shared.peers.clone();
    let own = shared.own();
    let key = hello_key(&shared.plan.namespace, Some(own));
    let reply_key = key.clone();
    shared
        .session
        .declare_queryable(&key)
        .callback(move |query| {
            let received = monotonic_ns();
            let hello = query
                .payload()
                .map(|p| wire::decode::<peers::Hello>("handshake", &p.to_bytes()));
            let peers = peers.lock().expect("peers lock");
            let _ = match hello {
                Some(Ok(hello)) if peers.compatible(&hello) => {
                    let answer = peers.answer(received, monotonic_ns());
                    query.reply(&reply_key, wire::encode(&answer)).wait()
                }
                Some(Ok(hello)) => query
                    .reply_err(format!(
                        "graph {own:016x} refuses graph {:016x}: message layout {:016x} is not its {:016x}",
                        hello.graph,
                        hello.layout,
                        wire::layout_fingerprint()
                    ))
                    .wait(),
                _ => query.reply_err("not a bridge handshake").wait(),
            };
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("cannot declare the handshake queryable {key}: {e}"))
}

/// Asks every bridge of the namespace for its layout and clock, again and again: quickly
/// while none answered (and whenever the set of Zenoh peers changes), then every second
/// to keep the clock offsets fresh. Says so while a `--connect` finds nobody.
fn handshake(shared: Shared) -> anyhow::Result<()> {
    let plan = shared.plan.clone();
    let key = hello_key(&plan.namespace, None);
    let mut last_peers = Vec::new();
    let mut next = Instant::now();
    let mut alone_since = Instant::now();
    let mut last_report: Option<Instant> = None;
    while !shared.stopping() {
        let mut zids: Vec<String> = shared
            .session
            .info()
            .peers_zid()
            .wait()
            .map(|z| z.to_string())
            .collect();
        zids.sort();
        if zids.is_empty() {
            if !plan.connect.is_empty()
                && alone_since.elapsed() > Duration::from_secs(1)
                && last_report.is_none_or(|t| t.elapsed() > REPORT_EVERY)
            {
                let targets: Vec<&str> = plan.connect.iter().map(|e| e.text.as_str()).collect();
                match crate::diagnose::take_latest().filter(|p| targets.contains(&p.endpoint())) {
                    Some(problem) => warn!(
                        "no bridge answers at {} yet: {}; retrying (every 0.5 s at most)",
                        problem.endpoint(),
                        problem.explain(shared.root_ca.as_deref())
                    ),
                    None => warn!(
                        "no bridge answers at {} yet; retrying (every 0.5 s at most)",
                        targets.join(", ")
                    ),
                }
                last_report = Some(Instant::now());
            }
        } else {
            alone_since = Instant::now();
        }
        if zids != last_peers {
            if zids.len() > last_peers.len() {
                info!("connected to {} Zenoh peer(s)", zids.len());
            } else {
                warn!("a Zenoh peer went away; {} left", zids.len());
            }
            last_peers = zids;
            next = Instant::now();
        }
        if Instant::now() >= next && !last_peers.is_empty() {
            // A peer met for the first time: a few more exchanges at once, so its clock
            // estimate (the quickest exchange's) does not rest on one slow round trip.
            if ask(&shared, &key)? {
                for _ in 1..FIRST_EXCHANGES {
                    ask(&shared, &key)?;
                }
            }
            let known = shared.peers.lock().expect("peers lock").accepted().count() > 0;
            next = Instant::now() + if known { HELLO_KNOWN } else { HELLO_SEARCHING };
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    Ok(())
}

/// Asks every peer's clock; whether a peer answered for the first time.
fn ask(shared: &Shared, key: &str) -> anyhow::Result<bool> {
    let mut met = false;
    let asked = monotonic_ns();
    let hello = shared.peers.lock().expect("peers lock").hello(asked);
    let replies = shared
        .session
        .get(key)
        .payload(wire::encode(&hello))
        .consolidation(ConsolidationMode::None)
        .allowed_destination(Locality::Remote)
        .timeout(HELLO_TIMEOUT)
        .wait()
        .map_err(|e| anyhow::anyhow!("handshake query: {e}"))?;
    while let Ok(reply) = replies.recv() {
        let now = monotonic_ns();
        match reply.result() {
            Ok(sample) => {
                let Ok(answer) =
                    wire::decode::<peers::HelloReply>("handshake", &sample.payload().to_bytes())
                else {
                    warn!("a handshake answer on {} is not one", sample.key_expr());
                    continue;
                };
                let learnt = shared
                    .peers
                    .lock()
                    .expect("peers lock")
                    .learn(asked, &answer, now);
                met |= matches!(learnt, Learnt::NewPeer(_));
                match learnt {
                    Learnt::NewPeer(o) => info!(
                        "handshake with graph {:016x}: clock offset {:+.3} ms, error at most {:.3} ms",
                        answer.graph,
                        o.offset_ns as f64 / 1e6,
                        o.error_ns as f64 / 1e6
                    ),
                    Learnt::NewlyRefused { layout } => error!(
                        "refusing graph {:016x}: its message layout {layout:016x} is not ours ({:016x}); run one version of gesticulate on both hosts",
                        answer.graph,
                        wire::layout_fingerprint()
                    ),
                    Learnt::Refreshed(_) | Learnt::Nothing => {}
                }
            }
            Err(e) => warn!(
                "handshake refused: {}",
                e.payload().try_to_string().unwrap_or_default()
            ),
        }
    }
    Ok(met)
}

/// A sample header for a message captured at `capture_ns`, sent now.
fn sample_header(own: GraphId, capture_ns: u64) -> SampleHeader {
    let now = monotonic_ns();
    SampleHeader {
        origin: own,
        sent_ns: now,
        age_ns: now.saturating_sub(capture_ns),
    }
}

/// One exported pub/sub service in the node loop.
trait Export {
    fn source(&self) -> &dyn Wakeable;
    /// Puts what arrived on the link.
    fn forward(&self, own: GraphId) -> anyhow::Result<()>;
}

struct TopicExport<T: Message> {
    subscriber: Subscriber<T>,
    publisher: zenoh::pubsub::Publisher<'static>,
    newest_only: bool,
}

impl<T: Message + Wire> Export for TopicExport<T> {
    fn source(&self) -> &dyn Wakeable {
        &self.subscriber
    }
    fn forward(&self, own: GraphId) -> anyhow::Result<()> {
        let send = |m: T| {
            let bytes = wire::encode_sample(&sample_header(own, m.header().capture_ns), &m, &[]);
            self.publisher
                .put(bytes)
                .wait()
                .map_err(|e| anyhow::anyhow!("put on {}: {e}", self.publisher.key_expr()))
        };
        if self.newest_only {
            if let Some(m) = self.subscriber.latest()? {
                send(m)?;
            }
        } else {
            while let Some(m) = self.subscriber.next()? {
                send(m)?;
            }
        }
        Ok(())
    }
}

/// Camera frames as raw pixels or JPEG, only while a remote reader exists.
struct CameraExport {
    subscriber: FrameSubscriber,
    publisher: zenoh::pubsub::Publisher<'static>,
    jpeg: Option<u8>,
}

/// The first byte after a frame's header on the link.
const RAW: u8 = 0;
const JPEG: u8 = 1;

impl Export for CameraExport {
    fn source(&self) -> &dyn Wakeable {
        &self.subscriber
    }
    fn forward(&self, own: GraphId) -> anyhow::Result<()> {
        let Some(frame) = self.subscriber.latest()? else {
            return Ok(());
        };
        let wanted = self
            .publisher
            .matching_status()
            .wait()
            .map(|s| s.matching())
            .unwrap_or(true);
        if !wanted {
            return Ok(());
        }
        let header = *frame.header();
        let mut tail = Vec::with_capacity(1 + frame.data().len());
        match self.jpeg {
            Some(q) => {
                tail.push(JPEG);
                tail.extend_from_slice(&encode_jpeg(&header, frame.data(), q)?);
            }
            None => {
                tail.push(RAW);
                tail.extend_from_slice(frame.data());
            }
        }
        let bytes = wire::encode_sample(
            &sample_header(own, header.header.capture_ns),
            &header,
            &tail,
        );
        self.publisher
            .put(bytes)
            .wait()
            .map_err(|e| anyhow::anyhow!("put on {}: {e}", self.publisher.key_expr()))
    }
}

fn zenoh_publisher(
    shared: &Shared,
    service: Bridged,
) -> anyhow::Result<zenoh::pubsub::Publisher<'static>> {
    let key = key(&shared.plan.namespace, service);
    let builder = shared.session.declare_publisher(key.clone());
    let builder = match service.crossing() {
        Crossing::Newest => builder
            .congestion_control(CongestionControl::Drop)
            .priority(Priority::InteractiveHigh)
            .express(true),
        Crossing::Frames => builder
            .congestion_control(CongestionControl::Drop)
            .priority(Priority::DataLow),
        Crossing::Reliable | Crossing::Query => builder
            .congestion_control(CongestionControl::Block)
            .priority(Priority::Data),
    };
    builder
        .wait()
        .map_err(|e| anyhow::anyhow!("cannot declare the Zenoh publisher {key}: {e}"))
}

fn topic_export<T: Message + Wire>(
    bus: &Bus,
    shared: &Shared,
    topic: &Topic<T>,
    service: Bridged,
) -> anyhow::Result<Box<dyn Export>> {
    let newest_only = service.crossing() == Crossing::Newest;
    let delivery = if newest_only {
        Delivery::Newest
    } else {
        Delivery::Lossless
    };
    Ok(Box::new(TopicExport {
        subscriber: bus.subscriber(topic, delivery)?,
        publisher: zenoh_publisher(shared, service)?,
        newest_only,
    }))
}

/// This graph's stop commands onto the link, ahead of everything else: the highest
/// priority, express, never dropped.
struct StopExport {
    listener: StopListener,
    publisher: zenoh::pubsub::Publisher<'static>,
}

impl StopExport {
    fn new(bus: &Bus, shared: &Shared) -> anyhow::Result<StopExport> {
        let key = stop_key(&shared.plan.namespace);
        let publisher = shared
            .session
            .declare_publisher(key.clone())
            .congestion_control(CongestionControl::Block)
            .priority(Priority::RealTime)
            .express(true)
            .wait()
            .map_err(|e| anyhow::anyhow!("cannot declare the Zenoh publisher {key}: {e}"))?;
        Ok(StopExport {
            listener: bus.stop_listener()?,
            publisher,
        })
    }

    /// Sends what was asked on this graph (a stop brought in by a bridge stays here).
    fn forward(&self, own: GraphId) -> anyhow::Result<()> {
        let Some(command) = self.listener.take_local() else {
            return Ok(());
        };
        let bytes = wire::encode_stop(&sample_header(own, monotonic_ns()), command);
        self.publisher
            .put(bytes)
            .wait()
            .map_err(|e| anyhow::anyhow!("put on {}: {e}", self.publisher.key_expr()))?;
        info!("{command:?} of this graph sent to the other graphs");
        Ok(())
    }
}

/// Stop commands of other graphs into this one: every sink here wakes on them.
fn import_stop(shared: Shared) -> anyhow::Result<()> {
    let bus = Bus::new("bridge-stop")?;
    let notifier = bus.stop_notifier()?;
    let key = stop_key(&shared.plan.namespace);
    let sub = shared
        .session
        .declare_subscriber(key.clone())
        .allowed_origin(Locality::Remote)
        .with(FifoChannel::new(64))
        .wait()
        .map_err(|e| anyhow::anyhow!("cannot subscribe to {key}: {e}"))?;
    let mut report = DropReport::new(services::STOP);
    while !shared.stopping() {
        let Ok(Some(sample)) = sub.recv_timeout(TICK) else {
            report.say();
            continue;
        };
        let (header, command) = match wire::decode_stop(&sample.payload().to_bytes()) {
            Ok(v) => v,
            Err(e) => {
                warn!("a sample of {} is not one: {e}", services::STOP);
                continue;
            }
        };
        let admitted = shared.peers.lock().expect("peers lock").admit_stop(
            &header,
            command,
            monotonic_ns(),
            shared.plan.stale_after.as_nanos() as u64,
        );
        match admitted {
            Ok(()) => {
                let listeners = notifier.send(StopSignal {
                    command,
                    origin: StopOrigin::Bridged,
                })?;
                info!(
                    "{command:?} from graph {:016x}: {listeners} listener(s) of this graph told",
                    header.origin
                );
            }
            Err(why) => report.count(why),
        }
        report.say();
    }
    Ok(())
}

/// The node loop: exported topics onto the link; every tick, a look at the threads.
fn export_topics(shared: &Shared) -> anyhow::Result<()> {
    let bus = Bus::new("bridge")?;
    let mut exports: Vec<Box<dyn Export>> = Vec::new();
    for &service in &shared.plan.exports {
        exports.push(match service {
            Bridged::Skeleton => topic_export(&bus, shared, &services::SKELETON, service)?,
            Bridged::Hands => topic_export(&bus, shared, &services::HANDS, service)?,
            Bridged::Pose => topic_export(&bus, shared, &services::POSE, service)?,
            Bridged::Robot => topic_export(&bus, shared, &services::ROBOT, service)?,
            Bridged::Camera => Box::new(CameraExport {
                subscriber: bus.frame_subscriber()?,
                publisher: zenoh_publisher(shared, service)?,
                jpeg: shared.plan.camera_jpeg,
            }),
            Bridged::Units | Bridged::Speech => continue,
        });
    }
    let stop = if shared.plan.carries_stop {
        Some(StopExport::new(&bus, shared)?)
    } else {
        None
    };
    let own = shared.own();
    let mut sources: Vec<&dyn Wakeable> = exports.iter().map(|e| e.source()).collect();
    if let Some(s) = &stop {
        sources.push(&s.listener);
    }
    bus.run(&sources, Some(TICK), |wake| {
        if shared.stopping() {
            return Ok(Flow::Stop);
        }
        if let Some(s) = &stop {
            s.forward(own)?;
        }
        if wake == Wake::Data {
            for export in &exports {
                export.forward(own)?;
            }
        }
        Ok(Flow::Continue)
    })?;
    Ok(())
}

/// Takes one imported service off the link into this graph.
fn import(shared: Shared, service: Bridged) -> anyhow::Result<()> {
    match service {
        Bridged::Skeleton => import_topic(&shared, &services::SKELETON, service),
        Bridged::Hands => import_topic(&shared, &services::HANDS, service),
        Bridged::Pose => import_topic(&shared, &services::POSE, service),
        Bridged::Robot => import_topic(&shared, &services::ROBOT, service),
        Bridged::Camera => import_camera(&shared),
        Bridged::Units => import_units(&shared),
        Bridged::Speech => import_speech(&shared),
    }
}

/// Counts of samples not published, said every few seconds while there are any.
struct DropReport {
    service: &'static str,
    stale: u64,
    longest_ns: u64,
    unknown: u64,
    refused: u64,
    echo: u64,
    last: Instant,
}

impl DropReport {
    fn new(service: &'static str) -> Self {
        Self {
            service,
            stale: 0,
            longest_ns: 0,
            unknown: 0,
            refused: 0,
            echo: 0,
            last: Instant::now(),
        }
    }

    fn count(&mut self, why: Dropped) {
        match why {
            Dropped::Stale { transit_ns } => {
                self.stale += 1;
                self.longest_ns = self.longest_ns.max(transit_ns);
            }
            Dropped::UnknownPeer => self.unknown += 1,
            Dropped::RefusedPeer => self.refused += 1,
            Dropped::Echo => self.echo += 1,
        }
    }

    fn say(&mut self) {
        if self.last.elapsed() < REPORT_EVERY {
            return;
        }
        self.last = Instant::now();
        if self.stale > 0 {
            warn!(
                "dropped {} stale sample(s) of {} (longest {:.1} ms on the way)",
                self.stale,
                self.service,
                self.longest_ns as f64 / 1e6
            );
        }
        if self.unknown + self.refused + self.echo > 0 {
            info!(
                "dropped samples of {}: {} before the handshake, {} from refused peers, {} of this graph",
                self.service, self.unknown, self.refused, self.echo
            );
        }
        *self = Self::new(self.service);
    }
}

/// Decodes a sample and re-bases its capture time, or says why it is dropped.
fn accept<T: Wire>(
    shared: &Shared,
    what: &'static str,
    bytes: &[u8],
    with_tail: bool,
    report: &mut DropReport,
) -> Option<(T, u64, Vec<u8>)> {
    let (header, message, tail) = match wire::decode_sample::<T>(what, bytes, with_tail) {
        Ok(v) => v,
        Err(e) => {
            warn!("a sample of {what} is not one: {e}");
            return None;
        }
    };
    let rebased = shared.peers.lock().expect("peers lock").rebase(
        &header,
        monotonic_ns(),
        shared.plan.stale_after.as_nanos() as u64,
    );
    match rebased {
        Ok(r) => Some((message, r.capture_ns, tail.to_vec())),
        Err(why) => {
            report.count(why);
            None
        }
    }
}

fn import_topic<T: Message + Wire>(
    shared: &Shared,
    topic: &Topic<T>,
    service: Bridged,
) -> anyhow::Result<()> {
    let bus = Bus::new(&format!("bridge-{}", short(service)))?;
    let mut publisher: Publisher<T> = bus.publisher(topic)?;
    let key = key(&shared.plan.namespace, service);
    let mut report = DropReport::new(service.name());
    let mut deliver = |bytes: &[u8]| -> anyhow::Result<()> {
        if let Some((mut m, capture_ns, _)) =
            accept::<T>(shared, service.name(), bytes, false, &mut report)
        {
            m.header_mut().capture_ns = capture_ns;
            publisher.publish(m)?;
        }
        report.say();
        Ok(())
    };
    let declare = shared.session.declare_subscriber(key.clone());
    let declared = |e: zenoh::Error| anyhow::anyhow!("cannot subscribe to {key}: {e}");
    if service.crossing() == Crossing::Newest {
        // The newest wins: a ring of one drops what the bus has not taken yet.
        let sub = declare.with(RingChannel::new(1)).wait().map_err(declared)?;
        while !shared.stopping() {
            if let Ok(Some(sample)) = sub.recv_timeout(TICK) {
                deliver(&sample.payload().to_bytes())?;
            }
        }
    } else {
        let sub = declare
            .with(FifoChannel::new(1024))
            .wait()
            .map_err(declared)?;
        while !shared.stopping() {
            if let Ok(Some(sample)) = sub.recv_timeout(TICK) {
                deliver(&sample.payload().to_bytes())?;
            }
        }
    }
    Ok(())
}

fn import_camera(shared: &Shared) -> anyhow::Result<()> {
    let service = Bridged::Camera;
    let bus = Bus::new("bridge-camera")?;
    let mut publisher: FramePublisher = bus.frame_publisher(FRAME_BYTES)?;
    let key = key(&shared.plan.namespace, service);
    let sub = shared
        .session
        .declare_subscriber(key.clone())
        .with(RingChannel::new(1))
        .wait()
        .map_err(|e| anyhow::anyhow!("cannot subscribe to {key}: {e}"))?;
    let mut report = DropReport::new(service.name());
    while !shared.stopping() {
        let Ok(Some(sample)) = sub.recv_timeout(TICK) else {
            continue;
        };
        let bytes = sample.payload().to_bytes();
        if let Some((mut header, capture_ns, tail)) =
            accept::<CameraHeader>(shared, service.name(), &bytes, true, &mut report)
        {
            let pixels = match tail.split_first() {
                Some((&JPEG, jpeg)) => {
                    let (decoded, bgr) = decode_jpeg(jpeg, Some(header.intrinsics))?;
                    header = CameraHeader {
                        header: header.header,
                        ..decoded
                    };
                    bgr
                }
                Some((&RAW, raw)) => raw.to_vec(),
                _ => {
                    warn!("a camera frame on {key} has no pixel form");
                    continue;
                }
            };
            header.header.capture_ns = capture_ns;
            if header.pixel_format != PixelFormat::Bgr8 as u32 {
                warn!("a camera frame on {key} is not BGR8");
                continue;
            }
            publisher.publish(header, |w| Ok(w.put(&pixels)?))?;
        }
        report.say();
    }
    Ok(())
}

/// The first answer of a query to the other hosts: its bytes, or the remote error, or
/// none in time.
fn query(shared: &Shared, service: Bridged, payload: Vec<u8>) -> Result<Vec<u8>, String> {
    let key = key(&shared.plan.namespace, service);
    let timeout = shared.plan.request_timeout;
    let replies = shared
        .session
        .get(key.clone())
        .payload(payload)
        .allowed_destination(Locality::Remote)
        .timeout(timeout)
        .wait()
        .map_err(|e| format!("query {key}: {e}"))?;
    match replies.recv() {
        Ok(reply) => match reply.result() {
            Ok(sample) => Ok(sample.payload().to_bytes().to_vec()),
            Err(e) => Err(format!(
                "{} on the other host: {}",
                service.name(),
                e.payload().try_to_string().unwrap_or_default()
            )),
        },
        Err(_) => Err(format!(
            "no server of {} answered over the bridge within {:.1} s (is a bridge exporting it, and its server running?)",
            service.name(),
            timeout.as_secs_f64()
        )),
    }
}

fn request_payload<T: Wire>(shared: &Shared, request: &T) -> Vec<u8> {
    wire::encode_sample(&sample_header(shared.own(), monotonic_ns()), request, &[])
}

/// Serves `gesticulate/units` in this graph with a generator on another host.
fn import_units(shared: &Shared) -> anyhow::Result<()> {
    let bus = Bus::new("bridge-units")?;
    let server = bus.units_server()?;
    bus.run(&[&server], Some(TICK), |wake| {
        if shared.stopping() {
            return Ok(Flow::Stop);
        }
        if wake == Wake::Data {
            let served = server.serve_pending(|request, out| {
                let bytes = query(shared, Bridged::Units, request_payload(shared, request))
                    .map_err(anyhow::Error::msg)?;
                let units = wire::decode_units(&bytes, MAX_UNITS_PER_REQUEST)?;
                anyhow::ensure!(
                    units.len() == out.len(),
                    "the other host sent {} units for a request of {}",
                    units.len(),
                    out.len()
                );
                out.copy_from_slice(&units);
                Ok(())
            });
            if let Err(e) = served {
                // The client's own timeout tells it; the bridge goes on.
                warn!("a units request was not answered: {e:#}");
            }
        }
        Ok(Flow::Continue)
    })?;
    Ok(())
}

/// Serves `gesticulate/speech` in this graph with a sink on another host: a request
/// that cannot cross is refused with why.
fn import_speech(shared: &Shared) -> anyhow::Result<()> {
    let bus = Bus::new("bridge-speech")?;
    let server = bus.speech_server()?;
    bus.run(&[&server], Some(TICK), |wake| {
        if shared.stopping() {
            return Ok(Flow::Stop);
        }
        if wake == Wake::Data {
            server.serve_pending(|request| {
                let answer = query(shared, Bridged::Speech, request_payload(shared, request))
                    .and_then(|bytes| {
                        wire::decode::<SpeechResponse>("speech response", &bytes)
                            .map_err(|e| e.to_string())
                    });
                answer.unwrap_or_else(|why| {
                    warn!("a speech request was refused: {why}");
                    SpeechResponse::refused(&why)
                })
            })?;
        }
        Ok(Flow::Continue)
    })?;
    Ok(())
}

/// A request from another graph, decoded; one from this very graph is refused (it would
/// be answered by the bridge that sent it).
fn remote_request<R: Wire>(what: &'static str, bytes: &[u8], own: GraphId) -> Result<R, String> {
    let (header, request, _) =
        wire::decode_sample::<R>(what, bytes, false).map_err(|e| e.to_string())?;
    if header.origin == own {
        return Err("a request from this very graph is not sent back".into());
    }
    Ok(request)
}

/// Answers the other hosts' units or speech requests with this graph's server.
fn export_requests(shared: Shared, service: Bridged) -> anyhow::Result<()> {
    let bus = Bus::new(&format!("bridge-{}", short(service)))?;
    let key = key(&shared.plan.namespace, service);
    let queryable = shared
        .session
        .declare_queryable(key.clone())
        .with(FifoChannel::new(64))
        .wait()
        .map_err(|e| anyhow::anyhow!("cannot declare the Zenoh queryable {key}: {e}"))?;
    // Leave the asker time to hear why before its own timeout.
    let timeout = shared.plan.request_timeout.mul_f64(0.8);
    let own = shared.own();
    let units = match service {
        Bridged::Units => Some(bus.units_client()?),
        _ => None,
    };
    let speech = match service {
        Bridged::Speech => Some(bus.speech_client()?),
        _ => None,
    };
    while !shared.stopping() {
        let Ok(Some(q)) = queryable.recv_timeout(TICK) else {
            continue;
        };
        let bytes = q
            .payload()
            .map(|p| p.to_bytes().to_vec())
            .unwrap_or_default();
        let answer: Result<Vec<u8>, String> = match (&units, &speech) {
            (Some(client), _) => remote_request::<UnitsRequest>("units request", &bytes, own)
                .and_then(|r| {
                    let mut out = Vec::new();
                    client
                        .request(r.count, r.seed, timeout, &mut out)
                        .map(|_| wire::encode_units(&out))
                        .map_err(|e| e.to_string())
                }),
            (_, Some(client)) => remote_request::<SpeechRequest>("speech request", &bytes, own)
                .and_then(|r| {
                    client
                        .request(&r, timeout)
                        .map(|a| wire::encode(&a))
                        .map_err(|e| e.to_string())
                }),
            _ => Err(format!(
                "{} is not a request/response service",
                service.name()
            )),
        };
        let sent = match answer {
            Ok(bytes) => q.reply(key.clone(), bytes).wait(),
            Err(why) => {
                warn!("a request for {} failed here: {why}", service.name());
                q.reply_err(why).wait()
            }
        };
        if let Err(e) = sent {
            warn!("cannot answer a request on {key}: {e}");
        }
    }
    Ok(())
}
