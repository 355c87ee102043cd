//! The inspection and recording tools: list, echo, stats, record, play — the habits of
//! `ros2 topic list/echo/hz` and `ros2 bag record/play`.
//!
//! A service is chosen by its full name (`gesticulate/pose`) or its last part (`pose`).
//! The pure parts (service lookup, rate and latency, replay pacing) take plain values;
//! the commands bind them to the bus.

use std::io::Write;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use hdrhistogram::Histogram;

use crate::bus::{
    self, Bus, Flow, FramePublisher, FrameSubscriber, Message, Publisher, Stopped, Subscriber,
    Wake, Wakeable,
};
use crate::clock::{monotonic_ns, Clock, Pacer, SystemClock};
use crate::json::{self, JsonMessage};
use crate::mcap_io::{self, McapWriter, RecordedMessage};
use crate::msg::{CameraHeader, Hands, Header, Pose, RobotCommand, Skeleton};
use crate::services::{self, Delivery};

// ---- Services by name ---------------------------------------------------------------

/// A service a tool can subscribe to or publish on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Service {
    Skeleton,
    Camera,
    Hands,
    Pose,
    Robot,
}

impl Service {
    /// Every pub/sub service, in the design's order.
    pub const ALL: [Service; 5] = [
        Service::Skeleton,
        Service::Camera,
        Service::Hands,
        Service::Pose,
        Service::Robot,
    ];

    /// What `record` takes when no service is named (camera frames only on request).
    pub const RECORDED_BY_DEFAULT: [Service; 4] = [
        Service::Skeleton,
        Service::Hands,
        Service::Pose,
        Service::Robot,
    ];

    pub const fn name(self) -> &'static str {
        match self {
            Service::Skeleton => services::SKELETON.name,
            Service::Camera => services::CAMERA,
            Service::Hands => services::HANDS.name,
            Service::Pose => services::POSE.name,
            Service::Robot => services::ROBOT.name,
        }
    }

    /// Looks a service up by its full name or its last part.
    pub fn resolve(name: &str) -> Result<Service, ToolError> {
        bus::validate_service_name(name).map_err(ToolError::BadName)?;
        let full = if name.contains('/') {
            name.to_string()
        } else {
            format!("gesticulate/{name}")
        };
        if let Some(s) = Self::ALL.into_iter().find(|s| s.name() == full) {
            return Ok(s);
        }
        let known = Self::ALL.map(Service::name).join(", ");
        if full == services::UNITS || full == services::SPEECH {
            return Err(ToolError::RequestResponse { name: full, known });
        }
        Err(ToolError::UnknownService {
            name: name.to_string(),
            known,
        })
    }
}

/// Bad input to a tool.
#[derive(Debug, thiserror::Error)]
pub enum ToolError {
    #[error("{0}")]
    BadName(bus::BusError),
    #[error("unknown service `{name}`; known: {known}")]
    UnknownService { name: String, known: String },
    #[error("`{name}` is request/response: only its client sees the answers; tools read the pub/sub services: {known}")]
    RequestResponse { name: String, known: String },
    #[error("`{0}` holds no messages")]
    EmptyRecording(PathBuf),
    #[error("--{flag} must be a positive number of seconds, not {value}")]
    BadSeconds { flag: &'static str, value: f64 },
}

fn seconds(flag: &'static str, value: Option<f64>) -> Result<Option<Duration>, ToolError> {
    match value {
        None => Ok(None),
        Some(v) if v.is_finite() && v > 0.0 => Ok(Some(Duration::from_secs_f64(v))),
        Some(value) => Err(ToolError::BadSeconds { flag, value }),
    }
}

/// How camera frames are turned into JSON.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CameraForm {
    /// The frame's header only (echo, stats).
    HeaderOnly,
    /// The frame as JPEG in `foxglove.CompressedImage` form, of this quality (1-100).
    Jpeg { quality: u8 },
}

/// One received message: its header, its JSON form, and when it arrived.
#[derive(Debug, Clone)]
pub struct Received {
    pub header: Header,
    pub json: String,
    pub receipt_ns: u64,
}

/// A subscriber of any pub/sub service, chosen at run time.
pub enum AnySubscriber {
    Skeleton(Subscriber<Skeleton>),
    Hands(Subscriber<Hands>),
    Pose(Subscriber<Pose>),
    Robot(Subscriber<RobotCommand>),
    Camera(FrameSubscriber, CameraForm),
}

fn next_json<T: Message + JsonMessage>(
    sub: &Subscriber<T>,
) -> Result<Option<Received>, bus::BusError> {
    Ok(sub.next()?.map(|m| Received {
        header: *m.header(),
        json: m.to_json(),
        receipt_ns: monotonic_ns(),
    }))
}

impl AnySubscriber {
    /// Subscribes to `service`; camera frames are always the newest, whatever `delivery`.
    pub fn open(
        bus: &Bus,
        service: Service,
        delivery: Delivery,
        camera: CameraForm,
    ) -> anyhow::Result<Self> {
        Ok(match service {
            Service::Skeleton => Self::Skeleton(bus.subscriber(&services::SKELETON, delivery)?),
            Service::Hands => Self::Hands(bus.subscriber(&services::HANDS, delivery)?),
            Service::Pose => Self::Pose(bus.subscriber(&services::POSE, delivery)?),
            Service::Robot => Self::Robot(bus.subscriber(&services::ROBOT, delivery)?),
            Service::Camera => Self::Camera(bus.frame_subscriber()?, camera),
        })
    }

    /// What the node loop waits on.
    pub fn source(&self) -> &dyn Wakeable {
        match self {
            Self::Skeleton(s) => s,
            Self::Hands(s) => s,
            Self::Pose(s) => s,
            Self::Robot(s) => s,
            Self::Camera(s, _) => s,
        }
    }

    /// The schema name and JSON Schema of the messages [`AnySubscriber::next`] gives.
    pub fn schema(&self) -> (&'static str, serde_json::Value) {
        match self {
            Self::Skeleton(_) => (Skeleton::SCHEMA_NAME, Skeleton::json_schema()),
            Self::Hands(_) => (Hands::SCHEMA_NAME, Hands::json_schema()),
            Self::Pose(_) => (Pose::SCHEMA_NAME, Pose::json_schema()),
            Self::Robot(_) => (RobotCommand::SCHEMA_NAME, RobotCommand::json_schema()),
            Self::Camera(_, CameraForm::HeaderOnly) => {
                (CameraHeader::SCHEMA_NAME, CameraHeader::json_schema())
            }
            Self::Camera(_, CameraForm::Jpeg { .. }) => (
                json::COMPRESSED_IMAGE_SCHEMA_NAME,
                json::compressed_image_schema(),
            ),
        }
    }

    /// The next message in order (camera: the newest frame), if any.
    pub fn next(&self) -> anyhow::Result<Option<Received>> {
        Ok(match self {
            Self::Skeleton(s) => next_json(s)?,
            Self::Hands(s) => next_json(s)?,
            Self::Pose(s) => next_json(s)?,
            Self::Robot(s) => next_json(s)?,
            Self::Camera(s, form) => match s.latest()? {
                None => None,
                Some(frame) => {
                    let receipt_ns = monotonic_ns();
                    let header = *frame.header();
                    let json = match form {
                        CameraForm::HeaderOnly => header.to_json(),
                        CameraForm::Jpeg { quality } => {
                            let jpeg = encode_jpeg(&header, frame.data(), *quality)?;
                            json::compressed_image_json(
                                header.header.capture_ns,
                                &jpeg,
                                &header.intrinsics,
                            )
                        }
                    };
                    Some(Received {
                        header: header.header,
                        json,
                        receipt_ns,
                    })
                }
            },
        })
    }
}

/// Encodes a BGR8 frame (rows `stride` bytes apart) as JPEG.
pub fn encode_jpeg(header: &CameraHeader, data: &[u8], quality: u8) -> anyhow::Result<Vec<u8>> {
    let (width, height, stride) = (
        header.width as usize,
        header.height as usize,
        header.stride as usize,
    );
    let row = width * 3;
    anyhow::ensure!(
        header.pixel_format == crate::msg::PixelFormat::Bgr8 as u32,
        "camera frame has pixel format {}, only BGR8 is encoded",
        header.pixel_format
    );
    anyhow::ensure!(
        stride >= row && data.len() >= stride * height.saturating_sub(1) + row,
        "camera frame of {width}x{height} (stride {stride}) has only {} bytes",
        data.len()
    );
    let (w, h) = (
        u16::try_from(width).context("frame too wide for JPEG")?,
        u16::try_from(height).context("frame too tall for JPEG")?,
    );
    let packed: Vec<u8>;
    let pixels = if stride == row {
        &data[..row * height]
    } else {
        packed = (0..height)
            .flat_map(|y| &data[y * stride..y * stride + row])
            .copied()
            .collect();
        &packed
    };
    let mut out = Vec::new();
    jpeg_encoder::Encoder::new(&mut out, quality.clamp(1, 100))
        .encode(pixels, w, h, jpeg_encoder::ColorType::Bgr)
        .context("cannot encode the camera frame as JPEG")?;
    Ok(out)
}

/// Decodes a JPEG into a BGR8 frame's header (no capture time: the publisher stamps
/// it) and its pixels, rows packed.
pub fn decode_jpeg(
    jpeg: &[u8],
    intrinsics: Option<crate::msg::Intrinsics>,
) -> anyhow::Result<(CameraHeader, Vec<u8>)> {
    let mut decoder = jpeg_decoder::Decoder::new(jpeg);
    let pixels = decoder.decode().context("cannot decode the JPEG frame")?;
    let info = decoder.info().context("the JPEG frame has no header")?;
    let bgr: Vec<u8> = match info.pixel_format {
        jpeg_decoder::PixelFormat::RGB24 => pixels
            .chunks_exact(3)
            .flat_map(|p| [p[2], p[1], p[0]])
            .collect(),
        jpeg_decoder::PixelFormat::L8 => pixels.iter().flat_map(|&v| [v, v, v]).collect(),
        other => anyhow::bail!("JPEG pixel format {other:?} is not played back"),
    };
    let (width, height) = (u32::from(info.width), u32::from(info.height));
    let header = CameraHeader {
        header: Header::default(),
        width,
        height,
        stride: width * 3,
        pixel_format: crate::msg::PixelFormat::Bgr8 as u32,
        intrinsics: intrinsics.unwrap_or_default(),
    };
    Ok((header, bgr))
}

/// A publisher of any pub/sub service, fed with recorded JSON (camera frames as JPEG).
pub enum AnyPublisher {
    Skeleton(Publisher<Skeleton>),
    Hands(Publisher<Hands>),
    Pose(Publisher<Pose>),
    Robot(Publisher<RobotCommand>),
    Camera(FramePublisher),
}

fn publish_json<T: Message + JsonMessage>(
    p: &mut Publisher<T>,
    value: &serde_json::Value,
) -> anyhow::Result<()> {
    let mut m = T::from_json(value)?;
    // A fresh capture time: the publisher stamps 0 with now.
    m.header_mut().capture_ns = 0;
    p.publish(m)?;
    Ok(())
}

impl AnyPublisher {
    /// A publisher of `service`.
    pub fn open(bus: &Bus, service: Service) -> anyhow::Result<Self> {
        Ok(match service {
            Service::Skeleton => Self::Skeleton(bus.publisher(&services::SKELETON)?),
            Service::Hands => Self::Hands(bus.publisher(&services::HANDS)?),
            Service::Pose => Self::Pose(bus.publisher(&services::POSE)?),
            Service::Robot => Self::Robot(bus.publisher(&services::ROBOT)?),
            // Sized for VGA; the loan grows for bigger frames.
            Service::Camera => Self::Camera(bus.frame_publisher(640 * 480 * 3)?),
        })
    }

    /// Publishes a message from its JSON form with a fresh capture time.
    pub fn publish_json(&mut self, value: &serde_json::Value) -> anyhow::Result<()> {
        match self {
            Self::Skeleton(p) => publish_json(p, value),
            Self::Hands(p) => publish_json(p, value),
            Self::Pose(p) => publish_json(p, value),
            Self::Robot(p) => publish_json(p, value),
            Self::Camera(p) => {
                let image = json::parse_compressed_image(value).map_err(|e| anyhow::anyhow!(e))?;
                let (header, bgr) = decode_jpeg(&image.jpeg, image.intrinsics)?;
                p.publish(header, |frame| Ok(frame.put(&bgr)?))?;
                Ok(())
            }
        }
    }
}

/// Writes a line to stdout; false once stdout is closed (e.g. `| head`).
fn print_line(line: &str) -> bool {
    let mut out = std::io::stdout().lock();
    writeln!(out, "{line}").and_then(|_| out.flush()).is_ok()
}

// ---- list ---------------------------------------------------------------------------

/// Arguments of `gesticulate list`.
#[derive(Debug, Clone, clap::Args)]
pub struct ListArgs {}

/// Runs `gesticulate list`: the services of this graph, and its nodes alive or dead.
pub fn list(args: ListArgs) -> anyhow::Result<()> {
    let ListArgs {} = args;
    let mut lines = vec!["services:".to_string()];
    lines.extend(bus::list_services()?.into_iter().map(|s| format!("  {s}")));
    lines.push("nodes:".to_string());
    let mut nodes = bus::list_nodes()?;
    nodes.sort_by(|a, b| (&a.name, a.pid).cmp(&(&b.name, b.pid)));
    lines.extend(nodes.into_iter().map(|n| {
        format!(
            "  {:<16} pid {:<8} {}",
            if n.name.is_empty() { "?" } else { &n.name },
            n.pid,
            if n.alive { "alive" } else { "dead" }
        )
    }));
    for line in lines {
        if !print_line(&line) {
            break;
        }
    }
    Ok(())
}

// ---- echo ---------------------------------------------------------------------------

/// Arguments of `gesticulate echo`.
#[derive(Debug, Clone, clap::Args)]
pub struct EchoArgs {
    /// Service to print (e.g. `gesticulate/pose` or `pose`).
    pub service: String,
    /// Stop after this many messages.
    #[arg(long)]
    pub count: Option<u64>,
}

/// Runs `gesticulate echo`: every message of a service as one JSON line (camera frames:
/// their header).
pub fn echo(args: EchoArgs) -> anyhow::Result<()> {
    let service = Service::resolve(&args.service)?;
    if args.count == Some(0) {
        return Ok(());
    }
    let bus = Bus::new("echo")?;
    let sub = AnySubscriber::open(&bus, service, Delivery::Lossless, CameraForm::HeaderOnly)?;
    let mut printed = 0u64;
    bus.run(&[sub.source()], None, |_| {
        while let Some(m) = sub.next()? {
            printed += 1;
            if !print_line(&m.json) || Some(printed) == args.count {
                return Ok(Flow::Stop);
            }
        }
        Ok(Flow::Continue)
    })?;
    Ok(())
}

// ---- stats --------------------------------------------------------------------------

/// Rate and latencies of a stream of messages: a pure accumulator.
#[derive(Debug, Clone)]
pub struct StreamStats {
    start_ns: u64,
    count: u64,
    /// receipt - capture (ns): the end-to-end age of the data.
    from_capture: Histogram<u64>,
    /// receipt - publish (ns): the bus's own delay.
    from_publish: Histogram<u64>,
}

/// Percentiles of one latency (ns).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Latency {
    pub p50: u64,
    pub p99: u64,
    pub max: u64,
}

/// What [`StreamStats::report`] tells.
#[derive(Debug, Clone, PartialEq)]
pub struct StatsReport {
    pub count: u64,
    pub seconds: f64,
    pub rate_hz: f64,
    pub from_capture: Option<Latency>,
    pub from_publish: Option<Latency>,
}

impl StreamStats {
    /// Latencies up to an hour are told apart to 3 significant digits.
    pub fn new(start_ns: u64) -> Self {
        let histogram =
            || Histogram::new_with_bounds(1, 3_600_000_000_000, 3).expect("valid bounds");
        Self {
            start_ns,
            count: 0,
            from_capture: histogram(),
            from_publish: histogram(),
        }
    }

    pub fn record(&mut self, header: &Header, receipt_ns: u64) {
        self.count += 1;
        self.from_capture
            .saturating_record(receipt_ns.saturating_sub(header.capture_ns).max(1));
        self.from_publish
            .saturating_record(receipt_ns.saturating_sub(header.publish_ns).max(1));
    }

    pub fn report(&self, now_ns: u64) -> StatsReport {
        let seconds = now_ns.saturating_sub(self.start_ns) as f64 / 1e9;
        let latency = |h: &Histogram<u64>| {
            (!h.is_empty()).then(|| Latency {
                p50: h.value_at_quantile(0.5),
                p99: h.value_at_quantile(0.99),
                max: h.max(),
            })
        };
        StatsReport {
            count: self.count,
            seconds,
            rate_hz: if seconds > 0.0 {
                self.count as f64 / seconds
            } else {
                0.0
            },
            from_capture: latency(&self.from_capture),
            from_publish: latency(&self.from_publish),
        }
    }
}

impl std::fmt::Display for Latency {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let ms = |ns: u64| ns as f64 / 1e6;
        write!(
            f,
            "p50 {:.3} ms  p99 {:.3} ms  max {:.3} ms",
            ms(self.p50),
            ms(self.p99),
            ms(self.max)
        )
    }
}

impl std::fmt::Display for StatsReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{:.2} Hz ({} messages in {:.2} s)",
            self.rate_hz, self.count, self.seconds
        )?;
        if let (Some(c), Some(p)) = (self.from_capture, self.from_publish) {
            write!(f, " | capture→receipt {c} | publish→receipt {p}")?;
        }
        Ok(())
    }
}

/// Arguments of `gesticulate stats`.
#[derive(Debug, Clone, clap::Args)]
pub struct StatsArgs {
    /// Service to measure (e.g. `gesticulate/skeleton` or `skeleton`).
    pub service: String,
    /// Stop after this many seconds (default: until Ctrl-C).
    #[arg(long)]
    pub duration: Option<f64>,
}

/// Runs `gesticulate stats`: a line a second of the last second's rate and latencies,
/// and one of the whole run at the end.
pub fn stats(args: StatsArgs) -> anyhow::Result<()> {
    let service = Service::resolve(&args.service)?;
    let duration = seconds("duration", args.duration)?;
    let bus = Bus::new("stats")?;
    let sub = AnySubscriber::open(&bus, service, Delivery::Lossless, CameraForm::HeaderOnly)?;
    let start = monotonic_ns();
    let mut total = StreamStats::new(start);
    let mut window = StreamStats::new(start);
    let name = service.name();
    bus.run(&[sub.source()], Some(Duration::from_secs(1)), |wake| {
        while let Some(m) = sub.next()? {
            total.record(&m.header, m.receipt_ns);
            window.record(&m.header, m.receipt_ns);
        }
        let now = monotonic_ns();
        if wake == Wake::Tick {
            if !print_line(&format!("{name}: {}", window.report(now))) {
                return Ok(Flow::Stop);
            }
            window = StreamStats::new(now);
        }
        let done = duration.is_some_and(|d| now.saturating_sub(start) >= d.as_nanos() as u64);
        Ok(if done { Flow::Stop } else { Flow::Continue })
    })?;
    print_line(&format!("{name} total: {}", total.report(monotonic_ns())));
    Ok(())
}

// ---- record -------------------------------------------------------------------------

/// Arguments of `gesticulate record`.
#[derive(Debug, Clone, clap::Args)]
pub struct RecordArgs {
    /// The MCAP file to write.
    #[arg(long)]
    pub output: PathBuf,
    /// Services to record (default: every pub/sub service but the camera).
    pub services: Vec<String>,
    /// Record camera frames too, as JPEG.
    #[arg(long)]
    pub camera: bool,
    /// JPEG quality of camera frames (1-100).
    #[arg(long, default_value_t = 80)]
    pub jpeg_quality: u8,
    /// Stop after this many seconds (default: until Ctrl-C or SIGTERM).
    #[arg(long)]
    pub duration: Option<f64>,
}

/// The services `record` takes: those named (deduplicated), or the defaults; plus the
/// camera with `camera`.
pub fn recorded_services(names: &[String], camera: bool) -> Result<Vec<Service>, ToolError> {
    let mut chosen = Vec::new();
    if names.is_empty() {
        chosen.extend(Service::RECORDED_BY_DEFAULT);
    }
    for name in names {
        chosen.push(Service::resolve(name)?);
    }
    if camera {
        chosen.push(Service::Camera);
    }
    let mut unique = Vec::new();
    for s in chosen {
        if !unique.contains(&s) {
            unique.push(s);
        }
    }
    Ok(unique)
}

/// Runs `gesticulate record`: every message of the chosen services to MCAP until
/// Ctrl-C, SIGTERM or `--duration`; the file is always closed with its summary.
pub fn record(args: RecordArgs) -> anyhow::Result<()> {
    let chosen = recorded_services(&args.services, args.camera)?;
    let duration = seconds("duration", args.duration)?;
    let bus = Bus::new("record")?;
    let camera = CameraForm::Jpeg {
        quality: args.jpeg_quality,
    };
    let mut writer = McapWriter::create(&args.output)?;
    let mut subs = Vec::new();
    for service in &chosen {
        let sub = AnySubscriber::open(&bus, *service, Delivery::Lossless, camera)?;
        let (schema_name, schema) = sub.schema();
        let channel = writer.add_channel(service.name(), schema_name, &schema)?;
        subs.push((sub, channel));
    }
    // What one wake drained goes to the file in publish order, so the file keeps the
    // order messages were sent in across services too; log times (receipt times, which
    // `play` paces by) are kept from going backwards in that order.
    let mut batch: Vec<(u16, Received)> = Vec::new();
    let mut last_log_ns = 0;
    let mut drain = |writer: &mut McapWriter| -> anyhow::Result<()> {
        for (sub, channel) in &subs {
            while let Some(m) = sub.next()? {
                batch.push((*channel, m));
            }
        }
        batch.sort_by_key(|(_, m)| m.header.publish_ns);
        for (channel, m) in batch.drain(..) {
            last_log_ns = m.receipt_ns.max(last_log_ns);
            writer.write_json(channel, last_log_ns, m.header.publish_ns, &m.json)?;
        }
        Ok(())
    };
    let names: Vec<&str> = chosen.iter().map(|s| s.name()).collect();
    eprintln!(
        "recording {} to {}",
        names.join(", "),
        args.output.display()
    );
    let sources: Vec<&dyn Wakeable> = subs.iter().map(|(s, _)| s.source()).collect();
    let start = monotonic_ns();
    let result = bus.run(
        &sources,
        duration.map(|_| Duration::from_millis(100)),
        |_| {
            drain(&mut writer)?;
            let done = duration
                .is_some_and(|d| monotonic_ns().saturating_sub(start) >= d.as_nanos() as u64);
            Ok(if done { Flow::Stop } else { Flow::Continue })
        },
    );
    // Whatever stopped the loop, keep what is still buffered and close the file properly.
    let drained = drain(&mut writer);
    let count = writer.finish()?;
    let stopped = result?;
    drained?;
    eprintln!(
        "recorded {count} messages to {}{}",
        args.output.display(),
        if stopped == Stopped::BySignal {
            " (stopped by signal)"
        } else {
            ""
        }
    );
    Ok(())
}

// ---- play ---------------------------------------------------------------------------

/// Arguments of `gesticulate play`.
#[derive(Debug, Clone, clap::Args)]
pub struct PlayArgs {
    /// The MCAP file to play.
    #[arg(long)]
    pub input: PathBuf,
    /// Playback speed: 2 plays twice as fast; 0 as fast as possible.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Play again from the start when done, until Ctrl-C.
    #[arg(long = "loop")]
    pub repeat: bool,
}

/// How a replay ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Replayed {
    pub published: u64,
    /// True when `wait_until` said stop (a signal) before the end.
    pub interrupted: bool,
}

/// Replays `messages` in log-time order with their original spacing against `clock`:
/// `wait_until(due_ns)` waits for each one's time (false: stop now), `publish` sends it.
/// With `repeat` it starts again after the last, until told to stop.
pub fn replay(
    messages: &[RecordedMessage],
    clock: &dyn Clock,
    speed: Option<f64>,
    repeat: bool,
    mut wait_until: impl FnMut(u64) -> bool,
    mut publish: impl FnMut(&RecordedMessage) -> anyhow::Result<()>,
) -> anyhow::Result<Replayed> {
    let mut order: Vec<&RecordedMessage> = messages.iter().collect();
    order.sort_by_key(|m| m.log_time);
    let mut pacer = Pacer::new(clock, speed);
    let mut published = 0;
    loop {
        for m in &order {
            if !wait_until(pacer.due_ns(m.log_time as f64 / 1e9)) {
                return Ok(Replayed {
                    published,
                    interrupted: true,
                });
            }
            publish(m)?;
            published += 1;
        }
        if !repeat || order.is_empty() {
            return Ok(Replayed {
                published,
                interrupted: false,
            });
        }
        pacer.restart(clock);
    }
}

/// Runs `gesticulate play`: publishes a recording again with its original spacing, each
/// message with a fresh capture time.
pub fn play(args: PlayArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.speed.is_finite() && args.speed >= 0.0,
        "--speed must be 0 (as fast as possible) or positive, not {}",
        args.speed
    );
    let messages = mcap_io::read_messages(&args.input)?;
    if messages.is_empty() {
        return Err(ToolError::EmptyRecording(args.input.clone()).into());
    }
    let bus = Bus::new("play")?;
    let mut publishers: Vec<(String, Option<AnyPublisher>)> = Vec::new();
    for m in &messages {
        if publishers.iter().any(|(name, _)| *name == m.channel) {
            continue;
        }
        let publisher = match Service::resolve(&m.channel) {
            Ok(service) => Some(AnyPublisher::open(&bus, service)?),
            Err(e) => {
                tracing::warn!("skipping channel `{}`: {e}", m.channel);
                None
            }
        };
        publishers.push((m.channel.clone(), publisher));
    }
    let clock = SystemClock;
    let replayed = replay(
        &messages,
        &clock,
        (args.speed > 0.0).then_some(args.speed),
        args.repeat,
        |due| bus.sleep(Duration::from_nanos(due.saturating_sub(clock.now_ns()))),
        |m| {
            let publisher = publishers
                .iter_mut()
                .find(|(name, _)| *name == m.channel)
                .and_then(|(_, p)| p.as_mut());
            match publisher {
                Some(p) => p.publish_json(&m.json).with_context(|| {
                    format!(
                        "{}: cannot play a message of `{}`",
                        args.input.display(),
                        m.channel
                    )
                }),
                None => Ok(()),
            }
        },
    )?;
    eprintln!(
        "played {} messages from {}{}",
        replayed.published,
        args.input.display(),
        if replayed.interrupted {
            " (stopped by signal)"
        } else {
            ""
        }
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::SimClock;

    fn header(capture_ns: u64, publish_ns: u64) -> Header {
        Header {
            seq: 0,
            capture_ns,
            publish_ns,
        }
    }

    #[test]
    fn services_resolve_by_full_or_short_name() {
        assert_eq!(Service::resolve("gesticulate/pose").unwrap(), Service::Pose);
        assert_eq!(Service::resolve("skeleton").unwrap(), Service::Skeleton);
        let e = Service::resolve("gesticulate/nope")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("unknown service `gesticulate/nope`") && e.contains("gesticulate/robot"),
            "{e}"
        );
        let e = Service::resolve("units").unwrap_err().to_string();
        assert!(e.contains("request/response"), "{e}");
        let e = Service::resolve(&"x".repeat(10_000))
            .unwrap_err()
            .to_string();
        assert!(e.contains("longer than"), "{e}");
    }

    #[test]
    fn record_takes_defaults_without_camera_unless_asked() {
        let d = recorded_services(&[], false).unwrap();
        assert_eq!(d, Service::RECORDED_BY_DEFAULT);
        let c = recorded_services(&["pose".into(), "gesticulate/pose".into()], true).unwrap();
        assert_eq!(c, [Service::Pose, Service::Camera]);
        assert!(recorded_services(&["bogus".into()], false).is_err());
    }

    #[test]
    fn stats_report_rate_and_percentiles() {
        let mut s = StreamStats::new(0);
        assert_eq!(s.report(1_000_000_000).from_capture, None);
        for i in 1..=100u64 {
            // capture 1..100 ms before receipt; publish always 10 µs before.
            let receipt = i * 10_000_000;
            s.record(&header(receipt - i * 1_000_000, receipt - 10_000), receipt);
        }
        let r = s.report(2_000_000_000);
        assert_eq!(r.count, 100);
        assert!((r.rate_hz - 50.0).abs() < 1e-9);
        let c = r.from_capture.unwrap();
        let within = |v: u64, want: u64| (v as f64 - want as f64).abs() / want as f64 <= 0.002;
        assert!(within(c.p50, 50_000_000), "{c:?}");
        assert!(within(c.p99, 99_000_000), "{c:?}");
        assert!(within(c.max, 100_000_000), "{c:?}");
        assert!(within(r.from_publish.unwrap().max, 10_000));
        assert!(r.to_string().contains("50.00 Hz"));
    }

    #[test]
    fn stats_survive_clocks_out_of_order() {
        let mut s = StreamStats::new(0);
        s.record(&header(50, 60), 10);
        assert_eq!(s.report(1).from_capture.unwrap().max, 1);
    }

    fn recorded(channel: &str, log_time: u64) -> RecordedMessage {
        RecordedMessage {
            channel: channel.into(),
            schema_name: String::new(),
            log_time,
            publish_time: 0,
            json: serde_json::json!(log_time),
        }
    }

    #[test]
    fn replay_keeps_order_and_spacing_scaled_by_speed() {
        let clock = SimClock::new(1_000);
        let messages = [
            recorded("b", 5_000_000_000),
            recorded("a", 4_000_000_000),
            recorded("c", 6_500_000_000),
        ];
        let mut log = Vec::new();
        let r = replay(
            &messages,
            &clock,
            Some(2.0),
            false,
            |due| {
                clock.sleep_until(due);
                true
            },
            |m| {
                log.push((m.channel.clone(), clock.now_ns()));
                Ok(())
            },
        )
        .unwrap();
        assert_eq!(
            r,
            Replayed {
                published: 3,
                interrupted: false
            }
        );
        assert_eq!(
            log,
            [
                ("a".into(), 1_000),
                ("b".into(), 500_001_000),
                ("c".into(), 1_250_001_000)
            ]
        );
    }

    #[test]
    fn replay_loops_until_told_to_stop() {
        let clock = SimClock::new(0);
        let messages = [recorded("a", 0), recorded("b", 1_000_000)];
        let mut waits = 0;
        let mut published = Vec::new();
        let r = replay(
            &messages,
            &clock,
            Some(1.0),
            true,
            |due| {
                clock.sleep_until(due);
                waits += 1;
                waits <= 5
            },
            |m| {
                published.push(m.channel.clone());
                Ok(())
            },
        )
        .unwrap();
        assert_eq!(
            r,
            Replayed {
                published: 5,
                interrupted: true
            }
        );
        assert_eq!(published, ["a", "b", "a", "b", "a"]);
    }

    #[test]
    fn jpeg_of_a_strided_frame_is_a_jpeg() {
        let header = CameraHeader {
            width: 4,
            height: 2,
            stride: 16,
            pixel_format: crate::msg::PixelFormat::Bgr8 as u32,
            ..Default::default()
        };
        let data = vec![128u8; 32];
        let jpeg = encode_jpeg(&header, &data, 80).unwrap();
        assert_eq!(&jpeg[..2], &[0xff, 0xd8]);
        assert!(encode_jpeg(&header, &data[..20], 80).is_err());
    }
}
