//! Accuracy on bbm-phantom's scenes (rough grains, partial volume by supersampling, blur,
//! noise), default parameters, SNR 10. Reduced sizes here; the full-size checks are #[ignore]d
//! (`cargo test --release -p bbm-segment --test phantom_accuracy -- --ignored`).

use bbm_phantom::scene::{build, SceneKind, SceneParams};
use bbm_phantom::{render, RenderInput, ScanParams};
use bbm_segment::accuracy::compare_labels;
use bbm_segment::{segment, Dims, SegmentParams, Silent};

fn check(p: SceneParams, min_mean: f64, min_min: f64) {
    let scene = build(&p).unwrap();
    let input = RenderInput { grains: &scene.grains, mold: scene.mold.as_ref(), grid: scene.grid };
    let r = render(&input, &ScanParams { snr: 10.0, ..ScanParams::default() }, &|_| {}).unwrap();
    let out =
        segment(r.grey.data.view(), r.grey.spacing, r.grey.origin, &SegmentParams::default(), &mut Silent).unwrap();
    let d = Dims::of(&r.truth.data.view());
    let a = compare_labels(r.truth.data.as_slice().unwrap(), out.labels.as_slice().unwrap(), d).unwrap();
    eprintln!(
        "{:?} {:?}: true {} found {} mean Dice {:.4} min {:.4} ARE {:.4} phases {} edge p95 {:.3}",
        p.kind,
        d.shape(),
        a.grains_true,
        a.grains_found,
        a.mean_dice,
        a.min_dice,
        a.adapted_rand_error,
        out.report.threshold.phases,
        out.report.edge.p95_shift_vox
    );
    assert_eq!(a.grains_found, a.grains_true, "{a:?}");
    assert_eq!(a.matched, a.grains_true);
    assert!(a.mean_dice >= min_mean, "{a:?}");
    assert!(a.min_dice >= min_min, "{a:?}");
}

#[test]
fn phantom_column3_reduced() {
    let mut p = SceneParams::new(SceneKind::Column3);
    p.voxel_um = Some(14.0);
    check(p, 0.97, 0.93);
}

#[test]
fn phantom_pack_reduced() {
    let mut p = SceneParams::new(SceneKind::Pack);
    p.size = Some(96);
    p.grains = Some(12);
    check(p, 0.97, 0.93);
}

#[test]
#[ignore = "full size: run in release"]
fn phantom_pack_256_30_grains() {
    let mut p = SceneParams::new(SceneKind::Pack);
    p.size = Some(256);
    p.grains = Some(30);
    check(p, 0.97, 0.93);
}

#[test]
#[ignore = "full size: run in release"]
fn phantom_column3_full() {
    check(SceneParams::new(SceneKind::Column3), 0.97, 0.93);
}
