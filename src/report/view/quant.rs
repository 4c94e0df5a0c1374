//! The view's quantisation: positions as `int16` steps from a per-trial origin, orientations as
//! `int16` unit-quaternion components, errors as `uint16` tenths of a millimetre.
//!
//! Error bounds (docs/view.md § Quantisation): a position is off by at most half a step per
//! coordinate (`step_m / 2`, 0.5 mm with the default 1 mm step); a quaternion component by at
//! most 1 / 65 534, which bounds the rotation error by about 2 × √3 / 65 534 ≈ 5.3e-5 rad; an
//! error value by 0.05 mm. The joint axes are not quantised.

use crate::math::{Iso3, Real, Vec3};

/// The largest magnitude an `int16` code holds; −32768 means missing.
const MAX_CODE: Real = 32767.0;
/// The missing code.
pub(super) const MISSING: i16 = i16::MIN;
/// The default step (m): 1 mm.
const MM: Real = 1e-3;

/// How a view's positions are quantised: `world = origin + code × step_m`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Quantisation {
    /// The per-trial origin (world, m): the centre of everything drawn.
    pub origin: [Real; 3],
    /// The step (m): 1 mm, or coarser (a whole number of millimetres) when the trial spans
    /// more than ±32.767 m about its centre.
    pub step_m: Real,
    /// The largest error of a quantised coordinate (m): half a step.
    pub bound_m: Real,
}

/// The bounding box of the positions seen.
#[derive(Clone, Copy, Debug)]
pub(super) struct Extent {
    pub min: Vec3,
    pub max: Vec3,
}

impl Default for Extent {
    fn default() -> Self {
        Extent {
            min: Vec3::repeat(Real::INFINITY),
            max: Vec3::repeat(Real::NEG_INFINITY),
        }
    }
}

impl Extent {
    pub fn add(&mut self, p: &Vec3) {
        if p.iter().all(|v| v.is_finite()) {
            self.min = self.min.inf(p);
            self.max = self.max.sup(p);
        }
    }

    /// The quantisation that holds the box: origin at its centre, the finest whole-millimetre
    /// step that reaches its corners. `None` when nothing was added.
    pub fn quantisation(&self) -> Option<Quantisation> {
        if !self.min.iter().all(|v| v.is_finite()) {
            return None;
        }
        let centre = (self.min + self.max) / 2.0;
        let half = ((self.max - self.min) / 2.0).max();
        let step_m = (half / (MAX_CODE * MM)).ceil().max(1.0) * MM;
        Some(Quantisation {
            origin: [centre.x, centre.y, centre.z],
            step_m,
            bound_m: step_m / 2.0,
        })
    }
}

impl Quantisation {
    /// The code of one coordinate.
    fn code(&self, v: Real, axis: usize) -> i16 {
        let c = ((v - self.origin[axis]) / self.step_m).round();
        c.clamp(-MAX_CODE, MAX_CODE) as i16
    }

    /// Appends a point (three `int16`, little-endian; [`MISSING`] when `None`).
    pub(super) fn push_point(&self, out: &mut Vec<u8>, p: Option<&Vec3>) {
        for axis in 0..3 {
            let c = p.map_or(MISSING, |p| self.code(p[axis], axis));
            out.extend_from_slice(&c.to_le_bytes());
        }
    }

    /// Appends a pose: its translation as a point, then its quaternion (x, y, z, w) × 32767.
    pub(super) fn push_pose(&self, out: &mut Vec<u8>, p: Option<&Iso3>) {
        self.push_point(out, p.map(|p| &p.translation.vector));
        let q = p.map(|p| p.rotation.quaternion().coords);
        for k in 0..4 {
            let c = q.map_or(MISSING, |q| (q[k] * MAX_CODE).round() as i16);
            out.extend_from_slice(&c.to_le_bytes());
        }
    }

    /// Decodes a point written by [`Quantisation::push_point`].
    pub fn decode_point(&self, codes: [i16; 3]) -> Option<Vec3> {
        if codes.contains(&MISSING) {
            return None;
        }
        Some(Vec3::new(
            self.origin[0] + codes[0] as Real * self.step_m,
            self.origin[1] + codes[1] as Real * self.step_m,
            self.origin[2] + codes[2] as Real * self.step_m,
        ))
    }
}

/// The code of a marker error (m): tenths of a millimetre, 65535 when missing or unsolved.
pub(super) fn error_code(e: Option<Real>) -> u16 {
    match e {
        Some(e) if e.is_finite() && e >= 0.0 => (e * 1e4).round().min(65534.0) as u16,
        _ => u16::MAX,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_within_half_a_step() {
        let mut e = Extent::default();
        e.add(&Vec3::new(-3.0, 0.0, 1.0));
        e.add(&Vec3::new(9.0, 1.9, -2.0));
        let q = e.quantisation().unwrap();
        assert!((q.step_m - 1e-3).abs() < 1e-15);
        let mut out = Vec::new();
        let p = Vec3::new(1.23456, 0.98765, -0.5555);
        q.push_point(&mut out, Some(&p));
        let c: Vec<i16> = out
            .chunks(2)
            .map(|b| i16::from_le_bytes([b[0], b[1]]))
            .collect();
        let back = q.decode_point([c[0], c[1], c[2]]).unwrap();
        assert!((back - p).amax() <= q.bound_m + 1e-12);
    }

    #[test]
    fn a_wide_trial_gets_a_coarser_step() {
        let mut e = Extent::default();
        e.add(&Vec3::new(-50.0, 0.0, 0.0));
        e.add(&Vec3::new(50.0, 0.0, 0.0));
        let q = e.quantisation().unwrap();
        assert!((q.step_m - 2e-3).abs() < 1e-15);
        assert_eq!(q.code(50.0, 0), 25000);
    }
}
