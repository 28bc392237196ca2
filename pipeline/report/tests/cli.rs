//! The pipeline tools refuse bad input loudly and write nothing.
use std::process::Command;

#[test]
fn bbm_scene_refuses_a_missing_blocks_file_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("scene");
    let o = Command::new(env!("CARGO_BIN_EXE_bbm-scene"))
        .arg(dir.path().join("absent.json"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("absent.json"), "{err}");
    assert!(!out.join("scene.json").exists());
}

#[test]
fn bbm_scene_refuses_a_file_that_is_not_a_blocks_file() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("blocks.json");
    std::fs::write(&input, r#"{"hello": 1}"#).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_bbm-scene")).arg(&input).arg("--out").arg(dir.path()).output().unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("not a blocks file"));
    assert!(!dir.path().join("scene.json").exists());
}

#[test]
fn bbm_report_refuses_a_folder_without_reports() {
    let dir = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_bbm-report")).arg(dir.path()).output().unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no stage report"));
    assert!(!dir.path().join("report.html").exists());
}
