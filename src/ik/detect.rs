//! Which marker set a trial's labels belong to, and which of its points are not markers.
//!
//! A trial names its markers after a protocol. [`detect_markerset`] counts, for each built-in
//! set (Plug-in Gait, OpenSim gait2354, the joint-centre landmarks) and for the model's own
//! marker names (the identity set), how many of the trial's markers it names, and picks the set
//! naming the most; a protocol set wins a tie with the identity set (it carries the protocol's
//! weights and calibration flags). Fewer than [`MIN_DETECTED`] named markers leave the identity
//! set. The decision and its counts are reported ([`Detection::reason`]).
//!
//! Two kinds of points are never markers ([`non_markers`]): those the file marks as model outputs
//! (C3D `POINT:ANGLES`, `FORCES`, …: [`PointKind::ModelOutput`]), and Plug-in Gait's *virtual*
//! segment points — origin `O`, anterior `A`, lateral `L` and proximal `P` points of the pelvis
//! (`PELO`), femur (`LFEO`), tibia (`LTIO`), foot (`LFOO`), toe (`LTOO`), head (`HEDO`), clavicle
//! (`LCLO`), thorax (`TRXO`), humerus (`LHUO`), radius (`LRAO`) and hand (`LHNO`) — which Vicon
//! writes as ordinary points. They are recognised as a family (a file with at least
//! [`MIN_VIRTUAL`] of them), so that a lab's own `LTOL` marker in a file without the family stays
//! a marker. Without this, the identity set took PiG's virtual `LTOL`/`RTOL` for the models'
//! lateral toe markers.

use std::collections::HashSet;

use super::markerset::MarkerSet;
use crate::io::PointKind;
use crate::model::Figure;

/// The fewest markers a protocol set must name to be chosen.
pub const MIN_DETECTED: usize = 6;

/// The fewest Plug-in Gait virtual points that make a file's virtual-point family.
pub const MIN_VIRTUAL: usize = 8;

/// The label without a vendor subject prefix (`"Derrick:LASI"` → `"LASI"`).
pub fn bare_label(label: &str) -> &str {
    match label.rfind(':') {
        Some(i) if i + 1 < label.len() => &label[i + 1..],
        _ => label,
    }
}

/// Whether a label has the form of a Plug-in Gait virtual segment point (module docs).
///
/// ```
/// use anatomik::ik::detect::is_pig_virtual_point;
/// assert!(is_pig_virtual_point("PELO") && is_pig_virtual_point("LTOL"));
/// assert!(is_pig_virtual_point("Derrick:RHNP"));
/// assert!(!is_pig_virtual_point("LTOE") && !is_pig_virtual_point("LFHD"));
/// ```
pub fn is_pig_virtual_point(label: &str) -> bool {
    let l = bare_label(label);
    let Some(stem) = l
        .strip_suffix('O')
        .or_else(|| l.strip_suffix('A'))
        .or_else(|| l.strip_suffix('L'))
        .or_else(|| l.strip_suffix('P'))
    else {
        return false;
    };
    match stem {
        "PEL" | "HED" | "TRX" => true,
        _ => {
            let Some(segment) = stem.strip_prefix('L').or_else(|| stem.strip_prefix('R')) else {
                return false;
            };
            matches!(
                segment,
                "FE" | "TI" | "FO" | "TO" | "CL" | "HU" | "RA" | "HN"
            )
        }
    }
}

/// For each point, whether it is *not* a marker: a model output by its kind (`kinds[i]`; a
/// shorter slice means markers), or a Plug-in Gait virtual point of a file that has the family.
pub fn non_markers(labels: &[String], kinds: &[PointKind]) -> Vec<bool> {
    let virtual_family = labels.iter().filter(|l| is_pig_virtual_point(l)).count() >= MIN_VIRTUAL;
    labels
        .iter()
        .enumerate()
        .map(|(i, l)| {
            kinds.get(i) == Some(&PointKind::ModelOutput)
                || (virtual_family && is_pig_virtual_point(l))
        })
        .collect()
}

/// A marker set chosen from a trial's labels.
#[derive(Clone, Debug)]
pub struct Detection {
    /// The set.
    pub set: MarkerSet,
    /// Its built-in name (`plug-in-gait`, `gait2354`, `joint-centres`, `identity`).
    pub name: &'static str,
    /// How many of the trial's markers it names.
    pub named: usize,
    /// The trial's markers (points that are not model outputs or virtual points).
    pub markers: usize,
    /// The decision in words, with the counts of every candidate.
    pub reason: String,
}

/// Chooses the marker set for a trial of `labels` (with `kinds`, as in
/// [`MarkerSet::resolve_points`]) on `fig` (module documentation).
///
/// ```
/// use anatomik::ik::detect::detect_markerset;
/// use anatomik::model::Figure;
/// let fig = Figure::builtin("anatomical").unwrap();
/// let labels: Vec<String> = ["LASI", "RASI", "LPSI", "RPSI", "LKNE", "RKNE", "LANK", "RANK", "PELO",
///     "PELA", "PELL", "PELP", "LFEO", "LFEA", "LFEL", "LFEP", "LTOL", "RTOL"]
///     .iter().map(|s| s.to_string()).collect();
/// let d = detect_markerset(&fig, &labels, &[]);
/// assert_eq!(d.name, "plug-in-gait");
/// assert_eq!(d.markers, 8); // the virtual points are not markers
/// ```
pub fn detect_markerset(fig: &Figure, labels: &[String], kinds: &[PointKind]) -> Detection {
    let excluded = non_markers(labels, kinds);
    let present: HashSet<&str> = labels
        .iter()
        .zip(&excluded)
        .filter(|(_, x)| !**x)
        .flat_map(|(l, _)| [l.as_str(), bare_label(l)])
        .collect();
    let markers = excluded.iter().filter(|x| !**x).count();
    let named = |set: &MarkerSet| {
        set.entries
            .iter()
            .filter(|(label, model, _)| {
                present.contains(label.as_str()) && fig.marker_id(model).is_ok()
            })
            .count()
    };
    let identity = MarkerSet::identity(fig);
    let candidates: Vec<(&'static str, MarkerSet)> = vec![
        ("plug-in-gait", MarkerSet::plug_in_gait()),
        ("gait2354", MarkerSet::gait2354()),
        ("joint-centres", MarkerSet::joint_centres()),
    ];
    let identity_named = named(&identity);
    let mut counts: Vec<(&'static str, usize)> =
        candidates.iter().map(|(n, s)| (*n, named(s))).collect();
    counts.push(("identity", identity_named));
    let best = candidates
        .into_iter()
        .map(|(n, s)| {
            let k = named(&s);
            (n, s, k)
        })
        .filter(|(_, _, k)| *k >= MIN_DETECTED && *k >= identity_named)
        .max_by_key(|(_, _, k)| *k);
    let list = counts
        .iter()
        .map(|(n, k)| format!("{n} {k}"))
        .collect::<Vec<_>>()
        .join(", ");
    let excluded_n = labels.len() - markers;
    let not_markers = if excluded_n > 0 {
        format!(" ({excluded_n} model-output or virtual points left out)")
    } else {
        String::new()
    };
    match best {
        Some((name, set, k)) => Detection {
            reason: format!(
                "{name}: it names {k} of the trial's {markers} markers{not_markers} (named per set: {list})"
            ),
            set,
            name,
            named: k,
            markers,
        },
        None => Detection {
            reason: format!(
                "identity: no protocol set names {MIN_DETECTED} or more of the trial's {markers} markers{not_markers} beyond the model's own names (named per set: {list})"
            ),
            set: identity,
            name: "identity",
            named: identity_named,
            markers,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lone_ltol_is_a_marker_but_the_pig_family_is_not() {
        let lone: Vec<String> = ["LTOL", "LASI"].iter().map(|s| s.to_string()).collect();
        assert_eq!(non_markers(&lone, &[]), vec![false, false]);
        let mut family: Vec<String> = ["PELO", "PELA", "PELL", "PELP", "LFEO", "LFEA", "LFEL"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        family.push("LTOL".into());
        family.push("LASI".into());
        let x = non_markers(&family, &[]);
        assert!(x[..8].iter().all(|v| *v) && !x[8]);
    }

    #[test]
    fn model_outputs_are_not_markers() {
        let labels: Vec<String> = ["LHipAngles", "LASI"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        assert_eq!(
            non_markers(&labels, &[PointKind::ModelOutput, PointKind::Marker]),
            vec![true, false]
        );
    }
}
