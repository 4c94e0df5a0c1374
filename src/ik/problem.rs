//! The per-frame tracking problem: weighted squared marker error over the free primary
//! coordinates, as a least-squares problem for `anatomik-solvers`.
//!
//! With observations `i` (3D positions or 2D projections) present in the frame, weights `w_i`
//! (the channel's weight times the frame's confidence `c_i`, 1 for markers), and optional
//! coordinate tasks `j` (weights `ω_j`, targets `q_j*`), the cost is OpenSim's IK objective
//! (`reference/anatomy.md` §7.7 and `anchors.md` §1.1):
//!
//! ```text
//! J(q) = Σ_i w_i ρ_i(‖e_i(q)‖²) / (2 Σ_i w_i)  +  Σ_j ω_j (q_j − q_j*)² / 2  +  ω_p ‖q − q_pred‖² / 2
//! ```
//!
//! `e_i` is the marker error (m) or the reprojection error (px, counted as
//! [`Projection::metres_per_pixel`](super::observation::Projection) metres each), `ρ_i` the
//! robust loss of its kind ([`TrackingProblem::set_losses`]; plain squares by default) and the
//! last term an optional motion prior towards a per-frame prediction. Each observation is one
//! residual block `r_i = √(w_i / W) · g(s_i) · e_i` with `s_i = ‖e_i‖²` and `g = √(ρ(s)/s)`,
//! so that `‖r_i‖² = w_i ρ_i / W` exactly; its Jacobian is
//! `√(w_i/W) (g I + 2 g′(s) e eᵀ) ∂e/∂q`, restricted to the free coordinates (projections:
//! `∂e/∂q = J_π ∂x/∂q`). Missing observations contribute zero rows.

use anatomik_solvers::{EvalError, Loss, Problem};
use nalgebra::{DMatrix, DVector};

use super::observation::{Observation, ObservationKind};
use crate::kinematics::{FigureData, forward_kinematics, marker_dofs};
use crate::math::{Real, Vec3, wrap_rotation_vector};
use crate::model::{CoordId, Figure, MotionKind};

/// A coordinate task: pull coordinate `coordinate` towards `value` with weight `weight`.
#[derive(Clone, Debug, PartialEq)]
pub struct CoordinateTask {
    /// The coordinate.
    pub coordinate: CoordId,
    /// Target value (SI).
    pub value: Real,
    /// Weight ω (cost per rad² or m²).
    pub weight: Real,
}

/// The tracking problem of one trial; targets change per frame.
#[derive(Debug)]
pub struct TrackingProblem<'f> {
    fig: &'f Figure,
    data: FigureData,
    /// The full configuration; free entries are overwritten by the parameters.
    q: Vec<Real>,
    /// Parameter index → coordinate index.
    free: Vec<usize>,
    /// Coordinate index → parameter index.
    param_of: Vec<Option<usize>>,
    /// Parameter index triples of free rotation vectors (wrapped to |r| ≤ π on retract).
    rotation_vectors: Vec<[usize; 3]>,
    observations: Vec<Observation>,
    row_start: Vec<usize>,
    targets: Vec<Vec3>,
    present: Vec<bool>,
    /// Per-frame confidence of each observation (multiplies its weight).
    confidence: Vec<Real>,
    /// Robust losses of position and projection errors, in their own units (m, px).
    losses: [Loss; 2],
    tasks: Vec<CoordinateTask>,
    task_rows: usize,
    /// Motion prior: weight (0 = no prior rows) and per-parameter prediction, when set.
    prior_weight: Real,
    prior: Option<Vec<Real>>,
    /// Per evaluation, the free-parameter Jacobian contributions of each marker that a
    /// projection observes, walked once and shared by the cameras that see it: flat
    /// `(parameter, ∂x/∂q)` entries and, per marker, its range (`u32::MAX` = not yet).
    dof_cache: Vec<(u32, Vec3)>,
    dof_range: Vec<(u32, u32)>,
    m: usize,
    scale: Real,
    /// Per parameter, the rows its Jacobian column can be non-zero on: the observations
    /// whose marker moves with the coordinate, and its task ([`Problem::jacobian_rows`]).
    column_rows: Vec<(usize, usize)>,
}

impl<'f> TrackingProblem<'f> {
    /// A problem over the coordinates `free` (the others keep the values set with
    /// [`set_configuration`](Self::set_configuration)).
    pub fn new(
        fig: &'f Figure,
        observations: Vec<Observation>,
        free: &[CoordId],
        tasks: Vec<CoordinateTask>,
    ) -> Self {
        Self::with_prior(fig, observations, free, tasks, 0.0)
    }

    /// [`new`](Self::new) with motion-prior rows of weight `prior_weight` (per rad² or m²; 0
    /// for none): `√ω_p (q − q_pred)` on every free coordinate while a prediction is set
    /// ([`set_prior`](Self::set_prior)).
    pub fn with_prior(
        fig: &'f Figure,
        observations: Vec<Observation>,
        free: &[CoordId],
        tasks: Vec<CoordinateTask>,
        prior_weight: Real,
    ) -> Self {
        let free: Vec<usize> = free.iter().map(|c| c.index()).collect();
        let mut param_of = vec![None; fig.nq()];
        for (p, &c) in free.iter().enumerate() {
            param_of[c] = Some(p);
        }
        let rotation_vectors = fig
            .motions()
            .iter()
            .filter_map(|m| match &m.kind {
                MotionKind::Spherical { coordinates } => {
                    let p: Vec<Option<usize>> =
                        coordinates.iter().map(|c| param_of[c.index()]).collect();
                    match (p[0], p[1], p[2]) {
                        (Some(a), Some(b), Some(c)) => Some([a, b, c]),
                        _ => None,
                    }
                }
                _ => None,
            })
            .collect();
        let mut row_start = Vec::with_capacity(observations.len());
        let mut m = 0;
        for o in &observations {
            row_start.push(m);
            m += o.kind.rows();
        }
        let tasks: Vec<CoordinateTask> = tasks
            .into_iter()
            .filter(|t| param_of[t.coordinate.index()].is_some())
            .collect();
        let task_rows = tasks.len();
        let n_obs = observations.len();
        let prior_weight = if prior_weight.is_finite() && prior_weight > 0.0 {
            prior_weight
        } else {
            0.0
        };
        let prior_rows = if prior_weight > 0.0 { free.len() } else { 0 };
        // The declared Jacobian structure: per parameter, from the first to the last row it
        // can touch (its markers' chains, its task, its prior row).
        let mut column_rows = vec![(usize::MAX, 0); free.len()];
        let mut widen = |p: usize, rows: std::ops::Range<usize>| {
            let c: &mut (usize, usize) = &mut column_rows[p];
            *c = (c.0.min(rows.start), c.1.max(rows.end));
        };
        for (o, &row) in observations.iter().zip(&row_start) {
            let link = fig.markers()[o.marker.index()].link;
            for d in fig.support(link) {
                if let Some(p) = param_of[fig.dofs[d].coordinate.index()] {
                    widen(p, row..row + o.kind.rows());
                }
            }
        }
        for (k, t) in tasks.iter().enumerate() {
            if let Some(p) = param_of[t.coordinate.index()] {
                widen(p, m + k..m + k + 1);
            }
        }
        for p in 0..prior_rows {
            let row = m + task_rows + p;
            widen(p, row..row + 1);
        }
        let column_rows = column_rows
            .into_iter()
            .map(|(a, b)| if a < b { (a, b) } else { (0, 0) })
            .collect();
        TrackingProblem {
            fig,
            data: fig.data(),
            q: fig.default_q().iter().copied().collect(),
            free,
            param_of,
            rotation_vectors,
            observations,
            row_start,
            targets: vec![Vec3::zeros(); n_obs],
            present: vec![false; n_obs],
            confidence: vec![1.0; n_obs],
            losses: [Loss::Linear; 2],
            tasks,
            task_rows,
            prior_weight,
            prior: None,
            dof_cache: Vec::new(),
            dof_range: vec![(u32::MAX, 0); fig.markers().len()],
            m: m + task_rows + prior_rows,
            scale: 0.0,
            column_rows,
        }
    }

    /// The figure.
    pub fn figure(&self) -> &'f Figure {
        self.fig
    }

    /// The observation channels.
    pub fn observations(&self) -> &[Observation] {
        &self.observations
    }

    /// The free coordinates, in parameter order.
    pub fn free(&self) -> &[usize] {
        &self.free
    }

    /// Sets the whole configuration (fixed coordinates keep these values).
    pub fn set_configuration(&mut self, q: &[Real]) {
        self.q.copy_from_slice(q);
    }

    /// The full configuration for parameters `x`.
    pub fn configuration(&self, x: &DVector<Real>) -> Vec<Real> {
        let mut q = self.q.clone();
        for (p, &c) in self.free.iter().enumerate() {
            q[c] = x[p];
        }
        q
    }

    /// The parameters of the current configuration.
    pub fn parameters(&self) -> DVector<Real> {
        DVector::from_iterator(self.free.len(), self.free.iter().map(|&c| self.q[c]))
    }

    /// Sets the target of observation `i` for this frame (`None` = missing). For projections
    /// only the first two components are used (pixels).
    pub fn set_target(&mut self, i: usize, target: Option<Vec3>) {
        self.set_target_weighted(i, target, 1.0);
    }

    /// [`set_target`](Self::set_target) with this frame's confidence (e.g. a keypoint
    /// detector's score), which multiplies the observation's weight; a confidence that is not
    /// finite and positive makes the observation missing.
    pub fn set_target_weighted(&mut self, i: usize, target: Option<Vec3>, confidence: Real) {
        match target {
            Some(t)
                if t.iter().all(|v| v.is_finite())
                    && confidence > 0.0
                    && confidence.is_finite() =>
            {
                self.targets[i] = t;
                self.present[i] = true;
                self.confidence[i] = confidence;
            }
            _ => self.present[i] = false,
        }
    }

    /// This frame's confidence of observation `i`.
    pub fn confidence(&self, i: usize) -> Real {
        self.confidence[i]
    }

    /// The robust losses of position errors (scale in metres) and of projection errors (scale
    /// in pixels), applied per observation before weighting. Both plain squares by default.
    pub fn set_losses(&mut self, position: Loss, projection: Loss) {
        self.losses = [position, projection];
    }

    /// The motion prior's prediction for this frame, one value per free coordinate in
    /// parameter order (`None`: no prior this frame, zero rows). Ignored without prior rows.
    pub fn set_prior(&mut self, prediction: Option<&[Real]>) {
        match prediction {
            Some(p) if self.prior_weight > 0.0 && p.len() == self.free.len() => {
                match &mut self.prior {
                    Some(v) => v.copy_from_slice(p),
                    None => self.prior = Some(p.to_vec()),
                }
            }
            _ => self.prior = None,
        }
    }

    /// First residual row of observation `i` (its block has `kind.rows()` rows).
    pub fn row_start(&self, i: usize) -> usize {
        self.row_start[i]
    }

    /// The current target of observation `i` (meaningful when present).
    pub fn target(&self, i: usize) -> Vec3 {
        self.targets[i]
    }

    /// Whether observation `i` is present this frame.
    pub fn is_present(&self, i: usize) -> bool {
        self.present[i]
    }

    /// Sets the coordinate-task targets (in task order).
    pub fn set_task_value(&mut self, i: usize, value: Real) {
        self.tasks[i].value = value;
    }

    /// Present observations and their summed weight.
    pub fn present_weight(&self) -> (usize, Real) {
        let mut n = 0;
        let mut w = 0.0;
        for (i, (o, &p)) in self.observations.iter().zip(&self.present).enumerate() {
            if p {
                n += 1;
                w += o.weight * self.confidence[i];
            }
        }
        (n, w)
    }

    /// Evaluates the model at parameters `x` and returns each observation's error norm (metres
    /// or pixels; NaN when missing), unweighted.
    pub fn errors(&mut self, x: &DVector<Real>, out: &mut Vec<Real>) {
        self.load(x);
        self.errors_from_state(out);
    }

    /// Each observation's error norm from the current kinematic state (after an evaluation).
    pub fn errors_from_state(&self, out: &mut Vec<Real>) {
        out.clear();
        for (i, o) in self.observations.iter().enumerate() {
            if !self.present[i] {
                out.push(Real::NAN);
                continue;
            }
            let p = self.data.marker(o.marker);
            out.push(match &o.kind {
                ObservationKind::Position => (p - self.targets[i]).norm(),
                ObservationKind::Projection(v) => match v.camera.project(&p) {
                    Some((uv, _)) => ((uv.x - self.targets[i].x).powi(2)
                        + (uv.y - self.targets[i].y).powi(2))
                    .sqrt(),
                    None => Real::INFINITY,
                },
            });
        }
    }

    /// The kinematic state after the last evaluation.
    pub fn data(&self) -> &FigureData {
        &self.data
    }

    fn load(&mut self, x: &DVector<Real>) {
        for (p, &c) in self.free.iter().enumerate() {
            self.q[c] = x[p];
        }
        forward_kinematics(self.fig, &mut self.data, &self.q);
    }
}

impl Problem for TrackingProblem<'_> {
    fn num_params(&self) -> usize {
        self.free.len()
    }

    fn num_residuals(&self) -> usize {
        self.m
    }

    fn evaluate(
        &mut self,
        x: &DVector<Real>,
        r: &mut DVector<Real>,
        jacobian: Option<&mut DMatrix<Real>>,
    ) -> Result<(), EvalError> {
        self.load(x);
        let (_, w) = self.present_weight();
        self.scale = if w > 0.0 { 1.0 / w } else { 0.0 };
        let m = self.m;
        // The Jacobian arrives zeroed on the declared rows (`jacobian_rows`), the only ones
        // written here. Column-major: entry (row, p) is at p·m + row.
        let mut jac = jacobian.map(|j| j.as_mut_slice());
        if jac.is_some() {
            self.dof_cache.clear();
            self.dof_range.fill((u32::MAX, 0));
        }
        for (i, o) in self.observations.iter().enumerate() {
            let row = self.row_start[i];
            let rows = o.kind.rows();
            if !self.present[i] {
                r.as_mut_slice()[row..row + rows].fill(0.0);
                continue;
            }
            let s = (o.weight * self.confidence[i] * self.scale).sqrt();
            let p = self.data.marker(o.marker);
            match &o.kind {
                ObservationKind::Position => {
                    let e = p - self.targets[i];
                    let (g, dg) = robust_factor(&self.losses[0], e.norm_squared());
                    let re = e * (s * g);
                    r[row] = re.x;
                    r[row + 1] = re.y;
                    r[row + 2] = re.z;
                    if let Some(j) = jac.as_deref_mut() {
                        // (g I + 2 g′ e eᵀ) v, scaled by s.
                        let (a, b) = (s * g, 2.0 * s * dg);
                        for (c, v) in marker_dofs(self.fig, &self.data, o.marker) {
                            if let Some(pi) = self.param_of[c.index()] {
                                let d = v * a + e * (b * e.dot(&v));
                                let at = pi * m + row;
                                let col = &mut j[at..at + 3];
                                col[0] += d.x;
                                col[1] += d.y;
                                col[2] += d.z;
                            }
                        }
                    }
                }
                ObservationKind::Projection(view) => {
                    let Some((uv, jp)) = view.camera.project(&p) else {
                        return Err(EvalError);
                    };
                    let e =
                        nalgebra::Vector2::new(uv.x - self.targets[i].x, uv.y - self.targets[i].y);
                    let (g, dg) = robust_factor(&self.losses[1], e.norm_squared());
                    let k = s * view.metres_per_pixel;
                    r[row] = k * g * e.x;
                    r[row + 1] = k * g * e.y;
                    if let Some(j) = jac.as_deref_mut() {
                        let mk = o.marker.index();
                        if self.dof_range[mk].0 == u32::MAX {
                            let start = self.dof_cache.len() as u32;
                            for (c, v) in marker_dofs(self.fig, &self.data, o.marker) {
                                if let Some(pi) = self.param_of[c.index()] {
                                    self.dof_cache.push((pi as u32, v));
                                }
                            }
                            self.dof_range[mk] = (start, self.dof_cache.len() as u32);
                        }
                        // (a I + b e eᵀ) J_π, applied to each contribution.
                        let (a, b) = (k * g, 2.0 * k * dg);
                        let w = (nalgebra::Matrix2::identity() * a + e * e.transpose() * b) * jp;
                        let (lo, hi) = self.dof_range[mk];
                        for &(pi, v) in &self.dof_cache[lo as usize..hi as usize] {
                            let d = w * v;
                            let at = pi as usize * m + row;
                            j[at] += d.x;
                            j[at + 1] += d.y;
                        }
                    }
                }
            }
        }
        let prior_rows = if self.prior_weight > 0.0 {
            self.free.len()
        } else {
            0
        };
        let base = self.m - self.task_rows - prior_rows;
        for (k, t) in self.tasks.iter().enumerate() {
            let c = t.coordinate.index();
            let sw = t.weight.sqrt();
            r[base + k] = sw * (self.q[c] - t.value);
            if let Some(j) = jac.as_deref_mut() {
                j[self.param_of[c].expect("tasks are on free coordinates") * m + base + k] = sw;
            }
        }
        let base = base + self.task_rows;
        if prior_rows > 0 {
            let sw = self.prior_weight.sqrt();
            match &self.prior {
                Some(pred) => {
                    for (k, &c) in self.free.iter().enumerate() {
                        r[base + k] = sw * (self.q[c] - pred[k]);
                        if let Some(j) = jac.as_deref_mut() {
                            j[k * m + base + k] = sw;
                        }
                    }
                }
                None => r.as_mut_slice()[base..base + prior_rows].fill(0.0),
            }
        }
        Ok(())
    }

    fn jacobian_rows(&self, column: usize) -> std::ops::Range<usize> {
        let (a, b) = self.column_rows[column];
        a..b
    }

    fn retract(&self, x: &DVector<Real>, step: &DVector<Real>, out: &mut DVector<Real>) {
        out.copy_from(x);
        *out += step;
        for &[a, b, c] in &self.rotation_vectors {
            let w = wrap_rotation_vector(&Vec3::new(out[a], out[b], out[c]));
            out[a] = w.x;
            out[b] = w.y;
            out[c] = w.z;
        }
    }
}

/// For a robust loss `ρ` and a squared error `s`: `g = √(ρ(s)/s)` and `g′ = dg/ds`, so that
/// `g · e` has squared norm `ρ(‖e‖²)` and `(g I + 2 g′ e eᵀ)` is its derivative with respect
/// to `e` (closed forms without cancellation near `s = 0`).
pub(crate) fn robust_factor(loss: &Loss, s: Real) -> (Real, Real) {
    match *loss {
        Loss::Linear => (1.0, 0.0),
        Loss::Huber { scale: c } => {
            if s <= c * c {
                (1.0, 0.0)
            } else {
                let rs = s.sqrt();
                let rho = 2.0 * c * rs - c * c;
                let g = (rho / s).sqrt();
                (g, c * (c - rs) / (2.0 * s * s * g))
            }
        }
        Loss::SoftL1 { scale: c } => {
            let b = c * c;
            let t = (1.0 + s / b).sqrt();
            let g = (2.0 / (t + 1.0)).sqrt();
            (g, -1.0 / (2.0 * g * b * t * (t + 1.0) * (t + 1.0)))
        }
        Loss::Cauchy { scale: c } => {
            let b = c * c;
            let u = s / b;
            let (h, dh) = if u < 1e-4 {
                (1.0 - u / 2.0 + u * u / 3.0, -0.5 + 2.0 * u / 3.0)
            } else {
                let l = u.ln_1p();
                (l / u, (u / (1.0 + u) - l) / (u * u))
            };
            let g = h.sqrt();
            (g, dh / (2.0 * b * g))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn robust_factor_squares_to_the_loss_and_differentiates() {
        for loss in [
            Loss::Linear,
            Loss::Huber { scale: 0.7 },
            Loss::SoftL1 { scale: 0.7 },
            Loss::Cauchy { scale: 0.7 },
        ] {
            // Not at the Huber kink s = c² = 0.49, where ρ″ jumps.
            for &s in &[1e-9, 1e-5, 0.01, 0.3, 0.45, 0.55, 2.0, 50.0, 1e4] {
                let (g, dg) = robust_factor(&loss, s);
                let rho = loss.evaluate(s).0;
                assert!(
                    (g * g * s - rho).abs() <= 1e-12 * rho.max(1e-300),
                    "{loss:?} {s}"
                );
                if s < 1e-6 {
                    // Too small for a difference quotient (g − 1 is below rounding): the
                    // derivative is continuous into the closed-form limit.
                    let (_, near) = robust_factor(&loss, 1e-5);
                    assert!(
                        (dg - near).abs() < 1e-3 * (1.0 + dg.abs()),
                        "{loss:?} {dg} {near}"
                    );
                    continue;
                }
                let h = 1e-3 * s;
                let fd =
                    (robust_factor(&loss, s + h).0 - robust_factor(&loss, s - h).0) / (2.0 * h);
                assert!(
                    (fd - dg).abs() < 1e-6 * (1.0 + dg.abs()),
                    "{loss:?} s={s}: {fd} vs {dg}"
                );
            }
        }
    }
}
