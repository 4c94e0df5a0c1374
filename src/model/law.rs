//! Coupling laws: how a secondary motion depends on its primary coordinate.
//!
//! Every law maps a coordinate value `q` (SI: radians or metres) to a motion value (radians or
//! metres) and gives its derivative, which the Jacobian needs for the chain rule.

use crate::math::Real;

/// A coupling law `s = f(q)`.
#[derive(Clone, Debug, PartialEq)]
pub enum CouplingLaw {
    /// `s = slope · q + intercept`.
    Linear {
        /// Slope.
        slope: Real,
        /// Value at `q = 0`.
        intercept: Real,
    },
    /// `s = Σ c_k q^k`, coefficients in *increasing* powers (`c_0` first).
    Polynomial(Vec<Real>),
    /// A cubic spline through a table, extrapolated linearly with its end slopes.
    Spline(CubicSpline),
    /// `s = c`.
    Constant(Real),
    /// `s = outer(inner(q))`: a law of a coupled coordinate, itself a law of the primary one
    /// (an OpenSim `CoordinateCouplerConstraint`'s dependent coordinate driving a transform
    /// axis through its own function). Built by [`CouplingLaw::compose`].
    Composed(Box<[CouplingLaw; 2]>),
}

impl CouplingLaw {
    /// Value and derivative `(f(q), f'(q))`.
    #[inline]
    pub fn eval(&self, q: Real) -> (Real, Real) {
        match self {
            CouplingLaw::Linear { slope, intercept } => (slope * q + intercept, *slope),
            CouplingLaw::Polynomial(c) => {
                // Horner for the value and the derivative together.
                let mut v = 0.0;
                let mut d = 0.0;
                for &ck in c.iter().rev() {
                    d = d * q + v;
                    v = v * q + ck;
                }
                (v, d)
            }
            CouplingLaw::Spline(s) => s.eval(q),
            CouplingLaw::Constant(c) => (*c, 0.0),
            CouplingLaw::Composed(laws) => {
                let [outer, inner] = laws.as_ref();
                let (u, du) = inner.eval(q);
                let (v, dv) = outer.eval(u);
                (v, dv * du)
            }
        }
    }

    /// `outer ∘ inner`: the law `q ↦ outer(inner(q))`, simplified where one side is the
    /// identity (`Linear` slope 1, intercept 0), a constant, or both sides are linear.
    ///
    /// ```
    /// use anatomik::model::CouplingLaw;
    /// let inner = CouplingLaw::Linear { slope: 2.0, intercept: 0.5 };
    /// let outer = CouplingLaw::Polynomial(vec![0.0, 0.0, 1.0]); // u²
    /// let f = outer.compose(inner);
    /// let (v, d) = f.eval(1.0);
    /// assert_eq!((v, d), (6.25, 10.0)); // (2q + 0.5)², 2 · 2 · (2q + 0.5)
    /// ```
    pub fn compose(self, inner: CouplingLaw) -> CouplingLaw {
        match (self, inner) {
            (outer, inner) if inner.is_identity() => outer,
            (outer, inner) if outer.is_identity() => inner,
            (CouplingLaw::Constant(c), _) => CouplingLaw::Constant(c),
            (outer, CouplingLaw::Constant(c)) => CouplingLaw::Constant(outer.eval(c).0),
            (
                CouplingLaw::Linear {
                    slope: a,
                    intercept: b,
                },
                CouplingLaw::Linear {
                    slope: c,
                    intercept: d,
                },
            ) => CouplingLaw::Linear {
                slope: a * c,
                intercept: a * d + b,
            },
            (outer, inner) => CouplingLaw::Composed(Box::new([outer, inner])),
        }
    }

    /// Whether the law is `s = q` exactly.
    #[allow(clippy::float_cmp)] // only an exact identity may be dropped from a composition
    pub fn is_identity(&self) -> bool {
        matches!(self, CouplingLaw::Linear { slope, intercept } if *slope == 1.0 && *intercept == 0.0)
    }

    /// A short name of the law's kind (`"linear"`, `"spline"`, …; `"spline of linear"` for a
    /// composition).
    pub fn kind_name(&self) -> String {
        match self {
            CouplingLaw::Linear { .. } => "linear".into(),
            CouplingLaw::Polynomial(_) => "polynomial".into(),
            CouplingLaw::Spline(_) => "spline".into(),
            CouplingLaw::Constant(_) => "constant".into(),
            CouplingLaw::Composed(l) => format!("{} of {}", l[0].kind_name(), l[1].kind_name()),
        }
    }

    /// The law rewritten for other units: if `q_file = q / in_scale` and `s = out_scale · s_file`,
    /// returns `g` with `g(q) = out_scale · f(q / in_scale)`.
    pub fn rescaled(&self, in_scale: Real, out_scale: Real) -> CouplingLaw {
        match self {
            CouplingLaw::Linear { slope, intercept } => CouplingLaw::Linear {
                slope: slope * out_scale / in_scale,
                intercept: intercept * out_scale,
            },
            CouplingLaw::Polynomial(c) => CouplingLaw::Polynomial(
                c.iter()
                    .enumerate()
                    .map(|(k, ck)| ck * out_scale / in_scale.powi(k as i32))
                    .collect(),
            ),
            CouplingLaw::Spline(s) => CouplingLaw::Spline(s.rescaled(in_scale, out_scale)),
            CouplingLaw::Constant(c) => CouplingLaw::Constant(c * out_scale),
            // g(q) = out · f_o(f_i(q / in)): the inner law keeps its input scale and outputs
            // in its own units, the outer one takes those and scales the output.
            CouplingLaw::Composed(l) => CouplingLaw::Composed(Box::new([
                l[0].rescaled(1.0, out_scale),
                l[1].rescaled(in_scale, 1.0),
            ])),
        }
    }
}

impl CouplingLaw {
    /// Whether `other` is the same kind of law with as many coefficients (what
    /// [`scale_output_from`](Self::scale_output_from) needs).
    pub(crate) fn same_shape(&self, other: &CouplingLaw) -> bool {
        match (self, other) {
            (CouplingLaw::Linear { .. }, CouplingLaw::Linear { .. })
            | (CouplingLaw::Constant(_), CouplingLaw::Constant(_)) => true,
            (CouplingLaw::Polynomial(a), CouplingLaw::Polynomial(b)) => a.len() == b.len(),
            (CouplingLaw::Spline(a), CouplingLaw::Spline(b)) => a.x.len() == b.x.len(),
            _ => false,
        }
    }

    /// Sets this law to `base` with its output multiplied by `s` (`g(q) = s · f(q)`), in place
    /// and without allocating; `self` must be a copy of `base` (the same variant and size).
    /// Returns `false`, leaving `self` unchanged, when it is not.
    ///
    /// ```
    /// use anatomik::model::CouplingLaw;
    /// let base = CouplingLaw::Polynomial(vec![0.01, 0.002]);
    /// let mut law = base.clone();
    /// assert!(law.scale_output_from(&base, 1.5));
    /// assert!((law.eval(2.0).0 - 1.5 * base.eval(2.0).0).abs() < 1e-15);
    /// ```
    pub fn scale_output_from(&mut self, base: &CouplingLaw, s: Real) -> bool {
        match (self, base) {
            (
                CouplingLaw::Linear { slope, intercept },
                CouplingLaw::Linear {
                    slope: b0,
                    intercept: b1,
                },
            ) => {
                *slope = b0 * s;
                *intercept = b1 * s;
            }
            (CouplingLaw::Polynomial(c), CouplingLaw::Polynomial(b)) if c.len() == b.len() => {
                for (ci, bi) in c.iter_mut().zip(b) {
                    *ci = bi * s;
                }
            }
            (CouplingLaw::Spline(c), CouplingLaw::Spline(b)) if c.x.len() == b.x.len() => {
                // Every coefficient of a cubic through scaled values scales (the systems that
                // give them are linear in y, and the knots do not change).
                for (dst, src) in [
                    (&mut c.y, &b.y),
                    (&mut c.b, &b.b),
                    (&mut c.c, &b.c),
                    (&mut c.d, &b.d),
                ] {
                    for (v, w) in dst.iter_mut().zip(src) {
                        *v = w * s;
                    }
                }
            }
            (CouplingLaw::Constant(c), CouplingLaw::Constant(b)) => *c = b * s,
            _ => return false,
        }
        true
    }
}

/// Which end conditions a [`CubicSpline`] was built with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SplineKind {
    /// Natural: zero second derivative at both ends.
    Natural,
    /// Forsythe–Malcolm–Moler end conditions (OpenSim's `SimmSpline`): the third derivative at
    /// each end matches that of the cubic through the first (last) four knots.
    Fmm,
}

/// A piecewise cubic `y_i + b_i dx + c_i dx² + d_i dx³` on `[x_i, x_{i+1}]`, extrapolated
/// linearly outside `[x_0, x_n]` with the end slopes.
#[derive(Clone, Debug, PartialEq)]
pub struct CubicSpline {
    kind: SplineKind,
    x: Vec<Real>,
    y: Vec<Real>,
    b: Vec<Real>,
    c: Vec<Real>,
    d: Vec<Real>,
}

/// Why a spline could not be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SplineError {
    /// Fewer than two knots.
    #[error("a spline needs at least 2 knots, got {0}")]
    TooFewKnots(usize),
    /// Knot and value lists differ in length.
    #[error("{knots} knots but {values} values")]
    LengthMismatch {
        /// Number of knots.
        knots: usize,
        /// Number of values.
        values: usize,
    },
    /// Knots are not strictly increasing at this index.
    #[error("knots must increase strictly: knot {index} ({value}) ≤ knot {} ({previous})", index - 1)]
    NotIncreasing {
        /// Index of the offending knot.
        index: usize,
        /// Its value.
        value: Real,
        /// The previous knot's value.
        previous: Real,
    },
    /// A knot or value is not finite.
    #[error("knot or value {0} is not finite")]
    NotFinite(usize),
}

impl CubicSpline {
    /// Builds a spline of the given kind through `(x, y)`.
    ///
    /// ```
    /// use anatomik::model::{CubicSpline, SplineKind};
    /// let s = CubicSpline::new(SplineKind::Natural, vec![0.0, 1.0, 2.0], vec![0.0, 1.0, 0.0]).unwrap();
    /// assert_eq!(s.eval(1.0).0, 1.0);
    /// ```
    ///
    /// # Errors
    /// [`SplineError`] for fewer than 2 knots, mismatched lengths, non-finite or non-increasing knots.
    pub fn new(kind: SplineKind, x: Vec<Real>, y: Vec<Real>) -> Result<CubicSpline, SplineError> {
        let n = x.len();
        if n != y.len() {
            return Err(SplineError::LengthMismatch {
                knots: n,
                values: y.len(),
            });
        }
        if n < 2 {
            return Err(SplineError::TooFewKnots(n));
        }
        if let Some(i) = (0..n).find(|&i| !x[i].is_finite() || !y[i].is_finite()) {
            return Err(SplineError::NotFinite(i));
        }
        if let Some(i) = (1..n).find(|&i| x[i] <= x[i - 1]) {
            return Err(SplineError::NotIncreasing {
                index: i,
                value: x[i],
                previous: x[i - 1],
            });
        }
        let (b, c, d) = match kind {
            SplineKind::Natural => natural_coefficients(&x, &y),
            SplineKind::Fmm => fmm_coefficients(&x, &y),
        };
        Ok(CubicSpline {
            kind,
            x,
            y,
            b,
            c,
            d,
        })
    }

    /// End conditions.
    pub fn kind(&self) -> SplineKind {
        self.kind
    }

    /// Knots.
    pub fn knots(&self) -> &[Real] {
        &self.x
    }

    /// Values at the knots.
    pub fn values(&self) -> &[Real] {
        &self.y
    }

    /// Value and derivative at `q`.
    #[inline]
    pub fn eval(&self, q: Real) -> (Real, Real) {
        let n = self.x.len();
        if q <= self.x[0] {
            return (self.y[0] + self.b[0] * (q - self.x[0]), self.b[0]);
        }
        if q >= self.x[n - 1] {
            return (
                self.y[n - 1] + self.b[n - 1] * (q - self.x[n - 1]),
                self.b[n - 1],
            );
        }
        // Binary search for the segment [x_i, x_{i+1}).
        let i = self.x.partition_point(|&xi| xi <= q) - 1;
        let dx = q - self.x[i];
        let v = self.y[i] + dx * (self.b[i] + dx * (self.c[i] + dx * self.d[i]));
        let dv = self.b[i] + dx * (2.0 * self.c[i] + 3.0 * dx * self.d[i]);
        (v, dv)
    }

    fn rescaled(&self, in_scale: Real, out_scale: Real) -> CubicSpline {
        let x = self.x.iter().map(|v| v * in_scale).collect();
        let y = self.y.iter().map(|v| v * out_scale).collect();
        // Scaling both axes keeps the knots increasing (in_scale > 0) and the end conditions.
        CubicSpline::new(self.kind, x, y).expect("rescaling preserves validity")
    }
}

/// Natural cubic spline coefficients (second derivative 0 at both ends).
fn natural_coefficients(x: &[Real], y: &[Real]) -> (Vec<Real>, Vec<Real>, Vec<Real>) {
    let n = x.len();
    let mut m = vec![0.0; n]; // second derivatives / 2 (= c_i)
    if n > 2 {
        // Tridiagonal system for c_1..c_{n-2}: h_{i-1} c_{i-1} + 2(h_{i-1}+h_i) c_i + h_i c_{i+1} = 3(Δ_i − Δ_{i-1}).
        let h: Vec<Real> = (0..n - 1).map(|i| x[i + 1] - x[i]).collect();
        let delta: Vec<Real> = (0..n - 1).map(|i| (y[i + 1] - y[i]) / h[i]).collect();
        let mut diag = vec![0.0; n];
        let mut rhs = vec![0.0; n];
        for i in 1..n - 1 {
            diag[i] = 2.0 * (h[i - 1] + h[i]);
            rhs[i] = 3.0 * (delta[i] - delta[i - 1]);
        }
        // Thomas algorithm.
        for i in 2..n - 1 {
            let w = h[i - 1] / diag[i - 1];
            diag[i] -= w * h[i - 1];
            rhs[i] -= w * rhs[i - 1];
        }
        m[n - 2] = rhs[n - 2] / diag[n - 2];
        for i in (1..n - 2).rev() {
            m[i] = (rhs[i] - h[i] * m[i + 1]) / diag[i];
        }
    }
    finish_coefficients(x, y, m)
}

/// Given `c_i` at every knot, the `b_i` and `d_i` of each segment (and at the last knot, the
/// slope there).
fn finish_coefficients(x: &[Real], y: &[Real], c: Vec<Real>) -> (Vec<Real>, Vec<Real>, Vec<Real>) {
    let n = x.len();
    let mut b = vec![0.0; n];
    let mut d = vec![0.0; n];
    for i in 0..n - 1 {
        let h = x[i + 1] - x[i];
        b[i] = (y[i + 1] - y[i]) / h - h * (2.0 * c[i] + c[i + 1]) / 3.0;
        d[i] = (c[i + 1] - c[i]) / (3.0 * h);
    }
    let h = x[n - 1] - x[n - 2];
    b[n - 1] = b[n - 2] + h * (2.0 * c[n - 2] + 3.0 * d[n - 2] * h);
    d[n - 1] = d[n - 2];
    (b, c, d)
}

/// Forsythe–Malcolm–Moler spline (`SimmSpline` in OpenSim).
fn fmm_coefficients(x: &[Real], y: &[Real]) -> (Vec<Real>, Vec<Real>, Vec<Real>) {
    let n = x.len();
    if n < 3 {
        // A straight line.
        let s = (y[1] - y[0]) / (x[1] - x[0]);
        return (vec![s; n], vec![0.0; n], vec![0.0; n]);
    }
    // Following Forsythe, Malcolm & Moler, "Computer Methods for Mathematical Computations" (1977),
    // subroutine SPLINE, as OpenSim's SimmSpline does.
    let nm1 = n - 1;
    let mut b = vec![0.0; n];
    let mut c = vec![0.0; n];
    let mut d = vec![0.0; n];
    d[0] = x[1] - x[0];
    c[1] = (y[1] - y[0]) / d[0];
    for i in 1..nm1 {
        d[i] = x[i + 1] - x[i];
        b[i] = 2.0 * (d[i - 1] + d[i]);
        c[i + 1] = (y[i + 1] - y[i]) / d[i];
        c[i] = c[i + 1] - c[i];
    }
    b[0] = -d[0];
    b[nm1] = -d[n - 2];
    c[0] = 0.0;
    c[nm1] = 0.0;
    if n > 3 {
        let d1 = x[3] - x[1];
        let d2 = x[2] - x[0];
        let d3 = x[nm1] - x[n - 3];
        let d4 = x[n - 2] - x[n - 4];
        c[0] = c[2] / d1 - c[1] / d2;
        c[nm1] = c[n - 2] / d3 - c[n - 3] / d4;
        c[0] = c[0] * d[0] * d[0] / (x[3] - x[0]);
        c[nm1] = -c[nm1] * d[n - 2] * d[n - 2] / (x[nm1] - x[n - 4]);
    }
    for i in 1..n {
        let t = d[i - 1] / b[i - 1];
        b[i] -= t * d[i - 1];
        c[i] -= t * c[i - 1];
    }
    c[nm1] /= b[nm1];
    for i in (0..nm1).rev() {
        c[i] = (c[i] - d[i] * c[i + 1]) / b[i];
    }
    b[nm1] = (y[nm1] - y[n - 2]) / d[n - 2] + d[n - 2] * (c[n - 2] + 2.0 * c[nm1]);
    for i in 0..nm1 {
        b[i] = (y[i + 1] - y[i]) / d[i] - d[i] * (c[i + 1] + 2.0 * c[i]);
        d[i] = (c[i + 1] - c[i]) / d[i];
        c[i] *= 3.0;
    }
    c[nm1] *= 3.0;
    d[nm1] = d[n - 2];
    (b, c, d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn polynomial_value_and_derivative() {
        let p = CouplingLaw::Polynomial(vec![1.0, -2.0, 0.5, 3.0]);
        let (v, d) = p.eval(0.7);
        assert_relative_eq!(v, 1.0 - 1.4 + 0.5 * 0.49 + 3.0 * 0.343, epsilon = 1e-14);
        assert_relative_eq!(d, -2.0 + 0.7 + 9.0 * 0.49, epsilon = 1e-14);
    }

    #[test]
    fn rescaled_polynomial_agrees() {
        let p = CouplingLaw::Polynomial(vec![0.0, 0.3695, -2.958e-3, 7.666e-6]);
        let k = 180.0 / std::f64::consts::PI;
        let q = p.rescaled(k.recip(), k.recip()); // degrees → radians on both sides
        let deg = 37.0;
        assert_relative_eq!(q.eval(deg / k).0 * k, p.eval(deg).0, epsilon = 1e-12);
    }

    #[test]
    fn natural_spline_interpolates_and_is_c2() {
        let x = vec![0.0, 1.0, 2.5, 3.0, 4.0];
        let y = vec![0.0, 1.0, -0.5, 0.2, 1.0];
        let s = CubicSpline::new(SplineKind::Natural, x.clone(), y.clone()).unwrap();
        for (xi, yi) in x.iter().zip(&y) {
            assert_relative_eq!(s.eval(*xi).0, *yi, epsilon = 1e-12);
        }
        // Continuity of the first derivative across an interior knot.
        let e = 1e-9;
        assert_relative_eq!(s.eval(2.5 - e).1, s.eval(2.5 + e).1, epsilon = 1e-6);
        // Linear extrapolation with the end slope.
        let (v0, d0) = s.eval(0.0);
        assert_relative_eq!(s.eval(-1.0).0, v0 - d0, epsilon = 1e-12);
    }

    #[test]
    fn fmm_spline_reproduces_a_cubic() {
        // FMM end conditions make the spline exact for cubics.
        let f = |x: Real| 0.5 * x * x * x - x * x + 2.0;
        let x: Vec<Real> = vec![0.0, 0.5, 1.5, 2.0, 3.0, 3.5];
        let y = x.iter().map(|&v| f(v)).collect();
        let s = CubicSpline::new(SplineKind::Fmm, x, y).unwrap();
        for q in [0.1, 0.7, 1.9, 2.6, 3.4] {
            assert_relative_eq!(s.eval(q).0, f(q), epsilon = 1e-12);
            assert_relative_eq!(s.eval(q).1, 1.5 * q * q - 2.0 * q, epsilon = 1e-10);
        }
    }

    #[test]
    fn composition_value_and_chain_rule() {
        let s = CubicSpline::new(
            SplineKind::Fmm,
            vec![0.0, 0.5, 1.2, 2.0],
            vec![0.1, -0.2, 0.4, 0.3],
        )
        .unwrap();
        let outer = CouplingLaw::Spline(s);
        let inner = CouplingLaw::Polynomial(vec![0.1, 0.8, -0.2]);
        let f = outer.clone().compose(inner.clone());
        assert!(matches!(f, CouplingLaw::Composed(_)));
        for q in [-0.3, 0.2, 0.9, 1.7, 2.5] {
            let (v, d) = f.eval(q);
            assert_relative_eq!(v, outer.eval(inner.eval(q).0).0, epsilon = 1e-14);
            let h = 1e-6;
            let fd = (f.eval(q + h).0 - f.eval(q - h).0) / (2.0 * h);
            assert_relative_eq!(d, fd, epsilon = 1e-7);
        }
        // Rescaled compositions agree with rescaling by hand.
        let g = f.rescaled(2.0, 3.0);
        assert_relative_eq!(g.eval(1.4).0, 3.0 * f.eval(0.7).0, epsilon = 1e-12);
        // The identity and linear pairs simplify.
        let id = CouplingLaw::Linear {
            slope: 1.0,
            intercept: 0.0,
        };
        assert_eq!(outer.clone().compose(id.clone()), outer);
        assert_eq!(id.compose(inner.clone()), inner);
        let lin = CouplingLaw::Linear {
            slope: 2.0,
            intercept: 1.0,
        }
        .compose(CouplingLaw::Linear {
            slope: 3.0,
            intercept: -1.0,
        });
        assert_eq!(
            lin,
            CouplingLaw::Linear {
                slope: 6.0,
                intercept: -1.0
            }
        );
    }

    #[test]
    fn spline_rejects_bad_knots() {
        assert!(matches!(
            CubicSpline::new(SplineKind::Natural, vec![0.0, 1.0, 1.0], vec![0.0; 3]),
            Err(SplineError::NotIncreasing { index: 2, .. })
        ));
        assert!(matches!(
            CubicSpline::new(SplineKind::Natural, vec![0.0], vec![0.0]),
            Err(SplineError::TooFewKnots(1))
        ));
    }
}
