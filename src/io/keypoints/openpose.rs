//! OpenPose JSON folders: one file per video frame (`<video>_<frame>_keypoints.json`, or
//! `cam01.0000.json` in Pose2Sim's demo), each `{"people": [{"pose_keypoints_2d": [x, y, c,
//! …], …}]}`; undetected points are `0, 0, 0`. Frames are numbered by the last run of digits
//! in the file name.
//!
//! **Which person.** OpenPose does not track people (`person_id` is −1), so the reader picks
//! one per frame: in the first frame with anyone in it, the person whose detected keypoints
//! span the largest bounding box (the subject nearest the camera); in every later frame, the
//! person nearest to the one picked before (mean distance over the keypoints both have, less
//! than the previous person's bounding-box diagonal), or the largest again when no one is
//! that near. When the files carry tracking ids (`person_id ≥ 0`), the id picked first is
//! followed instead. [`PersonRule::Index`] takes a fixed position in the list.

use std::path::Path;

use serde::Deserialize;

use super::{Keypoint, KeypointError, KeypointFormat, KeypointTrack, keypoint};
use crate::io::Warning;
use crate::math::Real;

/// The keypoint orderings of OpenPose models (and COCO-18).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum Skeleton {
    /// OpenPose BODY_25 (its default model).
    Body25,
    /// OpenPose BODY_25B (Pose2Sim's default).
    Body25B,
    /// OpenPose COCO (18 points).
    Coco,
}

const BODY_25: [&str; 25] = [
    "Nose",
    "Neck",
    "RShoulder",
    "RElbow",
    "RWrist",
    "LShoulder",
    "LElbow",
    "LWrist",
    "MidHip",
    "RHip",
    "RKnee",
    "RAnkle",
    "LHip",
    "LKnee",
    "LAnkle",
    "REye",
    "LEye",
    "REar",
    "LEar",
    "LBigToe",
    "LSmallToe",
    "LHeel",
    "RBigToe",
    "RSmallToe",
    "RHeel",
];
const BODY_25B: [&str; 25] = [
    "Nose",
    "LEye",
    "REye",
    "LEar",
    "REar",
    "LShoulder",
    "RShoulder",
    "LElbow",
    "RElbow",
    "LWrist",
    "RWrist",
    "LHip",
    "RHip",
    "LKnee",
    "RKnee",
    "LAnkle",
    "RAnkle",
    "Neck",
    "Head",
    "LBigToe",
    "LSmallToe",
    "LHeel",
    "RBigToe",
    "RSmallToe",
    "RHeel",
];
const COCO: [&str; 18] = [
    "Nose",
    "Neck",
    "RShoulder",
    "RElbow",
    "RWrist",
    "LShoulder",
    "LElbow",
    "LWrist",
    "RHip",
    "RKnee",
    "RAnkle",
    "LHip",
    "LKnee",
    "LAnkle",
    "REye",
    "LEye",
    "REar",
    "LEar",
];

impl Skeleton {
    /// The keypoint names, in the model's order.
    pub fn names(self) -> &'static [&'static str] {
        match self {
            Skeleton::Body25 => &BODY_25,
            Skeleton::Body25B => &BODY_25B,
            Skeleton::Coco => &COCO,
        }
    }

    /// The model's name as OpenPose writes it.
    pub fn name(self) -> &'static str {
        match self {
            Skeleton::Body25 => "BODY_25",
            Skeleton::Body25B => "BODY_25B",
            Skeleton::Coco => "COCO",
        }
    }

    /// Parses `body25`, `BODY_25B`, `coco`, … (case and `_`/`-` ignored).
    pub fn parse(s: &str) -> Option<Skeleton> {
        let t: String = s
            .chars()
            .filter(|c| c.is_ascii_alphanumeric())
            .collect::<String>()
            .to_ascii_lowercase();
        match t.as_str() {
            "body25" => Some(Skeleton::Body25),
            "body25b" => Some(Skeleton::Body25B),
            "coco" | "coco18" => Some(Skeleton::Coco),
            _ => None,
        }
    }
}

/// Which person of a frame to read.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum PersonRule {
    /// The tracked subject (module docs).
    #[default]
    Tracked,
    /// The person at this position in every frame's list.
    Index(usize),
}

/// Options of [`read_openpose_folder`].
#[derive(Clone, Copy, Debug, Default)]
pub struct OpenPoseOptions {
    /// The keypoint ordering; `None`: 18 points are COCO, 25 are told apart by where the neck
    /// lies (BODY_25's point 1, BODY_25B's point 17, between the shoulders), with a note.
    pub skeleton: Option<Skeleton>,
    /// Which person.
    pub person: PersonRule,
}

#[derive(Deserialize)]
struct Frame {
    #[serde(default)]
    people: Vec<Person>,
}

#[derive(Deserialize)]
struct Person {
    #[serde(default)]
    person_id: serde_json::Value,
    #[serde(default)]
    pose_keypoints_2d: Vec<Option<Real>>,
}

/// The most frame files read from one folder (a 2-hour video at 60 fps).
pub const MAX_OPENPOSE_FRAMES: usize = 432_000;

/// Reads an OpenPose JSON folder (module docs for the person rule).
///
/// # Errors
/// [`KeypointError`] naming the folder, the frame file and what is wrong.
pub fn read_openpose_folder(
    dir: &Path,
    options: &OpenPoseOptions,
) -> Result<KeypointTrack, KeypointError> {
    let shown = dir.display().to_string();
    let io = |source| KeypointError::Io {
        path: shown.clone(),
        source,
    };
    let mut files: Vec<(i64, std::path::PathBuf)> = Vec::new();
    let mut unnumbered = 0;
    for e in std::fs::read_dir(dir).map_err(io)? {
        let p = e.map_err(io)?.path();
        let is_json = p
            .extension()
            .is_some_and(|x| x.eq_ignore_ascii_case("json"));
        if !is_json {
            continue;
        }
        match frame_number(&p) {
            Some(n) => files.push((n, p)),
            None => unnumbered += 1,
        }
        if files.len() > MAX_OPENPOSE_FRAMES {
            return Err(KeypointError::Empty {
                path: shown,
                message: format!("more than {MAX_OPENPOSE_FRAMES} frame files; not read"),
            });
        }
    }
    files.sort();
    if files.is_empty() {
        return Err(KeypointError::Empty {
            path: shown,
            message: if unnumbered > 0 {
                format!("{unnumbered} JSON files, none with a frame number in its name")
            } else {
                "no OpenPose JSON files (*.json) in the folder".into()
            },
        });
    }
    let mut warnings = Vec::new();
    if unnumbered > 0 {
        warnings.push(Warning {
            place: shown.clone(),
            message: format!("{unnumbered} JSON files without a frame number skipped"),
        });
    }
    for w in files.windows(2) {
        if w[0].0 == w[1].0 {
            return Err(KeypointError::Syntax {
                path: shown,
                place: w[1].1.display().to_string(),
                message: format!("frame {} appears twice ({})", w[0].0, w[0].1.display()),
            });
        }
    }
    // Every frame's people as keypoint rows.
    let mut people: Vec<Vec<(Vec<Keypoint>, Option<i64>)>> = Vec::with_capacity(files.len());
    let mut count = None;
    for (_, p) in &files {
        let place = || {
            p.file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default()
        };
        let bytes =
            crate::limits::read_bounded(p, crate::limits::MAX_TEXT_FILE_BYTES, "an OpenPose frame")
                .map_err(|source| KeypointError::Io {
                    path: p.display().to_string(),
                    source,
                })?;
        let frame: Frame = serde_json::from_slice(&bytes).map_err(|e| KeypointError::Syntax {
            path: shown.clone(),
            place: format!("{}, line {}", place(), e.line()),
            message: e.to_string(),
        })?;
        let mut rows = Vec::with_capacity(frame.people.len());
        for (k, person) in frame.people.iter().enumerate() {
            let v = &person.pose_keypoints_2d;
            if v.is_empty() {
                continue;
            }
            if v.len() % 3 != 0 {
                return Err(KeypointError::Syntax {
                    path: shown.clone(),
                    place: format!("{}, person {k}", place()),
                    message: format!(
                        "pose_keypoints_2d holds {} numbers, not x, y, c triples",
                        v.len()
                    ),
                });
            }
            let n = v.len() / 3;
            match count {
                None => count = Some(n),
                Some(c) if c != n => {
                    return Err(KeypointError::Syntax {
                        path: shown.clone(),
                        place: format!("{}, person {k}", place()),
                        message: format!("{n} keypoints where earlier frames have {c}"),
                    });
                }
                _ => {}
            }
            let get = |i: usize| v[i].unwrap_or(Real::NAN);
            let pts = (0..n)
                .map(|i| keypoint(get(3 * i), get(3 * i + 1), get(3 * i + 2)))
                .collect();
            let id = person
                .person_id
                .as_array()
                .and_then(|a| a.first())
                .or(Some(&person.person_id))
                .and_then(|v| v.as_i64())
                .filter(|&i| i >= 0);
            rows.push((pts, id));
        }
        people.push(rows);
    }
    let Some(n) = count else {
        return Err(KeypointError::Empty {
            path: shown,
            message: format!("no person detected in any of the {} frames", files.len()),
        });
    };
    let skeleton = match options.skeleton {
        Some(s) => {
            if s.names().len() != n {
                return Err(KeypointError::Syntax {
                    path: shown,
                    place: "pose_keypoints_2d".into(),
                    message: format!(
                        "{n} keypoints per person, but {} has {}",
                        s.name(),
                        s.names().len()
                    ),
                });
            }
            s
        }
        None => {
            let s = detect_skeleton(n, &people).ok_or_else(|| KeypointError::Syntax {
                path: shown.clone(),
                place: "pose_keypoints_2d".into(),
                message: format!(
                    "{n} keypoints per person: not BODY_25, BODY_25B (25) or COCO (18); name the skeleton"
                ),
            })?;
            if n == 25 {
                warnings.push(Warning {
                    place: shown.clone(),
                    message: format!(
                        "25 keypoints read as {} (where the neck lies between the shoulders); name the skeleton to override",
                        s.name()
                    ),
                });
            }
            s
        }
    };
    let (chosen, notes) = choose_people(&people, options.person);
    if notes.multi_frames > 0 {
        warnings.push(Warning {
            place: shown.clone(),
            message: format!(
                "{} frames show more than one person; the tracked subject was kept ({})",
                notes.multi_frames,
                match options.person {
                    PersonRule::Tracked =>
                        "largest first, then nearest to the frame before".to_string(),
                    PersonRule::Index(i) => format!("person {i} of each frame"),
                }
            ),
        });
    }
    if notes.reacquired > 0 {
        warnings.push(Warning {
            place: shown.clone(),
            message: format!(
                "{} frames where no person was near the one tracked before: the largest was taken",
                notes.reacquired
            ),
        });
    }
    let mut points = Vec::with_capacity(files.len() * n);
    for (f, c) in chosen.iter().enumerate() {
        match c {
            Some(k) => points.extend_from_slice(&people[f][*k].0),
            None => points.extend(std::iter::repeat_n(Keypoint::MISSING, n)),
        }
    }
    Ok(KeypointTrack {
        source: shown,
        format: KeypointFormat::OpenPose,
        skeleton: skeleton.name().into(),
        names: skeleton.names().iter().map(|s| s.to_string()).collect(),
        frames: files.iter().map(|f| f.0).collect(),
        points,
        warnings,
    })
}

/// The frame number of `name_000000000012_keypoints.json` or `cam01.0012.json`: the last run
/// of digits of the stem (after removing a `_keypoints` suffix).
fn frame_number(p: &Path) -> Option<i64> {
    let stem = p.file_stem()?.to_string_lossy();
    let stem = stem.strip_suffix("_keypoints").unwrap_or(&stem);
    let end = stem.rfind(|c: char| c.is_ascii_digit())? + 1;
    let start = stem[..end]
        .rfind(|c: char| !c.is_ascii_digit())
        .map_or(0, |i| i + 1);
    stem[start..end].parse().ok()
}

/// BODY_25 or BODY_25B for 25 points (the neck between the shoulders), COCO for 18.
fn detect_skeleton(n: usize, people: &[Vec<(Vec<Keypoint>, Option<i64>)>]) -> Option<Skeleton> {
    match n {
        18 => Some(Skeleton::Coco),
        25 => {
            // Mean distance of the candidate neck from the shoulders' midpoint, relative to
            // the shoulder width.
            let score = |neck: usize, a: usize, b: usize| {
                let mut sum = 0.0;
                let mut k = 0usize;
                for p in people.iter().flatten() {
                    let (n, l, r) = (p.0[neck], p.0[a], p.0[b]);
                    if n.is_present() && l.is_present() && r.is_present() {
                        let w = ((l.x - r.x).powi(2) + (l.y - r.y).powi(2)).sqrt();
                        if w > 1.0 {
                            let (mx, my) = ((l.x + r.x) / 2.0, (l.y + r.y) / 2.0);
                            sum += ((n.x - mx).powi(2) + (n.y - my).powi(2)).sqrt() / w;
                            k += 1;
                        }
                    }
                }
                if k == 0 {
                    Real::INFINITY
                } else {
                    sum / k as Real
                }
            };
            let b25 = score(1, 2, 5);
            let b25b = score(17, 5, 6);
            Some(if b25b < b25 {
                Skeleton::Body25B
            } else {
                Skeleton::Body25
            })
        }
        _ => None,
    }
}

#[derive(Default)]
struct ChoiceNotes {
    multi_frames: usize,
    reacquired: usize,
}

fn bbox(p: &[Keypoint]) -> Option<(Real, Real, Real)> {
    let pts: Vec<&Keypoint> = p.iter().filter(|k| k.is_present()).collect();
    if pts.is_empty() {
        return None;
    }
    let (mut x0, mut y0, mut x1, mut y1) = (Real::MAX, Real::MAX, Real::MIN, Real::MIN);
    for k in &pts {
        x0 = x0.min(k.x);
        y0 = y0.min(k.y);
        x1 = x1.max(k.x);
        y1 = y1.max(k.y);
    }
    let diag = ((x1 - x0).powi(2) + (y1 - y0).powi(2)).sqrt();
    let conf = pts.iter().map(|k| k.confidence).sum::<Real>();
    Some((diag, conf, pts.len() as Real))
}

/// The row picked in each frame (module docs).
fn choose_people(
    people: &[Vec<(Vec<Keypoint>, Option<i64>)>],
    rule: PersonRule,
) -> (Vec<Option<usize>>, ChoiceNotes) {
    let mut notes = ChoiceNotes::default();
    let mut out = Vec::with_capacity(people.len());
    let mut prev: Option<(&[Keypoint], Option<i64>)> = None;
    let largest = |rows: &[(Vec<Keypoint>, Option<i64>)]| {
        rows.iter()
            .enumerate()
            .filter_map(|(k, r)| bbox(&r.0).map(|b| (k, b)))
            .max_by(|a, b| a.1.0.total_cmp(&b.1.0).then(a.1.1.total_cmp(&b.1.1)))
            .map(|(k, _)| k)
    };
    for rows in people {
        if rows.len() > 1 {
            notes.multi_frames += 1;
        }
        let pick = match rule {
            PersonRule::Index(i) => (i < rows.len()).then_some(i),
            PersonRule::Tracked => match prev {
                None => largest(rows),
                Some((_, Some(id))) if rows.iter().any(|r| r.1 == Some(id)) => {
                    rows.iter().position(|r| r.1 == Some(id))
                }
                Some((pk, _)) => {
                    let diag = bbox(pk).map_or(Real::INFINITY, |b| b.0.max(1.0));
                    let near = rows
                        .iter()
                        .enumerate()
                        .filter_map(|(k, r)| {
                            let (mut s, mut n) = (0.0, 0usize);
                            for (a, b) in r.0.iter().zip(pk) {
                                if a.is_present() && b.is_present() {
                                    s += ((a.x - b.x).powi(2) + (a.y - b.y).powi(2)).sqrt();
                                    n += 1;
                                }
                            }
                            (n > 0).then(|| (k, s / n as Real))
                        })
                        .min_by(|a, b| a.1.total_cmp(&b.1));
                    match near {
                        Some((k, d)) if d < diag => Some(k),
                        _ => {
                            let l = largest(rows);
                            if l.is_some() && !rows.is_empty() {
                                notes.reacquired += 1;
                            }
                            l
                        }
                    }
                }
            },
        };
        if let Some(k) = pick {
            prev = Some((&rows[k].0, rows[k].1));
        }
        out.push(pick);
    }
    (out, notes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_numbers_from_both_naming_styles() {
        assert_eq!(frame_number(Path::new("cam01.0012.json")), Some(12));
        assert_eq!(
            frame_number(Path::new("walk_000000000107_keypoints.json")),
            Some(107)
        );
        assert_eq!(frame_number(Path::new("keypoints.json")), None);
    }

    #[test]
    fn skeleton_names_parse() {
        assert_eq!(Skeleton::parse("BODY_25B"), Some(Skeleton::Body25B));
        assert_eq!(Skeleton::parse("body-25"), Some(Skeleton::Body25));
        assert_eq!(Skeleton::parse("coco"), Some(Skeleton::Coco));
        assert_eq!(Skeleton::parse("halpe"), None);
    }
}
