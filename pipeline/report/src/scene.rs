//! Scene files for the paper's specimens, placed from a blocks file: the loading plates
//! touch the lowest and highest block vertices, the mold (optional) is a vertical cylinder.
//!
//! The plate geometry is read off the blocks, never guessed, so a pipeline can chain
//! `bbm-mesh` → `bbm-scene` → `bbm-simulate` on any specimen.

use bbm_contracts::blocks::{length_unit_to_m, BlocksFile};
use bbm_contracts::scene::{
    BondGroup, Damping, LinearGroup, Materials, Mold, Output, Plate, SceneFile, Stage, Timestep, WallGroup, Walls,
    SCENE_FORMAT_VERSION,
};

/// What can be wrong with a blocks file or the requested scene.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("blocks file has no block vertices: re-run bbm-mesh")]
    NoBlocks,
    #[error("blocks file length unit '{0}' is not one of m, mm, um")]
    Unit(String),
    #[error("{0}")]
    Param(String),
}

/// Choices for one specimen; SI units, paper Table 1 defaults.
#[derive(Debug, Clone)]
pub struct SceneOptions {
    pub blocks_file: String,
    pub density_kg_per_m3: f64,
    pub linear: LinearGroup,
    /// `None` = unbonded blocks.
    pub bond: Option<BondGroup>,
    pub wall: WallGroup,
    /// Mold radius, m; `None` = unconfined. The axis is vertical through the blocks' centre in x, y.
    pub mold_radius_m: Option<f64>,
    /// Stop loading at this plate displacement, m (as a fraction of the specimen height when negative is not allowed).
    pub max_displacement_m: f64,
    /// Stop loading when the force has dropped to this fraction of its peak (0 = never).
    pub stop_at_fraction_of_peak: f64,
    pub plate_speed_m_per_s: f64,
    pub settle_steps: u64,
    pub max_load_steps: u64,
    pub dt_factor: f64,
    pub density_scaling: f64,
    /// Per-body density scaling floor, a fraction of the median block's critical step (`None` = off).
    pub body_dt_floor_fraction: Option<f64>,
    pub gravity: bool,
    pub history_every_steps: u64,
    pub frame_every_steps: u64,
}

impl Default for SceneOptions {
    fn default() -> Self {
        SceneOptions {
            blocks_file: "blocks.json".into(),
            density_kg_per_m3: 2650.0,
            linear: LinearGroup::default(),
            bond: Some(BondGroup::default()),
            wall: WallGroup::default(),
            mold_radius_m: None,
            max_displacement_m: 1e-4,
            stop_at_fraction_of_peak: 0.5,
            plate_speed_m_per_s: 0.035,
            settle_steps: 2000,
            max_load_steps: 2_000_000,
            dt_factor: 0.8,
            density_scaling: 1.0,
            body_dt_floor_fraction: None,
            gravity: true,
            history_every_steps: 100,
            frame_every_steps: 0,
        }
    }
}

/// Bounding box of every block vertex, metres: (min, max) in (x, y, z).
pub fn blocks_bounds_m(blocks: &BlocksFile) -> Result<([f64; 3], [f64; 3]), SceneError> {
    let unit = length_unit_to_m(&blocks.length_unit).ok_or_else(|| SceneError::Unit(blocks.length_unit.clone()))?;
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for v in blocks.blocks.iter().flat_map(|b| b.vertices.iter()) {
        for k in 0..3 {
            lo[k] = lo[k].min(v[k] * unit);
            hi[k] = hi[k].max(v[k] * unit);
        }
    }
    if lo[0] > hi[0] {
        return Err(SceneError::NoBlocks);
    }
    Ok((lo, hi))
}

/// Build the scene: plates at the blocks' lowest and highest z, optional mold, a settle stage
/// (when gravity is on) then a load stage at the plate speed.
pub fn make_scene(blocks: &BlocksFile, opts: &SceneOptions) -> Result<SceneFile, SceneError> {
    if opts.density_kg_per_m3 <= 0.0 || opts.max_displacement_m <= 0.0 || opts.plate_speed_m_per_s <= 0.0 {
        return Err(SceneError::Param("density, max displacement and plate speed must be positive".into()));
    }
    if let Some(f) = opts.body_dt_floor_fraction {
        if !(f > 0.0 && f <= 1.0) {
            return Err(SceneError::Param(format!(
                "body dt floor fraction {f} must be in (0, 1] (a fraction of the median block's critical step)"
            )));
        }
    }
    let (lo, hi) = blocks_bounds_m(blocks)?;
    let centre = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
    let mold = match opts.mold_radius_m {
        Some(r) => {
            let needed = ((hi[0] - lo[0]).max(hi[1] - lo[1])) / 2.0;
            if r <= 0.0 {
                return Err(SceneError::Param(format!("mold radius {r} m must be positive")));
            }
            if r < needed * 0.5 {
                return Err(SceneError::Param(format!(
                    "mold radius {:.1} µm is far smaller than the specimen half-width {:.1} µm",
                    r * 1e6,
                    needed * 1e6
                )));
            }
            Some(Mold { axis_point_m: [centre[0], centre[1], lo[2]], axis_direction: [0.0, 0.0, 1.0], radius_m: r })
        }
        None => None,
    };
    let mut stages = Vec::new();
    if opts.gravity && opts.settle_steps > 0 {
        stages.push(Stage::Settle {
            max_steps: opts.settle_steps,
            min_steps: opts.settle_steps / 10,
            unbalanced_force_ratio: Some(1e-3),
            kinetic_energy_ratio: None,
        });
    }
    stages.push(Stage::Load {
        plate_speed_m_per_s: opts.plate_speed_m_per_s,
        max_displacement_m: Some(opts.max_displacement_m),
        stop_at_fraction_of_peak: (opts.stop_at_fraction_of_peak > 0.0).then_some(opts.stop_at_fraction_of_peak),
        max_steps: opts.max_load_steps,
        start_at_contact: true,
    });
    Ok(SceneFile {
        format: "bbm-scene".into(),
        format_version: SCENE_FORMAT_VERSION,
        blocks_file: opts.blocks_file.clone(),
        materials: Materials {
            density_kg_per_m3: opts.density_kg_per_m3,
            linear: opts.linear.clone(),
            bond: opts.bond.clone(),
            wall: opts.wall.clone(),
        },
        gravity_m_per_s2: if opts.gravity { [0.0, 0.0, -9.81] } else { [0.0; 3] },
        damping: Damping::Local { coefficient: 0.7 },
        walls: Walls {
            bottom_plate: Some(Plate { point_m: [centre[0], centre[1], lo[2]], normal: [0.0, 0.0, 1.0] }),
            top_plate: Some(Plate { point_m: [centre[0], centre[1], hi[2]], normal: [0.0, 0.0, -1.0] }),
            mold,
        },
        fixity: Vec::new(),
        stages,
        timestep: Timestep { dt_factor: opts.dt_factor, fixed_dt_s: None },
        output: Output {
            history_every_steps: opts.history_every_steps,
            frame_every_steps: opts.frame_every_steps,
            ..Output::default()
        },
        threads: None,
        initial_overlap_tolerance_m: None,
        density_scaling: opts.density_scaling,
        body_dt_floor_fraction: opts.body_dt_floor_fraction,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use bbm_contracts::blocks::{BlockRecord, BLOCKS_FORMAT_VERSION};

    fn one_tet_um() -> BlocksFile {
        BlocksFile {
            format: "bbm-blocks".into(),
            format_version: BLOCKS_FORMAT_VERSION,
            length_unit: "um".into(),
            grains: vec![],
            blocks: vec![BlockRecord {
                id: 0,
                grain: 0,
                vertices: vec![[0.0, 0.0, 10.0], [100.0, 0.0, 10.0], [0.0, 100.0, 10.0], [0.0, 0.0, 210.0]],
                faces: vec![vec![0, 2, 1], vec![0, 1, 3], vec![0, 3, 2], vec![1, 2, 3]],
            }],
            shared_faces: vec![],
        }
    }

    #[test]
    fn plates_touch_the_extreme_vertices_in_metres() {
        let s = make_scene(&one_tet_um(), &SceneOptions::default()).unwrap();
        let b = s.walls.bottom_plate.unwrap();
        let t = s.walls.top_plate.unwrap();
        assert!((b.point_m[2] - 10e-6).abs() < 1e-15 && (t.point_m[2] - 210e-6).abs() < 1e-15);
        assert_eq!(b.normal, [0.0, 0.0, 1.0]);
        assert_eq!(t.normal, [0.0, 0.0, -1.0]);
    }

    #[test]
    fn body_dt_floor_fraction_outside_0_1_is_refused_and_kept_otherwise() {
        for f in [0.0, 1.5, f64::NAN] {
            let opts = SceneOptions { body_dt_floor_fraction: Some(f), ..Default::default() };
            assert!(matches!(make_scene(&one_tet_um(), &opts), Err(SceneError::Param(_))), "{f} accepted");
        }
        let opts = SceneOptions { body_dt_floor_fraction: Some(0.75), ..Default::default() };
        assert_eq!(make_scene(&one_tet_um(), &opts).unwrap().body_dt_floor_fraction, Some(0.75));
        // off: the key is not written (scene files as before)
        let text = serde_json::to_string(&make_scene(&one_tet_um(), &SceneOptions::default()).unwrap()).unwrap();
        assert!(!text.contains("body_dt_floor_fraction"));
    }

    #[test]
    fn bad_mold_and_empty_blocks_are_refused() {
        let opts = SceneOptions { mold_radius_m: Some(1e-6), ..Default::default() };
        assert!(matches!(make_scene(&one_tet_um(), &opts), Err(SceneError::Param(_))));
        let mut empty = one_tet_um();
        empty.blocks.clear();
        assert!(matches!(make_scene(&empty, &SceneOptions::default()), Err(SceneError::NoBlocks)));
        let mut unit = one_tet_um();
        unit.length_unit = "furlong".into();
        assert!(matches!(make_scene(&unit, &SceneOptions::default()), Err(SceneError::Unit(_))));
    }
}
