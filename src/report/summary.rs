//! The per-trial summary (`<trial>_summary.json`).

use serde::Serialize;

use crate::ik::{
    BOUND_CONTACT_FRACTION, BoundContact, FrameStatus, LabToWorld, MarkerMap, TrialSolution,
};
use crate::math::Real;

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

/// Per-marker RMS over solved frames where present, in millimetres, in the solution's order.
pub(crate) fn marker_rms_mm(sol: &TrialSolution) -> indexmap_like::OrderedMap {
    indexmap_like::OrderedMap(
        sol.labels
            .iter()
            .cloned()
            .zip(sol.marker_rms().into_iter().map(to_mm))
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
        unused_labels: map.unused_labels.clone(),
        absent_labels: map.absent_labels.clone(),
        warnings: warnings
            .into_iter()
            .chain(sol.warnings.iter().cloned())
            .collect(),
        units: "mm, s",
        settings_hash: None,
        setup: None,
    }
}
