//! Topological sliver removal on the final blocks: edge removal and 2-3 flips, never touching
//! the surface (Shewchuk, "Two discrete optimization algorithms for the topological improvement
//! of tetrahedral meshes", 2002; the flips of Klingner & Shewchuk 2007).
//!
//! Vertex perturbation moves interior vertices only, so a sliver whose four vertices are all on
//! the surface (two nearly co-planar surface triangles over a convex edge, or four nearly
//! co-circular surface points) survives it. Such a block always has an interior edge or face
//! (its small dihedral angle sits at the chord between the two surface triangles): edge removal
//! replaces the ring of tets around an interior edge `c-d` by the best triangulation of the ring
//! polygon (Klincsek's dynamic programme, maximising the worst dihedral angle), each ring
//! triangle coned to `c` and `d`; a 2-3 flip replaces two tets sharing an interior face by three
//! around the edge joining their apexes. A move is kept only if every new tet is positively
//! oriented (exact `orient3d`: then the new tets tile the same region) and the worst dihedral
//! strictly improves, so the union, its boundary (the surface triangles are never removed: only
//! faces through an interior edge, or an interior face, are) and the volume are unchanged and
//! the loop terminates.

#![allow(clippy::needless_range_loop)]

use crate::delaunay::orient;
use crate::geom::*;
use crate::geom::{FastMap as HashMap, FastSet as HashSet};
use rand::{Rng, SeedableRng};

const NONE: u32 = u32::MAX;

/// A candidate flip: (worst new dihedral, worst old dihedral, removed tets, new tets, whether
/// it is an edge removal).
type Move = (f64, f64, Vec<u32>, Vec<[u32; 4]>, bool);

/// What the flips did.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct FlipStats {
    pub slivers_before: usize,
    pub edge_removals: usize,
    pub flips23: usize,
    pub insertions: usize,
    pub smoothed: usize,
    pub slivers_after: usize,
}

fn key(a: u32, b: u32, c: u32) -> [u32; 3] {
    let mut k = [a, b, c];
    k.sort_unstable();
    k
}

struct Mesh {
    p: Vec<P3>,
    tets: Vec<[u32; 4]>,
    alive: Vec<bool>,
    faces: HashMap<[u32; 3], [u32; 2]>,
    /// Boundary faces (oriented so that `(f, p)` is positive for an inner `p`) of the last
    /// accepted [`Mesh::insertion`] cavity.
    cavity_faces_cache: Option<Vec<([u32; 3], u32)>>,
}

impl Mesh {
    fn q(&self, t: &[u32; 4]) -> f64 {
        let tp = t.map(|i| self.p[i as usize]);
        if orient(&tp[0], &tp[1], &tp[2], &tp[3]) <= 0.0 {
            return -1.0;
        }
        min_dihedral_deg(&tp)
    }

    fn faces_of(t: &[u32; 4]) -> [[u32; 3]; 4] {
        [key(t[1], t[2], t[3]), key(t[0], t[2], t[3]), key(t[0], t[1], t[3]), key(t[0], t[1], t[2])]
    }

    fn add(&mut self, t: [u32; 4]) {
        let id = self.tets.len() as u32;
        self.tets.push(t);
        self.alive.push(true);
        for f in Self::faces_of(&t) {
            let e = self.faces.entry(f).or_insert([NONE; 2]);
            if e[0] == NONE {
                e[0] = id;
            } else {
                e[1] = id;
            }
        }
    }

    fn kill(&mut self, id: u32) {
        self.alive[id as usize] = false;
        let t = self.tets[id as usize];
        for f in Self::faces_of(&t) {
            if let Some(e) = self.faces.get_mut(&f) {
                if e[0] == id {
                    e[0] = e[1];
                }
                e[1] = NONE;
                if e[0] == NONE {
                    self.faces.remove(&f);
                }
            }
        }
    }

    fn other(&self, f: &[u32; 3], t: u32) -> u32 {
        match self.faces.get(f) {
            Some(e) if e[0] == t => e[1],
            Some(e) if e[1] == t => e[0],
            _ => NONE,
        }
    }

    /// Tets around vertex `v`, found from tet `t0` across faces through `v`.
    fn star(&self, v: u32, t0: u32) -> Vec<u32> {
        let mut out = vec![t0];
        let mut i = 0;
        while i < out.len() {
            let t = out[i];
            i += 1;
            for f in Self::faces_of(&self.tets[t as usize]) {
                if !f.contains(&v) {
                    continue;
                }
                let n = self.other(&f, t);
                if n != NONE && !out.contains(&n) {
                    out.push(n);
                }
            }
        }
        out
    }

    /// Move interior vertex `v` (seeded random hill-climb) to raise the worst dihedral of its
    /// star; kept only if it improves and every star tet stays positively oriented (then the
    /// star still tiles the same region: its boundary does not move).
    fn smooth(&mut self, v: u32, t0: u32) -> bool {
        let star = self.star(v, t0);
        let score = |m: &Mesh, q: &P3| -> f64 {
            let mut w = f64::INFINITY;
            for &t in &star {
                let tp = m.tets[t as usize].map(|x| if x == v { *q } else { m.p[x as usize] });
                if orient(&tp[0], &tp[1], &tp[2], &tp[3]) <= 0.0 {
                    return -1.0;
                }
                w = w.min(min_dihedral_deg(&tp));
            }
            w
        };
        let p0 = self.p[v as usize];
        let old = score(self, &p0);
        let lmin = star
            .iter()
            .flat_map(|&t| self.tets[t as usize])
            .filter(|&x| x != v)
            .map(|x| dist(&self.p[x as usize], &p0))
            .fold(f64::INFINITY, f64::min);
        let mut best = (old, p0);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(v as u64 ^ 0x5eed);
        let mut r = 0.3 * lmin;
        for _ in 0..80 {
            let d = [rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)];
            let q = add(&best.1, &scale(&d, r));
            let w = score(self, &q);
            if w > best.0 {
                best = (w, q);
            } else {
                r *= 0.95;
            }
        }
        if best.0 > old + 1e-9 {
            self.p[v as usize] = best.1;
            true
        } else {
            false
        }
    }

    /// Best interior point to star the cavity of tet `b` grown `layers` times across
    /// non-surface faces: (worst new dihedral, cavity tets, point), if it beats the cavity's
    /// worst tet. Candidates: the cavity's vertex centroid, points under each surface face
    /// along its inward normal at 0.2-0.8 of its mean edge, and their midpoints with the
    /// centroid; a candidate is valid when every coned tet is positively oriented (exact), i.e.
    /// the cavity is star-shaped from it, so the new tets tile the cavity.
    fn insertion(&mut self, b: u32, surface: &HashSet<[u32; 3]>, layers: usize) -> Option<(f64, Vec<u32>, P3)> {
        let mut cav: Vec<u32> = vec![b];
        for _ in 0..layers {
            let mut next = cav.clone();
            for &t in &cav {
                for f in Self::faces_of(&self.tets[t as usize]) {
                    if surface.contains(&f) {
                        continue;
                    }
                    let n = self.other(&f, t);
                    if n != NONE && !next.contains(&n) {
                        next.push(n);
                    }
                }
            }
            cav = next;
        }
        let old = cav.iter().map(|&t| self.q(&self.tets[t as usize])).fold(f64::INFINITY, f64::min);
        let mut bfaces: Vec<([u32; 3], u32)> = Vec::new();
        for &t in &cav {
            let tv = self.tets[t as usize];
            for (j, f) in crate::delaunay::FACE.iter().enumerate() {
                let k = key(tv[f[0]], tv[f[1]], tv[f[2]]);
                let n = self.other(&k, t);
                if n != NONE && cav.contains(&n) {
                    continue;
                }
                let _ = j;
                // FACE loops are counter-clockwise seen from outside: reversed, an inner point
                // makes a positive tet.
                bfaces.push(([tv[f[0]], tv[f[2]], tv[f[1]]], t));
            }
        }
        let mut vs: Vec<u32> = bfaces.iter().flat_map(|f| f.0).collect();
        vs.sort_unstable();
        vs.dedup();
        let cen = scale(&vs.iter().fold([0.0; 3], |a, &v| add(&a, &self.p[v as usize])), 1.0 / vs.len() as f64);
        let mut cands = vec![cen];
        for (f, _) in &bfaces {
            if !surface.contains(&key(f[0], f[1], f[2])) {
                continue;
            }
            let [a, bb, c] = f.map(|v| self.p[v as usize]);
            // (a, bb, c) is inward-facing-positive: its normal points into the cavity.
            let n = cross(&sub(&bb, &a), &sub(&c, &a));
            let ln = norm(&n);
            if ln == 0.0 {
                continue;
            }
            let n = scale(&n, 1.0 / ln);
            let fc = scale(&add(&add(&a, &bb), &c), 1.0 / 3.0);
            let h = (dist(&a, &bb) + dist(&bb, &c) + dist(&c, &a)) / 3.0;
            for k in [0.2, 0.35, 0.5, 0.65, 0.8] {
                let q = add(&fc, &scale(&n, k * h));
                cands.push(q);
                cands.push(scale(&add(&q, &cen), 0.5));
            }
        }
        for &t in &cav {
            let tp = self.tets[t as usize].map(|v| self.p[v as usize]);
            cands.push(scale(&add(&add(&tp[0], &tp[1]), &add(&tp[2], &tp[3])), 0.25));
        }
        let score = |q: &P3| -> f64 {
            let mut w = f64::INFINITY;
            for (f, _) in &bfaces {
                let [a, bb, c] = f.map(|v| self.p[v as usize]);
                if orient(&a, &bb, &c, q) <= 0.0 {
                    return -1.0;
                }
                w = w.min(min_dihedral_deg(&[a, bb, c, *q]));
            }
            w
        };
        let mut best: (f64, P3) = (f64::NEG_INFINITY, cen);
        for q in cands {
            let w = score(&q);
            if w > best.0 {
                best = (w, q);
            }
        }
        // Hill-climb from the best candidate: seeded random steps, shrinking.
        let size = vs.iter().map(|&v| dist(&self.p[v as usize], &cen)).fold(0.0, f64::max);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(b as u64 ^ ((layers as u64) << 40));
        let mut r = 0.25 * size;
        for _ in 0..60 {
            let d = [rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)];
            let q = add(&best.1, &scale(&d, r));
            let w = score(&q);
            if w > best.0 {
                best = (w, q);
            } else {
                r *= 0.93;
            }
        }
        if best.0.partial_cmp(&(old + 1e-9)) != Some(std::cmp::Ordering::Greater) {
            return None;
        }
        let (w, q) = best;
        self.cavity_faces_cache = Some(bfaces);
        Some((w, cav, q))
    }

    /// Ring around interior edge `c-d` starting at tet `t`: ring vertices with
    /// `(c, d, r_i, r_i+1)` positively oriented, and the ring tets; `None` if the ring is open.
    fn ring(&self, t: u32, c: u32, d: u32) -> Option<(Vec<u32>, Vec<u32>)> {
        let tv = self.tets[t as usize];
        let rest: Vec<u32> = tv.iter().copied().filter(|&v| v != c && v != d).collect();
        let (mut x, mut y) = (rest[0], rest[1]);
        if !even(&tv, [c, d, x, y]) {
            std::mem::swap(&mut x, &mut y);
        }
        let start = x;
        let mut verts = vec![x];
        let mut tets = vec![t];
        let mut cur = t;
        loop {
            let n = self.other(&key(c, d, y), cur);
            if n == NONE {
                return None;
            }
            if y == start {
                return if n == t { Some((verts, tets)) } else { None };
            }
            let nv = self.tets[n as usize];
            let z = *nv.iter().find(|&&v| v != c && v != d && v != y)?;
            verts.push(y);
            tets.push(n);
            cur = n;
            y = z;
            if tets.len() > 16 {
                return None;
            }
        }
    }
}

fn alive_count(m: &Mesh) -> usize {
    m.alive.iter().filter(|&&a| a).count()
}

/// Whether `perm` (the same four ids) is an even permutation of `t`.
fn even(t: &[u32; 4], perm: [u32; 4]) -> bool {
    let pos = perm.map(|v| t.iter().position(|&x| x == v).unwrap());
    let mut inv = 0;
    for i in 0..4 {
        for j in i + 1..4 {
            if pos[i] > pos[j] {
                inv += 1;
            }
        }
    }
    inv % 2 == 0
}

/// Best triangulation of the ring polygon around `c-d`: (worst dihedral, new tets).
fn edge_removal(m: &Mesh, ring: &[u32], c: u32, d: u32) -> Option<(f64, Vec<[u32; 4]>)> {
    let n = ring.len();
    if n < 3 {
        return None;
    }
    let tri_q = |i: usize, k: usize, j: usize| -> f64 {
        let (a, b, e) = (ring[i], ring[k], ring[j]);
        m.q(&[a, b, e, d]).min(m.q(&[b, a, e, c]))
    };
    let mut best = vec![vec![f64::INFINITY; n]; n];
    let mut arg = vec![vec![0usize; n]; n];
    for len in 2..n {
        for i in 0..n - len {
            let j = i + len;
            let mut b = f64::NEG_INFINITY;
            for k in i + 1..j {
                let v = best[i][k].min(best[k][j]).min(tri_q(i, k, j));
                if v > b {
                    b = v;
                    arg[i][j] = k;
                }
            }
            best[i][j] = b;
        }
    }
    let q = best[0][n - 1];
    if q <= 0.0 {
        return None;
    }
    let mut out = Vec::new();
    let mut stack = vec![(0usize, n - 1)];
    while let Some((i, j)) = stack.pop() {
        if j - i < 2 {
            continue;
        }
        let k = arg[i][j];
        let (a, b, e) = (ring[i], ring[k], ring[j]);
        out.push([a, b, e, d]);
        out.push([b, a, e, c]);
        stack.push((i, k));
        stack.push((k, j));
    }
    Some((q, out))
}

/// Improve blocks with a dihedral angle below `min_deg` by flips that keep every face in
/// `surface` (sorted vertex triples) and every edge in `surface_edges`.
/// Points inserted by `Mesh::insert_points` are appended to `points`.
pub fn flip_slivers(
    points: &mut Vec<P3>,
    tets: &mut Vec<[u32; 4]>,
    surface: &HashSet<[u32; 3]>,
    min_deg: f64,
) -> FlipStats {
    let mut surface_edges: HashSet<(u32, u32)> = HashSet::default();
    for f in surface {
        for (a, b) in [(f[0], f[1]), (f[1], f[2]), (f[0], f[2])] {
            surface_edges.insert((a.min(b), a.max(b)));
        }
    }
    let mut m = Mesh {
        p: std::mem::take(points),
        tets: Vec::with_capacity(tets.len() + 64),
        alive: Vec::new(),
        faces: HashMap::default(),
        cavity_faces_cache: None,
    };
    for t in tets.iter() {
        m.add(*t);
    }
    let surface_verts: HashSet<u32> = surface.iter().flat_map(|f| *f).collect();
    let mut st = FlipStats::default();
    let mut last_bad = usize::MAX;
    for round in 0..16 {
        let mut bad: Vec<(f64, u32)> = (0..m.tets.len())
            .filter(|&t| m.alive[t])
            .map(|t| (m.q(&m.tets[t]), t as u32))
            .filter(|x| x.0 < min_deg)
            .collect();
        bad.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
        if round == 0 {
            st.slivers_before = bad.len();
        }
        // Stop when a round no longer reduces the sliver count (after the first few).
        if round >= 4 && bad.len() >= last_bad {
            break;
        }
        last_bad = bad.len();
        // Smoothing and insertion (hill-climbs) only for a few stubborn slivers: many of them
        // mean a grain thinner than the blocks, where they cannot help and would take minutes.
        let costly = bad.len() <= 16 + alive_count(&m) / 50;
        let mut did = false;
        for &(_, b) in &bad {
            if !m.alive[b as usize] {
                continue;
            }
            let tv = m.tets[b as usize];
            let qb = m.q(&tv);
            if qb >= min_deg {
                continue;
            }
            // Candidates: (worst new quality, worst old quality, removed tets, new tets, kind).
            let mut cand: Option<Move> = None;
            for i in 0..4 {
                for j in i + 1..4 {
                    let (c, d) = (tv[i], tv[j]);
                    if surface_edges.contains(&(c.min(d), c.max(d))) {
                        continue;
                    }
                    let Some((ring, rt)) = m.ring(b, c, d) else { continue };
                    let old = rt.iter().map(|&t| m.q(&m.tets[t as usize])).fold(f64::INFINITY, f64::min);
                    if let Some((q, new)) = edge_removal(&m, &ring, c, d) {
                        if q > old + 1e-9 && cand.as_ref().is_none_or(|c| q > c.0) {
                            cand = Some((q, old, rt, new, true));
                        }
                    }
                }
            }
            for (j, f) in Mesh::faces_of(&tv).iter().enumerate() {
                if surface.contains(f) {
                    continue;
                }
                let n = m.other(f, b);
                if n == NONE {
                    continue;
                }
                let dv = tv[j];
                let nv = m.tets[n as usize];
                let Some(&e) = nv.iter().find(|v| !f.contains(v)) else { continue };
                // Face (u, v, w) oriented so that (u, v, w, d) is positive.
                let fo = crate::delaunay::FACE[j];
                let (u, v, w) = (tv[fo[0]], tv[fo[2]], tv[fo[1]]);
                let new = vec![[u, v, e, dv], [v, w, e, dv], [w, u, e, dv]];
                let q = new.iter().map(|t| m.q(t)).fold(f64::INFINITY, f64::min);
                let old = qb.min(m.q(&nv));
                if q > old + 1e-9 && cand.as_ref().is_none_or(|c| q > c.0) {
                    cand = Some((q, old, vec![b, n], new, false));
                }
            }
            if cand.is_none() && costly {
                // No flip helps: move one of its interior vertices (smoothing its star) ...
                let mut moved = false;
                for &v in &tv {
                    if surface_verts.contains(&v) {
                        continue;
                    }
                    if m.smooth(v, b) {
                        st.smoothed += 1;
                        moved = true;
                        break;
                    }
                }
                if moved {
                    did = true;
                    continue;
                }
                // ... or insert an interior point into the sliver and its neighbours.
                if let Some((q, rm, pt)) = m.insertion(b, surface, 1).or_else(|| m.insertion(b, surface, 2)) {
                    let pi = m.p.len() as u32;
                    m.p.push(pt);
                    for t in &rm {
                        m.kill(*t);
                    }
                    let _ = q;
                    for (f, _) in m.cavity_faces_cache.take().unwrap() {
                        m.add([f[0], f[1], f[2], pi]);
                    }
                    st.insertions += 1;
                    did = true;
                    continue;
                }
            }
            if let Some((_, _, rm, new, is_edge)) = cand {
                for t in rm {
                    m.kill(t);
                }
                for t in new {
                    m.add(t);
                }
                if is_edge {
                    st.edge_removals += 1;
                } else {
                    st.flips23 += 1;
                }
                did = true;
            }
        }
        if !did {
            break;
        }
    }
    *points = std::mem::take(&mut m.p);
    *tets = (0..m.tets.len()).filter(|&t| m.alive[t]).map(|t| m.tets[t]).collect();
    m.p = points.clone();
    st.slivers_after = tets.iter().filter(|t| m.q(t) < min_deg).count();
    st
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn three_two_flip_removes_a_sliver_edge() {
        // Three tets around the vertical edge c-d; one of them flattened into a sliver by a ring
        // vertex close to the edge. Edge removal gives two tets on the ring triangle.
        let mut p: Vec<P3> =
            vec![[0.0, 0.0, -1.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [-0.5, 0.87, 0.0], [-0.5, -0.87, 0.0]];
        let (c, d) = (0u32, 1u32);
        let mut tets = Vec::new();
        for (x, y) in [(2u32, 3u32), (3, 4), (4, 2)] {
            let t = [c, d, x, y];
            let tp = t.map(|i| p[i as usize]);
            assert!(orient(&tp[0], &tp[1], &tp[2], &tp[3]) > 0.0);
            tets.push(t);
        }
        let vol = |p: &[P3], ts: &[[u32; 4]]| -> f64 {
            ts.iter()
                .map(|t| {
                    let q = t.map(|i| p[i as usize]);
                    crate::delaunay::tet_volume(&q[0], &q[1], &q[2], &q[3])
                })
                .sum()
        };
        let v0 = vol(&p, &tets);
        // Boundary faces of the three tets count as surface: they must be kept.
        let mut surface = HashSet::default();
        for t in &tets {
            surface.insert(key(t[0], t[2], t[3]));
            surface.insert(key(t[1], t[2], t[3]));
        }
        let st = flip_slivers(&mut p, &mut tets, &surface, 60.0);
        assert_eq!(st.edge_removals, 1, "{st:?}");
        assert_eq!(tets.len(), 2);
        assert!((vol(&p, &tets) - v0).abs() < 1e-12);
        let faces: HashSet<[u32; 3]> = tets.iter().flat_map(Mesh::faces_of).collect();
        assert!(surface.iter().all(|f| faces.contains(f)));
    }
}
