//! Whole-trial IK in frames/s, single thread, on the bundled synthetic trial
//! (`datasets/synthetic/walk_anatomical.trc`, 300 frames, 34 markers, 1 mm noise, 5 % gaps).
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
    // The lower-body figures: this trial has lower-body markers only (benches/ik_whole_body.rs
    // has the whole body).
    for model in ["anatomical-lower", "hinge-lower"] {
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

criterion_group!(benches, bench);
criterion_main!(benches);
