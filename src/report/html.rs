//! Self-contained HTML reports: inline SVG plots, tables and the summary paragraph, with no
//! external resource (no stylesheet link, no font; the 3D view's scripts are inline, see
//! [`view`](super::view)), so that a report opens offline and can be mailed as one file.

use super::compare::{Comparison, PairedStat};
use crate::math::Real;

/// Escapes text for HTML.
///
/// ```
/// assert_eq!(anatomik::report::escape_html("a<b & \"c\""), "a&lt;b &amp; &quot;c&quot;");
/// ```
pub fn escape_html(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '&' => out.push_str("&amp;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

const STYLE: &str = "body{font-family:sans-serif;max-width:1150px;margin:2em auto;color:#222;line-height:1.4}\
table{border-collapse:collapse;margin:1em 0;font-size:0.9em}th,td{border:1px solid #bbb;padding:3px 8px;text-align:right}\
th{background:#eee}td:first-child,th:first-child,td.l{text-align:left}.better{background:#dfd}.worse{background:#fdd}\
.summary{background:#f6f6ff;border-left:4px solid #669;padding:0.6em 1em}figure{margin:1.5em 0}svg{max-width:100%;height:auto}";

/// Opens a page with its title and the inline stylesheet.
pub fn page_start(title: &str) -> String {
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>{t}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n<h1>{t}</h1>\n",
        t = escape_html(title)
    )
}

/// Closes a page.
pub fn page_end() -> &'static str {
    "</body>\n</html>\n"
}

fn num(v: Option<Real>, digits: usize) -> String {
    v.map(|v| format!("{v:.digits$}"))
        .unwrap_or_else(|| "–".into())
}

fn stat_cells(d: Option<PairedStat>) -> String {
    match d {
        Some(d) => {
            let class = if !d.significant() {
                ""
            } else if d.mean > 0.0 {
                " class=\"better\""
            } else {
                " class=\"worse\""
            };
            format!(
                "<td{class}>{:+.2}</td><td>{:+.2} to {:+.2}</td><td>{}</td>",
                d.mean, d.ci_low, d.ci_high, d.n
            )
        }
        None => "<td>–</td><td>–</td><td>–</td>".into(),
    }
}

/// Strips an XML declaration so that an SVG document can be inlined.
fn inline_svg(svg: &str) -> &str {
    match svg.find("<svg") {
        Some(i) => &svg[i..],
        None => svg,
    }
}

/// A figure with an inline SVG and a caption.
pub fn figure(caption: &str, svg: &str) -> String {
    format!(
        "<figure>\n{}\n<figcaption>{}</figcaption>\n</figure>\n",
        inline_svg(svg),
        escape_html(caption)
    )
}

/// `report.html` of one comparison: the summary, the models table, per-region and per-marker
/// differences, then the plots (`(caption, svg)` pairs), all inline.
pub fn compare_html(c: &Comparison, plots: &[(String, String)]) -> String {
    compare_html_with(c, plots, None)
}

/// [`compare_html`] with the 3D view ([`view_section`](super::view::view_section)) under its
/// own heading (`#view`), after the plots.
pub fn compare_html_with(c: &Comparison, plots: &[(String, String)], view: Option<&str>) -> String {
    let mut s = page_start(&format!("Model comparison: {}", c.trial));
    s.push_str(&format!(
        "<p class=\"summary\">{}</p>\n",
        escape_html(&c.summary)
    ));
    s.push_str("<h2>Models</h2>\n<table>\n<tr><th>model</th><th>frames</th><th>solved</th><th>mean RMS (mm)</th><th>max RMS (mm)</th><th>time (s)</th><th>iterations/frame</th></tr>\n");
    for m in &c.models {
        s.push_str(&format!(
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{:.2}</td><td>{}</td></tr>\n",
            escape_html(&m.name),
            m.frames,
            m.solved,
            num(m.mean_rms_mm, 2),
            num(m.max_rms_mm, 2),
            m.seconds,
            num(m.iterations_per_frame, 1)
        ));
    }
    s.push_str("</table>\n");
    let fits = super::compare::subject_fit_lines(c);
    if !fits.is_empty() {
        s.push_str("<h2>Subject calibration and fit quality</h2>\n<ul>\n");
        for l in fits {
            s.push_str(&format!("<li>{}</li>\n", escape_html(&l)));
        }
        s.push_str("</ul>\n");
    }
    for p in &c.comparisons {
        let (b, m) = (escape_html(&p.baseline), escape_html(&p.model));
        s.push_str(&format!(
            "<h2>{m} against {b}</h2>\n<p>Difference = error({b}) − error({m}) in mm, paired over the frames both solved; \
             positive (green) means {m} fits better, red means worse, uncoloured is within the noise (the 95 % interval contains 0).</p>\n"
        ));
        s.push_str("<table>\n<tr><th>region</th><th>markers</th><th>share of the net change</th><th>mean diff (mm)</th><th>95 % CI (mm)</th><th>frames</th></tr>\n");
        s.push_str(&format!(
            "<tr><td>all (per-frame RMS)</td><td></td><td>100 %</td>{}</tr>\n",
            stat_cells(p.rms_difference)
        ));
        for r in &p.regions {
            s.push_str(&format!(
                "<tr><td>{}</td><td class=\"l\">{}</td><td>{}</td>{}</tr>\n",
                r.region.words(),
                escape_html(&r.markers.join(" ")),
                num(r.share.map(|v| v * 100.0), 0) + " %",
                stat_cells(r.difference)
            ));
        }
        s.push_str("</table>\n<table>\n");
        s.push_str(&format!(
            "<tr><th>marker</th><th>region</th><th>RMS {b} (mm)</th><th>RMS {m} (mm)</th><th>mean diff (mm)</th><th>95 % CI (mm)</th><th>frames</th></tr>\n"
        ));
        for d in &p.markers {
            s.push_str(&format!(
                "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td>{}</tr>\n",
                escape_html(&d.label),
                d.region.words(),
                num(d.rms_base_mm, 2),
                num(d.rms_model_mm, 2),
                stat_cells(d.difference)
            ));
        }
        s.push_str("</table>\n");
    }
    s.push_str("<h2>Plots</h2>\n");
    for (caption, svg) in plots {
        s.push_str(&figure(caption, svg));
    }
    if let Some(v) = view {
        s.push_str("<h2 id=\"view\">3D view</h2>\n");
        s.push_str(v);
    }
    s.push_str(page_end());
    s
}
