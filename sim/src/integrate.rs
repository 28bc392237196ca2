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

/// Whether [`kick_drift_free8`] runs here (AVX-512F/DQ/VL, where the bond kernel's AVX-512
/// builds are allowed; `BBM_KICK_LANES=4` set: four lanes everywhere, for comparisons).
#[inline]
pub fn free8_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        static WIDE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
        crate::bond::simd::evex()
            && *WIDE.get_or_init(|| {
                std::arch::is_x86_feature_detected!("avx512dq") && std::env::var("BBM_KICK_LANES").as_deref() != Ok("4")
            })
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// The public entry of one lane width: `$name` runs `$module::kick_drift` on `$n` bodies after
/// checking `$available`.
macro_rules! kick_drift_entry {
    ($(#[$doc:meta])* $name:ident, $n:literal, $module:ident, $available:ident, $needs:literal) => {
        $(#[$doc])*
        #[inline]
        #[allow(clippy::too_many_arguments)]
        pub fn $name(
            bs: &mut [Body; $n],
            e: &mut [[f64; 5]; $n],
            rm: &mut [Matrix3<f64>; $n],
            dt: f64,
            h: f64,
            alpha: f64,
            g: &Vector3<f64>,
            tests: &LaneTests<$n>,
        ) -> LaneFlags<$n> {
            #[cfg(target_arch = "x86_64")]
            {
                assert!($available(), concat!(stringify!($name), " needs ", $needs));
                // SAFETY: the instruction sets are present (checked above).
                unsafe { $module::kick_drift(bs, e, rm, dt, h, alpha, g, tests) }
            }
            #[cfg(not(target_arch = "x86_64"))]
            {
                let _ = (bs, e, rm, dt, h, alpha, g, tests);
                unreachable!(concat!(stringify!($name), " without ", $needs));
            }
        }
    };
}

kick_drift_entry!(
    /// Four free bodies' kick, damping, drift and free rotation at once, one body per AVX lane:
    /// what the model's per-body integration (`integrate_body`) does for a free body, with the
    /// same IEEE operations in the same order per lane (no fused multiply–add; nalgebra's
    /// quaternion rotation, cross and dot products written out in its order), so each body gets
    /// the bits of the scalar path. Also writes each body's new world angular velocity (`omega`),
    /// the rotation matrix of its new pose (nalgebra's `to_rotation_matrix`, same bits) into `rm`
    /// and its energy terms into `e` (damping, body work, 0, kinetic, half-step contact work).
    /// `h` is the kick's step (half the first), `dt` the drift's. The caller checks
    /// [`free4_available`] and that the four bodies are free.
    kick_drift_free4,
    4,
    avx,
    free4_available,
    "AVX"
);
kick_drift_entry!(
    /// [`kick_drift_free4`] for eight free bodies in AVX-512 registers (the same text, the same
    /// bits per body). The caller checks [`free8_available`].
    kick_drift_free8,
    8,
    avx8,
    avx512_present,
    "AVX-512F/DQ/VL"
);

/// The CPU has what [`kick_drift_free8`] runs on (whatever [`free8_available`]'s switches say:
/// a switch may flip between a caller's check and the call, and both builds are safe here).
#[cfg(target_arch = "x86_64")]
fn avx512_present() -> bool {
    std::arch::is_x86_feature_detected!("avx512f")
        && std::arch::is_x86_feature_detected!("avx512vl")
        && std::arch::is_x86_feature_detected!("avx512dq")
}

/// What [`kick_drift_free4`] also tests at the N new poses, for the integration pass (the
/// tests it would otherwise make body by body with the same arithmetic).
pub struct LaneTests<'a, const N: usize> {
    /// (wall index k < 8, a point of its plane, its unit normal) of each plate among the walls
    /// of the reach masks: lane l gets bit k in `near[l]` unless `n·(x − p) > r` (`Wall::is_far`).
    pub planes: &'a [(u8, Point3<f64>, Vector3<f64>)],
    /// The blocks' bounding radii r, m.
    pub radius_m: [f64; N],
}

/// The results of [`LaneTests`] per lane, and the watchdog's speed test: bit l of `fast` set
/// when body l's new velocity moves it more than 0.2 r in one step (|v|²·Δt·Δt > (0.2 r)²).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LaneFlags<const N: usize> {
    pub near: [u8; N],
    pub fast: u8,
}

/// The arithmetic primitives of one width (`V` lanes, `M` a compare's mask) from its
/// intrinsics: `$add` … `$xor`, `$andnot`, and `$cmp` (a compare taking the predicate as a
/// const parameter).
#[cfg(target_arch = "x86_64")]
macro_rules! lane_prims {
    ($add:ident, $sub:ident, $mul:ident, $div:ident, $set1:ident, $xor:ident, $andnot:ident, $cmp:ident) => {
        #[inline(always)]
        pub(crate) unsafe fn add(a: V, b: V) -> V {
            $add(a, b)
        }
        #[inline(always)]
        pub(crate) unsafe fn sub(a: V, b: V) -> V {
            $sub(a, b)
        }
        #[inline(always)]
        pub(crate) unsafe fn mul(a: V, b: V) -> V {
            $mul(a, b)
        }
        #[inline(always)]
        pub(crate) unsafe fn div(a: V, b: V) -> V {
            $div(a, b)
        }
        #[inline(always)]
        pub(crate) unsafe fn splat(x: f64) -> V {
            $set1(x)
        }
        #[inline(always)]
        pub(crate) unsafe fn neg(a: V) -> V {
            $xor(a, splat(-0.0))
        }
        #[inline(always)]
        pub(crate) unsafe fn abs(a: V) -> V {
            $andnot(splat(-0.0), a)
        }
        #[inline(always)]
        pub(crate) unsafe fn cmp_neq(a: V, b: V) -> M {
            $cmp::<_CMP_NEQ_UQ>(a, b)
        }
        #[inline(always)]
        pub(crate) unsafe fn cmp_lt(a: V, b: V) -> M {
            $cmp::<_CMP_LT_OQ>(a, b)
        }
        #[inline(always)]
        pub(crate) unsafe fn cmp_gt(a: V, b: V) -> M {
            $cmp::<_CMP_GT_OQ>(a, b)
        }
    };
}

/// The lane kernel's text, expanded once per width (module `avx`: four lanes of `__m256d`;
/// `avx8`: eight of `__m512d`), over that module's primitives: `V` (lanes), `M` (a compare's
/// lane mask), `LANES`, `splat`, `add`, `sub`, `mul`, `div`, `neg`, `abs`, `cmp_neq`, `cmp_lt`,
/// `cmp_gt`, `m_andnot`, `movemask`, `blend`, `load`, `store`, `gather`, `put`.
#[cfg(target_arch = "x86_64")]
macro_rules! kick_drift_text {
    () => {
        pub(crate) type V3 = [V; 3];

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
                let s = blend(
                    blend(splat(0.0), splat(-1.0), cmp_lt(v[k], splat(0.0))),
                    splat(1.0),
                    cmp_gt(v[k], splat(0.0)),
                );
                out[k] = sub(f[k], mul(mul(splat(alpha), abs(f[k])), s));
            }
            out
        }

        /// One sub-flow of [`super::free_rotation`] about axis `K` over `h` (see `free_axis`).
        #[inline(always)]
        unsafe fn free_axis<const K: usize>(q: &mut [V; 4], pi: &mut V3, inv_i: &V3, h: f64) {
            let phi = mul(mul(splat(h), pi[K]), inv_i[K]);
            let moving = cmp_neq(phi, splat(0.0));
            if movemask(moving) == 0 {
                return;
            }
            let x = mul(splat(0.5), phi);
            // crate::bond::small_sin_cos: the Taylor terms where |x| < 1e-3, the library elsewhere
            let p2 = mul(x, x);
            let mut sh =
                mul(x, sub(splat(1.0), mul(mul(p2, splat(1.0 / 6.0)), sub(splat(1.0), mul(p2, splat(1.0 / 20.0))))));
            let mut ch = sub(splat(1.0), mul(mul(splat(0.5), p2), sub(splat(1.0), mul(p2, splat(1.0 / 12.0)))));
            let small = cmp_lt(abs(x), splat(1e-3));
            let bm = movemask(m_andnot(small, moving));
            if bm != 0 {
                let (mut xs, mut ss, mut cs) = ([0.0; LANES], [0.0; LANES], [0.0; LANES]);
                store(&mut xs, x);
                store(&mut ss, sh);
                store(&mut cs, ch);
                for l in 0..LANES {
                    if bm & (1 << l) != 0 {
                        (ss[l], cs[l]) = xs[l].sin_cos();
                    }
                }
                sh = load(&ss);
                ch = load(&cs);
            }
            let s = mul(mul(splat(2.0), sh), ch);
            let c = sub(mul(ch, ch), mul(sh, sh));
            let (i, j) = ((K + 1) % 3, (K + 2) % 3);
            let (pi_i, pi_j) = (pi[i], pi[j]);
            // lanes with φ = 0 keep their values untouched (the scalar path returns early)
            let sel = |old: V, new: V| blend(old, new, moving);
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

        #[inline(always)]
        unsafe fn gather3(bs: &[Body; LANES], f: impl Fn(&Body) -> &Vector3<f64>) -> V3 {
            [gather(bs, |b| f(b).x), gather(bs, |b| f(b).y), gather(bs, |b| f(b).z)]
        }

        #[allow(clippy::too_many_arguments)]
        #[inline(always)]
        unsafe fn kick_drift_body(
            bs: &mut [Body; LANES],
            e: &mut [[f64; 5]; LANES],
            rm: &mut [Matrix3<f64>; LANES],
            dt: f64,
            h: f64,
            alpha: f64,
            g: &Vector3<f64>,
            tests: &LaneTests<LANES>,
        ) -> LaneFlags<LANES> {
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
            let inv_m = div(splat(1.0), inertial);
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
                let r = load(&tests.radius_m);
                let mut near = [0u8; LANES];
                for &(k, p, n) in tests.planes {
                    let d = [sub(pos[0], splat(p.x)), sub(pos[1], splat(p.y)), sub(pos[2], splat(p.z))];
                    let far = movemask(cmp_gt(dot3([splat(n.x), splat(n.y), splat(n.z)], d), r));
                    for (l, m) in near.iter_mut().enumerate() {
                        *m |= (((far >> l) & 1) as u8 ^ 1) << k;
                    }
                }
                let lim = mul(splat(0.2), r);
                let dv = mul(mul(dot3(v_new, v_new), splat(dt)), splat(dt));
                let fast = movemask(cmp_gt(dv, mul(lim, lim))) as u8;
                LaneFlags { near, fast }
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
            let ke =
                add(mul(mul(splat(0.5), inertial), dot3(v_new, v_new)), mul(splat(0.5), dot3(cmul3(pi, inv_i), pi)));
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
            // write back: each vector's lanes straight into the bodies' fields
            put(v_new[0], bs, |b| &mut b.velocity.x);
            put(v_new[1], bs, |b| &mut b.velocity.y);
            put(v_new[2], bs, |b| &mut b.velocity.z);
            put(pos[0], bs, |b| &mut b.pose.translation.vector.x);
            put(pos[1], bs, |b| &mut b.pose.translation.vector.y);
            put(pos[2], bs, |b| &mut b.pose.translation.vector.z);
            put(pi[0], bs, |b| &mut b.ang_mom_body.x);
            put(pi[1], bs, |b| &mut b.ang_mom_body.y);
            put(pi[2], bs, |b| &mut b.ang_mom_body.z);
            put(q[0], bs, |b| &mut b.pose.rotation.as_mut_unchecked().coords.x);
            put(q[1], bs, |b| &mut b.pose.rotation.as_mut_unchecked().coords.y);
            put(q[2], bs, |b| &mut b.pose.rotation.as_mut_unchecked().coords.z);
            put(q[3], bs, |b| &mut b.pose.rotation.as_mut_unchecked().coords.w);
            put(w_new[0], bs, |b| &mut b.omega.x);
            put(w_new[1], bs, |b| &mut b.omega.y);
            put(w_new[2], bs, |b| &mut b.omega.z);
            for (k, v) in [e0, e1, splat(0.0), ke, e4].into_iter().enumerate() {
                put(v, e, |x| &mut x[k]);
            }
            for (r, row) in m.iter().enumerate() {
                for (c, &v) in row.iter().enumerate() {
                    put(v, rm, |x| &mut x[(r, c)]);
                }
            }
            flags
        }
    };
}

#[cfg(target_arch = "x86_64")]
pub(crate) mod avx {
    use super::{LaneFlags, LaneTests};
    use crate::model::Body;
    use nalgebra::{Matrix3, Vector3};
    use std::arch::x86_64::*;

    pub(crate) type V = __m256d;
    pub(crate) type M = __m256d;
    const LANES: usize = 4;

    #[inline(always)]
    pub(crate) unsafe fn ld(a: &[f64; 4]) -> V {
        _mm256_loadu_pd(a.as_ptr())
    }
    #[inline(always)]
    pub(crate) unsafe fn st(a: &mut [f64; 4], v: V) {
        _mm256_storeu_pd(a.as_mut_ptr(), v)
    }
    use ld as load;
    use st as store;
    lane_prims!(
        _mm256_add_pd,
        _mm256_sub_pd,
        _mm256_mul_pd,
        _mm256_div_pd,
        _mm256_set1_pd,
        _mm256_xor_pd,
        _mm256_andnot_pd,
        _mm256_cmp_pd
    );
    /// `!a & b`.
    #[inline(always)]
    unsafe fn m_andnot(a: M, b: M) -> M {
        _mm256_andnot_pd(a, b)
    }
    #[inline(always)]
    unsafe fn movemask(m: M) -> i32 {
        _mm256_movemask_pd(m)
    }
    /// `b` where `m`'s lane is set, else `a` (the sign bit of `m`'s lane selects).
    #[inline(always)]
    pub(crate) unsafe fn blend(a: V, b: V, m: M) -> V {
        _mm256_blendv_pd(a, b, m)
    }
    /// Lane l = `f(bs[l])`.
    #[inline(always)]
    unsafe fn gather(bs: &[Body; 4], f: impl Fn(&Body) -> f64) -> V {
        _mm256_set_pd(f(&bs[3]), f(&bs[2]), f(&bs[1]), f(&bs[0]))
    }
    /// Lane l of `v` into `f(&mut d[l])`.
    #[inline(always)]
    unsafe fn put<T>(v: V, d: &mut [T; 4], f: impl Fn(&mut T) -> &mut f64) {
        let lo = _mm256_castpd256_pd128(v);
        let hi = _mm256_extractf128_pd::<1>(v);
        _mm_storel_pd(f(&mut d[0]), lo);
        _mm_storeh_pd(f(&mut d[1]), lo);
        _mm_storel_pd(f(&mut d[2]), hi);
        _mm_storeh_pd(f(&mut d[3]), hi);
    }

    kick_drift_text!();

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
        tests: &LaneTests<4>,
    ) -> LaneFlags<4> {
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
        tests: &LaneTests<4>,
    ) -> LaneFlags<4> {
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
        tests: &LaneTests<4>,
    ) -> LaneFlags<4> {
        kick_drift_body(bs, e, rm, dt, h, alpha, g, tests)
    }
}

/// Eight lanes of `__m512d` (AVX-512F/DQ/VL): the same kernel text as [`avx`].
#[cfg(target_arch = "x86_64")]
mod avx8 {
    use super::{LaneFlags, LaneTests};
    use crate::model::Body;
    use nalgebra::{Matrix3, Vector3};
    use std::arch::x86_64::*;

    type V = __m512d;
    type M = __mmask8;
    const LANES: usize = 8;

    #[inline(always)]
    unsafe fn load(a: &[f64; 8]) -> V {
        _mm512_loadu_pd(a.as_ptr())
    }
    #[inline(always)]
    unsafe fn store(a: &mut [f64; 8], v: V) {
        _mm512_storeu_pd(a.as_mut_ptr(), v)
    }
    lane_prims!(
        _mm512_add_pd,
        _mm512_sub_pd,
        _mm512_mul_pd,
        _mm512_div_pd,
        _mm512_set1_pd,
        _mm512_xor_pd,
        _mm512_andnot_pd,
        _mm512_cmp_pd_mask
    );
    /// `!a & b`.
    #[inline(always)]
    unsafe fn m_andnot(a: M, b: M) -> M {
        !a & b
    }
    #[inline(always)]
    unsafe fn movemask(m: M) -> i32 {
        i32::from(m)
    }
    /// `b` where `m`'s lane is set, else `a`.
    #[inline(always)]
    unsafe fn blend(a: V, b: V, m: M) -> V {
        _mm512_mask_blend_pd(m, a, b)
    }
    /// Lane l = `f(bs[l])`.
    #[inline(always)]
    unsafe fn gather(bs: &[Body; 8], f: impl Fn(&Body) -> f64) -> V {
        _mm512_set_pd(f(&bs[7]), f(&bs[6]), f(&bs[5]), f(&bs[4]), f(&bs[3]), f(&bs[2]), f(&bs[1]), f(&bs[0]))
    }
    /// Lane l of `v` into `f(&mut d[l])`.
    #[inline(always)]
    unsafe fn put<T>(v: V, d: &mut [T; 8], f: impl Fn(&mut T) -> &mut f64) {
        let halves = [_mm512_castpd512_pd256(v), _mm512_extractf64x4_pd::<1>(v)];
        for (hf, v4) in halves.into_iter().enumerate() {
            let lo = _mm256_castpd256_pd128(v4);
            let hi = _mm256_extractf128_pd::<1>(v4);
            _mm_storel_pd(f(&mut d[4 * hf]), lo);
            _mm_storeh_pd(f(&mut d[4 * hf + 1]), lo);
            _mm_storel_pd(f(&mut d[4 * hf + 2]), hi);
            _mm_storeh_pd(f(&mut d[4 * hf + 3]), hi);
        }
    }

    kick_drift_text!();

    #[allow(clippy::too_many_arguments)]
    #[target_feature(enable = "avx,avx2,avx512f,avx512dq,avx512vl")]
    pub(super) unsafe fn kick_drift(
        bs: &mut [Body; 8],
        e: &mut [[f64; 5]; 8],
        rm: &mut [Matrix3<f64>; 8],
        dt: f64,
        h: f64,
        alpha: f64,
        g: &Vector3<f64>,
        tests: &LaneTests<8>,
    ) -> LaneFlags<8> {
        kick_drift_body(bs, e, rm, dt, h, alpha, g, tests)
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
