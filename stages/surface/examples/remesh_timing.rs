//! Time marching cubes and isotropic remeshing of one large grain (about 200k triangles)
//! to a 60 µm edge: `cargo run --release -p bbm-surface --example remesh_timing [radius_vox] [voxel_um]`.
use bbm_surface::remesh::{isotropic_remesh, RemeshOptions};
use bbm_surface::{grain_surface, SurfaceOptions};
use bbm_volume::{Spacing, Volume};
use ndarray::Array3;
use std::time::Instant;

fn main() {
    let args: Vec<f64> = std::env::args().skip(1).filter_map(|a| a.parse().ok()).collect();
    let r = args.first().copied().unwrap_or(64.0);
    let h = args.get(1).copied().unwrap_or(6.0);
    let n = (2.0 * r + 8.0) as usize;
    let c = n as f64 / 2.0 - 0.3;
    let d = Array3::from_shape_fn((n, n, n), |(z, y, x)| {
        let (x, y, z) = (x as f64 - c, y as f64 - c, z as f64 - c);
        let q = (x * x / 1.0 + y * y / 0.8 + z * z / 0.6).sqrt();
        let rough = 1.0 + 0.05 * ((x * 0.2).sin() * (y * 0.17).cos() + (z * 0.23).sin());
        u32::from(q < r * rough)
    });
    let v = Volume::new(d, Spacing::isotropic(h));
    let t0 = Instant::now();
    let g = grain_surface(&v, 1, &SurfaceOptions::default()).unwrap();
    let t_mc = t0.elapsed().as_secs_f64();
    let mut best = f64::INFINITY;
    let mut out = None;
    for _ in 0..3 {
        let t1 = Instant::now();
        let m = isotropic_remesh(&g.mesh, 60.0, &RemeshOptions::default()).unwrap();
        best = best.min(t1.elapsed().as_secs_f64());
        out = Some(m);
    }
    let m = out.unwrap();
    let t = m.topology();
    println!(
        "grain: {} voxels, surface {} triangles in {:.3} s (incl. smoothing, volume match); remesh to 60 um: {} triangles, \
         best of 3 {:.3} s; watertight {} manifold {} volume change {:.4}%",
        g.voxels,
        g.triangles,
        t_mc,
        m.triangles.len(),
        best,
        t.is_watertight(),
        t.is_manifold(),
        100.0 * (m.signed_volume() / g.enclosed_volume_um3 - 1.0)
    );
}
