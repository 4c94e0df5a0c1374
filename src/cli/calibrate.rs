//! `anatomik calibrate`: scale a model to a subject from a static trial and place its markers;
//! with `--setup`, as an OpenSim Scale tool setup says.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args;

use anatomik::ik::calibration::{STATIC_MOVEMENT_LIMIT, middle_window, static_check};
use anatomik::ik::{
    Calibration, CalibrationOptions, FunctionalTrial, MarkerSet, calibrate, calibrate_functional,
    lab_to_world,
};
use anatomik::model::ModelFile;

use super::model_arg::load_model_file;
use super::solve::{TimeRange, frame_range, load_markerset};
use super::trial_arg::{LabArgs, UnitsArg, UpArg, read_trial};

#[derive(Args, Debug)]
pub struct CalibrateArgs {
    /// The static trial: a .c3d or .trc file [default with --setup: the setup's marker file].
    static_trial: Option<PathBuf>,
    /// Built-in model name (anatomical, hinge) or a model file (.toml, .osim, .bioMod)
    /// [default: with --setup, the setup's model_file with its marker_set_file; else anatomical].
    #[arg(long)]
    model: Option<String>,
    /// Marker set: a TOML file, `plug-in-gait`, `gait2354`, or `identity` (trial labels = model
    /// marker names) [default: identity].
    #[arg(long)]
    markerset: Option<String>,
    /// An OpenSim Scale tool setup (XML): its generic model and marker set, mass and height,
    /// measurement set and manual scales (ModelScaler, over its time range), and its marker
    /// placer's weights, static window and `max_marker_movement`. The command line overrides
    /// what it names.
    #[arg(long, value_name = "SETUP.xml")]
    setup: Option<PathBuf>,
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
    /// Refuse (exit 2), rather than warn, when a marker moves more than
    /// `--max-marker-movement` during the static window: the trial is not static.
    #[arg(long)]
    strict: bool,
    /// The static check's threshold (mm): the largest distance a marker may move from its
    /// mean position during the static window (OpenSim's `max_marker_movement`).
    #[arg(long, value_name = "MM", default_value_t = STATIC_MOVEMENT_LIMIT * 1e3)]
    max_marker_movement: f64,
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
    /// The marker set already resolved (with any weight overrides); else `markerset` is loaded.
    pub set: Option<&'a MarkerSet>,
    /// Refuse a static window whose markers move (else warn).
    pub strict: bool,
    pub mass: Option<f64>,
    pub height: Option<f64>,
    pub from: Option<f64>,
    pub to: Option<f64>,
    pub units: Option<UnitsArg>,
    pub up: Option<UpArg>,
    pub functional: Option<&'a Path>,
    /// The static check's threshold (m).
    pub max_movement: f64,
    /// The model already loaded (with its source), instead of loading `model`.
    pub file: Option<(&'a ModelFile, &'a str)>,
    /// Calibration options to start from (a Scale setup's held scales), instead of the default.
    pub options: Option<&'a CalibrationOptions>,
}

/// Runs a calibration and writes the model and the JSON report.
pub fn run_plan(plan: &CalibrationPlan<'_>, out: &Path, report: &Path) -> Result<Calibration> {
    let (cal, name, source) = calibrate_plan(plan, None)?;
    write_calibration(&cal, out, report, &name, &source)?;
    Ok(cal)
}

/// Writes a calibrated model (TOML with the summary in its header) and its JSON report;
/// `on` names what it was calibrated on (the static trial, or the motion), `source` the model.
pub fn write_calibration(
    cal: &Calibration,
    out: &Path,
    report: &Path,
    on: &str,
    source: &str,
) -> Result<()> {
    for p in [out, report] {
        if let Some(dir) = p.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
    }
    anatomik::io::write_bytes_atomic(out, cal.model_text().as_bytes())
        .with_context(|| format!("writing {}", out.display()))?;
    let json = serde_json::to_string_pretty(&serde_json::json!({
        "calibrated_on": on,
        "static_trial": (cal.report.source == anatomik::ik::CalibrationSource::Static).then_some(on),
        "model_source": source,
        "output": out.display().to_string(),
        "calibration": cal.report,
    }))?;
    anatomik::io::write_bytes_atomic(report, json.as_bytes())
        .with_context(|| format!("writing {}", report.display()))?;
    Ok(())
}

/// Calibrates without writing anything: the calibration, the static trial's name and the
/// model's source. `deadline`: [`CalibrationOptions::deadline`].
pub fn calibrate_plan(
    plan: &CalibrationPlan<'_>,
    deadline: Option<std::time::Instant>,
) -> Result<(Calibration, String, String)> {
    let (file, source) = match plan.file {
        Some((f, s)) => (f.clone(), s.to_owned()),
        None => {
            let (file, warnings, source) = load_model_file(plan.model, "--model")?;
            for w in &warnings {
                errln!("warning: {source}: {w}");
            }
            (file, source)
        }
    };
    let (fig, _) = file
        .build(&source)
        .with_context(|| format!("loading model {source}"))?;
    let (traj, tw) = read_trial(plan.static_trial, plan.units, plan.up)?;
    let name = plan.static_trial.display().to_string();
    for w in &tw {
        errln!("warning: {name}: {w}");
    }
    let loaded;
    let set = match plan.set {
        Some(s) => s,
        None => {
            loaded = load_markerset(plan.markerset, &fig, "--markerset")?;
            &loaded
        }
    };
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
    let base = plan.options.cloned().unwrap_or_default();
    let mut options = CalibrationOptions {
        mass: plan.mass.or(base.mass),
        height: plan.height.or(base.height),
        deadline,
        ..base
    };
    if let (Some(h), Some(h0), None) = (plan.height, fig.parameters().height, plan.options) {
        let s = h / h0;
        anyhow::ensure!(
            (0.7..=1.4).contains(&s),
            "--height {h} m is {s:.2} times the model's {h0} m: outside the scale bounds 0.7–1.4"
        );
        options.initial_scale = s;
    }
    // Is the static window static? The markers the set maps, by label.
    let labels: Vec<String> = set
        .resolve(&fig, &traj.labels, plan.markerset)
        .map(|m| m.pairs.iter().map(|p| p.label.clone()).collect())
        .unwrap_or_default();
    let check = static_check(&traj, frames.clone(), &labels, plan.max_movement);
    if !check.passed() {
        anyhow::ensure!(!plan.strict, "{name}: {check} (--strict)");
        errln!("warning: {name}: {check}");
    }
    let lab = lab_to_world(&fig, traj.up_axis, plan.up.map(Into::into)).world_from_lab();
    let cal = match plan.functional {
        None => calibrate(&file, &traj, set, &lab, frames, &options),
        Some(path) => {
            let (motion, _) = read_trial(path, plan.units, plan.up)?;
            let motion_lab =
                lab_to_world(&fig, motion.up_axis, plan.up.map(Into::into)).world_from_lab();
            let cal = calibrate_functional(
                &file,
                &traj,
                set,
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
    if !cal.report.markers.iter().any(|m| m.fixed)
        && cal.report.measurements.is_empty()
        && plan.options.is_none()
    {
        errln!(
            "warning: no observed marker is fixed and the marker set has no measurements: the scale \
             factors stay at their initial values (flag bony landmarks `fixed` in the model or the \
             marker set)"
        );
    }
    Ok((cal, name, source))
}

/// `calibrate --setup`: what the Scale setup decides (the model, the marker set, the held
/// scales, the static trial and window), resolved against the command line.
struct FromSetup {
    file: ModelFile,
    source: String,
    set: MarkerSet,
    options: CalibrationOptions,
    static_trial: PathBuf,
    window: Option<(f64, f64)>,
    max_movement: Option<f64>,
}

fn from_setup(args: &CalibrateArgs, path: &Path) -> Result<FromSetup> {
    use anatomik::io::opensim_scale::{read_marker_set, read_scale_setup};
    let name = path.display().to_string();
    let setup = read_scale_setup(path)?;
    for w in &setup.warnings {
        errln!("warning: {w}");
    }
    let mut notes = Vec::new();
    let (mut file, source) = match (&args.model, &setup.model_file) {
        (Some(m), _) => {
            let (f, _, s) = load_model_file(m, "--model")?;
            (f, s)
        }
        (None, Some(m)) => {
            let p = setup.resolve(m);
            let (f, _, s) =
                load_model_file(&p.display().to_string(), &format!("{name}: model_file"))?;
            (f, s)
        }
        (None, None) => {
            let (f, _, s) = load_model_file("anatomical", "--model")?;
            (f, s)
        }
    };
    // The setup's marker set goes on its own model (a model from --model keeps its markers).
    if let (None, Some(ms)) = (&args.model, &setup.marker_set_file) {
        let markers = read_marker_set(&setup.resolve(ms))
            .with_context(|| format!("{name}: marker_set_file"))?;
        anatomik::ik::calibration::opensim::apply_marker_set(&mut file, &markers, &mut notes);
    }
    let (fig, _) = file
        .build(&source)
        .with_context(|| format!("loading model {source}"))?;
    let set = load_markerset(
        args.markerset.as_deref().unwrap_or("identity"),
        &fig,
        "--markerset",
    )?;
    let marker_file = |f: Option<&String>| f.map(|m| setup.resolve(m));
    let scaler_file = marker_file(setup.scaler.as_ref().and_then(|s| s.marker_file.as_ref()));
    let placer_file = marker_file(setup.placer.as_ref().and_then(|p| p.marker_file.as_ref()));
    let static_trial = args
        .static_trial
        .clone()
        .or(placer_file.clone())
        .or(scaler_file.clone())
        .with_context(|| {
            format!("{name}: the setup names no marker_file; give the static trial")
        })?;
    // The measurements, on the model scaler's marker file and window.
    let scaler_trial = scaler_file.unwrap_or_else(|| static_trial.clone());
    let (traj, _) = read_trial(&scaler_trial, args.lab.units, args.lab.up)?;
    let frames = match setup.scaler.as_ref().and_then(|s| s.time_range) {
        Some((a, b)) => {
            let mut w = Vec::new();
            frame_range(
                &traj.time,
                TimeRange {
                    from: Some((a, "the model scaler's time_range start")),
                    to: Some((b, "the model scaler's time_range end")),
                },
                &mut w,
            )
            .with_context(|| scaler_trial.display().to_string())?
        }
        None => 0..traj.num_samples(),
    };
    let lab = lab_to_world(&fig, traj.up_axis, args.lab.up.map(Into::into)).world_from_lab();
    let plan =
        anatomik::ik::calibration::opensim::scale_plan(&file, &setup, &set, &traj, frames, &lab)
            .with_context(|| format!("{name}: the model scaler"))?;
    for n in notes.iter().chain(&plan.notes) {
        errln!("note: {name}: {n}");
    }
    for m in &plan.measured {
        errln!(
            "note: {name}: measurement {} = {:.5} ({} pairs) for {}",
            m.name,
            m.scale,
            m.pairs_used,
            m.links.join(" ")
        );
    }
    Ok(FromSetup {
        file,
        source,
        set: plan.set,
        options: plan.options,
        static_trial,
        window: plan.placer_window,
        max_movement: plan.max_marker_movement,
    })
}

pub fn run(args: CalibrateArgs) -> Result<ExitCode> {
    let from = args
        .setup
        .as_deref()
        .map(|p| from_setup(&args, p))
        .transpose()?;
    let static_trial = match (&args.static_trial, &from) {
        (Some(s), _) => s.clone(),
        (None, Some(f)) => f.static_trial.clone(),
        (None, None) => anyhow::bail!(
            "no static trial: give a .c3d or .trc file (or an OpenSim Scale setup with --setup)"
        ),
    };
    let model = args.model.clone().unwrap_or_else(|| "anatomical".into());
    let markerset = args.markerset.clone().unwrap_or_else(|| "identity".into());
    let window = from.as_ref().and_then(|f| f.window);
    let plan = CalibrationPlan {
        static_trial: &static_trial,
        model: &model,
        markerset: &markerset,
        mass: args.mass,
        height: args.height,
        from: args.from.or(window.map(|w| w.0)),
        to: args.to.or(window.map(|w| w.1)),
        units: args.lab.units,
        up: args.lab.up,
        functional: args.functional.as_deref(),
        set: from.as_ref().map(|f| &f.set),
        strict: args.strict,
        max_movement: from
            .as_ref()
            .and_then(|f| f.max_movement)
            .unwrap_or(args.max_marker_movement * 1e-3),
        file: from.as_ref().map(|f| (&f.file, f.source.as_str())),
        options: from.as_ref().map(|f| &f.options),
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
