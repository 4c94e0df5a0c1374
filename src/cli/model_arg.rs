//! Resolving `--model NAME|FILE`: a built-in model, an anatomik TOML model file, an OpenSim
//! `.osim` model or a biorbd `.bioMod` model (chosen by the file extension).

use anyhow::{Context, Result};
use std::path::Path;

use anatomik::io::ImportReport;
use anatomik::io::biomod::{BiomodOptions, read_biomod};
use anatomik::io::osim::read_osim;
use anatomik::model::{BUILTIN_MODELS, Figure, ModelFile, ModelWarning};

use super::names::unknown_builtin_or_file;

/// A model resolved from the command line.
pub struct LoadedModel {
    pub figure: Figure,
    pub warnings: Vec<ModelWarning>,
    /// Where it came from: `builtin:anatomical` or the path.
    pub source: String,
}

/// The model file formats `--model FILE` accepts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ModelFormat {
    /// anatomik's TOML (any other extension).
    Toml,
    /// OpenSim `.osim`.
    Osim,
    /// biorbd `.bioMod` / `.biomod`.
    Biomod,
}

impl ModelFormat {
    /// The format of a path, by its extension.
    pub fn of(path: &Path) -> ModelFormat {
        match path.extension().and_then(|e| e.to_str()) {
            Some(e) if e.eq_ignore_ascii_case("osim") => ModelFormat::Osim,
            Some(e) if e.eq_ignore_ascii_case("biomod") => ModelFormat::Biomod,
            _ => ModelFormat::Toml,
        }
    }
}

/// Import report lines as model warnings (unsupported kinematic items first).
fn report_warnings(report: &ImportReport) -> Vec<ModelWarning> {
    report
        .unsupported
        .iter()
        .map(|n| ModelWarning {
            element: n.element.clone(),
            message: format!("unsupported, not imported: {}", n.message),
        })
        .chain(report.warnings.iter().map(|n| ModelWarning {
            element: n.element.clone(),
            message: n.message.clone(),
        }))
        .collect()
}

/// Reads a model file of any accepted format into a [`ModelFile`], with the importer's report
/// as warnings. bioMod files are imported with the reflection repair on.
pub fn read_model_file(path: &Path) -> Result<(ModelFile, Vec<ModelWarning>)> {
    Ok(match ModelFormat::of(path) {
        ModelFormat::Toml => (ModelFile::read(path)?, Vec::new()),
        ModelFormat::Osim => {
            let (file, report) = read_osim(path)?;
            (file, report_warnings(&report))
        }
        ModelFormat::Biomod => {
            let (file, report) = read_biomod(
                path,
                &BiomodOptions {
                    repair: true,
                    clamp_ranges: false,
                },
            )?;
            (file, report_warnings(&report))
        }
    })
}

/// The path a model argument names: an error that lists the built-in models (and suggests the
/// closest) when it names neither one of them nor an existing file. `flag` is what the user
/// wrote it after (`--model`, `--models`, …), for the message.
fn model_path<'a>(arg: &'a str, flag: &str) -> Result<&'a Path> {
    let path = Path::new(arg);
    if !path.exists() {
        return Err(unknown_builtin_or_file(flag, arg, "model", &BUILTIN_MODELS));
    }
    Ok(path)
}

/// Resolves a model argument (`NAME|FILE`, given after `flag`) to a model file (plain data),
/// with importer warnings and the source name.
pub fn load_model_file(arg: &str, flag: &str) -> Result<(ModelFile, Vec<ModelWarning>, String)> {
    if let Some(src) = anatomik::model::builtin_source(arg) {
        let path = format!("<builtin {arg}>");
        return Ok((
            ModelFile::parse(src, &path)?,
            Vec::new(),
            format!("builtin:{arg}"),
        ));
    }
    let path = model_path(arg, flag)?;
    let (file, warnings) = read_model_file(path)?;
    Ok((file, warnings, path.display().to_string()))
}

/// Loads a built-in model by name, or a model file by path (given after `flag`, for messages).
pub fn load_model(arg: &str, flag: &str) -> Result<LoadedModel> {
    if BUILTIN_MODELS.contains(&arg) {
        let (figure, warnings) = Figure::builtin_with_warnings(arg)?;
        return Ok(LoadedModel {
            figure,
            warnings,
            source: format!("builtin:{arg}"),
        });
    }
    let path = model_path(arg, flag)?;
    let (file, mut warnings) = read_model_file(path)?;
    let (figure, built) = file
        .build(&path.display().to_string())
        .context("loading model")?;
    warnings.extend(built);
    Ok(LoadedModel {
        figure,
        warnings,
        source: path.display().to_string(),
    })
}
