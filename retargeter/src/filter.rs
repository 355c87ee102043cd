//! The retargeter's motion filters, per joint: soft limits, then a One Euro filter
//! (Casiez, Roussel, Vogel, CHI 2012: a low-pass whose cut-off rises with speed, so
//! jitter at rest is removed and fast motion keeps little lag), then a speed cap. Pure
//! functions of values and time steps.

use crate::config::SmoothingConfig;

/// One filtered signal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OneEuro {
    value: f64,
    derivative: f64,
    initialised: bool,
}

fn smoothing_factor(cutoff_hz: f64, dt: f64) -> f64 {
    let tau = 1.0 / (2.0 * std::f64::consts::PI * cutoff_hz.max(1e-6));
    1.0 / (1.0 + tau / dt)
}

impl Default for OneEuro {
    fn default() -> Self {
        Self::new()
    }
}

impl OneEuro {
    pub const fn new() -> Self {
        Self {
            value: 0.0,
            derivative: 0.0,
            initialised: false,
        }
    }

    /// Filters `x` sampled `dt` seconds after the previous sample.
    pub fn filter(&mut self, x: f64, dt: f64, cfg: &SmoothingConfig) -> f64 {
        let usable_dt = dt > 0.0 && dt.is_finite();
        if !self.initialised || !usable_dt || !x.is_finite() {
            if x.is_finite() {
                self.value = x;
                self.derivative = 0.0;
                self.initialised = true;
            }
            return self.value;
        }
        let dx = (x - self.value) / dt;
        let a_d = smoothing_factor(cfg.derivative_cutoff_hz as f64, dt);
        self.derivative += a_d * (dx - self.derivative);
        let cutoff = cfg.min_cutoff_hz as f64 + cfg.beta as f64 * self.derivative.abs();
        let a = smoothing_factor(cutoff, dt);
        self.value += a * (x - self.value);
        self.value
    }
}

/// Eases `x` into `[lower, upper]`: unchanged up to `margin` from a limit, then an
/// exponential approach with slope 1 where it starts and the limit as its asymptote, so
/// the joint slows into the end of its range and a person moving past it still moves it
/// a little (a clamp would hold it flat, then let go with a kink). NaN stays NaN.
pub fn soft_limit(x: f64, lower: f64, upper: f64, margin: f64) -> f64 {
    let m = margin.min((upper - lower) / 2.0);
    if x.is_nan() || m.is_nan() || m <= 0.0 {
        return x.clamp(lower, upper);
    }
    let (low_knee, high_knee) = (lower + m, upper - m);
    if x > high_knee {
        upper - m * (-(x - high_knee) / m).exp()
    } else if x < low_knee {
        lower + m * (-(low_knee - x) / m).exp()
    } else {
        x
    }
}

/// One joint's filter chain: One Euro, then at most `max_speed` (rad/s) from the last
/// output. The first sample passes unchanged (nothing to be continuous with).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointFilter {
    euro: OneEuro,
    last: Option<f64>,
}

impl JointFilter {
    pub const fn new() -> Self {
        Self {
            euro: OneEuro::new(),
            last: None,
        }
    }

    /// Filters `x`, sampled `dt` seconds after the previous sample.
    pub fn filter(&mut self, x: f64, dt: f64, max_speed: f64, cfg: &SmoothingConfig) -> f64 {
        let smooth = self.euro.filter(x, dt, cfg);
        let out = match self.last {
            Some(last) if dt.is_finite() && dt > 0.0 && max_speed > 0.0 => {
                let step = max_speed * dt;
                smooth.clamp(last - step, last + step)
            }
            _ => smooth,
        };
        if out.is_finite() {
            self.last = Some(out);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn soft_limits_are_smooth_never_reached_and_still_move() {
        let (lo, hi, m) = (-1.0, 1.0, 0.1);
        assert_eq!(soft_limit(0.5, lo, hi, m), 0.5);
        assert_eq!(soft_limit(0.9, lo, hi, m), 0.9);
        // Slope 1 at the knee: continuous value and derivative.
        let d = (soft_limit(0.9 + 1e-6, lo, hi, m) - soft_limit(0.9, lo, hi, m)) / 1e-6;
        assert!((d - 1.0).abs() < 1e-3, "{d}");
        let (at, past) = (soft_limit(1.0, lo, hi, m), soft_limit(1.2, lo, hi, m));
        assert!(at < hi && past < hi && past > at, "{at} {past}");
        assert!(
            (soft_limit(-1.2, lo, hi, m) + past).abs() < 1e-12,
            "symmetric"
        );
        assert!(soft_limit(f64::NAN, lo, hi, m).is_nan());
        assert_eq!(soft_limit(5.0, lo, hi, 0.0), hi, "no margin: a clamp");
    }

    #[test]
    fn the_speed_cap_bounds_every_step_but_not_the_first() {
        let cfg = SmoothingConfig {
            beta: 1e3,
            ..Default::default()
        };
        let mut f = JointFilter::new();
        assert_eq!(f.filter(1.0, 0.1, 2.0, &cfg), 1.0);
        let mut last = 1.0;
        for i in 0..20 {
            let x = if i % 2 == 0 { -1.0 } else { 3.0 };
            let y = f.filter(x, 0.1, 2.0, &cfg);
            assert!((y - last).abs() <= 0.2 + 1e-12, "{last} -> {y}");
            last = y;
        }
    }

    #[test]
    fn removes_jitter_and_follows_a_step() {
        let cfg = SmoothingConfig {
            enabled: true,
            ..Default::default()
        };
        let mut f = OneEuro::new();
        let mut worst: f64 = 0.0;
        for i in 0..300 {
            let noisy = 0.5 + if i % 2 == 0 { 0.02 } else { -0.02 };
            let y = f.filter(noisy, 1.0 / 30.0, &cfg);
            if i > 100 {
                worst = worst.max((y - 0.5).abs());
            }
        }
        assert!(worst < 0.01, "jitter left: {worst}");
        for _ in 0..90 {
            f.filter(1.5, 1.0 / 30.0, &cfg);
        }
        assert!((f.filter(1.5, 1.0 / 30.0, &cfg) - 1.5).abs() < 0.02);
    }
}
