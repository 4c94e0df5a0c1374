//! `anatomik view`: the interactive 3D view (`view.html`) of a trial solved by one or more
//! models, from a trial file or from the output folder of a `solve` or `compare`.
//!
//! The outputs of a solve hold the joint curves but not the measured marker positions nor the
//! marker map, so the view re-solves the trial (named by the folder's `compare.json` or
//! `*_summary.json`) with the models they name: the same command-line settings give the same
//! solution (the solver is deterministic).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::Args;

use anatomik::io::write_bytes_atomic;
use anatomik::report::view::{View, ViewRun, build, view_html};

use super::compare::{ReadTrial, Solved, TrialPlan, read_plan_trial, solve_with};
use super::trial_arg::LabArgs;

#[derive(Args, Debug)]
pub struct ViewArgs {
    /// A trial (.c3d, .trc, .bvh), or the output folder of `anatomik solve` or `compare`
    /// (its trial and models are read from `compare.json` or the `*_summary.json` files).
    input: PathBuf,
    /// The model: a built-in name (hinge, anatomical) or a model file.
    #[arg(long)]
    model: Option<String>,
    /// Several models, comma-separated, overlaid (or side by side) in one view.
    #[arg(long, value_delimiter = ',', conflicts_with = "model")]
    compare: Vec<String>,
    #[command(flatten)]
    subject: super::subject::SubjectArgs,
    /// Marker set: a TOML file, `plug-in-gait`, or `identity`. Give the one the outputs were
    /// solved with.
    #[arg(long, default_value = "identity")]
    markerset: String,
    /// Start time (s), inclusive.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    from: Option<f64>,
    /// End time (s), inclusive.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    to: Option<f64>,
    /// Output folder for `view.html` (default: the input folder, or `.` for a trial).
    #[arg(long)]
    out: Option<PathBuf>,
    #[command(flatten)]
    lab: LabArgs,
    /// Print nothing on stdout.
    #[arg(long)]
    quiet: bool,
}

/// The trial a solve's or compare's output folder names, and its models as `(name, model
/// argument)`: the calibrated model the run wrote (`<stem>_<model>_subject.toml`, solved as it
/// is) where there is one, else the model it names.
fn from_outputs(dir: &Path) -> Result<(PathBuf, Vec<(String, String)>)> {
    let model_arg = |source: &str| {
        source
            .strip_prefix("builtin:")
            .unwrap_or(source)
            .to_string()
    };
    let calibrated = |prefix: &str, fallback: String| {
        let p = dir.join(format!("{prefix}_subject.toml"));
        if p.is_file() {
            p.display().to_string()
        } else {
            fallback
        }
    };
    let compare = dir.join("compare.json");
    if compare.is_file() {
        let text = std::fs::read_to_string(&compare)
            .with_context(|| format!("reading {}", compare.display()))?;
        let v: serde_json::Value = serde_json::from_str(&text)
            .with_context(|| format!("{}: not JSON", compare.display()))?;
        let trial = v["trial"]
            .as_str()
            .with_context(|| format!("{}: no \"trial\"", compare.display()))?;
        let stem = super::compare::trial_stem(Path::new(trial));
        let models: Vec<(String, String)> = v["models"]
            .as_array()
            .map(|a| {
                a.iter()
                    .filter_map(|m| {
                        let (name, source) = (m["name"].as_str()?, m["source"].as_str()?);
                        Some((
                            name.to_string(),
                            calibrated(&format!("{stem}_{name}"), model_arg(source)),
                        ))
                    })
                    .collect()
            })
            .unwrap_or_default();
        if models.is_empty() {
            bail!(
                "{}: no \"models\" with a name and a source",
                compare.display()
            );
        }
        return Ok((PathBuf::from(trial), models));
    }
    let mut trials: BTreeMap<String, Vec<(String, String)>> = BTreeMap::new();
    let entries =
        std::fs::read_dir(dir).with_context(|| format!("reading the folder {}", dir.display()))?;
    let mut names: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.ends_with("_summary.json"))
        })
        .collect();
    names.sort();
    for p in names {
        let text =
            std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?;
        let v: serde_json::Value =
            serde_json::from_str(&text).with_context(|| format!("{}: not JSON", p.display()))?;
        let (Some(trial), Some(model)) = (v["trial"].as_str(), v["model"].as_str()) else {
            bail!("{}: no \"trial\" and \"model\"", p.display());
        };
        let file = p.file_name().and_then(|n| n.to_str()).unwrap_or_default();
        let prefix = file.trim_end_matches("_summary.json");
        trials.entry(trial.to_string()).or_default().push((
            super::compare::model_name(&model_arg(model)),
            calibrated(prefix, model_arg(model)),
        ));
    }
    match trials.len() {
        0 => bail!(
            "{}: no compare.json and no *_summary.json: not the output of `anatomik solve` or `compare`",
            dir.display()
        ),
        1 => {
            let (t, m) = trials.pop_first().expect("one");
            Ok((PathBuf::from(t), m))
        }
        _ => bail!(
            "{}: the summaries name {} trials ({}); view one trial file instead",
            dir.display(),
            trials.len(),
            trials.keys().cloned().collect::<Vec<_>>().join(", ")
        ),
    }
}

/// The view of a trial solved by several models (all over the same frames of `read`).
pub fn view_of(title: &str, solved: &[Solved], read: &ReadTrial) -> Result<View> {
    let runs: Vec<ViewRun> = solved
        .iter()
        .map(|s| ViewRun {
            name: &s.name,
            figure: &s.figure,
            map: &s.map,
            solution: &s.solution,
            traj: s.targets.as_ref().unwrap_or(&read.traj),
            world_from_lab: s
                .summary
                .lab_frame
                .as_ref()
                .map(|l| l.world_from_lab())
                .unwrap_or_else(anatomik::math::Iso3::identity),
            label_swaps: &s.summary.label_swaps,
        })
        .collect();
    Ok(build(title, &runs)?)
}

pub fn run(args: ViewArgs) -> Result<ExitCode> {
    let (trial, recorded, default_out) = if args.input.is_dir() {
        let (t, m) = from_outputs(&args.input)?;
        (t, m, args.input.clone())
    } else {
        (args.input.clone(), Vec::new(), PathBuf::from("."))
    };
    let named = |m: &Vec<String>| -> Vec<(String, String)> {
        m.iter()
            .map(|a| (super::compare::model_name(a), a.clone()))
            .collect()
    };
    let models: Vec<(String, String)> = if let Some(m) = &args.model {
        named(&vec![m.clone()])
    } else if !args.compare.is_empty() {
        named(&args.compare)
    } else if !recorded.is_empty() {
        recorded
    } else {
        bail!("name the model: --model NAME or --compare A,B");
    };
    let plan = TrialPlan {
        trial: trial.clone(),
        markerset: args.markerset.clone(),
        static_trial: args.subject.static_trial.clone(),
        calibrate: args.subject.calibrate,
        mass: args.subject.mass,
        height: args.subject.height,
        from: args.from,
        to: args.to,
        units: args.lab.units,
        up: args.lab.up,
        ..TrialPlan::default()
    };
    let read = read_plan_trial(&plan)?;
    let mut solved = Vec::new();
    for (name, arg) in &models {
        let mut s = solve_with(arg, &plan, &read, None, &mut |_| {})?;
        s.name = name.clone();
        solved.push(s);
    }
    let view = view_of(&trial.display().to_string(), &solved, &read)
        .with_context(|| format!("the view of {}", trial.display()))?;
    let out = args.out.unwrap_or(default_out);
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let path = out.join("view.html");
    let html = view_html(&view);
    write_bytes_atomic(&path, html.as_bytes())
        .with_context(|| format!("writing {}", path.display()))?;
    if !args.quiet {
        outln!(
            "wrote {} ({} frames, {} model{}, {:.1} MB)",
            path.display(),
            view.time.len(),
            view.models.len(),
            if view.models.len() == 1 { "" } else { "s" },
            html.len() as f64 / 1e6
        );
    }
    Ok(ExitCode::SUCCESS)
}
