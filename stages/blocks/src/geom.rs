//! Small geometry kernels: vectors, tet quality, triangle distance, spatial grids, and an
//! exact ray-parity inside test for closed triangle meshes.

#![allow(clippy::needless_range_loop)]

use crate::delaunay::FACE;
use robust::Coord;

pub type P3 = [f64; 3];

/// Axis-aligned bounds (min, max) of a point set; (+inf, -inf) when it is empty.
pub fn bbox(points: &[P3]) -> (P3, P3) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in points {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo, hi)
}

#[inline]
pub fn sub(a: &P3, b: &P3) -> P3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline]
pub fn add(a: &P3, b: &P3) -> P3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
#[inline]
pub fn scale(a: &P3, s: f64) -> P3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
#[inline]
pub fn dot(a: &P3, b: &P3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline]
pub fn cross(a: &P3, b: &P3) -> P3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
#[inline]
pub fn norm(a: &P3) -> f64 {
    dot(a, a).sqrt()
}
#[inline]
pub fn dist(a: &P3, b: &P3) -> f64 {
    norm(&sub(a, b))
}

/// Outward area vector (twice the area, along the outward normal) of face `j` of a tet.
pub fn face_normal(t: &[P3; 4], j: usize) -> P3 {
    let f = FACE[j];
    cross(&sub(&t[f[1]], &t[f[0]]), &sub(&t[f[2]], &t[f[0]]))
}

/// Cosines of the six dihedral angles of a tet (1 where a face is degenerate).
#[inline]
fn dihedral_cosines(t: &[P3; 4]) -> [f64; 6] {
    let n = [0, 1, 2, 3].map(|j| face_normal(t, j));
    let l = n.map(|v| norm(&v));
    let mut out = [1.0; 6];
    let mut k = 0;
    for i in 0..4 {
        for j in i + 1..4 {
            let d = l[i] * l[j];
            if d > 0.0 {
                out[k] = (-dot(&n[i], &n[j]) / d).clamp(-1.0, 1.0);
            }
            k += 1;
        }
    }
    out
}

/// The six dihedral angles of a tet, degrees.
pub fn dihedral_angles_deg(t: &[P3; 4]) -> [f64; 6] {
    dihedral_cosines(t).map(|c| c.acos().to_degrees())
}

/// Smallest dihedral angle of a tet, degrees (0 for a flat tet). One `acos` of the largest
/// cosine (acos is decreasing, so the same value as the smallest of the six angles); it is
/// called for every candidate tet of every sliver move.
pub fn min_dihedral_deg(t: &[P3; 4]) -> f64 {
    dihedral_cosines(t).iter().cloned().fold(-1.0, f64::max).acos().to_degrees()
}

/// The six edge lengths of a tet.
pub fn edge_lengths(t: &[P3; 4]) -> [f64; 6] {
    [
        dist(&t[0], &t[1]),
        dist(&t[0], &t[2]),
        dist(&t[0], &t[3]),
        dist(&t[1], &t[2]),
        dist(&t[1], &t[3]),
        dist(&t[2], &t[3]),
    ]
}

/// Volume over longest edge cubed, normalised to 1 for the regular tetrahedron (6√2 V / l³).
pub fn volume_edge_ratio(t: &[P3; 4]) -> f64 {
    let l = edge_lengths(t).iter().cloned().fold(0.0, f64::max);
    let v = crate::delaunay::tet_volume(&t[0], &t[1], &t[2], &t[3]);
    if l > 0.0 {
        6.0 * std::f64::consts::SQRT_2 * v / (l * l * l)
    } else {
        0.0
    }
}

/// Circumcentre and radius of triangle `abc`.
pub fn tri_circumcircle(a: &P3, b: &P3, c: &P3) -> (P3, f64) {
    let ab = sub(b, a);
    let ac = sub(c, a);
    let n = cross(&ab, &ac);
    let nn = dot(&n, &n);
    if nn == 0.0 {
        let m = scale(&add(a, b), 0.5);
        return (m, dist(a, b).max(dist(a, c)));
    }
    let t1 = scale(&cross(&n, &ab), dot(&ac, &ac));
    let t2 = scale(&cross(&ac, &n), dot(&ab, &ab));
    let off = scale(&add(&t1, &t2), 0.5 / nn);
    (add(a, &off), norm(&off))
}

/// Circumcentre of a tet (its centroid if flat).
pub fn tet_circumcenter(t: &[P3; 4]) -> P3 {
    let a = sub(&t[1], &t[0]);
    let b = sub(&t[2], &t[0]);
    let c = sub(&t[3], &t[0]);
    let d = 2.0 * dot(&a, &cross(&b, &c));
    if d == 0.0 {
        return scale(&add(&add(&t[0], &t[1]), &add(&t[2], &t[3])), 0.25);
    }
    let v = add(
        &add(&scale(&cross(&b, &c), dot(&a, &a)), &scale(&cross(&c, &a), dot(&b, &b))),
        &scale(&cross(&a, &b), dot(&c, &c)),
    );
    add(&t[0], &scale(&v, 1.0 / d))
}

/// Closest point on triangle `abc` to `p` (Ericson, Real-Time Collision Detection, 5.1.5).
pub fn closest_on_triangle(p: &P3, a: &P3, b: &P3, c: &P3) -> P3 {
    let ab = sub(b, a);
    let ac = sub(c, a);
    let ap = sub(p, a);
    let d1 = dot(&ab, &ap);
    let d2 = dot(&ac, &ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return *a;
    }
    let bp = sub(p, b);
    let d3 = dot(&ab, &bp);
    let d4 = dot(&ac, &bp);
    if d3 >= 0.0 && d4 <= d3 {
        return *b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return add(a, &scale(&ab, v));
    }
    let cp = sub(p, c);
    let d5 = dot(&ab, &cp);
    let d6 = dot(&ac, &cp);
    if d6 >= 0.0 && d5 <= d6 {
        return *c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return add(a, &scale(&ac, w));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return add(b, &scale(&sub(c, b), w));
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    add(&add(a, &scale(&ab, v)), &scale(&ac, w))
}

/// Triangles of a closed mesh binned in a uniform 3D grid (distance queries) and a 2D grid
/// over (y, z) (ray parity along +x).
pub struct SurfaceIndex<'a> {
    v: &'a [P3],
    t: &'a [[u32; 3]],
    lo: P3,
    cell: f64,
    dims: [usize; 3],
    cells3: Vec<Vec<u32>>,
    cells2: Vec<Vec<u32>>,
}

impl<'a> SurfaceIndex<'a> {
    pub fn new(v: &'a [P3], t: &'a [[u32; 3]], cell: f64) -> Self {
        let (lo, hi) = bbox(v);
        let ext = (0..3).map(|k| hi[k] - lo[k]).fold(0.0, f64::max).max(1e-9);
        let cell = cell.max(ext / 200.0);
        let dims = [0, 1, 2].map(|k| (((hi[k] - lo[k]) / cell) as usize + 1).max(1));
        let mut s = SurfaceIndex {
            v,
            t,
            lo,
            cell,
            dims,
            cells3: vec![Vec::new(); dims[0] * dims[1] * dims[2]],
            cells2: vec![Vec::new(); dims[1] * dims[2]],
        };
        for (i, tri) in t.iter().enumerate() {
            let mut a = [f64::INFINITY; 3];
            let mut b = [f64::NEG_INFINITY; 3];
            for &q in tri {
                for k in 0..3 {
                    a[k] = a[k].min(v[q as usize][k]);
                    b[k] = b[k].max(v[q as usize][k]);
                }
            }
            let ia = s.cell_of(&a);
            let ib = s.cell_of(&b);
            for z in ia[2]..=ib[2] {
                for y in ia[1]..=ib[1] {
                    s.cells2[y + dims[1] * z].push(i as u32);
                    for x in ia[0]..=ib[0] {
                        s.cells3[x + dims[0] * (y + dims[1] * z)].push(i as u32);
                    }
                }
            }
        }
        s
    }

    fn cell_of(&self, p: &P3) -> [usize; 3] {
        [0, 1, 2].map(|k| (((p[k] - self.lo[k]) / self.cell).floor().max(0.0) as usize).min(self.dims[k] - 1))
    }

    /// Whether some surface point lies closer than `r` to `p`.
    pub fn closer_than(&self, p: &P3, r: f64) -> bool {
        let a = self.cell_of(&sub(p, &[r; 3]));
        let b = self.cell_of(&add(p, &[r; 3]));
        for z in a[2]..=b[2] {
            for y in a[1]..=b[1] {
                for x in a[0]..=b[0] {
                    for &i in &self.cells3[x + self.dims[0] * (y + self.dims[1] * z)] {
                        let [u, v, w] = self.t[i as usize].map(|q| &self.v[q as usize]);
                        if dist(p, &closest_on_triangle(p, u, v, w)) < r {
                            return true;
                        }
                    }
                }
            }
        }
        false
    }

    /// Whether `p` (not on the surface) is inside: parity of crossings of the ray from `p`
    /// along +x, with exact 2D predicates and a symbolic tie-break so rays through edges and
    /// vertices count once.
    pub fn inside(&self, p: &P3) -> bool {
        let mut lo_out = false;
        for k in 0..3 {
            if p[k] < self.lo[k] || p[k] > self.lo[k] + self.cell * self.dims[k] as f64 {
                lo_out = true;
            }
        }
        if lo_out {
            return false;
        }
        let c = self.cell_of(p);
        let q = Coord { x: p[1], y: p[2] };
        let mut parity = false;
        for &i in &self.cells2[c[1] + self.dims[1] * c[2]] {
            let tri = self.t[i as usize].map(|k| self.v[k as usize]);
            let [a, b, cc] = tri.map(|v| Coord { x: v[1], y: v[2] });
            let s = robust::orient2d(a, b, cc);
            if s == 0.0 {
                continue;
            }
            let side = |u: Coord<f64>, v: Coord<f64>| -> f64 {
                let o = robust::orient2d(u, v, q);
                if o != 0.0 {
                    o
                } else if u.y != v.y {
                    u.y - v.y
                } else {
                    v.x - u.x
                }
            };
            let sg = s.signum();
            if side(a, b).signum() != sg || side(b, cc).signum() != sg || side(cc, a).signum() != sg {
                continue;
            }
            let n = cross(&sub(&tri[1], &tri[0]), &sub(&tri[2], &tri[0]));
            let x = tri[0][0] - (n[1] * (p[1] - tri[0][1]) + n[2] * (p[2] - tri[0][2])) / n[0];
            if x > p[0] {
                parity = !parity;
            }
        }
        parity
    }
}

/// Points binned in a uniform grid, for radius queries.
pub struct PointGrid {
    lo: P3,
    cell: f64,
    dims: [usize; 3],
    cells: Vec<Vec<u32>>,
}

impl PointGrid {
    pub fn new(points: &[P3], cell: f64) -> Self {
        let (mut lo, mut hi) = bbox(points);
        if points.is_empty() {
            lo = [0.0; 3];
            hi = [1.0; 3];
        }
        let ext = (0..3).map(|k| hi[k] - lo[k]).fold(0.0, f64::max).max(1e-9);
        let cell = cell.max(ext / 200.0);
        let dims = [0, 1, 2].map(|k| (((hi[k] - lo[k]) / cell) as usize + 1).max(1));
        let mut g = PointGrid { lo, cell, dims, cells: vec![Vec::new(); dims[0] * dims[1] * dims[2]] };
        for (i, p) in points.iter().enumerate() {
            let c = g.cell_of(p);
            g.cells[c[0] + dims[0] * (c[1] + dims[1] * c[2])].push(i as u32);
        }
        g
    }
    fn cell_of(&self, p: &P3) -> [usize; 3] {
        [0, 1, 2].map(|k| (((p[k] - self.lo[k]) / self.cell).floor().max(0.0) as usize).min(self.dims[k] - 1))
    }
    /// Indices of points within distance `r` of `p` (strictly).
    pub fn within(&self, points: &[P3], p: &P3, r: f64, out: &mut Vec<u32>) {
        let a = self.cell_of(&sub(p, &[r; 3]));
        let b = self.cell_of(&add(p, &[r; 3]));
        for z in a[2]..=b[2] {
            for y in a[1]..=b[1] {
                for x in a[0]..=b[0] {
                    for &i in &self.cells[x + self.dims[0] * (y + self.dims[1] * z)] {
                        if dist(p, &points[i as usize]) < r {
                            out.push(i);
                        }
                    }
                }
            }
        }
    }
}

/// Unit icosphere (radius 1, outward triangles), `subdiv` times 4-to-1 subdivided.
pub fn icosphere(subdiv: usize) -> bbm_surface::TriMesh {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut v: Vec<P3> = vec![
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ];
    let mut f: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for p in v.iter_mut() {
        *p = scale(p, 1.0 / norm(p));
    }
    for _ in 0..subdiv {
        let mut mid: std::collections::HashMap<(u32, u32), u32> = std::collections::HashMap::new();
        let mut nf = Vec::with_capacity(f.len() * 4);
        for tri in &f {
            let mut m = [0u32; 3];
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                let key = (a.min(b), a.max(b));
                m[k] = *mid.entry(key).or_insert_with(|| {
                    let p = scale(&add(&v[a as usize], &v[b as usize]), 0.5);
                    v.push(scale(&p, 1.0 / norm(&p)));
                    (v.len() - 1) as u32
                });
            }
            nf.push([tri[0], m[0], m[2]]);
            nf.push([tri[1], m[1], m[0]]);
            nf.push([tri[2], m[2], m[1]]);
            nf.push(m);
        }
        f = nf;
    }
    bbm_surface::TriMesh { vertices: v, triangles: f }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn regular_tet_quality_is_one() {
        let s = 1.0 / 2f64.sqrt();
        let t = [[1.0, 0.0, -s], [-1.0, 0.0, -s], [0.0, 1.0, s], [0.0, -1.0, s]];
        let t =
            if crate::delaunay::tet_volume(&t[0], &t[1], &t[2], &t[3]) < 0.0 { [t[1], t[0], t[2], t[3]] } else { t };
        assert!((volume_edge_ratio(&t) - 1.0).abs() < 1e-12);
        for a in dihedral_angles_deg(&t) {
            assert!((a - 70.528_779_365_509_3).abs() < 1e-9);
        }
        let cc = tet_circumcenter(&t);
        assert!(norm(&cc) < 1e-12);
    }

    #[test]
    fn closest_point_on_triangle_faces_and_edges() {
        let (a, b, c) = ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
        assert!(dist(&closest_on_triangle(&[0.2, 0.2, 5.0], &a, &b, &c), &[0.2, 0.2, 0.0]) < 1e-12);
        assert_eq!(closest_on_triangle(&[-1.0, -1.0, 0.0], &a, &b, &c), a);
        let q = closest_on_triangle(&[1.0, 1.0, 0.0], &a, &b, &c);
        assert!((q[0] - 0.5).abs() < 1e-12 && (q[1] - 0.5).abs() < 1e-12);
    }
}

/// Multiply-rotate hasher for the integer keys (vertex ids, sorted face triples) of the fill's
/// hash maps: SipHash was ~8 % of a small grain's fill. Not DoS-resistant (keys are ours).
#[derive(Default, Clone, Copy)]
pub struct IdHasher(u64);

impl std::hash::Hasher for IdHasher {
    #[inline]
    fn finish(&self) -> u64 {
        self.0
    }
    #[inline]
    fn write(&mut self, bytes: &[u8]) {
        for c in bytes.chunks(8) {
            let mut b = [0u8; 8];
            b[..c.len()].copy_from_slice(c);
            self.write_u64(u64::from_le_bytes(b));
        }
    }
    #[inline]
    fn write_u64(&mut self, i: u64) {
        self.0 = (self.0.rotate_left(5) ^ i).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
    #[inline]
    fn write_u32(&mut self, i: u32) {
        self.write_u64(i as u64);
    }
    #[inline]
    fn write_usize(&mut self, i: usize) {
        self.write_u64(i as u64);
    }
}

/// Hash map / set with [`IdHasher`] (deterministic iteration order for the same inserts).
pub type FastMap<K, V> = std::collections::HashMap<K, V, std::hash::BuildHasherDefault<IdHasher>>;
pub type FastSet<K> = std::collections::HashSet<K, std::hash::BuildHasherDefault<IdHasher>>;
