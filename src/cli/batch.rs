//! `anatomik batch`: every trial below a folder, in parallel, fault-tolerant, resumable.
//!
//! Each trial's outputs go to `<out>/<relative folder>/` (with `--compare`, to
//! `<out>/<relative folder>/<stem>/`); a record written last and atomically marks them complete:
//! `<stem>_summary.json` (or `compare.json`) on success, `<stem>_error.json` (or `error.json`)
//! on failure. A re-run skips a trial whose record is newer than its inputs and carries the same
//! settings hash. See docs/batch.md.

use std::collections::{BTreeMap, HashMap};
use std::io::IsTerminal;
use std::panic::AssertUnwindSafe;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Args;
use rayon::prelude::*;
use serde::Serialize;

use anatomik::batch::{
    FailureKind, Shard, discover, fresh_record, relative_name, remove_stale_temporaries,
    settings_for, settings_hash,
};
use anatomik::io::csv::{Cell, write_csv};
use anatomik::io::{write_atomic, write_bytes_atomic};
use anatomik::report::{Comparison, study, study_html, write_trial_outputs};

use super::compare::{TrialPlan, compare_trial, read_plan_trial, solve_with, trial_stem};

#[derive(Args, Debug)]
pub struct BatchArgs {
    /// The study folder: every .c3d, .trc and .bvh below it is a trial (BVH motions are
    /// retargeted).
    dir: PathBuf,
    /// Model for trials whose anatomik.toml names none [default: anatomical].
    #[arg(long)]
    model: Option<String>,
    /// Marker set for trials whose anatomik.toml names none [default: identity].
    #[arg(long)]
    markerset: Option<String>,
    /// Files matching this glob (file name, or path relative to DIR) are static trials: not
    /// solved, but used to calibrate the trials in their folder.
    #[arg(long, value_name = "GLOB")]
    static_pattern: Option<String>,
    /// Compare these models on every trial (comma-separated; the first is the baseline) and
    /// write a study report.
    #[arg(long, value_delimiter = ',', value_name = "MODELS")]
    compare: Vec<String>,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// Trials solved at once [default: the number of cores].
    #[arg(long, value_name = "N")]
    jobs: Option<usize>,
    /// Solve only shard I of N (0 <= I < N), for cluster job arrays.
    #[arg(long, value_name = "I/N")]
    shard: Option<String>,
    /// Re-solve trials whose outputs are up to date.
    #[arg(long)]
    force: bool,
    /// No per-trial lines and no progress bar.
    #[arg(long)]
    quiet: bool,
    /// Time budget of one trial (calibration and every model), in seconds: a trial still
    /// running then stops between frames and is recorded as failed ("timed out"), and the
    /// batch goes on. A time-out is not reused: the next run retries the trial.
    #[arg(long, value_name = "SECONDS", value_parser = parse_timeout, allow_hyphen_values = true)]
    trial_timeout: Option<f64>,
    /// How each trial's model is fitted to the subject: `auto` calibrates it on the folder's
    /// static trial when there is one, else on the trial's own motion; `none` solves it as it is.
    #[arg(long, value_enum, default_value = "auto")]
    calibrate: super::subject::CalibrateArg,
}

/// `--trial-timeout`: a positive, finite number of seconds that fits a `Duration`.
fn parse_timeout(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("{s:?} is not a number of seconds"))?;
    if !v.is_finite() || v <= 0.0 || Duration::try_from_secs_f64(v).is_err() {
        return Err(format!("{s}: expected a positive number of seconds"));
    }
    Ok(v)
}

/// One trial to process, resolved once.
struct Job {
    trial: PathBuf,
    relative: String,
    plan: TrialPlan,
    model: String,
    out_dir: PathBuf,
    stem: String,
    inputs: Vec<PathBuf>,
    hash: String,
}

impl Job {
    fn ok_record(&self, compare: bool) -> PathBuf {
        if compare {
            self.out_dir.join("compare.json")
        } else {
            self.out_dir.join(format!("{}_summary.json", self.stem))
        }
    }
    fn error_record(&self, compare: bool) -> PathBuf {
        if compare {
            self.out_dir.join("error.json")
        } else {
            self.out_dir.join(format!("{}_error.json", self.stem))
        }
    }
}

/// A model's columns in a compare row.
#[derive(Clone, Debug, Serialize)]
struct CompareCols {
    model: String,
    mean_rms_mm: Option<f64>,
    /// Mean per-frame RMS difference baseline − model (mm); null for the baseline.
    difference_mm: Option<f64>,
    ci_low_mm: Option<f64>,
    ci_high_mm: Option<f64>,
    /// The fit's quality verdict (`good`, `poor`).
    quality: Option<String>,
}

/// One row of `summary.json` / `summary.csv`.
#[derive(Clone, Debug, Serialize)]
struct Row {
    path: String,
    status: &'static str,
    error: Option<String>,
    /// Why it failed (`input`, `io`, `timeout`, `internal`); only `input` failures are reused.
    failure: Option<FailureKind>,
    model: Option<String>,
    frames: Option<u64>,
    solved: Option<u64>,
    solved_pct: Option<f64>,
    mean_rms_mm: Option<f64>,
    max_rms_mm: Option<f64>,
    seconds: Option<f64>,
    /// How the model was fitted to the subject: `motion`, `static` or `none`.
    calibration: Option<String>,
    /// The fit's quality verdict (`good`, `poor`; the baseline's with `--compare`).
    quality: Option<String>,
    /// Why it is poor: the reasons' kinds (`mean_rms`, `marker_rms`, `label_swap`, …).
    quality_reasons: Vec<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    compare: Option<Vec<CompareCols>>,
    #[serde(skip)]
    comparison: Option<Comparison>,
}

impl Row {
    fn failed(path: &str, error: String, failure: FailureKind) -> Row {
        Row {
            path: path.into(),
            status: "failed",
            error: Some(error),
            failure: Some(failure),
            model: None,
            frames: None,
            solved: None,
            solved_pct: None,
            mean_rms_mm: None,
            max_rms_mm: None,
            seconds: None,
            calibration: None,
            quality: None,
            quality_reasons: Vec::new(),
            compare: None,
            comparison: None,
        }
    }

    fn from_summary(path: &str, status: &'static str, v: &serde_json::Value) -> Row {
        let frames = v["frames"].as_u64();
        let solved = v["solved"].as_u64();
        Row {
            path: path.into(),
            status,
            error: None,
            failure: None,
            model: v["model"].as_str().map(str::to_string),
            frames,
            solved,
            solved_pct: pct(solved, frames),
            mean_rms_mm: v["mean_rms_mm"].as_f64(),
            max_rms_mm: v["max_rms_mm"].as_f64(),
            seconds: v["seconds"].as_f64(),
            calibration: v["calibration"]["source"].as_str().map(str::to_string),
            quality: v["quality"]["verdict"].as_str().map(str::to_string),
            quality_reasons: v["quality"]["reasons"]
                .as_array()
                .map(|a| {
                    a.iter()
                        .filter_map(|r| r["kind"].as_str().map(str::to_string))
                        .collect()
                })
                .unwrap_or_default(),
            compare: None,
            comparison: None,
        }
    }

    fn from_comparison(path: &str, status: &'static str, c: Comparison) -> Row {
        let base = c.models.first();
        let frames = base.map(|m| m.frames as u64);
        let solved = base.map(|m| m.solved as u64);
        let mut cols = Vec::new();
        for (i, m) in c.models.iter().enumerate() {
            let d = (i > 0)
                .then(|| c.comparisons.get(i - 1).and_then(|p| p.rms_difference))
                .flatten();
            cols.push(CompareCols {
                model: m.name.clone(),
                mean_rms_mm: m.mean_rms_mm,
                difference_mm: d.map(|d| d.mean),
                ci_low_mm: d.map(|d| d.ci_low),
                ci_high_mm: d.map(|d| d.ci_high),
                quality: m.quality.as_ref().map(|q| q.verdict.name().to_string()),
            });
        }
        Row {
            path: path.into(),
            status,
            error: None,
            failure: None,
            model: Some(
                c.models
                    .iter()
                    .map(|m| m.name.as_str())
                    .collect::<Vec<_>>()
                    .join(","),
            ),
            frames,
            solved,
            solved_pct: pct(solved, frames),
            mean_rms_mm: base.and_then(|m| m.mean_rms_mm),
            max_rms_mm: base.and_then(|m| m.max_rms_mm),
            seconds: Some(c.models.iter().map(|m| m.seconds).sum()),
            calibration: base.and_then(|m| m.calibration.as_deref()).map(|l| {
                if l.starts_with("not calibrated") {
                    "none"
                } else if l.contains("the motion trial") {
                    "motion"
                } else {
                    "static"
                }
                .to_string()
            }),
            quality: base
                .and_then(|m| m.quality.as_ref())
                .map(|q| q.verdict.name().to_string()),
            quality_reasons: base
                .and_then(|m| m.quality.as_ref())
                .map(|q| q.reasons.iter().map(|r| r.kind.clone()).collect())
                .unwrap_or_default(),
            compare: Some(cols),
            comparison: Some(c),
        }
    }
}

fn pct(solved: Option<u64>, frames: Option<u64>) -> Option<f64> {
    match (solved, frames) {
        (Some(s), Some(f)) if f > 0 => Some(100.0 * s as f64 / f as f64),
        _ => None,
    }
}

/// A model or marker-set argument that names a file is an input of the freshness check.
fn file_input(arg: &str, inputs: &mut Vec<PathBuf>) {
    let p = Path::new(arg);
    if p.is_file() {
        inputs.push(p.to_path_buf());
    }
}

fn plan_jobs(args: &BatchArgs) -> Result<Vec<Job>> {
    if !args.dir.is_dir() {
        bail!("{}: not a folder", args.dir.display());
    }
    let statics = match &args.static_pattern {
        Some(p) => Some(
            globset::Glob::new(p)
                .with_context(|| format!("--static-pattern {p:?}"))?
                .compile_matcher(),
        ),
        None => None,
    };
    let shard = args.shard.as_deref().map(Shard::parse).transpose()?;
    let all = discover(&args.dir)?;
    let is_static = |p: &Path| {
        statics.as_ref().is_some_and(|g| {
            g.is_match(relative_name(&args.dir, p)) || p.file_name().is_some_and(|n| g.is_match(n))
        })
    };
    // Static trials: by pattern, or named by an anatomik.toml.
    let mut settings = Vec::new();
    for t in &all {
        settings.push(settings_for(&args.dir, t)?);
    }
    let named_statics: Vec<PathBuf> = settings
        .iter()
        .filter_map(|s| s.static_trial.clone())
        .collect();
    let compare = !args.compare.is_empty();
    // Output stems: the file stem, or the whole file name when two trials in a folder share it.
    let mut stems: HashMap<(PathBuf, String), usize> = HashMap::new();
    for t in &all {
        *stems
            .entry((t.parent().unwrap_or(Path::new("")).into(), trial_stem(t)))
            .or_default() += 1;
    }
    let mut jobs = Vec::new();
    for (trial, s) in all.iter().zip(settings) {
        if is_static(trial) || named_statics.iter().any(|p| p == trial) {
            continue;
        }
        let relative = relative_name(&args.dir, trial);
        if let Some(sh) = shard
            && !sh.contains(&relative)
        {
            continue;
        }
        let parent = trial.parent().unwrap_or(Path::new(""));
        let mut stem = trial_stem(trial);
        if stems[&(parent.to_path_buf(), stem.clone())] > 1 {
            stem = trial
                .file_name()
                .map(|n| n.to_string_lossy().replace('.', "_"))
                .unwrap_or(stem);
        }
        let rel_dir = trial
            .parent()
            .and_then(|p| p.strip_prefix(&args.dir).ok())
            .unwrap_or(Path::new(""));
        let mut out_dir = args.out.join(rel_dir);
        if compare {
            out_dir = out_dir.join(&stem);
        }
        // Precedence: command line, then anatomik.toml (deepest first), then the default.
        let model = args
            .model
            .clone()
            .or(s.model.clone())
            .unwrap_or_else(|| "anatomical".into());
        let markerset = args
            .markerset
            .clone()
            .or(s.markerset.clone())
            .unwrap_or_else(|| "identity".into());
        let static_trial = s.static_trial.clone().or_else(|| {
            let dir = trial.parent()?;
            let mut found: Vec<&PathBuf> = all
                .iter()
                .filter(|p| p.parent() == Some(dir) && is_static(p))
                .collect();
            found.sort();
            found.first().map(|p| (*p).clone())
        });
        let mut inputs = vec![trial.clone()];
        file_input(&model, &mut inputs);
        file_input(&markerset, &mut inputs);
        for m in &args.compare {
            file_input(m, &mut inputs);
        }
        inputs.extend(s.files.iter().cloned());
        inputs.extend(static_trial.iter().cloned());
        let hash = settings_hash(&format!(
            "anatomik {}\nreject_truncated\nmodel={model}\nmarkerset={markerset}\nstatic={static_trial:?}\nweights={:?}\ncompare={:?}\ncalibrate={} (issue 11)",
            env!("CARGO_PKG_VERSION"),
            s.weights,
            args.compare,
            args.calibrate.name()
        ));
        jobs.push(Job {
            trial: trial.clone(),
            relative,
            plan: TrialPlan {
                trial: trial.clone(),
                markerset,
                weights: s.weights.clone(),
                static_trial,
                calibrate: args.calibrate,
                reject_truncated: true,
                ..TrialPlan::default()
            },
            model,
            out_dir,
            stem,
            inputs,
            hash,
        });
    }
    Ok(jobs)
}

/// Loads every distinct model (and marker set) the jobs name once, so that a misspelt `--model`
/// or `anatomik.toml` value is one fatal error rather than a failure per trial.
fn validate_models(jobs: &[Job], args: &BatchArgs) -> Result<()> {
    let compare = &args.compare;
    // What named the model and the marker set, for messages.
    let model_flag = match (compare.is_empty(), args.model.is_some()) {
        (false, _) => "--compare",
        (true, true) => "--model",
        (true, false) => "model (anatomik.toml)",
    };
    let markerset_flag = if args.markerset.is_some() {
        "--markerset"
    } else {
        "markerset (anatomik.toml)"
    };
    let mut seen: Vec<(&str, &str)> = Vec::new();
    for j in jobs {
        let models: Vec<&str> = if compare.is_empty() {
            vec![j.model.as_str()]
        } else {
            compare.iter().map(String::as_str).collect()
        };
        for m in models {
            if seen.contains(&(m, j.plan.markerset.as_str())) {
                continue;
            }
            seen.push((m, j.plan.markerset.as_str()));
            let loaded = super::model_arg::load_model(m, model_flag)
                .with_context(|| format!("model {m:?} (for {} and others)", j.relative))?;
            super::solve::load_markerset(&j.plan.markerset, &loaded.figure, markerset_flag)
                .with_context(|| {
                    format!(
                        "marker set {:?} (for {} and others)",
                        j.plan.markerset, j.relative
                    )
                })?;
        }
    }
    Ok(())
}

fn solve_job(job: &Job, plan: &TrialPlan, compare: &[String]) -> Result<Row> {
    if compare.is_empty() {
        let read = read_plan_trial(plan)?;
        let mut s = solve_with(
            &job.model,
            plan,
            &read,
            Some((&job.out_dir, &job.stem)),
            &mut |_| {},
        )?;
        s.summary.settings_hash = Some(job.hash.clone());
        let out = write_trial_outputs(&job.out_dir, &job.stem, &s.solution, &s.summary)
            .with_context(|| format!("writing outputs of {}", job.trial.display()))?;
        let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&out.summary)?)?;
        Ok(Row::from_summary(&job.relative, "ok", &v))
    } else {
        let c = compare_trial(plan, compare, &job.out_dir, Some(&job.hash), &mut |_| {})?;
        Ok(Row::from_comparison(&job.relative, "ok", c))
    }
}

fn process(job: &Job, args: &BatchArgs) -> Row {
    let compare = !args.compare.is_empty();
    let (ok, err) = (job.ok_record(compare), job.error_record(compare));
    if !args.force {
        if let Some(v) = fresh_record(&ok, &job.inputs, &job.hash) {
            if compare {
                // An unreadable record (another version's schema) means: redo the trial.
                if let Ok(c) = serde_json::from_value::<Comparison>(v) {
                    return Row::from_comparison(&job.relative, "skipped", c);
                }
            } else {
                return Row::from_summary(&job.relative, "skipped", &v);
            }
        }
        // Only a failure the inputs decide is reused; any other (or a record from before
        // failures had kinds) is retried.
        if let Some(v) = fresh_record(&err, &job.inputs, &job.hash)
            && let Ok(kind) = serde_json::from_value::<FailureKind>(v["failure"].clone())
            && kind.cached()
        {
            let msg = v["error"].as_str().unwrap_or("failed").to_string();
            return Row::failed(&job.relative, msg, kind);
        }
    }
    // The trial's time budget starts now and covers calibration and every model (a budget
    // beyond the clock's range is no limit).
    let plan = TrialPlan {
        deadline: args
            .trial_timeout
            .and_then(|t| Instant::now().checked_add(Duration::from_secs_f64(t))),
        ..job.plan.clone()
    };
    let result = std::panic::catch_unwind(AssertUnwindSafe(|| {
        solve_job(job, &plan, &args.compare).map_err(|e| {
            let kind = FailureKind::of(e.chain());
            (e, kind)
        })
    }))
    .unwrap_or_else(|p| {
        let msg = p
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_default();
        Err((
            anyhow::anyhow!("internal error (panic): {msg}"),
            FailureKind::Internal,
        ))
    });
    match result {
        Ok(row) => {
            let _ = std::fs::remove_file(&err);
            row
        }
        Err((e, kind)) => {
            let base = super::output::error_message(&e);
            let msg = match (kind, args.trial_timeout) {
                (FailureKind::Timeout, Some(t)) => {
                    format!("timed out after {t} s (--trial-timeout): {base}")
                }
                _ => base,
            };
            let record = serde_json::json!({
                "path": job.relative,
                "error": msg,
                "failure": kind,
                "settings_hash": job.hash,
            });
            let written = std::fs::create_dir_all(&job.out_dir)
                .and_then(|_| write_bytes_atomic(&err, record.to_string().as_bytes()));
            if let Err(w) = written {
                errln!("warning: {}: {w}", err.display());
            }
            Row::failed(&job.relative, msg, kind)
        }
    }
}

fn line(row: &Row) -> String {
    match row.status {
        "failed" => format!(
            "FAIL {}: {}{}",
            row.path,
            row.error.as_deref().unwrap_or("failed"),
            if row.failure.is_some_and(|k| !k.cached()) {
                " (retried on the next run)"
            } else {
                ""
            }
        ),
        status => {
            let rms = row
                .mean_rms_mm
                .map(|v| format!("{v:.2} mm"))
                .unwrap_or_else(|| "–".into());
            let tag = if status == "skipped" { "skip" } else { "ok  " };
            let extra = if status == "skipped" {
                " (up to date)".to_string()
            } else {
                format!(" in {:.2} s", row.seconds.unwrap_or(0.0))
            };
            let quality = match (row.quality.as_deref(), row.quality_reasons.is_empty()) {
                (Some(q), true) => format!(", quality {q}"),
                (Some(q), false) => format!(", quality {q} ({})", row.quality_reasons.join(", ")),
                (None, _) => String::new(),
            };
            format!(
                "{tag} {}: {} frames, {:.0} % solved, mean RMS {rms}{quality}{extra}",
                row.path,
                row.frames.unwrap_or(0),
                row.solved_pct.unwrap_or(0.0)
            )
        }
    }
}

/// Before any solving: `--out` must be a folder we can write in (else a fatal error), and the
/// temporary files that a killed run left in the folders this run writes are removed.
fn prepare_out(args: &BatchArgs, jobs: &[Job]) -> Result<()> {
    let out = &args.out;
    std::fs::create_dir_all(out)
        .with_context(|| format!("--out {}: cannot create the folder", out.display()))?;
    // Named like a temporary file, so that a kill right here leaves nothing the next run keeps.
    let probe = out.join(format!(".anatomik-write-check.tmp-{}", std::process::id()));
    std::fs::write(&probe, b"")
        .and_then(|()| std::fs::remove_file(&probe))
        .with_context(|| format!("--out {}: cannot write there", out.display()))?;
    let mut dirs: Vec<&Path> = jobs.iter().map(|j| j.out_dir.as_path()).collect();
    dirs.push(out);
    dirs.sort();
    dirs.dedup();
    let mut removed = 0;
    for dir in dirs {
        for (path, result) in remove_stale_temporaries(dir) {
            match result {
                Ok(()) => removed += 1,
                Err(e) => errln!(
                    "warning: {}: a temporary file left by an interrupted run: {e}",
                    path.display()
                ),
            }
        }
    }
    if removed > 0 && !args.quiet {
        errln!("removed {removed} temporary files left by an interrupted run");
    }
    Ok(())
}

fn write_summaries(args: &BatchArgs, rows: &[Row]) -> Result<()> {
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let count = |s: &str| rows.iter().filter(|r| r.status == s).count();
    let json = serde_json::json!({
        "schema": "anatomik.batch/1",
        "root": args.dir.display().to_string(),
        "shard": args.shard,
        "compare": args.compare,
        "counts": {"ok": count("ok"), "skipped": count("skipped"), "failed": count("failed")},
        "trials": rows,
    });
    let p = args.out.join("summary.json");
    write_bytes_atomic(&p, serde_json::to_string_pretty(&json)?.as_bytes())
        .with_context(|| format!("writing {}", p.display()))?;

    let mut header: Vec<String> = [
        "path",
        "status",
        "error",
        "model",
        "frames",
        "solved",
        "solved_pct",
        "mean_rms_mm",
        "max_rms_mm",
        "seconds",
        "calibration",
        "quality",
        "quality_reasons",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let models: Vec<String> = args
        .compare
        .iter()
        .map(|m| super::compare::model_name(m))
        .collect();
    for (i, m) in models.iter().enumerate() {
        header.push(format!("{m}_mean_rms_mm"));
        if i > 0 {
            let b = &models[0];
            header.push(format!("{b}_minus_{m}_mm"));
            header.push(format!("{b}_minus_{m}_ci_low_mm"));
            header.push(format!("{b}_minus_{m}_ci_high_mm"));
        }
    }
    let num = |v: Option<f64>| Cell::Number(v.unwrap_or(f64::NAN));
    let csv_rows = rows.iter().map(|r| {
        let mut c = vec![
            Cell::Text(r.path.clone()),
            Cell::Text(r.status.into()),
            Cell::Text(r.error.clone().unwrap_or_default()),
            Cell::Text(r.model.clone().unwrap_or_default()),
            num(r.frames.map(|v| v as f64)),
            num(r.solved.map(|v| v as f64)),
            num(r.solved_pct),
            num(r.mean_rms_mm),
            num(r.max_rms_mm),
            num(r.seconds),
            Cell::Text(r.calibration.clone().unwrap_or_default()),
            Cell::Text(r.quality.clone().unwrap_or_default()),
            Cell::Text(r.quality_reasons.join(" ")),
        ];
        for i in 0..models.len() {
            let col = r.compare.as_ref().and_then(|cs| cs.get(i));
            c.push(num(col.and_then(|x| x.mean_rms_mm)));
            if i > 0 {
                c.push(num(col.and_then(|x| x.difference_mm)));
                c.push(num(col.and_then(|x| x.ci_low_mm)));
                c.push(num(col.and_then(|x| x.ci_high_mm)));
            }
        }
        c
    });
    let p = args.out.join("summary.csv");
    write_atomic(&p, |w| write_csv(w, &header, csv_rows))
        .with_context(|| format!("writing {}", p.display()))?;

    if !args.compare.is_empty() {
        let trials: Vec<(String, Comparison)> = rows
            .iter()
            .filter_map(|r| Some((r.path.clone(), r.comparison.clone()?)))
            .collect();
        let s = study(&trials);
        let p = args.out.join("study.json");
        write_bytes_atomic(&p, serde_json::to_string_pretty(&s)?.as_bytes())
            .with_context(|| format!("writing {}", p.display()))?;
        let p = args.out.join("report.html");
        write_bytes_atomic(&p, study_html(&s, &trials).as_bytes())
            .with_context(|| format!("writing {}", p.display()))?;
        if !args.quiet {
            errln!("{}", s.summary);
        }
    }
    Ok(())
}

pub fn run(args: BatchArgs) -> Result<ExitCode> {
    let start = Instant::now();
    let jobs = plan_jobs(&args)?;
    validate_models(&jobs, &args)?;
    prepare_out(&args, &jobs)?;
    let threads = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .context("starting the thread pool")?;
    let bar = (!args.quiet && std::io::stderr().is_terminal()).then(|| {
        let b = indicatif::ProgressBar::new(jobs.len() as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{msg} [{bar:40}] {pos}/{len} trials ({elapsed})",
            )
            .expect("valid template"),
        );
        b.set_message("batch");
        b
    });
    let rows: Vec<Row> = pool.install(|| {
        jobs.par_iter()
            .map(|job| {
                let row = process(job, &args);
                if !args.quiet {
                    match &bar {
                        Some(b) => {
                            b.println(line(&row));
                            b.inc(1);
                        }
                        None => errln!("{}", line(&row)),
                    }
                }
                row
            })
            .collect()
    });
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    write_summaries(&args, &rows)?;
    let failed = rows.iter().filter(|r| r.status == "failed").count();
    if !args.quiet {
        let counts: BTreeMap<&str, usize> = rows.iter().fold(BTreeMap::new(), |mut m, r| {
            *m.entry(r.status).or_default() += 1;
            m
        });
        errln!(
            "{} trials ({}) in {:.2} s with {threads} jobs; wrote {}",
            rows.len(),
            counts
                .iter()
                .map(|(k, v)| format!("{v} {k}"))
                .collect::<Vec<_>>()
                .join(", "),
            start.elapsed().as_secs_f64(),
            args.out.join("summary.json").display()
        );
    }
    Ok(if failed > 0 {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}
