//! Integration tests: one binary, one module per area.

mod common;

mod batch;
mod calibration;
mod calibration_motion;
mod cli;
mod compare;
mod golden_opensim;
mod ik;
mod ik_biorbd;
mod ik_problem;
mod io_biomod;
mod io_bvh;
mod io_c3d;
mod io_mot;
mod io_opensim_setup;
mod io_osim;
mod io_trc;
mod keypoints;
mod kinematics;
mod limits;
mod model;
mod opensim_oracle;
mod regression;
mod report_browser;
mod retarget;
mod view;
mod whole_body;
