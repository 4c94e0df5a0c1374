//! The solver's contract: warm-started IK-size solves, Jacobian checks through the retraction,
//! the observer, evaluation failures, invalid input, workspace reuse and the report.

use anatomik_solvers::{
    ConfigError, EvalError, IterationState, LevenbergMarquardt, LinearSolver, Loss, ObserverAction,
    Problem, Termination, Workspace, numdiff,
};
use nalgebra::{DMatrix, DVector};

use crate::chain::{Chain, NUM_PARAMS, NUM_RESIDUALS};
use crate::problems::{Mgh, all};
use crate::robust::rigid;

fn rosenbrock() -> Mgh {
    all().into_iter().find(|p| p.number == 1).unwrap()
}

#[test]
fn ik_size_chain_converges_from_a_warm_start_in_a_few_iterations() {
    for solver in [LinearSolver::Cholesky, LinearSolver::Qr] {
        let lm = LevenbergMarquardt::builder()
            .linear_solver(solver)
            .build()
            .unwrap();
        let tight = LevenbergMarquardt::builder()
            .linear_solver(solver)
            .tolerances(0.0)
            .build()
            .unwrap();
        let mut ws = Workspace::new(NUM_PARAMS, NUM_RESIDUALS);
        for seed in 0..5 {
            let truth = Chain::truth(seed);
            let mut chain = Chain::new(seed, &truth, 1e-3);
            // The least-squares optimum near the truth (the noise moves it 0.01–0.02 away),
            // solved to machine precision from the truth itself.
            let mut optimum = truth.clone();
            tight.minimize(&mut chain, &mut optimum, None, &mut ws);
            let start = Chain::perturb(&truth, seed, 0.05);
            let mut x = start.clone();
            let report = lm.minimize(&mut chain, &mut x, None, &mut ws);
            assert!(report.termination.is_success(), "{report:?}");
            assert!(report.iterations <= 6, "{solver:?} seed {seed}: {report:?}");
            // From a start 0.03–0.05 away to the optimum within 1e-8 (measured ≤ 1.5e-9).
            assert!((&start - &optimum).amax() > 0.02);
            let err = (&x - &optimum).amax();
            assert!(err < 1e-8, "{solver:?} seed {seed}: {err}");
            // Residuals are at the noise level (1 mm per coordinate, uniform).
            assert!(report.final_cost < 0.5 * NUM_RESIDUALS as f64 * 1e-6);
        }
    }
}

#[test]
fn chain_and_manifold_jacobians_match_finite_differences() {
    let truth = Chain::truth(3);
    let mut chain = Chain::new(3, &truth, 1e-3);
    let c = numdiff::check_jacobian(&mut chain, &truth, 1e-6);
    assert!(c.is_within(1e-8), "{} at {:?}", c.max_rel_error, c.worst);
    // The rigid problem's Jacobian is with respect to a right perturbation exp(δ) of the
    // rotation: numdiff differentiates through `retract`, so it checks exactly that.
    let (mut rigid, _, _) = rigid(&[], 2.9);
    let x = DVector::from_vec(vec![0.4, -2.1, 1.7, 0.1, 0.2, 0.3]);
    let c = numdiff::check_jacobian(&mut rigid, &x, 1e-6);
    assert!(c.is_within(1e-8), "{} at {:?}", c.max_rel_error, c.worst);
    for one_sided in [numdiff::jacobian_forward, numdiff::jacobian_backward] {
        let j = one_sided(&mut rigid, &x, 1e-8);
        assert!((&j - &c.analytic).amax() < 1e-6);
    }
}

#[test]
fn a_failed_evaluation_fills_numdiff_columns_with_nan() {
    struct FailsAbove(f64);
    impl Problem for FailsAbove {
        fn num_params(&self) -> usize {
            1
        }
        fn num_residuals(&self) -> usize {
            1
        }
        fn evaluate(
            &mut self,
            x: &DVector<f64>,
            r: &mut DVector<f64>,
            j: Option<&mut DMatrix<f64>>,
        ) -> Result<(), EvalError> {
            if x[0] > self.0 {
                return Err(EvalError);
            }
            r[0] = x[0];
            if let Some(j) = j {
                j[(0, 0)] = 1.0;
            }
            Ok(())
        }
    }
    let x = DVector::from_vec(vec![1.0]);
    assert!(numdiff::jacobian_central(&mut FailsAbove(1.0), &x, 1e-6)[(0, 0)].is_nan());
    assert!(
        (numdiff::jacobian_backward(&mut FailsAbove(1.0), &x, 1e-6)[(0, 0)] - 1.0).abs() < 1e-9
    );
    assert!(!numdiff::check_jacobian(&mut FailsAbove(1.0), &x, 1e-6).is_within(1.0));
}

#[test]
fn observer_sees_each_iteration_and_can_stop() {
    let lm = LevenbergMarquardt::builder()
        .tolerances(1e-14)
        .build()
        .unwrap();
    let mut p = rosenbrock();
    let mut seen: Vec<(usize, f64)> = Vec::new();
    let mut x = p.x0();
    let report = lm.minimize_observed(
        &mut p,
        &mut x,
        None,
        &mut Workspace::new(2, 2),
        &mut |s: &IterationState<'_>| {
            seen.push((s.iteration, s.cost));
            ObserverAction::Continue
        },
    );
    assert!(report.termination.is_success());
    assert_eq!(seen.first().unwrap(), &(0, report.initial_cost));
    assert_eq!(
        seen.last().unwrap().1.to_bits(),
        report.final_cost.to_bits()
    );
    assert!(
        seen.windows(2)
            .all(|w| w[1].0 == w[0].0 + 1 && w[1].1 <= w[0].1)
    );

    let mut x = p.x0();
    let report = lm.minimize_observed(
        &mut p,
        &mut x,
        None,
        &mut Workspace::new(2, 2),
        &mut |s: &IterationState<'_>| {
            if s.iteration == 2 {
                ObserverAction::Stop
            } else {
                ObserverAction::Continue
            }
        },
    );
    assert_eq!(report.termination, Termination::StoppedByObserver);
    assert_eq!(report.iterations, 2);
    assert!(!report.termination.is_success());
}

/// Rosenbrock that cannot be evaluated where `x₀ > limit` (or, with `nan`, returns NaN there).
struct Fenced {
    inner: Mgh,
    limit: f64,
    nan: bool,
}

impl Problem for Fenced {
    fn num_params(&self) -> usize {
        2
    }
    fn num_residuals(&self) -> usize {
        2
    }
    fn evaluate(
        &mut self,
        x: &DVector<f64>,
        r: &mut DVector<f64>,
        j: Option<&mut DMatrix<f64>>,
    ) -> Result<(), EvalError> {
        if x[0] > self.limit {
            if self.nan {
                r.fill(f64::NAN);
                return Ok(());
            }
            return Err(EvalError);
        }
        self.inner.evaluate(x, r, j)
    }
}

#[test]
fn failed_trial_points_shrink_the_step_and_a_failed_start_stops() {
    let lm = LevenbergMarquardt::builder()
        .tolerances(1e-14)
        .build()
        .unwrap();
    for nan in [false, true] {
        let mut p = Fenced {
            inner: rosenbrock(),
            limit: 1.2,
            nan,
        };
        let mut x = p.inner.x0();
        let report = lm.minimize(&mut p, &mut x, None, &mut Workspace::new(2, 2));
        assert!(report.termination.is_success(), "{report:?}");
        assert!((x[0] - 1.0).abs() < 1e-8 && (x[1] - 1.0).abs() < 1e-8);

        let mut x = DVector::from_vec(vec![2.0, 1.0]);
        let report = lm.minimize(&mut p, &mut x, None, &mut Workspace::new(2, 2));
        assert_eq!(report.termination, Termination::EvaluationFailed);
        assert!(report.initial_cost.is_nan());
        assert_eq!(report.evaluations, 1);
    }
}

#[test]
fn invalid_input_is_reported_without_evaluating() {
    let lm = LevenbergMarquardt::builder()
        .loss(Loss::Huber { scale: 1.0 })
        .loss_block_size(3)
        .build()
        .unwrap();
    let mut p = rosenbrock(); // m = 2 is not a multiple of 3
    let mut x = p.x0();
    let report = lm.minimize(&mut p, &mut x, None, &mut Workspace::new(2, 2));
    assert_eq!(report.termination, Termination::InvalidInput);
    assert_eq!(report.evaluations, 0);

    let lm = LevenbergMarquardt::default();
    for mut x in [
        DVector::from_vec(vec![1.0]),
        DVector::from_vec(vec![f64::NAN, 1.0]),
    ] {
        let before = x.clone();
        let report = lm.minimize(&mut p, &mut x, None, &mut Workspace::new(2, 2));
        assert_eq!(report.termination, Termination::InvalidInput);
        assert_eq!(x.len(), before.len());
    }
    let mut x = p.x0();
    let bounds = anatomik_solvers::Bounds::unbounded(3);
    let report = lm.minimize(&mut p, &mut x, Some(&bounds), &mut Workspace::new(2, 2));
    assert_eq!(report.termination, Termination::InvalidInput);
}

#[test]
fn a_workspace_is_reused_without_carrying_state_and_resized_when_needed() {
    let lm = LevenbergMarquardt::default();
    let problems = all();
    let mut shared = Workspace::new(1, 1); // wrong size: resized on first use
    for p in &problems {
        let (mut a, mut b) = (p.clone(), p.clone());
        let (mut xa, mut xb) = (p.x0(), p.x0());
        let ra = lm.minimize(&mut a, &mut xa, None, &mut shared);
        let rb = lm.minimize(&mut b, &mut xb, None, &mut Workspace::new(p.n, p.m));
        assert_eq!(ra, rb, "{}", p.name);
        assert_eq!(xa, xb, "{}", p.name);
    }
}

#[test]
fn speculative_jacobians_change_the_count_not_the_answer() {
    for p in all() {
        let solve = |speculative: bool| {
            let lm = LevenbergMarquardt::builder()
                .speculative_jacobian(speculative)
                .build()
                .unwrap();
            let mut q = p.clone();
            let mut x = p.x0();
            let r = lm.minimize(&mut q, &mut x, None, &mut Workspace::new(p.n, p.m));
            (r, x)
        };
        let ((r1, x1), (r2, x2)) = (solve(true), solve(false));
        assert_eq!(x1, x2, "{}", p.name);
        assert_eq!(r1.final_cost.to_bits(), r2.final_cost.to_bits());
        assert_eq!(r1.iterations, r2.iterations);
        assert!(r1.jacobian_evaluations >= r2.jacobian_evaluations);
        assert!(r1.evaluations <= r2.evaluations);
    }
}

#[test]
fn iteration_limit_and_a_converged_start() {
    let mut p = rosenbrock();
    let lm = LevenbergMarquardt::builder()
        .max_iterations(3)
        .build()
        .unwrap();
    let mut x = p.x0();
    let report = lm.minimize(&mut p, &mut x, None, &mut Workspace::new(2, 2));
    assert_eq!(report.termination, Termination::MaxIterations);
    assert_eq!(report.iterations, 3);
    assert_eq!(report.jacobian_evaluations, report.evaluations); // speculative by default

    let lm = LevenbergMarquardt::builder()
        .max_iterations(0)
        .build()
        .unwrap();
    let mut x = p.x0();
    let report = lm.minimize(&mut p, &mut x, None, &mut Workspace::new(2, 2));
    assert_eq!(
        (report.termination, report.iterations, report.evaluations),
        (Termination::MaxIterations, 0, 1)
    );
    assert_eq!(report.initial_cost.to_bits(), report.final_cost.to_bits());

    let mut x = DVector::from_vec(vec![1.0, 1.0]);
    let report =
        LevenbergMarquardt::default().minimize(&mut p, &mut x, None, &mut Workspace::new(2, 2));
    assert_eq!(
        (report.termination, report.iterations, report.final_cost),
        (Termination::Gtol, 0, 0.0)
    );
}

#[test]
fn without_scaling_problems_still_converge() {
    let lm = LevenbergMarquardt::builder()
        .scale_diag(false)
        .tolerances(1e-14)
        .max_iterations(1000)
        .build()
        .unwrap();
    for number in [1, 7, 8, 14, 17] {
        let mut p = all().into_iter().find(|p| p.number == number).unwrap();
        let mut x = p.x0();
        let mut ws = Workspace::new(p.n, p.m);
        let report = lm.minimize(&mut p, &mut x, None, &mut ws);
        assert!(report.termination.is_success(), "{}: {report:?}", p.name);
        assert!(
            crate::problems::matches_optimum(2.0 * report.final_cost, p.fstar, 1e-20),
            "{}",
            p.name
        );
    }
}

#[test]
fn configuration_is_validated() {
    let b = LevenbergMarquardt::builder;
    assert_eq!(
        b().xtol(-1.0).build(),
        Err(ConfigError::InvalidTolerance {
            name: "xtol",
            value: -1.0
        })
    );
    assert!(matches!(
        b().gtol(f64::INFINITY).build(),
        Err(ConfigError::InvalidTolerance { name: "gtol", .. })
    ));
    assert_eq!(
        b().factor(0.0).build(),
        Err(ConfigError::InvalidFactor(0.0))
    );
    assert_eq!(
        b().loss(Loss::Cauchy { scale: 0.0 }).build(),
        Err(ConfigError::InvalidLossScale(0.0))
    );
    assert_eq!(
        b().loss_block_size(0).build(),
        Err(ConfigError::ZeroLossBlockSize)
    );
    assert!(b().build().is_ok());
    let lower = DVector::from_vec(vec![0.0, 1.0]);
    assert!(matches!(
        anatomik_solvers::Bounds::new(lower.clone(), DVector::from_vec(vec![1.0])),
        Err(ConfigError::BoundsLength { lower: 2, upper: 1 })
    ));
    assert!(matches!(
        anatomik_solvers::Bounds::new(lower, DVector::from_vec(vec![1.0, f64::NAN])),
        Err(ConfigError::InvalidBound { index: 1, .. })
    ));
}

#[test]
fn underdetermined_problems_are_solved_by_both_linear_solvers() {
    struct Plane; // one residual, three parameters: r = x₀ + 2x₁ − x₂ − 1
    impl Problem for Plane {
        fn num_params(&self) -> usize {
            3
        }
        fn num_residuals(&self) -> usize {
            1
        }
        fn evaluate(
            &mut self,
            x: &DVector<f64>,
            r: &mut DVector<f64>,
            j: Option<&mut DMatrix<f64>>,
        ) -> Result<(), EvalError> {
            r[0] = x[0] + 2.0 * x[1] - x[2] - 1.0;
            if let Some(j) = j {
                j.copy_from_slice(&[1.0, 2.0, -1.0]);
            }
            Ok(())
        }
    }
    for solver in [LinearSolver::Cholesky, LinearSolver::Qr] {
        let lm = LevenbergMarquardt::builder()
            .linear_solver(solver)
            .build()
            .unwrap();
        let mut x = DVector::from_vec(vec![3.0, -1.0, 2.0]);
        let report = lm.minimize(&mut Plane, &mut x, None, &mut Workspace::new(3, 1));
        assert!(report.termination.is_success(), "{solver:?}: {report:?}");
        assert!(report.final_cost < 1e-20, "{solver:?}: {report:?}");
    }
}

/// Issue #15: a problem declaring its Jacobian structure (`jacobian_rows`) gets zeroed rows
/// only there, and a workspace reused from a problem with a wider structure (which left
/// non-zeros everywhere) gives exactly the solve of a fresh workspace.
#[test]
fn issue_0015_declared_jacobian_structure_survives_workspace_reuse() {
    /// r_i = f(x_c t_i) − f(x*_c t_i) with f(u) = u + u³/10 and c = i / K: block-diagonal,
    /// column c touches rows c·K..(c+1)·K; the optimum x* has zero cost.
    struct Blocks {
        dense: bool,
    }
    const N: usize = 4;
    const K: usize = 3;
    impl Problem for Blocks {
        fn num_params(&self) -> usize {
            N
        }
        fn num_residuals(&self) -> usize {
            N * K
        }
        fn evaluate(
            &mut self,
            x: &DVector<f64>,
            r: &mut DVector<f64>,
            j: Option<&mut DMatrix<f64>>,
        ) -> Result<(), EvalError> {
            let mut j = j;
            for row in 0..N * K {
                let c = row / K;
                let t = 1.0 + row as f64;
                let f = |u: f64| u + u * u * u / 10.0;
                let u = x[c] * t;
                r[row] = f(u) - f(0.1 * (c as f64 + 1.0) * t);
                if let Some(j) = j.as_deref_mut() {
                    // Accumulates, as the IK does: correct only on zeroed rows.
                    j[(row, c)] += t * (1.0 + 0.3 * u * u);
                    if self.dense {
                        // Junk (not its derivative) the dense variant leaves in the others.
                        for other in (0..N).filter(|&o| o != c) {
                            j[(row, other)] += 0.5;
                        }
                    }
                }
            }
            Ok(())
        }
        fn jacobian_rows(&self, column: usize) -> std::ops::Range<usize> {
            if self.dense {
                0..N * K
            } else {
                column * K..(column + 1) * K
            }
        }
    }
    for (speculative, solver) in [
        (false, LinearSolver::Cholesky),
        (true, LinearSolver::Cholesky),
        (false, LinearSolver::Qr),
        (true, LinearSolver::Qr),
    ] {
        let lm = LevenbergMarquardt::builder()
            .speculative_jacobian(speculative)
            .linear_solver(solver)
            .build()
            .unwrap();
        let x0 = DVector::from_vec(vec![0.1, 0.05, 0.02, 0.01]);
        let mut fresh_x = x0.clone();
        let mut fresh_ws = Workspace::new(N, N * K);
        let fresh = lm.minimize(
            &mut Blocks { dense: false },
            &mut fresh_x,
            None,
            &mut fresh_ws,
        );
        let mut ws = Workspace::new(N, N * K);
        let mut dense_x = x0.clone();
        lm.minimize(&mut Blocks { dense: true }, &mut dense_x, None, &mut ws);
        let mut reused_x = x0.clone();
        let reused = lm.minimize(&mut Blocks { dense: false }, &mut reused_x, None, &mut ws);
        assert!(fresh.termination.is_success(), "{fresh:?}");
        assert_eq!(fresh.iterations, reused.iterations);
        assert_eq!(fresh_x, reused_x, "speculative {speculative}, {solver:?}");
        assert_eq!(
            fresh_ws.jacobian(),
            ws.jacobian(),
            "no stale entries are left"
        );
        // The declared solve is the plain one: the same problem without the declaration.
        assert!(reused.final_cost < 1e-20, "{reused:?}");
    }
}
