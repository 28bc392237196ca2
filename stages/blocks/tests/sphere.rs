//! A sphere and a rough closed grain: union volume, edge bounds, quality, grading saving.

use bbm_blocks::geom::icosphere;
use bbm_blocks::{fill_sized, quality, FillOptions, Sizing};
use bbm_surface::TriMesh;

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
    q.blocks
}

#[test]
fn sphere_fills_to_its_volume() {
    check(&scaled(icosphere(3), |_| 400.0), 60.0, "sphere");
}

#[test]
fn rough_grain_fills_to_its_volume() {
    // A lumpy closed surface: radius modulated by low-order harmonics.
    let m = scaled(icosphere(3), |p| {
        400.0 * (1.0 + 0.15 * (3.0 * p[0]).sin() * (2.0 * p[1]).cos() + 0.1 * (4.0 * p[2]).sin())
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
