//! Build a [`Model`] from a scene file and its blocks file, validating every input with a
//! message that names the offending item.

use crate::body::{build_shape, Shape};
use crate::bond::{Bond, BondParams};
use crate::contact::{Contact, LinearParams};
use crate::error::SimError;
use crate::model::{Fix, Model, Params};
use crate::wall::{Wall, WallRole, WallShape, WallStiffness};
use bbm_contracts::blocks::{length_unit_to_m, BlocksFile};
use bbm_contracts::scene::{Damping, Region, SceneFile, Stage};
use bbm_contracts::summary::{BodyDensityScaling, BondSummary, NotBonded};
use nalgebra::{Point3, UnitQuaternion, Vector3};
use rayon::prelude::*;
use std::path::{Path, PathBuf};

type ShapeAndPose = (Shape, Point3<f64>, UnitQuaternion<f64>);
/// Shared face being accumulated: (a, b, area m², area-weighted centroid m, area-weighted normal).
type FaceAcc = (u32, u32, f64, Vector3<f64>, Vector3<f64>);

/// Read and parse a scene file.
pub fn read_scene(path: &Path) -> Result<SceneFile, SimError> {
    let text =
        std::fs::read_to_string(path).map_err(|source| SimError::Io { path: path.display().to_string(), source })?;
    let scene: SceneFile = serde_json::from_str(&text).map_err(|source| SimError::Json {
        path: path.display().to_string(),
        what: "a scene (bbm-scene)",
        source,
    })?;
    if scene.format != "bbm-scene" {
        return Err(SimError::param("format", &scene.format, "must be \"bbm-scene\""));
    }
    Ok(scene)
}

/// Read and parse a blocks file.
pub fn read_blocks(path: &Path) -> Result<BlocksFile, SimError> {
    let text =
        std::fs::read_to_string(path).map_err(|source| SimError::Io { path: path.display().to_string(), source })?;
    let b: BlocksFile = serde_json::from_str(&text).map_err(|source| SimError::Json {
        path: path.display().to_string(),
        what: "a blocks file (bbm-blocks)",
        source,
    })?;
    Ok(b)
}

fn positive(key: &str, v: f64) -> Result<(), SimError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(SimError::param(key, v, "must be a positive finite number"))
    }
}

fn unit(key: &str, v: [f64; 3]) -> Result<Vector3<f64>, SimError> {
    let n = Vector3::from(v);
    let len = n.norm();
    if len.is_finite() && len > 0.0 {
        Ok(n / len)
    } else {
        Err(SimError::param(key, format!("{v:?}"), "must be a non-zero direction"))
    }
}

/// Check every scene parameter (not the blocks).
pub fn validate_scene(s: &SceneFile) -> Result<(), SimError> {
    let m = &s.materials;
    positive("materials.density_kg_per_m3", m.density_kg_per_m3)?;
    positive("materials.linear.modulus_pa", m.linear.modulus_pa)?;
    positive("materials.linear.stiffness_ratio", m.linear.stiffness_ratio)?;
    if !(m.linear.friction >= 0.0 && m.linear.friction.is_finite()) {
        return Err(SimError::param("materials.linear.friction", m.linear.friction, "must be >= 0"));
    }
    match (m.wall.normal_stiffness_n_per_m, m.wall.modulus_pa) {
        (Some(_), Some(_)) => {
            return Err(SimError::param(
                "materials.wall",
                "both normal_stiffness_n_per_m and modulus_pa",
                "give only one of them",
            ))
        }
        (Some(k), None) => positive("materials.wall.normal_stiffness_n_per_m", k)?,
        (None, Some(e)) => positive("materials.wall.modulus_pa", e)?,
        (None, None) => {}
    }
    positive("materials.wall.stiffness_ratio", m.wall.stiffness_ratio)?;
    if !(m.wall.plate_friction >= 0.0 && m.wall.plate_friction.is_finite()) {
        return Err(SimError::param("materials.wall.plate_friction", m.wall.plate_friction, "must be >= 0"));
    }
    if let Some(b) = &m.bond {
        bond_params(b).validate().map_err(|e| SimError::param("materials.bond", "", &e.to_string()))?;
    }
    if let Damping::Local { coefficient } = s.damping {
        if !(0.0..1.0).contains(&coefficient) {
            return Err(SimError::param("damping.coefficient", coefficient, "must be in [0, 1)"));
        }
    }
    if s.gravity_m_per_s2.iter().any(|g| !g.is_finite()) {
        return Err(SimError::param("gravity_m_per_s2", format!("{:?}", s.gravity_m_per_s2), "must be finite"));
    }
    positive("timestep.dt_factor", s.timestep.dt_factor)?;
    if let Some(dt) = s.timestep.fixed_dt_s {
        positive("timestep.fixed_dt_s", dt)?;
    }
    if !(s.density_scaling.is_finite() && s.density_scaling >= 1.0) {
        return Err(SimError::param("density_scaling", s.density_scaling, "must be >= 1 (1 = no scaling)"));
    }
    if let Some(f) = s.body_dt_floor_fraction {
        if !(f.is_finite() && f > 0.0 && f <= 1.0) {
            return Err(SimError::param(
                "body_dt_floor_fraction",
                f,
                "must be in (0, 1]: a fraction of the median block's critical step (leave it out for no per-body scaling)",
            ));
        }
    }
    if let Some(t) = s.initial_overlap_tolerance_m {
        if !(t.is_finite() && t >= 0.0) {
            return Err(SimError::param("initial_overlap_tolerance_m", t, "must be >= 0"));
        }
    }
    if let Some(p) = &s.walls.bottom_plate {
        unit("walls.bottom_plate.normal", p.normal)?;
    }
    if let Some(p) = &s.walls.top_plate {
        unit("walls.top_plate.normal", p.normal)?;
    }
    if let Some(mo) = &s.walls.mold {
        unit("walls.mold.axis_direction", mo.axis_direction)?;
        positive("walls.mold.radius_m", mo.radius_m)?;
    }
    if s.stages.is_empty() {
        return Err(SimError::param("stages", "[]", "give at least one stage (settle or load)"));
    }
    for (i, st) in s.stages.iter().enumerate() {
        if let Stage::Load { plate_speed_m_per_s, .. } = st {
            positive(&format!("stages[{i}].plate_speed_m_per_s"), *plate_speed_m_per_s)?;
            if s.walls.top_plate.is_none() {
                return Err(SimError::param(&format!("stages[{i}]"), "load", "a load stage needs walls.top_plate"));
            }
        }
    }
    if s.output.history_every_steps == 0 {
        return Err(SimError::param("output.history_every_steps", 0, "must be >= 1"));
    }
    Ok(())
}

/// Bond parameters from the scene's bond group.
pub fn bond_params(b: &bbm_contracts::scene::BondGroup) -> BondParams {
    BondParams {
        modulus_pa: b.modulus_pa,
        stiffness_ratio: b.stiffness_ratio,
        radius_multiplier: b.radius_multiplier,
        tensile_strength_pa: b.tensile_strength_pa,
        shear_strength_pa: b.shear_strength_pa,
    }
}

/// The bond parameters of one face under `rule`. The bond kernel sets R̄ = λ·√(A_face/π); the
/// `min_enclosing` rule (PFC's R̄ = λ·min(R_A, R_B)) is obtained by scaling λ for this face by
/// min(R_A, R_B)/√(A_face/π), so the face area (the new surface of a break) stays the face's.
/// A non-positive area or radius is passed through unscaled for `Bond::try_new` to report.
pub fn bond_params_for_face(
    bp: &BondParams,
    rule: bbm_contracts::scene::RadiusRule,
    face_area_m2: f64,
    radius_a_m: f64,
    radius_b_m: f64,
) -> BondParams {
    use bbm_contracts::scene::RadiusRule;
    match rule {
        RadiusRule::FaceArea => *bp,
        RadiusRule::MinEnclosing => {
            let r_star = (face_area_m2 / std::f64::consts::PI).sqrt();
            let r_min = radius_a_m.min(radius_b_m);
            if !(r_star.is_finite() && r_star > 0.0 && r_min.is_finite() && r_min > 0.0) {
                return *bp;
            }
            BondParams { radius_multiplier: bp.radius_multiplier * r_min / r_star, ..*bp }
        }
    }
}

/// The two lengths (m) whose sum L sets the bond's normal stiffness per area k̄n = Ē/L
/// ([`Bond::new`] takes them as `enclosing_radius_a_m`, `enclosing_radius_b_m`; nothing else
/// in the bond uses them), under `rule`:
/// - `enclosing_radii`: R_A, R_B, the blocks' minimal enclosing sphere radii (issue 7);
/// - `centroid_distance`: |(c − x_A)·n|, |(x_B − c)·n|, the blocks' centroids' distances to the
///   face plane through its centroid `c` along its normal `n` (need not be unit), so that
///   L = |(x_B − x_A)·n| when the centroids lie on either side: the spacing of the block
///   centres the bond spring spans, as R_A + R_B is for touching balls;
/// - `face_diameter`: √(A_face/π) each, L = 2√(A_face/π) (PFC 7 with a contact area set).
///
/// A degenerate result (zero distance, zero normal) is passed on for `Bond::try_new` to report.
#[allow(clippy::too_many_arguments)]
pub fn bond_stiffness_lengths(
    rule: bbm_contracts::scene::StiffnessLength,
    face_area_m2: f64,
    face_centroid: &Point3<f64>,
    face_normal: &Vector3<f64>,
    centroid_a: &Point3<f64>,
    centroid_b: &Point3<f64>,
    radius_a_m: f64,
    radius_b_m: f64,
) -> (f64, f64) {
    use bbm_contracts::scene::StiffnessLength;
    match rule {
        StiffnessLength::EnclosingRadii => (radius_a_m, radius_b_m),
        StiffnessLength::CentroidDistance => {
            let len = face_normal.norm();
            let n = face_normal / len;
            if !(len.is_finite() && len > 0.0) {
                return (f64::NAN, f64::NAN);
            }
            ((face_centroid - centroid_a).dot(&n).abs(), (centroid_b - face_centroid).dot(&n).abs())
        }
        StiffnessLength::FaceDiameter => {
            let r = (face_area_m2 / std::f64::consts::PI).sqrt();
            (r, r)
        }
    }
}

/// A built model with what the report needs about its construction.
pub struct Built {
    pub model: Model,
    pub blocks_path: PathBuf,
    pub n_grains: usize,
    pub bonds: Option<BondSummary>,
    /// Faces of every block (for frames), and the block → row map.
    pub faces: Vec<Vec<Vec<u32>>>,
    /// What the per-body density scaling did (scene key `body_dt_floor_fraction`), if on.
    pub body_scaling: Option<BodyDensityScaling>,
}

fn in_region(r: &Region, p: &Point3<f64>) -> bool {
    match r {
        Region::Box { min_m, max_m } => (0..3).all(|k| p[k] >= min_m[k] && p[k] <= max_m[k]),
        Region::HalfSpace { point_m, normal } => Vector3::from(*normal).dot(&(p - Point3::from(*point_m))) >= 0.0,
    }
}

/// Build the model of `scene` (whose file lies in `scene_dir`). `dt_factor` and `threads`
/// override the scene's values.
pub fn build(scene: &SceneFile, scene_dir: &Path, dt_factor: f64, threads: usize) -> Result<Built, SimError> {
    validate_scene(scene)?;
    let blocks_path = scene_dir.join(&scene.blocks_file);
    let bf = read_blocks(&blocks_path)?;
    if bf.format != "bbm-blocks" {
        return Err(SimError::param("blocks file format", &bf.format, "must be \"bbm-blocks\""));
    }
    let to_m = length_unit_to_m(&bf.length_unit).ok_or_else(|| SimError::LengthUnit(bf.length_unit.clone()))?;
    if bf.blocks.is_empty() {
        return Err(SimError::param("blocks", 0, "the blocks file has no block"));
    }
    let n_grains = bf.grains.len();
    for (i, b) in bf.blocks.iter().enumerate() {
        if b.id as usize != i {
            return Err(SimError::BadBlock {
                block: b.id,
                reason: format!("is at position {i}; ids must be 0, 1, 2, ... in order"),
            });
        }
        if b.grain as usize >= n_grains.max(1) && n_grains > 0 {
            return Err(SimError::BadBlock {
                block: b.id,
                reason: format!("names grain {} but there are {n_grains} grains", b.grain),
            });
        }
    }
    let built: Vec<Result<ShapeAndPose, SimError>> = bf
        .blocks
        .par_iter()
        .map(|b| {
            let v: Vec<Point3<f64>> = b.vertices.iter().map(|p| Point3::new(p[0], p[1], p[2]) * to_m).collect();
            build_shape(b.id, &v, &b.faces)
        })
        .collect();
    let mut shapes = Vec::with_capacity(built.len());
    let mut poses = Vec::with_capacity(built.len());
    for r in built {
        let (s, c, q) = r?;
        shapes.push(s);
        poses.push((c, q));
    }
    let m = &scene.materials;
    let fixes: Vec<Fix> = poses
        .iter()
        .map(|(c, _)| {
            scene
                .fixity
                .iter()
                .find(|f| in_region(&f.region, c))
                .map(|f| match f.velocity_m_per_s {
                    Some(v) => Fix::Velocity(Vector3::from(v)),
                    None => Fix::Fixed,
                })
                .unwrap_or(Fix::Free)
        })
        .collect();
    let wall_stiffness = match (m.wall.normal_stiffness_n_per_m, m.wall.modulus_pa) {
        (Some(k), _) => WallStiffness::Constant(k),
        (None, Some(e)) => WallStiffness::Modulus(e),
        (None, None) => WallStiffness::Modulus(70e9),
    };
    let mut walls = Vec::new();
    let plate = |name: &str, role, p: &bbm_contracts::scene::Plate| Wall {
        name: name.into(),
        role,
        shape: WallShape::Plane { point: Point3::from(p.point_m), normal: Vector3::from(p.normal).normalize() },
        velocity: Vector3::zeros(),
        friction: m.wall.plate_friction,
        stiffness: wall_stiffness,
        stiffness_ratio: m.wall.stiffness_ratio,
    };
    if let Some(p) = &scene.walls.bottom_plate {
        walls.push(plate("bottom_plate", WallRole::BottomPlate, p));
    }
    if let Some(p) = &scene.walls.top_plate {
        walls.push(plate("top_plate", WallRole::TopPlate, p));
    }
    if let Some(mo) = &scene.walls.mold {
        walls.push(Wall {
            name: "mold".into(),
            role: WallRole::Mold,
            shape: WallShape::Cylinder {
                axis_point: Point3::from(mo.axis_point_m),
                axis: Vector3::from(mo.axis_direction).normalize(),
                radius: mo.radius_m,
            },
            velocity: Vector3::zeros(),
            friction: 0.0,
            stiffness: wall_stiffness,
            stiffness_ratio: m.wall.stiffness_ratio,
        });
    }
    // bonds on shared faces
    let mut bonds_summary = None;
    let mut bonded: Vec<Contact> = Vec::new();
    if let Some(bg) = &m.bond {
        let bp = bond_params(bg);
        let mut summary = BondSummary { shared_faces: bf.shared_faces.len(), ..Default::default() };
        // merge duplicate records of one pair (a polygon face split into triangles)
        let mut faces: Vec<FaceAcc> = Vec::new();
        let mut slot: std::collections::HashMap<(u32, u32), usize> = std::collections::HashMap::new();
        let nb = bf.blocks.len() as u32;
        for f in &bf.shared_faces {
            let reason = if f.a >= nb || f.b >= nb {
                Some(format!("names block {} but there are {nb} blocks", f.a.max(f.b)))
            } else if f.a == f.b {
                Some("a block cannot be bonded to itself".to_string())
            } else if bf.blocks[f.a as usize].grain != bf.blocks[f.b as usize].grain {
                Some("blocks of different grains are never bonded".to_string())
            } else if !(f.area.is_finite() && f.area > 0.0) {
                Some(format!("face area {} is not positive", f.area))
            } else {
                None
            };
            if let Some(reason) = reason {
                summary.not_bonded.push(NotBonded { a: f.a, b: f.b, reason });
                continue;
            }
            let (a, b, sign) = if f.a < f.b { (f.a, f.b, 1.0) } else { (f.b, f.a, -1.0) };
            let area = f.area * to_m * to_m;
            let c = Vector3::from(f.centroid) * to_m;
            let n = Vector3::from(f.normal) * sign;
            match slot.get(&(a, b)) {
                Some(&k) => {
                    let x = &mut faces[k];
                    x.3 = (x.3 * x.2 + c * area) / (x.2 + area);
                    x.4 += n * area;
                    x.2 += area;
                }
                None => {
                    slot.insert((a, b), faces.len());
                    faces.push((a, b, area, c, n * area));
                }
            }
        }
        faces.sort_by_key(|x| (x.0, x.1));
        for (a, b, area, c, n) in faces {
            let (ra, rb) = (shapes[a as usize].enclosing_radius_m, shapes[b as usize].enclosing_radius_m);
            let bp = bond_params_for_face(&bp, bg.radius_rule, area, ra, rb);
            let (la, lb) = bond_stiffness_lengths(
                bg.stiffness_length,
                area,
                &Point3::from(c),
                &n,
                &poses[a as usize].0,
                &poses[b as usize].0,
                ra,
                rb,
            );
            match Bond::try_new(Point3::from(c), n, area, la, lb, &bp) {
                Ok(bond) => {
                    let pa = nalgebra::Isometry3::from_parts(
                        nalgebra::Translation3::from(poses[a as usize].0.coords),
                        poses[a as usize].1,
                    );
                    let pb = nalgebra::Isometry3::from_parts(
                        nalgebra::Translation3::from(poses[b as usize].0.coords),
                        poses[b as usize].1,
                    );
                    let mut ct = Contact::new(a, b);
                    ct.bond = Some(bond.attached(&pa, &pb));
                    bonded.push(ct);
                    summary.bonds_created += 1;
                }
                Err(e) => summary.not_bonded.push(NotBonded { a, b, reason: e.to_string() }),
            }
        }
        bonds_summary = Some(summary);
    }
    let params = Params {
        linear: LinearParams {
            modulus_pa: m.linear.modulus_pa,
            stiffness_ratio: m.linear.stiffness_ratio,
            friction: m.linear.friction,
        },
        damping: match scene.damping {
            Damping::Local { coefficient } => coefficient,
            Damping::None => 0.0,
        },
        gravity: Vector3::from(scene.gravity_m_per_s2),
        dt_factor,
        fixed_dt_s: scene.timestep.fixed_dt_s,
        density_scaling: scene.density_scaling,
        bond: m.bond.as_ref().map(bond_params),
    };
    let faces: Vec<Vec<Vec<u32>>> = bf.blocks.iter().map(|b| b.faces.clone()).collect();
    let ids: Vec<u32> = bf.blocks.iter().map(|b| b.id).collect();
    let grains: Vec<u32> = bf.blocks.iter().map(|b| b.grain).collect();
    let min_r = shapes.iter().map(|s| s.enclosing_radius_m).fold(f64::INFINITY, f64::min);
    let mut model = Model::new(shapes, poses, ids, grains, m.density_kg_per_m3, fixes, walls, bonded, params, threads)?;
    model.linear_on_bonded_faces = m.linear.active_on_bonded_faces;
    let body_scaling = scene.body_dt_floor_fraction.map(|f| apply_body_dt_floor(&mut model, f));
    let tol = scene.initial_overlap_tolerance_m.unwrap_or(0.01 * min_r);
    if let Some((d, a, b)) = model.deepest_intergrain_overlap() {
        if d > tol {
            return Err(SimError::InitialOverlap {
                a: model.bodies[a].block_id,
                b: model.bodies[b].block_id,
                grain_a: model.bodies[a].grain,
                grain_b: model.bodies[b].grain,
                depth_m: d,
                tolerance_m: tol,
            });
        }
    }
    for k in 0..model.walls.len() {
        let (d, blk) = model.wall_clearance(k);
        if d < -tol {
            return Err(SimError::WallInsideBlock {
                wall: model.walls[k].name.clone(),
                block: blk.unwrap_or(0),
                depth_m: -d,
                tolerance_m: tol,
            });
        }
    }
    Ok(Built { model, blocks_path, n_grains, bonds: bonds_summary, faces, body_scaling })
}

/// Gershgorin translational stiffness per world axis of a contact with normal `n` (as the
/// model's time-step gather).
fn gersh(n: &Vector3<f64>, kn: f64, ks: f64) -> Vector3<f64> {
    n.map(|x| kn * x * x + ks * (1.0 - x * x))
}

/// k·|r × e_i|² per world axis with the lever arm capped at `rmax` (as the model's gather).
fn rot_k(r: &Vector3<f64>, k: f64, rmax: f64) -> Vector3<f64> {
    let l2 = r.norm_squared();
    let r = if l2 > rmax * rmax { r * (rmax / l2.sqrt()) } else { *r };
    Vector3::new(r.y * r.y + r.z * r.z, r.x * r.x + r.z * r.z, r.x * r.x + r.y * r.y) * k
}

/// A body's a-priori critical time step, split by kind.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CriticalStep {
    /// √(m_inertial / max(K_tr, k_floor)), s.
    pub translation_s: f64,
    /// √(I_min / max(K_rot, k_floor,rot)), s.
    pub rotation_s: f64,
}

impl CriticalStep {
    pub fn min_s(&self) -> f64 {
        self.translation_s.min(self.rotation_s)
    }
}

/// Per-body a-priori stiffness sums (translational N/m, rotational N m/rad, per world axis) of
/// the model as it stands: its intact bonds at the current poses, summed with the formulas of
/// the model's time-step gather (Gershgorin: gersh(n, kn, ks) and k·|r × e|² + max(K̄t, K̄b)),
/// in contact order. With `linear_in_parallel` the linear part on each bonded face is counted
/// as if the face were compressed (kn += A·E/(R_A+R_B), ks += kn_l/κ): an upper bound on what
/// the gather will see once the loading closes the faces, so a block's step does not fall
/// back below its floor when it does. Without it this is exactly the model's first gather on
/// a bonded assembly at rest (no face compressed yet, no other contact), which the tests check.
/// With `walls`, a block whose bounding sphere reaches a wall also gets that wall's stiffest
/// contact (its `stiffness_floor` term, kn_w = E_w·A_max/R) added, on the world axes
/// gersh(n, kn_w, kn_w/κ_w) for a plane (kn_w for a cylinder) and kn_w·r_b² in rotation (the
/// gather's lever arm is capped at the bounding radius r_b): the plates carry the load.
pub fn a_priori_stiffness_sums(
    model: &Model,
    linear_in_parallel: bool,
    walls: bool,
) -> Vec<(Vector3<f64>, Vector3<f64>)> {
    let mut k = vec![(Vector3::zeros(), Vector3::zeros()); model.bodies.len()];
    let lp = &model.params.linear;
    for c in &model.contacts {
        let Some(bond) = c.bond.as_ref().filter(|b| b.is_intact()) else { continue };
        let (a, b) = (c.a as usize, c.b as usize);
        let g = bond.current_geometry(&model.bodies[a].pose, &model.bodies[b].pose);
        let (mut kn, mut ks) = bond.translational_stiffness_n_per_m();
        let (kt, kb) = bond.rotational_stiffness_nm_per_rad();
        if linear_in_parallel {
            let (sa, sb) = (&model.shapes[a], &model.shapes[b]);
            let kl = bond.face_area_m2() * lp.modulus_pa / (sa.enclosing_radius_m + sb.enclosing_radius_m);
            kn += kl;
            ks += kl / lp.stiffness_ratio;
        }
        let kmax = kn.max(ks);
        let krot = Vector3::repeat(kt.max(kb));
        let ktr = gersh(&g.normal, kn, ks);
        let ra = g.point.coords - model.bodies[a].pose.translation.vector;
        let rb = g.point.coords - model.bodies[b].pose.translation.vector;
        k[a].0 += ktr;
        k[a].1 += rot_k(&ra, kmax, model.shapes[a].bounding_radius_m) + krot;
        k[b].0 += ktr;
        k[b].1 += rot_k(&rb, kmax, model.shapes[b].bounding_radius_m) + krot;
    }
    if walls {
        for (i, (b, ki)) in model.bodies.iter().zip(k.iter_mut()).enumerate() {
            let s = &model.shapes[i];
            let x = b.pose.translation.vector;
            let rb = s.bounding_radius_m;
            for w in &model.walls {
                let kw = match w.stiffness {
                    WallStiffness::Constant(k) => k,
                    WallStiffness::Modulus(e) => e * s.max_face_area_m2 / s.enclosing_radius_m,
                };
                let ktr = match w.shape {
                    WallShape::Plane { point, normal } if normal.dot(&(x - point.coords)) <= rb => {
                        gersh(&normal, kw, kw / w.stiffness_ratio)
                    }
                    WallShape::Cylinder { axis_point, axis, radius } => {
                        let d = x - axis_point.coords;
                        if radius - (d - axis * axis.dot(&d)).norm() > rb {
                            continue;
                        }
                        Vector3::repeat(kw.max(kw / w.stiffness_ratio))
                    }
                    _ => continue,
                };
                ki.0 += ktr;
                ki.1 += Vector3::repeat(kw.max(kw / w.stiffness_ratio) * rb * rb);
            }
        }
    }
    k
}

/// The model's a-priori stiffness floor of a body (translational N/m, rotational N m/rad): the
/// linear contact of its largest face against an equal block, or its stiffest wall contact,
/// as `Model::new` sets it (the gather never uses less).
pub fn stiffness_floor(model: &Model, i: usize) -> (f64, f64) {
    let s = &model.shapes[i];
    let wall = model
        .walls
        .iter()
        .map(|w| match w.stiffness {
            WallStiffness::Constant(k) => k,
            WallStiffness::Modulus(e) => e * s.max_face_area_m2 / s.enclosing_radius_m,
        })
        .fold(0.0, f64::max);
    let k = (model.params.linear.modulus_pa * s.max_face_area_m2 / (2.0 * s.enclosing_radius_m)).max(wall);
    (k, k * s.bounding_radius_m * s.bounding_radius_m)
}

/// Every body's a-priori critical step ([`a_priori_stiffness_sums`] with the linear part in
/// parallel as the model evaluates it, the walls in reach, and the stiffness floor) with its
/// current inertial mass and inertia.
pub fn a_priori_critical_steps(model: &Model) -> Vec<CriticalStep> {
    let k = a_priori_stiffness_sums(model, model.linear_on_bonded_faces, true);
    model
        .bodies
        .iter()
        .enumerate()
        .map(|(i, b)| {
            let (kf, kfr) = stiffness_floor(model, i);
            CriticalStep {
                translation_s: (b.inertial_mass_kg / k[i].0.max().max(kf)).sqrt(),
                rotation_s: (b.inertia.min() / k[i].1.max().max(kfr)).sqrt(),
            }
        })
        .collect()
}

/// The smallest critical step among the free bodies and what sets it ("rotation of block 7").
fn limiting(model: &Model, steps: &[CriticalStep]) -> (f64, String) {
    let mut best = (f64::INFINITY, String::from("no free block"));
    for (b, s) in model.bodies.iter().zip(steps) {
        if !b.is_free() {
            continue;
        }
        for (dt, kind) in [(s.translation_s, "translation"), (s.rotation_s, "rotation")] {
            if dt < best.0 {
                best = (dt, format!("{kind} of block {}", b.block_id));
            }
        }
    }
    best
}

/// Per-body density scaling (PFC's sense of the term: each body's inertial mass is set so that
/// its critical step reaches a target). With Δt_t = √(m/K_tr), Δt_r = √(I_min/K_rot) a free
/// body's a-priori steps ([`a_priori_critical_steps`]) and Δt_f = `fraction` × the median over
/// the free bodies of min(Δt_t, Δt_r), the inertial mass is multiplied by (Δt_f/Δt_t)² where
/// Δt_t < Δt_f and the three principal inertias by (Δt_f/Δt_r)² where Δt_r < Δt_f, so that both
/// reach Δt_f; every other body is untouched, and gravity keeps acting on the real mass. The
/// automatic step then restarts at the next step from the new masses (no 5 % per step growth
/// from the old one). Fixed and prescribed-velocity bodies are never scaled (they do not set
/// the step). Returns what was done, for summary.json.
pub fn apply_body_dt_floor(model: &mut Model, fraction: f64) -> BodyDensityScaling {
    let before = a_priori_critical_steps(model);
    let mut mins: Vec<f64> =
        model.bodies.iter().zip(&before).filter(|(b, _)| b.is_free()).map(|(_, s)| s.min_s()).collect();
    mins.sort_by(f64::total_cmp);
    let free = mins.len();
    // no free block: nothing sets the step, nothing is scaled (and every figure stays finite for JSON)
    let median = mins.get(free / 2).copied().unwrap_or(0.0);
    let floor = fraction * median;
    let (mut limit_dt, limit_before) = limiting(model, &before);
    if free == 0 {
        limit_dt = 0.0;
    }
    let mut r = BodyDensityScaling {
        floor_fraction: fraction,
        median_dt_critical_s: median,
        floor_dt_s: floor,
        free_bodies: free,
        largest_mass_factor: 1.0,
        largest_inertia_factor: 1.0,
        dt_critical_before_s: limit_dt,
        limit_before,
        ..Default::default()
    };
    let (mut m0, mut m1, mut i0, mut i1) = (0.0, 0.0, 0.0, 0.0);
    for (b, s) in model.bodies.iter_mut().zip(&before) {
        m0 += b.inertial_mass_kg;
        i0 += b.inertia.sum();
        if b.is_free() {
            let mut scaled = false;
            if s.translation_s < floor {
                let f = (floor / s.translation_s).powi(2);
                b.inertial_mass_kg *= f;
                r.bodies_mass_scaled += 1;
                r.largest_mass_factor = r.largest_mass_factor.max(f);
                scaled = true;
            }
            if s.rotation_s < floor {
                let f = (floor / s.rotation_s).powi(2);
                b.inertia *= f;
                b.inv_inertia = b.inertia.map(|x| if x > 0.0 { 1.0 / x } else { 0.0 });
                r.bodies_inertia_scaled += 1;
                r.largest_inertia_factor = r.largest_inertia_factor.max(f);
                scaled = true;
            }
            r.bodies_scaled += usize::from(scaled);
        }
        m1 += b.inertial_mass_kg;
        i1 += b.inertia.sum();
    }
    r.added_inertial_mass_fraction = if m0 > 0.0 { (m1 - m0) / m0 } else { 0.0 };
    r.added_inertia_fraction = if i0 > 0.0 { (i1 - i0) / i0 } else { 0.0 };
    let after = a_priori_critical_steps(model);
    let (dt_after, limit_after) = limiting(model, &after);
    r.limit_after = limit_after;
    if free > 0 {
        r.dt_critical_after_s = dt_after;
        r.dt_gain = dt_after / limit_dt;
    } else {
        r.dt_gain = 1.0;
    }
    if r.bodies_scaled > 0 {
        // the automatic step restarts from the new masses at the next step (Model::choose_dt)
        model.dt_s = 0.0;
    }
    r
}
