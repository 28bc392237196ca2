//! Four plate contacts of tetrahedral blocks at once, one per AVX lane: [`super::evaluate_wall_tet`]
//! on a plane wall (the loading plates touch ~1,500 tetrahedra of the cube every step), with
//! the same IEEE operations in the same order per lane, so each contact gets the scalar path's
//! bits (test `plate_lanes_give_the_scalar_bits`).
//!
//! The scalar overlap branches on how many vertices lie below the plane (a tetrahedron, a
//! wedge or a frustum, `tet_halfspace_overlap`). Here every lane computes one triangular prism
//! (a0, b0, c0; a1, b1, c1) as three tetrahedra, whose corners are picked per lane:
//!
//! | below | a0, b0, c0 | a1, b1, c1 |
//! |---|---|---|
//! | 1 | v₀, v₀, v₀ | c₀₁, c₀₂, c₀₃ |
//! | 2 | v₀, c₀₂, c₀₃ | v₁, c₁₂, c₁₃ |
//! | 3 | v₀, v₁, v₂ | c₀₃, c₁₃, c₂₃ |
//! | 4 | v₀, v₁, v₂ | v₃, v₃, v₃ |
//!
//! with v_s the vertices in the scalar path's order (those below the plane first, each group in
//! index order: a table lookup by the lane's below-mask) and c_st the cut point on edge (s, t).
//! The degenerate tetrahedra of rows 1 and 4 have two equal corners or a zero edge, hence a
//! volume and a moment of exactly zero, and the others are the scalar path's tetrahedra in its
//! order, so the sums are its sums. The rest (the linear law of `wall_response` and
//! `linear_update`) is straight-line arithmetic with masks for its branches. A lane the
//! arithmetic does not cover (a NaN distance, a spin of a millirad or more, which takes the
//! library's sine) runs the scalar path instead.

use super::TetPose;
use crate::contact::LinearState;
use crate::integrate::avx::{
    abs, add, add3, blend as pick, cmp_gt as gt, cmp_lt as lt, cross, div, dot3, ld, mul, neg, scale3, splat, st, sub,
    sub3, V, V3,
};
use crate::wall::{Wall, WallOut, WallShape, WallStiffness};
use std::arch::x86_64::*;

/// Four lanes of f64.
type L = [f64; 4];

/// For each below-mask m (bit k set: vertex k below the plane): the vertices below, then those
/// above, each in index order, as 2-bit indices (slot s in bits 2s, 2s + 1), and the number
/// below as the one-hot bit 8 + nb.
const PERM: [i64; 16] = {
    let mut t = [0i64; 16];
    let mut m = 0;
    while m < 16 {
        let (mut packed, mut slot, mut k) = (0i64, 0, 0);
        while k < 4 {
            if m & (1 << k) != 0 {
                packed |= (k as i64) << (2 * slot);
                slot += 1;
            }
            k += 1;
        }
        let nb = slot;
        k = 0;
        while k < 4 {
            if m & (1 << k) == 0 {
                packed |= (k as i64) << (2 * slot);
                slot += 1;
            }
            k += 1;
        }
        t[m] = packed | (1 << (8 + nb));
        m += 1;
    }
    t
};

/// The lanes' inputs (lane l = contact l).
#[derive(Default)]
struct In {
    /// The body-frame vertices and the pose's rotation matrix (row, column).
    verts: [[L; 3]; 4],
    rm: [[L; 3]; 3],
    x: [L; 3],
    vel: [L; 3],
    omega: [L; 3],
    enclosing_r: L,
    p: [L; 3],
    n: [L; 3],
    wall_v: [L; 3],
    friction: L,
    ratio: L,
    k_const: L,
    e_mod: L,
    /// 1.0 where the wall's stiffness is `Modulus`, 0.0 where `Constant`.
    is_mod: L,
    /// 1.0 where the contact was active.
    active: L,
    n_old: [L; 3],
    s_old: [L; 3],
    nf_old: L,
    e_old: L,
}

/// The lanes' results, and per lane what to do with them.
#[derive(Default)]
struct Out {
    /// 0: the contact below; 1: no overlap (deactivate); 2: run the scalar path.
    status: [u8; 4],
    point: [L; 3],
    area: L,
    depth: L,
    kn: L,
    ks: L,
    nf: L,
    s: [L; 3],
    slipping: L,
    energy: L,
    slip_j: L,
    force: [L; 3],
    torque: [L; 3],
}

/// Whether the wall pass takes [`evaluate_plates_tet4`] (x86-64 with AVX2; `BBM_NO_PLATE_LANES`
/// set, or [`super::allow_plate_lanes`] cleared: the scalar path everywhere, for comparisons).
pub fn available() -> bool {
    ALLOW.load(std::sync::atomic::Ordering::Relaxed) && avx2()
}

/// Cleared by [`super::allow_plate_lanes`] (tests: both paths compared in one process).
pub(crate) static ALLOW: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(true);

/// AVX2 present and the lanes not switched off by `BBM_NO_PLATE_LANES` (checked once).
fn avx2() -> bool {
    static OK: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *OK.get_or_init(|| std::arch::is_x86_feature_detected!("avx2") && std::env::var_os("BBM_NO_PLATE_LANES").is_none())
}

/// [`super::evaluate_wall_tet`] for up to four (state, wall, block) triples at once (`st` and
/// `w` of one length, 1 to 4; `body(l)` the block of lane l), the same bits per contact. Walls
/// that are not planes take the scalar path. The caller checks [`available`].
pub fn evaluate_plates_tet4<'a>(
    st: &mut [&mut LinearState],
    w: &[&Wall],
    body: impl Fn(usize) -> TetPose<'a>,
    dt: f64,
) -> [WallOut; 4] {
    let n = st.len();
    assert!((1..=4).contains(&n) && w.len() == n, "plate lanes take 1 to 4 contacts");
    assert!(avx2(), "plate lanes need AVX2");
    let mut inp = In::default();
    for l in 0..4 {
        // padding lanes repeat lane 0 (their results are dropped)
        let j = if l < n { l } else { 0 };
        let (s, w, b) = (&*st[j], w[j], &body(j));
        assert!(b.verts.len() == 4, "plate lanes take tetrahedra");
        for (k, v) in b.verts.iter().enumerate() {
            for c in 0..3 {
                inp.verts[k][c][l] = v[c];
            }
        }
        for r in 0..3 {
            for c in 0..3 {
                inp.rm[r][c][l] = b.rotation[(r, c)];
            }
        }
        let (p, nn) = match w.shape {
            WallShape::Plane { point, normal } => (point.coords, normal),
            // never read: the lane runs the scalar path
            WallShape::Cylinder { axis_point, axis, .. } => (axis_point.coords, axis),
        };
        for c in 0..3 {
            inp.x[c][l] = b.centroid[c];
            inp.vel[c][l] = b.velocity[c];
            inp.omega[c][l] = b.omega[c];
            inp.p[c][l] = p[c];
            inp.n[c][l] = nn[c];
            inp.wall_v[c][l] = w.velocity[c];
            inp.n_old[c][l] = s.normal[c];
            inp.s_old[c][l] = s.shear_force_n[c];
        }
        inp.enclosing_r[l] = b.enclosing_radius_m;
        inp.friction[l] = w.friction;
        inp.ratio[l] = w.stiffness_ratio;
        match w.stiffness {
            WallStiffness::Constant(k) => inp.k_const[l] = k,
            WallStiffness::Modulus(e) => {
                inp.e_mod[l] = e;
                inp.is_mod[l] = 1.0;
            }
        }
        inp.active[l] = if s.active { 1.0 } else { 0.0 };
        inp.nf_old[l] = s.normal_force_n;
        inp.e_old[l] = s.energy_j;
    }
    let mut out = Out::default();
    // SAFETY: AVX2 is present (`available`); AVX-512F/VL where `evex` says so
    unsafe {
        if crate::bond::simd::evex() {
            lanes_evex(&inp, &mut out, dt)
        } else {
            lanes_avx2(&inp, &mut out, dt)
        }
    }
    let mut res = [WallOut::default(); 4];
    for l in 0..n {
        let plane = matches!(w[l].shape, WallShape::Plane { .. });
        let s = &mut *st[l];
        res[l] = match out.status[l] {
            _ if !plane => super::evaluate_wall_tet(s, w[l], &body(l).world(), dt),
            1 => WallOut { residual_j: s.deactivate(), ..WallOut::default() },
            2 => super::evaluate_wall_tet(s, w[l], &body(l).world(), dt),
            _ => {
                let v3 = |a: &[L; 3]| nalgebra::Vector3::new(a[0][l], a[1][l], a[2][l]);
                *s = LinearState {
                    active: true,
                    normal: v3(&inp.n),
                    point: v3(&out.point).into(),
                    area_m2: out.area[l],
                    overlap_m: out.depth[l],
                    kn_n_per_m: out.kn[l],
                    ks_n_per_m: out.ks[l],
                    normal_force_n: out.nf[l],
                    shear_force_n: v3(&out.s),
                    slipping: out.slipping[l] != 0.0,
                    energy_j: out.energy[l],
                };
                WallOut {
                    force_on_block: v3(&out.force),
                    torque_on_block: v3(&out.torque),
                    slip_j: out.slip_j[l],
                    residual_j: 0.0,
                    k_normal: out.kn[l],
                    k_shear: out.ks[l],
                }
            }
        };
    }
    res
}

#[target_feature(enable = "avx,avx2")]
unsafe fn lanes_avx2(inp: &In, out: &mut Out, dt: f64) {
    lanes(inp, out, dt)
}

/// The same source with 32 registers (fewer spills).
#[target_feature(enable = "avx,avx2,avx512f,avx512vl")]
unsafe fn lanes_evex(inp: &In, out: &mut Out, dt: f64) {
    lanes(inp, out, dt)
}

#[inline(always)]
unsafe fn ld3(a: &[L; 3]) -> V3 {
    [ld(&a[0]), ld(&a[1]), ld(&a[2])]
}
#[inline(always)]
unsafe fn st3(a: &mut [L; 3], v: V3) {
    st(&mut a[0], v[0]);
    st(&mut a[1], v[1]);
    st(&mut a[2], v[2]);
}
/// `b` where the mask's lane is set, else `a` (`m` an all-ones / zero compare result or any
/// vector whose sign bit selects).
#[inline(always)]
unsafe fn pick3(a: V3, b: V3, m: V) -> V3 {
    [pick(a[0], b[0], m), pick(a[1], b[1], m), pick(a[2], b[2], m)]
}
/// Bit 63 − SH of each lane of `p` moved into the sign bit (a mask for [`pick`]).
#[inline(always)]
unsafe fn bit<const SH: i32>(p: __m256i) -> V {
    _mm256_castsi256_pd(_mm256_slli_epi64::<SH>(p))
}
/// `f64::max(a, 0.0)` per lane (0 for a NaN).
#[inline(always)]
unsafe fn max0(a: V) -> V {
    _mm256_max_pd(a, splat(0.0))
}
#[inline(always)]
unsafe fn movemask(m: V) -> i32 {
    _mm256_movemask_pd(m)
}

/// Slot s's vertex relative to `r` and its distance, picked per lane by the slot index's two
/// bits (`b0`: bit 0, `b1`: bit 1).
#[inline(always)]
unsafe fn slot(v: &[V3; 4], d: &[V; 4], r: V3, b0: V, b1: V) -> (V3, V) {
    let lo = (pick3(v[0], v[1], b0), pick(d[0], d[1], b0));
    let hi = (pick3(v[2], v[3], b0), pick(d[2], d[3], b0));
    (sub3(pick3(lo.0, hi.0, b1), r), pick(lo.1, hi.1, b1))
}

/// The cut point on slot edge (i, j): u_i + (u_j − u_i)·(d_i / (d_i − d_j)) (`plate`'s `cut`).
#[inline(always)]
unsafe fn cut_point(u: &[V3; 4], d: &[V; 4], i: usize, j: usize) -> V3 {
    add3(u[i], scale3(sub3(u[j], u[i]), div(d[i], sub(d[i], d[j]))))
}

/// The table's corner for the lane's count below (`is1`..`is3` its masks; 4 where none is set).
#[inline(always)]
unsafe fn by_count(x1: V3, x2: V3, x3: V3, x4: V3, is1: V, is2: V, is3: V) -> V3 {
    pick3(pick3(pick3(x4, x1, is1), x2, is2), x3, is3)
}

/// Volume ≥ 0 and first moment of the tetrahedron (a, b, c, d) added into `vol`, `mom`
/// (`plate::add_tet`).
#[inline(always)]
unsafe fn add_tet(a: V3, b: V3, c: V3, d: V3, vol: &mut V, mom: &mut V3) {
    let v = abs(mul(dot3(sub3(b, a), cross(sub3(c, a), sub3(d, a))), splat(1.0 / 6.0)));
    *vol = add(*vol, v);
    *mom = add3(*mom, scale3(add3(add3(add3(a, b), c), d), mul(splat(0.25), v)));
}

#[inline(always)]
unsafe fn lanes(inp: &In, out: &mut Out, dt: f64) {
    let n = ld3(&inp.n);
    let p = ld3(&inp.p);
    // the world vertices rm·v + x (nalgebra's matrix–vector product: column by column)
    let x = ld3(&inp.x);
    let rm = [ld3(&inp.rm[0]), ld3(&inp.rm[1]), ld3(&inp.rm[2])];
    let mut v = [[splat(0.0); 3]; 4];
    for (vk, body) in v.iter_mut().zip(&inp.verts) {
        let b = ld3(body);
        for c in 0..3 {
            vk[c] = add(add(add(mul(rm[c][0], b[0]), mul(rm[c][1], b[1])), mul(rm[c][2], b[2])), x[c]);
        }
    }
    // ---- tet_halfspace_overlap ----
    let d0 = dot3(n, p);
    let d = [sub(dot3(n, v[0]), d0), sub(dot3(n, v[1]), d0), sub(dot3(n, v[2]), d0), sub(dot3(n, v[3]), d0)];
    // the deepest vertex, the first of the smallest distances
    let (mut min_d, mut r) = (d[0], v[0]);
    for k in 1..4 {
        let m = lt(d[k], min_d);
        min_d = pick(min_d, d[k], m);
        r = pick3(r, v[k], m);
    }
    let nan = _mm256_or_pd(_mm256_cmp_pd::<_CMP_UNORD_Q>(d[0], d[1]), _mm256_cmp_pd::<_CMP_UNORD_Q>(d[2], d[3]));
    let no_overlap = _mm256_cmp_pd::<_CMP_GE_OQ>(min_d, splat(0.0));
    // the below-mask per lane, its slot order and count
    let zero = splat(0.0);
    let mut m = _mm256_setzero_si256();
    for (k, &dk) in d.iter().enumerate() {
        m = _mm256_or_si256(m, _mm256_and_si256(_mm256_castpd_si256(lt(dk, zero)), _mm256_set1_epi64x(1 << k)));
    }
    let packed = _mm256_i64gather_epi64::<8>(PERM.as_ptr(), m);
    // slot s's vertex (relative to r) and distance: two levels of picks by the index's bits
    let s0 = slot(&v, &d, r, bit::<63>(packed), bit::<62>(packed));
    let s1 = slot(&v, &d, r, bit::<61>(packed), bit::<60>(packed));
    let s2 = slot(&v, &d, r, bit::<59>(packed), bit::<58>(packed));
    let s3 = slot(&v, &d, r, bit::<57>(packed), bit::<56>(packed));
    let (u, du) = ([s0.0, s1.0, s2.0, s3.0], [s0.1, s1.1, s2.1, s3.1]);
    // cut point on slot edge (i, j): u_i + (u_j − u_i)·(d_i / (d_i − d_j))
    let (c01, c02, c03) = (cut_point(&u, &du, 0, 1), cut_point(&u, &du, 0, 2), cut_point(&u, &du, 0, 3));
    let (c12, c13, c23) = (cut_point(&u, &du, 1, 2), cut_point(&u, &du, 1, 3), cut_point(&u, &du, 2, 3));
    let (is1, is2, is3) = (bit::<{ 63 - 9 }>(packed), bit::<{ 63 - 10 }>(packed), bit::<{ 63 - 11 }>(packed));
    // the table's corner per count (4 below unless one of the masks says otherwise)
    let a0 = u[0];
    let b0 = by_count(u[0], c02, u[1], u[1], is1, is2, is3);
    let cc0 = by_count(u[0], c03, u[2], u[2], is1, is2, is3);
    let a1 = by_count(c01, u[1], c03, u[3], is1, is2, is3);
    let b1 = by_count(c02, c12, c13, u[3], is1, is2, is3);
    let cc1 = by_count(c03, c13, c23, u[3], is1, is2, is3);
    let (mut vol, mut mom) = (zero, [zero; 3]);
    add_tet(a0, b0, cc0, a1, &mut vol, &mut mom);
    add_tet(b0, cc0, a1, b1, &mut vol, &mut mom);
    add_tet(cc0, a1, b1, cc1, &mut vol, &mut mom);
    let empty = _mm256_or_pd(no_overlap, _mm256_cmp_pd::<_CMP_NGT_UQ>(vol, zero));
    let c = add3(r, [div(mom[0], vol), div(mom[1], vol), div(mom[2], vol)]);
    // ---- wall_response ----
    let depth = neg(min_d);
    let area = div(vol, depth);
    let kn = pick(ld(&inp.k_const), div(mul(area, ld(&inp.e_mod)), ld(&inp.enclosing_r)), gt(ld(&inp.is_mod), zero));
    let ks = div(kn, ld(&inp.ratio));
    let omega = ld3(&inp.omega);
    let vb = add3(ld3(&inp.vel), cross(omega, sub3(c, x)));
    let dtv = splat(dt);
    let du_ = scale3(sub3(vb, ld3(&inp.wall_v)), dtv);
    let spin = mul(mul(splat(0.5), dot3(omega, n)), dtv);
    // ---- linear_update ----
    let was_active = gt(ld(&inp.active), zero);
    let (n_old, s_old) = (ld3(&inp.n_old), ld3(&inp.s_old));
    // rotate_minimal(S, n_old, n)
    let k = cross(n_old, n);
    let cm = dot3(n_old, n);
    let flip = _mm256_cmp_pd::<_CMP_LE_OQ>(cm, splat(-1.0 + 1e-12));
    let turned = add3(add3(scale3(s_old, cm), cross(k, s_old)), scale3(k, div(dot3(k, s_old), add(splat(1.0), cm))));
    let s1v = pick3(turned, [neg(s_old[0]), neg(s_old[1]), neg(s_old[2])], flip);
    // rotate_about(s, n, spin): small_sin_cos's Taylor terms (|spin| < 1e-3; else the scalar path)
    let p2 = mul(spin, spin);
    let sn = mul(spin, sub(splat(1.0), mul(mul(p2, splat(1.0 / 6.0)), sub(splat(1.0), mul(p2, splat(1.0 / 20.0))))));
    let cs = sub(splat(1.0), mul(mul(splat(0.5), p2), sub(splat(1.0), mul(p2, splat(1.0 / 12.0)))));
    let spun =
        add3(add3(scale3(s1v, cs), scale3(cross(n, s1v), sn)), scale3(n, mul(dot3(n, s1v), sub(splat(1.0), cs))));
    let still = _mm256_cmp_pd::<_CMP_EQ_OQ>(spin, zero);
    let big_spin = _mm256_andnot_pd(still, _mm256_cmp_pd::<_CMP_NLT_UQ>(abs(spin), splat(1e-3)));
    let s2v = pick3(spun, s1v, still);
    let s_rot = pick3([zero; 3], sub3(s2v, scale3(n, dot3(n, s2v))), was_active);
    let nf = max0(mul(kn, depth));
    let dus = sub3(du_, scale3(n, dot3(n, du_)));
    let trial = sub3(s_rot, scale3(dus, ks));
    let limit = mul(ld(&inp.friction), nf);
    let tn = _mm256_sqrt_pd(dot3(trial, trial));
    let slipping = gt(tn, limit);
    let scaled = pick3(trial, scale3(trial, div(limit, tn)), gt(tn, zero));
    let s_new = pick3(trial, scaled, slipping);
    let slip_on = _mm256_and_pd(slipping, gt(ks, zero));
    let ds = sub3(s_new, s_rot);
    let du_slip = pick3([zero; 3], add3(dus, [div(ds[0], ks), div(ds[1], ks), div(ds[2], ks)]), slip_on);
    let slip_j = pick(zero, max0(mul(splat(-0.5), dot3(add3(s_rot, s_new), du_slip))), slip_on);
    let elastic = sub3(dus, du_slip);
    let e_on = sub(
        sub(ld(&inp.e_old), mul(mul(splat(0.5), add(ld(&inp.nf_old), nf)), dot3(n, du_))),
        mul(splat(0.5), dot3(add3(s_rot, s_new), elastic)),
    );
    let e_new = sub(mul(mul(splat(0.5), nf), max0(depth)), mul(splat(0.5), dot3(s_new, elastic)));
    let energy = pick(e_new, e_on, was_active);
    let force = add3(scale3(n, nf), s_new);
    let torque = cross(sub3(c, x), force);
    // ---- out ----
    let (mn, me, mb) = (movemask(nan), movemask(empty), movemask(_mm256_and_pd(big_spin, was_active)));
    for l in 0..4 {
        out.status[l] = if (mn >> l) & 1 != 0 {
            2
        } else if (me >> l) & 1 != 0 {
            1
        } else if (mb >> l) & 1 != 0 {
            2
        } else {
            0
        };
    }
    st3(&mut out.point, c);
    st(&mut out.area, area);
    st(&mut out.depth, depth);
    st(&mut out.kn, kn);
    st(&mut out.ks, ks);
    st(&mut out.nf, nf);
    st3(&mut out.s, s_new);
    st(&mut out.slipping, _mm256_and_pd(slipping, splat(1.0)));
    st(&mut out.energy, energy);
    st(&mut out.slip_j, slip_j);
    st3(&mut out.force, force);
    st3(&mut out.torque, torque);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wall::WallRole;
    use nalgebra::{Matrix3, Point3, UnitQuaternion, Vector3};
    use proptest::prelude::*;

    /// Every f64 of a state and an output, as bits (NaN-safe, −0 ≠ +0).
    fn bits(s: &LinearState, o: &WallOut) -> Vec<u64> {
        let mut v: Vec<f64> = Vec::new();
        v.extend(s.normal.iter());
        v.extend(s.point.coords.iter());
        v.extend([s.area_m2, s.overlap_m, s.kn_n_per_m, s.ks_n_per_m, s.normal_force_n, s.energy_j]);
        v.extend(s.shear_force_n.iter());
        v.extend(o.force_on_block.iter());
        v.extend(o.torque_on_block.iter());
        v.extend([o.slip_j, o.residual_j, o.k_normal, o.k_shear]);
        let mut b: Vec<u64> = v.iter().map(|x| x.to_bits()).collect();
        b.extend([s.active as u64, s.slipping as u64]);
        b
    }

    /// One random plate contact: a tetrahedron (body-frame vertices, pose), a plane cutting it at
    /// a chosen fraction of its extent along the normal (below 0 and above 1: no overlap or the
    /// whole block), and a prior state.
    #[derive(Debug, Clone)]
    struct Case {
        verts: [Point3<f64>; 4],
        rm: Matrix3<f64>,
        x: Point3<f64>,
        vel: Vector3<f64>,
        omega: Vector3<f64>,
        wall: Wall,
        st: LinearState,
    }

    fn case() -> impl Strategy<Value = Case> {
        let v3 = |r: f64| (-r..r, -r..r, -r..r).prop_map(|(a, b, c)| Vector3::new(a, b, c));
        (
            [v3(1e-4), v3(1e-4), v3(1e-4), v3(1e-4)],
            (v3(3.0), v3(1.0), -0.3..1.3f64),
            (v3(0.05), v3(1e3), prop::bool::ANY, prop::bool::ANY),
            (prop::bool::ANY, 0.0..2.0f64, v3(1.0), v3(2.0), 0.0..1e-3f64, -1e-9..1e-9f64),
            (prop::bool::ANY, 0..12usize),
        )
            .prop_map(
                |(
                    vs,
                    (axis, nrm, level),
                    (vel, omega, plate_like, modulus),
                    (active, mu, s_old, n_turn, nf, e),
                    (big_spin, kuhn),
                )| {
                    // kuhn < 6: a Kuhn tetrahedron of an axis-aligned cube on an axis-aligned plate, as
                    // the meshed cube's blocks sit on the plates: ties among the vertex distances
                    let (verts, rm, n) = if kuhn < 6 {
                        let c = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [1.0, 1.0, 1.0]];
                        let verts = c.map(|p| Point3::new(p[kuhn % 3], p[(kuhn + 1) % 3], p[(kuhn + 2) % 3]) * 1e-4);
                        let n = Vector3::ith(kuhn % 3, if kuhn < 3 { 1.0 } else { -1.0 });
                        (verts, Matrix3::identity(), n)
                    } else {
                        let rm = UnitQuaternion::from_scaled_axis(axis).to_rotation_matrix().into_inner();
                        (vs.map(Point3::from), rm, if nrm.norm() < 1e-3 { Vector3::z() } else { nrm.normalize() })
                    };
                    // levels at the vertices themselves, too (a vertex on the plane)
                    let level = if kuhn == 6 { (level * 4.0).round() / 3.0 } else { level };
                    let x = Point3::new(1e-3, -2e-3, 5e-4);
                    let world: Vec<Point3<f64>> =
                        verts.iter().map(|v| Point3::from(rm * v.coords + x.coords)).collect();
                    let ds: Vec<f64> = world.iter().map(|w| n.dot(&w.coords)).collect();
                    let (lo, hi) = ds.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, &d| (a.0.min(d), a.1.max(d)));
                    // the plane at the level's fraction of the extent (the solid below it)
                    let point = Point3::from(n * (lo + level * (hi - lo)));
                    // a spin of about a millirad per step in some cases (the scalar path's lanes)
                    let omega = if big_spin { omega * 1e3 } else { omega };
                    let stiffness = if modulus { WallStiffness::Modulus(7e10) } else { WallStiffness::Constant(3e6) };
                    let wall = Wall {
                        name: "plate".into(),
                        role: WallRole::BottomPlate,
                        shape: WallShape::Plane { point, normal: n },
                        velocity: if plate_like { n * 0.035 } else { Vector3::zeros() },
                        friction: mu,
                        stiffness,
                        stiffness_ratio: 2.0,
                    };
                    let n_old = (n + n_turn * 1e-4).normalize();
                    let st = LinearState {
                        active,
                        normal: n_old,
                        shear_force_n: s_old - n_old * n_old.dot(&s_old),
                        normal_force_n: nf,
                        energy_j: e,
                        ..LinearState::default()
                    };
                    Case { verts, rm, x, vel, omega, wall, st }
                },
            )
    }

    fn pose(c: &Case) -> TetPose<'_> {
        TetPose {
            verts: &c.verts,
            rotation: &c.rm,
            centroid: c.x,
            velocity: c.vel,
            omega: c.omega,
            enclosing_radius_m: 1.7e-4,
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(400))]
        /// Each lane gets the scalar path's state and output bit for bit, for one to four
        /// contacts (every count below the plane, no overlap, the whole block; active or new
        /// contacts, sticking or slipping, constant or modulus stiffness, the large-spin lanes).
        #[test]
        fn plate_lanes_give_the_scalar_bits(cases in prop::collection::vec(case(), 1..=4), dt in 1e-9..1e-6f64) {
            prop_assume!(available());
            let mut want = Vec::new();
            for c in &cases {
                let mut s = c.st;
                let o = super::super::evaluate_wall_tet(&mut s, &c.wall, &pose(c).world(), dt);
                want.push(bits(&s, &o));
            }
            let mut sts: Vec<LinearState> = cases.iter().map(|c| c.st).collect();
            let mut refs: Vec<&mut LinearState> = sts.iter_mut().collect();
            let ws: Vec<&Wall> = cases.iter().map(|c| &c.wall).collect();
            let out = evaluate_plates_tet4(&mut refs, &ws, |l| pose(&cases[l]), dt);
            for l in 0..cases.len() {
                prop_assert_eq!(&bits(&sts[l], &out[l]), &want[l], "lane {}", l);
            }
        }
    }

    /// The table: slot order below-first in index order, and the count's bit.
    #[test]
    fn perm_table_is_the_scalar_partition() {
        for (m, &p) in PERM.iter().enumerate() {
            let slots: Vec<usize> = (0..4).map(|s| ((p >> (2 * s)) & 3) as usize).collect();
            let mut want: Vec<usize> = (0..4).filter(|k| m & (1 << k) != 0).collect();
            let nb = want.len();
            want.extend((0..4).filter(|k| m & (1 << k) == 0));
            assert_eq!(slots, want, "mask {m:04b}");
            assert_eq!(p >> 8, 1 << nb, "mask {m:04b}");
        }
    }
}
