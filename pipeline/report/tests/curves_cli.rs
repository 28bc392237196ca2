//! bbm-curves end to end on synthetic runs: charts are written, bad input fails cleanly.
use std::path::Path;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_bbm-curves"))
}

fn write_run(root: &Path, name: &str, peak_n: f64) {
    let sim = root.join(name).join("sim");
    std::fs::create_dir_all(&sim).unwrap();
    let csv =
        format!("step,plate_displacement_m,top_plate_force_n\n0,0e0,0e0\n10,1e-5,{}\n20,2e-5,{peak_n}\n", peak_n / 2.0);
    std::fs::write(sim.join("history.csv"), csv).unwrap();
    std::fs::write(sim.join("summary.json"), format!(r#"{{"peak_load_n": {peak_n}}}"#)).unwrap();
}

#[test]
fn missing_history_fails_naming_the_file_and_writes_no_svg() {
    let dir = tempfile::tempdir().unwrap();
    write_run(dir.path(), "base", 10.0);
    std::fs::create_dir_all(dir.path().join("broken")).unwrap();
    let svg = dir.path().join("fd.svg");
    let out =
        bin().arg(dir.path().join("base")).arg(dir.path().join("broken")).arg("--out").arg(&svg).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("broken/sim/history.csv"), "{err}");
    assert!(!svg.exists());
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2, "no stray temporary file");
}

#[test]
fn curves_and_peaks_charts_are_written() {
    let dir = tempfile::tempdir().unwrap();
    for (name, peak) in [("e150", 120.0), ("e100", 101.0), ("e60", 100.0)] {
        write_run(dir.path(), name, peak);
    }
    let runs: Vec<_> = ["e150", "e100", "e60"].iter().map(|n| dir.path().join(n)).collect();
    let svg = dir.path().join("fd.svg");
    let out = bin().args(&runs).arg("--out").arg(&svg).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.contains("e150") && text.contains("e60"));

    let peaks = dir.path().join("peaks.svg");
    let out = bin().args(&runs).arg("--out").arg(&peaks).args(["--peaks-against", "block edge (um)"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("within 2% of the finest (60): 100"), "{stdout}");
    let record: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("peaks.json")).unwrap()).unwrap();
    assert_eq!(record["coarsest_within_tolerance_x"], 100.0);
    assert!(peaks.exists());
}

#[test]
fn no_run_is_a_usage_error() {
    let out = bin().args(["--out", "x.svg"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
}
