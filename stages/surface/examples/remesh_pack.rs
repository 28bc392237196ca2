//! Remesh every grain of a multi-grain pack and check each result: closed, manifold, no
//! self-intersection, volume kept. `cargo run --release -p bbm-surface --example remesh_pack -- [n] [grains] [edge_vox]`
use bbm_surface::remesh::{isotropic_remesh, RemeshOptions};
use bbm_surface::spatial::self_intersections;
use bbm_surface::{grain_surfaces, SurfaceOptions};

#[path = "pack.rs"]
#[allow(dead_code)]
mod pack;

fn main() {
    let a: Vec<f64> = std::env::args().skip(1).filter_map(|s| s.parse().ok()).collect();
    let n = a.first().copied().unwrap_or(128.0) as usize;
    let grains = a.get(1).copied().unwrap_or(20.0) as usize;
    let edge_vox = a.get(2).copied().unwrap_or(4.0);
    let v = pack::pack(n, grains, 11);
    let h = v.spacing.x_um;
    let out = grain_surfaces(&v, None, &SurfaceOptions { min_voxels: 1, ..Default::default() }).unwrap();
    let (mut bad, mut worst_dv) = (0, 0.0f64);
    for (l, g) in out {
        let g = g.unwrap();
        let r = isotropic_remesh(&g.mesh, edge_vox * h, &RemeshOptions::default()).unwrap();
        let t = r.topology();
        let si = self_intersections(&r).len();
        let dv = r.signed_volume() / g.enclosed_volume_um3 - 1.0;
        worst_dv = worst_dv.max(dv.abs());
        let ok = t.is_watertight()
            && t.is_manifold()
            && si == 0
            && dv.abs() <= 0.005
            && t.euler_characteristic == g.euler_characteristic;
        if !ok {
            bad += 1;
            println!(
                "grain {l}: border {} {} -> {} tris, {t:?}, self-intersections {si}, dV {dv:.4}",
                g.touches_border,
                g.triangles,
                r.triangles.len()
            );
        }
    }
    println!(
        "{grains} grains at edge {edge_vox} voxels: {bad} failed checks, worst volume change {:.4}%",
        100.0 * worst_dv
    );
}
