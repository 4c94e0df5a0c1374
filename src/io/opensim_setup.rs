//! OpenSim inverse-kinematics setup files (`InverseKinematicsTool` XML) and their task sets.
//!
//! [`read_ik_setup`] reads the tool's settings and its `IKTaskSet`, which is either inline or
//! a reference `<IKTaskSet file="tasks.xml"/>` resolved relative to the setup file's folder
//! (as OpenSim does). Values keep OpenSim's units: a coordinate task's `manual_value` is in the
//! coordinate's internal unit (radians or metres), weights are relative. Settings that the file
//! does not give are `None`; OpenSim's defaults are `accuracy` 1e-5 and `constraint_weight` ∞.
//!
//! Also accepted: OpenSim 2.x `<IKTool>` setups, read as OpenSim 4.x converts them (the
//! settings of the first `IKTrial` of its `IKTrialSet`; `constraint_weight` 20 and `accuracy`
//! 1e-5, the values the conversion writes), OpenSim 2.x's misspelt root
//! `InverseKinemtaticsTool`, and text after the root element (opensim-core's `gait2354_IK_Tasks.xml` ends with a stray `</OpenSimDocument>`),
//! with a warning.
//!
//! # Example
//!
//! ```
//! use anatomik::io::opensim_setup::{parse_ik_setup, CoordinateValue};
//! let text = r#"<OpenSimDocument Version="30000"><InverseKinematicsTool name="s01">
//!   <model_file>subject01_simbody.osim</model_file>
//!   <time_range> 0.4 1.6</time_range>
//!   <IKTaskSet><objects>
//!     <IKMarkerTask name="R.ASIS"><apply>true</apply><weight>10</weight></IKMarkerTask>
//!     <IKCoordinateTask name="mtp_angle_r"><apply>true</apply><weight>1000</weight>
//!       <value_type>manual_value</value_type><value>0.1</value></IKCoordinateTask>
//!   </objects></IKTaskSet>
//! </InverseKinematicsTool></OpenSimDocument>"#;
//! let setup = parse_ik_setup(text, "setup.xml", std::path::Path::new("."))?;
//! assert_eq!(setup.time_range, Some((0.4, 1.6)));
//! assert_eq!(setup.marker_tasks[0].weight, 10.0);
//! assert_eq!(setup.coordinate_tasks[0].value, CoordinateValue::ManualValue(0.1));
//! # Ok::<(), anatomik::io::opensim_setup::SetupError>(())
//! ```

use std::path::{Path, PathBuf};

use roxmltree::Node;

use crate::io::xml;
use crate::limits::MAX_TEXT_FILE_BYTES;
use crate::math::Real;

/// An OpenSim IK setup: the tool's settings and its tasks.
#[derive(Clone, Debug, PartialEq)]
pub struct IkSetup {
    /// The tool's `name` attribute (the trial name).
    pub name: String,
    /// `model_file` as written (relative to [`IkSetup::dir`] unless absolute).
    pub model_file: Option<String>,
    /// `marker_file` as written.
    pub marker_file: Option<String>,
    /// `coordinate_file` as written (for `from_file` coordinate tasks).
    pub coordinate_file: Option<String>,
    /// `output_motion_file` as written.
    pub output_motion_file: Option<String>,
    /// `time_range` (s).
    pub time_range: Option<(Real, Real)>,
    /// `accuracy` (OpenSim's default 1e-5 when `None`).
    pub accuracy: Option<Real>,
    /// `constraint_weight` (may be infinite; OpenSim's default ∞ when `None`).
    pub constraint_weight: Option<Real>,
    /// `report_errors`.
    pub report_errors: Option<bool>,
    /// `report_marker_locations`.
    pub report_marker_locations: Option<bool>,
    /// Marker tasks, in file order.
    pub marker_tasks: Vec<MarkerTask>,
    /// Coordinate tasks, in file order.
    pub coordinate_tasks: Vec<CoordinateTask>,
    /// The task-set file when the setup refers to one (`<IKTaskSet file="…"/>`), resolved.
    pub task_set_file: Option<PathBuf>,
    /// The folder relative paths are resolved against (the setup file's folder).
    pub dir: PathBuf,
    /// What the reader worked around (trailing text, duplicate tasks, unknown tasks).
    pub warnings: Vec<String>,
}

impl IkSetup {
    /// A path from the setup (`model_file`, `marker_file`, …) resolved against [`IkSetup::dir`].
    ///
    /// ```
    /// # use anatomik::io::opensim_setup::parse_ik_setup;
    /// let s = parse_ik_setup("<InverseKinematicsTool><model_file>m.osim</model_file></InverseKinematicsTool>",
    ///                        "s.xml", std::path::Path::new("/data/trial"))?;
    /// assert_eq!(s.resolve(s.model_file.as_deref().unwrap()), std::path::Path::new("/data/trial/m.osim"));
    /// # Ok::<(), anatomik::io::opensim_setup::SetupError>(())
    /// ```
    pub fn resolve(&self, file: &str) -> PathBuf {
        let p = Path::new(file);
        if p.is_absolute() {
            p.to_owned()
        } else {
            self.dir.join(p)
        }
    }
}

/// An `IKMarkerTask`.
#[derive(Clone, Debug, PartialEq)]
pub struct MarkerTask {
    /// Marker name (matched to the model and the marker file).
    pub name: String,
    /// Whether the task is used (OpenSim's default true).
    pub apply: bool,
    /// Relative weight (default 1).
    pub weight: Real,
}

/// Where a coordinate task's target comes from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CoordinateValue {
    /// The coordinate's default value in the model (`default_value`, OpenSim's default).
    DefaultValue,
    /// A fixed target (`manual_value`), in the coordinate's internal unit (rad or m).
    ManualValue(Real),
    /// The coordinate's column in the setup's `coordinate_file` (`from_file`).
    FromFile,
}

/// An `IKCoordinateTask`.
#[derive(Clone, Debug, PartialEq)]
pub struct CoordinateTask {
    /// Coordinate name.
    pub name: String,
    /// Whether the task is used (default true).
    pub apply: bool,
    /// Weight (default 1; in rad⁻² or m⁻² relative to the marker term, see `anchors.md` §1.1).
    pub weight: Real,
    /// The target.
    pub value: CoordinateValue,
}

/// Why a setup (or its task file) could not be read. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    /// A file could not be read.
    #[error("{path}: cannot read: {source}")]
    Io {
        /// File.
        path: String,
        /// Cause.
        #[source]
        source: std::io::Error,
    },
    /// Well-formed XML whose entity references would expand to more text than
    /// [`MAX_XML_ENTITY_EXPANSION`](crate::limits::MAX_XML_ENTITY_EXPANSION) allows: refused
    /// before expansion. The place is the entity's declaration.
    #[error("{path}:{line}:{column}: {message}")]
    XmlEntities {
        /// File.
        path: String,
        /// Line of the entity's declaration (1-based).
        line: u32,
        /// Column (1-based).
        column: u32,
        /// What the entities would expand to, and the limit.
        message: String,
    },
    /// Not well-formed XML.
    #[error("{path}:{line}:{column}: not well-formed XML: {message}")]
    Xml {
        /// File.
        path: String,
        /// Line.
        line: u32,
        /// Column.
        column: u32,
        /// The parser's message.
        message: String,
    },
    /// Well-formed XML that is not an IK setup (or task set).
    #[error("{path}: not an OpenSim {expected}: the root element is <{found}>")]
    NotASetup {
        /// File.
        path: String,
        /// What was expected.
        expected: &'static str,
        /// The element found.
        found: String,
    },
    /// A value that should be a number or a boolean is not.
    #[error("{path}:{line}: {element}: {text:?} is not {expected}")]
    BadValue {
        /// File.
        path: String,
        /// Line.
        line: u32,
        /// Where.
        element: String,
        /// As written.
        text: String,
        /// What was expected.
        expected: &'static str,
    },
    /// The referenced task-set file cannot be read.
    #[error("{path}:{line}: IKTaskSet: cannot read the task file {file}: {source}")]
    TaskFile {
        /// The setup file.
        path: String,
        /// Line of the `IKTaskSet` element.
        line: u32,
        /// The resolved task file.
        file: String,
        /// Cause.
        #[source]
        source: std::io::Error,
    },
}

/// Reads an IK setup file, and its task-set file when it refers to one.
///
/// ```no_run
/// let setup = anatomik::io::opensim_setup::read_ik_setup("subject01_Setup_IK.xml".as_ref())?;
/// let model = setup.resolve(setup.model_file.as_deref().unwrap_or("model.osim"));
/// let applied = setup.marker_tasks.iter().filter(|t| t.apply).count();
/// # Ok::<(), anatomik::io::opensim_setup::SetupError>(())
/// ```
///
/// # Errors
/// A [`SetupError`] naming the file (the setup or the task file), line and element.
pub fn read_ik_setup(path: &Path) -> Result<IkSetup, SetupError> {
    let p = path.display().to_string();
    let text = read_text(path, &p)?;
    let dir = path
        .parent()
        .map(Path::to_owned)
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or_else(|| PathBuf::from("."));
    parse_ik_setup(&text, &p, &dir)
}

pub(crate) fn read_text(path: &Path, p: &str) -> Result<String, SetupError> {
    let bytes = crate::limits::read_bounded(path, MAX_TEXT_FILE_BYTES, "an OpenSim IK setup")
        .map_err(|source| SetupError::Io {
            path: p.to_owned(),
            source,
        })?;
    Ok(String::from_utf8_lossy(&bytes).into_owned())
}

/// Parses setup text; `path` names it in messages and `dir` resolves a referenced task file.
///
/// # Errors
/// A [`SetupError`] naming the file, line and element.
pub fn parse_ik_setup(text: &str, path: &str, dir: &Path) -> Result<IkSetup, SetupError> {
    let parsed = parse(text, path)?;
    let doc = &parsed.doc;
    let mut warnings = Vec::new();
    if let Some(line) = parsed.ignored_trailer {
        warnings.push(format!(
            "{path}:{line}: text after the root element ignored (as OpenSim does)"
        ));
    }
    let root = doc.root_element();
    let is_tool = |n: Node<'_, '_>| {
        matches!(
            n.tag_name().name(),
            "InverseKinematicsTool" | "InverseKinemtaticsTool" | "IKTool"
        )
    };
    let tool = if is_tool(root) {
        root
    } else if root.tag_name().name() == "OpenSimDocument" {
        xml::elements(root)
            .find(|n| is_tool(*n))
            .ok_or_else(|| SetupError::NotASetup {
                path: path.to_owned(),
                expected: "InverseKinematicsTool setup",
                found: xml::elements(root)
                    .next()
                    .map_or("OpenSimDocument".into(), |n| n.tag_name().name().to_owned()),
            })?
    } else {
        return Err(SetupError::NotASetup {
            path: path.to_owned(),
            expected: "InverseKinematicsTool setup",
            found: root.tag_name().name().to_owned(),
        });
    };
    if tool.tag_name().name() == "InverseKinemtaticsTool" {
        warnings.push(format!(
            "{path}: root <InverseKinemtaticsTool> (OpenSim 2.x spelling) read as InverseKinematicsTool"
        ));
    }
    let r = Reader { path, doc };
    // OpenSim 2.x <IKTool>: the trial settings live in the first IKTrial of its IKTrialSet.
    let legacy = tool.tag_name().name() == "IKTool";
    let trial = if legacy {
        Some(legacy_trial(tool, path, doc, &mut warnings)?)
    } else {
        None
    };
    // A trial setting: the IKTrial's when it has it (2.x), else the tool's.
    let setting = |tag: &str| {
        trial
            .and_then(|t| xml::child(t, tag))
            .or_else(|| xml::child(tool, tag))
    };
    let string = |tag: &str| setting(tag).map(xml::text).filter(|t| !t.is_empty());
    let time_range = match setting("time_range") {
        None => None,
        Some(n) => match xml::numbers(&xml::text(n)).as_deref() {
            Some([a, b]) => Some((*a, *b)),
            _ => return Err(r.bad(n, "time_range", "2 numbers")),
        },
    };
    let constraint_weight = match xml::child(tool, "constraint_weight") {
        None => legacy.then_some(LEGACY_CONSTRAINT_WEIGHT),
        Some(n) => {
            let t = xml::text(n);
            match t.parse::<Real>() {
                Ok(v) if !v.is_nan() && v >= 0.0 => Some(v),
                _ => return Err(r.bad(n, "constraint_weight", "a non-negative number or Inf")),
            }
        }
    };
    let accuracy = match r.opt_number(tool, "accuracy", "accuracy")? {
        None if legacy => Some(LEGACY_ACCURACY),
        a => a,
    };
    let mut setup = IkSetup {
        name: xml::name_of(tool).to_owned(),
        model_file: string("model_file"),
        marker_file: string("marker_file"),
        coordinate_file: string("coordinate_file"),
        output_motion_file: string("output_motion_file"),
        time_range,
        accuracy,
        constraint_weight,
        report_errors: r.opt_bool(tool, "report_errors", "report_errors")?,
        report_marker_locations: r.opt_bool(
            tool,
            "report_marker_locations",
            "report_marker_locations",
        )?,
        marker_tasks: Vec::new(),
        coordinate_tasks: Vec::new(),
        task_set_file: None,
        dir: dir.to_owned(),
        warnings,
    };
    if let Some(ts) = xml::child(tool, "IKTaskSet") {
        match ts
            .attribute("file")
            .map(str::trim)
            .filter(|f| !f.is_empty())
        {
            Some(f) => {
                let file = setup.resolve(f);
                let fp = file.display().to_string();
                let text =
                    crate::limits::read_bounded(&file, MAX_TEXT_FILE_BYTES, "an IK task set")
                        .map_err(|source| SetupError::TaskFile {
                            path: path.to_owned(),
                            line: xml::line(doc, ts),
                            file: fp.clone(),
                            source,
                        })?;
                let text = String::from_utf8_lossy(&text);
                let (m, c, w) = parse_ik_task_set(&text, &fp)?;
                setup.marker_tasks = m;
                setup.coordinate_tasks = c;
                setup.warnings.extend(w);
                setup.task_set_file = Some(file);
            }
            None => {
                let (m, c, w) = r.tasks(ts)?;
                setup.marker_tasks = m;
                setup.coordinate_tasks = c;
                setup.warnings.extend(w);
            }
        }
    }
    Ok(setup)
}

/// What OpenSim 4.x gives a 2.x `<IKTool>` setup when it converts it (`InverseKinematicsTool::
/// updateFromXMLNode`): `constraint_weight` 20 and `accuracy` 1e-5. Checked against OpenSim 4.6
/// (`tests/opensim_oracle.rs`).
pub const LEGACY_CONSTRAINT_WEIGHT: Real = 20.0;
/// See [`LEGACY_CONSTRAINT_WEIGHT`].
pub const LEGACY_ACCURACY: Real = 1e-5;

/// The first `IKTrial` of a 2.x `<IKTool>`'s `IKTrialSet`, the one OpenSim 4.x converts (the
/// others are dropped, with a warning); an error when there is none, as in OpenSim.
fn legacy_trial<'a, 'i>(
    tool: Node<'a, 'i>,
    path: &str,
    doc: &roxmltree::Document<'i>,
    warnings: &mut Vec<String>,
) -> Result<Node<'a, 'i>, SetupError> {
    let missing = |what: &str| SetupError::BadValue {
        path: path.to_owned(),
        line: xml::line(doc, tool),
        element: "IKTool".into(),
        text: String::new(),
        expected: if what == "set" {
            "an <IKTrialSet> (an OpenSim 2.x IKTool setup keeps its trial there)"
        } else {
            "an <IKTrial> in its <IKTrialSet>"
        },
    };
    let set = xml::child(tool, "IKTrialSet").ok_or_else(|| missing("set"))?;
    let trials: Vec<Node<'a, 'i>> = xml::child(set, "objects")
        .map(|o| xml::children(o, "IKTrial").collect())
        .unwrap_or_default();
    let first = *trials.first().ok_or_else(|| missing("trial"))?;
    warnings.push(format!(
        "{path}: OpenSim 2.x <IKTool> read as OpenSim 4.x converts it: the settings of IKTrial {:?}, constraint_weight {LEGACY_CONSTRAINT_WEIGHT} and accuracy {LEGACY_ACCURACY} unless the tool gives them",
        xml::name_of(first)
    ));
    if trials.len() > 1 {
        warnings.push(format!(
            "{path}:{}: {} more IKTrials ignored (OpenSim 4.x keeps the first): {}",
            xml::line(doc, trials[1]),
            trials.len() - 1,
            trials[1..]
                .iter()
                .map(|t| format!("{:?}", xml::name_of(*t)))
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    Ok(first)
}

/// Reads a stand-alone `IKTaskSet` file (root `<IKTaskSet>` or `<OpenSimDocument><IKTaskSet>`).
///
/// ```no_run
/// let (markers, coordinates, warnings) =
///     anatomik::io::opensim_setup::read_ik_task_set("gait2354_IK_Tasks.xml".as_ref())?;
/// # Ok::<(), anatomik::io::opensim_setup::SetupError>(())
/// ```
///
/// # Errors
/// A [`SetupError`] naming the file, line and element.
#[allow(clippy::type_complexity)]
pub fn read_ik_task_set(
    path: &Path,
) -> Result<(Vec<MarkerTask>, Vec<CoordinateTask>, Vec<String>), SetupError> {
    let p = path.display().to_string();
    parse_ik_task_set(&read_text(path, &p)?, &p)
}

#[allow(clippy::type_complexity)]
fn parse_ik_task_set(
    text: &str,
    path: &str,
) -> Result<(Vec<MarkerTask>, Vec<CoordinateTask>, Vec<String>), SetupError> {
    let parsed = parse(text, path)?;
    let root = parsed.doc.root_element();
    let ts = if root.tag_name().name() == "IKTaskSet" {
        Some(root)
    } else if root.tag_name().name() == "OpenSimDocument" {
        xml::child(root, "IKTaskSet")
    } else {
        None
    }
    .ok_or_else(|| SetupError::NotASetup {
        path: path.to_owned(),
        expected: "IKTaskSet",
        found: root.tag_name().name().to_owned(),
    })?;
    let r = Reader {
        path,
        doc: &parsed.doc,
    };
    let (m, c, mut w) = r.tasks(ts)?;
    if let Some(line) = parsed.ignored_trailer {
        w.insert(
            0,
            format!("{path}:{line}: text after the root element ignored (as OpenSim does)"),
        );
    }
    Ok((m, c, w))
}

pub(crate) fn parse<'a>(text: &'a str, path: &str) -> Result<xml::Parsed<'a>, SetupError> {
    xml::parse(text).map_err(|e| {
        let path = path.to_owned();
        let (line, column, message) = (e.line, e.column, e.message);
        if e.amplification {
            SetupError::XmlEntities {
                path,
                line,
                column,
                message,
            }
        } else {
            SetupError::Xml {
                path,
                line,
                column,
                message,
            }
        }
    })
}

/// Reads values out of a parsed setup, naming the file and line in its errors (shared with
/// [`opensim_scale`](super::opensim_scale)).
pub(crate) struct Reader<'a, 'i> {
    pub(crate) path: &'a str,
    pub(crate) doc: &'a roxmltree::Document<'i>,
}

impl Reader<'_, '_> {
    pub(crate) fn bad(&self, n: Node<'_, '_>, element: &str, expected: &'static str) -> SetupError {
        SetupError::BadValue {
            path: self.path.to_owned(),
            line: xml::line(self.doc, n),
            element: element.to_owned(),
            text: xml::text(n),
            expected,
        }
    }

    pub(crate) fn opt_number(
        &self,
        n: Node<'_, '_>,
        tag: &str,
        el: &str,
    ) -> Result<Option<Real>, SetupError> {
        match xml::child(n, tag) {
            None => Ok(None),
            Some(c) if xml::text(c).is_empty() => Ok(None),
            Some(c) => xml::number(&xml::text(c))
                .map(Some)
                .ok_or_else(|| self.bad(c, el, "a finite number")),
        }
    }

    pub(crate) fn opt_bool(
        &self,
        n: Node<'_, '_>,
        tag: &str,
        el: &str,
    ) -> Result<Option<bool>, SetupError> {
        match xml::child(n, tag) {
            None => Ok(None),
            Some(c) if xml::text(c).is_empty() => Ok(None),
            Some(c) => xml::boolean(&xml::text(c))
                .map(Some)
                .ok_or_else(|| self.bad(c, el, "true or false")),
        }
    }

    #[allow(clippy::type_complexity)]
    pub(crate) fn tasks(
        &self,
        ts: Node<'_, '_>,
    ) -> Result<(Vec<MarkerTask>, Vec<CoordinateTask>, Vec<String>), SetupError> {
        let mut markers: Vec<MarkerTask> = Vec::new();
        let mut coords: Vec<CoordinateTask> = Vec::new();
        let mut warnings = Vec::new();
        let Some(objs) = xml::child(ts, "objects") else {
            return Ok((markers, coords, warnings));
        };
        for t in xml::elements(objs) {
            let kind = t.tag_name().name();
            let name = xml::name_of(t).to_owned();
            let el = format!("{kind} {name:?}");
            let line = xml::line(self.doc, t);
            let apply = self
                .opt_bool(t, "apply", &format!("{el} › apply"))?
                .unwrap_or(true);
            let weight = self
                .opt_number(t, "weight", &format!("{el} › weight"))?
                .unwrap_or(1.0);
            if weight < 0.0 {
                return Err(self.bad(
                    xml::child(t, "weight").unwrap_or(t),
                    &format!("{el} › weight"),
                    "a non-negative number",
                ));
            }
            match kind {
                "IKMarkerTask" => {
                    if markers.iter().any(|m| m.name == name) {
                        warnings.push(format!("{}:{line}: duplicate {el}", self.path));
                    }
                    markers.push(MarkerTask {
                        name,
                        apply,
                        weight,
                    });
                }
                "IKCoordinateTask" => {
                    let vt = xml::child(t, "value_type")
                        .map(xml::text)
                        .unwrap_or_default();
                    let value = match vt.as_str() {
                        "" | "default_value" => CoordinateValue::DefaultValue,
                        "manual_value" => CoordinateValue::ManualValue(
                            self.opt_number(t, "value", &format!("{el} › value"))?
                                .unwrap_or(0.0),
                        ),
                        "from_file" => CoordinateValue::FromFile,
                        _ => {
                            return Err(self.bad(
                                xml::child(t, "value_type").unwrap_or(t),
                                &format!("{el} › value_type"),
                                "default_value, manual_value or from_file",
                            ));
                        }
                    };
                    if coords.iter().any(|c| c.name == name) {
                        warnings.push(format!("{}:{line}: duplicate {el}", self.path));
                    }
                    coords.push(CoordinateTask {
                        name,
                        apply,
                        weight,
                        value,
                    });
                }
                other => warnings.push(format!(
                    "{}:{line}: unknown task <{other}> {name:?} ignored",
                    self.path
                )),
            }
        }
        Ok((markers, coords, warnings))
    }
}
