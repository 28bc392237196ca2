//! `--merge`: fused convex blocks are closed, exactly convex with planar faces, tile the grain
//! (volumes sum to it, interfaces cover every internal face), and are fewer than the tets.

use bbm_blocks::delaunay::orient;
use bbm_blocks::geom::icosphere;
use bbm_blocks::merge::{block_min_dihedral_deg, merge};
use bbm_blocks::output::{block_volume, blocks_file, GrainBlocks};
use bbm_blocks::{fill_sized, FillOptions, Sizing, TetMesh};
mod common;
use common::cube;
use std::collections::HashMap;

fn check_merged(t: &TetMesh, max_edge: f64, name: &str) -> (usize, usize) {
    let mg = merge(&t.points, &t.tets, max_edge);
    let nt = t.tets.len();
    // Every tet in exactly one block.
    let mut seen = vec![0u8; nt];
    for b in &mg.blocks {
        for &k in &b.tets {
            seen[k as usize] += 1;
        }
    }
    assert!(seen.iter().all(|&s| s == 1), "{name}: a tet is in no block or in two");
    let f = blocks_file(&[GrainBlocks { label: 1, mesh: t, surface_file: None, merged: Some(&mg) }]);
    assert_eq!(f.blocks.len(), mg.blocks.len());
    let mut vol = 0.0;
    for b in &f.blocks {
        // Closed 2-manifold: every directed edge once, with its reverse.
        let mut de: HashMap<(u32, u32), usize> = HashMap::new();
        for face in &b.faces {
            assert!(face.len() >= 3);
            for k in 0..face.len() {
                *de.entry((face[k], face[(k + 1) % face.len()])).or_default() += 1;
            }
        }
        for (&(a, c), &n) in &de {
            assert_eq!(n, 1, "{name}: block {} edge {a}-{c} twice", b.id);
            assert!(de.contains_key(&(c, a)), "{name}: block {} open at {a}-{c}", b.id);
        }
        // Planar faces and exact convexity: every vertex on or inside every face plane.
        for face in &b.faces {
            let [p, q, r] = [0, 1, 2].map(|k| b.vertices[face[k] as usize]);
            for &v in face {
                assert_eq!(orient(&p, &q, &r, &b.vertices[v as usize]), 0.0, "{name}: non-planar face");
            }
            for v in &b.vertices {
                assert!(orient(&p, &q, &r, v) <= 0.0, "{name}: block {} not convex", b.id);
            }
        }
        let v = block_volume(b);
        assert!(v > 0.0);
        vol += v;
    }
    let sv = t.stats.union_volume_um3;
    assert!((vol / sv - 1.0).abs() < 1e-9, "{name}: blocks {vol} vs tets {sv}");
    // Interfaces: their area is the internal tet faces' area between different blocks; normals unit.
    for s in &f.shared_faces {
        assert!(s.a < s.b && s.area > 0.0);
        let l = (s.normal[0].powi(2) + s.normal[1].powi(2) + s.normal[2].powi(2)).sqrt();
        assert!((l - 1.0).abs() < 1e-12);
    }
    let pair_area: f64 = f.shared_faces.iter().map(|s| s.area).sum();
    let owner: Vec<u32> = {
        let mut o = vec![0u32; nt];
        for (i, b) in mg.blocks.iter().enumerate() {
            for &k in &b.tets {
                o[k as usize] = i as u32;
            }
        }
        o
    };
    let mut faces: HashMap<[u32; 3], Vec<usize>> = HashMap::new();
    for (i, tv) in t.tets.iter().enumerate() {
        for fc in bbm_blocks::delaunay::FACE {
            let mut k = [tv[fc[0]], tv[fc[1]], tv[fc[2]]];
            k.sort_unstable();
            faces.entry(k).or_default().push(i);
        }
    }
    let mut between = 0.0;
    for (k, ts) in &faces {
        if ts.len() == 2 && owner[ts[0]] != owner[ts[1]] {
            let [a, b, c] = k.map(|i| t.points[i as usize]);
            let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
            let w = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
            let x = [u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]];
            between += 0.5 * (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt();
        }
    }
    assert!((pair_area / between - 1.0).abs() < 1e-9);
    let min_dih = mg.blocks.iter().map(|b| block_min_dihedral_deg(&t.points, &b.faces)).fold(180.0, f64::min);
    eprintln!(
        "{name}: {nt} tets -> {} blocks, {} interfaces, min dihedral {min_dih:.2}",
        mg.blocks.len(),
        mg.shared.len()
    );
    assert!(min_dih >= 10.0 - 1e-9);
    (nt, mg.blocks.len())
}

#[test]
fn merged_blocks_are_convex_and_tile_the_grain() {
    let c = fill_sized(&cube(1000.0), Sizing::Blocks(6600), &FillOptions::for_edge(120.0)).unwrap();
    let (nt, nb) = check_merged(&c, c.stats.spacing_um / 0.9, "cube");
    assert!(nb < nt, "merging must reduce the cube's block count");

    let mut m = icosphere(3);
    for p in m.vertices.iter_mut() {
        let r = 250.0 * (1.0 + 0.15 * (3.0 * p[0]).sin() * (2.0 * p[1]).cos() + 0.1 * (4.0 * p[2]).sin());
        *p = [p[0] * r, p[1] * r, p[2] * r];
    }
    let g = fill_sized(&m, Sizing::EdgeUm(60.0), &FillOptions::for_edge(60.0)).unwrap();
    let (nt, nb) = check_merged(&g, 60.0, "rough");
    assert!(nb < nt, "merging must reduce the grain's block count");
}
