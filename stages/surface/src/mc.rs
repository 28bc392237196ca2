//! Marching cubes (Lorensen & Cline 1987) with a topologically consistent case table.
//!
//! The case table is not the classic hand-written one (whose ambiguous cases leave holes);
//! it is generated at first use from two rules, so the surface is a closed, consistently
//! oriented 2-manifold by construction:
//!
//! 1. **Faces.** On each cube face the contour segments are decided from the four corner
//!    values of that face alone. An ambiguous face (inside corners on one diagonal) is
//!    resolved by the asymptotic decider (Nielson & Hamann 1991): the inside corners are
//!    joined through the face iff the bilinear saddle value exceeds the iso-value, i.e.
//!    iff `a·c > b·d` with `a, c` the inside and `b, d` the outside values minus the
//!    iso-value. Both cubes sharing a face compute the same two products from the same
//!    numbers, so they always agree (ties separate the inside corners).
//! 2. **Interior.** The face segments of one cube chain into closed loops (every edge vertex
//!    lies on exactly two faces). Each loop is capped by one disc: a triangle fan when no
//!    two non-consecutive loop vertices share a face (so no fan diagonal can be repeated by
//!    the neighbouring cube), otherwise a fan around an extra vertex at the loop centroid.
//!    Interior tunnels of the trilinear interpolant are therefore never made.
//!
//! Every mesh edge is then either a face segment (used by exactly one triangle in each of
//! the two cubes sharing the face) or internal to one cube's disc (two triangles), and the
//! loops around each edge vertex chain into one cycle: a closed 2-manifold. Vertices are
//! indexed by the grid edge they lie on, so they are welded exactly.

use crate::trimesh::fan_v6_a2;
use crate::TriMesh;
use ndarray::ArrayView3;
use std::sync::OnceLock;

/// Cube corner `i` sits at offset (x, y, z) = (i & 1, (i >> 1) & 1, (i >> 2) & 1).
const fn corner_offset(i: usize) -> [usize; 3] {
    [i & 1, (i >> 1) & 1, (i >> 2) & 1]
}

/// The 12 cube edges as (corner a, corner b), b = a + axis bit: 0-3 along x, 4-7 along y, 8-11 along z.
pub(crate) const EDGES: [(usize, usize); 12] =
    [(0, 1), (2, 3), (4, 5), (6, 7), (0, 2), (1, 3), (4, 6), (5, 7), (0, 4), (1, 5), (2, 6), (3, 7)];

/// Index in [`EDGES`] of the edge joining corners `a` and `b` (which differ in one bit):
/// four edges per axis, numbered by the lower corner's two other bits, lowest first.
fn edge_of(a: usize, b: usize) -> usize {
    let (a, d) = (a.min(b), a ^ b);
    debug_assert!(d.is_power_of_two() && d < 8, "corners {a}, {b} share no edge");
    let axis = d.trailing_zeros() as usize;
    let (o0, o1) = [(1, 2), (0, 2), (0, 1)][axis];
    let e = 4 * axis + (a >> o0 & 1) + 2 * (a >> o1 & 1);
    debug_assert_eq!(EDGES[e], (a, a | d));
    e
}

/// The six faces, each as its four corners counter-clockwise seen from outside the cube.
fn faces() -> [[usize; 4]; 6] {
    let mut out = [[0; 4]; 6];
    for k in 0..3 {
        // (u, v, k) right-handed: k = x -> (y, z), k = y -> (z, x), k = z -> (x, y).
        let (u, v) = ((k + 1) % 3, (k + 2) % 3);
        for side in 0..2 {
            let uv = [(0, 0), (1, 0), (1, 1), (0, 1)];
            let mut c = [0usize; 4];
            for (j, &(du, dv)) in uv.iter().enumerate() {
                c[j] = (du << u) | (dv << v) | (side << k);
            }
            if side == 0 {
                c.reverse();
            }
            out[2 * k + side] = c;
        }
    }
    out
}

/// One loop of a case: the cube edges it visits in order (outward by the right-hand rule),
/// and whether it is capped around a centroid vertex.
#[derive(Debug, Clone)]
pub(crate) struct Loop {
    pub edges: Vec<u8>,
    pub centre: bool,
}

/// An ambiguous face: (face index, inside diagonal corners, outside diagonal corners).
pub(crate) type AmbiguousFace = (u8, [u8; 2], [u8; 2]);

/// `loops` and `ambiguous` are the readable form (checked by the tests); the contour loop
/// reads their fixed-size copies.
#[cfg_attr(not(test), allow(dead_code))]
pub(crate) struct Table {
    /// Indexed by `case * 64 + face_join_bits` (bits of non-ambiguous faces are zero).
    pub loops: Vec<Vec<Loop>>,
    /// For each case, the ambiguous faces as (face index, inside diagonal corner pair,
    /// outside diagonal corner pair).
    pub ambiguous: Vec<Vec<AmbiguousFace>>,
    /// `loops` in fixed-size records, as the contour loop reads them.
    flat: Vec<FlatCase>,
    /// `flat[case * 64]` (no face joined) of each case with `na` set: the record of most
    /// cubes, in a table small enough to stay cached.
    flat0: Vec<FlatCase>,
    /// `ambiguous` in fixed-size records.
    flat_ambiguous: Vec<([AmbiguousFace; 6], u8)>,
    /// Per case: how far each of the row walk's eight edge counters moves past the cube
    /// (1 where the counter's edge, [`COUNTER_EDGE`], is crossed).
    advance: Vec<[u32; 8]>,
}

/// The row walk's edge counters (see [`contour_rows`]): cube edge `e` has its vertex id at
/// counter `EDGE_COUNTER[e]`, plus one for the upper edge of a pair (5, 7, 9, 11) where the
/// pair's lower edge (4, 6, 8, 10) is crossed too.
const EDGE_COUNTER: [u8; 12] = [0, 1, 2, 3, 4, 4, 5, 5, 6, 6, 7, 7];
/// The edge each counter moves past: x-edges 0-3 of the four corner rows, and the lower
/// (x) edge of each y- and z-edge pair.
const COUNTER_EDGE: [usize; 8] = [0, 1, 2, 3, 4, 6, 8, 10];

/// Whether cube edge `e` is crossed in `case`.
fn crossed(case: usize, e: usize) -> bool {
    (case >> EDGES[e].0 & 1) != (case >> EDGES[e].1 & 1)
}

/// One entry of [`Table::loops`] without pointers: `n` loops, loop `i` has `lens[i]` edges
/// (consecutive in `edges`) and is capped around a centroid iff bit `i` of `centre` is set;
/// `na` is the case's number of ambiguous faces (set in [`Table::flat0`] only). `codes[k]`
/// locates the vertex of `edges[k]` in the row walk: counter `codes[k] & 7`, plus
/// `codes[k] >> 3`.
#[derive(Debug, Clone, Copy, Default)]
struct FlatCase {
    n: u8,
    na: u8,
    lens: [u8; 4],
    centre: u8,
    edges: [u8; 12],
    codes: [u8; 12],
}

fn flatten(loops: &[Loop], case: usize) -> FlatCase {
    let mut f = FlatCase { n: loops.len() as u8, ..FlatCase::default() };
    assert!(loops.len() <= 4, "a cube has at most four contour loops");
    let mut k = 0;
    for (i, l) in loops.iter().enumerate() {
        f.lens[i] = l.edges.len() as u8;
        f.centre |= u8::from(l.centre) << i;
        f.edges[k..k + l.edges.len()].copy_from_slice(&l.edges);
        for (c, &e) in f.codes[k..k + l.edges.len()].iter_mut().zip(&l.edges) {
            let e = e as usize;
            let above = e >= 4 && e % 2 == 1 && crossed(case, e - 1);
            *c = EDGE_COUNTER[e] | u8::from(above) << 3;
        }
        k += l.edges.len();
    }
    f
}

/// The two faces each cube edge lies on.
fn edge_faces(fs: &[[usize; 4]; 6]) -> [[usize; 2]; 12] {
    let mut edge_faces = [[0usize; 2]; 12];
    let mut cnt = [0usize; 12];
    for (fi, f) in fs.iter().enumerate() {
        for j in 0..4 {
            let e = edge_of(f[j], f[(j + 1) % 4]);
            edge_faces[e][cnt[e]] = fi;
            cnt[e] += 1;
        }
    }
    edge_faces
}

fn build_case(case: usize, join: u8, fs: &[[usize; 4]; 6], edge_faces: &[[usize; 2]; 12]) -> Vec<Loop> {
    let inside = |c: usize| case >> c & 1 == 1;
    // next[edge] = the edge the directed contour goes to next (segments run exit -> entry,
    // reversed at the end so that triangles face outward).
    let mut next = [usize::MAX; 12];
    for (fi, f) in fs.iter().enumerate() {
        // Crossings in CCW order: (edge, is_exit) where exit = inside -> outside along CCW.
        let mut cr = [(0usize, false); 4];
        let mut n = 0;
        for j in 0..4 {
            let (a, b) = (f[j], f[(j + 1) % 4]);
            if inside(a) != inside(b) {
                cr[n] = (edge_of(a, b), inside(a));
                n += 1;
            }
        }
        let joined = n == 4 && join >> fi & 1 == 1;
        for i in 0..n {
            if cr[i].1 {
                // Separate: pair each exit with the preceding entry; join: with the next one.
                let partner = if joined { cr[(i + 1) % n] } else { cr[(i + n - 1) % n] };
                debug_assert!(!partner.1);
                next[cr[i].0] = partner.0;
            }
        }
    }
    // Face memberships of each edge (`edge_faces`) decide fan versus centroid.
    let mut seen = [false; 12];
    let mut loops = Vec::new();
    for start in 0..12 {
        if next[start] == usize::MAX || seen[start] {
            continue;
        }
        let mut l = Vec::new();
        let mut e = start;
        while !seen[e] {
            seen[e] = true;
            l.push(e as u8);
            e = next[e];
        }
        debug_assert_eq!(e, start);
        l.reverse();
        let m = l.len();
        let mut centre = false;
        for i in 0..m {
            for j in i + 2..m {
                if i == 0 && j == m - 1 {
                    continue;
                }
                let (fa, fb) = (edge_faces[l[i] as usize], edge_faces[l[j] as usize]);
                if fa.iter().any(|f| fb.contains(f)) {
                    centre = true;
                }
            }
        }
        loops.push(Loop { edges: l, centre: centre || m >= 7 });
    }
    loops
}

pub(crate) fn table() -> &'static Table {
    static T: OnceLock<Table> = OnceLock::new();
    T.get_or_init(|| {
        let fs = faces();
        let ef = edge_faces(&fs);
        let mut loops = Vec::with_capacity(256 * 64);
        let mut ambiguous = Vec::with_capacity(256);
        for case in 0..256usize {
            let inside = |c: usize| case >> c & 1 == 1;
            let mut amb = Vec::new();
            for (fi, f) in fs.iter().enumerate() {
                if inside(f[0]) == inside(f[2]) && inside(f[1]) == inside(f[3]) && inside(f[0]) != inside(f[1]) {
                    let (ins, outs) =
                        if inside(f[0]) { ([f[0], f[2]], [f[1], f[3]]) } else { ([f[1], f[3]], [f[0], f[2]]) };
                    amb.push((fi as u8, ins.map(|c| c as u8), outs.map(|c| c as u8)));
                }
            }
            let amb_mask: u8 = amb.iter().fold(0, |m, a| m | 1 << a.0);
            for join in 0..64u8 {
                if join & !amb_mask != 0 {
                    loops.push(Vec::new());
                } else {
                    loops.push(build_case(case, join, &fs, &ef));
                }
            }
            ambiguous.push(amb);
        }
        let flat: Vec<FlatCase> = loops.iter().enumerate().map(|(i, l)| flatten(l, i / 64)).collect();
        let flat0 = (0..256).map(|case| FlatCase { na: ambiguous[case].len() as u8, ..flat[case * 64] }).collect();
        let flat_ambiguous = ambiguous
            .iter()
            .map(|a: &Vec<AmbiguousFace>| {
                let mut f = [(0u8, [0u8; 2], [0u8; 2]); 6];
                f[..a.len()].copy_from_slice(a);
                (f, a.len() as u8)
            })
            .collect();
        let advance = (0..256).map(|case| COUNTER_EDGE.map(|e| u32::from(crossed(case, e)))).collect();
        Table { loops, ambiguous, flat, flat0, flat_ambiguous, advance }
    })
}

/// "No root yet" in the cube walk's union–find (never a vertex id: ids stay below 16 per cube).
const NO_ROOT: u32 = u32::MAX;

/// Lowest allowed interpolation parameter along an edge: keeps a vertex off the grid point,
/// so that a field value exactly at the iso-value cannot weld two vertices into one point.
const T_EPS: f32 = 1e-3;

/// Cubes of a (nz, ny, nx) grid whose corners are not all on one side: (linear index of
/// corner 0, case bits), in memory order. With sign-preserving fields the set does not
/// depend on the iso-value, so it is found once per grain and reused by every contour pass.
pub fn active_cubes(inside: &[bool], dims: [usize; 3]) -> Vec<(u32, u8)> {
    let [nz, ny, nx] = dims;
    let ext: Vec<(usize, usize)> = (0..nz * ny)
        .map(|i| {
            let s = &inside[i * nx..(i + 1) * nx];
            match s.iter().position(|&v| v) {
                None => (0, 0),
                Some(lo) => (lo, nx - s.iter().rev().position(|&v| v).unwrap_or(0)),
            }
        })
        .collect();
    active_cubes_in(inside, dims, &ext, None)
}

/// [`active_cubes`] given each grid row's x-range [lo, hi) outside which it is all outside
/// (lo == hi: none inside; a wider range gives the same cubes): rows whose four corner rows
/// have nothing inside are skipped, and the others are scanned over their ranges only.
/// Where `single` marks all four corner rows as holding exactly one run of inside points,
/// [lo, hi) (the true one), only the cubes near the runs' ends are scanned: elsewhere the
/// four rows are all inside or all outside together.
#[inline(always)]
pub fn active_cubes_in(
    inside: &[bool],
    dims: [usize; 3],
    ext: &[(usize, usize)],
    single: Option<&[bool]>,
) -> Vec<(u32, u8)> {
    let mut out = Vec::new();
    active_cubes_into(inside, dims, ext, single, &mut out);
    out
}

/// [`active_cubes_in`] into `out` (cleared first; a reused buffer grows no more per grain).
#[inline(always)]
pub fn active_cubes_into(
    inside: &[bool],
    dims: [usize; 3],
    ext: &[(usize, usize)],
    single: Option<&[bool]>,
    out: &mut Vec<(u32, u8)>,
) {
    let [nz, ny, nx] = dims;
    let plane = nx * ny;
    out.clear();
    if nz < 2 || ny < 2 || nx < 2 {
        return;
    }
    // Per x, the four corner rows' bits at corners 0, 2, 4, 6; a cube's case is then
    // col[x] | col[x + 1] << 1.
    let mut col = vec![0u8; nx];
    // Cubes x in [x0, x1 - 1) of the cube row at r0, from corner columns [x0, x1).
    #[inline(always)]
    fn scan(inside: &[bool], col: &mut [u8], rows: &[usize; 4], x0: usize, x1: usize, out: &mut Vec<(u32, u8)>) {
        // Written out: `rows.map(..)` stayed an out-of-line call per scan (52 instructions).
        let row = |k: usize| &inside[rows[k] + x0..rows[k] + x1];
        let [a, b, c, d] = [row(0), row(1), row(2), row(3)];
        let cl = &mut col[x0..x1];
        let mut any = 0u8;
        let mut all = 0x55u8;
        for (((v, &p), (&q, &r)), &t) in cl.iter_mut().zip(a).zip(b.iter().zip(c)).zip(d) {
            *v = u8::from(p) | u8::from(q) << 2 | u8::from(r) << 4 | u8::from(t) << 6;
            any |= *v;
            all &= *v;
        }
        // Skip rows where the four corner rows are uniform and equal.
        if any == 0 || all == 0x55 {
            return;
        }
        for (k, w) in cl.windows(2).enumerate() {
            let case = w[0] | w[1] << 1;
            if case != 0 && case != 255 {
                out.push(((rows[0] + x0 + k) as u32, case));
            }
        }
    }
    for z in 0..nz - 1 {
        for y in 0..ny - 1 {
            let r0 = z * plane + y * nx;
            let rows = [r0, r0 + nx, r0 + plane, r0 + plane + nx];
            // The four corner rows' indices in `ext` (row r0 is z * ny + y).
            let q0 = z * ny + y;
            let qs = [q0, q0 + 1, q0 + ny, q0 + ny + 1];
            let (mut lo, mut hi) = (nx, 0);
            let (mut max_lo, mut min_hi) = (0, nx);
            let mut runs = 0;
            for q in qs {
                let (l, h) = ext[q];
                if l < h {
                    lo = lo.min(l);
                    hi = hi.max(h);
                    max_lo = max_lo.max(l);
                    min_hi = min_hi.min(h);
                    runs += 1;
                }
            }
            if lo >= hi {
                continue;
            }
            let one_run_each = runs == 4 && single.is_some_and(|s| qs.iter().all(|&q| s[q]));
            if one_run_each && max_lo < min_hi {
                // Inside count of x: 0 below lo, 4 on [max_lo, min_hi), 0 from hi on, so the
                // active cubes lie in [lo - 1, max_lo) and [min_hi - 1, hi): corner columns
                // [lo - 1, max_lo] and [min_hi - 1, hi].
                let l0 = lo.saturating_sub(1);
                let h0 = min_hi - 1;
                if max_lo + 1 >= h0 {
                    scan(inside, &mut col, &rows, l0, (hi + 1).min(nx), out);
                } else {
                    scan(inside, &mut col, &rows, l0, max_lo + 1, out);
                    scan(inside, &mut col, &rows, h0, (hi + 1).min(nx), out);
                }
                continue;
            }
            // Cubes x in [lo - 1, hi - 1] can touch an inside corner: corner columns lo - 1 ..= hi.
            scan(inside, &mut col, &rows, lo.saturating_sub(1), (hi + 1).min(nx), out);
        }
    }
}

/// Contour `field` (shape (nz, ny, nx)) at `iso`, inside where `field > iso`.
///
/// Grid point (z, y, x) maps to `origin + (x·sx, y·sy, z·sz)`. Returns a mesh in (x, y, z)
/// with outward normals (pointing towards decreasing field). The field must be below `iso`
/// on its whole outer layer for the result to be closed.
pub fn marching_cubes(field: ArrayView3<f32>, iso: f32, spacing_xyz: [f64; 3], origin_xyz: [f64; 3]) -> TriMesh {
    let (nz, ny, nx) = field.dim();
    let f = field.as_standard_layout();
    let fs = f.as_slice().expect("standard layout");
    let inside: Vec<bool> = fs.iter().map(|&v| v > iso).collect();
    let dims = [nz, ny, nx];
    let cubes = active_cubes(&inside, dims);
    contour_active(fs, &inside, dims, &cubes, iso, 0.0, spacing_xyz, origin_xyz)
}

/// Contour the active `cubes` of `field` at `iso`, the value at each grid point first pushed
/// to at least `iso + margin` where `inside` and at most `iso - margin` elsewhere
/// (sign-preserving: the surface separates exactly the inside grid points from the rest).
#[allow(clippy::too_many_arguments)]
pub fn contour_active(
    field: &[f32],
    inside: &[bool],
    dims: [usize; 3],
    cubes: &[(u32, u8)],
    iso: f32,
    margin: f32,
    spacing_xyz: [f64; 3],
    origin_xyz: [f64; 3],
) -> TriMesh {
    contour_impl::<false>(field, inside, dims, cubes, iso, margin, spacing_xyz, origin_xyz, None, false).0
}

/// Where each vertex of a contour came from, so it can be moved to another iso-value
/// without contouring again ([`reposition`]).
#[derive(Debug, Clone, Default)]
pub struct VertexSources {
    /// Per vertex: the grid points (linear indices) of its edge, or (`u32::MAX`, i) for the
    /// centroid vertex of loop `i` of `loops`.
    pub edge: Vec<(u32, u32)>,
    /// Per capped loop: (start, length) in `ids`.
    pub loops: Vec<(u32, u32)>,
    pub ids: Vec<u32>,
    /// Per vertex: the grid point (x, y, z) of its edge's lower end and the edge's axis
    /// (unused for centroid vertices).
    pub grid: Vec<([u32; 3], u8)>,
}

/// [`contour_active`], also returning the [`VertexSources`].
#[allow(clippy::too_many_arguments)]
pub fn contour_active_with_sources(
    field: &[f32],
    inside: &[bool],
    dims: [usize; 3],
    cubes: &[(u32, u8)],
    iso: f32,
    margin: f32,
    spacing_xyz: [f64; 3],
    origin_xyz: [f64; 3],
) -> (TriMesh, VertexSources) {
    let mut src = VertexSources::default();
    let m =
        contour_impl::<false>(field, inside, dims, cubes, iso, margin, spacing_xyz, origin_xyz, Some(&mut src), false)
            .0;
    (m, src)
}

/// [`contour_active_with_sources_volume_area`] without the sources: the same mesh, volume,
/// area and component count.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn contour_active_volume_area(
    field: &[f32],
    inside: &[bool],
    dims: [usize; 3],
    cubes: &[(u32, u8)],
    iso: f32,
    margin: f32,
    spacing_xyz: [f64; 3],
    origin_xyz: [f64; 3],
) -> (TriMesh, (f64, f64), usize) {
    contour_impl::<true>(field, inside, dims, cubes, iso, margin, spacing_xyz, origin_xyz, None, false)
}

/// [`contour_active_volume_area`], told whether the grid is known to be outside on its upper
/// faces (a grain's padded box): then the row walk is taken without checking those faces (a
/// strided read of one flag per grid row).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn contour_volume_area_upper_outside(
    field: &[f32],
    inside: &[bool],
    dims: [usize; 3],
    cubes: &[(u32, u8)],
    iso: f32,
    margin: f32,
    spacing_xyz: [f64; 3],
    origin_xyz: [f64; 3],
    upper_outside_known: bool,
) -> (TriMesh, (f64, f64), usize) {
    contour_impl::<true>(field, inside, dims, cubes, iso, margin, spacing_xyz, origin_xyz, None, upper_outside_known)
}

/// [`contour_active_with_sources`], also returning the mesh's enclosed volume and area
/// (summed in triangle order as the triangles are made: the same bits as
/// [`TriMesh::volume_area`] on the result) and its number of connected components (each
/// loop's vertices joined in a union–find as the loop is made).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn contour_active_with_sources_volume_area(
    field: &[f32],
    inside: &[bool],
    dims: [usize; 3],
    cubes: &[(u32, u8)],
    iso: f32,
    margin: f32,
    spacing_xyz: [f64; 3],
    origin_xyz: [f64; 3],
) -> (TriMesh, VertexSources, (f64, f64), usize) {
    let mut src = VertexSources::default();
    let (m, va, components) =
        contour_impl::<true>(field, inside, dims, cubes, iso, margin, spacing_xyz, origin_xyz, Some(&mut src), false);
    (m, src, va, components)
}

/// Move the vertices of a contour made by [`contour_active_with_sources`] to where the
/// contour at `iso` puts them (same arithmetic, so at the original iso-value nothing moves).
/// The connectivity is kept: the ambiguous faces stay resolved as at the first iso-value,
/// which is one of the two consistent choices there, so the surface stays a closed manifold.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn reposition(
    mesh: &mut TriMesh,
    src: &VertexSources,
    field: &[f32],
    inside: &[bool],
    dims: [usize; 3],
    iso: f32,
    margin: f32,
    spacing_xyz: [f64; 3],
    origin_xyz: [f64; 3],
) {
    let [_, ny, nx] = dims;
    let plane = nx * ny;
    let (hi, lo) = (iso + margin, iso - margin);
    let value = |i: usize| if inside[i] { field[i].max(hi) } else { field[i].min(lo) };
    let _ = plane;
    for (v, (&(a, b), &(g, axis))) in src.edge.iter().zip(&src.grid).enumerate() {
        if a == u32::MAX {
            continue;
        }
        let (a, b) = (a as usize, b as usize);
        let (va, vb) = (value(a), value(b));
        let t = ((iso - va) / (vb - va)).clamp(T_EPS, 1.0 - T_EPS);
        let mut p = [g[0] as f64, g[1] as f64, g[2] as f64];
        p[axis as usize] += t as f64;
        mesh.vertices[v] = [
            origin_xyz[0] + p[0] * spacing_xyz[0],
            origin_xyz[1] + p[1] * spacing_xyz[1],
            origin_xyz[2] + p[2] * spacing_xyz[2],
        ];
    }
    for (v, &(a, l)) in src.edge.iter().enumerate() {
        if a != u32::MAX {
            continue;
        }
        let (s, n) = src.loops[l as usize];
        let ids = &src.ids[s as usize..(s + n) as usize];
        let mut c = [0.0; 3];
        for &i in ids {
            let p = mesh.vertices[i as usize];
            for k in 0..3 {
                c[k] += p[k] / ids.len() as f64;
            }
        }
        mesh.vertices[v] = c;
    }
}

/// Per-thread buffers of the cube walk, reused across grains (fresh ones cost page faults
/// and fills per grain).
#[derive(Default)]
struct WalkBuffers {
    /// The sign-clamped field.
    val: Vec<f32>,
    /// Per-slab edge-vertex cache (see [`contour_impl`]): `base + id + 1` of the vertex made
    /// on that edge slot, valid only above the slot's current threshold, so it is never cleared.
    cache: Vec<u32>,
    /// Values stored in `cache` by earlier grains are all at most `base`.
    base: u32,
    /// Union–find parents per vertex.
    parent: Vec<u32>,
    /// The row walk's first vertex id of each (grid row, axis); never cleared (a stale
    /// entry belongs to a row with no crossed edge of that axis and is never used for one).
    rows: Vec<u32>,
    /// [`contour_volume_area_split`]'s per-chunk outputs and shared union–find, kept by the
    /// thread that splits a grain (fresh ones cost page faults per grain).
    chunks: Vec<ChunkBuffers>,
    shared_parent: Vec<std::sync::atomic::AtomicU32>,
}

/// One chunk's triangles, centre points and volume and area terms ([`ChunkSums`]).
#[derive(Default)]
struct ChunkBuffers {
    triangles: Vec<[u32; 3]>,
    centres: Vec<[f64; 3]>,
    terms: Vec<(f64, f64)>,
}

thread_local! {
    static WALK: std::cell::Cell<WalkBuffers> = std::cell::Cell::new(WalkBuffers::default());
}

#[cfg(test)]
thread_local! {
    /// Tests: contour by the edge-cache walk on every grid (the reference for the row walk).
    pub(crate) static FORCE_CACHED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}
#[cfg(not(test))]
struct NeverForced;
#[cfg(not(test))]
impl NeverForced {
    #[inline(always)]
    fn with(&self, f: impl FnOnce(&std::cell::Cell<bool>) -> bool) -> bool {
        let _ = f;
        false
    }
}
#[cfg(not(test))]
const FORCE_CACHED: NeverForced = NeverForced;

/// Tests: the triangles of `mesh` as sets of vertex positions (bits), each rotated (keeping
/// its orientation) to start at its smallest vertex, sorted: equal for two meshes iff they
/// have the same oriented triangles, whatever their vertex numbering.
#[cfg(test)]
pub(crate) fn canonical_triangles(mesh: &TriMesh) -> Vec<[[u64; 3]; 3]> {
    let mut out: Vec<[[u64; 3]; 3]> = mesh
        .triangles
        .iter()
        .map(|t| {
            let p = t.map(|v| mesh.vertices[v as usize].map(f64::to_bits));
            let k = (0..3).min_by_key(|&k| p[k]).unwrap();
            [p[k], p[(k + 1) % 3], p[(k + 2) % 3]]
        })
        .collect();
    out.sort_unstable();
    out
}

/// Tests: `a` and `b` are the same surface up to vertex numbering: the same oriented
/// triangles (as sets, and also one by one in order, at bit-identical positions) and the
/// same number of vertices, none unused.
#[cfg(test)]
pub(crate) fn assert_same_surface(a: &TriMesh, b: &TriMesh, what: &str) {
    assert_eq!(a.vertices.len(), b.vertices.len(), "{what}: vertex count");
    assert_eq!(a.triangles.len(), b.triangles.len(), "{what}: triangle count");
    for (k, (ta, tb)) in a.triangles.iter().zip(&b.triangles).enumerate() {
        let pa = ta.map(|v| a.vertices[v as usize].map(f64::to_bits));
        let pb = tb.map(|v| b.vertices[v as usize].map(f64::to_bits));
        assert_eq!(pa, pb, "{what}: triangle {k}");
    }
    assert_eq!(canonical_triangles(a), canonical_triangles(b), "{what}: triangle sets");
    for m in [a, b] {
        let mut used = vec![false; m.vertices.len()];
        m.triangles.iter().flatten().for_each(|&v| used[v as usize] = true);
        assert!(used.iter().all(|&u| u), "{what}: an unused vertex");
    }
}

/// The contour of the active cubes: by the row walk ([`contour_rows`]) where the field is
/// outside on the grid's upper faces (x = nx - 1, y = ny - 1, z = nz - 1: always so for the
/// padded grain boxes), else by the edge-cache walk ([`contour_cached`]). Both give the same
/// triangles in the same order, at the same positions (so the same volume, area and
/// components); only the vertex numbering differs.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn contour_impl<const VA: bool>(
    field: &[f32],
    inside: &[bool],
    dims: [usize; 3],
    cubes: &[(u32, u8)],
    iso: f32,
    margin: f32,
    spacing_xyz: [f64; 3],
    origin_xyz: [f64; 3],
    sources: Option<&mut VertexSources>,
    upper_outside_known: bool,
) -> (TriMesh, (f64, f64), usize) {
    debug_assert!(!upper_outside_known || upper_faces_outside(inside, dims));
    if (upper_outside_known || upper_faces_outside(inside, dims)) && !FORCE_CACHED.with(|f| f.get()) {
        contour_rows::<VA>(field, inside, dims, cubes, iso, margin, spacing_xyz, origin_xyz, sources)
    } else {
        contour_cached::<VA>(field, inside, dims, cubes, iso, margin, spacing_xyz, origin_xyz, sources)
    }
}

/// Whether no grid point on the faces x = nx - 1, y = ny - 1 and z = nz - 1 is inside: then
/// every crossed grid edge is the x-, y- or z-edge at corner 0 (edges 0, 4, 8) of an active
/// cube, which is what the row walk needs.
fn upper_faces_outside(inside: &[bool], dims: [usize; 3]) -> bool {
    let [nz, ny, nx] = dims;
    if nz < 2 || ny < 2 || nx < 2 {
        return true;
    }
    let plane = nx * ny;
    let any = |s: &[bool]| s.iter().fold(false, |a, &v| a | v);
    !(any(&inside[(nz - 1) * plane..nz * plane])
        || (0..nz).any(|z| any(&inside[z * plane + (ny - 1) * nx..(z + 1) * plane]))
        || (0..nz * ny).any(|r| inside[r * nx + nx - 1]))
}

/// The row walk (after Flying Edges: Schroeder, Maynard & Geveci 2015). Pass 1 makes every
/// vertex once, cube row by cube row: the crossed x-edges of the row's lower grid row, then
/// its crossed y-edges, then its z-edges, each in x order, so that the vertices of one grid
/// row and axis have consecutive ids from `rows[3 * row + axis]`. Pass 2 walks the cubes in
/// the same order as [`contour_cached`], keeping for its cube row eight counters (the next
/// x-edge id of each of the four corner rows, and the next y- and z-edge id of the two
/// corner rows that carry them): a cube's edge vertex is a counter, plus one for the upper
/// edge of a pair whose lower edge is crossed too, and the counters move past the cube's
/// crossed edges. No per-edge lookups, no cache. Every crossed grid edge is the corner-0
/// edge of an active cube of its grid row, and every crossed edge of a cube row's corner
/// rows is an edge of one of the row's active cubes, which is why the counters stay in step
/// (given [`upper_faces_outside`]).
/// Union–find root of `x` with path halving (both contour walks join vertices into components).
#[inline(always)]
fn find(p: &mut [u32], mut x: u32) -> u32 {
    while p[x as usize] != x {
        let q = p[p[x as usize] as usize];
        p[x as usize] = q;
        x = q;
    }
    x
}

#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn contour_rows<const VA: bool>(
    field: &[f32],
    inside: &[bool],
    dims: [usize; 3],
    cubes: &[(u32, u8)],
    iso: f32,
    margin: f32,
    spacing_xyz: [f64; 3],
    origin_xyz: [f64; 3],
    mut sources: Option<&mut VertexSources>,
) -> (TriMesh, (f64, f64), usize) {
    let [nz, ny, _] = dims;
    let mut mesh = TriMesh::default();
    // About 1.4 vertices and 2.1 triangles per active cube on grain surfaces.
    mesh.vertices.reserve(cubes.len() * 3 / 2 + 8);
    mesh.triangles.reserve(cubes.len() * 9 / 4 + 8);
    if let Some(src) = sources.as_deref_mut() {
        src.edge.reserve(cubes.len() * 3 / 2 + 8);
        src.grid.reserve(cubes.len() * 3 / 2 + 8);
    }
    let levels = [iso, iso + margin, iso - margin];
    let _ = inside;
    let mut wb = WALK.with(|c| c.take());
    let mut rows = std::mem::take(&mut wb.rows);
    if rows.len() < 3 * nz * ny {
        rows.resize(3 * nz * ny, 0);
    }
    let mut parent = std::mem::take(&mut wb.parent);
    parent.clear();
    if VA {
        parent.reserve(cubes.len() * 3 / 2 + 8);
    }
    // Pass 1: the vertices.
    let vertices = &mut mesh.vertices;
    edge_vertices(cubes, field, dims, levels, spacing_xyz, origin_xyz, &mut rows, 0, 0, |p, lin, off, g, axis| {
        vertices.push(p);
        if let Some(src) = sources.as_deref_mut() {
            src.edge.push((lin as u32, (lin + off) as u32));
            src.grid.push((g, axis as u8));
        }
    });
    let nv1 = mesh.vertices.len() as u32;
    if VA {
        parent.extend(0..nv1);
    }
    // Pass 2: the triangles (the loops' centre points after the edge vertices).
    let mut centres = Vec::new();
    let (v6, a2) = if VA {
        let mut sink = SerialSums { parent: &mut parent, v6: 0.0, a2: 0.0, avx2: has_avx2() };
        let (v, t) = (&mesh.vertices, &mut mesh.triangles);
        loop_triangles(cubes, field, dims, levels, &rows, v, &mut centres, t, &mut sink, &mut sources);
        (sink.v6, sink.a2)
    } else {
        let (v, t) = (&mesh.vertices, &mut mesh.triangles);
        loop_triangles(cubes, field, dims, levels, &rows, v, &mut centres, t, &mut NoSums, &mut sources);
        (0.0, 0.0)
    };
    mesh.vertices.extend_from_slice(&centres);
    let components = if VA { (0..parent.len() as u32).filter(|&v| parent[v as usize] == v).count() } else { 0 };
    wb.rows = rows;
    wb.parent = parent;
    WALK.with(|c| c.set(wb));
    (mesh, (v6 / 6.0, 0.5 * a2), components)
}

/// How many cubes ahead [`edge_vertices`] prefetches the field.
const EDGE_PREFETCH: usize = 48;
/// The smallest field (grid points) [`edge_vertices`] prefetches: 8 MB of `f32`. Below it the
/// field of a grain just smoothed is still in the last-level cache and the prefetches only
/// cost (measured on one thread of this project's 2-core VM, 32 MB L3: column3's 3·10⁶-point
/// boxes 1.04–1.09× faster; the 512³ pack's ~8·10⁵-point boxes 0.95× when they prefetched too;
/// docs/bench/surface.md, session 20).
const EDGE_PREFETCH_MIN_POINTS: usize = 1 << 21;

/// The row walk's pass 1 over `cubes` (whole cube rows): every crossed corner-0 edge's vertex,
/// handed to `emit` (position, the edge's first grid point, its offset to the second, the
/// grid point (x, y, z) and the axis) in id order from `first_id`, and each cube row's first
/// id per axis into `rows[3 * (row - row_base) + axis]`. Returns the next id.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn edge_vertices(
    cubes: &[(u32, u8)],
    field: &[f32],
    [_, ny, nx]: [usize; 3],
    [iso, hi, lo]: [f32; 3],
    spacing_xyz: [f64; 3],
    origin_xyz: [f64; 3],
    rows: &mut [u32],
    row_base: usize,
    first_id: u32,
    mut emit: impl FnMut([f64; 3], usize, usize, [u32; 3], usize),
) -> u32 {
    let plane = nx * ny;
    let mut next = first_id;
    let mut i = 0;
    // The field lines of the cubes `EDGE_PREFETCH` ahead are asked for early: the crossed
    // edges' ends are a few scattered lines per row of a box too big for the cache, written
    // by the smoothing long before (one line per 16 corners: repeats within a line skipped).
    let (mut pc, mut last_line) = (0usize, usize::MAX);
    while i < cubes.len() {
        let lin0 = cubes[i].0 as usize;
        let z = lin0 / plane;
        let y = (lin0 - z * plane) / nx;
        let row0 = z * plane + y * nx;
        let mut j = i + 1;
        while j < cubes.len() && (cubes[j].0 as usize) < row0 + nx {
            j += 1;
        }
        let seg = &cubes[i..j];
        i = j;
        #[cfg(target_arch = "x86_64")]
        if field.len() >= EDGE_PREFETCH_MIN_POINTS {
            let target = (j + EDGE_PREFETCH).min(cubes.len());
            while pc < target {
                let lin = cubes[pc].0 as usize;
                pc += 1;
                if lin >> 4 == last_line {
                    continue;
                }
                last_line = lin >> 4;
                for o in [0, nx, plane] {
                    if let Some(v) = field.get(lin + o) {
                        // SAFETY: a prefetch of an address inside `field` has no effect on memory
                        unsafe {
                            std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(
                                (v as *const f32).cast::<i8>(),
                            )
                        };
                    }
                }
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = (&mut pc, &mut last_line);
        let row = z * ny + y - row_base;
        // The crossed `axis`-edges at corner 0 of the segment's cubes (corner 0 against
        // corner `bit`, `off` grid points along), each axis with its constants inlined.
        #[inline(always)]
        #[allow(clippy::too_many_arguments)]
        fn edges_of_axis(
            seg: &[(u32, u8)],
            axis: usize,
            bit: u32,
            off: usize,
            field: &[f32],
            [row0, y, z]: [usize; 3],
            [iso, hi, lo]: [f32; 3],
            spacing_xyz: [f64; 3],
            origin_xyz: [f64; 3],
            next: &mut u32,
            emit: &mut impl FnMut([f64; 3], usize, usize, [u32; 3], usize),
        ) {
            for &(lin, case) in seg {
                if (case ^ case >> bit) & 1 == 0 {
                    continue;
                }
                let lin = lin as usize;
                // The sign-clamped values of the edge's ends (one inside, one outside):
                // clamped here, as only edge ends and ambiguous faces are read.
                let (fa, fb) = (field[lin], field[lin + off]);
                let (va, vb) = if case & 1 == 1 { (fa.max(hi), fb.min(lo)) } else { (fa.min(lo), fb.max(hi)) };
                let t = ((iso - va) / (vb - va)).clamp(T_EPS, 1.0 - T_EPS);
                // Grid indices fit in u32 (the cubes' linear indices do).
                let g = [(lin - row0) as u32, y as u32, z as u32];
                // The grid point plus t along the axis: the bits of the cached walk's
                // `g + t·m` (m ∈ {0, 1}).
                let mut p = [g[0] as f64, g[1] as f64, g[2] as f64];
                p[axis] += t as f64;
                let pos = [
                    origin_xyz[0] + p[0] * spacing_xyz[0],
                    origin_xyz[1] + p[1] * spacing_xyz[1],
                    origin_xyz[2] + p[2] * spacing_xyz[2],
                ];
                emit(pos, lin, off, g, axis);
                *next += 1;
            }
        }
        let gyz = [row0, y, z];
        let levels = [iso, hi, lo];
        let (sp, or) = (spacing_xyz, origin_xyz);
        rows[3 * row] = next;
        edges_of_axis(seg, 0, 1, 1, field, gyz, levels, sp, or, &mut next, &mut emit);
        rows[3 * row + 1] = next;
        edges_of_axis(seg, 1, 2, nx, field, gyz, levels, sp, or, &mut next, &mut emit);
        rows[3 * row + 2] = next;
        edges_of_axis(seg, 2, 4, plane, field, gyz, levels, sp, or, &mut next, &mut emit);
    }
    next
}

/// The row walk's pass 2 over `cubes` (whole cube rows; `rows` and `vertices` from pass 1
/// over the whole grid): the loops' triangles into `triangles`, and the centre points of
/// the loops that have one into `centres`, numbered from `vertices.len()` on. `sink` gets
/// each loop's vertices and each fan (the volume and area terms, the components).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn loop_triangles(
    cubes: &[(u32, u8)],
    field: &[f32],
    [_, ny, nx]: [usize; 3],
    [iso, hi, lo]: [f32; 3],
    rows: &[u32],
    vertices: &[[f64; 3]],
    centres: &mut Vec<[f64; 3]>,
    triangles: &mut Vec<[u32; 3]>,
    sink: &mut impl LoopSink,
    sources: &mut Option<&mut VertexSources>,
) {
    let tab = table();
    let plane = nx * ny;
    let nv1 = vertices.len() as u32;
    let coff: [usize; 8] = std::array::from_fn(|c| {
        let o = corner_offset(c);
        o[0] + o[1] * nx + o[2] * plane
    });
    let mut row0 = usize::MAX;
    let mut ctr = [0u32; 8];
    let mut ids_buf = [0u32; 13];
    for &(lin, case) in cubes {
        let lin = lin as usize;
        if row0 == usize::MAX || lin - row0 >= nx {
            let z = lin / plane;
            let y = (lin - z * plane) / nx;
            row0 = z * plane + y * nx;
            // Rows (y, z), (y + 1, z), (y, z + 1), (y + 1, z + 1) (all in the grid, as
            // y < ny - 1 and z < nz - 1; rows without crossed edges are never read for one).
            let r = z * ny + y;
            let at = |row: usize, axis: usize| rows[3 * row + axis];
            ctr = [
                at(r, 0),
                at(r + 1, 0),
                at(r + ny, 0),
                at(r + ny + 1, 0),
                at(r, 1),
                at(r + ny, 1),
                at(r, 2),
                at(r + 1, 2),
            ];
        }
        let case = case as usize;
        let mut fc = &tab.flat0[case];
        if fc.na > 0 {
            let mut join = 0usize;
            let (amb, na) = &tab.flat_ambiguous[case];
            // The corners' sign-clamped values.
            let c = &field[lin..lin + coff[7] + 1];
            let (ci, co) = (|k: u8| c[coff[k as usize]].max(hi), |k: u8| c[coff[k as usize]].min(lo));
            for &(fi, ins, outs) in &amb[..*na as usize] {
                let a = (ci(ins[0]) - iso) * (ci(ins[1]) - iso);
                let b = (co(outs[0]) - iso) * (co(outs[1]) - iso);
                if a > b {
                    join |= 1 << fi;
                }
            }
            fc = &tab.flat[case * 64 + join];
        }
        let mut start = 0usize;
        for li in 0..fc.n as usize {
            let len = fc.lens[li] as usize;
            let codes = &fc.codes[start..start + len];
            start += len;
            // `r` is the root of the loop's vertices' joined sets (none yet: NO_ROOT).
            let mut r = NO_ROOT;
            for (&code, slot) in codes.iter().zip(ids_buf.iter_mut()) {
                let id = ctr[(code & 7) as usize].wrapping_add(u32::from(code >> 3));
                *slot = id;
                r = sink.join(r, id);
            }
            let ids = &ids_buf[..len];
            if fc.centre >> li & 1 == 1 {
                let mut cpos = [0.0; 3];
                for &i in ids {
                    let p = vertices[i as usize];
                    for k in 0..3 {
                        cpos[k] += p[k] / ids.len() as f64;
                    }
                }
                let ci = nv1 + centres.len() as u32;
                centres.push(cpos);
                sink.centre(r);
                if let Some(src) = sources.as_deref_mut() {
                    src.edge.push((u32::MAX, src.loops.len() as u32));
                    src.grid.push(([0; 3], 0));
                    src.loops.push((src.ids.len() as u32, ids.len() as u32));
                    src.ids.extend_from_slice(ids);
                }
                for j in 0..len {
                    triangles.push([ci, ids[j], ids[(j + 1) % len]]);
                }
                // The loop closed: (c, p0, p1), ..., (c, p_last, p0).
                ids_buf[len] = ids_buf[0];
                sink.fan(cpos, vertices, &ids_buf[..len + 1]);
            } else {
                for j in 1..len - 1 {
                    triangles.push([ids[0], ids[j], ids[j + 1]]);
                }
                sink.fan(vertices[ids_buf[0] as usize], vertices, &ids_buf[1..len]);
            }
        }
        let adv = &tab.advance[case];
        for k in 0..8 {
            ctr[k] = ctr[k].wrapping_add(adv[k]);
        }
    }
}

/// What pass 2 of the row walk does besides making the triangles: nothing ([`NoSums`]), the
/// serial walk's running volume and area sums and union–find ([`SerialSums`]), or a chunk's
/// per-triangle terms and a shared union–find ([`ChunkSums`]).
trait LoopSink {
    /// Joins vertex `id` into the set of the loop so far (root `r`, or [`NO_ROOT`] for the
    /// loop's first vertex); returns the root of the loop's set so far.
    fn join(&mut self, r: u32, id: u32) -> u32;
    /// A centre point was made for the loop whose set has root `r`.
    fn centre(&mut self, r: u32);
    /// The fan (a, v[ids[0]], v[ids[1]]), (a, v[ids[1]], v[ids[2]]), ...
    fn fan(&mut self, a: [f64; 3], v: &[[f64; 3]], ids: &[u32]);
}

/// [`LoopSink`] of a contour without volume, area or components.
struct NoSums;
impl LoopSink for NoSums {
    #[inline(always)]
    fn join(&mut self, r: u32, _: u32) -> u32 {
        r
    }
    #[inline(always)]
    fn centre(&mut self, _: u32) {}
    #[inline(always)]
    fn fan(&mut self, _: [f64; 3], _: &[[f64; 3]], _: &[u32]) {}
}

/// [`LoopSink`] of the serial walk: six times the volume and twice the area summed in
/// triangle order, and every vertex (centres too) in a union–find.
struct SerialSums<'a> {
    parent: &'a mut Vec<u32>,
    v6: f64,
    a2: f64,
    avx2: bool,
}
impl LoopSink for SerialSums<'_> {
    #[inline(always)]
    fn join(&mut self, r: u32, id: u32) -> u32 {
        let parent = &mut *self.parent;
        // A vertex hung straight under `r` (a root) is in its set already.
        if parent[id as usize] == r {
            return r;
        }
        let ri = find(parent, id);
        if r == NO_ROOT || ri == r {
            return ri;
        }
        let (lo, hi) = if r < ri { (r, ri) } else { (ri, r) };
        parent[hi as usize] = lo;
        lo
    }
    #[inline(always)]
    fn centre(&mut self, r: u32) {
        // The centre joins its loop's component.
        self.parent.push(r);
    }
    #[inline(always)]
    fn fan(&mut self, a: [f64; 3], v: &[[f64; 3]], ids: &[u32]) {
        fan_v6_a2_ids_any(self.avx2, a, v, ids, &mut self.v6, &mut self.a2);
    }
}

/// [`LoopSink`] of one chunk of the split walk ([`contour_volume_area_split`]): the volume
/// and area summed as the serial walk does (the first chunk), or each triangle's two terms in
/// order (the others: added after the first chunk's sums in triangle order, the serial walk's
/// bits); and the edge vertices joined in a union–find shared by all chunks (lock-free: a root
/// is linked under a lower id by compare-and-swap, so parents only ever decrease and the forest
/// stays acyclic; the number of roots at the end is the number of components whatever the
/// interleaving). Centres are left out: each only hangs under its loop's set and is never a
/// root.
struct ChunkSums<'a> {
    parent: &'a [std::sync::atomic::AtomicU32],
    /// Each triangle's terms, or (`None`, the first chunk) their running sums here.
    terms: Option<&'a mut Vec<(f64, f64)>>,
    v6: f64,
    a2: f64,
    avx2: bool,
}
impl ChunkSums<'_> {
    #[inline(always)]
    fn find(&self, mut x: u32) -> u32 {
        use std::sync::atomic::Ordering::Relaxed;
        loop {
            let p = self.parent[x as usize].load(Relaxed);
            if p == x {
                return x;
            }
            let g = self.parent[p as usize].load(Relaxed);
            if g != p {
                // Path halving: `x` is no root, and `g` stays one of its ancestors whatever
                // other chunks write meanwhile, so a plain store is safe.
                self.parent[x as usize].store(g, Relaxed);
            }
            x = g;
        }
    }
}
impl LoopSink for ChunkSums<'_> {
    #[inline(always)]
    fn join(&mut self, r: u32, id: u32) -> u32 {
        use std::sync::atomic::Ordering::Relaxed;
        // A vertex hung straight under `r` is in its set already.
        if r != NO_ROOT && self.parent[id as usize].load(Relaxed) == r {
            return r;
        }
        let mut rb = self.find(id);
        if r == NO_ROOT {
            return rb;
        }
        let mut ra = r;
        loop {
            if ra == rb {
                return ra;
            }
            let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
            // Link `hi` under `lo` if `hi` is still a root (`lo` need not be: any lower
            // ancestor keeps the forest acyclic); else another chunk linked it first.
            if self.parent[hi as usize].compare_exchange(hi, lo, Relaxed, Relaxed).is_ok() {
                return lo;
            }
            (ra, rb) = (self.find(ra), self.find(rb));
        }
    }
    #[inline(always)]
    fn centre(&mut self, _: u32) {}
    #[inline(always)]
    fn fan(&mut self, a: [f64; 3], v: &[[f64; 3]], ids: &[u32]) {
        let Some(terms) = self.terms.as_deref_mut() else {
            return fan_v6_a2_ids_any(self.avx2, a, v, ids, &mut self.v6, &mut self.a2);
        };
        // The scalar fan's terms, one triangle at a time (the same bits as the AVX2 fan's).
        for w in ids.windows(2) {
            let (mut v6, mut a2) = (0.0, 0.0);
            fan_v6_a2_ids(a, v, w, &mut v6, &mut a2);
            terms.push((v6, a2));
        }
    }
}

/// [`contour_volume_area_upper_outside`] for a grid known to be outside on its upper faces,
/// with the row walk's two passes run on `n` chunks of whole cube planes (about equal numbers
/// of cubes) in parallel, for a grain that idle threads can help with. The same mesh, volume,
/// area and component count, bit for bit: the chunks' vertices and triangles are laid end to
/// end in the serial walk's order (the centre points renumbered after all edge vertices), the
/// first chunk sums the volume and area as the serial walk does and the others keep their
/// triangles' terms, added after it in triangle order, and the components are the roots of a
/// union–find the chunks share.
#[allow(clippy::too_many_arguments)]
pub(crate) fn contour_volume_area_split(
    field: &[f32],
    dims: [usize; 3],
    cubes: &[(u32, u8)],
    iso: f32,
    margin: f32,
    spacing_xyz: [f64; 3],
    origin_xyz: [f64; 3],
    n: usize,
) -> (TriMesh, (f64, f64), usize) {
    use rayon::prelude::*;
    use std::sync::atomic::{AtomicU32, Ordering::Relaxed};
    let [nz, ny, nx] = dims;
    let plane = nx * ny;
    let levels = [iso, iso + margin, iso - margin];
    // Chunks of whole cube planes, [z0, z1), with about equal numbers of cubes.
    let mut bounds = vec![0];
    for k in 1..n.max(1) {
        let z = cubes.get(cubes.len() * k / n).map_or(nz, |c| c.0 as usize / plane);
        if z > *bounds.last().expect("a bound") && z < nz {
            bounds.push(z);
        }
    }
    bounds.push(nz);
    let at = |z: usize| cubes.partition_point(|c| (c.0 as usize) < z * plane);
    let chunks: Vec<(usize, &[(u32, u8)])> = bounds.windows(2).map(|w| (w[0], &cubes[at(w[0])..at(w[1])])).collect();
    // Each chunk's number of edge vertices (one per crossed corner-0 edge), so that pass 1
    // writes every chunk's vertices in place.
    let counts: Vec<u32> = chunks
        .par_iter()
        .map(|(_, c)| {
            c.iter()
                .map(|&(_, k)| u32::from((k ^ k >> 1) & 1) + u32::from((k ^ k >> 2) & 1) + u32::from((k ^ k >> 4) & 1))
                .sum()
        })
        .collect();
    let nv1: u32 = counts.iter().sum();
    // Room for the centres too (about one per 20 edge vertices on grain surfaces), and about
    // 2.1 triangles per active cube.
    let mut mesh = TriMesh {
        vertices: Vec::with_capacity(nv1 as usize + nv1 as usize / 8 + 8),
        triangles: Vec::with_capacity(cubes.len() * 9 / 4 + 8),
    };
    // The calling thread's buffers (stale row entries belong to rows without crossed edges
    // and are never read for one).
    let mut wb = WALK.with(|c| c.take());
    let mut rows = std::mem::take(&mut wb.rows);
    if rows.len() < 3 * nz * ny {
        rows.resize(3 * nz * ny, 0);
    }
    let mut parent = std::mem::take(&mut wb.shared_parent);
    parent.truncate(nv1 as usize);
    parent.iter_mut().enumerate().for_each(|(i, p)| *p.get_mut() = i as u32);
    parent.extend((parent.len() as u32..nv1).map(AtomicU32::new));
    let mut pool = std::mem::take(&mut wb.chunks);
    pool.resize_with(pool.len().max(chunks.len()), ChunkBuffers::default);
    let parts = &mut pool[..chunks.len()];
    // Pass 1, each chunk into its own slices of the vertices and of the rows' first ids.
    {
        let mut jobs = Vec::with_capacity(chunks.len());
        let (mut vrest, mut rrest) = (&mut mesh.vertices.spare_capacity_mut()[..nv1 as usize], &mut rows[..]);
        let mut first = 0u32;
        for (k, &(z0, c)) in chunks.iter().enumerate() {
            let (v, vr) = std::mem::take(&mut vrest).split_at_mut(counts[k] as usize);
            let z1 = bounds[k + 1];
            let (r, rr) = std::mem::take(&mut rrest).split_at_mut(3 * (z1 - z0) * ny);
            (vrest, rrest) = (vr, rr);
            jobs.push((c, v, r, z0 * ny, first));
            first += counts[k];
        }
        jobs.into_par_iter().for_each(|(c, v, r, row_base, first)| {
            let mut n = 0;
            let end = edge_vertices_avx2(
                c,
                field,
                dims,
                levels,
                spacing_xyz,
                origin_xyz,
                r,
                row_base,
                first,
                |p, _, _, _, _| {
                    v[n].write(p);
                    n += 1;
                },
            );
            assert_eq!(end - first, v.len() as u32, "the counted edge vertices were made");
        });
    }
    // SAFETY: the first nv1 slots are written: the chunks' slices tile them, and each chunk
    // wrote its whole slice (asserted above: a short count panics before this point, and
    // an index past a slice's end panics in the write).
    unsafe { mesh.vertices.set_len(nv1 as usize) };
    // Pass 2: the first chunk straight into the mesh with running sums, the others into their
    // own triangles, centres and terms.
    let (rows_read, parent_shared) = (&rows[..], &parent[..]);
    let TriMesh { vertices, triangles } = &mut mesh;
    let (first_part, rest) = parts.split_first_mut().expect("one chunk at least");
    let ((v6, a2), ()) = rayon::join(
        || {
            first_part.centres.clear();
            let mut sink = ChunkSums { parent: parent_shared, terms: None, v6: 0.0, a2: 0.0, avx2: has_avx2() };
            let c = chunks[0].1;
            loop_triangles_avx2(
                c,
                field,
                dims,
                levels,
                rows_read,
                vertices,
                &mut first_part.centres,
                triangles,
                &mut sink,
                &mut None,
            );
            (sink.v6, sink.a2)
        },
        || {
            chunks[1..].par_iter().zip(rest.par_iter_mut()).for_each(|(&(_, c), part)| {
                let ChunkBuffers { triangles, centres, terms } = part;
                triangles.clear();
                centres.clear();
                terms.clear();
                let mut sink = ChunkSums { parent: parent_shared, terms: Some(terms), v6: 0.0, a2: 0.0, avx2: false };
                loop_triangles_avx2(
                    c, field, dims, levels, rows_read, vertices, centres, triangles, &mut sink, &mut None,
                );
            })
        },
    );
    // End to end: chunk k's centres (numbered from nv1 within the chunk) move past the earlier
    // chunks' centres; the volume and area sums go on in triangle order.
    let parts = &*parts;
    let (va, components) = rayon::join(
        || {
            let (mut v6, mut a2) = (v6, a2);
            for p in &parts[1..] {
                for &(v, a) in &p.terms {
                    v6 += v;
                    a2 += a;
                }
            }
            (v6 / 6.0, 0.5 * a2)
        },
        || (0..nv1).filter(|&v| parent_shared[v as usize].load(Relaxed) == v).count(),
    );
    let mut shift = parts[0].centres.len() as u32;
    for p in &parts[1..] {
        // Only a fan's first corner is ever a centre.
        mesh.triangles.extend(p.triangles.iter().map(|s| if s[0] >= nv1 { [s[0] + shift, s[1], s[2]] } else { *s }));
        shift += p.centres.len() as u32;
    }
    for p in parts {
        mesh.vertices.extend_from_slice(&p.centres);
    }
    (wb.rows, wb.chunks, wb.shared_parent) = (rows, pool, parent);
    WALK.with(|c| c.set(wb));
    (mesh, va, components)
}

/// [`fan_v6_a2_ids`], by its AVX2 build [`fan_v6_a2_ids_avx2`] (the same bits) where `avx2`
/// ([`has_avx2`]: the CPU has AVX2). Inlined in callers built for AVX2.
#[inline(always)]
fn fan_v6_a2_ids_any(avx2: bool, a: [f64; 3], v: &[[f64; 3]], ids: &[u32], v6: &mut f64, a2: &mut f64) {
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        // SAFETY: `avx2` says the CPU has AVX2.
        return unsafe { fan_v6_a2_ids_avx2(a, v, ids, v6, a2) };
    }
    let _ = avx2;
    fan_v6_a2_ids(a, v, ids, v6, a2)
}

avx2_where_available!(
    /// [`edge_vertices`], for a chunk run by another thread.
    fn edge_vertices_avx2 = edge_vertices(
        cubes: &[(u32, u8)],
        field: &[f32],
        dims: [usize; 3],
        levels: [f32; 3],
        spacing_xyz: [f64; 3],
        origin_xyz: [f64; 3],
        rows: &mut [u32],
        row_base: usize,
        first_id: u32,
        emit: impl FnMut([f64; 3], usize, usize, [u32; 3], usize),
    ) -> u32
);

avx2_where_available!(
    /// [`loop_triangles`], for a chunk run by another thread.
    fn loop_triangles_avx2 = loop_triangles(
        cubes: &[(u32, u8)],
        field: &[f32],
        dims: [usize; 3],
        levels: [f32; 3],
        rows: &[u32],
        vertices: &[[f64; 3]],
        centres: &mut Vec<[f64; 3]>,
        triangles: &mut Vec<[u32; 3]>,
        sink: &mut impl LoopSink,
        sources: &mut Option<&mut VertexSources>,
    ) -> ()
);

/// Whether the CPU has AVX2.
fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    return std::arch::is_x86_feature_detected!("avx2");
    #[cfg(not(target_arch = "x86_64"))]
    false
}

/// [`fan_v6_a2_ids`] with each point and edge vector in one 4-lane register (x, y, z, 0).
/// The cross product comes out rotated, n' = b (c.y, c.z, c.x) - (b.y, b.z, b.x) c =
/// (n.z, n.x, n.y): one lane rotation per triangle. The dot product with `a` (rotated alike)
/// and the squared norm are summed side by side in the scalar code's order, `(x + y) + z`,
/// and both totals move in one register. The same IEEE operations in the same order (no
/// fused multiply-add), so the same bits (`avx2_fan_sums_give_the_scalar_fans_bits`).
///
/// # Safety
/// The CPU must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn fan_v6_a2_ids_avx2(a: [f64; 3], v: &[[f64; 3]], ids: &[u32], v6: &mut f64, a2: &mut f64) {
    use std::arch::x86_64::*;
    #[inline(always)]
    fn load(p: &[f64; 3]) -> __m256d {
        // SAFETY: `p` is three readable f64 (two unaligned, one scalar load); AVX2 is
        // enabled in every caller.
        unsafe {
            let xy = _mm_loadu_pd(p.as_ptr());
            let z = _mm_load_sd(p.as_ptr().add(2));
            _mm256_insertf128_pd(_mm256_castpd128_pd256(xy), z, 1)
        }
    }
    /// (y, z, x, 0).
    #[inline(always)]
    fn yzx(u: __m256d) -> __m256d {
        // SAFETY: AVX2 is enabled in every caller.
        unsafe { _mm256_permute4x64_pd(u, 0b11_00_10_01) }
    }
    let av = load(&a);
    // `a` as (z, x, y, 0), to meet n'.
    let ar = _mm256_permute4x64_pd(av, 0b11_01_00_10);
    let mut acc = _mm_set_pd(*a2, *v6);
    let mut b = _mm256_sub_pd(load(&v[ids[0] as usize]), av);
    let mut by = yzx(b);
    for &i in &ids[1..] {
        let c = _mm256_sub_pd(load(&v[i as usize]), av);
        let cy = yzx(c);
        let n = _mm256_sub_pd(_mm256_mul_pd(b, cy), _mm256_mul_pd(by, c));
        // Lanes (z, x, y) of a·n and of n·n, interleaved: lo = (dz, qz, dy, qy), hi = (dx, qx, ..).
        let (d, q) = (_mm256_mul_pd(ar, n), _mm256_mul_pd(n, n));
        let (lo, hi) = (_mm256_unpacklo_pd(d, q), _mm256_unpackhi_pd(d, q));
        // ((x + y) + z) for both: (hi.lo + lo.hi) + lo.lo.
        let s = _mm_add_pd(
            _mm_add_pd(_mm256_castpd256_pd128(hi), _mm256_extractf128_pd(lo, 1)),
            _mm256_castpd256_pd128(lo),
        );
        // (v6 term, sqrt of the squared norm).
        acc = _mm_add_pd(acc, _mm_move_sd(_mm_sqrt_pd(s), s));
        (b, by) = (c, cy);
    }
    *v6 = _mm_cvtsd_f64(acc);
    *a2 = _mm_cvtsd_f64(_mm_unpackhi_pd(acc, acc));
}

/// [`fan_v6_a2`] with the fan's points given by their ids in `v`: the same operations, so
/// the same bits.
#[inline(always)]
fn fan_v6_a2_ids(a: [f64; 3], v: &[[f64; 3]], ids: &[u32], v6: &mut f64, a2: &mut f64) {
    let sub = |p: [f64; 3]| [p[0] - a[0], p[1] - a[1], p[2] - a[2]];
    let mut ub = sub(v[ids[0] as usize]);
    for &i in &ids[1..] {
        let uc = sub(v[i as usize]);
        let n = [ub[1] * uc[2] - ub[2] * uc[1], ub[2] * uc[0] - ub[0] * uc[2], ub[0] * uc[1] - ub[1] * uc[0]];
        *v6 += a[0] * n[0] + a[1] * n[1] + a[2] * n[2];
        *a2 += (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        ub = uc;
    }
}

/// The edge-cache walk: the contour of [`contour_rows`] for any grid (the same triangles,
/// positions, volume, area and components; other vertex ids).
///
/// The cube walk. Per cube: the clamped corner values it needs (from a field clamped once,
/// in one vectorised pass), the ambiguous-face decisions, then the case's loops from
/// fixed-size records; each edge vertex is looked up in one flat per-slab cache at a
/// per-edge offset (x- and y-edges of the two slices by slice parity, z-edges between them),
/// and made there on first use. Cache slots are never cleared: vertex ids grow in walk
/// order, so a slot is valid iff its id was made since the first slab that could have made
/// it (the previous slab for the lower slice's x- and y-edges, else the current one).
/// With `VA`, the volume and area are summed as the triangles are made, and the vertices
/// joined into components by a union–find.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn contour_cached<const VA: bool>(
    field: &[f32],
    inside: &[bool],
    dims: [usize; 3],
    cubes: &[(u32, u8)],
    iso: f32,
    margin: f32,
    spacing_xyz: [f64; 3],
    origin_xyz: [f64; 3],
    mut sources: Option<&mut VertexSources>,
) -> (TriMesh, (f64, f64), usize) {
    let tab = table();
    let [_, ny, nx] = dims;
    let plane = nx * ny;
    let mut mesh = TriMesh::default();
    // About 1.4 vertices and 2.1 triangles per active cube on grain surfaces.
    mesh.vertices.reserve(cubes.len() * 3 / 2 + 8);
    mesh.triangles.reserve(cubes.len() * 9 / 4 + 8);
    if let Some(src) = sources.as_deref_mut() {
        src.edge.reserve(cubes.len() * 3 / 2 + 8);
        src.grid.reserve(cubes.len() * 3 / 2 + 8);
    }
    let (hi, lo) = (iso + margin, iso - margin);
    let mut wb = WALK.with(|c| c.take());
    let mut val = std::mem::take(&mut wb.val);
    val.clear();
    val.extend(field.iter().zip(inside).map(|(&f, &ins)| if ins { f.max(hi) } else { f.min(lo) }));
    let mut cache = std::mem::take(&mut wb.cache);
    // At most 12 vertices per cube plus 4 centres (ids, plus one, must fit above `base`).
    let most = cubes.len() as u64 * 16 + 1;
    if cache.len() < 5 * plane || u64::from(wb.base) + most >= u64::from(u32::MAX) {
        cache.clear();
        cache.resize(5 * plane, 0);
        wb.base = 0;
    }
    let base = wb.base;
    let mut parent = std::mem::take(&mut wb.parent);
    parent.clear();
    if VA {
        parent.reserve(cubes.len() * 3 / 2 + 8);
    }
    // Corner offsets from corner 0, and per edge: its corners, axis, the offset of its lower
    // end in the (x, y) plane and which cache part it uses (0/1: x-/y-edges of the slice of
    // parity p at 2p, 2p + 1; 4: z-edges).
    let coff: [usize; 8] = std::array::from_fn(|c| {
        let o = corner_offset(c);
        o[0] + o[1] * nx + o[2] * plane
    });
    let edge_xy: [usize; 12] = std::array::from_fn(|e| {
        let o = corner_offset(EDGES[e].0);
        o[1] * nx + o[0]
    });
    let edge_dz: [usize; 12] = std::array::from_fn(|e| corner_offset(EDGES[e].0)[2]);
    let axis_of = |e: usize| e / 4;
    // Per edge: its corners' offsets from corner 0, its lower end's grid offset from the
    // cube's, and 1.0 along its axis (0.0 along the others).
    let eca: [usize; 12] = std::array::from_fn(|e| coff[EDGES[e].0]);
    let ecb: [usize; 12] = std::array::from_fn(|e| coff[EDGES[e].1]);
    let egrid: [[u32; 3]; 12] = std::array::from_fn(|e| corner_offset(EDGES[e].0).map(|o| o as u32));
    let eaxis: [[f64; 3]; 12] = std::array::from_fn(|e| std::array::from_fn(|k| f64::from(u8::from(k == axis_of(e)))));
    let mut eoff = [0usize; 12];
    // Per edge: a cache slot holds a vertex of this slab's walk iff its value exceeds this.
    let mut ethr = [0u32; 12];
    let (mut v6, mut a2) = (0.0f64, 0.0f64);
    let mut cur_z = usize::MAX;
    // Vertex count when the current slab's walk began, and the previous slab's.
    let mut slab_start = 0u32;
    // The current cube row: its first grid index and y (z is `cur_z`); cubes come in memory
    // order, so most need no division to find their coordinates.
    let (mut row0, mut cur_y) = (usize::MAX, 0usize);
    let mut ids_buf = [0u32; 12];
    let mut pos = [[0.0f64; 3]; 13];
    for &(lin, case) in cubes {
        let lin = lin as usize;
        if row0 == usize::MAX || lin - row0 >= nx {
            let z = lin / plane;
            cur_y = (lin - z * plane) / nx;
            row0 = z * plane + cur_y * nx;
            if z != cur_z {
                let nv = mesh.vertices.len() as u32;
                // The lower slice's x- and y-edges were made in the previous slab, if that
                // was the slab just below; everything else only from now on.
                let lower = if cur_z != usize::MAX && z == cur_z + 1 { slab_start } else { nv };
                slab_start = nv;
                for e in 0..12 {
                    let (part, first) = if e < 8 {
                        let p = (z + edge_dz[e]) & 1;
                        (2 * p + usize::from(e >= 4), if edge_dz[e] == 0 { lower } else { nv })
                    } else {
                        (4, nv)
                    };
                    eoff[e] = part * plane + edge_xy[e];
                    ethr[e] = base + first;
                }
                cur_z = z;
            }
        }
        let (z, y) = (cur_z, cur_y);
        let x = lin - row0;
        // Grid indices fit in u32 (the cubes' linear indices do).
        let xyz = [x as u32, y as u32, z as u32];
        let rxy = lin - z * plane;
        let c = &val[lin..lin + coff[7] + 1];
        let case = case as usize;
        let mut fc = &tab.flat0[case];
        if fc.na > 0 {
            let mut join = 0usize;
            let (amb, na) = &tab.flat_ambiguous[case];
            for &(fi, ins, outs) in &amb[..*na as usize] {
                let a = (c[coff[ins[0] as usize]] - iso) * (c[coff[ins[1] as usize]] - iso);
                let b = (c[coff[outs[0] as usize]] - iso) * (c[coff[outs[1] as usize]] - iso);
                if a > b {
                    join |= 1 << fi;
                }
            }
            fc = &tab.flat[case * 64 + join];
        }
        let mut start = 0usize;
        for li in 0..fc.n as usize {
            let len = fc.lens[li] as usize;
            let edges = &fc.edges[start..start + len];
            start += len;
            // Each crossed edge of the cube lies on exactly one of its loops (checked by the
            // table test), so no per-cube lookup is needed: only the per-slab cache.
            // The loop's new vertices are made consecutively from `nv0`; `r` is the root
            // of the loop's old vertices' joined sets (none yet: NO_ROOT).
            let nv0 = mesh.vertices.len();
            let mut r = NO_ROOT;
            // Zipped (not indexed by k) so the loop's slots need no bounds checks.
            for ((&e, slot), pk) in edges.iter().zip(ids_buf.iter_mut()).zip(pos.iter_mut()) {
                let e = e as usize;
                let si = eoff[e] + rxy;
                let s = cache[si];
                if s <= ethr[e] {
                    let (oa, ob) = (eca[e], ecb[e]);
                    let (va, vb) = (c[oa], c[ob]);
                    let t = ((iso - va) / (vb - va)).clamp(T_EPS, 1.0 - T_EPS);
                    let (go, m) = (egrid[e], eaxis[e]);
                    let g = [xyz[0] + go[0], xyz[1] + go[1], xyz[2] + go[2]];
                    // The grid point plus t along the edge's axis (plus exactly 0.0 along the
                    // others: the same bits as adding t to that coordinate alone).
                    let tf = t as f64;
                    let p = [g[0] as f64 + tf * m[0], g[1] as f64 + tf * m[1], g[2] as f64 + tf * m[2]];
                    let id = mesh.vertices.len() as u32;
                    cache[si] = base + id + 1;
                    let q = [
                        origin_xyz[0] + p[0] * spacing_xyz[0],
                        origin_xyz[1] + p[1] * spacing_xyz[1],
                        origin_xyz[2] + p[2] * spacing_xyz[2],
                    ];
                    mesh.vertices.push(q);
                    if VA {
                        // Set to the loop's root below.
                        parent.push(0);
                    }
                    *pk = q;
                    if let Some(src) = sources.as_deref_mut() {
                        src.edge.push(((lin + oa) as u32, (lin + ob) as u32));
                        src.grid.push((g, axis_of(e) as u8));
                    }
                    *slot = id;
                } else {
                    let id = s - base - 1;
                    *slot = id;
                    if VA {
                        *pk = mesh.vertices[id as usize];
                        // A vertex hung straight under `r` (a root) is in its set already.
                        if parent[id as usize] != r {
                            let ri = find(&mut parent, id);
                            if r == NO_ROOT {
                                r = ri;
                            } else if ri != r {
                                let (lo, hi) = if r < ri { (r, ri) } else { (ri, r) };
                                parent[hi as usize] = lo;
                                r = lo;
                            }
                        }
                    }
                }
            }
            let ids = &ids_buf[..len];
            let mut root = 0u32;
            if VA {
                // The old vertices' sets were joined (under the smallest root) as they were
                // met; the new vertices hang under that root, or, in a loop of new vertices
                // only, under its first one (a new set).
                root = if r == NO_ROOT { nv0 as u32 } else { r };
                for p in &mut parent[nv0..] {
                    *p = root;
                }
            }
            if fc.centre >> li & 1 == 1 {
                let mut cpos = [0.0; 3];
                for &i in ids {
                    let p = mesh.vertices[i as usize];
                    for k in 0..3 {
                        cpos[k] += p[k] / ids.len() as f64;
                    }
                }
                let ci = mesh.vertices.len() as u32;
                mesh.vertices.push(cpos);
                if VA {
                    // The centre joins its loop's component.
                    parent.push(root);
                }
                if let Some(src) = sources.as_deref_mut() {
                    src.edge.push((u32::MAX, src.loops.len() as u32));
                    src.grid.push(([0; 3], 0));
                    src.loops.push((src.ids.len() as u32, ids.len() as u32));
                    src.ids.extend_from_slice(ids);
                }
                for j in 0..len {
                    mesh.triangles.push([ci, ids[j], ids[(j + 1) % len]]);
                }
                if VA {
                    // The loop closed: (c, p0, p1), ..., (c, p_last, p0).
                    pos[len] = pos[0];
                    fan_v6_a2(cpos, &pos[..len + 1], &mut v6, &mut a2);
                }
            } else {
                for j in 1..len - 1 {
                    mesh.triangles.push([ids[0], ids[j], ids[j + 1]]);
                }
                if VA {
                    fan_v6_a2(pos[0], &pos[1..len], &mut v6, &mut a2);
                }
            }
        }
    }
    let components = if VA { (0..parent.len() as u32).filter(|&v| parent[v as usize] == v).count() } else { 0 };
    wb.base = base + mesh.vertices.len() as u32 + 1;
    wb.val = val;
    wb.cache = cache;
    wb.parent = parent;
    WALK.with(|c| c.set(wb));
    (mesh, (v6 / 6.0, 0.5 * a2), components)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_case_has_closed_loops_and_each_edge_vertex_in_one_loop() {
        let t = table();
        for case in 1..255usize {
            let crossing: Vec<usize> =
                (0..12).filter(|&e| (case >> EDGES[e].0 & 1) != (case >> EDGES[e].1 & 1)).collect();
            let amb_mask: usize = t.ambiguous[case].iter().fold(0, |m, a| m | 1 << a.0);
            for join in 0..64usize {
                if join & !amb_mask != 0 {
                    continue;
                }
                let mut used = [0; 12];
                for l in &t.loops[case * 64 + join] {
                    assert!(l.edges.len() >= 3, "case {case} join {join}: loop {:?}", l.edges);
                    for &e in &l.edges {
                        used[e as usize] += 1;
                    }
                }
                for (e, &u) in used.iter().enumerate() {
                    assert_eq!(u, usize::from(crossing.contains(&e)), "case {case} join {join} edge {e}");
                }
            }
        }
    }

    #[test]
    fn avx2_fan_sums_give_the_scalar_fans_bits() {
        // Random fans of 2 to 12 points over a wide range of magnitudes and signs (and one
        // point repeated: a zero-area triangle): the same volume and area sums, bit for bit,
        // accumulated onto the same running totals.
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        // (On a CPU without AVX2 both sides are the scalar code.)
        for case in 0..400 {
            let scale = [1e-3, 1.0, 37.5, 4.2e3][case % 4];
            let v: Vec<[f64; 3]> = (0..13).map(|_| [next() * scale, next() * scale + 100.0, next() * scale]).collect();
            let n = 2 + case % 11;
            let mut ids: Vec<u32> = (0..n as u32).map(|k| (k * 5 + case as u32) % 13).collect();
            if case % 7 == 0 {
                ids[1] = ids[0];
            }
            let a = [next() * scale, next() * scale, next() * scale - 50.0];
            let (mut v6, mut a2) = (next(), next().abs());
            let (mut w6, mut w2) = (v6, a2);
            fan_v6_a2_ids(a, &v, &ids, &mut v6, &mut a2);
            fan_v6_a2_ids_any(has_avx2(), a, &v, &ids, &mut w6, &mut w2);
            assert_eq!((v6.to_bits(), a2.to_bits()), (w6.to_bits(), w2.to_bits()), "case {case}");
        }
    }

    #[test]
    fn active_cubes_from_row_ranges_match_every_cube_checked() {
        // Sparse random blobs: empty rows, partial rows and full rows all occur.
        let dims = [6, 7, 9];
        let n = dims.iter().product::<usize>();
        let mut state = 12345u64;
        let inside: Vec<bool> = (0..n)
            .map(|i| {
                state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                let (y, z) = ((i / 9) % 7, i / 63);
                (y == 3 && z == 2) || (y > 1 && z > 1 && state >> 61 == 0)
            })
            .collect();
        let [nz, ny, nx] = dims;
        let mut want = Vec::new();
        for z in 0..nz - 1 {
            for y in 0..ny - 1 {
                for x in 0..nx - 1 {
                    let r0 = (z * ny + y) * nx + x;
                    let case = (0..8).fold(0u8, |c, k| {
                        let o = corner_offset(k);
                        c | u8::from(inside[r0 + o[0] + o[1] * nx + o[2] * nx * ny]) << k
                    });
                    if case != 0 && case != 255 {
                        want.push((r0 as u32, case));
                    }
                }
            }
        }
        assert!(!want.is_empty());
        assert_eq!(active_cubes(&inside, dims), want);
    }

    #[test]
    fn active_cubes_near_single_run_ends_match_every_cube_checked() {
        // A rough ball (rows of one run, whose ends shift from row to row) with a few holes
        // and a second blob (rows of two runs), so both the run-end windows and the full
        // scan are used.
        let dims = [14, 15, 33];
        let [nz, ny, nx] = dims;
        let inside: Vec<bool> = (0..nz * ny * nx)
            .map(|i| {
                let (x, y, z) = ((i % nx) as f64, ((i / nx) % ny) as f64, (i / (nx * ny)) as f64);
                let ball =
                    (x - 11.0).powi(2) + (y - 7.0).powi(2) * 1.4 + (z - 6.5).powi(2) < 30.0 + 5.0 * (x * 0.7).sin();
                let hole = (x - 11.0).abs() < 1.0 && (y - 7.0).abs() < 1.0 && z > 6.0;
                let blob = (x - 25.0).powi(2) + (y - 6.0).powi(2) + (z - 8.0).powi(2) < 12.0;
                (ball && !hole) || blob
            })
            .collect();
        let mut ext = vec![(0, 0); nz * ny];
        let mut single = vec![false; nz * ny];
        for r in 0..nz * ny {
            let row = &inside[r * nx..(r + 1) * nx];
            if let Some(lo) = row.iter().position(|&v| v) {
                let hi = nx - row.iter().rev().position(|&v| v).unwrap();
                ext[r] = (lo, hi);
                single[r] = row[lo..hi].iter().all(|&v| v);
            }
        }
        assert!(single.iter().filter(|&&s| s).count() > 20 && ext.iter().zip(&single).any(|(e, &s)| e.0 < e.1 && !s));
        assert_eq!(active_cubes_in(&inside, dims, &ext, Some(&single)), active_cubes(&inside, dims));
    }

    #[test]
    fn walk_buffers_reused_across_grains_of_other_sizes_give_the_same_contour() {
        // The per-thread edge cache is never cleared: slots left by an earlier, larger or
        // smaller grain (and a stamp base about to overflow) must not be taken for vertices.
        let ball = |n: usize, c: f32, r: f32| -> Vec<f32> {
            (0..n * n * n)
                .map(|i| {
                    let (z, y, x) = ((i / (n * n)) as f32, ((i / n) % n) as f32, (i % n) as f32);
                    let d = ((x - c).powi(2) + (y - c * 0.9).powi(2) + (z - c * 1.1).powi(2)).sqrt();
                    (1.0 - d / r).clamp(0.0, 1.0) + 0.05 * (x * 1.7 + y).sin()
                })
                .collect()
        };
        let run = |n: usize, f: &[f32]| {
            let inside: Vec<bool> = f.iter().map(|&v| v > 0.5).collect();
            let dims = [n, n, n];
            let cubes = active_cubes(&inside, dims);
            contour_active_volume_area(f, &inside, dims, &cubes, 0.5, 0.02, [1.0, 1.5, 2.0], [0.0, 1.0, 2.0])
        };
        let (small, big) = (ball(11, 5.2, 7.0), ball(17, 8.1, 11.0));
        std::thread::spawn(move || {
            let first = run(11, &small);
            assert!(first.0.triangles.len() > 100);
            let other = run(17, &big);
            assert_eq!(run(11, &small), first);
            assert_eq!(run(17, &big), other);
            WALK.with(|c| {
                let mut wb = c.take();
                wb.base = u32::MAX - 10;
                c.set(wb);
            });
            assert_eq!(run(11, &small), first, "after the stamp base wrapped");
            assert_eq!(run(17, &big), other);
        })
        .join()
        .unwrap();
    }

    /// Both walks on one grid: the same surface, volume, area and components, and the same
    /// surface again after moving the vertices to other iso-values by their sources.
    fn check_row_walk_against_edge_cache_walk(field: &[f32], dims: [usize; 3], iso: f32) {
        let inside: Vec<bool> = field.iter().map(|&v| v > iso).collect();
        assert!(upper_faces_outside(&inside, dims));
        let cubes = active_cubes(&inside, dims);
        let (sp, o) = ([1.5, 2.0, 2.5], [0.5, -1.0, 3.0]);
        let mut ra = VertexSources::default();
        let mut ca = VertexSources::default();
        let r = contour_rows::<true>(field, &inside, dims, &cubes, iso, 0.02, sp, o, Some(&mut ra));
        let c = contour_cached::<true>(field, &inside, dims, &cubes, iso, 0.02, sp, o, Some(&mut ca));
        assert_same_surface(&r.0, &c.0, "contour");
        assert_eq!((r.1 .0.to_bits(), r.1 .1.to_bits()), (c.1 .0.to_bits(), c.1 .1.to_bits()), "volume, area");
        assert_eq!(r.2, c.2, "components");
        assert_eq!(r.1, r.0.volume_area(), "volume and area summed in triangle order");
        let plain = contour_rows::<false>(field, &inside, dims, &cubes, iso, 0.02, sp, o, None).0;
        assert_eq!(plain, r.0, "with and without volume, area and components");
        let (mut mr, mut mc) = (r.0, c.0);
        for other in [iso - 0.04, iso + 0.03] {
            reposition(&mut mr, &ra, field, &inside, dims, other, 0.02, sp, o);
            reposition(&mut mc, &ca, field, &inside, dims, other, 0.02, sp, o);
            assert_same_surface(&mr, &mc, "moved to another iso-value");
        }
    }

    /// A random small label volume's indicator (a random box of random voxels, more likely
    /// inside near its centre), zero on a one-voxel outer layer, with a random value in
    /// [0, 1] kept on each side of 0.5: thin features and ambiguous faces everywhere.
    fn random_grid(dims: [usize; 3], seed: u64) -> Vec<f32> {
        let [nz, ny, nx] = dims;
        let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        (0..nz * ny * nx)
            .map(|i| {
                let (z, y, x) = (i / (nx * ny), (i / nx) % ny, i % nx);
                let (u, v) = (next(), next());
                let edge = z == 0 || y == 0 || x == 0 || z == nz - 1 || y == ny - 1 || x == nx - 1;
                let d = [(x, nx), (y, ny), (z, nz)]
                    .iter()
                    .map(|&(a, n)| (a as f64 / (n - 1) as f64 - 0.5).abs())
                    .fold(0.0, f64::max);
                let ins = !edge && u < 0.85 - 1.2 * d;
                (if ins { 0.5 + 0.5 * v.max(1e-3) } else { 0.5 * v }) as f32
            })
            .collect()
    }

    /// The chunked contour on random grids tall enough for several chunks (one of them with
    /// an empty chunk between two blobs): the serial walk's mesh, volume, area and component
    /// count, bit for bit, on one thread and on two.
    #[test]
    fn split_contour_gives_the_serial_walks_bits() {
        for seed in 0..5u64 {
            let dims = [37 + seed as usize * 7, 6 + seed as usize % 3, 7 + seed as usize % 4];
            let mut field = random_grid(dims, seed + 100);
            let plane = dims[1] * dims[2];
            if seed == 4 {
                field[16 * plane..34 * plane].fill(0.0);
            }
            let inside: Vec<bool> = field.iter().map(|&v| v > 0.5).collect();
            let cubes = active_cubes(&inside, dims);
            let (sp, o) = ([1.5, 2.0, 2.5], [0.5, -1.0, 3.0]);
            let serial = contour_rows::<true>(&field, &inside, dims, &cubes, 0.5, 0.02, sp, o, None);
            let edge_vertices: usize = cubes
                .iter()
                .map(|&(_, k)| ((k ^ k >> 1) & 1) as usize + ((k ^ k >> 2) & 1) as usize + ((k ^ k >> 4) & 1) as usize)
                .sum();
            assert!(serial.0.vertices.len() > edge_vertices, "seed {seed}: loops with centre points");
            assert!(serial.2 > 1, "seed {seed}: several components");
            for (threads, chunks) in [(1, 2), (2, 2), (2, 3), (2, 7)] {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                let split = pool.install(|| contour_volume_area_split(&field, dims, &cubes, 0.5, 0.02, sp, o, chunks));
                let what = format!("seed {seed}, {threads} threads, {chunks} chunks");
                assert_eq!(split.0, serial.0, "{what}: mesh");
                let bits = |va: (f64, f64)| (va.0.to_bits(), va.1.to_bits());
                assert_eq!(bits(split.1), bits(serial.1), "{what}: volume, area");
                assert_eq!(split.2, serial.2, "{what}: components");
            }
        }
    }

    #[test]
    fn row_walk_gives_the_edge_cache_walks_triangles_on_random_label_grids() {
        for seed in 0..12u64 {
            let dims = [4 + seed as usize % 5, 3 + seed as usize % 4, 5 + (seed as usize * 7) % 6];
            check_row_walk_against_edge_cache_walk(&random_grid(dims, seed), dims, 0.5);
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(24))]
        #[test]
        fn row_walk_gives_the_edge_cache_walks_triangles_proptest(
            nz in 3usize..9, ny in 3usize..9, nx in 3usize..11, seed in 0u64..1_000_000,
        ) {
            check_row_walk_against_edge_cache_walk(&random_grid([nz, ny, nx], seed), [nz, ny, nx], 0.5);
        }
    }

    #[test]
    fn row_walk_gives_the_edge_cache_walks_triangles_on_a_smooth_ball() {
        let n = 15;
        let field: Vec<f32> = (0..n * n * n)
            .map(|i| {
                let (z, y, x) = ((i / (n * n)) as f32, ((i / n) % n) as f32, (i % n) as f32);
                let d = ((x - 7.2).powi(2) + (y - 6.6).powi(2) * 1.3 + (z - 7.0).powi(2)).sqrt();
                (1.0 - d / 10.0).clamp(0.0, 1.0) + 0.04 * (x * 1.3 + y * 0.7).sin()
            })
            .collect();
        check_row_walk_against_edge_cache_walk(&field, [n, n, n], 0.5);
    }

    #[test]
    fn grids_inside_on_an_upper_face_take_the_edge_cache_walk() {
        // Inside on the x = nx - 1 face: the row walk's edge counters would miss the y- and
        // z-edges there, so contour_impl must not take it.
        let dims = [5, 5, 5];
        let field: Vec<f32> =
            (0..125).map(|i| if i % 5 >= 2 && (i / 5) % 5 == 2 && i / 25 == 2 { 1.0 } else { 0.0 }).collect();
        let inside: Vec<bool> = field.iter().map(|&v| v > 0.5).collect();
        assert!(!upper_faces_outside(&inside, dims));
        let cubes = active_cubes(&inside, dims);
        let m = contour_active(&field, &inside, dims, &cubes, 0.5, 0.02, [1.0; 3], [0.0; 3]);
        let c = contour_cached::<false>(&field, &inside, dims, &cubes, 0.5, 0.02, [1.0; 3], [0.0; 3], None).0;
        assert_eq!(m, c);
        assert!(!m.triangles.is_empty());
    }

    #[test]
    fn reposition_moves_vertices_exactly_where_a_fresh_contour_puts_them() {
        // A smooth ball field: its contours at nearby iso-values have no ambiguous faces, so
        // moving the vertices must give a fresh contour's vertices bit for bit.
        let n = 14;
        let c = 6.3f32;
        let field: Vec<f32> = (0..n * n * n)
            .map(|i| {
                let (z, y, x) = ((i / (n * n)) as f32, ((i / n) % n) as f32, (i % n) as f32);
                let d = ((x - c).powi(2) + (y - c).powi(2) + (z - c).powi(2)).sqrt();
                (1.0 - d / 9.0).clamp(0.0, 1.0)
            })
            .collect();
        let inside: Vec<bool> = field.iter().map(|&v| v > 0.5).collect();
        let dims = [n, n, n];
        let cubes = active_cubes(&inside, dims);
        let (sp, o) = ([2.0, 2.0, 2.0], [1.0, -3.0, 0.5]);
        let (mut m, src) = contour_active_with_sources(&field, &inside, dims, &cubes, 0.5, 0.02, sp, o);
        let same = m.clone();
        reposition(&mut m, &src, &field, &inside, dims, 0.5, 0.02, sp, o);
        assert_eq!(m, same, "at the same iso-value nothing moves");
        for iso in [0.46f32, 0.55] {
            reposition(&mut m, &src, &field, &inside, dims, iso, 0.02, sp, o);
            let fresh = contour_active(&field, &inside, dims, &cubes, iso, 0.02, sp, o);
            assert_eq!(m, fresh, "iso {iso}");
        }
    }
}
