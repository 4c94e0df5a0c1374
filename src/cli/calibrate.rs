//! `anatomik calibrate`: scale a model to a subject from a static trial and place its markers.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args;

use anatomik::ik::calibration::middle_window;
use anatomik::ik::{
    Calibration, CalibrationOptions, FunctionalTrial, calibrate, calibrate_functional, lab_to_world,
};

use super::model_arg::load_model_file;
use super::solve::{TimeRange, frame_range, load_markerset};
use super::trial_arg::{LabArgs, UnitsArg, UpArg, read_trial};

#[derive(Args, Debug)]
pub struct CalibrateArgs {
    /// The static trial: a .c3d or .trc file.
    static_trial: PathBuf,
    /// Built-in model name (anatomical, hinge) or a model file (.toml, .osim, .bioMod).
    #[arg(long, default_value = "anatomical")]
    model: String,
    /// Marker set: a TOML file, `plug-in-gait`, `gait2354`, `joint-centres`, `identity`, or
    /// `auto` (chosen from the static trial's labels).
    #[arg(long, default_value = "auto")]
    markerset: String,
    /// Subject mass (kg), written to the model.
    #[arg(long, value_name = "KG")]
    mass: Option<f64>,
    /// Subject height (m): written to the model, and the initial scale is height / model height.
    #[arg(long, value_name = "M")]
    height: Option<f64>,
    /// Start of the static window (s); default: the middle second of the trial.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    from: Option<f64>,
    /// End of the static window (s).
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    to: Option<f64>,
    /// A motion trial (.c3d or .trc) for functional hip joint centres (sphere fit of the thigh
    /// markers in the pelvis frame); the hips move there and the calibration is re-run.
    #[arg(long, value_name = "TRIAL")]
    functional: Option<PathBuf>,
    /// The personalised model file to write (TOML).
    #[arg(long)]
    out: PathBuf,
    /// The JSON report (default: the output path with extension `.json`).
    #[arg(long)]
    report: Option<PathBuf>,
    #[command(flatten)]
    lab: LabArgs,
    /// No summary on stdout.
    #[arg(long)]
    quiet: bool,
}

/// A resolved calibration request (shared with `solve --static`).
pub struct CalibrationPlan<'a> {
    pub static_trial: &'a Path,
    pub model: &'a str,
    pub markerset: &'a str,
    pub mass: Option<f64>,
    pub height: Option<f64>,
    pub from: Option<f64>,
    pub to: Option<f64>,
    pub units: Option<UnitsArg>,
    pub up: Option<UpArg>,
    pub functional: Option<&'a Path>,
}

/// Runs a calibration and writes the model and the JSON report.
pub fn run_plan(plan: &CalibrationPlan<'_>, out: &Path, report: &Path) -> Result<Calibration> {
    let (cal, name, source) = calibrate_plan(plan, None)?;
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    anatomik::io::write_bytes_atomic(out, cal.model_text().as_bytes())
        .with_context(|| format!("writing {}", out.display()))?;
    let json = serde_json::to_string_pretty(&serde_json::json!({
        "static_trial": name,
        "model_source": source,
        "output": out.display().to_string(),
        "calibration": cal.report,
    }))?;
    anatomik::io::write_bytes_atomic(report, json.as_bytes())
        .with_context(|| format!("writing {}", report.display()))?;
    Ok(cal)
}

/// The model to solve with for `compare` and `batch`: calibrated on the static trial (its
/// middle second, with the given marker set) when one is given, else as loaded.
pub fn figure_for(
    model_arg: &str,
    model: &super::model_arg::LoadedModel,
    static_path: Option<&Path>,
    markerset: &str,
    deadline: Option<std::time::Instant>,
) -> Result<anatomik::model::Figure> {
    let Some(static_trial) = static_path else {
        return Ok(model.figure.clone());
    };
    let plan = CalibrationPlan {
        static_trial,
        model: model_arg,
        markerset,
        mass: None,
        height: None,
        from: None,
        to: None,
        units: None,
        up: None,
        functional: None,
    };
    let (cal, _, source) = calibrate_plan(&plan, deadline)?;
    let (fig, _) = cal.model.build(&format!(
        "{source} calibrated on {}",
        static_trial.display()
    ))?;
    Ok(fig)
}

/// Calibrates without writing anything: the calibration, the static trial's name and the
/// model's source. `deadline`: [`CalibrationOptions::deadline`].
fn calibrate_plan(
    plan: &CalibrationPlan<'_>,
    deadline: Option<std::time::Instant>,
) -> Result<(Calibration, String, String)> {
    let (file, warnings, source) = load_model_file(plan.model, "--model")?;
    for w in &warnings {
        errln!("warning: {source}: {w}");
    }
    let (fig, _) = file.build(&source).context("loading model")?;
    let (traj, tw) = read_trial(plan.static_trial, plan.units, plan.up)?;
    let name = plan.static_trial.display().to_string();
    for w in &tw {
        errln!("warning: {name}: {w}");
    }
    let (set, note) = load_markerset(plan.markerset, &fig, Some(&traj), "--markerset")?;
    if let Some(note) = note {
        errln!("note: {name}: {note}");
    }
    let frames = if plan.from.is_some() || plan.to.is_some() {
        let mut range_warnings = Vec::new();
        let frames = frame_range(
            &traj.time,
            TimeRange::flags(plan.from, plan.to),
            &mut range_warnings,
        )
        .with_context(|| name.clone())?;
        for w in &range_warnings {
            errln!("warning: {name}: {w}");
        }
        frames
    } else {
        middle_window(&traj.time, 1.0)
    };
    let mut options = CalibrationOptions {
        mass: plan.mass,
        height: plan.height,
        deadline,
        ..CalibrationOptions::default()
    };
    if let (Some(h), Some(h0)) = (plan.height, fig.parameters().height) {
        let s = h / h0;
        anyhow::ensure!(
            (0.7..=1.4).contains(&s),
            "--height {h} m is {s:.2} times the model's {h0} m: outside the scale bounds 0.7–1.4"
        );
        options.initial_scale = s;
    }
    let lab = lab_to_world(&fig, traj.up_axis, plan.up.map(Into::into)).world_from_lab();
    let cal = match plan.functional {
        None => calibrate(&file, &traj, &set, &lab, frames, &options),
        Some(path) => {
            let (motion, _) = read_trial(path, plan.units, plan.up)?;
            let motion_lab =
                lab_to_world(&fig, motion.up_axis, plan.up.map(Into::into)).world_from_lab();
            let cal = calibrate_functional(
                &file,
                &traj,
                &set,
                &lab,
                frames,
                FunctionalTrial {
                    traj: &motion,
                    world_from_lab: &motion_lab,
                    frames: 0..motion.num_samples(),
                },
                &options,
            );
            if let Ok(c) = &cal {
                if c.report.functional.is_empty() {
                    errln!(
                        "warning: {}: no joint centre found (needs 3 root-link markers and thigh markers in 10 frames)",
                        path.display()
                    );
                }
                for (f, applied) in &c.report.functional {
                    let shift = (nalgebra::Vector3::from(f.centre)
                        - nalgebra::Vector3::from(f.model_centre))
                    .norm();
                    errln!(
                        "functional {}: moved {:.1} mm (sphere RMS {:.2} mm, {} frames){}",
                        f.joint,
                        shift * 1e3,
                        f.rms_mm,
                        f.frames,
                        if *applied { "" } else { "; too far, not applied" }
                    );
                }
            }
            cal
        }
    }
    .with_context(|| format!("calibrating {source} on {name}"))?;
    if !cal.report.markers.iter().any(|m| m.fixed) && cal.report.measurements.is_empty() {
        errln!(
            "warning: no observed marker is fixed and the marker set has no measurements: the scale \
             factors stay at their initial values (flag bony landmarks `fixed` in the model or the \
             marker set)"
        );
    }
    Ok((cal, name, source))
}

pub fn run(args: CalibrateArgs) -> Result<ExitCode> {
    let plan = CalibrationPlan {
        static_trial: &args.static_trial,
        model: &args.model,
        markerset: &args.markerset,
        mass: args.mass,
        height: args.height,
        from: args.from,
        to: args.to,
        units: args.lab.units,
        up: args.lab.up,
        functional: args.functional.as_deref(),
    };
    let report = args
        .report
        .clone()
        .unwrap_or_else(|| args.out.with_extension("json"));
    let cal = run_plan(&plan, &args.out, &report)?;
    if !args.quiet {
        let r = &cal.report;
        outln!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "model": args.out.display().to_string(),
                "report": report.display().to_string(),
                "markers": r.markers_used,
                "static_rms_mm": r.rms_mm,
                "static_fixed_rms_mm": r.fixed_rms_mm,
                "static_max_mm": r.max_mm,
                "worst": r.worst,
                "scales": r.scales.iter().map(|s| (s.link.clone(), s.scale)).collect::<Vec<_>>(),
            }))?
        );
    }
    Ok(ExitCode::SUCCESS)
}
