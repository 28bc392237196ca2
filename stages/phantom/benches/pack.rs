//! Time to generate a 512³ pack phantom of 200 grains in memory (scene build + render:
//! partial volume, blur σ = 1 voxel, Gaussian noise at SNR 10), the issue's "under 10 s
//! on 2 cores" target. Files are not written. `BBM_BENCH_SIZE` / `BBM_BENCH_GRAINS`
//! override the size for quick runs.
//!
//! `cargo bench -p bbm-phantom --bench pack`

use bbm_phantom::render::{self, RenderInput, ScanParams};
use bbm_phantom::scene::{self, SceneKind, SceneParams};
use criterion::{criterion_group, criterion_main, Criterion};
use std::time::Duration;

fn env_usize(name: &str, default: usize) -> usize {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

fn pack(c: &mut Criterion) {
    let size = env_usize("BBM_BENCH_SIZE", 512);
    let grains = env_usize("BBM_BENCH_GRAINS", 200);
    let mut p = SceneParams::new(SceneKind::Pack);
    p.size = Some(size);
    p.grains = Some(grains);
    let scan = ScanParams::default();
    let mut g = c.benchmark_group("phantom");
    g.sample_size(10).warm_up_time(Duration::from_secs(1)).measurement_time(Duration::from_secs(1));
    g.bench_function(format!("pack_{size}^3_{grains}_grains"), |b| {
        b.iter(|| {
            let sc = scene::build(&p).expect("pack fits");
            let input = RenderInput { grains: &sc.grains, mold: sc.mold.as_ref(), grid: sc.grid };
            render::render(&input, &scan, &|_| {}).expect("renders")
        })
    });
    g.finish();
}

criterion_group!(benches, pack);
criterion_main!(benches);
