//! Fixed-length run of the bench pack for instruction-count profiling (valgrind callgrind):
//! `cargo build --release -p bbm-sim --example pack_profile` then
//! `valgrind --tool=callgrind target/release/examples/pack_profile N INFLATE STEPS [TURN_RAD]`
//! (TURN_RAD: each tetrahedron turned about its centroid, `pack_scene::pack_model_turned`).
//! Prints the contact evaluations and active contacts so before/after runs can be compared,
//! and a hash of every body's pose, velocity and angular momentum bits (a bit-identical change
//! prints the same hash).

#[path = "../benches/common/pack_scene.rs"]
mod pack_scene;

fn main() {
    let args: Vec<String> = std::env::args().collect();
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
    // FNV-1a over the bits of every body's state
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
    println!(
        "{} blocks, {} steps, {:.0} evaluations/step, {} active, kinetic {:.6e} J, strain {:.6e} J, state {h:016x}",
        m.bodies.len(),
        steps,
        (m.contact_steps - c0) as f64 / steps as f64,
        c.active_linear,
        m.energy.kinetic_j,
        m.energy.strain_j
    );
}
