//! Bond updates per second: the linear-parallel bond kernel alone (`Bond::update` plus the
//! force/moment read-back the contact loop does), on a cube-sized set of 46k bonds (the
//! paper's 6,600-block cube has about that many bonded faces), 1 and 2 threads.
//!
//! Second group: whole `Model::step` calls on a bonded 10³ cube (bond-steps/s through the engine),
//! with the intact bonds stepped four at a time (`batched`, AVX2 where the CPU has it) and one at
//! a time (`scalar`, `Model::batch_bonds = false`), with lazy contact records
//! (`Model::lazy_contacts`, as the run loop).
//!
//! Run: `cargo bench -p bbm-sim --bench bond_update`. Throughput is reported in bond-steps/s.

use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use nalgebra::{Isometry3, Point3, Translation3, Vector3};
use rayon::prelude::*;

use bbm_sim::body::build_shape;
use bbm_sim::bond::{Bond, BondKinematics, BondParams};
use bbm_sim::contact::{Contact, LinearParams};
use bbm_sim::model::{Fix, Model, Params};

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

/// Vertices and outward faces of an axis-aligned cube of edge `h` at corner `o`.
fn cube(o: Vector3<f64>, h: f64) -> (Vec<Point3<f64>>, Vec<Vec<u32>>) {
    bbm_sim::body::box_polyhedron(Point3::from(o), Point3::from(o + Vector3::repeat(h)))
}

/// A free-floating n³ cube of bonded cubic blocks (edge 50 µm, Table 1 bonds), given a small
/// random velocity field so that every bond is loaded, no walls, no gravity.
///
/// `gap` (fraction of the edge) spaces the blocks apart so that unbonded neighbours (touching at
/// an edge or a corner when `gap` = 0) have disjoint boxes: it isolates the cost of the bonded
/// path from the narrow phase of those neighbours.
fn bonded_cube_model(n: i32, threads: usize, gap: f64) -> Model {
    const H: f64 = 50e-6;
    let mut shapes = Vec::new();
    let mut poses = Vec::new();
    let mut cells = Vec::new();
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let (v, f) = cube(Vector3::new(i as f64, j as f64, k as f64) * (H * (1.0 + gap)), H);
                let (s, x, q) = build_shape(cells.len() as u32, &v, &f).expect("cube");
                shapes.push(s);
                poses.push((x, q));
                cells.push([i, j, k]);
            }
        }
    }
    let pose = |i: usize| Isometry3::from_parts(Translation3::from(poses[i].0.coords), poses[i].1);
    let bp = BondParams::default();
    let mut bonded = Vec::new();
    for a in 0..cells.len() {
        for (d, axis) in [([1, 0, 0], Vector3::x()), ([0, 1, 0], Vector3::y()), ([0, 0, 1], Vector3::z())] {
            let c = [cells[a][0] + d[0], cells[a][1] + d[1], cells[a][2] + d[2]];
            if c.iter().any(|&x| x >= n) {
                continue;
            }
            let b = (c[0] + n * (c[1] + n * c[2])) as usize;
            let p = Point3::from((poses[a].0.coords + poses[b].0.coords) * 0.5);
            let bond = Bond::new(p, axis, H * H, shapes[a].enclosing_radius_m, shapes[b].enclosing_radius_m, &bp)
                .attached(&pose(a), &pose(b));
            let mut ct = Contact::new(a as u32, b as u32);
            ct.bond = Some(bond);
            bonded.push(ct);
        }
    }
    let nb = cells.len();
    let params = Params {
        linear: LinearParams { modulus_pa: 70e9, stiffness_ratio: 2.0, friction: 0.5 },
        damping: 0.7,
        gravity: Vector3::zeros(),
        dt_factor: 0.5,
        fixed_dt_s: None,
        density_scaling: 1.0,
        bond: Some(bp),
    };
    let mut m = Model::new(
        shapes,
        poses,
        (0..nb as u32).collect(),
        vec![0; nb],
        2650.0,
        vec![Fix::Free; nb],
        vec![],
        bonded,
        params,
        threads,
    )
    .expect("model");
    let mut rng = Rng(11);
    for b in &mut m.bodies {
        b.velocity = Vector3::new(rng.gen_range(-1e-3..1e-3), rng.gen_range(-1e-3..1e-3), rng.gen_range(-1e-3..1e-3));
    }
    m
}

/// Whole engine steps on a bonded cube of 10³ blocks (2,700 bonds): bond-steps per second
/// through `Model::step` (bond updates plus everything else a step does: the narrow phase
/// of touching unbonded neighbours, integration, broad phase).
fn bench_engine(c: &mut Criterion) {
    let mut group = c.benchmark_group("engine_bonded_cube_10");
    group.sample_size(10);
    for (name, gap) in [("touching", 0.0), ("gapped", 0.05)] {
        for (threads, batch) in [(1usize, true), (1, false), (2, true), (2, false)] {
            let mut m = bonded_cube_model(10, threads, gap);
            // the intact bonds four at a time (AVX2) or one at a time (the scalar path): same bits
            m.batch_bonds = batch;
            // as the `bbm-simulate` run loop: intact bonds' records synced only when read
            m.lazy_contacts = true;
            let name = if batch { format!("{name}/batched") } else { format!("{name}/scalar") };
            let bonds = m.counts().intact_bonds as u64;
            let before = m.contact_steps;
            m.step().expect("stable");
            eprintln!(
                "engine_bonded_cube_10/{name}: {} blocks, {bonds} bonds, {} contact evaluations per step, dt {:.3e} s",
                m.bodies.len(),
                m.contact_steps - before,
                m.dt_s
            );
            group.throughput(Throughput::Elements(bonds));
            group.bench_with_input(BenchmarkId::new(name, format!("threads{threads}")), &threads, |bch, _| {
                bch.iter(|| m.step().expect("stable"))
            });
        }
    }
    group.finish();
}

criterion_group!(engine, bench_engine);
criterion_main!(benches, engine);
