//! The one first-order low-pass of control-core, and its one discretisation, used by every
//! filter: the controller's tip velocity, handle force, command velocity and load velocity,
//! identify's tip position and speed, and the safety supervisor's valve model.
//!
//! Discretisation: the exact step of the lag `τ ẏ = x − y` over `dt` with the input held over
//! the step (zero-order hold), `y ← y + α (x − y)` with `α = 1 − e^(−dt/τ)`, `τ = 1 / (2π f_c)`.
//! It is exact for any step, so a filter over frames that come at uneven times (a missed tick,
//! a late frame, a stall) has the same cut-off in seconds whatever the steps: one step of 8 ms
//! does what eight of 1 ms do. (The forward step `α = dt/τ` overshoots on long steps, the
//! backward one `α = dt/(dt + τ)` lags: on identify's 8 ms frame gaps of a loaded machine the
//! backward one made a 10 Hz filter settle like a 7 Hz one.)

use std::ops::{Add, Mul, Sub};

/// The gain of one step of `dt_secs` of a first-order lag of rate `rate_per_sec` (`1/τ`):
/// `1 − e^(−dt/τ)`, in `[0, 1)` for any step that is not negative.
#[must_use]
pub fn lag_gain(rate_per_sec: f64, dt_secs: f64) -> f64 {
    -(-rate_per_sec * dt_secs).exp_m1()
}

/// [`lag_gain`] for a step that is usually the same as the one before: the exponential is
/// worked out again only when the rate or the step changes (a tick of a steady loop costs a
/// comparison, not an `exp`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LagGain {
    rate_per_sec: f64,
    dt_secs: f64,
    gain: f64,
}

impl LagGain {
    /// A gain for a lag of rate `rate_per_sec` (`1/τ`), worked out at the first step.
    #[must_use]
    pub const fn new(rate_per_sec: f64) -> Self {
        Self { rate_per_sec, dt_secs: f64::NAN, gain: 0.0 }
    }

    /// [`lag_gain`]`(rate, dt_secs)`, the same to the bit.
    pub fn of(&mut self, dt_secs: f64) -> f64 {
        // NaN (the start, or a NaN step) never equals: the gain is worked out afresh.
        if dt_secs.to_bits() != self.dt_secs.to_bits() || self.dt_secs.is_nan() {
            self.dt_secs = dt_secs;
            self.gain = lag_gain(self.rate_per_sec, dt_secs);
        }
        self.gain
    }

    /// The rate, 1/s.
    #[must_use]
    pub const fn rate_per_sec(&self) -> f64 {
        self.rate_per_sec
    }

    /// Changes the rate from the next step on.
    pub const fn set_rate_per_sec(&mut self, rate_per_sec: f64) {
        *self = Self::new(rate_per_sec);
    }
}

/// A first-order low-pass filter of `T` (`f64`, `Vec2`, …) at a cut-off frequency, stepped with
/// an explicit `dt_secs`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LowPass<T> {
    cutoff_hz: f64,
    gain: LagGain,
    value: T,
}

impl<T> LowPass<T>
where
    T: Copy + Add<Output = T> + Sub<Output = T> + Mul<f64, Output = T>,
{
    /// A filter at `cutoff_hz` whose output starts at `initial`.
    #[must_use]
    pub const fn new(cutoff_hz: f64, initial: T) -> Self {
        Self { cutoff_hz, gain: LagGain::new(std::f64::consts::TAU * cutoff_hz), value: initial }
    }

    /// The gain of one step of `dt_secs` at `cutoff_hz`: `1 − e^(−2π f_c dt)`.
    #[must_use]
    pub fn gain(cutoff_hz: f64, dt_secs: f64) -> f64 {
        lag_gain(std::f64::consts::TAU * cutoff_hz, dt_secs)
    }

    /// Steps the filter by `dt_secs` toward `input`; returns the new output.
    pub fn update(&mut self, input: T, dt_secs: f64) -> T {
        let alpha = self.gain.of(dt_secs);
        self.value = self.value + (input - self.value) * alpha;
        self.value
    }

    /// The present output.
    #[must_use]
    pub const fn value(&self) -> T {
        self.value
    }

    /// Sets the output to `value` (the filter forgets its past).
    pub const fn reset(&mut self, value: T) {
        self.value = value;
    }

    /// The cut-off frequency, Hz.
    #[must_use]
    pub const fn cutoff_hz(&self) -> f64 {
        self.cutoff_hz
    }

    /// Changes the cut-off frequency from the next step on, Hz.
    pub const fn set_cutoff_hz(&mut self, cutoff_hz: f64) {
        self.cutoff_hz = cutoff_hz;
        self.gain.set_rate_per_sec(std::f64::consts::TAU * cutoff_hz);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::math::Vec2;

    /// A cut-off whose time constant is 1 s.
    const ONE_SECOND_HZ: f64 = 1.0 / std::f64::consts::TAU;

    #[test]
    fn the_gain_is_that_of_the_exact_lag() {
        // τ = 1 s: a step of ln 2 s halves the distance to the input, one of ln 4 s quarters it.
        assert!((LowPass::<f64>::gain(ONE_SECOND_HZ, std::f64::consts::LN_2) - 0.5).abs() < 1e-15);
        assert!((LowPass::<f64>::gain(ONE_SECOND_HZ, 2.0 * std::f64::consts::LN_2) - 0.75).abs() < 1e-15);
        // Small steps: the gain tends to dt/τ; never past the input however long the step.
        assert!((lag_gain(1.0, 1e-6) - 1e-6).abs() < 1e-12);
        let g = LowPass::<f64>::gain(30.0, 10.0);
        assert!(g > 0.99 && g <= 1.0, "{g}");
        assert!(lag_gain(50.0, 0.0).abs() < f64::EPSILON);
    }

    #[test]
    fn a_step_input_follows_the_continuous_response_at_every_sample() {
        // y(t) = 1 − e^(−t/τ) for a unit step from 0, τ = 1 s, sampled every 0.3 s.
        let mut lp = LowPass::new(ONE_SECOND_HZ, 0.0);
        for n in 1..=10 {
            let y = lp.update(1.0, 0.3);
            let t = 0.3 * f64::from(n);
            assert!((y - (1.0 - (-t).exp())).abs() < 1e-12, "step {n}: {y}");
        }
    }

    #[test]
    fn one_long_step_does_what_many_short_ones_do() {
        // What identify relies on when frames come late: uneven steps, the same filter.
        let (mut long, mut short) = (LowPass::new(10.0, 0.0), LowPass::new(10.0, 0.0));
        long.update(1.0, 0.008);
        for _ in 0..8 {
            short.update(1.0, 0.001);
        }
        assert!((long.value() - short.value()).abs() < 1e-12, "{} vs {}", long.value(), short.value());
    }

    #[test]
    fn the_kept_gain_is_the_gain_of_every_step() {
        // Steps as a loaded loop sees them: the same one again and again, then others.
        let mut kept = LagGain::new(50.0);
        for dt in [0.001, 0.001, 0.001, 0.008, 0.001, 0.0, 0.25, 0.25, 0.001] {
            assert_eq!(kept.of(dt).to_bits(), lag_gain(50.0, dt).to_bits(), "dt {dt}");
        }
        kept.set_rate_per_sec(10.0);
        assert_eq!(kept.of(0.001).to_bits(), lag_gain(10.0, 0.001).to_bits(), "after a new rate");
        assert!((kept.rate_per_sec() - 10.0).abs() < f64::EPSILON);
        // A filter whose cut-off changes mid-run takes the new gain at once.
        let (mut changed, mut fresh) = (LowPass::new(5.0, 0.0), LowPass::new(20.0, 0.0));
        changed.update(1.0, 0.001);
        changed.reset(0.0);
        changed.set_cutoff_hz(20.0);
        assert_eq!(changed.update(1.0, 0.001).to_bits(), fresh.update(1.0, 0.001).to_bits());
    }

    #[test]
    fn vectors_are_filtered_componentwise_and_a_reset_forgets() {
        let mut lp = LowPass::new(ONE_SECOND_HZ, Vec2::zeros());
        let y = lp.update(Vec2::new(2.0, -4.0), std::f64::consts::LN_2);
        assert!((y.x - 1.0).abs() < 1e-12 && (y.y + 2.0).abs() < 1e-12, "{y:?}");
        lp.reset(Vec2::new(5.0, 5.0));
        assert_eq!(lp.value(), Vec2::new(5.0, 5.0));
        lp.set_cutoff_hz(10.0);
        assert!((lp.cutoff_hz() - 10.0).abs() < f64::EPSILON);
    }
}
