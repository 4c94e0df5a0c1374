//! OpenSim `.osim` model import (OpenSim 4.x XML, and the 3.x layout with joints nested in
//! bodies) into a [`ModelFile`], plus an [`ImportReport`] of what was left out.
//!
//! The importer produces plain data; build the figure with [`ModelFile::build`]. The mapping
//! (`docs/formats.md` § OpenSim .osim import):
//!
//! - every OpenSim body becomes a link named after it; its joint's **parent offset frame**
//!   becomes [`JointSection::frame`] (translation and body-fixed XYZ angles, as written) and the
//!   **inverse of the child offset frame** becomes [`JointSection::child_frame`], so that
//!   `X_PB = X_PF · X_FM(q) · X_BM⁻¹` exactly. Joints whose parent is the ground are roots.
//! - a `CustomJoint` `SpatialTransform` is `X_FM = Trans(f4 t1 + f5 t2 + f6 t3) · Rot(a1, f1) ·
//!   Rot(a2, f2) · Rot(a3, f3)` (Simbody's `FunctionBased` mobilizer): the three translations
//!   are emitted first, then the three rotations, as sequential motions (anatomik applies each
//!   in the frame left by the previous one, which is exactly body-fixed).
//! - axis functions: `LinearFunction` slope 1 intercept 0 → a primary motion; any other
//!   `LinearFunction` → `coupling.linear`; `SimmSpline` → `coupling.spline` kind `"fmm"`;
//!   `NaturalCubicSpline` → kind `"natural"`; `PolynomialFunction` (decreasing powers in
//!   OpenSim) → `coupling.polynomial` (increasing powers); `MultiplierFunction` → the inner law
//!   with its outputs scaled; a constant zero → the axis is dropped; a non-zero constant
//!   translation is folded into the joint frame, a non-zero constant rotation is moved to the
//!   end of the rotation sequence (conjugating the later rotation axes) and into `child_frame`.
//! - `PinJoint` (rotation about Z), `WeldJoint`, `UniversalJoint` (X then Y), `BallJoint` and
//!   `GimbalJoint` (body-fixed X, Y, Z), `FreeJoint` (translations X, Y, Z in the parent frame,
//!   then body-fixed X, Y, Z rotations: OpenSim's `FreeJoint` coordinates `rx ry rz tx ty tz`
//!   are body-fixed XYZ Euler angles, `FreeJoint.cpp`), `SliderJoint` (translation along X),
//!   `PlanarJoint` (translations X, Y, then rotation about Z).
//! - coordinates keep `range`, `default_value`, `locked` and `clamped` (OpenSim defaults:
//!   range [−10, 10], not clamped, not locked, default 0).
//! - markers keep `location` and `fixed`; a marker on an offset frame is moved to its body.
//!
//! Constraints, axis functions of two coordinates and prescribed coordinates are listed by
//! name in [`ImportReport::unsupported`]; forces, wrap objects, contact geometry, controllers,
//! probes, components and markers on the ground in [`ImportReport::warnings`].
//!
//! # Example
//!
//! ```
//! use anatomik::io::osim::parse_osim;
//! let text = r#"<OpenSimDocument Version="40000"><Model name="pendulum">
//!   <BodySet><objects><Body name="arm"/></objects></BodySet>
//!   <JointSet><objects>
//!     <PinJoint name="shoulder">
//!       <socket_parent_frame>ground_offset</socket_parent_frame>
//!       <socket_child_frame>arm_offset</socket_child_frame>
//!       <coordinates><Coordinate name="q"><range>-1 1</range><clamped>true</clamped></Coordinate></coordinates>
//!       <frames>
//!         <PhysicalOffsetFrame name="ground_offset"><socket_parent>/ground</socket_parent>
//!           <translation>0 1 0</translation><orientation>0 0 0</orientation></PhysicalOffsetFrame>
//!         <PhysicalOffsetFrame name="arm_offset"><socket_parent>/bodyset/arm</socket_parent>
//!           <translation>0 0.5 0</translation><orientation>0 0 0</orientation></PhysicalOffsetFrame>
//!       </frames>
//!     </PinJoint>
//!   </objects></JointSet>
//!   <MarkerSet><objects><Marker name="tip"><socket_parent_frame>/bodyset/arm</socket_parent_frame>
//!     <location>0 -0.5 0</location></Marker></objects></MarkerSet>
//! </Model></OpenSimDocument>"#;
//! let (file, report) = parse_osim(text, "pendulum.osim")?;
//! assert!(report.is_exact());
//! let (fig, _) = file.build("pendulum.osim")?;
//! let mut data = fig.data();
//! anatomik::kinematics::forward_kinematics(&fig, &mut data, &[0.0]);
//! let tip = data.marker(fig.marker_id("tip")?);
//! assert!((tip.y - 0.0).abs() < 1e-12); // 1 − 0.5 − 0.5
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::collections::{HashMap, HashSet};
use std::path::Path;

use nalgebra::{Unit, UnitQuaternion};
use roxmltree::{Document, Node};

use crate::io::ImportReport;
use crate::io::xml;
use crate::limits::MAX_TEXT_FILE_BYTES;
use crate::math::{Mat3, Real, Vec3, rotation_from_euler_xyz_body};
use crate::model::{
    AngleUnit, AxisSpec, CoordinateSection, CoupledSpec, CouplingSpec, FigureSection, FileLength,
    FrameSpec, JointSection, LabFrame, LinkSection, MarkerSection, ModelFile, MotionSection,
    Quantity, SplineSpec, UnitsSection,
};

/// Why an `.osim` file could not be imported. Every variant names the file, and where the XML
/// parser gives one, the line and the element.
#[derive(Debug, thiserror::Error)]
pub enum OsimError {
    /// The file could not be read.
    #[error("{path}: cannot read the OpenSim model: {source}")]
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
        /// Line (1-based).
        line: u32,
        /// Column (1-based).
        column: u32,
        /// The XML parser's message.
        message: String,
    },
    /// Well-formed XML, but no OpenSim `<Model>`.
    #[error("{path}: not an OpenSim model: {reason}")]
    NotAModel {
        /// File.
        path: String,
        /// What was found instead.
        reason: String,
    },
    /// A joint or marker names a body that the model does not have.
    #[error("{path}:{line}: {element}: body {body:?} is not in the model's BodySet")]
    MissingBody {
        /// File.
        path: String,
        /// Line of the element.
        line: u32,
        /// The element.
        element: String,
        /// The missing body.
        body: String,
    },
    /// A socket names a frame that cannot be found.
    #[error("{path}:{line}: {element}: frame {frame:?} is neither a body nor an offset frame")]
    MissingFrame {
        /// File.
        path: String,
        /// Line of the element.
        line: u32,
        /// The element.
        element: String,
        /// The frame path as written.
        frame: String,
    },
    /// An axis function of a type this importer does not know.
    #[error(
        "{path}:{line}: {element}: unknown function <{function}> (supported: LinearFunction, \
         Constant, PolynomialFunction, SimmSpline, NaturalCubicSpline, MultiplierFunction)"
    )]
    UnknownFunction {
        /// File.
        path: String,
        /// Line of the function element.
        line: u32,
        /// The transform axis.
        element: String,
        /// The function's element name.
        function: String,
    },
    /// A joint type this importer does not map.
    #[error(
        "{path}:{line}: {element}: joint type <{kind}> is not supported (supported: CustomJoint, \
         PinJoint, WeldJoint, UniversalJoint, BallJoint, GimbalJoint, FreeJoint, SliderJoint, \
         PlanarJoint)"
    )]
    UnsupportedJoint {
        /// File.
        path: String,
        /// Line of the joint element.
        line: u32,
        /// The joint.
        element: String,
        /// The joint's element name.
        kind: String,
    },
    /// A value that should be a number (or a list of them) is not.
    #[error("{path}:{line}: {element}: {text:?} is not {expected}")]
    BadNumber {
        /// File.
        path: String,
        /// Line of the element.
        line: u32,
        /// The element.
        element: String,
        /// The text as written.
        text: String,
        /// What was expected ("a number", "3 numbers", …).
        expected: String,
    },
    /// Anything else that makes the model unusable (a closed loop, a reversed joint, …).
    #[error("{path}:{line}: {element}: {reason}")]
    Invalid {
        /// File.
        path: String,
        /// Line of the element.
        line: u32,
        /// The element.
        element: String,
        /// What is wrong.
        reason: String,
    },
}

/// Reads and imports an `.osim` file.
///
/// ```no_run
/// let (file, report) = anatomik::io::osim::read_osim("Rajagopal2016.osim".as_ref())?;
/// for line in report.lines() {
///     eprintln!("warning: {line}"); // the patella coupler constraints, ignored forces, …
/// }
/// let (figure, _) = file.build("Rajagopal2016.osim")?;
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
///
/// # Errors
/// An [`OsimError`] naming the file, the element, the line and the reason.
pub fn read_osim(path: &Path) -> Result<(ModelFile, ImportReport), OsimError> {
    let p = path.display().to_string();
    let bytes = crate::limits::read_bounded(path, MAX_TEXT_FILE_BYTES, "an OpenSim model")
        .map_err(|source| OsimError::Io {
            path: p.clone(),
            source,
        })?;
    let text = String::from_utf8_lossy(&bytes);
    parse_osim(&text, &p)
}

/// Imports `.osim` text; `path` is used in messages and the figure description.
///
/// # Errors
/// An [`OsimError`] naming the file, the element, the line and the reason.
pub fn parse_osim(text: &str, path: &str) -> Result<(ModelFile, ImportReport), OsimError> {
    let parsed = xml::parse(text).map_err(|e| {
        let path = path.to_owned();
        let (line, column, message) = (e.line, e.column, e.message);
        if e.amplification {
            OsimError::XmlEntities {
                path,
                line,
                column,
                message,
            }
        } else {
            OsimError::Xml {
                path,
                line,
                column,
                message,
            }
        }
    })?;
    let mut ctx = Ctx {
        path,
        doc: &parsed.doc,
        report: ImportReport::default(),
    };
    if let Some(line) = parsed.ignored_trailer {
        ctx.report.warn(
            format!("line {line}"),
            "text after the root element ignored (as OpenSim does)",
        );
    }
    let file = ctx.model()?;
    Ok((file, ctx.report))
}

// ---------------------------------------------------------------------------------------------
// Frames

/// A rigid placement `(R, t)`; `euler` keeps the body-fixed XYZ angles as written, so that a
/// frame read from the file is emitted exactly as written.
#[derive(Clone, Debug)]
struct Placement {
    t: Vec3,
    r: Mat3,
    euler: Option<Vec3>,
}

impl Placement {
    fn identity() -> Placement {
        Placement {
            t: Vec3::zeros(),
            r: Mat3::identity(),
            euler: Some(Vec3::zeros()),
        }
    }

    fn from_euler(t: Vec3, e: Vec3) -> Placement {
        Placement {
            t,
            r: rotation_from_euler_xyz_body(&e)
                .to_rotation_matrix()
                .into_inner(),
            euler: Some(e),
        }
    }

    /// `self · other`.
    fn then(&self, other: &Placement) -> Placement {
        let euler = match (&self.euler, &other.euler) {
            (Some(e), Some(o)) if is_zero_vec(o) => Some(*e),
            (Some(e), Some(_)) if is_zero_vec(e) => other.euler,
            _ => None,
        };
        Placement {
            t: self.t + self.r * other.t,
            r: self.r * other.r,
            euler,
        }
    }

    /// The placement as a model-file frame.
    fn spec(&self) -> FrameSpec {
        let translation = (!is_zero_vec(&self.t)).then(|| [self.t.x, self.t.y, self.t.z]);
        match self.euler {
            Some(e) if is_zero_vec(&e) => FrameSpec {
                translation,
                ..FrameSpec::default()
            },
            Some(e) => FrameSpec {
                translation,
                euler_xyz: Some([e.x, e.y, e.z]),
                rotation: None,
            },
            None => FrameSpec {
                translation,
                rotation: (!is_identity(&self.r)).then(|| rows(&self.r)),
                euler_xyz: None,
            },
        }
    }
}

/// Exact comparison with zero: the file states zeros and identities exactly, and only an exact
/// zero may be dropped without changing the model.
#[allow(clippy::float_cmp)]
fn is_zero(v: Real) -> bool {
    v == 0.0
}

fn is_zero_vec(v: &Vec3) -> bool {
    v.iter().all(|c| is_zero(*c))
}

fn is_identity(m: &Mat3) -> bool {
    (0..3).all(|i| (0..3).all(|j| is_zero(m[(i, j)] - if i == j { 1.0 } else { 0.0 })))
}

fn rows(m: &Mat3) -> [[Real; 3]; 3] {
    [
        [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
        [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
        [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
    ]
}

/// An offset frame as written: its parent path and placement in that parent.
#[derive(Clone, Debug)]
struct FrameDef {
    parent: String,
    placement: Placement,
    line: u32,
    element: String,
}

// ---------------------------------------------------------------------------------------------
// Functions

/// An axis function, normalised: outputs already scaled by any `MultiplierFunction`.
#[derive(Clone, Debug, PartialEq)]
enum Law {
    /// `f(q) = q` (LinearFunction slope 1, intercept 0).
    Identity,
    Constant(Real),
    Linear(Real, Real),
    /// Increasing powers.
    Polynomial(Vec<Real>),
    Spline {
        natural: bool,
        x: Vec<Real>,
        y: Vec<Real>,
    },
}

impl Law {
    fn scaled(self, s: Real) -> Law {
        match self {
            Law::Identity => Law::Linear(s, 0.0),
            Law::Constant(c) => Law::Constant(c * s),
            Law::Linear(a, b) => Law::Linear(a * s, b * s),
            Law::Polynomial(c) => Law::Polynomial(c.into_iter().map(|v| v * s).collect()),
            Law::Spline { natural, x, y } => Law::Spline {
                natural,
                x,
                y: y.into_iter().map(|v| v * s).collect(),
            },
        }
        .normalised()
    }

    fn normalised(self) -> Law {
        match self {
            Law::Linear(a, b) if is_zero(a - 1.0) && is_zero(b) => Law::Identity,
            Law::Linear(a, b) if is_zero(a) => Law::Constant(b),
            Law::Polynomial(c) if c.len() == 1 => Law::Constant(c[0]),
            other => other,
        }
    }

    /// The value when the law does not depend on its input.
    fn constant_value(&self) -> Option<Real> {
        match self {
            Law::Constant(c) => Some(*c),
            Law::Polynomial(c) if c.iter().skip(1).all(|v| is_zero(*v)) => Some(c[0]),
            Law::Spline { y, .. } if y.iter().all(|v| is_zero(v - y[0])) => Some(y[0]),
            _ => None,
        }
    }

    fn coupling(&self) -> CouplingSpec {
        match self {
            Law::Identity => CouplingSpec {
                linear: Some([1.0, 0.0]),
                ..CouplingSpec::default()
            },
            Law::Constant(c) => CouplingSpec {
                constant: Some(*c),
                ..CouplingSpec::default()
            },
            Law::Linear(a, b) => CouplingSpec {
                linear: Some([*a, *b]),
                ..CouplingSpec::default()
            },
            Law::Polynomial(c) => CouplingSpec {
                polynomial: Some(c.clone()),
                ..CouplingSpec::default()
            },
            Law::Spline { natural, x, y } => CouplingSpec {
                spline: Some(SplineSpec {
                    x: x.clone(),
                    y: y.clone(),
                    kind: if *natural { "natural" } else { "fmm" }.into(),
                }),
                ..CouplingSpec::default()
            },
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Joints

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum AxisKind {
    Rotation,
    Translation,
}

/// One transform axis of a joint, in application order.
#[derive(Clone, Debug)]
struct AxisIn {
    /// `rotation1`, …, or a generated name for the standard joints.
    name: String,
    kind: AxisKind,
    axis: Vec3,
    coordinates: Vec<String>,
    law: Law,
    line: u32,
}

#[derive(Clone, Debug)]
struct CoordIn {
    name: String,
    default: Real,
    range: Option<[Real; 2]>,
    clamped: bool,
    locked: bool,
    prescribed: bool,
    /// 3.x `motion_type`: rotational / translational (coupled → None).
    motion: Option<Quantity>,
    line: u32,
}

#[derive(Clone, Debug)]
struct JointIn {
    name: String,
    line: u32,
    parent_body: String,
    parent: Placement,
    child_body: String,
    child: Placement,
    coordinates: Vec<CoordIn>,
    axes: Vec<AxisIn>,
}

// ---------------------------------------------------------------------------------------------
// The reader

struct Ctx<'a, 'i> {
    path: &'a str,
    doc: &'a Document<'i>,
    report: ImportReport,
}

const PARENT_FRAME_TAGS: [&str; 3] = [
    "socket_parent_frame",
    "socket_parent_frame_connectee_name",
    "connector_parent_frame_connectee_name",
];
const CHILD_FRAME_TAGS: [&str; 3] = [
    "socket_child_frame",
    "socket_child_frame_connectee_name",
    "connector_child_frame_connectee_name",
];
const OFFSET_PARENT_TAGS: [&str; 3] = [
    "socket_parent",
    "socket_parent_connectee_name",
    "connector_parent_connectee_name",
];

fn first_child<'a, 'i>(n: Node<'a, 'i>, tags: &[&str]) -> Option<Node<'a, 'i>> {
    tags.iter().find_map(|t| xml::child(n, t))
}

impl<'i> Ctx<'_, 'i> {
    fn line(&self, n: Node<'_, '_>) -> u32 {
        xml::line(self.doc, n)
    }

    fn invalid(&self, n: Node<'_, '_>, element: &str, reason: impl Into<String>) -> OsimError {
        OsimError::Invalid {
            path: self.path.to_owned(),
            line: self.line(n),
            element: element.to_owned(),
            reason: reason.into(),
        }
    }

    fn bad_number(&self, n: Node<'_, '_>, element: &str, expected: &str) -> OsimError {
        OsimError::BadNumber {
            path: self.path.to_owned(),
            line: self.line(n),
            element: element.to_owned(),
            text: xml::text(n),
            expected: expected.to_owned(),
        }
    }

    /// A child holding one number; `None` when absent.
    fn number(&self, n: Node<'_, '_>, tag: &str, element: &str) -> Result<Option<Real>, OsimError> {
        match xml::child(n, tag) {
            None => Ok(None),
            Some(c) => xml::number(&xml::text(c)).map(Some).ok_or_else(|| {
                self.bad_number(c, &format!("{element} › {tag}"), "a finite number")
            }),
        }
    }

    /// A child holding `k` numbers; `None` when absent.
    fn numbers(
        &self,
        n: Node<'_, '_>,
        tag: &str,
        k: usize,
        element: &str,
    ) -> Result<Option<Vec<Real>>, OsimError> {
        match xml::child(n, tag) {
            None => Ok(None),
            Some(c) => match xml::numbers(&xml::text(c)) {
                Some(v) if v.len() == k || k == 0 => Ok(Some(v)),
                _ => Err(self.bad_number(
                    c,
                    &format!("{element} › {tag}"),
                    &if k == 0 {
                        "a list of finite numbers".to_owned()
                    } else {
                        format!("{k} finite numbers")
                    },
                )),
            },
        }
    }

    fn vec3(&self, n: Node<'_, '_>, tag: &str, element: &str) -> Result<Option<Vec3>, OsimError> {
        Ok(self
            .numbers(n, tag, 3, element)?
            .map(|v| Vec3::new(v[0], v[1], v[2])))
    }

    fn boolean(
        &self,
        n: Node<'_, '_>,
        tag: &str,
        element: &str,
    ) -> Result<Option<bool>, OsimError> {
        match xml::child(n, tag) {
            None => Ok(None),
            Some(c) => {
                let t = xml::text(c);
                if t.is_empty() {
                    return Ok(None);
                }
                xml::boolean(&t)
                    .map(Some)
                    .ok_or_else(|| OsimError::Invalid {
                        path: self.path.to_owned(),
                        line: self.line(c),
                        element: format!("{element} › {tag}"),
                        reason: format!("{t:?} is not true or false"),
                    })
            }
        }
    }

    fn model(&mut self) -> Result<ModelFile, OsimError> {
        let root = self.doc.root_element();
        let (model, version) = match root.tag_name().name() {
            "OpenSimDocument" => (
                xml::child(root, "Model").ok_or_else(|| OsimError::NotAModel {
                    path: self.path.to_owned(),
                    reason: "<OpenSimDocument> has no <Model>".into(),
                })?,
                root.attribute("Version").unwrap_or("").to_owned(),
            ),
            "Model" => (root, String::new()),
            other => {
                return Err(OsimError::NotAModel {
                    path: self.path.to_owned(),
                    reason: format!("the root element is <{other}>"),
                });
            }
        };
        let model_name = xml::name_of(model).to_owned();
        if let Some(u) = xml::child(model, "length_units") {
            let u = xml::text(u);
            if !matches!(u.as_str(), "" | "meters" | "meter" | "m") {
                self.report.warn(
                    "length_units",
                    format!("{u:?}: lengths are read as metres (as OpenSim's kinematics does)"),
                );
            }
        }

        // Bodies and the ground.
        let mut ground = "ground".to_owned();
        if let Some(g) = xml::child(model, "Ground") {
            let n = xml::name_of(g);
            if !n.is_empty() {
                ground = n.to_owned();
            }
        }
        let body_nodes: Vec<Node<'_, 'i>> = xml::child(model, "BodySet")
            .and_then(|s| xml::child(s, "objects"))
            .map(|o| xml::children(o, "Body").collect())
            .unwrap_or_default();
        let mut bodies: Vec<String> = Vec::new();
        let mut body_set: HashSet<String> = HashSet::new();
        let mut frames: HashMap<String, FrameDef> = HashMap::new();
        let mut wraps = 0usize;
        for b in &body_nodes {
            let name = xml::name_of(*b).to_owned();
            if name.is_empty() {
                return Err(self.invalid(*b, "BodySet › Body", "a body needs a name"));
            }
            if let Some(w) = xml::child(*b, "WrapObjectSet").and_then(|w| xml::child(w, "objects"))
            {
                wraps += xml::elements(w).count();
            }
            if name == ground {
                continue; // 3.x: the ground is a body
            }
            if !body_set.insert(name.clone()) {
                return Err(self.invalid(*b, &format!("body {name:?}"), "duplicate body name"));
            }
            // Offset frames owned by the body (`<components>`).
            if let Some(c) = xml::child(*b, "components") {
                for f in xml::children(c, "PhysicalOffsetFrame") {
                    let fname = xml::name_of(f).to_owned();
                    let def = self.frame_def(f, &format!("body {name:?} › frame {fname:?}"))?;
                    frames.insert(format!("/bodyset/{name}/{fname}"), def);
                }
            }
            bodies.push(name);
        }
        if wraps > 0 {
            self.report
                .warn("WrapObjectSet", format!("{wraps} wrap objects ignored"));
        }

        // Joints: 4.x JointSet, 3.x joints nested in bodies.
        let mut joints: Vec<JointIn> = Vec::new();
        let joint_nodes: Vec<Node<'_, 'i>> = xml::child(model, "JointSet")
            .and_then(|s| xml::child(s, "objects"))
            .map(|o| xml::elements(o).collect())
            .unwrap_or_default();
        for j in &joint_nodes {
            let jname = xml::name_of(*j);
            if let Some(fs) = xml::child(*j, "frames") {
                for f in xml::children(fs, "PhysicalOffsetFrame") {
                    let fname = xml::name_of(f);
                    let def = self.frame_def(f, &format!("joint {jname:?} › frame {fname:?}"))?;
                    frames.insert(format!("/jointset/{jname}/{fname}"), def);
                }
            }
        }
        for j in &joint_nodes {
            joints.push(self.joint4(*j, &ground, &body_set, &frames)?);
        }
        for b in &body_nodes {
            if let Some(jw) = xml::child(*b, "Joint") {
                for j in xml::elements(jw) {
                    joints.push(self.joint3(j, xml::name_of(*b), &ground, &body_set)?);
                }
            }
        }

        // One joint per child body: a tree.
        let mut child_of: HashMap<&str, &str> = HashMap::new();
        for j in &joints {
            if let Some(first) = child_of.insert(&j.child_body, &j.name) {
                return Err(OsimError::Invalid {
                    path: self.path.to_owned(),
                    line: j.line,
                    element: format!("joint {:?}", j.name),
                    reason: format!(
                        "body {:?} is already the child of joint {first:?}: closed kinematic loops are not supported",
                        j.child_body
                    ),
                });
            }
        }

        let coordinate_names: HashSet<&str> = joints
            .iter()
            .flat_map(|j| j.coordinates.iter().map(|c| c.name.as_str()))
            .collect();
        let couplers = self.couplers(model, &coordinate_names)?;
        let mut links = Vec::with_capacity(bodies.len());
        let mut primary_named: HashSet<String> = HashSet::new();
        for j in &joints {
            links.push(self.emit_joint(j, &ground, &mut primary_named, &couplers)?);
        }
        for b in &bodies {
            if !child_of.contains_key(b.as_str()) {
                self.report.unsupported(
                    format!("body {b:?}"),
                    "has no joint; imported welded to the ground (OpenSim would give it a free joint)",
                );
                links.push(LinkSection {
                    name: b.clone(),
                    parent: None,
                    joint: JointSection {
                        name: format!("{b}_weld"),
                        frame: FrameSpec::default(),
                        child_frame: FrameSpec::default(),
                        coordinates: Vec::new(),
                        motions: Vec::new(),
                        readout: None,
                    },
                });
            }
        }
        if links.is_empty() {
            return Err(OsimError::NotAModel {
                path: self.path.to_owned(),
                reason: "the model has no bodies".into(),
            });
        }

        let markers = self.markers(model, &ground, &body_set, &frames)?;
        self.ignored_sets(model)?;

        Ok(ModelFile {
            figure: FigureSection {
                name: if model_name.is_empty() {
                    "opensim-model".into()
                } else {
                    model_name
                },
                description: format!(
                    "imported from {} (OpenSim XML{})",
                    self.path,
                    if version.is_empty() {
                        String::new()
                    } else {
                        format!(" version {version}")
                    }
                ),
                // OpenSim's ground is Y-up: trials are rotated into it by their up axis.
                lab_frame: LabFrame::YUp,
                ..FigureSection::default()
            },
            units: UnitsSection {
                angle: AngleUnit::Radians,
                length: FileLength::Metres,
            },
            links,
            markers,
        })
    }

    fn frame_def(&self, f: Node<'_, '_>, element: &str) -> Result<FrameDef, OsimError> {
        let parent = first_child(f, &OFFSET_PARENT_TAGS)
            .map(xml::text)
            .ok_or_else(|| self.invalid(f, element, "an offset frame needs <socket_parent>"))?;
        let t = self
            .vec3(f, "translation", element)?
            .unwrap_or_else(Vec3::zeros);
        let e = self
            .vec3(f, "orientation", element)?
            .unwrap_or_else(Vec3::zeros);
        Ok(FrameDef {
            parent,
            placement: Placement::from_euler(t, e),
            line: self.line(f),
            element: element.to_owned(),
        })
    }

    /// Resolves a frame path to `(body, body_from_frame)`. `scope` is the owning joint's frames.
    #[allow(clippy::too_many_arguments)]
    fn resolve(
        &self,
        path: &str,
        scope: &HashMap<String, FrameDef>,
        frames: &HashMap<String, FrameDef>,
        ground: &str,
        bodies: &HashSet<String>,
        line: u32,
        element: &str,
        depth: usize,
    ) -> Result<(String, Placement), OsimError> {
        let missing = || OsimError::MissingFrame {
            path: self.path.to_owned(),
            line,
            element: element.to_owned(),
            frame: path.to_owned(),
        };
        if depth > 16 {
            return Err(OsimError::Invalid {
                path: self.path.to_owned(),
                line,
                element: element.to_owned(),
                reason: format!("offset frames nested too deeply (a cycle?) at {path:?}"),
            });
        }
        let comps: Vec<&str> = path
            .split('/')
            .filter(|c| !c.is_empty() && *c != ".")
            .collect();
        let Some(&last) = comps.last() else {
            return Err(missing());
        };
        let def = if path.starts_with('/') {
            match comps.as_slice() {
                [g] if *g == ground => return Ok((ground.to_owned(), Placement::identity())),
                ["bodyset", b] => {
                    return if bodies.contains(*b) {
                        Ok(((*b).to_owned(), Placement::identity()))
                    } else {
                        Err(OsimError::MissingBody {
                            path: self.path.to_owned(),
                            line,
                            element: element.to_owned(),
                            body: (*b).to_owned(),
                        })
                    };
                }
                _ => frames.get(path).or_else(|| scope.get(last)),
            }
        } else {
            scope.get(last)
        };
        let def = match def {
            Some(d) => d,
            None if last == ground => return Ok((ground.to_owned(), Placement::identity())),
            None if bodies.contains(last) => return Ok((last.to_owned(), Placement::identity())),
            None if comps.first() == Some(&"bodyset") || comps.len() == 1 => {
                return Err(OsimError::MissingBody {
                    path: self.path.to_owned(),
                    line,
                    element: element.to_owned(),
                    body: last.to_owned(),
                });
            }
            None => return Err(missing()),
        };
        let (body, above) = self.resolve(
            &def.parent,
            scope,
            frames,
            ground,
            bodies,
            def.line,
            &def.element,
            depth + 1,
        )?;
        Ok((body, above.then(&def.placement)))
    }

    fn coordinate(&self, c: Node<'_, '_>, joint: &str) -> Result<CoordIn, OsimError> {
        let name = xml::name_of(c).to_owned();
        let el = format!("joint {joint:?} › coordinate {name:?}");
        if name.is_empty() {
            return Err(self.invalid(c, &el, "a coordinate needs a name"));
        }
        let range = match xml::child(c, "range") {
            None => Some([-10.0, 10.0]),
            Some(r) => {
                let t = xml::text(r);
                let v: Option<Vec<Real>> = t.split_whitespace().map(|s| s.parse().ok()).collect();
                match v.as_deref() {
                    Some([lo, hi]) if !lo.is_nan() && !hi.is_nan() => {
                        if lo.is_finite() && hi.is_finite() {
                            Some([*lo, *hi])
                        } else {
                            None
                        }
                    }
                    _ => return Err(self.bad_number(r, &format!("{el} › range"), "2 numbers")),
                }
            }
        };
        let motion = match xml::child(c, "motion_type").map(xml::text).as_deref() {
            Some("rotational") => Some(Quantity::Angle),
            Some("translational") => Some(Quantity::Length),
            _ => None,
        };
        Ok(CoordIn {
            default: self.number(c, "default_value", &el)?.unwrap_or(0.0),
            range,
            clamped: self.boolean(c, "clamped", &el)?.unwrap_or(false),
            locked: self.boolean(c, "locked", &el)?.unwrap_or(false),
            prescribed: self.boolean(c, "prescribed", &el)?.unwrap_or(false),
            motion,
            line: self.line(c),
            name,
        })
    }

    fn joint4(
        &self,
        j: Node<'_, 'i>,
        ground: &str,
        bodies: &HashSet<String>,
        frames: &HashMap<String, FrameDef>,
    ) -> Result<JointIn, OsimError> {
        let name = xml::name_of(j).to_owned();
        let el = format!("joint {name:?}");
        if name.is_empty() {
            return Err(self.invalid(j, "JointSet › joint", "a joint needs a name"));
        }
        let mut scope = HashMap::new();
        if let Some(fs) = xml::child(j, "frames") {
            for f in xml::children(fs, "PhysicalOffsetFrame") {
                let fname = xml::name_of(f).to_owned();
                if let Some(def) = frames.get(&format!("/jointset/{name}/{fname}")) {
                    scope.insert(fname, def.clone());
                }
            }
        }
        let line = self.line(j);
        let socket = |tags: &[&str], what: &str| {
            first_child(j, tags)
                .map(xml::text)
                .filter(|t| !t.is_empty())
                .ok_or_else(|| self.invalid(j, &el, format!("missing <{}> ({what})", tags[0])))
        };
        let pf = socket(&PARENT_FRAME_TAGS, "the parent frame")?;
        let cf = socket(&CHILD_FRAME_TAGS, "the child frame")?;
        let (parent_body, parent) = self.resolve(
            &pf,
            &scope,
            frames,
            ground,
            bodies,
            line,
            &format!("{el} › parent frame"),
            0,
        )?;
        let (child_body, child) = self.resolve(
            &cf,
            &scope,
            frames,
            ground,
            bodies,
            line,
            &format!("{el} › child frame"),
            0,
        )?;
        let (coordinates, axes) =
            self.coordinates_and_axes(j, xml::child(j, "coordinates"), &name, &el)?;
        Ok(JointIn {
            name,
            line,
            parent_body,
            parent,
            child_body,
            child,
            coordinates,
            axes,
        })
    }

    fn joint3(
        &self,
        j: Node<'_, 'i>,
        body: &str,
        ground: &str,
        bodies: &HashSet<String>,
    ) -> Result<JointIn, OsimError> {
        let name = xml::name_of(j).to_owned();
        let el = format!("body {body:?} › joint {name:?}");
        if name.is_empty() {
            return Err(self.invalid(j, &el, "a joint needs a name"));
        }
        let line = self.line(j);
        let parent_body = xml::child(j, "parent_body")
            .map(xml::text)
            .ok_or_else(|| self.invalid(j, &el, "missing <parent_body>"))?;
        if parent_body != ground && !bodies.contains(&parent_body) {
            return Err(OsimError::MissingBody {
                path: self.path.to_owned(),
                line: xml::child(j, "parent_body").map_or(line, |n| self.line(n)),
                element: el,
                body: parent_body,
            });
        }
        if body == ground {
            return Err(self.invalid(j, &el, "the ground cannot have a joint"));
        }
        if self.boolean(j, "reverse", &el)? == Some(true) {
            return Err(self.invalid(
                j,
                &el,
                "reversed joints (<reverse>true</reverse>) are not supported",
            ));
        }
        let v = |tag: &str| -> Result<Vec3, OsimError> {
            Ok(self.vec3(j, tag, &el)?.unwrap_or_else(Vec3::zeros))
        };
        let parent = Placement::from_euler(v("location_in_parent")?, v("orientation_in_parent")?);
        let child = Placement::from_euler(v("location")?, v("orientation")?);
        let set = xml::child(j, "CoordinateSet").and_then(|s| xml::child(s, "objects"));
        let (coordinates, axes) = self.coordinates_and_axes(j, set, &name, &el)?;
        Ok(JointIn {
            name,
            line,
            parent_body,
            parent,
            child_body: body.to_owned(),
            child,
            coordinates,
            axes,
        })
    }

    /// The coordinates listed under `set` and the joint's transform axes.
    fn coordinates_and_axes(
        &self,
        j: Node<'_, '_>,
        set: Option<Node<'_, '_>>,
        name: &str,
        el: &str,
    ) -> Result<(Vec<CoordIn>, Vec<AxisIn>), OsimError> {
        let coordinates: Vec<CoordIn> = match set {
            Some(cs) => xml::children(cs, "Coordinate")
                .map(|c| self.coordinate(c, name))
                .collect::<Result<_, _>>()?,
            None => Vec::new(),
        };
        let axes = self.axes(j, j.tag_name().name(), el, &coordinates)?;
        Ok((coordinates, axes))
    }

    /// The transform axes of a joint in application order (translations, then rotations).
    fn axes(
        &self,
        j: Node<'_, '_>,
        kind: &str,
        el: &str,
        coords: &[CoordIn],
    ) -> Result<Vec<AxisIn>, OsimError> {
        use AxisKind::{Rotation as R, Translation as T};
        let x = Vec3::x();
        let y = Vec3::y();
        let z = Vec3::z();
        let standard: &[(AxisKind, Vec3, usize)] = match kind {
            "CustomJoint" => return self.custom_axes(j, el),
            "WeldJoint" => &[],
            "PinJoint" => &[(R, z, 0)],
            "UniversalJoint" => &[(R, x, 0), (R, y, 1)],
            "BallJoint" | "GimbalJoint" => &[(R, x, 0), (R, y, 1), (R, z, 2)],
            "FreeJoint" => &[
                (T, x, 3),
                (T, y, 4),
                (T, z, 5),
                (R, x, 0),
                (R, y, 1),
                (R, z, 2),
            ],
            "SliderJoint" => &[(T, x, 0)],
            "PlanarJoint" => &[(T, x, 1), (T, y, 2), (R, z, 0)],
            other => {
                return Err(OsimError::UnsupportedJoint {
                    path: self.path.to_owned(),
                    line: self.line(j),
                    element: el.to_owned(),
                    kind: other.to_owned(),
                });
            }
        };
        let need = standard.iter().map(|a| a.2 + 1).max().unwrap_or(0);
        if coords.len() != need {
            return Err(self.invalid(
                j,
                el,
                format!("a {kind} has {need} coordinates, this one {}", coords.len()),
            ));
        }
        Ok(standard
            .iter()
            .map(|&(k, axis, c)| AxisIn {
                name: format!(
                    "{}{}",
                    if k == R { "rotation_" } else { "translation_" },
                    ["x", "y", "z"][(0..3).find(|&i| is_zero(axis[i] - 1.0)).unwrap_or(0)]
                ),
                kind: k,
                axis,
                coordinates: vec![coords[c].name.clone()],
                law: Law::Identity,
                line: coords[c].line,
            })
            .collect())
    }

    fn custom_axes(&self, j: Node<'_, '_>, el: &str) -> Result<Vec<AxisIn>, OsimError> {
        let Some(st) = xml::child(j, "SpatialTransform") else {
            return Err(self.invalid(j, el, "a CustomJoint needs a <SpatialTransform>"));
        };
        let mut by_name: HashMap<&str, Node<'_, '_>> = HashMap::new();
        for a in xml::children(st, "TransformAxis") {
            let n = xml::name_of(a);
            if by_name.insert(n, a).is_some() {
                return Err(self.invalid(a, el, format!("two transform axes named {n:?}")));
            }
        }
        for (n, a) in &by_name {
            if !matches!(
                *n,
                "rotation1"
                    | "rotation2"
                    | "rotation3"
                    | "translation1"
                    | "translation2"
                    | "translation3"
            ) {
                return Err(self.invalid(
                    *a,
                    el,
                    format!("unknown transform axis {n:?} (rotation1..3, translation1..3)"),
                ));
            }
        }
        let mut out = Vec::new();
        for (n, kind) in [
            ("translation1", AxisKind::Translation),
            ("translation2", AxisKind::Translation),
            ("translation3", AxisKind::Translation),
            ("rotation1", AxisKind::Rotation),
            ("rotation2", AxisKind::Rotation),
            ("rotation3", AxisKind::Rotation),
        ] {
            let Some(a) = by_name.get(n).copied() else {
                continue; // OpenSim's default: Constant(0)
            };
            let ael = format!("{el} › TransformAxis {n:?}");
            let coordinates: Vec<String> = xml::child(a, "coordinates")
                .map(|c| xml::text(c).split_whitespace().map(str::to_owned).collect())
                .unwrap_or_default();
            let axis = self.vec3(a, "axis", &ael)?.unwrap_or_else(Vec3::x);
            let fnode =
                xml::elements(a).find(|c| !matches!(c.tag_name().name(), "coordinates" | "axis"));
            let law = match fnode {
                None => None,
                Some(f) => self.function(f, &ael, 0)?,
            };
            let law = match law {
                Some(l) => l,
                None if coordinates.is_empty() => Law::Constant(0.0),
                None => {
                    return Err(self.invalid(a, &ael, "the axis has coordinates but no function"));
                }
            };
            out.push(AxisIn {
                name: n.to_owned(),
                kind,
                axis,
                coordinates,
                law,
                line: self.line(a),
            });
        }
        Ok(out)
    }

    /// Parses a function element; `Ok(None)` for an empty `<function/>` wrapper.
    fn function(&self, f: Node<'_, '_>, el: &str, depth: usize) -> Result<Option<Law>, OsimError> {
        let tag = f.tag_name().name();
        if depth > 16 {
            return Err(self.invalid(f, el, "functions nested too deeply"));
        }
        if tag == "function" {
            return match xml::elements(f).next() {
                None => Ok(None),
                Some(inner) => self.function(inner, el, depth + 1),
            };
        }
        let fel = format!("{el} › {tag}");
        let law = match tag {
            "LinearFunction" => {
                let c = self
                    .numbers(f, "coefficients", 2, &fel)?
                    .ok_or_else(|| self.invalid(f, &fel, "missing <coefficients>"))?;
                Law::Linear(c[0], c[1])
            }
            "Constant" => Law::Constant(self.number(f, "value", &fel)?.unwrap_or(0.0)),
            "PolynomialFunction" => {
                let mut c = self
                    .numbers(f, "coefficients", 0, &fel)?
                    .ok_or_else(|| self.invalid(f, &fel, "missing <coefficients>"))?;
                if c.is_empty() {
                    return Err(self.invalid(f, &fel, "a polynomial needs coefficients"));
                }
                c.reverse(); // OpenSim: decreasing powers
                Law::Polynomial(c)
            }
            "SimmSpline" | "NaturalCubicSpline" => {
                let x = self.numbers(f, "x", 0, &fel)?.unwrap_or_default();
                let y = self.numbers(f, "y", 0, &fel)?.unwrap_or_default();
                if x.len() != y.len() || x.len() < 2 {
                    return Err(self.invalid(
                        f,
                        &fel,
                        format!(
                            "a spline needs as many x as y values, at least 2 (got {} and {})",
                            x.len(),
                            y.len()
                        ),
                    ));
                }
                if let Some(i) = (1..x.len()).find(|&i| x[i] <= x[i - 1]) {
                    return Err(self.invalid(
                        f,
                        &fel,
                        format!(
                            "x must increase strictly: x[{i}] = {} ≤ x[{}] = {}",
                            x[i],
                            i - 1,
                            x[i - 1]
                        ),
                    ));
                }
                Law::Spline {
                    natural: tag == "NaturalCubicSpline",
                    x,
                    y,
                }
            }
            "MultiplierFunction" => {
                let scale = self.number(f, "scale", &fel)?.unwrap_or(1.0);
                let inner = xml::child(f, "function")
                    .or_else(|| xml::elements(f).find(|c| c.tag_name().name() != "scale"))
                    .ok_or_else(|| self.invalid(f, &fel, "missing the inner <function>"))?;
                match self.function(inner, &fel, depth + 1)? {
                    Some(l) => l.scaled(scale),
                    None => return Err(self.invalid(f, &fel, "missing the inner function")),
                }
            }
            other => {
                return Err(OsimError::UnknownFunction {
                    path: self.path.to_owned(),
                    line: self.line(f),
                    element: el.to_owned(),
                    function: other.to_owned(),
                });
            }
        };
        Ok(Some(law.normalised()))
    }

    fn emit_joint(
        &mut self,
        j: &JointIn,
        ground: &str,
        primary_named: &mut HashSet<String>,
        couplers: &HashMap<String, (String, Law)>,
    ) -> Result<LinkSection, OsimError> {
        let el = format!("joint {:?}", j.name);
        if j.child_body == ground {
            return Err(OsimError::Invalid {
                path: self.path.to_owned(),
                line: j.line,
                element: el,
                reason: "the child frame is on the ground: reversed joints are not supported"
                    .into(),
            });
        }
        if j.child_body == j.parent_body {
            return Err(OsimError::Invalid {
                path: self.path.to_owned(),
                line: j.line,
                element: el,
                reason: format!("parent and child are both body {:?}", j.child_body),
            });
        }
        let coord_index: HashMap<&str, usize> = j
            .coordinates
            .iter()
            .enumerate()
            .map(|(i, c)| (c.name.as_str(), i))
            .collect();
        for a in &j.axes {
            for c in &a.coordinates {
                if !coord_index.contains_key(c.as_str()) {
                    return Err(OsimError::Invalid {
                        path: self.path.to_owned(),
                        line: a.line,
                        element: format!("{el} › TransformAxis {:?}", a.name),
                        reason: format!("coordinate {c:?} is not a coordinate of this joint"),
                    });
                }
            }
        }

        // Quantity of each coordinate: 3.x motion_type; else the first axis that it drives as
        // the identity (rotations first); else angle if it drives any rotation.
        let quantity = |c: &CoordIn| -> Quantity {
            if let Some(q) = c.motion {
                return q;
            }
            let drives = |k: AxisKind, identity: bool| {
                j.axes.iter().any(|a| {
                    a.kind == k
                        && a.coordinates.len() == 1
                        && a.coordinates[0] == c.name
                        && (!identity || a.law == Law::Identity)
                })
            };
            if drives(AxisKind::Rotation, true) {
                Quantity::Angle
            } else if drives(AxisKind::Translation, true) {
                Quantity::Length
            } else if drives(AxisKind::Rotation, false) || !drives(AxisKind::Translation, false) {
                Quantity::Angle
            } else {
                Quantity::Length
            }
        };
        let quantities: Vec<Quantity> = j.coordinates.iter().map(quantity).collect();

        let mut offset = Vec3::zeros(); // constant translations, in F
        let mut conj = UnitQuaternion::identity(); // constant rotations moved to the end
        let mut motions = Vec::new();
        let mut driven: HashSet<&str> = HashSet::new();
        for a in &j.axes {
            let ael = format!("{el} › TransformAxis {:?}", a.name);
            if let Some(c) = a.law.constant_value() {
                if is_zero(c) {
                    continue; // dropped
                }
                // Normalised by the largest component first (`norm()` overflows for 1e200).
                let u = match crate::math::robust_direction(&a.axis) {
                    Some((u, n)) if crate::math::AXIS_LENGTH_RANGE.contains(&n) => u.into_inner(),
                    other => {
                        let v = a.axis;
                        return Err(OsimError::Invalid {
                            path: self.path.to_owned(),
                            line: a.line,
                            element: ael,
                            reason: match other {
                                Some((_, n)) if n > 1.0 => format!(
                                    "axis [{:?}, {:?}, {:?}] has length {n:.3e}, outside 1e-9..1e9: not a direction",
                                    v.x, v.y, v.z
                                ),
                                _ => format!(
                                    "zero axis [{:?}, {:?}, {:?}] with a non-zero constant",
                                    v.x, v.y, v.z
                                ),
                            },
                        });
                    }
                };
                match a.kind {
                    AxisKind::Translation => offset += u * c,
                    AxisKind::Rotation => {
                        conj *= UnitQuaternion::from_axis_angle(&Unit::new_unchecked(u), c);
                    }
                }
                continue;
            }
            if a.coordinates.len() != 1 {
                self.report.unsupported(
                    ael,
                    if a.coordinates.is_empty() {
                        "a non-constant function of no coordinate; the axis is dropped".to_owned()
                    } else {
                        format!(
                            "a function of {} coordinates ({}); the axis is dropped",
                            a.coordinates.len(),
                            a.coordinates.join(", ")
                        )
                    },
                );
                continue;
            }
            let cname = &a.coordinates[0];
            let ci = coord_index[cname.as_str()];
            driven.insert(cname.as_str());
            let want = match a.kind {
                AxisKind::Rotation => Quantity::Angle,
                AxisKind::Translation => Quantity::Length,
            };
            let axis = match a.kind {
                AxisKind::Rotation if conj.angle() > 0.0 => conj * a.axis,
                _ => a.axis,
            };
            let spec = AxisSpec {
                axis: [axis.x, axis.y, axis.z],
                point: None,
                pitch: None,
            };
            let primary = a.law == Law::Identity && quantities[ci] == want;
            let mut m = MotionSection {
                coordinate: Some(cname.clone()),
                ..MotionSection::default()
            };
            match a.kind {
                AxisKind::Rotation => m.rotation = Some(spec),
                AxisKind::Translation => m.translation = Some(spec),
            }
            if primary && primary_named.insert(cname.clone()) {
                // named after its coordinate
            } else {
                m.name = Some(format!("{}_{}", j.name, a.name));
                if !primary {
                    m.coupling = Some(a.law.coupling());
                }
            }
            motions.push(m);
        }

        let mut coordinates = Vec::with_capacity(j.coordinates.len());
        for (c, q) in j.coordinates.iter().zip(&quantities) {
            let cel = format!("coordinate {:?}", c.name);
            if !driven.contains(c.name.as_str()) {
                self.report.warn(
                    cel.clone(),
                    format!(
                        "of joint {:?} drives no axis; kept as a coordinate without effect",
                        j.name
                    ),
                );
            }
            if c.prescribed {
                self.report.unsupported(
                    cel.clone(),
                    "is prescribed (a function of time) in OpenSim; imported as a free coordinate",
                );
            }
            let mut default = c.default;
            if let Some([lo, hi]) = c.range
                && lo <= hi
                && !(lo <= default && default <= hi)
            {
                let d = default.clamp(lo, hi);
                self.report.warn(
                    cel.clone(),
                    format!("default {default} is outside the range [{lo}, {hi}]; set to {d}"),
                );
                default = d;
            }
            coordinates.push(CoordinateSection {
                name: c.name.clone(),
                quantity: *q,
                range: c.range,
                default: (!is_zero(default)).then_some(default),
                locked: c.locked,
                clamped: c.clamped,
                coupled: couplers.get(&c.name).map(|(ind, law)| CoupledSpec {
                    coordinate: ind.clone(),
                    law: law.coupling(),
                }),
            });
        }

        let mut frame = j.parent.clone();
        if !is_zero_vec(&offset) {
            frame.t += frame.r * offset;
        }
        // child_frame = C · X_BM⁻¹
        let inv_r = j.child.r.transpose();
        let inverse = Placement {
            t: -(inv_r * j.child.t),
            r: inv_r,
            euler: is_identity(&j.child.r).then(Vec3::zeros),
        };
        let child = if conj.angle() > 0.0 {
            let c = conj.to_rotation_matrix().into_inner();
            Placement {
                t: c * inverse.t,
                r: c * inverse.r,
                euler: None,
            }
        } else {
            inverse
        };
        Ok(LinkSection {
            name: j.child_body.clone(),
            parent: (j.parent_body != ground).then(|| j.parent_body.clone()),
            joint: JointSection {
                name: j.name.clone(),
                frame: frame.spec(),
                child_frame: child.spec(),
                coordinates,
                motions,
                readout: None,
            },
        })
    }

    fn markers(
        &mut self,
        model: Node<'_, '_>,
        ground: &str,
        bodies: &HashSet<String>,
        frames: &HashMap<String, FrameDef>,
    ) -> Result<Vec<MarkerSection>, OsimError> {
        let Some(objs) = xml::child(model, "MarkerSet").and_then(|s| xml::child(s, "objects"))
        else {
            return Ok(Vec::new());
        };
        let empty = HashMap::new();
        let mut out = Vec::new();
        let mut on_ground = Vec::new();
        for m in xml::children(objs, "Marker") {
            let name = xml::name_of(m).to_owned();
            let el = format!("marker {name:?}");
            if name.is_empty() {
                return Err(self.invalid(m, "MarkerSet › Marker", "a marker needs a name"));
            }
            let parent = first_child(m, &PARENT_FRAME_TAGS)
                .or_else(|| xml::child(m, "body"))
                .map(xml::text)
                .ok_or_else(|| {
                    self.invalid(m, &el, "missing <socket_parent_frame> (or 3.x <body>)")
                })?;
            let (body, place) = self.resolve(
                &parent,
                &empty,
                frames,
                ground,
                bodies,
                self.line(m),
                &el,
                0,
            )?;
            if body == ground {
                on_ground.push(name);
                continue;
            }
            let loc = self.vec3(m, "location", &el)?.unwrap_or_else(Vec3::zeros);
            let p = if is_identity(&place.r) && is_zero_vec(&place.t) {
                loc
            } else {
                place.t + place.r * loc
            };
            out.push(MarkerSection {
                name,
                link: body,
                offset: [p.x, p.y, p.z],
                fixed: self.boolean(m, "fixed", &el)?.unwrap_or(false),
            });
        }
        if !on_ground.is_empty() {
            self.report.warn(
                "MarkerSet",
                format!(
                    "markers on the ground ignored (they do not move with the figure): {}",
                    on_ground.join(", ")
                ),
            );
        }
        Ok(out)
    }

    /// Whether a constraint is enforced: 4.x `isEnforced`, else 3.x `isDisabled` negated.
    fn enforced(&self, c: Node<'_, '_>, el: &str) -> Result<bool, OsimError> {
        Ok(match self.boolean(c, "isEnforced", el)? {
            Some(e) => e,
            None => !self.boolean(c, "isDisabled", el)?.unwrap_or(false),
        })
    }

    /// The enforced `CoordinateCouplerConstraint`s of one independent coordinate: dependent
    /// coordinate → (independent coordinate, `scale_factor · f`), as OpenSim's
    /// `CompoundFunction` evaluates them (`q_dep = scale · f(q_ind)`).
    fn couplers(
        &self,
        model: Node<'_, '_>,
        coordinates: &HashSet<&str>,
    ) -> Result<HashMap<String, (String, Law)>, OsimError> {
        let mut out: HashMap<String, (String, Law)> = HashMap::new();
        let Some(objs) = xml::child(model, "ConstraintSet").and_then(|s| xml::child(s, "objects"))
        else {
            return Ok(out);
        };
        for c in xml::children(objs, "CoordinateCouplerConstraint") {
            let el = format!("CoordinateCouplerConstraint {:?}", xml::name_of(c));
            if !self.enforced(c, &el)? {
                continue;
            }
            let independent: Vec<String> = xml::child(c, "independent_coordinate_names")
                .map(|n| xml::text(n).split_whitespace().map(str::to_owned).collect())
                .unwrap_or_default();
            if independent.len() != 1 {
                continue; // reported by `ignored_sets`
            }
            let dependent = xml::child(c, "dependent_coordinate_name")
                .map(xml::text)
                .unwrap_or_default();
            for (role, name) in [("independent", &independent[0]), ("dependent", &dependent)] {
                if !coordinates.contains(name.as_str()) {
                    return Err(self.invalid(
                        c,
                        &el,
                        format!("the {role} coordinate {name:?} is not a coordinate of the model"),
                    ));
                }
            }
            if dependent == independent[0] {
                return Err(self.invalid(c, &el, format!("couples {dependent:?} to itself")));
            }
            let f = xml::child(c, "coupled_coordinates_function")
                .ok_or_else(|| self.invalid(c, &el, "missing <coupled_coordinates_function>"))?;
            let law = match xml::elements(f).next() {
                Some(inner) => self.function(inner, &el, 0)?,
                None => None,
            }
            .ok_or_else(|| self.invalid(f, &el, "the coupling function is empty"))?;
            let scale = self.number(c, "scale_factor", &el)?.unwrap_or(1.0);
            if let Some((first, _)) = out.get(&dependent) {
                return Err(self.invalid(
                    c,
                    &el,
                    format!(
                        "{dependent:?} is already coupled (to {first:?}) by another constraint"
                    ),
                ));
            }
            out.insert(dependent, (independent[0].clone(), law.scaled(scale)));
        }
        Ok(out)
    }

    /// Reports the constraints anatomik does not enforce (unsupported, by name) and the sets
    /// this importer ignores. `CoordinateCouplerConstraint`s of one coordinate are imported as
    /// coupled coordinates ([`Ctx::couplers`]) and not reported.
    fn ignored_sets(&mut self, model: Node<'_, '_>) -> Result<(), OsimError> {
        if let Some(objs) =
            xml::child(model, "ConstraintSet").and_then(|s| xml::child(s, "objects"))
        {
            for c in xml::elements(objs) {
                let kind = c.tag_name().name();
                let name = xml::name_of(c);
                let el = format!("{kind} {name:?}");
                let enforced = self.enforced(c, &el)?;
                let what = if kind == "CoordinateCouplerConstraint" {
                    let dep = xml::child(c, "dependent_coordinate_name")
                        .map(xml::text)
                        .unwrap_or_default();
                    let ind = xml::child(c, "independent_coordinate_names")
                        .map(xml::text)
                        .unwrap_or_default();
                    if ind.split_whitespace().count() == 1 {
                        if !enforced {
                            self.report.warn(
                                el,
                                format!("disabled in the model (isEnforced false); {dep} stays an independent coordinate"),
                            );
                        }
                        continue;
                    }
                    format!(
                        "couples {dep} to {} coordinates ({ind}); not enforced by anatomik: {dep} stays an independent coordinate",
                        ind.split_whitespace().count()
                    )
                } else {
                    "kinematic constraint not enforced by anatomik".to_owned()
                };
                if enforced {
                    self.report.unsupported(el, what);
                } else {
                    self.report
                        .warn(el, "disabled in the model (isEnforced false); ignored");
                }
            }
        }
        for (set, what) in [
            ("ForceSet", "forces (muscles, actuators, …)"),
            ("ContactGeometrySet", "contact geometries"),
            ("ControllerSet", "controllers"),
            ("ProbeSet", "probes"),
            ("ComponentSet", "components"),
        ] {
            if let Some(objs) = xml::child(model, set).and_then(|s| xml::child(s, "objects")) {
                let n = xml::elements(objs).count();
                if n > 0 {
                    self.report.warn(set, format!("{n} {what} ignored"));
                }
            }
        }
        if let Some(c) = xml::child(model, "components") {
            let names: Vec<String> = xml::elements(c)
                .map(|e| format!("{} {:?}", e.tag_name().name(), xml::name_of(e)))
                .collect();
            if !names.is_empty() {
                self.report
                    .warn("components", format!("ignored: {}", names.join(", ")));
            }
        }
        Ok(())
    }
}
