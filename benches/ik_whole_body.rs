//! Whole-body IK in frames/s, single thread (issue 12's speed bar: ≥ 15 000 frames/s): a
//! synthetic whole-body walk (`ik::synthetic`: 3 s at 100 Hz, gait with arm swing and trunk
//! counter-rotation, 1 mm noise, 5 % gaps) seen through the full-body Plug-in Gait marker set
//! (39 markers), solved with the whole-body `anatomical` and `hinge` figures (40 primary
//! coordinates).
//!
//! `cargo bench --bench ik_whole_body`
#![allow(missing_docs)] // criterion_group! generates undocumented items
use anatomik::ik::synthetic::{SynthOptions, synthesize};
use anatomik::ik::{IkOptions, MarkerSet, solve_trial};
use anatomik::model::Figure;
use criterion::{Criterion, Throughput, criterion_group, criterion_main};

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("ik whole body");
    for model in ["anatomical", "hinge"] {
        let fig = Figure::builtin(model).unwrap();
        let traj = synthesize(&fig, &SynthOptions::default()).unwrap().markers;
        let map = MarkerSet::plug_in_gait()
            .resolve_trial(&fig, &traj, "plug-in-gait")
            .unwrap();
        let n = traj.num_samples();
        g.throughput(Throughput::Elements(n as u64));
        let opts = IkOptions::default();
        g.bench_function(
            format!(
                "{model} model, {} PiG markers, {} coordinates, {n} frames",
                map.pairs.len(),
                fig.nq()
            ),
            |b| {
                b.iter(|| {
                    solve_trial(
                        &fig,
                        &traj,
                        &map,
                        &traj.up_axis.world_from_lab(),
                        0..n,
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
