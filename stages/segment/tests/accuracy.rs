//! Accuracy of the default pipeline on synthetic scans with known truth.

use bbm_segment::accuracy::compare_labels;
use bbm_segment::synth::{self, Scene};
use bbm_segment::{segment, Dims, SegmentParams, Silent};
use bbm_volume::{Origin, Spacing};

fn run(scene: &Scene, params: &SegmentParams) -> (bbm_contracts::segment::AccuracyRecord, bbm_segment::SegmentOutput) {
    let r = synth::render(scene);
    let out = segment(r.grey.view(), Spacing::isotropic(1.0), Origin::default(), params, &mut Silent).unwrap();
    let d = Dims::of(&r.truth.view());
    let acc = compare_labels(r.truth.as_slice().unwrap(), out.labels.as_slice().unwrap(), d).unwrap();
    (acc, out)
}

fn show(name: &str, a: &bbm_contracts::segment::AccuracyRecord, o: &bbm_segment::SegmentOutput) {
    eprintln!(
        "{name}: true {} found {} matched {} mean dice {:.4} min {:.4} ARE {:.4} over {} under {} edge p95 {:.3} K {:.1} sigma {:.1} thr {:?} warnings {}",
        a.grains_true,
        a.grains_found,
        a.matched,
        a.mean_dice,
        a.min_dice,
        a.adapted_rand_error,
        a.over_segmented,
        a.under_segmented,
        o.report.edge.p95_shift_vox,
        o.report.diffusion.conductance,
        o.report.diffusion.noise_sigma,
        o.report.threshold.thresholds,
        o.report.warnings.len()
    );
}

#[test]
fn pack_snr10_default_parameters() {
    let scene = synth::pack(80, 12, 7.0, 11.0, 10.0, 3);
    let (a, o) = run(&scene, &SegmentParams::default());
    show("pack", &a, &o);
    assert_eq!(a.grains_true as usize, scene.spheres.len());
    assert_eq!(a.grains_found, a.grains_true);
    assert!(a.mean_dice >= 0.97, "{a:?}");
    assert!(a.min_dice >= 0.93, "{a:?}");
}

#[test]
fn column3_snr10_default_parameters() {
    let scene = synth::column3(96, 10.0, 5);
    let (a, o) = run(&scene, &SegmentParams::default());
    show("column3", &a, &o);
    assert_eq!(o.report.threshold.phases, 3, "the mold must be detected as a third phase");
    assert_eq!(a.grains_found, 3);
    assert!(a.mean_dice >= 0.97, "{a:?}");
    assert!(a.min_dice >= 0.93, "{a:?}");
}
