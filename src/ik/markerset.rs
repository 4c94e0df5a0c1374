//! Marker sets: which file label is which model marker, and with what weight.
//!
//! ```toml
//! [markerset]
//! name = "Plug-in Gait lower body"
//!
//! [[marker]]
//! label = "LASI"     # the label in the trial file
//! model = "LASI"     # the model marker (defaults to the label)
//! weight = 1.0       # relative weight (default 1; finite and > 0)
//! ```
//!
//! For calibration a set may also override a model marker's `fixed` flag (`fixed = false`: this
//! protocol places the marker on soft tissue or a shoe) and give OpenSim-style marker-pair
//! measurements that set the scale of some links:
//!
//! ```toml
//! [[measurement]]
//! name = "foot_r"
//! links = ["talus_r", "calcaneus_r", "toes_r"]
//! pairs = [["RHEE", "RTOT"]]   # model marker names
//! ```
//!
//! Labels match exactly, or after a vendor subject prefix (`"Subject1:LASI"` matches `LASI`).
//! File labels the set does not name are ignored and reported. Points that are not markers
//! never match: those a file marks as model outputs (Plug-in Gait angles, forces, …) and
//! Plug-in Gait's virtual segment points (`PELO`, `LFEA`, `RTOL`, …; [`super::detect`]).
//!
//! A set whose header says `partial_models = true` may name markers a model lacks; those entries
//! are skipped (the built-in sets span the whole body and serve the lower-body models too).
//! Otherwise such an entry is an error ([`MarkerSetError::UnknownModelMarker`]).

use std::collections::HashMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::io::{MarkerTrajectories, PointKind};
use crate::math::Real;
use crate::model::{Figure, MarkerId};

/// A marker set file as written.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MarkerSetFile {
    /// Header.
    #[serde(default)]
    pub markerset: MarkerSetHeader,
    /// Entries.
    #[serde(default, rename = "marker")]
    pub markers: Vec<MarkerSetEntry>,
    /// Marker-pair measurements (calibration).
    #[serde(default, rename = "measurement", skip_serializing_if = "Vec::is_empty")]
    pub measurements: Vec<Measurement>,
}

/// `[[measurement]]`: OpenSim's Scale-tool measurement. The links' scale factor is the mean,
/// over the pairs, of the measured distance in the static trial divided by the generic model's
/// distance (default pose).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Measurement {
    /// Name (reports).
    pub name: String,
    /// The links it scales.
    pub links: Vec<String>,
    /// Pairs of model marker names.
    pub pairs: Vec<[String; 2]>,
}

/// `[markerset]`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct MarkerSetHeader {
    /// Name.
    #[serde(default)]
    pub name: String,
    /// Free text.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub description: String,
    /// Entries naming markers a model lacks are skipped instead of rejected.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub partial_models: bool,
}

/// `[[marker]]`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MarkerSetEntry {
    /// Label in the trial file.
    pub label: String,
    /// Model marker name (default: the label).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<String>,
    /// Relative weight (default 1).
    #[serde(default = "one")]
    pub weight: Real,
    /// Overrides the model marker's `fixed` flag in calibration.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fixed: Option<bool>,
}

fn one() -> Real {
    1.0
}

/// A marker set: label → (model marker name, weight).
#[derive(Clone, Debug, PartialEq)]
pub struct MarkerSet {
    /// Name.
    pub name: String,
    /// Entries in file order: (label, model marker, weight).
    pub entries: Vec<(String, String, Real)>,
    /// `fixed` overrides for calibration: (model marker, fixed).
    pub fixed: Vec<(String, bool)>,
    /// Marker-pair measurements for calibration.
    pub measurements: Vec<Measurement>,
    /// Entries naming markers the model lacks are skipped (`partial_models = true`).
    pub partial_models: bool,
}

/// Why a marker set was rejected.
#[derive(Debug, thiserror::Error)]
pub enum MarkerSetError {
    /// Unreadable file.
    #[error("{path}: cannot read the marker set: {source}")]
    Io {
        /// File.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// TOML error (with line and column).
    #[error("{path}: {message}")]
    Syntax {
        /// File.
        path: String,
        /// Message.
        message: String,
    },
    /// A label appears twice.
    #[error("{path}: label {label:?} appears twice")]
    DuplicateLabel {
        /// File.
        path: String,
        /// Label.
        label: String,
    },
    /// A weight that is not finite and positive.
    #[error(
        "{path}: marker {label:?}: weight {weight} must be finite and > 0 (to leave a marker out, remove its entry)"
    )]
    BadWeight {
        /// File.
        path: String,
        /// Label.
        label: String,
        /// Weight.
        weight: Real,
    },
    /// The set names a model marker that the model lacks.
    #[error(
        "{path}: marker {label:?} maps to model marker {model:?}, which model {figure:?} does not have"
    )]
    UnknownModelMarker {
        /// File.
        path: String,
        /// Label.
        label: String,
        /// The missing model marker.
        model: String,
        /// The model.
        figure: String,
    },
}

impl MarkerSet {
    /// Parses a marker set; `path` is used in messages.
    ///
    /// # Errors
    /// [`MarkerSetError`] for syntax errors, duplicate labels, weights that are not finite and
    /// positive.
    pub fn parse(text: &str, path: &str) -> Result<MarkerSet, MarkerSetError> {
        let f: MarkerSetFile = toml::from_str(text).map_err(|e| MarkerSetError::Syntax {
            path: path.into(),
            message: crate::model::toml_error_message(text, &e),
        })?;
        let mut seen = HashMap::new();
        let mut entries = Vec::with_capacity(f.markers.len());
        let mut fixed = Vec::new();
        for m in f.markers {
            if seen.insert(m.label.clone(), ()).is_some() {
                return Err(MarkerSetError::DuplicateLabel {
                    path: path.into(),
                    label: m.label,
                });
            }
            if !(m.weight.is_finite() && m.weight > 0.0) {
                return Err(MarkerSetError::BadWeight {
                    path: path.into(),
                    label: m.label,
                    weight: m.weight,
                });
            }
            let model = m.model.unwrap_or_else(|| m.label.clone());
            if let Some(x) = m.fixed {
                fixed.push((model.clone(), x));
            }
            entries.push((m.label, model, m.weight));
        }
        Ok(MarkerSet {
            name: f.markerset.name,
            entries,
            fixed,
            measurements: f.measurements,
            partial_models: f.markerset.partial_models,
        })
    }

    /// Reads a marker set file.
    ///
    /// # Errors
    /// [`MarkerSetError`].
    pub fn read(path: &Path) -> Result<MarkerSet, MarkerSetError> {
        let p = path.display().to_string();
        let text = crate::limits::read_text_bounded(
            path,
            crate::limits::MAX_TOML_FILE_BYTES,
            "a marker set",
        )
        .map_err(|source| MarkerSetError::Io {
            path: p.clone(),
            source,
        })?;
        MarkerSet::parse(&text, &p)
    }

    /// The identity set of a model: every model marker under its own name, weight 1.
    pub fn identity(fig: &Figure) -> MarkerSet {
        MarkerSet {
            name: format!("{} markers", fig.name()),
            entries: fig
                .markers()
                .iter()
                .map(|m| (m.name.clone(), m.name.clone(), 1.0))
                .collect(),
            fixed: Vec::new(),
            measurements: Vec::new(),
            partial_models: false,
        }
    }

    /// The built-in Plug-in Gait full-body set (`datasets/markersets/plug-in-gait.toml`); with
    /// a lower-body model its upper-body entries are skipped.
    ///
    /// ```
    /// let set = anatomik::ik::MarkerSet::plug_in_gait();
    /// assert!(set.entries.iter().any(|(l, _, _)| l == "LWRA"));
    /// ```
    pub fn plug_in_gait() -> MarkerSet {
        MarkerSet::parse(
            include_str!("../../datasets/markersets/plug-in-gait.toml"),
            "<builtin plug-in-gait>",
        )
        .expect("the built-in marker set is valid")
    }

    /// The built-in OpenSim gait2354 set (`datasets/markersets/gait2354.toml`): the gait2354
    /// names (`R.ASIS`, `V.Sacral`, `R.Thigh.Upper`, `Sternum`, `R.Acromium`, `Top.Head`, …)
    /// and gait2354-style arm names (`R.Elbow.Lat`, `R.Wrist.Rad`, …) on the built-in models.
    ///
    /// ```
    /// let set = anatomik::ik::MarkerSet::gait2354();
    /// assert!(set.entries.iter().any(|(l, m, _)| l == "V.Sacral" && m == "SACR"));
    /// ```
    pub fn gait2354() -> MarkerSet {
        MarkerSet::parse(
            include_str!("../../datasets/markersets/gait2354.toml"),
            "<builtin gait2354>",
        )
        .expect("the built-in marker set is valid")
    }

    /// The built-in set of named joint-centre landmarks (`datasets/markersets/joint-centres.toml`,
    /// docs/markersets.md): `pelvis_centre`, `lumbar`, `neck`, `head_top`, and per side
    /// `hip_r`, `knee_r`, `ankle_r`, `mtp_r`, `heel_r`, `shoulder_r`, `elbow_r`, `wrist_r` (and
    /// `_l`): the joint centres carry their joint's name. BVH mappings and keypoint sets name
    /// the same points.
    ///
    /// ```
    /// let set = anatomik::ik::MarkerSet::joint_centres();
    /// assert_eq!(set.entries.len(), 20);
    /// ```
    pub fn joint_centres() -> MarkerSet {
        MarkerSet::parse(
            include_str!("../../datasets/markersets/joint-centres.toml"),
            "<builtin joint-centres>",
        )
        .expect("the built-in marker set is valid")
    }

    /// Resolves this set against a model and a trial's points: as [`MarkerSet::resolve`], with
    /// the points' kinds (`kinds[i]` for `labels[i]`; a shorter or empty slice means markers):
    /// model outputs never match a model marker.
    ///
    /// # Errors
    /// [`MarkerSetError::UnknownModelMarker`] when the set names a marker the model lacks
    /// (unless the set is `partial_models`).
    pub fn resolve_points(
        &self,
        fig: &Figure,
        labels: &[String],
        kinds: &[PointKind],
        path: &str,
    ) -> Result<MarkerMap, MarkerSetError> {
        let outputs = super::detect::non_markers(labels, kinds);
        self.resolve_excluding(fig, labels, &outputs, path)
    }

    /// [`MarkerSet::resolve_points`] on a trial's trajectories.
    ///
    /// # Errors
    /// As [`MarkerSet::resolve_points`].
    pub fn resolve_trial(
        &self,
        fig: &Figure,
        traj: &MarkerTrajectories,
        path: &str,
    ) -> Result<MarkerMap, MarkerSetError> {
        self.resolve_points(fig, &traj.labels, &traj.kinds, path)
    }

    /// Resolves this set against a model and a trial's labels (all taken as markers, except
    /// Plug-in Gait's virtual segment points when the file has them; [`MarkerSet::resolve_points`]
    /// also knows the file's model outputs).
    ///
    /// # Errors
    /// [`MarkerSetError::UnknownModelMarker`] when the set names a marker the model lacks
    /// (unless the set is `partial_models`).
    pub fn resolve(
        &self,
        fig: &Figure,
        labels: &[String],
        path: &str,
    ) -> Result<MarkerMap, MarkerSetError> {
        self.resolve_points(fig, labels, &[], path)
    }

    fn resolve_excluding(
        &self,
        fig: &Figure,
        labels: &[String],
        excluded: &[bool],
        path: &str,
    ) -> Result<MarkerMap, MarkerSetError> {
        let mut by_label: HashMap<&str, usize> = HashMap::new();
        for (i, l) in labels.iter().enumerate() {
            if excluded.get(i).copied().unwrap_or(false) {
                continue;
            }
            by_label.entry(l.as_str()).or_insert(i);
            // Vendor subject prefixes: "Subject:LASI".
            if let Some((_, bare)) = l.rsplit_once(':') {
                by_label.entry(bare).or_insert(i);
            }
        }
        let mut pairs = Vec::new();
        let mut used = vec![false; labels.len()];
        let mut absent = Vec::new();
        for (label, model, weight) in &self.entries {
            let marker = match fig.marker_id(model) {
                Ok(m) => m,
                Err(_) if self.partial_models => continue,
                Err(_) => {
                    return Err(MarkerSetError::UnknownModelMarker {
                        path: path.into(),
                        label: label.clone(),
                        model: model.clone(),
                        figure: fig.name().into(),
                    });
                }
            };
            match by_label.get(label.as_str()) {
                Some(&i) if !used[i] => {
                    used[i] = true;
                    if *weight > 0.0 {
                        pairs.push(MappedMarker {
                            point: i,
                            marker,
                            weight: *weight,
                            label: labels[i].clone(),
                        });
                    }
                }
                _ => absent.push(label.clone()),
            }
        }
        let unused = labels
            .iter()
            .zip(&used)
            .filter(|(_, u)| !**u)
            .map(|(l, _)| l.clone())
            .collect();
        Ok(MarkerMap {
            pairs,
            unused_labels: unused,
            absent_labels: absent,
        })
    }
}

/// One trial point paired with a model marker.
#[derive(Clone, Debug, PartialEq)]
pub struct MappedMarker {
    /// Index of the point in the trial.
    pub point: usize,
    /// The model marker.
    pub marker: MarkerId,
    /// Relative weight.
    pub weight: Real,
    /// The trial label.
    pub label: String,
}

/// A marker set resolved against one model and one trial.
#[derive(Clone, Debug, PartialEq)]
pub struct MarkerMap {
    /// The pairs used by IK.
    pub pairs: Vec<MappedMarker>,
    /// Trial labels the set does not use (ignored, and reported).
    pub unused_labels: Vec<String>,
    /// Set labels the trial does not have.
    pub absent_labels: Vec<String>,
}
