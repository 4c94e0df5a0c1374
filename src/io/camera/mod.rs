//! Camera calibrations: anipose / aniposelib and Pose2Sim `calibration.toml`, Qualisys
//! `.qca.txt` and DLT-11 coefficient files, read into [`CameraSet`]s of plain data.
//!
//! Everything is converted here, once: rotations are world → camera matrices, translations
//! and DLT world coordinates are in metres (the file's unit stated, inferred from the camera
//! distances, or given), pixels follow OpenCV (origin at the centre of the top-left pixel, u
//! right, v down). The projection math (distortion, Jacobians) is `ik`'s
//! ([`crate::ik::Camera`]); `io` only reads. docs/formats.md § Cameras lists what each reader
//! accepts.
//!
//! ```
//! use anatomik::io::camera::{parse_calibration_toml, CameraModel};
//! let text = r#"
//! [cam_0]
//! name = "left"
//! size = [1440, 1080]
//! matrix = [[1800.0, 0.0, 719.5], [0.0, 1800.0, 539.5], [0.0, 0.0, 1.0]]
//! distortions = [-0.05, 0.0, 0.0, 0.0, 0.0]
//! rotation = [0.0, 0.0, 0.0]
//! translation = [0.0, 0.0, 3000.0]
//! "#;
//! let set = parse_calibration_toml(text, "rig.toml", None)?;
//! let CameraModel::OpenCv(cam) = &set.cameras[0].model else { unreachable!() };
//! assert_eq!(cam.translation.z, 3.0); // 3000 inferred as millimetres
//! # Ok::<(), anatomik::io::camera::CameraError>(())
//! ```

mod dlt;
mod qca;
mod toml_file;

use std::path::Path;

use nalgebra::Matrix3;
use serde::Serialize;

use crate::io::{LengthUnit, UnitSource, Warning};
use crate::math::{Real, Vec3};

pub use dlt::{parse_dlt, read_dlt};
pub use qca::{QcaDistortion, parse_qca, read_qca};
pub use toml_file::{parse_calibration_toml, read_calibration_toml};

/// Lens distortion of an OpenCV camera, in normalised image coordinates.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(tag = "model", rename_all = "snake_case")]
pub enum LensDistortion {
    /// None.
    None,
    /// OpenCV's radial–tangential (Brown–Conrady) model, `k1 k2 p1 p2 k3`.
    RadialTangential {
        /// Radial r².
        k1: Real,
        /// Radial r⁴.
        k2: Real,
        /// Tangential.
        p1: Real,
        /// Tangential.
        p2: Real,
        /// Radial r⁶.
        k3: Real,
    },
    /// OpenCV's fisheye (equidistant) model, `k1 … k4` on θ = atan r.
    Fisheye {
        /// θ³ term.
        k1: Real,
        /// θ⁵ term.
        k2: Real,
        /// θ⁷ term.
        k3: Real,
        /// θ⁹ term.
        k4: Real,
    },
}

/// A pinhole camera in the OpenCV convention: `X_c = R X_w + t`, normalised `x = X_c/Z_c`,
/// distorted, then `u = fx x_d + skew y_d + cx`, `v = fy y_d + cy`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct OpenCvCamera {
    /// World → camera rotation.
    pub rotation: Matrix3<Real>,
    /// World → camera translation (m).
    pub translation: Vec3,
    /// Focal lengths (px).
    pub fx: Real,
    /// Focal length along v (px).
    pub fy: Real,
    /// Principal point u (px).
    pub cx: Real,
    /// Principal point v (px).
    pub cy: Real,
    /// Skew (px).
    pub skew: Real,
    /// Lens distortion.
    pub distortion: LensDistortion,
}

impl OpenCvCamera {
    /// A distortion-free camera at `centre` looking at `target`, image u along `target −
    /// centre` × `up` (right), v down; focal length `f` and principal point `(cx, cy)` in px.
    ///
    /// ```
    /// use anatomik::io::camera::OpenCvCamera;
    /// use nalgebra::Vector3;
    /// let c = OpenCvCamera::look_at(Vector3::new(0.0, 1.0, 4.0), Vector3::new(0.0, 1.0, 0.0), Vector3::y(), 1700.0, 959.5, 539.5);
    /// assert!((c.centre() - Vector3::new(0.0, 1.0, 4.0)).norm() < 1e-12);
    /// ```
    pub fn look_at(
        centre: Vec3,
        target: Vec3,
        up: Vec3,
        f: Real,
        cx: Real,
        cy: Real,
    ) -> OpenCvCamera {
        let z = (target - centre).normalize();
        let x = z.cross(&up).normalize();
        let y = z.cross(&x);
        let r = Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]);
        OpenCvCamera {
            rotation: r,
            translation: -(r * centre),
            fx: f,
            fy: f,
            cx,
            cy,
            skew: 0.0,
            distortion: LensDistortion::None,
        }
    }

    /// The camera centre in the world (m): `−Rᵀ t`.
    pub fn centre(&self) -> Vec3 {
        -(self.rotation.transpose() * self.translation)
    }
}

/// A DLT-11 camera: `u = (L1 X + L2 Y + L3 Z + L4) / (L9 X + L10 Y + L11 Z + 1)`, `v` likewise
/// with L5–L8, for world coordinates in metres. No lens distortion.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DltCamera {
    /// L1 … L11.
    pub coefficients: [Real; 11],
}

impl DltCamera {
    /// The camera centre `C = −M⁻¹ p₄` (m), `None` when the left 3 × 3 block is singular.
    pub fn centre(&self) -> Option<Vec3> {
        let l = &self.coefficients;
        let m = Matrix3::new(l[0], l[1], l[2], l[4], l[5], l[6], l[8], l[9], l[10]);
        m.try_inverse().map(|mi| -(mi * Vec3::new(l[3], l[7], 1.0)))
    }
}

/// How a camera projects.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum CameraModel {
    /// Pinhole with OpenCV distortion.
    OpenCv(OpenCvCamera),
    /// DLT-11.
    Dlt(DltCamera),
}

/// One calibrated camera.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CameraCalibration {
    /// The camera's name (matched to keypoint folders and files).
    pub name: String,
    /// Image width and height (px), when the file gives them.
    pub size: Option<[Real; 2]>,
    /// The projection.
    pub model: CameraModel,
}

impl CameraCalibration {
    /// The camera centre in the world (m).
    pub fn centre(&self) -> Option<Vec3> {
        match &self.model {
            CameraModel::OpenCv(c) => Some(c.centre()),
            CameraModel::Dlt(d) => d.centre(),
        }
    }
}

/// The calibration file formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CalibrationFormat {
    /// anipose / aniposelib or Pose2Sim TOML (`[cam_N]` tables).
    Toml,
    /// Qualisys `.qca.txt` (XML).
    Qca,
    /// DLT-11 coefficients (11 rows, one column per camera).
    Dlt,
}

/// The cameras of one calibration file, in the order the file's names sort naturally
/// (`cam_2` before `cam_10`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CameraSet {
    /// The file.
    pub path: String,
    /// Its format.
    pub format: CalibrationFormat,
    /// The cameras.
    pub cameras: Vec<CameraCalibration>,
    /// The length unit of the file's world (converted to metres).
    pub units: UnitSource,
    /// The calibration's own reprojection error (px), when it states one.
    pub reported_error_px: Option<Real>,
    /// What the reader worked around.
    pub warnings: Vec<Warning>,
}

impl CameraSet {
    /// The camera named `name`.
    pub fn camera(&self, name: &str) -> Option<&CameraCalibration> {
        self.cameras.iter().find(|c| c.name == name)
    }
}

/// Why a calibration file was rejected. Every variant names the file and the place.
#[derive(Debug, thiserror::Error)]
pub enum CameraError {
    /// Unreadable file.
    #[error("{path}: cannot read the calibration: {source}")]
    Io {
        /// File.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// Syntax error (TOML, XML or CSV), with its place.
    #[error("{path}: {place}: {message}")]
    Syntax {
        /// File.
        path: String,
        /// Line and column, or section.
        place: String,
        /// What is wrong.
        message: String,
    },
    /// A value that is missing or invalid.
    #[error("{path}: camera {camera:?}: {field}: {message}")]
    Field {
        /// File.
        path: String,
        /// Camera (section or name).
        camera: String,
        /// Field.
        field: String,
        /// What is wrong.
        message: String,
    },
    /// No camera in the file.
    #[error("{path}: no camera in the calibration{hint}")]
    NoCamera {
        /// File.
        path: String,
        /// What the file holds instead.
        hint: String,
    },
    /// Two cameras with one name.
    #[error("{path}: two cameras are named {name:?}")]
    DuplicateName {
        /// File.
        path: String,
        /// Name.
        name: String,
    },
    /// The file extension names no calibration format.
    #[error(
        "{path}: not a calibration this reader knows by its name (expected .toml, .qca.txt/.qca or a DLT .csv/.txt)"
    )]
    UnknownFormat {
        /// File.
        path: String,
    },
}

/// Options of the calibration readers.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct CameraReadOptions {
    /// The unit of the file's world coordinates (translations, DLT world); inferred when `None`
    /// and the file does not state it (TOML, DLT).
    pub units: Option<LengthUnit>,
    /// Qualisys only: how to read the distortion coefficients ([`QcaDistortion`]).
    pub qca_distortion: QcaDistortion,
}

/// Reads a calibration of any supported format, chosen by the file name: `.toml`,
/// `.qca.txt` / `.qca` (Qualisys), else a DLT coefficient file (`.csv`, `.txt`).
///
/// # Errors
/// [`CameraError`] naming the file, the camera and the field.
pub fn read_cameras(path: &Path, options: &CameraReadOptions) -> Result<CameraSet, CameraError> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    if name.ends_with(".toml") {
        read_calibration_toml(path, options.units)
    } else if name.ends_with(".qca.txt") || name.ends_with(".qca") {
        read_qca(path, options.qca_distortion)
    } else if name.ends_with(".csv") || name.ends_with(".txt") {
        read_dlt(path, options.units)
    } else {
        Err(CameraError::UnknownFormat {
            path: path.display().to_string(),
        })
    }
}

/// Reads a text file for a calibration reader.
fn read_text(path: &Path) -> Result<String, CameraError> {
    crate::limits::read_text_bounded(path, crate::limits::MAX_TOML_FILE_BYTES, "a calibration")
        .map_err(|source| CameraError::Io {
            path: path.display().to_string(),
            source,
        })
}

/// Camera centres farther than this from the world origin (median over the cameras) mean a
/// world in millimetres: lab cameras stand within 20 m of the origin, and a 20 mm rig is no rig.
pub const MIN_MM_CAMERA_DISTANCE: Real = 20.0;

/// Infers the unit of a world from the median distance of the camera centres to its origin.
pub(crate) fn infer_units(centres: &[Vec3]) -> LengthUnit {
    let mut d: Vec<Real> = centres
        .iter()
        .map(|c| c.norm())
        .filter(|d| d.is_finite())
        .collect();
    d.sort_by(Real::total_cmp);
    match d.get(d.len() / 2) {
        Some(&m) if m > MIN_MM_CAMERA_DISTANCE => LengthUnit::Mm,
        _ => LengthUnit::M,
    }
}

/// Sorts by name with runs of digits compared as numbers (`cam_2` < `cam_10`).
pub(crate) fn natural_cmp(a: &str, b: &str) -> std::cmp::Ordering {
    fn chunks(s: &str) -> Vec<(bool, String)> {
        let mut out: Vec<(bool, String)> = Vec::new();
        for c in s.chars() {
            let d = c.is_ascii_digit();
            match out.last_mut() {
                Some((kind, text)) if *kind == d => text.push(c),
                _ => out.push((d, c.to_string())),
            }
        }
        out
    }
    let (ca, cb) = (chunks(a), chunks(b));
    for (x, y) in ca.iter().zip(&cb) {
        let o = match (x.0, y.0) {
            (true, true) => {
                let (tx, ty) = (x.1.trim_start_matches('0'), y.1.trim_start_matches('0'));
                tx.len().cmp(&ty.len()).then_with(|| tx.cmp(ty))
            }
            _ => x.1.to_lowercase().cmp(&y.1.to_lowercase()),
        };
        if o != std::cmp::Ordering::Equal {
            return o;
        }
    }
    ca.len().cmp(&cb.len()).then_with(|| a.cmp(b))
}

/// Whether `r` is a rotation matrix (orthonormal, det +1) to within `tol`.
pub(crate) fn is_rotation(r: &Matrix3<Real>, tol: Real) -> bool {
    (r.transpose() * r - Matrix3::identity()).norm() < tol && (r.determinant() - 1.0).abs() < tol
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn natural_order_puts_cam_2_before_cam_10() {
        let mut v = vec!["cam_10", "cam_2", "cam_1", "cam_11", "cam_0"];
        v.sort_by(|a, b| natural_cmp(a, b));
        assert_eq!(v, ["cam_0", "cam_1", "cam_2", "cam_10", "cam_11"]);
        assert_eq!(
            natural_cmp("int_cam01_img", "int_cam02_img"),
            std::cmp::Ordering::Less
        );
    }

    #[test]
    fn units_inferred_from_camera_distances() {
        assert_eq!(infer_units(&[Vec3::new(0.0, 0.0, 3.0)]), LengthUnit::M);
        assert_eq!(
            infer_units(&[Vec3::new(0.0, 0.0, 1500.0), Vec3::new(30.0, 0.0, 0.0)]),
            LengthUnit::Mm
        );
    }
}
