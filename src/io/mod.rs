//! File formats: one module per format. Units are converted here, once, to SI and radians.
//!
//! `io` knows nothing about figures: readers produce plain data ([`MarkerTrajectories`],
//! motion tables, [`ModelFile`](crate::model::ModelFile)s from other tools' model formats)
//! that `ik` joins with a model.

mod atomic;
pub mod biomod;
pub mod bvh;
pub mod c3d;
pub mod camera;
pub mod csv;
mod import;
pub mod keypoints;
mod markers;
pub mod mot;
pub mod opensim_scale;
pub mod opensim_setup;
pub mod osim;
pub mod trc;
mod xml;

pub use atomic::{temporary_owner, write_atomic, write_bytes_atomic};
pub use import::{ImportNote, ImportReport};
pub use markers::{
    LengthUnit, MAX_LAB_DISTANCE_M, MAX_MEDIAN_SPAN_M, MIN_MEDIAN_SPAN_M, MarkerTrajectories,
    PlausibilityError, PointKind, TimeWindow, UnitSource, UpAxis, Warning, check_plausibility,
    infer_length_unit,
};
