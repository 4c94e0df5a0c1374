//! One fuzz test per reader, with the real seeds it mutates and the place words its errors use.

use anatomik::io::{
    MarkerTrajectories, PointKind, Warning, biomod, c3d, mot, opensim_setup, osim, trc,
};
use anatomik::kinematics::{forward_kinematics, marker_jacobian};
use anatomik::model::{Figure, Geometry, ModelFile, MotionKind};

use super::{Outcome, fuzz};

/// A sample farther than this from the lab origin (m) is not a measurement of a person in a lab:
/// the readers' plausibility check (docs/formats.md § Plausibility) makes it missing, with a
/// warning, or refuses the file.
const PLAUSIBLE_M: f64 = 100.0;

/// A trajectory result is right: every present marker sample finite, within `PLAUSIBLE_M` and not
/// the (0, 0, 0) that means "missing"; a finite, positive rate; finite times. Model outputs
/// (angles, powers) are not positions and are not checked.
fn check_trajectories(traj: &MarkerTrajectories, _warnings: &[Warning]) -> Result<(), String> {
    if !traj.rate_hz.is_finite() || traj.rate_hz <= 0.0 {
        return Err(format!("rate {} Hz", traj.rate_hz));
    }
    if traj.time.iter().any(|t| !t.is_finite()) {
        return Err("a non-finite time".into());
    }
    for s in 0..traj.num_samples() {
        for (p, x) in traj.sample(s).iter().enumerate() {
            if traj.kinds[p] == PointKind::ModelOutput || x.iter().all(|v| v.is_nan()) {
                continue;
            }
            if x.iter().any(|v| !v.is_finite()) {
                return Err(format!(
                    "sample {s} point {p} is {x:?}: neither data nor missing"
                ));
            }
            if x.iter().all(|&v| v == 0.0) {
                return Err(format!("sample {s} point {p} is (0, 0, 0) but present"));
            }
            if x.norm() > PLAUSIBLE_M {
                return Err(format!(
                    "sample {s} point {p} is {:.3e} m from the origin",
                    x.norm()
                ));
            }
        }
    }
    Ok(())
}

/// A model result is right: it builds (or the build error names the file and place), its axes
/// are unit vectors, and FK and the marker Jacobian at the default pose are finite.
fn check_model(file: ModelFile, name: &str) -> Outcome {
    let fig: Figure = match file.build(name) {
        Ok((fig, _)) => fig,
        Err(e) => return Outcome::Refused(e.to_string()),
    };
    Outcome::Read(check_figure(&fig))
}

fn check_figure(fig: &Figure) -> Result<(), String> {
    for m in fig.motions() {
        if let MotionKind::Scalar { geometry, .. } = &m.kind {
            let n = match geometry {
                Geometry::Rotation(s) => s.axis.norm(),
                Geometry::Translation(a) => a.norm(),
                Geometry::Helical(_) => 1.0,
            };
            if (n - 1.0).abs() > 1e-9 {
                return Err(format!("motion {} has an axis of length {n}", m.name));
            }
        }
    }
    let mut data = fig.data();
    let q = fig.default_q();
    if q.iter().any(|v| !v.is_finite()) {
        return Err("a non-finite default coordinate".into());
    }
    forward_kinematics(fig, &mut data, q.as_slice());
    if let Some(k) = data
        .markers()
        .iter()
        .position(|p| !p.iter().all(|v| v.is_finite()))
    {
        return Err(format!(
            "marker {} is not finite at the default pose",
            fig.markers()[k].name
        ));
    }
    if fig.markers().len() * fig.nq() <= 1 << 22 {
        let mut jac = nalgebra::DMatrix::zeros(3 * fig.markers().len(), fig.nq());
        marker_jacobian(fig, &data, &mut jac);
        if jac.iter().any(|v| !v.is_finite()) {
            return Err("a non-finite marker Jacobian at the default pose".into());
        }
    }
    Ok(())
}

#[test]
fn c3d_reader() {
    fuzz(
        "c3d",
        &[
            "c3d/btk_PiG_Motion3_FF.c3d",
            "c3d/btk_ADemo1_pc_integer.c3d",
            "c3d/c3dorg_s01_Eb015pi.c3d",
            "c3d/c3dorg_s01_Eb015vr.c3d",
            "c3d/c3dorg_s08_TESTBPI.c3d",
            "c3d/ktk_tennis_serve_nan.c3d",
            "c3d/c3dorg_s03_gait-pig.c3d",
            "biorbd/right_hip.c3d",
            "repo:datasets/synthetic/walk_anatomical.c3d",
        ],
        false,
        &[
            "byte",
            "block",
            "parameter",
            "header",
            "frame",
            "group",
            "offset",
            "section",
        ],
        |bytes, name| match c3d::read_c3d_bytes(bytes, name, &Default::default()) {
            Ok((t, w)) => Outcome::Read(check_trajectories(&t, &w)),
            Err(e) => Outcome::Refused(e.to_string()),
        },
    );
}

#[test]
fn trc_reader() {
    fuzz(
        "trc",
        &[
            "trc/btk_Gait.trc",
            "trc/btk_MOTEK_T.trc",
            "opensim_gait2354/subject01_static.trc",
            "repo:datasets/synthetic/walk_anatomical.trc",
        ],
        true,
        &["line", "row", "column", "header", "field"],
        |bytes, name| match trc::read_trc_from(bytes, name, &Default::default()) {
            Ok((t, w)) => Outcome::Read(check_trajectories(&t, &w)),
            Err(e) => Outcome::Refused(e.to_string()),
        },
    );
}

#[test]
fn bvh_reader() {
    fuzz(
        "bvh",
        &[
            "bvh/bandai_ds1_run_normal_001.bvh",
            "bvh/games105_walk60.bvh",
            "bvh/edge_cases/v18_root_only_end_site.bvh",
            "bvh/edge_cases/v08_brace_same_line.bvh",
        ],
        true,
        &["line", "frame", "channel", "joint", "column"],
        |bytes, name| match anatomik::io::bvh::read_bvh_from(bytes, name) {
            Ok(b) => Outcome::Read(
                if b.values.iter().all(|v| v.is_finite())
                    && b.values.len() == b.num_frames() * b.skeleton.num_channels()
                    && b.frame_time.is_finite()
                    && b.frame_time > 0.0
                {
                    Ok(())
                } else {
                    Err("a non-finite value, a wrong value count or frame time".into())
                },
            ),
            Err(e) => Outcome::Refused(e.to_string()),
        },
    );
}

#[test]
fn mot_reader() {
    fuzz(
        "mot",
        &[
            "opensim_gait2354/subject01_walk1_ik.mot",
            "opensim_gait2354/subject01_walk1_grf.mot",
            "repo:datasets/synthetic/walk_anatomical_truth.mot",
        ],
        true,
        &["line", "row", "column", "header"],
        |bytes, name| match mot::read_mot_from(bytes, name) {
            Ok((t, _)) => Outcome::Read(
                if (0..t.num_rows())
                    .all(|r| t.row(r).is_some_and(|v| v.iter().all(|x| !x.is_infinite())))
                {
                    Ok(())
                } else {
                    Err("an infinite value in the table".into())
                },
            ),
            Err(e) => Outcome::Refused(e.to_string()),
        },
    );
}

#[test]
fn toml_model_reader() {
    fuzz(
        "model",
        &[
            "repo:datasets/models/anatomical.toml",
            "repo:datasets/models/hinge.toml",
        ],
        true,
        &[
            "line",
            "link",
            "joint",
            "motion",
            "marker",
            "coordinate",
            "table",
            "field",
            "key",
        ],
        |bytes, name| match std::str::from_utf8(bytes) {
            Err(e) => Outcome::Refused(format!("{name}: {e}")),
            Ok(text) => match ModelFile::parse(text, name) {
                Ok(f) => check_model(f, name),
                Err(e) => Outcome::Refused(e.to_string()),
            },
        },
    );
}

#[test]
fn marker_set_reader() {
    fuzz(
        "markerset",
        &[
            "repo:datasets/markersets/plug-in-gait.toml",
            "repo:datasets/markersets/gait2354.toml",
        ],
        true,
        &["line", "marker", "weight", "key", "field", "label"],
        |bytes, name| match std::str::from_utf8(bytes) {
            Err(e) => Outcome::Refused(format!("{name}: {e}")),
            Ok(text) => match anatomik::ik::MarkerSet::parse(text, name) {
                Ok(_) => Outcome::Read(Ok(())),
                Err(e) => Outcome::Refused(e.to_string()),
            },
        },
    );
}

#[test]
fn osim_reader() {
    fuzz(
        "osim",
        &[
            "opensim_gait2354/subject01_simbody.osim",
            "opensim_gait2354/gait2354_simbody.osim",
        ],
        true,
        &[
            "line",
            "element",
            "body",
            "joint",
            "coordinate",
            "marker",
            "function",
            "xml",
            "position",
        ],
        |bytes, name| match std::str::from_utf8(bytes) {
            Err(e) => Outcome::Refused(format!("{name}: {e}")),
            Ok(text) => match osim::parse_osim(text, name) {
                Ok((f, _)) => check_model(f, name),
                Err(e) => Outcome::Refused(e.to_string()),
            },
        },
    );
}

#[test]
fn biomod_reader() {
    fuzz(
        "biomod",
        &[
            "biorbd/walker_fixed_nomesh.bioMod",
            "biorbd/leg_with_ghost_parents.bioMod",
        ],
        true,
        &[
            "line",
            "segment",
            "marker",
            "element",
            "token",
            "link",
            "joint",
            "coordinate",
            "motion",
        ],
        |bytes, name| match biomod::parse_biomod(
            &String::from_utf8_lossy(bytes),
            name,
            &Default::default(),
        ) {
            Ok((f, _)) => check_model(f, name),
            Err(e) => Outcome::Refused(e.to_string()),
        },
    );
}

#[test]
fn ik_setup_reader() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/datasets/opensim_gait2354");
    fuzz(
        "setup",
        &["opensim_gait2354/subject01_Setup_IK.xml"],
        true,
        &[
            "line",
            "element",
            "task",
            "weight",
            "xml",
            "position",
            "marker",
            "coordinate",
        ],
        |bytes, name| match std::str::from_utf8(bytes) {
            Err(e) => Outcome::Refused(format!("{name}: {e}")),
            Ok(text) => match opensim_setup::parse_ik_setup(text, name, &dir) {
                Ok(_) => Outcome::Read(Ok(())),
                Err(e) => Outcome::Refused(e.to_string()),
            },
        },
    );
}
