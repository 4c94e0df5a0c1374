//! The solved figure as a BVH motion: one BVH joint per link, its frame the link's frame.

use crate::ik::TrialSolution;
use crate::io::LengthUnit;
use crate::io::bvh::{Bvh, Channel, EndSite, Joint, Skeleton};
use crate::kinematics::forward_kinematics;
use crate::math::{Iso3, Mat3, Real, Vec3};
use crate::model::{Figure, Geometry, LinkId, MotionKind};

/// Options of [`figure_bvh`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FigureBvhOptions {
    /// The unit of the written file (default centimetres, the common BVH unit).
    pub unit: LengthUnit,
}

impl Default for FigureBvhOptions {
    fn default() -> Self {
        FigureBvhOptions {
            unit: LengthUnit::Cm,
        }
    }
}

/// Whether the joint that carries `link` can move the link's origin in its parent: it has a
/// translation, a helical table, a rotation with a pitch or about an axis that misses the
/// joint origin, or a child frame offset from the joint frame. Such joints get position
/// channels in [`figure_bvh`] (the knee's rolling and sliding, the helical translation).
///
/// ```
/// use anatomik::ik::joint_translates;
/// let fig = anatomik::model::Figure::builtin("anatomical").unwrap();
/// assert!(joint_translates(&fig, fig.link_id("tibia_r").unwrap()));  // helical knee
/// assert!(!joint_translates(&fig, fig.link_id("femur_r").unwrap())); // ball hip
/// ```
pub fn joint_translates(fig: &Figure, link: LinkId) -> bool {
    let joint = &fig.joints()[link.index()];
    let mut rotates = false;
    for m in fig.joint_motions(link) {
        match &m.kind {
            MotionKind::Scalar { geometry, .. } => match geometry {
                Geometry::Translation(_) | Geometry::Helical(_) => return true,
                Geometry::Rotation(s) => {
                    if s.pitch != 0.0 || s.point.cross(&s.axis).norm() > 1e-12 {
                        return true;
                    }
                    rotates = true;
                }
            },
            MotionKind::Spherical { .. } => rotates = true,
        }
    }
    rotates && joint.joint_from_child.translation.vector.norm() > 1e-12
}

/// `R = Rz(a) · Rx(b) · Ry(c)`: `(a, b, c)` in radians; at gimbal lock (`cos b = 0`) `c = 0`.
fn euler_zxy(r: &Mat3) -> [Real; 3] {
    let b = r[(2, 1)].clamp(-1.0, 1.0).asin();
    let cb = b.cos();
    if cb > 1e-9 {
        [
            (-r[(0, 1)]).atan2(r[(1, 1)]),
            b,
            (-r[(2, 0)]).atan2(r[(2, 2)]),
        ]
    } else {
        [r[(1, 0)].atan2(r[(0, 0)]), b, 0.0]
    }
}

/// Of the two ZXY triples of a rotation, each angle moved by whole turns, the one nearest
/// `prev` (so that the curves do not jump by 360° or flip between the two branches).
fn nearest_zxy(r: &Mat3, prev: Option<[Real; 3]>) -> [Real; 3] {
    use std::f64::consts::{PI, TAU};
    let e = euler_zxy(r);
    let Some(p) = prev else { return e };
    let near = |v: Real, to: Real| v + ((to - v) / TAU).round() * TAU;
    let cands = [e, [e[0] + PI, PI - e[1], e[2] + PI]];
    let mut best = e;
    let mut best_d = Real::INFINITY;
    for c in cands {
        let c = [near(c[0], p[0]), near(c[1], p[1]), near(c[2], p[2])];
        let d = (0..3).map(|k| (c[k] - p[k]).powi(2)).sum::<Real>();
        if d < best_d {
            best_d = d;
            best = c;
        }
    }
    best
}

/// The solved figure as BVH: one joint per link (named after it, parents first), whose frame is
/// the link's frame; the root with six channels, joints that translate
/// ([`joint_translates`]) with six, the others with three rotations in Z X Y order. OFFSETs
/// are the links' origins in their parents at the default pose; each link without children
/// gets an End Site at its farthest marker (the toe tip), or at its origin. Unsolved frames
/// hold the nearest solved frame's pose (listed in the returned notes). Lengths in
/// `options.unit`, angles in degrees; the frame time is the caller's.
///
/// # Errors
/// A message when no frame is solved or the solution does not fit the figure.
pub fn figure_bvh(
    fig: &Figure,
    sol: &TrialSolution,
    frame_time: Real,
    options: &FigureBvhOptions,
) -> Result<(Bvh, Vec<String>), String> {
    let per_unit = 1.0 / options.unit.to_metres();
    let nl = fig.links().len();
    let nq = fig.nq();
    if sol.q.iter().any(|q| q.len() != nq) {
        return Err(format!(
            "the solution has rows of another length than the figure's {nq} coordinates"
        ));
    }
    let solved: Vec<bool> = sol
        .q
        .iter()
        .map(|q| q.iter().all(|v| v.is_finite()))
        .collect();
    if !solved.iter().any(|&s| s) {
        return Err("no frame is solved".into());
    }
    // Rest offsets: the links' origins in their parents at the default pose.
    let mut data = fig.data();
    forward_kinematics(fig, &mut data, fig.default_q().as_slice());
    let local_of = |data: &crate::kinematics::FigureData, l: usize| -> Iso3 {
        let w = data.world_from_link(LinkId(l as u32));
        match fig.links()[l].parent {
            Some(p) => data.world_from_link(p).inverse() * w,
            None => w,
        }
    };
    let mut joints = Vec::with_capacity(nl);
    let mut first = 0;
    for l in 0..nl {
        let link = &fig.links()[l];
        let six = link.parent.is_none() || joint_translates(fig, LinkId(l as u32));
        let channels = if six {
            vec![
                Channel::Xposition,
                Channel::Yposition,
                Channel::Zposition,
                Channel::Zrotation,
                Channel::Xrotation,
                Channel::Yrotation,
            ]
        } else {
            vec![Channel::Zrotation, Channel::Xrotation, Channel::Yrotation]
        };
        let offset = local_of(&data, l).translation.vector * per_unit;
        joints.push(Joint {
            name: link.name.clone(),
            parent: link.parent.map(|p| p.index()),
            offset,
            first_channel: first,
            channels,
            line: 0,
        });
        first += joints[l].channels.len();
    }
    let mut end_sites = Vec::new();
    for l in 0..nl {
        if fig
            .links()
            .iter()
            .any(|x| x.parent == Some(LinkId(l as u32)))
        {
            continue;
        }
        let tip = fig
            .markers()
            .iter()
            .filter(|m| m.link.index() == l)
            .map(|m| m.offset)
            .max_by(|a, b| a.norm().total_cmp(&b.norm()))
            .unwrap_or_else(Vec3::zeros);
        end_sites.push(EndSite {
            parent: l,
            offset: tip * per_unit,
            line: 0,
        });
    }
    let skeleton = Skeleton { joints, end_sites };
    let per = skeleton.num_channels();
    let frames = sol.q.len();
    let mut values = Vec::with_capacity(per * frames);
    let mut prev: Vec<Option<[Real; 3]>> = vec![None; nl];
    let mut held = Vec::new();
    let first_solved = solved.iter().position(|&s| s).expect("checked");
    let mut last_solved = first_solved;
    for (f, &ok) in solved.iter().enumerate() {
        let src = if ok {
            last_solved = f;
            f
        } else {
            held.push(f);
            if f < first_solved {
                first_solved
            } else {
                last_solved
            }
        };
        forward_kinematics(fig, &mut data, &sol.q[src]);
        for (l, last) in prev.iter_mut().enumerate() {
            let local = local_of(&data, l);
            let j = &skeleton.joints[l];
            if j.channels.len() == 6 {
                let t = local.translation.vector * per_unit;
                values.extend_from_slice(&[t.x, t.y, t.z]);
            }
            let e = nearest_zxy(local.rotation.to_rotation_matrix().matrix(), *last);
            *last = Some(e);
            values.extend(e.iter().map(|a| a.to_degrees()));
        }
    }
    let mut notes = Vec::new();
    if !held.is_empty() {
        notes.push(format!(
            "{} unsolved frame(s) hold the nearest solved pose in the BVH (first: frame {})",
            held.len(),
            held[0]
        ));
    }
    Ok((
        Bvh {
            skeleton,
            frame_time,
            frames,
            values,
        },
        notes,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};

    fn zxy(a: Real, b: Real, c: Real) -> Mat3 {
        (UnitQuaternion::from_axis_angle(&Vector3::z_axis(), a)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), b)
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), c))
        .to_rotation_matrix()
        .into_inner()
    }

    #[test]
    fn zxy_angles_rebuild_the_rotation_also_at_gimbal_lock() {
        let h = std::f64::consts::FRAC_PI_2;
        for (a, b, c) in [
            (0.3, -0.2, 1.1),
            (-2.9, 1.2, 3.0),
            (0.7, h, -0.4),
            (0.7, -h, 2.0),
            (3.1, h - 1e-4, -3.1),
        ] {
            let r = zxy(a, b, c);
            let e = euler_zxy(&r);
            assert!(
                (zxy(e[0], e[1], e[2]) - r).amax() < 1e-9,
                "{a} {b} {c}: {e:?}"
            );
            // The branch nearest a previous frame is the same rotation, within a turn of it.
            let prev = [e[0] + 6.0, 3.0 - e[1], e[2] - 6.0];
            let n = nearest_zxy(&r, Some(prev));
            assert!((zxy(n[0], n[1], n[2]) - r).amax() < 1e-9);
            assert!((0..3).all(|k| (n[k] - prev[k]).abs() <= std::f64::consts::PI + 1e-9));
        }
    }
}
