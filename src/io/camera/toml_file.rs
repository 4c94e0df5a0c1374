//! anipose / aniposelib and Pose2Sim calibration TOML: one table per camera (`[cam_0]`,
//! `[cam_01]`, `[int_cam01_img]`, …) plus `[metadata]`. Keys: `name`, `size` (width, height),
//! `matrix` (K), `distortions` (4 or 5 OpenCV coefficients, or k1–k4 with `fisheye = true`),
//! `rotation` (Rodrigues vector, world → camera), `translation` (world → camera, in the
//! calibration's unit: not stated in the file, so inferred from the camera distances).

use std::path::Path;

use nalgebra::{Matrix3, Rotation3};
use toml::Value;

use super::{
    CalibrationFormat, CameraCalibration, CameraError, CameraModel, CameraSet, LensDistortion,
    OpenCvCamera, infer_units, natural_cmp,
};
use crate::io::{LengthUnit, UnitSource, Warning};
use crate::math::{Real, Vec3};

/// Reads an anipose / Pose2Sim calibration TOML; `units` overrides the inferred unit of the
/// translations.
///
/// # Errors
/// [`CameraError`] naming the file, the camera table and the key.
pub fn read_calibration_toml(
    path: &Path,
    units: Option<LengthUnit>,
) -> Result<CameraSet, CameraError> {
    let text = super::read_text(path)?;
    parse_calibration_toml(&text, &path.display().to_string(), units)
}

/// [`read_calibration_toml`] on text; `path` names it in messages.
///
/// # Errors
/// As [`read_calibration_toml`].
pub fn parse_calibration_toml(
    text: &str,
    path: &str,
    units: Option<LengthUnit>,
) -> Result<CameraSet, CameraError> {
    let table: toml::Table = text.parse().map_err(|e: toml::de::Error| {
        let message = crate::model::toml_error_message(text, &e);
        CameraError::Syntax {
            path: path.into(),
            place: "TOML".into(),
            message,
        }
    })?;
    let mut sections: Vec<(&String, &toml::Table)> = table
        .iter()
        .filter(|(k, _)| k.as_str() != "metadata")
        .filter_map(|(k, v)| v.as_table().map(|t| (k, t)))
        .collect();
    sections.sort_by(|a, b| natural_cmp(a.0, b.0));
    if sections.is_empty() {
        let keys: Vec<&str> = table.keys().map(String::as_str).take(8).collect();
        return Err(CameraError::NoCamera {
            path: path.into(),
            hint: if keys.is_empty() {
                String::new()
            } else {
                format!(" (top-level keys: {})", keys.join(", "))
            },
        });
    }
    let mut warnings = Vec::new();
    let mut raw = Vec::with_capacity(sections.len());
    for (section, t) in sections {
        raw.push(camera(path, section, t, &mut warnings)?);
    }
    let centres: Vec<Vec3> = raw.iter().map(|(_, _, c)| c.centre()).collect();
    let source = match units {
        Some(u) => UnitSource::Override(u),
        None => UnitSource::Inferred(infer_units(&centres)),
    };
    let scale = source.unit().to_metres();
    let mut cameras: Vec<CameraCalibration> = Vec::with_capacity(raw.len());
    for (name, size, mut cam) in raw {
        cam.translation *= scale;
        if cameras.iter().any(|c| c.name == name) {
            return Err(CameraError::DuplicateName {
                path: path.into(),
                name,
            });
        }
        cameras.push(CameraCalibration {
            name,
            size,
            model: CameraModel::OpenCv(cam),
        });
    }
    let reported_error_px = table
        .get("metadata")
        .and_then(|m| m.get("error"))
        .and_then(number)
        .filter(|e| *e > 0.0);
    Ok(CameraSet {
        path: path.into(),
        format: CalibrationFormat::Toml,
        cameras,
        units: source,
        reported_error_px,
        warnings,
    })
}

fn number(v: &Value) -> Option<Real> {
    match v {
        Value::Float(f) => Some(*f),
        Value::Integer(i) => Some(*i as Real),
        _ => None,
    }
}

/// One camera table: name, image size and the camera with the translation still in the file's
/// unit.
fn camera(
    path: &str,
    section: &str,
    t: &toml::Table,
    warnings: &mut Vec<Warning>,
) -> Result<(String, Option<[Real; 2]>, OpenCvCamera), CameraError> {
    let err = |field: &str, message: String| CameraError::Field {
        path: path.into(),
        camera: section.into(),
        field: field.into(),
        message,
    };
    let numbers = |field: &str, n: Option<usize>| -> Result<Vec<Real>, CameraError> {
        let v = t
            .get(field)
            .ok_or_else(|| err(field, "missing".into()))?
            .as_array()
            .ok_or_else(|| err(field, "not an array of numbers".into()))?;
        let out: Option<Vec<Real>> = v.iter().map(number).collect();
        let out = out.ok_or_else(|| err(field, "not an array of numbers".into()))?;
        if let Some(n) = n
            && out.len() != n
        {
            return Err(err(field, format!("{} numbers, expected {n}", out.len())));
        }
        if let Some(bad) = out.iter().find(|v| !v.is_finite()) {
            return Err(err(field, format!("{bad} is not a finite number")));
        }
        Ok(out)
    };
    let name = match t.get("name") {
        Some(Value::String(s)) if !s.trim().is_empty() => s.trim().to_string(),
        Some(Value::String(_)) | None => section.to_string(),
        Some(_) => return Err(err("name", "not a string".into())),
    };
    let size = match t.get("size") {
        Some(_) => {
            let s = numbers("size", Some(2))?;
            if s.iter().any(|v| *v <= 0.0) {
                return Err(err(
                    "size",
                    format!("{} × {} is not an image size", s[0], s[1]),
                ));
            }
            Some([s[0], s[1]])
        }
        None => None,
    };
    let matrix = t
        .get("matrix")
        .ok_or_else(|| err("matrix", "missing".into()))?
        .as_array()
        .ok_or_else(|| err("matrix", "not a 3 × 3 array".into()))?;
    let rows: Option<Vec<Vec<Real>>> = matrix
        .iter()
        .map(|r| r.as_array().and_then(|r| r.iter().map(number).collect()))
        .collect();
    let k = match rows {
        Some(r) if r.len() == 3 && r.iter().all(|x| x.len() == 3) => r,
        _ => return Err(err("matrix", "not a 3 × 3 array of numbers".into())),
    };
    if k.iter().flatten().any(|v| !v.is_finite()) {
        return Err(err("matrix", "holds a value that is not finite".into()));
    }
    let (fx, fy) = (k[0][0], k[1][1]);
    if !(fx > 0.0 && fy > 0.0) {
        return Err(err(
            "matrix",
            format!("focal lengths {fx}, {fy} px must be positive"),
        ));
    }
    if k[1][0] != 0.0 || k[2][0] != 0.0 || k[2][1] != 0.0 || (k[2][2] - 1.0).abs() > 1e-9 {
        return Err(err(
            "matrix",
            "not an upper-triangular intrinsic matrix with K[2][2] = 1".into(),
        ));
    }
    let fisheye = match t.get("fisheye") {
        Some(Value::Boolean(b)) => *b,
        None => false,
        Some(_) => return Err(err("fisheye", "not true or false".into())),
    };
    let d = match t.get("distortions") {
        Some(_) => numbers("distortions", None)?,
        None => {
            warnings.push(Warning {
                place: format!("camera {section:?}"),
                message: "no distortions: the lens is taken as distortion-free".into(),
            });
            Vec::new()
        }
    };
    let distortion = if d.iter().all(|v| *v == 0.0) {
        LensDistortion::None
    } else if fisheye {
        if d.len() != 4 {
            return Err(err(
                "distortions",
                format!(
                    "{} coefficients with fisheye = true, expected 4 (k1 k2 k3 k4)",
                    d.len()
                ),
            ));
        }
        LensDistortion::Fisheye {
            k1: d[0],
            k2: d[1],
            k3: d[2],
            k4: d[3],
        }
    } else {
        match d.len() {
            4 | 5 => LensDistortion::RadialTangential {
                k1: d[0],
                k2: d[1],
                p1: d[2],
                p2: d[3],
                k3: d.get(4).copied().unwrap_or(0.0),
            },
            n if n > 5 && d[5..].iter().all(|v| *v == 0.0) => LensDistortion::RadialTangential {
                k1: d[0],
                k2: d[1],
                p1: d[2],
                p2: d[3],
                k3: d[4],
            },
            n => {
                return Err(err(
                    "distortions",
                    format!(
                        "{n} coefficients: expected 4 or 5 (k1 k2 p1 p2 [k3]); OpenCV's rational and thin-prism terms are not supported"
                    ),
                ));
            }
        }
    };
    let r = numbers("rotation", None)?;
    let rotation: Matrix3<Real> = match r.len() {
        3 => *Rotation3::new(Vec3::new(r[0], r[1], r[2])).matrix(),
        9 => {
            let m = Matrix3::from_row_slice(&r);
            if !super::is_rotation(&m, 1e-6) {
                return Err(err(
                    "rotation",
                    "a 3 × 3 matrix that is not a rotation".into(),
                ));
            }
            m
        }
        n => {
            return Err(err(
                "rotation",
                format!("{n} numbers: expected a Rodrigues vector (3)"),
            ));
        }
    };
    let tr = numbers("translation", Some(3))?;
    let cam = OpenCvCamera {
        rotation,
        translation: Vec3::new(tr[0], tr[1], tr[2]),
        fx,
        fy,
        cx: k[0][2],
        cy: k[1][2],
        skew: k[0][1],
        distortion,
    };
    Ok((name, size, cam))
}
