//! `anatomik compare`: one trial, several models; paired statistics, plots, a report.

use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;

use anatomik::ik::{IkOptions, MarkerMap, TrialSolution, lab_to_world, solve_trial};
use anatomik::io::MarkerTrajectories;
use anatomik::io::write_bytes_atomic;
use anatomik::model::Figure;
use anatomik::report::gait::{cycles, heel_strikes};
use anatomik::report::{
    Comparison, ModelRun, Region, TrialSummary, compare, compare_html_with, marker_regions, plots,
    summarize, to_markdown, write_trial_outputs,
};

use anatomik::ik::SkeletonLandmarks;
use anatomik::ik::retarget::{landmark_trajectories, retarget_figure};
use anatomik::io::bvh::SignedAxis;

use super::model_arg::{load_model, load_model_file};
use super::solve::{TimeRange, frame_range, load_markerset};
use super::subject::{CalibrateArg, SubjectRequest, fit_subject, judge};
use super::trial_arg::{LabArgs, TrialFormat, UnitsArg, UpArg, read_trial, trial_format};

#[derive(Args, Debug)]
pub struct CompareArgs {
    /// The trial: a .c3d or .trc file, or a .bvh motion (retargeted onto each model; its
    /// landmark residuals are compared).
    trial: PathBuf,
    /// How each model is fitted to the subject (each on its own; from the motion, all on the
    /// same frames).
    #[command(flatten)]
    subject: super::subject::SubjectArgs,
    /// Models, comma-separated: built-in names (hinge, anatomical) or model files. The first is
    /// the baseline the others are compared with.
    #[arg(long, value_delimiter = ',', default_value = "hinge,anatomical")]
    models: Vec<String>,
    /// Marker set: a TOML file, `plug-in-gait`, `gait2354`, `joint-centres`, `identity` (trial
    /// labels = model marker names), or `auto` (chosen from the trial's labels).
    #[arg(long, default_value = "auto")]
    markerset: String,
    /// Start time (s), inclusive.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    from: Option<f64>,
    /// End time (s), inclusive.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    to: Option<f64>,
    /// Output folder (created if needed).
    #[arg(long, default_value = ".")]
    out: PathBuf,
    #[command(flatten)]
    lab: LabArgs,
    /// Print nothing on stdout.
    #[arg(long)]
    quiet: bool,
}

/// How to solve one trial: everything but the model.
#[derive(Clone, Debug, Default)]
pub struct TrialPlan {
    /// The trial file.
    pub trial: PathBuf,
    /// `--markerset`.
    pub markerset: String,
    /// Per-label weight overrides (anatomik.toml `[weights]`).
    pub weights: BTreeMap<String, f64>,
    /// Static trial for calibration.
    pub static_trial: Option<PathBuf>,
    /// `--calibrate`: without a static trial, `auto` calibrates each model on the motion.
    pub calibrate: CalibrateArg,
    /// Subject mass (kg) and height (m), for the calibrated models.
    pub mass: Option<f64>,
    pub height: Option<f64>,
    /// The frames every model is calibrated on (set by [`compare_trial`], so that the
    /// comparison is between models fitted to the same frames).
    pub calibration_frames: Option<Vec<usize>>,
    /// Time range.
    pub from: Option<f64>,
    /// Time range.
    pub to: Option<f64>,
    /// Unit override.
    pub units: Option<UnitsArg>,
    /// Up-axis override.
    pub up: Option<UpArg>,
    /// Fail, rather than warn, when the file is truncated (the reader would solve the complete
    /// frames it holds). `batch` sets it: a study should not silently lose the end of a trial.
    pub reject_truncated: bool,
    /// A time budget for the whole plan (calibration and every model): `batch --trial-timeout`.
    /// Checked between frames and between calibration iterations.
    pub deadline: Option<Instant>,
}

/// A trial read once, shared by every model.
pub struct ReadTrial {
    /// The trajectories (for a BVH file: its joints and End Sites, in metres).
    pub traj: MarkerTrajectories,
    /// For a BVH file: the skeleton side of the retarget (each model then gets its landmarks
    /// and segment scales).
    pub bvh: Option<SkeletonLandmarks>,
    /// Reader warnings, prefixed with the path.
    pub notes: Vec<String>,
    /// Frame range.
    pub frames: std::ops::Range<usize>,
}

/// Reads a BVH trial: the mapping detected, the unit and up axis guessed unless the plan
/// gives them.
fn read_bvh_trial(plan: &TrialPlan) -> Result<(SkeletonLandmarks, Vec<String>)> {
    let bvh = anatomik::io::bvh::read_bvh(&plan.trial)?;
    let mapping = super::retarget::load_mapping(None, &bvh, "--mapping")
        .with_context(|| format!("{}", plan.trial.display()))?;
    let up = plan.up.map(|u| match u {
        UpArg::Y => SignedAxis::Y,
        UpArg::Z => SignedAxis::Z,
    });
    let sk = SkeletonLandmarks::new(&bvh, &mapping, plan.units.map(Into::into), up)
        .with_context(|| format!("{}", plan.trial.display()))?;
    let notes = sk
        .guess
        .warnings
        .iter()
        .chain(&sk.mapping.notes)
        .map(|n| format!("{}: {n}", plan.trial.display()))
        .collect();
    Ok((sk, notes))
}

/// Reads the plan's trial.
pub fn read_plan_trial(plan: &TrialPlan) -> Result<ReadTrial> {
    let (traj, warnings, bvh) = if trial_format(&plan.trial)? == TrialFormat::Bvh {
        let (sk, notes) = read_bvh_trial(plan)?;
        let warnings = notes
            .into_iter()
            .map(|n| anatomik::io::Warning {
                place: "skeleton".into(),
                message: n,
            })
            .collect();
        (sk.joints.clone(), warnings, Some(sk))
    } else {
        let (traj, warnings) = read_trial(&plan.trial, plan.units, plan.up)
            .with_context(|| format!("reading {}", plan.trial.display()))?;
        (traj, warnings, None)
    };
    if plan.reject_truncated
        && let Some(w) = warnings
            .iter()
            .find(|w| w.message.contains("file truncated"))
    {
        bail!("{}: {w}", plan.trial.display());
    }
    let mut range_warnings = Vec::new();
    let frames = frame_range(
        &traj.time,
        TimeRange::flags(plan.from, plan.to),
        &mut range_warnings,
    )
    .with_context(|| format!("{}", plan.trial.display()))?;
    let mut notes: Vec<String> = warnings
        .iter()
        .map(|w| format!("{}: {w}", plan.trial.display()))
        .collect();
    for w in range_warnings {
        let note = format!("{}: {w}", plan.trial.display());
        errln!("warning: {note}");
        notes.push(note);
    }
    Ok(ReadTrial {
        traj,
        bvh,
        notes,
        frames,
    })
}

/// One model's solve of a trial.
pub struct Solved {
    /// Short name (`hinge`, or a model file's stem).
    pub name: String,
    /// `builtin:hinge` or the path.
    pub source: String,
    /// The figure solved with (calibrated when a static trial was given).
    pub figure: Figure,
    /// The marker map.
    pub map: MarkerMap,
    /// The solution.
    pub solution: TrialSolution,
    /// Its summary.
    pub summary: TrialSummary,
    /// For a BVH retarget: the landmark targets `map` points into (else the trial's
    /// trajectories).
    pub targets: Option<MarkerTrajectories>,
}

/// The short name of a `--model` argument.
pub fn model_name(arg: &str) -> String {
    if anatomik::model::BUILTIN_MODELS.contains(&arg) {
        return arg.into();
    }
    Path::new(arg)
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| arg.into())
}

/// Retargets a read BVH trial onto one model: its landmarks, its segments scaled to the
/// skeleton, the same IK.
fn retarget_with(
    model_arg: &str,
    plan: &TrialPlan,
    read: &ReadTrial,
    sk: &SkeletonLandmarks,
    progress: &mut dyn FnMut(usize),
) -> Result<Solved> {
    if plan.static_trial.is_some() {
        bail!(
            "{}: a BVH motion is calibrated to its own skeleton; a static trial does not apply",
            plan.trial.display()
        );
    }
    let (file, warnings, source) = load_model_file(model_arg, "--model")?;
    let rf = retarget_figure(&file, &source, sk, plan.calibrate != CalibrateArg::None)
        .with_context(|| format!("retargeting {} onto {source}", plan.trial.display()))?;
    let (targets, map) = landmark_trajectories(sk, &rf);
    let lab = lab_to_world(&rf.figure, targets.up_axis, None);
    let trial = plan.trial.display().to_string();
    let solution = solve_trial(
        &rf.figure,
        &targets,
        &map,
        &lab.world_from_lab(),
        read.frames.clone(),
        &IkOptions {
            deadline: plan.deadline,
            ..IkOptions::default()
        },
        progress,
    )
    .with_context(|| format!("retargeting {trial} onto {source}"))?;
    let mut notes: Vec<String> = warnings.iter().map(|w| format!("{source}: {w}")).collect();
    notes.extend(read.notes.iter().cloned());
    notes.extend(rf.notes.iter().map(|n| format!("{trial}: {n}")));
    let mut summary = summarize(&source, &trial, &solution, &map, notes);
    summary.lab_frame = Some(lab);
    summary.calibration = Some(anatomik::report::CalibrationSummary::skeleton(
        rf.scales.iter().map(|s| (s.link.clone(), s.scale)),
    ));
    summary.retarget = Some(serde_json::json!({
        "mapping": sk.mapping.mapping,
        "units": sk.units,
        "unit_basis": sk.guess.unit_basis,
        "up_axis": sk.up,
        "up_basis": sk.guess.up_basis,
        "scales": rf.scales,
    }));
    Ok(Solved {
        name: model_name(model_arg),
        source,
        figure: rf.figure,
        map,
        solution,
        summary,
        targets: Some(targets),
    })
}

/// The plan's marker set for a model, with its weight overrides, and the detection's note
/// (`auto`: chosen from the trial's labels).
fn plan_markerset(
    plan: &TrialPlan,
    fig: &Figure,
    traj: &anatomik::io::MarkerTrajectories,
) -> Result<(anatomik::ik::MarkerSet, Option<String>)> {
    let (mut set, note) = load_markerset(&plan.markerset, fig, Some(traj), "--markerset")?;
    for (label, _, w) in set.entries.iter_mut() {
        if let Some(v) = plan.weights.get(label.as_str()) {
            *w = *v;
        }
    }
    Ok((set, note))
}

/// Solves a read trial with one model, fitted to the subject first as the plan says; a
/// calibrated model is written into `out` (folder and stem) when given.
pub fn solve_with(
    model_arg: &str,
    plan: &TrialPlan,
    read: &ReadTrial,
    out: Option<(&Path, &str)>,
    progress: &mut dyn FnMut(usize),
) -> Result<Solved> {
    if let Some(sk) = &read.bvh {
        return retarget_with(model_arg, plan, read, sk, progress);
    }
    let m = load_model(model_arg, "--model")?;
    let (set, set_note) = plan_markerset(plan, &m.figure, &read.traj)?;
    let lab = lab_to_world(&m.figure, read.traj.up_axis, plan.up.map(Into::into));
    let request = SubjectRequest {
        mode: plan.calibrate,
        static_trial: plan.static_trial.clone(),
        mass: plan.mass,
        height: plan.height,
        units: plan.units,
        up: plan.up,
        subject_specific: None,
        frames: plan.calibration_frames.clone(),
        deadline: plan.deadline,
    };
    let subject = fit_subject(
        &request,
        model_arg,
        &m.figure,
        &plan.markerset,
        &set,
        &read.traj,
        &lab.world_from_lab(),
        read.frames.clone(),
        out,
    )?;
    let figure = subject.figure;
    let trial = plan.trial.display().to_string();
    let map = set.resolve_trial(&figure, &read.traj, &plan.markerset)?;
    let solution = solve_trial(
        &figure,
        &read.traj,
        &map,
        &lab.world_from_lab(),
        read.frames.clone(),
        &IkOptions {
            deadline: plan.deadline,
            ..IkOptions::default()
        },
        progress,
    )
    .with_context(|| format!("solving {trial} with {}", m.source))?;
    let mut notes: Vec<String> = m
        .warnings
        .iter()
        .map(|w| format!("{}: {w}", m.source))
        .collect();
    notes.extend(read.notes.iter().cloned());
    let mut summary = summarize(&m.source, &trial, &solution, &map, notes);
    summary.markerset = Some(set_note.unwrap_or_else(|| plan.markerset.clone()));
    summary.calibration = Some(subject.summary);
    judge(
        &mut summary,
        &figure,
        &read.traj,
        &map,
        &lab.world_from_lab(),
        &solution,
        read.frames.clone(),
        true,
    );
    summary.lab_frame = Some(lab);
    Ok(Solved {
        name: model_name(model_arg),
        source: m.source,
        figure,
        map,
        solution,
        summary,
        targets: None,
    })
}

/// The heel marker (right side first) and the pelvis markers of a solve, as trial point
/// indices, for gait events.
fn gait_markers(s: &Solved, regions: &[Region]) -> Option<(usize, String, Vec<usize>)> {
    let pairs = &s.map.pairs;
    let pelvis: Vec<usize> = pairs
        .iter()
        .zip(regions)
        .filter(|(_, r)| **r == Region::Pelvis)
        .map(|(p, _)| p.point)
        .collect();
    if pelvis.len() < 2 {
        return None;
    }
    let heels: Vec<&anatomik::ik::MappedMarker> = pairs
        .iter()
        .zip(regions)
        .filter(|(p, r)| **r == Region::Foot && p.label.to_ascii_uppercase().contains("HEE"))
        .map(|(p, _)| p)
        .collect();
    let right = heels.iter().find(|p| {
        let l = p.label.to_ascii_uppercase();
        l.starts_with('R')
            || s.figure.links()[s.figure.markers()[p.marker.index()].link.index()]
                .name
                .ends_with("_r")
    });
    let heel = right.or(heels.first())?;
    Some((heel.point, heel.label.clone(), pelvis))
}

/// The frames the first model's motion calibration would pick, for every model (`None` when
/// they cannot be picked: each model then tries on its own).
fn shared_calibration_frames(
    plan: &TrialPlan,
    model: &str,
    read: &ReadTrial,
) -> Option<Vec<usize>> {
    let (file, _, _) = super::model_arg::load_model_file(model, "--models").ok()?;
    let (fig, _) = file.build(model).ok()?;
    let (set, _) = plan_markerset(plan, &fig, &read.traj).ok()?;
    anatomik::ik::calibration::motion_frames(
        &file,
        &read.traj,
        &set,
        read.frames.clone(),
        &anatomik::ik::CalibrationOptions::default(),
    )
    .ok()
}

/// How the models of a comparison were fitted to the subject, in words.
fn calibration_phrase(cals: &[&anatomik::report::CalibrationSummary]) -> String {
    let sources: Vec<&str> = cals.iter().map(|c| c.source).collect();
    if sources.iter().all(|s| *s == "motion") {
        let frames = cals.first().map_or(0, |c| c.frames);
        let same = cals
            .windows(2)
            .all(|w| w[0].frame_indices == w[1].frame_indices);
        format!(
            "each calibrated on its own from the motion trial, on {} {frames} frames",
            if same { "the same" } else { "about" }
        )
    } else if sources.iter().all(|s| *s == "static") {
        "each calibrated on its own on the static trial".into()
    } else if sources.iter().all(|s| *s == "none") {
        "each as loaded, without calibration".into()
    } else {
        let parts: Vec<String> = cals.iter().map(|c| c.source.to_string()).collect();
        format!(
            "calibrated as follows, model by model: {}",
            parts.join(", ")
        )
    }
}

/// The stem of a trial's outputs.
pub fn trial_stem(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "trial".into())
}

/// Solves the plan's trial with each model and writes, into `out`: each model's trial outputs
/// (`<stem>_<model>.mot`, …), the SVG plots, `compare.md`, `report.html` and, last,
/// `compare.json` (so that its presence means the set is complete).
pub fn compare_trial(
    plan: &TrialPlan,
    models: &[String],
    out: &Path,
    settings_hash: Option<&str>,
    progress: &mut dyn FnMut(usize),
) -> Result<Comparison> {
    if models.is_empty() {
        bail!("--models names no model");
    }
    let mut names: Vec<String> = models.iter().map(|m| model_name(m)).collect();
    for i in 0..names.len() {
        if names[..i].contains(&names[i]) {
            names[i] = format!("{}_{}", names[i], i + 1);
        }
    }
    let read = read_plan_trial(plan)?;
    let stem = trial_stem(&plan.trial);
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    // Every model is calibrated on the same frames of the motion: those the first model picks.
    let mut plan = plan.clone();
    if plan.static_trial.is_none()
        && plan.calibrate == CalibrateArg::Auto
        && plan.calibration_frames.is_none()
    {
        plan.calibration_frames = shared_calibration_frames(&plan, &models[0], &read);
    }
    let plan = &plan;
    let mut solved = Vec::new();
    for (arg, name) in models.iter().zip(&names) {
        let sub_stem = format!("{stem}_{name}");
        let mut s = solve_with(arg, plan, &read, Some((out, &sub_stem)), progress)?;
        s.name = name.clone();
        write_trial_outputs(out, &format!("{stem}_{name}"), &s.solution, &s.summary)?;
        solved.push(s);
    }
    let regions: Vec<_> = solved
        .iter()
        .map(|s| marker_regions(&s.figure, &s.map))
        .collect();
    let runs: Vec<ModelRun> = solved
        .iter()
        .zip(&regions)
        .map(|(s, r)| ModelRun {
            name: &s.name,
            source: &s.source,
            solution: &s.solution,
            regions: r,
        })
        .collect();
    let calibrations: Vec<&anatomik::report::CalibrationSummary> = solved
        .iter()
        .filter_map(|s| s.summary.calibration.as_ref())
        .collect();
    let mut c = compare(
        &plan.trial.display().to_string(),
        calibrations.iter().any(|k| k.source != "none"),
        &runs,
    );
    c.calibration = Some(calibration_phrase(&calibrations));
    for (m, s) in c.models.iter_mut().zip(&solved) {
        m.calibration = s.summary.calibration.as_ref().map(|k| k.line());
        m.quality = s.summary.quality.clone();
    }
    c.summary = anatomik::report::summary_paragraph(&c);
    c.settings_hash = settings_hash.map(str::to_string);
    if let Some((heel, label, pelvis)) = gait_markers(&solved[0], &regions[0]) {
        let strikes = heel_strikes(
            &read.traj,
            &read.traj.up_axis.world_from_lab(),
            read.frames.clone(),
            heel,
            &pelvis,
        );
        let time: Vec<f64> = solved[0].solution.frames.iter().map(|f| f.time).collect();
        c.gait_cycles = cycles(&strikes, &time);
        c.gait_heel = Some(label);
    }

    let (residual_svg, residual_axis) = plots::residual_plot_with_frame(&runs)?;
    let mut figures: Vec<(String, String, String)> = vec![(
        "residuals.svg".into(),
        "Per-frame RMS marker error of each model over the trial.".into(),
        residual_svg,
    )];
    if let Some(svg) = plots::cycle_residual_plot(&runs, &c.gait_cycles)? {
        figures.push((
            "residuals_cycle.svg".into(),
            format!(
                "Per-frame RMS over the gait cycle, one line per cycle (heel strikes of {} by the Zeni coordinate method).",
                c.gait_heel.as_deref().unwrap_or("the heel")
            ),
            svg,
        ));
    }
    for p in &c.comparisons {
        figures.push((
            format!("markers_{}.svg", p.model),
            format!(
                "Per-marker mean difference {} − {} with 95 % intervals (above 0: {} fits better).",
                p.baseline, p.model, p.model
            ),
            plots::marker_difference_plot(p)?,
        ));
    }
    figures.push((
        "joints.svg".into(),
        "Primary coordinates of every model, overlaid.".into(),
        plots::joint_plot(&runs)?,
    ));
    if let Some(svg) = plots::secondary_plot(&runs)? {
        figures.push((
            "secondary.svg".into(),
            "Secondary motions (coupled motions and joint readouts).".into(),
            svg,
        ));
    }
    for (file, _, svg) in &figures {
        let p = out.join(file);
        write_bytes_atomic(&p, svg.as_bytes())
            .with_context(|| format!("writing {}", p.display()))?;
    }
    let md = out.join("compare.md");
    write_bytes_atomic(&md, to_markdown(&c).as_bytes())
        .with_context(|| format!("writing {}", md.display()))?;
    let captions: Vec<(String, String)> = figures
        .into_iter()
        .map(|(_, caption, svg)| (caption, svg))
        .collect();
    // The 3D view; a trial it cannot show still gets its report.
    let view = match super::view::view_of(&plan.trial.display().to_string(), &solved, &read) {
        Ok(mut v) => {
            v.residual_plot = Some(residual_axis);
            Some(anatomik::report::view::view_section(&v))
        }
        Err(e) => {
            errln!(
                "warning: {}: no 3D view in report.html: {e:#}",
                plan.trial.display()
            );
            None
        }
    };
    let html = out.join("report.html");
    write_bytes_atomic(
        &html,
        compare_html_with(&c, &captions, view.as_deref()).as_bytes(),
    )
    .with_context(|| format!("writing {}", html.display()))?;
    let json = out.join("compare.json");
    write_bytes_atomic(&json, serde_json::to_string_pretty(&c)?.as_bytes())
        .with_context(|| format!("writing {}", json.display()))?;
    Ok(c)
}

pub fn run(args: CompareArgs) -> Result<ExitCode> {
    // A misspelt model is reported against --models, before any solving.
    for m in &args.models {
        load_model(m, "--models")?;
    }
    let plan = TrialPlan {
        trial: args.trial.clone(),
        markerset: args.markerset.clone(),
        weights: BTreeMap::new(),
        static_trial: args.subject.static_trial.clone(),
        calibrate: args.subject.calibrate,
        mass: args.subject.mass,
        height: args.subject.height,
        calibration_frames: None,
        from: args.from,
        to: args.to,
        units: args.lab.units,
        up: args.lab.up,
        reject_truncated: false,
        deadline: None,
    };
    let bar = (!args.quiet && std::io::stderr().is_terminal()).then(|| {
        let b = indicatif::ProgressBar::new_spinner();
        b.set_message(format!("comparing {}", args.models.join(", ")));
        b
    });
    let c = compare_trial(&plan, &args.models, &args.out, None, &mut |_| {
        if let Some(b) = &bar {
            b.tick();
        }
    })?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    if !args.quiet {
        outln!("{}", c.summary);
        for m in &c.models {
            outln!(
                "  {:<12} mean RMS {:>7} mm  solved {}/{}  {:.2} s  quality {}",
                m.name,
                m.mean_rms_mm
                    .map(|v| format!("{v:.2}"))
                    .unwrap_or_else(|| "–".into()),
                m.solved,
                m.frames,
                m.seconds,
                m.quality
                    .as_ref()
                    .map_or("–".to_string(), |q| q.verdict.name().to_string())
            );
        }
        outln!("wrote {}", args.out.join("report.html").display());
    }
    Ok(ExitCode::SUCCESS)
}
