//! Projection through calibrated cameras (the math behind [`Camera`]): OpenCV pinhole with
//! radial–tangential or fisheye distortion, and DLT-11, each with the exact 2 × 3 Jacobian of
//! the pixel with respect to the world point (`reference/anatomy.md` §7.7; derivation in
//! docs/keypoints.md § Projection), and the back-projected ray of a pixel for cold starts.
//!
//! The calibrations are `io`'s plain data ([`crate::io::camera`]); [`camera_in_world`] carries
//! one into the model's world, so that the tracking problem projects world points directly.

use std::sync::Arc;

use nalgebra::{Matrix2, Matrix2x3, Matrix3, Vector2};

use super::observation::Camera;
use crate::io::camera::{CameraCalibration, CameraModel, DltCamera, LensDistortion, OpenCvCamera};
use crate::math::{Iso3, Real, Vec3};

/// Points closer to the camera's principal plane than this (m) do not project.
const MIN_DEPTH: Real = 1e-6;

/// Distorted normalised coordinates and their 2 × 2 Jacobian with respect to `(x, y)`.
pub fn distort(d: &LensDistortion, x: Real, y: Real) -> (Vector2<Real>, Matrix2<Real>) {
    match *d {
        LensDistortion::None => (Vector2::new(x, y), Matrix2::identity()),
        LensDistortion::RadialTangential { k1, k2, p1, p2, k3 } => {
            let r2 = x * x + y * y;
            let l = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
            // ∂L/∂(r²) times 2: L_x = dl · x, L_y = dl · y.
            let dl = 2.0 * k1 + r2 * (4.0 * k2 + 6.0 * k3 * r2);
            let xd = x * l + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
            let yd = y * l + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
            let j = Matrix2::new(
                l + x * x * dl + 2.0 * p1 * y + 6.0 * p2 * x,
                x * y * dl + 2.0 * p1 * x + 2.0 * p2 * y,
                x * y * dl + 2.0 * p1 * x + 2.0 * p2 * y,
                l + y * y * dl + 6.0 * p1 * y + 2.0 * p2 * x,
            );
            (Vector2::new(xd, yd), j)
        }
        LensDistortion::Fisheye { k1, k2, k3, k4 } => {
            let r2 = x * x + y * y;
            let r = r2.sqrt();
            let (g, gr) = if r < 1e-8 {
                // g → 1 + (k1 − 1/3) r², g′/r → 2 (k1 − 1/3).
                (1.0, 2.0 * (k1 - 1.0 / 3.0))
            } else {
                let t = r.atan();
                let t2 = t * t;
                let td = t * (1.0 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))));
                let dtd = 1.0 + t2 * (3.0 * k1 + t2 * (5.0 * k2 + t2 * (7.0 * k3 + t2 * 9.0 * k4)));
                let g = td / r;
                let dg = (dtd / (1.0 + r2) - g) / r;
                (g, dg / r)
            };
            let j = Matrix2::new(g + x * x * gr, x * y * gr, x * y * gr, g + y * y * gr);
            (Vector2::new(g * x, g * y), j)
        }
    }
}

/// Undistorts normalised coordinates (the inverse of [`distort`], iteratively: fixed-point
/// for the radial–tangential model as OpenCV's `undistortPoints`, Newton on θ for fisheye).
pub fn undistort(d: &LensDistortion, xd: Real, yd: Real) -> Vector2<Real> {
    match *d {
        LensDistortion::None => Vector2::new(xd, yd),
        LensDistortion::RadialTangential { .. } => {
            // Gauss–Newton on distort(x) = x_d from x = x_d: converges in a few steps inside
            // the lens' field (the fixed-point iteration of OpenCV is slower at the rim).
            let target = Vector2::new(xd, yd);
            let mut p = target;
            for _ in 0..20 {
                let (f, j) = distort(d, p.x, p.y);
                let Some(ji) = j.try_inverse() else { break };
                let step = ji * (target - f);
                p += step;
                if step.norm() < 1e-14 {
                    break;
                }
            }
            p
        }
        LensDistortion::Fisheye { k1, k2, k3, k4 } => {
            let rd = (xd * xd + yd * yd).sqrt();
            if rd < 1e-12 {
                return Vector2::new(xd, yd);
            }
            let mut t = rd;
            for _ in 0..20 {
                let t2 = t * t;
                let f = t * (1.0 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4)))) - rd;
                let df = 1.0 + t2 * (3.0 * k1 + t2 * (5.0 * k2 + t2 * (7.0 * k3 + t2 * 9.0 * k4)));
                let step = f / df;
                t -= step;
                if step.abs() < 1e-14 {
                    break;
                }
            }
            let s = t.clamp(-1.5, 1.5).tan() / rd;
            Vector2::new(xd * s, yd * s)
        }
    }
}

impl Camera for OpenCvCamera {
    fn project(&self, world: &Vec3) -> Option<(Vector2<Real>, Matrix2x3<Real>)> {
        let xc = self.rotation * world + self.translation;
        if xc.z <= MIN_DEPTH {
            return None;
        }
        let iz = 1.0 / xc.z;
        let (x, y) = (xc.x * iz, xc.y * iz);
        let (pd, jd) = distort(&self.distortion, x, y);
        let uv = Vector2::new(
            self.fx * pd.x + self.skew * pd.y + self.cx,
            self.fy * pd.y + self.cy,
        );
        let jn = Matrix2x3::new(iz, 0.0, -x * iz, 0.0, iz, -y * iz);
        let k2 = Matrix2::new(self.fx, self.skew, 0.0, self.fy);
        Some((uv, k2 * jd * jn * self.rotation))
    }

    fn ray(&self, pixel: &Vector2<Real>) -> Option<(Vec3, Vec3)> {
        let yd = (pixel.y - self.cy) / self.fy;
        let xd = (pixel.x - self.cx - self.skew * yd) / self.fx;
        let p = undistort(&self.distortion, xd, yd);
        let dir = self.rotation.transpose() * Vec3::new(p.x, p.y, 1.0);
        Some((self.centre(), dir.normalize()))
    }
}

impl Camera for DltCamera {
    fn project(&self, world: &Vec3) -> Option<(Vector2<Real>, Matrix2x3<Real>)> {
        let l = &self.coefficients;
        let (x, y, z) = (world.x, world.y, world.z);
        let w = l[8] * x + l[9] * y + l[10] * z + 1.0;
        // In front of the camera: w > 0 (the world origin, where calibrations put the
        // volume, has w = 1).
        if w <= 1e-9 {
            return None;
        }
        let u = (l[0] * x + l[1] * y + l[2] * z + l[3]) / w;
        let v = (l[4] * x + l[5] * y + l[6] * z + l[7]) / w;
        let j = Matrix2x3::new(
            (l[0] - u * l[8]) / w,
            (l[1] - u * l[9]) / w,
            (l[2] - u * l[10]) / w,
            (l[4] - v * l[8]) / w,
            (l[5] - v * l[9]) / w,
            (l[6] - v * l[10]) / w,
        );
        Some((Vector2::new(u, v), j))
    }

    fn ray(&self, pixel: &Vector2<Real>) -> Option<(Vec3, Vec3)> {
        let l = &self.coefficients;
        let m = Matrix3::new(l[0], l[1], l[2], l[4], l[5], l[6], l[8], l[9], l[10]);
        let mi = m.try_inverse()?;
        let c = self.centre()?;
        let mut d = mi * Vec3::new(pixel.x, pixel.y, 1.0);
        // Towards w > 0.
        if Vec3::new(l[8], l[9], l[10]).dot(&d) < 0.0 {
            d = -d;
        }
        Some((c, d.try_normalize(1e-300)?))
    }
}

impl Camera for CameraCalibration {
    fn project(&self, world: &Vec3) -> Option<(Vector2<Real>, Matrix2x3<Real>)> {
        match &self.model {
            CameraModel::OpenCv(c) => c.project(world),
            CameraModel::Dlt(c) => c.project(world),
        }
    }

    fn ray(&self, pixel: &Vector2<Real>) -> Option<(Vec3, Vec3)> {
        match &self.model {
            CameraModel::OpenCv(c) => c.ray(pixel),
            CameraModel::Dlt(c) => c.ray(pixel),
        }
    }
}

/// The camera seen from the model's world: `world_from_lab` takes the calibration's world
/// (the lab) into the model's world, so the returned camera projects model-world points.
pub fn camera_in_world(cal: &CameraCalibration, world_from_lab: &Iso3) -> Arc<dyn Camera> {
    let lab_from_world = world_from_lab.inverse();
    let r = *lab_from_world.rotation.to_rotation_matrix().matrix();
    let t = lab_from_world.translation.vector;
    match &cal.model {
        CameraModel::OpenCv(c) => {
            let mut c = c.clone();
            c.translation = c.rotation * t + c.translation;
            c.rotation *= r;
            Arc::new(c)
        }
        CameraModel::Dlt(d) => {
            // P' = P · [r t; 0 1], renormalised so that P'₃₄ = 1.
            let l = &d.coefficients;
            let p = nalgebra::Matrix3x4::new(
                l[0], l[1], l[2], l[3], l[4], l[5], l[6], l[7], l[8], l[9], l[10], 1.0,
            );
            let mut h = nalgebra::Matrix4::identity();
            h.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
            h.fixed_view_mut::<3, 1>(0, 3).copy_from(&t);
            let q = p * h;
            let s = q[(2, 3)];
            let mut out = [0.0; 11];
            for (k, v) in out.iter_mut().enumerate() {
                *v = q[(k / 4, k % 4)] / s;
            }
            Arc::new(DltCamera { coefficients: out })
        }
    }
}

/// The point nearest, in least squares, to a set of rays `(origin, unit direction)`; `None`
/// with fewer than two rays or (nearly) parallel ones.
pub fn triangulate(rays: &[(Vec3, Vec3)]) -> Option<Vec3> {
    if rays.len() < 2 {
        return None;
    }
    let mut a = Matrix3::zeros();
    let mut b = Vec3::zeros();
    for (o, d) in rays {
        let p = Matrix3::identity() - d * d.transpose();
        a += p;
        b += p * o;
    }
    let chol = a.cholesky()?;
    let (lo, hi) = a
        .symmetric_eigenvalues()
        .iter()
        .fold((Real::INFINITY, 0.0 as Real), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    (lo > 1e-6 * hi).then(|| chol.solve(&b))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera(distortion: LensDistortion) -> OpenCvCamera {
        OpenCvCamera {
            rotation: *nalgebra::Rotation3::from_euler_angles(0.1, -0.3, 0.2).matrix(),
            translation: Vec3::new(0.1, -0.2, 3.0),
            fx: 1680.0,
            fy: 1675.0,
            cx: 544.0,
            cy: 960.0,
            skew: 2.0,
            distortion,
        }
    }

    #[test]
    fn undistort_inverts_distort() {
        for d in [
            LensDistortion::RadialTangential {
                k1: -0.05,
                k2: 0.15,
                p1: 0.001,
                p2: -0.0007,
                k3: 0.01,
            },
            LensDistortion::Fisheye {
                k1: 0.02,
                k2: -0.01,
                k3: 0.003,
                k4: -0.001,
            },
        ] {
            for (x, y) in [(0.0, 0.0), (0.3, -0.2), (-0.5, 0.4), (1e-9, 0.0)] {
                let (p, _) = distort(&d, x, y);
                let q = undistort(&d, p.x, p.y);
                assert!(
                    (q - Vector2::new(x, y)).norm() < 1e-12,
                    "{d:?} {x} {y}: {q}"
                );
            }
        }
    }

    #[test]
    fn ray_passes_through_the_projected_point() {
        let c = camera(LensDistortion::RadialTangential {
            k1: -0.05,
            k2: 0.15,
            p1: 0.001,
            p2: -0.0007,
            k3: 0.0,
        });
        let x = Vec3::new(0.3, 0.9, 0.2);
        let (uv, _) = c.project(&x).unwrap();
        let (o, d) = c.ray(&uv).unwrap();
        let along = (x - o).dot(&d);
        assert!((o + d * along - x).norm() < 1e-9);
    }

    #[test]
    fn triangulation_of_exact_rays_is_exact() {
        let x = Vec3::new(0.2, 1.0, -0.3);
        let rays: Vec<(Vec3, Vec3)> = [
            Vec3::new(3.0, 1.0, 0.0),
            Vec3::new(0.0, 1.5, 3.0),
            Vec3::new(-2.0, 2.0, -2.0),
        ]
        .iter()
        .map(|o| (*o, (x - o).normalize()))
        .collect();
        assert!((triangulate(&rays).unwrap() - x).norm() < 1e-12);
        assert!(triangulate(&rays[..1]).is_none());
    }

    #[test]
    fn dlt_in_world_matches_the_lab_projection() {
        // A DLT built from a pinhole: P = K [R | t], normalised.
        let c = camera(LensDistortion::None);
        let k = Matrix3::new(c.fx, c.skew, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0);
        let mut p = nalgebra::Matrix3x4::zeros();
        p.fixed_view_mut::<3, 3>(0, 0).copy_from(&(k * c.rotation));
        p.fixed_view_mut::<3, 1>(0, 3)
            .copy_from(&(k * c.translation));
        p /= p[(2, 3)];
        let mut l = [0.0; 11];
        for (i, v) in l.iter_mut().enumerate() {
            *v = p[(i / 4, i % 4)];
        }
        let dlt = DltCamera { coefficients: l };
        let x = Vec3::new(0.3, 0.9, 0.2);
        assert!((dlt.project(&x).unwrap().0 - c.project(&x).unwrap().0).norm() < 1e-9);
        let wfl = crate::io::UpAxis::Z.world_from_lab();
        let cal = CameraCalibration {
            name: "a".into(),
            size: None,
            model: CameraModel::Dlt(dlt),
        };
        let cw = camera_in_world(&cal, &wfl);
        let xw = wfl * nalgebra::Point3::from(x);
        assert!((cw.project(&xw.coords).unwrap().0 - c.project(&x).unwrap().0).norm() < 1e-9);
    }
}
