//! Search random 7³ label volumes (values 0..3, 2 µm voxels) for grains the remesh refuses, or
//! whose volume it changes by over 0.5%, at a given target edge (EVERY=1: check every operation): `cargo run --release -p bbm-surface --example find_refusal EDGE_UM SEEDS`.
use bbm_surface::remesh::{isotropic_remesh, RemeshOptions};
use bbm_surface::{grain_surfaces, SurfaceOptions};
use bbm_volume::{Spacing, Volume};
use ndarray::Array3;
use rand::{Rng, SeedableRng};

fn main() {
    let args: Vec<f64> = std::env::args().skip(1).filter_map(|a| a.parse().ok()).collect();
    let edge = args.first().copied().unwrap_or(3.7);
    let seeds = args.get(1).copied().unwrap_or(200.0) as u64;
    let mut bad = 0;
    for seed in 0..seeds {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let cells: Vec<u32> = (0..343).map(|_| rng.gen_range(0..3)).collect();
        let v = Volume::new(Array3::from_shape_vec((7, 7, 7), cells.clone()).unwrap(), Spacing::isotropic(2.0));
        let o = SurfaceOptions { min_voxels: 1, ..SurfaceOptions::default() };
        for (l, g) in grain_surfaces(&v, None, &o).unwrap() {
            let g = g.unwrap();
            let every = std::env::var("EVERY").is_ok();
            let ro = RemeshOptions { check_every_operation: every, ..RemeshOptions::default() };
            let why = match isotropic_remesh(&g.mesh, edge, &ro) {
                Err(e) => Some(e.to_string()),
                Ok(r) => {
                    let dv = r.signed_volume() / g.enclosed_volume_um3 - 1.0;
                    (dv.abs() > 0.005).then(|| format!("volume change {dv:.4}"))
                }
            };
            if let Some(why) = why {
                bad += 1;
                println!("seed {seed} label {l}: {why}");
                if bad == 1 {
                    println!("cells {cells:?}");
                }
            }
        }
    }
    println!("{bad} refusals in {seeds} volumes");
}
