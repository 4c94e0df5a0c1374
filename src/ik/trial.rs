//! Solving a whole trial frame by frame: warm starts, robust cold starts, honest per-frame
//! reports.

use std::time::Instant;

use anatomik_solvers::{Bounds, LevenbergMarquardt, LmConfig, Problem, Termination, Workspace};
use nalgebra::{DMatrix, DVector};

use super::markerset::MarkerMap;
use super::observation::{Observation, ObservationKind};
use super::problem::{CoordinateTask, TrackingProblem};
use crate::io::MarkerTrajectories;
use crate::kinematics::{forward_kinematics, marker_dofs, secondary_values};
use crate::math::{Iso3, Real, Vec3};
use crate::model::{CoordId, Driver, Figure, Geometry, LinkId, MotionKind, Quantity};

/// Options of trial solving.
#[derive(Clone, Debug)]
pub struct IkOptions {
    /// The least-squares solver configuration.
    pub solver: LmConfig,
    /// Fewest markers a frame needs to be solved at all.
    pub min_markers: usize,
    /// After this many consecutive unsolved frames, the next frame starts cold.
    pub cold_start_after: usize,
    /// A warm-started frame whose RMS exceeds this (metres) is retried from a cold start and the
    /// better solution kept.
    pub retry_rms: Real,
    /// The same for the reprojection RMS of 2D observations (pixels).
    pub retry_rms_px: Real,
    /// The robust loss of 2D observations, on the reprojection error in pixels, applied per
    /// keypoint before weighting (on by default: soft-L1 at 15 px, anipose's choice).
    pub projection_loss: anatomik_solvers::Loss,
    /// Weight of the motion prior (per rad² and per m², 0 = off): every free coordinate is
    /// pulled towards its constant-velocity prediction from the two frames before. For
    /// single-camera fits, where depth is weakly observed (docs/keypoints.md § One camera).
    pub motion_prior: Real,
    /// Relative threshold on the Jacobian's Cholesky pivots below which the observed
    /// coordinates are not determined (the frame is unsolved).
    pub rank_tolerance: Real,
    /// Coordinate tasks (OpenSim IKCoordinateTask): coordinate, target, weight.
    pub coordinate_tasks: Vec<CoordinateTask>,
    /// A time budget: when this instant has passed, [`solve_trial`] stops before the next frame
    /// and returns [`IkError::TimedOut`]. It is checked between frames only; one frame is
    /// bounded by the solver's `max_evaluations`. `None` (the default): no limit.
    pub deadline: Option<Instant>,
}

impl Default for IkOptions {
    fn default() -> Self {
        IkOptions {
            solver: LmConfig {
                ftol: 1e-6,
                xtol: 1e-6,
                gtol: 1e-8,
                max_iterations: 100,
                ..LmConfig::default()
            },
            min_markers: 3,
            cold_start_after: 10,
            retry_rms: 0.05,
            retry_rms_px: 50.0,
            projection_loss: anatomik_solvers::Loss::Cauchy { scale: 10.0 },
            motion_prior: 0.0,
            rank_tolerance: 1e-10,
            coordinate_tasks: Vec::new(),
            deadline: None,
        }
    }
}

/// Why a frame has no solution.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FrameStatus {
    /// Solved.
    Solved,
    /// Fewer markers than [`IkOptions::min_markers`].
    TooFewMarkers,
    /// The present markers do not determine the observed coordinates (rank-deficient Jacobian).
    NotDetermined,
    /// The solver failed (evaluation failure or invalid input).
    SolverFailed,
}

/// The per-frame report.
#[derive(Clone, Debug, serde::Serialize)]
pub struct FrameReport {
    /// Index of the frame in the trial's file: its index in the trajectories plus
    /// [`MarkerTrajectories::first_sample`] (a reader given a time window holds only part of
    /// the file).
    pub frame: usize,
    /// Time (s).
    pub time: Real,
    /// Outcome.
    pub status: FrameStatus,
    /// Observations present (and used): markers, and keypoints per camera.
    pub markers: usize,
    /// RMS marker error over the 3D markers present (m); NaN when unsolved or none.
    pub rms: Real,
    /// Largest marker error (m); NaN when unsolved or none.
    pub max: Real,
    /// RMS reprojection error over the 2D observations present (px); NaN when unsolved or
    /// none.
    pub rms_px: Real,
    /// Largest reprojection error (px); NaN when unsolved or none.
    pub max_px: Real,
    /// The marker with the largest error (the keypoint, when no 3D marker is present).
    pub worst: Option<String>,
    /// Solver iterations (Jacobian evaluations), cold start included.
    pub iterations: usize,
    /// Solver termination.
    pub termination: Option<String>,
    /// Whether the frame started cold.
    pub cold_start: bool,
    /// The weighted objective (OpenSim's J) at the solution.
    pub objective: Real,
}

/// The solution of a trial.
#[derive(Clone, Debug)]
pub struct TrialSolution {
    /// Primary coordinate names (columns of `q`).
    pub coordinates: Vec<String>,
    /// Whether each coordinate is an angle or a length.
    pub quantities: Vec<Quantity>,
    /// Frames × coordinates (SI); NaN for unsolved frames. A coordinate that no present marker
    /// observes keeps its warm-start value (see `observed`).
    pub q: Vec<Vec<Real>>,
    /// Frames × coordinates: whether a present marker observes the coordinate (always true for
    /// locked ones). Writers put NaN, or flag the value, where this is false.
    pub observed: Vec<Vec<bool>>,
    /// Secondary quantity names (coupled motions and joint readouts).
    pub secondary_names: Vec<String>,
    /// Their quantities.
    pub secondary_quantities: Vec<Quantity>,
    /// Frames × secondary values (SI); NaN for unsolved frames.
    pub secondary: Vec<Vec<Real>>,
    /// The secondary values that are coupled coordinates
    /// ([`Figure::dependents`](crate::model::Figure::dependents)), as indices into
    /// `secondary_names`: the `.mot` writer adds them as OpenSim's IK does.
    pub coupled: Vec<usize>,
    /// Observation labels (columns of `errors`).
    pub labels: Vec<String>,
    /// Per observation: the camera (index in `cameras`) of a 2D observation, `None` for a 3D
    /// marker.
    pub camera_of: Vec<Option<usize>>,
    /// Camera names (empty for a marker trial).
    pub cameras: Vec<String>,
    /// Frames × observations: marker error (m) or reprojection error (px, where `camera_of`
    /// names a camera), NaN when missing or unsolved.
    pub errors: Vec<Vec<Real>>,
    /// Per-frame reports.
    pub frames: Vec<FrameReport>,
    /// Coordinates that no marker observes in any frame (held at their defaults, written NaN).
    pub never_observed: Vec<String>,
    /// The bounds the solver enforced on each coordinate (SI): its range where it clamps
    /// ([`Coordinate::bounds`](crate::model::Coordinate::bounds)), `(−∞, +∞)` where it does
    /// not or where it is locked.
    pub bounds: Vec<(Real, Real)>,
    /// Wall-clock solve time (s).
    pub seconds: Real,
    /// What the solve warns about (e.g. marker weights that span many orders of magnitude).
    pub warnings: Vec<String>,
}

/// Which bound a coordinate sits on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BoundSide {
    /// The lower bound.
    Lower,
    /// The upper bound.
    Upper,
}

/// A coordinate that sits on one of its solver bounds in a share of the solved frames
/// ([`TrialSolution::coordinates_on_bounds`]). Often the sign that the range excludes the
/// trial's poses: the fit is then worse than the data allow.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct BoundContact {
    /// The coordinate.
    pub coordinate: String,
    /// Which bound.
    pub bound: BoundSide,
    /// The bound, in `unit`.
    pub value: Real,
    /// `"deg"` for angles, `"mm"` for lengths.
    pub unit: &'static str,
    /// Solved frames in which the coordinate is observed and on the bound.
    pub frames: usize,
    /// Solved frames.
    pub solved: usize,
}

impl BoundContact {
    /// `frames / solved`.
    pub fn fraction(&self) -> Real {
        self.frames as Real / self.solved.max(1) as Real
    }
}

impl std::fmt::Display for BoundContact {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "coordinate {:?} sits on its {} bound ({:.2} {}) in {:.0} % of the solved frames ({} of {}): its range may exclude the trial's poses",
            self.coordinate,
            match self.bound {
                BoundSide::Lower => "lower",
                BoundSide::Upper => "upper",
            },
            self.value,
            self.unit,
            100.0 * self.fraction(),
            self.frames,
            self.solved
        )
    }
}

/// The share of solved frames above which a coordinate on a bound is reported (20 %).
pub const BOUND_CONTACT_FRACTION: Real = 0.2;

/// A value within this of a bound (radians or metres) is on it.
const ON_BOUND: Real = 1e-6;

impl TrialSolution {
    /// Frames solved.
    pub fn solved(&self) -> usize {
        self.frames
            .iter()
            .filter(|f| f.status == FrameStatus::Solved)
            .count()
    }

    /// Mean and max of the per-frame RMS over solved frames (m); NaN without 3D markers.
    pub fn rms_stats(&self) -> (Real, Real) {
        let v: Vec<Real> = self
            .frames
            .iter()
            .filter(|f| f.status == FrameStatus::Solved && f.rms.is_finite())
            .map(|f| f.rms)
            .collect();
        if v.is_empty() {
            return (Real::NAN, Real::NAN);
        }
        (
            v.iter().sum::<Real>() / v.len() as Real,
            v.iter().cloned().fold(0.0, Real::max),
        )
    }

    /// Mean solver iterations per solved frame.
    pub fn iterations_per_frame(&self) -> Option<Real> {
        let solved: Vec<&FrameReport> = self
            .frames
            .iter()
            .filter(|f| f.status == FrameStatus::Solved)
            .collect();
        (!solved.is_empty()).then(|| {
            solved.iter().map(|f| f.iterations).sum::<usize>() as Real / solved.len() as Real
        })
    }

    /// The coordinates that sit on one of their solver bounds in more than `min_fraction` of
    /// the solved frames (counting the frames where they are observed), in coordinate order;
    /// [`BOUND_CONTACT_FRACTION`] is the reporting threshold. A value within 1e-6 (rad or m)
    /// of a bound is on it.
    pub fn coordinates_on_bounds(&self, min_fraction: Real) -> Vec<BoundContact> {
        let solved: Vec<usize> = (0..self.frames.len())
            .filter(|&f| self.frames[f].status == FrameStatus::Solved)
            .collect();
        let mut out = Vec::new();
        if solved.is_empty() {
            return out;
        }
        for (c, &(lo, hi)) in self.bounds.iter().enumerate() {
            for (side, b) in [(BoundSide::Lower, lo), (BoundSide::Upper, hi)] {
                if !b.is_finite() {
                    continue;
                }
                let frames = solved
                    .iter()
                    .filter(|&&f| {
                        self.observed.get(f).and_then(|o| o.get(c)) == Some(&true)
                            && self
                                .q
                                .get(f)
                                .and_then(|q| q.get(c))
                                .is_some_and(|v| (v - b).abs() <= ON_BOUND)
                    })
                    .count();
                if frames as Real > min_fraction * solved.len() as Real {
                    let (value, unit) = match self.quantities.get(c) {
                        Some(Quantity::Length) => (b * 1e3, "mm"),
                        _ => (b.to_degrees(), "deg"),
                    };
                    out.push(BoundContact {
                        coordinate: self.coordinates.get(c).cloned().unwrap_or_default(),
                        bound: side,
                        value,
                        unit,
                        frames,
                        solved: solved.len(),
                    });
                }
            }
        }
        out
    }

    /// Per-observation RMS over solved frames where it is present (m, or px for 2D ones).
    pub fn marker_rms(&self) -> Vec<Real> {
        (0..self.labels.len())
            .map(|k| {
                let v: Vec<Real> = self
                    .errors
                    .iter()
                    .map(|e| e[k])
                    .filter(|e| e.is_finite())
                    .collect();
                if v.is_empty() {
                    Real::NAN
                } else {
                    (v.iter().map(|e| e * e).sum::<Real>() / v.len() as Real).sqrt()
                }
            })
            .collect()
    }
}

/// Why no frame of a trial was solved ([`IkError::NoFrameSolved`]).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
#[serde(tag = "reason", rename_all = "snake_case")]
pub enum NoSolution {
    /// Every mapped marker is missing in every frame.
    AllMarkersMissing {
        /// Markers the marker set maps to the model.
        mapped: usize,
    },
    /// Some markers are present, but never as many as a frame needs.
    TooFewMarkers {
        /// The most markers present in any frame.
        most_present: usize,
        /// [`IkOptions::min_markers`].
        needed: usize,
    },
    /// Every solved frame failed the rank check, and the marker weights span enough orders of
    /// magnitude to explain it: the light markers' Jacobian rows fall below the rank tolerance.
    WeightsUndetermined {
        /// The heaviest marker and its weight.
        heaviest: (String, Real),
        /// The lightest marker and its weight.
        lightest: (String, Real),
        /// Their ratio.
        ratio: Real,
    },
    /// Every frame failed the rank check: the present markers do not determine the model's
    /// coordinates (too few markers on some segment).
    NotDetermined,
    /// The solver failed on every frame (evaluation failures or invalid input).
    SolverFailed,
    /// A mix of the above, counted.
    Mixed {
        /// Frames with too few markers.
        too_few_markers: usize,
        /// Frames not determined.
        not_determined: usize,
        /// Frames where the solver failed.
        solver_failed: usize,
    },
}

impl std::fmt::Display for NoSolution {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            NoSolution::AllMarkersMissing { mapped } => write!(
                f,
                "every one of the {mapped} markers the marker set maps is missing in every frame"
            ),
            NoSolution::TooFewMarkers {
                most_present,
                needed,
            } => write!(
                f,
                "too few markers: at most {most_present} present in a frame, and a frame needs {needed}"
            ),
            NoSolution::WeightsUndetermined {
                heaviest,
                lightest,
                ratio,
            } => write!(
                f,
                "every frame is not determined, because of the marker weights: {} weighs {} and {} weighs {}, a ratio of {ratio:.1e}, so the light markers no longer count in the rank check; bring the weights within {WEIGHT_RATIO_WARN:.0e} of each other",
                heaviest.0,
                Weight(heaviest.1),
                lightest.0,
                Weight(lightest.1)
            ),
            NoSolution::NotDetermined => write!(
                f,
                "every frame is not determined: the present markers do not fix every observed coordinate (too few markers on some segment; check the marker set)"
            ),
            NoSolution::SolverFailed => write!(f, "the solver failed on every frame"),
            NoSolution::Mixed {
                too_few_markers,
                not_determined,
                solver_failed,
            } => write!(
                f,
                "{too_few_markers} frames with too few markers, {not_determined} not determined, {solver_failed} where the solver failed"
            ),
        }
    }
}

/// A weight in messages: as written for everyday magnitudes, `1e20` rather than 21 digits.
struct Weight(Real);

impl std::fmt::Display for Weight {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let a = self.0.abs();
        if a != 0.0 && !(1e-3..1e6).contains(&a) {
            write!(f, "{:e}", self.0)
        } else {
            write!(f, "{}", self.0)
        }
    }
}

/// Marker weight ratios (heaviest / lightest) above this get a warning: measured on
/// subject01_walk1 with the gait2354 setup, four markers weighted 1e4 (a ratio of 1e5 to the
/// lightest) double the RMS of the others and take 13× the iterations (docs/ik.md § Weights).
pub const WEIGHT_RATIO_WARN: Real = 1e4;

/// The largest marker weight ratio (heaviest / lightest) the solver's tolerances can bear
/// (docs/ik.md § Weights): the smaller of
///
/// - `1e2 / ftol`: a light marker 10× farther off than a heavy one then still moves the cost
///   by more than the relative tolerance `ftol`, so it steers convergence;
/// - `1e-2 / rank_tolerance`: a coordinate seen only by light markers with a tenth of the
///   heavy markers' lever arm keeps a Cholesky pivot above the rank tolerance.
///
/// With the default options (ftol 1e-6, rank tolerance 1e-10) both are 1e8.
pub fn max_weight_ratio(options: &IkOptions) -> Real {
    (1e2 / options.solver.ftol).min(1e-2 / options.rank_tolerance)
}

/// Why a trial could not be solved at all.
#[derive(Debug, thiserror::Error)]
pub enum IkError {
    /// No trial label maps to a model marker.
    #[error("no trial marker maps to a model marker (model {model:?}); check the marker set")]
    NoMarkers {
        /// The model.
        model: String,
    },
    /// Invalid solver options.
    #[error("invalid solver options: {0}")]
    Options(String),
    /// A marker weight that is not finite and positive.
    #[error("marker {label:?}: weight {weight} must be finite and > 0")]
    BadWeight {
        /// The trial label.
        label: String,
        /// The weight.
        weight: Real,
    },
    /// Marker weights spanning more orders of magnitude than the solver's tolerances bear.
    #[error(
        "marker weights span a ratio of {ratio:.1e} ({} weighs {}, {} weighs {}), above the {limit:.0e} that the solver's tolerances bear: the light markers would not count (docs/ik.md § Weights); bring the weights within {WEIGHT_RATIO_WARN:.0e} of each other",
        heaviest.0, Weight(heaviest.1), lightest.0, Weight(lightest.1)
    )]
    WeightRatio {
        /// The heaviest marker and its weight.
        heaviest: (String, Real),
        /// The lightest marker and its weight.
        lightest: (String, Real),
        /// Their ratio.
        ratio: Real,
        /// [`max_weight_ratio`] of the options.
        limit: Real,
    },
    /// No frame was solved: a failed trial, not an empty result.
    #[error("no frame solved of the {frames} attempted: {reason}")]
    NoFrameSolved {
        /// Frames attempted.
        frames: usize,
        /// Why.
        reason: NoSolution,
    },
    /// The frame range is empty or outside the trial.
    #[error("frame range {start}..{end} is empty or outside the trial's {frames} frames")]
    FrameRange {
        /// Start.
        start: usize,
        /// End (exclusive).
        end: usize,
        /// Frames in the trial.
        frames: usize,
    },
    /// [`IkOptions::deadline`] passed before the trial was done.
    #[error("the time budget ran out before frame {frame} ({done} of {frames} frames done)")]
    TimedOut {
        /// The frame that was not started.
        frame: usize,
        /// Frames done before it.
        done: usize,
        /// Frames asked for.
        frames: usize,
    },
}

/// Inverse kinematics of one trial, frame by frame.
///
/// `world_from_lab` brings the file's lab coordinates into the model's world (e.g.
/// [`lab_to_world`](super::lab_to_world)`(fig, traj.up_axis, None).world_from_lab()`, which
/// follows the model's [`LabFrame`](crate::model::LabFrame)). The solver bounds are the
/// coordinates' [`bounds`](crate::model::Coordinate::bounds): ranges bound only where they
/// clamp. `progress` is called after each frame.
///
/// # Errors
/// [`IkError`] when nothing maps, the options or the weights are invalid
/// ([`IkError::BadWeight`], [`IkError::WeightRatio`]), [`IkOptions::deadline`] passes, or no
/// frame is solved ([`IkError::NoFrameSolved`], with the reason); the failures of some frames
/// are reported in the solution instead.
pub fn solve_trial(
    fig: &Figure,
    traj: &MarkerTrajectories,
    map: &MarkerMap,
    world_from_lab: &Iso3,
    frames: std::ops::Range<usize>,
    options: &IkOptions,
    progress: &mut dyn FnMut(usize),
) -> Result<TrialSolution, IkError> {
    let source = MarkerSource {
        traj,
        map,
        world_from_lab,
    };
    solve_observations(
        fig,
        position_observations(map),
        &[],
        &source,
        frames,
        options,
        progress,
    )
}

/// What the frames of a trial hold for each observation channel of [`solve_observations`].
pub trait FrameSource {
    /// Frames.
    fn num_frames(&self) -> usize;
    /// Time of frame `f` (s).
    fn time(&self, f: usize) -> Real;
    /// The frame's number in its file (reports).
    fn file_frame(&self, f: usize) -> usize;
    /// Observation `i`'s target in frame `f` and its confidence: a world position (m) for a
    /// 3D observation, a pixel `(u, v, ·)` for a 2D one; `None` when missing.
    fn target(&self, f: usize, i: usize) -> Option<(Vec3, Real)>;
}

/// A marker trial as a [`FrameSource`] of 3D positions, one per mapped marker.
struct MarkerSource<'a> {
    traj: &'a MarkerTrajectories,
    map: &'a MarkerMap,
    world_from_lab: &'a Iso3,
}

impl FrameSource for MarkerSource<'_> {
    fn num_frames(&self) -> usize {
        self.traj.num_samples()
    }
    fn time(&self, f: usize) -> Real {
        self.traj.time[f]
    }
    fn file_frame(&self, f: usize) -> usize {
        self.traj.first_sample + f
    }
    fn target(&self, f: usize, i: usize) -> Option<(Vec3, Real)> {
        self.traj.get(f, self.map.pairs[i].point).map(|x| {
            (
                (self.world_from_lab * nalgebra::Point3::from(x)).coords,
                1.0,
            )
        })
    }
}

/// Inverse kinematics of any observations, frame by frame: [`solve_trial`]'s algorithm for
/// 3D markers, 2D keypoints in calibrated cameras (`cameras` names the cameras that the
/// [`Projection::view`](super::Projection) indices point into), or both mixed.
///
/// 2D observations get [`IkOptions::projection_loss`] (per keypoint, in pixels); with them,
/// the solver's own loss (`options.solver.loss`, per marker) is applied per 3D marker in
/// metres instead, since the residual blocks then differ in size. A cold start with 2D
/// observations first places the root: at the point triangulated from the rays of the
/// keypoints present, or, with one camera, at the depth where the model's landmarks span the
/// keypoints' angle (docs/keypoints.md § Cold start).
///
/// # Errors
/// As [`solve_trial`].
pub fn solve_observations(
    fig: &Figure,
    observations: Vec<Observation>,
    cameras: &[String],
    source: &dyn FrameSource,
    frames: std::ops::Range<usize>,
    options: &IkOptions,
    progress: &mut dyn FnMut(usize),
) -> Result<TrialSolution, IkError> {
    if observations.is_empty() {
        return Err(IkError::NoMarkers {
            model: fig.name().into(),
        });
    }
    if frames.start >= frames.end || frames.end > source.num_frames() {
        return Err(IkError::FrameRange {
            start: frames.start,
            end: frames.end,
            frames: source.num_frames(),
        });
    }
    let has_2d = observations
        .iter()
        .any(|o| matches!(o.kind, ObservationKind::Projection(_)));
    let mut solver_config = options.solver;
    let mut position_loss = anatomik_solvers::Loss::Linear;
    if has_2d {
        position_loss = solver_config.loss;
        solver_config.loss = anatomik_solvers::Loss::Linear;
        solver_config.loss_block_size = 1;
    }
    let lm = LevenbergMarquardt::new(solver_config).map_err(|e| IkError::Options(e.to_string()))?;
    let mut warnings = Vec::new();
    let weights = check_weights(fig, &observations, options, &mut warnings)?;
    let free = unlocked_coordinates(fig);
    let labels: Vec<String> = observations.iter().map(|o| o.label.clone()).collect();
    let camera_of: Vec<Option<usize>> = observations.iter().map(|o| o.kind.view()).collect();
    let is_2d: Vec<bool> = camera_of.iter().map(Option::is_some).collect();
    let n_obs = observations.len();
    let markers: Vec<crate::model::MarkerId> = observations.iter().map(|o| o.marker).collect();
    let mut solver = TrialSolver::new(fig, observations, &free, options, lm);
    solver
        .problem
        .set_losses(position_loss, options.projection_loss);
    if let Some(root) = solver.root.as_mut() {
        root.problem
            .set_losses(position_loss, options.projection_loss);
    }

    // Which coordinates does each observation observe?
    let depends: Vec<Vec<bool>> = markers
        .iter()
        .map(|&mk| observed_coordinates(fig, fig.markers()[mk.index()].link))
        .collect();
    // A coordinate task determines its coordinate too.
    let mut tasked = vec![false; fig.nq()];
    for t in &options.coordinate_tasks {
        tasked[t.coordinate.index()] = true;
    }
    let never_observed: Vec<String> = (0..fig.nq())
        .filter(|&c| !fig.coordinates()[c].locked && !tasked[c] && !depends.iter().any(|d| d[c]))
        .map(|c| fig.coordinates()[c].name.clone())
        .collect();

    let start = Instant::now();
    let mut sol = TrialSolution {
        coordinates: fig.coordinates().iter().map(|c| c.name.clone()).collect(),
        quantities: fig.coordinates().iter().map(|c| c.quantity).collect(),
        q: Vec::with_capacity(frames.len()),
        observed: Vec::with_capacity(frames.len()),
        secondary_names: Vec::new(),
        secondary_quantities: Vec::new(),
        secondary: Vec::with_capacity(frames.len()),
        coupled: Vec::new(),
        labels,
        camera_of,
        cameras: cameras.to_vec(),
        errors: Vec::with_capacity(frames.len()),
        frames: Vec::with_capacity(frames.len()),
        never_observed,
        bounds: fig
            .coordinates()
            .iter()
            .map(|c| {
                if c.locked {
                    (Real::NEG_INFINITY, Real::INFINITY)
                } else {
                    c.bounds()
                }
            })
            .collect(),
        seconds: 0.0,
        warnings,
    };
    {
        let mut data = fig.data();
        forward_kinematics(fig, &mut data, fig.default_q().as_slice());
        for s in secondary_values(fig, &data) {
            if fig.dependent(&s.name).is_some() {
                sol.coupled.push(sol.secondary_names.len());
            }
            sol.secondary_names.push(s.name);
            sol.secondary_quantities.push(s.quantity);
        }
    }
    let n_sec = sol.secondary_names.len();
    let mut unsolved_run = usize::MAX; // start cold
    let mut errors = Vec::new();
    let mut secondary = Vec::new();
    for f in frames.clone() {
        if options.deadline.is_some_and(|d| Instant::now() >= d) {
            return Err(IkError::TimedOut {
                frame: f,
                done: f - frames.start,
                frames: frames.len(),
            });
        }
        let time = source.time(f);
        for i in 0..n_obs {
            let t = source.target(f, i);
            solver
                .problem
                .set_target_weighted(i, t.map(|t| t.0), t.map_or(0.0, |t| t.1));
        }
        let present = (0..n_obs).filter(|&i| solver.problem.is_present(i)).count();
        let mut report = FrameReport {
            frame: source.file_frame(f),
            time,
            status: FrameStatus::Solved,
            markers: present,
            rms: Real::NAN,
            max: Real::NAN,
            rms_px: Real::NAN,
            max_px: Real::NAN,
            worst: None,
            iterations: 0,
            termination: None,
            cold_start: false,
            objective: Real::NAN,
        };
        let nan_row = vec![Real::NAN; fig.nq()];
        if present < options.min_markers {
            report.status = FrameStatus::TooFewMarkers;
        } else {
            let cold = unsolved_run >= options.cold_start_after;
            let outcome = solver.solve_frame(cold);
            report.cold_start = outcome.cold;
            report.iterations = outcome.iterations;
            report.termination = outcome.termination.map(|t| format!("{t:?}"));
            match outcome.termination {
                Some(Termination::EvaluationFailed | Termination::InvalidInput) | None => {
                    report.status = FrameStatus::SolverFailed
                }
                _ => {}
            }
            if report.status == FrameStatus::Solved {
                let fin = solver.finish(&depends, &mut errors, &mut secondary);
                if !fin.determined {
                    report.status = FrameStatus::NotDetermined;
                } else {
                    // [3D, 2D]: sum of squares, count, worst, max.
                    let mut acc = [(0.0, 0usize, None, 0.0); 2];
                    for (k, e) in errors.iter().enumerate() {
                        if e.is_finite() {
                            let a = &mut acc[usize::from(is_2d[k])];
                            a.0 += e * e;
                            a.1 += 1;
                            if *e > a.3 {
                                a.3 = *e;
                                a.2 = Some(k);
                            }
                        }
                    }
                    let stat = |a: (Real, usize, Option<usize>, Real)| {
                        if a.1 == 0 {
                            (Real::NAN, Real::NAN)
                        } else {
                            ((a.0 / a.1 as Real).sqrt(), a.3)
                        }
                    };
                    (report.rms, report.max) = stat(acc[0]);
                    (report.rms_px, report.max_px) = stat(acc[1]);
                    report.worst = acc[0].2.or(acc[1].2).map(|k| sol.labels[k].clone());
                    report.objective = fin.objective;
                    let q = solver.problem.configuration(&solver.x);
                    // Coordinates that no present marker observes this frame are not determined.
                    let observed: Vec<bool> = (0..fig.nq())
                        .map(|c| {
                            fig.coordinates()[c].locked
                                || tasked[c]
                                || depends
                                    .iter()
                                    .enumerate()
                                    .any(|(i, d)| d[c] && solver.problem.is_present(i))
                        })
                        .collect();
                    sol.observed.push(observed);
                    sol.q.push(q);
                    sol.secondary.push(secondary.clone());
                    sol.errors.push(errors.clone());
                }
            }
        }
        if report.status == FrameStatus::Solved {
            unsolved_run = 0;
        } else {
            unsolved_run = unsolved_run.saturating_add(1);
            sol.q.push(nan_row);
            sol.observed.push(vec![false; fig.nq()]);
            sol.secondary.push(vec![Real::NAN; n_sec]);
            sol.errors.push(vec![Real::NAN; n_obs]);
            // Keep the last good solution as the next warm start, without extrapolation.
            solver.x.copy_from(&solver.last_good);
            solver.has_prev = false;
        }
        sol.frames.push(report);
        progress(f);
    }
    sol.seconds = start.elapsed().as_secs_f64();
    if sol.solved() == 0 {
        return Err(IkError::NoFrameSolved {
            frames: sol.frames.len(),
            reason: no_solution(&sol.frames, n_obs, options, &weights),
        });
    }
    Ok(sol)
}

/// The heaviest and lightest mapped markers, with their weights.
struct WeightSpan {
    heaviest: (String, Real),
    lightest: (String, Real),
}

impl WeightSpan {
    fn ratio(&self) -> Real {
        self.heaviest.1 / self.lightest.1
    }
}

/// Every weight finite and positive, every coordinate-task weight finite and ≥ 0; the ratio
/// of the heaviest to the lightest marker within [`max_weight_ratio`] (an error) and
/// [`WEIGHT_RATIO_WARN`] (a warning).
fn check_weights(
    fig: &Figure,
    observations: &[Observation],
    options: &IkOptions,
    warnings: &mut Vec<String>,
) -> Result<Option<WeightSpan>, IkError> {
    for p in observations {
        if !(p.weight.is_finite() && p.weight > 0.0) {
            return Err(IkError::BadWeight {
                label: p.label.clone(),
                weight: p.weight,
            });
        }
    }
    for t in &options.coordinate_tasks {
        if !(t.weight.is_finite() && t.weight >= 0.0) {
            let name = fig
                .coordinates()
                .get(t.coordinate.index())
                .map_or("?", |c| c.name.as_str());
            return Err(IkError::Options(format!(
                "coordinate task {name:?}: weight {} must be finite and ≥ 0",
                t.weight
            )));
        }
    }
    let heaviest = observations
        .iter()
        .max_by(|a, b| a.weight.total_cmp(&b.weight));
    let lightest = observations
        .iter()
        .min_by(|a, b| a.weight.total_cmp(&b.weight));
    let (Some(h), Some(l)) = (heaviest, lightest) else {
        return Ok(None);
    };
    let span = WeightSpan {
        heaviest: (h.label.clone(), h.weight),
        lightest: (l.label.clone(), l.weight),
    };
    let ratio = span.ratio();
    let limit = max_weight_ratio(options);
    if ratio > limit {
        return Err(IkError::WeightRatio {
            heaviest: span.heaviest,
            lightest: span.lightest,
            ratio,
            limit,
        });
    }
    if ratio > WEIGHT_RATIO_WARN {
        warnings.push(format!(
            "marker weights span a ratio of {ratio:.1e} ({} weighs {}, {} weighs {}): the fit follows the heaviest markers and hardly the lightest, and convergence slows (docs/ik.md § Weights)",
            span.heaviest.0,
            Weight(span.heaviest.1),
            span.lightest.0,
            Weight(span.lightest.1)
        ));
    }
    Ok(Some(span))
}

/// Why no frame was solved, from the frame reports.
fn no_solution(
    frames: &[FrameReport],
    mapped: usize,
    options: &IkOptions,
    weights: &Option<WeightSpan>,
) -> NoSolution {
    let count = |s: FrameStatus| frames.iter().filter(|f| f.status == s).count();
    let (few, undetermined, failed) = (
        count(FrameStatus::TooFewMarkers),
        count(FrameStatus::NotDetermined),
        count(FrameStatus::SolverFailed),
    );
    let n = frames.len();
    if few == n {
        let most_present = frames.iter().map(|f| f.markers).max().unwrap_or(0);
        if most_present == 0 {
            NoSolution::AllMarkersMissing { mapped }
        } else {
            NoSolution::TooFewMarkers {
                most_present,
                needed: options.min_markers,
            }
        }
    } else if undetermined == n {
        match weights {
            Some(w) if w.ratio() > WEIGHT_RATIO_WARN => NoSolution::WeightsUndetermined {
                heaviest: w.heaviest.clone(),
                lightest: w.lightest.clone(),
                ratio: w.ratio(),
            },
            _ => NoSolution::NotDetermined,
        }
    } else if failed == n {
        NoSolution::SolverFailed
    } else {
        NoSolution::Mixed {
            too_few_markers: few,
            not_determined: undetermined,
            solver_failed: failed,
        }
    }
}

struct FrameOutcome {
    termination: Option<Termination>,
    iterations: usize,
    cold: bool,
}

/// The per-trial solver state: one problem, workspace and warm start reused across frames.
struct TrialSolver<'f> {
    fig: &'f Figure,
    problem: TrackingProblem<'f>,
    lm: LevenbergMarquardt,
    ws: Workspace,
    bounds: Bounds,
    x: DVector<Real>,
    last_good: DVector<Real>,
    /// The solution of the frame before `last_good`, when both were solved consecutively: the
    /// warm start extrapolates at constant velocity.
    prev: DVector<Real>,
    has_prev: bool,
    retry_rms: Real,
    retry_rms_px: Real,
    rank_tolerance: Real,
    /// Root-segment observations and the coordinates that place it, for cold starts.
    root: Option<SubFit<'f>>,
    r: DVector<Real>,
    jac: DMatrix<Real>,
    /// The last rank check, keyed by the mask of present observations.
    rank_cache: Option<(Vec<bool>, bool)>,
}

/// A sub-problem of the trial's problem: some observations over some coordinates (the root fit
/// of a cold start).
struct SubFit<'f> {
    problem: TrackingProblem<'f>,
    /// Observation index in the full problem for each sub-problem observation.
    obs: Vec<usize>,
    ws: Workspace,
    bounds: Bounds,
    /// Parameter index (in the full problem) of each sub-problem parameter.
    params: Vec<usize>,
    /// Sub-problem parameters that are angles (multi-start candidates of the root fit).
    angles: Vec<usize>,
    /// Sub-problem parameters of unbounded coordinates in which the figure is 2π-periodic:
    /// a root fit's result is wrapped to within π of its start (the default pose), so that a
    /// multi-start never leaves them a turn away (pelvis_list = 360°).
    wrapped: Vec<usize>,
}

/// Whether `c` and `c + 2π` give the same pose: every motion `c` drives is a pure rotation
/// (pitch 0) driven directly.
fn periodic(fig: &Figure, c: CoordId) -> bool {
    let mut any = false;
    for m in fig.motions() {
        match &m.kind {
            MotionKind::Scalar { geometry, driver } if driver.coordinates().contains(&c) => {
                let pure = matches!(geometry, Geometry::Rotation(s) if s.pitch == 0.0)
                    && matches!(driver, Driver::Coordinate(_));
                if !pure {
                    return false;
                }
                any = true;
            }
            MotionKind::Spherical { coordinates } if coordinates.contains(&c) => return false,
            _ => {}
        }
    }
    any
}

impl<'f> SubFit<'f> {
    fn new(
        fig: &'f Figure,
        observations: &[Observation],
        obs: Vec<usize>,
        coords: &[CoordId],
        free: &[CoordId],
        bounds: &Bounds,
    ) -> Self {
        let p = TrackingProblem::new(
            fig,
            obs.iter().map(|&i| observations[i].clone()).collect(),
            coords,
            Vec::new(),
        );
        let params: Vec<usize> = coords
            .iter()
            .map(|c| {
                free.iter()
                    .position(|f| f == c)
                    .expect("sub-problem coordinates are free")
            })
            .collect();
        let b = Bounds::new(
            DVector::from_iterator(params.len(), params.iter().map(|&i| bounds.lower()[i])),
            DVector::from_iterator(params.len(), params.iter().map(|&i| bounds.upper()[i])),
        )
        .expect("subset of valid bounds");
        let angles: Vec<usize> = coords
            .iter()
            .enumerate()
            .filter(|(_, c)| fig.coordinates()[c.index()].quantity == Quantity::Angle)
            .map(|(k, _)| k)
            .collect();
        let wrapped = angles
            .iter()
            .copied()
            .filter(|&k| {
                b.lower()[k] == Real::NEG_INFINITY
                    && b.upper()[k] == Real::INFINITY
                    && periodic(fig, coords[k])
            })
            .collect();
        let ws = Workspace::new(p.num_params(), p.num_residuals());
        SubFit {
            problem: p,
            obs,
            ws,
            bounds: b,
            params,
            angles,
            wrapped,
        }
    }

    /// Copies the full problem's targets and configuration into the sub-problem; returns the
    /// number of its observations present.
    fn load(&mut self, full: &TrackingProblem<'_>, q: &[Real]) -> usize {
        let mut n = 0;
        for (k, &i) in self.obs.iter().enumerate() {
            let present = full.is_present(i);
            n += usize::from(present);
            self.problem.set_target_weighted(
                k,
                present.then(|| full.target(i)),
                full.confidence(i),
            );
        }
        self.problem.set_configuration(q);
        n
    }
}

impl<'f> TrialSolver<'f> {
    fn new(
        fig: &'f Figure,
        observations: Vec<Observation>,
        free: &[CoordId],
        options: &IkOptions,
        lm: LevenbergMarquardt,
    ) -> Self {
        let problem = TrackingProblem::with_prior(
            fig,
            observations.clone(),
            free,
            options.coordinate_tasks.clone(),
            options.motion_prior,
        );
        let (lo, hi) = fig.bounds();
        let sel = |v: &DVector<Real>| {
            DVector::from_iterator(free.len(), free.iter().map(|c| v[c.index()]))
        };
        let bounds = Bounds::new(sel(&lo), sel(&hi)).expect("model bounds are valid bounds");
        let x = problem.parameters().map(|v| v.clamp(-1e300, 1e300));
        let ws = Workspace::new(problem.num_params(), problem.num_residuals());

        // Cold-start helper: the root segment and the coordinates that place it. The root
        // segment is the first link, from the figure root down a chain of marker-less
        // single-child links (OpenSim/biorbd "ghost" offset segments), that carries at least
        // three observed markers; every coordinate of the joints along that chain places it.
        let has_obs = |l: LinkId| {
            observations
                .iter()
                .filter(|o| fig.markers()[o.marker.index()].link == l)
                .count()
        };
        let mut chain = vec![LinkId(0)];
        loop {
            let cur = *chain.last().expect("non-empty");
            if has_obs(cur) >= 3 {
                break;
            }
            let children: Vec<LinkId> = (0..fig.links().len())
                .filter(|&i| fig.links()[i].parent == Some(cur))
                .map(|i| LinkId(i as u32))
                .collect();
            if children.len() != 1 || has_obs(cur) > 0 {
                break;
            }
            chain.push(children[0]);
        }
        let root_link = *chain.last().expect("non-empty");
        let root_coords: Vec<CoordId> = free
            .iter()
            .copied()
            .filter(|c| chain.contains(&fig.coordinates()[c.index()].joint))
            .collect();
        let mut obs: Vec<usize> = observations
            .iter()
            .enumerate()
            .filter(|(_, o)| fig.markers()[o.marker.index()].link == root_link)
            .map(|(i, _)| i)
            .collect();
        if obs.len() < 3 {
            // Too few root markers to place the root alone (Plug-in Gait without the PSIS
            // markers): place it by fitting the whole figure, in its default pose, rigidly to
            // all the markers (issue #11: a cold start from the default root position otherwise
            // lands with the pelvis turned, 130 mm RMS, on c3dorg_s03_gait-pig-nz).
            obs = (0..observations.len()).collect();
        }
        let root = (!root_coords.is_empty() && obs.len() >= 3)
            .then(|| SubFit::new(fig, &observations, obs, &root_coords, free, &bounds));
        let m = problem.num_residuals();
        let n = problem.num_params();
        TrialSolver {
            fig,
            last_good: x.clone(),
            prev: x.clone(),
            has_prev: false,
            x,
            problem,
            lm,
            ws,
            bounds,
            retry_rms: options.retry_rms,
            retry_rms_px: options.retry_rms_px,
            rank_tolerance: options.rank_tolerance,
            root,
            r: DVector::zeros(m),
            jac: DMatrix::zeros(m, n),
            rank_cache: None,
        }
    }

    fn solve_frame(&mut self, cold: bool) -> FrameOutcome {
        let mut iterations = 0;
        if !cold {
            // Constant-velocity prediction from the last two solutions (small steps only, so
            // that a wrapped rotation vector or a jump never extrapolates).
            if self.has_prev {
                let mut ok = true;
                for k in 0..self.x.len() {
                    ok &= (self.last_good[k] - self.prev[k]).abs() < 0.2;
                }
                if ok {
                    for k in 0..self.x.len() {
                        let v = 2.0 * self.last_good[k] - self.prev[k];
                        self.x[k] = v.clamp(self.bounds.lower()[k], self.bounds.upper()[k]);
                    }
                }
            }
            // The motion prior pulls towards the warm start (the prediction).
            let prediction: Vec<Real> = self.x.iter().copied().collect();
            self.problem.set_prior(Some(&prediction));
            let rep = self.minimize_full();
            iterations += rep.iterations;
            let (rms, rms_px) = self.workspace_rms();
            if rep.termination.is_success()
                && (rms.is_nan() || rms <= self.retry_rms)
                && (rms_px.is_nan() || rms_px <= self.retry_rms_px)
            {
                self.accept();
                self.has_prev = true;
                return FrameOutcome {
                    termination: Some(rep.termination),
                    iterations,
                    cold: false,
                };
            }
            // Retry cold and keep the better.
            let warm = self.x.clone();
            let warm_cost = self.workspace_cost();
            let cold_out = self.cold_solve();
            iterations += cold_out.1;
            if self.workspace_cost() > warm_cost || cold_out.0.is_none() {
                self.x.copy_from(&warm);
                self.accept();
                self.has_prev = true;
                return FrameOutcome {
                    termination: Some(rep.termination),
                    iterations,
                    cold: false,
                };
            }
            self.accept();
            self.has_prev = false;
            return FrameOutcome {
                termination: cold_out.0,
                iterations,
                cold: true,
            };
        }
        self.problem.set_prior(None);
        let (t, it) = self.cold_solve();
        if t.is_some() {
            self.accept();
            self.has_prev = false;
        }
        FrameOutcome {
            termination: t,
            iterations: it,
            cold: true,
        }
    }

    /// Cold start: the root pose from the root segment's markers (multi-start over the root's
    /// angles), then the whole figure from the default pose of the other joints.
    fn cold_solve(&mut self) -> (Option<Termination>, usize) {
        let mut iterations = 0;
        let mut q0: Vec<Real> = self.fig.default_q().iter().copied().collect();
        self.problem.set_configuration(&q0);
        if seed_from_projections(&mut self.problem, &mut q0) {
            self.problem.set_configuration(&q0);
        }
        let mut x = self.problem.parameters();
        if let Some(root) = self.root.as_mut()
            && root.load(&self.problem, &q0) >= 3
        {
            let base = root.problem.parameters();
            let mut best: Option<(Real, DVector<Real>)> = None;
            let mut starts = vec![base.clone()];
            for &a in &root.angles {
                for d in [
                    std::f64::consts::FRAC_PI_2,
                    -std::f64::consts::FRAC_PI_2,
                    std::f64::consts::PI,
                ] {
                    let mut s = base.clone();
                    s[a] += d;
                    starts.push(s);
                }
            }
            let mut r = DVector::zeros(root.problem.num_residuals());
            let mut fits: Vec<(Real, DVector<Real>)> = Vec::with_capacity(starts.len());
            for mut s in starts {
                root.bounds.project(&mut s);
                let rep =
                    self.lm
                        .minimize(&mut root.problem, &mut s, Some(&root.bounds), &mut root.ws);
                iterations += rep.iterations;
                for &k in &root.wrapped {
                    let turn = std::f64::consts::TAU;
                    s[k] = base[k] + (s[k] - base[k] + 0.5 * turn).rem_euclid(turn) - 0.5 * turn;
                }
                if root.problem.evaluate(&s, &mut r, None).is_ok() {
                    fits.push((r.norm_squared(), s));
                }
            }
            // Among the fits within 0.1 % of the best cost (the same pose, e.g. the two Euler
            // triples (a, b, c) and (a + π, π − b, c + π) of an unbounded root), the one
            // nearest the default pose.
            let least = fits.iter().map(|f| f.0).fold(Real::INFINITY, Real::min);
            for (c, s) in fits {
                if c > least * (1.0 + 1e-3) + 1e-14 {
                    continue;
                }
                let d = (&s - &base).norm_squared();
                if best.as_ref().is_none_or(|(b, _)| d < *b) {
                    best = Some((d, s));
                }
            }
            if let Some((_, s)) = best {
                for (k, &pi) in root.params.iter().enumerate() {
                    x[pi] = s[k];
                }
            }
        }
        for (k, v) in x.iter_mut().enumerate() {
            *v = v.clamp(self.bounds.lower()[k], self.bounds.upper()[k]);
        }
        self.x = x;
        let rep = self.minimize_full();
        iterations += rep.iterations;
        let ok = !matches!(
            rep.termination,
            Termination::EvaluationFailed | Termination::InvalidInput
        );
        (ok.then_some(rep.termination), iterations)
    }

    /// LM over the whole figure from the current parameters.
    fn minimize_full(&mut self) -> anatomik_solvers::Report {
        self.lm.minimize(
            &mut self.problem,
            &mut self.x,
            Some(&self.bounds),
            &mut self.ws,
        )
    }

    /// Records the current solution as the last good one.
    fn accept(&mut self) {
        self.prev.copy_from(&self.last_good);
        self.last_good.copy_from(&self.x);
    }

    /// RMS marker error (m) and reprojection error (px) at the last iterate, from the
    /// solver's residuals (`r_i = √(w_i/W) g e_i`, so robust losses count as `ρ`); NaN for a
    /// kind without observations present.
    fn workspace_rms(&self) -> (Real, Real) {
        let r = self.ws.residuals();
        let (_, w) = self.problem.present_weight();
        let mut acc = [(0.0, 0usize); 2];
        for (i, o) in self.problem.observations().iter().enumerate() {
            let wi = o.weight * self.problem.confidence(i);
            if self.problem.is_present(i) && wi > 0.0 {
                let row = self.problem.row_start(i);
                let e2: Real = (row..row + o.kind.rows()).map(|k| r[k] * r[k]).sum();
                let (slot, unit) = match &o.kind {
                    ObservationKind::Position => (0, 1.0),
                    ObservationKind::Projection(p) => (1, p.metres_per_pixel),
                };
                acc[slot].0 += e2 * w / wi / (unit * unit);
                acc[slot].1 += 1;
            }
        }
        let rms = |a: (Real, usize)| {
            if a.1 == 0 {
                Real::NAN
            } else {
                (a.0 / a.1 as Real).sqrt()
            }
        };
        (rms(acc[0]), rms(acc[1]))
    }

    /// `½‖r‖²` at the last iterate.
    fn workspace_cost(&self) -> Real {
        0.5 * self.ws.residuals().norm_squared()
    }

    /// One evaluation at the solution: marker errors, secondary values, the objective, and
    /// whether the present markers determine the observed coordinates (checked when the set
    /// of present markers changes).
    fn finish(
        &mut self,
        depends: &[Vec<bool>],
        errors: &mut Vec<Real>,
        secondary: &mut Vec<Real>,
    ) -> Finish {
        let x = self.x.clone();
        let mask: Vec<bool> = (0..self.problem.observations().len())
            .map(|i| self.problem.is_present(i))
            .collect();
        // The Jacobian only for a rank check, when the present markers changed.
        let cached = match &self.rank_cache {
            Some((m, d)) if *m == mask => Some(*d),
            _ => None,
        };
        let jac = if cached.is_none() {
            anatomik_solvers::zero_jacobian(&self.problem, &mut self.jac);
            Some(&mut self.jac)
        } else {
            None
        };
        if self.problem.evaluate(&x, &mut self.r, jac).is_err() {
            return Finish {
                determined: false,
                objective: Real::NAN,
            };
        }
        let objective = 0.5 * self.r.norm_squared();
        self.problem.errors_from_state(errors);
        crate::kinematics::secondary_values_into(self.fig, self.problem.data(), secondary);
        let determined = match cached {
            Some(d) => d,
            None => {
                let d = self.rank_ok(depends);
                self.rank_cache = Some((mask, d));
                d
            }
        };
        Finish {
            determined,
            objective,
        }
    }

    /// The Cholesky factorisation of JᵀJ over the observed columns has no relatively tiny pivot.
    fn rank_ok(&self, depends: &[Vec<bool>]) -> bool {
        let free = self.problem.free();
        let cols: Vec<usize> = (0..free.len())
            .filter(|&p| {
                depends
                    .iter()
                    .enumerate()
                    .any(|(i, d)| d[free[p]] && self.problem.is_present(i))
            })
            .collect();
        if cols.is_empty() {
            return false;
        }
        let jtj = gram(&self.jac, &cols);
        let scale = jtj.diagonal().max();
        if scale <= 0.0 {
            return false;
        }
        let n = jtj.nrows();
        let mut l = jtj;
        for k in 0..n {
            let mut d = l[(k, k)];
            for p in 0..k {
                d -= l[(k, p)] * l[(k, p)];
            }
            if d <= self.rank_tolerance * scale {
                return false;
            }
            let d = d.sqrt();
            l[(k, k)] = d;
            for i in k + 1..n {
                let mut s = l[(i, k)];
                for p in 0..k {
                    s -= l[(i, p)] * l[(k, p)];
                }
                l[(i, k)] = s / d;
            }
        }
        true
    }
}

struct Finish {
    determined: bool,
    objective: Real,
}

/// For each coordinate, whether a marker on `link` observes it: the coordinate drives a motion
/// of a joint on the link's chain other than through an elevation driver. A shoulder girdle
/// driven by the humeral elevation moves an acromion marker with the humerus's orientation,
/// but only with its elevation (one number of three): the humerus is observed by markers on
/// the arm, not by the acromion alone (issue 12: gait2354's acromion markers without arm
/// markers left every frame undetermined).
fn observed_coordinates(fig: &Figure, link: LinkId) -> Vec<bool> {
    let mut out = vec![false; fig.nq()];
    let mut l = Some(link);
    while let Some(k) = l {
        for m in fig.joint_motions(k) {
            match &m.kind {
                MotionKind::Scalar {
                    driver: Driver::Elevation { .. },
                    ..
                } => {}
                MotionKind::Scalar { driver, .. } => {
                    for c in driver.coordinates() {
                        out[c.index()] = true;
                    }
                }
                MotionKind::Spherical { coordinates } => {
                    for c in coordinates {
                        out[c.index()] = true;
                    }
                }
            }
        }
        l = fig.links()[k.index()].parent;
    }
    out
}

/// `JᵀJ` over the columns `cols` of `j`, each dot product over the rows where both columns
/// can be non-zero (an IK Jacobian is mostly zeros; the same trimming as the solver's normal
/// matrix).
fn gram(j: &DMatrix<Real>, cols: &[usize]) -> DMatrix<Real> {
    let m = j.nrows();
    let data = j.as_slice();
    let ranges: Vec<(usize, usize)> = cols
        .iter()
        .map(|&c| {
            let col = &data[c * m..(c + 1) * m];
            let lo = col.iter().position(|&v| v != 0.0).unwrap_or(m);
            let hi = m - col.iter().rev().position(|&v| v != 0.0).unwrap_or(m - lo);
            (lo, hi.max(lo))
        })
        .collect();
    let n = cols.len();
    let mut g = DMatrix::zeros(n, n);
    for a in 0..n {
        for b in a..n {
            let (lo, hi) = (ranges[a].0.max(ranges[b].0), ranges[a].1.min(ranges[b].1));
            let v: Real = (lo..hi.max(lo))
                .map(|r| data[cols[a] * m + r] * data[cols[b] * m + r])
                .sum();
            g[(a, b)] = v;
            g[(b, a)] = v;
        }
    }
    g
}

/// The objective and the marker RMS of given configurations (e.g. another tool's solution),
/// evaluated exactly as [`solve_trial`] evaluates its own: one `(objective, rms)` per frame.
pub fn evaluate_configurations(
    fig: &Figure,
    traj: &MarkerTrajectories,
    map: &MarkerMap,
    world_from_lab: &Iso3,
    frames: std::ops::Range<usize>,
    qs: &[Vec<Real>],
    tasks: &[CoordinateTask],
) -> Vec<(Real, Real)> {
    let observations = position_observations(map);
    let free = unlocked_coordinates(fig);
    let mut problem = TrackingProblem::new(fig, observations, &free, tasks.to_vec());
    let mut r = DVector::zeros(problem.num_residuals());
    let mut errors = Vec::new();
    frames
        .zip(qs)
        .map(|(f, q)| {
            for (i, p) in map.pairs.iter().enumerate() {
                problem.set_target(
                    i,
                    traj.get(f, p.point)
                        .map(|x| (world_from_lab * nalgebra::Point3::from(x)).coords),
                );
            }
            problem.set_configuration(q);
            let x = problem.parameters();
            if problem.evaluate(&x, &mut r, None).is_err() {
                return (Real::NAN, Real::NAN);
            }
            problem.errors_from_state(&mut errors);
            let e: Vec<Real> = errors.iter().copied().filter(|e| e.is_finite()).collect();
            (
                0.5 * r.norm_squared(),
                (e.iter().map(|v| v * v).sum::<Real>() / e.len().max(1) as Real).sqrt(),
            )
        })
        .collect()
}

/// One 3D-position observation per mapped marker.
fn position_observations(map: &MarkerMap) -> Vec<Observation> {
    map.pairs
        .iter()
        .map(|p| Observation {
            marker: p.marker,
            kind: ObservationKind::Position,
            weight: p.weight,
            label: p.label.clone(),
        })
        .collect()
}

/// The coordinates IK solves for: every unlocked one.
fn unlocked_coordinates(fig: &Figure) -> Vec<CoordId> {
    (0..fig.nq())
        .filter(|&c| !fig.coordinates()[c].locked)
        .map(|c| CoordId(c as u32))
        .collect()
}

/// The cold-start placement of the root from 2D observations: each marker seen in two or more
/// cameras is triangulated from its rays; with one camera, the two root-side markers seen
/// farthest apart set the depth at which their model distance spans the angle between their
/// rays. The root's translation coordinates then move the markers' centroid onto the points'
/// (a linear least-squares step, exact for translations). Returns whether `q` changed.
fn seed_from_projections(problem: &mut TrackingProblem<'_>, q: &mut [Real]) -> bool {
    let fig = problem.figure();
    let mut data = fig.data();
    forward_kinematics(fig, &mut data, q);
    // Rays per marker (marker id → rays).
    let mut rays: Vec<(crate::model::MarkerId, Vec<(Vec3, Vec3)>)> = Vec::new();
    for (i, o) in problem.observations().iter().enumerate() {
        let ObservationKind::Projection(p) = &o.kind else {
            continue;
        };
        if !problem.is_present(i) {
            continue;
        }
        let t = problem.target(i);
        let Some(ray) = p.camera.ray(&nalgebra::Vector2::new(t.x, t.y)) else {
            continue;
        };
        match rays.iter_mut().find(|(m, _)| *m == o.marker) {
            Some((_, v)) => v.push(ray),
            None => rays.push((o.marker, vec![ray])),
        }
    }
    if rays.is_empty() {
        return false;
    }
    let mut pairs: Vec<(Vec3, Vec3)> = rays
        .iter()
        .filter_map(|(m, r)| super::camera::triangulate(r).map(|p| (p, data.marker(*m))))
        .collect();
    if pairs.is_empty() {
        // One view: the pair of markers farthest apart in the model, both seen.
        let mut best: Option<(Real, usize, usize)> = None;
        for a in 0..rays.len() {
            for b in a + 1..rays.len() {
                let d = (data.marker(rays[a].0) - data.marker(rays[b].0)).norm();
                if best.is_none_or(|(bd, _, _)| d > bd) {
                    best = Some((d, a, b));
                }
            }
        }
        let Some((d, a, b)) = best else {
            return false;
        };
        let (oa, da) = rays[a].1[0];
        let (_, db) = rays[b].1[0];
        let angle = da.angle(&db);
        if !(angle > 1e-4 && d > 0.0) {
            return false;
        }
        let depth = d / angle;
        for (m, r) in &rays {
            let (o, dir) = r[0];
            let _ = oa;
            pairs.push((o + dir * depth, data.marker(*m)));
        }
    }
    // Root translation coordinates: free lengths whose column moves every marker alike.
    let n = pairs.len() as Real;
    let target: Vec3 = pairs.iter().map(|p| p.0).sum::<Vec3>() / n;
    let current: Vec3 = pairs.iter().map(|p| p.1).sum::<Vec3>() / n;
    let Some((m0, _)) = rays.first() else {
        return false;
    };
    let cols: Vec<(usize, Vec3)> = marker_dofs(fig, &data, *m0)
        .filter(|(c, _)| {
            let coord = &fig.coordinates()[c.index()];
            coord.quantity == Quantity::Length && !coord.locked && coord.joint == LinkId(0)
        })
        .map(|(c, v)| (c.index(), v))
        .collect();
    if cols.is_empty() {
        return false;
    }
    let mut jt = nalgebra::DMatrix::<Real>::zeros(3, cols.len());
    for (k, (_, v)) in cols.iter().enumerate() {
        jt.set_column(k, v);
    }
    let delta = target - current;
    let Ok(step) = jt.clone().svd(true, true).solve(
        &nalgebra::DVector::from_column_slice(delta.as_slice()),
        1e-12,
    ) else {
        return false;
    };
    for (k, (c, _)) in cols.iter().enumerate() {
        q[*c] += step[k];
    }
    let (lo, hi) = fig.bounds();
    for (c, v) in q.iter_mut().enumerate() {
        *v = v.clamp(lo[c], hi[c]);
    }
    true
}
