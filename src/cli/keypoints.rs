//! `anatomik solve --keypoints DIR... --cameras calib.toml`: the direct fit to 2D keypoints
//! (with the trial's 3D markers when a trial is given too), and `anatomik inspect` of keypoint
//! sources and calibrations.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;
use serde_json::json;

use anatomik::ik::keypoints::{
    BUILTIN_KEYPOINT_SETS, LandmarkCalibration, MIN_CONFIDENCE, solve_keypoints_calibrated,
};
use anatomik::ik::{IkOptions, KeypointSet, KeypointTrial, MixedMarkers};
use anatomik::io::UpAxis;
use anatomik::io::camera::{
    CameraModel, CameraReadOptions, CameraSet, QcaDistortion, read_cameras,
};
use anatomik::io::keypoints::{
    KeypointReadOptions, KeypointTrack, OpenPoseOptions, PersonRule, Skeleton, read_keypoints,
};

use super::trial_arg::UnitsArg;

/// The 2D options of `anatomik solve`.
#[derive(Args, Debug, Default)]
pub struct KeypointArgs {
    /// 2D keypoints, one source per camera: an OpenPose JSON folder, a DeepLabCut .csv/.h5 or
    /// a plain keypoint CSV; `CAMERA=PATH` names its camera, else it is matched by name
    /// (docs/keypoints.md § Cameras).
    #[arg(long, num_args = 1.., value_name = "DIR", requires = "cameras")]
    pub keypoints: Vec<String>,
    /// The camera calibration: anipose/Pose2Sim .toml, Qualisys .qca.txt or a DLT-11 .csv.
    #[arg(long, value_name = "CALIB", requires = "keypoints")]
    pub cameras: Option<PathBuf>,
    /// Keypoint set: `openpose` (built-in) or a TOML file mapping keypoint names to landmarks.
    #[arg(long, default_value = "openpose", value_name = "SET")]
    pub keypoint_set: String,
    /// OpenPose keypoint ordering: body25, body25b or coco [default: told by the data].
    #[arg(long, value_name = "MODEL")]
    pub skeleton: Option<String>,
    /// OpenPose: read this person of every frame instead of the tracked subject.
    #[arg(long, value_name = "N")]
    pub person: Option<usize>,
    /// DeepLabCut multi-animal files: the individual to read [default: the first].
    #[arg(long, value_name = "NAME")]
    pub individual: Option<String>,
    /// Frame rate of the keypoints (Hz): time = frame number / rate.
    #[arg(long, value_name = "HZ", default_value_t = 30.0)]
    pub rate: f64,
    /// Keypoints below this confidence are left out.
    #[arg(long, value_name = "C", default_value_t = MIN_CONFIDENCE)]
    pub min_confidence: f64,
    /// Robust loss per keypoint: `cauchy:PX` (default cauchy:10), `soft-l1:PX`, `huber:PX` or
    /// `linear`, the scale in pixels.
    #[arg(long, value_name = "LOSS[:PX]", default_value = "cauchy:10")]
    pub keypoint_loss: String,
    /// Rounds of landmark-offset calibration (each: calibrate the offsets to the solved
    /// poses, then solve again); 0 for the plain fit.
    #[arg(long, value_name = "N", default_value_t = 2)]
    pub calibrate_landmarks: usize,
    /// Motion-prior weight (per rad² and m², against the normalised objective; 0 = off): pulls
    /// each frame towards the constant-velocity prediction. For single-camera fits, try 1e-4
    /// (docs/keypoints.md § One camera).
    #[arg(long, value_name = "W", default_value_t = 0.0)]
    pub motion_prior: f64,
    /// The calibration world's length unit [default: the file's, or inferred].
    #[arg(long, value_enum, value_name = "UNIT")]
    pub camera_units: Option<UnitsArg>,
    /// Qualisys .qca.txt: divide the distortion coefficients by 64 as Pose2Sim's converter
    /// does (docs/decisions/0007-keypoint-loss-and-qca.md).
    #[arg(long)]
    pub qca_distortion_div64: bool,
}

impl KeypointArgs {
    /// Whether a keypoint fit is asked for.
    pub fn active(&self) -> bool {
        !self.keypoints.is_empty()
    }
}

/// Parses a `LOSS[:PX]` argument.
pub fn parse_pixel_loss(flag: &str, s: &str) -> Result<anatomik_solvers::Loss> {
    use anatomik_solvers::Loss;
    let (name, scale) = match s.split_once(':') {
        Some((n, v)) => {
            let px: f64 = v
                .trim()
                .parse()
                .map_err(|_| anyhow::anyhow!("{flag} {s:?}: {v:?} is not a number of pixels"))?;
            if !(px.is_finite() && px > 0.0) {
                bail!("{flag} {s:?}: the scale must be a positive number of pixels");
            }
            (n.trim(), Some(px))
        }
        None => (s.trim(), None),
    };
    Ok(match (name, scale) {
        ("linear", None) => Loss::Linear,
        ("huber", Some(scale)) => Loss::Huber { scale },
        ("soft-l1" | "soft_l1", Some(scale)) => Loss::SoftL1 { scale },
        ("cauchy", Some(scale)) => Loss::Cauchy { scale },
        _ => bail!("{flag} {s:?}: expected linear, huber:PX, soft-l1:PX or cauchy:PX"),
    })
}

/// Reads the calibration of `--cameras`.
pub fn read_calibration(path: &Path, args: &KeypointArgs) -> Result<CameraSet> {
    let opts = CameraReadOptions {
        units: args.camera_units.map(Into::into),
        qca_distortion: if args.qca_distortion_div64 {
            QcaDistortion::DividedBy64
        } else {
            QcaDistortion::AsWritten
        },
    };
    Ok(read_cameras(path, &opts)?)
}

/// The keypoint sources: `(camera named, track)`.
pub fn read_tracks(args: &KeypointArgs) -> Result<Vec<(Option<String>, KeypointTrack)>> {
    let skeleton = match &args.skeleton {
        Some(s) => Some(Skeleton::parse(s).ok_or_else(|| {
            anyhow::anyhow!("--skeleton {s:?}: expected body25, body25b or coco")
        })?),
        None => None,
    };
    let opts = KeypointReadOptions {
        openpose: OpenPoseOptions {
            skeleton,
            person: args.person.map_or(PersonRule::Tracked, PersonRule::Index),
        },
        individual: args.individual.clone(),
    };
    args.keypoints
        .iter()
        .map(|k| {
            let (camera, path) = match k.split_once('=') {
                Some((c, p)) if !Path::new(k).exists() => (Some(c.to_string()), p),
                _ => (None, k.as_str()),
            };
            Ok((camera, read_keypoints(Path::new(path), &opts)?))
        })
        .collect()
}

/// The keypoint set of `--keypoint-set`.
pub fn load_keypoint_set(arg: &str) -> Result<KeypointSet> {
    if let Some(s) = KeypointSet::builtin(arg) {
        return Ok(s);
    }
    if !Path::new(arg).exists() {
        bail!(
            "--keypoint-set {arg:?}: neither a built-in keypoint set ({}) nor a file",
            BUILTIN_KEYPOINT_SETS.join(", ")
        );
    }
    Ok(KeypointSet::read(Path::new(arg))?)
}

/// What a keypoint solve returns to `solve`: the solution, the landmarks' figure's name, the
/// notes, and the camera → world transform used.
pub struct KeypointFit {
    pub solution: anatomik::ik::TrialSolution,
    pub notes: Vec<String>,
    pub stem: String,
    pub source: String,
}

/// Solves the keypoint trial of `args` with `fig` (and 3D markers when given).
pub fn fit(
    fig: &anatomik::model::Figure,
    args: &KeypointArgs,
    up: Option<UpAxis>,
    markers: Option<MixedMarkers<'_>>,
    quiet: bool,
) -> Result<KeypointFit> {
    let Some(calib) = &args.cameras else {
        bail!("--keypoints needs --cameras");
    };
    if !(args.rate.is_finite() && args.rate > 0.0) {
        bail!(
            "--rate {}: must be a positive number of frames per second",
            args.rate
        );
    }
    let cameras = read_calibration(calib, args)?;
    let mut notes: Vec<String> = cameras
        .warnings
        .iter()
        .map(|w| format!("{}: {w}", cameras.path))
        .collect();
    let tracks = read_tracks(args)?;
    for (_, t) in &tracks {
        notes.extend(t.warnings.iter().map(|w| w.to_string()));
    }
    let stem = tracks
        .first()
        .map(|(_, t)| {
            Path::new(&t.source)
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "keypoints".into())
        })
        .unwrap_or_else(|| "keypoints".into());
    // The calibration world's up axis: Z unless --up says otherwise (Qualisys, Pose2Sim and
    // most calibrations are Z-up).
    let up = up.unwrap_or(UpAxis::Z);
    let world_from_lab = anatomik::ik::lab_to_world(fig, up, Some(up)).world_from_lab();
    let mut trial = KeypointTrial::new(&cameras, &world_from_lab, tracks, args.rate)?;
    trial.min_confidence = args.min_confidence;
    notes.extend(trial.notes.iter().map(|w| w.to_string()));
    let set = load_keypoint_set(&args.keypoint_set)?;
    let lm = set.landmarks(fig)?;
    if !lm.absent.is_empty() {
        notes.push(format!(
            "keypoint set {}: {} keypoints have no landmark in model {:?} and are not fitted: {}",
            args.keypoint_set,
            lm.absent.len(),
            fig.name(),
            lm.absent.join(" ")
        ));
    }
    let (_, _, unseen) = trial.observations(&lm);
    if !unseen.is_empty() {
        notes.push(format!(
            "{} keypoints of the set are in no keypoint file: {}",
            unseen.len(),
            unseen.join(" ")
        ));
    }
    if trial.views.len() == 1 && args.motion_prior == 0.0 {
        notes.push("one camera: depth is weakly observed; consider --motion-prior (docs/keypoints.md § One camera)".into());
    }
    for n in &notes {
        errln!("warning: {n}");
    }
    let options = IkOptions {
        projection_loss: parse_pixel_loss("--keypoint-loss", &args.keypoint_loss)?,
        motion_prior: args.motion_prior,
        ..IkOptions::default()
    };
    let frames = 0..trial.num_frames();
    let calibration = LandmarkCalibration {
        rounds: args.calibrate_landmarks,
        ..LandmarkCalibration::default()
    };
    let (_, solution) = solve_keypoints_calibrated(
        &lm,
        &trial,
        markers,
        frames,
        &options,
        &calibration,
        &mut |_| {},
    )
    .with_context(|| format!("solving the keypoints with cameras {}", calib.display()))?;
    if !quiet {
        errln!(
            "note: {} cameras, {} frames, {} keypoints fitted; calibration world {}-up",
            trial.views.len(),
            trial.num_frames(),
            lm.keypoints.len(),
            match up {
                UpAxis::Y => "Y",
                UpAxis::Z => "Z",
            }
        );
    }
    Ok(KeypointFit {
        solution,
        notes,
        stem,
        source: args.keypoints.join(" "),
    })
}

/// Whether `inspect` should read `path` as a keypoint source or calibration.
pub fn is_2d_input(path: &Path) -> bool {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    path.is_dir()
        || [".toml", ".qca.txt", ".qca", ".h5", ".hdf5", ".csv", ".json"]
            .iter()
            .any(|e| name.ends_with(e))
}

/// `anatomik inspect` of a keypoint source or calibration.
pub fn inspect(path: &Path, as_json: bool) -> Result<()> {
    let name = path.to_string_lossy().to_ascii_lowercase();
    let calibration_first =
        name.ends_with(".toml") || name.ends_with(".qca.txt") || name.ends_with(".qca");
    let value = if calibration_first {
        inspect_cameras(&read_cameras(path, &CameraReadOptions::default())?)
    } else {
        match read_keypoints(path, &KeypointReadOptions::default()) {
            Ok(t) => inspect_track(&t),
            // A .csv that is no keypoint file may be DLT coefficients.
            Err(e) => match read_cameras(path, &CameraReadOptions::default()) {
                Ok(c) => inspect_cameras(&c),
                Err(_) => return Err(e.into()),
            },
        }
    };
    if as_json {
        outln!("{}", serde_json::to_string_pretty(&value)?);
        return Ok(());
    }
    match value["kind"].as_str() {
        Some("calibration") => {
            outln!(
                "{}: {} calibration, {} cameras, world unit {}",
                path.display(),
                value["format"].as_str().unwrap_or(""),
                value["cameras"].as_array().map_or(0, Vec::len),
                value["units"]
            );
            for c in value["cameras"].as_array().into_iter().flatten() {
                outln!(
                    "  {:<16} {:<8} size {:<14} centre (m) {}  focal (px) {}  lens {}",
                    c["name"].as_str().unwrap_or(""),
                    c["model"].as_str().unwrap_or(""),
                    c["size"].to_string(),
                    c["centre_m"],
                    c["focal_px"],
                    c["distortion"]
                );
            }
        }
        _ => {
            outln!(
                "{}: {} keypoints ({}), {} frames ({}–{}), {} of {} points detected",
                path.display(),
                value["format"].as_str().unwrap_or(""),
                value["skeleton"].as_str().unwrap_or(""),
                value["frames"],
                value["first_frame"],
                value["last_frame"],
                value["detected"],
                value["points"]
            );
            for k in value["keypoints"].as_array().into_iter().flatten() {
                outln!(
                    "  {:<16} detected {:>6}  mean confidence {}",
                    k["name"].as_str().unwrap_or(""),
                    k["detected"],
                    k["mean_confidence"]
                );
            }
            for w in value["warnings"].as_array().into_iter().flatten() {
                outln!("  note: {}", w.as_str().unwrap_or(""));
            }
        }
    }
    Ok(())
}

fn round(v: f64, digits: i32) -> f64 {
    let s = 10f64.powi(digits);
    (v * s).round() / s
}

fn inspect_cameras(set: &CameraSet) -> serde_json::Value {
    let cams: Vec<serde_json::Value> = set
        .cameras
        .iter()
        .map(|c| {
            let centre = c.centre().map(|p| [round(p.x, 4), round(p.y, 4), round(p.z, 4)]);
            let (model, focal, distortion) = match &c.model {
                CameraModel::OpenCv(o) => (
                    "opencv",
                    json!([round(o.fx, 2), round(o.fy, 2)]),
                    serde_json::to_value(o.distortion).unwrap_or_default(),
                ),
                CameraModel::Dlt(_) => ("dlt", serde_json::Value::Null, json!("none")),
            };
            json!({"name": c.name, "model": model, "size": c.size, "centre_m": centre, "focal_px": focal, "distortion": distortion})
        })
        .collect();
    json!({
        "kind": "calibration",
        "path": set.path,
        "format": set.format,
        "units": set.units,
        "reported_error_px": set.reported_error_px,
        "cameras": cams,
        "warnings": set.warnings.iter().map(ToString::to_string).collect::<Vec<_>>(),
    })
}

fn inspect_track(t: &KeypointTrack) -> serde_json::Value {
    let n = t.num_frames();
    let keypoints: Vec<serde_json::Value> = t
        .names
        .iter()
        .enumerate()
        .map(|(k, name)| {
            let det: Vec<f64> = (0..n)
                .map(|f| t.get(f, k))
                .filter(|p| p.is_present())
                .map(|p| p.confidence)
                .collect();
            let mean =
                (!det.is_empty()).then(|| round(det.iter().sum::<f64>() / det.len() as f64, 3));
            json!({"name": name, "detected": det.len(), "mean_confidence": mean})
        })
        .collect();
    json!({
        "kind": "keypoints",
        "path": t.source,
        "format": t.format,
        "skeleton": t.skeleton,
        "frames": n,
        "first_frame": t.frames.first(),
        "last_frame": t.frames.last(),
        "points": n * t.names.len(),
        "detected": t.detected(),
        "keypoints": keypoints,
        "warnings": t.warnings.iter().map(ToString::to_string).collect::<Vec<_>>(),
    })
}
