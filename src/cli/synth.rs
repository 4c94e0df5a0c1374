//! `anatomik synth`: a synthetic walking trial with ground truth.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Result, bail};
use clap::Args;

use anatomik::ik::synthetic::{SynthOptions, synthesize};
use anatomik::io::c3d::{C3dWriteOptions, write_c3d_bytes};
use anatomik::io::csv::{Cell, write_csv};
use anatomik::io::mot::{MotWriteOptions, MotionTable, write_mot_to};
use anatomik::io::trc::write_trc_to;
use anatomik::io::{LengthUnit, write_atomic, write_bytes_atomic};
use anatomik::math::DEG;
use anatomik::model::Quantity;

use super::model_arg::load_model;

#[derive(Args, Debug)]
pub struct SynthArgs {
    /// Built-in model name or model file that generates the trial.
    #[arg(long, default_value = "anatomical")]
    model: String,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// File name stem (default `walk_<model>`).
    #[arg(long)]
    name: Option<String>,
    /// Gaussian noise, standard deviation per coordinate (mm).
    #[arg(long, default_value_t = 1.0)]
    noise_mm: f64,
    /// Fraction of marker samples removed, in gaps of 1–20 frames.
    #[arg(long, default_value_t = 0.05)]
    gaps: f64,
    /// Duration (s).
    #[arg(long, default_value_t = 3.0)]
    seconds: f64,
    /// Sample rate (Hz).
    #[arg(long, default_value_t = 100.0)]
    rate: f64,
    /// Random seed.
    #[arg(long, default_value_t = 2026)]
    seed: u64,
    /// Walking speed along the world X axis (m/s); 0 walks on the spot (a treadmill), which
    /// keeps a long trial inside the pelvis's 20 m translation range.
    #[arg(
        long,
        default_value_t = 1.3,
        value_name = "M/S",
        allow_negative_numbers = true
    )]
    speed: f64,
}

pub fn run(args: SynthArgs) -> Result<ExitCode> {
    if !(args.noise_mm >= 0.0 && args.noise_mm.is_finite() && (0.0..0.9).contains(&args.gaps)) {
        bail!("--noise-mm must be ≥ 0 and --gaps in [0, 0.9)");
    }
    if !(args.seconds > 0.0 && args.seconds <= 3600.0 && args.rate > 0.0 && args.rate <= 10_000.0) {
        bail!("--seconds must be in (0, 3600] and --rate in (0, 10000]");
    }
    if !(args.speed.is_finite() && args.speed.abs() <= 10.0) {
        bail!("--speed {}: must be within ±10 m/s", args.speed);
    }
    let m = load_model(&args.model, "--model")?;
    let fig = &m.figure;
    let opts = SynthOptions {
        seconds: args.seconds,
        rate_hz: args.rate,
        noise: args.noise_mm * 1e-3,
        gap_fraction: args.gaps,
        seed: args.seed,
        speed: args.speed,
        ..SynthOptions::default()
    };
    let trial = synthesize(fig, &opts)?;
    std::fs::create_dir_all(&args.out)?;
    let stem = args
        .name
        .clone()
        .unwrap_or_else(|| format!("walk_{}", fig.name()));
    let trc = args.out.join(format!("{stem}.trc"));
    let c3d = args.out.join(format!("{stem}.c3d"));
    let mot = args.out.join(format!("{stem}_truth.mot"));
    let csv = args.out.join(format!("{stem}_truth.csv"));
    let name = format!("{stem}.trc");
    write_atomic(&trc, |w| {
        write_trc_to(w, &name, &trial.markers, LengthUnit::Mm).map_err(std::io::Error::other)
    })?;
    write_bytes_atomic(
        &c3d,
        &write_c3d_bytes(
            &trial.markers,
            &C3dWriteOptions::default(),
            &c3d.display().to_string(),
        )?,
    )?;
    let table = MotionTable::new(
        trial.coordinates.clone(),
        trial.markers.time.clone(),
        trial.q.iter().flatten().copied().collect(),
    )?;
    let rotational: Vec<bool> = trial
        .quantities
        .iter()
        .map(|q| *q == Quantity::Angle)
        .collect();
    write_atomic(&mot, |w| {
        write_mot_to(w, &stem, &table, &rotational, &MotWriteOptions::default())
            .map(|_| ())
            .map_err(std::io::Error::other)
    })?;
    let unit = |q: &Quantity| if *q == Quantity::Angle { "deg" } else { "m" };
    let mut header = vec!["time (s)".to_string()];
    header.extend(
        trial
            .coordinates
            .iter()
            .zip(&trial.quantities)
            .map(|(n, q)| format!("{n} ({})", unit(q))),
    );
    let sec_q: Vec<Quantity> = {
        let mut data = fig.data();
        anatomik::kinematics::forward_kinematics(fig, &mut data, fig.default_q().as_slice());
        anatomik::kinematics::secondary_values(fig, &data)
            .into_iter()
            .map(|s| s.quantity)
            .collect()
    };
    header.extend(
        trial
            .secondary_names
            .iter()
            .zip(&sec_q)
            .map(|(n, q)| format!("{n} ({})", unit(q))),
    );
    let conv = |v: f64, q: &Quantity| if *q == Quantity::Angle { v / DEG } else { v };
    let rows = (0..trial.q.len()).map(|f| {
        let mut r = vec![Cell::Number(trial.markers.time[f])];
        r.extend(
            trial.q[f]
                .iter()
                .zip(&trial.quantities)
                .map(|(v, q)| Cell::Number(conv(*v, q))),
        );
        r.extend(
            trial.secondary[f]
                .iter()
                .zip(&sec_q)
                .map(|(v, q)| Cell::Number(conv(*v, q))),
        );
        r
    });
    write_atomic(&csv, |w| write_csv(w, &header, rows))?;
    let missing = trial
        .markers
        .positions
        .iter()
        .filter(|p| !p.x.is_finite())
        .count();
    outln!(
        "{}: {} frames at {} Hz, {} markers, noise {} mm per coordinate, {:.1}% samples missing (seed {})",
        m.source,
        trial.markers.num_samples(),
        args.rate,
        trial.markers.num_points(),
        args.noise_mm,
        100.0 * missing as f64 / trial.markers.positions.len() as f64,
        args.seed
    );
    for p in [&trc, &c3d, &mot, &csv] {
        outln!("wrote {}", p.display());
    }
    Ok(ExitCode::SUCCESS)
}
