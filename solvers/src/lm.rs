//! The Levenberg–Marquardt trust-region solver (MINPACK `lmder`, Moré 1978) with box bounds,
//! robust reweighting and a manifold retraction. `docs/solver.md` derives every formula used
//! here.

use nalgebra::{DMatrix, DVector};

use crate::linalg::{
    all_finite, apply_qt, axpy, cholesky_upper, dot, dot2, norm, qrfac, qrsolv, solve_upper,
    solve_upper_transpose, sym_quad_form_upper,
};
use crate::workspace::RunState;
use crate::{
    Bounds, ConfigError, IterationState, LinearSolver, LmBuilder, LmConfig, NoObserver, Observer,
    ObserverAction, Problem, Report, Termination, Workspace,
};

const EPSMCH: f64 = f64::EPSILON;
const DWARF: f64 = f64::MIN_POSITIVE;
/// A Cholesky pivot `d_k ≤ tol · A_kk` means "singular to working precision". For the
/// undamped (Gauss–Newton) system the threshold is loose: the normal-equation step then has a
/// relative error of at most about `ε / tol ≈ 2e-6`; below it the iteration falls back to QR,
/// whose pivoted factorisation handles rank deficiency the way MINPACK does (measured on MGH
/// Powell singular: 486 iterations with `64 ε`, 57 with `1e-10`).
const GN_PIVOT_TOL: f64 = 1e-10;
const DAMPED_PIVOT_TOL: f64 = 4.0 * EPSMCH;

/// A bounded, robust Levenberg–Marquardt solver for small dense least-squares problems.
///
/// The algorithm is MINPACK's `lmder` (Moré 1978): a trust region of radius Δ in the scaled norm
/// `‖D p‖`, λ found by Moré's safeguarded Newton iteration on `‖D p(λ)‖ = Δ`, the ratio of
/// actual to predicted reduction to update Δ, and the `ftol`/`xtol`/`gtol` tests. Added to it:
/// box bounds by an active set plus projection, robust losses by reweighting, a retraction for
/// manifold parameters, and a choice of linear solver. See `docs/solver.md`.
///
/// The solver is an immutable, validated configuration. Buffers live in a caller-owned
/// [`Workspace`], so a solve allocates nothing.
///
/// # Example
///
/// Rosenbrock's function, with and without the bound `x₀ ≤ 0.5`:
///
/// ```
/// use anatomik_solvers::{Bounds, EvalError, LevenbergMarquardt, Problem, Workspace};
/// use nalgebra::{DMatrix, DVector};
///
/// struct Rosenbrock;
/// impl Problem for Rosenbrock {
///     fn num_params(&self) -> usize { 2 }
///     fn num_residuals(&self) -> usize { 2 }
///     fn evaluate(&mut self, x: &DVector<f64>, r: &mut DVector<f64>, j: Option<&mut DMatrix<f64>>)
///         -> Result<(), EvalError> {
///         r[0] = 10.0 * (x[1] - x[0] * x[0]);
///         r[1] = 1.0 - x[0];
///         if let Some(j) = j {
///             j[(0, 0)] = -20.0 * x[0]; j[(0, 1)] = 10.0;
///             j[(1, 0)] = -1.0;         j[(1, 1)] = 0.0;
///         }
///         Ok(())
///     }
/// }
///
/// let lm = LevenbergMarquardt::builder().tolerances(1e-14).build()?;
/// let mut ws = Workspace::new(2, 2);
///
/// let mut x = DVector::from_vec(vec![-1.2, 1.0]);
/// let report = lm.minimize(&mut Rosenbrock, &mut x, None, &mut ws);
/// assert!(report.termination.is_success());
/// assert!((x[0] - 1.0).abs() < 1e-8 && (x[1] - 1.0).abs() < 1e-8);
///
/// let mut bounds = Bounds::unbounded(2);
/// bounds.set(0, f64::NEG_INFINITY, 0.5)?;
/// let mut x = DVector::from_vec(vec![-1.2, 1.0]);
/// let report = lm.minimize(&mut Rosenbrock, &mut x, Some(&bounds), &mut ws);
/// assert!((x[0] - 0.5).abs() < 1e-12 && (x[1] - 0.25).abs() < 1e-8);
/// assert!((report.final_cost - 0.125).abs() < 1e-12);
/// # Ok::<(), anatomik_solvers::ConfigError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct LevenbergMarquardt {
    config: LmConfig,
}

impl Default for LevenbergMarquardt {
    /// The solver with [`LmConfig::default`], which is valid.
    fn default() -> Self {
        LevenbergMarquardt {
            config: LmConfig::default(),
        }
    }
}

impl LevenbergMarquardt {
    /// A solver with a validated configuration.
    ///
    /// # Errors
    ///
    /// As [`LmConfig::validate`].
    ///
    /// # Example
    ///
    /// ```
    /// use anatomik_solvers::{LevenbergMarquardt, LmConfig};
    /// let lm = LevenbergMarquardt::new(LmConfig { max_iterations: 10, ..LmConfig::default() })?;
    /// assert!(LevenbergMarquardt::new(LmConfig { xtol: f64::NAN, ..LmConfig::default() }).is_err());
    /// # Ok::<(), anatomik_solvers::ConfigError>(())
    /// ```
    pub fn new(config: LmConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        Ok(LevenbergMarquardt { config })
    }

    /// A builder starting from [`LmConfig::default`].
    ///
    /// # Example
    ///
    /// ```
    /// let lm = anatomik_solvers::LevenbergMarquardt::builder().gtol(0.0).build()?;
    /// # Ok::<(), anatomik_solvers::ConfigError>(())
    /// ```
    pub fn builder() -> LmBuilder {
        LmBuilder::default()
    }

    /// The configuration.
    ///
    /// # Example
    ///
    /// ```
    /// let lm = anatomik_solvers::LevenbergMarquardt::default();
    /// assert_eq!(lm.config().max_iterations, 100);
    /// ```
    pub fn config(&self) -> &LmConfig {
        &self.config
    }

    /// Minimises the cost of `problem` from `x`, within `bounds`; `x` receives the solution.
    ///
    /// A starting point outside the bounds is first projected onto them. A `ws` of the wrong
    /// size is resized (the only case in which a solve allocates). Size mismatches between `x`,
    /// the problem, the bounds and the loss blocks, and a non-finite `x`, give
    /// [`Termination::InvalidInput`] without any evaluation and leave `x` unchanged.
    ///
    /// # Example
    ///
    /// ```
    /// use anatomik_solvers::{EvalError, LevenbergMarquardt, Problem, Termination, Workspace};
    /// use nalgebra::{DMatrix, DVector};
    /// struct Sq;   // r = x² − 4
    /// impl Problem for Sq {
    ///     fn num_params(&self) -> usize { 1 }
    ///     fn num_residuals(&self) -> usize { 1 }
    ///     fn evaluate(&mut self, x: &DVector<f64>, r: &mut DVector<f64>, j: Option<&mut DMatrix<f64>>)
    ///         -> Result<(), EvalError> {
    ///         r[0] = x[0] * x[0] - 4.0;
    ///         if let Some(j) = j { j[(0, 0)] = 2.0 * x[0]; }
    ///         Ok(())
    ///     }
    /// }
    /// let lm = LevenbergMarquardt::default();
    /// let mut x = DVector::from_vec(vec![1.0]);
    /// let report = lm.minimize(&mut Sq, &mut x, None, &mut Workspace::new(1, 1));
    /// assert!(report.termination.is_success() && (x[0] - 2.0).abs() < 1e-9);
    /// let mut wrong = DVector::from_vec(vec![1.0, 2.0]);
    /// let report = lm.minimize(&mut Sq, &mut wrong, None, &mut Workspace::new(1, 1));
    /// assert_eq!(report.termination, Termination::InvalidInput);
    /// ```
    pub fn minimize<P: Problem + ?Sized>(
        &self,
        problem: &mut P,
        x: &mut DVector<f64>,
        bounds: Option<&Bounds>,
        ws: &mut Workspace,
    ) -> Report {
        self.minimize_observed(problem, x, bounds, ws, &mut NoObserver)
    }

    /// As [`minimize`](Self::minimize), calling `observer` once per iteration (see
    /// [`IterationState`]); it may stop the solve.
    ///
    /// # Example
    ///
    /// ```
    /// use anatomik_solvers::{EvalError, IterationState, LevenbergMarquardt, ObserverAction, Problem, Workspace};
    /// use nalgebra::{DMatrix, DVector};
    /// struct Sq;
    /// impl Problem for Sq {
    ///     fn num_params(&self) -> usize { 1 }
    ///     fn num_residuals(&self) -> usize { 1 }
    ///     fn evaluate(&mut self, x: &DVector<f64>, r: &mut DVector<f64>, j: Option<&mut DMatrix<f64>>)
    ///         -> Result<(), EvalError> {
    ///         r[0] = x[0] * x[0] - 4.0;
    ///         if let Some(j) = j { j[(0, 0)] = 2.0 * x[0]; }
    ///         Ok(())
    ///     }
    /// }
    /// let mut costs = Vec::new();
    /// let mut x = DVector::from_vec(vec![1.0]);
    /// LevenbergMarquardt::default().minimize_observed(&mut Sq, &mut x, None, &mut Workspace::new(1, 1),
    ///     &mut |s: &IterationState<'_>| { costs.push(s.cost); ObserverAction::Continue });
    /// assert!(costs.windows(2).all(|w| w[1] <= w[0]));   // the cost never increases
    /// ```
    pub fn minimize_observed<P: Problem + ?Sized, O: Observer + ?Sized>(
        &self,
        problem: &mut P,
        x: &mut DVector<f64>,
        bounds: Option<&Bounds>,
        ws: &mut Workspace,
        observer: &mut O,
    ) -> Report {
        let mut run = Run {
            config: &self.config,
            problem,
            bounds,
            ws,
        };
        if let Err(t) = run.start(x) {
            if t != Termination::InvalidInput {
                x.copy_from(&run.ws.x);
            }
            return run.report(t);
        }
        let termination = loop {
            run.prepare();
            if observer.observe(&run.iteration_state()) == ObserverAction::Stop {
                break Termination::StoppedByObserver;
            }
            if let Some(t) = run.check() {
                break t;
            }
            if let Some(t) = run.iterate() {
                break t;
            }
        };
        x.copy_from(&run.ws.x);
        run.report(termination)
    }
}

/// One solve in progress: the configuration, the problem, the bounds and the workspace that
/// holds all state. The argmin adapter drives it one iteration at a time.
pub(crate) struct Run<'a, P: Problem + ?Sized> {
    pub config: &'a LmConfig,
    pub problem: &'a mut P,
    pub bounds: Option<&'a Bounds>,
    pub ws: &'a mut Workspace,
}

impl<P: Problem + ?Sized> Run<'_, P> {
    /// The cost `½ Σ_b ρ(‖r_b‖²)` of raw residuals.
    fn cost_of(&self, r: &[f64]) -> f64 {
        let loss = self.config.loss;
        if loss.is_linear() {
            return 0.5 * dot(r, r);
        }
        let mut total = 0.0;
        for block in r.chunks_exact(self.config.loss_block_size) {
            total += loss.evaluate(dot(block, block)).0;
        }
        0.5 * total
    }

    /// Validates the input, projects and evaluates the starting point.
    pub fn start(&mut self, x0: &DVector<f64>) -> Result<(), Termination> {
        let n = self.problem.num_params();
        let m = self.problem.num_residuals();
        let bounds_ok = self.bounds.is_none_or(|b| b.len() == n);
        let blocks_ok =
            self.config.loss.is_linear() || m.is_multiple_of(self.config.loss_block_size);
        if n == 0
            || m == 0
            || x0.len() != n
            || !bounds_ok
            || !blocks_ok
            || !all_finite(x0.as_slice())
        {
            return Err(Termination::InvalidInput);
        }
        self.ws.ensure(n, m);
        let ws = &mut *self.ws;
        ws.state = Default::default();
        ws.state.initial_cost = f64::NAN;
        ws.state.cost = f64::NAN;
        ws.state.gradient_norm = f64::NAN;
        ws.state.first_iteration = true;
        ws.x.copy_from(x0);
        if let Some(b) = self.bounds {
            b.project(&mut ws.x);
        }
        ws.state.evaluations = 1;
        ws.state.jacobian_evaluations = 1;
        // The declared structure: outside the previous problem's rows both Jacobian buffers
        // are zero; clear what it could write that this one may not, then keep the invariant
        // by zeroing only the declared rows before each evaluation.
        for j in 0..n {
            let r = self.problem.jacobian_rows(j);
            let lo = r.start.min(m);
            let new = (lo, r.end.clamp(lo, m));
            let old = ws.jac_rows[j];
            if old != new {
                for buf in [&mut ws.jac, &mut ws.jac_trial] {
                    buf.as_mut_slice()[j * m + old.0..j * m + old.1].fill(0.0);
                }
                ws.jac_rows[j] = new;
            }
        }
        clear_rows(&mut ws.jac, &ws.jac_rows);
        let ok = self
            .problem
            .evaluate(&ws.x, &mut ws.r, Some(&mut ws.jac))
            .is_ok()
            && finite_rows(&ws.jac, &ws.jac_rows);
        let cost = if ok {
            self.cost_of(self.ws.r.as_slice())
        } else {
            f64::NAN
        };
        if !cost.is_finite() {
            return Err(Termination::EvaluationFailed);
        }
        self.ws.state.initial_cost = cost;
        self.ws.state.cost = cost;
        Ok(())
    }

    /// At a new iterate: reweights residuals and Jacobian for the loss, computes the gradient,
    /// the column norms, the active set and the scaling. Idempotent until the next step.
    pub fn prepare(&mut self) {
        if self.ws.state.prepared {
            return;
        }
        let config = self.config;
        let ws = &mut *self.ws;
        let (n, m) = (ws.n, ws.m);
        if !config.loss.is_linear() {
            let bs = config.loss_block_size;
            let r = ws.r.as_mut_slice();
            for (block, w) in r.chunks_exact_mut(bs).zip(ws.row_w.chunks_exact_mut(bs)) {
                let (_, d) = config.loss.evaluate(dot(block, block));
                let sw = d.sqrt();
                for (ri, wi) in block.iter_mut().zip(w.iter_mut()) {
                    *ri *= sw;
                    *wi = sw;
                }
            }
            for col in ws.jac.as_mut_slice().chunks_exact_mut(m) {
                for (v, w) in col.iter_mut().zip(&ws.row_w) {
                    *v *= w;
                }
            }
        }
        let r = ws.r.as_slice();
        let st = &mut ws.state;
        st.rnorm = norm(r);
        // The rows between each column's first and last non-zero: IK Jacobians have long runs
        // of exact zeros (markers that do not move with a joint), and every product below only
        // runs over the overlap of these ranges.
        // Only the declared rows are scanned: the others are zero.
        for (j, col) in ws.jac.as_slice().chunks_exact(m).enumerate() {
            let (dlo, dhi) = ws.jac_rows[j];
            let rows = &col[dlo..dhi];
            let (lo, hi) = match rows.iter().position(|&v| v != 0.0) {
                Some(a) => {
                    let b = rows.iter().rev().position(|&v| v != 0.0).unwrap_or(0);
                    (dlo + a, dhi - b)
                }
                None => (m, m),
            };
            ws.row_lo[j] = lo;
            ws.row_hi[j] = hi;
            ws.grad[j] = dot(&col[lo..hi], &r[lo..hi]);
            ws.col_norm[j] = norm(&col[lo..hi]);
        }
        // Active set: a parameter at a bound whose descent direction −g points outward is held.
        // So is a parameter whose Jacobian column is exactly zero (a coordinate no present
        // observation depends on): its step is zero for every λ > 0, and leaving it out keeps
        // the free normal matrix non-singular (no QR fallback).
        let (mut nf, mut active, mut pg) = (0, 0, 0.0_f64);
        for j in 0..n {
            let g = ws.grad[j];
            let held = match self.bounds {
                Some(b) => {
                    let (lo, hi, xj) = (b.lower()[j], b.upper()[j], ws.x[j]);
                    let (at_lo, at_hi) = (xj <= lo, xj >= hi);
                    (at_lo && (at_hi || g > 0.0)) || (at_hi && g < 0.0)
                }
                None => false,
            };
            if ws.row_lo[j] == m {
                // No non-zero entry: held, but not a bound contact.
            } else if held {
                active += 1;
            } else {
                ws.free[nf] = j;
                nf += 1;
                pg = pg.max(g.abs());
            }
        }
        st.nf = nf;
        st.active = active;
        st.gradient_norm = pg;
        // MINPACK's scaled gradient test: the largest cosine between r̃ and a free column.
        let mut gcos = 0.0_f64;
        if st.rnorm > 0.0 {
            for &j in &ws.free[..nf] {
                if ws.col_norm[j] > 0.0 {
                    gcos = gcos.max(ws.grad[j].abs() / (ws.col_norm[j] * st.rnorm));
                }
            }
        }
        st.gcos = gcos;
        // Scaling D (MINPACK mode 1) and, on the first iteration, the initial radius.
        if config.scale_diag {
            if st.first_iteration {
                for j in 0..n {
                    ws.diag[j] = if ws.col_norm[j] > 0.0 {
                        ws.col_norm[j]
                    } else {
                        1.0
                    };
                }
            } else {
                for j in 0..n {
                    ws.diag[j] = ws.diag[j].max(ws.col_norm[j]);
                }
            }
        } else {
            ws.diag.fill(1.0);
        }
        if st.first_iteration && st.iterations == 0 {
            st.xnorm = scaled_norm(&ws.diag, ws.x.as_slice());
            st.delta = if st.xnorm > 0.0 {
                config.factor * st.xnorm
            } else {
                config.factor
            };
        }
        st.prepared = true;
    }

    /// The tests made at the top of an iteration: a pending convergence, the gradient test and
    /// the iteration limit.
    pub fn check(&mut self) -> Option<Termination> {
        let st = &self.ws.state;
        if let Some(t) = st.pending {
            return Some(t);
        }
        if st.cost <= 0.0 || st.nf == 0 || st.gcos <= self.config.gtol {
            return Some(Termination::Gtol);
        }
        if st.iterations >= self.config.max_iterations {
            return Some(Termination::MaxIterations);
        }
        if st.evaluations >= self.config.max_evaluations {
            return Some(Termination::MaxEvaluations);
        }
        None
    }

    /// The observer's view of the current iterate.
    pub fn iteration_state(&self) -> IterationState<'_> {
        let st = &self.ws.state;
        IterationState {
            iteration: st.iterations,
            cost: st.cost,
            lambda: st.par,
            gradient_norm: st.gradient_norm,
            x: &self.ws.x,
            step_norm: st.step_norm,
            radius: st.delta,
            evaluations: st.evaluations,
            active_bounds: st.active,
        }
    }

    /// The report for a solve that stopped with `termination`.
    pub fn report(&self, termination: Termination) -> Report {
        report_of(&self.ws.state, termination)
    }

    /// Builds the compact (free-parameter) linear-algebra data for this Jacobian. Cholesky: the
    /// scaled normal matrix and, once per Jacobian, the Gauss–Newton step; when the undamped
    /// system is singular to working precision this iteration falls back to QR. QR: MINPACK's
    /// pivoted factorisation.
    fn factorize(&mut self) {
        let ws = &mut *self.ws;
        let (n, m, nf) = (ws.n, ws.m, ws.state.nf);
        for a in 0..nf {
            ws.diag_f[a] = ws.diag[ws.free[a]];
        }
        ws.state.use_qr = true;
        ws.state.normal_ready = false;
        if self.config.linear_solver == LinearSolver::Cholesky {
            self.build_normal();
            let ws = &mut *self.ws;
            for a in 0..nf {
                ws.rhs[a] = -ws.grad[ws.free[a]] / ws.diag_f[a];
            }
            // The Gauss–Newton step and the λ = 0 Newton term of Moré's iteration, once.
            for a in 0..nf {
                ws.chol[a * n..a * n + a + 1].copy_from_slice(&ws.normal[a * n..a * n + a + 1]);
            }
            if cholesky_upper(&mut ws.chol, n, nf, GN_PIVOT_TOL) {
                let q = &mut ws.q_gn[..nf];
                q.copy_from_slice(&ws.rhs[..nf]);
                solve_upper_transpose(&ws.chol, n, nf, q);
                solve_upper(&ws.chol, n, nf, q);
                let dxnorm = norm(q);
                let w = &mut ws.w[..nf];
                for (wi, qi) in w.iter_mut().zip(q.iter()) {
                    *wi = qi / dxnorm;
                }
                solve_upper_transpose(&ws.chol, n, nf, w);
                ws.state.gn_dxnorm = dxnorm;
                ws.state.gn_newton = norm(w);
                ws.state.use_qr = !(dxnorm.is_finite() && ws.state.gn_newton.is_finite());
            }
        }
        let ws = &mut *self.ws;
        if ws.state.use_qr {
            let rows = m.max(n);
            let jac = ws.jac.as_slice();
            for a in 0..nf {
                let ja = ws.free[a];
                let dst = &mut ws.qr[a * rows..(a + 1) * rows];
                dst[..m].copy_from_slice(&jac[ja * m..(ja + 1) * m]);
                dst[m..].fill(0.0);
            }
            qrfac(
                &mut ws.qr,
                rows,
                rows,
                nf,
                &mut ws.ipvt,
                &mut ws.rdiag,
                &mut ws.acnorm,
                &mut ws.wa1,
            );
            ws.qtr[..m].copy_from_slice(ws.r.as_slice());
            ws.qtr[m..].fill(0.0);
            apply_qt(&ws.qr, rows, rows, nf, &mut ws.qtr);
            for a in 0..nf {
                ws.rmat[a * n..a * n + a].copy_from_slice(&ws.qr[a * rows..a * rows + a]);
                ws.rmat[a + a * n] = ws.rdiag[a];
                ws.rhs[a] = ws.qtr[a];
            }
        }
    }

    /// Moré's λ iteration for the current radius. Leaves the compact step in `p_free` and
    /// returns `(‖D p‖, ‖J̃ p‖²)`.
    fn lm_step(&mut self) -> (f64, f64) {
        let ws = &mut *self.ws;
        let (n, nf) = (ws.n, ws.state.nf);
        let delta = ws.state.delta;
        let mut par = ws.state.par;
        if !ws.state.use_qr {
            let q = &mut ws.q[..nf];
            let w = &mut ws.w[..nf];
            let rhs = &ws.rhs[..nf];
            let normal = &ws.normal;
            let chol = &mut ws.chol;
            let factor = |chol: &mut [f64], par: f64| -> bool {
                for a in 0..nf {
                    chol[a * n..a * n + a + 1].copy_from_slice(&normal[a * n..a * n + a + 1]);
                    chol[a + a * n] += par;
                }
                cholesky_upper(chol, n, nf, DAMPED_PIVOT_TOL)
            };
            let dxnorm_gn = ws.state.gn_dxnorm;
            let mut fp = dxnorm_gn - delta;
            if fp <= 0.1 * delta {
                // The Gauss–Newton step is inside the trust region.
                par = 0.0;
                q.copy_from_slice(&ws.q_gn[..nf]);
            } else {
                let t = ws.state.gn_newton;
                let mut parl = ((fp / delta) / t) / t;
                let gnorm = norm(rhs);
                let mut paru = gnorm / delta;
                if paru == 0.0 {
                    paru = DWARF / delta.min(0.1);
                }
                par = par.max(parl).min(paru);
                if par == 0.0 {
                    par = gnorm / dxnorm_gn;
                }
                let mut iter = 0;
                loop {
                    iter += 1;
                    if par == 0.0 {
                        par = DWARF.max(0.001 * paru);
                    }
                    if !factor(chol, par) {
                        // Singular to working precision even with this λ: raise it.
                        parl = parl.max(par);
                        par = if par < paru {
                            (par * paru).sqrt().max(10.0 * par)
                        } else {
                            10.0 * par
                        };
                        if iter < 60 && par.is_finite() {
                            continue;
                        }
                        // Give up on λ: a steepest-descent step of length Δ.
                        for (qi, ri) in q.iter_mut().zip(rhs) {
                            *qi = ri * (delta / gnorm.max(DWARF));
                        }
                        break;
                    }
                    q.copy_from_slice(rhs);
                    solve_upper_transpose(chol, n, nf, q);
                    solve_upper(chol, n, nf, q);
                    let dxnorm = norm(q);
                    let temp = fp;
                    fp = dxnorm - delta;
                    if fp.abs() <= 0.1 * delta
                        || (parl == 0.0 && fp <= temp && temp < 0.0)
                        || iter >= 10
                    {
                        break;
                    }
                    // Moré's Newton correction: (fp/Δ) / ‖L⁻¹ q/‖q‖‖².
                    for (wi, qi) in w.iter_mut().zip(q.iter()) {
                        *wi = qi / dxnorm;
                    }
                    solve_upper_transpose(chol, n, nf, w);
                    let t = norm(w);
                    let parc = ((fp / delta) / t) / t;
                    if fp > 0.0 {
                        parl = parl.max(par);
                    }
                    if fp < 0.0 {
                        paru = paru.min(par);
                    }
                    par = parl.max(par + parc);
                }
            }
            ws.state.par = par;
            let qnorm = norm(q);
            let jpn2 = sym_quad_form_upper(normal, n, nf, q);
            for ((p, qa), d) in ws.p_free[..nf]
                .iter_mut()
                .zip(q.iter())
                .zip(&ws.diag_f[..nf])
            {
                *p = qa / d;
            }
            (qnorm, jpn2)
        } else {
            lmpar_qr(
                &mut ws.rmat,
                n,
                nf,
                &ws.ipvt[..nf],
                &ws.diag_f[..nf],
                &ws.rhs[..nf],
                delta,
                &mut par,
                &mut ws.p_free[..nf],
                &mut ws.sdiag[..nf],
                &mut ws.wa1[..nf],
                &mut ws.wa2[..nf],
                &mut ws.q[..nf],
            );
            ws.state.par = par;
            // MINPACK's x solves J x ≈ r; the step is its negative.
            for v in &mut ws.p_free[..nf] {
                *v = -*v;
            }
            let pnorm = scaled_norm(&ws.diag_f[..nf], &ws.p_free[..nf]);
            // ‖J̃ p‖ = ‖R Pᵀ p‖.
            let wa3 = &mut ws.w[..nf];
            wa3.fill(0.0);
            for j in 0..nf {
                let t = ws.p_free[ws.ipvt[j]];
                axpy(t, &ws.rmat[j * n..j * n + j + 1], &mut wa3[..j + 1]);
            }
            (pnorm, dot(wa3, wa3))
        }
    }

    /// Retracts `x` by `step` into `x_trial`, clips it into the box and records the step
    /// actually taken in `s`; marks the clipped free components in `clip`. Returns whether
    /// anything was clipped.
    fn take_step(&mut self) -> bool {
        let ws = &mut *self.ws;
        self.problem.retract(&ws.x, &ws.step, &mut ws.x_trial);
        ws.s.copy_from_slice(ws.step.as_slice());
        let Some(b) = self.bounds else {
            return false;
        };
        let mut clipped = false;
        for j in 0..ws.n {
            let (lo, hi) = (b.lower()[j], b.upper()[j]);
            let v = ws.x_trial[j];
            ws.clipped_at[j] = v < lo || v > hi;
            if ws.clipped_at[j] {
                let c = v.clamp(lo, hi);
                ws.x_trial[j] = c;
                ws.s[j] = c - ws.x[j];
                clipped = true;
            }
        }
        if clipped {
            for a in 0..ws.state.nf {
                ws.clip[a] |= ws.clipped_at[ws.free[a]];
            }
        }
        clipped
    }

    /// When the step leaves the box, fixes the clipped components at their bound and solves
    /// the damped model again, with the same λ, for the others:
    /// `(Hs_FF + λI) q_F = −(D⁻¹g)_F − Hs_FC q_C`, `q = D s`. Up to three passes, since the new
    /// step can clip further components. Keeps the plainly clipped step if a reduced system
    /// cannot be factored. Returns whether the final step is still clipped (it is).
    fn refine_clipped_step(&mut self) -> bool {
        if self.ws.state.use_qr && !self.ws.state.normal_ready {
            self.build_normal();
        }
        for _pass in 0..3 {
            let ws = &mut *self.ws;
            let (n, nf, par) = (ws.n, ws.state.nf, ws.state.par);
            let mut k = 0;
            for a in 0..nf {
                if !ws.clip[a] {
                    ws.sub[k] = a;
                    k += 1;
                }
            }
            if k == 0 {
                break;
            }
            // Reduced matrix and right-hand side, in the compact scaled coordinates.
            let hs = |a: usize, b: usize| ws.normal[a.min(b) + a.max(b) * n];
            for (u, &a) in ws.sub[..k].iter().enumerate() {
                let mut rhs = -ws.grad[ws.free[a]] / ws.diag_f[a];
                for c in 0..nf {
                    if ws.clip[c] {
                        rhs -= hs(a, c) * ws.diag_f[c] * ws.s[ws.free[c]];
                    }
                }
                ws.q[u] = rhs;
                for (v, &b) in ws.sub[..=u].iter().enumerate() {
                    ws.chol[v + u * n] = hs(a, b);
                }
                ws.chol[u + u * n] += par;
            }
            let tol = if par > 0.0 {
                DAMPED_PIVOT_TOL
            } else {
                GN_PIVOT_TOL
            };
            if !cholesky_upper(&mut ws.chol, n, k, tol) {
                break;
            }
            solve_upper_transpose(&ws.chol, n, k, &mut ws.q[..k]);
            solve_upper(&ws.chol, n, k, &mut ws.q[..k]);
            for a in 0..nf {
                let j = ws.free[a];
                ws.step[j] = if ws.clip[a] { ws.s[j] } else { 0.0 };
            }
            for (u, &a) in ws.sub[..k].iter().enumerate() {
                ws.step[ws.free[a]] = ws.q[u] / ws.diag_f[a];
            }
            let clip_count = ws.clip[..nf].iter().filter(|&&c| c).count();
            self.take_step();
            let ws = &*self.ws;
            if ws.clip[..nf].iter().filter(|&&c| c).count() == clip_count {
                break;
            }
        }
        true
    }

    /// The scaled normal matrix `Hs = D⁻¹ J̃ᵀJ̃ D⁻¹` of the free parameters (upper triangle) and
    /// `rhs = −D⁻¹ g`.
    fn build_normal(&mut self) {
        let ws = &mut *self.ws;
        let (n, m, nf) = (ws.n, ws.m, ws.state.nf);
        let jac = ws.jac.as_slice();
        let (lo, hi) = (&ws.row_lo, &ws.row_hi);
        // Column `j` restricted to the rows `r0..r1`.
        let col = |j: usize, r0: usize, r1: usize| &jac[j * m + r0..j * m + r1.max(r0)];
        // Two columns of the upper triangle at a time, sharing the loads of the other column.
        let mut a = 0;
        while a < nf {
            if a + 1 < nf {
                let (ja, jb) = (ws.free[a], ws.free[a + 1]);
                let (da, db) = (ws.diag_f[a], ws.diag_f[a + 1]);
                let (plo, phi) = (lo[ja].min(lo[jb]), hi[ja].max(hi[jb]));
                for c in 0..a {
                    let jc = ws.free[c];
                    let (r0, r1) = (plo.max(lo[jc]), phi.min(hi[jc]));
                    let (x, y) = dot2(col(ja, r0, r1), col(jb, r0, r1), col(jc, r0, r1));
                    ws.normal[c + a * n] = x / (da * ws.diag_f[c]);
                    ws.normal[c + (a + 1) * n] = y / (db * ws.diag_f[c]);
                }
                let (r0, r1) = (lo[ja].max(lo[jb]), hi[ja].min(hi[jb]));
                ws.normal[a + (a + 1) * n] = dot(col(ja, r0, r1), col(jb, r0, r1)) / (da * db);
                let (ca, cb) = (ws.col_norm[ja] / da, ws.col_norm[jb] / db);
                ws.normal[a + a * n] = ca * ca;
                ws.normal[(a + 1) + (a + 1) * n] = cb * cb;
                a += 2;
            } else {
                let ja = ws.free[a];
                let da = ws.diag_f[a];
                for c in 0..a {
                    let jc = ws.free[c];
                    let (r0, r1) = (lo[ja].max(lo[jc]), hi[ja].min(hi[jc]));
                    ws.normal[c + a * n] =
                        dot(col(ja, r0, r1), col(jc, r0, r1)) / (da * ws.diag_f[c]);
                }
                let ca = ws.col_norm[ja] / da;
                ws.normal[a + a * n] = ca * ca;
                a += 1;
            }
        }
        ws.state.normal_ready = true;
    }

    /// One outer iteration: factor, then try steps until one is accepted or a test stops the
    /// solve. Returns `Some` to stop now.
    pub fn iterate(&mut self) -> Option<Termination> {
        let config = self.config;
        self.ws.state.iterations += 1;
        self.factorize();
        let mut rejected = 0;
        loop {
            if self.ws.state.evaluations >= config.max_evaluations {
                return Some(Termination::MaxEvaluations);
            }
            let (pnorm, jpn2) = self.lm_step();
            let ws = &mut *self.ws;
            let (n, m, nf) = (ws.n, ws.m, ws.state.nf);
            if ws.state.first_iteration {
                ws.state.delta = ws.state.delta.min(pnorm);
            }
            ws.step.fill(0.0);
            for a in 0..nf {
                ws.step[ws.free[a]] = ws.p_free[a];
            }
            ws.clip[..nf].fill(false);
            let mut clipped = self.take_step();
            if clipped {
                clipped = self.refine_clipped_step();
            }
            let ws = &mut *self.ws;
            let speculative = config.speculative_jacobian;
            ws.state.evaluations += 1;
            let ok = if speculative {
                ws.state.jacobian_evaluations += 1;
                clear_rows(&mut ws.jac_trial, &ws.jac_rows);
                self.problem
                    .evaluate(&ws.x_trial, &mut ws.r_trial, Some(&mut ws.jac_trial))
                    .is_ok()
                    && finite_rows(&ws.jac_trial, &ws.jac_rows)
            } else {
                self.problem
                    .evaluate(&ws.x_trial, &mut ws.r_trial, None)
                    .is_ok()
            };
            let cost_new = if ok {
                self.cost_of(self.ws.r_trial.as_slice())
            } else {
                f64::INFINITY
            };
            let cost_new = if cost_new.is_finite() {
                cost_new
            } else {
                f64::INFINITY
            };
            let failed = !cost_new.is_finite();
            let ws = &mut *self.ws;
            let st = &mut ws.state;
            let cost = st.cost;
            let f2 = 2.0 * cost;
            let actred = if cost_new < 100.0 * cost {
                1.0 - cost_new / cost
            } else {
                -1.0
            };
            let (prered, dirder) = if clipped {
                // Model decrease of the clipped step: −(gᵀs + ½‖J̃s‖²).
                ws.js.as_mut_slice().fill(0.0);
                let jac = ws.jac.as_slice();
                let mut gs = 0.0;
                for j in 0..n {
                    if ws.s[j] != 0.0 {
                        axpy(ws.s[j], &jac[j * m..(j + 1) * m], &mut ws.js);
                        gs += ws.grad[j] * ws.s[j];
                    }
                }
                let js2 = dot(&ws.js, &ws.js);
                (-(2.0 * gs + js2) / f2, gs / f2)
            } else {
                let par = st.par;
                (
                    (jpn2 + 2.0 * par * pnorm * pnorm) / f2,
                    -(jpn2 + par * pnorm * pnorm) / f2,
                )
            };
            // A clipped step can have a non-positive model decrease; it is then rejected (in
            // MINPACK `prered > 0` always holds).
            let ratio = if prered > 0.0 { actred / prered } else { 0.0 };
            // A bound limits this step: it was clipped, or some component is held.
            let bound_limited = clipped || st.active > 0;
            update_trust_region(
                st,
                ratio,
                actred,
                dirder,
                cost_new >= 100.0 * cost,
                pnorm,
                bound_limited,
            );
            let accepted = ratio >= 1e-4;
            if accepted {
                std::mem::swap(&mut ws.x, &mut ws.x_trial);
                std::mem::swap(&mut ws.r, &mut ws.r_trial);
                if speculative {
                    std::mem::swap(&mut ws.jac, &mut ws.jac_trial);
                }
                st.xnorm = scaled_norm(&ws.diag, ws.x.as_slice());
                st.cost = cost_new;
                st.step_norm = if clipped {
                    scaled_norm(&ws.diag, &ws.s)
                } else {
                    pnorm
                };
                st.first_iteration = false;
                st.prepared = false;
            }
            let term = convergence(st, config, actred, prered, ratio, failed);
            if let Some(t) = term {
                if accepted && speculative {
                    st.pending = Some(t);
                    return None;
                }
                return Some(t);
            }
            if accepted {
                if !speculative {
                    if st.evaluations >= config.max_evaluations {
                        return Some(Termination::MaxEvaluations);
                    }
                    st.evaluations += 1;
                    st.jacobian_evaluations += 1;
                    clear_rows(&mut ws.jac, &ws.jac_rows);
                    let ok = self
                        .problem
                        .evaluate(&ws.x, &mut ws.r, Some(&mut ws.jac))
                        .is_ok()
                        && finite_rows(&ws.jac, &ws.jac_rows)
                        && all_finite(ws.r.as_slice());
                    if !ok {
                        return Some(Termination::EvaluationFailed);
                    }
                }
                return None;
            }
            rejected += 1;
            if rejected >= config.max_rejected_steps {
                return Some(Termination::MaxRejectedSteps);
            }
        }
    }
}

/// Zeroes the declared rows of every column of `jac` (`Workspace::jac_rows`).
fn clear_rows(jac: &mut DMatrix<f64>, rows: &[(usize, usize)]) {
    let m = jac.nrows();
    for (col, &(lo, hi)) in jac.as_mut_slice().chunks_exact_mut(m.max(1)).zip(rows) {
        col[lo..hi].fill(0.0);
    }
}

/// Whether the declared rows of every column of `jac` are finite (the others are zero).
fn finite_rows(jac: &DMatrix<f64>, rows: &[(usize, usize)]) -> bool {
    let m = jac.nrows();
    jac.as_slice()
        .chunks_exact(m.max(1))
        .zip(rows)
        .all(|(col, &(lo, hi))| all_finite(&col[lo..hi]))
}

/// The report of a run in `state` that stopped with `termination`.
pub(crate) fn report_of(st: &RunState, termination: Termination) -> Report {
    Report {
        termination,
        iterations: st.iterations,
        evaluations: st.evaluations,
        jacobian_evaluations: st.jacobian_evaluations,
        initial_cost: st.initial_cost,
        final_cost: st.cost,
        gradient_norm: st.gradient_norm,
        lambda: st.par,
        radius: st.delta,
        active_bounds: st.active,
    }
}

fn scaled_norm(d: &[f64], x: &[f64]) -> f64 {
    let mut s = 0.0;
    for (di, xi) in d.iter().zip(x) {
        let v = di * xi;
        s += v * v;
    }
    s.sqrt()
}

/// MINPACK `lmpar` on the compact QR factorisation (`r` upper triangular with leading
/// dimension `ld`, pivots `ipvt`, scaling `diag`, `qtb = (Qᵀ r̃)[..n]`). On return `x` solves
/// the damped least-squares problem `J x ≈ r̃` (the step is `−x`) and `par` holds λ.
#[allow(clippy::too_many_arguments)]
fn lmpar_qr(
    r: &mut [f64],
    ld: usize,
    n: usize,
    ipvt: &[usize],
    diag: &[f64],
    qtb: &[f64],
    delta: f64,
    par: &mut f64,
    x: &mut [f64],
    sdiag: &mut [f64],
    wa1: &mut [f64],
    wa2: &mut [f64],
    wa3: &mut [f64],
) {
    // Gauss–Newton direction; a singular R gives a least-squares solution of the leading part.
    let mut nsing = n;
    for j in 0..n {
        wa1[j] = qtb[j];
        if r[j + j * ld] == 0.0 && nsing == n {
            nsing = j;
        }
        if nsing < n {
            wa1[j] = 0.0;
        }
    }
    for j in (0..nsing).rev() {
        wa1[j] /= r[j + j * ld];
        let temp = wa1[j];
        for i in 0..j {
            wa1[i] -= r[i + j * ld] * temp;
        }
    }
    for j in 0..n {
        x[ipvt[j]] = wa1[j];
    }
    for j in 0..n {
        wa2[j] = diag[j] * x[j];
    }
    let mut dxnorm = norm(wa2);
    let mut fp = dxnorm - delta;
    if fp <= 0.1 * delta {
        *par = 0.0;
        return;
    }
    // Lower bound parl from the Newton step at λ = 0 (full rank only).
    let mut parl = 0.0;
    if nsing == n {
        for j in 0..n {
            let l = ipvt[j];
            wa1[j] = diag[l] * (wa2[l] / dxnorm);
        }
        for j in 0..n {
            let mut sum = 0.0;
            for i in 0..j {
                sum += r[i + j * ld] * wa1[i];
            }
            wa1[j] = (wa1[j] - sum) / r[j + j * ld];
        }
        let temp = norm(wa1);
        parl = ((fp / delta) / temp) / temp;
    }
    // Upper bound paru.
    for j in 0..n {
        let mut sum = 0.0;
        for i in 0..=j {
            sum += r[i + j * ld] * qtb[i];
        }
        wa1[j] = sum / diag[ipvt[j]];
    }
    let gnorm = norm(wa1);
    let mut paru = gnorm / delta;
    if paru == 0.0 {
        paru = DWARF / delta.min(0.1);
    }
    *par = par.max(parl).min(paru);
    if *par == 0.0 {
        *par = gnorm / dxnorm;
    }
    let mut iter = 0;
    loop {
        iter += 1;
        if *par == 0.0 {
            *par = DWARF.max(0.001 * paru);
        }
        let temp = par.sqrt();
        for j in 0..n {
            wa1[j] = temp * diag[j];
        }
        qrsolv(r, ld, n, ipvt, wa1, qtb, x, sdiag, wa3);
        for j in 0..n {
            wa2[j] = diag[j] * x[j];
        }
        dxnorm = norm(wa2);
        let temp = fp;
        fp = dxnorm - delta;
        if fp.abs() <= 0.1 * delta || (parl == 0.0 && fp <= temp && temp < 0.0) || iter == 10 {
            break;
        }
        for j in 0..n {
            let l = ipvt[j];
            wa1[j] = diag[l] * (wa2[l] / dxnorm);
        }
        for j in 0..n {
            wa1[j] /= sdiag[j];
            let temp = wa1[j];
            for i in j + 1..n {
                wa1[i] -= r[i + j * ld] * temp;
            }
        }
        let temp = norm(wa1);
        let parc = ((fp / delta) / temp) / temp;
        if fp > 0.0 {
            parl = parl.max(*par);
        }
        if fp < 0.0 {
            paru = paru.min(*par);
        }
        *par = parl.max(*par + parc);
    }
}

/// The trust-region update after a trial step (MINPACK lmder, with the changes of
/// docs/solver.md: the shrink factor capped at ½, and Δ only growing after a bound-limited
/// step). `cost_blowup`: the trial cost is at least 100 times the current one. Shared by the
/// dense and the block-arrow solver.
pub(crate) fn update_trust_region(
    st: &mut RunState,
    ratio: f64,
    actred: f64,
    dirder: f64,
    cost_blowup: bool,
    pnorm: f64,
    bound_limited: bool,
) {
    if ratio <= 0.25 {
        let mut temp = if actred >= 0.0 {
            0.5
        } else {
            0.5 * dirder / (dirder + 0.5 * actred)
        };
        if cost_blowup || temp < 0.1 || !temp.is_finite() {
            temp = 0.1;
        }
        // MINPACK's factor lies in [0.1, 0.5] because its `dirder` is negative. A
        // clipped step can point uphill (`dirder > 0`), and the factor then exceeds 1:
        // Δ would not shrink and the same rejected step would repeat for ever. Capped,
        // every rejection at least halves Δ.
        temp = temp.min(0.5);
        st.delta = temp * st.delta.min(pnorm / 0.1);
        st.par /= temp;
    } else if st.par == 0.0 || ratio >= 0.75 {
        // MINPACK sets Δ = 2‖Dp‖, which also shrinks Δ after a short step. A step that a
        // bound limits is short because of the bound, not because the model is poor, so
        // then Δ only grows on success (docs/solver.md).
        st.delta = if bound_limited {
            (pnorm / 0.5).max(st.delta)
        } else {
            pnorm / 0.5
        };
        st.par *= 0.5;
    }
}

/// MINPACK's convergence tests after a trial step (`failed`: the step was not accepted),
/// including the machine-precision and stuck-trust-region stops. Shared by the dense and the
/// block-arrow solver.
pub(crate) fn convergence(
    st: &RunState,
    config: &LmConfig,
    actred: f64,
    prered: f64,
    ratio: f64,
    failed: bool,
) -> Option<Termination> {
    let small_f = actred.abs() <= config.ftol && prered <= config.ftol && 0.5 * ratio <= 1.0;
    let small_x = st.delta <= config.xtol * st.xnorm;
    let mut term = if small_f {
        Some(Termination::Ftol)
    } else if small_x {
        Some(if failed {
            Termination::NoProgress
        } else {
            Termination::Xtol
        })
    } else {
        None
    };
    if term.is_none() {
        let tiny_f = actred.abs() <= EPSMCH && prered <= EPSMCH && 0.5 * ratio <= 1.0;
        let tiny_x = st.delta <= EPSMCH * st.xnorm;
        let stuck = st.delta.is_nan() || st.delta <= DWARF || !st.par.is_finite();
        if tiny_f || tiny_x || stuck || st.gcos <= EPSMCH {
            term = Some(if failed && !tiny_f {
                Termination::NoProgress
            } else {
                Termination::MachinePrecision
            });
        }
    }
    term
}
