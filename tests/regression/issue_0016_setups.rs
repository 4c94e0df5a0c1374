//! Issue #16: OpenSim 2.x `<IKTool>` setups were rejected ("the root element is <IKTool>");
//! they are read as OpenSim 4.x converts them. (OpenSim 4.6's own reading of the same file is
//! compared in `opensim_oracle`.)

use anatomik::io::opensim_setup::{
    LEGACY_ACCURACY, LEGACY_CONSTRAINT_WEIGHT, SetupError, parse_ik_setup, read_ik_setup,
};
use std::path::Path;

fn fixture() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/oracle/opensim2_IKTool_setup.xml")
}

#[test]
fn issue_0016_iktool_setup_takes_the_first_trial() {
    let s = read_ik_setup(&fixture()).unwrap();
    assert_eq!(s.name, "subject01");
    assert_eq!(s.model_file.as_deref(), Some("subject01_simbody.osim"));
    assert_eq!(s.marker_file.as_deref(), Some("subject01_walk1.trc"));
    assert_eq!(
        s.output_motion_file.as_deref(),
        Some("subject01_walk1_ik.mot")
    );
    assert_eq!(s.coordinate_file, None);
    assert_eq!(s.time_range, Some((0.4, 1.6)));
    assert_eq!(s.constraint_weight, Some(LEGACY_CONSTRAINT_WEIGHT));
    assert_eq!(s.accuracy, Some(LEGACY_ACCURACY));
    assert_eq!(s.marker_tasks.len(), 2);
    assert_eq!(s.coordinate_tasks.len(), 1);
    assert!(
        s.warnings.iter().any(|w| w.contains("2.x <IKTool>"))
            && s.warnings.iter().any(|w| w.contains("\"second trial\"")),
        "{:?}",
        s.warnings
    );
}

#[test]
fn issue_0016_iktool_in_an_opensim_document_and_without_trials() {
    let doc = r#"<OpenSimDocument Version="20201"><IKTool name="t"><model_file>m.osim</model_file>
      <IKTaskSet file="tasks.xml"/><IKTrialSet><objects><IKTrial name="a">
      <marker_file>a.trc</marker_file><time_range>1 2</time_range></IKTrial></objects></IKTrialSet>
      <accuracy>1e-6</accuracy></IKTool></OpenSimDocument>"#;
    // The task file is resolved next to the setup: missing here, an error naming it.
    let e = parse_ik_setup(doc, "s.xml", Path::new("/nonexistent")).unwrap_err();
    assert!(matches!(e, SetupError::TaskFile { .. }), "{e}");
    let doc = doc.replace(r#"<IKTaskSet file="tasks.xml"/>"#, "");
    let s = parse_ik_setup(&doc, "s.xml", Path::new(".")).unwrap();
    assert_eq!(s.marker_file.as_deref(), Some("a.trc"));
    assert_eq!(s.time_range, Some((1.0, 2.0)));
    assert_eq!(s.accuracy, Some(1e-6), "the tool's own accuracy wins");
    assert_eq!(s.constraint_weight, Some(LEGACY_CONSTRAINT_WEIGHT));
    let bare = r#"<IKTool name="t"><model_file>m.osim</model_file></IKTool>"#;
    let e = parse_ik_setup(bare, "bare.xml", Path::new("."))
        .unwrap_err()
        .to_string();
    assert!(e.contains("bare.xml:1") && e.contains("IKTrialSet"), "{e}");
}
