//! `anatomik retarget`: a BVH motion onto a figure; joint curves, residuals, the figure as BVH.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};

use anatomik::ik::retarget::{BUILTIN_MAPPINGS, detect_mapping};
use anatomik::ik::{FigureBvhOptions, RetargetOptions, SkeletonMapping, figure_bvh, retarget};
use anatomik::io::LengthUnit;
use anatomik::io::bvh::{Bvh, BvhWriteOptions, SignedAxis, read_bvh, write_bvh};
use anatomik::report::{TrialOutputOptions, summarize, write_trial_outputs_with};

use super::model_arg::load_model_file;
use super::names::unknown_builtin_or_file;

/// A BVH file's length unit (`--units`).
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum BvhUnitsArg {
    /// Metres.
    M,
    /// Centimetres.
    Cm,
    /// Millimetres.
    Mm,
    /// Inches.
    In,
    /// The CMU unit of the CMU database's BVH conversions (0.056444 m).
    Cmu,
}

impl From<BvhUnitsArg> for LengthUnit {
    fn from(u: BvhUnitsArg) -> Self {
        match u {
            BvhUnitsArg::M => LengthUnit::M,
            BvhUnitsArg::Cm => LengthUnit::Cm,
            BvhUnitsArg::Mm => LengthUnit::Mm,
            BvhUnitsArg::In => LengthUnit::In,
            BvhUnitsArg::Cmu => LengthUnit::Cmu,
        }
    }
}

/// The unit of the written BVH (`--bvh-units`).
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum OutUnitsArg {
    /// Centimetres (the usual BVH unit; Blender imports it with scale 0.01).
    Cm,
    /// Metres.
    M,
}

#[derive(Args, Debug)]
pub struct RetargetArgs {
    /// The motion: a .bvh file.
    bvh: PathBuf,
    /// Built-in model name (anatomical, hinge) or a model file.
    #[arg(long, default_value = "anatomical")]
    model: String,
    /// Skeleton mapping: a built-in name (cmu, cmu-max, bandai, lafan1, games105, mixamo) or
    /// a mapping file [default: detected from the joint names].
    #[arg(long)]
    mapping: Option<String>,
    /// Output folder (created if needed).
    #[arg(long, default_value = ".")]
    out: PathBuf,
    /// Scale the figure's segments to the skeleton first (`--calibrate false` keeps the
    /// model's own lengths).
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set, value_name = "BOOL")]
    calibrate: bool,
    /// The file's length unit [default: guessed from the legs].
    #[arg(long, value_enum)]
    units: Option<BvhUnitsArg>,
    /// The file's up axis: x, y, z, -x, -y or -z [default: guessed from the legs].
    #[arg(long, allow_hyphen_values = true)]
    up: Option<String>,
    /// The unit of the written BVH.
    #[arg(long, value_enum, default_value = "cm")]
    bvh_units: OutUnitsArg,
    /// No progress bar and no summary on stdout.
    #[arg(long)]
    quiet: bool,
}

/// Resolves `--mapping` (after `flag`): a built-in name, a file, or detection.
pub fn load_mapping(arg: Option<&str>, bvh: &Bvh, flag: &str) -> Result<SkeletonMapping> {
    Ok(match arg {
        None => detect_mapping(&bvh.skeleton)?,
        Some(name) => match SkeletonMapping::builtin(name) {
            Some(m) => m,
            None if Path::new(name).exists() => SkeletonMapping::read(Path::new(name))?,
            None => {
                return Err(unknown_builtin_or_file(
                    flag,
                    name,
                    "skeleton mapping",
                    &BUILTIN_MAPPINGS,
                ));
            }
        },
    })
}

/// Parses `--up`.
pub fn parse_up(arg: Option<&str>) -> Result<Option<SignedAxis>> {
    arg.map(|s| {
        SignedAxis::parse(s)
            .ok_or_else(|| anyhow::anyhow!("--up {s:?}: expected x, y, z, -x, -y or -z"))
    })
    .transpose()
}

pub fn run(args: RetargetArgs) -> Result<ExitCode> {
    let start = Instant::now();
    let input = args.bvh.display().to_string();
    let bvh = read_bvh(&args.bvh)?;
    let mapping = load_mapping(args.mapping.as_deref(), &bvh, "--mapping")?;
    let (model, model_warnings, source) = load_model_file(&args.model, "--model")?;
    for w in &model_warnings {
        errln!("warning: {source}: {w}");
    }
    let stem = args
        .bvh
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "motion".into());
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let out_bvh = args.out.join(format!("{stem}.bvh"));
    if let (Ok(a), Ok(b)) = (out_bvh.canonicalize(), args.bvh.canonicalize())
        && a == b
    {
        bail!(
            "{}: the retargeted BVH would overwrite the input; choose another --out folder",
            out_bvh.display()
        );
    }
    let options = RetargetOptions {
        calibrate: args.calibrate,
        units: args.units.map(Into::into),
        up: parse_up(args.up.as_deref())?,
        ..RetargetOptions::default()
    };
    let n = bvh.num_frames();
    let bar = (!args.quiet && std::io::stderr().is_terminal() && n >= 500).then(|| {
        let b = indicatif::ProgressBar::new(n as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{msg} [{bar:40}] {pos}/{len} frames ({per_sec})",
            )
            .expect("valid template"),
        );
        b.set_message("retargeting");
        b
    });
    let r = retarget(&bvh, &model, &source, &mapping, &options, &mut |f| {
        if let Some(b) = &bar {
            b.set_position(f as u64 + 1);
        }
    })
    .with_context(|| format!("retargeting {input} with mapping {:?}", mapping.name))?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let report = r.report(&bvh);
    let mut notes: Vec<String> = model_warnings
        .iter()
        .map(|w| format!("{source}: {w}"))
        .collect();
    notes.extend(report.notes.iter().map(|n| format!("{input}: {n}")));
    if !args.quiet {
        errln!(
            "note: {input}: mapping {}, unit {} ({}), up axis {} ({})",
            report.mapping,
            report.units.unit().as_str(),
            report.unit_basis,
            report.up_axis,
            report.up_basis
        );
    }
    for n in &notes {
        errln!("warning: {n}");
    }
    let (figure_motion, export_notes) = figure_bvh(
        &r.figure.figure,
        &r.solution,
        bvh.frame_time,
        &FigureBvhOptions {
            unit: match args.bvh_units {
                OutUnitsArg::Cm => LengthUnit::Cm,
                OutUnitsArg::M => LengthUnit::M,
            },
        },
    )
    .map_err(|e| anyhow::anyhow!("{input}: writing the figure as BVH: {e}"))?;
    for n in &export_notes {
        errln!("warning: {input}: {n}");
        notes.push(format!("{input}: {n}"));
    }
    write_bvh(&out_bvh, &figure_motion, &BvhWriteOptions::default())?;
    let subject = args.out.join(format!("{stem}_subject.toml"));
    anatomik::io::write_bytes_atomic(&subject, r.figure.model.to_toml().as_bytes())
        .with_context(|| format!("writing {}", subject.display()))?;
    let mut summary = summarize(&source, &input, &r.solution, &r.map, notes);
    summary.lab_frame = Some(r.lab);
    summary.retarget = Some(serde_json::to_value(&report)?);
    summary.calibration = Some(anatomik::report::CalibrationSummary::skeleton(
        report.scales.iter().map(|s| (s.link.clone(), s.scale)),
    ));
    let out = write_trial_outputs_with(
        &args.out,
        &stem,
        &r.solution,
        &summary,
        &TrialOutputOptions {
            secondary_in_mot: true,
        },
    )?;
    if !args.quiet {
        let printed = serde_json::json!({
            "model": summary.model,
            "bvh": input,
            "mapping": report.mapping,
            "units": report.units,
            "up_axis": report.up_axis,
            "frames": summary.frames,
            "solved": summary.solved,
            "mean_rms_mm": summary.mean_rms_mm,
            "max_rms_mm": summary.max_rms_mm,
            "seconds": summary.seconds,
            "frames_per_second": summary.frames_per_second,
            "total_seconds": start.elapsed().as_secs_f64(),
            "iterations_per_frame": summary.iterations_per_frame,
            "unobserved_coordinates": summary.unobserved_coordinates,
            "outputs": [out_bvh, out.mot, out.csv, out.residuals, out.summary, subject],
        });
        outln!("{}", serde_json::to_string_pretty(&printed)?);
    }
    Ok(ExitCode::SUCCESS)
}
