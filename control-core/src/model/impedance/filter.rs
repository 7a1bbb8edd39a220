//! A zero-phase low-pass filter: a second-order Butterworth section run forward and then
//! backward over the record (`filtfilt`), so it delays nothing and its magnitude response is
//! the Butterworth's squared, `1 / (1 + (f/f_c)^4)`.
//!
//! Why it matters for the impedance estimate (SPEC §3.8): eq. 2 is linear and time-invariant,
//! and so is this filter, so filtering position *and* force with it leaves eq. 2 true for the
//! filtered signals — the noise of twice-differentiated encoder data goes, the estimate keeps
//! no bias. Filtering the position only attenuates its fast part (the acceleration) against a
//! force that kept it, and biases M, B and K (a test shows it).

use std::f64::consts::{PI, SQRT_2};

/// A second-order Butterworth low-pass section (bilinear transform, pre-warped at `f_c`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Butterworth2 {
    b: [f64; 3],
    a: [f64; 2],
}

impl Butterworth2 {
    /// The section for cutoff `cutoff_hz` at sampling rate `rate_hz`; `None` unless
    /// `0 < cutoff_hz < rate_hz / 2`.
    #[must_use]
    pub fn new(cutoff_hz: f64, rate_hz: f64) -> Option<Self> {
        if cutoff_hz.is_nan() || cutoff_hz <= 0.0 || !rate_hz.is_finite() || cutoff_hz >= rate_hz / 2.0 {
            return None;
        }
        let k = (PI * cutoff_hz / rate_hz).tan();
        let norm = 1.0 / (1.0 + SQRT_2 * k + k * k);
        let b0 = k * k * norm;
        Some(Self { b: [b0, 2.0 * b0, b0], a: [2.0 * (k * k - 1.0) * norm, (1.0 - SQRT_2 * k + k * k) * norm] })
    }

    /// Runs the section over `x` in place, its state started as if `x[0]` had always been the
    /// input (the DC gain is 1, so a constant passes unchanged from the first sample).
    fn run(&self, x: &mut [f64]) {
        let Some(&first) = x.first() else { return };
        let (mut x1, mut x2, mut y1, mut y2) = (first, first, first, first);
        for v in x.iter_mut() {
            let x0 = *v;
            let y0 = self.b[0] * x0 + self.b[1] * x1 + self.b[2] * x2 - self.a[0] * y1 - self.a[1] * y2;
            (x2, x1, y2, y1) = (x1, x0, y1, y0);
            *v = y0;
        }
    }

    /// The record filtered forward and backward (zero phase). The ends are padded with the
    /// record reflected about its end values (odd reflection, as `scipy.signal.filtfilt`
    /// does), `pad` samples each, so that the start-up transients fall in the padding.
    #[must_use]
    pub fn filtfilt(&self, x: &[f64], pad: usize) -> Vec<f64> {
        let n = x.len();
        if n < 2 {
            return x.to_vec();
        }
        let pad = pad.min(n - 1);
        let mut ext = Vec::with_capacity(n + 2 * pad);
        ext.extend((1..=pad).rev().map(|i| 2.0 * x[0] - x[i]));
        ext.extend_from_slice(x);
        ext.extend((1..=pad).map(|i| 2.0 * x[n - 1] - x[n - 1 - i]));
        self.run(&mut ext);
        ext.reverse();
        self.run(&mut ext);
        ext.reverse();
        ext[pad..pad + n].to_vec()
    }
}

/// Central differences of `x` sampled every `dt` s (one-sided at the ends).
#[must_use]
pub fn derivative(x: &[f64], dt: f64) -> Vec<f64> {
    let n = x.len();
    if n < 2 {
        return vec![0.0; n];
    }
    (0..n)
        .map(|i| match i {
            0 => (x[1] - x[0]) / dt,
            i if i == n - 1 => (x[n - 1] - x[n - 2]) / dt,
            i => (x[i + 1] - x[i - 1]) / (2.0 * dt),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_coefficients_are_the_textbook_ones() {
        // f_c = f_s / 4: K = tan(π/4) = 1, norm = 1 / (2 + √2):
        // b = (1, 2, 1) / (2 + √2), a1 = 0, a2 = (2 − √2) / (2 + √2).
        let f = Butterworth2::new(250.0, 1000.0).expect("filter");
        let norm = 1.0 / (2.0 + SQRT_2);
        assert!((f.b[0] - norm).abs() < 1e-15 && (f.b[1] - 2.0 * norm).abs() < 1e-15);
        assert!(f.a[0].abs() < 1e-15);
        assert!((f.a[1] - (2.0 - SQRT_2) * norm).abs() < 1e-15);
        assert!(Butterworth2::new(500.0, 1000.0).is_none() && Butterworth2::new(0.0, 1000.0).is_none());
    }

    #[test]
    fn zero_phase_and_the_squared_butterworth_gain() {
        // A 10 Hz sine through a 20 Hz filtfilt at 1 kHz: gain 1/(1 + (1/2)^4) = 16/17, no delay.
        let f = Butterworth2::new(20.0, 1000.0).expect("filter");
        let x: Vec<f64> = (0..4000).map(|i| (2.0 * PI * 10.0 * f64::from(i) / 1000.0).sin()).collect();
        let y = f.filtfilt(&x, 300);
        let (mut xy, mut xx, mut qy) = (0.0, 0.0, 0.0);
        for i in 1000..3000 {
            let q = (2.0 * PI * 10.0 * f64::from(i as u32) / 1000.0).cos();
            xy += x[i] * y[i];
            xx += x[i] * x[i];
            qy += q * y[i];
        }
        assert!((xy / xx - 16.0 / 17.0).abs() < 1e-3, "{}", xy / xx);
        assert!((qy / xx).abs() < 1e-3, "no quadrature part: no phase shift");
        // A constant and a ramp pass unchanged, also at the ends (the odd reflection).
        let ramp: Vec<f64> = (0..500).map(|i| 0.1 + 0.002 * f64::from(i)).collect();
        let out = f.filtfilt(&ramp, 150);
        assert!(ramp.iter().zip(&out).all(|(a, b)| (a - b).abs() < 1e-6));
    }

    #[test]
    fn central_differences_of_a_parabola_are_exact() {
        let x: Vec<f64> = (0..5).map(|i| f64::from(i * i)).collect();
        assert_eq!(derivative(&x, 1.0), vec![1.0, 2.0, 4.0, 6.0, 7.0]);
    }
}
