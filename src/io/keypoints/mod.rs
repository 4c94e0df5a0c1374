//! 2D keypoints of one camera: OpenPose JSON folders (BODY_25, BODY_25B, COCO), DeepLabCut CSV
//! and H5 (3- and 4-row headers), and a plain CSV, read into a [`KeypointTrack`].
//!
//! Pixels stay pixels (OpenCV convention: origin at the centre of the top-left pixel, u right,
//! v down, which is what all three write); a point the detector did not find is NaN with
//! confidence 0. Frames carry their number in the source (file name or index column), so that
//! tracks of several cameras align by frame number ([`align`]). docs/formats.md § Keypoints.

mod dlc;
mod openpose;
mod plain;

use std::path::Path;

use serde::Serialize;

use crate::io::Warning;
use crate::math::Real;

pub use dlc::{parse_dlc_csv, read_dlc_csv, read_dlc_h5};
pub use openpose::{OpenPoseOptions, PersonRule, Skeleton, read_openpose_folder};
pub use plain::{parse_keypoint_csv, read_keypoint_csv};

/// One detected point: pixel and confidence (NaN pixel and 0 when not detected).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Keypoint {
    /// u (px).
    pub x: Real,
    /// v (px).
    pub y: Real,
    /// Detector confidence in [0, 1] (1 where the source has none).
    pub confidence: Real,
}

impl Keypoint {
    /// Not detected.
    pub const MISSING: Keypoint = Keypoint {
        x: Real::NAN,
        y: Real::NAN,
        confidence: 0.0,
    };

    /// Whether it was detected.
    pub fn is_present(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.confidence > 0.0
    }
}

/// The source formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum KeypointFormat {
    /// A folder of OpenPose JSON files, one per frame.
    OpenPose,
    /// DeepLabCut analysis or labelled-data CSV.
    DeepLabCutCsv,
    /// DeepLabCut H5 (pandas/PyTables table).
    DeepLabCutH5,
    /// The plain CSV (`frame, NAME_x, NAME_y[, NAME_c], …`).
    Csv,
}

/// The keypoints of one camera: `frames × names` points.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct KeypointTrack {
    /// The file or folder read.
    pub source: String,
    /// Its format.
    pub format: KeypointFormat,
    /// The skeleton or body-part set (e.g. `BODY_25B`, a DeepLabCut scorer).
    pub skeleton: String,
    /// Keypoint names, in column order.
    pub names: Vec<String>,
    /// Frame numbers (from file names or the index column), increasing.
    pub frames: Vec<i64>,
    /// `frames × names` points, row-major.
    pub points: Vec<Keypoint>,
    /// What the reader worked around or decided (person chosen, skeleton detected, …).
    pub warnings: Vec<Warning>,
}

impl KeypointTrack {
    /// Frames.
    pub fn num_frames(&self) -> usize {
        self.frames.len()
    }

    /// The point of keypoint `k` in frame row `f`.
    pub fn get(&self, f: usize, k: usize) -> Keypoint {
        self.points
            .get(f * self.names.len() + k)
            .copied()
            .unwrap_or(Keypoint::MISSING)
    }

    /// The index of a keypoint name.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    /// Points detected (present) over all frames.
    pub fn detected(&self) -> usize {
        self.points.iter().filter(|p| p.is_present()).count()
    }
}

/// Why keypoints could not be read. Every variant names the file and the place.
#[derive(Debug, thiserror::Error)]
pub enum KeypointError {
    /// Unreadable file or folder.
    #[error("{path}: cannot read the keypoints: {source}")]
    Io {
        /// File or folder.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// Malformed content, with its place (line, frame file, column).
    #[error("{path}: {place}: {message}")]
    Syntax {
        /// File.
        path: String,
        /// Where.
        place: String,
        /// What is wrong.
        message: String,
    },
    /// Nothing to read.
    #[error("{path}: {message}")]
    Empty {
        /// File or folder.
        path: String,
        /// What was found instead.
        message: String,
    },
    /// Not a format these readers know.
    #[error(
        "{path}: not a keypoint source these readers know (an OpenPose JSON folder, a DeepLabCut .csv or .h5, or the plain keypoint CSV)"
    )]
    UnknownFormat {
        /// The path.
        path: String,
    },
}

/// Options of [`read_keypoints`].
#[derive(Clone, Debug, Default)]
pub struct KeypointReadOptions {
    /// OpenPose folders.
    pub openpose: OpenPoseOptions,
    /// DeepLabCut multi-animal files: the individual to read (default: the first).
    pub individual: Option<String>,
}

/// Reads the keypoints of one camera: a folder is an OpenPose JSON folder, a `.h5` a DeepLabCut
/// H5, a `.csv` a DeepLabCut CSV when its first cell is `scorer`, else the plain CSV.
///
/// # Errors
/// [`KeypointError`] naming the file and the place.
pub fn read_keypoints(
    path: &Path,
    options: &KeypointReadOptions,
) -> Result<KeypointTrack, KeypointError> {
    let shown = path.display().to_string();
    if path.is_dir() {
        return read_openpose_folder(path, &options.openpose);
    }
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    match ext.as_str() {
        "h5" | "hdf5" => read_dlc_h5(path, options.individual.as_deref()),
        "csv" | "txt" => {
            let text = read_text(path)?;
            if text
                .trim_start_matches('\u{feff}')
                .split([',', '\n', '\r'])
                .next()
                .is_some_and(|c| c.trim() == "scorer")
            {
                parse_dlc_csv(&text, &shown, options.individual.as_deref())
            } else {
                parse_keypoint_csv(&text, &shown)
            }
        }
        _ => Err(KeypointError::UnknownFormat { path: shown }),
    }
}

fn read_text(path: &Path) -> Result<String, KeypointError> {
    crate::limits::read_text_bounded(path, crate::limits::MAX_TEXT_FILE_BYTES, "keypoints").map_err(
        |source| KeypointError::Io {
            path: path.display().to_string(),
            source,
        },
    )
}

/// Several cameras' tracks aligned by frame number: the union of their frames, increasing;
/// `rows[c][k]` is camera `c`'s row for frame `frames[k]`, `None` where that camera has none.
#[derive(Clone, Debug, PartialEq)]
pub struct AlignedFrames {
    /// Frame numbers.
    pub frames: Vec<i64>,
    /// Per camera, per frame: the track's row.
    pub rows: Vec<Vec<Option<usize>>>,
}

/// Aligns tracks by frame number (see [`AlignedFrames`]).
///
/// ```
/// use anatomik::io::keypoints::{align, KeypointFormat, KeypointTrack};
/// let track = |frames: Vec<i64>| KeypointTrack {
///     source: String::new(), format: KeypointFormat::Csv, skeleton: String::new(),
///     names: vec![], frames, points: vec![], warnings: vec![],
/// };
/// let a = align(&[track(vec![0, 1, 2]), track(vec![1, 2, 3])]);
/// assert_eq!(a.frames, [0, 1, 2, 3]);
/// assert_eq!(a.rows[1], [None, Some(0), Some(1), Some(2)]);
/// ```
pub fn align(tracks: &[KeypointTrack]) -> AlignedFrames {
    let mut frames: Vec<i64> = tracks
        .iter()
        .flat_map(|t| t.frames.iter().copied())
        .collect();
    frames.sort_unstable();
    frames.dedup();
    let rows = tracks
        .iter()
        .map(|t| {
            frames
                .iter()
                .map(|f| t.frames.binary_search(f).ok())
                .collect()
        })
        .collect();
    AlignedFrames { frames, rows }
}

/// A keypoint from pixel and confidence cells: missing when a pixel is not finite, or when
/// all three are 0 (OpenPose's "not detected").
pub(crate) fn keypoint(x: Real, y: Real, c: Real) -> Keypoint {
    if !(x.is_finite() && y.is_finite()) || (x == 0.0 && y == 0.0 && c == 0.0) {
        return Keypoint::MISSING;
    }
    let c = if c.is_finite() {
        c.clamp(0.0, 1.0)
    } else {
        0.0
    };
    if c <= 0.0 {
        return Keypoint::MISSING;
    }
    Keypoint {
        x,
        y,
        confidence: c,
    }
}
