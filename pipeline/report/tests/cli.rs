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

#[test]
fn bbm_tradeoff_refuses_an_unknown_stage_and_a_run_without_its_report() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t.svg");
    let o = Command::new(env!("CARGO_BIN_EXE_bbm-tradeoff"))
        .arg(dir.path())
        .args(["--stage", "colour", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let run = dir.path().join("vox10");
    std::fs::create_dir_all(run.join("sim")).unwrap();
    std::fs::write(run.join("sim/summary.json"), r#"{"peak_load_n": 1.0, "wall_time_s": 1.0}"#).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_bbm-tradeoff"))
        .arg(&run)
        .args(["--stage", "segment", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("vox10") && err.contains("segment.json"), "{err}");
    assert!(!out.exists() && !dir.path().join("t.json").exists());
    // The same run is a valid sim point (its own reference).
    let o = Command::new(env!("CARGO_BIN_EXE_bbm-tradeoff"))
        .arg(&run)
        .args(["--stage", "sim", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.exists() && dir.path().join("t.json").exists());
}

#[test]
fn bbm_stability_refuses_a_missing_docs_folder_and_badly_named_sweeps() {
    let dir = tempfile::tempdir().unwrap();
    let page = dir.path().join("s.html");
    let run = |extra: &[&std::ffi::OsStr]| {
        let o = Command::new(env!("CARGO_BIN_EXE_bbm-stability")).args(extra).arg("--out").arg(&page).output().unwrap();
        (o.status.code(), String::from_utf8_lossy(&o.stderr).into_owned())
    };
    let absent = dir.path().join("nodocs");
    let (code, err) = run(&["--docs".as_ref(), absent.as_os_str()]);
    assert_eq!(code, Some(1));
    assert!(err.contains("nodocs/segment.md"), "{err}");
    let docs = dir.path().join("docs");
    std::fs::create_dir_all(&docs).unwrap();
    std::fs::write(docs.join("segment.md"), "# s\n").unwrap();
    std::fs::write(docs.join("mesh.md"), "# m\n").unwrap();
    let (code, _) = run(&["--docs".as_ref(), docs.as_os_str(), "--dem-tolerance".as_ref(), "-1".as_ref()]);
    assert_eq!(code, Some(2));
    let bad = dir.path().join("base");
    std::fs::create_dir_all(&bad).unwrap();
    let (code, err) = run(&["--docs".as_ref(), docs.as_os_str(), "--dem-runs".as_ref(), bad.as_os_str()]);
    assert_eq!(code, Some(1));
    assert!(err.contains("ds<density scaling>-dt<dt factor>"), "{err}");
    assert!(!page.exists());
    // Docs alone make a page, saying what is missing.
    let (code, err) = run(&["--docs".as_ref(), docs.as_os_str()]);
    assert_eq!(code, Some(0), "{err}");
    let html = std::fs::read_to_string(&page).unwrap();
    assert!(html.contains("missing: segment_failure_map.svg") && html.contains("Not run"));
}
