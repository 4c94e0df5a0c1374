//! The least-squares problem: residuals, their Jacobian and the parameter space.

use nalgebra::{DMatrix, DVector};

/// "This problem cannot be evaluated at these parameters."
///
/// Returned by [`Problem::evaluate`]. It carries no data so that it costs nothing on the hot
/// path. During a solve, a failed trial point is treated as a rejected step: the trust region
/// shrinks and the solver tries a shorter step. A failure at the starting point ends the solve
/// with [`Termination::EvaluationFailed`](crate::Termination::EvaluationFailed).
///
/// # Example
///
/// ```
/// use anatomik_solvers::EvalError;
/// let e: Result<(), EvalError> = Err(EvalError);
/// assert_eq!(e.unwrap_err().to_string(), "the problem cannot be evaluated at these parameters");
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, thiserror::Error)]
#[error("the problem cannot be evaluated at these parameters")]
pub struct EvalError;

/// A nonlinear least-squares problem `min ½ Σ_b ρ(‖r_b(x)‖²)`.
///
/// The solver sets the parameters once per point and asks for the residuals and, when it needs
/// it, the Jacobian in the same call, so one forward pass (for example one forward-kinematics
/// pass) serves both.
///
/// The parameters `x` have `n` components and so does a step: the solver moves from `x` to
/// [`retract(x, step)`](Problem::retract). For plain vectors that is `x + step` and the Jacobian
/// is `∂r/∂x`. A problem whose parameters include a rotation can store it as a rotation vector
/// and override `retract` to compose with the exponential map, `x ⊕ δ = log(exp(x) · exp(δ))`;
/// its Jacobian is then the derivative with respect to `δ` at `δ = 0`.
///
/// # Example
///
/// Fit `y = a · exp(b t)`:
///
/// ```
/// use anatomik_solvers::{EvalError, Problem};
/// use nalgebra::{DMatrix, DVector};
///
/// struct ExpFit { t: Vec<f64>, y: Vec<f64> }
///
/// impl Problem for ExpFit {
///     fn num_params(&self) -> usize { 2 }
///     fn num_residuals(&self) -> usize { self.t.len() }
///     fn evaluate(
///         &mut self,
///         x: &DVector<f64>,
///         residuals: &mut DVector<f64>,
///         mut jacobian: Option<&mut DMatrix<f64>>,
///     ) -> Result<(), EvalError> {
///         for (i, (&t, &y)) in self.t.iter().zip(&self.y).enumerate() {
///             let e = (x[1] * t).exp();
///             residuals[i] = x[0] * e - y;
///             if let Some(j) = jacobian.as_deref_mut() {
///                 j[(i, 0)] = e;
///                 j[(i, 1)] = x[0] * t * e;
///             }
///         }
///         Ok(())
///     }
/// }
///
/// let mut p = ExpFit { t: vec![0.0, 1.0, 2.0], y: vec![2.0, 2.0 * 0.5f64.exp(), 2.0 * 1.0f64.exp()] };
/// let mut r = DVector::zeros(3);
/// p.evaluate(&DVector::from_vec(vec![2.0, 0.5]), &mut r, None).unwrap();
/// assert!(r.norm() < 1e-12);
/// ```
pub trait Problem {
    /// `n`: the number of parameters, which is also the length of a step (the dimension of the
    /// tangent space).
    fn num_params(&self) -> usize;

    /// `m`: the number of residuals.
    fn num_residuals(&self) -> usize;

    /// Sets the parameters to `x` and fills `residuals` (length `m`) and, when `jacobian` is
    /// `Some`, the `m × n` Jacobian of the residuals with respect to a step in the tangent space
    /// at `x` (that is `∂r/∂x` for plain vectors).
    ///
    /// The Jacobian arrives filled with zeros, so a problem writes only its non-zero entries
    /// (an IK Jacobian is mostly zeros), and may accumulate into them. The residuals arrive
    /// with stale values: write them all. A problem that declares its structure
    /// ([`jacobian_rows`](Problem::jacobian_rows)) must write nothing outside it; the solver
    /// then zeroes only the declared rows ([`zero_jacobian`] does the same for other callers).
    ///
    /// # Errors
    ///
    /// [`EvalError`] means "cannot evaluate here". The solver then rejects the trial step and
    /// shrinks the trust region; at the starting point it stops with
    /// [`Termination::EvaluationFailed`](crate::Termination::EvaluationFailed).
    fn evaluate(
        &mut self,
        x: &DVector<f64>,
        residuals: &mut DVector<f64>,
        jacobian: Option<&mut DMatrix<f64>>,
    ) -> Result<(), EvalError>;

    /// Writes `x ⊕ step` into `out`. The default is plain addition.
    ///
    /// Override it for parameters that live on a manifold, for example a rotation block updated
    /// by the exponential map so that a free root joint has no gimbal lock. Box bounds are
    /// applied to `out` afterwards, component by component; give the components of such a block
    /// infinite bounds, since they are never clipped then.
    ///
    /// # Example
    ///
    /// ```
    /// use anatomik_solvers::{EvalError, Problem};
    /// use nalgebra::{DMatrix, DVector};
    /// struct Plain;
    /// impl Problem for Plain {
    ///     fn num_params(&self) -> usize { 2 }
    ///     fn num_residuals(&self) -> usize { 2 }
    ///     fn evaluate(&mut self, x: &DVector<f64>, r: &mut DVector<f64>, _: Option<&mut DMatrix<f64>>)
    ///         -> Result<(), EvalError> { r.copy_from(x); Ok(()) }
    /// }
    /// let mut out = DVector::zeros(2);
    /// Plain.retract(&DVector::from_vec(vec![1.0, 2.0]), &DVector::from_vec(vec![0.5, -1.0]), &mut out);
    /// assert_eq!(out, DVector::from_vec(vec![1.5, 1.0]));
    /// ```
    fn retract(&self, x: &DVector<f64>, step: &DVector<f64>, out: &mut DVector<f64>) {
        out.copy_from(x);
        *out += step;
    }

    /// The structure of the Jacobian: the rows outside which column `column` is zero at every
    /// `x` (a marker moves only with the coordinates of its own chain, so in an IK problem
    /// most columns are non-zero on a few rows only). The default, every row, is always
    /// correct. The solver zeroes only these rows before an evaluation, checks and scans only
    /// them, and forms the normal matrix over their overlaps (docs/decisions on the Jacobian
    /// structure). A range beyond `num_residuals` is cut to it.
    ///
    /// # Example
    ///
    /// ```
    /// use anatomik_solvers::{EvalError, Problem};
    /// use nalgebra::{DMatrix, DVector};
    /// /// r = (x₀ − 1, x₁ − 2): each column is non-zero on one row only.
    /// struct Diagonal;
    /// impl Problem for Diagonal {
    ///     fn num_params(&self) -> usize { 2 }
    ///     fn num_residuals(&self) -> usize { 2 }
    ///     fn evaluate(&mut self, x: &DVector<f64>, r: &mut DVector<f64>, j: Option<&mut DMatrix<f64>>)
    ///         -> Result<(), EvalError> {
    ///         r[0] = x[0] - 1.0;
    ///         r[1] = x[1] - 2.0;
    ///         if let Some(j) = j {
    ///             j[(0, 0)] = 1.0;
    ///             j[(1, 1)] = 1.0;
    ///         }
    ///         Ok(())
    ///     }
    ///     fn jacobian_rows(&self, column: usize) -> std::ops::Range<usize> { column..column + 1 }
    /// }
    /// assert_eq!(Diagonal.jacobian_rows(1), 1..2);
    /// ```
    fn jacobian_rows(&self, column: usize) -> std::ops::Range<usize> {
        let _ = column;
        0..self.num_residuals()
    }
}

/// Zeroes the rows of `jacobian` that `problem` declares it may write
/// ([`Problem::jacobian_rows`]), so that a buffer reused between evaluations of the same
/// problem can be handed to [`Problem::evaluate`] without a full clear. Entries outside the
/// declared rows are left alone: they must be zero already (a buffer made with
/// `DMatrix::zeros` and written only by this problem is).
///
/// ```
/// use anatomik_solvers::{EvalError, Problem, zero_jacobian};
/// use nalgebra::{DMatrix, DVector};
/// struct Lower;
/// impl Problem for Lower {
///     fn num_params(&self) -> usize { 1 }
///     fn num_residuals(&self) -> usize { 3 }
///     fn evaluate(&mut self, _: &DVector<f64>, _: &mut DVector<f64>, _: Option<&mut DMatrix<f64>>)
///         -> Result<(), EvalError> { Ok(()) }
///     fn jacobian_rows(&self, _: usize) -> std::ops::Range<usize> { 1..3 }
/// }
/// let mut j = DMatrix::from_element(3, 1, 7.0);
/// zero_jacobian(&Lower, &mut j);
/// assert_eq!(j.as_slice(), &[7.0, 0.0, 0.0]);
/// ```
pub fn zero_jacobian<P: Problem + ?Sized>(problem: &P, jacobian: &mut DMatrix<f64>) {
    let m = jacobian.nrows();
    if m == 0 {
        return;
    }
    for (j, col) in jacobian.as_mut_slice().chunks_exact_mut(m).enumerate() {
        let r = problem.jacobian_rows(j);
        let lo = r.start.min(m);
        col[lo..r.end.clamp(lo, m)].fill(0.0);
    }
}

impl<P: Problem + ?Sized> Problem for &mut P {
    fn num_params(&self) -> usize {
        (**self).num_params()
    }
    fn num_residuals(&self) -> usize {
        (**self).num_residuals()
    }
    fn evaluate(
        &mut self,
        x: &DVector<f64>,
        residuals: &mut DVector<f64>,
        jacobian: Option<&mut DMatrix<f64>>,
    ) -> Result<(), EvalError> {
        (**self).evaluate(x, residuals, jacobian)
    }
    fn retract(&self, x: &DVector<f64>, step: &DVector<f64>, out: &mut DVector<f64>) {
        (**self).retract(x, step, out)
    }
    fn jacobian_rows(&self, column: usize) -> std::ops::Range<usize> {
        (**self).jacobian_rows(column)
    }
}
