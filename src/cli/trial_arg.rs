//! Reading a trial file (C3D or TRC) from the command line.

use std::path::Path;

use anyhow::{Result, bail};
use clap::ValueEnum;

use anatomik::io::c3d::{C3dReadOptions, read_c3d};
use anatomik::io::trc::{TrcReadOptions, read_trc};
use anatomik::io::{LengthUnit, MarkerTrajectories, TimeWindow, UpAxis, Warning};

/// `--units`.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum UnitsArg {
    /// Millimetres.
    Mm,
    /// Centimetres.
    Cm,
    /// Metres.
    M,
}

impl From<UnitsArg> for LengthUnit {
    fn from(u: UnitsArg) -> Self {
        match u {
            UnitsArg::Mm => LengthUnit::Mm,
            UnitsArg::Cm => LengthUnit::Cm,
            UnitsArg::M => LengthUnit::M,
        }
    }
}

/// `--up`.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum UpArg {
    /// +Y is up.
    Y,
    /// +Z is up.
    Z,
}

impl From<UpArg> for UpAxis {
    fn from(u: UpArg) -> Self {
        match u {
            UpArg::Y => UpAxis::Y,
            UpArg::Z => UpAxis::Z,
        }
    }
}

/// `--units` and `--up`: how to read a trial's lab coordinates (shared by the commands that
/// read trials).
#[derive(clap::Args, Clone, Copy, Debug, Default)]
pub struct LabArgs {
    /// Override the file's length unit.
    #[arg(long, value_enum)]
    pub units: Option<UnitsArg>,
    /// Override the lab's vertical axis.
    #[arg(long, value_enum)]
    pub up: Option<UpArg>,
}

/// The kind of trial file, by extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TrialFormat {
    /// C3D.
    C3d,
    /// TRC.
    Trc,
    /// BVH: a skeleton motion, retargeted rather than read as markers.
    Bvh,
}

/// The format of a trial path.
pub fn trial_format(path: &Path) -> Result<TrialFormat> {
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
        .as_deref()
    {
        Some("c3d") => Ok(TrialFormat::C3d),
        Some("trc") => Ok(TrialFormat::Trc),
        Some("bvh") => Ok(TrialFormat::Bvh),
        _ => bail!(
            "{}: not a trial file (expected .c3d, .trc or .bvh)",
            path.display()
        ),
    }
}

/// Reads a trial with optional unit and up-axis overrides.
pub fn read_trial(
    path: &Path,
    units: Option<UnitsArg>,
    up: Option<UpArg>,
) -> Result<(MarkerTrajectories, Vec<Warning>)> {
    read_trial_window(path, units, up, TimeWindow::default())
}

/// [`read_trial`], keeping only the samples of `window` (the readers then read only what
/// the window needs: memory follows the window, not the file).
pub fn read_trial_window(
    path: &Path,
    units: Option<UnitsArg>,
    up: Option<UpArg>,
    window: TimeWindow,
) -> Result<(MarkerTrajectories, Vec<Warning>)> {
    let units = units.map(LengthUnit::from);
    let up_axis = up.map(UpAxis::from);
    Ok(match trial_format(path)? {
        TrialFormat::C3d => read_c3d(
            path,
            &C3dReadOptions {
                units,
                up_axis,
                window,
                ..C3dReadOptions::default()
            },
        )?,
        TrialFormat::Trc => read_trc(
            path,
            &TrcReadOptions {
                units,
                up_axis,
                window,
            },
        )?,
        TrialFormat::Bvh => bail!(
            "{}: a BVH file holds a skeleton's motion, not marker trajectories: retarget it \
             with `anatomik retarget` (compare and batch retarget BVH files themselves)",
            path.display()
        ),
    })
}
