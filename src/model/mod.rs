//! The figure model (paper §3): an immutable [`Figure`] of links, joints, motions, primary
//! coordinates and markers, its TOML file format, and the built-in lower-body models.
//!
//! A joint is a sequence of elementary motions. Each is a rotation about a fixed helical axis,
//! a translation, a piecewise instantaneous helical axis ([`HelicalTable`]) or a free rotation,
//! and is driven either directly by a primary coordinate or, for a secondary (combined) motion,
//! through a [`CouplingLaw`] of one. Only primary coordinates are parameters of the figure.
//!
//! ```
//! use anatomik::model::Figure;
//! let fig = Figure::builtin("anatomical").unwrap();
//! let knee = fig.coordinate_id("knee_flexion_r").unwrap();
//! assert_eq!(fig.coordinates()[knee.index()].name, "knee_flexion_r");
//! ```

pub mod builtin;
mod figure;
mod file;
pub(crate) use file::toml_error_message;
mod helical;
mod law;
mod scaling;
pub mod walker;

pub use builtin::{BUILTIN_MODELS, builtin_source};
pub use figure::{
    CoordId, Coordinate, DependentCoordinate, Driver, Figure, FigureParameters, Geometry, Joint,
    LabFrame, Link, LinkId, Marker, MarkerId, Motion, MotionId, MotionKind, Quantity, Readout,
    UnknownName,
};
pub use file::{
    AngleUnit, AxisSpec, CoordinateSection, CoupledSpec, CouplingSpec, Empty, FigureSection,
    FileLength, FrameSpec, HelicalSpec, JointSection, LinkSection, MarkerSection, ModelError,
    ModelFile, ModelWarning, MotionSection, NamedAxis, ReadoutSpec, SplineSpec, StepSpec,
    UnitsSection,
};
pub use helical::{HelicalError, HelicalStep, HelicalTable};
pub use law::{CouplingLaw, CubicSpline, SplineError, SplineKind};
pub use scaling::ScaleError;
