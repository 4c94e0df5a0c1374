//! Issue #10, memory: every reader stops at a documented size, XML entity amplification is
//! refused before expansion, `synth` checks its size before allocating, deep chains cost
//! O(links), and time-windowed reads of C3D and TRC files equal the whole read cut to the
//! window. Allocation counts are in the `memory` test binary (`tests/memory.rs`).

use std::io::ErrorKind;
use std::path::{Path, PathBuf};

use anatomik::ik::synthetic::{SynthError, SynthOptions, synth_size, synthesize};
use anatomik::ik::{IkOptions, MarkerSet, solve_trial};
use anatomik::io::c3d::{C3dReadOptions, read_c3d, read_c3d_bytes};
use anatomik::io::opensim_setup::{SetupError, parse_ik_setup, read_ik_setup};
use anatomik::io::osim::{OsimError, read_osim};
use anatomik::io::trc::{TrcReadOptions, read_trc, read_trc_from};
use anatomik::io::{MarkerTrajectories, TimeWindow, Warning};
use anatomik::limits::{
    MAX_HELICAL_STEPS, MAX_SYNTH_BYTES, MAX_TEXT_FILE_BYTES, MAX_TOML_FILE_BYTES,
};
use anatomik::model::{Figure, HelicalError, HelicalStep, HelicalTable, ModelFile};

use crate::cli::anatomik;

/// A temporary folder removed when dropped (also when the test panics).
pub struct TempDir(pub PathBuf);

impl TempDir {
    pub fn new(name: &str) -> TempDir {
        let d = std::env::temp_dir().join(format!("anatomik-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        TempDir(d)
    }

    pub fn path(&self, file: &str) -> PathBuf {
        self.0.join(file)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The kind of the `std::io::Error` an error wraps (its source), if any.
fn io_kind(e: &(dyn std::error::Error + 'static)) -> Option<ErrorKind> {
    e.source()?
        .downcast_ref::<std::io::Error>()
        .map(std::io::Error::kind)
}

// ---------------------------------------------------------------------------------------------
// XML entity amplification

#[test]
fn issue_0010_quadratic_osim_is_refused_before_expansion() {
    let Some(path) = crate::require_data!("robustness/quadratic.osim") else {
        return;
    };
    let e = read_osim(&path).unwrap_err();
    assert!(matches!(e, OsimError::XmlEntities { line: 2, .. }), "{e}");
    let msg = e.to_string();
    // The file, the place (the entity's declaration), the sizes and the reason.
    assert!(msg.starts_with(&format!("{}:2:", path.display())), "{msg}");
    for part in [
        "&a; (97.7 KiB) is referenced 20000 times",
        "1.9 GiB",
        "1 MiB",
        "amplification",
    ] {
        assert!(msg.contains(part), "{part:?} missing from: {msg}");
    }
}

#[test]
fn issue_0010_quadratic_setup_is_refused_before_expansion() {
    let Some(path) = crate::require_data!("robustness/quadratic_setup.xml") else {
        return;
    };
    let e = read_ik_setup(&path).unwrap_err();
    assert!(matches!(e, SetupError::XmlEntities { line: 2, .. }), "{e}");
    assert!(e.to_string().contains("quadratic_setup.xml:2:"), "{e}");
}

/// A setup whose tool name is `refs` references to `&b;` (each `&a;` × 10, `a` = 10 bytes),
/// and whose one marker task takes its name and weight from entities.
fn entity_setup(refs: usize) -> String {
    format!(
        "<?xml version=\"1.0\"?>\n<!DOCTYPE s [\n<!ENTITY a \"0123456789\">\n\
         <!ENTITY b \"&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;\">\n<!ENTITY m \"RASI\">\n\
         <!ENTITY w '2.5'>\n]>\n<OpenSimDocument><InverseKinematicsTool name=\"{}\">\n\
         <IKTaskSet><objects><IKMarkerTask name=\"&m;\"><weight>&w;</weight></IKMarkerTask>\
         </objects></IKTaskSet>\n</InverseKinematicsTool></OpenSimDocument>\n",
        "&b;".repeat(refs)
    )
}

#[test]
fn issue_0010_entities_within_the_budget_expand_and_nested_ones_are_counted() {
    let dir = Path::new(".");
    // 5 000 × 100 bytes = 0.5 MB of expansion: allowed, and expanded as XML says.
    let s = parse_ik_setup(&entity_setup(5000), "e.xml", dir).unwrap();
    assert_eq!(s.name.len(), 5000 * 100);
    assert!(s.name.starts_with("01234567890123456789"));
    assert_eq!(s.marker_tasks[0].name, "RASI");
    assert!((s.marker_tasks[0].weight - 2.5).abs() < 1e-15);
    // 20 000 × 100 bytes = 2 MB: refused, although the document is only 61 KB.
    let text = entity_setup(20_000);
    assert!(text.len() < 70_000);
    let e = parse_ik_setup(&text, "e.xml", dir).unwrap_err();
    assert!(matches!(e, SetupError::XmlEntities { line: 4, .. }), "{e}");
    assert!(e.to_string().contains("&b;"), "{e}");
}

// ---------------------------------------------------------------------------------------------
// Bounded whole-file reads

#[cfg(unix)]
#[test]
fn issue_0010_dev_zero_stops_at_the_size_limit_in_every_text_reader() {
    use anatomik::io::biomod::{BiomodOptions, read_biomod};
    let zero = Path::new("/dev/zero");
    let check = |what: &str, e: &(dyn std::error::Error + 'static), limit: &str| {
        let msg = e.to_string();
        assert_eq!(io_kind(e), Some(ErrorKind::FileTooLarge), "{what}: {msg}");
        assert!(
            msg.starts_with("/dev/zero") && msg.contains(limit),
            "{what}: {msg}"
        );
    };
    check(
        "model",
        &ModelFile::read(zero).unwrap_err(),
        "larger than 4 MiB, the limit for a TOML model",
    );
    check(
        "marker set",
        &MarkerSet::read(zero).unwrap_err(),
        "larger than 4 MiB, the limit for a marker set",
    );
    check(
        "osim",
        &read_osim(zero).unwrap_err(),
        "larger than 64 MiB, the limit for an OpenSim model",
    );
    let opts = BiomodOptions {
        repair: true,
        clamp_ranges: false,
    };
    check(
        "bioMod",
        &read_biomod(zero, &opts).unwrap_err(),
        "larger than 64 MiB, the limit for a bioMod model",
    );
    check(
        "setup",
        &read_ik_setup(zero).unwrap_err(),
        "larger than 64 MiB, the limit for an OpenSim IK setup",
    );
    let e = anatomik::batch::read_folder_settings(zero).unwrap_err();
    assert!(e.to_string().contains("larger than 4 MiB"), "{e}");
    // A setup whose task set is /dev/zero: the error names the setup, its line and the file.
    let tmp = TempDir::new("limits-taskset");
    let setup = tmp.path("setup.xml");
    std::fs::write(
        &setup,
        "<OpenSimDocument>\n<InverseKinematicsTool name=\"t\">\n\
         <IKTaskSet file=\"/dev/zero\"/>\n</InverseKinematicsTool>\n</OpenSimDocument>\n",
    )
    .unwrap();
    let e = read_ik_setup(&setup).unwrap_err();
    assert!(matches!(e, SetupError::TaskFile { line: 3, .. }), "{e}");
    check_contains(&e.to_string(), &["setup.xml:3", "/dev/zero", "64 MiB"]);
    // Line-based trial readers: the first line never ends.
    let e = read_trc(zero, &TrcReadOptions::default()).unwrap_err();
    assert_eq!(io_kind(&e), Some(ErrorKind::InvalidData), "{e}");
    check_contains(
        &e.to_string(),
        &["/dev/zero", "line 1 is longer than 16 MiB"],
    );
    let e = anatomik::io::mot::read_mot(zero).unwrap_err();
    check_contains(
        &e.to_string(),
        &["/dev/zero", "line 1 is longer than 16 MiB"],
    );
}

fn check_contains(msg: &str, parts: &[&str]) {
    for p in parts {
        assert!(msg.contains(p), "{p:?} missing from: {msg}");
    }
}

#[test]
fn issue_0010_a_file_over_the_limit_is_refused_by_its_size_alone() {
    let tmp = TempDir::new("limits-sparse");
    // Sparse files: their size is over the limit, their content is nothing (never read).
    let toml = tmp.path("big.toml");
    std::fs::File::create(&toml)
        .unwrap()
        .set_len(MAX_TOML_FILE_BYTES + 1)
        .unwrap();
    let e = ModelFile::read(&toml).unwrap_err();
    assert_eq!(io_kind(&e), Some(ErrorKind::FileTooLarge), "{e}");
    let osim = tmp.path("big.osim");
    std::fs::File::create(&osim)
        .unwrap()
        .set_len(MAX_TEXT_FILE_BYTES + 1)
        .unwrap();
    let e = read_osim(&osim).unwrap_err();
    assert_eq!(io_kind(&e), Some(ErrorKind::FileTooLarge), "{e}");
    // At the limit is not over it: a TOML file of exactly 4 MiB is read (and then parsed).
    let ok = tmp.path("edge.toml");
    let mut text = "[figure]\nname = \"x\"\n".to_string();
    text.push_str(&"#".repeat(MAX_TOML_FILE_BYTES as usize - text.len()));
    std::fs::write(&ok, &text).unwrap();
    match ModelFile::read(&ok) {
        Ok(_) | Err(anatomik::model::ModelError::Syntax { .. }) => {}
        Err(e) => panic!("a file of exactly the limit must be read: {e}"),
    }
}

// ---------------------------------------------------------------------------------------------
// synth

#[test]
fn issue_0010_synth_checks_its_size_before_allocating() {
    let fig = Figure::builtin("anatomical").unwrap();
    let huge = SynthOptions {
        seconds: 3600.0,
        rate_hz: 10_000.0,
        ..SynthOptions::default()
    };
    let e = synthesize(&fig, &huge).unwrap_err();
    let SynthError::TooLarge {
        frames,
        markers,
        bytes,
        limit,
    } = e
    else {
        panic!("{e}");
    };
    assert_eq!(frames, 36_000_000);
    assert_eq!(markers, fig.markers().len());
    assert_eq!(limit, MAX_SYNTH_BYTES);
    // At least the two copies of the markers (24 bytes a sample).
    assert!(bytes >= frames * 2 * markers as u64 * 24, "{bytes}");
    check_contains(
        &e.to_string(),
        &["36000000 frames", "GiB", "more than the 2 GiB limit"],
    );
    // The estimate is what a trial really holds: its buffers, counted from their lengths.
    let small = SynthOptions {
        seconds: 0.25,
        ..SynthOptions::default()
    };
    let t = synthesize(&fig, &small).unwrap();
    let vec = std::mem::size_of::<Vec<f64>>();
    let held = 24 * (t.markers.positions.len() + t.clean.positions.len())
        + 8 * (t.markers.time.len() + t.clean.time.len())
        + t.q.iter().map(|r| vec + 8 * r.len()).sum::<usize>()
        + t.secondary.iter().map(|r| vec + 8 * r.len()).sum::<usize>();
    assert_eq!(synth_size(&fig, &small).unwrap(), (25, held as u64));
    // The documented limits allow an hour at 100 Hz (docs/formats.md § Size limits).
    let hour = SynthOptions {
        seconds: 3600.0,
        ..SynthOptions::default()
    };
    let (frames, bytes) = synth_size(&fig, &hour).unwrap();
    eprintln!("synth_size(anatomical, 3600 s, 100 Hz) = {frames} frames, {bytes} bytes");
    assert!(frames == 360_000 && bytes < MAX_SYNTH_BYTES, "{bytes}");
    // Options that are not positive and finite are refused by name.
    let bad = SynthOptions {
        rate_hz: f64::NAN,
        ..SynthOptions::default()
    };
    assert!(matches!(
        synthesize(&fig, &bad),
        Err(SynthError::InvalidOption {
            field: "rate_hz",
            ..
        })
    ));
}

// ---------------------------------------------------------------------------------------------
// Helical tables

#[test]
fn issue_0010_helical_tables_longer_than_the_cap_are_refused() {
    let step = HelicalStep {
        screw: anatomik::math::Screw {
            axis: nalgebra::Vector3::z_axis(),
            point: nalgebra::Vector3::zeros(),
            pitch: 0.0,
        },
        angle: 1e-4,
        slide: 0.0,
    };
    let table = |steps: usize| {
        let knots = (0..=steps).map(|i| i as f64 * 1e-4).collect();
        HelicalTable::new(knots, vec![step; steps], nalgebra::Isometry3::identity())
    };
    assert!(table(MAX_HELICAL_STEPS).is_ok());
    assert_eq!(
        table(MAX_HELICAL_STEPS + 1).unwrap_err(),
        HelicalError::TooManySteps {
            steps: MAX_HELICAL_STEPS + 1,
            limit: MAX_HELICAL_STEPS
        }
    );
    // Through a model file, the error names the file and the motion.
    let n = MAX_HELICAL_STEPS + 1;
    let mut text = String::from(
        "[figure]\nname = \"h\"\n[[link]]\nname = \"a\"\n[link.joint]\nname = \"ja\"\n\
         [[link.joint.coordinate]]\nname = \"q\"\nrange = [0.0, 1.0]\n\
         [[link.joint.motion]]\ncoordinate = \"q\"\n[link.joint.motion.helical]\nknots = [",
    );
    let knots: Vec<String> = (0..=n)
        .map(|i| format!("{}", i as f64 / n as f64))
        .collect();
    text.push_str(&knots.join(","));
    text.push_str("]\nsteps = [");
    let s = format!(
        "{{axis = [0.0, 0.0, 1.0], point = [0.0, 0.0, 0.0], angle = {}, slide = 0.0}},",
        1.0 / n as f64
    );
    text.push_str(&s.repeat(n));
    text.push_str("]\n");
    let e = ModelFile::parse(&text, "h.toml")
        .unwrap()
        .build("h.toml")
        .unwrap_err();
    check_contains(
        &e.to_string(),
        &["h.toml", "motion \"q\"", "10001 steps, more than the 10000"],
    );
}

// ---------------------------------------------------------------------------------------------
// Deep chains

/// A TOML chain of `n` links: every third joint is a fixed offset (no motion), the others
/// turn about x or z; one coordinate, `c`, also drives a second motion on every 7th joint (a
/// coordinate acting on several links); a marker on every link if `every` is 1, else on
/// every `every`-th.
pub fn chain_model(n: usize, every: usize) -> String {
    let mut s = String::from("[figure]\nname = \"chain\"\n[units]\nangle = \"rad\"\n");
    s.push_str(
        "[[link]]\nname = \"l0\"\n[link.joint]\nname = \"j0\"\n\
         [[link.joint.coordinate]]\nname = \"c\"\n\
         [[link.joint.motion]]\ncoordinate = \"c\"\n[link.joint.motion.rotation]\naxis = [0, 1, 0]\n",
    );
    for i in 1..n {
        s.push_str(&format!(
            "[[link]]\nname = \"l{i}\"\nparent = \"l{}\"\n[link.joint]\nname = \"j{i}\"\n\
             [link.joint.frame]\ntranslation = [0.003, 0.01, 0.002]\n",
            i - 1
        ));
        if i % 3 != 2 {
            let axis = if i % 2 == 0 { "[1, 0, 0]" } else { "[0, 0, 1]" };
            s.push_str(&format!(
                "[[link.joint.coordinate]]\nname = \"q{i}\"\n\
                 [[link.joint.motion]]\ncoordinate = \"q{i}\"\n[link.joint.motion.rotation]\naxis = {axis}\n"
            ));
        }
        if i % 7 == 0 {
            s.push_str(&format!(
                "[[link.joint.motion]]\nname = \"c{i}\"\ncoordinate = \"c\"\n\
                 [link.joint.motion.rotation]\naxis = [0, 1, 0]\n"
            ));
        }
    }
    for i in (0..n).step_by(every) {
        s.push_str(&format!(
            "[[marker]]\nname = \"m{i}\"\nlink = \"l{i}\"\noffset = [0.01, 0.02, 0.0]\n"
        ));
    }
    s
}

#[test]
fn issue_0010_deep_chain_jacobians_match_finite_differences() {
    // 500 links with a marker on each: the flattened supports would hold ~83 000 entries, so
    // the figure walks its O(links) table; one marker every 50 links: flattened.
    let walk = ModelFile::parse(&chain_model(500, 1), "walk")
        .unwrap()
        .build("walk")
        .unwrap()
        .0;
    let flat = ModelFile::parse(&chain_model(500, 50), "flat")
        .unwrap()
        .build("flat")
        .unwrap()
        .0;
    let q: Vec<f64> = (0..walk.nq())
        .map(|i| 0.3 * ((i as f64) * 0.7).sin())
        .collect();
    crate::kinematics::check_jacobian(&walk, &q).unwrap();
    crate::kinematics::check_jacobian(&flat, &q).unwrap();
    // The same markers get the same rows either way (up to summation order).
    let jac = |fig: &Figure| {
        let mut data = fig.data();
        anatomik::kinematics::forward_kinematics(fig, &mut data, &q);
        let mut j = nalgebra::DMatrix::zeros(3 * fig.markers().len(), fig.nq());
        anatomik::kinematics::marker_jacobian(fig, &data, &mut j);
        j
    };
    let (jw, jf) = (jac(&walk), jac(&flat));
    for (k, m) in flat.markers().iter().enumerate() {
        let w = walk.marker_id(&m.name).unwrap().index();
        for r in 0..3 {
            for c in 0..flat.nq() {
                let (a, b) = (jf[(3 * k + r, c)], jw[(3 * w + r, c)]);
                assert!(
                    (a - b).abs() <= 1e-12 * (1.0 + a.abs()),
                    "{}: {a} vs {b}",
                    m.name
                );
            }
        }
    }
}

#[test]
fn issue_0010_model_check_prints_a_deep_chain_without_quadratic_output() {
    let tmp = TempDir::new("limits-chain");
    let path = tmp.path("chain.toml");
    std::fs::write(&path, chain_model(3000, 100)).unwrap();
    let out = anatomik()
        .args(["model", "check", path.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("3000 links"), "{}", &text[..200]);
    // Indentation stops at depth 100; deeper links show their depth.
    assert!(text.contains("[depth 2999] l2999 (joint j2999)"));
    let widest = text.lines().map(|l| l.len()).max().unwrap();
    assert!(widest < 400, "{widest}");
    // At most ~1 KB a link (three lines of ≤ 200 spaces and the text); an indentation growing
    // with the depth would print 3 lines × 2 · depth spaces: 27 MB.
    assert!(text.len() < 3000 * 1000, "{}", text.len());
}

// ---------------------------------------------------------------------------------------------
// Time-windowed reads

/// `whole` cut to `range`, as a reader given the window should return it.
fn cut(whole: &MarkerTrajectories, range: std::ops::Range<usize>) -> MarkerTrajectories {
    let n = whole.num_points();
    MarkerTrajectories {
        time: whole.time[range.clone()].to_vec(),
        positions: whole.positions[range.start * n..range.end * n].to_vec(),
        first_sample: range.start,
        ..whole.clone()
    }
}

fn assert_same(name: &str, a: &MarkerTrajectories, b: &MarkerTrajectories) {
    assert_eq!(a.labels, b.labels, "{name}");
    assert_eq!(a.kinds, b.kinds, "{name}");
    assert_eq!(a.first_sample, b.first_sample, "{name}");
    assert_eq!(a.time.len(), b.time.len(), "{name}");
    assert!(
        a.time
            .iter()
            .zip(&b.time)
            .all(|(x, y)| x.to_bits() == y.to_bits()),
        "{name}: times differ"
    );
    assert!(
        a.rate_hz.to_bits() == b.rate_hz.to_bits(),
        "{name}: rate {} vs {}",
        a.rate_hz,
        b.rate_hz
    );
    let same = |x: f64, y: f64| x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan());
    for (i, (p, q)) in a.positions.iter().zip(&b.positions).enumerate() {
        assert!(
            (0..3).all(|k| same(p[k], q[k])),
            "{name}: sample {i}: {p:?} vs {q:?}"
        );
    }
    assert_eq!(a.source_units, b.source_units, "{name}");
    assert_eq!(a.up_axis, b.up_axis, "{name}");
}

/// Windows over a trial of `n` samples at `rate` from `t0`: inside, at both ends, beyond them,
/// reversed, one-sided, between samples, and non-finite bounds (no bound).
fn windows(t0: f64, n: usize, rate: f64) -> Vec<TimeWindow> {
    let t = |i: f64| Some(t0 + i / rate);
    let last = (n - 1) as f64;
    vec![
        TimeWindow::default(),
        TimeWindow {
            from: t(0.0),
            to: t(last.min(9.0)),
        },
        TimeWindow {
            from: t((last / 3.0).floor() + 0.2),
            to: t((last / 2.0).floor() - 0.3),
        },
        TimeWindow {
            from: t(last - 4.4),
            to: t(last + 100.0),
        },
        TimeWindow {
            from: t(-50.0),
            to: t(2.5),
        },
        TimeWindow {
            from: t(last / 2.0),
            to: None,
        },
        TimeWindow {
            from: None,
            to: t(last / 4.0),
        },
        TimeWindow {
            from: t(last / 2.0),
            to: t(last / 4.0),
        },
        TimeWindow {
            from: t(last + 10.0),
            to: t(last + 20.0),
        },
        TimeWindow {
            from: Some(f64::NAN),
            to: Some(f64::INFINITY),
        },
    ]
}

#[test]
fn issue_0010_windowed_c3d_reads_equal_the_whole_read_cut_to_the_window() {
    let Some(dir) = crate::require_data!("c3d") else {
        return;
    };
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "c3d"))
        .collect();
    files.sort();
    let mut checked = 0;
    for path in &files {
        let bytes = std::fs::read(path).unwrap();
        let name = path.display().to_string();
        let Ok((whole, _)) = read_c3d_bytes(&bytes, &name, &C3dReadOptions::default()) else {
            continue; // files the reader refuses are refused the same way (below)
        };
        if whole.num_samples() == 0 {
            continue;
        }
        // Unit and up axis fixed to the whole read's: judged on a window, they may differ.
        let base = C3dReadOptions {
            units: Some(whole.source_units.unit()),
            up_axis: Some(whole.up_axis),
            ..C3dReadOptions::default()
        };
        let (whole, _) = read_c3d_bytes(&bytes, &name, &base).unwrap();
        for w in windows(whole.time[0], whole.num_samples(), whole.rate_hz) {
            let opts = C3dReadOptions {
                window: w,
                ..base.clone()
            };
            let (part, _) = read_c3d(path, &opts).unwrap();
            assert_same(
                &format!("{name} {w:?}"),
                &part,
                &cut(&whole, w.select(&whole.time)),
            );
            checked += 1;
        }
    }
    assert!(checked >= 30 * 10, "{checked}");
    // Refusals are the same as for the whole file.
    for path in &files {
        let bytes = std::fs::read(path).unwrap();
        let name = path.display().to_string();
        let a = read_c3d_bytes(&bytes, &name, &C3dReadOptions::default()).map(|_| ());
        let b = read_c3d(path, &C3dReadOptions::default()).map(|_| ());
        assert_eq!(
            a.map_err(|e| e.to_string()),
            b.map_err(|e| e.to_string()),
            "{name}"
        );
    }
}

#[test]
fn issue_0010_windowed_c3d_reads_of_reproducers_match_too() {
    // Headers that do not locate the data sensibly are read whole: same result.
    for rel in [
        "robustness/hang_pig_motion3_datastart1000.c3d",
        "robustness/hang_pycgm_movement_scale_plus1.c3d",
        "robustness/hang_gait_pig_cut.c3d",
        "robustness/coords_1e30_no_warning.c3d",
    ] {
        let Some(path) = crate::require_data!(rel) else {
            return;
        };
        let bytes = std::fs::read(&path).unwrap();
        let w = TimeWindow {
            from: None,
            to: Some(0.05),
        };
        let opts = C3dReadOptions {
            window: w,
            ..C3dReadOptions::default()
        };
        let a = read_c3d_bytes(&bytes, rel, &opts).map(|(t, w)| (t.time, t.labels, w));
        let b = read_c3d(&path, &opts).map(|(t, w)| (t.time, t.labels, w));
        match (a, b) {
            (Ok(a), Ok(b)) => assert_eq!(a, b, "{rel}"),
            (Err(a), Err(b)) => assert_eq!(
                a.to_string().replace(rel, ""),
                b.to_string().replace(&path.display().to_string(), ""),
                "{rel}"
            ),
            (a, b) => panic!("{rel}: {:?} vs {:?}", a.is_ok(), b.is_ok()),
        }
    }
}

#[test]
fn issue_0010_windowed_trc_reads_equal_the_whole_read_cut_to_the_window() {
    let Some(root) = anatomik_data_root() else {
        return;
    };
    let mut files = vec![
        root.join("opensim_gait2354/subject01_walk1.trc"),
        root.join("opensim_gait2354/subject01_static.trc"),
        root.join("opensim_gait2354/opensim_core_ik_test/subject01_synthetic_marker_data.trc"),
        root.join("video2d/pose2sim_demo/pose-3d/S00_P00_T01_BalancingTrial_0-100.trc"),
    ];
    for e in std::fs::read_dir(root.join("trc")).unwrap() {
        files.push(e.unwrap().path());
    }
    files.retain(|p| p.extension().is_some_and(|e| e == "trc"));
    let mut checked = 0;
    for path in &files {
        let name = path.display().to_string();
        let (whole, _) = read_trc(path, &TrcReadOptions::default()).unwrap();
        let base = TrcReadOptions {
            units: Some(whole.source_units.unit()),
            ..TrcReadOptions::default()
        };
        let (whole, _) = read_trc(path, &base).unwrap();
        for w in windows(whole.time[0], whole.num_samples(), whole.rate_hz) {
            let (part, _) = read_trc(path, &TrcReadOptions { window: w, ..base }).unwrap();
            // The rate comes from DataRate in these files; the rest must be the cut.
            assert_same(
                &format!("{name} {w:?}"),
                &part,
                &cut(&whole, w.select(&whole.time)),
            );
            checked += 1;
        }
    }
    assert!(checked >= 7 * 10, "{checked}");
}

fn anatomik_data_root() -> Option<PathBuf> {
    crate::require_data!("trc").map(|p| p.parent().unwrap().to_path_buf())
}

/// A TRC of `n` rows at 100 Hz (one marker), followed by a garbage row.
fn trc_with_garbage_after(n: usize) -> String {
    let mut s = format!(
        "PathFileType\t4\t(X/Y/Z)\tg.trc\nDataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\n\
         100\t100\t{}\t1\tmm\nFrame#\tTime\tM\t\t\n\t\tX1\tY1\tZ1\n\n",
        n + 1
    );
    for i in 0..n {
        s.push_str(&format!(
            "{}\t{}\t{}\t1000\t0\n",
            i + 1,
            i as f64 / 100.0,
            i as f64
        ));
    }
    s.push_str(&format!("{}\tgarbage\n", n + 1));
    s
}

#[test]
fn issue_0010_a_trc_window_stops_reading_after_its_end() {
    let text = trc_with_garbage_after(1000);
    // The whole file has a garbage row at the end…
    let e = read_trc_from(text.as_bytes(), "g.trc", &TrcReadOptions::default()).unwrap_err();
    assert!(e.to_string().contains("g.trc:1007"), "{e}");
    // …which a window ending at 0.50 s never reaches: it stops after the row at 0.51 s.
    let w = TimeWindow {
        from: Some(0.2),
        to: Some(0.5),
    };
    let (t, warnings) = read_trc_from(
        text.as_bytes(),
        "g.trc",
        &TrcReadOptions {
            window: w,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(t.first_sample, 20);
    assert_eq!(t.num_samples(), 31);
    assert!((t.time[0] - 0.2).abs() < 1e-12 && (t.time[30] - 0.5).abs() < 1e-12);
    assert!((t.positions[0].x - 0.020).abs() < 1e-12); // row 21: x = 20 mm
    // NumFrames (1001) is not compared with the rows read when reading stopped early.
    assert!(
        !warnings
            .iter()
            .any(|w: &Warning| w.message.contains("NumFrames")),
        "{warnings:?}"
    );
    // Through the CLI: `solve --to` reads only what it needs.
    let tmp = TempDir::new("limits-trc-window");
    let trc = tmp.path("g.trc");
    std::fs::write(&trc, &text).unwrap();
    let whole = anatomik()
        .args(["solve", trc.to_str().unwrap(), "--out"])
        .arg(tmp.path("o"))
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&whole.stderr).contains("garbage"));
    let out = anatomik()
        .args([
            "solve",
            trc.to_str().unwrap(),
            "--to",
            "0.05",
            "--quiet",
            "--out",
        ])
        .arg(tmp.path("o"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("garbage"), "{err}");
}

#[test]
fn issue_0010_solving_a_window_equals_solving_the_whole_trial() {
    let Some(path) = crate::require_data!("opensim_gait2354/subject01_walk1.trc") else {
        return;
    };
    let fig = Figure::builtin("anatomical-lower").unwrap(); // measured on the lower body
    let w = TimeWindow {
        from: Some(0.7),
        to: Some(0.8),
    };
    let (whole, _) = read_trc(&path, &TrcReadOptions::default()).unwrap();
    let (part, _) = read_trc(
        &path,
        &TrcReadOptions {
            window: w,
            ..Default::default()
        },
    )
    .unwrap();
    let set = MarkerSet::gait2354();
    let solve = |traj: &MarkerTrajectories, frames| {
        let map = set.resolve(&fig, &traj.labels, "gait2354").unwrap();
        solve_trial(
            &fig,
            traj,
            &map,
            &traj.up_axis.world_from_lab(),
            frames,
            &IkOptions::default(),
            &mut |_| {},
        )
        .unwrap()
    };
    let a = solve(&whole, w.select(&whole.time));
    let b = solve(&part, 0..part.num_samples());
    assert_eq!(a.frames.len(), 7);
    for (fa, fb) in a.frames.iter().zip(&b.frames) {
        assert_eq!(fa.frame, fb.frame); // file frame numbers, not window ones
        assert_eq!(fa.time.to_bits(), fb.time.to_bits());
    }
    for (qa, qb) in a.q.iter().zip(&b.q) {
        assert!(qa.iter().zip(qb).all(|(x, y)| x.to_bits() == y.to_bits()));
    }
    assert_eq!(a.frames[0].frame, 42);
}

// ---------------------------------------------------------------------------------------------
// The reproducers through the CLI

#[test]
fn issue_0010_cli_refuses_the_memory_reproducers_with_clear_errors() {
    let run = |args: &[&str]| {
        let out = anatomik().args(args).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let err = run(&[
        "synth",
        "--seconds",
        "3600",
        "--rate",
        "10000",
        "--out",
        "/nonexistent",
    ]);
    check_contains(&err, &["36000000 frames", "more than the 2 GiB limit"]);
    #[cfg(unix)]
    {
        let err = run(&["model", "check", "/dev/zero"]);
        check_contains(&err, &["/dev/zero", "4 MiB"]);
    }
    let Some(osim) = crate::require_data!("robustness/quadratic.osim") else {
        return;
    };
    let err = run(&["model", "check", osim.to_str().unwrap()]);
    check_contains(&err, &["quadratic.osim:2:", "amplification"]);
    let (Some(trc), Some(model), Some(setup)) = (
        crate::require_data!("opensim_gait2354/subject01_walk1.trc"),
        crate::require_data!("opensim_gait2354/subject01_simbody.osim"),
        crate::require_data!("robustness/quadratic_setup.xml"),
    ) else {
        return;
    };
    let tmp = TempDir::new("limits-cli");
    let err = run(&[
        "solve",
        trc.to_str().unwrap(),
        "--model",
        model.to_str().unwrap(),
        "--setup",
        setup.to_str().unwrap(),
        "--out",
        tmp.0.to_str().unwrap(),
    ]);
    check_contains(&err, &["quadratic_setup.xml:2:", "amplification"]);
}
