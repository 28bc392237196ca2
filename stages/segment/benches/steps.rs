//! Criterion benchmarks of each step on a 96³ synthetic pack (SNR 10).
//! `cargo bench -p bbm-segment`; the peer comparison at 256³ is bench/segment/compare_peers.sh.

use bbm_segment::diffusion::{anisotropic_diffusion, DiffusionParams};
use bbm_segment::distance::distance_transform;
use bbm_segment::morphology::{fill_cavities, h_maxima_markers, remove_specks};
use bbm_segment::threshold::{binarize, choose_threshold, ThresholdMode};
use bbm_segment::watershed::watershed_from_markers;
use bbm_segment::{segment, synth, Connectivity, Dims, SegmentParams, Silent};
use bbm_volume::{Origin, Spacing};
use criterion::{criterion_group, criterion_main, Criterion};

fn steps(c: &mut Criterion) {
    let n = 96;
    let s = synth::render(&synth::pack(n, 12, 9.0, 14.0, 10.0, 5));
    let dims = Dims::new(n, n, n);
    let p = DiffusionParams { iterations: 5, ..Default::default() };
    let (filtered, _) = anisotropic_diffusion(s.grey.view(), &p).unwrap();
    let f = filtered.as_slice().unwrap();
    let thr = choose_threshold(f, ThresholdMode::Otsu2).unwrap();
    let mut mask = binarize(f, &thr, None).unwrap();
    fill_cavities(&mut mask, dims);
    remove_specks(&mut mask, dims, 100, Connectivity::TwentySix);
    let dist = distance_transform(&mask, dims, Spacing::isotropic(1.0));
    let d = dist.as_slice().unwrap();
    let markers = h_maxima_markers(d, dims, 2.0);

    let mut g = c.benchmark_group("segment_96");
    g.sample_size(10);
    g.bench_function("diffusion_5", |b| b.iter(|| anisotropic_diffusion(s.grey.view(), &p).unwrap()));
    g.bench_function("otsu", |b| b.iter(|| choose_threshold(f, ThresholdMode::Otsu2).unwrap()));
    g.bench_function("cleanup", |b| {
        b.iter(|| {
            let mut m = mask.clone();
            fill_cavities(&mut m, dims);
            remove_specks(&mut m, dims, 100, Connectivity::TwentySix)
        })
    });
    g.bench_function("edt", |b| b.iter(|| distance_transform(&mask, dims, Spacing::isotropic(1.0))));
    g.bench_function("h_maxima", |b| b.iter(|| h_maxima_markers(d, dims, 2.0)));
    g.bench_function("watershed", |b| {
        b.iter(|| {
            let mut l = markers.labels.clone();
            watershed_from_markers(d, dims, &mut l, Connectivity::Six)
        })
    });
    g.bench_function("pipeline", |b| {
        b.iter(|| {
            segment(s.grey.view(), Spacing::isotropic(1.0), Origin::default(), &SegmentParams::default(), &mut Silent)
                .unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, steps);
criterion_main!(benches);
