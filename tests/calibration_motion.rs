//! Issue #11: calibration from the motion trial itself (no static trial), by default — the
//! bars (subject01 walk, the five Plug-in Gait walks, synthetic recovery), the robust loss
//! against a label swap, label-swap detection, the quality verdict, the static check and the
//! multi-frame Jacobian.

use std::collections::HashMap;

use anatomik::ik::calibration::{STATIC_MOVEMENT_LIMIT, motion_calibration_setup, static_check};
use anatomik::ik::synthetic::{SynthOptions, synthesize};
use anatomik::ik::{
    CalibrationOptions, IkOptions, MarkerSet, TrialSolution, calibrate_motion, detect_label_swaps,
    scale_model, solve_trial,
};
use anatomik::io::MarkerTrajectories;
use anatomik::math::{Real, Vec3};
use anatomik::model::{Figure, ModelFile, builtin_source};
use anatomik::report::quality::{Verdict, assess};
use anatomik_solvers::Loss;
use anatomik_solvers::arrow::DenseArrow;
use anatomik_solvers::numdiff::check_jacobian;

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

/// Mean per-frame RMS (mm) over the solved frames among the first `n`.
fn mean_rms_first(sol: &TrialSolution, n: usize) -> Real {
    let v: Vec<Real> = sol
        .frames
        .iter()
        .take(n)
        .filter(|f| f.rms.is_finite())
        .map(|f| f.rms)
        .collect();
    v.iter().sum::<Real>() / v.len() as Real * 1e3
}

fn read_c3d_data(name: &str) -> Option<MarkerTrajectories> {
    use anatomik::io::c3d::{C3dReadOptions, read_c3d};
    let path = crate::common::data(&format!("c3d/{name}"))?;
    Some(read_c3d(&path, &C3dReadOptions::default()).unwrap().0)
}

/// The bar: OpenSim's subject01 walk (0.4–1.6 s, the 27 lower-body markers of the gait2354
/// set), the built-in anatomical model calibrated from the walk itself, no static trial: within
/// +1.0 mm of the model calibrated on the static trial (measured here: 10.45 mm; OpenSim's own
/// scaled model gives 10.22 mm, `calibration::calib_subject01_walk_within_2mm_of_opensims_scaled_model`).
#[test]
fn issue_0011_subject01_walk_calibrated_from_the_walk_meets_the_bar() {
    use anatomik::io::trc::{TrcReadOptions, read_trc};
    let Some(dir) = crate::common::data("opensim_gait2354") else {
        return;
    };
    let (walk, _) = read_trc(&dir.join("subject01_walk1.trc"), &TrcReadOptions::default()).unwrap();
    let frames = frames_between(&walk.time, 0.4, 1.6);
    let set = MarkerSet::gait2354();
    let cal = calibrate_motion(
        &builtin("anatomical"),
        &walk,
        &set,
        &walk.up_axis.world_from_lab(),
        frames.clone(),
        &CalibrationOptions::default(),
    )
    .unwrap();
    let (fig, _) = cal.model.build("subject01 from the walk").unwrap();
    let sol = solve(&fig, &walk, &set, frames.clone());
    assert_eq!(sol.solved(), 73);
    let mean = sol.rms_stats().0 * 1e3;
    let r = &cal.report;
    let scale = |l: &str| r.scales.iter().find(|s| s.link == l).unwrap().scale;
    println!(
        "subject01 walk 0.4–1.6 s calibrated from the walk: {} frames, {} iterations ({}), fit RMS {:.2} mm, {:.2} s; walk mean RMS {mean:.2} mm; femur {:.4}/{:.4} (OpenSim 1.14724), tibia {:.4}/{:.4}, pelvis {:.4} (OpenSim 1.02458); hips moved {:.1}/{:.1} mm",
        r.frame_indices.len(),
        r.iterations,
        r.termination,
        r.rms_mm,
        r.seconds,
        scale("femur_r"),
        scale("femur_l"),
        scale("tibia_r"),
        scale("tibia_l"),
        scale("pelvis"),
        r.joint_centres[0].moved_mm,
        r.joint_centres[1].moved_mm,
    );
    // The static calibration, as `calibrate` runs it (the Scale setup's 1–2 s, mass, height).
    let (st, _) = read_trc(
        &dir.join("subject01_static.trc"),
        &TrcReadOptions::default(),
    )
    .unwrap();
    let stat = anatomik::ik::calibrate(
        &builtin("anatomical"),
        &st,
        &set,
        &st.up_axis.world_from_lab(),
        frames_between(&st.time, 1.0, 2.0),
        &CalibrationOptions {
            mass: Some(72.6),
            height: Some(1.8034),
            initial_scale: 1.8034 / 1.75,
            ..CalibrationOptions::default()
        },
    )
    .unwrap();
    let (sfig, _) = stat.model.build("subject01 from the static trial").unwrap();
    let static_mean = solve(&sfig, &walk, &set, frames.clone()).rms_stats().0 * 1e3;
    println!(
        "static-calibrated: {static_mean:.2} mm; bar {:.2} mm",
        static_mean + 1.0
    );
    assert!((static_mean - 10.45).abs() < 0.05, "{static_mean}");
    assert!(mean <= static_mean + 1.0, "{mean} mm");
    // Measured 6.45 mm; within 0.3 mm.
    assert!((mean - 6.45).abs() <= 0.3, "{mean} mm");
    // The 73 frames hold 37 distinct enough poses for the 40 asked.
    assert!(r.frame_indices.len() >= 35 && r.frame_indices.len() <= 40);
    // A plausible subject: the femur and pelvis within 5 % of OpenSim's factors (as the static
    // calibration's test asks), though the walk has no knee or ankle markers and only the
    // pelvis markers are fixed (measured −2.9 % / −2.2 % and −0.3 %).
    for side in ["femur_r", "femur_l"] {
        assert!(
            (scale(side) / 1.14724 - 1.0).abs() < 0.05,
            "{side}: {}",
            scale(side)
        );
    }
    assert!((scale("pelvis") / 1.02458 - 1.0).abs() < 0.05);
}

/// The five Plug-in Gait walks of the issue's table (frames 0–149, the built-in anatomical
/// model): calibrated from their own motion, each fits better than both of its figures
/// (uncalibrated; calibrated on frame 0 — `calibration::calib_plug_in_gait_trials_from_their_own_static_frame`
/// reproduces that column), and the median is at most 15 mm.
#[test]
fn issue_0011_plug_in_gait_walks_beat_both_figures_of_the_table() {
    let file = builtin("anatomical");
    let set = MarkerSet::plug_in_gait();
    // (trial, uncalibrated, calibrated on frame 0, measured now), mm over frames 0..150.
    let table = [
        ("btk_PiG_Motion3_FF.c3d", 56.5, 26.2, 15.46),
        (
            "c3dorg_s00_Vicon_pyCGM2_CGM24_Walking01.c3d",
            21.6,
            9.9,
            7.46,
        ),
        ("c3dorg_s32_vicon_zerowire.c3d", 22.4, 12.1, 10.14),
        ("pycgm_Movement_trial.c3d", 47.0, 20.5, 10.46),
        // The table's 41.6 mm came from cold starts that turned the pelvis in frames 0–35
        // (two pelvis markers); with the cold start fixed, frame-0 calibration gives 22.0 mm,
        // the stricter figure to beat.
        ("c3dorg_s03_gait-pig-nz.c3d", 45.9, 22.0, 7.39),
    ];
    let mut got = Vec::new();
    for (name, uncal, frame0, measured) in table {
        let Some(traj) = read_c3d_data(name) else {
            return;
        };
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
        let (fig, _) = cal.model.build(name).unwrap();
        let sol = solve(&fig, &traj, &set, 0..n);
        let first = mean_rms_first(&sol, 150);
        let worst = sol
            .labels
            .iter()
            .zip(sol.marker_rms())
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap();
        println!(
            "{name}: calibrated on {} frames ({} iterations, {:.2} s), fit RMS {:.2} mm; frames 0..150 mean RMS {first:.2} mm (table: {uncal} uncalibrated, {frame0} on frame 0), whole trial {:.2} mm; worst marker {} {:.1} mm",
            cal.report.frame_indices.len(),
            cal.report.iterations,
            cal.report.seconds,
            cal.report.rms_mm,
            sol.rms_stats().0 * 1e3,
            worst.0,
            worst.1 * 1e3
        );
        assert!(first < frame0 && first < uncal, "{name}: {first} mm");
        assert!(
            (first - measured).abs() <= 0.05 * measured,
            "{name}: {first:.2} mm, measured {measured} mm"
        );
        got.push(first);
    }
    got.sort_by(Real::total_cmp);
    println!("median {:.2} mm (bar 15 mm)", got[2]);
    assert!(got[2] <= 15.0);
}

/// Known per-link factors in 0.9–1.15 (each foot's links share one, as the default groups
/// them; `calibration::calib_synthetic_recovers_scales_and_offsets` frees them).
fn known_scales(file: &ModelFile) -> HashMap<String, Real> {
    file.links
        .iter()
        .enumerate()
        .map(|(i, l)| {
            let foot = ["talus", "calcaneus", "toes"]
                .iter()
                .any(|f| l.name.starts_with(f));
            let k = if foot {
                if l.name.ends_with("_r") { 3 } else { 9 }
            } else {
                i
            };
            (l.name.clone(), 0.9 + 0.25 * ((k * 7 % 11) as Real) / 10.0)
        })
        .collect()
}

/// The synthetic bar: a `synth` trial (3 s, 1 mm noise, 5 % gaps) of a scaled figure (factors
/// 0.9–1.15, every free marker moved by up to 2 cm), no static trial. Calibrated from the
/// motion: scales within 1 %, marker offsets within 2 mm, and the joint angles of the whole
/// trial solved with the calibrated model within 0.5° (RMS over frames) of the truth — every
/// joint but the toes', which the noise alone puts at 0.7–0.8° even with the truth model; every
/// angle, the toes' included, within 0.1° of the truth model's own solve.
#[test]
fn issue_0011_synthetic_scaled_figure_is_recovered_from_its_motion() {
    for name in ["anatomical", "hinge"] {
        let file = builtin(name);
        let scales = known_scales(&file);
        let mut truth = scale_model(&file, &scales);
        for (i, m) in truth.markers.iter_mut().enumerate() {
            if !m.fixed {
                let k = i as Real;
                m.offset[0] += 0.012 * (0.7 * k).sin();
                m.offset[1] += 0.012 * (1.3 * k).cos();
                m.offset[2] += 0.01 * (0.4 * k).sin();
            }
        }
        let (truth_fig, _) = truth.build("truth").unwrap();
        let trial = synthesize(&truth_fig, &SynthOptions::default()).unwrap();
        let traj = &trial.markers;
        let (generic, _) = file.build(name).unwrap();
        let set = MarkerSet::identity(&generic);
        let n = traj.num_samples();
        let cal = calibrate_motion(
            &file,
            traj,
            &set,
            &traj.up_axis.world_from_lab(),
            0..n,
            &CalibrationOptions::default(),
        )
        .unwrap();
        let r = &cal.report;
        let worst_scale = r
            .scales
            .iter()
            .filter(|s| s.observed)
            .map(|s| (s.link.clone(), (s.scale / scales[&s.link] - 1.0).abs()))
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap();
        let worst_offset = cal
            .model
            .markers
            .iter()
            .zip(&truth.markers)
            .map(|(m, t)| {
                (
                    m.name.clone(),
                    (Vec3::from(m.offset) - Vec3::from(t.offset)).norm(),
                )
            })
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap();
        let (fig, _) = cal.model.build("calibrated").unwrap();
        let sol = solve(&fig, traj, &set, 0..n);
        // The same trial solved with the truth model: the error the 1 mm noise leaves.
        let sol_truth = solve(&truth_fig, traj, &set, 0..n);
        // Angles: RMS over frames of each angular primary coordinate's error.
        let angle_rms = |sol: &TrialSolution, c: usize| {
            let e: Vec<Real> = (0..n)
                .filter(|&f| sol.q[f][c].is_finite() && sol.observed[f][c])
                .map(|f| sol.q[f][c] - trial.q[f][c])
                .collect();
            (e.iter().map(|v| v * v).sum::<Real>() / e.len() as Real)
                .sqrt()
                .to_degrees()
        };
        let mut worst_angle = (String::new(), 0.0);
        let mut worst_excess: (String, Real) = (String::new(), Real::NEG_INFINITY);
        for (c, co) in fig.coordinates().iter().enumerate() {
            if co.locked || co.quantity != anatomik::model::Quantity::Angle {
                continue;
            }
            let (ours, floor) = (angle_rms(&sol, c), angle_rms(&sol_truth, c));
            println!("  {name} {}: {ours:.3}° (truth model {floor:.3}°)", co.name);
            // The toe joint is seen by one marker 4–6 cm from its axis: 1 mm of noise leaves
            // 0.7–0.8° there even with the truth model; the bar applies to the other joints.
            if !co.name.starts_with("mtp") && ours > worst_angle.1 {
                worst_angle = (co.name.clone(), ours);
            }
            if ours - floor > worst_excess.1 {
                worst_excess = (co.name.clone(), ours - floor);
            }
        }
        println!(
            "{name}: {} frames, {} iterations ({:.2} s), fit RMS {:.2} mm; worst scale {} {:.2} %, worst offset {} {:.2} mm, worst angle {} {:.3}°, walk RMS {:.2} mm; hips moved {:.1}/{:.1} mm",
            r.frame_indices.len(),
            r.iterations,
            r.seconds,
            r.rms_mm,
            worst_scale.0,
            worst_scale.1 * 100.0,
            worst_offset.0,
            worst_offset.1 * 1e3,
            worst_angle.0,
            worst_angle.1,
            sol.rms_stats().0 * 1e3,
            r.joint_centres.first().map_or(0.0, |c| c.moved_mm),
            r.joint_centres.get(1).map_or(0.0, |c| c.moved_mm),
        );
        assert!(worst_scale.1 < 0.01, "{name}: {worst_scale:?}");
        assert!(worst_offset.1 < 0.002, "{name}: {worst_offset:?}");
        assert!(worst_angle.1 < 0.5, "{name}: {worst_angle:?}");
        // Every angle (the toes' too) within 0.1° of what the truth model achieves.
        assert!(worst_excess.1 < 0.1, "{name}: {worst_excess:?}");
    }
}

/// A copy of `traj` with the labels `a` and `b` swapped in frames `frames`.
fn with_swap(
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

/// The robust loss: a label swap (LKNE ↔ LTHI over frames 100–219 of the 493 of Walking01,
/// a quarter of the walking) barely moves the calibration under the default Cauchy loss, and
/// pulls it far under least squares. The swap is then found by frame, with both labels.
#[test]
fn issue_0011_a_label_swap_neither_pulls_the_calibration_nor_goes_unreported() {
    let Some(traj) = read_c3d_data("c3dorg_s00_Vicon_pyCGM2_CGM24_Walking01.c3d") else {
        return;
    };
    let file = builtin("anatomical");
    let set = MarkerSet::plug_in_gait();
    let n = traj.num_samples();
    let lab = traj.up_axis.world_from_lab();
    let swapped = with_swap(&traj, "LKNE", "LTHI", 100..220);
    let mut outcome = Vec::new();
    for loss in [Loss::Cauchy { scale: 0.02 }, Loss::Linear] {
        let mut options = CalibrationOptions::default();
        options.motion.loss = loss;
        let clean = calibrate_motion(&file, &traj, &set, &lab, 0..n, &options).unwrap();
        let bad = calibrate_motion(&file, &swapped, &set, &lab, 0..n, &options).unwrap();
        let ds = clean
            .report
            .scales
            .iter()
            .zip(&bad.report.scales)
            .map(|(a, b)| (a.scale / b.scale - 1.0).abs())
            .fold(0.0, Real::max);
        let dm = clean
            .report
            .markers
            .iter()
            .zip(&bad.report.markers)
            .map(|(a, b)| (Vec3::from(a.offset) - Vec3::from(b.offset)).norm())
            .fold(0.0, Real::max);
        let (fig, _) = bad.model.build("swapped").unwrap();
        let rms = solve(&fig, &traj, &set, 0..n).rms_stats().0 * 1e3;
        let (fig0, _) = clean.model.build("clean").unwrap();
        let rms0 = solve(&fig0, &traj, &set, 0..n).rms_stats().0 * 1e3;
        let in_swap = bad
            .report
            .frame_indices
            .iter()
            .filter(|f| (100..220).contains(*f))
            .count();
        println!(
            "{loss:?}: {in_swap} of {} calibration frames in the swap; scales differ by {:.2} %, offsets by {:.1} mm; the clean trial fits to {rms:.2} mm with it ({rms0:.2} mm with the clean calibration); {} outlier observations",
            bad.report.frame_indices.len(),
            ds * 100.0,
            dm * 1e3,
            bad.report.outlier_observations
        );
        outcome.push((ds, dm, rms - rms0));
    }
    // Measured: Cauchy 1.73 %, 7.2 mm, +0.12 mm; least squares 29 %, 95 mm, +20.9 mm.
    let (ds, dm, drms) = outcome[0];
    assert!(ds < 0.025 && dm < 0.010 && drms < 0.3, "{:?}", outcome[0]);
    let (ds, dm, drms) = outcome[1];
    assert!(ds > 0.1 && dm > 0.05 && drms > 10.0, "{:?}", outcome[1]);

    // Detection: solve the swapped trial with the (robust) calibration; one swap, both labels,
    // by frame.
    let cal = calibrate_motion(
        &file,
        &swapped,
        &set,
        &lab,
        0..n,
        &CalibrationOptions::default(),
    )
    .unwrap();
    let (fig, _) = cal.model.build("swapped").unwrap();
    let map = set.resolve(&fig, &swapped.labels, "pig").unwrap();
    let sol = solve(&fig, &swapped, &set, 0..n);
    let swaps = detect_label_swaps(&fig, &swapped, &map, &lab, &sol, 0..n);
    println!("{swaps:?}");
    assert_eq!(swaps.len(), 1, "{swaps:?}");
    let s = &swaps[0];
    let mut labels = s.labels.clone();
    labels.sort();
    assert_eq!(labels, ["LKNE", "LTHI"]);
    assert!(
        s.frame.abs_diff(100) <= 1 && s.until_frame.abs_diff(219) <= 1,
        "{s:?}"
    );
    assert!(s.to_string().contains("look swapped from frame"), "{s}");
    // The verdict says so; the clean trial has none.
    let q = assess(&sol, &swaps, true);
    assert_eq!(q.verdict, Verdict::Poor);
    assert!(q.reasons.iter().any(|r| r.kind == "label_swap"), "{q:?}");
    let clean_sol = solve(&fig, &traj, &set, 0..n);
    assert!(detect_label_swaps(&fig, &traj, &map, &lab, &clean_sol, 0..n).is_empty());
}

/// The verdict in plain words: BTK's Motion3 with the uncalibrated model is poor (mean RMS
/// 56.9 mm, the tibial wands above 100 mm, 95 iterations per frame), and says to calibrate;
/// calibrated from the motion, only a coordinate on its bound is left.
#[test]
fn issue_0011_quality_verdict_names_the_reasons_and_what_to_try() {
    let Some(traj) = read_c3d_data("btk_PiG_Motion3_FF.c3d") else {
        return;
    };
    let set = MarkerSet::plug_in_gait();
    let n = traj.num_samples().min(150);
    let generic = Figure::builtin("anatomical").unwrap();
    let sol = solve(&generic, &traj, &set, 0..n);
    let q = assess(&sol, &[], false);
    println!("uncalibrated: {}", q.line());
    assert_eq!(q.verdict, Verdict::Poor);
    let kinds: Vec<&str> = q.reasons.iter().map(|r| r.kind.as_str()).collect();
    assert!(
        kinds.contains(&"mean_rms") && kinds.contains(&"marker_rms"),
        "{kinds:?}"
    );
    assert!(
        q.line().contains("calibrate it (--calibrate auto"),
        "{}",
        q.line()
    );
    assert!(q.line().contains("RTIB"), "{}", q.line());
    let cal = calibrate_motion(
        &builtin("anatomical"),
        &traj,
        &set,
        &traj.up_axis.world_from_lab(),
        0..traj.num_samples(),
        &CalibrationOptions::default(),
    )
    .unwrap();
    let (fig, _) = cal.model.build("cal").unwrap();
    let sol = solve(&fig, &traj, &set, 0..n);
    let q = assess(&sol, &[], true);
    println!(
        "calibrated: {} (mean {:.2} mm)",
        q.line(),
        sol.rms_stats().0 * 1e3
    );
    // Calibrated, the RMS and marker reasons go; what stays is the left subtalar angle on its
    // bound in 23 % of the frames (the foot has three markers, and the subtalar axis is seen
    // weakly), which the verdict still reports.
    let kinds: Vec<&str> = q.reasons.iter().map(|r| r.kind.as_str()).collect();
    assert_eq!(kinds, ["on_bound"], "{q:?}");
    assert!(q.line().contains("subtalar_angle_l"), "{}", q.line());
}

/// The static check: subject01's static trial (1–2 s, the Scale setup's window) is still (its
/// markers move 4.3 mm at most, measured); its walk, passed as a static trial, is not.
#[test]
fn calib_static_check_passes_a_standing_trial_and_flags_a_walk() {
    use anatomik::io::trc::{TrcReadOptions, read_trc};
    let Some(dir) = crate::common::data("opensim_gait2354") else {
        return;
    };
    let (st, _) = read_trc(
        &dir.join("subject01_static.trc"),
        &TrcReadOptions::default(),
    )
    .unwrap();
    let check = static_check(
        &st,
        frames_between(&st.time, 1.0, 2.0),
        &[],
        STATIC_MOVEMENT_LIMIT,
    );
    println!("static: {check}");
    assert!(check.passed(), "{check}");
    let largest = check.largest.as_ref().unwrap().movement_mm;
    assert!((largest - 4.3).abs() < 0.5, "{largest}");
    let (walk, _) = read_trc(&dir.join("subject01_walk1.trc"), &TrcReadOptions::default()).unwrap();
    let check = static_check(
        &walk,
        frames_between(&walk.time, 0.75, 1.75),
        &[],
        STATIC_MOVEMENT_LIMIT,
    );
    println!("walk: {check}");
    assert!(!check.passed());
    assert!(check.moving.len() > 20, "{check}");
    assert!(check.to_string().contains("this is not a static trial"));
}

/// The multi-frame problem's analytic Jacobian (pose blocks, scales, hip centres, marker
/// offsets) against central differences, on three frames of the bundled walk.
#[test]
fn issue_0011_motion_calibration_jacobian_matches_finite_differences() {
    use anatomik::io::trc::{TrcReadOptions, read_trc};
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/datasets/synthetic/walk_anatomical.trc"
    );
    let (traj, _) = read_trc(path.as_ref(), &TrcReadOptions::default()).unwrap();
    for name in ["anatomical", "hinge"] {
        let file = builtin(name);
        let (fig, _) = file.build(name).unwrap();
        let mut setup = motion_calibration_setup(
            &file,
            &traj,
            &MarkerSet::identity(&fig),
            &traj.up_axis.world_from_lab(),
            &[10, 60, 140],
            &CalibrationOptions::default(),
        )
        .unwrap();
        assert_eq!(setup.problem.num_frames(), 3);
        let mut x = setup.x0.clone();
        for k in 0..x.len() {
            x[k] += 0.01 * ((k as Real) * 0.37).sin();
        }
        let check = check_jacobian(&mut DenseArrow::new(&mut setup.problem), &x, 1e-6);
        println!(
            "{name}: {} parameters, max abs {:.2e} at {:?}",
            x.len(),
            check.max_abs_error,
            check.max_abs_at
        );
        assert!(check.max_abs_error < 1e-6, "{name}: {check:?}");
    }
}

/// `anatomik calibrate --setup subject01_Setup_Scale.xml` runs OpenSim's Scale tool setup: its
/// generic model (gait2354_simbody.osim) with its marker set, its measurements over 1–2 s and
/// manual scales, its marker placer's weights and window. The scale factors equal OpenSim's
/// (`subject01_scaleSet_applied.xml`) to 1e-5, and the walk solved with the resulting model and
/// the IK setup fits within 0.2 mm of OpenSim's own scaled model (measured 22.00 against
/// 21.94 mm, `cli::solve_with_an_opensim_setup_matches_the_reference_frames`).
#[test]
fn issue_0011_opensim_scale_setup_reproduces_opensims_scale_set_and_walk_fit() {
    let Some(dir) = crate::common::data("opensim_gait2354") else {
        return;
    };
    let out = crate::common::TempDir::new("calib-scale-setup");
    let model = out.join("subject01.toml");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_anatomik"))
        .arg("calibrate")
        .arg("--setup")
        .arg(dir.join("subject01_Setup_Scale.xml"))
        .arg("--out")
        .arg(&model)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    // What was approximated is said: the patellae are not bodies of the model, and the
    // placer's coordinate tasks are not used.
    assert!(
        stderr.contains("\"patella_r\" is not in the model"),
        "{stderr}"
    );
    assert!(stderr.contains("coordinate tasks are not used"), "{stderr}");
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("subject01.json")).unwrap()).unwrap();
    let scales: HashMap<String, f64> = report["calibration"]["scales"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| {
            (
                s["link"].as_str().unwrap().to_string(),
                s["scale"].as_f64().unwrap(),
            )
        })
        .collect();
    let applied = std::fs::read_to_string(dir.join("subject01_scaleSet_applied.xml")).unwrap();
    let doc = roxmltree::Document::parse(&applied).unwrap();
    let mut checked = 0;
    for s in doc.descendants().filter(|n| n.has_tag_name("Scale")) {
        let text = |tag: &str| {
            s.children()
                .find(|c| c.has_tag_name(tag))
                .and_then(|c| c.text())
                .unwrap_or("")
                .trim()
                .to_string()
        };
        let segment = text("segment");
        let want: f64 = text("scales")
            .split_whitespace()
            .next()
            .unwrap()
            .parse()
            .unwrap();
        let Some(ours) = scales.get(&segment) else {
            assert_eq!(segment, "ground");
            continue;
        };
        println!("{segment}: ours {ours:.6}, OpenSim {want}");
        assert!(
            (ours / want - 1.0).abs() < 1e-5,
            "{segment}: {ours} vs {want}"
        );
        checked += 1;
    }
    assert_eq!(checked, 12);
    // The placed markers fit the static pose (OpenSim's marker placer moves them onto it).
    let rms = report["calibration"]["rms_mm"].as_f64().unwrap();
    assert!(rms < 0.5, "{rms}");
    // The walk with the IK setup: our model against OpenSim's.
    let solve = |model: &std::path::Path, name: &str| {
        let dst = out.join(name);
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_anatomik"))
            .arg("solve")
            .arg(dir.join("subject01_walk1.trc"))
            .arg("--model")
            .arg(model)
            .arg("--setup")
            .arg(dir.join("subject01_Setup_IK.xml"))
            .arg("--out")
            .arg(&dst)
            .arg("--quiet")
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let s: serde_json::Value = serde_json::from_slice(
            &std::fs::read(dst.join("subject01_walk1_summary.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(
            s["calibration"]["source"], "none",
            "the setup's model is solved as it is"
        );
        s["mean_rms_mm"].as_f64().unwrap()
    };
    let ours = solve(&model, "ours");
    let theirs = solve(&dir.join("subject01_simbody.osim"), "theirs");
    println!("walk with the IK setup: ours {ours:.2} mm, OpenSim's scaled model {theirs:.2} mm");
    assert!((ours - theirs).abs() < 0.2, "{ours} vs {theirs}");
}

/// The Scale setup reader: errors name the file, the line and the element.
#[test]
fn issue_0011_scale_setup_errors_name_the_file_line_and_element() {
    use anatomik::io::opensim_scale::{parse_marker_set, parse_scale_setup};
    let dir = std::path::Path::new(".");
    let e = parse_scale_setup("<OpenSimDocument><IKTool/></OpenSimDocument>", "s.xml", dir)
        .unwrap_err();
    assert!(
        e.to_string()
            .contains("s.xml: not an OpenSim ScaleTool setup"),
        "{e}"
    );
    let e =
        parse_scale_setup("<ScaleTool>\n<mass>heavy</mass></ScaleTool>", "s.xml", dir).unwrap_err();
    assert!(
        e.to_string()
            .contains("s.xml:2: mass: \"heavy\" is not a finite number"),
        "{e}"
    );
    let e = parse_scale_setup(
        "<ScaleTool><ModelScaler><ScaleSet><objects>\n<Scale><scales>1 2</scales><segment>femur_r</segment></Scale>\n</objects></ScaleSet></ModelScaler></ScaleTool>",
        "s.xml",
        dir,
    )
    .unwrap_err();
    assert!(
        e.to_string()
            .contains("s.xml:2: Scale \"femur_r\" › scales"),
        "{e}"
    );
    let e = parse_marker_set("<MarkerSet><objects>\n<Marker name=\"A\"><location>0 0 0</location></Marker></objects></MarkerSet>", "m.xml")
        .unwrap_err();
    assert!(e.to_string().contains("m.xml:2: Marker \"A\""), "{e}");
    // A broken file is a parse error with its place.
    assert!(
        parse_scale_setup("<ScaleTool>", "s.xml", dir)
            .unwrap_err()
            .to_string()
            .starts_with("s.xml:")
    );
}

/// `anatomik calibrate` on a walking trial: a warning names the moving markers; with
/// `--strict` it refuses (exit 2) and writes nothing. A still trial passes silently.
#[test]
fn issue_0011_calibrate_warns_on_a_moving_static_trial_and_refuses_with_strict() {
    let Some(dir) = crate::common::data("opensim_gait2354") else {
        return;
    };
    let out = crate::common::TempDir::new("calib-strict");
    let run = |trial: &str, strict: bool| {
        let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_anatomik"));
        c.arg("calibrate")
            .arg(dir.join(trial))
            .args(["--markerset", "gait2354", "--quiet", "--out"])
            .arg(out.join(format!("{trial}.toml")));
        if strict {
            c.arg("--strict");
        }
        c.output().unwrap()
    };
    let o = run("subject01_walk1.trc", false);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(
        stderr.contains("during the static window")
            && stderr.contains("this is not a static trial"),
        "{stderr}"
    );
    std::fs::remove_file(out.join("subject01_walk1.trc.toml")).unwrap();
    let o = run("subject01_walk1.trc", true);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("(--strict)") && stderr.contains("subject01_walk1.trc"),
        "{stderr}"
    );
    assert!(!out.join("subject01_walk1.trc.toml").exists());
    let o = run("subject01_static.trc", true);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(!stderr.contains("static window"), "{stderr}");
}
