//! The `bbm-segment` binary: outputs, exit codes, and nothing left behind on bad input.

use bbm_segment::synth;
use bbm_volume::{read_volume, write_tiff, AnyVolume, Spacing, Volume};
use ndarray::Array3;
use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_bbm-segment"))
}

fn write_u16(dir: &Path, name: &str, data: Array3<u16>) -> PathBuf {
    let p = dir.join(name);
    write_tiff(&Volume::new(data, Spacing { x_um: 4.95, y_um: 4.95, z_um: 5.5 }), &p).unwrap();
    p
}

fn small_scan(dir: &Path) -> (PathBuf, PathBuf, usize) {
    let scene = synth::pack(48, 5, 6.0, 8.0, 10.0, 11);
    let r = synth::render(&scene);
    let input = write_u16(dir, "scan.tif", r.grey);
    let truth = dir.join("truth.tif");
    write_tiff(&Volume::new(r.truth, Spacing::isotropic(4.95)), &truth).unwrap();
    (input, truth, scene.spheres.len())
}

/// Runs the binary; returns (exit code, stderr).
fn run(args: &[&std::ffi::OsStr]) -> (i32, String) {
    let o = bin().args(args).arg("--quiet").output().unwrap();
    (o.status.code().unwrap_or(-1), String::from_utf8_lossy(&o.stderr).into_owned())
}

#[test]
fn writes_labels_json_and_intermediates_with_accuracy() {
    let dir = tempfile::tempdir().unwrap();
    let (input, truth, n) = small_scan(dir.path());
    let out = dir.path().join("out");
    let (code, err) = run(&[
        input.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--truth".as_ref(),
        truth.as_os_str(),
        "--keep".as_ref(),
    ]);
    assert_eq!(code, 0, "{err}");
    let mut names: Vec<String> =
        std::fs::read_dir(&out).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    names.sort();
    assert_eq!(names, ["binary.tif", "distance.tif", "filtered.tif", "labels.tif", "segment.json"]);
    let report: bbm_contracts::segment::SegmentReport =
        serde_json::from_str(&std::fs::read_to_string(out.join("segment.json")).unwrap()).unwrap();
    assert_eq!(report.header.tool, "bbm-segment");
    assert_eq!(report.grains_found as usize, n);
    assert_eq!(report.grains.len(), n);
    assert_eq!(report.label_dtype, "u16");
    let acc = report.accuracy.unwrap();
    assert_eq!((acc.grains_true as usize, acc.grains_found as usize), (n, n));
    assert!(acc.mean_dice > 0.9, "{acc:?}");
    assert_eq!(report.steps.len(), 9);
    assert!(report.parameters.conductance_auto && report.parameters.conductance > 0.0);
    match read_volume(&out.join("labels.tif")).unwrap() {
        AnyVolume::U16(v) => {
            assert_eq!(v.spacing, Spacing { x_um: 4.95, y_um: 4.95, z_um: 5.5 });
            assert_eq!(*v.data.iter().max().unwrap() as usize, n);
        }
        other => panic!("labels.tif is {:?}", other.dtype()),
    }
}

/// The output folder is created by the run, so on failure it must not exist afterwards;
/// a pre-existing folder must stay empty.
fn assert_fails_clean(args: &[&str], input: &Path, want_code: i32, want_msg: &str) {
    let parent = input.parent().unwrap();
    for pre_existing in [false, true] {
        let out = parent.join(format!("out-{}-{pre_existing}", want_msg.len()));
        if pre_existing {
            std::fs::create_dir_all(&out).unwrap();
        }
        let mut a: Vec<&std::ffi::OsStr> = vec![input.as_os_str(), "--out".as_ref(), out.as_os_str()];
        a.extend(args.iter().map(std::ffi::OsStr::new));
        let (code, err) = run(&a);
        assert_eq!(code, want_code, "{args:?}: {err}");
        assert!(err.contains(want_msg), "{args:?}: message '{err}' lacks '{want_msg}'");
        if pre_existing {
            assert_eq!(std::fs::read_dir(&out).unwrap().count(), 0, "{args:?} left files");
            std::fs::remove_dir(&out).unwrap();
        } else {
            assert!(!out.exists(), "{args:?} left {}", out.display());
        }
    }
}

#[test]
fn bad_parameters_exit_2_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let (input, _, _) = small_scan(dir.path());
    assert_fails_clean(&["--iterations", "-3"], &input, 2, "--iterations -3 is negative");
    assert_fails_clean(&["--marker-h", "0"], &input, 2, "marker_h");
    assert_fails_clean(&["--marker-h", "-1"], &input, 2, "marker_h");
    assert_fails_clean(&["--threshold", "3000:2000"], &input, 2, "LO <= HI");
    assert_fails_clean(&["--connectivity", "8"], &input, 2, "expected 6 or 26");
    assert_fails_clean(&["--dt", "0.2"], &input, 2, "dt");
}

#[test]
fn all_air_all_sand_and_no_grain_exit_1_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let (input, _, _) = small_scan(dir.path());
    assert_fails_clean(&["--threshold", "60000:65535"], &input, 1, "no sand");
    assert_fails_clean(&["--threshold", "0:65535"], &input, 1, "no air");
    assert_fails_clean(&["--min-voxels", "100000000"], &input, 1, "no grain of at least 100000000 voxels");
    let constant = write_u16(dir.path(), "flat.tif", Array3::from_elem((8, 8, 8), 1234));
    assert_fails_clean(&[], &constant, 1, "constant");
}

#[test]
fn unknown_dtype_and_unreadable_input_exit_1_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let raw = dir.path().join("v.raw");
    std::fs::write(&raw, vec![0u8; 8 * 8 * 8 * 8]).unwrap();
    std::fs::write(
        dir.path().join("v.json"),
        r#"{"shape_zyx":[8,8,8],"dtype":"f64","spacing":{"x_um":1,"y_um":1,"z_um":1}}"#,
    )
    .unwrap();
    assert_fails_clean(&[], &raw, 1, "reading input volume");
    let junk = dir.path().join("junk.tif");
    std::fs::write(&junk, b"not a tiff").unwrap();
    assert_fails_clean(&[], &junk, 1, "reading input volume");
}

#[test]
fn help_names_every_option_with_its_default() {
    let o = bin().arg("--help").output().unwrap();
    let h = String::from_utf8_lossy(&o.stdout);
    for opt in [
        "--out",
        "--iterations",
        "--conductance",
        "--threshold",
        "--phases",
        "--min-voxels",
        "--marker-h",
        "--connectivity",
        "--truth",
        "--keep",
        "--threads",
        "--quiet",
    ] {
        assert!(h.contains(opt), "--help lacks {opt}");
    }
    assert!(h.contains("[default: 10]") && h.contains("[default: 2]"));
}
