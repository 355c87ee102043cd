//! `record`: services to an MCAP file.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::Context as _;

use super::{seconds, AnySubscriber, CameraForm, Received, Service, ToolError};
use crate::bus::{Bus, Flow, Stopped, Wakeable};
use crate::clock::monotonic_ns;
use crate::mcap_io::McapWriter;
use crate::segments;
use crate::services::Delivery;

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

/// How often the file gets what was recorded (a chunk ends): a recorder killed loses at
/// most this much of the run.
const FLUSH_EVERY: Duration = Duration::from_secs(1);

/// Whether this process is a restart of a recorder the supervisor started before.
fn restarted() -> bool {
    std::env::var(crate::launch::RESTARTS_ENV)
        .ok()
        .and_then(|n| n.parse::<u32>().ok())
        .is_some_and(|n| n > 0)
}

/// Where this recorder writes: the output itself, or after a restart the recording's next
/// segment, once the segment the killed recorder left is closed.
fn segment_to_write(output: &Path, restarted: bool) -> anyhow::Result<PathBuf> {
    if restarted {
        if let Some(last) = segments::segments(output)?.last() {
            match segments::close_killed_segment(last) {
                Ok(Some(cut)) => tracing::warn!(
                    "{} ended early (its recorder was killed): closed it, {cut} bytes of an unfinished chunk dropped",
                    last.display()
                ),
                Ok(None) => {}
                Err(e) => tracing::warn!("cannot close the killed recorder's segment: {e}"),
            }
        }
    }
    segments::segment_to_write(output, restarted)
        .with_context(|| format!("choosing the segment of {}", output.display()))
}

/// Runs `gesticulate record`: every message of the chosen services to MCAP until
/// Ctrl-C, SIGTERM or `--duration`; the file is always closed with its summary. A
/// recorder the supervisor restarts continues the run's recording in a new segment
/// ([`crate::segments`]) instead of starting the file over.
pub fn record(args: RecordArgs) -> anyhow::Result<()> {
    let chosen = recorded_services(&args.services, args.camera)?;
    let duration = seconds("duration", args.duration)?;
    let bus = Bus::new("record")?;
    let camera = CameraForm::Jpeg {
        quality: args.jpeg_quality,
    };
    let output = segment_to_write(&args.output, restarted())?;
    let mut writer = McapWriter::create(&output)?;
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
    eprintln!("recording {} to {}", names.join(", "), output.display());
    let sources: Vec<&dyn Wakeable> = subs.iter().map(|(s, _)| s.source()).collect();
    let start = monotonic_ns();
    let mut flushed = start;
    let result = bus.run(&sources, Some(Duration::from_millis(100)), |_| {
        drain(&mut writer)?;
        let now = monotonic_ns();
        if now.saturating_sub(flushed) >= FLUSH_EVERY.as_nanos() as u64 {
            writer.flush()?;
            flushed = now;
        }
        let done =
            duration.is_some_and(|d| monotonic_ns().saturating_sub(start) >= d.as_nanos() as u64);
        Ok(if done { Flow::Stop } else { Flow::Continue })
    });
    // Whatever stopped the loop, keep what is still buffered and close the file properly.
    let drained = drain(&mut writer);
    let count = writer.finish()?;
    let stopped = result?;
    drained?;
    eprintln!(
        "recorded {count} messages to {}{}",
        output.display(),
        if stopped == Stopped::BySignal {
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

    #[test]
    fn record_takes_defaults_without_camera_unless_asked() {
        let d = recorded_services(&[], false).unwrap();
        assert_eq!(d, Service::RECORDED_BY_DEFAULT);
        let c = recorded_services(&["pose".into(), "gesticulate/pose".into()], true).unwrap();
        assert_eq!(c, [Service::Pose, Service::Camera]);
        assert!(recorded_services(&["bogus".into()], false).is_err());
    }
}
