//! Per-body density scaling (scene key `body_dt_floor_fraction`, docs/sim.md "Per-body density
//! scaling"): the blocks whose a-priori critical step is below the floor get exactly the floor,
//! the others are untouched, gravity keeps the true weight, the energy balance still closes,
//! results stay deterministic, and off is off.

mod common;

use bbm_sim::model::{EnergyBooks, Model};
use bbm_sim::setup::{a_priori_critical_steps, a_priori_stiffness_sums, build, read_scene, Built};
use bbm_sim::wall::WallRole;
use common::*;
use nalgebra::Vector3;
use serde_json::json;

const G: f64 = 9.81;

fn built(dir: &std::path::Path, blocks: &bbm_contracts::blocks::BlocksFile, scene: serde_json::Value) -> Built {
    built_threads(dir, blocks, scene, 1)
}

fn built_threads(
    dir: &std::path::Path,
    blocks: &bbm_contracts::blocks::BlocksFile,
    scene: serde_json::Value,
    threads: usize,
) -> Built {
    let p = write_case(dir, blocks, scene);
    let sc = read_scene(&p).unwrap();
    build(&sc, dir, sc.timestep.dt_factor, threads).unwrap()
}

/// A 3×3×3 bonded tetrahedral cube stretched along z layer by layer (levels 0, 50, 100, 150 µm
/// moved to 0, 66.7, 166.7, 300 µm), no walls, no gravity: blocks of different sizes and bond
/// counts, whose critical steps spread on both sides of the median.
fn free_cube(
    floor: Option<f64>,
    linear_on_bonded_faces: bool,
) -> (bbm_contracts::blocks::BlocksFile, serde_json::Value) {
    let (mut bf, mut scene) = tet_cube_scene(3, 1e6);
    for b in &mut bf.blocks {
        for v in &mut b.vertices {
            v[2] *= 1.0 + v[2] / 150.0;
        }
    }
    bf.shared_faces = tet_shared_faces(&bf.blocks);
    scene["walls"] = json!({});
    scene["materials"]["linear"] = json!({"active_on_bonded_faces": linear_on_bonded_faces});
    scene["density_scaling"] = json!(10.0);
    if let Some(f) = floor {
        scene["body_dt_floor_fraction"] = json!(f);
    }
    (bf, scene)
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs())
}

#[test]
fn a_priori_bond_sums_are_the_models_first_gather() {
    // at rest no bonded face is compressed (no linear part yet) and nothing else touches: the
    // a-priori sums without the linear part or walls are the model's own time-step sums
    let dir = tempfile::tempdir().unwrap();
    let (bf, scene) = free_cube(None, true);
    let m = built(dir.path(), &bf, scene).model;
    let k = a_priori_stiffness_sums(&m, false, false);
    for (i, (ktr, krot)) in k.iter().enumerate() {
        let (mt, mr) = m.stiffness_sums(i);
        for a in 0..3 {
            assert!(mt[a] > 0.0 && rel(ktr[a], mt[a]) < 1e-12, "body {i} axis {a}: {} vs {}", ktr[a], mt[a]);
            assert!(mr[a] > 0.0 && rel(krot[a], mr[a]) < 1e-12, "body {i} axis {a}: {} vs {}", krot[a], mr[a]);
        }
    }
    // the linear part in parallel only adds stiffness
    let kl = a_priori_stiffness_sums(&m, true, false);
    assert!(kl.iter().zip(&k).all(|(a, b)| a.0.max() > b.0.max() && a.1.max() > b.1.max()));
}

#[test]
fn scaled_bodies_reach_exactly_the_floor_and_the_others_are_untouched() {
    let dir = tempfile::tempdir().unwrap();
    let (bf, scene) = free_cube(None, false);
    let plain = built(dir.path(), &bf, scene).model;
    let before = a_priori_critical_steps(&plain);
    let dir2 = tempfile::tempdir().unwrap();
    let (bf, scene) = free_cube(Some(1.0), false);
    let b = built(dir2.path(), &bf, scene);
    let r = b.body_scaling.clone().expect("the summary of the scaling");
    let mut m = b.model;
    let after = a_priori_critical_steps(&m);
    assert_eq!(r.free_bodies, m.bodies.len());
    assert!(r.bodies_scaled > 0 && r.bodies_scaled < m.bodies.len(), "{} scaled", r.bodies_scaled);
    let (mut n_scaled, mut n_untouched) = (0, 0);
    for (i, ((p, s), (x, y))) in plain.bodies.iter().zip(&m.bodies).zip(before.iter().zip(&after)).enumerate() {
        // the true mass is never touched
        assert_eq!(p.mass_kg.to_bits(), s.mass_kg.to_bits());
        for (dt0, dt1, changed) in [
            (x.translation_s, y.translation_s, p.inertial_mass_kg != s.inertial_mass_kg),
            (x.rotation_s, y.rotation_s, p.inertia != s.inertia),
        ] {
            if dt0 < r.floor_dt_s {
                assert!(changed, "body {i} below the floor was not scaled");
                assert!(rel(dt1, r.floor_dt_s) < 1e-12, "body {i}: {dt1} s, floor {} s", r.floor_dt_s);
                n_scaled += 1;
            } else {
                assert!(!changed, "body {i} above the floor was scaled");
                assert_eq!(dt0.to_bits(), dt1.to_bits());
                n_untouched += 1;
            }
        }
        if p.inertia == s.inertia {
            assert_eq!(p.inv_inertia, s.inv_inertia);
        } else {
            assert!((s.inertia.component_mul(&s.inv_inertia) - Vector3::repeat(1.0)).norm() < 1e-14);
        }
    }
    assert!(n_scaled > 0 && n_untouched > 0);
    assert_eq!(r.bodies_mass_scaled + r.bodies_inertia_scaled, n_scaled);
    // the floor is the median's: about half the modes were below it
    let mut mins: Vec<f64> = before.iter().map(|s| s.min_s()).collect();
    mins.sort_by(f64::total_cmp);
    assert_eq!(r.median_dt_critical_s, mins[mins.len() / 2]);
    assert!(r.dt_gain > 1.0 && rel(r.dt_critical_after_s, r.floor_dt_s) < 1e-12);
    // the model's own estimate, with the new masses, is the floor: nothing is compressed here, so
    // the a-priori sums are the gathered ones
    m.step().unwrap();
    assert!(rel(m.dt_critical_s, r.floor_dt_s) < 1e-9, "model {} s, floor {} s", m.dt_critical_s, r.floor_dt_s);
    let mut p = plain;
    p.step().unwrap();
    assert!(m.dt_critical_s > 1.2 * p.dt_critical_s, "{} vs {}", m.dt_critical_s, p.dt_critical_s);
}

/// Top-plate force, bond and strain energy and dt of a short crush, bit for bit.
fn crush(floor: Option<f64>, threads: usize, steps: usize) -> (Vec<u64>, Model) {
    let dir = tempfile::tempdir().unwrap();
    let (bf, mut scene) = tet_cube_scene(3, 5e7);
    scene["damping"] = json!({"kind": "local", "coefficient": 0.7});
    if let Some(f) = floor {
        scene["body_dt_floor_fraction"] = json!(f);
    }
    let mut m = built_threads(dir.path(), &bf, scene, threads).model;
    let top = m.wall_index(WallRole::TopPlate).unwrap();
    m.walls[top].velocity = Vector3::new(0.0, 0.0, -20.0);
    let mut h = Vec::new();
    for _ in 0..steps {
        m.step().expect("stable");
        h.push(m.wall_normal_force_n(top).to_bits());
        h.push(m.energy.bond_strain_j.to_bits());
        h.push(m.energy.strain_j.to_bits());
        h.push(m.dt_s.to_bits());
    }
    for b in &m.bodies {
        h.extend(b.pose.translation.vector.iter().map(|x| x.to_bits()));
        h.extend(b.pose.rotation.coords.iter().map(|x| x.to_bits()));
    }
    (h, m)
}

#[test]
fn a_floor_that_scales_nothing_is_bit_identical_to_off() {
    // the option's code path runs (estimate, summary) but no block is below 1e-6 × the median:
    // the model, and so the whole history, is today's
    let dir = tempfile::tempdir().unwrap();
    let (bf, mut scene) = tet_cube_scene(3, 5e7);
    scene["body_dt_floor_fraction"] = json!(1e-6);
    let r = built(dir.path(), &bf, scene).body_scaling.unwrap();
    assert_eq!(r.bodies_scaled, 0);
    assert_eq!(r.dt_gain, 1.0);
    let (off, _) = crush(None, 1, 300);
    let (tiny, _) = crush(Some(1e-6), 1, 300);
    assert!(off == tiny, "a floor that scales nothing changed the history");
    let (on, _) = crush(Some(1.0), 1, 300);
    assert!(off != on, "the floor had no effect");
}

#[test]
fn scaled_crush_is_deterministic_and_thread_count_independent() {
    let (a, m) = crush(Some(0.75), 1, 300);
    let (b, _) = crush(Some(0.75), 1, 300);
    let (c, _) = crush(Some(0.75), 2, 300);
    assert!(a == b, "two runs differ");
    assert!(a == c, "1 and 2 threads differ");
    assert!(m.energy.boundary_work_j > 0.0);
}

#[test]
fn energy_balance_still_closes_with_scaled_bodies() {
    for floor in [None, Some(1.0)] {
        let (_, m) = crush(floor, 1, 1500);
        let e = m.energy;
        assert!(e.boundary_work_j > 0.0 && e.bond_strain_j > 0.0);
        assert!(e.balance_error() < 1e-2, "floor {floor:?}: balance error {}", e.balance_error());
    }
}

#[test]
fn settled_stack_plate_force_is_the_true_weight() {
    // three boxes of different heights on a plate: the thin middle one has the smallest step
    let gap = 1e-3; // mm
    let heights = [1.0, 0.05, 2.0];
    let mut z = gap;
    let mut blocks = Vec::new();
    for (k, h) in heights.iter().enumerate() {
        blocks.push(box_block(k as u32, k as u32, [0.0, 0.0, z], [1.0, 1.0, z + h]));
        z += h + gap;
    }
    let blocks = blocks_file(blocks, "mm", vec![]);
    let scene = json!({"materials": {"density_kg_per_m3": 2650.0, "linear": {"modulus_pa": 1e8},
                                     "wall": {"normal_stiffness_n_per_m": 1e5}},
                       "walls": {"bottom_plate": {"point_m": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0]}},
                       "body_dt_floor_fraction": 1.0,
                       "stages": [{"kind": "settle", "max_steps": 1}]});
    let dir = tempfile::tempdir().unwrap();
    let b = built(dir.path(), &blocks, scene);
    let r = b.body_scaling.unwrap();
    assert!(r.bodies_scaled >= 1 && r.largest_mass_factor.max(r.largest_inertia_factor) > 1.0);
    let mut m = b.model;
    // the thin box is translation-limited: its inertial mass was raised
    assert!(m.bodies[1].inertial_mass_kg > 2.0 * m.bodies[1].mass_kg, "{:?}", m.bodies[1]);
    let weight: f64 = m.bodies.iter().map(|b| b.mass_kg * G).sum();
    let true_weight = 2650.0 * 1e-9 * heights.iter().sum::<f64>() * G;
    assert!(rel(weight, true_weight) < 1e-12, "mass_kg is the true mass");
    let mut settled = false;
    for i in 0..60_000 {
        m.step().unwrap();
        if i > 500 && i % 50 == 0 && m.unbalanced_force_ratio() < 1e-6 {
            settled = true;
            break;
        }
    }
    assert!(settled, "did not settle: ratio {}", m.unbalanced_force_ratio());
    let k = m.wall_index(WallRole::BottomPlate).unwrap();
    let f = m.wall_normal_force_n(k);
    assert!((f - weight).abs() < 0.005 * weight, "plate force {f} N, weight {weight} N");
    assert!(m.energy.balance_error() < 1e-2, "balance {}", m.energy.balance_error());
}

#[test]
fn a_floor_fraction_outside_0_1_is_refused_with_its_key() {
    for bad in [0.0, -0.5, 1.5] {
        let dir = tempfile::tempdir().unwrap();
        let (bf, mut scene) = tet_cube_scene(1, 1e6);
        scene["body_dt_floor_fraction"] = json!(bad);
        let p = write_case(dir.path(), &bf, scene);
        let sc = read_scene(&p).unwrap();
        let msg = match build(&sc, dir.path(), 0.8, 1) {
            Ok(_) => panic!("{bad} accepted"),
            Err(e) => e.to_string(),
        };
        assert!(msg.contains("body_dt_floor_fraction"), "{bad}: {msg}");
    }
}

#[test]
fn no_free_block_scales_nothing_and_reports_finite_figures() {
    // every block fixed: no step to set; the summary must still be valid JSON numbers
    let dir = tempfile::tempdir().unwrap();
    let (bf, mut scene) = tet_cube_scene(1, 1e6);
    scene["fixity"] = json!([{"region": {"kind": "box", "min_m": [-1.0, -1.0, -1.0], "max_m": [1.0, 1.0, 1.0]}}]);
    scene["body_dt_floor_fraction"] = json!(1.0);
    let b = built(dir.path(), &bf, scene);
    let r = b.body_scaling.unwrap();
    assert_eq!((r.free_bodies, r.bodies_scaled), (0, 0));
    assert_eq!(r.dt_gain, 1.0);
    let text = serde_json::to_string(&r).unwrap();
    let back: bbm_contracts::summary::BodyDensityScaling = serde_json::from_str(&text).unwrap();
    assert_eq!(back, r);
    assert!(b.model.bodies.iter().all(|x| x.inertial_mass_kg == x.mass_kg));
}
