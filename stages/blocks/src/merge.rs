//! `--merge`: fuse neighbouring tetrahedra of one grain into larger convex polyhedra.
//!
//! Greedy growth: each tet not yet taken seeds a block, which absorbs adjacent free tets (the one
//! sharing the largest face area first) while the union stays convex and its edges stay within
//! the bounds. Convexity is checked exactly: a closed polyhedron is convex iff every vertex is on
//! the inner side (or on) the plane of every boundary triangle (`orient3d`, Shewchuk). So
//! boundary triangles in one plane are exactly coplanar; they are fused into one polygon face
//! (for a convex block they form one convex polygon), vertices interior to a face or to the
//! block are dropped, and a vertex left on only two faces (on a straight edge) is removed from
//! both. Two convex blocks with disjoint interiors are separated by a plane, so the faces two
//! blocks share are coplanar too: one shared-face record per pair (area, area-weighted centroid,
//! unit normal from `a` into `b`).

use crate::delaunay::{orient, FACE};
use crate::geom::*;
use std::collections::{BTreeMap, HashMap};

/// A convex block made of tets.
#[derive(Debug, Clone)]
pub struct PolyBlock {
    /// Tets (indices into the grain's tets) fused into this block.
    pub tets: Vec<u32>,
    /// Faces as loops of the grain's point ids, counter-clockwise seen from outside.
    pub faces: Vec<Vec<u32>>,
}

/// Interface of two blocks: (block a, block b, area, centroid, unit normal from a into b).
pub type Interface = (u32, u32, f64, P3, P3);

/// The merged blocks of one grain.
#[derive(Debug, Clone)]
pub struct Merged {
    pub blocks: Vec<PolyBlock>,
    pub shared: Vec<Interface>,
}

fn key(a: u32, b: u32, c: u32) -> [u32; 3] {
    let mut k = [a, b, c];
    k.sort_unstable();
    k
}

/// Outward boundary triangles of a set of tets (those not shared by two of them).
fn boundary(tets: &[[u32; 4]], set: &[u32]) -> Vec<[u32; 3]> {
    let mut m: HashMap<[u32; 3], ([u32; 3], usize)> = HashMap::new();
    for &t in set {
        let tv = tets[t as usize];
        for f in FACE {
            let o = [tv[f[0]], tv[f[1]], tv[f[2]]];
            m.entry(key(o[0], o[1], o[2])).or_insert((o, 0)).1 += 1;
        }
    }
    let mut out: Vec<[u32; 3]> = m.into_values().filter(|v| v.1 == 1).map(|v| v.0).collect();
    out.sort_unstable();
    out
}

/// Convex: every vertex on or inside every boundary triangle's plane (exact).
fn convex(points: &[P3], tris: &[[u32; 3]], verts: &[u32]) -> bool {
    tris.iter().all(|t| {
        let [a, b, c] = t.map(|i| points[i as usize]);
        verts.iter().all(|&v| t.contains(&v) || orient(&a, &b, &c, &points[v as usize]) <= 0.0)
    })
}

/// Fuse coplanar boundary triangles into polygon loops; drop straight-edge vertices.
fn faces_of(points: &[P3], tris: &[[u32; 3]]) -> Vec<Vec<u32>> {
    let n = tris.len();
    let mut de: HashMap<(u32, u32), usize> = HashMap::new();
    for (i, t) in tris.iter().enumerate() {
        for k in 0..3 {
            de.insert((t[k], t[(k + 1) % 3]), i);
        }
    }
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(p: &mut [usize], mut x: usize) -> usize {
        while p[x] != x {
            p[x] = p[p[x]];
            x = p[x];
        }
        x
    }
    for (i, t) in tris.iter().enumerate() {
        let [a, b, c] = t.map(|q| points[q as usize]);
        for k in 0..3 {
            if let Some(&j) = de.get(&(t[(k + 1) % 3], t[k])) {
                let far = *tris[j].iter().find(|v| !t.contains(v)).unwrap();
                if orient(&a, &b, &c, &points[far as usize]) == 0.0 {
                    let (ri, rj) = (find(&mut parent, i), find(&mut parent, j));
                    parent[ri.max(rj)] = ri.min(rj);
                }
            }
        }
    }
    let mut groups: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for i in 0..n {
        let r = find(&mut parent, i);
        groups.entry(r).or_default().push(i);
    }
    let mut loops: Vec<Vec<u32>> = Vec::new();
    for g in groups.values() {
        let mut next: HashMap<u32, u32> = HashMap::new();
        let inside: std::collections::HashSet<(u32, u32)> =
            g.iter().flat_map(|&i| (0..3).map(move |k| (tris[i][k], tris[i][(k + 1) % 3]))).collect();
        for &(a, b) in &inside {
            if !inside.contains(&(b, a)) {
                next.insert(a, b);
            }
        }
        let start = *next.keys().min().unwrap();
        let mut lp = vec![start];
        let mut v = next[&start];
        while v != start && lp.len() <= next.len() {
            lp.push(v);
            v = next[&v];
        }
        loops.push(lp);
    }
    // Vertices on only two faces lie on the straight edge between them.
    let mut count: HashMap<u32, usize> = HashMap::new();
    for l in &loops {
        for &v in l {
            *count.entry(v).or_default() += 1;
        }
    }
    for l in loops.iter_mut() {
        l.retain(|v| count[v] >= 3);
    }
    loops
}

/// Size bounds of a merged block: its edges (which can only lengthen where a straight-edge
/// vertex is dropped) at most `max_edge` or the longest edge of its tets, and its diameter at
/// most twice `max_edge`.
fn size_ok(
    points: &[P3],
    tets: &[[u32; 4]],
    set: &[u32],
    verts: &[u32],
    faces: &[Vec<u32>],
    max_edge: f64,
    diameter: f64,
) -> bool {
    let mut l0 = max_edge;
    for &t in set {
        let tp = tets[t as usize].map(|i| points[i as usize]);
        l0 = edge_lengths(&tp).iter().cloned().fold(l0, f64::max);
    }
    let edges = faces
        .iter()
        .all(|f| (0..f.len()).all(|k| dist(&points[f[k] as usize], &points[f[(k + 1) % f.len()] as usize]) <= l0));
    edges
        && verts
            .iter()
            .enumerate()
            .all(|(i, &a)| verts[i + 1..].iter().all(|&b| dist(&points[a as usize], &points[b as usize]) <= diameter))
}

/// Merge `tets` (positively oriented, tiling one grain) into convex blocks of edges at most
/// `max_edge_um` (or their tets' longest) and diameter at most twice it.
pub fn merge(points: &[P3], tets: &[[u32; 4]], max_edge_um: f64) -> Merged {
    merge_with(points, tets, max_edge_um, 2.0 * max_edge_um)
}

/// [`merge`] with an explicit block diameter cap, µm.
pub fn merge_with(points: &[P3], tets: &[[u32; 4]], max_edge_um: f64, diameter_um: f64) -> Merged {
    let nt = tets.len();
    // Tet adjacency across faces.
    let mut fmap: HashMap<[u32; 3], Vec<u32>> = HashMap::with_capacity(nt * 2);
    for (i, tv) in tets.iter().enumerate() {
        for f in FACE {
            fmap.entry(key(tv[f[0]], tv[f[1]], tv[f[2]])).or_default().push(i as u32);
        }
    }
    let area = |k: &[u32; 3]| {
        let [a, b, c] = k.map(|i| points[i as usize]);
        0.5 * norm(&cross(&sub(&b, &a), &sub(&c, &a)))
    };
    let mut owner = vec![u32::MAX; nt];
    let mut blocks: Vec<PolyBlock> = Vec::new();
    for seed in 0..nt {
        if owner[seed] != u32::MAX {
            continue;
        }
        let id = blocks.len() as u32;
        let mut set = vec![seed as u32];
        owner[seed] = id;
        let mut rejected: Vec<u32> = Vec::new();
        loop {
            // Free neighbours with their shared area.
            let mut cand: BTreeMap<u32, f64> = BTreeMap::new();
            for &t in &set {
                let tv = tets[t as usize];
                for f in FACE {
                    let k = key(tv[f[0]], tv[f[1]], tv[f[2]]);
                    for &n in &fmap[&k] {
                        if n != t && owner[n as usize] == u32::MAX && !rejected.contains(&n) {
                            *cand.entry(n).or_default() += area(&k);
                        }
                    }
                }
            }
            let mut cand: Vec<(u32, f64)> = cand.into_iter().collect();
            cand.sort_by(|x, y| y.1.total_cmp(&x.1).then(x.0.cmp(&y.0)));
            let mut took = false;
            for (n, _) in cand {
                let mut trial = set.clone();
                trial.push(n);
                let tris = boundary(tets, &trial);
                let mut verts: Vec<u32> = trial.iter().flat_map(|&t| tets[t as usize]).collect();
                verts.sort_unstable();
                verts.dedup();
                if convex(points, &tris, &verts)
                    && size_ok(points, tets, &trial, &verts, &faces_of(points, &tris), max_edge_um, diameter_um)
                {
                    set = trial;
                    owner[n as usize] = id;
                    took = true;
                    break;
                }
                rejected.push(n);
            }
            if !took {
                break;
            }
        }
        set.sort_unstable();
        let faces = faces_of(points, &boundary(tets, &set));
        blocks.push(PolyBlock { tets: set, faces });
    }
    // Interfaces between blocks: the triangles whose two tets have different owners.
    let mut acc: BTreeMap<(u32, u32), (f64, P3, P3)> = BTreeMap::new();
    for (i, tv) in tets.iter().enumerate() {
        for f in FACE {
            let o = [tv[f[0]], tv[f[1]], tv[f[2]]];
            let k = key(o[0], o[1], o[2]);
            for &n in &fmap[&k] {
                let (a, b) = (owner[i], owner[n as usize]);
                if n as usize == i || a >= b {
                    continue;
                }
                // `o` is outward from tet i (block a): the normal from a into b.
                let [p, q, r] = o.map(|v| points[v as usize]);
                let nv = cross(&sub(&q, &p), &sub(&r, &p));
                let ar = 0.5 * norm(&nv);
                let c = scale(&add(&add(&p, &q), &r), 1.0 / 3.0);
                let e = acc.entry((a, b)).or_insert((0.0, [0.0; 3], [0.0; 3]));
                e.0 += ar;
                e.1 = add(&e.1, &scale(&c, ar));
                e.2 = add(&e.2, &scale(&nv, 0.5));
            }
        }
    }
    let shared = acc
        .into_iter()
        .map(|((a, b), (ar, c, n))| (a, b, ar, scale(&c, 1.0 / ar), scale(&n, 1.0 / norm(&n))))
        .collect();
    Merged { blocks, shared }
}

/// Smallest interior dihedral angle of a convex block, degrees (faces from Newell normals).
pub fn block_min_dihedral_deg(points: &[P3], faces: &[Vec<u32>]) -> f64 {
    let normal = |f: &Vec<u32>| {
        let mut n = [0.0; 3];
        for k in 0..f.len() {
            let (p, q) = (points[f[k] as usize], points[f[(k + 1) % f.len()] as usize]);
            n = add(&n, &cross(&p, &q));
        }
        scale(&n, 1.0 / norm(&n))
    };
    let ns: Vec<P3> = faces.iter().map(normal).collect();
    let mut de: HashMap<(u32, u32), usize> = HashMap::new();
    for (i, f) in faces.iter().enumerate() {
        for k in 0..f.len() {
            de.insert((f[k], f[(k + 1) % f.len()]), i);
        }
    }
    let mut m = 180.0f64;
    for (&(a, b), &i) in &de {
        if let Some(&j) = de.get(&(b, a)) {
            m = m.min(180.0 - dot(&ns[i], &ns[j]).clamp(-1.0, 1.0).acos().to_degrees());
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_tets_of_a_convex_bipyramid_merge_and_a_nonconvex_pair_does_not() {
        // Triangle (0,1,2) with apexes above and below: the bipyramid is convex.
        let mut p: Vec<P3> = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.3, 0.3, 1.0], [0.3, 0.3, -1.0]];
        let tets = [[0u32, 1, 2, 3], [1, 0, 2, 4]];
        for t in &tets {
            let q = t.map(|i| p[i as usize]);
            assert!(orient(&q[0], &q[1], &q[2], &q[3]) > 0.0);
        }
        let m = merge(&p, &tets, 10.0);
        assert_eq!(m.blocks.len(), 1);
        assert_eq!(m.blocks[0].faces.len(), 6);
        assert!(m.shared.is_empty());
        // Diameter (apex to apex, 2) above twice the bound: no merge, one interface.
        let m = merge(&p, &tets, 0.9);
        assert_eq!(m.blocks.len(), 2);
        assert_eq!(m.shared.len(), 1);
        assert!((m.shared[0].2 - 0.5).abs() < 1e-12);
        // Move the lower apex outside the prism over the triangle: the union is not convex.
        p[4] = [2.0, 2.0, -0.1];
        let tets = [[0u32, 1, 2, 3], [0, 1, 4, 2]];
        let q = tets[1].map(|i| p[i as usize]);
        let tets = if orient(&q[0], &q[1], &q[2], &q[3]) > 0.0 { tets } else { [[0, 1, 2, 3], [1, 0, 4, 2]] };
        let m = merge(&p, &tets, 10.0);
        assert_eq!(m.blocks.len(), 2, "non-convex union must not merge");
    }
}
