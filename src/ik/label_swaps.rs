//! Label swaps: a marker whose error jumps and stays, found in a solved trial, with the label
//! it was swapped with where the two can be paired.
//!
//! For each marker, frame by frame over the solved frames where it is present: its baseline is
//! the median of its last [`BASELINE_FRAMES`] errors before the frame; a *jump* is an error
//! above the baseline by [`SWAP_JUMP`] that *stays*: the frames where the marker is present in
//! the next [`SWAP_STAY`] seconds (at least [`SWAP_STAY_FRAMES`] of them) are all above the
//! baseline by half the jump. The episode lasts until the error is back within half a jump of
//! the baseline for as many frames in a row. Markers sit 5 cm and more apart, so a swap moves a
//! label by more than the jump; soft-tissue wobble and a marker's brief glitch do not stay.
//!
//! Two markers `a` and `b` are paired when their jumps start within a frame of each other and
//! at the first frame each label's observed position lies nearer the model's position of the
//! other marker than of its own (the label now sits on the other marker), or when the raw
//! positions cross (`y_a(t) ≈ y_b(t − 1)` and `y_b(t) ≈ y_a(t − 1)`). A jump that pairs with
//! nothing is reported with one label (a marker knocked loose, a ghost marker taken for it).

use nalgebra::Point3;
use serde::Serialize;

use super::markerset::MarkerMap;
use super::trial::{FrameStatus, TrialSolution};
use crate::io::MarkerTrajectories;
use crate::kinematics::forward_kinematics;
use crate::math::{Iso3, Real, Vec3};
use crate::model::Figure;

/// The rise of a marker's error over its baseline that counts as a jump (m).
pub const SWAP_JUMP: Real = 0.04;
/// How long a jump must stay (and a return must hold), s.
pub const SWAP_STAY: Real = 0.1;
/// … and in frames at least.
pub const SWAP_STAY_FRAMES: usize = 5;
/// How many earlier present frames make a marker's baseline.
pub const BASELINE_FRAMES: usize = 15;

/// A label swap (or a marker whose error jumped and stayed), by frame.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LabelSwap {
    /// The labels: two when the swap is paired, else the one whose error jumped.
    pub labels: Vec<String>,
    /// The first frame of the episode (index in the file).
    pub frame: usize,
    /// Its time (s).
    pub time: Real,
    /// The last frame of the episode (index in the file): the frame before the error came back,
    /// or the last solved frame.
    pub until_frame: usize,
    /// Its time (s).
    pub until_time: Real,
    /// The rise of the (first) label's error over its baseline at the first frame (mm).
    pub jump_mm: Real,
}

impl std::fmt::Display for LabelSwap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.labels.as_slice() {
            [a, b] => write!(
                f,
                "labels {a} and {b} look swapped from frame {} ({:.2} s) to frame {} ({:.2} s): {a}'s error jumps by {:.0} mm",
                self.frame, self.time, self.until_frame, self.until_time, self.jump_mm
            ),
            [a] => write!(
                f,
                "marker {a}'s error jumps by {:.0} mm at frame {} ({:.2} s) and stays until frame {} ({:.2} s): a label swap with an unlabelled or ghost marker, or a marker that moved",
                self.jump_mm, self.frame, self.time, self.until_frame, self.until_time
            ),
            _ => write!(f, "label swap at frame {}", self.frame),
        }
    }
}

/// One marker's jump: (solution frame index of the start, of the end, the rise in metres).
type Jump = (usize, usize, Real);

/// The jumps of one error series (NaN = absent), in solution frame indices; a jump must stay
/// `stay` present frames.
fn jumps(series: &[Real], stay: usize) -> Vec<Jump> {
    let present: Vec<usize> = (0..series.len())
        .filter(|&t| series[t].is_finite())
        .collect();
    let mut out = Vec::new();
    let mut i = BASELINE_FRAMES.min(3);
    while i < present.len() {
        let lo = i.saturating_sub(BASELINE_FRAMES);
        let mut base: Vec<Real> = present[lo..i].iter().map(|&t| series[t]).collect();
        base.sort_unstable_by(Real::total_cmp);
        let baseline = base[base.len() / 2];
        let e = series[present[i]];
        let stays = |from: usize| {
            present.len() >= from + stay
                && present[from..from + stay]
                    .iter()
                    .all(|&t| series[t] > baseline + SWAP_JUMP / 2.0)
        };
        if e > baseline + SWAP_JUMP && stays(i) {
            // The end: the first run of SWAP_STAY frames back within half a jump.
            let mut j = i + 1;
            let mut end = present[present.len() - 1];
            while j < present.len() {
                if present[j..(j + stay).min(present.len())]
                    .iter()
                    .all(|&t| series[t] <= baseline + SWAP_JUMP / 2.0)
                {
                    end = present[j - 1];
                    break;
                }
                j += 1;
            }
            out.push((present[i], end, e - baseline));
            // Resume after the episode, with a fresh baseline.
            i = j + BASELINE_FRAMES.min(3);
        } else {
            i += 1;
        }
    }
    out
}

/// The label swaps of a solved trial: `fig`, `traj`, `map` and `world_from_lab` as it was
/// solved with, `frames` the range solved (so that `sol.frames[t]` is `traj` frame
/// `frames.start + t`).
pub fn detect_label_swaps(
    fig: &Figure,
    traj: &MarkerTrajectories,
    map: &MarkerMap,
    world_from_lab: &Iso3,
    sol: &TrialSolution,
    frames: std::ops::Range<usize>,
) -> Vec<LabelSwap> {
    let nt = sol.errors.len();
    let no = map.pairs.len();
    if nt == 0 || no == 0 || sol.labels.len() != no {
        return Vec::new();
    }
    let solved: Vec<bool> = sol
        .frames
        .iter()
        .map(|f| f.status == FrameStatus::Solved)
        .collect();
    let series: Vec<Vec<Real>> = (0..no)
        .map(|i| {
            (0..nt)
                .map(|t| {
                    if solved[t] {
                        sol.errors[t][i]
                    } else {
                        Real::NAN
                    }
                })
                .collect()
        })
        .collect();
    // Frames per SWAP_STAY, from the median sample interval.
    let mut dt: Vec<Real> = sol
        .frames
        .windows(2)
        .map(|w| w[1].time - w[0].time)
        .filter(|d| d.is_finite() && *d > 0.0)
        .collect();
    dt.sort_unstable_by(Real::total_cmp);
    let stay = dt
        .get(dt.len() / 2)
        .map_or(SWAP_STAY_FRAMES, |d| (SWAP_STAY / d).ceil() as usize)
        .max(SWAP_STAY_FRAMES);
    let found: Vec<Vec<Jump>> = series.iter().map(|s| jumps(s, stay)).collect();
    let observed = |t: usize, i: usize| -> Option<Vec3> {
        traj.get(frames.start + t, map.pairs[i].point)
            .map(|y| (world_from_lab * Point3::from(y)).coords)
    };
    let mut data = fig.data();
    let model_at = |data: &mut crate::kinematics::FigureData, t: usize| {
        forward_kinematics(fig, data, &sol.q[t]);
    };
    let mut used: Vec<Vec<bool>> = found.iter().map(|v| vec![false; v.len()]).collect();
    let mut out = Vec::new();
    for a in 0..no {
        for (ja, &(start, end, rise)) in found[a].iter().enumerate() {
            if used[a][ja] {
                continue;
            }
            used[a][ja] = true;
            model_at(&mut data, start);
            let p =
                |data: &crate::kinematics::FigureData, i: usize| data.marker(map.pairs[i].marker);
            let crosses = |b: usize| -> bool {
                let (Some(ya), Some(yb)) = (observed(start, a), observed(start, b)) else {
                    return false;
                };
                let model = ((ya - p(&data, b)).norm() < (ya - p(&data, a)).norm())
                    && ((yb - p(&data, a)).norm() < (yb - p(&data, b)).norm());
                let raw = start > 0
                    && match (observed(start - 1, a), observed(start - 1, b)) {
                        (Some(pa), Some(pb)) => {
                            (ya - pb).norm() < 0.5 * (ya - pa).norm()
                                && (yb - pa).norm() < 0.5 * (yb - pb).norm()
                        }
                        _ => false,
                    };
                model || raw
            };
            let mut partner = None;
            for b in 0..no {
                if b == a {
                    continue;
                }
                if let Some(jb) = found[b]
                    .iter()
                    .enumerate()
                    .position(|(k, &(s, _, _))| !used[b][k] && s.abs_diff(start) <= 1)
                    && crosses(b)
                {
                    used[b][jb] = true;
                    partner = Some((b, found[b][jb].1));
                    break;
                }
            }
            let until = partner.map_or(end, |(_, e)| e.max(end));
            let mut labels = vec![sol.labels[a].clone()];
            if let Some((b, _)) = partner {
                labels.push(sol.labels[b].clone());
            }
            out.push(LabelSwap {
                labels,
                frame: sol.frames[start].frame,
                time: sol.frames[start].time,
                until_frame: sol.frames[until].frame,
                until_time: sol.frames[until].time,
                jump_mm: rise * 1e3,
            });
        }
    }
    out.sort_by_key(|s| s.frame);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_jump_that_stays_is_found_and_a_spike_is_not() {
        let mut s = vec![0.005; 60];
        s[10] = 0.08; // a one-frame spike
        for v in &mut s[30..45] {
            *v = 0.06;
        }
        s[50] = Real::NAN;
        let j = jumps(&s, 5);
        assert_eq!(j.len(), 1, "{j:?}");
        assert_eq!((j[0].0, j[0].1), (30, 44));
        assert!((j[0].2 - 0.055).abs() < 1e-12);
    }

    #[test]
    fn a_jump_to_the_end_ends_at_the_last_frame() {
        let mut s = vec![0.01; 40];
        for v in &mut s[20..] {
            *v = 0.09;
        }
        let j = jumps(&s, 5);
        assert_eq!(j.len(), 1);
        assert_eq!((j[0].0, j[0].1), (20, 39));
        assert!((j[0].2 - 0.08).abs() < 1e-12);
    }
}
