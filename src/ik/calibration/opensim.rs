//! OpenSim Scale tool setups (read by [`io::opensim_scale`](crate::io::opensim_scale)) as a
//! calibration, the way OpenSim runs them:
//!
//! 1. the setup's marker set (`marker_set_file`) replaces the model's markers of the same name
//!    and adds the others ([`apply_marker_set`]);
//! 2. the model scaler's steps in `scaling_order`: `measurements` (each measurement's
//!    marker-pair distance ratio, averaged over the model scaler's window, scales its bodies)
//!    and `manualScale` (the manual factors), a later step overriding an earlier one; bodies
//!    that no step names keep factor 1, as in OpenSim — every scale is then held;
//! 3. the marker placer: the free (not `fixed`) markers placed on the static pose averaged over
//!    the placer's window, with the placer's marker weights.
//!
//! Per-axis factors are not supported: a measurement or manual scale with unequal axes is
//! applied as its mean, with a note. The placer's coordinate tasks are not used (a note says
//! so): the calibration's static pose is its least-squares marker fit.

use std::collections::HashMap;

use crate::io::MarkerTrajectories;
use crate::io::opensim_scale::{ScaleSetup, SetMarker};
use crate::math::{Iso3, Real};
use crate::model::{MarkerSection, ModelFile};

use super::super::markerset::{MarkerSet, Measurement};
use super::{CalibrationError, CalibrationOptions, MeasuredScale, measure};

/// What a Scale setup means for [`calibrate`](super::calibrate).
#[derive(Clone, Debug)]
pub struct ScalePlan {
    /// The marker set: the placer's weighted markers (labels → model markers).
    pub set: MarkerSet,
    /// Mass, height, and every link's scale held at its setup value.
    pub options: CalibrationOptions,
    /// The measurements, as measured on the model scaler's window.
    pub measured: Vec<MeasuredScale>,
    /// Each link's factor and where it came from (`measurement NAME`, `manual`, `not scaled`).
    pub factors: Vec<(String, Real, String)>,
    /// The marker placer's window (s), if it gives one.
    pub placer_window: Option<(Real, Real)>,
    /// The placer's `max_marker_movement` (m), if it gives a limit.
    pub max_marker_movement: Option<Real>,
    /// What was approximated or left out.
    pub notes: Vec<String>,
}

/// Replaces the markers of `file` named in `markers` (their body, place and `fixed` flag) and
/// adds the others; a marker on a body that is not a link of the file is left out, with a note.
/// Locations are in metres, converted to the file's length unit.
pub fn apply_marker_set(file: &mut ModelFile, markers: &[SetMarker], notes: &mut Vec<String>) {
    let unit = super::scale::length_unit(file);
    for m in markers {
        if !file.links.iter().any(|l| l.name == m.body) {
            notes.push(format!(
                "marker {:?}: its body {:?} is not in the model; left out",
                m.name, m.body
            ));
            continue;
        }
        let section = MarkerSection {
            name: m.name.clone(),
            link: m.body.clone(),
            offset: m.location.map(|v| v / unit),
            fixed: m.fixed,
        };
        match file.markers.iter_mut().find(|x| x.name == m.name) {
            Some(x) => *x = section,
            None => file.markers.push(section),
        }
    }
}

/// The model's link for an OpenSim body name: the same name, or the built-in models' name for
/// it (`calcn_r` → `calcaneus_r`).
fn link_for(file: &ModelFile, body: &str) -> Option<String> {
    if file.links.iter().any(|l| l.name == body) {
        return Some(body.to_owned());
    }
    let alias = body.replace("calcn_", "calcaneus_");
    file.links.iter().any(|l| l.name == alias).then_some(alias)
}

/// The uniform factor of per-axis `scales`, with a note when they differ.
fn uniform(scales: [Real; 3], what: &str, notes: &mut Vec<String>) -> Real {
    let mean = scales.iter().sum::<Real>() / 3.0;
    if scales.iter().any(|s| (s - mean).abs() > 1e-9) {
        notes.push(format!(
            "{what}: per-axis factors {scales:?} applied as their mean {mean:.5} (uniform scaling only)"
        ));
    }
    mean
}

/// Turns a Scale setup into a calibration plan for `file` (the generic model, with the setup's
/// marker set applied) and the marker set `base` (how trial labels map to model markers:
/// `MarkerSet::identity` for the setup's own model). The measurements are made on `scaler`
/// frames `scaler_frames` (the model scaler's marker file and window).
///
/// # Errors
/// [`CalibrationError`] when the model or the marker set do not build, or a measurement names
/// a marker the model lacks.
pub fn scale_plan(
    file: &ModelFile,
    setup: &ScaleSetup,
    base: &MarkerSet,
    scaler: &MarkerTrajectories,
    scaler_frames: std::ops::Range<usize>,
    world_from_lab: &Iso3,
) -> Result<ScalePlan, CalibrationError> {
    let mut notes = Vec::new();
    // Trial label → model marker, for the measurements' marker pairs.
    let model_of: HashMap<&str, &str> = base
        .entries
        .iter()
        .map(|(l, m, _)| (l.as_str(), m.as_str()))
        .collect();
    let mut factors: HashMap<String, (Real, String)> = HashMap::new();
    let mut measured = Vec::new();
    if let Some(ms) = setup.scaler.as_ref().filter(|s| s.apply) {
        for step in &ms.scaling_order {
            match step.as_str() {
                "measurements" => {
                    let mut set = MarkerSet {
                        name: "scale setup measurements".into(),
                        entries: base.entries.clone(),
                        fixed: Vec::new(),
                        measurements: Vec::new(),
                    };
                    for m in ms.measurements.iter().filter(|m| m.apply) {
                        let mut links = Vec::new();
                        for (body, axes) in &m.bodies {
                            match link_for(file, body) {
                                Some(l) => links.push(l),
                                None => notes.push(format!(
                                    "measurement {:?}: body {body:?} is not in the model; not scaled",
                                    m.name
                                )),
                            }
                            if axes.split_whitespace().collect::<String>() != "XYZ" {
                                notes.push(format!(
                                    "measurement {:?}: body {body:?} scaled along {axes:?} in OpenSim; uniformly here",
                                    m.name
                                ));
                            }
                        }
                        let mut pairs = Vec::new();
                        for [a, b] in &m.pairs {
                            match (model_of.get(a.as_str()), model_of.get(b.as_str())) {
                                (Some(x), Some(y)) => pairs.push([x.to_string(), y.to_string()]),
                                _ => notes.push(format!(
                                    "measurement {:?}: the marker set does not map {a:?} and {b:?}; pair left out",
                                    m.name
                                )),
                            }
                        }
                        if links.is_empty() || pairs.is_empty() {
                            continue;
                        }
                        set.measurements.push(Measurement {
                            name: m.name.clone(),
                            links,
                            pairs,
                        });
                    }
                    let got = measure(file, scaler, scaler_frames.clone(), &set, world_from_lab)?;
                    for m in &got {
                        for l in &m.links {
                            factors.insert(l.clone(), (m.scale, format!("measurement {}", m.name)));
                        }
                    }
                    measured = got;
                }
                "manualScale" => {
                    for s in ms.manual.iter().filter(|s| s.apply) {
                        match link_for(file, &s.segment) {
                            Some(l) => {
                                let v = uniform(
                                    s.scales,
                                    &format!("manual scale {:?}", s.segment),
                                    &mut notes,
                                );
                                factors.insert(l, (v, "manual".into()));
                            }
                            None => notes.push(format!(
                                "manual scale {:?}: not a body of the model; left out",
                                s.segment
                            )),
                        }
                    }
                }
                other => notes.push(format!("scaling_order {other:?}: unknown step, ignored")),
            }
        }
    }
    let mut options = CalibrationOptions {
        mass: setup.mass,
        height: setup.height,
        tie_feet: false,
        ..CalibrationOptions::default()
    };
    let mut table = Vec::new();
    let mut unscaled = Vec::new();
    for l in &file.links {
        let (v, why) = factors
            .get(&l.name)
            .cloned()
            .unwrap_or((1.0, "not scaled".into()));
        if why == "not scaled" {
            unscaled.push(l.name.clone());
        }
        options.initial_scales.insert(l.name.clone(), v);
        options.fixed_scales.push(l.name.clone());
        table.push((l.name.clone(), v, why));
    }
    if !unscaled.is_empty() {
        notes.push(format!(
            "links no measurement or manual scale names keep factor 1 (as in OpenSim): {}",
            unscaled.join(", ")
        ));
    }
    let lo = table.iter().map(|t| t.1).fold(Real::INFINITY, Real::min);
    let hi = table.iter().map(|t| t.1).fold(0.0, Real::max);
    options.scale_bounds = (
        options.scale_bounds.0.min(lo),
        options.scale_bounds.1.max(hi),
    );
    // The marker placer's weights: its applied marker tasks, by label.
    let mut set = base.clone();
    set.measurements.clear();
    let placer = setup.placer.as_ref().filter(|p| p.apply);
    if let Some(p) = placer {
        let tasks: HashMap<&str, Real> = p
            .marker_tasks
            .iter()
            .filter(|t| t.apply && t.weight > 0.0)
            .map(|t| (t.name.as_str(), t.weight))
            .collect();
        if !tasks.is_empty() {
            let before = set.entries.len();
            set.entries
                .retain(|(l, _, _)| tasks.contains_key(l.as_str()));
            for (l, _, w) in &mut set.entries {
                *w = tasks[l.as_str()];
            }
            if set.entries.len() < before {
                notes.push(format!(
                    "{} markers of the marker set have no applied marker-placer task and are not used",
                    before - set.entries.len()
                ));
            }
        }
        let coords: Vec<&str> = p
            .coordinate_tasks
            .iter()
            .filter(|t| t.apply)
            .map(|t| t.name.as_str())
            .collect();
        if !coords.is_empty() {
            notes.push(format!(
                "the marker placer's {} coordinate tasks are not used (the static pose is the marker fit): {}",
                coords.len(),
                coords.join(", ")
            ));
        }
    }
    Ok(ScalePlan {
        set,
        options,
        measured,
        factors: table,
        placer_window: placer.and_then(|p| p.time_range),
        max_marker_movement: placer.and_then(|p| p.max_marker_movement),
        notes,
    })
}
