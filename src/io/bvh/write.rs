//! The BVH writer (docs/formats.md § BVH writer).

use std::io::{self, Write};
use std::path::Path;

use super::{Bvh, BvhError};
use crate::math::Real;

/// Options of [`write_bvh_to`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BvhWriteOptions {
    /// Decimals of every `OFFSET` and motion value (default 6: values are exact to 5e-7 file
    /// units and degrees, so that FK after a round trip agrees to about 1e-8 of the figure's
    /// size; bvh_anim's default of 2 decimals moves End Sites by up to 0.24 mm at cm scale).
    pub decimals: usize,
    /// Keep whitespace in joint names (default false: each run of whitespace becomes `_`, as
    /// Blender's importer does, so that readers that split names at spaces read them whole).
    pub keep_whitespace: bool,
}

impl Default for BvhWriteOptions {
    fn default() -> Self {
        BvhWriteOptions {
            decimals: 6,
            keep_whitespace: false,
        }
    }
}

/// `v` with `decimals` decimals, and without a negative zero.
fn number(v: Real, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    if s.starts_with('-') && s[1..].bytes().all(|b| b == b'0' || b == b'.') {
        s[1..].to_string()
    } else {
        s
    }
}

/// The frame time, written so that it reads back as the same f64: with six decimals when
/// that is exact (`1.500000`, `0.010000`), else in full (`0.0333333`, `0.008342`).
///
/// ```
/// use anatomik::io::bvh::BvhWriteOptions;
/// # use anatomik::io::bvh::{read_bvh_from, write_bvh_to};
/// for t in [1.5f64, 0.0333333, 0.008333, 1.0 / 120.0] {
///     let text = format!("HIERARCHY\nROOT R\n{{\nOFFSET 0 0 0\nCHANNELS 0\n}}\nMOTION\nFrames: 0\nFrame Time: {t}\n");
///     let bvh = read_bvh_from(text.as_bytes(), "t.bvh").unwrap();
///     let mut out = Vec::new();
///     write_bvh_to(&mut out, &bvh, &BvhWriteOptions::default()).unwrap();
///     let again = read_bvh_from(&out[..], "t.bvh").unwrap();
///     assert_eq!(again.frame_time.to_bits(), t.to_bits());
/// }
/// ```
fn frame_time(t: Real) -> String {
    let six = format!("{t:.6}");
    if six
        .parse::<Real>()
        .is_ok_and(|v| v.to_bits() == t.to_bits())
    {
        six
    } else {
        format!("{t}")
    }
}

/// The deepest indentation written (tabs): human skeletons nest fewer than 20 joints deep, and
/// a 50 000-deep chain indented in full would take 1.25 GB of tabs.
const MAX_INDENT: usize = 32;

fn clean_name(name: &str, keep: bool) -> String {
    let n = name.trim();
    if keep {
        return n.to_string();
    }
    n.split_whitespace().collect::<Vec<_>>().join("_")
}

/// Writes `bvh` to `w`: `HIERARCHY` and `MOTION` upper case, LF line ends, TAB indentation
/// (at most 32 levels),
/// one brace per line, End Sites kept (also one directly under the root), `Frames:` and the
/// exact frame time, one line per frame.
///
/// # Errors
/// I/O errors.
pub fn write_bvh_to<W: Write>(w: &mut W, bvh: &Bvh, options: &BvhWriteOptions) -> io::Result<()> {
    let skel = &bvh.skeleton;
    let d = options.decimals;
    let n = skel.joints.len();
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (i, j) in skel.joints.iter().enumerate() {
        if let Some(p) = j.parent {
            children[p].push(i);
        }
    }
    let mut ends: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (k, e) in skel.end_sites.iter().enumerate() {
        if let Some(v) = ends.get_mut(e.parent) {
            v.push(k);
        }
    }
    writeln!(w, "HIERARCHY")?;
    // Depth-first, iteratively: (joint, depth, children written so far).
    enum Step {
        Open(usize, usize),
        Close(usize),
    }
    let mut stack: Vec<Step> = (0..n)
        .filter(|&i| skel.joints[i].parent.is_none())
        .rev()
        .map(|i| Step::Open(i, 0))
        .collect();
    while let Some(step) = stack.pop() {
        match step {
            Step::Open(j, depth) => {
                let joint = &skel.joints[j];
                let tab = "\t".repeat(depth.min(MAX_INDENT));
                let kw = if joint.parent.is_none() {
                    "ROOT"
                } else {
                    "JOINT"
                };
                writeln!(
                    w,
                    "{tab}{kw} {}",
                    clean_name(&joint.name, options.keep_whitespace)
                )?;
                writeln!(w, "{tab}{{")?;
                writeln!(
                    w,
                    "{tab}\tOFFSET {} {} {}",
                    number(joint.offset.x, d),
                    number(joint.offset.y, d),
                    number(joint.offset.z, d)
                )?;
                let names: Vec<&str> = joint.channels.iter().map(|c| c.name()).collect();
                writeln!(w, "{tab}\tCHANNELS {} {}", names.len(), names.join(" "))?;
                for e in ends[j].iter().map(|&k| &skel.end_sites[k]) {
                    writeln!(w, "{tab}\tEnd Site")?;
                    writeln!(w, "{tab}\t{{")?;
                    writeln!(
                        w,
                        "{tab}\t\tOFFSET {} {} {}",
                        number(e.offset.x, d),
                        number(e.offset.y, d),
                        number(e.offset.z, d)
                    )?;
                    writeln!(w, "{tab}\t}}")?;
                }
                stack.push(Step::Close(depth));
                for &c in children[j].iter().rev() {
                    stack.push(Step::Open(c, depth + 1));
                }
            }
            Step::Close(depth) => writeln!(w, "{}}}", "\t".repeat(depth.min(MAX_INDENT)))?,
        }
    }
    writeln!(w, "MOTION")?;
    writeln!(w, "Frames: {}", bvh.num_frames())?;
    writeln!(w, "Frame Time: {}", frame_time(bvh.frame_time))?;
    let per = skel.num_channels();
    let mut line = String::new();
    for f in 0..bvh.num_frames() {
        line.clear();
        for (k, v) in bvh.values[f * per..(f + 1) * per].iter().enumerate() {
            if k > 0 {
                line.push(' ');
            }
            line.push_str(&number(*v, d));
        }
        writeln!(w, "{line}")?;
    }
    Ok(())
}

/// Writes `bvh` to `path` atomically (a temporary file renamed into place).
///
/// # Errors
/// [`BvhError::Io`] naming the path.
pub fn write_bvh(path: &Path, bvh: &Bvh, options: &BvhWriteOptions) -> Result<(), BvhError> {
    crate::io::write_atomic(path, |w| write_bvh_to(w, bvh, options)).map_err(|source| {
        BvhError::Io {
            name: path.display().to_string(),
            source,
        }
    })
}
