//! Accuracy of the paper's calibration cube: (1000 µm)³ filled with about 6,600 blocks.

use bbm_blocks::output::{block_volume, blocks_file, GrainBlocks};
use bbm_blocks::{fill_sized, quality, FillOptions, Sizing};
mod common;
use common::cube;
use std::collections::HashMap;

#[test]
fn cube_6600_blocks_tile_exactly() {
    let c = cube(1000.0);
    assert!((c.signed_volume() - 1e9).abs() < 1e-3);
    let m = fill_sized(&c, Sizing::Blocks(6600), &FillOptions::for_edge(120.0)).unwrap();
    let n = m.tets.len();
    assert!((6600.0 * 0.9..6600.0 * 1.1).contains(&(n as f64)), "{n} blocks");
    // Union volume exact.
    assert!((m.stats.union_volume_um3 - 1e9).abs() <= 1e-9 * 1e9, "{}", m.stats.union_volume_um3);
    let q = quality::measure(&m.points, &m.tets, (30.0, 150.0));
    eprintln!("{:#?}\n{q:#?}", m.stats);
    assert!(q.min_dihedral_deg >= 10.0, "min dihedral {}", q.min_dihedral_deg);

    let f = blocks_file(&[GrainBlocks { label: 1, mesh: &m, surface_file: None, merged: None }]);
    assert_eq!(f.blocks.len(), n);
    // Blocks' own volumes (from their faces) sum to the grain volume, each positive.
    let vols: Vec<f64> = f.blocks.iter().map(block_volume).collect();
    assert!(vols.iter().all(|&v| v > 0.0));
    let sum: f64 = vols.iter().sum();
    assert!((sum - 1e9).abs() <= 1e-9 * 1e9);
    // Every face is either shared by exactly two blocks with identical vertices (matched),
    // or lies on the cube's boundary; boundary faces' area is the cube's area.
    let mut seen: HashMap<[[u64; 3]; 3], usize> = HashMap::new();
    let mut boundary_area = 0.0;
    for b in &f.blocks {
        for face in &b.faces {
            let mut k: Vec<[u64; 3]> = face.iter().map(|&i| b.vertices[i as usize].map(f64::to_bits)).collect();
            k.sort_unstable();
            *seen.entry([k[0], k[1], k[2]]).or_default() += 1;
        }
    }
    let mut n_shared = 0;
    for b in &f.blocks {
        for face in &b.faces {
            let mut k: Vec<[u64; 3]> = face.iter().map(|&i| b.vertices[i as usize].map(f64::to_bits)).collect();
            k.sort_unstable();
            match seen[&[k[0], k[1], k[2]]] {
                1 => {
                    let p: Vec<[f64; 3]> = face.iter().map(|&i| b.vertices[i as usize]).collect();
                    let on = (0..3).any(|ax| p.iter().all(|v| v[ax] == 0.0) || p.iter().all(|v| v[ax] == 1000.0));
                    assert!(on, "unmatched face inside the cube: {p:?}");
                    let u = [p[1][0] - p[0][0], p[1][1] - p[0][1], p[1][2] - p[0][2]];
                    let w = [p[2][0] - p[0][0], p[2][1] - p[0][1], p[2][2] - p[0][2]];
                    let c = [u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]];
                    boundary_area += 0.5 * (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
                }
                2 => n_shared += 1,
                k => panic!("face in {k} blocks"),
            }
        }
    }
    assert_eq!(n_shared / 2, f.shared_faces.len());
    assert!((boundary_area - 6e6).abs() < 1e-6 * 6e6, "{boundary_area}");
    for s in &f.shared_faces {
        assert!(s.a < s.b && s.area > 0.0);
        let l = (s.normal[0].powi(2) + s.normal[1].powi(2) + s.normal[2].powi(2)).sqrt();
        assert!((l - 1.0).abs() < 1e-12);
    }
}
