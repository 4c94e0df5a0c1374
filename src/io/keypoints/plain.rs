//! The plain keypoint CSV: a header `frame, NAME_x, NAME_y[, NAME_c], …` (the confidence column
//! may also be named `NAME_confidence`, `NAME_likelihood` or `NAME_score`; without one every
//! point has confidence 1), then one row per frame; empty cells or `nan` are missing points.
//! Pixels in the OpenCV convention.
//!
//! ```
//! use anatomik::io::keypoints::parse_keypoint_csv;
//! let t = parse_keypoint_csv("frame,RKnee_x,RKnee_y,RKnee_c\n0,512.5,800,0.9\n1,,,\n", "k.csv")?;
//! assert_eq!((t.names.len(), t.frames.len()), (1, 2));
//! assert!(t.get(0, 0).is_present() && !t.get(1, 0).is_present());
//! # Ok::<(), anatomik::io::keypoints::KeypointError>(())
//! ```

use std::path::Path;

use super::{KeypointError, KeypointFormat, KeypointTrack, keypoint};
use crate::math::Real;

/// Reads the plain keypoint CSV.
///
/// # Errors
/// [`KeypointError`] naming the file, the line and the column.
pub fn read_keypoint_csv(path: &Path) -> Result<KeypointTrack, KeypointError> {
    let text = super::read_text(path)?;
    parse_keypoint_csv(&text, &path.display().to_string())
}

/// [`read_keypoint_csv`] on text; `path` names it in messages.
///
/// # Errors
/// As [`read_keypoint_csv`].
pub fn parse_keypoint_csv(text: &str, path: &str) -> Result<KeypointTrack, KeypointError> {
    let syntax = |place: String, message: String| KeypointError::Syntax {
        path: path.into(),
        place,
        message,
    };
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(true)
        .trim(csv::Trim::All)
        .from_reader(text.trim_start_matches('\u{feff}').as_bytes());
    let header = reader
        .headers()
        .map_err(|e| syntax("line 1".into(), e.to_string()))?
        .clone();
    if !header
        .get(0)
        .is_some_and(|h| h.eq_ignore_ascii_case("frame"))
    {
        return Err(syntax(
            "line 1, column 1".into(),
            format!(
                "{:?}: expected \"frame\" (the plain keypoint CSV is frame, NAME_x, NAME_y[, NAME_c], …)",
                header.get(0).unwrap_or("")
            ),
        ));
    }
    // name → (x, y, c) columns.
    let mut names: Vec<String> = Vec::new();
    let mut cols: Vec<[Option<usize>; 3]> = Vec::new();
    for (k, h) in header.iter().enumerate().skip(1) {
        let Some((name, suffix)) = h.rsplit_once('_') else {
            return Err(syntax(
                format!("line 1, column {}", k + 1),
                format!("{h:?} is not NAME_x, NAME_y or NAME_c"),
            ));
        };
        let slot = match suffix.to_ascii_lowercase().as_str() {
            "x" | "u" => 0,
            "y" | "v" => 1,
            "c" | "confidence" | "likelihood" | "score" | "p" => 2,
            _ => {
                return Err(syntax(
                    format!("line 1, column {}", k + 1),
                    format!("{h:?}: the suffix {suffix:?} is none of x, y, c"),
                ));
            }
        };
        let p = match names.iter().position(|n| n == name) {
            Some(p) => p,
            None => {
                names.push(name.to_string());
                cols.push([None; 3]);
                names.len() - 1
            }
        };
        if cols[p][slot].replace(k).is_some() {
            return Err(syntax(
                format!("line 1, column {}", k + 1),
                format!("{h:?} appears twice"),
            ));
        }
    }
    for (n, c) in names.iter().zip(&cols) {
        if c[0].is_none() || c[1].is_none() {
            return Err(syntax(
                "line 1".into(),
                format!("keypoint {n:?} lacks an x or y column"),
            ));
        }
    }
    if names.is_empty() {
        return Err(KeypointError::Empty {
            path: path.into(),
            message: "no keypoint columns".into(),
        });
    }
    let mut frames = Vec::new();
    let mut points = Vec::new();
    for (i, r) in reader.records().enumerate() {
        let line = i + 2;
        let r = r.map_err(|e| syntax(format!("line {line}"), e.to_string()))?;
        if r.iter().all(str::is_empty) {
            continue;
        }
        let f: i64 = r.get(0).unwrap_or("").parse().map_err(|_| {
            syntax(
                format!("line {line}, column 1"),
                format!("{:?} is not a frame number", r.get(0).unwrap_or("")),
            )
        })?;
        if let Some(&last) = frames.last()
            && f <= last
        {
            return Err(syntax(
                format!("line {line}"),
                format!("frame {f} after frame {last}: frames must increase"),
            ));
        }
        frames.push(f);
        let num = |k: Option<usize>, default: Real| -> Result<Real, KeypointError> {
            let Some(k) = k else { return Ok(default) };
            let c = r.get(k).unwrap_or("");
            if c.is_empty() || c.eq_ignore_ascii_case("nan") {
                return Ok(Real::NAN);
            }
            c.parse().map_err(|_| {
                syntax(
                    format!("line {line}, column {}", k + 1),
                    format!("{c:?} is not a number"),
                )
            })
        };
        for c in &cols {
            points.push(keypoint(num(c[0], 0.0)?, num(c[1], 0.0)?, num(c[2], 1.0)?));
        }
    }
    if frames.is_empty() {
        return Err(KeypointError::Empty {
            path: path.into(),
            message: "no frame rows after the header".into(),
        });
    }
    Ok(KeypointTrack {
        source: path.into(),
        format: KeypointFormat::Csv,
        skeleton: String::new(),
        names,
        frames,
        points,
        warnings: Vec::new(),
    })
}
