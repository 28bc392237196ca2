//! One test per regime of the failure map (docs/segment.md): the behaviour on each side of
//! each boundary, on two-grain phantoms (r = 12 voxels, to keep the tests fast).

use bbm_segment::failure::{classify_two_grains, Outcome};
use bbm_segment::pipeline::{segment, SegmentParams};
use bbm_segment::{synth, Silent};
use bbm_volume::{Origin, Spacing};

const R: f64 = 12.0;

fn with_h(h: f32) -> SegmentParams {
    SegmentParams { marker_h: h, ..SegmentParams::default() }
}

#[test]
fn clean_scan_separates_until_the_neck_exceeds_one_minus_h_over_r() {
    // default h = 2 voxels: merge predicted above 1 − 2/12 ≈ 0.83
    let p = SegmentParams::default();
    assert_eq!(classify_two_grains(R, 0.6, 20.0, 1, &p), Outcome::Correct);
    assert_eq!(classify_two_grains(R, 0.7, 20.0, 1, &p), Outcome::Correct);
    assert_eq!(classify_two_grains(R, 0.9, 20.0, 1, &p), Outcome::Merged);
}

#[test]
fn larger_marker_h_moves_the_merge_boundary_to_narrower_necks() {
    // h = 4: merge predicted above 1 − 4/12 ≈ 0.67
    let p = with_h(4.0);
    assert_eq!(classify_two_grains(R, 0.5, 20.0, 1, &p), Outcome::Correct);
    assert_eq!(classify_two_grains(R, 0.8, 20.0, 1, &p), Outcome::Merged);
}

#[test]
fn heavy_noise_still_separates_narrow_necks_but_merges_wide_ones() {
    let p = SegmentParams::default();
    assert_eq!(classify_two_grains(R, 0.3, 3.0, 1, &p), Outcome::Correct);
    assert_eq!(classify_two_grains(R, 0.5, 3.0, 1, &p), Outcome::Correct);
    assert_eq!(classify_two_grains(R, 0.9, 3.0, 1, &p), Outcome::Merged);
}

#[test]
fn without_filtering_and_speck_removal_noise_splits_the_default_does_not() {
    // SNR 3 unfiltered: ~7 % of air voxels exceed the threshold; kept as specks they become
    // grains of their own. The default (10 diffusion steps, specks < 100 voxels removed)
    // finds exactly the two grains.
    let s = synth::render(&synth::two_grains(R, 0.3, 3.0, 1));
    let raw = SegmentParams {
        diffusion: bbm_segment::diffusion::DiffusionParams { iterations: 0, ..Default::default() },
        min_voxels: 1,
        ..SegmentParams::default()
    };
    let split = segment(s.grey.view(), Spacing::isotropic(1.0), Origin::default(), &raw, &mut Silent).unwrap();
    assert!(split.n_grains > 2, "{} grains", split.n_grains);
    assert_eq!(classify_two_grains(R, 0.3, 3.0, 1, &SegmentParams::default()), Outcome::Correct);
}

#[test]
fn merged_pair_is_flagged_and_a_clean_pair_is_not() {
    let run = |neck: f64| {
        let s = synth::render(&synth::two_grains(R, neck, 20.0, 1));
        segment(s.grey.view(), Spacing::isotropic(1.0), Origin::default(), &SegmentParams::default(), &mut Silent)
            .unwrap()
    };
    let merged = run(0.8);
    assert_eq!(merged.n_grains, 1);
    eprintln!("{:?} {:?}", merged.report.warnings, merged.report.grains[0].convexity);
    assert!(
        merged.report.warnings.iter().any(|w| w.kind == "two-maxima" || w.kind == "non-convex"),
        "{:?}",
        merged.report.warnings
    );
    let clean = run(0.3);
    assert_eq!(clean.n_grains, 2);
    eprintln!("{:?}", clean.report.grains.iter().map(|g| g.convexity).collect::<Vec<_>>());
    assert!(clean.report.warnings.is_empty(), "{:?}", clean.report.warnings);
}
