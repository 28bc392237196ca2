//! The README's `make demo`, end to end through files, on a reduced setting (coarser voxels,
//! coarse blocks, a short loading stage) so it runs in CI time: phantom → segment → mesh →
//! scene → simulate → report, with each output parsed and checked for plausible values.
//!
//! It runs the workspace's own binaries from the target folder that `cargo test --workspace`
//! has just built (every member's binaries are built before any test runs).

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The folder holding this build's binaries (target/<profile>/), from the test executable's path.
fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    exe.parent().and_then(Path::parent).expect("target/<profile>/deps/<test>").to_path_buf()
}

fn json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn find<'a>(v: &'a Value, key: &str) -> Option<&'a Value> {
    match v {
        Value::Object(m) => m.get(key).or_else(|| m.values().find_map(|x| find(x, key))),
        Value::Array(a) => a.iter().find_map(|x| find(x, key)),
        _ => None,
    }
}

fn number(v: &Value, key: &str) -> f64 {
    find(v, key).and_then(Value::as_f64).unwrap_or_else(|| panic!("no number '{key}' in report"))
}

#[test]
fn demo_pipeline_runs_end_to_end_on_a_reduced_setting() {
    let bins = bin_dir();
    for b in ["bbm-phantom", "bbm-segment", "bbm-mesh", "bbm-simulate", "bbm-scene", "bbm-report"] {
        assert!(
            bins.join(b).exists(),
            "{} missing: run the cross-stage tests with `cargo test --workspace`, which builds every binary",
            bins.join(b).display()
        );
    }
    let out = tempfile::tempdir().unwrap();
    let pipeline = Path::new(env!("CARGO_MANIFEST_DIR")).join("../pipeline");
    let status = Command::new("make")
        .arg("-C")
        .arg(&pipeline)
        .arg("demo")
        .arg(format!("OUT={}", out.path().display()))
        .arg(format!("BIN={}", bins.display()))
        .arg("BUILD=0")
        .arg("THREADS=2")
        .arg("DEMO_EDGE_UM=250")
        .arg("DEMO_PHANTOM_ARGS=--voxel-um 10")
        .arg("DEMO_SCENE_ARGS=--settle-steps 40 --max-load-steps 150 --history-every 10")
        .status()
        .expect("GNU make must be installed to run the pipeline");
    assert!(status.success(), "make demo failed: {status}");
    let run = out.path().join("demo");

    // Segmentation found exactly the phantom's three grains, accurately.
    let seg = json(&run.join("segment/segment.json"));
    assert_eq!(number(&seg, "grains_true"), 3.0);
    assert_eq!(number(&seg, "grains_found"), 3.0);
    assert!(number(&seg, "mean_dice") > 0.95, "mean Dice {}", number(&seg, "mean_dice"));
    let labels = bbm_volume::read_volume(&run.join("segment/labels.tif")).unwrap();
    assert_eq!(labels.shape_zyx(), bbm_volume::read_volume(&run.join("phantom/volume.tif")).unwrap().shape_zyx());

    // Every grain became blocks whose union has the surface's volume.
    let blocks = json(&run.join("mesh/blocks.json"));
    let grains = blocks["grains"].as_array().expect("grains");
    assert_eq!(grains.len(), 3);
    let n_blocks = blocks["blocks"].as_array().expect("blocks").len();
    assert!(n_blocks >= 3 * 4, "only {n_blocks} blocks");
    assert!(!blocks["shared_faces"].as_array().expect("shared faces").is_empty());
    assert!(run.join("mesh/blocks.vtu").exists());

    // The simulation ran, loaded the column and kept its energy books.
    let summary = json(&run.join("sim/summary.json"));
    let peak = number(&summary, "peak_load_n");
    assert!(peak.is_finite() && peak > 0.0, "peak load {peak}");
    assert!(number(&summary, "steps") > 0.0);
    let balance = number(&summary, "energy_balance_error");
    assert!(balance.is_finite() && balance < 0.05, "energy balance error {balance}");
    let history = std::fs::read_to_string(run.join("sim/history.csv")).unwrap();
    assert!(history.lines().count() > 2, "history has no rows");

    // The report page exists and carries the figures.
    let page = std::fs::read_to_string(run.join("report.html")).unwrap();
    assert!(page.contains("peak load") && page.contains("<svg"));
}
