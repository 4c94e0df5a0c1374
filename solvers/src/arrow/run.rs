//! The Levenberg–Marquardt iteration for arrow problems: `crate::lm`'s trust region, bounds,
//! robust reweighting and termination tests, with the damped system solved by
//! [`Normal`](super::normal::Normal)'s Schur complement.

use nalgebra::DVector;

use super::normal::{BlockRanges, Normal, Rows};
use super::{ArrowJacobian, ArrowLayout, ArrowProblem};
use crate::linalg::{dot, norm};
use crate::lm::{convergence, report_of, update_trust_region};
use crate::workspace::RunState;
use crate::{
    Bounds, ConfigError, IterationState, LmConfig, NoObserver, Observer, ObserverAction, Report,
    Termination,
};

const EPSMCH: f64 = f64::EPSILON;
const DWARF: f64 = f64::MIN_POSITIVE;
/// As in `crate::lm`: the undamped system counts as singular when a pivot falls below `1e-10`
/// of its diagonal; the damped one at `4 ε`.
const GN_PIVOT_TOL: f64 = 1e-10;
const DAMPED_PIVOT_TOL: f64 = 4.0 * EPSMCH;

/// Levenberg–Marquardt for [`ArrowProblem`]s: a validated [`LmConfig`] (its `linear_solver` is
/// not used: the blocks are always eliminated by Cholesky factors and a Schur complement).
///
/// # Example
///
/// ```
/// use anatomik_solvers::arrow::ArrowLm;
/// use anatomik_solvers::LmConfig;
/// let lm = ArrowLm::new(LmConfig { max_iterations: 50, ..LmConfig::default() })?;
/// assert_eq!(lm.config().max_iterations, 50);
/// # Ok::<(), anatomik_solvers::ConfigError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ArrowLm {
    config: LmConfig,
}

impl ArrowLm {
    /// A solver with a validated configuration.
    ///
    /// # Errors
    /// As [`LmConfig::validate`].
    pub fn new(config: LmConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        Ok(ArrowLm { config })
    }

    /// The configuration.
    pub fn config(&self) -> &LmConfig {
        &self.config
    }

    /// Minimises the cost of `problem` from `x` within `bounds`; `x` receives the solution.
    /// As [`LevenbergMarquardt::minimize`](crate::LevenbergMarquardt::minimize): a start outside
    /// the bounds is projected, size mismatches (with the layout, the bounds, or a block's
    /// residuals that are not a multiple of the loss block) give
    /// [`Termination::InvalidInput`] without any evaluation.
    pub fn minimize<P: ArrowProblem + ?Sized>(
        &self,
        problem: &mut P,
        x: &mut DVector<f64>,
        bounds: Option<&Bounds>,
        ws: &mut ArrowWorkspace,
    ) -> Report {
        self.minimize_observed(problem, x, bounds, ws, &mut NoObserver)
    }

    /// As [`minimize`](Self::minimize), calling `observer` once per iteration.
    pub fn minimize_observed<P: ArrowProblem + ?Sized, O: Observer + ?Sized>(
        &self,
        problem: &mut P,
        x: &mut DVector<f64>,
        bounds: Option<&Bounds>,
        ws: &mut ArrowWorkspace,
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
            return report_of(&run.ws.state, t);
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
        report_of(&run.ws.state, termination)
    }
}

/// Every buffer an [`ArrowLm`] solve needs, sized once for a layout; a solve on a workspace of
/// the right layout allocates nothing (another layout resizes it).
///
/// # Example
///
/// ```
/// use anatomik_solvers::arrow::{ArrowLayout, ArrowWorkspace};
/// let ws = ArrowWorkspace::new(&ArrowLayout::new(&[(20, 90); 40], 30, 30));
/// assert_eq!(ws.layout().num_params(), 830);
/// ```
#[derive(Debug, Clone)]
pub struct ArrowWorkspace {
    layout: ArrowLayout,
    x: DVector<f64>,
    x_trial: DVector<f64>,
    r: DVector<f64>,
    r_trial: DVector<f64>,
    jac: ArrowJacobian,
    jac_trial: ArrowJacobian,
    step: DVector<f64>,
    s: Vec<f64>,
    row_w: Vec<f64>,
    grad: Vec<f64>,
    col_norm: Vec<f64>,
    diag: Vec<f64>,
    held: Vec<bool>,
    clip: Vec<bool>,
    clipped_at: Vec<bool>,
    rhs: Vec<f64>,
    rhs2: Vec<f64>,
    q: Vec<f64>,
    q_gn: Vec<f64>,
    w: Vec<f64>,
    scratch: Vec<f64>,
    ranges: BlockRanges,
    normal: Normal,
    state: RunState,
}

impl ArrowWorkspace {
    /// Buffers for `layout`.
    pub fn new(layout: &ArrowLayout) -> Self {
        let n = layout.num_params();
        let m = layout.num_residuals();
        ArrowWorkspace {
            layout: layout.clone(),
            x: DVector::zeros(n),
            x_trial: DVector::zeros(n),
            r: DVector::zeros(m),
            r_trial: DVector::zeros(m),
            jac: ArrowJacobian::new(layout),
            jac_trial: ArrowJacobian::new(layout),
            step: DVector::zeros(n),
            s: vec![0.0; n],
            row_w: vec![1.0; m],
            grad: vec![0.0; n],
            col_norm: vec![0.0; n],
            diag: vec![1.0; n],
            held: vec![false; n],
            clip: vec![false; n],
            clipped_at: vec![false; n],
            rhs: vec![0.0; n],
            rhs2: vec![0.0; n],
            q: vec![0.0; n],
            q_gn: vec![0.0; n],
            w: vec![0.0; n],
            scratch: vec![0.0; n],
            ranges: BlockRanges {
                pose: layout
                    .np()
                    .iter()
                    .map(|&n| vec![Rows::default(); n])
                    .collect(),
                shared: layout
                    .np()
                    .iter()
                    .map(|_| vec![Rows::default(); layout.ns()])
                    .collect(),
                prior: vec![Rows::default(); layout.ns()],
            },
            normal: Normal::new(layout.np(), layout.ns()),
            state: RunState::default(),
        }
    }

    /// The layout the buffers are sized for.
    pub fn layout(&self) -> &ArrowLayout {
        &self.layout
    }

    /// The residuals at the last iterate as the solver sees them (multiplied by `√ρ'` of their
    /// block under a robust loss).
    pub fn residuals(&self) -> &DVector<f64> {
        &self.r
    }

    /// The Jacobian blocks at the last iterate where they were evaluated, reweighted like
    /// [`residuals`](Self::residuals).
    pub fn jacobian(&self) -> &ArrowJacobian {
        &self.jac
    }

    fn ensure(&mut self, layout: &ArrowLayout) {
        if &self.layout != layout {
            *self = ArrowWorkspace::new(layout);
        }
    }
}

struct Run<'a, P: ArrowProblem + ?Sized> {
    config: &'a LmConfig,
    problem: &'a mut P,
    bounds: Option<&'a Bounds>,
    ws: &'a mut ArrowWorkspace,
}

fn scaled_norm(d: &[f64], x: &[f64]) -> f64 {
    let mut s = 0.0;
    for (di, xi) in d.iter().zip(x) {
        let v = di * xi;
        s += v * v;
    }
    s.sqrt()
}

impl<P: ArrowProblem + ?Sized> Run<'_, P> {
    /// `½ Σ_b ρ(‖r_b‖²)` over the blocks' residuals plus `½ ‖r_0‖²`.
    fn cost_of(&self, r: &[f64]) -> f64 {
        let loss = self.config.loss;
        let split = self.ws.layout.shared_rows().start;
        let (data, prior) = r.split_at(split);
        let tail = dot(prior, prior);
        if loss.is_linear() {
            return 0.5 * (dot(data, data) + tail);
        }
        let mut total = 0.0;
        for block in data.chunks_exact(self.config.loss_block_size) {
            total += loss.evaluate(dot(block, block)).0;
        }
        0.5 * (total + tail)
    }

    fn start(&mut self, x0: &DVector<f64>) -> Result<(), Termination> {
        let layout = self.problem.layout().clone();
        let n = layout.num_params();
        let bs = self.config.loss_block_size;
        let blocks_ok =
            self.config.loss.is_linear() || layout.mp().iter().all(|m| m.is_multiple_of(bs));
        if n == 0
            || layout.num_residuals() == 0
            || x0.len() != n
            || self.bounds.is_some_and(|b| b.len() != n)
            || !blocks_ok
            || !crate::linalg::all_finite(x0.as_slice())
        {
            return Err(Termination::InvalidInput);
        }
        self.ws.ensure(&layout);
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
        ws.jac.fill_zero();
        let ok = self
            .problem
            .evaluate(&ws.x, &mut ws.r, Some(&mut ws.jac))
            .is_ok()
            && ws.jac.all_finite();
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

    /// At a new iterate: reweighting, row ranges, gradient, column norms, active set, scaling.
    fn prepare(&mut self) {
        if self.ws.state.prepared {
            return;
        }
        let config = self.config;
        let ws = &mut *self.ws;
        let layout = &ws.layout;
        let (nb, ns, m0) = (layout.num_blocks(), layout.ns(), layout.m0());
        let sh = layout.shared_params();
        let n = layout.num_params();
        if !config.loss.is_linear() {
            let bs = config.loss_block_size;
            for k in 0..nb {
                let rows = layout.block_rows(k);
                let r = &mut ws.r.as_mut_slice()[rows.clone()];
                let wts = &mut ws.row_w[rows];
                for (block, w) in r.chunks_exact_mut(bs).zip(wts.chunks_exact_mut(bs)) {
                    let (_, d) = config.loss.evaluate(dot(block, block));
                    let sw = d.sqrt();
                    for (ri, wi) in block.iter_mut().zip(w.iter_mut()) {
                        *ri *= sw;
                        *wi = sw;
                    }
                }
                let wts = &ws.row_w[layout.block_rows(k)];
                for mat in [&mut ws.jac.pose[k], &mut ws.jac.shared[k]] {
                    let m = mat.nrows();
                    if m == 0 {
                        continue;
                    }
                    for col in mat.as_mut_slice().chunks_exact_mut(m) {
                        for (v, w) in col.iter_mut().zip(wts) {
                            *v *= w;
                        }
                    }
                }
            }
        }
        let r = ws.r.as_slice();
        ws.state.rnorm = norm(r);
        // Gradient and column norms, block by block, with the columns' row ranges.
        ws.grad[sh.clone()].fill(0.0);
        let sq = &mut ws.scratch[..ns];
        sq.fill(0.0);
        for k in 0..nb {
            let rows = layout.block_rows(k);
            let rk = &r[rows.clone()];
            let m = rows.len();
            let p = layout.block_params(k);
            let jp = ws.jac.pose[k].as_slice();
            for (c, rg) in ws.ranges.pose[k].iter_mut().enumerate() {
                let col = &jp[c * m..(c + 1) * m];
                *rg = Rows::of(col);
                ws.grad[p.start + c] = dot(&col[rg.lo..rg.hi], &rk[rg.lo..rg.hi]);
                ws.col_norm[p.start + c] = norm(&col[rg.lo..rg.hi]);
            }
            let js = ws.jac.shared[k].as_slice();
            for (c, rg) in ws.ranges.shared[k].iter_mut().enumerate() {
                let col = &js[c * m..(c + 1) * m];
                *rg = Rows::of(col);
                let seg = &col[rg.lo..rg.hi];
                ws.grad[sh.start + c] += dot(seg, &rk[rg.lo..rg.hi]);
                sq[c] += dot(seg, seg);
            }
        }
        let rp = &r[layout.shared_rows()];
        let jc = ws.jac.prior.as_slice();
        for (c, rg) in ws.ranges.prior.iter_mut().enumerate() {
            let col = &jc[c * m0..(c + 1) * m0];
            *rg = Rows::of(col);
            let seg = &col[rg.lo..rg.hi];
            ws.grad[sh.start + c] += dot(seg, &rp[rg.lo..rg.hi]);
            sq[c] += dot(seg, seg);
        }
        for (cn, s2) in ws.col_norm[sh.clone()].iter_mut().zip(sq.iter()) {
            *cn = s2.sqrt();
        }
        // Active set.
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
            ws.held[j] = held;
            if held {
                active += 1;
            } else {
                nf += 1;
                pg = pg.max(g.abs());
            }
        }
        let st = &mut ws.state;
        st.nf = nf;
        st.active = active;
        st.gradient_norm = pg;
        let mut gcos = 0.0_f64;
        if st.rnorm > 0.0 {
            for j in 0..n {
                if !ws.held[j] && ws.col_norm[j] > 0.0 {
                    gcos = gcos.max(ws.grad[j].abs() / (ws.col_norm[j] * st.rnorm));
                }
            }
        }
        st.gcos = gcos;
        if config.scale_diag {
            for j in 0..n {
                ws.diag[j] = if st.first_iteration {
                    if ws.col_norm[j] > 0.0 {
                        ws.col_norm[j]
                    } else {
                        1.0
                    }
                } else {
                    ws.diag[j].max(ws.col_norm[j])
                };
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

    fn check(&mut self) -> Option<Termination> {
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

    fn iteration_state(&self) -> IterationState<'_> {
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

    /// The scaled normal blocks, `rhs = −D⁻¹g` and, once per Jacobian, the Gauss–Newton step
    /// and the λ = 0 Newton term of Moré's iteration (when the undamped system factors).
    fn factorize(&mut self) {
        let ws = &mut *self.ws;
        ws.normal.build(&ws.jac, &ws.ranges, &ws.diag, &ws.held);
        let n = ws.layout.num_params();
        for j in 0..n {
            ws.rhs[j] = if ws.held[j] {
                0.0
            } else {
                -ws.grad[j] / ws.diag[j]
            };
        }
        ws.state.use_qr = true; // "the Gauss–Newton step is not available" until it factors
        if ws.normal.factor(0.0, None, GN_PIVOT_TOL) {
            ws.q_gn.copy_from_slice(&ws.rhs);
            ws.normal.solve(&mut ws.q_gn);
            let dxnorm = norm(&ws.q_gn);
            for (wi, qi) in ws.w.iter_mut().zip(&ws.q_gn) {
                *wi = qi / dxnorm;
            }
            let t2 = ws.normal.inverse_norm2(&ws.w, &mut ws.scratch);
            ws.state.gn_dxnorm = dxnorm;
            ws.state.gn_newton = t2.sqrt();
            ws.state.use_qr = !(dxnorm.is_finite() && ws.state.gn_newton.is_finite());
        }
    }

    /// Moré's λ iteration for the current radius; leaves `q = D p` and `p` in `step`, returns
    /// `(‖D p‖, ‖J̃ p‖²)`.
    fn lm_step(&mut self) -> (f64, f64) {
        let ws = &mut *self.ws;
        let delta = ws.state.delta;
        let mut par = ws.state.par;
        let gn_ok = !ws.state.use_qr;
        let dxnorm_gn = ws.state.gn_dxnorm;
        let mut fp = if gn_ok {
            dxnorm_gn - delta
        } else {
            f64::INFINITY
        };
        if gn_ok && fp <= 0.1 * delta {
            par = 0.0;
            ws.q.copy_from_slice(&ws.q_gn);
        } else {
            let mut parl = if gn_ok {
                let t = ws.state.gn_newton;
                ((fp / delta) / t) / t
            } else {
                0.0
            };
            let gnorm = norm(&ws.rhs);
            let mut paru = gnorm / delta;
            if paru == 0.0 {
                paru = DWARF / delta.min(0.1);
            }
            par = par.max(parl).min(paru);
            if par == 0.0 && gn_ok {
                par = gnorm / dxnorm_gn;
            }
            let mut iter = 0;
            loop {
                iter += 1;
                if par == 0.0 {
                    par = DWARF.max(0.001 * paru);
                }
                if !ws.normal.factor(par, None, DAMPED_PIVOT_TOL) {
                    parl = parl.max(par);
                    par = if par < paru {
                        (par * paru).sqrt().max(10.0 * par)
                    } else {
                        10.0 * par
                    };
                    if iter < 60 && par.is_finite() {
                        continue;
                    }
                    for (qi, ri) in ws.q.iter_mut().zip(&ws.rhs) {
                        *qi = ri * (delta / gnorm.max(DWARF));
                    }
                    break;
                }
                ws.q.copy_from_slice(&ws.rhs);
                ws.normal.solve(&mut ws.q);
                let dxnorm = norm(&ws.q);
                let temp = fp;
                fp = dxnorm - delta;
                if fp.abs() <= 0.1 * delta
                    || (parl == 0.0 && fp <= temp && temp < 0.0)
                    || iter >= 10
                {
                    break;
                }
                for (wi, qi) in ws.w.iter_mut().zip(&ws.q) {
                    *wi = qi / dxnorm;
                }
                let t2 = ws.normal.inverse_norm2(&ws.w, &mut ws.scratch);
                let parc = (fp / delta) / t2;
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
        let qnorm = norm(&ws.q);
        let jpn2 = ws.normal.quad(&ws.q);
        for j in 0..ws.q.len() {
            ws.step[j] = if ws.held[j] {
                0.0
            } else {
                ws.q[j] / ws.diag[j]
            };
        }
        (qnorm, jpn2)
    }

    /// Retracts `x` by `step` into `x_trial`, clips into the box, records the step taken in
    /// `s` and the clipped free components in `clip`; returns whether anything was clipped.
    fn take_step(&mut self) -> bool {
        let ws = &mut *self.ws;
        self.problem.retract(&ws.x, &ws.step, &mut ws.x_trial);
        ws.s.copy_from_slice(ws.step.as_slice());
        let Some(b) = self.bounds else {
            return false;
        };
        let mut clipped = false;
        for j in 0..ws.x.len() {
            let (lo, hi) = (b.lower()[j], b.upper()[j]);
            let v = ws.x_trial[j];
            ws.clipped_at[j] = v < lo || v > hi;
            if ws.clipped_at[j] {
                let c = v.clamp(lo, hi);
                ws.x_trial[j] = c;
                ws.s[j] = c - ws.x[j];
                clipped = true;
                if !ws.held[j] {
                    ws.clip[j] = true;
                }
            }
        }
        clipped
    }

    /// As `crate::lm`: fixes the clipped components at their bound and re-solves the damped
    /// model, with the same λ, for the others (up to three passes).
    fn refine_clipped_step(&mut self) -> bool {
        for _pass in 0..3 {
            let ws = &mut *self.ws;
            let n = ws.x.len();
            if (0..n).all(|j| ws.held[j] || ws.clip[j]) {
                break;
            }
            // rhs2 = rhs − Hs q_C on the unclipped components.
            for j in 0..n {
                ws.scratch[j] = if ws.clip[j] {
                    ws.diag[j] * ws.s[j]
                } else {
                    0.0
                };
            }
            ws.normal.mul(&ws.scratch, &mut ws.rhs2);
            for j in 0..n {
                ws.rhs2[j] = if ws.clip[j] || ws.held[j] {
                    0.0
                } else {
                    ws.rhs[j] - ws.rhs2[j]
                };
            }
            let par = ws.state.par;
            let tol = if par > 0.0 {
                DAMPED_PIVOT_TOL
            } else {
                GN_PIVOT_TOL
            };
            if !ws.normal.factor(par, Some(&ws.clip), tol) {
                break;
            }
            ws.normal.solve(&mut ws.rhs2);
            for j in 0..n {
                ws.step[j] = if ws.held[j] {
                    0.0
                } else if ws.clip[j] {
                    ws.s[j]
                } else {
                    ws.rhs2[j] / ws.diag[j]
                };
            }
            let count = ws.clip.iter().filter(|&&c| c).count();
            self.take_step();
            if self.ws.clip.iter().filter(|&&c| c).count() == count {
                break;
            }
        }
        true
    }

    fn iterate(&mut self) -> Option<Termination> {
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
            if ws.state.first_iteration {
                ws.state.delta = ws.state.delta.min(pnorm);
            }
            ws.clip.fill(false);
            let mut clipped = self.take_step();
            if clipped {
                clipped = self.refine_clipped_step();
            }
            let ws = &mut *self.ws;
            let speculative = config.speculative_jacobian;
            ws.state.evaluations += 1;
            let ok = if speculative {
                ws.state.jacobian_evaluations += 1;
                ws.jac_trial.fill_zero();
                self.problem
                    .evaluate(&ws.x_trial, &mut ws.r_trial, Some(&mut ws.jac_trial))
                    .is_ok()
                    && ws.jac_trial.all_finite()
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
                let n = ws.x.len();
                let mut gs = 0.0;
                for j in 0..n {
                    ws.scratch[j] = ws.diag[j] * ws.s[j];
                    gs += ws.grad[j] * ws.s[j];
                }
                let js2 = ws.normal.quad(&ws.scratch);
                (-(2.0 * gs + js2) / f2, gs / f2)
            } else {
                let par = st.par;
                (
                    (jpn2 + 2.0 * par * pnorm * pnorm) / f2,
                    -(jpn2 + par * pnorm * pnorm) / f2,
                )
            };
            let ratio = if prered > 0.0 { actred / prered } else { 0.0 };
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
                    ws.jac.fill_zero();
                    let ok = self
                        .problem
                        .evaluate(&ws.x, &mut ws.r, Some(&mut ws.jac))
                        .is_ok()
                        && ws.jac.all_finite()
                        && crate::linalg::all_finite(ws.r.as_slice());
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
