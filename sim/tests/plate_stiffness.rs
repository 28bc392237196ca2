//! A constant plate stiffness (`materials.wall.normal_stiffness_n_per_m`, the paper's calibrated
//! plate–block kn) must keep the time step usable: regression for the dt collapse found in the
//! sensitivity study (dt fell from 1.6e-7 s to 5e-11 s while the plate loaded a 600-block cube).
//! Root cause: a block touching the plate by a sliver overlap (depth ~1e-18 m) got a clipped
//! centroid far outside the block (cancellation in the fan volume sum), so the rotational
//! stiffness k·|r|² of that wall contact was wrong by orders of magnitude. docs/sim.md, "Time step".

mod common;

use bbm_sim::wall::{WallRole, WallShape};
use common::{build_model, tet_cube_scene};
use nalgebra::Vector3;

use common::TET_CUBE_CELL_UM as H_UM;

#[test]
fn constant_plate_stiffness_dt_collapse_keeps_dt_near_initial_while_loading() {
    for kn in [1e7, 5e7, 2e8] {
        let dir = tempfile::tempdir().unwrap();
        let (bf, scene) = tet_cube_scene(2, kn);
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
