//! OpenSim `.osim` import: forward kinematics against an independent evaluation of the joint
//! definitions in `anatomy/opensim_joint_data.json`, the Jacobian against finite differences,
//! import reports, the 3.x layout, errors and malformed input.

use std::collections::HashMap;

use anatomik::io::ImportReport;
use anatomik::io::osim::{OsimError, parse_osim, read_osim};
use anatomik::kinematics::forward_kinematics;
use anatomik::model::{CubicSpline, Figure, ModelFile, SplineKind};
use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use proptest::prelude::*;
use serde_json::Value;

type Iso = Isometry3<f64>;

fn import(rel: &str) -> Option<(Figure, ModelFile, ImportReport)> {
    let p = crate::common::data(rel)?;
    let (file, report) = read_osim(&p).unwrap_or_else(|e| panic!("{e}"));
    let (fig, _) = file.build(rel).unwrap_or_else(|e| panic!("{e}"));
    Some((fig, file, report))
}

fn joint_data(model: &str) -> Option<Value> {
    let p = crate::common::data("anatomy/opensim_joint_data.json")?;
    let v: Value = serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap();
    Some(v[model]["joints"].clone())
}

// ---------------------------------------------------------------------------------------------
// An independent evaluator: reads the joints straight from the JSON extraction and composes
// X_PB = X_PF · Trans(Σ f_k t_k) · R1 R2 R3 · X_BM⁻¹ by hand. It shares only the FMM spline
// evaluation (`CubicSpline`, checked against anatomy.md §1.4 below) with the importer.

fn v3(v: &Value) -> Vector3<f64> {
    Vector3::new(
        v[0].as_f64().unwrap(),
        v[1].as_f64().unwrap(),
        v[2].as_f64().unwrap(),
    )
}

fn rot(axis: Vector3<f64>, angle: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Unit::new_normalize(axis), angle)
}

fn offset(f: &Value) -> Iso {
    let t = v3(&f["translation"]);
    let e = v3(&f["orientation_xyz_bodyfixed"]);
    Iso::from_parts(
        Translation3::from(t),
        rot(Vector3::x(), e.x) * rot(Vector3::y(), e.y) * rot(Vector3::z(), e.z),
    )
}

fn f64s(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn func(f: &Value, q: f64) -> f64 {
    match f["type"].as_str().unwrap() {
        "LinearFunction" => f["slope"].as_f64().unwrap() * q + f["intercept"].as_f64().unwrap(),
        "Constant" => f["value"].as_f64().unwrap(),
        "MultiplierFunction" => f["scale"].as_f64().unwrap() * func(&f["function"], q),
        "SimmSpline" => {
            CubicSpline::new(SplineKind::Fmm, f64s(&f["x"]), f64s(&f["y"]))
                .unwrap()
                .eval(q)
                .0
        }
        other => panic!("evaluator: function {other}"),
    }
}

fn x_fm(j: &Value, q: &HashMap<String, f64>) -> Iso {
    let coord_names: Vec<&String> = j["coordinates"].as_object().unwrap().keys().collect();
    let qn = |i: usize| q[coord_names[i]];
    match j["type"].as_str().unwrap() {
        "CustomJoint" => {
            let st = &j["spatial_transform"];
            let value = |a: &Value| {
                let c = a["coordinates"].as_array().unwrap();
                let x = c.first().map_or(0.0, |n| q[n.as_str().unwrap()]);
                func(&a["function"], x)
            };
            let mut p = Vector3::zeros();
            for k in 1..=3 {
                let a = &st[format!("translation{k}")];
                p += value(a) * v3(&a["axis_in_joint_parent_frame"]).normalize();
            }
            let mut r = UnitQuaternion::identity();
            for k in 1..=3 {
                let a = &st[format!("rotation{k}")];
                r *= rot(v3(&a["axis_in_joint_parent_frame"]), value(a));
            }
            Iso::from_parts(Translation3::from(p), r)
        }
        "PinJoint" => Iso::from_parts(Translation3::identity(), rot(Vector3::z(), qn(0))),
        "UniversalJoint" => Iso::from_parts(
            Translation3::identity(),
            rot(Vector3::x(), qn(0)) * rot(Vector3::y(), qn(1)),
        ),
        "WeldJoint" => Iso::identity(),
        other => panic!("evaluator: joint {other}"),
    }
}

/// World pose of every body of the JSON model.
fn expected_poses(joints: &Value, q: &HashMap<String, f64>) -> HashMap<String, Iso> {
    let mut out: HashMap<String, Iso> = HashMap::new();
    out.insert("ground".into(), Iso::identity());
    let js = joints.as_object().unwrap();
    while out.len() <= js.len() {
        let before = out.len();
        for j in js.values() {
            let child = j["child_body"].as_str().unwrap();
            let parent = j["parent_body"].as_str().unwrap();
            if out.contains_key(child) {
                continue;
            }
            if let Some(wp) = out.get(parent) {
                let x = wp
                    * offset(&j["parent_frame"])
                    * x_fm(j, q)
                    * offset(&j["child_frame"]).inverse();
                out.insert(child.into(), x);
            }
        }
        assert!(out.len() > before, "evaluator: disconnected joints");
    }
    out
}

/// Largest difference between anatomik's and the evaluator's link poses (translation and
/// rotation-matrix entries) and marker positions, at configuration `q`.
fn fk_difference(fig: &Figure, joints: &Value, q: &[f64]) -> (f64, f64) {
    let mut data = fig.data();
    forward_kinematics(fig, &mut data, q);
    // Coupled coordinates (Rajagopal's knee_angle_*_beta) at the values anatomik gives them:
    // the couplers themselves are checked against OpenSim in `opensim_oracle`.
    let names: HashMap<String, f64> = fig
        .coordinates()
        .iter()
        .zip(q)
        .map(|(c, v)| (c.name.clone(), *v))
        .chain(
            fig.dependents()
                .iter()
                .zip(data.dependent_values())
                .map(|(d, v)| (d.name.clone(), *v)),
        )
        .collect();
    let exp = expected_poses(joints, &names);
    let mut pose_err = 0.0f64;
    for (i, l) in fig.links().iter().enumerate() {
        let e = exp.get(&l.name).unwrap_or_else(|| panic!("no {}", l.name));
        let a = data.world_from_link(anatomik::model::LinkId(i as u32));
        pose_err = pose_err
            .max((a.translation.vector - e.translation.vector).amax())
            .max(
                (a.rotation.to_rotation_matrix().matrix()
                    - e.rotation.to_rotation_matrix().matrix())
                .amax(),
            );
    }
    let mut marker_err = 0.0f64;
    for (k, m) in fig.markers().iter().enumerate() {
        let e = exp[&fig.links()[m.link.index()].name] * Point3::from(m.offset);
        marker_err = marker_err.max((data.markers()[k] - e.coords).amax());
    }
    (pose_err, marker_err)
}

fn q_with(fig: &Figure, u: &[f64], sets: &[(&str, f64)]) -> Vec<f64> {
    let mut q = crate::kinematics::sample(fig, u);
    for (n, v) in sets {
        q[fig.coordinate_id(n).unwrap().index()] = *v;
    }
    q
}

/// Configurations: the default pose, then knee flexion 0°, 45° and 90° (both sides) with the
/// other coordinates at seeded random in-range values.
fn configurations(fig: &Figure, knees: &[&str], flexion_sign: f64) -> Vec<Vec<f64>> {
    let mut out = vec![fig.default_q().iter().copied().collect::<Vec<_>>()];
    let mut seed = 12345u64;
    let mut u = || {
        (0..fig.nq())
            .map(|_| {
                seed = seed
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (seed >> 11) as f64 / (1u64 << 53) as f64
            })
            .collect::<Vec<f64>>()
    };
    for deg in [0.0f64, 45.0, 90.0] {
        let v = flexion_sign * deg.to_radians();
        let sets: Vec<(&str, f64)> = knees.iter().map(|k| (*k, v)).collect();
        out.push(q_with(fig, &u(), &sets));
    }
    out
}

fn check_fk(rel: &str, json_key: &str, knees: &[&str], sign: f64) {
    let Some((fig, _, _)) = import(rel) else {
        return;
    };
    let Some(joints) = joint_data(json_key) else {
        return;
    };
    // gait2392 has no markers: one per link then.
    let fig = if fig.markers().is_empty() {
        with_markers(rel)
    } else {
        fig
    };
    let mut worst = (0.0f64, 0.0f64);
    for q in configurations(&fig, knees, sign) {
        let (p, m) = fk_difference(&fig, &joints, &q);
        worst = (worst.0.max(p), worst.1.max(m));
        assert!(
            p < 1e-9 && m < 1e-9,
            "{rel}: pose error {p:e}, marker error {m:e} at {q:?}"
        );
    }
    println!(
        "{rel}: {} links, {} markers; max pose difference {:.2e}, max marker difference {:.2e} m",
        fig.links().len(),
        fig.markers().len(),
        worst.0,
        worst.1
    );
}

#[test]
fn gait2354_subject01_fk_matches_the_independent_evaluation() {
    // gait2354 knees flex negative.
    check_fk(
        "opensim_gait2354/subject01_simbody.osim",
        "gait2354_subject01_scaled",
        &["knee_angle_r", "knee_angle_l"],
        -1.0,
    );
}

#[test]
fn rajagopal_fk_matches_the_independent_evaluation() {
    check_fk(
        "anatomy/Rajagopal2016.osim",
        "rajagopal2016",
        &["knee_angle_r", "knee_angle_l"],
        1.0,
    );
}

#[test]
fn gait2392_fk_matches_the_independent_evaluation() {
    check_fk(
        "anatomy/gait2392_thelen2003muscle.osim",
        "gait2392",
        &["knee_angle_r", "knee_angle_l"],
        -1.0,
    );
}

#[test]
fn marker_offsets_are_copied_from_the_file() {
    let Some((fig, _, _)) = import("opensim_gait2354/subject01_simbody.osim") else {
        return;
    };
    let Some(p) = crate::common::data("opensim_gait2354/subject01_simbody.osim") else {
        return;
    };
    let text = std::fs::read_to_string(p).unwrap();
    // Every <location> in the MarkerSet, in order, equals the imported offset.
    let set = &text[text.find("<MarkerSet").unwrap()..];
    let locations: Vec<Vec<f64>> = set
        .split("<location>")
        .skip(1)
        .map(|s| {
            s[..s.find("</location>").unwrap()]
                .split_whitespace()
                .map(|v| v.parse().unwrap())
                .collect()
        })
        .collect();
    assert_eq!(locations.len(), fig.markers().len());
    for (m, loc) in fig.markers().iter().zip(&locations) {
        assert_eq!(m.offset.as_slice(), loc.as_slice(), "{}", m.name);
    }
    let rasis = &fig.markers()[fig.marker_id("R.ASIS").unwrap().index()];
    assert_eq!(fig.links()[rasis.link.index()].name, "pelvis");
}

fn motion_value(fig: &Figure, sets: &[(&str, f64)], motion: &str) -> f64 {
    let q = q_with(fig, &vec![0.5; fig.nq()], sets);
    let mut q = q;
    for (c, v) in fig.coordinates().iter().zip(q.iter_mut()) {
        if !sets.iter().any(|(n, _)| *n == c.name) {
            *v = c.default;
        }
    }
    let mut data = fig.data();
    forward_kinematics(fig, &mut data, &q);
    data.motion_values()[fig.motion_id(motion).unwrap().index()]
}

#[test]
fn rajagopal_knee_rotates_14_9_degrees_at_90_degrees_flexion() {
    let Some((fig, _, _)) = import("anatomy/Rajagopal2016.osim") else {
        return;
    };
    let r = motion_value(
        &fig,
        &[("knee_angle_r", 90f64.to_radians())],
        "walker_knee_r_rotation3",
    )
    .to_degrees();
    let a = motion_value(
        &fig,
        &[("knee_angle_r", 90f64.to_radians())],
        "walker_knee_r_rotation2",
    )
    .to_degrees();
    println!("Rajagopal knee at 90°: axial rotation {r:.4}°, adduction {a:.4}°");
    assert!((r - 14.9).abs() < 0.05, "{r}");
    // anatomy.md Table K2: 0.654° adduction at 90°.
    assert!((a - 0.654).abs() < 0.001, "{a}");
}

#[test]
fn gait2392_knee_translations_match_anatomy_table_1_4() {
    let Some((fig, _, _)) = import("anatomy/gait2392_thelen2003muscle.osim") else {
        return;
    };
    // anatomy.md §1.4, tx to 0.01 mm and ty to 0.1 mm as printed.
    let deg: [f64; 10] = [
        10.0, 0.0, -15.0, -30.0, -45.0, -60.0, -75.0, -90.0, -105.0, -120.0,
    ];
    let tx = [
        -5.18, -4.50, -2.07, 0.76, 2.73, 4.10, 4.32, 3.26, 0.81, -3.20,
    ];
    let ty = [
        -395.2, -395.8, -397.1, -399.0, -401.9, -405.5, -409.6, -414.0, -418.4, -422.6,
    ];
    let mut worst: (f64, f64) = (0.0, 0.0);
    for i in 0..deg.len() {
        let sets = [("knee_angle_r", deg[i].to_radians())];
        let x = motion_value(&fig, &sets, "knee_r_translation1") * 1e3;
        let y = motion_value(&fig, &sets, "knee_r_translation2") * 1e3;
        worst = (
            worst.0.max((x - tx[i]).abs()),
            worst.1.max((y - ty[i]).abs()),
        );
        assert!(
            (x - tx[i]).abs() <= 0.005 + 1e-9,
            "tx at {}°: {x} vs {}",
            deg[i],
            tx[i]
        );
        assert!(
            (y - ty[i]).abs() <= 0.05 + 1e-9,
            "ty at {}°: {y} vs {}",
            deg[i],
            ty[i]
        );
    }
    println!(
        "gait2392 knee vs anatomy.md §1.4: max |Δtx| {:.4} mm, max |Δty| {:.4} mm",
        worst.0, worst.1
    );
}

#[test]
fn jacobians_of_imported_models_match_finite_differences() {
    for rel in [
        "opensim_gait2354/subject01_simbody.osim",
        "anatomy/Rajagopal2016.osim",
        "anatomy/gait2392_thelen2003muscle.osim",
        "opensim_gait2354/opensim_core_ik_test/subject01_simbody.osim",
    ] {
        let Some((fig, _, _)) = import(rel) else {
            return;
        };
        // gait2392 has no markers: add one per link to test it.
        let fig = if fig.markers().is_empty() {
            with_markers(rel)
        } else {
            fig
        };
        let mut runner = proptest::test_runner::TestRunner::new(ProptestConfig {
            cases: 24,
            failure_persistence: None,
            ..ProptestConfig::default()
        });
        runner
            .run(&proptest::collection::vec(0.0f64..1.0, fig.nq()), |u| {
                let q = crate::kinematics::sample(&fig, &u);
                prop_assert!(
                    crate::kinematics::check_jacobian(&fig, &q).is_ok(),
                    "{}",
                    crate::kinematics::check_jacobian(&fig, &q).unwrap_err()
                );
                Ok(())
            })
            .unwrap_or_else(|e| panic!("{rel}: {e}"));
        println!(
            "{rel}: Jacobian = finite differences at 24 random configurations ({} coordinates, {} markers)",
            fig.nq(),
            fig.markers().len()
        );
    }
}

/// The model with one marker at (0.05, −0.1, 0.03) on every link.
fn with_markers(rel: &str) -> Figure {
    let (mut file, _) = read_osim(&crate::common::data(rel).unwrap()).unwrap();
    let links: Vec<String> = file.links.iter().map(|l| l.name.clone()).collect();
    for l in links {
        file.markers.push(anatomik::model::MarkerSection {
            name: format!("{l}_m"),
            link: l,
            offset: [0.05, -0.1, 0.03],
            fixed: false,
        });
    }
    file.build(rel).unwrap().0
}

#[test]
fn import_reports_list_constraints_by_name() {
    let Some((_, _, raj)) = import("anatomy/Rajagopal2016.osim") else {
        return;
    };
    // Issue #16: the patella couplers are imported (coupled coordinates), not reported.
    assert!(raj.is_exact(), "{:#?}", raj.unsupported);
    assert!(!raj.mentions("CoordinateCouplerConstraint"));
    assert!(raj.mentions("ForceSet"));
    for (rel, n) in [
        ("opensim_gait2354/subject01_simbody.osim", 54),
        (
            "opensim_gait2354/opensim_core_ik_test/subject01_simbody.osim",
            54,
        ),
        ("anatomy/gait2392_thelen2003muscle.osim", 92),
    ] {
        let Some((_, _, r)) = import(rel) else { return };
        assert!(r.is_exact(), "{rel}: {:#?}", r.unsupported);
        assert_eq!(
            r.warnings,
            vec![anatomik::io::ImportNote {
                element: "ForceSet".into(),
                message: format!("{n} forces (muscles, actuators, …) ignored"),
            }],
            "{rel}"
        );
    }
    for (rel, r) in [("Rajagopal2016", &raj)] {
        println!("{rel} report:");
        for l in r.lines() {
            println!("  {l}");
        }
    }
}

#[test]
fn opensim3_subject01_matches_the_opensim4_model_at_the_default_pose() {
    let Some((f4, m4, _)) = import("opensim_gait2354/subject01_simbody.osim") else {
        return;
    };
    let Some((f3, m3, _)) = import("opensim_gait2354/opensim_core_ik_test/subject01_simbody.osim")
    else {
        return;
    };
    // The joints are the same scaled joints: the link sections are equal except for one
    // coordinate default (pelvis_ty: 1.015 m in 4.x, 0 in 3.x).
    assert_eq!(m3.links.len(), m4.links.len());
    let mut differing_defaults = Vec::new();
    for (a, b) in m3.links.iter().zip(&m4.links) {
        let mut b = b.clone();
        for (ca, cb) in a
            .joint
            .coordinates
            .iter()
            .zip(b.joint.coordinates.iter_mut())
        {
            if ca.default != cb.default {
                differing_defaults.push((cb.name.clone(), ca.default, cb.default));
                cb.default = ca.default;
            }
        }
        assert_eq!(a, &b);
    }
    assert_eq!(
        differing_defaults,
        vec![("pelvis_ty".to_string(), None, Some(1.015))]
    );
    // Same q (the 4.x default pose): every link pose agrees; the markers do not.
    let q = f4.default_q();
    let (mut d3, mut d4) = (f3.data(), f4.data());
    forward_kinematics(&f3, &mut d3, q.as_slice());
    forward_kinematics(&f4, &mut d4, q.as_slice());
    let mut link_err = 0.0f64;
    for (i, l) in f4.links().iter().enumerate() {
        let a = d4.world_from_link(anatomik::model::LinkId(i as u32));
        let b = d3.world_from_link(f3.link_id(&l.name).unwrap());
        link_err = link_err
            .max((a.translation.vector - b.translation.vector).amax())
            .max(
                (a.rotation.to_rotation_matrix().matrix()
                    - b.rotation.to_rotation_matrix().matrix())
                .amax(),
            );
    }
    assert!(link_err < 1e-9, "{link_err}");
    let mut diffs: Vec<(String, f64)> = f4
        .markers()
        .iter()
        .enumerate()
        .map(|(k, m)| {
            let id = f3.marker_id(&m.name).unwrap();
            (m.name.clone(), (d4.markers()[k] - d3.marker(id)).norm())
        })
        .collect();
    diffs.sort_by(|a, b| b.1.total_cmp(&a.1));
    let rms = (diffs.iter().map(|d| d.1 * d.1).sum::<f64>() / diffs.len() as f64).sqrt();
    println!(
        "3.x vs 4.x subject01 at the 4.x default pose: link poses within {link_err:.2e}; markers differ, RMS {:.1} mm, largest {} {:.1} mm, smallest {} {:.1} mm",
        rms * 1e3,
        diffs[0].0,
        diffs[0].1 * 1e3,
        diffs[diffs.len() - 1].0,
        diffs[diffs.len() - 1].1 * 1e3
    );
    // The marker sets were placed separately (README: a 12.1 mm RMS offset on the synthetic
    // trial); every marker differs, by 0.56 mm (R.Heel) to 37.5 mm (Top.Head).
    assert!(diffs.iter().all(|d| d.1 > 1e-4), "{diffs:?}");
}

// ---------------------------------------------------------------------------------------------
// Errors: one malformed example each, naming file, element and line.

pub const PENDULUM: &str = r#"<OpenSimDocument Version="40000"><Model name="pendulum">
  <BodySet><objects><Body name="arm"/></objects></BodySet>
  <JointSet><objects>
    <CustomJoint name="shoulder">
      <socket_parent_frame>ground_offset</socket_parent_frame>
      <socket_child_frame>arm_offset</socket_child_frame>
      <coordinates><Coordinate name="q"><range>-1 1</range></Coordinate></coordinates>
      <frames>
        <PhysicalOffsetFrame name="ground_offset"><socket_parent>/ground</socket_parent>
          <translation>0 1 0</translation><orientation>0 0 0</orientation></PhysicalOffsetFrame>
        <PhysicalOffsetFrame name="arm_offset"><socket_parent>/bodyset/arm</socket_parent>
          <translation>0 0.5 0</translation><orientation>0 0 0</orientation></PhysicalOffsetFrame>
      </frames>
      <SpatialTransform>
        <TransformAxis name="rotation1"><coordinates>q</coordinates><axis>0 0 1</axis>
          <LinearFunction name="function"><coefficients> 1 0</coefficients></LinearFunction>
        </TransformAxis>
        <TransformAxis name="translation1"><coordinates>q</coordinates><axis>1 0 0</axis>
          <SimmSpline name="function"><x>-1 0 1</x><y>-0.01 0 0.02</y></SimmSpline>
        </TransformAxis>
      </SpatialTransform>
    </CustomJoint>
  </objects></JointSet>
  <MarkerSet><objects><Marker name="tip"><socket_parent_frame>/bodyset/arm</socket_parent_frame>
    <location>0 -0.5 0</location></Marker></objects></MarkerSet>
</Model></OpenSimDocument>"#;

#[test]
fn the_error_test_model_itself_imports() {
    let (file, report) = parse_osim(PENDULUM, "pendulum.osim").unwrap();
    assert!(report.is_exact());
    let (fig, w) = file.build("pendulum.osim").unwrap();
    assert!(w.is_empty(), "{w:?}");
    assert!(crate::kinematics::check_jacobian(&fig, &[0.3]).is_ok());
}

#[test]
fn missing_body_is_named_with_file_element_and_line() {
    let text = PENDULUM.replace(
        "/bodyset/arm</socket_parent>",
        "/bodyset/forearm</socket_parent>",
    );
    let e = parse_osim(&text, "pendulum.osim").unwrap_err();
    assert!(
        matches!(&e, OsimError::MissingBody { body, .. } if body == "forearm"),
        "{e}"
    );
    let msg = e.to_string();
    assert!(msg.starts_with("pendulum.osim:11: "), "{msg}");
    assert!(
        msg.contains("frame \"arm_offset\"") && msg.contains("forearm"),
        "{msg}"
    );
}

#[test]
fn unknown_function_is_named_with_file_element_and_line() {
    let text = PENDULUM
        .replace(
            "<SimmSpline name=\"function\">",
            "<GCVSpline name=\"function\">",
        )
        .replace("</SimmSpline>", "</GCVSpline>");
    let e = parse_osim(&text, "pendulum.osim").unwrap_err();
    assert!(
        matches!(&e, OsimError::UnknownFunction { function, .. } if function == "GCVSpline"),
        "{e}"
    );
    let msg = e.to_string();
    assert!(msg.starts_with("pendulum.osim:19: "), "{msg}");
    assert!(
        msg.contains("joint \"shoulder\" › TransformAxis \"translation1\""),
        "{msg}"
    );
}

#[test]
fn bad_number_is_named_with_file_element_and_line() {
    let text = PENDULUM.replace(
        "<translation>0 0.5 0</translation>",
        "<translation>0 0.5x 0</translation>",
    );
    let e = parse_osim(&text, "pendulum.osim").unwrap_err();
    assert!(matches!(&e, OsimError::BadNumber { .. }), "{e}");
    let msg = e.to_string();
    assert!(msg.starts_with("pendulum.osim:12: "), "{msg}");
    assert!(
        msg.contains("frame \"arm_offset\" › translation") && msg.contains("0 0.5x 0"),
        "{msg}"
    );
}

#[test]
fn other_errors_name_file_and_element() {
    // Not XML, not a model, a reversed 3.x joint, two coordinates on one axis (reported).
    let e = parse_osim("<OpenSimDocument><Model>", "x.osim").unwrap_err();
    assert!(matches!(e, OsimError::Xml { line: 1, .. }), "{e}");
    let e = parse_osim("<OpenSimDocument><Tool/></OpenSimDocument>", "x.osim").unwrap_err();
    assert!(matches!(e, OsimError::NotAModel { .. }), "{e}");
    let text = PENDULUM.replace("CustomJoint", "EllipsoidJoint");
    let e = parse_osim(&text, "x.osim").unwrap_err();
    assert!(
        matches!(&e, OsimError::UnsupportedJoint { kind, .. } if kind == "EllipsoidJoint"),
        "{e}"
    );
    let text = PENDULUM.replace(
        "<coordinates>q</coordinates><axis>1 0 0</axis>",
        "<coordinates>q q</coordinates><axis>1 0 0</axis>",
    );
    let (_, r) = parse_osim(&text, "x.osim").unwrap();
    assert!(!r.is_exact());
    assert!(r.unsupported[0].element.contains("translation1"), "{r:?}");
}

#[test]
fn constant_axes_fold_into_the_frames_exactly() {
    // A constant rotation between two rotations and a constant translation: the figure must
    // equal the hand-composed transform.
    let text = PENDULUM.replace(
        r#"<TransformAxis name="translation1"><coordinates>q</coordinates><axis>1 0 0</axis>
          <SimmSpline name="function"><x>-1 0 1</x><y>-0.01 0 0.02</y></SimmSpline>
        </TransformAxis>"#,
        r#"<TransformAxis name="rotation2"><coordinates></coordinates><axis>1 0 0</axis>
          <Constant name="function"><value>0.4</value></Constant></TransformAxis>
        <TransformAxis name="rotation3"><coordinates>q</coordinates><axis>0 1 0</axis>
          <PolynomialFunction name="function"><coefficients>0.5 -0.2 0.1</coefficients></PolynomialFunction></TransformAxis>
        <TransformAxis name="translation2"><coordinates></coordinates><axis>0 1 0</axis>
          <MultiplierFunction name="function"><function><Constant><value>0.03</value></Constant></function><scale>2</scale></MultiplierFunction></TransformAxis>"#,
    );
    let (file, _) = parse_osim(&text, "x.osim").unwrap();
    let (fig, _) = file.build("x.osim").unwrap();
    for q in [-0.7, 0.0, 0.45] {
        let mut d = fig.data();
        forward_kinematics(&fig, &mut d, &[q]);
        let f3 = 0.5 * q * q - 0.2 * q + 0.1;
        let x = Iso::translation(0.0, 1.0, 0.0)
            * Iso::translation(0.0, 0.06, 0.0)
            * Iso::from_parts(
                Translation3::identity(),
                rot(Vector3::z(), q) * rot(Vector3::x(), 0.4) * rot(Vector3::y(), f3),
            )
            * Iso::translation(0.0, 0.5, 0.0).inverse();
        let tip = x * Point3::new(0.0, -0.5, 0.0);
        assert!((d.markers()[0] - tip.coords).amax() < 1e-14, "{q}");
        assert!(crate::kinematics::check_jacobian(&fig, &[q]).is_ok());
    }
}

// ---------------------------------------------------------------------------------------------
// Malformed real files: truncations and byte flips give Ok or Err, never a panic.

fn no_panic(bytes: &[u8]) {
    let text = String::from_utf8_lossy(bytes);
    if let Ok((file, _)) = parse_osim(&text, "mutant.osim") {
        let _ = file.build("mutant.osim");
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, .. ProptestConfig::default() })]
    #[test]
    fn truncated_or_mutated_real_files_never_panic(
        which in 0usize..3,
        cut in 0.0f64..1.0,
        flips in proptest::collection::vec((0.0f64..1.0, any::<u8>()), 1..6),
    ) {
        let rel = ["opensim_gait2354/subject01_simbody.osim",
                   "opensim_gait2354/opensim_core_ik_test/subject01_simbody.osim",
                   "anatomy/Rajagopal2016.osim"][which];
        let Some(p) = crate::common::data(rel) else { return Ok(()) };
        let bytes = std::fs::read(p).unwrap();
        for b in crate::common::truncated_and_mutated(&bytes, cut, &flips) {
            no_panic(&b);
        }
    }

    #[test]
    fn token_mutations_of_the_test_model_never_panic(
        at in 0usize..2000, len in 0usize..40, junk in "[<>/ a-zA-Z0-9.\"=-]{0,12}",
    ) {
        let s = PENDULUM;
        let a = at.min(s.len());
        let b = (a + len).min(s.len());
        if s.is_char_boundary(a) && s.is_char_boundary(b) {
            let t = format!("{}{}{}", &s[..a], junk, &s[b..]);
            no_panic(t.as_bytes());
        }
    }
}

#[test]
fn free_joint_is_translation_then_body_fixed_xyz_and_ground_markers_are_reported() {
    let coords: String = ["rx", "ry", "rz", "tx", "ty", "tz"]
        .iter()
        .map(|c| format!("<Coordinate name=\"{c}\"/>"))
        .collect();
    let start = PENDULUM.find("<SpatialTransform>").unwrap();
    let end = PENDULUM.find("</SpatialTransform>").unwrap() + "</SpatialTransform>".len();
    let text = format!("{}{}", &PENDULUM[..start], &PENDULUM[end..])
        .replace("CustomJoint", "FreeJoint")
        .replace("<Coordinate name=\"q\"><range>-1 1</range></Coordinate>", &coords)
        .replace(
            "</objects></MarkerSet>",
            "<Marker name=\"lab\"><socket_parent_frame>/ground</socket_parent_frame></Marker></objects></MarkerSet>",
        );
    let (file, report) = parse_osim(&text, "free.osim").unwrap();
    assert!(report.is_exact());
    assert!(
        report
            .warnings
            .iter()
            .any(|n| n.message.contains("markers on the ground ignored")
                && n.message.contains("lab")),
        "{report:?}"
    );
    let (fig, _) = file.build("free.osim").unwrap();
    assert_eq!(fig.markers().len(), 1);
    let q = [0.3, -0.5, 1.1, 0.2, -0.1, 0.4];
    let mut d = fig.data();
    forward_kinematics(&fig, &mut d, &q);
    let x = Iso::translation(0.0, 1.0, 0.0)
        * Iso::from_parts(
            Translation3::new(q[3], q[4], q[5]),
            rot(Vector3::x(), q[0]) * rot(Vector3::y(), q[1]) * rot(Vector3::z(), q[2]),
        )
        * Iso::translation(0.0, 0.5, 0.0).inverse();
    let tip = x * Point3::new(0.0, -0.5, 0.0);
    assert!((d.markers()[0] - tip.coords).amax() < 1e-14);
    assert!(crate::kinematics::check_jacobian(&fig, &q).is_ok());
}
