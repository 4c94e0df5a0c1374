//! Bounded, robust Levenberg–Marquardt for small dense least-squares problems.
//!
//! This crate knows nothing about figures; `anatomik` uses it for inverse kinematics, where it
//! solves problems of 10–40 parameters and 30–200 residuals thousands of times a second from
//! warm starts.
//!
//! - [`Problem`]: set the parameters once, fill the residuals and (when asked) the Jacobian in
//!   the same pass; optionally a [`retract`](Problem::retract) for manifold parameters.
//! - [`LevenbergMarquardt`]: MINPACK's `lmder` trust region (Moré 1978) with diagonal scaling,
//!   box [`Bounds`], robust [`Loss`]es, a choice of [`LinearSolver`], and an [`Observer`] hook.
//!   Built from a validated [`LmConfig`] or [`LmBuilder`].
//! - [`Workspace`]: every buffer, allocated once; a solve allocates nothing.
//! - [`Report`] with a [`Termination`] reason.
//! - [`numdiff`]: finite-difference Jacobians and [`numdiff::check_jacobian`].
//! - [`arrow`]: the same solver for block-arrow problems (many parameter blocks plus one shared
//!   block, as in bundle adjustment), the blocks eliminated by a Schur complement.
//! - `argmin` (feature `argmin`): the solver as an argmin `Solver`.
//!
//! The algorithm, with formulas, is in `docs/solver.md`.
//!
//! # Example
//!
//! Fit `y = a · exp(b t)` to data with one gross outlier, with a Cauchy loss:
//!
//! ```
//! use anatomik_solvers::{EvalError, LevenbergMarquardt, Loss, Problem, Workspace};
//! use nalgebra::{DMatrix, DVector};
//!
//! struct ExpFit { t: Vec<f64>, y: Vec<f64> }
//!
//! impl Problem for ExpFit {
//!     fn num_params(&self) -> usize { 2 }
//!     fn num_residuals(&self) -> usize { self.t.len() }
//!     fn evaluate(&mut self, x: &DVector<f64>, r: &mut DVector<f64>, mut j: Option<&mut DMatrix<f64>>)
//!         -> Result<(), EvalError> {
//!         for (i, (&t, &y)) in self.t.iter().zip(&self.y).enumerate() {
//!             let e = (x[1] * t).exp();
//!             r[i] = x[0] * e - y;
//!             if let Some(j) = j.as_deref_mut() {
//!                 j[(i, 0)] = e;
//!                 j[(i, 1)] = x[0] * t * e;
//!             }
//!         }
//!         Ok(())
//!     }
//! }
//!
//! let t: Vec<f64> = (0..20).map(|i| i as f64 * 0.1).collect();
//! let mut y: Vec<f64> = t.iter().map(|t| 2.0 * (0.5 * t).exp()).collect();
//! y[7] += 10.0;                                    // an outlier
//! let mut problem = ExpFit { t, y };
//!
//! let lm = LevenbergMarquardt::builder().loss(Loss::Cauchy { scale: 0.1 }).build()?;
//! let mut ws = Workspace::new(2, 20);              // reuse across solves
//! let mut x = DVector::from_vec(vec![1.0, 0.0]);
//! let report = lm.minimize(&mut problem, &mut x, None, &mut ws);
//! assert!(report.termination.is_success());
//! assert!((x[0] - 2.0).abs() < 1e-3 && (x[1] - 0.5).abs() < 1e-3);
//! # Ok::<(), anatomik_solvers::ConfigError>(())
//! ```

pub mod arrow;
mod bounds;
mod config;
mod linalg;
mod lm;
mod loss;
pub mod numdiff;
mod problem;
mod report;
mod workspace;

#[cfg(feature = "argmin")]
pub mod argmin;

pub use bounds::Bounds;
pub use config::{ConfigError, LinearSolver, LmBuilder, LmConfig};
pub use lm::LevenbergMarquardt;
pub use loss::Loss;
pub use problem::{EvalError, Problem, zero_jacobian};
pub use report::{IterationState, NoObserver, Observer, ObserverAction, Report, Termination};
pub use workspace::Workspace;
