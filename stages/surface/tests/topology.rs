//! Every grain surface is one closed, consistently oriented 2-manifold: random label
//! volumes (proptest) and the configurations known to break marching cubes.

use bbm_surface::spatial::self_intersections;
use bbm_surface::{grain_surfaces, GrainSurface, SurfaceOptions};
use bbm_volume::{Spacing, Volume};
use ndarray::Array3;
use proptest::prelude::*;

fn opts() -> SurfaceOptions {
    SurfaceOptions { min_voxels: 1, ..SurfaceOptions::default() }
}

fn assert_closed(g: &GrainSurface, what: &str) {
    let t = g.mesh.topology();
    assert!(t.is_watertight(), "{what} label {}: {t:?}", g.label);
    assert!(t.is_manifold(), "{what} label {}: {t:?}", g.label);
    assert_eq!(g.mesh.degenerate_triangles(0.0), 0, "{what} label {}: degenerate triangles", g.label);
    assert_eq!(g.mesh.duplicate_triangles(), 0, "{what} label {}: duplicate triangles", g.label);
    assert!(g.enclosed_volume_um3 > 0.0, "{what} label {}: volume {}", g.label, g.enclosed_volume_um3);
    // Closed orientable surfaces: χ = 2 (components − genus sum) is even and at most 2 per component.
    assert_eq!(g.euler_characteristic % 2, 0, "{what} label {}", g.label);
    assert!(g.euler_characteristic <= 2 * g.components as i64, "{what} label {}", g.label);
    let x = self_intersections(&g.mesh);
    assert!(x.is_empty(), "{what} label {}: {} self-intersecting triangle pairs", g.label, x.len());
}

fn all_closed(data: Array3<u32>, what: &str) -> Vec<GrainSurface> {
    let v = Volume::new(data, Spacing::isotropic(1.0));
    let out = grain_surfaces(&v, None, &opts()).unwrap();
    out.into_iter()
        .map(|(l, r)| {
            let g = r.unwrap_or_else(|e| panic!("{what} label {l}: {e}"));
            assert_closed(&g, what);
            g
        })
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 40, ..ProptestConfig::default() })]
    #[test]
    fn random_labels_give_closed_manifold_surfaces(cells in proptest::collection::vec(0u32..4, 6 * 6 * 6)) {
        let data = Array3::from_shape_vec((6, 6, 6), cells).unwrap();
        all_closed(data, "random 6^3");
    }

    #[test]
    fn random_binary_noise_with_unsmoothed_field_stays_closed(cells in proptest::collection::vec(0u32..2, 5 * 5 * 5)) {
        // sigma 0: the raw indicator, where every ambiguous face ties at the saddle.
        let data = Array3::from_shape_vec((5, 5, 5), cells).unwrap();
        let v = Volume::new(data, Spacing::isotropic(1.0));
        let o = SurfaceOptions { sigma_vox: 0.0, match_voxel_volume: false, ..opts() };
        for (l, r) in grain_surfaces(&v, None, &o).unwrap() {
            let g = r.unwrap_or_else(|e| panic!("label {l}: {e}"));
            assert_closed(&g, "raw 5^3");
        }
    }
}

#[test]
fn diagonal_voxel_pair_touching_at_a_corner_is_closed() {
    let mut d = Array3::zeros((2, 2, 2));
    d[[0, 0, 0]] = 1;
    d[[1, 1, 1]] = 1;
    let g = all_closed(d, "corner pair");
    assert_eq!(g.len(), 1);
}

#[test]
fn diagonal_voxel_pair_touching_at_an_edge_is_closed() {
    let mut d = Array3::zeros((1, 2, 2));
    d[[0, 0, 0]] = 1;
    d[[0, 1, 1]] = 1;
    all_closed(d, "edge pair");
}

#[test]
fn checkerboard_of_ambiguous_faces_is_closed() {
    let d = Array3::from_shape_fn((4, 4, 4), |(z, y, x)| u32::from((x + y + z) % 2 == 0));
    all_closed(d.clone(), "checkerboard smoothed");
    let v = Volume::new(d, Spacing::isotropic(1.0));
    let o = SurfaceOptions { sigma_vox: 0.0, match_voxel_volume: false, ..opts() };
    for (_, r) in grain_surfaces(&v, None, &o).unwrap() {
        assert_closed(&r.unwrap(), "checkerboard raw");
    }
}

#[test]
fn one_voxel_thin_plate_is_closed_and_one_piece() {
    let mut d = Array3::zeros((12, 12, 12));
    d.slice_mut(ndarray::s![2..10, 6, 2..10]).fill(1);
    let g = all_closed(d, "thin plate");
    assert_eq!(g[0].components, 1);
    assert_eq!(g[0].euler_characteristic, 2);
}

#[test]
fn one_voxel_thin_rod_and_neck_are_closed() {
    let mut d = Array3::zeros((14, 8, 8));
    d.slice_mut(ndarray::s![1..13, 4, 4]).fill(1);
    d.slice_mut(ndarray::s![1..4, 2..7, 2..7]).fill(2);
    d.slice_mut(ndarray::s![9..13, 2..7, 2..7]).fill(2);
    d.slice_mut(ndarray::s![4..9, 4, 4]).fill(2);
    all_closed(d, "rod and neck");
}

#[test]
fn hollow_shell_gives_two_surfaces_outer_and_inner() {
    let d = Array3::from_shape_fn((11, 11, 11), |(z, y, x)| {
        let r2 = (z as i64 - 5).pow(2) + (y as i64 - 5).pow(2) + (x as i64 - 5).pow(2);
        u32::from((9..=20).contains(&r2))
    });
    let g = all_closed(d, "shell");
    assert_eq!(g[0].components, 2);
    assert_eq!(g[0].euler_characteristic, 4);
}

#[test]
fn torus_has_euler_characteristic_zero() {
    let d = Array3::from_shape_fn((8, 20, 20), |(z, y, x)| {
        let (x, y, z) = (x as f64 - 9.5, y as f64 - 9.5, z as f64 - 3.5);
        let q = ((x * x + y * y).sqrt() - 6.0).powi(2) + z * z;
        u32::from(q < 2.5 * 2.5)
    });
    let g = all_closed(d, "torus");
    assert_eq!(g[0].euler_characteristic, 0);
}

#[test]
fn grain_at_the_volume_border_is_capped_and_flagged() {
    let d = Array3::from_shape_fn((10, 10, 10), |(z, _, _)| u32::from(z < 4));
    let g = all_closed(d, "border slab");
    assert!(g[0].touches_border);
    assert!(!g[0].warnings.is_empty());
}

#[test]
fn axis_order_zyx_maps_to_xyz_with_spacing_and_origin() {
    // A bar long along x (last array axis): the mesh must be long along x, positive volume.
    let mut d = Array3::zeros((6, 8, 20));
    d.slice_mut(ndarray::s![2..4, 2..6, 3..17]).fill(1);
    let mut v = Volume::new(d, Spacing { x_um: 2.0, y_um: 3.0, z_um: 5.0 });
    v.origin = bbm_volume::Origin { x_um: 100.0, y_um: 200.0, z_um: 300.0 };
    let g = grain_surfaces(&v, Some(&[1]), &opts()).unwrap().remove(0).1.unwrap();
    assert_closed(&g, "bar");
    let (lo, hi) = g.mesh.bounds();
    let ext: Vec<f64> = (0..3).map(|k| hi[k] - lo[k]).collect();
    // Voxel extents: 14 x 2 µm, 4 x 3 µm, 2 x 5 µm, rounded by the smoothing.
    assert!((ext[0] - 28.0).abs() < 3.0 && (ext[1] - 12.0).abs() < 3.0 && (ext[2] - 10.0).abs() < 5.0, "{ext:?}");
    let c = g.mesh.centroid();
    assert!((c[0] - (100.0 + 2.0 * 9.5)).abs() < 0.5, "{c:?}");
    assert!((c[1] - (200.0 + 3.0 * 3.5)).abs() < 0.5, "{c:?}");
    assert!((c[2] - (300.0 + 5.0 * 2.5)).abs() < 0.5, "{c:?}");
    assert!((g.enclosed_volume_um3 - g.voxel_volume_um3).abs() < 0.01 * g.voxel_volume_um3);
}

#[test]
fn absent_label_and_tiny_grain_give_typed_errors() {
    let mut d = Array3::zeros((6, 6, 6));
    d[[3, 3, 3]] = 5;
    let v = Volume::new(d, Spacing::isotropic(1.0));
    let e = bbm_surface::grain_surface(&v, 7, &SurfaceOptions::default()).unwrap_err();
    assert!(matches!(e, bbm_surface::SurfaceError::LabelAbsent { label: 7 }), "{e}");
    let e = bbm_surface::grain_surface(&v, 5, &SurfaceOptions::default()).unwrap_err();
    assert!(matches!(e, bbm_surface::SurfaceError::TooFewVoxels { voxels: 1, .. }), "{e}");
    assert!(e.to_string().contains("cannot be trusted"));
}

#[test]
fn close_border_off_cuts_the_surface_open_at_the_border() {
    let d =
        Array3::from_shape_fn((10, 10, 10), |(z, y, x)| u32::from(z < 4 && (2..8).contains(&y) && (2..8).contains(&x)));
    let v = Volume::new(d, Spacing::isotropic(2.0));
    let o = SurfaceOptions { close_border: false, ..opts() };
    let g = grain_surfaces(&v, None, &o).unwrap().remove(0).1.unwrap();
    let t = g.mesh.topology();
    assert!(g.touches_border);
    assert!(!g.watertight && t.boundary_edges > 0, "{t:?}");
    assert!(t.is_manifold(), "{t:?}");
    let (lo, _) = g.mesh.bounds();
    assert!(lo[2] >= 0.0, "nothing below the first voxel centre plane: {lo:?}");
    assert!(g.warnings.iter().any(|w| w.contains("cut open")));
}
