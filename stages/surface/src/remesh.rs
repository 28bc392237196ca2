//! Isotropic remeshing to a target edge length (Botsch & Kobbelt 2004, "A remeshing approach
//! to multiresolution modeling"): per iteration split edges longer than 4/3 L, collapse edges
//! shorter than 4/5 L, flip edges to bring valences towards 6, relax vertices tangentially and
//! project them back onto the input surface (closest point, over a grid of its triangles).
//!
//! Every collapse and flip is checked first: the link condition (so the mesh stays a
//! 2-manifold of the same topology), no vertex below valence 3, no new edge above 4/3 L, and
//! no triangle whose normal turns by more than [`RemeshOptions::max_normal_turn_deg`] or
//! becomes degenerate. A relaxation move that would turn a triangle that far is refused. A
//! final offset along the vertex normals restores the enclosed volume.
//!
//! No self-intersection: at coarse targets (a few edges across a grain, thin parts, necks)
//! those rules alone can fold the surface through itself. Each round therefore runs fast and
//! unchecked, and when its result crosses itself it is redone from the state before step by
//! step (split pass, collapse pass, flips, relaxation), each step checked after it ran; a step
//! that went wrong is redone with every collapse, flip and vertex move tested against the
//! triangles near it (a hash grid of faces; the exact predicate of
//! [`crate::spatial::self_intersections`]) and refused if it would cross one. Where a coarse edge does not fit, the surface thus stays locally finer: the
//! target is capped by the local feature size implicitly, and the result is always valid.

use crate::spatial::{contacts, triangles_meet, TriangleGrid};
use crate::{SurfaceError, TriMesh};
use rayon::prelude::*;

/// Remeshing parameters.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RemeshOptions {
    /// Split / collapse / flip / relax rounds.
    pub iterations: usize,
    /// Largest turn of any triangle normal a collapse or flip may cause, degrees.
    pub max_normal_turn_deg: f64,
    /// Restore the input's enclosed volume by a normal offset at the end.
    pub restore_volume: bool,
    /// Relative volume tolerance of that restoration.
    pub volume_tolerance: f64,
    /// Keep the surface free of self-intersections: each round runs unchecked first and, if
    /// its result crosses itself, is redone step by step, a step that goes wrong again redone
    /// with every collapse, flip and vertex move checked against the nearby triangles
    /// (refused when it would cross one). The result is checked
    /// once more at the end ([`SurfaceError::InvalidMesh`] if it still crosses itself, which
    /// only an input that already does can cause). False: no checks at all.
    pub check_self_intersections: bool,
    /// Check every operation from the start instead of only redoing rounds that went wrong
    /// (same guarantee, slower; for tests of the checked path).
    pub check_every_operation: bool,
}

impl Default for RemeshOptions {
    fn default() -> Self {
        RemeshOptions {
            iterations: 6,
            max_normal_turn_deg: 60.0,
            restore_volume: true,
            volume_tolerance: 1e-4,
            check_self_intersections: true,
            check_every_operation: false,
        }
    }
}

type V3 = [f64; 3];
fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn scale(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: V3, b: V3) -> V3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
fn len(a: V3) -> f64 {
    dot(a, a).sqrt()
}
fn tri_n(a: V3, b: V3, c: V3) -> V3 {
    cross(sub(b, a), sub(c, a))
}

/// Faces bucketed by the cells of a uniform grid that their bounding boxes overlap, for the
/// local self-intersection checks. Cells hash into a table of chained entries (no storage per
/// cell; a collision only adds candidates, which the box test drops). A changed face is
/// inserted again and its old entries go stale; queries filter them, `rebuild` drops them.
#[derive(Clone)]
struct FaceHash {
    inv_cell: f64,
    /// Chain heads per bucket (`u32::MAX`: empty); length a power of two.
    head: Vec<u32>,
    /// (face, next entry) chains.
    entry: Vec<(u32, u32)>,
    /// Faces spanning too many cells to bucket: tested by every query.
    big: Vec<u32>,
}

/// A face or query box spanning more cells than this goes to [`FaceHash::big`] / scans them all.
const MAX_CELLS: i64 = 512;

impl FaceHash {
    fn clear(&mut self, inv_cell: f64, faces: usize) {
        self.inv_cell = inv_cell;
        let n = (8 * faces).next_power_of_two().max(64);
        self.head.clear();
        self.head.resize(n, u32::MAX);
        self.entry.clear();
        self.big.clear();
    }

    fn cells(&self, lo: V3, hi: V3) -> ([i64; 3], [i64; 3], i64) {
        let a: [i64; 3] = std::array::from_fn(|k| (lo[k] * self.inv_cell).floor() as i64);
        let b: [i64; 3] = std::array::from_fn(|k| (hi[k] * self.inv_cell).floor() as i64);
        let n = (0..3).map(|k| b[k] - a[k] + 1).product();
        (a, b, n)
    }

    fn bucket(&self, x: i64, y: i64, z: i64) -> usize {
        let h = (x as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15)
            ^ (y as u64).wrapping_mul(0xc2b2_ae3d_27d4_eb4f)
            ^ (z as u64).wrapping_mul(0x1656_67b1_9e37_79f9);
        ((h ^ (h >> 29)) as usize) & (self.head.len() - 1)
    }

    fn insert(&mut self, f: u32, lo: V3, hi: V3) {
        let (a, b, n) = self.cells(lo, hi);
        if n > MAX_CELLS {
            self.big.push(f);
            return;
        }
        for z in a[2]..=b[2] {
            for y in a[1]..=b[1] {
                for x in a[0]..=b[0] {
                    let h = self.bucket(x, y, z);
                    self.entry.push((f, self.head[h]));
                    self.head[h] = (self.entry.len() - 1) as u32;
                }
            }
        }
    }
}

fn tri_box(t: &[V3; 3]) -> (V3, V3) {
    let lo = std::array::from_fn(|k| t[0][k].min(t[1][k]).min(t[2][k]));
    let hi = std::array::from_fn(|k| t[0][k].max(t[1][k]).max(t[2][k]));
    (lo, hi)
}

fn boxes_overlap(a: &(V3, V3), b: &(V3, V3)) -> bool {
    (0..3).all(|k| a.0[k] <= b.1[k] && b.0[k] <= a.1[k])
}

/// Smallest corner angle of a triangle, degrees (0 for a degenerate one).
fn min_angle(p: &[V3; 3]) -> f64 {
    let mut m = 180.0f64;
    for k in 0..3 {
        let (u, v) = (sub(p[(k + 1) % 3], p[k]), sub(p[(k + 2) % 3], p[k]));
        m = m.min(len(cross(u, v)).atan2(dot(u, v)).to_degrees());
    }
    m
}

/// Triangles below this smallest angle (degrees) are reworked by the final quality pass.
const QUALITY_DEG: f64 = 20.0;
/// The smallest triangle angle (degrees) the remesher promises: the quality pass reworks every
/// triangle below `QUALITY_DEG` (collapses, flips, then relocation of its corners) and what it
/// cannot lift this far is reported by [`angle_warning`] (e.g. a one-voxel pinch where every
/// fix would fold or cross the surface).
pub const MIN_ANGLE_DEG: f64 = 15.0;
/// A relaxation or volume move may not leave a triangle below this angle (degrees) unless
/// it was already worse.
const MOVE_MIN_DEG: f64 = 10.0;

/// A triangle's plane in floating point, for a quick separation test whose answer is certain
/// (distances far above their rounding error); undecided cases go to the exact predicates.
struct Plane {
    a: V3,
    n: V3,
    /// Rounding-error bound per unit of |p - a| + scale.
    err: f64,
    /// Largest coordinate magnitude.
    scale: f64,
}

impl Plane {
    fn new(t: &[V3; 3]) -> Self {
        let n = tri_n(t[0], t[1], t[2]);
        let scale = t.iter().flatten().fold(0.0f64, |m, x| m.max(x.abs()));
        // Generous (~90 ulps) over the rounding of the differences, cross and dot products.
        Plane { a: t[0], n, err: 1e-14 * (len(n) + scale * scale), scale }
    }

    /// Whether the triangle `tj` (corners `pj`) lies strictly on one side of this plane, its
    /// corners shared with `ti` (which touch it there) left out: then they cannot cross.
    fn separates(&self, ti: &[u32; 3], tj: &[u32; 3], pj: &[V3; 3]) -> bool {
        let (mut pos, mut neg) = (false, false);
        for k in 0..3 {
            if ti.contains(&tj[k]) {
                continue;
            }
            let d = sub(pj[k], self.a);
            let s = dot(self.n, d);
            let e = self.err * (len(d) + self.scale);
            if s > e {
                pos = true;
            } else if s < -e {
                neg = true;
            } else {
                return false;
            }
        }
        !(pos && neg)
    }
}

/// A triangle an operation would create: its corners and their positions.
type NewTri = ([u32; 3], [V3; 3]);

/// A mutable triangle mesh with vertex-to-face lists.
#[derive(Clone)]
struct Work {
    p: Vec<V3>,
    tri: Vec<[u32; 3]>,
    alive: Vec<bool>,
    vf: Vec<Vec<u32>>,
    /// Cosine of the largest allowed normal turn.
    cos_turn: f64,
    /// Smallest allowed doubled triangle area, µm².
    min_n: f64,
    /// Target edge, µm.
    l: f64,
    hash: FaceHash,
    /// Query stamps per face (dedup of hash candidates).
    fmark: Vec<u32>,
    qid: u32,
    /// Collapse pass in which each vertex was last merged: one collapse per vertex and pass,
    /// so faces grow at most a few-fold between hash rebuilds.
    vlock: Vec<u32>,
    pass: u32,
    cand: Vec<u32>,
    newt: Vec<NewTri>,
    /// Check every operation for crossings (the hash is kept only then).
    checked: bool,
    /// Smallest angle (degrees) the triangles of a collapse must exceed (0: no requirement).
    need_q: f64,
}

impl Work {
    fn new(m: &TriMesh, cos_turn: f64, l: f64) -> Self {
        let mut vf = vec![Vec::new(); m.vertices.len()];
        for (f, t) in m.triangles.iter().enumerate() {
            for &v in t {
                vf[v as usize].push(f as u32);
            }
        }
        let mut w = Work {
            p: m.vertices.clone(),
            tri: m.triangles.clone(),
            alive: vec![true; m.triangles.len()],
            vf,
            cos_turn,
            min_n: 1e-8 * l * l,
            l,
            hash: FaceHash { inv_cell: 1.0, head: Vec::new(), entry: Vec::new(), big: Vec::new() },
            fmark: Vec::new(),
            qid: 0,
            vlock: vec![0; m.vertices.len()],
            pass: 0,
            cand: Vec::new(),
            newt: Vec::new(),
            checked: false,
            need_q: 0.0,
        };
        w.rebuild_hash();
        w
    }

    fn face_pos(&self, f: u32) -> [V3; 3] {
        self.tri[f as usize].map(|v| self.p[v as usize])
    }

    /// Re-bucket every live face, cells one mean edge long.
    fn rebuild_hash(&mut self) {
        if !self.checked {
            return;
        }
        let (mut sum, mut n) = (0.0, 0usize);
        for (f, t) in self.tri.iter().enumerate() {
            if self.alive[f] {
                for j in 0..3 {
                    sum += len(sub(self.p[t[j] as usize], self.p[t[(j + 1) % 3] as usize]));
                }
                n += 3;
            }
        }
        let cell = if n > 0 && sum > 0.0 { sum / n as f64 } else { 1.0 };
        self.hash.clear(1.0 / cell, n / 3);
        for f in 0..self.tri.len() {
            if self.alive[f] {
                let b = tri_box(&self.face_pos(f as u32));
                self.hash.insert(f as u32, b.0, b.1);
            }
        }
        self.fmark.clear();
        self.fmark.resize(self.tri.len(), 0);
        self.qid = 0;
    }

    /// Put the (changed) faces of `v` in the hash again.
    fn rehash_faces_of(&mut self, v: u32) {
        if !self.checked {
            return;
        }
        for i in 0..self.vf[v as usize].len() {
            let f = self.vf[v as usize][i];
            let b = tri_box(&self.face_pos(f));
            self.hash.insert(f, b.0, b.1);
        }
    }

    /// Live faces whose buckets the box overlaps, each once, into `self.cand`.
    fn query(&mut self, lo: V3, hi: V3) {
        self.cand.clear();
        if self.fmark.len() < self.tri.len() {
            self.fmark.resize(self.tri.len(), 0);
        }
        self.qid = self.qid.wrapping_add(1);
        if self.qid == 0 {
            self.fmark.iter_mut().for_each(|m| *m = 0);
            self.qid = 1;
        }
        let q = self.qid;
        let (a, b, n) = self.hash.cells(lo, hi);
        if n > MAX_CELLS {
            for f in 0..self.tri.len() {
                if self.alive[f] {
                    self.cand.push(f as u32);
                }
            }
            return;
        }
        let push = |f: u32, cand: &mut Vec<u32>, fmark: &mut Vec<u32>| {
            if fmark[f as usize] != q {
                fmark[f as usize] = q;
                cand.push(f);
            }
        };
        for &f in &self.hash.big {
            push(f, &mut self.cand, &mut self.fmark);
        }
        for z in a[2]..=b[2] {
            for y in a[1]..=b[1] {
                for x in a[0]..=b[0] {
                    let mut e = self.hash.head[self.hash.bucket(x, y, z)];
                    while e != u32::MAX {
                        let (f, next) = self.hash.entry[e as usize];
                        push(f, &mut self.cand, &mut self.fmark);
                        e = next;
                    }
                }
            }
        }
        let alive = &self.alive;
        self.cand.retain(|&f| alive[f as usize]);
    }

    /// Whether the triangles in `self.newt` would cross each other or any live face that is
    /// neither in `skip_f` nor has a corner in `skip_v` (those are the faces they replace).
    /// Same predicate as the final [`crate::spatial::self_intersections`] check, so a mesh that
    /// starts clean stays clean, operation by operation.
    fn newt_cross(&mut self, skip_v: &[u32], skip_f: &[u32]) -> bool {
        if !self.checked {
            return false;
        }
        let newt = std::mem::take(&mut self.newt);
        let hit = self.newt_cross_in(&newt, skip_v, skip_f);
        self.newt = newt;
        hit
    }

    fn newt_cross_in(&mut self, newt: &[NewTri], skip_v: &[u32], skip_f: &[u32]) -> bool {
        let boxes: Vec<(V3, V3)> = newt.iter().map(|t| tri_box(&t.1)).collect();
        let mut all = match boxes.first() {
            Some(&b) => b,
            None => return false,
        };
        for b in &boxes[1..] {
            for k in 0..3 {
                all.0[k] = all.0[k].min(b.0[k]);
                all.1[k] = all.1[k].max(b.1[k]);
            }
        }
        for (k, (ti, pi)) in newt.iter().enumerate() {
            for (l, (tj, pj)) in newt.iter().enumerate().skip(k + 1) {
                if boxes_overlap(&boxes[k], &boxes[l]) && triangles_meet(ti, pi, tj, pj) {
                    return true;
                }
            }
        }
        // One query for the whole operation; each candidate is then tested against the new
        // triangles its box overlaps.
        self.query(all.0, all.1);
        let planes: Vec<Plane> = newt.iter().map(|t| Plane::new(&t.1)).collect();
        for &f in &self.cand {
            let tj = self.tri[f as usize];
            let pj = tj.map(|v| self.p[v as usize]);
            let bj = tri_box(&pj);
            if !boxes_overlap(&all, &bj) || skip_f.contains(&f) || tj.iter().any(|v| skip_v.contains(v)) {
                continue;
            }
            for (k, (ti, pi)) in newt.iter().enumerate() {
                if !boxes_overlap(&boxes[k], &bj) || planes[k].separates(ti, &tj, &pj) {
                    continue;
                }
                if Plane::new(&pj).separates(&tj, ti, pi) || !triangles_meet(ti, pi, &tj, &pj) {
                    continue;
                }
                return true;
            }
        }
        false
    }

    fn normal(&self, f: u32) -> V3 {
        let t = self.tri[f as usize];
        tri_n(self.p[t[0] as usize], self.p[t[1] as usize], self.p[t[2] as usize])
    }

    /// The faces (a, b, c) and (b, a, d) of edge a-b, with c and d; None unless exactly two.
    fn edge(&self, a: u32, b: u32) -> Option<(u32, u32, u32, u32)> {
        let (mut f1, mut f2) = (None, None);
        let mut n = 0;
        for &f in &self.vf[a as usize] {
            let t = self.tri[f as usize];
            let i = t.iter().position(|&x| x == a)?;
            let (nx, pv) = (t[(i + 1) % 3], t[(i + 2) % 3]);
            if nx == b {
                f1 = Some((f, pv));
                n += 1;
            } else if pv == b {
                f2 = Some((f, nx));
                n += 1;
            }
        }
        match (f1, f2) {
            (Some((f1, c)), Some((f2, d))) if n == 2 => Some((f1, f2, c, d)),
            _ => None,
        }
    }

    fn neighbours(&self, v: u32, out: &mut Vec<u32>) {
        out.clear();
        // Closed manifold: each neighbour is the successor of v in exactly one face.
        for &f in &self.vf[v as usize] {
            let t = self.tri[f as usize];
            let i = if t[0] == v {
                0
            } else if t[1] == v {
                1
            } else {
                2
            };
            let w = t[(i + 1) % 3];
            if !out.contains(&w) {
                out.push(w);
            }
        }
    }

    fn edges(&self) -> Vec<(u32, u32)> {
        let mut e = Vec::with_capacity(self.tri.len() * 3 / 2);
        for (f, t) in self.tri.iter().enumerate() {
            if !self.alive[f] {
                continue;
            }
            for j in 0..3 {
                let (a, b) = (t[j], t[(j + 1) % 3]);
                if a < b {
                    e.push((a, b));
                }
            }
        }
        e
    }

    fn elen(&self, a: u32, b: u32) -> f64 {
        len(sub(self.p[a as usize], self.p[b as usize]))
    }

    fn remove_face_from(&mut self, v: u32, f: u32) {
        let l = &mut self.vf[v as usize];
        if let Some(i) = l.iter().position(|&x| x == f) {
            l.swap_remove(i);
        }
    }

    /// Split at the midpoint: the four new triangles lie in the two old ones' planes, so no
    /// crossing can appear (the hash is rebuilt before the next checked pass).
    fn split(&mut self, a: u32, b: u32) -> bool {
        let Some((f1, f2, c, d)) = self.edge(a, b) else { return false };
        let m = self.p.len() as u32;
        self.p.push(scale(add(self.p[a as usize], self.p[b as usize]), 0.5));
        self.vf.push(Vec::new());
        self.vlock.push(0);
        let f3 = self.tri.len() as u32;
        let f4 = f3 + 1;
        self.tri[f1 as usize] = [a, m, c];
        self.tri.push([m, b, c]);
        self.tri[f2 as usize] = [b, m, d];
        self.tri.push([m, a, d]);
        self.alive.push(true);
        self.alive.push(true);
        self.remove_face_from(a, f2);
        self.vf[a as usize].push(f4);
        self.remove_face_from(b, f1);
        self.vf[b as usize].push(f3);
        self.vf[c as usize].push(f3);
        self.vf[d as usize].push(f4);
        self.vf[m as usize].extend_from_slice(&[f1, f3, f2, f4]);
        true
    }

    /// The sharpest crease (interior dihedral angle, degrees; 180 = flat) along the edges of
    /// the triangles `ts`, each edge's other face taken from `ts` itself or else from the live
    /// faces that have no corner in `replaced` (faces that `ts` stands for).
    fn sharpest_crease(&self, ts: &[NewTri], replaced: &[u32]) -> f64 {
        let mut m = 180.0f64;
        for (t, pos) in ts {
            let n = tri_n(pos[0], pos[1], pos[2]);
            for k in 0..3 {
                let (u, v) = (t[k], t[(k + 1) % 3]);
                let has = |x: &[u32; 3]| (0..3).any(|i| x[i] == v && x[(i + 1) % 3] == u);
                let o = match ts.iter().find(|x| has(&x.0)) {
                    Some((_, q)) => tri_n(q[0], q[1], q[2]),
                    None => match self.vf[v as usize].iter().find(|&&g| {
                        let x = self.tri[g as usize];
                        has(&x) && !x.iter().any(|c| replaced.contains(c))
                    }) {
                        Some(&g) => self.normal(g),
                        None => continue,
                    },
                };
                let c = dot(n, o) / (len(n) * len(o));
                if c.is_finite() {
                    m = m.min(180.0 - c.clamp(-1.0, 1.0).acos().to_degrees());
                }
            }
        }
        m
    }

    /// Whether moving the faces of `vs` (except `skip`) by substituting `subst` keeps
    /// every normal within the allowed turn and non-degenerate.
    fn faces_ok(&self, vs: &[u32], skip: &[u32], subst: &dyn Fn(u32) -> V3) -> bool {
        // The neighbourhood's mean normal: a reference that successive operations cannot
        // turn step by step into a fold.
        let mut nn = [0.0; 3];
        for &v in vs {
            for &f in &self.vf[v as usize] {
                nn = add(nn, self.normal(f));
            }
        }
        let lnn = len(nn);
        for &v in vs {
            for &f in &self.vf[v as usize] {
                if skip.contains(&f) {
                    continue;
                }
                let t = self.tri[f as usize];
                let old = self.normal(f);
                let new = tri_n(subst(t[0]), subst(t[1]), subst(t[2]));
                let (lo, ln) = (len(old), len(new));
                if ln <= self.min_n || dot(nn, new) < self.cos_turn * lnn * ln {
                    return false;
                }
                if lo > self.min_n && dot(old, new) < self.cos_turn * lo * ln {
                    return false;
                }
                if lo <= self.min_n && dot(old, new) < 0.0 {
                    return false;
                }
            }
        }
        true
    }

    /// Whether merging a and b at `m` keeps every rule (edge length, normals, no crossing).
    #[allow(clippy::too_many_arguments)]
    fn collapse_ok(&mut self, a: u32, b: u32, f1: u32, f2: u32, m: V3, hi: f64, na: &[u32], nb: &[u32]) -> bool {
        if na.iter().chain(nb.iter()).any(|&w| w != a && w != b && len(sub(self.p[w as usize], m)) > hi) {
            return false;
        }
        let subst = |v: u32| if v == a || v == b { m } else { self.p[v as usize] };
        // The quality pass (need_q > 0) moves vertices by a fraction of an edge to remove a
        // needle, which can turn its neighbours' normals far (a needle across a thin rim):
        // there it only refuses reversed or degenerate faces and any sharper crease.
        let loose = self.need_q > 0.0;
        if !loose && !self.faces_ok(&[a, b], &[f1, f2], &subst) {
            return false;
        }
        // The fan around the merged vertex must not cross the rest of the surface (thin parts,
        // necks, folds at coarse targets).
        let mut newt = std::mem::take(&mut self.newt);
        newt.clear();
        for &f in self.vf[a as usize].iter().chain(&self.vf[b as usize]) {
            if f == f1 || f == f2 {
                continue;
            }
            let t = self.tri[f as usize].map(|v| if v == a { b } else { v });
            newt.push((t, t.map(subst)));
        }
        self.newt = newt;
        if loose {
            if self.newt.iter().any(|t| min_angle(&t.1) <= self.need_q) {
                return false;
            }
            for (f, (_, pos)) in
                self.vf[a as usize].iter().chain(&self.vf[b as usize]).filter(|&&f| f != f1 && f != f2).zip(&self.newt)
            {
                let (o, n) = (self.normal(*f), tri_n(pos[0], pos[1], pos[2]));
                if len(n) <= self.min_n || dot(o, n) <= 0.0 {
                    return false;
                }
            }
            let old: Vec<NewTri> = self.vf[a as usize]
                .iter()
                .chain(&self.vf[b as usize])
                .map(|&f| (self.tri[f as usize], self.face_pos(f)))
                .collect();
            let before = self.sharpest_crease(&old, &[]);
            let newt = std::mem::take(&mut self.newt);
            let after = self.sharpest_crease(&newt, &[a, b]);
            self.newt = newt;
            if after < before.min(30.0) {
                return false;
            }
        }
        !self.newt_cross(&[a, b], &[])
    }

    fn collapse(&mut self, a: u32, b: u32, hi: f64, na: &mut Vec<u32>, nb: &mut Vec<u32>) -> bool {
        if self.vlock[a as usize] == self.pass || self.vlock[b as usize] == self.pass {
            return false;
        }
        let Some((f1, f2, c, d)) = self.edge(a, b) else { return false };
        if c == d || self.vf[c as usize].len() <= 3 || self.vf[d as usize].len() <= 3 {
            return false;
        }
        self.neighbours(a, na);
        self.neighbours(b, nb);
        // Link condition: a and b share exactly the neighbours c and d.
        let common = na.iter().filter(|x| nb.contains(x)).count();
        if common != 2 {
            return false;
        }
        // The midpoint first; where that folds a face (a needle next to a crease), an end.
        let (pa, pb) = (self.p[a as usize], self.p[b as usize]);
        let Some(m) =
            [scale(add(pa, pb), 0.5), pb, pa].into_iter().find(|&m| self.collapse_ok(a, b, f1, f2, m, hi, na, nb))
        else {
            return false;
        };
        // Apply: a disappears into b, which moves to m.
        self.alive[f1 as usize] = false;
        self.alive[f2 as usize] = false;
        for v in [a, b, c, d] {
            self.remove_face_from(v, f1);
            self.remove_face_from(v, f2);
        }
        let fa = std::mem::take(&mut self.vf[a as usize]);
        for &f in &fa {
            for x in self.tri[f as usize].iter_mut() {
                if *x == a {
                    *x = b;
                }
            }
        }
        self.vf[b as usize].extend_from_slice(&fa);
        self.p[b as usize] = m;
        self.rehash_faces_of(b);
        self.vlock[b as usize] = self.pass;
        true
    }

    fn flip(&mut self, a: u32, b: u32, buf: &mut Vec<u32>) -> bool {
        let Some((f1, f2, c, d)) = self.edge(a, b) else { return false };
        if c == d {
            return false;
        }
        let val = |v: u32| self.vf[v as usize].len() as i64;
        let (va, vb, vc, vd) = (val(a), val(b), val(c), val(d));
        if va <= 3 || vb <= 3 {
            return false;
        }
        let dev = |x: i64| (x - 6) * (x - 6);
        let before = dev(va) + dev(vb) + dev(vc) + dev(vd);
        let after = dev(va - 1) + dev(vb - 1) + dev(vc + 1) + dev(vd + 1);
        if after >= before {
            return false;
        }
        self.neighbours(c, buf);
        if buf.contains(&d) {
            return false;
        }
        let [pa, pb, pc, pd] = [a, b, c, d].map(|v| self.p[v as usize]);
        let (n1, n2) = (tri_n(pa, pd, pc), tri_n(pd, pb, pc));
        let (o1, o2) = (self.normal(f1), self.normal(f2));
        for n in [n1, n2] {
            let ln = len(n);
            if ln <= self.min_n {
                return false;
            }
            for o in [o1, o2] {
                let lo = len(o);
                if lo > self.min_n && dot(n, o) < self.cos_turn * ln * lo {
                    return false;
                }
            }
        }
        if dot(n1, n2) < self.cos_turn * len(n1) * len(n2) {
            return false;
        }
        // No cap or needle for a better valence.
        let q_new = min_angle(&[pa, pd, pc]).min(min_angle(&[pd, pb, pc]));
        if q_new < 15.0 && q_new < min_angle(&[pa, pb, pc]).min(min_angle(&[pb, pa, pd])) {
            return false;
        }
        self.flip_apply(a, b, f1, f2, c, d)
    }

    /// Replace faces (a, b, c), (b, a, d) by (a, d, c), (d, b, c) unless they would meet
    /// another face.
    #[allow(clippy::too_many_arguments)]
    fn flip_apply(&mut self, a: u32, b: u32, f1: u32, f2: u32, c: u32, d: u32) -> bool {
        let [pa, pb, pc, pd] = [a, b, c, d].map(|v| self.p[v as usize]);
        self.newt.clear();
        self.newt.push(([a, d, c], [pa, pd, pc]));
        self.newt.push(([d, b, c], [pd, pb, pc]));
        if self.newt_cross(&[], &[f1, f2]) {
            return false;
        }
        self.tri[f1 as usize] = [a, d, c];
        self.tri[f2 as usize] = [d, b, c];
        self.remove_face_from(b, f1);
        self.vf[d as usize].push(f1);
        self.remove_face_from(a, f2);
        self.vf[c as usize].push(f2);
        if self.checked {
            for f in [f1, f2] {
                let bx = tri_box(&self.face_pos(f));
                self.hash.insert(f, bx.0, bx.1);
            }
        }
        true
    }

    /// Flip a-b where that raises the smaller smallest angle of its two faces (by > 1°; only
    /// where it is below 30°), the new edge's midpoint stays within L/20 (plus the old edge's
    /// own distance) of the input surface and the new normals stay within the allowed turn of
    /// the old faces' mean: removes caps and needles that valence flips left.
    fn quality_flip(&mut self, a: u32, b: u32, target: &TriangleGrid, buf: &mut Vec<u32>) -> bool {
        let Some((f1, f2, c, d)) = self.edge(a, b) else { return false };
        if c == d || self.vf[a as usize].len() <= 3 || self.vf[b as usize].len() <= 3 {
            return false;
        }
        let [pa, pb, pc, pd] = [a, b, c, d].map(|v| self.p[v as usize]);
        let q_old = min_angle(&[pa, pb, pc]).min(min_angle(&[pb, pa, pd]));
        if q_old >= 30.0 {
            return false;
        }
        let q_new = min_angle(&[pa, pd, pc]).min(min_angle(&[pd, pb, pc]));
        if q_new <= q_old + 1.0 {
            return false;
        }
        self.neighbours(c, buf);
        if buf.contains(&d) {
            return false;
        }
        let (n1, n2) = (tri_n(pa, pd, pc), tri_n(pd, pb, pc));
        let mean = add(self.normal(f1), self.normal(f2));
        for n in [n1, n2] {
            let ln = len(n);
            if ln <= self.min_n || dot(n, mean) < self.cos_turn * ln * len(mean) {
                return false;
            }
        }
        let dist = |p: V3| target.closest_point(p).map_or(0.0, |c| len(sub(c.0, p)));
        if dist(scale(add(pc, pd), 0.5)) > 0.05 * self.l + dist(scale(add(pa, pb), 0.5)) {
            return false;
        }
        let before =
            self.sharpest_crease(&[(self.tri[f1 as usize], [pa, pb, pc]), (self.tri[f2 as usize], [pb, pa, pd])], &[]);
        let after = self.sharpest_crease(&[([a, d, c], [pa, pd, pc]), ([d, b, c], [pd, pb, pc])], &[]);
        if after < before.min(30.0) {
            return false;
        }
        self.flip_apply(a, b, f1, f2, c, d)
    }

    /// Final quality pass: flips that raise the smallest angle, then collapses of the shortest
    /// edge of every triangle below [`QUALITY_DEG`] (needles), each accepted only when every
    /// triangle it makes beats the worst one it removes or changes, and each checked
    /// against crossings like any other operation; repeated while anything changes.
    fn cleanup(&mut self, target: &TriangleGrid, hi: f64) {
        let (mut b1, mut b2) = (Vec::new(), Vec::new());
        for _ in 0..8 {
            let mut n = 0;
            self.rebuild_hash();
            for (a, b) in self.edges() {
                if self.quality_flip(a, b, target, &mut b1) {
                    n += 1;
                }
            }
            self.pass += 1;
            self.rebuild_hash();
            for f in 0..self.tri.len() {
                if !self.alive[f] {
                    continue;
                }
                let t = self.tri[f];
                let p = self.face_pos(f as u32);
                if min_angle(&p) >= QUALITY_DEG {
                    continue;
                }
                // The shortest edge first; where that collapse is refused (a cap, or a guard
                // at a crease), the next shorter one.
                let mut ks = [0usize, 1, 2];
                ks.sort_by(|&i, &j| len(sub(p[i], p[(i + 1) % 3])).total_cmp(&len(sub(p[j], p[(j + 1) % 3]))));
                for k in ks {
                    let (a, b) = (t[k], t[(k + 1) % 3]);
                    let worst = [a, b]
                        .iter()
                        .flat_map(|&v| self.vf[v as usize].iter())
                        .map(|&g| min_angle(&self.face_pos(g)))
                        .fold(180.0f64, f64::min);
                    self.need_q = worst;
                    let done = self.collapse(a, b, hi, &mut b1, &mut b2);
                    self.need_q = 0.0;
                    if done {
                        n += 1;
                        break;
                    }
                }
            }
            n += self.relocate_bad(Some(target));
            if n == 0 {
                break;
            }
        }
    }

    /// Move `v` towards the centroid of its neighbours, in its tangent plane and (with a
    /// `target`) projected back onto the input surface, where that raises the smallest angle of
    /// its faces: the fallback for a needle or cap whose collapses and flips were all refused
    /// (a valence-3 neighbour, a crease, a thin part). Whole, half and quarter steps are tried;
    /// every guard of a collapse holds (no reversed or degenerate face, no normal turn beyond
    /// the allowed one, no sharper crease, no crossing).
    fn relocate(&mut self, v: u32, target: Option<&TriangleGrid>) -> bool {
        if self.vf[v as usize].is_empty() {
            return false;
        }
        let mut nb = Vec::new();
        self.neighbours(v, &mut nb);
        let mut c = [0.0; 3];
        for &w in &nb {
            c = add(c, self.p[w as usize]);
        }
        c = scale(c, 1.0 / nb.len() as f64);
        let n = self.vertex_normal(v);
        let p = self.p[v as usize];
        let d = sub(c, p);
        let t = add(p, sub(d, scale(n, dot(n, d))));
        let q_old = self.vf[v as usize].iter().map(|&f| min_angle(&self.face_pos(f))).fold(180.0f64, f64::min);
        let old: Vec<NewTri> = self.vf[v as usize].iter().map(|&f| (self.tri[f as usize], self.face_pos(f))).collect();
        let crease_old = self.sharpest_crease(&old, &[]).min(30.0);
        // The smallest angle of v's faces with v at q, None where a face would reverse,
        // degenerate, turn too far or not beat the worst angle now.
        let star = |w: &Work, q: V3| -> Option<f64> {
            let mut m = 180.0f64;
            for &f in &w.vf[v as usize] {
                let pos = w.tri[f as usize].map(|x| if x == v { q } else { w.p[x as usize] });
                let (o, nn) = (w.normal(f), tri_n(pos[0], pos[1], pos[2]));
                let a = min_angle(&pos);
                if len(nn) <= w.min_n || dot(o, nn) < w.cos_turn * len(o) * len(nn) || a <= q_old {
                    return None;
                }
                m = m.min(a);
            }
            Some(m)
        };
        let put = |q: V3| target.and_then(|g| g.closest_point(q)).map_or(q, |c| c.0);
        // Candidates: whole, half and quarter steps to the centroid; then, should all of them
        // fail, a pattern of tangential steps (8 directions, 1/4, 1/8, 1/16 of the mean
        // neighbour distance), best smallest angle first.
        let mut cands: Vec<V3> = [1.0, 0.5, 0.25].iter().map(|&s| put(add(p, scale(sub(t, p), s)))).collect();
        let mut tried_pattern = false;
        let mut i = 0;
        loop {
            if i == cands.len() {
                if tried_pattern {
                    return false;
                }
                tried_pattern = true;
                let r = nb.iter().map(|&w| len(sub(self.p[w as usize], p))).sum::<f64>() / nb.len() as f64;
                let a = if n[0].abs() < 0.9 { [1.0, 0.0, 0.0] } else { [0.0, 1.0, 0.0] };
                let u = cross(n, a);
                let u = scale(u, 1.0 / len(u));
                let w2 = cross(n, u);
                let mut scored: Vec<(f64, V3)> = Vec::new();
                for s in [0.25, 0.125, 0.0625] {
                    for k in 0..8 {
                        let th = std::f64::consts::FRAC_PI_4 * k as f64;
                        let dir = add(scale(u, th.cos()), scale(w2, th.sin()));
                        let q = put(add(p, scale(dir, s * r)));
                        if let Some(m) = star(self, q) {
                            scored.push((m, q));
                        }
                    }
                }
                scored.sort_by(|x, y| y.0.total_cmp(&x.0));
                cands.extend(scored.into_iter().map(|x| x.1));
                continue;
            }
            let q = cands[i];
            i += 1;
            if star(self, q).is_none() {
                continue;
            }
            let mut newt = std::mem::take(&mut self.newt);
            newt.clear();
            for &f in &self.vf[v as usize] {
                let tr = self.tri[f as usize];
                newt.push((tr, tr.map(|x| if x == v { q } else { self.p[x as usize] })));
            }
            let folds = self.sharpest_crease(&newt, &[v]) < crease_old;
            self.newt = newt;
            if folds || self.newt_cross(&[v], &[]) {
                continue;
            }
            self.p[v as usize] = q;
            self.rehash_faces_of(v);
            return true;
        }
    }

    /// Relocate the corners of every triangle below [`QUALITY_DEG`] (see [`Work::relocate`]),
    /// a few sweeps; returns how many moves were made.
    fn relocate_bad(&mut self, target: Option<&TriangleGrid>) -> usize {
        let mut moved = 0;
        for _ in 0..4 {
            self.rebuild_hash();
            let mut n = 0;
            for f in 0..self.tri.len() {
                if !self.alive[f] || min_angle(&self.face_pos(f as u32)) >= QUALITY_DEG {
                    continue;
                }
                for v in self.tri[f] {
                    if self.relocate(v, target) {
                        n += 1;
                    }
                }
            }
            moved += n;
            if n == 0 {
                break;
            }
        }
        moved
    }

    fn vertex_normal(&self, v: u32) -> V3 {
        let mut n = [0.0; 3];
        for &f in &self.vf[v as usize] {
            n = add(n, self.normal(f));
        }
        let l = len(n);
        if l > 0.0 {
            scale(n, 1.0 / l)
        } else {
            n
        }
    }

    /// Move vertex `v` to `q` unless a face of it would turn by more than the allowed angle
    /// from `ref_n` (normals per face before this round), become degenerate, or cross another
    /// face. Returns whether it moved.
    fn try_move(&mut self, v: u32, q: V3, ref_n: &[V3]) -> bool {
        let mut newt = std::mem::take(&mut self.newt);
        newt.clear();
        let mut ok = true;
        for &f in &self.vf[v as usize] {
            let t = self.tri[f as usize];
            let pos = t.map(|x| if x == v { q } else { self.p[x as usize] });
            let nn = tri_n(pos[0], pos[1], pos[2]);
            let on = ref_n[f as usize];
            if len(nn) <= self.min_n || dot(on, nn) < self.cos_turn * len(on) * len(nn) {
                ok = false;
                break;
            }
            let q = min_angle(&pos);
            if q < MOVE_MIN_DEG && q < min_angle(&self.face_pos(f)) {
                ok = false;
                break;
            }
            newt.push((t, pos));
        }
        self.newt = newt;
        if !ok {
            return false;
        }
        // No sharper crease than there was (or 30°): offsets along vertex normals and
        // relaxation next to thin parts can fold two faces almost flat onto each other.
        let newt = std::mem::take(&mut self.newt);
        let old: Vec<NewTri> = newt.iter().map(|t| (t.0, t.0.map(|x| self.p[x as usize]))).collect();
        let folds = self.sharpest_crease(&newt, &[v]) < self.sharpest_crease(&old, &[]).min(30.0);
        self.newt = newt;
        if folds || self.newt_cross(&[v], &[]) {
            return false;
        }
        self.p[v as usize] = q;
        self.rehash_faces_of(v);
        true
    }

    fn face_normals(&self) -> Vec<V3> {
        (0..self.tri.len() as u32).map(|f| if self.alive[f as usize] { self.normal(f) } else { [0.0; 3] }).collect()
    }

    /// Tangential relaxation towards the neighbour centroid, then projection onto `target`;
    /// targets are found in parallel, moves applied one vertex at a time, each checked.
    fn relax_project(&mut self, target: &TriangleGrid) {
        let nv = self.p.len();
        let newp: Vec<Option<V3>> = (0..nv)
            .into_par_iter()
            .map(|v| {
                if self.vf[v].is_empty() {
                    return None;
                }
                let mut nb = Vec::new();
                self.neighbours(v as u32, &mut nb);
                let mut q = [0.0; 3];
                for &w in &nb {
                    q = add(q, self.p[w as usize]);
                }
                q = scale(q, 1.0 / nb.len() as f64);
                let n = self.vertex_normal(v as u32);
                let p = self.p[v];
                let d = sub(q, p);
                let t = add(p, sub(d, scale(n, dot(n, d))));
                Some(target.closest_point(t).map_or(t, |c| c.0))
            })
            .collect();
        let ref_n = self.face_normals();
        self.rebuild_hash();
        for (v, q) in newp.into_iter().enumerate() {
            if let Some(q) = q {
                if q != self.p[v] {
                    self.try_move(v as u32, q, &ref_n);
                }
            }
        }
    }

    fn volume_area(&self) -> (f64, f64) {
        let (mut vol, mut area) = (0.0, 0.0);
        for (f, t) in self.tri.iter().enumerate() {
            if self.alive[f] {
                let [a, b, c] = t.map(|v| self.p[v as usize]);
                vol += dot(a, cross(b, c)) / 6.0;
                area += 0.5 * len(tri_n(a, b, c));
            }
        }
        (vol, area)
    }

    /// Offset the vertices along their normals so the enclosed volume becomes `v0` (first
    /// order: δ = ΔV / A, up to 16 rounds), each move checked like a relaxation move.
    fn restore_volume(&mut self, v0: f64, tol: f64) {
        // First order converges slowly only where the remesh lost much volume (targets near
        // the grain's size); rounds are cheap on such coarse meshes. Vertices whose move was
        // refused (it would cross a nearby part) leave their share to the others: the next
        // offset is ΔV over the area of the vertices that moved, at most L/5 per round.
        let mut refused = vec![false; self.p.len()];
        for _ in 0..16 {
            let (v, a) = self.volume_area();
            if (v - v0).abs() <= tol * v0.abs() || a <= 0.0 {
                return;
            }
            let mut a_free = 0.0;
            for (f, t) in self.tri.iter().enumerate() {
                if self.alive[f] {
                    let fa = 0.5 * len(self.normal(f as u32)) / 3.0;
                    a_free += t.iter().filter(|&&u| !refused[u as usize]).count() as f64 * fa;
                }
            }
            if a_free <= 0.0 {
                refused.iter_mut().for_each(|r| *r = false);
                a_free = a;
            }
            let delta = ((v0 - v) / a_free).clamp(-0.2 * self.l, 0.2 * self.l);
            let ref_n = self.face_normals();
            self.rebuild_hash();
            for u in 0..self.p.len() as u32 {
                if self.vf[u as usize].is_empty() {
                    continue;
                }
                let n = self.vertex_normal(u);
                let q = add(self.p[u as usize], scale(n, delta));
                refused[u as usize] = !self.try_move(u, q, &ref_n);
            }
        }
    }

    fn to_mesh(&self) -> TriMesh {
        let mut m = TriMesh {
            vertices: self.p.clone(),
            triangles: self.tri.iter().zip(&self.alive).filter(|x| *x.1).map(|x| *x.0).collect(),
        };
        m.compact();
        m
    }
}

/// Remesh the closed manifold `mesh` towards edges of `target_edge_um`, keeping it on the
/// input surface, closed, manifold, outward, and (with `restore_volume`) of the same volume.
pub fn isotropic_remesh(mesh: &TriMesh, target_edge_um: f64, opts: &RemeshOptions) -> Result<TriMesh, SurfaceError> {
    if !(target_edge_um.is_finite() && target_edge_um > 0.0) {
        return Err(SurfaceError::BadParameter {
            name: "target_edge_um",
            value: target_edge_um.to_string(),
            reason: "must be a positive length in micrometres",
        });
    }
    if !(opts.max_normal_turn_deg > 0.0 && opts.max_normal_turn_deg < 180.0) {
        return Err(SurfaceError::BadParameter {
            name: "max_normal_turn_deg",
            value: opts.max_normal_turn_deg.to_string(),
            reason: "must lie strictly between 0 and 180 degrees",
        });
    }
    let topo = mesh.topology();
    if !(topo.is_watertight() && topo.is_manifold()) || mesh.triangles.is_empty() {
        return Err(SurfaceError::InvalidMesh(format!(
            "remeshing needs a closed, consistently oriented manifold; this one has {} boundary, {} non-manifold \
             and {} misoriented edges and {} pinched vertices",
            topo.boundary_edges, topo.nonmanifold_edges, topo.misoriented_edges, topo.nonmanifold_vertices
        )));
    }
    let target = TriangleGrid::new(mesh, 0.0);
    let out = remesh_once(mesh, &target, target_edge_um, opts.max_normal_turn_deg, opts);
    if !opts.check_self_intersections {
        return Ok(out);
    }
    let crossings = contacts(&out).len();
    if crossings == 0 {
        return Ok(out);
    }
    // Every operation keeps a clean surface clean, so the input must have crossed itself.
    let input = contacts(mesh).len();
    Err(SurfaceError::InvalidMesh(if input > 0 {
        format!(
            "the input surface intersects itself ({input} crossing triangle pairs); remeshing keeps such crossings; \
             repair the surface first"
        )
    } else {
        format!(
            "the remeshed surface intersects itself ({crossings} crossing triangle pairs) although the input does \
             not: a bug in bbm-surface's remesher, please report it with the input surface"
        )
    }))
}

/// One step of a round (a split pass, a collapse pass, ...); returns how many operations it made.
type Step<'a> = &'a dyn Fn(&mut Work) -> usize;

/// How a round runs its steps: plainly, or each guarded (see [`guarded`]).
type Runner<'a> = &'a dyn Fn(&mut Work, Step) -> usize;

/// One split / collapse / flip / relax round, each step through `run`.
fn iteration(w: &mut Work, target: &TriangleGrid, lo: f64, hi: f64, run: Runner) {
    let split = |w: &mut Work| {
        let mut n = 0;
        for (a, b) in w.edges() {
            if w.elen(a, b) > hi && w.split(a, b) {
                n += 1;
            }
        }
        n
    };
    for _ in 0..8 {
        if run(w, &split) == 0 {
            break;
        }
    }
    // One collapse per vertex and pass (vertex locks), so more passes than splits.
    let collapse = |w: &mut Work| {
        let (mut b1, mut b2) = (Vec::new(), Vec::new());
        w.pass += 1;
        w.rebuild_hash();
        let mut n = 0;
        for (a, b) in w.edges() {
            if w.vf[a as usize].is_empty() || w.vf[b as usize].is_empty() {
                continue;
            }
            if w.elen(a, b) < lo && w.collapse(a, b, hi, &mut b1, &mut b2) {
                n += 1;
            }
        }
        n
    };
    for _ in 0..16 {
        if run(w, &collapse) == 0 {
            break;
        }
    }
    let flip = |w: &mut Work| {
        let mut b1 = Vec::new();
        w.rebuild_hash();
        let mut n = 0;
        for (a, b) in w.edges() {
            if w.flip(a, b, &mut b1) {
                n += 1;
            }
        }
        n
    };
    for _ in 0..2 {
        if run(w, &flip) == 0 {
            break;
        }
    }
    run(w, &|w| {
        w.relax_project(target);
        0
    });
}

fn plain(w: &mut Work, step: Step) -> usize {
    step(w)
}

/// Run `step` unchecked; if its result crosses itself, redo it from the state before with
/// every operation checked (no crossing can appear then).
fn guarded(w: &mut Work, step: Step) -> usize {
    let before = w.clone();
    w.checked = false;
    let n = step(w);
    if contacts(&w.to_mesh()).is_empty() {
        return n;
    }
    *w = before;
    w.checked = true;
    w.rebuild_hash();
    let n = step(w);
    w.checked = false;
    n
}

/// Run a round unchecked (fast); if that leaves crossings, redo it from the state before
/// with each step guarded: only the steps that went wrong are redone checked (checking
/// every operation of a round that starts from a fine marching-cubes surface is slow).
fn optimistic(w: &mut Work, checks: bool, always: bool, round: &dyn Fn(&mut Work, Runner)) {
    if !checks {
        round(w, &plain);
        return;
    }
    if always {
        w.checked = true;
        w.rebuild_hash();
        round(w, &plain);
        return;
    }
    let before = w.clone();
    w.checked = false;
    round(w, &plain);
    if contacts(&w.to_mesh()).is_empty() {
        return;
    }
    *w = before;
    round(w, &guarded);
}

fn remesh_once(mesh: &TriMesh, target: &TriangleGrid, l: f64, turn_deg: f64, opts: &RemeshOptions) -> TriMesh {
    let (lo, hi) = (0.8 * l, 4.0 / 3.0 * l);
    let v0 = mesh.signed_volume();
    let mut w = Work::new(mesh, turn_deg.to_radians().cos(), l);
    let (checks, always) = (opts.check_self_intersections, opts.check_every_operation);
    for _ in 0..opts.iterations {
        optimistic(&mut w, checks, always, &|w, run| iteration(w, target, lo, hi, run));
    }
    // The quality pass runs checked (the surface is coarse by now, so checks are cheap).
    w.checked = checks;
    w.cleanup(target, hi);
    w.checked = false;
    if opts.restore_volume {
        optimistic(&mut w, checks, always, &|w, run| {
            run(w, &|w| {
                w.restore_volume(v0, opts.volume_tolerance);
                0
            });
        });
    }
    // The volume offsets may sharpen a corner again (they may go down to MOVE_MIN_DEG): tangential
    // relocation only now (no projection, which would undo the offsets; volume changes by
    // second order), checked like every other move.
    w.checked = checks;
    w.relocate_bad(None);
    w.checked = false;
    w.to_mesh()
}

/// A warning when `m` has triangles with an angle below [`MIN_ANGLE_DEG`] (the remesher could
/// not remove them without folding or crossing the surface), for the per-grain report.
pub fn angle_warning(m: &TriMesh) -> Option<String> {
    let (a, n) = angle_stats(m, MIN_ANGLE_DEG);
    (n > 0).then(|| {
        format!(
            "remeshed surface keeps {n} triangle(s) with an angle below {MIN_ANGLE_DEG}° (smallest {a:.1}°): \
             a pinch or thin part where no collapse, flip or move could lift it without folding the surface; \
             blocks there may be slivers"
        )
    })
}

/// Smallest corner angle of `m` (degrees) and how many triangles have one below `below_deg`.
pub fn angle_stats(m: &TriMesh, below_deg: f64) -> (f64, usize) {
    let (mut a, mut n) = (180.0f64, 0);
    for t in 0..m.triangles.len() {
        let q = min_angle(&m.triangle(t));
        a = a.min(q);
        n += usize::from(q < below_deg);
    }
    (a, n)
}

/// Offset every vertex along its area-weighted normal so the enclosed volume becomes `v0`
/// (first order: δ = ΔV / A, a few rounds).
pub fn restore_volume(m: &mut TriMesh, v0: f64, tol: f64) {
    for _ in 0..4 {
        let v = m.signed_volume();
        if (v - v0).abs() <= tol * v0.abs() {
            return;
        }
        let a = m.area();
        if a <= 0.0 {
            return;
        }
        let delta = (v0 - v) / a;
        let mut n = vec![[0.0; 3]; m.vertices.len()];
        for (t, tri) in m.triangles.iter().enumerate() {
            let fnrm = m.triangle_normal2(t);
            for &v in tri {
                n[v as usize] = add(n[v as usize], fnrm);
            }
        }
        for (p, n) in m.vertices.iter_mut().zip(&n) {
            let l = len(*n);
            if l > 0.0 {
                *p = add(*p, scale(*n, delta / l));
            }
        }
    }
}
