//! Contact-steps/s and body-steps/s of a settling pack of tetrahedral blocks (cubes of edge
//! 100 µm split into 6 Kuhn tetrahedra, one grain per cube, 2 µm gaps, on a plate, gravity,
//! local damping), on 1 and 2 threads. `cargo bench -p bbm-sim --bench pack`.
//! Besides criterion's time per step, prints the contact evaluations per step and the rates.
//!
//! `BBM_PACK_N` (cubes per side, default 8 ⇒ 3072 blocks) and `BBM_PACK_INFLATE` (each tetrahedron
//! scaled about its centroid by 1 + this, default 0; bench/sim/compare_yade.sh uses 0.01 so that every
//! face neighbour is a real contact from the first step, in YADE and here alike).

use bbm_sim::body::build_shape;
use bbm_sim::contact::LinearParams;
use bbm_sim::model::{Fix, Model, Params};
use bbm_sim::wall::{Wall, WallRole, WallShape, WallStiffness};
use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{Point3, Vector3};
use std::time::Instant;

fn tet_faces(v: &[Point3<f64>; 4]) -> Vec<Vec<u32>> {
    let det = (v[1] - v[0]).dot(&(v[2] - v[0]).cross(&(v[3] - v[0])));
    if det > 0.0 {
        vec![vec![0, 2, 1], vec![0, 1, 3], vec![1, 2, 3], vec![0, 3, 2]]
    } else {
        vec![vec![0, 1, 2], vec![0, 3, 1], vec![1, 3, 2], vec![0, 2, 3]]
    }
}

pub fn pack_model(n: usize, inflate: f64, threads: usize) -> Model {
    let h = 100e-6;
    let gap = 2e-6;
    let paths = [[0, 1, 3, 7], [0, 1, 5, 7], [0, 2, 3, 7], [0, 2, 6, 7], [0, 4, 5, 7], [0, 4, 6, 7]];
    let (mut shapes, mut poses, mut ids, mut grains) = (vec![], vec![], vec![], vec![]);
    let mut g = 0u32;
    for i in 0..n {
        for j in 0..n {
            for k in 0..n {
                let o = Vector3::new(i as f64, j as f64, k as f64) * (h + gap) + Vector3::new(0.0, 0.0, gap);
                let corner = |c: u32| {
                    Point3::from(o + Vector3::new((c & 1) as f64, ((c >> 1) & 1) as f64, ((c >> 2) & 1) as f64) * h)
                };
                for p in paths {
                    let mut v = [corner(p[0]), corner(p[1]), corner(p[2]), corner(p[3])];
                    let c = Point3::from((v[0].coords + v[1].coords + v[2].coords + v[3].coords) / 4.0);
                    for x in &mut v {
                        *x = c + (*x - c) * (1.0 + inflate);
                    }
                    let (s, c, q) = build_shape(ids.len() as u32, &v, &tet_faces(&v)).unwrap();
                    shapes.push(s);
                    poses.push((c, q));
                    ids.push(ids.len() as u32);
                    grains.push(g);
                }
                g += 1;
            }
        }
    }
    let n = shapes.len();
    let wall = Wall {
        name: "bottom_plate".into(),
        role: WallRole::BottomPlate,
        shape: WallShape::Plane { point: Point3::origin(), normal: Vector3::z() },
        velocity: Vector3::zeros(),
        friction: 0.5,
        stiffness: WallStiffness::Modulus(70e9),
        stiffness_ratio: 2.0,
    };
    let params = Params {
        linear: LinearParams { modulus_pa: 70e9, stiffness_ratio: 2.0, friction: 0.5 },
        damping: 0.7,
        gravity: Vector3::new(0.0, 0.0, -9.81),
        dt_factor: 0.8,
        fixed_dt_s: None,
        density_scaling: 1.0,
        bond: None,
    };
    Model::new(shapes, poses, ids, grains, 2650.0, vec![Fix::Free; n], vec![wall], vec![], params, threads).unwrap()
}

fn bench(c: &mut Criterion) {
    let env = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<f64>().ok());
    let n = env("BBM_PACK_N").unwrap_or(8.0) as usize;
    let inflate = env("BBM_PACK_INFLATE").unwrap_or(0.0);
    let settle = if inflate > 0.0 { 0 } else { 400 };
    let name = format!("pack{}", 6 * n * n * n);
    let mut group = c.benchmark_group(&name);
    group.sample_size(10);
    for threads in [1usize, 2] {
        let mut m = pack_model(n, inflate, threads);
        if inflate > 0.0 {
            // initial strain of the inflated vertex contacts is only estimated (½N·d): velocity test only
            m.watchdog_energy_factor = f64::INFINITY;
        }
        // let the pack start settling so that contacts exist
        for _ in 0..settle {
            m.step().unwrap();
        }
        let (s0, c0, t0) = (m.step, m.contact_steps, Instant::now());
        for _ in 0..200 {
            m.step().unwrap();
        }
        let el = t0.elapsed().as_secs_f64();
        let steps = (m.step - s0) as f64;
        let cs = (m.contact_steps - c0) as f64;
        let counts = m.counts();
        eprintln!(
            "{name} inflate={inflate} threads={threads}: {} blocks, {:.0} contact evaluations/step ({} active, {} wall), {:.3} ms/step, \
             {:.3e} contact-steps/s ({:.3} us each), {:.3e} body-steps/s",
            m.bodies.len(),
            cs / steps,
            counts.active_linear,
            counts.wall_active,
            1e3 * el / steps,
            cs / el,
            1e6 * el / cs,
            m.bodies.len() as f64 * steps / el
        );
        group.bench_function(format!("step/threads={threads}"), |b| b.iter(|| m.step().unwrap()));
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
