//! Joint angles in the conventions gait labs read: the pelvis in the walking-direction
//! (progression) frame, and Vicon's model-output points (`LHipAngles`, `LKneeAngles`, …) for
//! the C3D write-back.
//!
//! **Pelvis angles.** The pelvis link's orientation `R` in a reference frame `P` (the model's
//! world, or the progression frame: world Y up, X along the walking direction) is decomposed
//! as body-fixed Cardan angles `Pᵀ R = Rz(tilt) · Rx(list) · Ry(rotation)`, the order and axes
//! of OpenSim's gait models (`pelvis_tilt` about Z, `pelvis_list` about X, `pelvis_rotation`
//! about Y), so that in a world-aligned walk they equal those coordinates. The walking
//! direction is the pelvis' horizontal displacement over the solved frames when it exceeds
//! 0.3 m, else the mean horizontal direction of the pelvis' X axis (a treadmill or a static
//! trial), as Plug-in Gait decides its progression axis.
//!
//! **Vicon points** (degrees; X, Y, Z = sagittal, frontal, transverse, Vicon's axis order):
//!
//! | point | X | Y | Z |
//! |---|---|---|---|
//! | `{L,R}PelvisAngles` | anterior tilt = −tilt | obliquity, the side up: ±list (L +, R −) | rotation, the side forward: ∓rotation (L −, R +) |
//! | `{L,R}HipAngles` | `hip_flexion` | `hip_adduction` | `hip_rotation` (internal +) |
//! | `{L,R}KneeAngles` | knee flexion (`knee_flexion`, or `knee_angle` with its sign: negative in gait2354/2392, whose ranges are negative) | `knee_adduction` (varus +) | `knee_rotation` (internal +) |
//! | `{L,R}AnkleAngles` | `ankle_angle` (dorsiflexion +) | 0 | 0 |
//!
//! A component the model does not have is 0 (a hinge knee has no adduction); a frame that is
//! not solved is missing. The signs follow the clinical conventions of the built-in models
//! (docs/conventions.md), which are Vicon's; the sagittal curves and the pelvis rotation are
//! checked against the Plug-in Gait angles Vicon Nexus stored in `btk_PiG_Motion3_FF.c3d`
//! (`tests/regression/issue_0016_angles.rs`). Plug-in Gait's ankle Y and Z come from its foot
//! segment, which anatomik's ankle has no counterpart for: they are written as 0.

use serde::Serialize;

use crate::ik::{FrameStatus, TrialSolution};
use crate::kinematics::{cardan_angles, forward_kinematics};
use crate::math::{Mat3, Real, Vec3};
use crate::model::{Figure, Quantity};

/// Which frame the pelvis angles are expressed in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PelvisFrame {
    /// The model's world (Y up).
    #[default]
    World,
    /// The walking direction (Plug-in Gait's progression frame).
    Progression,
}

/// Pelvis tilt, list and rotation per solved frame (radians; NaN where unsolved).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PelvisAngles {
    /// The frame they are expressed in.
    pub frame: PelvisFrame,
    /// The walking direction's heading: the angle (rad) from the world X axis to the
    /// progression frame's X axis about world Y (0 in the world frame).
    pub heading: Real,
    /// What decided the heading: `"pelvis travel"` or `"pelvis orientation"`, or `"world"`.
    pub heading_from: &'static str,
    /// `[tilt, list, rotation]` per frame of the solution.
    pub values: Vec<[Real; 3]>,
}

/// The pelvis angles of a solution (see the module documentation); `None` when the figure has
/// no link named `pelvis`.
pub fn pelvis_angles(
    fig: &Figure,
    sol: &TrialSolution,
    frame: PelvisFrame,
) -> Option<PelvisAngles> {
    let pelvis = fig.link_id("pelvis").ok()?;
    let mut data = fig.data();
    let mut poses = Vec::with_capacity(sol.frames.len());
    for (f, q) in sol.frames.iter().zip(&sol.q) {
        if f.status == FrameStatus::Solved && q.len() == fig.nq() {
            forward_kinematics(fig, &mut data, q);
            let x = data.world_from_link(pelvis);
            poses.push(Some((
                x.translation.vector,
                *x.rotation.to_rotation_matrix().matrix(),
            )));
        } else {
            poses.push(None);
        }
    }
    let (heading, heading_from) = match frame {
        PelvisFrame::World => (0.0, "world"),
        PelvisFrame::Progression => {
            let solved: Vec<&(Vec3, Mat3)> = poses.iter().flatten().collect();
            let travel = match (solved.first(), solved.last()) {
                (Some(a), Some(b)) => Vec3::new(b.0.x - a.0.x, 0.0, b.0.z - a.0.z),
                _ => Vec3::zeros(),
            };
            if travel.norm() >= 0.3 {
                ((-travel.z).atan2(travel.x), "pelvis travel")
            } else {
                let mean: Vec3 = solved.iter().map(|p| p.1.column(0).into_owned()).sum();
                ((-mean.z).atan2(mean.x), "pelvis orientation")
            }
        }
    };
    // P = Ry(heading): X' = (cos h, 0, −sin h).
    let p = nalgebra::Rotation3::from_axis_angle(&Vec3::y_axis(), heading);
    let axes = [Vec3::z_axis(), Vec3::x_axis(), Vec3::y_axis()];
    let values = poses
        .iter()
        .map(|pose| match pose {
            Some((_, r)) => cardan_angles(&(p.matrix().transpose() * r), &axes),
            None => [Real::NAN; 3],
        })
        .collect();
    Some(PelvisAngles {
        frame,
        heading,
        heading_from,
        values,
    })
}

/// The columns that may give one component, with the sign each takes (the first present wins).
type Alternatives = Vec<(String, Real)>;

/// One Vicon-style angle point: `[X, Y, Z]` in degrees per frame of the solution (NaN where
/// unsolved).
#[derive(Clone, Debug, PartialEq)]
pub struct AnglePoint {
    /// `LHipAngles`, …
    pub label: String,
    /// Which values make up X, Y and Z.
    pub description: String,
    /// Per frame.
    pub values: Vec<[Real; 3]>,
}

/// The Vicon angle points the figure's coordinates and secondary values give (see the module
/// documentation); a joint whose flexion the model lacks is left out.
pub fn vicon_angles(
    fig: &Figure,
    sol: &TrialSolution,
    pelvis: Option<&PelvisAngles>,
) -> Vec<AnglePoint> {
    let n = sol.frames.len();
    let solved: Vec<bool> = sol
        .frames
        .iter()
        .map(|f| f.status == FrameStatus::Solved)
        .collect();
    // A column (degrees) of a primary coordinate or a secondary value, with a sign.
    let column = |name: &str, sign: Real| -> Option<Vec<Real>> {
        if let Some(c) = sol.coordinates.iter().position(|c| c == name) {
            if sol.quantities.get(c) != Some(&Quantity::Angle) {
                return None;
            }
            return Some((0..n).map(|f| sign * sol.q[f][c].to_degrees()).collect());
        }
        let k = sol.secondary_names.iter().position(|c| c == name)?;
        (sol.secondary_quantities.get(k) == Some(&Quantity::Angle)).then(|| {
            (0..n)
                .map(|f| sign * sol.secondary[f][k].to_degrees())
                .collect()
        })
    };
    let knee_sign = |name: &str| -> Real {
        // gait2354/2392 knees flex negative: their ranges lie below zero.
        match fig.coordinate_id(name) {
            Ok(c) => {
                let (lo, hi) = fig.coordinates()[c.index()].range;
                if hi.is_finite() && lo.is_finite() && hi.abs() < lo.abs() {
                    -1.0
                } else {
                    1.0
                }
            }
            Err(_) => 1.0,
        }
    };
    let mut out = Vec::new();
    for (side, s) in [("L", "l"), ("R", "r")] {
        if let Some(p) = pelvis {
            let (ys, zs) = if side == "L" {
                (1.0, -1.0)
            } else {
                (-1.0, 1.0)
            };
            out.push(AnglePoint {
                label: format!("{side}PelvisAngles"),
                description: format!(
                    "anatomik: anterior tilt, obliquity ({side} up), rotation ({side} forward) in the {} frame (deg)",
                    match p.frame {
                        PelvisFrame::World => "world",
                        PelvisFrame::Progression => "progression",
                    }
                ),
                values: p
                    .values
                    .iter()
                    .map(|v| [-v[0].to_degrees(), ys * v[1].to_degrees(), zs * v[2].to_degrees()])
                    .collect(),
            });
        }
        let joints: [(&str, [Alternatives; 3], &str); 3] = [
            (
                "Hip",
                [
                    vec![(format!("hip_flexion_{s}"), 1.0)],
                    vec![(format!("hip_adduction_{s}"), 1.0)],
                    vec![(format!("hip_rotation_{s}"), 1.0)],
                ],
                "flexion, adduction, internal rotation",
            ),
            (
                "Knee",
                [
                    vec![
                        (format!("knee_flexion_{s}"), 1.0),
                        (
                            format!("knee_angle_{s}"),
                            knee_sign(&format!("knee_angle_{s}")),
                        ),
                    ],
                    vec![(format!("knee_adduction_{s}"), 1.0)],
                    vec![(format!("knee_rotation_{s}"), 1.0)],
                ],
                "flexion, varus, internal rotation",
            ),
            (
                "Ankle",
                [vec![(format!("ankle_angle_{s}"), 1.0)], vec![], vec![]],
                "dorsiflexion, 0, 0",
            ),
        ];
        for (joint, comps, what) in joints {
            let cols: Vec<Option<Vec<Real>>> = comps
                .iter()
                .map(|alts| alts.iter().find_map(|(name, sign)| column(name, *sign)))
                .collect();
            let Some(x) = &cols[0] else { continue };
            let values = (0..n)
                .map(|f| {
                    if !solved[f] {
                        return [Real::NAN; 3];
                    }
                    let get = |c: &Option<Vec<Real>>| c.as_ref().map_or(0.0, |v| v[f]);
                    [x[f], get(&cols[1]), get(&cols[2])]
                })
                .collect();
            out.push(AnglePoint {
                label: format!("{side}{joint}Angles"),
                description: format!("anatomik: {what} (deg)"),
                values,
            });
        }
    }
    out
}
