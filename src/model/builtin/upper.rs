//! The trunk, head and arms of the whole-body built-in models (`docs/model.md` § 3.2–3.4).
//!
//! Links (frames X anterior, Y superior, Z right, every frame parallel to the pelvis in the
//! default pose): `torso` on a 3-DOF lumbar joint, `head` on a 3-DOF neck joint, and per arm
//! `clavicle`, `scapula`, `humerus`, `ulna`, `radius`, `hand`.
//!
//! | joint | hinge | anatomical |
//! |---|---|---|
//! | lumbar, neck | extension Z, bending X, rotation Y | the same |
//! | sternoclavicular, acromioclavicular | fixed | driven by the humeral elevation (scapulohumeral rhythm, [`super::rhythm`]) |
//! | glenohumeral | flexion Z, adduction X, rotation Y | a rotation vector (no gimbal lock), thoracohumeral; readout as flexion, adduction, rotation |
//! | elbow | flexion about Z | flexion about Rajagopal 2016's inclined axis |
//! | radioulnar | about the elbow–wrist line | about Rajagopal 2016's radial-head–distal-ulna axis |
//! | wrist | flexion Z and deviation X through one point | Rajagopal 2016's axes, the deviation axis 3.9 mm distal (Neu et al. 2001) |
//!
//! The arm's segment geometry is Rajagopal et al. (2016) (`Rajagopal2016.osim`: humerus length,
//! elbow and radioulnar axes and offsets, wrist centre); the shoulder girdle's is Holzbaur et
//! al. (2005) (clavicle and acromion-to-glenohumeral offsets), placed at Rajagopal's
//! glenohumeral centre. Both models share links, joint centres, frames and markers.

use super::derive::{Variant, at, coord, mirror_axis, mirror_point, mirror_rotation, rot, rows};
use super::rhythm::{self, GirdleLaw};
use crate::math::{Mat3, Real, Vec3, rotation_from_euler_xyz_body};
use crate::model::walker::Side;
use crate::model::{
    CouplingSpec, ElevationSpec, FrameSpec, JointSection, LinkSection, MarkerSection,
    MotionSection, NamedAxis, Quantity, ReadoutSpec, SplineSpec,
};

/// The lumbar joint in the pelvis frame (Rajagopal 2016 / gait2392 `back`).
pub const LUMBAR: [Real; 3] = [-0.1007, 0.0815, 0.0];
/// The neck joint (C7/T1) in the torso frame: 55 % of the way from C7 to the jugular notch
/// and a little above it (Dumas et al. 2007's cervical joint centre construction on the
/// built-in C7 and CLAV markers).
pub const NECK: [Real; 3] = [-0.02, 0.42, 0.0];
/// The right glenohumeral centre in the torso frame (Rajagopal 2016 `acromial_r`).
pub const GLENOHUMERAL: [Real; 3] = [0.003155, 0.3715, 0.17];
/// Acromioclavicular joint to glenohumeral centre (Holzbaur 2005, scapula → `scapphant`).
pub const AC_TO_GH: [Real; 3] = [-0.00955, -0.034, 0.009];
/// Sternoclavicular to acromioclavicular joint (Holzbaur 2005, clavicle → `clavphant`).
pub const SC_TO_AC: [Real; 3] = [-0.01433, 0.02007, 0.1355];

/// Rajagopal 2016 `elbow_r`: the joint in the humerus and its offset frame orientation
/// (body-fixed XYZ, rad); the flexion axis is the offset frame's Z.
pub const ELBOW: [Real; 3] = [0.013144, -0.286273, -0.009595];
/// See [`ELBOW`].
pub const ELBOW_EULER: [Real; 3] = [-0.0228627, 0.228018, 0.0051689];
/// Rajagopal 2016 `radioulnar_r`: the radial head in the ulna and the offset orientation; the
/// pronation axis is the offset frame's Z (through the distal ulna).
pub const RADIOULNAR: [Real; 3] = [-0.006727, -0.013007, 0.026083];
/// See [`RADIOULNAR`].
pub const RADIOULNAR_EULER: [Real; 3] = [-1.56884, 0.056428, 1.53614];
/// Rajagopal 2016 `radius_hand_r`: the wrist centre in the radius; flexion about the radius
/// Z axis, then deviation about the flexed X axis.
pub const WRIST: [Real; 3] = [-0.008797, -0.235841, 0.01361];
/// The distance between the wrist's flexion and deviation axes (Neu, Crisco & Wolfe 2001,
/// *J Biomech* 34:1429: 3.9 ± 2.0 mm between the flexion and ulnar-deviation axes of the
/// capitate); the deviation axis is placed this far distal along the hand.
pub const WRIST_AXIS_OFFSET: Real = 0.0039;

/// The default forearm pronation: the neutral forearm (thumb forward), 90° from the anatomical
/// position.
pub const NEUTRAL_PRONATION_DEG: Real = 90.0;

/// The Rajagopal 2016 elbow flexion axis in the humerus frame.
pub fn elbow_axis() -> Vec3 {
    rotation_from_euler_xyz_body(&Vec3::from(ELBOW_EULER)) * Vec3::z()
}

/// The Rajagopal 2016 pronation axis in the (Rajagopal) ulna frame.
pub fn pronation_axis() -> Vec3 {
    rotation_from_euler_xyz_body(&Vec3::from(RADIOULNAR_EULER)) * Vec3::z()
}

/// The carrying angle of the extended forearm: the angle between the humeral long axis and
/// the elbow-centre-to-wrist-centre line projected on the humeral frontal plane (Rajagopal
/// 2016's geometry at zero elbow flexion and pronation), degrees, valgus positive.
pub fn carrying_angle_deg() -> Real {
    let f = Vec3::from(RADIOULNAR) + Vec3::from(WRIST);
    f.z.atan2(-f.y).to_degrees()
}

/// The rotation from the humerus frame to the right forearm (ulna) frame at extension: a
/// valgus rotation by the carrying angle about the anterior axis, so that the forearm frame's
/// Y axis is the forearm's long axis in the frontal plane and the carrying angle is part of the
/// elbow's readout.
pub fn forearm_frame() -> Mat3 {
    *nalgebra::Rotation3::from_axis_angle(&Vec3::x_axis(), -carrying_angle_deg().to_radians())
        .matrix()
}

fn v(a: [Real; 3]) -> Vec3 {
    Vec3::from(a)
}

fn arr(v: Vec3) -> [Real; 3] {
    [v.x, v.y, v.z]
}

/// The right acromioclavicular and sternoclavicular joints in the torso frame.
pub fn girdle_points() -> (Vec3, Vec3) {
    let ac = v(GLENOHUMERAL) - v(AC_TO_GH);
    let sc = ac - v(SC_TO_AC);
    (sc, ac)
}

/// The rotation of Euler angles (degrees) about `axes` (right side), body-fixed, in order.
fn euler(axes: &[Vec3], deg: &[Real]) -> Mat3 {
    let mut r = Mat3::identity();
    for (a, d) in axes.iter().zip(deg) {
        r *= nalgebra::Rotation3::from_axis_angle(
            &nalgebra::Unit::new_normalize(*a),
            d.to_radians(),
        )
        .matrix();
    }
    r
}

/// The axes of de Groot & Brand's (2001) clavicle angles in anatomik's frames, right side:
/// protraction about the vertical (+Y), elevation about the posterior-pointing axis (−X).
pub fn clavicle_axes() -> [Vec3; 2] {
    [Vec3::y(), -Vec3::x()]
}

/// The scapula's: protraction (+Y), lateral (upward) rotation (−X), posterior tilt (+Z).
pub fn scapula_axes() -> [Vec3; 3] {
    [Vec3::y(), -Vec3::x(), Vec3::z()]
}

/// The girdle rotation of `laws` at elevation `e_deg` about `axes` (right side).
pub fn girdle_rotation(laws: &[GirdleLaw], axes: &[Vec3], e_deg: Real) -> Mat3 {
    let deg: Vec<Real> = laws.iter().map(|l| l.at(e_deg)).collect();
    euler(axes, &deg)
}

fn elevation_motion(
    s: &str,
    law: &GirdleLaw,
    axis: Vec3,
    side: Side,
    sign: Real,
    hidden: bool,
) -> MotionSection {
    let name = if hidden {
        format!("{}_{s}_unwind", law.name)
    } else {
        format!("{}_{s}", law.name)
    };
    MotionSection {
        name: Some(name),
        rotation: Some(crate::model::AxisSpec {
            axis: mirror_axis(side, arr(axis)),
            point: None,
            pitch: None,
        }),
        elevation: Some(ElevationSpec {
            motion: format!("shoulder_{s}"),
            axis: [0.0, -1.0, 0.0],
        }),
        coupling: Some(CouplingSpec {
            spline: Some(SplineSpec {
                x: rhythm::knots_deg(),
                y: law.spline_values(sign),
                kind: "natural".into(),
            }),
            ..Default::default()
        }),
        hidden,
        ..Default::default()
    }
}

fn frame(t: Vec3, r: Option<Mat3>) -> FrameSpec {
    FrameSpec {
        translation: Some(arr(t)),
        rotation: r.map(|m| rows(&m)),
        euler_xyz: None,
    }
}

fn rotation_only(r: Mat3) -> FrameSpec {
    FrameSpec {
        translation: None,
        rotation: Some(rows(&r)),
        euler_xyz: None,
    }
}

fn zxy(
    names: [&str; 3],
    range: Real,
    side: Option<Side>,
) -> (Vec<crate::model::CoordinateSection>, Vec<MotionSection>) {
    let axes = [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
    let coords = names
        .iter()
        .map(|n| coord(n, Quantity::Angle, Some([-range, range]), 0.0))
        .collect();
    let motions = names
        .iter()
        .zip(axes)
        .map(|(n, a)| rot(n, side.map_or(a, |s| mirror_axis(s, a))))
        .collect();
    (coords, motions)
}

fn link(name: String, parent: String, joint: JointSection) -> LinkSection {
    LinkSection {
        name,
        parent: Some(parent),
        joint,
    }
}

fn joint(name: String, frame: FrameSpec) -> JointSection {
    JointSection {
        name,
        frame,
        child_frame: FrameSpec::default(),
        coordinates: Vec::new(),
        motions: Vec::new(),
        readout: None,
    }
}

/// The trunk, head and both arms of `variant` (hinge or anatomical joints).
pub fn links(variant: Variant) -> Vec<LinkSection> {
    let anatomical = variant == Variant::Anatomical;
    let mut out = Vec::new();
    let (c, m) = zxy(
        ["lumbar_extension", "lumbar_bending", "lumbar_rotation"],
        90.0,
        None,
    );
    let mut j = joint("lumbar".into(), at(LUMBAR));
    j.coordinates = c;
    j.motions = m;
    out.push(link("torso".into(), "pelvis".into(), j));
    let (c, m) = zxy(
        ["neck_extension", "neck_bending", "neck_rotation"],
        90.0,
        None,
    );
    let mut j = joint("neck".into(), at(NECK));
    j.coordinates = c;
    j.motions = m;
    out.push(link("head".into(), "torso".into(), j));
    for side in [Side::Right, Side::Left] {
        out.extend(arm(anatomical, side));
    }
    out
}

fn arm(anatomical: bool, side: Side) -> Vec<LinkSection> {
    let s = match side {
        Side::Right => "r",
        Side::Left => "l",
    };
    let n = |base: &str| format!("{base}_{s}");
    let mp = |p: Vec3| v(mirror_point(side, arr(p)));
    let mr = |r: Mat3| mirror_rotation(side, &r);
    let (sc, ac) = girdle_points();
    // Rest rotations of the girdle (thoracic Euler angles at zero elevation).
    let rc0 = girdle_rotation(&rhythm::CLAVICLE, &clavicle_axes(), 0.0);
    let rs0 = girdle_rotation(&rhythm::SCAPULA, &scapula_axes(), 0.0);

    // Sternoclavicular joint.
    let mut clav = joint(n("sternoclavicular"), frame(mp(sc), None));
    // Acromioclavicular joint.
    let mut scap = joint(
        n("acromioclavicular"),
        frame(mp(ac - sc), anatomical.then(|| mr(rc0))),
    );
    // Glenohumeral joint.
    let mut gh = joint(
        n("shoulder"),
        frame(mp(v(GLENOHUMERAL) - ac), anatomical.then(|| mr(rs0))),
    );
    let shoulder_readout = |names: [&str; 3]| ReadoutSpec {
        rotations: names
            .iter()
            .zip([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
            .map(|(nm, a)| NamedAxis {
                name: n(nm),
                axis: mirror_axis(side, a),
            })
            .collect(),
        translations: Vec::new(),
        relative_to: Some("torso".into()),
        elevation: Some(NamedAxis {
            name: n("shoulder_elevation"),
            axis: [0.0, -1.0, 0.0],
        }),
    };
    if anatomical {
        for (law, axis) in rhythm::CLAVICLE.iter().zip(clavicle_axes()) {
            clav.motions
                .push(elevation_motion(s, law, axis, side, 1.0, false));
        }
        clav.child_frame = rotation_only(mr(rc0.transpose()));
        // Undo the clavicle's rotation (reverse order, negated), then the scapula's thoracic
        // angles: the scapula's orientation in the thorax is its own Euler angles.
        for (law, axis) in rhythm::CLAVICLE.iter().zip(clavicle_axes()).rev() {
            scap.motions
                .push(elevation_motion(s, law, axis, side, -1.0, true));
        }
        for (law, axis) in rhythm::SCAPULA.iter().zip(scapula_axes()) {
            scap.motions
                .push(elevation_motion(s, law, axis, side, 1.0, false));
        }
        scap.child_frame = rotation_only(mr(rs0.transpose()));
        for (law, axis) in rhythm::SCAPULA.iter().zip(scapula_axes()).rev() {
            gh.motions
                .push(elevation_motion(s, law, axis, side, -1.0, true));
        }
        let c = [n("shoulder_rx"), n("shoulder_ry"), n("shoulder_rz")];
        gh.coordinates = c
            .iter()
            .map(|name| coord(name, Quantity::Angle, None, 0.0))
            .collect();
        gh.motions.push(MotionSection {
            name: Some(n("shoulder")),
            spherical: Some(crate::model::Empty {}),
            coordinates: Some(c.to_vec()),
            ..Default::default()
        });
        gh.readout = Some(shoulder_readout([
            "shoulder_flexion",
            "shoulder_adduction",
            "shoulder_rotation",
        ]));
    } else {
        let (c, m) = zxy(
            [
                &n("shoulder_flexion"),
                &n("shoulder_adduction"),
                &n("shoulder_rotation"),
            ],
            180.0,
            Some(side),
        );
        gh.coordinates = c;
        gh.motions = m;
    }

    // Elbow.
    let cf = forearm_frame();
    let cft = cf.transpose();
    let mut elbow = joint(n("elbow"), at(mirror_point(side, ELBOW)));
    let flex_axis = if anatomical { elbow_axis() } else { Vec3::z() };
    elbow.coordinates = vec![coord(
        &n("elbow_flexion"),
        Quantity::Angle,
        Some([-15.0, 155.0]),
        0.0,
    )];
    elbow.motions = vec![rot(&n("elbow_flexion"), mirror_axis(side, arr(flex_axis)))];
    elbow.child_frame = rotation_only(mr(cf));
    elbow.readout = Some(ReadoutSpec {
        rotations: [
            ("elbow_flexion_jcs", [0.0, 0.0, 1.0]),
            ("elbow_carrying_angle", [-1.0, 0.0, 0.0]),
            ("elbow_axial_rotation", [0.0, 1.0, 0.0]),
        ]
        .iter()
        .map(|(nm, a)| NamedAxis {
            name: n(nm),
            axis: mirror_axis(side, *a),
        })
        .collect(),
        translations: Vec::new(),
        relative_to: Some(n("humerus")),
        elevation: None,
    });

    // Radioulnar joint: the radius frame sits at the radial head.
    let head = cft * v(RADIOULNAR);
    let mut radioulnar = joint(n("radioulnar"), at(mirror_point(side, arr(head))));
    // Zero is Rajagopal's (the anatomical position, palm forward); the default is the neutral
    // forearm of a hanging arm (thumb forward), where cold starts begin.
    radioulnar.coordinates = vec![coord(
        &n("forearm_pronation"),
        Quantity::Angle,
        Some([-20.0, 180.0]),
        NEUTRAL_PRONATION_DEG,
    )];
    let wrist_in_ulna = cft * (v(RADIOULNAR) + v(WRIST));
    radioulnar.motions = vec![if anatomical {
        rot(
            &n("forearm_pronation"),
            mirror_axis(side, arr(cft * pronation_axis())),
        )
    } else {
        // About the forearm's long axis, the line through the elbow and wrist centres.
        let mut m = rot(
            &n("forearm_pronation"),
            mirror_axis(side, arr(wrist_in_ulna.normalize())),
        );
        if let Some(r) = m.rotation.as_mut() {
            r.point = Some(mirror_point(side, arr(-head)));
        }
        m
    }];

    // Wrist.
    let mut wrist = joint(n("wrist"), at(mirror_point(side, arr(cft * v(WRIST)))));
    wrist.coordinates = vec![
        coord(
            &n("wrist_flexion"),
            Quantity::Angle,
            Some([-80.0, 80.0]),
            0.0,
        ),
        coord(
            &n("wrist_deviation"),
            Quantity::Angle,
            Some([-25.0, 35.0]),
            0.0,
        ),
    ];
    let (fz, dx, point) = if anatomical {
        (
            cft * Vec3::z(),
            cft * Vec3::x(),
            Some(arr(cft * Vec3::new(0.0, -WRIST_AXIS_OFFSET, 0.0))),
        )
    } else {
        (Vec3::z(), Vec3::x(), None)
    };
    let mut dev = rot(&n("wrist_deviation"), mirror_axis(side, arr(dx)));
    if let (Some(p), Some(r)) = (point, dev.rotation.as_mut()) {
        r.point = Some(mirror_point(side, p));
    }
    wrist.motions = vec![rot(&n("wrist_flexion"), mirror_axis(side, arr(fz))), dev];

    vec![
        link(n("clavicle"), "torso".into(), clav),
        link(n("scapula"), n("clavicle"), scap),
        link(n("humerus"), n("scapula"), gh),
        link(n("ulna"), n("humerus"), elbow),
        link(n("radius"), n("ulna"), radioulnar),
        link(n("hand"), n("radius"), wrist),
    ]
}

/// Plug-in Gait upper-body markers and the gait2354 sternum, on the built-in frames. Rest
/// positions of the torso markers are in the torso frame (gait2392/Rajagopal 2016: C7, CLAV;
/// the sternum from gait2354's `Sternum`; T10 and STRN, the 10th thoracic spinous process and
/// the xiphoid, at typical adult distances below C7 and CLAV, 0.285 m and 0.18 m), the arm markers in Rajagopal 2016's humerus, radius and hand frames (`RLEL`,
/// `RMEL`, `RFAradius`, `RFAulna`), converted here to the built-in link frames. Skin and wand
/// markers are not `fixed` (calibration places them), nor are the trunk's but C7: one rigid
/// torso stands for the whole thoracic spine, so where T10, CLAV and STRN sit on it varies
/// with the subject's posture and shape.
pub fn markers() -> Vec<MarkerSection> {
    let m = |name: &str, link: &str, offset: Vec3, fixed: bool| MarkerSection {
        name: name.into(),
        link: link.into(),
        offset: arr(offset),
        fixed,
    };
    let mut out = vec![
        m("C7", "torso", Vec3::new(-0.085, 0.435, 0.0), true),
        m("T10", "torso", Vec3::new(-0.11, 0.15, 0.0), false),
        m("CLAV", "torso", Vec3::new(0.04, 0.38, 0.0), false),
        m("STRN", "torso", Vec3::new(0.12, 0.196, 0.0), false),
        m("STER", "torso", Vec3::new(0.07, 0.30, 0.0), false),
    ];
    for (name, x, z) in [
        ("LFHD", 0.09, -0.065),
        ("RFHD", 0.09, 0.065),
        ("LBHD", -0.06, -0.065),
        ("RBHD", -0.06, 0.065),
    ] {
        out.push(m(name, "head", Vec3::new(x, 0.17, z), false));
    }
    let (_, ac) = girdle_points();
    let cft = forearm_frame().transpose();
    for side in [Side::Right, Side::Left] {
        let (p, s) = match side {
            Side::Right => ("R", "r"),
            Side::Left => ("L", "l"),
        };
        let mp = |x: Vec3| v(mirror_point(side, arr(x)));
        out.push(m(
            &format!("{p}SHO"),
            &format!("scapula_{s}"),
            mp(Vec3::new(0.0, 0.015, 0.0)),
            false,
        ));
        if side == Side::Right {
            // Plug-in Gait's asymmetry marker, on the right scapula.
            out.push(m(
                "RBAK",
                "scapula_r",
                Vec3::new(-0.09, 0.29, 0.09) - ac,
                false,
            ));
        }
        let hum = format!("humerus_{s}");
        out.push(m(
            &format!("{p}UPA"),
            &hum,
            mp(Vec3::new(0.0, -0.15, 0.045)),
            false,
        ));
        out.push(m(
            &format!("{p}ELB"),
            &hum,
            mp(Vec3::new(0.015, -0.28, 0.04)),
            true,
        ));
        out.push(m(
            &format!("{p}ELM"),
            &hum,
            mp(Vec3::new(0.00225, -0.286, -0.046)),
            true,
        ));
        let rad = format!("radius_{s}");
        for (name, pos) in [
            ("FRM", Vec3::new(-0.02, -0.12, 0.03)),
            ("WRA", Vec3::new(0.0005, -0.225, 0.05)),
            ("WRB", Vec3::new(-0.022, -0.225, -0.022)),
        ] {
            out.push(m(&format!("{p}{name}"), &rad, mp(cft * pos), false));
        }
        out.push(m(
            &format!("{p}FIN"),
            &format!("hand_{s}"),
            mp(cft * Vec3::new(-0.015, -0.08, 0.02)),
            false,
        ));
    }
    out
}

/// The names of the joint-centre landmarks that are joint centres: each is the name of the
/// figure joint whose centre it marks (docs/markersets.md), so that a landmark means the same
/// point here, in BVH mappings and in keypoint sets (`joint = "knee_r"`).
pub const JOINT_CENTRES: [&str; 2] = ["lumbar", "neck"];

/// The per-side joint-centre landmarks (with the suffix `_r` or `_l`).
pub const SIDE_JOINT_CENTRES: [&str; 7] =
    ["hip", "knee", "ankle", "mtp", "shoulder", "elbow", "wrist"];

/// The named joint-centre landmarks (`docs/markersets.md`): a marker at each joint centre,
/// named after the joint — the origin of the joint's frame, fixed in the parent link, where a
/// BVH joint and a keypoint's `joint = ...` sit (the knee's centre is the femur-side frame the
/// tibia rolls and slides under) — plus `pelvis_centre` (midway between the hips), `head_top`
/// (gait2354's `Top.Head`) and `heel_r`/`heel_l` (posterior-inferior calcaneus). All `fixed`.
/// Names: `pelvis_centre`, `lumbar`, `neck`, `head_top`, and per side `hip_r`, `knee_r`,
/// `ankle_r`, `mtp_r`, `heel_r`, `shoulder_r`, `elbow_r`, `wrist_r` (and `_l`).
///
/// # Panics
/// If `links` lacks one of the joints (the built-in figures have all of them).
pub fn landmarks(links: &[LinkSection]) -> Vec<MarkerSection> {
    let m = |name: &str, link: &str, offset: [Real; 3]| MarkerSection {
        name: name.into(),
        link: link.into(),
        offset,
        fixed: true,
    };
    let centre = |joint: &str| {
        let l = links
            .iter()
            .find(|l| l.joint.name == joint)
            .unwrap_or_else(|| panic!("the built-in figure has a joint {joint}"));
        m(
            joint,
            l.parent
                .as_deref()
                .expect("a joint centre has a parent link"),
            l.joint.frame.translation.unwrap_or([0.0; 3]),
        )
    };
    let mut out = vec![m("pelvis_centre", "pelvis", [-0.0707, -0.0661, 0.0])];
    out.extend(JOINT_CENTRES.iter().map(|j| centre(j)));
    out.push(m("head_top", "head", [0.02, 0.237, 0.0]));
    for s in ["r", "l"] {
        for j in SIDE_JOINT_CENTRES {
            out.push(centre(&format!("{j}_{s}")));
        }
        out.push(m(
            &format!("heel_{s}"),
            &format!("calcaneus_{s}"),
            [-0.03, -0.01, 0.0],
        ));
    }
    out
}
