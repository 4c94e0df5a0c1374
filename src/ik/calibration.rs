//! Subject calibration: scaling a generic model to a subject from a static trial, and placing
//! its markers (OpenSim's Scale tool: ModelScaler + MarkerPlacer, done as one least-squares fit).
//!
//! The method, its formulas and measured numbers are in `docs/calibration.md`. In short:
//!
//! 1. The static trial's markers are averaged over a window of frames (NaN-aware).
//! 2. A cold-started IK solve of the generic model gives the initial static pose.
//! 3. One bounded Levenberg–Marquardt fit over `x = [q, s, δ]` — the free coordinates `q` of
//!    the static pose, one uniform scale factor `s_k` per link (bounded, weakly pulled toward
//!    its initial value) and an offset correction `δ_m` for every observed marker that is not
//!    `fixed` (bounded, weakly pulled toward zero) — minimises
//!
//!    ```text
//!    Σ_i (w_i/w̄) ‖p_i(q, s, δ) − y_i‖²  +  Σ_k α² (s_k − s_k⁰)²  +  Σ_m β² ‖δ_m‖²
//!    ```
//!
//!    where a marker on link `L` sits at `s_L · o_m + δ_m` in that link (`o_m` its anatomical
//!    offset). The Jacobian is analytic (checked against central differences in the tests).
//! 4. [`scale_model`] writes the scale factors into the [`ModelFile`]; the placed markers' offsets
//!    follow.
//!
//! Which scale applies to which quantity is decided once, in [`scale_model`].

use std::collections::HashMap;
use std::ops::Range;

use anatomik_solvers::{
    Bounds, EvalError, IterationState, LevenbergMarquardt, LmConfig, ObserverAction, Problem,
    Termination, Workspace,
};
use nalgebra::{DMatrix, DVector};
use serde::Serialize;

use super::functional::{FunctionalCentre, functional_joint_centre};
use super::markerset::{MarkerMap, MarkerSet, MarkerSetError};
use super::trial::{FrameStatus, IkError, IkOptions, solve_trial};
use crate::io::MarkerTrajectories;
use crate::kinematics::{FigureData, forward_kinematics, marker_dofs};
use crate::math::{Iso3, Real, Vec3};
use crate::model::{
    CouplingSpec, Figure, FileLength, FrameSpec, LinkId, MarkerId, ModelError, ModelFile,
    MotionSection, Quantity,
};

/// Options of [`calibrate`].
#[derive(Clone, Debug)]
pub struct CalibrationOptions {
    /// The least-squares solver configuration.
    pub solver: LmConfig,
    /// Bounds of every scale factor.
    pub scale_bounds: (Real, Real),
    /// Largest correction of a free marker's offset along each link axis (m).
    pub offset_bound: Real,
    /// Weight `α` of the prior pulling each scale factor toward its initial value (m per unit
    /// scale: a 10 % deviation costs like a 1 mm marker error when `α = 0.01`).
    pub scale_prior: Real,
    /// Weight `β` of the prior pulling each free marker toward its anatomical offset
    /// (dimensionless: `β = 0.1` makes a 1 cm correction cost like a 1 mm marker error).
    pub offset_prior: Real,
    /// Initial scale factor of every link (e.g. measured height / model height); default 1.
    pub initial_scale: Real,
    /// Initial scale factors per link name, overriding `initial_scale`.
    pub initial_scales: HashMap<String, Real>,
    /// Links whose scale stays at its initial value.
    pub fixed_scales: Vec<String>,
    /// Groups of links that share one scale factor.
    pub groups: Vec<Vec<String>>,
    /// Tie each foot's links (`talus_*`, `calcaneus_*`/`calcn_*`, `toes_*` with the same side
    /// suffix) into one scale factor, as OpenSim's gait models scale the foot with one
    /// measurement. The talus and toes are otherwise observed weakly or not at all.
    pub tie_feet: bool,
    /// Subject mass (kg), written to the model.
    pub mass: Option<Real>,
    /// Subject height (m), written to the model; default: the model height times the mean
    /// scale factor.
    pub height: Option<Real>,
    /// A time budget: when this instant has passed, the initial pose solve (between frames)
    /// and the fit (between iterations) stop with [`CalibrationError::TimedOut`]. `None` (the
    /// default): no limit.
    pub deadline: Option<std::time::Instant>,
}

impl Default for CalibrationOptions {
    fn default() -> Self {
        CalibrationOptions {
            solver: LmConfig {
                ftol: 1e-12,
                xtol: 1e-12,
                gtol: 1e-12,
                max_iterations: 400,
                ..LmConfig::default()
            },
            scale_bounds: (0.7, 1.4),
            offset_bound: 0.05,
            scale_prior: 0.01,
            offset_prior: 0.1,
            initial_scale: 1.0,
            initial_scales: HashMap::new(),
            fixed_scales: Vec::new(),
            groups: Vec::new(),
            tie_feet: true,
            mass: None,
            height: None,
            deadline: None,
        }
    }
}

/// Why a calibration failed.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    /// The model file is invalid (or became invalid after scaling).
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The marker set names markers the model lacks.
    #[error(transparent)]
    MarkerSet(#[from] MarkerSetError),
    /// The static frames are empty or outside the trial.
    #[error("static frames {start}..{end} are empty or outside the trial's {frames} frames")]
    FrameRange {
        /// Start.
        start: usize,
        /// End (exclusive).
        end: usize,
        /// Frames in the trial.
        frames: usize,
    },
    /// Too few markers are present in the static frames.
    #[error(
        "only {present} mapped markers are present in the static frames; calibration needs at least {needed}"
    )]
    TooFewMarkers {
        /// Present.
        present: usize,
        /// Needed.
        needed: usize,
    },
    /// The initial static pose could not be found.
    #[error("the initial IK solve of the static pose failed: {0}")]
    InitialPose(String),
    /// The model has a feature the scale Jacobian does not cover.
    #[error("{element}: {reason}")]
    Unsupported {
        /// Where.
        element: String,
        /// What.
        reason: String,
    },
    /// Invalid options.
    #[error("invalid calibration options: {0}")]
    Options(String),
    /// [`CalibrationOptions::deadline`] passed before the calibration was done.
    #[error("the time budget ran out during {stage}")]
    TimedOut {
        /// What was running: the initial static pose, or the fit (with its iterations).
        stage: String,
    },
}

/// One link's scale factor.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct SegmentScale {
    /// Link name.
    pub link: String,
    /// Uniform scale factor.
    pub scale: Real,
    /// Whether any observed marker depends on it (otherwise it stays at its prior).
    pub observed: bool,
}

/// One marker's calibration.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct MarkerFit {
    /// Model marker.
    pub name: String,
    /// Trial label.
    pub label: String,
    /// Link.
    pub link: String,
    /// Kept at its (scaled) anatomical offset.
    pub fixed: bool,
    /// Calibrated offset in the link frame (m).
    pub offset: [Real; 3],
    /// The generic model's offset (m).
    pub anatomical_offset: [Real; 3],
    /// How far calibration moved it from its scaled anatomical offset (mm).
    pub moved_mm: Real,
    /// Static-pose residual ‖p − y‖ (mm).
    pub residual_mm: Real,
}

/// The calibration report (serialised to JSON by the CLI).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct CalibrationReport {
    /// The generic model's name.
    pub model: String,
    /// Static frames averaged, `[start, end)`.
    pub frames: [usize; 2],
    /// Their time span (s).
    pub time: [Real; 2],
    /// Markers used.
    pub markers_used: usize,
    /// RMS static residual over all markers (mm).
    pub rms_mm: Real,
    /// RMS static residual over the fixed markers (mm): the part scaling could not explain.
    pub fixed_rms_mm: Real,
    /// Largest static residual (mm).
    pub max_mm: Real,
    /// The marker with the largest residual.
    pub worst: String,
    /// Scale factors.
    pub scales: Vec<SegmentScale>,
    /// Marker fits.
    pub markers: Vec<MarkerFit>,
    /// Static pose (coordinate name, value in SI).
    pub pose: Vec<(String, Real)>,
    /// Solver iterations.
    pub iterations: usize,
    /// Solver termination.
    pub termination: String,
    /// Labels the marker set maps that the trial lacks.
    pub absent_labels: Vec<String>,
    /// Marker-pair measurements applied (scales held at these values).
    pub measurements: Vec<MeasuredScale>,
    /// Functional joint centres ([`calibrate_functional`]) and whether each was applied.
    pub functional: Vec<(FunctionalCentre, bool)>,
}

/// A scale factor from a marker-pair measurement.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct MeasuredScale {
    /// Measurement name.
    pub name: String,
    /// Links it scales.
    pub links: Vec<String>,
    /// Pairs used (both markers present).
    pub pairs_used: usize,
    /// The scale factor.
    pub scale: Real,
}

/// A calibrated subject model.
#[derive(Clone, Debug)]
pub struct Calibration {
    /// The personalised model (same units as the input file).
    pub model: ModelFile,
    /// The report.
    pub report: CalibrationReport,
}

impl Calibration {
    /// The model as TOML, with the calibration summary in header comments.
    pub fn model_text(&self) -> String {
        let r = &self.report;
        let mut h = format!(
            "# Calibrated by `anatomik calibrate` from model {:?}, static frames {}..{} ({:.3}–{:.3} s).\n\
             # Static residuals: RMS {:.2} mm over {} markers ({}), max {:.2} mm at {}.\n\
             # Scale factors:",
            r.model,
            r.frames[0],
            r.frames[1],
            r.time[0],
            r.time[1],
            r.rms_mm,
            r.markers_used,
            if r.fixed_rms_mm.is_finite() {
                format!("fixed markers {:.2} mm", r.fixed_rms_mm)
            } else {
                "no fixed markers".to_owned()
            },
            r.max_mm,
            r.worst
        );
        for s in &r.scales {
            h.push_str(&format!(
                " {} {:.4}{}",
                s.link,
                s.scale,
                if s.observed { "" } else { "*" }
            ));
        }
        h.push_str("  (* = no marker observes it)\n# Marker residuals (mm):");
        for (i, m) in r.markers.iter().enumerate() {
            if i % 8 == 0 {
                h.push_str("\n#  ");
            }
            h.push_str(&format!(" {} {:.1}", m.name, m.residual_mm));
        }
        h.push_str("\n\n");
        h + &self.model.to_toml()
    }
}

fn length_unit(file: &ModelFile) -> Real {
    match file.units.length {
        FileLength::Metres => 1.0,
        FileLength::Millimetres => 1e-3,
    }
}

fn scale3(v: &mut [Real; 3], s: Real) {
    for x in v.iter_mut() {
        *x *= s;
    }
}

fn scale_frame(f: &mut FrameSpec, s: Real) {
    if let Some(t) = f.translation.as_mut() {
        scale3(t, s);
    }
}

fn scale_coupling(c: &mut CouplingSpec, s: Real) {
    if let Some(l) = c.linear.as_mut() {
        l[0] *= s;
        l[1] *= s;
    }
    if let Some(p) = c.polynomial.as_mut() {
        p.iter_mut().for_each(|v| *v *= s);
    }
    if let Some(sp) = c.spline.as_mut() {
        sp.y.iter_mut().for_each(|v| *v *= s);
    }
    if let Some(v) = c.constant.as_mut() {
        *v *= s;
    }
}

fn scale_motion(m: &mut MotionSection, s: Real) {
    if let Some(r) = m.rotation.as_mut() {
        if let Some(p) = r.point.as_mut() {
            scale3(p, s);
        }
        if let Some(p) = r.pitch.as_mut() {
            *p *= s;
        }
    }
    if let (Some(_), Some(c)) = (m.translation.as_ref(), m.coupling.as_mut()) {
        scale_coupling(c, s);
    }
    if let Some(h) = m.helical.as_mut() {
        scale_frame(&mut h.base, s);
        for st in &mut h.steps {
            scale3(&mut st.point, s);
            st.slide *= s;
        }
    }
}

/// Scales a model file segment by segment (uniform factor per link; links not in `scales` keep
/// factor 1).
///
/// The scale of link `k` applies to every length expressed in link `k`'s frame or in the frame
/// of a joint whose parent is `k` — OpenSim's rule that a joint's parent offset scales with the
/// parent body:
///
/// - the markers on `k` (offsets);
/// - for each joint whose parent link is `k`: its `frame` translation, its `child_frame`
///   translation (OpenSim would scale the child offset with the child body; the built-in models
///   have none), rotation axis points and pitches, helical tables (base translation, step
///   points and slides) and the laws of coupled translations.
///
/// Not scaled: the root joint's frame and the figure's world frame, angles and axis directions,
/// and translations driven by a primary coordinate (their values are coordinates). The figure
/// height is multiplied by the mean factor.
///
/// ```
/// use std::collections::HashMap;
/// use anatomik::ik::scale_model;
/// use anatomik::model::ModelFile;
/// let file = ModelFile::parse(anatomik::model::builtin_source("hinge").unwrap(), "hinge").unwrap();
/// let scaled = scale_model(&file, &HashMap::from([("femur_r".to_string(), 1.1)]));
/// let knee = |f: &ModelFile| f.links.iter().find(|l| l.name == "tibia_r").unwrap()
///     .joint.frame.translation.unwrap()[1];
/// assert!((knee(&scaled) - 1.1 * knee(&file)).abs() < 1e-12);
/// ```
pub fn scale_model(file: &ModelFile, scales: &HashMap<String, Real>) -> ModelFile {
    let mut out = file.clone();
    let of = |name: &str| scales.get(name).copied().unwrap_or(1.0);
    let coupled = coupled_lengths(file);
    for link in &mut out.links {
        let Some(parent) = link.parent.as_deref() else {
            continue;
        };
        let s = of(parent);
        scale_frame(&mut link.joint.frame, s);
        scale_frame(&mut link.joint.child_frame, s);
        for m in &mut link.joint.motions {
            // A translation driven by a coupled length coordinate takes its value from that
            // coordinate's law, scaled below (issue #16).
            if m.coordinate.as_ref().is_some_and(|c| coupled.contains(c)) {
                continue;
            }
            scale_motion(m, s);
        }
        // A coupled length coordinate scales with its joint's parent, as OpenSim scales a
        // CoordinateCouplerConstraint's scale_factor.
        for c in &mut link.joint.coordinates {
            if c.quantity == Quantity::Length
                && let Some(cp) = c.coupled.as_mut()
            {
                scale_coupling(&mut cp.law, s);
            }
        }
    }
    for m in &mut out.markers {
        scale3(&mut m.offset, of(&m.link));
    }
    if let Some(h) = out.figure.height.as_mut() {
        let n = file.links.len().max(1) as Real;
        let mean = file.links.iter().map(|l| of(&l.name)).sum::<Real>() / n;
        *h *= mean;
    }
    out
}

/// Averages the static trial's frames `frames` into a one-frame trial (NaN-aware: a marker is
/// present when it is present in at least half of the frames).
///
/// # Errors
/// [`CalibrationError::FrameRange`] for an empty range or one outside the trial.
pub fn average_frames(
    traj: &MarkerTrajectories,
    frames: Range<usize>,
) -> Result<MarkerTrajectories, CalibrationError> {
    if frames.start >= frames.end || frames.end > traj.num_samples() {
        return Err(CalibrationError::FrameRange {
            start: frames.start,
            end: frames.end,
            frames: traj.num_samples(),
        });
    }
    let n = traj.num_points();
    let mut positions = Vec::with_capacity(n);
    for p in 0..n {
        let v: Vec<Vec3> = frames.clone().filter_map(|f| traj.get(f, p)).collect();
        positions.push(if !v.is_empty() && 2 * v.len() >= frames.len() {
            v.iter().sum::<Vec3>() / v.len() as Real
        } else {
            Vec3::repeat(Real::NAN)
        });
    }
    let mid = (traj.time[frames.start] + traj.time[frames.end - 1]) / 2.0;
    Ok(MarkerTrajectories {
        labels: traj.labels.clone(),
        kinds: traj.kinds.clone(),
        rate_hz: traj.rate_hz,
        time: vec![mid],
        positions,
        source_units: traj.source_units,
        up_axis: traj.up_axis,
        first_sample: traj.first_sample + frames.start,
    })
}

/// One observed marker of the calibration problem.
#[derive(Clone, Debug)]
struct CalObs {
    marker: MarkerId,
    /// Index of the marker in the model file.
    file_index: usize,
    /// Its link (figure id) and the link's scale parameter.
    link: LinkId,
    target: Vec3,
    sqrt_w: Real,
    /// Parameter index of its δ (3 columns), when free.
    delta: Option<usize>,
    /// Kept at its scaled anatomical offset.
    fixed: bool,
    label: String,
}

/// The joint least-squares problem over the static pose, the scale factors and the free
/// markers' offsets (see the module documentation). Each evaluation rebuilds the figure from
/// the scaled model file (a calibration is a one-off; this allocates).
#[derive(Debug)]
pub struct CalibrationProblem {
    base: ModelFile,
    len: Real,
    /// Figure link index → scale parameter (offset into x) or `None` when fixed.
    scale_param: Vec<Option<usize>>,
    /// Link names in figure order.
    link_names: Vec<String>,
    /// Figure link index → parent.
    parents: Vec<Option<LinkId>>,
    /// Anatomical marker offsets (SI, unscaled), per model-file marker.
    anatomical: Vec<Vec3>,
    free: Vec<usize>,
    param_of: Vec<Option<usize>>,
    q: Vec<Real>,
    n_scales: usize,
    /// Initial scale per link.
    scale0: Vec<Real>,
    /// Initial scale per scale parameter.
    param_scale0: Vec<Real>,
    obs: Vec<CalObs>,
    n_delta: usize,
    scale_prior: Real,
    offset_prior: Real,
    /// Figure and data of the last evaluation.
    state: Option<(Figure, FigureData)>,
}

impl CalibrationProblem {
    fn scales_of(&self, x: &DVector<Real>) -> HashMap<String, Real> {
        let n = self.free.len();
        let mut out = HashMap::new();
        for (l, p) in self.scale_param.iter().enumerate() {
            let s = match p {
                Some(p) => x[n + p],
                None => self.scale0[l],
            };
            out.insert(self.link_names[l].clone(), s);
        }
        out
    }

    /// The calibrated model file at parameters `x`.
    fn model_at(&self, x: &DVector<Real>) -> ModelFile {
        let mut file = scale_model(&self.base, &self.scales_of(x));
        let off = self.free.len() + self.n_scales;
        for o in &self.obs {
            if let Some(d) = o.delta {
                let m = &mut file.markers[o.file_index];
                for a in 0..3 {
                    m.offset[a] += x[off + d + a] / self.len;
                }
            }
        }
        file
    }

    fn scale_value(&self, x: &DVector<Real>, link: usize) -> Real {
        match self.scale_param[link] {
            Some(p) => x[self.free.len() + p],
            None => self.scale0[link],
        }
    }
}

impl Problem for CalibrationProblem {
    fn num_params(&self) -> usize {
        self.free.len() + self.n_scales + self.n_delta
    }

    fn num_residuals(&self) -> usize {
        3 * self.obs.len() + self.n_scales + self.n_delta
    }

    fn evaluate(
        &mut self,
        x: &DVector<Real>,
        r: &mut DVector<Real>,
        jacobian: Option<&mut DMatrix<Real>>,
    ) -> Result<(), EvalError> {
        let file = self.model_at(x);
        let (fig, _) = file.build("<calibration>").map_err(|_| EvalError)?;
        let mut data = fig.data();
        let mut q = self.q.clone();
        for (p, &c) in self.free.iter().enumerate() {
            q[c] = x[p];
        }
        forward_kinematics(&fig, &mut data, &q);
        let nf = self.free.len();
        let off_d = nf + self.n_scales;
        let mut jac = jacobian;
        for (i, o) in self.obs.iter().enumerate() {
            let p = data.marker(o.marker);
            let e = (p - o.target) * o.sqrt_w;
            r[3 * i] = e.x;
            r[3 * i + 1] = e.y;
            r[3 * i + 2] = e.z;
            let Some(j) = jac.as_deref_mut() else {
                continue;
            };
            for (c, v) in marker_dofs(&fig, &data, o.marker) {
                if let Some(pi) = self.param_of[c.index()] {
                    for a in 0..3 {
                        j[(3 * i + a, pi)] += o.sqrt_w * v[a];
                    }
                }
            }
            // Scale columns. The marker's own link: ∂p/∂s_L = R_L o_m.
            let l = o.link.index();
            let rot = data.world_from_link(o.link).rotation;
            if let Some(sp) = self.scale_param[l] {
                let d = rot * self.anatomical[o.file_index];
                for a in 0..3 {
                    j[(3 * i + a, nf + sp)] += o.sqrt_w * d[a];
                }
            }
            // Each ancestor k, with child c on the chain: every length of joint c is linear in
            // s_k, so ∂p/∂s_k = (O_c − O_k) / s_k (link origins in the world).
            let mut child = o.link;
            while let Some(k) = self.parents[child.index()] {
                if let Some(sp) = self.scale_param[k.index()] {
                    let s = self.scale_value(x, k.index());
                    let d = (data.world_from_link(child).translation.vector
                        - data.world_from_link(k).translation.vector)
                        / s;
                    for a in 0..3 {
                        j[(3 * i + a, nf + sp)] += o.sqrt_w * d[a];
                    }
                }
                child = k;
            }
            if let Some(dp) = o.delta {
                let rot = rot.to_rotation_matrix();
                for a in 0..3 {
                    for b in 0..3 {
                        j[(3 * i + a, off_d + dp + b)] += o.sqrt_w * rot[(a, b)];
                    }
                }
            }
        }
        let base = 3 * self.obs.len();
        for (p, s0) in self.param_scale0.iter().enumerate() {
            r[base + p] = self.scale_prior * (x[nf + p] - s0);
            if let Some(j) = jac.as_deref_mut() {
                j[(base + p, nf + p)] = self.scale_prior;
            }
        }
        let base = base + self.n_scales;
        for k in 0..self.n_delta {
            r[base + k] = self.offset_prior * x[off_d + k];
            if let Some(j) = jac.as_deref_mut() {
                j[(base + k, off_d + k)] = self.offset_prior;
            }
        }
        self.state = Some((fig, data));
        Ok(())
    }
}

/// Everything [`calibrate`] sets up before solving: the problem, its start and bounds.
#[derive(Debug)]
pub struct CalibrationSetup {
    /// Marker-pair measurements applied.
    pub measured: Vec<MeasuredScale>,
    /// The problem.
    pub problem: CalibrationProblem,
    /// Start parameters `[q, s, δ]`.
    pub x0: DVector<Real>,
    /// Bounds.
    pub bounds: Bounds,
    /// The marker map against the generic figure.
    pub map: MarkerMap,
}

/// Scale factors from the marker set's measurements.
fn measure_scales(
    generic: &Figure,
    set: &MarkerSet,
    avg: &MarkerTrajectories,
    map: &MarkerMap,
    world_from_lab: &Iso3,
) -> Result<Vec<MeasuredScale>, CalibrationError> {
    let mut data = generic.data();
    let q: Vec<Real> = generic.default_q().iter().copied().collect();
    forward_kinematics(generic, &mut data, &q);
    let mut out = Vec::new();
    for m in &set.measurements {
        let mut ratios = Vec::new();
        for [a, b] in &m.pairs {
            let id = |n: &str| {
                generic
                    .marker_id(n)
                    .map_err(|_| CalibrationError::Unsupported {
                        element: format!("measurement {:?}", m.name),
                        reason: format!("model {:?} has no marker {n:?}", generic.name()),
                    })
            };
            let (ia, ib) = (id(a)?, id(b)?);
            let seen = |i: MarkerId| {
                map.pairs
                    .iter()
                    .find(|p| p.marker == i)
                    .and_then(|p| avg.get(0, p.point))
                    .map(|y| world_from_lab * nalgebra::Point3::from(y))
            };
            if let (Some(ya), Some(yb)) = (seen(ia), seen(ib)) {
                let model = (data.marker(ia) - data.marker(ib)).norm();
                if model > 0.0 {
                    ratios.push((ya - yb).norm() / model);
                }
            }
        }
        if ratios.is_empty() {
            continue;
        }
        out.push(MeasuredScale {
            name: m.name.clone(),
            links: m.links.clone(),
            pairs_used: ratios.len(),
            scale: ratios.iter().sum::<Real>() / ratios.len() as Real,
        });
    }
    Ok(out)
}

/// Each side's foot links (`talus_X`, `calcaneus_X` or `calcn_X`, `toes_X`), as groups.
fn foot_groups(links: &[String]) -> Vec<Vec<String>> {
    side_groups(links, &["talus", "calcaneus", "calcn", "toes"])
}

/// Each side's shoulder girdle (`clavicle_X`, `scapula_X`) and forearm with hand (`ulna_X`,
/// `radius_X`, `hand_X`), as groups: no marker set observes the clavicle, the ulna or the
/// hand's length on its own (Plug-in Gait: SHO on the scapula, WRA/WRB on the radius, one FIN).
fn arm_groups(links: &[String]) -> Vec<Vec<String>> {
    let mut out = side_groups(links, &["clavicle", "scapula"]);
    out.extend(side_groups(links, &["ulna", "radius", "hand"]));
    out
}

/// Per side suffix, the links whose name stem is one of `stems`, as groups of two or more.
fn side_groups(links: &[String], stems: &[&str]) -> Vec<Vec<String>> {
    let mut by_side: Vec<(String, Vec<String>)> = Vec::new();
    for n in links {
        let Some((stem, side)) = n.rsplit_once('_') else {
            continue;
        };
        if !stems.contains(&stem) {
            continue;
        }
        match by_side.iter_mut().find(|(s, _)| s == side) {
            Some((_, g)) => g.push(n.clone()),
            None => by_side.push((side.to_owned(), vec![n.clone()])),
        }
    }
    by_side
        .into_iter()
        .map(|(_, g)| g)
        .filter(|g| g.len() > 1)
        .collect()
}

/// The coupled (dependent) coordinates that are lengths: their laws scale, not the
/// translations they drive.
fn coupled_lengths(file: &ModelFile) -> std::collections::HashSet<String> {
    file.links
        .iter()
        .flat_map(|l| &l.joint.coordinates)
        .filter(|c| c.coupled.is_some() && c.quantity == Quantity::Length)
        .map(|c| c.name.clone())
        .collect()
}

/// Checks that every length the scale Jacobian assumes linear in a scale factor is scaled by
/// [`scale_model`]: no primary-coordinate translations below the root.
fn check_supported(file: &ModelFile) -> Result<(), CalibrationError> {
    let coupled = coupled_lengths(file);
    for l in file.links.iter().filter(|l| l.parent.is_some()) {
        for m in &l.joint.motions {
            let by_coupled = m.coordinate.as_ref().is_some_and(|c| coupled.contains(c));
            let primary_translation =
                m.translation.is_some() && m.coupling.is_none() && !by_coupled;
            if primary_translation || m.free.is_some() {
                return Err(CalibrationError::Unsupported {
                    element: format!("link {:?} › joint {:?}", l.name, l.joint.name),
                    reason: "a translation driven by a primary coordinate below the root cannot be scaled".into(),
                });
            }
        }
    }
    Ok(())
}

/// Sets up the calibration problem (see [`calibrate`]); exposed for tests (Jacobian checks).
///
/// # Errors
/// As [`calibrate`].
pub fn calibration_setup(
    model: &ModelFile,
    static_traj: &MarkerTrajectories,
    set: &MarkerSet,
    world_from_lab: &Iso3,
    frames: Range<usize>,
    options: &CalibrationOptions,
) -> Result<CalibrationSetup, CalibrationError> {
    check_supported(model)?;
    let (lo, hi) = options.scale_bounds;
    if !(lo > 0.0 && lo <= options.initial_scale && options.initial_scale <= hi) {
        return Err(CalibrationError::Options(format!(
            "scale bounds ({lo}, {hi}) must be positive and hold the initial scale {}",
            options.initial_scale
        )));
    }
    let avg = average_frames(static_traj, frames)?;
    let (generic, _) = model.build("<generic model>")?;
    let map = set.resolve(&generic, &avg.labels, "<marker set>")?;
    let present: Vec<_> = map
        .pairs
        .iter()
        .filter(|p| avg.get(0, p.point).is_some())
        .cloned()
        .collect();
    if present.len() < 4 {
        return Err(CalibrationError::TooFewMarkers {
            present: present.len(),
            needed: 4,
        });
    }
    let map_present = MarkerMap {
        pairs: present.clone(),
        unused_labels: map.unused_labels.clone(),
        absent_labels: map.absent_labels.clone(),
    };

    // Marker-pair measurements: measured distance / generic distance (default pose).
    let measured = measure_scales(&generic, set, &avg, &map, world_from_lab)?;
    let mut initial_scales = options.initial_scales.clone();
    let mut fixed_scales = options.fixed_scales.clone();
    for m in &measured {
        for l in &m.links {
            initial_scales.insert(l.clone(), m.scale);
            fixed_scales.push(l.clone());
        }
    }

    // Initial pose: the generic model, scaled by the initial scales, cold-started.
    let link_names: Vec<String> = generic.links().iter().map(|l| l.name.clone()).collect();
    let scale0: Vec<Real> = link_names
        .iter()
        .map(|n| {
            initial_scales
                .get(n)
                .copied()
                .unwrap_or(options.initial_scale)
        })
        .collect();
    let init_scales: HashMap<String, Real> = link_names
        .iter()
        .cloned()
        .zip(scale0.iter().copied())
        .collect();
    let (start_fig, _) = scale_model(model, &init_scales).build("<initial model>")?;
    let ik = IkOptions {
        retry_rms: 0.0,
        deadline: options.deadline,
        ..IkOptions::default()
    };
    let sol = solve_trial(
        &start_fig,
        &avg,
        &map_present,
        world_from_lab,
        0..1,
        &ik,
        &mut |_| {},
    )
    .map_err(|e| match e {
        IkError::TimedOut { .. } => CalibrationError::TimedOut {
            stage: "the initial IK solve of the static pose".into(),
        },
        e => CalibrationError::InitialPose(e.to_string()),
    })?;
    if sol.frames[0].status != FrameStatus::Solved {
        return Err(CalibrationError::InitialPose(format!(
            "{:?}",
            sol.frames[0].status
        )));
    }
    let q0 = &sol.q[0];

    let free: Vec<usize> = (0..generic.nq())
        .filter(|&c| !generic.coordinates()[c].locked)
        .collect();
    let mut param_of = vec![None; generic.nq()];
    for (p, &c) in free.iter().enumerate() {
        param_of[c] = Some(p);
    }
    // Scale parameters: links not fixed by the options, groups sharing one.
    let mut groups = options.groups.clone();
    if options.tie_feet {
        groups.extend(foot_groups(&link_names));
    }
    groups.extend(arm_groups(&link_names));
    let group_of = |n: &str| groups.iter().position(|g| g.iter().any(|m| m == n));
    let mut scale_param = vec![None; link_names.len()];
    let mut group_param: HashMap<usize, usize> = HashMap::new();
    let mut param_scale0 = Vec::new();
    for (l, n) in link_names.iter().enumerate() {
        if fixed_scales.contains(n) {
            continue;
        }
        let p = match group_of(n) {
            Some(g) => *group_param.entry(g).or_insert_with(|| {
                param_scale0.push(scale0[l]);
                param_scale0.len() - 1
            }),
            None => {
                param_scale0.push(scale0[l]);
                param_scale0.len() - 1
            }
        };
        scale_param[l] = Some(p);
    }
    let n_scales = param_scale0.len();
    let len = length_unit(model);
    let anatomical: Vec<Vec3> = model
        .markers
        .iter()
        .map(|m| Vec3::from(m.offset) * len)
        .collect();
    let file_index: HashMap<&str, usize> = model
        .markers
        .iter()
        .enumerate()
        .map(|(i, m)| (m.name.as_str(), i))
        .collect();
    let mean_w = present.iter().map(|p| p.weight).sum::<Real>() / present.len() as Real;
    let mut n_delta = 0;
    let mut obs = Vec::new();
    for p in &present {
        let mk = &generic.markers()[p.marker.index()];
        let fixed = set
            .fixed
            .iter()
            .find(|(n, _)| *n == mk.name)
            .map_or(mk.fixed, |(_, f)| *f);
        let delta = (!fixed).then(|| {
            n_delta += 3;
            n_delta - 3
        });
        obs.push(CalObs {
            marker: p.marker,
            file_index: file_index[mk.name.as_str()],
            link: mk.link,
            target: world_from_lab
                * nalgebra::Point3::from(avg.get(0, p.point).expect("present")).coords,
            sqrt_w: (p.weight / mean_w).sqrt(),
            delta,
            fixed,
            label: p.label.clone(),
        });
    }
    // `world_from_lab * Point3` keeps the translation; the `.coords` above takes it back out.
    let problem = CalibrationProblem {
        base: model.clone(),
        len,
        scale_param,
        parents: generic.links().iter().map(|l| l.parent).collect(),
        link_names,
        anatomical,
        param_of,
        q: q0.clone(),
        n_scales,
        scale0: scale0.clone(),
        param_scale0: param_scale0.clone(),
        obs,
        n_delta,
        scale_prior: options.scale_prior,
        offset_prior: options.offset_prior,
        free: free.clone(),
        state: None,
    };
    let n = problem.num_params();
    let mut x0 = DVector::zeros(n);
    let (qlo, qhi) = generic.bounds();
    let mut lower = DVector::from_element(n, -Real::INFINITY);
    let mut upper = DVector::from_element(n, Real::INFINITY);
    for (p, &c) in free.iter().enumerate() {
        x0[p] = q0[c];
        lower[p] = qlo[c].min(q0[c]);
        upper[p] = qhi[c].max(q0[c]);
    }
    for (sp, s0) in param_scale0.iter().enumerate() {
        x0[free.len() + sp] = *s0;
        lower[free.len() + sp] = lo;
        upper[free.len() + sp] = hi;
    }
    let od = free.len() + n_scales;
    for k in 0..n_delta {
        lower[od + k] = -options.offset_bound;
        upper[od + k] = options.offset_bound;
    }
    let bounds = Bounds::new(lower, upper).map_err(|e| CalibrationError::Options(e.to_string()))?;
    Ok(CalibrationSetup {
        measured,
        problem,
        x0,
        bounds,
        map: map_present,
    })
}

/// Calibrates `model` to a subject from a static trial.
///
/// `static_traj` frames `frames` are averaged (e.g. the middle second), `set` maps its labels to
/// model markers, `world_from_lab` brings lab coordinates into the model's world. Returns the
/// personalised model (scaled by [`scale_model`], free markers placed, height and mass set) and
/// a report with the static residuals.
///
/// # Errors
/// [`CalibrationError`] when the model is invalid or unsupported, the frames or markers are
/// insufficient, or the initial pose cannot be found.
pub fn calibrate(
    model: &ModelFile,
    static_traj: &MarkerTrajectories,
    set: &MarkerSet,
    world_from_lab: &Iso3,
    frames: Range<usize>,
    options: &CalibrationOptions,
) -> Result<Calibration, CalibrationError> {
    let CalibrationSetup {
        measured,
        mut problem,
        mut x0,
        bounds,
        map,
    } = calibration_setup(
        model,
        static_traj,
        set,
        world_from_lab,
        frames.clone(),
        options,
    )?;
    let lm = LevenbergMarquardt::new(options.solver)
        .map_err(|e| CalibrationError::Options(e.to_string()))?;
    let mut ws = Workspace::new(problem.num_residuals(), problem.num_params());
    let deadline = options.deadline;
    let rep = lm.minimize_observed(
        &mut problem,
        &mut x0,
        Some(&bounds),
        &mut ws,
        &mut |_: &IterationState<'_>| {
            if deadline.is_some_and(|d| std::time::Instant::now() >= d) {
                ObserverAction::Stop
            } else {
                ObserverAction::Continue
            }
        },
    );
    if rep.termination == Termination::StoppedByObserver {
        return Err(CalibrationError::TimedOut {
            stage: format!("the calibration fit (after {} iterations)", rep.iterations),
        });
    }
    // Re-evaluate at the solution for the final state.
    let mut r = DVector::zeros(problem.num_residuals());
    problem
        .evaluate(&x0, &mut r, None)
        .map_err(|_| CalibrationError::Options("the solution does not evaluate".into()))?;
    let mut file = problem.model_at(&x0);
    let scales = problem.scales_of(&x0);
    if let Some(h) = options.height {
        file.figure.height = Some(h / problem.len);
    }
    if let Some(m) = options.mass {
        file.figure.mass = Some(m);
    }
    file.figure.description = format!(
        "{} Calibrated to a subject by `anatomik calibrate`.",
        file.figure.description
    )
    .trim()
    .to_owned();
    let (fig, data) = problem.state.as_ref().expect("evaluated");
    // Which links does some observed marker depend on?
    let mut observed = vec![false; problem.link_names.len()];
    for o in &problem.obs {
        let mut l = Some(o.link);
        while let Some(k) = l {
            observed[k.index()] = true;
            l = problem.parents[k.index()];
        }
    }
    let mut markers = Vec::new();
    for o in &problem.obs {
        let mk = &fig.markers()[o.marker.index()];
        let res = (data.marker(o.marker) - o.target).norm() * 1e3;
        let s = scales[&fig.links()[mk.link.index()].name];
        let anat = problem.anatomical[o.file_index];
        markers.push(MarkerFit {
            name: mk.name.clone(),
            label: o.label.clone(),
            link: fig.links()[mk.link.index()].name.clone(),
            fixed: o.fixed,
            offset: mk.offset.into(),
            anatomical_offset: anat.into(),
            moved_mm: (mk.offset - anat * s).norm() * 1e3,
            residual_mm: res,
        });
    }
    let rms = |it: &mut dyn Iterator<Item = Real>| {
        let v: Vec<Real> = it.collect();
        if v.is_empty() {
            Real::NAN
        } else {
            (v.iter().map(|e| e * e).sum::<Real>() / v.len() as Real).sqrt()
        }
    };
    let worst = markers
        .iter()
        .max_by(|a, b| a.residual_mm.total_cmp(&b.residual_mm))
        .expect("markers present");
    let report = CalibrationReport {
        model: model.figure.name.clone(),
        frames: [frames.start, frames.end],
        time: [
            static_traj.time[frames.start],
            static_traj.time[frames.end - 1],
        ],
        markers_used: markers.len(),
        rms_mm: rms(&mut markers.iter().map(|m| m.residual_mm)),
        fixed_rms_mm: rms(&mut markers.iter().filter(|m| m.fixed).map(|m| m.residual_mm)),
        max_mm: worst.residual_mm,
        worst: worst.name.clone(),
        scales: problem
            .link_names
            .iter()
            .enumerate()
            .map(|(l, n)| SegmentScale {
                link: n.clone(),
                scale: scales[n],
                observed: observed[l],
            })
            .collect(),
        pose: problem
            .free
            .iter()
            .enumerate()
            .map(|(p, &c)| (fig.coordinates()[c].name.clone(), x0[p]))
            .collect(),
        markers,
        iterations: rep.iterations,
        termination: format!("{:?}", rep.termination),
        absent_labels: map.absent_labels.clone(),
        measurements: measured,
        functional: Vec::new(),
    };
    Ok(Calibration {
        model: file,
        report,
    })
}

/// The frames of the middle `seconds` of a trial (all frames when it is shorter): the default
/// static window.
///
/// ```
/// let time: Vec<f64> = (0..300).map(|i| i as f64 / 60.0).collect();
/// assert_eq!(anatomik::ik::calibration::middle_window(&time, 1.0), 120..180);
/// ```
pub fn middle_window(time: &[Real], seconds: Real) -> Range<usize> {
    let (Some(&a), Some(&b)) = (time.first(), time.last()) else {
        return 0..0;
    };
    if b - a <= seconds {
        return 0..time.len();
    }
    let mid = (a + b) / 2.0;
    let start = time.partition_point(|&t| t < mid - seconds / 2.0 - 1e-9);
    let end = time.partition_point(|&t| t <= mid + seconds / 2.0 + 1e-9);
    start..end.max(start + 1)
}

/// A motion trial for functional joint centres ([`calibrate_functional`]).
#[derive(Clone, Debug)]
pub struct FunctionalTrial<'a> {
    /// The trial.
    pub traj: &'a MarkerTrajectories,
    /// Its lab-to-world transform.
    pub world_from_lab: &'a Iso3,
    /// Frames to use.
    pub frames: Range<usize>,
}

/// Functional centres farther than this from the model's (m) are reported but not applied.
pub const FUNCTIONAL_MAX_SHIFT: Real = 0.05;

/// [`calibrate`], then functional hip joint centres: each joint whose parent is a root link
/// (the hips of the built-in models) gets the sphere-fit centre of its child's markers in the
/// root frame, measured on `motion` with the calibrated model ([`functional_joint_centre`]).
/// The joint frames move there (a shift above [`FUNCTIONAL_MAX_SHIFT`] is reported, not
/// applied) and the calibration is re-run with the root's scale held, so the thigh scales and
/// markers refit to the functional centres.
///
/// # Errors
/// As [`calibrate`].
pub fn calibrate_functional(
    model: &ModelFile,
    static_traj: &MarkerTrajectories,
    set: &MarkerSet,
    world_from_lab: &Iso3,
    frames: Range<usize>,
    motion: FunctionalTrial<'_>,
    options: &CalibrationOptions,
) -> Result<Calibration, CalibrationError> {
    let first = calibrate(
        model,
        static_traj,
        set,
        world_from_lab,
        frames.clone(),
        options,
    )?;
    let (fig, _) = first.model.build("<calibrated model>")?;
    let map = set.resolve(&fig, &motion.traj.labels, "<marker set>")?;
    let len = length_unit(model);
    let mut base = model.clone();
    let mut options2 = options.clone();
    let mut found = Vec::new();
    for (i, link) in fig.links().iter().enumerate() {
        let Some(root) = link.parent else { continue };
        if fig.links()[root.index()].parent.is_some() {
            continue;
        }
        let root_name = &fig.links()[root.index()].name;
        let Some(c) = functional_joint_centre(
            &fig,
            motion.traj,
            &map,
            motion.world_from_lab,
            motion.frames.clone(),
            LinkId(i as u32),
        ) else {
            continue;
        };
        let shift = (Vec3::from(c.centre) - Vec3::from(c.model_centre)).norm();
        let apply = shift <= FUNCTIONAL_MAX_SHIFT;
        if apply {
            let s_root = first
                .report
                .scales
                .iter()
                .find(|s| &s.link == root_name)
                .map_or(1.0, |s| s.scale);
            let section = base
                .links
                .iter_mut()
                .find(|l| l.name == link.name)
                .expect("the figure's links come from the file");
            let t = Vec3::from(c.centre) / s_root / len;
            section.joint.frame.translation = Some(t.into());
            options2.initial_scales.insert(root_name.clone(), s_root);
            if !options2.fixed_scales.contains(root_name) {
                options2.fixed_scales.push(root_name.clone());
            }
        }
        found.push((c, apply));
    }
    if !found.iter().any(|(_, a)| *a) {
        let mut cal = first;
        cal.report.functional = found;
        return Ok(cal);
    }
    let mut cal = calibrate(&base, static_traj, set, world_from_lab, frames, &options2)?;
    cal.report.functional = found;
    Ok(cal)
}
