//! Bad surfaces are refused upfront with a typed error that says what is wrong.

use bbm_blocks::{fill_sized, BlocksError, FillOptions, Sizing};
mod common;
use common::cube_at;

/// Regression: boundary recovery ran > 10 minutes on a self-intersecting surface. A closed,
/// consistently oriented surface made of two interpenetrating boxes (every edge in exactly two
/// triangles, positive volume, so it passes the closedness check) must be refused before any
/// meshing, naming crossing triangles.
#[test]
fn self_intersecting_surface_is_refused_before_recovery() {
    let mut m = cube_at([0.0; 3], 300.0);
    let b = cube_at([150.0, 100.0, 120.0], 300.0);
    let n = m.vertices.len() as u32;
    m.vertices.extend(b.vertices);
    m.triangles.extend(b.triangles.iter().map(|t| t.map(|v| v + n)));
    bbm_blocks::fill::check_closed(&m).expect("the test surface is closed and oriented");
    let e = fill_sized(&m, Sizing::EdgeUm(40.0), &FillOptions::for_edge(40.0)).unwrap_err();
    match &e {
        BlocksError::SelfIntersecting { crossings, first, .. } => {
            assert!(*crossings > 0);
            assert!(first.contains("crosses"), "{first}");
        }
        other => panic!("expected SelfIntersecting, got {other}"),
    }
    eprintln!("{e}");
    assert!(e.to_string().contains("intersects itself"), "{e}");

    // Pushing one vertex of a box through the opposite face folds the surface.
    let mut f = cube_at([0.0; 3], 300.0);
    f.vertices[7] = [150.0, 150.0, -100.0];
    assert!(f.signed_volume() > 0.0);
    bbm_blocks::fill::check_closed(&f).expect("still closed and of positive volume");
    let e = fill_sized(&f, Sizing::EdgeUm(40.0), &FillOptions::for_edge(40.0)).unwrap_err();
    eprintln!("{e}");
    assert!(matches!(e, BlocksError::SelfIntersecting { .. }), "{e}");
    // The same boxes apart are fine.
    let ok = cube_at([0.0; 3], 300.0);
    assert!(bbm_blocks::fill::check_self_intersection(&ok).is_ok());
}

/// Regression: a grain thinner than the blocks (a 1000 × 1000 × 1 µm plate at 60 µm) is all
/// slivers; the sliver stage spent 43 s (release) hill-climbing each of them. With thousands of
/// slivers left after the flips the costly moves (smoothing, insertion, perturbation) are
/// skipped: the plate is filled, exactly, and its slivers are reported, not fought.
#[test]
fn plate_thinner_than_the_blocks_skips_costly_sliver_work() {
    let mut m = cube_at([0.0; 3], 1000.0);
    for p in m.vertices.iter_mut() {
        p[2] *= 0.001;
    }
    let t = fill_sized(&m, Sizing::EdgeUm(60.0), &FillOptions::for_edge(60.0)).unwrap();
    let q = bbm_blocks::quality::measure(&t.points, &t.tets, (20.0, 60.0));
    assert!((t.stats.union_volume_um3 / m.signed_volume() - 1.0).abs() < 1e-12);
    assert!(q.blocks_below_10deg > t.tets.len() / 2, "a 1 µm plate cannot have good 60 µm blocks");
    assert_eq!(t.stats.sliver_insertions, 0);
    assert_eq!(t.stats.perturbation_rounds, 0);
    assert_eq!(t.stats.perturbed_vertices, 0);
}

/// A lattice jitter outside [0, MAX_LATTICE_JITTER] is refused by the library itself (not only by
/// bbm-mesh's flag), with the value and the range; the range's ends are accepted.
#[test]
fn lattice_jitter_out_of_range_is_refused() {
    let m = cube_at([0.0; 3], 300.0);
    for bad in [-0.01, bbm_blocks::MAX_LATTICE_JITTER + 0.01, f64::NAN] {
        let mut o = FillOptions::for_edge(100.0);
        o.jitter = bad;
        let e = fill_sized(&m, Sizing::EdgeUm(100.0), &o).unwrap_err();
        assert!(matches!(e, BlocksError::BadJitter { .. }), "{bad}: {e}");
        assert!(e.to_string().contains("lattice jitter"), "{e}");
    }
    for ok in [0.0, bbm_blocks::MAX_LATTICE_JITTER] {
        let mut o = FillOptions::for_edge(100.0);
        o.jitter = ok;
        let t = fill_sized(&m, Sizing::EdgeUm(100.0), &o).unwrap();
        assert!((t.stats.union_volume_um3 / m.signed_volume() - 1.0).abs() < 1e-9, "{ok}");
    }
}
