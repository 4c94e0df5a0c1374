//! The EVENT group: the gait events a C3D file stores (Vicon's convention: EVENT:CONTEXTS
//! `Left`/`Right`/`General`, EVENT:LABELS `Foot Strike`/`Foot Off`, EVENT:TIMES 2 × n as
//! minutes and seconds from the capture's start, where the first stored frame — number
//! `first_frame` in the header — is at `(first_frame − 1) / rate`).

use super::params::Parameters;

/// One stored event.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct C3dEvent {
    /// EVENT:CONTEXTS (`Left`, `Right`, `General`; Motion Analysis writes `LHS`, `RTO`, …).
    pub context: String,
    /// EVENT:LABELS (`Foot Strike`, `Foot Off`, …; may be empty).
    pub label: String,
    /// The time as stored (s): `60 · minutes + seconds`.
    pub time: f64,
}

/// The events of EVENT:CONTEXTS, LABELS and TIMES (the first EVENT:USED of them, or as many
/// as the lists hold); empty when the file has none.
pub(crate) fn stored_events(p: &Parameters) -> Vec<C3dEvent> {
    let times = p
        .get("EVENT", "TIMES")
        .map(|t| t.numbers())
        .unwrap_or_default();
    let contexts = p
        .get("EVENT", "CONTEXTS")
        .map(|t| t.strings())
        .unwrap_or_default();
    let labels = p
        .get("EVENT", "LABELS")
        .map(|t| t.strings())
        .unwrap_or_default();
    let n = times.len() / 2;
    let n = match p.get("EVENT", "USED").and_then(|u| u.u16()) {
        Some(u) => n.min(usize::from(u)),
        None => n,
    };
    (0..n)
        .filter_map(|i| {
            let t = 60.0 * times[2 * i] + times[2 * i + 1];
            t.is_finite().then(|| C3dEvent {
                context: contexts.get(i).cloned().unwrap_or_default(),
                label: labels.get(i).cloned().unwrap_or_default(),
                time: t,
            })
        })
        .collect()
}
