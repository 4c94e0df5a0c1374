//! 2D keypoints as observations: keypoint sets (which keypoint is which landmark of the
//! figure: a joint centre, a model marker, a point on a link), keypoint trials (cameras
//! matched to keypoint tracks, frames aligned by number), the direct multi-view fit (no
//! triangulation) and the calibration of the landmark offsets. docs/keypoints.md.
//!
//! ```toml
//! [keypointset]
//! name = "openpose"
//!
//! [[keypoint]]
//! name = "RKnee"
//! joint = "knee_r"        # the joint's centre (its frame origin, on the parent link)
//! [[keypoint]]
//! name = "RHeel"
//! marker = "RHEE"         # a model marker
//! [[keypoint]]
//! name = "RBigToe"
//! link = "toes_r"         # a point on a link, offset in its frame (m)
//! offset = [0.06, 0.0, -0.02]
//! weight = 1.0            # relative weight (default 1)
//! ```

use std::path::Path;
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use super::camera::camera_in_world;
use super::markerset::MarkerMap;
use super::observation::{Camera, METRES_PER_PIXEL, Observation, ObservationKind, Projection};
use super::trial::{FrameSource, IkError, IkOptions, TrialSolution, solve_observations};
use crate::io::camera::CameraSet;
use crate::io::keypoints::{AlignedFrames, KeypointTrack, align};
use crate::io::{MarkerTrajectories, Warning};
use crate::math::{Iso3, Real, Vec3};
use crate::model::{Figure, Marker, MarkerId};

/// The built-in keypoint sets.
pub const BUILTIN_KEYPOINT_SETS: [&str; 1] = ["openpose"];

/// `[[keypoint]]` of a keypoint set file.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct KeypointEntry {
    /// The keypoint's name in the keypoint files.
    pub name: String,
    /// The centre of this joint.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joint: Option<String>,
    /// This model marker.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub marker: Option<String>,
    /// A point on this link, at `offset`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub link: Option<String>,
    /// The offset in the link frame (m), with `link`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub offset: Option<[Real; 3]>,
    /// Relative weight (default 1; finite and > 0).
    #[serde(default = "one")]
    pub weight: Real,
}

fn one() -> Real {
    1.0
}

/// `[keypointset]`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct KeypointSetHeader {
    /// Name.
    #[serde(default)]
    pub name: String,
    /// Free text.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub description: String,
}

/// A keypoint set file.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct KeypointSet {
    /// Header.
    #[serde(default)]
    pub keypointset: KeypointSetHeader,
    /// Entries.
    #[serde(default, rename = "keypoint")]
    pub keypoints: Vec<KeypointEntry>,
}

/// Why a keypoint set or trial was rejected.
#[derive(Debug, thiserror::Error)]
pub enum KeypointSetError {
    /// Unreadable file.
    #[error("{path}: cannot read the keypoint set: {source}")]
    Io {
        /// File.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// TOML or schema error.
    #[error("{path}: {message}")]
    Syntax {
        /// File.
        path: String,
        /// Message.
        message: String,
    },
    /// An entry that is not exactly one landmark with a valid weight.
    #[error("{path}: keypoint {name:?}: {message}")]
    Entry {
        /// File.
        path: String,
        /// Keypoint.
        name: String,
        /// What is wrong.
        message: String,
    },
    /// No keypoint of the set has its landmark in the model.
    #[error(
        "{path}: no keypoint of the set has its landmark in model {model:?} (absent: {absent})"
    )]
    NothingMaps {
        /// File.
        path: String,
        /// Model.
        model: String,
        /// The keypoints left out.
        absent: String,
    },
    /// A camera with no keypoints, or keypoints with no camera.
    #[error("{0}")]
    Cameras(String),
}

/// A landmark per keypoint, on a figure that carries them as markers (`kp:NAME`).
#[derive(Clone, Debug)]
pub struct Landmarks {
    /// The figure with the landmark markers appended.
    pub figure: Figure,
    /// Per mapped keypoint: its name, landmark marker and weight.
    pub keypoints: Vec<(String, MarkerId, Real)>,
    /// Keypoints of the set whose joint, marker or link the model lacks.
    pub absent: Vec<String>,
}

impl KeypointSet {
    /// A built-in set by name ([`BUILTIN_KEYPOINT_SETS`]).
    pub fn builtin(name: &str) -> Option<KeypointSet> {
        let text = match name {
            "openpose" => include_str!("../../datasets/keypointsets/openpose.toml"),
            _ => return None,
        };
        Some(
            Self::parse(text, &format!("<builtin keypoint set {name}>"))
                .expect("built-in set is valid"),
        )
    }

    /// Reads a keypoint set file.
    ///
    /// # Errors
    /// [`KeypointSetError`] naming the file and the keypoint.
    pub fn read(path: &Path) -> Result<KeypointSet, KeypointSetError> {
        let text = crate::limits::read_text_bounded(
            path,
            crate::limits::MAX_TOML_FILE_BYTES,
            "a keypoint set",
        )
        .map_err(|source| KeypointSetError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// Parses a keypoint set; `path` names it in messages.
    ///
    /// # Errors
    /// As [`read`](Self::read).
    pub fn parse(text: &str, path: &str) -> Result<KeypointSet, KeypointSetError> {
        let set: KeypointSet = toml::from_str(text).map_err(|e| KeypointSetError::Syntax {
            path: path.into(),
            message: crate::model::toml_error_message(text, &e),
        })?;
        let mut seen = std::collections::HashSet::new();
        for k in &set.keypoints {
            let err = |message: &str| KeypointSetError::Entry {
                path: path.into(),
                name: k.name.clone(),
                message: message.into(),
            };
            if !seen.insert(k.name.as_str()) {
                return Err(err("appears twice"));
            }
            let kinds = [k.joint.is_some(), k.marker.is_some(), k.link.is_some()]
                .iter()
                .filter(|b| **b)
                .count();
            if kinds != 1 {
                return Err(err("needs exactly one of joint, marker or link"));
            }
            if k.link.is_some() != k.offset.is_some() {
                return Err(err("offset goes with link (and link needs an offset)"));
            }
            if k.offset.is_some_and(|o| !o.iter().all(|v| v.is_finite())) {
                return Err(err("offset is not finite"));
            }
            if !(k.weight.is_finite() && k.weight > 0.0) {
                return Err(err("weight must be finite and > 0"));
            }
        }
        Ok(set)
    }

    /// The landmarks of this set on `fig`: a new figure with one marker `kp:NAME` per keypoint
    /// whose joint, marker or link `fig` has (the others are listed as absent).
    ///
    /// # Errors
    /// [`KeypointSetError::NothingMaps`] when no keypoint maps.
    pub fn landmarks(&self, fig: &Figure) -> Result<Landmarks, KeypointSetError> {
        let mut markers = Vec::new();
        let mut absent = Vec::new();
        for k in &self.keypoints {
            let place = if let Some(j) = &k.joint {
                fig.joint_id(j).ok().and_then(|l| {
                    let parent = fig.links()[l.index()].parent?;
                    Some((
                        parent,
                        fig.joints()[l.index()].parent_from_joint.translation.vector,
                    ))
                })
            } else if let Some(m) = &k.marker {
                fig.marker_id(m).ok().map(|id| {
                    let m = &fig.markers()[id.index()];
                    (m.link, m.offset)
                })
            } else {
                let link = k.link.as_deref().unwrap_or_default();
                fig.link_id(link)
                    .ok()
                    .map(|l| (l, Vec3::from(k.offset.unwrap_or_default())))
            };
            match place {
                Some((link, offset)) => markers.push((
                    k.name.clone(),
                    Marker {
                        name: format!("kp:{}", k.name),
                        link,
                        offset,
                        fixed: false,
                    },
                    k.weight,
                )),
                None => absent.push(k.name.clone()),
            }
        }
        if markers.is_empty() {
            return Err(KeypointSetError::NothingMaps {
                path: self.keypointset.name.clone(),
                model: fig.name().into(),
                absent: absent.join(", "),
            });
        }
        let base = fig.markers().len();
        let figure = fig
            .with_markers(markers.iter().map(|m| m.1.clone()).collect())
            .map_err(|e| KeypointSetError::Syntax {
                path: self.keypointset.name.clone(),
                message: e.to_string(),
            })?;
        Ok(Landmarks {
            figure,
            keypoints: markers
                .into_iter()
                .enumerate()
                .map(|(k, (n, _, w))| (n, MarkerId((base + k) as u32), w))
                .collect(),
            absent,
        })
    }
}

/// One camera of a keypoint trial: its name, projection (in the model's world) and track.
#[derive(Clone, Debug)]
pub struct KeypointView {
    /// The camera's name.
    pub name: String,
    /// The camera, in the model's world.
    pub camera: Arc<dyn Camera>,
    /// Its keypoints.
    pub track: KeypointTrack,
}

/// Keypoint tracks of several calibrated cameras, frames aligned by number.
#[derive(Clone, Debug)]
pub struct KeypointTrial {
    /// The cameras, in calibration order.
    pub views: Vec<KeypointView>,
    /// The union of the tracks' frames and each camera's rows.
    pub aligned: AlignedFrames,
    /// Frame rate (Hz): time = frame number / rate.
    pub rate_hz: Real,
    /// Keypoints with a lower confidence are left out (Pose2Sim's 0.3 by default).
    pub min_confidence: Real,
    /// How cameras and tracks were matched, and what was left out.
    pub notes: Vec<Warning>,
}

/// The default [`KeypointTrial::min_confidence`]: Pose2Sim's likelihood threshold.
pub const MIN_CONFIDENCE: Real = 0.3;

fn normalised(s: &str) -> String {
    s.chars()
        .filter(|c| c.is_ascii_alphanumeric())
        .collect::<String>()
        .to_ascii_lowercase()
}

fn first_number(s: &str) -> Option<u64> {
    let start = s.find(|c: char| c.is_ascii_digit())?;
    let end = s[start..]
        .find(|c: char| !c.is_ascii_digit())
        .map_or(s.len(), |e| start + e);
    s[start..end].parse().ok()
}

/// The name a track is matched by: its folder or file stem.
fn track_name(t: &KeypointTrack) -> String {
    Path::new(&t.source)
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| t.source.clone())
}

impl KeypointTrial {
    /// Matches tracks to cameras and aligns their frames. A track given as `(Some(camera),
    /// track)` goes to that camera; the others are matched by name: the camera whose name,
    /// letters and digits only, the track's folder or file name contains (`cam_01` ↔
    /// `cam01_json`), else the one with the same first number (`cam_1` ↔ `camera-1…csv`),
    /// else by order when there are as many tracks as cameras (with a note). Cameras without
    /// a track are left out with a note.
    ///
    /// # Errors
    /// [`KeypointSetError::Cameras`] for a track that matches no camera or two tracks on one.
    pub fn new(
        cameras: &CameraSet,
        world_from_lab: &Iso3,
        tracks: Vec<(Option<String>, KeypointTrack)>,
        rate_hz: Real,
    ) -> Result<KeypointTrial, KeypointSetError> {
        let mut notes = Vec::new();
        let names: Vec<&str> = cameras.cameras.iter().map(|c| c.name.as_str()).collect();
        let n_tracks = tracks.len();
        let mut assigned: Vec<Option<KeypointTrack>> = vec![None; names.len()];
        let mut unmatched = Vec::new();
        for (given, t) in tracks {
            let tn = track_name(&t);
            let pick = match &given {
                Some(g) => names
                    .iter()
                    .position(|n| n == g)
                    .ok_or_else(|| {
                        KeypointSetError::Cameras(format!(
                            "{}: no camera {g:?} in {} (cameras: {})",
                            t.source,
                            cameras.path,
                            names.join(", ")
                        ))
                    })?
                    .into(),
                None => {
                    let nt = normalised(&tn);
                    let by_name: Vec<usize> = (0..names.len())
                        .filter(|&c| {
                            let nc = normalised(names[c]);
                            !nc.is_empty() && nt.contains(&nc)
                        })
                        .collect();
                    let by_number: Vec<usize> = (0..names.len())
                        .filter(|&c| {
                            first_number(names[c]).is_some()
                                && first_number(names[c]) == first_number(&tn)
                        })
                        .collect();
                    if by_name.len() == 1 {
                        Some(by_name[0])
                    } else if by_number.len() == 1 {
                        Some(by_number[0])
                    } else {
                        None
                    }
                }
            };
            match pick {
                Some(c) if assigned[c].is_some() => {
                    return Err(KeypointSetError::Cameras(format!(
                        "{}: camera {:?} already has keypoints ({}); name the camera for each with CAMERA=PATH",
                        t.source,
                        names[c],
                        assigned[c]
                            .as_ref()
                            .map(|a| a.source.clone())
                            .unwrap_or_default()
                    )));
                }
                Some(c) => assigned[c] = Some(t),
                None => unmatched.push(t),
            }
        }
        if !unmatched.is_empty() {
            let free: Vec<usize> = (0..names.len())
                .filter(|&c| assigned[c].is_none())
                .collect();
            if unmatched.len() == n_tracks && n_tracks == names.len() {
                for (c, t) in free.into_iter().zip(unmatched) {
                    notes.push(Warning {
                        place: t.source.clone(),
                        message: format!(
                            "matched to camera {:?} by order (no name matches)",
                            names[c]
                        ),
                    });
                    assigned[c] = Some(t);
                }
            } else {
                return Err(KeypointSetError::Cameras(format!(
                    "{}: no camera of {} matches by name or number (cameras: {}); name it with CAMERA=PATH",
                    unmatched
                        .iter()
                        .map(|t| t.source.as_str())
                        .collect::<Vec<_>>()
                        .join(", "),
                    cameras.path,
                    names.join(", ")
                )));
            }
        }
        let mut views = Vec::new();
        for (c, t) in assigned.into_iter().enumerate() {
            match t {
                Some(track) => views.push(KeypointView {
                    name: names[c].to_string(),
                    camera: camera_in_world(&cameras.cameras[c], world_from_lab),
                    track,
                }),
                None => notes.push(Warning {
                    place: cameras.path.clone(),
                    message: format!("camera {:?} has no keypoints: left out", names[c]),
                }),
            }
        }
        if views.is_empty() {
            return Err(KeypointSetError::Cameras(
                "no keypoints for any camera".into(),
            ));
        }
        let tracks: Vec<KeypointTrack> = views.iter().map(|v| v.track.clone()).collect();
        let aligned = align(&tracks);
        Ok(KeypointTrial {
            views,
            aligned,
            rate_hz,
            min_confidence: MIN_CONFIDENCE,
            notes,
        })
    }

    /// Frames (the union over cameras).
    pub fn num_frames(&self) -> usize {
        self.aligned.frames.len()
    }

    /// The camera names.
    pub fn camera_names(&self) -> Vec<String> {
        self.views.iter().map(|v| v.name.clone()).collect()
    }

    /// One projection observation per camera and mapped keypoint the camera's track has, and
    /// for each its (camera, keypoint column); plus the mapped keypoints no track has.
    pub fn observations(
        &self,
        lm: &Landmarks,
    ) -> (Vec<Observation>, Vec<(usize, usize)>, Vec<String>) {
        let mut obs = Vec::new();
        let mut index = Vec::new();
        let mut unseen = Vec::new();
        for (name, marker, weight) in &lm.keypoints {
            let mut any = false;
            for (c, v) in self.views.iter().enumerate() {
                if let Some(k) = v.track.index_of(name) {
                    any = true;
                    obs.push(Observation {
                        marker: *marker,
                        kind: ObservationKind::Projection(Projection {
                            camera: v.camera.clone(),
                            view: c,
                            metres_per_pixel: METRES_PER_PIXEL,
                        }),
                        weight: *weight,
                        label: format!("{}/{name}", v.name),
                    });
                    index.push((c, k));
                }
            }
            if !any {
                unseen.push(name.clone());
            }
        }
        (obs, index, unseen)
    }
}

/// 3D markers to fit with the keypoints: trajectories (their samples taken at each keypoint
/// frame's time, the nearest within half a sample), the marker map and the lab transform.
#[derive(Clone, Copy, Debug)]
pub struct MixedMarkers<'a> {
    /// The markers.
    pub traj: &'a MarkerTrajectories,
    /// Which label is which model marker.
    pub map: &'a MarkerMap,
    /// The trajectories' lab into the model's world.
    pub world_from_lab: &'a Iso3,
}

struct Source<'a> {
    trial: &'a KeypointTrial,
    /// Per 2D observation: camera and keypoint column.
    index: Vec<(usize, usize)>,
    markers: Option<MixedMarkers<'a>>,
    n3: usize,
}

impl Source<'_> {
    fn sample(&self, traj: &MarkerTrajectories, f: usize) -> Option<usize> {
        let t = self.time(f);
        let first = *traj.time.first()?;
        let k = ((t - first) * traj.rate_hz).round();
        if k.is_nan() || k < 0.0 || k as usize >= traj.num_samples() {
            return None;
        }
        let k = k as usize;
        ((traj.time[k] - t).abs() <= 0.5 / traj.rate_hz + 1e-9).then_some(k)
    }
}

impl FrameSource for Source<'_> {
    fn num_frames(&self) -> usize {
        self.trial.num_frames()
    }
    fn time(&self, f: usize) -> Real {
        self.trial.aligned.frames[f] as Real / self.trial.rate_hz
    }
    fn file_frame(&self, f: usize) -> usize {
        self.trial.aligned.frames[f].max(0) as usize
    }
    fn target(&self, f: usize, i: usize) -> Option<(Vec3, Real)> {
        if i < self.n3 {
            let m = self.markers.as_ref()?;
            let k = self.sample(m.traj, f)?;
            return m
                .traj
                .get(k, m.map.pairs[i].point)
                .map(|x| ((m.world_from_lab * nalgebra::Point3::from(x)).coords, 1.0));
        }
        let (c, k) = self.index[i - self.n3];
        let row = self.trial.aligned.rows[c][f]?;
        let p = self.trial.views[c].track.get(row, k);
        (p.is_present() && p.confidence >= self.trial.min_confidence)
            .then(|| (Vec3::new(p.x, p.y, 0.0), p.confidence))
    }
}

/// The direct fit of a figure's landmarks to keypoints in calibrated cameras (no
/// triangulation), optionally with 3D markers in the same per-frame problem. Every frame of
/// `trial` in `frames` is solved; the solution's `cameras` are the trial's and its errors of
/// 2D observations are reprojection errors in pixels.
///
/// # Errors
/// As [`solve_observations`](super::solve_observations).
pub fn solve_keypoints(
    lm: &Landmarks,
    trial: &KeypointTrial,
    markers: Option<MixedMarkers<'_>>,
    frames: std::ops::Range<usize>,
    options: &IkOptions,
    progress: &mut dyn FnMut(usize),
) -> Result<TrialSolution, IkError> {
    let (obs2, index, _) = trial.observations(lm);
    let mut observations: Vec<Observation> = Vec::new();
    if let Some(m) = &markers {
        observations.extend(m.map.pairs.iter().map(|p| Observation {
            marker: p.marker,
            kind: ObservationKind::Position,
            weight: p.weight,
            label: p.label.clone(),
        }));
    }
    let n3 = observations.len();
    observations.extend(obs2);
    let source = Source {
        trial,
        index,
        markers,
        n3,
    };
    solve_observations(
        &lm.figure,
        observations,
        &trial.camera_names(),
        &source,
        frames,
        options,
        progress,
    )
}

/// Options of [`calibrate_landmarks`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LandmarkCalibration {
    /// Prior spread of a landmark's offset from its keypoint set's place (m): a shift of this
    /// much costs as much as one pixel in every observation of the landmark.
    pub prior_sd: Real,
    /// Gauss–Newton iterations per landmark.
    pub iterations: usize,
    /// Rounds of [`solve_keypoints_calibrated`]: calibrate, then solve again (0: the plain
    /// fit).
    pub rounds: usize,
}

impl Default for LandmarkCalibration {
    fn default() -> Self {
        LandmarkCalibration {
            prior_sd: 0.05,
            iterations: 5,
            rounds: 2,
        }
    }
}

/// Calibrates the landmark offsets to a solved trial: with the solved poses held, each
/// landmark's offset in its link frame is moved to minimise its robust reprojection error
/// over every frame and camera (iteratively reweighted Gauss–Newton on 3 parameters, with a
/// Gaussian prior towards the keypoint set's place), so that the detector's idea of a joint
/// centre and the model's need not agree. Returns the landmarks with the new offsets and each
/// keypoint's shift (m, link frame). Solve again with them to refit the poses.
pub fn calibrate_landmarks(
    lm: &Landmarks,
    trial: &KeypointTrial,
    sol: &TrialSolution,
    loss: anatomik_solvers::Loss,
    options: &LandmarkCalibration,
) -> Landmarks {
    let fig = &lm.figure;
    let mut data = fig.data();
    // World poses of the landmarks' links, per solved frame.
    let links: Vec<crate::model::LinkId> = lm
        .keypoints
        .iter()
        .map(|k| fig.markers()[k.1.index()].link)
        .collect();
    let mut poses: Vec<(usize, Vec<Iso3>)> = Vec::new();
    for (f, q) in sol.q.iter().enumerate() {
        if q.iter().all(|v| v.is_finite()) {
            crate::kinematics::forward_kinematics(fig, &mut data, q);
            poses.push((f, links.iter().map(|l| data.world_from_link(*l)).collect()));
        }
    }
    let mut figure = fig.clone();
    let prior = 1.0 / (options.prior_sd * options.prior_sd);
    for (k, (name, marker, _)) in lm.keypoints.iter().enumerate() {
        let nominal = fig.markers()[marker.index()].offset;
        let mut offset = nominal;
        // The (camera, keypoint column) of this keypoint in each view.
        let cols: Vec<(usize, usize)> = trial
            .views
            .iter()
            .enumerate()
            .filter_map(|(c, v)| v.track.index_of(name).map(|i| (c, i)))
            .collect();
        for _ in 0..options.iterations {
            let mut h = nalgebra::Matrix3::<Real>::zeros();
            let mut g = Vec3::zeros();
            let mut n = 0usize;
            for (f, pose) in &poses {
                let x = pose[k] * nalgebra::Point3::from(offset);
                let r = pose[k].rotation.to_rotation_matrix();
                for &(c, col) in &cols {
                    let Some(row) = trial.aligned.rows[c][*f] else {
                        continue;
                    };
                    let p = trial.views[c].track.get(row, col);
                    if !(p.is_present() && p.confidence >= trial.min_confidence) {
                        continue;
                    }
                    let Some((uv, jp)) = trial.views[c].camera.project(&x.coords) else {
                        continue;
                    };
                    let e = nalgebra::Vector2::new(uv.x - p.x, uv.y - p.y);
                    let w = p.confidence * loss.evaluate(e.norm_squared()).1;
                    let j = jp * r.matrix();
                    h += j.transpose() * j * w;
                    g += j.transpose() * e * w;
                    n += 1;
                }
            }
            if n == 0 {
                break;
            }
            let reg = prior * n as Real;
            h += nalgebra::Matrix3::identity() * reg;
            g += (offset - nominal) * reg;
            let Some(step) = h.cholesky().map(|c| c.solve(&g)) else {
                break;
            };
            offset -= step;
            if step.norm() < 1e-7 {
                break;
            }
        }
        figure.markers[marker.index()].offset = offset;
    }
    // The markers re-expressed on their moving links (issue #15's folding).
    figure.fold();
    Landmarks {
        figure,
        keypoints: lm.keypoints.clone(),
        absent: lm.absent.clone(),
    }
}

/// [`solve_keypoints`], then `calibration.rounds` times [`calibrate_landmarks`] and a new solve
/// with the calibrated landmarks (0 rounds: the plain fit). Returns the landmarks used last.
///
/// # Errors
/// As [`solve_keypoints`].
pub fn solve_keypoints_calibrated(
    lm: &Landmarks,
    trial: &KeypointTrial,
    markers: Option<MixedMarkers<'_>>,
    frames: std::ops::Range<usize>,
    options: &IkOptions,
    calibration: &LandmarkCalibration,
    progress: &mut dyn FnMut(usize),
) -> Result<(Landmarks, TrialSolution), IkError> {
    let mut lm = lm.clone();
    let mut sol = solve_keypoints(&lm, trial, markers, frames.clone(), options, progress)?;
    let seconds = sol.seconds;
    let mut total = seconds;
    for _ in 0..calibration.rounds {
        lm = calibrate_landmarks(&lm, trial, &sol, options.projection_loss, calibration);
        sol = solve_keypoints(&lm, trial, markers, frames.clone(), options, progress)?;
        total += sol.seconds;
    }
    sol.seconds = total;
    Ok((lm, sol))
}

/// How [`synthetic_keypoints`] degrades the projections.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SyntheticKeypoints {
    /// Gaussian pixel noise, per coordinate (px).
    pub noise_px: Real,
    /// Fraction of the points left out at random.
    pub drop: Real,
    /// `(camera, fraction)`: in that camera, every point of this fraction of the frames is
    /// moved by 50 px in a random direction.
    pub outliers: Option<(usize, Real)>,
    /// Image width and height (px): points outside are not detected.
    pub image: [Real; 2],
    /// Frame rate (Hz).
    pub rate_hz: Real,
    /// Random seed.
    pub seed: u64,
}

/// A keypoint trial made by projecting the landmarks of `lm` at the configurations `q` (one
/// per frame) into `cameras` (world-frame cameras, named `cam0`, `cam1`, …), with the
/// degradations of `opts`; confidence 0.9 everywhere.
pub fn synthetic_keypoints(
    lm: &Landmarks,
    q: &[Vec<Real>],
    cameras: &[crate::io::camera::OpenCvCamera],
    opts: &SyntheticKeypoints,
) -> KeypointTrial {
    use rand::{RngExt, SeedableRng};
    use rand_distr::Distribution;
    let fig = &lm.figure;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(opts.seed);
    let normal = rand_distr::Normal::new(0.0, opts.noise_px.max(0.0)).expect("finite noise");
    let mut data = fig.data();
    let names: Vec<String> = lm.keypoints.iter().map(|k| k.0.clone()).collect();
    let mut tracks: Vec<KeypointTrack> = (0..cameras.len())
        .map(|c| KeypointTrack {
            source: format!("cam{c}"),
            format: crate::io::keypoints::KeypointFormat::Csv,
            skeleton: String::new(),
            names: names.clone(),
            frames: (0..q.len() as i64).collect(),
            points: Vec::with_capacity(q.len() * names.len()),
            warnings: Vec::new(),
        })
        .collect();
    for qf in q {
        crate::kinematics::forward_kinematics(fig, &mut data, qf);
        for (c, cam) in cameras.iter().enumerate() {
            let bad = opts
                .outliers
                .is_some_and(|(oc, frac)| oc == c && rng.random::<Real>() < frac);
            for (_, m, _) in &lm.keypoints {
                let p = match cam.project(&data.marker(*m)) {
                    Some((uv, _))
                        if (0.0..opts.image[0]).contains(&uv.x)
                            && (0.0..opts.image[1]).contains(&uv.y)
                            && rng.random::<Real>() >= opts.drop =>
                    {
                        let mut x = uv.x + normal.sample(&mut rng);
                        let mut y = uv.y + normal.sample(&mut rng);
                        if bad {
                            let a = rng.random::<Real>() * std::f64::consts::TAU;
                            x += 50.0 * a.cos();
                            y += 50.0 * a.sin();
                        }
                        crate::io::keypoints::Keypoint {
                            x,
                            y,
                            confidence: 0.9,
                        }
                    }
                    _ => crate::io::keypoints::Keypoint::MISSING,
                };
                tracks[c].points.push(p);
            }
        }
    }
    let aligned = align(&tracks);
    KeypointTrial {
        views: tracks
            .into_iter()
            .zip(cameras)
            .enumerate()
            .map(|(c, (track, cam))| KeypointView {
                name: format!("cam{c}"),
                camera: Arc::new(cam.clone()),
                track,
            })
            .collect(),
        aligned,
        rate_hz: opts.rate_hz,
        min_confidence: MIN_CONFIDENCE,
        notes: Vec::new(),
    }
}

/// The four-camera rig of the synthetic round trip and the benchmark: cameras 3.5–3.6 m from
/// the middle of one synthetic gait cycle (world X from 0 to 1.4 m), at the focal length and
/// distances of the Pose2Sim demo rig (1 700 px; it has 1 680 px at 2.9–4.4 m), 1920 × 1080
/// images; two with radial–tangential lenses, one fisheye, one distortion-free.
pub fn synthetic_rig() -> Vec<crate::io::camera::OpenCvCamera> {
    use crate::io::camera::{LensDistortion, OpenCvCamera};
    let c = Vec3::new(0.7, 0.8, 0.0);
    let lens = LensDistortion::RadialTangential {
        k1: -0.05,
        k2: 0.12,
        p1: 0.0005,
        p2: -0.0004,
        k3: 0.0,
    };
    let cam = |centre: Vec3, d: LensDistortion| OpenCvCamera {
        distortion: d,
        ..OpenCvCamera::look_at(centre, c, Vec3::y(), 1700.0, 959.5, 539.5)
    };
    vec![
        cam(Vec3::new(0.7, 1.2, 3.5), lens),
        cam(Vec3::new(1.2, 1.5, -3.5), lens),
        cam(Vec3::new(3.7, 1.3, 2.0), LensDistortion::None),
        cam(
            Vec3::new(-2.0, 1.1, -2.2),
            LensDistortion::Fisheye {
                k1: 0.01,
                k2: -0.002,
                k3: 0.0,
                k4: 0.0,
            },
        ),
    ]
}
