//! Narrow-phase geometry of convex polyhedra in world coordinates, allocation-free in the
//! hot loop (scratch buffers reused per thread).
//!
//! * Separation and penetration depth by the separating-axis test over the face normals of
//!   both blocks and the cross products of their edge directions. For convex polytopes the
//!   minimum-translation direction is one of these axes, so the minimum overlap over them is
//!   the exact penetration depth d (what EPA converges to; cross-checked against parry's
//!   GJK/EPA in the tests) and its axis, oriented from A to B, is the contact normal.
//! * The overlap polyhedron A∩B by convex clipping: every face of A clipped by the planes of
//!   B and every face of B clipped by the planes of A (Sutherland–Hodgman per face) are its
//!   boundary; volume and centroid follow by fanning those polygons to a reference point.
//!   A face of B coplanar with, and oriented like, a face of A is skipped (A's copy covers it),
//!   and A's face is not clipped by that plane of B (on the common plane it holds; clipping by
//!   it let rounding drop A's copy too, so that the overlap lost that face: fixed 12-12, test
//!   `coplanar_same_side_faces_keep_their_overlap_face`).

use nalgebra::{Point3, Vector3};
use std::cell::RefCell;

mod small;
mod tet;

/// A convex polyhedron posed in world coordinates (borrowed from the per-body cache).
#[derive(Debug, Clone, Copy)]
pub struct Posed<'a> {
    pub verts: &'a [Point3<f64>],
    pub faces: &'a [Vec<u32>],
    /// The faces as triangles when every face is one (else empty): the tetrahedron fast path.
    pub tris: &'a [[u32; 3]],
    /// Outward unit normals and plane offsets (n·x = d on the face), world frame.
    pub normals: &'a [Vector3<f64>],
    pub offsets: &'a [f64],
    /// Edge direction vectors (unnormalised), world frame.
    pub edge_dirs: &'a [Vector3<f64>],
    /// The two faces adjacent to each edge (the face holding the half-edge i→j, i < j, then the
    /// one holding j→i): their normals bound the edge's arc on the Gauss map.
    pub edge_faces: &'a [(u32, u32)],
}

/// Result of the separating-axis test.
#[derive(Debug, Clone, Copy)]
pub struct Penetration {
    /// Penetration depth, m (> 0).
    pub depth: f64,
    /// Unit normal from A to B: translating B by depth·normal separates the blocks.
    pub normal: Vector3<f64>,
}

/// (min, max) of the projections of `verts` on `axis` (inlined, so the tetrahedron path's
/// four-vertex calls unroll).
#[inline(always)]
pub(crate) fn project(verts: &[Point3<f64>], axis: &Vector3<f64>) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for v in verts {
        let p = axis.dot(&v.coords);
        lo = lo.min(p);
        hi = hi.max(p);
    }
    (lo, hi)
}

/// Exact penetration depth and direction, or `None` when the blocks are separated
/// (or only touching).
pub fn penetration(a: &Posed, b: &Posed) -> Option<Penetration> {
    let mut hint = u32::MAX;
    penetration_cached(a, b, 0.0, &mut hint)
}

/// Overlap along `axis`: (push B along +axis, push B along −axis); either ≤ 0 = separated.
#[inline]
fn overlaps_along(a: &Posed, b: &Posed, axis: &Vector3<f64>) -> (f64, f64) {
    let (amin, amax) = project(a.verts, axis);
    let (bmin, bmax) = project(b.verts, axis);
    (amax - bmin, bmax - amin)
}

/// Candidate axis number `k` (faces of A, faces of B, then edge pairs), or `None` for a
/// degenerate edge pair or an index out of range.
#[inline]
fn axis(a: &Posed, b: &Posed, k: usize) -> Option<Vector3<f64>> {
    let (na, nb) = (a.normals.len(), b.normals.len());
    if k < na {
        return Some(a.normals[k]);
    }
    if k < na + nb {
        return Some(b.normals[k - na]);
    }
    let e = k - na - nb;
    let (ia, ib) = (e / b.edge_dirs.len().max(1), e % b.edge_dirs.len().max(1));
    let (ea, eb) = (a.edge_dirs.get(ia)?, b.edge_dirs.get(ib)?);
    let c = ea.cross(eb);
    let n2 = c.norm_squared();
    if n2 <= 1e-12 * ea.norm_squared() * eb.norm_squared() {
        return None;
    }
    Some(c / n2.sqrt())
}

/// Do the Gauss-map arcs of an edge of A (adjacent outward face normals `a`, `b`, with
/// `b_x_a` = b × a) and of an edge of B (normals `c`, `d` of B's faces, `d_x_c` = d × c) cross
/// on the Minkowski difference A ⊕ (−B)? Only such edge pairs span a face of A ⊕ (−B), and the
/// penetration depth (and any separating axis) is attained on a face of it (Gregorius, "The
/// separating axis test between convex polyhedra", GDC 2013). B's arc enters negated, which
/// flips the signs of c and d but not of d × c. The comparisons are inclusive, so a borderline
/// pair is tested rather than missed (testing an extra axis never changes the minimum).
#[inline(always)]
fn is_minkowski_face(
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    b_x_a: &Vector3<f64>,
    c: &Vector3<f64>,
    d: &Vector3<f64>,
    d_x_c: &Vector3<f64>,
) -> bool {
    // with c' = −c, d' = −d: c'·(b×a) = −c·(b×a), d'·(b×a) = −d·(b×a), a·(d'×c') = a·(d×c)
    let cba = -c.dot(b_x_a);
    let dba = -d.dot(b_x_a);
    let adc = a.dot(d_x_c);
    let bdc = b.dot(d_x_c);
    cba * dba <= 0.0 && adc * bdc <= 0.0 && cba * bdc >= 0.0
}

/// Most edges handled with the Gauss-map arcs of B precomputed on the stack.
const STACK_EDGES: usize = 32;

/// [`penetration`] with separating-axis caching (temporal coherence): `hint` holds the index of
/// the axis that separated the pair last time; it is tried first, and updated when another axis
/// separates (or when the pair only touches: the axis of the minimum overlap). Touching or
/// separated neighbours then cost one axis test per step. Overlaps up to `eps_m` count as
/// touching (blocks of one grain share faces exactly; in their own principal frames the shared
/// vertices differ by round-off).
///
/// Only the faces of the Minkowski difference A ⊕ (−B) are tested: each face of A along its
/// outward normal (B's support only: A's is the face's own offset), each face of B along its
/// inward normal, and the edge pairs that pass `is_minkowski_face` (for two tetrahedra a
/// handful of the 36). The minimum over these is the exact penetration depth, the same as over
/// all 44 candidate axes with both orientations, which every other axis can only exceed.
///
/// Two tetrahedra take the fixed-size path of the `tet` module (bit-identical results).
pub fn penetration_cached(a: &Posed, b: &Posed, eps_m: f64, hint: &mut u32) -> Option<Penetration> {
    if hint_separates(a, b, eps_m, *hint) {
        return None;
    }
    if let Some(r) = tet::penetration(a, b, eps_m, hint) {
        return r;
    }
    if let Some(r) = small::penetration(a, b, eps_m, hint) {
        return r;
    }
    penetration_general(a, b, eps_m, hint)
}

/// Penetration (as [`penetration_cached`]) and, for an overlapping pair, the overlap volume and
/// centroid (as [`overlap_volume`]) in one call: for two tetrahedra the vertex–plane distances
/// are computed once for both. `None` when separated or only touching (depth ≤ `eps_m`).
#[allow(clippy::too_many_arguments)]
pub fn contact_geometry(
    a: &Posed,
    b: &Posed,
    eps_m: f64,
    hint: &mut u32,
    reference: &Point3<f64>,
    tol_m: f64,
    s: &mut Scratch,
) -> Option<(Penetration, OverlapVolume)> {
    // no hint test for two tetrahedra: the pairs evaluated here overlap nearly always (live
    // contacts, or dead ones whose cached axis has just failed), and the SAT finds any separation
    if let Some(r) = tet::contact(a, b, eps_m, hint, tol_m) {
        return r;
    }
    if hint_separates(a, b, eps_m, *hint) {
        return None;
    }
    if let Some(r) = small::contact(a, b, eps_m, hint, reference, tol_m, s) {
        return r;
    }
    let pen = penetration_general(a, b, eps_m, hint)?;
    Some((pen, overlap_general(a, b, reference, tol_m, s)))
}

/// Does the cached axis `hint` still separate (or only touch, within `eps_m`) the pair?
#[inline]
fn hint_separates(a: &Posed, b: &Posed, eps_m: f64, hint: u32) -> bool {
    if let Some(sep) = tet::hint_separates(a, b, eps_m, hint) {
        return sep;
    }
    if let Some(ax) = axis(a, b, hint as usize) {
        let (pos, neg) = overlaps_along(a, b, &ax);
        if pos <= eps_m || neg <= eps_m {
            return true;
        }
    }
    false
}

/// [`penetration_cached`] after the hint test, for any convex pair.
fn penetration_general(a: &Posed, b: &Posed, eps_m: f64, hint: &mut u32) -> Option<Penetration> {
    let mut best = Penetration { depth: f64::INFINITY, normal: Vector3::zeros() };
    let mut best_k = 0u32;
    let (na, nb) = (a.normals.len(), b.normals.len());
    // faces of A: push B along +n by max_A(n) − min_B(n) = d − min_B(n)
    for (k, (n, d)) in a.normals.iter().zip(a.offsets).enumerate() {
        let bmin = b.verts.iter().fold(f64::INFINITY, |m, v| m.min(n.dot(&v.coords)));
        let pos = d - bmin;
        if pos <= eps_m {
            *hint = k as u32;
            return None;
        }
        if pos < best.depth {
            best = Penetration { depth: pos, normal: *n };
            best_k = k as u32;
        }
    }
    // faces of B: push B along −n by max_B(n) − min_A(n) = d − min_A(n)
    for (k, (n, d)) in b.normals.iter().zip(b.offsets).enumerate() {
        let amin = a.verts.iter().fold(f64::INFINITY, |m, v| m.min(n.dot(&v.coords)));
        let neg = d - amin;
        if neg <= eps_m {
            *hint = (na + k) as u32;
            return None;
        }
        if neg < best.depth {
            best = Penetration { depth: neg, normal: -n };
            best_k = (na + k) as u32;
        }
    }
    // Gauss-map arcs of B's edges (d × c of its two faces), once per call
    let arc_b = |j: usize| {
        let (f1, f2) = b.edge_faces[j];
        b.normals[f2 as usize].cross(&b.normals[f1 as usize])
    };
    let mut arcs = [Vector3::zeros(); STACK_EDGES];
    let stacked = b.edge_dirs.len() <= STACK_EDGES;
    if stacked {
        for (j, w) in arcs.iter_mut().enumerate().take(b.edge_dirs.len()) {
            *w = arc_b(j);
        }
    }
    // edge pairs spanning a Minkowski face: test along the unnormalised cross product c,
    // normalise only a new best
    let nbe = b.edge_dirs.len();
    for (ia, ea) in a.edge_dirs.iter().enumerate() {
        let (f1, f2) = a.edge_faces[ia];
        let (an, bn) = (a.normals[f1 as usize], a.normals[f2 as usize]);
        let b_x_a = bn.cross(&an);
        let la = ea.norm_squared();
        for (ib, eb) in b.edge_dirs.iter().enumerate() {
            let (g1, g2) = b.edge_faces[ib];
            let d_x_c = if stacked { arcs[ib] } else { arc_b(ib) };
            if !is_minkowski_face(&an, &bn, &b_x_a, &b.normals[g1 as usize], &b.normals[g2 as usize], &d_x_c) {
                continue;
            }
            let c = ea.cross(eb);
            let n2 = c.norm_squared();
            if n2 <= 1e-12 * la * eb.norm_squared() {
                continue;
            }
            let k = (na + nb + ia * nbe + ib) as u32;
            let (pos, neg) = overlaps_along(a, b, &c);
            if !edge_axis(&c, n2, pos, neg, eps_m, k, &mut best, &mut best_k, hint) {
                return None;
            }
        }
    }
    sat_result(best, best_k, eps_m, hint)
}

/// One edge-pair axis `c` (unnormalised, |c|² = `n2`) along which the blocks overlap by `pos`
/// and `neg` (in units of |c|): `false` when it separates them or they only touch within
/// `eps_m` (the hint keeps it for the next step), otherwise `best` keeps the smaller
/// normalised overlap, normalising only a new best. Shared by the general and the tetrahedron
/// SAT, so both pick the same axis bit for bit.
#[inline]
#[allow(clippy::too_many_arguments)]
pub(crate) fn edge_axis(
    c: &Vector3<f64>,
    n2: f64,
    pos: f64,
    neg: f64,
    eps_m: f64,
    k: u32,
    best: &mut Penetration,
    best_k: &mut u32,
    hint: &mut u32,
) -> bool {
    let eps2 = eps_m * eps_m * n2;
    if pos <= 0.0 || neg <= 0.0 || pos * pos <= eps2 || neg * neg <= eps2 {
        *hint = k;
        return false;
    }
    let m = pos.min(neg);
    if m * m < best.depth * best.depth * n2 {
        let len = n2.sqrt();
        *best = if pos <= neg {
            Penetration { depth: pos / len, normal: c / len }
        } else {
            Penetration { depth: neg / len, normal: -c / len }
        };
        *best_k = k;
    }
    true
}

/// The SAT's answer from its smallest overlap: none when the blocks only touch within `eps_m`
/// (the axis of the minimum overlap then ends the next step's test at once).
#[inline]
pub(crate) fn sat_result(best: Penetration, best_k: u32, eps_m: f64, hint: &mut u32) -> Option<Penetration> {
    if best.depth <= eps_m {
        *hint = best_k;
        return None;
    }
    Some(best)
}

/// The previous, unpruned test over all face normals (both orientations) and all edge pairs:
/// the reference the pruned [`penetration_cached`] is checked against.
#[cfg(test)]
pub fn penetration_all_axes(a: &Posed, b: &Posed) -> Option<Penetration> {
    let mut best = Penetration { depth: f64::INFINITY, normal: Vector3::zeros() };
    for n in a.normals.iter().chain(b.normals.iter()) {
        let (pos, neg) = overlaps_along(a, b, n);
        if pos <= 0.0 || neg <= 0.0 {
            return None;
        }
        if pos < best.depth {
            best = Penetration { depth: pos, normal: *n };
        }
        if neg < best.depth {
            best = Penetration { depth: neg, normal: -n };
        }
    }
    // edge pairs: test along the unnormalised cross product c; normalise only a new best
    for ea in a.edge_dirs {
        let la = ea.norm_squared();
        for eb in b.edge_dirs {
            let c = ea.cross(eb);
            let n2 = c.norm_squared();
            if n2 <= 1e-12 * la * eb.norm_squared() {
                continue;
            }
            let (pos, neg) = overlaps_along(a, b, &c);
            if pos <= 0.0 || neg <= 0.0 {
                return None;
            }
            let m = pos.min(neg);
            if m * m < best.depth * best.depth * n2 {
                let len = n2.sqrt();
                best = if pos <= neg {
                    Penetration { depth: pos / len, normal: c / len }
                } else {
                    Penetration { depth: neg / len, normal: -c / len }
                };
            }
        }
    }
    Some(best)
}

/// Volume (m³) and centroid of an overlap region.
#[derive(Debug, Clone, Copy)]
pub struct OverlapVolume {
    pub volume: f64,
    pub centroid: Point3<f64>,
}

/// Reusable buffers for polygon clipping.
#[derive(Default)]
pub struct Scratch {
    p: Vec<Point3<f64>>,
    q: Vec<Point3<f64>>,
    /// Signed vertex distances to a plane.
    d: Vec<f64>,
    /// The small-block path's tables, allocated at its first pair (the simulator makes a
    /// `Scratch` per chunk of contacts, so an unused one must stay free of allocations).
    small: Option<Box<small::Tables>>,
}

thread_local! {
    static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::default());
}

/// Run `f` with this thread's scratch buffers.
pub fn with_scratch<R>(f: impl FnOnce(&mut Scratch) -> R) -> R {
    SCRATCH.with(|s| f(&mut s.borrow_mut()))
}

/// Clip the polygon in `p` by the half-space n·x ≤ d (result back in `p`; `q` is scratch).
#[inline]
fn clip(p: &mut Vec<Point3<f64>>, q: &mut Vec<Point3<f64>>, n: &Vector3<f64>, d: f64) {
    q.clear();
    let len = p.len();
    if len == 0 {
        return;
    }
    for i in 0..len {
        let cur = p[i];
        let nxt = p[(i + 1) % len];
        let dc = n.dot(&cur.coords) - d;
        let dn = n.dot(&nxt.coords) - d;
        if dc <= 0.0 {
            q.push(cur);
        }
        if (dc < 0.0 && dn > 0.0) || (dc > 0.0 && dn < 0.0) {
            let t = dc / (dc - dn);
            q.push(cur + (nxt - cur) * t);
        }
    }
    std::mem::swap(p, q);
}

/// Capacity of the stack polygons of [`overlap_volume`] (a face of k vertices clipped by m
/// planes has at most k + m vertices; larger cases take the `Vec` path).
const POLY_CAP: usize = 16;

/// Accumulate the fan tetrahedra of polygon `s.p` to reference `r`.
#[inline]
fn fan(p: &[Point3<f64>], r: &Point3<f64>, vol: &mut f64, mom: &mut Vector3<f64>) {
    if p.len() < 3 {
        return;
    }
    let a = p[0] - r;
    for w in p[1..].windows(2) {
        let b = w[0] - r;
        let c = w[1] - r;
        let v = a.dot(&b.cross(&c)) / 6.0;
        *vol += v;
        *mom += (a + b + c) * (v / 4.0);
    }
}

/// Volume and centroid of A∩B (both convex). `reference` should lie near the overlap;
/// `tol_m` is the distance under which two planes count as coplanar. Two tetrahedra take the
/// fixed-size path of the `tet` module (its own fan apex, `reference` unused; the same result
/// to rounding).
pub fn overlap_volume(a: &Posed, b: &Posed, reference: &Point3<f64>, tol_m: f64, s: &mut Scratch) -> OverlapVolume {
    if let Some(p) = tet::TetPair::new(a, b) {
        return tet::overlap::<false>(&p, tol_m);
    }
    overlap_general(a, b, reference, tol_m, s)
}

/// Clip face `f` of `x` by the planes of `y` in `cut` (bit k: plane k; a convex polygon inside
/// the other planes stays inside them after any clip) in the stack polygons `poly`, and return
/// the clipped polygon (empty when fewer than 3 points are left). The first cut reads the
/// vertices' distances `d(v, k)` from the caller's table. `WIDE` (set only under an AVX2 entry
/// point) clips with each point in one register (`tet::clip_len`: the same bits).
#[inline(always)]
fn clip_face_stack<'p, const WIDE: bool>(
    x: &Posed,
    f: &[u32],
    y: &Posed,
    mut cut: u64,
    d: impl Fn(usize, usize) -> f64,
    poly: &'p mut [[Point3<f64>; POLY_CAP]; 2],
    dist: &mut [f64; POLY_CAP],
) -> &'p [Point3<f64>] {
    let mut len = f.len().min(POLY_CAP);
    for (w, &v) in poly[0].iter_mut().zip(f) {
        *w = x.verts[v as usize];
    }
    let mut cur = 0usize;
    let mut first = true;
    while cut != 0 {
        let k = cut.trailing_zeros() as usize;
        cut &= cut - 1;
        if first {
            for (w, &v) in dist.iter_mut().zip(f) {
                *w = d(v as usize, k);
            }
            first = false;
        } else {
            let (n, dk) = (y.normals[k], y.offsets[k]);
            for (w, q) in dist.iter_mut().zip(&poly[cur][..len]) {
                *w = n.dot(&q.coords) - dk;
            }
        }
        let (l, rest) = poly.split_at_mut(1);
        let (src, dst) = if cur == 0 { (&l[0], &mut rest[0]) } else { (&rest[0], &mut l[0]) };
        len = tet::clip_len::<POLY_CAP, WIDE>(src, dist, len, dst);
        cur ^= 1;
        if len < 3 {
            return &[];
        }
    }
    &poly[cur][..len]
}

/// [`clip_face_stack`] for faces too large for the stack polygons: clip face `f` of `x` by every
/// plane of `y` except those `skip(k)` leaves out (none when `inside`: no vertex lies outside
/// one), in the scratch buffers, and add its box and fan.
#[allow(clippy::too_many_arguments)]
#[inline(never)]
fn clip_face_vec(
    x: &Posed,
    f: &[u32],
    y: &Posed,
    inside: bool,
    skip: impl Fn(usize) -> bool,
    p: &mut Vec<Point3<f64>>,
    q: &mut Vec<Point3<f64>>,
    r: &Point3<f64>,
    vol: &mut f64,
    mom: &mut Vector3<f64>,
    bb: &mut BoxAcc,
) {
    p.clear();
    p.extend(f.iter().map(|&v| x.verts[v as usize]));
    if !inside {
        for (k, (n, d)) in y.normals.iter().zip(y.offsets).enumerate() {
            if skip(k) {
                continue;
            }
            clip(p, q, n, *d);
            if p.len() < 3 {
                return;
            }
        }
    }
    bb.add(p);
    fan(p, r, vol, mom);
}

/// [`overlap_volume`] for any convex pair.
fn overlap_general(a: &Posed, b: &Posed, reference: &Point3<f64>, tol_m: f64, s: &mut Scratch) -> OverlapVolume {
    let r = *reference;
    let mut vol = 0.0;
    let mut mom = Vector3::zeros();
    let mut bb = BoxAcc::new();
    let mut poly = [[Point3::origin(); POLY_CAP]; 2];
    let mut dist = [0.0f64; POLY_CAP];
    for (x, y, skip_coplanar) in [(a, b, false), (b, a, true)] {
        // signed distance of every vertex of x to every face plane of y, once: a face of x whose
        // vertices all lie outside one plane of y contributes nothing, and one whose vertices all
        // lie inside every plane needs no clipping (both exactly as the clipping would find)
        let np = y.normals.len();
        s.d.clear();
        for v in x.verts {
            s.d.extend(y.normals.iter().zip(y.offsets).map(|(n, d)| n.dot(&v.coords) - d));
        }
        'faces: for (fi, f) in x.faces.iter().enumerate() {
            // a plane of y coplanar with this face and oriented like it: the face of y is
            // skipped (this face's copy covers the region) and, for a face of x, that plane is
            // no constraint (on the common plane it holds; rounding would decide whether the
            // whole face lies "outside" it and drop the region from both copies)
            let (nf, df) = (x.normals[fi], x.offsets[fi]);
            let coplanar = |k: usize| nf.dot(&y.normals[k]) > 1.0 - 1e-9 && (df - y.offsets[k]).abs() <= tol_m;
            if skip_coplanar && (0..np).any(coplanar) {
                continue 'faces;
            }
            let mut all_inside = true;
            // planes some vertex of the face lies outside of (the only ones that can cut it)
            let mut cut = 0u64;
            for k in 0..np {
                let mut outside = true;
                let mut any_out = false;
                for &v in f {
                    let out = s.d[v as usize * np + k] > 0.0;
                    outside &= out;
                    any_out |= out;
                }
                // a plane with no vertex outside does not cut; the coplanar test only for the
                // others (a face of y that got here has no coplanar plane)
                if !any_out || (!skip_coplanar && coplanar(k)) {
                    continue;
                }
                if outside {
                    continue 'faces;
                }
                all_inside = false;
                if k < 64 {
                    cut |= 1 << k;
                }
            }
            let Scratch { p, q, d: t, .. } = &mut *s;
            if f.len() + np <= POLY_CAP && np <= 64 {
                let d = |v: usize, k: usize| t[v * np + k];
                let pts = clip_face_stack::<false>(x, f, y, cut, d, &mut poly, &mut dist);
                if !pts.is_empty() {
                    bb.add(pts);
                    fan(pts, &r, &mut vol, &mut mom);
                }
            } else {
                let skip = |k| !skip_coplanar && coplanar(k);
                clip_face_vec(x, f, y, all_inside, skip, p, q, &r, &mut vol, &mut mom, &mut bb);
            }
        }
    }
    let centroid = if vol > 0.0 { bb.clamp(r + mom / vol) } else { r };
    OverlapVolume { volume: vol.max(0.0), centroid }
}

/// Volume and centroid of the part of a convex polyhedron on the negative side of the plane
/// n·(x − p) ≤ 0 (the part inside a wall whose normal n points into the domain).
///
/// The fan reference is the mean of the points where the block's edges cross the plane: it lies
/// in the cap polygon, hence on the clipped solid, so every fan tetrahedron has a volume ≥ 0 and
/// the centroid is a convex combination of points of the overlap. (A reference off the overlap,
/// such as the block centroid's projection, makes a sliver overlap's centroid a difference of
/// large cancelling moments: for depths ~1e-18 m it landed 0.1 m from the block, and the
/// rotational stiffness k·|r|² of that wall contact collapsed the time step. docs/sim.md.)
pub fn halfspace_overlap(x: &Posed, p: &Point3<f64>, n: &Vector3<f64>, s: &mut Scratch) -> OverlapVolume {
    let d0 = n.dot(&p.coords);
    // each vertex's signed distance once (a vertex is on ~3 faces)
    s.d.clear();
    s.d.extend(x.verts.iter().map(|v| n.dot(&v.coords) - d0));
    let mut cap = Vector3::zeros();
    let mut ncap = 0usize;
    for f in x.faces {
        let len = f.len();
        for i in 0..len {
            // edge i → i+1, the last one closing to vertex 0 (no division for the wrap-around)
            let (ia, ib) = (f[i] as usize, f[if i + 1 < len { i + 1 } else { 0 }] as usize);
            let (da, db) = (s.d[ia], s.d[ib]);
            if (da < 0.0 && db > 0.0) || (da > 0.0 && db < 0.0) {
                let (a, b) = (x.verts[ia], x.verts[ib]);
                cap += (a + (b - a) * (da / (da - db))).coords;
                ncap += 1;
            } else if da == 0.0 {
                cap += x.verts[ia].coords;
                ncap += 1;
            }
        }
    }
    let r = if ncap > 0 {
        Point3::from(cap / ncap as f64)
    } else {
        // the whole block is below the plane: any point works, the centroid of the vertices is inside
        let c = x.verts.iter().fold(Vector3::zeros(), |acc, v| acc + v.coords) / x.verts.len() as f64;
        Point3::from(c)
    };
    let mut vol = 0.0;
    let mut mom = Vector3::zeros();
    let mut bb = BoxAcc::new();
    let mut poly = [Point3::origin(); POLY_CAP];
    for f in x.faces {
        // clip the face by the half-space with the known distances; a face wholly above the
        // plane adds no point (skipped), a small face is clipped into a stack polygon
        if f.iter().all(|&v| s.d[v as usize] > 0.0) {
            continue;
        }
        let len = f.len();
        if 2 * len <= POLY_CAP {
            let mut m = 0usize;
            for i in 0..len {
                let (ia, ib) = (f[i] as usize, f[if i + 1 < len { i + 1 } else { 0 }] as usize);
                let (dc, dn) = (s.d[ia], s.d[ib]);
                let cur = x.verts[ia];
                // at most two points per vertex, so at most POLY_CAP
                if dc <= 0.0 {
                    poly[m] = cur;
                    m += 1;
                }
                if (dc < 0.0 && dn > 0.0) || (dc > 0.0 && dn < 0.0) {
                    poly[m] = cur + (x.verts[ib] - cur) * (dc / (dc - dn));
                    m += 1;
                }
            }
            bb.add(&poly[..m]);
            fan(&poly[..m], &r, &mut vol, &mut mom);
            continue;
        }
        s.p.clear();
        for i in 0..len {
            let (ia, ib) = (f[i] as usize, f[if i + 1 < len { i + 1 } else { 0 }] as usize);
            let (dc, dn) = (s.d[ia], s.d[ib]);
            let cur = x.verts[ia];
            if dc <= 0.0 {
                s.p.push(cur);
            }
            if (dc < 0.0 && dn > 0.0) || (dc > 0.0 && dn < 0.0) {
                s.p.push(cur + (x.verts[ib] - cur) * (dc / (dc - dn)));
            }
        }
        bb.add(&s.p);
        fan(&s.p, &r, &mut vol, &mut mom);
    }
    let centroid = if vol > 0.0 { bb.clamp(r + mom / vol) } else { r };
    OverlapVolume { volume: vol.max(0.0), centroid }
}

/// Bounding box of the clipped polygons' points: the centroid of a convex solid lies inside its
/// vertices' box, so a centroid outside it is rounding and is clamped back.
struct BoxAcc {
    min: Vector3<f64>,
    max: Vector3<f64>,
}

impl BoxAcc {
    fn new() -> Self {
        BoxAcc { min: Vector3::repeat(f64::INFINITY), max: Vector3::repeat(f64::NEG_INFINITY) }
    }
    /// Plain comparisons (one minsd/maxsd each; nalgebra's `inf`/`sup` compare with `<=` and
    /// branch): the same box for non-NaN points.
    #[inline]
    fn add(&mut self, pts: &[Point3<f64>]) {
        for q in pts {
            for k in 0..3 {
                let x = q.coords[k];
                self.min[k] = if x < self.min[k] { x } else { self.min[k] };
                self.max[k] = if x > self.max[k] { x } else { self.max[k] };
            }
        }
    }
    fn clamp(&self, c: Point3<f64>) -> Point3<f64> {
        if self.min.x > self.max.x {
            return c;
        }
        Point3::from(c.coords.sup(&self.min).inf(&self.max))
    }
}

/// For each edge (i, j), i < j, of a closed shape: the face holding the half-edge i→j and the
/// one holding j→i.
pub fn edge_faces(shape: &crate::body::Shape) -> Vec<(u32, u32)> {
    let mut half: Vec<((u32, u32), u32)> = Vec::new();
    for (fi, f) in shape.faces.iter().enumerate() {
        for k in 0..f.len() {
            half.push(((f[k], f[(k + 1) % f.len()]), fi as u32));
        }
    }
    half.sort_unstable();
    let face_of = |e: (u32, u32)| half.binary_search_by(|h| h.0.cmp(&e)).map(|k| half[k].1).unwrap_or(0);
    shape.edges.iter().map(|&(i, j)| (face_of((i, j)), face_of((j, i)))).collect()
}

/// Owned world-frame copy of a shape (tests and setup; the simulator keeps these per body).
#[derive(Debug, Clone, Default)]
pub struct PosedBuf {
    pub verts: Vec<Point3<f64>>,
    pub faces: Vec<Vec<u32>>,
    pub tris: Vec<[u32; 3]>,
    pub normals: Vec<Vector3<f64>>,
    pub offsets: Vec<f64>,
    pub edge_dirs: Vec<Vector3<f64>>,
    pub edges: Vec<(u32, u32)>,
    pub edge_faces: Vec<(u32, u32)>,
}

impl PosedBuf {
    pub fn from_shape(shape: &crate::body::Shape) -> Self {
        PosedBuf {
            verts: shape.verts.clone(),
            faces: shape.faces.clone(),
            tris: if shape.faces.iter().all(|f| f.len() == 3) {
                shape.faces.iter().map(|f| [f[0], f[1], f[2]]).collect()
            } else {
                Vec::new()
            },
            normals: shape.normals.clone(),
            offsets: shape.offsets.clone(),
            edge_dirs: shape.edges.iter().map(|&(i, j)| shape.verts[j as usize] - shape.verts[i as usize]).collect(),
            edges: shape.edges.clone(),
            edge_faces: edge_faces(shape),
        }
    }

    /// Re-pose from body-frame shape data with rotation `rot` and translation `t` (no allocation).
    pub fn update(&mut self, shape: &crate::body::Shape, iso: &nalgebra::Isometry3<f64>) {
        let r = *iso.rotation.to_rotation_matrix().matrix();
        self.update_with_matrix(shape, &r, &iso.translation.vector);
    }

    /// [`PosedBuf::update`] with the pose's rotation matrix `r` and translation `t` (the matrix
    /// is cheaper per vertex than the quaternion).
    pub fn update_with_matrix(&mut self, shape: &crate::body::Shape, r: &nalgebra::Matrix3<f64>, t: &Vector3<f64>) {
        for (w, v) in self.verts.iter_mut().zip(&shape.verts) {
            *w = Point3::from(r * v.coords + t);
        }
        for ((n, d), (n0, d0)) in
            self.normals.iter_mut().zip(self.offsets.iter_mut()).zip(shape.normals.iter().zip(&shape.offsets))
        {
            *n = r * n0;
            *d = d0 + n.dot(t);
        }
        for (e, &(i, j)) in self.edge_dirs.iter_mut().zip(&self.edges) {
            *e = self.verts[j as usize] - self.verts[i as usize];
        }
    }

    pub fn posed(&self) -> Posed<'_> {
        Posed {
            verts: &self.verts,
            faces: &self.faces,
            tris: &self.tris,
            normals: &self.normals,
            offsets: &self.offsets,
            edge_dirs: &self.edge_dirs,
            edge_faces: &self.edge_faces,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::build_shape;
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};
    use proptest::prelude::*;

    /// A shape with the pose that puts it back where its vertices were given.
    type Placed = (crate::body::Shape, Isometry3<f64>);

    fn place(v: &[Point3<f64>], f: &[Vec<u32>]) -> Placed {
        let (s, c, q) = build_shape(0, v, f).unwrap();
        (s, Isometry3::from_parts(Translation3::from(c.coords), q))
    }

    fn cube(side: f64) -> Placed {
        let h = 0.5 * side;
        let (v, f) = crate::body::box_polyhedron(Point3::new(-h, -h, -h), Point3::new(h, h, h));
        place(&v, &f)
    }

    fn tet() -> Placed {
        let v = vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
            Point3::new(0.0, 0.0, 1.0),
        ];
        let f = vec![vec![0, 2, 1], vec![0, 1, 3], vec![1, 2, 3], vec![0, 3, 2]];
        place(&v, &f)
    }

    fn posed(s: &Placed, iso: Isometry3<f64>) -> PosedBuf {
        let mut p = PosedBuf::from_shape(&s.0);
        p.update(&s.0, &(iso * s.1));
        p
    }

    #[test]
    fn offset_cubes_overlap_box() {
        let c = cube(1.0);
        let a = posed(&c, Isometry3::identity());
        let b = posed(&c, Isometry3::translation(0.9, 0.2, 0.1));
        let pen = penetration(&a.posed(), &b.posed()).unwrap();
        assert!((pen.depth - 0.1).abs() < 1e-12 && (pen.normal - Vector3::x()).norm() < 1e-12);
        let ov = with_scratch(|s| overlap_volume(&a.posed(), &b.posed(), &Point3::origin(), 1e-12, s));
        assert!((ov.volume - 0.1 * 0.8 * 0.9).abs() < 1e-12, "{}", ov.volume);
        // overlap box [0.4,0.5]x[-0.3,0.5]x[-0.4,0.5] in body coords (cube centred at origin)
        assert!((ov.centroid - Point3::new(0.45, 0.1, 0.05)).norm() < 1e-12, "{:?}", ov.centroid);
        // contact area = V/d = the face-overlap rectangle
        assert!((ov.volume / pen.depth - 0.72).abs() < 1e-10);
    }

    #[test]
    fn coplanar_side_faces_are_not_double_counted() {
        let c = cube(1.0);
        let a = posed(&c, Isometry3::identity());
        let b = posed(&c, Isometry3::translation(0.0, 0.0, 0.75));
        let ov = with_scratch(|s| overlap_volume(&a.posed(), &b.posed(), &Point3::origin(), 1e-12, s));
        assert!((ov.volume - 0.25).abs() < 1e-12, "{}", ov.volume);
        let same = with_scratch(|s| overlap_volume(&a.posed(), &a.posed(), &Point3::origin(), 1e-12, s));
        assert!((same.volume - 1.0).abs() < 1e-12, "{}", same.volume);
    }

    #[test]
    fn halfspace_clip_of_cube() {
        let c = cube(1.0);
        let a = posed(&c, Isometry3::translation(0.0, 0.0, 0.5)); // z in [0, 1]
        let ov = with_scratch(|s| halfspace_overlap(&a.posed(), &Point3::new(0.0, 0.0, 0.2), &Vector3::z(), s));
        assert!((ov.volume - 0.2).abs() < 1e-12 && (ov.centroid.z - 0.1).abs() < 1e-12);
    }

    /// Regression (the dt collapse with a constant plate stiffness): a block resting on a plane
    /// with a sliver overlap (1e-18 of its size) must get a contact point on the overlap, not a
    /// cancellation residue far from the block.
    #[test]
    fn sliver_halfspace_overlap_centroid_stays_on_the_overlap() {
        let t = tet();
        for (k, tilt) in [0.0, 1e-9, 0.3].iter().enumerate() {
            let rot = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), *tilt)
                * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.7 * k as f64);
            let iso = Isometry3::from_parts(Translation3::new(3e-5, -2e-5, 1e-4), rot);
            let mut a = posed(&t, iso);
            // scale to a 50 µm block
            for v in &mut a.verts {
                *v = Point3::from(v.coords * 5e-5);
            }
            let zmin = a.verts.iter().map(|v| v.z).fold(f64::INFINITY, f64::min);
            for depth in [1e-22, 1e-18, 1e-12] {
                let p = Point3::new(0.0, 0.0, zmin + depth);
                let ov = with_scratch(|s| halfspace_overlap(&a.posed(), &p, &Vector3::z(), s));
                let lo = a.verts.iter().fold(Vector3::repeat(f64::INFINITY), |m, v| m.inf(&v.coords));
                let hi = a.verts.iter().fold(Vector3::repeat(f64::NEG_INFINITY), |m, v| m.sup(&v.coords));
                let c = ov.centroid.coords;
                let tol = 1e-9 * 5e-5;
                assert!(
                    (0..3).all(|i| c[i] >= lo[i] - tol && c[i] <= hi[i] + tol)
                        && c.z <= zmin + depth + tol
                        && c.z >= zmin - tol,
                    "tilt {tilt} depth {depth:e}: centroid {c:?} outside the overlap (block box {lo:?}..{hi:?})"
                );
            }
        }
    }

    /// A tetrahedron with the given corners (any order; faces oriented outward), or `None` for
    /// a nearly flat one.
    fn tet_of(v: [Point3<f64>; 4]) -> Option<Placed> {
        let vol6 = (v[1] - v[0]).cross(&(v[2] - v[0])).dot(&(v[3] - v[0]));
        let size = (1..4).map(|i| (v[i] - v[0]).norm()).fold(0.0, f64::max);
        if vol6.abs() <= 1e-3 * size.powi(3) {
            return None;
        }
        // with a positive orientation of (0, 1, 2, 3) these loops are counter-clockwise outside
        let mut f = vec![vec![0, 2, 1], vec![0, 1, 3], vec![1, 2, 3], vec![0, 3, 2]];
        if vol6 < 0.0 {
            for face in &mut f {
                face.swap(1, 2);
            }
        }
        Some(place(&v, &f))
    }

    /// The tetrahedron fast path against the general code on one pair: the SAT bit for bit (and
    /// the cached axis the same), the overlap volume to 1e-9 relative (plus rounding of the
    /// cancelling cone volumes, ~1e-16 of the unit blocks' size cubed) and its centroid to 1e-9.
    fn assert_tet_path_matches_general(a: &PosedBuf, b: &PosedBuf) -> Result<(), TestCaseError> {
        let (pa, pb) = (a.posed(), b.posed());
        prop_assert!(tet::TetPair::new(&pa, &pb).is_some());
        let r = Point3::from((a.verts[0].coords + b.verts[1].coords) * 0.5);
        let close = |f: &OverlapVolume, g: &OverlapVolume| {
            (f.volume - g.volume).abs() <= 1e-9 * g.volume + 1e-13
                && (g.volume < 1e-6 || (f.centroid - g.centroid).norm() <= 1e-9)
        };
        for eps in [0.0, 1e-12] {
            let (mut h1, mut h2) = (u32::MAX, u32::MAX);
            let fast = penetration_cached(&pa, &pb, eps, &mut h1);
            let general = penetration_general(&pa, &pb, eps, &mut h2);
            let bits = |p: Option<Penetration>| p.map(|p| (p.depth.to_bits(), p.normal.map(f64::to_bits)));
            prop_assert_eq!(bits(fast), bits(general));
            prop_assert_eq!(h1, h2);
            let mut h3 = u32::MAX;
            let both = with_scratch(|s| contact_geometry(&pa, &pb, eps, &mut h3, &r, 1e-9, s));
            prop_assert_eq!(bits(both.map(|x| x.0)), bits(general));
            prop_assert_eq!(h3, h2);
            let ov_fast = with_scratch(|s| overlap_volume(&pa, &pb, &r, 1e-9, s));
            let ov_general = with_scratch(|s| overlap_general(&pa, &pb, &r, 1e-9, s));
            prop_assert!(close(&ov_fast, &ov_general), "fast {:?} general {:?}", ov_fast, ov_general);
            if let Some((_, ov)) = both {
                prop_assert!(close(&ov, &ov_general), "fast {:?} general {:?}", ov, ov_general);
            }
        }
        Ok(())
    }

    /// Small convex blocks like `bbm-mesh --merge`'s (at most 8 vertices, 12 faces, 18 edges):
    /// 0 a triangular bipyramid (two tetrahedra merged), 1 an octahedron, 2 a box, 3 a
    /// tetrahedron, 4 a heptagonal pyramid (its base with the other block's up to 12 planes
    /// overflows the stack polygons: the heap path), 5 a hexagonal bipyramid (8 vertices, 12
    /// faces, 18 edges: the limits); `r` sets their proportions (each in 0.3..1).
    fn small_block(kind: usize, r: [f64; 3]) -> Placed {
        let ring = |m: usize, z: f64| -> Vec<Point3<f64>> {
            (0..m)
                .map(|i| {
                    let t = std::f64::consts::TAU * i as f64 / m as f64;
                    Point3::new(r[0] * t.cos(), r[1] * t.sin(), z)
                })
                .collect()
        };
        match kind {
            4 => {
                let mut v = ring(7, 0.0);
                v.push(Point3::new(0.1 * r[0], 0.0, r[2]));
                let mut f = vec![(0..7u32).rev().collect::<Vec<u32>>()];
                f.extend((0..7u32).map(|i| vec![i, (i + 1) % 7, 7]));
                return place(&v, &f);
            }
            5 => {
                let mut v = ring(6, 0.0);
                v.push(Point3::new(0.0, 0.0, r[2]));
                v.push(Point3::new(0.1 * r[0], 0.0, -0.8 * r[2]));
                let mut f: Vec<Vec<u32>> = (0..6u32).map(|i| vec![i, (i + 1) % 6, 6]).collect();
                f.extend((0..6u32).map(|i| vec![(i + 1) % 6, i, 7]));
                return place(&v, &f);
            }
            _ => {}
        }
        match kind {
            0 => {
                // a triangle in z = 0 and apexes above and below a point inside it
                let v = vec![
                    Point3::new(0.0, 0.0, 0.0),
                    Point3::new(r[0], 0.0, 0.0),
                    Point3::new(0.3 * r[1], r[1], 0.0),
                    Point3::new(0.3 * r[0], 0.3 * r[1], r[2]),
                    Point3::new(0.35 * r[0], 0.25 * r[1], -0.7 * r[2]),
                ];
                let f = vec![vec![0, 1, 3], vec![1, 2, 3], vec![2, 0, 3], vec![1, 0, 4], vec![2, 1, 4], vec![0, 2, 4]];
                place(&v, &f)
            }
            1 => {
                let v = vec![
                    Point3::new(r[0], 0.0, 0.0),
                    Point3::new(-r[0], 0.0, 0.0),
                    Point3::new(0.0, r[1], 0.0),
                    Point3::new(0.0, -r[1], 0.0),
                    Point3::new(0.0, 0.0, r[2]),
                    Point3::new(0.0, 0.0, -r[2]),
                ];
                let f = vec![
                    vec![0, 2, 4],
                    vec![2, 1, 4],
                    vec![1, 3, 4],
                    vec![3, 0, 4],
                    vec![2, 0, 5],
                    vec![1, 2, 5],
                    vec![3, 1, 5],
                    vec![0, 3, 5],
                ];
                place(&v, &f)
            }
            2 => {
                let (v, f) = crate::body::box_polyhedron(Point3::origin(), Point3::new(r[0], r[1], r[2]));
                place(&v, &f)
            }
            _ => tet_of([
                Point3::origin(),
                Point3::new(r[0], 0.0, 0.0),
                Point3::new(0.0, r[1], 0.0),
                Point3::new(0.0, 0.0, r[2]),
            ])
            .unwrap(),
        }
    }

    /// `x` mirrored across its face `face`'s plane (faces reversed, so still outward), then moved
    /// along that face's normal by `shift` (< 0: into `x`): a neighbour sharing that face, as
    /// the blocks of a broken bond are.
    fn mirrored_neighbour(x: &PosedBuf, face: usize, shift: f64) -> PosedBuf {
        let (n, d) = (x.normals[face], x.offsets[face]);
        let v: Vec<Point3<f64>> = x.verts.iter().map(|p| p - n * (2.0 * (n.dot(&p.coords) - d)) + n * shift).collect();
        let f: Vec<Vec<u32>> = x.faces.iter().map(|f| f.iter().rev().copied().collect()).collect();
        posed(&place(&v, &f), Isometry3::identity())
    }

    /// The small-block path against the general code on one pair, bit for bit: the SAT's depth,
    /// normal and cached axis (from a cold and from a stale hint), the overlap's volume and
    /// centroid.
    fn assert_small_path_matches_general(a: &PosedBuf, b: &PosedBuf) -> Result<(), TestCaseError> {
        let (pa, pb) = (a.posed(), b.posed());
        let r = Point3::from((a.verts[0].coords + b.verts[1].coords) * 0.5);
        let bits = |p: Option<Penetration>| p.map(|p| (p.depth.to_bits(), p.normal.map(f64::to_bits)));
        let ov_bits = |o: OverlapVolume| (o.volume.to_bits(), o.centroid.coords.map(f64::to_bits));
        for eps in [0.0, 1e-12] {
            for start in [u32::MAX, 0, 5] {
                let (mut h1, mut h2) = (start, start);
                let small = with_scratch(|s| small::contact(&pa, &pb, eps, &mut h1, &r, 1e-9, s));
                prop_assert!(small.is_some(), "the blocks fit the small path");
                let small = small.unwrap();
                // the portable build too (the call above takes the AVX2 build where the CPU has it)
                let mut h0 = start;
                let portable = with_scratch(|s| small::contact_portable(&pa, &pb, eps, &mut h0, (&r, 1e-9), s));
                prop_assert_eq!(bits(portable.map(|x| x.0)), bits(small.map(|x| x.0)));
                prop_assert_eq!(portable.map(|x| ov_bits(x.1)), small.map(|x| ov_bits(x.1)));
                prop_assert_eq!(h0, h1);
                let general = penetration_general(&pa, &pb, eps, &mut h2);
                prop_assert_eq!(bits(small.map(|x| x.0)), bits(general));
                prop_assert_eq!(h1, h2);
                let mut h3 = start;
                prop_assert_eq!(bits(small::penetration(&pa, &pb, eps, &mut h3).unwrap()), bits(general));
                prop_assert_eq!(h3, h2);
                if let Some((_, ov)) = small {
                    let ov_general = with_scratch(|s| overlap_general(&pa, &pb, &r, 1e-9, s));
                    prop_assert_eq!(ov_bits(ov), ov_bits(ov_general));
                }
            }
        }
        Ok(())
    }

    /// The six Kuhn tetrahedra of a cube of edge 100 µm (the bench pack's cells), each scaled by
    /// 1 + `inflate` about its centroid, posed as the simulator poses them (principal frames).
    fn kuhn_cell(inflate: f64) -> Vec<PosedBuf> {
        let h = 100e-6;
        let corner = |c: u32| Point3::new((c & 1) as f64 * h, ((c >> 1) & 1) as f64 * h, ((c >> 2) & 1) as f64 * h);
        let paths = [[0, 1, 3, 7], [0, 1, 5, 7], [0, 2, 3, 7], [0, 2, 6, 7], [0, 4, 5, 7], [0, 4, 6, 7]];
        paths
            .iter()
            .map(|p| {
                let mut v = [corner(p[0]), corner(p[1]), corner(p[2]), corner(p[3])];
                let c = Point3::from((v[0].coords + v[1].coords + v[2].coords + v[3].coords) / 4.0);
                for x in &mut v {
                    *x = c + (*x - c) * (1.0 + inflate);
                }
                let t = tet_of(v).unwrap();
                posed(&t, Isometry3::identity())
            })
            .collect()
    }

    /// Regression: two tetrahedra of one Kuhn cell whose faces on the cell's surface lie in one
    /// plane, oriented alike (e.g. x = 1 for [0,1,3,7] and [0,1,5,7]). The general clipping
    /// skipped B's copy of that face and clipped A's copy by B's (equal up to rounding) plane,
    /// which could drop it as well: the overlap lost a face, its volume depended on the fan
    /// reference (2.11e-15, 2.32e-15 or 0.84e-15 m³ for one pair against 2.55e-15 by sampling)
    /// and edge-sharing pairs came out empty. Now: the same volume whatever the reference and the
    /// order, the fast path agrees, and a sampled estimate confirms one face pair.
    #[test]
    fn coplanar_same_side_faces_keep_their_overlap_face() {
        let cell = kuhn_cell(0.01);
        let tol = 1e-9 * 5e-5;
        for i in 0..6 {
            for j in i + 1..6 {
                let (a, b) = (&cell[i], &cell[j]);
                let (pa, pb) = (a.posed(), b.posed());
                assert!(penetration(&pa, &pb).is_some(), "pair {i} {j} overlaps");
                let refs = [a.verts[0], b.verts[2], Point3::from((a.verts[1].coords + b.verts[3].coords) * 0.5)];
                let v: Vec<f64> = refs
                    .iter()
                    .flat_map(|r| {
                        [
                            with_scratch(|s| overlap_general(&pa, &pb, r, tol, s)).volume,
                            with_scratch(|s| overlap_general(&pb, &pa, r, tol, s)).volume,
                        ]
                    })
                    .collect();
                let fast = with_scratch(|s| overlap_volume(&pa, &pb, &refs[0], tol, s)).volume;
                let vmax = v.iter().cloned().fold(0.0, f64::max);
                assert!(vmax > 0.0, "pair {i} {j}: empty overlap");
                for x in v.iter().chain([&fast]) {
                    assert!((x - vmax).abs() <= 1e-9 * vmax, "pair {i} {j}: volumes {v:?}, fast {fast:e}");
                }
            }
        }
        // pair [0,1,3,7]–[0,1,5,7] (a face neighbour with a coplanar x = 1 face): sampled volume
        let (a, b) = (&cell[0], &cell[1]);
        let exact = with_scratch(|s| overlap_volume(&a.posed(), &b.posed(), &a.verts[0], tol, s)).volume;
        let boxed = |p: &PosedBuf| {
            p.verts.iter().fold((Vector3::repeat(1.0), Vector3::repeat(-1.0)), |(lo, hi), v| {
                (lo.inf(&v.coords), hi.sup(&v.coords))
            })
        };
        let ((la, ha), (lb, hb)) = (boxed(a), boxed(b));
        let (lo, hi) = (la.sup(&lb), ha.inf(&hb));
        let inside = |p: &PosedBuf, x: &Vector3<f64>| p.normals.iter().zip(&p.offsets).all(|(n, d)| n.dot(x) <= *d);
        // Roberts' R3 low-discrepancy sequence (a regular grid aliases with the thin slab)
        let phi = 1.220_744_084_605_759_5f64;
        let alpha = Vector3::new(1.0 / phi, 1.0 / (phi * phi), 1.0 / (phi * phi * phi));
        let n = 2_000_000usize;
        let mut hits = 0usize;
        for k in 0..n {
            let t = (Vector3::repeat(0.5) + alpha * k as f64).map(|u| u.fract());
            let x = lo + (hi - lo).component_mul(&t);
            hits += (inside(a, &x) && inside(b, &x)) as usize;
        }
        let sampled = hits as f64 / n as f64 * (hi - lo).product();
        assert!((exact - sampled).abs() < 0.05 * sampled, "clipped {exact:e} sampled {sampled:e} ({hits} hits)");
    }

    /// The AVX2 tetrahedron contact against the portable one on every pair of an inflated Kuhn
    /// cell, plain and turned: axis-aligned faces give Gauss-map products that are exactly zero,
    /// the borderline case of the lane comparisons.
    #[test]
    fn tet_contact_avx2_matches_portable_on_kuhn_cells() {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            let turn = Isometry3::from_parts(
                Translation3::new(1e-6, -2e-6, 0.5e-6),
                UnitQuaternion::from_scaled_axis(Vector3::new(0.3, -0.2, 0.9) * 0.02),
            );
            for inflate in [0.0, 0.01, 0.05] {
                let cell = kuhn_cell(inflate);
                let turned: Vec<PosedBuf> = cell
                    .iter()
                    .map(|p| {
                        let mut q = p.clone();
                        for v in &mut q.verts {
                            *v = turn * *v;
                        }
                        for (n, d) in q.normals.iter_mut().zip(&mut q.offsets) {
                            *n = turn.rotation * *n;
                            *d += n.dot(&turn.translation.vector);
                        }
                        for e in &mut q.edge_dirs {
                            *e = turn.rotation * *e;
                        }
                        q
                    })
                    .collect();
                let mut overlapping = 0;
                for x in cell.iter().chain(&turned) {
                    for y in cell.iter().chain(&turned) {
                        let (mut h1, mut h2) = (u32::MAX, u32::MAX);
                        let portable =
                            tet::contact_impl::<false>(&x.posed(), &y.posed(), 1e-12 * 5e-5, &mut h1, 1e-9 * 5e-5);
                        // SAFETY: the CPU has AVX2 (checked above).
                        let wide =
                            unsafe { tet::contact_avx2(&x.posed(), &y.posed(), 1e-12 * 5e-5, &mut h2, 1e-9 * 5e-5) };
                        let bits = |r: Option<Option<(Penetration, OverlapVolume)>>| {
                            r.map(|o| {
                                o.map(|(p, v)| {
                                    (
                                        p.depth.to_bits(),
                                        p.normal.map(f64::to_bits),
                                        v.volume.to_bits(),
                                        v.centroid.map(f64::to_bits),
                                    )
                                })
                            })
                        };
                        overlapping += portable.flatten().is_some() as usize;
                        assert_eq!(bits(wide), bits(portable), "inflate {inflate}");
                        assert_eq!(h1, h2);
                    }
                }
                assert!(overlapping > 0, "inflate {inflate}: no overlapping pair tested");
            }
        }
    }

    fn to_parry(p: &PosedBuf) -> parry3d_f64::shape::ConvexPolyhedron {
        parry3d_f64::shape::ConvexPolyhedron::from_convex_hull(&p.verts).unwrap()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        /// Depth from the SAT equals parry's GJK/EPA penetration depth.
        #[test]
        fn sat_depth_matches_parry_epa(dx in -0.6f64..0.6, dy in -0.6f64..0.6, dz in -0.6f64..0.6,
                                       ax in -1.0f64..1.0, ay in -1.0f64..1.0, az in -1.0f64..1.0, ang in 0.0f64..3.1) {
            let t = tet();
            let a = posed(&t, Isometry3::identity());
            let rot = UnitQuaternion::from_scaled_axis(Vector3::new(ax, ay, az).normalize() * ang);
            let b = posed(&t, Isometry3::from_parts(Translation3::new(dx, dy, dz), rot));
            let pa = to_parry(&a);
            let pb = to_parry(&b);
            let id = Isometry3::identity();
            let c = parry3d_f64::query::contact(&id, &pa, &id, &pb, 0.0).unwrap();
            match (penetration(&a.posed(), &b.posed()), c) {
                (Some(p), Some(c)) if c.dist < -1e-9 => {
                    prop_assert!((p.depth + c.dist).abs() < 1e-6 * (1.0 + p.depth), "sat {} parry {}", p.depth, -c.dist);
                    let ov = with_scratch(|s| overlap_volume(&a.posed(), &b.posed(), &Point3::origin(), 1e-12, s));
                    prop_assert!(ov.volume > 0.0);
                    // a volume cannot exceed either block's volume
                    prop_assert!(ov.volume <= t.0.volume_m3 * (1.0 + 1e-9));
                }
                (None, Some(c)) => prop_assert!(c.dist > -1e-9, "sat separated, parry dist {}", c.dist),
                (Some(p), None) => prop_assert!(p.depth < 1e-9),
                _ => {}
            }
        }

        /// The Minkowski-face pruned test gives the same depth and normal as the test over all
        /// candidate axes (tetrahedra, and a tetrahedron against a cube), and agrees on separation.
        #[test]
        fn pruned_sat_equals_all_axes(dx in -0.9f64..0.9, dy in -0.9f64..0.9, dz in -0.9f64..0.9,
                                      ax in -1.0f64..1.0, ay in -1.0f64..1.0, az in -1.0f64..1.0, ang in 0.0f64..3.1,
                                      cube_b in proptest::bool::ANY) {
            let t = tet();
            let a = posed(&t, Isometry3::identity());
            let rot = UnitQuaternion::from_scaled_axis(Vector3::new(ax, ay, az).normalize() * ang);
            let shape_b = if cube_b { cube(0.7) } else { tet() };
            let b = posed(&shape_b, Isometry3::from_parts(Translation3::new(dx, dy, dz), rot));
            let mut hint = u32::MAX;
            let pruned = penetration_cached(&a.posed(), &b.posed(), 0.0, &mut hint);
            match (pruned, penetration_all_axes(&a.posed(), &b.posed())) {
                (Some(p), Some(q)) => {
                    prop_assert!((p.depth - q.depth).abs() <= 1e-12 * (1.0 + q.depth), "pruned {} all {}", p.depth, q.depth);
                    prop_assert!((p.normal - q.normal).norm() < 1e-9 || (p.depth - q.depth).abs() < 1e-12,
                                 "normals {:?} {:?}", p.normal, q.normal);
                }
                (None, None) => {
                    // the cached axis separates the pair again
                    let mut h2 = hint;
                    prop_assert!(penetration_cached(&a.posed(), &b.posed(), 0.0, &mut h2).is_none() && h2 == hint);
                    let ax = axis(&a.posed(), &b.posed(), hint as usize).unwrap();
                    let (pos, neg) = overlaps_along(&a.posed(), &b.posed(), &ax);
                    prop_assert!(pos <= 0.0 || neg <= 0.0);
                }
                (p, q) => prop_assert!(false, "pruned {:?} all {:?}", p, q),
            }
        }

        /// The tetrahedron fast path (`tet` module) gives the general results (SAT bit for bit,
        /// overlap to 1e-9), on random tetrahedra in random poses and on face-sharing pairs (a tetrahedron and its
        /// mirror image across one face, shifted or scaled by up to 2 %: the coplanar-face case).
        #[test]
        fn tet_path_matches_general(
            c in proptest::array::uniform12(-1.0f64..1.0),
            d in proptest::array::uniform12(-1.0f64..1.0),
            off in proptest::array::uniform3(-0.8f64..0.8),
            ax in proptest::array::uniform3(-1.0f64..1.0), ang in 0.0f64..3.1,
            mirror in proptest::bool::ANY, face in 0usize..4, shift in -0.02f64..0.02,
        ) {
            let pts = |x: &[f64; 12]| std::array::from_fn(|i| Point3::new(x[3 * i], x[3 * i + 1], x[3 * i + 2]));
            let va: [Point3<f64>; 4] = pts(&c);
            let Some(ta) = tet_of(va) else { return Ok(()) };
            let a = posed(&ta, Isometry3::identity());
            let b = if mirror {
                // mirror the vertex opposite `face` across the face's plane, then shift B along
                // the face normal (overlap or gap) or scale it about its centroid
                let f = &ta.0.faces[face];
                let (n, dd) = (a.normals[face], a.offsets[face]);
                let apex = (0..4).find(|i| !f.contains(&(*i as u32))).unwrap();
                let mut vb: [Point3<f64>; 4] = std::array::from_fn(|i| a.verts[i]);
                let p = vb[apex];
                vb[apex] = p - n * (2.0 * (n.dot(&p.coords) - dd));
                let cen = vb.iter().fold(Vector3::zeros(), |m, v| m + v.coords) / 4.0;
                for v in &mut vb {
                    *v = if off[0] > 0.0 { *v - n * shift } else { Point3::from(cen + (v.coords - cen) * (1.0 + shift)) };
                }
                let Some(tb) = tet_of(vb) else { return Ok(()) };
                posed(&tb, Isometry3::identity())
            } else {
                let vb: [Point3<f64>; 4] = pts(&d);
                let Some(tb) = tet_of(vb) else { return Ok(()) };
                let rot = UnitQuaternion::from_scaled_axis(Vector3::from(ax).normalize() * ang);
                posed(&tb, Isometry3::from_parts(Translation3::from(Vector3::from(off)), rot))
            };
            assert_tet_path_matches_general(&a, &b)?;
            assert_tet_path_matches_general(&b, &a)?;
        }

        /// The AVX2 build of the tetrahedron contact gives the portable build's bits (depth,
        /// normal, cached axis, overlap volume and centroid): no fused multiply-add, no
        /// reordering. Random tetrahedra in random poses, and face-sharing near-copies.
        #[test]
        fn tet_contact_avx2_matches_portable(
            c in proptest::array::uniform12(-1.0f64..1.0),
            d in proptest::array::uniform12(-1.0f64..1.0),
            off in proptest::array::uniform3(-0.6f64..0.6),
            ax in proptest::array::uniform3(-1.0f64..1.0), ang in 0.0f64..3.1,
            near in proptest::bool::ANY,
        ) {
            let pts = |x: &[f64; 12]| std::array::from_fn(|i| Point3::new(x[3 * i], x[3 * i + 1], x[3 * i + 2]));
            let va: [Point3<f64>; 4] = pts(&c);
            let Some(ta) = tet_of(va) else { return Ok(()) };
            let a = posed(&ta, Isometry3::identity());
            // a near-copy of A (shared faces within rounding, the pack's case) or another tetrahedron
            let vb: [Point3<f64>; 4] = if near { std::array::from_fn(|i| va[i] + Vector3::from(off) * 0.01) } else { pts(&d) };
            let Some(tb) = tet_of(vb) else { return Ok(()) };
            let rot = UnitQuaternion::from_scaled_axis(Vector3::from(ax).normalize() * if near { ang * 1e-3 } else { ang });
            let b = posed(&tb, Isometry3::from_parts(Translation3::from(Vector3::from(off) * if near { 0.0 } else { 1.0 }), rot));
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") {
                let bits = |r: Option<Option<(Penetration, OverlapVolume)>>| {
                    r.map(|o| o.map(|(p, v)| (p.depth.to_bits(), p.normal.map(f64::to_bits), v.volume.to_bits(), v.centroid.map(f64::to_bits))))
                };
                for (x, y) in [(&a, &b), (&b, &a)] {
                    for eps in [0.0, 1e-12] {
                        let (mut h1, mut h2) = (u32::MAX, u32::MAX);
                        let portable = tet::contact_impl::<false>(&x.posed(), &y.posed(), eps, &mut h1, 1e-9);
                        // SAFETY: the CPU has AVX2 (checked above).
                        let wide = unsafe { tet::contact_avx2(&x.posed(), &y.posed(), eps, &mut h2, 1e-9) };
                        prop_assert!(portable.is_some());
                        prop_assert_eq!(bits(wide), bits(portable));
                        prop_assert_eq!(h1, h2);
                        // the SAT alone (dead pairs' test)
                        let (mut h3, mut h4) = (u32::MAX, u32::MAX);
                        let sat_bits = |r: Option<Option<Penetration>>| r.map(|o| o.map(|p| (p.depth.to_bits(), p.normal.map(f64::to_bits))));
                        let portable = tet::penetration_impl::<false>(&x.posed(), &y.posed(), eps, &mut h3);
                        // SAFETY: the CPU has AVX2 (checked above).
                        let wide = unsafe { tet::penetration_avx2(&x.posed(), &y.posed(), eps, &mut h4) };
                        prop_assert_eq!(sat_bits(wide), sat_bits(portable));
                        prop_assert_eq!(h3, h4);
                        prop_assert_eq!(h3, h1);
                    }
                }
            }
        }

        /// The small-block path (`small`: the blocks of `bbm-mesh --merge`) gives the general
        /// path's bits: random pairs of bipyramids, octahedra, boxes, tetrahedra and pyramids in
        /// random poses, and face-sharing neighbours (a block mirrored across one of its faces and
        /// moved in or out by up to 2%, as the two blocks of a broken bond lie).
        #[test]
        fn small_path_matches_general(
            ka in 0usize..6, kb in 0usize..6,
            ra in proptest::array::uniform3(0.3f64..1.0), rb in proptest::array::uniform3(0.3f64..1.0),
            off in proptest::array::uniform3(-0.8f64..0.8),
            ax in proptest::array::uniform3(-1.0f64..1.0), ang in 0.0f64..3.1,
            neighbour in proptest::bool::ANY, face in 0usize..12, shift in -0.02f64..0.02,
        ) {
            let a = posed(&small_block(ka, ra), Isometry3::identity());
            let b = if neighbour {
                mirrored_neighbour(&a, face % a.normals.len(), shift)
            } else {
                let rot = UnitQuaternion::from_scaled_axis(Vector3::from(ax).normalize() * ang);
                posed(&small_block(kb, rb), Isometry3::from_parts(Translation3::from(Vector3::from(off)), rot))
            };
            assert_small_path_matches_general(&a, &b)?;
            assert_small_path_matches_general(&b, &a)?;
        }

        /// Overlap volume is symmetric in A and B and its centroid lies in both.
        #[test]
        fn overlap_volume_is_symmetric(dx in -0.5f64..0.5, dy in -0.5f64..0.5, dz in -0.5f64..0.5, ang in 0.0f64..3.1) {
            let t = tet();
            let a = posed(&t, Isometry3::identity());
            let rot = UnitQuaternion::from_scaled_axis(Vector3::new(0.3, -0.5, 0.8).normalize() * ang);
            let b = posed(&t, Isometry3::from_parts(Translation3::new(dx, dy, dz), rot));
            let ab = with_scratch(|s| overlap_volume(&a.posed(), &b.posed(), &Point3::origin(), 1e-12, s));
            let ba = with_scratch(|s| overlap_volume(&b.posed(), &a.posed(), &Point3::new(0.3, 0.1, 0.0), 1e-12, s));
            prop_assert!((ab.volume - ba.volume).abs() < 1e-12);
            if ab.volume > 1e-9 {
                for p in [&a, &b] {
                    for (n, d) in p.normals.iter().zip(&p.offsets) {
                        prop_assert!(n.dot(&ab.centroid.coords) - d < 1e-9);
                    }
                }
            }
        }
    }
}
