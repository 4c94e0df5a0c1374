//! The immutable figure model: links, joints, motions, coordinates and markers in arenas.

use std::collections::HashMap;

use super::{CouplingLaw, HelicalTable};
use crate::math::{Axis, Iso3, Real, Screw, Vec3};

macro_rules! id_type {
    ($(#[$m:meta])* $name:ident) => {
        $(#[$m])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub struct $name(pub u32);
        impl $name {
            /// The index into the figure's arena.
            #[inline]
            pub fn index(self) -> usize {
                self.0 as usize
            }
        }
    };
}

id_type!(
    /// Index of a link (and of the joint that carries it: link `i` hangs on joint `i`).
    LinkId
);
id_type!(
    /// Index of a primary coordinate, which is also its index in `q`.
    CoordId
);
id_type!(
    /// Index of a marker.
    MarkerId
);
id_type!(
    /// Index of a motion.
    MotionId
);

/// Whether a coordinate is an angle or a length.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Quantity {
    /// Radians.
    Angle,
    /// Metres.
    Length,
}

/// A primary coordinate: a free parameter of the figure (one entry of `q`).
#[derive(Clone, Debug, PartialEq)]
pub struct Coordinate {
    /// Unique name (e.g. `knee_flexion_r`).
    pub name: String,
    /// Angle or length.
    pub quantity: Quantity,
    /// Bounds `[lower, upper]` in SI units; may be infinite.
    pub range: (Real, Real),
    /// Default value (the neutral pose).
    pub default: Real,
    /// Locked coordinates stay at their default in IK.
    pub locked: bool,
    /// The range policy: whether `range` is a solver bound (IK, calibration) or only
    /// advisory (reported, used for sampling and `pose` warnings, never enforced). It comes from
    /// the model file: TOML `clamped` (default true; the built-in models clamp), OpenSim's
    /// `clamped` (default false), bioMod's `BiomodOptions::clamp_ranges` (default false, as
    /// biorbd's `lm` IK). Read it through [`Coordinate::bounds`].
    pub clamped: bool,
    /// The joint that declares it.
    pub joint: LinkId,
}

impl Coordinate {
    /// The bounds a solver enforces on this coordinate (SI): `range` when the coordinate is
    /// [`clamped`](Coordinate::clamped), else `(−∞, +∞)`.
    ///
    /// ```
    /// let fig = anatomik::model::Figure::builtin("hinge").unwrap();
    /// let knee = &fig.coordinates()[fig.coordinate_id("knee_flexion_r").unwrap().index()];
    /// assert!(knee.clamped);
    /// assert_eq!(knee.bounds(), knee.range);
    /// ```
    pub fn bounds(&self) -> (Real, Real) {
        if self.clamped {
            self.range
        } else {
            (Real::NEG_INFINITY, Real::INFINITY)
        }
    }
}

/// A coupled (dependent) coordinate: not a parameter of the figure but a function of a primary
/// coordinate, `value = law(q[independent])` — an OpenSim `CoordinateCouplerConstraint`'s
/// dependent coordinate (Rajagopal's `knee_angle_r_beta = knee_angle_r`). The motions it
/// drives are secondary motions of the independent coordinate (their laws composed with this
/// one); it is reported with the secondary values, under its own name.
#[derive(Clone, Debug, PartialEq)]
pub struct DependentCoordinate {
    /// Unique name among coordinates.
    pub name: String,
    /// Angle or length.
    pub quantity: Quantity,
    /// The primary coordinate it follows (after resolving chains of couplings).
    pub independent: CoordId,
    /// `value = law(q[independent])`, SI.
    pub law: CouplingLaw,
    /// The range the file gives (SI), advisory: never a solver bound.
    pub range: (Real, Real),
    /// The joint that declares it.
    pub joint: LinkId,
}

/// The frame a model's world is written in, which decides how a trial's lab coordinates are
/// brought into it (see `ik::lab_to_world`).
///
/// - [`LabFrame::YUp`]: anatomik's world, Y up (X forward, Z right; OpenSim's). A trial's lab is
///   rotated by its up axis into it (a Z-up C3D lab by −90° about X). Built-in and anatomik
///   TOML models (the default), OpenSim `.osim` models.
/// - [`LabFrame::AsRecorded`]: the model is written in its trials' lab frame (biorbd `.bioMod`
///   models, whose free root absorbs the lab): marker coordinates are used as recorded, whatever
///   the lab's up axis.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum LabFrame {
    /// Y-up world: the trial's lab is rotated into it by its up axis.
    #[default]
    #[serde(rename = "y-up")]
    YUp,
    /// The trial's lab frame as recorded (no rotation).
    #[serde(rename = "as-recorded")]
    AsRecorded,
}

impl LabFrame {
    /// The name used in model files and summaries: `"y-up"` or `"as-recorded"`.
    pub fn name(self) -> &'static str {
        match self {
            LabFrame::YUp => "y-up",
            LabFrame::AsRecorded => "as-recorded",
        }
    }
}

/// The geometry of a one-parameter motion.
#[derive(Clone, Debug, PartialEq)]
pub enum Geometry {
    /// Rotation by the motion value (radians) about a fixed screw axis (with optional pitch).
    Rotation(Screw),
    /// Translation by the motion value (metres) along a fixed direction.
    Translation(Axis),
    /// Piecewise instantaneous helical axis; the motion value is the table's coordinate.
    Helical(HelicalTable),
}

/// What drives a motion.
#[derive(Clone, Debug, PartialEq)]
pub enum Driver {
    /// A primary motion: the value is the coordinate itself.
    Coordinate(CoordId),
    /// A secondary (combined) motion: the value is `law(q[coordinate])`.
    Coupled {
        /// The primary coordinate that drives it.
        coordinate: CoordId,
        /// The coupling law.
        law: CouplingLaw,
    },
    /// A secondary motion driven by the *elevation* of a spherical motion: the value is
    /// `law(e)`, with `e = ∠(a, R(r) a)` the angle through which the spherical rotation `R(r)`
    /// tilts the axis `a` ([`ElevationSource`]; `docs/model.md` §2). A shoulder girdle follows
    /// the humeral elevation this way (scapulohumeral rhythm).
    Elevation {
        /// Index into [`Figure::elevation_sources`].
        source: u32,
        /// The spherical motion's three coordinates (the elevation depends on all of them).
        coordinates: [CoordId; 3],
        /// The coupling law of the elevation (radians in, the motion's unit out).
        law: CouplingLaw,
    },
}

impl Driver {
    /// The coordinates this motion depends on: one, or the three of a spherical motion for an
    /// elevation driver.
    pub fn coordinates(&self) -> &[CoordId] {
        match self {
            Driver::Coordinate(c) | Driver::Coupled { coordinate: c, .. } => {
                std::slice::from_ref(c)
            }
            Driver::Elevation { coordinates, .. } => coordinates,
        }
    }

    /// `(value, d value / d q)` for the coordinate value `q` (for an elevation driver, `q` is
    /// the elevation and the rate is per radian of it).
    #[inline]
    pub fn eval(&self, q: Real) -> (Real, Real) {
        match self {
            Driver::Coordinate(_) => (q, 1.0),
            Driver::Coupled { law, .. } | Driver::Elevation { law, .. } => law.eval(q),
        }
    }
}

/// The elevation of a spherical motion about a reference axis: `e = ∠(a, R(r) a)` for the
/// motion's rotation `R(r) = exp([r]×)` and a unit axis `a` in the frame before it (for a
/// humerus, its long axis: the angle between the arm and the trunk's vertical). Computed once
/// per forward-kinematics pass, before the joints, so that motions of earlier joints (the
/// shoulder girdle) may follow it.
#[derive(Clone, Debug, PartialEq)]
pub struct ElevationSource {
    /// The spherical motion.
    pub motion: MotionId,
    /// Its rotation-vector coordinates.
    pub coordinates: [CoordId; 3],
    /// The reference axis in the frame before the motion.
    pub axis: Axis,
}

/// One elementary motion of a joint.
// Scalar motions (the large variant) are the common case; boxing them would add an indirection
// to every motion in the FK loop to save memory on the rare spherical ones.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq)]
pub enum MotionKind {
    /// A one-parameter motion (rotation, translation or helical table) driven by one coordinate.
    Scalar {
        /// Its geometry.
        geometry: Geometry,
        /// What drives it.
        driver: Driver,
    },
    /// A free rotation parameterised by a rotation vector (three coordinates, radians), about
    /// the frame origin. Used by the free root; it has no gimbal lock for angles below 2π.
    Spherical {
        /// The rotation-vector coordinates (x, y, z).
        coordinates: [CoordId; 3],
    },
}

/// A named motion of a joint.
#[derive(Clone, Debug, PartialEq)]
pub struct Motion {
    /// Unique name (for a primary motion, usually the coordinate's name).
    pub name: String,
    /// What kind of motion.
    pub kind: MotionKind,
    /// The joint it belongs to.
    pub joint: LinkId,
    /// A structural motion left out of the reported secondary values (one that undoes another
    /// motion's rotation so that a later frame keeps its orientation; `hidden = true` in the
    /// model file).
    pub hidden: bool,
}

impl Motion {
    /// `true` for a secondary (coupled) motion.
    pub fn is_secondary(&self) -> bool {
        matches!(
            self.kind,
            MotionKind::Scalar {
                driver: Driver::Coupled { .. } | Driver::Elevation { .. },
                ..
            }
        )
    }

    /// `true` for a secondary motion that is reported ([`secondary_values`](crate::kinematics::secondary_values)).
    pub fn is_reported_secondary(&self) -> bool {
        self.is_secondary() && !self.hidden
    }
}

/// The joint that carries a link: its frame relative to the parent link and its motions.
///
/// The child link's pose is `world_from_parent · parent_from_joint · M_1(v_1) ⋯ M_k(v_k) · joint_from_child`.
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    /// Unique name (e.g. `knee_r`).
    pub name: String,
    /// The joint frame in the parent link frame (or in the figure frame for a root).
    pub parent_from_joint: Iso3,
    /// The child link frame in the joint's moved frame.
    pub joint_from_child: Iso3,
    /// Motions, applied in order (each in the frame left by the previous ones).
    pub motions: std::ops::Range<u32>,
    /// Optional joint-coordinate-system readout of the joint's motion (reported, not solved).
    pub readout: Option<Readout>,
}

/// A joint-coordinate-system readout: the joint's motion transform decomposed into three
/// Cardan rotations about mutually orthogonal axes (body-fixed, in order) and translations
/// along given axes, all in the joint frame. A helical knee uses it to report its combined
/// adduction and axial rotation under the same names as a coupling-form knee.
#[derive(Clone, Debug, PartialEq)]
pub struct Readout {
    /// The three rotation axes, in order (mutually orthogonal).
    pub rotation_axes: [Axis; 3],
    /// Names of the three angles.
    pub rotation_names: [String; 3],
    /// Translations: name and axis (components of the motion's translation along each axis).
    pub translations: Vec<(String, Axis)>,
    /// When set, the readout decomposes the link's orientation relative to this link
    /// (`R_refᵀ R_link`, both link frames) instead of the joint's own motion transform: the
    /// humerus relative to the torso across the shoulder girdle, the forearm relative to the
    /// humerus including its carrying-angle frame. Such a readout has no translations.
    pub relative_to: Option<LinkId>,
    /// An elevation reported after the angles: name and axis `a` (in the joint frame, or the
    /// reference link's), the value `∠(a, R a)` of the decomposed rotation `R`.
    pub elevation: Option<(String, Axis)>,
}

/// A rigid segment with a local frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Link {
    /// Unique name (e.g. `tibia_r`).
    pub name: String,
    /// Parent link, `None` for a root (attached to the figure frame).
    pub parent: Option<LinkId>,
}

/// A model marker: a point fixed in a link frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Marker {
    /// Unique name (e.g. `RKNE`).
    pub name: String,
    /// The link it is attached to.
    pub link: LinkId,
    /// Position in the link frame (`link_from_marker`), metres.
    pub offset: Vec3,
    /// Bony landmarks flagged fixed keep their offsets in calibration.
    pub fixed: bool,
}

/// Global parameters of the figure (paper §3: properties of the figure as a whole).
#[derive(Clone, Debug, PartialEq, Default)]
pub struct FigureParameters {
    /// Standing height, metres.
    pub height: Option<Real>,
    /// Body mass, kilograms.
    pub mass: Option<Real>,
    /// Free-form description.
    pub description: String,
}

/// One Jacobian column contribution: a unit twist (in world) of a motion with respect to one
/// coordinate. A scalar motion has one, a spherical or elevation-driven motion three.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct DofRef {
    pub motion: MotionId,
    /// Which of the motion's coordinates (0 for scalar motions, 0..3 for spherical and
    /// elevation-driven motions).
    pub slot: u8,
    pub coordinate: CoordId,
}

/// The figure: an immutable, validated model (`Send + Sync`). Algorithms take `&Figure` and a
/// caller-owned [`FigureData`](crate::kinematics::FigureData).
///
/// Links are ordered parents first (`parent(i) < i`); link `i` hangs on joint `i`.
///
/// ```
/// let fig = anatomik::model::Figure::builtin("anatomical").unwrap();
/// assert!(fig.coordinate_id("knee_flexion_r").is_ok());
/// ```
#[derive(Clone, Debug)]
pub struct Figure {
    pub(crate) name: String,
    pub(crate) parameters: FigureParameters,
    pub(crate) world_from_figure: Iso3,
    pub(crate) lab_frame: LabFrame,
    pub(crate) links: Vec<Link>,
    pub(crate) joints: Vec<Joint>,
    pub(crate) motions: Vec<Motion>,
    pub(crate) coordinates: Vec<Coordinate>,
    /// Coupled coordinates (functions of primary ones), in declaration order.
    pub(crate) dependents: Vec<DependentCoordinate>,
    pub(crate) markers: Vec<Marker>,
    /// Elevations of spherical motions that drive secondary motions ([`Driver::Elevation`]).
    pub(crate) elevation_sources: Vec<ElevationSource>,
    /// DOF references (Jacobian column contributions), in motion order.
    pub(crate) dofs: Vec<DofRef>,
    /// For each motion, its first index in `dofs`.
    pub(crate) motion_dofs: Vec<u32>,
    /// For each link, the DOFs of its own joint and its parent: the kinematic support of a
    /// link (every DOF between the figure frame and it) can be walked up this table, which
    /// costs O(links) memory whatever the depth (a flattened list for every link was
    /// O(links × depth): 1.2 GB for a 16 000-link chain, issue #10).
    pub(crate) link_dofs: Vec<LinkDofs>,
    /// The supports of the links that carry markers, flattened (root first), when that takes
    /// at most [`FLAT_SUPPORT_MAX`] entries (always, for human models: a few hundred): the
    /// Jacobian loops then run over one slice per marker, as before issue #10 (walking the
    /// table instead costs 6.8 % more instructions in the anatomical model's Jacobian, 1.8 % in
    /// a whole solve: `examples/kinematics_loop.rs` under callgrind). Empty otherwise
    /// (`flat_range` too), and [`Figure::support`] walks `link_dofs`.
    pub(crate) flat_support: Vec<u32>,
    /// Per link, its range in `flat_support` (`start == end` for links without markers).
    pub(crate) flat_range: Vec<(u32, u32)>,
    /// `0, 1, …, dofs − 1`: the DOFs of a joint as a slice, for walking the supports.
    pub(crate) dof_ids: Vec<u32>,
    /// DOF-less links folded into constant transforms (issue #15): what forward kinematics
    /// walks, and where each link and marker sits on a moving link.
    pub(crate) folding: Folding,
    pub(crate) names: Names,
}

/// The figure with its DOF-less links folded away (issue #15; `docs/model.md` § Folded
/// links). A link whose joint has no motion (an imported model's "ghost" segments, welds,
/// fixed offsets) moves rigidly with its nearest ancestor that has one, its *anchor*; forward
/// kinematics then walks only the moving joints, each placed directly on its anchor, and every
/// marker is re-expressed on the anchor of its link. The folded links' poses stay available:
/// [`FigureData::world_from_link`](crate::kinematics::FigureData::world_from_link) composes
/// them on demand from the anchor's pose and the constant.
#[derive(Clone, Debug, Default)]
pub(crate) struct Folding {
    /// Which folding this is: unique per [`Figure::fold`] (clones share it, with the same
    /// tables). A `FigureData` keeps a copy of `placement` and refreshes it in forward
    /// kinematics when the id differs (a figure rescaled in place).
    pub id: u64,
    /// Per link: its anchor (itself for a moving link; the number of links, the figure
    /// frame's slot in `FigureData`'s poses, when no ancestor moves) and `anchor_from_link`.
    pub placement: Vec<(u32, Iso3)>,
    /// The moving links, parents first: `(link, anchor of its parent, anchor_from_joint)`,
    /// where `anchor_from_joint = anchor_from_parent · parent_from_joint`.
    pub moving: Vec<(u32, u32, Iso3)>,
    /// Per marker: its link's anchor and the marker's position in the anchor frame.
    pub markers: Vec<(u32, Vec3)>,
}

/// The most entries [`Figure::flat_support`] may hold (256 KiB).
const FLAT_SUPPORT_MAX: usize = 1 << 16;

impl Folding {
    /// A fresh [`Folding::id`].
    fn next_id() -> u64 {
        static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
        NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
    }
}

/// One link's entry in [`Figure::link_dofs`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) struct LinkDofs {
    /// The DOFs of the link's joint: `dofs[start..end]`.
    pub start: u32,
    pub end: u32,
    /// The nearest ancestor whose joint has DOFs (links without any are skipped), or
    /// [`LinkDofs::ROOT`].
    pub parent: u32,
}

impl LinkDofs {
    /// No further ancestor.
    pub const ROOT: u32 = u32::MAX;
}

/// The kinematic support of a link as DOF ranges: its own joint's, then each ancestor's that
/// has DOFs, up to the root. Returned by [`Figure::support_segments`]; allocates nothing.
#[derive(Clone, Debug)]
pub(crate) struct SupportSegments<'a> {
    table: &'a [LinkDofs],
    /// The next link to visit ([`LinkDofs::ROOT`]: none).
    link: u32,
}

/// The flattened supports of the links that carry markers ([`Figure::flat_supports`]).
#[derive(Clone, Copy, Debug)]
pub(crate) struct FlatSupports<'a> {
    dofs: &'a [u32],
    range: &'a [(u32, u32)],
}

impl<'a> FlatSupports<'a> {
    /// The support of a link that carries markers, root first (empty for other links).
    #[inline]
    pub(crate) fn of(&self, link: LinkId) -> &'a [u32] {
        let (a, b) = self.range[link.index()];
        &self.dofs[a as usize..b as usize]
    }
}

/// The DOF indices that move a link ([`Figure::support`]): a slice of the flattened table,
/// or, walking up `link_dofs`, one slice of `dof_ids` per ancestor. Either way the
/// per-element step is a slice iterator's. Allocates nothing.
#[derive(Clone, Debug)]
pub(crate) struct Support<'a> {
    it: std::slice::Iter<'a, u32>,
    table: &'a [LinkDofs],
    ids: &'a [u32],
    /// The next link to visit ([`LinkDofs::ROOT`]: none).
    link: u32,
}

impl Support<'_> {
    /// Moves to the next ancestor's DOFs and returns the first; `None` at the root.
    #[cold]
    fn refill(&mut self) -> Option<usize> {
        loop {
            let l = *self.table.get(self.link as usize)?;
            self.link = l.parent;
            self.it = self.ids.get(l.start as usize..l.end as usize)?.iter();
            if let Some(&d) = self.it.next() {
                return Some(d as usize);
            }
        }
    }
}

impl Iterator for Support<'_> {
    type Item = usize;

    #[inline]
    fn next(&mut self) -> Option<usize> {
        match self.it.next() {
            Some(&d) => Some(d as usize),
            None => self.refill(),
        }
    }
}

impl Iterator for SupportSegments<'_> {
    type Item = std::ops::Range<usize>;

    #[inline]
    fn next(&mut self) -> Option<Self::Item> {
        let l = self.table.get(self.link as usize)?;
        self.link = l.parent;
        Some(l.start as usize..l.end as usize)
    }
}

#[derive(Clone, Debug, Default)]
pub(crate) struct Names {
    pub links: HashMap<String, LinkId>,
    pub joints: HashMap<String, LinkId>,
    pub coordinates: HashMap<String, CoordId>,
    pub markers: HashMap<String, MarkerId>,
    pub motions: HashMap<String, MotionId>,
    /// Coupled coordinates: index into `Figure::dependents`.
    pub dependents: HashMap<String, usize>,
}

/// A name that is not in the figure.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("the figure has no {kind} named {name:?}{note}")]
pub struct UnknownName {
    /// "link", "coordinate", "marker", …
    pub kind: &'static str,
    /// The name asked for.
    pub name: String,
    /// What the name is instead, when the figure knows it (`"; it is a coupled coordinate, a
    /// function of knee_angle_r"`), else empty.
    pub note: String,
}

fn lookup<T: Copy>(
    map: &HashMap<String, T>,
    kind: &'static str,
    name: &str,
) -> Result<T, UnknownName> {
    map.get(name).copied().ok_or_else(|| UnknownName {
        kind,
        name: name.to_owned(),
        note: String::new(),
    })
}

impl Figure {
    /// The figure's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Global parameters.
    pub fn parameters(&self) -> &FigureParameters {
        &self.parameters
    }

    /// The transform from the figure frame to the world.
    pub fn world_from_figure(&self) -> &Iso3 {
        &self.world_from_figure
    }

    /// The frame the model's world is written in: how trial coordinates enter it.
    pub fn lab_frame(&self) -> LabFrame {
        self.lab_frame
    }

    /// Links, parents first.
    pub fn links(&self) -> &[Link] {
        &self.links
    }

    /// Joints; joint `i` carries link `i`.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// Every motion, grouped by joint in link order.
    pub fn motions(&self) -> &[Motion] {
        &self.motions
    }

    /// Motions of one joint.
    pub fn joint_motions(&self, link: LinkId) -> &[Motion] {
        let r = &self.joints[link.index()].motions;
        &self.motions[r.start as usize..r.end as usize]
    }

    /// Primary coordinates, in `q` order.
    pub fn coordinates(&self) -> &[Coordinate] {
        &self.coordinates
    }

    /// Coupled (dependent) coordinates: functions of primary coordinates, not in `q`.
    pub fn dependents(&self) -> &[DependentCoordinate] {
        &self.dependents
    }

    /// A coupled coordinate by name.
    pub fn dependent(&self, name: &str) -> Option<&DependentCoordinate> {
        self.names
            .dependents
            .get(name)
            .map(|&i| &self.dependents[i])
    }

    /// Markers.
    pub fn markers(&self) -> &[Marker] {
        &self.markers
    }

    /// The elevations of spherical motions that drive secondary motions
    /// ([`Driver::Elevation`]), in the order forward kinematics computes them.
    pub fn elevation_sources(&self) -> &[ElevationSource] {
        &self.elevation_sources
    }

    /// Number of primary coordinates (the length of `q`).
    pub fn nq(&self) -> usize {
        self.coordinates.len()
    }

    /// The default configuration.
    pub fn default_q(&self) -> nalgebra::DVector<Real> {
        nalgebra::DVector::from_iterator(self.nq(), self.coordinates.iter().map(|c| c.default))
    }

    /// The solver bounds of every coordinate ([`Coordinate::bounds`]: the range where it
    /// clamps, unbounded elsewhere), lower and upper.
    pub fn bounds(&self) -> (nalgebra::DVector<Real>, nalgebra::DVector<Real>) {
        let lo = nalgebra::DVector::from_iterator(
            self.nq(),
            self.coordinates.iter().map(|c| c.bounds().0),
        );
        let hi = nalgebra::DVector::from_iterator(
            self.nq(),
            self.coordinates.iter().map(|c| c.bounds().1),
        );
        (lo, hi)
    }

    /// Link id by name.
    ///
    /// # Errors
    /// [`UnknownName`] when absent.
    pub fn link_id(&self, name: &str) -> Result<LinkId, UnknownName> {
        lookup(&self.names.links, "link", name)
    }

    /// Joint (= the link it carries) by joint name.
    ///
    /// # Errors
    /// [`UnknownName`] when absent.
    pub fn joint_id(&self, name: &str) -> Result<LinkId, UnknownName> {
        lookup(&self.names.joints, "joint", name)
    }

    /// Coordinate id by name.
    ///
    /// # Errors
    /// [`UnknownName`] when absent.
    pub fn coordinate_id(&self, name: &str) -> Result<CoordId, UnknownName> {
        lookup(&self.names.coordinates, "coordinate", name).map_err(|mut e| {
            if let Some(d) = self.dependent(name) {
                e.note = format!(
                    "; it is a coupled coordinate, a function of {} (not solved for)",
                    self.coordinates[d.independent.index()].name
                );
            }
            e
        })
    }

    /// Marker id by name.
    ///
    /// # Errors
    /// [`UnknownName`] when absent.
    pub fn marker_id(&self, name: &str) -> Result<MarkerId, UnknownName> {
        lookup(&self.names.markers, "marker", name)
    }

    /// Motion id by name.
    ///
    /// # Errors
    /// [`UnknownName`] when absent.
    pub fn motion_id(&self, name: &str) -> Result<MotionId, UnknownName> {
        lookup(&self.names.motions, "motion", name)
    }

    /// The secondary (coupled and elevation-driven) motions, in model order.
    pub fn secondary_motions(&self) -> impl Iterator<Item = (MotionId, &Motion)> {
        self.motions
            .iter()
            .enumerate()
            .filter(|(_, m)| m.is_secondary())
            .map(|(i, m)| (MotionId(i as u32), m))
    }

    /// The DOF indices (into [`FigureData`](crate::kinematics::FigureData)'s twists) that move
    /// `link`, as ranges: its joint's, then each ancestor's up to the root.
    #[inline]
    pub(crate) fn support_segments(&self, link: LinkId) -> SupportSegments<'_> {
        SupportSegments {
            table: &self.link_dofs,
            link: link.0,
        }
    }

    /// The flattened supports of the marker-carrying links, when the figure keeps them
    /// ([`Figure::flat_support`]).
    #[inline]
    pub(crate) fn flat_supports(&self) -> Option<FlatSupports<'_>> {
        (!self.flat_range.is_empty()).then_some(FlatSupports {
            dofs: &self.flat_support,
            range: &self.flat_range,
        })
    }

    /// The DOF indices that move `link`: root first from the flattened table when the link
    /// carries markers and the table exists, else walked up from the link
    /// ([`Figure::support_segments`]).
    #[inline]
    pub(crate) fn support(&self, link: LinkId) -> Support<'_> {
        let (flat, walk) = match self.flat_range.get(link.index()) {
            Some(&(a, b)) if a < b => (&self.flat_support[a as usize..b as usize], LinkDofs::ROOT),
            _ => (&[][..], link.0),
        };
        Support {
            it: flat.iter(),
            table: &self.link_dofs,
            ids: &self.dof_ids,
            link: walk,
        }
    }

    /// This figure with more markers (landmarks a keypoint set needs, for instance), appended
    /// after the figure's own; their ids follow in order.
    ///
    /// # Errors
    /// A marker whose name the figure already has, or whose link is not the figure's, or whose
    /// offset is not finite: the name of the marker.
    ///
    /// ```
    /// use anatomik::model::{Figure, Marker};
    /// let fig = Figure::builtin("hinge")?;
    /// let knee = Marker { name: "kp:RKnee".into(), link: fig.link_id("femur_r")?,
    ///     offset: fig.joints()[fig.link_id("tibia_r")?.index()].parent_from_joint.translation.vector,
    ///     fixed: false };
    /// let with = fig.with_markers(vec![knee])?;
    /// assert_eq!(with.markers().len(), fig.markers().len() + 1);
    /// assert!(with.marker_id("kp:RKnee").is_ok());
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn with_markers(&self, markers: Vec<Marker>) -> Result<Figure, UnknownName> {
        let mut fig = self.clone();
        for m in markers {
            if fig.names.markers.contains_key(&m.name)
                || m.link.index() >= fig.links.len()
                || !m.offset.iter().all(|v| v.is_finite())
            {
                return Err(UnknownName {
                    kind: "new marker (unique, on a link, finite offset)",
                    name: m.name,
                    note: String::new(),
                });
            }
            fig.names
                .markers
                .insert(m.name.clone(), MarkerId(fig.markers.len() as u32));
            fig.markers.push(m);
        }
        Ok(fig.finish())
    }

    /// Whether the marker moves when coordinate `c` changes (structurally).
    pub fn marker_depends_on(&self, marker: MarkerId, c: CoordId) -> bool {
        let link = self.markers[marker.index()].link;
        self.support(link).any(|d| self.dofs[d].coordinate == c)
    }

    /// Builds the derived index tables (DOFs, supports). Called by the builder after
    /// validation.
    pub(crate) fn finish(mut self) -> Figure {
        self.dofs.clear();
        self.motion_dofs.clear();
        for (i, m) in self.motions.iter().enumerate() {
            self.motion_dofs.push(self.dofs.len() as u32);
            let id = MotionId(i as u32);
            match &m.kind {
                MotionKind::Scalar { driver, .. } => {
                    for (s, c) in driver.coordinates().iter().enumerate() {
                        self.dofs.push(DofRef {
                            motion: id,
                            slot: s as u8,
                            coordinate: *c,
                        });
                    }
                }
                MotionKind::Spherical { coordinates } => {
                    for (s, c) in coordinates.iter().enumerate() {
                        self.dofs.push(DofRef {
                            motion: id,
                            slot: s as u8,
                            coordinate: *c,
                        });
                    }
                }
            }
        }
        self.motion_dofs.push(self.dofs.len() as u32);
        self.link_dofs.clear();
        for (link, joint) in self.links.iter().zip(&self.joints) {
            // Parents come first, so the parent's entry is final: skip it if it has no DOFs.
            let parent = link.parent.map_or(LinkDofs::ROOT, |p| {
                let e = self.link_dofs[p.index()];
                if e.start < e.end { p.0 } else { e.parent }
            });
            self.link_dofs.push(LinkDofs {
                start: self.motion_dofs[joint.motions.start as usize],
                end: self.motion_dofs[joint.motions.end as usize],
                parent,
            });
        }
        self.dof_ids = (0..self.dofs.len() as u32).collect();
        self.flatten_support();
        self.fold();
        self
    }

    /// Builds [`Figure::folding`]: the anchor of every link, the moving joints placed on their
    /// anchors, and the markers re-expressed on theirs. Called at build and again by whatever
    /// changes a built figure's joint frames or marker offsets in place
    /// ([`Figure::rescale_from`]); the tables are refilled in their buffers (no allocation
    /// when the figure's shape is unchanged), under a new [`Folding::id`].
    pub(crate) fn fold(&mut self) {
        // The figure frame's slot, after the links' poses (`FigureData::world_from_link`).
        let root = self.links.len() as u32;
        let f = &mut self.folding;
        f.placement.clear();
        f.moving.clear();
        f.markers.clear();
        for (l, (link, joint)) in self.links.iter().zip(&self.joints).enumerate() {
            // The parent's anchor and `anchor_from_parent` (the figure frame for a root).
            let (anchor, anchor_from_parent) = match link.parent {
                Some(p) => f.placement[p.index()],
                None => (root, Iso3::identity()),
            };
            let anchor_from_joint = anchor_from_parent * joint.parent_from_joint;
            if joint.motions.is_empty() {
                f.placement
                    .push((anchor, anchor_from_joint * joint.joint_from_child));
            } else {
                f.moving.push((l as u32, anchor, anchor_from_joint));
                f.placement.push((l as u32, Iso3::identity()));
            }
        }
        for m in &self.markers {
            let (anchor, anchor_from_link) = f.placement[m.link.index()];
            let p = anchor_from_link * nalgebra::Point3::from(m.offset);
            f.markers.push((anchor, p.coords));
        }
        f.id = Folding::next_id();
    }

    /// The number of links forward kinematics walks: those whose joint has a motion (the
    /// others are folded into constant transforms, [`Figure::folding`]).
    ///
    /// ```
    /// let fig = anatomik::model::Figure::builtin("anatomical").unwrap();
    /// assert!(fig.moving_links() <= fig.links().len());
    /// ```
    pub fn moving_links(&self) -> usize {
        self.folding.moving.len()
    }

    /// Fills `flat_support` for the links that carry markers, if that fits in
    /// [`FLAT_SUPPORT_MAX`] entries.
    fn flatten_support(&mut self) {
        self.flat_support.clear();
        self.flat_range.clear();
        let mut carries = vec![false; self.links.len()];
        for m in &self.markers {
            carries[m.link.index()] = true;
        }
        // Support length per link, parents first; saturating, so a huge chain only says "too big".
        let mut len = vec![0usize; self.links.len()];
        let mut total = 0usize;
        for (l, link) in self.links.iter().enumerate() {
            let own = (self.link_dofs[l].end - self.link_dofs[l].start) as usize;
            len[l] = own.saturating_add(link.parent.map_or(0, |p| len[p.index()]));
            if carries[l] {
                total = total.saturating_add(len[l]);
            }
        }
        if total > FLAT_SUPPORT_MAX {
            return;
        }
        let mut segments = Vec::new();
        self.flat_range = vec![(0, 0); self.links.len()];
        for l in (0..self.links.len()).filter(|&l| carries[l]) {
            segments.clear();
            segments.extend(self.support_segments(LinkId(l as u32)));
            let start = self.flat_support.len() as u32;
            for seg in segments.iter().rev() {
                self.flat_support.extend(seg.start as u32..seg.end as u32);
            }
            self.flat_range[l] = (start, self.flat_support.len() as u32);
        }
    }
}
