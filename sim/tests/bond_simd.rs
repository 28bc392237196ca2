//! The batched bonded step (four intact bonds at a time, AVX2 where the CPU has it:
//! `bbm_sim::bond` module `simd`) against the scalar path (`Model::batch_bonds = false`), bit for
//! bit: every contact record, body and energy after each step of random motions (breaks, lanes
//! with and without tilt, twirl and slip, mean spins on both sides of the Taylor range), and the
//! history of a fracturing run on one and two threads, with and without the linear part on
//! bonded faces.

mod common;

use bbm_sim::model::Model;
use bbm_sim::wall::WallRole;
use common::{build_model, state, tet_cube_scene, Rng};
use nalgebra::Vector3;

fn model(lob: bool, batch: bool, threads: usize) -> (Model, tempfile::TempDir) {
    let dir = tempfile::tempdir().unwrap();
    let (bf, scene) = tet_cube_scene(2, 5e7);
    let mut m = build_model(dir.path(), &bf, scene, threads);
    m.linear_on_bonded_faces = lob;
    m.batch_bonds = batch;
    // the random velocities below are no energy input the balance knows of
    m.watchdog_energy_factor = f64::INFINITY;
    (m, dir)
}

/// Random motions each step, the same for both models: a persistent velocity per body (bonds
/// stretch, shear, bend and break), random angular velocities whose mean spin per step is
/// below 1e-3 rad in some steps and reaches past it in others (the library `sin_cos` lanes).
fn random_motion_run(lob: bool, seed: u64, steps: usize) -> usize {
    let (mut s, _d1) = model(lob, false, 1);
    let (mut b, _d2) = model(lob, true, 1);
    assert_eq!(state(&s), state(&b), "the models start alike");
    let mut r = Rng(seed);
    let drift: Vec<Vector3<f64>> = (0..s.bodies.len()).map(|_| r.v(3.0)).collect();
    for step in 0..steps {
        let dt = s.dt_s;
        let spin = if step % 3 == 2 { 4e-3 } else { 2e-4 } / dt;
        for (i, d) in drift.iter().enumerate() {
            let v = s.bodies[i].velocity + d + r.v(0.5);
            let w = if i % 5 == 0 { Vector3::zeros() } else { r.v(spin) };
            for m in [&mut s, &mut b] {
                m.bodies[i].velocity = v;
                m.bodies[i].omega = w;
            }
        }
        s.step().expect("scalar path steps");
        b.step().expect("batched path steps");
        assert!(state(&s) == state(&b), "step {step} (lob {lob}, seed {seed}): batched state differs from scalar");
    }
    s.breaks.len()
}

#[test]
fn batched_bond_step_matches_the_scalar_path_under_random_motion() {
    let mut breaks = 0;
    for (lob, seed) in [(true, 1), (false, 2), (true, 3)] {
        breaks += random_motion_run(lob, seed, 40);
    }
    assert!(breaks > 0, "the random motions should break bonds");
}

fn history(threads: usize, batch: bool, lob: bool) -> (Vec<u64>, usize) {
    let dir = tempfile::tempdir().unwrap();
    let (bf, scene) = tet_cube_scene(4, 5e7);
    let mut m = build_model(dir.path(), &bf, scene, threads);
    m.batch_bonds = batch;
    m.linear_on_bonded_faces = lob;
    let top = m.wall_index(WallRole::TopPlate).unwrap();
    // fast enough to break bonds near the plate within the run (as determinism.rs)
    m.walls[top].velocity = Vector3::new(0.0, 0.0, -100.0);
    let mut h = Vec::new();
    for _ in 0..400 {
        m.step().expect("stable");
        h.push(m.wall_normal_force_n(top).to_bits());
        h.push(m.energy.bond_strain_j.to_bits());
        h.push(m.energy.strain_j.to_bits());
        h.push(m.energy.slip_j.to_bits());
        h.push(m.energy.contact_residual_j.to_bits());
        h.push(m.dt_s.to_bits());
    }
    for b in &m.bodies {
        h.extend(b.pose.translation.vector.iter().map(|x| x.to_bits()));
        h.extend(b.pose.rotation.coords.iter().map(|x| x.to_bits()));
        h.extend(b.velocity.iter().chain(b.omega.iter()).map(|x| x.to_bits()));
    }
    for br in &m.breaks {
        h.push(br.time_s.to_bits());
        h.push(br.released_energy_j.to_bits());
        h.extend(br.point.coords.iter().map(|x| x.to_bits()));
    }
    (h, m.breaks.len())
}

#[test]
fn batched_bond_step_gives_the_scalar_history_on_a_fracturing_run() {
    for lob in [true, false] {
        let (scalar, breaks) = history(1, false, lob);
        assert!(breaks > 0, "the run should break bonds (lob {lob})");
        for threads in [1, 2] {
            let (batched, nb) = history(threads, true, lob);
            assert_eq!(nb, breaks, "break count differs (threads {threads}, lob {lob})");
            assert!(batched == scalar, "history differs from the scalar path (threads {threads}, lob {lob})");
        }
    }
}
