//! DeepLabCut outputs. CSV: header rows `scorer`, [`individuals`,] `bodyparts`, `coords`
//! (`x, y, likelihood` per part in analysis files, `x, y` in labelled data), then one row per
//! frame after one or three index columns (frame number, or the image path). H5: the same
//! table as pandas/PyTables writes it (`/df_with_missing/table`, a compound of `index` and
//! `values_block_0`), its column labels in the `non_index_axes` attribute (a pickled list);
//! read with `hdf5-reader` and `serde-pickle`, both pure Rust.

use std::path::Path;

use super::{Keypoint, KeypointError, KeypointFormat, KeypointTrack, keypoint};
use crate::io::Warning;
use crate::math::Real;

/// Column labels: (individual, body part, coordinate) per value column.
struct Columns {
    scorer: String,
    labels: Vec<(Option<String>, String, String)>,
}

/// Picks one individual's parts and the columns of x, y and likelihood of each.
struct Layout {
    names: Vec<String>,
    /// Per part: value-column indices of x, y and (if any) likelihood.
    cols: Vec<(usize, usize, Option<usize>)>,
    individual: Option<String>,
}

fn layout(cols: &Columns, individual: Option<&str>, path: &str) -> Result<Layout, KeypointError> {
    let individuals: Vec<&String> = {
        let mut v: Vec<&String> = Vec::new();
        for (ind, _, _) in &cols.labels {
            if let Some(i) = ind
                && !v.contains(&i)
            {
                v.push(i);
            }
        }
        v
    };
    let chosen: Option<String> = match individual {
        Some(want) => {
            if !individuals.iter().any(|i| *i == want) {
                return Err(KeypointError::Syntax {
                    path: path.into(),
                    place: "individuals".into(),
                    message: format!(
                        "no individual {want:?} (the file has {})",
                        individuals
                            .iter()
                            .map(|s| format!("{s:?}"))
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                });
            }
            Some(want.to_string())
        }
        None => individuals.first().map(|s| s.to_string()),
    };
    let mut names: Vec<String> = Vec::new();
    let mut out: Vec<(Option<usize>, Option<usize>, Option<usize>)> = Vec::new();
    for (k, (ind, part, coord)) in cols.labels.iter().enumerate() {
        if ind.is_some() && *ind != chosen {
            continue;
        }
        let p = match names.iter().position(|n| n == part) {
            Some(p) => p,
            None => {
                names.push(part.clone());
                out.push((None, None, None));
                names.len() - 1
            }
        };
        match coord.as_str() {
            "x" => out[p].0 = Some(k),
            "y" => out[p].1 = Some(k),
            "likelihood" => out[p].2 = Some(k),
            "z" => {
                return Err(KeypointError::Syntax {
                    path: path.into(),
                    place: "coords".into(),
                    message: "x, y, z columns: a DeepLabCut 3D file, not 2D keypoints".into(),
                });
            }
            other => {
                return Err(KeypointError::Syntax {
                    path: path.into(),
                    place: "coords".into(),
                    message: format!("coordinate {other:?} (expected x, y, likelihood)"),
                });
            }
        }
    }
    let mut cols_out = Vec::with_capacity(out.len());
    for (p, (x, y, l)) in out.into_iter().enumerate() {
        match (x, y) {
            (Some(x), Some(y)) => cols_out.push((x, y, l)),
            _ => {
                return Err(KeypointError::Syntax {
                    path: path.into(),
                    place: format!("body part {:?}", names[p]),
                    message: "no x or no y column".into(),
                });
            }
        }
    }
    if names.is_empty() {
        return Err(KeypointError::Empty {
            path: path.into(),
            message: "no body-part columns".into(),
        });
    }
    Ok(Layout {
        names,
        cols: cols_out,
        individual: chosen,
    })
}

fn point(row: &[Real], c: &(usize, usize, Option<usize>)) -> Keypoint {
    keypoint(row[c.0], row[c.1], c.2.map_or(1.0, |l| row[l]))
}

/// Reads a DeepLabCut CSV; `individual` picks one animal of a multi-animal file (default: the
/// first).
///
/// # Errors
/// [`KeypointError`] naming the file, the line and the column.
pub fn read_dlc_csv(path: &Path, individual: Option<&str>) -> Result<KeypointTrack, KeypointError> {
    let text = super::read_text(path)?;
    parse_dlc_csv(&text, &path.display().to_string(), individual)
}

/// [`read_dlc_csv`] on text; `path` names it in messages.
///
/// # Errors
/// As [`read_dlc_csv`].
pub fn parse_dlc_csv(
    text: &str,
    path: &str,
    individual: Option<&str>,
) -> Result<KeypointTrack, KeypointError> {
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .from_reader(text.trim_start_matches('\u{feff}').as_bytes());
    let mut rows: Vec<csv::StringRecord> = Vec::new();
    for (i, r) in reader.records().enumerate() {
        rows.push(r.map_err(|e| KeypointError::Syntax {
            path: path.into(),
            place: format!("line {}", i + 1),
            message: e.to_string(),
        })?);
    }
    let cell = |r: &csv::StringRecord, k: usize| r.get(k).unwrap_or("").trim().to_string();
    let header_rows = rows
        .iter()
        .take(4)
        .take_while(|r| {
            matches!(
                cell(r, 0).as_str(),
                "scorer" | "individuals" | "bodyparts" | "coords"
            )
        })
        .count();
    let find = |name: &str| rows[..header_rows].iter().position(|r| cell(r, 0) == name);
    let (Some(scorer_row), Some(parts_row), Some(coords_row)) =
        (find("scorer"), find("bodyparts"), find("coords"))
    else {
        return Err(KeypointError::Syntax {
            path: path.into(),
            place: "line 1".into(),
            message:
                "not a DeepLabCut header: expected rows scorer, [individuals,] bodyparts, coords"
                    .into(),
        });
    };
    let ind_row = find("individuals");
    // Index columns: those whose coords cell is empty (1 in analysis files, 3 in newer
    // labelled data: labeled-data, video, image), at least the first.
    let coords = &rows[coords_row];
    let first_value = (1..coords.len())
        .find(|&k| !cell(coords, k).is_empty())
        .unwrap_or(coords.len());
    let n_values = coords.len() - first_value;
    let labels = (first_value..coords.len())
        .map(|k| {
            (
                ind_row.map(|r| cell(&rows[r], k)),
                cell(&rows[parts_row], k),
                cell(coords, k),
            )
        })
        .collect();
    let cols = Columns {
        scorer: cell(&rows[scorer_row], first_value),
        labels,
    };
    let lay = layout(&cols, individual, path)?;
    let mut frames = Vec::new();
    let mut points = Vec::new();
    let mut warnings = Vec::new();
    let mut values = vec![Real::NAN; n_values];
    let mut by_row = false;
    for (i, r) in rows.iter().enumerate().skip(header_rows) {
        if r.iter().all(|c| c.trim().is_empty()) {
            continue;
        }
        let line = i + 1;
        let index = cell(r, 0);
        let frame = match index.parse::<i64>() {
            Ok(f) if !by_row => f,
            _ => {
                if !by_row && !frames.is_empty() {
                    return Err(KeypointError::Syntax {
                        path: path.into(),
                        place: format!("line {line}"),
                        message: format!(
                            "index {index:?} is not a frame number like the rows before"
                        ),
                    });
                }
                by_row = true;
                frames.len() as i64
            }
        };
        for (k, v) in values.iter_mut().enumerate() {
            let c = cell(r, first_value + k);
            *v = if c.is_empty() || c.eq_ignore_ascii_case("nan") {
                Real::NAN
            } else {
                c.parse().map_err(|_| KeypointError::Syntax {
                    path: path.into(),
                    place: format!("line {line}, column {}", first_value + k + 1),
                    message: format!("{c:?} is not a number"),
                })?
            };
        }
        if let Some(&last) = frames.last()
            && frame <= last
        {
            return Err(KeypointError::Syntax {
                path: path.into(),
                place: format!("line {line}"),
                message: format!("frame {frame} after frame {last}: frames must increase"),
            });
        }
        frames.push(frame);
        points.extend(lay.cols.iter().map(|c| point(&values, c)));
    }
    if by_row {
        warnings.push(Warning {
            place: path.into(),
            message:
                "the index column holds image paths, not frame numbers: frames are numbered by row"
                    .into(),
        });
    }
    if let Some(ind) = &lay.individual {
        warnings.push(Warning {
            place: path.into(),
            message: format!("multi-animal file: individual {ind:?} read"),
        });
    }
    if frames.is_empty() {
        return Err(KeypointError::Empty {
            path: path.into(),
            message: "no frame rows after the header".into(),
        });
    }
    Ok(KeypointTrack {
        source: path.into(),
        format: KeypointFormat::DeepLabCutCsv,
        skeleton: cols.scorer,
        names: lay.names,
        frames,
        points,
        warnings,
    })
}

/// Reads a DeepLabCut H5 (pandas "table" format, key `df_with_missing`).
///
/// # Errors
/// [`KeypointError`] naming the file and the HDF5 object; pandas' "fixed" format is refused
/// with a hint to use the CSV DeepLabCut writes beside it.
pub fn read_dlc_h5(path: &Path, individual: Option<&str>) -> Result<KeypointTrack, KeypointError> {
    let shown = path.display().to_string();
    let bytes =
        crate::limits::read_bounded(path, crate::limits::MAX_TEXT_FILE_BYTES, "a DeepLabCut H5")
            .map_err(|source| KeypointError::Io {
                path: shown.clone(),
                source,
            })?;
    let syntax = |place: &str, message: String| KeypointError::Syntax {
        path: shown.clone(),
        place: place.into(),
        message,
    };
    let file = hdf5_reader::Hdf5File::from_vec(bytes)
        .map_err(|e| syntax("HDF5", format!("not a readable HDF5 file: {e}")))?;
    let root = file.root_group().map_err(|e| syntax("/", e.to_string()))?;
    let (groups, _) = root.members().map_err(|e| syntax("/", e.to_string()))?;
    let Some(group) = groups
        .iter()
        .find(|g| g.name().trim_start_matches('/') == "df_with_missing")
        .or(groups.first())
    else {
        return Err(KeypointError::Empty {
            path: shown,
            message: "no pandas table in the file (expected the group /df_with_missing)".into(),
        });
    };
    let gname = format!("/{}", group.name().trim_start_matches('/'));
    let attrs = group
        .attributes()
        .map_err(|e| syntax(&gname, e.to_string()))?;
    let attr = |name: &str| {
        attrs
            .iter()
            .find(|a| a.name == name)
            .and_then(|a| a.read_string().ok())
    };
    if attr("pandas_type").as_deref() != Some("frame_table") {
        return Err(syntax(
            &gname,
            format!(
                "pandas_type {:?}: only the \"table\" format DeepLabCut writes is read; use the CSV it writes beside the H5",
                attr("pandas_type").unwrap_or_default()
            ),
        ));
    }
    let axes = attr("non_index_axes")
        .ok_or_else(|| syntax(&gname, "no non_index_axes attribute (column labels)".into()))?;
    let labels = pickled_columns(&axes).ok_or_else(|| {
        syntax(
            &format!("{gname} non_index_axes"),
            "not a pickled list of column tuples".into(),
        )
    })?;
    let table_path = format!("{gname}/table");
    let table = file
        .dataset(&table_path)
        .map_err(|e| syntax(&table_path, e.to_string()))?;
    let hdf5_reader::messages::datatype::Datatype::Compound { size, fields } =
        table.dtype().clone()
    else {
        return Err(syntax(
            &table_path,
            "not a compound (index, values) table".into(),
        ));
    };
    let index = fields.iter().find(|f| f.name == "index");
    let block = fields.iter().find(|f| f.name == "values_block_0");
    let (Some(index), Some(block)) = (index, block) else {
        return Err(syntax(
            &table_path,
            "no index or values_block_0 field".into(),
        ));
    };
    let n_values = labels.len();
    let raw = table
        .read_raw_bytes()
        .map_err(|e| syntax(&table_path, e.to_string()))?;
    let size = size as usize;
    if size == 0 || raw.len() % size != 0 || block.byte_offset as usize + 8 * n_values > size {
        return Err(syntax(
            &table_path,
            format!(
                "{} bytes of rows of {size} bytes for {n_values} float64 values",
                raw.len()
            ),
        ));
    }
    let cols = Columns {
        scorer: labels.first().map(|l| l.0.clone()).unwrap_or_default(),
        labels: labels
            .into_iter()
            .map(|(_, ind, part, coord)| (ind, part, coord))
            .collect(),
    };
    let lay = layout(&cols, individual, &shown)?;
    let mut frames = Vec::new();
    let mut points = Vec::new();
    let mut values = vec![0.0; n_values];
    for row in raw.chunks_exact(size) {
        let io = index.byte_offset as usize;
        let f = i64::from_le_bytes(row[io..io + 8].try_into().expect("8 bytes"));
        for (k, v) in values.iter_mut().enumerate() {
            let o = block.byte_offset as usize + 8 * k;
            *v = f64::from_le_bytes(row[o..o + 8].try_into().expect("8 bytes"));
        }
        frames.push(f);
        points.extend(lay.cols.iter().map(|c| point(&values, c)));
    }
    if frames.windows(2).any(|w| w[1] <= w[0]) {
        return Err(syntax(&table_path, "frame index does not increase".into()));
    }
    Ok(KeypointTrack {
        source: shown,
        format: KeypointFormat::DeepLabCutH5,
        skeleton: cols.scorer,
        names: lay.names,
        frames,
        points,
        warnings: Vec::new(),
    })
}

/// The column labels of pandas' `non_index_axes`: `[(1, [(scorer, [individual,] part,
/// coord), …])]`, as (scorer, individual, part, coord).
/// (scorer, individual, body part, coordinate).
type ColumnLabel = (String, Option<String>, String, String);

fn pickled_columns(text: &str) -> Option<Vec<ColumnLabel>> {
    use serde_pickle::Value;
    let v = serde_pickle::value_from_slice(text.as_bytes(), serde_pickle::DeOptions::new()).ok()?;
    let list = |v: &Value| match v {
        Value::List(l) | Value::Tuple(l) => Some(l.clone()),
        _ => None,
    };
    let s = |v: &Value| match v {
        Value::String(s) => Some(s.clone()),
        Value::Bytes(b) => Some(String::from_utf8_lossy(b).into_owned()),
        _ => None,
    };
    let axes = list(&v)?;
    let axis = list(axes.first()?)?;
    let cols = list(axis.get(1)?)?;
    cols.iter()
        .map(|c| {
            let t = list(c)?;
            match t.len() {
                3 => Some((s(&t[0])?, None, s(&t[1])?, s(&t[2])?)),
                4 => Some((s(&t[0])?, Some(s(&t[1])?), s(&t[2])?, s(&t[3])?)),
                _ => None,
            }
        })
        .collect()
}
