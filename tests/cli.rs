//! The `anatomik` binary end to end.

use std::process::Command;

pub fn anatomik() -> Command {
    Command::new(env!("CARGO_BIN_EXE_anatomik"))
}

fn json(args: &[&str]) -> serde_json::Value {
    let out = anatomik().args(args).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn pose_json_has_every_section_and_shows_the_combined_knee_rotation() {
    let v = json(&[
        "pose",
        "--model",
        "anatomical",
        "--set",
        "knee_flexion_r=90deg",
        "--json",
    ]);
    let knee = v["coordinates"]["knee_flexion_r"].as_f64().unwrap();
    assert!((knee - 90f64.to_radians()).abs() < 1e-12);
    let rot = v["secondary"]["knee_rotation_r"]
        .as_f64()
        .unwrap()
        .to_degrees();
    assert!((rot - 15.0).abs() <= 1.5, "{rot}");
    let pelvis = &v["links"]["pelvis"];
    assert_eq!(pelvis["position"].as_array().unwrap().len(), 3);
    assert_eq!(pelvis["rotation"].as_array().unwrap().len(), 9);
    assert_eq!(v["markers"]["RASI"].as_array().unwrap().len(), 3);
    assert!(v.get("jacobian").is_none());

    let h = json(&[
        "pose",
        "--model",
        "hinge",
        "--set",
        "knee_flexion_r=90deg",
        "--json",
    ]);
    assert!(h["secondary"]["knee_rotation_r"].as_f64().unwrap().abs() < 1e-12);
}

#[test]
fn pose_jacobian_matches_finite_differences_of_pose_markers() {
    let base = [
        "pose",
        "--model",
        "anatomical",
        "--set",
        "knee_flexion_l=0.7",
        "--json",
    ];
    let mut with_j = base.to_vec();
    with_j.push("--jacobian");
    let v = json(&with_j);
    let j = &v["jacobian"];
    let rows: Vec<&str> = j["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r.as_str().unwrap())
        .collect();
    let cols: Vec<&str> = j["cols"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r.as_str().unwrap())
        .collect();
    let data: Vec<f64> = j["data"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r.as_f64().unwrap())
        .collect();
    assert_eq!(rows.len() * cols.len(), data.len());
    assert_eq!(rows[0], "RASI.x");
    let c = cols.iter().position(|c| *c == "knee_flexion_l").unwrap();
    let r = rows.iter().position(|r| *r == "LANK.y").unwrap();
    let h = 1e-6;
    let at = |k: f64| {
        json(&[
            "pose",
            "--model",
            "anatomical",
            "--set",
            &format!("knee_flexion_l={k}"),
            "--json",
        ])["markers"]["LANK"][1]
            .as_f64()
            .unwrap()
    };
    let fd = (at(0.7 + h) - at(0.7 - h)) / (2.0 * h);
    assert!(
        (data[r * cols.len() + c] - fd).abs() < 1e-6,
        "{} vs {fd}",
        data[r * cols.len() + c]
    );
}

#[test]
fn pose_rejects_bad_sets_with_clear_messages() {
    for (arg, needle) in [
        ("nosuch=1", "no coordinate \"nosuch\""),
        ("knee_flexion_r", "expected NAME=VALUE"),
        ("knee_flexion_r=abc", "not a number"),
        ("pelvis_tx=1deg", "is a length"),
    ] {
        let out = anatomik().args(["pose", "--set", arg]).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{arg}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{arg}: {err}");
    }
}

#[test]
fn model_check_prints_the_tree_and_rejects_bad_files() {
    let out = anatomik()
        .args(["model", "check", "anatomical"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("helical axis table, 24 steps"), "{text}");
    assert!(text.contains("tibia_r (joint knee_r)"), "{text}");

    let dir = crate::common::TempDir::new("cli");
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[figure]\nname = \"x\"\n[[link]]\nname = \"a\"\nparent = \"b\"\n[link.joint]\nname = \"j\"\n").unwrap();
    let out = anatomik()
        .args(["model", "check", bad.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.toml") && err.contains("parent \"b\""),
        "{err}"
    );
    let out = anatomik()
        .args(["model", "check", "nosuchmodel"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn model_convert_writes_a_toml_that_loads_to_the_same_figure() {
    let Some(osim) = crate::common::data("opensim_gait2354/subject01_simbody.osim") else {
        return;
    };
    let dir = crate::common::TempDir::new("convert");
    let out = dir.join("subject01.toml");
    let run = anatomik()
        .args([
            "model",
            "convert",
            osim.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(String::from_utf8_lossy(&run.stdout).contains("12 links, 23 coordinates, 39 markers"));
    assert!(String::from_utf8_lossy(&run.stderr).contains("ForceSet"));
    // The TOML loads (model check) and poses like the .osim itself.
    let check = anatomik()
        .args(["model", "check", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        check.status.success(),
        "{}",
        String::from_utf8_lossy(&check.stderr)
    );
    let a = json(&[
        "pose",
        "--model",
        out.to_str().unwrap(),
        "--set",
        "knee_angle_r=-60deg",
        "--json",
    ]);
    let b = json(&[
        "pose",
        "--model",
        osim.to_str().unwrap(),
        "--set",
        "knee_angle_r=-60deg",
        "--json",
    ]);
    assert_eq!(a["markers"], b["markers"]);
}

#[test]
fn model_check_imports_biomod_with_the_repair_reported() {
    let Some(p) = crate::common::data("biorbd/walker_nomesh.bioMod") else {
        return;
    };
    let out = anatomik()
        .args(["model", "check", p.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("valid") && text.contains("8 RT matrices with det −1"),
        "{text}"
    );
    assert!(text.contains("34 primary coordinates"), "{text}");
    // Issue #10: the model's lab frame, and the reflected knees' ranges mirrored and advisory.
    assert!(text.contains("lab frame: as-recorded"), "{text}");
    assert!(
        text.contains(
            "tibia_r_rotation_transform_RotX [-2.6179938779914944, 0] → [0, 2.6179938779914944] rad"
        ),
        "{text}"
    );
    assert!(
        text.contains("coordinate tibia_r_rotation_transform_RotX [0.0°, 150.0°] (not enforced)"),
        "{text}"
    );
}

/// A fresh temporary folder, removed when the returned guard drops (also on panic).
fn tmp(name: &str) -> crate::common::TempDir {
    crate::common::TempDir::new(&format!("cli-{name}"))
}

const BUNDLED: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/datasets/synthetic/walk_anatomical.trc"
);

#[test]
fn solve_writes_mot_curves_residuals_and_summary() {
    let out = tmp("solve");
    let o = anatomik()
        .args(["solve", BUNDLED, "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(stdout["frames"], 300);
    let s: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("walk_anatomical_summary.json")).unwrap(),
    )
    .unwrap();
    for key in [
        "model",
        "frames",
        "solved",
        "mean_rms_mm",
        "max_rms_mm",
        "seconds",
        "frames_per_second",
    ] {
        assert!(s.get(key).is_some(), "summary lacks {key}");
    }
    assert_eq!(s["solved"], 300);
    let rms = s["mean_rms_mm"].as_f64().unwrap();
    assert!(rms > 1.0 && rms < 2.0, "{rms}");
    // The .mot reads back (OpenSim Storage, degrees) with one column per primary coordinate.
    let (mot, _) = anatomik::io::mot::read_mot(&out.join("walk_anatomical.mot")).unwrap();
    assert!(mot.in_degrees);
    assert_eq!(mot.num_rows(), 300);
    assert_eq!(mot.names.len(), 20);
    // Knee flexion follows the truth (the ground-truth .mot next to the trial) within 1°.
    let (truth, _) =
        anatomik::io::mot::read_mot(std::path::Path::new(&BUNDLED.replace(".trc", "_truth.mot")))
            .unwrap();
    let a = mot.column("knee_flexion_r").unwrap();
    let b = truth.column("knee_flexion_r").unwrap();
    let rms_deg =
        (a.iter().zip(&b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / a.len() as f64).sqrt();
    assert!(rms_deg < 0.5, "{rms_deg}");
    let curves = std::fs::read_to_string(out.join("walk_anatomical.csv")).unwrap();
    let header = curves.lines().next().unwrap();
    assert!(header.starts_with("time (s),pelvis_tx (m)"), "{header}");
    assert!(
        header.contains("knee_rotation_r (deg)"),
        "secondary motions are in the curves: {header}"
    );
    let res = std::fs::read_to_string(out.join("walk_anatomical_residuals.csv")).unwrap();
    assert_eq!(res.lines().count(), 301);
    assert!(res.lines().next().unwrap().contains("RKNE (mm)"));
}

#[test]
fn solve_reports_bad_input_with_the_file_and_reason() {
    let out = tmp("bad");
    let bad = out.join("garbage.trc");
    std::fs::write(
        &bad,
        "PathFileType\t4\t(X/Y/Z)\tx.trc\nDataRate\nnot a header\n",
    )
    .unwrap();
    let o = anatomik()
        .args([
            "solve",
            bad.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("garbage.trc"), "{err}");
    let empty = out.join("empty.c3d");
    std::fs::write(&empty, b"").unwrap();
    let o = anatomik()
        .args(["solve", empty.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("empty.c3d"));
    let o = anatomik().args(["solve", "trial.xyz"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("expected .c3d, .trc or .bvh"));
}

#[test]
fn inspect_json_lists_points_and_a_frame() {
    let v = json(&["inspect", BUNDLED, "--json", "--frame", "3"]);
    assert_eq!(v["format"], "trc");
    assert_eq!(v["frames"], 300);
    assert_eq!(v["rate_hz"], 100.0);
    assert_eq!(v["units"], "mm");
    let points = v["points"].as_array().unwrap();
    assert_eq!(points.len(), 34);
    assert_eq!(points[0]["label"], "RASI");
    assert_eq!(points[0]["kind"], "marker");
    assert!(points.iter().any(|p| p["missing"].as_u64().unwrap() > 0));
    assert_eq!(v["frame"]["index"], 3);
    assert_eq!(v["frame"]["xyz_m"].as_array().unwrap().len(), 34);
}

#[test]
fn inspect_c3d_marks_model_outputs_and_unstated_units() {
    let Some(pig) = crate::common::data("c3d/c3dorg_s03_gait-pig.c3d") else {
        return;
    };
    let v = json(&["inspect", pig.to_str().unwrap(), "--json"]);
    assert_eq!(v["format"], "c3d");
    assert!(
        v["points"]
            .as_array()
            .unwrap()
            .iter()
            .any(|p| p["kind"] == "model_output")
    );
    let Some(simi) = crate::common::data("c3d/c3dorg_s16_SIMI_golf.c3d") else {
        return;
    };
    let v = json(&["inspect", simi.to_str().unwrap(), "--json"]);
    assert!(v["units"].is_null(), "SIMI states no POINT:UNITS");
    assert_eq!(v["units_applied"], "m");
}

#[test]
fn synth_is_reproducible_and_round_trips_through_solve() {
    let out = tmp("synth");
    let args = [
        "synth",
        "--model",
        "anatomical",
        "--out",
        out.to_str().unwrap(),
        "--seconds",
        "0.5",
        "--name",
        "t",
    ];
    let o = anatomik().args(args).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in ["t.trc", "t.c3d", "t_truth.mot", "t_truth.csv"] {
        assert!(out.join(f).exists(), "{f}");
    }
    let first = std::fs::read(out.join("t.trc")).unwrap();
    assert!(anatomik().args(args).output().unwrap().status.success());
    assert_eq!(
        first,
        std::fs::read(out.join("t.trc")).unwrap(),
        "fixed seed, same file"
    );
    // The C3D and the TRC hold the same markers.
    let a = json(&[
        "inspect",
        out.join("t.trc").to_str().unwrap(),
        "--json",
        "--frame",
        "10",
    ]);
    let b = json(&[
        "inspect",
        out.join("t.c3d").to_str().unwrap(),
        "--json",
        "--frame",
        "10",
    ]);
    for (p, q) in a["frame"]["xyz_m"]
        .as_array()
        .unwrap()
        .iter()
        .zip(b["frame"]["xyz_m"].as_array().unwrap())
    {
        if p.is_null() {
            assert!(q.is_null());
            continue;
        }
        for k in 0..3 {
            assert!((p[k].as_f64().unwrap() - q[k].as_f64().unwrap()).abs() < 1e-5);
        }
    }
}

#[test]
fn solve_with_an_opensim_setup_matches_the_reference_frames() {
    let Some(dir) = crate::common::data("opensim_gait2354") else {
        return;
    };
    let out = tmp("setup");
    let o = anatomik()
        .args(["solve", dir.join("subject01_walk1.trc").to_str().unwrap()])
        .args([
            "--model",
            dir.join("subject01_simbody.osim").to_str().unwrap(),
        ])
        .args([
            "--setup",
            dir.join("subject01_Setup_IK.xml").to_str().unwrap(),
        ])
        .args(["--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["frames"], 73, "the setup's 0.4–1.6 s");
    let rms = v["mean_rms_mm"].as_f64().unwrap();
    assert!((rms - 21.94).abs() < 0.05, "{rms}");
}

#[test]
fn calibrate_writes_a_model_and_report_and_solve_static_uses_it() {
    let dir = crate::common::TempDir::new("cli-calib");
    let trial = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/datasets/synthetic/walk_anatomical.trc"
    );
    // A static trial: the walk's first frame, held for 0.2 s.
    let text = std::fs::read_to_string(trial).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let mut st = format!("{}\n{}\n", lines[0], lines[1]);
    st += &lines[2]
        .replacen("\t300\t", "\t20\t", 1)
        .replacen("\t1\t300", "\t1\t20", 1);
    st += &format!("\n{}\n{}\n\n", lines[3], lines[4]);
    let row = lines[6]
        .split_once('\t')
        .unwrap()
        .1
        .split_once('\t')
        .unwrap()
        .1;
    for i in 0..20 {
        st += &format!("{}\t{}\t{row}\n", i + 1, i as f64 / 100.0);
    }
    let static_trial = dir.join("static.trc");
    std::fs::write(&static_trial, st).unwrap();
    let static_trial = static_trial.to_str().unwrap();
    let out = dir.join("subject.toml");
    let v = json(&[
        "calibrate",
        static_trial,
        "--model",
        "hinge",
        "--mass",
        "70",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(v["static_rms_mm"].as_f64().unwrap() < 20.0, "{v}");
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(text.starts_with("# Calibrated by `anatomik calibrate`"));
    assert!(text.contains("mass = 70.0"));
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("subject.json")).unwrap()).unwrap();
    assert!(report["calibration"]["markers"].as_array().unwrap().len() > 10);
    // `solve --static`: calibrates, writes the subject model next to the outputs, then solves.
    let v = json(&[
        "solve",
        trial,
        "--static",
        static_trial,
        "--to",
        "0.2",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(v["mean_rms_mm"].as_f64().unwrap() < 5.0, "{v}");
    assert!(dir.join("walk_anatomical_subject.toml").exists());
    assert!(dir.join("walk_anatomical_calibration.json").exists());
    assert!(dir.join("walk_anatomical_summary.json").exists());
}

/// `anatomik solve walker_gait_synth100.c3d --model walker_fixed_nomesh.bioMod` with `extra`
/// arguments into a fresh temp folder (removed when the guard drops); asserts success.
fn solve_walker(
    name: &str,
    extra: &[&str],
) -> Option<(std::process::Output, crate::common::TempDir)> {
    let model = crate::common::data("biorbd/walker_fixed_nomesh.bioMod")?;
    let trial = crate::common::data("biorbd/walker_gait_synth100.c3d")?;
    let out = tmp(name);
    let o = anatomik()
        .arg("solve")
        .arg(&trial)
        .arg("--model")
        .arg(&model)
        .args(extra)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    Some((o, out))
}

/// Issue #10 (defects 2 and 3), the bar through the CLI with its defaults (no `--up`, no other
/// flag): walker_fixed_nomesh on its synthetic gait, every frame solved at the least-squares
/// optimum (≤ 3.14 mm), the lab used as recorded and no coordinate on a bound.
#[test]
fn issue_0010_solve_walker_biomod_with_default_options_meets_the_bar() {
    let Some((o, out)) = solve_walker("issue10-walker", &[]) else {
        return;
    };
    let stderr = String::from_utf8_lossy(&o.stderr);
    let s: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("walker_gait_synth100_summary.json")).unwrap(),
    )
    .unwrap();
    let mean = s["mean_rms_mm"].as_f64().unwrap();
    println!(
        "solve walker_fixed_nomesh + synth100 (defaults): mean RMS {mean:.3} mm, {} frames/s (debug)",
        s["frames_per_second"]
    );
    assert_eq!(
        (s["frames"].as_u64(), s["solved"].as_u64()),
        (Some(241), Some(241))
    );
    assert!(mean <= crate::ik_biorbd::ISSUE_0010_BAR_MM, "{mean}");
    let lab = &s["lab_frame"];
    assert_eq!(lab["model_lab_frame"], "as-recorded", "{lab}");
    assert_eq!(lab["trial_up_axis"], "z", "{lab}");
    assert_eq!(lab["decided_by"], "model", "{lab}");
    assert_eq!(lab["rotation"], "none", "{lab}");
    assert!(
        stderr.contains("note: lab frame: the model is written in its trials' lab frame"),
        "{stderr}"
    );
    assert_eq!(s["coordinates_on_bounds"], serde_json::json!([]));
    assert!(!stderr.contains("sits on its"), "{stderr}");
    // The knees flex (positive, as in the truth): off the file's range end 0°.
    let (mot, _) = anatomik::io::mot::read_mot(&out.join("walker_gait_synth100.mot")).unwrap();
    for knee in [
        "tibia_r_rotation_transform_RotX",
        "tibia_l_rotation_transform_RotX",
    ] {
        let min = mot
            .column(knee)
            .unwrap()
            .into_iter()
            .fold(f64::INFINITY, f64::min);
        assert!(min > 5.0, "{knee}: min {min}°");
    }
}

/// Issue #10 (defect 3): `--up` overrides the model's lab frame, and the summary says so.
#[test]
fn issue_0010_up_overrides_the_model_lab_frame_and_the_summary_says_so() {
    let Some((o, _out)) = solve_walker("issue10-up", &["--up", "z", "--to", "0.05"]) else {
        return;
    };
    let stderr = String::from_utf8_lossy(&o.stderr);
    let stdout: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let lab = &stdout["lab_frame"];
    assert_eq!(lab["decided_by"], "override", "{lab}");
    assert_eq!(lab["rotation"], "z_up_to_y_up", "{lab}");
    assert!(
        stderr.contains("note: lab frame: the lab is Z-up by --up"),
        "{stderr}"
    );
}
