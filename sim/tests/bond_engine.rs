//! Bonds inside the engine (`Model`): bonded cubic blocks built through the public API
//! (`body::build_shape`, `Bond::new(..).attached(..)`, `contact::Contact`, `model::Model`),
//! checked against analytic answers: breaking loads, a cantilever's deflection, elasticity of
//! an intact bonded cube, the energy balance and determinism.

use nalgebra::{Isometry3, Point3, Translation3, Vector3};

use bbm_sim::body::build_shape;
use bbm_sim::bond::{Bond, BondParams, BreakMode};
use bbm_sim::contact::{Contact, LinearParams};
use bbm_sim::fracture::{fragments, model_fragments, FractureLog, DEFAULT_MIN_FRAGMENT_FRACTION};
use bbm_sim::model::{EnergyBooks, Fix, Model, Params};
use bbm_sim::wall::{Wall, WallRole, WallShape, WallStiffness};

const EDGE: f64 = 50e-6;
const DENSITY: f64 = 2650.0;

/// Vertices and outward (counter-clockwise) faces of an axis-aligned cube of edge EDGE with
/// its minimum corner at `o`.
fn cube(o: Vector3<f64>) -> (Vec<Point3<f64>>, Vec<Vec<u32>>) {
    let verts: Vec<Point3<f64>> = (0..8)
        .map(|v| Point3::from(o + Vector3::new((v & 1) as f64, ((v >> 1) & 1) as f64, ((v >> 2) & 1) as f64) * EDGE))
        .collect();
    let centre = o + Vector3::repeat(0.5 * EDGE);
    let mut faces = vec![
        vec![0, 4, 6, 2],
        vec![1, 3, 7, 5],
        vec![0, 1, 5, 4],
        vec![2, 6, 7, 3],
        vec![0, 2, 3, 1],
        vec![4, 5, 7, 6],
    ];
    for f in &mut faces {
        let p = |i: usize| verts[f[i] as usize].coords;
        let n = (p(1) - p(0)).cross(&(p(2) - p(0)));
        let mid = (p(0) + p(1) + p(2) + p(3)) / 4.0;
        if n.dot(&(mid - centre)) < 0.0 {
            f.reverse();
        }
    }
    (verts, faces)
}

struct Spec {
    cells: Vec<[i32; 3]>,
    fixes: Vec<Fix>,
    walls: Vec<Wall>,
    damping: f64,
    gravity: Vector3<f64>,
    fixed_dt_s: Option<f64>,
    threads: usize,
}

/// A model of bonded cubes on the integer `cells` (one grain): every pair of face neighbours
/// gets a Table 1 bond on the shared face.
fn build(spec: &Spec) -> Model {
    let mut shapes = Vec::new();
    let mut poses = Vec::new();
    for (i, c) in spec.cells.iter().enumerate() {
        let (v, f) = cube(Vector3::new(c[0] as f64, c[1] as f64, c[2] as f64) * EDGE);
        let (s, x, q) = build_shape(i as u32, &v, &f).expect("valid cube");
        shapes.push(s);
        poses.push((x, q));
    }
    let pose = |i: usize| Isometry3::from_parts(Translation3::from(poses[i].0.coords), poses[i].1);
    let params = BondParams::default();
    let mut bonded = Vec::new();
    for a in 0..spec.cells.len() {
        for b in a + 1..spec.cells.len() {
            let d: Vec<i32> = (0..3).map(|k| spec.cells[b][k] - spec.cells[a][k]).collect();
            if d.iter().map(|x| x.abs()).sum::<i32>() != 1 {
                continue;
            }
            let n = Vector3::new(d[0] as f64, d[1] as f64, d[2] as f64);
            let c = Point3::from((poses[a].0.coords + poses[b].0.coords) * 0.5);
            let bond =
                Bond::new(c, n, EDGE * EDGE, shapes[a].enclosing_radius_m, shapes[b].enclosing_radius_m, &params)
                    .attached(&pose(a), &pose(b));
            let mut ct = Contact::new(a as u32, b as u32);
            ct.bond = Some(bond);
            bonded.push(ct);
        }
    }
    let n = spec.cells.len();
    let p = Params {
        linear: LinearParams { modulus_pa: 70e9, stiffness_ratio: 2.0, friction: 0.5 },
        damping: spec.damping,
        gravity: spec.gravity,
        dt_factor: 0.5,
        fixed_dt_s: spec.fixed_dt_s,
        density_scaling: 1.0,
        bond: Some(params),
    };
    Model::new(
        shapes,
        poses,
        (0..n as u32).collect(),
        vec![0; n],
        DENSITY,
        spec.fixes.clone(),
        spec.walls.clone(),
        bonded,
        p,
        spec.threads,
    )
    .expect("model")
}

fn bond_of(m: &Model, a: u32, b: u32) -> &Bond {
    m.contacts.iter().find(|c| (c.a, c.b) == (a, b)).and_then(|c| c.bond.as_ref()).expect("bonded pair")
}

fn pair_spec(velocity: Vector3<f64>) -> Spec {
    Spec {
        cells: vec![[0, 0, 0], [1, 0, 0]],
        fixes: vec![Fix::Fixed, Fix::Velocity(velocity)],
        walls: vec![],
        damping: 0.0,
        gravity: Vector3::zeros(),
        fixed_dt_s: Some(1e-9),
        threads: 1,
    }
}

/// Pulls block 1 away from fixed block 0 at constant velocity until the bond breaks; returns
/// the contact force on block 1 at the last intact step and the break record's mode, energy.
fn drive_to_break(velocity: Vector3<f64>) -> (Vector3<f64>, BreakMode, f64, Model) {
    let mut m = build(&pair_spec(velocity));
    let mut last = Vector3::zeros();
    for _ in 0..100_000 {
        m.step().expect("stable");
        if let Some(b) = m.breaks.first() {
            return (last, b.mode, b.released_energy_j, m);
        }
        last = m.bodies[1].force;
    }
    panic!("bond did not break");
}

#[test]
fn two_bonded_blocks_pulled_apart_break_at_tensile_strength() {
    let m0 = build(&pair_spec(Vector3::zeros()));
    let bond = bond_of(&m0, 0, 1);
    let target = 290e6 * bond.area_m2();
    let (kn, _) = bond.translational_stiffness_n_per_m();
    // ~4,000 steps to failure.
    let v = target / kn / (4000.0 * 1e-9);
    let (f, mode, energy, m) = drive_to_break(Vector3::new(v, 0.0, 0.0));
    assert_eq!(mode, BreakMode::Tension);
    let tension = -f.x;
    assert!((tension - target).abs() / target < 0.005, "tension at break {tension} N vs σc·Ā {target} N");
    assert!(f.y.abs() < 1e-9 * target && f.z.abs() < 1e-9 * target);
    assert!((energy - target * target / (2.0 * kn)).abs() / energy < 0.01);
    assert_eq!(m.counts().intact_bonds, 0);
    assert_eq!(m.counts().broken_bonds, 1);
    let rec = m.breaks[0];
    assert_eq!((rec.a, rec.b, rec.grain), (0, 1, 0));
    assert!((rec.area_m2 - EDGE * EDGE).abs() < 1e-20);
}

#[test]
fn two_bonded_blocks_sheared_break_at_shear_strength() {
    let m0 = build(&pair_spec(Vector3::zeros()));
    let bond = bond_of(&m0, 0, 1);
    let target = 290e6 * bond.area_m2();
    let (_, ks) = bond.translational_stiffness_n_per_m();
    let v = target / ks / (4000.0 * 1e-9);
    let (f, mode, energy, _) = drive_to_break(Vector3::new(0.0, 0.6 * v, 0.8 * v));
    assert_eq!(mode, BreakMode::Shear);
    let shear = (f.y * f.y + f.z * f.z).sqrt();
    assert!((shear - target).abs() / target < 0.005, "shear at break {shear} N vs τc·Ā {target} N");
    assert!((energy - target * target / (2.0 * ks)).abs() / energy < 0.01);
}

/// Cantilever of `n + 1` cubes along x, block 0 clamped, under gravity −z.
fn cantilever(n: usize, g: f64) -> Spec {
    let mut fixes = vec![Fix::Free; n + 1];
    fixes[0] = Fix::Fixed;
    Spec {
        cells: (0..=n as i32).map(|i| [i, 0, 0]).collect(),
        fixes,
        walls: vec![],
        damping: 0.7,
        gravity: Vector3::new(0.0, 0.0, -g),
        fixed_dt_s: None,
        threads: 1,
    }
}

#[test]
fn bonded_cantilever_under_gravity_deflects_as_the_bond_spring_chain() {
    let n = 4;
    let mut m = build(&cantilever(n, 2e5));
    let mass = m.bodies[1].mass_kg;
    let bond = bond_of(&m, 0, 1).clone();
    let (_, ks) = bond.translational_stiffness_n_per_m();
    let (_, kb) = bond.rotational_stiffness_nm_per_rad();
    let p = mass * 2e5;
    // Bond j (between blocks j and j+1) at x_j = (j + ½)a carries the shear V_j = (n − j)P and
    // the moment M_j = Σ_{i>j} P (x_i − x_j); tip deflection = Σ_j M_j/K̄b (x_n − x_j) + V_j/K̄s.
    let x = |i: usize| i as f64 * EDGE;
    let xb = |j: usize| (j as f64 + 0.5) * EDGE;
    let expected: f64 = (0..n)
        .map(|j| {
            let mj: f64 = (j + 1..=n).map(|i| p * (x(i) - xb(j))).sum();
            mj / kb * (x(n) - xb(j)) + (n - j) as f64 * p / ks
        })
        .sum();
    let z0 = m.bodies[n].position().z;
    let mut prev = f64::NAN;
    let mut settled = false;
    for k in 0..400_000 {
        m.step().expect("stable");
        if k % 5000 == 4999 {
            let d = z0 - m.bodies[n].position().z;
            if (d - prev).abs() < 1e-5 * expected {
                settled = true;
                break;
            }
            prev = d;
        }
    }
    assert!(settled, "cantilever did not settle");
    assert!(m.breaks.is_empty());
    let delta = z0 - m.bodies[n].position().z;
    assert!((delta - expected).abs() / expected < 0.01, "tip deflection {delta:e} m vs analytic {expected:e} m");
}

#[test]
fn bonded_cantilever_breaks_at_the_root_at_the_bending_strength() {
    // Gravity ramped slowly until the root bond breaks; the static root moment at the last
    // intact step must equal σc·Ī/R̄.
    let n = 4;
    let mut m = build(&cantilever(n, 0.0));
    let bond = bond_of(&m, 0, 1).clone();
    let m_strength = 290e6 * bond.inertia_m4() / bond.radius_m();
    let mass = m.bodies[1].mass_kg;
    // Gravity at which the straight beam's root moment reaches the strength, and a ramp to
    // 1.5 × that over 60,000 steps.
    let levers: f64 = (1..=n).map(|i| (i as f64 - 0.5) * EDGE).sum();
    let g_break = m_strength / (mass * levers);
    let ramp_steps = 60_000.0;
    let mut last_moment = 0.0;
    for k in 0..100_000 {
        let g = 1.5 * g_break * (k as f64 / ramp_steps).min(1.0);
        m.params.gravity = Vector3::new(0.0, 0.0, -g);
        m.step().expect("stable");
        if let Some(b) = m.breaks.first() {
            assert_eq!((b.a, b.b), (0, 1), "the root bond breaks first");
            assert_eq!(b.mode, BreakMode::Tension);
            assert!(
                (last_moment - m_strength).abs() / m_strength < 0.005,
                "root moment at break {last_moment:e} N m vs σc·Ī/R̄ {m_strength:e} N m"
            );
            return;
        }
        // Static root moment about the bond point from the current weights and positions.
        let root = bond_of(&m, 0, 1).current_geometry(&m.bodies[0].pose, &m.bodies[1].pose).point;
        last_moment = (1..=n).map(|i| mass * g * (m.bodies[i].position().x - root.x)).sum();
    }
    panic!("root bond did not break");
}

/// 2×2×2 bonded cubes between a fixed bottom plate and a moving top plate.
fn cube_between_plates(threads: usize) -> Spec {
    let cells = (0..8).map(|v| [v & 1, (v >> 1) & 1, (v >> 2) & 1]).collect();
    let plate = |name: &str, role, z: f64, nz: f64| Wall {
        name: name.into(),
        role,
        shape: WallShape::Plane { point: Point3::new(0.0, 0.0, z), normal: Vector3::new(0.0, 0.0, nz) },
        velocity: Vector3::zeros(),
        friction: 0.5,
        stiffness: WallStiffness::Modulus(70e9),
        stiffness_ratio: 2.0,
    };
    Spec {
        cells,
        fixes: vec![Fix::Free; 8],
        walls: vec![
            plate("bottom", WallRole::BottomPlate, 0.0, 1.0),
            plate("top", WallRole::TopPlate, 2.0 * EDGE, -1.0),
        ],
        damping: 0.7,
        gravity: Vector3::zeros(),
        fixed_dt_s: None,
        threads,
    }
}

#[test]
fn intact_bonded_cube_under_small_strain_is_elastic_and_balances_energy() {
    let mut m = build(&cube_between_plates(1));
    let top = m.wall_index(WallRole::TopPlate).unwrap();
    let steps = 8_000;
    // Strain 1e-4 over 8,000 steps, then back.
    let travel = 1e-4 * 2.0 * EDGE;
    let dt = m.dt_s;
    let speed = travel / (steps as f64 * dt);
    let mut peak_work = 0.0_f64;
    let mut worst_balance = 0.0_f64;
    let mut peak_force = 0.0_f64;
    for phase in [-1.0, 1.0] {
        m.walls[top].velocity = Vector3::new(0.0, 0.0, phase * speed);
        let target = if phase < 0.0 { -travel } else { 0.0 };
        let z0 = 2.0 * EDGE;
        loop {
            let z = match m.walls[top].shape {
                WallShape::Plane { point, .. } => point.z - z0,
                _ => unreachable!(),
            };
            if (phase < 0.0 && z <= target) || (phase > 0.0 && z >= target) {
                break;
            }
            m.step().expect("stable");
            peak_work = peak_work.max(m.energy.boundary_work_j);
            peak_force = peak_force.max(m.wall_normal_force_n(top));
            worst_balance = worst_balance.max((m.energy.input_j() - m.energy.accounted_j()).abs());
        }
    }
    assert!(m.breaks.is_empty());
    assert!(peak_work > 0.0 && peak_force > 0.0);
    // Elastic: the work comes back and the bonds unload (damping takes a small share).
    assert!(
        m.energy.boundary_work_j.abs() < 0.005 * peak_work,
        "net work {} of peak {}",
        m.energy.boundary_work_j,
        peak_work
    );
    assert!(m.energy.bond_strain_j < 1e-3 * peak_work);
    // Energy balance: the largest imbalance at any step, relative to the peak boundary work.
    assert!(worst_balance < 0.01 * peak_work, "energy imbalance {worst_balance:e} J, peak work {peak_work:e} J");
}

#[test]
fn bonded_bar_pulled_to_peak_balances_energy() {
    // Bar of 4 blocks: block 0 fixed, block 3 pulled along +x at constant speed, blocks 1-2
    // free (local damping 0.7). Up to the peak (the first break) the boundary work equals bond
    // strain + kinetic + damping, within 1 % of the work at every step; the break record then
    // carries the released strain energy.
    let mut fixes = vec![Fix::Free; 4];
    fixes[0] = Fix::Fixed;
    let mut spec = Spec {
        cells: (0..4).map(|i| [i, 0, 0]).collect(),
        fixes,
        walls: vec![],
        damping: 0.7,
        gravity: Vector3::zeros(),
        fixed_dt_s: None,
        threads: 1,
    };
    let m0 = build(&spec);
    let bond = bond_of(&m0, 0, 1).clone();
    let (kn, _) = bond.translational_stiffness_n_per_m();
    let break_disp = 3.0 * 290e6 * bond.area_m2() / kn;
    let v = break_disp / (20_000.0 * m0.dt_s);
    spec.fixes[3] = Fix::Velocity(Vector3::new(v, 0.0, 0.0));
    let mut m = build(&spec);
    let mut worst = 0.0_f64;
    let mut peak_work = 0.0_f64;
    let mut bond_energy_before = 0.0;
    for _ in 0..60_000 {
        let before = m.energy;
        m.step().expect("stable");
        if !m.breaks.is_empty() {
            bond_energy_before = before.bond_strain_j;
            break;
        }
        worst = worst.max((m.energy.input_j() - m.energy.accounted_j()).abs());
        peak_work = peak_work.max(m.energy.boundary_work_j);
    }
    assert_eq!(m.breaks.len(), 1, "one bond breaks at the peak");
    assert!(worst < 0.01 * peak_work, "energy imbalance {worst:e} J, peak work {peak_work:e} J");
    // Three equal bonds in series: the one that breaks held a third of the stored energy.
    let released = m.breaks[0].released_energy_j;
    assert!((released - bond_energy_before / 3.0).abs() < 0.01 * released, "{released:e} vs {bond_energy_before:e}/3");
    assert_eq!(m.energy.broken_bond_j, released);
}

/// History of a short loading of the bonded cube: wall force, energies and the final poses.
fn history(threads: usize) -> Vec<u64> {
    let mut m = build(&cube_between_plates(threads));
    let top = m.wall_index(WallRole::TopPlate).unwrap();
    m.walls[top].velocity = Vector3::new(0.0, 0.0, -0.05);
    let mut h = Vec::new();
    for _ in 0..3000 {
        m.step().expect("stable");
        h.push(m.wall_normal_force_n(top).to_bits());
        h.push(m.energy.bond_strain_j.to_bits());
        h.push(m.energy.damping_j.to_bits());
    }
    for b in &m.bodies {
        h.extend(b.pose.translation.vector.iter().map(|x| x.to_bits()));
        h.extend(b.pose.rotation.coords.iter().map(|x| x.to_bits()));
    }
    h
}

#[test]
fn same_input_and_threads_give_identical_history() {
    let a = history(2);
    assert_eq!(a, history(2));
    assert_eq!(a, history(1), "the engine documents bit-identical results across thread counts");
}

#[test]
fn bonded_cube_pulled_apart_splits_into_exactly_two_fragments() {
    // 2×2×2 bonded cubes: the bottom four fixed, the top four pulled up together; the four
    // vertical bonds break in tension and nothing else does.
    let cells: Vec<[i32; 3]> = (0..8).map(|v| [v & 1, (v >> 1) & 1, (v >> 2) & 1]).collect();
    let m0 = build(&pair_spec(Vector3::zeros()));
    let bond = bond_of(&m0, 0, 1).clone();
    let (kn, _) = bond.translational_stiffness_n_per_m();
    let v = 290e6 * bond.area_m2() / kn / (2000.0 * 1e-9);
    let fixes =
        cells.iter().map(|c| if c[2] == 0 { Fix::Fixed } else { Fix::Velocity(Vector3::new(0.0, 0.0, v)) }).collect();
    let spec = Spec {
        cells: cells.clone(),
        fixes,
        walls: vec![],
        damping: 0.0,
        gravity: Vector3::zeros(),
        fixed_dt_s: Some(1e-9),
        threads: 1,
    };
    let mut m = build(&spec);
    assert_eq!(m.counts().intact_bonds, 12);
    let mut log = FractureLog::new();
    let mut synced = FractureLog::new();
    for _ in 0..10_000 {
        m.step().expect("stable");
        synced.sync(&m);
        if m.counts().intact_bonds < 12 {
            break;
        }
    }
    assert_eq!(synced.breaks().len(), m.breaks.len());
    assert_eq!(synced.samples().len() as u64, m.step);
    assert_eq!(synced.samples().last().unwrap().boundary_work_j, m.energy.boundary_work_j);
    for b in &m.breaks {
        assert_eq!(b.mode, BreakMode::Tension);
        assert_eq!(cells[b.a as usize][2] + cells[b.b as usize][2], 1, "only vertical bonds across the cut break");
        log.record_break(b.into());
    }
    assert_eq!(m.breaks.len(), 4, "the four bonds across z = a break in the same step");
    let intact: Vec<(u32, u32)> = m.contacts.iter().filter(|c| c.has_intact_bond()).map(|c| (c.a, c.b)).collect();
    let frag = fragments(8, intact.iter().copied());
    for (i, c) in cells.iter().enumerate() {
        assert_eq!(frag[i], c[2] as u32, "block {i}: bottom half is fragment 0, top half fragment 1");
    }
    assert_eq!(model_fragments(&m), frag);
    let grain = vec![0; 8];
    let vol = vec![EDGE.powi(3); 8];
    let s = log.summary(&grain, &vol, intact, DEFAULT_MIN_FRAGMENT_FRACTION);
    // The model-level helpers give the same summary (up to the rounding of the block volumes).
    let sm = FractureLog::from_model(&m).summary_of_model(&m, DEFAULT_MIN_FRAGMENT_FRACTION);
    assert_eq!((sm.bonds_broken, sm.grains[0].fragments), (s.bonds_broken, s.grains[0].fragments));
    assert_eq!(sm.first_fractured_grain.as_ref().map(|f| (f.grain, f.bonds_broken_by_then)), Some((0, 4)));
    assert_eq!(s.grains[0].fragments, 2);
    assert!((s.new_surface_area_m2 - 8.0 * EDGE * EDGE).abs() < 1e-12 * EDGE * EDGE);
    let first = s.first_fractured_grain.expect("the cube fractured");
    assert_eq!((first.grain, first.bonds_broken_by_then), (0, 4));
    assert_eq!(first.fragment_volume_fractions.len(), 2);
    assert!(first.fragment_volume_fractions.iter().all(|f| (f - 0.5).abs() < 1e-12));
}
