//! What a frame observes of the figure: a 3D marker position, or a 2D projection of a marker
//! (a keypoint's landmark) in a calibrated camera. Both give residual blocks
//! `r = √w · (prediction − target)` and their Jacobians through the marker Jacobian, so the
//! tracking problem does not care which it has.

use std::sync::Arc;

use nalgebra::{Matrix2x3, Vector2};

use crate::math::{Real, Vec3};
use crate::model::MarkerId;

/// A calibrated camera: world point → pixel, with the 2 × 3 Jacobian of the pixel with respect
/// to the world point. Implemented for the calibrations of [`crate::io::camera`] (OpenCV
/// pinhole with radial–tangential or fisheye distortion, DLT-11) in `ik::camera`.
pub trait Camera: Send + Sync + std::fmt::Debug {
    /// Projects a world point; `None` when it is behind the camera.
    fn project(&self, world: &Vec3) -> Option<(Vector2<Real>, Matrix2x3<Real>)>;

    /// The ray of world points that project onto `pixel`: its origin (the camera centre) and
    /// unit direction, into the scene. `None` when the camera cannot say.
    fn ray(&self, pixel: &Vector2<Real>) -> Option<(Vec3, Vec3)> {
        let _ = pixel;
        None
    }
}

/// How a projection observation sees its marker.
#[derive(Clone, Debug)]
pub struct Projection {
    /// The camera, in the model's world ([`crate::ik::camera_in_world`]).
    pub camera: Arc<dyn Camera>,
    /// The camera's index in the trial (reports group the errors by it).
    pub view: usize,
    /// Metres that one pixel of error counts as (the problem's residuals are in metres; for a
    /// trial of keypoints only this scale cancels out). Default 1 mm per pixel.
    pub metres_per_pixel: Real,
}

/// The default [`Projection::metres_per_pixel`]: one pixel of reprojection error weighs as
/// 1 mm of marker error, about its size on the subject for a 1 700 px focal length at 1.7 m.
pub const METRES_PER_PIXEL: Real = 1e-3;

/// What is observed of one model marker.
#[derive(Clone, Debug)]
pub enum ObservationKind {
    /// Its 3D position (metres, world frame): a 3-row residual block.
    Position,
    /// Its projection in a camera (pixels): a 2-row residual block.
    Projection(Projection),
}

impl ObservationKind {
    /// Rows of the residual block.
    pub fn rows(&self) -> usize {
        match self {
            ObservationKind::Position => 3,
            ObservationKind::Projection(_) => 2,
        }
    }

    /// The camera index of a projection.
    pub fn view(&self) -> Option<usize> {
        match self {
            ObservationKind::Position => None,
            ObservationKind::Projection(p) => Some(p.view),
        }
    }
}

/// One observation channel of a trial: a model marker seen one way, with a relative weight.
/// Its per-frame target (or its absence) and confidence are set on the tracking problem.
#[derive(Clone, Debug)]
pub struct Observation {
    /// The model marker.
    pub marker: MarkerId,
    /// How it is seen.
    pub kind: ObservationKind,
    /// Relative weight.
    pub weight: Real,
    /// A label for reports (the trial's label; `camera/keypoint` for projections).
    pub label: String,
}
