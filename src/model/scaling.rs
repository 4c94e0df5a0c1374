//! Scaling a built [`Figure`] to a subject: per-link uniform scale factors and joint-origin
//! corrections, applied to a copy of a generic figure in place.
//!
//! The rule is the one `ik::scale_model` applies to a model file (`docs/calibration.md`
//! § What one scale factor scales): the factor `s_k` of link `k` multiplies every length of the
//! joints whose parent is `k` (the joint frame's and child frame's translations, rotation axis
//! points and pitches, helical tables, coupled translations) and the offsets of the markers on
//! `k`. The root joints and primary-coordinate translations are not scaled. A joint-origin
//! correction `c_j` moves joint `j`'s origin to `s_parent · (t_j + c_j)` in its parent, which
//! keeps every length of the joint linear in `s_parent`.
//!
//! [`Figure::rescale_from`] rewrites only these numbers and allocates nothing, so a
//! calibration can scale its figure at every evaluation; [`Figure::scaled`] is the allocating
//! convenience. Both keep the figure's structure, names and ids.

use super::figure::{Driver, Figure, Geometry, MotionKind};
use crate::math::{Real, Vec3};

/// Why a figure cannot be rescaled from another.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ScaleError {
    /// The figure is not a copy of the generic one.
    #[error("the figure is not a copy of {generic:?}: {what} differ")]
    NotACopy {
        /// The generic figure's name.
        generic: String,
        /// What differs.
        what: &'static str,
    },
    /// A scale factor array of the wrong length, or a factor that is not finite and positive.
    #[error("scale factors: {0}")]
    Factors(String),
}

impl Figure {
    /// This figure, a copy of `generic`, set to `generic` with link `k`'s lengths scaled by
    /// `scales[k]` and joint `j`'s origin corrected by `origin_shifts[j]` (metres, in the
    /// parent link frame before scaling; empty for none). See the [module](self)
    /// documentation for what scales. Allocates nothing.
    ///
    /// ```
    /// use anatomik::model::Figure;
    /// let generic = Figure::builtin("hinge").unwrap();
    /// let mut fig = generic.clone();
    /// let femur = generic.link_id("femur_r").unwrap();
    /// let tibia = generic.link_id("tibia_r").unwrap();
    /// let mut s = vec![1.0; generic.links().len()];
    /// s[femur.index()] = 1.1;
    /// fig.rescale_from(&generic, &s, &[]).unwrap();
    /// let knee = |f: &Figure| f.joints()[tibia.index()].parent_from_joint.translation.vector;
    /// assert!((knee(&fig) - knee(&generic) * 1.1).norm() < 1e-15);
    /// ```
    ///
    /// # Errors
    /// [`ScaleError`] when `self` is not a copy of `generic` (its links, motions or markers
    /// differ in number or kind) or the arrays do not have one entry per link, or a factor is
    /// not finite and positive. `self` is then unchanged.
    pub fn rescale_from(
        &mut self,
        generic: &Figure,
        scales: &[Real],
        origin_shifts: &[Vec3],
    ) -> Result<(), ScaleError> {
        let nl = generic.links.len();
        let not_a_copy = |what| ScaleError::NotACopy {
            generic: generic.name.clone(),
            what,
        };
        if self.links.len() != nl || self.joints.len() != generic.joints.len() {
            return Err(not_a_copy("links"));
        }
        if self.motions.len() != generic.motions.len() {
            return Err(not_a_copy("motions"));
        }
        if self.markers.len() != generic.markers.len() {
            return Err(not_a_copy("markers"));
        }
        if scales.len() != nl || !(origin_shifts.is_empty() || origin_shifts.len() == nl) {
            return Err(ScaleError::Factors(format!(
                "{} factors and {} origin shifts for {nl} links",
                scales.len(),
                origin_shifts.len()
            )));
        }
        if let Some(s) = scales.iter().find(|s| !(s.is_finite() && **s > 0.0)) {
            return Err(ScaleError::Factors(format!(
                "{s} is not finite and positive"
            )));
        }
        for (m, g) in self.motions.iter().zip(&generic.motions) {
            let same = match (&m.kind, &g.kind) {
                (
                    MotionKind::Scalar {
                        geometry: a,
                        driver: da,
                    },
                    MotionKind::Scalar {
                        geometry: b,
                        driver: db,
                    },
                ) => {
                    std::mem::discriminant(a) == std::mem::discriminant(b)
                        && std::mem::discriminant(da) == std::mem::discriminant(db)
                }
                (MotionKind::Spherical { .. }, MotionKind::Spherical { .. }) => true,
                _ => false,
            };
            let same = same
                && match (&m.kind, &g.kind) {
                    (
                        MotionKind::Scalar {
                            geometry: Geometry::Helical(a),
                            ..
                        },
                        MotionKind::Scalar {
                            geometry: Geometry::Helical(b),
                            ..
                        },
                    ) => a.steps().len() == b.steps().len(),
                    (
                        MotionKind::Scalar {
                            driver: Driver::Coupled { law: a, .. },
                            ..
                        },
                        MotionKind::Scalar {
                            driver: Driver::Coupled { law: b, .. },
                            ..
                        },
                    ) => a.same_shape(b),
                    _ => true,
                };
            if !same {
                return Err(not_a_copy("motion kinds or sizes"));
            }
        }
        for l in 0..nl {
            let Some(parent) = generic.links[l].parent else {
                continue;
            };
            let s = scales[parent.index()];
            let (gj, j) = (&generic.joints[l], &mut self.joints[l]);
            let shift = origin_shifts.get(l).copied().unwrap_or_else(Vec3::zeros);
            j.parent_from_joint.translation.vector =
                (gj.parent_from_joint.translation.vector + shift) * s;
            j.joint_from_child.translation.vector = gj.joint_from_child.translation.vector * s;
            let range = gj.motions.start as usize..gj.motions.end as usize;
            for mi in range {
                let (
                    MotionKind::Scalar { geometry, driver },
                    MotionKind::Scalar {
                        geometry: g0,
                        driver: d0,
                    },
                ) = (&mut self.motions[mi].kind, &generic.motions[mi].kind)
                else {
                    continue;
                };
                match (geometry, g0) {
                    (Geometry::Rotation(screw), Geometry::Rotation(base)) => {
                        screw.point = base.point * s;
                        screw.pitch = base.pitch * s;
                    }
                    (Geometry::Translation(_), Geometry::Translation(_)) => {
                        // A coupled translation's law gives metres; a primary one's value is a
                        // coordinate and is not scaled.
                        if let (Driver::Coupled { law, .. }, Driver::Coupled { law: base, .. }) =
                            (driver, d0)
                        {
                            let done = law.scale_output_from(base, s);
                            debug_assert!(done, "shapes checked above");
                        }
                    }
                    (Geometry::Helical(table), Geometry::Helical(base)) => {
                        let done = table.scale_lengths_from(base, s);
                        debug_assert!(done, "step counts checked above");
                    }
                    _ => {}
                }
            }
        }
        for (m, g) in self.markers.iter_mut().zip(&generic.markers) {
            m.offset = g.offset * scales[g.link.index()];
        }
        // The folded links' constants and the markers on their anchors (issue #15).
        self.fold();
        Ok(())
    }

    /// A copy of this figure scaled by `scales` (one factor per link) with joint origins
    /// corrected by `origin_shifts` (empty for none): [`rescale_from`](Self::rescale_from) on
    /// a clone.
    ///
    /// # Errors
    /// As [`rescale_from`](Self::rescale_from).
    pub fn scaled(&self, scales: &[Real], origin_shifts: &[Vec3]) -> Result<Figure, ScaleError> {
        let mut f = self.clone();
        f.rescale_from(self, scales, origin_shifts)?;
        Ok(f)
    }
}
