//! Two tetrahedra: the separating-axis test and the overlap clipping of the parent module
//! specialised to 4 vertices, 4 triangular faces and 6 edges in fixed-size arrays (no bounds
//! checks, no heap polygons, no per-face loops over a variable plane count).
//!
//! The SAT uses the same arithmetic in the same order as the general path, so its results are
//! **bit-identical** to [`super::penetration_cached`]'s general branch (test
//! `tet_path_matches_general`); the overlap clipping differs from the general one
//! only in its fan apex (see [`overlap`]), to rounding. What changes is that the 32
//! vertex–plane distances are computed once per pair and shared by the SAT face axes and the
//! clipping, and that the Gauss-map tests of the 36 edge pairs read 48 precomputed normal–arc
//! products instead of computing 144 dot products.
//!
//! Why the shared table gives the same face-axis depth: the general test computes
//! d − min_j(n·v_j); rounding is monotone, so min_j fl(n·v_j − d) = fl(min_j(n·v_j) − d), and
//! fl(d − x) = −fl(x − d) exactly, hence the depth is −min_j of the table column.

use super::{edge_axis, project, sat_result, BoxAcc, OverlapVolume, Penetration, Posed};
use nalgebra::{Point3, Vector3};

/// A posed tetrahedron as fixed-size views of a [`Posed`].
#[derive(Clone, Copy)]
pub(super) struct TetRef<'a> {
    v: &'a [Point3<f64>; 4],
    n: &'a [Vector3<f64>; 4],
    d: &'a [f64; 4],
    f: &'a [[u32; 3]; 4],
    e: &'a [Vector3<f64>; 6],
    ef: &'a [(u32, u32); 6],
}

impl<'a> TetRef<'a> {
    #[inline(always)]
    fn of(p: &Posed<'a>) -> Option<TetRef<'a>> {
        Some(TetRef {
            v: p.verts.try_into().ok()?,
            n: p.normals.try_into().ok()?,
            d: p.offsets.try_into().ok()?,
            f: p.tris.try_into().ok()?,
            e: p.edge_dirs.try_into().ok()?,
            ef: p.edge_faces.try_into().ok()?,
        })
    }
}

/// Four values, one per vertex (or face) of a tetrahedron: loops over the four lanes vectorise
/// (two SSE2 or one AVX2 operation).
type L4 = [f64; 4];

/// Four points (or vectors) by coordinate.
#[derive(Clone, Copy)]
struct Soa {
    x: L4,
    y: L4,
    z: L4,
}

impl Soa {
    #[inline(always)]
    fn of(p: &[Vector3<f64>; 4]) -> Soa {
        let mut s = Soa { x: [0.0; 4], y: [0.0; 4], z: [0.0; 4] };
        for (l, q) in p.iter().enumerate() {
            (s.x[l], s.y[l], s.z[l]) = (q.x, q.y, q.z);
        }
        s
    }

    #[inline(always)]
    fn of_points(p: &[Point3<f64>; 4]) -> Soa {
        let mut s = Soa { x: [0.0; 4], y: [0.0; 4], z: [0.0; 4] };
        for (l, q) in p.iter().enumerate() {
            (s.x[l], s.y[l], s.z[l]) = (q.x, q.y, q.z);
        }
        s
    }

    /// `c·p_l` for the four lanes, as nalgebra's `dot` computes it ((x·x′ + y·y′) + z·z′), so
    /// every value has the bits of the scalar dot product.
    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // one lane index into three arrays
    fn dots(&self, c: &Vector3<f64>) -> L4 {
        let mut p = [0.0; 4];
        for l in 0..4 {
            p[l] = self.x[l] * c.x + self.y[l] * c.y + self.z[l] * c.z;
        }
        p
    }
}

/// The smaller of two numbers by one comparison (`f64::min` also handles NaN, at three
/// instructions instead of one: blend, compare unordered, min). The same value for any two
/// non-NaN numbers (for +0 and −0 either zero, which every use compares alike).
#[inline(always)]
fn lo(a: f64, b: f64) -> f64 {
    if a < b {
        a
    } else {
        b
    }
}

/// The larger of two numbers by one comparison (see [`lo`]).
#[inline(always)]
fn hi(a: f64, b: f64) -> f64 {
    if a > b {
        a
    } else {
        b
    }
}

/// (min, max) of four lanes: [`super::project`]'s values (min and max are exact, so their
/// order does not matter).
#[inline(always)]
fn min_max(p: &L4) -> (f64, f64) {
    (lo(lo(p[0], p[1]), lo(p[2], p[3])), hi(hi(p[0], p[1]), hi(p[2], p[3])))
}

/// The bounding box of the clipped polygons' points ([`BoxAcc`]) as four lanes (x, y, z and a
/// lane left unused), so that the AVX2 build adds a point by one masked load, one `vminpd` and one
/// `vmaxpd` (LLVM keeps [`BoxAcc`]'s six selects scalar: ≈ 18 instructions per point). `vminpd
/// a, b` is a < b ? a : b and `vmaxpd a, b` is a > b ? a : b, the comparisons of
/// [`BoxAcc::add`] ([`lo`]/[`hi`] of the point and the box); min and max are exact, hence the
/// same box.
pub(super) struct Box4 {
    min: L4,
    max: L4,
}

impl Box4 {
    #[inline(always)]
    pub(super) fn new() -> Box4 {
        Box4 { min: [f64::INFINITY; 4], max: [f64::NEG_INFINITY; 4] }
    }

    #[inline(always)]
    pub(super) fn add<const WIDE: bool>(&mut self, pts: &[Point3<f64>]) {
        #[cfg(target_arch = "x86_64")]
        if WIDE {
            // SAFETY: `WIDE` is set only by `contact_avx2`, which runs where the CPU has AVX2.
            unsafe { self.add_avx2(pts) };
            return;
        }
        for q in pts {
            for (l, &x) in q.coords.iter().enumerate() {
                self.min[l] = lo(x, self.min[l]);
                self.max[l] = hi(x, self.max[l]);
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn add_avx2(&mut self, pts: &[Point3<f64>]) {
        use std::arch::x86_64::*;
        let mask = _mm256_set_epi64x(0, -1, -1, -1);
        let (mut min, mut max) = (_mm256_loadu_pd(self.min.as_ptr()), _mm256_loadu_pd(self.max.as_ptr()));
        for q in pts {
            // x, y, z of the point (the fourth lane 0: never read back)
            let v = _mm256_maskload_pd(q.coords.as_ptr(), mask);
            min = _mm256_min_pd(v, min);
            max = _mm256_max_pd(v, max);
        }
        _mm256_storeu_pd(self.min.as_mut_ptr(), min);
        _mm256_storeu_pd(self.max.as_mut_ptr(), max);
    }

    #[inline(always)]
    pub(super) fn acc(&self) -> BoxAcc {
        let [x0, y0, z0, _] = self.min;
        let [x1, y1, z1, _] = self.max;
        BoxAcc { min: Vector3::new(x0, y0, z0), max: Vector3::new(x1, y1, z1) }
    }
}

/// A pair of tetrahedra with their vertex–plane distance tables.
pub(super) struct TetPair<'a> {
    a: TetRef<'a>,
    b: TetRef<'a>,
    /// The vertices of A and of B by coordinate.
    sa: Soa,
    sb: Soa,
    /// `ab[k][i]` = n_k·v_i − d_k: vertex i of A against face plane k of B (> 0 = outside).
    ab: [L4; 4],
    /// `ba[k][j]`: vertex j of B against face plane k of A.
    ba: [L4; 4],
}

/// The distances of the four points `x` to the four planes of `y`, one plane per row.
#[inline(always)]
fn table(x: &Soa, y: &TetRef) -> [L4; 4] {
    let mut t = [[0.0; 4]; 4];
    for (row, (n, d)) in t.iter_mut().zip(y.n.iter().zip(y.d)) {
        let p = x.dots(n);
        for l in 0..4 {
            row[l] = p[l] - d;
        }
    }
    t
}

impl<'a> TetPair<'a> {
    /// `None` unless both are tetrahedra with triangular faces.
    #[inline(always)]
    pub(super) fn new(a: &Posed<'a>, b: &Posed<'a>) -> Option<TetPair<'a>> {
        let (a, b) = (TetRef::of(a)?, TetRef::of(b)?);
        let (sa, sb) = (Soa::of_points(a.v), Soa::of_points(b.v));
        Some(TetPair { a, b, sa, sb, ab: table(&sa, &b), ba: table(&sb, &a) })
    }
}

/// The cached-axis test of [`super::penetration_cached`] for two tetrahedra (`None` for other
/// shapes): fixed-size projections, and an edge axis left unnormalised (overlaps compared
/// squared against eps²·|c|², as in [`sat`]) instead of divided by its length.
#[inline]
pub(super) fn hint_separates(a: &Posed, b: &Posed, eps_m: f64, hint: u32) -> Option<bool> {
    let (ta, tb) = (TetRef::of(a)?, TetRef::of(b)?);
    let k = hint as usize;
    let separated = |c: &Vector3<f64>, eps2: f64| {
        let (amin, amax) = project(ta.v, c);
        let (bmin, bmax) = project(tb.v, c);
        let (pos, neg) = (amax - bmin, bmax - amin);
        pos <= 0.0 || neg <= 0.0 || pos * pos <= eps2 || neg * neg <= eps2
    };
    Some(match k {
        0..4 => separated(&ta.n[k], eps_m * eps_m),
        4..8 => separated(&tb.n[k - 4], eps_m * eps_m),
        8..44 => {
            let (ea, eb) = (&ta.e[(k - 8) / 6], &tb.e[(k - 8) % 6]);
            let c = ea.cross(eb);
            let n2 = c.norm_squared();
            n2 > 1e-12 * ea.norm_squared() * eb.norm_squared() && separated(&c, eps_m * eps_m * n2)
        }
        _ => false,
    })
}

/// `SPREAD6[m]`: bit `i` of the six-bit mask `m` moved to bit 6·i (edge ia of A → pair 6·ia).
const SPREAD6: [u64; 64] = {
    let mut t = [0u64; 64];
    let mut m = 0;
    while m < 64 {
        let mut i = 0;
        while i < 6 {
            t[m] |= ((m as u64 >> i) & 1) << (6 * i);
            i += 1;
        }
        m += 1;
    }
    t
};

/// The Gauss-map test of all 36 edge pairs ([`super::is_minkowski_face`] with a = n_A,f1,
/// b = n_A,f2 of A's edge ia and c = n_B,g1, d = n_B,g2 of B's edge ib): bit 6·ia + ib set
/// where the arcs cross. With cba = −n_B,g1·arc_A,ia, dba = −n_B,g2·arc_A,ia, adc =
/// n_A,f1·arc_B,ib and bdc = n_A,f2·arc_B,ib the test is cba·dba ≤ 0, adc·bdc ≤ 0 and
/// cba·bdc ≥ 0; negation commutes with rounding, so these are the products of the unnegated
/// values compared with ≤ 0 (what [`gauss_pass_avx2`] computes four lanes at a time).
#[inline(always)]
#[allow(clippy::needless_range_loop)] // one index into several tables
fn gauss_pass(a: &TetRef, b: &TetRef, arc_a: &[Vector3<f64>; 6], arc_b: &[Vector3<f64>; 6]) -> u64 {
    // nb_arc_a[ia][g] = n_B,g · arc_A,ia ; na_arc_b[ib][f] = n_A,f · arc_B,ib
    let (sna, snb) = (Soa::of(a.n), Soa::of(b.n));
    let mut nb_arc_a = [[0.0; 4]; 6];
    let mut na_arc_b = [[0.0; 4]; 6];
    for j in 0..6 {
        nb_arc_a[j] = snb.dots(&arc_a[j]);
        na_arc_b[j] = sna.dots(&arc_b[j]);
    }
    let mut pass = 0u64;
    for ia in 0..6 {
        let (f1, f2) = a.ef[ia];
        let (f1, f2) = (f1 as usize & 3, f2 as usize & 3);
        for ib in 0..6 {
            let (g1, g2) = b.ef[ib];
            let (g1, g2) = (g1 as usize & 3, g2 as usize & 3);
            let (c, d) = (nb_arc_a[ia][g1], nb_arc_a[ia][g2]);
            let (adc, bdc) = (na_arc_b[ib][f1], na_arc_b[ib][f2]);
            if c * d <= 0.0 && adc * bdc <= 0.0 && c * bdc <= 0.0 {
                pass |= 1 << (6 * ia + ib);
            }
        }
    }
    pass
}

/// [`gauss_pass`] with AVX2 intrinsics: the six edges of A in lanes (two registers of four, the
/// last two lanes zero and masked off), the same products (each dot product as nalgebra's,
/// (x·x′ + y·y′) + z·z′) and the same ordered comparisons, hence the same bits.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn gauss_pass_avx2(a: &TetRef, b: &TetRef, arc_b: &[Vector3<f64>; 6]) -> u64 {
    use std::arch::x86_64::*;
    // x, y and z of six vectors as two registers each
    type Lanes = [[__m256d; 2]; 3];
    #[inline(always)]
    unsafe fn lanes(v: [&Vector3<f64>; 6]) -> Lanes {
        let half =
            |c: usize| [_mm256_set_pd(v[3][c], v[2][c], v[1][c], v[0][c]), _mm256_set_pd(0.0, 0.0, v[5][c], v[4][c])];
        [half(0), half(1), half(2)]
    }
    #[inline(always)]
    unsafe fn dots(s: &Lanes, c: &Vector3<f64>) -> [__m256d; 2] {
        let (x, y, z) = (_mm256_set1_pd(c.x), _mm256_set1_pd(c.y), _mm256_set1_pd(c.z));
        let one = |h: usize| {
            _mm256_add_pd(
                _mm256_add_pd(_mm256_mul_pd(s[0][h], x), _mm256_mul_pd(s[1][h], y)),
                _mm256_mul_pd(s[2][h], z),
            )
        };
        [one(0), one(1)]
    }
    let f1s = lanes(std::array::from_fn(|ia| &a.n[a.ef[ia].0 as usize & 3]));
    let f2s = lanes(std::array::from_fn(|ia| &a.n[a.ef[ia].1 as usize & 3]));
    // arc_A,ia = n_f2 × n_f1 in lanes, nalgebra's cross product term for term
    let cross = |u: usize, v: usize, h: usize| {
        _mm256_sub_pd(_mm256_mul_pd(f2s[u][h], f1s[v][h]), _mm256_mul_pd(f2s[v][h], f1s[u][h]))
    };
    let arcs: Lanes =
        [[cross(1, 2, 0), cross(1, 2, 1)], [cross(2, 0, 0), cross(2, 0, 1)], [cross(0, 1, 0), cross(0, 1, 1)]];
    // nb_arc_a[g] = n_B,g · arc_A,ia over ia
    let nb_arc_a = [dots(&arcs, &b.n[0]), dots(&arcs, &b.n[1]), dots(&arcs, &b.n[2]), dots(&arcs, &b.n[3])];
    let zero = _mm256_setzero_pd();
    let mut pass = 0u64;
    for (ib, (&(g1, g2), arc)) in b.ef.iter().zip(arc_b).enumerate() {
        let (c, d) = (&nb_arc_a[g1 as usize & 3], &nb_arc_a[g2 as usize & 3]);
        let adc = dots(&f1s, arc);
        let bdc = dots(&f2s, arc);
        let mut m = 0usize;
        for h in 0..2 {
            let le = |x: __m256d, y: __m256d| _mm256_cmp_pd::<_CMP_LE_OQ>(_mm256_mul_pd(x, y), zero);
            let ok = _mm256_and_pd(_mm256_and_pd(le(c[h], d[h]), le(adc[h], bdc[h])), le(c[h], bdc[h]));
            m |= (_mm256_movemask_pd(ok) as usize) << (4 * h);
        }
        pass |= SPREAD6[m & 63] << ib;
    }
    pass
}

/// The separating-axis test of [`super::penetration_cached`] after its hint test, for two
/// tetrahedra (same axes in the same order, same early exits and hint updates).
#[allow(clippy::needless_range_loop)] // one index into several tables
#[inline(always)]
pub(super) fn sat<const WIDE: bool>(p: &TetPair, eps_m: f64, hint: &mut u32) -> Option<Penetration> {
    let (a, b) = (&p.a, &p.b);
    let mut best = Penetration { depth: f64::INFINITY, normal: Vector3::zeros() };
    let mut best_k = 0u32;
    // faces of A: push B along +n by d − min_B(n)
    for k in 0..4 {
        let m = min_max(&p.ba[k]).0;
        let pos = -m;
        if pos <= eps_m {
            *hint = k as u32;
            return None;
        }
        if pos < best.depth {
            best = Penetration { depth: pos, normal: a.n[k] };
            best_k = k as u32;
        }
    }
    // faces of B: push B along −n by d − min_A(n)
    for k in 0..4 {
        let m = min_max(&p.ab[k]).0;
        let neg = -m;
        if neg <= eps_m {
            *hint = (4 + k) as u32;
            return None;
        }
        if neg < best.depth {
            best = Penetration { depth: neg, normal: -b.n[k] };
            best_k = (4 + k) as u32;
        }
    }
    // Gauss-map arcs of both tetrahedra's edges, and every face normal against every arc of
    // the other block (the four products each edge-pair test needs)
    let arc = |t: &TetRef, j: usize| {
        let (f1, f2) = t.ef[j];
        t.n[f2 as usize & 3].cross(&t.n[f1 as usize & 3])
    };
    let mut arc_a = [Vector3::zeros(); 6];
    let mut arc_b = [Vector3::zeros(); 6];
    for j in 0..6 {
        arc_a[j] = arc(a, j);
        arc_b[j] = arc(b, j);
    }
    // bit 6·ia + ib: edge ia of A and edge ib of B span a face of the Minkowski difference
    #[cfg(target_arch = "x86_64")]
    // SAFETY: `WIDE` is set only by `contact_avx2`, which runs where the CPU has AVX2.
    let mut pass = if WIDE { unsafe { gauss_pass_avx2(a, b, &arc_b) } } else { gauss_pass(a, b, &arc_a, &arc_b) };
    #[cfg(not(target_arch = "x86_64"))]
    let mut pass = gauss_pass(a, b, &arc_a, &arc_b);
    while pass != 0 {
        let e = pass.trailing_zeros() as usize;
        pass &= pass - 1;
        let ia = ((e as u32 * 43) >> 8) as usize % 6; // e / 6 for e < 36
        let ib = e - 6 * ia;
        let (ea, eb) = (&a.e[ia], &b.e[ib]);
        let c = ea.cross(eb);
        let n2 = c.norm_squared();
        if n2 <= 1e-12 * ea.norm_squared() * eb.norm_squared() {
            continue;
        }
        let k = (8 + e) as u32;
        let (amin, amax) = min_max(&p.sa.dots(&c));
        let (bmin, bmax) = min_max(&p.sb.dots(&c));
        let (pos, neg) = (amax - bmin, bmax - amin);
        if !edge_axis(&c, n2, pos, neg, eps_m, k, &mut best, &mut best_k, hint) {
            return None;
        }
    }
    sat_result(best, best_k, eps_m, hint)
}

/// Largest polygon: a triangle clipped by four planes (one more vertex per cut at most).
const CAP: usize = 8;

/// [`clip_len`] for the tetrahedron path's polygons, with the common lengths unrolled.
#[inline(always)]
fn clip8<const WIDE: bool>(
    src: &[Point3<f64>; CAP],
    dist: &[f64; CAP],
    len: usize,
    dst: &mut [Point3<f64>; CAP],
) -> usize {
    // the common lengths unrolled (the same loop with a constant bound)
    match len {
        3 => clip_len::<CAP, WIDE>(src, dist, 3, dst),
        4 => clip_len::<CAP, WIDE>(src, dist, 4, dst),
        5 => clip_len::<CAP, WIDE>(src, dist, 5, dst),
        _ => clip_len::<CAP, WIDE>(src, dist, len, dst),
    }
}

/// Sutherland–Hodgman on fixed-size polygons (capacity `N`, a power of two, at least the
/// clipped polygon's length): clip `src[..len]` (signed distances `dist`) by dist ≤ 0 into `dst`
/// and return the new length; the edges are taken from the closing one on, so the cyclic polygon
/// is the heap path's ([`super::clip`]) point for point. Used by this module's clipping and by
/// the parent's stack polygons. `WIDE` (set only under an AVX2 entry point) runs
/// [`clip_len_avx2`]: the same bits.
#[inline(always)]
pub(super) fn clip_len<const N: usize, const WIDE: bool>(
    src: &[Point3<f64>; N],
    dist: &[f64; N],
    len: usize,
    dst: &mut [Point3<f64>; N],
) -> usize {
    let len = len.min(N);
    if len == 0 {
        return 0;
    }
    #[cfg(target_arch = "x86_64")]
    if WIDE {
        // SAFETY: `WIDE` is set only by the AVX2 entry points (`contact_avx2` here,
        // `small::contact_avx2`), which run where the CPU has AVX2.
        return unsafe { clip_len_avx2(src, dist, len, dst) };
    }
    let (mut pp, mut pd) = (src[len - 1], dist[len - 1]);
    let mut m = 0usize;
    for (p, &d) in src[..len].iter().zip(&dist[..len]) {
        if (pd < 0.0 && d > 0.0) || (pd > 0.0 && d < 0.0) {
            let t = pd / (pd - d);
            dst[m & (N - 1)] = pp + (p - pp) * t;
            m += 1;
        }
        if d <= 0.0 {
            dst[m & (N - 1)] = *p;
            m += 1;
        }
        pp = *p;
        pd = d;
    }
    m.min(N)
}

/// [`clip_len`] (for 1 ≤ `len` ≤ `N`, a power of two) with each point as the x, y, z lanes of one register:
/// a point is read by one masked load and written by one masked store (three lanes, never past
/// the point), and the crossing point pp + (p − pp)·t is three four-lane operations, lane by
/// lane the scalar ones (same bits).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
pub(super) unsafe fn clip_len_avx2<const N: usize>(
    src: &[Point3<f64>; N],
    dist: &[f64; N],
    len: usize,
    dst: &mut [Point3<f64>; N],
) -> usize {
    use std::arch::x86_64::*;
    let mask = _mm256_set_epi64x(0, -1, -1, -1);
    let (mut pp, mut pd) = (_mm256_maskload_pd(src[len - 1].coords.as_ptr(), mask), dist[len - 1]);
    let mut m = 0usize;
    for (p, &d) in src[..len].iter().zip(&dist[..len]) {
        let pv = _mm256_maskload_pd(p.coords.as_ptr(), mask);
        if (pd < 0.0 && d > 0.0) || (pd > 0.0 && d < 0.0) {
            let t = pd / (pd - d);
            let x = _mm256_add_pd(pp, _mm256_mul_pd(_mm256_sub_pd(pv, pp), _mm256_set1_pd(t)));
            _mm256_maskstore_pd(dst[m & (N - 1)].coords.as_mut_ptr(), mask, x);
            m += 1;
        }
        if d <= 0.0 {
            _mm256_maskstore_pd(dst[m & (N - 1)].coords.as_mut_ptr(), mask, pv);
            m += 1;
        }
        pp = pv;
        pd = d;
    }
    m.min(N)
}

/// [`super::fan`] with each point's offset from `r` computed once (it is the `c` of one
/// triangle and the `b` of the next): the same values, so the same bits. The AVX2 build does the
/// vector arithmetic in lanes ([`fan_avx2`]).
#[inline(always)]
fn fan_tet<const WIDE: bool>(p: &[Point3<f64>], r: &Point3<f64>, vol: &mut f64, mom: &mut Vector3<f64>) {
    if p.len() < 3 {
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if WIDE {
        // SAFETY: `WIDE` is set only by `contact_avx2`, which runs where the CPU has AVX2.
        unsafe { fan_avx2(p, r, vol, mom) };
        return;
    }
    let a = p[0] - r;
    let mut b = p[1] - r;
    for q in &p[2..] {
        let c = q - r;
        let v = a.dot(&b.cross(&c)) / 6.0;
        *vol += v;
        *mom += (a + b + c) * (v / 4.0);
        b = c;
    }
}

/// [`fan_tet`] with the points as x, y, z lanes of one register (the fourth lane 0): the
/// offsets, the cross product b × c (nalgebra's terms, b_y·c_z − b_z·c_y and so on, with the
/// lanes rotated by permutes), the products of the triple product and (a + b) + c and its
/// weighting are one operation each; the triple product's sum is nalgebra's (a_x·k_x + a_y·k_y) +
/// a_z·k_z on the extracted lanes, and `vol` and `mom` are accumulated in the same order. Each
/// lane is the scalar operation, so the bits are [`fan_tet`]'s.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
pub(super) unsafe fn fan_avx2(p: &[Point3<f64>], r: &Point3<f64>, vol: &mut f64, mom: &mut Vector3<f64>) {
    use std::arch::x86_64::*;
    let mask = _mm256_set_epi64x(0, -1, -1, -1);
    let load = |q: &Point3<f64>| _mm256_maskload_pd(q.coords.as_ptr(), mask);
    // lanes (y, z, x) and (z, x, y)
    let yzx = |v: __m256d| _mm256_permute4x64_pd::<0b11_00_10_01>(v);
    let zxy = |v: __m256d| _mm256_permute4x64_pd::<0b11_01_00_10>(v);
    let rr = load(r);
    let a = _mm256_sub_pd(load(&p[0]), rr);
    let mut b = _mm256_sub_pd(load(&p[1]), rr);
    let mut m = _mm256_maskload_pd(mom.as_ptr(), mask);
    let mut vs = *vol;
    for q in &p[2..] {
        let c = _mm256_sub_pd(load(q), rr);
        let k = _mm256_sub_pd(_mm256_mul_pd(yzx(b), zxy(c)), _mm256_mul_pd(zxy(b), yzx(c)));
        let ak = _mm256_mul_pd(a, k);
        let xy = _mm256_castpd256_pd128(ak);
        let z = _mm256_extractf128_pd::<1>(ak);
        let t = _mm_add_sd(_mm_add_sd(xy, _mm_unpackhi_pd(xy, xy)), z);
        let v = _mm_cvtsd_f64(t) / 6.0;
        vs += v;
        let w = _mm256_add_pd(_mm256_add_pd(a, b), c);
        m = _mm256_add_pd(m, _mm256_mul_pd(w, _mm256_set1_pd(v / 4.0)));
        b = c;
    }
    *vol = vs;
    _mm256_maskstore_pd(mom.as_mut_ptr(), mask, m);
}

/// Clip every face of `x` by the planes of `y` (`t` = x's vertices against y's planes) and add
/// the fans of the pieces; the general loop of [`super::overlap_volume`] for tetrahedra. Faces in
/// `skip_faces` are left out; `ignore[f]` are the planes of y that do not cut face f (coplanar
/// with it and oriented like it).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn clip_faces<const WIDE: bool>(
    x: &TetRef,
    y: &TetRef,
    t: &[L4; 4],
    ignore: &[u32; 4],
    skip_faces: u32,
    r: &Point3<f64>,
    vol: &mut f64,
    mom: &mut Vector3<f64>,
    bb: &mut Box4,
    poly: &mut [[Point3<f64>; CAP]; 2],
) {
    // planes each vertex lies outside of
    let mut out = [0u32; 4];
    for (k, col) in t.iter().enumerate() {
        for (o, &dk) in out.iter_mut().zip(col) {
            *o |= ((dk > 0.0) as u32) << k;
        }
    }
    let mut dist = [0.0f64; CAP];
    'faces: for (fi, f) in x.f.iter().enumerate() {
        let (i0, i1, i2) = (f[0] as usize & 3, f[1] as usize & 3, f[2] as usize & 3);
        let keep = !ignore[fi];
        if out[i0] & out[i1] & out[i2] & keep != 0 || skip_faces & (1 << fi) != 0 {
            // all three vertices outside one plane of y, or a face through the fan apex
            continue;
        }
        let mut cut = (out[i0] | out[i1] | out[i2]) & keep;
        let [p0, p1] = &mut *poly;
        let (mut src, mut dst) = (p0, p1);
        src[0] = x.v[i0];
        src[1] = x.v[i1];
        src[2] = x.v[i2];
        let mut len = 3usize;
        if cut != 0 {
            // the first cut: a triangle, with its distances from the table
            let k = cut.trailing_zeros() as usize & 3;
            cut &= cut - 1;
            dist[0] = t[k][i0];
            dist[1] = t[k][i1];
            dist[2] = t[k][i2];
            len = clip_len::<CAP, WIDE>(src, &dist, 3, dst);
            std::mem::swap(&mut src, &mut dst);
            if len < 3 {
                continue 'faces;
            }
        }
        while cut != 0 {
            let k = cut.trailing_zeros() as usize & 3;
            cut &= cut - 1;
            let (n, d) = (y.n[k], y.d[k]);
            let mut dists = |len: usize| {
                for (w, q) in dist.iter_mut().zip(src.iter()).take(len) {
                    *w = n.dot(&q.coords) - d;
                }
            };
            // the common lengths unrolled (the same loop with a constant bound)
            match len {
                3 => dists(3),
                4 => dists(4),
                5 => dists(5),
                _ => dists(len),
            }
            len = clip8::<WIDE>(src, &dist, len, dst);
            std::mem::swap(&mut src, &mut dst);
            if len < 3 {
                continue 'faces;
            }
        }
        let pts = &src[..len];
        bb.add::<WIDE>(pts);
        fan_tet::<WIDE>(pts, r, vol, mom);
    }
}

/// [`super::overlap_volume`] for two tetrahedra, with the fan apex at a vertex of one of them.
///
/// The fan of a face polygon to an apex on the face's own plane has zero volume and moment, so
/// with the apex at a vertex of A the three faces of A through it need not be clipped at all
/// (3 of the 8 polygons; the divergence theorem with the apex as origin). The vertex chosen is
/// the one of either block least outside the other (largest distance to a plane of the other
/// block smallest): the nearest to the overlap of the eight, for vertex and edge contacts a
/// vertex of the overlap itself, so the cone volumes are no larger than with the general
/// path's reference (the midpoint of the centroids, ~R away) and the cancellation no worse.
/// Agrees with the general path to rounding (test `tet_path_matches_general`).
#[inline(always)]
pub(super) fn overlap<const WIDE: bool>(p: &TetPair, tol_m: f64) -> OverlapVolume {
    // each vertex's largest distance to a plane of the other block (four lanes at a time)
    let outside = |t: &[L4; 4]| {
        let mut o = [0.0; 4];
        for l in 0..4 {
            o[l] = hi(hi(t[0][l], t[1][l]), hi(t[2][l], t[3][l]));
        }
        o
    };
    let (out_a, out_b) = (outside(&p.ab), outside(&p.ba));
    let (mut w, mut apex, mut of_b) = (f64::INFINITY, 0usize, false);
    for (i, &o) in out_a.iter().enumerate() {
        if o < w {
            (w, apex, of_b) = (o, i, false);
        }
    }
    for (j, &o) in out_b.iter().enumerate() {
        if o < w {
            (w, apex, of_b) = (o, j, true);
        }
    }
    let t = if of_b { &p.b } else { &p.a };
    let r = t.v[apex];
    let through = t.f.iter().enumerate().fold(0u32, |m, (fi, f)| m | ((f.contains(&(apex as u32)) as u32) << fi));
    let (skip_a, skip_b) = if of_b { (0, through) } else { (through, 0) };
    let mut vol = 0.0;
    let mut mom = Vector3::zeros();
    let mut bb = Box4::new();
    if w <= 0.0 {
        // the apex is a vertex of the overlap that only the skipped polygons hold
        bb.add::<WIDE>(&[r]);
    }
    // coplanar[f] = the faces of B in the plane of A's face f and oriented like it: B's copy
    // is left out, and A's copy is not clipped by that plane (as in the general path)
    let mut coplanar = [0u32; 4];
    let mut b_covered = 0u32;
    for (c, (nf, df)) in coplanar.iter_mut().zip(p.a.n.iter().zip(p.a.d)) {
        for (k, (n, d)) in p.b.n.iter().zip(p.b.d).enumerate() {
            if (df - d).abs() <= tol_m && nf.dot(n) > 1.0 - 1e-9 {
                *c |= 1 << k;
            }
        }
        b_covered |= *c;
    }
    let mut poly = [[Point3::origin(); CAP]; 2];
    clip_faces::<WIDE>(&p.a, &p.b, &p.ab, &coplanar, skip_a, &r, &mut vol, &mut mom, &mut bb, &mut poly);
    clip_faces::<WIDE>(&p.b, &p.a, &p.ba, &[0; 4], skip_b | b_covered, &r, &mut vol, &mut mom, &mut bb, &mut poly);
    let centroid = if vol > 0.0 { bb.acc().clamp(r + mom / vol) } else { r };
    OverlapVolume { volume: vol.max(0.0), centroid }
}

/// [`super::contact_geometry`] for two tetrahedra (`None` for other shapes): the SAT, then the
/// overlap of an overlapping pair. Built for AVX2 where the CPU has it (four lanes for the
/// tables, the Gauss-map products and the interpolation); no fused multiply-add and no
/// reordering, so both builds give the same bits (test `tet_contact_avx2_matches_portable`).
#[inline]
pub(super) fn contact(
    a: &Posed,
    b: &Posed,
    eps_m: f64,
    hint: &mut u32,
    tol_m: f64,
) -> Option<Option<(Penetration, OverlapVolume)>> {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked just above), the only requirement of the call.
        return unsafe { contact_avx2(a, b, eps_m, hint, tol_m) };
    }
    contact_impl::<false>(a, b, eps_m, hint, tol_m)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub(super) unsafe fn contact_avx2(
    a: &Posed,
    b: &Posed,
    eps_m: f64,
    hint: &mut u32,
    tol_m: f64,
) -> Option<Option<(Penetration, OverlapVolume)>> {
    contact_impl::<true>(a, b, eps_m, hint, tol_m)
}

#[inline(always)]
pub(super) fn contact_impl<const WIDE: bool>(
    a: &Posed,
    b: &Posed,
    eps_m: f64,
    hint: &mut u32,
    tol_m: f64,
) -> Option<Option<(Penetration, OverlapVolume)>> {
    let p = TetPair::new(a, b)?;
    Some(sat::<WIDE>(&p, eps_m, hint).map(|pen| (pen, overlap::<WIDE>(&p, tol_m))))
}

/// The SAT of [`super::penetration_cached`] after its hint test, for two tetrahedra (`None` for
/// other shapes), built for AVX2 where the CPU has it as [`contact`] is (the same bits).
#[inline]
pub(super) fn penetration(a: &Posed, b: &Posed, eps_m: f64, hint: &mut u32) -> Option<Option<Penetration>> {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked just above), the only requirement of the call.
        return unsafe { penetration_avx2(a, b, eps_m, hint) };
    }
    penetration_impl::<false>(a, b, eps_m, hint)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub(super) unsafe fn penetration_avx2(a: &Posed, b: &Posed, eps_m: f64, hint: &mut u32) -> Option<Option<Penetration>> {
    penetration_impl::<true>(a, b, eps_m, hint)
}

#[inline(always)]
pub(super) fn penetration_impl<const WIDE: bool>(
    a: &Posed,
    b: &Posed,
    eps_m: f64,
    hint: &mut u32,
) -> Option<Option<Penetration>> {
    let p = TetPair::new(a, b)?;
    Some(sat::<WIDE>(&p, eps_m, hint))
}
