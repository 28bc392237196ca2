//! Read speed of a 16-bit volume: TIFF and raw (criterion). Size via BBM_BENCH_N (default 256).
use bbm_volume::{read_raw, read_tiff, write_raw, write_tiff, Spacing, Volume};
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use ndarray::Array3;

fn bench_read(c: &mut Criterion) {
    let n: usize = std::env::var("BBM_BENCH_N").ok().and_then(|s| s.parse().ok()).unwrap_or(256);
    let dir = tempfile::tempdir().expect("temp dir");
    let data = Array3::from_shape_fn((n, n, n), |(z, y, x)| ((z * 31 + y * 7 + x) % 65521) as u16);
    let vol = Volume::new(data, Spacing::isotropic(4.95));
    let tif = dir.path().join("v.tif");
    let raw = dir.path().join("v.raw");
    write_tiff(&vol, &tif).expect("write tiff");
    write_raw(&vol, &raw).expect("write raw");
    let mut g = c.benchmark_group(format!("read_u16_{n}cubed"));
    g.throughput(Throughput::Bytes((n * n * n * 2) as u64));
    g.sample_size(10);
    g.bench_function("tiff", |b| b.iter(|| read_tiff(&tif).expect("read")));
    g.bench_function("raw", |b| b.iter(|| read_raw(&raw).expect("read")));
    g.bench_function("write_tiff", |b| b.iter(|| write_tiff(&vol, &tif).expect("write")));
    g.finish();
}

criterion_group!(benches, bench_read);
criterion_main!(benches);
