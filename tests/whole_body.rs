//! Issue #12: the whole figure (trunk, head, arms), its inclined axes and combined motions, its
//! marker sets and their detection, and the calibration of the new segments. The numbers these
//! tests measure are in docs/model.md § 3.2–3.6 and docs/markersets.md; run with
//! `cargo test --test integration whole_body -- --nocapture` to print them.

use std::collections::HashMap;

use anatomik::ik::{
    CalibrationOptions, FrameStatus, IkOptions, MarkerSet, TrialSolution, calibrate,
    detect_markerset, scale_model, solve_trial,
};
use anatomik::io::c3d::{C3dReadOptions, read_c3d};
use anatomik::io::{LengthUnit, MarkerTrajectories, PointKind, UnitSource, UpAxis};
use anatomik::kinematics::{FigureData, forward_kinematics, secondary_values};
use anatomik::math::{Real, Vec3};
use anatomik::model::builtin::derive::{Variant, model_file};
use anatomik::model::builtin::lumbopelvic::{LUMBAR_HIP_RATIO_EXTENSION, lumbopelvic_rhythm};
use anatomik::model::builtin::rhythm::{CLAVICLE, SCAPULA};
use anatomik::model::builtin::upper::carrying_angle_deg;
use anatomik::model::{Figure, ModelFile};

const DEG: Real = std::f64::consts::PI / 180.0;
/// The whole-body synthetic round trip's landmark RMS bar (set after measuring).
const LANDMARK_RMS_BAR: Real = 0.003; // measured 2.38 mm

/// The four motion trials with upper-body markers, and the static one.
const FULL_BODY_MOTION: [&str; 4] = [
    "c3dorg_s00_NexGen_test1.c3d",
    "pycgm_Movement_trial.c3d",
    "c3dorg_s32_vicon_zerowire.c3d",
    "ktk_tennis_serve_nan.c3d",
];
const FULL_BODY_STATIC: &str = "btk_PiG_Calibration-FlatFoot-One.c3d";

fn read(name: &str) -> Option<MarkerTrajectories> {
    let path = crate::common::data(&format!("c3d/{name}"))?;
    Some(read_c3d(&path, &C3dReadOptions::default()).unwrap().0)
}

/// Every frame of `traj` solved with `set`, default options, the trial's own lab frame.
fn solve_all(fig: &Figure, traj: &MarkerTrajectories, set: &MarkerSet) -> TrialSolution {
    let map = set.resolve_trial(fig, traj, "set").unwrap();
    solve_trial(
        fig,
        traj,
        &map,
        &traj.up_axis.world_from_lab(),
        0..traj.num_samples(),
        &IkOptions::default(),
        &mut |_| {},
    )
    .unwrap()
}

fn q_with(fig: &Figure, values: &[(&str, Real)]) -> Vec<Real> {
    let mut q: Vec<Real> = fig.default_q().iter().copied().collect();
    for (n, v) in values {
        q[fig.coordinate_id(n).unwrap().index()] = *v;
    }
    q
}

fn secondary(fig: &Figure, data: &FigureData, name: &str) -> Real {
    secondary_values(fig, data)
        .into_iter()
        .find(|s| s.name == name)
        .unwrap_or_else(|| panic!("no secondary value {name}"))
        .value
}

/// The bar: with the segment frames aligned, the built-in arm's FK at Rajagopal 2016's elbow
/// flexion and pronation–supination angles puts the wrist where Rajagopal2016.osim does.
#[test]
fn issue_0012_arm_reproduces_rajagopal2016_elbow_and_forearm_axes() {
    let Some(path) = crate::require_data!("anatomy/Rajagopal2016.osim") else {
        return;
    };
    let (file, _) = anatomik::io::osim::read_osim(&path).unwrap();
    let (raj, _) = file.build("Rajagopal2016").unwrap();
    let fig = Figure::builtin("anatomical").unwrap();
    let (mut d, mut dr) = (fig.data(), raj.data());
    let (mut worst_m, mut worst_rot) = (0.0f64, 0.0f64);
    let mut frame_offset = None;
    for side in ["r", "l"] {
        for ef in (0..=150).step_by(15) {
            for ps in (-10..=170).step_by(20) {
                let (ef, ps) = (ef as Real * DEG, ps as Real * DEG);
                let q = q_with(
                    &fig,
                    &[
                        (&format!("elbow_flexion_{side}"), ef),
                        (&format!("forearm_pronation_{side}"), ps),
                    ],
                );
                forward_kinematics(&fig, &mut d, &q);
                let qr = q_with(
                    &raj,
                    &[
                        (&format!("elbow_flex_{side}"), ef),
                        (&format!("pro_sup_{side}"), ps),
                    ],
                );
                forward_kinematics(&raj, &mut dr, &qr);
                let rel = |f: &Figure, d: &FigureData| {
                    let hum = d.world_from_link(f.link_id(&format!("humerus_{side}")).unwrap());
                    let hand = d.world_from_link(f.link_id(&format!("hand_{side}")).unwrap());
                    hum.inverse() * hand
                };
                let (a, b) = (rel(&fig, &d), rel(&raj, &dr));
                worst_m = worst_m.max((a.translation.vector - b.translation.vector).norm());
                // The hand frames differ by one constant rotation (anatomik's forearm frames
                // carry the carrying angle): the same at every pose.
                let offset = a.rotation.inverse() * b.rotation;
                let first = *frame_offset.get_or_insert(offset);
                if side == "r" {
                    worst_rot = worst_rot.max(offset.angle_to(&first));
                }
            }
        }
    }
    let constant = frame_offset.unwrap();
    println!(
        "Rajagopal2016 arm: wrist within {worst_m:.2e} m over elbow 0–150°, pro_sup −10–170°, both sides; hand frames offset by a constant {:.4}° (carrying angle {:.4}°), varying by {worst_rot:.2e} rad",
        constant.angle() / DEG,
        carrying_angle_deg()
    );
    assert!(worst_m < 1e-9, "{worst_m} m");
    assert!(worst_rot < 1e-9, "{worst_rot} rad");
    assert!((constant.angle() / DEG - carrying_angle_deg()).abs() < 1e-6);
}

/// The elbow readout: the carrying angle of the extended arm is Rajagopal's geometry's, and the
/// flexion readout follows the flexion coordinate (the axis is inclined, so not exactly).
#[test]
fn issue_0012_carrying_angle_is_a_secondary_readout() {
    let fig = Figure::builtin("anatomical").unwrap();
    let mut d = fig.data();
    forward_kinematics(&fig, &mut d, &q_with(&fig, &[("elbow_flexion_r", 0.0)]));
    let ca = secondary(&fig, &d, "elbow_carrying_angle_r") / DEG;
    println!("carrying angle at extension {ca:.3}° (Rajagopal 2016 geometry)");
    assert!((ca - carrying_angle_deg()).abs() < 1e-9);
    assert!(
        (5.0..15.0).contains(&ca),
        "{ca}° is not a typical adult carrying angle"
    );
    forward_kinematics(
        &fig,
        &mut d,
        &q_with(&fig, &[("elbow_flexion_r", 90.0 * DEG)]),
    );
    let flex = secondary(&fig, &d, "elbow_flexion_jcs_r") / DEG;
    let ca90 = secondary(&fig, &d, "elbow_carrying_angle_r") / DEG;
    println!("at 90° flexion: readout flexion {flex:.2}°, carrying angle {ca90:.2}°");
    assert!((flex - 90.0).abs() < 3.0, "{flex}");
    assert!(ca90 < ca, "the carrying angle decreases with flexion");
    // The hinge model has the same forearm but flexes about the humerus's Z: its carrying
    // angle stays at the extended arm's.
    let h = Figure::builtin("hinge").unwrap();
    let mut dh = h.data();
    for flex in [0.0, 45.0, 90.0, 140.0] {
        forward_kinematics(&h, &mut dh, &q_with(&h, &[("elbow_flexion_r", flex * DEG)]));
        let c = secondary(&h, &dh, "elbow_carrying_angle_r") / DEG;
        assert!(
            (c - carrying_angle_deg()).abs() < 1e-9,
            "hinge at {flex}°: {c}"
        );
    }
}

/// The shoulder girdle follows the humeral elevation through the rhythm law, reported as
/// secondary motions; it is never free.
#[test]
fn issue_0012_girdle_follows_the_humeral_elevation() {
    let fig = Figure::builtin("anatomical").unwrap();
    let mut d = fig.data();
    for c in fig.coordinates() {
        assert!(
            !c.name.starts_with("clavicle") && !c.name.starts_with("scapula"),
            "{} is free",
            c.name
        );
    }
    let i = fig.coordinate_id("shoulder_rx_r").unwrap().index();
    let mut upward = Vec::new();
    for abd in [0.0, 30.0, 60.0, 90.0, 120.0, 150.0, 180.0] {
        let mut q: Vec<Real> = fig.default_q().iter().copied().collect();
        // Abduction of the right arm: a rotation about −X (the anterior axis, pointing back).
        q[i] = -abd * DEG;
        forward_kinematics(&fig, &mut d, &q);
        let e = secondary(&fig, &d, "shoulder_elevation_r") / DEG;
        assert!((e - abd).abs() < 1e-6, "elevation {e} at abduction {abd}");
        for law in CLAVICLE.iter().chain(&SCAPULA) {
            let got = secondary(&fig, &d, &format!("{}_r", law.name)) / DEG;
            assert!(
                (got - law.at(abd)).abs() < 1e-6,
                "{} at {abd}°: {got} vs {}",
                law.name,
                law.at(abd)
            );
        }
        upward.push(secondary(&fig, &d, "scapula_upward_rotation_r") / DEG);
    }
    // Inman's ratio: glenohumeral to scapulothoracic motion over the full arc.
    let scap = upward[6] - upward[0];
    let ratio = (180.0 - scap) / scap;
    println!(
        "scapular upward rotation {:.1}° → {:.1}° over 0–180° elevation; GH:ST {ratio:.2}:1",
        upward[0], upward[6]
    );
    assert!((1.5..2.5).contains(&ratio), "{ratio}");
    // The hinge model's girdle is rigid.
    let h = Figure::builtin("hinge").unwrap();
    let mut dh = h.data();
    forward_kinematics(&h, &mut dh, h.default_q().as_slice());
    assert!(
        !secondary_values(&h, &dh)
            .iter()
            .any(|s| s.name.starts_with("scapula"))
    );
}

/// The optional lumbopelvic rhythm: the lumbar extension follows the mean hip flexion.
#[test]
fn issue_0012_lumbopelvic_rhythm_couples_the_lumbar_extension_to_the_hips() {
    let file = model_file(Variant::Anatomical);
    let (fig, _) = lumbopelvic_rhythm(&file, LUMBAR_HIP_RATIO_EXTENSION)
        .unwrap()
        .build("lpr")
        .unwrap();
    assert!(fig.coordinate_id("lumbar_extension").is_err());
    let (plain, _) = file.build("plain").unwrap();
    let mut d = fig.data();
    let mut dp = plain.data();
    let (hr, hl) = (30.0 * DEG, 10.0 * DEG);
    forward_kinematics(
        &fig,
        &mut d,
        &q_with(&fig, &[("hip_flexion_r", hr), ("hip_flexion_l", hl)]),
    );
    let want = -LUMBAR_HIP_RATIO_EXTENSION * (hr + hl) / 2.0;
    forward_kinematics(
        &plain,
        &mut dp,
        &q_with(
            &plain,
            &[
                ("hip_flexion_r", hr),
                ("hip_flexion_l", hl),
                ("lumbar_extension", want),
            ],
        ),
    );
    for name in ["C7", "LFHD", "RWRA"] {
        let a = d.marker(fig.marker_id(name).unwrap());
        let b = dp.marker(plain.marker_id(name).unwrap());
        assert!((a - b).norm() < 1e-12, "{name}: {}", (a - b).norm());
    }
    // Marker IK uses the plain figure: the built-in anatomical has the lumbar joint free.
    assert!(
        Figure::builtin("anatomical")
            .unwrap()
            .coordinate_id("lumbar_extension")
            .is_ok()
    );
}

/// The joint-centre landmarks carry their joint's name and sit at the joint frame's origin (on
/// the parent link), at any pose: the points BVH mappings and keypoint sets name.
#[test]
fn issue_0012_joint_centre_landmarks_sit_at_their_joints() {
    for name in ["anatomical", "hinge"] {
        let fig = Figure::builtin(name).unwrap();
        let set = MarkerSet::joint_centres();
        let mut d = fig.data();
        let mut q: Vec<Real> = fig.default_q().iter().copied().collect();
        for (k, v) in q.iter_mut().enumerate().skip(6) {
            *v += 0.3 * ((k as Real) * 1.7).sin();
        }
        forward_kinematics(&fig, &mut d, &q);
        let mut joints = 0;
        for (label, model, _) in &set.entries {
            assert_eq!(label, model);
            let m = fig.marker_id(model).unwrap();
            let Some(link) = fig.joints().iter().position(|j| j.name == *model) else {
                continue; // pelvis_centre, head_top, heels: points, not joints
            };
            joints += 1;
            let parent = d.world_from_link(fig.links()[link].parent.unwrap());
            let origin = parent * fig.joints()[link].parent_from_joint;
            let origin = origin.translation.vector;
            let e = (d.marker(m) - origin).norm();
            assert!(e < 1e-12, "{name}: {model} is {e} m off its joint");
        }
        assert_eq!(joints, 16, "{name}");
        assert_eq!(set.entries.len(), 20);
    }
}

/// Detection: every full-body trial is recognised as Plug-in Gait, and neither model outputs
/// nor Plug-in Gait's virtual points (PELO, LTOL, …) are ever matched to model markers. Before
/// issue 12 the default identity set took pycgm's virtual LTOL/RTOL for the toe markers.
#[test]
fn issue_0012_plug_in_gait_is_detected_and_virtual_points_are_never_markers() {
    let fig = Figure::builtin("anatomical").unwrap();
    for name in FULL_BODY_MOTION.iter().chain([&FULL_BODY_STATIC]) {
        let Some(traj) = read(name) else {
            return;
        };
        let d = detect_markerset(&fig, &traj.labels, &traj.kinds);
        println!("{name}: {}", d.reason);
        assert_eq!(d.name, "plug-in-gait", "{name}: {}", d.reason);
        let map = d.set.resolve_trial(&fig, &traj, "auto").unwrap();
        for p in &map.pairs {
            let label = &traj.labels[p.point];
            assert_ne!(
                traj.kinds[p.point],
                PointKind::ModelOutput,
                "{name}: {label}"
            );
            assert!(
                !anatomik::ik::detect::is_pig_virtual_point(label),
                "{name}: virtual point {label} matched"
            );
        }
        // The identity set does not take them either.
        let map = MarkerSet::identity(&fig)
            .resolve_trial(&fig, &traj, "identity")
            .unwrap();
        for p in &map.pairs {
            let label = &traj.labels[p.point];
            assert!(
                !anatomik::ik::detect::is_pig_virtual_point(label),
                "{name}: identity matched virtual point {label}"
            );
        }
    }
    // The pycgm trial has the virtual family and LTOL among it.
    let traj = read("pycgm_Movement_trial.c3d").unwrap();
    assert!(traj.labels.iter().any(|l| l == "LTOL"));
    // The lower-body models detect the same set on a lower-body trial.
    let lower = Figure::builtin("anatomical-lower").unwrap();
    let Some(gait) = read("c3dorg_s03_gait-pig.c3d") else {
        return;
    };
    let d = detect_markerset(&lower, &gait.labels, &gait.kinds);
    assert_eq!(d.name, "plug-in-gait", "{}", d.reason);
}

/// Static calibration scales the new segments: on synthetic data with known scale factors they
/// come back, and on the real Plug-in Gait static trial each is observed and plausible.
#[test]
fn issue_0012_static_calibration_scales_the_new_segments() {
    let file = model_file(Variant::Anatomical);
    let (fig, _) = file.build("anatomical").unwrap();
    // Known scales: one per arm group, the torso and head, the legs at 1.
    let truth_scales: HashMap<String, Real> = file
        .links
        .iter()
        .map(|l| {
            let s = match l.name.as_str() {
                "torso" => 1.08,
                "head" => 0.95,
                n if n.starts_with("humerus") => 1.1,
                n if n.starts_with("ulna") | n.starts_with("radius") | n.starts_with("hand") => {
                    0.92
                }
                n if n.starts_with("clavicle") | n.starts_with("scapula") => 1.05,
                _ => 1.0,
            };
            (l.name.clone(), s)
        })
        .collect();
    let truth = scale_model(&file, &truth_scales);
    let (tf, _) = truth.build("truth").unwrap();
    let mut d = tf.data();
    let q = q_with(
        &tf,
        &[
            ("pelvis_ty", 0.93),
            ("elbow_flexion_r", 20.0 * DEG),
            ("elbow_flexion_l", 20.0 * DEG),
            ("shoulder_rx_r", -15.0 * DEG),
            ("shoulder_rx_l", 15.0 * DEG),
        ],
    );
    forward_kinematics(&tf, &mut d, &q);
    let pig = MarkerSet::plug_in_gait();
    let labels: Vec<String> = pig
        .entries
        .iter()
        .filter(|(l, m, _)| l == m && tf.marker_id(m).is_ok())
        .map(|(l, _, _)| l.clone())
        .collect();
    let one: Vec<Vec3> = labels
        .iter()
        .map(|l| d.marker(tf.marker_id(l).unwrap()))
        .collect();
    let frames = 3;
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
    let cal = calibrate(
        &file,
        &traj,
        &pig,
        &anatomik::math::Iso3::identity(),
        0..frames,
        &CalibrationOptions::default(),
    )
    .unwrap();
    println!(
        "synthetic whole-body static: RMS {:.3} mm, {} markers",
        cal.report.rms_mm, cal.report.markers_used
    );
    let mut worst: Vec<(String, Real)> = Vec::new();
    for s in &cal.report.scales {
        let want = truth_scales[&s.link];
        let new = !fig.link_id(&s.link).is_ok_and(|l| l.index() < 11);
        if new {
            println!("  {:12} {:.4} (truth {want:.4})", s.link, s.scale);
            assert!(s.observed, "{} is not observed", s.link);
            worst.push((s.link.clone(), (s.scale / want - 1.0).abs()));
        }
    }
    for (link, e) in worst {
        // The girdle is seen only through the acromion marker (SHO, placed by the fit) and the
        // shoulder's position, the forearm and hand through the wrist bar and one finger
        // marker: theirs are the weakest factors (measured up to 3.2 % and 1.5 %).
        let bar = if link.starts_with("clavicle") || link.starts_with("scapula") {
            0.04
        } else if ["ulna", "radius", "hand"]
            .iter()
            .any(|p| link.starts_with(p))
        {
            0.02
        } else {
            0.01
        };
        assert!(e < bar, "{link}: {:.2} % off", e * 100.0);
    }
    // The real static trial: every new segment is observed and scaled within the bounds, away
    // from its initial value.
    let Some(st) = read(FULL_BODY_STATIC) else {
        return;
    };
    let cal = calibrate(
        &file,
        &st,
        &pig,
        &st.up_axis.world_from_lab(),
        0..1,
        &CalibrationOptions::default(),
    )
    .unwrap();
    println!(
        "{FULL_BODY_STATIC}: static RMS {:.2} mm over {} markers",
        cal.report.rms_mm, cal.report.markers_used
    );
    let mut moved = 0;
    for s in cal.report.scales.iter().filter(|s| {
        ["torso", "head", "scapula", "humerus", "radius", "hand"]
            .iter()
            .any(|p| s.link.starts_with(p))
    }) {
        println!("  {:12} {:.4}", s.link, s.scale);
        assert!(s.observed, "{}", s.link);
        assert!((0.7..=1.4).contains(&s.scale), "{}: {}", s.link, s.scale);
        if (s.scale - 1.0).abs() > 0.01 {
            moved += 1;
        }
    }
    assert!(moved >= 4, "only {moved} new segments were scaled");
    assert!(cal.report.rms_mm < 15.0, "{}", cal.report.rms_mm);
}

/// The bar: every frame of the four full-body motion trials is solved, with both whole-body
/// models and the detected marker set (uncalibrated here; the calibrated numbers per region
/// come from `anatomik compare`, docs/model.md § 3.6).
#[test]
fn issue_0012_every_frame_of_the_full_body_trials_is_solved() {
    for model in ["anatomical", "hinge"] {
        let fig = Figure::builtin(model).unwrap();
        for name in FULL_BODY_MOTION {
            let Some(traj) = read(name) else {
                return;
            };
            let set = detect_markerset(&fig, &traj.labels, &traj.kinds).set;
            let map = set.resolve_trial(&fig, &traj, "auto").unwrap();
            let n = traj.num_samples();
            let sol = solve_all(&fig, &traj, &set);
            let (mean, max) = sol.rms_stats();
            println!(
                "{model} {name}: {}/{n} solved, {} markers, mean RMS {:.1} mm, max {:.1} mm",
                sol.solved(),
                map.pairs.len(),
                mean * 1e3,
                max * 1e3
            );
            let unsolved: Vec<(usize, &FrameStatus)> = sol
                .frames
                .iter()
                .enumerate()
                .filter(|(_, r)| r.status != FrameStatus::Solved)
                .map(|(f, r)| (f, &r.status))
                .take(5)
                .collect();
            assert_eq!(sol.solved(), n, "{model} {name}: {unsolved:?}");
            assert!(mean < 0.06, "{model} {name}: {mean} m");
        }
    }
}

/// The whole-body synthetic round trip: the anatomical figure recovers its own truth,
/// arms and trunk included.
#[test]
fn issue_0012_whole_body_synthetic_round_trip() {
    use anatomik::ik::synthetic::{SynthOptions, synthesize};
    let fig = Figure::builtin("anatomical").unwrap();
    let t = synthesize(
        &fig,
        &SynthOptions {
            seconds: 1.0,
            ..SynthOptions::default()
        },
    )
    .unwrap();
    let n = t.markers.num_samples();
    let sol = solve_all(&fig, &t.markers, &MarkerSet::plug_in_gait());
    let mut d = fig.data();
    let mut dt = fig.data();
    let (mut worst, mut at, mut sum, mut count) = (0.0f64, String::new(), 0.0, 0);
    for f in (0..n).filter(|&f| sol.frames[f].status == FrameStatus::Solved) {
        forward_kinematics(&fig, &mut d, &sol.q[f]);
        forward_kinematics(&fig, &mut dt, &t.q[f]);
        for name in ["wrist_r", "wrist_l", "neck", "head_top", "elbow_r"] {
            let id = fig.marker_id(name).unwrap();
            let e = (d.marker(id) - dt.marker(id)).norm();
            sum += e * e;
            count += 1;
            if e > worst {
                worst = e;
                at = format!("{name} frame {f}");
            }
        }
    }
    let rms = (sum / count as Real).sqrt();
    println!(
        "whole-body synthetic: {}/{n} solved, mean marker RMS {:.2} mm; wrist, elbow, neck and head-top landmarks {:.2} mm RMS, worst {:.2} mm ({at})",
        sol.solved(),
        sol.rms_stats().0 * 1e3,
        rms * 1e3,
        worst * 1e3
    );
    assert!(sol.solved() as Real >= 0.95 * n as Real);
    // 1 mm marker noise and 5 % gaps: a frame missing a wrist marker places the wrist from
    // the forearm and finger markers alone (the worst case, measured 11.6 mm).
    assert!(rms < LANDMARK_RMS_BAR, "{rms} m");
    assert!(worst < 0.015, "{worst} m at {at}");
}

/// Models that are not built in still load with the whole-body sets: a lower-body model skips
/// the upper-body entries of the (partial) Plug-in Gait set instead of failing.
#[test]
fn issue_0012_full_body_sets_serve_lower_body_models() {
    let lower = Figure::builtin("hinge-lower").unwrap();
    for set in [
        MarkerSet::plug_in_gait(),
        MarkerSet::gait2354(),
        MarkerSet::joint_centres(),
    ] {
        let labels: Vec<String> = set.entries.iter().map(|(l, _, _)| l.clone()).collect();
        let map = set.resolve(&lower, &labels, "set").unwrap();
        assert!(
            map.pairs
                .iter()
                .all(|p| lower.markers()[p.marker.index()].link.index() < 11)
        );
    }
    let _ = ModelFile::parse(
        anatomik::model::builtin_source("hinge-lower").unwrap(),
        "hinge-lower",
    )
    .unwrap();
}

/// OpenSim's gait2354 walk (subject01) solves on the whole body with the built-in gait2354 set
/// (its own arm and head names mapped). Without the arm markers, the acromion markers (on the
/// scapula, which follows the humeral elevation) do not determine the humerus: the arm is
/// unobserved, not a reason to leave the frame undetermined (before the fix no frame solved).
#[test]
fn issue_0012_acromion_markers_without_arm_markers_leave_the_arm_unobserved() {
    let Some(path) = crate::require_data!("opensim_gait2354/subject01_walk1.trc") else {
        return;
    };
    let (traj, _) =
        anatomik::io::trc::read_trc(&path, &anatomik::io::trc::TrcReadOptions::default()).unwrap();
    let n = traj.num_samples();
    let solve = |fig: &Figure, set: &MarkerSet| solve_all(fig, &traj, set);
    for model in ["anatomical", "hinge"] {
        let fig = Figure::builtin(model).unwrap();
        let d = detect_markerset(&fig, &traj.labels, &traj.kinds);
        assert_eq!(d.name, "gait2354", "{}", d.reason);
        let full = solve(&fig, &d.set);
        let mut no_arms = d.set.clone();
        no_arms
            .entries
            .retain(|(l, _, _)| !["Bicep", "Elbow", "Wrist"].iter().any(|a| l.contains(a)));
        let sol = solve(&fig, &no_arms);
        println!(
            "{model} subject01_walk1: {}/{n} solved, mean RMS {:.2} mm; without the arm markers {}/{n}, {:.2} mm",
            full.solved(),
            full.rms_stats().0 * 1e3,
            sol.solved(),
            sol.rms_stats().0 * 1e3
        );
        assert_eq!(full.solved(), n, "{model}");
        assert!(
            full.never_observed.is_empty()
                || full.never_observed.iter().all(|c| c.starts_with("mtp")
                    || c.starts_with("wrist")
                    || c.starts_with("forearm")),
            "{model}: {:?}",
            full.never_observed
        );
        assert_eq!(sol.solved(), n, "{model} without arm markers");
        for c in ["shoulder_flexion_r", "shoulder_rx_r", "elbow_flexion_l"] {
            if fig.coordinate_id(c).is_ok() {
                assert!(sol.never_observed.iter().any(|n| n == c), "{model}: {c}");
            }
        }
        assert!(!sol.never_observed.iter().any(|n| n.starts_with("lumbar")));
    }
}
