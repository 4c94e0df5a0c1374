//! Batch processing of a study folder, the parts that do not solve anything: finding trials,
//! folder settings (`anatomik.toml`), sharding, settings hashes and freshness checks.
//! `anatomik batch` (docs/batch.md) runs the solves on top of these.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

use serde::{Deserialize, Serialize};

use crate::ik::IkError;
use crate::ik::calibration::CalibrationError;
use crate::io::temporary_owner;
use crate::math::Real;

/// The folder-settings file name.
pub const SETTINGS_FILE: &str = "anatomik.toml";

/// Why a batch could not start.
#[derive(Debug, thiserror::Error)]
pub enum BatchError {
    /// A folder could not be listed.
    #[error("listing {path}: {source}")]
    List {
        /// The folder.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// An `anatomik.toml` could not be read or parsed.
    #[error("{path}: {message}")]
    Settings {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A `--shard` argument is malformed.
    #[error("--shard {0:?}: expected I/N with 0 <= I < N (e.g. 0/4, as SLURM_ARRAY_TASK_ID/4)")]
    Shard(String),
}

/// Whether a path is a trial file the batch solves (C3D, TRC and BVH, by extension; BVH
/// motions are retargeted).
pub fn is_trial_file(path: &Path) -> bool {
    path.extension().and_then(|e| e.to_str()).is_some_and(|e| {
        ["c3d", "trc", "bvh"]
            .iter()
            .any(|x| e.eq_ignore_ascii_case(x))
    })
}

/// All trial files below `root`, recursively, sorted by path. Hidden entries (names starting
/// with `.`) are skipped; symbolic links to files are followed, links to folders are not
/// (no cycles).
///
/// # Errors
/// [`BatchError::List`] when a folder cannot be listed.
pub fn discover(root: &Path) -> Result<Vec<PathBuf>, BatchError> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        let entries = std::fs::read_dir(&dir).map_err(|source| BatchError::List {
            path: dir.clone(),
            source,
        })?;
        for e in entries {
            let e = e.map_err(|source| BatchError::List {
                path: dir.clone(),
                source,
            })?;
            let path = e.path();
            if e.file_name().to_string_lossy().starts_with('.') {
                continue;
            }
            let Ok(kind) = e.file_type() else { continue };
            if kind.is_dir() {
                stack.push(path);
            } else if is_trial_file(&path) && std::fs::metadata(&path).is_ok_and(|m| m.is_file()) {
                out.push(path);
            }
        }
    }
    out.sort();
    Ok(out)
}

/// One `anatomik.toml`: settings for the trials in its folder and below. Relative paths are
/// relative to the file's folder.
///
/// ```toml
/// model = "anatomical"            # built-in name or model file
/// markerset = "plug-in-gait"      # `identity`, `plug-in-gait` or a marker-set file
/// static = "static01.c3d"         # static trial for calibration
/// [weights]                       # per-label weight overrides (finite, > 0)
/// RTHI = 0.2
/// ```
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FolderSettings {
    /// Model.
    pub model: Option<String>,
    /// Marker set.
    pub markerset: Option<String>,
    /// Static trial.
    #[serde(rename = "static")]
    pub static_trial: Option<String>,
    /// Per-label marker weights.
    #[serde(default)]
    pub weights: BTreeMap<String, Real>,
}

/// The folder settings that apply to one trial, merged from `root` down to its folder (deeper
/// files override; weights merge label by label), with the files they came from.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ResolvedSettings {
    /// Model (paths made absolute or root-relative).
    pub model: Option<String>,
    /// Marker set.
    pub markerset: Option<String>,
    /// Static trial.
    pub static_trial: Option<PathBuf>,
    /// Weights.
    pub weights: BTreeMap<String, Real>,
    /// The `anatomik.toml` files read, root first.
    pub files: Vec<PathBuf>,
}

/// A value that names an existing file next to the settings file becomes that path; anything
/// else (a built-in name) stays as written.
fn resolve_value(dir: &Path, v: &str) -> String {
    let p = dir.join(v);
    if p.exists() {
        p.display().to_string()
    } else {
        v.to_string()
    }
}

/// Reads one `anatomik.toml`.
///
/// # Errors
/// [`BatchError::Settings`] when it cannot be read or parsed (unknown keys included), or a
/// weight is not finite and positive.
pub fn read_folder_settings(path: &Path) -> Result<FolderSettings, BatchError> {
    let text = crate::limits::read_text_bounded(
        path,
        crate::limits::MAX_TOML_FILE_BYTES,
        "an anatomik.toml settings file",
    )
    .map_err(|e| BatchError::Settings {
        path: path.into(),
        message: e.to_string(),
    })?;
    let settings: FolderSettings = toml::from_str(&text).map_err(|e| BatchError::Settings {
        path: path.into(),
        message: e.to_string(),
    })?;
    // The same rule as marker sets: a weight is finite and positive (issue #10).
    if let Some((label, w)) = settings
        .weights
        .iter()
        .find(|(_, w)| !(w.is_finite() && **w > 0.0))
    {
        return Err(BatchError::Settings {
            path: path.into(),
            message: format!(
                "[weights] marker {label:?}: weight {w} must be finite and > 0 (to leave a marker out, use a marker set without it)"
            ),
        });
    }
    Ok(settings)
}

/// The settings for `trial` (a path below `root`).
///
/// # Errors
/// [`BatchError::Settings`] when an `anatomik.toml` on the way is invalid.
pub fn settings_for(root: &Path, trial: &Path) -> Result<ResolvedSettings, BatchError> {
    let mut dirs = Vec::new();
    let mut d = trial.parent();
    while let Some(dir) = d {
        dirs.push(dir.to_path_buf());
        if dir == root || !dir.starts_with(root) {
            break;
        }
        d = dir.parent();
    }
    dirs.reverse();
    let mut out = ResolvedSettings::default();
    for dir in dirs {
        let file = dir.join(SETTINGS_FILE);
        if !file.is_file() {
            continue;
        }
        let s = read_folder_settings(&file)?;
        if let Some(m) = s.model {
            out.model = Some(resolve_value(&dir, &m));
        }
        if let Some(m) = s.markerset {
            out.markerset = Some(resolve_value(&dir, &m));
        }
        if let Some(st) = s.static_trial {
            out.static_trial = Some(dir.join(st));
        }
        out.weights.extend(s.weights);
        out.files.push(file);
    }
    Ok(out)
}

/// `--shard I/N`: this machine's part of a study.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// Index, `0 <= index < count`.
    pub index: u64,
    /// Number of shards.
    pub count: u64,
}

impl Shard {
    /// Parses `I/N`.
    ///
    /// ```
    /// use anatomik::batch::Shard;
    /// assert_eq!(Shard::parse("1/4").unwrap(), Shard { index: 1, count: 4 });
    /// assert!(Shard::parse("4/4").is_err());
    /// ```
    ///
    /// # Errors
    /// [`BatchError::Shard`] when malformed or out of range.
    pub fn parse(s: &str) -> Result<Shard, BatchError> {
        let bad = || BatchError::Shard(s.into());
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let index: u64 = i.trim().parse().map_err(|_| bad())?;
        let count: u64 = n.trim().parse().map_err(|_| bad())?;
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }

    /// Whether the trial at `relative` (its path relative to the study root, with `/`
    /// separators) belongs to this shard: a stable hash of the path, modulo `count`. The same
    /// on every machine, so N independent jobs cover the study exactly once.
    pub fn contains(&self, relative: &str) -> bool {
        fnv1a(relative.as_bytes()) % self.count == self.index
    }
}

/// 64-bit FNV-1a: a small, stable (platform- and version-independent) hash.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// The hash recorded in a trial's outputs for the settings that produced them, as 16 hex
/// digits.
pub fn settings_hash(settings: &str) -> String {
    format!("{:016x}", fnv1a(settings.as_bytes()))
}

/// A path relative to the root with `/` separators (for output names, sharding and summaries).
pub fn relative_name(root: &Path, path: &Path) -> String {
    let rel = path.strip_prefix(root).unwrap_or(path);
    rel.components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect::<Vec<_>>()
        .join("/")
}

fn modified(path: &Path) -> Option<SystemTime> {
    std::fs::metadata(path).and_then(|m| m.modified()).ok()
}

/// Whether the record file `record` (a JSON file written last, atomically) is up to date: it
/// exists, is at least as new as every input that exists, and its `settings_hash` field equals
/// `hash`. Returns the parsed record when it is.
pub fn fresh_record(record: &Path, inputs: &[PathBuf], hash: &str) -> Option<serde_json::Value> {
    let t = modified(record)?;
    for i in inputs {
        if let Some(ti) = modified(i)
            && ti > t
        {
            return None;
        }
    }
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(record).ok()?).ok()?;
    (v.get("settings_hash").and_then(|h| h.as_str()) == Some(hash)).then_some(v)
}

/// Why a trial failed, as its error record says (`"failure"`). It decides what a re-run does:
/// only an [`Input`](FailureKind::Input) failure is reused while the inputs and settings are
/// unchanged; every other kind is retried.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FailureKind {
    /// The inputs decide it (a parse error, a truncated file, no marker that maps, a static
    /// trial that does not calibrate, …): the same inputs and settings fail the same way.
    Input,
    /// An operating-system I/O error (disk full, permission denied, a file that vanished or
    /// is in the way): the machine decides it, not the inputs.
    Io,
    /// The trial time budget (`--trial-timeout`) ran out: machine load decides it.
    Timeout,
    /// A panic: a bug, which a fixed build may not repeat.
    Internal,
}

impl FailureKind {
    /// Whether a re-run reuses a failure of this kind (while the inputs and settings are
    /// unchanged) rather than retrying the trial.
    pub fn cached(self) -> bool {
        self == FailureKind::Input
    }

    /// The kind of a failure from its error and the chain of its causes (e.g.
    /// `anyhow::Error::chain`): a time-out ([`IkError::TimedOut`],
    /// [`CalibrationError::TimedOut`]) anywhere in the chain makes it
    /// [`Timeout`](FailureKind::Timeout); else a [`std::io::Error`] anywhere makes it
    /// [`Io`](FailureKind::Io), unless its kind is `InvalidData` or `UnexpectedEof` (what a
    /// reader reports about the bytes themselves); else it is [`Input`](FailureKind::Input).
    ///
    /// ```
    /// use anatomik::batch::FailureKind;
    /// let full = std::io::Error::from(std::io::ErrorKind::StorageFull);
    /// assert_eq!(FailureKind::of([&full as &(dyn std::error::Error + 'static)]), FailureKind::Io);
    /// let bad = std::io::Error::from(std::io::ErrorKind::InvalidData);
    /// assert_eq!(FailureKind::of([&bad as &(dyn std::error::Error + 'static)]), FailureKind::Input);
    /// ```
    pub fn of<'a>(
        chain: impl IntoIterator<Item = &'a (dyn std::error::Error + 'static)>,
    ) -> FailureKind {
        let mut kind = FailureKind::Input;
        for e in chain {
            if matches!(e.downcast_ref::<IkError>(), Some(IkError::TimedOut { .. }))
                || matches!(
                    e.downcast_ref::<CalibrationError>(),
                    Some(CalibrationError::TimedOut { .. })
                )
            {
                return FailureKind::Timeout;
            }
            if let Some(io) = e.downcast_ref::<std::io::Error>()
                && !matches!(
                    io.kind(),
                    std::io::ErrorKind::InvalidData | std::io::ErrorKind::UnexpectedEof
                )
            {
                kind = FailureKind::Io;
            }
        }
        kind
    }
}

/// How long a temporary file must have been left untouched to count as stale when its writer's
/// process cannot be looked up (no `/proc`).
pub const STALE_TEMPORARY_AGE: Duration = Duration::from_secs(3600);

/// Whether process `pid` is running on this machine; `None` when that cannot be told (no
/// `/proc`).
fn process_alive(pid: u32) -> Option<bool> {
    let proc = Path::new("/proc");
    if !proc.join("self").is_dir() {
        return None;
    }
    Some(proc.join(pid.to_string()).exists())
}

/// The temporary files of [`write_atomic`](crate::io::write_atomic) in `dir` (not below it)
/// that no running writer owns: files named exactly `.<name>.tmp-<pid>` whose process is not
/// running on this machine (checked in `/proc`), or is this process (which has not yet written
/// there when it calls this, at start-up). Without `/proc`, files untouched for
/// [`STALE_TEMPORARY_AGE`]. Sorted; an unreadable or missing folder has none.
///
/// A kill leaves such files behind (they are hidden and never read). One limit: a writer in
/// another PID namespace or on another machine sharing the folder looks dead; one `--out` per
/// running batch avoids that.
pub fn stale_temporaries(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let me = std::process::id();
    let mut out: Vec<PathBuf> = entries
        .filter_map(Result::ok)
        .filter(|e| e.file_type().is_ok_and(|t| t.is_file()))
        .filter(|e| {
            let name = e.file_name();
            let Some((_, pid)) = name.to_str().and_then(temporary_owner) else {
                return false;
            };
            if pid == me {
                return true;
            }
            match process_alive(pid) {
                Some(alive) => !alive,
                None => e
                    .metadata()
                    .and_then(|m| m.modified())
                    .ok()
                    .and_then(|t| t.elapsed().ok())
                    .is_some_and(|age| age >= STALE_TEMPORARY_AGE),
            }
        })
        .map(|e| e.path())
        .collect();
    out.sort();
    out
}

/// Removes [`stale_temporaries`] of `dir`; returns each with the outcome of its removal.
pub fn remove_stale_temporaries(dir: &Path) -> Vec<(PathBuf, std::io::Result<()>)> {
    stale_temporaries(dir)
        .into_iter()
        .map(|p| {
            let r = std::fs::remove_file(&p);
            (p, r)
        })
        .collect()
}
