//! OpenSim Scale tool setups (`ScaleTool` XML) and OpenSim marker-set files.
//!
//! [`read_scale_setup`] reads the subject (mass, height), the generic model and marker set
//! (`GenericModelMaker`), the model scaler (scaling order, measurement set of marker pairs and
//! bodies, manual scale set, marker file and time range) and the marker placer (its IK task
//! set, marker file, time range, `max_marker_movement`). Values keep OpenSim's units, except
//! the height, which the Scale tool writes in millimetres ("for informational purposes only")
//! and which is returned in metres. Relative paths resolve against the setup's folder.
//!
//! [`read_marker_set`] reads a stand-alone `MarkerSet` file (each marker's body, location in the
//! body frame and `fixed` flag), as the Scale tool's `marker_set_file` names it.
//!
//! ```
//! use anatomik::io::opensim_scale::parse_scale_setup;
//! let text = r#"<OpenSimDocument Version="20302"><ScaleTool name="s01">
//!   <mass>72.6</mass><height>1803.4</height>
//!   <GenericModelMaker><model_file>generic.osim</model_file></GenericModelMaker>
//!   <ModelScaler><scaling_order> measurements manualScale </scaling_order>
//!     <MeasurementSet><objects><Measurement name="pelvis"><apply>true</apply>
//!       <MarkerPairSet><objects><MarkerPair><markers> R.ASIS L.ASIS </markers></MarkerPair></objects></MarkerPairSet>
//!       <BodyScaleSet><objects><BodyScale name="pelvis"><axes> X Y Z </axes></BodyScale></objects></BodyScaleSet>
//!     </Measurement></objects></MeasurementSet>
//!     <ScaleSet><objects><Scale><scales> 1.1 1.1 1.1 </scales><segment>femur_r</segment><apply>true</apply></Scale></objects></ScaleSet>
//!     <time_range> 1 2 </time_range></ModelScaler>
//! </ScaleTool></OpenSimDocument>"#;
//! let s = parse_scale_setup(text, "setup.xml", std::path::Path::new("."))?;
//! assert_eq!(s.mass, Some(72.6));
//! assert!((s.height.unwrap() - 1.8034).abs() < 1e-12); // written in mm: 1803.4
//! let scaler = s.scaler.unwrap();
//! assert_eq!(scaler.measurements[0].pairs, vec![["R.ASIS".to_string(), "L.ASIS".to_string()]]);
//! assert_eq!(scaler.manual[0].segment, "femur_r");
//! assert_eq!(scaler.time_range, Some((1.0, 2.0)));
//! # Ok::<(), anatomik::io::opensim_setup::SetupError>(())
//! ```

use std::path::{Path, PathBuf};

use roxmltree::Node;

use crate::io::opensim_setup::{CoordinateTask, MarkerTask, Reader, SetupError, parse, read_text};
use crate::io::xml;
use crate::math::Real;

/// An OpenSim Scale tool setup.
#[derive(Clone, Debug, PartialEq)]
pub struct ScaleSetup {
    /// The tool's `name` (the subject).
    pub name: String,
    /// `mass` (kg).
    pub mass: Option<Real>,
    /// `height`, in metres (the file's millimetres / 1000).
    pub height: Option<Real>,
    /// `GenericModelMaker › model_file` as written.
    pub model_file: Option<String>,
    /// `GenericModelMaker › marker_set_file` as written.
    pub marker_set_file: Option<String>,
    /// `ModelScaler`, when present.
    pub scaler: Option<ModelScaler>,
    /// `MarkerPlacer`, when present.
    pub placer: Option<MarkerPlacer>,
    /// The folder relative paths resolve against (the setup's).
    pub dir: PathBuf,
    /// What the reader worked around.
    pub warnings: Vec<String>,
}

impl ScaleSetup {
    /// A path from the setup resolved against [`ScaleSetup::dir`].
    pub fn resolve(&self, p: &str) -> PathBuf {
        let p = Path::new(p.trim());
        if p.is_absolute() {
            p.to_owned()
        } else {
            self.dir.join(p)
        }
    }
}

/// `ModelScaler`.
#[derive(Clone, Debug, PartialEq)]
pub struct ModelScaler {
    /// `apply` (default true).
    pub apply: bool,
    /// `scaling_order`: `measurements` and `manualScale`, in order.
    pub scaling_order: Vec<String>,
    /// The measurement set.
    pub measurements: Vec<ScaleMeasurement>,
    /// The manual scale set.
    pub manual: Vec<ManualScale>,
    /// `marker_file` as written.
    pub marker_file: Option<String>,
    /// `time_range` (s) over which marker-pair distances are averaged.
    pub time_range: Option<(Real, Real)>,
    /// `output_scale_file` as written.
    pub output_scale_file: Option<String>,
}

/// A `Measurement`: marker pairs whose distance ratio scales some bodies.
#[derive(Clone, Debug, PartialEq)]
pub struct ScaleMeasurement {
    /// Name.
    pub name: String,
    /// `apply` (default true).
    pub apply: bool,
    /// Marker pairs (marker names).
    pub pairs: Vec<[String; 2]>,
    /// Bodies scaled, each with its axes as written (`X Y Z`).
    pub bodies: Vec<(String, String)>,
}

/// A manual `Scale`.
#[derive(Clone, Debug, PartialEq)]
pub struct ManualScale {
    /// The body.
    pub segment: String,
    /// Per-axis factors.
    pub scales: [Real; 3],
    /// `apply` (default true).
    pub apply: bool,
}

/// `MarkerPlacer`.
#[derive(Clone, Debug, PartialEq)]
pub struct MarkerPlacer {
    /// `apply` (default true).
    pub apply: bool,
    /// Its IK marker tasks (weights of the static-pose solve).
    pub marker_tasks: Vec<MarkerTask>,
    /// Its IK coordinate tasks.
    pub coordinate_tasks: Vec<CoordinateTask>,
    /// `marker_file` as written.
    pub marker_file: Option<String>,
    /// `time_range` (s) over which marker positions are averaged.
    pub time_range: Option<(Real, Real)>,
    /// `output_model_file` as written.
    pub output_model_file: Option<String>,
    /// `max_marker_movement` (m); `None` when negative (no limit) or absent.
    pub max_marker_movement: Option<Real>,
}

/// A marker of an OpenSim marker-set file.
#[derive(Clone, Debug, PartialEq)]
pub struct SetMarker {
    /// Name.
    pub name: String,
    /// The body it is on (`body`, or the last part of `socket_parent_frame`).
    pub body: String,
    /// Location in the body frame (m).
    pub location: [Real; 3],
    /// `fixed`: kept in place by the marker placer (default false).
    pub fixed: bool,
}

/// Reads a Scale tool setup file.
///
/// # Errors
/// A [`SetupError`] naming the file, line and element.
pub fn read_scale_setup(path: &Path) -> Result<ScaleSetup, SetupError> {
    let p = path.display().to_string();
    let text = read_text(path, &p)?;
    let dir = path
        .parent()
        .map(Path::to_owned)
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or_else(|| PathBuf::from("."));
    parse_scale_setup(&text, &p, &dir)
}

fn string(n: Node<'_, '_>, tag: &str) -> Option<String> {
    xml::child(n, tag)
        .map(xml::text)
        .filter(|t| !t.is_empty() && t != "Unassigned")
}

fn range(
    r: &Reader<'_, '_>,
    n: Node<'_, '_>,
    el: &str,
) -> Result<Option<(Real, Real)>, SetupError> {
    match xml::child(n, "time_range") {
        None => Ok(None),
        Some(t) => match xml::numbers(&xml::text(t)).as_deref() {
            Some([a, b]) => Ok(Some((*a, *b))),
            _ => Err(r.bad(t, &format!("{el} › time_range"), "2 numbers")),
        },
    }
}

/// The `objects` children of the set element `tag` below `n`.
fn objects<'a, 'i: 'a>(n: Node<'a, 'i>, tag: &str) -> Vec<Node<'a, 'i>> {
    xml::child(n, tag)
        .and_then(|s| xml::child(s, "objects"))
        .map(|o| xml::elements(o).collect())
        .unwrap_or_default()
}

/// Parses setup text; `path` names it in messages, `dir` resolves relative paths.
///
/// # Errors
/// A [`SetupError`] naming the file, line and element.
pub fn parse_scale_setup(text: &str, path: &str, dir: &Path) -> Result<ScaleSetup, SetupError> {
    let parsed = parse(text, path)?;
    let doc = &parsed.doc;
    let mut warnings = Vec::new();
    if let Some(line) = parsed.ignored_trailer {
        warnings.push(format!(
            "{path}:{line}: text after the root element ignored (as OpenSim does)"
        ));
    }
    let root = doc.root_element();
    let tool = if root.tag_name().name() == "ScaleTool" {
        Some(root)
    } else if root.tag_name().name() == "OpenSimDocument" {
        xml::child(root, "ScaleTool")
    } else {
        None
    }
    .ok_or_else(|| SetupError::NotASetup {
        path: path.to_owned(),
        expected: "ScaleTool setup",
        found: root.tag_name().name().to_owned(),
    })?;
    let r = Reader { path, doc };
    let height = r.opt_number(tool, "height", "height")?.map(|h| {
        if h > 10.0 {
            h * 1e-3
        } else {
            warnings.push(format!(
                "{path}: height {h} read as metres (the Scale tool writes millimetres)"
            ));
            h
        }
    });
    let gmm = xml::child(tool, "GenericModelMaker");
    let scaler = match xml::child(tool, "ModelScaler") {
        None => None,
        Some(ms) => {
            let mut measurements = Vec::new();
            for m in objects(ms, "MeasurementSet") {
                if m.tag_name().name() != "Measurement" {
                    continue;
                }
                let name = xml::name_of(m).to_owned();
                let el = format!("Measurement {name:?}");
                let mut pairs = Vec::new();
                for p in objects(m, "MarkerPairSet") {
                    let text = xml::child(p, "markers").map(xml::text).unwrap_or_default();
                    match text.split_whitespace().collect::<Vec<_>>().as_slice() {
                        [a, b] => pairs.push([(*a).to_owned(), (*b).to_owned()]),
                        _ => {
                            return Err(r.bad(
                                p,
                                &format!("{el} › MarkerPair"),
                                "two marker names",
                            ));
                        }
                    }
                }
                let bodies = objects(m, "BodyScaleSet")
                    .into_iter()
                    .map(|b| {
                        (
                            xml::name_of(b).to_owned(),
                            xml::child(b, "axes")
                                .map(xml::text)
                                .unwrap_or_else(|| "X Y Z".into()),
                        )
                    })
                    .collect();
                measurements.push(ScaleMeasurement {
                    apply: r
                        .opt_bool(m, "apply", &format!("{el} › apply"))?
                        .unwrap_or(true),
                    name,
                    pairs,
                    bodies,
                });
            }
            let mut manual = Vec::new();
            for s in objects(ms, "ScaleSet") {
                let segment = xml::child(s, "segment").map(xml::text).unwrap_or_default();
                let el = format!("Scale {segment:?}");
                let scales = match xml::child(s, "scales").map(|n| (n, xml::numbers(&xml::text(n))))
                {
                    Some((_, Some(v))) if v.len() == 3 => [v[0], v[1], v[2]],
                    Some((n, _)) => return Err(r.bad(n, &format!("{el} › scales"), "3 numbers")),
                    None => return Err(r.bad(s, &el, "a <scales> element")),
                };
                manual.push(ManualScale {
                    apply: r
                        .opt_bool(s, "apply", &format!("{el} › apply"))?
                        .unwrap_or(true),
                    segment,
                    scales,
                });
            }
            Some(ModelScaler {
                apply: r
                    .opt_bool(ms, "apply", "ModelScaler › apply")?
                    .unwrap_or(true),
                scaling_order: xml::child(ms, "scaling_order")
                    .map(xml::text)
                    .unwrap_or_default()
                    .split_whitespace()
                    .map(str::to_owned)
                    .collect(),
                measurements,
                manual,
                marker_file: string(ms, "marker_file"),
                time_range: range(&r, ms, "ModelScaler")?,
                output_scale_file: string(ms, "output_scale_file"),
            })
        }
    };
    let placer = match xml::child(tool, "MarkerPlacer") {
        None => None,
        Some(mp) => {
            let (marker_tasks, coordinate_tasks) = match xml::child(mp, "IKTaskSet") {
                Some(ts) => {
                    let (m, c, w) = r.tasks(ts)?;
                    warnings.extend(w);
                    (m, c)
                }
                None => (Vec::new(), Vec::new()),
            };
            Some(MarkerPlacer {
                apply: r
                    .opt_bool(mp, "apply", "MarkerPlacer › apply")?
                    .unwrap_or(true),
                marker_tasks,
                coordinate_tasks,
                marker_file: string(mp, "marker_file"),
                time_range: range(&r, mp, "MarkerPlacer")?,
                output_model_file: string(mp, "output_model_file"),
                max_marker_movement: r
                    .opt_number(
                        mp,
                        "max_marker_movement",
                        "MarkerPlacer › max_marker_movement",
                    )?
                    .filter(|v| *v >= 0.0),
            })
        }
    };
    Ok(ScaleSetup {
        name: xml::name_of(tool).to_owned(),
        mass: r.opt_number(tool, "mass", "mass")?,
        height,
        model_file: gmm.and_then(|g| string(g, "model_file")),
        marker_set_file: gmm.and_then(|g| string(g, "marker_set_file")),
        scaler,
        placer,
        dir: dir.to_owned(),
        warnings,
    })
}

/// Reads an OpenSim marker-set file (root `<MarkerSet>`, or inside `<OpenSimDocument>`).
///
/// ```
/// use anatomik::io::opensim_scale::parse_marker_set;
/// let text = r#"<OpenSimDocument><MarkerSet><objects>
///   <Marker name="R.ASIS"><body>pelvis</body><location>0.01 0.02 0.13</location><fixed>false</fixed></Marker>
///   <Marker name="L.Heel"><socket_parent_frame>/bodyset/calcn_l</socket_parent_frame><location>0 0 0</location></Marker>
/// </objects></MarkerSet></OpenSimDocument>"#;
/// let m = parse_marker_set(text, "markers.xml")?;
/// assert_eq!((m[0].body.as_str(), m[0].location[2], m[0].fixed), ("pelvis", 0.13, false));
/// assert_eq!(m[1].body, "calcn_l");
/// # Ok::<(), anatomik::io::opensim_setup::SetupError>(())
/// ```
///
/// # Errors
/// A [`SetupError`] naming the file, line and element.
pub fn read_marker_set(path: &Path) -> Result<Vec<SetMarker>, SetupError> {
    let p = path.display().to_string();
    parse_marker_set(&read_text(path, &p)?, &p)
}

/// Parses marker-set text (see [`read_marker_set`]).
///
/// # Errors
/// A [`SetupError`] naming the file, line and element.
pub fn parse_marker_set(text: &str, path: &str) -> Result<Vec<SetMarker>, SetupError> {
    let parsed = parse(text, path)?;
    let doc = &parsed.doc;
    let root = doc.root_element();
    let set = if root.tag_name().name() == "MarkerSet" {
        Some(root)
    } else {
        xml::child(root, "MarkerSet")
    }
    .ok_or_else(|| SetupError::NotASetup {
        path: path.to_owned(),
        expected: "MarkerSet",
        found: root.tag_name().name().to_owned(),
    })?;
    let r = Reader { path, doc };
    let mut out = Vec::new();
    for m in xml::child(set, "objects")
        .map(|o| xml::children(o, "Marker").collect::<Vec<_>>())
        .unwrap_or_default()
    {
        let name = xml::name_of(m).to_owned();
        let el = format!("Marker {name:?}");
        let body = xml::child(m, "body")
            .or_else(|| xml::child(m, "socket_parent_frame"))
            .map(xml::text)
            .map(|b| b.rsplit('/').next().unwrap_or_default().to_owned())
            .filter(|b| !b.is_empty())
            .ok_or_else(|| r.bad(m, &el, "a <body> or <socket_parent_frame>"))?;
        let location = match xml::child(m, "location").map(|n| (n, xml::numbers(&xml::text(n)))) {
            Some((_, Some(v))) if v.len() == 3 => [v[0], v[1], v[2]],
            Some((n, _)) => return Err(r.bad(n, &format!("{el} › location"), "3 numbers")),
            None => [0.0; 3],
        };
        out.push(SetMarker {
            fixed: r
                .opt_bool(m, "fixed", &format!("{el} › fixed"))?
                .unwrap_or(false),
            name,
            body,
            location,
        });
    }
    Ok(out)
}
