//! Retargeting the 4 918-frame LAFAN1 walk (`../shared/datasets/bvh/lafan1_walk4_subject1.bvh`,
//! or `$ANATOMIK_DATA/bvh/…`) onto the built-in figures, single thread, in frames/s: the
//! skeleton's unit and up-axis guess, the landmarks, the segment scales and the IK of every
//! frame (`retarget`), and the IK alone (`solve_trial` on the landmark targets). Reading the
//! file is timed apart.
//!
//! `cargo bench --bench retarget`
#![allow(missing_docs)] // criterion_group! generates undocumented items
use std::path::PathBuf;

use anatomik::ik::retarget::{detect_mapping, landmark_trajectories, retarget_figure};
use anatomik::ik::{
    IkOptions, RetargetOptions, SkeletonLandmarks, lab_to_world, retarget, solve_trial,
};
use anatomik::io::bvh::read_bvh;
use anatomik::model::{ModelFile, builtin_source};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};

fn lafan1() -> Option<PathBuf> {
    let root = std::env::var_os("ANATOMIK_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/datasets"));
    let p = root.join("bvh/lafan1_walk4_subject1.bvh");
    p.exists().then_some(p)
}

fn bench(c: &mut Criterion) {
    let Some(path) = lafan1() else {
        eprintln!("SKIPPED retarget bench: bvh/lafan1_walk4_subject1.bvh is missing");
        return;
    };
    let mut g = c.benchmark_group("bvh read");
    g.sample_size(20);
    let bytes = std::fs::metadata(&path).unwrap().len();
    g.throughput(Throughput::Bytes(bytes));
    g.bench_function("lafan1_walk4_subject1.bvh (3.45 MB)", |b| {
        b.iter(|| read_bvh(&path).unwrap())
    });
    g.finish();

    let bvh = read_bvh(&path).unwrap();
    let mapping = detect_mapping(&bvh.skeleton).unwrap();
    let mut g = c.benchmark_group("retarget");
    g.sample_size(10);
    g.throughput(Throughput::Elements(bvh.num_frames() as u64));
    for model in ["anatomical", "hinge"] {
        let file = ModelFile::parse(builtin_source(model).unwrap(), model).unwrap();
        g.bench_function(
            format!("{model}: whole retarget, {} frames", bvh.num_frames()),
            |b| {
                b.iter(|| {
                    retarget(
                        &bvh,
                        &file,
                        model,
                        &mapping,
                        &RetargetOptions::default(),
                        &mut |_| {},
                    )
                    .unwrap()
                })
            },
        );
        let sk = SkeletonLandmarks::new(&bvh, &mapping, None, None).unwrap();
        let rf = retarget_figure(&file, model, &sk, true).unwrap();
        let (targets, map) = landmark_trajectories(&sk, &rf);
        let w = lab_to_world(&rf.figure, targets.up_axis, None).world_from_lab();
        let opts = IkOptions::default();
        g.bench_function(
            format!("{model}: IK only, {} frames", bvh.num_frames()),
            |b| {
                b.iter(|| {
                    solve_trial(
                        &rf.figure,
                        &targets,
                        &map,
                        &w,
                        0..targets.num_samples(),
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
