//! OpenSim 4.6 itself as the oracle for coupled models (issue #16): forward kinematics of
//! Rajagopal 2016 with its patella couplers, IK of a trial made with OpenSim's FK, IK of
//! subject01_walk1 on gait2354 with couplers on knee translations and a knee rotation, and how
//! OpenSim reads 2.x `<IKTool>` setups.
//!
//! The OpenSim side is `tests/oracle/opensim_oracle.py`, run by the Python named by
//! `$ANATOMIK_PYTHON`, else `target/venv-opensim/bin/python` (what `.ci/run` installs), else
//! `python3`. Without an importable `opensim` the tests skip with a notice (and fail under
//! `CI=true`).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use anatomik::io::mot::{MotionTable, read_mot};
use anatomik::io::osim::read_osim;
use anatomik::kinematics::forward_kinematics;
use anatomik::model::{Figure, Quantity};
use rand::{RngExt, SeedableRng};
use serde_json::{Value, json};

use crate::common::{TempDir, skip};

fn script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/oracle/opensim_oracle.py")
}

/// A Python that imports `opensim`, found once.
fn python() -> Option<&'static Path> {
    static FOUND: OnceLock<Option<PathBuf>> = OnceLock::new();
    FOUND
        .get_or_init(|| {
            let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/venv-opensim/bin/python");
            let candidates: Vec<PathBuf> = std::env::var_os("ANATOMIK_PYTHON")
                .map(PathBuf::from)
                .into_iter()
                .chain([venv, PathBuf::from("python3")])
                .collect();
            candidates.into_iter().find(|p| {
                Command::new(p)
                    .args(["-c", "import opensim"])
                    .output()
                    .is_ok_and(|o| o.status.success())
            })
        })
        .as_deref()
}

/// `python` or a skip notice.
fn require_opensim() -> Option<&'static Path> {
    let p = python();
    if p.is_none() {
        skip(
            "the Python package `opensim` (pip install opensim==4.6; $ANATOMIK_PYTHON or target/venv-opensim)",
        );
    }
    p
}

/// Runs one subcommand of the oracle script; panics with its output when it fails.
fn oracle(py: &Path, args: &[&str]) {
    let out = Command::new(py)
        .arg(script())
        .args(args)
        .output()
        .expect("run the OpenSim oracle");
    assert!(
        out.status.success(),
        "opensim_oracle.py {args:?} failed ({}):\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
            .lines()
            .filter(|l| !l.contains("Couldn't find file"))
            .collect::<Vec<_>>()
            .join("\n")
    );
}

fn figure(path: &Path) -> Figure {
    let (file, _) = read_osim(path).unwrap_or_else(|e| panic!("{e}"));
    file.build(&path.display().to_string())
        .unwrap_or_else(|e| panic!("{e}"))
        .0
}

fn vec3(v: &Value) -> nalgebra::Vector3<f64> {
    nalgebra::Vector3::new(
        v[0].as_f64().unwrap(),
        v[1].as_f64().unwrap(),
        v[2].as_f64().unwrap(),
    )
}

/// Issue #16 bar: Rajagopal 2016 with its patella couplers, FK equal to OpenSim 4.6's within
/// 1e-9 m (body origins and markers; body rotations within 1e-9) at 20 random poses.
#[test]
fn issue_0016_rajagopal_fk_equals_opensim_at_20_random_poses() {
    let Some(model) = crate::common::data("anatomy/Rajagopal2016.osim") else {
        return;
    };
    let Some(py) = require_opensim() else { return };
    let fig = figure(&model);
    assert_eq!(fig.dependents().len(), 2, "the two patella couplers");
    let dir = TempDir::new("oracle-fk");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(16);
    let mut poses = Vec::new();
    let mut qs = Vec::new();
    for _ in 0..20 {
        let mut q = fig.default_q();
        let mut pose = serde_json::Map::new();
        for (i, c) in fig.coordinates().iter().enumerate() {
            if !c.locked {
                q[i] = rng.random_range(c.range.0..=c.range.1);
            }
            pose.insert(c.name.clone(), json!(q[i]));
        }
        poses.push(Value::Object(pose));
        qs.push(q);
    }
    let poses_path = dir.path("poses.json");
    std::fs::write(&poses_path, serde_json::to_string(&poses).unwrap()).unwrap();
    let out = dir.path("fk.json");
    oracle(
        py,
        &[
            "fk",
            model.to_str().unwrap(),
            poses_path.to_str().unwrap(),
            out.to_str().unwrap(),
        ],
    );
    let reference: Value = serde_json::from_str(&std::fs::read_to_string(out).unwrap()).unwrap();
    let mut data = fig.data();
    let (mut dp, mut dr, mut dm, mut ddep) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    let mut patella = 0.0f64;
    for (q, r) in qs.iter().zip(reference["poses"].as_array().unwrap()) {
        forward_kinematics(&fig, &mut data, q.as_slice());
        for (name, b) in r["bodies"].as_object().unwrap() {
            let x = data.world_from_link(fig.link_id(name).unwrap());
            let d = (x.translation.vector - vec3(&b["p"])).amax();
            dp = dp.max(d);
            if name.starts_with("patella") {
                patella = patella.max(d);
            }
            let rot = x.rotation.to_rotation_matrix();
            for i in 0..3 {
                for j in 0..3 {
                    let e = b["R"][i][j].as_f64().unwrap();
                    dr = dr.max((rot[(i, j)] - e).abs());
                }
            }
        }
        for (name, p) in r["markers"].as_object().unwrap() {
            dm = dm.max((data.marker(fig.marker_id(name).unwrap()) - vec3(p)).amax());
        }
        for (k, d) in fig.dependents().iter().enumerate() {
            let e = r["coordinates"][&d.name].as_f64().unwrap();
            ddep = ddep.max((data.dependent_values()[k] - e).abs());
        }
    }
    println!(
        "Rajagopal2016 vs OpenSim {} FK at 20 random poses: bodies {dp:.2e} m (patellae {patella:.2e} m), \
         rotations {dr:.2e}, markers {dm:.2e} m, coupled coordinates {ddep:.2e} rad",
        reference["opensim"].as_str().unwrap_or("?")
    );
    assert!(dp < 1e-9 && dm < 1e-9 && dr < 1e-9 && ddep < 1e-12);
}

/// Columns of a `.mot` in SI (radians, metres), by name.
fn columns(t: &MotionTable) -> impl Fn(&str) -> Option<Vec<f64>> + '_ {
    move |name: &str| {
        let k = t.names.iter().position(|n| n == name)?;
        let translational = anatomik::io::mot::looks_translational(name);
        Some(
            (0..t.time.len())
                .map(|r| {
                    let v = t.data[r * t.names.len() + k];
                    if t.in_degrees && !translational {
                        v.to_radians()
                    } else {
                        v
                    }
                })
                .collect(),
        )
    }
}

fn cli(args: &[&str]) {
    let out = crate::cli::anatomik().args(args).output().unwrap();
    assert!(
        out.status.success(),
        "anatomik {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Issue #16 bar: IK of a synthetic trial made with OpenSim's FK of Rajagopal 2016 (couplers
/// enforced) recovers every observed coordinate within 0.05°, and the coupled coordinates
/// read out as OpenSim's.
#[test]
fn issue_0016_rajagopal_ik_recovers_an_opensim_fk_trial() {
    let Some(model) = crate::common::data("anatomy/Rajagopal2016.osim") else {
        return;
    };
    let Some(py) = require_opensim() else { return };
    let dir = TempDir::new("oracle-raj-ik");
    let (trc, truth) = (dir.str("raj.trc"), dir.str("truth.mot"));
    let m = model.to_str().unwrap();
    oracle(py, &["synth", m, "60", "100", &trc, &truth, "16"]);
    cli(&["solve", &trc, "--model", m, "--out", &dir.str("out")]);
    let (truth, _) = read_mot(Path::new(&truth)).unwrap();
    let (ours, _) = read_mot(&dir.path("out/raj.mot")).unwrap();
    let (t, o) = (columns(&truth), columns(&ours));
    let fig = figure(&model);
    let (mut worst_angle, mut worst_length, mut compared) = ((0.0f64, String::new()), 0.0f64, 0);
    for c in fig.coordinates().iter().filter(|c| !c.locked) {
        let (Some(a), Some(b)) = (o(&c.name), t(&c.name)) else {
            panic!("{}: missing column", c.name)
        };
        let d = a
            .iter()
            .zip(&b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        compared += 1;
        match c.quantity {
            Quantity::Angle if d.to_degrees() > worst_angle.0 => {
                worst_angle = (d.to_degrees(), c.name.clone())
            }
            Quantity::Length => worst_length = worst_length.max(d),
            _ => {}
        }
    }
    // The coupled coordinates are reported (joint curves CSV) as OpenSim computes them.
    let csv = std::fs::read_to_string(dir.path("out/raj.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let beta = header
        .iter()
        .position(|h| *h == "knee_angle_r_beta (deg)")
        .expect("knee_angle_r_beta in the joint curves");
    let tb = t("knee_angle_r_beta").unwrap();
    let worst_beta = csv
        .lines()
        .skip(1)
        .zip(&tb)
        .map(|(l, e)| {
            let v: f64 = l.split(',').nth(beta).unwrap().parse().unwrap();
            (v.to_radians() - e).abs().to_degrees()
        })
        .fold(0.0, f64::max);
    println!(
        "Rajagopal2016: IK of a 60-frame OpenSim-FK trial: {compared} coordinates, worst angle {:.2e}° ({}), \
         worst translation {worst_length:.2e} m; knee_angle_r_beta read out within {worst_beta:.2e}°",
        worst_angle.0, worst_angle.1
    );
    assert!(worst_angle.0 < 0.05 && worst_length < 1e-5 && worst_beta < 0.05);
}

/// Issue #16 bar: gait2354 with couplers on the knee translations (SimmSplines inside
/// MultiplierFunctions) and on a knee rotation (LinearFunction), IK of subject01_walk1 within
/// 0.5° of OpenSim 4.6's IK of the same model with the same setup (couplers exact:
/// constraint_weight Inf). Against OpenSim run to accuracy 1e-8 the two agree to 0.01°.
#[test]
fn issue_0016_gait2354_with_couplers_matches_opensim_ik() {
    let (Some(src), Some(setup), Some(trc)) = (
        crate::common::data("opensim_gait2354/subject01_simbody.osim"),
        crate::common::data("opensim_gait2354/subject01_Setup_IK.xml"),
        crate::common::data("opensim_gait2354/subject01_walk1.trc"),
    ) else {
        return;
    };
    let Some(py) = require_opensim() else { return };
    let dir = TempDir::new("oracle-gait2354");
    let model = dir.str("subject01_coupled.osim");
    oracle(py, &["couple-gait2354", src.to_str().unwrap(), &model]);
    let fig = figure(Path::new(&model));
    let coupled: Vec<&str> = fig.dependents().iter().map(|d| d.name.as_str()).collect();
    assert_eq!(
        coupled,
        [
            "knee_tx_r",
            "knee_ty_r",
            "knee_add_r",
            "knee_tx_l",
            "knee_ty_l",
            "knee_add_l"
        ]
    );
    // Calibration keeps the couplers (scaling the coupled translations with the femur).
    if let Some(st) = crate::common::data("opensim_gait2354/subject01_static.trc") {
        let subject = dir.str("subject.toml");
        cli(&[
            "calibrate",
            st.to_str().unwrap(),
            "--model",
            &model,
            "--markerset",
            "identity",
            "--out",
            &subject,
        ]);
        let calibrated = Figure::from_toml_file(Path::new(&subject)).unwrap();
        assert_eq!(calibrated.dependents().len(), 6);
    }
    let (setup, trc) = (setup.to_str().unwrap(), trc.to_str().unwrap());
    let reference = [("setup", None), ("1e-8", Some("1e-8"))];
    for (what, accuracy) in reference {
        let out = dir.str(&format!("opensim_{what}.mot"));
        let mut args = vec!["ik", &model, setup, trc, &out];
        args.extend(accuracy);
        oracle(py, &args);
    }
    cli(&[
        "solve",
        trc,
        "--setup",
        setup,
        "--model",
        &model,
        "--out",
        &dir.str("out"),
    ]);
    let (ours, _) = read_mot(&dir.path("out/subject01_walk1.mot")).unwrap();
    let o = columns(&ours);
    let mut worst = Vec::new();
    for (what, _) in reference {
        let (theirs, _) = read_mot(&dir.path(&format!("opensim_{what}.mot"))).unwrap();
        assert_eq!(theirs.time.len(), ours.time.len());
        let t = columns(&theirs);
        let mut w = (0.0f64, String::new());
        for c in fig
            .coordinates()
            .iter()
            .filter(|c| c.quantity == Quantity::Angle)
        {
            let (a, b) = (o(&c.name).unwrap(), t(&c.name).unwrap());
            let d = a
                .iter()
                .zip(&b)
                .map(|(x, y)| (x - y).abs().to_degrees())
                .fold(0.0, f64::max);
            if d > w.0 {
                w = (d, c.name.clone());
            }
        }
        // OpenSim's coupled coordinates hold the couplers exactly.
        let (angle, add) = (t("knee_angle_r").unwrap(), t("knee_add_r").unwrap());
        for (a, d) in angle.iter().zip(&add) {
            assert!(
                (d - (-0.05 * a)).abs() < 1e-6,
                "OpenSim: knee_add_r {d} at {a}"
            );
        }
        println!(
            "gait2354 with 6 couplers, subject01_walk1 ({} frames): worst angle vs OpenSim IK (accuracy {what}) {:.4}° ({})",
            ours.time.len(),
            w.0,
            w.1
        );
        worst.push(w.0);
    }
    assert!(
        worst[0] < 0.5,
        "vs OpenSim with the setup's accuracy: {worst:?}"
    );
    assert!(
        worst[1] < 0.01,
        "vs OpenSim converged (accuracy 1e-8): {worst:?}"
    );
}

/// Issue #16: an OpenSim 2.x `<IKTool>` setup is read as OpenSim 4.6 reads it (files, time
/// range, tasks, and the constraint weight and accuracy its conversion writes).
#[test]
fn issue_0016_opensim2_iktool_setup_reads_as_opensim_does() {
    let Some(py) = require_opensim() else { return };
    let dir = TempDir::new("oracle-setup2");
    // OpenSim converts the file in place (it writes `<name>_v23.xml` beside it): use a copy.
    let setup = dir.path("setup2.xml");
    std::fs::copy(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/oracle/opensim2_IKTool_setup.xml"),
        &setup,
    )
    .unwrap();
    let out = dir.str("opensim.json");
    oracle(py, &["setup", setup.to_str().unwrap(), &out]);
    let theirs: Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let ours = anatomik::io::opensim_setup::read_ik_setup(&setup).unwrap();
    let s = |k: &str| {
        theirs[k]
            .as_str()
            .map(str::to_owned)
            .filter(|v| !v.is_empty())
    };
    assert_eq!(ours.name, theirs["name"].as_str().unwrap());
    assert_eq!(ours.model_file, s("model_file"));
    assert_eq!(ours.marker_file, s("marker_file"));
    assert_eq!(ours.coordinate_file, s("coordinate_file"));
    assert_eq!(ours.output_motion_file, s("output_motion_file"));
    let tr = &theirs["time_range"];
    assert_eq!(
        ours.time_range,
        Some((tr[0].as_f64().unwrap(), tr[1].as_f64().unwrap()))
    );
    assert_eq!(ours.accuracy, theirs["accuracy"].as_f64());
    assert_eq!(ours.constraint_weight, theirs["constraint_weight"].as_f64());
    let tasks: Vec<(String, bool, f64)> = ours
        .marker_tasks
        .iter()
        .map(|t| (t.name.clone(), t.apply, t.weight))
        .chain(
            ours.coordinate_tasks
                .iter()
                .map(|t| (t.name.clone(), t.apply, t.weight)),
        )
        .collect();
    let expected: Vec<(String, bool, f64)> = theirs["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| {
            (
                t["name"].as_str().unwrap().to_owned(),
                t["apply"].as_bool().unwrap(),
                t["weight"].as_f64().unwrap(),
            )
        })
        .collect();
    assert_eq!(tasks, expected);
    println!(
        "2.x IKTool setup: as OpenSim {}: {} tasks, time range {:?}, constraint_weight {:?}, accuracy {:?}",
        theirs
            .get("opensim")
            .and_then(Value::as_str)
            .unwrap_or("4.6"),
        tasks.len(),
        ours.time_range,
        ours.constraint_weight,
        ours.accuracy
    );
}
