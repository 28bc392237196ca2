//! Four intact bonds at a time with explicit AVX2 intrinsics (eight, two groups of four, where the
//! CPU has AVX-512F/DQ/VL: [`w8`]): the contact loop's bonded step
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
    /// Where not null: the bodies' contact sums (12 f64 per body: force, torque, translational and
    /// rotational stiffness, as `Model::acc`), which the kernel then adds each bond's scatter
    /// values into, bond by bond in contact order, instead of writing its scatter record: the
    /// additions `add_chunk_scatter` makes from the records, in its order (one thread only).
    pub body_sums: *mut f64,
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
/// Whether the kernel's transposed loads apply: eight f64 fields from BODY_X (position, velocity,
/// two of the angular momentum) and four from BODY_W − 8 (the momentum's last, the angular
/// velocity), all initialised f64 fields of one record. Rust's layout of `Body` has them so
/// (rustc 1.95); another layout takes the field-by-field loads.
const BODY_ROWS: bool = BODY_V == BODY_X + 24 && offset_of!(Body, ang_mom_body) == BODY_V + 24 && BODY_W == BODY_V + 48;
// a rotation matrix is nine f64 in column order (the first eight are read as a row)
const _: () = assert!(std::mem::size_of::<nalgebra::Matrix3<f64>>() == 72);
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

/// Three lanes-vectors: x, y, z of a group's bonds (`T`: four lanes here, eight in [`w8`]).
#[derive(Clone, Copy)]
struct V3T<T> {
    x: T,
    y: T,
    z: T,
}
type V3 = V3T<D>;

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
/// The four consecutive f64 fields at byte offset `off` of each lane's record, one vector per
/// field: one unaligned load per record and a 4×4 transpose (4 loads and 8 shuffles where four
/// `gather`s take 16 loads and 12 shuffles; the same values).
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn cols4(r: &Rows, off: usize) -> [D; 4] {
    let a = _mm256_loadu_pd(r[0].add(off) as *const f64);
    let b = _mm256_loadu_pd(r[1].add(off) as *const f64);
    let c = _mm256_loadu_pd(r[2].add(off) as *const f64);
    let d = _mm256_loadu_pd(r[3].add(off) as *const f64);
    let (t0, t1) = (_mm256_unpacklo_pd(a, b), _mm256_unpackhi_pd(a, b));
    let (t2, t3) = (_mm256_unpacklo_pd(c, d), _mm256_unpackhi_pd(c, d));
    [
        _mm256_permute2f128_pd::<0x20>(t0, t2),
        _mm256_permute2f128_pd::<0x20>(t1, t3),
        _mm256_permute2f128_pd::<0x31>(t0, t2),
        _mm256_permute2f128_pd::<0x31>(t1, t3),
    ]
}
/// [`cols4`] for eight consecutive fields.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn cols8(r: &Rows, off: usize) -> [D; 8] {
    let [a, b, c, d] = cols4(r, off);
    let [e, f, g, h] = cols4(r, off + 32);
    [a, b, c, d, e, f, g, h]
}

/// The 3-vector operations on lanes (nalgebra's operation order), from the width's primitives in
/// scope where it is expanded: four lanes here, eight in [`w8`].
macro_rules! v3_ops {
    ($feat:literal) => {
        #[inline]
        #[target_feature(enable = $feat)]
        unsafe fn vadd(a: V3, b: V3) -> V3 {
            V3 { x: add(a.x, b.x), y: add(a.y, b.y), z: add(a.z, b.z) }
        }
        #[inline]
        #[target_feature(enable = $feat)]
        unsafe fn vsub(a: V3, b: V3) -> V3 {
            V3 { x: sub(a.x, b.x), y: sub(a.y, b.y), z: sub(a.z, b.z) }
        }
        #[inline]
        #[target_feature(enable = $feat)]
        unsafe fn vneg(a: V3) -> V3 {
            V3 { x: neg(a.x), y: neg(a.y), z: neg(a.z) }
        }
        /// v · s per component.
        #[inline]
        #[target_feature(enable = $feat)]
        unsafe fn vscale(a: V3, s: D) -> V3 {
            V3 { x: mul(a.x, s), y: mul(a.y, s), z: mul(a.z, s) }
        }
        /// v / s per component (nalgebra's `Div<f64>`).
        #[inline]
        #[target_feature(enable = $feat)]
        unsafe fn vdiv(a: V3, s: D) -> V3 {
            V3 { x: div(a.x, s), y: div(a.y, s), z: div(a.z, s) }
        }
        #[inline]
        #[target_feature(enable = $feat)]
        unsafe fn vsel(m: D, a: V3, b: V3) -> V3 {
            V3 { x: sel(m, a.x, b.x), y: sel(m, a.y, b.y), z: sel(m, a.z, b.z) }
        }
        #[inline]
        #[target_feature(enable = $feat)]
        unsafe fn vzero() -> V3 {
            let z = dzero();
            V3 { x: z, y: z, z }
        }
        /// nalgebra's dot (and `norm_squared`): (a₀b₀ + a₁b₁) + a₂b₂.
        #[inline]
        #[target_feature(enable = $feat)]
        unsafe fn dot(a: V3, b: V3) -> D {
            add(add(mul(a.x, b.x), mul(a.y, b.y)), mul(a.z, b.z))
        }
        /// nalgebra's cross.
        #[inline]
        #[target_feature(enable = $feat)]
        unsafe fn cross(a: V3, b: V3) -> V3 {
            V3 {
                x: sub(mul(a.y, b.z), mul(a.z, b.y)),
                y: sub(mul(a.z, b.x), mul(a.x, b.z)),
                z: sub(mul(a.x, b.y), mul(a.y, b.x)),
            }
        }
        /// Rotation matrix (rows of lanes) times vector: row i = (m_i0 x₀ + m_i1 x₁) + m_i2 x₂.
        #[inline]
        #[target_feature(enable = $feat)]
        unsafe fn matvec(r: &[[D; 3]; 3], v: V3) -> V3 {
            let row = |i: usize| add(add(mul(r[i][0], v.x), mul(r[i][1], v.y)), mul(r[i][2], v.z));
            V3 { x: row(0), y: row(1), z: row(2) }
        }
        /// The model's `gersh`: per axis kn x x + ks (1 − x x).
        #[inline]
        #[target_feature(enable = $feat)]
        unsafe fn gersh(n: V3, kn: D, ks: D) -> V3 {
            let one = splat(1.0);
            let g = |x: D| add(mul(mul(kn, x), x), mul(ks, sub(one, mul(x, x))));
            V3 { x: g(n.x), y: g(n.y), z: g(n.z) }
        }
        /// The model's `rot_k` (lever arm capped at `rmax`) plus the rotational stiffness `krot`.
        #[inline]
        #[target_feature(enable = $feat)]
        unsafe fn rot_k(r: V3, k: D, rmax: D, krot: D) -> V3 {
            let l2 = dot(r, r);
            // a contact point lies in its block, so the cap (a square root and a division)
            // is almost never taken: skipped where no lane needs it (the same bits)
            let over = gt(l2, mul(rmax, rmax));
            let r = if mask_bits(over) == 0 { r } else { vsel(over, vscale(r, div(rmax, sqrt(l2))), r) };
            let (x2, y2, z2) = (mul(r.x, r.x), mul(r.y, r.y), mul(r.z, r.z));
            V3 {
                x: add(mul(add(y2, z2), k), krot),
                y: add(mul(add(x2, z2), k), krot),
                z: add(mul(add(x2, y2), k), krot),
            }
        }
    };
}
v3_ops!("avx2");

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
    if wide() {
        step_bonds_wide(cs, lanes, p, out, scatter, write_records, bond_off, fused)
    } else if evex() {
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

/// The bond's state after a step, one group's lanes.
#[derive(Clone, Copy)]
struct BondStateT<T> {
    n: V3T<T>,
    fnorm: T,
    sf: V3T<T>,
    mt: T,
    bm: V3T<T>,
}
type BondState = BondStateT<D>;

/// The linear part's new state, one group's lanes (the record's 16 words).
#[derive(Clone, Copy)]
struct LinOutT<T> {
    n: V3T<T>,
    point: V3T<T>,
    area: T,
    depth: T,
    kn: T,
    ks: T,
    fnorm: T,
    s: V3T<T>,
    energy: T,
    word: T,
}
type LinOut = LinOutT<D>;

/// What the lane arithmetic of a bonded step ([`lane_step`]) hands to the stores: the new
/// state, the scatter values and energy terms, and the masks the per-lane work reads.
#[derive(Clone, Copy)]
struct ResT<T> {
    st: BondStateT<T>,
    lin: Option<LinOutT<T>>,
    /// The linear part's `active` flag before the step (all-ones lanes; zero without the part).
    active: T,
    f: V3T<T>,
    torque_a: V3T<T>,
    torque_b: V3T<T>,
    k_tr: V3T<T>,
    k_rot_a: V3T<T>,
    k_rot_b: V3T<T>,
    slip_out: T,
    residual_out: T,
    strain_out: T,
    bond_strain: T,
    released: T,
    point: V3T<T>,
    mode: T,
    tension: T,
    broke: T,
}
type Res = ResT<D>;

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

/// Whether the kernel runs two groups at a time in AVX-512 registers ([`w8`]; also needs
/// AVX-512DQ): where [`evex`] holds, unless `BBM_BOND_LANES=4` (the four-lane AVX-512VL build,
/// for comparisons). The same bits either way.
pub(crate) fn wide() -> bool {
    static WIDE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    evex()
        && *WIDE.get_or_init(|| {
            std::arch::is_x86_feature_detected!("avx512dq") && std::env::var("BBM_BOND_LANES").as_deref() != Ok("4")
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

// ---- what the shared step reads and writes of a group (four lanes; [`w8`]: a pair of groups) ----

/// Lanes that are all set: the mask of every lane.
const ALL: i32 = 0b1111;
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn dzero() -> D {
    _mm256_setzero_pd()
}
/// Every lane holding the bits `u`.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn bits(u: u64) -> D {
    _mm256_castsi256_pd(_mm256_set1_epi64x(u as i64))
}
/// [`flag`] as an all-ones lane mask.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn flag_pd(word: D, b: i64) -> D {
    _mm256_castsi256_pd(flag(word, b))
}
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn from_lanes(a: [f64; 4]) -> D {
    _mm256_loadu_pd(a.as_ptr())
}
/// The field `f` of the group's lanes.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn ldf(g: &Group, f: impl Fn(&Group) -> &L) -> D {
    ld(f(g))
}
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn ldf3(g: &Group, f: impl Fn(&Group) -> &[L; 3]) -> V3 {
    ld3(f(g))
}
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn putf(g: &mut Group, f: impl Fn(&mut Group) -> &mut L, x: D) {
    put(f(g), x)
}
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn putf3(g: &mut Group, f: impl Fn(&mut Group) -> &mut [L; 3], x: V3) {
    put3(f(g), x)
}
/// The records of the lanes' bodies `idx` (A or B) in the array at `base` (`size` bytes each).
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn rows_g(g: &Group, idx: impl Fn(&Group) -> &[u32; 4], base: *const u8, size: usize) -> Rows {
    rows(base, idx(g), size)
}

/// The lane arithmetic of one bonded step (`bond_step` + `bond_step_linear` in sim/src/model.rs):
/// geometry from the rotation-matrix caches, kinematics, the bond law, the linear part in
/// parallel on the bonded face, and the forces, torques and time-step stiffnesses, from the
/// lanes `$g` (their new state is stored into them) and the pass `$p`; a [`ResT`] for the stores.
/// Expanded where the primitives in scope (`add`, `ldf`, `gather`, ...) are those of one vector
/// width: four lanes (a [`Group`]) or eight ([`w8`], two groups), the same IEEE operations per
/// lane in the same order either way, so the same bits.
macro_rules! lane_step {
    ($g:ident, $p:ident) => {{
        let body = $p.bodies.as_ptr() as *const u8;
        let size = std::mem::size_of::<Body>();
        let (xa_i, xb_i) = (rows_g(&*$g, |x| &x.ia, body, size), rows_g(&*$g, |x| &x.ib, body, size));
        let rbase = $p.rotm.as_ptr() as *const u8;
        let m3 = std::mem::size_of::<Matrix3<f64>>();
        let (ra_i, rb_i) = (rows_g(&*$g, |x| &x.ia, rbase, m3), rows_g(&*$g, |x| &x.ib, rbase, m3));
        let zero = dzero();
        let one = splat(1.0);
        let half = splat(0.5);

        // ---- geometry (Bond::current_geometry_rm) ----
        // the bodies' position and velocity (six consecutive fields, then two of the angular
        // momentum) and angular velocity (after the momentum's last field), transposed where
        // `Body`'s layout has them in that order (field by field otherwise: the same values)
        let (xa, xb, va, vb, wa, wb) = if BODY_ROWS {
            let (xva, xvb) = (cols8(&xa_i, BODY_X), cols8(&xb_i, BODY_X));
            let (lwa, lwb) = (cols4(&xa_i, BODY_W - 8), cols4(&xb_i, BODY_W - 8));
            (
                V3 { x: xva[0], y: xva[1], z: xva[2] },
                V3 { x: xvb[0], y: xvb[1], z: xvb[2] },
                V3 { x: xva[3], y: xva[4], z: xva[5] },
                V3 { x: xvb[3], y: xvb[4], z: xvb[5] },
                V3 { x: lwa[1], y: lwa[2], z: lwa[3] },
                V3 { x: lwb[1], y: lwb[2], z: lwb[3] },
            )
        } else {
            (
                gather3(&xa_i, BODY_X),
                gather3(&xb_i, BODY_X),
                gather3(&xa_i, BODY_V),
                gather3(&xb_i, BODY_V),
                gather3(&xa_i, BODY_W),
                gather3(&xb_i, BODY_W),
            )
        };
        let (n, point) = {
            // nalgebra matrices are column-major: (i, j) at (3 j + i) × 8 bytes; the first eight
            // transposed, the last gathered (written out: a function or closure here is not
            // always inlined)
            let (a, b) = (&ra_i, &rb_i);
            let (ca, cb) = (cols8(a, 0), cols8(b, 0));
            let ra = [[ca[0], ca[3], ca[6]], [ca[1], ca[4], ca[7]], [ca[2], ca[5], gather(a, 64)]];
            let rb = [[cb[0], cb[3], cb[6]], [cb[1], cb[4], cb[7]], [cb[2], cb[5], gather(b, 64)]];
            let pa = vadd(matvec(&ra, ldf3(&*$g, |x| &x.pia)), xa);
            let pb = vadd(matvec(&rb, ldf3(&*$g, |x| &x.pib)), xb);
            let s = vadd(matvec(&ra, ldf3(&*$g, |x| &x.nia)), matvec(&rb, ldf3(&*$g, |x| &x.nib)));
            (vdiv(s, sqrt(dot(s, s))), vscale(vadd(pa, pb), half))
        };

        // ---- kinematics (BondKinematics::from_motion) ----
        let ra_arm = vsub(point, xa);
        let rb_arm = vsub(point, xb);
        let dt = splat($p.dt_s);
        let (du, dth, phi) = {
            let ua = vadd(va, cross(wa, ra_arm));
            let ub = vadd(vb, cross(wb, rb_arm));
            (vscale(vsub(ub, ua), dt), vscale(vsub(wb, wa), dt), mul(mul(half, dot(vadd(wa, wb), n)), dt))
        };
        // small_sin_cos: the Taylor branch in lanes, the library call per lane outside its range
        let (sn, co) = if mask_bits(lt(abs(phi), splat(1e-3))) == ALL {
            let p2 = mul(phi, phi);
            let sn = mul(phi, sub(one, mul(mul(p2, splat(1.0 / 6.0)), sub(one, mul(p2, splat(1.0 / 20.0))))));
            let co = sub(one, mul(mul(half, p2), sub(one, mul(p2, splat(1.0 / 12.0)))));
            (sn, co)
        } else {
            let sc = lanes(phi).map(small_sin_cos);
            (from_lanes(sc.map(|s| s.0)), from_lanes(sc.map(|s| s.1)))
        };
        let phi_zero = eq(phi, zero);

        // ---- the bond law (Bond::update, intact) ----
        let du_n = dot(n, du);
        let du_s = vsub(du, vscale(n, du_n));
        let kn = ldf(&*$g, |x| &x.kn);
        let ks = ldf(&*$g, |x| &x.ks);
        let kt = ldf(&*$g, |x| &x.kt);
        let kb = ldf(&*$g, |x| &x.kb);
        // the rotation of the contact plane since the last step, shared by the bond and the linear
        // part (whose normal is the bond's: both take the new normal every step)
        let n_old = ldf3(&*$g, |x| &x.n);
        let k = cross(n_old, n);
        let c = dot(n_old, n);
        let (st, tension, broke, released, bond_strain) = {
            let mut sf = ldf3(&*$g, |x| &x.sf);
            let mut bm = ldf3(&*$g, |x| &x.bm);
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
            let fnorm = sub(ldf(&*$g, |x| &x.fnorm), mul(kn, du_n));
            sf = vsub(sf, vscale(du_s, ks));
            let mt = sub(ldf(&*$g, |x| &x.mt), mul(kt, dth_t));
            bm = vsub(bm, vscale(dth_b, kb));
            let inv_area = ldf(&*$g, |x| &x.inv_area);
            let r_over_i = ldf(&*$g, |x| &x.r_over_i);
            let sigma = add(mul(neg(fnorm), inv_area), mul(sqrt(dot(bm, bm)), r_over_i));
            // R̄/J̄ = ½ R̄/Ī exactly (the lanes do not keep it, `soa::fill_lane`)
            let tau = add(mul(sqrt(dot(sf, sf)), inv_area), mul(abs(mt), mul(half, r_over_i)));
            let tension = gt(sigma, ldf(&*$g, |x| &x.tensile));
            let shear = andnot(tension, gt(tau, ldf(&*$g, |x| &x.shear_strength)));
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
            putf3(&mut *$g, |x| &mut x.n, n);
            putf(&mut *$g, |x| &mut x.fnorm, fnorm);
            putf3(&mut *$g, |x| &mut x.sf, sf);
            putf(&mut *$g, |x| &mut x.mt, mt);
            putf3(&mut *$g, |x| &mut x.bm, bm);
            (BondState { n, fnorm, sf, mt, bm }, tension, broke, released, bond_strain)
        };

        // ---- forces on B, torques (bond_step / bond_step_linear) ----
        let mut f = vadd(vscale(n, st.fnorm), st.sf);
        let m = vadd(vscale(n, st.mt), st.bm);
        let mut torque_b = vadd(cross(rb_arm, f), m);
        let mut torque_a = vsub(vneg(cross(ra_arm, f)), m);
        let k_rot = fmax(kt, kb);
        let (mut kn_all, mut ks_all) = (kn, ks);
        let (mut slip_out, mut residual_out, mut strain_out) = (zero, zero, zero);

        // ---- the linear part in parallel on the bonded face (contact::linear_update) ----
        let mut was_active = zero;
        let mut lin = None;
        if let Some(lp) = $p.lob {
            let word_old = ldf(&*$g, |x| &x.l_word);
            let active = flag_pd(word_old, 1);
            let old_slipping = flag_pd(word_old, 1 << 8);
            was_active = active;
            let depth = sub(ldf(&*$g, |x| &x.l_overlap), du_n);
            let pos = gt(depth, zero);
            let face = ldf(&*$g, |x| &x.face);
            let kl = ldf(&*$g, |x| &x.kl);
            let ksl = ldf(&*$g, |x| &x.ksl);
            // stored shear force carried into the new plane: rotate_minimal, rotate_about, projection
            let l_s = ldf3(&*$g, |x| &x.l_s);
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
            let l_fnorm = ldf(&*$g, |x| &x.l_fn);
            let l_energy = ldf(&*$g, |x| &x.l_e);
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
            // flags word: active (byte 0) = compressed, slipping (byte 1): kept where closed and
            // not active before
            let slip_m = or(and(pos, slipping), andnot(pos, andnot(active, old_slipping)));
            let word = or(and(pos, bits(1)), and(slip_m, bits(1 << 8)));
            putf3(&mut *$g, |x| &mut x.l_p, point);
            putf(&mut *$g, |x| &mut x.l_overlap, depth);
            putf(&mut *$g, |x| &mut x.l_fn, lfn);
            putf3(&mut *$g, |x| &mut x.l_s, lsf);
            putf(&mut *$g, |x| &mut x.l_e, len);
            putf(&mut *$g, |x| &mut x.l_word, word);
            lin = Some(LinOut { n, point, area, depth, kn: lkn, ks: lks, fnorm: lfn, s: lsf, energy: len, word });
        }
        let kmax = fmax(kn_all, ks_all);
        let k_tr = gersh(n, kn_all, ks_all);
        let rbound = $p.bound_r.as_ptr() as *const u8;
        let rmax_a = gather(&rows_g(&*$g, |x| &x.ia, rbound, 8), 0);
        let rmax_b = gather(&rows_g(&*$g, |x| &x.ib, rbound, 8), 0);
        let k_rot_a = rot_k(ra_arm, kmax, rmax_a, k_rot);
        let k_rot_b = rot_k(rb_arm, kmax, rmax_b, k_rot);
        let mode = sel(tension, one, sel(broke, splat(2.0), zero));
        Res {
            st,
            lin,
            active: was_active,
            f,
            torque_a,
            torque_b,
            k_tr,
            k_rot_a,
            k_rot_b,
            slip_out,
            residual_out,
            strain_out,
            bond_strain,
            released,
            point,
            mode,
            tension,
            broke,
        }
    }};
}

/// Adds the scatter values `v` (force on B, torques on A and B, translational stiffness,
/// rotational stiffnesses on A and B) of a group's first `valid` lanes into the bodies' sums
/// (12 f64 per body, `Fused::body_sums`), lane by lane in order, A's then B's: what
/// `add_chunk_scatter` adds from the scatter records, in its order. A subtracts the force as
/// the sum of its negation (x − F = x + (−F) exactly, signed zeros included). Lanes set in
/// `zeroed` add the zero record of a bond that broke alone. Always inlined, in the build of the
/// kernel that calls it (see [`stores`]).
#[inline(always)]
unsafe fn add_body_sums(sums: *mut f64, ia: &[u32; 4], ib: &[u32; 4], valid: usize, zeroed: D, v: [V3; 6]) {
    let [mut f, mut ta, mut tb, mut ktr, mut kra, mut krb] = v;
    if mask_bits(zeroed) != 0 {
        let z = vzero();
        (f, ta, tb) = (vsel(zeroed, z, f), vsel(zeroed, z, ta), vsel(zeroed, z, tb));
        (ktr, kra, krb) = (vsel(zeroed, z, ktr), vsel(zeroed, z, kra), vsel(zeroed, z, krb));
    }
    let nf = vneg(f);
    // each lane's twelve values for A and for B, as three rows of four (the sums' layout)
    let a = [
        transpose([nf.x, nf.y, nf.z, ta.x]),
        transpose([ta.y, ta.z, ktr.x, ktr.y]),
        transpose([ktr.z, kra.x, kra.y, kra.z]),
    ];
    let b = [
        transpose([f.x, f.y, f.z, tb.x]),
        transpose([tb.y, tb.z, ktr.x, ktr.y]),
        transpose([ktr.z, krb.x, krb.y, krb.z]),
    ];
    let add_into = |base: *mut f64, rows: [D; 3]| {
        for (k, row) in rows.into_iter().enumerate() {
            let p = base.add(4 * k);
            _mm256_storeu_pd(p, _mm256_add_pd(_mm256_loadu_pd(p), row));
        }
    };
    for l in 0..valid {
        add_into(sums.add(12 * ia[l] as usize), [a[0][l], a[1][l], a[2][l]]);
        add_into(sums.add(12 * ib[l] as usize), [b[0][l], b[1][l], b[2][l]]);
    }
}

/// The stores of group `g`'s results `r`: the scatter values (into the model's records or
/// `out`), the energy sums or terms, the contact records where they are written, and the
/// breaks. Returns whether a bond broke.
///
/// Always inlined and built for no target features of its own: it takes those of the kernel it
/// is inlined into (AVX2, AVX-512VL or AVX-512), whose primitives it then inlines in turn.
#[inline(always)]
#[allow(clippy::too_many_arguments, clippy::needless_range_loop)] // one lane index into arrays and masks
unsafe fn stores(
    cp: *mut Contact,
    bond_off: usize,
    g: &Group,
    p: &Pass,
    out: *mut BondOut,
    scatter: Option<*mut u8>,
    write_records: bool,
    mut fused: Option<&mut Fused>,
    r: &Res,
) -> bool {
    let ju = [g.ju[0] as usize, g.ju[1] as usize, g.ju[2] as usize, g.ju[3] as usize];
    let valid = g.valid as usize;
    let last = valid - 1;
    let orec = [
        out as *mut u8,
        out.add(1.min(last)) as *mut u8,
        out.add(2.min(last)) as *mut u8,
        out.add(3.min(last)) as *mut u8,
    ];
    let zero = _mm256_setzero_pd();
    let broke_bits = mask_bits(r.broke);
    let was = if r.lin.is_some() { mask_bits(r.active) } else { 0 };
    let (f, torque_a, torque_b, k_tr, k_rot_a, k_rot_b) = (r.f, r.torque_a, r.torque_b, r.k_tr, r.k_rot_a, r.k_rot_b);
    let (slip_out, residual_out, strain_out, point) = (r.slip_out, r.residual_out, r.strain_out, r.point);
    // ---- the scatter values and energy terms ----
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
    // the record's last two values, then (without `fused`) `out`'s slip and residual
    let t = transpose([k_rot_b.y, k_rot_b.z, slip_out, residual_out]);
    let body_sums = fused.as_deref().map_or(std::ptr::null_mut(), |fs| fs.body_sums);
    if body_sums.is_null() {
        store4(srec, valid, 0, [f.x, f.y, f.z, torque_a.x]);
        store4(srec, valid, 32, [torque_a.y, torque_a.z, torque_b.x, torque_b.y]);
        store4(srec, valid, 64, [torque_b.z, k_tr.x, k_tr.y, k_tr.z]);
        store4(srec, valid, 96, [k_rot_a.x, k_rot_a.y, k_rot_a.z, k_rot_b.x]);
        for l in 0..valid {
            _mm_storeu_pd(srec[l].add(128) as *mut f64, _mm256_castpd256_pd128(t[l]));
        }
    } else {
        // the bodies' sums take the values straight away; a bond that broke alone
        // (without the linear part) adds the zero record the scalar path leaves
        let zeroed = if p.lob.is_none() && broke_bits != 0 { r.broke } else { zero };
        add_body_sums(body_sums, &g.ia, &g.ib, valid, zeroed, [f, torque_a, torque_b, k_tr, k_rot_a, k_rot_b]);
    }
    if let Some(fs) = fused.as_deref_mut() {
        // the contact loop's additions, bond by bond in contact order
        let (sl, rs, se, bs) = (lanes(slip_out), lanes(residual_out), lanes(strain_out), lanes(r.bond_strain));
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
            _mm_storeu_pd(orec[l].add(144) as *mut f64, _mm256_extractf128_pd::<1>(t[l]));
        }
        store4(orec, valid, 160, [strain_out, r.bond_strain, r.released, point.x]);
        store4(orec, valid, 192, [point.y, point.z, r.mode, zero]);
    }
    let rec = group_records(cp, g);
    if write_records || broke_bits != 0 {
        // eager mode, or a break: the records take the new state now
        put_records(rec, bond_off, valid, &r.st, ld(&g.tensile), r.lin.as_ref(), f);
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
                mode: if mask_bits(r.tension) & (1 << l) != 0 { BreakMode::Tension } else { BreakMode::Shear },
                released_energy_j: lanes(r.released)[l],
                point: Point3::new(lanes(point.x)[l], lanes(point.y)[l], lanes(point.z)[l]),
            };
            let bond = c.bond.as_mut().expect("an intact bond");
            bond.broken = Some(ev.mode);
            if let Some(fs) = fused.as_deref_mut() {
                fs.broke.push((fs.base + ju[l] as u32, ev));
                if p.lob.is_none() && fs.body_sums.is_null() {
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

/// The kernel ([`step_bonds`]) and its group of four, compiled
/// for the target features `$feat`: the same source (hence the same IEEE operations per lane, the
/// same bits) for plain AVX2, for AVX-512VL, where the 256-bit operations may use 32 vector
/// registers (EVEX encoding) instead of 16 and the straight-line kernel spills far less, and
/// (`pairs`) for AVX-512 proper, where two groups run as eight lanes ([`w8::step`]) and only a
/// chunk's odd last group runs alone.
macro_rules! kernel {
    ($step:ident, $group:ident, $feat:literal, $pairs:literal) => {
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
            let mut gi = 0;
            while gi < ng {
                let pair = $pairs && gi + 1 < ng;
                if pair {
                    for ahead in [gi + PREFETCH_GROUPS, gi + PREFETCH_GROUPS + 1] {
                        if ahead < ng {
                            prefetch_bodies(&*gp.add(ahead), p);
                        }
                    }
                    let (g0, g1) = (&mut *gp.add(gi), &mut *gp.add(gi + 1));
                    let (r0, r1) = w8::step(g0, g1, p);
                    let o = out.as_mut_ptr().add(4 * gi);
                    broke |= stores(cp, bond_off, g0, p, o, scatter, write_records, fused.as_deref_mut(), &r0);
                    broke |= stores(cp, bond_off, g1, p, o.add(4), scatter, write_records, fused.as_deref_mut(), &r1);
                    gi += 2;
                } else {
                    if gi + PREFETCH_GROUPS < ng {
                        prefetch_bodies(&*gp.add(gi + PREFETCH_GROUPS), p);
                    }
                    let g = &mut *gp.add(gi);
                    let o = out.as_mut_ptr().add(4 * gi);
                    broke |= $group(cp, bond_off, g, p, o, scatter, write_records, fused.as_deref_mut());
                    gi += 1;
                }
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
            fused: Option<&mut Fused>,
        ) -> bool {
            let r = lane_step!(g, p);
            stores(cp, bond_off, g, p, out, scatter, write_records, fused, &r)
        }
    };
}

kernel!(step_bonds_avx2, group4_avx2, "avx2", false);
kernel!(step_bonds_evex, group4_evex, "avx2,avx512f,avx512vl", false);
kernel!(step_bonds_wide, group4_wide, "avx2,avx512f,avx512dq,avx512vl", true);

/// Eight lanes (two [`Group`]s) of [`lane_step`] in AVX-512 registers: the primitives of the
/// four-lane kernel on `__m512d`, with the lane masks kept as all-ones vectors (as AVX2's compares
/// give them) so that the shared step reads the same; each lane performs the same IEEE operations,
/// so the same bits as two groups of four.
mod w8 {
    use super::{
        small_sin_cos, Body, BondStateT, Group, LinOutT, Pass, ResT, BODY_ROWS, BODY_V, BODY_W, BODY_X, L, V3T,
    };
    use nalgebra::Matrix3;
    use std::arch::x86_64::*;

    type D = __m512d;
    type V3 = V3T<D>;
    type BondState = BondStateT<D>;
    type LinOut = LinOutT<D>;
    type Res = ResT<D>;
    type Rows = [*const u8; 8];
    const ALL: i32 = 0xff;

    /// Two groups, lanes 0–3 and 4–7.
    struct Pair<'a>(&'a mut Group, &'a mut Group);

    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn splat(x: f64) -> D {
        _mm512_set1_pd(x)
    }
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn dzero() -> D {
        _mm512_setzero_pd()
    }
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn bits(u: u64) -> D {
        _mm512_castsi512_pd(_mm512_set1_epi64(u as i64))
    }
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn add(a: D, b: D) -> D {
        _mm512_add_pd(a, b)
    }
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn sub(a: D, b: D) -> D {
        _mm512_sub_pd(a, b)
    }
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn mul(a: D, b: D) -> D {
        _mm512_mul_pd(a, b)
    }
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn div(a: D, b: D) -> D {
        _mm512_div_pd(a, b)
    }
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn sqrt(a: D) -> D {
        _mm512_sqrt_pd(a)
    }
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn neg(a: D) -> D {
        _mm512_xor_pd(a, _mm512_set1_pd(-0.0))
    }
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn abs(a: D) -> D {
        _mm512_andnot_pd(_mm512_set1_pd(-0.0), a)
    }
    /// `a.max(0.0)`: vmaxpd gives its second operand (0) where `a` is NaN, as AVX2's does.
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn max0(a: D) -> D {
        _mm512_max_pd(a, _mm512_setzero_pd())
    }
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn fmax(a: D, b: D) -> D {
        let m = _mm512_max_pd(a, b); // b where either is NaN
        _mm512_mask_blend_pd(_mm512_cmp_pd_mask::<_CMP_UNORD_Q>(b, b), m, a)
    }
    /// A compare's lane mask as all-ones lanes.
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn vmask(k: __mmask8) -> D {
        _mm512_castsi512_pd(_mm512_movm_epi64(k))
    }
    /// All-ones lanes as a lane mask (their sign bits, as AVX2's blends read them).
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn kmask(m: D) -> __mmask8 {
        _mm512_movepi64_mask(_mm512_castpd_si512(m))
    }
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn gt(a: D, b: D) -> D {
        vmask(_mm512_cmp_pd_mask::<_CMP_GT_OQ>(a, b))
    }
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn le(a: D, b: D) -> D {
        vmask(_mm512_cmp_pd_mask::<_CMP_LE_OQ>(a, b))
    }
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn lt(a: D, b: D) -> D {
        vmask(_mm512_cmp_pd_mask::<_CMP_LT_OQ>(a, b))
    }
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn eq(a: D, b: D) -> D {
        vmask(_mm512_cmp_pd_mask::<_CMP_EQ_OQ>(a, b))
    }
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn and(a: D, b: D) -> D {
        _mm512_and_pd(a, b)
    }
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn or(a: D, b: D) -> D {
        _mm512_or_pd(a, b)
    }
    /// `!a & b`.
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn andnot(a: D, b: D) -> D {
        _mm512_andnot_pd(a, b)
    }
    /// `if m { a } else { b }` per lane.
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn sel(m: D, a: D, b: D) -> D {
        _mm512_mask_blend_pd(kmask(m), b, a)
    }
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn mask_bits(m: D) -> i32 {
        i32::from(kmask(m))
    }
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn lanes(a: D) -> [f64; 8] {
        let mut out = [0.0; 8];
        _mm512_storeu_pd(out.as_mut_ptr(), a);
        out
    }
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn from_lanes(a: [f64; 8]) -> D {
        _mm512_loadu_pd(a.as_ptr())
    }
    /// All-ones lanes where the flags word has bit `b`.
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn flag_pd(word: D, b: i64) -> D {
        let m = _mm512_set1_epi64(b);
        vmask(_mm512_cmpeq_epi64_mask(_mm512_and_si512(_mm512_castpd_si512(word), m), m))
    }
    /// As the four-lane `gather`: scalar loads.
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn gather(r: &Rows, off: usize) -> D {
        let f = |l: usize| *(r[l].add(off) as *const f64);
        _mm512_set_pd(f(7), f(6), f(5), f(4), f(3), f(2), f(1), f(0))
    }
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn gather3(r: &Rows, off: usize) -> V3 {
        V3 { x: gather(r, off), y: gather(r, off + 8), z: gather(r, off + 16) }
    }
    /// As the four-lane `cols8`: one unaligned 512-bit load per record and an 8×8 transpose
    /// (8 loads and 24 shuffles where eight `gather`s take 64 loads and 56 shuffles).
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn cols8(r: &Rows, off: usize) -> [D; 8] {
        let row = |l: usize| r[l].add(off) as *const f64;
        let (a, b) = (_mm512_loadu_pd(row(0)), _mm512_loadu_pd(row(1)));
        let (c, d) = (_mm512_loadu_pd(row(2)), _mm512_loadu_pd(row(3)));
        let (e, f) = (_mm512_loadu_pd(row(4)), _mm512_loadu_pd(row(5)));
        let (g, h) = (_mm512_loadu_pd(row(6)), _mm512_loadu_pd(row(7)));
        // pairs of rows interleaved: [a0 b0 a2 b2 a4 b4 a6 b6], [a1 b1 a3 b3 ...], ...
        let (t0, t1) = (_mm512_unpacklo_pd(a, b), _mm512_unpackhi_pd(a, b));
        let (t2, t3) = (_mm512_unpacklo_pd(c, d), _mm512_unpackhi_pd(c, d));
        let (t4, t5) = (_mm512_unpacklo_pd(e, f), _mm512_unpackhi_pd(e, f));
        let (t6, t7) = (_mm512_unpacklo_pd(g, h), _mm512_unpackhi_pd(g, h));
        // 128-bit lanes 0, 2 of each of two (0x88) or 1, 3 (0xdd)
        let (u0, u1) = (_mm512_shuffle_f64x2::<0x88>(t0, t2), _mm512_shuffle_f64x2::<0xdd>(t0, t2));
        let (u2, u3) = (_mm512_shuffle_f64x2::<0x88>(t1, t3), _mm512_shuffle_f64x2::<0xdd>(t1, t3));
        let (u4, u5) = (_mm512_shuffle_f64x2::<0x88>(t4, t6), _mm512_shuffle_f64x2::<0xdd>(t4, t6));
        let (u6, u7) = (_mm512_shuffle_f64x2::<0x88>(t5, t7), _mm512_shuffle_f64x2::<0xdd>(t5, t7));
        [
            _mm512_shuffle_f64x2::<0x88>(u0, u4),
            _mm512_shuffle_f64x2::<0x88>(u2, u6),
            _mm512_shuffle_f64x2::<0x88>(u1, u5),
            _mm512_shuffle_f64x2::<0x88>(u3, u7),
            _mm512_shuffle_f64x2::<0xdd>(u0, u4),
            _mm512_shuffle_f64x2::<0xdd>(u2, u6),
            _mm512_shuffle_f64x2::<0xdd>(u1, u5),
            _mm512_shuffle_f64x2::<0xdd>(u3, u7),
        ]
    }
    /// As the four-lane `cols4`: two 4×4 transposes of 256-bit loads, joined.
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn cols4(r: &Rows, off: usize) -> [D; 4] {
        let lo = super::cols4(&[r[0], r[1], r[2], r[3]], off);
        let hi = super::cols4(&[r[4], r[5], r[6], r[7]], off);
        [0, 1, 2, 3].map(|k| _mm512_insertf64x4::<1>(_mm512_castpd256_pd512(lo[k]), hi[k]))
    }
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn ldf(g: &Pair, f: impl Fn(&Group) -> &L) -> D {
        let lo = _mm512_castpd256_pd512(_mm256_load_pd(f(g.0).as_ptr()));
        _mm512_insertf64x4::<1>(lo, _mm256_load_pd(f(g.1).as_ptr()))
    }
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn ldf3(g: &Pair, f: impl Fn(&Group) -> &[L; 3]) -> V3 {
        V3 { x: ldf(g, |x| &f(x)[0]), y: ldf(g, |x| &f(x)[1]), z: ldf(g, |x| &f(x)[2]) }
    }
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn putf(g: &mut Pair, f: impl Fn(&mut Group) -> &mut L, x: D) {
        _mm256_store_pd(f(g.0).as_mut_ptr(), lo(x));
        _mm256_store_pd(f(g.1).as_mut_ptr(), hi(x));
    }
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn putf3(g: &mut Pair, f: impl Fn(&mut Group) -> &mut [L; 3], x: V3) {
        putf(g, |y| &mut f(y)[0], x.x);
        putf(g, |y| &mut f(y)[1], x.y);
        putf(g, |y| &mut f(y)[2], x.z);
    }
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn rows_g(g: &Pair, idx: impl Fn(&Group) -> &[u32; 4], base: *const u8, size: usize) -> Rows {
        let (a, b) = (idx(g.0), idx(g.1));
        let r = |k: u32| base.add(k as usize * size);
        [r(a[0]), r(a[1]), r(a[2]), r(a[3]), r(b[0]), r(b[1]), r(b[2]), r(b[3])]
    }

    v3_ops!("avx512f,avx512dq");

    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn lo(a: D) -> __m256d {
        _mm512_castpd512_pd256(a)
    }
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn hi(a: D) -> __m256d {
        _mm512_extractf64x4_pd::<1>(a)
    }
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn halves(a: D) -> (__m256d, __m256d) {
        (lo(a), hi(a))
    }
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn halves3(v: V3) -> (V3T<__m256d>, V3T<__m256d>) {
        let ((x0, x1), (y0, y1), (z0, z1)) = (halves(v.x), halves(v.y), halves(v.z));
        (V3T { x: x0, y: y0, z: z0 }, V3T { x: x1, y: y1, z: z1 })
    }

    /// The results of eight lanes as those of their two groups.
    #[inline]
    #[target_feature(enable = "avx512f,avx512dq")]
    unsafe fn split(r: Res) -> (ResT<__m256d>, ResT<__m256d>) {
        let h = |a: D| halves(a);
        let h3 = |v: V3| halves3(v);
        let st = |s: &BondState| {
            let ((n0, n1), (f0, f1), (s0, s1), (m0, m1), (b0, b1)) = (h3(s.n), h(s.fnorm), h3(s.sf), h(s.mt), h3(s.bm));
            (
                BondStateT { n: n0, fnorm: f0, sf: s0, mt: m0, bm: b0 },
                BondStateT { n: n1, fnorm: f1, sf: s1, mt: m1, bm: b1 },
            )
        };
        let lin = |l: &LinOut| {
            let (n, p, a, d, kn, ks, f, s, e, w) = (
                h3(l.n),
                h3(l.point),
                h(l.area),
                h(l.depth),
                h(l.kn),
                h(l.ks),
                h(l.fnorm),
                h3(l.s),
                h(l.energy),
                h(l.word),
            );
            (
                LinOutT {
                    n: n.0,
                    point: p.0,
                    area: a.0,
                    depth: d.0,
                    kn: kn.0,
                    ks: ks.0,
                    fnorm: f.0,
                    s: s.0,
                    energy: e.0,
                    word: w.0,
                },
                LinOutT {
                    n: n.1,
                    point: p.1,
                    area: a.1,
                    depth: d.1,
                    kn: kn.1,
                    ks: ks.1,
                    fnorm: f.1,
                    s: s.1,
                    energy: e.1,
                    word: w.1,
                },
            )
        };
        let (st0, st1) = st(&r.st);
        let (lin0, lin1) = match r.lin.as_ref().map(lin) {
            Some((a, b)) => (Some(a), Some(b)),
            None => (None, None),
        };
        let (active, f, ta, tb, ktr, kra, krb) =
            (h(r.active), h3(r.f), h3(r.torque_a), h3(r.torque_b), h3(r.k_tr), h3(r.k_rot_a), h3(r.k_rot_b));
        let (so, ro, sto, bs, rel, pt, md, te, br) = (
            h(r.slip_out),
            h(r.residual_out),
            h(r.strain_out),
            h(r.bond_strain),
            h(r.released),
            h3(r.point),
            h(r.mode),
            h(r.tension),
            h(r.broke),
        );
        (
            ResT {
                st: st0,
                lin: lin0,
                active: active.0,
                f: f.0,
                torque_a: ta.0,
                torque_b: tb.0,
                k_tr: ktr.0,
                k_rot_a: kra.0,
                k_rot_b: krb.0,
                slip_out: so.0,
                residual_out: ro.0,
                strain_out: sto.0,
                bond_strain: bs.0,
                released: rel.0,
                point: pt.0,
                mode: md.0,
                tension: te.0,
                broke: br.0,
            },
            ResT {
                st: st1,
                lin: lin1,
                active: active.1,
                f: f.1,
                torque_a: ta.1,
                torque_b: tb.1,
                k_tr: ktr.1,
                k_rot_a: kra.1,
                k_rot_b: krb.1,
                slip_out: so.1,
                residual_out: ro.1,
                strain_out: sto.1,
                bond_strain: bs.1,
                released: rel.1,
                point: pt.1,
                mode: md.1,
                tension: te.1,
                broke: br.1,
            },
        )
    }

    /// [`lane_step`] of the groups `g0` and `g1` as eight lanes; their results as two groups'.
    ///
    /// # Safety
    /// AVX-512F/DQ/VL; the groups' lanes index valid bodies of `p`.
    #[inline]
    #[target_feature(enable = "avx2,avx512f,avx512dq,avx512vl")]
    pub(super) unsafe fn step(g0: &mut Group, g1: &mut Group, p: &Pass) -> (ResT<__m256d>, ResT<__m256d>) {
        let g = &mut Pair(g0, g1);
        let r = lane_step!(g, p);
        split(r)
    }
}
