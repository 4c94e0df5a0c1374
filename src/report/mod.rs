//! Reports: trial summaries and the files a solve writes (joint curves, residuals, summary);
//! model comparisons (paired statistics, plots, a self-contained HTML page); the interactive 3D
//! view of a solved trial (`view`).

pub mod angles;
mod compare;
pub mod events;
pub mod gait;
mod html;
mod outputs;
pub mod plots;
pub mod quality;
mod study;
mod summary;
pub mod view;

pub use compare::{
    Comparison, MarkerDiff, ModelResult, ModelRun, PairComparison, PairedStat, Region, RegionDiff,
    compare, marker_regions, summary_paragraph, t_quantile_975, to_markdown,
};
pub use html::{compare_html, compare_html_with, escape_html, figure, page_end, page_start};
pub use outputs::{
    TrialOutputOptions, TrialOutputs, write_trial_outputs, write_trial_outputs_timed,
    write_trial_outputs_with,
};
pub use study::{Study, StudyMarker, StudyPair, study, study_html};
pub use summary::{
    CalibrationSummary, CameraErrors, PathOrigin, SetupPaths, TrialSummary, camera_errors,
    summarize,
};
