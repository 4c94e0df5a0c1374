//! Write-back: a copy of a C3D file with model-output points (joint angles) and gait events
//! added, in the file's own processor type and number format.
//!
//! Everything the file holds is kept: the header block (and any blocks before the parameter
//! section), every parameter record byte for byte except the few that change (POINT:USED,
//! LABELS…, DESCRIPTIONS…, DATA_START, ANGLES, ANGLE_UNITS and, when events are written, the
//! EVENT group's parameters), and in every frame the original points' and the analog bytes
//! unchanged: the new points are inserted between a frame's points and its analog samples.
//! The header's point count and data-section pointer are updated; frames past the last
//! complete one and bytes after the data section are not copied.
//!
//! New points follow Vicon's convention for model outputs: listed in POINT:ANGLES, with
//! POINT:ANGLE_UNITS; values as the file stores points (floats, or integers × POINT:SCALE),
//! the 4th word 0 for a value and −1 with zero coordinates for a missing one. Events follow
//! [`C3dEvent`](super::C3dEvent)'s convention (EVENT:USED, CONTEXTS, LABELS, DESCRIPTIONS,
//! SUBJECTS, TIMES as minutes and seconds, ICON_IDS, GENERIC_FLAGS).

use super::header::{BLOCK, Processor};
use super::{C3dError, C3dFile, NumberFormat};

/// A point to add: one `[x, y, z]` per frame of the data section (NaN in any component =
/// missing), in the unit named by [`WriteBack::angle_units`].
#[derive(Clone, Debug, PartialEq)]
pub struct AddedPoint {
    /// POINT:LABELS entry (at most 255 Latin-1 characters).
    pub label: String,
    /// POINT:DESCRIPTIONS entry.
    pub description: String,
    /// One value per frame of the data section.
    pub values: Vec<[f64; 3]>,
}

/// An event to write.
#[derive(Clone, Debug, PartialEq)]
pub struct AddedEvent {
    /// EVENT:CONTEXTS (`Left`, `Right`, `General`).
    pub context: String,
    /// EVENT:LABELS (`Foot Strike`, `Foot Off`).
    pub label: String,
    /// EVENT:DESCRIPTIONS.
    pub description: String,
    /// Time from the capture's start (s), the file's convention: the first stored frame is at
    /// `(first_frame − 1) / rate`.
    pub time: f64,
}

/// What to add.
#[derive(Clone, Debug, PartialEq)]
pub struct WriteBack {
    /// Angle points, appended after the file's points and listed in POINT:ANGLES.
    pub angles: Vec<AddedPoint>,
    /// POINT:ANGLE_UNITS (`"deg"`), written unless the file states one.
    pub angle_units: String,
    /// `Some`: the EVENT group's parameters are replaced by these events (the group is created
    /// if the file has none). `None`: the file's EVENT group is kept as it is.
    pub events: Option<Vec<AddedEvent>>,
}

/// One record of the parameter section, as found.
struct Record {
    start: usize,
    len: usize,
    id: i8,
    name: String,
}

/// The records of the parameter section from `start` (the section's first byte).
fn records(bytes: &[u8], p: Processor, start: usize, end: usize) -> Option<Vec<Record>> {
    let mut out = Vec::new();
    let mut pos = start + 4;
    loop {
        let (&nl, &id) = (bytes.get(pos)?, bytes.get(pos + 1)?);
        let (nl, id) = (nl as i8, id as i8);
        if nl == 0 || id == 0 {
            return Some(out);
        }
        let n = usize::from(nl.unsigned_abs());
        let name = String::from_utf8_lossy(bytes.get(pos + 2..pos + 2 + n)?)
            .trim()
            .to_ascii_uppercase();
        let off_at = pos + 2 + n;
        let next = p.i16(bytes.get(off_at..off_at + 2)?.try_into().ok()?);
        let len = if next > 0 {
            2 + n + next as usize
        } else {
            // The last record: its length from its contents.
            let body = off_at + 2;
            let body_len = if id < 0 {
                1 + usize::from(*bytes.get(body)?)
            } else {
                let ty = *bytes.get(body)? as i8;
                let nd = usize::from(*bytes.get(body + 1)?);
                let dims = bytes.get(body + 2..body + 2 + nd)?;
                let count: usize = dims.iter().map(|&d| usize::from(d)).product();
                let data = count * usize::from(ty.unsigned_abs());
                let d_at = body + 2 + nd + data;
                2 + nd + data + 1 + usize::from(*bytes.get(d_at)?)
            };
            2 + n + 2 + body_len
        };
        if pos + len > end {
            return None;
        }
        out.push(Record {
            start: pos,
            len,
            id,
            name,
        });
        if next <= 0 {
            return Some(out);
        }
        pos += len;
    }
}

/// Numbers in a processor's format.
#[derive(Clone, Copy)]
struct Enc(Processor);

impl Enc {
    fn i16(self, v: i16) -> [u8; 2] {
        match self.0 {
            Processor::Mips => v.to_be_bytes(),
            _ => v.to_le_bytes(),
        }
    }

    fn f32(self, v: f32) -> [u8; 4] {
        match self.0 {
            Processor::Intel => v.to_le_bytes(),
            Processor::Mips => v.to_be_bytes(),
            Processor::Dec => {
                // DEC F-float = IEEE / 4 with the 16-bit halves swapped (header.rs `dec_f32`).
                if v == 0.0 {
                    return [0; 4];
                }
                let u = (v * 4.0).to_le_bytes();
                [u[2], u[3], u[0], u[1]]
            }
        }
    }

    /// A parameter record (next-offset set to its own length).
    fn param(self, gid: i8, name: &str, ty: i8, dims: &[u8], data: &[u8], desc: &str) -> Vec<u8> {
        let mut body = vec![ty as u8, dims.len() as u8];
        body.extend_from_slice(dims);
        body.extend_from_slice(data);
        let d = &desc.as_bytes()[..desc.len().min(255)];
        body.push(d.len() as u8);
        body.extend_from_slice(d);
        self.record(name, gid, &body)
    }

    fn record(self, name: &str, id: i8, body: &[u8]) -> Vec<u8> {
        let mut r = vec![name.len() as u8, id as u8];
        r.extend_from_slice(name.as_bytes());
        r.extend_from_slice(&self.i16((2 + body.len()) as i16));
        r.extend_from_slice(body);
        r
    }

    fn ints(self, gid: i8, name: &str, dims: &[u8], v: &[i16], desc: &str) -> Vec<u8> {
        let data: Vec<u8> = v.iter().flat_map(|x| self.i16(*x)).collect();
        self.param(gid, name, 2, dims, &data, desc)
    }

    fn floats(self, gid: i8, name: &str, dims: &[u8], v: &[f32], desc: &str) -> Vec<u8> {
        let data: Vec<u8> = v.iter().flat_map(|x| self.f32(*x)).collect();
        self.param(gid, name, 4, dims, &data, desc)
    }

    /// String lists, split into `NAME`, `NAME2`, … of at most 255 strings (and 32 000 bytes).
    fn string_lists(self, gid: i8, base: &str, s: &[Vec<u8>], desc: &str) -> Vec<Vec<u8>> {
        let len = s.iter().map(Vec::len).max().unwrap_or(0).clamp(1, 255);
        let per = (32_000 / len).clamp(1, 255);
        let mut out = Vec::new();
        let chunks: Vec<&[Vec<u8>]> = if s.is_empty() {
            vec![&[]]
        } else {
            s.chunks(per).collect()
        };
        for (k, chunk) in chunks.into_iter().enumerate() {
            let name = if k == 0 {
                base.to_string()
            } else {
                format!("{base}{}", k + 1)
            };
            let mut data = Vec::with_capacity(len * chunk.len());
            for x in chunk {
                let mut x = x.clone();
                x.resize(len, b' ');
                data.extend_from_slice(&x);
            }
            out.push(self.param(gid, &name, -1, &[len as u8, chunk.len() as u8], &data, desc));
        }
        out
    }
}

fn latin1(s: &str) -> Option<Vec<u8>> {
    s.chars().map(|c| u8::try_from(u32::from(c)).ok()).collect()
}

/// Whether `name` is `base` or `base` followed by a number (`LABELS2`).
fn is_continued(name: &str, base: &str) -> bool {
    name.strip_prefix(base)
        .is_some_and(|r| r.is_empty() || r.chars().all(|c| c.is_ascii_digit()))
}

/// The bytes of `file` with `wb` added (see the module documentation).
///
/// # Errors
/// [`C3dError::Write`] when an added point has the wrong number of values or a label that is
/// not Latin-1 or too long, when the parameter section cannot be walked record by record, or
/// when the result would need more than 65535 points or blocks.
pub fn write_back_bytes(file: &C3dFile, wb: &WriteBack) -> Result<Vec<u8>, C3dError> {
    let err = |place: &str, reason: String| C3dError::Write {
        path: file.path().to_path_buf(),
        place: place.into(),
        reason,
    };
    let bytes = &file.bytes;
    let p = file.processor();
    let enc = Enc(p);
    let layout = file.layout();
    let header = file.header();
    for a in &wb.angles {
        if a.values.len() != layout.frames {
            return Err(err(
                &format!("point {:?}", a.label),
                format!("{} values for {} frames", a.values.len(), layout.frames),
            ));
        }
    }
    let param_start = (usize::from(header.parameter_block).max(1) - 1) * BLOCK;
    let section_end = layout.data_offset.min(bytes.len());
    let recs = records(bytes, p, param_start, section_end).ok_or_else(|| {
        err(
            "parameter section",
            "its records cannot be walked one by one (an irregular chain); cannot copy it".into(),
        )
    })?;
    let params = file.parameters();
    let group_id = |name: &str| params.group(name).map(|g| g.id as i8);
    let point = group_id("POINT").unwrap_or(1);
    let max_id = params.groups.iter().map(|g| g.id).max().unwrap_or(0);
    let event = match (group_id("EVENT"), &wb.events) {
        (Some(g), _) => Some(g),
        (None, Some(_)) => Some(
            i8::try_from(max_id + 1).map_err(|_| err("EVENT group", "no free group id".into()))?,
        ),
        (None, None) => None,
    };

    // Labels and descriptions, old then new; a new label the file already has gets a suffix.
    let old_labels = params.strings_continued("POINT", "LABELS");
    let mut old_desc = params.strings_continued("POINT", "DESCRIPTIONS");
    old_desc.resize(layout.points, String::new());
    let mut old_labels = old_labels;
    old_labels.resize(layout.points, String::new());
    let mut labels: Vec<String> = old_labels.clone();
    let mut added_labels = Vec::new();
    for a in &wb.angles {
        let mut l = a.label.clone();
        if labels.iter().any(|x| x.eq_ignore_ascii_case(&l)) {
            l = format!("{l}_anatomik");
        }
        labels.push(l.clone());
        added_labels.push(l);
    }
    let to_latin1 = |s: &str, place: &str| -> Result<Vec<u8>, C3dError> {
        let b = latin1(s).ok_or_else(|| err(place, format!("{s:?} is not Latin-1")))?;
        if b.len() > 255 {
            return Err(err(place, format!("{s:?} is longer than 255 characters")));
        }
        Ok(b)
    };
    let label_bytes = labels
        .iter()
        .map(|l| to_latin1(l, "POINT:LABELS"))
        .collect::<Result<Vec<_>, _>>()?;
    let desc_bytes = old_desc
        .iter()
        .map(String::as_str)
        .chain(wb.angles.iter().map(|a| a.description.as_str()))
        .map(|d| to_latin1(d, "POINT:DESCRIPTIONS"))
        .collect::<Result<Vec<_>, _>>()?;
    let mut angle_list = params.strings_continued("POINT", "ANGLES");
    angle_list.retain(|s| !s.is_empty());
    angle_list.extend(added_labels.iter().cloned());
    let angle_bytes = angle_list
        .iter()
        .map(|l| to_latin1(l, "POINT:ANGLES"))
        .collect::<Result<Vec<_>, _>>()?;
    let total_points = u16::try_from(layout.points + wb.angles.len())
        .map_err(|_| err("POINT:USED", "more than 65535 points".into()))?;

    // The new parameter section: kept records, then the replaced and added ones.
    let replaced = |r: &Record| {
        if r.id == point {
            r.name == "USED"
                || r.name == "DATA_START"
                || is_continued(&r.name, "LABELS")
                || is_continued(&r.name, "DESCRIPTIONS")
                || is_continued(&r.name, "ANGLES")
        } else {
            wb.events.is_some() && event == Some(r.id)
        }
    };
    let mut section = bytes[param_start..param_start + 4].to_vec();
    for r in &recs {
        if replaced(r) {
            continue;
        }
        let mut raw = bytes[r.start..r.start + r.len].to_vec();
        // The last record's next-offset may be 0: point it past itself, records follow.
        let n = usize::from((raw[0] as i8).unsigned_abs());
        raw[2 + n..4 + n].copy_from_slice(&enc.i16((r.len - 2 - n) as i16));
        section.extend_from_slice(&raw);
    }
    if event.is_some() && group_id("EVENT").is_none() {
        let mut body = vec![0u8];
        let d = b"Events";
        body[0] = d.len() as u8;
        body.extend_from_slice(d);
        section.extend(enc.record("EVENT", -event.unwrap_or(0), &body));
    }
    section.extend(enc.ints(
        point,
        "USED",
        &[],
        &[total_points as i16],
        "Number of points",
    ));
    let data_start_at = section.len() + 2 + "DATA_START".len() + 2 + 2;
    section.extend(enc.ints(point, "DATA_START", &[], &[0], "First block of data"));
    for r in enc.string_lists(point, "LABELS", &label_bytes, "Point labels") {
        section.extend(r);
    }
    for r in enc.string_lists(point, "DESCRIPTIONS", &desc_bytes, "Point descriptions") {
        section.extend(r);
    }
    for r in enc.string_lists(point, "ANGLES", &angle_bytes, "Angle outputs") {
        section.extend(r);
    }
    if params.get("POINT", "ANGLE_UNITS").is_none() {
        let u = to_latin1(&wb.angle_units, "POINT:ANGLE_UNITS")?;
        section.extend(enc.param(
            point,
            "ANGLE_UNITS",
            -1,
            &[u.len().max(1) as u8],
            &u,
            "Angle unit",
        ));
    }
    if let (Some(events), Some(g)) = (&wb.events, event) {
        let n =
            u16::try_from(events.len()).map_err(|_| err("EVENT:USED", "too many events".into()))?;
        let field = |f: fn(&AddedEvent) -> &str, place: &str| {
            events
                .iter()
                .map(|e| to_latin1(f(e), place))
                .collect::<Result<Vec<_>, _>>()
        };
        section.extend(enc.ints(g, "USED", &[], &[n as i16], "Number of events"));
        for (name, values) in [
            ("CONTEXTS", field(|e| &e.context, "EVENT:CONTEXTS")?),
            ("LABELS", field(|e| &e.label, "EVENT:LABELS")?),
            (
                "DESCRIPTIONS",
                field(|e| &e.description, "EVENT:DESCRIPTIONS")?,
            ),
            ("SUBJECTS", events.iter().map(|_| Vec::new()).collect()),
        ] {
            let mut lists = enc.string_lists(g, name, &values, "");
            section.append(&mut lists[0]);
        }
        let times: Vec<f32> = events
            .iter()
            .flat_map(|e| {
                let m = (e.time / 60.0).floor();
                [m as f32, (e.time - 60.0 * m) as f32]
            })
            .collect();
        let dims = [2u8, u8::try_from(events.len()).unwrap_or(255)];
        section.extend(enc.floats(g, "TIMES", &dims, &times, "Minutes, seconds"));
        section.extend(enc.ints(g, "ICON_IDS", &[dims[1]], &vec![0; events.len()], ""));
        section.extend(enc.ints(g, "GENERIC_FLAGS", &[dims[1]], &vec![0; events.len()], ""));
    }
    section.extend_from_slice(&[0, 0, 0, 0]);
    let blocks = section.len().div_ceil(BLOCK);
    section.resize(blocks * BLOCK, 0);
    section[2] = u8::try_from(blocks).unwrap_or(u8::MAX);
    let data_offset = param_start + blocks * BLOCK;
    let data_block = u16::try_from(data_offset / BLOCK + 1)
        .map_err(|_| err("header word 9", "parameter section too large".into()))?;
    section[data_start_at..data_start_at + 2].copy_from_slice(&enc.i16(data_block as i16));

    // Header: the point count and the data block.
    let mut out = bytes[..param_start].to_vec();
    out[2..4].copy_from_slice(&enc.i16(total_points as i16));
    out[16..18].copy_from_slice(&enc.i16(data_block as i16));
    out.extend_from_slice(&section);

    // Data: each frame's points, the new points, then its analog samples.
    let wbytes = layout.word_bytes();
    let points_bytes = 4 * layout.points * wbytes;
    let frame_bytes = layout.bytes_per_frame();
    let scale = f64::from(layout.scale.abs());
    out.reserve(layout.frames * (frame_bytes + 4 * wb.angles.len() * wbytes));
    for f in 0..layout.frames {
        let at = layout.data_offset + f * frame_bytes;
        let frame = bytes.get(at..at + frame_bytes).ok_or_else(|| {
            err(
                "data section",
                format!("frame {f} is past the end of the file"),
            )
        })?;
        out.extend_from_slice(&frame[..points_bytes]);
        for a in &wb.angles {
            let v = a.values[f];
            match layout.format {
                NumberFormat::Float => {
                    let valid = v.iter().all(|c| c.is_finite());
                    let xyz = if valid { v.map(|c| c as f32) } else { [0.0; 3] };
                    for c in xyz.into_iter().chain([if valid { 0.0 } else { -1.0 }]) {
                        out.extend_from_slice(&enc.f32(c));
                    }
                }
                NumberFormat::Integer => {
                    let ints = v.map(|c| (c / scale).round());
                    let valid = ints.iter().all(|c| c.is_finite() && c.abs() <= 32767.0);
                    let xyz = if valid {
                        ints.map(|c| c as i16)
                    } else {
                        [0; 3]
                    };
                    for c in xyz.into_iter().chain([if valid { 0 } else { -1 }]) {
                        out.extend_from_slice(&enc.i16(c));
                    }
                }
            }
        }
        out.extend_from_slice(&frame[points_bytes..]);
    }
    let padded = out.len().div_ceil(BLOCK) * BLOCK;
    out.resize(padded, 0);
    Ok(out)
}
