//! The lumbopelvic rhythm (paper §5.2: "motions of the hip are usually accompanied by motion
//! between the vertebral column and the pelvis and vice versa"): an optional coupling that makes
//! the lumbar extension a secondary motion of the hips.
//!
//! Off for marker IK (markers on the trunk observe the lumbar joint directly); for sparse
//! inputs — one camera, a BVH or keypoint set without a spine — it keeps the trunk on the
//! published lumbar–hip relation instead of leaving the lumbar extension unobserved:
//!
//! ```text
//! lumbar_extension = −ρ · (hip_flexion_r + hip_flexion_l) / 2
//! ```
//!
//! written as two coupled rotations about the lumbar extension axis, one per hip (two
//! consecutive rotations about one axis add exactly), so the coupling needs no new law. `ρ` is
//! the lumbar–hip ratio of sagittal trunk motion; it varies with the phase of the motion, age,
//! load and back pain (Vazirian, Van Dillen & Bazrgari 2016, *Int Musculoskelet Med* 38:51, a
//! review), so the caller chooses it; [`LUMBAR_HIP_RATIO_EXTENSION`] is one published mean.
//!
//! ```
//! use anatomik::model::ModelFile;
//! use anatomik::model::builtin::lumbopelvic::{LUMBAR_HIP_RATIO_EXTENSION, lumbopelvic_rhythm};
//! let file = ModelFile::parse(anatomik::model::builtin_source("anatomical").unwrap(), "anatomical")?;
//! let coupled = lumbopelvic_rhythm(&file, LUMBAR_HIP_RATIO_EXTENSION)?;
//! let (fig, _) = coupled.build("anatomical+lpr")?;
//! assert!(fig.coordinate_id("lumbar_extension").is_err()); // no longer free
//! # Ok::<(), anatomik::model::ModelError>(())
//! ```

use crate::math::Real;
use crate::model::{CouplingSpec, ModelError, ModelFile, MotionSection};

/// The mean lumbar–hip ratio of healthy men in trunk extension (Tojima et al. 2016, *J Hum
/// Kinet* 50:53–62: 1.6 over the backward phase).
pub const LUMBAR_HIP_RATIO_EXTENSION: Real = 1.6;

/// The primary coordinate the rhythm replaces.
pub const LUMBAR_EXTENSION: &str = "lumbar_extension";

/// `file` with the lumbar extension coupled to the two hip flexions with lumbar–hip ratio
/// `ratio` (module documentation). The coordinate `lumbar_extension` is removed; its motion is
/// replaced by `lumbar_extension_hip_r` and `lumbar_extension_hip_l`, reported as secondary
/// motions.
///
/// # Errors
/// [`ModelError::Invalid`] when `ratio` is not finite, the model has no `lumbar_extension`
/// driving one rotation, or no `hip_flexion_r` / `hip_flexion_l`.
pub fn lumbopelvic_rhythm(file: &ModelFile, ratio: Real) -> Result<ModelFile, ModelError> {
    let invalid = |reason: String| ModelError::Invalid {
        path: format!("<{} with the lumbopelvic rhythm>", file.figure.name),
        element: "lumbopelvic rhythm".into(),
        reason,
    };
    if !ratio.is_finite() {
        return Err(invalid(format!(
            "the lumbar–hip ratio {ratio} is not finite"
        )));
    }
    let has = |name: &str| {
        file.links
            .iter()
            .any(|l| l.joint.coordinates.iter().any(|c| c.name == name))
    };
    for hip in ["hip_flexion_r", "hip_flexion_l"] {
        if !has(hip) {
            return Err(invalid(format!("the model has no coordinate {hip:?}")));
        }
    }
    let mut out = file.clone();
    let Some(joint) = out
        .links
        .iter_mut()
        .map(|l| &mut l.joint)
        .find(|j| j.coordinates.iter().any(|c| c.name == LUMBAR_EXTENSION))
    else {
        return Err(invalid(format!(
            "the model has no coordinate {LUMBAR_EXTENSION:?}"
        )));
    };
    let at = joint
        .motions
        .iter()
        .position(|m| {
            m.coordinate.as_deref() == Some(LUMBAR_EXTENSION)
                && m.coupling.is_none()
                && m.rotation.is_some()
        })
        .ok_or_else(|| {
            invalid(format!(
                "{LUMBAR_EXTENSION:?} drives no rotation of joint {:?}",
                joint.name
            ))
        })?;
    let primary = joint.motions.remove(at);
    // The file's angle unit applies to both sides of a linear law, so the slope is unit-free.
    let coupled = ["r", "l"].map(|s| MotionSection {
        name: Some(format!("{LUMBAR_EXTENSION}_hip_{s}")),
        rotation: primary.rotation.clone(),
        coordinate: Some(format!("hip_flexion_{s}")),
        coupling: Some(CouplingSpec {
            linear: Some([-ratio / 2.0, 0.0]),
            ..Default::default()
        }),
        ..Default::default()
    });
    for (k, m) in coupled.into_iter().enumerate() {
        joint.motions.insert(at + k, m);
    }
    joint.coordinates.retain(|c| c.name != LUMBAR_EXTENSION);
    out.figure.name = format!("{}+lumbopelvic", file.figure.name);
    Ok(out)
}
