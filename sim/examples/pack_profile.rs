//! Fixed-length run of the bench pack for instruction-count profiling (valgrind callgrind):
//! `cargo build --release -p bbm-sim --example pack_profile` then
//! `valgrind --tool=callgrind target/release/examples/pack_profile N INFLATE STEPS [TURN_RAD]`
//! (TURN_RAD: each tetrahedron turned about its centroid, `pack_scene::pack_model_turned`).
//! Prints the contact evaluations and active contacts so before/after runs can be compared,
//! and a hash of every body's pose, velocity and angular-momentum bits (a bit-identical change
//! prints the same hash).
//!
//! `pack_profile scene SCENE.json WARM STEPS`: the scene's first load stage (plate moved to
//! contact, then driven at its speed; one thread) for WARM steps, then `READY` on stdout and a
//! 3 s pause, then STEPS more steps. Under `valgrind --tool=callgrind --instr-atstart=no`, turn
//! the instrumentation on at `READY` (`callgrind_control -i on`): two runs with different STEPS
//! give the instructions per step of the phase after WARM (the fracturing proxy of
//! docs/bench/sim-narrow2.md).

#[path = "../benches/common/pack_scene.rs"]
mod pack_scene;

use bbm_sim::model::Model;
use std::io::Write;

/// FNV-1a over the bits of every body's state.
fn state_hash(m: &Model) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for b in &m.bodies {
        let q = b.pose.rotation.coords;
        let t = b.pose.translation.vector;
        for x in t.iter().chain(q.iter()).chain(b.velocity.iter()).chain(b.ang_mom_body.iter()) {
            for byte in x.to_bits().to_le_bytes() {
                h = (h ^ byte as u64).wrapping_mul(0x100_0000_01b3);
            }
        }
    }
    h
}

fn scene_run(path: &str, warm: u64, steps: u64) {
    use bbm_contracts::scene::Stage;
    use bbm_sim::wall::{WallRole, WallShape};
    let p = std::path::Path::new(path);
    let scene = bbm_sim::setup::read_scene(p).expect("scene");
    let dir = p.parent().unwrap_or(std::path::Path::new("."));
    let mut m = bbm_sim::setup::build(&scene, dir, scene.timestep.dt_factor, 1).expect("build").model;
    let Some(Stage::Load { plate_speed_m_per_s, start_at_contact, .. }) = scene.stages.first() else {
        panic!("the scene's first stage must be a load stage");
    };
    let k = m.wall_index(WallRole::TopPlate).expect("top plate");
    let WallShape::Plane { normal: n, .. } = m.walls[k].shape else { panic!("top plate is a plane") };
    if *start_at_contact {
        let (gap, _) = m.wall_clearance(k);
        if gap.is_finite() && gap > 0.0 {
            m.translate_wall(k, n * gap);
        }
    }
    m.walls[k].velocity = n * *plate_speed_m_per_s;
    for _ in 0..warm {
        m.step().unwrap();
    }
    let c = m.counts();
    println!(
        "READY step {} contacts {} active {} intact {}",
        m.step,
        m.contacts.len(),
        c.active_linear,
        c.intact_bonds
    );
    std::io::stdout().flush().ok();
    std::thread::sleep(std::time::Duration::from_secs(3));
    let e0 = m.contact_steps;
    for _ in 0..steps {
        m.step().unwrap();
    }
    let c = m.counts();
    println!(
        "{} blocks, {} contacts, {} steps, {:.0} evaluations/step, {} active, {} intact, force {:.6e} N, state {:016x}",
        m.bodies.len(),
        m.contacts.len(),
        steps,
        (m.contact_steps - e0) as f64 / steps.max(1) as f64,
        c.active_linear,
        c.intact_bonds,
        m.wall_normal_force_n(k),
        state_hash(&m)
    );
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("scene") {
        let n =
            |i: usize| args.get(i).and_then(|s| s.parse::<u64>().ok()).expect("pack_profile scene SCENE WARM STEPS");
        scene_run(&args[2], n(3), n(4));
        return;
    }
    let arg = |i: usize, d: f64| args.get(i).and_then(|s| s.parse::<f64>().ok()).unwrap_or(d);
    let (n, inflate, steps) = (arg(1, 4.0) as usize, arg(2, 0.01), arg(3, 50.0) as u64);
    let turn = arg(4, 0.0);
    let mut m = if turn == 0.0 {
        pack_scene::pack_model(n, inflate, 1)
    } else {
        pack_scene::pack_model_turned(n, inflate, turn, 1)
    };
    m.watchdog_energy_factor = f64::INFINITY;
    let c0 = m.contact_steps;
    for _ in 0..steps {
        m.step().unwrap();
    }
    let c = m.counts();
    println!(
        "{} blocks, {} contacts, {} steps, {:.0} evaluations/step, {} active, kinetic {:.6e} J, strain {:.6e} J, state {:016x}",
        m.bodies.len(),
        m.contacts.len(),
        steps,
        (m.contact_steps - c0) as f64 / steps as f64,
        c.active_linear,
        m.energy.kinetic_j,
        m.energy.strain_j,
        state_hash(&m)
    );
}
