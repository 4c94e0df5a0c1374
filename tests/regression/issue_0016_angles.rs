//! Issue #16: the pelvis in the progression frame and the Vicon angle points of the C3D
//! write-back: the pelvis decomposition against poses built by hand, and the written
//! LHipAngles … against the Plug-in Gait angles Vicon Nexus stored in the same trial.

use anatomik::ik::{FrameReport, FrameStatus, TrialSolution};
use anatomik::io::c3d::C3dFile;
use anatomik::model::Figure;
use anatomik::report::angles::{PelvisFrame, pelvis_angles};
use nalgebra::{Rotation3, Vector3};

/// A solution of `fig` with the given configurations (all solved).
fn solution(fig: &Figure, qs: Vec<Vec<f64>>) -> TrialSolution {
    let n = qs.len();
    TrialSolution {
        coordinates: fig.coordinates().iter().map(|c| c.name.clone()).collect(),
        quantities: fig.coordinates().iter().map(|c| c.quantity).collect(),
        observed: vec![vec![true; fig.nq()]; n],
        q: qs,
        secondary_names: Vec::new(),
        secondary_quantities: Vec::new(),
        secondary: vec![Vec::new(); n],
        coupled: Vec::new(),
        labels: Vec::new(),
        camera_of: Vec::new(),
        cameras: Vec::new(),
        errors: vec![Vec::new(); n],
        frames: (0..n)
            .map(|f| FrameReport {
                frame: f,
                time: f as f64 / 100.0,
                status: FrameStatus::Solved,
                markers: 0,
                rms: 0.0,
                max: 0.0,
                rms_px: f64::NAN,
                max_px: f64::NAN,
                worst: None,
                iterations: 0,
                termination: None,
                cold_start: false,
                objective: 0.0,
            })
            .collect(),
        never_observed: Vec::new(),
        bounds: Vec::new(),
        seconds: 0.0,
        warnings: Vec::new(),
    }
}

#[test]
fn issue_0016_pelvis_angles_in_the_progression_frame() {
    let fig = Figure::builtin("hinge").unwrap();
    let id = |n: &str| fig.coordinate_id(n).unwrap().index();
    let (tilt, list, rot) = (0.12, -0.07, 0.2);
    // The subject walks along world −Z (a lab axis other than the model's X): heading +90°
    // about Y (X' = Ry(90°) X = −Z)…
    let heading = std::f64::consts::FRAC_PI_2;
    let y = Vector3::y_axis();
    let r = Rotation3::from_axis_angle(&y, heading)
        * Rotation3::from_axis_angle(&Vector3::z_axis(), tilt)
        * Rotation3::from_axis_angle(&Vector3::x_axis(), list)
        * Rotation3::from_axis_angle(&y, rot);
    let rv = r.scaled_axis();
    let qs: Vec<Vec<f64>> = (0..50)
        .map(|f| {
            let mut q = fig.default_q().iter().copied().collect::<Vec<_>>();
            for (n, v) in [
                ("pelvis_rx", rv.x),
                ("pelvis_ry", rv.y),
                ("pelvis_rz", rv.z),
            ] {
                q[id(n)] = v;
            }
            q[id("pelvis_tz")] = -0.02 * f as f64; // 1 m of travel along −Z
            q
        })
        .collect();
    let sol = solution(&fig, qs);
    let p = pelvis_angles(&fig, &sol, PelvisFrame::Progression).unwrap();
    assert_eq!(p.heading_from, "pelvis travel");
    assert!((p.heading - heading).abs() < 1e-12, "{}", p.heading);
    for v in &p.values {
        for (a, e) in v.iter().zip([tilt, list, rot]) {
            assert!((a - e).abs() < 1e-12, "{v:?}");
        }
    }
    // …which in the world frame reads as a pelvis rotation near 90° (the issue's pelvis_ry).
    let w = pelvis_angles(&fig, &sol, PelvisFrame::World).unwrap();
    assert!(
        w.values[0][2].to_degrees().abs() > 80.0,
        "{:?}",
        w.values[0]
    );
    // Without travel the pelvis' own X axis decides.
    let still = solution(&fig, vec![sol.q[0].clone(); 5]);
    let s = pelvis_angles(&fig, &still, PelvisFrame::Progression).unwrap();
    assert_eq!(s.heading_from, "pelvis orientation");
}

/// Pearson correlation over the frames where both are finite.
fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let pairs: Vec<(f64, f64)> = a
        .iter()
        .zip(b)
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .map(|(x, y)| (*x, *y))
        .collect();
    let n = pairs.len() as f64;
    let (ma, mb) = (
        pairs.iter().map(|p| p.0).sum::<f64>() / n,
        pairs.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let cov: f64 = pairs.iter().map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = pairs.iter().map(|(x, _)| (x - ma).powi(2)).sum();
    let vb: f64 = pairs.iter().map(|(_, y)| (y - mb).powi(2)).sum();
    cov / (va * vb).sqrt()
}

#[test]
fn issue_0016_written_angles_follow_the_plug_in_gait_angles_of_vicon_nexus() {
    let (Some(trial), Some(stat)) = (
        crate::common::data("c3d/btk_PiG_Motion3_FF.c3d"),
        crate::common::data("c3d/btk_PiG_Calibration-FlatFoot-One.c3d"),
    ) else {
        return;
    };
    let dir = crate::common::TempDir::new("pig-angles");
    let out = crate::cli::anatomik()
        .args([
            "solve",
            trial.to_str().unwrap(),
            "--static",
            stat.to_str().unwrap(),
        ])
        .args([
            "--model",
            "hinge",
            "--markerset",
            "plug-in-gait",
            "--progression-frame",
            "--write-c3d",
            "--quiet",
        ])
        .args(["--out", &dir.str("out")])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let file = C3dFile::open(&dir.path("out/btk_PiG_Motion3_FF_anatomik.c3d")).unwrap();
    let labels = file.point_labels();
    let series = |label: &str, k: usize| -> Vec<f64> {
        let i = labels
            .iter()
            .position(|l| l == label)
            .unwrap_or_else(|| panic!("{label}"));
        (0..file.layout().frames)
            .map(|f| {
                file.sample(f, i)
                    .filter(|s| !s.flagged)
                    .map_or(f64::NAN, |s| s.xyz[k])
            })
            .collect()
    };
    // (our point, component, the minimum correlation with Vicon's, measured minus ~0.02)
    let checks = [
        ("HipAngles", 0, 0.99),
        ("KneeAngles", 0, 0.97),
        ("AnkleAngles", 0, 0.96),
        ("PelvisAngles", 2, 0.97),
        ("PelvisAngles", 0, 0.35),
    ];
    let mut shown = Vec::new();
    for side in ["L", "R"] {
        for (point, k, min) in checks {
            let ours = series(&format!("{side}{point}"), k);
            let vicon = series(&format!("{side}{point}V"), k);
            let r = correlation(&ours, &vicon);
            shown.push(format!("{side}{point}[{}] r = {r:.3}", ["X", "Y", "Z"][k]));
            assert!(r > min, "{side}{point} component {k}: r = {r} ≤ {min}");
        }
    }
    println!(
        "btk_PiG_Motion3_FF, hinge calibrated on its static, vs Vicon's PiG: {}",
        shown.join(", ")
    );
}
