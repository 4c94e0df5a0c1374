//! The tracking problem's Jacobian (weights, normalisation, missing markers, coordinate tasks,
//! 2D projections through distorted lenses, confidences, robust losses, the motion prior)
//! against `anatomik_solvers::numdiff` central differences.

use std::sync::Arc;

use anatomik::ik::{CoordinateTask, Observation, ObservationKind, Projection, TrackingProblem};
use anatomik::io::camera::{LensDistortion, OpenCvCamera};
use anatomik::model::{CoordId, Figure};
use anatomik_solvers::{Problem, numdiff};
use nalgebra::{DVector, Vector3};

#[test]
fn tracking_problem_jacobian_matches_central_differences() {
    let fig = Figure::builtin("anatomical").unwrap();
    let camera = Arc::new(OpenCvCamera {
        rotation: *nalgebra::Rotation3::from_euler_angles(0.0, -std::f64::consts::FRAC_PI_2, 0.0)
            .matrix(),
        translation: Vector3::new(0.0, -0.9, 3.5),
        fx: 1680.0,
        fy: 1676.0,
        cx: 960.0,
        cy: 540.0,
        skew: 0.5,
        // Calib_scene.toml's cam01 lens.
        distortion: LensDistortion::RadialTangential {
            k1: -0.0531,
            k2: 0.1510,
            p1: -0.00012,
            p2: 0.00065,
            k3: 0.0,
        },
    });
    let mut observations = Vec::new();
    for (i, m) in fig.markers().iter().enumerate() {
        let kind = if i % 3 == 0 {
            ObservationKind::Projection(Projection {
                camera: camera.clone(),
                view: 0,
                metres_per_pixel: 1e-3,
            })
        } else {
            ObservationKind::Position
        };
        observations.push(Observation {
            marker: anatomik::model::MarkerId(i as u32),
            kind,
            weight: 0.5 + (i % 4) as f64,
            label: m.name.clone(),
        });
    }
    let free: Vec<CoordId> = (0..fig.nq()).map(|c| CoordId(c as u32)).collect();
    let tasks = vec![
        CoordinateTask {
            coordinate: fig.coordinate_id("mtp_angle_r").unwrap(),
            value: 0.1,
            weight: 1000.0,
        },
        CoordinateTask {
            coordinate: fig.coordinate_id("subtalar_angle_l").unwrap(),
            value: -0.05,
            weight: 10.0,
        },
    ];
    let mut p = TrackingProblem::with_prior(&fig, observations, &free, tasks, 0.3);
    // Robust losses on both kinds, scales where some errors are inliers and some not.
    p.set_losses(
        anatomik_solvers::Loss::Cauchy { scale: 0.004 },
        anatomik_solvers::Loss::SoftL1 { scale: 3.0 },
    );
    // Targets: the markers at a perturbed pose (projected for 2D observations); some missing.
    let mut q: Vec<f64> = fig.default_q().iter().copied().collect();
    for (c, v) in q.iter_mut().enumerate() {
        *v += 0.05 * ((c * 7 % 5) as f64 - 2.0);
    }
    q[fig.coordinate_id("knee_flexion_r").unwrap().index()] = 0.52; // inside a helical step
    let mut data = fig.data();
    anatomik::kinematics::forward_kinematics(&fig, &mut data, &q);
    for i in 0..fig.markers().len() {
        let x = data.markers()[i] + Vector3::new(0.003, -0.002, 0.004);
        let target = if i % 3 == 0 {
            use anatomik::ik::Camera;
            let (uv, _) = camera.project(&x).unwrap();
            Vector3::new(uv.x + 2.0, uv.y - 1.0, 0.0)
        } else {
            x
        };
        let confidence = 0.3 + 0.1 * (i % 5) as f64;
        p.set_target_weighted(i, if i % 7 == 5 { None } else { Some(target) }, confidence);
    }
    let prediction: Vec<f64> = q.iter().map(|v| v + 0.01).collect();
    p.set_prior(Some(&prediction));
    let mut x = DVector::from_vec(q.clone());
    x[fig.coordinate_id("hip_flexion_l").unwrap().index()] += 0.1;
    let check = numdiff::check_jacobian(&mut p, &x, 1e-6);
    println!(
        "tracking problem: max relative error {:.2e} at {:?}",
        check.max_rel_error, check.worst
    );
    assert!(
        check.is_within(1e-6),
        "max relative error {} at {:?}",
        check.max_rel_error,
        check.worst
    );
    // Missing markers contribute zero rows.
    let mut r = DVector::zeros(p.num_residuals());
    p.evaluate(&x, &mut r, None).unwrap();
    let missing = 5; // i % 7 == 5
    let row = p.row_start(missing);
    assert!((row..row + 3).all(|k| r[k].abs() < f64::MIN_POSITIVE));
}
