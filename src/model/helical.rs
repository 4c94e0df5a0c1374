//! The piecewise instantaneous helical axis (paper §3, `docs/model.md` §3).
//!
//! A table of knots `θ_0 < … < θ_n` of the joint coordinate, and for each step `k+1` between
//! `θ_k` and `θ_{k+1}` a screw axis (unit axis `u`, point `p`) with the screw angle `φ` and the
//! slide `d` that the full step performs. Axes are given in the joint frame (the parent side),
//! so steps compose by left-multiplication. With the precomputed knot poses
//! `K_k = S_k(1) ⋯ S_1(1) K_0`,
//!
//! ```text
//! T(θ) = S_{k+1}(f) · K_k,   f = (θ − θ_k) / (θ_{k+1} − θ_k),
//! ```
//!
//! where `S(f)` is the screw motion by `f·φ` with slide `f·d`: each segment maps the coordinate
//! linearly onto its own screw angle. The paper's example, 32° with 5° knots, is six precomputed
//! steps (`K_6`) and then 2° about axis 7. Outside the table the first/last screw continues.

use crate::math::{Iso3, Real, Screw, Twist, screw_from_iso};

/// One step of a helical table.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HelicalStep {
    /// The screw axis of this step (its `pitch` is `slide / angle`, informative).
    pub screw: Screw,
    /// Screw rotation over the full step (radians).
    pub angle: Real,
    /// Translation along the axis over the full step (metres).
    pub slide: Real,
}

/// Why a helical table is invalid.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum HelicalError {
    /// Fewer than two knots.
    #[error("a helical table needs at least 2 knots, got {0}")]
    TooFewKnots(usize),
    /// `steps.len() != knots.len() − 1`.
    #[error("{knots} knots need {} steps, got {steps}", knots - 1)]
    StepCount {
        /// Knots given.
        knots: usize,
        /// Steps given.
        steps: usize,
    },
    /// Knots not strictly increasing.
    #[error("knots must increase strictly: knot {index} ({value}) ≤ knot {} ({previous})", index - 1)]
    NotIncreasing {
        /// Index of the offending knot.
        index: usize,
        /// Its value.
        value: Real,
        /// The previous knot.
        previous: Real,
    },
    /// A number is not finite.
    #[error("step {0} has a non-finite value")]
    NotFinite(usize),
    /// More steps than [`MAX_HELICAL_STEPS`](crate::limits::MAX_HELICAL_STEPS).
    #[error("{steps} steps, more than the {limit} a helical table may have")]
    TooManySteps {
        /// Steps given.
        steps: usize,
        /// The limit.
        limit: usize,
    },
}

fn too_many(steps: usize) -> Result<(), HelicalError> {
    let limit = crate::limits::MAX_HELICAL_STEPS;
    if steps > limit {
        return Err(HelicalError::TooManySteps { steps, limit });
    }
    Ok(())
}

/// A piecewise helical axis table with its precomputed knot poses.
#[derive(Clone, Debug, PartialEq)]
pub struct HelicalTable {
    knots: Vec<Real>,
    steps: Vec<HelicalStep>,
    /// `K_k`, the pose at knot `k` (`K_0` = the base pose).
    poses: Vec<Iso3>,
    /// Per step: the unit-coordinate twist `(φ u, φ p × u + d u) / Δθ` in the joint frame.
    twists: Vec<Twist>,
}

impl HelicalTable {
    /// Builds a table from knots, steps and the pose at the first knot.
    ///
    /// # Errors
    /// [`HelicalError`] when knots and steps do not fit together.
    pub fn new(
        knots: Vec<Real>,
        steps: Vec<HelicalStep>,
        base: Iso3,
    ) -> Result<HelicalTable, HelicalError> {
        if knots.len() < 2 {
            return Err(HelicalError::TooFewKnots(knots.len()));
        }
        too_many(steps.len())?;
        if steps.len() != knots.len() - 1 {
            return Err(HelicalError::StepCount {
                knots: knots.len(),
                steps: steps.len(),
            });
        }
        if let Some(i) = (1..knots.len())
            .find(|&i| knots[i].partial_cmp(&knots[i - 1]) != Some(std::cmp::Ordering::Greater))
        {
            return Err(HelicalError::NotIncreasing {
                index: i,
                value: knots[i],
                previous: knots[i - 1],
            });
        }
        for (i, s) in steps.iter().enumerate() {
            let finite = s.angle.is_finite()
                && s.slide.is_finite()
                && s.screw.point.iter().all(|v| v.is_finite())
                && s.screw.axis.iter().all(|v| v.is_finite());
            if !finite {
                return Err(HelicalError::NotFinite(i));
            }
        }
        let mut poses = Vec::with_capacity(knots.len());
        poses.push(base);
        for s in &steps {
            let next =
                s.screw.transform_with_slide(s.angle, s.slide) * poses.last().expect("non-empty");
            poses.push(next);
        }
        let twists = steps
            .iter()
            .zip(knots.windows(2))
            .map(|(s, w)| {
                let dt = w[1] - w[0];
                let u = s.screw.axis.into_inner();
                Twist {
                    angular: u * (s.angle / dt),
                    linear: (s.screw.point.cross(&u) * s.angle + u * s.slide) / dt,
                }
            })
            .collect();
        Ok(HelicalTable {
            knots,
            steps,
            poses,
            twists,
        })
    }

    /// Derives a table that passes exactly through `poses[k]` at `knots[k]`: each step is the
    /// screw motion of `poses[k+1] · poses[k]⁻¹` (the finite helical axis of the step, in the
    /// joint frame).
    ///
    /// # Errors
    /// [`HelicalError`] when the knots are invalid or the counts differ.
    pub fn from_poses(knots: Vec<Real>, poses: &[Iso3]) -> Result<HelicalTable, HelicalError> {
        if poses.len() != knots.len() {
            return Err(HelicalError::StepCount {
                knots: knots.len(),
                steps: poses.len().saturating_sub(1),
            });
        }
        if poses.is_empty() {
            return Err(HelicalError::TooFewKnots(0));
        }
        too_many(poses.len() - 1)?;
        let steps = poses
            .windows(2)
            .map(|w| {
                let m = screw_from_iso(&(w[1] * w[0].inverse()));
                HelicalStep {
                    screw: m.screw,
                    angle: m.angle,
                    slide: m.slide,
                }
            })
            .collect();
        HelicalTable::new(knots, steps, poses[0])
    }

    /// The knots `θ_0 … θ_n`.
    pub fn knots(&self) -> &[Real] {
        &self.knots
    }

    /// The steps (one fewer than knots).
    pub fn steps(&self) -> &[HelicalStep] {
        &self.steps
    }

    /// The precomputed knot poses `K_k`.
    pub fn knot_poses(&self) -> &[Iso3] {
        &self.poses
    }

    /// The base pose `K_0` at the first knot.
    pub fn base(&self) -> &Iso3 {
        &self.poses[0]
    }

    /// Sets this table to `base` with every length multiplied by `s` (step points, slides and
    /// pitches, the base translation and so every knot pose's translation, and the twists'
    /// linear parts), in place and without allocating. Every translation of the table is
    /// linear in its lengths, so the scaled table is the table of the scaled steps.
    /// `self` must be a copy of `base`; returns `false`, leaving it unchanged, when the step
    /// counts differ.
    pub fn scale_lengths_from(&mut self, base: &HelicalTable, s: Real) -> bool {
        if self.steps.len() != base.steps.len() {
            return false;
        }
        for (dst, src) in self.steps.iter_mut().zip(&base.steps) {
            dst.screw.point = src.screw.point * s;
            dst.screw.pitch = src.screw.pitch * s;
            dst.slide = src.slide * s;
        }
        for (dst, src) in self.poses.iter_mut().zip(&base.poses) {
            dst.translation.vector = src.translation.vector * s;
        }
        for (dst, src) in self.twists.iter_mut().zip(&base.twists) {
            dst.linear = src.linear * s;
        }
        true
    }

    /// The step index active at `theta`: `k` such that `θ_k ≤ θ < θ_{k+1}`, clamped to the table
    /// (the first step continues below `θ_0`, the last above `θ_n`).
    #[inline]
    pub fn segment(&self, theta: Real) -> usize {
        let n = self.steps.len();
        // Uniform tables (the common case) resolve in O(1) arithmetic; others by bisection.
        let k = self.knots.partition_point(|&x| x <= theta);
        k.saturating_sub(1).min(n - 1)
    }

    /// The pose `T(θ)` and the unit-coordinate twist `dT/dθ · T⁻¹` (in the joint frame).
    #[inline]
    pub fn eval(&self, theta: Real) -> (Iso3, Twist) {
        let k = self.segment(theta);
        let s = &self.steps[k];
        let f = (theta - self.knots[k]) / (self.knots[k + 1] - self.knots[k]);
        let t = s.screw.transform_with_slide(f * s.angle, f * s.slide) * self.poses[k];
        (t, self.twists[k])
    }

    /// The range covered by the table.
    pub fn domain(&self) -> (Real, Real) {
        (self.knots[0], *self.knots.last().expect("≥ 2 knots"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{DEG, Vec3};
    use approx::assert_relative_eq;
    use nalgebra::Unit;

    /// The paper's worked example (§3): axes every 5° from 0° to 60°; 32° is six precomputed 5°
    /// steps about axes 1–6, then 2° about axis 7.
    #[test]
    fn paper_example_32_degrees_is_six_steps_plus_two() {
        let knots: Vec<Real> = (0..=12).map(|k| (5 * k) as Real * DEG).collect();
        let steps: Vec<HelicalStep> = (0..12)
            .map(|k| {
                let tilt = (k as Real) * 1.5 * DEG;
                let axis = Unit::new_normalize(Vec3::new(tilt.sin(), 0.1, tilt.cos()));
                HelicalStep {
                    screw: Screw {
                        axis,
                        point: Vec3::new(0.001 * k as Real, -0.002, 0.0),
                        pitch: 0.0,
                    },
                    angle: 5.0 * DEG,
                    slide: 0.0001,
                }
            })
            .collect();
        let table = HelicalTable::new(knots, steps.clone(), Iso3::identity()).unwrap();
        let (t, _) = table.eval(32.0 * DEG);
        assert_eq!(
            table.segment(32.0 * DEG),
            6,
            "32° falls in step 7 (index 6)"
        );
        // Explicitly: six full steps about axes 1–6, then 2° about axis 7 (2/5 of its slide).
        let mut expected = Iso3::identity();
        for s in &steps[..6] {
            expected = s.screw.transform_with_slide(s.angle, s.slide) * expected;
        }
        expected = steps[6]
            .screw
            .transform_with_slide(2.0 * DEG, 0.4 * steps[6].slide)
            * expected;
        assert_relative_eq!(
            t.to_homogeneous(),
            expected.to_homogeneous(),
            epsilon = 1e-14
        );
    }

    #[test]
    fn from_poses_is_exact_at_knots() {
        let knots: Vec<Real> = (0..5).map(|k| k as Real * 0.1).collect();
        let poses: Vec<Iso3> = knots
            .iter()
            .map(|&q| {
                Iso3::new(
                    Vec3::new(0.01 * q, 0.002 * q * q, 0.0),
                    Vec3::new(0.1 * q, 0.3 * q * q, q),
                )
            })
            .collect();
        let table = HelicalTable::from_poses(knots.clone(), &poses).unwrap();
        for (q, p) in knots.iter().zip(&poses) {
            let (t, _) = table.eval(*q);
            assert_relative_eq!(t.to_homogeneous(), p.to_homogeneous(), epsilon = 1e-13);
        }
    }

    #[test]
    fn rejects_non_increasing_knots_and_wrong_step_count() {
        let step = HelicalStep {
            screw: Screw::rotation(Vec3::z_axis(), Vec3::zeros()),
            angle: 0.1,
            slide: 0.0,
        };
        assert!(matches!(
            HelicalTable::new(vec![0.0, 0.2, 0.1], vec![step; 2], Iso3::identity()),
            Err(HelicalError::NotIncreasing { index: 2, .. })
        ));
        assert!(matches!(
            HelicalTable::new(vec![0.0, 0.1, 0.2], vec![step; 1], Iso3::identity()),
            Err(HelicalError::StepCount { .. })
        ));
    }
}
