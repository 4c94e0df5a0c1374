//! How the built-in lower-body models are derived. `cargo run --example derive_builtin_models`
//! writes `datasets/models/{hinge,anatomical}.toml` from this code; a test checks that the
//! committed files are up to date.
//!
//! Both models share links, joint centres and markers (a generic adult after OpenSim's gait2392,
//! Delp et al. 1990; frames X anterior, Y superior, Z right). They differ only in their joints:
//!
//! | joint | hinge | anatomical |
//! |---|---|---|
//! | hip | flexion Z, adduction X, rotation Y | the same (paper §5.2) |
//! | knee | one fixed flexion axis (−Z) | piecewise helical axis every 5° over 0–120°, derived from the Walker 1988 coupling |
//! | ankle | Z | inclined 10° (frontal) and 25° (transverse) (paper Table 1) |
//! | subtalar | X | 42° elevation, 16° medial deviation (Manter 1941, paper Table 1) |
//! | MTP | Z | 26.5° from the medio-lateral axis, the middle of the paper's 17–36° |

use super::super::walker::{self, Side};
use super::super::{
    AxisSpec, CoordinateSection, Empty, FigureSection, FrameSpec, JointSection, LabFrame,
    LinkSection, MarkerSection, ModelFile, MotionSection, NamedAxis, Quantity, ReadoutSpec,
    UnitsSection,
};
use crate::math::Real;

/// Which built-in joint set.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Variant {
    /// Ideal hinges with axes along the anatomical frame axes.
    Hinge,
    /// Inclined and moving axes, combined motions.
    Anatomical,
    /// The anatomical model with the knee in coupling form (flexion plus four coupled
    /// motions) instead of its helical table; used to check that the two agree.
    AnatomicalCouplingKnee,
}

/// Knee table spacing and extent (degrees).
pub const KNEE_STEP_DEG: Real = 5.0;
/// Knee table extent (degrees).
pub const KNEE_MAX_DEG: Real = 120.0;

/// The model file of a built-in variant.
pub fn model_file(variant: Variant) -> ModelFile {
    let (name, description) = match variant {
        Variant::Hinge => (
            "hinge",
            "Lower body with conventional hinge joints: every axis parallel to the anatomical planes and fixed.",
        ),
        Variant::Anatomical => (
            "anatomical",
            "Lower body with anatomical joints: inclined ankle, subtalar and MTP axes; the knee flexes about a piecewise instantaneous helical axis derived from Walker et al. (1988).",
        ),
        Variant::AnatomicalCouplingKnee => (
            "anatomical-coupling-knee",
            "The anatomical model with its knee written in coupling form (flexion plus coupled translations, adduction and rotation).",
        ),
    };
    let mut links = vec![pelvis()];
    for side in [Side::Right, Side::Left] {
        links.extend(leg(variant, side));
    }
    ModelFile {
        figure: FigureSection {
            name: name.into(),
            description: description.into(),
            height: Some(1.75),
            mass: Some(75.0),
            world: FrameSpec::default(),
            lab_frame: LabFrame::YUp,
        },
        units: UnitsSection::default(),
        links,
        markers: markers(),
    }
}

fn coord(
    name: &str,
    quantity: Quantity,
    range: Option<[Real; 2]>,
    default: Real,
) -> CoordinateSection {
    CoordinateSection {
        name: name.into(),
        quantity,
        range,
        default: (default != 0.0).then_some(default),
        locked: false,
        clamped: true,
        coupled: None,
    }
}

fn rot(coordinate: &str, axis: [Real; 3]) -> MotionSection {
    MotionSection {
        rotation: Some(AxisSpec {
            axis,
            point: None,
            pitch: None,
        }),
        coordinate: Some(coordinate.into()),
        ..Default::default()
    }
}

fn at(t: [Real; 3]) -> FrameSpec {
    FrameSpec {
        translation: Some(t),
        rotation: None,
        euler_xyz: None,
    }
}

fn pelvis() -> LinkSection {
    let c = [
        "pelvis_tx",
        "pelvis_ty",
        "pelvis_tz",
        "pelvis_rx",
        "pelvis_ry",
        "pelvis_rz",
    ];
    let mut coordinates = vec![
        coord(c[0], Quantity::Length, Some([-20.0, 20.0]), 0.0),
        coord(c[1], Quantity::Length, Some([-5.0, 5.0]), 0.95),
        coord(c[2], Quantity::Length, Some([-20.0, 20.0]), 0.0),
    ];
    coordinates.extend(c[3..].iter().map(|n| coord(n, Quantity::Angle, None, 0.0)));
    LinkSection {
        name: "pelvis".into(),
        parent: None,
        joint: JointSection {
            name: "ground_pelvis".into(),
            frame: FrameSpec::default(),
            child_frame: FrameSpec::default(),
            coordinates,
            motions: vec![MotionSection {
                name: Some("pelvis".into()),
                free: Some(Empty {}),
                coordinates: Some(c.iter().map(|s| s.to_string()).collect()),
                ..Default::default()
            }],
            readout: None,
        },
    }
}

/// Mirror an axial vector (rotation axis) across the sagittal plane so that the same clinical
/// sign convention holds on the left: `(x, y, z) ↦ (−x, −y, z)`.
fn mirror_axis(side: Side, a: [Real; 3]) -> [Real; 3] {
    match side {
        Side::Right => a,
        Side::Left => [-a[0], -a[1], a[2]],
    }
}

/// Mirror a point: `(x, y, z) ↦ (x, y, −z)`.
fn mirror_point(side: Side, p: [Real; 3]) -> [Real; 3] {
    match side {
        Side::Right => p,
        Side::Left => [p[0], p[1], -p[2]],
    }
}

fn deg_axis_transverse(from_ml_deg: Real) -> [Real; 3] {
    // Horizontal, `from_ml_deg` from the medio-lateral axis, lateral end posterior (right side).
    let a = from_ml_deg.to_radians();
    [-a.sin(), 0.0, a.cos()]
}

fn leg(variant: Variant, side: Side) -> Vec<LinkSection> {
    let s = match side {
        Side::Right => "r",
        Side::Left => "l",
    };
    let n = |base: &str| format!("{base}_{s}");
    let hip = JointSection {
        name: n("hip"),
        frame: at(mirror_point(side, [-0.0707, -0.0661, 0.0835])),
        child_frame: FrameSpec::default(),
        coordinates: vec![
            coord(
                &n("hip_flexion"),
                Quantity::Angle,
                Some([-40.0, 130.0]),
                0.0,
            ),
            coord(
                &n("hip_adduction"),
                Quantity::Angle,
                Some([-50.0, 40.0]),
                0.0,
            ),
            coord(
                &n("hip_rotation"),
                Quantity::Angle,
                Some([-50.0, 50.0]),
                0.0,
            ),
        ],
        motions: vec![
            rot(&n("hip_flexion"), [0.0, 0.0, 1.0]),
            rot(&n("hip_adduction"), mirror_axis(side, [1.0, 0.0, 0.0])),
            rot(&n("hip_rotation"), mirror_axis(side, [0.0, 1.0, 0.0])),
        ],
        readout: None,
    };

    let knee_c = n("knee_flexion");
    let names = [
        n("knee_anterior"),
        n("knee_superior"),
        n("knee_adduction"),
        n("knee_rotation"),
    ];
    let [fa, aa, ia] = walker::knee_axes(side).map(|v| [v.x, v.y, v.z]);
    let readout = || ReadoutSpec {
        rotations: vec![
            NamedAxis {
                name: n("knee_flexion_jcs"),
                axis: fa,
            },
            NamedAxis {
                name: names[2].clone(),
                axis: aa,
            },
            NamedAxis {
                name: names[3].clone(),
                axis: ia,
            },
        ],
        translations: vec![
            NamedAxis {
                name: names[0].clone(),
                axis: [1.0, 0.0, 0.0],
            },
            NamedAxis {
                name: names[1].clone(),
                axis: [0.0, 1.0, 0.0],
            },
        ],
    };
    let (knee_motions, knee_readout) = match variant {
        Variant::Hinge => (vec![rot(&knee_c, fa)], Some(readout())),
        Variant::Anatomical => (
            vec![walker::helical_motion_section(
                side,
                &knee_c,
                KNEE_STEP_DEG,
                KNEE_MAX_DEG,
            )],
            Some(readout()),
        ),
        Variant::AnatomicalCouplingKnee => {
            let nm = [
                names[0].as_str(),
                names[1].as_str(),
                names[2].as_str(),
                names[3].as_str(),
            ];
            (walker::coupling_motion_sections(side, &knee_c, nm), None)
        }
    };
    let knee = JointSection {
        name: n("knee"),
        frame: at(mirror_point(side, [-0.0045, -0.3958, 0.0])),
        child_frame: FrameSpec::default(),
        coordinates: vec![coord(
            &knee_c,
            Quantity::Angle,
            Some([0.0, KNEE_MAX_DEG]),
            0.0,
        )],
        motions: knee_motions,
        readout: knee_readout,
    };

    let anatomical = variant != Variant::Hinge;
    let ankle_axis = if anatomical {
        // 10° below the transverse plane and 25° in it, lateral end lower and posterior.
        let (f, t) = (10.0_f64.to_radians(), 25.0_f64.to_radians());
        mirror_axis(side, [-t.sin() * f.cos(), -f.sin(), t.cos() * f.cos()])
    } else {
        [0.0, 0.0, 1.0]
    };
    let subtalar_axis = if anatomical {
        // Manter (1941): 42° above the horizontal, 16° medial of the long axis of the foot.
        let (e, m) = (42.0_f64.to_radians(), 16.0_f64.to_radians());
        mirror_axis(side, [e.cos() * m.cos(), e.sin(), -e.cos() * m.sin()])
    } else {
        mirror_axis(side, [1.0, 0.0, 0.0])
    };
    let mtp_axis = if anatomical {
        mirror_axis(side, deg_axis_transverse(26.5))
    } else {
        [0.0, 0.0, 1.0]
    };
    let simple = |name: &str, frame: [Real; 3], range: [Real; 2], axis: [Real; 3]| JointSection {
        name: n(name),
        frame: at(mirror_point(side, frame)),
        child_frame: FrameSpec::default(),
        coordinates: vec![coord(
            &n(&format!("{name}_angle")),
            Quantity::Angle,
            Some(range),
            0.0,
        )],
        motions: vec![rot(&n(&format!("{name}_angle")), axis)],
        readout: None,
    };
    let link = |name: &str, parent: &str, joint: JointSection| LinkSection {
        name: n(name),
        parent: Some(if parent == "pelvis" {
            parent.to_string()
        } else {
            n(parent)
        }),
        joint,
    };
    vec![
        link("femur", "pelvis", hip),
        link("tibia", "femur", knee),
        link(
            "talus",
            "tibia",
            simple("ankle", [0.0, -0.43, 0.0], [-50.0, 40.0], ankle_axis),
        ),
        link(
            "calcaneus",
            "talus",
            simple(
                "subtalar",
                [-0.04877, -0.04195, 0.00792],
                [-30.0, 30.0],
                subtalar_axis,
            ),
        ),
        link(
            "toes",
            "calcaneus",
            simple("mtp", [0.1788, -0.002, 0.00108], [-30.0, 60.0], mtp_axis),
        ),
    ]
}

fn markers() -> Vec<MarkerSection> {
    let mut out = Vec::new();
    let m = |name: &str, link: &str, offset: [Real; 3], fixed: bool| MarkerSection {
        name: name.into(),
        link: link.into(),
        offset,
        fixed,
    };
    // Pelvis: anterior and posterior superior iliac spines.
    out.push(m("RASI", "pelvis", [0.02, 0.03, 0.128], true));
    out.push(m("LASI", "pelvis", [0.02, 0.03, -0.128], true));
    out.push(m("RPSI", "pelvis", [-0.155, 0.035, 0.045], true));
    out.push(m("LPSI", "pelvis", [-0.155, 0.035, -0.045], true));
    // OpenSim gait2354's sacral marker (V.Sacral; `gait2354_Scale_MarkerSet.xml`), on soft tissue.
    out.push(m("SACR", "pelvis", [-0.16, 0.04, 0.0], false));
    for side in [Side::Right, Side::Left] {
        let (p, s) = match side {
            Side::Right => ("R", "r"),
            Side::Left => ("L", "l"),
        };
        let mp = |v| mirror_point(side, v);
        // Plug-in Gait lower-body markers.
        out.push(m(
            &format!("{p}THI"),
            &format!("femur_{s}"),
            mp([0.01, -0.25, 0.08]),
            false,
        ));
        out.push(m(
            &format!("{p}KNE"),
            &format!("femur_{s}"),
            mp([0.0, -0.404, 0.05]),
            true,
        ));
        out.push(m(
            &format!("{p}TIB"),
            &format!("tibia_{s}"),
            mp([0.0, -0.22, 0.065]),
            false,
        ));
        out.push(m(
            &format!("{p}ANK"),
            &format!("tibia_{s}"),
            mp([-0.005, -0.41, 0.053]),
            true,
        ));
        out.push(m(
            &format!("{p}HEE"),
            &format!("calcaneus_{s}"),
            mp([-0.02, 0.02, 0.0]),
            true,
        ));
        out.push(m(
            &format!("{p}TOE"),
            &format!("calcaneus_{s}"),
            mp([0.175, 0.015, -0.01]),
            true,
        ));
        // Extra markers (medial knee and ankle, superior and lateral midfoot, first and fifth
        // metatarsal heads, toe tip, hallux and fifth toe): not in
        // Plug-in Gait, but common in gait labs (CAST, OpenSim gait2354) and needed to observe the
        // subtalar and MTP joints.
        out.push(m(
            &format!("{p}KNM"),
            &format!("femur_{s}"),
            mp([0.0, -0.404, -0.05]),
            true,
        ));
        out.push(m(
            &format!("{p}MMA"),
            &format!("tibia_{s}"),
            mp([0.006, -0.3888, -0.038]),
            true,
        ));
        out.push(m(
            &format!("{p}MFS"),
            &format!("calcaneus_{s}"),
            mp([0.13, 0.03, -0.03]),
            false,
        ));
        out.push(m(
            &format!("{p}MFL"),
            &format!("calcaneus_{s}"),
            mp([0.10, 0.02, 0.04]),
            false,
        ));
        out.push(m(
            &format!("{p}MT1"),
            &format!("calcaneus_{s}"),
            mp([0.165, 0.005, -0.045]),
            true,
        ));
        out.push(m(
            &format!("{p}MT5"),
            &format!("calcaneus_{s}"),
            mp([0.15, 0.0, 0.055]),
            true,
        ));
        out.push(m(
            &format!("{p}TTIP"),
            &format!("toes_{s}"),
            mp([0.06, 0.005, 0.0]),
            true,
        ));
        out.push(m(
            &format!("{p}HLX"),
            &format!("toes_{s}"),
            mp([0.055, 0.02, -0.03]),
            true,
        ));
        out.push(m(
            &format!("{p}TOE5"),
            &format!("toes_{s}"),
            mp([0.035, 0.012, 0.045]),
            true,
        ));
        // OpenSim gait2354 cluster and foot markers (`gait2354_Scale_MarkerSet.xml`, generic
        // gait2392 body frames, which the built-in frames match): thigh and shank wands and
        // toe markers, all on soft tissue or shoes, so not fixed (calibration places them).
        for (name, link, offset) in [
            ("THU", "femur", [0.018, -0.2, 0.064]),
            ("THF", "femur", [0.08, -0.25, 0.0047]),
            ("THR", "femur", [0.01, -0.3, 0.06]),
            ("SHU", "tibia", [0.005, -0.065, 0.05]),
            ("SHF", "tibia", [0.05, -0.08, 0.0]),
            ("SHR", "tibia", [0.02, -0.13, 0.05]),
            ("TOL", "calcaneus", [0.19, 0.0, 0.065]),
            ("TOM", "calcaneus", [0.19, 0.005, -0.04]),
            ("TOT", "calcaneus", [0.26, 0.005, 0.0]),
        ] {
            // The toe tip (shoe tip) measures foot length, as in OpenSim's foot measurement.
            out.push(m(
                &format!("{p}{name}"),
                &format!("{link}_{s}"),
                mp(offset),
                name == "TOT",
            ));
        }
    }
    out
}

/// The file text of a built-in variant, with its generated-file header.
pub fn model_text(variant: Variant) -> String {
    format!(
        "# Generated by `cargo run --example derive_builtin_models` from src/model/builtin/derive.rs.\n\
         # Do not edit by hand: change the generator and re-run it (a test checks this file is up to date).\n\
         # Units: degrees and metres (see [units]). Frames: X anterior, Y superior, Z right.\n\n{}",
        model_file(variant).to_toml()
    )
}
