//! The BVH reader against the 14 real files of `datasets/bvh/` (counts from the dataset README,
//! FK against an independent evaluator written here and against bvh_anim's parse), and the 26
//! generated edge cases of `datasets/bvh/edge_cases/variants.json`.

use anatomik::io::LengthUnit;
use anatomik::io::bvh::{
    Bvh, BvhError, BvhWriteOptions, Channel, forward_kinematics, guess_skeleton, read_bvh,
    read_bvh_from, write_bvh_to,
};
use anatomik::math::Vec3;

use crate::require_data;

/// The 14 files: name, joints, End Sites, channels, frames, frame time (s) — as the dataset
/// README lists them — and the FK anchors: pelvis, knees, ankles, toes.
pub(crate) struct RealFile {
    pub(crate) file: &'static str,
    pub(crate) joints: usize,
    pub(crate) end_sites: usize,
    pub(crate) channels: usize,
    pub(crate) frames: usize,
    pub(crate) frame_time: f64,
    pub(crate) anchors: [&'static str; 7],
    pub(crate) unit: LengthUnit,
    pub(crate) up: &'static str,
}

const BANDAI: [&str; 7] = [
    "Hips",
    "LowerLeg_L",
    "LowerLeg_R",
    "Foot_L",
    "Foot_R",
    "Toes_L",
    "Toes_R",
];
const CMU_MB: [&str; 7] = [
    "Hips",
    "LeftLeg",
    "RightLeg",
    "LeftFoot",
    "RightFoot",
    "LeftToeBase",
    "RightToeBase",
];
const CMU_MAX: [&str; 7] = [
    "Hips",
    "LeftKnee",
    "RightKnee",
    "LeftAnkle",
    "RightAnkle",
    "LeftToe",
    "RightToe",
];
const GAMES: [&str; 7] = [
    "RootJoint",
    "lKnee",
    "rKnee",
    "lAnkle",
    "rAnkle",
    "lToeJoint",
    "rToeJoint",
];
const MIXAMO: [&str; 7] = [
    "mixamorig:Hips",
    "mixamorig:LeftLeg",
    "mixamorig:RightLeg",
    "mixamorig:LeftFoot",
    "mixamorig:RightFoot",
    "mixamorig:LeftToeBase",
    "mixamorig:RightToeBase",
];
const LAFAN: [&str; 7] = [
    "Hips",
    "LeftLeg",
    "RightLeg",
    "LeftFoot",
    "RightFoot",
    "LeftToe",
    "RightToe",
];

pub(crate) const REAL: [RealFile; 14] = [
    RealFile {
        file: "bandai_ds1_walk_normal_001.bvh",
        joints: 22,
        end_sites: 5,
        channels: 132,
        frames: 195,
        frame_time: 0.0333333,
        anchors: BANDAI,
        unit: LengthUnit::Cm,
        up: "y",
    },
    RealFile {
        file: "bandai_ds1_run_normal_001.bvh",
        joints: 22,
        end_sites: 5,
        channels: 132,
        frames: 24,
        frame_time: 0.0333333,
        anchors: BANDAI,
        unit: LengthUnit::Cm,
        up: "y",
    },
    RealFile {
        file: "bandai_ds2_walk_elderly_001.bvh",
        joints: 22,
        end_sites: 5,
        channels: 132,
        frames: 414,
        frame_time: 0.0333333,
        anchors: BANDAI,
        unit: LengthUnit::Cm,
        up: "y",
    },
    RealFile {
        file: "lafan1_walk4_subject1.bvh",
        joints: 22,
        end_sites: 5,
        channels: 69,
        frames: 4918,
        frame_time: 0.033333,
        anchors: LAFAN,
        unit: LengthUnit::Cm,
        up: "y",
    },
    RealFile {
        file: "cmu_max_131_01.bvh",
        joints: 31,
        end_sites: 7,
        channels: 96,
        frames: 994,
        frame_time: 0.0083333,
        anchors: CMU_MAX,
        unit: LengthUnit::Cmu,
        up: "y",
    },
    RealFile {
        file: "cmu_max_scaled_131_01_meters.bvh",
        joints: 31,
        end_sites: 7,
        channels: 96,
        frames: 995,
        frame_time: 0.008333,
        anchors: CMU_MAX,
        unit: LengthUnit::M,
        up: "y",
    },
    RealFile {
        file: "cmu_mb_dme_example.bvh",
        joints: 31,
        end_sites: 7,
        channels: 96,
        frames: 278,
        frame_time: 0.0083333,
        anchors: CMU_MB,
        unit: LengthUnit::Cmu,
        up: "y",
    },
    RealFile {
        file: "xia_cmu_neutral_01_000.bvh",
        joints: 31,
        end_sites: 7,
        channels: 96,
        frames: 327,
        frame_time: 0.008333,
        anchors: CMU_MB,
        unit: LengthUnit::Cmu,
        up: "y",
    },
    RealFile {
        file: "xia_cmu_old_13_000.bvh",
        joints: 31,
        end_sites: 7,
        channels: 96,
        frames: 189,
        frame_time: 0.008333,
        anchors: CMU_MB,
        unit: LengthUnit::Cmu,
        up: "y",
    },
    RealFile {
        file: "games105_walk_and_turn_left.bvh",
        joints: 20,
        end_sites: 5,
        channels: 63,
        frames: 420,
        frame_time: 0.01,
        anchors: GAMES,
        unit: LengthUnit::M,
        up: "y",
    },
    RealFile {
        file: "games105_walk60.bvh",
        joints: 20,
        end_sites: 5,
        channels: 63,
        frames: 182,
        frame_time: 0.016667,
        anchors: GAMES,
        unit: LengthUnit::M,
        up: "y",
    },
    RealFile {
        file: "games105_labS_motion_mixamorig.bvh",
        joints: 65,
        end_sites: 13,
        channels: 198,
        frames: 250,
        frame_time: 0.016667,
        anchors: MIXAMO,
        unit: LengthUnit::Cm,
        up: "y",
    },
    RealFile {
        file: "animdraw_cmu_1006_walking.bvh",
        joints: 27,
        end_sites: 7,
        channels: 84,
        frames: 2077,
        frame_time: 0.008342,
        anchors: CMU_MB,
        unit: LengthUnit::In,
        up: "z",
    },
    RealFile {
        file: "animdraw_rokoko_jesse_dance.bvh",
        joints: 60,
        end_sites: 13,
        channels: 183,
        frames: 1007,
        frame_time: 0.01,
        anchors: CMU_MB,
        unit: LengthUnit::Cm,
        up: "y",
    },
];

fn real(f: &RealFile) -> Option<Bvh> {
    let path = require_data!(&format!("bvh/{}", f.file))?;
    Some(read_bvh(&path).unwrap_or_else(|e| panic!("{e}")))
}

#[test]
fn bvh_all_14_real_files_parse_with_the_counts_of_the_dataset_readme() {
    for f in &REAL {
        let Some(b) = real(f) else { return };
        let s = &b.skeleton;
        assert_eq!(
            (
                s.joints.len(),
                s.end_sites.len(),
                s.num_channels(),
                b.num_frames()
            ),
            (f.joints, f.end_sites, f.channels, f.frames),
            "{}",
            f.file
        );
        assert_eq!(b.frame_time.to_bits(), f.frame_time.to_bits(), "{}", f.file);
        assert_eq!(b.values.len(), f.channels * f.frames, "{}", f.file);
        // Names are kept whole (bvh_anim cuts them at ':').
        for a in f.anchors {
            assert!(s.joint_index(a).is_some(), "{}: joint {a}", f.file);
        }
        assert!(b.values.iter().all(|v| v.is_finite()));
    }
}

#[test]
fn bvh_unit_and_up_axis_guesses_match_the_dataset_readme() {
    for f in &REAL {
        let Some(b) = real(f) else { return };
        let g = guess_skeleton(&b);
        assert_eq!(g.unit, f.unit, "{}: {}", f.file, g.unit_basis);
        assert_eq!(g.up.name(), f.up, "{}: {}", f.file, g.up_basis);
        assert!(g.warnings.is_empty(), "{}: {:?}", f.file, g.warnings);
    }
}

// ---- an independent evaluator: its own tokenizer and 4×4 matrices ----

type M4 = [[f64; 4]; 4];

fn mul(a: &M4, b: &M4) -> M4 {
    let mut c = [[0.0; 4]; 4];
    for i in 0..4 {
        for j in 0..4 {
            for k in 0..4 {
                c[i][j] += a[i][k] * b[k][j];
            }
        }
    }
    c
}

fn translation(t: [f64; 3]) -> M4 {
    [
        [1.0, 0.0, 0.0, t[0]],
        [0.0, 1.0, 0.0, t[1]],
        [0.0, 0.0, 1.0, t[2]],
        [0.0, 0.0, 0.0, 1.0],
    ]
}

fn rotation(axis: char, deg: f64) -> M4 {
    let (s, c) = deg.to_radians().sin_cos();
    match axis {
        'X' => [
            [1.0, 0.0, 0.0, 0.0],
            [0.0, c, -s, 0.0],
            [0.0, s, c, 0.0],
            [0.0, 0.0, 0.0, 1.0],
        ],
        'Y' => [
            [c, 0.0, s, 0.0],
            [0.0, 1.0, 0.0, 0.0],
            [-s, 0.0, c, 0.0],
            [0.0, 0.0, 0.0, 1.0],
        ],
        _ => [
            [c, -s, 0.0, 0.0],
            [s, c, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
        ],
    }
}

/// One joint as the independent parser sees it.
struct IJoint {
    name: String,
    parent: Option<usize>,
    offset: [f64; 3],
    /// Channel names as written, and their index in a frame.
    channels: Vec<(String, usize)>,
}

/// A whitespace tokenizer for the 14 real files (names without spaces; braces on lines of
/// their own): joints, frame count, values.
fn independent_parse(text: &str) -> (Vec<IJoint>, usize, Vec<f64>) {
    let text = text.trim_start_matches('\u{feff}');
    let toks: Vec<&str> = text.split_whitespace().collect();
    let mut i = 0;
    let mut joints: Vec<IJoint> = Vec::new();
    let mut stack: Vec<Option<usize>> = Vec::new();
    let mut nch = 0;
    assert_eq!(toks[0], "HIERARCHY");
    i += 1;
    loop {
        match toks[i] {
            "ROOT" | "JOINT" => {
                let parent = stack.last().copied().flatten();
                let name = toks[i + 1].to_string();
                assert_eq!(toks[i + 2], "{");
                assert_eq!(toks[i + 3], "OFFSET");
                let o = |k: usize| toks[i + 4 + k].parse::<f64>().unwrap();
                let offset = [o(0), o(1), o(2)];
                assert_eq!(toks[i + 7], "CHANNELS");
                let n: usize = toks[i + 8].parse().unwrap();
                let channels = (0..n)
                    .map(|k| (toks[i + 9 + k].to_string(), nch + k))
                    .collect();
                nch += n;
                joints.push(IJoint {
                    name,
                    parent,
                    offset,
                    channels,
                });
                stack.push(Some(joints.len() - 1));
                i += 9 + n;
            }
            "End" => {
                // End Site { OFFSET x y z }: not an anchor.
                i += 8;
            }
            "}" => {
                stack.pop();
                i += 1;
            }
            "MOTION" => break,
            t => panic!("unexpected token {t}"),
        }
    }
    let frames_tok = toks[i + 1];
    let (frames, mut j) = if frames_tok == "Frames:" {
        (toks[i + 2].parse::<usize>().unwrap(), i + 3)
    } else {
        (frames_tok[7..].parse::<usize>().unwrap(), i + 2)
    };
    // "Frame" "Time:" value
    j += if toks[j + 1] == "Time:" { 3 } else { 2 };
    let values: Vec<f64> = toks[j..].iter().map(|t| t.parse().unwrap()).collect();
    assert_eq!(values.len(), frames * nch);
    (joints, nch, values)
}

/// World position of `joint` in a frame: T(pos channels replacing OFFSET) · R1 · R2 · R3 up the
/// chain, evaluated as matrices.
fn independent_position(joints: &[IJoint], frame: &[f64], joint: usize) -> [f64; 3] {
    let mut chain = vec![joint];
    while let Some(p) = joints[*chain.last().unwrap()].parent {
        chain.push(p);
    }
    let mut m: M4 = translation([0.0; 3]);
    for &j in chain.iter().rev() {
        let jt = &joints[j];
        let mut t = jt.offset;
        let mut rot = translation([0.0; 3]);
        for (name, idx) in &jt.channels {
            let v = frame[*idx];
            let axis = name.chars().next().unwrap();
            if name.ends_with("position") {
                t["XYZ".find(axis).unwrap()] = v;
            } else {
                rot = mul(&rot, &rotation(axis, v));
            }
        }
        m = mul(&m, &mul(&translation(t), &rot));
    }
    [m[0][3], m[1][3], m[2][3]]
}

#[test]
fn bvh_fk_of_pelvis_knees_ankles_toes_matches_an_independent_evaluation_to_1e_9() {
    let mut worst: f64 = 0.0;
    for f in &REAL {
        let Some(b) = real(f) else { return };
        let path = require_data!(&format!("bvh/{}", f.file)).unwrap();
        let text = String::from_utf8(std::fs::read(&path).unwrap()).unwrap();
        let (ij, nch, values) = independent_parse(&text);
        assert_eq!(nch, b.skeleton.num_channels());
        let mut world = Vec::new();
        for frame in [0, f.frames / 2] {
            forward_kinematics(&b.skeleton, b.frame(frame), &mut world);
            for a in f.anchors {
                let j = b.skeleton.joint_index(a).unwrap();
                let k = ij.iter().position(|x| x.name == a).unwrap();
                let expected =
                    independent_position(&ij, &values[frame * nch..(frame + 1) * nch], k);
                let got = world[j].translation.vector;
                let d = (got - Vec3::from(expected)).amax();
                worst = worst.max(d);
                assert!(
                    d <= 1e-9,
                    "{} frame {frame} {a}: {got:?} vs {expected:?} ({d:.2e} file units)",
                    f.file
                );
            }
        }
    }
    eprintln!("BVH FK anchors: largest difference {worst:.2e} file units");
}

/// bvh_anim's parse (f32) through the independent evaluator: the same positions within f32
/// precision (anchors.md §7 measured ≤ 3.0e-5 file units at 5 m from the origin).
#[test]
fn bvh_fk_agrees_with_bvh_anim_within_its_f32_precision() {
    let mut worst: f64 = 0.0;
    for f in &REAL {
        let Some(b) = real(f) else { return };
        let path = require_data!(&format!("bvh/{}", f.file)).unwrap();
        let file = std::fs::File::open(&path).unwrap();
        let theirs = bvh_anim::from_reader(std::io::BufReader::new(file))
            .unwrap_or_else(|e| panic!("bvh_anim on {}: {e}", f.file));
        // Their joints in file order, as the independent evaluator's joints.
        let ij: Vec<IJoint> = theirs
            .joints()
            .map(|j| {
                let d = j.data();
                let o = d.offset();
                IJoint {
                    name: String::new(),
                    parent: d.parent_index(),
                    offset: [o.x as f64, o.y as f64, o.z as f64],
                    channels: d
                        .channels()
                        .iter()
                        .map(|c| {
                            let name = match c.channel_type() {
                                bvh_anim::ChannelType::PositionX => "Xposition",
                                bvh_anim::ChannelType::PositionY => "Yposition",
                                bvh_anim::ChannelType::PositionZ => "Zposition",
                                bvh_anim::ChannelType::RotationX => "Xrotation",
                                bvh_anim::ChannelType::RotationY => "Yrotation",
                                bvh_anim::ChannelType::RotationZ => "Zrotation",
                            };
                            (name.to_string(), c.motion_index())
                        })
                        .collect(),
                }
            })
            .collect();
        assert_eq!(ij.len(), b.skeleton.joints.len(), "{}", f.file);
        let frames: Vec<Vec<f64>> = theirs
            .frames()
            .map(|fr| fr.as_slice().iter().map(|&v| v as f64).collect())
            .collect();
        assert_eq!(frames.len(), f.frames, "{}", f.file);
        let scale = b.values.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        let mut world = Vec::new();
        for frame in [0, f.frames / 2] {
            forward_kinematics(&b.skeleton, b.frame(frame), &mut world);
            for a in f.anchors {
                let j = b.skeleton.joint_index(a).unwrap();
                let expected = independent_position(&ij, &frames[frame], j);
                let d = (world[j].translation.vector - Vec3::from(expected)).amax();
                worst = worst.max(d / scale);
                // f32 carries 6e-8 relative: 3e-7 of the file's largest value is 5× that.
                assert!(d <= 3e-7 * scale, "{} frame {frame} {a}: {d:.2e}", f.file);
            }
        }
    }
    eprintln!("BVH FK vs bvh_anim: largest difference {worst:.2e} of the file's largest value");
}

// ---- the 26 edge cases ----

#[derive(serde::Deserialize)]
struct Variant {
    id: String,
    file: String,
    valid: bool,
}

fn edge(file: &str) -> Result<Bvh, BvhError> {
    let path = require_data!(&format!("bvh/edge_cases/{file}")).unwrap();
    read_bvh(&path)
}

#[test]
fn bvh_every_edge_case_behaves_as_variants_json_states() {
    let Some(json) = require_data!("bvh/edge_cases/variants.json") else {
        return;
    };
    let variants: Vec<Variant> =
        serde_json::from_str(&std::fs::read_to_string(json).unwrap()).unwrap();
    assert_eq!(variants.len(), 26);
    let base = edge("v01_lf.bvh").unwrap();
    for v in &variants {
        let got = edge(&v.file);
        assert_eq!(got.is_ok(), v.valid, "{}: {got:?}", v.id);
        match got {
            Err(e) => {
                let msg = e.to_string();
                assert!(
                    msg.contains(&v.file),
                    "{}: the message names the file: {msg}",
                    v.id
                );
                let expected: &[&str] = match v.id.as_str() {
                    "v13_extra_frame" => &[
                        ":129:",
                        "63 value(s) after the 4 declared frames",
                        "1 frame more",
                    ],
                    "v14_truncated_motion" => &["declares 5 frames", "after 4 complete frame(s)"],
                    "v17_channel_count_mismatch" => &[
                        ":9:",
                        "joint \"lHip\"",
                        "CHANNELS 3 is followed by 2 channel name(s)",
                    ],
                    "v22_nan_value" => &["frame ", "channel ", "\"nan\" is not a finite number"],
                    "v24_lowercase_keywords" => {
                        &[":1:1:", "\"hierarchy\" must be written \"HIERARCHY\""]
                    }
                    other => panic!("{other} should be rejected"),
                };
                for e in expected {
                    assert!(msg.contains(e), "{}: {msg:?} lacks {e:?}", v.id);
                }
            }
            Ok(b) => check_accepted(&v.id, &b, &base),
        }
    }
}

/// An accepted variant holds what the baseline holds (or what its change says).
fn check_accepted(id: &str, b: &Bvh, base: &Bvh) {
    let names =
        |b: &Bvh| -> Vec<String> { b.skeleton.joints.iter().map(|j| j.name.clone()).collect() };
    match id {
        "v18_root_only_end_site" => {
            assert_eq!(b.skeleton.joints.len(), 1);
            assert_eq!(b.skeleton.end_sites.len(), 1);
            assert_eq!(b.skeleton.end_sites[0].offset, Vec3::new(0.0, 10.0, 0.0));
            assert_eq!(
                b.values,
                [
                    1.0, 2.0, 3.0, 10.0, 20.0, 30.0, 4.0, 5.0, 6.0, 40.0, 50.0, 60.0
                ]
            );
            return;
        }
        "v20_zero_frames" => {
            assert_eq!(b.num_frames(), 0);
            assert!(b.values.is_empty());
            assert_eq!(names(b), names(base));
            return;
        }
        _ => {}
    }
    assert_eq!(b.skeleton.joints.len(), base.skeleton.joints.len(), "{id}");
    assert_eq!(
        b.skeleton.end_sites.len(),
        base.skeleton.end_sites.len(),
        "{id}"
    );
    assert_eq!(b.num_frames(), 5, "{id}");
    let close = b
        .values
        .iter()
        .zip(&base.values)
        .all(|(x, y)| (x - y).abs() <= 5e-7 * (1.0 + y.abs()));
    assert!(close, "{id}: values differ from the baseline's");
    match id {
        "v05_names_spaces" => {
            assert_eq!(b.skeleton.joints[0].name, "Bip01 RootJoint");
            assert_eq!(b.skeleton.joints[1].name, "Bip01 lHip");
        }
        "v06_names_colon" => {
            assert_eq!(b.skeleton.joints[1].name, "mixamorig:lHip");
            assert_eq!(b.skeleton.joint_index("lHip"), Some(1));
        }
        "v21_frame_time_ge_1s" => assert_eq!(b.frame_time.to_bits(), 1.5f64.to_bits()),
        "v09_frame_time_nospace" | "v26_dot_leading_number" => {
            assert_eq!(b.frame_time.to_bits(), 0.01f64.to_bits())
        }
        "v19_rotation_before_position" => {
            let root = &b.skeleton.joints[0];
            assert_eq!(
                root.channels,
                [
                    Channel::Xrotation,
                    Channel::Yrotation,
                    Channel::Zrotation,
                    Channel::Xposition,
                    Channel::Yposition,
                    Channel::Zposition
                ]
            );
            // Translation first, whatever the listed order: the root sits at values 3..6.
            let mut world = Vec::new();
            forward_kinematics(&b.skeleton, b.frame(0), &mut world);
            let v = b.frame(0);
            assert_eq!(world[0].translation.vector, Vec3::new(v[3], v[4], v[5]));
        }
        _ => {
            assert_eq!(names(b), names(base), "{id}");
            assert_eq!(b.frame_time.to_bits(), base.frame_time.to_bits(), "{id}");
            // The same skeleton, but for the lines it was read from.
            let strip = |b: &Bvh| {
                let mut s = b.skeleton.clone();
                s.joints.iter_mut().for_each(|j| j.line = 0);
                s.end_sites.iter_mut().for_each(|e| e.line = 0);
                s
            };
            assert_eq!(strip(b), strip(base), "{id}");
        }
    }
}

#[test]
fn bvh_the_writer_round_trips_every_edge_case_it_accepts_and_keeps_a_root_end_site() {
    let Some(dir) = require_data!("bvh/edge_cases") else {
        return;
    };
    for e in std::fs::read_dir(dir).unwrap() {
        let path = e.unwrap().path();
        if path.extension().is_none_or(|x| x != "bvh") {
            continue;
        }
        let Ok(b) = read_bvh(&path) else { continue };
        let mut out = Vec::new();
        write_bvh_to(&mut out, &b, &BvhWriteOptions::default()).unwrap();
        let again = read_bvh_from(&out[..], "again.bvh")
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert_eq!(again.frame_time.to_bits(), b.frame_time.to_bits());
        assert_eq!(again.skeleton.end_sites.len(), b.skeleton.end_sites.len());
        assert_eq!(again.num_frames(), b.num_frames());
        for (x, y) in again.values.iter().zip(&b.values) {
            assert!((x - y).abs() <= 5e-7, "{}", path.display());
        }
        // Names with spaces are written with underscores.
        assert!(again.skeleton.joints.iter().all(|j| !j.name.contains(' ')));
    }
}

#[test]
fn bvh_reader_errors_name_the_place_and_never_panic_on_broken_input() {
    let ok = "HIERARCHY\nROOT A\n{\nOFFSET 0 0 0\nCHANNELS 3 Xrotation Yrotation Zrotation\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n1 2 3\n";
    assert!(read_bvh_from(ok.as_bytes(), "ok.bvh").is_ok());
    let cases: [(&str, &str); 10] = [
        ("", "ok.bvh:0: the file ends before any content"),
        ("C3D", "ok.bvh:1:1: not a BVH file"),
        ("HIERARCHY\nROOT\n{", "ok.bvh:2: ROOT without a name"),
        (
            "HIERARCHY\nROOT A\n{\nOFFSET 0 x 0",
            "ok.bvh:4:10: OFFSET of joint \"A\": \"x\" is not a finite number",
        ),
        (
            "HIERARCHY\nROOT A\n{\nOFFSET 0 0 0\nCHANNELS 1 Wrotation\n}",
            "\"Wrotation\" is not a channel name",
        ),
        (
            "HIERARCHY\nROOT A\n{\nOFFSET 0 0 0\nCHANNELS 2 Xrotation XROTATION\n}",
            "is listed twice",
        ),
        (
            "HIERARCHY\nROOT A\n{\nOFFSET 0 0 0\nCHANNELS 0\n",
            "the file ends inside joint \"A\" opened at line 2",
        ),
        (
            "HIERARCHY\nROOT A\n{\nOFFSET 0 0 0\nCHANNELS 0\n}\nMOTION\nFrames: -1\n",
            "Frames: \"-1\" is not a number of frames",
        ),
        (
            "HIERARCHY\nROOT A\n{\nOFFSET 0 0 0\nCHANNELS 0\n}\nMOTION\nFrames: 1\nFrame Time: 0\n",
            "must be a finite number of seconds > 0",
        ),
        (
            "HIERARCHY\nROOT A\n{\nOFFSET 0 0 0\nCHANNELS 1 Xrotation\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\ninf\n",
            "ok.bvh:10:1: frame 0 (0-based), channel 0 (A Xrotation): \"inf\" is not a finite number",
        ),
    ];
    for (text, expected) in cases {
        let e = read_bvh_from(text.as_bytes(), "ok.bvh")
            .unwrap_err()
            .to_string();
        assert!(e.contains(expected), "{text:?}: {e}");
    }
    // Every prefix and a few byte flips of a real-looking file: errors, never panics.
    let bytes = ok.as_bytes();
    for cut in 0..bytes.len() {
        let _ = read_bvh_from(&bytes[..cut], "cut.bvh");
        for b in [b'{', b'}', b'\r', b' ', b'-', b'9', 0xFF] {
            let mut m = bytes.to_vec();
            m[cut] = b;
            let _ = read_bvh_from(&m[..], "flip.bvh");
        }
    }
}

/// A 50 000-joint chain (and as many End Sites under the root): the reader, the guesses and
/// the writer are linear in the joints (they were quadratic in a first version: the channel
/// offsets, the leg search and the End Sites per joint).
#[test]
fn issue_0013_deep_chains_read_guess_and_write_in_linear_time() {
    let n = 50_000;
    let mut text = String::from(
        "HIERARCHY\nROOT J0\n{\nOFFSET 0 0 0\nCHANNELS 3 Xrotation Yrotation Zrotation\n",
    );
    for i in 1..n {
        text.push_str(&format!(
            "JOINT J{i}\n{{\nOFFSET 0 -1 0\nCHANNELS 1 Xrotation\n"
        ));
    }
    text.push_str("End Site\n{\nOFFSET 0 -1 0\n}\n");
    for _ in 1..n {
        text.push_str("}\n");
    }
    for _ in 0..n {
        text.push_str("End Site\n{\nOFFSET 1 0 0\n}\n");
    }
    text.push_str("}\nMOTION\nFrames: 1\nFrame Time: 0.01\n");
    text.push_str(&"0 ".repeat(n + 2));
    text.push('\n');
    let b = read_bvh_from(text.as_bytes(), "deep.bvh").unwrap();
    assert_eq!(b.skeleton.joints.len(), n);
    assert_eq!(b.skeleton.num_channels(), n + 2);
    let g = guess_skeleton(&b);
    assert!(g.legs.is_none() && !g.warnings.is_empty());
    let mut out = Vec::new();
    write_bvh_to(&mut out, &b, &BvhWriteOptions::default()).unwrap();
    let again = read_bvh_from(&out[..], "deep2.bvh").unwrap();
    assert_eq!(again.skeleton.end_sites.len(), n + 1);
}
