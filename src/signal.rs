//! Signal processing of marker trajectories: the zero-lag Butterworth low-pass that gait labs
//! apply before IK (Vicon Nexus' "Butterworth, zero lag", OpenSim users' `filtfilt`).
//!
//! The filter is a 2nd-order digital Butterworth low-pass (bilinear transform with the cut-off
//! prewarped) run forwards and then backwards, as SciPy's `filtfilt(b, a, x)` runs it: each
//! end is extended by an odd reflection of 9 samples (`3 · max(len(a), len(b))`), the filter
//! starts from its steady state for the first sample (`lfilter_zi`), and the padding is cut
//! off again. The result has no phase lag and the squared magnitude of the 2nd-order filter,
//! `|H(f)|² = 1 / (1 + (tan(πf/fs) / tan(πfc/fs))⁴)`: a 4th-order response, −6 dB at the
//! cut-off. (No cut-off correction for the double pass is applied, as in `filtfilt`.)
//!
//! Gaps are respected: every run of consecutive samples present is filtered on its own and the
//! missing samples stay missing (nothing is interpolated). A run shorter than 10 samples gets a
//! shorter reflection (`len − 1`); a single sample is left as it is.
//!
//! ```
//! use anatomik::signal::{LowPass, filtfilt};
//! let f = LowPass::new(6.0, 100.0).unwrap();
//! // At 6 Hz and 100 Hz: a 1 Hz sine keeps 99.9 % of its amplitude, a 20 Hz one 0.5 %.
//! let x: Vec<f64> = (0..1000).map(|i| (2.0 * std::f64::consts::PI * 20.0 * i as f64 / 100.0).sin()).collect();
//! let y = filtfilt(&f, &x);
//! assert!(y[500].abs() < 0.01);
//! ```

use serde::Serialize;

use crate::io::MarkerTrajectories;
use crate::math::Real;

/// Why a filter cannot be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum FilterError {
    /// The cut-off is not positive, or not below the Nyquist frequency.
    #[error("cut-off {cutoff_hz} Hz: it must be above 0 and below half the sampling rate ({} Hz)", rate_hz / 2.0)]
    Cutoff {
        /// The cut-off asked for (Hz).
        cutoff_hz: Real,
        /// The sampling rate (Hz).
        rate_hz: Real,
    },
}

/// A 2nd-order Butterworth low-pass: `a0 = 1`, `b` and `a` as SciPy's `butter(2, fc / (fs/2))`
/// gives them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LowPass {
    /// Cut-off (Hz).
    pub cutoff_hz: Real,
    /// Sampling rate (Hz).
    pub rate_hz: Real,
    /// Numerator `b0, b1, b2`.
    pub b: [Real; 3],
    /// Denominator `1, a1, a2`.
    pub a: [Real; 3],
}

impl LowPass {
    /// Designs the filter.
    ///
    /// # Errors
    /// [`FilterError::Cutoff`] unless `0 < cutoff_hz < rate_hz / 2`.
    pub fn new(cutoff_hz: Real, rate_hz: Real) -> Result<LowPass, FilterError> {
        if !(cutoff_hz > 0.0 && rate_hz.is_finite() && cutoff_hz < rate_hz / 2.0) {
            return Err(FilterError::Cutoff { cutoff_hz, rate_hz });
        }
        // Bilinear transform of 1 / (s² + √2 s + 1) at the prewarped cut-off k = tan(π fc / fs).
        let k = (std::f64::consts::PI * cutoff_hz / rate_hz).tan();
        let k2 = k * k;
        let n = 1.0 + std::f64::consts::SQRT_2 * k + k2;
        let b0 = k2 / n;
        Ok(LowPass {
            cutoff_hz,
            rate_hz,
            b: [b0, 2.0 * b0, b0],
            a: [
                1.0,
                2.0 * (k2 - 1.0) / n,
                (1.0 - std::f64::consts::SQRT_2 * k + k2) / n,
            ],
        })
    }

    /// The zero-lag filter's gain at `f` Hz: `|H(f)|²` of the 2nd-order filter.
    pub fn zero_lag_gain(&self, f: Real) -> Real {
        let pi = std::f64::consts::PI;
        let r = (pi * f / self.rate_hz).tan() / (pi * self.cutoff_hz / self.rate_hz).tan();
        1.0 / (1.0 + r.powi(4))
    }

    /// The steady-state internal state for a unit input (SciPy's `lfilter_zi`), for the
    /// transposed direct form 2.
    fn zi(&self) -> [Real; 2] {
        let [b0, b1, b2] = self.b;
        let [_, a1, a2] = self.a;
        let (c0, c1) = (b1 - a1 * b0, b2 - a2 * b0);
        let z0 = (c0 + c1) / (1.0 + a1 + a2);
        [z0, c1 - a2 * z0]
    }

    /// Runs the filter over `x` in place from the state `z` (transposed direct form 2).
    fn run(&self, x: &mut [Real], mut z: [Real; 2]) {
        let [b0, b1, b2] = self.b;
        let [_, a1, a2] = self.a;
        for v in x.iter_mut() {
            let y = b0 * *v + z[0];
            z[0] = b1 * *v - a1 * y + z[1];
            z[1] = b2 * *v - a2 * y;
            *v = y;
        }
    }
}

/// The zero-lag (forward-backward) filtering of `x`, as SciPy's `filtfilt(b, a, x)` with its
/// default odd padding of 9 samples (shorter for shorter signals; see the module notes). `x`
/// must have no NaN: [`lowpass_trajectories`] cuts trajectories at their gaps.
pub fn filtfilt(f: &LowPass, x: &[Real]) -> Vec<Real> {
    let n = x.len();
    if n < 2 {
        return x.to_vec();
    }
    let pad = 9.min(n - 1);
    let mut ext = Vec::with_capacity(n + 2 * pad);
    ext.extend((1..=pad).rev().map(|i| 2.0 * x[0] - x[i]));
    ext.extend_from_slice(x);
    ext.extend((1..=pad).map(|i| 2.0 * x[n - 1] - x[n - 1 - i]));
    let zi = f.zi();
    let x0 = ext[0];
    f.run(&mut ext, [zi[0] * x0, zi[1] * x0]);
    ext.reverse();
    let y0 = ext[0];
    f.run(&mut ext, [zi[0] * y0, zi[1] * y0]);
    ext.reverse();
    ext[pad..pad + n].to_vec()
}

/// What [`lowpass_trajectories`] did: recorded in the trial summary.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FilterReport {
    /// `"butterworth zero-lag"`.
    pub kind: &'static str,
    /// The order of the zero-lag response (2nd-order filter run twice: 4).
    pub order: u32,
    /// Cut-off (Hz).
    pub cutoff_hz: Real,
    /// Runs of consecutive present samples filtered (over every point and axis).
    pub runs: usize,
    /// Runs shorter than 10 samples, filtered with a shorter reflection (or, of one sample,
    /// left as they are).
    pub short_runs: usize,
    /// Samples filtered (point × frame).
    pub samples: usize,
}

/// Filters every marker (not model outputs) of `traj` in place, each gap-free run on its own;
/// missing samples stay missing.
///
/// # Errors
/// [`FilterError::Cutoff`] unless the cut-off is below half the trial's rate.
pub fn lowpass_trajectories(
    traj: &mut MarkerTrajectories,
    cutoff_hz: Real,
) -> Result<FilterReport, FilterError> {
    let f = LowPass::new(cutoff_hz, traj.rate_hz)?;
    let (np, nf) = (traj.num_points(), traj.num_samples());
    let mut report = FilterReport {
        kind: "butterworth zero-lag",
        order: 4,
        cutoff_hz,
        runs: 0,
        short_runs: 0,
        samples: 0,
    };
    let mut buf = Vec::new();
    for p in 0..np {
        if traj
            .kinds
            .get(p)
            .is_some_and(|k| *k != crate::io::PointKind::Marker)
        {
            continue;
        }
        let present =
            |pos: &[crate::math::Vec3], f: usize| pos[f * np + p].iter().all(|c| c.is_finite());
        let mut f0 = 0;
        while f0 < nf {
            if !present(&traj.positions, f0) {
                f0 += 1;
                continue;
            }
            let mut f1 = f0;
            while f1 < nf && present(&traj.positions, f1) {
                f1 += 1;
            }
            report.runs += 1;
            report.short_runs += usize::from(f1 - f0 < 10);
            report.samples += f1 - f0;
            for axis in 0..3 {
                buf.clear();
                buf.extend((f0..f1).map(|f| traj.positions[f * np + p][axis]));
                for (k, v) in filtfilt(&f, &buf).into_iter().enumerate() {
                    traj.positions[(f0 + k) * np + p][axis] = v;
                }
            }
            f0 = f1;
        }
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coefficients_match_scipy_butter() {
        // scipy.signal.butter(2, 6 / 50): b = [0.02785977, 0.05571953, 0.02785977],
        // a = [1, -1.47548044, 0.58691951] (printed to 8 digits).
        let f = LowPass::new(6.0, 100.0).unwrap();
        for (x, e) in f.b.iter().zip([0.02785977, 0.05571953, 0.02785977]) {
            assert!((x - e).abs() < 5e-9, "{x} vs {e}");
        }
        for (x, e) in f.a.iter().zip([1.0, -1.47548044, 0.58691951]) {
            assert!((x - e).abs() < 5e-9, "{x} vs {e}");
        }
        assert!(LowPass::new(50.0, 100.0).is_err() && LowPass::new(0.0, 100.0).is_err());
    }

    #[test]
    fn a_constant_passes_unchanged() {
        let f = LowPass::new(6.0, 100.0).unwrap();
        let c = filtfilt(&f, &[3.0; 40]);
        assert!(c.iter().all(|v| (v - 3.0).abs() < 1e-12));
    }
}
