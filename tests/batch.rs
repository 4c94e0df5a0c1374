//! `anatomik batch`: discovery, folder settings, failures, freshness, kill-and-resume, shards.
//!
//! Study folders are built in the system temp folder from the bundled synthetic walk, links to
//! the shared corpus and generated bad files; nothing is written into the repository.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant, SystemTime};

use anatomik::batch::{Shard, discover, settings_for};

use crate::cli::anatomik;
use crate::compare::{BUNDLED, tmp};

fn read_json(p: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display())))
        .unwrap()
}

fn copy(from: &Path, to: &Path) {
    std::fs::create_dir_all(to.parent().unwrap()).unwrap();
    std::fs::copy(from, to).unwrap();
}

/// The bad files of the issue: a truncated C3D, a TRC with garbage rows, an empty file.
fn add_bad_files(dir: &Path, c3d: &Path) {
    std::fs::create_dir_all(dir).unwrap();
    let bytes = std::fs::read(c3d).unwrap();
    std::fs::write(dir.join("truncated.c3d"), &bytes[..bytes.len() / 3]).unwrap();
    let trc = std::fs::read_to_string(BUNDLED).unwrap();
    let mut lines: Vec<&str> = trc.lines().collect();
    lines.insert(8, "this is not a row\tof numbers");
    lines.truncate(40);
    std::fs::write(dir.join("garbage.trc"), lines.join("\n")).unwrap();
    std::fs::write(dir.join("empty.c3d"), b"").unwrap();
}

fn batch(args: &[&str], dir: &Path, out: &Path) -> std::process::Output {
    anatomik()
        .arg("batch")
        .arg(dir)
        .arg("--out")
        .arg(out)
        .args(args)
        .output()
        .unwrap()
}

fn rows(out: &Path) -> Vec<serde_json::Value> {
    read_json(&out.join("summary.json"))["trials"]
        .as_array()
        .unwrap()
        .clone()
}

/// Every file below `dir` with its modification time.
fn mtimes(dir: &Path) -> Vec<(PathBuf, SystemTime)> {
    let mut v = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if !p.ends_with("summary.json") && !p.ends_with("summary.csv") {
                v.push((
                    p.clone(),
                    std::fs::metadata(&p).unwrap().modified().unwrap(),
                ));
            }
        }
    }
    v.sort();
    v
}

#[test]
fn batch_solves_good_trials_reports_bad_ones_and_a_second_run_does_no_work() {
    let Some(pig) = crate::require_data!("c3d/c3dorg_s03_gait-pig.c3d") else {
        return;
    };
    let Some(motion) = crate::require_data!("c3d/btk_PiG_Motion3_FF.c3d") else {
        return;
    };
    let root = tmp("batch-bad");
    let study = root.join("study");
    copy(
        Path::new(BUNDLED),
        &study.join("synthetic/walk_anatomical.trc"),
    );
    copy(Path::new(BUNDLED), &study.join("hinge/walk_anatomical.trc"));
    std::fs::write(study.join("hinge/anatomik.toml"), "model = \"hinge\"\n").unwrap();
    std::fs::create_dir_all(study.join("pig")).unwrap();
    std::os::unix::fs::symlink(&pig, study.join("pig/gait-pig.c3d")).unwrap();
    std::fs::write(
        study.join("pig/anatomik.toml"),
        "markerset = \"plug-in-gait\"\n[weights]\nLTHI = 0.2\n",
    )
    .unwrap();
    add_bad_files(&study.join("bad"), &motion);
    let out = root.join("out");

    let o = batch(&["--jobs", "2"], &study, &out);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    let r = rows(&out);
    let by_path = |p: &str| {
        r.iter()
            .find(|x| x["path"] == p)
            .unwrap_or_else(|| panic!("{p} not in {r:?}"))
            .clone()
    };
    let paths: Vec<&str> = r.iter().map(|x| x["path"].as_str().unwrap()).collect();
    let mut sorted = paths.clone();
    sorted.sort();
    assert_eq!(paths, sorted, "rows are ordered by path");
    assert_eq!(paths.len(), 6);
    // Measured mean RMS (mm) and solved share (%): the bundled anatomical walk with the
    // anatomical and the hinge model, the gait-pig trial with its folder's marker weight (114 of
    // 142 frames have enough markers), each calibrated from its motion (issue #11; uncalibrated
    // they were 1.538, 9.388 and 41.46 mm). Each RMS within 2 %; the table's quality column says
    // why the PiG fit is poor: 28 frames unsolved, and both subtalar angles on their bounds
    // (the trial has no heel markers).
    for (good, rms_mm, solved_pct, quality, reasons) in [
        ("synthetic/walk_anatomical.trc", 1.547, 100.0, "good", ""),
        ("hinge/walk_anatomical.trc", 7.327, 100.0, "good", ""),
        (
            "pig/gait-pig.c3d",
            9.200,
            80.28,
            "poor",
            "on_bound,on_bound,unsolved",
        ),
    ] {
        let row = by_path(good);
        assert_eq!(row["status"], "ok", "{row}");
        assert!(row["error"].is_null());
        assert_eq!(row["calibration"], "motion", "{row}");
        assert_eq!(row["quality"], quality, "{row}");
        let kinds: Vec<&str> = row["quality_reasons"]
            .as_array()
            .unwrap()
            .iter()
            .map(|k| k.as_str().unwrap())
            .collect();
        assert_eq!(kinds.join(","), reasons, "{row}");
        let rms = row["mean_rms_mm"].as_f64().unwrap();
        assert!((rms - rms_mm).abs() <= 0.02 * rms_mm, "{good}: {rms} mm");
        let pct = row["solved_pct"].as_f64().unwrap();
        assert!((pct - solved_pct).abs() < 0.01, "{good}: {pct} %");
    }
    assert_eq!(
        by_path("hinge/walk_anatomical.trc")["model"],
        "builtin:hinge"
    );
    assert_eq!(
        by_path("synthetic/walk_anatomical.trc")["model"],
        "builtin:anatomical"
    );
    let reasons = [
        ("bad/truncated.c3d", "truncated"),
        ("bad/garbage.trc", "not a number"),
        ("bad/empty.c3d", "empty.c3d"),
    ];
    for (bad, reason) in reasons {
        let row = by_path(bad);
        assert_eq!(row["status"], "failed", "{row}");
        assert!(row["mean_rms_mm"].is_null());
        let e = row["error"].as_str().unwrap();
        assert!(e.contains(reason), "{bad}: {e}");
        assert!(
            stderr.contains(&format!("FAIL {bad}: ")),
            "no error line for {bad}: {stderr}"
        );
    }
    let csv = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    assert!(csv.starts_with(
        "path,status,error,model,frames,solved,solved_pct,mean_rms_mm,max_rms_mm,seconds,calibration,quality,quality_reasons"
    ));
    assert!(
        stderr.contains("quality poor (on_bound, on_bound, unsolved)"),
        "the console table shows the verdict: {stderr}"
    );
    assert_eq!(csv.lines().count(), 7);
    assert!(out.join("pig/gait-pig.mot").exists());

    // A second run does no work: nothing is rewritten but the summaries.
    let before = mtimes(&out);
    let o = batch(&["--jobs", "2"], &study, &out);
    assert_eq!(o.status.code(), Some(1));
    assert_eq!(mtimes(&out), before);
    let again = rows(&out);
    for (a, b) in r.iter().zip(&again) {
        let expected = if a["status"] == "ok" {
            "skipped"
        } else {
            "failed"
        };
        assert_eq!(b["status"], expected, "{b}");
        assert_eq!(a["error"], b["error"]);
        assert_eq!(a["mean_rms_mm"], b["mean_rms_mm"]);
    }

    // Touching a settings file re-solves the trials below it, and only those.
    std::thread::sleep(Duration::from_millis(20));
    std::fs::write(study.join("hinge/anatomik.toml"), "model = \"hinge\"\n").unwrap();
    batch(&["--jobs", "2"], &study, &out);
    for row in rows(&out) {
        let expected = match row["path"].as_str().unwrap() {
            "hinge/walk_anatomical.trc" => "ok",
            p if p.starts_with("bad/") => "failed",
            _ => "skipped",
        };
        assert_eq!(row["status"], expected, "{row}");
    }
    // A changed flag changes the settings hash of the trials it applies to.
    batch(
        &["--jobs", "2", "--markerset", "plug-in-gait"],
        &study,
        &out,
    );
    for row in rows(&out) {
        let expected = match row["path"].as_str().unwrap() {
            "pig/gait-pig.c3d" => "skipped", // its anatomik.toml already said plug-in-gait
            p if p.starts_with("bad/") => "failed",
            _ => "ok",
        };
        assert_eq!(row["status"], expected, "{row}");
    }
}

/// Normalised rows: a trial reused from an earlier run counts as done, and timings differ.
fn normalised(rows: &[serde_json::Value]) -> Vec<serde_json::Value> {
    rows.iter()
        .map(|r| {
            let mut r = r.clone();
            if r["status"] == "skipped" {
                r["status"] = "ok".into();
            }
            r["seconds"] = serde_json::Value::Null;
            r
        })
        .collect()
}

#[test]
fn batch_killed_mid_run_and_rerun_matches_an_uninterrupted_run_whatever_jobs() {
    let root = tmp("batch-kill");
    let study = root.join("study");
    for i in 0..3 {
        copy(
            Path::new(BUNDLED),
            &study.join(format!("s{i}/walk_anatomical.trc")),
        );
    }
    std::fs::write(study.join("s2/anatomik.toml"), "model = \"hinge\"\n").unwrap();
    std::fs::write(study.join("s0/empty.trc"), b"").unwrap();

    let full = root.join("full");
    let o = batch(&["--jobs", "1"], &study, &full);
    assert_eq!(o.status.code(), Some(1));

    let killed = root.join("killed");
    let mut child = Command::new(env!("CARGO_BIN_EXE_anatomik"))
        .arg("batch")
        .arg(&study)
        .arg("--out")
        .arg(&killed)
        .args(["--jobs", "1"])
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    let first = killed.join("s0/walk_anatomical_summary.json");
    while !first.exists() && t0.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(first.exists());
    assert!(
        !killed.join("s2/walk_anatomical_summary.json").exists(),
        "the batch finished before it was killed"
    );
    // No half-written record is left behind as if it were complete.
    let o = batch(&["--jobs", "2"], &study, &killed);
    assert_eq!(o.status.code(), Some(1));
    let resumed = rows(&killed);
    assert!(resumed.iter().any(|r| r["status"] == "skipped"));
    assert!(resumed.iter().any(|r| r["status"] == "ok"));
    assert_eq!(normalised(&resumed), normalised(&rows(&full)));
    // Whatever temporary files the kill left were removed by the re-run (issue #10).
    let left: Vec<PathBuf> = mtimes(&killed)
        .into_iter()
        .map(|(p, _)| p)
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .and_then(anatomik::io::temporary_owner)
                .is_some()
        })
        .collect();
    assert!(left.is_empty(), "{left:?}");
    // The same outputs with 1 or 2 jobs, byte for byte.
    for i in 0..3 {
        for f in [
            "walk_anatomical.mot",
            "walk_anatomical.csv",
            "walk_anatomical_residuals.csv",
        ] {
            let (a, b) = (
                full.join(format!("s{i}/{f}")),
                killed.join(format!("s{i}/{f}")),
            );
            assert!(
                std::fs::read(&a).unwrap() == std::fs::read(&b).unwrap(),
                "{} differs from {}",
                a.display(),
                b.display()
            );
        }
    }
}

#[test]
fn shards_cover_the_study_exactly_once() {
    let names: Vec<String> = (0..200)
        .map(|i| format!("subject{i:03}/walk.c3d"))
        .collect();
    for n in 1..6 {
        let mut counts = vec![0usize; n as usize];
        for name in &names {
            let hits: Vec<u64> = (0..n)
                .filter(|&i| Shard { index: i, count: n }.contains(name))
                .collect();
            assert_eq!(hits.len(), 1, "{name} in shards {hits:?} of {n}");
            counts[hits[0] as usize] += 1;
        }
        assert!(counts.iter().all(|&c| c > 0), "{counts:?}");
    }
    for bad in ["2/2", "1", "a/3", "0/0"] {
        assert!(Shard::parse(bad).is_err(), "{bad}");
    }
    // On the command line: the shards' rows together are the whole study.
    let root = tmp("batch-shard");
    let study = root.join("study");
    for i in 0..6 {
        std::fs::create_dir_all(study.join(format!("t{i}"))).unwrap();
        std::fs::write(study.join(format!("t{i}/empty.trc")), b"").unwrap();
    }
    let mut all: Vec<String> = Vec::new();
    for i in 0..3 {
        let out = root.join(format!("out{i}"));
        batch(&["--shard", &format!("{i}/3")], &study, &out);
        all.extend(
            rows(&out)
                .iter()
                .map(|r| r["path"].as_str().unwrap().to_string()),
        );
    }
    all.sort();
    let expected: Vec<String> = (0..6).map(|i| format!("t{i}/empty.trc")).collect();
    assert_eq!(all, expected);
}

#[test]
fn folder_settings_merge_from_the_root_down_and_statics_are_not_trials() {
    let root = tmp("batch-settings");
    let study = root.join("study");
    std::fs::create_dir_all(study.join("a/b")).unwrap();
    std::fs::write(
        study.join("anatomik.toml"),
        "model = \"hinge\"\nmarkerset = \"plug-in-gait\"\n[weights]\nLTHI = 0.1\nRTHI = 0.1\n",
    )
    .unwrap();
    std::fs::write(
        study.join("a/b/anatomik.toml"),
        "model = \"anatomical\"\nstatic = \"cal.trc\"\n[weights]\nRTHI = 0.3\n",
    )
    .unwrap();
    copy(Path::new(BUNDLED), &study.join("a/b/walk.trc"));
    copy(Path::new(BUNDLED), &study.join("a/b/cal.trc"));
    copy(Path::new(BUNDLED), &study.join("a/static_01.trc"));
    copy(Path::new(BUNDLED), &study.join("a/walk2.trc"));
    std::fs::write(study.join("a/.hidden.trc"), b"").unwrap();
    let found = discover(&study).unwrap();
    assert_eq!(found.len(), 4, "{found:?}");
    let s = settings_for(&study, &study.join("a/b/walk.trc")).unwrap();
    assert_eq!(s.model.as_deref(), Some("anatomical"));
    assert_eq!(s.markerset.as_deref(), Some("plug-in-gait"));
    assert_eq!(s.static_trial, Some(study.join("a/b/cal.trc")));
    assert!((s.weights["LTHI"] - 0.1).abs() < 1e-12);
    assert!((s.weights["RTHI"] - 0.3).abs() < 1e-12);
    assert_eq!(s.files.len(), 2);
    std::fs::write(study.join("a/anatomik.toml"), "modle = \"x\"\n").unwrap();
    let e = settings_for(&study, &study.join("a/walk2.trc")).unwrap_err();
    assert!(e.to_string().contains("modle"), "{e}");
    std::fs::remove_file(study.join("a/anatomik.toml")).unwrap();

    // Statics (by pattern or named in anatomik.toml) are not solved; a/b/walk.trc is solved with
    // the model calibrated on a/b/cal.trc.
    let out = root.join("out");
    let o = batch(&["--static-pattern", "static_*"], &study, &out);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let r = rows(&out);
    let paths: Vec<&str> = r.iter().map(|x| x["path"].as_str().unwrap()).collect();
    assert_eq!(paths, ["a/b/walk.trc", "a/walk2.trc"]);
    // Each is calibrated on its static trial, and its summary records it (issue #11): the
    // static trial, the subject model written beside the outputs, the scales and the fit RMS.
    for (row, stem, st) in [
        (&r[0], "a/b/walk", "a/b/cal.trc"),
        (&r[1], "a/walk2", "a/static_01.trc"),
    ] {
        assert_eq!(row["status"], "ok", "{row}");
        assert_eq!(row["calibration"], "static", "{row}");
        let s: serde_json::Value = serde_json::from_slice(
            &std::fs::read(out.join(format!("{stem}_summary.json"))).unwrap(),
        )
        .unwrap();
        let cal = &s["calibration"];
        assert_eq!(cal["source"], "static", "{cal}");
        assert_eq!(
            cal["static_trial"],
            study.join(st).display().to_string(),
            "{cal}"
        );
        assert!(out.join(format!("{stem}_subject.toml")).exists());
        assert_eq!(
            cal["model_file"],
            out.join(format!("{stem}_subject.toml"))
                .display()
                .to_string()
        );
        // The middle second of the 3 s walk: frames 100..200; the walk is not static, so its
        // markers move (the static check warns), but the fit is made.
        assert_eq!(cal["frame_indices"], serde_json::json!([100, 200]), "{cal}");
        assert_eq!(cal["frames"], 100, "{cal}");
        assert!(cal["rms_mm"].as_f64().unwrap() > 0.0, "{cal}");
        assert_eq!(cal["scales"].as_object().unwrap().len(), 11, "{cal}");
    }

    // A static trial that cannot be read fails its trials with the reason; failures are
    // recorded: a re-run does not redo them, --force does.
    std::fs::write(study.join("a/b/cal.trc"), b"not a trc file\n").unwrap();
    let out = root.join("out-bad-static");
    let o = batch(&["--static-pattern", "static_*"], &study, &out);
    assert_eq!(o.status.code(), Some(1));
    let r = rows(&out);
    let bad = r.iter().find(|x| x["path"] == "a/b/walk.trc").unwrap();
    assert_eq!(bad["status"], "failed");
    assert!(bad["error"].as_str().unwrap().contains("cal.trc"), "{bad}");
    let record = out.join("a/b/walk_error.json");
    let t = std::fs::metadata(&record).unwrap().modified().unwrap();
    batch(&["--static-pattern", "static_*"], &study, &out);
    assert_eq!(std::fs::metadata(&record).unwrap().modified().unwrap(), t);
    std::thread::sleep(Duration::from_millis(20));
    batch(&["--static-pattern", "static_*", "--force"], &study, &out);
    assert!(std::fs::metadata(&record).unwrap().modified().unwrap() > t);
}

#[test]
fn batch_with_an_unknown_model_is_a_fatal_error() {
    let root = tmp("batch-bad-model");
    let study = root.join("study");
    copy(Path::new(BUNDLED), &study.join("walk.trc"));
    let o = batch(&["--model", "hnige"], &study, &root.join("out"));
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("hnige"), "{err}");
    assert!(!root.join("out/summary.json").exists());
}

#[test]
fn batch_compare_writes_per_trial_comparisons_and_a_study_report() {
    let root = tmp("batch-compare");
    let study = root.join("study");
    copy(Path::new(BUNDLED), &study.join("walk.trc"));
    std::fs::write(study.join("empty.trc"), b"").unwrap();
    let out = root.join("out");
    let o = batch(&["--compare", "hinge,anatomical", "--quiet"], &study, &out);
    assert_eq!(o.status.code(), Some(1));
    let r = rows(&out);
    let walk = r.iter().find(|x| x["path"] == "walk.trc").unwrap();
    assert_eq!(walk["status"], "ok");
    let cols = walk["compare"].as_array().unwrap();
    assert_eq!(cols[0]["model"], "hinge");
    assert!(cols[1]["difference_mm"].as_f64().unwrap() > 3.0);
    assert!(out.join("walk/compare.json").exists());
    assert!(out.join("walk/report.html").exists());
    let csv = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    assert!(csv.lines().next().unwrap().ends_with(
        "hinge_mean_rms_mm,anatomical_mean_rms_mm,hinge_minus_anatomical_mm,hinge_minus_anatomical_ci_low_mm,hinge_minus_anatomical_ci_high_mm"
    ));
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(html.contains("Across 1 trials, the anatomical model has the lower mean RMS"));
    assert!(html.contains("knee ("), "{html}");
    assert!(html.contains("The markers that drive it"), "{html}");
    // A second run reuses the comparison.
    let o = batch(&["--compare", "hinge,anatomical", "--quiet"], &study, &out);
    assert_eq!(o.status.code(), Some(1));
    let again = rows(&out);
    let walk2 = again.iter().find(|x| x["path"] == "walk.trc").unwrap();
    assert_eq!(walk2["status"], "skipped");
    assert_eq!(walk2["compare"], walk["compare"]);
}

// ---------------------------------------------------------------------------------------------
// Issue #10: transient failures are retried, stale temporaries removed, a read-only --out
// found before solving, a per-trial time budget, and a batch always writes its summary.

use anatomik::batch::{FailureKind, STALE_TEMPORARY_AGE, stale_temporaries};
use anatomik::ik::{IkError, IkOptions, MarkerSet, solve_trial};

/// TRC text with only the data rows `rows` (0-based) and its frame counts set to match.
fn cut_trc(text: &str, rows: std::ops::Range<usize>) -> String {
    let lines: Vec<&str> = text.lines().collect();
    let first = (5..lines.len())
        .find(|&i| !lines[i].trim().is_empty())
        .expect("data rows");
    let n = rows.len().to_string();
    let mut values: Vec<&str> = lines[2].split('\t').map(str::trim).collect();
    values[2] = &n;
    values[7] = &n;
    let mut out = format!(
        "{}\n{}\n{}\n{}\n{}\n\n",
        lines[0],
        lines[1],
        values.join("\t"),
        lines[3],
        lines[4]
    );
    for l in &lines[first + rows.start..first + rows.end] {
        out.push_str(l);
        out.push('\n');
    }
    out
}

/// The bundled walk cut to its first `frames` frames: a trial that solves in well under a
/// second.
fn short_walk(to: &Path, frames: usize) {
    std::fs::create_dir_all(to.parent().unwrap()).unwrap();
    let text = std::fs::read_to_string(BUNDLED).unwrap();
    std::fs::write(to, cut_trc(&text, 0..frames)).unwrap();
}

fn row<'a>(rows: &'a [serde_json::Value], path: &str) -> &'a serde_json::Value {
    rows.iter()
        .find(|r| r["path"] == path)
        .unwrap_or_else(|| panic!("{path} not in {rows:?}"))
}

fn modified(p: &Path) -> SystemTime {
    std::fs::metadata(p).unwrap().modified().unwrap()
}

/// A pid that no process can have: above the kernel's `pid_max`.
fn dead_pid() -> u32 {
    let max: u32 = std::fs::read_to_string("/proc/sys/kernel/pid_max")
        .ok()
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or(4_194_304);
    max + 1
}

#[test]
fn issue_0010_failure_kinds_follow_the_cause() {
    fn kind(chain: &[&(dyn std::error::Error + 'static)]) -> FailureKind {
        FailureKind::of(chain.iter().copied())
    }
    use std::io::{Error, ErrorKind};
    for transient in [
        ErrorKind::StorageFull,
        ErrorKind::PermissionDenied,
        ErrorKind::ReadOnlyFilesystem,
        ErrorKind::NotFound,
        ErrorKind::IsADirectory,
    ] {
        let e = Error::from(transient);
        assert_eq!(kind(&[&e]), FailureKind::Io, "{transient:?}");
    }
    for content in [ErrorKind::InvalidData, ErrorKind::UnexpectedEof] {
        let e = Error::from(content);
        assert_eq!(kind(&[&e]), FailureKind::Input, "{content:?}");
    }
    let timeout = IkError::TimedOut {
        frame: 3,
        done: 3,
        frames: 10,
    };
    let full = Error::from(ErrorKind::StorageFull);
    assert_eq!(kind(&[&timeout]), FailureKind::Timeout);
    assert_eq!(kind(&[&full, &timeout]), FailureKind::Timeout);
    let no_markers = IkError::NoMarkers { model: "x".into() };
    assert_eq!(kind(&[&no_markers]), FailureKind::Input);
    assert!(FailureKind::Input.cached());
    for k in [FailureKind::Io, FailureKind::Timeout, FailureKind::Internal] {
        assert!(!k.cached(), "{k:?}");
    }
}

/// A trial whose output cannot be written (here a folder sits where its .mot goes: an OS error
/// that does not depend on the trial) is retried by the next run; a trial that cannot be read
/// is recorded and not redone.
#[test]
fn issue_0010_batch_retries_an_output_failure_and_reuses_an_input_failure() {
    let root = tmp("batch-transient");
    let study = root.join("study");
    short_walk(&study.join("walk.trc"), 5);
    std::fs::write(study.join("empty.trc"), b"").unwrap();
    let out = root.join("out");
    std::fs::create_dir_all(out.join("walk.mot")).unwrap();

    let o = batch(&["--jobs", "1"], &study, &out);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    let r = rows(&out);
    let walk = row(&r, "walk.trc");
    assert_eq!(walk["status"], "failed", "{walk}");
    assert_eq!(walk["failure"], "io", "{walk}");
    assert!(
        walk["error"].as_str().unwrap().contains("walk.mot"),
        "{walk}"
    );
    assert!(
        stderr.contains("FAIL walk.trc: ") && stderr.contains("(retried on the next run)"),
        "{stderr}"
    );
    let record = read_json(&out.join("walk_error.json"));
    assert_eq!(record["failure"], "io");
    let empty = row(&r, "empty.trc");
    assert_eq!(empty["failure"], "input", "{empty}");
    let empty_record = out.join("empty_error.json");
    let t_empty = modified(&empty_record);

    // The cause goes away: the next run solves the trial; the input failure is reused.
    std::fs::remove_dir(out.join("walk.mot")).unwrap();
    std::thread::sleep(Duration::from_millis(20));
    let o = batch(&["--jobs", "1"], &study, &out);
    assert_eq!(o.status.code(), Some(1));
    let r = rows(&out);
    let walk = row(&r, "walk.trc");
    assert_eq!(walk["status"], "ok", "{walk}");
    assert!(walk["failure"].is_null());
    assert!(out.join("walk.mot").is_file());
    assert!(
        !out.join("walk_error.json").exists(),
        "a stale error record"
    );
    assert_eq!(row(&r, "empty.trc")["status"], "failed");
    assert_eq!(
        modified(&empty_record),
        t_empty,
        "the input failure was redone"
    );
}

#[test]
fn issue_0010_stale_temporaries_are_only_ours_and_only_dead_writers() {
    let dir = tmp("batch-stale");
    let dead = dead_pid();
    let alive = std::process::id(); // this test process: running
    let stale = [
        format!(".walk.mot.tmp-{dead}"),
        format!(".summary.json.tmp-{dead}"),
    ];
    let kept = [
        format!(".walk.csv.tmp-{}", 1), // pid 1 (init) is running
        format!("walk.mot.tmp-{dead}"), // not hidden: not ours
        format!(".walk.mot.tmp-{dead}x"),
        format!("..tmp-{dead}"),
        "walk.mot".to_string(),
    ];
    for n in stale.iter().chain(&kept) {
        std::fs::write(dir.join(n), b"x").unwrap();
    }
    std::fs::create_dir(dir.join(format!(".folder.tmp-{dead}"))).unwrap();
    let mut want: Vec<PathBuf> = stale.iter().map(|n| dir.join(n)).collect();
    want.sort();
    assert_eq!(stale_temporaries(&dir), want);
    // The calling process's own pid counts as stale (it has written nothing yet at start-up)...
    std::fs::write(dir.join(format!(".x.tmp-{alive}")), b"x").unwrap();
    assert!(stale_temporaries(&dir).contains(&dir.join(format!(".x.tmp-{alive}"))));
    // ...but for another process (the batch run below) this test's pid is a live writer.
    let study = dir.join("study");
    std::fs::create_dir_all(study.join("sub")).unwrap();
    std::fs::write(study.join("sub/empty.trc"), b"").unwrap();
    let out = dir.join("out");
    for d in ["", "sub", "elsewhere"] {
        std::fs::create_dir_all(out.join(d)).unwrap();
        std::fs::write(out.join(d).join(format!(".a.tmp-{dead}")), b"x").unwrap();
        std::fs::write(out.join(d).join(format!(".b.tmp-{alive}")), b"x").unwrap();
    }
    let o = batch(&[], &study, &out);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("removed 2 temporary files left by an interrupted run"),
        "{stderr}"
    );
    // Removed in the folders the batch writes (out/ and out/sub/), kept elsewhere.
    assert!(!out.join(format!(".a.tmp-{dead}")).exists());
    assert!(!out.join(format!("sub/.a.tmp-{dead}")).exists());
    assert!(out.join(format!("elsewhere/.a.tmp-{dead}")).exists());
    for d in ["", "sub", "elsewhere"] {
        assert!(out.join(d).join(format!(".b.tmp-{alive}")).exists(), "{d}");
    }
    assert!(STALE_TEMPORARY_AGE >= Duration::from_secs(60));
}

/// A read-only --out is a fatal error before any trial is solved. As root, permissions do not
/// stop writes, so a folder of a read-only file system (/sys) stands in.
#[test]
fn issue_0010_batch_with_a_read_only_out_fails_before_solving() {
    use std::os::unix::fs::PermissionsExt;
    let root = tmp("batch-readonly");
    let study = root.join("study");
    short_walk(&study.join("walk.trc"), 5);
    let ro = root.join("ro");
    std::fs::create_dir_all(&ro).unwrap();
    std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o555)).unwrap();
    let writable = |d: &Path| {
        let p = d.join("anatomik-probe");
        let ok = std::fs::write(&p, b"").is_ok();
        let _ = std::fs::remove_file(&p);
        ok
    };
    let out = if !writable(&ro) {
        ro.clone()
    } else if Path::new("/sys").is_dir() && !writable(Path::new("/sys")) {
        PathBuf::from("/sys")
    } else {
        crate::common::skip("a folder this user cannot write in (not root, or a read-only /sys)");
        return;
    };
    let t0 = Instant::now();
    let o = batch(&["--jobs", "1"], &study, &out);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains(&format!("--out {}: cannot write there", out.display())),
        "{stderr}"
    );
    assert!(
        !stderr.contains("ok  ") && !stderr.contains("FAIL"),
        "{stderr}"
    );
    assert!(t0.elapsed() < Duration::from_secs(30));
    // Under --out, a path below a file cannot be created either.
    let file = root.join("file");
    std::fs::write(&file, b"").unwrap();
    let o = batch(&[], &study, &file.join("out"));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("cannot create the folder"), "{stderr}");
}

/// `--trial-timeout` on real trials: with a budget that ends before the first frame, every
/// trial that gets to solving times out and is recorded as failed ("timed out after …"), the
/// batch goes on and writes its summary, and the next run retries the timed-out trials.
#[test]
fn issue_0010_batch_trial_timeout_fails_the_trial_and_the_next_run_retries_it() {
    let Some(pig) = crate::require_data!("c3d/c3dorg_s03_gait-pig.c3d") else {
        return;
    };
    let root = tmp("batch-timeout");
    let study = root.join("study");
    std::fs::create_dir_all(study.join("pig")).unwrap();
    std::os::unix::fs::symlink(&pig, study.join("pig/gait-pig.c3d")).unwrap();
    std::fs::write(
        study.join("pig/anatomik.toml"),
        "markerset = \"plug-in-gait\"\n",
    )
    .unwrap();
    short_walk(&study.join("walk.trc"), 5);
    std::fs::write(study.join("empty.trc"), b"").unwrap();
    // A calibrated trial: the budget runs out in the calibration.
    short_walk(&study.join("cal/static.trc"), 5);
    short_walk(&study.join("cal/walk.trc"), 5);
    std::fs::write(study.join("cal/anatomik.toml"), "static = \"static.trc\"\n").unwrap();
    let out = root.join("out");
    let o = batch(&["--trial-timeout", "0.000001"], &study, &out);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    let r = rows(&out);
    assert_eq!(r.len(), 4);
    let cal = row(&r, "cal/walk.trc");
    assert_eq!(cal["failure"], "timeout", "{cal}");
    assert!(
        cal["error"]
            .as_str()
            .unwrap()
            .contains("the time budget ran out during the initial IK solve of the static pose"),
        "{cal}"
    );
    // Without a static trial, the budget runs out in the motion calibration (issue #11)…
    for p in ["pig/gait-pig.c3d", "walk.trc"] {
        let x = row(&r, p);
        assert_eq!(x["status"], "failed", "{x}");
        assert_eq!(x["failure"], "timeout", "{x}");
        let e = x["error"].as_str().unwrap();
        assert!(
            e.starts_with("timed out after 0.000001 s (--trial-timeout): ")
                && e.contains(
                    "the time budget ran out during the initial IK solve of the calibration frames"
                ),
            "{e}"
        );
    }
    // … and, uncalibrated, in the solve, before its first frame.
    let o = batch(
        &["--trial-timeout", "0.000001", "--calibrate", "none"],
        &study,
        &out,
    );
    assert_eq!(o.status.code(), Some(1));
    let r = rows(&out);
    for p in ["pig/gait-pig.c3d", "walk.trc"] {
        let x = row(&r, p);
        assert_eq!(x["failure"], "timeout", "{x}");
        let e = x["error"].as_str().unwrap();
        assert!(
            e.starts_with("timed out after 0.000001 s (--trial-timeout): ")
                && e.contains("before frame 0 (0 of "),
            "{e}"
        );
    }
    assert_eq!(row(&r, "empty.trc")["failure"], "input");

    // Without the budget the walk is retried and solved (the PiG trial is left out, to keep
    // the test short); the empty file's recorded failure is reused.
    std::fs::remove_dir_all(study.join("pig")).unwrap();
    std::fs::remove_dir_all(study.join("cal")).unwrap();
    let o = batch(&[], &study, &out);
    assert_eq!(o.status.code(), Some(1));
    let r = rows(&out);
    assert_eq!(row(&r, "walk.trc")["status"], "ok");
    assert_eq!(row(&r, "walk.trc")["solved"], 5);
    assert_eq!(row(&r, "empty.trc")["status"], "failed");

    // The budget must be a positive number of seconds.
    for bad in ["0", "-1", "nan", "inf", "soon"] {
        let o = batch(&["--trial-timeout", bad], &study, &out);
        assert_eq!(o.status.code(), Some(2), "{bad}");
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains("--trial-timeout"), "{bad}: {e}");
    }
}

/// The library's time budget is checked between frames: a deadline that passes while frame k
/// is being reported stops the trial before frame k + 1, with what was done in the error.
#[test]
fn issue_0010_solve_trial_stops_between_frames_at_its_deadline() {
    use anatomik::ik::synthetic::{SynthOptions, synthesize};
    use anatomik::model::Figure;
    let fig = Figure::builtin("anatomical").unwrap();
    let trial = synthesize(
        &fig,
        &SynthOptions {
            seconds: 0.2,
            ..SynthOptions::default()
        },
    )
    .unwrap();
    let map = MarkerSet::identity(&fig)
        .resolve(&fig, &trial.markers.labels, "identity")
        .unwrap();
    let n = trial.markers.num_samples();
    assert!(n > 10);
    let deadline = Instant::now() + Duration::from_secs(5);
    let options = IkOptions {
        deadline: Some(deadline),
        ..IkOptions::default()
    };
    let (start, k) = (2, 3);
    let e = solve_trial(
        &fig,
        &trial.markers,
        &map,
        &nalgebra::Isometry3::identity(),
        start..n,
        &options,
        &mut |f| {
            if f == start + k {
                std::thread::sleep(deadline.saturating_duration_since(Instant::now()));
            }
        },
    )
    .unwrap_err();
    match e {
        IkError::TimedOut {
            frame,
            done,
            frames,
        } => assert_eq!((frame, done, frames), (start + k + 1, k + 1, n - start)),
        e => panic!("{e}"),
    }
    // Calibration honours the same budget (here already spent: it stops before its first
    // frame).
    use anatomik::ik::calibration::{CalibrationError, CalibrationOptions, calibrate};
    let file = anatomik::model::ModelFile::parse(
        anatomik::model::builtin_source("anatomical").unwrap(),
        "anatomical",
    )
    .unwrap();
    let e = calibrate(
        &file,
        &trial.markers,
        &MarkerSet::identity(&fig),
        &nalgebra::Isometry3::identity(),
        0..5,
        &CalibrationOptions {
            deadline: Some(Instant::now()),
            ..CalibrationOptions::default()
        },
    )
    .unwrap_err();
    assert!(
        matches!(&e, CalibrationError::TimedOut { stage } if stage.contains("static pose")),
        "{e}"
    );
}

/// The four 1e20 weights of the hang reproducer (robustness/hang_setup_4weights_1e20.xml), in
/// an anatomik.toml: the batch used to hang with no summary written. It must end and write it,
/// whatever the trial's outcome.
#[test]
fn issue_0010_batch_with_four_1e20_weights_ends_and_writes_its_summary() {
    let Some(dir) = crate::require_data!("opensim_gait2354") else {
        return;
    };
    let root = tmp("batch-1e20");
    let study = root.join("study");
    std::fs::create_dir_all(&study).unwrap();
    // The reproducer's frame (0.4 s) and the four around it.
    let text = std::fs::read_to_string(dir.join("subject01_walk1.trc")).unwrap();
    std::fs::write(study.join("walk1.trc"), cut_trc(&text, 22..27)).unwrap();
    std::fs::write(
        study.join("anatomik.toml"),
        format!(
            "model = {:?}\n[weights]\nSternum = 1e20\n\"R.ASIS\" = 1e20\n\"V.Sacral\" = 1e20\n\"R.Toe.Med\" = 1e20\n",
            dir.join("subject01_simbody.osim").display().to_string()
        ),
    )
    .unwrap();
    let out = root.join("out");
    let mut child = Command::new(env!("CARGO_BIN_EXE_anatomik"))
        .arg("batch")
        .arg(&study)
        .arg("--out")
        .arg(&out)
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if t0.elapsed() > Duration::from_secs(300) {
            child.kill().unwrap();
            child.wait().unwrap();
            panic!("batch still running after 300 s");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(matches!(status.code(), Some(0 | 1)), "{status}");
    let r = rows(&out);
    assert_eq!(r.len(), 1);
    assert_eq!(r[0]["path"], "walk1.trc");
    assert!(["ok", "failed"].contains(&r[0]["status"].as_str().unwrap()));
}
