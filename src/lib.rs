#![doc = include_str!("../README.md")]

pub mod batch;
pub mod ik;
pub mod io;
pub mod kinematics;
pub mod limits;
pub mod math;
pub mod model;
pub mod report;
pub mod signal;

pub use math::Real;
