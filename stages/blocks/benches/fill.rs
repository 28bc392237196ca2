//! Delaunay and whole-grain fill speed: `cargo bench -p bbm-blocks`.

use bbm_blocks::delaunay::Delaunay;
use bbm_blocks::geom::icosphere;
use bbm_blocks::{fill_sized, FillOptions, Sizing};
use criterion::{criterion_group, criterion_main, Criterion};
use rand::{Rng, SeedableRng};

fn bench(c: &mut Criterion) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let pts: Vec<[f64; 3]> = (0..20_000).map(|_| [rng.gen(), rng.gen(), rng.gen()]).collect();
    c.bench_function("delaunay 20k random points", |b| b.iter(|| Delaunay::new(&pts, 1)));
    let mut s = icosphere(3);
    for p in s.vertices.iter_mut() {
        *p = p.map(|x| 400.0 * x);
    }
    let o = FillOptions::for_edge(60.0);
    c.bench_function("fill sphere r400 at 60 um", |b| b.iter(|| fill_sized(&s, Sizing::EdgeUm(60.0), &o).unwrap()));
}

criterion_group! { name = benches; config = Criterion::default().sample_size(10); targets = bench }
criterion_main!(benches);
