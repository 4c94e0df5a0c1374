//! Fitting the model to the subject before a solve (`--calibrate auto|none`, `--static`), and
//! judging the fit afterwards: shared by `solve`, `compare` and `batch`.
//!
//! `auto` (the default) calibrates on the static trial when one is given (its middle second),
//! else on the motion trial itself (about 40 of the frames being solved, `docs/calibration.md`),
//! except for a model that is subject-specific already (one anatomik calibrated, or an OpenSim
//! IK setup's model). The calibrated model is written beside the outputs as
//! `<stem>_subject.toml`, with its report `<stem>_calibration.json`.

use std::ops::Range;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::ValueEnum;

use anatomik::ik::calibration::is_calibrated;
use anatomik::ik::{
    Calibration, CalibrationError, CalibrationOptions, MarkerMap, MarkerSet, TrialSolution,
    calibrate_motion, detect_label_swaps,
};
use anatomik::io::MarkerTrajectories;
use anatomik::math::Iso3;
use anatomik::model::Figure;
use anatomik::report::quality::assess;
use anatomik::report::{CalibrationSummary, TrialSummary};

use super::calibrate::{CalibrationPlan, calibrate_plan, write_calibration};
use super::model_arg::load_model_file;
use super::trial_arg::{UnitsArg, UpArg};

/// `--calibrate`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ValueEnum)]
pub enum CalibrateArg {
    /// Calibrate: on the static trial when `--static` gives one, else on the motion itself.
    #[default]
    Auto,
    /// Solve the model as it is.
    None,
}

impl CalibrateArg {
    /// `"auto"` or `"none"`.
    pub fn name(self) -> &'static str {
        match self {
            CalibrateArg::Auto => "auto",
            CalibrateArg::None => "none",
        }
    }
}

/// `--calibrate`, `--static`, `--mass`, `--height`: how `solve` and `compare` fit the model to
/// the subject.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct SubjectArgs {
    /// How to fit the model to the subject before solving: `auto` calibrates it (segment
    /// scales, marker places, hip centres) on the static trial when `--static` gives one, else
    /// on the motion trial itself, and writes `<trial>_subject.toml` beside the outputs; `none`
    /// solves the model as it is. A model anatomik calibrated already is solved as it is.
    #[arg(long, value_enum, default_value = "auto")]
    pub calibrate: CalibrateArg,
    /// A static trial (.c3d or .trc): calibrate the model on it (its middle second, with this
    /// command's marker set) rather than on the motion.
    #[arg(long = "static", value_name = "STATIC")]
    pub static_trial: Option<PathBuf>,
    /// Subject mass (kg), written to the calibrated model.
    #[arg(long, value_name = "KG")]
    pub mass: Option<f64>,
    /// Subject height (m): written to the calibrated model; the initial scale is height /
    /// model height.
    #[arg(long, value_name = "M")]
    pub height: Option<f64>,
}

impl SubjectArgs {
    /// The request these flags make.
    pub fn request(&self, units: Option<UnitsArg>, up: Option<UpArg>) -> SubjectRequest {
        SubjectRequest {
            mode: self.calibrate,
            static_trial: self.static_trial.clone(),
            mass: self.mass,
            height: self.height,
            units,
            up,
            ..SubjectRequest::default()
        }
    }
}

/// What to calibrate the model on.
#[derive(Clone, Debug, Default)]
pub struct SubjectRequest {
    /// `--calibrate`.
    pub mode: CalibrateArg,
    /// `--static`.
    pub static_trial: Option<PathBuf>,
    /// Subject mass (kg) and height (m), written to the calibrated model.
    pub mass: Option<f64>,
    pub height: Option<f64>,
    /// Unit and up-axis overrides (for the static trial).
    pub units: Option<UnitsArg>,
    pub up: Option<UpArg>,
    /// Why the model is subject-specific already, if it is (e.g. an OpenSim IK setup's model).
    pub subject_specific: Option<String>,
    /// The frames to calibrate on (motion); `None`: picked from the solved range.
    pub frames: Option<Vec<usize>>,
    /// A time budget (`batch --trial-timeout`).
    pub deadline: Option<std::time::Instant>,
}

/// The model to solve with.
pub struct Subject {
    /// The figure: calibrated, or as loaded.
    pub figure: Figure,
    /// How (for the summary).
    pub summary: CalibrationSummary,
}

/// Fits `model_arg` (loaded as `generic`, from `source`) to the subject of `traj` for solving
/// frames `frames` with the marker set `set` (resolved against the generic figure) and the lab
/// `world_from_lab`. When `out` names a folder and stem, the calibrated model and its report
/// are written there. A motion calibration that fails (too few markers, an unsupported model)
/// is a warning, and the model is solved as loaded; a static one that fails is an error.
///
/// # Errors
/// A static calibration that fails, a time-out, or outputs that cannot be written.
#[allow(clippy::too_many_arguments)]
pub fn fit_subject(
    request: &SubjectRequest,
    model_arg: &str,
    generic: &Figure,
    markerset: &str,
    set: &MarkerSet,
    traj: &MarkerTrajectories,
    world_from_lab: &Iso3,
    frames: Range<usize>,
    out: Option<(&Path, &str)>,
) -> Result<Subject> {
    let as_loaded = |reason: String| Subject {
        figure: generic.clone(),
        summary: CalibrationSummary::none(reason),
    };
    if let Some(st) = &request.static_trial {
        let plan = CalibrationPlan {
            static_trial: st,
            model: model_arg,
            markerset,
            set: Some(set),
            mass: request.mass,
            height: request.height,
            from: None,
            to: None,
            units: request.units,
            up: request.up,
            functional: None,
            strict: false,
            max_movement: anatomik::ik::calibration::STATIC_MOVEMENT_LIMIT,
            file: None,
            options: None,
        };
        let (cal, _, source) = calibrate_plan(&plan, request.deadline)?;
        let written = match out {
            Some((dir, stem)) => Some(write_outputs(
                &cal,
                dir,
                stem,
                &st.display().to_string(),
                &source,
            )?),
            None => None,
        };
        let (figure, _) = cal
            .model
            .build(&format!("{source} calibrated on {}", st.display()))?;
        return Ok(Subject {
            figure,
            summary: CalibrationSummary::of(
                &cal.report,
                Some(st.display().to_string()),
                written.map(|p| p.display().to_string()),
            ),
        });
    }
    if request.mode == CalibrateArg::None {
        return Ok(as_loaded("--calibrate none".into()));
    }
    if let Some(why) = &request.subject_specific {
        return Ok(as_loaded(why.clone()));
    }
    let (file, _, source) = load_model_file(model_arg, "--model")?;
    if is_calibrated(&file) {
        return Ok(as_loaded(
            "the model is calibrated to a subject already".into(),
        ));
    }
    let mut options = CalibrationOptions {
        mass: request.mass,
        height: request.height,
        deadline: request.deadline,
        ..CalibrationOptions::default()
    };
    if let (Some(h), Some(h0)) = (request.height, generic.parameters().height) {
        options.initial_scale = (h / h0).clamp(options.scale_bounds.0, options.scale_bounds.1);
    }
    let result = match &request.frames {
        Some(picked) => anatomik::ik::calibration::calibrate_on_frames(
            &file,
            traj,
            set,
            world_from_lab,
            picked,
            frames.clone(),
            &options,
        ),
        None => calibrate_motion(&file, traj, set, world_from_lab, frames, &options),
    };
    let cal = match result {
        Ok(c) => c,
        Err(e @ CalibrationError::TimedOut { .. }) => {
            return Err(e).with_context(|| format!("calibrating {source} on the motion"));
        }
        Err(e) => {
            errln!(
                "warning: calibrating {source} on the motion failed, solving it uncalibrated: {e}"
            );
            return Ok(as_loaded(format!("the motion calibration failed: {e}")));
        }
    };
    let written = match out {
        Some((dir, stem)) => Some(write_outputs(&cal, dir, stem, "the motion trial", &source)?),
        None => None,
    };
    let (figure, _) = cal
        .model
        .build(&format!("{source} calibrated on the motion"))?;
    Ok(Subject {
        figure,
        summary: CalibrationSummary::of(
            &cal.report,
            None,
            written.map(|p| p.display().to_string()),
        ),
    })
}

/// Writes `<stem>_subject.toml` and `<stem>_calibration.json` into `dir`; returns the model's path.
fn write_outputs(
    cal: &Calibration,
    dir: &Path,
    stem: &str,
    on: &str,
    source: &str,
) -> Result<PathBuf> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let model = dir.join(format!("{stem}_subject.toml"));
    let report = dir.join(format!("{stem}_calibration.json"));
    write_calibration(cal, &model, &report, on, source)?;
    Ok(model)
}

/// Label swaps and the quality verdict of a solve, into its summary; the verdict is printed
/// to stderr unless `quiet`.
#[allow(clippy::too_many_arguments)]
pub fn judge(
    summary: &mut TrialSummary,
    fig: &Figure,
    traj: &MarkerTrajectories,
    map: &MarkerMap,
    world_from_lab: &Iso3,
    sol: &TrialSolution,
    frames: Range<usize>,
    quiet: bool,
) {
    let swaps = detect_label_swaps(fig, traj, map, world_from_lab, sol, frames);
    let calibrated = summary
        .calibration
        .as_ref()
        .is_some_and(|c| c.source != "none");
    let quality = assess(sol, &swaps, calibrated);
    if !quiet {
        errln!("fit quality ({}): {}", summary.model, quality.line());
    }
    summary.quality = Some(quality);
    summary.label_swaps = swaps;
}
