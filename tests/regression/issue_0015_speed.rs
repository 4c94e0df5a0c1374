//! Issue #15 (speed): DOF-less links folded into constant transforms at figure build. The
//! folded figure must give every link's pose, every marker and the Jacobian exactly as a walk
//! over all links would.

use anatomik::io::biomod::{BiomodOptions, read_biomod};
use anatomik::io::osim::read_osim;
use anatomik::kinematics::forward_kinematics;
use anatomik::math::Iso3;
use anatomik::model::{Figure, LinkId};

fn biomod(rel: &str) -> Option<Figure> {
    let p = crate::common::data(rel)?;
    let (file, _) = read_biomod(&p, &BiomodOptions::default()).unwrap();
    Some(file.build(rel).unwrap().0)
}

fn osim(rel: &str) -> Option<Figure> {
    let p = crate::common::data(rel)?;
    let (file, _) = read_osim(&p).unwrap();
    Some(file.build(rel).unwrap().0)
}

/// Every link's pose by the unfolded recursion `world_from_parent · parent_from_joint · M ·
/// joint_from_child` over all links (the definition in `Joint`'s docs), against the folded
/// forward kinematics; markers against `world_from_link · offset`. Returns the largest
/// translation difference (m) and rotation difference (rad).
fn unfolded_difference(fig: &Figure, q: &[f64]) -> (f64, f64) {
    let mut data = fig.data();
    forward_kinematics(fig, &mut data, q);
    let mut world: Vec<Iso3> = Vec::with_capacity(fig.links().len());
    let (mut dt, mut dr) = (0.0_f64, 0.0_f64);
    for (l, (link, joint)) in fig.links().iter().zip(fig.joints()).enumerate() {
        let parent = link
            .parent
            .map_or(*fig.world_from_figure(), |p| world[p.index()]);
        let x = parent
            * joint.parent_from_joint
            * data.joint_motion(LinkId(l as u32))
            * joint.joint_from_child;
        let folded = data.world_from_link(LinkId(l as u32));
        dt = dt.max((x.translation.vector - folded.translation.vector).norm());
        dr = dr.max(x.rotation.angle_to(&folded.rotation));
        world.push(x);
    }
    for (k, m) in fig.markers().iter().enumerate() {
        let p = world[m.link.index()] * nalgebra::Point3::from(m.offset);
        dt = dt.max((p.coords - data.markers()[k]).norm());
    }
    (dt, dr)
}

fn check(fig: &Figure, moving: usize) {
    assert_eq!(fig.moving_links(), moving, "{}: moving links", fig.name());
    // 20 configurations spread over the ranges (a low-discrepancy sequence: repeatable).
    for k in 0..20 {
        let u: Vec<f64> = (0..fig.nq())
            .map(|i| ((k * fig.nq() + i) as f64 * 0.618_033_988_75).fract())
            .collect();
        let q = crate::kinematics::sample(fig, &u);
        let (dt, dr) = unfolded_difference(fig, &q);
        // Folding reassociates products of isometries: rounding only (≈ 1e-16 per product).
        assert!(
            dt < 1e-12 && dr < 1e-12,
            "{}: folded poses differ by {dt:e} m, {dr:e} rad",
            fig.name()
        );
        crate::kinematics::check_jacobian(fig, &q)
            .unwrap_or_else(|e| panic!("{}: {e}", fig.name()));
    }
}

#[test]
fn issue_0015_folded_walker_matches_the_unfolded_walk() {
    let Some(fig) = biomod("biorbd/walker_fixed_nomesh.bioMod") else {
        return;
    };
    assert_eq!(fig.links().len(), 196);
    check(&fig, MOVING_WALKER);
}

/// Of the walker's 196 links, those whose joint has a motion.
const MOVING_WALKER: usize = 18;

#[test]
fn issue_0015_folded_leg_with_ghost_parents_matches_the_unfolded_walk() {
    let Some(fig) = biomod("biorbd/leg_with_ghost_parents.bioMod") else {
        return;
    };
    check(&fig, 4);
}

#[test]
fn issue_0015_folded_subject01_matches_the_unfolded_walk() {
    let Some(fig) = osim("opensim_gait2354/subject01_simbody.osim") else {
        return;
    };
    check(&fig, 12);
}

#[test]
fn issue_0015_builtin_figures_fold_nothing_they_move() {
    for fig in crate::kinematics::figures() {
        let moving = fig
            .joints()
            .iter()
            .filter(|j| !j.motions.is_empty())
            .count();
        check(&fig, moving);
    }
}

/// The tracking problem's declared Jacobian structure (`jacobian_rows`) holds every non-zero
/// entry, analytic and by central differences, for every marker observed and a task on every
/// coordinate, on the walker, subject01 and the built-in figures.
#[test]
fn issue_0015_tracking_problem_structure_covers_every_non_zero() {
    use anatomik::ik::{CoordinateTask, Observation, ObservationKind, TrackingProblem};
    use anatomik::model::{CoordId, MarkerId};
    use anatomik_solvers::{Problem, numdiff};
    let mut figs = crate::kinematics::figures();
    figs.extend(biomod("biorbd/walker_fixed_nomesh.bioMod"));
    figs.extend(osim("opensim_gait2354/subject01_simbody.osim"));
    for fig in &figs {
        let observations: Vec<Observation> = fig
            .markers()
            .iter()
            .enumerate()
            .map(|(i, m)| Observation {
                marker: MarkerId(i as u32),
                kind: ObservationKind::Position,
                weight: 1.0,
                label: m.name.clone(),
            })
            .collect();
        let free: Vec<CoordId> = (0..fig.nq()).map(|c| CoordId(c as u32)).collect();
        let tasks = vec![CoordinateTask {
            coordinate: CoordId(fig.nq() as u32 - 1),
            value: 0.1,
            weight: 4.0,
        }];
        let mut p = TrackingProblem::new(fig, observations, &free, tasks);
        let u: Vec<f64> = (0..fig.nq()).map(|i| (i as f64 * 0.618).fract()).collect();
        let q = crate::kinematics::sample(fig, &u);
        let mut data = fig.data();
        forward_kinematics(fig, &mut data, &q);
        for i in 0..fig.markers().len() {
            let t = data.markers()[i] + nalgebra::Vector3::new(0.01, -0.02, 0.005);
            p.set_target(i, Some(t));
        }
        let x = nalgebra::DVector::from_vec(q);
        let check = numdiff::check_jacobian(&mut p, &x, 1e-6);
        let (mut declared, mut total) = (0, 0);
        for c in 0..fig.nq() {
            let rows = p.jacobian_rows(c);
            declared += rows.len();
            total += p.num_residuals();
            for r in (0..p.num_residuals()).filter(|r| !rows.contains(r)) {
                assert!(check.analytic[(r, c)] == 0.0, "{}: ({r}, {c})", fig.name());
                assert!(
                    check.numeric[(r, c)].abs() < 1e-9,
                    "{}: ({r}, {c}) numeric",
                    fig.name()
                );
            }
        }
        println!(
            "{}: the declared structure is {declared} of {total} entries ({:.0} %)",
            fig.name(),
            100.0 * declared as f64 / total as f64
        );
    }
}

proptest::proptest! {
    /// The fast CSV numbers (zmij) read back to the same `f64`, bit for bit, and have the
    /// precision of Rust's `{}` (the shortest round trip: never more digits).
    #[test]
    fn issue_0015_csv_numbers_read_back_exactly(bits in proptest::num::u64::ANY, small in -1e6f64..1e6, int in -1_000_000i64..1_000_000) {
        use anatomik::io::csv::{Cell, write_csv};
        let values = [f64::from_bits(bits), small, int as f64, small.to_degrees()];
        let row: Vec<Cell> = values.iter().map(|&v| Cell::Number(v)).collect();
        let mut out = Vec::new();
        write_csv(&mut out, &["a".into(), "b".into(), "c".into(), "d".into()], [row]).unwrap();
        let text = String::from_utf8(out).unwrap();
        let line = text.lines().nth(1).unwrap();
        for (field, v) in line.split(',').zip(values) {
            if v.is_finite() {
                let back: f64 = field.parse().unwrap();
                proptest::prop_assert_eq!(back.to_bits(), if v == 0.0 { back.to_bits() } else { v.to_bits() }, "{} -> {}", v, field);
                let display = format!("{v}");
                let digits = |s: &str| s.split(['e', 'E']).next().unwrap().chars().filter(|c| c.is_ascii_digit()).collect::<String>().trim_start_matches('0').trim_end_matches('0').len();
                proptest::prop_assert!(digits(field) <= digits(&display), "{} has more digits than {}", field, display);
            } else {
                proptest::prop_assert_eq!(field, "");
            }
        }
        proptest::prop_assert_eq!(line.split(',').nth(2).unwrap(), int.to_string());
    }
}

/// `solve --jobs N`: a long synthetic trial (noise and gaps, so the solver works, but a unique
/// solution in every frame) solved in chunks on 2 and 3 threads equals the sequential solve
/// within 1e-6 rad (1e-6 m for lengths), frame for frame, with the same statuses.
#[test]
fn issue_0015_chunked_solve_equals_the_sequential_solve() {
    use anatomik::ik::synthetic::{SynthOptions, synthesize};
    use anatomik::ik::{IkOptions, MarkerSet, lab_to_world, solve_trial, solve_trial_chunked};
    let fig = Figure::builtin("anatomical").unwrap();
    let trial = synthesize(
        &fig,
        &SynthOptions {
            seconds: 10.0,
            noise: 0.001,
            gap_fraction: 0.05,
            ..SynthOptions::default()
        },
    )
    .unwrap();
    let traj = &trial.markers;
    let map = MarkerSet::identity(&fig)
        .resolve(&fig, &traj.labels, "identity")
        .unwrap();
    let lab = lab_to_world(&fig, traj.up_axis, None).world_from_lab();
    let opts = IkOptions::default();
    let frames = 0..traj.num_samples();
    let seq = solve_trial(&fig, traj, &map, &lab, frames.clone(), &opts, &mut |_| {}).unwrap();
    for jobs in [2, 3] {
        let mut seen = 0;
        let par = solve_trial_chunked(
            &fig,
            traj,
            &map,
            &lab,
            frames.clone(),
            &opts,
            jobs,
            &mut |_| seen += 1,
        )
        .unwrap();
        assert_eq!(seen, frames.len());
        assert_eq!(par.frames.len(), seq.frames.len());
        let mut worst = 0.0_f64;
        for (f, (a, b)) in seq.frames.iter().zip(&par.frames).enumerate() {
            assert_eq!((a.frame, a.status), (b.frame, b.status), "frame {f}");
            for (x, y) in seq.q[f].iter().zip(&par.q[f]) {
                if x.is_finite() || y.is_finite() {
                    worst = worst.max((x - y).abs());
                }
            }
        }
        println!("--jobs {jobs}: largest difference from the sequential solve {worst:.2e}");
        assert!(worst < 1e-6, "--jobs {jobs}: {worst:e}");
    }
}
