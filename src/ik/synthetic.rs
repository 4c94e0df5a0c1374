//! Synthetic walking trials with ground truth: realistic joint-angle curves (a few Fourier
//! terms of published normal gait), markers by forward kinematics, Gaussian noise and gaps,
//! all from a fixed seed.
//!
//! The curves are sampled every 5 % of the gait cycle from typical normal adult gait (Perry &
//! Burnfield 2010; Winter 1991) and reduced to their first five harmonics. The left leg is the
//! right leg half a cycle later. Whole-body figures also swing their arms (the shoulder ±15°
//! about 5° of flexion, opposite to the leg of its side, and the elbow 12–28°, a normal-speed arm
//! swing), hold their forearms neutral, and counter-rotate the trunk against the pelvis (±4°) with
//! the head steadying (±2°).

use nalgebra::UnitQuaternion;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::io::{LengthUnit, MarkerTrajectories, PointKind, UnitSource, UpAxis};
use crate::kinematics::{forward_kinematics, secondary_values};
use crate::limits::{MAX_SYNTH_BYTES, format_bytes};
use crate::math::{DEG, Real, Vec3};
use crate::model::{Figure, Quantity};

/// Options of a synthetic trial.
#[derive(Clone, Debug, PartialEq)]
pub struct SynthOptions {
    /// Duration (s).
    pub seconds: Real,
    /// Sample rate (Hz).
    pub rate_hz: Real,
    /// Gait cycle duration (s).
    pub cycle_s: Real,
    /// Walking speed along world X (m/s).
    pub speed: Real,
    /// Standard deviation of the Gaussian noise per coordinate (m).
    pub noise: Real,
    /// Fraction of marker samples removed, in gaps of 1–`max_gap` frames.
    pub gap_fraction: Real,
    /// Longest gap (frames).
    pub max_gap: usize,
    /// Random seed.
    pub seed: u64,
}

impl Default for SynthOptions {
    fn default() -> Self {
        SynthOptions {
            seconds: 3.0,
            rate_hz: 100.0,
            cycle_s: 1.1,
            speed: 1.3,
            noise: 0.001,
            gap_fraction: 0.05,
            max_gap: 20,
            seed: 2026,
        }
    }
}

/// Why a synthetic trial cannot be made.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SynthError {
    /// A duration, rate or cycle that is not a positive finite number.
    #[error("synthetic trial: {field} is {value}; it must be a positive finite number")]
    InvalidOption {
        /// The option (`seconds`, `rate_hz`, `cycle_s`).
        field: &'static str,
        /// Its value.
        value: Real,
    },
    /// The trial would take more memory than [`MAX_SYNTH_BYTES`]; checked before anything is
    /// allocated.
    #[error(
        "synthetic trial of {frames} frames × {markers} markers would need {}, more than the {} \
         limit; ask for fewer seconds or a lower rate",
        format_bytes(*.bytes),
        format_bytes(*.limit)
    )]
    TooLarge {
        /// Frames asked for (seconds × rate).
        frames: u64,
        /// Markers of the model.
        markers: usize,
        /// Bytes the trial would take.
        bytes: u64,
        /// The limit.
        limit: u64,
    },
}

/// The number of frames and the bytes a synthetic trial of `fig` takes: the noisy and the clean
/// markers (24 bytes a sample each), their time columns, and one row of true primary
/// coordinates and one of secondary values per frame.
///
/// # Errors
/// [`SynthError::InvalidOption`] for a duration, rate or cycle that is not positive and
/// finite.
pub fn synth_size(fig: &Figure, opts: &SynthOptions) -> Result<(u64, u64), SynthError> {
    for (field, value) in [
        ("seconds", opts.seconds),
        ("rate_hz", opts.rate_hz),
        ("cycle_s", opts.cycle_s),
    ] {
        if !(value.is_finite() && value > 0.0) {
            return Err(SynthError::InvalidOption { field, value });
        }
    }
    let frames = (opts.seconds * opts.rate_hz).round().max(1.0);
    let nsec = {
        let mut data = fig.data();
        forward_kinematics(fig, &mut data, fig.default_q().as_slice());
        secondary_values(fig, &data).len()
    };
    let vec = std::mem::size_of::<Vec<Real>>();
    let per_frame = 2 * fig.markers().len() * std::mem::size_of::<Vec3>()
        + 2 * std::mem::size_of::<Real>()
        + 2 * vec
        + (fig.nq() + nsec) * std::mem::size_of::<Real>();
    let bytes = frames * per_frame as Real;
    // `as` saturates: 1e30 frames are u64::MAX.
    Ok((frames as u64, bytes as u64))
}

/// A synthetic trial and its ground truth.
#[derive(Clone, Debug)]
pub struct SyntheticTrial {
    /// Noisy, gappy markers (world frame, Y up, metres), labelled with the model's marker names.
    pub markers: MarkerTrajectories,
    /// The same markers without noise or gaps.
    pub clean: MarkerTrajectories,
    /// Primary coordinate names.
    pub coordinates: Vec<String>,
    /// Their quantities.
    pub quantities: Vec<Quantity>,
    /// Frames × true primary coordinates (SI).
    pub q: Vec<Vec<Real>>,
    /// Secondary quantity names.
    pub secondary_names: Vec<String>,
    /// Frames × true secondary values (SI).
    pub secondary: Vec<Vec<Real>>,
}

/// Normal gait, degrees, every 5 % of the cycle from right heel strike (21 values, the last equal
/// to the first).
const HIP_FLEXION: [Real; 21] = [
    30., 28., 25., 20., 15., 10., 5., 0., -4., -8., -10., -8., -2., 8., 18., 25., 30., 32., 32.,
    31., 30.,
];
const HIP_ADDUCTION: [Real; 21] = [
    0., 3., 6., 7., 6., 5., 4., 3., 2., 0., -3., -6., -8., -7., -5., -3., -1., 0., 0., 0., 0.,
];
const HIP_ROTATION: [Real; 21] = [
    2., 3., 4., 4., 3., 2., 1., 0., -1., -2., -3., -4., -4., -3., -2., -1., 0., 1., 1., 2., 2.,
];
const KNEE_FLEXION: [Real; 21] = [
    5., 12., 18., 16., 11., 7., 5., 4., 6., 12., 22., 38., 54., 62., 60., 50., 36., 22., 10., 4.,
    5.,
];
const ANKLE: [Real; 21] = [
    0., -4., -6., -2., 2., 5., 8., 10., 11., 9., 2., -8., -18., -14., -6., -2., 0., 1., 1., 0., 0.,
];
const SUBTALAR: [Real; 21] = [
    2., -1., -4., -5., -4., -3., -2., -1., 0., 2., 4., 5., 4., 3., 2., 1., 1., 1., 2., 2., 2.,
];
const MTP: [Real; 21] = [
    0., 0., 0., 0., 0., 0., 0., 2., 8., 18., 28., 25., 10., 5., 0., 0., 0., 0., 0., 0., 0.,
];

/// A periodic curve as its first harmonics: `a0 + Σ a_k cos 2πkφ + b_k sin 2πkφ`.
#[derive(Clone, Debug, PartialEq)]
pub struct Fourier {
    a0: Real,
    ab: Vec<(Real, Real)>,
}

impl Fourier {
    /// The discrete Fourier series (first `harmonics`) of samples evenly spaced over one period
    /// (the last sample, equal to the first, is dropped).
    pub fn from_samples(samples: &[Real], harmonics: usize) -> Fourier {
        let n = samples.len() - 1;
        let s = &samples[..n];
        let a0 = s.iter().sum::<Real>() / n as Real;
        let ab = (1..=harmonics)
            .map(|k| {
                let (mut a, mut b) = (0.0, 0.0);
                for (i, v) in s.iter().enumerate() {
                    let w = 2.0 * std::f64::consts::PI * (k * i) as Real / n as Real;
                    a += v * w.cos();
                    b += v * w.sin();
                }
                (2.0 * a / n as Real, 2.0 * b / n as Real)
            })
            .collect();
        Fourier { a0, ab }
    }

    /// Value at phase `phi` (cycles).
    pub fn at(&self, phi: Real) -> Real {
        let mut v = self.a0;
        for (k, (a, b)) in self.ab.iter().enumerate() {
            let w = 2.0 * std::f64::consts::PI * (k + 1) as Real * phi;
            v += a * w.cos() + b * w.sin();
        }
        v
    }
}

/// The ground-truth configuration of the built-in lower-body coordinate names at time `t`
/// (unknown names keep their defaults).
fn gait_pose(fig: &Figure, opts: &SynthOptions, t: Real, curves: &[(&str, Fourier)]) -> Vec<Real> {
    let mut q: Vec<Real> = fig.default_q().iter().copied().collect();
    let phi = t / opts.cycle_s;
    let set = |q: &mut Vec<Real>, name: &str, v: Real| {
        if let Ok(c) = fig.coordinate_id(name) {
            let (lo, hi) = fig.coordinates()[c.index()].range;
            q[c.index()] = v.clamp(lo, hi);
        }
    };
    for (base, f) in curves {
        set(&mut q, &format!("{base}_r"), f.at(phi) * DEG);
        set(&mut q, &format!("{base}_l"), f.at(phi + 0.5) * DEG);
    }
    let tau = 2.0 * std::f64::consts::PI;
    set(&mut q, "pelvis_tx", opts.speed * t);
    set(&mut q, "pelvis_ty", 0.93 + 0.012 * (2.0 * tau * phi).cos());
    set(&mut q, "pelvis_tz", 0.015 * (tau * phi).sin());
    let heading = UnitQuaternion::from_axis_angle(&Vec3::y_axis(), 5.0 * DEG * (tau * phi).sin());
    let list = UnitQuaternion::from_axis_angle(&Vec3::x_axis(), 3.0 * DEG * (tau * phi).cos());
    let tilt = UnitQuaternion::from_axis_angle(
        &Vec3::z_axis(),
        -(10.0 + 2.0 * (2.0 * tau * phi).sin()) * DEG,
    );
    let r = (heading * list * tilt).scaled_axis();
    set(&mut q, "pelvis_rx", r.x);
    set(&mut q, "pelvis_ry", r.y);
    set(&mut q, "pelvis_rz", r.z);
    // The upper body, where the figure has one.
    set(&mut q, "lumbar_rotation", -4.0 * DEG * (tau * phi).sin());
    set(&mut q, "lumbar_extension", -2.0 * DEG);
    set(&mut q, "neck_rotation", 2.0 * DEG * (tau * phi).sin());
    for (side, offset, mirror) in [("r", 0.0, 1.0), ("l", 0.5, -1.0)] {
        let w = tau * (phi + offset);
        let flexion = (5.0 - 15.0 * w.cos()) * DEG;
        let adduction = -6.0 * DEG;
        let rotation = 10.0 * DEG;
        set(&mut q, &format!("shoulder_flexion_{side}"), flexion);
        set(&mut q, &format!("shoulder_adduction_{side}"), adduction);
        set(&mut q, &format!("shoulder_rotation_{side}"), rotation);
        // A rotation-vector shoulder: the same humerus orientation, flexion about Z, then
        // adduction and rotation about the mirrored X and Y (docs/model.md § 3.3).
        let r = (UnitQuaternion::from_axis_angle(&Vec3::z_axis(), flexion)
            * UnitQuaternion::from_axis_angle(&Vec3::x_axis(), mirror * adduction)
            * UnitQuaternion::from_axis_angle(&Vec3::y_axis(), mirror * rotation))
        .scaled_axis();
        for (k, c) in ["x", "y", "z"].iter().enumerate() {
            set(&mut q, &format!("shoulder_r{c}_{side}"), r[k]);
        }
        set(
            &mut q,
            &format!("elbow_flexion_{side}"),
            (20.0 - 8.0 * w.cos()) * DEG,
        );
    }
    q
}

/// Generates a synthetic walking trial from `fig` (its marker names label the trajectories).
///
/// # Errors
/// [`SynthError::InvalidOption`] for a duration, rate or cycle that is not positive and
/// finite; [`SynthError::TooLarge`] when the trial would take more than [`MAX_SYNTH_BYTES`]
/// ([`synth_size`]), before anything is allocated.
///
/// ```
/// use anatomik::ik::synthetic::{SynthError, SynthOptions, synthesize};
/// use anatomik::model::Figure;
///
/// let fig = Figure::builtin("hinge")?;
/// let trial = synthesize(&fig, &SynthOptions { seconds: 0.1, ..SynthOptions::default() })?;
/// assert_eq!(trial.markers.num_samples(), 10);
/// let huge = SynthOptions { seconds: 3600.0, rate_hz: 10_000.0, ..SynthOptions::default() };
/// assert!(matches!(synthesize(&fig, &huge), Err(SynthError::TooLarge { .. })));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn synthesize(fig: &Figure, opts: &SynthOptions) -> Result<SyntheticTrial, SynthError> {
    let (frames, bytes) = synth_size(fig, opts)?;
    if bytes > MAX_SYNTH_BYTES {
        return Err(SynthError::TooLarge {
            frames,
            markers: fig.markers().len(),
            bytes,
            limit: MAX_SYNTH_BYTES,
        });
    }
    let curves: Vec<(&str, Fourier)> = [
        ("hip_flexion", &HIP_FLEXION),
        ("hip_adduction", &HIP_ADDUCTION),
        ("hip_rotation", &HIP_ROTATION),
        ("knee_flexion", &KNEE_FLEXION),
        ("ankle_angle", &ANKLE),
        ("subtalar_angle", &SUBTALAR),
        ("mtp_angle", &MTP),
    ]
    .into_iter()
    .map(|(n, s)| (n, Fourier::from_samples(s, 5)))
    .collect();
    let n = frames as usize;
    let nm = fig.markers().len();
    let mut data = fig.data();
    let mut q_all = Vec::with_capacity(n);
    let mut sec_all = Vec::with_capacity(n);
    let mut positions = Vec::with_capacity(n * nm);
    let mut secondary_names = Vec::new();
    let time: Vec<Real> = (0..n).map(|i| i as Real / opts.rate_hz).collect();
    for &t in &time {
        let q = gait_pose(fig, opts, t, &curves);
        forward_kinematics(fig, &mut data, &q);
        positions.extend_from_slice(data.markers());
        let sec = secondary_values(fig, &data);
        if secondary_names.is_empty() {
            secondary_names = sec.iter().map(|s| s.name.clone()).collect();
        }
        sec_all.push(sec.into_iter().map(|s| s.value).collect());
        q_all.push(q);
    }
    let clean = MarkerTrajectories {
        labels: fig.markers().iter().map(|m| m.name.clone()).collect(),
        kinds: vec![PointKind::Marker; nm],
        rate_hz: opts.rate_hz,
        time,
        positions,
        source_units: UnitSource::File(LengthUnit::M),
        up_axis: UpAxis::Y,
        first_sample: 0,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let mut noisy = clean.clone();
    if opts.noise > 0.0 {
        let normal = Normal::new(0.0, opts.noise).expect("noise is finite and positive");
        for p in &mut noisy.positions {
            for c in p.iter_mut() {
                *c += normal.sample(&mut rng);
            }
        }
    }
    let total = n * nm;
    let target = (opts.gap_fraction.clamp(0.0, 0.9) * total as Real).round() as usize;
    let mut missing = 0;
    let mut guard = 0;
    while missing < target && guard < 100 * total {
        guard += 1;
        let m = rng.random_range(0..nm);
        let len = rng
            .random_range(1..=opts.max_gap.max(1))
            .min(target - missing)
            .max(1);
        let start = rng.random_range(0..n);
        for f in start..(start + len).min(n) {
            let p = &mut noisy.positions[f * nm + m];
            if p.x.is_finite() {
                *p = Vec3::repeat(Real::NAN);
                missing += 1;
            }
        }
    }
    Ok(SyntheticTrial {
        markers: noisy,
        clean,
        coordinates: fig.coordinates().iter().map(|c| c.name.clone()).collect(),
        quantities: fig.coordinates().iter().map(|c| c.quantity).collect(),
        q: q_all,
        secondary_names,
        secondary: sec_all,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fourier_reproduces_a_pure_harmonic() {
        let s: Vec<Real> = (0..=20)
            .map(|i| 3.0 + 2.0 * (2.0 * std::f64::consts::PI * i as Real / 20.0).cos())
            .collect();
        let f = Fourier::from_samples(&s, 5);
        assert!((f.at(0.0) - 5.0).abs() < 1e-12);
        assert!((f.at(0.5) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn synthetic_trial_has_the_requested_gaps_and_seeded_noise() {
        let fig = Figure::builtin("anatomical").unwrap();
        let opts = SynthOptions {
            seconds: 1.0,
            ..SynthOptions::default()
        };
        let a = synthesize(&fig, &opts).unwrap();
        let b = synthesize(&fig, &opts).unwrap();
        assert_eq!(a.markers.positions.len(), 100 * fig.markers().len());
        let missing = a
            .markers
            .positions
            .iter()
            .filter(|p| !p.x.is_finite())
            .count();
        let frac = missing as Real / a.markers.positions.len() as Real;
        assert!((frac - 0.05).abs() < 0.002, "{frac}");
        // Same seed, same data.
        assert!(
            a.markers
                .positions
                .iter()
                .zip(&b.markers.positions)
                .all(|(x, y)| (x.x.is_nan() && y.x.is_nan()) || x == y)
        );
        // Noise has the requested spread.
        let d: Vec<Real> = a
            .markers
            .positions
            .iter()
            .zip(&a.clean.positions)
            .filter(|(p, _)| p.x.is_finite())
            .flat_map(|(p, c)| (p - c).iter().copied().collect::<Vec<_>>())
            .collect();
        let sd = (d.iter().map(|v| v * v).sum::<Real>() / d.len() as Real).sqrt();
        assert!((sd - 0.001).abs() < 0.0001, "{sd}");
    }
}
