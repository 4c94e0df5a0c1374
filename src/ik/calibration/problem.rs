//! The calibration least-squares problem over `K` frames: one pose block per frame, and one
//! shared block of subject parameters (segment scales, joint-origin corrections, marker-offset
//! corrections), as an [`ArrowProblem`] for `anatomik-solvers`' block-arrow LM.
//!
//! Shared block `s = [σ (scale groups), c (3 per corrected joint), δ (3 per free marker)]`.
//! In frame `k`, the marker `m` on link `L` sits at `p = world_from_L(q_k, σ, c) · (σ_L o_m + δ_m)`
//! and its residual is `√(w_m/w̄) (p − y_km)` (zero rows when it is missing). The shared-only
//! rows are the priors `α (σ − σ⁰)`, `γ c` and `β √(w_m/w̄) δ_m`.
//!
//! The Jacobian (`docs/calibration.md` § Jacobian): the pose columns are the point's
//! velocities under each DOF ([`point_dofs`]); `∂p/∂σ_L = R_L o_m`; for each ancestor `k` with
//! child `c` on the chain, `∂p/∂σ_k = (O_c − O_k)/σ_k` (every length of joint `c` is linear in
//! `σ_k`, the correction too, since the joint origin is `σ_k (t_c + c_c)`) and
//! `∂p/∂c_c = σ_k R_k`; `∂p/∂δ_m = R_L`.
//!
//! Each evaluation rescales a working copy of the generic figure in place
//! ([`Figure::rescale_from`], no allocation) and runs forward kinematics once per frame.

use anatomik_solvers::EvalError;
use anatomik_solvers::arrow::{ArrowJacobian, ArrowLayout, ArrowProblem};
use nalgebra::{DVector, Point3};

use super::scale::scale_model;
use crate::kinematics::{FigureData, forward_kinematics, point_dofs};
use crate::math::{Real, Vec3, wrap_rotation_vector};
use crate::model::{Figure, LinkId, MarkerId, ModelFile};

/// One observed marker of the problem.
#[derive(Clone, Debug)]
pub(crate) struct CalObs {
    pub marker: MarkerId,
    /// Index of the marker in the model file.
    pub file_index: usize,
    pub link: LinkId,
    /// The generic (anatomical) offset in its link, SI.
    pub anatomical: Vec3,
    pub sqrt_w: Real,
    /// Shared index of its δ (3 columns), when it is free.
    pub delta: Option<usize>,
    pub fixed: bool,
    pub label: String,
}

/// The multi-frame calibration problem (see the module documentation).
#[derive(Debug)]
pub struct CalibrationProblem {
    pub(crate) base: ModelFile,
    /// The file's length unit (m).
    pub(crate) len: Real,
    pub(crate) generic: Figure,
    fig: Figure,
    data: FigureData,
    layout: ArrowLayout,
    /// Pose-block parameter → coordinate index; coordinate → parameter.
    pub(crate) free: Vec<usize>,
    param_of: Vec<Option<usize>>,
    /// The configuration template (locked coordinates keep these values).
    q: Vec<Real>,
    /// Pose-block parameter triples of rotation vectors, wrapped to |r| ≤ π on retract.
    rotation_vectors: Vec<[usize; 3]>,
    /// Per link: its scale parameter (shared index) or `None` (held at `scale0`).
    pub(crate) scale_param: Vec<Option<usize>>,
    pub(crate) scale0: Vec<Real>,
    /// Per scale parameter: its prior value.
    pub(crate) param_scale0: Vec<Real>,
    /// Per link: the shared index of its joint-origin correction (3 columns), if corrected.
    pub(crate) shift_param: Vec<Option<usize>>,
    pub(crate) n_scales: usize,
    pub(crate) n_shifts: usize,
    pub(crate) obs: Vec<CalObs>,
    /// Per frame, per observation: the target (world, m) or `None`.
    pub(crate) targets: Vec<Vec<Option<Vec3>>>,
    pub(crate) parents: Vec<Option<LinkId>>,
    /// Prior weights α, γ, β (already multiplied by √K when the priors count per frame).
    pub(crate) scale_prior: Real,
    pub(crate) shift_prior: Real,
    pub(crate) offset_prior: Real,
    link_scales: Vec<Real>,
    shifts: Vec<Vec3>,
}

/// What [`CalibrationProblem::new`] needs.
pub(crate) struct ProblemParts {
    pub base: ModelFile,
    pub generic: Figure,
    pub free: Vec<usize>,
    pub q: Vec<Real>,
    pub scale_param: Vec<Option<usize>>,
    pub scale0: Vec<Real>,
    pub param_scale0: Vec<Real>,
    pub shift_param: Vec<Option<usize>>,
    pub n_shifts: usize,
    pub n_delta: usize,
    pub obs: Vec<CalObs>,
    pub targets: Vec<Vec<Option<Vec3>>>,
    pub priors: [Real; 3],
}

impl CalibrationProblem {
    pub(crate) fn new(p: ProblemParts) -> CalibrationProblem {
        let nq = p.generic.nq();
        let mut param_of = vec![None; nq];
        for (k, &c) in p.free.iter().enumerate() {
            param_of[c] = Some(k);
        }
        let rotation_vectors = p
            .generic
            .motions()
            .iter()
            .filter_map(|m| match &m.kind {
                crate::model::MotionKind::Spherical { coordinates } => {
                    let ps: Vec<Option<usize>> =
                        coordinates.iter().map(|c| param_of[c.index()]).collect();
                    match (ps[0], ps[1], ps[2]) {
                        (Some(a), Some(b), Some(c)) => Some([a, b, c]),
                        _ => None,
                    }
                }
                _ => None,
            })
            .collect();
        let n_scales = p.param_scale0.len();
        let k = p.targets.len();
        let rows = 3 * p.obs.len();
        let layout = ArrowLayout::new(
            &vec![(p.free.len(), rows); k],
            n_scales + p.n_shifts + p.n_delta,
            n_scales + p.n_shifts + p.n_delta,
        );
        let nl = p.generic.links().len();
        CalibrationProblem {
            len: super::scale::length_unit(&p.base),
            base: p.base,
            fig: p.generic.clone(),
            data: p.generic.data(),
            parents: p.generic.links().iter().map(|l| l.parent).collect(),
            generic: p.generic,
            layout,
            free: p.free,
            param_of,
            q: p.q,
            rotation_vectors,
            scale_param: p.scale_param,
            scale0: p.scale0,
            param_scale0: p.param_scale0,
            shift_param: p.shift_param,
            n_scales,
            n_shifts: p.n_shifts,
            obs: p.obs,
            targets: p.targets,
            scale_prior: p.priors[0],
            shift_prior: p.priors[1],
            offset_prior: p.priors[2],
            link_scales: vec![1.0; nl],
            shifts: vec![Vec3::zeros(); nl],
        }
    }

    /// Number of frames `K`.
    pub fn num_frames(&self) -> usize {
        self.targets.len()
    }

    /// The per-link scales and joint-origin corrections at `x`.
    pub(crate) fn geometry_at(&self, x: &DVector<Real>) -> (Vec<Real>, Vec<Vec3>) {
        let s0 = self.layout.shared_params().start;
        let scales = (0..self.scale0.len())
            .map(|l| self.scale_param[l].map_or(self.scale0[l], |p| x[s0 + p]))
            .collect();
        let shifts = (0..self.scale0.len())
            .map(|l| {
                self.shift_param[l].map_or(Vec3::zeros(), |p| {
                    Vec3::new(x[s0 + p], x[s0 + p + 1], x[s0 + p + 2])
                })
            })
            .collect();
        (scales, shifts)
    }

    /// The marker-offset correction δ of observation `o` at `x`.
    pub(crate) fn delta_at(&self, x: &DVector<Real>, o: &CalObs) -> Vec3 {
        let s0 = self.layout.shared_params().start;
        o.delta.map_or(Vec3::zeros(), |d| {
            Vec3::new(x[s0 + d], x[s0 + d + 1], x[s0 + d + 2])
        })
    }

    /// Frame `k`'s full configuration at `x`.
    pub(crate) fn configuration(&self, x: &DVector<Real>, k: usize) -> Vec<Real> {
        let mut q = self.q.clone();
        let b = self.layout.block_params(k).start;
        for (p, &c) in self.free.iter().enumerate() {
            q[c] = x[b + p];
        }
        q
    }

    /// The calibrated model file at `x`: joint origins corrected, scaled ([`scale_model`]),
    /// free markers moved by δ.
    pub(crate) fn model_at(&self, x: &DVector<Real>) -> ModelFile {
        let (scales, shifts) = self.geometry_at(x);
        let mut file = self.base.clone();
        for (l, link) in self.generic.links().iter().enumerate() {
            if self.shift_param[l].is_none() {
                continue;
            }
            if let Some(section) = file.links.iter_mut().find(|s| s.name == link.name) {
                let t = section.joint.frame.translation.get_or_insert([0.0; 3]);
                for a in 0..3 {
                    t[a] += shifts[l][a] / self.len;
                }
            }
        }
        let by_name = self
            .generic
            .links()
            .iter()
            .zip(&scales)
            .map(|(l, s)| (l.name.clone(), *s))
            .collect();
        let mut file = scale_model(&file, &by_name);
        for o in &self.obs {
            if o.delta.is_some() {
                let d = self.delta_at(x, o);
                let m = &mut file.markers[o.file_index];
                for a in 0..3 {
                    m.offset[a] += d[a] / self.len;
                }
            }
        }
        file
    }

    /// Each observation's error (m) in each frame at `x` (NaN where missing), and each frame's
    /// configuration.
    pub(crate) fn errors_at(&mut self, x: &DVector<Real>) -> Result<Vec<Vec<Real>>, EvalError> {
        let (scales, shifts) = self.geometry_at(x);
        self.fig
            .rescale_from(&self.generic, &scales, &shifts)
            .map_err(|_| EvalError)?;
        let mut out = Vec::with_capacity(self.num_frames());
        for k in 0..self.num_frames() {
            let q = self.configuration(x, k);
            forward_kinematics(&self.fig, &mut self.data, &q);
            out.push(
                self.obs
                    .iter()
                    .zip(&self.targets[k])
                    .map(|(o, t)| match t {
                        Some(y) => {
                            let local = o.anatomical * scales[o.link.index()] + self.delta_at(x, o);
                            let p = self.data.world_from_link(o.link) * Point3::from(local);
                            (p.coords - y).norm()
                        }
                        None => Real::NAN,
                    })
                    .collect(),
            );
        }
        Ok(out)
    }
}

impl ArrowProblem for CalibrationProblem {
    fn layout(&self) -> &ArrowLayout {
        &self.layout
    }

    fn evaluate(
        &mut self,
        x: &DVector<Real>,
        r: &mut DVector<Real>,
        mut jacobian: Option<&mut ArrowJacobian>,
    ) -> Result<(), EvalError> {
        let s0 = self.layout.shared_params().start;
        for l in 0..self.scale0.len() {
            self.link_scales[l] = self.scale_param[l].map_or(self.scale0[l], |p| x[s0 + p]);
            self.shifts[l] = self.shift_param[l].map_or(Vec3::zeros(), |p| {
                Vec3::new(x[s0 + p], x[s0 + p + 1], x[s0 + p + 2])
            });
        }
        self.fig
            .rescale_from(&self.generic, &self.link_scales, &self.shifts)
            .map_err(|_| EvalError)?;
        for k in 0..self.targets.len() {
            let b = self.layout.block_params(k).start;
            for (p, &c) in self.free.iter().enumerate() {
                self.q[c] = x[b + p];
            }
            forward_kinematics(&self.fig, &mut self.data, &self.q);
            let row0 = self.layout.block_rows(k).start;
            let mut blocks = jacobian.as_deref_mut().map(|j| j.block_mut(k));
            for (i, o) in self.obs.iter().enumerate() {
                let row = row0 + 3 * i;
                let Some(y) = self.targets[k][i] else {
                    r[row] = 0.0;
                    r[row + 1] = 0.0;
                    r[row + 2] = 0.0;
                    continue;
                };
                let sl = self.link_scales[o.link.index()];
                let delta = o.delta.map_or(Vec3::zeros(), |d| {
                    Vec3::new(x[s0 + d], x[s0 + d + 1], x[s0 + d + 2])
                });
                let wl = self.data.world_from_link(o.link);
                let p = (wl * Point3::from(o.anatomical * sl + delta)).coords;
                let e = (p - y) * o.sqrt_w;
                r[row] = e.x;
                r[row + 1] = e.y;
                r[row + 2] = e.z;
                let Some((pose, shared)) = blocks.as_mut() else {
                    continue;
                };
                let sw = o.sqrt_w;
                let ri = 3 * i;
                for (c, v) in point_dofs(&self.fig, &self.data, o.link, p) {
                    if let Some(pi) = self.param_of[c.index()] {
                        for a in 0..3 {
                            pose[(ri + a, pi)] += sw * v[a];
                        }
                    }
                }
                let rot = wl.rotation.to_rotation_matrix();
                if let Some(sp) = self.scale_param[o.link.index()] {
                    let d = rot * o.anatomical;
                    for a in 0..3 {
                        shared[(ri + a, sp)] += sw * d[a];
                    }
                }
                let mut child = o.link;
                while let Some(kk) = self.parents[child.index()] {
                    let s_k = self.link_scales[kk.index()];
                    if let Some(sp) = self.scale_param[kk.index()] {
                        let d = (self.data.world_from_link(child).translation.vector
                            - self.data.world_from_link(kk).translation.vector)
                            / s_k;
                        for a in 0..3 {
                            shared[(ri + a, sp)] += sw * d[a];
                        }
                    }
                    if let Some(hp) = self.shift_param[child.index()] {
                        let rk = self.data.world_from_link(kk).rotation.to_rotation_matrix();
                        for a in 0..3 {
                            for bb in 0..3 {
                                shared[(ri + a, hp + bb)] += sw * s_k * rk[(a, bb)];
                            }
                        }
                    }
                    child = kk;
                }
                if let Some(dp) = o.delta {
                    for a in 0..3 {
                        for bb in 0..3 {
                            shared[(ri + a, dp + bb)] += sw * rot[(a, bb)];
                        }
                    }
                }
            }
        }
        // Priors.
        let base = self.layout.shared_rows().start;
        let mut prior = jacobian.map(|j| j.shared_only_mut());
        for (p, v0) in self.param_scale0.iter().enumerate() {
            r[base + p] = self.scale_prior * (x[s0 + p] - v0);
            if let Some(c) = prior.as_deref_mut() {
                c[(p, p)] = self.scale_prior;
            }
        }
        for t in self.n_scales..self.n_scales + self.n_shifts {
            r[base + t] = self.shift_prior * x[s0 + t];
            if let Some(c) = prior.as_deref_mut() {
                c[(t, t)] = self.shift_prior;
            }
        }
        // Each marker's offset prior carries its weight, so that a correction costs the same
        // against its own residual whatever the marker weighs.
        for o in &self.obs {
            let Some(d) = o.delta else { continue };
            let w = self.offset_prior * o.sqrt_w;
            for t in d..d + 3 {
                r[base + t] = w * x[s0 + t];
                if let Some(c) = prior.as_deref_mut() {
                    c[(t, t)] = w;
                }
            }
        }
        Ok(())
    }

    fn retract(&self, x: &DVector<Real>, step: &DVector<Real>, out: &mut DVector<Real>) {
        out.copy_from(x);
        *out += step;
        for k in 0..self.targets.len() {
            let b = self.layout.block_params(k).start;
            for &[a, bb, c] in &self.rotation_vectors {
                let w = wrap_rotation_vector(&Vec3::new(out[b + a], out[b + bb], out[b + c]));
                out[b + a] = w.x;
                out[b + bb] = w.y;
                out[b + c] = w.z;
            }
        }
    }
}
