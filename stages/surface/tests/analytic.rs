//! Accuracy of grain surfaces on analytic shapes (issue 4, "Accuracy").

mod common;
use bbm_surface::{grain_surface, SurfaceOptions};
use common::*;

fn check(shape: &dyn Shape, n: usize, h: f64, name: &str) {
    let vol = voxelise(shape, [n, n, n], h);
    let g = grain_surface(&vol, 1, &SurfaceOptions::default()).unwrap();
    let (mean, haus) = surface_errors(shape, &g.mesh);
    let dv = g.enclosed_volume_um3 / shape.volume() - 1.0;
    eprintln!(
        "{name}: tris {} mean {:.3} vox haus {:.3} vox dV {:.4} voxvol err {:.4} iso {:.3} sph {:.3}",
        g.triangles,
        mean / h,
        haus / h,
        dv,
        g.voxel_volume_um3 / shape.volume() - 1.0,
        g.iso,
        g.sphericity
    );
    assert!(g.watertight && g.manifold, "{name}: watertight {} manifold {}", g.watertight, g.manifold);
    assert_eq!(g.components, 1, "{name}");
    assert_eq!(g.euler_characteristic, 2, "{name}");
    assert!(g.enclosed_volume_um3 > 0.0, "{name}: outward normals give a positive volume");
    assert!(mean <= 0.25 * h, "{name}: mean distance {:.3} voxels > 0.25", mean / h);
    assert!(haus <= 1.0 * h, "{name}: Hausdorff {:.3} voxels > 1", haus / h);
    assert!(dv.abs() <= 0.01, "{name}: volume error {:.4} > 1%", dv);
}

#[test]
fn sphere_surface_is_accurate() {
    check(&Sphere { c: [16.3, 15.8, 16.1], r: 11.0 }, 33, 1.0, "sphere");
}

#[test]
fn sphere_with_anisotropic_free_spacing_scales_to_micrometres() {
    let h = 7.5;
    check(&Sphere { c: [16.3 * h, 15.8 * h, 16.1 * h], r: 10.0 * h }, 33, h, "sphere 7.5 um");
}

#[test]
fn ellipsoid_surface_is_accurate() {
    check(&Ellipsoid { c: [17.2, 16.9, 17.4], a: [14.0, 9.0, 6.5] }, 35, 1.0, "ellipsoid");
}

#[test]
fn cube_surface_is_accurate() {
    check(&Cuboid { c: [15.0, 15.0, 15.0], h: [9.5, 7.5, 8.5] }, 31, 1.0, "cube");
}

#[test]
fn rough_grain_surface_is_accurate() {
    check(&Rough { c: [18.2, 17.7, 18.4], r0: 12.0 }, 37, 1.0, "rough");
}
