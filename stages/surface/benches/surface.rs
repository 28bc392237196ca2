//! Criterion benches: all grain surfaces of a 128³ multi-grain pack, and isotropic remeshing
//! of one ~200k-triangle grain to a 60 µm edge.
use bbm_surface::remesh::{isotropic_remesh, RemeshOptions};
use bbm_surface::{grain_surface, grain_surfaces, SurfaceOptions};
use bbm_volume::{Spacing, Volume};
use criterion::{criterion_group, criterion_main, Criterion};
use ndarray::Array3;

#[path = "../examples/pack.rs"]
#[allow(dead_code)]
mod pack;

fn big_grain() -> Volume<u32> {
    let (r, n) = (80.0, 168);
    let c = n as f64 / 2.0 - 0.3;
    let d = Array3::from_shape_fn((n, n, n), |(z, y, x)| {
        let (x, y, z) = (x as f64 - c, y as f64 - c, z as f64 - c);
        let q = (x * x + y * y / 0.8 + z * z / 0.6).sqrt();
        let rough = 1.0 + 0.05 * ((x * 0.2).sin() * (y * 0.17).cos() + (z * 0.23).sin());
        u32::from(q < r * rough)
    });
    Volume::new(d, Spacing::isotropic(5.0))
}

fn benches(c: &mut Criterion) {
    let v = pack::pack(128, 20, 7);
    let opts = SurfaceOptions { min_voxels: 1, ..SurfaceOptions::default() };
    let mut g = c.benchmark_group("surface");
    g.sample_size(10);
    g.bench_function("grain_surfaces_pack128_20grains", |b| b.iter(|| grain_surfaces(&v, None, &opts).unwrap()));
    let big = big_grain();
    let s = grain_surface(&big, 1, &opts).unwrap();
    eprintln!("big grain: {} triangles", s.triangles);
    g.bench_function("grain_surface_big_grain", |b| b.iter(|| grain_surface(&big, 1, &opts).unwrap()));
    g.bench_function("remesh_big_grain_to_60um", |b| {
        b.iter(|| isotropic_remesh(&s.mesh, 60.0, &RemeshOptions::default()).unwrap())
    });
    g.finish();
}

criterion_group!(surface, benches);
criterion_main!(surface);
