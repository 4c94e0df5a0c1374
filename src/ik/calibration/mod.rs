//! Subject calibration: scaling a generic model to a subject and placing its markers, from a
//! static trial (OpenSim's Scale tool: ModelScaler + MarkerPlacer, done as one least-squares
//! fit) or from the motion trial itself (AddBiomechanics' approach), by default.
//!
//! The method, its formulas and measured numbers are in `docs/calibration.md`. In short, one
//! bounded, robust least-squares problem over `K` frames: per frame the free coordinates `q_k`,
//! and shared by all frames one uniform scale factor per link (or group of links), optional
//! corrections of the hip joint origins, and an offset correction `δ_m` for every observed
//! marker that is not `fixed`:
//!
//! ```text
//! Σ_k Σ_i ρ((w_i/w̄) ‖p_i(q_k, σ, c, δ) − y_ki‖²)  +  K (α² ‖σ − σ⁰‖² + γ² ‖c‖² + β² ‖δ‖²)
//! ```
//!
//! (`ρ` the robust loss, the priors counted once per frame). A marker on link `L` sits at
//! `σ_L o_m + δ_m` in that link (`o_m` its anatomical offset). The problem has the arrow
//! structure of bundle adjustment, and `anatomik-solvers`' block-arrow LM eliminates the pose
//! blocks by a Schur complement; the Jacobian is analytic ([`problem`] documents it, the tests
//! check it against central differences).
//!
//! - [`calibrate`]: a static trial, its window averaged into one frame (`K = 1`, least
//!   squares).
//! - [`calibrate_motion`]: about 40 frames of a motion trial spread over its poses
//!   ([`select_frames`]), with a Cauchy loss so that label swaps and bad frames do not pull.
//! - [`scale_model`] writes the scale factors into the [`ModelFile`]; the placed markers'
//!   offsets follow. Which scale applies to which length is decided once, there (and, for a
//!   built figure, in [`Figure::rescale_from`](crate::model::Figure::rescale_from)).
//! - [`static_check`]: whether a static window is still.

mod fit;
mod frames;
pub mod opensim;
pub mod problem;
mod scale;
mod static_check;

use std::collections::HashMap;
use std::ops::Range;

use anatomik_solvers::{LmConfig, Loss};
use serde::Serialize;

use super::functional::{FunctionalCentre, functional_joint_centre};
use super::markerset::{MarkerSet, MarkerSetError};
use crate::io::MarkerTrajectories;
use crate::math::{Iso3, Real, Vec3};
use crate::model::{LinkId, ModelError, ModelFile};

pub use fit::CalibrationSetup;
pub use frames::select_frames;
pub use problem::CalibrationProblem;
pub use scale::scale_model;
pub use static_check::{MarkerMovement, STATIC_MOVEMENT_LIMIT, StaticCheck, static_check};

/// The words a calibrated model's description ends with: a model that carries them is
/// subject-specific already, and `--calibrate auto` solves it as it is.
pub const CALIBRATED_MARK: &str = "Calibrated to a subject by anatomik.";

/// Whether a model file was calibrated by anatomik ([`CALIBRATED_MARK`]; older versions wrote
/// "Calibrated to a subject by `anatomik calibrate`.").
pub fn is_calibrated(file: &ModelFile) -> bool {
    file.figure
        .description
        .contains("Calibrated to a subject by")
}

/// Options of the motion calibration ([`calibrate_motion`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotionOptions {
    /// How many frames to fit (fewer when the trial has fewer distinct poses).
    pub frames: usize,
    /// A frame is used when it holds at least this share of the most markers any frame holds.
    pub min_marker_fraction: Real,
    /// The robust loss of the marker residuals (per marker, metres).
    pub loss: Loss,
}

impl Default for MotionOptions {
    fn default() -> Self {
        MotionOptions {
            frames: 40,
            min_marker_fraction: 0.8,
            loss: Loss::Cauchy { scale: 0.02 },
        }
    }
}

/// Options of [`calibrate`] and [`calibrate_motion`].
#[derive(Clone, Debug)]
pub struct CalibrationOptions {
    /// The least-squares solver configuration (its loss is set by the calibration: linear for
    /// a static trial, [`MotionOptions::loss`] for a motion).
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
    /// In a motion calibration, estimate corrections of the origins of the joints whose parent
    /// is a root link (the hips of the gait models): functional joint centres, where the motion
    /// determines them (the prior `γ` holds them elsewhere). A static calibration does not.
    pub joint_centres: bool,
    /// Weight `γ` of the prior pulling each joint-origin correction toward zero
    /// (dimensionless, as `β`).
    pub centre_prior: Real,
    /// Largest joint-origin correction along each parent axis (m, before scaling).
    pub centre_bound: Real,
    /// Count the priors once per calibration frame (weights × √K), so that they weigh against
    /// a frame's markers as they do in a static calibration, whatever `K`.
    pub priors_per_frame: bool,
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
    /// The motion calibration's frames and loss.
    pub motion: MotionOptions,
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
                max_evaluations: 2000,
                ..LmConfig::default()
            },
            scale_bounds: (0.7, 1.4),
            offset_bound: 0.15,
            scale_prior: 0.01,
            offset_prior: 0.1,
            joint_centres: true,
            centre_prior: 0.1,
            centre_bound: 0.03,
            priors_per_frame: true,
            initial_scale: 1.0,
            initial_scales: HashMap::new(),
            fixed_scales: Vec::new(),
            groups: Vec::new(),
            tie_feet: true,
            mass: None,
            height: None,
            motion: MotionOptions::default(),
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
        "only {present} mapped markers are present in the calibration frames; calibration needs at least {needed}"
    )]
    TooFewMarkers {
        /// Present.
        present: usize,
        /// Needed.
        needed: usize,
    },
    /// The initial poses of the calibration frames could not be found.
    #[error("the initial IK solve of the calibration frames failed: {0}")]
    InitialPose(String),
    /// The motion trial has no frame with enough markers to calibrate on.
    #[error(
        "no frame of {frames} has {needed} or more of the mapped markers, so there is nothing to calibrate on"
    )]
    NoFrames {
        /// Frames looked at.
        frames: usize,
        /// Markers a frame needs.
        needed: usize,
    },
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

/// Where a calibration came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CalibrationSource {
    /// A static trial's window, averaged into one frame.
    Static,
    /// Frames of the motion trial itself.
    Motion,
}

impl CalibrationSource {
    /// `"static"` or `"motion"`.
    pub fn name(self) -> &'static str {
        match self {
            CalibrationSource::Static => "static",
            CalibrationSource::Motion => "motion",
        }
    }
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
    /// Residual ‖p − y‖ (mm): RMS over the calibration frames where it is present.
    pub residual_mm: Real,
}

/// A joint-origin correction (a functional joint centre from the motion).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct JointCentreFit {
    /// The joint.
    pub joint: String,
    /// Its parent link.
    pub parent: String,
    /// How far its origin moved, in the parent frame (mm, scaled).
    pub shift_mm: [Real; 3],
    /// The length of that move (mm).
    pub moved_mm: Real,
    /// Whether a component ended on [`CalibrationOptions::centre_bound`].
    pub at_bound: bool,
}

/// The calibration report (serialised to JSON by the CLI).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct CalibrationReport {
    /// The generic model's name.
    pub model: String,
    /// A static trial, or the motion trial itself.
    pub source: CalibrationSource,
    /// The window the frames came from, `[start, end)` (file frame indices).
    pub frames: [usize; 2],
    /// Its time span (s).
    pub time: [Real; 2],
    /// The frames fitted (file indices): the static window's first frame (its average), or
    /// the motion frames picked.
    pub frame_indices: Vec<usize>,
    /// Markers used.
    pub markers_used: usize,
    /// RMS residual over every marker and frame (mm).
    pub rms_mm: Real,
    /// RMS residual over the fixed markers (mm): the part scaling could not explain.
    pub fixed_rms_mm: Real,
    /// Largest marker residual (mm; per marker, RMS over the frames).
    pub max_mm: Real,
    /// The marker with the largest residual.
    pub worst: String,
    /// Scale factors.
    pub scales: Vec<SegmentScale>,
    /// Marker fits.
    pub markers: Vec<MarkerFit>,
    /// Joint-origin corrections ([`CalibrationOptions::joint_centres`]).
    pub joint_centres: Vec<JointCentreFit>,
    /// The pose of the first calibration frame (coordinate name, value in SI).
    pub pose: Vec<(String, Real)>,
    /// Solver iterations.
    pub iterations: usize,
    /// Solver termination.
    pub termination: String,
    /// The robust loss of the marker residuals (`linear`, `cauchy:20` with the scale in mm).
    pub loss: String,
    /// Marker observations (marker × frame) that the robust loss treated as outliers: errors
    /// above three times its scale.
    pub outlier_observations: usize,
    /// Labels the marker set maps that the trial lacks.
    pub absent_labels: Vec<String>,
    /// Marker-pair measurements applied (scales held at these values).
    pub measurements: Vec<MeasuredScale>,
    /// Functional joint centres ([`calibrate_functional`]) and whether each was applied.
    pub functional: Vec<(FunctionalCentre, bool)>,
    /// Wall-clock time of the calibration (s).
    pub seconds: Real,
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
        let what = match r.source {
            CalibrationSource::Static => format!(
                "static frames {}..{} ({:.3}–{:.3} s)",
                r.frames[0], r.frames[1], r.time[0], r.time[1]
            ),
            CalibrationSource::Motion => format!(
                "{} frames of the motion trial between frames {}..{} ({:.3}–{:.3} s), loss {}",
                r.frame_indices.len(),
                r.frames[0],
                r.frames[1],
                r.time[0],
                r.time[1],
                r.loss
            ),
        };
        let mut h = format!(
            "# Calibrated by `anatomik calibrate` from model {:?}, {what}.\n\
             # Residuals: RMS {:.2} mm over {} markers ({}), largest {:.2} mm at {}.\n\
             # Scale factors:",
            r.model,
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
        h.push_str("  (* = no marker observes it)\n");
        for c in &r.joint_centres {
            h.push_str(&format!(
                "# Joint centre {} moved {:.1} mm ({:+.1} {:+.1} {:+.1} mm in {}){}.\n",
                c.joint,
                c.moved_mm,
                c.shift_mm[0],
                c.shift_mm[1],
                c.shift_mm[2],
                c.parent,
                if c.at_bound { ", at its bound" } else { "" }
            ));
        }
        h.push_str("# Marker residuals (mm):");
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
    let avg = average_frames(static_traj, frames.clone())?;
    fit::fit(
        model,
        &static_frames(static_traj, &avg, frames),
        set,
        world_from_lab,
        options,
    )
}

/// The static calibration's one frame: the window's average.
fn static_frames<'a>(
    traj: &MarkerTrajectories,
    avg: &'a MarkerTrajectories,
    frames: Range<usize>,
) -> fit::FitFrames<'a> {
    fit::FitFrames {
        traj: avg,
        index: vec![traj.first_sample + frames.start],
        window: [
            traj.first_sample + frames.start,
            traj.first_sample + frames.end,
        ],
        time: [traj.time[frames.start], traj.time[frames.end - 1]],
        source: CalibrationSource::Static,
        loss: Loss::Linear,
    }
}

/// The trajectories of frames `frames` of `traj` (in that order).
fn subset(traj: &MarkerTrajectories, frames: &[usize]) -> MarkerTrajectories {
    let n = traj.num_points();
    MarkerTrajectories {
        labels: traj.labels.clone(),
        kinds: traj.kinds.clone(),
        rate_hz: traj.rate_hz,
        time: frames.iter().map(|&f| traj.time[f]).collect(),
        positions: frames
            .iter()
            .flat_map(|&f| traj.positions[f * n..(f + 1) * n].iter().copied())
            .collect(),
        source_units: traj.source_units,
        up_axis: traj.up_axis,
        first_sample: traj.first_sample,
    }
}

/// Calibrates `model` to a subject from a motion trial: about
/// [`MotionOptions::frames`] frames of `range`, spread over the trial's poses
/// ([`select_frames`]), fitted jointly with the subject parameters under a robust loss.
///
/// ```no_run
/// use anatomik::ik::{calibrate_motion, CalibrationOptions, MarkerSet};
/// use anatomik::io::trc::{read_trc, TrcReadOptions};
/// use anatomik::model::{builtin_source, ModelFile};
/// let (walk, _) = read_trc("subject01_walk1.trc".as_ref(), &TrcReadOptions::default())?;
/// let file = ModelFile::parse(builtin_source("anatomical").unwrap(), "anatomical")?;
/// let cal = calibrate_motion(&file, &walk, &MarkerSet::gait2354(),
///     &walk.up_axis.world_from_lab(), 0..walk.num_samples(), &CalibrationOptions::default())?;
/// println!("{} frames, RMS {:.1} mm", cal.report.frame_indices.len(), cal.report.rms_mm);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
///
/// # Errors
/// As [`calibrate`]; [`CalibrationError::NoFrames`] when no frame holds enough markers.
pub fn calibrate_motion(
    model: &ModelFile,
    traj: &MarkerTrajectories,
    set: &MarkerSet,
    world_from_lab: &Iso3,
    range: Range<usize>,
    options: &CalibrationOptions,
) -> Result<Calibration, CalibrationError> {
    let picked = motion_frames(model, traj, set, range.clone(), options)?;
    calibrate_on_frames(model, traj, set, world_from_lab, &picked, range, options)
}

/// [`calibrate_motion`] on frames chosen by the caller (`compare` calibrates every model on
/// the same frames); `window` is the range they were picked from, for the report.
///
/// # Errors
/// As [`calibrate_motion`]; [`CalibrationError::FrameRange`] for a frame outside the trial.
pub fn calibrate_on_frames(
    model: &ModelFile,
    traj: &MarkerTrajectories,
    set: &MarkerSet,
    world_from_lab: &Iso3,
    frames: &[usize],
    window: Range<usize>,
    options: &CalibrationOptions,
) -> Result<Calibration, CalibrationError> {
    let n = traj.num_samples();
    if frames.is_empty()
        || frames.iter().any(|&f| f >= n)
        || window.start >= window.end
        || window.end > n
    {
        return Err(CalibrationError::FrameRange {
            start: window.start,
            end: window.end,
            frames: n,
        });
    }
    let sub = subset(traj, frames);
    fit::fit(
        model,
        &fit::FitFrames {
            traj: &sub,
            index: frames.iter().map(|&f| traj.first_sample + f).collect(),
            window: [
                traj.first_sample + window.start,
                traj.first_sample + window.end,
            ],
            time: [traj.time[window.start], traj.time[window.end - 1]],
            source: CalibrationSource::Motion,
            loss: options.motion.loss,
        },
        set,
        world_from_lab,
        options,
    )
}

/// The frames [`calibrate_motion`] fits for these arguments ([`select_frames`] with the
/// options' count and marker share, the marker set resolved against the model).
///
/// # Errors
/// [`CalibrationError::FrameRange`], [`CalibrationError::NoFrames`], or an invalid model or
/// marker set.
pub fn motion_frames(
    model: &ModelFile,
    traj: &MarkerTrajectories,
    set: &MarkerSet,
    range: Range<usize>,
    options: &CalibrationOptions,
) -> Result<Vec<usize>, CalibrationError> {
    if range.start >= range.end || range.end > traj.num_samples() {
        return Err(CalibrationError::FrameRange {
            start: range.start,
            end: range.end,
            frames: traj.num_samples(),
        });
    }
    let (generic, _) = model.build("<generic model>")?;
    let map = set.resolve(&generic, &traj.labels, "<marker set>")?;
    let picked = select_frames(
        traj,
        &map,
        range.clone(),
        options.motion.frames,
        options.motion.min_marker_fraction,
    );
    if picked.is_empty() {
        return Err(CalibrationError::NoFrames {
            frames: range.len(),
            needed: 4,
        });
    }
    Ok(picked)
}

/// The marker set's marker-pair measurements ([`MarkerSet::measurements`]) on frames `frames`
/// of `traj`: for each, the mean over its pairs and the frames of the measured distance over
/// the model's distance in its default pose (OpenSim's ModelScaler).
///
/// # Errors
/// [`CalibrationError::FrameRange`] for an empty or outside range; an invalid model or marker
/// set; a measurement naming a marker the model lacks.
pub fn measure(
    model: &ModelFile,
    traj: &MarkerTrajectories,
    frames: Range<usize>,
    set: &MarkerSet,
    world_from_lab: &Iso3,
) -> Result<Vec<MeasuredScale>, CalibrationError> {
    if frames.start >= frames.end || frames.end > traj.num_samples() {
        return Err(CalibrationError::FrameRange {
            start: frames.start,
            end: frames.end,
            frames: traj.num_samples(),
        });
    }
    let sub = subset(traj, &frames.collect::<Vec<_>>());
    let (generic, _) = model.build("<generic model>")?;
    let map = set.resolve(&generic, &sub.labels, "<marker set>")?;
    fit::measure_scales(&generic, set, &sub, &map, world_from_lab)
}

/// Sets up a static calibration's problem (see [`calibrate`]) without solving it; for tests
/// (Jacobian checks).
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
    let avg = average_frames(static_traj, frames.clone())?;
    fit::setup(
        model,
        &static_frames(static_traj, &avg, frames),
        set,
        world_from_lab,
        options,
    )
}

/// Sets up a motion calibration's problem on the given frames of `traj`, without solving it;
/// for tests (Jacobian checks).
///
/// # Errors
/// As [`calibrate_motion`].
pub fn motion_calibration_setup(
    model: &ModelFile,
    traj: &MarkerTrajectories,
    set: &MarkerSet,
    world_from_lab: &Iso3,
    frames: &[usize],
    options: &CalibrationOptions,
) -> Result<CalibrationSetup, CalibrationError> {
    if frames.is_empty() || frames.iter().any(|&f| f >= traj.num_samples()) {
        return Err(CalibrationError::FrameRange {
            start: frames.first().copied().unwrap_or(0),
            end: frames.last().map_or(0, |f| f + 1),
            frames: traj.num_samples(),
        });
    }
    let sub = subset(traj, frames);
    fit::setup(
        model,
        &fit::FitFrames {
            traj: &sub,
            index: frames.to_vec(),
            window: [frames[0], frames[frames.len() - 1] + 1],
            time: [traj.time[frames[0]], traj.time[frames[frames.len() - 1]]],
            source: CalibrationSource::Motion,
            loss: options.motion.loss,
        },
        set,
        world_from_lab,
        options,
    )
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
    let len = scale::length_unit(model);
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
