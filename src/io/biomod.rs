//! biorbd `.bioMod` model import into a [`ModelFile`], plus an [`ImportReport`].
//!
//! The importer produces plain data; build the figure with [`ModelFile::build`]. The mapping
//! (`docs/formats.md` § biorbd .bioMod import):
//!
//! - every `segment NAME … endsegment` becomes a link `NAME` whose joint (also named `NAME`)
//!   has the segment's `RT` as its frame in the parent segment (`parent base`, or no parent, is
//!   the figure frame), then its DOFs as motions: `translations` (along the RT frame's axes, in
//!   the order written) before `rotations` (intrinsic, in the order written), exactly as biorbd
//!   applies them. Segments without DOFs (biobuddy's and OpenSim-converted "ghost" segments)
//!   are links without motions, so forward kinematics is exact.
//! - `RT` is either `RTinMatrix 1` followed by a 4 × 4 row-major matrix, or `RTinMatrix 0` and
//!   `RT rx ry rz SEQ tx ty tz` with `R = R_SEQ[0](rx) R_SEQ[1](ry) R_SEQ[2](rz)` (mobile axes;
//!   `xyz` is biorbd's usual sequence). `RTinMatrix` defaults to 1 in version ≥ 4 files.
//! - DOF coordinates are named `SEGMENT_TransX`, `SEGMENT_TransY`, …, `SEGMENT_RotX`, … (biorbd's
//!   own DOF names), in file order; `rangesQ` (or `ranges`) gives their ranges, which are
//!   IK and calibration bounds only with `BiomodOptions::clamp_ranges` (the coordinates'
//!   `clamped`; off by default: biorbd's `lm` IK does not enforce them); the default is 0, or
//!   the nearest bound when 0 is outside the range.
//! - the figure's [`LabFrame`] is [`LabFrame::AsRecorded`]: biorbd models are written in their
//!   trials' lab frame, so trial coordinates are used as recorded, without an up-axis rotation.
//! - `marker NAME parent SEG position x y z endmarker` becomes a marker on link `SEG`.
//! - mass, inertia, centre of mass, meshes, muscles, via points, contacts, IMUs and other blocks
//!   are ignored with a line in [`ImportReport::warnings`].
//!
//! **Reflections.** Some OpenSim-converted files write reflection matrices (det −1) as RTs
//! (`walker.bioMod` has 8). biorbd's forward kinematics survives them but its Jacobian does
//! not (`reference/anchors.md` §5.1). Without [`BiomodOptions::repair`] such a file is
//! rejected, naming every such segment and its determinant. With it, the importer replaces
//! the offending rotation `A` by the proper rotation `A · S` (`S = diag(−1, 1, 1)`, a reflection
//! of the segment's x axis) and expresses everything that lives in that reflected frame in the
//! new one: its DOF axes (`S Rot(a, θ) S⁻¹ = Rot(−S a, θ)`, `S Trans(t) S⁻¹ = Trans(S t)`), its
//! markers (`S p`) and its children's RTs (`S · RT`). Every link pose changes by the constant
//! `S` on the right, every marker's world position is unchanged, and the Jacobian is right.
//! The angle keeps biorbd's meaning, but in the reflected frame a positive angle turns the
//! segment by −θ about the axis the file names (`A Rot(a, θ) A⁻¹ = Rot(−A a, θ)` when
//! det A = −1), so a rotation's range, written for that axis, is mirrored: `[lo, hi]` becomes
//! `[−hi, −lo]` (reported). Translations keep their ranges.
//!
//! # Example
//!
//! ```
//! use anatomik::io::biomod::{parse_biomod, BiomodOptions};
//! let text = "version 4
//! segment thigh
//!     RTinMatrix 0
//!     RT 0 0 0 xyz 0 1 0
//!     rotations z
//!     rangesQ -1 2
//! endsegment
//! marker knee
//!     parent thigh
//!     position 0 -0.4 0
//! endmarker
//! ";
//! let (file, report) = parse_biomod(text, "leg.bioMod", &BiomodOptions::default())?;
//! assert!(report.is_exact());
//! let (fig, _) = file.build("leg.bioMod")?;
//! assert_eq!(fig.coordinates()[0].name, "thigh_RotZ");
//! let mut data = fig.data();
//! anatomik::kinematics::forward_kinematics(&fig, &mut data, &[std::f64::consts::FRAC_PI_2]);
//! assert!((data.marker(fig.marker_id("knee")?).x - 0.4).abs() < 1e-12);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::collections::HashMap;
use std::path::Path;

use nalgebra::{Unit, UnitQuaternion};

use crate::io::ImportReport;
use crate::limits::MAX_TEXT_FILE_BYTES;
use crate::math::{Mat3, Real, Vec3};
use crate::model::{
    AngleUnit, AxisSpec, CoordinateSection, FigureSection, FileLength, FrameSpec, JointSection,
    LabFrame, LinkSection, MarkerSection, ModelFile, MotionSection, Quantity, UnitsSection,
};

/// Options for [`read_biomod`] and [`parse_biomod`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BiomodOptions {
    /// Repair reflection matrices (det −1) instead of rejecting the file (see the module doc).
    pub repair: bool,
    /// Enforce `rangesQ` as IK and calibration bounds (sets every ranged coordinate's
    /// `clamped`). Off by default: biorbd's least-squares IK (`lm`) does not enforce them
    /// either, and real models' ranges can exclude the poses their own trials reach
    /// (`walker_fixed_nomesh.bioMod`, whose reflections were rewritten without mirroring the
    /// knee ranges, bounds the knees to [−150°, 0°] where its synthetic trial flexes them
    /// 13°–63°).
    pub clamp_ranges: bool,
}

/// Why a `.bioMod` file could not be imported. Every variant names the file and, where there
/// is one, the line, the segment or marker, and the reason.
#[derive(Debug, thiserror::Error)]
pub enum BiomodError {
    /// The file could not be read.
    #[error("{path}: cannot read the bioMod file: {source}")]
    Io {
        /// File.
        path: String,
        /// Cause.
        #[source]
        source: std::io::Error,
    },
    /// A structural error: a block not closed, a keyword without its arguments, a bad axis
    /// sequence, ….
    #[error("{path}:{line}: {element}: {reason}")]
    Syntax {
        /// File.
        path: String,
        /// Line (1-based).
        line: u32,
        /// Where (`segment "femur_r"`, `marker "RASIS"`, …).
        element: String,
        /// What is wrong.
        reason: String,
    },
    /// A token that should be a number is not.
    #[error("{path}:{line}: {element}: {token:?} is not a number")]
    BadNumber {
        /// File.
        path: String,
        /// Line (1-based).
        line: u32,
        /// Where, with the keyword (`segment "femur_r" › RT`).
        element: String,
        /// The token as written.
        token: String,
    },
    /// A segment's parent is not a segment defined before it.
    #[error(
        "{path}:{line}: segment {segment:?}: parent {parent:?} is not a segment defined before it"
    )]
    UnknownParent {
        /// File.
        path: String,
        /// Line of the `parent` keyword.
        line: u32,
        /// The segment.
        segment: String,
        /// The missing parent.
        parent: String,
    },
    /// A marker's parent is not a segment.
    #[error("{path}:{line}: marker {marker:?}: parent {segment:?} is not a segment")]
    UnknownSegment {
        /// File.
        path: String,
        /// Line of the marker.
        line: u32,
        /// The marker.
        marker: String,
        /// The missing segment.
        segment: String,
    },
    /// Two segments or two markers share a name.
    #[error("{path}:{line}: duplicate {kind} name {name:?}")]
    Duplicate {
        /// File.
        path: String,
        /// Line of the second one.
        line: u32,
        /// "segment" or "marker".
        kind: &'static str,
        /// The name.
        name: String,
    },
    /// RT matrices that are reflections (det −1), without [`BiomodOptions::repair`].
    #[error(
        "{path}: {} RT matri{} reflection{} (det −1), not rotation{}: {}; import with repair (BiomodOptions {{ repair: true, .. }}) to re-express them as proper rotations",
        segments.len(),
        if segments.len() == 1 { "x is a" } else { "ces are" },
        if segments.len() == 1 { "" } else { "s" },
        if segments.len() == 1 { "" } else { "s" },
        segments.iter().map(|(s, l, d)| format!("segment {s:?} (line {l}, det {d:.6})")).collect::<Vec<_>>().join(", ")
    )]
    Reflection {
        /// File.
        path: String,
        /// Each offending segment: name, line of its `RT`, determinant.
        segments: Vec<(String, u32, Real)>,
    },
    /// An RT rotation that is not orthonormal (beyond the file's rounding) or has det ≈ 0.
    #[error(
        "{path}:{line}: segment {segment:?}: the RT rotation is not a rotation (det {det:.6}, |RᵀR − I| = {ortho:.2e})"
    )]
    NotARotation {
        /// File.
        path: String,
        /// Line of the `RT`.
        line: u32,
        /// The segment.
        segment: String,
        /// Determinant.
        det: Real,
        /// Orthonormality error.
        ortho: Real,
    },
}

/// Reads and imports a `.bioMod` file.
///
/// ```no_run
/// use anatomik::io::biomod::{read_biomod, BiomodOptions};
/// let (file, report) = read_biomod("walker.bioMod".as_ref(), &BiomodOptions { repair: true, clamp_ranges: false })?;
/// assert!(report.mentions("det −1")); // the repaired reflections are reported
/// let (figure, _) = file.build("walker.bioMod")?;
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
///
/// # Errors
/// A [`BiomodError`] naming the file, line, element and reason.
pub fn read_biomod(
    path: &Path,
    opts: &BiomodOptions,
) -> Result<(ModelFile, ImportReport), BiomodError> {
    let p = path.display().to_string();
    let bytes = crate::limits::read_bounded(path, MAX_TEXT_FILE_BYTES, "a bioMod model").map_err(
        |source| BiomodError::Io {
            path: p.clone(),
            source,
        },
    )?;
    let name = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let (mut file, report) = parse_biomod(&String::from_utf8_lossy(&bytes), &p, opts)?;
    if !name.is_empty() {
        file.figure.name = name;
    }
    Ok((file, report))
}

/// Imports `.bioMod` text; `path` is used in messages.
///
/// # Errors
/// A [`BiomodError`] naming the file, line, element and reason.
pub fn parse_biomod(
    text: &str,
    path: &str,
    opts: &BiomodOptions,
) -> Result<(ModelFile, ImportReport), BiomodError> {
    let mut p = Parser {
        path,
        toks: tokenize(text),
        pos: 0,
        vars: HashMap::new(),
        version: 4.0,
        report: ImportReport::default(),
        meshes: Vec::new(),
        inertial: 0,
        dofless_ranges: Vec::new(),
    };
    let (segments, markers) = p.file()?;
    let mut report = std::mem::take(&mut p.report);
    let file = emit(path, segments, markers, opts, &mut report)?;
    Ok((file, report))
}

// ---------------------------------------------------------------------------------------------
// Tokens

#[derive(Clone, Debug)]
struct Tok {
    text: String,
    line: u32,
}

/// Whitespace-separated tokens with `//` and `/* … */` comments removed.
fn tokenize(text: &str) -> Vec<Tok> {
    let mut out = Vec::new();
    let mut in_block = false;
    for (i, raw) in text.lines().enumerate() {
        let line = i as u32 + 1;
        let mut rest = raw;
        let mut kept = String::new();
        loop {
            if in_block {
                match rest.find("*/") {
                    Some(e) => {
                        rest = &rest[e + 2..];
                        in_block = false;
                    }
                    None => break,
                }
            } else {
                let lc = rest.find("//");
                let bc = rest.find("/*");
                match (lc, bc) {
                    (Some(l), Some(b)) if b < l => {
                        kept.push_str(&rest[..b]);
                        kept.push(' ');
                        rest = &rest[b + 2..];
                        in_block = true;
                    }
                    (None, Some(b)) => {
                        kept.push_str(&rest[..b]);
                        kept.push(' ');
                        rest = &rest[b + 2..];
                        in_block = true;
                    }
                    (Some(l), _) => {
                        kept.push_str(&rest[..l]);
                        break;
                    }
                    (None, None) => {
                        kept.push_str(rest);
                        break;
                    }
                }
            }
        }
        for t in kept.split_whitespace() {
            out.push(Tok {
                text: t.to_owned(),
                line,
            });
        }
    }
    out
}

/// Evaluates a number token: a literal, `pi`, a `$variable`, or an expression of them with
/// `+ − * /` and parentheses (biorbd accepts equations such as `pi/2`).
fn eval(token: &str, vars: &HashMap<String, Real>) -> Option<Real> {
    if let Ok(v) = token.parse::<Real>() {
        return v.is_finite().then_some(v);
    }
    let mut e = Expr {
        s: token.as_bytes(),
        i: 0,
        vars,
        depth: 0,
    };
    let v = e.sum()?;
    (e.i == e.s.len() && v.is_finite()).then_some(v)
}

struct Expr<'a> {
    s: &'a [u8],
    i: usize,
    vars: &'a HashMap<String, Real>,
    depth: usize,
}

impl Expr<'_> {
    fn peek(&self) -> Option<u8> {
        self.s.get(self.i).copied()
    }
    fn sum(&mut self) -> Option<Real> {
        let mut v = self.product()?;
        while let Some(c @ (b'+' | b'-')) = self.peek() {
            self.i += 1;
            let r = self.product()?;
            v = if c == b'+' { v + r } else { v - r };
        }
        Some(v)
    }
    fn product(&mut self) -> Option<Real> {
        let mut v = self.unary()?;
        while let Some(c @ (b'*' | b'/')) = self.peek() {
            self.i += 1;
            let r = self.unary()?;
            v = if c == b'*' { v * r } else { v / r };
        }
        Some(v)
    }
    fn unary(&mut self) -> Option<Real> {
        self.depth += 1;
        if self.depth > 64 {
            return None;
        }
        let v = match self.peek()? {
            b'-' => {
                self.i += 1;
                -self.unary()?
            }
            b'+' => {
                self.i += 1;
                self.unary()?
            }
            b'(' => {
                self.i += 1;
                let v = self.sum()?;
                if self.peek()? != b')' {
                    return None;
                }
                self.i += 1;
                v
            }
            _ => {
                let start = self.i;
                // A number (with exponent) or a name.
                while let Some(c) = self.peek() {
                    let exp_sign = (c == b'+' || c == b'-')
                        && self.i > start
                        && matches!(self.s[self.i - 1], b'e' | b'E')
                        && self.s[start].is_ascii_digit();
                    if c.is_ascii_alphanumeric() || c == b'.' || c == b'_' || c == b'$' || exp_sign
                    {
                        self.i += 1;
                    } else {
                        break;
                    }
                }
                let word = std::str::from_utf8(&self.s[start..self.i]).ok()?;
                if word.eq_ignore_ascii_case("pi") {
                    std::f64::consts::PI
                } else if let Some(v) = self.vars.get(word) {
                    *v
                } else {
                    word.parse::<Real>().ok()?
                }
            }
        };
        self.depth -= 1;
        Some(v)
    }
}

// ---------------------------------------------------------------------------------------------
// The parser

#[derive(Clone, Debug, Default)]
struct Segment {
    name: String,
    line: u32,
    parent: Option<(String, u32)>,
    rt: Option<(Mat3, Vec3, u32)>,
    translations: Vec<usize>,
    rotations: Vec<usize>,
    ranges: Option<Vec<[Real; 2]>>,
}

#[derive(Clone, Debug)]
struct Marker {
    name: String,
    line: u32,
    parent: Option<String>,
    position: Vec3,
}

struct Parser<'a> {
    path: &'a str,
    toks: Vec<Tok>,
    pos: usize,
    vars: HashMap<String, Real>,
    version: Real,
    report: ImportReport,
    /// Segments with mesh lines.
    meshes: Vec<String>,
    /// Segments with mass, inertia or centre of mass.
    inertial: usize,
    /// Segments without DOFs that give ranges.
    dofless_ranges: Vec<String>,
}

fn axis_index(c: char) -> Option<usize> {
    match c.to_ascii_lowercase() {
        'x' => Some(0),
        'y' => Some(1),
        'z' => Some(2),
        _ => None,
    }
}

impl Parser<'_> {
    fn syntax(&self, line: u32, element: &str, reason: impl Into<String>) -> BiomodError {
        BiomodError::Syntax {
            path: self.path.to_owned(),
            line,
            element: element.to_owned(),
            reason: reason.into(),
        }
    }

    fn last_line(&self) -> u32 {
        self.toks.last().map_or(1, |t| t.line)
    }

    fn next(&mut self, element: &str, what: &str) -> Result<Tok, BiomodError> {
        match self.toks.get(self.pos) {
            Some(t) => {
                self.pos += 1;
                Ok(t.clone())
            }
            None => Err(self.syntax(
                self.last_line(),
                element,
                format!("the file ends where {what} was expected"),
            )),
        }
    }

    fn number(&mut self, element: &str) -> Result<Real, BiomodError> {
        let t = self.next(element, "a number")?;
        eval(&t.text, &self.vars).ok_or_else(|| BiomodError::BadNumber {
            path: self.path.to_owned(),
            line: t.line,
            element: element.to_owned(),
            token: t.text,
        })
    }

    fn numbers(&mut self, n: usize, element: &str) -> Result<Vec<Real>, BiomodError> {
        (0..n).map(|_| self.number(element)).collect()
    }

    fn vec3(&mut self, element: &str) -> Result<Vec3, BiomodError> {
        let v = self.numbers(3, element)?;
        Ok(Vec3::new(v[0], v[1], v[2]))
    }

    /// Skips the rest of the current line and any following lines of numbers (the arguments
    /// of an unknown keyword).
    fn skip_arguments(&mut self, line: u32) {
        while self.toks.get(self.pos).is_some_and(|t| t.line == line) {
            self.pos += 1;
        }
        while self
            .toks
            .get(self.pos)
            .is_some_and(|t| eval(&t.text, &self.vars).is_some())
        {
            self.pos += 1;
        }
    }

    fn file(&mut self) -> Result<(Vec<Segment>, Vec<Marker>), BiomodError> {
        let mut segments = Vec::new();
        let mut markers = Vec::new();
        let mut skipped: Vec<(String, Vec<String>)> = Vec::new();
        while self.pos < self.toks.len() {
            let t = self.toks[self.pos].clone();
            self.pos += 1;
            let kw = t.text.to_ascii_lowercase();
            match kw.as_str() {
                "version" => self.version = self.number("version")?,
                "gravity" => {
                    self.vec3("gravity")?;
                }
                "root_actuated" | "external_forces" => {
                    self.number(&kw)?;
                }
                "variables" => self.variables(t.line)?,
                "segment" => segments.push(self.segment(t.line)?),
                "marker" => markers.push(self.marker(t.line)?),
                _ => {
                    // A block `KW NAME … endKW`, or an unknown keyword with arguments.
                    let end = format!("end{kw}");
                    let close = self.toks[self.pos..]
                        .iter()
                        .position(|x| x.text.eq_ignore_ascii_case(&end));
                    match close {
                        Some(k) => {
                            let name = self
                                .toks
                                .get(self.pos)
                                .filter(|n| n.line == t.line)
                                .map(|n| n.text.clone())
                                .unwrap_or_default();
                            self.pos += k + 1;
                            match skipped.iter_mut().find(|(k, _)| *k == kw) {
                                Some((_, names)) => names.push(name),
                                None => skipped.push((kw.clone(), vec![name])),
                            }
                        }
                        None => {
                            self.report.warn(
                                format!("line {}", t.line),
                                format!("unknown keyword {:?} ignored with its arguments", t.text),
                            );
                            self.skip_arguments(t.line);
                        }
                    }
                }
            }
        }
        if !self.dofless_ranges.is_empty() {
            self.report.warn(
                "ranges",
                format!(
                    "ranges of {} segment{} without DOFs ignored: {}",
                    self.dofless_ranges.len(),
                    if self.dofless_ranges.len() == 1 {
                        ""
                    } else {
                        "s"
                    },
                    self.dofless_ranges.join(", ")
                ),
            );
        }
        if self.inertial > 0 {
            self.report.warn(
                "segments",
                format!(
                    "mass, inertia and centre of mass of {} segment{} ignored",
                    self.inertial,
                    if self.inertial == 1 { "" } else { "s" }
                ),
            );
        }
        if !self.meshes.is_empty() {
            let shown: Vec<&str> = self.meshes.iter().take(8).map(String::as_str).collect();
            self.report.warn(
                "meshes",
                format!(
                    "meshfile/mesh/meshcolor/meshscale/meshrt of {} segment{} ignored: {}{}",
                    self.meshes.len(),
                    if self.meshes.len() == 1 { "" } else { "s" },
                    shown.join(", "),
                    if self.meshes.len() > shown.len() {
                        ", …"
                    } else {
                        ""
                    }
                ),
            );
        }
        for (kw, names) in skipped {
            let shown: Vec<&str> = names.iter().take(8).map(String::as_str).collect();
            self.report.warn(
                kw.clone(),
                format!(
                    "{} {kw} block{} ignored: {}{}",
                    names.len(),
                    if names.len() == 1 { "" } else { "s" },
                    shown.join(", "),
                    if names.len() > shown.len() {
                        ", …"
                    } else {
                        ""
                    }
                ),
            );
        }
        Ok((segments, markers))
    }

    fn variables(&mut self, line: u32) -> Result<(), BiomodError> {
        loop {
            let t = self.next("variables", "endvariables")?;
            if t.text.eq_ignore_ascii_case("endvariables") {
                return Ok(());
            }
            if !t.text.starts_with('$') {
                return Err(self.syntax(
                    t.line,
                    "variables",
                    format!(
                        "expected a $name, found {:?} (block opened at line {line})",
                        t.text
                    ),
                ));
            }
            let v = self.number(&format!("variables › {}", t.text))?;
            self.vars.insert(t.text, v);
        }
    }

    fn segment(&mut self, line: u32) -> Result<Segment, BiomodError> {
        let name = self.next("segment", "a segment name")?;
        let el = format!("segment {:?}", name.text);
        let mut s = Segment {
            name: name.text.clone(),
            line,
            ..Segment::default()
        };
        let mut rt_in_matrix = self.version >= 4.0;
        let mut mesh = false;
        let mut inertial = false;
        loop {
            let t = self.next(&el, "endsegment")?;
            let kw = t.text.to_ascii_lowercase();
            let kel = format!("{el} › {}", t.text);
            match kw.as_str() {
                "endsegment" => break,
                "segment" | "marker" => {
                    return Err(self.syntax(
                        t.line,
                        &el,
                        format!("{:?} inside a segment: endsegment missing (segment opened at line {line})", t.text),
                    ));
                }
                "parent" => {
                    let p = self.next(&kel, "the parent name")?;
                    s.parent = Some((p.text, p.line));
                }
                "rtinmatrix" => {
                    let v = self.number(&kel)?;
                    rt_in_matrix = v.abs() > 0.0;
                }
                "rt" => {
                    let (r, tr) = if rt_in_matrix {
                        let m = self.numbers(16, &kel)?;
                        let last = [m[12], m[13], m[14], m[15]];
                        if last
                            .iter()
                            .zip([0.0, 0.0, 0.0, 1.0])
                            .any(|(a, b)| (a - b).abs() > 1e-9)
                        {
                            return Err(self.syntax(
                                t.line,
                                &kel,
                                format!(
                                    "the last row of a 4 × 4 RT must be 0 0 0 1, found {last:?}"
                                ),
                            ));
                        }
                        (
                            Mat3::new(m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]),
                            Vec3::new(m[3], m[7], m[11]),
                        )
                    } else {
                        let a = self.vec3(&kel)?;
                        let seq = self.next(&kel, "an axis sequence")?;
                        let axes: Option<Vec<usize>> = seq.text.chars().map(axis_index).collect();
                        let axes = match axes {
                            Some(a) if a.len() == 3 => a,
                            _ => {
                                return Err(self.syntax(
                                    seq.line,
                                    &kel,
                                    format!("{:?} is not a 3-axis sequence such as xyz", seq.text),
                                ));
                            }
                        };
                        let tr = self.vec3(&kel)?;
                        let mut q = UnitQuaternion::identity();
                        for (k, &ax) in axes.iter().enumerate() {
                            let mut u = Vec3::zeros();
                            u[ax] = 1.0;
                            q *= UnitQuaternion::from_axis_angle(&Unit::new_unchecked(u), a[k]);
                        }
                        (q.to_rotation_matrix().into_inner(), tr)
                    };
                    s.rt = Some((r, tr, t.line));
                }
                "translations" | "rotations" => {
                    let seq = self.next(&kel, "an axis sequence")?;
                    let axes: Option<Vec<usize>> = seq.text.chars().map(axis_index).collect();
                    let Some(axes) = axes.filter(|a| !a.is_empty() && a.len() <= 6) else {
                        return Err(self.syntax(
                            seq.line,
                            &kel,
                            format!("{:?} is not an axis sequence of x, y, z", seq.text),
                        ));
                    };
                    let target = if kw == "translations" {
                        &mut s.translations
                    } else {
                        &mut s.rotations
                    };
                    if !target.is_empty() {
                        return Err(self.syntax(t.line, &kel, "given twice"));
                    }
                    *target = axes;
                }
                "rangesq" | "ranges" => {
                    let n = s.translations.len() + s.rotations.len();
                    if n == 0 {
                        // OpenSim-converted files give ranges to DOF-less segments.
                        let mut k = 0;
                        while self
                            .toks
                            .get(self.pos)
                            .is_some_and(|x| eval(&x.text, &self.vars).is_some())
                        {
                            self.pos += 1;
                            k += 1;
                        }
                        let _ = k;
                        self.dofless_ranges.push(s.name.clone());
                        continue;
                    }
                    let v = self.numbers(2 * n, &kel)?;
                    s.ranges = Some(v.chunks(2).map(|c| [c[0], c[1]]).collect());
                }
                "rangesqdot" | "rangesqddot" => {
                    let n = s.translations.len() + s.rotations.len();
                    self.numbers(2 * n, &kel)?;
                }
                "mass" => {
                    inertial = true;
                    self.number(&kel)?;
                }
                "com" | "centerofmass" | "meshcolor" | "meshscale" | "inertia_xxyyzz" => {
                    if kw.starts_with("mesh") {
                        mesh = true;
                    } else {
                        inertial = true;
                    }
                    self.vec3(&kel)?;
                }
                "inertia" => {
                    inertial = true;
                    self.numbers(9, &kel)?;
                }
                "mesh" | "patch" => {
                    mesh = true;
                    self.vec3(&kel)?;
                }
                "meshfile" => {
                    mesh = true;
                    self.next(&kel, "a file name")?;
                }
                "meshrt" => {
                    mesh = true;
                    self.vec3(&kel)?;
                    self.next(&kel, "an axis sequence")?;
                    self.vec3(&kel)?;
                }
                _ if eval(&t.text, &self.vars).is_some() => {
                    self.skip_arguments(t.line);
                    self.report.warn(
                        format!("{el} (line {})", t.line),
                        "numbers without a keyword ignored (a commented-out keyword?)",
                    );
                }
                _ => {
                    self.report.warn(
                        format!("{el} (line {})", t.line),
                        format!("unknown keyword {:?} ignored with its arguments", t.text),
                    );
                    self.skip_arguments(t.line);
                }
            }
        }
        if mesh {
            self.meshes.push(s.name.clone());
        }
        if inertial {
            self.inertial += 1;
        }
        Ok(s)
    }

    fn marker(&mut self, line: u32) -> Result<Marker, BiomodError> {
        let name = self.next("marker", "a marker name")?;
        let el = format!("marker {:?}", name.text);
        let mut m = Marker {
            name: name.text,
            line,
            parent: None,
            position: Vec3::zeros(),
        };
        loop {
            let t = self.next(&el, "endmarker")?;
            let kw = t.text.to_ascii_lowercase();
            let kel = format!("{el} › {}", t.text);
            match kw.as_str() {
                "endmarker" => break,
                "segment" | "marker" => {
                    return Err(self.syntax(
                        t.line,
                        &el,
                        format!("{:?} inside a marker: endmarker missing (marker opened at line {line})", t.text),
                    ));
                }
                "parent" => m.parent = Some(self.next(&kel, "the parent segment")?.text),
                "position" => m.position = self.vec3(&kel)?,
                "technical" | "anatomical" => {
                    self.number(&kel)?;
                }
                "axestoremove" => {
                    let a = self.next(&kel, "axes")?;
                    self.report.unsupported(
                        el.clone(),
                        format!("axestoremove {} (a projected marker) is not supported; imported as a fixed point", a.text),
                    );
                }
                _ => {
                    self.report.warn(
                        format!("{el} (line {})", t.line),
                        format!("unknown keyword {:?} ignored with its arguments", t.text),
                    );
                    self.skip_arguments(t.line);
                }
            }
        }
        Ok(m)
    }
}

// ---------------------------------------------------------------------------------------------
// Emission

const AXIS_NAMES: [&str; 3] = ["X", "Y", "Z"];

fn rows(m: &Mat3) -> [[Real; 3]; 3] {
    [
        [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
        [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
        [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
    ]
}

/// Exact comparison intended: only an exactly zero translation or identity rotation may be
/// left out of the model file.
#[allow(clippy::float_cmp)]
fn exactly(a: Real, b: Real) -> bool {
    a == b
}

/// The reflection `diag(−1, 1, 1)` used by the repair.
fn reflection() -> Mat3 {
    Mat3::from_diagonal(&Vec3::new(-1.0, 1.0, 1.0))
}

fn emit(
    path: &str,
    segments: Vec<Segment>,
    markers: Vec<Marker>,
    opts: &BiomodOptions,
    report: &mut ImportReport,
) -> Result<ModelFile, BiomodError> {
    // Per segment: whether its emitted frame is the reflection of biorbd's (frame · S).
    let mut reflected: HashMap<String, bool> = HashMap::new();
    let mut improper = Vec::new();
    let mut links = Vec::with_capacity(segments.len());
    let mut repaired = Vec::new();
    let mut raw_improper = Vec::new();
    let mut rounded = Vec::new();
    let mut mirrored = Vec::new();
    let s_mat = reflection();
    for s in &segments {
        if reflected.contains_key(&s.name) {
            return Err(BiomodError::Duplicate {
                path: path.to_owned(),
                line: s.line,
                kind: "segment",
                name: s.name.clone(),
            });
        }
        let parent = match &s.parent {
            None => None,
            Some((p, _)) if p.eq_ignore_ascii_case("base") || p.eq_ignore_ascii_case("root") => {
                None
            }
            Some((p, l)) => {
                if !reflected.contains_key(p) {
                    return Err(BiomodError::UnknownParent {
                        path: path.to_owned(),
                        line: *l,
                        segment: s.name.clone(),
                        parent: p.clone(),
                    });
                }
                Some(p.clone())
            }
        };
        let parent_reflected = parent.as_ref().is_some_and(|p| reflected[p]);
        let (r, t, rt_line) = s.rt.unwrap_or((Mat3::identity(), Vec3::zeros(), s.line));
        if r.determinant() < 0.0 {
            raw_improper.push(s.name.clone());
        }
        let (mut a, t) = if parent_reflected {
            (s_mat * r, s_mat * t)
        } else {
            (r, t)
        };
        let det = a.determinant();
        let mut mine = false;
        if det < 0.0 {
            if opts.repair {
                a *= s_mat;
                mine = true;
                repaired.push(s.name.clone());
            } else {
                improper.push((s.name.clone(), rt_line, det));
            }
        }
        let ortho = (a.transpose() * a - Mat3::identity()).abs().max();
        let det_a = a.determinant();
        // Written so that NaN (entries near 1e200 overflow in RᵀR) fails the test (issue #10).
        if !(ortho <= 1e-4 && (det_a - 1.0).abs() <= 1e-3) {
            if det_a < 0.0 && !opts.repair {
                // reported above as a reflection
            } else {
                return Err(BiomodError::NotARotation {
                    path: path.to_owned(),
                    line: rt_line,
                    segment: s.name.clone(),
                    det: det_a,
                    ortho,
                });
            }
        }
        if ortho > 0.0 && det_a > 0.0 {
            // Rounded in the file (6 decimals): the nearest rotation (polar decomposition).
            let svd = a.svd(true, true);
            if let (Some(u), Some(vt)) = (svd.u, svd.v_t) {
                let p = u * vt;
                if p.determinant() > 0.0 {
                    a = p;
                }
            }
            if ortho > 1e-9 {
                rounded.push(format!("{} ({ortho:.1e})", s.name));
            }
        }
        reflected.insert(s.name.clone(), mine);

        // DOFs: translations then rotations, re-expressed in a reflected frame if repaired.
        let mut coordinates = Vec::new();
        let mut motions = Vec::new();
        let ranges = s.ranges.clone();
        let mut k = 0;
        for (kind, axes) in [("Trans", &s.translations), ("Rot", &s.rotations)] {
            for (j, &ax) in axes.iter().enumerate() {
                let mut u = Vec3::zeros();
                u[ax] = 1.0;
                if mine {
                    // S Trans(u) S⁻¹ = Trans(S u);  S Rot(u, θ) S⁻¹ = Rot(−S u, θ).
                    u = if kind == "Trans" {
                        s_mat * u
                    } else {
                        -(s_mat * u)
                    };
                }
                let mut name = format!("{}_{kind}{}", s.name, AXIS_NAMES[ax]);
                if axes[..j].contains(&ax) {
                    name = format!("{name}{}", j + 1);
                }
                let mut range = ranges.as_ref().map(|r| r[k]);
                if mine
                    && kind == "Rot"
                    && let Some([lo, hi]) = range
                {
                    // In biorbd's reflected (left-handed) frame, a positive angle turns the
                    // segment by −θ about the axis the file names (A Rot(a, θ) A⁻¹ =
                    // Rot(−A a, θ) for det A = −1): the range, written for the named axis,
                    // bounds −θ. Mirrored, it bounds θ, biorbd's q and ours.
                    // (+ 0.0 turns −0 into 0.)
                    let m = [-hi + 0.0, -lo + 0.0];
                    range = Some(m);
                    mirrored.push(format!("{name} [{lo}, {hi}] → [{}, {}] rad", m[0], m[1]));
                }
                let mut default = 0.0;
                if let Some([lo, hi]) = range
                    && lo <= hi
                    && !(lo <= 0.0 && 0.0 <= hi)
                {
                    default = if 0.0 < lo { lo } else { hi };
                    report.warn(
                        format!("coordinate {name:?}"),
                        format!("0 is outside its range [{lo}, {hi}]; default set to {default}"),
                    );
                }
                coordinates.push(CoordinateSection {
                    name: name.clone(),
                    quantity: if kind == "Trans" {
                        Quantity::Length
                    } else {
                        Quantity::Angle
                    },
                    range,
                    default: (!exactly(default, 0.0)).then_some(default),
                    locked: false,
                    clamped: opts.clamp_ranges && range.is_some(),
                    coupled: None,
                });
                let spec = AxisSpec {
                    axis: [u.x, u.y, u.z],
                    point: None,
                    pitch: None,
                };
                let mut m = MotionSection {
                    coordinate: Some(name),
                    ..MotionSection::default()
                };
                if kind == "Trans" {
                    m.translation = Some(spec);
                } else {
                    m.rotation = Some(spec);
                }
                motions.push(m);
                k += 1;
            }
        }
        let identity =
            (0..3).all(|i| (0..3).all(|j| exactly(a[(i, j)], if i == j { 1.0 } else { 0.0 })));
        let zero = t.iter().all(|v| exactly(*v, 0.0));
        links.push(LinkSection {
            name: s.name.clone(),
            parent,
            joint: JointSection {
                name: s.name.clone(),
                frame: FrameSpec {
                    translation: (!zero).then(|| [t.x, t.y, t.z]),
                    rotation: (!identity).then(|| rows(&a)),
                    euler_xyz: None,
                },
                child_frame: FrameSpec::default(),
                coordinates,
                motions,
                readout: None,
            },
        });
    }
    if !improper.is_empty() {
        return Err(BiomodError::Reflection {
            path: path.to_owned(),
            segments: improper,
        });
    }
    if segments.is_empty() {
        return Err(BiomodError::Syntax {
            path: path.to_owned(),
            line: 1,
            element: "model".into(),
            reason: "no segment".into(),
        });
    }
    if !repaired.is_empty() {
        report.warn(
            "RT",
            format!(
                "{} RT matri{} with det −1 in the file ({}): repaired by reflecting the x axis of {} segment frame{} ({}), whose DOF axes, markers and child RTs are re-expressed in the reflected frame; marker positions unchanged",
                raw_improper.len(),
                if raw_improper.len() == 1 { "x" } else { "ces" },
                raw_improper.join(", "),
                repaired.len(),
                if repaired.len() == 1 { "" } else { "s" },
                repaired.join(", ")
            ),
        );
    }
    if !mirrored.is_empty() {
        report.warn(
            "rangesQ",
            format!(
                "ranges of rotations in reflected frames mirrored (a positive angle there turns the other way about the axis the file names): {}",
                mirrored.join(", ")
            ),
        );
    }
    if !rounded.is_empty() {
        report.warn(
            "RT",
            format!(
                "rotation matrices rounded in the file, replaced by the nearest rotation: {}",
                rounded.join(", ")
            ),
        );
    }

    let mut out_markers = Vec::with_capacity(markers.len());
    let mut seen: HashMap<&str, ()> = HashMap::new();
    for m in &markers {
        if seen.insert(&m.name, ()).is_some() {
            return Err(BiomodError::Duplicate {
                path: path.to_owned(),
                line: m.line,
                kind: "marker",
                name: m.name.clone(),
            });
        }
        let seg = m.parent.clone().ok_or_else(|| BiomodError::Syntax {
            path: path.to_owned(),
            line: m.line,
            element: format!("marker {:?}", m.name),
            reason: "no parent segment".into(),
        })?;
        let Some(&refl) = reflected.get(&seg) else {
            return Err(BiomodError::UnknownSegment {
                path: path.to_owned(),
                line: m.line,
                marker: m.name.clone(),
                segment: seg,
            });
        };
        let p = if refl { s_mat * m.position } else { m.position };
        out_markers.push(MarkerSection {
            name: m.name.clone(),
            link: seg,
            offset: [p.x, p.y, p.z],
            fixed: false,
        });
    }
    Ok(ModelFile {
        figure: FigureSection {
            name: "biomod-model".into(),
            description: format!("imported from {path} (biorbd bioMod)"),
            // biorbd models are written in their trials' lab frame (the free root absorbs it).
            lab_frame: LabFrame::AsRecorded,
            ..FigureSection::default()
        },
        units: UnitsSection {
            angle: AngleUnit::Radians,
            length: FileLength::Metres,
        },
        links,
        markers: out_markers,
    })
}
