//! The nodes: each binds a pure source or renderer to the bus.
//!
//! - skeleton: a [`SkeletonSource`] paced through the clock, pixels filled from the
//!   configured intrinsics, published on `gesticulate/skeleton`.
//! - camera (synthetic): each newest skeleton rendered into a loaned frame, the frame's
//!   capture time the skeleton's.
//! - camera (opencv): each captured frame decoded straight into a loaned frame.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context as _;
use gesticulate_runtime::bus::{Bus, Flow, Wake};
use gesticulate_runtime::clock::{Clock, Pacer, SystemClock};
use gesticulate_runtime::msg::{CameraHeader, Header, Intrinsics, PixelFormat, Skeleton};
use gesticulate_runtime::services::{self, Delivery};

use crate::camera::{CameraInput, OpencvCamera};
use crate::recording::{load_recording_with_hands, Format};
use crate::render::{render_gloves, FrameLayout, GlovePattern, GloveStyle};
use crate::source::synthetic::SyntheticSource;
use crate::source::udp::UdpSource;
use crate::source::{fill_pixels, Next, ReplaySource, SkeletonSource};

/// The pinhole camera both node kinds agree on (config keys `width`, `height`,
/// `hfov_deg`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraModel {
    pub width: u32,
    pub height: u32,
    pub hfov_deg: f32,
}

impl CameraModel {
    pub fn intrinsics(&self) -> Intrinsics {
        Intrinsics::from_fov(self.width, self.height, self.hfov_deg.to_radians())
    }
}

/// Default image size and field of view (a typical webcam, close to Kinect v1's 57°).
pub const DEFAULT_CAMERA: CameraModel = CameraModel {
    width: 640,
    height: 480,
    hfov_deg: 60.0,
};

/// Skeleton backends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SkeletonSourceKind {
    Replay,
    Udp,
    Synthetic,
    /// Markerless: BlazePose on the camera's frames (tract-onnx).
    CameraPose,
}

/// Camera backends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CameraSourceKind {
    Opencv,
    Synthetic,
}

/// Everything the skeleton node needs, after config and flags are merged.
#[derive(Debug, Clone)]
pub struct SkeletonPlan {
    pub source: SkeletonSourceKind,
    pub input: Option<PathBuf>,
    pub format: Option<Format>,
    /// `None`: as fast as possible.
    pub speed: Option<f64>,
    pub looping: bool,
    pub listen: std::net::SocketAddr,
    /// `--allow`: the senders the udp source takes.
    pub allow: crate::source::allow::AllowList,
    pub seed: u64,
    pub rate_hz: f64,
    pub frames: Option<u64>,
    pub camera: CameraModel,
    /// Settings of the `camera-pose` source.
    pub camera_pose: crate::camera_pose::CameraPoseConfig,
}

/// Everything the camera node needs.
#[derive(Debug, Clone)]
pub struct CameraPlan {
    pub source: CameraSourceKind,
    pub input: Option<String>,
    pub camera: CameraModel,
    /// Whether `width`/`height` were asked for (a device is then set to them).
    pub size_given: bool,
    pub pattern: GlovePattern,
    pub style: GloveStyle,
    pub frames: Option<u64>,
    pub as_fast_as_possible: bool,
}

/// Waits until `due_ns` on the clock; false when a stop signal arrived meanwhile.
fn wait_until(bus: &Bus, clock: &dyn Clock, due_ns: u64) -> bool {
    loop {
        let now = clock.now_ns();
        if now >= due_ns {
            return true;
        }
        let left = Duration::from_nanos(due_ns - now).min(Duration::from_millis(100));
        if !bus.sleep(left) {
            return false;
        }
    }
}

fn build_source(plan: &SkeletonPlan) -> anyhow::Result<Box<dyn SkeletonSource>> {
    Ok(match plan.source {
        SkeletonSourceKind::Replay => {
            let input = plan
                .input
                .as_ref()
                .context("the replay source needs a recording: pass --input FILE")?;
            let recording = load_recording_with_hands(input, plan.format)?;
            anyhow::ensure!(
                !recording.frames.is_empty(),
                "{}: no tracked frame to replay",
                input.display()
            );
            tracing::info!(
                "replaying {} frames of {}{}",
                recording.frames.len(),
                input.display(),
                if recording.hands.is_some() {
                    " with its hands"
                } else {
                    ""
                }
            );
            Box::new(ReplaySource::with_hands(
                recording.frames,
                recording.hands,
                plan.looping,
            ))
        }
        SkeletonSourceKind::Udp => {
            let src = UdpSource::bind(plan.listen, &plan.allow, Duration::from_millis(100))?;
            tracing::info!(
                "listening for skeleton datagrams on udp://{}",
                src.local_addr()?
            );
            Box::new(src)
        }
        SkeletonSourceKind::Synthetic => {
            Box::new(SyntheticSource::new(plan.seed, plan.rate_hz, plan.frames))
        }
        SkeletonSourceKind::CameraPose => {
            anyhow::bail!("the camera-pose source is driven by frames: run it with run_skeleton")
        }
    })
}

/// Runs the skeleton node until the source ends or a stop signal.
pub fn run_skeleton(plan: &SkeletonPlan) -> anyhow::Result<()> {
    if plan.source == SkeletonSourceKind::CameraPose {
        // It is driven by camera frames, not by a clock: a node loop of its own.
        plan.camera_pose.validate()?;
        let bus = Bus::new("skeleton")?;
        return crate::camera_pose::run_node(&bus, &plan.camera_pose);
    }
    let mut source = build_source(plan)?;
    let intrinsics = plan.camera.intrinsics();
    let bus = Bus::new("skeleton")?;
    let mut publisher = bus.publisher(&services::SKELETON)?;
    // Only a source with hands opens the hands service (a replay of a recording that saw
    // them), so other sources leave it to the glove classifier.
    let mut hands_publisher = match plan.source {
        SkeletonSourceKind::Replay => Some(bus.publisher(&services::HANDS)?),
        _ => None,
    };
    let clock = SystemClock;
    let mut pacer = Pacer::new(&clock, plan.speed);
    let mut published = 0u64;
    loop {
        match source.next_frame()? {
            Next::End => break,
            Next::Idle => {
                if !bus.sleep(Duration::ZERO) {
                    break;
                }
            }
            Next::Frame(frame) => {
                if let Some(t) = frame.due_s {
                    if !wait_until(&bus, &clock, pacer.due_ns(t)) {
                        break;
                    }
                }
                let mut skeleton = frame.skeleton;
                fill_pixels(&mut skeleton, &intrinsics);
                // A fresh capture time: the moment the sample enters the pipeline.
                skeleton.header = Header {
                    capture_ns: clock.now_ns(),
                    ..Header::default()
                };
                if let (Some(mut hands), Some(p)) = (frame.hands, hands_publisher.as_mut()) {
                    hands.header.capture_ns = skeleton.header.capture_ns;
                    p.publish(hands)?;
                }
                publisher.publish(skeleton)?;
                published += 1;
                if plan.frames.is_some_and(|max| published >= max) {
                    break;
                }
            }
        }
    }
    tracing::info!("published {published} skeletons");
    Ok(())
}

fn camera_header(layout: FrameLayout, intrinsics: Intrinsics, capture_ns: u64) -> CameraHeader {
    CameraHeader {
        header: Header {
            capture_ns,
            ..Header::default()
        },
        width: layout.width as u32,
        height: layout.height as u32,
        stride: layout.stride as u32,
        pixel_format: PixelFormat::Bgr8 as u32,
        intrinsics,
    }
}

/// Runs the camera node until its frame budget, the end of a video, or a stop signal.
pub fn run_camera(plan: &CameraPlan) -> anyhow::Result<()> {
    match plan.source {
        CameraSourceKind::Synthetic => run_synthetic_camera(plan),
        CameraSourceKind::Opencv => run_opencv_camera(plan),
    }
}

/// Renders one frame of gloves for `skeleton` (the pure core of the synthetic camera).
pub fn render_frame(
    frame: &mut [u8],
    layout: FrameLayout,
    skeleton: &Skeleton,
    intrinsics: &Intrinsics,
    plan: &CameraPlan,
    t: f64,
) {
    let gloves = plan.pattern.gloves_at(t);
    render_gloves(frame, layout, skeleton, intrinsics, &gloves, &plan.style);
}

fn run_synthetic_camera(plan: &CameraPlan) -> anyhow::Result<()> {
    let layout = FrameLayout::packed(plan.camera.width as usize, plan.camera.height as usize);
    let intrinsics = plan.camera.intrinsics();
    let bus = Bus::new("camera")?;
    let skeletons = bus.subscriber(&services::SKELETON, Delivery::Newest)?;
    let mut frames = bus.frame_publisher(layout.bytes())?;
    let mut first_capture = None;
    let mut published = 0u64;
    bus.run(&[&skeletons], None, |wake| {
        if wake != Wake::Data {
            return Ok(Flow::Continue);
        }
        let Some(skeleton) = skeletons.latest()? else {
            return Ok(Flow::Continue);
        };
        let capture_ns = skeleton.header.capture_ns;
        let first = *first_capture.get_or_insert(capture_ns);
        let t = capture_ns.saturating_sub(first) as f64 * 1e-9;
        frames.publish(camera_header(layout, intrinsics, capture_ns), |bytes| {
            render_frame(bytes.zeroed_rest(), layout, &skeleton, &intrinsics, plan, t);
            Ok(())
        })?;
        published += 1;
        Ok(if plan.frames.is_some_and(|max| published >= max) {
            Flow::Stop
        } else {
            Flow::Continue
        })
    })?;
    tracing::info!("published {published} frames");
    Ok(())
}

fn run_opencv_camera(plan: &CameraPlan) -> anyhow::Result<()> {
    let input = CameraInput::parse(plan.input.as_deref().unwrap_or("0"));
    let size = plan
        .size_given
        .then_some((plan.camera.width, plan.camera.height));
    let mut camera = OpencvCamera::open(input, size)?;
    let layout = camera.layout();
    let intrinsics = Intrinsics::from_fov(
        layout.width as u32,
        layout.height as u32,
        plan.camera.hfov_deg.to_radians(),
    );
    tracing::info!(
        "{}: {}x{} at {} fps",
        camera.input(),
        layout.width,
        layout.height,
        camera.fps()
    );
    let bus = Bus::new("camera")?;
    let mut frames = bus.frame_publisher(layout.bytes())?;
    let clock = SystemClock;
    // A file reads as fast as asked: play it at its own rate unless told otherwise.
    let speed = (camera.input().needs_pacing() && !plan.as_fast_as_possible).then_some(1.0);
    let mut pacer = Pacer::new(&clock, speed);
    let fps = camera.fps();
    let mut published = 0u64;
    loop {
        if speed.is_some() && !wait_until(&bus, &clock, pacer.due_ns(published as f64 / fps)) {
            break;
        }
        let mut ended = false;
        let header = camera_header(layout, intrinsics, clock.now_ns());
        let sent = frames.publish(header, |bytes| {
            if !camera.read_into(bytes.zeroed_rest())? {
                ended = true;
                anyhow::bail!("end of stream");
            }
            Ok(())
        });
        if ended {
            break;
        }
        sent?;
        published += 1;
        if plan.frames.is_some_and(|max| published >= max) || !bus.sleep(Duration::ZERO) {
            break;
        }
    }
    tracing::info!("published {published} frames");
    Ok(())
}
