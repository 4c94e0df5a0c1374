//! DLT-11 coefficient files (easyWand `*_dltCoefs.csv`, DLTdv, Argus): 11 rows L1 … L11, one
//! column per camera, comma- or whitespace-separated, no header. The world unit is not stated:
//! inferred from the camera centres `C = −M⁻¹ p₄` (or given) and converted to metres. The
//! pixels are the digitising tool's; docs/formats.md § Cameras says which conventions match
//! the keypoint readers.

use std::path::Path;

use super::{
    CalibrationFormat, CameraCalibration, CameraError, CameraModel, CameraSet, DltCamera,
    infer_units,
};
use crate::io::{LengthUnit, UnitSource};
use crate::math::Real;

/// Reads a DLT-11 coefficient file; `units` overrides the inferred world unit. The cameras are
/// named `cam1`, `cam2`, … in column order.
///
/// # Errors
/// [`CameraError`] naming the file, the line and the column.
pub fn read_dlt(path: &Path, units: Option<LengthUnit>) -> Result<CameraSet, CameraError> {
    let text = super::read_text(path)?;
    parse_dlt(&text, &path.display().to_string(), units)
}

/// [`read_dlt`] on text; `path` names it in messages.
///
/// # Errors
/// As [`read_dlt`].
pub fn parse_dlt(
    text: &str,
    path: &str,
    units: Option<LengthUnit>,
) -> Result<CameraSet, CameraError> {
    let syntax = |line: usize, message: String| CameraError::Syntax {
        path: path.into(),
        place: format!("line {line}"),
        message,
    };
    let mut rows: Vec<Vec<Real>> = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim().trim_start_matches('\u{feff}');
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let cells: Vec<&str> = line
            .split(|c: char| c == ',' || c == ';' || c.is_whitespace())
            .filter(|c| !c.is_empty())
            .collect();
        let mut row = Vec::with_capacity(cells.len());
        for (k, c) in cells.iter().enumerate() {
            let v: Real = c.parse().map_err(|_| {
                syntax(
                    i + 1,
                    format!("column {}: {c:?} is not a number (a DLT file holds 11 rows of coefficients, one column per camera)", k + 1),
                )
            })?;
            if !v.is_finite() {
                return Err(syntax(
                    i + 1,
                    format!("column {}: {c} is not finite", k + 1),
                ));
            }
            row.push(v);
        }
        if let Some(first) = rows.first()
            && first.len() != row.len()
        {
            return Err(syntax(
                i + 1,
                format!(
                    "{} columns where the first row has {}",
                    row.len(),
                    first.len()
                ),
            ));
        }
        rows.push(row);
    }
    if rows.len() != 11 {
        return Err(if rows.is_empty() {
            CameraError::NoCamera {
                path: path.into(),
                hint: " (no coefficient rows)".into(),
            }
        } else {
            syntax(
                rows.len(),
                format!(
                    "{} rows of coefficients, expected 11 (L1 … L11)",
                    rows.len()
                ),
            )
        });
    }
    // One column per camera.
    let columns: Vec<[Real; 11]> = (0..rows[0].len())
        .map(|c| std::array::from_fn(|k| rows[k][c]))
        .collect();
    let mut raw = Vec::with_capacity(columns.len());
    for (c, coefficients) in columns.into_iter().enumerate() {
        let cam = DltCamera { coefficients };
        if cam.centre().is_none() {
            return Err(CameraError::Field {
                path: path.into(),
                camera: format!("cam{}", c + 1),
                field: "L1 … L11".into(),
                message: "singular: no camera centre (the 3 × 3 block of L1–L3, L5–L7, L9–L11 has no inverse)".into(),
            });
        }
        raw.push(cam);
    }
    let centres: Vec<_> = raw.iter().filter_map(DltCamera::centre).collect();
    let source = match units {
        Some(u) => UnitSource::Override(u),
        None => UnitSource::Inferred(infer_units(&centres)),
    };
    let s = source.unit().to_metres();
    let cameras = raw
        .into_iter()
        .enumerate()
        .map(|(c, mut cam)| {
            // World X_file = X_m / s: every coefficient multiplying X, Y or Z is divided by s.
            for k in [0, 1, 2, 4, 5, 6, 8, 9, 10] {
                cam.coefficients[k] /= s;
            }
            CameraCalibration {
                name: format!("cam{}", c + 1),
                size: None,
                model: CameraModel::Dlt(cam),
            }
        })
        .collect();
    Ok(CameraSet {
        path: path.into(),
        format: CalibrationFormat::Dlt,
        cameras,
        units: source,
        reported_error_px: None,
        warnings: Vec::new(),
    })
}
