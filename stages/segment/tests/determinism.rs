//! Same input → same labels and report numbers, with 1 or 2 worker threads.

use bbm_segment::{segment, synth, SegmentParams, Silent};
use bbm_volume::{Origin, Spacing};

#[test]
fn labels_are_identical_with_one_and_two_threads() {
    let s = synth::render(&synth::pack(56, 8, 6.0, 9.0, 5.0, 21));
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            segment(s.grey.view(), Spacing::isotropic(3.0), Origin::default(), &SegmentParams::default(), &mut Silent)
                .unwrap()
        })
    };
    let (a, b) = (run(1), run(2));
    assert!(a.n_grains > 1);
    assert_eq!(a.n_grains, b.n_grains);
    assert!(a.labels == b.labels, "labels differ between 1 and 2 threads");
    assert_eq!(a.report.grains, b.report.grains);
    assert_eq!(a.report.diffusion, b.report.diffusion);
    assert_eq!(a.report.threshold, b.report.threshold);
    assert_eq!(a.report.edge, b.report.edge);
    assert_eq!(a.report.warnings, b.report.warnings);
}
