//! How clean a retargeted motion is, and whether the gestures survived cleaning: the
//! figures `gesticulate retarget --report` prints (pure, on timed poses).
//!
//! - Speed: each arm joint's 99th-percentile speed (frame to frame) against its URDF
//!   velocity limit; the bar is half the limit.
//! - Gestures: ShoulderPitch and ElbowRoll of each arm against the person's own angle
//!   (the unfiltered retarget of the same frames) low-passed at 2 Hz without delay
//!   (forward-backward Butterworth): the best correlation over lags of +-1 s, that lag,
//!   and the share of the reference's spread (standard deviation) kept.

use gesticulate_runtime::pepper::{PepperJoint, PEPPER_JOINTS};

/// The arm joints whose speed is reported.
pub const ARM_JOINTS: [PepperJoint; 10] = [
    PepperJoint::LShoulderPitch,
    PepperJoint::LShoulderRoll,
    PepperJoint::LElbowYaw,
    PepperJoint::LElbowRoll,
    PepperJoint::LWristYaw,
    PepperJoint::RShoulderPitch,
    PepperJoint::RShoulderRoll,
    PepperJoint::RElbowYaw,
    PepperJoint::RElbowRoll,
    PepperJoint::RWristYaw,
];

/// The joints whose gestures must survive the cleaning.
pub const GESTURE_JOINTS: [PepperJoint; 4] = [
    PepperJoint::LShoulderPitch,
    PepperJoint::LElbowRoll,
    PepperJoint::RShoulderPitch,
    PepperJoint::RElbowRoll,
];

/// The bars: p99 speed at most this share of the limit; correlation, lag and spread.
pub const MAX_SPEED_SHARE: f64 = 0.5;
pub const MIN_CORRELATION: f64 = 0.85;
pub const MAX_LAG_S: f64 = 0.150;
pub const MIN_SPREAD_KEPT: f64 = 0.6;
/// Cut-off of the reference's zero-phase low-pass (Hz): what a person's talking
/// gestures hold (beats are 1-2 Hz), so jitter above it is not "the person".
pub const REFERENCE_CUTOFF_HZ: f64 = 2.0;
/// Lags searched for the best correlation (s).
pub const LAG_SEARCH_S: f64 = 1.0;

/// One arm joint's speed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeedFigure {
    pub joint: PepperJoint,
    /// 99th percentile of |dq/dt| (rad/s).
    pub p99: f64,
    /// URDF velocity limit (rad/s).
    pub limit: f64,
}

impl SpeedFigure {
    pub fn passes(&self) -> bool {
        self.p99 <= MAX_SPEED_SHARE * self.limit
    }
}

/// One gesture joint against the person's own angle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GestureFigure {
    pub joint: PepperJoint,
    /// Best Pearson correlation over the lags searched.
    pub correlation: f64,
    /// The lag of the best correlation (s; positive: the output is late).
    pub lag_s: f64,
    /// Standard deviation of the output over the reference's.
    pub spread_kept: f64,
}

impl GestureFigure {
    pub fn passes(&self) -> bool {
        self.correlation >= MIN_CORRELATION
            && self.lag_s.abs() <= MAX_LAG_S
            && self.spread_kept >= MIN_SPREAD_KEPT
    }
}

/// The figures of one retargeted motion.
#[derive(Debug, Clone, PartialEq)]
pub struct MotionReport {
    pub frames: usize,
    pub rate_hz: f64,
    pub speeds: Vec<SpeedFigure>,
    pub gestures: Vec<GestureFigure>,
}

impl MotionReport {
    pub fn passes(&self) -> bool {
        self.speeds.iter().all(SpeedFigure::passes)
            && self.gestures.iter().all(GestureFigure::passes)
    }
}

impl std::fmt::Display for MotionReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mark = |ok: bool| if ok { "ok" } else { "FAIL" };
        writeln!(f, "{} frames at {:.1} Hz", self.frames, self.rate_hz)?;
        writeln!(
            f,
            "{:<16} {:>10} {:>10} {:>7}  (bar: p99 <= {:.0} % of the limit)",
            "joint",
            "p99 rad/s",
            "limit",
            "share",
            MAX_SPEED_SHARE * 100.0
        )?;
        for s in &self.speeds {
            writeln!(
                f,
                "{:<16} {:>10.2} {:>10.2} {:>6.0} %  {}",
                s.joint.name(),
                s.p99,
                s.limit,
                100.0 * s.p99 / s.limit,
                mark(s.passes())
            )?;
        }
        writeln!(
            f,
            "{:<16} {:>10} {:>10} {:>7}  (bar: r >= {MIN_CORRELATION}, |lag| <= {:.0} ms, spread >= {:.0} % of the person's angle low-passed at {REFERENCE_CUTOFF_HZ} Hz)",
            "gesture",
            "r",
            "lag ms",
            "spread",
            MAX_LAG_S * 1e3,
            MIN_SPREAD_KEPT * 100.0
        )?;
        for g in &self.gestures {
            writeln!(
                f,
                "{:<16} {:>10.3} {:>10.0} {:>6.0} %  {}",
                g.joint.name(),
                g.correlation,
                g.lag_s * 1e3,
                100.0 * g.spread_kept,
                mark(g.passes())
            )?;
        }
        write!(f, "overall: {}", mark(self.passes()))
    }
}

/// The figures of `output` against `person` (the unfiltered retarget), both on the same
/// times; `None` with fewer than two frames or no time between them.
pub fn compare(
    output: &[(f64, [f32; PEPPER_JOINTS])],
    person: &[(f64, [f32; PEPPER_JOINTS])],
) -> Option<MotionReport> {
    let n = output.len().min(person.len());
    if n < 2 {
        return None;
    }
    let span = output[n - 1].0 - output[0].0;
    if span.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    let rate_hz = (n - 1) as f64 / span;
    let column = |poses: &[(f64, [f32; PEPPER_JOINTS])], j: PepperJoint| -> Vec<f64> {
        poses[..n]
            .iter()
            .map(|(_, p)| p[j.index()] as f64)
            .collect()
    };
    let times: Vec<f64> = output[..n].iter().map(|(t, _)| *t).collect();
    let speeds = ARM_JOINTS
        .iter()
        .map(|&joint| SpeedFigure {
            joint,
            p99: percentile(&speeds(&times, &column(output, joint)), 0.99),
            limit: joint.limit().max_velocity as f64,
        })
        .collect();
    let max_lag = (LAG_SEARCH_S * rate_hz).round() as isize;
    let gestures = GESTURE_JOINTS
        .iter()
        .map(|&joint| {
            let reference =
                zero_phase_lowpass(&column(person, joint), rate_hz, REFERENCE_CUTOFF_HZ);
            let signal = column(output, joint);
            let (lag, correlation) = best_lag(&reference, &signal, max_lag);
            GestureFigure {
                joint,
                correlation,
                lag_s: lag as f64 / rate_hz,
                spread_kept: std_dev(&signal) / std_dev(&reference),
            }
        })
        .collect();
    Some(MotionReport {
        frames: n,
        rate_hz,
        speeds,
        gestures,
    })
}

/// The delay (s) of `output` behind `reference` at each crossing of the reference's mean
/// level: from where the reference crosses it (linearly interpolated) to where the
/// output next crosses it in the same direction. What a filter's lag is to a person
/// watching the robot gesture.
pub fn crossing_delays(times: &[f64], reference: &[f64], output: &[f64]) -> Vec<f64> {
    let n = times.len().min(reference.len()).min(output.len());
    let level = mean(&reference[..n]);
    let crossings = |v: &[f64]| -> Vec<(f64, bool)> {
        (1..n)
            .filter_map(|i| {
                let (a, b) = (v[i - 1] - level, v[i] - level);
                if (a < 0.0) == (b < 0.0) || a == b {
                    return None;
                }
                let u = a / (a - b);
                Some((times[i - 1] + u * (times[i] - times[i - 1]), b > a))
            })
            .collect()
    };
    let out = crossings(&output[..n]);
    crossings(&reference[..n])
        .into_iter()
        .filter_map(|(t, rising)| {
            out.iter()
                .find(|(to, r)| *to >= t && *r == rising)
                .map(|(to, _)| to - t)
        })
        .collect()
}

/// |dq/dt| between consecutive samples (pairs with no time between them are skipped).
pub fn speeds(times: &[f64], values: &[f64]) -> Vec<f64> {
    times
        .windows(2)
        .zip(values.windows(2))
        .filter(|(t, _)| t[1] > t[0])
        .map(|(t, v)| ((v[1] - v[0]) / (t[1] - t[0])).abs())
        .collect()
}

/// The `q` quantile (0..1) by nearest rank; 0 for no values.
pub fn percentile(values: &[f64], q: f64) -> f64 {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    let rank = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len());
    v[rank - 1]
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// Population standard deviation.
pub fn std_dev(v: &[f64]) -> f64 {
    let m = mean(v);
    (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / v.len().max(1) as f64).sqrt()
}

/// Pearson correlation; 0 when either side does not vary.
pub fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let (ma, mb) = (mean(a), mean(b));
    let (mut ab, mut aa, mut bb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        ab += (x - ma) * (y - mb);
        aa += (x - ma) * (x - ma);
        bb += (y - mb) * (y - mb);
    }
    if aa <= 0.0 || bb <= 0.0 {
        0.0
    } else {
        ab / (aa * bb).sqrt()
    }
}

/// The lag (samples, positive: `signal` late) in `-max_lag..=max_lag` where `signal`
/// correlates best with `reference`, and that correlation (over the overlap).
pub fn best_lag(reference: &[f64], signal: &[f64], max_lag: isize) -> (isize, f64) {
    let n = reference.len().min(signal.len()) as isize;
    let mut best = (0, f64::NEG_INFINITY);
    for lag in -max_lag..=max_lag {
        // reference[i] against signal[i + lag].
        let (from, to) = ((-lag).max(0), (n - lag).min(n));
        if to - from < 2 {
            continue;
        }
        let r = correlation(
            &reference[from as usize..to as usize],
            &signal[(from + lag) as usize..(to + lag) as usize],
        );
        if r > best.1 {
            best = (lag, r);
        }
    }
    best
}

/// Second-order Butterworth low-pass run forward then backward (no delay), the ends
/// padded with their own values so the filter starts at rest.
pub fn zero_phase_lowpass(values: &[f64], rate_hz: f64, cutoff_hz: f64) -> Vec<f64> {
    if values.is_empty() || !(cutoff_hz > 0.0 && cutoff_hz < rate_hz / 2.0) {
        return values.to_vec();
    }
    // Bilinear-transform coefficients (RBJ cookbook, Q = 1/sqrt 2).
    let w = 2.0 * std::f64::consts::PI * cutoff_hz / rate_hz;
    let alpha = w.sin() / std::f64::consts::SQRT_2;
    let a0 = 1.0 + alpha;
    let b0 = (1.0 - w.cos()) / 2.0 / a0;
    let (b1, b2) = (2.0 * b0, b0);
    let (a1, a2) = (-2.0 * w.cos() / a0, (1.0 - alpha) / a0);
    let pad = ((3.0 * rate_hz / cutoff_hz).ceil() as usize).max(1);
    let (first, last) = (values[0], values[values.len() - 1]);
    let mut x: Vec<f64> = std::iter::repeat_n(first, pad)
        .chain(values.iter().copied())
        .chain(std::iter::repeat_n(last, pad))
        .collect();
    let pass = |x: &mut [f64]| {
        let (mut x1, mut x2, mut y1, mut y2) = (x[0], x[0], x[0], x[0]);
        for v in x.iter_mut() {
            let y = b0 * *v + b1 * x1 + b2 * x2 - a1 * y1 - a2 * y2;
            (x2, x1, y2, y1) = (x1, *v, y1, y);
            *v = y;
        }
    };
    pass(&mut x);
    x.reverse();
    pass(&mut x);
    x.reverse();
    x[pad..pad + values.len()].to_vec()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_low_pass_keeps_slow_motion_in_phase_and_removes_jitter() {
        let rate = 30.0;
        let slow: Vec<f64> = (0..300)
            .map(|i| (i as f64 / rate * 0.5 * std::f64::consts::TAU).sin())
            .collect();
        let noisy: Vec<f64> = slow
            .iter()
            .enumerate()
            .map(|(i, v)| v + if i % 2 == 0 { 0.3 } else { -0.3 })
            .collect();
        let y = zero_phase_lowpass(&noisy, rate, 2.0);
        let worst = y
            .iter()
            .zip(&slow)
            .skip(30)
            .take(240)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(worst < 0.05, "{worst}");
        assert_eq!(best_lag(&slow, &y, 15).0, 0, "no delay");
    }

    #[test]
    fn a_delayed_copy_is_found_at_its_lag() {
        let a: Vec<f64> = (0..200)
            .map(|i| (i as f64 * 0.1).sin() + (i as f64 * 0.37).cos())
            .collect();
        let late: Vec<f64> = (0..200)
            .map(|i| if i >= 3 { a[i - 3] } else { a[0] })
            .collect();
        let (lag, r) = best_lag(&a, &late, 10);
        assert_eq!(lag, 3);
        assert!(r > 0.99, "{r}");
        assert!((correlation(&a, &a) - 1.0).abs() < 1e-12);
        assert_eq!(correlation(&a, &[1.0; 200]), 0.0);
    }

    #[test]
    fn crossing_delays_measure_a_known_lag() {
        let times: Vec<f64> = (0..300).map(|i| i as f64 / 30.0).collect();
        let wave = |t: f64| (t * std::f64::consts::TAU).sin();
        let reference: Vec<f64> = times.iter().map(|&t| wave(t)).collect();
        let late: Vec<f64> = times.iter().map(|&t| wave(t - 0.1)).collect();
        let d = crossing_delays(&times, &reference, &late);
        assert!(d.len() >= 18, "{}", d.len());
        assert!(d.iter().all(|x| (x - 0.1).abs() < 0.01), "{d:?}");
    }

    #[test]
    fn speeds_and_percentiles() {
        let s = speeds(&[0.0, 0.5, 1.0, 1.0], &[0.0, 1.0, 0.0, 5.0]);
        assert_eq!(s, vec![2.0, 2.0]);
        assert_eq!(percentile(&[3.0, 1.0, 2.0, 4.0], 0.5), 2.0);
        assert_eq!(
            percentile(&(1..=100).map(f64::from).collect::<Vec<_>>(), 0.99),
            99.0
        );
        assert_eq!(percentile(&[], 0.99), 0.0);
    }
}
