//! Issue #15 (speed): DOF-less links folded into constant transforms at figure build. The
//! folded figure must give every link's pose, every marker and the Jacobian exactly as a walk
//! over all links would.

use anatomik::io::biomod::{BiomodOptions, read_biomod};
use anatomik::io::osim::read_osim;
use anatomik::kinematics::forward_kinematics;
use anatomik::math::Iso3;
use anatomik::model::{Figure, LinkId};

fn biomod(rel: &str) -> Option<Figure> {
    let p = crate::common::data(rel)?;
    let (file, _) = read_biomod(&p, &BiomodOptions::default()).unwrap();
    Some(file.build(rel).unwrap().0)
}

fn osim(rel: &str) -> Option<Figure> {
    let p = crate::common::data(rel)?;
    let (file, _) = read_osim(&p).unwrap();
    Some(file.build(rel).unwrap().0)
}

/// Every link's pose by the unfolded recursion `world_from_parent · parent_from_joint · M ·
/// joint_from_child` over all links (the definition in `Joint`'s docs), against the folded
/// forward kinematics; markers against `world_from_link · offset`. Returns the largest
/// translation difference (m) and rotation difference (rad).
fn unfolded_difference(fig: &Figure, q: &[f64]) -> (f64, f64) {
    let mut data = fig.data();
    forward_kinematics(fig, &mut data, q);
    let mut world: Vec<Iso3> = Vec::with_capacity(fig.links().len());
    let (mut dt, mut dr) = (0.0_f64, 0.0_f64);
    for (l, (link, joint)) in fig.links().iter().zip(fig.joints()).enumerate() {
        let parent = link.parent.map_or(*fig.world_from_figure(), |p| world[p.index()]);
        let x = parent
            * joint.parent_from_joint
            * data.joint_motion(LinkId(l as u32))
            * joint.joint_from_child;
        let folded = data.world_from_link(LinkId(l as u32));
        dt = dt.max((x.translation.vector - folded.translation.vector).norm());
        dr = dr.max(x.rotation.angle_to(&folded.rotation));
        world.push(x);
    }
    for (k, m) in fig.markers().iter().enumerate() {
        let p = world[m.link.index()] * nalgebra::Point3::from(m.offset);
        dt = dt.max((p.coords - data.markers()[k]).norm());
    }
    (dt, dr)
}

fn check(fig: &Figure, moving: usize) {
    assert_eq!(fig.moving_links(), moving, "{}: moving links", fig.name());
    // 20 configurations spread over the ranges (a low-discrepancy sequence: repeatable).
    for k in 0..20 {
        let u: Vec<f64> = (0..fig.nq())
            .map(|i| ((k * fig.nq() + i) as f64 * 0.618_033_988_75).fract())
            .collect();
        let q = crate::kinematics::sample(fig, &u);
        let (dt, dr) = unfolded_difference(fig, &q);
        // Folding reassociates products of isometries: rounding only (≈ 1e-16 per product).
        assert!(dt < 1e-12 && dr < 1e-12, "{}: folded poses differ by {dt:e} m, {dr:e} rad", fig.name());
        crate::kinematics::check_jacobian(fig, &q).unwrap_or_else(|e| panic!("{}: {e}", fig.name()));
    }
}

#[test]
fn issue_0015_folded_walker_matches_the_unfolded_walk() {
    let Some(fig) = biomod("biorbd/walker_fixed_nomesh.bioMod") else {
        return;
    };
    assert_eq!(fig.links().len(), 196);
    check(&fig, MOVING_WALKER);
}

/// Of the walker's 196 links, those whose joint has a motion.
const MOVING_WALKER: usize = 18;

#[test]
fn issue_0015_folded_leg_with_ghost_parents_matches_the_unfolded_walk() {
    let Some(fig) = biomod("biorbd/leg_with_ghost_parents.bioMod") else {
        return;
    };
    check(&fig, 4);
}

#[test]
fn issue_0015_folded_subject01_matches_the_unfolded_walk() {
    let Some(fig) = osim("opensim_gait2354/subject01_simbody.osim") else {
        return;
    };
    check(&fig, 12);
}

#[test]
fn issue_0015_builtin_figures_fold_nothing_they_move() {
    for fig in crate::kinematics::figures() {
        let moving = fig.joints().iter().filter(|j| !j.motions.is_empty()).count();
        check(&fig, moving);
    }
}
