//! The wall pass with the reach masks of the integration pass (only the blocks a plate may touch
//! are visited, and a pair's `is_far` is read from its mask bit) gives the same bits as the
//! reference pass over every block: two tetrahedral cubes between plates, one with
//! `wall_reach_masks` off, stepped side by side under the same random motions (blocks pushed
//! into and pulled off both plates, spins), every contact record, body, energy, break,
//! block–wall state and wall force compared after each step.

mod common;

use bbm_sim::model::Model;
use common::{build_model, state, tet_cube_scene, Rng};
use nalgebra::Vector3;

fn model(masks: bool) -> (Model, tempfile::TempDir) {
    let dir = tempfile::tempdir().unwrap();
    let (bf, scene) = tet_cube_scene(2, 5e7);
    let mut m = build_model(dir.path(), &bf, scene, 1);
    m.wall_reach_masks = masks;
    m.watchdog_energy_factor = f64::INFINITY;
    (m, dir)
}

fn full_state(m: &Model) -> String {
    format!("{}\n{:?}\n{:?}", state(m), m.wall_states, m.wall_force)
}

#[test]
fn wall_pass_with_reach_masks_equals_the_full_pass() {
    let (mut fast, _d1) = model(true);
    let (mut full, _d2) = model(false);
    assert_eq!(full_state(&fast), full_state(&full), "the models start alike");
    let mut r = Rng(7);
    let mut touched = 0usize;
    for step in 0..60 {
        let dt = fast.dt_s;
        // push the blocks into the plates and pull them off again, 3 µm a step (sign flips every
        // 8 steps): blocks enter a plate's reach, touch it and leave its reach with a live pair
        let towards = if (step / 8) % 2 == 0 { 1.0 } else { -1.0 };
        let speed = 3e-6 / dt;
        for i in 0..fast.bodies.len() {
            let z = fast.bodies[i].position().z;
            let out = if z < 50e-6 { -1.0 } else { 1.0 };
            let v = Vector3::new(0.0, 0.0, speed * towards * out) + r.v(0.1 * speed);
            let w = if i % 4 == 0 { Vector3::zeros() } else { r.v(1e-3 / dt) };
            for m in [&mut fast, &mut full] {
                m.bodies[i].velocity = v;
                m.bodies[i].omega = w;
            }
        }
        fast.step().expect("step with reach masks");
        full.step().expect("reference step");
        touched = touched.max(fast.counts().wall_active);
        assert!(full_state(&fast) == full_state(&full), "step {step}: the wall passes differ");
    }
    // the motions must bring blocks into contact with the plates
    assert!(touched > 0, "no block touched a plate: the comparison missed the wall contacts");
}
