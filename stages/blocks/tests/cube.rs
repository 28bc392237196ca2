use bbm_blocks::{fill, quality, FillOptions};
use bbm_surface::TriMesh;

/// The exact (1000 µm)³ cube, 12 outward triangles.
pub fn cube(side: f64) -> TriMesh {
    let v: Vec<[f64; 3]> =
        (0..8).map(|i| [(i & 1) as f64 * side, ((i >> 1) & 1) as f64 * side, ((i >> 2) & 1) as f64 * side]).collect();
    let q = |a: u32, b: u32, c: u32, d: u32| [[a, b, c], [a, c, d]];
    let mut t = Vec::new();
    for f in [q(0, 2, 3, 1), q(4, 5, 7, 6), q(0, 1, 5, 4), q(2, 6, 7, 3), q(0, 4, 6, 2), q(1, 3, 7, 5)] {
        t.extend(f);
    }
    TriMesh { vertices: v, triangles: t }
}

#[test]
fn cube_fill_is_exact() {
    let c = cube(1000.0);
    assert!((c.signed_volume() - 1e9).abs() < 1e-3);
    let o = FillOptions::for_edge(120.0);
    let m = fill(&c, &o).unwrap();
    let q = quality::measure(&m.points, &m.tets, (30.0, 120.0));
    eprintln!("{:#?}", m.stats);
    eprintln!(
        "blocks {} edges {:.1}/{:.1}/{:.1} in-bounds {:.3} min dihedral {:.2} below10 {} ratio {:.3}",
        q.blocks,
        q.edge_min_um,
        q.edge_mean_um,
        q.edge_max_um,
        q.edges_in_bounds_fraction,
        q.min_dihedral_deg,
        q.blocks_below_10deg,
        q.min_volume_edge_ratio
    );
    eprintln!("{:?}", q.min_dihedral_histogram.counts);
    assert!((m.stats.union_volume_um3 - 1e9).abs() <= 1e-9 * 1e9);
}
