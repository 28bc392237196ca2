//! Kernel-level dynamic checks of the linear-parallel bond: a cantilever chain of bonded cubes
//! driven by a minimal explicit integrator written here (leap-frog, Cundall local damping,
//! isotropic inertia of a cube), independent of the engine. It checks that `Bond` with
//! `current_geometry` and `BondKinematics::from_motion` gives the static deflection of the
//! analytic bond-spring chain, and that a two-block bond pulled dynamically breaks at σc·Ā.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

use bbm_sim::bond::{Bond, BondKinematics, BondOutcome, BondParams, BreakMode, RigidMotion};

struct Block {
    pose: Isometry3<f64>,
    v: Vector3<f64>,
    w: Vector3<f64>,
    mass: f64,
    inertia: f64,
    fixed: bool,
}

struct Chain {
    blocks: Vec<Block>,
    bonds: Vec<(usize, usize, Bond)>,
}

const EDGE: f64 = 50e-6;
const DENSITY: f64 = 2650.0;

/// `n + 1` cubes of edge EDGE along +x, block 0 clamped, bonded at their shared faces.
fn chain(n: usize, params: &BondParams) -> Chain {
    let mass = DENSITY * EDGE.powi(3);
    let blocks: Vec<Block> = (0..=n)
        .map(|i| Block {
            pose: Isometry3::from_parts(Translation3::new(i as f64 * EDGE, 0.0, 0.0), UnitQuaternion::identity()),
            v: Vector3::zeros(),
            w: Vector3::zeros(),
            mass,
            inertia: mass * EDGE * EDGE / 6.0,
            fixed: i == 0,
        })
        .collect();
    let r_enclosing = EDGE * 3f64.sqrt() / 2.0;
    let bonds = (0..n)
        .map(|i| {
            let c = Point3::new((i as f64 + 0.5) * EDGE, 0.0, 0.0);
            let b = Bond::new(c, Vector3::x(), EDGE * EDGE, r_enclosing, r_enclosing, params)
                .attached(&blocks[i].pose, &blocks[i + 1].pose);
            (i, i + 1, b)
        })
        .collect();
    Chain { blocks, bonds }
}

impl Chain {
    /// Stable step from the stiffest bond (translational and rotational).
    fn dt(&self) -> f64 {
        let b = &self.bonds[0].2;
        let (kn, _) = b.translational_stiffness_n_per_m();
        let (_, kb) = b.rotational_stiffness_nm_per_rad();
        let m = self.blocks[0].mass;
        let i = self.blocks[0].inertia;
        // Two bonds per block; rotation also loads the shear springs at lever a/2.
        let k_rot = 2.0 * (kb + kn * EDGE * EDGE / 4.0);
        0.2 * (m / (2.0 * kn)).sqrt().min((i / k_rot).sqrt())
    }

    /// One leap-frog step with external force `load` on the last block's centroid; returns the
    /// outcome of every bond update.
    fn step(&mut self, dt: f64, load: Vector3<f64>, damping: f64) -> Vec<BondOutcome> {
        let n = self.blocks.len();
        let mut f = vec![Vector3::zeros(); n];
        let mut t = vec![Vector3::zeros(); n];
        f[n - 1] += load;
        let mut outcomes = Vec::with_capacity(self.bonds.len());
        for (a, b, bond) in &mut self.bonds {
            let (pa, pb) = (&self.blocks[*a], &self.blocks[*b]);
            let g = bond.current_geometry(&pa.pose, &pb.pose);
            let ma =
                RigidMotion { centroid: pa.pose.translation.vector.into(), velocity: pa.v, angular_velocity: pa.w };
            let mb =
                RigidMotion { centroid: pb.pose.translation.vector.into(), velocity: pb.v, angular_velocity: pb.w };
            let kin = BondKinematics::from_motion(&g.point, &g.normal, &ma, &mb, dt);
            outcomes.push(bond.update(&kin));
            let fb = bond.force_on_b();
            let mb_ = bond.moment_on_b();
            f[*b] += fb;
            f[*a] -= fb;
            t[*b] += (g.point - mb.centroid).cross(&fb) + mb_;
            t[*a] -= (g.point - ma.centroid).cross(&fb) + mb_;
        }
        for (i, blk) in self.blocks.iter_mut().enumerate() {
            if blk.fixed {
                continue;
            }
            let damp = |x: Vector3<f64>, v: Vector3<f64>| x.zip_map(&v, |xi, vi| xi - damping * xi.abs() * vi.signum());
            let fi = damp(f[i], blk.v);
            let ti = damp(t[i], blk.w);
            blk.v += fi * (dt / blk.mass);
            blk.w += ti * (dt / blk.inertia);
            let rot = UnitQuaternion::from_scaled_axis(blk.w * dt);
            blk.pose = Isometry3::from_parts(
                Translation3::from(blk.pose.translation.vector + blk.v * dt),
                rot * blk.pose.rotation,
            );
        }
        outcomes
    }
}

#[test]
fn bonded_cantilever_deflects_as_the_bond_spring_chain() {
    let n = 4;
    let mut c = chain(n, &BondParams::default());
    let bond = &c.bonds[0].2;
    let (_, ks) = bond.translational_stiffness_n_per_m();
    let (_, kb) = bond.rotational_stiffness_nm_per_rad();
    // Load well inside the elastic range: 1 % of the bending strength at the root.
    let x_tip = n as f64 * EDGE;
    let m_break = 290e6 * bond.inertia_m4() / bond.radius_m();
    let p = 0.01 * m_break / (x_tip - 0.5 * EDGE);
    // Analytic chain: bond j at x_j = (j + ½)a carries moment P(x_tip − x_j) (rotation M/K̄b)
    // and shear P (slip P/K̄s): δ = P Σ (x_tip − x_j)²/K̄b + n P/K̄s.
    let expected: f64 =
        (0..n).map(|j| p * (x_tip - (j as f64 + 0.5) * EDGE).powi(2) / kb).sum::<f64>() + n as f64 * p / ks;
    let dt = c.dt();
    let mut prev = f64::NAN;
    let mut settled = false;
    for step in 0..200_000 {
        for o in c.step(dt, Vector3::new(0.0, 0.0, -p), 0.7) {
            assert_eq!(o, BondOutcome::Intact);
        }
        if step % 2000 == 1999 {
            let z = -c.blocks[n].pose.translation.vector.z;
            if (z - prev).abs() < 1e-6 * expected {
                settled = true;
                break;
            }
            prev = z;
        }
    }
    assert!(settled, "chain did not settle");
    let delta = -c.blocks[n].pose.translation.vector.z;
    assert!((delta - expected).abs() / expected < 0.01, "tip deflection {delta:e} m vs analytic {expected:e} m");
    // The root bond carries the whole moment and shear.
    let root = &c.bonds[0].2;
    let m_root = p * (x_tip - 0.5 * EDGE);
    assert!((root.bending_moment_nm().norm() - m_root).abs() / m_root < 0.01);
    assert!((root.shear_force_n().norm() - p).abs() / p < 0.01);
}

#[test]
fn two_blocks_pulled_apart_dynamically_break_at_tensile_strength() {
    let mut c = chain(1, &BondParams::default());
    let bond_area = c.bonds[0].2.area_m2();
    let target = 290e6 * bond_area;
    // Pull block 1 at constant slow speed (quasi-static: 2,000+ steps to failure).
    let (kn, _) = c.bonds[0].2.translational_stiffness_n_per_m();
    let dt = c.dt();
    let speed = target / kn / (5000.0 * dt);
    c.blocks[1].fixed = true;
    c.blocks[1].v = Vector3::new(speed, 0.0, 0.0);
    let mut last_tension = 0.0;
    for _ in 0..20_000 {
        let step_m = c.blocks[1].v * dt;
        c.blocks[1].pose.translation.vector += step_m;
        let out = c.step(dt, Vector3::zeros(), 0.0)[0];
        match out {
            BondOutcome::Intact => last_tension = -c.bonds[0].2.normal_force_n(),
            BondOutcome::Broken { mode, released_energy_j } => {
                assert_eq!(mode, BreakMode::Tension);
                assert!((last_tension - target).abs() / target < 0.005, "{last_tension} vs {target}");
                assert!((released_energy_j - target * target / (2.0 * kn)).abs() / released_energy_j < 0.01);
                return;
            }
        }
    }
    panic!("bond did not break");
}

#[test]
fn prestressed_bond_rotated_rigidly_keeps_its_stress_and_turns_with_the_pair() {
    // Load a two-block bond in shear, tension, bending and twist, then spin the pair rigidly by
    // 90° about an oblique axis (kinematically driven): the force and moment on B must turn
    // with the pair and the strain energy must stay the same (objectivity of the update).
    let mut c = chain(1, &BondParams::default());
    c.blocks[1].fixed = true;
    let dt = c.dt();
    let (kn, _) = c.bonds[0].2.translational_stiffness_n_per_m();
    let load_steps = 200;
    let target = 0.3 * 290e6 * c.bonds[0].2.area_m2() / kn;
    c.blocks[1].v = Vector3::new(0.3, 1.0, -0.6).normalize() * (target / (load_steps as f64 * dt));
    c.blocks[1].w = Vector3::new(0.5, -0.2, 0.4) * 0.3 * 290e6 / (1e15 * 25e-6) / (load_steps as f64 * dt);
    for _ in 0..load_steps {
        assert_eq!(c.step(dt, Vector3::zeros(), 0.0)[0], BondOutcome::Intact);
        let b = &mut c.blocks[1];
        let rot = UnitQuaternion::from_scaled_axis(b.w * dt);
        b.pose = Isometry3::from_parts(Translation3::from(b.pose.translation.vector + b.v * dt), rot * b.pose.rotation);
    }
    let bond = &c.bonds[0].2;
    let (f0, m0, e0) = (bond.force_on_b(), bond.moment_on_b(), bond.strain_energy_j());
    assert!(bond.shear_force_n().norm() > 0.1 * f0.norm() && bond.bending_moment_nm().norm() > 0.0);
    assert!(bond.twist_moment_nm().abs() > 0.0);
    // Rigid spin about the pair's midpoint.
    let axis = Vector3::new(1.0, 2.0, 2.0).normalize();
    let spin_steps = 20_000;
    let omega = axis * (std::f64::consts::FRAC_PI_2 / (spin_steps as f64 * dt));
    let o = nalgebra::center(
        &Point3::from(c.blocks[0].pose.translation.vector),
        &Point3::from(c.blocks[1].pose.translation.vector),
    );
    c.blocks[0].fixed = true;
    for _ in 0..spin_steps {
        for b in c.blocks.iter_mut() {
            b.w = omega;
            b.v = omega.cross(&(Point3::from(b.pose.translation.vector) - o));
        }
        assert_eq!(c.step(dt, Vector3::zeros(), 0.0)[0], BondOutcome::Intact);
        let step_rot = UnitQuaternion::from_scaled_axis(omega * dt);
        for b in c.blocks.iter_mut() {
            let x = o + step_rot * (Point3::from(b.pose.translation.vector) - o);
            b.pose = Isometry3::from_parts(Translation3::from(x.coords), step_rot * b.pose.rotation);
        }
    }
    let r = UnitQuaternion::from_scaled_axis(axis * std::f64::consts::FRAC_PI_2);
    let bond = &c.bonds[0].2;
    let (f1, m1, e1) = (bond.force_on_b(), bond.moment_on_b(), bond.strain_energy_j());
    assert!((f1 - r * f0).norm() < 5e-4 * f0.norm(), "force {f1:?} vs rotated {:?}", r * f0);
    assert!((m1 - r * m0).norm() < 5e-4 * m0.norm(), "moment {m1:?} vs rotated {:?}", r * m0);
    assert!((e1 - e0).abs() < 1e-9 * e0, "energy {e1:e} vs {e0:e}");
}
