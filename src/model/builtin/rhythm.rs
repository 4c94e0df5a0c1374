//! The scapulohumeral rhythm of the built-in anatomical model: how the clavicle and the scapula
//! follow the humeral elevation (a secondary motion, never free). The derivation and the
//! numbers are in `docs/model.md` § 3.3.
//!
//! Each girdle angle is an Euler angle of the bone relative to the thorax in the sequence of de
//! Groot & Brand (2001) — clavicle: protraction about the vertical, then elevation; scapula:
//! protraction, then lateral (upward) rotation, then posterior tilt — and follows the
//! thoracohumeral elevation `e` as
//!
//! ```text
//! angle(e) = rest + slope · s(e),   s(e) = e²/(2 e₀) for e ≤ e₀,  e − e₀/2 beyond,   e₀ = 30°
//! ```
//!
//! The slopes are de Groot & Brand's regression on the humeral elevation (the ones Holzbaur et al.
//! 2005 built into their upper-limb model); the rest angles are their regression at zero
//! elevation for their mean rest posture; `s` is Inman et al.'s (1944) *setting phase*: the
//! girdle barely moves over the first 30° of elevation and then follows at the full slope. The
//! ramp also makes the law flat at `e = 0`, where the elevation of a hanging arm is a cone
//! point: the girdle is then a differentiable function of the humeral orientation everywhere.

use crate::math::Real;

/// The setting phase of Inman et al. (1944), degrees of humeral elevation.
pub const SETTING_PHASE_DEG: Real = 30.0;

/// One girdle angle's law.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GirdleLaw {
    /// Name stem (`clavicle_protraction`; the side suffix is added per arm).
    pub name: &'static str,
    /// Value at rest (arm hanging), degrees.
    pub rest_deg: Real,
    /// Degrees per degree of humeral elevation beyond the setting phase.
    pub slope: Real,
}

/// De Groot & Brand (2001, *Clin Biomech* 16:735, their Table 2 regression as printed in the
/// Delft shoulder model's `shoulder_regression`): for each angle `A = a + b·H_y + c·H_z + d·A₀`
/// with `H_z` the humeral elevation, `H_y` the plane of elevation and `A₀` the subject's rest
/// angle, the slope is `c` and the rest value `a + d·A₀` at the DSEM mean rest posture
/// (`C₀ = (−28.573°, 11.680°)`, `S₀ = (32.047°, 10.669°, −10.320°)`). The plane terms `b` are
/// dropped, as Holzbaur et al. (2005) did: at zero elevation the plane is undefined.
pub const CLAVICLE: [GirdleLaw; 2] = [
    GirdleLaw {
        name: "clavicle_protraction",
        rest_deg: -4.983 + 0.851 * -28.573,
        slope: -0.242,
    },
    GirdleLaw {
        name: "clavicle_elevation",
        rest_deg: 3.917 + 0.493 * 11.680,
        slope: 0.123,
    },
];

/// The scapula's three angles (de Groot & Brand 2001; see [`CLAVICLE`]).
pub const SCAPULA: [GirdleLaw; 3] = [
    GirdleLaw {
        name: "scapula_protraction",
        rest_deg: -1.203 + 0.901 * 32.047,
        slope: -0.049,
    },
    GirdleLaw {
        name: "scapula_upward_rotation",
        rest_deg: 3.095 + 0.414 * 10.669,
        slope: 0.396,
    },
    GirdleLaw {
        name: "scapula_posterior_tilt",
        rest_deg: 0.659 + 0.886 * -10.320,
        slope: 0.184,
    },
];

/// The setting-phase ramp `s(e)` (degrees in, degrees out): `e²/(2 e₀)` up to `e₀`, then
/// `e − e₀/2`; even in `e`, so that a spline through it is flat at 0.
pub fn ramp(e_deg: Real) -> Real {
    let e = e_deg.abs();
    let e0 = SETTING_PHASE_DEG;
    if e <= e0 {
        e * e / (2.0 * e0)
    } else {
        e - e0 / 2.0
    }
}

/// Knots of the spline that carries each law, degrees of elevation: every 15° over
/// [−30°, 195°]. The elevation lies in [0°, 180°]; the knots beyond make the natural spline
/// flat at 0° (the data are even about it) and straight at 180°.
pub fn knots_deg() -> Vec<Real> {
    (0..=15).map(|k| -30.0 + 15.0 * k as Real).collect()
}

impl GirdleLaw {
    /// The law's value at elevation `e_deg` (degrees).
    pub fn at(&self, e_deg: Real) -> Real {
        self.rest_deg + self.slope * ramp(e_deg)
    }

    /// The spline values at [`knots_deg`], multiplied by `sign` (−1 for the hidden motion that
    /// undoes this one).
    pub fn spline_values(&self, sign: Real) -> Vec<Real> {
        knots_deg().into_iter().map(|e| sign * self.at(e)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ramp_is_c1_and_even() {
        let e0 = SETTING_PHASE_DEG;
        let h = 1e-7;
        assert!((ramp(e0 + h) - ramp(e0 - h)) / (2.0 * h) - 1.0 < 1e-6);
        assert!((ramp(-17.0) - ramp(17.0)).abs() < 1e-15);
        assert!(ramp(0.0).abs() < 1e-15);
    }

    #[test]
    fn rest_values_are_de_groot_and_brands_regression_at_zero_elevation() {
        assert!((CLAVICLE[0].rest_deg + 29.298).abs() < 1e-3);
        assert!((CLAVICLE[1].rest_deg - 9.675).abs() < 1e-3);
        assert!((SCAPULA[0].rest_deg - 27.671).abs() < 1e-3);
        assert!((SCAPULA[1].rest_deg - 7.512).abs() < 1e-3);
        assert!((SCAPULA[2].rest_deg + 8.485).abs() < 1e-3);
    }
}
