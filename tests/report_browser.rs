//! `report.html` opens in a real browser: headless Chromium (Debian's package) takes a
//! screenshot, which must be a non-trivial picture. Skips with a notice when
//! `/usr/bin/chromium` is absent, and fails instead under `CI=true` (`.ci/run` installs it):
//! `common::skip`.

use std::path::Path;
use std::process::Command;

use crate::cli::anatomik;
use crate::compare::{BUNDLED, tmp};

const CHROMIUM: &str = "/usr/bin/chromium";

pub fn chromium() -> Option<&'static Path> {
    if Path::new(CHROMIUM).is_file() {
        Some(Path::new(CHROMIUM))
    } else {
        crate::common::skip(&format!(
            "{CHROMIUM} (headless Chromium: apt-get install -y chromium, as .ci/run does)"
        ));
        None
    }
}

#[test]
fn compare_report_renders_in_headless_chromium() {
    let Some(browser) = chromium() else { return };
    let dir = tmp("report-browser");
    let out = dir.join("out");
    let o = anatomik()
        .args(["compare", BUNDLED, "--to", "0.8", "--quiet", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let shot = dir.join("shot.png");
    let page = format!("file://{}", out.join("report.html").display());
    let o = Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--hide-scrollbars",
            "--window-size=1200,2400",
        ])
        .arg(format!("--user-data-dir={}", dir.join("profile").display()))
        .arg(format!("--screenshot={}", shot.display()))
        .arg(&page)
        .output()
        .unwrap();
    assert!(
        shot.exists(),
        "no screenshot: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&shot).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!((info.width, info.height), (1200, 2400));
    let channels = info.color_type.samples();
    let px = &buf[..info.buffer_size()];
    // Not blank: many non-white pixels, a spread of grey levels, and colour (the plot lines).
    let luma: Vec<f64> = px
        .chunks(channels)
        .map(|p| (p[0] as f64 + p[1] as f64 + p[2] as f64) / 3.0)
        .collect();
    let mean = luma.iter().sum::<f64>() / luma.len() as f64;
    let var = luma.iter().map(|l| (l - mean).powi(2)).sum::<f64>() / luma.len() as f64;
    let dark = luma.iter().filter(|&&l| l < 128.0).count() as f64 / luma.len() as f64;
    let coloured = px
        .chunks(channels)
        .filter(|p| (p[0] as i32 - p[2] as i32).abs() > 60)
        .count();
    assert!(var > 100.0, "luma variance {var}");
    assert!(dark > 0.005 && dark < 0.5, "dark fraction {dark}");
    assert!(coloured > 1000, "{coloured} coloured pixels");
}
