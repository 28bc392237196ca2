//! Shapes shared by the integration tests.

use bbm_surface::TriMesh;

/// Closed, outward (side µm)³ box with its lowest corner at `o`, 12 triangles.
pub fn cube_at(o: [f64; 3], side: f64) -> TriMesh {
    let v: Vec<[f64; 3]> = (0..8)
        .map(|i| {
            [o[0] + (i & 1) as f64 * side, o[1] + ((i >> 1) & 1) as f64 * side, o[2] + ((i >> 2) & 1) as f64 * side]
        })
        .collect();
    let q = |a: u32, b: u32, c: u32, d: u32| [[a, b, c], [a, c, d]];
    let mut t = Vec::new();
    for f in [q(0, 2, 3, 1), q(4, 5, 7, 6), q(0, 1, 5, 4), q(2, 6, 7, 3), q(0, 4, 6, 2), q(1, 3, 7, 5)] {
        t.extend(f);
    }
    TriMesh { vertices: v, triangles: t }
}

/// The exact (side µm)³ cube at the origin.
#[allow(dead_code)]
pub fn cube(side: f64) -> TriMesh {
    cube_at([0.0; 3], side)
}
