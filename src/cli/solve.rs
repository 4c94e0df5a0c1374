//! `anatomik solve`: marker IK of one trial.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::Args;

use anatomik::ik::{IkOptions, MarkerSet, lab_to_world, solve_trial_chunked};
use anatomik::io::{PointKind, TimeWindow};
use anatomik::model::BUILTIN_MODELS;
use anatomik::report::{
    PathOrigin, SetupPaths, summarize, write_trial_outputs, write_trial_outputs_timed,
};

use super::model_arg::load_model;
use super::names::unknown_builtin_or_file;
use super::trial_arg::{LabArgs, read_trial, read_trial_window};

#[derive(Args, Debug)]
pub struct SolveArgs {
    /// The trial: a .c3d or .trc file [default with --setup: the setup's marker_file].
    trial: Option<PathBuf>,
    /// Built-in model name (anatomical, hinge) or a model file [default: with --setup, the
    /// setup's model_file; else anatomical].
    #[arg(long)]
    model: Option<String>,
    /// Marker set: a TOML file, `plug-in-gait`, `gait2354`, `joint-centres`, `identity` (trial
    /// labels = model marker names), or `auto` (chosen from the trial's labels).
    #[arg(long, default_value = "auto")]
    markerset: String,
    /// Start time (s), inclusive; snapped to the nearest sample.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    from: Option<f64>,
    /// End time (s), inclusive; snapped to the nearest sample.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    to: Option<f64>,
    /// An OpenSim InverseKinematicsTool setup (XML): its marker weights, coordinate tasks and
    /// time range (which `--from`/`--to` override), and its model_file, marker_file and
    /// output_motion_file (relative to the setup's folder) where the command line names none.
    /// Replaces `--markerset`.
    #[arg(long, value_name = "SETUP.xml", conflicts_with = "markerset")]
    setup: Option<PathBuf>,
    /// Robust loss per marker: `linear` (default), `huber:S`, `soft-l1:S` or `cauchy:S`, with the
    /// scale S in millimetres (e.g. `cauchy:20` down-weights label swaps and outliers).
    #[arg(long, default_value = "linear", value_name = "LOSS[:MM]")]
    loss: String,
    /// Threads for this one trial: the frames are solved in chunks on N threads, each chunk
    /// cold-started 20 frames before its first (results equal the sequential solve's to the
    /// solver's tolerance where the solution is unique). Trials under 400 frames, and 1, solve
    /// sequentially.
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..=1024))]
    jobs: u16,
    #[command(flatten)]
    subject: super::subject::SubjectArgs,
    /// Output folder (created if needed) [default: with --setup, the folder of its
    /// output_motion_file, whose name is then the outputs' stem; else the current folder].
    #[arg(long)]
    out: Option<PathBuf>,
    #[command(flatten)]
    lab: LabArgs,
    #[command(flatten)]
    keypoints: Box<super::keypoints::KeypointArgs>,
    #[command(flatten)]
    gait: super::gait::GaitArgs,
    /// No progress bar and no summary on stdout.
    #[arg(long)]
    quiet: bool,
}

/// The built-in marker sets (`pig` is short for `plug-in-gait`; `auto` chooses from the
/// trial's labels).
pub const BUILTIN_MARKERSETS: [&str; 6] = [
    "auto",
    "identity",
    "plug-in-gait",
    "pig",
    "gait2354",
    "joint-centres",
];

/// Resolves a marker-set argument (given after `flag`, for messages): a built-in name or a
/// marker-set file. `auto` detects the set from `trial`'s labels (the identity set without a
/// trial) and says why in the returned note.
pub fn load_markerset(
    arg: &str,
    fig: &anatomik::model::Figure,
    trial: Option<&anatomik::io::MarkerTrajectories>,
    flag: &str,
) -> Result<(MarkerSet, Option<String>)> {
    if arg == "auto" {
        let d = match trial {
            Some(t) => anatomik::ik::detect_markerset(fig, &t.labels, &t.kinds),
            None => anatomik::ik::detect_markerset(fig, &[], &[]),
        };
        return Ok((d.set, Some(format!("marker set {}", d.reason))));
    }
    Ok((load_named_markerset(arg, fig, flag)?, None))
}

fn load_named_markerset(arg: &str, fig: &anatomik::model::Figure, flag: &str) -> Result<MarkerSet> {
    Ok(match arg {
        "identity" => MarkerSet::identity(fig),
        "plug-in-gait" | "pig" => MarkerSet::plug_in_gait(),
        "gait2354" => MarkerSet::gait2354(),
        "joint-centres" => MarkerSet::joint_centres(),
        path if !std::path::Path::new(path).exists() => {
            return Err(unknown_builtin_or_file(
                flag,
                path,
                "marker set",
                &BUILTIN_MARKERSETS,
            ));
        }
        path => MarkerSet::read(std::path::Path::new(path))?,
    })
}

/// Parses `--loss`.
pub fn parse_loss(s: &str) -> Result<anatomik_solvers::Loss> {
    use anatomik_solvers::Loss;
    let (name, scale) = match s.split_once(':') {
        Some((n, v)) => {
            let mm: f64 = v.trim().parse().map_err(|_| {
                anyhow::anyhow!("--loss {s:?}: {v:?} is not a number of millimetres")
            })?;
            if !(mm.is_finite() && mm > 0.0) {
                bail!("--loss {s:?}: the scale must be a positive number of millimetres");
            }
            (n.trim(), Some(mm * 1e-3))
        }
        None => (s.trim(), None),
    };
    Ok(match (name, scale) {
        ("linear", None) => Loss::Linear,
        ("huber", Some(scale)) => Loss::Huber { scale },
        ("soft-l1" | "soft_l1", Some(scale)) => Loss::SoftL1 { scale },
        ("cauchy", Some(scale)) => Loss::Cauchy { scale },
        _ => bail!("--loss {s:?}: expected linear, huber:MM, soft-l1:MM or cauchy:MM"),
    })
}

/// A time range asked for: each end in seconds, with the name it was given under (`--from`, or
/// the setup's `time_range`), for messages.
#[derive(Clone, Copy, Debug, Default)]
pub struct TimeRange<'a> {
    /// Start (s), inclusive.
    pub from: Option<(f64, &'a str)>,
    /// End (s), inclusive.
    pub to: Option<(f64, &'a str)>,
}

impl<'a> TimeRange<'a> {
    /// `--from` and `--to` as given on the command line.
    pub fn flags(from: Option<f64>, to: Option<f64>) -> TimeRange<'static> {
        TimeRange {
            from: from.map(|v| (v, "--from")),
            to: to.map(|v| (v, "--to")),
        }
    }
}

/// Seconds for messages.
fn secs(v: f64) -> String {
    super::output::trimmed(v, 3)
}

/// The frames of `time` in `range`, each end snapped to the nearest sample.
///
/// An end outside the trial (by more than half a sample) is decided thus: a start after the
/// trial's end, an end before its start, or a start after the end selects nothing and is an
/// error; a start before the trial's start or an end after its end is clamped to the trial, with
/// a warning (pushed to `warnings`) that names the trial's span. A time that is not finite is
/// an error.
pub fn frame_range(
    time: &[f64],
    range: TimeRange<'_>,
    warnings: &mut Vec<String>,
) -> Result<std::ops::Range<usize>> {
    for (v, name) in [range.from, range.to].into_iter().flatten() {
        if !v.is_finite() {
            bail!("{name} {v}: not a time in seconds");
        }
    }
    let (Some(&first), Some(&last)) = (time.first(), time.last()) else {
        bail!("the trial has no frames, so no time range can be selected");
    };
    let span = format!("{}–{} s", secs(first), secs(last));
    // Half a sample: a time this close to the trial's span snaps to its first or last frame.
    let half = if time.len() > 1 {
        0.5 * (last - first) / (time.len() - 1) as f64
    } else {
        0.0
    } + 1e-9;
    if let Some((from, name)) = range.from {
        if from > last + half {
            bail!(
                "{name} {} s is after the end of the trial, which spans {span}",
                secs(from)
            );
        }
        if from < first - half {
            warnings.push(format!(
                "{name} {} s is before the start of the trial (it spans {span}); starting at {} s",
                secs(from),
                secs(first)
            ));
        }
    }
    if let Some((to, name)) = range.to {
        if to < first - half {
            bail!(
                "{name} {} s is before the start of the trial, which spans {span}",
                secs(to)
            );
        }
        if to > last + half {
            warnings.push(format!(
                "{name} {} s is after the end of the trial (it spans {span}); ending at {} s",
                secs(to),
                secs(last)
            ));
        }
    }
    if let (Some((from, a)), Some((to, b))) = (range.from, range.to)
        && from > to
    {
        bail!("{a} {} s is after {b} {} s", secs(from), secs(to));
    }
    let nearest = |t: f64| {
        time.iter()
            .enumerate()
            .min_by(|a, b| (a.1 - t).abs().total_cmp(&(b.1 - t).abs()))
            .map_or(0, |(i, _)| i)
    };
    let start = range.from.map_or(0, |(t, _)| nearest(t));
    let end = range.to.map_or(time.len(), |(t, _)| nearest(t) + 1);
    if start >= end {
        bail!("the time range selects no frame (the trial spans {span})");
    }
    Ok(start..end)
}

/// The stem of a trial's outputs: its file stem.
fn stem_of(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "trial".into())
}

/// The output folder and stem that a setup's `output_motion_file` names. An existing file there
/// is replaced only when anatomik wrote it (its `<stem>_summary.json` lies beside it), so that a
/// setup next to a reference result does not overwrite that result.
fn setup_output(motion: &Path, setup: &Path) -> Result<(PathBuf, String)> {
    let dir = motion
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
        .to_path_buf();
    let stem = stem_of(motion);
    let mot = dir.join(format!("{stem}.mot"));
    if mot.exists() && !dir.join(format!("{stem}_summary.json")).exists() {
        bail!(
            "{}: output_motion_file {} exists and was not written by anatomik; not overwriting \
             it (pass --out to write elsewhere)",
            setup.display(),
            mot.display()
        );
    }
    Ok((dir, stem))
}

/// Which paths a solve uses, and where each came from.
struct Inputs {
    trial: PathBuf,
    /// What named the trial when the setup did (`setup.xml: marker_file`), for messages.
    trial_flag: Option<String>,
    model: String,
    /// What named the model (`--model`, or `setup.xml: model_file`), for messages.
    model_flag: String,
    out: PathBuf,
    stem: String,
    /// With `--setup`: the setup, read once, and the summary's account of the paths.
    setup: Option<(anatomik::io::opensim_setup::IkSetup, SetupPaths)>,
}

/// Resolves the trial, the model and the outputs: the command line first, then the setup's
/// `marker_file`, `model_file` and `output_motion_file` (relative to the setup's folder), then
/// the defaults.
fn resolve_inputs(args: &SolveArgs) -> Result<Inputs> {
    let Some(path) = &args.setup else {
        let Some(trial) = args.trial.clone() else {
            bail!("no trial: give a .c3d or .trc file (or an OpenSim setup with --setup)");
        };
        return Ok(Inputs {
            stem: stem_of(&trial),
            trial,
            trial_flag: None,
            model: args.model.clone().unwrap_or_else(|| "anatomical".into()),
            model_flag: "--model".into(),
            out: args.out.clone().unwrap_or_else(|| ".".into()),
            setup: None,
        });
    };
    let setup = anatomik::io::opensim_setup::read_ik_setup(path)?;
    let origin = |path: String, from| PathOrigin { path, from };
    let (trial, trial_from) = match (&args.trial, &setup.marker_file) {
        (Some(t), _) => (t.clone(), "command line"),
        (None, Some(m)) => (setup.resolve(m), "setup"),
        (None, None) => bail!(
            "{}: the setup names no marker_file; give the trial on the command line",
            path.display()
        ),
    };
    let (model, model_from) = match (&args.model, &setup.model_file) {
        (Some(m), _) => (m.clone(), "command line"),
        (None, Some(m)) => (setup.resolve(m).display().to_string(), "setup"),
        (None, None) => ("anatomical".to_string(), "default"),
    };
    let (out, stem, out_from) = match (&args.out, &setup.output_motion_file) {
        (Some(o), _) => (o.clone(), stem_of(&trial), "command line"),
        (None, Some(m)) => {
            let (dir, stem) = setup_output(&setup.resolve(m), path)?;
            (dir, stem, "setup")
        }
        (None, None) => (PathBuf::from("."), stem_of(&trial), "default"),
    };
    let paths = SetupPaths {
        file: path.display().to_string(),
        model: origin(
            if BUILTIN_MODELS.contains(&model.as_str()) {
                format!("builtin:{model}")
            } else {
                model.clone()
            },
            model_from,
        ),
        trial: origin(trial.display().to_string(), trial_from),
        output_motion: origin(
            out.join(format!("{stem}.mot")).display().to_string(),
            out_from,
        ),
    };
    let named = |from: &str, element: &str| {
        (from == "setup").then(|| format!("{}: {element}", path.display()))
    };
    Ok(Inputs {
        trial,
        trial_flag: named(trial_from, "marker_file"),
        model_flag: named(model_from, "model_file").unwrap_or_else(|| "--model".into()),
        model,
        out,
        stem,
        setup: Some((setup, paths)),
    })
}

/// `solve --keypoints … --cameras …`: the direct 2D fit, with the trial's 3D markers when a
/// trial is given too.
fn run_keypoints(args: &SolveArgs) -> Result<ExitCode> {
    anyhow::ensure!(
        args.setup.is_none() && args.subject.static_trial.is_none(),
        "--keypoints cannot be combined with --setup or --static"
    );
    let model = args.model.clone().unwrap_or_else(|| "anatomical".into());
    let m = load_model(&model, "--model")?;
    let fig = &m.figure;
    let mut notes: Vec<String> = m
        .warnings
        .iter()
        .map(|w| format!("{}: {w}", m.source))
        .collect();
    let up = args.lab.up.map(Into::into);
    let trial = match &args.trial {
        Some(t) => {
            let (traj, warnings) = read_trial(t, args.lab.units, args.lab.up)?;
            notes.extend(warnings.iter().map(|w| format!("{}: {w}", t.display())));
            let (set, note) = load_markerset(&args.markerset, fig, Some(&traj), "--markerset")?;
            if let Some(note) = &note
                && !args.quiet
            {
                errln!("note: {note}");
            }
            let map = set.resolve_trial(fig, &traj, &args.markerset)?;
            let lab = lab_to_world(fig, traj.up_axis, up);
            Some((traj, map, lab.world_from_lab(), t.display().to_string()))
        }
        None => None,
    };
    let markers = trial
        .as_ref()
        .map(|(traj, map, wfl, _)| anatomik::ik::MixedMarkers {
            traj,
            map,
            world_from_lab: wfl,
        });
    if markers.is_some() && args.loss != "linear" {
        errln!("note: --loss applies per 3D marker, in millimetres, in a mixed 2D/3D fit");
    }
    let fit = super::keypoints::fit(fig, &args.keypoints, up, markers, args.quiet)?;
    notes.extend(fit.notes);
    let sol = fit.solution;
    for w in &sol.warnings {
        errln!("warning: {w}");
    }
    let stem = args.trial.as_deref().map_or(fit.stem.clone(), stem_of);
    let trial_name = match &trial {
        Some((_, _, _, name)) => format!("{name} + {}", fit.source),
        None => fit.source.clone(),
    };
    let empty = anatomik::ik::MarkerMap {
        pairs: Vec::new(),
        unused_labels: Vec::new(),
        absent_labels: Vec::new(),
    };
    let map = trial.as_ref().map_or(&empty, |t| &t.1);
    let mut summary = summarize(&m.source, &trial_name, &sol, map, notes);
    summary.calibration = Some(anatomik::report::CalibrationSummary::none(
        "2D keypoints: the figure's segment lengths as given (--model); the landmark offsets \
         are calibrated in the fit (docs/keypoints.md)",
    ));
    let out_dir = args.out.clone().unwrap_or_else(|| ".".into());
    let out = write_trial_outputs(&out_dir, &stem, &sol, &summary)?;
    if !args.quiet {
        let printed = serde_json::json!({
            "model": summary.model,
            "trial": summary.trial,
            "frames": summary.frames,
            "solved": summary.solved,
            "mean_rms_mm": summary.mean_rms_mm,
            "cameras": summary.cameras,
            "seconds": summary.seconds,
            "frames_per_second": summary.frames_per_second,
            "iterations_per_frame": summary.iterations_per_frame,
            "unobserved_coordinates": summary.unobserved_coordinates,
            "coordinates_on_bounds": summary.coordinates_on_bounds,
            "outputs": [out.mot, out.csv, out.residuals, out.summary],
        });
        outln!("{}", serde_json::to_string_pretty(&printed)?);
    }
    Ok(ExitCode::SUCCESS)
}

pub fn run(args: SolveArgs) -> Result<ExitCode> {
    let started = std::time::Instant::now();
    if args.keypoints.active() {
        return run_keypoints(&args);
    }
    let inputs = resolve_inputs(&args)?;
    let stem = inputs.stem.clone();
    anyhow::ensure!(
        args.setup.is_none() || args.subject.static_trial.is_none(),
        "--static calibrates with --markerset; it cannot be combined with --setup"
    );
    let m = load_model(&inputs.model, &inputs.model_flag)?;
    let fig = &m.figure;
    // The setup's plan first: its time range (unless --from/--to override it) says which
    // samples of the trial to read, and the readers read only those.
    let setup_plan = match &inputs.setup {
        Some((setup, paths)) => {
            let name = paths.file.clone();
            let plan = anatomik::ik::opensim::plan_from_setup(fig, setup, &name)?;
            Some((setup, plan, name))
        }
        None => None,
    };
    let mut range = TimeRange::flags(args.from, args.to);
    if let Some((a, b)) = setup_plan.as_ref().and_then(|(_, plan, _)| plan.time_range) {
        range.from = range.from.or(Some((a, "the setup's time_range start")));
        range.to = range.to.or(Some((b, "the setup's time_range end")));
    }
    let window = TimeWindow {
        from: range.from.map(|(t, _)| t),
        to: range.to.map(|(t, _)| t),
    };
    let read = read_trial_window(&inputs.trial, args.lab.units, args.lab.up, window).and_then(
        |(traj, warnings)| {
            if window.covers(&traj.time, traj.rate_hz) {
                Ok((traj, warnings))
            } else {
                // Clipped at the trial's ends (or reversed): read it whole, so that the range
                // checks below see, and name, the trial's real span.
                read_trial(&inputs.trial, args.lab.units, args.lab.up)
            }
        },
    );
    let (mut traj, warnings) = match &inputs.trial_flag {
        Some(flag) => read.with_context(|| flag.clone())?,
        None => read?,
    };
    let trial = inputs.trial.display().to_string();
    let filter = super::gait::filter(&args.gait, &mut traj, &trial)?;
    let mut notes: Vec<String> = m
        .warnings
        .iter()
        .map(|w| format!("{}: {w}", m.source))
        .collect();
    notes.extend(warnings.iter().map(|w| format!("{trial}: {w}")));
    for n in &notes {
        errln!("warning: {n}");
    }
    let mut options = IkOptions::default();
    options.solver.loss = parse_loss(&args.loss)?;
    options.solver.loss_block_size = 3;
    let mut markerset_note = None;
    let (set, set_name) = match setup_plan {
        Some((setup, plan, name)) => {
            for w in setup.warnings.iter().chain(&plan.notes) {
                errln!("warning: {name}: {w}");
                notes.push(format!("{name}: {w}"));
            }
            options.coordinate_tasks = plan.coordinate_tasks;
            (plan.markers, name)
        }
        None => {
            let (set, note) = load_markerset(&args.markerset, fig, Some(&traj), "--markerset")?;
            if let Some(note) = &note
                && !args.quiet
            {
                errln!("note: {note}");
            }
            markerset_note = note;
            (set, args.markerset.clone())
        }
    };
    // The frames first: the motion calibration fits frames of the range solved.
    let mut range_warnings = Vec::new();
    let frames =
        frame_range(&traj.time, range, &mut range_warnings).with_context(|| trial.clone())?;
    for w in range_warnings {
        errln!("warning: {trial}: {w}");
        notes.push(format!("{trial}: {w}"));
    }
    let lab = lab_to_world(fig, traj.up_axis, args.lab.up.map(Into::into));
    let mut request = args.subject.request(args.lab.units, args.lab.up);
    if inputs.setup.is_some() {
        request.subject_specific =
            Some("an OpenSim IK setup's model is subject-specific (scaled by OpenSim)".into());
    }
    let subject = super::subject::fit_subject(
        &request,
        &inputs.model,
        fig,
        &args.markerset,
        &set,
        &traj,
        &lab.world_from_lab(),
        frames.clone(),
        Some((&inputs.out, &stem)),
    )?;
    if !args.quiet {
        errln!("note: {}", subject.summary.line());
    }
    let fig = &subject.figure;
    let map = set.resolve_trial(fig, &traj, &set_name)?;
    // Model outputs stored as points (angles, powers) are not markers: no note about them.
    let unused: Vec<&str> = map
        .unused_labels
        .iter()
        .filter(|l| {
            traj.labels
                .iter()
                .position(|t| t == *l)
                .and_then(|i| traj.kinds.get(i))
                .is_none_or(|k| *k == PointKind::Marker)
        })
        .map(String::as_str)
        .collect();
    if !unused.is_empty() && !args.quiet {
        errln!(
            "note: {} trial labels are not in the marker set and are ignored: {}",
            unused.len(),
            unused.join(" ")
        );
    }
    let n = frames.len();
    let bar = (!args.quiet && std::io::stderr().is_terminal() && n >= 500).then(|| {
        let b = indicatif::ProgressBar::new(n as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{msg} [{bar:40}] {pos}/{len} frames ({per_sec})",
            )
            .expect("valid template"),
        );
        b.set_message("solving");
        b
    });
    let start = frames.start;
    if !args.quiet {
        errln!("note: lab frame: {lab}");
    }
    let mut sol = solve_trial_chunked(
        fig,
        &traj,
        &map,
        &lab.world_from_lab(),
        frames.clone(),
        &options,
        usize::from(args.jobs),
        &mut |f| {
            if let Some(b) = &bar {
                b.set_position((f + 1 - start) as u64);
            }
        },
    )
    .with_context(|| {
        format!(
            "solving {trial} with model {} and marker set {set_name}",
            m.source
        )
    })?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    for w in &sol.warnings {
        errln!("warning: {w}");
    }
    let gait = super::gait::analyse(&args.gait, fig, &traj, &lab.world_from_lab(), &mut sol);
    let mut summary = summarize(&m.source, &trial, &sol, &map, notes);
    summary.markerset = Some(markerset_note.unwrap_or_else(|| set_name.clone()));
    summary.setup = inputs.setup.map(|(_, paths)| paths);
    summary.calibration = Some(subject.summary.clone());
    super::subject::judge(
        &mut summary,
        fig,
        &traj,
        &map,
        &lab.world_from_lab(),
        &sol,
        frames,
        args.quiet,
    );
    summary.lab_frame = Some(lab);
    super::gait::record(&gait, filter, &mut summary);
    for c in &summary.coordinates_on_bounds {
        errln!("warning: {trial}: {c}");
    }
    let mut gait_notes = Vec::new();
    let gait_files = super::gait::write_outputs(
        &args.gait,
        &gait,
        fig,
        &sol,
        &inputs.trial,
        &inputs.out,
        &stem,
        &mut gait_notes,
    )?;
    for n in gait_notes {
        errln!("note: {n}");
        summary.warnings.push(n);
    }
    let out = write_trial_outputs_timed(
        &inputs.out,
        &stem,
        &sol,
        &mut summary,
        &Default::default(),
        started,
    )?;
    if !args.quiet {
        let mut printed = serde_json::json!({
            "model": summary.model,
            "trial": summary.trial,
            "frames": summary.frames,
            "solved": summary.solved,
            "mean_rms_mm": summary.mean_rms_mm,
            "max_rms_mm": summary.max_rms_mm,
            "seconds": summary.seconds,
            "frames_per_second": summary.frames_per_second,
            "process_seconds": summary.process_seconds,
            "process_frames_per_second": summary.process_frames_per_second,
            "iterations_per_frame": summary.iterations_per_frame,
            "unobserved_coordinates": summary.unobserved_coordinates,
            "coordinates_on_bounds": summary.coordinates_on_bounds,
            "lab_frame": summary.lab_frame,
            "calibration": summary.calibration.as_ref().map(|c| serde_json::json!({
                "source": c.source,
                "frames": c.frames,
                "rms_mm": c.rms_mm,
                "model_file": c.model_file,
                "reason": c.reason,
            })),
            "quality": summary.quality,
            "outputs": [out.mot, out.csv, out.residuals, out.summary],
        });
        if !gait_files.is_empty() {
            printed["outputs"]
                .as_array_mut()
                .expect("an array")
                .extend(gait_files.iter().map(|p| serde_json::json!(p)));
        }
        if let Some(g) = &summary.gait {
            printed["gait_events"] = serde_json::json!(g.events.len());
            printed["gait_cycles"] = serde_json::json!(g.cycles.len());
        }
        if let Some(setup) = &summary.setup {
            printed["setup"] = serde_json::to_value(setup)?;
        }
        outln!("{}", serde_json::to_string_pretty(&printed)?);
    }
    Ok(ExitCode::SUCCESS)
}
