//! Explicit time integration of rigid bodies.
//!
//! Translation: leapfrog / velocity Verlet (PFC "law of motion"): with forces F^t at the
//! positions x^t and mid-step velocities v^{t−½},
//! v^{t+½} = v^{t−½} + Δt (F^t/m_i + g m_g/m_i),  x^{t+1} = x^t + Δt v^{t+½}.
//! (m_i is the inertial mass, which density scaling multiplies; m_g the gravitational mass.)
//!
//! Rotation: the Dullweber–Leimkuhler–McLachlan (1997) symplectic splitting, the scheme that
//! NO_SQUISH (Miller et al. 2002) writes in quaternions. The state is the unit quaternion q
//! (body→world; the body frame is the principal frame) and the body-frame angular momentum π.
//! One step: kick π ← π + Δt Rᵀ(q) τ_world; then the free rotation over Δt split as
//! R1(Δt/2) R2(Δt/2) R3(Δt) R2(Δt/2) R1(Δt/2), where Rk(h) is the exact flow of
//! T_k = π_k²/(2I_k): the body turns about its principal axis k by φ = h π_k/I_k
//! (q ← q ⊗ rot(e_k, φ)) and π turns the other way (π ← rot(e_k, −φ) π). Each sub-flow keeps
//! the world angular momentum R(q)π exactly, so L and |π| are conserved to rounding; the
//! kinetic energy is conserved with a bounded O(Δt²) error and no drift (symplectic).

use crate::model::Body;
use nalgebra::{Matrix3, Point3, Quaternion, UnitQuaternion, Vector3};

/// Rotate (q, π) freely for time `h` about principal axis `K` (exact sub-flow). One half-angle
/// sin/cos (a Taylor series for the tiny angles of a step) gives both the quaternion factor and
/// the full-angle rotation of π (s = 2 sin½φ cos½φ, c = cos²½φ − sin²½φ). The axis is a const
/// parameter so each of the five sub-flows compiles to straight-line code.
#[inline(always)]
fn free_axis<const K: usize>(q: &mut UnitQuaternion<f64>, pi: &mut Vector3<f64>, inv_i: &Vector3<f64>, h: f64) {
    let phi = h * pi[K] * inv_i[K];
    if phi == 0.0 {
        return;
    }
    let (sh, ch) = crate::bond::small_sin_cos(0.5 * phi);
    let (s, c) = (2.0 * sh * ch, ch * ch - sh * sh);
    let (i, j) = ((K + 1) % 3, (K + 2) % 3);
    // π ← rot(e_k, −φ) π : components (i, j) turn by −φ
    let (pi_i, pi_j) = (pi[i], pi[j]);
    pi[i] = c * pi_i + s * pi_j;
    pi[j] = -s * pi_i + c * pi_j;
    // q ← q ⊗ (cos½φ, sin½φ e_k), written out per axis
    let qq = q.as_mut_unchecked();
    let (w, x, y, z) = (qq.w, qq.i, qq.j, qq.k);
    let (nw, nx, ny, nz) = match K {
        0 => (w * ch - x * sh, x * ch + w * sh, y * ch + z * sh, z * ch - y * sh),
        1 => (w * ch - y * sh, x * ch - z * sh, y * ch + w * sh, z * ch + x * sh),
        _ => (w * ch - z * sh, x * ch + y * sh, y * ch - x * sh, z * ch + w * sh),
    };
    *qq = Quaternion::new(nw, nx, ny, nz);
}

/// Free rotation of a rigid body over `dt` (symmetric DLM splitting). `inv_i` holds the
/// inverse principal moments (0 for an infinite moment).
#[inline]
pub fn free_rotation(q: &mut UnitQuaternion<f64>, pi: &mut Vector3<f64>, inv_i: &Vector3<f64>, dt: f64) {
    let h = 0.5 * dt;
    free_axis::<0>(q, pi, inv_i, h);
    free_axis::<1>(q, pi, inv_i, h);
    free_axis::<2>(q, pi, inv_i, dt);
    free_axis::<1>(q, pi, inv_i, h);
    free_axis::<0>(q, pi, inv_i, h);
    q.renormalize_fast();
}

/// Cundall's local (non-viscous) damping applied per world component: F_i ← F_i − α|F_i| sign(v_i).
/// Returns the damped force; `v` is the velocity estimate at the time of the force.
#[inline]
pub fn local_damping(f: Vector3<f64>, v: Vector3<f64>, alpha: f64) -> Vector3<f64> {
    if alpha == 0.0 {
        return f;
    }
    Vector3::from_fn(|i, _| {
        let s = if v[i] > 0.0 {
            1.0
        } else if v[i] < 0.0 {
            -1.0
        } else {
            0.0
        };
        f[i] - alpha * f[i].abs() * s
    })
}

/// Whether [`kick_drift_free4`] runs here (x86-64 with AVX; checked once).
#[inline]
pub fn free4_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Four free bodies' kick, damping, drift and free rotation at once, one body per AVX lane:
/// what the model's per-body integration (`integrate_body`) does for a free body, with the
/// same IEEE operations in the same order per lane (no fused multiply–add; nalgebra's
/// quaternion rotation, cross and dot products written out in its order), so each body gets
/// the bits of the scalar path. Also writes each body's new world angular velocity (`omega`),
/// the rotation matrix of its new pose (nalgebra's `to_rotation_matrix`, same bits) into `rm`
/// and its energy terms into `e` (damping, body work, 0, kinetic, half-step contact work).
/// `h` is the kick's step (half the first), `dt` the drift's. The caller checks
/// [`free4_available`] and that the four bodies are free.
#[inline]
#[allow(clippy::too_many_arguments)]
pub fn kick_drift_free4(
    bs: &mut [Body; 4],
    e: &mut [[f64; 5]; 4],
    rm: &mut [Matrix3<f64>; 4],
    dt: f64,
    h: f64,
    alpha: f64,
    g: &Vector3<f64>,
    tests: &LaneTests,
) -> LaneFlags {
    #[cfg(target_arch = "x86_64")]
    {
        assert!(free4_available(), "kick_drift_free4 needs AVX");
        // SAFETY: AVX is present (checked above).
        unsafe { avx::kick_drift(bs, e, rm, dt, h, alpha, g, tests) }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = (bs, e, rm, dt, h, alpha, g, tests);
        unreachable!("kick_drift_free4 without AVX");
    }
}

/// What [`kick_drift_free4`] also tests at the four new poses, for the integration pass (the
/// tests it would otherwise make body by body with the same arithmetic).
pub struct LaneTests<'a> {
    /// (wall index k < 8, a point of its plane, its unit normal) of each plate among the walls
    /// of the reach masks: lane l gets bit k in `near[l]` unless `n·(x − p) > r` (`Wall::is_far`).
    pub planes: &'a [(u8, Point3<f64>, Vector3<f64>)],
    /// The four blocks' bounding radii r, m.
    pub radius_m: [f64; 4],
}

/// The results of [`LaneTests`] per lane, and the watchdog's speed test: bit l of `fast` set
/// when body l's new velocity moves it more than 0.2 r in one step (|v|²·Δt·Δt > (0.2 r)²).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LaneFlags {
    pub near: [u8; 4],
    pub fast: u8,
}

#[cfg(target_arch = "x86_64")]
pub(crate) mod avx {
    use super::{LaneFlags, LaneTests};
    use crate::model::Body;
    use nalgebra::{Matrix3, Vector3};
    use std::arch::x86_64::*;

    pub(crate) type V = __m256d;
    pub(crate) type V3 = [V; 3];

    #[inline(always)]
    pub(crate) unsafe fn ld(a: &[f64; 4]) -> V {
        _mm256_loadu_pd(a.as_ptr())
    }
    #[inline(always)]
    pub(crate) unsafe fn st(a: &mut [f64; 4], v: V) {
        _mm256_storeu_pd(a.as_mut_ptr(), v)
    }
    #[inline(always)]
    pub(crate) unsafe fn add(a: V, b: V) -> V {
        _mm256_add_pd(a, b)
    }
    #[inline(always)]
    pub(crate) unsafe fn sub(a: V, b: V) -> V {
        _mm256_sub_pd(a, b)
    }
    #[inline(always)]
    pub(crate) unsafe fn mul(a: V, b: V) -> V {
        _mm256_mul_pd(a, b)
    }
    #[inline(always)]
    pub(crate) unsafe fn splat(x: f64) -> V {
        _mm256_set1_pd(x)
    }
    #[inline(always)]
    pub(crate) unsafe fn neg(a: V) -> V {
        _mm256_xor_pd(a, splat(-0.0))
    }
    #[inline(always)]
    pub(crate) unsafe fn add3(a: V3, b: V3) -> V3 {
        [add(a[0], b[0]), add(a[1], b[1]), add(a[2], b[2])]
    }
    #[inline(always)]
    pub(crate) unsafe fn sub3(a: V3, b: V3) -> V3 {
        [sub(a[0], b[0]), sub(a[1], b[1]), sub(a[2], b[2])]
    }
    #[inline(always)]
    pub(crate) unsafe fn scale3(a: V3, k: V) -> V3 {
        [mul(a[0], k), mul(a[1], k), mul(a[2], k)]
    }
    #[inline(always)]
    pub(crate) unsafe fn cmul3(a: V3, b: V3) -> V3 {
        [mul(a[0], b[0]), mul(a[1], b[1]), mul(a[2], b[2])]
    }
    /// nalgebra's `dot` for 3-vectors: (a₀b₀ + a₁b₁) + a₂b₂.
    #[inline(always)]
    pub(crate) unsafe fn dot3(a: V3, b: V3) -> V {
        add(add(mul(a[0], b[0]), mul(a[1], b[1])), mul(a[2], b[2]))
    }
    /// nalgebra's `cross`.
    #[inline(always)]
    pub(crate) unsafe fn cross(a: V3, b: V3) -> V3 {
        [
            sub(mul(a[1], b[2]), mul(a[2], b[1])),
            sub(mul(a[2], b[0]), mul(a[0], b[2])),
            sub(mul(a[0], b[1]), mul(a[1], b[0])),
        ]
    }
    /// nalgebra's `UnitQuaternion * Vector3`: t = 2(u × v); t·w + u × t + v.
    #[inline(always)]
    unsafe fn qrot(u: V3, w: V, v: V3) -> V3 {
        let t = scale3(cross(u, v), splat(2.0));
        let c = cross(u, t);
        add3(add3(scale3(t, w), c), v)
    }
    /// [`super::local_damping`] per lane (α ≠ 0): f − α|f|·sign(v), sign(0) = sign(NaN) = 0.
    #[inline(always)]
    unsafe fn damp(f: V3, v: V3, alpha: f64) -> V3 {
        let mut out = f;
        for k in 0..3 {
            let gt = _mm256_cmp_pd::<_CMP_GT_OQ>(v[k], splat(0.0));
            let lt = _mm256_cmp_pd::<_CMP_LT_OQ>(v[k], splat(0.0));
            let s = _mm256_or_pd(_mm256_and_pd(gt, splat(1.0)), _mm256_and_pd(lt, splat(-1.0)));
            let abs = _mm256_andnot_pd(splat(-0.0), f[k]);
            out[k] = sub(f[k], mul(mul(splat(alpha), abs), s));
        }
        out
    }

    /// One sub-flow of [`super::free_rotation`] about axis `K` over `h` (see `free_axis`).
    #[inline(always)]
    unsafe fn free_axis<const K: usize>(q: &mut [V; 4], pi: &mut V3, inv_i: &V3, h: f64) {
        let phi = mul(mul(splat(h), pi[K]), inv_i[K]);
        let moving = _mm256_cmp_pd::<_CMP_NEQ_UQ>(phi, splat(0.0));
        if _mm256_movemask_pd(moving) == 0 {
            return;
        }
        let x = mul(splat(0.5), phi);
        // crate::bond::small_sin_cos: the Taylor terms where |x| < 1e-3, the library elsewhere
        let p2 = mul(x, x);
        let mut sh =
            mul(x, sub(splat(1.0), mul(mul(p2, splat(1.0 / 6.0)), sub(splat(1.0), mul(p2, splat(1.0 / 20.0))))));
        let mut ch = sub(splat(1.0), mul(mul(splat(0.5), p2), sub(splat(1.0), mul(p2, splat(1.0 / 12.0)))));
        let small = _mm256_cmp_pd::<_CMP_LT_OQ>(_mm256_andnot_pd(splat(-0.0), x), splat(1e-3));
        let big = _mm256_andnot_pd(small, moving);
        let bm = _mm256_movemask_pd(big);
        if bm != 0 {
            let (mut xs, mut ss, mut cs) = ([0.0; 4], [0.0; 4], [0.0; 4]);
            st(&mut xs, x);
            st(&mut ss, sh);
            st(&mut cs, ch);
            for l in 0..4 {
                if bm & (1 << l) != 0 {
                    (ss[l], cs[l]) = xs[l].sin_cos();
                }
            }
            sh = ld(&ss);
            ch = ld(&cs);
        }
        let s = mul(mul(splat(2.0), sh), ch);
        let c = sub(mul(ch, ch), mul(sh, sh));
        let (i, j) = ((K + 1) % 3, (K + 2) % 3);
        let (pi_i, pi_j) = (pi[i], pi[j]);
        // lanes with φ = 0 keep their values untouched (the scalar path returns early)
        let sel = |old: V, new: V| _mm256_blendv_pd(old, new, moving);
        pi[i] = sel(pi_i, add(mul(c, pi_i), mul(s, pi_j)));
        pi[j] = sel(pi_j, add(mul(neg(s), pi_i), mul(c, pi_j)));
        let [qx, qy, qz, qw] = *q;
        let (nw, nx, ny, nz) = match K {
            0 => (
                sub(mul(qw, ch), mul(qx, sh)),
                add(mul(qx, ch), mul(qw, sh)),
                add(mul(qy, ch), mul(qz, sh)),
                sub(mul(qz, ch), mul(qy, sh)),
            ),
            1 => (
                sub(mul(qw, ch), mul(qy, sh)),
                sub(mul(qx, ch), mul(qz, sh)),
                add(mul(qy, ch), mul(qw, sh)),
                add(mul(qz, ch), mul(qx, sh)),
            ),
            _ => (
                sub(mul(qw, ch), mul(qz, sh)),
                add(mul(qx, ch), mul(qy, sh)),
                sub(mul(qy, ch), mul(qx, sh)),
                add(mul(qz, ch), mul(qw, sh)),
            ),
        };
        *q = [sel(qx, nx), sel(qy, ny), sel(qz, nz), sel(qw, nw)];
    }

    /// Lane l = `f(bs[l])`.
    #[inline(always)]
    unsafe fn gather(bs: &[Body; 4], f: impl Fn(&Body) -> f64) -> V {
        _mm256_set_pd(f(&bs[3]), f(&bs[2]), f(&bs[1]), f(&bs[0]))
    }
    #[inline(always)]
    unsafe fn gather3(bs: &[Body; 4], f: impl Fn(&Body) -> &Vector3<f64>) -> V3 {
        [gather(bs, |b| f(b).x), gather(bs, |b| f(b).y), gather(bs, |b| f(b).z)]
    }

    /// The lane kernel built for AVX (16 `ymm` registers) and, where the CPU has it, for
    /// AVX-512VL (the same 256-bit operations with 32 registers: fewer spills; the same source,
    /// hence the same bits). `BBM_NO_EVEX` set: the AVX build everywhere (for comparisons).
    #[allow(clippy::too_many_arguments)]
    pub(super) unsafe fn kick_drift(
        bs: &mut [Body; 4],
        e: &mut [[f64; 5]; 4],
        rm: &mut [Matrix3<f64>; 4],
        dt: f64,
        h: f64,
        alpha: f64,
        g: &Vector3<f64>,
        tests: &LaneTests,
    ) -> LaneFlags {
        if crate::bond::simd::evex() {
            kick_drift_evex(bs, e, rm, dt, h, alpha, g, tests)
        } else {
            kick_drift_avx(bs, e, rm, dt, h, alpha, g, tests)
        }
    }

    #[allow(clippy::too_many_arguments)]
    #[target_feature(enable = "avx")]
    unsafe fn kick_drift_avx(
        bs: &mut [Body; 4],
        e: &mut [[f64; 5]; 4],
        rm: &mut [Matrix3<f64>; 4],
        dt: f64,
        h: f64,
        alpha: f64,
        g: &Vector3<f64>,
        tests: &LaneTests,
    ) -> LaneFlags {
        kick_drift_body(bs, e, rm, dt, h, alpha, g, tests)
    }

    #[allow(clippy::too_many_arguments)]
    #[target_feature(enable = "avx,avx2,avx512f,avx512vl")]
    unsafe fn kick_drift_evex(
        bs: &mut [Body; 4],
        e: &mut [[f64; 5]; 4],
        rm: &mut [Matrix3<f64>; 4],
        dt: f64,
        h: f64,
        alpha: f64,
        g: &Vector3<f64>,
        tests: &LaneTests,
    ) -> LaneFlags {
        kick_drift_body(bs, e, rm, dt, h, alpha, g, tests)
    }

    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    unsafe fn kick_drift_body(
        bs: &mut [Body; 4],
        e: &mut [[f64; 5]; 4],
        rm: &mut [Matrix3<f64>; 4],
        dt: f64,
        h: f64,
        alpha: f64,
        g: &Vector3<f64>,
        tests: &LaneTests,
    ) -> LaneFlags {
        let force = gather3(bs, |b| &b.force);
        let torque = gather3(bs, |b| &b.torque);
        let mass = gather(bs, |b| b.mass_kg);
        let inertial = gather(bs, |b| b.inertial_mass_kg);
        let inv_i = gather3(bs, |b| &b.inv_inertia);
        let vel = gather3(bs, |b| &b.velocity);
        let x0 = gather3(bs, |b| &b.pose.translation.vector);
        let mut q = [
            gather(bs, |b| b.pose.rotation.coords.x),
            gather(bs, |b| b.pose.rotation.coords.y),
            gather(bs, |b| b.pose.rotation.coords.z),
            gather(bs, |b| b.pose.rotation.coords.w),
        ];
        let omega = gather3(bs, |b| &b.omega);
        let pi = gather3(bs, |b| &b.ang_mom_body);
        // translation
        let fg = [mul(splat(g.x), mass), mul(splat(g.y), mass), mul(splat(g.z), mass)];
        let f = add3(force, fg);
        let inv_m = _mm256_div_pd(splat(1.0), inertial);
        let v_est = add3(vel, scale3(f, mul(splat(0.5 * h), inv_m)));
        let fd = if alpha == 0.0 { f } else { damp(f, v_est, alpha) };
        let v_new = add3(vel, scale3(fd, mul(splat(h), inv_m)));
        let v_mid = scale3(add3(vel, v_new), splat(0.5));
        let hv = splat(h);
        let mut e0 = mul(neg(dot3(sub3(fd, f), v_mid)), hv);
        let e1 = mul(dot3(fg, v_mid), hv);
        let pos = add3(x0, scale3(v_new, splat(dt)));
        // the integration pass's tests at the new pose (see `LaneTests`, `LaneFlags`)
        let flags = {
            let r = _mm256_loadu_pd(tests.radius_m.as_ptr());
            // lane l's mask in byte l: the four "not far" bits of a plane spread to bit 8l by a
            // multiply (bit l lands at l + 7j for j = 0..3, distinct positions, no carries)
            let mut near = 0u32;
            for &(k, p, n) in tests.planes {
                let d = [sub(pos[0], splat(p.x)), sub(pos[1], splat(p.y)), sub(pos[2], splat(p.z))];
                let far =
                    _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_GT_OQ>(dot3([splat(n.x), splat(n.y), splat(n.z)], d), r));
                let close = (!far as u32) & 0xf;
                near |= ((close * 0x0020_4081) & 0x0101_0101) << k;
            }
            let lim = mul(splat(0.2), r);
            let dv = mul(mul(dot3(v_new, v_new), splat(dt)), splat(dt));
            let fast = _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_GT_OQ>(dv, mul(lim, lim))) as u8;
            LaneFlags { near: near.to_le_bytes(), fast }
        };
        // rotation
        let u = [q[0], q[1], q[2]];
        let td = if alpha == 0.0 { torque } else { damp(torque, omega, alpha) };
        // rot.inverse() * td: the conjugate's vector part is −u
        let pi_new = add3(pi, scale3(qrot([neg(u[0]), neg(u[1]), neg(u[2])], q[3], td), hv));
        let w_mid = scale3(qrot(u, q[3], cmul3(add3(pi, pi_new), inv_i)), splat(0.5));
        e0 = sub(e0, mul(dot3(sub3(td, torque), w_mid), hv));
        let mut pi = pi_new;
        let hh = 0.5 * dt;
        free_axis::<0>(&mut q, &mut pi, &inv_i, hh);
        free_axis::<1>(&mut q, &mut pi, &inv_i, hh);
        free_axis::<2>(&mut q, &mut pi, &inv_i, dt);
        free_axis::<1>(&mut q, &mut pi, &inv_i, hh);
        free_axis::<0>(&mut q, &mut pi, &inv_i, hh);
        // renormalize_fast: |q|² as nalgebra's 4-dot ((i² + k²) + (j² + w²)), q·½(3 − |q|²)
        let sq = add(add(mul(q[0], q[0]), mul(q[2], q[2])), add(mul(q[1], q[1]), mul(q[3], q[3])));
        let k = mul(splat(0.5), sub(splat(3.0), sq));
        for c in q.iter_mut() {
            *c = mul(*c, k);
        }
        let w_new = qrot([q[0], q[1], q[2]], q[3], cmul3(pi, inv_i));
        let e4 = mul(mul(splat(-0.5), add(dot3(force, v_new), dot3(torque, w_new))), splat(dt));
        // Body::kinetic_energy_j: ½m|v|² + ½ (π∘I⁻¹)·π
        let ke = add(mul(mul(splat(0.5), inertial), dot3(v_new, v_new)), mul(splat(0.5), dot3(cmul3(pi, inv_i), pi)));
        // UnitQuaternion::to_rotation_matrix of the new pose
        let [i, j, kk, w] = q;
        let two = splat(2.0);
        let (ww, ii, jj, k2) = (mul(w, w), mul(i, i), mul(j, j), mul(kk, kk));
        let (ij, wk, wj) = (mul(mul(i, j), two), mul(mul(w, kk), two), mul(mul(w, j), two));
        let (ik, jk, wi) = (mul(mul(i, kk), two), mul(mul(j, kk), two), mul(mul(w, i), two));
        let m = [
            [sub(sub(add(ww, ii), jj), k2), sub(ij, wk), add(wj, ik)],
            [add(wk, ij), sub(add(sub(ww, ii), jj), k2), sub(jk, wi)],
            [sub(ik, wj), add(wi, jk), add(sub(sub(ww, ii), jj), k2)],
        ];
        // write back: each vector's four lanes straight into the four bodies' fields
        let [b0, b1, b2, b3] = bs.each_mut();
        macro_rules! put4 {
            ($v:expr, $($f:tt)+) => {
                put($v, [&mut b0.$($f)+, &mut b1.$($f)+, &mut b2.$($f)+, &mut b3.$($f)+])
            };
        }
        put4!(v_new[0], velocity.x);
        put4!(v_new[1], velocity.y);
        put4!(v_new[2], velocity.z);
        put4!(pos[0], pose.translation.vector.x);
        put4!(pos[1], pose.translation.vector.y);
        put4!(pos[2], pose.translation.vector.z);
        put4!(pi[0], ang_mom_body.x);
        put4!(pi[1], ang_mom_body.y);
        put4!(pi[2], ang_mom_body.z);
        put4!(q[0], pose.rotation.as_mut_unchecked().coords.x);
        put4!(q[1], pose.rotation.as_mut_unchecked().coords.y);
        put4!(q[2], pose.rotation.as_mut_unchecked().coords.z);
        put4!(q[3], pose.rotation.as_mut_unchecked().coords.w);
        put4!(w_new[0], omega.x);
        put4!(w_new[1], omega.y);
        put4!(w_new[2], omega.z);
        let [e0_, e1_, e2_, e3_] = e.each_mut();
        for (k, v) in [e0, e1, splat(0.0), ke, e4].into_iter().enumerate() {
            put(v, [&mut e0_[k], &mut e1_[k], &mut e2_[k], &mut e3_[k]]);
        }
        let [r0, r1, r2, r3] = rm.each_mut();
        for (r, row) in m.iter().enumerate() {
            for (c, &v) in row.iter().enumerate() {
                put(v, [&mut r0[(r, c)], &mut r1[(r, c)], &mut r2[(r, c)], &mut r3[(r, c)]]);
            }
        }
        flags
    }

    /// Lane l of `v` into `d[l]`.
    #[inline(always)]
    unsafe fn put(v: V, d: [&mut f64; 4]) {
        let lo = _mm256_castpd256_pd128(v);
        let hi = _mm256_extractf128_pd::<1>(v);
        let [a, b, c, e] = d;
        _mm_storel_pd(a, lo);
        _mm_storeh_pd(b, lo);
        _mm_storel_pd(c, hi);
        _mm_storeh_pd(e, hi);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn energy(pi: &Vector3<f64>, inv_i: &Vector3<f64>) -> f64 {
        0.5 * (pi[0] * pi[0] * inv_i[0] + pi[1] * pi[1] * inv_i[1] + pi[2] * pi[2] * inv_i[2])
    }

    #[test]
    fn free_asymmetric_body_conserves_l_and_energy() {
        let inertia = Vector3::new(1.0, 2.0, 3.0);
        let inv_i = inertia.map(|x| 1.0 / x);
        let mut q = UnitQuaternion::from_euler_angles(0.3, -0.2, 1.0);
        let omega = Vector3::new(0.5, 0.01, 2.0);
        let mut pi = inertia.component_mul(&omega);
        let l0 = q * pi;
        let e0 = energy(&pi, &inv_i);
        let dt = 1e-3;
        let mut max_de: f64 = 0.0;
        for _ in 0..100_000 {
            free_rotation(&mut q, &mut pi, &inv_i, dt);
            max_de = max_de.max((energy(&pi, &inv_i) - e0).abs() / e0);
        }
        let l1 = q * pi;
        assert!((l1 - l0).norm() / l0.norm() < 1e-10, "L drift {}", (l1 - l0).norm() / l0.norm());
        assert!(max_de < 1e-6, "energy error {max_de}");
    }

    #[test]
    fn intermediate_axis_is_unstable_and_others_are_not() {
        let inertia = Vector3::new(1.0, 2.0, 3.0);
        let inv_i = inertia.map(|x| 1.0 / x);
        let run = |k: usize| {
            let mut omega = Vector3::repeat(1e-4);
            omega[k] = 3.0;
            let mut pi = inertia.component_mul(&omega);
            let mut q = UnitQuaternion::identity();
            let mut max_off: f64 = 0.0;
            for _ in 0..20_000 {
                free_rotation(&mut q, &mut pi, &inv_i, 1e-3);
                let w = pi.component_mul(&inv_i);
                max_off = max_off.max(w[k].abs().recip() * (w.norm_squared() - w[k] * w[k]).sqrt());
            }
            max_off
        };
        assert!(run(0) < 1e-2);
        assert!(run(2) < 1e-2);
        // about the intermediate axis the spin flips: the off-axis rate grows to order 1
        assert!(run(1) > 0.5, "{}", run(1));
    }

    #[test]
    fn local_damping_opposes_motion() {
        let f = local_damping(Vector3::new(1.0, -2.0, 3.0), Vector3::new(1.0, 1.0, 0.0), 0.7);
        assert!((f - Vector3::new(0.3, -2.0 - 1.4, 3.0)).norm() < 1e-12);
    }
}
