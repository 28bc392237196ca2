//! bbm-calibrate end to end with a stand-in simulator (a shell script that answers like
//! bbm-simulate from a series-spring model of the scene's parameters), and its refusals of bad
//! input.
use std::path::Path;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_bbm-calibrate"))
}

const TARGET: &str = "name,peak_load_n,displacement_at_peak_mm,stiffness_n_per_mm\nexperiment,1605.1,0.0220,86334\npaper-bbm,1640.3,0.0196,87043\n";

/// A scene as bbm-scene writes it (pretty JSON, one key a line).
fn write_specimen(dir: &Path) -> std::path::PathBuf {
    std::fs::write(dir.join("blocks.json"), "{}").unwrap();
    let scene = serde_json::json!({
        "format": "bbm-scene", "format_version": 1, "blocks_file": "blocks.json",
        "materials": {"density_kg_per_m3": 2650.0, "bond": {}, "wall": {}},
        "stages": [{"kind": "load", "plate_speed_m_per_s": 0.05, "max_displacement_m": 6.6e-5, "max_steps": 1000}]
    });
    let path = dir.join("scene.json");
    std::fs::write(&path, serde_json::to_string_pretty(&scene).unwrap()).unwrap();
    path
}

/// Stand-in for bbm-simulate: K = 1/(a/E_wall + b/E_bond), peak = c·σ, from the scene's values.
fn write_fake_simulator(dir: &Path) -> std::path::PathBuf {
    let script = r#"#!/bin/sh
scene="$1"; out="$3"
mkdir -p "$out"
awk -v out="$out" '
/"bond": \{/ {sec="bond"} /"wall": \{/ {sec="wall"} /"linear": \{/ {sec="linear"}
/"modulus_pa"/ { gsub(/[ ,]/, "", $2); if (sec=="bond") eb=$2; if (sec=="wall") ew=$2 }
/"tensile_strength_pa"/ { gsub(/[ ,]/, "", $2); sc=$2 }
END {
  k = 1 / ((70e9/40e6)/ew + (70e9/300e6)/eb); p = sc * 455.6/290e6; d = p / k
  printf "{\"peak_load_n\": %.9e, \"displacement_at_peak_m\": %.9e, \"stiffness_n_per_m\": %.9e, \"stages\": [{\"kind\": \"load\", \"end_reason\": \"force_dropped\"}]}\n", p, d, k > out "/summary.json"
  printf "plate_displacement_m,top_plate_force_n\n0,0\n%.9e,%.9e\n%.9e,%.9e\n", d/2, p/2, d, p > out "/history.csv"
}' "$scene"
"#;
    let path = dir.join("fake-simulate");
    std::fs::write(&path, script).unwrap();
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755)).unwrap();
    }
    path
}

#[test]
fn calibrates_against_a_stand_in_simulator_within_five_runs() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_specimen(dir.path());
    let sim = write_fake_simulator(dir.path());
    let target = dir.path().join("cube.csv");
    std::fs::write(&target, TARGET).unwrap();
    let out = dir.path().join("cal");
    let o = bin()
        .arg(&scene)
        .arg("--target")
        .arg(&target)
        .args(["--compare-row", "paper-bbm", "--simulate"])
        .arg(&sim)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}\n{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    let rec: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("calibrate.json")).unwrap()).unwrap();
    let n = rec["simulations"].as_u64().unwrap();
    assert!(n <= 5, "{n} simulations");
    assert_eq!(rec["converged"], true, "{rec:#}");
    assert_eq!(rec["runs"].as_array().unwrap().len() as u64, n);
    assert!(rec["final_errors"]["peak"].as_f64().unwrap().abs() <= 0.02);
    assert!(rec["final_errors"]["stiffness"].as_f64().unwrap().abs() <= 0.03);
    assert_eq!(rec["compared_with"][0]["name"], "paper-bbm");
    let args = std::fs::read_to_string(out.join("scene-args.txt")).unwrap();
    assert!(args.contains("--plate-modulus-gpa") && args.contains("--bond-strength-mpa"), "{args}");
    assert!(std::fs::read_to_string(out.join("calibrate.svg")).unwrap().contains("run 1"));
    // Each run's scene is the base with the run's values, loading to the maximum displacement.
    let s1: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run-1/scene.json")).unwrap()).unwrap();
    assert_eq!(s1["blocks_file"], "../../blocks.json");
    assert!(s1["stages"][0]["stop_at_fraction_of_peak"].is_null());
}

#[test]
fn no_arguments_is_a_usage_error() {
    assert_eq!(bin().output().unwrap().status.code(), Some(2));
    let o = bin()
        .args(["s.json", "--target", "t.csv", "--simulate", "x", "--out", "o", "--max-runs", "0"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn bad_inputs_fail_naming_the_file_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_specimen(dir.path());
    let target = dir.path().join("cube.csv");
    std::fs::write(&target, TARGET).unwrap();
    let bad_target = dir.path().join("bad.csv");
    std::fs::write(&bad_target, "a,b\n1,2\n").unwrap();
    let sim = write_fake_simulator(dir.path());
    let out = dir.path().join("cal");
    let run = |scene: &Path, target: &Path, sim: &Path, extra: &[&str]| {
        let o = bin()
            .arg(scene)
            .arg("--target")
            .arg(target)
            .arg("--simulate")
            .arg(sim)
            .arg("--out")
            .arg(&out)
            .args(extra)
            .output()
            .unwrap();
        (o.status.code(), String::from_utf8_lossy(&o.stderr).into_owned())
    };
    for (case, needle) in [
        (run(&dir.path().join("absent.json"), &target, &sim, &[]), "absent.json"),
        (run(&scene, &bad_target, &sim, &[]), "bad.csv"),
        (run(&scene, &target, &sim, &["--target-row", "nope"]), "no row named 'nope'"),
        (run(&scene, &target, &dir.path().join("no-simulator"), &[]), "no-simulator"),
        (run(&scene, &target, &sim, &["--plate-knob", "stiffness"]), "normal_stiffness_n_per_m"),
    ] {
        assert_eq!(case.0, Some(1), "{}", case.1);
        assert!(case.1.contains(needle), "expected '{needle}' in: {}", case.1);
    }
    assert!(!out.join("calibrate.json").exists());
}
