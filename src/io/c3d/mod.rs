//! C3D point reader and writer.
//!
//! Reads the 3D points of a C3D file into [`MarkerTrajectories`] (metres, NaN = missing) with
//! the tolerance real files need (`docs/formats.md`, "C3D"):
//!
//! - Intel, DEC and SGI/MIPS processors; integer data (× scale factor) and float data.
//! - A parameter section walked record by record with every read bounds-checked: empty
//!   (zero-dimension) parameters, locked (negative) names, terminators with a non-zero id,
//!   next-offset 0, wrong block counts and parameters that precede their group.
//! - The data layout from the header, checked against the file size; the parameter layout
//!   (POINT:USED, ANALOG:USED × rate ratio) only where the header's does not fit and it does.
//! - Missing samples for every gap encoding seen in real files (the rule is on
//!   [`PointSample::is_valid`]).
//! - POINT:UNITS padded with spaces or NULs or stored as a one-element list; when it is
//!   missing the unit is inferred from the coordinate magnitudes with a [`Warning`], and
//!   [`C3dReadOptions::units`] overrides both.
//! - POINT:LABELS, LABELS2, LABELS3 … concatenated; blank labels become `#<point number>`
//!   (1-based) and repeats `NAME#2`, `NAME#3`, with a warning.
//! - Model outputs stored as points (POINT:ANGLES, FORCES, MOMENTS, POWERS, REACTIONS,
//!   SCALARS, MODELED_MARKERS and whatever POINT:TYPE_GROUPS lists) kept in file order and
//!   marked [`PointKind::ModelOutput`].
//! - The up axis from POINT:Y_SCREEN (Z with a warning when it is absent), a warning when the
//!   markers' spread disagrees, and [`C3dReadOptions::up_axis`] to override.
//!
//! It never panics on malformed input and allocates only what the file's length can back:
//! every count is checked against the bytes present before anything is allocated.
//!
//! Time: sample `i` of the file is at `t = i / rate` seconds, so the first frame stored in the
//! file is at t = 0 whatever its frame number (as OpenSim's C3D adapter does). When
//! [`C3dReadOptions::first_frame`] selects a later start, times keep the file's origin (the
//! first sample returned is at `(first_frame − file's first frame) / rate`). The frame
//! numbers themselves are on [`DataLayout::first_frame`].
//!
//! # Example
//!
//! ```
//! use anatomik::io::c3d::{C3dReadOptions, C3dWriteOptions, read_c3d_bytes, write_c3d_bytes};
//! use anatomik::io::{MarkerTrajectories, PointKind, UnitSource, LengthUnit, UpAxis};
//! use anatomik::math::Vec3;
//!
//! let traj = MarkerTrajectories {
//!     labels: vec!["RASI".into(), "LASI".into()],
//!     kinds: vec![PointKind::Marker; 2],
//!     rate_hz: 100.0,
//!     time: vec![0.0, 0.01],
//!     positions: vec![
//!         Vec3::new(0.1, 0.2, 1.0), Vec3::new(0.1, -0.2, 1.0),
//!         Vec3::new(0.11, 0.2, 1.0), Vec3::repeat(f64::NAN),
//!     ],
//!     source_units: UnitSource::File(LengthUnit::M),
//!     up_axis: UpAxis::Z,
//!     first_sample: 0,
//! };
//! let bytes = write_c3d_bytes(&traj, &C3dWriteOptions::default(), "demo.c3d")?;
//! let (back, warnings) = read_c3d_bytes(&bytes, "demo.c3d", &C3dReadOptions::default())?;
//! assert_eq!(back.labels, ["RASI", "LASI"]);
//! assert_eq!(back.source_units, UnitSource::File(LengthUnit::Mm));
//! assert!(back.get(1, 1).is_none()); // the NaN sample is missing again
//! assert!((back.get(1, 0).unwrap().x - 0.11).abs() < 1e-6);
//! assert!(warnings.is_empty());
//! # Ok::<(), anatomik::io::c3d::C3dError>(())
//! ```

mod augment;
mod data;
mod events;
mod header;
mod params;
mod write;

use std::path::{Path, PathBuf};

pub use augment::{AddedEvent, AddedPoint, WriteBack, write_back_bytes};
pub use data::{DataLayout, LayoutSource, NumberFormat, OutputPoint, PointSample};
pub use events::C3dEvent;
pub use header::{Header, Processor};
pub use params::{Group, Parameter, ParameterValue, Parameters};
pub use write::{C3dWriteOptions, write_c3d, write_c3d_bytes};

use crate::io::{LengthUnit, MarkerTrajectories, PointKind, TimeWindow, UpAxis, Warning};

/// What went wrong reading or writing a C3D file. Every variant names the file, the place
/// (byte offset, parameter, frame) and the reason.
#[derive(Debug, thiserror::Error)]
pub enum C3dError {
    /// The file could not be read or written.
    #[error("{}: {source}", .path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The file ends before something it announces.
    #[error("{}: byte {offset}: file truncated: {reason}", .path.display())]
    Truncated {
        /// The file.
        path: PathBuf,
        /// Byte offset of what is missing.
        offset: u64,
        /// What is missing.
        reason: String,
    },
    /// The bytes are not a C3D file (no parameter section, unknown processor type).
    #[error("{}: byte {offset}: not a C3D file: {reason}", .path.display())]
    NotC3d {
        /// The file.
        path: PathBuf,
        /// Byte offset of the offending field.
        offset: u64,
        /// What is wrong.
        reason: String,
    },
    /// The data section cannot be located or decoded.
    #[error("{}: byte {offset}: data section: {reason}", .path.display())]
    Layout {
        /// The file.
        path: PathBuf,
        /// Byte offset of the data section (or of the header field involved).
        offset: u64,
        /// What is wrong.
        reason: String,
    },
    /// A parameter the reader needs is unusable.
    #[error("{}: parameter {place}: {reason}", .path.display())]
    Parameter {
        /// The file.
        path: PathBuf,
        /// `GROUP:NAME` (and the header field it stands in for, if any).
        place: String,
        /// What is wrong.
        reason: String,
    },
    /// The requested frames are not in the file.
    #[error("{}: frame {frame}: {reason}", .path.display())]
    FrameRange {
        /// The file.
        path: PathBuf,
        /// The requested frame number.
        frame: u32,
        /// What is wrong.
        reason: String,
    },
    /// The coordinates cannot be marker positions in a lab (docs/formats.md § Plausibility).
    #[error("{}: {problem}", .path.display())]
    Implausible {
        /// The file.
        path: PathBuf,
        /// What is implausible.
        problem: crate::io::PlausibilityError,
    },
    /// The trajectories cannot be written as C3D.
    #[error("{}: cannot write {place}: {reason}", .path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// What could not be written (`POINT:LABELS`, `header word 2`, …).
        place: String,
        /// Why.
        reason: String,
    },
}

/// Options for [`read_c3d`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct C3dReadOptions {
    /// The unit of the stored coordinates, overriding POINT:UNITS and inference
    /// (`--units`). The result records [`crate::io::UnitSource::Override`].
    pub units: Option<LengthUnit>,
    /// First frame to read, as a frame number of the file (the header's first frame is the
    /// number of the first stored frame). `None` = from the first stored frame.
    pub first_frame: Option<u32>,
    /// Last frame to read (inclusive), as a frame number of the file. `None` = to the end.
    pub last_frame: Option<u32>,
    /// The lab's vertical axis, overriding POINT:X_SCREEN/Y_SCREEN (some files state a
    /// display orientation that is not the lab's vertical). `None` = as the file says.
    pub up_axis: Option<UpAxis>,
    /// Ignore the residual word's "invalid" flag and keep every finite coordinate (SIMI files
    /// flag every sample invalid although the data are real). Off by default.
    pub ignore_residual_flags: bool,
    /// Strip a subject prefix (`A22:RKNE` → `RKNE`, everything up to the last `:`) from the
    /// labels. Off by default.
    pub strip_prefixes: bool,
    /// The frames to keep, by time ([`TimeWindow`], times `i / rate` as the reader gives
    /// them; default: all), within `first_frame..=last_frame`. [`read_c3d`] reads only these
    /// frames from the file. A unit inferred from the coordinates and the up axis the markers
    /// suggest are judged on them.
    pub window: TimeWindow,
}

/// Reads the points of a C3D file as marker trajectories in metres, with the warnings of
/// everything the reader worked around.
///
/// Only the header, the parameter section and the selected frames
/// ([`C3dReadOptions::first_frame`], [`C3dReadOptions::last_frame`],
/// [`C3dReadOptions::window`]) are read: the reader seeks to the frames, so memory follows
/// the selection, not the file. Files whose header does not locate the data section sensibly
/// (and anything that is not a regular file) are read whole instead, with the same result.
///
/// # Errors
/// [`C3dError`] when the file cannot be read, is not a C3D file, its data section cannot be
/// located, or the requested frames are not in it. Inconsistencies that can be worked around
/// are warnings instead.
///
/// # Example
/// ```no_run
/// use anatomik::io::c3d::{read_c3d, C3dReadOptions};
/// use anatomik::io::LengthUnit;
/// let opts = C3dReadOptions { units: Some(LengthUnit::Mm), ..Default::default() };
/// let (traj, warnings) = read_c3d("walk.c3d".as_ref(), &opts)?;
/// for w in &warnings { eprintln!("warning: {w}"); }
/// println!("{} points × {} samples at {} Hz", traj.num_points(), traj.num_samples(), traj.rate_hz);
/// # Ok::<(), anatomik::io::c3d::C3dError>(())
/// ```
pub fn read_c3d(
    path: &Path,
    opts: &C3dReadOptions,
) -> Result<(MarkerTrajectories, Vec<Warning>), C3dError> {
    let io = |source| C3dError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut file = std::fs::File::open(path).map_err(io)?;
    let Some((prefix, len)) = read_prefix(&mut file).map_err(io)? else {
        drop(file);
        let bytes = read_file(path)?;
        let meta = Meta::parse(&bytes, bytes.len(), path)?;
        return data::trajectories(&bytes, &meta, path, opts);
    };
    let meta = Meta::parse(&prefix, len, path)?;
    drop(prefix);
    let sel = data::select(&meta, path, opts)?;
    let l = &meta.layout;
    // start + count ≤ frames and frames · bytes per frame ≤ the file length (`resolve`).
    let at = l.data_offset + sel.start * l.bytes_per_frame();
    let mut frames = vec![0; sel.count * l.bytes_per_frame()];
    {
        use std::io::{Read, Seek, SeekFrom};
        file.seek(SeekFrom::Start(at as u64)).map_err(io)?;
        file.read_exact(&mut frames).map_err(io)?;
    }
    let first = sel.start;
    data::assemble(
        data::FrameBytes {
            bytes: &frames,
            first,
        },
        &meta,
        path,
        sel,
        opts,
    )
}

/// The bytes before the data section and the file's length, read from the header's
/// pointers; `None` when the file must be read whole (not a regular file, or a header whose
/// data-section pointer is unusable: the whole-file path then reports or works around it).
fn read_prefix(file: &mut std::fs::File) -> std::io::Result<Option<(Vec<u8>, usize)>> {
    use std::io::Read;
    let meta = file.metadata()?;
    let Ok(len) = usize::try_from(meta.len()) else {
        return Ok(None);
    };
    if !meta.is_file() || len < header::BLOCK {
        return Ok(None);
    }
    let mut head = vec![0; header::BLOCK];
    file.read_exact(&mut head)?;
    let parameter_block = usize::from(head[0]);
    if parameter_block == 0 {
        return Ok(None);
    }
    let param_start = (parameter_block - 1) * header::BLOCK;
    // The processor byte (4th of the parameter section) says how to read header word 9.
    if param_start + header::BLOCK > len {
        return Ok(None);
    }
    let mut prefix = head;
    prefix.resize(param_start + header::BLOCK, 0);
    file.read_exact(&mut prefix[header::BLOCK..])?;
    let Some(processor) = Processor::from_byte(prefix[param_start + 3]) else {
        return Ok(None);
    };
    let data_block = usize::from(processor.u16([prefix[16], prefix[17]]));
    if data_block <= parameter_block {
        return Ok(None);
    }
    let data_offset = (data_block - 1) * header::BLOCK;
    if data_offset > len {
        return Ok(None);
    }
    let have = prefix.len();
    if data_offset > have {
        prefix.resize(data_offset, 0);
        file.read_exact(&mut prefix[have..])?;
    } else {
        prefix.truncate(data_offset);
    }
    Ok(Some((prefix, len)))
}

/// Like [`read_c3d`], from bytes in memory; `name` stands for the path in errors.
///
/// # Errors
/// As [`read_c3d`].
pub fn read_c3d_bytes(
    bytes: &[u8],
    name: &str,
    opts: &C3dReadOptions,
) -> Result<(MarkerTrajectories, Vec<Warning>), C3dError> {
    let path = Path::new(name);
    let meta = Meta::parse(bytes, bytes.len(), path)?;
    data::trajectories(bytes, &meta, path, opts)
}

fn read_file(path: &Path) -> Result<Vec<u8>, C3dError> {
    std::fs::read(path).map_err(|source| C3dError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// What is decoded before the points: header, parameters, layout.
#[derive(Clone, Debug)]
pub(crate) struct Meta {
    pub header: Header,
    pub processor: Processor,
    pub parameters: Parameters,
    pub layout: DataLayout,
    pub warnings: Vec<Warning>,
}

impl Meta {
    /// `bytes` holds at least the header and the parameter section; `len` is the length of the
    /// whole file.
    fn parse(bytes: &[u8], len: usize, path: &Path) -> Result<Meta, C3dError> {
        let mut warnings = Vec::new();
        let (header, processor) = Header::parse(bytes, path, &mut warnings)?;
        let b = header::Bytes { bytes, processor };
        let start = params::section_start(header.parameter_block);
        // The section ends where the data start (when the header says so sensibly), else at
        // the end of the file.
        let data_start = usize::from(header.data_block)
            .checked_sub(1)
            .map(|blk| blk * header::BLOCK);
        let limit = match data_start {
            Some(d) if d > start => d.min(bytes.len()),
            _ => bytes.len(),
        };
        let parameters = Parameters::parse(b, start, limit, &mut warnings);
        let layout = DataLayout::resolve(len, &header, &parameters, path, &mut warnings)?;
        Ok(Meta {
            header,
            processor,
            parameters,
            layout,
            warnings,
        })
    }
}

/// A parsed C3D file: header, parameters and data layout, with the bytes, for `inspect` and
/// for readers of other sections (force plates).
///
/// ```no_run
/// use anatomik::io::c3d::{C3dFile, C3dReadOptions};
/// let file = C3dFile::open("walk.c3d".as_ref())?;
/// println!("{:?}, {} frames of {} points", file.processor(), file.layout().frames, file.layout().points);
/// for (label, kind) in file.point_labels().iter().zip(file.point_kinds()) {
///     println!("{label}: {kind:?}");
/// }
/// let (traj, _warnings) = file.trajectories(&C3dReadOptions::default())?;
/// # Ok::<(), anatomik::io::c3d::C3dError>(())
/// ```
#[derive(Clone, Debug)]
pub struct C3dFile {
    path: PathBuf,
    bytes: Vec<u8>,
    meta: Meta,
}

impl C3dFile {
    /// Reads and parses a file (header, parameters, layout; the points are decoded on demand).
    ///
    /// # Errors
    /// As [`read_c3d`], except the frame-range errors.
    pub fn open(path: &Path) -> Result<C3dFile, C3dError> {
        let bytes = read_file(path)?;
        C3dFile::from_bytes(bytes, path)
    }

    /// Parses bytes in memory; `path` stands for the file in errors.
    ///
    /// # Errors
    /// As [`C3dFile::open`].
    pub fn from_bytes(bytes: Vec<u8>, path: &Path) -> Result<C3dFile, C3dError> {
        let meta = Meta::parse(&bytes, bytes.len(), path)?;
        Ok(C3dFile {
            path: path.to_path_buf(),
            bytes,
            meta,
        })
    }

    /// The file's path (or the name given to [`C3dFile::from_bytes`]).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The header as written.
    pub fn header(&self) -> &Header {
        &self.meta.header
    }

    /// The processor type.
    pub fn processor(&self) -> Processor {
        self.meta.processor
    }

    /// Every group and parameter.
    pub fn parameters(&self) -> &Parameters {
        &self.meta.parameters
    }

    /// The data layout the reader decided on.
    pub fn layout(&self) -> &DataLayout {
        &self.meta.layout
    }

    /// What the header, parameter and layout parsing worked around.
    pub fn warnings(&self) -> &[Warning] {
        &self.meta.warnings
    }

    /// Point labels as the file has them (LABELS, LABELS2, … trimmed), one per point; points
    /// without a label get `#<point number>`. Not made unique (see [`C3dFile::trajectories`]).
    pub fn point_labels(&self) -> Vec<String> {
        data::raw_labels(&self.meta, &mut Vec::new())
    }

    /// POINT:DESCRIPTIONS (then DESCRIPTIONS2, …), one per point, empty where absent. Motion
    /// Analysis files keep the long marker names here (`THEA` ↔ `Top.Head`).
    pub fn point_descriptions(&self) -> Vec<String> {
        let mut d = self
            .meta
            .parameters
            .strings_continued("POINT", "DESCRIPTIONS");
        d.resize(self.meta.layout.points, String::new());
        d
    }

    /// The kind of each point (markers vs model outputs), in file order.
    pub fn point_kinds(&self) -> Vec<PointKind> {
        let labels = self.point_labels();
        data::point_kinds(&self.meta.parameters, &labels)
    }

    /// For each point (in file order) that holds a model output rather than a marker, the list
    /// naming it and its unit; `None` for markers.
    ///
    /// ```no_run
    /// # use anatomik::io::c3d::C3dFile;
    /// let file = C3dFile::open(std::path::Path::new("trial.c3d"))?;
    /// for (label, out) in file.point_labels().iter().zip(file.output_points()) {
    ///     if let Some(o) = out {
    ///         println!("{label}: {} in {}", o.list, o.unit.as_deref().unwrap_or("unstated units"));
    ///     }
    /// }
    /// # Ok::<(), anatomik::io::c3d::C3dError>(())
    /// ```
    pub fn output_points(&self) -> Vec<Option<OutputPoint>> {
        let labels = self.point_labels();
        data::output_points(&self.meta.parameters, &labels)
    }

    /// The stored sample of `point` in `frame` (0-based indices into the data section), or
    /// `None` outside the layout.
    pub fn sample(&self, frame: usize, point: usize) -> Option<PointSample> {
        data::sample(&self.bytes, &self.meta, frame, point)
    }

    /// The events stored in the EVENT group, with their times as stored (see
    /// [`C3dFile::event_sample`] for the sample they fall on).
    pub fn events(&self) -> Vec<C3dEvent> {
        events::stored_events(&self.meta.parameters)
    }

    /// The sample (index into the data section, as [`C3dFile::trajectories`] numbers them) of a
    /// stored event time: `time · rate − (first_frame − 1)`, rounded; negative or past the end
    /// when the event lies outside the stored frames.
    pub fn event_sample(&self, time: f64) -> i64 {
        let rate = f64::from(self.meta.header.rate);
        (time * rate - (f64::from(self.meta.layout.first_frame) - 1.0)).round() as i64
    }

    /// The trajectories, as [`read_c3d`] gives them.
    ///
    /// # Errors
    /// As [`read_c3d`].
    pub fn trajectories(
        &self,
        opts: &C3dReadOptions,
    ) -> Result<(MarkerTrajectories, Vec<Warning>), C3dError> {
        data::trajectories(&self.bytes, &self.meta, &self.path, opts)
    }
}
