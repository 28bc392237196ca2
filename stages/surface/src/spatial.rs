//! A uniform grid over triangles: closest-point queries (remesh projection, accuracy tests)
//! and a self-intersection check (exact orientation predicates, `robust`).

use crate::TriMesh;
use robust::{orient3d, Coord3D};

/// Triangles bucketed by the grid cells their bounding boxes overlap.
pub struct TriangleGrid {
    tris: Vec<[[f64; 3]; 3]>,
    lo: [f64; 3],
    cell: f64,
    dims: [usize; 3],
    start: Vec<u32>,
    items: Vec<u32>,
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn add_scaled(a: [f64; 3], b: [f64; 3], s: f64) -> [f64; 3] {
    [a[0] + b[0] * s, a[1] + b[1] * s, a[2] + b[2] * s]
}

/// Closest point to `p` on triangle (a, b, c) (Ericson, Real-Time Collision Detection 5.1.5).
pub fn closest_point_triangle(p: [f64; 3], a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> [f64; 3] {
    let ab = sub(b, a);
    let ac = sub(c, a);
    let ap = sub(p, a);
    let d1 = dot(ab, ap);
    let d2 = dot(ac, ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = sub(p, b);
    let d3 = dot(ab, bp);
    let d4 = dot(ac, bp);
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return add_scaled(a, ab, d1 / (d1 - d3));
    }
    let cp = sub(p, c);
    let d5 = dot(ab, cp);
    let d6 = dot(ac, cp);
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return add_scaled(a, ac, d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return add_scaled(b, sub(c, b), (d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    add_scaled(add_scaled(a, ab, v), ac, w)
}

impl TriangleGrid {
    /// Bucket the triangles of `mesh`; `cell_um <= 0` picks twice the mean edge length.
    pub fn new(mesh: &TriMesh, cell_um: f64) -> Self {
        let tris: Vec<[[f64; 3]; 3]> = (0..mesh.triangles.len()).map(|t| mesh.triangle(t)).collect();
        let (mut lo, mut hi) = mesh.bounds();
        if tris.is_empty() {
            lo = [0.0; 3];
            hi = [0.0; 3];
        }
        let mut cell = if cell_um > 0.0 { cell_um } else { 2.0 * mesh.mean_edge_length() };
        let ext = (0..3).map(|k| hi[k] - lo[k]).fold(0.0, f64::max);
        if cell.is_nan() || cell <= 0.0 {
            cell = ext.max(1.0);
        }
        // At most ~64 cells per triangle on average along the longest axis keeps memory sane.
        cell = cell.max(ext / 512.0);
        let dims: [usize; 3] = std::array::from_fn(|k| (((hi[k] - lo[k]) / cell).floor() as usize + 1).max(1));
        let ncell = dims[0] * dims[1] * dims[2];
        let range = |t: &[[f64; 3]; 3]| {
            let mut r = [[0usize; 2]; 3];
            for k in 0..3 {
                let mn = t.iter().map(|p| p[k]).fold(f64::INFINITY, f64::min);
                let mx = t.iter().map(|p| p[k]).fold(f64::NEG_INFINITY, f64::max);
                r[k][0] = (((mn - lo[k]) / cell).floor().max(0.0) as usize).min(dims[k] - 1);
                r[k][1] = (((mx - lo[k]) / cell).floor().max(0.0) as usize).min(dims[k] - 1);
            }
            r
        };
        let mut count = vec![0u32; ncell + 1];
        for t in &tris {
            let r = range(t);
            for z in r[2][0]..=r[2][1] {
                for y in r[1][0]..=r[1][1] {
                    for x in r[0][0]..=r[0][1] {
                        count[(z * dims[1] + y) * dims[0] + x + 1] += 1;
                    }
                }
            }
        }
        for i in 0..ncell {
            count[i + 1] += count[i];
        }
        let mut fill = count.clone();
        let mut items = vec![0u32; count[ncell] as usize];
        for (ti, t) in tris.iter().enumerate() {
            let r = range(t);
            for z in r[2][0]..=r[2][1] {
                for y in r[1][0]..=r[1][1] {
                    for x in r[0][0]..=r[0][1] {
                        let c = (z * dims[1] + y) * dims[0] + x;
                        items[fill[c] as usize] = ti as u32;
                        fill[c] += 1;
                    }
                }
            }
        }
        TriangleGrid { tris, lo, cell, dims, start: count, items }
    }

    fn cell_of(&self, p: [f64; 3]) -> [isize; 3] {
        std::array::from_fn(|k| ((p[k] - self.lo[k]) / self.cell).floor() as isize)
    }

    /// Closest point on the mesh to `p`, with its triangle and distance; `None` for an empty mesh.
    pub fn closest_point(&self, p: [f64; 3]) -> Option<([f64; 3], u32, f64)> {
        if self.tris.is_empty() {
            return None;
        }
        let c = self.cell_of(p);
        let d = self.dims.map(|x| x as isize);
        // Clamp the search centre into the grid, and count the distance from p to the grid.
        let cc: [isize; 3] = std::array::from_fn(|k| c[k].clamp(0, d[k] - 1));
        let maxr = (0..3).map(|k| d[k]).max().unwrap_or(1) + (0..3).map(|k| (c[k] - cc[k]).abs()).max().unwrap_or(0);
        let mut best: Option<([f64; 3], u32, f64)> = None;
        for ring in 0..=maxr {
            if let Some(b) = best {
                // Every cell of this ring is at least (ring - 1) cells away from p.
                if ((ring - 1) as f64) * self.cell > b.2 {
                    break;
                }
            }
            let lo: [isize; 3] = std::array::from_fn(|k| (cc[k] - ring).max(0));
            let hi: [isize; 3] = std::array::from_fn(|k| (cc[k] + ring).min(d[k] - 1));
            for z in lo[2]..=hi[2] {
                for y in lo[1]..=hi[1] {
                    for x in lo[0]..=hi[0] {
                        let shell = (x - cc[0]).abs().max((y - cc[1]).abs()).max((z - cc[2]).abs());
                        if shell != ring {
                            continue;
                        }
                        let ci = ((z * d[1] + y) * d[0] + x) as usize;
                        for &ti in &self.items[self.start[ci] as usize..self.start[ci + 1] as usize] {
                            let [a, b2, c2] = self.tris[ti as usize];
                            let q = closest_point_triangle(p, a, b2, c2);
                            let dq = sub(q, p);
                            let dist = dot(dq, dq).sqrt();
                            if !matches!(best, Some(b) if dist >= b.2) {
                                best = Some((q, ti, dist));
                            }
                        }
                    }
                }
            }
        }
        best
    }

    /// Indices of triangles in the cells that the box [lo, hi] overlaps (may repeat).
    fn candidates(&self, lo: [f64; 3], hi: [f64; 3], out: &mut Vec<u32>) {
        out.clear();
        let a = self.cell_of(lo);
        let b = self.cell_of(hi);
        let d = self.dims.map(|x| x as isize);
        for z in a[2].max(0)..=b[2].min(d[2] - 1) {
            for y in a[1].max(0)..=b[1].min(d[1] - 1) {
                for x in a[0].max(0)..=b[0].min(d[0] - 1) {
                    let ci = ((z * d[1] + y) * d[0] + x) as usize;
                    out.extend_from_slice(&self.items[self.start[ci] as usize..self.start[ci + 1] as usize]);
                }
            }
        }
        out.sort_unstable();
        out.dedup();
    }
}

fn c3(p: [f64; 3]) -> Coord3D<f64> {
    Coord3D { x: p[0], y: p[1], z: p[2] }
}

/// `orient3d`, with the exact zero of a repeated point found without the adaptive stage
/// (neighbouring triangles share corners; that case dominated the remesher's checks).
fn o3(a: [f64; 3], b: [f64; 3], c: [f64; 3], d: [f64; 3]) -> f64 {
    if a == b || a == c || a == d || b == c || b == d || c == d {
        return 0.0;
    }
    orient3d(c3(a), c3(b), c3(c), c3(d))
}

/// Whether the open segment (p, q) crosses the interior of triangle (a, b, c) (strictly:
/// touching at an endpoint, edge or vertex does not count; coplanar overlaps are missed).
fn segment_crosses_triangle(p: [f64; 3], q: [f64; 3], a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> bool {
    let sp = o3(a, b, c, p);
    let sq = o3(a, b, c, q);
    if sp == 0.0 || sq == 0.0 || (sp > 0.0) == (sq > 0.0) {
        return false;
    }
    let s1 = o3(p, q, a, b);
    let s2 = o3(p, q, b, c);
    let s3 = o3(p, q, c, a);
    (s1 > 0.0 && s2 > 0.0 && s3 > 0.0) || (s1 < 0.0 && s2 < 0.0 && s3 < 0.0)
}

/// Whether triangles `a` and `b` cross: an edge of one passes strictly through the interior of
/// the other (exact predicates; contacts and coplanar overlaps do not count). The predicate of
/// [`self_intersections`], shared with the remesher's local checks so both agree exactly.
pub fn triangles_cross(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> bool {
    // Exact side test first: a triangle strictly on one side of the other's plane cannot cross it.
    let side = |t: &[[f64; 3]; 3], p: [f64; 3]| o3(t[0], t[1], t[2], p);
    // Corners shared with t touch it only there, so they are left out of the side test.
    let one_side = |t: &[[f64; 3]; 3], u: &[[f64; 3]; 3]| {
        let (mut pos, mut neg, mut zero) = (0, 0, 0);
        for &p in u {
            if t.contains(&p) {
                continue;
            }
            let x = side(t, p);
            if x > 0.0 {
                pos += 1;
            } else if x < 0.0 {
                neg += 1;
            } else {
                zero += 1;
            }
        }
        zero == 0 && (pos == 0 || neg == 0)
    };
    if one_side(a, b) || one_side(b, a) {
        return false;
    }
    (0..3).any(|e| segment_crosses_triangle(a[e], a[(e + 1) % 3], b[0], b[1], b[2]))
        || (0..3).any(|e| segment_crosses_triangle(b[e], b[(e + 1) % 3], a[0], a[1], a[2]))
}

/// Pairs of triangles (i < j) that cross each other, excluding contacts at shared vertices
/// and edges (exact predicates; coplanar overlaps are not detected). Brute force over a grid.
pub fn self_intersections(mesh: &TriMesh) -> Vec<(u32, u32)> {
    pairs_over_grid(mesh, |ti, pi, tj, pj| {
        let shared = ti.iter().filter(|v| tj.contains(v)).count();
        shared < 2 && triangles_cross(pi, pj)
    })
}

/// Pairs of triangles (i < j) whose boxes share a grid cell and for which `hit` holds
/// (called with each triangle's vertex indices and positions).
fn pairs_over_grid(
    mesh: &TriMesh,
    hit: impl Fn(&[u32; 3], &[[f64; 3]; 3], &[u32; 3], &[[f64; 3]; 3]) -> bool,
) -> Vec<(u32, u32)> {
    let grid = TriangleGrid::new(mesh, 0.0);
    let mut out = Vec::new();
    let mut cand = Vec::new();
    for i in 0..mesh.triangles.len() {
        let ti = mesh.triangles[i];
        let pi = mesh.triangle(i);
        let lo: [f64; 3] = std::array::from_fn(|k| pi.iter().map(|p| p[k]).fold(f64::INFINITY, f64::min));
        let hi: [f64; 3] = std::array::from_fn(|k| pi.iter().map(|p| p[k]).fold(f64::NEG_INFINITY, f64::max));
        grid.candidates(lo, hi, &mut cand);
        for &j in &cand {
            if (j as usize) > i && hit(&ti, &pi, &mesh.triangles[j as usize], &mesh.triangle(j as usize)) {
                out.push((i as u32, j));
            }
        }
    }
    out
}

fn sgn(x: f64) -> i8 {
    if x > 0.0 {
        1
    } else if x < 0.0 {
        -1
    } else {
        0
    }
}

/// A 2D frame for coplanar tests: the axis of the largest normal component is dropped.
fn drop_axis(t: &[[f64; 3]; 3]) -> usize {
    let (u, v) = (sub(t[1], t[0]), sub(t[2], t[0]));
    let n = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]].map(f64::abs);
    if n[0] >= n[1] && n[0] >= n[2] {
        0
    } else if n[1] >= n[2] {
        1
    } else {
        2
    }
}

fn c2(p: [f64; 3], ax: usize) -> robust::Coord<f64> {
    robust::Coord { x: p[(ax + 1) % 3], y: p[(ax + 2) % 3] }
}

fn o2(a: robust::Coord<f64>, b: robust::Coord<f64>, c: robust::Coord<f64>) -> i8 {
    sgn(robust::orient2d(a, b, c))
}

fn on_seg(a: robust::Coord<f64>, b: robust::Coord<f64>, c: robust::Coord<f64>) -> bool {
    c.x >= a.x.min(b.x) && c.x <= a.x.max(b.x) && c.y >= a.y.min(b.y) && c.y <= a.y.max(b.y)
}

fn seg_seg_2d(a: robust::Coord<f64>, b: robust::Coord<f64>, c: robust::Coord<f64>, d: robust::Coord<f64>) -> bool {
    let (d1, d2, d3, d4) = (o2(c, d, a), o2(c, d, b), o2(a, b, c), o2(a, b, d));
    if d1 * d2 < 0 && d3 * d4 < 0 {
        return true;
    }
    (d1 == 0 && on_seg(c, d, a))
        || (d2 == 0 && on_seg(c, d, b))
        || (d3 == 0 && on_seg(a, b, c))
        || (d4 == 0 && on_seg(a, b, d))
}

fn in_tri_2d(p: robust::Coord<f64>, t: [robust::Coord<f64>; 3]) -> bool {
    let s = [o2(t[0], t[1], p), o2(t[1], t[2], p), o2(t[2], t[0], p)];
    !(s.contains(&1) && s.contains(&-1))
}

/// Closed segment a-b meets closed triangle t (exact).
fn seg_tri_closed(a: [f64; 3], b: [f64; 3], t: &[[f64; 3]; 3]) -> bool {
    let oa = sgn(orient3d(c3(t[0]), c3(t[1]), c3(t[2]), c3(a)));
    let ob = sgn(orient3d(c3(t[0]), c3(t[1]), c3(t[2]), c3(b)));
    if oa * ob > 0 {
        return false;
    }
    if oa == 0 && ob == 0 {
        let ax = drop_axis(t);
        let tt = t.map(|p| c2(p, ax));
        let (a2, b2) = (c2(a, ax), c2(b, ax));
        return in_tri_2d(a2, tt) || in_tri_2d(b2, tt) || (0..3).any(|k| seg_seg_2d(a2, b2, tt[k], tt[(k + 1) % 3]));
    }
    let s = [
        sgn(orient3d(c3(a), c3(b), c3(t[0]), c3(t[1]))),
        sgn(orient3d(c3(a), c3(b), c3(t[1]), c3(t[2]))),
        sgn(orient3d(c3(a), c3(b), c3(t[2]), c3(t[0]))),
    ];
    !(s.contains(&1) && s.contains(&-1))
}

/// Whether two triangles of one surface (corner indices `ti`, `tj`, positions `pi`, `pj`) meet
/// beyond what they share: the closed test of bbm-blocks' upfront surface check (touching and
/// coplanar overlaps count, unlike [`triangles_cross`]). No shared corner: any edge of one
/// meets the other; one shared corner: an edge opposite it meets the other triangle; a shared
/// edge: the two are coplanar and folded onto each other.
pub fn triangles_meet(ti: &[u32; 3], pi: &[[f64; 3]; 3], tj: &[u32; 3], pj: &[[f64; 3]; 3]) -> bool {
    let sh: Vec<usize> = (0..3).filter(|&k| tj.contains(&ti[k])).collect();
    match sh.len() {
        0 => {
            let sep = |p: &[[f64; 3]; 3], q: &[[f64; 3]; 3]| {
                let s = q.map(|x| sgn(orient3d(c3(p[0]), c3(p[1]), c3(p[2]), c3(x))));
                s.iter().all(|&v| v > 0) || s.iter().all(|&v| v < 0)
            };
            if sep(pi, pj) || sep(pj, pi) {
                return false;
            }
            (0..3).any(|k| seg_tri_closed(pi[k], pi[(k + 1) % 3], pj) || seg_tri_closed(pj[k], pj[(k + 1) % 3], pi))
        }
        1 => {
            let ki = sh[0];
            let kj = (0..3).find(|&k| tj[k] == ti[ki]).unwrap_or(0);
            seg_tri_closed(pi[(ki + 1) % 3], pi[(ki + 2) % 3], pj)
                || seg_tri_closed(pj[(kj + 1) % 3], pj[(kj + 2) % 3], pi)
        }
        2 => {
            let a = pi[(0..3).find(|&k| !tj.contains(&ti[k])).unwrap_or(0)];
            let b = pj[(0..3).find(|&k| !ti.contains(&tj[k])).unwrap_or(0)];
            let (s, t) = (pi[sh[0]], pi[sh[1]]);
            if orient3d(c3(s), c3(t), c3(a), c3(b)) != 0.0 {
                return false;
            }
            let ax = drop_axis(pi);
            o2(c2(s, ax), c2(t, ax), c2(a, ax)) == o2(c2(s, ax), c2(t, ax), c2(b, ax))
        }
        _ => true,
    }
}

/// Pairs of triangles (i < j) that meet beyond their shared corners/edge by
/// [`triangles_meet`] (bbm-blocks' closed test), over a grid.
pub fn contacts(mesh: &TriMesh) -> Vec<(u32, u32)> {
    pairs_over_grid(mesh, triangles_meet)
}
