//! Issue 11: calibration from the motion trial itself (no static trial), by default.

use anatomik::ik::{
    CalibrationOptions, IkOptions, MarkerSet, TrialSolution, calibrate_motion, solve_trial,
};
use anatomik::io::MarkerTrajectories;
use anatomik::math::Real;
use anatomik::model::{Figure, ModelFile, builtin_source};

fn builtin(name: &str) -> ModelFile {
    ModelFile::parse(builtin_source(name).unwrap(), name).unwrap()
}

fn frames_between(time: &[Real], t0: Real, t1: Real) -> std::ops::Range<usize> {
    let near = |t: Real| {
        time.iter()
            .enumerate()
            .min_by(|a, b| (a.1 - t).abs().total_cmp(&(b.1 - t).abs()))
            .unwrap()
            .0
    };
    near(t0)..near(t1) + 1
}

fn solve(
    fig: &Figure,
    traj: &MarkerTrajectories,
    set: &MarkerSet,
    frames: std::ops::Range<usize>,
) -> TrialSolution {
    let map = set.resolve(fig, &traj.labels, "set").unwrap();
    solve_trial(
        fig,
        traj,
        &map,
        &traj.up_axis.world_from_lab(),
        frames,
        &IkOptions::default(),
        &mut |_| {},
    )
    .unwrap()
}

#[test]
fn calib_motion_explore_subject01() {
    use anatomik::io::trc::{TrcReadOptions, read_trc};
    let Some(dir) = crate::common::data("opensim_gait2354") else {
        return;
    };
    let (walk, _) = read_trc(&dir.join("subject01_walk1.trc"), &TrcReadOptions::default()).unwrap();
    let frames = frames_between(&walk.time, 0.4, 1.6);
    let set = MarkerSet::gait2354();
    for model in ["anatomical"] {
        let file = builtin(model);
        let t = std::time::Instant::now();
        let cal = calibrate_motion(
            &file,
            &walk,
            &set,
            &walk.up_axis.world_from_lab(),
            frames.clone(),
            &CalibrationOptions::default(),
        )
        .unwrap();
        let el = t.elapsed().as_secs_f64();
        let (fig, _) = cal.model.build("cal").unwrap();
        let sol = solve(&fig, &walk, &set, frames.clone());
        let r = &cal.report;
        eprintln!(
            "{model}: motion calibration {} frames in {el:.2} s ({} it, {}), cal RMS {:.2} mm, outliers {}; walk RMS {:.2} mm",
            r.frame_indices.len(),
            r.iterations,
            r.termination,
            r.rms_mm,
            r.outlier_observations,
            sol.rms_stats().0 * 1e3
        );
        for s in &r.scales {
            eprint!(" {} {:.3}", s.link, s.scale);
        }
        eprintln!();
    }
}

#[test]
fn calib_motion_explore_timing() {
    use anatomik::io::trc::{TrcReadOptions, read_trc};
    use anatomik_solvers::arrow::{ArrowJacobian, ArrowProblem};
    let Some(dir) = crate::common::data("opensim_gait2354") else {
        return;
    };
    let (walk, _) = read_trc(&dir.join("subject01_walk1.trc"), &TrcReadOptions::default()).unwrap();
    let frames: Vec<usize> = (24..97).step_by(2).collect();
    let mut setup = anatomik::ik::calibration::motion_calibration_setup(
        &builtin("anatomical"),
        &walk,
        &MarkerSet::gait2354(),
        &walk.up_axis.world_from_lab(),
        &frames,
        &CalibrationOptions::default(),
    )
    .unwrap();
    let layout = setup.problem.layout().clone();
    eprintln!(
        "layout: {} blocks, n_s {}, params {}, residuals {}",
        layout.num_blocks(),
        layout.shared_params().len(),
        layout.num_params(),
        layout.num_residuals()
    );
    let mut jac = ArrowJacobian::new(&layout);
    let mut r = nalgebra::DVector::zeros(layout.num_residuals());
    let t = std::time::Instant::now();
    for _ in 0..5 {
        jac.fill_zero();
        setup
            .problem
            .evaluate(&setup.x0, &mut r, Some(&mut jac))
            .unwrap();
    }
    eprintln!(
        "evaluate with Jacobian: {:.1} ms",
        t.elapsed().as_secs_f64() / 5.0 * 1e3
    );
    let t = std::time::Instant::now();
    for _ in 0..5 {
        setup.problem.evaluate(&setup.x0, &mut r, None).unwrap();
    }
    eprintln!(
        "evaluate without: {:.1} ms",
        t.elapsed().as_secs_f64() / 5.0 * 1e3
    );
}

#[test]
fn calib_motion_explore_pig() {
    use anatomik::io::c3d::{C3dReadOptions, read_c3d};
    let file = builtin("anatomical");
    let set = MarkerSet::plug_in_gait();
    let variant = std::env::var("VARIANT").unwrap_or_default();
    let mut options = CalibrationOptions::default();
    for kv in variant.split(',').filter(|s| !s.is_empty()) {
        let (k, v) = kv.split_once('=').unwrap();
        let v: f64 = v.parse().unwrap();
        match k {
            "cauchy" => options.motion.loss = anatomik_solvers::Loss::Cauchy { scale: v / 1e3 },
            "huber" => options.motion.loss = anatomik_solvers::Loss::Huber { scale: v / 1e3 },
            "linear" => options.motion.loss = anatomik_solvers::Loss::Linear,
            "centres" => options.joint_centres = v > 0.0,
            "frames" => options.motion.frames = v as usize,
            "perframe" => options.priors_per_frame = v > 0.0,
            "beta" => options.offset_prior = v,
            "alpha" => options.scale_prior = v,
            "bound" => options.offset_bound = v,
            _ => panic!("{k}"),
        }
    }
    let mut all = Vec::new();
    for name in [
        "btk_PiG_Motion3_FF",
        "c3dorg_s00_Vicon_pyCGM2_CGM24_Walking01",
        "c3dorg_s32_vicon_zerowire",
        "pycgm_Movement_trial",
        "c3dorg_s03_gait-pig-nz",
    ] {
        let Some(p) = crate::common::data(&format!("c3d/{name}.c3d")) else {
            return;
        };
        let traj = read_c3d(&p, &C3dReadOptions::default()).unwrap().0;
        let n = traj.num_samples();
        let cal = calibrate_motion(
            &file,
            &traj,
            &set,
            &traj.up_axis.world_from_lab(),
            0..n,
            &options,
        )
        .unwrap();
        let (fig, _) = cal.model.build("cal").unwrap();
        let sol = solve(&fig, &traj, &set, 0..n);
        let first: Vec<Real> = sol
            .frames
            .iter()
            .take(150)
            .filter(|f| f.rms.is_finite())
            .map(|f| f.rms)
            .collect();
        let m150 = first.iter().sum::<Real>() / first.len() as Real * 1e3;
        let r = &cal.report;
        eprintln!(
            "{name}: {} frames fitted, {} it {}, cal RMS {:.2} mm, outliers {}, {:.1} s; walk RMS all {:.2} mm, 0..150 {:.2} mm; worst marker {} {:.1}",
            r.frame_indices.len(),
            r.iterations,
            r.termination,
            r.rms_mm,
            r.outlier_observations,
            r.seconds,
            sol.rms_stats().0 * 1e3,
            m150,
            r.worst,
            r.max_mm
        );
        let mr = sol.marker_rms();
        let line: Vec<String> = sol
            .labels
            .iter()
            .zip(&mr)
            .map(|(l, v)| format!("{l} {:.0}", v * 1e3))
            .collect();
        eprintln!("   markers: {}", line.join(" "));
        all.push(m150);
    }
    all.sort_by(f64::total_cmp);
    eprintln!("VARIANT {variant}: median 0..150 {:.2} mm", all[2]);
}

#[test]
fn calib_motion_explore_one() {
    use anatomik::io::c3d::{C3dReadOptions, read_c3d};
    let name = std::env::var("TRIAL").unwrap_or("c3dorg_s03_gait-pig-nz".into());
    let file = builtin("anatomical");
    let set = MarkerSet::plug_in_gait();
    let Some(p) = crate::common::data(&format!("c3d/{name}.c3d")) else {
        return;
    };
    let traj = read_c3d(&p, &C3dReadOptions::default()).unwrap().0;
    let n = traj.num_samples();
    let cal = calibrate_motion(
        &file,
        &traj,
        &set,
        &traj.up_axis.world_from_lab(),
        0..n,
        &CalibrationOptions::default(),
    )
    .unwrap();
    let r = &cal.report;
    eprintln!("frames {:?}", r.frame_indices);
    for m in &r.markers {
        eprintln!(
            "  {} fixed {} moved {:.1} mm residual {:.1} offset {:?}",
            m.label, m.fixed, m.moved_mm, m.residual_mm, m.offset
        );
    }
    let (fig, _) = cal.model.build("cal").unwrap();
    let sol = solve(&fig, &traj, &set, 0..n);
    let map = set.resolve(&fig, &traj.labels, "s").unwrap();
    for f in (0..n).step_by(10) {
        let present = map
            .pairs
            .iter()
            .filter(|p| traj.get(f, p.point).is_some())
            .count();
        eprintln!(
            "  frame {f}: {} markers, rms {:.1} mm, worst {:?} {:.1}, cold {}",
            present,
            sol.frames[f].rms * 1e3,
            sol.frames[f].worst,
            sol.frames[f].max * 1e3,
            sol.frames[f].cold_start
        );
    }
}

/// A copy of `traj` with the labels `a` and `b` swapped in frames `frames`.
pub fn with_swap(
    traj: &MarkerTrajectories,
    a: &str,
    b: &str,
    frames: std::ops::Range<usize>,
) -> MarkerTrajectories {
    let mut t = traj.clone();
    let n = t.num_points();
    let ia = t.labels.iter().position(|l| l == a).unwrap();
    let ib = t.labels.iter().position(|l| l == b).unwrap();
    for f in frames {
        t.positions.swap(f * n + ia, f * n + ib);
    }
    t
}

#[test]
fn calib_motion_explore_swap() {
    use anatomik::io::c3d::{C3dReadOptions, read_c3d};
    let file = builtin("anatomical");
    let set = MarkerSet::plug_in_gait();
    let Some(p) = crate::common::data("c3d/c3dorg_s00_Vicon_pyCGM2_CGM24_Walking01.c3d") else {
        return;
    };
    let traj = read_c3d(&p, &C3dReadOptions::default()).unwrap().0;
    let n = traj.num_samples();
    let swapped = with_swap(&traj, "LKNE", "LTHI", 100..220);
    for loss in [
        anatomik_solvers::Loss::Linear,
        anatomik_solvers::Loss::Cauchy { scale: 0.02 },
        anatomik_solvers::Loss::Cauchy { scale: 0.04 },
        anatomik_solvers::Loss::Huber { scale: 0.02 },
    ] {
        let mut options = CalibrationOptions::default();
        options.motion.loss = loss;
        let clean = calibrate_motion(
            &file,
            &traj,
            &set,
            &traj.up_axis.world_from_lab(),
            0..n,
            &options,
        )
        .unwrap();
        let bad = calibrate_motion(
            &file,
            &swapped,
            &set,
            &traj.up_axis.world_from_lab(),
            0..n,
            &options,
        )
        .unwrap();
        let ds = clean
            .report
            .scales
            .iter()
            .zip(&bad.report.scales)
            .map(|(a, b)| (a.scale / b.scale - 1.0).abs() * 100.0)
            .fold(0.0, f64::max);
        let dm = clean
            .report
            .markers
            .iter()
            .zip(&bad.report.markers)
            .map(|(a, b)| {
                (nalgebra::Vector3::from(a.offset) - nalgebra::Vector3::from(b.offset)).norm() * 1e3
            })
            .fold(0.0, f64::max);
        let (fig, _) = bad.model.build("b").unwrap();
        let sol = solve(&fig, &traj, &set, 0..n);
        let (fig0, _) = clean.model.build("c").unwrap();
        let sol0 = solve(&fig0, &traj, &set, 0..n);
        let in_swap = bad
            .report
            .frame_indices
            .iter()
            .filter(|f| (100..220).contains(*f))
            .count();
        eprintln!(
            "clean picks {:?}\nswapped picks {:?}",
            clean.report.frame_indices, bad.report.frame_indices
        );
        eprintln!(
            "{loss:?}: {in_swap} of {} frames in the swap; scales differ by {ds:.2} %, offsets by {dm:.1} mm; clean-trial RMS with the swapped calibration {:.2} mm (clean calibration {:.2} mm); outliers {}",
            bad.report.frame_indices.len(),
            sol.rms_stats().0 * 1e3,
            sol0.rms_stats().0 * 1e3,
            bad.report.outlier_observations
        );
    }
}
