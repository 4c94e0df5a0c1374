//! Scaling a model file segment by segment: which scale factor applies to which length is
//! decided here, once, for the plain-data [`ModelFile`] (`Figure::rescale_from` applies the
//! same rule to a built figure; a test checks that both agree).

use std::collections::HashMap;

use crate::math::Real;
use crate::model::{CouplingSpec, FileLength, FrameSpec, ModelFile, MotionSection, Quantity};

/// The file's length unit in metres.
pub(crate) fn length_unit(file: &ModelFile) -> Real {
    match file.units.length {
        FileLength::Metres => 1.0,
        FileLength::Millimetres => 1e-3,
    }
}

fn scale3(v: &mut [Real; 3], s: Real) {
    for x in v.iter_mut() {
        *x *= s;
    }
}

fn scale_frame(f: &mut FrameSpec, s: Real) {
    if let Some(t) = f.translation.as_mut() {
        scale3(t, s);
    }
}

fn scale_coupling(c: &mut CouplingSpec, s: Real) {
    if let Some(l) = c.linear.as_mut() {
        l[0] *= s;
        l[1] *= s;
    }
    if let Some(p) = c.polynomial.as_mut() {
        p.iter_mut().for_each(|v| *v *= s);
    }
    if let Some(sp) = c.spline.as_mut() {
        sp.y.iter_mut().for_each(|v| *v *= s);
    }
    if let Some(v) = c.constant.as_mut() {
        *v *= s;
    }
}

fn scale_motion(m: &mut MotionSection, s: Real) {
    if let Some(r) = m.rotation.as_mut() {
        if let Some(p) = r.point.as_mut() {
            scale3(p, s);
        }
        if let Some(p) = r.pitch.as_mut() {
            *p *= s;
        }
    }
    if let (Some(_), Some(c)) = (m.translation.as_ref(), m.coupling.as_mut()) {
        scale_coupling(c, s);
    }
    if let Some(h) = m.helical.as_mut() {
        scale_frame(&mut h.base, s);
        for st in &mut h.steps {
            scale3(&mut st.point, s);
            st.slide *= s;
        }
    }
}

/// Scales a model file segment by segment (uniform factor per link; links not in `scales` keep
/// factor 1).
///
/// The scale of link `k` applies to every length expressed in link `k`'s frame or in the frame
/// of a joint whose parent is `k` — OpenSim's rule that a joint's parent offset scales with the
/// parent body:
///
/// - the markers on `k` (offsets);
/// - for each joint whose parent link is `k`: its `frame` translation, its `child_frame`
///   translation (OpenSim would scale the child offset with the child body; the built-in models
///   have none), rotation axis points and pitches, helical tables (base translation, step
///   points and slides) and the laws of coupled translations.
///
/// Not scaled: the root joint's frame and the figure's world frame, angles and axis directions,
/// and translations driven by a primary coordinate (their values are coordinates). The figure
/// height is multiplied by the mean factor.
///
/// ```
/// use std::collections::HashMap;
/// use anatomik::ik::scale_model;
/// use anatomik::model::ModelFile;
/// let file = ModelFile::parse(anatomik::model::builtin_source("hinge").unwrap(), "hinge").unwrap();
/// let scaled = scale_model(&file, &HashMap::from([("femur_r".to_string(), 1.1)]));
/// let knee = |f: &ModelFile| f.links.iter().find(|l| l.name == "tibia_r").unwrap()
///     .joint.frame.translation.unwrap()[1];
/// assert!((knee(&scaled) - 1.1 * knee(&file)).abs() < 1e-12);
/// ```
pub fn scale_model(file: &ModelFile, scales: &HashMap<String, Real>) -> ModelFile {
    let mut out = file.clone();
    let of = |name: &str| scales.get(name).copied().unwrap_or(1.0);
    let coupled = coupled_lengths(file);
    for link in &mut out.links {
        let Some(parent) = link.parent.as_deref() else {
            continue;
        };
        let s = of(parent);
        scale_frame(&mut link.joint.frame, s);
        scale_frame(&mut link.joint.child_frame, s);
        for m in &mut link.joint.motions {
            // A translation driven by a coupled length coordinate takes its value from that
            // coordinate's law, scaled below (issue #16).
            if m.coordinate.as_ref().is_some_and(|c| coupled.contains(c)) {
                continue;
            }
            scale_motion(m, s);
        }
        // A coupled length coordinate scales with its joint's parent, as OpenSim scales a
        // CoordinateCouplerConstraint's scale_factor.
        for c in &mut link.joint.coordinates {
            if c.quantity == Quantity::Length
                && let Some(cp) = c.coupled.as_mut()
            {
                scale_coupling(&mut cp.law, s);
            }
        }
    }
    for m in &mut out.markers {
        scale3(&mut m.offset, of(&m.link));
    }
    if let Some(h) = out.figure.height.as_mut() {
        let n = file.links.len().max(1) as Real;
        let mean = file.links.iter().map(|l| of(&l.name)).sum::<Real>() / n;
        *h *= mean;
    }
    out
}

/// The coupled (dependent) coordinates that are lengths: their laws scale, not the
/// translations they drive.
pub(crate) fn coupled_lengths(file: &ModelFile) -> std::collections::HashSet<String> {
    file.links
        .iter()
        .flat_map(|l| &l.joint.coordinates)
        .filter(|c| c.coupled.is_some() && c.quantity == Quantity::Length)
        .map(|c| c.name.clone())
        .collect()
}
