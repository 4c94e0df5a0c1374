//! Plain CSV tables (joint curves, residuals): a header row, then numbers; missing values are
//! empty cells. Units belong in the column names (e.g. `knee_flexion_r (deg)`).

use std::io::Write;

use crate::math::Real;

/// A cell: a number (NaN → empty) or text.
#[derive(Clone, Debug, PartialEq)]
pub enum Cell {
    /// A number; non-finite values are written as empty cells.
    Number(Real),
    /// Text.
    Text(String),
}

/// Writes a CSV table.
///
/// Numbers are written in their shortest form that reads back to the same `f64` (as Rust's
/// `{}`; integers without a decimal point), formatted by `zmij` (issue #15: the float
/// formatting was 16 % of a short solve); very small or large magnitudes get an exponent
/// (`1e-7`), which every CSV reader parses. Rows are streamed: nothing is collected.
///
/// ```
/// use anatomik::io::csv::{Cell, write_csv};
/// let mut out = Vec::new();
/// let rows = [vec![Cell::Number(0.0), Cell::Number(f64::NAN)], vec![Cell::Number(-2.5), Cell::Number(1e-7)]];
/// write_csv(&mut out, &["time (s)".into(), "x (m)".into()], rows).unwrap();
/// assert_eq!(String::from_utf8(out).unwrap(), "time (s),x (m)\n0,\n-2.5,1e-7\n");
/// ```
///
/// # Errors
/// I/O errors.
pub fn write_csv<W: Write, I: IntoIterator<Item = Vec<Cell>>>(
    writer: W,
    header: &[String],
    rows: I,
) -> std::io::Result<()> {
    let mut w = ::csv::WriterBuilder::new().from_writer(writer);
    w.write_record(header).map_err(std::io::Error::other)?;
    let mut float = zmij::Buffer::new();
    let mut int = itoa::Buffer::new();
    for row in rows {
        for c in &row {
            let field: &[u8] = match c {
                Cell::Number(v) if v.is_finite() => number(*v, &mut float, &mut int),
                Cell::Number(_) => b"",
                Cell::Text(t) => t.as_bytes(),
            };
            w.write_field(field).map_err(std::io::Error::other)?;
        }
        w.write_record(None::<&[u8]>)
            .map_err(std::io::Error::other)?;
    }
    w.flush()
}

/// The shortest text of a finite `v` that reads back to it: an integer below 2⁵³ without a
/// decimal point (as `{}` writes it), anything else by `zmij`.
#[inline]
fn number<'b>(v: Real, float: &'b mut zmij::Buffer, int: &'b mut itoa::Buffer) -> &'b [u8] {
    const EXACT: Real = 9_007_199_254_740_992.0; // 2^53: every integer below is exact
    if v.fract() == 0.0 && v.abs() < EXACT {
        int.format(v as i64).as_bytes()
    } else {
        float.format_finite(v).as_bytes()
    }
}
