//! Retargeting a BVH motion onto a figure: virtual markers at the figure's landmarks, the
//! figure's segment lengths calibrated to the skeleton, the same per-frame IK as for markers.
//!
//! The method (docs/retarget.md):
//!
//! 1. The skeleton's unit and up axis are guessed from its legs ([`guess_skeleton`]) unless
//!    given; every joint and End Site becomes a trajectory in metres
//!    ([`Bvh::joint_trajectories`]).
//! 2. A [`SkeletonMapping`] (detected among the built-in ones, or given) says which BVH point
//!    is which figure landmark: joint centres (`knee_l`: the origin of the figure's knee frame,
//!    on the femur), model markers, or mapping points; segment directions keep only the
//!    skeleton's direction (the lumbar joint above the hips, the toes).
//! 3. [`retarget_figure`] adds a virtual marker at each landmark and, with calibration on,
//!    scales each link so that the figure's distance between the landmarks at its two ends is
//!    the skeleton's (the median over the frames): the femur from hip to knee, the tibia from
//!    knee to ankle, talus and calcaneus together from ankle to MTP, the pelvis from hip to
//!    hip; a link with no landmark below it takes its parent's scale. The scaling itself is
//!    [`scale_model`](crate::ik::scale_model), calibration's.
//! 4. [`landmark_trajectories`] gives the targets, and [`solve_trial`] solves every frame with
//!    the same bounded Levenberg–Marquardt as marker IK; landmark residuals are reported as
//!    marker residuals.
//! 5. [`figure_bvh`] writes the solved figure back as BVH.

mod export;
mod mapping;

pub use export::{FigureBvhOptions, figure_bvh, joint_translates};
pub use mapping::{
    BUILTIN_MAPPINGS, BvhPoint, LandmarkEntry, MappingError, MappingFile, MappingHeader,
    PointEntry, ResolvedLandmark, ResolvedMapping, SkeletonMapping, detect_mapping,
};

use std::collections::HashMap;

use serde::Serialize;

use super::lab::{LabToWorld, lab_to_world};
use super::markerset::{MappedMarker, MarkerMap};
use super::trial::{IkError, IkOptions, TrialSolution, solve_trial};
use crate::io::bvh::{Bvh, SignedAxis, SkeletonGuess, guess_skeleton};
use crate::io::{LengthUnit, MarkerTrajectories, PointKind, UnitSource};
use crate::kinematics::forward_kinematics;
use crate::math::{Real, Vec3};
use crate::model::{Figure, FileLength, MarkerId, MarkerSection, ModelError, ModelFile};

/// Options of [`retarget`].
#[derive(Clone, Debug)]
pub struct RetargetOptions {
    /// Scale the figure's segments to the skeleton first (default true).
    pub calibrate: bool,
    /// The file's length unit; `None`: guessed from the legs.
    pub units: Option<LengthUnit>,
    /// The file's up axis; `None`: guessed from the legs.
    pub up: Option<SignedAxis>,
    /// The IK options.
    pub ik: IkOptions,
}

impl Default for RetargetOptions {
    fn default() -> Self {
        RetargetOptions {
            calibrate: true,
            units: None,
            up: None,
            ik: IkOptions::default(),
        }
    }
}

/// Why a retarget failed.
#[derive(Debug, thiserror::Error)]
pub enum RetargetError {
    /// The mapping does not fit or is invalid.
    #[error(transparent)]
    Mapping(#[from] MappingError),
    /// The model is invalid (or became so after scaling).
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The IK failed.
    #[error(transparent)]
    Ik(#[from] IkError),
    /// The file has no frames.
    #[error("the BVH file has no frames to retarget")]
    NoFrames,
    /// Too few landmarks for the figure.
    #[error(
        "only {found} of the mapping's landmarks are on the figure ({names}); a pose needs at least 3"
    )]
    TooFewLandmarks {
        /// How many.
        found: usize,
        /// Which.
        names: String,
    },
}

/// The skeleton side of a retarget, figure-independent: the unit and up axis, every joint's
/// trajectory in metres, the mapping resolved against the skeleton.
#[derive(Clone, Debug)]
pub struct SkeletonLandmarks {
    /// The guesses (and their basis).
    pub guess: SkeletonGuess,
    /// The unit applied.
    pub units: UnitSource,
    /// The up axis applied.
    pub up: SignedAxis,
    /// Whether the up axis was given rather than guessed.
    pub up_given: bool,
    /// Every joint, then every End Site ([`Bvh::joint_trajectories`]).
    pub joints: MarkerTrajectories,
    /// Number of joints (the End Sites follow them in `joints`).
    pub num_joints: usize,
    /// The mapping, resolved.
    pub mapping: ResolvedMapping,
}

impl SkeletonLandmarks {
    /// Guesses (or takes) the unit and up axis, converts the joints to metres and resolves
    /// the mapping.
    ///
    /// # Errors
    /// [`RetargetError::NoFrames`], [`RetargetError::Mapping`].
    pub fn new(
        bvh: &Bvh,
        mapping: &SkeletonMapping,
        units: Option<LengthUnit>,
        up: Option<SignedAxis>,
    ) -> Result<SkeletonLandmarks, RetargetError> {
        if bvh.num_frames() == 0 {
            return Err(RetargetError::NoFrames);
        }
        let guess = guess_skeleton(bvh);
        let units = crate::io::bvh::unit_source(&guess, units);
        let up_given = up.is_some();
        let up = up.unwrap_or(guess.up);
        let joints = bvh.joint_trajectories(units, up);
        let mapping = mapping.resolve(&bvh.skeleton)?;
        Ok(SkeletonLandmarks {
            guess,
            units,
            up,
            up_given,
            joints,
            num_joints: bvh.skeleton.joints.len(),
            mapping,
        })
    }

    /// The trajectory index of a BVH point.
    fn index(&self, p: BvhPoint) -> usize {
        match p {
            BvhPoint::Joint(j) => j,
            BvhPoint::EndSite(e) => self.num_joints + e,
        }
    }

    /// The median over the frames of the distance between two BVH points (m).
    fn median_distance(&self, a: BvhPoint, b: BvhPoint) -> Real {
        let (ia, ib) = (self.index(a), self.index(b));
        let n = self.joints.num_samples();
        let step = n.div_ceil(400).max(1);
        let mut d: Vec<Real> = (0..n)
            .step_by(step)
            .filter_map(|f| Some((self.joints.get(f, ia)? - self.joints.get(f, ib)?).norm()))
            .collect();
        if d.is_empty() {
            return Real::NAN;
        }
        d.sort_by(|x, y| x.total_cmp(y));
        d[d.len() / 2]
    }
}

/// One link's scale in a retarget calibration.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RetargetScale {
    /// The link.
    pub link: String,
    /// The factor applied.
    pub scale: Real,
    /// The landmarks whose distance set it (`hip_l → knee_l`), or where it came from
    /// (`parent pelvis`).
    pub from: String,
    /// The skeleton's distance (m), when landmarks set it.
    pub skeleton_m: Option<Real>,
    /// The unscaled figure's distance (m).
    pub figure_m: Option<Real>,
}

/// Where a landmark sits on the figure.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LandmarkSite {
    /// At the origin of this joint's frame, in its parent link.
    JointCentre(String),
    /// This model marker.
    Marker(String),
    /// A mapping point.
    Point,
}

/// The figure side of a retarget: the model with its landmarks as markers, scaled to the
/// skeleton.
#[derive(Clone, Debug)]
pub struct RetargetFigure {
    /// The model file (scaled when calibrated; its markers are the landmarks only).
    pub model: ModelFile,
    /// The built figure.
    pub figure: Figure,
    /// Per resolved landmark: its marker on the figure, `None` when the figure lacks it.
    pub markers: Vec<Option<MarkerId>>,
    /// Per resolved landmark: where it sits.
    pub sites: Vec<Option<LandmarkSite>>,
    /// Per resolved landmark: the figure's length of a segment direction (m; 0 for a
    /// position landmark).
    pub direction_lengths: Vec<Real>,
    /// The scale of every link (empty without calibration).
    pub scales: Vec<RetargetScale>,
    /// What was left out or looks wrong.
    pub notes: Vec<String>,
}

/// Where landmark `name` sits on the model: a joint centre (link, offset in file units), a
/// model marker, or a mapping point.
fn site_of(
    file: &ModelFile,
    name: &str,
    points: &[PointEntry],
    per_metre: Real,
) -> Option<(String, [Real; 3], LandmarkSite)> {
    if let Some(l) = file.links.iter().find(|l| l.joint.name == name) {
        let parent = l.parent.clone()?;
        let t = l.joint.frame.translation.unwrap_or([0.0; 3]);
        return Some((parent, t, LandmarkSite::JointCentre(name.into())));
    }
    if let Some(m) = file.markers.iter().find(|m| m.name == name) {
        return Some((m.link.clone(), m.offset, LandmarkSite::Marker(name.into())));
    }
    let p = points.iter().find(|p| p.name == name)?;
    if !file.links.iter().any(|l| l.name == p.link) {
        return None;
    }
    Some((
        p.link.clone(),
        p.offset.map(|v| v * per_metre),
        LandmarkSite::Point,
    ))
}

/// The figure with virtual markers at the mapped landmarks, its segments scaled to the
/// skeleton when `calibrate` is set (see the module docs). `source` names the model in
/// messages.
///
/// # Errors
/// [`RetargetError::Model`] when the model (or the scaled one) does not build;
/// [`RetargetError::TooFewLandmarks`] when fewer than three landmarks are on the figure.
pub fn retarget_figure(
    model: &ModelFile,
    source: &str,
    sk: &SkeletonLandmarks,
    calibrate: bool,
) -> Result<RetargetFigure, RetargetError> {
    let per_metre = match model.units.length {
        FileLength::Metres => 1.0,
        FileLength::Millimetres => 1e3,
    };
    let mut notes = Vec::new();
    let mut file = model.clone();
    file.markers.clear();
    let mut sites = Vec::new();
    let mut marker_names: Vec<Option<String>> = Vec::new();
    for lm in &sk.mapping.landmarks {
        match site_of(model, &lm.name, &sk.mapping.points, per_metre) {
            Some((link, offset, site)) => {
                let name = format!("landmark:{}", lm.name);
                file.markers.push(MarkerSection {
                    name: name.clone(),
                    link,
                    offset,
                    fixed: true,
                });
                marker_names.push(Some(name));
                sites.push(Some(site));
            }
            None => {
                notes.push(format!(
                    "landmark {:?} left out: model {source} has no joint (with a parent link), marker or mapping point of that name",
                    lm.name
                ));
                marker_names.push(None);
                sites.push(None);
            }
        }
    }
    let found: Vec<&str> = sk
        .mapping
        .landmarks
        .iter()
        .zip(&marker_names)
        .filter(|(_, m)| m.is_some())
        .map(|(l, _)| l.name.as_str())
        .collect();
    if found.len() < 3 {
        return Err(RetargetError::TooFewLandmarks {
            found: found.len(),
            names: found.join(", "),
        });
    }
    let (unscaled, _) = file.build(source)?;
    let mut scales = Vec::new();
    if calibrate {
        let (table, rows) = segment_scales(&file, &unscaled, sk, &marker_names, &sites, &mut notes);
        scales = rows;
        file = crate::ik::scale_model(&file, &table);
    }
    let (figure, _) = file.build(source)?;
    let markers: Vec<Option<MarkerId>> = marker_names
        .iter()
        .map(|m| m.as_ref().and_then(|n| figure.marker_id(n).ok()))
        .collect();
    // The figure's lengths of the segment directions, at the default pose.
    let mut data = figure.data();
    forward_kinematics(&figure, &mut data, figure.default_q().as_slice());
    let direction_lengths = sk
        .mapping
        .landmarks
        .iter()
        .enumerate()
        .map(|(i, lm)| {
            if lm.direction_from.is_empty() {
                return 0.0;
            }
            let (Some(m), true) = (
                markers[i],
                lm.direction_from.iter().all(|&k| markers[k].is_some()),
            ) else {
                return 0.0;
            };
            let base: Vec3 = lm
                .direction_from
                .iter()
                .map(|&k| data.marker(markers[k].expect("checked")))
                .sum::<Vec3>()
                / lm.direction_from.len() as Real;
            (data.marker(m) - base).norm()
        })
        .collect();
    Ok(RetargetFigure {
        model: file,
        figure,
        markers,
        sites,
        direction_lengths,
        scales,
        notes,
    })
}

/// The scale of each link from the landmark distances (module docs, step 3).
fn segment_scales(
    file: &ModelFile,
    unscaled: &Figure,
    sk: &SkeletonLandmarks,
    marker_names: &[Option<String>],
    sites: &[Option<LandmarkSite>],
    notes: &mut Vec<String>,
) -> (HashMap<String, Real>, Vec<RetargetScale>) {
    let mut data = unscaled.data();
    forward_kinematics(unscaled, &mut data, unscaled.default_q().as_slice());
    let lms = &sk.mapping.landmarks;
    // Joint-centre position landmarks: joint name → landmark index.
    let centre_of: HashMap<&str, usize> = (0..lms.len())
        .filter(|&i| lms[i].direction_from.is_empty())
        .filter_map(|i| match &sites[i] {
            Some(LandmarkSite::JointCentre(j)) => Some((j.as_str(), i)),
            _ => None,
        })
        .collect();
    let link_of = |name: &str| file.links.iter().position(|l| l.name == name);
    let fig_pos = |i: usize| {
        marker_names[i]
            .as_ref()
            .and_then(|n| unscaled.marker_id(n).ok())
            .map(|m| data.marker(m))
    };
    let ratio = |a: usize, b: usize| -> Option<(Real, Real, Real)> {
        let s = sk.median_distance(lms[a].point, lms[b].point);
        let f = (fig_pos(a)? - fig_pos(b)?).norm();
        (s.is_finite() && s > 1e-6 && f > 1e-6).then_some((s / f, s, f))
    };
    let n = file.links.len();
    let mut scale: Vec<Option<RetargetScale>> = vec![None; n];
    for (b, lm) in lms.iter().enumerate() {
        let Some(LandmarkSite::JointCentre(jb)) = &sites[b] else {
            continue;
        };
        if !lm.direction_from.is_empty() {
            continue;
        }
        // Up from the parent link of joint jb to the link whose carrying joint is a landmark.
        let Some(mut l) = file
            .links
            .iter()
            .find(|x| &x.joint.name == jb)
            .and_then(|x| x.parent.as_deref())
            .and_then(link_of)
        else {
            continue;
        };
        let mut path = vec![l];
        let found = loop {
            if let Some(&a) = centre_of.get(file.links[l].joint.name.as_str()) {
                break Some(a);
            }
            match file.links[l].parent.as_deref().and_then(link_of) {
                Some(p) => {
                    l = p;
                    path.push(p);
                }
                None => break None,
            }
        };
        let Some(a) = found else { continue };
        let Some((r, s, f)) = ratio(a, b) else {
            continue;
        };
        for &k in &path {
            scale[k] = Some(RetargetScale {
                link: file.links[k].name.clone(),
                scale: r,
                from: format!("{} → {}", lms[a].name, lm.name),
                skeleton_m: Some(s),
                figure_m: Some(f),
            });
        }
    }
    // Links that carry several joint-centre landmarks and have none above (the pelvis): the
    // mean ratio of the distances between them.
    for (k, slot) in scale.iter_mut().enumerate() {
        if slot.is_some() {
            continue;
        }
        let below: Vec<usize> = file
            .links
            .iter()
            .filter(|x| x.parent.as_deref() == Some(file.links[k].name.as_str()))
            .filter_map(|x| centre_of.get(x.joint.name.as_str()).copied())
            .collect();
        let mut rs = Vec::new();
        for (i, &a) in below.iter().enumerate() {
            for &b in &below[i + 1..] {
                if let Some(x) = ratio(a, b) {
                    rs.push((x, format!("{} ↔ {}", lms[a].name, lms[b].name)));
                }
            }
        }
        if !rs.is_empty() {
            let m = rs.len() as Real;
            *slot = Some(RetargetScale {
                link: file.links[k].name.clone(),
                scale: rs.iter().map(|x| x.0.0).sum::<Real>() / m,
                from: rs
                    .iter()
                    .map(|x| x.1.clone())
                    .collect::<Vec<_>>()
                    .join(", "),
                skeleton_m: Some(rs.iter().map(|x| x.0.1).sum::<Real>() / m),
                figure_m: Some(rs.iter().map(|x| x.0.2).sum::<Real>() / m),
            });
        }
    }
    // The rest take their parent's (the figure's links are parents first).
    let mut rows = Vec::with_capacity(n);
    let mut table = HashMap::new();
    for k in 0..unscaled.links().len() {
        let name = &unscaled.links()[k].name;
        let Some(fk) = link_of(name) else { continue };
        let row = match scale[fk].take() {
            Some(r) => r,
            None => {
                let parent = unscaled.links()[k]
                    .parent
                    .map(|p| unscaled.links()[p.index()].name.clone());
                let s = parent
                    .as_ref()
                    .and_then(|p| table.get(p).copied())
                    .unwrap_or(1.0);
                RetargetScale {
                    link: name.clone(),
                    scale: s,
                    from: match parent {
                        Some(p) => format!("parent {p}"),
                        None => "no landmarks: unscaled".into(),
                    },
                    skeleton_m: None,
                    figure_m: None,
                }
            }
        };
        if !(0.5..=2.0).contains(&row.scale) {
            notes.push(format!(
                "link {} is scaled by {:.3} ({}): the skeleton's proportions are far from the figure's, or the unit is wrong",
                row.link, row.scale, row.from
            ));
        }
        table.insert(row.link.clone(), row.scale);
        rows.push(row);
    }
    (table, rows)
}

/// The landmark targets of every frame (labels: the landmark names the figure has, in
/// mapping order; metres, in the skeleton's lab) and the map that pairs them with the
/// figure's landmark markers. A segment direction's target lies on the ray from the mean of
/// its base landmarks' BVH points through its own, at the figure's length; it is missing
/// where the two points coincide.
pub fn landmark_trajectories(
    sk: &SkeletonLandmarks,
    rf: &RetargetFigure,
) -> (MarkerTrajectories, MarkerMap) {
    let lms = &sk.mapping.landmarks;
    let used: Vec<usize> = (0..lms.len())
        .filter(|&i| rf.markers[i].is_some())
        .collect();
    let n = sk.joints.num_samples();
    let mut positions = Vec::with_capacity(n * used.len());
    let nan = Vec3::repeat(Real::NAN);
    for f in 0..n {
        let at = |p: BvhPoint| sk.joints.get(f, sk.index(p));
        for &i in &used {
            let lm = &lms[i];
            let p = if lm.direction_from.is_empty() {
                at(lm.point)
            } else {
                let base: Option<Vec<Vec3>> = lm
                    .direction_from
                    .iter()
                    .map(|&k| at(lms[k].point))
                    .collect();
                match (base, at(lm.point)) {
                    (Some(b), Some(p)) => {
                        let b = b.iter().sum::<Vec3>() / b.len() as Real;
                        let d = p - b;
                        let len = d.norm();
                        (len > 1e-9).then(|| b + d * (rf.direction_lengths[i] / len))
                    }
                    _ => None,
                }
            };
            positions.push(p.unwrap_or(nan));
        }
    }
    let labels: Vec<String> = used.iter().map(|&i| lms[i].name.clone()).collect();
    let traj = MarkerTrajectories {
        kinds: vec![PointKind::Marker; labels.len()],
        labels: labels.clone(),
        rate_hz: sk.joints.rate_hz,
        time: sk.joints.time.clone(),
        positions,
        source_units: sk.joints.source_units,
        up_axis: sk.joints.up_axis,
        first_sample: 0,
    };
    let map = MarkerMap {
        pairs: used
            .iter()
            .enumerate()
            .map(|(k, &i)| MappedMarker {
                point: k,
                marker: rf.markers[i].expect("used"),
                weight: lms[i].weight,
                label: labels[k].clone(),
            })
            .collect(),
        unused_labels: Vec::new(),
        absent_labels: lms
            .iter()
            .zip(&rf.markers)
            .filter(|(_, m)| m.is_none())
            .map(|(l, _)| l.name.clone())
            .collect(),
    };
    (traj, map)
}

/// A retargeted motion.
#[derive(Clone, Debug)]
pub struct Retargeted {
    /// The skeleton side.
    pub skeleton: SkeletonLandmarks,
    /// The figure side.
    pub figure: RetargetFigure,
    /// The landmark targets.
    pub targets: MarkerTrajectories,
    /// Landmark → figure marker.
    pub map: MarkerMap,
    /// How the skeleton's lab entered the figure's world.
    pub lab: LabToWorld,
    /// The solution.
    pub solution: TrialSolution,
}

/// Retargets a BVH motion onto a model (see the module docs): `mapping` says which joint is
/// which landmark, `source` names the model in messages, `progress` is called after each frame.
///
/// # Errors
/// [`RetargetError`].
pub fn retarget(
    bvh: &Bvh,
    model: &ModelFile,
    source: &str,
    mapping: &SkeletonMapping,
    options: &RetargetOptions,
    progress: &mut dyn FnMut(usize),
) -> Result<Retargeted, RetargetError> {
    let sk = SkeletonLandmarks::new(bvh, mapping, options.units, options.up)?;
    let rf = retarget_figure(model, source, &sk, options.calibrate)?;
    let (targets, map) = landmark_trajectories(&sk, &rf);
    let lab = lab_to_world(&rf.figure, targets.up_axis, None);
    let solution = solve_trial(
        &rf.figure,
        &targets,
        &map,
        &lab.world_from_lab(),
        0..targets.num_samples(),
        &options.ik,
        progress,
    )?;
    Ok(Retargeted {
        skeleton: sk,
        figure: rf,
        targets,
        map,
        lab,
        solution,
    })
}

/// One landmark in a [`RetargetReport`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LandmarkReport {
    /// The figure landmark.
    pub name: String,
    /// The BVH point (`LeftLeg`, `LeftToeBase End Site`).
    pub bvh: String,
    /// `"position"` or `"direction"` (a segment direction).
    pub kind: &'static str,
    /// Where it sits on the figure.
    pub site: Option<LandmarkSite>,
}

/// What a retarget decided, for its summary.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RetargetReport {
    /// The mapping's name.
    pub mapping: String,
    /// The unit applied, and whether it was guessed or given.
    pub units: UnitSource,
    /// What the guess was based on.
    pub unit_basis: String,
    /// The up axis applied.
    pub up_axis: SignedAxis,
    /// `"guess"` or `"override"`.
    pub up_decided_by: &'static str,
    /// What the guess was based on.
    pub up_basis: String,
    /// The landmarks observed.
    pub landmarks: Vec<LandmarkReport>,
    /// Whether the segments were scaled to the skeleton.
    pub calibrated: bool,
    /// The scale of every link.
    pub scales: Vec<RetargetScale>,
    /// The guesses' doubts, the landmarks left out, the scales that look wrong.
    pub notes: Vec<String>,
}

impl Retargeted {
    /// The report of this retarget (`bvh`: the file it came from, for joint names).
    pub fn report(&self, bvh: &Bvh) -> RetargetReport {
        let sk = &self.skeleton;
        let g = &sk.guess;
        let name = |p: BvhPoint| match p {
            BvhPoint::Joint(j) => bvh.skeleton.joints[j].name.clone(),
            BvhPoint::EndSite(e) => bvh.end_site_label(e),
        };
        RetargetReport {
            mapping: sk.mapping.mapping.clone(),
            units: sk.units,
            unit_basis: g.unit_basis.clone(),
            up_axis: sk.up,
            up_decided_by: if sk.up_given { "override" } else { "guess" },
            up_basis: g.up_basis.clone(),
            landmarks: sk
                .mapping
                .landmarks
                .iter()
                .zip(&self.figure.sites)
                .filter(|(_, s)| s.is_some())
                .map(|(l, s)| LandmarkReport {
                    name: l.name.clone(),
                    bvh: name(l.point),
                    kind: if l.direction_from.is_empty() {
                        "position"
                    } else {
                        "direction"
                    },
                    site: s.clone(),
                })
                .collect(),
            calibrated: !self.figure.scales.is_empty(),
            scales: self.figure.scales.clone(),
            notes: g
                .warnings
                .iter()
                .chain(&sk.mapping.notes)
                .chain(&self.figure.notes)
                .cloned()
                .collect(),
        }
    }
}
