//! `stats`: a service's rate and latency.

use std::time::Duration;

use hdrhistogram::Histogram;

use super::{print_line, seconds, AnySubscriber, CameraForm, Service};
use crate::bus::{Bus, Flow, Wake};
use crate::clock::monotonic_ns;
use crate::msg::Header;
use crate::services::Delivery;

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

#[cfg(test)]
mod tests {
    use super::*;

    fn header(capture_ns: u64, publish_ns: u64) -> Header {
        Header {
            seq: 0,
            capture_ns,
            publish_ns,
        }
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
}
