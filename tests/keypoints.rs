//! 2D keypoints (issue #14): the synthetic round trip through four cameras, the projection
//! Jacobians against finite differences, the camera and keypoint readers on real files, and
//! the direct fit of the Pose2Sim demo trial.

use anatomik::ik::keypoints::{
    KeypointEntry, KeypointSetHeader, SyntheticKeypoints, synthetic_keypoints, synthetic_rig,
};
use anatomik::ik::synthetic::{SynthOptions, SyntheticTrial, synthesize};
use anatomik::ik::{Camera, IkOptions, KeypointSet, KeypointTrial, Landmarks, solve_keypoints};
use anatomik::io::keypoints::KeypointTrack;
use anatomik::model::{Figure, Quantity};
use nalgebra::Vector3;

/// A keypoint set whose keypoints are the model's markers.
fn marker_set(fig: &Figure) -> KeypointSet {
    KeypointSet {
        keypointset: KeypointSetHeader::default(),
        keypoints: fig
            .markers()
            .iter()
            .map(|m| KeypointEntry {
                name: m.name.clone(),
                joint: None,
                marker: Some(m.name.clone()),
                link: None,
                offset: None,
                weight: 1.0,
            })
            .collect(),
    }
}

fn project(
    lm: &Landmarks,
    truth: &SyntheticTrial,
    outliers: Option<(usize, f64)>,
) -> KeypointTrial {
    synthetic_keypoints(
        lm,
        &truth.q,
        &synthetic_rig(),
        &SyntheticKeypoints {
            noise_px: 2.0,
            drop: 0.10,
            outliers,
            image: [1920.0, 1080.0],
            rate_hz: 100.0,
            seed: 14,
        },
    )
}

/// RMS over frames and primary angles of the solution against the truth (degrees), and the
/// largest per-coordinate RMS with its name.
fn angle_rms(
    fig: &Figure,
    sol: &anatomik::ik::TrialSolution,
    truth: &SyntheticTrial,
) -> (f64, f64, String) {
    let mut all = (0.0, 0usize);
    let mut worst = (0.0, String::new());
    for (c, coord) in fig.coordinates().iter().enumerate() {
        if coord.quantity != Quantity::Angle || coord.locked {
            continue;
        }
        let mut ss = 0.0;
        let mut k = 0;
        for (f, q) in sol.q.iter().enumerate() {
            if q[c].is_finite() {
                ss += (q[c] - truth.q[f][c]).to_degrees().powi(2);
                k += 1;
            }
        }
        all.0 += ss;
        all.1 += k;
        let rms = (ss / k.max(1) as f64).sqrt();
        if std::env::var_os("ANATOMIK_PRINT_COORDS").is_some() {
            println!("  {}: {rms:.3}°", coord.name);
        }
        if rms > worst.0 {
            worst = (rms, coord.name.clone());
        }
    }
    ((all.0 / all.1.max(1) as f64).sqrt(), worst.0, worst.1)
}

fn synthetic() -> (Figure, SyntheticTrial) {
    let fig = Figure::builtin("anatomical").unwrap();
    let truth = synthesize(
        &fig,
        &SynthOptions {
            seconds: 1.1,
            noise: 0.0,
            gap_fraction: 0.0,
            ..SynthOptions::default()
        },
    )
    .unwrap();
    (fig, truth)
}

#[test]
fn issue_0014_synthetic_round_trip_four_cameras_2px_10pct_dropped_within_1_degree() {
    let (fig, truth) = synthetic();
    let lm = marker_set(&fig).landmarks(&fig).unwrap();
    let trial = project(&lm, &truth, None);
    let sol = solve_keypoints(
        &lm,
        &trial,
        None,
        0..trial.num_frames(),
        &IkOptions::default(),
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(sol.solved(), truth.q.len());
    let (rms, worst, name) = angle_rms(&lm.figure, &sol, &truth);
    println!(
        "synthetic 4 cameras, 2 px, 10 % dropped: primary angles {rms:.3}° RMS (worst {name} {worst:.3}°)"
    );
    assert!(rms < 1.0, "{rms}");
}

#[test]
fn issue_0014_synthetic_round_trip_with_50px_outliers_in_one_camera_within_1_5_degrees() {
    let (fig, truth) = synthetic();
    let lm = marker_set(&fig).landmarks(&fig).unwrap();
    let trial = project(&lm, &truth, Some((1, 0.05)));
    let robust = solve_keypoints(
        &lm,
        &trial,
        None,
        0..trial.num_frames(),
        &IkOptions::default(),
        &mut |_| {},
    )
    .unwrap();
    let (rms, worst, name) = angle_rms(&lm.figure, &robust, &truth);
    let plain_options = IkOptions {
        projection_loss: anatomik_solvers::Loss::Linear,
        ..IkOptions::default()
    };
    let plain = solve_keypoints(
        &lm,
        &trial,
        None,
        0..trial.num_frames(),
        &plain_options,
        &mut |_| {},
    )
    .unwrap();
    let (plain_rms, _, _) = angle_rms(&lm.figure, &plain, &truth);
    println!(
        "synthetic with 50 px outliers on 5 % of one camera's frames: robust {rms:.3}° RMS (worst {name} {worst:.3}°), least squares {plain_rms:.3}°"
    );
    assert!(rms < 1.5, "{rms}");
}

mod pose2sim {
    use super::*;
    use anatomik::io::UpAxis;
    use anatomik::io::camera::{CameraReadOptions, read_cameras};
    use anatomik::io::keypoints::{KeypointReadOptions, read_keypoints};
    use anatomik::io::trc::{TrcReadOptions, read_trc};

    const DEMO: &str = "video2d/pose2sim_demo";

    pub(super) struct Demo {
        pub cameras: anatomik::io::camera::CameraSet,
        pub tracks: Vec<KeypointTrack>,
        pub trc: anatomik::io::MarkerTrajectories,
    }

    pub(super) fn load(calibration: &str) -> Option<Demo> {
        let root = crate::require_data!(DEMO)?;
        let cameras = read_cameras(
            &root.join("calibration").join(calibration),
            &CameraReadOptions::default(),
        )
        .unwrap();
        let tracks = (1..=4)
            .map(|c| {
                read_keypoints(
                    &root.join(format!("pose/cam0{c}_json")),
                    &KeypointReadOptions::default(),
                )
                .unwrap()
            })
            .collect();
        let (trc, _) = read_trc(
            &root.join("pose-3d/S00_P00_T01_BalancingTrial_0-100.trc"),
            &TrcReadOptions::default(),
        )
        .unwrap();
        Some(Demo {
            cameras,
            tracks,
            trc,
        })
    }

    fn median(mut v: Vec<f64>) -> f64 {
        v.sort_by(f64::total_cmp);
        if v.is_empty() {
            f64::NAN
        } else {
            v[v.len() / 2] * 0.5 + v[(v.len() - 1) / 2] * 0.5
        }
    }

    /// Per camera: the median reprojection error of the Pose2Sim triangulation (TRC, Y-up:
    /// calibration X = z, Y = x, Z = y) against the keypoints (confidence > 0.3, frames 1–98,
    /// TRC row k ↔ JSON frame k, its time (k + 1)/60), over the keypoints `names` (all TRC labels if empty).
    pub(super) fn trc_reprojection(d: &Demo, names: &[&str]) -> Vec<f64> {
        d.cameras
            .cameras
            .iter()
            .zip(&d.tracks)
            .map(|(cam, track)| {
                let mut e = Vec::new();
                for (row, &t) in d.trc.time.iter().enumerate() {
                    // Pose2Sim numbers TRC frames from 1 for JSON frame 0.
                    let frame = (t * 60.0).round() as i64 - 1;
                    if !(1..=98).contains(&frame) {
                        continue;
                    }
                    let Ok(f) = track.frames.binary_search(&frame) else {
                        continue;
                    };
                    for (p, label) in d.trc.labels.iter().enumerate() {
                        if !names.is_empty() && !names.contains(&label.as_str()) {
                            continue;
                        }
                        let (Some(k), Some(x)) = (track.index_of(label), d.trc.get(row, p)) else {
                            continue;
                        };
                        let kp = track.get(f, k);
                        if !(kp.is_present() && kp.confidence > 0.3) {
                            continue;
                        }
                        if let Some((uv, _)) = cam.project(&Vector3::new(x.z, x.x, x.y)) {
                            e.push(((uv.x - kp.x).powi(2) + (uv.y - kp.y).powi(2)).sqrt());
                        }
                    }
                }
                median(e)
            })
            .collect()
    }

    #[test]
    fn issue_0014_pose2sim_triangulation_reprojects_as_published() {
        let Some(d) = load("Calib_qualisys.toml") else {
            return;
        };
        let med = trc_reprojection(&d, &[]);
        println!(
            "Pose2Sim TRC reprojected with Calib_qualisys.toml, median px per camera: {med:.2?}"
        );
        for (m, want) in med.iter().zip([11.4, 7.9, 17.3, 9.1]) {
            assert!((m - want).abs() < 0.1, "{med:?}");
        }
        let Some(s) = load("Calib_scene.toml") else {
            return;
        };
        let med = trc_reprojection(&s, &[]);
        println!("… with Calib_scene.toml: {med:.2?}");
        for (m, want) in med.iter().zip([16.3, 12.9, 24.1, 12.0]) {
            assert!((m - want).abs() < 0.1, "{med:?}");
        }
    }

    /// The direct fit of the demo (anatomical model, built-in openpose set, default options,
    /// two rounds of landmark calibration).
    pub(super) fn direct_fit(d: &Demo) -> (KeypointTrial, Landmarks, anatomik::ik::TrialSolution) {
        let fig = Figure::builtin("anatomical").unwrap();
        let lm = KeypointSet::builtin("openpose")
            .unwrap()
            .landmarks(&fig)
            .unwrap();
        let wfl = UpAxis::Z.world_from_lab();
        let tracks = d.tracks.iter().cloned().map(|t| (None, t)).collect();
        let trial = KeypointTrial::new(&d.cameras, &wfl, tracks, 60.0).unwrap();
        assert_eq!(
            trial.camera_names(),
            ["cam_01", "cam_02", "cam_03", "cam_04"]
        );
        let (lm, sol) = anatomik::ik::keypoints::solve_keypoints_calibrated(
            &lm,
            &trial,
            None,
            0..trial.num_frames(),
            &IkOptions::default(),
            &Default::default(),
            &mut |_| {},
        )
        .unwrap();
        (trial, lm, sol)
    }

    #[test]
    fn issue_0014_pose2sim_direct_fit_reprojection_against_the_triangulation() {
        let Some(d) = load("Calib_qualisys.toml") else {
            return;
        };
        let (trial, lm, sol) = direct_fit(&d);
        assert_eq!(sol.solved(), 100);
        let names: Vec<&str> = lm.keypoints.iter().map(|k| k.0.as_str()).collect();
        let reference = trc_reprojection(&d, &names);
        let ours: Vec<f64> = (0..4)
            .map(|c| {
                let mut e = Vec::new();
                for (f, row) in sol.errors.iter().enumerate() {
                    if !(1..=98).contains(&trial.aligned.frames[f]) {
                        continue;
                    }
                    for (k, v) in row.iter().enumerate() {
                        if sol.camera_of[k] == Some(c) && v.is_finite() {
                            e.push(*v);
                        }
                    }
                }
                median(e)
            })
            .collect();
        println!(
            "median reprojection px per camera over {names:?}, frames 1–98:\n  direct fit {ours:.2?}\n  Pose2Sim triangulation {reference:.2?}"
        );
        // Measured (docs/keypoints.md § Pose2Sim demo): below the triangulation in cam_01 and
        // cam_04; cam_02 within 10 % of it (+5 % measured); cam_03, whose detections disagree with the other
        // three views, up to a third above it.
        assert!(
            ours[0] < reference[0] && ours[3] < reference[3],
            "{ours:?} vs {reference:?}"
        );
        assert!(ours[1] < 1.10 * reference[1], "{ours:?} vs {reference:?}");
        assert!(ours[2] < 1.35 * reference[2], "{ours:?} vs {reference:?}");
    }

    #[test]
    fn issue_0014_pose2sim_direct_fit_angles_against_opensim() {
        let Some(d) = load("Calib_qualisys.toml") else {
            return;
        };
        let Some(mot) = crate::require_data!(
            "video2d/pose2sim_demo/opensim/S00_P00_T01_BalancingTrial_filt_butterworth_0-100_body25b.mot"
        ) else {
            return;
        };
        let (table, _) = anatomik::io::mot::read_mot(&mot).unwrap();
        let (trial, lm, sol) = direct_fit(&d);
        let pairs = [
            ("hip_flexion_r", "hip_flexion_r"),
            ("hip_adduction_r", "hip_adduction_r"),
            ("hip_rotation_r", "hip_rotation_r"),
            ("knee_flexion_r", "knee_angle_r"),
            ("ankle_angle_r", "ankle_angle_r"),
            ("subtalar_angle_r", "subtalar_angle_r"),
            ("hip_flexion_l", "hip_flexion_l"),
            ("hip_adduction_l", "hip_adduction_l"),
            ("hip_rotation_l", "hip_rotation_l"),
            ("knee_flexion_l", "knee_angle_l"),
            ("ankle_angle_l", "ankle_angle_l"),
            ("subtalar_angle_l", "subtalar_angle_l"),
        ];
        println!(
            "direct fit vs Pose2Sim's OpenSim IK (.mot), RMS over frames (deg), bias (ours − OpenSim):"
        );
        let mut knee = Vec::new();
        for (ours, theirs) in pairs {
            let c = lm.figure.coordinate_id(ours).unwrap().index();
            let col = table.column(theirs).unwrap();
            let (mut ss, mut sum, mut n) = (0.0, 0.0, 0usize);
            for (f, q) in sol.q.iter().enumerate() {
                // .mot row k has time (k + 1)/60 and belongs to JSON frame k.
                let frame = trial.aligned.frames[f] as usize;
                let (Some(v), true) = (col.get(frame), q[c].is_finite()) else {
                    continue;
                };
                let e = q[c].to_degrees() - v;
                ss += e * e;
                sum += e;
                n += 1;
            }
            let rms = (ss / n as f64).sqrt();
            println!(
                "  {ours:>17} vs {theirs:<17} RMS {rms:6.2}  bias {:6.2}",
                sum / n as f64
            );
            if ours.starts_with("knee") {
                knee.push(rms);
            }
        }
        // The knee is the best-observed angle: both fits agree on it to within 10° RMS.
        assert!(knee.iter().all(|k| *k < 10.0), "{knee:?}");
    }
}

mod projection {
    use anatomik::ik::Camera;
    use anatomik::io::camera::{
        CameraCalibration, CameraModel, DltCamera, LensDistortion, OpenCvCamera,
    };
    use nalgebra::{Rotation3, Vector3};
    use proptest::prelude::*;

    /// Central differences of the projection against its analytic 2 × 3 Jacobian.
    fn check(cam: &dyn Camera, x: Vector3<f64>) -> Result<(), TestCaseError> {
        let Some((_, j)) = cam.project(&x) else {
            return Ok(());
        };
        let h = 1e-6;
        for k in 0..3 {
            let mut d = Vector3::zeros();
            d[k] = h;
            let (Some((a, _)), Some((b, _))) = (cam.project(&(x + d)), cam.project(&(x - d)))
            else {
                return Ok(());
            };
            let fd = (a - b) / (2.0 * h);
            let err = (j.column(k) - fd).norm();
            prop_assert!(
                err < 1e-5 * fd.norm().max(1.0),
                "column {k}: {} vs {fd} ({err})",
                j.column(k)
            );
        }
        Ok(())
    }

    fn pinhole(
        r: [f64; 3],
        t: [f64; 3],
        f: f64,
        skew: f64,
        distortion: LensDistortion,
    ) -> OpenCvCamera {
        OpenCvCamera {
            rotation: *Rotation3::new(Vector3::from(r)).matrix(),
            translation: Vector3::from(t),
            fx: f,
            fy: f * 1.002,
            cx: 540.0,
            cy: 960.0,
            skew,
            distortion,
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]

        #[test]
        fn issue_0014_radial_tangential_jacobian_matches_central_differences(
            r in prop::array::uniform3(-0.6f64..0.6), t in prop::array::uniform3(-0.5f64..0.5),
            x in prop::array::uniform3(-0.8f64..0.8), f in 800.0f64..3000.0, skew in -2.0f64..2.0,
            k1 in -0.3f64..0.3, k2 in -0.3f64..0.3, p1 in -0.01f64..0.01, p2 in -0.01f64..0.01, k3 in -0.1f64..0.1,
        ) {
            let cam = pinhole(r, [t[0], t[1], 3.0 + t[2]], f, skew, LensDistortion::RadialTangential { k1, k2, p1, p2, k3 });
            check(&cam, Vector3::from(x))?;
        }

        #[test]
        fn issue_0014_fisheye_jacobian_matches_central_differences(
            r in prop::array::uniform3(-0.6f64..0.6), x in prop::array::uniform3(-1.5f64..1.5),
            k in prop::array::uniform4(-0.05f64..0.05), f in 300.0f64..1500.0,
        ) {
            let cam = pinhole(r, [0.0, 0.0, 2.0], f, 0.0, LensDistortion::Fisheye { k1: k[0], k2: k[1], k3: k[2], k4: k[3] });
            check(&cam, Vector3::from(x))?;
        }

        #[test]
        fn issue_0014_dlt_jacobian_matches_central_differences(
            r in prop::array::uniform3(-0.6f64..0.6), x in prop::array::uniform3(-0.8f64..0.8),
        ) {
            // A DLT made from a pinhole, P = K [R | t] / P₃₄, through the calibration type.
            let c = pinhole(r, [0.1, -0.2, 3.0], 1700.0, 0.0, LensDistortion::None);
            let k = nalgebra::Matrix3::new(c.fx, c.skew, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0);
            let m = k * c.rotation;
            let p4 = k * c.translation;
            let l: [f64; 11] = std::array::from_fn(|i| {
                let (row, col) = (i / 4, i % 4);
                (if col < 3 { m[(row, col)] } else { p4[row] }) / p4[2]
            });
            let cal = CameraCalibration { name: "dlt".into(), size: None, model: CameraModel::Dlt(DltCamera { coefficients: l }) };
            check(&cal, Vector3::from(x))?;
            let (a, b) = (cal.project(&Vector3::from(x)), c.project(&Vector3::from(x)));
            if let (Some(a), Some(b)) = (a, b) {
                prop_assert!((a.0 - b.0).norm() < 1e-6);
            }
        }
    }
}

mod readers {
    use anatomik::io::LengthUnit;
    use anatomik::io::camera::{
        CameraModel, CameraReadOptions, LensDistortion, QcaDistortion, parse_dlt, read_cameras,
    };
    use anatomik::io::keypoints::{KeypointReadOptions, read_keypoints};

    #[test]
    fn issue_0014_anipose_cameras_sort_numerically_in_millimetres() {
        let Some(p) =
            crate::require_data!("video2d/anipose/aniposelib_12cam-allen-mouse_calibration.toml")
        else {
            return;
        };
        let set = read_cameras(&p, &CameraReadOptions::default()).unwrap();
        assert_eq!(set.cameras.len(), 12);
        assert_eq!(set.units.unit(), LengthUnit::Mm);
        // Section order cam_0 … cam_11 (not cam_10 after cam_1): the names of cam_2 and cam_10.
        assert_eq!(set.cameras[0].name, "cam088");
        assert_eq!(set.cameras[1].name, "cam091");
        assert_eq!(set.cameras[2].name, "cam574");
        assert!((set.reported_error_px.unwrap() - 1.0).abs() < 10.0);
        let CameraModel::OpenCv(c) = &set.cameras[1].model else {
            panic!()
        };
        // translation 1450.55 mm → m.
        assert!((c.translation.z - 1.450551478333015).abs() < 1e-12);
    }

    #[test]
    fn issue_0014_qca_matches_pose2sims_conversion() {
        let Some(qca) = crate::require_data!("video2d/pose2sim_demo/calibration/Calib.qca.txt")
        else {
            return;
        };
        let Some(toml) =
            crate::require_data!("video2d/pose2sim_demo/calibration/Calib_qualisys.toml")
        else {
            return;
        };
        let opts = CameraReadOptions {
            qca_distortion: QcaDistortion::DividedBy64,
            ..Default::default()
        };
        let a = read_cameras(&qca, &opts).unwrap();
        let b = read_cameras(&toml, &CameraReadOptions::default()).unwrap();
        assert_eq!(a.cameras.len(), 4);
        for (x, y) in a.cameras.iter().zip(&b.cameras) {
            let (CameraModel::OpenCv(x), CameraModel::OpenCv(y)) = (&x.model, &y.model) else {
                panic!()
            };
            assert!(
                (x.rotation - y.rotation).norm() < 1e-6,
                "{} {}",
                x.rotation,
                y.rotation
            );
            assert!((x.translation - y.translation).norm() < 1e-6);
            assert!((x.fx - y.fx).abs() < 1e-6 && (x.cy - y.cy).abs() < 1e-6);
            let (
                LensDistortion::RadialTangential { k1: a1, .. },
                LensDistortion::RadialTangential { k1: b1, .. },
            ) = (x.distortion, y.distortion)
            else {
                panic!()
            };
            assert!((a1 - b1).abs() < 1e-9);
        }
    }

    #[test]
    fn issue_0014_dlt_coefficients_in_millimetres_convert_to_metres() {
        // A pinhole at 3 m written as an 11-row, 2-column DLT file in mm.
        let text = "-4.213,3.977\n0.187,0.402\n2.905,-2.841\n512.6,498.3\n-0.241,0.133\n4.660,4.702\n0.095,-0.311\n387.9,402.4\n-1.1e-4,1.6e-4\n-4.0e-5,-2.2e-5\n1.9e-3,1.7e-3\n";
        let set = parse_dlt(text, "coefs.csv", None).unwrap();
        assert_eq!(set.cameras.len(), 2);
        assert_eq!(set.units.unit(), LengthUnit::Mm);
        assert!(
            parse_dlt("1,2\n3\n", "bad.csv", None)
                .unwrap_err()
                .to_string()
                .contains("line 2")
        );
    }

    #[test]
    fn issue_0014_openpose_demo_folder_reads_body25b_and_keeps_the_subject() {
        let Some(p) = crate::require_data!("video2d/pose2sim_demo/pose/cam01_json") else {
            return;
        };
        let t = read_keypoints(&p, &KeypointReadOptions::default()).unwrap();
        assert_eq!(t.skeleton, "BODY_25B");
        assert_eq!((t.num_frames(), t.names.len()), (100, 25));
        assert_eq!(t.frames[0], 0);
        // The subject stands around u ≈ 400–560 px; the second person near the left edge.
        let hip = t.index_of("RHip").unwrap();
        assert!((0..100).all(|f| !t.get(f, hip).is_present() || t.get(f, hip).x > 250.0));
        assert!(
            t.warnings
                .iter()
                .any(|w| w.message.contains("more than one person"))
        );
    }

    #[test]
    fn issue_0014_deeplabcut_csv_and_h5_agree() {
        let Some(csv) = crate::require_data!(
            "video2d/deeplabcut/vid1_camera-1DLC_resnet50_TESTNov4shuffle1_10filtered.csv"
        ) else {
            return;
        };
        let Some(h5) = crate::require_data!(
            "video2d/deeplabcut/vid1_camera-1DLC_resnet50_TESTNov4shuffle1_10filtered.h5"
        ) else {
            return;
        };
        let a = read_keypoints(&csv, &KeypointReadOptions::default()).unwrap();
        let b = read_keypoints(&h5, &KeypointReadOptions::default()).unwrap();
        assert_eq!(a.names, ["bodypart1", "bodypart2", "bodypart3", "objectA"]);
        assert_eq!(a.names, b.names);
        assert_eq!(a.frames, b.frames);
        assert_eq!(a.frames.len(), 12);
        for (p, q) in a.points.iter().zip(&b.points) {
            assert!(
                (p.x - q.x).abs() < 1e-9 && (p.confidence - q.confidence).abs() < 1e-9,
                "{p:?} {q:?}"
            );
        }
        assert!((a.get(0, 0).x - 612.3765869140625).abs() < 1e-12);
    }

    #[test]
    fn issue_0014_deeplabcut_labelled_data_has_image_paths_and_empty_cells() {
        let Some(p) = crate::require_data!("video2d/deeplabcut/CollectedData_Mackenzie.csv") else {
            return;
        };
        let t = read_keypoints(&p, &KeypointReadOptions::default()).unwrap();
        assert_eq!(
            t.names,
            ["Hand", "Finger1", "Tongue", "Joystick1", "Joystick2"]
        );
        assert_eq!(t.frames.len(), 55);
        assert!(!t.get(0, 2).is_present()); // img005: Tongue unlabelled
        assert!(t.get(0, 0).is_present() && (t.get(0, 0).confidence - 1.0).abs() < 1e-15);
        let Some(d3) = crate::require_data!("video2d/deeplabcut/vid1_DLC_3D.csv") else {
            return;
        };
        let e = read_keypoints(&d3, &KeypointReadOptions::default()).unwrap_err();
        assert!(e.to_string().contains("3D"), "{e}");
    }
}

#[test]
fn issue_0014_synthetic_openpose_keypoints_fit_and_report() {
    // The built-in keypoint set's 15 landmarks (what a detector gives), not the markers.
    let (fig, truth) = synthetic();
    let lm = KeypointSet::builtin("openpose")
        .unwrap()
        .landmarks(&fig)
        .unwrap();
    let trial = project(&lm, &truth, None);
    let sol = solve_keypoints(
        &lm,
        &trial,
        None,
        0..trial.num_frames(),
        &IkOptions::default(),
        &mut |_| {},
    )
    .unwrap();
    let (rms, worst, name) = angle_rms(&lm.figure, &sol, &truth);
    let cold = sol.frames.iter().filter(|f| f.cold_start).count();
    println!(
        "synthetic openpose set, 4 cameras, 2 px, 10 % dropped: {rms:.3}° RMS (worst {name} {worst:.3}°), {:.2} iterations/frame, {cold} cold starts",
        sol.iterations_per_frame().unwrap()
    );
    assert_eq!(sol.solved(), truth.q.len());
    let cams = anatomik::report::camera_errors(&sol);
    assert_eq!(cams.len(), 4);
    // 2 px Gaussian noise per coordinate: a 2D error of median 2·√(2 ln 2) = 2.35 px.
    for c in &cams {
        let m = c.median_px.unwrap();
        assert!((1.8..3.2).contains(&m), "{c:?}");
    }
    // Fifteen landmarks observe less than the 34 markers do (no thigh or shank markers, the
    // trunk rigid on the pelvis; the MTP seen by two toe points only): measured 3.75° RMS,
    // worst mtp_angle_l 10.1°.
    assert!(rms < 4.0, "{rms}");
}

mod cli {
    use crate::cli::anatomik;
    use crate::common::TempDir;

    #[test]
    fn issue_0014_cli_solves_keypoints_and_writes_pixel_residuals() {
        let Some(demo) = crate::require_data!("video2d/pose2sim_demo") else {
            return;
        };
        let out = TempDir::new("kp-cli");
        let d = |rel: &str| demo.join(rel).display().to_string();
        let o = anatomik()
            .args(["solve", "--keypoints"])
            .args((1..=4).map(|c| d(&format!("pose/cam0{c}_json"))))
            .args([
                "--cameras",
                &d("calibration/Calib_qualisys.toml"),
                "--rate",
                "60",
            ])
            .args(["--calibrate-landmarks", "0", "--out", &out.str("")])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let summary: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(out.path("cam01_json_summary.json")).unwrap(),
        )
        .unwrap();
        let cams = summary["cameras"].as_array().unwrap();
        assert_eq!(cams.len(), 4);
        assert_eq!(cams[0]["name"], "cam_01");
        for c in cams {
            let m = c["median_px"].as_f64().unwrap();
            assert!(m > 3.0 && m < 30.0, "{c}");
            assert!(c["points"].as_u64().unwrap() > 1000);
        }
        assert!(summary["keypoints"]["cam_02/RKnee"].as_f64().is_some());
        let residuals = std::fs::read_to_string(out.path("cam01_json_residuals.csv")).unwrap();
        let header = residuals.lines().next().unwrap();
        assert!(
            header.contains("rms (px)") && header.contains("cam_03/LAnkle (px)"),
            "{header}"
        );
        assert!(
            std::fs::read_to_string(out.path("cam01_json.mot"))
                .unwrap()
                .contains("knee_flexion_r")
        );
    }

    #[test]
    fn issue_0014_cli_inspects_calibrations_and_keypoints() {
        let Some(demo) = crate::require_data!("video2d/pose2sim_demo") else {
            return;
        };
        let o = anatomik()
            .args([
                "inspect",
                "--json",
                &demo.join("calibration/Calib.qca.txt").display().to_string(),
            ])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(v["format"], "qca");
        assert_eq!(v["cameras"].as_array().unwrap().len(), 4);
        let o = anatomik()
            .args([
                "inspect",
                &demo.join("pose/cam02_json").display().to_string(),
            ])
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(
            text.contains("BODY_25B") && text.contains("100 frames"),
            "{text}"
        );
        // A file that is neither names the file and what it expected.
        let bad = crate::common::TempDir::new("kp-bad");
        std::fs::write(bad.path("x.csv"), "a,b\n1,2\n").unwrap();
        let o = anatomik()
            .args(["inspect", &bad.str("x.csv")])
            .output()
            .unwrap();
        assert!(!o.status.success());
        assert!(String::from_utf8_lossy(&o.stderr).contains("x.csv"));
    }
}

#[test]
fn issue_0014_problem_jacobian_with_landmarks_seen_by_four_cameras() {
    // Each landmark in every camera: the Jacobian contributions shared between the cameras that
    // see one landmark, with the robust loss, against central differences.
    use anatomik::ik::{Observation, ObservationKind, Projection, TrackingProblem};
    use anatomik_solvers::{Problem, numdiff};
    let (fig, truth) = synthetic();
    let lm = KeypointSet::builtin("openpose")
        .unwrap()
        .landmarks(&fig)
        .unwrap();
    let rig = synthetic_rig();
    let mut observations = Vec::new();
    for (name, marker, w) in &lm.keypoints {
        for (c, cam) in rig.iter().enumerate() {
            observations.push(Observation {
                marker: *marker,
                kind: ObservationKind::Projection(Projection {
                    camera: std::sync::Arc::new(cam.clone()),
                    view: c,
                    metres_per_pixel: 1e-3,
                }),
                weight: *w,
                label: format!("cam{c}/{name}"),
            });
        }
    }
    let free: Vec<anatomik::model::CoordId> = (0..lm.figure.nq())
        .map(|c| anatomik::model::CoordId(c as u32))
        .collect();
    let mut p = TrackingProblem::new(&lm.figure, observations.clone(), &free, Vec::new());
    p.set_losses(
        anatomik_solvers::Loss::Linear,
        anatomik_solvers::Loss::Cauchy { scale: 10.0 },
    );
    let q = &truth.q[37];
    let mut data = lm.figure.data();
    anatomik::kinematics::forward_kinematics(&lm.figure, &mut data, q);
    for (i, o) in observations.iter().enumerate() {
        let ObservationKind::Projection(v) = &o.kind else {
            unreachable!()
        };
        let (uv, _) = v.camera.project(&data.marker(o.marker)).unwrap();
        // Errors of 0–30 px, inliers and outliers of the loss.
        let d = (i % 7) as f64 * 5.0;
        p.set_target_weighted(
            i,
            Some(Vector3::new(uv.x + d, uv.y - 0.5 * d, 0.0)),
            0.4 + 0.1 * (i % 5) as f64,
        );
    }
    let mut x = nalgebra::DVector::from_vec(q.clone());
    x[lm.figure.coordinate_id("knee_flexion_l").unwrap().index()] += 0.05;
    let check = numdiff::check_jacobian(&mut p, &x, 1e-6);
    assert!(
        check.is_within(1e-6),
        "max relative error {} at {:?}",
        check.max_rel_error,
        check.worst
    );
    assert_eq!(p.num_residuals(), 2 * lm.keypoints.len() * 4);
}

#[test]
fn issue_0014_single_camera_fit_with_and_without_the_motion_prior() {
    // One camera (the first of the rig), the model's markers, 2 px noise, 10 % dropped.
    let (fig, truth) = synthetic();
    let lm = marker_set(&fig).landmarks(&fig).unwrap();
    let mut trial = project(&lm, &truth, None);
    trial.views.truncate(1);
    trial.aligned.rows.truncate(1);
    let plain = solve_keypoints(
        &lm,
        &trial,
        None,
        0..trial.num_frames(),
        &IkOptions::default(),
        &mut |_| {},
    )
    .unwrap();
    let prior_options = IkOptions {
        // Measured: 1e-5 → 1.83°, 1e-4 → 1.64°, 3e-4 → 2.86°, 1e-3 → 5.99°, 1e-2 → 16.4°.
        motion_prior: 1e-4,
        ..IkOptions::default()
    };
    let prior = solve_keypoints(
        &lm,
        &trial,
        None,
        0..trial.num_frames(),
        &prior_options,
        &mut |_| {},
    )
    .unwrap();
    let (a, _, _) = angle_rms(&lm.figure, &plain, &truth);
    let (b, _, _) = angle_rms(&lm.figure, &prior, &truth);
    // Depth: the root's distance from the camera.
    let depth_rms = |sol: &anatomik::ik::TrialSolution| {
        let tx = lm.figure.coordinate_id("pelvis_tz").unwrap().index();
        let v: Vec<f64> = sol
            .q
            .iter()
            .zip(&truth.q)
            .map(|(q, t)| (q[tx] - t[tx]).powi(2))
            .collect();
        (v.iter().sum::<f64>() / v.len() as f64).sqrt()
    };
    println!(
        "one camera: {a:.2}° RMS, pelvis_tz {:.1} mm RMS; with the motion prior: {b:.2}°, {:.1} mm",
        1e3 * depth_rms(&plain),
        1e3 * depth_rms(&prior)
    );
    assert_eq!(plain.solved(), truth.q.len());
    assert_eq!(prior.solved(), truth.q.len());
    assert!(b < a, "the prior should help one camera: {b} vs {a}");
}

#[test]
fn issue_0014_mixed_3d_markers_and_2d_keypoints_in_one_problem() {
    // The pelvis and thigh markers as 3D positions (1 mm noise), everything else only as 2D
    // keypoints in the four cameras: one problem per frame.
    let (fig, truth) = synthetic();
    let mut set = marker_set(&fig);
    let three_d =
        |n: &str| n.ends_with("ASI") || n.ends_with("PSI") || n.contains("THI") || n == "SACR";
    set.keypoints.retain(|k| !three_d(&k.name));
    let lm = set.landmarks(&fig).unwrap();
    let trial = project(&lm, &truth, None);
    let mut traj = truth.clean.clone();
    traj.time = (0..traj.num_samples()).map(|i| i as f64 / 100.0).collect();
    let labels: Vec<String> = fig
        .markers()
        .iter()
        .map(|m| m.name.clone())
        .filter(|n| three_d(n))
        .collect();
    let ms = anatomik::ik::MarkerSet {
        name: "3d".into(),
        entries: labels.iter().map(|l| (l.clone(), l.clone(), 1.0)).collect(),
        fixed: Vec::new(),
        measurements: Vec::new(),
    };
    let map = ms.resolve(&fig, &traj.labels, "3d").unwrap();
    let wfl = anatomik::math::Iso3::identity();
    let markers = anatomik::ik::MixedMarkers {
        traj: &traj,
        map: &map,
        world_from_lab: &wfl,
    };
    let sol = solve_keypoints(
        &lm,
        &trial,
        Some(markers),
        0..trial.num_frames(),
        &IkOptions::default(),
        &mut |_| {},
    )
    .unwrap();
    let (rms, worst, name) = angle_rms(&lm.figure, &sol, &truth);
    let n3 = sol.camera_of.iter().filter(|c| c.is_none()).count();
    println!(
        "mixed: {n3} 3D markers + {} 2D observations: {rms:.3}° RMS (worst {name} {worst:.3}°)",
        sol.labels.len() - n3
    );
    assert_eq!(n3, labels.len());
    assert!(
        sol.frames
            .iter()
            .all(|f| f.rms.is_finite() && f.rms_px.is_finite())
    );
    assert!(rms < 1.0, "{rms}");
}

mod robustness {
    use anatomik::io::camera::{QcaDistortion, parse_calibration_toml, parse_dlt, parse_qca};
    use anatomik::io::keypoints::{parse_dlc_csv, parse_keypoint_csv};
    use proptest::prelude::*;

    #[test]
    fn issue_0014_multi_animal_deeplabcut_csv_with_four_header_rows() {
        // maDLC layout: scorer, individuals, bodyparts, coords; three index columns.
        let text = "scorer,,,s,s,s,s,s,s\nindividuals,,,mus1,mus1,mus1,mus2,mus2,mus2\nbodyparts,,,nose,nose,nose,nose,nose,nose\ncoords,,,x,y,likelihood,x,y,likelihood\nlabeled-data,v1,img0.png,10,20,0.9,30,40,0.8\nlabeled-data,v1,img1.png,,,,31,41,0.7\n";
        let a = parse_dlc_csv(text, "ma.csv", None).unwrap();
        assert_eq!(
            (a.names.clone(), a.frames.clone()),
            (vec!["nose".to_string()], vec![0, 1])
        );
        assert!((a.get(0, 0).x - 10.0).abs() < 1e-12 && !a.get(1, 0).is_present());
        let b = parse_dlc_csv(text, "ma.csv", Some("mus2")).unwrap();
        assert!((b.get(1, 0).y - 41.0).abs() < 1e-12);
        let e = parse_dlc_csv(text, "ma.csv", Some("mus3"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("mus3") && e.contains("ma.csv"), "{e}");
    }

    fn shared(rel: &str) -> Option<String> {
        crate::common::data_root().map(|r| std::fs::read_to_string(r.join(rel)).unwrap())
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]

        /// Mutated and truncated real files never panic the readers: they read or say why.
        #[test]
        fn issue_0014_readers_never_panic_on_mutated_files(
            edits in prop::collection::vec((0.0f64..1.0, any::<u8>()), 0..6),
            cut in 0.0f64..1.0,
        ) {
            let files = [
                ("video2d/pose2sim_demo/calibration/Calib_scene.toml", 0),
                ("video2d/anipose/aniposelib_7cam-allen-mouse_calibration.toml", 0),
                ("video2d/pose2sim_demo/calibration/Calib.qca.txt", 1),
                ("video2d/deeplabcut/vid1_camera-2DLC_resnet50_TESTNov4shuffle2_10filtered.csv", 2),
                ("video2d/deeplabcut/CollectedData_Mackenzie.csv", 2),
            ];
            for (rel, kind) in files {
                let Some(text) = shared(rel) else {
                    crate::common::skip("the shared datasets");
                    return Ok(());
                };
                let b = crate::common::mutated_then_truncated(text.as_bytes(), &edits, cut);
                let t = String::from_utf8_lossy(&b);
                match kind {
                    0 => { let _ = parse_calibration_toml(&t, rel, None); }
                    1 => { let _ = parse_qca(&t, rel, QcaDistortion::AsWritten); }
                    _ => {
                        let _ = parse_dlc_csv(&t, rel, None);
                        let _ = parse_keypoint_csv(&t, rel);
                        let _ = parse_dlt(&t, rel, None);
                    }
                }
            }
        }
    }
}
