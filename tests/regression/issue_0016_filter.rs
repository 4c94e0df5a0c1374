//! Issue #16: the optional zero-lag Butterworth low-pass of marker data, against SciPy's
//! `filtfilt` on a fixed signal (`tests/oracle/filtfilt_reference.{py,csv}`), against the
//! analytic response, and with gaps.

use anatomik::io::{LengthUnit, MarkerTrajectories, PointKind, UnitSource, UpAxis};
use anatomik::math::Vec3;
use anatomik::signal::{LowPass, filtfilt, lowpass_trajectories};

fn reference() -> (Vec<[f64; 3]>, Vec<f64>) {
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/oracle/filtfilt_reference.csv"),
    )
    .unwrap();
    let mut rows = Vec::new();
    let mut short = Vec::new();
    for l in text.lines().filter(|l| !l.starts_with('#')) {
        let v: Vec<&str> = l.split(',').collect();
        if v[0] == "short" {
            short.push(v[1].parse().unwrap());
        } else {
            rows.push([0, 1, 2].map(|k| v[k].parse::<f64>().unwrap()));
        }
    }
    (rows, short)
}

#[test]
fn issue_0016_filtfilt_equals_scipy() {
    let (rows, short) = reference();
    let x: Vec<f64> = rows.iter().map(|r| r[0]).collect();
    let mut worst = 0.0f64;
    for (col, fc) in [(1, 6.0), (2, 12.0)] {
        let y = filtfilt(&LowPass::new(fc, 100.0).unwrap(), &x);
        for (a, r) in y.iter().zip(&rows) {
            worst = worst.max((a - r[col]).abs());
        }
    }
    let y = filtfilt(&LowPass::new(6.0, 100.0).unwrap(), &x[..7]);
    for (a, b) in y.iter().zip(&short) {
        worst = worst.max((a - b).abs());
    }
    println!("filtfilt vs SciPy on 300 + 7 samples: max |difference| {worst:.1e}");
    assert!(worst < 1e-12, "{worst}");
}

#[test]
fn issue_0016_zero_lag_gain_is_the_squared_butterworth_response() {
    let f = LowPass::new(6.0, 100.0).unwrap();
    let mut worst = 0.0f64;
    for hz in [1.0, 3.0, 6.0, 9.0, 15.0] {
        // 20 s of a sine; the gain is measured in the middle, far from the ends.
        let x: Vec<f64> = (0..2000)
            .map(|i| (2.0 * std::f64::consts::PI * hz * i as f64 / 100.0).sin())
            .collect();
        let y = filtfilt(&f, &x);
        let amp = y[800..1200].iter().fold(0.0f64, |m, v| m.max(v.abs()));
        worst = worst.max((amp - f.zero_lag_gain(hz)).abs());
        // Zero lag: the filtered sine peaks where the input does.
        let period = (100.0 / hz).ceil() as usize;
        let at = |v: &[f64]| {
            (800..800 + period)
                .max_by(|&a, &b| v[a].total_cmp(&v[b]))
                .unwrap()
        };
        assert_eq!(at(&x), at(&y), "{hz} Hz");
    }
    assert!(
        (f.zero_lag_gain(6.0) - 0.5).abs() < 1e-12,
        "−6 dB at the cut-off"
    );
    println!("zero-lag gain vs 1/(1 + (tan πf/fs / tan πfc/fs)^4), 1–15 Hz: max error {worst:.1e}");
    assert!(worst < 2e-3, "{worst}");
}

#[test]
fn issue_0016_gaps_stay_gaps_and_runs_are_filtered_alone() {
    let n = 60;
    let nan = Vec3::repeat(f64::NAN);
    let (rows, _) = reference();
    let mut positions = Vec::new();
    for (f, row) in rows.iter().enumerate().take(n) {
        let v = row[0];
        positions.push(if (20..25).contains(&f) {
            nan
        } else {
            Vec3::new(v, 2.0 * v, 1.0)
        });
        positions.push(Vec3::new(5.0, 5.0, 5.0)); // a model output: untouched
    }
    let mut traj = MarkerTrajectories {
        labels: vec!["M".into(), "LKneeAngles".into()],
        kinds: vec![PointKind::Marker, PointKind::ModelOutput],
        rate_hz: 100.0,
        time: (0..n).map(|i| i as f64 / 100.0).collect(),
        positions,
        source_units: UnitSource::File(LengthUnit::M),
        up_axis: UpAxis::Z,
        first_sample: 0,
    };
    let report = lowpass_trajectories(&mut traj, 6.0).unwrap();
    assert_eq!((report.runs, report.samples, report.short_runs), (2, 55, 0));
    let f = LowPass::new(6.0, 100.0).unwrap();
    let x: Vec<f64> = rows.iter().map(|r| r[0]).collect();
    let (a, b) = (filtfilt(&f, &x[..20]), filtfilt(&f, &x[25..n]));
    for fr in 0..n {
        let p = traj.positions[2 * fr];
        if (20..25).contains(&fr) {
            assert!(p.x.is_nan(), "frame {fr} stays missing");
            continue;
        }
        let e = if fr < 20 { a[fr] } else { b[fr - 25] };
        assert!(
            (p.x - e).abs() < 1e-15 && (p.y - 2.0 * e).abs() < 1e-15 && (p.z - 1.0).abs() < 1e-12
        );
        assert_eq!(traj.positions[2 * fr + 1], Vec3::new(5.0, 5.0, 5.0));
    }
    assert!(lowpass_trajectories(&mut traj, 60.0).is_err());
}
