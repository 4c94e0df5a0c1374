//! The files `anatomik solve` writes for one trial, each written atomically:
//!
//! - `<stem>.mot`: OpenSim Storage, primary coordinates then coupled ones (degrees; metres
//!   for translations);
//!   unsolved frames are omitted (OpenSim cannot read NaN) and listed in the residuals file;
//! - `<stem>.csv`: time, primary and secondary values (degrees / metres); empty where unsolved
//!   or not observed;
//! - `<stem>_residuals.csv`: per frame: status, RMS, max, worst marker, then each marker's error
//!   (mm), empty where missing; with 2D keypoints also the frame's reprojection RMS and max and
//!   each `camera/keypoint` reprojection error (px);
//! - `<stem>_summary.json`: [`TrialSummary`].

use std::path::{Path, PathBuf};

use crate::ik::{FrameStatus, TrialSolution};
use crate::io::csv::{Cell, write_csv};
use crate::io::mot::{MotWriteOptions, MotionTable, write_mot_to};
use crate::io::write_atomic;
use crate::math::{DEG, Real};
use crate::model::Quantity;

use super::TrialSummary;

/// The paths written.
#[derive(Clone, Debug)]
pub struct TrialOutputs {
    /// `.mot`.
    pub mot: PathBuf,
    /// Joint curves CSV.
    pub csv: PathBuf,
    /// Residuals CSV.
    pub residuals: PathBuf,
    /// Summary JSON.
    pub summary: PathBuf,
}

fn display(v: Real, q: Quantity) -> Real {
    match q {
        Quantity::Angle => v / DEG,
        Quantity::Length => v,
    }
}

fn unit(q: Quantity) -> &'static str {
    match q {
        Quantity::Angle => "deg",
        Quantity::Length => "m",
    }
}

/// Writes the four output files of a trial into `dir` (created if needed).
///
/// # Errors
/// I/O errors, with the path in the message.
pub fn write_trial_outputs(
    dir: &Path,
    stem: &str,
    sol: &TrialSolution,
    summary: &TrialSummary,
) -> std::io::Result<TrialOutputs> {
    write_trial_outputs_with(dir, stem, sol, summary, &TrialOutputOptions::default())
}

/// Options of [`write_trial_outputs_with`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TrialOutputOptions {
    /// Also write the secondary motions (coupled motions, joint readouts such as the knee's
    /// axial rotation) as columns of the `.mot`, after the primary coordinates (`anatomik
    /// retarget` does: animators read the combined motions from it). OpenSim ignores columns
    /// that are no coordinate of its model.
    pub secondary_in_mot: bool,
}

/// [`write_trial_outputs`] with options.
///
/// # Errors
/// I/O errors, with the path in the message.
pub fn write_trial_outputs_with(
    dir: &Path,
    stem: &str,
    sol: &TrialSolution,
    summary: &TrialSummary,
    options: &TrialOutputOptions,
) -> std::io::Result<TrialOutputs> {
    let out = write_curves(dir, stem, sol, options)?;
    write_summary(&out, summary)?;
    Ok(out)
}

/// As [`write_trial_outputs_with`], and records the whole-process time in the summary
/// ([`TrialSummary::process_seconds`]): from `started` to the other three files written.
///
/// # Errors
/// I/O errors, with the path in the message.
pub fn write_trial_outputs_timed(
    dir: &Path,
    stem: &str,
    sol: &TrialSolution,
    summary: &mut TrialSummary,
    options: &TrialOutputOptions,
    started: std::time::Instant,
) -> std::io::Result<TrialOutputs> {
    let out = write_curves(dir, stem, sol, options)?;
    let seconds = started.elapsed().as_secs_f64();
    summary.process_seconds = Some(seconds);
    summary.process_frames_per_second = (seconds > 0.0).then(|| sol.frames.len() as Real / seconds);
    write_summary(&out, summary)?;
    Ok(out)
}

fn io_context(p: &Path, e: std::io::Error) -> std::io::Error {
    std::io::Error::new(e.kind(), format!("{}: {e}", p.display()))
}

/// The summary file of [`write_trial_outputs`].
fn write_summary(out: &TrialOutputs, summary: &TrialSummary) -> std::io::Result<()> {
    let json = serde_json::to_string_pretty(summary).map_err(std::io::Error::other)?;
    write_atomic(&out.summary, |w| {
        std::io::Write::write_all(w, json.as_bytes())
    })
    .map_err(|e| io_context(&out.summary, e))
}

/// The `.mot`, the joint-curve CSV and the residuals of [`write_trial_outputs_with`].
fn write_curves(
    dir: &Path,
    stem: &str,
    sol: &TrialSolution,
    options: &TrialOutputOptions,
) -> std::io::Result<TrialOutputs> {
    std::fs::create_dir_all(dir)?;
    let out = TrialOutputs {
        mot: dir.join(format!("{stem}.mot")),
        csv: dir.join(format!("{stem}.csv")),
        residuals: dir.join(format!("{stem}_residuals.csv")),
        summary: dir.join(format!("{stem}_summary.json")),
    };
    let ctx = io_context;

    // .mot: primary coordinates of solved frames, then the coupled coordinates (OpenSim's IK
    // writes every coordinate of the model); with `secondary_in_mot`, every secondary motion.
    let time: Vec<Real> = sol.frames.iter().map(|f| f.time).collect();
    let extra: Vec<usize> = if options.secondary_in_mot {
        (0..sol.secondary_names.len()).collect()
    } else {
        sol.coupled.clone()
    };
    let data: Vec<Real> = sol
        .q
        .iter()
        .zip(&sol.secondary)
        .flat_map(|(q, s)| {
            q.iter().copied().chain(
                extra
                    .iter()
                    .map(|&k| s.get(k).copied().unwrap_or(Real::NAN)),
            )
        })
        .collect();
    let names: Vec<String> = sol
        .coordinates
        .iter()
        .chain(extra.iter().map(|&k| &sol.secondary_names[k]))
        .cloned()
        .collect();
    let rotational: Vec<bool> = sol
        .quantities
        .iter()
        .chain(extra.iter().map(|&k| &sol.secondary_quantities[k]))
        .map(|q| *q == Quantity::Angle)
        .collect();
    let table = MotionTable::new(names, time.clone(), data).map_err(std::io::Error::other)?;
    write_atomic(&out.mot, |w| {
        write_mot_to(w, stem, &table, &rotational, &MotWriteOptions::default())
            .map(|_| ())
            .map_err(std::io::Error::other)
    })
    .map_err(|e| ctx(&out.mot, e))?;

    // Joint curves.
    let mut header = vec!["time (s)".to_string()];
    header.extend(
        sol.coordinates
            .iter()
            .zip(&sol.quantities)
            .map(|(n, q)| format!("{n} ({})", unit(*q))),
    );
    header.extend(
        sol.secondary_names
            .iter()
            .zip(&sol.secondary_quantities)
            .map(|(n, q)| format!("{n} ({})", unit(*q))),
    );
    let rows = (0..sol.frames.len()).map(|f| {
        let mut r = vec![Cell::Number(time[f])];
        for (c, q) in sol.quantities.iter().enumerate() {
            let v = if sol.observed[f][c] {
                sol.q[f][c]
            } else {
                Real::NAN
            };
            r.push(Cell::Number(display(v, *q)));
        }
        for (k, q) in sol.secondary_quantities.iter().enumerate() {
            r.push(Cell::Number(display(sol.secondary[f][k], *q)));
        }
        r
    });
    write_atomic(&out.csv, |w| write_csv(w, &header, rows)).map_err(|e| ctx(&out.csv, e))?;

    // Residuals.
    let mut header: Vec<String> = [
        "frame",
        "time (s)",
        "status",
        "markers",
        "rms (mm)",
        "max (mm)",
        "worst",
        "iterations",
        "cold_start",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let has_2d = !sol.cameras.is_empty();
    if has_2d {
        header.extend(["rms (px)".to_string(), "max (px)".to_string()]);
    }
    let pixel = |k: usize| sol.camera_of.get(k).is_some_and(Option::is_some);
    header.extend(sol.labels.iter().enumerate().map(|(k, l)| {
        if pixel(k) {
            format!("{l} (px)")
        } else {
            format!("{l} (mm)")
        }
    }));
    let rows = sol.frames.iter().zip(&sol.errors).map(|(f, e)| {
        let status = match f.status {
            FrameStatus::Solved => "solved",
            FrameStatus::TooFewMarkers => "too_few_markers",
            FrameStatus::NotDetermined => "not_determined",
            FrameStatus::SolverFailed => "solver_failed",
        };
        let mut r = vec![
            Cell::Number(f.frame as Real),
            Cell::Number(f.time),
            Cell::Text(status.into()),
            Cell::Number(f.markers as Real),
            Cell::Number(f.rms * 1e3),
            Cell::Number(f.max * 1e3),
            Cell::Text(f.worst.clone().unwrap_or_default()),
            Cell::Number(f.iterations as Real),
            Cell::Text(if f.cold_start { "yes" } else { "no" }.into()),
        ];
        if has_2d {
            r.extend([Cell::Number(f.rms_px), Cell::Number(f.max_px)]);
        }
        r.extend(
            e.iter()
                .enumerate()
                .map(|(k, v)| Cell::Number(if pixel(k) { *v } else { v * 1e3 })),
        );
        r
    });
    write_atomic(&out.residuals, |w| write_csv(w, &header, rows))
        .map_err(|e| ctx(&out.residuals, e))?;
    Ok(out)
}
