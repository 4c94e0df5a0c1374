//! Issue #10, defects 6–8: what the robustness reproducers (`../shared/datasets/robustness/`)
//! and their neighbours must give now — a clean error naming the file, the place and the
//! reason, or a correct result with a warning — instead of an exit 0 with empty or absurd
//! output.
//!
//! - 6: a trial with no solved frame is an error with its reason; weights are finite and
//!   positive everywhere; weight ratios the solver cannot bear are refused or warned about;
//! - 7: the plausibility rules at the file boundary (docs/formats.md § Plausibility);
//! - 8: axes that overflow when normalised.

use std::path::{Path, PathBuf};

use anatomik::batch::read_folder_settings;
use anatomik::ik::opensim::plan_from_setup;
use anatomik::ik::{
    IkError, IkOptions, MarkerSet, NoSolution, TrialSolution, WEIGHT_RATIO_WARN, max_weight_ratio,
    solve_trial,
};
use anatomik::io::c3d::{C3dError, C3dReadOptions, C3dWriteOptions, read_c3d, read_c3d_bytes};
use anatomik::io::opensim_setup::{parse_ik_setup, read_ik_setup};
use anatomik::io::osim::{OsimError, parse_osim, read_osim};
use anatomik::io::trc::{TrcError, TrcReadOptions, read_trc, read_trc_from};
use anatomik::io::{
    LengthUnit, MAX_LAB_DISTANCE_M, MAX_MEDIAN_SPAN_M, MarkerTrajectories, PlausibilityError,
    PointKind,
};
use anatomik::model::{Figure, ModelError, ModelFile};

use crate::cli::anatomik;
use crate::compare::BUNDLED;

use crate::common::TempDir as Tmp;

fn robustness(name: &str) -> Option<PathBuf> {
    crate::require_data!(&format!("robustness/{name}"))
}

/// Solves `frames` of `traj` with `fig` and `set`, as `anatomik solve` does.
fn solve(
    fig: &Figure,
    traj: &MarkerTrajectories,
    set: &MarkerSet,
    frames: std::ops::Range<usize>,
) -> Result<TrialSolution, IkError> {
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
}

fn bundled() -> (MarkerTrajectories, String) {
    let text = std::fs::read_to_string(BUNDLED).unwrap();
    let (t, w) = read_trc_from(text.as_bytes(), "walk.trc", &TrcReadOptions::default()).unwrap();
    assert!(w.is_empty(), "{w:?}");
    (t, text)
}

/// The bundled walk's TRC text with data row `row` (0-based) edited by `edit` on its cells.
fn edit_row(text: &str, row: usize, edit: impl Fn(&mut Vec<String>)) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let mut cells: Vec<String> = lines[6 + row].split('\t').map(str::to_string).collect();
    edit(&mut cells);
    lines[6 + row] = cells.join("\t");
    lines.join("\n") + "\n"
}

// ---- defect 8: axes ------------------------------------------------------------------------

#[test]
fn issue_0010_axis_1e200_is_an_error_naming_file_link_joint_motion_and_value() {
    let Some(path) = robustness("axis_1e200_becomes_zero.toml") else {
        return;
    };
    let e = Figure::from_toml_file(&path).unwrap_err();
    assert!(
        matches!(&e, ModelError::AxisLength { axis, length, .. }
            if (axis[0] / 1e200 - 1.0).abs() < 1e-15 && (length / 1e200 - 1.0).abs() < 1e-12),
        "{e:?}"
    );
    let msg = e.to_string();
    for part in [
        "axis_1e200_becomes_zero.toml",
        "link \"tibia_r\"",
        "joint \"knee_r\"",
        "motion \"knee_flexion_r\"",
        "[1e200, 0.0, 0.0]",
    ] {
        assert!(msg.contains(part), "{part}: {msg}");
    }
}

#[test]
fn issue_0010_axes_normalise_by_their_largest_component() {
    let Some(path) = robustness("axis_1e200_becomes_zero.toml") else {
        return;
    };
    let text = std::fs::read_to_string(&path).unwrap();
    let with = |axis: &str| {
        let t = text.replace("axis = [1e200, 0.0, 0.0]", &format!("axis = {axis}"));
        assert_ne!(t, text);
        ModelFile::parse(&t, "knee.toml")
            .unwrap()
            .build("knee.toml")
    };
    // Too long to be a direction, even when every component is finite (the norm is not).
    for axis in ["[1e200, 1e200, 0.0]", "[0.0, -1e10, 0.0]"] {
        let e = with(axis).unwrap_err();
        assert!(matches!(e, ModelError::AxisLength { .. }), "{axis}: {e}");
    }
    // Zero, or so short that it is zero.
    for axis in ["[0.0, 0.0, 0.0]", "[1e-200, 0.0, 0.0]", "[1e-10, 0.0, 0.0]"] {
        let e = with(axis).unwrap_err();
        assert!(matches!(e, ModelError::ZeroAxis { .. }), "{axis}: {e}");
    }
    // Not finite.
    let e = with("[inf, 0.0, 0.0]").unwrap_err();
    assert!(e.to_string().contains("not finite"), "{e}");
    // Inside the range: normalised with a warning, and the direction is exact.
    let (a, wa) = with("[1e8, 0.0, 0.0]").unwrap();
    let (b, wb) = with("[1.0, 0.0, 0.0]").unwrap();
    assert!(
        wa.iter().any(|w| w.message.contains("normalised")),
        "{wa:?}"
    );
    assert!(
        wb.iter().all(|w| !w.message.contains("normalised")),
        "{wb:?}"
    );
    let q = a.default_q();
    let (mut da, mut db) = (a.data(), b.data());
    anatomik::kinematics::forward_kinematics(&a, &mut da, q.as_slice());
    anatomik::kinematics::forward_kinematics(&b, &mut db, q.as_slice());
    for (x, y) in da.markers().iter().zip(db.markers()) {
        assert!((x - y).amax() < 1e-15);
    }
}

#[test]
fn issue_0010_osim_overflowing_axes_are_errors() {
    // A coordinate-driven axis: rejected when the imported model is built.
    let text = crate::io_osim::PENDULUM.replace(
        "<coordinates>q</coordinates><axis>0 0 1</axis>",
        "<coordinates>q</coordinates><axis>0 0 1e200</axis>",
    );
    assert_ne!(text, crate::io_osim::PENDULUM);
    let (file, _) = parse_osim(&text, "pendulum.osim").unwrap();
    let e = file.build("pendulum.osim").unwrap_err().to_string();
    assert!(
        e.contains("pendulum.osim") && e.contains("shoulder") && e.contains("1e200"),
        "{e}"
    );
    // A constant axis (folded into the frames on import): rejected by the importer.
    let text = crate::io_osim::PENDULUM.replace(
        r#"<TransformAxis name="translation1"><coordinates>q</coordinates><axis>1 0 0</axis>
          <SimmSpline name="function"><x>-1 0 1</x><y>-0.01 0 0.02</y></SimmSpline>
        </TransformAxis>"#,
        r#"<TransformAxis name="rotation2"><coordinates></coordinates><axis>1e200 0 0</axis>
          <Constant name="function"><value>0.4</value></Constant></TransformAxis>"#,
    );
    assert_ne!(text, crate::io_osim::PENDULUM);
    let e = parse_osim(&text, "pendulum.osim").unwrap_err();
    assert!(matches!(e, OsimError::Invalid { .. }), "{e:?}");
    let msg = e.to_string();
    assert!(
        msg.contains("pendulum.osim:") && msg.contains("rotation2") && msg.contains("1e200"),
        "{msg}"
    );
    // The same axis scaled to unit length imports (the check is on length, not direction).
    let ok = text.replace("<axis>1e200 0 0</axis>", "<axis>1 0 0</axis>");
    assert!(parse_osim(&ok, "pendulum.osim").is_ok());
}

#[test]
fn issue_0010_biomod_overflowing_rt_is_an_error() {
    use anatomik::io::biomod::{BiomodError, BiomodOptions, parse_biomod};
    let leg = crate::io_biomod::LEG;
    // RᵀR overflows (∞ and NaN entries) and the determinant is −∞: rejected, whether or not
    // reflections are repaired.
    let text = leg.replace(
        "        1 0 0 0\n        0 1 0 1\n",
        "        1e200 1e200 0 0\n        1e200 -1e200 0 1\n",
    );
    assert_ne!(text, leg);
    for opts in [
        BiomodOptions::default(),
        BiomodOptions {
            repair: true,
            ..Default::default()
        },
    ] {
        let e = parse_biomod(&text, "leg.bioMod", &opts).unwrap_err();
        assert!(
            matches!(&e, BiomodError::NotARotation { segment, .. } if segment == "thigh")
                || matches!(&e, BiomodError::Reflection { segments, .. } if segments[0].0 == "thigh"),
            "{e:?}"
        );
        assert!(e.to_string().starts_with("leg.bioMod:"), "{e}");
    }
}

// ---- defect 7: plausibility ------------------------------------------------------------

#[test]
fn issue_0010_coords_1e30_become_missing_with_a_warning_and_the_fit_is_sane() {
    let Some(path) = robustness("coords_1e30_no_warning.c3d") else {
        return;
    };
    let (t, w) = read_c3d(&path, &C3dReadOptions::default()).unwrap();
    let rtib = t.index_of("RTIB").unwrap();
    assert_eq!(t.missing_count(rtib), t.num_samples());
    let far: Vec<_> = w
        .iter()
        .filter(|w| w.message.contains("from the lab origin"))
        .collect();
    assert_eq!(far.len(), 1, "{w:?}");
    assert!(
        far[0]
            .place
            .starts_with(&format!("marker RTIB, frames 0–{}", t.num_samples() - 1)),
        "{}",
        far[0]
    );
    assert!(
        far[0].message.contains("1.732e30 mm as written"),
        "{}",
        far[0]
    );
    // The other markers are untouched: the fit equals the fit of the trial without RTIB.
    let fig = Figure::builtin("anatomical").unwrap();
    let set = MarkerSet::plug_in_gait();
    let ours = solve(&fig, &t, &set, 0..6).unwrap();
    let mut without = set.clone();
    without.entries.retain(|(l, _, _)| l != "RTIB");
    let reference = solve(&fig, &t, &without, 0..6).unwrap();
    let (a, b) = (ours.rms_stats().0, reference.rms_stats().0);
    assert!(a < 0.05, "mean RMS {a} m");
    assert!((a - b).abs() < 1e-9, "{a} vs {b}");
}

#[test]
fn issue_0010_garbage_read_as_data_is_an_error() {
    // Header scale +1 (floats read as integers), data start 1000: both span tens of metres a
    // frame, in any unit.
    for name in [
        "hang_pycgm_movement_scale_plus1.c3d",
        "hang_pig_motion3_datastart1000.c3d",
    ] {
        let Some(path) = robustness(name) else { return };
        let e = read_c3d(&path, &C3dReadOptions::default()).unwrap_err();
        assert!(
            matches!(&e, C3dError::Implausible { problem: PlausibilityError::Span { span, .. }, .. }
                if *span > 3.0 * MAX_MEDIAN_SPAN_M),
            "{name}: {e:?}"
        );
        if let C3dError::Implausible {
            problem: PlausibilityError::Span { span, .. },
            ..
        } = &e
        {
            println!("{name}: median frame span {span:.1} m");
        }
        let msg = e.to_string();
        assert!(msg.starts_with(&path.display().to_string()), "{msg}");
        assert!(msg.contains("not marker coordinates"), "{msg}");
    }
    // The cut file holds one real frame, whose labels the cut garbled: the read is fine, the
    // solve is refused with the reason.
    let Some(path) = robustness("hang_gait_pig_cut.c3d") else {
        return;
    };
    let (t, _) = read_c3d(&path, &C3dReadOptions::default()).unwrap();
    let fig = Figure::builtin("anatomical").unwrap();
    let e = solve(&fig, &t, &MarkerSet::plug_in_gait(), 0..1).unwrap_err();
    assert!(
        matches!(
            &e,
            IkError::NoFrameSolved {
                frames: 1,
                reason: NoSolution::NotDetermined
            }
        ),
        "{e:?}"
    );
}

#[test]
fn issue_0010_a_trial_in_mm_read_as_metres_is_an_error_that_names_mm() {
    let Some(path) = crate::require_data!("opensim_gait2354/subject01_walk1.trc") else {
        return;
    };
    let opts = TrcReadOptions {
        units: Some(LengthUnit::M),
        up_axis: None,
        ..TrcReadOptions::default()
    };
    let e = read_trc(&path, &opts).unwrap_err();
    assert!(
        matches!(&e, TrcError::Implausible { problem: PlausibilityError::MostlyFar { far, present, .. }, .. }
            if far == present),
        "{e:?}"
    );
    let msg = e.to_string();
    assert!(
        msg.contains("subject01_walk1.trc") && msg.contains("--units mm"),
        "{msg}"
    );
    // The command line ends at once with that error.
    let out_dir = Tmp::new("units-m");
    let o = anatomik()
        .arg("solve")
        .arg(&path)
        .args(["--markerset", "gait2354", "--units", "m", "--to", "0.6"])
        .arg("--out")
        .arg(&*out_dir)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("--units mm"), "{stderr}");
    assert!(std::fs::read_dir(&*out_dir).unwrap().next().is_none());
}

#[test]
fn issue_0010_a_sample_at_exactly_zero_is_missing_in_trc_as_in_c3d() {
    let (t, text) = bundled();
    let fig = Figure::builtin("anatomical").unwrap();
    let set = MarkerSet::identity(&fig);
    let rasi = t.index_of("RASI").unwrap();
    let zeroed = edit_row(&text, 0, |c| {
        for k in 0..3 {
            c[2 + 3 * rasi + k] = "0.000000".into();
        }
    });
    let (z, w) = read_trc_from(zeroed.as_bytes(), "z.trc", &TrcReadOptions::default()).unwrap();
    assert!(z.get(0, rasi).is_none());
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(
        w[0].message
            .contains("1 marker samples at exactly (0, 0, 0)")
            && w[0].message.contains("RASI (1)"),
        "{}",
        w[0]
    );
    // The same frame in C3D: the writer keeps (0, 0, 0) as written, the reader calls it missing.
    let mut with_zero = t.clone();
    with_zero.positions[rasi] = anatomik::math::Vec3::zeros();
    let bytes =
        anatomik::io::c3d::write_c3d_bytes(&with_zero, &C3dWriteOptions::default(), "z.c3d")
            .unwrap();
    let (c, _) = read_c3d_bytes(&bytes, "z.c3d", &C3dReadOptions::default()).unwrap();
    assert!(c.get(0, rasi).is_none());
    assert_eq!(c.missing_count(rasi), z.missing_count(rasi));
    // And the fit of that frame is the fit without RASI, not one pulled to the origin.
    let mut without = t.clone();
    without.positions[rasi] = anatomik::math::Vec3::repeat(f64::NAN);
    let a = solve(&fig, &z, &set, 0..1).unwrap().frames[0].rms;
    let b = solve(&fig, &without, &set, 0..1).unwrap().frames[0].rms;
    assert!((a - b).abs() < 1e-12 && a < 0.01, "{a} vs {b}");
    // What fitting the origin as data gave (the old TRC rule; `solve_trial` itself takes
    // the trajectories as they are).
    let old = solve(&fig, &with_zero, &set, 0..1).unwrap().frames[0].rms;
    println!(
        "frame 0 RMS: {:.1} mm with (0, 0, 0) missing, {:.0} mm with it as data",
        a * 1e3,
        old * 1e3
    );
    assert!(old > 10.0 * a, "{old} vs {a}");
}

#[test]
fn issue_0010_real_files_are_plausible_with_the_stated_margins() {
    // docs/formats.md § Plausibility quotes the corpus' largest distance from the origin and
    // largest median frame span; the limits keep a margin of 5× and 2.5× over them.
    let Some(root) = crate::common::data_root() else {
        eprintln!("skipping: shared datasets not found (set ANATOMIK_DATA)");
        return;
    };
    let mut files = Vec::new();
    let mut stack = vec![root.clone()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                if !p.ends_with("robustness") {
                    stack.push(p);
                }
            } else if anatomik::batch::is_trial_file(&p)
                // BVH motions (issue #13) are skeletons, not marker files.
                && !p.extension().is_some_and(|e| e.eq_ignore_ascii_case("bvh"))
            {
                files.push(p);
            }
        }
    }
    files.sort();
    assert!(files.len() >= 40, "{} files", files.len());
    let (mut far, mut span) = (0.0f64, 0.0f64);
    for p in &files {
        let (t, w) = if p.extension().is_some_and(|e| e.eq_ignore_ascii_case("trc")) {
            read_trc(p, &TrcReadOptions::default()).unwrap()
        } else {
            read_c3d(p, &C3dReadOptions::default()).unwrap()
        };
        for w in &w {
            let m = &w.message;
            assert!(
                !(m.contains("(0, 0, 0)") || m.contains("lab origin") || m.contains("span")),
                "{}: {w}",
                p.display()
            );
        }
        let n = t.num_points();
        let mut spans = Vec::new();
        for s in 0..t.num_samples() {
            let pts: Vec<_> = (0..n)
                .filter(|&k| t.kinds[k] == PointKind::Marker)
                .filter_map(|k| t.get(s, k))
                .collect();
            far = pts.iter().map(|x| x.norm()).fold(far, f64::max);
            if pts.len() >= 3 {
                let lo = pts.iter().fold(pts[0], |a, b| a.inf(b));
                let hi = pts.iter().fold(pts[0], |a, b| a.sup(b));
                spans.push((hi - lo).norm());
            }
        }
        if !spans.is_empty() {
            spans.sort_by(f64::total_cmp);
            span = span.max(spans[spans.len() / 2]);
        }
    }
    println!(
        "{} files: farthest marker sample {far:.2} m from the origin, largest median frame span {span:.2} m",
        files.len()
    );
    assert!(far <= 16.05 && 5.0 * far < MAX_LAB_DISTANCE_M, "{far}");
    assert!(span <= 3.84 && 2.5 * span < MAX_MEDIAN_SPAN_M, "{span}");
}

// ---- defect 6: zero solved frames, weights ---------------------------------------------

#[test]
fn issue_0010_no_solved_frame_is_an_error_with_its_reason() {
    let (t, _) = bundled();
    let fig = Figure::builtin("anatomical").unwrap();
    let set = MarkerSet::identity(&fig);
    // Every marker missing.
    let mut gone = t.clone();
    gone.positions.fill(anatomik::math::Vec3::repeat(f64::NAN));
    let e = solve(&fig, &gone, &set, 0..5).unwrap_err();
    assert!(
        matches!(&e, IkError::NoFrameSolved { frames: 5, reason: NoSolution::AllMarkersMissing { mapped } }
            if *mapped == t.num_points()),
        "{e:?}"
    );
    assert!(e.to_string().contains("missing in every frame"), "{e}");
    // Two markers left: too few in every frame.
    let mut two = t.clone();
    let n = two.num_points();
    for (i, p) in two.positions.iter_mut().enumerate() {
        if i % n >= 2 {
            *p = anatomik::math::Vec3::repeat(f64::NAN);
        }
    }
    let e = solve(&fig, &two, &set, 0..5).unwrap_err();
    assert!(
        matches!(
            &e,
            IkError::NoFrameSolved {
                reason: NoSolution::TooFewMarkers {
                    most_present: 2,
                    needed: 3
                },
                ..
            }
        ),
        "{e:?}"
    );
    // Some frames solved: a result, with the unsolved ones reported.
    let mut part = t.clone();
    for p in &mut part.positions[..2 * n] {
        *p = anatomik::math::Vec3::repeat(f64::NAN);
    }
    let sol = solve(&fig, &part, &set, 0..5).unwrap();
    assert_eq!(sol.solved(), 3);
}

#[test]
fn issue_0010_solve_and_batch_fail_a_trial_with_no_solved_frame() {
    let (t, text) = bundled();
    let dir = Tmp::new("zero-solved");
    let study = dir.join("study");
    std::fs::create_dir_all(&study).unwrap();
    // Every cell of the first 20 rows empty, the rest cut.
    let mut empty = text.lines().take(6).collect::<Vec<_>>().join("\n") + "\n";
    for f in 0..20 {
        empty.push_str(&format!("{}\t{}", f + 1, t.time[f]));
        empty.push_str(&"\t".repeat(3 * t.num_points()));
        empty.push('\n');
    }
    let trial = study.join("gone.trc");
    std::fs::write(&trial, &empty).unwrap();
    std::fs::copy(BUNDLED, study.join("walk.trc")).unwrap();

    let out = dir.join("solve");
    let o = anatomik()
        .arg("solve")
        .arg(&trial)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("gone.trc") && stderr.contains("no frame solved of the 20 attempted"),
        "{stderr}"
    );
    assert!(stderr.contains("missing in every frame"), "{stderr}");
    assert!(!out.join("gone.mot").exists(), "no empty .mot");

    let out = dir.join("batch");
    let o = anatomik()
        .arg("batch")
        .arg(&study)
        .arg("--out")
        .arg(&out)
        .args(["--jobs", "1"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    let row = |p: &str| {
        v["trials"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["path"] == p)
            .unwrap()
            .clone()
    };
    let gone = row("gone.trc");
    assert_eq!(gone["status"], "failed", "{gone}");
    assert!(
        gone["error"]
            .as_str()
            .unwrap()
            .contains("no frame solved of the 20 attempted"),
        "{gone}"
    );
    assert_eq!(row("walk.trc")["status"], "ok");
    assert!(stderr.contains("FAIL gone.trc"), "{stderr}");
    assert!(!stderr.contains(", 0 % solved"), "{stderr}");
}

#[test]
fn issue_0010_markerset_weight_1e10_is_refused_naming_the_markers() {
    let Some(path) = robustness("markerset_weight_1e10_zero_solved.toml") else {
        return;
    };
    let Some(walk) = crate::require_data!("opensim_gait2354/subject01_walk1.trc") else {
        return;
    };
    let set = MarkerSet::read(&path).unwrap();
    let (t, _) = read_trc(&walk, &TrcReadOptions::default()).unwrap();
    let fig = Figure::builtin("anatomical").unwrap();
    let e = solve(&fig, &t, &set, 0..t.num_samples()).unwrap_err();
    let limit = max_weight_ratio(&IkOptions::default());
    assert!(
        matches!(&e, IkError::WeightRatio { heaviest, ratio, limit: l, .. }
            if heaviest.0 == "L.Thigh.Upper" && (heaviest.1 / 1e10 - 1.0).abs() < 1e-15
                && *ratio > limit && (*l / limit - 1.0).abs() < 1e-15),
        "{e:?}"
    );
    assert!(e.to_string().contains("L.Thigh.Upper weighs 1e10"), "{e}");
}

#[test]
fn issue_0010_the_weight_ratio_limits_follow_from_the_solver_tolerances() {
    // The limit is the smaller of 1e2/ftol and 1e-2/rank_tolerance (docs/ik.md § Weights).
    let d = IkOptions::default();
    assert!((max_weight_ratio(&d) / 1e8 - 1.0).abs() < 1e-12);
    let mut o = d.clone();
    o.rank_tolerance = 1e-12;
    assert!(
        (max_weight_ratio(&o) / 1e8 - 1.0).abs() < 1e-12,
        "ftol bounds it"
    );
    o.solver.ftol = 1e-9;
    assert!((max_weight_ratio(&o) / 1e10 - 1.0).abs() < 1e-12);
    assert!(WEIGHT_RATIO_WARN * WEIGHT_RATIO_WARN <= max_weight_ratio(&d));

    // Just below the limit the trial solves, with a warning; the warning is in the summary.
    let (t, _) = bundled();
    let fig = Figure::builtin("anatomical").unwrap();
    let mut set = MarkerSet::identity(&fig);
    set.entries[0].2 = 1e5;
    let sol = solve(&fig, &t, &set, 0..3).unwrap();
    assert_eq!(sol.solved(), 3);
    assert_eq!(sol.warnings.len(), 1, "{:?}", sol.warnings);
    assert!(
        sol.warnings[0].contains("ratio of 1.0e5"),
        "{}",
        sol.warnings[0]
    );
    let map = set.resolve(&fig, &t.labels, "set").unwrap();
    let summary = anatomik::report::summarize("m", "t", &sol, &map, vec![]);
    assert_eq!(summary.warnings, sol.warnings);
    // Above it, refused before any frame is solved.
    set.entries[0].2 = 2.0 * max_weight_ratio(&IkOptions::default());
    let e = solve(&fig, &t, &set, 0..3).unwrap_err();
    assert!(matches!(e, IkError::WeightRatio { .. }), "{e:?}");
    // A weight in a hand-built map is checked too.
    let mut map = MarkerSet::identity(&fig)
        .resolve(&fig, &t.labels, "set")
        .unwrap();
    map.pairs[3].weight = f64::NAN;
    let e = solve_trial(
        &fig,
        &t,
        &map,
        &t.up_axis.world_from_lab(),
        0..1,
        &IkOptions::default(),
        &mut |_| {},
    )
    .unwrap_err();
    assert!(matches!(e, IkError::BadWeight { .. }), "{e:?}");
}

#[test]
fn issue_0010_setup_weights_1e20_are_refused_and_1e6_fail_with_the_weight_reason() {
    let Some(setup) = robustness("hang_setup_4weights_1e20.xml") else {
        return;
    };
    let Some(model) = crate::require_data!("opensim_gait2354/subject01_simbody.osim") else {
        return;
    };
    let Some(walk) = crate::require_data!("opensim_gait2354/subject01_walk1.trc") else {
        return;
    };
    let (file, _) = read_osim(&model).unwrap();
    let (fig, _) = file.build(&model.display().to_string()).unwrap();
    let (t, _) = read_trc(&walk, &TrcReadOptions::default()).unwrap();
    let frame = t.time.iter().position(|&x| (x - 0.4).abs() < 1e-9).unwrap();
    let text = std::fs::read_to_string(&setup).unwrap();
    let run = |text: &str| {
        let s = parse_ik_setup(text, "setup.xml", setup.parent().unwrap()).unwrap();
        let plan = plan_from_setup(&fig, &s, "setup.xml").unwrap();
        let map = plan.markers.resolve(&fig, &t.labels, "setup.xml").unwrap();
        let options = IkOptions {
            coordinate_tasks: plan.coordinate_tasks,
            ..IkOptions::default()
        };
        solve_trial(
            &fig,
            &t,
            &map,
            &t.up_axis.world_from_lab(),
            frame..frame + 1,
            &options,
            &mut |_| {},
        )
    };
    assert!(read_ik_setup(&setup).is_ok());
    let e = run(&text).unwrap_err();
    assert!(
        matches!(&e, IkError::WeightRatio { heaviest, lightest, .. }
            if (heaviest.1 / 1e20 - 1.0).abs() < 1e-15 && lightest.0 == "Top.Head"),
        "{e:?}"
    );
    // 1e6 is within what the tolerances bear for one heavy marker, but four of them leave
    // the light markers out of the rank check in every frame: the reason says so.
    let e = run(&text.replace("<weight>1e20</weight>", "<weight>1e6</weight>")).unwrap_err();
    assert!(
        matches!(&e, IkError::NoFrameSolved { reason: NoSolution::WeightsUndetermined { ratio, .. }, .. }
            if (ratio / 1e7 - 1.0).abs() < 1e-12),
        "{e:?}"
    );
    assert!(
        e.to_string().contains("because of the marker weights"),
        "{e}"
    );
}

#[test]
fn issue_0010_weights_are_finite_and_positive_everywhere() {
    // Marker sets: 0, negative, NaN, inf are errors naming file, marker and value.
    for (w, shown) in [("0.0", "0"), ("-1.0", "-1"), ("nan", "NaN"), ("inf", "inf")] {
        let text = format!("[[marker]]\nlabel = \"LASI\"\nweight = {w}\n");
        let e = MarkerSet::parse(&text, "set.toml").unwrap_err().to_string();
        assert!(
            e.contains("set.toml")
                && e.contains("\"LASI\"")
                && e.contains(&format!("weight {shown} ")),
            "{w}: {e}"
        );
    }
    // anatomik.toml [weights]: the same.
    let dir = Tmp::new("weights");
    let p = dir.join("anatomik.toml");
    for (w, shown) in [
        ("0.0", "0"),
        ("-0.5", "-0.5"),
        ("nan", "NaN"),
        ("-inf", "-inf"),
    ] {
        std::fs::write(&p, format!("[weights]\n\"R.ASIS\" = {w}\n")).unwrap();
        let e = read_folder_settings(&p).unwrap_err().to_string();
        assert!(
            e.contains("anatomik.toml")
                && e.contains("\"R.ASIS\"")
                && e.contains(&format!("weight {shown} ")),
            "{w}: {e}"
        );
    }
    std::fs::write(&p, "[weights]\n\"R.ASIS\" = 0.2\n").unwrap();
    assert!(read_folder_settings(&p).is_ok());
    // OpenSim setups: 0 means "task off" (kept, as OpenSim), negative and non-finite are errors.
    let setup = |w: &str| {
        format!(
            "<InverseKinematicsTool><IKTaskSet><objects>\n\
             <IKMarkerTask name=\"A\"><apply>true</apply><weight>{w}</weight></IKMarkerTask>\n\
             <IKMarkerTask name=\"B\"><apply>true</apply><weight>1</weight></IKMarkerTask>\n\
             </objects></IKTaskSet></InverseKinematicsTool>"
        )
    };
    let fig = Figure::builtin("anatomical").unwrap();
    let s = parse_ik_setup(
        &setup("0")
            .replace("\"A\"", "\"RASI\"")
            .replace("\"B\"", "\"LASI\""),
        "s.xml",
        Path::new("."),
    )
    .unwrap();
    let plan = plan_from_setup(&fig, &s, "s.xml").unwrap();
    let names: Vec<&str> = plan.markers.entries.iter().map(|e| e.0.as_str()).collect();
    assert_eq!(names, ["LASI"], "a weight of 0 turns the task off");
    for w in ["-1", "nan", "inf"] {
        let e = parse_ik_setup(&setup(w), "s.xml", Path::new("."))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("s.xml:2") && e.contains("\"A\"") && e.contains("weight"),
            "{w}: {e}"
        );
    }
}

#[test]
fn issue_0010_batch_with_weights_1e20_in_anatomik_toml_ends_and_fails_the_trial() {
    let Some(walk) = crate::require_data!("opensim_gait2354/subject01_walk1.trc") else {
        return;
    };
    let dir = Tmp::new("batch-1e20");
    let study = dir.join("study");
    std::fs::create_dir_all(&study).unwrap();
    std::fs::copy(&walk, study.join("walk1.trc")).unwrap();
    std::fs::write(
        study.join("anatomik.toml"),
        "markerset = \"gait2354\"\n[weights]\n\"Sternum\" = 1e20\n\"R.ASIS\" = 1e20\n\"V.Sacral\" = 1e20\n\"R.Toe.Med\" = 1e20\n",
    )
    .unwrap();
    let out = dir.join("out");
    let start = std::time::Instant::now();
    let o = anatomik()
        .arg("batch")
        .arg(&study)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(start.elapsed().as_secs() < 60, "{:?}", start.elapsed());
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    let row = &v["trials"][0];
    assert_eq!(row["status"], "failed", "{row}");
    assert!(
        row["error"]
            .as_str()
            .unwrap()
            .contains("marker weights span a ratio of 1.0e20"),
        "{row}"
    );
}
