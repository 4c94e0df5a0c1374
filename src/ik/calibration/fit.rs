//! Setting up the calibration problem for a set of frames, solving it with the block-arrow LM
//! and reporting: shared by the static calibration (one averaged frame) and the motion
//! calibration (about 40 frames of the trial).

use std::collections::HashMap;
use std::time::Instant;

use anatomik_solvers::arrow::{ArrowLm, ArrowProblem, ArrowWorkspace};
use anatomik_solvers::{Bounds, IterationState, Loss, ObserverAction, Termination};
use nalgebra::{DVector, Point3};

use super::problem::{CalObs, CalibrationProblem, ProblemParts};
use super::{
    Calibration, CalibrationError, CalibrationOptions, CalibrationReport, CalibrationSource,
    JointCentreFit, MarkerFit, MeasuredScale, SegmentScale,
};
use crate::ik::markerset::{MarkerMap, MarkerSet};
use crate::ik::trial::{FrameStatus, IkError, IkOptions, solve_trial};
use crate::io::MarkerTrajectories;
use crate::kinematics::forward_kinematics;
use crate::math::{Iso3, Real, Vec3};
use crate::model::{Figure, MarkerId, ModelFile};

/// The frames one calibration fits.
pub(crate) struct FitFrames<'a> {
    /// The frames, in the lab: the averaged static frame, or the frames picked from a motion.
    pub traj: &'a MarkerTrajectories,
    /// Each frame's index in the trial's file.
    pub index: Vec<usize>,
    /// The window they came from, `[start, end)` in the trial's file, and its times.
    pub window: [usize; 2],
    pub time: [Real; 2],
    pub source: CalibrationSource,
    /// The robust loss of the marker residuals.
    pub loss: Loss,
}

/// Everything a calibration sets up before solving: the problem, its start and its bounds.
#[derive(Debug)]
pub struct CalibrationSetup {
    /// Marker-pair measurements applied.
    pub measured: Vec<MeasuredScale>,
    /// The problem.
    pub problem: CalibrationProblem,
    /// Start parameters `[q_0 … q_{K−1}, σ, c, δ]`.
    pub x0: DVector<Real>,
    /// Bounds.
    pub bounds: Bounds,
    /// The marker map against the generic figure (the markers observed in the frames).
    pub map: MarkerMap,
    /// The file index of each frame in the problem (frames whose initial pose could not be
    /// found are left out).
    pub frame_index: Vec<usize>,
}

/// Scale factors from the marker set's measurements, averaged over the frames.
pub(crate) fn measure_scales(
    generic: &Figure,
    set: &MarkerSet,
    traj: &MarkerTrajectories,
    map: &MarkerMap,
    world_from_lab: &Iso3,
) -> Result<Vec<MeasuredScale>, CalibrationError> {
    let mut data = generic.data();
    let q: Vec<Real> = generic.default_q().iter().copied().collect();
    forward_kinematics(generic, &mut data, &q);
    let mut out = Vec::new();
    for m in &set.measurements {
        let mut ratios = Vec::new();
        let mut pairs_used = 0;
        for [a, b] in &m.pairs {
            let id = |n: &str| {
                generic
                    .marker_id(n)
                    .map_err(|_| CalibrationError::Unsupported {
                        element: format!("measurement {:?}", m.name),
                        reason: format!("model {:?} has no marker {n:?}", generic.name()),
                    })
            };
            let (ia, ib) = (id(a)?, id(b)?);
            let model = (data.marker(ia) - data.marker(ib)).norm();
            if model <= 0.0 {
                continue;
            }
            let point = |i: MarkerId| map.pairs.iter().find(|p| p.marker == i).map(|p| p.point);
            let (Some(pa), Some(pb)) = (point(ia), point(ib)) else {
                continue;
            };
            let before = ratios.len();
            for f in 0..traj.num_samples() {
                if let (Some(ya), Some(yb)) = (traj.get(f, pa), traj.get(f, pb)) {
                    let (ya, yb) = (
                        world_from_lab * Point3::from(ya),
                        world_from_lab * Point3::from(yb),
                    );
                    ratios.push((ya - yb).norm() / model);
                }
            }
            pairs_used += usize::from(ratios.len() > before);
        }
        if ratios.is_empty() {
            continue;
        }
        out.push(MeasuredScale {
            name: m.name.clone(),
            links: m.links.clone(),
            pairs_used,
            scale: ratios.iter().sum::<Real>() / ratios.len() as Real,
        });
    }
    Ok(out)
}

/// Each side's foot links (`talus_X`, `calcaneus_X` or `calcn_X`, `toes_X`), as groups.
fn foot_groups(links: &[String]) -> Vec<Vec<String>> {
    let mut by_side: Vec<(String, Vec<String>)> = Vec::new();
    for n in links {
        let Some((stem, side)) = n.rsplit_once('_') else {
            continue;
        };
        if !matches!(stem, "talus" | "calcaneus" | "calcn" | "toes") {
            continue;
        }
        match by_side.iter_mut().find(|(s, _)| s == side) {
            Some((_, g)) => g.push(n.clone()),
            None => by_side.push((side.to_owned(), vec![n.clone()])),
        }
    }
    by_side
        .into_iter()
        .map(|(_, g)| g)
        .filter(|g| g.len() > 1)
        .collect()
}

/// Checks that every length the scale Jacobian assumes linear in a scale factor is scaled:
/// no primary-coordinate translations and no free joints below the root.
fn check_supported(file: &ModelFile) -> Result<(), CalibrationError> {
    let coupled = super::scale::coupled_lengths(file);
    for l in file.links.iter().filter(|l| l.parent.is_some()) {
        for m in &l.joint.motions {
            let by_coupled = m.coordinate.as_ref().is_some_and(|c| coupled.contains(c));
            let primary_translation =
                m.translation.is_some() && m.coupling.is_none() && !by_coupled;
            if primary_translation || m.free.is_some() {
                return Err(CalibrationError::Unsupported {
                    element: format!("link {:?} › joint {:?}", l.name, l.joint.name),
                    reason: "a translation driven by a primary coordinate below the root cannot be scaled".into(),
                });
            }
        }
    }
    Ok(())
}

/// Sets up the calibration of `model` on `frames` (see [`calibrate`](super::calibrate)).
pub(crate) fn setup(
    model: &ModelFile,
    frames: &FitFrames<'_>,
    set: &MarkerSet,
    world_from_lab: &Iso3,
    options: &CalibrationOptions,
) -> Result<CalibrationSetup, CalibrationError> {
    check_supported(model)?;
    let (lo, hi) = options.scale_bounds;
    if !(lo > 0.0 && lo <= options.initial_scale && options.initial_scale <= hi) {
        return Err(CalibrationError::Options(format!(
            "scale bounds ({lo}, {hi}) must be positive and hold the initial scale {}",
            options.initial_scale
        )));
    }
    let traj = frames.traj;
    let k_all = traj.num_samples();
    let (generic, _) = model.build("<generic model>")?;
    let map = set.resolve(&generic, &traj.labels, "<marker set>")?;
    // A marker counts when it is present in at least a quarter of the frames.
    let need = k_all.div_ceil(4).max(1);
    let present: Vec<_> = map
        .pairs
        .iter()
        .filter(|p| {
            (0..k_all)
                .filter(|&f| traj.get(f, p.point).is_some())
                .count()
                >= need
        })
        .cloned()
        .collect();
    if present.len() < 4 {
        return Err(CalibrationError::TooFewMarkers {
            present: present.len(),
            needed: 4,
        });
    }
    let map_present = MarkerMap {
        pairs: present.clone(),
        unused_labels: map.unused_labels.clone(),
        absent_labels: map.absent_labels.clone(),
    };
    let measured = measure_scales(&generic, set, traj, &map, world_from_lab)?;
    let mut initial_scales = options.initial_scales.clone();
    let mut fixed_scales = options.fixed_scales.clone();
    for m in &measured {
        for l in &m.links {
            initial_scales.insert(l.clone(), m.scale);
            fixed_scales.push(l.clone());
        }
    }
    let link_names: Vec<String> = generic.links().iter().map(|l| l.name.clone()).collect();
    let scale0: Vec<Real> = link_names
        .iter()
        .map(|n| {
            initial_scales
                .get(n)
                .copied()
                .unwrap_or(options.initial_scale)
        })
        .collect();
    if let Some(s) = scale0.iter().find(|s| !(s.is_finite() && **s > 0.0)) {
        return Err(CalibrationError::Options(format!(
            "an initial scale factor {s} is not finite and positive"
        )));
    }

    // Initial poses: the generic figure at the initial scales, by IK of each frame.
    let start_fig = generic
        .scaled(&scale0, &[])
        .map_err(|e| CalibrationError::Options(e.to_string()))?;
    // One frame (a static average) is solved cold and retried from every start; the frames
    // of a motion are far apart in pose, so each starts warm from the last and is retried
    // cold only when the warm start fits badly (the trial solver's rule).
    let ik = IkOptions {
        retry_rms: if k_all == 1 {
            0.0
        } else {
            IkOptions::default().retry_rms
        },
        deadline: options.deadline,
        ..IkOptions::default()
    };
    let sol = solve_trial(
        &start_fig,
        traj,
        &map_present,
        world_from_lab,
        0..k_all,
        &ik,
        &mut |_| {},
    )
    .map_err(|e| match e {
        IkError::TimedOut { .. } => CalibrationError::TimedOut {
            stage: match frames.source {
                CalibrationSource::Static => "the initial IK solve of the static pose".into(),
                CalibrationSource::Motion => {
                    "the initial IK solve of the calibration frames".into()
                }
            },
        },
        e => CalibrationError::InitialPose(e.to_string()),
    })?;
    let kept: Vec<usize> = (0..k_all)
        .filter(|&f| sol.frames[f].status == FrameStatus::Solved)
        .collect();
    if kept.is_empty() {
        return Err(CalibrationError::InitialPose(format!(
            "{:?}",
            sol.frames[0].status
        )));
    }

    let free: Vec<usize> = (0..generic.nq())
        .filter(|&c| !generic.coordinates()[c].locked)
        .collect();
    // Scale parameters: links not fixed by the options, groups sharing one.
    let mut groups = options.groups.clone();
    if options.tie_feet {
        groups.extend(foot_groups(&link_names));
    }
    let group_of = |n: &str| groups.iter().position(|g| g.iter().any(|m| m == n));
    let mut scale_param = vec![None; link_names.len()];
    let mut group_param: HashMap<usize, usize> = HashMap::new();
    let mut param_scale0 = Vec::new();
    for (l, n) in link_names.iter().enumerate() {
        if fixed_scales.contains(n) {
            continue;
        }
        let p = match group_of(n) {
            Some(g) => *group_param.entry(g).or_insert_with(|| {
                param_scale0.push(scale0[l]);
                param_scale0.len() - 1
            }),
            None => {
                param_scale0.push(scale0[l]);
                param_scale0.len() - 1
            }
        };
        scale_param[l] = Some(p);
    }
    let n_scales = param_scale0.len();
    // Joint-origin corrections (functional joint centres): the joints whose parent is a root
    // link, when asked for, some observed marker lies below them, and the frames are a motion
    // (a static pose does not determine a joint centre).
    let mut observed_below = vec![false; link_names.len()];
    for p in &present {
        let mut l = Some(generic.markers()[p.marker.index()].link);
        while let Some(k) = l {
            observed_below[k.index()] = true;
            l = generic.links()[k.index()].parent;
        }
    }
    let mut shift_param = vec![None; link_names.len()];
    let mut n_shifts = 0;
    if options.joint_centres && frames.source == CalibrationSource::Motion {
        for (l, link) in generic.links().iter().enumerate() {
            let Some(parent) = link.parent else { continue };
            if generic.links()[parent.index()].parent.is_none() && observed_below[l] {
                shift_param[l] = Some(n_scales + n_shifts);
                n_shifts += 3;
            }
        }
    }
    let len = super::scale::length_unit(model);
    let file_index: HashMap<&str, usize> = model
        .markers
        .iter()
        .enumerate()
        .map(|(i, m)| (m.name.as_str(), i))
        .collect();
    let mean_w = present.iter().map(|p| p.weight).sum::<Real>() / present.len() as Real;
    let mut n_delta = 0;
    let mut obs = Vec::new();
    for p in &present {
        let mk = &generic.markers()[p.marker.index()];
        let fixed = set
            .fixed
            .iter()
            .find(|(n, _)| *n == mk.name)
            .map_or(mk.fixed, |(_, f)| *f);
        let delta = (!fixed).then(|| {
            n_delta += 3;
            n_scales + n_shifts + n_delta - 3
        });
        let fi = file_index[mk.name.as_str()];
        obs.push(CalObs {
            marker: p.marker,
            file_index: fi,
            link: mk.link,
            anatomical: Vec3::from(model.markers[fi].offset) * len,
            sqrt_w: (p.weight / mean_w).sqrt(),
            delta,
            fixed,
            label: p.label.clone(),
        });
    }
    let targets: Vec<Vec<Option<Vec3>>> = kept
        .iter()
        .map(|&f| {
            present
                .iter()
                .map(|p| {
                    traj.get(f, p.point)
                        .map(|y| (world_from_lab * Point3::from(y)).coords)
                })
                .collect()
        })
        .collect();
    let k = kept.len();
    let w = if options.priors_per_frame {
        (k as Real).sqrt()
    } else {
        1.0
    };
    let q_template: Vec<Real> = generic.default_q().iter().copied().collect();
    let problem = CalibrationProblem::new(ProblemParts {
        base: model.clone(),
        generic: generic.clone(),
        free: free.clone(),
        q: q_template,
        scale_param,
        scale0: scale0.clone(),
        param_scale0: param_scale0.clone(),
        shift_param,
        n_shifts,
        n_delta,
        obs,
        targets,
        priors: [
            options.scale_prior * w,
            options.centre_prior * w,
            options.offset_prior * w,
        ],
    });
    let layout = problem.layout().clone();
    let n = layout.num_params();
    let mut x0 = DVector::zeros(n);
    let (qlo, qhi) = generic.bounds();
    let mut lower = DVector::from_element(n, -Real::INFINITY);
    let mut upper = DVector::from_element(n, Real::INFINITY);
    for (b, &f) in kept.iter().enumerate() {
        let o = layout.block_params(b).start;
        for (p, &c) in free.iter().enumerate() {
            let q0 = sol.q[f][c];
            x0[o + p] = q0;
            lower[o + p] = qlo[c].min(q0);
            upper[o + p] = qhi[c].max(q0);
        }
    }
    let s0 = layout.shared_params().start;
    for (sp, v) in param_scale0.iter().enumerate() {
        x0[s0 + sp] = *v;
        lower[s0 + sp] = lo;
        upper[s0 + sp] = hi;
    }
    for t in n_scales..n_scales + n_shifts {
        lower[s0 + t] = -options.centre_bound;
        upper[s0 + t] = options.centre_bound;
    }
    for t in n_scales + n_shifts..n_scales + n_shifts + n_delta {
        lower[s0 + t] = -options.offset_bound;
        upper[s0 + t] = options.offset_bound;
    }
    let bounds = Bounds::new(lower, upper).map_err(|e| CalibrationError::Options(e.to_string()))?;
    Ok(CalibrationSetup {
        measured,
        problem,
        x0,
        bounds,
        map: map_present,
        frame_index: kept.iter().map(|&f| frames.index[f]).collect(),
    })
}

/// Sets up and solves the calibration on `frames`, and reports.
pub(crate) fn fit(
    model: &ModelFile,
    frames: &FitFrames<'_>,
    set: &MarkerSet,
    world_from_lab: &Iso3,
    options: &CalibrationOptions,
) -> Result<Calibration, CalibrationError> {
    let start = Instant::now();
    let CalibrationSetup {
        measured,
        mut problem,
        mut x0,
        bounds,
        map,
        frame_index,
    } = setup(model, frames, set, world_from_lab, options)?;
    let config = anatomik_solvers::LmConfig {
        loss: frames.loss,
        loss_block_size: 3,
        ..options.solver
    };
    let lm = ArrowLm::new(config).map_err(|e| CalibrationError::Options(e.to_string()))?;
    let mut ws = ArrowWorkspace::new(problem.layout());
    let deadline = options.deadline;
    let rep = lm.minimize_observed(
        &mut problem,
        &mut x0,
        Some(&bounds),
        &mut ws,
        &mut |_: &IterationState<'_>| {
            if deadline.is_some_and(|d| Instant::now() >= d) {
                ObserverAction::Stop
            } else {
                ObserverAction::Continue
            }
        },
    );
    if rep.termination == Termination::StoppedByObserver {
        return Err(CalibrationError::TimedOut {
            stage: format!("the calibration fit (after {} iterations)", rep.iterations),
        });
    }
    let errors = problem
        .errors_at(&x0)
        .map_err(|_| CalibrationError::Options("the solution does not evaluate".into()))?;
    let (scales, shifts) = problem.geometry_at(&x0);
    let mut file = problem.model_at(&x0);
    if let Some(h) = options.height {
        file.figure.height = Some(h / problem.len);
    }
    if let Some(m) = options.mass {
        file.figure.mass = Some(m);
    }
    file.figure.description = format!("{} {}", file.figure.description, super::CALIBRATED_MARK)
        .trim()
        .to_owned();
    let generic = &problem.generic;
    let mut observed = vec![false; generic.links().len()];
    for o in &problem.obs {
        let mut l = Some(o.link);
        while let Some(k) = l {
            observed[k.index()] = true;
            l = problem.parents[k.index()];
        }
    }
    let rms = |v: &[Real]| {
        let v: Vec<Real> = v.iter().copied().filter(|e| e.is_finite()).collect();
        if v.is_empty() {
            Real::NAN
        } else {
            (v.iter().map(|e| e * e).sum::<Real>() / v.len() as Real).sqrt()
        }
    };
    let outlier_scale = frames.loss.scale().map(|c| 3.0 * c);
    let mut outliers = 0;
    let mut markers = Vec::new();
    for (i, o) in problem.obs.iter().enumerate() {
        let e: Vec<Real> = errors.iter().map(|f| f[i]).collect();
        if let Some(c) = outlier_scale {
            outliers += e.iter().filter(|v| v.is_finite() && **v > c).count();
        }
        let mk = &generic.markers()[o.marker.index()];
        let s = scales[o.link.index()];
        let offset = o.anatomical * s + problem.delta_at(&x0, o);
        markers.push(MarkerFit {
            name: mk.name.clone(),
            label: o.label.clone(),
            link: generic.links()[o.link.index()].name.clone(),
            fixed: o.fixed,
            offset: offset.into(),
            anatomical_offset: o.anatomical.into(),
            moved_mm: (offset - o.anatomical * s).norm() * 1e3,
            residual_mm: rms(&e) * 1e3,
        });
    }
    let all: Vec<Real> = errors.iter().flatten().copied().collect();
    let fixed_errors: Vec<Real> = errors
        .iter()
        .flat_map(|f| {
            f.iter()
                .zip(&problem.obs)
                .filter(|(_, o)| o.fixed)
                .map(|(e, _)| *e)
        })
        .collect();
    let worst = markers
        .iter()
        .max_by(|a, b| a.residual_mm.total_cmp(&b.residual_mm))
        .expect("markers present");
    let joint_centres = generic
        .links()
        .iter()
        .enumerate()
        .filter(|(l, _)| problem.shift_param[*l].is_some())
        .map(|(l, link)| {
            let s_parent = link.parent.map_or(1.0, |p| scales[p.index()]);
            let moved = shifts[l] * s_parent;
            JointCentreFit {
                joint: generic.joints()[l].name.clone(),
                parent: link
                    .parent
                    .map(|p| generic.links()[p.index()].name.clone())
                    .unwrap_or_default(),
                shift_mm: (moved * 1e3).into(),
                moved_mm: moved.norm() * 1e3,
                at_bound: (0..3).any(|a| (shifts[l][a].abs() - options.centre_bound).abs() <= 1e-9),
            }
        })
        .collect();
    let q0 = problem.configuration(&x0, 0);
    let report = CalibrationReport {
        model: model.figure.name.clone(),
        source: frames.source,
        frames: frames.window,
        time: frames.time,
        frame_indices: frame_index,
        markers_used: markers.len(),
        rms_mm: rms(&all) * 1e3,
        fixed_rms_mm: rms(&fixed_errors) * 1e3,
        max_mm: worst.residual_mm,
        worst: worst.name.clone(),
        scales: generic
            .links()
            .iter()
            .enumerate()
            .map(|(l, link)| SegmentScale {
                link: link.name.clone(),
                scale: scales[l],
                observed: observed[l],
            })
            .collect(),
        pose: problem
            .free
            .iter()
            .map(|&c| (generic.coordinates()[c].name.clone(), q0[c]))
            .collect(),
        markers,
        joint_centres,
        iterations: rep.iterations,
        termination: format!("{:?}", rep.termination),
        loss: loss_name(frames.loss),
        outlier_observations: outliers,
        absent_labels: map.absent_labels.clone(),
        measurements: measured,
        functional: Vec::new(),
        seconds: start.elapsed().as_secs_f64(),
    };
    Ok(Calibration {
        model: file,
        report,
    })
}

/// `linear`, `cauchy:20` (scale in mm), … as `solve --loss` writes them.
pub(crate) fn loss_name(loss: Loss) -> String {
    match loss {
        Loss::Linear => "linear".into(),
        Loss::Huber { scale } => format!("huber:{}", scale * 1e3),
        Loss::SoftL1 { scale } => format!("soft-l1:{}", scale * 1e3),
        Loss::Cauchy { scale } => format!("cauchy:{}", scale * 1e3),
    }
}
