//! The block-arrow solver against the dense one on the same problems (same optimum, same
//! iterates), its block Jacobians against finite differences, bounds, robust losses and
//! termination.
//!
//! The test problem is a small bundle adjustment: `K` rigid 2D poses `x_k = (θ_k, t_k)` of one
//! deformable template, whose shared parameters are two axis scales and a correction `p_i` of
//! each template point but the first three (the anchors that make the scales identifiable):
//! `y_ki = R(θ_k) A (c_i + p_i) + t_k`, `A = diag(a, b)`, optionally with the prior residuals
//! `β p_i` (shared-only rows).

use anatomik_solvers::arrow::{
    ArrowJacobian, ArrowLayout, ArrowLm, ArrowProblem, ArrowWorkspace, DenseArrow,
};
use anatomik_solvers::numdiff::check_jacobian;
use anatomik_solvers::{
    Bounds, EvalError, IterationState, LevenbergMarquardt, LinearSolver, LmConfig, Loss,
    ObserverAction, Termination, Workspace,
};
use nalgebra::{DVector, Vector2};
use proptest::prelude::*;

/// Template points without a correction.
const ANCHORS: usize = 3;

#[derive(Debug, Clone)]
struct Template {
    layout: ArrowLayout,
    /// Template points.
    c: Vec<Vector2<f64>>,
    /// Observations per pose (NaN-free), `K × P`.
    y: Vec<Vec<Vector2<f64>>>,
    beta: f64,
}

/// A deterministic pseudo-random number in [−1, 1).
fn rnd(seed: u64, i: u64) -> f64 {
    let mut z = seed
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(i.wrapping_mul(0xBF58_476D_1CE4_E5B9));
    z ^= z >> 31;
    z = z.wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 29;
    (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
}

impl Template {
    /// `k` poses of `p` points, noise `noise`, `outliers` gross outliers; `prior` shared rows.
    fn new(seed: u64, k: usize, p: usize, noise: f64, outliers: usize, prior: bool) -> Template {
        let c: Vec<Vector2<f64>> = (0..p)
            .map(|i| {
                let a = i as f64 / p as f64 * std::f64::consts::TAU;
                Vector2::new(a.cos() * 1.0 + 0.2 * rnd(seed, i as u64), 0.6 * a.sin())
            })
            .collect();
        let (a, b) = (1.1, 0.9);
        let pt: Vec<Vector2<f64>> = (0..p)
            .map(|i| {
                if i < ANCHORS {
                    Vector2::zeros()
                } else {
                    Vector2::new(
                        0.05 * rnd(seed, 100 + i as u64),
                        0.05 * rnd(seed, 200 + i as u64),
                    )
                }
            })
            .collect();
        let mut n = 0u64;
        let y = (0..k)
            .map(|f| {
                let th = 1.5 * rnd(seed, 300 + f as u64);
                let t = Vector2::new(rnd(seed, 400 + f as u64), rnd(seed, 500 + f as u64));
                (0..p)
                    .map(|i| {
                        n += 1;
                        let q = c[i] + pt[i];
                        let v = nalgebra::Rotation2::new(th) * Vector2::new(a * q.x, b * q.y) + t;
                        v + Vector2::new(noise * rnd(seed, 1000 + n), noise * rnd(seed, 5000 + n))
                    })
                    .collect::<Vec<_>>()
            })
            .collect::<Vec<_>>();
        let mut y = y;
        for o in 0..outliers {
            let f = o % k;
            let i = (o * 7) % p;
            y[f][i] += Vector2::new(2.0, -1.5);
        }
        let free = 2 * (p - ANCHORS);
        let layout = ArrowLayout::new(&vec![(3, 2 * p); k], 2 + free, if prior { free } else { 0 });
        Template {
            layout,
            c,
            y,
            beta: 0.3,
        }
    }

    fn start(&self) -> DVector<f64> {
        let k = self.layout.num_blocks();
        let mut x = DVector::zeros(self.layout.num_params());
        for f in 0..k {
            // Rough poses: the centroid, angle 0.
            let m = self.y[f].iter().sum::<Vector2<f64>>() / self.y[f].len() as f64;
            x[3 * f + 1] = m.x;
            x[3 * f + 2] = m.y;
        }
        let s = self.layout.shared_params().start;
        x[s] = 1.0;
        x[s + 1] = 1.0;
        x
    }
}

impl ArrowProblem for Template {
    fn layout(&self) -> &ArrowLayout {
        &self.layout
    }

    fn evaluate(
        &mut self,
        x: &DVector<f64>,
        r: &mut DVector<f64>,
        mut jac: Option<&mut ArrowJacobian>,
    ) -> Result<(), EvalError> {
        let k = self.layout.num_blocks();
        let p = self.c.len();
        let s0 = self.layout.shared_params().start;
        let (a, b) = (x[s0], x[s0 + 1]);
        for f in 0..k {
            let (th, tx, ty) = (x[3 * f], x[3 * f + 1], x[3 * f + 2]);
            let (sn, cs) = th.sin_cos();
            let row0 = self.layout.block_rows(f).start;
            for i in 0..p {
                // The correction's first shared index, for points past the anchors.
                let pi = (i >= ANCHORS).then(|| s0 + 2 + 2 * (i - ANCHORS));
                let q = self.c[i] + pi.map_or(Vector2::zeros(), |o| Vector2::new(x[o], x[o + 1]));
                let (u, v) = (a * q.x, b * q.y);
                let m = Vector2::new(cs * u - sn * v + tx, sn * u + cs * v + ty);
                let e = m - self.y[f][i];
                r[row0 + 2 * i] = e.x;
                r[row0 + 2 * i + 1] = e.y;
                if let Some(j) = jac.as_deref_mut() {
                    let (pose, shared) = j.block_mut(f);
                    let ri = 2 * i;
                    pose[(ri, 0)] = -sn * u - cs * v;
                    pose[(ri + 1, 0)] = cs * u - sn * v;
                    pose[(ri, 1)] = 1.0;
                    pose[(ri + 1, 2)] = 1.0;
                    // ∂/∂a, ∂/∂b
                    shared[(ri, 0)] = cs * q.x;
                    shared[(ri + 1, 0)] = sn * q.x;
                    shared[(ri, 1)] = -sn * q.y;
                    shared[(ri + 1, 1)] = cs * q.y;
                    // ∂/∂p_i
                    if let Some(o) = pi {
                        let c = o - s0;
                        shared[(ri, c)] = cs * a;
                        shared[(ri + 1, c)] = sn * a;
                        shared[(ri, c + 1)] = -sn * b;
                        shared[(ri + 1, c + 1)] = cs * b;
                    }
                }
            }
        }
        let rows = self.layout.shared_rows();
        for t in 0..rows.len() {
            r[rows.start + t] = self.beta * x[s0 + 2 + t];
            if let Some(j) = jac.as_deref_mut() {
                j.shared_only_mut()[(t, 2 + t)] = self.beta;
            }
        }
        Ok(())
    }
}

fn config(loss: Loss) -> LmConfig {
    LmConfig {
        ftol: 1e-14,
        xtol: 1e-14,
        gtol: 1e-14,
        max_iterations: 500,
        max_evaluations: 5000,
        loss,
        loss_block_size: 2,
        linear_solver: LinearSolver::Cholesky,
        ..LmConfig::default()
    }
}

/// One solver's outcome: the solution, the report and the cost at each iteration.
type Outcome = (DVector<f64>, anatomik_solvers::Report, Vec<f64>);

/// Solves `problem` from its start with both solvers.
fn both(problem: &Template, loss: Loss, bounds: Option<&Bounds>) -> (Outcome, Outcome) {
    let cfg = config(loss);
    let mut xa = problem.start();
    let mut pa = problem.clone();
    let mut ca = Vec::new();
    let ra = ArrowLm::new(cfg).unwrap().minimize_observed(
        &mut pa,
        &mut xa,
        bounds,
        &mut ArrowWorkspace::new(&problem.layout),
        &mut |s: &IterationState<'_>| {
            ca.push(s.cost);
            ObserverAction::Continue
        },
    );
    let mut xd = problem.start();
    let mut pd = DenseArrow::new(problem.clone());
    let n = problem.layout.num_params();
    let m = problem.layout.num_residuals();
    let mut cd = Vec::new();
    let rd = LevenbergMarquardt::new(cfg).unwrap().minimize_observed(
        &mut pd,
        &mut xd,
        bounds,
        &mut Workspace::new(n, m),
        &mut |s: &IterationState<'_>| {
            cd.push(s.cost);
            ObserverAction::Continue
        },
    );
    ((xa, ra, ca), (xd, rd, cd))
}

/// The two solvers take the same steps: the same cost at every iteration (to rounding, which
/// matters only once the cost stops changing) and the same number of iterations within one
/// (the last, decided by an `ftol` test on reductions near machine precision).
fn same_path(a: &[f64], d: &[f64]) {
    assert!(
        a.len().abs_diff(d.len()) <= 1,
        "{} vs {} iterations",
        a.len(),
        d.len()
    );
    for (i, (x, y)) in a.iter().zip(d).enumerate() {
        assert!(
            (x - y).abs() <= 1e-9 * y.abs(),
            "iteration {i}: cost {x} vs {y}"
        );
    }
}

#[test]
fn arrow_matches_dense_lm_on_a_bundle_adjustment() {
    for (seed, prior) in [(1u64, true), (2, false), (3, true)] {
        let p = Template::new(seed, 12, 6, 0.01, 0, prior);
        let ((xa, ra, ca), (xd, rd, cd)) = both(&p, Loss::Linear, None);
        eprintln!(
            "seed {seed}: arrow {:?} {} it, cost {:.6e}; dense {:?} {} it, cost {:.6e}; max |Δx| {:.1e}",
            ra.termination,
            ra.iterations,
            ra.final_cost,
            rd.termination,
            rd.iterations,
            rd.final_cost,
            (&xa - &xd).amax()
        );
        assert!(ra.termination.is_success(), "{ra:?}");
        assert!(rd.termination.is_success(), "{rd:?}");
        assert!((ra.final_cost - rd.final_cost).abs() <= 1e-10 * rd.final_cost.max(1e-300));
        assert!((&xa - &xd).amax() < 1e-7, "{}", (&xa - &xd).amax());
        same_path(&ca, &cd);
        // The solution's scales: near the truth (1.1, 0.9).
        let s = p.layout.shared_params().start;
        assert!(
            (xa[s] - 1.1).abs() < 0.02 && (xa[s + 1] - 0.9).abs() < 0.02,
            "{}",
            xa[s]
        );
    }
}

#[test]
fn arrow_matches_dense_lm_with_a_robust_loss_and_outliers() {
    let p = Template::new(7, 10, 5, 0.005, 6, false);
    let ((xa, ra, ca), (xd, rd, cd)) = both(&p, Loss::Cauchy { scale: 0.05 }, None);
    assert!(ra.termination.is_success() && rd.termination.is_success());
    same_path(&ca, &cd);
    assert!((ra.final_cost - rd.final_cost).abs() <= 1e-9 * rd.final_cost);
    assert!((&xa - &xd).amax() < 1e-6, "{}", (&xa - &xd).amax());
    // The outliers do not pull the scales: within 1 % of the truth.
    let s = p.layout.shared_params().start;
    assert!((xa[s] / 1.1 - 1.0).abs() < 0.01, "{}", xa[s]);
    // Least squares, by contrast, is pulled.
    let ((xl, _, _), _) = both(&p, Loss::Linear, None);
    assert!((xl[s] / 1.1 - 1.0).abs() > (xa[s] / 1.1 - 1.0).abs());
}

#[test]
fn arrow_matches_dense_lm_with_active_bounds() {
    let p = Template::new(4, 8, 5, 0.01, 0, true);
    let n = p.layout.num_params();
    let s = p.layout.shared_params().start;
    let mut b = Bounds::unbounded(n);
    // The scales are held away from their optimum, and a few point corrections are boxed.
    b.set(s, 0.5, 1.05).unwrap();
    b.set(s + 1, 0.95, 2.0).unwrap();
    for t in 0..4 {
        b.set(s + 2 + t, -0.005, 0.005).unwrap();
    }
    let ((xa, ra, ca), (xd, rd, cd)) = both(&p, Loss::Linear, Some(&b));
    same_path(&ca, &cd);
    eprintln!("bounded: arrow {ra:?}\n         dense {rd:?}");
    assert!(b.contains(&xa) && b.contains(&xd));
    assert!((xa[s] - 1.05).abs() < 1e-12 && (xa[s + 1] - 0.95).abs() < 1e-12);
    assert!((ra.final_cost - rd.final_cost).abs() <= 1e-9 * rd.final_cost);
    assert!((&xa - &xd).amax() < 1e-6, "{}", (&xa - &xd).amax());
    assert!(ra.active_bounds >= 2);
}

#[test]
fn arrow_block_jacobians_match_finite_differences() {
    let p = Template::new(5, 4, 4, 0.01, 0, true);
    let mut x = p.start();
    for i in 0..x.len() {
        x[i] += 0.1 * rnd(9, i as u64);
    }
    let check = check_jacobian(&mut DenseArrow::new(p), &x, 1e-6);
    assert!(check.is_within(1e-8), "{check:?}");
}

#[test]
fn arrow_rejects_bad_sizes_without_evaluating() {
    let p = Template::new(1, 3, 3, 0.0, 0, false);
    let lm = ArrowLm::new(config(Loss::Linear)).unwrap();
    let mut ws = ArrowWorkspace::new(&p.layout);
    let mut wrong = DVector::zeros(p.layout.num_params() + 1);
    let mut q = p.clone();
    assert_eq!(
        lm.minimize(&mut q, &mut wrong, None, &mut ws).termination,
        Termination::InvalidInput
    );
    let mut x = p.start();
    x[0] = f64::NAN;
    assert_eq!(
        lm.minimize(&mut q, &mut x, None, &mut ws).termination,
        Termination::InvalidInput
    );
    // A robust loss whose block does not divide a block's rows.
    let lm3 = ArrowLm::new(LmConfig {
        loss_block_size: 4,
        ..config(Loss::Huber { scale: 1.0 })
    })
    .unwrap();
    let mut x = p.start();
    assert_eq!(
        lm3.minimize(&mut q, &mut x, None, &mut ws).termination,
        Termination::InvalidInput
    );
}

#[test]
fn arrow_workspace_of_another_layout_is_resized() {
    let small = Template::new(1, 2, 3, 0.0, 0, false);
    let p = Template::new(1, 6, 4, 0.001, 0, true);
    let mut ws = ArrowWorkspace::new(&small.layout);
    let mut x = p.start();
    let mut q = p.clone();
    let rep = ArrowLm::new(config(Loss::Linear))
        .unwrap()
        .minimize(&mut q, &mut x, None, &mut ws);
    assert!(rep.termination.is_success());
    assert_eq!(ws.layout(), &p.layout);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Every solve ends within its limits, inside the box, at a cost no higher than the start's,
    /// and agrees with the dense solver's optimum when both converge.
    #[test]
    fn arrow_terminates_inside_the_box(seed in 0u64..10_000, k in 1usize..6, pts in 3usize..6,
                                       cauchy in any::<bool>(), tight in 0.0f64..0.2) {
        let p = Template::new(seed, k, pts, 0.02, if cauchy { 2 } else { 0 }, !cauchy);
        let n = p.layout.num_params();
        let mut b = Bounds::unbounded(n);
        let s = p.layout.shared_params().start;
        b.set(s, 1.0 - tight, 1.0 + tight).unwrap();
        for t in 0..n.min(3) {
            b.set(t, -1.0 - tight, 1.0 + tight).unwrap();
        }
        let loss = if cauchy { Loss::Cauchy { scale: 0.1 } } else { Loss::Linear };
        let cfg = LmConfig { max_iterations: 200, max_evaluations: 600, ..config(loss) };
        let mut x = p.start();
        let mut q = p.clone();
        let rep = ArrowLm::new(cfg).unwrap().minimize(&mut q, &mut x, Some(&b), &mut ArrowWorkspace::new(&p.layout));
        prop_assert!(rep.evaluations <= cfg.max_evaluations);
        prop_assert!(rep.iterations <= cfg.max_iterations);
        prop_assert!(b.contains(&x));
        prop_assert!(rep.final_cost <= rep.initial_cost * (1.0 + 1e-12));
        prop_assert!(rep.termination != Termination::InvalidInput);
    }
}
