//! [`MarkerTrajectories`]: what every marker reader (C3D, TRC, …) produces.

use crate::math::{Iso3, Real, Vec3};

/// The length unit a file stored its coordinates in (before conversion to metres).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LengthUnit {
    /// Millimetres.
    Mm,
    /// Centimetres.
    Cm,
    /// Metres.
    M,
    /// Inches.
    In,
    /// The "CMU unit" of the widely used BVH conversions of the CMU motion-capture database
    /// (cgspeed's 3ds Max and MotionBuilder files): 1/0.45 inch, taken as 0.056444 m, the
    /// factor between the two CMU 131_01 files of the test corpus (docs/formats.md § BVH).
    Cmu,
}

impl LengthUnit {
    /// Metres per one unit.
    pub fn to_metres(self) -> Real {
        match self {
            LengthUnit::Mm => 1e-3,
            LengthUnit::Cm => 1e-2,
            LengthUnit::M => 1.0,
            LengthUnit::In => 0.0254,
            LengthUnit::Cmu => 0.056444,
        }
    }

    /// Parses a unit string as written in files ("mm", "MM", "m", "cm", "in"), ignoring
    /// surrounding whitespace and NUL padding. Returns `None` for anything else.
    pub fn parse(s: &str) -> Option<LengthUnit> {
        let t = s.trim_matches(|c: char| c.is_whitespace() || c == '\0');
        match t.to_ascii_lowercase().as_str() {
            "mm" | "millimeter" | "millimeters" | "millimetre" | "millimetres" => {
                Some(LengthUnit::Mm)
            }
            "cm" | "centimeter" | "centimeters" => Some(LengthUnit::Cm),
            "m" | "meter" | "meters" | "metre" | "metres" => Some(LengthUnit::M),
            "in" | "inch" | "inches" => Some(LengthUnit::In),
            "cmu" => Some(LengthUnit::Cmu),
            _ => None,
        }
    }

    /// The canonical short name ("mm", "cm", "m", "in", "cmu").
    pub fn as_str(self) -> &'static str {
        match self {
            LengthUnit::Mm => "mm",
            LengthUnit::Cm => "cm",
            LengthUnit::M => "m",
            LengthUnit::In => "in",
            LengthUnit::Cmu => "cmu",
        }
    }
}

/// How the source unit of a trajectory set was decided.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(tag = "from", content = "unit", rename_all = "snake_case")]
pub enum UnitSource {
    /// The file stated it (e.g. POINT:UNITS, the TRC `Units` field).
    File(LengthUnit),
    /// The file did not state it; it was inferred from the coordinate magnitudes.
    Inferred(LengthUnit),
    /// The user overrode it (e.g. `--units`).
    Override(LengthUnit),
}

impl UnitSource {
    /// The unit that was applied, whatever its source.
    pub fn unit(self) -> LengthUnit {
        match self {
            UnitSource::File(u) | UnitSource::Inferred(u) | UnitSource::Override(u) => u,
        }
    }
}

/// The lab's vertical axis as the file's coordinates have it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum UpAxis {
    /// +Y is up (OpenSim, TRC exports from OpenSim, BVH).
    Y,
    /// +Z is up (most C3D labs: Vicon, Qualisys, …).
    Z,
}

impl UpAxis {
    /// The rigid transform from this lab frame to anatomik's world frame, which is Y-up
    /// (X forward, Y up, Z right, as OpenSim). For Z-up labs this is a rotation of −90° about X:
    /// lab (x, y, z) ↦ world (x, z, −y).
    pub fn world_from_lab(self) -> Iso3 {
        match self {
            UpAxis::Y => Iso3::identity(),
            UpAxis::Z => Iso3::rotation(Vec3::new(-std::f64::consts::FRAC_PI_2, 0.0, 0.0)),
        }
    }
}

/// Whether a point is a measured marker or a model output (Plug-in Gait angles, forces, …)
/// that some vendors store as points.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PointKind {
    /// A measured marker.
    Marker,
    /// A computed quantity stored in the point section (angles, forces, moments, powers, …).
    ModelOutput,
}

/// Marker trajectories: `samples × markers` positions in metres, NaN where missing.
///
/// Readers fill this once; everything downstream (IK, reports) works on it. Coordinates are in
/// the *lab* frame of the file, converted to metres; [`MarkerTrajectories::up_axis`] records which
/// axis is vertical and [`UpAxis::world_from_lab`] gives the explicit transform to anatomik's world.
#[derive(Clone, Debug)]
pub struct MarkerTrajectories {
    /// Marker labels in file order. Labels may repeat in real files.
    pub labels: Vec<String>,
    /// Kind of each point (same length as `labels`).
    pub kinds: Vec<PointKind>,
    /// Sample rate in Hz.
    pub rate_hz: Real,
    /// Time of each sample in seconds.
    pub time: Vec<Real>,
    /// Positions, row-major: `positions[sample * labels.len() + marker]`, metres, NaN = missing.
    pub positions: Vec<Vec3>,
    /// The unit the file stored coordinates in and how it was decided.
    pub source_units: UnitSource,
    /// The lab's vertical axis as the file has it.
    pub up_axis: UpAxis,
    /// Index in the file of the first sample held: 0, unless a reader was given a
    /// [`TimeWindow`] (then sample `i` here is sample `first_sample + i` of the file).
    pub first_sample: usize,
}

/// Which samples a reader keeps, by time in seconds on the file's own clock (as in
/// [`MarkerTrajectories::time`]): from the sample nearest `from` to the sample nearest `to`,
/// both included, ties going to the earlier sample. `None`, or a bound that is not finite,
/// leaves that end open. When the nearest sample to `to` comes before the nearest to `from`,
/// the samples between the two are kept, so that the caller sees the reversed range.
///
/// With a window, the C3D reader reads only those frames from the file (it seeks), and the TRC
/// reader stops after the row that settles the nearest sample to `to`; memory follows the
/// window, not the file. A solve on a window gives the same result as on the whole trial cut
/// to the same samples.
///
/// ```
/// use anatomik::io::TimeWindow;
/// let time = [0.0, 0.01, 0.02, 0.03, 0.04];
/// let w = TimeWindow { from: Some(0.012), to: Some(0.032) };
/// assert_eq!(w.select(&time), 1..4); // 0.01 ..= 0.03
/// assert_eq!(TimeWindow::default().select(&time), 0..5);
/// assert_eq!(TimeWindow { from: Some(0.03), to: Some(0.01) }.select(&time), 1..4);
/// ```
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TimeWindow {
    /// Start time (s); `None` = the first sample.
    pub from: Option<Real>,
    /// End time (s), inclusive; `None` = the last sample.
    pub to: Option<Real>,
}

impl TimeWindow {
    /// `from`, when it is a finite bound.
    pub fn start(&self) -> Option<Real> {
        self.from.filter(|t| t.is_finite())
    }

    /// `to`, when it is a finite bound.
    pub fn end(&self) -> Option<Real> {
        self.to.filter(|t| t.is_finite())
    }

    /// Whether the window keeps every sample.
    pub fn is_all(&self) -> bool {
        self.start().is_none() && self.end().is_none()
    }

    /// Whether the samples a reader kept for this window (`time`, at `rate_hz`) cover it: both
    /// bounds lie within half a sample of them and `from` does not come after `to`. A window
    /// that reaches outside the file, or is reversed, was clipped to the file's ends; a caller
    /// that reports ranges against the trial's span then needs the whole trial.
    ///
    /// ```
    /// use anatomik::io::TimeWindow;
    /// let kept = [0.50, 0.51, 0.52];
    /// assert!(TimeWindow { from: Some(0.5), to: Some(0.523) }.covers(&kept, 100.0));
    /// assert!(!TimeWindow { from: Some(0.5), to: Some(9.0) }.covers(&kept, 100.0));
    /// assert!(!TimeWindow { from: Some(0.52), to: Some(0.5) }.covers(&kept, 100.0));
    /// ```
    pub fn covers(&self, time: &[Real], rate_hz: Real) -> bool {
        let (Some(&first), Some(&last)) = (time.first(), time.last()) else {
            return self.is_all();
        };
        let half = if rate_hz.is_finite() && rate_hz > 0.0 {
            0.5 / rate_hz
        } else {
            0.0
        };
        let inside = |t: Option<Real>| t.is_none_or(|t| t >= first - half && t <= last + half);
        let ordered = match (self.start(), self.end()) {
            (Some(a), Some(b)) => a <= b,
            _ => true,
        };
        inside(self.start()) && inside(self.end()) && ordered
    }

    /// The samples of `time` the window keeps (empty only when `time` is).
    pub fn select(&self, time: &[Real]) -> std::ops::Range<usize> {
        if time.is_empty() {
            return 0..0;
        }
        let nearest = |t: Real| {
            let mut best = 0;
            for (i, s) in time.iter().enumerate() {
                if (s - t).abs() < (time[best] - t).abs() {
                    best = i;
                }
            }
            best
        };
        let a = self.start().map_or(0, nearest);
        let b = self.end().map_or(time.len() - 1, nearest);
        a.min(b)..a.max(b) + 1
    }
}

impl MarkerTrajectories {
    /// Number of samples (time rows).
    pub fn num_samples(&self) -> usize {
        self.time.len()
    }

    /// Number of points (markers and model outputs).
    pub fn num_points(&self) -> usize {
        self.labels.len()
    }

    /// Positions of every point at `sample`.
    ///
    /// # Panics
    /// If `sample >= self.num_samples()`.
    pub fn sample(&self, sample: usize) -> &[Vec3] {
        let n = self.labels.len();
        &self.positions[sample * n..(sample + 1) * n]
    }

    /// Position of `point` at `sample`, or `None` when missing (any NaN component).
    pub fn get(&self, sample: usize, point: usize) -> Option<Vec3> {
        let p = self.positions[sample * self.labels.len() + point];
        if p.iter().all(|c| c.is_finite()) {
            Some(p)
        } else {
            None
        }
    }

    /// Number of missing samples of `point`.
    pub fn missing_count(&self, point: usize) -> usize {
        (0..self.num_samples())
            .filter(|&s| self.get(s, point).is_none())
            .count()
    }

    /// Index of the first point with this label.
    pub fn index_of(&self, label: &str) -> Option<usize> {
        self.labels.iter().position(|l| l == label)
    }
}

/// Guesses the length unit of coordinates from their magnitudes: a human body spans about
/// 1–2 m, so a lab-space extent (robust: 1st–99th percentile range per axis, largest axis)
/// below 20 suggests metres and above 20 suggests millimetres. Returns `None` when there is no
/// finite coordinate.
pub fn infer_length_unit(raw: &[Vec3]) -> Option<LengthUnit> {
    let mut extent: Real = 0.0;
    for axis in 0..3 {
        let mut v: Vec<Real> = raw
            .iter()
            .map(|p| p[axis])
            .filter(|c| c.is_finite())
            .collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(|a, b| a.total_cmp(b));
        let lo = v[v.len() / 100];
        let hi = v[v.len() - 1 - v.len() / 100];
        extent = extent.max(hi - lo);
    }
    Some(if extent < 20.0 {
        LengthUnit::M
    } else {
        LengthUnit::Mm
    })
}

/// A problem a tolerant reader worked around (ragged row, wrong header count, guessed unit, …).
/// Readers return these next to their result; the CLI prints them.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Warning {
    /// Where in the file: "line 7", "frame 12, marker RASI", "parameter POINT:UNITS", …
    pub place: String,
    /// What was wrong and what the reader did about it.
    pub message: String,
}

impl std::fmt::Display for Warning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.place, self.message)
    }
}

/// A marker sample farther than this from the lab origin (metres) is no lab measurement: the
/// largest capture volumes are tens of metres across, and the 48 real C3D/TRC files of the
/// test corpus stay within 16.0 m (docs/formats.md § Plausibility).
pub const MAX_LAB_DISTANCE_M: Real = 100.0;

/// The median, over frames, of the span of one frame's markers (the diagonal of their bounding
/// box, metres) above which a file is rejected: no one figure spans 10 m. The real corpus'
/// largest median span is 3.84 m (a Plug-in Gait trial with lab markers); garbage read as
/// data spans 35–92 m, millimetres read as metres about 2 000 m.
pub const MAX_MEDIAN_SPAN_M: Real = 10.0;

/// The median frame span (metres) below which the unit is questioned in a warning: 20 mm is
/// smaller than any body segment's marker cluster (metres read as millimetres give ≈ 2 mm).
pub const MIN_MEDIAN_SPAN_M: Real = 0.02;

/// Why a file's coordinates cannot be marker positions in a lab.
#[derive(Debug, thiserror::Error)]
pub enum PlausibilityError {
    /// Most marker samples lie beyond [`MAX_LAB_DISTANCE_M`] from the origin.
    #[error(
        "{far} of {present} marker samples lie beyond {MAX_LAB_DISTANCE_M} m from the lab origin (the farthest {largest:.3e} m, marker {marker} in frame {frame}): these are not lab measurements; {hint}"
    )]
    MostlyFar {
        /// Samples beyond the limit.
        far: usize,
        /// Marker samples present.
        present: usize,
        /// The largest distance (m).
        largest: Real,
        /// Its marker.
        marker: String,
        /// Its frame (0-based).
        frame: usize,
        /// What the data would be in another unit, or why no unit helps.
        hint: String,
    },
    /// One frame's markers span more than one figure can.
    #[error(
        "the markers of one frame span a median {span:.3} m over {frames} frame(s) (one figure spans about 2 m; above {MAX_MEDIAN_SPAN_M} m a file is rejected): {hint}"
    )]
    Span {
        /// The median span (m).
        span: Real,
        /// Frames with at least three markers.
        frames: usize,
        /// What the data would be in another unit, or why no unit helps.
        hint: String,
    },
}

/// The plausibility rules every marker reader applies to what it read (C3D, TRC, and any
/// later format), in one place; `traj` is in metres, `traj.source_units` says how the unit was
/// decided. Only points of kind [`PointKind::Marker`] are checked (model outputs such as
/// angles and powers are not positions).
///
/// 1. A marker sample at exactly (0, 0, 0) is missing (the C3D rule, now for every format);
///    a warning counts them when a file holds such samples as data.
/// 2. A sample farther than [`MAX_LAB_DISTANCE_M`] from the origin becomes missing, with a
///    warning naming the marker, its frames and the largest value.
/// 3. When more than half of the present samples are that far, the file is an error
///    ([`PlausibilityError::MostlyFar`]).
/// 4. When the median span of a frame's markers exceeds [`MAX_MEDIAN_SPAN_M`], the file is an
///    error ([`PlausibilityError::Span`]); below [`MIN_MEDIAN_SPAN_M`] it is a warning.
///
/// Both errors and the small-span warning say which unit, if any, would make the markers span
/// a human figure (0.3–3 m), so that a trial in millimetres read as metres asks for `--units mm`.
///
/// # Errors
/// [`PlausibilityError`] as above.
///
/// ```
/// use anatomik::io::{LengthUnit, MarkerTrajectories, PointKind, UnitSource, UpAxis, check_plausibility};
/// use anatomik::math::Vec3;
///
/// let mut t = MarkerTrajectories {
///     labels: vec!["A".into(), "B".into(), "C".into()],
///     kinds: vec![PointKind::Marker; 3],
///     rate_hz: 100.0,
///     time: vec![0.0, 0.01],
///     positions: vec![
///         Vec3::new(0.1, 1.0, 0.0), Vec3::new(0.3, 0.9, 0.1), Vec3::new(1e27, 0.0, 0.0),
///         Vec3::new(0.1, 1.0, 0.0), Vec3::new(0.3, 0.9, 0.1), Vec3::zeros(),
///     ],
///     source_units: UnitSource::File(LengthUnit::M),
///     up_axis: UpAxis::Y,
///     first_sample: 0,
/// };
/// let mut warnings = Vec::new();
/// check_plausibility(&mut t, &mut warnings)?;
/// assert!(t.get(0, 2).is_none() && t.get(1, 2).is_none()); // far away; exactly (0, 0, 0)
/// assert_eq!(warnings.len(), 2);
/// # Ok::<(), anatomik::io::PlausibilityError>(())
/// ```
pub fn check_plausibility(
    traj: &mut MarkerTrajectories,
    warnings: &mut Vec<Warning>,
) -> Result<(), PlausibilityError> {
    let n = traj.labels.len();
    if n == 0 {
        return Ok(());
    }
    let markers: Vec<usize> = (0..n)
        .filter(|&p| traj.kinds.get(p) != Some(&PointKind::ModelOutput))
        .collect();
    let samples = traj.positions.len() / n;
    let to_file = 1.0 / traj.source_units.unit().to_metres();
    // (frames, largest distance) per marker, for the far samples; zero counts per marker.
    let mut far: Vec<(Vec<usize>, Real)> = vec![(Vec::new(), 0.0); n];
    let mut zeros = vec![0usize; n];
    let (mut present, mut far_count) = (0usize, 0usize);
    let mut farthest = (0.0, 0, 0); // (distance, marker, frame)
    let mut spans_all = Vec::with_capacity(samples);
    for s in 0..samples {
        let row = &traj.positions[s * n..(s + 1) * n];
        spans_all.push(span(markers.iter().map(|&p| row[p])));
        for &p in &markers {
            let x = row[p];
            if !x.iter().all(|c| c.is_finite()) {
                continue;
            }
            if x.iter().all(|&c| c == 0.0) {
                zeros[p] += 1;
                continue;
            }
            present += 1;
            let d = robust_norm(&x);
            if d > MAX_LAB_DISTANCE_M {
                far_count += 1;
                far[p].0.push(s);
                far[p].1 = far[p].1.max(d);
                if d > farthest.0 {
                    farthest = (d, p, s);
                }
            }
        }
    }
    if far_count > 0 && 2 * far_count > present {
        return Err(PlausibilityError::MostlyFar {
            far: far_count,
            present,
            largest: farthest.0,
            marker: traj.labels[farthest.1].clone(),
            frame: farthest.2,
            hint: unit_hint(traj.source_units, median(spans_all)),
        });
    }
    let nan = Vec3::repeat(Real::NAN);
    let zero_total: usize = zeros.iter().sum();
    if zero_total > 0 {
        for s in 0..samples {
            for &p in &markers {
                let x = &mut traj.positions[s * n + p];
                if x.iter().all(|&c| c == 0.0) {
                    *x = nan;
                }
            }
        }
        let named: Vec<String> = (0..n)
            .filter(|&p| zeros[p] > 0)
            .map(|p| format!("{} ({})", traj.labels[p], zeros[p]))
            .collect();
        warnings.push(Warning {
            place: "data".into(),
            message: format!(
                "{zero_total} marker samples at exactly (0, 0, 0) are missing, as in C3D: {}",
                list(&named, 8)
            ),
        });
    }
    for (p, (frames, largest)) in far.iter().enumerate() {
        if frames.is_empty() {
            continue;
        }
        for &s in frames {
            traj.positions[s * n + p] = nan;
        }
        let (t0, t1) = (traj.time[frames[0]], traj.time[frames[frames.len() - 1]]);
        warnings.push(Warning {
            place: format!(
                "marker {}, {} (0-based; t {t0:.3}–{t1:.3} s)",
                traj.labels[p],
                frame_list(frames)
            ),
            message: format!(
                "{} samples beyond {MAX_LAB_DISTANCE_M} m from the lab origin (the farthest {largest:.3e} m, {:.3e} {} as written) are not lab measurements; treated as missing",
                frames.len(),
                largest * to_file,
                traj.source_units.unit().as_str()
            ),
        });
    }
    // Spans again, over the samples kept.
    let spans: Vec<Real> = (0..samples)
        .map(|s| span(markers.iter().map(|&p| traj.positions[s * n + p])))
        .collect();
    let frames = spans.iter().filter(|v| v.is_finite()).count();
    let m = median(spans);
    if m > MAX_MEDIAN_SPAN_M {
        return Err(PlausibilityError::Span {
            span: m,
            frames,
            hint: unit_hint(traj.source_units, m),
        });
    }
    if m < MIN_MEDIAN_SPAN_M {
        warnings.push(Warning {
            place: "data".into(),
            message: format!(
                "the markers of one frame span a median {:.2} mm over {frames} frame(s), less than any body segment: {}",
                m * 1e3,
                unit_hint(traj.source_units, m)
            ),
        });
    }
    Ok(())
}

/// `|x|` without overflow (1e200-sized coordinates).
fn robust_norm(x: &Vec3) -> Real {
    let m = x.amax();
    if m == 0.0 { 0.0 } else { m * (x / m).norm() }
}

/// The diagonal of the bounding box of the finite points, or NaN for fewer than three.
fn span(points: impl Iterator<Item = Vec3>) -> Real {
    let (mut lo, mut hi, mut k) = (
        Vec3::repeat(Real::INFINITY),
        Vec3::repeat(Real::NEG_INFINITY),
        0,
    );
    for x in points {
        if x.iter().all(|c| c.is_finite()) && !x.iter().all(|&c| c == 0.0) {
            lo = lo.inf(&x);
            hi = hi.sup(&x);
            k += 1;
        }
    }
    if k < 3 {
        Real::NAN
    } else {
        robust_norm(&(hi - lo))
    }
}

/// The median of the finite values (NaN when none).
fn median(mut v: Vec<Real>) -> Real {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return Real::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// Which unit, if any, makes a median frame span `span` (metres, under `source`) that of a
/// human figure (0.3–3 m).
fn unit_hint(source: UnitSource, span: Real) -> String {
    let unit = source.unit();
    let how = match source {
        UnitSource::File(_) => "as the file states",
        UnitSource::Inferred(_) => "as inferred from the magnitudes",
        UnitSource::Override(_) => "as overridden",
    };
    let fit = [LengthUnit::Mm, LengthUnit::Cm, LengthUnit::M]
        .into_iter()
        .filter(|&u| u != unit)
        .map(|u| (u, span * u.to_metres() / unit.to_metres()))
        .find(|(_, s)| (0.3..=3.0).contains(s));
    match fit {
        Some((u, s)) => format!(
            "read in {} ({how}); read in {} they would span {s:.2} m, as a figure does: if that is the file's unit, override it (--units {})",
            unit.as_str(),
            u.as_str(),
            u.as_str()
        ),
        None if span.is_finite() => format!(
            "read in {} ({how}); no length unit makes them span a human figure, so the data are not marker coordinates (a wrong scale or data start in the header?)",
            unit.as_str()
        ),
        None => format!(
            "read in {} ({how}); the data are not marker coordinates",
            unit.as_str()
        ),
    }
}

/// "frames 3, 7, 12" / "frames 0–299" / "frames 0–9, 20, … (14 ranges)": 0-based frame
/// indices, consecutive runs as ranges.
fn frame_list(frames: &[usize]) -> String {
    let mut runs: Vec<(usize, usize)> = Vec::new();
    for &f in frames {
        match runs.last_mut() {
            Some((_, e)) if *e + 1 == f => *e = f,
            _ => runs.push((f, f)),
        }
    }
    let text: Vec<String> = runs
        .iter()
        .map(|&(a, b)| {
            if a == b {
                a.to_string()
            } else {
                format!("{a}–{b}")
            }
        })
        .collect();
    let word = if frames.len() == 1 { "frame" } else { "frames" };
    format!("{word} {}", list(&text, 6))
}

/// The first `max` items, comma-separated, then "and N more".
fn list(items: &[String], max: usize) -> String {
    if items.len() <= max {
        items.join(", ")
    } else {
        format!(
            "{}, and {} more",
            items[..max].join(", "),
            items.len() - max
        )
    }
}
