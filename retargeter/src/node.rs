//! The retargeter bound to the bus: skeletons (and the newest hands) in, poses out.

use std::time::Duration;

use gesticulate_runtime::bus::{Bus, Flow};
use gesticulate_runtime::msg::{Header, Pose};
use gesticulate_runtime::services::{self, Delivery};

use crate::config::RetargetConfig;
use crate::{HandSources, Retargeter};

/// Hands observations older than this (capture time, relative to the skeleton's) are
/// not applied.
const HANDS_MAX_AGE: Duration = Duration::from_millis(500);

/// Retargets every new skeleton onto Pepper and publishes the pose with the skeleton's
/// capture time; per hand, the preferred source's newest observation within
/// [`HANDS_MAX_AGE`] of it sets the wrist yaw (every hands message is read, since two
/// sources may publish between two skeletons).
pub fn run_node(cfg: RetargetConfig) -> anyhow::Result<()> {
    let bus = Bus::new("retarget")?;
    let skeletons = bus.subscriber(&services::SKELETON, Delivery::Newest)?;
    let hands = bus.subscriber(&services::HANDS, Delivery::Newest)?;
    let mut poses = bus.publisher(&services::POSE)?;
    let mut retargeter = Retargeter::new(cfg);
    let mut sources = HandSources::default();
    bus.run(&[&skeletons, &hands], None, |_| {
        while let Some(h) = hands.next()? {
            sources.update(&h);
        }
        if let Some(s) = skeletons.latest()? {
            let fresh = sources.choose(s.header.capture_ns, HANDS_MAX_AGE.as_nanos() as u64);
            let joints = retargeter.retarget(&s, fresh.as_ref());
            poses.publish(Pose {
                header: Header {
                    capture_ns: s.header.capture_ns,
                    ..Default::default()
                },
                joints,
            })?;
        }
        Ok(Flow::Continue)
    })?;
    Ok(())
}
