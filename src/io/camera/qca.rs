//! Qualisys `.qca.txt` calibrations (XML): per camera a `transform` (rotation `r11 … r33` and
//! camera position `x y z` in mm) and an `intrinsic` element in 1/64-pixel units.
//!
//! Conversion (checked against Pose2Sim's `calib_qca_to_toml` on `Calib.qca.txt`): `fx =
//! focalLengthU/64`, `cx = centerPointU/64 − fov_video.left` (V likewise with `top`),
//! `R_w2c = diag(1, −1, −1) · [r_ij]`, `t = −R_w2c C` with `C = (x, y, z)/1000` m.

use std::path::Path;

use nalgebra::Matrix3;
use serde::Serialize;

use super::{
    CalibrationFormat, CameraCalibration, CameraError, CameraModel, CameraSet, LensDistortion,
    OpenCvCamera, natural_cmp,
};
use crate::io::xml;
use crate::io::{LengthUnit, UnitSource, Warning};
use crate::math::{Real, Vec3};

/// How the QCA distortion coefficients are read.
///
/// Pose2Sim's converter divides them by 64 as it does the intrinsics (`Calib_qualisys.toml`);
/// they are however already coefficients of the normalised model: an independent checkerboard
/// calibration of the same cameras finds k1 ≈ −0.03 … −0.053 where the file says −0.046 and
/// Pose2Sim's division −0.0007. docs/decisions/0007-keypoint-loss-and-qca.md has the measurement.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum QcaDistortion {
    /// As written (the default).
    #[default]
    AsWritten,
    /// Divided by 64, as Pose2Sim's `calib_qca_to_toml` does.
    DividedBy64,
}

/// Reads a Qualisys `.qca.txt` calibration.
///
/// # Errors
/// [`CameraError`] naming the file, the camera (serial) and the attribute.
pub fn read_qca(path: &Path, distortion: QcaDistortion) -> Result<CameraSet, CameraError> {
    let text = super::read_text(path)?;
    parse_qca(&text, &path.display().to_string(), distortion)
}

/// [`read_qca`] on text; `path` names it in messages.
///
/// # Errors
/// As [`read_qca`].
pub fn parse_qca(
    text: &str,
    path: &str,
    distortion: QcaDistortion,
) -> Result<CameraSet, CameraError> {
    let parsed = xml::parse(text).map_err(|e| CameraError::Syntax {
        path: path.into(),
        place: format!("line {}, column {}", e.line, e.column),
        message: e.message,
    })?;
    let doc = &parsed.doc;
    let root = doc.root_element();
    if root.tag_name().name() != "calibration" {
        return Err(CameraError::Syntax {
            path: path.into(),
            place: format!("line {}", xml::line(doc, root)),
            message: format!(
                "root element <{}>, expected <calibration> (a Qualisys .qca.txt)",
                root.tag_name().name()
            ),
        });
    }
    let Some(cams) = xml::child(root, "cameras") else {
        return Err(CameraError::NoCamera {
            path: path.into(),
            hint: " (no <cameras> element)".into(),
        });
    };
    let mut warnings = Vec::new();
    let mut cameras = Vec::new();
    for (k, cam) in xml::children(cams, "camera").enumerate() {
        let name = cam
            .attribute("serial")
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map_or_else(|| format!("camera {}", k + 1), str::to_string);
        let line = xml::line(doc, cam);
        let err = |field: &str, message: String| CameraError::Field {
            path: path.into(),
            camera: name.clone(),
            field: format!("{field} (line {line})"),
            message,
        };
        if cam.attribute("active").map(str::trim) == Some("0") {
            warnings.push(Warning {
                place: format!("camera {name:?}, line {line}"),
                message: "inactive (active=\"0\"): skipped".into(),
            });
            continue;
        }
        match cam.attribute("viewrotation").map(str::trim) {
            None | Some("0") => {}
            Some(v) => {
                return Err(err(
                    "viewrotation",
                    format!("{v}: rotated camera views are not supported"),
                ));
            }
        }
        let attr = |el: roxmltree::Node<'_, '_>, a: &str| -> Result<Real, CameraError> {
            let v = el
                .attribute(a)
                .ok_or_else(|| err(&format!("{}.{a}", el.tag_name().name()), "missing".into()))?;
            xml::number(v).filter(|x| x.is_finite()).ok_or_else(|| {
                err(
                    &format!("{}.{a}", el.tag_name().name()),
                    format!("{v:?} is not a number"),
                )
            })
        };
        let opt_attr = |el: roxmltree::Node<'_, '_>, a: &str| -> Result<Real, CameraError> {
            if el.attribute(a).is_some() {
                attr(el, a)
            } else {
                Ok(0.0)
            }
        };
        let (left, top, size) = match xml::child(cam, "fov_video") {
            Some(fov) => {
                let (l, t, r, b) = (
                    attr(fov, "left")?,
                    attr(fov, "top")?,
                    attr(fov, "right")?,
                    attr(fov, "bottom")?,
                );
                (l, t, Some([r - l + 1.0, b - t + 1.0]))
            }
            None => (0.0, 0.0, None),
        };
        let intr =
            xml::child(cam, "intrinsic").ok_or_else(|| err("intrinsic", "missing".into()))?;
        let tr = xml::child(cam, "transform").ok_or_else(|| err("transform", "missing".into()))?;
        let fx = attr(intr, "focalLengthU")? / 64.0;
        let fy = attr(intr, "focalLengthV")? / 64.0;
        if !(fx > 0.0 && fy > 0.0) {
            return Err(err(
                "intrinsic.focalLengthU",
                format!("focal lengths {fx}, {fy} px must be positive"),
            ));
        }
        let cx = attr(intr, "centerPointU")? / 64.0 - left;
        let cy = attr(intr, "centerPointV")? / 64.0 - top;
        let skew = opt_attr(intr, "skew")? / 64.0;
        let div = match distortion {
            QcaDistortion::AsWritten => 1.0,
            QcaDistortion::DividedBy64 => 64.0,
        };
        let d = [
            opt_attr(intr, "radialDistortion1")? / div,
            opt_attr(intr, "radialDistortion2")? / div,
            opt_attr(intr, "tangentalDistortion1")? / div,
            opt_attr(intr, "tangentalDistortion2")? / div,
            opt_attr(intr, "radialDistortion3")? / div,
        ];
        let lens = if d.iter().all(|v| *v == 0.0) {
            LensDistortion::None
        } else {
            LensDistortion::RadialTangential {
                k1: d[0],
                k2: d[1],
                p1: d[2],
                p2: d[3],
                k3: d[4],
            }
        };
        let mut r = [0.0; 9];
        for (i, v) in r.iter_mut().enumerate() {
            *v = attr(tr, &format!("r{}{}", i / 3 + 1, i % 3 + 1))?;
        }
        let m = Matrix3::from_row_slice(&r);
        if !super::is_rotation(&m, 1e-4) {
            return Err(err(
                "transform",
                "r11 … r33 is not a rotation matrix".into(),
            ));
        }
        let centre = Vec3::new(attr(tr, "x")?, attr(tr, "y")?, attr(tr, "z")?) * 1e-3;
        let rotation = Matrix3::from_diagonal(&Vec3::new(1.0, -1.0, -1.0)) * m;
        let translation = -(rotation * centre);
        if cameras.iter().any(|c: &CameraCalibration| c.name == name) {
            return Err(CameraError::DuplicateName {
                path: path.into(),
                name,
            });
        }
        cameras.push(CameraCalibration {
            name,
            size,
            model: CameraModel::OpenCv(OpenCvCamera {
                rotation,
                translation,
                fx,
                fy,
                cx,
                cy,
                skew,
                distortion: lens,
            }),
        });
    }
    if cameras.is_empty() {
        return Err(CameraError::NoCamera {
            path: path.into(),
            hint: String::new(),
        });
    }
    cameras.sort_by(|a, b| natural_cmp(&a.name, &b.name));
    Ok(CameraSet {
        path: path.into(),
        format: CalibrationFormat::Qca,
        cameras,
        units: UnitSource::File(LengthUnit::Mm),
        reported_error_px: None,
        warnings,
    })
}
