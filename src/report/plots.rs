//! SVG plots of a comparison, rendered by plotters' SVG backend into `String`s (text is left
//! as SVG `<text>` for the browser to render; no font files are read).
//!
//! - [`residual_plot`]: per-frame RMS of each model over the trial;
//! - [`marker_difference_plot`]: per-marker mean difference with its 95 % interval;
//! - [`joint_plot`]: the primary coordinates of every model overlaid, one panel each;
//! - [`secondary_plot`]: the secondary motions (coupled motions, readouts) of the models that
//!   have them.

use plotters::prelude::*;

use super::compare::{ModelRun, PairComparison};
use crate::ik::FrameStatus;
use crate::math::{DEG, Real};
use crate::model::Quantity;

/// A plot could not be drawn.
#[derive(Debug, thiserror::Error)]
#[error("drawing the {plot} plot: {message}")]
pub struct PlotError {
    /// Which plot.
    pub plot: &'static str,
    /// The backend's message.
    pub message: String,
}

const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(140, 86, 75),
];

/// The colour of the `i`-th model (the same in every plot and in the HTML legend).
pub fn model_colour(i: usize) -> (u8, u8, u8) {
    let c = PALETTE[i % PALETTE.len()];
    (c.0, c.1, c.2)
}

fn err<E: std::fmt::Display>(plot: &'static str) -> impl Fn(E) -> PlotError {
    move |e| PlotError {
        plot,
        message: e.to_string(),
    }
}

/// Contiguous finite runs of `(x, y)`, so that gaps stay gaps.
fn segments(points: impl Iterator<Item = (Real, Real)>) -> Vec<Vec<(Real, Real)>> {
    let mut out: Vec<Vec<(Real, Real)>> = vec![Vec::new()];
    for (x, y) in points {
        if x.is_finite() && y.is_finite() {
            out.last_mut().expect("non-empty").push((x, y));
        } else if !out.last().expect("non-empty").is_empty() {
            out.push(Vec::new());
        }
    }
    out.retain(|s| !s.is_empty());
    out
}

fn range(values: impl Iterator<Item = Real>) -> (Real, Real) {
    let (mut lo, mut hi) = (Real::INFINITY, Real::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-6);
    (lo - pad, hi + pad)
}

fn time_range(runs: &[ModelRun]) -> (Real, Real) {
    let (lo, hi) = range(
        runs.iter()
            .flat_map(|r| r.solution.frames.iter().map(|f| f.time)),
    );
    if hi > lo { (lo, hi) } else { (lo, lo + 1.0) }
}

/// Per-frame RMS (mm) of each model against time.
///
/// # Errors
/// [`PlotError`] when the backend fails.
pub fn residual_plot(runs: &[ModelRun]) -> Result<String, PlotError> {
    residual_plot_with_frame(runs).map(|(svg, _)| svg)
}

/// Where a plot's time axis lies in its SVG: the 3D view draws its time cursor over it.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TimeAxisFrame {
    /// The SVG's width (px).
    pub width: u32,
    /// The plotting area's left and right edges (px).
    pub left: i32,
    /// See `left`.
    pub right: i32,
    /// The times (s) at `left` and `right`.
    pub t0: Real,
    /// See `t0`.
    pub t1: Real,
}

/// [`residual_plot`] and where its time axis lies.
///
/// # Errors
/// [`PlotError`] when the backend fails.
pub fn residual_plot_with_frame(runs: &[ModelRun]) -> Result<(String, TimeAxisFrame), PlotError> {
    let e = err("residual");
    let mut svg = String::new();
    let frame;
    {
        let root = SVGBackend::with_string(&mut svg, (900, 380)).into_drawing_area();
        root.fill(&WHITE).map_err(&e)?;
        let (t0, t1) = time_range(runs);
        let (_, ymax) = range(runs.iter().flat_map(|r| {
            r.solution
                .frames
                .iter()
                .filter(|f| f.status == FrameStatus::Solved)
                .map(|f| f.rms * 1e3)
        }));
        let mut chart = ChartBuilder::on(&root)
            .caption("Per-frame RMS marker error", ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(55)
            .build_cartesian_2d(t0..t1, 0.0..ymax.max(1e-3))
            .map_err(&e)?;
        let (xs, _) = chart.plotting_area().get_pixel_range();
        frame = TimeAxisFrame {
            width: 900,
            left: xs.start,
            right: xs.end,
            t0,
            t1,
        };
        chart
            .configure_mesh()
            .x_desc("time (s)")
            .y_desc("RMS (mm)")
            .draw()
            .map_err(&e)?;
        for (i, r) in runs.iter().enumerate() {
            let colour = PALETTE[i % PALETTE.len()];
            let pts = r.solution.frames.iter().map(|f| {
                let y = if f.status == FrameStatus::Solved {
                    f.rms * 1e3
                } else {
                    Real::NAN
                };
                (f.time, y)
            });
            for (k, seg) in segments(pts).into_iter().enumerate() {
                let s = chart
                    .draw_series(LineSeries::new(seg, colour.stroke_width(2)))
                    .map_err(&e)?;
                if k == 0 {
                    s.label(r.name).legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
                    });
                }
            }
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(&e)?;
        root.present().map_err(&e)?;
    }
    Ok((svg, frame))
}

/// Per-frame RMS (mm) of each model over the gait cycle (0–100 %, heel strike to heel strike),
/// one thin line per cycle. `None` without cycles.
///
/// # Errors
/// [`PlotError`] when the backend fails.
pub fn cycle_residual_plot(
    runs: &[ModelRun],
    cycles: &[super::gait::GaitCycle],
) -> Result<Option<String>, PlotError> {
    if cycles.is_empty() {
        return Ok(None);
    }
    let e = err("gait-cycle residual");
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (900, 380)).into_drawing_area();
        root.fill(&WHITE).map_err(&e)?;
        let rms = |r: &ModelRun, f: usize| {
            r.solution
                .frames
                .get(f)
                .filter(|x| x.status == FrameStatus::Solved)
                .map_or(Real::NAN, |x| x.rms * 1e3)
        };
        let (_, ymax) = range(runs.iter().flat_map(|r| {
            cycles
                .iter()
                .flat_map(move |c| (c.start..=c.end).map(move |f| rms(r, f)))
        }));
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!(
                    "Per-frame RMS over the gait cycle ({} cycles)",
                    cycles.len()
                ),
                ("sans-serif", 20),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(55)
            .build_cartesian_2d(0.0..100.0, 0.0..ymax.max(1e-3))
            .map_err(&e)?;
        chart
            .configure_mesh()
            .x_desc("gait cycle (%, heel strike to heel strike)")
            .y_desc("RMS (mm)")
            .draw()
            .map_err(&e)?;
        for (i, r) in runs.iter().enumerate() {
            let colour = PALETTE[i % PALETTE.len()];
            for (k, c) in cycles.iter().enumerate() {
                let len = (c.end - c.start).max(1) as Real;
                let pts =
                    (c.start..=c.end).map(|f| (100.0 * (f - c.start) as Real / len, rms(r, f)));
                for (j, seg) in segments(pts).into_iter().enumerate() {
                    let s = chart
                        .draw_series(LineSeries::new(seg, colour.stroke_width(1)))
                        .map_err(&e)?;
                    if k == 0 && j == 0 {
                        s.label(r.name).legend(move |(x, y)| {
                            PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
                        });
                    }
                }
            }
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(&e)?;
        root.present().map_err(&e)?;
    }
    Ok(Some(svg))
}

/// Per-marker mean difference `error(baseline) − error(model)` (mm) with its 95 % interval;
/// above zero the model fits better.
///
/// # Errors
/// [`PlotError`] when the backend fails.
pub fn marker_difference_plot(p: &PairComparison) -> Result<String, PlotError> {
    let e = err("marker difference");
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (900, 400)).into_drawing_area();
        root.fill(&WHITE).map_err(&e)?;
        let rows: Vec<(&str, Real, Real, Real)> = p
            .markers
            .iter()
            .filter_map(|m| {
                let d = m.difference?;
                Some((m.label.as_str(), d.mean, d.ci_low, d.ci_high))
            })
            .collect();
        let (lo, hi) = range(
            rows.iter()
                .flat_map(|r| [r.2, r.3])
                .chain(std::iter::once(0.0)),
        );
        let n = rows.len().max(1);
        let labels: Vec<String> = rows.iter().map(|r| r.0.to_string()).collect();
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!(
                    "Per-marker difference, {} − {} (mm; > 0: {} fits better)",
                    p.baseline, p.model, p.model
                ),
                ("sans-serif", 18),
            )
            .margin(12)
            .x_label_area_size(60)
            .y_label_area_size(55)
            .build_cartesian_2d(-0.5..(n as Real - 0.5), lo..hi)
            .map_err(&e)?;
        let fmt = |x: &Real| {
            let i = x.round();
            if (x - i).abs() < 0.01 && i >= 0.0 {
                labels.get(i as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        };
        chart
            .configure_mesh()
            .x_labels(n * 2 + 1)
            .x_label_formatter(&fmt)
            .x_label_style(
                ("sans-serif", 11)
                    .into_font()
                    .transform(FontTransform::Rotate90),
            )
            .y_desc("difference (mm)")
            .disable_x_mesh()
            .draw()
            .map_err(&e)?;
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(-0.5, 0.0), (n as Real - 0.5, 0.0)],
                BLACK.stroke_width(1),
            )))
            .map_err(&e)?;
        let colour = PALETTE[1];
        chart
            .draw_series(rows.iter().enumerate().map(|(i, r)| {
                PathElement::new(
                    vec![(i as Real, r.2), (i as Real, r.3)],
                    colour.stroke_width(2),
                )
            }))
            .map_err(&e)?;
        chart
            .draw_series(
                rows.iter()
                    .enumerate()
                    .map(|(i, r)| Circle::new((i as Real, r.1), 4, colour.filled())),
            )
            .map_err(&e)?;
        root.present().map_err(&e)?;
    }
    Ok(svg)
}

/// A curve: its quantity and `(time, value)` samples (NaN = gap).
type Curve = (Quantity, Vec<(Real, Real)>);

/// One panel per named curve, every model that has it overlaid.
fn curves_plot(
    runs: &[ModelRun],
    plot: &'static str,
    title: &str,
    names: &[String],
    curve: &dyn Fn(&ModelRun, &str) -> Option<Curve>,
) -> Result<String, PlotError> {
    let e = err(plot);
    let cols = 4usize;
    let rows = names.len().div_ceil(cols).max(1);
    let (w, panel_h) = (1100u32, 190u32);
    let mut svg = String::new();
    {
        let root =
            SVGBackend::with_string(&mut svg, (w, 40 + panel_h * rows as u32)).into_drawing_area();
        root.fill(&WHITE).map_err(&e)?;
        let root = root.titled(title, ("sans-serif", 20)).map_err(&e)?;
        let panels = root.split_evenly((rows, cols));
        let (t0, t1) = time_range(runs);
        for (name, area) in names.iter().zip(panels.iter()) {
            let series: Vec<(usize, Curve)> = runs
                .iter()
                .enumerate()
                .filter_map(|(i, r)| curve(r, name).map(|c| (i, c)))
                .collect();
            let unit = match series.first().map(|s| s.1.0) {
                Some(Quantity::Length) => "m",
                _ => "deg",
            };
            let (lo, hi) = range(series.iter().flat_map(|s| s.1.1.iter().map(|p| p.1)));
            let mut chart = ChartBuilder::on(area)
                .caption(format!("{name} ({unit})"), ("sans-serif", 13))
                .margin(6)
                .x_label_area_size(22)
                .y_label_area_size(38)
                .build_cartesian_2d(t0..t1, lo..hi)
                .map_err(&e)?;
            chart
                .configure_mesh()
                .x_labels(4)
                .y_labels(4)
                .label_style(("sans-serif", 10))
                .draw()
                .map_err(&e)?;
            for (i, (_, c)) in series {
                let colour = PALETTE[i % PALETTE.len()];
                for seg in segments(c.into_iter()) {
                    chart
                        .draw_series(LineSeries::new(seg, colour.stroke_width(2)))
                        .map_err(&e)?;
                }
            }
        }
        root.present().map_err(&e)?;
    }
    Ok(svg)
}

fn display(v: Real, q: Quantity) -> Real {
    match q {
        Quantity::Angle => v / DEG,
        Quantity::Length => v,
    }
}

fn union(lists: impl Iterator<Item = Vec<String>>) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for l in lists {
        for n in l {
            if !out.contains(&n) {
                out.push(n);
            }
        }
    }
    out
}

/// The primary coordinates of every model overlaid against time, one panel per coordinate
/// (degrees, or metres for translations); unobserved samples are left out.
///
/// # Errors
/// [`PlotError`] when the backend fails.
pub fn joint_plot(runs: &[ModelRun]) -> Result<String, PlotError> {
    let names = union(runs.iter().map(|r| r.solution.coordinates.clone()));
    let legend = legend_text(runs);
    curves_plot(
        runs,
        "joint curves",
        &format!("Primary coordinates ({legend})"),
        &names,
        &|r, name| {
            let s = r.solution;
            let c = s.coordinates.iter().position(|n| n == name)?;
            let q = s.quantities[c];
            Some((
                q,
                s.frames
                    .iter()
                    .enumerate()
                    .map(|(f, fr)| {
                        let v = if s.observed[f][c] {
                            display(s.q[f][c], q)
                        } else {
                            Real::NAN
                        };
                        (fr.time, v)
                    })
                    .collect(),
            ))
        },
    )
}

/// The secondary motions (coupled motions and readouts) of the models that have them, overlaid
/// where several share a name. `None` when no model has any.
///
/// # Errors
/// [`PlotError`] when the backend fails.
pub fn secondary_plot(runs: &[ModelRun]) -> Result<Option<String>, PlotError> {
    let names = union(runs.iter().map(|r| r.solution.secondary_names.clone()));
    if names.is_empty() {
        return Ok(None);
    }
    let legend = legend_text(runs);
    curves_plot(
        runs,
        "secondary motions",
        &format!("Secondary motions ({legend})"),
        &names,
        &|r, name| {
            let s = r.solution;
            let k = s.secondary_names.iter().position(|n| n == name)?;
            let q = s.secondary_quantities[k];
            Some((
                q,
                s.frames
                    .iter()
                    .enumerate()
                    .map(|(f, fr)| (fr.time, display(s.secondary[f][k], q)))
                    .collect(),
            ))
        },
    )
    .map(Some)
}

fn legend_text(runs: &[ModelRun]) -> String {
    const NAMES: [&str; 6] = ["blue", "red", "green", "purple", "orange", "brown"];
    runs.iter()
        .enumerate()
        .map(|(i, r)| format!("{}: {}", r.name, NAMES[i % NAMES.len()]))
        .collect::<Vec<_>>()
        .join(", ")
}
