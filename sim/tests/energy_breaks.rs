//! Energy balance of a bonded tetrahedral cube crushed past its first breaks up to its peak load.

mod common;

use bbm_sim::model::EnergyBooks;
use bbm_sim::wall::WallRole;
use common::{build_model, tet_cube_scene};
use nalgebra::Vector3;

struct Run {
    worst_to_peak: f64,
    work_at_peak: f64,
    breaks_at_peak: usize,
    peak_n: f64,
    steps_to_peak: u64,
    residual_at_peak_j: f64,
}

fn crush(n: u32, linear_on_bonded_faces: bool, speed: f64, verbose: bool) -> Run {
    let dir = tempfile::tempdir().unwrap();
    let (bf, mut scene) = tet_cube_scene(n, 0.0);
    scene["materials"]["wall"] = serde_json::json!({"modulus_pa": 70e9});
    scene["materials"]["linear"] = serde_json::json!({"active_on_bonded_faces": linear_on_bonded_faces});
    scene["damping"] = serde_json::json!({"kind": "local", "coefficient": 0.7});
    scene["density_scaling"] = serde_json::json!(1e4);
    let mut m = build_model(dir.path(), &bf, scene, 1);
    let top = m.wall_index(WallRole::TopPlate).unwrap();
    m.walls[top].velocity = Vector3::new(0.0, 0.0, -speed);
    let mut r = Run {
        worst_to_peak: 0.0,
        work_at_peak: 0.0,
        breaks_at_peak: 0,
        peak_n: 0.0,
        steps_to_peak: 0,
        residual_at_peak_j: 0.0,
    };
    let mut worst = 0.0_f64;
    let mut last_breaks = 0;
    for _ in 0..400_000 {
        let before = m.energy;
        m.step().expect("stable");
        let f = m.wall_normal_force_n(top);
        let err = m.energy.input_j() - m.energy.accounted_j();
        if verbose && m.breaks.len() != last_breaks {
            let e = &m.energy;
            let d_err = err - (before.input_j() - before.accounted_j());
            eprintln!(
                "step {} breaks {} F {:.3} N err {:.3e} (+{:.3e}) work {:.3e} strain {:.3e} bond {:.3e} broken {:.3e} kin {:.3e} damp {:.3e} slip {:.3e} resid {:.3e}",
                m.step, m.breaks.len(), f, err, d_err, e.boundary_work_j, e.strain_j, e.bond_strain_j, e.broken_bond_j, e.kinetic_j, e.damping_j, e.slip_j, e.contact_residual_j
            );
            last_breaks = m.breaks.len();
        }
        worst = worst.max(err.abs());
        if f > r.peak_n {
            r = Run {
                worst_to_peak: worst,
                work_at_peak: m.energy.boundary_work_j,
                breaks_at_peak: m.breaks.len(),
                peak_n: f,
                steps_to_peak: m.step,
                residual_at_peak_j: m.energy.contact_residual_j,
            };
        }
        if !m.breaks.is_empty() && f < 0.7 * r.peak_n {
            break;
        }
    }
    r
}

/// Regression (issue 7: "the balance closes within 1 % up to the peak load"): a 2×2×2 cube of
/// 48 bonded Kuhn tetrahedra crushed between modulus-based plates, past its first breaks up to
/// its peak, with the linear part on bonded faces off (default) and on. Before the fixes the
/// worst imbalance up to the peak was 3.2 % / 0.2 % (0.1 m/s) and 6.0 % / 1.5 % (2 m/s): the
/// strain energy lagged the kinetic energy and boundary work by half a step, and with the
/// linear part off a broken compressed bond's contact started with ½ N d nobody paid for.
#[test]
fn bonded_cube_crushed_past_first_breaks_balances_energy_to_peak() {
    for (speed, min_breaks) in [(0.1, 2), (2.0, 10)] {
        for on in [false, true] {
            let r = crush(2, on, speed, false);
            assert!(
                r.breaks_at_peak >= min_breaks,
                "{speed} m/s, on={on}: only {} breaks by the peak",
                r.breaks_at_peak
            );
            assert!(r.peak_n > 0.0 && r.steps_to_peak > 10);
            assert!(
                r.worst_to_peak <= 0.01 * r.work_at_peak,
                "{speed} m/s, linear on bonded faces {on}: imbalance {:.3e} J up to the peak = {:.2} % of the work {:.3e} J",
                r.worst_to_peak,
                100.0 * r.worst_to_peak / r.work_at_peak,
                r.work_at_peak
            );
        }
    }
}

/// `N=3 V=0.5 VERBOSE=1 cargo test --release --test energy_breaks -- --ignored --nocapture`:
/// the balance at every break for both settings.
#[test]
#[ignore]
fn explore() {
    let n: u32 = std::env::var("N").ok().and_then(|v| v.parse().ok()).unwrap_or(2);
    let v: f64 = std::env::var("V").ok().and_then(|v| v.parse().ok()).unwrap_or(2.0);
    for on in [false, true] {
        let r = crush(n, on, v, std::env::var("VERBOSE").is_ok());
        eprintln!(
            "on={on}: steps {} peak {:.2} N, breaks at peak {}, worst err to peak {:.3e} J = {:.3}% of work {:.3e}, residual {:.3e} J",
            r.steps_to_peak,
            r.peak_n,
            r.breaks_at_peak,
            r.worst_to_peak,
            100.0 * r.worst_to_peak / r.work_at_peak,
            r.work_at_peak,
            r.residual_at_peak_j
        );
    }
}
