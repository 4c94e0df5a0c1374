//! `anatomik compare` and the comparison statistics.

use anatomik::report::{PairedStat, Region, t_quantile_975};

use crate::cli::anatomik;

pub const BUNDLED: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/datasets/synthetic/walk_anatomical.trc"
);

/// A fresh temporary folder, removed when the returned guard drops (also on panic).
pub fn tmp(name: &str) -> crate::common::TempDir {
    crate::common::TempDir::new(name)
}

fn read_json(p: &std::path::Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display())))
        .unwrap()
}

#[test]
fn t_quantiles_match_the_table_and_interpolate_monotonically() {
    assert!((t_quantile_975(1.0) - 12.706).abs() < 1e-9);
    assert!((t_quantile_975(29.0) - 2.045).abs() < 2e-3);
    assert!((t_quantile_975(299.0) - 1.968).abs() < 2e-3);
    let mut last = f64::INFINITY;
    for df in 1..2000 {
        let t = t_quantile_975(df as f64);
        assert!(t <= last && t >= 1.96, "df {df}: {t}");
        last = t;
    }
}

#[test]
fn paired_stat_of_constant_shift_has_a_zero_width_interval() {
    let s = PairedStat::of(&[2.0; 10]).unwrap();
    assert!((s.mean - 2.0).abs() < 1e-12 && s.sd.abs() < 1e-12);
    assert!(s.significant());
    assert!((s.ci_high - s.ci_low).abs() < 1e-12);
    // An alternating series has no positive autocorrelation, so no correction.
    let s = PairedStat::of(&[1.0, -1.0, 1.0, -1.0, 1.0, -1.0]).unwrap();
    assert!(!s.significant());
    assert!((s.n_eff - 6.0).abs() < 1e-12);
    // A smooth series is strongly autocorrelated: the corrected interval is wider.
    let smooth: Vec<f64> = (0..200).map(|i| 1.0 + (i as f64 / 30.0).sin()).collect();
    let s = PairedStat::of(&smooth).unwrap();
    assert!(s.n_eff < 20.0, "{}", s.n_eff);
    assert!(s.ci_high_corrected - s.ci_low_corrected > 3.0 * (s.ci_high - s.ci_low));
    assert!(PairedStat::of(&[1.0, f64::NAN]).is_none());
}

#[test]
fn regions_follow_links_with_knee_markers_by_label() {
    assert_eq!(Region::of("LASI", "pelvis"), Region::Pelvis);
    assert_eq!(Region::of("LKNE", "femur_l"), Region::Knee);
    assert_eq!(Region::of("LKNM", "femur_l"), Region::Knee);
    assert_eq!(Region::of("LTIB", "tibia_l"), Region::Shank);
    assert_eq!(Region::of("LHLX", "toes_l"), Region::Foot);
    assert_eq!(Region::of("r.knee.lat", "femur_r"), Region::Knee);
    assert_eq!(Region::of("RTHI", "femur_r"), Region::Thigh);
    assert_eq!(Region::of("C7", "torso"), Region::Other);
}

/// The issue's bar: on anatomical-model data the hinge model has the higher residual, and the
/// knee and foot markers carry the difference — and the report says so.
#[test]
fn compare_on_synthetic_anatomical_data_finds_hinge_worse_with_knee_and_foot_driving_it() {
    let out = tmp("compare-synth");
    let o = anatomik()
        .args([
            "compare",
            BUNDLED,
            "--models",
            "hinge,anatomical",
            "--to",
            "2.5",
        ])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let c = read_json(&out.join("compare.json"));
    let models = c["models"].as_array().unwrap();
    assert_eq!(models[0]["name"], "hinge");
    assert_eq!(models[1]["name"], "anatomical");
    let (h, a) = (
        models[0]["mean_rms_mm"].as_f64().unwrap(),
        models[1]["mean_rms_mm"].as_f64().unwrap(),
    );
    assert!(h > 3.0 * a, "hinge {h} mm, anatomical {a} mm");
    assert!(models[1]["markers"]["RKNE"].as_f64().unwrap() < 3.0);
    assert!(models[0]["iterations_per_frame"].as_f64().unwrap() > 0.0);
    let p = &c["comparisons"][0];
    let d = &p["rms_difference"];
    assert!(d["ci_low"].as_f64().unwrap() > 0.0, "{d}");
    // Knee and foot carry most of the reduction in squared error.
    let mut regions: Vec<(String, f64)> = p["regions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            (
                r["region"].as_str().unwrap().to_string(),
                r["share"].as_f64().unwrap(),
            )
        })
        .collect();
    regions.sort_by(|x, y| y.1.total_cmp(&x.1));
    let top: Vec<&str> = regions[..2].iter().map(|r| r.0.as_str()).collect();
    assert!(
        top.contains(&"knee") && top.contains(&"foot"),
        "{regions:?}"
    );
    // The largest per-marker improvement is at a knee marker.
    assert!(
        ["RKNE", "LKNE", "RKNM", "LKNM"].contains(&p["improved"][0].as_str().unwrap()),
        "{}",
        p["improved"]
    );
    // Gait cycles (Zeni heel strikes) match the synthetic walk's 1.1 s cycle.
    assert_eq!(c["gait_heel"], "RHEE");
    let cycles = c["gait_cycles"].as_array().unwrap();
    assert!(!cycles.is_empty());
    for cyc in cycles {
        let d = cyc["end_time"].as_f64().unwrap() - cyc["start_time"].as_f64().unwrap();
        assert!((d - 1.1).abs() < 0.05, "{cyc}");
    }
    let summary = c["summary"].as_str().unwrap();
    assert!(summary.contains("The anatomical model fits"), "{summary}");
    assert!(
        summary.contains("foot (") && summary.contains("knee ("),
        "{summary}"
    );
    let md = std::fs::read_to_string(out.join("compare.md")).unwrap();
    assert!(
        md.contains(summary) && md.contains("| RKNE | knee |"),
        "{md}"
    );
    for svg in [
        "residuals.svg",
        "joints.svg",
        "secondary.svg",
        "markers_anatomical.svg",
        "residuals_cycle.svg",
    ] {
        let s = std::fs::read_to_string(out.join(svg)).unwrap();
        assert!(s.starts_with("<svg") && s.contains("<polyline"), "{svg}");
    }
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(html.contains(&anatomik::report::escape_html(summary)));
    assert_eq!(html.matches("<svg").count(), 5);
    // Self-contained: nothing fetched from elsewhere.
    for bad in ["src=", "href=", "@import", "url("] {
        assert!(
            !html.contains(bad),
            "report.html refers to an external resource: {bad}"
        );
    }
    for m in ["hinge", "anatomical"] {
        assert!(out.join(format!("walk_anatomical_{m}.mot")).exists());
        assert!(
            out.join(format!("walk_anatomical_{m}_summary.json"))
                .exists()
        );
    }
}

#[test]
fn compare_with_a_static_trial_calibrates_every_model() {
    let out = tmp("compare-static");
    let o = anatomik()
        .args([
            "compare",
            BUNDLED,
            "--static",
            BUNDLED,
            "--models",
            "hinge,anatomical",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("compare.json")).unwrap()).unwrap();
    assert_eq!(v["calibrated"], true);
    let rms: Vec<f64> = v["models"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["mean_rms_mm"].as_f64().unwrap())
        .collect();
    assert!(
        rms[0] > rms[1],
        "calibrated hinge {} vs anatomical {}",
        rms[0],
        rms[1]
    );
}

/// `anatomik compare` on `trial` with the Plug-in Gait set and `extra` flags; the comparison.
fn compare_pig(
    trial: &std::path::Path,
    name: &str,
    extra: &[&str],
) -> (serde_json::Value, crate::common::TempDir) {
    let out = tmp(name);
    let o = anatomik()
        .arg("compare")
        .arg(trial)
        .args(["--markerset", "plug-in-gait", "--quiet"])
        .args(extra)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    (read_json(&out.join("compare.json")), out)
}

/// A real Plug-in Gait walk: compare runs and reports real numbers, uncalibrated
/// (`--calibrate none`) and calibrated from the motion (the default).
#[test]
fn compare_runs_on_a_plug_in_gait_trial() {
    let Some(trial) = crate::require_data!("c3d/c3dorg_s03_gait-pig.c3d") else {
        return;
    };
    // Uncalibrated generic models: hinge 40.85 mm, anatomical 41.04 mm (measured), each within
    // 2 %; 114 of 142 frames have enough markers. Calibrated from the motion (issue #11), each
    // on its own on the same 31 frames: hinge 10.23 mm, anatomical 9.02 mm.
    for (flags, measured, calibrated) in [
        (&["--calibrate", "none"][..], [40.85, 41.04], false),
        (&[][..], [10.23, 9.02], true),
    ] {
        let (c, out) = compare_pig(&trial, "compare-pig", flags);
        let models = c["models"].as_array().unwrap();
        assert_eq!(models.len(), 2);
        assert_eq!(c["calibrated"], calibrated);
        for (m, measured) in models.iter().zip(measured) {
            let rms = m["mean_rms_mm"].as_f64().unwrap();
            assert!((rms - measured).abs() <= 0.02 * measured, "{m}");
            assert_eq!(m["solved"].as_u64().unwrap(), 114);
            // The marker set has 16 labels; this trial lacks some of them.
            assert!(m["markers"].as_object().unwrap().len() >= 10, "{m}");
            // 28 of 142 frames unsolved: a poor fit, and the verdict says why.
            assert_eq!(m["quality"]["verdict"], "poor", "{m}");
            let kinds: Vec<&str> = m["quality"]["reasons"]
                .as_array()
                .unwrap()
                .iter()
                .map(|r| r["kind"].as_str().unwrap())
                .collect();
            assert!(kinds.contains(&"unsolved"), "{kinds:?}");
        }
        let d = &c["comparisons"][0]["rms_difference"];
        assert_eq!(d["n"].as_u64().unwrap(), 114);
        // The difference is the paired mean of the per-frame differences, so it equals the
        // difference of the means over the same frames.
        let diff = d["mean"].as_f64().unwrap();
        let means: Vec<f64> = models
            .iter()
            .map(|m| m["mean_rms_mm"].as_f64().unwrap())
            .collect();
        assert!(
            (diff.abs() - (means[0] - means[1]).abs()).abs() < 1e-9,
            "{d}"
        );
        let summary = c["summary"].as_str().unwrap();
        if calibrated {
            assert!(
                summary.contains(
                    "each calibrated on its own from the motion trial, on the same 31 frames"
                ),
                "{summary}"
            );
            // Each model's calibrated model and the same frames in both summaries.
            let frames: Vec<serde_json::Value> = ["hinge", "anatomical"]
                .iter()
                .map(|m| {
                    assert!(
                        out.join(format!("c3dorg_s03_gait-pig_{m}_subject.toml"))
                            .exists()
                    );
                    let s = read_json(&out.join(format!("c3dorg_s03_gait-pig_{m}_summary.json")));
                    assert_eq!(s["calibration"]["source"], "motion");
                    s["calibration"]["frame_indices"].clone()
                })
                .collect();
            assert_eq!(frames[0], frames[1]);
            let md = std::fs::read_to_string(out.join("compare.md")).unwrap();
            assert!(
                md.contains("## Subject calibration and fit quality"),
                "{md}"
            );
        } else {
            assert!(
                summary.contains("each as loaded, without calibration"),
                "{summary}"
            );
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Issue #10, defect 5: the summary sentence names the regions that drive the difference, in
// whichever direction it goes. Solutions are built by hand from per-frame marker errors, so
// the expected shares are computed here from the same numbers, independently of the library.

use anatomik::ik::{FrameReport, FrameStatus, TrialSolution};
use anatomik::report::{ModelRun, compare};

const LABELS: [&str; 3] = ["RASI", "RKNE", "RHEE"];
const REGIONS: [Region; 3] = [Region::Pelvis, Region::Knee, Region::Foot];
const FRAMES: usize = 50;

/// A solution whose every frame is solved with the given marker errors (mm).
fn hand_solution(errors_mm: &[[f64; 3]]) -> TrialSolution {
    let frames = errors_mm
        .iter()
        .enumerate()
        .map(|(i, e)| {
            let ss: f64 = e.iter().map(|v| (v * 1e-3).powi(2)).sum();
            FrameReport {
                frame: i,
                time: i as f64 / 100.0,
                status: FrameStatus::Solved,
                markers: e.len(),
                rms: (ss / e.len() as f64).sqrt(),
                max: e.iter().cloned().fold(0.0, f64::max) * 1e-3,
                rms_px: f64::NAN,
                max_px: f64::NAN,
                worst: None,
                iterations: 1,
                termination: None,
                cold_start: false,
                objective: ss,
            }
        })
        .collect();
    let n = errors_mm.len();
    TrialSolution {
        coordinates: Vec::new(),
        quantities: Vec::new(),
        q: vec![Vec::new(); n],
        observed: vec![Vec::new(); n],
        secondary_names: Vec::new(),
        secondary_quantities: Vec::new(),
        secondary: vec![Vec::new(); n],
        coupled: Vec::new(),
        labels: LABELS.iter().map(|l| l.to_string()).collect(),
        camera_of: vec![None; LABELS.len()],
        cameras: Vec::new(),
        errors: errors_mm
            .iter()
            .map(|e| e.iter().map(|v| v * 1e-3).collect())
            .collect(),
        frames,
        never_observed: Vec::new(),
        seconds: 0.0,
        warnings: Vec::new(),
        bounds: Vec::new(),
    }
}

/// Per-frame errors (mm) of each marker: a mean plus a small wiggle, so that differences have a
/// spread and a marker whose means are equal in two models differs by noise only.
fn errors(means: [f64; 3], phase: f64) -> Vec<[f64; 3]> {
    (0..FRAMES)
        .map(|f| {
            let w = |k: usize| 0.3 * (f as f64 * 0.7 + phase + k as f64).sin();
            [means[0] + w(0), means[1] + w(1), means[2] + w(2)]
        })
        .collect()
}

/// The summary of `base` (named hinge) against `model` (named anatomical).
fn sentence(base: &[[f64; 3]], model: &[[f64; 3]], names: [&str; 2]) -> String {
    let (a, b) = (hand_solution(base), hand_solution(model));
    let runs = [
        ModelRun {
            name: names[0],
            source: names[0],
            solution: &a,
            regions: &REGIONS,
        },
        ModelRun {
            name: names[1],
            source: names[1],
            solution: &b,
            regions: &REGIONS,
        },
    ];
    compare("hand-made", false, &runs).summary
}

/// The mean over frames of the per-frame RMS (mm).
fn mean_rms(e: &[[f64; 3]]) -> f64 {
    e.iter()
        .map(|r| (r.iter().map(|v| v * v).sum::<f64>() / 3.0).sqrt())
        .sum::<f64>()
        / e.len() as f64
}

/// Each marker's share (per cent) of the net change in summed squared RMS, `Σ base² − model²`,
/// computed from the errors directly.
fn shares(base: &[[f64; 3]], model: &[[f64; 3]]) -> [f64; 3] {
    let ms = |e: &[[f64; 3]], k: usize| e.iter().map(|r| r[k] * r[k]).sum::<f64>() / e.len() as f64;
    let red: Vec<f64> = (0..3).map(|k| ms(base, k) - ms(model, k)).collect();
    let total: f64 = red.iter().sum();
    [0, 1, 2].map(|k| 100.0 * red[k] / total)
}

#[test]
fn issue_0010_compare_sentence_names_the_knee_when_the_model_wins() {
    let base = errors([2.0, 10.0, 3.0], 0.0);
    let model = errors([2.0, 2.0, 3.0], 1.3);
    let s = sentence(&base, &model, ["hinge", "anatomical"]);
    let knee = shares(&base, &model)[1];
    let gain = mean_rms(&base) - mean_rms(&model);
    assert!(
        s.contains(&format!(
            "The anatomical model fits {gain:.1} mm better than the hinge model"
        )),
        "{s}"
    );
    let clause = format!(
        "the improvement comes mostly from the knee (RKNE) markers ({knee:.0} % of the reduction in squared error)"
    );
    assert!(s.contains(&clause), "wanted {clause:?} in {s}");
}

/// The issue's case: the baseline wins because of the knee, while the model is a little better
/// at the foot. The old sentence named the foot ("… from the foot markers (39 % …)").
#[test]
fn issue_0010_compare_sentence_names_the_knee_when_the_baseline_wins() {
    let base = errors([2.0, 2.0, 6.0], 0.0);
    let model = errors([2.0, 10.0, 3.0], 1.3);
    let s = sentence(&base, &model, ["hinge", "anatomical"]);
    let sh = shares(&base, &model);
    assert!(
        sh[1] > 100.0 && sh[2] < 0.0,
        "the foot goes the other way: {sh:?}"
    );
    assert!(
        s.contains("The hinge model fits") && s.contains("better than the anatomical model"),
        "{s}"
    );
    let clause = format!(
        "the difference comes mostly from the knee (RKNE) markers ({:.0} % of the anatomical model's excess squared error)",
        sh[1]
    );
    assert!(s.contains(&clause), "wanted {clause:?} in {s}");
    assert!(!s.contains("from the foot"), "{s}");
    // The foot, where the losing model is better, is named as such.
    assert!(
        s.contains("The anatomical model fits better at RHEE."),
        "{s}"
    );

    // The same pair in the other order: the same winner, region and share.
    let swapped = sentence(&model, &base, ["anatomical", "hinge"]);
    assert!(
        swapped.contains("The hinge model fits") && swapped.contains("better than the anatomical"),
        "{swapped}"
    );
    let clause = format!(
        "the improvement comes mostly from the knee (RKNE) markers ({:.0} % of the reduction in squared error)",
        sh[1]
    );
    assert!(swapped.contains(&clause), "wanted {clause:?} in {swapped}");
}

#[test]
fn issue_0010_compare_sentence_calls_identical_fits_a_tie() {
    let e = errors([2.0, 5.0, 3.0], 0.0);
    let s = sentence(&e, &e, ["hinge", "anatomical"]);
    assert!(
        s.contains("The anatomical and hinge models fit equally well on average (per-frame RMS difference +0.00 mm"),
        "{s}"
    );
    assert!(
        !s.contains("better than") && !s.contains("comes mostly from"),
        "{s}"
    );
}

/// Mixed: one model has the lower per-frame RMS on average, the other the lower summed squared
/// error (a few large errors weigh more in squares). No region is named as driving it.
#[test]
fn issue_0010_compare_sentence_says_when_the_squared_error_disagrees() {
    let base = errors([5.0, 5.0, 5.0], 0.0);
    let model: Vec<[f64; 3]> = (0..FRAMES)
        .map(|f| if f % 10 == 9 { [20.0; 3] } else { [3.0; 3] })
        .collect();
    assert!(mean_rms(&model) < mean_rms(&base));
    assert!(
        shares(&base, &model).iter().all(|s| *s > 0.0),
        "net change is an increase"
    );
    let s = sentence(&base, &model, ["hinge", "anatomical"]);
    assert!(s.contains("The anatomical model fits 0."), "{s}");
    assert!(
        s.contains("; by summed squared marker error, though, the hinge model fits better."),
        "{s}"
    );
    assert!(!s.contains("comes mostly from"), "{s}");
}

/// On real output: the bundled walk with the models in the other order (anatomical as the
/// baseline) names the same regions as the forward comparison.
#[test]
fn issue_0010_compare_on_the_bundled_walk_with_the_better_model_as_baseline() {
    let out = tmp("compare-reversed");
    let o = anatomik()
        .args([
            "compare",
            BUNDLED,
            "--models",
            "anatomical,hinge",
            "--to",
            "1.2",
            "--quiet",
        ])
        .arg("--out")
        .arg(&*out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let c = read_json(&out.join("compare.json"));
    let s = c["summary"].as_str().unwrap();
    assert!(s.contains("The anatomical model fits"), "{s}");
    assert!(s.contains("better than the hinge model"), "{s}");
    // The regions named are the two with the largest shares of the net change.
    let mut regions: Vec<(String, f64)> = c["comparisons"][0]["regions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            (
                r["region"].as_str().unwrap().into(),
                r["share"].as_f64().unwrap(),
            )
        })
        .collect();
    regions.sort_by(|x, y| y.1.total_cmp(&x.1));
    let clause = s
        .split("the difference comes mostly from the ")
        .nth(1)
        .unwrap_or_else(|| panic!("no drivers clause: {s}"));
    let first = &regions[0];
    assert!(
        first.1 > 0.0 && clause.starts_with(&format!("{} (", first.0)),
        "{regions:?} vs {clause}"
    );
    assert!(
        clause.contains(&format!("{:.0} %", first.1 * 100.0)),
        "{clause}"
    );
    assert!(
        clause.contains("of the hinge model's excess squared error"),
        "{clause}"
    );
    assert!(
        ["knee", "foot"].contains(&first.0.as_str()),
        "the hinge model's excess is at the knee or foot: {regions:?}"
    );
}
