//! IK oracles: synthetic round trips against known ground truth.

use anatomik::ik::synthetic::{SynthOptions, synthesize};
use anatomik::ik::{IkOptions, MarkerSet, solve_trial};
use anatomik::math::Iso3;
use anatomik::model::{Figure, Quantity};

pub struct RoundTrip {
    pub angle_rms_deg: Vec<(String, f64)>,
    pub length_rms_mm: Vec<(String, f64)>,
    pub secondary_err: Vec<(String, f64)>,
    pub mean_rms_mm: f64,
    pub solved: usize,
    pub frames: usize,
    pub fps: f64,
}

/// Solves every frame of `traj` (world frame, labels = model marker names) with default options.
pub fn solve_identity(
    fig: &Figure,
    traj: &anatomik::io::MarkerTrajectories,
) -> anatomik::ik::TrialSolution {
    let map = MarkerSet::identity(fig)
        .resolve(fig, &traj.labels, "identity")
        .unwrap();
    solve_trial(
        fig,
        traj,
        &map,
        &Iso3::identity(),
        0..traj.num_samples(),
        &IkOptions::default(),
        &mut |_| {},
    )
    .unwrap()
}

/// Generates with `truth_model`, solves with `fit_model`.
pub fn round_trip(truth_model: &str, fit_model: &str, opts: &SynthOptions) -> RoundTrip {
    let truth = Figure::builtin(truth_model).unwrap();
    let fit = Figure::builtin(fit_model).unwrap();
    let trial = synthesize(&truth, opts).unwrap();
    let n = trial.markers.num_samples();
    let sol = solve_identity(&fit, &trial.markers);
    let mut angle_rms_deg = Vec::new();
    let mut length_rms_mm = Vec::new();
    for (c, name) in sol.coordinates.iter().enumerate() {
        if name.starts_with("pelvis_r") {
            continue; // rotation-vector components: compared as a rotation below
        }
        let e: Vec<f64> = (0..n)
            .filter(|&f| {
                sol.frames[f].status == anatomik::ik::FrameStatus::Solved && sol.observed[f][c]
            })
            .map(|f| sol.q[f][c] - trial.q[f][c])
            .collect();
        let rms = (e.iter().map(|v| v * v).sum::<f64>() / e.len() as f64).sqrt();
        match sol.quantities[c] {
            Quantity::Angle => angle_rms_deg.push((name.clone(), rms.to_degrees())),
            Quantity::Length => length_rms_mm.push((name.clone(), rms * 1e3)),
        }
    }
    // Pelvis orientation error as a rotation angle.
    let rx = sol
        .coordinates
        .iter()
        .position(|c| c == "pelvis_rx")
        .unwrap();
    let e: Vec<f64> = (0..n)
        .map(|f| {
            let a = nalgebra::UnitQuaternion::from_scaled_axis(nalgebra::Vector3::new(
                sol.q[f][rx],
                sol.q[f][rx + 1],
                sol.q[f][rx + 2],
            ));
            let b = nalgebra::UnitQuaternion::from_scaled_axis(nalgebra::Vector3::new(
                trial.q[f][rx],
                trial.q[f][rx + 1],
                trial.q[f][rx + 2],
            ));
            a.angle_to(&b)
        })
        .collect();
    angle_rms_deg.push((
        "pelvis_rotation".into(),
        (e.iter().map(|v| v * v).sum::<f64>() / n as f64)
            .sqrt()
            .to_degrees(),
    ));
    let mut secondary_err = Vec::new();
    for (k, name) in sol.secondary_names.iter().enumerate() {
        if let Some(t) = trial.secondary_names.iter().position(|s| s == name) {
            let e: Vec<f64> = (0..n)
                .map(|f| sol.secondary[f][k] - trial.secondary[f][t])
                .collect();
            secondary_err.push((
                name.clone(),
                (e.iter().map(|v| v * v).sum::<f64>() / n as f64).sqrt(),
            ));
        }
    }
    RoundTrip {
        angle_rms_deg,
        length_rms_mm,
        secondary_err,
        mean_rms_mm: sol.rms_stats().0 * 1e3,
        solved: sol.solved(),
        frames: n,
        fps: n as f64 / sol.seconds,
    }
}

#[test]
fn synthetic_round_trip_recovers_the_anatomical_truth() {
    let opts = SynthOptions {
        seconds: 2.0,
        ..SynthOptions::default()
    };
    // The lower-body figure (issue 12 kept its numbers; tests/whole_body.rs has the whole body).
    let rt = round_trip("anatomical-lower", "anatomical-lower", &opts);
    println!(
        "anatomical→anatomical: solved {}/{}; mean RMS {:.3} mm; {:.0} frames/s (debug build)",
        rt.solved, rt.frames, rt.mean_rms_mm, rt.fps
    );
    for (n, e) in &rt.angle_rms_deg {
        println!("  {n:<20} {e:.3}°");
        // The MTP is seen only through three toe markers within 6 cm of its axis: with 1 mm noise
        // per coordinate its estimate is limited to about 1° (measured 1.0–1.1°).
        let bar = if n.starts_with("mtp") { 1.5 } else { 0.5 };
        assert!(*e < bar, "{n}: {e}° RMS");
    }
    for (n, e) in &rt.length_rms_mm {
        println!("  {n:<20} {e:.3} mm");
        assert!(*e < 1.0, "{n}: {e} mm RMS");
    }
    for (n, e) in &rt.secondary_err {
        // Secondary motions are functions of the primary ones: their error follows the knee's.
        let (v, unit, bar) = if n.contains("anterior") || n.contains("superior") {
            (e * 1e3, "mm", 0.1)
        } else {
            (e.to_degrees(), "°", 0.5)
        };
        println!("  secondary {n:<20} {v:.4} {unit}");
        assert!(v < bar, "secondary {n}: {v} {unit}");
    }
    assert!(rt.secondary_err.iter().any(|(n, _)| n == "knee_rotation_r"));
    assert_eq!(rt.solved, rt.frames);
    // Noise is 1 mm per coordinate: a 3D error of √3 mm before fitting, less the fitted DOFs.
    assert!(
        rt.mean_rms_mm > 1.2 && rt.mean_rms_mm < 1.9,
        "{}",
        rt.mean_rms_mm
    );
}

#[test]
fn hinge_fit_of_anatomical_data_has_the_higher_residual() {
    let opts = SynthOptions {
        seconds: 2.0,
        ..SynthOptions::default()
    };
    let a = round_trip("anatomical", "anatomical", &opts);
    let h = round_trip("anatomical", "hinge", &opts);
    println!(
        "anatomical data: anatomical fit {:.3} mm, hinge fit {:.3} mm mean RMS (+{:.3} mm, ×{:.2})",
        a.mean_rms_mm,
        h.mean_rms_mm,
        h.mean_rms_mm - a.mean_rms_mm,
        h.mean_rms_mm / a.mean_rms_mm
    );
    // Measured: 1.61 mm vs 9.83 mm (+8.2 mm, ×6.1). The hinge cannot follow the inclined axes
    // and the combined knee motion; the bar keeps a 20 % margin on the measured gap.
    assert!(
        h.mean_rms_mm > a.mean_rms_mm + 6.5 && h.mean_rms_mm > 5.0 * a.mean_rms_mm,
        "{} vs {}",
        h.mean_rms_mm,
        a.mean_rms_mm
    );
    assert!(a.mean_rms_mm < 1.9, "{}", a.mean_rms_mm);
}

/// The real Plug-in Gait walking trials of the corpus solve with the built-in model and marker
/// set: every frame with enough markers is solved, and the RMS is reported over the markers
/// present. Without subject calibration the RMS is large (the model is a generic adult).
#[test]
fn real_plug_in_gait_trials_solve_with_the_builtin_model() {
    use anatomik::io::c3d::{C3dReadOptions, read_c3d};
    // The lower-body figure (issue 12 kept its numbers; tests/whole_body.rs has the whole body).
    let fig = Figure::builtin("anatomical-lower").unwrap();
    // Measured mean RMS (mm) of the uncalibrated built-in model; each trial must stay within 3 %.
    for (name, measured_mm) in [
        ("btk_PiG_Motion3_FF.c3d", 56.7),
        ("c3dorg_s00_Vicon_pyCGM2_CGM24_Walking01.c3d", 21.6),
        ("c3dorg_s32_vicon_zerowire.c3d", 22.4),
        ("pycgm_Movement_trial.c3d", 47.0),
        ("c3dorg_s03_gait-pig-nz.c3d", 45.9),
    ] {
        let Some(path) = crate::common::data(&format!("c3d/{name}")) else {
            return;
        };
        let (traj, _) = read_c3d(&path, &C3dReadOptions::default()).unwrap();
        let map = MarkerSet::plug_in_gait()
            .resolve(&fig, &traj.labels, "pig")
            .unwrap();
        assert!(
            map.pairs.len() >= 12,
            "{name}: {} PiG markers map",
            map.pairs.len()
        );
        let n = traj.num_samples();
        let sol = solve_trial(
            &fig,
            &traj,
            &map,
            &traj.up_axis.world_from_lab(),
            0..n,
            &IkOptions::default(),
            &mut |_| {},
        )
        .unwrap();
        let enough = (0..n)
            .filter(|&f| {
                map.pairs
                    .iter()
                    .filter(|p| traj.get(f, p.point).is_some())
                    .count()
                    >= 3
            })
            .count();
        let (mean, max) = sol.rms_stats();
        println!(
            "{name}: {} frames, {} with ≥ 3 markers, {} solved, mean RMS {:.1} mm, max {:.1} mm",
            n,
            enough,
            sol.solved(),
            mean * 1e3,
            max * 1e3
        );
        assert_eq!(
            sol.solved(),
            enough,
            "{name}: every frame with enough markers is solved"
        );
        // Honest RMS: recompute from the per-marker errors over the markers present.
        for (f, r) in sol
            .frames
            .iter()
            .enumerate()
            .filter(|(_, r)| r.status == anatomik::ik::FrameStatus::Solved)
        {
            let e: Vec<f64> = sol.errors[f]
                .iter()
                .copied()
                .filter(|e| e.is_finite())
                .collect();
            assert_eq!(e.len(), r.markers);
            let rms = (e.iter().map(|v| v * v).sum::<f64>() / e.len() as f64).sqrt();
            assert!((rms - r.rms).abs() < 1e-12);
        }
        assert!(
            (mean * 1e3 - measured_mm).abs() <= 0.03 * measured_mm,
            "{name}: mean RMS {:.2} mm, measured {measured_mm} mm",
            mean * 1e3
        );
        // The toes carry no Plug-in Gait marker: the MTP is reported as unobserved.
        assert_eq!(
            sol.never_observed,
            vec!["mtp_angle_r".to_string(), "mtp_angle_l".to_string()]
        );
    }
}

#[test]
fn frames_with_too_few_markers_are_unsolved_and_never_guessed() {
    let fig = Figure::builtin("anatomical").unwrap();
    let mut trial = synthesize(
        &fig,
        &SynthOptions {
            seconds: 0.5,
            gap_fraction: 0.0,
            ..SynthOptions::default()
        },
    )
    .unwrap();
    let nm = trial.markers.num_points();
    // Frames 10–14: only two markers left; frames 20–24: only the left leg's markers (the
    // pelvis and right leg are then undetermined).
    for f in 10..15 {
        for m in 2..nm {
            trial.markers.positions[f * nm + m] = nalgebra::Vector3::repeat(f64::NAN);
        }
    }
    let left: Vec<usize> = trial
        .markers
        .labels
        .iter()
        .enumerate()
        .filter(|(_, l)| !l.starts_with('L'))
        .map(|(i, _)| i)
        .collect();
    for f in 20..25 {
        for &m in &left {
            trial.markers.positions[f * nm + m] = nalgebra::Vector3::repeat(f64::NAN);
        }
    }
    let sol = solve_identity(&fig, &trial.markers);
    for f in 10..15 {
        assert_eq!(
            sol.frames[f].status,
            anatomik::ik::FrameStatus::TooFewMarkers
        );
        assert!(sol.q[f].iter().all(|v| v.is_nan()));
    }
    for f in 20..25 {
        let s = &sol.frames[f];
        // The left leg alone cannot fix the pelvis and the right leg: either the frame is not
        // determined, or those coordinates are flagged as unobserved.
        let rk = sol
            .coordinates
            .iter()
            .position(|c| c == "knee_flexion_r")
            .unwrap();
        assert!(
            s.status != anatomik::ik::FrameStatus::Solved || !sol.observed[f][rk],
            "frame {f}: {:?}",
            s.status
        );
    }
    // The frames around them are solved, and the trial recovers after the gap.
    assert!(
        sol.frames[30..]
            .iter()
            .all(|f| f.status == anatomik::ik::FrameStatus::Solved)
    );
}

/// Issue #10 (defect 2): a range that excludes the trial's poses is a bound contact, named with
/// its bound, and only while the range clamps. Oracle: the synthetic truth, whose knee flexes
/// beyond 10° in most frames.
#[test]
fn issue_0010_a_range_that_excludes_the_poses_is_reported_as_a_bound_contact() {
    use anatomik::ik::{BOUND_CONTACT_FRACTION, BoundSide};
    let truth = Figure::builtin("hinge").unwrap();
    let trial = synthesize(
        &truth,
        &SynthOptions {
            seconds: 1.0,
            ..SynthOptions::default()
        },
    )
    .unwrap();
    let knee = truth.coordinate_id("knee_flexion_r").unwrap().index();
    let beyond = trial
        .q
        .iter()
        .filter(|q| q[knee] > 11f64.to_radians())
        .count();
    let n = trial.q.len();
    let src = anatomik::model::builtin_source("hinge").unwrap();
    for clamped in [true, false] {
        let text = src.replace(
            "name = \"knee_flexion_r\"\nquantity = \"angle\"\nrange = [0.0, 120.0]",
            &format!(
                "name = \"knee_flexion_r\"\nquantity = \"angle\"\nrange = [0.0, 10.0]\nclamped = {clamped}"
            ),
        );
        assert_ne!(text, src);
        let (fig, _) = anatomik::model::ModelFile::parse(&text, "hinge-10.toml")
            .unwrap()
            .build("hinge-10.toml")
            .unwrap();
        let sol = solve_identity(&fig, &trial.markers);
        let contacts = sol.coordinates_on_bounds(BOUND_CONTACT_FRACTION);
        println!(
            "knee range [0°, 10°], clamped = {clamped}: {beyond} of {n} true knee angles > 11°; {}",
            contacts
                .iter()
                .map(|c| c.to_string())
                .collect::<Vec<_>>()
                .join("; ")
        );
        assert_eq!(sol.solved(), n);
        if clamped {
            let c = contacts
                .iter()
                .find(|c| c.coordinate == "knee_flexion_r")
                .unwrap_or_else(|| panic!("{contacts:?}"));
            assert_eq!(c.bound, BoundSide::Upper);
            assert!((c.value - 10.0).abs() < 1e-9 && c.unit == "deg", "{c:?}");
            // Every frame whose true knee is beyond the bound (with a 1° margin for noise) sits on it.
            assert!(c.frames >= beyond && c.solved == n, "{c:?} vs {beyond}");
            assert!(c.fraction() > BOUND_CONTACT_FRACTION);
        } else {
            assert!(contacts.is_empty(), "{contacts:?}");
            let over = (0..n)
                .filter(|&f| sol.q[f][knee] > 11f64.to_radians())
                .count();
            assert!(over >= beyond * 9 / 10, "{over} vs {beyond}");
        }
    }
}
