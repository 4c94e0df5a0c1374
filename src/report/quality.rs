//! Fit quality in plain words: whether a solve's fit is poor, why, and what to try.
//!
//! A fit is *poor* when any of these holds (thresholds as constants, `docs/ik.md` § Fit
//! quality):
//!
//! - the mean per-frame marker RMS is above [`POOR_MEAN_RMS_MM`];
//! - a marker's RMS is above [`POOR_MARKER_RMS_MM`];
//! - a coordinate rests on one of its bounds in more than [`BOUND_CONTACT_FRACTION`] of the
//!   solved frames;
//! - the solver takes more than [`POOR_ITERATIONS`] iterations per frame on average;
//! - a label swap is found (a marker whose error jumps and stays, [`detect_label_swaps`]);
//! - more than [`POOR_UNSOLVED_FRACTION`] of the frames are not solved.
//!
//! Otherwise it is *good*.
//!
//! [`detect_label_swaps`]: crate::ik::detect_label_swaps

use serde::{Deserialize, Serialize};

use crate::ik::{BOUND_CONTACT_FRACTION, LabelSwap, TrialSolution};
use crate::math::Real;

/// Mean per-frame RMS above which a fit is poor (mm).
pub const POOR_MEAN_RMS_MM: Real = 20.0;
/// Per-marker RMS above which a fit is poor (mm).
pub const POOR_MARKER_RMS_MM: Real = 50.0;
/// Mean solver iterations per frame above which a fit is poor. Warm-started frames take 2–5
/// (the bundled walk: 3.4; `docs/benchmarks.md`).
pub const POOR_ITERATIONS: Real = 20.0;
/// Share of unsolved frames above which a fit is poor.
pub const POOR_UNSOLVED_FRACTION: Real = 0.05;

/// The verdict.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// No reason to doubt the fit.
    Good,
    /// At least one reason (listed).
    Poor,
}

impl Verdict {
    /// `"good"` or `"poor"`.
    pub fn name(self) -> &'static str {
        match self {
            Verdict::Good => "good",
            Verdict::Poor => "poor",
        }
    }
}

/// One reason a fit is poor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct QualityReason {
    /// What: `mean_rms`, `marker_rms`, `on_bound`, `iterations`, `label_swap`, `unsolved`.
    pub kind: String,
    /// In plain words, with what to try.
    pub message: String,
}

/// The verdict and its reasons (`quality` in a trial summary).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quality {
    /// Good or poor.
    pub verdict: Verdict,
    /// Why it is poor (empty when good).
    pub reasons: Vec<QualityReason>,
}

impl Quality {
    /// One line: `good`, or `poor: reason; reason`.
    pub fn line(&self) -> String {
        match self.verdict {
            Verdict::Good => "good".into(),
            Verdict::Poor => format!(
                "poor: {}",
                self.reasons
                    .iter()
                    .map(|r| r.message.as_str())
                    .collect::<Vec<_>>()
                    .join("; ")
            ),
        }
    }

    /// The reasons' kinds, comma-separated (for a table column).
    pub fn kinds(&self) -> String {
        self.reasons
            .iter()
            .map(|r| r.kind.as_str())
            .collect::<Vec<_>>()
            .join(",")
    }
}

/// Judges a solved trial. `calibrated`: whether the model was calibrated to the subject (the
/// advice then differs).
///
/// ```
/// use anatomik::report::quality::{assess, Verdict};
/// # use anatomik::ik::{IkOptions, MarkerSet, solve_trial};
/// # use anatomik::io::trc::{read_trc, TrcReadOptions};
/// # let path = concat!(env!("CARGO_MANIFEST_DIR"), "/datasets/synthetic/walk_anatomical.trc");
/// # let (traj, _) = read_trc(path.as_ref(), &TrcReadOptions::default()).unwrap();
/// # let fig = anatomik::model::Figure::builtin("anatomical").unwrap();
/// # let map = MarkerSet::identity(&fig).resolve(&fig, &traj.labels, "identity").unwrap();
/// # let sol = solve_trial(&fig, &traj, &map, &traj.up_axis.world_from_lab(), 0..50,
/// #     &IkOptions::default(), &mut |_| {}).unwrap();
/// let q = assess(&sol, &[], true);
/// assert_eq!(q.verdict, Verdict::Good);   // the bundled synthetic walk fits to 1.6 mm
/// ```
pub fn assess(sol: &TrialSolution, swaps: &[LabelSwap], calibrated: bool) -> Quality {
    let mut reasons = Vec::new();
    let mut push = |kind: &str, message: String| {
        reasons.push(QualityReason {
            kind: kind.into(),
            message,
        })
    };
    let (mean, _) = sol.rms_stats();
    let mean_mm = mean * 1e3;
    if mean_mm > POOR_MEAN_RMS_MM {
        push(
            "mean_rms",
            format!(
                "the mean marker RMS is {mean_mm:.1} mm, above {POOR_MEAN_RMS_MM:.0} mm: {}",
                if calibrated {
                    "the model does not fit this subject's markers (check that the marker set matches the labels and the model's marker places)"
                } else {
                    "the model is not fitted to the subject; calibrate it (--calibrate auto, or --static with a static trial)"
                }
            ),
        );
    }
    let mut bad: Vec<(String, Real)> = sol
        .labels
        .iter()
        .zip(sol.marker_rms())
        .filter(|(_, v)| v.is_finite() && v * 1e3 > POOR_MARKER_RMS_MM)
        .map(|(l, v)| (l.clone(), v * 1e3))
        .collect();
    bad.sort_by(|a, b| b.1.total_cmp(&a.1));
    if !bad.is_empty() {
        let list: Vec<String> = bad
            .iter()
            .take(4)
            .map(|(l, v)| format!("{l} {v:.0} mm"))
            .collect();
        push(
            "marker_rms",
            format!(
                "{} marker{} above {POOR_MARKER_RMS_MM:.0} mm RMS ({}{}): a wrong label, a marker the model places elsewhere, or a marker that came loose; check the marker set, or lower its weight",
                bad.len(),
                if bad.len() == 1 { "" } else { "s" },
                list.join(", "),
                if bad.len() > 4 { ", …" } else { "" }
            ),
        );
    }
    for c in sol.coordinates_on_bounds(BOUND_CONTACT_FRACTION) {
        push(
            "on_bound",
            format!("{c}; check the lab's up axis (--up) and the model's ranges"),
        );
    }
    if let Some(it) = sol.iterations_per_frame()
        && it > POOR_ITERATIONS
    {
        push(
            "iterations",
            format!(
                "the solver takes {it:.1} iterations per frame (above {POOR_ITERATIONS:.0}): the markers pull the model in different directions; look for label swaps and markers far from their model places"
            ),
        );
    }
    for s in swaps {
        push(
            "label_swap",
            format!(
                "{s}; fix the labels in the capture software, or solve with a robust loss (--loss cauchy:20)"
            ),
        );
    }
    let n = sol.frames.len();
    let unsolved = n - sol.solved();
    if n > 0 && unsolved as Real > POOR_UNSOLVED_FRACTION * n as Real {
        push(
            "unsolved",
            format!(
                "{unsolved} of {n} frames are not solved (too few markers, or markers that do not fix the pose): fill the gaps, or check the marker set"
            ),
        );
    }
    Quality {
        verdict: if reasons.is_empty() {
            Verdict::Good
        } else {
            Verdict::Poor
        },
        reasons,
    }
}
