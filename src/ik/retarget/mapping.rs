//! Skeleton mappings: which BVH joint (or End Site) is which landmark of the figure.
//!
//! ```toml
//! [mapping]
//! name = "cmu"
//! description = "CMU (MotionBuilder-friendly conversions)"
//!
//! [[landmark]]
//! name = "knee_l"        # the figure landmark: a joint centre, a model marker or a [[point]]
//! bvh = "LeftLeg"        # the BVH joint (exact name, or the name after a namespace ':')
//!
//! [[landmark]]
//! name = "toe_tip_l"
//! bvh = "LeftToeBase"
//! end_site = true        # the joint's End Site rather than the joint
//! direction_from = ["mtp_l"]   # a segment direction: only the direction counts (see below)
//! optional = true        # not needed to detect the mapping
//!
//! [[point]]              # a figure point the model may lack (used when no joint or marker has the name)
//! name = "toe_tip_l"
//! link = "toes_l"
//! offset = [0.06, 0.0, 0.0]    # metres, in the link frame of the unscaled model
//! ```
//!
//! A landmark is a **joint centre** when the figure has a joint of that name (the origin of
//! the joint's frame, fixed in its parent link: `knee_l` sits on the femur), else a **model
//! marker** of that name, else a mapping **point**. A landmark the figure has none of is
//! skipped with a note, so that a mapping can name landmarks (arms, head) that only some
//! figures have: adding them is data.
//!
//! A **segment direction** (`direction_from`) places its target on the ray from the mean of the
//! `from` landmarks' BVH points through its own BVH point, at the figure's own distance: the
//! skeleton's direction is kept, its length is not (the lumbar joint's height above the hips,
//! the toes' length differ between rigs).
//!
//! Entries with the same `name` are alternatives: the first one whose joint exists (and whose
//! End Site is not at its joint) is used.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::io::bvh::Skeleton;
use crate::math::Real;

/// A mapping file as written.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MappingFile {
    /// Header.
    pub mapping: MappingHeader,
    /// Landmarks.
    #[serde(default, rename = "landmark")]
    pub landmarks: Vec<LandmarkEntry>,
    /// Figure points a model may lack.
    #[serde(default, rename = "point", skip_serializing_if = "Vec::is_empty")]
    pub points: Vec<PointEntry>,
}

/// `[mapping]`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct MappingHeader {
    /// Name.
    pub name: String,
    /// Free text.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub description: String,
}

/// `[[landmark]]`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LandmarkEntry {
    /// The figure landmark.
    pub name: String,
    /// The BVH joint.
    pub bvh: String,
    /// Use the joint's End Site (its first) instead of the joint.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub end_site: bool,
    /// A segment direction from the mean of these landmarks (names of other entries).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub direction_from: Vec<String>,
    /// Relative weight (default 1; finite and > 0).
    #[serde(default = "one")]
    pub weight: Real,
    /// Not needed for the mapping to apply (auto-detection).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub optional: bool,
}

fn one() -> Real {
    1.0
}

/// `[[point]]`: a point fixed in a link of the figure (metres, unscaled model).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PointEntry {
    /// The landmark name it provides.
    pub name: String,
    /// The link.
    pub link: String,
    /// Position in the link frame (m).
    pub offset: [Real; 3],
}

/// Why a mapping was rejected or does not apply.
#[derive(Debug, thiserror::Error)]
pub enum MappingError {
    /// Unreadable file.
    #[error("{path}: cannot read the mapping: {source}")]
    Io {
        /// File.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// TOML error (with line and column).
    #[error("{path}: {message}")]
    Syntax {
        /// File.
        path: String,
        /// Message.
        message: String,
    },
    /// An invalid entry.
    #[error("{path}: landmark {landmark:?}: {reason}")]
    Invalid {
        /// File.
        path: String,
        /// The landmark.
        landmark: String,
        /// What is wrong.
        reason: String,
    },
    /// Required BVH joints are missing.
    #[error(
        "mapping {mapping:?} does not fit this skeleton: it has no joint {missing} (the skeleton's joints: {joints})"
    )]
    DoesNotFit {
        /// The mapping.
        mapping: String,
        /// The missing joints, listed.
        missing: String,
        /// The skeleton's joint names (shortened).
        joints: String,
    },
    /// No built-in mapping fits.
    #[error(
        "no built-in skeleton mapping fits this skeleton ({best}); give one with --mapping (docs/retarget.md § Mapping files). Its joints: {joints}"
    )]
    NoneFits {
        /// How close the best came.
        best: String,
        /// The skeleton's joint names (shortened).
        joints: String,
    },
}

/// A validated mapping.
#[derive(Clone, Debug, PartialEq)]
pub struct SkeletonMapping {
    /// Name.
    pub name: String,
    /// Description.
    pub description: String,
    /// Landmark entries, in file order.
    pub landmarks: Vec<LandmarkEntry>,
    /// Points.
    pub points: Vec<PointEntry>,
}

/// The built-in mappings, in detection order (`datasets/mappings/`).
pub const BUILTIN_MAPPINGS: [&str; 6] =
    ["cmu", "cmu-max", "bandai", "lafan1", "games105", "mixamo"];

fn builtin_text(name: &str) -> Option<&'static str> {
    Some(match name {
        "cmu" => include_str!("../../../datasets/mappings/cmu.toml"),
        "cmu-max" => include_str!("../../../datasets/mappings/cmu-max.toml"),
        "bandai" => include_str!("../../../datasets/mappings/bandai.toml"),
        "lafan1" => include_str!("../../../datasets/mappings/lafan1.toml"),
        "games105" => include_str!("../../../datasets/mappings/games105.toml"),
        "mixamo" => include_str!("../../../datasets/mappings/mixamo.toml"),
        _ => return None,
    })
}

/// A BVH point: a joint or an End Site (index into [`Skeleton::end_sites`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BvhPoint {
    /// A joint.
    Joint(usize),
    /// An End Site.
    EndSite(usize),
}

/// One landmark of a mapping resolved against a skeleton.
#[derive(Clone, Debug, PartialEq)]
pub struct ResolvedLandmark {
    /// The figure landmark.
    pub name: String,
    /// The BVH point.
    pub point: BvhPoint,
    /// A segment direction from the mean of these landmarks (indices into the resolved list).
    pub direction_from: Vec<usize>,
    /// Weight.
    pub weight: Real,
}

/// A mapping resolved against a skeleton: the landmarks it can observe.
#[derive(Clone, Debug, PartialEq)]
pub struct ResolvedMapping {
    /// The mapping's name.
    pub mapping: String,
    /// Landmarks, each name once.
    pub landmarks: Vec<ResolvedLandmark>,
    /// The mapping's points.
    pub points: Vec<PointEntry>,
    /// What was left out, and why.
    pub notes: Vec<String>,
}

impl SkeletonMapping {
    /// Parses a mapping; `path` is used in messages.
    ///
    /// # Errors
    /// [`MappingError::Syntax`]; [`MappingError::Invalid`] for a weight that is not finite and
    /// positive, a `direction_from` naming no other landmark or itself.
    pub fn parse(text: &str, path: &str) -> Result<SkeletonMapping, MappingError> {
        let f: MappingFile = toml::from_str(text).map_err(|e| MappingError::Syntax {
            path: path.into(),
            message: crate::model::toml_error_message(text, &e),
        })?;
        let invalid = |l: &LandmarkEntry, reason: String| MappingError::Invalid {
            path: path.into(),
            landmark: l.name.clone(),
            reason,
        };
        for l in &f.landmarks {
            if !(l.weight.is_finite() && l.weight > 0.0) {
                return Err(invalid(
                    l,
                    format!("weight {} must be finite and > 0", l.weight),
                ));
            }
            for d in &l.direction_from {
                if d == &l.name {
                    return Err(invalid(
                        l,
                        "direction_from names the landmark itself".into(),
                    ));
                }
                if !f.landmarks.iter().any(|o| &o.name == d) {
                    return Err(invalid(
                        l,
                        format!("direction_from names {d:?}, which no [[landmark]] is"),
                    ));
                }
            }
        }
        Ok(SkeletonMapping {
            name: f.mapping.name,
            description: f.mapping.description,
            landmarks: f.landmarks,
            points: f.points,
        })
    }

    /// Reads a mapping file.
    ///
    /// # Errors
    /// [`MappingError`].
    pub fn read(path: &Path) -> Result<SkeletonMapping, MappingError> {
        let p = path.display().to_string();
        let text = crate::limits::read_text_bounded(
            path,
            crate::limits::MAX_TOML_FILE_BYTES,
            "a skeleton mapping",
        )
        .map_err(|source| MappingError::Io {
            path: p.clone(),
            source,
        })?;
        SkeletonMapping::parse(&text, &p)
    }

    /// A built-in mapping by name ([`BUILTIN_MAPPINGS`]).
    ///
    /// ```
    /// let m = anatomik::ik::SkeletonMapping::builtin("lafan1").unwrap();
    /// assert!(m.landmarks.iter().any(|l| l.name == "knee_l" && l.bvh == "LeftLeg"));
    /// ```
    pub fn builtin(name: &str) -> Option<SkeletonMapping> {
        let text = builtin_text(name)?;
        Some(
            SkeletonMapping::parse(text, &format!("<builtin mapping {name}>"))
                .expect("the built-in mappings are valid"),
        )
    }

    /// The BVH joints of the required (non-optional) entries that the skeleton lacks, one per
    /// landmark with no alternative present.
    fn missing(&self, skel: &Skeleton) -> Vec<String> {
        let mut missing = Vec::new();
        let mut names: Vec<&str> = Vec::new();
        for l in &self.landmarks {
            if !names.contains(&l.name.as_str()) {
                names.push(&l.name);
            }
        }
        for n in names {
            let alts: Vec<&LandmarkEntry> = self.landmarks.iter().filter(|l| l.name == n).collect();
            if alts.iter().all(|l| l.optional) {
                continue;
            }
            if !alts.iter().any(|l| skel.joint_index(&l.bvh).is_some()) {
                missing.push(alts[0].bvh.clone());
            }
        }
        missing
    }

    /// Resolves the mapping against a skeleton: each landmark's BVH point, alternatives
    /// decided, End Sites at their joint dropped, segment directions linked.
    ///
    /// # Errors
    /// [`MappingError::DoesNotFit`] when a required joint is missing.
    pub fn resolve(&self, skel: &Skeleton) -> Result<ResolvedMapping, MappingError> {
        let missing = self.missing(skel);
        if !missing.is_empty() {
            return Err(MappingError::DoesNotFit {
                mapping: self.name.clone(),
                missing: missing.join(", "),
                joints: joint_list(skel),
            });
        }
        let mut out: Vec<ResolvedLandmark> = Vec::new();
        let mut from_names: Vec<Vec<String>> = Vec::new();
        let mut notes = Vec::new();
        let mut seen: Vec<&str> = Vec::new();
        for l in &self.landmarks {
            if seen.contains(&l.name.as_str()) {
                continue;
            }
            let mut chosen = None;
            let mut why = Vec::new();
            for alt in self.landmarks.iter().filter(|a| a.name == l.name) {
                let Some(j) = skel.joint_index(&alt.bvh) else {
                    why.push(format!("no joint {:?}", alt.bvh));
                    continue;
                };
                if !alt.end_site {
                    chosen = Some((alt, BvhPoint::Joint(j)));
                    break;
                }
                match skel.end_sites.iter().position(|e| e.parent == j) {
                    Some(e) if skel.end_sites[e].offset.norm() > 1e-9 => {
                        chosen = Some((alt, BvhPoint::EndSite(e)));
                        break;
                    }
                    Some(_) => why.push(format!("the End Site of {:?} is at its joint", alt.bvh)),
                    None => why.push(format!("joint {:?} has no End Site", alt.bvh)),
                }
            }
            seen.push(&l.name);
            match chosen {
                Some((alt, point)) => {
                    out.push(ResolvedLandmark {
                        name: l.name.clone(),
                        point,
                        direction_from: Vec::new(),
                        weight: alt.weight,
                    });
                    from_names.push(alt.direction_from.clone());
                }
                None => notes.push(format!(
                    "landmark {:?} left out: {}",
                    l.name,
                    why.join("; ")
                )),
            }
        }
        // Link the segment directions; a direction whose base is gone goes too.
        let mut keep = vec![true; out.len()];
        for (i, names) in from_names.iter().enumerate() {
            let mut idx = Vec::new();
            for n in names {
                match out.iter().position(|o| &o.name == n) {
                    Some(k) => idx.push(k),
                    None => {
                        keep[i] = false;
                        notes.push(format!(
                            "landmark {:?} left out: its direction starts at {n:?}, which is left out",
                            out[i].name
                        ));
                    }
                }
            }
            out[i].direction_from = idx;
        }
        let mut remap = vec![usize::MAX; out.len()];
        let mut kept = Vec::new();
        for (i, o) in out.into_iter().enumerate() {
            if keep[i] {
                remap[i] = kept.len();
                kept.push(o);
            }
        }
        for o in &mut kept {
            for d in &mut o.direction_from {
                *d = remap[*d];
            }
        }
        Ok(ResolvedMapping {
            mapping: self.name.clone(),
            landmarks: kept,
            points: self.points.clone(),
            notes,
        })
    }

    /// How many of its entries the skeleton has (alternatives counted once), when it fits.
    fn score(&self, skel: &Skeleton) -> Option<usize> {
        if !self.missing(skel).is_empty() {
            return None;
        }
        let mut names: Vec<&str> = Vec::new();
        for l in &self.landmarks {
            if skel.joint_index(&l.bvh).is_some() && !names.contains(&l.name.as_str()) {
                names.push(&l.name);
            }
        }
        Some(names.len())
    }
}

/// The joint names of a skeleton for messages (the first 40).
fn joint_list(skel: &Skeleton) -> String {
    let names: Vec<&str> = skel.joints.iter().map(|j| j.name.as_str()).collect();
    if names.len() <= 40 {
        names.join(", ")
    } else {
        format!("{}, and {} more", names[..40].join(", "), names.len() - 40)
    }
}

/// The built-in mapping that fits a skeleton best: among those whose required joints are all
/// present, the one that observes the most landmarks; ties go to the earlier in
/// [`BUILTIN_MAPPINGS`].
///
/// # Errors
/// [`MappingError::NoneFits`], saying which mapping came closest and what it lacks.
pub fn detect_mapping(skel: &Skeleton) -> Result<SkeletonMapping, MappingError> {
    let mut best: Option<(usize, SkeletonMapping)> = None;
    let mut closest: Option<(usize, String, Vec<String>)> = None;
    for name in BUILTIN_MAPPINGS {
        let m = SkeletonMapping::builtin(name).expect("built-in");
        match m.score(skel) {
            Some(s) => {
                if best.as_ref().is_none_or(|(b, _)| s > *b) {
                    best = Some((s, m));
                }
            }
            None => {
                let miss = m.missing(skel);
                if closest.as_ref().is_none_or(|(n, _, _)| miss.len() < *n) {
                    closest = Some((miss.len(), m.name.clone(), miss));
                }
            }
        }
    }
    match best {
        Some((_, m)) => Ok(m),
        None => Err(MappingError::NoneFits {
            best: closest.map_or_else(
                || "no mapping".into(),
                |(_, n, miss)| format!("the closest, {n:?}, lacks {}", miss.join(", ")),
            ),
            joints: joint_list(skel),
        }),
    }
}
