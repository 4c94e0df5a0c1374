//! Levenberg–Marquardt for block-arrow least-squares problems (bundle adjustment's structure):
//! `K` blocks of parameters `x_k`, each seen only by its own residuals, plus one shared block
//! `s` seen by all.
//!
//! ```text
//! min ½ Σ_k Σ_b ρ(‖r_kb(x_k, s)‖²) + ½ ‖r_0(s)‖²
//! ```
//!
//! The Jacobian has an arrow shape: per block `J_k = ∂r_k/∂x_k` and `B_k = ∂r_k/∂s`, and
//! `C = ∂r_0/∂s` for the shared-only residuals (priors). [`ArrowLm`] runs the trust region,
//! bounds, robust loss and termination rules of [`LevenbergMarquardt`](crate::LevenbergMarquardt)
//! (`docs/solver.md`), but solves each damped system by eliminating the blocks with a Schur
//! complement: its cost grows linearly with `K`, where a dense solve grows with `K³`
//! (`docs/solver.md` § Block-arrow problems).
//!
//! The robust loss applies to the blocks' residuals (`loss_block_size` rows at a time); the
//! shared-only residuals `r_0` are always plain least squares: they are priors, not data.
//!
//! # Example
//!
//! Three lines `y = a_k t + b` with their own slopes and a common intercept:
//!
//! ```
//! use anatomik_solvers::arrow::{ArrowJacobian, ArrowLayout, ArrowLm, ArrowProblem, ArrowWorkspace};
//! use anatomik_solvers::EvalError;
//! use nalgebra::DVector;
//!
//! struct Lines { layout: ArrowLayout, t: Vec<f64>, y: Vec<Vec<f64>> }
//! impl ArrowProblem for Lines {
//!     fn layout(&self) -> &ArrowLayout { &self.layout }
//!     fn evaluate(&mut self, x: &DVector<f64>, r: &mut DVector<f64>, mut jac: Option<&mut ArrowJacobian>)
//!         -> Result<(), EvalError> {
//!         let b = x[3];
//!         for k in 0..3 {
//!             for (i, &t) in self.t.iter().enumerate() {
//!                 r[4 * k + i] = x[k] * t + b - self.y[k][i];
//!                 if let Some(j) = jac.as_deref_mut() {
//!                     let (pose, shared) = j.block_mut(k);
//!                     pose[(i, 0)] = t;
//!                     shared[(i, 0)] = 1.0;
//!                 }
//!             }
//!         }
//!         Ok(())
//!     }
//! }
//!
//! let t = vec![0.0, 1.0, 2.0, 3.0];
//! let y = (1..=3).map(|a| t.iter().map(|t| a as f64 * t + 0.5).collect()).collect();
//! let layout = ArrowLayout::new(&[(1, 4); 3], 1, 0);
//! let mut p = Lines { layout: layout.clone(), t, y };
//! let mut x = DVector::zeros(4);
//! let report = ArrowLm::default().minimize(&mut p, &mut x, None, &mut ArrowWorkspace::new(&layout));
//! assert!(report.termination.is_success());
//! assert!((x[1] - 2.0).abs() < 1e-9 && (x[3] - 0.5).abs() < 1e-9);
//! ```

mod normal;
mod run;

use std::ops::Range;

use nalgebra::{DMatrix, DVector};

pub use run::{ArrowLm, ArrowWorkspace};

use crate::{EvalError, Problem};

/// The sizes of an arrow problem: per block its parameters `n_k` and residuals `m_k`, the
/// shared parameters `n_s` and the shared-only residuals `m_0`.
///
/// Parameters are laid out `[x_0, …, x_{K−1}, s]` and residuals `[r_0, …, r_{K−1}, r_shared]`.
///
/// # Example
///
/// ```
/// use anatomik_solvers::arrow::ArrowLayout;
/// let l = ArrowLayout::new(&[(2, 6), (3, 9)], 4, 1);
/// assert_eq!((l.num_params(), l.num_residuals()), (9, 16));
/// assert_eq!(l.block_params(1), 2..5);
/// assert_eq!(l.shared_params(), 5..9);
/// assert_eq!(l.shared_rows(), 15..16);
/// ```
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ArrowLayout {
    np: Vec<usize>,
    mp: Vec<usize>,
    ns: usize,
    m0: usize,
    poff: Vec<usize>,
    roff: Vec<usize>,
}

impl ArrowLayout {
    /// A layout of `blocks` = `(parameters, residuals)` per block, `shared` parameters and
    /// `shared_residuals` shared-only residuals.
    pub fn new(blocks: &[(usize, usize)], shared: usize, shared_residuals: usize) -> ArrowLayout {
        let (mut poff, mut roff) = (Vec::new(), Vec::new());
        let (mut p, mut r) = (0, 0);
        for &(n, m) in blocks {
            poff.push(p);
            roff.push(r);
            p += n;
            r += m;
        }
        poff.push(p);
        roff.push(r);
        ArrowLayout {
            np: blocks.iter().map(|b| b.0).collect(),
            mp: blocks.iter().map(|b| b.1).collect(),
            ns: shared,
            m0: shared_residuals,
            poff,
            roff,
        }
    }

    /// `K`, the number of blocks.
    pub fn num_blocks(&self) -> usize {
        self.np.len()
    }

    /// All parameters, `Σ n_k + n_s`.
    pub fn num_params(&self) -> usize {
        self.poff[self.np.len()] + self.ns
    }

    /// All residuals, `Σ m_k + m_0`.
    pub fn num_residuals(&self) -> usize {
        self.roff[self.np.len()] + self.m0
    }

    /// The parameters of block `k` in `x`.
    pub fn block_params(&self, k: usize) -> Range<usize> {
        self.poff[k]..self.poff[k + 1]
    }

    /// The residual rows of block `k`.
    pub fn block_rows(&self, k: usize) -> Range<usize> {
        self.roff[k]..self.roff[k + 1]
    }

    /// The shared parameters in `x`.
    pub fn shared_params(&self) -> Range<usize> {
        let a = self.poff[self.np.len()];
        a..a + self.ns
    }

    /// The shared-only residual rows.
    pub fn shared_rows(&self) -> Range<usize> {
        let a = self.roff[self.np.len()];
        a..a + self.m0
    }

    pub(crate) fn np(&self) -> &[usize] {
        &self.np
    }

    pub(crate) fn mp(&self) -> &[usize] {
        &self.mp
    }

    pub(crate) fn ns(&self) -> usize {
        self.ns
    }

    pub(crate) fn m0(&self) -> usize {
        self.m0
    }
}

/// The Jacobian of an arrow problem, block by block: `J_k` (`m_k × n_k`), `B_k` (`m_k × n_s`)
/// and `C` (`m_0 × n_s`). The solver hands it over filled with zeros.
///
/// # Example
///
/// ```
/// use anatomik_solvers::arrow::{ArrowJacobian, ArrowLayout};
/// let layout = ArrowLayout::new(&[(1, 2), (1, 2)], 1, 1);
/// let mut j = ArrowJacobian::new(&layout);
/// let (pose, shared) = j.block_mut(1);
/// pose[(0, 0)] = 2.0;
/// shared[(1, 0)] = 3.0;
/// j.shared_only_mut()[(0, 0)] = 4.0;
/// let dense = j.to_dense(&layout);
/// assert_eq!(dense.shape(), (5, 3));
/// assert_eq!((dense[(2, 1)], dense[(3, 2)], dense[(4, 2)]), (2.0, 3.0, 4.0));
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct ArrowJacobian {
    pub(crate) pose: Vec<DMatrix<f64>>,
    pub(crate) shared: Vec<DMatrix<f64>>,
    pub(crate) prior: DMatrix<f64>,
}

impl ArrowJacobian {
    /// Zero blocks for `layout`.
    pub fn new(layout: &ArrowLayout) -> ArrowJacobian {
        ArrowJacobian {
            pose: (0..layout.num_blocks())
                .map(|k| DMatrix::zeros(layout.mp[k], layout.np[k]))
                .collect(),
            shared: (0..layout.num_blocks())
                .map(|k| DMatrix::zeros(layout.mp[k], layout.ns))
                .collect(),
            prior: DMatrix::zeros(layout.m0, layout.ns),
        }
    }

    /// `(J_k, B_k)` of block `k`, to write.
    pub fn block_mut(&mut self, k: usize) -> (&mut DMatrix<f64>, &mut DMatrix<f64>) {
        (&mut self.pose[k], &mut self.shared[k])
    }

    /// `(J_k, B_k)` of block `k`.
    pub fn block(&self, k: usize) -> (&DMatrix<f64>, &DMatrix<f64>) {
        (&self.pose[k], &self.shared[k])
    }

    /// `C`, the Jacobian of the shared-only residuals, to write.
    pub fn shared_only_mut(&mut self) -> &mut DMatrix<f64> {
        &mut self.prior
    }

    /// `C`.
    pub fn shared_only(&self) -> &DMatrix<f64> {
        &self.prior
    }

    /// Sets every entry to zero.
    pub fn fill_zero(&mut self) {
        for m in self.pose.iter_mut().chain(self.shared.iter_mut()) {
            m.as_mut_slice().fill(0.0);
        }
        self.prior.as_mut_slice().fill(0.0);
    }

    /// `true` when every entry is finite.
    pub(crate) fn all_finite(&self) -> bool {
        self.pose
            .iter()
            .chain(&self.shared)
            .chain(std::iter::once(&self.prior))
            .all(|m| crate::linalg::all_finite(m.as_slice()))
    }

    /// The whole `m × n` Jacobian (allocates; for tests and checks).
    pub fn to_dense(&self, layout: &ArrowLayout) -> DMatrix<f64> {
        let mut d = DMatrix::zeros(layout.num_residuals(), layout.num_params());
        let s = layout.shared_params();
        for k in 0..layout.num_blocks() {
            let rows = layout.block_rows(k);
            let p = layout.block_params(k);
            d.view_mut((rows.start, p.start), (rows.len(), p.len()))
                .copy_from(&self.pose[k]);
            d.view_mut((rows.start, s.start), (rows.len(), s.len()))
                .copy_from(&self.shared[k]);
        }
        let rows = layout.shared_rows();
        d.view_mut((rows.start, s.start), (rows.len(), s.len()))
            .copy_from(&self.prior);
        d
    }
}

/// A least-squares problem with the arrow structure (see the [module](self) documentation).
///
/// As for [`Problem`], the solver sets the parameters once per point and asks for the
/// residuals and, when it needs it, the Jacobian blocks in the same call.
pub trait ArrowProblem {
    /// The sizes; constant during a solve.
    fn layout(&self) -> &ArrowLayout;

    /// Sets the parameters to `x` (layout `[x_0, …, x_{K−1}, s]`) and fills `residuals` and,
    /// when `jacobian` is `Some`, its blocks (handed over zero-filled).
    ///
    /// # Errors
    /// [`EvalError`]: "cannot evaluate here", a rejected step (at the start: the solve stops
    /// with [`Termination::EvaluationFailed`](crate::Termination::EvaluationFailed)).
    fn evaluate(
        &mut self,
        x: &DVector<f64>,
        residuals: &mut DVector<f64>,
        jacobian: Option<&mut ArrowJacobian>,
    ) -> Result<(), EvalError>;

    /// Writes `x ⊕ step` into `out`; plain addition by default (see [`Problem::retract`]).
    fn retract(&self, x: &DVector<f64>, step: &DVector<f64>, out: &mut DVector<f64>) {
        out.copy_from(x);
        *out += step;
    }
}

impl<P: ArrowProblem + ?Sized> ArrowProblem for &mut P {
    fn layout(&self) -> &ArrowLayout {
        (**self).layout()
    }
    fn evaluate(
        &mut self,
        x: &DVector<f64>,
        residuals: &mut DVector<f64>,
        jacobian: Option<&mut ArrowJacobian>,
    ) -> Result<(), EvalError> {
        (**self).evaluate(x, residuals, jacobian)
    }
    fn retract(&self, x: &DVector<f64>, step: &DVector<f64>, out: &mut DVector<f64>) {
        (**self).retract(x, step, out)
    }
}

/// An arrow problem seen as a dense [`Problem`]: the whole Jacobian assembled from the blocks.
/// For checks ([`numdiff::check_jacobian`](crate::numdiff::check_jacobian) of the block
/// Jacobians) and for comparing [`ArrowLm`] with [`LevenbergMarquardt`](crate::LevenbergMarquardt).
///
/// # Example
///
/// ```
/// use anatomik_solvers::arrow::{ArrowJacobian, ArrowLayout, ArrowProblem, DenseArrow};
/// use anatomik_solvers::{numdiff, EvalError};
/// use nalgebra::DVector;
/// struct Sq(ArrowLayout);   // r_0 = x_0 s, r_1 = x_1 + s²
/// impl ArrowProblem for Sq {
///     fn layout(&self) -> &ArrowLayout { &self.0 }
///     fn evaluate(&mut self, x: &DVector<f64>, r: &mut DVector<f64>, j: Option<&mut ArrowJacobian>)
///         -> Result<(), EvalError> {
///         r[0] = x[0] * x[2];
///         r[1] = x[1] + x[2] * x[2];
///         if let Some(j) = j {
///             let (p, s) = j.block_mut(0); p[(0, 0)] = x[2]; s[(0, 0)] = x[0];
///             let (p, s) = j.block_mut(1); p[(0, 0)] = 1.0; s[(0, 0)] = 2.0 * x[2];
///         }
///         Ok(())
///     }
/// }
/// let mut p = Sq(ArrowLayout::new(&[(1, 1), (1, 1)], 1, 0));
/// let check = numdiff::check_jacobian(&mut DenseArrow::new(&mut p), &DVector::from_vec(vec![0.3, -1.0, 2.0]), 1e-6);
/// assert!(check.is_within(1e-8));
/// ```
#[derive(Debug)]
pub struct DenseArrow<P: ArrowProblem> {
    problem: P,
    jac: ArrowJacobian,
}

impl<P: ArrowProblem> DenseArrow<P> {
    /// Wraps `problem`.
    pub fn new(problem: P) -> Self {
        let jac = ArrowJacobian::new(problem.layout());
        DenseArrow { problem, jac }
    }

    /// The wrapped problem.
    pub fn into_inner(self) -> P {
        self.problem
    }
}

impl<P: ArrowProblem> Problem for DenseArrow<P> {
    fn num_params(&self) -> usize {
        self.problem.layout().num_params()
    }
    fn num_residuals(&self) -> usize {
        self.problem.layout().num_residuals()
    }
    fn evaluate(
        &mut self,
        x: &DVector<f64>,
        residuals: &mut DVector<f64>,
        jacobian: Option<&mut DMatrix<f64>>,
    ) -> Result<(), EvalError> {
        match jacobian {
            None => self.problem.evaluate(x, residuals, None),
            Some(j) => {
                self.jac.fill_zero();
                self.problem.evaluate(x, residuals, Some(&mut self.jac))?;
                j.copy_from(&self.jac.to_dense(self.problem.layout()));
                Ok(())
            }
        }
    }
    fn retract(&self, x: &DVector<f64>, step: &DVector<f64>, out: &mut DVector<f64>) {
        self.problem.retract(x, step, out)
    }
}
