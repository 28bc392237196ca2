//! Two small convex polyhedra (at most [`MAX_V`] vertices, so at most 12 faces and 18 edges
//! each: the blocks of `bbm-mesh --merge`, merged tetrahedra of 4–8 vertices): the general
//! separating-axis test and clipping of the parent module, with what they compute per pair laid
//! out in fixed-size tables (kept in each thread's scratch, never zeroed) and AVX2 lanes:
//!
//! * The vertex–plane distances of each block's vertices to the other's planes (2·V·F values),
//!   a plane's row at a time, so the SAT's face axes read them and stop at the first separating
//!   face as the general test does, and the clipping reuses them (the general path computes
//!   them again, through the heap scratch buffer).
//! * The Gauss-map test of one edge of A against four edges of B at a time, from lanes of B's
//!   edges' face normals and arcs (the general path computes four dot products per edge pair in
//!   scalar code: E_A·E_B pairs, 144 for two 6-vertex blocks); the edge axes' projections from
//!   the vertices' lanes.
//! * Per vertex, the bit mask of the other block's planes it lies outside of, so a face's
//!   "all vertices outside one plane" and "cut by" sets are two bit operations each instead of a
//!   loop over planes and vertices; the clipping, boxes and fans in lanes (`tet`'s kernels).
//!
//! The arithmetic is the general path's, value for value and in the same order, so the results
//! are **bit-identical** (test `small_path_matches_general`, for the AVX2 and the portable
//! build). A face axis' depth from the shared table has the general test's bits for the reason
//! given in the `tet` module: rounding is monotone, so min_j fl(n·v_j − d) = fl(min_j(n·v_j) − d),
//! and −fl(x − d) = fl(d − x).

use super::tet::Box4;
use super::{
    clip_face_stack, clip_face_vec, edge_axis, sat_result, BoxAcc, OverlapVolume, Penetration, Posed, Scratch, POLY_CAP,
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

/// The per-pair tables, kept in the caller's [`Scratch`] so that no call zeroes them: every
/// entry read in a call is written earlier in the same call (rows and columns up to the pair's
/// own counts).
pub(super) struct Tables {
    /// A's vertices against B's planes, and B's against A's.
    ab: Dist,
    ba: Dist,
    /// Both blocks' vertices by coordinate.
    va: Soa8,
    vb: Soa8,
    /// Gauss-map arcs of A's edges, and B's edges' arcs and face normals as lanes.
    arc_a: [Vector3<f64>; MAX_E],
    eb: EdgeLanes,
    /// The clipping's two polygons and the distances of one of them to a plane.
    poly: [[Point3<f64>; POLY_CAP]; 2],
    dist: [f64; POLY_CAP],
}

impl Default for Tables {
    fn default() -> Tables {
        Tables {
            ab: Dist { d: [[0.0; MAX_V]; MAX_F] },
            ba: Dist { d: [[0.0; MAX_V]; MAX_F] },
            va: Soa8::default(),
            vb: Soa8::default(),
            arc_a: [Vector3::zeros(); MAX_E],
            eb: EdgeLanes::default(),
            poly: [[Point3::origin(); POLY_CAP]; 2],
            dist: [0.0; POLY_CAP],
        }
    }
}

/// A block's vertices by coordinate, padded to [`MAX_V`] lanes with copies of its vertex 0
/// (which leave every minimum and maximum over the vertices unchanged).
#[derive(Default, Clone, Copy)]
#[repr(C, align(32))]
struct Soa8 {
    x: [f64; MAX_V],
    y: [f64; MAX_V],
    z: [f64; MAX_V],
}

impl Soa8 {
    #[inline(always)]
    fn fill(&mut self, p: &[Point3<f64>]) {
        let v0 = p[0];
        (self.x, self.y, self.z) = ([v0.x; MAX_V], [v0.y; MAX_V], [v0.z; MAX_V]);
        for (i, v) in p.iter().enumerate().take(MAX_V) {
            (self.x[i], self.y[i], self.z[i]) = (v.x, v.y, v.z);
        }
    }

    /// (min, max) of c·v over the vertices: [`super::project`]'s values (each product as
    /// nalgebra's dot, (x·x′ + y·y′) + z·z′; min and max are exact, so their order is free).
    #[inline(always)]
    fn project<const WIDE: bool>(&self, c: &Vector3<f64>) -> (f64, f64) {
        #[cfg(target_arch = "x86_64")]
        if WIDE {
            // SAFETY: `WIDE` is set only under `contact_avx2`, which runs where the CPU has AVX2.
            return unsafe { self.project_avx2(c) };
        }
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for i in 0..MAX_V {
            let p = c.x * self.x[i] + c.y * self.y[i] + c.z * self.z[i];
            lo = if p < lo { p } else { lo };
            hi = if p > hi { p } else { hi };
        }
        (lo, hi)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn project_avx2(&self, c: &Vector3<f64>) -> (f64, f64) {
        use std::arch::x86_64::*;
        let (cx, cy, cz) = (_mm256_set1_pd(c.x), _mm256_set1_pd(c.y), _mm256_set1_pd(c.z));
        let dot = |i: usize| {
            let (x, y, z) = (
                _mm256_loadu_pd(self.x.as_ptr().add(i)),
                _mm256_loadu_pd(self.y.as_ptr().add(i)),
                _mm256_loadu_pd(self.z.as_ptr().add(i)),
            );
            _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(cx, x), _mm256_mul_pd(cy, y)), _mm256_mul_pd(cz, z))
        };
        let (p0, p1) = (dot(0), dot(4));
        let (mn, mx) = (_mm256_min_pd(p0, p1), _mm256_max_pd(p0, p1));
        let mn = _mm_min_pd(_mm256_castpd256_pd128(mn), _mm256_extractf128_pd::<1>(mn));
        let mx = _mm_max_pd(_mm256_castpd256_pd128(mx), _mm256_extractf128_pd::<1>(mx));
        (_mm_cvtsd_f64(_mm_min_sd(mn, _mm_unpackhi_pd(mn, mn))), _mm_cvtsd_f64(_mm_max_sd(mx, _mm_unpackhi_pd(mx, mx))))
    }

    /// Row of distances n·v − d of the vertices to one plane (into `row`), and their minimum.
    #[inline(always)]
    fn plane_row<const WIDE: bool>(&self, n: &Vector3<f64>, d: f64, row: &mut [f64; MAX_V]) -> f64 {
        #[cfg(target_arch = "x86_64")]
        if WIDE {
            // SAFETY: as in `project`.
            return unsafe { self.plane_row_avx2(n, d, row) };
        }
        let mut m = f64::INFINITY;
        for (i, w) in row.iter_mut().enumerate() {
            *w = n.x * self.x[i] + n.y * self.y[i] + n.z * self.z[i] - d;
            m = if *w < m { *w } else { m };
        }
        m
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn plane_row_avx2(&self, n: &Vector3<f64>, d: f64, row: &mut [f64; MAX_V]) -> f64 {
        use std::arch::x86_64::*;
        let (nx, ny, nz, dd) = (_mm256_set1_pd(n.x), _mm256_set1_pd(n.y), _mm256_set1_pd(n.z), _mm256_set1_pd(d));
        let lanes = |i: usize| {
            let (x, y, z) = (
                _mm256_loadu_pd(self.x.as_ptr().add(i)),
                _mm256_loadu_pd(self.y.as_ptr().add(i)),
                _mm256_loadu_pd(self.z.as_ptr().add(i)),
            );
            let p = _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(nx, x), _mm256_mul_pd(ny, y)), _mm256_mul_pd(nz, z));
            _mm256_sub_pd(p, dd)
        };
        let (p0, p1) = (lanes(0), lanes(4));
        _mm256_storeu_pd(row.as_mut_ptr(), p0);
        _mm256_storeu_pd(row.as_mut_ptr().add(4), p1);
        let mn = _mm256_min_pd(p0, p1);
        let mn = _mm_min_pd(_mm256_castpd256_pd128(mn), _mm256_extractf128_pd::<1>(mn));
        _mm_cvtsd_f64(_mm_min_sd(mn, _mm_unpackhi_pd(mn, mn)))
    }
}

/// B's edges as lanes for the Gauss-map test: the normals c (face g1) and d (face g2) of each
/// edge's two faces and its arc w = d × c. Lanes past B's edge count hold stale values, which
/// [`gauss_row`] masks off.
#[derive(Clone, Copy)]
#[repr(C, align(32))]
struct EdgeLanes {
    c: [[f64; MAX_E]; 3],
    d: [[f64; MAX_E]; 3],
    w: [[f64; MAX_E]; 3],
}

impl Default for EdgeLanes {
    fn default() -> EdgeLanes {
        EdgeLanes { c: [[0.0; MAX_E]; 3], d: [[0.0; MAX_E]; 3], w: [[0.0; MAX_E]; 3] }
    }
}

impl EdgeLanes {
    #[inline(always)]
    fn fill(&mut self, b: &Posed) {
        for (j, &(g1, g2)) in b.edge_faces.iter().enumerate().take(MAX_E) {
            let (c, d) = (b.normals[g1 as usize], b.normals[g2 as usize]);
            let w = d.cross(&c);
            for k in 0..3 {
                (self.c[k][j], self.d[k][j], self.w[k][j]) = (c[k], d[k], w[k]);
            }
        }
    }
}

/// [`super::is_minkowski_face`] of one edge of A (face normals `an`, `bn`, arc `bxa` = bn × an)
/// against B's first `neb` edges: bit ib set where the arcs cross. Each product is the scalar
/// test's dot product (c·(b × a) as nalgebra computes it, negated), so the same bits.
#[inline(always)]
fn gauss_row<const WIDE: bool>(
    l: &EdgeLanes,
    neb: usize,
    an: &Vector3<f64>,
    bn: &Vector3<f64>,
    bxa: &Vector3<f64>,
) -> u32 {
    #[cfg(target_arch = "x86_64")]
    if WIDE {
        // SAFETY: as in `Soa8::project`.
        return unsafe { gauss_row_avx2(l, neb, an, bn, bxa) };
    }
    let mut bits = 0u32;
    for j in 0..neb.min(MAX_E) {
        let dot = |v: &[[f64; MAX_E]; 3], u: &Vector3<f64>| v[0][j] * u.x + v[1][j] * u.y + v[2][j] * u.z;
        let (cba, dba) = (-dot(&l.c, bxa), -dot(&l.d, bxa));
        let (adc, bdc) = (
            an.x * l.w[0][j] + an.y * l.w[1][j] + an.z * l.w[2][j],
            bn.x * l.w[0][j] + bn.y * l.w[1][j] + bn.z * l.w[2][j],
        );
        bits |= ((cba * dba <= 0.0 && adc * bdc <= 0.0 && cba * bdc >= 0.0) as u32) << j;
    }
    bits
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn gauss_row_avx2(l: &EdgeLanes, neb: usize, an: &Vector3<f64>, bn: &Vector3<f64>, bxa: &Vector3<f64>) -> u32 {
    use std::arch::x86_64::*;
    let set = |v: &Vector3<f64>| (_mm256_set1_pd(v.x), _mm256_set1_pd(v.y), _mm256_set1_pd(v.z));
    let (ua, va, wa) = (set(an), set(bn), set(bxa));
    let (neg0, zero) = (_mm256_set1_pd(-0.0), _mm256_setzero_pd());
    let mut bits = 0u32;
    let mut j = 0usize;
    while j < neb.min(MAX_E) {
        let ld = |v: &[[f64; MAX_E]; 3], k: usize| _mm256_loadu_pd(v[k].as_ptr().add(j));
        // x·u.x + y·u.y + z·u.z for lanes (x, y, z) of `v` and a broadcast vector u
        let dot = |v: &[[f64; MAX_E]; 3], u: (__m256d, __m256d, __m256d)| {
            _mm256_add_pd(
                _mm256_add_pd(_mm256_mul_pd(ld(v, 0), u.0), _mm256_mul_pd(ld(v, 1), u.1)),
                _mm256_mul_pd(ld(v, 2), u.2),
            )
        };
        let cba = _mm256_xor_pd(dot(&l.c, wa), neg0);
        let dba = _mm256_xor_pd(dot(&l.d, wa), neg0);
        let (adc, bdc) = (dot(&l.w, ua), dot(&l.w, va));
        let t1 = _mm256_cmp_pd::<_CMP_LE_OQ>(_mm256_mul_pd(cba, dba), zero);
        let t2 = _mm256_cmp_pd::<_CMP_LE_OQ>(_mm256_mul_pd(adc, bdc), zero);
        let t3 = _mm256_cmp_pd::<_CMP_GE_OQ>(_mm256_mul_pd(cba, bdc), zero);
        bits |= (_mm256_movemask_pd(_mm256_and_pd(_mm256_and_pd(t1, t2), t3)) as u32) << j;
        j += 4;
    }
    // the lanes past B's last edge
    bits & ((1u64 << neb.min(MAX_E)) - 1) as u32
}

impl Dist {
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
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked just above), the only requirement of the call.
        return Some(unsafe { contact_avx2(a, b, eps_m, hint, reference, tol_m, s) });
    }
    Some(contact_impl::<false>(a, b, eps_m, hint, reference, tol_m, s))
}

/// [`contact`] built without AVX2 whatever the CPU (tests: both builds give the same bits).
#[cfg(test)]
pub(super) fn contact_portable(
    a: &Posed,
    b: &Posed,
    eps_m: f64,
    hint: &mut u32,
    (reference, tol_m): (&Point3<f64>, f64),
    s: &mut Scratch,
) -> Option<(Penetration, OverlapVolume)> {
    contact_impl::<false>(a, b, eps_m, hint, reference, tol_m, s)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn contact_avx2(
    a: &Posed,
    b: &Posed,
    eps_m: f64,
    hint: &mut u32,
    reference: &Point3<f64>,
    tol_m: f64,
    s: &mut Scratch,
) -> Option<(Penetration, OverlapVolume)> {
    contact_impl::<true>(a, b, eps_m, hint, reference, tol_m, s)
}

/// The SAT, then the overlap of an overlapping pair (`WIDE`: the AVX2 build).
#[inline(always)]
fn contact_impl<const WIDE: bool>(
    a: &Posed,
    b: &Posed,
    eps_m: f64,
    hint: &mut u32,
    reference: &Point3<f64>,
    tol_m: f64,
    s: &mut Scratch,
) -> Option<(Penetration, OverlapVolume)> {
    let Scratch { p, q, small, .. } = s;
    let small = small.get_or_insert_with(Default::default);
    let pen = sat::<WIDE>(a, b, small, eps_m, hint)?;
    Some((pen, overlap::<WIDE>(a, b, small, reference, tol_m, p, q)))
}

/// [`super::penetration_cached`]'s general branch after its hint test, for two small blocks
/// (`None` when either does not fit).
#[inline]
pub(super) fn penetration(a: &Posed, b: &Posed, eps_m: f64, hint: &mut u32) -> Option<Option<Penetration>> {
    if !(fits(a) && fits(b)) {
        return None;
    }
    Some(super::with_scratch(|s| {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked just above), the only requirement of the call.
            return unsafe { sat_avx2(a, b, s.small.get_or_insert_with(Default::default), eps_m, hint) };
        }
        sat::<false>(a, b, s.small.get_or_insert_with(Default::default), eps_m, hint)
    }))
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn sat_avx2(a: &Posed, b: &Posed, t: &mut Tables, eps_m: f64, hint: &mut u32) -> Option<Penetration> {
    sat::<true>(a, b, t, eps_m, hint)
}

/// The general SAT (`penetration_general`) with the face axes from the distance tables, which
/// it fills (`ba`: B's vertices against A's planes, `ab`: A's against B's; complete only when
/// it returns a penetration), the Gauss-map test four edges of B at a time ([`gauss_row`]) and
/// the edge axes' projections from the vertices' lanes.
#[inline(always)]
fn sat<const WIDE: bool>(a: &Posed, b: &Posed, t: &mut Tables, eps_m: f64, hint: &mut u32) -> Option<Penetration> {
    let Tables { ab, ba, va, vb, arc_a, eb, .. } = t;
    let mut best = Penetration { depth: f64::INFINITY, normal: Vector3::zeros() };
    let mut best_k = 0u32;
    let (na, nb) = (a.normals.len(), b.normals.len());
    va.fill(a.verts);
    vb.fill(b.verts);
    // faces of A: push B along +n by d − min_B(n)
    for (k, (n, &d)) in a.normals.iter().zip(a.offsets).enumerate() {
        let pos = -vb.plane_row::<WIDE>(n, d, &mut ba.d[k & (MAX_F - 1)]);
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
        let neg = -va.plane_row::<WIDE>(n, d, &mut ab.d[k & (MAX_F - 1)]);
        if neg <= eps_m {
            *hint = (na + k) as u32;
            return None;
        }
        if neg < best.depth {
            best = Penetration { depth: neg, normal: -n };
            best_k = (na + k) as u32;
        }
    }
    // Gauss-map arcs (A's b × a of its edges' two faces; B's in the lanes)
    let neb = b.edge_dirs.len();
    for (w, &(f1, f2)) in arc_a.iter_mut().zip(a.edge_faces) {
        *w = a.normals[f2 as usize].cross(&a.normals[f1 as usize]);
    }
    eb.fill(b);
    // edge pairs spanning a Minkowski face: test along the unnormalised cross product c,
    // normalise only a new best
    for (ia, (ea, &(f1, f2))) in a.edge_dirs.iter().zip(a.edge_faces).enumerate() {
        let la = ea.norm_squared();
        let (an, bn) = (a.normals[f1 as usize], a.normals[f2 as usize]);
        let mut pass = gauss_row::<WIDE>(eb, neb, &an, &bn, &arc_a[ia & (MAX_E - 1)]);
        while pass != 0 {
            let ib = pass.trailing_zeros() as usize;
            pass &= pass - 1;
            let eb = &b.edge_dirs[ib];
            let c = ea.cross(eb);
            let n2 = c.norm_squared();
            if n2 <= 1e-12 * la * eb.norm_squared() {
                continue;
            }
            let k = (na + nb + ia * neb + ib) as u32;
            let (amin, amax) = va.project::<WIDE>(&c);
            let (bmin, bmax) = vb.project::<WIDE>(&c);
            if !edge_axis(&c, n2, amax - bmin, bmax - amin, eps_m, k, &mut best, &mut best_k, hint) {
                return None;
            }
        }
    }
    sat_result(best, best_k, eps_m, hint)
}

/// The general overlap (`overlap_general`) with the distances from the SAT's tables and each
/// face's outside and cut sets from the vertices' plane masks.
#[allow(clippy::too_many_arguments)]
fn overlap<const WIDE: bool>(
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
    let mut bb = Box4::new();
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
                let pts = clip_face_stack::<WIDE>(x, f, y, cut, d, poly, dist);
                if !pts.is_empty() {
                    bb.add::<WIDE>(pts);
                    fan_wide::<WIDE>(pts, &r, &mut vol, &mut mom);
                }
            } else {
                let inside = cut == 0;
                let skip = |k| !skip_coplanar && coplanar(k);
                let mut big = BoxAcc::new();
                clip_face_vec(x, f, y, inside, skip, p, q, &r, &mut vol, &mut mom, &mut big);
                if big.min.x <= big.max.x {
                    // the face's box corners give the same box as its points
                    bb.add::<false>(&[Point3::from(big.min), Point3::from(big.max)]);
                }
            }
        }
    }
    let centroid = if vol > 0.0 { bb.acc().clamp(r + mom / vol) } else { r };
    OverlapVolume { volume: vol.max(0.0), centroid }
}

/// [`super::fan`], in AVX2 lanes when `WIDE` (`tet::fan_avx2`: the same bits).
#[inline(always)]
fn fan_wide<const WIDE: bool>(p: &[Point3<f64>], r: &Point3<f64>, vol: &mut f64, mom: &mut Vector3<f64>) {
    #[cfg(target_arch = "x86_64")]
    if WIDE {
        // SAFETY: as in `Soa8::project`.
        unsafe { super::tet::fan_avx2(p, r, vol, mom) };
        return;
    }
    super::fan(p, r, vol, mom);
}
