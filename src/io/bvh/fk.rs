//! BVH forward kinematics (docs/formats.md § BVH): local = `T(t) · R_c1 · R_c2 · R_c3`, world =
//! parent world × local.

use nalgebra::{Translation3, UnitQuaternion, Vector3};

use super::{EndSite, Joint, Skeleton};
use crate::math::{DEG, Iso3, Real, Vec3};

/// The rotation of `joint` in a frame: the product of its rotation channels in the listed
/// order (intrinsic, column vectors), from degrees.
///
/// ```
/// use anatomik::io::bvh::{rotation_of, Channel, Joint};
/// use anatomik::math::Vec3;
/// let j = Joint { name: "J".into(), parent: None, offset: Vec3::zeros(),
///     channels: vec![Channel::Zrotation, Channel::Xrotation], first_channel: 0, line: 0 };
/// let r = rotation_of(&j, &[90.0, 90.0]);
/// // Rz(90°)·Rx(90°) takes X to Y (Rx(90°)·Rz(90°) would take it to Z).
/// assert!((r * Vec3::x() - Vec3::y()).norm() < 1e-12);
/// ```
pub fn rotation_of(joint: &Joint, frame: &[Real]) -> UnitQuaternion<Real> {
    let mut r = UnitQuaternion::identity();
    for (k, c) in joint.channels.iter().enumerate() {
        if !c.is_rotation() {
            continue;
        }
        let a = frame.get(joint.first_channel + k).copied().unwrap_or(0.0) * DEG;
        let axis = match c.axis() {
            0 => Vector3::x_axis(),
            1 => Vector3::y_axis(),
            _ => Vector3::z_axis(),
        };
        r *= UnitQuaternion::from_axis_angle(&axis, a);
    }
    r
}

/// The local transform of `joint` in a frame: translation by its position channels where it
/// has them (they replace the `OFFSET` components), by `OFFSET` elsewhere; then its rotation.
pub fn local_transform(joint: &Joint, frame: &[Real]) -> Iso3 {
    let mut t = joint.offset;
    for (k, c) in joint.channels.iter().enumerate() {
        if !c.is_rotation() {
            t[c.axis()] = frame
                .get(joint.first_channel + k)
                .copied()
                .unwrap_or(t[c.axis()]);
        }
    }
    Iso3::from_parts(Translation3::from(t), rotation_of(joint, frame))
}

/// World transforms of every joint in one frame (`frame`: its channel values), in
/// `world[joint]` (resized). Joint positions are `world[j].translation`, in the file's unit.
pub fn forward_kinematics(skeleton: &Skeleton, frame: &[Real], world: &mut Vec<Iso3>) {
    world.clear();
    for j in &skeleton.joints {
        let local = local_transform(j, frame);
        let w = match j.parent {
            Some(p) => world[p] * local,
            None => local,
        };
        world.push(w);
    }
}

/// The world position of an End Site, from the joints' world transforms.
pub fn end_site_position(world: &[Iso3], end: &EndSite) -> Vec3 {
    world[end.parent].transform_point(&end.offset.into()).coords
}
