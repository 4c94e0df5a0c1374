//! Issue #18: the interactive 3D view (`report::view`, `anatomik view`, report.html).
//!
//! - The page opens in headless Chromium (SwiftShader WebGL) with no console message at all, its
//!   viewer reports ready, the 3D canvas is not blank, two slider positions (`#t=`) give
//!   different pictures, and the axis overlay draws (magenta knee-axis pixels appear with the
//!   axes on and go with `&axes=0`). Skips with a notice when `/usr/bin/chromium` is absent,
//!   fails under `CI=true` (`report_browser::chromium`).
//! - The knee axis written into the page agrees with the figure's FK within 1e-6 at 0°, 60° and
//!   120° flexion: the oracle is the exact marker Jacobian (public API) of three points on the
//!   tibia, whose velocities per unit knee flexion give the tibia's screw.
//! - A 3 000-frame two-model page stays under 10 MB.

use std::path::Path;
use std::process::Command;

use anatomik::ik::{FrameReport, FrameStatus, MarkerSet, TrialSolution};
use anatomik::io::{LengthUnit, MarkerTrajectories, PointKind, UnitSource, UpAxis};
use anatomik::kinematics::{forward_kinematics, marker_jacobian};
use anatomik::math::{Iso3, Real, Vec3};
use anatomik::model::{Figure, Marker, Quantity};
use anatomik::report::view::{AxisKind, ViewRun, build, decode_axes, view_from_html, view_html};

use crate::cli::anatomik;
use crate::compare::{BUNDLED, tmp};

// ---- the browser harness -------------------------------------------------------------------------

/// Chromium with SwiftShader WebGL, headless, in a profile below `dir`; console messages are
/// logged to stderr (`INFO:CONSOLE`).
fn chromium_cmd(browser: &Path, dir: &Path, size: (u32, u32)) -> Command {
    let mut c = Command::new(browser);
    c.args([
        "--headless",
        "--no-sandbox",
        "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--hide-scrollbars",
        "--enable-logging=stderr",
        "--v=0",
        "--virtual-time-budget=8000",
    ])
    .arg(format!("--window-size={},{}", size.0, size.1))
    .arg(format!("--user-data-dir={}", dir.join("profile").display()));
    c
}

/// The page's console lines (any level) and its DOM after the scripts ran.
fn load(browser: &Path, dir: &Path, url: &str) -> (Vec<String>, String) {
    let o = chromium_cmd(browser, dir, (1200, 1000))
        .arg("--dump-dom")
        .arg(url)
        .output()
        .unwrap();
    let console = String::from_utf8_lossy(&o.stderr)
        .lines()
        .filter(|l| l.contains(":CONSOLE"))
        .map(str::to_string)
        .collect();
    (console, String::from_utf8_lossy(&o.stdout).into_owned())
}

/// An RGB screenshot of `url` (1200 × 1000).
struct Shot {
    w: usize,
    px: Vec<[u8; 3]>,
}

fn shot(browser: &Path, dir: &Path, url: &str, name: &str) -> Shot {
    let file = dir.join(name);
    let o = chromium_cmd(browser, dir, (1200, 1000))
        .arg(format!("--screenshot={}", file.display()))
        .arg(url)
        .output()
        .unwrap();
    assert!(
        file.exists(),
        "no screenshot of {url}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&file).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let ch = info.color_type.samples();
    let px = buf[..info.buffer_size()]
        .chunks(ch)
        .map(|p| [p[0], p[1], p[2]])
        .collect();
    if let Some(keep) = std::env::var_os("ANATOMIK_VIEW_SHOTS") {
        std::fs::copy(&file, Path::new(&keep).join(name)).unwrap();
    }
    Shot {
        w: info.width as usize,
        px,
    }
}

impl Shot {
    /// The rows of the 3D stage: those mostly of the scene's background (#f4f5f7).
    fn stage_rows(&self) -> std::ops::Range<usize> {
        let bg = |p: &[u8; 3]| {
            (p[0] as i32 - 244).abs() <= 2
                && (p[1] as i32 - 245).abs() <= 2
                && (p[2] as i32 - 247).abs() <= 2
        };
        let rows: Vec<usize> = self
            .px
            .chunks(self.w)
            .enumerate()
            .filter(|(_, r)| r.iter().filter(|p| bg(p)).count() * 5 > r.len() * 2)
            .map(|(i, _)| i)
            .collect();
        assert!(
            rows.len() > 200,
            "no 3D stage in the screenshot ({} rows)",
            rows.len()
        );
        rows[0]..rows[rows.len() - 1] + 1
    }

    fn stage(&self) -> &[[u8; 3]] {
        let r = self.stage_rows();
        &self.px[r.start * self.w..r.end * self.w]
    }

    fn magenta(&self) -> usize {
        self.stage()
            .iter()
            .filter(|p| p[0] > 200 && p[1] < 90 && p[2] > 200)
            .count()
    }
}

/// Pixels of the stage that differ by more than 30 in some channel.
fn changed(a: &Shot, b: &Shot) -> usize {
    let (sa, sb) = (a.stage(), b.stage());
    assert_eq!(
        sa.len(),
        sb.len(),
        "the stage moved between the screenshots"
    );
    sa.iter()
        .zip(sb)
        .filter(|(p, q)| (0..3).any(|k| (p[k] as i32 - q[k] as i32).abs() > 30))
        .count()
}

/// Checks a view page in the browser: no console message, the viewer ready, a drawn stage
/// that changes between `t_a` and `t_b`, and the axis overlay. Returns the stage's changed
/// pixels and the magenta pixels with and without axes.
fn check_page(
    browser: &Path,
    dir: &Path,
    page: &Path,
    t_a: f64,
    t_b: f64,
) -> (usize, usize, usize) {
    let url = format!("file://{}", page.display());
    let (console, dom) = load(browser, dir, &format!("{url}#t={t_a}"));
    assert!(
        console.is_empty(),
        "console messages:\n{}",
        console.join("\n")
    );
    assert!(
        dom.contains("id=\"anatomik-view\"") && dom.contains("data-ready=\"1\""),
        "the viewer did not report ready"
    );
    let a = shot(browser, dir, &format!("{url}#t={t_a}"), "view_a.png");
    let b = shot(browser, dir, &format!("{url}#t={t_b}"), "view_b.png");
    let off = shot(
        browser,
        dir,
        &format!("{url}#t={t_b}&axes=0"),
        "view_no_axes.png",
    );
    // Not blank: the figure, markers and grid put many non-background pixels on the stage.
    let stage = b.stage();
    let drawn = stage
        .iter()
        .filter(|p| (p[0] as i32 - 244).abs() + (p[2] as i32 - 247).abs() > 40)
        .count();
    assert!(drawn > 2000, "stage nearly blank: {drawn} drawn pixels");
    let moved = changed(&a, &b);
    assert!(
        moved > 500,
        "t={t_a} and t={t_b} look the same: {moved} pixels changed"
    );
    let (on, none) = (b.magenta(), off.magenta());
    assert!(
        on > none + 150,
        "axis overlay: {on} magenta pixels with axes, {none} without"
    );
    (moved, on, none)
}

// ---- the bundled trial and subject01 ------------------------------------------------------------

#[test]
fn issue_18_view_of_the_bundled_trial_opens_in_chromium() {
    let Some(browser) = crate::report_browser::chromium() else {
        return;
    };
    let dir = tmp("view-bundled");
    let out = dir.join("out");
    let o = anatomik()
        .args([
            "view",
            BUNDLED,
            "--compare",
            "hinge,anatomical",
            "--to",
            "1.5",
        ])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let page = out.join("view.html");
    let html = std::fs::read_to_string(&page).unwrap();
    assert!(
        !html.contains("http://") && !html.contains("https://cdn"),
        "the page fetches nothing"
    );
    let view = view_from_html(&html).unwrap();
    assert_eq!(view.models.len(), 2);
    assert_eq!(view.time.len(), 151);
    let (moved, on, none) = check_page(browser, &dir, &page, 0.3, 1.0);
    eprintln!(
        "bundled view: {moved} stage pixels change between t=0.3 and 1.0; magenta {on} with axes, {none} without"
    );
}

#[test]
fn issue_18_view_of_subject01_compare_output_opens_in_chromium() {
    let Some(data) = crate::common::data("opensim_gait2354") else {
        return;
    };
    let Some(browser) = crate::report_browser::chromium() else {
        return;
    };
    let dir = tmp("view-subject01");
    let out = dir.join("cmp");
    let trial = data.join("subject01_walk1.trc");
    let o = anatomik()
        .arg("compare")
        .arg(&trial)
        .args([
            "--models",
            "hinge,anatomical",
            "--markerset",
            "gait2354",
            "--quiet",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // compare embeds the view in report.html, which also loads cleanly.
    let report = out.join("report.html");
    let (console, dom) = load(browser, &dir, &format!("file://{}#t=1.0", report.display()));
    assert!(
        console.is_empty(),
        "report.html console:\n{}",
        console.join("\n")
    );
    assert!(
        dom.contains("data-ready=\"1\""),
        "report.html: the viewer did not report ready"
    );
    assert!(
        dom.contains("class=\"av-cursor\""),
        "report.html: no time cursor over the residual plot"
    );
    // `anatomik view OUT_DIR` re-solves with the calibrated models compare wrote.
    let o = anatomik()
        .arg("view")
        .arg(&out)
        .args(["--markerset", "gait2354"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let page = out.join("view.html");
    let view = view_from_html(&std::fs::read_to_string(&page).unwrap()).unwrap();
    let names: Vec<&str> = view.models.iter().map(|m| m.name.as_str()).collect();
    assert_eq!(names, ["hinge", "anatomical"]);
    // The same solution as compare's: the mean per-frame RMS matches its summary.
    for m in &view.models {
        let s: serde_json::Value = serde_json::from_slice(
            &std::fs::read(out.join(format!("subject01_walk1_{}_summary.json", m.name))).unwrap(),
        )
        .unwrap();
        let rms: Vec<f64> = m.rms_mm.iter().flatten().map(|&v| v as f64).collect();
        let mean = rms.iter().sum::<f64>() / rms.len() as f64;
        let want = s["mean_rms_mm"].as_f64().unwrap();
        assert!(
            (mean - want).abs() < 0.01,
            "{}: view mean RMS {mean} mm, summary {want} mm",
            m.name
        );
    }
    let (moved, on, none) = check_page(browser, &dir, &page, 0.6, 1.4);
    eprintln!(
        "subject01 view: {moved} stage pixels change between t=0.6 and 1.4; magenta {on} with axes, {none} without"
    );
}

// ---- the axes written into the page ----------------------------------------------------------

/// A solution of `frames` given configurations, with the figure's own markers as the measured
/// ones (offset by `noise` m along x on every other label, so that errors are not all zero).
fn solution_of(fig: &Figure, qs: &[Vec<Real>], noise: Real) -> (TrialSolution, MarkerTrajectories) {
    let labels: Vec<String> = fig.markers().iter().map(|m| m.name.clone()).collect();
    let nl = labels.len();
    let mut data = fig.data();
    let mut positions = Vec::with_capacity(qs.len() * nl);
    let mut errors = Vec::with_capacity(qs.len());
    for q in qs {
        forward_kinematics(fig, &mut data, q);
        let mut row = Vec::with_capacity(nl);
        for (i, x) in data.markers().iter().enumerate() {
            let e = if i % 2 == 0 { noise } else { 0.0 };
            positions.push(x + Vec3::new(e, 0.0, 0.0));
            row.push(e);
        }
        errors.push(row);
    }
    let n = qs.len();
    let traj = MarkerTrajectories {
        kinds: vec![PointKind::Marker; nl],
        labels: labels.clone(),
        rate_hz: 100.0,
        time: (0..n).map(|f| f as Real / 100.0).collect(),
        positions,
        source_units: UnitSource::File(LengthUnit::M),
        up_axis: UpAxis::Y,
        first_sample: 0,
    };
    let rms = noise / 2f64.sqrt();
    let nq = fig.nq();
    let sol = TrialSolution {
        coordinates: fig.coordinates().iter().map(|c| c.name.clone()).collect(),
        quantities: fig.coordinates().iter().map(|c| c.quantity).collect(),
        q: qs.to_vec(),
        observed: vec![vec![true; nq]; n],
        secondary_names: Vec::new(),
        secondary_quantities: Vec::new(),
        secondary: vec![Vec::new(); n],
        coupled: Vec::new(),
        labels,
        camera_of: vec![None; nl],
        cameras: Vec::new(),
        errors,
        frames: (0..n)
            .map(|f| FrameReport {
                frame: f,
                time: f as Real / 100.0,
                status: FrameStatus::Solved,
                markers: nl,
                rms,
                max: noise,
                rms_px: Real::NAN,
                max_px: Real::NAN,
                worst: None,
                iterations: 1,
                termination: None,
                cold_start: false,
                objective: 0.0,
            })
            .collect(),
        never_observed: Vec::new(),
        bounds: vec![(Real::NEG_INFINITY, Real::INFINITY); nq],
        seconds: 0.0,
        warnings: Vec::new(),
    };
    (sol, traj)
}

/// The tibia's screw per unit knee flexion from the exact marker Jacobian of three points on
/// the tibia: the point on the axis nearest the tibia origin and the unit direction.
fn knee_screw_from_jacobian(fig: &Figure, q: &[Real], side: &str) -> (Vec3, Vec3) {
    let tibia = fig.link_id(&format!("tibia_{side}")).unwrap();
    let offsets = [
        Vec3::zeros(),
        Vec3::new(0.1, 0.0, 0.0),
        Vec3::new(0.0, 0.0, 0.1),
    ];
    let probes: Vec<Marker> = offsets
        .iter()
        .enumerate()
        .map(|(i, o)| Marker {
            name: format!("probe{i}"),
            link: tibia,
            offset: *o,
            fixed: true,
        })
        .collect();
    let f = fig.with_markers(probes).unwrap();
    let mut data = f.data();
    forward_kinematics(&f, &mut data, q);
    let mut jac = nalgebra::DMatrix::zeros(3 * f.markers().len(), f.nq());
    marker_jacobian(&f, &data, &mut jac);
    let c = f
        .coordinate_id(&format!("knee_flexion_{side}"))
        .unwrap()
        .index();
    // The probes come after the figure's own markers.
    let first = f.markers().len() - 3;
    let x: Vec<Vec3> = data.markers()[first..].to_vec();
    let v: Vec<Vec3> = (first..first + 3)
        .map(|k| Vec3::new(jac[(3 * k, c)], jac[(3 * k + 1, c)], jac[(3 * k + 2, c)]))
        .collect();
    // v_k = v_0 + ω × (x_k − x_0): two equations give ω (least squares over the 6 rows).
    let mut a = nalgebra::DMatrix::zeros(6, 3);
    let mut b = nalgebra::DVector::zeros(6);
    for k in 1..3 {
        let d = x[k] - x[0];
        // ω × d = −[d]× ω
        let skew = -d.cross_matrix();
        a.view_mut((3 * (k - 1), 0), (3, 3)).copy_from(&skew);
        b.rows_mut(3 * (k - 1), 3).copy_from(&(v[k] - v[0]));
    }
    let w = a.svd(true, true).solve(&b, 1e-14).unwrap();
    let w = Vec3::new(w[0], w[1], w[2]);
    let point = x[0] + w.cross(&v[0]) / w.norm_squared();
    (point, w.normalize())
}

#[test]
fn issue_18_knee_axis_in_the_page_matches_fk_at_0_60_120_degrees() {
    for model in ["anatomical", "hinge"] {
        let fig = Figure::builtin(model).unwrap();
        let knees: Vec<usize> = ["knee_flexion_r", "knee_flexion_l"]
            .iter()
            .map(|n| fig.coordinate_id(n).unwrap().index())
            .collect();
        let qs: Vec<Vec<Real>> = [0.0, 60.0, 120.0]
            .iter()
            .map(|deg: &Real| {
                let mut q = fig.default_q().as_slice().to_vec();
                for &k in &knees {
                    q[k] = deg.to_radians();
                }
                q
            })
            .collect();
        let (sol, traj) = solution_of(&fig, &qs, 0.002);
        let map = MarkerSet::identity(&fig)
            .resolve(&fig, &traj.labels, "identity")
            .unwrap();
        let runs = [ViewRun {
            name: model,
            figure: &fig,
            map: &map,
            solution: &sol,
            traj: &traj,
            world_from_lab: Iso3::identity(),
            label_swaps: &[],
        }];
        let page = view_html(&build("knee axes", &runs).unwrap());
        let view = view_from_html(&page).unwrap();
        let m = &view.models[0];
        let mut worst: Real = 0.0;
        for (f, deg) in [0.0, 60.0, 120.0].iter().enumerate() {
            let axes = decode_axes(m, f).unwrap();
            for side in ["r", "l"] {
                let k = m
                    .axes
                    .iter()
                    .position(|a| a.kind == AxisKind::Knee && a.joint == format!("knee_{side}"))
                    .unwrap_or_else(|| panic!("{model}: no knee_{side} axis"));
                let (p, u) = axes[k];
                let (p0, u0) = knee_screw_from_jacobian(&fig, &qs[f], side);
                let dp = (p - p0).norm();
                let du = (u - u0).norm();
                worst = worst.max(dp).max(du);
                assert!(
                    dp < 1e-6 && du < 1e-6,
                    "{model} knee_{side} at {deg}°: point off by {dp:.2e} m, direction by {du:.2e}"
                );
                assert!((u.norm() - 1.0).abs() < 1e-12);
            }
        }
        eprintln!("{model}: knee axis in the page vs the Jacobian's screw, worst {worst:.1e}");
    }
    // The anatomical knee's axis migrates with flexion (its helical table), the hinge's does not.
    let fig = Figure::builtin("anatomical").unwrap();
    let k = fig.coordinate_id("knee_flexion_r").unwrap().index();
    let mut q = fig.default_q().as_slice().to_vec();
    let (_, u0) = knee_screw_from_jacobian(&fig, &q, "r");
    q[k] = 120f64.to_radians();
    let (_, u1) = knee_screw_from_jacobian(&fig, &q, "r");
    let turn = u0.dot(&u1).clamp(-1.0, 1.0).acos().to_degrees();
    assert!(
        turn > 5.0,
        "the anatomical knee axis turns by {turn:.1}° over 0–120°"
    );
}

#[test]
fn issue_18_a_3000_frame_two_model_page_stays_under_10_mb() {
    let n = 3000;
    let figs: Vec<Figure> = ["hinge", "anatomical"]
        .iter()
        .map(|m| Figure::builtin(m).unwrap())
        .collect();
    let mut owned = Vec::new();
    for fig in &figs {
        // A walk-like sweep of every angle, the pelvis moving forward 1.2 m/s.
        let qs: Vec<Vec<Real>> = (0..n)
            .map(|f| {
                let t = f as Real / 100.0;
                let mut q = fig.default_q().as_slice().to_vec();
                for (c, coord) in fig.coordinates().iter().enumerate() {
                    let phase = c as Real * 0.7;
                    q[c] += match coord.quantity {
                        Quantity::Angle => 0.3 * (2.0 * std::f64::consts::PI * t + phase).sin(),
                        Quantity::Length if coord.name == "pelvis_tx" => 1.2 * t,
                        Quantity::Length => 0.0,
                    };
                }
                q
            })
            .collect();
        let (sol, traj) = solution_of(fig, &qs, 0.004);
        let map = MarkerSet::identity(fig)
            .resolve(fig, &traj.labels, "identity")
            .unwrap();
        owned.push((sol, traj, map));
    }
    let runs: Vec<ViewRun> = figs
        .iter()
        .zip(&owned)
        .zip(["hinge", "anatomical"])
        .map(|((fig, (sol, traj, map)), name)| ViewRun {
            name,
            figure: fig,
            map,
            solution: sol,
            traj,
            world_from_lab: Iso3::identity(),
            label_swaps: &[],
        })
        .collect();
    let view = build("3000 frames", &runs).unwrap();
    let page = view_html(&view);
    let mb = page.len() as f64 / 1e6;
    eprintln!(
        "a {n}-frame page with {} models: {mb:.2} MB (quantisation step {} m)",
        runs.len(),
        view.quantisation.step_m
    );
    assert!(mb < 10.0, "{mb:.2} MB");
    assert!((view.quantisation.step_m - 1e-3).abs() < 1e-15);
    // The quantised markers round-trip within the stated bound (half a step).
    let m = &view.models[1];
    let nl = m.labels.len();
    let codes = anatomik::report::view::unpack_frames(&m.measured, nl * 3).unwrap();
    let traj = &owned[1].1;
    let mut worst: Real = 0.0;
    for f in [0, n / 2, n - 1] {
        for j in 0..nl {
            let i = (f * nl + j) * 3;
            let c = &codes[i..i + 3];
            let back = view.quantisation.decode_point([c[0], c[1], c[2]]).unwrap();
            worst = worst.max((back - traj.get(f, j).unwrap()).amax());
        }
    }
    assert!(worst <= view.quantisation.bound_m + 1e-12, "{worst}");
}

#[test]
fn issue_18_view_of_the_4918_frame_lafan1_retarget_is_under_10_mb() {
    let Some(bvh) = crate::common::data("bvh/lafan1_walk4_subject1.bvh") else {
        return;
    };
    let dir = tmp("view-lafan1");
    let o = anatomik()
        .arg("view")
        .arg(&bvh)
        .args(["--model", "anatomical", "--quiet", "--out"])
        .arg(dir.join("out"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let html = std::fs::read_to_string(dir.join("out/view.html")).unwrap();
    let view = view_from_html(&html).unwrap();
    assert_eq!(view.time.len(), 4918);
    let mb = html.len() as f64 / 1e6;
    eprintln!(
        "LAFAN1 walk4 retarget view: {mb:.2} MB, step {} m",
        view.quantisation.step_m
    );
    assert!(mb < 10.0, "{mb:.2} MB");
}
