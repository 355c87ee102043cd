//! The camera-pose source bound to the bus and to video files.
//!
//! On the bus the model runs on a worker thread, always on the newest frame: the node
//! thread copies each newest frame into a reusable buffer and leaves it in a one-slot
//! channel, taking back a frame the worker has not taken yet, so frames are skipped,
//! never queued. The worker sends its results back over a second channel and wakes the
//! node loop through the bus, so the node thread publishes each result as it comes.
//! iceoryx2 ports are not `Send`, so every port stays on the node thread; only plain data
//! (and the worker's own notifier) crosses.

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use crossbeam_channel::{Receiver, Sender, TryRecvError};
use opencv::core as cvcore;
use opencv::prelude::*;
use opencv::videoio;

use gesticulate_runtime::bus::{Bus, BusError, Flow, ThreadWaker, WakeNotifier};
use gesticulate_runtime::csv::{write_skeleton_csv, SkeletonFrame};
use gesticulate_runtime::msg::{CameraHeader, Intrinsics, PixelFormat};
use gesticulate_runtime::services;

use super::{BgrView, CameraPoseConfig, CameraPoseError, Observation, PoseTracker};

/// How often the node logs its rate.
const REPORT_EVERY: Duration = Duration::from_secs(10);

/// A frame handed to the worker.
struct Job {
    header: CameraHeader,
    data: Vec<u8>,
}

/// What the worker gives back: the result and the frame's buffer for reuse.
struct Done {
    header: CameraHeader,
    result: Result<Observation, CameraPoseError>,
    data: Vec<u8>,
    inference: Duration,
}

/// Why the worker did not start.
#[derive(Debug, thiserror::Error)]
enum WorkerStartError {
    #[error(transparent)]
    Model(#[from] CameraPoseError),
    #[error("the camera-pose worker cannot wake the node loop")]
    Wakeup(#[source] BusError),
}

/// The node thread's end of the one-slot hand-off: a new frame replaces one not yet taken.
struct Jobs {
    tx: Sender<Job>,
    /// The node thread's own receiver, to take back a frame the worker has not taken.
    stale: Receiver<Job>,
}

impl Jobs {
    /// The hand-off and the worker's receiver; the worker's `recv` fails once the `Jobs`
    /// is dropped.
    fn new() -> (Self, Receiver<Job>) {
        let (tx, rx) = crossbeam_channel::bounded(1);
        (
            Self {
                tx,
                stale: rx.clone(),
            },
            rx,
        )
    }

    /// Takes back a frame not yet taken (to overwrite it).
    fn take_pending(&self) -> Option<Job> {
        self.stale.try_recv().ok()
    }

    /// Leaves `job` for the worker. Only this thread sends, and [`Jobs::take_pending`]
    /// emptied the slot, so it never finds the slot full.
    fn put(&self, job: Job) {
        let _ = self.tx.try_send(job);
    }
}

/// Runs the tracker on every job until the node drops its end of the hand-off, or the
/// node stops listening; wakes the node loop after each result.
fn worker(
    mut tracker: PoseTracker,
    jobs: &Receiver<Job>,
    done: &Sender<Done>,
    waker: &WakeNotifier,
) {
    while let Ok(job) = jobs.recv() {
        let h = job.header;
        let view = BgrView {
            data: &job.data,
            width: h.width,
            height: h.height,
            stride: h.stride,
        };
        let started = Instant::now();
        let result = if h.pixel_format == PixelFormat::Bgr8 as u32 {
            tracker.process(&view, &h.intrinsics)
        } else {
            Err(CameraPoseError::PixelFormat(h.pixel_format))
        };
        let inference = started.elapsed();
        let sent = done.send(Done {
            header: h,
            result,
            data: job.data,
            inference,
        });
        if sent.is_err() {
            return;
        }
        if let Err(e) = waker.wake() {
            // The node thread then finds the worker gone and says so.
            tracing::error!("camera-pose worker: {e:#}");
            return;
        }
    }
}

/// Loads the model and connects the notifier in the worker's thread, reports how that
/// went, then runs [`worker`].
fn start_worker(
    config: &CameraPoseConfig,
    waker: ThreadWaker,
    jobs: &Receiver<Job>,
    done: &Sender<Done>,
    started: &Sender<Result<(), WorkerStartError>>,
) {
    let ready = waker
        .connect()
        .map_err(WorkerStartError::Wakeup)
        .and_then(|waker| Ok((waker, PoseTracker::new(config)?)));
    match ready {
        Ok((waker, tracker)) => {
            let _ = started.send(Ok(()));
            worker(tracker, jobs, done, &waker);
        }
        Err(e) => {
            let _ = started.send(Err(e));
        }
    }
}

/// Counts for the periodic rate line.
#[derive(Default)]
struct Rates {
    frames: u64,
    skipped: u64,
    published: u64,
    tracked: u64,
    busy: Duration,
}

/// The camera-pose skeleton source: subscribes to `gesticulate/camera` (newest frame),
/// publishes `gesticulate/skeleton` and `gesticulate/hands`, each stamped with its
/// frame's capture time. Returns on SIGINT/SIGTERM or when the model fails.
pub fn run_node(bus: &Bus, config: &CameraPoseConfig) -> anyhow::Result<()> {
    config.validate()?;
    let frames = bus.frame_subscriber()?;
    let mut skeleton_pub = bus.publisher(&services::SKELETON)?;
    let mut hands_pub = bus.publisher(&services::HANDS)?;
    let (results, waker) = bus.thread_wakeup()?;

    let (jobs, worker_jobs) = Jobs::new();
    let (done_tx, done_rx) = crossbeam_channel::unbounded::<Done>();
    let (started_tx, started_rx) = crossbeam_channel::bounded(1);
    let worker_config = config.clone();
    let handle = std::thread::Builder::new()
        .name("camera-pose".into())
        .spawn(move || start_worker(&worker_config, waker, &worker_jobs, &done_tx, &started_tx))
        .context("starting the camera-pose worker thread")?;
    let started = started_rx
        .recv()
        .context("the camera-pose worker ended before loading the model")?;
    if let Err(e) = started {
        let _ = handle.join();
        return Err(e.into());
    }
    tracing::info!(model = %config.model.display(), "camera-pose: model loaded");

    let mut spare: Vec<Vec<u8>> = Vec::new();
    let mut rates = Rates::default();
    let mut report_at = Instant::now() + REPORT_EVERY;
    let mut wakes_reported = 0;
    let result = bus.run(&[&frames, &results], None, |_wake| {
        if let Some(frame) = frames.latest()? {
            rates.frames += 1;
            let mut data = match jobs.take_pending() {
                Some(stale) => {
                    rates.skipped += 1;
                    stale.data
                }
                None => spare.pop().unwrap_or_default(),
            };
            data.clear();
            data.extend_from_slice(frame.data());
            jobs.put(Job {
                header: *frame.header(),
                data,
            });
        }
        loop {
            let done = match done_rx.try_recv() {
                Ok(done) => done,
                Err(TryRecvError::Empty) => break,
                Err(TryRecvError::Disconnected) => {
                    anyhow::bail!("the camera-pose worker thread ended")
                }
            };
            spare.push(done.data);
            rates.busy += done.inference;
            let observation = match done.result {
                Ok(o) => o,
                Err(e @ (CameraPoseError::Crop(_) | CameraPoseError::PixelFormat(_))) => {
                    tracing::warn!("camera-pose: frame skipped: {e}");
                    continue;
                }
                Err(e) => return Err(e.into()),
            };
            let capture_ns = done.header.header.capture_ns;
            let mut skeleton = observation.skeleton;
            skeleton.header.capture_ns = capture_ns;
            let mut hands = observation.hands;
            hands.header.capture_ns = capture_ns;
            skeleton_pub.publish(skeleton)?;
            hands_pub.publish(hands)?;
            rates.published += 1;
            rates.tracked += u64::from(skeleton.tracked);
        }
        let now = Instant::now();
        if now >= report_at {
            let secs = (now - report_at + REPORT_EVERY).as_secs_f64();
            let mean_ms = if rates.published > 0 {
                rates.busy.as_secs_f64() * 1e3 / rates.published as f64
            } else {
                f64::NAN
            };
            tracing::info!(
                "camera-pose: {:.1} skeletons/s ({} tracked) from {:.1} frames/s, {} skipped, {:.1} ms a frame, the worker woke the loop {} times",
                rates.published as f64 / secs,
                rates.tracked,
                rates.frames as f64 / secs,
                rates.skipped,
                mean_ms,
                results.wake_count() - wakes_reported
            );
            wakes_reported = results.wake_count();
            rates = Rates::default();
            report_at = now + REPORT_EVERY;
        }
        Ok(Flow::Continue)
    });
    drop(jobs);
    drop(done_rx);
    let _ = handle.join();
    result.map(|_| ())
}

/// Runs the source offline over a video file and writes the skeleton CSV, and beside it
/// the hands CSV of the landmarks' wrist yaws; returns the number of frames. `t` is the frame's time in the video. A progress line goes to
/// stderr.
pub fn import_video(
    input: &Path,
    output: &Path,
    config: &CameraPoseConfig,
) -> anyhow::Result<usize> {
    if !input.is_file() {
        anyhow::bail!("{}: no such video file", input.display());
    }
    let mut tracker = PoseTracker::new(config)?;
    let mut capture = videoio::VideoCapture::from_file(input.as_os_str(), videoio::CAP_ANY)
        .with_context(|| format!("{}: cannot open the video", input.display()))?;
    if !capture.is_opened()? {
        anyhow::bail!(
            "{}: cannot open the video (missing, or not a format OpenCV reads)",
            input.display()
        );
    }
    let fps = capture.get(videoio::CAP_PROP_FPS).unwrap_or(0.0);
    let fps = if fps.is_finite() && fps > 0.0 {
        fps
    } else {
        30.0
    };
    let total = capture
        .get(videoio::CAP_PROP_FRAME_COUNT)
        .unwrap_or(0.0)
        .max(0.0) as usize;
    let mut frame = cvcore::Mat::default();
    let mut bgr = cvcore::Mat::default();
    let mut out: Vec<SkeletonFrame> = Vec::with_capacity(total);
    let mut hands = Vec::with_capacity(total);
    let started = Instant::now();
    let mut last_progress = Instant::now() - Duration::from_secs(1);
    loop {
        let read = capture
            .read(&mut frame)
            .with_context(|| format!("{}: frame {}", input.display(), out.len()))?;
        if !read || frame.empty() {
            break;
        }
        let image = as_bgr(&frame, &mut bgr)
            .with_context(|| format!("{}: frame {}", input.display(), out.len()))?;
        let view = BgrView {
            data: image.data_bytes()?,
            width: image.cols() as u32,
            height: image.rows() as u32,
            stride: image.step1(0)? as u32,
        };
        let t = out.len() as f64 / fps;
        let observation = tracker
            .process(&view, &Intrinsics::default())
            .with_context(|| format!("{}: frame {}", input.display(), out.len()))?;
        let mut skeleton = observation.skeleton;
        skeleton.source_time = t as f32;
        out.push(SkeletonFrame { t, skeleton });
        hands.push((t, observation.hands));
        if last_progress.elapsed() >= Duration::from_millis(250) {
            last_progress = Instant::now();
            progress(input, out.len(), total, started.elapsed());
        }
    }
    progress(input, out.len(), total.max(out.len()), started.elapsed());
    eprintln!();
    write_skeleton_csv(output, &out)?;
    crate::hands_csv::write_hands_csv(&crate::hands_csv::hands_path_beside(output), &hands)?;
    Ok(out.len())
}

/// The frame as continuous 8-bit BGR (videos may decode to grey or BGRA).
fn as_bgr<'a>(
    frame: &'a cvcore::Mat,
    scratch: &'a mut cvcore::Mat,
) -> opencv::Result<&'a cvcore::Mat> {
    use opencv::imgproc;
    let code = match frame.channels() {
        3 if frame.depth() == cvcore::CV_8U => None,
        1 => Some(imgproc::COLOR_GRAY2BGR),
        4 => Some(imgproc::COLOR_BGRA2BGR),
        n => {
            return Err(opencv::Error::new(
                cvcore::StsBadArg,
                format!("frames of {n} channels are not supported"),
            ))
        }
    };
    match code {
        None if frame.is_continuous() => Ok(frame),
        None => {
            frame.copy_to(scratch)?;
            Ok(scratch)
        }
        Some(code) => {
            imgproc::cvt_color(frame, scratch, code, 0)?;
            Ok(scratch)
        }
    }
}

fn progress(input: &Path, done: usize, total: usize, elapsed: Duration) {
    let rate = done as f64 / elapsed.as_secs_f64().max(1e-9);
    if total > 0 {
        let width = 30;
        let filled = (done * width / total.max(1)).min(width);
        eprint!(
            "\r{}: [{}{}] {done}/{total} frames, {rate:.1} frames/s",
            input.display(),
            "#".repeat(filled),
            " ".repeat(width - filled)
        );
    } else {
        eprint!("\r{}: {done} frames, {rate:.1} frames/s", input.display());
    }
}

/// Median milliseconds the whole per-frame work (crop, model, landmarks, skeleton and
/// hands) takes with the model at `model_path`, over `frames` runs on a synthetic 640x480
/// frame, after one warm-up run. For the benchmarks (lite against full).
pub fn ms_per_frame(model_path: &Path, frames: usize) -> Result<f64, CameraPoseError> {
    let config = CameraPoseConfig {
        model: model_path.to_path_buf(),
        ..CameraPoseConfig::default()
    };
    let mut tracker = PoseTracker::new(&config)?;
    let (width, height) = (640u32, 480u32);
    // A smooth pattern, not a flat frame, so nothing is trivially cheap.
    let data: Vec<u8> = (0..height)
        .flat_map(|y| {
            (0..width).flat_map(move |x| [(x / 3) as u8, (y / 2) as u8, ((x + y) / 5) as u8])
        })
        .collect();
    let view = BgrView {
        data: &data,
        width,
        height,
        stride: width * 3,
    };
    let intrinsics = Intrinsics::from_fov(width, height, config.horizontal_fov_deg.to_radians());
    tracker.process(&view, &intrinsics)?;
    let mut times = Vec::with_capacity(frames.max(1));
    for _ in 0..frames.max(1) {
        tracker.reset();
        let started = Instant::now();
        tracker.process(&view, &intrinsics)?;
        times.push(started.elapsed().as_secs_f64() * 1e3);
    }
    times.sort_by(f64::total_cmp);
    Ok(times[times.len() / 2])
}
