//! `echo`: a service's messages as JSON lines.

use super::{print_line, AnySubscriber, CameraForm, Service};
use crate::bus::{Bus, Flow};
use crate::services::Delivery;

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
