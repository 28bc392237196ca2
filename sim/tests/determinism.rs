//! Bit-identical results across thread counts on a model large enough to split the contact
//! evaluation and the per-body gather into several parallel chunks (the small cubes of
//! bond_engine.rs fit in one chunk).

mod common;

use bbm_sim::wall::WallRole;
use common::{build_model, tet_cube_scene};
use nalgebra::Vector3;

/// The run of [`history_with`] with every step handed to the pool on its own.
fn history(threads: usize) -> (Vec<u64>, usize) {
    history_with(threads, false)
}

/// 600 steps of a fast-loaded bonded cube: plate force, bond and linear strain energy and dt at
/// every step, then every pose, and the breaks; `in_pool`: the steps run inline inside one
/// [`bbm_sim::model::Model::in_pool`] call.
fn history_with(threads: usize, in_pool: bool) -> (Vec<u64>, usize) {
    let dir = tempfile::tempdir().unwrap();
    let (bf, scene) = tet_cube_scene(4, 5e7);
    let mut m = build_model(dir.path(), &bf, scene, threads);
    let top = m.wall_index(WallRole::TopPlate).unwrap();
    // fast enough to break bonds near the plate within the run (fragments split, pairs appended)
    m.walls[top].velocity = Vector3::new(0.0, 0.0, -100.0);
    let run = |m: &mut bbm_sim::model::Model| {
        let mut h = Vec::new();
        for _ in 0..600 {
            m.step().expect("stable");
            h.push(m.wall_normal_force_n(top).to_bits());
            h.push(m.energy.bond_strain_j.to_bits());
            h.push(m.energy.strain_j.to_bits());
            h.push(m.dt_s.to_bits());
        }
        h
    };
    let mut h = if in_pool { m.in_pool(run) } else { run(&mut m) };
    for b in &m.bodies {
        h.extend(b.pose.translation.vector.iter().map(|x| x.to_bits()));
        h.extend(b.pose.rotation.coords.iter().map(|x| x.to_bits()));
    }
    (h, m.breaks.len())
}

#[test]
fn multi_chunk_bonded_cube_is_bit_identical_on_one_and_two_threads() {
    let (one, breaks) = history(1);
    let (two, _) = history(2);
    assert!(one == two, "histories differ between 1 and 2 threads");
    assert!(breaks > 0, "the run should break bonds (exercises the fragment split path)");
}

#[test]
fn steps_inside_in_pool_give_the_bits_of_steps_handed_to_the_pool() {
    for threads in [1, 2] {
        let (each, _) = history_with(threads, false);
        let (inline, _) = history_with(threads, true);
        assert!(each == inline, "in_pool changed the history on {threads} thread(s)");
    }
}

/// Every body's force, torque and stiffness sums at every step of [`history_with`]'s run.
fn body_sums(threads: usize) -> Vec<u64> {
    let dir = tempfile::tempdir().unwrap();
    let (bf, scene) = tet_cube_scene(4, 5e7);
    let mut m = build_model(dir.path(), &bf, scene, threads);
    let top = m.wall_index(WallRole::TopPlate).unwrap();
    m.walls[top].velocity = Vector3::new(0.0, 0.0, -100.0);
    let mut h = Vec::new();
    for _ in 0..600 {
        m.step().expect("stable");
        for (i, b) in m.bodies.iter().enumerate() {
            let (ktr, krot) = m.stiffness_sums(i);
            for v in [b.force, b.torque, ktr, krot] {
                h.extend(v.iter().map(|x| x.to_bits()));
            }
        }
    }
    h
}

/// On one thread the contact sums are added chunk by chunk as the chunks finish, on two by the
/// per-body gather after all of them: each body's additions must come in the same order (its
/// contacts in contact order), every step, through breaks and the fragments' unbonded contacts.
#[test]
fn one_thread_chunk_sums_match_the_two_thread_gather_body_by_body() {
    let (one, two) = (body_sums(1), body_sums(2));
    assert_eq!(one.len(), two.len());
    let first = one.iter().zip(&two).position(|(a, b)| a != b);
    assert!(first.is_none(), "body sums differ first at value {first:?} (12 per body per step)");
}
