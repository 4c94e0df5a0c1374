//! Algorithms over `(&Figure, &mut FigureData, &q)`: forward kinematics, marker positions and
//! the exact marker Jacobian (`docs/model.md` §4–§5).
//!
//! ```
//! use anatomik::model::Figure;
//! use anatomik::kinematics::{forward_kinematics, marker_jacobian};
//! let fig = Figure::builtin("anatomical").unwrap();
//! let mut data = fig.data();
//! let q = fig.default_q();
//! forward_kinematics(&fig, &mut data, q.as_slice());
//! let mut jac = nalgebra::DMatrix::zeros(3 * fig.markers().len(), fig.nq());
//! marker_jacobian(&fig, &data, &mut jac);
//! let rasi = data.marker(fig.marker_id("RASI").unwrap());
//! assert!(rasi.y > 0.5);
//! ```
//!
//! No function here allocates: [`FigureData`] holds every buffer, sized once by
//! [`Figure::data`].

mod readout;

pub use readout::{
    SecondaryValue, cardan_angles, joint_readouts, secondary_values, secondary_values_into,
};

use nalgebra::{Dim, Matrix, RawStorageMut, Translation3, U3};

use crate::math::{Iso3, Real, Twist, Vec3, exp_so3, so3_left_jacobian};
use crate::model::{Driver, Figure, Geometry, LinkId, MarkerId, MotionKind};

/// Caller-owned kinematic state of one figure: link poses, motion values, the world twist of
/// every DOF and marker positions. Create with [`Figure::data`]; reuse across frames.
#[derive(Clone, Debug)]
pub struct FigureData {
    /// World pose of every moving link (folded links' entries are unused: see
    /// [`FigureData::world_from_link`]), then of the figure frame (constant), so that an anchor
    /// is always an index.
    pub(crate) world_from_link: Vec<Iso3>,
    /// A copy of the figure's folding (anchor and `anchor_from_link` per link), refreshed
    /// by [`forward_kinematics`] when the figure's folding changed (`fold_id`).
    placement: Vec<(u32, Iso3)>,
    fold_id: u64,
    /// Per joint, the motion transform `M = M_1 ⋯ M_k` (joint frame → moved frame).
    pub(crate) joint_motion: Vec<Iso3>,
    /// Per motion, its value (spherical motions: the rotation angle).
    pub(crate) motion_values: Vec<Real>,
    /// Per DOF: the world twist of the motion per unit of its coordinate (the unit twist of
    /// the motion scaled by d(value)/d(coordinate)).
    pub(crate) dof_twist: Vec<Twist>,
    pub(crate) markers: Vec<Vec3>,
    /// Per coupled coordinate ([`Figure::dependents`]), its value.
    pub(crate) dependent_values: Vec<Real>,
    /// Per elevation source: the elevation (rad) and its gradient with respect to the
    /// spherical motion's three coordinates.
    pub(crate) elevations: Vec<(Real, Vec3)>,
}

impl Figure {
    /// A fresh [`FigureData`] sized for this figure.
    pub fn data(&self) -> FigureData {
        FigureData {
            world_from_link: (0..self.links.len())
                .map(|_| Iso3::identity())
                .chain([self.world_from_figure])
                .collect(),
            placement: self.folding.placement.clone(),
            fold_id: self.folding.id,
            joint_motion: vec![Iso3::identity(); self.links.len()],
            motion_values: vec![0.0; self.motions.len()],
            dof_twist: vec![Twist::ZERO; self.dofs.len()],
            markers: vec![Vec3::zeros(); self.markers.len()],
            dependent_values: vec![0.0; self.dependents.len()],
            elevations: vec![(0.0, Vec3::zeros()); self.elevation_sources.len()],
        }
    }
}

impl FigureData {
    /// World pose of a link (after [`forward_kinematics`]). A folded (DOF-less) link's pose is
    /// composed here from its anchor's and a constant, so every link has one.
    pub fn world_from_link(&self, link: LinkId) -> Iso3 {
        let (anchor, anchor_from_link) = &self.placement[link.index()];
        if *anchor == link.0 {
            self.world_from_link[link.index()]
        } else {
            self.world_from_link[*anchor as usize] * anchor_from_link
        }
    }

    /// The motion transform of the joint carrying `link`, in its joint frame.
    pub fn joint_motion(&self, link: LinkId) -> &Iso3 {
        &self.joint_motion[link.index()]
    }

    /// World position of a marker (after [`forward_kinematics`]).
    pub fn marker(&self, marker: MarkerId) -> Vec3 {
        self.markers[marker.index()]
    }

    /// World positions of every marker, in model order.
    pub fn markers(&self) -> &[Vec3] {
        &self.markers
    }

    /// Value of every motion (radians or metres), in model order.
    pub fn motion_values(&self) -> &[Real] {
        &self.motion_values
    }

    /// Value of every coupled coordinate ([`Figure::dependents`], radians or metres).
    pub fn dependent_values(&self) -> &[Real] {
        &self.dependent_values
    }
    /// The elevation (rad) of every elevation source of the figure
    /// ([`Figure::elevation_sources`]), with its gradient with respect to the spherical
    /// motion's coordinates.
    pub fn elevations(&self) -> &[(Real, Vec3)] {
        &self.elevations
    }
}

/// The elevation `e = ∠(a, R(r) a)` of the rotation vector `r` about the unit axis `a`, and
/// `∂e/∂r` (`docs/model.md` §2): with `b = R a` and `n̂ = (a × b)/|a × b|`,
/// `∂e/∂r_k = n̂ · J_l(r) e_k`. At `e = 0` (and `π`) the elevation is not differentiable (a
/// cone); the gradient is returned as zero there, which is exact for laws with zero slope at
/// the ends.
pub fn elevation_of(r: &Vec3, a: &Vec3) -> (Real, Vec3) {
    let b = exp_so3(r) * a;
    let n = a.cross(&b);
    let s = n.norm();
    let e = s.atan2(a.dot(&b));
    if s < 1e-12 {
        return (e, Vec3::zeros());
    }
    let jl = so3_left_jacobian(r);
    (e, jl.transpose() * (n / s))
}

/// Forward kinematics: the world pose of every link, the value and world twist of every
/// motion, and every marker position, for the configuration `q` (length `fig.nq()`).
///
/// # Panics
/// If `q.len() != fig.nq()` or `data` was made for another figure.
pub fn forward_kinematics(fig: &Figure, data: &mut FigureData, q: &[Real]) {
    assert_eq!(
        q.len(),
        fig.nq(),
        "q has {} entries, the figure {} coordinates",
        q.len(),
        fig.nq()
    );
    for (k, src) in fig.elevation_sources.iter().enumerate() {
        let [a, b, c] = src.coordinates;
        let r = Vec3::new(q[a.index()], q[b.index()], q[c.index()]);
        data.elevations[k] = elevation_of(&r, &src.axis);
    }
    if data.fold_id != fig.folding.id {
        // The figure was rescaled in place (or `data` was made for a copy before): take its
        // folding (same sizes: no allocation) and its figure frame.
        data.placement.clear();
        data.placement.extend_from_slice(&fig.folding.placement);
        data.fold_id = fig.folding.id;
        if let Some(last) = data.world_from_link.last_mut() {
            *last = fig.world_from_figure;
        }
    }
    // Only the moving joints: DOF-less links are folded into each joint's placement on the
    // anchor of its parent (`Figure::folding`).
    for &(l, anchor, anchor_from_joint) in &fig.folding.moving {
        let l = l as usize;
        let joint = &fig.joints[l];
        let world_from_joint = data.world_from_link[anchor as usize] * anchor_from_joint;
        // `x` is the world pose of the frame before the current motion.
        let mut x = world_from_joint;
        for mi in joint.motions.start as usize..joint.motions.end as usize {
            let dof = fig.motion_dofs[mi] as usize;
            match &fig.motions[mi].kind {
                MotionKind::Scalar { geometry, driver } => {
                    let (input, gradient) = match driver {
                        Driver::Elevation { source, .. } => data.elevations[*source as usize],
                        _ => (q[driver.coordinates()[0].index()], Vec3::zeros()),
                    };
                    let (v, rate) = driver.eval(input);
                    data.motion_values[mi] = v;
                    let (m, local) = match geometry {
                        Geometry::Rotation(s) => (s.transform(v), s.unit_twist()),
                        Geometry::Translation(a) => (
                            Iso3::from_parts(
                                Translation3::from(a.into_inner() * v),
                                nalgebra::UnitQuaternion::identity(),
                            ),
                            Twist {
                                angular: Vec3::zeros(),
                                linear: a.into_inner(),
                            },
                        ),
                        Geometry::Helical(t) => t.eval(v),
                    };
                    let world = local.transformed(&x);
                    if let Driver::Elevation { .. } = driver {
                        for k in 0..3 {
                            data.dof_twist[dof + k] = world.scaled(rate * gradient[k]);
                        }
                    } else {
                        data.dof_twist[dof] = world.scaled(rate);
                    }
                    x *= m;
                }
                MotionKind::Spherical { coordinates } => {
                    let r = Vec3::new(
                        q[coordinates[0].index()],
                        q[coordinates[1].index()],
                        q[coordinates[2].index()],
                    );
                    let jl = so3_left_jacobian(&r);
                    data.motion_values[mi] = r.norm();
                    for k in 0..3 {
                        let local = Twist {
                            angular: jl.column(k).into_owned(),
                            linear: Vec3::zeros(),
                        };
                        data.dof_twist[dof + k] = local.transformed(&x);
                    }
                    x *= Iso3::from_parts(Translation3::identity(), exp_so3(&r));
                }
            }
        }
        data.joint_motion[l] = world_from_joint.inv_mul(&x);
        data.world_from_link[l] = x * joint.joint_from_child;
    }
    for (v, d) in data.dependent_values.iter_mut().zip(&fig.dependents) {
        *v = d.law.eval(q[d.independent.index()]).0;
    }
    for (k, &(anchor, offset)) in fig.folding.markers.iter().enumerate() {
        data.markers[k] =
            (data.world_from_link[anchor as usize] * nalgebra::Point3::from(offset)).coords;
    }
}

/// The 3 × nq Jacobian of one marker's world position with respect to the primary
/// coordinates, written into `out` (overwritten). Exact: it goes through the active helical
/// step and the coupling laws' derivatives (chain rule).
///
/// Requires a prior [`forward_kinematics`] on `data`.
pub fn marker_jacobian_into<C: Dim, S: RawStorageMut<Real, U3, C>>(
    fig: &Figure,
    data: &FigureData,
    marker: MarkerId,
    out: &mut Matrix<Real, U3, C, S>,
) {
    out.fill(0.0);
    let x = data.markers[marker.index()];
    let link = fig.markers[marker.index()].link;
    for d in fig.support(link) {
        let c = fig.dofs[d].coordinate.index();
        let v = data.dof_twist[d].velocity_at(&x);
        for r in 0..3 {
            out[(r, c)] += v[r];
        }
    }
}

/// The (3 · markers) × nq Jacobian of every marker position (rows `3k..3k+3` for marker `k`),
/// written into `out`, which must have that shape.
///
/// # Panics
/// If `out` has the wrong shape.
pub fn marker_jacobian(fig: &Figure, data: &FigureData, out: &mut nalgebra::DMatrix<Real>) {
    assert_eq!(
        out.shape(),
        (3 * fig.markers.len(), fig.nq()),
        "Jacobian buffer has the wrong shape"
    );
    let nrows = out.nrows();
    let buf = out.as_mut_slice(); // column-major
    buf.fill(0.0);
    // One loop per way of listing a support, so that the common one (a slice per marker)
    // compiles exactly as a plain slice loop.
    match fig.flat_supports() {
        Some(flat) => {
            for (k, m) in fig.markers.iter().enumerate() {
                let x = data.markers[k];
                for &d in flat.of(m.link) {
                    add_dof(fig, data, buf, nrows, k, &x, d as usize);
                }
            }
        }
        None => {
            for (k, m) in fig.markers.iter().enumerate() {
                let x = data.markers[k];
                for d in fig.support(m.link) {
                    add_dof(fig, data, buf, nrows, k, &x, d);
                }
            }
        }
    }
}

/// Adds DOF `d`'s contribution to the rows of marker `k` (at `x`) of a column-major Jacobian.
#[inline(always)]
fn add_dof(
    fig: &Figure,
    data: &FigureData,
    buf: &mut [Real],
    nrows: usize,
    k: usize,
    x: &Vec3,
    d: usize,
) {
    let v = data.dof_twist[d].velocity_at(x);
    let i = fig.dofs[d].coordinate.index() * nrows + 3 * k;
    let dst = &mut buf[i..i + 3];
    dst[0] += v.x;
    dst[1] += v.y;
    dst[2] += v.z;
}

/// The non-zero Jacobian contributions of one marker: `(coordinate, ∂x/∂q_c contribution)` for
/// every motion DOF between the figure frame and the marker's link. Contributions of one
/// coordinate (several motions it drives) come separately and sum to the column.
///
/// This is the building block for problem-specific Jacobians (weighted, projected, restricted
/// to free coordinates) that need no intermediate buffer. Requires a prior
/// [`forward_kinematics`].
#[inline]
pub fn marker_dofs<'a>(
    fig: &'a Figure,
    data: &'a FigureData,
    marker: MarkerId,
) -> impl Iterator<Item = (crate::model::CoordId, Vec3)> + 'a {
    let x = data.markers[marker.index()];
    let link = fig.markers[marker.index()].link;
    fig.support(link)
        .map(move |d| (fig.dofs[d].coordinate, data.dof_twist[d].velocity_at(&x)))
}

/// The non-zero Jacobian contributions of a point `x` (world) fixed on `link`: as
/// [`marker_dofs`], for a point that is not one of the figure's markers (a marker whose offset
/// a calibration is still moving). Requires a prior [`forward_kinematics`].
///
/// ```
/// use anatomik::model::Figure;
/// use anatomik::kinematics::{forward_kinematics, marker_dofs, point_dofs};
/// let fig = Figure::builtin("hinge").unwrap();
/// let mut data = fig.data();
/// forward_kinematics(&fig, &mut data, fig.default_q().as_slice());
/// let m = fig.marker_id("RKNE").unwrap();
/// let link = fig.markers()[m.index()].link;
/// let a: Vec<_> = marker_dofs(&fig, &data, m).collect();
/// let b: Vec<_> = point_dofs(&fig, &data, link, data.marker(m)).collect();
/// assert_eq!(a, b);
/// ```
#[inline]
pub fn point_dofs<'a>(
    fig: &'a Figure,
    data: &'a FigureData,
    link: LinkId,
    x: Vec3,
) -> impl Iterator<Item = (crate::model::CoordId, Vec3)> + 'a {
    fig.support(link)
        .map(move |d| (fig.dofs[d].coordinate, data.dof_twist[d].velocity_at(&x)))
}
