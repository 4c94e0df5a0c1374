//! Issue #16: C3D write-back. A copy of the input with joint angles added as model-output
//! points (POINT:ANGLES, ANGLE_UNITS) and gait events (EVENT group) re-reads in our reader —
//! the original points and analog samples byte for byte, the angles and events in place — in
//! every processor type and number format, and in ezc3d (PyPI) where it is importable.

use std::path::Path;
use std::process::Command;

use anatomik::io::PointKind;
use anatomik::io::c3d::{
    AddedEvent, AddedPoint, C3dFile, C3dReadOptions, WriteBack, write_back_bytes,
};

/// Files of each processor and number format (MIPS: ezc3d cannot read them).
const FILES: [(&str, bool); 6] = [
    ("c3d/btk_PiG_Motion3_FF.c3d", true), // Intel float, Vicon PiG, analog
    ("c3d/btk_ADemo1_pc_integer.c3d", true), // Intel integer
    ("c3d/c3dorg_s01_Eb015vr.c3d", true), // DEC float
    ("c3d/c3dorg_s01_Eb015vi.c3d", true), // DEC integer
    ("c3d/c3dorg_s01_Eb015sr.c3d", false), // MIPS float
    ("c3d/c3dorg_s01_Eb015si.c3d", false), // MIPS integer
];

fn angles(frames: usize) -> Vec<AddedPoint> {
    ["LKneeAngles", "RKneeAngles"]
        .iter()
        .enumerate()
        .map(|(k, l)| AddedPoint {
            label: l.to_string(),
            description: "anatomik: flexion, adduction, rotation (deg)".into(),
            values: (0..frames)
                .map(|f| {
                    if f % 17 == 5 {
                        [f64::NAN; 3]
                    } else {
                        let t = f as f64 * 0.05 + k as f64;
                        [60.0 * t.sin(), -12.5 + t, 170.0 * t.cos()]
                    }
                })
                .collect(),
        })
        .collect()
}

fn python_with_ezc3d() -> Option<std::path::PathBuf> {
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/venv-opensim/bin/python");
    std::env::var_os("ANATOMIK_PYTHON")
        .map(std::path::PathBuf::from)
        .into_iter()
        .chain([venv, "python3".into()])
        .find(|p| {
            Command::new(p)
                .args(["-c", "import ezc3d"])
                .output()
                .is_ok_and(|o| o.status.success())
        })
}

#[test]
fn issue_0016_written_back_c3d_keeps_the_data_and_adds_angles_and_events() {
    let py = python_with_ezc3d();
    if py.is_none() {
        crate::common::skip("the Python package `ezc3d` (pip install ezc3d), for the ezc3d half");
    }
    let dir = crate::common::TempDir::new("writeback");
    for (rel, ezc3d_reads) in FILES {
        let Some(path) = crate::common::data(rel) else {
            return;
        };
        let file = C3dFile::open(&path).unwrap();
        let l = file.layout().clone();
        let added = angles(l.frames);
        let events = vec![
            AddedEvent {
                context: "Left".into(),
                label: "Foot Strike".into(),
                description: "Zeni".into(),
                time: (f64::from(l.first_frame) - 1.0 + 3.0) / f64::from(file.header().rate),
            },
            AddedEvent {
                context: "Right".into(),
                label: "Foot Off".into(),
                description: "Zeni".into(),
                time: 61.25,
            },
        ];
        let wb = WriteBack {
            angles: added.clone(),
            angle_units: "deg".into(),
            events: Some(events.clone()),
        };
        let bytes = write_back_bytes(&file, &wb).unwrap_or_else(|e| panic!("{rel}: {e}"));
        let out = dir.path(&format!(
            "{}.c3d",
            Path::new(rel).file_stem().unwrap().to_string_lossy()
        ));
        std::fs::write(&out, &bytes).unwrap();
        let back = C3dFile::open(&out).unwrap_or_else(|e| panic!("{rel}: {e}"));
        let m = back.layout().clone();
        assert_eq!(
            (m.points, m.frames, m.format, m.first_frame),
            (l.points + 2, l.frames, l.format, l.first_frame),
            "{rel}"
        );
        assert_eq!(back.processor(), file.processor());
        // Byte for byte: each frame's original points and analog samples.
        let src = std::fs::read(&path).unwrap();
        let w = l.word_bytes();
        let (old_pts, extra) = (4 * l.points * w, 4 * 2 * w);
        for f in 0..l.frames {
            let a = &src[l.data_offset + f * l.bytes_per_frame()..][..l.bytes_per_frame()];
            let b = &bytes[m.data_offset + f * m.bytes_per_frame()..][..m.bytes_per_frame()];
            assert_eq!(&a[..old_pts], &b[..old_pts], "{rel}: frame {f} points");
            assert_eq!(
                &a[old_pts..],
                &b[old_pts + extra..],
                "{rel}: frame {f} analog"
            );
        }
        // The angles: model outputs in POINT:ANGLES, deg, the values (NaN: missing).
        let kinds = back.point_kinds();
        let outputs = back.output_points();
        let labels = back.point_labels();
        let tol = if l.format == anatomik::io::c3d::NumberFormat::Integer {
            f64::from(l.scale.abs()) / 2.0 + 1e-9
        } else {
            2e-5
        };
        let mut worst = 0.0f64;
        for (k, a) in added.iter().enumerate() {
            let i = l.points + k;
            assert_eq!(labels[i], a.label);
            assert_eq!(kinds[i], PointKind::ModelOutput);
            let o = outputs[i].as_ref().unwrap();
            assert_eq!(
                (o.list.as_str(), o.unit.as_deref()),
                ("ANGLES", Some("deg")),
                "{rel}"
            );
            for (f, v) in a.values.iter().enumerate() {
                let s = back.sample(f, i).unwrap();
                if v[0].is_nan() {
                    assert!(
                        !s.is_valid(PointKind::ModelOutput, false),
                        "{rel} frame {f}"
                    );
                } else {
                    assert!(s.is_valid(PointKind::ModelOutput, false));
                    for (a, b) in s.xyz.iter().zip(v) {
                        worst = worst.max((a - b).abs());
                    }
                }
            }
        }
        assert!(worst <= tol, "{rel}: angle error {worst} > {tol}");
        let got = back.events();
        assert_eq!(got.len(), 2);
        for (g, e) in got.iter().zip(&events) {
            assert_eq!(
                (g.context.as_str(), g.label.as_str()),
                (e.context.as_str(), e.label.as_str())
            );
            assert!(
                (g.time - e.time).abs() < 1e-5,
                "{rel}: {} vs {}",
                g.time,
                e.time
            );
        }
        assert_eq!(back.event_sample(events[0].time), 3);
        // The trajectories read as before, plus the two outputs.
        let (t0, _) = file.trajectories(&C3dReadOptions::default()).unwrap();
        let (t1, _) = back.trajectories(&C3dReadOptions::default()).unwrap();
        assert_eq!(t1.labels[..t0.labels.len()], t0.labels[..]);
        for f in 0..t0.num_samples() {
            for p in 0..t0.num_points() {
                let (a, b) = (t0.get(f, p), t1.get(f, p));
                assert!(a == b, "{rel}: frame {f} point {p}: {a:?} vs {b:?}");
            }
        }
        let mut ez = "ezc3d: not run".to_string();
        if let (Some(py), true) = (&py, ezc3d_reads) {
            let expected = serde_json::json!({
                "angles": added.iter().map(|a| (a.label.clone(), a.values.iter().map(|v| {
                    if v[0].is_nan() { serde_json::Value::Null } else { serde_json::json!(v) }
                }).collect::<Vec<_>>().into())).collect::<serde_json::Map<String, serde_json::Value>>(),
                "tolerance": tol,
                "events": events.iter().map(|e| serde_json::json!([e.context, e.label, e.time])).collect::<Vec<_>>(),
            });
            let exp = dir.path("expected.json");
            std::fs::write(&exp, expected.to_string()).unwrap();
            let o = Command::new(py)
                .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/oracle/ezc3d_check.py"))
                .args([&path, &out, &exp])
                .output()
                .unwrap();
            ez = String::from_utf8_lossy(&o.stdout).trim().to_string();
            assert!(
                o.status.success(),
                "{rel}: ezc3d: {ez} {}",
                String::from_utf8_lossy(&o.stderr)
            );
        }
        println!(
            "{rel}: {:?} {:?}, {} + 2 points, angles within {worst:.1e}; {ez}",
            file.processor(),
            l.format,
            l.points
        );
    }
}
