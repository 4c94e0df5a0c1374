//! OpenSim IK setups: an `InverseKinematicsTool` XML (read by
//! [`io::opensim_setup`](crate::io::opensim_setup)) turned into a marker set, coordinate tasks
//! and a time range, so that the objective is exactly OpenSim's (`reference/anchors.md` §1.1).
//!
//! - markers: only IKMarkerTasks with `apply = true` and weight > 0, matched by name (OpenSim
//!   uses a marker only when it has an applied task and a model marker);
//! - coordinate tasks: `default_value` → the model default, `manual_value` → that value;
//!   `from_file` is not supported (reported as an error).

use crate::io::opensim_setup::{CoordinateValue, IkSetup};
use crate::math::Real;
use crate::model::Figure;

use super::{CoordinateTask, MarkerSet};

/// What an OpenSim setup means for anatomik's IK.
#[derive(Clone, Debug)]
pub struct SetupPlan {
    /// Marker weights from the applied IKMarkerTasks.
    pub markers: MarkerSet,
    /// Coordinate tasks on the model's coordinates.
    pub coordinate_tasks: Vec<CoordinateTask>,
    /// The time range, if the setup gives one.
    pub time_range: Option<(Real, Real)>,
    /// Tasks naming things the model lacks, and other notes.
    pub notes: Vec<String>,
}

/// Why a setup cannot be used with a model.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    /// A coordinate task that takes its values from a file.
    #[error(
        "{path}: coordinate task {name:?} takes its values from a file (from_file), which is not supported"
    )]
    FromFile {
        /// Setup file.
        path: String,
        /// Coordinate.
        name: String,
    },
}

/// Turns a setup into a plan for `fig`.
///
/// # Errors
/// [`SetupError`] for unsupported task kinds.
pub fn plan_from_setup(fig: &Figure, setup: &IkSetup, path: &str) -> Result<SetupPlan, SetupError> {
    let mut notes = Vec::new();
    let mut entries = Vec::new();
    for t in &setup.marker_tasks {
        if !t.apply || t.weight <= 0.0 {
            continue;
        }
        if fig.marker_id(&t.name).is_err() {
            notes.push(format!(
                "marker task {:?}: the model has no such marker; ignored (as OpenSim does)",
                t.name
            ));
            continue;
        }
        entries.push((t.name.clone(), t.name.clone(), t.weight));
    }
    let mut coordinate_tasks = Vec::new();
    for t in &setup.coordinate_tasks {
        if !t.apply || t.weight <= 0.0 {
            continue;
        }
        let Ok(c) = fig.coordinate_id(&t.name) else {
            notes.push(match fig.dependent(&t.name) {
                Some(d) => format!(
                    "coordinate task {:?}: a coupled coordinate (a function of {}), not solved for; ignored",
                    t.name,
                    fig.coordinates()[d.independent.index()].name
                ),
                None => format!(
                    "coordinate task {:?}: the model has no such coordinate; ignored",
                    t.name
                ),
            });
            continue;
        };
        let value = match t.value {
            CoordinateValue::DefaultValue => fig.coordinates()[c.index()].default,
            CoordinateValue::ManualValue(v) => v,
            CoordinateValue::FromFile => {
                return Err(SetupError::FromFile {
                    path: path.into(),
                    name: t.name.clone(),
                });
            }
        };
        coordinate_tasks.push(CoordinateTask {
            coordinate: c,
            value,
            weight: t.weight,
        });
    }
    if let Some(w) = setup.constraint_weight.filter(|w| w.is_finite())
        && !fig.dependents().is_empty()
    {
        notes.push(format!(
            "constraint_weight {w}: anatomik enforces the model's {} coordinate couplers exactly, as OpenSim does with constraint_weight Inf",
            fig.dependents().len()
        ));
    }
    Ok(SetupPlan {
        markers: MarkerSet {
            name: format!("IK tasks of {path}"),
            entries,
            fixed: Vec::new(),
            measurements: Vec::new(),
        },
        coordinate_tasks,
        time_range: setup.time_range,
        notes,
    })
}
