//! Reported (not solved) quantities: secondary motion values and joint-coordinate-system
//! readouts.

use super::FigureData;
use crate::math::{Axis, Iso3, Mat3, Real};
use crate::model::{Figure, LinkId, MotionKind, Quantity, Readout};

/// One reported secondary quantity.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SecondaryValue {
    /// Name (a coupled motion's name or a readout's name).
    pub name: String,
    /// Value in radians or metres.
    pub value: Real,
    /// Angle or length.
    pub quantity: Quantity,
}

/// Cardan angles of `r` about the orthonormal axes `a` (body-fixed, in order):
/// `r = Rot(a1, α) · Rot(a2, β) · Rot(a3, γ)`.
pub fn cardan_angles(r: &Mat3, a: &[Axis; 3]) -> [Real; 3] {
    let a1 = a[0].into_inner();
    let a2 = a[1].into_inner();
    let n = a1.cross(&a2);
    let sign3 = if n.dot(&a[2]) >= 0.0 { 1.0 } else { -1.0 };
    let p = Mat3::from_rows(&[a1.transpose(), a2.transpose(), n.transpose()]);
    let m = p * r * p.transpose();
    // m = Rx(α) Ry(β) Rz(γ'): m02 = sin β, m12 = −sin α cos β, m22 = cos α cos β,
    // m01 = −cos β sin γ', m00 = cos β cos γ'.
    let beta = m[(0, 2)].clamp(-1.0, 1.0).asin();
    let alpha = (-m[(1, 2)]).atan2(m[(2, 2)]);
    let gamma = (-m[(0, 1)]).atan2(m[(0, 0)]);
    [alpha, beta, sign3 * gamma]
}

/// The readout values of one joint motion transform.
fn readout_values(r: &Readout, m: &Iso3, out: &mut Vec<SecondaryValue>) {
    let angles = cardan_angles(m.rotation.to_rotation_matrix().matrix(), &r.rotation_axes);
    for (name, value) in r.rotation_names.iter().zip(angles) {
        out.push(SecondaryValue {
            name: name.clone(),
            value,
            quantity: Quantity::Angle,
        });
    }
    for (name, axis) in &r.translations {
        out.push(SecondaryValue {
            name: name.clone(),
            value: axis.dot(&m.translation.vector),
            quantity: Quantity::Length,
        });
    }
    if let Some((name, axis)) = &r.elevation {
        out.push(SecondaryValue {
            name: name.clone(),
            value: elevation_angle(m, axis),
            quantity: Quantity::Angle,
        });
    }
}

/// The angle through which the rotation of `m` tilts `axis`.
fn elevation_angle(m: &Iso3, axis: &Axis) -> Real {
    let b = m.rotation * axis.into_inner();
    b.cross(axis).norm().atan2(b.dot(axis))
}

/// The transform a joint's readout decomposes: the joint's motion, or the link relative to
/// the readout's reference link.
fn readout_transform(r: &Readout, data: &FigureData, link: LinkId) -> Iso3 {
    match r.relative_to {
        None => *data.joint_motion(link),
        Some(reference) => data
            .world_from_link(reference)
            .inv_mul(&data.world_from_link(link)),
    }
}

/// The readouts of every joint that declares one (after forward kinematics).
pub fn joint_readouts(fig: &Figure, data: &FigureData) -> Vec<SecondaryValue> {
    let mut out = Vec::new();
    for (l, j) in fig.joints().iter().enumerate() {
        if let Some(r) = &j.readout {
            readout_values(r, &readout_transform(r, data, LinkId(l as u32)), &mut out);
        }
    }
    out
}

/// Whether coupled coordinate `k` is reported by a motion of the same name (a motion the
/// coordinate drives directly, named after it), so not again.
fn reported_by_motion(fig: &Figure, k: usize) -> bool {
    fig.motion_id(&fig.dependents()[k].name).is_ok()
}

/// The values of [`secondary_values`] without names, into a reused buffer.
pub fn secondary_values_into(fig: &Figure, data: &FigureData, out: &mut Vec<Real>) {
    out.clear();
    for (k, v) in data.dependent_values.iter().enumerate() {
        if !reported_by_motion(fig, k) {
            out.push(*v);
        }
    }
    for (l, j) in fig.joints().iter().enumerate() {
        for (k, m) in fig.joint_motions(LinkId(l as u32)).iter().enumerate() {
            if m.is_reported_secondary() {
                out.push(data.motion_values[j.motions.start as usize + k]);
            }
        }
        if let Some(r) = &j.readout {
            let m = &readout_transform(r, data, LinkId(l as u32));
            let angles = cardan_angles(m.rotation.to_rotation_matrix().matrix(), &r.rotation_axes);
            out.extend(angles);
            out.extend(
                r.translations
                    .iter()
                    .map(|(_, a)| a.dot(&m.translation.vector)),
            );
            if let Some((_, axis)) = &r.elevation {
                out.push(elevation_angle(m, axis));
            }
        }
    }
}

/// Every secondary quantity (after forward kinematics): each coupled coordinate
/// ([`Figure::dependents`]), then in model order each coupled (or elevation-driven) motion's
/// value except the hidden ones, and each joint readout. A coupled coordinate that drives a
/// motion named after it is reported once, as that motion.
pub fn secondary_values(fig: &Figure, data: &FigureData) -> Vec<SecondaryValue> {
    let mut out = Vec::new();
    for (k, d) in fig.dependents().iter().enumerate() {
        if !reported_by_motion(fig, k) {
            out.push(SecondaryValue {
                name: d.name.clone(),
                value: data.dependent_values[k],
                quantity: d.quantity,
            });
        }
    }
    for (l, j) in fig.joints().iter().enumerate() {
        for (k, m) in fig.joint_motions(LinkId(l as u32)).iter().enumerate() {
            if m.is_reported_secondary() {
                let quantity = match &m.kind {
                    MotionKind::Scalar {
                        geometry: crate::model::Geometry::Translation(_),
                        ..
                    } => Quantity::Length,
                    _ => Quantity::Angle,
                };
                let value = data.motion_values[j.motions.start as usize + k];
                out.push(SecondaryValue {
                    name: m.name.clone(),
                    value,
                    quantity,
                });
            }
        }
        if let Some(r) = &j.readout {
            readout_values(r, &readout_transform(r, data, LinkId(l as u32)), &mut out);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Vec3;
    use approx::assert_relative_eq;
    use nalgebra::{Unit, UnitQuaternion};

    #[test]
    fn cardan_round_trip_with_improper_axis_order() {
        // The knee's order: flexion about −Z, adduction about X, rotation about Y.
        let axes = [Vec3::new(0.0, 0.0, -1.0), Vec3::x(), Vec3::y()].map(Unit::new_unchecked);
        let angles = [0.9, 0.05, 0.25];
        let r = UnitQuaternion::from_axis_angle(&axes[0], angles[0])
            * UnitQuaternion::from_axis_angle(&axes[1], angles[1])
            * UnitQuaternion::from_axis_angle(&axes[2], angles[2]);
        let got = cardan_angles(r.to_rotation_matrix().matrix(), &axes);
        for k in 0..3 {
            assert_relative_eq!(got[k], angles[k], epsilon = 1e-12);
        }
    }
}
