//! Contact-steps/s and body-steps/s of a settling pack of tetrahedral blocks (cubes of edge
//! 100 µm split into 6 Kuhn tetrahedra, one grain per cube, 2 µm gaps, on a plate, gravity,
//! local damping), on 1 and 2 threads. `cargo bench -p bbm-sim --bench pack`.
//! Besides criterion's time per step, prints the contact evaluations per step and the rates.
//!
//! `BBM_PACK_N` (cubes per side, default 8 ⇒ 3072 blocks) and `BBM_PACK_INFLATE` (each tetrahedron
//! scaled about its centroid by 1 + this, default 0; bench/sim/compare_yade.sh uses 0.01 so that every
//! face neighbour is a real contact from the first step, in YADE and here alike).

#[path = "common/pack_scene.rs"]
mod pack_scene;
use criterion::{criterion_group, criterion_main, Criterion};
use pack_scene::{pack_model, pack_model_with};
use std::time::Instant;

fn bench(c: &mut Criterion) {
    let env = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<f64>().ok());
    let n = env("BBM_PACK_N").unwrap_or(8.0) as usize;
    let inflate = env("BBM_PACK_INFLATE").unwrap_or(0.0);
    let settle = 400;
    let name = format!("pack{}", 6 * n * n * n);
    let mut group = c.benchmark_group(&name);
    group.sample_size(10);
    for threads in [1usize, 2] {
        if inflate > 0.0 {
            inflated(&mut group, &name, n, inflate, threads);
            continue;
        }
        let mut m = pack_model(n, inflate, threads);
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
    // the bonded pack: one grain, every shared face bonded
    let name = format!("bonded{}", 6 * n * n * n);
    let mut group = c.benchmark_group(&name);
    group.sample_size(10);
    for threads in [1usize, 2] {
        let mut m = pack_model_with(n, 0.0, threads, true);
        for _ in 0..50 {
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
            "{name} threads={threads}: {} blocks, {} intact bonds, {:.0} contact evaluations/step, {:.3} ms/step, \
             {:.3e} contact-steps/s ({:.3} us each), {:.3e} bond-steps/s, {:.3e} body-steps/s",
            m.bodies.len(),
            counts.intact_bonds,
            cs / steps,
            1e3 * el / steps,
            cs / el,
            1e6 * el / cs,
            counts.intact_bonds as f64 * steps / el,
            m.bodies.len() as f64 * steps / el
        );
        group.bench_function(format!("step/threads={threads}"), |b| b.iter(|| m.step().unwrap()));
    }
    group.finish();
}

/// Steps the inflated pack takes untimed before, and timed in, each run: the same window as
/// bench/sim/yade_pack.py (`O.run(2)`, then 10 timed steps), in which every overlapping
/// neighbour pair is still in contact (the pack flies apart after ~20 steps).
const INFLATED_WARM: usize = 2;
const INFLATED_TIMED: usize = 10;

/// The inflated pack, timed over the same steps as YADE's run: fresh models (setup untimed), 2
/// steps, then 10 timed steps with the active contacts counted after each, repeated for ≥ 1 s.
/// Prints ms/step and µs per active contact-step (time / Σ active over the timed steps).
fn inflated(
    group: &mut criterion::BenchmarkGroup<criterion::measurement::WallTime>,
    name: &str,
    n: usize,
    inflate: f64,
    threads: usize,
) {
    let fresh = || {
        let mut m = pack_model(n, inflate, threads);
        // initial strain of the inflated vertex contacts is only estimated (½N·d): velocity test only
        m.watchdog_energy_factor = f64::INFINITY;
        for _ in 0..INFLATED_WARM {
            m.step().unwrap();
        }
        m
    };
    let (mut el, mut cpu, mut steps, mut active, mut evals) = (0.0f64, 0.0f64, 0usize, 0usize, 0u64);
    let mut blocks = 0;
    while cpu < 2.0 || steps < 5 * INFLATED_TIMED {
        let mut m = fresh();
        blocks = m.bodies.len();
        let c0 = m.contact_steps;
        let cpu0 = cpu_time_s();
        let (e, a) = m.in_pool(|m| {
            let (mut e, mut a) = (0.0, 0);
            for _ in 0..INFLATED_TIMED {
                let t0 = Instant::now();
                m.step().unwrap();
                e += t0.elapsed().as_secs_f64();
                a += m.counts().active_linear;
            }
            (e, a)
        });
        el += e;
        active += a;
        cpu += cpu_time_s() - cpu0;
        evals += m.contact_steps - c0;
        steps += INFLATED_TIMED;
    }
    let per_step = cpu / steps as f64;
    eprintln!(
        "{name} inflate={inflate} threads={threads}: {blocks} blocks, steps {}..{} of fresh packs, {:.0} contact evaluations/step \
         ({:.0} active), {:.3} ms/step (CPU; {:.3} wall), {:.3} us per active contact-step, {:.3e} body-steps/s",
        INFLATED_WARM,
        INFLATED_WARM + INFLATED_TIMED,
        evals as f64 / steps as f64,
        active as f64 / steps as f64,
        1e3 * per_step,
        1e3 * el / steps as f64,
        1e6 * cpu / active.max(1) as f64,
        blocks as f64 / per_step
    );
    group.bench_function(format!("{INFLATED_TIMED}steps/threads={threads}"), |b| {
        b.iter_batched(
            fresh,
            |mut m| {
                for _ in 0..INFLATED_TIMED {
                    m.step().unwrap();
                }
                m
            },
            criterion::BatchSize::LargeInput,
        )
    });
}

/// CPU time of this process (all threads), s: on the shared machine wall time counts the other
/// load too; YADE's side (bench/sim/yade_pack.py) reports CPU time as well.
fn cpu_time_s() -> f64 {
    bbm_sim::run::process_cpu_s().unwrap_or(0.0)
}

criterion_group!(benches, bench);
criterion_main!(benches);
