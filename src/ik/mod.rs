//! Inverse kinematics: marker sets map trial labels to model markers; a per-frame tracking
//! problem (weighted squared marker error over the primary coordinates, OpenSim's objective) is
//! solved by `anatomik-solvers`' bounded Levenberg–Marquardt, frame by frame with warm starts and
//! robust cold starts.
//!
//! Observations are 3D marker positions or 2D projections in calibrated cameras
//! ([`ObservationKind`]); both enter the same problem as residual blocks.

pub mod calibration;
mod chunked;
pub mod functional;
mod lab;
mod markerset;
mod observation;
pub mod opensim;
mod problem;
pub mod synthetic;
mod trial;

pub use calibration::{
    Calibration, CalibrationError, CalibrationOptions, CalibrationReport, FunctionalTrial,
    MarkerFit, SegmentScale, average_frames, calibrate, calibrate_functional, scale_model,
};
pub use chunked::{CHUNK_OVERLAP, solve_trial_chunked};
pub use functional::{FunctionalCentre, functional_joint_centre};
pub use lab::{LabDecidedBy, LabRotation, LabToWorld, lab_to_world};
pub use markerset::{
    MappedMarker, MarkerMap, MarkerSet, MarkerSetEntry, MarkerSetError, MarkerSetFile,
    MarkerSetHeader, Measurement,
};
pub use observation::{Camera, Observation, ObservationKind, Pinhole};
pub use problem::{CoordinateTask, TrackingProblem};
pub use trial::{
    BOUND_CONTACT_FRACTION, BoundContact, BoundSide, FrameReport, FrameStatus, IkError, IkOptions,
    NoSolution, TrialSolution, WEIGHT_RATIO_WARN, evaluate_configurations, max_weight_ratio,
    solve_trial,
};
