//! A sphere and a rough closed grain: union volume, edge bounds, quality, grading saving.

use bbm_blocks::geom::icosphere;
use bbm_blocks::TetMesh;
use bbm_blocks::{fill_sized, quality, FillOptions, Sizing};
use bbm_surface::TriMesh;
use std::collections::HashMap;

/// The blocks tile the surface: every tet positive, every face in one or two tets, and the
/// faces in one tet are exactly the (refined) surface triangles, outward.
fn check_tiling(t: &TetMesh) {
    let mut faces: HashMap<[u32; 3], (usize, [u32; 3])> = HashMap::new();
    for tv in &t.tets {
        let p = tv.map(|i| t.points[i as usize]);
        assert!(bbm_blocks::delaunay::orient(&p[0], &p[1], &p[2], &p[3]) > 0.0, "inverted block {tv:?}");
        for f in bbm_blocks::delaunay::FACE {
            let o = [tv[f[0]], tv[f[1]], tv[f[2]]];
            let mut k = o;
            k.sort_unstable();
            let e = faces.entry(k).or_insert((0, o));
            e.0 += 1;
        }
    }
    let mut boundary = 0;
    for (k, (n, _)) in &faces {
        assert!(*n <= 2, "face {k:?} in {n} blocks");
        if *n == 1 {
            boundary += 1;
        }
    }
    assert_eq!(boundary, t.surface.triangles.len(), "boundary faces vs surface triangles");
    for tr in &t.surface.triangles {
        let mut k = *tr;
        k.sort_unstable();
        let (n, o) = faces.get(&k).expect("surface triangle is a block face");
        assert_eq!(*n, 1);
        // Same cyclic order as the outward surface triangle.
        let r = (0..3).any(|s| [o[s], o[(s + 1) % 3], o[(s + 2) % 3]] == *tr);
        assert!(r, "surface triangle {tr:?} is not an outward block face");
    }
}

fn scaled(mut m: TriMesh, f: impl Fn([f64; 3]) -> f64) -> TriMesh {
    for p in m.vertices.iter_mut() {
        let r = f(*p);
        *p = [p[0] * r, p[1] * r, p[2] * r];
    }
    m
}

fn check(m: &TriMesh, edge: f64, name: &str) -> usize {
    let v = m.signed_volume();
    let t = fill_sized(m, Sizing::EdgeUm(edge), &FillOptions::for_edge(edge)).unwrap();
    let q = quality::measure(&t.points, &t.tets, (edge / 3.0, edge));
    eprintln!(
        "{name}: {} blocks, edges {:.1}/{:.1}/{:.1}, in bounds {:.3}, min dihedral {:.2}, stats {:?}",
        q.blocks, q.edge_min_um, q.edge_mean_um, q.edge_max_um, q.edges_in_bounds_fraction, q.min_dihedral_deg, t.stats
    );
    assert!(
        (t.stats.union_volume_um3 / v - 1.0).abs() < 0.01,
        "{name}: union {} vs surface {v}",
        t.stats.union_volume_um3
    );
    assert!(q.min_dihedral_deg >= 10.0, "{name}: min dihedral {}", q.min_dihedral_deg);
    assert!(q.edges_in_bounds_fraction >= 0.95, "{name}: {} of edges in [edge/3, edge]", q.edges_in_bounds_fraction);
    check_tiling(&t);
    q.blocks
}

/// Regression: blocks with all four vertices on the surface (two nearly coplanar surface
/// triangles over a convex edge) survived vertex perturbation, which moves interior vertices
/// only (column3 at 60 µm: 27 of 32,117 blocks under 10°). This coarse lumpy surface (320
/// triangles refined to 80 µm) left such slivers after perturbation (checked before the flips
/// existed); its Delaunay blocks include slivers, and the flips, smoothing, interior insertions
/// (and perturbation, if needed) must leave none, and keep the tiling exact.
#[test]
fn surface_vertex_slivers_are_removed() {
    let mut m = icosphere(2);
    for p in m.vertices.iter_mut() {
        let r = 300.0 * (1.0 + 0.2 * (3.0 * p[0]).sin() * (2.0 * p[1]).cos() + 0.12 * (4.0 * p[2]).sin());
        *p = [p[0] * r, p[1] * r, p[2] * r];
    }
    let t = fill_sized(&m, Sizing::EdgeUm(80.0), &FillOptions::for_edge(80.0)).unwrap();
    let q = quality::measure(&t.points, &t.tets, (80.0 / 3.0, 80.0));
    eprintln!("{:?}\nmin dihedral {:.2}", t.stats, q.min_dihedral_deg);
    assert!(
        t.stats.slivers_before_flips > 0,
        "the reproducer's Delaunay blocks have no sliver any more: pick another surface"
    );
    assert_eq!(q.blocks_below_10deg, 0, "min dihedral {}", q.min_dihedral_deg);
    assert!((t.stats.union_volume_um3 / m.signed_volume() - 1.0).abs() < 1e-12);
    check_tiling(&t);
}

#[test]
fn sphere_fills_to_its_volume() {
    // r = 340 µm: the icosphere's edges (47-56 µm) are within the bounds, as a surface remeshed
    // to the block size is; edges of blocks must then stay within [edge/3, edge] (95 %).
    check(&scaled(icosphere(3), |_| 340.0), 60.0, "sphere");
}

#[test]
fn rough_grain_fills_to_its_volume() {
    // A lumpy closed surface: radius modulated by low-order harmonics.
    let m = scaled(icosphere(3), |p| {
        // 13 % of this surface's edges are above 60 µm (the lumps stretch it).
        340.0 * (1.0 + 0.15 * (3.0 * p[0]).sin() * (2.0 * p[1]).cos() + 0.1 * (4.0 * p[2]).sin())
    });
    check(&m, 60.0, "rough");
}

#[test]
fn grading_saves_blocks() {
    let m = scaled(icosphere(3), |_| 450.0);
    let uniform = fill_sized(&m, Sizing::EdgeUm(50.0), &FillOptions::for_edge(50.0)).unwrap();
    let mut o = FillOptions::for_edge(50.0);
    o.grade = true;
    let graded = fill_sized(&m, Sizing::EdgeUm(50.0), &o).unwrap();
    let qg = quality::measure(&graded.points, &graded.tets, (10.0, 100.0));
    eprintln!(
        "uniform {} graded {} blocks, graded min dihedral {:.2}",
        uniform.tets.len(),
        graded.tets.len(),
        qg.min_dihedral_deg
    );
    assert!(graded.tets.len() < uniform.tets.len());
    assert!((graded.stats.union_volume_um3 / m.signed_volume() - 1.0).abs() < 1e-9);
}
