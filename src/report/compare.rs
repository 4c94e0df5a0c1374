//! Comparing models on one trial: per-marker RMS, paired differences over frames with a 95 %
//! interval, by-region aggregation, and a plain-words summary (`compare.json`, `compare.md`).
//!
//! The statistic (docs/compare.md): for a marker `k` and the frames `f` where both models solved
//! and `k` is present, `d_f = e_base(f, k) − e_model(f, k)` in millimetres (positive: the model
//! fits better than the baseline), and the paired t interval `mean ± t₀.₉₇₅(n−1) · sd / √n`.
//! Frames of a walk are autocorrelated, so that interval is optimistic; each statistic also
//! carries the interval on the effective sample size `n_eff = n (1 − ρ₁) / (1 + ρ₁)`.

use serde::{Deserialize, Serialize};

use super::summary::indexmap_like::OrderedMap;
use super::summary::{marker_rms_mm, to_mm};
use crate::ik::{FrameStatus, MarkerMap, TrialSolution};
use crate::math::Real;
use crate::model::Figure;

/// The body region of a marker, for aggregating differences in plain words.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Region {
    /// Pelvis markers (ASIS, PSIS, sacrum).
    Pelvis,
    /// Thigh markers (wands, clusters on the femur).
    Thigh,
    /// Knee markers (lateral / medial epicondyle).
    Knee,
    /// Shank markers (tibia wand, malleoli).
    Shank,
    /// Foot markers (heel, toe, metatarsals, hallux).
    Foot,
    /// Anything else (trunk, arms, head).
    Other,
}

impl Region {
    /// The region of a marker from its label and the name of its link. Knee markers sit on the
    /// femur but are named by their label (`*KNE*`, `*KNM*`, `*KJC*`, `*EPI*`).
    ///
    /// ```
    /// use anatomik::report::Region;
    /// assert_eq!(Region::of("RKNE", "femur_r"), Region::Knee);
    /// assert_eq!(Region::of("RTHI", "femur_r"), Region::Thigh);
    /// assert_eq!(Region::of("RMT5", "calcaneus_r"), Region::Foot);
    /// ```
    pub fn of(label: &str, link: &str) -> Region {
        let label = label.to_ascii_uppercase();
        let link = link.to_ascii_lowercase();
        if ["KNE", "KNM", "KJC", "EPI"]
            .iter()
            .any(|k| label.contains(k))
        {
            return Region::Knee;
        }
        let has = |keys: &[&str]| keys.iter().any(|k| link.contains(k));
        if has(&["pelvis", "sacrum", "hip"]) {
            Region::Pelvis
        } else if has(&["femur", "thigh"]) {
            Region::Thigh
        } else if has(&["tibia", "shank", "fibula", "leg"]) {
            Region::Shank
        } else if has(&["calc", "talus", "toe", "foot", "metatars"]) {
            Region::Foot
        } else {
            Region::Other
        }
    }

    /// The region in plain words.
    pub fn words(self) -> &'static str {
        match self {
            Region::Pelvis => "pelvis",
            Region::Thigh => "thigh",
            Region::Knee => "knee",
            Region::Shank => "shank",
            Region::Foot => "foot",
            Region::Other => "other",
        }
    }
}

/// The region of each mapped marker, in the marker map's (and the solution's label) order.
pub fn marker_regions(fig: &Figure, map: &MarkerMap) -> Vec<Region> {
    map.pairs
        .iter()
        .map(|p| {
            let link = &fig.links()[fig.markers()[p.marker.index()].link.index()].name;
            Region::of(&p.label, link)
        })
        .collect()
}

/// One model's solution of the trial, as the comparison sees it.
#[derive(Clone, Copy, Debug)]
pub struct ModelRun<'a> {
    /// The model's name (`hinge`, `anatomical`, a file stem).
    pub name: &'a str,
    /// Where it came from (`builtin:hinge`, a path).
    pub source: &'a str,
    /// Its solution.
    pub solution: &'a TrialSolution,
    /// The region of each of the solution's labels ([`marker_regions`]).
    pub regions: &'a [Region],
}

/// A paired difference over frames, in millimetres.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PairedStat {
    /// Frames in the pair.
    pub n: usize,
    /// Mean difference (mm).
    pub mean: Real,
    /// Standard deviation of the differences (mm).
    pub sd: Real,
    /// Lower end of the 95 % interval of the mean, frames taken as independent (mm).
    pub ci_low: Real,
    /// Upper end of that interval (mm).
    pub ci_high: Real,
    /// Lag-1 autocorrelation of the differences (clamped to `[0, 0.99]`).
    pub rho1: Real,
    /// Effective sample size `n (1 − ρ₁) / (1 + ρ₁)`.
    pub n_eff: Real,
    /// Lower end of the 95 % interval on the effective sample size (mm): the stricter test.
    pub ci_low_corrected: Real,
    /// Upper end of the corrected interval (mm).
    pub ci_high_corrected: Real,
}

impl PairedStat {
    /// The statistic of paired differences `d` (NaN entries are skipped). `None` with fewer
    /// than two finite differences.
    ///
    /// ```
    /// use anatomik::report::PairedStat;
    /// let s = PairedStat::of(&[1.0, 3.0, 1.0, 3.0]).unwrap();
    /// assert!((s.mean - 2.0).abs() < 1e-12);
    /// assert!(s.ci_low < 2.0 && s.ci_high > 2.0);
    /// ```
    pub fn of(d: &[Real]) -> Option<PairedStat> {
        let d: Vec<Real> = d.iter().copied().filter(|v| v.is_finite()).collect();
        let n = d.len();
        if n < 2 {
            return None;
        }
        let mean = d.iter().sum::<Real>() / n as Real;
        let c0: Real = d.iter().map(|v| (v - mean).powi(2)).sum();
        let sd = (c0 / (n - 1) as Real).sqrt();
        let c1: Real = d.windows(2).map(|w| (w[0] - mean) * (w[1] - mean)).sum();
        let rho1 = if c0 > 0.0 {
            (c1 / c0).clamp(0.0, 0.99)
        } else {
            0.0
        };
        let half = t_quantile_975((n - 1) as Real) * sd / (n as Real).sqrt();
        let n_eff = (n as Real * (1.0 - rho1) / (1.0 + rho1)).clamp(2.0, n as Real);
        let half_eff = t_quantile_975(n_eff - 1.0) * sd / n_eff.sqrt();
        Some(PairedStat {
            n,
            mean,
            sd,
            ci_low: mean - half,
            ci_high: mean + half,
            rho1,
            n_eff,
            ci_low_corrected: mean - half_eff,
            ci_high_corrected: mean + half_eff,
        })
    }

    /// Whether the interval excludes zero.
    pub fn significant(&self) -> bool {
        self.ci_low > 0.0 || self.ci_high < 0.0
    }
}

/// The 97.5 % quantile of Student's t with `df` (possibly fractional) degrees of freedom:
/// a table for small `df`, interpolated in `1/df`, and the normal quantile beyond.
///
/// ```
/// use anatomik::report::t_quantile_975;
/// assert!((t_quantile_975(1.0) - 12.706).abs() < 1e-3);
/// assert!((t_quantile_975(10.0) - 2.228).abs() < 1e-3);
/// assert!((t_quantile_975(1e6) - 1.960).abs() < 1e-3);
/// ```
pub fn t_quantile_975(df: Real) -> Real {
    const TABLE: [(Real, Real); 20] = [
        (1.0, 12.706),
        (2.0, 4.303),
        (3.0, 3.182),
        (4.0, 2.776),
        (5.0, 2.571),
        (6.0, 2.447),
        (7.0, 2.365),
        (8.0, 2.306),
        (9.0, 2.262),
        (10.0, 2.228),
        (12.0, 2.179),
        (15.0, 2.131),
        (20.0, 2.086),
        (25.0, 2.060),
        (30.0, 2.042),
        (40.0, 2.021),
        (60.0, 2.000),
        (120.0, 1.980),
        (1000.0, 1.962),
        (Real::INFINITY, 1.960),
    ];
    let df = df.max(1.0);
    for w in TABLE.windows(2) {
        let ((d0, t0), (d1, t1)) = (w[0], w[1]);
        if df <= d1 {
            // Linear in 1/df (exact at the table's points, good between them).
            let (x0, x1, x) = (1.0 / d0, 1.0 / d1, 1.0 / df);
            return t0 + (t1 - t0) * (x - x0) / (x1 - x0);
        }
    }
    1.960
}

/// One model's results on the trial.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ModelResult {
    /// Name.
    pub name: String,
    /// Source (`builtin:hinge`, a path).
    pub source: String,
    /// Frames attempted.
    pub frames: usize,
    /// Frames solved.
    pub solved: usize,
    /// Mean over solved frames of the per-frame RMS (mm).
    pub mean_rms_mm: Option<Real>,
    /// Largest per-frame RMS (mm).
    pub max_rms_mm: Option<Real>,
    /// Per-marker RMS over solved frames where present (mm).
    pub markers: OrderedMap,
    /// Solve time (s).
    pub seconds: Real,
    /// Mean solver iterations per solved frame.
    pub iterations_per_frame: Option<Real>,
    /// How the model was fitted to the subject, in words (set by `anatomik compare`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration: Option<String>,
    /// The fit's quality verdict (set by `anatomik compare`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quality: Option<super::quality::Quality>,
}

/// One marker's difference between the baseline and a model.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct MarkerDiff {
    /// Trial label.
    pub label: String,
    /// Body region.
    pub region: Region,
    /// Baseline RMS (mm) over the paired frames.
    pub rms_base_mm: Option<Real>,
    /// Model RMS (mm) over the paired frames.
    pub rms_model_mm: Option<Real>,
    /// Paired per-frame difference `e_base − e_model` (mm); positive: the model fits better.
    pub difference: Option<PairedStat>,
}

/// One region's difference: per frame, the mean of its markers' differences.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RegionDiff {
    /// Region.
    pub region: Region,
    /// Markers in the region.
    pub markers: Vec<String>,
    /// Paired statistic over frames (mm).
    pub difference: Option<PairedStat>,
    /// The region's share of the net change in summed squared marker RMS
    /// (`Σ rms_base² − rms_model²` over its markers, divided by that sum over all markers).
    /// Signed relative to the net change, whichever model wins: positive for the regions that
    /// carry it, negative for one that goes the other way (a carrying region can then exceed 1).
    pub share: Option<Real>,
}

/// A model against the baseline (the first model).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PairComparison {
    /// The baseline's name.
    pub baseline: String,
    /// The model's name.
    pub model: String,
    /// Per-frame RMS difference `rms_base − rms_model` over frames both solved (mm).
    pub rms_difference: Option<PairedStat>,
    /// Per marker, in label order.
    pub markers: Vec<MarkerDiff>,
    /// Per region.
    pub regions: Vec<RegionDiff>,
    /// Markers whose improvement is significant, largest first.
    pub improved: Vec<String>,
    /// Markers that got significantly worse, worst first.
    pub worsened: Vec<String>,
}

/// The comparison of several models on one trial (`compare.json`, schema in docs/compare.md).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Comparison {
    /// Schema version.
    pub schema: String,
    /// The trial.
    pub trial: String,
    /// Whether the models were calibrated to the subject (from a static trial or the motion).
    pub calibrated: bool,
    /// How, in words (set by `anatomik compare`; the summary says it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration: Option<String>,
    /// Each model's results, in the order given; the first is the baseline.
    pub models: Vec<ModelResult>,
    /// Each later model against the baseline.
    pub comparisons: Vec<PairComparison>,
    /// The plain-words summary.
    pub summary: String,
    /// Units.
    pub units: String,
    /// Gait cycles found in the trial (heel strike to heel strike, [`super::gait`]); empty when
    /// none were found (no heel or pelvis markers, or no overground walking).
    #[serde(default)]
    pub gait_cycles: Vec<super::gait::GaitCycle>,
    /// The heel marker the cycles come from.
    #[serde(default)]
    pub gait_heel: Option<String>,
    /// A hash of the settings that produced it (set by `anatomik batch`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub settings_hash: Option<String>,
}

fn solved(sol: &TrialSolution, f: usize) -> bool {
    sol.frames
        .get(f)
        .is_some_and(|r| r.status == FrameStatus::Solved)
}

fn model_result(run: &ModelRun) -> ModelResult {
    let sol = run.solution;
    let (mean, max) = sol.rms_stats();
    ModelResult {
        name: run.name.into(),
        source: run.source.into(),
        frames: sol.frames.len(),
        solved: sol.solved(),
        mean_rms_mm: to_mm(mean),
        max_rms_mm: to_mm(max),
        markers: marker_rms_mm(sol),
        seconds: sol.seconds,
        iterations_per_frame: sol.iterations_per_frame(),
        calibration: None,
        quality: None,
    }
}

fn rms(v: &[Real]) -> Option<Real> {
    (!v.is_empty()).then(|| (v.iter().map(|e| e * e).sum::<Real>() / v.len() as Real).sqrt())
}

fn pair(base: &ModelRun, model: &ModelRun) -> PairComparison {
    let (a, b) = (base.solution, model.solution);
    let frames = a.frames.len().min(b.frames.len());
    let both: Vec<usize> = (0..frames)
        .filter(|&f| solved(a, f) && solved(b, f))
        .collect();
    let rms_d: Vec<Real> = both
        .iter()
        .map(|&f| (a.frames[f].rms - b.frames[f].rms) * 1e3)
        .collect();
    // Marker columns matched by label.
    let mut markers = Vec::new();
    let mut per_marker_d: Vec<Vec<Real>> = Vec::new();
    for (ka, label) in a.labels.iter().enumerate() {
        let Some(kb) = b.labels.iter().position(|l| l == label) else {
            continue;
        };
        let mut d = vec![Real::NAN; both.len()];
        let (mut ea, mut eb) = (Vec::new(), Vec::new());
        for (i, &f) in both.iter().enumerate() {
            let (x, y) = (a.errors[f][ka], b.errors[f][kb]);
            if x.is_finite() && y.is_finite() {
                d[i] = (x - y) * 1e3;
                ea.push(x * 1e3);
                eb.push(y * 1e3);
            }
        }
        markers.push(MarkerDiff {
            label: label.clone(),
            region: base.regions.get(ka).copied().unwrap_or(Region::Other),
            rms_base_mm: rms(&ea),
            rms_model_mm: rms(&eb),
            difference: PairedStat::of(&d),
        });
        per_marker_d.push(d);
    }
    let total: Real = markers.iter().map(squared_reduction).sum();
    let mut region_list: Vec<Region> = markers.iter().map(|m| m.region).collect();
    region_list.sort();
    region_list.dedup();
    let regions = region_list
        .into_iter()
        .map(|r| {
            let idx: Vec<usize> = (0..markers.len())
                .filter(|&i| markers[i].region == r)
                .collect();
            let d: Vec<Real> = (0..both.len())
                .map(|i| {
                    let v: Vec<Real> = idx
                        .iter()
                        .map(|&k| per_marker_d[k][i])
                        .filter(|v| v.is_finite())
                        .collect();
                    if v.is_empty() {
                        Real::NAN
                    } else {
                        v.iter().sum::<Real>() / v.len() as Real
                    }
                })
                .collect();
            let reduced: Real = idx.iter().map(|&k| squared_reduction(&markers[k])).sum();
            RegionDiff {
                region: r,
                markers: idx.iter().map(|&k| markers[k].label.clone()).collect(),
                difference: PairedStat::of(&d),
                share: (total.abs() > 0.0).then(|| reduced / total),
            }
        })
        .collect();
    let mut sig: Vec<(Real, &str)> = markers
        .iter()
        .filter_map(|m| {
            let d = m.difference?;
            d.significant().then_some((d.mean, m.label.as_str()))
        })
        .collect();
    sig.sort_by(|x, y| y.0.total_cmp(&x.0));
    let improved = sig
        .iter()
        .filter(|s| s.0 > 0.0)
        .map(|s| s.1.to_string())
        .collect();
    let worsened = sig
        .iter()
        .rev()
        .filter(|s| s.0 < 0.0)
        .map(|s| s.1.to_string())
        .collect();
    PairComparison {
        baseline: base.name.into(),
        model: model.name.into(),
        rms_difference: PairedStat::of(&rms_d),
        markers,
        regions,
        improved,
        worsened,
    }
}

/// Compares the models' solutions of one trial; the first run is the baseline.
///
/// ```
/// use anatomik::ik::{IkOptions, MarkerSet, solve_trial};
/// use anatomik::ik::synthetic::{SynthOptions, synthesize};
/// use anatomik::model::Figure;
/// use anatomik::report::{ModelRun, compare, marker_regions};
/// let truth = Figure::builtin("anatomical")?;
/// let trial = synthesize(&truth, &SynthOptions { seconds: 0.2, ..SynthOptions::default() })?;
/// let mut sols = Vec::new();
/// for name in ["hinge", "anatomical"] {
///     let fig = Figure::builtin(name)?;
///     let map = MarkerSet::identity(&fig).resolve(&fig, &trial.markers.labels, "identity")?;
///     let sol = solve_trial(&fig, &trial.markers, &map, &nalgebra::Isometry3::identity(),
///         0..trial.markers.num_samples(), &IkOptions::default(), &mut |_| {})?;
///     sols.push((name, sol, marker_regions(&fig, &map)));
/// }
/// let runs: Vec<ModelRun> = sols.iter().map(|(n, s, r)| ModelRun {
///     name: n, source: n, solution: s, regions: r }).collect();
/// let c = compare("synthetic", false, &runs);
/// assert!(c.models[0].mean_rms_mm > c.models[1].mean_rms_mm);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn compare(trial: &str, calibrated: bool, runs: &[ModelRun]) -> Comparison {
    let models: Vec<ModelResult> = runs.iter().map(model_result).collect();
    let comparisons: Vec<PairComparison> = runs.iter().skip(1).map(|m| pair(&runs[0], m)).collect();
    let mut c = Comparison {
        schema: "anatomik.compare/1".into(),
        trial: trial.into(),
        calibrated,
        calibration: None,
        models,
        comparisons,
        summary: String::new(),
        units: "mm, s".into(),
        gait_cycles: Vec::new(),
        gait_heel: None,
        settings_hash: None,
    };
    c.summary = summary_paragraph(&c);
    c
}

fn mm(v: Option<Real>) -> String {
    v.map(|v| format!("{v:.1}")).unwrap_or_else(|| "–".into())
}

/// The clause that names the regions carrying most of the difference between the two models
/// and, in each, the markers with the largest significant differences in the winner's favour,
/// e.g. "the improvement comes mostly from the foot (RHEE, RTTIP) and knee (LKNM, RKNE) markers
/// (48 % and 27 % of the reduction in squared error)".
///
/// `sign` is the direction of the mean per-frame RMS difference: `+1` when the model fits
/// better than the baseline, `-1` when the baseline does. A region's
/// [`share`](RegionDiff::share) is already signed: it is the region's part of the *net* change
/// in summed squared marker RMS, so the regions that drive the net change have positive shares
/// whichever model wins (issue #10: multiplying it by `sign` again named the regions that go
/// the other way). When the net change in squared error points against `sign` (the per-frame
/// RMS and the summed squared error disagree), no region drives the difference and the phrase
/// says so instead.
fn drivers_phrase(p: &PairComparison, sign: Real) -> Option<String> {
    let total: Real = p.markers.iter().map(squared_reduction).sum();
    let lead = total * sign;
    if lead.is_nan() || lead <= 0.0 {
        let other = if sign > 0.0 { &p.baseline } else { &p.model };
        return (lead < 0.0).then(|| {
            format!("by summed squared marker error, though, the {other} model fits better")
        });
    }
    let mut regions: Vec<(&RegionDiff, Real)> = p
        .regions
        .iter()
        .filter_map(|r| Some((r, r.share?)))
        .filter(|(_, s)| *s > 0.0)
        .collect();
    regions.sort_by(|a, b| b.1.total_cmp(&a.1));
    let mut chosen = Vec::new();
    let mut cum = 0.0;
    for (r, share) in regions {
        if chosen.len() == 3 || cum >= 0.6 {
            break;
        }
        cum += share;
        let mut ms: Vec<(Real, &str)> = p
            .markers
            .iter()
            .filter(|m| m.region == r.region)
            .filter_map(|m| {
                let d = m.difference?;
                (d.significant() && d.mean * sign > 0.0)
                    .then_some((d.mean * sign, m.label.as_str()))
            })
            .collect();
        ms.sort_by(|a, b| b.0.total_cmp(&a.0));
        let names: Vec<&str> = ms.iter().take(3).map(|m| m.1).collect();
        let words = if names.is_empty() {
            r.region.words().to_string()
        } else {
            format!("{} ({})", r.region.words(), names.join(", "))
        };
        chosen.push((words, share));
    }
    if chosen.is_empty() {
        return None;
    }
    let words: Vec<String> = chosen.iter().map(|c| c.0.clone()).collect();
    let shares: Vec<String> = chosen
        .iter()
        .map(|c| format!("{:.0} %", c.1 * 100.0))
        .collect();
    let of_what = if sign > 0.0 {
        "of the reduction in squared error".to_string()
    } else {
        format!("of the {} model's excess squared error", p.model)
    };
    let verb = if sign > 0.0 {
        "the improvement comes mostly from"
    } else {
        "the difference comes mostly from"
    };
    Some(format!(
        "{verb} the {} markers ({} {of_what})",
        and_list(&words),
        and_list(&shares)
    ))
}

/// A marker's reduction in squared RMS, `rms_base² − rms_model²` (mm²); 0 when either is
/// missing. Summed over a region and divided by the sum over all markers, it is the region's
/// [`share`](RegionDiff::share).
fn squared_reduction(m: &MarkerDiff) -> Real {
    match (m.rms_base_mm, m.rms_model_mm) {
        (Some(a), Some(b)) => a * a - b * b,
        _ => 0.0,
    }
}

pub(crate) fn and_list(parts: &[String]) -> String {
    match parts.len() {
        0 => String::new(),
        1 => parts[0].clone(),
        n => format!("{} and {}", parts[..n - 1].join(", "), parts[n - 1]),
    }
}

/// The one-paragraph summary of a comparison, in plain words.
pub fn summary_paragraph(c: &Comparison) -> String {
    let mut s = String::new();
    let cal = match &c.calibration {
        Some(words) => words.as_str(),
        None if c.calibrated => "calibrated on the static trial",
        None => "each as loaded, without a static calibration",
    };
    let n = c.models.len();
    let fitted = if n == 1 {
        "1 model was fitted".to_string()
    } else {
        format!("{n} models were fitted")
    };
    s.push_str(&format!("On {}, {fitted} ({cal}). ", c.trial));
    for p in &c.comparisons {
        let Some(d) = p.rms_difference else {
            s.push_str(&format!(
                "{} and {} share too few solved frames to compare. ",
                p.model, p.baseline
            ));
            continue;
        };
        // Two decimals when one would print the difference as 0.0 mm.
        let places = if d.mean.abs() < 0.05 { 2 } else { 1 };
        if !d.significant() && d.mean.abs() < 0.05 {
            s.push_str(&format!(
                "The {} and {} models fit equally well on average (per-frame RMS difference \
                 {:+.2} mm, 95 % CI {:+.2} to {:+.2} mm over {} frames, within the frame-to-frame \
                 noise). ",
                p.model, p.baseline, d.mean, d.ci_low, d.ci_high, d.n
            ));
            for (who, at) in [(&p.model, &p.improved), (&p.baseline, &p.worsened)] {
                if !at.is_empty() {
                    let top: Vec<String> = at.iter().take(4).cloned().collect();
                    s.push_str(&format!(
                        "The {who} model fits better at {}. ",
                        and_list(&top)
                    ));
                }
            }
            continue;
        }
        let (better, worse, sign): (&String, &String, Real) = if d.mean >= 0.0 {
            (&p.model, &p.baseline, 1.0)
        } else {
            (&p.baseline, &p.model, -1.0)
        };
        let (lo, hi) = if sign > 0.0 {
            (d.ci_low, d.ci_high)
        } else {
            (-d.ci_high, -d.ci_low)
        };
        s.push_str(&format!(
            "The {better} model fits {:.places$} mm better than the {worse} model on average \
             (per-frame RMS, 95 % CI {lo:.places$} to {hi:.places$} mm over {} frames)",
            d.mean.abs(),
            d.n
        ));
        if d.significant() {
            s.push_str(", more than the frame-to-frame noise");
        } else {
            s.push_str(", which is within the frame-to-frame noise");
        }
        if let Some(d) = drivers_phrase(p, sign) {
            s.push_str(&format!("; {d}"));
        }
        s.push_str(". ");
        let against = if sign > 0.0 { &p.worsened } else { &p.improved };
        if !against.is_empty() {
            let top: Vec<String> = against.iter().take(4).cloned().collect();
            s.push_str(&format!(
                "The {worse} model fits better at {}. ",
                and_list(&top)
            ));
        }
    }
    let cost: Vec<String> = c
        .models
        .iter()
        .map(|m| {
            format!(
                "{} {:.2} s ({} iterations per frame)",
                m.name,
                m.seconds,
                m.iterations_per_frame
                    .map(|v| format!("{v:.1}"))
                    .unwrap_or_else(|| "–".into())
            )
        })
        .collect();
    s.push_str(&format!("Solve cost: {}.", cost.join(", ")));
    s
}

fn stat_cells(d: Option<PairedStat>) -> String {
    match d {
        Some(d) => format!(
            "{:+.2} | {:+.2} to {:+.2} | {} | {}",
            d.mean,
            d.ci_low,
            d.ci_high,
            d.n,
            if d.significant() { "yes" } else { "no" }
        ),
        None => "– | – | – | –".into(),
    }
}

/// Per model, how it was calibrated and its quality verdict (`compare.md`, `report.html`);
/// empty when `compare` recorded neither.
pub fn subject_fit_lines(c: &Comparison) -> Vec<String> {
    c.models
        .iter()
        .filter(|m| m.calibration.is_some() || m.quality.is_some())
        .map(|m| {
            format!(
                "{}: {}; fit quality {}",
                m.name,
                m.calibration
                    .as_deref()
                    .unwrap_or("calibration not recorded"),
                m.quality
                    .as_ref()
                    .map_or("not judged".to_string(), |q| q.line())
            )
        })
        .collect()
}

/// `compare.md`: the models table, the per-marker and per-region differences, the summary.
pub fn to_markdown(c: &Comparison) -> String {
    let mut s = format!("# Model comparison: {}\n\n{}\n\n", c.trial, c.summary);
    s.push_str("## Models\n\n| model | frames | solved | mean RMS (mm) | max RMS (mm) | time (s) | iterations/frame |\n|---|---|---|---|---|---|---|\n");
    for m in &c.models {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {:.2} | {} |\n",
            m.name,
            m.frames,
            m.solved,
            mm(m.mean_rms_mm),
            mm(m.max_rms_mm),
            m.seconds,
            m.iterations_per_frame
                .map(|v| format!("{v:.1}"))
                .unwrap_or_else(|| "–".into())
        ));
    }
    let fits = subject_fit_lines(c);
    if !fits.is_empty() {
        s.push_str("\n## Subject calibration and fit quality\n\n");
        for l in fits {
            s.push_str(&format!("- {l}\n"));
        }
    }
    for p in &c.comparisons {
        s.push_str(&format!(
            "\n## {} against {}\n\nDifference = error({}) − error({}), in mm: positive means {} fits better. \
             95 % paired t interval over frames (frames taken as independent; compare.json also has the autocorrelation-corrected interval).\n\n",
            p.model, p.baseline, p.baseline, p.model, p.model
        ));
        s.push_str(&format!(
            "Per-frame RMS: mean | 95 % CI | frames | significant = {}\n\n",
            stat_cells(p.rms_difference)
        ));
        s.push_str("| region | markers | share of the net change | mean diff (mm) | 95 % CI (mm) | frames | significant |\n|---|---|---|---|---|---|---|\n");
        for r in &p.regions {
            s.push_str(&format!(
                "| {} | {} | {} | {} |\n",
                r.region.words(),
                r.markers.join(" "),
                r.share
                    .map(|v| format!("{:.0} %", v * 100.0))
                    .unwrap_or_else(|| "–".into()),
                stat_cells(r.difference)
            ));
        }
        s.push_str(&format!(
            "\n| marker | region | RMS {} (mm) | RMS {} (mm) | mean diff (mm) | 95 % CI (mm) | frames | significant |\n|---|---|---|---|---|---|---|---|\n",
            p.baseline, p.model
        ));
        for m in &p.markers {
            s.push_str(&format!(
                "| {} | {} | {} | {} | {} |\n",
                m.label,
                m.region.words(),
                mm(m.rms_base_mm),
                mm(m.rms_model_mm),
                stat_cells(m.difference)
            ));
        }
    }
    s
}
