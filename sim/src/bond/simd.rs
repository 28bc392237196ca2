//! Four intact bonds at a time with explicit AVX2 intrinsics: the contact loop's bonded step
//! (`bond_step` + `bond_step_linear` in sim/src/model.rs: geometry from the rotation-matrix
//! caches, kinematics, the bond law, the linear part in parallel on the bonded face, and the
//! forces, torques and time-step stiffnesses of the scatter record) as lane arithmetic.
//!
//! **Same bits as the scalar path.** Each lane performs the scalar code's IEEE operations in
//! the same order (nalgebra's 3 × 3 product is ((m₀x₀ + m₁x₁) + m₂x₂), its dot product
//! (a₀b₀ + a₁b₁) + a₂b₂, `normalize` a division by the norm, `v / s` a division per
//! component), with no fused multiply-add (AVX2 without FMA; Rust never contracts). Every
//! branch of the scalar law (tilt, twirl, the strength check, the linear part's
//! active/compressed/slipping cases, the lever-arm cap) is a select between both computed
//! results. The one call that is not lane arithmetic, the library `sin_cos` for a mean spin
//! of 1e-3 rad or more in one step, is made per lane by [`super::small_sin_cos`] itself.
//!
//! **Loads.** The inputs are read where they live, with `vgatherqpd` (one instruction per four
//! lanes): the bodies' position, velocity and angular velocity from the `Body` records, the
//! rotation matrices from the engine's per-body cache, the radii from the shapes, and the bond's
//! constants, body-frame geometry and state and the linear part's state from the contact records
//! (no copies into buffers: the earlier `[f64; 4]` attempt, docs/bench/sim.md "Fifth round",
//! lost what it gained in building the lanes). Results are written back per lane into the contact
//! records and into [`BondOut`] (the scatter values and energy terms, which the contact loop
//! adds in contact order).

#![cfg(target_arch = "x86_64")]

use super::{small_sin_cos, BreakMode};
use crate::body::Shape;
use crate::contact::{BreakEvent, Contact, LinearParams, LinearState};
use crate::model::Body;
use nalgebra::{Matrix3, Point3, Vector3};
use std::arch::x86_64::*;

/// What one intact bond hands back to the contact loop: its scatter values and energy terms.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct BondOut {
    pub force_on_b: Vector3<f64>,
    pub torque_on_a: Vector3<f64>,
    pub torque_on_b: Vector3<f64>,
    pub k_tr: Vector3<f64>,
    pub k_rot_a: Vector3<f64>,
    pub k_rot_b: Vector3<f64>,
    /// Slip dissipation of the linear part, J.
    pub slip_j: f64,
    /// Energy left by a linear part that closed, J (with the linear part on bonded faces).
    pub residual_j: f64,
    /// Without the linear part on bonded faces: the residual of an active linear state that the
    /// bonded path deactivates first.
    pub residual_first_j: Option<f64>,
    /// Strain energy of the linear part after the step, J.
    pub strain_j: f64,
    /// Strain energy of the bond after the step, J.
    pub bond_strain_j: f64,
    pub broke: Option<BreakEvent>,
}

/// The data every bond of one pass reads besides its contact record.
pub(crate) struct Pass<'a> {
    pub bodies: &'a [Body],
    pub rotm: &'a [Matrix3<f64>],
    pub shapes: &'a [Shape],
    pub dt_s: f64,
    /// The linear part in parallel on bonded faces (`active_on_bonded_faces`), or none.
    pub lob: Option<&'a LinearParams>,
}

/// Whether this CPU runs [`step_bonds`] (AVX2).
pub(crate) fn available() -> bool {
    std::arch::is_x86_feature_detected!("avx2")
}

/// Byte offset of `field` inside `base`.
fn off<T, F>(base: &T, field: &F) -> usize {
    field as *const F as usize - base as *const T as usize
}

/// Byte offsets of the fields the kernel reads, inside their records.
#[derive(Clone, Copy)]
struct Offsets {
    // contact record: the bond
    pia: usize,
    pib: usize,
    nia: usize,
    nib: usize,
    normal: usize,
    fnorm: usize,
    shear: usize,
    twist: usize,
    bend: usize,
    kn: usize,
    ks: usize,
    kt: usize,
    kb: usize,
    inv_area: usize,
    r_over_i: usize,
    r_over_j: usize,
    tensile: usize,
    shear_strength: usize,
    half_inv_k: usize,
    face: usize,
    // contact record: the linear part
    l_normal: usize,
    l_overlap: usize,
    l_fnorm: usize,
    l_shear: usize,
    l_energy: usize,
    // body record
    b_x: usize,
    b_v: usize,
    b_w: usize,
    // shape record
    s_enc: usize,
    s_bound: usize,
}

impl Offsets {
    fn new(c: &Contact, body: &Body, shape: &Shape) -> Offsets {
        let b = c.bond.as_ref().expect("an intact bond");
        let l = &c.linear;
        Offsets {
            pia: off(c, &b.point_in_a),
            pib: off(c, &b.point_in_b),
            nia: off(c, &b.normal_in_a),
            nib: off(c, &b.normal_in_b),
            normal: off(c, &b.normal),
            fnorm: off(c, &b.normal_force_n),
            shear: off(c, &b.shear_force_n),
            twist: off(c, &b.twist_moment_nm),
            bend: off(c, &b.bending_moment_nm),
            kn: off(c, &b.k_normal_n_per_m),
            ks: off(c, &b.k_shear_n_per_m),
            kt: off(c, &b.k_twist_nm_per_rad),
            kb: off(c, &b.k_bend_nm_per_rad),
            inv_area: off(c, &b.inv_area),
            r_over_i: off(c, &b.r_over_i),
            r_over_j: off(c, &b.r_over_j),
            tensile: off(c, &b.tensile_strength_pa),
            shear_strength: off(c, &b.shear_strength_pa),
            half_inv_k: off(c, &b.half_inv_k),
            face: off(c, &b.face_area_m2),
            l_normal: off(c, &l.normal),
            l_overlap: off(c, &l.overlap_m),
            l_fnorm: off(c, &l.normal_force_n),
            l_shear: off(c, &l.shear_force_n),
            l_energy: off(c, &l.energy_j),
            b_x: off(body, &body.pose.translation.vector),
            b_v: off(body, &body.velocity),
            b_w: off(body, &body.omega),
            s_enc: off(shape, &shape.enclosing_radius_m),
            s_bound: off(shape, &shape.bounding_radius_m),
        }
    }
}

type D = __m256d;

/// Three lanes-vectors: x, y, z of four bonds.
#[derive(Clone, Copy)]
struct V3 {
    x: D,
    y: D,
    z: D,
}

// ---- lane primitives (each one IEEE operation per lane, as the scalar code) ----

#[inline]
#[target_feature(enable = "avx2")]
unsafe fn splat(x: f64) -> D {
    _mm256_set1_pd(x)
}
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn add(a: D, b: D) -> D {
    _mm256_add_pd(a, b)
}
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn sub(a: D, b: D) -> D {
    _mm256_sub_pd(a, b)
}
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn mul(a: D, b: D) -> D {
    _mm256_mul_pd(a, b)
}
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn div(a: D, b: D) -> D {
    _mm256_div_pd(a, b)
}
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn sqrt(a: D) -> D {
    _mm256_sqrt_pd(a)
}
/// −a (sign flip, exact like the scalar negation).
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn neg(a: D) -> D {
    _mm256_xor_pd(a, _mm256_set1_pd(-0.0))
}
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn abs(a: D) -> D {
    _mm256_andnot_pd(_mm256_set1_pd(-0.0), a)
}
/// `a.max(0.0)`: a NaN gives 0, as `f64::max`.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn max0(a: D) -> D {
    _mm256_max_pd(a, _mm256_setzero_pd())
}
/// `a.max(b)` with `f64::max`'s NaN rule (the other argument).
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn fmax(a: D, b: D) -> D {
    let m = _mm256_max_pd(a, b); // b where either is NaN
    _mm256_blendv_pd(m, a, _mm256_cmp_pd::<_CMP_UNORD_Q>(b, b))
}
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn gt(a: D, b: D) -> D {
    _mm256_cmp_pd::<_CMP_GT_OQ>(a, b)
}
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn le(a: D, b: D) -> D {
    _mm256_cmp_pd::<_CMP_LE_OQ>(a, b)
}
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn lt(a: D, b: D) -> D {
    _mm256_cmp_pd::<_CMP_LT_OQ>(a, b)
}
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn eq(a: D, b: D) -> D {
    _mm256_cmp_pd::<_CMP_EQ_OQ>(a, b)
}
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn and(a: D, b: D) -> D {
    _mm256_and_pd(a, b)
}
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn or(a: D, b: D) -> D {
    _mm256_or_pd(a, b)
}
/// `!a & b`.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn andnot(a: D, b: D) -> D {
    _mm256_andnot_pd(a, b)
}
/// `if m { a } else { b }` per lane.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn sel(m: D, a: D, b: D) -> D {
    _mm256_blendv_pd(b, a, m)
}
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn mask_bits(m: D) -> i32 {
    _mm256_movemask_pd(m)
}
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn lanes(a: D) -> [f64; 4] {
    let mut out = [0.0; 4];
    _mm256_storeu_pd(out.as_mut_ptr(), a);
    out
}
/// One f64 field at byte offset `off` from `base` plus each lane's byte index.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn gather(base: *const u8, off: usize, idx: __m256i) -> D {
    _mm256_i64gather_pd::<1>(base.add(off) as *const f64, idx)
}
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn gather3(base: *const u8, off: usize, idx: __m256i) -> V3 {
    V3 { x: gather(base, off, idx), y: gather(base, off + 8, idx), z: gather(base, off + 16, idx) }
}

#[inline]
#[target_feature(enable = "avx2")]
unsafe fn vadd(a: V3, b: V3) -> V3 {
    V3 { x: add(a.x, b.x), y: add(a.y, b.y), z: add(a.z, b.z) }
}
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn vsub(a: V3, b: V3) -> V3 {
    V3 { x: sub(a.x, b.x), y: sub(a.y, b.y), z: sub(a.z, b.z) }
}
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn vneg(a: V3) -> V3 {
    V3 { x: neg(a.x), y: neg(a.y), z: neg(a.z) }
}
/// v · s per component.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn vscale(a: V3, s: D) -> V3 {
    V3 { x: mul(a.x, s), y: mul(a.y, s), z: mul(a.z, s) }
}
/// v / s per component (nalgebra's `Div<f64>`).
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn vdiv(a: V3, s: D) -> V3 {
    V3 { x: div(a.x, s), y: div(a.y, s), z: div(a.z, s) }
}
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn vsel(m: D, a: V3, b: V3) -> V3 {
    V3 { x: sel(m, a.x, b.x), y: sel(m, a.y, b.y), z: sel(m, a.z, b.z) }
}
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn vzero() -> V3 {
    let z = _mm256_setzero_pd();
    V3 { x: z, y: z, z }
}
/// nalgebra's dot (and `norm_squared`): (a₀b₀ + a₁b₁) + a₂b₂.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn dot(a: V3, b: V3) -> D {
    add(add(mul(a.x, b.x), mul(a.y, b.y)), mul(a.z, b.z))
}
/// nalgebra's cross.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn cross(a: V3, b: V3) -> V3 {
    V3 {
        x: sub(mul(a.y, b.z), mul(a.z, b.y)),
        y: sub(mul(a.z, b.x), mul(a.x, b.z)),
        z: sub(mul(a.x, b.y), mul(a.y, b.x)),
    }
}
/// Rotation matrix (rows of lanes) times vector: row i = (m_i0 x₀ + m_i1 x₁) + m_i2 x₂.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn matvec(r: &[[D; 3]; 3], v: V3) -> V3 {
    let row = |i: usize| add(add(mul(r[i][0], v.x), mul(r[i][1], v.y)), mul(r[i][2], v.z));
    V3 { x: row(0), y: row(1), z: row(2) }
}
/// The model's `gersh`: per axis kn x x + ks (1 − x x).
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn gersh(n: V3, kn: D, ks: D) -> V3 {
    let one = splat(1.0);
    let g = |x: D| add(mul(mul(kn, x), x), mul(ks, sub(one, mul(x, x))));
    V3 { x: g(n.x), y: g(n.y), z: g(n.z) }
}
/// The model's `rot_k` (lever arm capped at `rmax`) plus the rotational stiffness `krot`.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn rot_k(r: V3, k: D, rmax: D, krot: D) -> V3 {
    let l2 = dot(r, r);
    let r = vsel(gt(l2, mul(rmax, rmax)), vscale(r, div(rmax, sqrt(l2))), r);
    let (x2, y2, z2) = (mul(r.x, r.x), mul(r.y, r.y), mul(r.z, r.z));
    V3 { x: add(mul(add(y2, z2), k), krot), y: add(mul(add(x2, z2), k), krot), z: add(mul(add(x2, y2), k), krot) }
}
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn vlanes(v: V3) -> [Vector3<f64>; 4] {
    let (x, y, z) = (lanes(v.x), lanes(v.y), lanes(v.z));
    [0, 1, 2, 3].map(|l| Vector3::new(x[l], y[l], z[l]))
}

/// The bonded step of every intact bond `sel` (indices into the chunk `cs`, whose pairs are
/// `keys`), four at a time (the last group padded with repeats of its last bond, whose results
/// are not stored twice); `out[i]` receives bond `sel[i]`'s scatter values and energy terms.
/// Contact records are updated as the scalar path updates them.
///
/// # Safety
/// The CPU must have AVX2 ([`available`]); every `sel` entry must index an intact bonded
/// contact of `cs`, and `keys` must hold each contact's pair, valid body indices of `p`.
#[target_feature(enable = "avx2")]
pub(crate) unsafe fn step_bonds(
    cs: &mut [Contact],
    keys: &[(u32, u32)],
    sel: &[u32],
    p: &Pass,
    out: &mut Vec<BondOut>,
) {
    out.clear();
    let Some(&first) = sel.first() else { return };
    out.resize(sel.len(), BondOut::default());
    let o = Offsets::new(&cs[first as usize], &p.bodies[0], &p.shapes[0]);
    for (g, group) in sel.chunks(4).enumerate() {
        let n = group.len();
        let js = [0, 1, 2, 3].map(|l| group[l.min(n - 1)]);
        group4(cs, keys, js, n, p, &o, &mut out[4 * g..4 * g + n]);
    }
}

#[inline]
#[target_feature(enable = "avx2")]
unsafe fn idx4(v: [usize; 4], stride: usize) -> __m256i {
    _mm256_set_epi64x((v[3] * stride) as i64, (v[2] * stride) as i64, (v[1] * stride) as i64, (v[0] * stride) as i64)
}

#[inline]
#[target_feature(enable = "avx2")]
unsafe fn group4(
    cs: &mut [Contact],
    keys: &[(u32, u32)],
    js: [u32; 4],
    valid: usize,
    p: &Pass,
    o: &Offsets,
    out: &mut [BondOut],
) {
    let ju = js.map(|j| j as usize);
    let ab = ju.map(|j| keys[j]);
    let ia = ab.map(|(a, _)| a as usize);
    let ib = ab.map(|(_, b)| b as usize);
    let cbase = cs.as_ptr() as *const u8;
    let ic = idx4(ju, std::mem::size_of::<Contact>());
    let bbase = p.bodies.as_ptr() as *const u8;
    let (xa_i, xb_i) = (idx4(ia, std::mem::size_of::<Body>()), idx4(ib, std::mem::size_of::<Body>()));
    let rbase = p.rotm.as_ptr() as *const u8;
    let (ra_i, rb_i) = (idx4(ia, std::mem::size_of::<Matrix3<f64>>()), idx4(ib, std::mem::size_of::<Matrix3<f64>>()));
    let sbase = p.shapes.as_ptr() as *const u8;
    let (sa_i, sb_i) = (idx4(ia, std::mem::size_of::<Shape>()), idx4(ib, std::mem::size_of::<Shape>()));
    // nalgebra matrices are column-major: (i, j) at (3 j + i) × 8 bytes
    let mat = |idx: __m256i| {
        let e = |i: usize, j: usize| gather(rbase, (3 * j + i) * 8, idx);
        [[e(0, 0), e(0, 1), e(0, 2)], [e(1, 0), e(1, 1), e(1, 2)], [e(2, 0), e(2, 1), e(2, 2)]]
    };
    let zero = _mm256_setzero_pd();
    let one = splat(1.0);
    let half = splat(0.5);

    // ---- geometry (Bond::current_geometry_rm) ----
    let ra = mat(ra_i);
    let rb = mat(rb_i);
    let xa = gather3(bbase, o.b_x, xa_i);
    let xb = gather3(bbase, o.b_x, xb_i);
    let pa = vadd(matvec(&ra, gather3(cbase, o.pia, ic)), xa);
    let pb = vadd(matvec(&rb, gather3(cbase, o.pib, ic)), xb);
    let s = vadd(matvec(&ra, gather3(cbase, o.nia, ic)), matvec(&rb, gather3(cbase, o.nib, ic)));
    let n = vdiv(s, sqrt(dot(s, s)));
    let point = vscale(vadd(pa, pb), half);

    // ---- kinematics (BondKinematics::from_motion) ----
    let va = gather3(bbase, o.b_v, xa_i);
    let vb = gather3(bbase, o.b_v, xb_i);
    let wa = gather3(bbase, o.b_w, xa_i);
    let wb = gather3(bbase, o.b_w, xb_i);
    let dt = splat(p.dt_s);
    let ra_arm = vsub(point, xa);
    let rb_arm = vsub(point, xb);
    let ua = vadd(va, cross(wa, ra_arm));
    let ub = vadd(vb, cross(wb, rb_arm));
    let du = vscale(vsub(ub, ua), dt);
    let dth = vscale(vsub(wb, wa), dt);
    let phi = mul(mul(half, dot(vadd(wa, wb), n)), dt);
    // small_sin_cos: the Taylor branch in lanes, the library call per lane outside its range
    let (sn, co) = if mask_bits(lt(abs(phi), splat(1e-3))) == 0b1111 {
        let p2 = mul(phi, phi);
        let sn = mul(phi, sub(one, mul(mul(p2, splat(1.0 / 6.0)), sub(one, mul(p2, splat(1.0 / 20.0))))));
        let co = sub(one, mul(mul(half, p2), sub(one, mul(p2, splat(1.0 / 12.0)))));
        (sn, co)
    } else {
        let ph = lanes(phi);
        let sc = ph.map(small_sin_cos);
        (_mm256_setr_pd(sc[0].0, sc[1].0, sc[2].0, sc[3].0), _mm256_setr_pd(sc[0].1, sc[1].1, sc[2].1, sc[3].1))
    };
    let phi_zero = eq(phi, zero);

    // ---- the bond law (Bond::update, intact) ----
    let n_old = gather3(cbase, o.normal, ic);
    let mut sf = gather3(cbase, o.shear, ic);
    let mut bm = gather3(cbase, o.bend, ic);
    let k = cross(n_old, n);
    let c = dot(n_old, n);
    let tilt = and(gt(dot(k, k), zero), gt(c, splat(-0.5)));
    let inv = div(one, add(one, c));
    let tilted = |v: V3| vadd(vadd(vscale(v, c), cross(k, v)), vscale(k, mul(dot(k, v), inv)));
    sf = vsel(tilt, tilted(sf), sf);
    bm = vsel(tilt, tilted(bm), bm);
    let twirled = |v: V3| vadd(vscale(v, co), vscale(cross(n, v), sn));
    sf = vsel(phi_zero, sf, twirled(sf));
    bm = vsel(phi_zero, bm, twirled(bm));
    sf = vsub(sf, vscale(n, dot(n, sf)));
    bm = vsub(bm, vscale(n, dot(n, bm)));
    let du_n = dot(n, du);
    let du_s = vsub(du, vscale(n, du_n));
    let dth_t = dot(n, dth);
    let dth_b = vsub(dth, vscale(n, dth_t));
    let kn = gather(cbase, o.kn, ic);
    let ks = gather(cbase, o.ks, ic);
    let kt = gather(cbase, o.kt, ic);
    let kb = gather(cbase, o.kb, ic);
    let mut fnorm = sub(gather(cbase, o.fnorm, ic), mul(kn, du_n));
    sf = vsub(sf, vscale(du_s, ks));
    let mut mt = sub(gather(cbase, o.twist, ic), mul(kt, dth_t));
    bm = vsub(bm, vscale(dth_b, kb));
    let inv_area = gather(cbase, o.inv_area, ic);
    let sigma = add(mul(neg(fnorm), inv_area), mul(sqrt(dot(bm, bm)), gather(cbase, o.r_over_i, ic)));
    let tau = add(mul(sqrt(dot(sf, sf)), inv_area), mul(abs(mt), gather(cbase, o.r_over_j, ic)));
    let tension = gt(sigma, gather(cbase, o.tensile, ic));
    let shear = andnot(tension, gt(tau, gather(cbase, o.shear_strength, ic)));
    let broke = or(tension, shear);
    let h = [0, 1, 2, 3].map(|i| gather(cbase, o.half_inv_k + 8 * i, ic));
    let strain = |fnorm: D, sf: V3, mt: D, bm: V3| {
        add(
            add(add(mul(mul(fnorm, fnorm), h[0]), mul(dot(sf, sf), h[1])), mul(mul(mt, mt), h[2])),
            mul(dot(bm, bm), h[3]),
        )
    };
    let released = strain(fnorm, sf, mt, bm);
    fnorm = sel(broke, zero, fnorm);
    sf = vsel(broke, vzero(), sf);
    mt = sel(broke, zero, mt);
    bm = vsel(broke, vzero(), bm);
    let bond_strain = strain(fnorm, sf, mt, bm);
    let broke_bits = mask_bits(broke);
    let tension_bits = mask_bits(tension);

    // ---- forces on B, torques (bond_step / bond_step_linear) ----
    let mut f = vadd(vscale(n, fnorm), sf);
    let m = vadd(vscale(n, mt), bm);
    let mut torque_b = vadd(cross(rb_arm, f), m);
    let mut torque_a = vsub(vneg(cross(ra_arm, f)), m);
    let k_rot = fmax(kt, kb);
    let (mut kn_all, mut ks_all) = (kn, ks);

    // ---- the linear part in parallel on the bonded face (contact::linear_update) ----
    let mut lin = None;
    if let Some(lp) = p.lob {
        let was = ju.map(|j| cs[j].linear.active);
        let m64 = |b: bool| if b { -1i64 } else { 0 };
        let active = _mm256_castsi256_pd(_mm256_set_epi64x(m64(was[3]), m64(was[2]), m64(was[1]), m64(was[0])));
        let depth = sub(gather(cbase, o.l_overlap, ic), du_n);
        let pos = gt(depth, zero);
        let face = gather(cbase, o.face, ic);
        let kl = div(mul(face, splat(lp.modulus_pa)), add(gather(sbase, o.s_enc, sa_i), gather(sbase, o.s_enc, sb_i)));
        let ksl = div(kl, splat(lp.stiffness_ratio));
        // stored shear force carried into the new plane: rotate_minimal, rotate_about, projection
        let l_n = gather3(cbase, o.l_normal, ic);
        let l_s = gather3(cbase, o.l_shear, ic);
        let k2 = cross(l_n, n);
        let c2 = dot(l_n, n);
        let minimal = vadd(vadd(vscale(l_s, c2), cross(k2, l_s)), vscale(k2, div(dot(k2, l_s), add(one, c2))));
        let s1 = vsel(le(c2, splat(-1.0 + 1e-12)), vneg(l_s), minimal);
        let about = vadd(vadd(vscale(s1, co), vscale(cross(n, s1), sn)), vscale(n, mul(dot(n, s1), sub(one, co))));
        let s2 = vsel(phi_zero, s1, about);
        let s_rot = vsel(active, vsub(s2, vscale(n, dot(n, s2))), vzero());
        let n_force = max0(mul(kl, depth));
        let trial = vsub(s_rot, vscale(du_s, ksl));
        let limit = mul(splat(lp.friction), n_force);
        let tn = sqrt(dot(trial, trial));
        let slipping = gt(tn, limit);
        let s_new = vsel(slipping, vsel(gt(tn, zero), vscale(trial, div(limit, tn)), trial), trial);
        let slips = and(slipping, gt(ksl, zero));
        let du_slip = vsel(slips, vadd(du_s, vdiv(vsub(s_new, s_rot), ksl)), vzero());
        let slip_j = sel(slips, max0(mul(splat(-0.5), dot(vadd(s_rot, s_new), du_slip))), zero);
        let elastic = vsub(du_s, du_slip);
        let e_kept = sub(
            sub(gather(cbase, o.l_energy, ic), mul(mul(half, add(gather(cbase, o.l_fnorm, ic), n_force)), du_n)),
            mul(half, dot(vadd(s_rot, s_new), elastic)),
        );
        let e_fresh = sub(mul(mul(half, n_force), max0(depth)), mul(half, dot(s_new, elastic)));
        let energy = sel(active, e_kept, e_fresh);
        let fl = vadd(vscale(n, n_force), s_new);
        f = vsel(pos, vadd(f, fl), f);
        torque_b = vsel(pos, vadd(torque_b, cross(rb_arm, fl)), torque_b);
        torque_a = vsel(pos, vsub(torque_a, cross(ra_arm, fl)), torque_a);
        kn_all = sel(pos, add(kn, kl), kn);
        ks_all = sel(pos, add(ks, ksl), ks);
        lin = Some((
            was,
            mask_bits(pos),
            mask_bits(slipping),
            lanes(depth),
            lanes(face),
            lanes(kl),
            lanes(ksl),
            lanes(n_force),
            vlanes(s_new),
            lanes(energy),
            lanes(slip_j),
        ));
    }
    let kmax = fmax(kn_all, ks_all);
    let k_tr = gersh(n, kn_all, ks_all);
    let k_rot_a = rot_k(ra_arm, kmax, gather(sbase, o.s_bound, sa_i), k_rot);
    let k_rot_b = rot_k(rb_arm, kmax, gather(sbase, o.s_bound, sb_i), k_rot);

    // ---- write back, lane by lane ----
    let (nl, pl) = (vlanes(n), vlanes(point));
    let (sfl, bml) = (vlanes(sf), vlanes(bm));
    let (fnl, mtl, rel, bsl) = (lanes(fnorm), lanes(mt), lanes(released), lanes(bond_strain));
    let (fl, tal, tbl) = (vlanes(f), vlanes(torque_a), vlanes(torque_b));
    let (ktl, kal, kbl) = (vlanes(k_tr), vlanes(k_rot_a), vlanes(k_rot_b));
    for l in 0..valid {
        let c = &mut cs[ju[l]];
        let o = &mut out[l];
        let bond = c.bond.as_mut().expect("an intact bond");
        bond.normal = nl[l];
        bond.normal_force_n = fnl[l];
        bond.shear_force_n = sfl[l];
        bond.twist_moment_nm = mtl[l];
        bond.bending_moment_nm = bml[l];
        let mode = if broke_bits & (1 << l) == 0 {
            None
        } else if tension_bits & (1 << l) != 0 {
            Some(BreakMode::Tension)
        } else {
            Some(BreakMode::Shear)
        };
        if let Some(mode) = mode {
            bond.broken = Some(mode);
            o.broke = Some(BreakEvent { mode, released_energy_j: rel[l], point: Point3::from(pl[l]) });
        }
        *o = BondOut {
            force_on_b: fl[l],
            torque_on_a: tal[l],
            torque_on_b: tbl[l],
            k_tr: ktl[l],
            k_rot_a: kal[l],
            k_rot_b: kbl[l],
            bond_strain_j: bsl[l],
            ..*o
        };
        match &lin {
            Some((was, pos, slipping, depth, face, kl, ksl, n_force, s_new, energy, slip_j)) => {
                if mode.is_some() {
                    c.fresh_break = !was[l];
                }
                if pos & (1 << l) != 0 {
                    c.linear = LinearState {
                        active: true,
                        normal: nl[l],
                        point: Point3::from(pl[l]),
                        area_m2: face[l],
                        overlap_m: depth[l],
                        kn_n_per_m: kl[l],
                        ks_n_per_m: ksl[l],
                        normal_force_n: n_force[l],
                        shear_force_n: s_new[l],
                        slipping: slipping & (1 << l) != 0,
                        energy_j: energy[l],
                    };
                    o.slip_j = slip_j[l];
                    o.strain_j = energy[l];
                } else {
                    o.residual_j = c.linear.deactivate();
                    c.linear.normal = nl[l];
                    c.linear.point = Point3::from(pl[l]);
                    c.linear.overlap_m = depth[l];
                }
                c.out.force_on_b = fl[l];
            }
            None => {
                if c.linear.active {
                    o.residual_first_j = Some(c.linear.deactivate());
                }
                if mode.is_some() {
                    c.fresh_break = true;
                    c.out = Default::default();
                    let broke = o.broke;
                    *o = BondOut { residual_first_j: o.residual_first_j, broke, ..BondOut::default() };
                } else {
                    c.out.force_on_b = fl[l];
                }
            }
        }
    }
}
