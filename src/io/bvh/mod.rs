//! BVH (Biovision Hierarchy): a tolerant f64 reader, forward kinematics, the unit and up-axis
//! guesses, and a writer.
//!
//! A BVH file is a skeleton of ball joints (`HIERARCHY`: each joint an `OFFSET` from its parent
//! and a list of `CHANNELS`) followed by per-frame channel values (`MOTION`). The grammar, the
//! conventions and every quirk seen in real files are in `docs/formats.md` § BVH. In short:
//!
//! - the local transform of a joint is `T(t) · R_c1(v1) · R_c2(v2) · R_c3(v3)` for its rotation
//!   channels `c1, c2, c3` in the listed order (degrees), whatever the place of the position
//!   channels in the list; `t` is the position channels' values where the joint has them (they
//!   *replace* `OFFSET`), the `OFFSET` components elsewhere;
//! - world = parent world × local; an End Site is a point at its joint's world × `OFFSET`.
//!
//! * [`Reader`] parses the hierarchy and the motion header once, then fills one frame's values
//!   per [`Reader::read_frame`] call; [`read_bvh`] / [`read_bvh_from`] read a whole file into a
//!   [`Bvh`]. Values stay in the file's own unit (BVH declares none) and degrees, as f64.
//! * [`forward_kinematics`] gives every joint's world transform in one frame.
//! * [`guess_skeleton`] guesses the length unit and the up axis from the skeleton's legs;
//!   [`Bvh::joint_trajectories`] converts joint and End Site positions to metres, the one unit
//!   conversion of the BVH path.
//! * [`write_bvh`] / [`write_bvh_to`] write a [`Bvh`] (upper-case keywords, one brace per line,
//!   at least six decimals, the frame time written exactly).
//!
//! `io::bvh` knows no figure: retargeting onto one is `ik::retarget`.
//!
//! ```
//! use anatomik::io::bvh::{forward_kinematics, read_bvh_from, write_bvh_to, BvhWriteOptions};
//!
//! let text = "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n  JOINT LeftUpLeg\n  {\n    OFFSET 9.0 -2.0 0.0\n    CHANNELS 3 Zrotation Xrotation Yrotation\n    End Site\n    {\n      OFFSET 0.0 -42.0 0.0\n    }\n  }\n}\nMOTION\nFrames: 2\nFrame Time: 0.008333\n0.0 93.1 0.0 0.0 0.0 0.0 -5.0 12.0 1.5\n0.4 93.2 0.1 0.2 0.0 0.1 -4.8 12.6 1.4\n";
//! let bvh = read_bvh_from(text.as_bytes(), "walk.bvh")?;
//! assert_eq!((bvh.num_frames(), bvh.skeleton.num_channels()), (2, 9));
//! let mut world = Vec::new();
//! forward_kinematics(&bvh.skeleton, bvh.frame(0), &mut world);
//! assert!((world[1].translation.vector.y - 91.1).abs() < 1e-12); // 93.1 − 2.0
//!
//! let mut out = Vec::new();
//! write_bvh_to(&mut out, &bvh, &BvhWriteOptions::default())?;
//! let again = read_bvh_from(&out[..], "copy.bvh")?;
//! assert_eq!(again.frame_time.to_bits(), 0.008333f64.to_bits());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod fk;
mod guess;
mod read;
mod write;

pub use fk::{end_site_position, forward_kinematics, local_transform, rotation_of};
pub use guess::{
    BVH_UNITS, LegChains, SignedAxis, SkeletonGuess, TYPICAL_SEGMENT_M, guess_skeleton,
    guess_up_axis, leg_chains, unit_from_segment_length,
};
pub use read::{BvhError, Reader, read_bvh, read_bvh_from};
pub use write::{BvhWriteOptions, write_bvh, write_bvh_to};

use nalgebra::{Point3, UnitQuaternion};

use crate::io::{LengthUnit, MarkerTrajectories, PointKind, UnitSource, UpAxis};
use crate::math::{Real, Vec3};

/// One channel of a joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
pub enum Channel {
    /// Translation along X (file unit).
    Xposition,
    /// Translation along Y.
    Yposition,
    /// Translation along Z.
    Zposition,
    /// Rotation about X (degrees).
    Xrotation,
    /// Rotation about Y.
    Yrotation,
    /// Rotation about Z.
    Zrotation,
}

impl Channel {
    /// Parses a channel name, in any case (`Xposition`, `XPOSITION`, `ZPosition`).
    ///
    /// ```
    /// use anatomik::io::bvh::Channel;
    /// assert_eq!(Channel::parse("ZPosition"), Some(Channel::Zposition));
    /// assert_eq!(Channel::parse("Xrot"), None);
    /// ```
    pub fn parse(s: &str) -> Option<Channel> {
        const ALL: [Channel; 6] = [
            Channel::Xposition,
            Channel::Yposition,
            Channel::Zposition,
            Channel::Xrotation,
            Channel::Yrotation,
            Channel::Zrotation,
        ];
        ALL.into_iter().find(|c| c.name().eq_ignore_ascii_case(s))
    }

    /// The canonical name (`Xposition`, …, `Zrotation`).
    pub fn name(self) -> &'static str {
        match self {
            Channel::Xposition => "Xposition",
            Channel::Yposition => "Yposition",
            Channel::Zposition => "Zposition",
            Channel::Xrotation => "Xrotation",
            Channel::Yrotation => "Yrotation",
            Channel::Zrotation => "Zrotation",
        }
    }

    /// The axis: 0 for X, 1 for Y, 2 for Z.
    pub fn axis(self) -> usize {
        match self {
            Channel::Xposition | Channel::Xrotation => 0,
            Channel::Yposition | Channel::Yrotation => 1,
            Channel::Zposition | Channel::Zrotation => 2,
        }
    }

    /// Whether it is a rotation channel.
    pub fn is_rotation(self) -> bool {
        matches!(
            self,
            Channel::Xrotation | Channel::Yrotation | Channel::Zrotation
        )
    }

    /// The position channel along `axis` (0, 1, 2).
    pub fn position(axis: usize) -> Channel {
        [Channel::Xposition, Channel::Yposition, Channel::Zposition][axis.min(2)]
    }

    /// The rotation channel about `axis` (0, 1, 2).
    pub fn rotation(axis: usize) -> Channel {
        [Channel::Xrotation, Channel::Yrotation, Channel::Zrotation][axis.min(2)]
    }
}

/// A `ROOT` or `JOINT`.
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    /// The full name as written (spaces and `:` kept, surrounding whitespace trimmed).
    pub name: String,
    /// The parent joint (an index into [`Skeleton::joints`], always smaller than this one's),
    /// `None` for the root.
    pub parent: Option<usize>,
    /// `OFFSET` (file unit).
    pub offset: Vec3,
    /// `CHANNELS`, in the listed order.
    pub channels: Vec<Channel>,
    /// Index of its first channel in a frame's values (channels follow the joints'
    /// depth-first order).
    pub first_channel: usize,
    /// The 1-based line of its `ROOT`/`JOINT` keyword (0 for a skeleton built in code).
    pub line: usize,
}

impl Joint {
    /// Whether the joint has any position channel.
    pub fn has_position_channels(&self) -> bool {
        self.channels.iter().any(|c| !c.is_rotation())
    }
}

/// An `End Site`: a leaf point fixed in its joint.
#[derive(Clone, Debug, PartialEq)]
pub struct EndSite {
    /// The joint it belongs to.
    pub parent: usize,
    /// `OFFSET` in that joint's frame (file unit).
    pub offset: Vec3,
    /// The 1-based line of its `End Site` keyword (0 for a skeleton built in code).
    pub line: usize,
}

/// The `HIERARCHY`: joints in file (depth-first) order, parents before children, and End Sites.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Skeleton {
    /// Joints; `joints[0]` is the root.
    pub joints: Vec<Joint>,
    /// End Sites in file order.
    pub end_sites: Vec<EndSite>,
}

impl Skeleton {
    /// Channels per frame.
    pub fn num_channels(&self) -> usize {
        self.joints.iter().map(|j| j.channels.len()).sum()
    }

    /// The joint named `name`: the exact name, else the one name whose part after a namespace
    /// `:` (`mixamorig:Hips`) is `name`.
    ///
    /// ```
    /// # use anatomik::io::bvh::read_bvh_from;
    /// let text = "HIERARCHY\nROOT mixamorig:Hips\n{\nOFFSET 0 0 0\nCHANNELS 0\n}\nMOTION\nFrames: 0\nFrame Time: 0.01\n";
    /// let skel = read_bvh_from(text.as_bytes(), "m.bvh").unwrap().skeleton;
    /// assert_eq!(skel.joint_index("Hips"), Some(0));
    /// assert_eq!(skel.joint_index("mixamorig:Hips"), Some(0));
    /// ```
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        if let Some(i) = self.joints.iter().position(|j| j.name == name) {
            return Some(i);
        }
        let mut found = self.joints.iter().enumerate().filter(|(_, j)| {
            j.name
                .rsplit_once(':')
                .is_some_and(|(_, bare)| bare == name)
        });
        match (found.next(), found.next()) {
            (Some((i, _)), None) => Some(i),
            _ => None,
        }
    }

    /// The child joints of `joint`, in file order.
    pub fn children(&self, joint: usize) -> impl Iterator<Item = usize> + '_ {
        self.joints
            .iter()
            .enumerate()
            .filter(move |(_, j)| j.parent == Some(joint))
            .map(|(i, _)| i)
    }

    /// The End Sites of `joint`.
    pub fn end_sites_of(&self, joint: usize) -> impl Iterator<Item = &EndSite> + '_ {
        self.end_sites.iter().filter(move |e| e.parent == joint)
    }
}

/// A whole BVH file: the skeleton and the motion, in the file's own unit and in degrees.
#[derive(Clone, Debug, PartialEq)]
pub struct Bvh {
    /// The hierarchy.
    pub skeleton: Skeleton,
    /// `Frame Time` (s), as written.
    pub frame_time: Real,
    /// Number of frames.
    pub frames: usize,
    /// Frames × channels, row-major: `values[frame * num_channels + channel]`.
    pub values: Vec<Real>,
}

impl Bvh {
    /// Number of frames.
    pub fn num_frames(&self) -> usize {
        self.frames
    }

    /// The channel values of frame `f`.
    ///
    /// # Panics
    /// If `f >= self.num_frames()` (for a skeleton with channels).
    pub fn frame(&self, f: usize) -> &[Real] {
        let n = self.skeleton.num_channels();
        &self.values[f * n..(f + 1) * n]
    }

    /// The frame rate (Hz): `1 / frame_time`.
    pub fn rate_hz(&self) -> Real {
        1.0 / self.frame_time
    }

    /// The label of End Site `e` in [`Bvh::joint_trajectories`]: `"<joint> End Site"`, with a
    /// number after the first when a joint has several (`"Hand End Site 2"`).
    pub fn end_site_label(&self, e: usize) -> String {
        let skel = &self.skeleton;
        let parent = skel.end_sites[e].parent;
        let k = skel.end_sites[..e]
            .iter()
            .filter(|x| x.parent == parent)
            .count();
        let name = &skel.joints[parent].name;
        if k == 0 {
            format!("{name} End Site")
        } else {
            format!("{name} End Site {}", k + 1)
        }
    }

    /// Every joint's and End Site's position in every frame as marker trajectories in metres:
    /// labels are the joint names, then the End Sites ([`Bvh::end_site_label`]). `units` is the
    /// file's unit and how it was decided (BVH declares none: [`guess_skeleton`] or the user).
    ///
    /// The lab frame is the file's, with `up` its vertical axis: `+Y` and `+Z` are kept as
    /// recorded ([`UpAxis::Y`], [`UpAxis::Z`]); any other axis is first rotated onto +Y (the
    /// shortest rotation; 180° about X for −Y), and the trajectories are Y-up.
    pub fn joint_trajectories(&self, units: UnitSource, up: SignedAxis) -> MarkerTrajectories {
        let skel = &self.skeleton;
        let n_frames = self.num_frames();
        let (rotate, up_axis) = if up == SignedAxis::Y {
            (UnitQuaternion::identity(), UpAxis::Y)
        } else if up == SignedAxis::Z {
            (UnitQuaternion::identity(), UpAxis::Z)
        } else if up
            == (SignedAxis {
                axis: 1,
                negative: true,
            })
        {
            (
                UnitQuaternion::from_axis_angle(&nalgebra::Vector3::x_axis(), std::f64::consts::PI),
                UpAxis::Y,
            )
        } else {
            (
                UnitQuaternion::rotation_between(&up.vector(), &Vec3::y())
                    .unwrap_or_else(UnitQuaternion::identity),
                UpAxis::Y,
            )
        };
        let scale = units.unit().to_metres();
        let mut labels: Vec<String> = skel.joints.iter().map(|j| j.name.clone()).collect();
        labels.extend((0..skel.end_sites.len()).map(|e| self.end_site_label(e)));
        let per = labels.len();
        let mut positions = Vec::with_capacity(per * n_frames);
        let mut world = Vec::with_capacity(skel.joints.len());
        for f in 0..n_frames {
            forward_kinematics(skel, self.frame(f), &mut world);
            for w in &world {
                positions.push(rotate * (w.translation.vector * scale));
            }
            for e in &skel.end_sites {
                let p = world[e.parent]
                    .transform_point(&Point3::from(e.offset))
                    .coords;
                positions.push(rotate * (p * scale));
            }
        }
        MarkerTrajectories {
            kinds: vec![PointKind::Marker; per],
            labels,
            rate_hz: self.rate_hz(),
            time: (0..n_frames).map(|f| f as Real * self.frame_time).collect(),
            positions,
            source_units: units,
            up_axis,
            first_sample: 0,
        }
    }
}

/// The unit of a BVH file as a [`UnitSource`]: `Override` when the user gave one, else the
/// guess (`Inferred`).
pub fn unit_source(guess: &SkeletonGuess, user: Option<LengthUnit>) -> UnitSource {
    match user {
        Some(u) => UnitSource::Override(u),
        None => UnitSource::Inferred(guess.unit),
    }
}
