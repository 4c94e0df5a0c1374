//! Kinematics oracles: the analytic marker Jacobian against central finite differences at
//! random configurations (one-sided next to helical knots), and FK identities.

use anatomik::kinematics::{FigureData, forward_kinematics, marker_jacobian};
use anatomik::model::builtin::derive::{Variant, model_file};
use anatomik::model::builtin::lumbopelvic::{LUMBAR_HIP_RATIO_EXTENSION, lumbopelvic_rhythm};
use anatomik::model::{Figure, Geometry, MotionKind};
use nalgebra::DMatrix;
use proptest::prelude::*;

/// A test figure that uses every motion kind and coupling law: free root, pitched screw,
/// translation, helical table (primary and coupled), linear, polynomial, natural and FMM
/// splines, constant.
pub const ALL_KINDS: &str = r#"
[figure]
name = "all-kinds"
[units]
angle = "deg"
length = "m"

[[link]]
name = "base"
[link.joint]
name = "root"
[[link.joint.coordinate]]
name = "tx"
quantity = "length"
[[link.joint.coordinate]]
name = "ty"
quantity = "length"
[[link.joint.coordinate]]
name = "tz"
quantity = "length"
[[link.joint.coordinate]]
name = "rx"
[[link.joint.coordinate]]
name = "ry"
[[link.joint.coordinate]]
name = "rz"
[[link.joint.motion]]
free = {}
coordinates = ["tx", "ty", "tz", "rx", "ry", "rz"]

[[link]]
name = "arm"
parent = "base"
[link.joint]
name = "screwy"
frame = { translation = [0.1, 0.2, -0.05], euler_xyz = [10, -20, 30] }
child_frame = { translation = [0.0, -0.3, 0.0] }
[[link.joint.coordinate]]
name = "a"
range = [-60, 60]
[[link.joint.coordinate]]
name = "slide"
quantity = "length"
range = [-0.1, 0.1]
[[link.joint.motion]]
rotation = { axis = [0.3, 0.9, 0.1], point = [0.02, 0.0, 0.01], pitch = 0.0004 }
coordinate = "a"
[[link.joint.motion]]
translation = { axis = [0, 0, 1] }
coordinate = "slide"
[[link.joint.motion]]
name = "a_poly"
rotation = { axis = [1, 0, 0] }
coordinate = "a"
coupling = { polynomial = [1.0, 0.2, -0.003, 1e-5] }
[[link.joint.motion]]
name = "slide_lin"
rotation = { axis = [0, 1, 0] }
coordinate = "slide"
coupling = { linear = [90.0, 2.0] }

[[link]]
name = "leg"
parent = "arm"
[link.joint]
name = "helix"
frame = { translation = [0.0, -0.4, 0.0] }
[[link.joint.coordinate]]
name = "h"
range = [0, 30]
[[link.joint.motion]]
helical = { knots = [0, 10, 20, 30], steps = [
  { axis = [0, 0.1, -1], point = [0.01, 0, 0], angle = 10.5, slide = 0.001 },
  { axis = [0.05, 0.05, -1], point = [0.012, 0.001, 0], angle = 10.2, slide = 0.0005 },
  { axis = [0.1, 0.0, -1], point = [0.013, 0.002, 0], angle = 10.0, slide = 0.0 },
] }
coordinate = "h"
[[link.joint.motion]]
name = "h_nat"
translation = { axis = [1, 0, 0] }
coordinate = "h"
coupling = { spline = { x = [0, 10, 20, 30], y = [0, 0.002, 0.003, 0.0035] } }
[[link.joint.motion]]
name = "h_fmm"
rotation = { axis = [0, 1, 0] }
coordinate = "h"
coupling = { spline = { x = [0, 7, 15, 22, 30], y = [0, 2, 3.5, 4, 4.2], kind = "fmm" } }
[[link.joint.motion]]
name = "h_const"
translation = { axis = [0, 1, 0] }
coordinate = "h"
coupling = { constant = 0.003 }

[[link]]
name = "foot"
parent = "leg"
[link.joint]
name = "coupled_helix"
frame = { translation = [0.0, -0.3, 0.0] }
[[link.joint.coordinate]]
name = "f"
range = [-20, 20]
[[link.joint.motion]]
name = "f_helical"
helical = { knots = [-10, 0, 10, 20], steps = [
  { axis = [0.2, 0, 1], point = [0, 0, 0], angle = 9.0 },
  { axis = [0.1, 0.1, 1], point = [0.001, 0, 0], angle = 11.0, slide = 0.0002 },
  { axis = [0.0, 0.2, 1], point = [0.002, 0, 0], angle = 10.0 },
] }
coordinate = "f"
coupling = { linear = [0.8, 1.0] }

[[marker]]
name = "m_base"
link = "base"
offset = [0.1, 0.05, 0.02]
[[marker]]
name = "m_arm"
link = "arm"
offset = [0.03, -0.1, 0.04]
[[marker]]
name = "m_leg"
link = "leg"
offset = [0.05, -0.2, -0.03]
[[marker]]
name = "m_foot"
link = "foot"
offset = [0.12, -0.02, 0.03]
"#;

/// Every figure the property tests cover.
pub fn figures() -> Vec<Figure> {
    let mut v = vec![Figure::from_toml_str(ALL_KINDS, "<all-kinds>").unwrap()];
    for variant in [
        Variant::Hinge,
        Variant::Anatomical,
        Variant::HingeLower,
        Variant::AnatomicalLower,
        Variant::AnatomicalCouplingKnee,
    ] {
        v.push(model_file(variant).build("<builtin>").unwrap().0);
    }
    // The whole body with the optional lumbopelvic rhythm (lumbar extension coupled to the
    // two hips).
    let lpr = lumbopelvic_rhythm(&model_file(Variant::Anatomical), LUMBAR_HIP_RATIO_EXTENSION);
    v.push(lpr.unwrap().build("<lumbopelvic>").unwrap().0);
    v
}

fn markers_at(fig: &Figure, data: &mut FigureData, q: &[f64]) -> Vec<f64> {
    forward_kinematics(fig, data, q);
    data.markers()
        .iter()
        .flat_map(|m| [m.x, m.y, m.z])
        .collect()
}

/// Knot values (SI) of every helical motion, mapped back to their coordinate where the driver
/// is the identity or linear.
fn knots_of(fig: &Figure) -> Vec<(usize, Vec<f64>)> {
    let mut out = Vec::new();
    for m in fig.motions() {
        if let MotionKind::Scalar {
            geometry: Geometry::Helical(t),
            driver,
        } = &m.kind
        {
            let c = driver.coordinates()[0].index();
            let knots = match driver {
                anatomik::model::Driver::Coordinate(_) => t.knots().to_vec(),
                anatomik::model::Driver::Coupled {
                    law: anatomik::model::CouplingLaw::Linear { slope, intercept },
                    ..
                } => t.knots().iter().map(|k| (k - intercept) / slope).collect(),
                _ => continue,
            };
            out.push((c, knots));
        }
    }
    out
}

/// Compares the analytic Jacobian with finite differences; near a knot of a helical motion the
/// difference is taken one-sided, on the side of the knot where `q` lies.
pub fn check_jacobian(fig: &Figure, q: &[f64]) -> Result<(), String> {
    let mut data = fig.data();
    forward_kinematics(fig, &mut data, q);
    let mut jac = DMatrix::zeros(3 * fig.markers().len(), fig.nq());
    marker_jacobian(fig, &data, &mut jac);
    let knots = knots_of(fig);
    let h = 1e-6;
    for c in 0..fig.nq() {
        let near: Vec<f64> = knots
            .iter()
            .filter(|(k, _)| *k == c)
            .flat_map(|(_, ks)| ks.iter().copied())
            .filter(|k| (q[c] - k).abs() < 3.0 * h)
            .collect();
        let mut qp = q.to_vec();
        let mut qm = q.to_vec();
        let (fd, kind): (Vec<f64>, &str) = if let Some(k) = near.first() {
            // One-sided, away from the knot: forward if at or above it, backward if below.
            if q[c] >= *k {
                qp[c] = q[c] + h;
                let a = markers_at(fig, &mut data, &qp);
                qp[c] = q[c] + 2.0 * h;
                let b = markers_at(fig, &mut data, &qp);
                let z = markers_at(fig, &mut data, q);
                (
                    (0..a.len())
                        .map(|i| (-3.0 * z[i] + 4.0 * a[i] - b[i]) / (2.0 * h))
                        .collect(),
                    "forward",
                )
            } else {
                qm[c] = q[c] - h;
                let a = markers_at(fig, &mut data, &qm);
                qm[c] = q[c] - 2.0 * h;
                let b = markers_at(fig, &mut data, &qm);
                let z = markers_at(fig, &mut data, q);
                (
                    (0..a.len())
                        .map(|i| (3.0 * z[i] - 4.0 * a[i] + b[i]) / (2.0 * h))
                        .collect(),
                    "backward",
                )
            }
        } else {
            qp[c] += h;
            qm[c] -= h;
            let a = markers_at(fig, &mut data, &qp);
            let b = markers_at(fig, &mut data, &qm);
            (
                (0..a.len()).map(|i| (a[i] - b[i]) / (2.0 * h)).collect(),
                "central",
            )
        };
        let col = jac.column(c);
        let scale = col
            .amax()
            .max(fd.iter().fold(0.0f64, |m, v| m.max(v.abs())))
            .max(1e-3);
        for (r, f) in fd.iter().enumerate() {
            let err = (col[r] - f).abs() / scale;
            if err > 1e-6 {
                return Err(format!(
                    "{}: d {}/d {} ({kind}): analytic {} vs numeric {} (relative error {err:.2e}) at q = {q:?}",
                    fig.name(),
                    fig.markers()[r / 3].name,
                    fig.coordinates()[c].name,
                    col[r],
                    f
                ));
            }
        }
    }
    Ok(())
}

/// A random configuration inside the ranges (unbounded coordinates: ±1 rad or ±1 m).
pub fn sample(fig: &Figure, u: &[f64]) -> Vec<f64> {
    fig.coordinates()
        .iter()
        .zip(u)
        .map(|(c, &t)| {
            let (lo, hi) = c.range;
            let (lo, hi) = (
                if lo.is_finite() { lo } else { -1.0 },
                if hi.is_finite() { hi } else { 1.0 },
            );
            let (lo, hi) = (lo.max(-3.0), hi.min(3.0));
            lo + t * (hi - lo)
        })
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, .. ProptestConfig::default() })]
    #[test]
    fn jacobian_matches_finite_differences(u in proptest::collection::vec(0.0f64..1.0, 64)) {
        for fig in figures() {
            let q = sample(&fig, &u);
            prop_assert!(check_jacobian(&fig, &q).is_ok(), "{}", check_jacobian(&fig, &q).unwrap_err());
        }
    }

    #[test]
    fn jacobian_next_to_knots_is_one_sided_correct(k in 0usize..25, side in prop_oneof![Just(-1.0), Just(0.0), Just(1.0)], u in proptest::collection::vec(0.0f64..1.0, 64)) {
        for fig in figures() {
            let mut q = sample(&fig, &u);
            for (c, knots) in knots_of(&fig) {
                let kn = knots[k % knots.len()];
                let (lo, hi) = fig.coordinates()[c].range;
                q[c] = (kn + side * 1e-6).clamp(lo, hi);
            }
            prop_assert!(check_jacobian(&fig, &q).is_ok(), "{}", check_jacobian(&fig, &q).unwrap_err());
        }
    }
}

#[test]
fn free_root_handles_large_rotations_without_gimbal_lock() {
    // Rotation vectors near π and pelvis rotations of ±90° about every axis.
    let fig = Figure::builtin("anatomical").unwrap();
    let rx = fig.coordinate_id("pelvis_rx").unwrap().index();
    for r in [
        [1.57, 0.0, 0.0],
        [0.0, 1.57, 0.0],
        [0.0, 0.0, 1.57],
        [3.0, 0.5, -0.2],
        [1e-9, 0.0, 0.0],
    ] {
        let mut q: Vec<f64> = fig.default_q().iter().copied().collect();
        q[rx..rx + 3].copy_from_slice(&r);
        check_jacobian(&fig, &q).unwrap();
    }
}

#[test]
fn hinge_and_anatomical_agree_at_the_neutral_pose_except_through_axes() {
    // Same links, centres and markers: at q = default every marker coincides.
    // The lower-body pair; the whole body's girdle rests differently (tests/whole_body.rs).
    let a = Figure::builtin("anatomical-lower").unwrap();
    let h = Figure::builtin("hinge-lower").unwrap();
    let (mut da, mut dh) = (a.data(), h.data());
    forward_kinematics(&a, &mut da, a.default_q().as_slice());
    forward_kinematics(&h, &mut dh, h.default_q().as_slice());
    assert_eq!(a.markers().len(), h.markers().len());
    for (ma, mh) in da.markers().iter().zip(dh.markers()) {
        assert!((ma - mh).norm() < 1e-12);
    }
}

/// The shoulder's rotation-vector coordinates of one side set to `r`.
fn with_shoulder(fig: &Figure, side: &str, r: [f64; 3]) -> Vec<f64> {
    let mut q: Vec<f64> = fig.default_q().iter().copied().collect();
    let i = fig
        .coordinate_id(&format!("shoulder_rx_{side}"))
        .unwrap()
        .index();
    q[i..i + 3].copy_from_slice(&r);
    q
}

#[test]
fn elevation_driven_girdle_jacobian_is_exact_from_the_hanging_arm_to_overhead() {
    // The girdle follows the humeral elevation (a cone coordinate at the hanging arm and
    // overhead): hanging, 1e-5 rad and 1e-3 rad off it, the setting phase, the linear part,
    // and within 1e-4 rad of 180°.
    let fig = Figure::builtin("anatomical").unwrap();
    for side in ["r", "l"] {
        for r in [
            [0.0, 0.0, 0.0],
            [1e-5, 0.0, -1e-5],
            [0.0, 1e-3, 1e-3],
            [-0.3, 0.2, 0.1],
            [-1.2, 0.4, -0.6],
            [0.5, -1.0, 2.0],
            [-(std::f64::consts::PI - 1e-4), 0.0, 0.0],
        ] {
            check_jacobian(&fig, &with_shoulder(&fig, side, r)).unwrap();
        }
    }
}

#[test]
fn the_girdle_moves_the_acromion_marker_so_the_jacobian_check_can_fail() {
    // A mutation guard: if the elevation gradient were dropped, the shoulder columns of RSHO
    // would be zero while the finite differences are not (the checks above would fail).
    let fig = Figure::builtin("anatomical").unwrap();
    let q = with_shoulder(&fig, "r", [-1.2, 0.4, -0.6]);
    let mut data = fig.data();
    forward_kinematics(&fig, &mut data, &q);
    let mut jac = DMatrix::zeros(3 * fig.markers().len(), fig.nq());
    marker_jacobian(&fig, &data, &mut jac);
    let k = fig.marker_id("RSHO").unwrap().index();
    let c = fig.coordinate_id("shoulder_rx_r").unwrap().index();
    let col = jac.view((3 * k, c), (3, 3));
    // Tens of millimetres per radian: the acromion rides on the scapula.
    assert!(col.norm() > 0.02, "{col}");
    // The hinge's acromion does not move with its shoulder.
    let h = Figure::builtin("hinge").unwrap();
    let mut dh = h.data();
    let mut qh: Vec<f64> = h.default_q().iter().copied().collect();
    qh[h.coordinate_id("shoulder_adduction_r").unwrap().index()] = -1.2;
    forward_kinematics(&h, &mut dh, &qh);
    let mut jh = DMatrix::zeros(3 * h.markers().len(), h.nq());
    marker_jacobian(&h, &dh, &mut jh);
    let k = h.marker_id("RSHO").unwrap().index();
    let c = h.coordinate_id("shoulder_flexion_r").unwrap().index();
    assert!(jh.view((3 * k, c), (3, 3)).norm() < 1e-15);
}

/// A figure whose girdle-like link follows a spherical joint's elevation with a law that is
/// *not* flat at zero (a cone: its Jacobian is exact away from zero elevation).
const ELEVATION: &str = r#"
[figure]
name = "elevation"
[[link]]
name = "base"
[link.joint]
name = "root"
[[link]]
name = "girdle"
parent = "base"
[link.joint]
name = "girdle"
frame = { translation = [0.0, 0.4, 0.1] }
[[link.joint.motion]]
name = "girdle_up"
rotation = { axis = [-1, 0, 0.2], point = [0.0, 0.0, -0.05] }
elevation = { motion = "ball", axis = [0, -1, 0] }
coupling = { linear = [0.4, 5.0] }
[[link.joint.motion]]
name = "girdle_undo"
rotation = { axis = [-1, 0, 0.2], point = [0.0, 0.0, -0.05] }
elevation = { motion = "ball", axis = [0, -1, 0] }
coupling = { polynomial = [-5.0, -0.4] }
hidden = true
[[link]]
name = "arm"
parent = "girdle"
[link.joint]
name = "ball"
frame = { translation = [0.0, -0.03, 0.02] }
[[link.joint.coordinate]]
name = "bx"
[[link.joint.coordinate]]
name = "by"
[[link.joint.coordinate]]
name = "bz"
[[link.joint.motion]]
name = "ball"
spherical = {}
coordinates = ["bx", "by", "bz"]
[[marker]]
name = "tip"
link = "arm"
offset = [0.02, -0.3, 0.01]
[[marker]]
name = "top"
link = "girdle"
offset = [0.0, 0.02, 0.0]
"#;

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, .. ProptestConfig::default() })]
    #[test]
    fn elevation_driver_jacobian_matches_finite_differences(r in proptest::collection::vec(-2.5f64..2.5, 3)) {
        let fig = Figure::from_toml_str(ELEVATION, "<elevation>").unwrap();
        let mut data = fig.data();
        forward_kinematics(&fig, &mut data, &r);
        // Away from the cone points (zero and 180°), where the law's slope is not zero.
        let e = data.elevations()[0].0;
        prop_assume!(e > 1e-3 && e < std::f64::consts::PI - 1e-3);
        prop_assert!(check_jacobian(&fig, &r).is_ok(), "{}", check_jacobian(&fig, &r).unwrap_err());
        // The hidden motion undoes the girdle's rotation, so that it is not reported.
        let sec = anatomik::kinematics::secondary_values(&fig, &data);
        prop_assert_eq!(sec.len(), 1);
        prop_assert!((sec[0].value - (5.0f64.to_radians() + 0.4 * e)).abs() < 1e-12);
    }
}
