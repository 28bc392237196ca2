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

use super::soa::{ChunkLanes, Group, L};
use super::{small_sin_cos, BreakMode};
use crate::contact::{BreakEvent, Contact, LinearParams, LinearState};
use crate::model::Body;
use nalgebra::{Matrix3, Point3, Vector3};
use std::arch::x86_64::*;

/// What one intact bond hands back to the contact loop: its scatter values and energy terms.
/// `repr(C)`: 28 consecutive f64 (written four bonds at a time), then a flag.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C, align(32))]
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
    /// Strain energy of the linear part after the step, J.
    pub strain_j: f64,
    /// Strain energy of the bond after the step, J.
    pub bond_strain_j: f64,
    /// Strain energy a bond that broke released, J.
    pub released_j: f64,
    /// Bond point (where a break is recorded), m.
    pub point: Point3<f64>,
    /// 0 intact, 1 broke in tension, 2 broke in shear.
    pub mode: f64,
    /// Without the linear part on bonded faces: the residual of an active linear state that the
    /// bonded path deactivates first (when `residual_first`).
    pub residual_first_j: f64,
    pub residual_first: bool,
}

impl Default for BondOut {
    fn default() -> Self {
        let z = Vector3::zeros();
        BondOut {
            force_on_b: z,
            torque_on_a: z,
            torque_on_b: z,
            k_tr: z,
            k_rot_a: z,
            k_rot_b: z,
            slip_j: 0.0,
            residual_j: 0.0,
            strain_j: 0.0,
            bond_strain_j: 0.0,
            released_j: 0.0,
            point: Point3::origin(),
            mode: 0.0,
            residual_first_j: 0.0,
            residual_first: false,
        }
    }
}

impl BondOut {
    /// The break this step, if any.
    pub fn broke(&self) -> Option<BreakEvent> {
        let mode = if self.mode == 1.0 {
            BreakMode::Tension
        } else if self.mode == 2.0 {
            BreakMode::Shear
        } else {
            return None;
        };
        Some(BreakEvent { mode, released_energy_j: self.released_j, point: self.point })
    }
}

/// The energy sums of a chunk whose contacts are all intact bonds, added by the kernel itself in
/// contact order (the additions the contact loop would make from [`BondOut`], in the same order:
/// the same bits), and its breaks: no `BondOut` is written or read back.
pub(crate) struct Fused<'a> {
    /// Linear strain, bond strain, slip, residual, J.
    pub acc: [f64; 4],
    pub broke: &'a mut Vec<(u32, BreakEvent)>,
    /// Index of the chunk's first contact.
    pub base: u32,
}

/// The data every bond of one pass reads besides its contact record.
pub(crate) struct Pass<'a> {
    pub bodies: &'a [Body],
    pub rotm: &'a [Matrix3<f64>],
    /// The blocks' bounding radii (the lever-arm cap of the time-step stiffness), m.
    pub bound_r: &'a [f64],
    pub dt_s: f64,
    /// The linear part in parallel on bonded faces (`active_on_bonded_faces`), or none.
    pub lob: Option<&'a LinearParams>,
}

/// Whether this CPU runs [`step_bonds`] (AVX2).
pub(crate) fn available() -> bool {
    std::arch::is_x86_feature_detected!("avx2")
}

use super::Bond;
use std::mem::offset_of;

// Byte offsets of the record fields the kernel writes (eager mode, breaks, sync): the bond's
// state block and the linear state, as the scalar path leaves them.
const B_STATE: usize = offset_of!(Bond, normal);
const B_SHEAR: usize = offset_of!(Bond, shear_force_n);
const B_BEND: usize = offset_of!(Bond, bending_moment_nm);
// the state block is 12 consecutive f64 (Bond is repr(C))
const _: () = assert!(
    offset_of!(Bond, normal_force_n) == B_STATE + 24
        && B_SHEAR == B_STATE + 32
        && offset_of!(Bond, twist_moment_nm) == B_STATE + 56
        && B_BEND == B_STATE + 64
        && offset_of!(Bond, tensile_strength_pa) == B_STATE + 88
);
const L_NORMAL: usize = offset_of!(Contact, linear) + offset_of!(LinearState, normal);
// 15 consecutive f64 then the two flags (LinearState is repr(C)): the lanes' flags word is the
// 16th word (`active` in byte 0, `slipping` in byte 1)
const _: () = assert!(
    offset_of!(LinearState, point) == 24
        && offset_of!(LinearState, area_m2) == 48
        && offset_of!(LinearState, overlap_m) == 56
        && offset_of!(LinearState, kn_n_per_m) == 64
        && offset_of!(LinearState, ks_n_per_m) == 72
        && offset_of!(LinearState, normal_force_n) == 80
        && offset_of!(LinearState, shear_force_n) == 88
        && offset_of!(LinearState, energy_j) == 112
        && offset_of!(LinearState, active) == 120
        && offset_of!(LinearState, slipping) == 121
        && std::mem::size_of::<LinearState>() == 128
);
const C_OUT_FORCE: usize = offset_of!(Contact, out) + offset_of!(crate::contact::ContactOut, force_on_b);
const BODY_X: usize = offset_of!(Body, pose.translation.vector);
const BODY_V: usize = offset_of!(Body, velocity);
const BODY_W: usize = offset_of!(Body, omega);
/// Size of the model's scatter record when [`step_bonds`] writes it directly: force on B,
/// torques on A and B, translational and rotational stiffnesses, 18 consecutive f64.
pub(crate) const SCATTER_BYTES: usize = 144;
const _: () = assert!(
    std::mem::size_of::<BondOut>() == 256
        && offset_of!(BondOut, slip_j) == 144
        && offset_of!(BondOut, point) == 184
        && offset_of!(BondOut, residual_first) == 224
);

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
/// The four lanes' records: `base` plus each lane's index times the record size in bytes.
type Rows = [*const u8; 4];
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn rows(base: *const u8, idx: &[u32; 4], size: usize) -> Rows {
    [0, 1, 2, 3].map(|l| base.add(idx[l] as usize * size))
}
/// One f64 field at byte offset `off` of each lane's record, by four scalar loads: the same
/// values as `vgatherqpd`, which AMD's Zen cores run as microcode; on this project's AMD EPYC VM
/// the kernel (36 such loads per group of four bonds) took ≈ 8% less of the step this way, for
/// 2% more instructions (docs/bench/sim-nogather.md).
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn gather(r: &Rows, off: usize) -> D {
    let f = |l: usize| *(r[l].add(off) as *const f64);
    _mm256_set_pd(f(3), f(2), f(1), f(0))
}
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn gather3(r: &Rows, off: usize) -> V3 {
    V3 { x: gather(r, off), y: gather(r, off + 8), z: gather(r, off + 16) }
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

/// 4 × 4 transpose: `r[k]` holds field k of four bonds; the result's `[l]` holds bond l's four
/// fields, to be stored with one 256-bit store.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn transpose(r: [D; 4]) -> [D; 4] {
    let t0 = _mm256_unpacklo_pd(r[0], r[1]);
    let t1 = _mm256_unpackhi_pd(r[0], r[1]);
    let t2 = _mm256_unpacklo_pd(r[2], r[3]);
    let t3 = _mm256_unpackhi_pd(r[2], r[3]);
    [
        _mm256_permute2f128_pd::<0x20>(t0, t2),
        _mm256_permute2f128_pd::<0x20>(t1, t3),
        _mm256_permute2f128_pd::<0x31>(t0, t2),
        _mm256_permute2f128_pd::<0x31>(t1, t3),
    ]
}

/// Stores four fields of each of the first `valid` bonds at `dst[l] + off` (32 bytes each).
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn store4(dst: [*mut u8; 4], valid: usize, off: usize, r: [D; 4]) {
    let t = transpose(r);
    if valid == 4 {
        for l in 0..4 {
            _mm256_storeu_pd(dst[l].add(off) as *mut f64, t[l]);
        }
    } else {
        for l in 0..valid {
            _mm256_storeu_pd(dst[l].add(off) as *mut f64, t[l]);
        }
    }
}

/// The bonded step of every intact bond of one chunk, four at a time, from and into the chunk's
/// lanes ([`super::soa::ChunkLanes`], built for this chunk's intact bonds); `out[i]` receives bond
/// `lanes.sel[i]`'s scatter values and energy terms. With `write_records` (eager mode) each
/// bond's new state also goes into its contact record, as the scalar path leaves it; without, only
/// the lanes hold it until [`sync_chunk`]. Breaks are recorded in the records at once. Returns
/// whether any bond broke.
///
/// `scatter`: the model's scatter records of the chunk (`SCATTER_BYTES` each, the 18 f64 of
/// [`BondOut`]'s first six fields in that order), written directly instead of `out`'s.
/// `fused` (with `scatter` only; `lanes.sel` must then be every contact of the chunk in order):
/// the energy sums and breaks go there instead of `out`.
///
/// # Safety
/// The CPU must have AVX2 ([`available`]); `lanes` must have been built from `cs` (its lanes
/// index intact bonded contacts of `cs` and valid bodies of `p`); `scatter`, if given, must point
/// to one such record per contact of `cs`.
#[allow(clippy::too_many_arguments)]
pub(crate) unsafe fn step_bonds(
    cs: &mut [Contact],
    lanes: &mut ChunkLanes,
    p: &Pass,
    out: &mut Vec<BondOut>,
    scatter: Option<*mut u8>,
    write_records: bool,
    bond_off: usize,
    fused: Option<&mut Fused>,
) -> bool {
    debug_assert!(fused.is_none() || scatter.is_some(), "the fused sums need the direct scatter records");
    if evex() {
        step_bonds_evex(cs, lanes, p, out, scatter, write_records, bond_off, fused)
    } else {
        step_bonds_avx2(cs, lanes, p, out, scatter, write_records, bond_off, fused)
    }
}

/// Writes the state the lanes of `g` hold into the contact records `recs` (one per lane; those
/// past `g.valid` are not written).
///
/// # Safety
/// AVX2 ([`available`]); every record the lanes name must be an intact bonded contact.
pub(crate) unsafe fn sync_group(g: &Group, recs: [*mut u8; 4], lob: bool, bond_off: usize) {
    sync_group_avx2(g, recs, lob, bond_off)
}

#[target_feature(enable = "avx2")]
unsafe fn sync_group_avx2(g: &Group, recs: [*mut u8; 4], lob: bool, bond_off: usize) {
    let valid = g.valid as usize;
    let st = BondState { n: ld3(&g.n), fnorm: ld(&g.fnorm), sf: ld3(&g.sf), mt: ld(&g.mt), bm: ld3(&g.bm) };
    // the force on B as the kernel formed it: the bond's, plus the linear part's where it is active
    // (compressed this step: its force and shear are this step's)
    let mut f = vadd(vscale(st.n, st.fnorm), st.sf);
    let lin = if lob {
        let word = ld(&g.l_word);
        let active = _mm256_castsi256_pd(flag(word, 1));
        // area and stiffnesses: the face's where the linear part is active, else zero (its
        // defaults), as the kernel leaves them
        let zero = _mm256_setzero_pd();
        let l = LinOut {
            // (the linear state's normal is the bond's)
            n: st.n,
            point: ld3(&g.l_p),
            area: sel(active, ld(&g.face), zero),
            depth: ld(&g.l_overlap),
            kn: sel(active, ld(&g.kl), zero),
            ks: sel(active, ld(&g.ksl), zero),
            fnorm: ld(&g.l_fn),
            s: ld3(&g.l_s),
            energy: ld(&g.l_e),
            word,
        };
        f = vsel(active, vadd(f, vadd(vscale(st.n, l.fnorm), l.s)), f);
        Some(l)
    } else {
        None
    };
    put_records(recs, bond_off, valid, &st, ld(&g.tensile), lin.as_ref(), f);
}

/// Contact record pointers of a group's lanes within the chunk at `cp`.
#[inline(always)]
pub(crate) unsafe fn group_records(cp: *mut Contact, g: &Group) -> [*mut u8; 4] {
    [
        cp.add(g.ju[0] as usize) as *mut u8,
        cp.add(g.ju[1] as usize) as *mut u8,
        cp.add(g.ju[2] as usize) as *mut u8,
        cp.add(g.ju[3] as usize) as *mut u8,
    ]
}

/// [`sync_group`] for every group of a chunk whose records are where the lanes were built.
///
/// # Safety
/// As [`sync_group`]; `cs` is the chunk the lanes were built from.
pub(crate) unsafe fn sync_chunk(cs: &mut [Contact], lanes: &ChunkLanes, lob: bool, bond_off: usize) {
    let cp = cs.as_mut_ptr();
    for g in &lanes.groups {
        sync_group(g, group_records(cp, g), lob, bond_off);
    }
}

/// The bond's state after a step, four lanes.
struct BondState {
    n: V3,
    fnorm: D,
    sf: V3,
    mt: D,
    bm: V3,
}

/// The linear part's new state, four lanes (the record's 16 words).
struct LinOut {
    n: V3,
    point: V3,
    area: D,
    depth: D,
    kn: D,
    ks: D,
    fnorm: D,
    s: V3,
    energy: D,
    word: D,
}

/// The state of the first `valid` lanes into their contact records (the bond's state block, the
/// linear state with the linear part on bonded faces, the force on B).
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn put_records(
    rec: [*mut u8; 4],
    bond_off: usize,
    valid: usize,
    st: &BondState,
    tensile: D,
    lin: Option<&LinOut>,
    f: V3,
) {
    let brec = [rec[0].add(bond_off), rec[1].add(bond_off), rec[2].add(bond_off), rec[3].add(bond_off)];
    store4(brec, valid, B_STATE, [st.n.x, st.n.y, st.n.z, st.fnorm]);
    store4(brec, valid, B_SHEAR, [st.sf.x, st.sf.y, st.sf.z, st.mt]);
    store4(brec, valid, B_BEND, [st.bm.x, st.bm.y, st.bm.z, tensile]);
    if let Some(l) = lin {
        store4(rec, valid, L_NORMAL, [l.n.x, l.n.y, l.n.z, l.point.x]);
        store4(rec, valid, L_NORMAL + 32, [l.point.y, l.point.z, l.area, l.depth]);
        store4(rec, valid, L_NORMAL + 64, [l.kn, l.ks, l.fnorm, l.s.x]);
        store4(rec, valid, L_NORMAL + 96, [l.s.y, l.s.z, l.energy, l.word]);
    }
    // the contact record's force on B (3 words), lane by lane
    let fl = transpose([f.x, f.y, f.z, _mm256_setzero_pd()]);
    for l in 0..valid {
        let d = rec[l].add(C_OUT_FORCE) as *mut f64;
        _mm_storeu_pd(d, _mm256_castpd256_pd128(fl[l]));
        _mm_store_sd(d.add(2), _mm256_extractf128_pd::<1>(fl[l]));
    }
}

/// Whether the kernel runs its AVX-512VL build (`BBM_NO_EVEX` set: the AVX2 build, for comparisons).
pub(crate) fn evex() -> bool {
    static EVEX: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    ALLOW_EVEX.load(std::sync::atomic::Ordering::Relaxed)
        && *EVEX.get_or_init(|| {
            std::arch::is_x86_feature_detected!("avx512f")
                && std::arch::is_x86_feature_detected!("avx512vl")
                && std::env::var_os("BBM_NO_EVEX").is_none()
        })
}

/// Cleared by [`super::allow_evex_builds`] (tests: both builds compared in one process).
pub(crate) static ALLOW_EVEX: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(true);

/// One lane vector from the lanes (aligned load).
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn ld(v: &L) -> D {
    _mm256_load_pd(v.as_ptr())
}
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn ld3(v: &[L; 3]) -> V3 {
    V3 { x: ld(&v[0]), y: ld(&v[1]), z: ld(&v[2]) }
}
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn put(v: &mut L, x: D) {
    _mm256_store_pd(v.as_mut_ptr(), x)
}
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn put3(v: &mut [L; 3], x: V3) {
    put(&mut v[0], x.x);
    put(&mut v[1], x.y);
    put(&mut v[2], x.z);
}

/// All-ones lanes where the flags word (`active` in byte 0, `slipping` in byte 1) has bit `b`.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn flag(word: D, b: i64) -> __m256i {
    let m = _mm256_set1_epi64x(b);
    _mm256_cmpeq_epi64(_mm256_and_si256(_mm256_castpd_si256(word), m), m)
}

/// How many groups ahead [`prefetch_bodies`] asks for the bodies' cache lines.
const PREFETCH_GROUPS: usize = 2;

/// Asks the cache for the lines of the bodies group `g` reads (position, velocity and angular
/// velocity from the `Body` records, the rotation matrices from the cache): the kernel's loads of
/// the second bodies are scattered over a few MB, and their misses otherwise stall the lanes.
#[inline(always)]
unsafe fn prefetch_bodies(g: &Group, p: &Pass) {
    let body = p.bodies.as_ptr() as *const i8;
    let size = std::mem::size_of::<Body>();
    let rbase = p.rotm.as_ptr() as *const i8;
    let m3 = std::mem::size_of::<Matrix3<f64>>();
    for idx in g.ia.iter().chain(g.ib.iter()) {
        let b = body.add(*idx as usize * size);
        _mm_prefetch::<_MM_HINT_T0>(b.add(BODY_X));
        _mm_prefetch::<_MM_HINT_T0>(b.add(BODY_V + 16));
        _mm_prefetch::<_MM_HINT_T0>(b.add(BODY_W + 16));
        let r = rbase.add(*idx as usize * m3);
        _mm_prefetch::<_MM_HINT_T0>(r);
        _mm_prefetch::<_MM_HINT_T0>(r.add(m3 - 8));
    }
}

/// The kernel ([`step_bonds`]) and its group of four, compiled for the target features `$feat`:
/// the same source (hence the same IEEE operations per lane, the same bits) for plain AVX2 and
/// for AVX-512VL, where the 256-bit operations may use 32 vector registers (EVEX encoding)
/// instead of 16 and the straight-line kernel spills far less.
macro_rules! kernel {
    ($step:ident, $group:ident, $feat:literal) => {
        #[target_feature(enable = $feat)]
        #[allow(clippy::too_many_arguments)]
        unsafe fn $step(
            cs: &mut [Contact],
            lanes: &mut ChunkLanes,
            p: &Pass,
            out: &mut Vec<BondOut>,
            scatter: Option<*mut u8>,
            write_records: bool,
            bond_off: usize,
            mut fused: Option<&mut Fused>,
        ) -> bool {
            let n = lanes.sel.len();
            if out.len() < n {
                out.resize(n, BondOut::default());
            }
            let mut broke = false;
            let cp = cs.as_mut_ptr();
            let ng = lanes.groups.len();
            let gp = lanes.groups.as_mut_ptr();
            for gi in 0..ng {
                if gi + PREFETCH_GROUPS < ng {
                    prefetch_bodies(&*gp.add(gi + PREFETCH_GROUPS), p);
                }
                let g = &mut *gp.add(gi);
                let o = out.as_mut_ptr().add(4 * gi);
                broke |= $group(cp, bond_off, g, p, o, scatter, write_records, fused.as_deref_mut());
            }
            broke
        }

        #[inline]
        #[target_feature(enable = $feat)]
        #[allow(clippy::too_many_arguments)]
        unsafe fn $group(
            cp: *mut Contact,
            bond_off: usize,
            g: &mut Group,
            p: &Pass,
            out: *mut BondOut,
            scatter: Option<*mut u8>,
            write_records: bool,
            mut fused: Option<&mut Fused>,
        ) -> bool {
            let ju = [g.ju[0] as usize, g.ju[1] as usize, g.ju[2] as usize, g.ju[3] as usize];
            let valid = g.valid as usize;
            let body = p.bodies.as_ptr() as *const u8;
            let size = std::mem::size_of::<Body>();
            let (xa_i, xb_i) = (rows(body, &g.ia, size), rows(body, &g.ib, size));
            let rbase = p.rotm.as_ptr() as *const u8;
            let m3 = std::mem::size_of::<Matrix3<f64>>();
            let (ra_i, rb_i) = (rows(rbase, &g.ia, m3), rows(rbase, &g.ib, m3));
            let last = valid - 1;
            let orec = [
                out as *mut u8,
                out.add(1.min(last)) as *mut u8,
                out.add(2.min(last)) as *mut u8,
                out.add(3.min(last)) as *mut u8,
            ];
            // nalgebra matrices are column-major: (i, j) at (3 j + i) × 8 bytes
            let mat = |r: &Rows| {
                let e = |i: usize, j: usize| gather(r, (3 * j + i) * 8);
                [[e(0, 0), e(0, 1), e(0, 2)], [e(1, 0), e(1, 1), e(1, 2)], [e(2, 0), e(2, 1), e(2, 2)]]
            };
            let zero = _mm256_setzero_pd();
            let one = splat(1.0);
            let half = splat(0.5);

            // ---- geometry (Bond::current_geometry_rm) ----
            let xa = gather3(&xa_i, BODY_X);
            let xb = gather3(&xb_i, BODY_X);
            let (n, point) = {
                let ra = mat(&ra_i);
                let rb = mat(&rb_i);
                let pa = vadd(matvec(&ra, ld3(&g.pia)), xa);
                let pb = vadd(matvec(&rb, ld3(&g.pib)), xb);
                let s = vadd(matvec(&ra, ld3(&g.nia)), matvec(&rb, ld3(&g.nib)));
                (vdiv(s, sqrt(dot(s, s))), vscale(vadd(pa, pb), half))
            };

            // ---- kinematics (BondKinematics::from_motion) ----
            let ra_arm = vsub(point, xa);
            let rb_arm = vsub(point, xb);
            let dt = splat(p.dt_s);
            let (du, dth, phi) = {
                let va = gather3(&xa_i, BODY_V);
                let vb = gather3(&xb_i, BODY_V);
                let wa = gather3(&xa_i, BODY_W);
                let wb = gather3(&xb_i, BODY_W);
                let ua = vadd(va, cross(wa, ra_arm));
                let ub = vadd(vb, cross(wb, rb_arm));
                (vscale(vsub(ub, ua), dt), vscale(vsub(wb, wa), dt), mul(mul(half, dot(vadd(wa, wb), n)), dt))
            };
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
            let du_n = dot(n, du);
            let du_s = vsub(du, vscale(n, du_n));
            let kn = ld(&g.kn);
            let ks = ld(&g.ks);
            let kt = ld(&g.kt);
            let kb = ld(&g.kb);
            // the rotation of the contact plane since the last step, shared by the bond and the linear
            // part (whose normal is the bond's: both take the new normal every step)
            let n_old = ld3(&g.n);
            let k = cross(n_old, n);
            let c = dot(n_old, n);
            let (st, tension, broke, released, bond_strain) = {
                let mut sf = ld3(&g.sf);
                let mut bm = ld3(&g.bm);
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
                let dth_t = dot(n, dth);
                let dth_b = vsub(dth, vscale(n, dth_t));
                let fnorm = sub(ld(&g.fnorm), mul(kn, du_n));
                sf = vsub(sf, vscale(du_s, ks));
                let mt = sub(ld(&g.mt), mul(kt, dth_t));
                bm = vsub(bm, vscale(dth_b, kb));
                let inv_area = ld(&g.inv_area);
                let r_over_i = ld(&g.r_over_i);
                let sigma = add(mul(neg(fnorm), inv_area), mul(sqrt(dot(bm, bm)), r_over_i));
                // R̄/J̄ = ½ R̄/Ī exactly (the lanes do not keep it, `soa::fill_lane`)
                let tau = add(mul(sqrt(dot(sf, sf)), inv_area), mul(abs(mt), mul(half, r_over_i)));
                let tension = gt(sigma, ld(&g.tensile));
                let shear = andnot(tension, gt(tau, ld(&g.shear_strength)));
                let broke = or(tension, shear);
                // ½/K̄ as `Bond::new` forms them (the lanes do not keep them)
                let h = [div(half, kn), div(half, ks), div(half, kt), div(half, kb)];
                let strain = |fnorm: D, sf: V3, mt: D, bm: V3| {
                    add(
                        add(add(mul(mul(fnorm, fnorm), h[0]), mul(dot(sf, sf), h[1])), mul(mul(mt, mt), h[2])),
                        mul(dot(bm, bm), h[3]),
                    )
                };
                let released = strain(fnorm, sf, mt, bm);
                let (fnorm, sf, mt, bm, bond_strain) = if mask_bits(broke) == 0 {
                    (fnorm, sf, mt, bm, released) // no break (the usual case): the selects would keep all
                } else {
                    let fnorm = sel(broke, zero, fnorm);
                    let sf = vsel(broke, vzero(), sf);
                    let mt = sel(broke, zero, mt);
                    let bm = vsel(broke, vzero(), bm);
                    (fnorm, sf, mt, bm, strain(fnorm, sf, mt, bm))
                };
                // the bond's state: normal, normal force, shear force, twist, bending
                put3(&mut g.n, n);
                put(&mut g.fnorm, fnorm);
                put3(&mut g.sf, sf);
                put(&mut g.mt, mt);
                put3(&mut g.bm, bm);
                (BondState { n, fnorm, sf, mt, bm }, tension, broke, released, bond_strain)
            };
            let broke_bits = mask_bits(broke);

            // ---- forces on B, torques (bond_step / bond_step_linear) ----
            let mut f = vadd(vscale(n, st.fnorm), st.sf);
            let m = vadd(vscale(n, st.mt), st.bm);
            let mut torque_b = vadd(cross(rb_arm, f), m);
            let mut torque_a = vsub(vneg(cross(ra_arm, f)), m);
            let k_rot = fmax(kt, kb);
            let (mut kn_all, mut ks_all) = (kn, ks);
            let (mut slip_out, mut residual_out, mut strain_out) = (zero, zero, zero);

            // ---- the linear part in parallel on the bonded face (contact::linear_update) ----
            let mut was = 0;
            let mut lin = None;
            if let Some(lp) = p.lob {
                let word_old = ld(&g.l_word);
                let active = _mm256_castsi256_pd(flag(word_old, 1));
                let old_slipping = flag(word_old, 1 << 8);
                was = mask_bits(active);
                let depth = sub(ld(&g.l_overlap), du_n);
                let pos = gt(depth, zero);
                let face = ld(&g.face);
                let kl = ld(&g.kl);
                let ksl = ld(&g.ksl);
                // stored shear force carried into the new plane: rotate_minimal, rotate_about, projection
                let l_s = ld3(&g.l_s);
                let s_rot = {
                    // the linear state's normal is the bond's previous normal (`n_old`), so the
                    // bond's plane rotation `k`, `c` carries it too
                    let minimal = vadd(vadd(vscale(l_s, c), cross(k, l_s)), vscale(k, div(dot(k, l_s), add(one, c))));
                    let s1 = vsel(le(c, splat(-1.0 + 1e-12)), vneg(l_s), minimal);
                    let about =
                        vadd(vadd(vscale(s1, co), vscale(cross(n, s1), sn)), vscale(n, mul(dot(n, s1), sub(one, co))));
                    let s2 = vsel(phi_zero, s1, about);
                    vsel(active, vsub(s2, vscale(n, dot(n, s2))), vzero())
                };
                let n_force = max0(mul(kl, depth));
                let trial = vsub(s_rot, vscale(du_s, ksl));
                let limit = mul(splat(lp.friction), n_force);
                let tn = sqrt(dot(trial, trial));
                let slipping = gt(tn, limit);
                let s_new = vsel(slipping, vsel(gt(tn, zero), vscale(trial, div(limit, tn)), trial), trial);
                let slips = and(slipping, gt(ksl, zero));
                // (no lane slipping, the usual case: both are zero, as the selects would give)
                let (du_slip, slip_j) = if mask_bits(slips) == 0 {
                    (vzero(), zero)
                } else {
                    let du_slip = vsel(slips, vadd(du_s, vdiv(vsub(s_new, s_rot), ksl)), vzero());
                    (du_slip, sel(slips, max0(mul(splat(-0.5), dot(vadd(s_rot, s_new), du_slip))), zero))
                };
                let elastic = vsub(du_s, du_slip);
                let l_fnorm = ld(&g.l_fn);
                let l_energy = ld(&g.l_e);
                let e_kept = sub(
                    sub(l_energy, mul(mul(half, add(l_fnorm, n_force)), du_n)),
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
                slip_out = sel(pos, slip_j, zero);
                residual_out = andnot(pos, and(active, l_energy));
                strain_out = sel(pos, energy, zero);
                // the new linear state: updated where the face is compressed; else deactivated (an active
                // one reset to the defaults) with the bond's normal, point and the face's overlap
                let kept = |v: D| sel(pos, zero, andnot(active, v)); // closed: 0 if it was active, else as it was

                // area and stiffnesses: the face's where compressed; else zero, whether the part just
                // closed (reset to its defaults) or stayed open (an open part's are its defaults,
                // zero: the lanes do not keep them)
                let area = sel(pos, face, zero);
                let lkn = sel(pos, kl, zero);
                let lks = sel(pos, ksl, zero);
                let lfn = sel(pos, n_force, kept(l_fnorm));
                let lsf = V3 {
                    x: sel(pos, s_new.x, kept(l_s.x)),
                    y: sel(pos, s_new.y, kept(l_s.y)),
                    z: sel(pos, s_new.z, kept(l_s.z)),
                };
                let len = sel(pos, energy, kept(l_energy));
                // flags word: active (byte 0) = compressed, slipping (byte 1)
                let posi = _mm256_castpd_si256(pos);
                let slip_i = _mm256_or_si256(
                    _mm256_and_si256(posi, _mm256_castpd_si256(slipping)),
                    _mm256_andnot_si256(posi, _mm256_andnot_si256(_mm256_castpd_si256(active), old_slipping)),
                );
                let word = _mm256_castsi256_pd(_mm256_or_si256(
                    _mm256_and_si256(posi, _mm256_set1_epi64x(1)),
                    _mm256_and_si256(slip_i, _mm256_set1_epi64x(1 << 8)),
                ));
                put3(&mut g.l_p, point);
                put(&mut g.l_overlap, depth);
                put(&mut g.l_fn, lfn);
                put3(&mut g.l_s, lsf);
                put(&mut g.l_e, len);
                put(&mut g.l_word, word);
                lin = Some(LinOut { n, point, area, depth, kn: lkn, ks: lks, fnorm: lfn, s: lsf, energy: len, word });
            }
            let kmax = fmax(kn_all, ks_all);
            let k_tr = gersh(n, kn_all, ks_all);
            let rbound = p.bound_r.as_ptr() as *const u8;
            let rmax_a = gather(&rows(rbound, &g.ia, 8), 0);
            let rmax_b = gather(&rows(rbound, &g.ib, 8), 0);
            let k_rot_a = rot_k(ra_arm, kmax, rmax_a, k_rot);
            let k_rot_b = rot_k(rb_arm, kmax, rmax_b, k_rot);

            // ---- the scatter values and energy terms ----
            let mode = sel(tension, one, sel(broke, splat(2.0), zero));
            // the scatter values straight into the model's scatter records where their layout allows
            // (18 consecutive f64, `SCATTER_BYTES` each), else into `out`
            let srec = match scatter {
                Some(b) => [
                    b.add(ju[0] * SCATTER_BYTES),
                    b.add(ju[1] * SCATTER_BYTES),
                    b.add(ju[2] * SCATTER_BYTES),
                    b.add(ju[3] * SCATTER_BYTES),
                ],
                None => orec,
            };
            store4(srec, valid, 0, [f.x, f.y, f.z, torque_a.x]);
            store4(srec, valid, 32, [torque_a.y, torque_a.z, torque_b.x, torque_b.y]);
            store4(srec, valid, 64, [torque_b.z, k_tr.x, k_tr.y, k_tr.z]);
            store4(srec, valid, 96, [k_rot_a.x, k_rot_a.y, k_rot_a.z, k_rot_b.x]);
            let t = transpose([k_rot_b.y, k_rot_b.z, slip_out, residual_out]);
            if let Some(fs) = fused.as_deref_mut() {
                for l in 0..valid {
                    _mm_storeu_pd(srec[l].add(128) as *mut f64, _mm256_castpd256_pd128(t[l]));
                }
                // the contact loop's additions, bond by bond in contact order
                let (sl, rs, se, bs) = (lanes(slip_out), lanes(residual_out), lanes(strain_out), lanes(bond_strain));
                if p.lob.is_some() {
                    for l in 0..valid {
                        fs.acc[2] += sl[l];
                        fs.acc[3] += rs[l];
                        fs.acc[0] += se[l];
                        fs.acc[1] += bs[l];
                    }
                } else {
                    // (a broken bond adds no strain; a closing linear part's residual: below)
                    for l in 0..valid {
                        if broke_bits & (1 << l) == 0 {
                            fs.acc[1] += bs[l];
                        }
                    }
                }
            } else {
                for l in 0..valid {
                    _mm_storeu_pd(srec[l].add(128) as *mut f64, _mm256_castpd256_pd128(t[l]));
                    _mm_storeu_pd(orec[l].add(144) as *mut f64, _mm256_extractf128_pd::<1>(t[l]));
                }
                store4(orec, valid, 160, [strain_out, bond_strain, released, point.x]);
                store4(orec, valid, 192, [point.y, point.z, mode, zero]);
            }
            let rec = group_records(cp, g);
            if write_records || broke_bits != 0 {
                // eager mode, or a break: the records take the new state now
                put_records(rec, bond_off, valid, &st, ld(&g.tensile), lin.as_ref(), f);
            }
            // rare, per lane: breaks, and without the linear part an active linear state to close
            // (with the linear part and no break, the usual case, there is nothing to do:
            // `residual_first` is read only without the linear part)
            let lanes_left = if p.lob.is_some() && broke_bits == 0 { 0 } else { valid };
            for l in 0..lanes_left {
                let c = &mut *cp.add(ju[l]);
                match fused.as_deref_mut() {
                    Some(fs) => {
                        if p.lob.is_none() && c.linear.active {
                            fs.acc[3] += c.linear.deactivate();
                        }
                    }
                    None => {
                        let o = &mut *out.add(l);
                        o.residual_first = false;
                        if p.lob.is_none() && c.linear.active {
                            o.residual_first = true;
                            o.residual_first_j = c.linear.deactivate();
                        }
                    }
                }
                if broke_bits & (1 << l) != 0 {
                    let ev = BreakEvent {
                        mode: if mask_bits(tension) & (1 << l) != 0 { BreakMode::Tension } else { BreakMode::Shear },
                        released_energy_j: lanes(released)[l],
                        point: Point3::new(lanes(point.x)[l], lanes(point.y)[l], lanes(point.z)[l]),
                    };
                    let bond = c.bond.as_mut().expect("an intact bond");
                    bond.broken = Some(ev.mode);
                    if let Some(fs) = fused.as_deref_mut() {
                        fs.broke.push((fs.base + ju[l] as u32, ev));
                        if p.lob.is_none() {
                            // the scalar path's scatter record of a bond that broke alone
                            std::ptr::write_bytes(srec[l], 0, SCATTER_BYTES);
                        }
                    }
                    if p.lob.is_some() {
                        c.fresh_break = was & (1 << l) == 0;
                    } else {
                        c.fresh_break = true;
                        c.out = Default::default();
                    }
                }
            }
            broke_bits != 0
        }
    };
}

kernel!(step_bonds_avx2, group4_avx2, "avx2");
kernel!(step_bonds_evex, group4_evex, "avx2,avx512f,avx512vl");
