//! The model file format (TOML) and its validation into a [`Figure`].
//!
//! The schema is documented in `docs/model-format.md`; an example is
//! `datasets/models/hinge.toml`. Values are in the units of the file's `[units]` table
//! (default: degrees and metres) and are converted to SI and radians here, once.

use std::collections::{HashMap, HashSet};
use std::path::Path;

use nalgebra::{Translation3, Unit, UnitQuaternion};
use serde::{Deserialize, Serialize};

use super::figure::{CoordId, LinkId, MarkerId, MotionId};
use super::figure::{
    Coordinate, DependentCoordinate, Driver, ElevationSource, Figure, FigureParameters, Geometry,
    Joint, LabFrame, Link, Marker, Motion, MotionKind, Names, Quantity, Readout,
};
use super::{CouplingLaw, CubicSpline, HelicalError, HelicalStep, HelicalTable, SplineKind};
use crate::math::{
    DEG, Iso3, Mat3, Real, Screw, Vec3, rotation_from_euler_xyz_body, rotation_from_matrix,
};

/// A model file as written (TOML). Build a [`Figure`] with [`ModelFile::build`].
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ModelFile {
    /// Global figure parameters.
    pub figure: FigureSection,
    /// Units of every number in the file.
    #[serde(default)]
    pub units: UnitsSection,
    /// Links, each with the joint that carries it.
    #[serde(default, rename = "link")]
    pub links: Vec<LinkSection>,
    /// Markers.
    #[serde(default, rename = "marker")]
    pub markers: Vec<MarkerSection>,
}

/// `[figure]`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct FigureSection {
    /// Name.
    pub name: String,
    /// Free text.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub description: String,
    /// Standing height (length unit).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub height: Option<Real>,
    /// Body mass (kg).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mass: Option<Real>,
    /// The figure frame in the world.
    #[serde(default, skip_serializing_if = "FrameSpec::is_identity")]
    pub world: FrameSpec,
    /// The frame the world is written in: `"y-up"` (default; trials are rotated into it by their
    /// up axis) or `"as-recorded"` (the trials' lab frame, as biorbd models are written).
    #[serde(default, skip_serializing_if = "is_y_up")]
    pub lab_frame: LabFrame,
}

fn is_y_up(f: &LabFrame) -> bool {
    *f == LabFrame::YUp
}

/// Angle unit of a model file.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq, Eq, Default)]
pub enum AngleUnit {
    /// Degrees (default).
    #[default]
    #[serde(rename = "deg")]
    Degrees,
    /// Radians.
    #[serde(rename = "rad")]
    Radians,
}

/// Length unit of a model file.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq, Eq, Default)]
pub enum FileLength {
    /// Metres (default).
    #[default]
    #[serde(rename = "m")]
    Metres,
    /// Millimetres.
    #[serde(rename = "mm")]
    Millimetres,
}

/// `[units]`.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(deny_unknown_fields)]
pub struct UnitsSection {
    /// Angles: `"deg"` or `"rad"`.
    #[serde(default)]
    pub angle: AngleUnit,
    /// Lengths: `"m"` or `"mm"`.
    #[serde(default)]
    pub length: FileLength,
}

impl UnitsSection {
    fn angle(&self) -> Real {
        match self.angle {
            AngleUnit::Degrees => DEG,
            AngleUnit::Radians => 1.0,
        }
    }
    fn length(&self) -> Real {
        match self.length {
            FileLength::Metres => 1.0,
            FileLength::Millimetres => 1e-3,
        }
    }
    fn of(&self, q: Quantity) -> Real {
        match q {
            Quantity::Angle => self.angle(),
            Quantity::Length => self.length(),
        }
    }
}

/// A rigid frame: translation plus either a rotation matrix (row-major) or body-fixed XYZ
/// Euler angles (angle unit).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct FrameSpec {
    /// Origin (length unit).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub translation: Option<[Real; 3]>,
    /// Rotation matrix, rows.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rotation: Option<[[Real; 3]; 3]>,
    /// Body-fixed X-Y-Z Euler angles (OpenSim's offset-frame convention).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub euler_xyz: Option<[Real; 3]>,
}

impl FrameSpec {
    fn is_identity(&self) -> bool {
        self.translation.is_none() && self.rotation.is_none() && self.euler_xyz.is_none()
    }
}

/// `[[link]]`: a link and the joint that carries it.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LinkSection {
    /// Link name.
    pub name: String,
    /// Parent link; absent for a root (attached to the figure frame).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub parent: Option<String>,
    /// The joint.
    pub joint: JointSection,
}

/// `[link.joint]`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct JointSection {
    /// Joint name.
    pub name: String,
    /// The joint frame in the parent link (`parent_from_joint`).
    #[serde(default, skip_serializing_if = "FrameSpec::is_identity")]
    pub frame: FrameSpec,
    /// The child link frame in the joint's moved frame (`joint_from_child`).
    #[serde(default, skip_serializing_if = "FrameSpec::is_identity")]
    pub child_frame: FrameSpec,
    /// Primary coordinates declared by this joint.
    #[serde(default, rename = "coordinate")]
    pub coordinates: Vec<CoordinateSection>,
    /// Motions in order of application.
    #[serde(default, rename = "motion")]
    pub motions: Vec<MotionSection>,
    /// Joint-coordinate-system readout (reported with the secondary motions).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub readout: Option<ReadoutSpec>,
}

/// `[link.joint.readout]`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ReadoutSpec {
    /// Three Cardan rotations, in order, about mutually orthogonal axes.
    pub rotations: Vec<NamedAxis>,
    /// Translation components.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub translations: Vec<NamedAxis>,
    /// Decompose the link's orientation relative to this link instead of the joint's own
    /// motion (axes then in the reference link's frame; no translations).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub relative_to: Option<String>,
    /// Also report the angle through which the decomposed rotation tilts this axis (a
    /// humerus's elevation from the trunk's vertical).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub elevation: Option<NamedAxis>,
}

/// `{ name = "..", axis = [..] }`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct NamedAxis {
    /// Name of the reported value.
    pub name: String,
    /// Axis in the joint frame.
    pub axis: [Real; 3],
}

/// `[[link.joint.coordinate]]`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CoordinateSection {
    /// Unique name.
    pub name: String,
    /// `"angle"` (default) or `"length"`.
    #[serde(default = "angle_quantity")]
    pub quantity: Quantity,
    /// Bounds `[lower, upper]`; absent = unbounded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range: Option<[Real; 2]>,
    /// Default value; absent = 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub default: Option<Real>,
    /// Locked coordinates stay at their default.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub locked: bool,
    /// The range policy: whether IK and calibration enforce the range as bounds (default
    /// true; OpenSim's `clamped`). An unclamped range is advisory
    /// ([`Coordinate::bounds`](crate::model::Coordinate::bounds)).
    #[serde(default = "yes", skip_serializing_if = "is_true")]
    pub clamped: bool,
    /// Present: a coupled (dependent) coordinate, a function of another coordinate (OpenSim's
    /// `CoordinateCouplerConstraint`). It is not solved for: the motions it drives become
    /// secondary motions of that coordinate, and it is reported with the secondary values. Its
    /// `range` is then advisory and `default`, `locked` and `clamped` do not apply.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub coupled: Option<CoupledSpec>,
}

/// `coupled = { coordinate = "knee_angle_r", law = { linear = [1, 0] } }`: a dependent
/// coordinate's independent coordinate and law. The law takes the independent coordinate in
/// its unit (file units) and gives the dependent one in its own.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CoupledSpec {
    /// The independent coordinate (a primary coordinate, or another coupled one).
    pub coordinate: String,
    /// The law.
    pub law: CouplingSpec,
}

fn yes() -> bool {
    true
}
fn is_true(b: &bool) -> bool {
    *b
}

fn angle_quantity() -> Quantity {
    Quantity::Angle
}

/// `[[link.joint.motion]]`: exactly one of `rotation`, `translation`, `helical`, `spherical`,
/// `free`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct MotionSection {
    /// Name; defaults to the driving coordinate's name for a primary motion.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Rotation about a fixed (helical) axis.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rotation: Option<AxisSpec>,
    /// Translation along a fixed direction.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub translation: Option<AxisSpec>,
    /// Piecewise instantaneous helical axis.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub helical: Option<HelicalSpec>,
    /// Free rotation (rotation vector); needs three `coordinates`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spherical: Option<Empty>,
    /// Free 6-DOF motion: translations along the joint x, y, z, then a spherical rotation; needs
    /// six `coordinates` (tx, ty, tz, rx, ry, rz).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub free: Option<Empty>,
    /// The driving coordinate (scalar motions).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub coordinate: Option<String>,
    /// The driving coordinates (spherical: 3, free: 6).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub coordinates: Option<Vec<String>>,
    /// Coupling law; present = a secondary motion.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub coupling: Option<CouplingSpec>,
    /// Drive this secondary motion by the elevation of a spherical motion (instead of a
    /// `coordinate`); needs a `coupling` of the elevation (angle unit in).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub elevation: Option<ElevationSpec>,
    /// A structural secondary motion, left out of the reported secondary values.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub hidden: bool,
}

/// `elevation = { motion = "..", axis = [..] }`: the angle through which the spherical motion
/// `motion` tilts `axis` (given in the frame before that motion).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ElevationSpec {
    /// Name of a spherical motion.
    pub motion: String,
    /// The reference axis (normalised on load).
    pub axis: [Real; 3],
}

/// An empty table `{}`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct Empty {}

/// `{ axis = [..], point = [..], pitch = .. }`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AxisSpec {
    /// Direction (normalised on load, with a warning when not unit).
    pub axis: [Real; 3],
    /// A point on the axis (length unit); default origin. Rotation only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub point: Option<[Real; 3]>,
    /// Length unit per angle unit along the axis. Rotation only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pitch: Option<Real>,
}

/// `{ knots = [..], steps = [..] }`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct HelicalSpec {
    /// Coordinate values at the knots (angle unit), strictly increasing.
    pub knots: Vec<Real>,
    /// One step per knot interval.
    pub steps: Vec<StepSpec>,
    /// Pose at the first knot (default identity).
    #[serde(default, skip_serializing_if = "FrameSpec::is_identity")]
    pub base: FrameSpec,
}

/// One helical step.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct StepSpec {
    /// Axis direction.
    pub axis: [Real; 3],
    /// A point on the axis (length unit).
    pub point: [Real; 3],
    /// Screw angle over the full step (angle unit).
    pub angle: Real,
    /// Translation along the axis over the full step (length unit).
    #[serde(default)]
    pub slide: Real,
}

/// A coupling law: exactly one field.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct CouplingSpec {
    /// `[slope, intercept]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub linear: Option<[Real; 2]>,
    /// Coefficients in increasing powers.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub polynomial: Option<Vec<Real>>,
    /// A cubic spline through a table.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spline: Option<SplineSpec>,
    /// A constant.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub constant: Option<Real>,
}

/// `{ x = [..], y = [..], kind = "natural" | "fmm" }`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SplineSpec {
    /// Coordinate values (its unit).
    pub x: Vec<Real>,
    /// Motion values (the motion's unit).
    pub y: Vec<Real>,
    /// End conditions: `"natural"` (default) or `"fmm"` (OpenSim SimmSpline).
    #[serde(default = "natural", skip_serializing_if = "is_natural")]
    pub kind: String,
}

fn natural() -> String {
    "natural".into()
}
fn is_natural(s: &String) -> bool {
    s == "natural"
}

/// `[[marker]]`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MarkerSection {
    /// Unique name.
    pub name: String,
    /// The link it sits on.
    pub link: String,
    /// Position in the link frame (length unit).
    pub offset: [Real; 3],
    /// Keep the offset in calibration (bony landmark).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub fixed: bool,
}

/// Why a model file was rejected. Every variant names the file, the element and the reason.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The file could not be read.
    #[error("{path}: cannot read the model file: {source}")]
    Io {
        /// File.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// TOML syntax or schema error (with line and column).
    #[error("{path}: {message}")]
    Syntax {
        /// File.
        path: String,
        /// The parser's message, which includes the line and column.
        message: String,
    },
    /// Two elements of one kind share a name.
    #[error("{path}: duplicate {kind} name {name:?} (first at {first}, again at {second})")]
    DuplicateName {
        /// File.
        path: String,
        /// "link", "joint", "coordinate", "motion" or "marker".
        kind: &'static str,
        /// The name.
        name: String,
        /// Where it first appears.
        first: String,
        /// Where it appears again.
        second: String,
    },
    /// A link names a parent that does not exist.
    #[error("{path}: link {link:?}: parent {parent:?} is not a link of this model")]
    UnknownParent {
        /// File.
        path: String,
        /// The link.
        link: String,
        /// The missing parent.
        parent: String,
    },
    /// The parent relation has a cycle.
    #[error("{path}: the links form a cycle: {}", cycle.join(" → "))]
    Cycle {
        /// File.
        path: String,
        /// The links in the cycle, in order, the first repeated at the end.
        cycle: Vec<String>,
    },
    /// An axis of (nearly) zero length.
    #[error("{path}: {element}: the axis {axis:?} has zero length")]
    ZeroAxis {
        /// File.
        path: String,
        /// Where.
        element: String,
        /// The axis as written.
        axis: [Real; 3],
    },
    /// An axis far too long to be a direction (overflow, typo or garbage).
    #[error(
        "{path}: {element}: the axis {axis:?} has length {length:.3e}, outside 1e-9..1e9: not a direction (write a unit vector)"
    )]
    AxisLength {
        /// File.
        path: String,
        /// Where.
        element: String,
        /// The axis as written.
        axis: [Real; 3],
        /// Its length.
        length: Real,
    },
    /// Helical or spline knots that do not increase strictly.
    #[error("{path}: {element}: {reason}")]
    BadKnots {
        /// File.
        path: String,
        /// Where.
        element: String,
        /// What is wrong.
        reason: String,
    },
    /// A coordinate range reaches outside the helical table that it drives.
    #[error(
        "{path}: {element}: the range of coordinate {coordinate:?} [{lower}, {upper}] reaches outside the helical table's knots [{first}, {last}]"
    )]
    RangeOutsideTable {
        /// File.
        path: String,
        /// Where.
        element: String,
        /// The coordinate.
        coordinate: String,
        /// Its range (file units).
        lower: Real,
        /// Its range (file units).
        upper: Real,
        /// Table domain (file units).
        first: Real,
        /// Table domain (file units).
        last: Real,
    },
    /// A rotation matrix that is not a proper rotation.
    #[error(
        "{path}: {element}: the rotation matrix is not a proper rotation (det = {det:.6}, |RᵀR − I| = {ortho:.2e}){}",
        if *det < 0.0 { "; det < 0 is a reflection (mirror the axes instead)" } else { "" }
    )]
    NotARotation {
        /// File.
        path: String,
        /// Where.
        element: String,
        /// Its determinant.
        det: Real,
        /// Its orthonormality error.
        ortho: Real,
    },
    /// A motion or coupling names a coordinate that no joint declares.
    #[error("{path}: {element}: names coordinate {coordinate:?}, which no joint declares")]
    UnknownCoordinate {
        /// File.
        path: String,
        /// Where.
        element: String,
        /// The missing coordinate.
        coordinate: String,
    },
    /// A marker names a link that does not exist.
    #[error("{path}: marker {marker:?}: link {link:?} is not a link of this model")]
    UnknownLink {
        /// File.
        path: String,
        /// The marker.
        marker: String,
        /// The missing link.
        link: String,
    },
    /// Any other invalid element.
    #[error("{path}: {element}: {reason}")]
    Invalid {
        /// File.
        path: String,
        /// Where.
        element: String,
        /// What is wrong.
        reason: String,
    },
}

/// Something the loader repaired (e.g. normalised a non-unit axis).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ModelWarning {
    /// Where.
    pub element: String,
    /// What was done.
    pub message: String,
}

impl std::fmt::Display for ModelWarning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.element, self.message)
    }
}

/// A TOML error as `line L, column C: reason`, without the text of the offending line: the
/// file may be one a settings file pointed at (`markerset = "/etc/passwd"`), whose contents are
/// not ours to print.
pub(crate) fn toml_error_message(text: &str, e: &toml::de::Error) -> String {
    let reason = e.message().trim();
    let Some(span) = e.span() else {
        return reason.to_string();
    };
    let mut at = span.start.min(text.len());
    while !text.is_char_boundary(at) {
        at -= 1;
    }
    let before = &text[..at];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    // The key and table, when they are TOML bare keys: structure, never a value or free text of
    // a file that is not TOML at all.
    let bare = |k: &str| {
        let k = k.trim();
        (!k.is_empty()
            && k.len() <= 64
            && k.bytes()
                .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'_' | b'-' | b'.')))
        .then(|| k.to_string())
    };
    let this_line = text[at..].split('\n').next().unwrap_or("");
    let line_start = before.rsplit('\n').next().unwrap_or("");
    let key = format!("{line_start}{this_line}")
        .split_once('=')
        .and_then(|(k, _)| bare(k));
    let table = before.lines().rev().skip(1).find_map(|l| {
        let l = l.trim();
        l.strip_prefix('[')
            .and_then(|l| l.trim_start_matches('[').split(']').next())
            .filter(|_| !l.starts_with('#'))
            .and_then(bare)
    });
    let place = match (key, table) {
        (Some(k), Some(t)) => format!(" (key `{k}` in [{t}])"),
        (Some(k), None) => format!(" (key `{k}`)"),
        (None, Some(t)) => format!(" (in [{t}])"),
        (None, None) => String::new(),
    };
    format!("line {line}, column {column}{place}: {reason}")
}

impl ModelFile {
    /// Parses TOML text. `path` is used in messages only.
    ///
    /// # Errors
    /// [`ModelError::Syntax`] with the line and column.
    pub fn parse(text: &str, path: &str) -> Result<ModelFile, ModelError> {
        toml::from_str(text).map_err(|e| ModelError::Syntax {
            path: path.to_owned(),
            message: toml_error_message(text, &e),
        })
    }

    /// Reads and parses a file.
    ///
    /// # Errors
    /// [`ModelError::Io`] or [`ModelError::Syntax`].
    pub fn read(path: &Path) -> Result<ModelFile, ModelError> {
        let p = path.display().to_string();
        let text = crate::limits::read_text_bounded(
            path,
            crate::limits::MAX_TOML_FILE_BYTES,
            "a TOML model",
        )
        .map_err(|source| ModelError::Io {
            path: p.clone(),
            source,
        })?;
        ModelFile::parse(&text, &p)
    }

    /// Serialises to TOML.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("model files always serialise")
    }

    /// Validates and builds the figure. `path` is used in messages.
    ///
    /// # Errors
    /// A [`ModelError`] naming the file, the element and the reason.
    pub fn build(&self, path: &str) -> Result<(Figure, Vec<ModelWarning>), ModelError> {
        Builder {
            file: self,
            path,
            units: self.units,
            warnings: Vec::new(),
            elevations: Vec::new(),
        }
        .build()
    }
}

impl Figure {
    /// Reads, validates and builds a model file; warnings (repairs) are dropped — use
    /// [`ModelFile::build`] to see them.
    ///
    /// # Errors
    /// A [`ModelError`] naming the file, the element and the reason.
    pub fn from_toml_file(path: &Path) -> Result<Figure, ModelError> {
        ModelFile::read(path)?
            .build(&path.display().to_string())
            .map(|(f, _)| f)
    }

    /// Parses, validates and builds model text; `path` is used in messages.
    ///
    /// # Errors
    /// A [`ModelError`] naming the file, the element and the reason.
    pub fn from_toml_str(text: &str, path: &str) -> Result<Figure, ModelError> {
        ModelFile::parse(text, path)?.build(path).map(|(f, _)| f)
    }
}

/// The largest position or offset (m, per component) a model file may give: beyond any lab and
/// any segment, and small enough that squared errors of IK stay finite.
pub const MAX_MODEL_LENGTH_M: Real = 1e3;

struct Builder<'a> {
    file: &'a ModelFile,
    path: &'a str,
    units: UnitsSection,
    warnings: Vec<ModelWarning>,
    /// Elevation sources asked for so far: (spherical motion name, axis, where first asked).
    elevations: Vec<(String, Vec3, String)>,
}

fn motion_element(link: &LinkSection, i: usize, m: &MotionSection) -> String {
    let name = m
        .name
        .clone()
        .or_else(|| m.coordinate.clone())
        .unwrap_or_else(|| format!("#{}", i + 1));
    format!(
        "link {:?} › joint {:?} › motion {:?}",
        link.name, link.joint.name, name
    )
}

impl Builder<'_> {
    fn invalid(&self, element: impl Into<String>, reason: impl Into<String>) -> ModelError {
        ModelError::Invalid {
            path: self.path.to_owned(),
            element: element.into(),
            reason: reason.into(),
        }
    }

    fn build(mut self) -> Result<(Figure, Vec<ModelWarning>), ModelError> {
        let file = self.file;
        if file.links.is_empty() {
            return Err(self.invalid("model", "has no links"));
        }
        let order = self.link_order()?;
        let len = self.units.length();

        let mut fig = Figure {
            name: file.figure.name.clone(),
            parameters: FigureParameters {
                height: file.figure.height.map(|h| h * len),
                mass: file.figure.mass,
                description: file.figure.description.clone(),
            },
            world_from_figure: self.frame(&file.figure.world, "figure › world")?,
            lab_frame: file.figure.lab_frame,
            links: Vec::new(),
            joints: Vec::new(),
            motions: Vec::new(),
            coordinates: Vec::new(),
            dependents: Vec::new(),
            markers: Vec::new(),
            elevation_sources: Vec::new(),
            dofs: Vec::new(),
            motion_dofs: Vec::new(),
            link_dofs: Vec::new(),
            flat_support: Vec::new(),
            flat_range: Vec::new(),
            dof_ids: Vec::new(),
            folding: Default::default(),
            names: Names::default(),
        };

        // Links, joints and coordinates first (motions may name coordinates of later joints).
        let mut joint_where: HashMap<&str, String> = HashMap::new();
        let mut coord_where: HashMap<&str, String> = HashMap::new();
        let mut dependents = Vec::new();
        for (new, &i) in order.iter().enumerate() {
            let l = &file.links[i];
            let id = LinkId(new as u32);
            fig.names.links.insert(l.name.clone(), id);
            let jw = format!("link {:?}", l.name);
            if let Some(first) = joint_where.insert(&l.joint.name, jw.clone()) {
                return Err(self.duplicate("joint", &l.joint.name, first, jw));
            }
            fig.names.joints.insert(l.joint.name.clone(), id);
            for c in &l.joint.coordinates {
                let cw = format!(
                    "link {:?} › joint {:?} › coordinate {:?}",
                    l.name, l.joint.name, c.name
                );
                if let Some(first) = coord_where.insert(&c.name, cw.clone()) {
                    return Err(self.duplicate("coordinate", &c.name, first, cw));
                }
                let s = self.units.of(c.quantity);
                if c.coupled.is_some() {
                    if c.locked {
                        self.warnings.push(ModelWarning {
                            element: cw.clone(),
                            message: "is coupled to another coordinate: `locked` does not apply"
                                .into(),
                        });
                    }
                    let range = match c.range {
                        Some([lo, hi]) if lo <= hi => (lo * s, hi * s),
                        _ => (Real::NEG_INFINITY, Real::INFINITY),
                    };
                    dependents.push((id, c, cw, range));
                    continue;
                }
                let range = match c.range {
                    Some([lo, hi]) => {
                        if lo.is_nan() || hi.is_nan() || lo > hi {
                            return Err(self.invalid(
                                cw,
                                format!("range [{lo}, {hi}] has lower > upper or is not a number"),
                            ));
                        }
                        (lo * s, hi * s)
                    }
                    None => (Real::NEG_INFINITY, Real::INFINITY),
                };
                let default = c.default.unwrap_or(0.0) * s;
                if !(range.0 <= default && default <= range.1) {
                    return Err(self.invalid(
                        cw,
                        format!("default {} is outside the range", c.default.unwrap_or(0.0)),
                    ));
                }
                let cid = CoordId(fig.coordinates.len() as u32);
                fig.names.coordinates.insert(c.name.clone(), cid);
                fig.coordinates.push(Coordinate {
                    name: c.name.clone(),
                    quantity: c.quantity,
                    range,
                    default,
                    locked: c.locked,
                    clamped: c.clamped,
                    joint: id,
                });
            }
        }

        self.resolve_dependents(&mut fig, &dependents)?;

        let mut motion_where: HashMap<String, String> = HashMap::new();
        let mut driven: HashSet<CoordId> = HashSet::new();
        for (new, &i) in order.iter().enumerate() {
            let l = &file.links[i];
            let id = LinkId(new as u32);
            let jw = format!("link {:?} › joint {:?}", l.name, l.joint.name);
            let parent = l.parent.as_ref().map(|p| fig.names.links[p.as_str()]);
            fig.links.push(Link {
                name: l.name.clone(),
                parent,
            });
            let start = fig.motions.len() as u32;
            for (k, m) in l.joint.motions.iter().enumerate() {
                let el = motion_element(l, k, m);
                for motion in self.motions(&fig, id, m, &el)? {
                    if let Some(first) = motion_where.insert(motion.name.clone(), el.clone()) {
                        return Err(self.duplicate("motion", &motion.name, first, el));
                    }
                    match &motion.kind {
                        MotionKind::Scalar { driver, .. } => {
                            driven.extend(driver.coordinates().iter().copied());
                        }
                        MotionKind::Spherical { coordinates } => {
                            driven.extend(coordinates.iter().copied())
                        }
                    }
                    fig.names
                        .motions
                        .insert(motion.name.clone(), MotionId(fig.motions.len() as u32));
                    fig.motions.push(motion);
                }
            }
            let readout = match &l.joint.readout {
                Some(r) => {
                    Some(self.readout(&fig, r, &format!("{jw} › readout"), &mut motion_where)?)
                }
                None => None,
            };
            fig.joints.push(Joint {
                name: l.joint.name.clone(),
                parent_from_joint: self.frame(&l.joint.frame, &format!("{jw} › frame"))?,
                joint_from_child: self
                    .frame(&l.joint.child_frame, &format!("{jw} › child_frame"))?,
                motions: start..fig.motions.len() as u32,
                readout,
            });
        }
        self.resolve_elevations(&mut fig)?;
        for (i, c) in fig.coordinates.iter().enumerate() {
            if !driven.contains(&CoordId(i as u32)) {
                self.warnings.push(ModelWarning {
                    element: format!("coordinate {:?}", c.name),
                    message: "drives no motion; it has no effect".into(),
                });
            }
        }

        let mut marker_where: HashMap<&str, String> = HashMap::new();
        for (i, m) in file.markers.iter().enumerate() {
            let w = format!("marker #{} {:?}", i + 1, m.name);
            if let Some(first) = marker_where.insert(&m.name, w.clone()) {
                return Err(self.duplicate("marker", &m.name, first, w));
            }
            let link =
                *fig.names
                    .links
                    .get(m.link.as_str())
                    .ok_or_else(|| ModelError::UnknownLink {
                        path: self.path.to_owned(),
                        marker: m.name.clone(),
                        link: m.link.clone(),
                    })?;
            let offset = self.position(m.offset, &w, "offset")?;
            fig.names
                .markers
                .insert(m.name.clone(), MarkerId(fig.markers.len() as u32));
            fig.markers.push(Marker {
                name: m.name.clone(),
                link,
                offset,
                fixed: m.fixed,
            });
        }
        Ok((fig.finish(), self.warnings))
    }

    fn readout(
        &mut self,
        fig: &Figure,
        r: &ReadoutSpec,
        el: &str,
        names: &mut HashMap<String, String>,
    ) -> Result<Readout, ModelError> {
        if r.rotations.len() != 3 {
            return Err(self.invalid(
                el,
                format!("needs exactly 3 rotations, got {}", r.rotations.len()),
            ));
        }
        let mut axes = Vec::with_capacity(3);
        for a in &r.rotations {
            axes.push(self.axis(a.axis, &format!("{el} › {}", a.name))?);
        }
        for (i, j) in [(0, 1), (1, 2), (0, 2)] {
            if axes[i].dot(&axes[j]).abs() > 1e-6 {
                return Err(self.invalid(
                    el,
                    format!("rotation axes {} and {} are not orthogonal", i + 1, j + 1),
                ));
            }
        }
        let mut translations = Vec::new();
        for t in &r.translations {
            translations.push((
                t.name.clone(),
                self.axis(t.axis, &format!("{el} › {}", t.name))?,
            ));
        }
        let elevation = match &r.elevation {
            Some(e) => Some((
                e.name.clone(),
                self.axis(e.axis, &format!("{el} › {}", e.name))?,
            )),
            None => None,
        };
        for n in r
            .rotations
            .iter()
            .chain(&r.translations)
            .chain(&r.elevation)
            .map(|a| &a.name)
        {
            if let Some(first) = names.insert(n.clone(), el.to_owned()) {
                return Err(self.duplicate("motion", n, first, el.to_owned()));
            }
        }
        let relative_to = match &r.relative_to {
            None => None,
            Some(name) => {
                if !r.translations.is_empty() {
                    return Err(
                        self.invalid(el, "a readout `relative_to` a link takes no translations")
                    );
                }
                Some(*fig.names.links.get(name.as_str()).ok_or_else(|| {
                    self.invalid(
                        el,
                        format!("relative_to {name:?} is not a link of this model"),
                    )
                })?)
            }
        };
        Ok(Readout {
            relative_to,
            elevation,
            rotation_axes: [axes[0], axes[1], axes[2]],
            rotation_names: [
                r.rotations[0].name.clone(),
                r.rotations[1].name.clone(),
                r.rotations[2].name.clone(),
            ],
            translations,
        })
    }

    fn duplicate(
        &self,
        kind: &'static str,
        name: &str,
        first: String,
        second: String,
    ) -> ModelError {
        ModelError::DuplicateName {
            path: self.path.to_owned(),
            kind,
            name: name.to_owned(),
            first,
            second,
        }
    }

    /// Parents-first order of the file's links; detects duplicates, unknown parents and cycles.
    fn link_order(&self) -> Result<Vec<usize>, ModelError> {
        let links = &self.file.links;
        let mut index: HashMap<&str, usize> = HashMap::new();
        for (i, l) in links.iter().enumerate() {
            if let Some(first) = index.insert(&l.name, i) {
                return Err(self.duplicate(
                    "link",
                    &l.name,
                    format!("link #{}", first + 1),
                    format!("link #{}", i + 1),
                ));
            }
        }
        let mut parent = vec![None; links.len()];
        for (i, l) in links.iter().enumerate() {
            if let Some(p) = &l.parent {
                let pi = *index
                    .get(p.as_str())
                    .ok_or_else(|| ModelError::UnknownParent {
                        path: self.path.to_owned(),
                        link: l.name.clone(),
                        parent: p.clone(),
                    })?;
                parent[i] = Some(pi);
            }
        }
        // 0 = unvisited, 1 = on the current path, 2 = placed.
        let mut state = vec![0u8; links.len()];
        let mut order = Vec::with_capacity(links.len());
        for start in 0..links.len() {
            let mut path = Vec::new();
            let mut cur = Some(start);
            while let Some(c) = cur {
                match state[c] {
                    2 => break,
                    1 => {
                        let from = path.iter().position(|&x| x == c).expect("on path");
                        let mut cycle: Vec<String> = path[from..]
                            .iter()
                            .map(|&x: &usize| links[x].name.clone())
                            .collect();
                        cycle.reverse();
                        cycle.push(cycle[0].clone());
                        return Err(ModelError::Cycle {
                            path: self.path.to_owned(),
                            cycle,
                        });
                    }
                    _ => {
                        state[c] = 1;
                        path.push(c);
                        cur = parent[c];
                    }
                }
            }
            for &c in path.iter().rev() {
                state[c] = 2;
                order.push(c);
            }
        }
        Ok(order)
    }

    fn vec(&self, v: [Real; 3], element: &str, field: &str) -> Result<Vec3, ModelError> {
        if v.iter().any(|c| !c.is_finite()) {
            return Err(self.invalid(element, format!("{field} {v:?} is not finite")));
        }
        Ok(Vec3::from(v))
    }

    /// A position or offset in the file's length unit, in metres: finite and within
    /// [`MAX_MODEL_LENGTH_M`] of its frame's origin (a marker 1e200 m from its segment builds,
    /// but no human figure has one, and its squared error overflows every fit).
    fn position(&self, v: [Real; 3], element: &str, field: &str) -> Result<Vec3, ModelError> {
        let p = self.vec(v, element, field)? * self.units.length();
        let d = p.amax();
        if d > MAX_MODEL_LENGTH_M {
            return Err(self.invalid(
                element,
                format!(
                    "{field} {v:?} lies {d:.3e} m from its frame's origin, beyond the {MAX_MODEL_LENGTH_M} m \
                     any figure needs (a wrong unit or a corrupt number?)"
                ),
            ));
        }
        Ok(p)
    }

    fn axis(&mut self, v: [Real; 3], element: &str) -> Result<Unit<Vec3>, ModelError> {
        let a = self.vec(v, element, "axis")?;
        // Normalised by the largest component first: `a.norm()` overflows to ∞ for
        // [1e200, 0, 0], and `a / ∞` is the zero vector (issue #10).
        let Some((u, n)) = crate::math::robust_direction(&a).filter(|(_, n)| *n >= 1e-9) else {
            return Err(ModelError::ZeroAxis {
                path: self.path.to_owned(),
                element: element.to_owned(),
                axis: v,
            });
        };
        if !crate::math::AXIS_LENGTH_RANGE.contains(&n) {
            return Err(ModelError::AxisLength {
                path: self.path.to_owned(),
                element: element.to_owned(),
                axis: v,
                length: n,
            });
        }
        if (n - 1.0).abs() > 1e-6 {
            self.warnings.push(ModelWarning {
                element: element.to_owned(),
                message: format!("axis {v:?} has length {n:.6}; normalised to unit length"),
            });
        }
        Ok(u)
    }

    fn frame(&self, f: &FrameSpec, element: &str) -> Result<Iso3, ModelError> {
        let t = self.position(f.translation.unwrap_or([0.0; 3]), element, "translation")?;
        let rot = match (&f.rotation, &f.euler_xyz) {
            (Some(_), Some(_)) => {
                return Err(
                    self.invalid(element, "give either `rotation` or `euler_xyz`, not both")
                );
            }
            (Some(r), None) => {
                let m = Mat3::from_row_slice(&[
                    r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2],
                ]);
                if m.iter().any(|v| !v.is_finite()) {
                    return Err(self.invalid(element, "rotation has a non-finite entry"));
                }
                let r = rotation_from_matrix(&m, 1e-6).map_err(|(det, ortho)| {
                    ModelError::NotARotation {
                        path: self.path.to_owned(),
                        element: element.to_owned(),
                        det,
                        ortho,
                    }
                })?;
                UnitQuaternion::from_rotation_matrix(&r)
            }
            (None, Some(e)) => rotation_from_euler_xyz_body(
                &(self.vec(*e, element, "euler_xyz")? * self.units.angle()),
            ),
            (None, None) => UnitQuaternion::identity(),
        };
        Ok(Iso3::from_parts(Translation3::from(t), rot))
    }

    fn coord(&self, fig: &Figure, name: &str, element: &str) -> Result<CoordId, ModelError> {
        fig.names
            .coordinates
            .get(name)
            .copied()
            .ok_or_else(|| ModelError::UnknownCoordinate {
                path: self.path.to_owned(),
                element: element.to_owned(),
                coordinate: name.to_owned(),
            })
    }

    fn motions(
        &mut self,
        fig: &Figure,
        joint: LinkId,
        m: &MotionSection,
        el: &str,
    ) -> Result<Vec<Motion>, ModelError> {
        let kinds = [
            m.rotation.is_some(),
            m.translation.is_some(),
            m.helical.is_some(),
            m.spherical.is_some(),
            m.free.is_some(),
        ];
        if kinds.iter().filter(|k| **k).count() != 1 {
            return Err(self.invalid(
                el,
                "needs exactly one of `rotation`, `translation`, `helical`, `spherical`, `free`",
            ));
        }
        let ang = self.units.angle();
        if m.spherical.is_some() || m.free.is_some() {
            let want = if m.free.is_some() { 6 } else { 3 };
            let names = m
                .coordinates
                .as_ref()
                .filter(|c| c.len() == want)
                .ok_or_else(|| {
                    self.invalid(
                        el,
                        format!(
                            "a {} motion needs `coordinates` with {want} names",
                            if want == 6 { "free" } else { "spherical" }
                        ),
                    )
                })?;
            if m.coupling.is_some() || m.coordinate.is_some() || m.elevation.is_some() || m.hidden {
                return Err(self.invalid(
                    el,
                    "spherical and free motions take `coordinates` and no `coupling`, `elevation` or `hidden`",
                ));
            }
            let ids: Vec<CoordId> = names
                .iter()
                .map(|n| self.coord(fig, n, el))
                .collect::<Result<_, _>>()?;
            let base = m
                .name
                .clone()
                .unwrap_or_else(|| fig.joints_name_hint(joint, &self.file.links));
            let mut out = Vec::new();
            let rot = if want == 6 {
                for (k, axis) in [Vec3::x_axis(), Vec3::y_axis(), Vec3::z_axis()]
                    .into_iter()
                    .enumerate()
                {
                    self.expect_quantity(fig, ids[k], Quantity::Length, el)?;
                    out.push(Motion {
                        name: names[k].clone(),
                        kind: MotionKind::Scalar {
                            geometry: Geometry::Translation(axis),
                            driver: Driver::Coordinate(ids[k]),
                        },
                        joint,
                        hidden: false,
                    });
                }
                &ids[3..]
            } else {
                &ids[..]
            };
            for &c in rot {
                self.expect_quantity(fig, c, Quantity::Angle, el)?;
            }
            out.push(Motion {
                name: if want == 6 {
                    format!("{base}_rotation")
                } else {
                    base
                },
                kind: MotionKind::Spherical {
                    coordinates: [rot[0], rot[1], rot[2]],
                },
                joint,
                hidden: false,
            });
            return Ok(out);
        }

        if let Some(e) = &m.elevation {
            return self.elevation_motion(fig, joint, m, e, el).map(|m| vec![m]);
        }
        let cname = m
            .coordinate
            .as_ref()
            .ok_or_else(|| self.invalid(el, "needs `coordinate`"))?;
        let dependent = fig.names.dependents.get(cname.as_str()).copied();
        let (coord, cq) = match dependent {
            Some(d) => (fig.dependents[d].independent, fig.dependents[d].quantity),
            None => {
                let c = self.coord(fig, cname, el)?;
                (c, fig.coordinates[c.index()].quantity)
            }
        };
        let (geometry, out_q) = self.scalar_geometry(m, el)?;
        if m.hidden && m.coupling.is_none() && dependent.is_none() {
            return Err(self.invalid(el, "only a secondary (coupled) motion can be `hidden`"));
        }
        let driver = match (&m.coupling, dependent) {
            // Driven by a coupled coordinate: a secondary motion of its independent one.
            (coupling, Some(d)) => {
                let outer = match coupling {
                    None if cq != out_q => {
                        return Err(self.invalid(
                            el,
                            format!("coordinate {cname:?} is a{} but this motion needs a{}; use a `coupling`", article(cq), article(out_q)),
                        ));
                    }
                    None => CouplingLaw::Linear {
                        slope: 1.0,
                        intercept: 0.0,
                    },
                    Some(spec) => self.law(spec, self.units.of(cq), self.units.of(out_q), el)?,
                };
                Driver::Coupled {
                    coordinate: coord,
                    law: outer.compose(fig.dependents[d].law.clone()),
                }
            }
            (None, None) => {
                if cq != out_q {
                    return Err(self.invalid(
                        el,
                        format!("coordinate {cname:?} is a{} but this motion needs a{}; use a `coupling`", article(cq), article(out_q)),
                    ));
                }
                if let Geometry::Helical(t) = &geometry {
                    let c = &fig.coordinates[coord.index()];
                    let (t0, tn) = t.domain();
                    let eps = 1e-9;
                    if c.range.0 < t0 - eps || c.range.1 > tn + eps {
                        return Err(ModelError::RangeOutsideTable {
                            path: self.path.to_owned(),
                            element: el.to_owned(),
                            coordinate: c.name.clone(),
                            lower: c.range.0 / ang,
                            upper: c.range.1 / ang,
                            first: t0 / ang,
                            last: tn / ang,
                        });
                    }
                }
                Driver::Coordinate(coord)
            }
            (Some(spec), None) => Driver::Coupled {
                coordinate: coord,
                law: self.law(spec, self.units.of(cq), self.units.of(out_q), el)?,
            },
        };
        let name = match (&m.name, &m.coupling) {
            (Some(n), _) => n.clone(),
            (None, None) => cname.clone(),
            (None, Some(_)) => {
                return Err(self.invalid(el, "a secondary (coupled) motion needs a `name`"));
            }
        };
        // A motion may share its name with a coupled coordinate only when it is that
        // coordinate's value (driven by it directly): the readouts then report it once.
        if fig.names.dependents.contains_key(name.as_str())
            && (m.coordinate.as_deref() != Some(name.as_str()) || m.coupling.is_some())
        {
            return Err(self.invalid(
                el,
                format!("the motion's name {name:?} is that of a coupled coordinate; rename one"),
            ));
        }
        Ok(vec![Motion {
            name,
            kind: MotionKind::Scalar { geometry, driver },
            joint,
            hidden: m.hidden,
        }])
    }

    /// The geometry of a rotation, translation or helical motion and the quantity of its value.
    fn scalar_geometry(
        &mut self,
        m: &MotionSection,
        el: &str,
    ) -> Result<(Geometry, Quantity), ModelError> {
        let len = self.units.length();
        let ang = self.units.angle();
        Ok(if let Some(r) = &m.rotation {
            let axis = self.axis(r.axis, el)?;
            let point = self.position(r.point.unwrap_or([0.0; 3]), el, "point")?;
            let pitch = r.pitch.unwrap_or(0.0) * len / ang;
            (
                Geometry::Rotation(Screw { axis, point, pitch }),
                Quantity::Angle,
            )
        } else if let Some(t) = &m.translation {
            if t.point.is_some() || t.pitch.is_some() {
                return Err(self.invalid(el, "a translation takes only `axis`"));
            }
            (
                Geometry::Translation(self.axis(t.axis, el)?),
                Quantity::Length,
            )
        } else {
            let h = m.helical.as_ref().expect("checked above");
            (Geometry::Helical(self.helical(h, el)?), Quantity::Angle)
        })
    }

    /// A secondary motion driven by the elevation of a spherical motion: the source is
    /// registered here and resolved to its motion once every motion is built
    /// ([`Builder::resolve_elevations`]).
    fn elevation_motion(
        &mut self,
        fig: &Figure,
        joint: LinkId,
        m: &MotionSection,
        e: &ElevationSpec,
        el: &str,
    ) -> Result<Motion, ModelError> {
        if m.coordinate.is_some() || m.coordinates.is_some() {
            return Err(self.invalid(
                el,
                "a motion driven by an `elevation` takes no `coordinate`",
            ));
        }
        let Some(spec) = &m.coupling else {
            return Err(self.invalid(el, "a motion driven by an `elevation` needs a `coupling`"));
        };
        let name = m
            .name
            .clone()
            .ok_or_else(|| self.invalid(el, "a secondary (coupled) motion needs a `name`"))?;
        // The spherical motion, by name, anywhere in the file.
        let target = self
            .file
            .links
            .iter()
            .flat_map(|l| &l.joint.motions)
            .find(|s| s.spherical.is_some() && s.name.as_deref() == Some(e.motion.as_str()));
        let Some(names) = target
            .and_then(|t| t.coordinates.as_ref())
            .filter(|c| c.len() == 3)
        else {
            return Err(self.invalid(
                el,
                format!(
                    "elevation motion {:?} is not a named spherical motion of this model",
                    e.motion
                ),
            ));
        };
        let mut coordinates = [CoordId(0); 3];
        for (k, n) in names.iter().enumerate() {
            coordinates[k] = self.coord(fig, n, el)?;
        }
        let axis = self
            .axis(e.axis, &format!("{el} › elevation"))?
            .into_inner();
        let source = match self
            .elevations
            .iter()
            .position(|(n, a, _)| *n == e.motion && (a - axis).norm() < 1e-12)
        {
            Some(i) => i,
            None => {
                self.elevations
                    .push((e.motion.clone(), axis, el.to_owned()));
                self.elevations.len() - 1
            }
        };
        let (geometry, out_q) = self.scalar_geometry(m, el)?;
        let law = self.law(spec, self.units.angle(), self.units.of(out_q), el)?;
        Ok(Motion {
            name,
            kind: MotionKind::Scalar {
                geometry,
                driver: Driver::Elevation {
                    source: source as u32,
                    coordinates,
                    law,
                },
            },
            joint,
            hidden: m.hidden,
        })
    }

    /// Resolves the registered elevation sources to their spherical motions.
    fn resolve_elevations(&mut self, fig: &mut Figure) -> Result<(), ModelError> {
        for (name, axis, el) in std::mem::take(&mut self.elevations) {
            let motion = fig
                .names
                .motions
                .get(name.as_str())
                .copied()
                .filter(|id| matches!(fig.motions[id.index()].kind, MotionKind::Spherical { .. }))
                .ok_or_else(|| {
                    self.invalid(
                        &el,
                        format!("elevation motion {name:?} is not a spherical motion"),
                    )
                })?;
            let MotionKind::Spherical { coordinates } = fig.motions[motion.index()].kind else {
                unreachable!("checked above")
            };
            fig.elevation_sources.push(ElevationSource {
                motion,
                coordinates,
                axis: nalgebra::Unit::new_normalize(axis),
            });
        }
        Ok(())
    }

    /// Resolves every coupled coordinate to a law of a primary one (following chains, which
    /// must end in a primary coordinate), into `fig.dependents` in declaration order.
    fn resolve_dependents(
        &self,
        fig: &mut Figure,
        deps: &[(LinkId, &CoordinateSection, String, (Real, Real))],
    ) -> Result<(), ModelError> {
        let by_name: HashMap<&str, usize> = deps
            .iter()
            .enumerate()
            .map(|(i, d)| (d.1.name.as_str(), i))
            .collect();
        for (i, (joint, c, cw, range)) in deps.iter().enumerate() {
            let mut law = CouplingLaw::Linear {
                slope: 1.0,
                intercept: 0.0,
            };
            let mut chain = vec![c.name.clone()];
            let mut at = i;
            let independent = loop {
                let (_, d, dw, _) = &deps[at];
                let spec = d.coupled.as_ref().expect("dependents are coupled");
                let el = format!("{dw} › coupled");
                let (iq, next) = match by_name.get(spec.coordinate.as_str()) {
                    Some(&j) => (deps[j].1.quantity, Some(j)),
                    None => {
                        let id = self.coord(fig, &spec.coordinate, &el)?;
                        (fig.coordinates[id.index()].quantity, None)
                    }
                };
                let step =
                    self.law(&spec.law, self.units.of(iq), self.units.of(d.quantity), &el)?;
                law = law.compose(step);
                match next {
                    None => break fig.names.coordinates[spec.coordinate.as_str()],
                    Some(j) => {
                        chain.push(deps[j].1.name.clone());
                        if j == i || chain.len() > deps.len() + 1 {
                            return Err(self.invalid(
                                cw.clone(),
                                format!("coupled coordinates form a cycle: {}", chain.join(" → ")),
                            ));
                        }
                        at = j;
                    }
                }
            };
            fig.names
                .dependents
                .insert(c.name.clone(), fig.dependents.len());
            fig.dependents.push(DependentCoordinate {
                name: c.name.clone(),
                quantity: c.quantity,
                independent,
                law,
                range: *range,
                joint: *joint,
            });
        }
        Ok(())
    }

    fn expect_quantity(
        &self,
        fig: &Figure,
        c: CoordId,
        q: Quantity,
        el: &str,
    ) -> Result<(), ModelError> {
        let coord = &fig.coordinates[c.index()];
        if coord.quantity != q {
            return Err(self.invalid(
                el,
                format!("coordinate {:?} must be a{}", coord.name, article(q)),
            ));
        }
        Ok(())
    }

    fn helical(&mut self, h: &HelicalSpec, el: &str) -> Result<HelicalTable, ModelError> {
        let len = self.units.length();
        let ang = self.units.angle();
        let limit = crate::limits::MAX_HELICAL_STEPS;
        if h.steps.len() > limit {
            return Err(ModelError::BadKnots {
                path: self.path.to_owned(),
                element: el.to_owned(),
                reason: HelicalError::TooManySteps {
                    steps: h.steps.len(),
                    limit,
                }
                .to_string(),
            });
        }
        let mut steps = Vec::with_capacity(h.steps.len());
        for (i, s) in h.steps.iter().enumerate() {
            let sel = format!("{el} › step {}", i + 1);
            let axis = self.axis(s.axis, &sel)?;
            let point = self.position(s.point, &sel, "point")?;
            let angle = s.angle * ang;
            let slide = s.slide * len;
            let pitch = if angle.abs() > 0.0 {
                slide / angle
            } else {
                0.0
            };
            steps.push(HelicalStep {
                screw: Screw { axis, point, pitch },
                angle,
                slide,
            });
        }
        let knots = h.knots.iter().map(|k| k * ang).collect();
        let base = self.frame(&h.base, &format!("{el} › base"))?;
        HelicalTable::new(knots, steps, base).map_err(|e| ModelError::BadKnots {
            path: self.path.to_owned(),
            element: el.to_owned(),
            reason: e.to_string(),
        })
    }

    fn law(
        &self,
        c: &CouplingSpec,
        in_scale: Real,
        out_scale: Real,
        el: &str,
    ) -> Result<CouplingLaw, ModelError> {
        let n = [
            c.linear.is_some(),
            c.polynomial.is_some(),
            c.spline.is_some(),
            c.constant.is_some(),
        ]
        .iter()
        .filter(|k| **k)
        .count();
        if n != 1 {
            return Err(self.invalid(
                el,
                "a coupling needs exactly one of `linear`, `polynomial`, `spline`, `constant`",
            ));
        }
        let law = if let Some([slope, intercept]) = c.linear {
            CouplingLaw::Linear { slope, intercept }
        } else if let Some(p) = &c.polynomial {
            if p.is_empty() || p.iter().any(|v| !v.is_finite()) {
                return Err(self.invalid(el, "a polynomial needs at least one finite coefficient"));
            }
            CouplingLaw::Polynomial(p.clone())
        } else if let Some(s) = &c.spline {
            let kind = match s.kind.as_str() {
                "natural" => SplineKind::Natural,
                "fmm" | "simm" => SplineKind::Fmm,
                other => {
                    return Err(
                        self.invalid(el, format!("unknown spline kind {other:?} (natural, fmm)"))
                    );
                }
            };
            CouplingLaw::Spline(
                CubicSpline::new(kind, s.x.clone(), s.y.clone()).map_err(|e| {
                    ModelError::BadKnots {
                        path: self.path.to_owned(),
                        element: format!("{el} › coupling"),
                        reason: e.to_string(),
                    }
                })?,
            )
        } else {
            CouplingLaw::Constant(c.constant.expect("checked above"))
        };
        if let CouplingLaw::Linear { slope, intercept } = law
            && !(slope.is_finite() && intercept.is_finite())
        {
            return Err(self.invalid(el, "linear coupling has a non-finite value"));
        }
        Ok(law.rescaled(in_scale, out_scale))
    }
}

fn article(q: Quantity) -> &'static str {
    match q {
        Quantity::Angle => "n angle",
        Quantity::Length => " length",
    }
}

impl Figure {
    fn joints_name_hint(&self, joint: LinkId, links: &[LinkSection]) -> String {
        // During building, joint names are registered before motions.
        self.names
            .joints
            .iter()
            .find(|(_, id)| **id == joint)
            .map(|(n, _)| n.clone())
            .unwrap_or_else(|| {
                links
                    .first()
                    .map(|l| l.joint.name.clone())
                    .unwrap_or_default()
            })
    }
}
