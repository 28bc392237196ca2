//! Two small convex polyhedra (at most [`MAX_V`] vertices, [`MAX_F`] faces and [`MAX_E`] edges
//! each: the blocks of `bbm-mesh --merge`, merged tetrahedra of 4–8 vertices): the general
//! separating-axis test and clipping of the parent module with the per-pair products they need
//! computed once into fixed-size tables on the stack.
//!
//! * The vertex–plane distances of each block's vertices to the other's planes (2·V·F values),
//!   a plane's column at a time, so the SAT's face axes read them and stop at the first
//!   separating face as the general test does, and the clipping reuses them (the general path
//!   computes them again, through the heap scratch buffer).
//! * The Gauss-map products of every face normal with every edge arc of the other block (2·F·E
//!   values), which the edge-pair test reads four at a time, where the general path computes
//!   four dot products per edge pair (E_A·E_B pairs: 144 for two 6-vertex blocks, against
//!   2·8·12 = 192 products here).
//! * Per vertex, the bit mask of the other block's planes it lies outside of, so a face's
//!   "all vertices outside one plane" and "cut by" sets are two bit operations each instead of a
//!   loop over planes and vertices.
//!
//! The arithmetic is the general path's, value for value and in the same order, so the results
//! are **bit-identical** (test `small_path_matches_general`). A face axis' depth from the shared
//! table has the general test's bits for the reason given in the `tet` module: rounding is
//! monotone, so min_j fl(n·v_j − d) = fl(min_j(n·v_j) − d), and −fl(x − d) = fl(d − x).

use super::{
    clip_face_stack, clip_face_vec, edge_axis, overlaps_along, sat_result, BoxAcc, OverlapVolume, Penetration, Posed,
    Scratch, POLY_CAP,
};
use nalgebra::{Point3, Vector3};

/// Most vertices of a block on this path. A closed polyhedron with V vertices has at most
/// 2V − 4 faces and 3V − 6 edges (Euler), 12 and 18 here, within the tables' rows of
/// [`MAX_F`] and [`MAX_E`] (powers of two, so an index is masked instead of bounds-checked).
pub(super) const MAX_V: usize = 8;
/// Rows of faces in the tables (at least 2·[`MAX_V`] − 4).
pub(super) const MAX_F: usize = 16;
/// Rows of edges in the tables (at least 3·[`MAX_V`] − 6).
pub(super) const MAX_E: usize = 32;

/// Does the block fit the fixed-size tables?
#[inline(always)]
fn fits(p: &Posed) -> bool {
    p.verts.len() <= MAX_V && p.normals.len() <= MAX_F && p.edge_dirs.len() <= MAX_E
}

/// The signed distances of the vertices of one block to the planes of the other, one row per
/// plane: `d[k][i]` = n_k·v_i − d_k (> 0: outside plane k).
struct Dist {
    d: [[f64; MAX_V]; MAX_F],
}

/// The per-pair tables, kept in each thread's [`Scratch`] so that no call zeroes them: every
/// entry read in a call is written earlier in the same call (rows and columns up to the pair's
/// own counts).
pub(super) struct Tables {
    /// A's vertices against B's planes, and B's against A's.
    ab: Dist,
    ba: Dist,
    /// Gauss-map arcs of A's and of B's edges.
    arc_a: [Vector3<f64>; MAX_E],
    arc_b: [Vector3<f64>; MAX_E],
    /// ga[g][ia] = n_B,g·arc_A,ia and gb[f][ib] = n_A,f·arc_B,ib.
    ga: [[f64; MAX_E]; MAX_F],
    gb: [[f64; MAX_E]; MAX_F],
    /// The clipping's two polygons and the distances of one of them to a plane.
    poly: [[Point3<f64>; POLY_CAP]; 2],
    dist: [f64; POLY_CAP],
}

impl Default for Tables {
    fn default() -> Tables {
        Tables {
            ab: Dist { d: [[0.0; MAX_V]; MAX_F] },
            ba: Dist { d: [[0.0; MAX_V]; MAX_F] },
            arc_a: [Vector3::zeros(); MAX_E],
            arc_b: [Vector3::zeros(); MAX_E],
            ga: [[0.0; MAX_E]; MAX_F],
            gb: [[0.0; MAX_E]; MAX_F],
            poly: [[Point3::origin(); POLY_CAP]; 2],
            dist: [0.0; POLY_CAP],
        }
    }
}

impl Dist {
    /// Row `k`: the vertices of `x` against plane `k` of `y`, and their minimum.
    #[inline(always)]
    fn fill_row(&mut self, x: &Posed, n: &Vector3<f64>, d: f64, k: usize) -> f64 {
        let row = &mut self.d[k & (MAX_F - 1)];
        let mut m = f64::INFINITY;
        for (w, v) in row.iter_mut().zip(x.verts) {
            *w = n.dot(&v.coords) - d;
            // one comparison (`f64::min` also orders NaN): the same minimum for non-NaN values
            m = if *w < m { *w } else { m };
        }
        m
    }

    /// Per vertex of `x` (`nv` of them), the mask of the `np` planes it lies outside of.
    #[inline(always)]
    fn outside_masks(&self, nv: usize, np: usize) -> [u16; MAX_V] {
        let mut out = [0u16; MAX_V];
        for (k, row) in self.d.iter().enumerate().take(np) {
            for (o, &dk) in out.iter_mut().zip(row).take(nv) {
                *o |= ((dk > 0.0) as u16) << k;
            }
        }
        out
    }
}

/// [`super::contact_geometry`]'s general branch after its hint test, for two small blocks
/// (`None` when either does not fit the tables): the SAT, then the overlap of an overlapping pair.
#[inline]
pub(super) fn contact(
    a: &Posed,
    b: &Posed,
    eps_m: f64,
    hint: &mut u32,
    reference: &Point3<f64>,
    tol_m: f64,
    s: &mut Scratch,
) -> Option<Option<(Penetration, OverlapVolume)>> {
    if !(fits(a) && fits(b)) {
        return None;
    }
    let Scratch { p, q, small, .. } = s;
    let Some(pen) = sat(a, b, small, eps_m, hint) else {
        return Some(None);
    };
    Some(Some((pen, overlap(a, b, small, reference, tol_m, p, q))))
}

/// [`super::penetration_cached`]'s general branch after its hint test, for two small blocks
/// (`None` when either does not fit).
#[inline]
pub(super) fn penetration(a: &Posed, b: &Posed, eps_m: f64, hint: &mut u32) -> Option<Option<Penetration>> {
    if !(fits(a) && fits(b)) {
        return None;
    }
    Some(super::with_scratch(|s| sat(a, b, &mut s.small, eps_m, hint)))
}

/// The general SAT (`penetration_general`) with the face axes from the distance tables, which
/// it fills (`ba`: B's vertices against A's planes, `ab`: A's against B's; complete only when
/// it returns a penetration), and the Gauss-map test from tabulated products.
fn sat(a: &Posed, b: &Posed, t: &mut Tables, eps_m: f64, hint: &mut u32) -> Option<Penetration> {
    let Tables { ab, ba, arc_a, arc_b, ga, gb, .. } = t;
    let mut best = Penetration { depth: f64::INFINITY, normal: Vector3::zeros() };
    let mut best_k = 0u32;
    let (na, nb) = (a.normals.len(), b.normals.len());
    // faces of A: push B along +n by d − min_B(n)
    for (k, (n, &d)) in a.normals.iter().zip(a.offsets).enumerate() {
        let pos = -ba.fill_row(b, n, d, k);
        if pos <= eps_m {
            *hint = k as u32;
            return None;
        }
        if pos < best.depth {
            best = Penetration { depth: pos, normal: *n };
            best_k = k as u32;
        }
    }
    // faces of B: push B along −n by d − min_A(n)
    for (k, (n, &d)) in b.normals.iter().zip(b.offsets).enumerate() {
        let neg = -ab.fill_row(a, n, d, k);
        if neg <= eps_m {
            *hint = (na + k) as u32;
            return None;
        }
        if neg < best.depth {
            best = Penetration { depth: neg, normal: -n };
            best_k = (na + k) as u32;
        }
    }
    // Gauss-map arcs (A's b × a, B's d × c of their edges' two faces) and the products of every
    // face normal with every arc of the other block: ga[g][ia] = n_B,g·(b × a)_ia,
    // gb[f][ib] = n_A,f·(d × c)_ib
    let (nea, neb) = (a.edge_dirs.len(), b.edge_dirs.len());
    for (w, &(f1, f2)) in arc_a.iter_mut().zip(a.edge_faces) {
        *w = a.normals[f2 as usize].cross(&a.normals[f1 as usize]);
    }
    for (w, &(g1, g2)) in arc_b.iter_mut().zip(b.edge_faces) {
        *w = b.normals[g2 as usize].cross(&b.normals[g1 as usize]);
    }
    for (row, c) in ga.iter_mut().zip(b.normals) {
        for (w, arc) in row.iter_mut().zip(&arc_a[..nea]) {
            *w = c.dot(arc);
        }
    }
    for (row, an) in gb.iter_mut().zip(a.normals) {
        for (w, arc) in row.iter_mut().zip(&arc_b[..neb]) {
            *w = an.dot(arc);
        }
    }
    // edge pairs spanning a Minkowski face ([`super::is_minkowski_face`] on the tabulated
    // products): test along the unnormalised cross product c, normalise only a new best
    for (ia, (ea, &(f1, f2))) in a.edge_dirs.iter().zip(a.edge_faces).enumerate() {
        let la = ea.norm_squared();
        let (adc_row, bdc_row) = (&gb[f1 as usize & (MAX_F - 1)], &gb[f2 as usize & (MAX_F - 1)]);
        let ia_m = ia & (MAX_E - 1);
        for (ib, (eb, &(g1, g2))) in b.edge_dirs.iter().zip(b.edge_faces).enumerate() {
            let cba = -ga[g1 as usize & (MAX_F - 1)][ia_m];
            let dba = -ga[g2 as usize & (MAX_F - 1)][ia_m];
            let (adc, bdc) = (adc_row[ib & (MAX_E - 1)], bdc_row[ib & (MAX_E - 1)]);
            if !(cba * dba <= 0.0 && adc * bdc <= 0.0 && cba * bdc >= 0.0) {
                continue;
            }
            let c = ea.cross(eb);
            let n2 = c.norm_squared();
            if n2 <= 1e-12 * la * eb.norm_squared() {
                continue;
            }
            let k = (na + nb + ia * neb + ib) as u32;
            let (pos, neg) = overlaps_along(a, b, &c);
            if !edge_axis(&c, n2, pos, neg, eps_m, k, &mut best, &mut best_k, hint) {
                return None;
            }
        }
    }
    sat_result(best, best_k, eps_m, hint)
}

/// The general overlap (`overlap_general`) with the distances from the SAT's tables and each
/// face's outside and cut sets from the vertices' plane masks.
#[allow(clippy::too_many_arguments)]
fn overlap(
    a: &Posed,
    b: &Posed,
    tables: &mut Tables,
    reference: &Point3<f64>,
    tol_m: f64,
    p: &mut Vec<Point3<f64>>,
    q: &mut Vec<Point3<f64>>,
) -> OverlapVolume {
    let Tables { ab, ba, poly, dist, .. } = tables;
    let (ab, ba) = (&*ab, &*ba);
    let r = *reference;
    let mut vol = 0.0;
    let mut mom = Vector3::zeros();
    let mut bb = BoxAcc::new();
    for (x, y, t, skip_coplanar) in [(a, b, ab, false), (b, a, ba, true)] {
        let np = y.normals.len();
        let out = t.outside_masks(x.verts.len(), np);
        'faces: for (fi, f) in x.faces.iter().enumerate() {
            // as in the general path: a plane of y coplanar with this face and oriented like it
            // drops y's copy of the face, and is no constraint on x's copy
            let (nf, df) = (x.normals[fi], x.offsets[fi]);
            let coplanar = |k: usize| (df - y.offsets[k]).abs() <= tol_m && nf.dot(&y.normals[k]) > 1.0 - 1e-9;
            if skip_coplanar {
                // the offsets first, all planes in one branch-free pass; the normals only for
                // the planes at this face's offset
                let mut near = 0u16;
                for (k, &d) in y.offsets.iter().enumerate().take(MAX_F) {
                    near |= (((df - d).abs() <= tol_m) as u16) << k;
                }
                while near != 0 {
                    let k = near.trailing_zeros() as usize;
                    near &= near - 1;
                    if nf.dot(&y.normals[k]) > 1.0 - 1e-9 {
                        continue 'faces;
                    }
                }
            }
            // planes every vertex of the face lies outside of, and those some vertex does
            let (mut all_out, mut any_out) = (u16::MAX, 0u16);
            for &v in f {
                let o = out[v as usize & (MAX_V - 1)];
                all_out &= o;
                any_out |= o;
            }
            let mut cop = 0u16;
            if !skip_coplanar {
                let mut m = any_out;
                while m != 0 {
                    let k = m.trailing_zeros() as usize;
                    m &= m - 1;
                    if coplanar(k) {
                        cop |= 1 << k;
                    }
                }
            }
            if all_out & !cop != 0 {
                continue 'faces;
            }
            let cut = u64::from(any_out & !cop);
            if f.len() + np <= POLY_CAP {
                let d = |v: usize, k: usize| t.d[k & (MAX_F - 1)][v & (MAX_V - 1)];
                clip_face_stack(x, f, y, cut, d, poly, dist, &r, &mut vol, &mut mom, &mut bb);
            } else {
                let inside = cut == 0;
                let skip = |k| !skip_coplanar && coplanar(k);
                clip_face_vec(x, f, y, inside, skip, p, q, &r, &mut vol, &mut mom, &mut bb);
            }
        }
    }
    let centroid = if vol > 0.0 { bb.clamp(r + mom / vol) } else { r };
    OverlapVolume { volume: vol.max(0.0), centroid }
}
