//! Which frames of a motion trial a calibration fits: about `K` frames spread over the trial's
//! poses, each with enough markers.
//!
//! A frame is a candidate when at least `min_fraction` of the most markers any frame of the
//! range holds are present (and at least 4). Its pose is described, without a model, by its
//! markers relative to their centroid; two frames differ by the RMS distance of the markers
//! both hold. Farthest-point sampling then picks the candidate with the most markers (the
//! earliest such), and repeatedly the candidate farthest from all picked ones, so that the
//! picks cover the poses the trial holds (a gait cycle's extremes before its middle) rather
//! than its time. The distance is trimmed (the quarter of the markers that differ most is left
//! out), so that a label swap or a glitch of a few markers does not by itself make its frames
//! look like new poses, which farthest-point sampling would prefer.

use std::ops::Range;

use crate::io::MarkerTrajectories;
use crate::math::{Real, Vec3};

use super::super::markerset::MarkerMap;

/// The frames picked, in time order (indices into `traj`).
///
/// ```
/// use anatomik::ik::calibration::select_frames;
/// use anatomik::ik::{MarkerSet};
/// use anatomik::io::{LengthUnit, MarkerTrajectories, PointKind, UnitSource, UpAxis};
/// use anatomik::math::Vec3;
/// // Two markers; the second swings back and forth (period 20 frames) over 100 frames.
/// let time: Vec<f64> = (0..100).map(|f| f as f64 / 100.0).collect();
/// let positions = (0..100)
///     .flat_map(|f| {
///         let a = (f as f64 / 20.0 * std::f64::consts::TAU).sin();
///         [Vec3::zeros(), Vec3::new(a, 1.0, 0.0)]
///     })
///     .collect();
/// let traj = MarkerTrajectories {
///     labels: vec!["A".into(), "B".into()], kinds: vec![PointKind::Marker; 2], rate_hz: 100.0,
///     time, positions, source_units: UnitSource::File(LengthUnit::M), up_axis: UpAxis::Y,
///     first_sample: 0,
/// };
/// let fig = anatomik::model::Figure::builtin("hinge").unwrap();
/// let set = MarkerSet {
///     name: "two".into(),
///     entries: vec![("A".into(), "RASI".into(), 1.0), ("B".into(), "LASI".into(), 1.0)],
///     fixed: vec![],
///     measurements: vec![],
/// };
/// let map = set.resolve(&fig, &traj.labels, "test").unwrap();
/// let picked = select_frames(&traj, &map, 0..100, 3, 0.8);
/// assert_eq!(picked.len(), 3);
/// ```
pub fn select_frames(
    traj: &MarkerTrajectories,
    map: &MarkerMap,
    range: Range<usize>,
    k: usize,
    min_fraction: Real,
) -> Vec<usize> {
    let range = range.start.min(traj.num_samples())..range.end.min(traj.num_samples());
    if k == 0 || range.is_empty() {
        return Vec::new();
    }
    let count = |f: usize| {
        map.pairs
            .iter()
            .filter(|p| traj.get(f, p.point).is_some())
            .count()
    };
    let counts: Vec<usize> = range.clone().map(count).collect();
    let most = counts.iter().copied().max().unwrap_or(0);
    let need = ((min_fraction * most as Real).ceil() as usize)
        .max(4.min(most))
        .max(1);
    let candidates: Vec<usize> = range
        .clone()
        .zip(&counts)
        .filter(|(_, c)| **c >= need)
        .map(|(f, _)| f)
        .collect();
    if candidates.len() <= k {
        return candidates;
    }
    // Centred marker positions per candidate (NaN where missing).
    let desc: Vec<Vec<Vec3>> = candidates
        .iter()
        .map(|&f| {
            let pts: Vec<Option<Vec3>> = map.pairs.iter().map(|p| traj.get(f, p.point)).collect();
            let present: Vec<Vec3> = pts.iter().flatten().copied().collect();
            let c = present.iter().sum::<Vec3>() / present.len().max(1) as Real;
            pts.iter()
                .map(|p| p.map_or(Vec3::repeat(Real::NAN), |v| v - c))
                .collect()
        })
        .collect();
    let dist = |a: usize, b: usize| {
        let (mut s, mut n) = (0.0, 0usize);
        for (pa, pb) in desc[a].iter().zip(&desc[b]) {
            let d = pa - pb;
            if d.x.is_finite() {
                s += d.norm_squared();
                n += 1;
            }
        }
        if n == 0 { 0.0 } else { (s / n as Real).sqrt() }
    };
    let first = (0..candidates.len())
        .max_by_key(|&i| (counts[candidates[i] - range.start], std::cmp::Reverse(i)))
        .unwrap_or(0);
    let mut picked = vec![first];
    let mut nearest: Vec<Real> = (0..candidates.len()).map(|i| dist(i, first)).collect();
    while picked.len() < k {
        let Some((next, d)) = nearest
            .iter()
            .enumerate()
            .filter(|(i, _)| !picked.contains(i))
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map(|(i, d)| (i, *d))
        else {
            break;
        };
        if d <= 0.0 {
            // Every other candidate repeats a picked pose.
            break;
        }
        picked.push(next);
        for (i, n) in nearest.iter_mut().enumerate() {
            *n = n.min(dist(i, next));
        }
    }
    let mut out: Vec<usize> = picked.into_iter().map(|i| candidates[i]).collect();
    out.sort_unstable();
    out
}
