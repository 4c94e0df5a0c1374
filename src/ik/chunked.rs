//! One long trial solved in parallel (`anatomik solve --jobs N`, issue #15): the frames are
//! split into chunks, each solved by [`solve_trial`] on its own thread, warm-started frame to
//! frame inside the chunk. A chunk after the first starts cold [`CHUNK_OVERLAP`] frames
//! before its own first frame and throws those frames away, so that by its first kept frame
//! it has settled where the sequential solve, warm-started from the frame before, is. Where
//! the solution is unique the results equal the sequential solve's to the solver's tolerance
//! (`tests/regression/issue_0015_speed.rs`: within 1e-6 rad).

use rayon::prelude::*;

use super::MarkerMap;
use super::trial::{IkError, IkOptions, TrialSolution, solve_trial};
use crate::io::MarkerTrajectories;
use crate::math::Iso3;
use crate::model::Figure;

/// The frames solved before a chunk's first kept frame and thrown away: the cold start
/// plus the warm frames that bring a chunk to the sequential solve's path.
pub const CHUNK_OVERLAP: usize = 20;

/// Chunks per thread: more than one, so that a thread slowed by the machine's other load
/// hands work to the others; few enough that the overlaps cost nothing (4 × 20 frames a
/// thread).
const CHUNKS_PER_JOB: usize = 4;

/// The shortest chunk (frames kept) worth a thread: ten overlaps.
const MIN_CHUNK: usize = 10 * CHUNK_OVERLAP;

/// [`solve_trial`] over `jobs` threads: the same arguments and the same result, frame for
/// frame, up to the solver's tolerance where the solution is unique. `jobs <= 1`, or a trial
/// too short to split (fewer than two chunks of 200 frames), runs [`solve_trial`] itself.
/// `progress` is called for every frame once the chunks are done; `seconds` is the wall time
/// of the whole parallel solve.
///
/// ```
/// use anatomik::ik::{IkOptions, MarkerSet, lab_to_world, solve_trial_chunked};
/// use anatomik::ik::synthetic::{SynthOptions, synthesize};
/// use anatomik::model::Figure;
/// let fig = Figure::builtin("anatomical").unwrap();
/// let trial = synthesize(&fig, &SynthOptions { seconds: 5.0, ..Default::default() }).unwrap();
/// let traj = &trial.markers;
/// let map = MarkerSet::identity(&fig).resolve(&fig, &traj.labels, "identity").unwrap();
/// let lab = lab_to_world(&fig, traj.up_axis, None).world_from_lab();
/// let opts = IkOptions::default();
/// let sol = solve_trial_chunked(&fig, traj, &map, &lab, 0..traj.num_samples(), &opts, 2, &mut |_| {}).unwrap();
/// assert_eq!(sol.frames.len(), 500);
/// ```
///
/// # Errors
/// As [`solve_trial`]. When a chunk fails (for example none of its frames solves), the whole
/// trial is solved sequentially, so that the error, or the partial result, is the sequential
/// one.
#[allow(clippy::too_many_arguments)]
pub fn solve_trial_chunked(
    fig: &Figure,
    traj: &MarkerTrajectories,
    map: &MarkerMap,
    world_from_lab: &Iso3,
    frames: std::ops::Range<usize>,
    options: &IkOptions,
    jobs: usize,
    progress: &mut dyn FnMut(usize),
) -> Result<TrialSolution, IkError> {
    let n = frames.len();
    let chunks = (jobs.saturating_mul(CHUNKS_PER_JOB)).min(n / MIN_CHUNK);
    if jobs <= 1 || chunks < 2 {
        return solve_trial(fig, traj, map, world_from_lab, frames, options, progress);
    }
    let start = std::time::Instant::now();
    // Kept ranges, contiguous and covering `frames`; each solved from `overlap` frames before.
    let bounds: Vec<(usize, std::ops::Range<usize>)> = (0..chunks)
        .map(|c| {
            let a = frames.start + c * n / chunks;
            let b = frames.start + (c + 1) * n / chunks;
            let from = if c == 0 {
                a
            } else {
                a.saturating_sub(CHUNK_OVERLAP).max(frames.start)
            };
            (a - from, from..b)
        })
        .collect();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| IkError::Options(format!("--jobs {jobs}: {e}")))?;
    let solved: Vec<Result<TrialSolution, IkError>> = pool.install(|| {
        bounds
            .par_iter()
            .map(|(_, range)| {
                solve_trial(
                    fig,
                    traj,
                    map,
                    world_from_lab,
                    range.clone(),
                    options,
                    &mut |_| {},
                )
            })
            .collect()
    });
    if solved.iter().any(Result::is_err) {
        return solve_trial(fig, traj, map, world_from_lab, frames, options, progress);
    }
    let mut parts = solved.into_iter().map(|r| r.expect("checked above"));
    let mut sol = parts.next().expect("two chunks or more");
    for ((skip, _), part) in bounds.iter().skip(1).zip(parts) {
        append(&mut sol, part, *skip);
    }
    sol.seconds = start.elapsed().as_secs_f64();
    for f in frames {
        progress(f);
    }
    Ok(sol)
}

/// Appends the frames of `part` after its first `skip` (the overlap) to `sol`; warnings not
/// already in `sol` are kept.
fn append(sol: &mut TrialSolution, part: TrialSolution, skip: usize) {
    sol.q.extend(part.q.into_iter().skip(skip));
    sol.observed.extend(part.observed.into_iter().skip(skip));
    sol.secondary.extend(part.secondary.into_iter().skip(skip));
    sol.errors.extend(part.errors.into_iter().skip(skip));
    sol.frames.extend(part.frames.into_iter().skip(skip));
    for w in part.warnings {
        if !sol.warnings.contains(&w) {
            sol.warnings.push(w);
        }
    }
}
