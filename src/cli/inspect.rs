//! `anatomik inspect`: what a trial file holds.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Result, bail};
use clap::Args;
use serde_json::{Value, json};

use anatomik::io::c3d::{C3dFile, C3dReadOptions};
use anatomik::io::{PointKind, UnitSource};

use super::trial_arg::{TrialFormat, UnitsArg, read_trial, trial_format};

#[derive(Args, Debug)]
pub struct InspectArgs {
    /// A .c3d, .trc or .bvh file; or 2D inputs: a keypoint folder or file (OpenPose,
    /// DeepLabCut, plain CSV) or a camera calibration (.toml, .qca.txt, DLT .csv).
    file: PathBuf,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
    /// Also print the values of this frame (0-based): positions in metres, model outputs
    /// (angles, forces, powers) in the units the file states for them.
    #[arg(long, value_name = "N")]
    frame: Option<usize>,
    /// Override the file's length unit.
    #[arg(long, value_enum)]
    units: Option<UnitsArg>,
}

/// The values of one model-output point in one frame, in the file's own units (angles in
/// degrees, powers in watts, …), or `None` when the sample is missing.
fn output_value(file: &C3dFile, frame: usize, point: usize) -> Option<[f64; 3]> {
    file.sample(frame, point)
        .filter(|s| s.is_valid(PointKind::ModelOutput, false))
        .map(|s| s.xyz)
}

pub fn run(args: InspectArgs) -> Result<ExitCode> {
    let is_trial = trial_format(&args.file).is_ok();
    if !is_trial && super::keypoints::is_2d_input(&args.file) {
        super::keypoints::inspect(&args.file, args.json)?;
        return Ok(ExitCode::SUCCESS);
    }
    let format = trial_format(&args.file)?;
    if format == TrialFormat::Bvh {
        return run_bvh(&args);
    }
    // Labels as the file has them (C3D labels may repeat; the trajectories make them unique).
    let (traj, warnings, labels, kinds, outputs, c3d) = match format {
        TrialFormat::C3d => {
            let f = C3dFile::open(&args.file)?;
            let opts = C3dReadOptions {
                units: args.units.map(Into::into),
                ..C3dReadOptions::default()
            };
            let (traj, warnings) = f.trajectories(&opts)?;
            let (labels, kinds, outputs) = (f.point_labels(), f.point_kinds(), f.output_points());
            (traj, warnings, labels, kinds, outputs, Some(f))
        }
        TrialFormat::Trc | TrialFormat::Bvh => {
            let (traj, warnings) = read_trial(&args.file, args.units, None)?;
            let (labels, kinds) = (traj.labels.clone(), traj.kinds.clone());
            (traj, warnings, labels, kinds, Vec::new(), None)
        }
    };
    // Model outputs that are not positions (angles, forces, powers): their own units.
    let output_of = |p: usize| {
        outputs
            .get(p)
            .and_then(Option::as_ref)
            .filter(|o| !o.is_length)
    };
    let units = match traj.source_units {
        UnitSource::File(u) => Value::from(u.as_str()),
        _ => Value::Null,
    };
    let points: Vec<Value> = (0..traj.num_points())
        .map(|p| {
            let mut v = json!({
                "label": labels.get(p).cloned().unwrap_or_else(|| traj.labels[p].clone()),
                "kind": match kinds.get(p).copied().unwrap_or(PointKind::Marker) { PointKind::Marker => "marker", PointKind::ModelOutput => "model_output" },
                "missing": traj.missing_count(p),
            });
            if let Some(Some(o)) = outputs.get(p) {
                v["list"] = json!(o.list);
                v["unit"] = json!(o.unit);
            }
            v
        })
        .collect();
    let mut out = json!({
        "file": args.file.display().to_string(),
        "format": match format { TrialFormat::C3d => "c3d", TrialFormat::Trc => "trc", TrialFormat::Bvh => "bvh" },
        "frames": traj.num_samples(),
        "rate_hz": traj.rate_hz,
        "units": units,
        "units_applied": traj.source_units.unit().as_str(),
        "up_axis": match traj.up_axis { anatomik::io::UpAxis::Y => "y", anatomik::io::UpAxis::Z => "z" },
        "points": points,
        "warnings": warnings.iter().map(|w| w.to_string()).collect::<Vec<_>>(),
    });
    if let Some(n) = args.frame {
        if n >= traj.num_samples() {
            bail!(
                "--frame {n}: {} has {} frames (0-based)",
                args.file.display(),
                traj.num_samples()
            );
        }
        // Positions in metres; model outputs (null here) under "outputs", in their own units.
        let xyz: Vec<Value> = (0..traj.num_points())
            .map(|p| match (output_of(p), traj.get(n, p)) {
                (None, Some(v)) => json!([v.x, v.y, v.z]),
                _ => Value::Null,
            })
            .collect();
        let values: Vec<Value> = (0..traj.num_points())
            .filter_map(|p| {
                let o = output_of(p)?;
                let value = c3d.as_ref().and_then(|f| output_value(f, n, p));
                Some(json!({"point": p, "label": labels.get(p), "list": o.list, "unit": o.unit, "value": value}))
            })
            .collect();
        out["frame"] = json!({"index": n, "time": traj.time[n], "xyz_m": xyz, "outputs": values});
    }
    if args.json {
        outln!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(ExitCode::SUCCESS);
    }
    outln!(
        "{} ({})",
        args.file.display(),
        out["format"].as_str().unwrap_or("")
    );
    outln!(
        "  {} frames at {} Hz ({:.3} s), {} points, units {} ({}), up axis {}",
        traj.num_samples(),
        traj.rate_hz,
        traj.num_samples() as f64 / traj.rate_hz,
        traj.num_points(),
        traj.source_units.unit().as_str(),
        match traj.source_units {
            UnitSource::File(_) => "from the file",
            UnitSource::Inferred(_) => "inferred from the coordinates",
            UnitSource::Override(_) => "from --units",
        },
        out["up_axis"].as_str().unwrap_or("")
    );
    for w in &warnings {
        outln!("  warning: {w}");
    }
    outln!(
        "  {:<4} {:<24} {:<13} {:>8}",
        "#",
        "label",
        "kind",
        "missing"
    );
    for (i, p) in out["points"].as_array().into_iter().flatten().enumerate() {
        outln!(
            "  {:<4} {:<24} {:<13} {:>8}",
            i,
            p["label"].as_str().unwrap_or(""),
            p["kind"].as_str().unwrap_or(""),
            p["missing"]
        );
    }
    if let Some(f) = out.get("frame") {
        outln!(
            "  frame {} (t = {} s); positions in metres, model outputs in their own units:",
            f["index"],
            f["time"]
        );
        let mut outputs = f["outputs"].as_array().into_iter().flatten().peekable();
        for (i, xyz) in f["xyz_m"].as_array().into_iter().flatten().enumerate() {
            let label = labels.get(i).cloned().unwrap_or_default();
            let text = match outputs.next_if(|o| o["point"] == i) {
                Some(o) if o["value"].is_null() => "missing".to_string(),
                Some(o) => format!(
                    "{} {}",
                    o["value"],
                    o["unit"].as_str().unwrap_or("(unit not stated)")
                ),
                None if xyz.is_null() => "missing".to_string(),
                None => format!("{xyz} m"),
            };
            outln!("    {label:<24} {text}");
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// `inspect file.bvh`: the skeleton, the motion header, the unit and up-axis guesses and, with
/// `--frame N`, every joint's world position in the file's own unit (no axis conversion).
fn run_bvh(args: &InspectArgs) -> Result<ExitCode> {
    use anatomik::io::bvh::{forward_kinematics, guess_skeleton, read_bvh};
    if args.units.is_some() {
        bail!(
            "--units: a BVH file's unit is guessed; inspect reports positions in the file's own unit"
        );
    }
    let bvh = read_bvh(&args.file)?;
    let skel = &bvh.skeleton;
    let guess = guess_skeleton(&bvh);
    let mapping = anatomik::ik::retarget::detect_mapping(skel)
        .ok()
        .map(|m| m.name);
    let joints: Vec<Value> = skel
        .joints
        .iter()
        .map(|j| {
            json!({
                "name": j.name,
                "parent": j.parent.map(|p| skel.joints[p].name.clone()),
                "channels": j.channels.iter().map(|c| c.name()).collect::<Vec<_>>(),
                "offset": [j.offset.x, j.offset.y, j.offset.z],
            })
        })
        .collect();
    let end_sites: Vec<Value> = skel
        .end_sites
        .iter()
        .map(|e| json!({"joint": skel.joints[e.parent].name, "offset": [e.offset.x, e.offset.y, e.offset.z]}))
        .collect();
    let mut out = json!({
        "file": args.file.display().to_string(),
        "format": "bvh",
        "joints": joints,
        "end_sites": end_sites,
        "channels": skel.num_channels(),
        "frames": bvh.num_frames(),
        "frame_time": bvh.frame_time,
        "rate_hz": bvh.rate_hz(),
        "units_guess": guess.unit.as_str(),
        "up_axis_guess": guess.up.name(),
        "guess_basis": {"units": guess.unit_basis, "up_axis": guess.up_basis},
        "mapping_detected": mapping,
        "warnings": guess.warnings,
    });
    if let Some(n) = args.frame {
        if n >= bvh.num_frames() {
            bail!(
                "--frame {n}: {} has {} frames (0-based)",
                args.file.display(),
                bvh.num_frames()
            );
        }
        let mut world = Vec::new();
        forward_kinematics(skel, bvh.frame(n), &mut world);
        let mut positions = serde_json::Map::new();
        for (j, w) in skel.joints.iter().zip(&world) {
            let p = w.translation.vector;
            positions.insert(j.name.clone(), json!([p.x, p.y, p.z]));
        }
        let mut ends = serde_json::Map::new();
        for (e, site) in skel.end_sites.iter().enumerate() {
            let p = anatomik::io::bvh::end_site_position(&world, site);
            ends.insert(bvh.end_site_label(e), json!([p.x, p.y, p.z]));
        }
        out["frame"] = json!({
            "index": n,
            "time": n as f64 * bvh.frame_time,
            "joint_positions": positions,
            "end_site_positions": ends,
        });
    }
    if args.json {
        outln!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(ExitCode::SUCCESS);
    }
    outln!("{} (bvh)", args.file.display());
    outln!(
        "  {} joints, {} End Sites, {} channels; {} frames at {} s ({:.3} Hz, {:.3} s)",
        skel.joints.len(),
        skel.end_sites.len(),
        skel.num_channels(),
        bvh.num_frames(),
        bvh.frame_time,
        bvh.rate_hz(),
        bvh.num_frames() as f64 * bvh.frame_time
    );
    outln!("  unit {} ({})", guess.unit.as_str(), guess.unit_basis);
    outln!("  up axis {} ({})", guess.up, guess.up_basis);
    outln!(
        "  skeleton mapping: {}",
        out["mapping_detected"]
            .as_str()
            .unwrap_or("none of the built-in ones fits")
    );
    for w in &guess.warnings {
        outln!("  warning: {w}");
    }
    outln!("  {:<4} {:<32} {:<24} channels", "#", "joint", "parent");
    for (i, j) in skel.joints.iter().enumerate() {
        let names: Vec<&str> = j.channels.iter().map(|c| c.name()).collect();
        outln!(
            "  {:<4} {:<32} {:<24} {}",
            i,
            j.name,
            j.parent.map_or("-", |p| skel.joints[p].name.as_str()),
            names.join(" ")
        );
    }
    if let Some(f) = out.get("frame") {
        outln!(
            "  frame {} (t = {} s); joint positions in the file's unit:",
            f["index"],
            f["time"]
        );
        for (name, p) in f["joint_positions"].as_object().into_iter().flatten() {
            outln!("    {name:<32} {p}");
        }
    }
    Ok(ExitCode::SUCCESS)
}
