//! The engine's bond lanes (`bbm_sim::bond` module `soa`: the intact bonds' hot data kept in
//! lanes of four between steps) in lazy mode (`Model::lazy_contacts`: the contact records of
//! intact bonds written only by `Model::sync_contacts`) against the default eager mode, bit for
//! bit: two models of a bonded cube under the same random motions (bonds break, sweeps re-sort
//! the contact list, spins on both sides of the Taylor range); after each step the bodies,
//! energies and breaks are identical, and after each sync every contact record too. A stretch of
//! steps on the scalar path in the middle (`batch_bonds = false`) checks the hand-over from the
//! lanes to the records and back.

mod common;

use bbm_sim::model::Model;
use common::{build_model, state, tet_cube_scene, Rng};
use nalgebra::Vector3;

fn model(lob: bool, n: u32, lazy: bool) -> (Model, tempfile::TempDir) {
    let dir = tempfile::tempdir().unwrap();
    let (bf, scene) = tet_cube_scene(n, 5e7);
    let mut m = build_model(dir.path(), &bf, scene, 1);
    m.linear_on_bonded_faces = lob;
    m.lazy_contacts = lazy;
    // the random velocities below are no energy input the balance knows of
    m.watchdog_energy_factor = f64::INFINITY;
    (m, dir)
}

/// Everything but the contact records (what lazy mode must keep identical at every step).
fn bodies_and_books(m: &Model) -> String {
    format!("{:?}\n{:?}\n{:?}\n{}", m.bodies, m.energy, m.breaks, m.dt_s)
}

struct Outcome {
    breaks: usize,
    sweeps: u64,
    stale_seen: bool,
}

/// `drift_m_per_s`: scale of each body's persistent velocity (large: the blocks leave their
/// boxes' margins and the sweeps re-sort the list).
fn run(
    lob: bool,
    n: u32,
    seed: u64,
    drift_m_per_s: f64,
    sync_every: usize,
    scalar_steps: std::ops::Range<usize>,
) -> Outcome {
    let steps = 36;
    let (mut eager, _d1) = model(lob, n, false);
    let (mut lazy, _d2) = model(lob, n, true);
    assert_eq!(state(&eager), state(&lazy), "the models start alike");
    let sweeps0 = lazy.broadphase_rebuilds;
    let mut stale_seen = false;
    let mut r = Rng(seed);
    let drift: Vec<Vector3<f64>> = (0..eager.bodies.len()).map(|_| r.v(drift_m_per_s)).collect();
    for step in 0..steps {
        let dt = eager.dt_s;
        let spin = if step % 3 == 2 { 4e-3 } else { 2e-4 } / dt;
        for (i, d) in drift.iter().enumerate() {
            let v = eager.bodies[i].velocity + d + r.v(0.5);
            let w = if i % 5 == 0 { Vector3::zeros() } else { r.v(spin) };
            for m in [&mut eager, &mut lazy] {
                m.bodies[i].velocity = v;
                m.bodies[i].omega = w;
                m.batch_bonds = !scalar_steps.contains(&step);
            }
        }
        eager.step().expect("eager model steps");
        lazy.step().expect("lazy model steps");
        assert!(
            bodies_and_books(&eager) == bodies_and_books(&lazy),
            "step {step} (lob {lob}, seed {seed}): lazy bodies or energies differ"
        );
        if step % sync_every == sync_every - 1 {
            stale_seen |= state(&eager) != state(&lazy);
            lazy.sync_contacts();
            assert!(state(&eager) == state(&lazy), "step {step} (lob {lob}, seed {seed}): synced records differ");
        }
    }
    Outcome { breaks: lazy.breaks.len(), sweeps: lazy.broadphase_rebuilds - sweeps0, stale_seen }
}

#[test]
fn lazy_bond_lanes_give_the_eager_records_after_each_sync() {
    let mut breaks = 0;
    let mut sweeps = 0;
    let mut stale = false;
    let cases = [
        (true, 2, 1, 3.0, 1, 0..0),
        (false, 2, 2, 3.0, 3, 10..13),
        (true, 3, 3, 3.0, 4, 17..19),
        (true, 2, 4, 60.0, 2, 0..0),
    ];
    for (lob, n, seed, drift, sync_every, scalar) in cases {
        let o = run(lob, n, seed, drift, sync_every, scalar);
        eprintln!("lob {lob} n {n} seed {seed}: {} breaks, {} sweeps", o.breaks, o.sweeps);
        breaks += o.breaks;
        sweeps += o.sweeps;
        stale |= o.stale_seen;
    }
    // the motions must exercise the break lanes, a re-sorted contact list, and lazy records
    assert!(breaks > 0, "no bond broke: the comparison missed the break path");
    assert!(sweeps > 0, "no sweep: the comparison missed the records' relocation");
    assert!(stale, "the lazy records were never behind: lazy mode was not exercised");
}
