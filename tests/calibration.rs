//! Subject calibration (issue 6): synthetic recovery, the Jacobian, OpenSim's subject01 and the
//! Plug-in Gait corpus.

use std::collections::HashMap;

use anatomik::ik::calibration::calibration_setup;
use anatomik::ik::{CalibrationOptions, MarkerSet, calibrate, scale_model};
use anatomik::io::{LengthUnit, MarkerTrajectories, PointKind, UnitSource, UpAxis};
use anatomik::kinematics::forward_kinematics;
use anatomik::math::{Iso3, Real, Vec3};
use anatomik::model::{ModelFile, builtin_source};
use anatomik_solvers::arrow::DenseArrow;
use anatomik_solvers::numdiff::check_jacobian;

/// The origin of the joint carrying `link`, in its parent (file units).
fn joint_origin(f: &ModelFile, link: &str) -> Vec3 {
    let section = f.links.iter().find(|l| l.name == link).unwrap();
    Vec3::from(section.joint.frame.translation.unwrap())
}

fn builtin(name: &str) -> ModelFile {
    ModelFile::parse(builtin_source(name).unwrap(), name).unwrap()
}

/// Known scale factors in 0.9–1.15, per link.
fn known_scales(file: &ModelFile) -> HashMap<String, Real> {
    file.links
        .iter()
        .enumerate()
        .map(|(i, l)| (l.name.clone(), 0.9 + 0.25 * ((i * 7 % 11) as Real) / 10.0))
        .collect()
}

/// The truth model: `file` scaled by `scales`, every free marker moved by up to 2 cm.
fn truth_model(file: &ModelFile, scales: &HashMap<String, Real>) -> ModelFile {
    let mut t = scale_model(file, scales);
    for (i, m) in t.markers.iter_mut().enumerate() {
        if !m.fixed {
            let k = i as Real;
            m.offset[0] += 0.02 * (0.7 * k).sin();
            m.offset[1] += 0.015 * (1.3 * k).cos();
            m.offset[2] += 0.01 * (0.4 * k).sin();
        }
    }
    t
}

/// A static trial of `frames` identical frames: the truth model's markers at a standing pose.
fn static_trial(truth: &ModelFile, frames: usize) -> (MarkerTrajectories, Vec<Real>) {
    let (fig, _) = truth.build("truth").unwrap();
    let mut q: Vec<Real> = fig.default_q().iter().copied().collect();
    for (c, co) in fig.coordinates().iter().enumerate() {
        q[c] = match co.name.as_str() {
            "pelvis_ty" => 0.93,
            "pelvis_tx" => 0.3,
            "pelvis_ry" => 0.4,
            n if n.starts_with("hip_flexion") => 0.1,
            n if n.starts_with("knee_flexion") => 0.15,
            n if n.starts_with("ankle") => 0.05,
            _ => q[c],
        };
    }
    let mut data = fig.data();
    forward_kinematics(&fig, &mut data, &q);
    let labels: Vec<String> = fig.markers().iter().map(|m| m.name.clone()).collect();
    let one: Vec<Vec3> = (0..labels.len()).map(|i| data.markers()[i]).collect();
    let traj = MarkerTrajectories {
        kinds: vec![PointKind::Marker; labels.len()],
        labels,
        rate_hz: 100.0,
        time: (0..frames).map(|f| f as Real / 100.0).collect(),
        positions: (0..frames).flat_map(|_| one.iter().copied()).collect(),
        source_units: UnitSource::File(LengthUnit::M),
        up_axis: UpAxis::Y,
        first_sample: 0,
    };
    (traj, q)
}

#[test]
fn calib_synthetic_recovers_scales_and_offsets() {
    for name in ["anatomical", "hinge"] {
        let file = builtin(name);
        let scales = known_scales(&file);
        let truth = truth_model(&file, &scales);
        let (traj, _) = static_trial(&truth, 5);
        let (fig, _) = file.build(name).unwrap();
        let set = MarkerSet::identity(&fig);
        let cal = calibrate(
            &file,
            &traj,
            &set,
            &Iso3::identity(),
            0..5,
            // Every link its own factor (the truth scales each foot link differently).
            &CalibrationOptions {
                tie_feet: false,
                ..CalibrationOptions::default()
            },
        )
        .unwrap();
        let r = &cal.report;
        eprintln!(
            "{name}: static RMS {:.4} mm, iterations {}, {}",
            r.rms_mm, r.iterations, r.termination
        );
        for s in &r.scales {
            let want = scales[&s.link];
            eprintln!("  {:12} {:.5} (truth {want:.5})", s.link, s.scale);
            assert!(
                (s.scale / want - 1.0).abs() < 0.01,
                "{name}: {} scale {} vs {want}",
                s.link,
                s.scale
            );
        }
        let worst = cal
            .model
            .markers
            .iter()
            .zip(&truth.markers)
            .map(|(m, t)| (Vec3::from(m.offset) - Vec3::from(t.offset)).norm())
            .fold(0.0, Real::max);
        eprintln!("  worst marker offset error {:.3} mm", worst * 1e3);
        for (m, t) in cal.model.markers.iter().zip(&truth.markers) {
            let e = (Vec3::from(m.offset) - Vec3::from(t.offset)).norm();
            assert!(
                e < 0.002,
                "{name}: marker {} offset off by {:.2} mm",
                m.name,
                e * 1e3
            );
        }
        // The calibrated model is a valid model file.
        let text = cal.model_text();
        ModelFile::parse(&text, "calibrated")
            .unwrap()
            .build("calibrated")
            .unwrap();
    }
}

#[test]
fn calib_jacobian_matches_finite_differences() {
    for name in ["anatomical", "hinge"] {
        let file = builtin(name);
        let scales = known_scales(&file);
        let truth = truth_model(&file, &scales);
        let (traj, _) = static_trial(&truth, 1);
        let (fig, _) = file.build(name).unwrap();
        let set = MarkerSet::identity(&fig);
        let mut setup = calibration_setup(
            &file,
            &traj,
            &set,
            &Iso3::identity(),
            0..1,
            &CalibrationOptions::default(),
        )
        .unwrap();
        // Move away from the start: scales and offsets non-trivial.
        let mut x = setup.x0.clone();
        let n = x.len();
        for k in 0..n {
            x[k] += 0.01 * ((k as Real) * 0.37).sin();
        }
        let check = check_jacobian(&mut DenseArrow::new(&mut setup.problem), &x, 1e-6);
        eprintln!(
            "{name}: max abs {:.2e} at {:?}, max rel {:.2e}",
            check.max_abs_error, check.max_abs_at, check.max_rel_error
        );
        assert!(check.max_abs_error < 1e-6, "{name}: {check:?}");
    }
}

/// Lower body = pelvis and leg markers: everything except the torso, arm and head markers.
fn is_lower_body(label: &str) -> bool {
    ![
        "Sternum", "Acromium", "Top.Head", "Bicep", "Elbow", "Wrist", "Temple",
    ]
    .iter()
    .any(|u| label.contains(u))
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

/// OpenSim's scale factors for subject01 (`subject01_scaleSet_applied.xml`), on our link names.
/// The tibia's 0.988523 is a manual override in `subject01_Setup_Scale.xml`; OpenSim's own
/// shank measurement (R/L.Knee.Lat–Ankle.Lat) gave 1.11398, which it applied to the talus.
const OPENSIM_SCALES: [(&str, Real); 6] = [
    ("pelvis", 1.02458),
    ("femur_r", 1.14724),
    ("femur_l", 1.14724),
    ("calcaneus_r", 1.02708),
    ("calcaneus_l", 1.02708),
    ("toes_r", 1.02708),
];
const OPENSIM_TIBIA_MANUAL: Real = 0.988523;
const OPENSIM_SHANK_MEASURED: Real = 1.11398;

/// Calibrates the built-in anatomical model on `subject01_static.trc` (the Scale setup's mass,
/// height and time range 1–2 s).
fn subject01_calibration(
    dir: &std::path::Path,
    model: &str,
) -> (anatomik::ik::Calibration, anatomik::model::Figure) {
    use anatomik::io::trc::{TrcReadOptions, read_trc};
    let file = builtin(model);
    let (st, _) = read_trc(
        &dir.join("subject01_static.trc"),
        &TrcReadOptions::default(),
    )
    .unwrap();
    let frames = frames_between(&st.time, 1.0, 2.0);
    let options = CalibrationOptions {
        mass: Some(72.6),
        height: Some(1.8034),
        initial_scale: 1.8034 / 1.75,
        ..CalibrationOptions::default()
    };
    let cal = calibrate(
        &file,
        &st,
        &MarkerSet::gait2354(),
        &st.up_axis.world_from_lab(),
        frames,
        &options,
    )
    .unwrap();
    let (fig, _) = cal.model.build("subject01 calibrated").unwrap();
    (cal, fig)
}

#[test]
fn calib_subject01_walk_within_2mm_of_opensims_scaled_model() {
    use anatomik::ik::opensim::plan_from_setup;
    use anatomik::ik::{IkOptions, solve_trial};
    use anatomik::io::opensim_setup::read_ik_setup;
    use anatomik::io::osim::read_osim;
    use anatomik::io::trc::{TrcReadOptions, read_trc};
    let Some(dir) = crate::common::data("opensim_gait2354") else {
        return;
    };
    let (walk, _) = read_trc(&dir.join("subject01_walk1.trc"), &TrcReadOptions::default()).unwrap();
    let frames = frames_between(&walk.time, 0.4, 1.6);
    assert_eq!(frames.len(), 73);
    let lab = walk.up_axis.world_from_lab();

    // OpenSim's scaled subject model, the setup's weights on the lower-body markers.
    let (mf, _) = read_osim(&dir.join("subject01_simbody.osim")).unwrap();
    let (osim, _) = mf.build("subject01_simbody.osim").unwrap();
    let setup = read_ik_setup(&dir.join("subject01_Setup_IK.xml")).unwrap();
    let plan = plan_from_setup(&osim, &setup, "subject01_Setup_IK.xml").unwrap();
    let mut lower = plan.markers.clone();
    lower.entries.retain(|(l, _, _)| is_lower_body(l));
    assert_eq!(lower.entries.len(), 27);
    let map = lower.resolve(&osim, &walk.labels, "setup").unwrap();
    let theirs_plain = solve_trial(
        &osim,
        &walk,
        &map,
        &lab,
        frames.clone(),
        &IkOptions::default(),
        &mut |_| {},
    )
    .unwrap();
    let with_tasks = IkOptions {
        coordinate_tasks: plan.coordinate_tasks.clone(),
        ..IkOptions::default()
    };
    let theirs_tasks = solve_trial(
        &osim,
        &walk,
        &map,
        &lab,
        frames.clone(),
        &with_tasks,
        &mut |_| {},
    )
    .unwrap();

    // Ours: the built-in anatomical model calibrated on the static trial.
    let (cal, fig) = subject01_calibration(&dir, "anatomical");
    let set = MarkerSet::gait2354();
    let map = set.resolve(&fig, &walk.labels, "gait2354").unwrap();
    assert_eq!(map.pairs.len(), 27);
    let ours = solve_trial(
        &fig,
        &walk,
        &map,
        &lab,
        frames.clone(),
        &IkOptions::default(),
        &mut |_| {},
    )
    .unwrap();
    // And uncalibrated, for the record.
    let generic = anatomik::model::Figure::builtin("anatomical").unwrap();
    let map0 = set.resolve(&generic, &walk.labels, "gait2354").unwrap();
    let uncal = solve_trial(
        &generic,
        &walk,
        &map0,
        &lab,
        frames,
        &IkOptions::default(),
        &mut |_| {},
    )
    .unwrap();
    // The hinge model, calibrated the same way: the hinge-vs-anatomical comparison on real data.
    let (_, hinge) = subject01_calibration(&dir, "hinge");
    let maph = set.resolve(&hinge, &walk.labels, "gait2354").unwrap();
    let lab_frames = frames_between(&walk.time, 0.4, 1.6);
    let hinge_sol = solve_trial(
        &hinge,
        &walk,
        &maph,
        &lab,
        lab_frames,
        &IkOptions::default(),
        &mut |_| {},
    )
    .unwrap();
    for s in [&theirs_plain, &theirs_tasks, &ours, &uncal, &hinge_sol] {
        assert_eq!(s.solved(), 73);
    }
    let mm = |s: &anatomik::ik::TrialSolution| s.rms_stats().0 * 1e3;
    println!(
        "subject01 walk1 0.4–1.6 s, 27 lower-body markers, mean per-frame RMS: OpenSim scaled model {:.2} mm \
         (with the setup's coordinate tasks {:.2} mm); built-in anatomical calibrated {:.2} mm, \
         uncalibrated {:.2} mm; static RMS {:.2} mm; built-in hinge calibrated {:.2} mm",
        mm(&theirs_plain),
        mm(&theirs_tasks),
        mm(&ours),
        mm(&uncal),
        cal.report.rms_mm,
        mm(&hinge_sol)
    );
    assert!(
        mm(&ours) <= mm(&theirs_plain) + 2.0,
        "ours {:.2} mm vs OpenSim's {:.2} mm",
        mm(&ours),
        mm(&theirs_plain)
    );
    assert!(mm(&ours) < mm(&uncal));
}

#[test]
fn calib_subject01_segment_lengths_match_opensims_scale_set() {
    let Some(dir) = crate::common::data("opensim_gait2354") else {
        return;
    };
    let (cal, _) = subject01_calibration(&dir, "anatomical");
    let generic = builtin("anatomical");
    // Segment length along the long axis = the distance from a link's joint to its child joint
    // (femur: hip → knee; tibia: knee → ankle); the foot: heel → toe tip markers.
    let joint = joint_origin;
    let marker =
        |f: &ModelFile, m: &str| Vec3::from(f.markers.iter().find(|k| k.name == m).unwrap().offset);
    let ratio = |child: &str| joint(&cal.model, child).norm() / joint(&generic, child).norm();
    let scale = |l: &str| {
        cal.report
            .scales
            .iter()
            .find(|s| s.link == l)
            .unwrap()
            .scale
    };
    for (link, want) in OPENSIM_SCALES {
        println!(
            "{link}: ours {:.4}, OpenSim {want:.4} ({:+.1} %)",
            scale(link),
            100.0 * (scale(link) / want - 1.0)
        );
        assert!(
            (scale(link) / want - 1.0).abs() < 0.05,
            "{link}: {} vs {want}",
            scale(link)
        );
    }
    for side in ["r", "l"] {
        let femur = ratio(&format!("tibia_{side}"));
        let tibia = ratio(&format!("talus_{side}"));
        let s = side.to_uppercase();
        let foot = (marker(&cal.model, &format!("{s}HEE"))
            - marker(&cal.model, &format!("{s}TOT")))
        .norm()
            / (marker(&generic, &format!("{s}HEE")) - marker(&generic, &format!("{s}TOT"))).norm();
        println!(
            "{side}: femur length ×{femur:.4} (OpenSim 1.14724), tibia ×{tibia:.4} (OpenSim manual {OPENSIM_TIBIA_MANUAL}, measured shank {OPENSIM_SHANK_MEASURED}), foot ×{foot:.4} (OpenSim 1.02708)"
        );
        assert!((femur / 1.14724 - 1.0).abs() < 0.05);
        assert!((foot / 1.02708 - 1.0).abs() < 0.05);
        // The tibia follows the measured knee–ankle distance (OpenSim's shank measurement), not
        // the setup's manual override.
        assert!(
            (tibia / OPENSIM_SHANK_MEASURED - 1.0).abs() < 0.05,
            "tibia {tibia}"
        );
    }
}

/// Solves `frames` of a C3D trial with `fig` and the Plug-in Gait set; mean per-frame RMS (mm)
/// and frames solved.
fn pig_solve(
    fig: &anatomik::model::Figure,
    traj: &MarkerTrajectories,
    frames: std::ops::Range<usize>,
) -> (Real, usize) {
    use anatomik::ik::{IkOptions, solve_trial};
    let map = MarkerSet::plug_in_gait()
        .resolve(fig, &traj.labels, "pig")
        .unwrap();
    let sol = solve_trial(
        fig,
        traj,
        &map,
        &traj.up_axis.world_from_lab(),
        frames,
        &IkOptions::default(),
        &mut |_| {},
    )
    .unwrap();
    (sol.rms_stats().0 * 1e3, sol.solved())
}

fn read_c3d_data(name: &str) -> Option<MarkerTrajectories> {
    use anatomik::io::c3d::{C3dReadOptions, read_c3d};
    let path = crate::common::data(&format!("c3d/{name}"))?;
    Some(read_c3d(&path, &C3dReadOptions::default()).unwrap().0)
}

#[test]
fn calib_plug_in_gait_static_and_motion_pair() {
    let (Some(st), Some(mo)) = (
        read_c3d_data("btk_PiG_Calibration-FlatFoot-One.c3d"),
        read_c3d_data("btk_PiG_Motion3_FF.c3d"),
    ) else {
        return;
    };
    let file = builtin("anatomical");
    let cal = calibrate(
        &file,
        &st,
        &MarkerSet::plug_in_gait(),
        &st.up_axis.world_from_lab(),
        0..1,
        &CalibrationOptions::default(),
    )
    .unwrap();
    let (fig, _) = cal.model.build("pig calibrated").unwrap();
    let generic = anatomik::model::Figure::builtin("anatomical").unwrap();
    // The first 150 of 293 frames keep the test short (the CLI solves all 293: 48.5 mm).
    let n = mo.num_samples().min(150);
    let (ours, solved) = pig_solve(&fig, &mo, 0..n);
    let (uncal, _) = pig_solve(&generic, &mo, 0..n);
    println!(
        "PiG pair: static RMS {:.2} mm over {} markers; Motion3_FF {solved}/{n} frames solved, mean RMS {ours:.2} mm (uncalibrated {uncal:.2} mm)",
        cal.report.rms_mm, cal.report.markers_used
    );
    assert_eq!(cal.report.markers_used, 16);
    assert_eq!(solved, n);
    // The static and the motion trial come from different sessions (the tibial wands differ by
    // 14 cm), so calibration helps less than on matched data; it must still help. Measured: static
    // 7.81 mm, motion 48.47 mm (uncalibrated 56.86 mm); each within 5 %. (With the 5 cm offset
    // bound before issue #11: 8.03 and 48.62 mm.)
    assert!(ours < uncal, "{ours} vs {uncal}");
    assert!(
        (cal.report.rms_mm - 7.81).abs() <= 0.05 * 7.81,
        "{}",
        cal.report.rms_mm
    );
    assert!((ours - 48.47).abs() <= 0.05 * 48.47, "{ours}");
}

#[test]
fn calib_plug_in_gait_trials_from_their_own_static_frame() {
    let generic = anatomik::model::Figure::builtin("anatomical").unwrap();
    let file = builtin("anatomical");
    let set = MarkerSet::plug_in_gait();
    // Measured mean RMS over frames 0..150 (mm), calibrated on the trial's own frame 0; each
    // must stay within 5 % of it (and below the uncalibrated fit). These are the "calibrated
    // on frame 0" column of issue #11's table, which the motion calibration must beat; they
    // were measured with the 5 cm offset bound of that time (the default is now 15 cm), which
    // this test keeps.
    for (name, measured_mm) in [
        ("btk_PiG_Motion3_FF.c3d", 26.15),
        ("c3dorg_s00_Vicon_pyCGM2_CGM24_Walking01.c3d", 9.87),
        ("c3dorg_s32_vicon_zerowire.c3d", 12.10),
        ("pycgm_Movement_trial.c3d", 20.52),
        // 41.59 mm in the issue's table: the cold start of frames 0–35 then landed with the
        // pelvis turned (only LASI and RASI on the pelvis, 130 mm RMS there); since issue #11
        // a root with too few markers is placed by a rigid fit of the whole figure.
        ("c3dorg_s03_gait-pig-nz.c3d", 22.00),
    ] {
        let Some(traj) = read_c3d_data(name) else {
            return;
        };
        // The static frame: the first frame with the most mapped markers present.
        let map = set.resolve(&generic, &traj.labels, "pig").unwrap();
        let count = |f: usize| {
            map.pairs
                .iter()
                .filter(|p| traj.get(f, p.point).is_some())
                .count()
        };
        let n = traj.num_samples();
        let best = (0..n).map(count).max().unwrap();
        let frame = (0..n).find(|&f| count(f) == best).unwrap();
        let cal = calibrate(
            &file,
            &traj,
            &set,
            &traj.up_axis.world_from_lab(),
            frame..frame + 1,
            &CalibrationOptions {
                offset_bound: 0.05,
                ..CalibrationOptions::default()
            },
        )
        .unwrap();
        let (fig, _) = cal.model.build(name).unwrap();
        let frames = 0..n.min(150);
        let (ours, solved) = pig_solve(&fig, &traj, frames.clone());
        let (uncal, _) = pig_solve(&generic, &traj, frames.clone());
        println!(
            "{name}: static frame {frame} ({best} markers), static RMS {:.2} mm; frames {frames:?}: {solved} solved, mean RMS {ours:.2} mm (uncalibrated {uncal:.2} mm)",
            cal.report.rms_mm
        );
        assert_eq!(solved, frames.len(), "{name}");
        assert!(ours < uncal, "{name}: {ours} vs {uncal}");
        assert!(
            (ours - measured_mm).abs() <= 0.05 * measured_mm,
            "{name}: {ours:.2} mm, measured {measured_mm} mm"
        );
    }
}

#[test]
fn calib_functional_hip_centres_recover_a_displaced_hip() {
    use anatomik::ik::synthetic::{SynthOptions, synthesize};
    use anatomik::ik::{FunctionalTrial, calibrate_functional};
    let truth = builtin("anatomical");
    // A noise-free synthetic walk of the built-in anatomical model (hips at ±0.0835 z).
    let walk = synthesize(
        &truth.build("truth").unwrap().0,
        &SynthOptions {
            seconds: 2.0,
            noise: 0.0,
            gap_fraction: 0.0,
            ..SynthOptions::default()
        },
    )
    .unwrap()
    .markers;
    let hip = joint_origin;
    let (st, _) = static_trial(&truth, 3);
    // A wrong generic model: both hips 2 cm off.
    let mut wrong = truth.clone();
    for l in wrong
        .links
        .iter_mut()
        .filter(|l| l.name.starts_with("femur_"))
    {
        let t = l.joint.frame.translation.as_mut().unwrap();
        t[0] += 0.015;
        t[1] -= 0.01;
        t[2] += 0.008;
    }
    let (fig, _) = truth.build("anatomical").unwrap();
    let set = MarkerSet::identity(&fig);
    let lab = walk.up_axis.world_from_lab();
    let cal = calibrate_functional(
        &wrong,
        &st,
        &set,
        &Iso3::identity(),
        0..3,
        FunctionalTrial {
            traj: &walk,
            world_from_lab: &lab,
            frames: 0..walk.num_samples(),
        },
        &CalibrationOptions::default(),
    )
    .unwrap();
    assert_eq!(cal.report.functional.len(), 2);
    for (c, applied) in &cal.report.functional {
        assert!(applied, "{c:?}");
        let link = if c.joint.ends_with("_r") {
            "femur_r"
        } else {
            "femur_l"
        };
        let e = (Vec3::from(c.centre) - hip(&truth, link)).norm();
        let before = (hip(&wrong, link) - hip(&truth, link)).norm();
        println!(
            "{}: functional centre {:.1} mm from the truth (generic was {:.1} mm off), sphere RMS {:.2} mm, {} frames, markers {:?}",
            c.joint,
            e * 1e3,
            before * 1e3,
            c.rms_mm,
            c.frames,
            c.markers
        );
        // Measured 0.3 mm (right) and 0.2 mm (left) on noise-free markers.
        assert!(e < 0.0005, "{}: {:.2} mm", c.joint, e * 1e3);
        let after = (hip(&cal.model, link) - hip(&truth, link)).norm();
        assert!(
            after < 0.0005,
            "calibrated model's hip {:.1} mm off",
            after * 1e3
        );
    }
}

/// Issue 11: `Figure::rescale_from` (the in-place scaling a calibration runs at every
/// evaluation) gives exactly the figure built from `scale_model`'s scaled model file, with the
/// joint-origin corrections applied in the file before scaling. Checked by forward kinematics
/// (every link pose and marker) at random configurations, on the built-in models and on
/// imported OpenSim and biorbd models (coupled spline translations, rotation points).
#[test]
fn issue_0011_rescaled_figure_equals_the_rebuilt_scaled_file() {
    let mut files: Vec<(String, ModelFile)> = ["anatomical", "hinge"]
        .iter()
        .map(|n| (n.to_string(), builtin(n)))
        .collect();
    if let Some(p) = crate::common::data("opensim_gait2354/gait2354_simbody.osim") {
        files.push((
            "gait2354".into(),
            anatomik::io::osim::read_osim(&p).unwrap().0,
        ));
    }
    if let Some(p) = crate::common::data("biorbd/walker_fixed_nomesh.bioMod") {
        let (f, _) =
            anatomik::io::biomod::read_biomod(&p, &anatomik::io::biomod::BiomodOptions::default())
                .unwrap();
        files.push(("walker".into(), f));
    }
    for (name, file) in &files {
        let (generic, _) = file.build(name).unwrap();
        let nl = generic.links().len();
        let scales: Vec<Real> = (0..nl)
            .map(|i| 0.85 + 0.3 * ((i * 7 % 11) as Real) / 10.0)
            .collect();
        // Shift the joints whose parent is a root link (the hips of the gait models).
        let shifts: Vec<Vec3> = (0..nl)
            .map(|i| match generic.links()[i].parent {
                Some(p) if generic.links()[p.index()].parent.is_none() => {
                    Vec3::new(0.01, -0.02 + 0.001 * i as Real, 0.005)
                }
                _ => Vec3::zeros(),
            })
            .collect();
        let mut fig = generic.clone();
        fig.rescale_from(&generic, &scales, &shifts).unwrap();
        // The same in the file: shift, then scale.
        let unit = match file.units.length {
            anatomik::model::FileLength::Metres => 1.0,
            anatomik::model::FileLength::Millimetres => 1e-3,
        };
        let mut shifted = file.clone();
        for (i, l) in generic.links().iter().enumerate() {
            if shifts[i].norm() > 0.0 {
                let section = shifted.links.iter_mut().find(|s| s.name == l.name).unwrap();
                let t = section.joint.frame.translation.get_or_insert([0.0; 3]);
                for a in 0..3 {
                    t[a] += shifts[i][a] / unit;
                }
            }
        }
        let by_name: HashMap<String, Real> = generic
            .links()
            .iter()
            .zip(&scales)
            .map(|(l, s)| (l.name.clone(), *s))
            .collect();
        let (rebuilt, _) = scale_model(&shifted, &by_name).build(name).unwrap();
        let (mut d1, mut d2) = (fig.data(), rebuilt.data());
        let mut worst = 0.0f64;
        for trial in 0..5 {
            let q: Vec<Real> = fig
                .coordinates()
                .iter()
                .enumerate()
                .map(|(c, co)| {
                    let v = co.default + 0.3 * ((c * 13 + trial * 5) as Real).sin();
                    if co.range.0.is_finite() && co.range.1.is_finite() {
                        v.clamp(co.range.0, co.range.1)
                    } else {
                        v
                    }
                })
                .collect();
            forward_kinematics(&fig, &mut d1, &q);
            forward_kinematics(&rebuilt, &mut d2, &q);
            for l in 0..nl {
                let id = anatomik::model::LinkId(l as u32);
                let (a, b) = (d1.world_from_link(id), d2.world_from_link(id));
                worst = worst.max((a.translation.vector - b.translation.vector).norm());
                worst = worst.max(a.rotation.angle_to(&b.rotation));
            }
            for (a, b) in d1.markers().iter().zip(d2.markers()) {
                worst = worst.max((a - b).norm());
            }
        }
        eprintln!("{name}: rescaled vs rebuilt, worst difference {worst:.2e}");
        assert!(worst < 1e-12, "{name}: {worst}");
        // A figure of another structure is refused and left as it was.
        let other = anatomik::model::Figure::builtin(if name == "hinge" {
            "anatomical"
        } else {
            "hinge"
        })
        .unwrap();
        let mut copy = other.clone();
        if copy.motions().len() != generic.motions().len() || copy.links().len() != nl {
            assert!(copy.rescale_from(&generic, &scales, &[]).is_err());
        }
        assert!(fig.rescale_from(&generic, &scales[..nl - 1], &[]).is_err());
        let mut bad = scales.clone();
        bad[0] = -1.0;
        assert!(fig.rescale_from(&generic, &bad, &[]).is_err());
        let _ = &mut copy;
    }
}
