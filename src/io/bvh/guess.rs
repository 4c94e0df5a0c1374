//! Guessing what a BVH file does not declare: its length unit and its up axis, from the legs.
//!
//! The legs are found by structure, not by name: the joint that carries the two longest
//! unbranched chains of at least three joints (hip, knee, ankle, …) is the pelvis, the chains
//! are the legs. Then (docs/formats.md § BVH):
//!
//! - the unit is the one that makes the legs' long segments (thigh and shank, the two longest
//!   offsets of each chain) closest to 0.42 m, the adult mean, among m, cm, mm, inches and the
//!   CMU unit;
//! - the up axis is the signed axis along which the pelvis stays farthest above the ends of
//!   the legs (the median over the frames).

use std::fmt;

use super::{Bvh, forward_kinematics};
use crate::io::LengthUnit;
use crate::math::{Real, Vec3};

/// The length of an adult thigh or shank (m): the yardstick of the unit guess.
pub const TYPICAL_SEGMENT_M: Real = 0.42;

/// A guess is unsure when the segment, read in the chosen unit, is farther than this factor
/// from [`TYPICAL_SEGMENT_M`] (0.26–0.67 m is sure).
const SURE_FACTOR: Real = 1.6;

/// The units a BVH file may be in, in the order they are tried.
pub const BVH_UNITS: [LengthUnit; 5] = [
    LengthUnit::M,
    LengthUnit::Cm,
    LengthUnit::Mm,
    LengthUnit::In,
    LengthUnit::Cmu,
];

/// A signed coordinate axis (`+Y`, `−Z`, …).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct SignedAxis {
    /// 0 for X, 1 for Y, 2 for Z.
    pub axis: usize,
    /// Whether it points along the negative axis.
    pub negative: bool,
}

impl SignedAxis {
    /// `+Y`.
    pub const Y: SignedAxis = SignedAxis {
        axis: 1,
        negative: false,
    };
    /// `+Z`.
    pub const Z: SignedAxis = SignedAxis {
        axis: 2,
        negative: false,
    };

    /// The unit vector.
    pub fn vector(self) -> Vec3 {
        let mut v = Vec3::zeros();
        v[self.axis.min(2)] = if self.negative { -1.0 } else { 1.0 };
        v
    }

    /// `"y"`, `"-z"`, …
    pub fn name(self) -> &'static str {
        const N: [[&str; 2]; 3] = [["x", "-x"], ["y", "-y"], ["z", "-z"]];
        N[self.axis.min(2)][usize::from(self.negative)]
    }

    /// Parses `x`, `+y`, `-z` (any case).
    pub fn parse(s: &str) -> Option<SignedAxis> {
        let t = s.trim().to_ascii_lowercase();
        let (negative, a) = match t.strip_prefix('-') {
            Some(a) => (true, a),
            None => (false, t.strip_prefix('+').unwrap_or(&t)),
        };
        let axis = match a {
            "x" => 0,
            "y" => 1,
            "z" => 2,
            _ => return None,
        };
        Some(SignedAxis { axis, negative })
    }

    fn all() -> [SignedAxis; 6] {
        let s = |axis, negative| SignedAxis { axis, negative };
        [
            s(1, false),
            s(2, false),
            s(0, false),
            s(1, true),
            s(2, true),
            s(0, true),
        ]
    }
}

impl fmt::Display for SignedAxis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl serde::Serialize for SignedAxis {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

/// The legs of a skeleton, found by structure ([`leg_chains`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LegChains {
    /// The joint that carries both legs.
    pub pelvis: usize,
    /// Each leg's joints, from the pelvis's child down to the last joint.
    pub legs: [Vec<usize>; 2],
}

/// Finds the legs: the joint with the two longest unbranched chains of at least three joints
/// below it (a chain is long by the sum of its offsets after the first; it is unbranched when
/// every joint in it has at most one child joint). `None` when no joint has two such chains.
///
/// ```
/// let bvh = anatomik::io::bvh::read_bvh_from(
///     "HIERARCHY\nROOT P\n{\nOFFSET 0 0 0\nCHANNELS 0\n\
///      JOINT LH\n{\nOFFSET 1 0 0\nCHANNELS 0\nJOINT LK\n{\nOFFSET 0 -4 0\nCHANNELS 0\nJOINT LA\n{\nOFFSET 0 -4 0\nCHANNELS 0\n}\n}\n}\n\
///      JOINT RH\n{\nOFFSET -1 0 0\nCHANNELS 0\nJOINT RK\n{\nOFFSET 0 -4 0\nCHANNELS 0\nJOINT RA\n{\nOFFSET 0 -4 0\nCHANNELS 0\n}\n}\n}\n\
///      }\nMOTION\nFrames: 0\nFrame Time: 0.01\n".as_bytes(), "legs.bvh").unwrap();
/// let legs = anatomik::io::bvh::leg_chains(&bvh.skeleton).unwrap();
/// assert_eq!((legs.pelvis, legs.legs[0].clone(), legs.legs[1].clone()), (0, vec![1, 2, 3], vec![4, 5, 6]));
/// ```
pub fn leg_chains(skeleton: &super::Skeleton) -> Option<LegChains> {
    let n = skeleton.joints.len();
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (i, j) in skeleton.joints.iter().enumerate() {
        if let Some(p) = j.parent {
            children[p].push(i);
        }
    }
    // Children come after their parents: one backward pass gives, for every joint, whether the
    // chain it starts is unbranched, its number of joints and the sum of its offsets below it.
    let mut unbranched = vec![false; n];
    let mut joints = vec![0usize; n];
    let mut below = vec![0.0; n];
    for j in (0..n).rev() {
        match children[j].as_slice() {
            [] => {
                unbranched[j] = true;
                joints[j] = 1;
            }
            [c] if unbranched[*c] => {
                unbranched[j] = true;
                joints[j] = joints[*c] + 1;
                below[j] = skeleton.joints[*c].offset.norm() + below[*c];
            }
            _ => {}
        }
    }
    // The best pelvis: the largest second-longest chain.
    let mut best: Option<(Real, usize, usize, usize)> = None;
    for (p, kids) in children.iter().enumerate() {
        let mut top: [Option<(Real, usize)>; 2] = [None, None];
        for &c in kids {
            if !unbranched[c] || joints[c] < 3 {
                continue;
            }
            let len = below[c];
            if top[0].is_none_or(|(l, _)| len > l) {
                top[1] = top[0];
                top[0] = Some((len, c));
            } else if top[1].is_none_or(|(l, _)| len > l) {
                top[1] = Some((len, c));
            }
        }
        if let [Some((_, a)), Some((score, b))] = top
            && best.is_none_or(|(s, _, _, _)| score > s)
        {
            best = Some((score, p, a, b));
        }
    }
    let (_, pelvis, a, b) = best?;
    let chain = |mut c: usize| {
        let mut v = vec![c];
        while let [only] = children[c].as_slice() {
            c = *only;
            v.push(c);
        }
        v
    };
    // File order: the first leg in the file first.
    let (a, b) = if a < b { (a, b) } else { (b, a) };
    Some(LegChains {
        pelvis,
        legs: [chain(a), chain(b)],
    })
}

/// The unit that makes a thigh or shank of `length` file units closest to 0.42 m, and whether
/// the guess is sure (the segment then reads 0.26–0.67 m).
///
/// ```
/// use anatomik::io::LengthUnit;
/// use anatomik::io::bvh::unit_from_segment_length;
/// assert_eq!(unit_from_segment_length(42.4).0, LengthUnit::Cm);   // LAFAN1
/// assert_eq!(unit_from_segment_length(16.86).0, LengthUnit::In);  // AnimatedDrawings
/// assert_eq!(unit_from_segment_length(7.16).0, LengthUnit::Cmu);  // CMU
/// assert_eq!(unit_from_segment_length(0.39).0, LengthUnit::M);    // GAMES-105
/// ```
pub fn unit_from_segment_length(length: Real) -> (LengthUnit, bool) {
    let miss = |u: LengthUnit| (length * u.to_metres() / TYPICAL_SEGMENT_M).ln().abs();
    let unit = BVH_UNITS
        .into_iter()
        .min_by(|a, b| miss(*a).total_cmp(&miss(*b)))
        .unwrap_or(LengthUnit::Cm);
    (unit, length.is_finite() && miss(unit) <= SURE_FACTOR.ln())
}

/// The signed axis along which `upper` (a joint) stays farthest above the mean of `lower`
/// (joints) over the frames: the median, over up to 200 evenly spaced frames, of the
/// difference along each of the six signed axes. Returns the axis and its median height and
/// that of the runner-up (file units); `None` without frames or joints.
pub fn guess_up_axis(bvh: &Bvh, upper: usize, lower: &[usize]) -> Option<(SignedAxis, Real, Real)> {
    let n = bvh.num_frames();
    if n == 0 || lower.is_empty() || bvh.skeleton.joints.is_empty() {
        return None;
    }
    let step = n.div_ceil(200).max(1);
    let mut diffs: Vec<Vec3> = Vec::new();
    let mut world = Vec::new();
    for f in (0..n).step_by(step) {
        forward_kinematics(&bvh.skeleton, bvh.frame(f), &mut world);
        let low: Vec3 = lower
            .iter()
            .map(|&j| world[j].translation.vector)
            .sum::<Vec3>()
            / lower.len() as Real;
        diffs.push(world[upper].translation.vector - low);
    }
    let mut scored: Vec<(SignedAxis, Real)> = SignedAxis::all()
        .into_iter()
        .map(|a| {
            let mut h: Vec<Real> = diffs.iter().map(|d| d.dot(&a.vector())).collect();
            h.sort_by(|x, y| x.total_cmp(y));
            (a, h[h.len() / 2])
        })
        .collect();
    scored.sort_by(|a, b| b.1.total_cmp(&a.1));
    Some((scored[0].0, scored[0].1, scored[1].1))
}

/// What [`guess_skeleton`] decided, and on what basis.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SkeletonGuess {
    /// The length unit.
    pub unit: LengthUnit,
    /// The leg segment length it was decided from (file units), when legs were found.
    pub segment: Option<Real>,
    /// What decided the unit.
    pub unit_basis: String,
    /// The up axis.
    pub up: SignedAxis,
    /// What decided the up axis.
    pub up_basis: String,
    /// The legs, when found.
    #[serde(skip)]
    pub legs: Option<LegChains>,
    /// Doubts worth a warning (an unsure unit, no legs found, …).
    pub warnings: Vec<String>,
}

/// Guesses the unit and the up axis of a BVH file from its legs (see the module docs). Without
/// legs the unit comes from the rest skeleton's size (a figure about 1.7 m tall, taken as
/// twice the largest joint distance from the root) and the up axis is +Y (the BVH convention),
/// each with a warning.
pub fn guess_skeleton(bvh: &Bvh) -> SkeletonGuess {
    let skel = &bvh.skeleton;
    let mut warnings = Vec::new();
    let Some(legs) = leg_chains(skel) else {
        // The rest pose: joint positions as sums of offsets.
        let mut rest: Vec<Vec3> = Vec::with_capacity(skel.joints.len());
        for j in &skel.joints {
            let p = j.parent.map_or(Vec3::zeros(), |p| rest[p]) + j.offset;
            rest.push(p);
        }
        let root = rest.first().copied().unwrap_or_default();
        let reach = rest
            .iter()
            .chain(skel.end_sites.iter().map(|e| &e.offset))
            .map(|p| (p - root).norm())
            .fold(0.0, Real::max);
        // A standing figure's segments are about a quarter of its height.
        let (unit, _) = unit_from_segment_length(reach * 2.0 / 4.0);
        warnings.push(format!(
            "no two legs found in the skeleton: the unit ({}) is guessed from its size ({reach:.3} file units from the root to its farthest point) and the up axis is taken as +Y; override them if they are wrong",
            unit.as_str()
        ));
        return SkeletonGuess {
            unit,
            segment: None,
            unit_basis: format!("skeleton size: {reach:.4} file units from the root"),
            up: SignedAxis::Y,
            up_basis: "BVH convention (+Y); no legs to decide from".into(),
            legs: None,
            warnings,
        };
    };
    // The two longest offsets of each leg (thigh, shank).
    let mut long: Vec<Real> = Vec::new();
    for leg in &legs.legs {
        let mut l: Vec<Real> = leg[1..]
            .iter()
            .map(|&j| skel.joints[j].offset.norm())
            .collect();
        l.sort_by(|a, b| b.total_cmp(a));
        long.extend(l.into_iter().take(2));
    }
    long.sort_by(|a, b| a.total_cmp(b));
    let segment = 0.5 * (long[(long.len() - 1) / 2] + long[long.len() / 2]);
    let (unit, sure) = unit_from_segment_length(segment);
    let names = |leg: &Vec<usize>| {
        format!(
            "{}…{}",
            skel.joints[leg[0]].name,
            skel.joints[leg[leg.len() - 1]].name
        )
    };
    let unit_basis = format!(
        "leg segments (thigh and shank of {} and {}): median {segment:.4} file units = {:.3} m in {}",
        names(&legs.legs[0]),
        names(&legs.legs[1]),
        segment * unit.to_metres(),
        unit.as_str()
    );
    if !sure {
        warnings.push(format!(
            "unsure of the length unit: the legs' segments ({segment:.4} file units) read {:.3} m in {}, the closest to an adult's 0.42 m of the units tried (m, cm, mm, in, cmu); override it if it is wrong",
            segment * unit.to_metres(),
            unit.as_str()
        ));
    }
    let ends: Vec<usize> = legs.legs.iter().map(|l| l[l.len() - 1]).collect();
    let (up, up_basis) = match guess_up_axis(bvh, legs.pelvis, &ends) {
        Some((axis, h, second)) => {
            if h <= 0.0 || h < 2.0 * second.max(0.0) {
                warnings.push(format!(
                    "unsure of the up axis: the pelvis stays a median {h:.4} file units above the feet along {axis}, and {second:.4} along the next axis; override it if it is wrong"
                ));
            }
            (
                axis,
                format!(
                    "the pelvis ({}) stays a median {h:.4} file units above the feet along {axis} (next best {second:.4})",
                    skel.joints[legs.pelvis].name
                ),
            )
        }
        None => {
            warnings.push("no frames to decide the up axis from: taken as +Y".into());
            (SignedAxis::Y, "BVH convention (+Y); no frames".into())
        }
    };
    SkeletonGuess {
        unit,
        segment: Some(segment),
        unit_basis,
        up,
        up_basis,
        legs: Some(legs),
        warnings,
    }
}
