//! Every buffer a solve needs, allocated once.

use nalgebra::{DMatrix, DVector};

use crate::Termination;

/// The buffers and the running state of a solve, allocated once for a problem size and reused
/// across solves.
///
/// A solve on a workspace of the right size allocates nothing. [`minimize`] on a workspace of
/// another size *resizes* it (that call allocates; the following ones do not).
///
/// [`minimize`]: crate::LevenbergMarquardt::minimize
///
/// # Example
///
/// ```
/// use anatomik_solvers::Workspace;
/// let ws = Workspace::new(20, 120);
/// assert_eq!((ws.num_params(), ws.num_residuals()), (20, 120));
/// ```
#[derive(Debug, Clone)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Workspace {
    pub(crate) n: usize,
    pub(crate) m: usize,
    /// The current iterate.
    pub(crate) x: DVector<f64>,
    pub(crate) x_trial: DVector<f64>,
    /// Residuals at `x`: raw after an evaluation, reweighted after `prepare`.
    pub(crate) r: DVector<f64>,
    pub(crate) r_trial: DVector<f64>,
    /// Jacobian at `x`: raw after an evaluation, reweighted after `prepare`.
    pub(crate) jac: DMatrix<f64>,
    pub(crate) jac_trial: DMatrix<f64>,
    /// Per column, the rows `lo..hi` the current problem declares it may write
    /// (`Problem::jacobian_rows`). Outside them `jac` and `jac_trial` are zero: the solver
    /// zeroes only these rows before an evaluation.
    pub(crate) jac_rows: Vec<(usize, usize)>,
    /// The full tangent step handed to `retract`.
    pub(crate) step: DVector<f64>,
    /// Per-row robust weights `√ρ'`.
    pub(crate) row_w: Vec<f64>,
    /// `J̃ s` for the predicted reduction of a clipped step.
    pub(crate) js: Vec<f64>,
    /// Gradient `g = J̃ᵀ r̃` of the cost.
    pub(crate) grad: Vec<f64>,
    pub(crate) col_norm: Vec<f64>,
    /// First and one-past-last non-zero row of each Jacobian column.
    pub(crate) row_lo: Vec<usize>,
    pub(crate) row_hi: Vec<usize>,
    /// MINPACK's scaling `D`.
    pub(crate) diag: Vec<f64>,
    /// The actual step `s` (after clipping).
    pub(crate) s: Vec<f64>,
    /// Indices of the free parameters; the first `state.nf` entries are valid.
    pub(crate) free: Vec<usize>,
    // Compact (free-parameter) vectors.
    pub(crate) diag_f: Vec<f64>,
    pub(crate) rhs: Vec<f64>,
    pub(crate) q: Vec<f64>,
    /// The Gauss–Newton step of the Cholesky path (scaled, compact).
    pub(crate) q_gn: Vec<f64>,
    pub(crate) p_free: Vec<f64>,
    pub(crate) w: Vec<f64>,
    /// Free components clipped by the current trial step (compact).
    pub(crate) clip: Vec<bool>,
    /// Components clipped by the last projection (full indexing).
    pub(crate) clipped_at: Vec<bool>,
    /// Compact indices of the unclipped free components.
    pub(crate) sub: Vec<usize>,
    // Cholesky path: the scaled normal matrix and its factor, `n × n` with leading dimension n.
    pub(crate) normal: Vec<f64>,
    pub(crate) chol: Vec<f64>,
    // QR path.
    pub(crate) qr: Vec<f64>,
    pub(crate) qtr: Vec<f64>,
    pub(crate) rmat: Vec<f64>,
    pub(crate) ipvt: Vec<usize>,
    pub(crate) rdiag: Vec<f64>,
    pub(crate) acnorm: Vec<f64>,
    pub(crate) wa1: Vec<f64>,
    pub(crate) wa2: Vec<f64>,
    pub(crate) sdiag: Vec<f64>,
    pub(crate) state: RunState,
}

/// The scalar state of a solve in progress.
#[derive(Debug, Clone, Copy, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub(crate) struct RunState {
    pub cost: f64,
    pub initial_cost: f64,
    pub delta: f64,
    pub par: f64,
    pub xnorm: f64,
    pub rnorm: f64,
    pub gradient_norm: f64,
    pub gcos: f64,
    pub step_norm: f64,
    pub iterations: usize,
    pub evaluations: usize,
    pub jacobian_evaluations: usize,
    pub nf: usize,
    pub active: usize,
    pub first_iteration: bool,
    pub prepared: bool,
    pub pending: Option<Termination>,
    /// This iteration solves with QR (always for `LinearSolver::Qr`; for Cholesky when the
    /// undamped normal matrix is singular to working precision).
    pub use_qr: bool,
    /// `normal` holds this Jacobian's scaled normal matrix.
    pub normal_ready: bool,
    pub gn_dxnorm: f64,
    pub gn_newton: f64,
}

impl Workspace {
    /// Buffers for problems with `num_params` parameters and `num_residuals` residuals.
    ///
    /// # Example
    ///
    /// ```
    /// let ws = anatomik_solvers::Workspace::new(3, 10);
    /// assert_eq!(ws.num_params(), 3);
    /// ```
    pub fn new(num_params: usize, num_residuals: usize) -> Self {
        let (n, m) = (num_params, num_residuals);
        let rows = m.max(n);
        Workspace {
            n,
            m,
            x: DVector::zeros(n),
            x_trial: DVector::zeros(n),
            r: DVector::zeros(m),
            r_trial: DVector::zeros(m),
            jac: DMatrix::zeros(m, n),
            jac_trial: DMatrix::zeros(m, n),
            jac_rows: vec![(0, 0); n],
            step: DVector::zeros(n),
            row_w: vec![1.0; m],
            js: vec![0.0; m],
            grad: vec![0.0; n],
            col_norm: vec![0.0; n],
            row_lo: vec![0; n],
            row_hi: vec![0; n],
            diag: vec![1.0; n],
            s: vec![0.0; n],
            free: vec![0; n],
            diag_f: vec![0.0; n],
            rhs: vec![0.0; n],
            q: vec![0.0; n],
            q_gn: vec![0.0; n],
            p_free: vec![0.0; n],
            w: vec![0.0; n],
            clip: vec![false; n],
            clipped_at: vec![false; n],
            sub: vec![0; n],
            normal: vec![0.0; n * n],
            chol: vec![0.0; n * n],
            qr: vec![0.0; rows * n],
            qtr: vec![0.0; rows],
            rmat: vec![0.0; n * n],
            ipvt: vec![0; n],
            rdiag: vec![0.0; n],
            acnorm: vec![0.0; n],
            wa1: vec![0.0; n],
            wa2: vec![0.0; n],
            sdiag: vec![0.0; n],
            state: RunState::default(),
        }
    }

    /// The number of parameters the buffers are sized for.
    ///
    /// # Example
    ///
    /// ```
    /// assert_eq!(anatomik_solvers::Workspace::new(4, 9).num_params(), 4);
    /// ```
    pub fn num_params(&self) -> usize {
        self.n
    }

    /// The number of residuals the buffers are sized for.
    ///
    /// # Example
    ///
    /// ```
    /// assert_eq!(anatomik_solvers::Workspace::new(4, 9).num_residuals(), 9);
    /// ```
    pub fn num_residuals(&self) -> usize {
        self.m
    }

    /// The residuals at the last iterate, as the solver sees them: multiplied by `√ρ'` of their
    /// block when a robust loss is in use.
    ///
    /// # Example
    ///
    /// ```
    /// assert_eq!(anatomik_solvers::Workspace::new(1, 5).residuals().len(), 5);
    /// ```
    pub fn residuals(&self) -> &DVector<f64> {
        &self.r
    }

    /// The Jacobian at the last iterate where it was evaluated, reweighted like
    /// [`residuals`](Self::residuals).
    ///
    /// # Example
    ///
    /// ```
    /// assert_eq!(anatomik_solvers::Workspace::new(2, 5).jacobian().shape(), (5, 2));
    /// ```
    pub fn jacobian(&self) -> &DMatrix<f64> {
        &self.jac
    }

    /// Resizes when the problem size differs. Allocates only then.
    pub(crate) fn ensure(&mut self, n: usize, m: usize) {
        if self.n != n || self.m != m {
            *self = Workspace::new(n, m);
        }
    }
}
