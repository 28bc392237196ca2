//! The two builds of the lane kernels (the batched bonds and the free-body kick–drift: AVX2 / AVX,
//! and AVX-512 where the CPU has it: the bonds two groups at a time as eight lanes, the last odd
//! group of a chunk alone, on AVX-512VL; the kick–drift eight bodies at a time) give the same
//! bits, and so do the plate lanes and the scalar plate contacts: two models of a bonded cube stepped
//! side by side under the same random motions (bonds stretch, shear, bend and break; spins on
//! both sides of the 1e-3 rad Taylor range), one with the AVX-512VL builds allowed and one
//! without, every contact record, body, energy and break compared after each step. On a CPU
//! without AVX-512VL both models take the same build and the test checks determinism only.

mod common;

use bbm_sim::bond::allow_evex_builds;
use bbm_sim::model::Model;
use bbm_sim::plate::allow_plate_lanes;
use bbm_sim::wall::WallRole;
use common::{build_model, state, tet_cube_scene, Rng};
use nalgebra::Vector3;

fn model(lob: bool) -> (Model, tempfile::TempDir) {
    let dir = tempfile::tempdir().unwrap();
    let (bf, scene) = tet_cube_scene(2, 5e7);
    let mut m = build_model(dir.path(), &bf, scene, 1);
    m.linear_on_bonded_faces = lob;
    // the random velocities below are no energy input the balance knows of
    m.watchdog_energy_factor = f64::INFINITY;
    (m, dir)
}

/// Steps two models side by side under the same random motions, `allow(true)` before the first's
/// step and `allow(false)` before the second's, and compares them after each step; returns the
/// breaks and the largest plate force seen.
fn run_with(lob: bool, seed: u64, steps: usize, allow: fn(bool)) -> (usize, f64) {
    let (mut wide, _d1) = model(lob);
    let (mut narrow, _d2) = model(lob);
    assert_eq!(state(&wide), state(&narrow), "the models start alike");
    let mut r = Rng(seed);
    let drift: Vec<Vector3<f64>> = (0..wide.bodies.len()).map(|_| r.v(3.0)).collect();
    let mut plate_force = 0.0f64;
    for step in 0..steps {
        let dt = wide.dt_s;
        let spin = if step % 3 == 2 { 4e-3 } else { 2e-4 } / dt;
        for (i, d) in drift.iter().enumerate() {
            let v = wide.bodies[i].velocity + d + r.v(0.5);
            let w = if i % 5 == 0 { Vector3::zeros() } else { r.v(spin) };
            for m in [&mut wide, &mut narrow] {
                m.bodies[i].velocity = v;
                m.bodies[i].omega = w;
            }
        }
        allow(true);
        wide.step().expect("the first build steps");
        allow(false);
        let stepped = narrow.step();
        allow(true);
        stepped.expect("the second build steps");
        assert!(state(&wide) == state(&narrow), "step {step} (lob {lob}, seed {seed}): the builds differ");
        for role in [WallRole::BottomPlate, WallRole::TopPlate] {
            let k = wide.wall_index(role).expect("the cube scene has both plates");
            plate_force = plate_force.max(wide.wall_normal_force_n(k).abs());
        }
    }
    (wide.breaks.len(), plate_force)
}

fn run(lob: bool, seed: u64, steps: usize) -> usize {
    run_with(lob, seed, steps, allow_evex_builds).0
}

#[test]
fn avx512vl_and_avx2_lane_kernels_give_the_same_bits() {
    let mut breaks = 0;
    for (lob, seed) in [(true, 1), (false, 2), (true, 3)] {
        breaks += run(lob, seed, 40);
    }
    // the motions must exercise the break lanes too
    assert!(breaks > 0, "no bond broke: the comparison missed the break lanes");
}

/// The plate lanes (tetrahedra's plate contacts four at a time) give the scalar path's bits in the
/// whole model: the same stepping with the lanes allowed and not.
#[test]
fn plate_lanes_and_scalar_plate_contacts_give_the_same_bits() {
    let mut force = 0.0f64;
    for (lob, seed) in [(true, 4), (false, 5)] {
        force = force.max(run_with(lob, seed, 40, allow_plate_lanes).1);
    }
    // the motions must press blocks into the plates
    assert!(force > 0.0, "no plate contact: the comparison missed the plate lanes");
}
