//! Bond updates per second: the linear-parallel bond kernel alone (`Bond::update` plus the
//! force/moment read-back the contact loop does), on a cube-sized set of 46k bonds (the
//! paper's 6,600-block cube has about that many bonded faces), 1 and 2 threads.
//!
//! Run: `cargo bench -p bbm-sim --bench bond_update`. Throughput is reported in bond-steps/s.

use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

use bbm_sim::bond::{Bond, BondKinematics, BondParams};

const BONDS: usize = 46_000;

/// Tiny deterministic generator (splitmix64) so the bench needs no extra dependency.
struct Rng(u64);

impl Rng {
    fn gen_range(&mut self, r: std::ops::Range<f64>) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        r.start + (r.end - r.start) * ((z >> 11) as f64 / (1u64 << 53) as f64)
    }
}

fn setup() -> (Vec<Bond>, Vec<BondKinematics>) {
    let mut rng = Rng(7);
    let params = BondParams::default();
    let mut bonds = Vec::with_capacity(BONDS);
    let mut kins = Vec::with_capacity(BONDS);
    for _ in 0..BONDS {
        let n = Vector3::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)).normalize();
        let c = Point3::new(rng.gen_range(0.0..1e-3), rng.gen_range(0.0..1e-3), rng.gen_range(0.0..1e-3));
        let area = rng.gen_range(0.5e-9..2e-9);
        bonds.push(Bond::new(c, n, area, rng.gen_range(40e-6..60e-6), rng.gen_range(40e-6..60e-6), &params));
        // Tiny oscillation-free increments: the bond stays intact over any bench length
        // (1e-16 m per step is ~1e-8 of the breaking displacement).
        let tilt = Vector3::new(1e-9, -2e-9, 0.5e-9);
        kins.push(BondKinematics {
            normal: (n + tilt).normalize(),
            displacement_increment_m: Vector3::new(1e-16, -0.5e-16, 2e-16),
            rotation_increment_rad: Vector3::new(1e-12, 2e-12, -1e-12),
            mean_spin_increment_rad: 1e-12,
        });
    }
    (bonds, kins)
}

/// One pass: update every bond, read its force and moment back (as the contact loop does).
fn pass(bonds: &mut [Bond], kins: &[BondKinematics]) -> f64 {
    let mut acc = 0.0;
    for (b, k) in bonds.iter_mut().zip(kins) {
        let _ = black_box(b.update(k));
        acc += b.force_on_b().x + b.moment_on_b().y;
    }
    acc
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("bond_update");
    group.throughput(Throughput::Elements(BONDS as u64));
    for threads in [1usize, 2] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("thread pool");
        let (mut bonds, kins) = setup();
        group.bench_with_input(BenchmarkId::new("threads", threads), &threads, |bch, _| {
            bch.iter(|| {
                pool.install(|| {
                    // Fixed chunks, combined in order: deterministic as the engine must be.
                    let sums: Vec<f64> =
                        bonds.par_chunks_mut(4096).zip(kins.par_chunks(4096)).map(|(b, k)| pass(b, k)).collect();
                    black_box(sums.iter().sum::<f64>())
                })
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
