//! The indexed triangle mesh every surface stage passes around.

/// An indexed triangle mesh: shared vertices, triangles counter-clockwise seen from outside.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TriMesh {
    /// Vertex positions (x, y, z), µm.
    pub vertices: Vec<[f64; 3]>,
    /// Vertex indices of each triangle, outward by the right-hand rule.
    pub triangles: Vec<[u32; 3]>,
}

impl TriMesh {
    /// Signed enclosed volume (µm³) by the divergence theorem; positive for outward triangles.
    pub fn signed_volume(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| self.vertices[i as usize]);
                (a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
                    + a[2] * (b[0] * c[1] - b[1] * c[0]))
                    / 6.0
            })
            .sum()
    }
}
