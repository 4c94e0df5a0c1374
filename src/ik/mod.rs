//! Inverse kinematics: marker sets map trial labels to model markers; a per-frame tracking
//! problem (weighted squared marker error over the primary coordinates, OpenSim's objective) is
//! solved by `anatomik-solvers`' bounded Levenberg–Marquardt, frame by frame with warm starts and
//! robust cold starts.
//!
//! Observations are 3D marker positions or 2D projections in calibrated cameras
//! ([`ObservationKind`]); both enter the same problem as residual blocks.

pub mod calibration;
pub mod camera;
mod chunked;
pub mod detect;
pub mod functional;
pub mod keypoints;
mod lab;
mod label_swaps;
mod markerset;
mod observation;
pub mod opensim;
mod problem;
pub mod retarget;
pub mod synthetic;
mod trial;

pub use calibration::{
    Calibration, CalibrationError, CalibrationOptions, CalibrationReport, CalibrationSource,
    FunctionalTrial, JointCentreFit, MarkerFit, MotionOptions, SegmentScale, average_frames,
    calibrate, calibrate_functional, calibrate_motion, scale_model,
};
pub use camera::{camera_in_world, triangulate};
pub use chunked::{CHUNK_OVERLAP, solve_trial_chunked};
pub use detect::{Detection, detect_markerset};
pub use functional::{FunctionalCentre, functional_joint_centre};
pub use keypoints::{
    KeypointSet, KeypointSetError, KeypointTrial, Landmarks, MixedMarkers, solve_keypoints,
};
pub use lab::{LabDecidedBy, LabRotation, LabToWorld, lab_to_world};
pub use label_swaps::{LabelSwap, SWAP_JUMP, SWAP_STAY, detect_label_swaps};
pub use markerset::{
    MappedMarker, MarkerMap, MarkerSet, MarkerSetEntry, MarkerSetError, MarkerSetFile,
    MarkerSetHeader, Measurement,
};
pub use observation::{Camera, METRES_PER_PIXEL, Observation, ObservationKind, Projection};
pub use problem::{CoordinateTask, TrackingProblem};
pub use retarget::{
    FigureBvhOptions, RetargetError, RetargetFigure, RetargetOptions, RetargetReport, Retargeted,
    SkeletonLandmarks, SkeletonMapping, figure_bvh, joint_translates, retarget,
};
pub use trial::{
    BOUND_CONTACT_FRACTION, BoundContact, BoundSide, FrameReport, FrameSource, FrameStatus,
    IkError, IkOptions, NoSolution, TrialSolution, WEIGHT_RATIO_WARN, evaluate_configurations,
    max_weight_ratio, solve_observations, solve_trial,
};
