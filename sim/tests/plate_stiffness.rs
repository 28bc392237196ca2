//! A constant plate stiffness (`materials.wall.normal_stiffness_n_per_m`, the paper's calibrated
//! plate–block kn) must keep the time step usable: regression for the dt collapse found in the
//! sensitivity study (dt fell from 1.6e-7 s to 5e-11 s while the plate loaded a 600-block cube).
//! Root cause: a block touching the plate by a sliver overlap (depth ~1e-18 m) got a clipped
//! centroid far outside the block (cancellation in the fan volume sum), so the rotational
//! stiffness k·|r|² of that wall contact was wrong by orders of magnitude. docs/sim.md, "Time step".

mod common;

use bbm_sim::wall::{WallRole, WallShape};
use common::{blocks_file, build_model, cube_tets, tet_shared_faces};
use nalgebra::Vector3;
use serde_json::json;

const H_UM: f64 = 50.0;

/// 2×2×2 cubes of six Kuhn tetrahedra each (48 blocks, one bonded grain), between plates on
/// its faces, with a constant plate stiffness `kn` (N/m).
fn cube_scene(kn: f64) -> (bbm_contracts::blocks::BlocksFile, serde_json::Value) {
    let mut blocks = Vec::new();
    for c in 0..8u32 {
        let o = [H_UM * (c & 1) as f64, H_UM * ((c >> 1) & 1) as f64, H_UM * ((c >> 2) & 1) as f64];
        blocks.extend(cube_tets(6 * c, 0, o, H_UM));
    }
    let faces = tet_shared_faces(&blocks);
    let bf = blocks_file(blocks, "um", faces);
    let scene = json!({
        "materials": {"density_kg_per_m3": 2650.0, "bond": {},
                      "wall": {"normal_stiffness_n_per_m": kn}},
        "damping": {"kind": "local"},
        "gravity_m_per_s2": [0.0, 0.0, 0.0],
        "walls": {"bottom_plate": {"point_m": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0]},
                  "top_plate": {"point_m": [0.0, 0.0, 2.0 * H_UM * 1e-6], "normal": [0.0, 0.0, -1.0]}},
        "stages": [{"kind": "settle", "max_steps": 1}]
    });
    (bf, scene)
}

#[test]
fn constant_plate_stiffness_dt_collapse_keeps_dt_near_initial_while_loading() {
    for kn in [1e7, 5e7, 2e8] {
        let dir = tempfile::tempdir().unwrap();
        let (bf, scene) = cube_scene(kn);
        let mut m = build_model(dir.path(), &bf, scene, 1);
        let dt0 = m.dt_s;
        let top = m.wall_index(WallRole::TopPlate).unwrap();
        m.walls[top].velocity = Vector3::new(0.0, 0.0, -0.5);
        let mut dt_min = f64::INFINITY;
        let mut peak_force = 0.0_f64;
        for _ in 0..3000 {
            m.step().expect("stable");
            dt_min = dt_min.min(m.dt_s);
            peak_force = peak_force.max(m.wall_normal_force_n(top));
        }
        let travel = match m.walls[top].shape {
            WallShape::Plane { point, .. } => 2.0 * H_UM * 1e-6 - point.z,
            _ => unreachable!(),
        };
        assert!(travel > 0.0 && peak_force > 0.0, "the plate loaded the cube (kn {kn:e})");
        // The initial dt already holds the stiffest possible plate contact of every block (the
        // a-priori floor); loading may add bonds' and plates' stiffness sums on top, never more
        // than a factor of a few (docs/sim.md: dt stays above half the initial dt).
        assert!(dt_min >= 0.5 * dt0, "kn {kn:e} N/m: dt fell from {dt0:e} s to {dt_min:e} s");
    }
}
