//! Retargeting the real BVH files onto the built-in figures (issue #13): detection, landmark
//! residuals, the knee's secondary rotation in the .mot, the BVH round trip, Blender.

use anatomik::ik::retarget::detect_mapping;
use anatomik::ik::{RetargetOptions, Retargeted, retarget};
use anatomik::io::bvh::{Bvh, read_bvh};
use anatomik::model::{ModelFile, builtin_source};

use crate::require_data;

/// The files, the mapping each must be detected as, and whether it is a walk.
pub(crate) const FILES: [(&str, &str, bool); 14] = [
    ("bandai_ds1_walk_normal_001.bvh", "bandai", true),
    ("bandai_ds1_run_normal_001.bvh", "bandai", true),
    ("bandai_ds2_walk_elderly_001.bvh", "bandai", true),
    ("lafan1_walk4_subject1.bvh", "lafan1", true),
    ("cmu_max_131_01.bvh", "cmu-max", true),
    ("cmu_max_scaled_131_01_meters.bvh", "cmu-max", true),
    ("cmu_mb_dme_example.bvh", "cmu", true),
    ("xia_cmu_neutral_01_000.bvh", "cmu", true),
    ("xia_cmu_old_13_000.bvh", "cmu", true),
    ("games105_walk_and_turn_left.bvh", "games105", true),
    ("games105_walk60.bvh", "games105", true),
    ("games105_labS_motion_mixamorig.bvh", "mixamo", false),
    ("animdraw_cmu_1006_walking.bvh", "mixamo", true),
    ("animdraw_rokoko_jesse_dance.bvh", "mixamo", false),
];

pub(crate) fn model(name: &str) -> ModelFile {
    ModelFile::parse(builtin_source(name).unwrap(), name).unwrap()
}

pub(crate) fn run(file: &str, model_name: &str) -> Option<(Bvh, Retargeted)> {
    let path = require_data!(&format!("bvh/{file}"))?;
    let bvh = read_bvh(&path).unwrap();
    let mapping = detect_mapping(&bvh.skeleton).unwrap();
    let r = retarget(
        &bvh,
        &model(model_name),
        model_name,
        &mapping,
        &RetargetOptions::default(),
        &mut |_| {},
    )
    .unwrap_or_else(|e| panic!("{file}: {e}"));
    Some((bvh, r))
}

#[test]
fn retarget_detects_the_mapping_of_every_real_file() {
    for (file, mapping, _) in FILES {
        let Some(path) = require_data!(&format!("bvh/{file}")) else {
            return;
        };
        let bvh = read_bvh(&path).unwrap();
        let m = detect_mapping(&bvh.skeleton).unwrap();
        assert_eq!(m.name, mapping, "{file}");
    }
}

#[test]
fn retarget_every_real_file_onto_the_anatomical_figure() {
    eprintln!("file | mapping | landmarks | solved | mean RMS mm | max RMS mm | iterations/frame");
    for (file, _, _walk) in FILES {
        let Some((bvh, r)) = run(file, "anatomical") else {
            return;
        };
        let sol = &r.solution;
        let (mean, max) = sol.rms_stats();
        eprintln!(
            "{file} | {} | {} | {}/{} | {:.2} | {:.2} | {:.2}",
            r.skeleton.mapping.mapping,
            r.map.pairs.len(),
            sol.solved(),
            bvh.num_frames(),
            mean * 1e3,
            max * 1e3,
            sol.iterations_per_frame().unwrap_or(f64::NAN)
        );
        for n in r.skeleton.mapping.notes.iter().chain(&r.figure.notes) {
            eprintln!("    note: {n}");
        }
        assert_eq!(sol.solved(), bvh.num_frames(), "{file}");
    }
}

/// The files the round trip and the Blender import are checked on: short walks of four
/// exporters, in cm, m and CMU units.
const ROUND_TRIP: [&str; 4] = [
    "bandai_ds1_run_normal_001.bvh",
    "games105_walk60.bvh",
    "xia_cmu_old_13_000.bvh",
    "cmu_mb_dme_example.bvh",
];

/// The solved figure's link origins (m) in every frame, by FK of the solution.
fn figure_origins(r: &Retargeted) -> Vec<Vec<anatomik::math::Vec3>> {
    let fig = &r.figure.figure;
    let mut data = fig.data();
    r.solution
        .q
        .iter()
        .map(|q| {
            anatomik::kinematics::forward_kinematics(fig, &mut data, q);
            (0..fig.links().len())
                .map(|l| {
                    data.world_from_link(anatomik::model::LinkId(l as u32))
                        .translation
                        .vector
                })
                .collect()
        })
        .collect()
}

#[test]
fn issue_0013_round_trip_written_bvh_fk_equals_the_solved_figure_fk_to_1e_6_m() {
    use anatomik::ik::{FigureBvhOptions, figure_bvh};
    use anatomik::io::LengthUnit;
    use anatomik::io::bvh::{BvhWriteOptions, forward_kinematics, read_bvh_from, write_bvh_to};
    let mut worst: f64 = 0.0;
    for file in ROUND_TRIP {
        let Some((bvh, r)) = run(file, "anatomical") else {
            return;
        };
        let origins = figure_origins(&r);
        for unit in [LengthUnit::Cm, LengthUnit::M] {
            let (motion, notes) = figure_bvh(
                &r.figure.figure,
                &r.solution,
                bvh.frame_time,
                &FigureBvhOptions { unit },
            )
            .unwrap();
            assert!(notes.is_empty(), "{notes:?}");
            let mut text = Vec::new();
            let decimals = if unit == LengthUnit::M { 8 } else { 6 };
            write_bvh_to(
                &mut text,
                &motion,
                &BvhWriteOptions {
                    decimals,
                    ..BvhWriteOptions::default()
                },
            )
            .unwrap();
            let again = read_bvh_from(&text[..], "written.bvh").unwrap();
            assert_eq!(again.num_frames(), bvh.num_frames());
            assert_eq!(again.frame_time.to_bits(), bvh.frame_time.to_bits());
            // The knees translate: position channels on the tibiae.
            let tibia = again.skeleton.joint_index("tibia_r").unwrap();
            assert_eq!(again.skeleton.joints[tibia].channels.len(), 6);
            let femur = again.skeleton.joint_index("femur_r").unwrap();
            assert_eq!(again.skeleton.joints[femur].channels.len(), 3);
            let mut world = Vec::new();
            for (f, o) in origins.iter().enumerate() {
                forward_kinematics(&again.skeleton, again.frame(f), &mut world);
                for (l, p) in o.iter().enumerate() {
                    let d = (world[l].translation.vector * unit.to_metres() - p).norm();
                    worst = worst.max(d);
                    assert!(d <= 1e-6, "{file} {unit:?} frame {f} link {l}: {d:.2e} m");
                }
            }
            // bvh_anim re-reads it: the same structure, frame time and values (f32).
            let theirs = bvh_anim::from_bytes(&text[..]).unwrap();
            assert_eq!(theirs.joints().count(), again.skeleton.joints.len());
            assert_eq!(theirs.frames().count(), again.num_frames());
            let dt = theirs.frame_time().as_secs_f64();
            assert!((dt - bvh.frame_time).abs() < 1e-9, "{dt}");
            for (fr, f) in theirs.frames().zip(0..) {
                for (a, b) in fr.as_slice().iter().zip(again.frame(f)) {
                    assert!((*a as f64 - b).abs() <= 1e-6 * (1.0 + b.abs()), "{file}");
                }
            }
        }
    }
    eprintln!("round trip: largest link-origin difference {worst:.2e} m");
}

#[test]
fn issue_0013_the_mot_knee_secondary_axial_rotation_follows_flexion() {
    use anatomik::kinematics::{forward_kinematics, secondary_values};
    use anatomik::report::{TrialOutputOptions, summarize, write_trial_outputs_with};
    for file in ["lafan1_walk4_subject1.bvh", "cmu_mb_dme_example.bvh"] {
        let Some((_, r)) = run(file, "anatomical") else {
            return;
        };
        let dir = crate::common::TempDir::new("retarget-mot");
        let summary = summarize("anatomical", file, &r.solution, &r.map, Vec::new());
        let out = write_trial_outputs_with(
            &dir,
            "walk",
            &r.solution,
            &summary,
            &TrialOutputOptions {
                secondary_in_mot: true,
            },
        )
        .unwrap();
        let (mot, _) = anatomik::io::mot::read_mot(&out.mot).unwrap();
        let fig = &r.figure.figure;
        let mut data = fig.data();
        for side in ["r", "l"] {
            let flex = mot.column(&format!("knee_flexion_{side}")).unwrap();
            let rot = mot.column(&format!("knee_rotation_{side}")).unwrap();
            assert_eq!(flex.len(), r.solution.frames.len());
            let k = fig.coordinate_id(&format!("knee_flexion_{side}")).unwrap();
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            let mut worst: f64 = 0.0;
            for (f, rdeg) in flex.iter().zip(&rot) {
                // The model's own coupling at this flexion, all else at the default pose.
                let mut q = fig.default_q();
                q[k.index()] = f.to_radians();
                forward_kinematics(fig, &mut data, q.as_slice());
                let expected = secondary_values(fig, &data)
                    .into_iter()
                    .find(|s| s.name == format!("knee_rotation_{side}"))
                    .unwrap()
                    .value
                    .to_degrees();
                worst = worst.max((rdeg - expected).abs());
                lo = lo.min(*f);
                hi = hi.max(*f);
            }
            // .mot values carry 8 decimals.
            assert!(worst < 1e-6, "{file} {side}: {worst:.2e} deg");
            assert!(
                hi - lo > 40.0,
                "{file} {side}: flexion spans {lo:.1}–{hi:.1} deg"
            );
            // Rotation grows with flexion (the screw-home: ≈ 15° over 90°).
            let mut at = |deg: f64| {
                let mut q = fig.default_q();
                q[k.index()] = deg.to_radians();
                forward_kinematics(fig, &mut data, q.as_slice());
                secondary_values(fig, &data)
                    .into_iter()
                    .find(|s| s.name == format!("knee_rotation_{side}"))
                    .unwrap()
                    .value
                    .to_degrees()
            };
            let (rlo, rhi) = (at(lo), at(hi));
            assert!((rhi - rlo).abs() > 3.0, "{file} {side}");
            eprintln!(
                "{file} knee {side}: flexion {lo:.1}–{hi:.1}°, axial rotation {rlo:.2}–{rhi:.2}° (max |.mot − coupling| {worst:.1e}°)"
            );
        }
    }
}

/// Blender 3.4 (Debian's `blender`) imports each written BVH: the right frame count and frame
/// rate, and every bone head at frames 0 and N/2 within 1e-4 m of our FK after Blender's
/// documented axis conversion (BVH Y up, −Z forward → Blender Z up, Y forward: Blender
/// (x, y, z) = BVH (x, −z, y)), the file written in centimetres and imported with scale 0.01.
#[test]
fn issue_0013_blender_imports_the_written_bvh_with_its_frames_rate_and_bone_positions() {
    use anatomik::ik::{FigureBvhOptions, figure_bvh};
    use anatomik::io::bvh::{BvhWriteOptions, write_bvh};
    let blender = std::process::Command::new("blender")
        .arg("--version")
        .output();
    if !blender.is_ok_and(|o| o.status.success()) {
        crate::common::skip("blender (Debian package `blender`, 3.4) on PATH");
        return;
    }
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/blender/import_bvh.py");
    let dir = crate::common::TempDir::new("retarget-blender");
    let mut worst: f64 = 0.0;
    for file in ROUND_TRIP {
        let Some((bvh, r)) = run(file, "anatomical") else {
            return;
        };
        let (motion, _) = figure_bvh(
            &r.figure.figure,
            &r.solution,
            bvh.frame_time,
            &FigureBvhOptions::default(),
        )
        .unwrap();
        let path = dir.path(file);
        write_bvh(&path, &motion, &BvhWriteOptions::default()).unwrap();
        let n = motion.num_frames();
        let json = dir.path(&format!("{file}.json"));
        let out = std::process::Command::new("blender")
            .args(["-b", "--factory-startup", "--python", script, "--"])
            .arg(&path)
            .arg("0.01")
            .arg(&json)
            .arg(format!("0,{}", n / 2))
            .output()
            .unwrap();
        assert!(
            out.status.success() && json.exists(),
            "{file}: blender failed: {}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        let got: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        assert_eq!(got["keyframes"], n, "{file}");
        let fps = got["fps"].as_f64().unwrap();
        assert!(
            (fps - 1.0 / bvh.frame_time).abs() < 1e-6 * fps,
            "{file}: {fps} fps"
        );
        let origins = figure_origins(&r);
        let fig = &r.figure.figure;
        for f in [0, n / 2] {
            let bones = &got["frames"][f.to_string()];
            for (l, link) in fig.links().iter().enumerate() {
                let b = &bones[&link.name];
                let b = [0, 1, 2].map(|k| b[k].as_f64().unwrap());
                let p = origins[f][l];
                let ours = [p.x, -p.z, p.y];
                let d = (0..3).map(|k| (b[k] - ours[k]).powi(2)).sum::<f64>().sqrt();
                worst = worst.max(d);
                assert!(
                    d <= 1e-4,
                    "{file} frame {f} bone {}: {b:?} vs {ours:?}",
                    link.name
                );
            }
        }
    }
    eprintln!("Blender: largest bone-head difference {worst:.2e} m");
}

fn anatomik() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_anatomik"))
}

#[test]
fn issue_0013_cli_retarget_writes_the_bvh_mot_curves_residuals_summary_and_subject() {
    let Some(input) = require_data!("bvh/bandai_ds1_run_normal_001.bvh") else {
        return;
    };
    let dir = crate::common::TempDir::new("retarget-cli");
    let out = anatomik()
        .args(["retarget"])
        .arg(&input)
        .args(["--out", &dir.str("out"), "--quiet"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stem = "bandai_ds1_run_normal_001";
    for suffix in [
        ".bvh",
        ".mot",
        ".csv",
        "_residuals.csv",
        "_summary.json",
        "_subject.toml",
    ] {
        assert!(
            dir.path(&format!("out/{stem}{suffix}")).exists(),
            "{suffix}"
        );
    }
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path(&format!("out/{stem}_summary.json"))).unwrap(),
    )
    .unwrap();
    assert_eq!(summary["retarget"]["mapping"], "bandai");
    assert_eq!(summary["retarget"]["units"]["unit"], "cm");
    assert_eq!(summary["retarget"]["up_axis"], "y");
    assert_eq!(summary["solved"], 24);
    let (mot, _) = anatomik::io::mot::read_mot(&dir.path(&format!("out/{stem}.mot"))).unwrap();
    assert!(mot.column("knee_rotation_r").is_some());
    let written = read_bvh(&dir.path(&format!("out/{stem}.bvh"))).unwrap();
    assert_eq!(written.num_frames(), 24);
    // The subject model builds.
    anatomik::model::Figure::from_toml_file(&dir.path(&format!("out/{stem}_subject.toml")))
        .unwrap();
    // Bad arguments: exit 2 and a message naming them.
    for (args, expected) in [
        (
            vec!["--up", "w"],
            "--up \"w\": expected x, y, z, -x, -y or -z",
        ),
        (vec!["--mapping", "cmuu"], "cmuu"),
    ] {
        let o = anatomik()
            .arg("retarget")
            .arg(&input)
            .args(&args)
            .args(["--out", &dir.str("bad")])
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2));
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains(expected), "{e}");
    }
}

#[test]
fn issue_0013_cli_inspect_bvh_json_gives_the_skeleton_guesses_and_frame_positions() {
    let Some(input) = require_data!("bvh/animdraw_cmu_1006_walking.bvh") else {
        return;
    };
    let out = anatomik()
        .args(["inspect"])
        .arg(&input)
        .args(["--json", "--frame", "5"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["format"], "bvh");
    assert_eq!(v["joints"].as_array().unwrap().len(), 27);
    assert_eq!(v["joints"][1]["parent"], "Hips");
    assert_eq!(v["joints"][0]["channels"][5], "Zrotation");
    assert_eq!(v["end_sites"].as_array().unwrap().len(), 7);
    assert_eq!(v["frames"], 2077);
    assert_eq!(v["frame_time"], 0.008342);
    assert_eq!(v["units_guess"], "in");
    assert_eq!(v["up_axis_guess"], "z");
    let bvh = read_bvh(&input).unwrap();
    let mut world = Vec::new();
    anatomik::io::bvh::forward_kinematics(&bvh.skeleton, bvh.frame(5), &mut world);
    let knee = bvh.skeleton.joint_index("LeftLeg").unwrap();
    let got = &v["frame"]["joint_positions"]["LeftLeg"];
    for k in 0..3 {
        assert_eq!(
            got[k].as_f64().unwrap().to_bits(),
            world[knee].translation.vector[k].to_bits()
        );
    }
}

#[test]
fn issue_0013_cli_compare_and_batch_take_bvh() {
    let Some(input) = require_data!("bvh/games105_walk60.bvh") else {
        return;
    };
    let bad = require_data!("bvh/edge_cases/v22_nan_value.bvh").unwrap();
    let dir = crate::common::TempDir::new("retarget-compare");
    let out = anatomik()
        .arg("compare")
        .arg(&input)
        .args(["--out", &dir.str("cmp"), "--quiet"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let c: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path("cmp/compare.json")).unwrap())
            .unwrap();
    let models = c["models"].as_array().unwrap();
    assert_eq!(models.len(), 2);
    // The anatomical figure follows the rig's knees better than the hinge.
    let rms = |i: usize| models[i]["mean_rms_mm"].as_f64().unwrap();
    assert!(rms(1) < rms(0), "hinge {} anatomical {}", rms(0), rms(1));
    // batch: the BVH is retargeted, the broken one fails alone (exit 1).
    std::fs::create_dir_all(dir.path("study")).unwrap();
    std::fs::copy(&input, dir.path("study/walk60.bvh")).unwrap();
    std::fs::copy(&bad, dir.path("study/nan.bvh")).unwrap();
    let out = anatomik()
        .args([
            "batch",
            &dir.str("study"),
            "--out",
            &dir.str("results"),
            "--jobs",
            "1",
        ])
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text =
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    assert!(
        text.contains("nan.bvh") && text.contains("\"nan\" is not a finite number"),
        "{text}"
    );
    assert!(dir.path("results/walk60_summary.json").exists(), "{text}");
}
