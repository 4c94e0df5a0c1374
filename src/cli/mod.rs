//! Command-line interface: clap arguments, resolved once into plans, then library calls.
//!
//! Exit codes: 0 ok, 1 some trials failed, 2 fatal error. A stdout closed early by its reader
//! (`anatomik inspect … | head`) ends the command quietly with 0.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[macro_use]
mod output;

mod batch;
mod calibrate;
mod compare;
mod gait;
mod inspect;
mod keypoints;
mod model_arg;
mod model_cmd;
mod names;
mod pose;
mod retarget;
mod solve;
mod subject;
mod synth;
mod trial_arg;
mod view;

/// Fit anatomical figure models to motion capture.
#[derive(Parser, Debug)]
#[command(name = "anatomik", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Solve a marker trial (C3D or TRC) with a model: joint curves, residuals, summary.
    Solve(solve::SolveArgs),
    /// Calibrate a model to a subject from a static trial: segment scales, marker placement.
    Calibrate(calibrate::CalibrateArgs),
    /// Solve a trial with several models and compare them: paired statistics, plots, a report.
    Compare(compare::CompareArgs),
    /// Solve every trial below a folder in parallel: resumable, fault-tolerant, shardable.
    Batch(batch::BatchArgs),
    /// Print what a trial file (C3D, TRC or BVH) holds.
    Inspect(inspect::InspectArgs),
    /// Retarget a BVH motion onto a figure: joint curves, landmark residuals, the figure as BVH.
    Retarget(retarget::RetargetArgs),
    /// Generate a synthetic walking trial (TRC, C3D) with its ground truth (.mot, CSV).
    Synth(synth::SynthArgs),
    /// Evaluate a model at a configuration: link poses, markers, secondary motions, Jacobian.
    Pose(pose::PoseArgs),
    /// Write the interactive 3D view (`view.html`) of a trial or of a solve's or compare's outputs.
    View(view::ViewArgs),
    /// Work with model files.
    #[command(subcommand)]
    Model(model_cmd::ModelCommand),
}

/// Runs the CLI and maps the outcome to an exit code.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Solve(a) => solve::run(a),
        Command::Calibrate(a) => calibrate::run(a),
        Command::Compare(a) => compare::run(a),
        Command::Batch(a) => batch::run(a),
        Command::Inspect(a) => inspect::run(a),
        Command::Retarget(a) => retarget::run(a),
        Command::Synth(a) => synth::run(a),
        Command::Pose(a) => pose::run(a),
        Command::View(a) => view::run(a),
        Command::Model(c) => model_cmd::run(c),
    };
    match result {
        Ok(code) => code,
        Err(e) if output::is_stdout_closed(&e) => ExitCode::SUCCESS,
        Err(e) => {
            errln!("error: {}", output::error_message(&e));
            ExitCode::from(2)
        }
    }
}
