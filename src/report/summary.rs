//! The per-trial summary (`<trial>_summary.json`).

use serde::Serialize;

use crate::ik::{
    BOUND_CONTACT_FRACTION, BoundContact, CalibrationReport, CalibrationSource, FrameStatus,
    LabToWorld, LabelSwap, MarkerMap, TrialSolution,
};
use crate::math::Real;
use crate::report::quality::Quality;

/// What a solve reports about one trial. All errors in millimetres; RMS per frame is over the
/// markers present in that frame.
#[derive(Clone, Debug, Serialize)]
pub struct TrialSummary {
    /// Model name or source.
    pub model: String,
    /// Trial file.
    pub trial: String,
    /// Frames attempted.
    pub frames: usize,
    /// Frames solved.
    pub solved: usize,
    /// Frames with too few markers.
    pub too_few_markers: usize,
    /// Frames whose markers do not determine the pose.
    pub not_determined: usize,
    /// Frames where the solver failed.
    pub solver_failed: usize,
    /// Mean over solved frames of the per-frame RMS marker error (mm).
    pub mean_rms_mm: Option<Real>,
    /// Largest per-frame RMS (mm).
    pub max_rms_mm: Option<Real>,
    /// Largest single marker error in any frame (mm).
    pub max_marker_error_mm: Option<Real>,
    /// Per-marker RMS over solved frames where present (mm).
    pub markers: indexmap_like::OrderedMap,
    /// With 2D keypoints: per camera, the reprojection errors over solved frames.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub cameras: Vec<CameraErrors>,
    /// With 2D keypoints: per `camera/keypoint`, the RMS reprojection error (px).
    #[serde(skip_serializing_if = "indexmap_like::OrderedMap::is_empty")]
    pub keypoints: indexmap_like::OrderedMap,
    /// Mean solver iterations per solved frame.
    pub iterations_per_frame: Option<Real>,
    /// Frames that started cold.
    pub cold_starts: usize,
    /// Solve time (s).
    pub seconds: Real,
    /// Frames per second.
    pub frames_per_second: Real,
    /// Whole-process wall time (s): from the command's start (reading the model) to the
    /// trial's outputs written, all but this summary (`anatomik solve`; issue #15).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub process_seconds: Option<Real>,
    /// Frames per second of the whole process ([`process_seconds`](Self::process_seconds)).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub process_frames_per_second: Option<Real>,
    /// Coordinates no marker observes (held at their defaults in the `.mot`, empty in the CSV).
    pub unobserved_coordinates: Vec<String>,
    /// Coordinates on a solver bound in more than 20 % of the solved frames
    /// ([`TrialSolution::coordinates_on_bounds`]), each naming the bound.
    pub coordinates_on_bounds: Vec<BoundContact>,
    /// How the trial's lab coordinates entered the model's world ([`lab_to_world`](crate::ik::lab_to_world)),
    /// when the caller states it (`anatomik solve` and `compare` do).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lab_frame: Option<LabToWorld>,
    /// The marker set used, and why when it was detected from the trial's labels
    /// (`--markerset auto`, the default), when the caller states it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub markerset: Option<String>,
    /// Trial labels the marker set does not use.
    pub unused_labels: Vec<String>,
    /// Marker-set labels the trial lacks.
    pub absent_labels: Vec<String>,
    /// Reader warnings, then the solve's ([`TrialSolution::warnings`]).
    pub warnings: Vec<String>,
    /// Units of this summary.
    pub units: &'static str,
    /// A hash of the settings that produced it (set by `anatomik batch`, which re-solves a
    /// trial when its settings change).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub settings_hash: Option<String>,
    /// With an OpenSim setup (`solve --setup`): the setup, and for the model, the trial and the
    /// output motion whether the setup or the command line named them.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub setup: Option<SetupPaths>,
    /// The low-pass filter applied to the markers before IK (`solve --filter-hz`), if any.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub filter: Option<crate::signal::FilterReport>,
    /// Gait events, cycles and the pelvis' reference frame (`anatomik solve`), when the trial
    /// has the markers for them.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gait: Option<super::events::GaitSummary>,
    /// With a BVH input (`anatomik retarget`, `compare` and `batch` on `.bvh`): the mapping,
    /// the unit and up axis and what decided them, the segment scales, the landmark notes.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub retarget: Option<serde_json::Value>,
    /// How the model was fitted to the subject before solving (`solve`, `compare` and `batch`
    /// set it).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub calibration: Option<CalibrationSummary>,
    /// Fit quality in plain words (`solve`, `compare` and `batch` set it).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub quality: Option<Quality>,
    /// Label swaps found in the solution, by frame ([`detect_label_swaps`](crate::ik::detect_label_swaps)).
    pub label_swaps: Vec<LabelSwap>,
}

/// One camera's reprojection errors (px) over the solved frames: every keypoint present.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct CameraErrors {
    /// The camera.
    pub name: String,
    /// Median (px); `None` without points.
    pub median_px: Option<Real>,
    /// RMS (px).
    pub rms_px: Option<Real>,
    /// Keypoints counted (frames × keypoints present).
    pub points: usize,
}

/// The per-camera reprojection errors of a solution ([`TrialSolution::cameras`]).
///
/// ```
/// # let sol = anatomik::ik::TrialSolution { coordinates: vec![], quantities: vec![], q: vec![], observed: vec![],
/// #   secondary_names: vec![], secondary_quantities: vec![], secondary: vec![], coupled: vec![], labels: vec!["c/a".into(), "c/b".into()],
/// #   camera_of: vec![Some(0), Some(0)], cameras: vec!["c".into()], errors: vec![vec![1.0, 3.0], vec![2.0, f64::NAN]],
/// #   frames: vec![], never_observed: vec![], bounds: vec![], seconds: 0.0, warnings: vec![] };
/// let c = anatomik::report::camera_errors(&sol);
/// assert_eq!((c[0].median_px, c[0].points), (Some(2.0), 3));
/// ```
pub fn camera_errors(sol: &TrialSolution) -> Vec<CameraErrors> {
    (0..sol.cameras.len())
        .map(|c| {
            let mut e: Vec<Real> = sol
                .errors
                .iter()
                .flat_map(|row| {
                    row.iter()
                        .zip(&sol.camera_of)
                        .filter(move |(v, of)| **of == Some(c) && v.is_finite())
                        .map(|(v, _)| *v)
                })
                .collect();
            e.sort_by(Real::total_cmp);
            let n = e.len();
            let median = (n > 0).then(|| 0.5 * (e[n / 2] + e[(n - 1) / 2]));
            let rms = (n > 0).then(|| (e.iter().map(|v| v * v).sum::<Real>() / n as Real).sqrt());
            CameraErrors {
                name: sol.cameras[c].clone(),
                median_px: median,
                rms_px: rms,
                points: n,
            }
        })
        .collect()
}

/// How the model was calibrated to the subject before a solve (`calibration` in a summary).
#[derive(Clone, Debug, Serialize)]
pub struct CalibrationSummary {
    /// `"motion"` (from the trial itself), `"static"` (from a static trial), `"skeleton"` (a BVH
    /// motion's figure scaled to its skeleton) or `"none"`.
    pub source: &'static str,
    /// Frames fitted (0 for none).
    pub frames: usize,
    /// Their indices in the file (motion), or the static window's `[start, end)` (static).
    pub frame_indices: Vec<usize>,
    /// Scale factor per link.
    pub scales: indexmap_like::OrderedMap,
    /// RMS marker residual of the calibration fit (mm).
    pub rms_mm: Option<Real>,
    /// The static trial (static calibrations).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub static_trial: Option<String>,
    /// The calibrated model written beside the outputs (`<trial>_subject.toml`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub model_file: Option<String>,
    /// Why there is no calibration (`source = "none"`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// Time the calibration took (s).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seconds: Option<Real>,
}

impl CalibrationSummary {
    /// The summary of a calibration.
    pub fn of(
        report: &CalibrationReport,
        static_trial: Option<String>,
        model_file: Option<String>,
    ) -> Self {
        CalibrationSummary {
            source: report.source.name(),
            frames: match report.source {
                CalibrationSource::Static => report.frames[1] - report.frames[0],
                CalibrationSource::Motion => report.frame_indices.len(),
            },
            frame_indices: match report.source {
                CalibrationSource::Static => report.frames.to_vec(),
                CalibrationSource::Motion => report.frame_indices.clone(),
            },
            scales: indexmap_like::OrderedMap(
                report
                    .scales
                    .iter()
                    .map(|s| (s.link.clone(), Some(s.scale)))
                    .collect(),
            ),
            rms_mm: report.rms_mm.is_finite().then_some(report.rms_mm),
            static_trial,
            model_file,
            reason: None,
            seconds: Some(report.seconds),
        }
    }

    /// A BVH motion's figure scaled to its skeleton (`source = "skeleton"`; `anatomik
    /// retarget`, and `compare`/`batch` on a `.bvh`): the factor per link.
    pub fn skeleton(scales: impl IntoIterator<Item = (String, Real)>) -> Self {
        let scales: Vec<(String, Option<Real>)> =
            scales.into_iter().map(|(l, s)| (l, Some(s))).collect();
        if scales.is_empty() {
            return Self::none("--calibrate none: the figure keeps its own segment lengths");
        }
        CalibrationSummary {
            source: "skeleton",
            frames: 0,
            frame_indices: Vec::new(),
            scales: indexmap_like::OrderedMap(scales),
            rms_mm: None,
            static_trial: None,
            model_file: None,
            reason: None,
            seconds: None,
        }
    }

    /// No calibration, and why.
    pub fn none(reason: impl Into<String>) -> Self {
        CalibrationSummary {
            source: "none",
            frames: 0,
            frame_indices: Vec::new(),
            scales: indexmap_like::OrderedMap::default(),
            rms_mm: None,
            static_trial: None,
            model_file: None,
            reason: Some(reason.into()),
            seconds: None,
        }
    }

    /// One line for a console or a report header.
    pub fn line(&self) -> String {
        match self.source {
            "none" => format!(
                "not calibrated ({})",
                self.reason.as_deref().unwrap_or("no calibration asked for")
            ),
            "skeleton" => format!(
                "segments scaled to the BVH skeleton ({} links)",
                self.scales.0.len()
            ),
            source => format!(
                "calibrated from {} ({} frames{}), fit RMS {}",
                if source == "motion" {
                    "the motion trial".to_string()
                } else {
                    format!(
                        "the static trial {}",
                        self.static_trial.as_deref().unwrap_or("")
                    )
                },
                self.frames,
                self.model_file
                    .as_ref()
                    .map(|m| format!("; model {m}"))
                    .unwrap_or_default(),
                self.rms_mm
                    .map(|v| format!("{v:.1} mm"))
                    .unwrap_or_else(|| "–".into())
            ),
        }
    }
}

/// Where a path used by a solve came from.
#[derive(Clone, Debug, Serialize)]
pub struct PathOrigin {
    /// The path (or `builtin:NAME`).
    pub path: String,
    /// `"setup"` (the setup file's element, relative to its folder), `"command line"` or
    /// `"default"`.
    pub from: &'static str,
}

/// The paths of a solve with an OpenSim setup, and which of them the setup supplied.
#[derive(Clone, Debug, Serialize)]
pub struct SetupPaths {
    /// The setup file.
    pub file: String,
    /// The model (`model_file`, or `--model`).
    pub model: PathOrigin,
    /// The trial (`marker_file`, or the TRIAL argument).
    pub trial: PathOrigin,
    /// The motion written (`output_motion_file`, or `--out`).
    pub output_motion: PathOrigin,
}

/// A JSON object that keeps insertion order (labels in marker-set order).
pub mod indexmap_like {
    /// Ordered `label → value` pairs, serialised as a JSON object.
    #[derive(Clone, Debug, Default)]
    pub struct OrderedMap(pub Vec<(String, Option<f64>)>);

    impl OrderedMap {
        /// No pairs.
        pub fn is_empty(&self) -> bool {
            self.0.is_empty()
        }
    }

    impl serde::Serialize for OrderedMap {
        fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
            use serde::ser::SerializeMap;
            let mut m = s.serialize_map(Some(self.0.len()))?;
            for (k, v) in &self.0 {
                m.serialize_entry(k, v)?;
            }
            m.end()
        }
    }

    impl<'de> serde::Deserialize<'de> for OrderedMap {
        fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
            struct V;
            impl<'de> serde::de::Visitor<'de> for V {
                type Value = OrderedMap;
                fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                    f.write_str("a map of label to number or null")
                }
                fn visit_map<A: serde::de::MapAccess<'de>>(
                    self,
                    mut a: A,
                ) -> Result<OrderedMap, A::Error> {
                    let mut v = Vec::new();
                    while let Some((k, x)) = a.next_entry::<String, Option<f64>>()? {
                        v.push((k, x));
                    }
                    Ok(OrderedMap(v))
                }
            }
            d.deserialize_map(V)
        }
    }
}

/// Metres to millimetres; `None` for NaN (nothing solved).
pub(crate) fn to_mm(v: Real) -> Option<Real> {
    v.is_finite().then_some(v * 1e3)
}

/// Per-marker RMS over solved frames where present, in millimetres, in the solution's order
/// (3D markers only).
pub(crate) fn marker_rms_mm(sol: &TrialSolution) -> indexmap_like::OrderedMap {
    indexmap_like::OrderedMap(
        sol.labels
            .iter()
            .cloned()
            .zip(sol.marker_rms().into_iter().map(to_mm))
            .enumerate()
            .filter(|(k, _)| sol.camera_of.get(*k).is_none_or(Option::is_none))
            .map(|(_, v)| v)
            .collect(),
    )
}

/// Per 2D observation (`camera/keypoint`), its RMS reprojection error (px).
fn keypoint_rms_px(sol: &TrialSolution) -> indexmap_like::OrderedMap {
    indexmap_like::OrderedMap(
        sol.labels
            .iter()
            .cloned()
            .zip(sol.marker_rms())
            .enumerate()
            .filter(|(k, _)| sol.camera_of.get(*k).is_some_and(Option::is_some))
            .map(|(_, (l, v))| (l, v.is_finite().then_some(v)))
            .collect(),
    )
}

/// Summarises a solved trial.
pub fn summarize(
    model: &str,
    trial: &str,
    sol: &TrialSolution,
    map: &MarkerMap,
    warnings: Vec<String>,
) -> TrialSummary {
    let count = |s: FrameStatus| sol.frames.iter().filter(|f| f.status == s).count();
    let (mean, max) = sol.rms_stats();
    let solved = sol.solved();
    let max_err = sol
        .frames
        .iter()
        .filter(|f| f.status == FrameStatus::Solved)
        .map(|f| f.max)
        .fold(Real::NAN, Real::max);
    let markers = marker_rms_mm(sol);
    TrialSummary {
        model: model.into(),
        trial: trial.into(),
        frames: sol.frames.len(),
        solved,
        too_few_markers: count(FrameStatus::TooFewMarkers),
        not_determined: count(FrameStatus::NotDetermined),
        solver_failed: count(FrameStatus::SolverFailed),
        mean_rms_mm: to_mm(mean),
        max_rms_mm: to_mm(max),
        max_marker_error_mm: to_mm(max_err),
        markers,
        cameras: camera_errors(sol),
        keypoints: keypoint_rms_px(sol),
        iterations_per_frame: sol.iterations_per_frame(),
        cold_starts: sol.frames.iter().filter(|f| f.cold_start).count(),
        seconds: sol.seconds,
        frames_per_second: if sol.seconds > 0.0 {
            sol.frames.len() as Real / sol.seconds
        } else {
            0.0
        },
        process_seconds: None,
        process_frames_per_second: None,
        unobserved_coordinates: sol.never_observed.clone(),
        coordinates_on_bounds: sol.coordinates_on_bounds(BOUND_CONTACT_FRACTION),
        lab_frame: None,
        markerset: None,
        unused_labels: map.unused_labels.clone(),
        absent_labels: map.absent_labels.clone(),
        warnings: warnings
            .into_iter()
            .chain(sol.warnings.iter().cloned())
            .collect(),
        units: "mm, s",
        settings_hash: None,
        setup: None,
        retarget: None,
        filter: None,
        gait: None,
        calibration: None,
        quality: None,
        label_swaps: Vec::new(),
    }
}
