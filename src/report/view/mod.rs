//! The interactive 3D view of a solved trial (docs/view.md): the figure's segments, measured
//! and model markers with their error lines, the joint axes (the knee's instantaneous helical
//! axis, the inclined ankle, subtalar and MTP axes), one or more models overlaid or side by
//! side, with a time slider in step with residual and joint-angle curves.
//!
//! [`build`] runs the figure's forward kinematics on every solved frame and packs what the page
//! draws into a [`View`]: positions quantised to `int16` steps of [`Quantisation::step_m`]
//! relative to a per-trial origin (error ≤ half a step), link orientations as `int16`
//! quaternions, marker errors as `uint16` tenths of a millimetre, and the joint axes as full
//! `f64` (written exactly). [`view_html`] writes a standalone page; [`view_section`] the part
//! that `compare` embeds in `report.html`. The page carries three.js (vendored, see
//! `vendor/README.md`) inline: it works offline, from one file.

mod page;
mod quant;

pub use page::{THREE_VERSION, view_html, view_section};
pub use quant::Quantisation;

use crate::ik::{LabelSwap, MarkerMap, TrialSolution};
use crate::io::MarkerTrajectories;
use crate::kinematics::{FigureData, forward_kinematics};
use crate::math::{Iso3, Real, Twist, Vec3};
use crate::model::{Driver, Figure, LinkId, MotionKind};

/// One model's solve of the trial, as the view needs it.
pub struct ViewRun<'a> {
    /// The model's short name (`hinge`, `anatomical`).
    pub name: &'a str,
    /// The figure solved with.
    pub figure: &'a Figure,
    /// Its marker map (labels → trial points and model markers).
    pub map: &'a MarkerMap,
    /// The solution.
    pub solution: &'a TrialSolution,
    /// The trajectories solved against (for a BVH retarget: the landmark targets).
    pub traj: &'a MarkerTrajectories,
    /// The trial's lab in the model's world.
    pub world_from_lab: Iso3,
    /// Label swaps found in the solution.
    pub label_swaps: &'a [LabelSwap],
}

/// Why a view cannot be built.
#[derive(Debug, thiserror::Error)]
pub enum ViewError {
    /// No run was given.
    #[error("the view needs at least one solved model")]
    NoRun,
    /// The runs do not cover the same frames.
    #[error(
        "model {model} has {frames} frames, model {first} {first_frames}: a view shows one timeline"
    )]
    FrameMismatch {
        /// The first model.
        first: String,
        /// Its frames.
        first_frames: usize,
        /// The other model.
        model: String,
        /// Its frames.
        frames: usize,
    },
    /// A solution's frame is not in its trajectories.
    #[error(
        "model {model}: solution frame {frame} is not in the trajectories (first sample {first}, {samples} samples)"
    )]
    FrameOutside {
        /// The model.
        model: String,
        /// The file frame.
        frame: usize,
        /// The trajectories' first sample.
        first: usize,
        /// Their samples.
        samples: usize,
    },
    /// Nothing finite to show.
    #[error("no solved frame has a finite position: nothing to show")]
    Empty,
}

/// The kind of a drawn joint axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AxisKind {
    /// The knee's flexion axis (instantaneous helical axis in the anatomical model).
    Knee,
    /// The ankle (talocrural) axis.
    Ankle,
    /// The subtalar axis.
    Subtalar,
    /// The metatarsophalangeal axis.
    Mtp,
}

impl AxisKind {
    /// The kind of a joint, from its name (`knee_r`, `ankle_l`, `subtalar_r`, `mtp_l`, …).
    pub fn of_joint(name: &str) -> Option<AxisKind> {
        let n = name.to_ascii_lowercase();
        if n.starts_with("knee") {
            Some(AxisKind::Knee)
        } else if n.starts_with("ankle") {
            Some(AxisKind::Ankle)
        } else if n.starts_with("subtalar") {
            Some(AxisKind::Subtalar)
        } else if n.starts_with("mtp") {
            Some(AxisKind::Mtp)
        } else {
            None
        }
    }
}

/// One drawn joint axis of a run.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ViewAxis {
    /// The joint (`knee_r`).
    pub joint: String,
    /// Its kind.
    pub kind: AxisKind,
    /// The primary coordinate whose motion the axis is the screw axis of (`knee_flexion_r`).
    pub coordinate: String,
}

/// A link of a run's figure, as drawn.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ViewLink {
    /// Its name.
    pub name: String,
    /// Its parent's index, `None` for a root.
    pub parent: Option<usize>,
    /// For a link without children: the end of its segment in its own frame (the centroid of
    /// its markers), drawn from its origin; `None` when it has children or no marker.
    pub tip: Option<[f32; 3]>,
}

/// A curve drawn under the view (degrees or metres), one value per frame.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ViewCurve {
    /// The coordinate.
    pub name: String,
    /// `deg` or `m`.
    pub unit: String,
    /// `f32` little-endian per frame (NaN where unsolved), gzip + base64.
    pub values: String,
}

/// A label-swap episode.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ViewSwap {
    /// Indices into the run's labels.
    pub labels: Vec<usize>,
    /// First time (s).
    pub from: Real,
    /// Last time (s).
    pub until: Real,
    /// The error jump (mm).
    pub jump_mm: Real,
}

/// One model in the page.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ViewModel {
    /// The model's name.
    pub name: String,
    /// `#rrggbb`, the model's colour in the report's plots.
    pub colour: String,
    /// Links, parents first.
    pub links: Vec<ViewLink>,
    /// Marker labels (columns of `measured`, `markers`, `errors`).
    pub labels: Vec<String>,
    /// Frames × links × 7 `int16` (x, y, z quantised, then the quaternion x, y, z, w × 32767),
    /// little-endian, gzip + base64. Missing (unsolved) = −32768.
    pub poses: String,
    /// Frames × labels × 3 `int16`, the measured markers in the world, quantised.
    pub measured: String,
    /// Frames × labels × 3 `int16`, the model markers, quantised.
    pub markers: String,
    /// Frames × labels `uint16` errors in 0.1 mm (65535 = missing).
    pub errors: String,
    /// Per frame RMS error (mm), `None` where unsolved.
    pub rms_mm: Vec<Option<f32>>,
    /// Per label RMS error over the trial (mm).
    pub marker_rms_mm: Vec<Option<f32>>,
    /// Labels fitted poorly over the trial (indices into `labels`): RMS at least
    /// [`POOR_FACTOR`] × the median marker RMS and at least [`POOR_MIN_MM`].
    pub poor: Vec<usize>,
    /// Label-swap episodes.
    pub swaps: Vec<ViewSwap>,
    /// The drawn axes.
    pub axes: Vec<ViewAxis>,
    /// Frames × axes × 6 `f64` little-endian (a point on the axis, the unit direction; world,
    /// metres, not quantised), gzip + base64. NaN where unsolved.
    pub axis_data: String,
    /// The primary coordinates of the drawn axes, for the curves under the view.
    pub curves: Vec<ViewCurve>,
}

/// Everything the page draws, serialised into it as JSON.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct View {
    /// Format version of this structure.
    pub version: u32,
    /// The title (the trial).
    pub title: String,
    /// Time of each frame (s).
    pub time: Vec<Real>,
    /// How positions are quantised.
    pub quantisation: Quantisation,
    /// The height of the floor (world y, m): the lowest measured marker.
    pub floor_y: Real,
    /// The models.
    pub models: Vec<ViewModel>,
    /// Where the time axis of `report.html`'s residual plot lies, when the view is embedded
    /// beside it (set by the caller): the viewer draws its time cursor over that plot too.
    pub residual_plot: Option<crate::report::plots::TimeAxisFrame>,
}

/// A marker RMS at least this many times the median marker RMS (and at least [`POOR_MIN_MM`])
/// marks the marker as poorly fitted.
pub const POOR_FACTOR: Real = 2.0;
/// The smallest RMS (mm) that marks a marker as poorly fitted.
pub const POOR_MIN_MM: Real = 10.0;

/// The world screw axis of the motion that `coordinate` drives at `joint` (the sum of the world
/// twists of every motion of the joint that it drives, primary and coupled), as the point on the
/// axis nearest the joint's child-link origin and the unit direction. `None` when the motion is
/// a pure translation or the coordinate drives nothing there. Requires a prior
/// [`forward_kinematics`].
pub fn joint_axis(
    fig: &Figure,
    data: &FigureData,
    joint: LinkId,
    coordinate: crate::model::CoordId,
) -> Option<(Vec3, Vec3)> {
    let j = &fig.joints()[joint.index()];
    let mut t = Twist::ZERO;
    for mi in j.motions.start as usize..j.motions.end as usize {
        if let MotionKind::Scalar { driver, .. } = &fig.motions()[mi].kind
            && driver.coordinates().contains(&coordinate)
        {
            let d = &data.dof_twist[fig.motion_dofs[mi] as usize];
            t.angular += d.angular;
            t.linear += d.linear;
        }
    }
    let w2 = t.angular.norm_squared();
    if w2.is_nan() || w2 <= 1e-24 {
        return None;
    }
    let x = data.world_from_link(joint).translation.vector;
    let vx = t.velocity_at(&x);
    let point = x + t.angular.cross(&vx) / w2;
    Some((point, t.angular / w2.sqrt()))
}

/// The axes a figure draws: its knee, ankle, subtalar and MTP joints, each with the primary
/// coordinate of its first motion.
fn figure_axes(fig: &Figure) -> Vec<(LinkId, crate::model::CoordId, ViewAxis)> {
    let mut out = Vec::new();
    for (l, j) in fig.joints().iter().enumerate() {
        let Some(kind) = AxisKind::of_joint(&j.name) else {
            continue;
        };
        let first = fig.motions()[j.motions.start as usize..j.motions.end as usize]
            .iter()
            .find_map(|m| match &m.kind {
                MotionKind::Scalar {
                    driver: Driver::Coordinate(c),
                    ..
                } => Some(*c),
                _ => None,
            });
        if let Some(c) = first {
            out.push((
                LinkId(l as u32),
                c,
                ViewAxis {
                    joint: j.name.clone(),
                    kind,
                    coordinate: fig.coordinates()[c.index()].name.clone(),
                },
            ));
        }
    }
    out
}

fn links(fig: &Figure) -> Vec<ViewLink> {
    let n = fig.links().len();
    let mut has_child = vec![false; n];
    for l in fig.links() {
        if let Some(p) = l.parent {
            has_child[p.index()] = true;
        }
    }
    let mut sum = vec![(Vec3::zeros(), 0usize); n];
    for m in fig.markers() {
        let s = &mut sum[m.link.index()];
        s.0 += m.offset;
        s.1 += 1;
    }
    fig.links()
        .iter()
        .enumerate()
        .map(|(i, l)| ViewLink {
            name: l.name.clone(),
            parent: l.parent.map(|p| p.index()),
            tip: (!has_child[i] && sum[i].1 > 0).then(|| {
                let c = sum[i].0 / sum[i].1 as Real;
                [c.x as f32, c.y as f32, c.z as f32]
            }),
        })
        .collect()
}

fn hex((r, g, b): (u8, u8, u8)) -> String {
    format!("#{r:02x}{g:02x}{b:02x}")
}

fn b64(bytes: &[u8]) -> String {
    use base64::Engine;
    base64::engine::general_purpose::STANDARD.encode(bytes)
}

/// A binary field as the page holds it: gzip (which the browser's `DecompressionStream`
/// inflates), then base64.
fn pack(bytes: &[u8]) -> String {
    use std::io::Write;
    let mut z = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    z.write_all(bytes).expect("writing to memory");
    b64(&z.finish().expect("writing to memory"))
}

/// `int16` codes (little-endian, `stride` codes a frame) as frame-to-frame differences,
/// wrapping: smooth motion gives small differences, which gzip packs far tighter than the
/// codes (a 3 000-frame two-model whole-body page: 13.9 MB as codes). Exact and invertible
/// ([`unpack_frames`]); missing codes survive the round trip like any other.
fn delta_frames(mut bytes: Vec<u8>, stride: usize) -> Vec<u8> {
    let n = bytes.len() / 2;
    if stride == 0 {
        return bytes;
    }
    for i in (stride..n).rev() {
        let a = i16::from_le_bytes([bytes[2 * i], bytes[2 * i + 1]]);
        let b = i16::from_le_bytes([bytes[2 * (i - stride)], bytes[2 * (i - stride) + 1]]);
        let d = a.wrapping_sub(b).to_le_bytes();
        bytes[2 * i] = d[0];
        bytes[2 * i + 1] = d[1];
    }
    bytes
}

/// The `int16` codes of a frame-differenced field of a [`View`] (`poses`: `stride` = links ×
/// 7; `measured`, `markers`: labels × 3), summed back frame by frame as the page does.
///
/// # Errors
/// As [`unpack`].
pub fn unpack_frames(s: &str, stride: usize) -> Result<Vec<i16>, String> {
    let bytes = unpack(s)?;
    let mut v: Vec<i16> = bytes
        .chunks_exact(2)
        .map(|c| i16::from_le_bytes([c[0], c[1]]))
        .collect();
    if stride > 0 {
        for i in stride..v.len() {
            v[i] = v[i].wrapping_add(v[i - stride]);
        }
    }
    Ok(v)
}

/// The bytes of a binary field of a [`View`] (base64 of gzip; tests, tools).
///
/// # Errors
/// When the text is not base64 of a gzip stream.
pub fn unpack(s: &str) -> Result<Vec<u8>, String> {
    use base64::Engine;
    use std::io::Read;
    let z = base64::engine::general_purpose::STANDARD
        .decode(s)
        .map_err(|e| e.to_string())?;
    let mut out = Vec::new();
    flate2::read::GzDecoder::new(z.as_slice())
        .read_to_end(&mut out)
        .map_err(|e| format!("not gzip: {e}"))?;
    Ok(out)
}

/// What [`build`] computes per run before quantising.
struct RawRun {
    poses: Vec<Option<Iso3>>,
    measured: Vec<Option<Vec3>>,
    markers: Vec<Option<Vec3>>,
}

/// Builds the view of one trial solved by one or more models (which must cover the same
/// frames): forward kinematics of every solved frame, quantised.
///
/// # Errors
/// [`ViewError`] when no run is given, the runs' frames differ, or nothing is finite.
pub fn build(title: &str, runs: &[ViewRun]) -> Result<View, ViewError> {
    let first = runs.first().ok_or(ViewError::NoRun)?;
    let nf = first.solution.frames.len();
    for r in runs {
        if r.solution.frames.len() != nf {
            return Err(ViewError::FrameMismatch {
                first: first.name.into(),
                first_frames: nf,
                model: r.name.into(),
                frames: r.solution.frames.len(),
            });
        }
    }
    let time: Vec<Real> = first.solution.frames.iter().map(|f| f.time).collect();
    // Pass 1: FK and the world positions, kept for quantising once the extent is known.
    let mut raw = Vec::with_capacity(runs.len());
    let mut axes_out = Vec::with_capacity(runs.len());
    let mut extent = quant::Extent::default();
    for r in runs {
        let fig = r.figure;
        let mut data = fig.data();
        let axes = figure_axes(fig);
        let nl = fig.links().len();
        let nm = r.map.pairs.len();
        let mut rr = RawRun {
            poses: Vec::with_capacity(nf * nl),
            measured: Vec::with_capacity(nf * nm),
            markers: Vec::with_capacity(nf * nm),
        };
        let mut axis_data: Vec<u8> = Vec::with_capacity(nf * axes.len() * 48);
        for (f, fr) in r.solution.frames.iter().enumerate() {
            let q = &r.solution.q[f];
            let solved = q.len() == fig.nq() && q.iter().all(|v| v.is_finite());
            if solved {
                forward_kinematics(fig, &mut data, q);
            }
            for l in 0..nl {
                let p = solved.then(|| data.world_from_link(LinkId(l as u32)));
                if let Some(p) = &p {
                    extent.add(&p.translation.vector);
                }
                rr.poses.push(p);
            }
            let k = fr
                .frame
                .checked_sub(r.traj.first_sample)
                .filter(|&k| k < r.traj.num_samples())
                .ok_or_else(|| ViewError::FrameOutside {
                    model: r.name.into(),
                    frame: fr.frame,
                    first: r.traj.first_sample,
                    samples: r.traj.num_samples(),
                })?;
            for pair in &r.map.pairs {
                let m = r
                    .traj
                    .get(k, pair.point)
                    .map(|x| (r.world_from_lab * nalgebra::Point3::from(x)).coords)
                    .filter(|x| x.iter().all(|v| v.is_finite()));
                if let Some(m) = &m {
                    extent.add(m);
                }
                rr.measured.push(m);
                let x = solved.then(|| data.marker(pair.marker));
                if let Some(x) = &x {
                    extent.add(x);
                }
                rr.markers.push(x);
            }
            for (joint, c, _) in &axes {
                let a = if solved {
                    joint_axis(fig, &data, *joint, *c)
                } else {
                    None
                };
                let (p, u) = a.unwrap_or((Vec3::repeat(Real::NAN), Vec3::repeat(Real::NAN)));
                for v in p.iter().chain(u.iter()) {
                    axis_data.extend_from_slice(&v.to_le_bytes());
                }
            }
        }
        raw.push(rr);
        axes_out.push((axes, axis_data));
    }
    let quantisation = extent.quantisation().ok_or(ViewError::Empty)?;
    let floor_y = raw
        .iter()
        .flat_map(|r| r.measured.iter().flatten().map(|p| p.y))
        .fold(Real::INFINITY, Real::min);
    let floor_y = if floor_y.is_finite() {
        floor_y
    } else {
        extent.min.y
    };
    let mut models = Vec::with_capacity(runs.len());
    for (i, ((r, rr), (axes, axis_data))) in runs.iter().zip(raw).zip(axes_out).enumerate() {
        let labels: Vec<String> = r.map.pairs.iter().map(|p| p.label.clone()).collect();
        let mut poses = Vec::with_capacity(rr.poses.len() * 14);
        for p in &rr.poses {
            quantisation.push_pose(&mut poses, p.as_ref());
        }
        let mut measured = Vec::with_capacity(rr.measured.len() * 6);
        for m in &rr.measured {
            quantisation.push_point(&mut measured, m.as_ref());
        }
        let mut markers = Vec::with_capacity(rr.markers.len() * 6);
        for m in &rr.markers {
            quantisation.push_point(&mut markers, m.as_ref());
        }
        let s = r.solution;
        let mut errors = Vec::with_capacity(nf * labels.len() * 2);
        for f in 0..nf {
            for (j, _) in labels.iter().enumerate() {
                let e = s.errors.get(f).and_then(|row| row.get(j)).copied();
                errors.extend_from_slice(&quant::error_code(e).to_le_bytes());
            }
        }
        let rms_mm = s
            .frames
            .iter()
            .map(|f| {
                (f.status == crate::ik::FrameStatus::Solved && f.rms.is_finite())
                    .then_some((f.rms * 1e3) as f32)
            })
            .collect();
        let marker_rms: Vec<Option<Real>> = s
            .marker_rms()
            .into_iter()
            .map(|v| v.is_finite().then_some(v * 1e3))
            .collect();
        let poor = poor_markers(&marker_rms);
        let swaps = r
            .label_swaps
            .iter()
            .map(|w| ViewSwap {
                labels: w
                    .labels
                    .iter()
                    .filter_map(|l| labels.iter().position(|x| x == l))
                    .collect(),
                from: w.time,
                until: w.until_time,
                jump_mm: w.jump_mm,
            })
            .collect();
        let curves = curves(s, &axes);
        let nm3 = labels.len() * 3;
        models.push(ViewModel {
            name: r.name.into(),
            colour: hex(super::plots::model_colour(i)),
            links: links(r.figure),
            labels,
            poses: pack(&delta_frames(poses, r.figure.links().len() * 7)),
            measured: pack(&delta_frames(measured, nm3)),
            markers: pack(&delta_frames(markers, nm3)),
            errors: pack(&errors),
            rms_mm,
            marker_rms_mm: marker_rms.iter().map(|v| v.map(|v| v as f32)).collect(),
            poor,
            swaps,
            axes: axes.into_iter().map(|(_, _, a)| a).collect(),
            axis_data: pack(&axis_data),
            curves,
        });
    }
    Ok(View {
        version: 1,
        title: title.into(),
        time,
        quantisation,
        floor_y,
        models,
        residual_plot: None,
    })
}

/// The poorly fitted markers: RMS ≥ [`POOR_FACTOR`] × the median and ≥ [`POOR_MIN_MM`].
fn poor_markers(rms_mm: &[Option<Real>]) -> Vec<usize> {
    let mut v: Vec<Real> = rms_mm.iter().flatten().copied().collect();
    if v.is_empty() {
        return Vec::new();
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let median = v[v.len() / 2];
    let limit = (POOR_FACTOR * median).max(POOR_MIN_MM);
    rms_mm
        .iter()
        .enumerate()
        .filter(|(_, r)| r.is_some_and(|r| r >= limit))
        .map(|(i, _)| i)
        .collect()
}

/// The primary coordinates of the drawn axes, once each, in degrees or metres.
fn curves(s: &TrialSolution, axes: &[(LinkId, crate::model::CoordId, ViewAxis)]) -> Vec<ViewCurve> {
    let mut out: Vec<ViewCurve> = Vec::new();
    for (_, _, a) in axes {
        if out.iter().any(|c| c.name == a.coordinate) {
            continue;
        }
        let Some(c) = s.coordinates.iter().position(|n| *n == a.coordinate) else {
            continue;
        };
        let angle = s.quantities[c] == crate::model::Quantity::Angle;
        let mut bytes = Vec::with_capacity(s.q.len() * 4);
        for row in &s.q {
            let v = row.get(c).copied().unwrap_or(Real::NAN);
            let v = if angle { v.to_degrees() } else { v };
            bytes.extend_from_slice(&(v as f32).to_le_bytes());
        }
        out.push(ViewCurve {
            name: a.coordinate.clone(),
            unit: if angle { "deg" } else { "m" }.into(),
            values: pack(&bytes),
        });
    }
    out
}

/// The axes of a model at frame `f` from its `axis_data` ([`ViewModel::axis_data`]): per axis
/// the point and the direction, as written into the page.
///
/// # Errors
/// When the field is not base64 or too short.
pub fn decode_axes(m: &ViewModel, f: usize) -> Result<Vec<(Vec3, Vec3)>, String> {
    let bytes = unpack(&m.axis_data)?;
    let n = m.axes.len();
    let start = f * n * 48;
    let chunk = bytes
        .get(start..start + n * 48)
        .ok_or_else(|| format!("frame {f} is past the axis data ({} bytes)", bytes.len()))?;
    let v: Vec<Real> = chunk
        .chunks_exact(8)
        .map(|b| Real::from_le_bytes(b.try_into().expect("8 bytes")))
        .collect();
    Ok(v.chunks_exact(6)
        .map(|a| (Vec3::new(a[0], a[1], a[2]), Vec3::new(a[3], a[4], a[5])))
        .collect())
}

/// Reads the [`View`] embedded in a page written by [`view_html`] or [`view_section`].
///
/// # Errors
/// When the page holds no view or its JSON does not parse.
pub fn view_from_html(html: &str) -> Result<View, String> {
    let start_tag = format!(
        "<script type=\"application/json\" id=\"{}\">",
        page::DATA_ID
    );
    let a = html.find(&start_tag).ok_or("the page holds no view data")? + start_tag.len();
    let b = html[a..]
        .find("</script>")
        .ok_or("the view data is not closed")?
        + a;
    serde_json::from_str(&html[a..b].replace("<\\/", "</")).map_err(|e| e.to_string())
}
