//! The binary: bad usage exits 2 and writes nothing; a good run writes the three files and
//! the same seed gives the same bytes.

use std::path::Path;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_bbm-phantom"))
}

fn assert_usage_error(args: &[&str], needle: &str) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = bin().args(args).arg("--out").arg(&out).arg("--quiet").output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains(needle), "{args:?}: stderr lacks {needle:?}: {err}");
    assert!(!out.exists(), "{args:?}: output folder was created");
}

#[test]
fn bad_values_exit_2_and_write_nothing() {
    assert_usage_error(&["sphere"], "invalid value");
    assert_usage_error(&["cube", "--voxel-um", "-3"], "voxel");
    assert_usage_error(&["cube", "--voxel-um", "0"], "voxel");
    assert_usage_error(&["cube", "--snr", "0"], "snr");
    assert_usage_error(&["cube", "--snr", "-2"], "snr");
    assert_usage_error(&["cube", "--blur-voxels", "-1"], "blur");
    assert_usage_error(&["pack", "--size", "-5"], "size");
    assert_usage_error(&["pack", "--size", "4"], "size");
    assert_usage_error(&["pack", "--grains", "0"], "grains");
    assert_usage_error(&["two-grains", "--neck-ratio", "1.5"], "neck");
    assert_usage_error(&["pack", "--size", "32", "--grains", "80", "--voxel-um", "20"], "fit");
    assert_usage_error(&["cube", "--voxel-um", "0.5"], "too large");
}

#[test]
fn help_documents_every_option_with_its_default() {
    let o = bin().arg("--help").output().unwrap();
    assert!(o.status.success());
    let h = String::from_utf8_lossy(&o.stdout);
    for opt in [
        "--out",
        "--seed",
        "--voxel-um",
        "--snr",
        "--blur-voxels",
        "--size",
        "--grains",
        "--neck-ratio",
        "--poisson",
        "--quiet",
    ] {
        assert!(h.contains(opt), "--help lacks {opt}");
    }
    assert!(h.contains("default: 10") && h.contains("µm"));
}

fn run(dir: &Path, seed: &str) -> Vec<Vec<u8>> {
    let o = bin().args(["two-grains", "--seed", seed, "--out"]).arg(dir).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(s.contains("two-grains") && s.contains("volume.tif"), "{s}");
    ["volume.tif", "truth.tif"].iter().map(|f| std::fs::read(dir.join(f)).unwrap()).collect()
}

#[test]
fn same_seed_same_bytes_different_seed_different_noise() {
    let d = tempfile::tempdir().unwrap();
    let a = run(&d.path().join("a"), "5");
    let b = run(&d.path().join("b"), "5");
    let c = run(&d.path().join("c"), "6");
    assert_eq!(a, b);
    assert_ne!(a[0], c[0]);
    assert!(d.path().join("a/phantom.json").exists());
}

#[test]
fn absurd_voxel_sizes_fail_fast_for_stacked_scenes() {
    // Regression: these used to spend minutes profiling grains before refusing.
    assert_usage_error(&["column3", "--voxel-um", "0.05"], "too large");
    assert_usage_error(&["pack", "--size", "64", "--voxel-um", "0.1"], "fit");
}
