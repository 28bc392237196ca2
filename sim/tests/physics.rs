//! Physics tests with analytic answers (issue 6): free fall, bouncing on a plate, free
//! asymmetric rotation, stack settling, incline slip, face-to-face pressing.

mod common;
use bbm_sim::model::EnergyBooks;
use common::*;
use nalgebra::Vector3;
use serde_json::json;

const G: f64 = 9.81;
const RHO: f64 = 2650.0;

#[test]
fn free_fall_is_exact() {
    let dir = tempfile::tempdir().unwrap();
    let blocks = blocks_file(vec![box_block(0, 0, [0.0, 0.0, 10.0], [1.0, 1.0, 11.0])], "mm", vec![]);
    let scene = json!({"materials": {"density_kg_per_m3": RHO}, "damping": {"kind": "none"},
                       "timestep": {"fixed_dt_s": 1e-5}, "stages": [{"kind": "settle", "max_steps": 1}]});
    let mut m = build_model(dir.path(), &blocks, scene, 1);
    let z0 = m.bodies[0].position().z;
    for _ in 0..1000 {
        m.step().unwrap();
    }
    let t = m.time_s;
    let z = m.bodies[0].position().z;
    assert!((t - 0.01).abs() < 1e-15);
    assert!((z - (z0 - 0.5 * G * t * t)).abs() < 1e-12, "z {z} want {}", z0 - 0.5 * G * t * t);
    // energy: kinetic (mid-step) equals the work of gravity
    assert!((m.energy.kinetic_j - m.energy.body_work_j).abs() < 1e-9 * m.energy.body_work_j);
}

#[test]
fn bouncing_block_contact_time_and_energy() {
    let dir = tempfile::tempdir().unwrap();
    let h0 = 0.01; // mm above the plate
    let blocks = blocks_file(vec![box_block(0, 0, [0.0, 0.0, h0], [1.0, 1.0, 1.0 + h0])], "mm", vec![]);
    let kn = 1e4;
    let dt = 2e-7;
    let scene = json!({"materials": {"density_kg_per_m3": RHO, "wall": {"normal_stiffness_n_per_m": kn, "plate_friction": 0.0}},
                       "damping": {"kind": "none"}, "timestep": {"fixed_dt_s": dt},
                       "walls": {"bottom_plate": {"point_m": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0]}},
                       "stages": [{"kind": "settle", "max_steps": 1}]});
    let mut m = build_model(dir.path(), &blocks, scene, 1);
    let mass = m.bodies[0].mass_kg;
    let (mut in_contact, mut contact_steps, mut bounced) = (false, 0u64, false);
    let mut ke_max: f64 = 0.0;
    let mut max_err: f64 = 0.0;
    for _ in 0..40_000 {
        m.step().unwrap();
        let c = m.counts().wall_active > 0;
        ke_max = ke_max.max(m.energy.kinetic_j);
        if c {
            contact_steps += 1;
            in_contact = true;
        } else {
            if in_contact {
                bounced = true;
            }
            in_contact = false;
            // out of contact the books are exact: kinetic energy = work of gravity
            max_err = max_err.max((m.energy.kinetic_j - m.energy.body_work_j).abs());
        }
        if bounced && m.bodies[0].velocity.z < 0.0 {
            break; // top of the rebound
        }
    }
    assert!(bounced);
    let omega = (kn / mass).sqrt();
    let v = (2.0 * G * h0 * 1e-3).sqrt();
    let delta = mass * G / kn;
    let amp = (delta * delta + (v / omega).powi(2)).sqrt();
    let t_contact = (std::f64::consts::PI + 2.0 * (delta / amp).asin()) / omega;
    let measured = contact_steps as f64 * dt;
    assert!((measured - t_contact).abs() < 0.01 * t_contact, "contact {measured} s, analytic {t_contact} s");
    assert!(max_err < 1e-3 * ke_max, "energy error {max_err} J of {ke_max} J");
    // rebound height: the block comes back to within 0.1% of its drop
    let z_top = m.bodies[0].position().z - 0.5e-3;
    assert!((z_top - h0 * 1e-3).abs() < 1e-3 * h0 * 1e-3 + 2.0 * v * dt, "rebound to {z_top}");
}

#[test]
fn asymmetric_free_block_conserves_l_and_e_and_flips_about_intermediate_axis() {
    let dir = tempfile::tempdir().unwrap();
    let blocks = blocks_file(vec![box_block(0, 0, [0.0, 0.0, 0.0], [1.0, 2.0, 3.0])], "mm", vec![]);
    let scene = json!({"materials": {"density_kg_per_m3": RHO}, "damping": {"kind": "none"}, "gravity_m_per_s2": [0.0, 0.0, 0.0],
                       "timestep": {"fixed_dt_s": 5e-5}, "stages": [{"kind": "settle", "max_steps": 1}]});
    let mut m = build_model(dir.path(), &blocks, scene, 1);
    let b = &mut m.bodies[0];
    let w0 = Vector3::new(1e-4, 10.0, 1e-4); // about the intermediate principal axis
    b.ang_mom_body = b.inertia.component_mul(&w0);
    let l0 = b.angular_momentum();
    let e0 = b.kinetic_energy_j();
    let mut flipped = false;
    let mut max_de: f64 = 0.0;
    for _ in 0..80_000 {
        m.step().unwrap();
        let b = &m.bodies[0];
        if b.ang_mom_body.y < 0.0 {
            flipped = true;
        }
        max_de = max_de.max((b.kinetic_energy_j() - e0).abs() / e0);
    }
    let l1 = m.bodies[0].angular_momentum();
    assert!((l1 - l0).norm() < 1e-10 * l0.norm(), "L drift {:e}", (l1 - l0).norm() / l0.norm());
    assert!(max_de < 1e-5, "energy error {max_de:e}");
    assert!(flipped, "the intermediate-axis instability did not appear");
    assert!((m.bodies[0].position().coords - Vector3::new(0.5e-3, 1e-3, 1.5e-3)).norm() < 1e-15);
}

#[test]
fn stack_settles_to_wall_force_equal_weight() {
    let dir = tempfile::tempdir().unwrap();
    let gap = 1e-3; // mm
    let blocks: Vec<_> = (0..3)
        .map(|k| {
            box_block(k, k, [0.0, 0.0, gap + k as f64 * (1.0 + gap)], [1.0, 1.0, gap + 1.0 + k as f64 * (1.0 + gap)])
        })
        .collect();
    let blocks = blocks_file(blocks, "mm", vec![]);
    let scene = json!({"materials": {"density_kg_per_m3": RHO, "linear": {"modulus_pa": 1e8},
                                     "wall": {"normal_stiffness_n_per_m": 1e5}},
                       "walls": {"bottom_plate": {"point_m": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0]}},
                       "stages": [{"kind": "settle", "max_steps": 1}]});
    let mut m = build_model(dir.path(), &blocks, scene, 1);
    let weight: f64 = m.bodies.iter().map(|b| b.mass_kg * G).sum();
    let mut settled = false;
    for i in 0..60_000 {
        m.step().unwrap();
        if i > 500 && i % 50 == 0 && m.unbalanced_force_ratio() < 1e-6 {
            settled = true;
            break;
        }
    }
    assert!(settled, "did not settle: ratio {}", m.unbalanced_force_ratio());
    let k = m.wall_index(bbm_sim::wall::WallRole::BottomPlate).unwrap();
    let f = m.wall_normal_force_n(k);
    assert!((f - weight).abs() < 0.005 * weight, "plate force {f} N, weight {weight} N");
    // block-block contacts carry the weight above them
    let top_contact = m.contacts.iter().find(|c| c.a == 1 && c.b == 2).unwrap();
    let w1 = m.bodies[2].mass_kg * G;
    assert!((top_contact.linear.normal_force_n - w1).abs() < 0.005 * w1);
    assert!(m.energy.damping_j > 0.0 && m.energy.balance_error() < 1e-2, "balance {}", m.energy.balance_error());
}

/// A flat box on a plate inclined by θ; returns (distance slid along the slope, slip energy,
/// normal force m g cos θ, downhill acceleration and distance slid after the start-up
/// transient: the first 2 ms, where the undamped shear spring overshoots).
fn incline(theta: f64, mu: f64) -> (f64, f64, f64, f64, f64) {
    let dir = tempfile::tempdir().unwrap();
    let kn = 1e5;
    let mut b = box_block(0, 0, [-2.0, -2.0, 0.0], [2.0, 2.0, 1.0]);
    rotate_y(&mut b, -theta, [0.0, 0.0, 0.0]);
    let n = [-theta.sin(), 0.0, theta.cos()];
    let mass = RHO * 16e-9;
    let delta_mm = mass * G * theta.cos() / kn * 1e3;
    for v in &mut b.vertices {
        for k in 0..3 {
            v[k] -= delta_mm * n[k];
        }
    }
    let blocks = blocks_file(vec![b], "mm", vec![]);
    let scene = json!({"materials": {"density_kg_per_m3": RHO, "linear": {"modulus_pa": 1e6},
                                     "wall": {"normal_stiffness_n_per_m": kn, "plate_friction": mu}},
                       "damping": {"kind": "none"}, "timestep": {"fixed_dt_s": 2e-6},
                       "walls": {"bottom_plate": {"point_m": [0.0, 0.0, 0.0], "normal": n}},
                       "stages": [{"kind": "settle", "max_steps": 1}]});
    let mut m = build_model(dir.path(), &blocks, scene, 1);
    // Rotation locked: this tests the Coulomb law. A free flat block rocks on its single
    // contact point (the friction moment about the centroid), which modulates N.
    m.bodies[0].inv_inertia = Vector3::zeros();
    let x0 = m.bodies[0].position();
    let downhill = Vector3::new(-theta.cos(), 0.0, -theta.sin());
    let (mut v1, mut t1, mut d1) = (0.0, 0.0, 0.0);
    for i in 0..5000 {
        m.step().unwrap();
        if i == 999 {
            (v1, t1) = (m.bodies[0].velocity.dot(&downhill), m.time_s);
            d1 = (m.bodies[0].position() - x0).dot(&downhill);
        }
    }
    let d = (m.bodies[0].position() - x0).dot(&downhill);
    // velocities are mid-step: the slope between two of them is the acceleration
    let acc = (m.bodies[0].velocity.dot(&downhill) - v1) / (m.time_s - t1);
    (d, m.energy.slip_j, mass * G * theta.cos(), acc, d - d1)
}

#[test]
fn incline_slips_exactly_above_tan_theta_equal_mu() {
    let mu: f64 = 0.5;
    let t_crit = mu.atan();
    let (_, slip_stick, _, _, creep) = incline(t_crit - 0.01, mu);
    let theta = t_crit + 0.05;
    let (d, slip, normal, acc, _) = incline(theta, mu);
    let a = G * (theta.sin() - mu * theta.cos());
    assert!((acc - a).abs() < 0.01 * a, "sliding acceleration {acc} m/s², analytic {a} m/s²");
    // below the angle of friction the block sticks once the start-up overshoot is over
    assert!(creep.abs() < 1e-3 * d, "below the angle of friction the block crept {creep} m");
    assert!(slip_stick < 1e-2 * slip);
    let want_slip = mu * normal * d;
    assert!((slip - want_slip).abs() < 0.01 * want_slip, "slip {slip} J, mu N d = {want_slip} J");
}

#[test]
fn blocks_pressed_face_to_face_reach_kn_times_overlap() {
    let dir = tempfile::tempdir().unwrap();
    let blocks = blocks_file(
        vec![box_block(0, 0, [0.0, 0.0, 0.0], [1.0, 1.0, 1.0]), box_block(1, 1, [0.3, 0.0, 1.0], [1.3, 1.0, 2.0])],
        "mm",
        vec![],
    );
    let v = 1e-3;
    let dt = 1e-7;
    let e = 70e9;
    let scene = json!({"materials": {"density_kg_per_m3": RHO}, "gravity_m_per_s2": [0.0, 0.0, 0.0],
                       "timestep": {"fixed_dt_s": dt},
                       "fixity": [{"region": {"kind": "box", "min_m": [0.4e-3, 0.4e-3, 0.4e-3], "max_m": [0.6e-3, 0.6e-3, 0.6e-3]}},
                                  {"region": {"kind": "half_space", "point_m": [0.0, 0.0, 1.2e-3], "normal": [0.0, 0.0, 1.0]},
                                   "velocity_m_per_s": [0.0, 0.0, -v]}],
                       "stages": [{"kind": "settle", "max_steps": 1}]});
    let mut m = build_model(dir.path(), &blocks, scene, 1);
    for _ in 0..100 {
        m.step().unwrap();
    }
    let c = &m.contacts[0].linear;
    let delta = v * m.time_s - v * dt; // forces at the last step were computed before its move
    let area = 0.7e-6;
    let r = 0.5 * 3f64.sqrt() * 1e-3;
    let kn = area * e / (2.0 * r);
    assert!((c.area_m2 - area).abs() < 1e-9 * area, "area {}", c.area_m2);
    assert!((c.kn_n_per_m - kn).abs() < 1e-9 * kn);
    assert!((c.normal_force_n - kn * delta).abs() < 1e-6 * kn * delta, "N {} want {}", c.normal_force_n, kn * delta);
    assert!((c.normal - Vector3::z()).norm() < 1e-12);
    assert!((c.point.coords - Vector3::new(0.65e-3, 0.5e-3, 1e-3 - 0.5 * delta)).norm() < 1e-12);
    // the fixed block feels the reaction
    assert!((m.bodies[0].force.z + kn * delta).abs() < 1e-6 * kn * delta);
}

/// Two bonded cubes of one grain pressed together: the bond carries K̄n·δ; with
/// `active_on_bonded_faces` the linear part adds k_n·δ (k_n = A_face·E/(R1+R2)), without it nothing.
#[test]
fn compressed_bonded_face_linear_part_in_parallel_is_optional() {
    let run = |active: bool| {
        let dir = tempfile::tempdir().unwrap();
        let face = bbm_contracts::blocks::SharedFace {
            a: 0,
            b: 1,
            area: 1.0,
            centroid: [0.5, 0.5, 1.0],
            normal: [0.0, 0.0, 1.0],
        };
        let blocks = blocks_file(
            vec![box_block(0, 0, [0.0, 0.0, 0.0], [1.0, 1.0, 1.0]), box_block(1, 0, [0.0, 0.0, 1.0], [1.0, 1.0, 2.0])],
            "mm",
            vec![face],
        );
        let scene = json!({"materials": {"density_kg_per_m3": RHO, "bond": {},
                                         "linear": {"active_on_bonded_faces": active}},
                           "gravity_m_per_s2": [0.0, 0.0, 0.0], "timestep": {"fixed_dt_s": 1e-8},
                           "fixity": [{"region": {"kind": "half_space", "point_m": [0.0, 0.0, 1e-3], "normal": [0.0, 0.0, -1.0]}},
                                      {"region": {"kind": "half_space", "point_m": [0.0, 0.0, 1e-3], "normal": [0.0, 0.0, 1.0]},
                                       "velocity_m_per_s": [0.0, 0.0, -1e-3]}],
                           "stages": [{"kind": "settle", "max_steps": 1}]});
        let mut m = build_model(dir.path(), &blocks, scene, 1);
        for _ in 0..50 {
            m.step().unwrap();
        }
        let c = &m.contacts[0];
        let bond = c.bond.as_ref().unwrap();
        (c.out.force_on_b.z, bond.normal_force_n(), c.linear.normal_force_n, m.time_s)
    };
    let (f_off, nb_off, nl_off, _) = run(false);
    let (f_on, nb_on, nl_on, t) = run(true);
    assert_eq!(nl_off, 0.0);
    assert!((f_off - nb_off).abs() < 1e-12 * nb_off.abs());
    assert!((nb_on - nb_off).abs() < 1e-12 * nb_off.abs(), "the bond does not depend on the option");
    // δ at the last force evaluation = v (t − dt); k_n = 1 mm² · 70 GPa / (2 · √3/2 mm)
    let delta = 1e-3 * (t - 1e-8);
    let kn = 1e-6 * 70e9 / (3f64.sqrt() * 1e-3);
    assert!((nl_on - kn * delta).abs() < 1e-6 * kn * delta, "linear {nl_on} vs {}", kn * delta);
    assert!((f_on - (nb_on + nl_on)).abs() < 1e-9 * f_on);
}
