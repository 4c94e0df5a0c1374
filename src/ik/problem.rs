//! The per-frame tracking problem: weighted squared marker error over the free primary
//! coordinates, as a least-squares problem for `anatomik-solvers`.
//!
//! With observations `i` (3D positions or 2D projections) present in the frame, weights `w_i`,
//! and optional coordinate tasks `j` (weights `ω_j`, targets `q_j*`), the cost is OpenSim's IK
//! objective (`reference/anchors.md` §1.1):
//!
//! ```text
//! J(q) = Σ_i w_i ‖p_i(q) − y_i‖² / (2 Σ_i w_i)  +  Σ_j ω_j (q_j − q_j*)² / 2
//! ```
//!
//! i.e. residual blocks `r_i = √(w_i / W) (p_i(q) − y_i)` with `W = Σ_present w_i`, and
//! `r_j = √ω_j (q_j − q_j*)`. Missing observations contribute zero rows. The Jacobian rows are
//! `√(w_i/W) ∂p_i/∂q` restricted to the free coordinates (projections: `J_π · ∂x/∂q`).

use anatomik_solvers::{EvalError, Problem};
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
    tasks: Vec<CoordinateTask>,
    task_rows: usize,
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
            tasks,
            task_rows,
            m: m + task_rows,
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
        match target {
            Some(t) if t.iter().all(|v| v.is_finite()) => {
                self.targets[i] = t;
                self.present[i] = true;
            }
            _ => self.present[i] = false,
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
        for (o, &p) in self.observations.iter().zip(&self.present) {
            if p {
                n += 1;
                w += o.weight;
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
                ObservationKind::Projection(cam) => match cam.project(&p) {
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
        for (i, o) in self.observations.iter().enumerate() {
            let row = self.row_start[i];
            let rows = o.kind.rows();
            if !self.present[i] {
                r.as_mut_slice()[row..row + rows].fill(0.0);
                continue;
            }
            let s = (o.weight * self.scale).sqrt();
            let p = self.data.marker(o.marker);
            match &o.kind {
                ObservationKind::Position => {
                    let e = (p - self.targets[i]) * s;
                    r[row] = e.x;
                    r[row + 1] = e.y;
                    r[row + 2] = e.z;
                    if let Some(j) = jac.as_deref_mut() {
                        for (c, v) in marker_dofs(self.fig, &self.data, o.marker) {
                            if let Some(pi) = self.param_of[c.index()] {
                                let at = pi * m + row;
                                let d = &mut j[at..at + 3];
                                d[0] += s * v.x;
                                d[1] += s * v.y;
                                d[2] += s * v.z;
                            }
                        }
                    }
                }
                ObservationKind::Projection(cam) => {
                    let Some((uv, jp)) = cam.project(&p) else {
                        return Err(EvalError);
                    };
                    r[row] = s * (uv.x - self.targets[i].x);
                    r[row + 1] = s * (uv.y - self.targets[i].y);
                    if let Some(j) = jac.as_deref_mut() {
                        for (c, v) in marker_dofs(self.fig, &self.data, o.marker) {
                            if let Some(pi) = self.param_of[c.index()] {
                                let d = jp * v;
                                let at = pi * m + row;
                                j[at] += s * d.x;
                                j[at + 1] += s * d.y;
                            }
                        }
                    }
                }
            }
        }
        let base = self.m - self.task_rows;
        for (k, t) in self.tasks.iter().enumerate() {
            let c = t.coordinate.index();
            let sw = t.weight.sqrt();
            r[base + k] = sw * (self.q[c] - t.value);
            if let Some(j) = jac.as_deref_mut() {
                j[self.param_of[c].expect("tasks are on free coordinates") * m + base + k] = sw;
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
