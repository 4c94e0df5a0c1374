//! Model oracles: built-in models, the helical knee against its coupling form, the paper's
//! numbers, and one test per kind of invalid model file.

use anatomik::kinematics::{forward_kinematics, secondary_values};
use anatomik::math::DEG;
use anatomik::model::builtin::derive::{
    KNEE_MAX_DEG, KNEE_STEP_DEG, Variant, model_file, model_text,
};
use anatomik::model::{Figure, ModelError, ModelFile, builtin_source};

#[test]
fn builtin_model_files_are_up_to_date_with_their_generator() {
    for (variant, file) in Variant::BUILTIN {
        let name = file.trim_end_matches(".toml");
        assert_eq!(
            builtin_source(name).unwrap(),
            model_text(variant),
            "datasets/models/{name}.toml is stale: run `cargo run --example derive_builtin_models`"
        );
    }
}

#[test]
fn builtin_models_load_without_warnings_and_share_links_and_markers() {
    // The lower-body pair (the built-in models before issue #12) and the whole-body pair.
    for (anatomical, hinge, nq) in [
        ("anatomical-lower", "hinge-lower", 20),
        ("anatomical", "hinge", 40),
    ] {
        models_share_links_and_markers(anatomical, hinge, nq);
    }
}

fn models_share_links_and_markers(anatomical: &str, hinge: &str, nq: usize) {
    let (a, wa) = Figure::builtin_with_warnings(anatomical).unwrap();
    let (h, wh) = Figure::builtin_with_warnings(hinge).unwrap();
    assert!(wa.is_empty() && wh.is_empty(), "{wa:?} {wh:?}");
    let names = |f: &Figure| f.links().iter().map(|l| l.name.clone()).collect::<Vec<_>>();
    assert_eq!(names(&a), names(&h));
    for l in [
        "pelvis",
        "femur_r",
        "tibia_r",
        "talus_r",
        "calcaneus_r",
        "toes_r",
        "femur_l",
        "toes_l",
    ] {
        a.link_id(l).unwrap();
    }
    let markers = |f: &Figure| {
        f.markers()
            .iter()
            .map(|m| (m.name.clone(), m.link, m.offset))
            .collect::<Vec<_>>()
    };
    assert_eq!(markers(&a), markers(&h));
    for m in [
        "LASI", "RASI", "LPSI", "RPSI", "LTHI", "LKNE", "LTIB", "LANK", "LHEE", "LTOE", "RTHI",
        "RKNE", "RTIB", "RANK", "RHEE", "RTOE",
    ] {
        a.marker_id(m).unwrap();
    }
    // Same primary coordinates: the models differ in their joints only, except at the
    // shoulder, a rotation vector in the anatomical model (its readout names the hinge's
    // flexion, adduction and rotation).
    let coords = |f: &Figure| {
        f.coordinates()
            .iter()
            .map(|c| c.name.clone())
            .filter(|n| !n.starts_with("shoulder_"))
            .collect::<Vec<_>>()
    };
    assert_eq!(coords(&a), coords(&h));
    assert_eq!(a.nq(), nq);
    assert_eq!(h.nq(), nq);
}

fn pose_with(fig: &Figure, sets: &[(&str, f64)]) -> (anatomik::kinematics::FigureData, Vec<f64>) {
    let mut q: Vec<f64> = fig.default_q().iter().copied().collect();
    for (n, v) in sets {
        q[fig.coordinate_id(n).unwrap().index()] = *v;
    }
    let mut data = fig.data();
    forward_kinematics(fig, &mut data, &q);
    (data, q)
}

fn secondary(fig: &Figure, sets: &[(&str, f64)]) -> std::collections::HashMap<String, f64> {
    let (data, _) = pose_with(fig, sets);
    secondary_values(fig, &data)
        .into_iter()
        .map(|s| (s.name, s.value))
        .collect()
}

#[test]
fn anatomical_knee_at_90_degrees_rotates_15_degrees_and_hinge_does_not() {
    let a = Figure::builtin("anatomical").unwrap();
    let h = Figure::builtin("hinge").unwrap();
    for side in ["r", "l"] {
        let set = [(format!("knee_flexion_{side}"), 90.0 * DEG)];
        let set: Vec<(&str, f64)> = set.iter().map(|(n, v)| (n.as_str(), *v)).collect();
        let sa = secondary(&a, &set);
        let rot = sa[&format!("knee_rotation_{side}")] / DEG;
        assert!(
            (rot - 15.0).abs() <= 1.5,
            "anatomical knee_rotation_{side} at 90° = {rot}°"
        );
        // Walker's own value at 90°: 14.88°.
        assert!((rot - 14.884).abs() < 0.01, "{rot}");
        let sh = secondary(&h, &set);
        assert!(sh[&format!("knee_rotation_{side}")].abs() < 1e-12);
        assert!(sh[&format!("knee_adduction_{side}")].abs() < 1e-12);
    }
}

#[test]
fn helical_knee_equals_coupling_knee_at_every_knot() {
    let a = model_file(Variant::AnatomicalLower).build("a").unwrap().0;
    let c = model_file(Variant::AnatomicalCouplingKnee)
        .build("c")
        .unwrap()
        .0;
    let n = (KNEE_MAX_DEG / KNEE_STEP_DEG) as usize;
    for side in ["r", "l"] {
        let coord = format!("knee_flexion_{side}");
        let tibia = a.link_id(&format!("tibia_{side}")).unwrap();
        for k in 0..=n {
            let q = k as f64 * KNEE_STEP_DEG * DEG;
            let (da, _) = pose_with(&a, &[(&coord, q)]);
            let (dc, _) = pose_with(&c, &[(&coord, q)]);
            for (ma, mc) in da.markers().iter().zip(dc.markers()) {
                assert!(
                    (ma - mc).norm() <= 1e-9,
                    "knot {k}: markers differ by {} m",
                    (ma - mc).norm()
                );
            }
            let ta = da.world_from_link(tibia);
            let tc = dc.world_from_link(tibia);
            assert!((ta.translation.vector - tc.translation.vector).norm() <= 1e-9);
            assert!(ta.rotation.angle_to(&tc.rotation) <= 1e-9);
            // The readout of the helical knee reproduces the coupled motion values at knots.
            let sa = secondary(&a, &[(&coord, q)]);
            let sc = secondary(&c, &[(&coord, q)]);
            for name in ["adduction", "rotation", "anterior", "superior"] {
                let key = format!("knee_{name}_{side}");
                assert!(
                    (sa[&key] - sc[&key]).abs() < 1e-9,
                    "{key} at knot {k}: {} vs {}",
                    sa[&key],
                    sc[&key]
                );
            }
        }
    }
}

/// Largest difference between the helical and coupling knees between knots, for
/// docs/model.md: run with `cargo test --test integration knee_between_knots -- --nocapture`.
#[test]
fn knee_between_knots_difference_is_small() {
    let a = model_file(Variant::AnatomicalLower).build("a").unwrap().0;
    let c = model_file(Variant::AnatomicalCouplingKnee)
        .build("c")
        .unwrap()
        .0;
    let tibia = a.link_id("tibia_r").unwrap();
    let ank = a.marker_id("RANK").unwrap();
    let (mut worst_deg, mut worst_mm, mut at) = (0.0f64, 0.0f64, 0.0);
    for i in 0..=1200 {
        let q = i as f64 * 0.1 * DEG;
        let (da, _) = pose_with(&a, &[("knee_flexion_r", q)]);
        let (dc, _) = pose_with(&c, &[("knee_flexion_r", q)]);
        let ang = da
            .world_from_link(tibia)
            .rotation
            .angle_to(&dc.world_from_link(tibia).rotation)
            / DEG;
        let mm = (da.marker(ank) - dc.marker(ank)).norm() * 1e3;
        if mm > worst_mm {
            at = q / DEG;
        }
        worst_deg = worst_deg.max(ang);
        worst_mm = worst_mm.max(mm);
    }
    println!(
        "helical vs coupling knee between knots: max {worst_deg:.4}° orientation, max {worst_mm:.4} mm at the ankle marker (at {at:.1}° flexion)"
    );
    // anatomy.md §1.5: ≤ 0.027° and ≤ 0.11 mm at 400 mm distal.
    assert!(
        worst_deg < 0.03 && worst_mm < 0.15,
        "{worst_deg}° {worst_mm} mm"
    );
}

#[test]
fn anatomical_axes_are_inclined_as_table_1() {
    let a = Figure::builtin("anatomical").unwrap();
    let axis = |motion: &str| match &a.motions()[a.motion_id(motion).unwrap().index()].kind {
        anatomik::model::MotionKind::Scalar {
            geometry: anatomik::model::Geometry::Rotation(s),
            ..
        } => s.axis.into_inner(),
        _ => panic!("{motion} is not a rotation"),
    };
    let deg = |v: f64| v.to_degrees();
    let ankle = axis("ankle_angle_r");
    assert!((deg((-ankle.y).asin()) - 10.0).abs() < 1e-9, "frontal tilt");
    assert!(
        (deg((-ankle.x).atan2(ankle.z)) - 25.0).abs() < 1e-9,
        "transverse"
    );
    let sub = axis("subtalar_angle_r");
    assert!((deg(sub.y.asin()) - 42.0).abs() < 1e-9);
    assert!((deg((-sub.z).atan2(sub.x)) - 16.0).abs() < 1e-9);
    let mtp = axis("mtp_angle_r");
    let from_ml = deg((-mtp.x).atan2(mtp.z));
    assert!((17.0..=36.0).contains(&from_ml), "{from_ml}");
    // Left side mirrors: same clinical sign.
    let ankle_l = axis("ankle_angle_l");
    assert!((ankle_l - nalgebra::Vector3::new(-ankle.x, -ankle.y, ankle.z)).norm() < 1e-12);
    // Knee flexion axis migrates: first vs last helical step.
    let knee = match &a.motions()[a.motion_id("knee_flexion_r").unwrap().index()].kind {
        anatomik::model::MotionKind::Scalar {
            geometry: anatomik::model::Geometry::Helical(t),
            ..
        } => t.clone(),
        _ => panic!(),
    };
    let first = knee.steps()[0].screw.axis;
    let last = knee.steps().last().unwrap().screw.axis;
    let moved = deg(first.dot(&last).acos());
    assert!(
        (15.0..25.0).contains(&moved),
        "knee axis migrates {moved}° (anatomy.md: 19.9°)"
    );
}

// ---- invalid model files: one test each -------------------------------------------------

const MINIMAL: &str = r#"
[figure]
name = "t"
[[link]]
name = "a"
[link.joint]
name = "ja"
[[link.joint.coordinate]]
name = "qa"
range = [0, 60]
[[link.joint.motion]]
rotation = { axis = [0, 0, 1] }
coordinate = "qa"
[[link]]
name = "b"
parent = "a"
[link.joint]
name = "jb"
frame = { translation = [0, -0.4, 0] }
[[link.joint.coordinate]]
name = "qb"
range = [0, 10]
[[link.joint.motion]]
helical = { knots = [0, 5, 10], steps = [ { axis = [0, 0, 1], point = [0, 0, 0], angle = 5 }, { axis = [0, 0, 1], point = [0, 0, 0], angle = 5 } ] }
coordinate = "qb"
[[marker]]
name = "m"
link = "b"
offset = [0, -0.1, 0]
"#;

fn build(text: &str) -> Result<(Figure, Vec<anatomik::model::ModelWarning>), ModelError> {
    ModelFile::parse(text, "test.toml")?.build("test.toml")
}

fn err(text: &str) -> (ModelError, String) {
    let e = build(text).expect_err("must be rejected");
    let msg = e.to_string();
    assert!(
        msg.starts_with("test.toml: "),
        "message names the file: {msg}"
    );
    (e, msg)
}

#[test]
fn minimal_model_is_valid() {
    let (f, w) = build(MINIMAL).unwrap();
    assert!(w.is_empty());
    assert_eq!(f.nq(), 2);
}

/// Issue #10: the range policy (`clamped`) and the lab frame are model data: read from the
/// TOML, kept by a round trip, and what the solver bounds follow.
#[test]
fn issue_0010_range_policy_and_lab_frame_are_model_data() {
    use anatomik::model::LabFrame;
    let (f, _) = build(MINIMAL).unwrap();
    assert_eq!(f.lab_frame(), LabFrame::YUp);
    assert!(f.coordinates().iter().all(|c| c.clamped));
    assert_eq!(
        (f.bounds().0[0], f.bounds().1[0]),
        (0.0, 60f64.to_radians())
    );
    let text = MINIMAL
        .replace("name = \"t\"", "name = \"t\"\nlab_frame = \"as-recorded\"")
        .replace("range = [0, 60]", "range = [0, 60]\nclamped = false");
    let file = ModelFile::parse(&text, "test.toml").unwrap();
    let (g, _) = file.build("test.toml").unwrap();
    assert_eq!(g.lab_frame(), LabFrame::AsRecorded);
    let qa = &g.coordinates()[0];
    assert_eq!((qa.clamped, qa.range), (false, (0.0, 60f64.to_radians())));
    assert_eq!(qa.bounds(), (f64::NEG_INFINITY, f64::INFINITY));
    let (lo, hi) = g.bounds();
    assert_eq!((lo[0], hi[0]), (f64::NEG_INFINITY, f64::INFINITY));
    assert_eq!((lo[1], hi[1]), (0.0, 10f64.to_radians()));
    let back = ModelFile::parse(&file.to_toml(), "round-trip.toml").unwrap();
    assert_eq!(back, file);
    assert!(file.to_toml().contains("lab_frame = \"as-recorded\""));
    let bad = MINIMAL.replace("name = \"t\"", "name = \"t\"\nlab_frame = \"z-up\"");
    let e = ModelFile::parse(&bad, "test.toml").unwrap_err().to_string();
    assert!(e.contains("test.toml") && e.contains("lab_frame"), "{e}");
}

#[test]
fn rejects_unknown_parent() {
    let (e, msg) = err(&MINIMAL.replace("parent = \"a\"", "parent = \"nosuch\""));
    assert!(matches!(e, ModelError::UnknownParent { .. }), "{msg}");
    assert!(msg.contains("\"b\"") && msg.contains("\"nosuch\""), "{msg}");
}

#[test]
fn rejects_cycles() {
    let text = MINIMAL.replacen(
        "name = \"a\"\n[link.joint]",
        "name = \"a\"\nparent = \"b\"\n[link.joint]",
        1,
    );
    let (e, msg) = err(&text);
    assert!(matches!(e, ModelError::Cycle { .. }), "{msg}");
    assert!(
        msg.contains("a → b → a") || msg.contains("b → a → b"),
        "{msg}"
    );
}

#[test]
fn rejects_duplicate_link_names() {
    let (e, msg) = err(&MINIMAL.replace("name = \"b\"\nparent", "name = \"a\"\nparent"));
    assert!(
        matches!(e, ModelError::DuplicateName { kind: "link", .. }),
        "{msg}"
    );
}

#[test]
fn rejects_duplicate_coordinate_names() {
    let (e, msg) = err(&MINIMAL
        .replace("name = \"qb\"", "name = \"qa\"")
        .replace("coordinate = \"qb\"", "coordinate = \"qa\""));
    assert!(
        matches!(
            e,
            ModelError::DuplicateName {
                kind: "coordinate",
                ..
            }
        ),
        "{msg}"
    );
}

#[test]
fn rejects_duplicate_marker_names() {
    let text = format!("{MINIMAL}\n[[marker]]\nname = \"m\"\nlink = \"a\"\noffset = [0, 0, 0]\n");
    let (e, msg) = err(&text);
    assert!(
        matches!(e, ModelError::DuplicateName { kind: "marker", .. }),
        "{msg}"
    );
}

#[test]
fn rejects_zero_axes() {
    let (e, msg) = err(&MINIMAL.replace(
        "rotation = { axis = [0, 0, 1] }",
        "rotation = { axis = [0, 0, 0] }",
    ));
    assert!(matches!(e, ModelError::ZeroAxis { .. }), "{msg}");
    assert!(msg.contains("motion \"qa\""), "names the element: {msg}");
}

#[test]
fn normalises_non_unit_axes_with_a_warning() {
    let (f, w) = build(&MINIMAL.replace(
        "rotation = { axis = [0, 0, 1] }",
        "rotation = { axis = [0, 0, 2] }",
    ))
    .unwrap();
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(w[0].message.contains("normalised"), "{}", w[0]);
    match &f.motions()[0].kind {
        anatomik::model::MotionKind::Scalar {
            geometry: anatomik::model::Geometry::Rotation(s),
            ..
        } => {
            assert!((s.axis.norm() - 1.0).abs() < 1e-15)
        }
        _ => panic!(),
    }
}

#[test]
fn rejects_non_increasing_knots() {
    let (e, msg) = err(&MINIMAL.replace("knots = [0, 5, 10]", "knots = [0, 5, 5]"));
    assert!(matches!(e, ModelError::BadKnots { .. }), "{msg}");
    assert!(msg.contains("increase strictly"), "{msg}");
}

#[test]
fn rejects_non_increasing_spline_knots() {
    let text = MINIMAL.replace(
        "[[marker]]",
        "[[link.joint.motion]]\nname = \"c\"\ntranslation = { axis = [1, 0, 0] }\ncoordinate = \"qb\"\ncoupling = { spline = { x = [0, 4, 3], y = [0, 1, 2] } }\n[[marker]]",
    );
    let (e, msg) = err(&text);
    assert!(matches!(e, ModelError::BadKnots { .. }), "{msg}");
}

#[test]
fn rejects_a_range_outside_the_table() {
    let (e, msg) = err(&MINIMAL.replace("range = [0, 10]", "range = [0, 12]"));
    assert!(matches!(e, ModelError::RangeOutsideTable { .. }), "{msg}");
    assert!(msg.contains("[0, 12]") && msg.contains("[0, 10]"), "{msg}");
}

#[test]
fn rejects_rotation_matrices_with_det_not_one() {
    let text = MINIMAL.replace(
        "frame = { translation = [0, -0.4, 0] }",
        "frame = { translation = [0, -0.4, 0], rotation = [[1, 0, 0], [0, 1, 0], [0, 0, -1]] }",
    );
    let (e, msg) = err(&text);
    assert!(
        matches!(e, ModelError::NotARotation { det, .. } if (det + 1.0).abs() < 1e-12),
        "{msg}"
    );
    assert!(
        msg.contains("reflection") && msg.contains("joint \"jb\""),
        "{msg}"
    );
    let text = MINIMAL.replace(
        "frame = { translation = [0, -0.4, 0] }",
        "frame = { rotation = [[2, 0, 0], [0, 1, 0], [0, 0, 0.5]] }",
    );
    assert!(matches!(err(&text).0, ModelError::NotARotation { .. }));
}

#[test]
fn rejects_a_coupling_that_names_a_missing_coordinate() {
    let text = MINIMAL.replace(
        "[[marker]]",
        "[[link.joint.motion]]\nname = \"c\"\nrotation = { axis = [1, 0, 0] }\ncoordinate = \"nosuch\"\ncoupling = { linear = [0.1, 0] }\n[[marker]]",
    );
    let (e, msg) = err(&text);
    assert!(matches!(e, ModelError::UnknownCoordinate { .. }), "{msg}");
    assert!(
        msg.contains("\"nosuch\"") && msg.contains("motion \"c\""),
        "{msg}"
    );
}

#[test]
fn rejects_a_marker_on_a_missing_link() {
    let (e, msg) = err(&MINIMAL.replace("link = \"b\"", "link = \"zz\""));
    assert!(matches!(e, ModelError::UnknownLink { .. }), "{msg}");
}

#[test]
fn reports_syntax_errors_with_line_numbers() {
    let (e, msg) = err("[figure]\nname = \"t\"\n[[link]]\nname = 3\n");
    assert!(matches!(e, ModelError::Syntax { .. }), "{msg}");
    assert!(msg.contains("line 4"), "{msg}");
}

#[test]
fn rejects_unknown_fields() {
    let (e, msg) = err(&MINIMAL.replace("range = [0, 60]", "range = [0, 60]\nrnage = 1"));
    assert!(
        matches!(e, ModelError::Syntax { .. }) && msg.contains("rnage"),
        "{msg}"
    );
}
