//! The gait-lab outputs of `anatomik solve` (issue #16): the optional marker filter, gait
//! events and cycles in the summary, cycle-normalised curves, pelvis angles in the
//! progression frame, and the C3D write-back.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;

use anatomik::ik::{FrameStatus, TrialSolution};
use anatomik::io::MarkerTrajectories;
use anatomik::io::c3d::{AddedEvent, AddedPoint, C3dFile, WriteBack, write_back_bytes};
use anatomik::math::{Iso3, Real};
use anatomik::model::{Figure, Quantity};
use anatomik::report::TrialSummary;
use anatomik::report::angles::{PelvisFrame, pelvis_angles, vicon_angles};
use anatomik::report::events::{
    GaitMarkers, GaitSummary, cycles_of, write_cycles_csv, zeni_events,
};
use anatomik::signal::{FilterReport, lowpass_trajectories};

/// The gait-lab options of `solve`.
#[derive(Args, Debug, Clone, Default)]
pub struct GaitArgs {
    /// Low-pass filter the markers before IK: zero-lag Butterworth (2nd order, run forwards
    /// and backwards), cut-off in Hz; each gap-free stretch is filtered on its own. Off by
    /// default; recorded in the summary.
    #[arg(long, value_name = "HZ")]
    pub filter_hz: Option<f64>,
    /// Express the pelvis angles in the walking-direction (progression) frame, as Plug-in
    /// Gait: adds progression_pelvis_tilt/list/rotation to the joint curves and turns the
    /// written C3D's PelvisAngles into that frame.
    #[arg(long)]
    pub progression_frame: bool,
    /// Also write a copy of the input C3D with the joint angles added as model outputs
    /// (LHipAngles, LKneeAngles, …, Vicon's convention) and the detected gait events:
    /// `<stem>_anatomik.c3d` in the output folder.
    #[arg(long)]
    pub write_c3d: bool,
    /// With --write-c3d: replace the trial's own EVENTs with the detected ones (by default a
    /// file's own events are kept, and ours are written only where it has none).
    #[arg(long, requires = "write_c3d")]
    pub replace_events: bool,
}

/// Filters the trajectories when asked.
pub fn filter(
    args: &GaitArgs,
    traj: &mut MarkerTrajectories,
    trial: &str,
) -> Result<Option<FilterReport>> {
    match args.filter_hz {
        None => Ok(None),
        Some(hz) => Ok(Some(
            lowpass_trajectories(traj, hz).with_context(|| format!("--filter-hz: {trial}"))?,
        )),
    }
}

/// What the solve found about the gait, kept for [`write_outputs`].
pub struct Gait {
    summary: Option<GaitSummary>,
    pelvis: Option<anatomik::report::angles::PelvisAngles>,
}

/// Events, cycles and the pelvis angles of a solved trial; with `--progression-frame` the
/// pelvis angles join the solution's secondary values (and so the joint curves).
pub fn analyse(
    args: &GaitArgs,
    fig: &Figure,
    traj: &MarkerTrajectories,
    world_from_lab: &Iso3,
    sol: &mut TrialSolution,
) -> Gait {
    let frame = if args.progression_frame {
        PelvisFrame::Progression
    } else {
        PelvisFrame::World
    };
    let pelvis = pelvis_angles(fig, sol, frame);
    if let (Some(p), true) = (&pelvis, args.progression_frame) {
        for (k, name) in ["tilt", "list", "rotation"].iter().enumerate() {
            sol.secondary_names
                .push(format!("progression_pelvis_{name}"));
            sol.secondary_quantities.push(Quantity::Angle);
            for (row, v) in sol.secondary.iter_mut().zip(&p.values) {
                row.push(v[k]);
            }
        }
    }
    let summary = sol.frames.first().and_then(|first| {
        let start = first.frame.checked_sub(traj.first_sample)?;
        let frames = start..start + sol.frames.len();
        let markers = GaitMarkers::find(&traj.labels, &traj.kinds)?;
        let events: Vec<_> = zeni_events(traj, world_from_lab, frames.clone(), &markers)
            .into_iter()
            .map(|mut e| {
                e.sample -= start; // into the solution's frames
                e
            })
            .collect();
        let time: Vec<Real> = sol.frames.iter().map(|f| f.time).collect();
        let cycles = cycles_of(&events, &time);
        let names = |v: &[usize]| v.iter().map(|&i| traj.labels[i].clone()).collect::<Vec<_>>();
        let mut used = names(&markers.pelvis);
        used.extend(names(&markers.heel.iter().flatten().copied().collect::<Vec<_>>()));
        used.extend(names(&markers.toe.iter().flatten().copied().collect::<Vec<_>>()));
        Some(GaitSummary {
            method: "Zeni et al. 2008 (heel and toe relative to the pelvis along the walking direction), refined by the foot's stance level",
            markers: used,
            events,
            cycles,
            pelvis_frame: pelvis
                .as_ref()
                .map(|p| (p.frame, p.heading.to_degrees(), p.heading_from)),
        })
    });
    Gait { summary, pelvis }
}

/// Records the gait in the summary.
pub fn record(g: &Gait, filter: Option<FilterReport>, summary: &mut TrialSummary) {
    summary.filter = filter;
    summary.gait = g.summary.clone();
}

/// Writes `<stem>_cycles.csv` (when there are cycles) and, with `--write-c3d`,
/// `<stem>_anatomik.c3d`; returns the paths written and notes.
#[allow(clippy::too_many_arguments)]
pub fn write_outputs(
    args: &GaitArgs,
    g: &Gait,
    fig: &Figure,
    sol: &TrialSolution,
    trial: &Path,
    dir: &Path,
    stem: &str,
    notes: &mut Vec<String>,
) -> Result<Vec<PathBuf>> {
    let mut written = Vec::new();
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    if let Some(s) = g.summary.as_ref().filter(|s| !s.cycles.is_empty()) {
        let mut series: Vec<(String, &str, Vec<Real>)> = Vec::new();
        let display = |v: Real, q: Quantity| match q {
            Quantity::Angle => v.to_degrees(),
            Quantity::Length => v,
        };
        let unit = |q: Quantity| if q == Quantity::Angle { "deg" } else { "m" };
        for (c, (name, q)) in sol.coordinates.iter().zip(&sol.quantities).enumerate() {
            let v = (0..sol.frames.len())
                .map(|f| {
                    if sol.observed[f][c] {
                        display(sol.q[f][c], *q)
                    } else {
                        Real::NAN
                    }
                })
                .collect();
            series.push((name.clone(), unit(*q), v));
        }
        for (k, (name, q)) in sol
            .secondary_names
            .iter()
            .zip(&sol.secondary_quantities)
            .enumerate()
        {
            let v = sol.secondary.iter().map(|r| display(r[k], *q)).collect();
            series.push((name.clone(), unit(*q), v));
        }
        let path = dir.join(format!("{stem}_cycles.csv"));
        anatomik::io::write_atomic(&path, |w| write_cycles_csv(w, &s.cycles, &series))
            .with_context(|| path.display().to_string())?;
        written.push(path);
    }
    if args.write_c3d {
        let is_c3d = trial
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("c3d"));
        if !is_c3d {
            bail!(
                "--write-c3d copies the input C3D with the angles added; {} is not a .c3d file",
                trial.display()
            );
        }
        let file = C3dFile::open(trial)?;
        let n = file.layout().frames;
        let angles: Vec<AddedPoint> = vicon_angles(fig, sol, g.pelvis.as_ref())
            .into_iter()
            .map(|a| {
                let mut values = vec![[Real::NAN; 3]; n];
                for (f, v) in sol.frames.iter().zip(&a.values) {
                    if f.status == FrameStatus::Solved && f.frame < n {
                        values[f.frame] = *v;
                    }
                }
                AddedPoint {
                    label: a.label,
                    description: a.description,
                    values,
                }
            })
            .collect();
        let has_events = file.events().iter().any(|e| !e.context.is_empty());
        let events = match (&g.summary, has_events && !args.replace_events) {
            (_, true) => {
                notes.push(format!(
                    "{}: the trial has its own EVENTs: kept in the written C3D (--replace-events writes the detected ones)",
                    trial.display()
                ));
                None
            }
            (Some(s), false) => {
                let rate = f64::from(file.header().rate);
                let first = f64::from(file.layout().first_frame) - 1.0;
                Some(
                    s.events
                        .iter()
                        .map(|e| AddedEvent {
                            context: e.foot.context().into(),
                            label: e.kind.label().into(),
                            description: "anatomik: Zeni".into(),
                            time: (first + sol.frames[e.sample].frame as f64) / rate,
                        })
                        .collect(),
                )
            }
            (None, false) => None,
        };
        let bytes = write_back_bytes(
            &file,
            &WriteBack {
                angles,
                angle_units: "deg".into(),
                events,
            },
        )?;
        let path = dir.join(format!("{stem}_anatomik.c3d"));
        anatomik::io::write_bytes_atomic(&path, &bytes)
            .with_context(|| path.display().to_string())?;
        written.push(path);
    }
    Ok(written)
}
