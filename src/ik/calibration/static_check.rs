//! Is a "static" trial static? How far each marker moves during the static window.
//!
//! OpenSim's MarkerPlacer has the same check (`max_marker_movement`). A marker's movement is
//! the largest distance, over the window's frames, from its mean position. Standing still, a
//! subject sways by a few millimetres (subject01_static 1–2 s: 4.3 mm at most, measured by
//! `calib_static_check_passes_a_standing_trial_and_flags_a_walk`); a walk moves markers by
//! metres.

use std::ops::Range;

use serde::Serialize;

use crate::io::MarkerTrajectories;
use crate::math::{Real, Vec3};

/// The default threshold of the static check (m): 2 cm.
pub const STATIC_MOVEMENT_LIMIT: Real = 0.02;

/// How far one marker moves during the static window.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MarkerMovement {
    /// The trial label.
    pub label: String,
    /// Largest distance from its mean position (mm).
    pub movement_mm: Real,
    /// Frames in which it is present.
    pub frames: usize,
}

/// The static check of a window: every marker's movement, largest first.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StaticCheck {
    /// Frames of the window, `[start, end)`.
    pub frames: [usize; 2],
    /// The threshold (mm).
    pub limit_mm: Real,
    /// Markers that move more than the threshold, largest first.
    pub moving: Vec<MarkerMovement>,
    /// The marker that moves most, and by how much.
    pub largest: Option<MarkerMovement>,
}

impl StaticCheck {
    /// `true` when no marker moves more than the threshold.
    pub fn passed(&self) -> bool {
        self.moving.is_empty()
    }
}

impl std::fmt::Display for StaticCheck {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.passed() {
            return match &self.largest {
                Some(m) => write!(
                    f,
                    "the static window is still: no marker moves more than {:.0} mm (largest {} {:.1} mm)",
                    self.limit_mm, m.label, m.movement_mm
                ),
                None => write!(f, "the static window holds no marker"),
            };
        }
        let list: Vec<String> = self
            .moving
            .iter()
            .take(5)
            .map(|m| format!("{} {:.0} mm", m.label, m.movement_mm))
            .collect();
        write!(
            f,
            "{} markers move more than {:.0} mm during the static window (frames {}–{}): {}{}; this is not a static trial (pick a still window with --from/--to, or calibrate from a motion trial with `solve --calibrate auto`)",
            self.moving.len(),
            self.limit_mm,
            self.frames[0],
            self.frames[1].saturating_sub(1),
            list.join(", "),
            if self.moving.len() > 5 { ", …" } else { "" }
        )
    }
}

/// Checks the window `frames` of `traj`: markers (those listed in `labels`, or every point
/// when `labels` is empty) moving more than `limit` metres from their mean position.
///
/// ```
/// use anatomik::ik::calibration::{static_check, STATIC_MOVEMENT_LIMIT};
/// use anatomik::io::{LengthUnit, MarkerTrajectories, PointKind, UnitSource, UpAxis};
/// use anatomik::math::Vec3;
/// let traj = MarkerTrajectories {
///     labels: vec!["A".into()], kinds: vec![PointKind::Marker], rate_hz: 100.0,
///     time: vec![0.0, 0.01, 0.02],
///     positions: vec![Vec3::zeros(), Vec3::new(0.1, 0.0, 0.0), Vec3::zeros()],
///     source_units: UnitSource::File(LengthUnit::M), up_axis: UpAxis::Y, first_sample: 0,
/// };
/// let check = static_check(&traj, 0..3, &[], STATIC_MOVEMENT_LIMIT);
/// assert!(!check.passed());
/// assert!((check.moving[0].movement_mm - 66.7).abs() < 0.1);
/// ```
pub fn static_check(
    traj: &MarkerTrajectories,
    frames: Range<usize>,
    labels: &[String],
    limit: Real,
) -> StaticCheck {
    let frames = frames.start.min(traj.num_samples())..frames.end.min(traj.num_samples());
    let mut all: Vec<MarkerMovement> = Vec::new();
    for (p, label) in traj.labels.iter().enumerate() {
        if !labels.is_empty() && !labels.contains(label) {
            continue;
        }
        if traj
            .kinds
            .get(p)
            .is_some_and(|k| *k != crate::io::PointKind::Marker)
        {
            continue;
        }
        let v: Vec<Vec3> = frames.clone().filter_map(|f| traj.get(f, p)).collect();
        if v.is_empty() {
            continue;
        }
        let mean = v.iter().sum::<Vec3>() / v.len() as Real;
        let movement = v.iter().map(|x| (x - mean).norm()).fold(0.0, Real::max);
        all.push(MarkerMovement {
            label: label.clone(),
            movement_mm: movement * 1e3,
            frames: v.len(),
        });
    }
    all.sort_by(|a, b| b.movement_mm.total_cmp(&a.movement_mm));
    StaticCheck {
        frames: [frames.start, frames.end],
        limit_mm: limit * 1e3,
        largest: all.first().cloned(),
        moving: all
            .iter()
            .filter(|m| m.movement_mm > limit * 1e3)
            .cloned()
            .collect(),
    }
}
