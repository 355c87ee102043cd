//! `play`: an MCAP recording back onto the bus, paced.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;

use super::{AnyPublisher, Service, ToolError};
use crate::bus::Bus;
use crate::clock::{Clock, Pacer, SystemClock};
use crate::mcap_io::{self, RecordedMessage};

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
}
