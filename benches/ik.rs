//! Whole-trial IK in frames/s, single thread, on the bundled synthetic trial
//! (`datasets/synthetic/walk_anatomical.trc`, 300 frames, 34 markers, 1 mm noise, 5 % gaps).
//!
//! The 2D group: the direct fit of the built-in `openpose` keypoint set (15 landmarks) in four
//! cameras (`ik::keypoints::synthetic_rig`, 2 px noise, 10 % dropped) on one synthetic gait
//! cycle (110 frames), without landmark calibration.
//!
//! `cargo bench --bench ik`
#![allow(missing_docs)] // criterion_group! generates undocumented items
use anatomik::ik::{IkOptions, MarkerSet, solve_trial};
use anatomik::io::trc::{TrcReadOptions, read_trc};
use anatomik::model::Figure;
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::path::Path;

fn bench(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("datasets/synthetic/walk_anatomical.trc");
    let (traj, _) = read_trc(&path, &TrcReadOptions::default()).unwrap();
    let mut g = c.benchmark_group("ik trial");
    g.throughput(Throughput::Elements(traj.num_samples() as u64));
    for model in ["anatomical", "hinge"] {
        let fig = Figure::builtin(model).unwrap();
        let map = MarkerSet::identity(&fig)
            .resolve(&fig, &traj.labels, "identity")
            .unwrap();
        let opts = IkOptions::default();
        g.bench_function(
            format!("{model} model, {} frames", traj.num_samples()),
            |b| {
                b.iter(|| {
                    solve_trial(
                        &fig,
                        &traj,
                        &map,
                        &traj.up_axis.world_from_lab(),
                        0..traj.num_samples(),
                        &opts,
                        &mut |_| {},
                    )
                    .unwrap()
                })
            },
        );
    }
    g.finish();
}

fn bench_keypoints(c: &mut Criterion) {
    use anatomik::ik::keypoints::{SyntheticKeypoints, synthetic_keypoints, synthetic_rig};
    use anatomik::ik::synthetic::{SynthOptions, synthesize};
    use anatomik::ik::{KeypointSet, solve_keypoints};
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
    let lm = KeypointSet::builtin("openpose")
        .unwrap()
        .landmarks(&fig)
        .unwrap();
    let trial = synthetic_keypoints(
        &lm,
        &truth.q,
        &synthetic_rig(),
        &SyntheticKeypoints {
            noise_px: 2.0,
            drop: 0.1,
            outliers: None,
            image: [1920.0, 1080.0],
            rate_hz: 100.0,
            seed: 14,
        },
    );
    let opts = IkOptions::default();
    let mut g = c.benchmark_group("ik keypoints");
    g.throughput(Throughput::Elements(trial.num_frames() as u64));
    g.bench_function(
        format!(
            "anatomical, 4 cameras, 15 keypoints, {} frames",
            trial.num_frames()
        ),
        |b| {
            b.iter(|| {
                solve_keypoints(&lm, &trial, None, 0..trial.num_frames(), &opts, &mut |_| {})
                    .unwrap()
            })
        },
    );
    g.finish();
}

criterion_group!(benches, bench, bench_keypoints);
criterion_main!(benches);
