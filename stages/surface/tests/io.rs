//! STL and PLY round trips, units, atomic writes and validation on read.

use bbm_surface::io::*;
use bbm_surface::{grain_surface, SurfaceError, SurfaceOptions, TriMesh};
use bbm_volume::{Spacing, Volume};
use ndarray::Array3;

fn grain() -> TriMesh {
    let d = Array3::from_shape_fn((12, 12, 12), |(z, y, x)| {
        let r2 = (z as f64 - 5.7).powi(2) + (y as f64 - 6.1).powi(2) + (x as f64 - 5.9).powi(2);
        u32::from(r2 < 16.0)
    });
    grain_surface(&Volume::new(d, Spacing::isotropic(12.5)), 1, &SurfaceOptions::default()).unwrap().mesh
}

#[test]
fn stl_round_trip_welds_vertices_and_keeps_topology_and_volume() {
    let m = grain();
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("g.stl");
    write_stl(&m, &p).unwrap();
    let r = read_stl(&p, &ReadOptions { validate: true }).unwrap();
    assert_eq!(r.triangles.len(), m.triangles.len());
    assert_eq!(r.vertices.len(), m.vertices.len());
    assert!((r.signed_volume() / m.signed_volume() - 1.0).abs() < 1e-5);
    let bytes = std::fs::read(&p).unwrap();
    assert!(String::from_utf8_lossy(&bytes[..80]).contains("length_unit um"));
    // No temporary file left behind.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}

#[test]
fn ply_round_trip_is_exact_in_both_encodings() {
    let m = grain();
    let dir = tempfile::tempdir().unwrap();
    for f in [PlyFormat::BinaryLittleEndian, PlyFormat::Ascii] {
        let p = dir.path().join("g.ply");
        write_ply(&m, &p, f).unwrap();
        let r = read_ply(&p, &ReadOptions { validate: true }).unwrap();
        assert_eq!(r, m, "{f:?}");
        assert!(String::from_utf8_lossy(&std::fs::read(&p).unwrap()).contains("comment length_unit um"));
    }
}

#[test]
fn validation_rejects_an_open_mesh_with_a_typed_error() {
    let mut m = grain();
    m.triangles.pop();
    let bytes = stl_bytes(&m);
    let e = parse_stl(&bytes, "open.stl", &ReadOptions { validate: true }).unwrap_err();
    assert!(matches!(e, SurfaceError::NotClosed { boundary_edges: 3, .. }), "{e}");
    assert!(parse_stl(&bytes, "open.stl", &ReadOptions::default()).is_ok());
    // Flipped triangle: inconsistent winding.
    let mut m = grain();
    m.triangles[0].swap(1, 2);
    let e = parse_ply(&ply_bytes(&m, PlyFormat::Ascii), "flip.ply", &ReadOptions { validate: true }).unwrap_err();
    assert!(matches!(e, SurfaceError::NotClosed { misoriented_edges: 3, .. }), "{e}");
}

#[test]
fn truncated_files_give_format_errors() {
    let m = grain();
    let b = stl_bytes(&m);
    assert!(matches!(parse_stl(&b[..b.len() - 7], "t.stl", &ReadOptions::default()), Err(SurfaceError::Format { .. })));
    let b = ply_bytes(&m, PlyFormat::BinaryLittleEndian);
    assert!(matches!(parse_ply(&b[..b.len() - 7], "t.ply", &ReadOptions::default()), Err(SurfaceError::Format { .. })));
    assert!(matches!(parse_ply(b"nonsense", "t.ply", &ReadOptions::default()), Err(SurfaceError::Format { .. })));
}

#[test]
fn write_into_a_missing_folder_fails_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("missing").join("g.stl");
    assert!(matches!(write_stl(&grain(), &p), Err(SurfaceError::Io { .. })));
}

#[test]
fn topology_counts_edges_of_hand_made_meshes() {
    // Tetrahedron: closed, χ = 2; minus one face: 3 boundary edges; two tetrahedra sharing a
    // vertex: a pinched vertex.
    let v = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let t = vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]];
    let tet = TriMesh { vertices: v.clone(), triangles: t.clone() };
    let s = tet.topology();
    assert!(s.is_watertight() && s.is_manifold(), "{s:?}");
    assert_eq!((s.edges, s.euler_characteristic, s.components), (6, 2, 1));
    assert!(tet.signed_volume() > 0.0);
    let open = TriMesh { vertices: v.clone(), triangles: t[..3].to_vec() };
    let s = open.topology();
    assert_eq!((s.boundary_edges, s.nonmanifold_vertices), (3, 0), "{s:?}");
    let mut v2 = v.clone();
    v2.extend([[0.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]].iter().skip(1));
    v2.push([0.0, 0.0, -1.0]);
    let t2: Vec<[u32; 3]> = t.iter().copied().chain([[0, 4, 5], [0, 6, 4], [0, 5, 6], [4, 6, 5]]).collect();
    let s = TriMesh { vertices: v2, triangles: t2 }.topology();
    assert_eq!(s.nonmanifold_vertices, 1, "{s:?}");
    assert_eq!(s.boundary_edges + s.nonmanifold_edges + s.misoriented_edges, 0, "{s:?}");
    let mut flipped = tet.clone();
    flipped.triangles[0] = [0, 1, 2];
    assert_eq!(flipped.topology().misoriented_edges, 3);
}
