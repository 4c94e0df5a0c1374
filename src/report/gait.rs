//! Gait cycles from marker data, for plotting residuals over the cycle.
//!
//! Heel strikes by the coordinate-based method of Zeni, Richards & Higginson (2008, *Gait &
//! Posture* 27:710): a heel strike is a maximum of the heel's forward position relative to the
//! pelvis centroid, along the walking direction (the pelvis' horizontal displacement over the
//! trial). Needs overground walking (≥ 0.3 m of pelvis travel); on a treadmill it finds nothing.

use std::ops::Range;

use serde::{Deserialize, Serialize};

use crate::io::MarkerTrajectories;
use crate::math::{Iso3, Real, Vec3};

/// One gait cycle: from a heel strike to the next of the same foot.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GaitCycle {
    /// First sample (index into the solved range).
    pub start: usize,
    /// Last sample (the next heel strike), inclusive.
    pub end: usize,
    /// Start time (s).
    pub start_time: Real,
    /// End time (s).
    pub end_time: Real,
}

/// Heel-strike samples (indices into `frames`) of the heel marker `heel`, with the pelvis
/// markers `pelvis` (point indices of `traj`). Empty when the markers are missing or the
/// subject does not travel.
pub fn heel_strikes(
    traj: &MarkerTrajectories,
    world_from_lab: &Iso3,
    frames: Range<usize>,
    heel: usize,
    pelvis: &[usize],
) -> Vec<usize> {
    let world = |f: usize, p: usize| {
        traj.get(f, p)
            .map(|v| world_from_lab * nalgebra::Point3::from(v))
    };
    let centroid: Vec<Option<Vec3>> = frames
        .clone()
        .map(|f| {
            let pts: Vec<Vec3> = pelvis
                .iter()
                .filter_map(|&p| world(f, p))
                .map(|p| p.coords)
                .collect();
            (pts.len() == pelvis.len() && !pts.is_empty())
                .then(|| pts.iter().sum::<Vec3>() / pts.len() as Real)
        })
        .collect();
    let (Some(first), Some(last)) = (
        centroid.iter().flatten().next(),
        centroid.iter().flatten().last(),
    ) else {
        return Vec::new();
    };
    // World Y is up: the walking direction is horizontal.
    let mut d = last - first;
    d.y = 0.0;
    if d.norm() < 0.3 {
        return Vec::new();
    }
    let d = d / d.norm();
    let s: Vec<Real> = frames
        .clone()
        .zip(&centroid)
        .map(|(f, c)| match (world(f, heel), c) {
            (Some(h), Some(c)) => (h.coords - c).dot(&d),
            _ => Real::NAN,
        })
        .collect();
    let w = ((0.25 * traj.rate_hz).round() as usize).max(1);
    super::events::maxima(&s, w)
}

/// Consecutive heel strikes as cycles, keeping those between 0.4 s and 2.5 s long.
pub fn cycles(strikes: &[usize], time: &[Real]) -> Vec<GaitCycle> {
    strikes
        .windows(2)
        .filter_map(|w| {
            let (a, b) = (w[0], w[1]);
            let (ta, tb) = (*time.get(a)?, *time.get(b)?);
            (0.4..=2.5).contains(&(tb - ta)).then_some(GaitCycle {
                start: a,
                end: b,
                start_time: ta,
                end_time: tb,
            })
        })
        .collect()
}
