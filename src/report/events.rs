//! Gait events from marker data: foot strikes and foot offs of both feet by the
//! coordinate-based method of Zeni, Richards & Higginson (2008, *Gait & Posture* 27:710), and
//! joint curves normalised to the gait cycle (0–100 %).
//!
//! - **Foot strike**: a maximum of the heel's position along the walking direction relative to
//!   the pelvis (the centroid of the pelvis markers present in every frame), Zeni's candidate,
//!   then the first sample where the heel is within 3 mm of its stance level (its lowest point
//!   in the next 0.4 s); the ankle marker stands in for a missing heel (Plug-in Gait trials
//!   without `LHEE`/`RHEE`).
//! - **Foot off**: a minimum of the toe's position relative to the pelvis, then the first
//!   sample, from the toe's lowest point in the 0.4 s before, where it is 10 mm above it.
//!
//! The height refinement moves Zeni's foot strikes by +4 frames on average on the Plug-in Gait
//! trials, where the plain method is 5–6 frames early against the stored events
//! (`tests/regression/issue_0016_events.rs`, docs/guide.md § Events).
//!
//! The walking direction is the pelvis' horizontal displacement over the trial when it is at
//! least 0.3 m (overground walking), else (a treadmill, or data in a frame that moves with the
//! subject, as subject01_walk1) the pelvis' forward direction, posterior to anterior markers. An extremum counts when it is the largest (smallest) within
//! ±0.25 s, lies beyond the signal's mean and has data on both sides; events at the trial's
//! first or last 0.25 s are not reported (the window is cut).
//!
//! Markers are found by their trial labels ([`GaitMarkers::find`]), so that the events do not
//! depend on the model: Plug-in Gait (`LHEE`, `LTOE`, `LASI`, `SACR`, …), OpenSim's gait2354
//! (`L.Heel`, `L.Toe.Tip`, `L.ASIS`, `V.Sacral`), Motion Analysis (`L.TO`, `VSAC`).

use std::ops::Range;

use serde::Serialize;

use crate::io::{MarkerTrajectories, PointKind};
use crate::math::{Iso3, Real, Vec3};

/// A foot.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Foot {
    /// Left.
    Left,
    /// Right.
    Right,
}

impl Foot {
    /// `"Left"` / `"Right"`: the C3D EVENT:CONTEXTS of Vicon's convention.
    pub fn context(self) -> &'static str {
        match self {
            Foot::Left => "Left",
            Foot::Right => "Right",
        }
    }
}

/// What happens at an event.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    /// Initial contact (heel strike).
    FootStrike,
    /// Toe off.
    FootOff,
}

impl EventKind {
    /// `"Foot Strike"` / `"Foot Off"`: the C3D EVENT:LABELS of Vicon's convention.
    pub fn label(self) -> &'static str {
        match self {
            EventKind::FootStrike => "Foot Strike",
            EventKind::FootOff => "Foot Off",
        }
    }
}

/// One gait event.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GaitEvent {
    /// Which foot.
    pub foot: Foot,
    /// Strike or off.
    pub kind: EventKind,
    /// Sample index into the trajectories.
    pub sample: usize,
    /// Its time (s, the trajectories' clock).
    pub time: Real,
    /// The marker whose extremum it is.
    pub marker: String,
}

/// The point indices (into the trajectories) of the markers the events need.
#[derive(Clone, Debug, PartialEq)]
pub struct GaitMarkers {
    /// Pelvis markers (ASIS, PSIS, sacrum).
    pub pelvis: Vec<usize>,
    /// Which of `pelvis` are anterior (ASIS): with the others they give the pelvis' forward
    /// direction when the subject does not travel (a treadmill).
    pub anterior: Vec<usize>,
    /// Heel (else ankle) of the left and right foot.
    pub heel: [Option<usize>; 2],
    /// Toe of the left and right foot.
    pub toe: [Option<usize>; 2],
}

/// A label without its subject prefix (`A22:RHEE` → `RHEE`), upper case, split into a side
/// (`L`/`R` as first letter, followed by a separator or not) and the rest.
fn side_and_body(label: &str) -> (Option<Foot>, String) {
    let l = label
        .rsplit(':')
        .next()
        .unwrap_or(label)
        .trim()
        .to_ascii_uppercase();
    let side = match l.chars().next() {
        Some('L') => Some(Foot::Left),
        Some('R') => Some(Foot::Right),
        _ => None,
    };
    match side {
        Some(s) => {
            let rest = l[1..].trim_start_matches(['.', '_', ' ', '-']).to_string();
            (Some(s), rest)
        }
        None => (None, l),
    }
}

impl GaitMarkers {
    /// Finds the markers by label among the trajectories' markers (model outputs are skipped);
    /// `None` without at least two pelvis markers or without a heel (or ankle) and a toe on
    /// some foot.
    ///
    /// ```
    /// use anatomik::report::events::GaitMarkers;
    /// let labels: Vec<String> = ["LASI", "RASI", "SACR", "LHEE", "LTOE", "RANK", "RTOE"]
    ///     .iter().map(|s| s.to_string()).collect();
    /// let m = GaitMarkers::find(&labels, &[]).unwrap();
    /// assert_eq!(m.pelvis, [0, 1, 2]);
    /// assert_eq!(m.heel, [Some(3), Some(5)]); // the right ankle stands in for the heel
    /// assert_eq!(m.toe, [Some(4), Some(6)]);
    /// ```
    pub fn find(labels: &[String], kinds: &[PointKind]) -> Option<GaitMarkers> {
        let mut pelvis = Vec::new();
        let mut anterior = Vec::new();
        let (mut heel, mut ankle, mut toe) = ([None; 2], [None; 2], [(99u8, None); 2]);
        for (i, l) in labels.iter().enumerate() {
            if kinds.get(i).is_some_and(|k| *k != PointKind::Marker) {
                continue;
            }
            let (side, body) = side_and_body(l);
            let whole = l
                .rsplit(':')
                .next()
                .unwrap_or(l)
                .trim()
                .to_ascii_uppercase();
            if matches!(
                whole.as_str(),
                "SACR" | "SACRUM" | "V.SACRAL" | "VSAC" | "S2" | "SACRAL"
            ) {
                pelvis.push(i);
                continue;
            }
            let Some(side) = side else { continue };
            let k = usize::from(side == Foot::Right);
            match body.as_str() {
                "ASI" | "ASIS" => {
                    pelvis.push(i);
                    anterior.push(i);
                }
                "PSI" | "PSIS" => pelvis.push(i),
                b if b.starts_with("HEE") && heel[k].is_none() => heel[k] = Some(i),
                b if (b == "ANK" || b == "ANKLE" || b == "LMAL" || b == "MALL")
                    && ankle[k].is_none() =>
                {
                    ankle[k] = Some(i)
                }
                b => {
                    // Best toe: TOE, then TO / TOE.TIP, then any TOE…
                    let rank = match b {
                        "TOE" => 0,
                        "TO" | "TOE.TIP" | "TOE_TIP" | "TOETIP" => 1,
                        _ if b.starts_with("TOE") => 2,
                        _ => 99,
                    };
                    if rank < toe[k].0 {
                        toe[k] = (rank, Some(i));
                    }
                }
            }
        }
        let heel = [heel[0].or(ankle[0]), heel[1].or(ankle[1])];
        let toe = [toe[0].1, toe[1].1];
        let usable = (0..2).any(|k| heel[k].is_some() || toe[k].is_some());
        (pelvis.len() >= 2 && usable).then_some(GaitMarkers {
            pelvis,
            anterior,
            heel,
            toe,
        })
    }
}

/// The foot strikes and foot offs of both feet in `frames`, in time order (see the module
/// documentation). Empty without a walking direction (no travel and no anterior and posterior
/// pelvis markers).
pub fn zeni_events(
    traj: &MarkerTrajectories,
    world_from_lab: &Iso3,
    frames: Range<usize>,
    markers: &GaitMarkers,
) -> Vec<GaitEvent> {
    let world = |f: usize, p: usize| {
        traj.get(f, p)
            .map(|v| (world_from_lab * nalgebra::Point3::from(v)).coords)
    };
    let centroid: Vec<Option<Vec3>> = frames
        .clone()
        .map(|f| {
            let pts: Vec<Vec3> = markers.pelvis.iter().filter_map(|&p| world(f, p)).collect();
            (pts.len() == markers.pelvis.len())
                .then(|| pts.iter().sum::<Vec3>() / pts.len() as Real)
        })
        .collect();
    let (Some(first), Some(last)) = (
        centroid.iter().flatten().next(),
        centroid.iter().flatten().last(),
    ) else {
        return Vec::new();
    };
    // World Y is up: the walking direction is horizontal: the pelvis' travel, or on a
    // treadmill (less than 0.3 m of travel) the pelvis' forward direction, from its posterior
    // markers to its anterior ones, averaged over the frames.
    let mut d = last - first;
    d.y = 0.0;
    if d.norm() < 0.3 {
        d = forward_direction(traj, &world, frames.clone(), markers).unwrap_or_else(Vec3::zeros);
        if d.norm() < 1e-9 {
            return Vec::new();
        }
    }
    let d = d / d.norm();
    let w = ((0.25 * traj.rate_hz).round() as usize).max(1);
    let mut out = Vec::new();
    for (k, foot) in [Foot::Left, Foot::Right].into_iter().enumerate() {
        for (kind, point, sign) in [
            (EventKind::FootStrike, markers.heel[k], 1.0),
            (EventKind::FootOff, markers.toe[k], -1.0),
        ] {
            let Some(point) = point else { continue };
            let s: Vec<Real> = frames
                .clone()
                .zip(&centroid)
                .map(|(f, c)| match (world(f, point), c) {
                    (Some(h), Some(c)) => sign * (h - c).dot(&d),
                    _ => Real::NAN,
                })
                .collect();
            let height: Vec<Real> = frames
                .clone()
                .map(|f| world(f, point).map_or(Real::NAN, |p| p.y))
                .collect();
            let stance = ((STANCE_WINDOW_S * traj.rate_hz).round() as usize).max(1);
            for i in maxima(&s, w) {
                let i = match kind {
                    EventKind::FootStrike => refine_strike(&height, i, stance),
                    EventKind::FootOff => refine_off(&height, i, stance),
                };
                let sample = frames.start + i;
                out.push(GaitEvent {
                    foot,
                    kind,
                    sample,
                    time: traj.time[sample],
                    marker: traj.labels[point].clone(),
                });
            }
        }
    }
    out.sort_by(|a, b| a.sample.cmp(&b.sample).then(a.foot.cmp(&b.foot)));
    out
}

/// The mean horizontal direction from the posterior pelvis markers' centroid to the
/// anterior ones', over the frames where all are present.
fn forward_direction(
    _traj: &MarkerTrajectories,
    world: &dyn Fn(usize, usize) -> Option<Vec3>,
    frames: Range<usize>,
    markers: &GaitMarkers,
) -> Option<Vec3> {
    let posterior: Vec<usize> = markers
        .pelvis
        .iter()
        .copied()
        .filter(|p| !markers.anterior.contains(p))
        .collect();
    if markers.anterior.is_empty() || posterior.is_empty() {
        return None;
    }
    let centroid = |f: usize, set: &[usize]| -> Option<Vec3> {
        let pts: Option<Vec<Vec3>> = set.iter().map(|&p| world(f, p)).collect();
        pts.map(|v| v.iter().sum::<Vec3>() / v.len() as Real)
    };
    let mut sum = Vec3::zeros();
    for f in frames {
        if let (Some(a), Some(b)) = (centroid(f, &markers.anterior), centroid(f, &posterior)) {
            sum += a - b;
        }
    }
    sum.y = 0.0;
    Some(sum)
}

/// How far after a foot strike (before a foot off) the foot's stance level is looked for (s).
const STANCE_WINDOW_S: Real = 0.4;
/// A heel within this of its stance level (m) is down: the foot strike.
const STRIKE_HEIGHT_M: Real = 0.003;
/// A toe this far above its stance level (m) has left the ground: the foot off.
const OFF_HEIGHT_M: Real = 0.010;

/// The foot strike near Zeni's candidate `i`: the first sample from `i` on where the heel is
/// within [`STRIKE_HEIGHT_M`] of its lowest point in the next `window` samples (the stance
/// level). Zeni's maximum comes a few frames before contact (−5 frames at 100 Hz on the
/// Plug-in Gait trials, docs/guide.md § Events); `i` itself when the height is missing.
fn refine_strike(height: &[Real], i: usize, window: usize) -> usize {
    let end = (i + window).min(height.len());
    let level = height[i..end]
        .iter()
        .copied()
        .filter(|h| h.is_finite())
        .fold(Real::INFINITY, Real::min);
    if !level.is_finite() {
        return i;
    }
    (i..end)
        .find(|&j| height[j] <= level + STRIKE_HEIGHT_M)
        .unwrap_or(i)
}

/// The foot off near Zeni's candidate `i`: from the toe's lowest point in the `window`
/// samples up to `i` (its stance level), the first sample where it is [`OFF_HEIGHT_M`] above
/// it; `i` when there is none.
fn refine_off(height: &[Real], i: usize, window: usize) -> usize {
    let start = i.saturating_sub(window);
    let Some((low, level)) = (start..=i.min(height.len().saturating_sub(1)))
        .filter(|&j| height[j].is_finite())
        .map(|j| (j, height[j]))
        .min_by(|a, b| a.1.total_cmp(&b.1))
    else {
        return i;
    };
    (low..=i)
        .find(|&j| height[j] > level + OFF_HEIGHT_M)
        .unwrap_or(i)
}

/// Indices of the maxima of `s` over ±`w` samples, above the mean of its finite values, with
/// the whole window inside the signal and data on both sides; at least `w` apart.
pub(crate) fn maxima(s: &[Real], w: usize) -> Vec<usize> {
    let finite: Vec<Real> = s.iter().copied().filter(|v| v.is_finite()).collect();
    if finite.len() < 3 {
        return Vec::new();
    }
    let mean = finite.iter().sum::<Real>() / finite.len() as Real;
    let mut out: Vec<usize> = Vec::new();
    for i in w..s.len().saturating_sub(w) {
        if !(s[i].is_finite() && s[i] > mean) {
            continue;
        }
        let window = &s[i - w..=i + w];
        if window.iter().all(|v| !v.is_finite() || *v <= s[i])
            && window[..w].iter().any(|v| v.is_finite())
            && window[w + 1..].iter().any(|v| v.is_finite())
            && out.last().is_none_or(|&l| i - l > w)
        {
            out.push(i);
        }
    }
    out
}

/// What a solve reports about the gait ([`TrialSummary::gait`](super::TrialSummary::gait)).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GaitSummary {
    /// How the events were found.
    pub method: &'static str,
    /// The markers used: pelvis, heels (or ankles), toes.
    pub markers: Vec<String>,
    /// Foot strikes and foot offs, in time order.
    pub events: Vec<GaitEvent>,
    /// Gait cycles (foot strike to foot strike).
    pub cycles: Vec<Cycle>,
    /// The frame of the pelvis angles: `"world"` or `"progression"`, and the heading (deg) of
    /// the walking direction from the world X axis about Y.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pelvis_frame: Option<(super::angles::PelvisFrame, Real, &'static str)>,
}

/// One gait cycle of a foot: from a foot strike to the next of the same foot (samples).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Cycle {
    /// The foot.
    pub foot: Foot,
    /// Sample of the opening foot strike.
    pub start: usize,
    /// Sample of the next foot strike (inclusive).
    pub end: usize,
    /// Times of the two foot strikes (s).
    pub start_time: Real,
    /// See `start_time`.
    pub end_time: Real,
    /// The sample of this foot's foot off inside the cycle, if detected, and its share of
    /// the cycle (%; stance phase).
    pub foot_off: Option<(usize, Real)>,
}

/// The cycles of each foot between consecutive foot strikes (0.4–2.5 s long), in time order.
pub fn cycles_of(events: &[GaitEvent], time: &[Real]) -> Vec<Cycle> {
    let mut out = Vec::new();
    for foot in [Foot::Left, Foot::Right] {
        let strikes: Vec<usize> = events
            .iter()
            .filter(|e| e.foot == foot && e.kind == EventKind::FootStrike)
            .map(|e| e.sample)
            .collect();
        for w in strikes.windows(2) {
            let (Some(a), Some(b)) = (time.get(w[0]), time.get(w[1])) else {
                continue;
            };
            if (0.4..=2.5).contains(&(b - a)) {
                let foot_off = events
                    .iter()
                    .find(|e| {
                        e.foot == foot
                            && e.kind == EventKind::FootOff
                            && (w[0]..w[1]).contains(&e.sample)
                    })
                    .map(|e| {
                        (
                            e.sample,
                            100.0 * (e.sample - w[0]) as Real / (w[1] - w[0]) as Real,
                        )
                    });
                out.push(Cycle {
                    foot,
                    start: w[0],
                    end: w[1],
                    start_time: *a,
                    end_time: *b,
                    foot_off,
                });
            }
        }
    }
    out.sort_by_key(|c| (c.start, c.foot));
    out
}

/// `values` (one per sample, NaN = missing) over one cycle, resampled at 0, 1, …, 100 % of it
/// by linear interpolation in time; NaN where a neighbouring sample is missing.
pub fn normalise_cycle(values: &[Real], cycle: &Cycle) -> [Real; 101] {
    let mut out = [Real::NAN; 101];
    let span = (cycle.end - cycle.start) as Real;
    for (p, o) in out.iter_mut().enumerate() {
        let x = cycle.start as Real + span * p as Real / 100.0;
        let i = (x.floor() as usize).min(cycle.end);
        let f = x - i as Real;
        let a = values.get(i).copied().unwrap_or(Real::NAN);
        *o = if f <= 1e-12 {
            a
        } else {
            let b = values.get(i + 1).copied().unwrap_or(Real::NAN);
            a + f * (b - a)
        };
    }
    out
}

/// Writes the cycle-normalised curves: a column `percent` (0–100), then for every series and
/// cycle a column `NAME (UNIT) L1`, `NAME (UNIT) R1`, … (the foot and its cycle number), the
/// series resampled over the cycle ([`normalise_cycle`]). `series` are `(name, unit, one
/// value per sample)` in display units; sample indices as in the cycles.
///
/// # Errors
/// I/O errors of the writer.
pub fn write_cycles_csv<W: std::io::Write>(
    w: W,
    cycles: &[Cycle],
    series: &[(String, &str, Vec<Real>)],
) -> std::io::Result<()> {
    use crate::io::csv::Cell;
    let mut header = vec!["percent".to_string()];
    let mut cols: Vec<[Real; 101]> = Vec::new();
    for (name, unit, values) in series {
        let mut count = [0usize; 2];
        for c in cycles {
            let k = usize::from(c.foot == Foot::Right);
            count[k] += 1;
            header.push(format!(
                "{name} ({unit}) {}{}",
                if k == 0 { "L" } else { "R" },
                count[k]
            ));
            cols.push(normalise_cycle(values, c));
        }
    }
    let rows = (0..=100).map(|p| {
        let mut r = vec![Cell::Number(p as Real)];
        r.extend(cols.iter().map(|c| Cell::Number(c[p])));
        r
    });
    crate::io::csv::write_csv(w, &header, rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normalised_cycles_interpolate_linearly() {
        let v: Vec<Real> = (0..=20).map(|i| (i * i) as Real).collect();
        let c = Cycle {
            foot: Foot::Left,
            start: 5,
            end: 15,
            start_time: 0.05,
            end_time: 0.15,
            foot_off: None,
        };
        let n = normalise_cycle(&v, &c);
        assert!((n[0] - 25.0).abs() < 1e-12 && (n[100] - 225.0).abs() < 1e-12);
        // 55 % → sample 10.5: between 100 and 121.
        assert!((n[55] - 110.5).abs() < 1e-12);
        let mut gap = v.clone();
        gap[10] = Real::NAN;
        let n = normalise_cycle(&gap, &c);
        assert!(n[50].is_nan() && n[45].is_nan() && n[40].is_finite());
    }

    #[test]
    fn labels_of_the_common_marker_sets() {
        let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
        let m = GaitMarkers::find(
            &s(&[
                "R.ASIS",
                "L.ASIS",
                "V.Sacral",
                "R.Heel",
                "R.Toe.Lat",
                "R.Toe.Tip",
                "L.Heel",
                "L.Toe.Tip",
            ]),
            &[],
        )
        .unwrap();
        assert_eq!(
            (m.pelvis.len(), m.heel, m.toe),
            (3, [Some(6), Some(3)], [Some(7), Some(5)])
        );
        assert_eq!(m.anterior, [0, 1]);
        let m = GaitMarkers::find(
            &s(&["RASI", "LASI", "VSAC", "RHEE", "R.TO", "LHEE", "L.TO"]),
            &[],
        )
        .unwrap();
        assert_eq!((m.heel, m.toe), ([Some(5), Some(3)], [Some(6), Some(4)]));
        assert!(GaitMarkers::find(&s(&["LHEE", "LTOE"]), &[]).is_none());
    }
}
