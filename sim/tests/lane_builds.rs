//! The two builds of the lane kernels (the batched bonds and the free-body kick–drift: AVX2 / AVX,
//! and AVX-512 where the CPU has it: the bonds two groups at a time as eight lanes, the last odd
//! group of a chunk alone, on AVX-512VL) give the same bits: two models of a bonded cube stepped
//! side by side under the same random motions (bonds stretch, shear, bend and break; spins on
//! both sides of the 1e-3 rad Taylor range), one with the AVX-512VL builds allowed and one
//! without, every contact record, body, energy and break compared after each step. On a CPU
//! without AVX-512VL both models take the same build and the test checks determinism only.

mod common;

use bbm_sim::bond::allow_evex_builds;
use bbm_sim::model::Model;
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

fn run(lob: bool, seed: u64, steps: usize) -> usize {
    let (mut wide, _d1) = model(lob);
    let (mut narrow, _d2) = model(lob);
    assert_eq!(state(&wide), state(&narrow), "the models start alike");
    let mut r = Rng(seed);
    let drift: Vec<Vector3<f64>> = (0..wide.bodies.len()).map(|_| r.v(3.0)).collect();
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
        allow_evex_builds(true);
        wide.step().expect("AVX-512VL builds step");
        allow_evex_builds(false);
        let stepped = narrow.step();
        allow_evex_builds(true);
        stepped.expect("AVX2 builds step");
        assert!(state(&wide) == state(&narrow), "step {step} (lob {lob}, seed {seed}): the builds differ");
    }
    wide.breaks.len()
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
