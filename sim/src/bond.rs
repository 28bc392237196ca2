//! Linear-parallel bond (Potyondy & Cundall 2004) between two blocks of one grain.
//!
//! INTERFACE AGREED BETWEEN sim-core (the contact loop) AND sim-bond (this module's owner).
//! sim-bond fills in the bodies; sim-core calls exactly these items. Conventions follow
//! /work/shared/reference/dem-notes.md §1.1: normal n points from A to B, forces and moments
//! are those acting on B (their negatives act on A), compression positive, SI units.
//!
//! The bond is a disc of radius R̄ = λR* on the shared face (R* = √(A_face/π)), carrying
//! a normal force N̄ (N, compression positive), a shear force S̄ (N, in the contact plane),
//! a twisting moment M̄_t (N m, about n) and a bending moment M̄_b (N m, in the plane).
//! Each step (dem-notes §1.3): the stored shear force and bending moment are carried into the
//! current contact plane (exact minimal rotation n_old → n_new, then the mean spin about n),
//! then the elastic increments are added:
//! N̄ -= K̄n Δu_n, S̄ -= K̄s Δu_s, M̄_t -= K̄t Δθ_t, M̄_b -= K̄b Δθ_b with
//! K̄n = k̄n Ā, K̄s = k̄s Ā (N/m), K̄t = k̄s J̄, K̄b = k̄n Ī (N m/rad), k̄n = Ē/(R1+R2) (Pa/m),
//! k̄s = k̄n/κ̄. Peripheral stresses σ̄ = −N̄/Ā + |M̄_b|R̄/Ī (tension positive) and
//! τ̄ = |S̄|/Ā + |M̄_t|R̄/J̄; the bond breaks in tension when σ̄ > σc, else in shear when
//! τ̄ > τc, and its force and moment vanish for good.
//!
//! The bond's geometry is held in both blocks' body frames ([`Bond::attached`]) so the
//! contact loop never re-intersects an intact bonded face: [`Bond::current_geometry`] gives
//! the world contact point, normal and normal gap from the two bodies' poses.

use nalgebra::{Isometry3, Point3, Vector3};

/// The bonded step four bonds at a time (AVX2), bit-identical to the scalar path.
#[cfg(target_arch = "x86_64")]
pub(crate) mod simd;

/// The intact bonds' hot data in lanes of four, kept by the engine between steps.
pub(crate) mod soa;

/// Whether the lane kernels (the batched bonds, the free-body kick–drift) may take their
/// AVX-512VL builds where the CPU has them (default true; false: the AVX2 / AVX builds, as with
/// `BBM_NO_EVEX=1`). Process-wide; both builds give the same bits, so this is for comparing them
/// (sim/tests/lane_builds.rs) and for timing.
#[doc(hidden)]
pub fn allow_evex_builds(allow: bool) {
    #[cfg(target_arch = "x86_64")]
    simd::ALLOW_EVEX.store(allow, std::sync::atomic::Ordering::Relaxed);
    #[cfg(not(target_arch = "x86_64"))]
    let _ = allow;
}

/// Bond group parameters (paper Table 1 defaults via `Default`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BondParams {
    /// Bond effective modulus Ē, Pa (70e9).
    pub modulus_pa: f64,
    /// Bond normal-to-shear stiffness ratio κ̄ (2).
    pub stiffness_ratio: f64,
    /// Radius multiplier λ (1).
    pub radius_multiplier: f64,
    /// Tensile strength σc, Pa (290e6).
    pub tensile_strength_pa: f64,
    /// Shear strength τc, Pa (290e6).
    pub shear_strength_pa: f64,
}

impl Default for BondParams {
    /// Reference paper, Table 1 (parallel bond group).
    fn default() -> Self {
        Self {
            modulus_pa: 70e9,
            stiffness_ratio: 2.0,
            radius_multiplier: 1.0,
            tensile_strength_pa: 290e6,
            shear_strength_pa: 290e6,
        }
    }
}

impl BondParams {
    /// Checks every parameter is finite and positive.
    pub fn validate(&self) -> Result<(), BondError> {
        let fields = [
            ("bond modulus_pa", self.modulus_pa),
            ("bond stiffness_ratio", self.stiffness_ratio),
            ("bond radius_multiplier", self.radius_multiplier),
            ("bond tensile_strength_pa", self.tensile_strength_pa),
            ("bond shear_strength_pa", self.shear_strength_pa),
        ];
        for (name, value) in fields {
            if !(value.is_finite() && value > 0.0) {
                return Err(BondError::BadParameter { name, value });
            }
        }
        Ok(())
    }
}

/// Errors of bond creation.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BondError {
    #[error("{name} = {value} must be finite and > 0: fix the scene's bond group")]
    BadParameter { name: &'static str, value: f64 },
    #[error("shared face area {area_m2} m^2 must be finite and > 0: the face is degenerate, do not bond it")]
    BadArea { area_m2: f64 },
    #[error("enclosing radii {radius_a_m} m and {radius_b_m} m must be finite and > 0: check the blocks' geometry")]
    BadRadius { radius_a_m: f64, radius_b_m: f64 },
    #[error("bond normal {normal:?} must be a finite non-zero vector and the contact point finite")]
    BadNormal { normal: [f64; 3] },
}

/// How a bond broke.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BreakMode {
    Tension,
    Shear,
}

/// Relative motion of B with respect to A at the bond point over one step, in world frame.
#[derive(Debug, Clone, Copy)]
pub struct BondKinematics {
    /// Current unit normal (A → B) in world frame ([`BondGeometry::normal`] from the poses).
    pub normal: Vector3<f64>,
    /// Relative displacement increment v_rel·Δt at the bond point, m.
    pub displacement_increment_m: Vector3<f64>,
    /// Relative rotation increment (ω_B − ω_A)·Δt, rad.
    pub rotation_increment_rad: Vector3<f64>,
    /// Mean spin about the current normal over the step, ½(ω_A + ω_B)·n Δt, rad: the
    /// "twirl" that carries the stored shear force and bending moment with the pair's
    /// rigid rotation about n (dem-notes §1.1). Zero if unknown.
    pub mean_spin_increment_rad: f64,
}

/// Centroid position and velocities of one rigid body, world frame (for
/// [`BondKinematics::from_motion`]).
#[derive(Debug, Clone, Copy)]
pub struct RigidMotion {
    /// Centroid, m.
    pub centroid: Point3<f64>,
    /// Centroid velocity, m/s.
    pub velocity: Vector3<f64>,
    /// Angular velocity, rad/s.
    pub angular_velocity: Vector3<f64>,
}

impl BondKinematics {
    /// Kinematics at contact point `point` with unit normal `normal` (A → B) over `dt_s`
    /// (dem-notes §1.1): Δu = [(v_B + ω_B×(c−x_B)) − (v_A + ω_A×(c−x_A))]Δt,
    /// Δθ = (ω_B − ω_A)Δt, mean spin ½(ω_A+ω_B)·n Δt.
    #[inline]
    pub fn from_motion(
        point: &Point3<f64>,
        normal: &Vector3<f64>,
        a: &RigidMotion,
        b: &RigidMotion,
        dt_s: f64,
    ) -> Self {
        let va = a.velocity + a.angular_velocity.cross(&(point - a.centroid));
        let vb = b.velocity + b.angular_velocity.cross(&(point - b.centroid));
        Self {
            normal: *normal,
            displacement_increment_m: (vb - va) * dt_s,
            rotation_increment_rad: (b.angular_velocity - a.angular_velocity) * dt_s,
            mean_spin_increment_rad: 0.5 * (a.angular_velocity + b.angular_velocity).dot(normal) * dt_s,
        }
    }
}

/// Result of one bond update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BondOutcome {
    Intact,
    /// The bond broke this step; its force and moment are now zero.
    Broken {
        mode: BreakMode,
        released_energy_j: f64,
    },
}

/// World-frame geometry of a bond from the current poses of its two blocks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BondGeometry {
    /// Contact point: midpoint of the bonded material point's images in A and B, m.
    pub point: Point3<f64>,
    /// Unit normal A → B: normalized mean of the images of the bonded normal in A and B.
    pub normal: Vector3<f64>,
    /// Normal gap (B's image − A's image)·n, m; 0 at bonding, < 0 = overlap.
    pub gap_m: f64,
}

/// One linear-parallel bond. Cheap to update (no allocation, two square roots per step).
///
/// `repr(C)`: the state block (normal, normal force, shear force, twist, bending moment, then
/// the tensile strength) is 12 consecutive f64, which `bond::simd` writes four bonds at a time.
#[derive(Debug, Clone, PartialEq)]
#[repr(C)]
pub struct Bond {
    // Cross-section (fixed at bonding); the fields the step never reads are at the end, so
    // that the step's 37 f64 are one block (fewer cache lines per record).
    face_area_m2: f64,
    /// K̄n = k̄n Ā, N/m.
    k_normal_n_per_m: f64,
    /// K̄s = k̄s Ā, N/m.
    k_shear_n_per_m: f64,
    /// K̄t = k̄s J̄, N m/rad.
    k_twist_nm_per_rad: f64,
    /// K̄b = k̄n Ī, N m/rad.
    k_bend_nm_per_rad: f64,
    shear_strength_pa: f64,
    // Reciprocals for the per-step stress and energy (no division in the step): 1/Ā, R̄/Ī, R̄/J̄,
    // and ½/K̄n, ½/K̄s, ½/K̄t, ½/K̄b.
    inv_area: f64,
    r_over_i: f64,
    r_over_j: f64,
    half_inv_k: [f64; 4],
    // Geometry in body frames (point relative to each centroid; normal A → B).
    point_in_a: Vector3<f64>,
    point_in_b: Vector3<f64>,
    normal_in_a: Vector3<f64>,
    normal_in_b: Vector3<f64>,
    // State (world frame).
    normal: Vector3<f64>,
    normal_force_n: f64,
    shear_force_n: Vector3<f64>,
    twist_moment_nm: f64,
    bending_moment_nm: Vector3<f64>,
    tensile_strength_pa: f64,
    // (cold: read by reports, not by the step)
    radius_m: f64,
    area_m2: f64,
    inertia_m4: f64,
    polar_m4: f64,
    kn_pa_per_m: f64,
    ks_pa_per_m: f64,
    broken: Option<BreakMode>,
}

impl Bond {
    /// A bond on a shared face of area `face_area_m2` at `contact_point_world` with unit
    /// normal `normal_world` (A → B), between blocks whose minimal enclosing spheres have
    /// radii `enclosing_radius_a_m`, `enclosing_radius_b_m`. Inputs are assumed valid
    /// (see [`Bond::try_new`]). The body-frame geometry assumes identity poses until
    /// [`Bond::attached`] is called with the poses at bonding time.
    pub fn new(
        contact_point_world: Point3<f64>,
        normal_world: Vector3<f64>,
        face_area_m2: f64,
        enclosing_radius_a_m: f64,
        enclosing_radius_b_m: f64,
        params: &BondParams,
    ) -> Bond {
        let r_star = (face_area_m2 / std::f64::consts::PI).sqrt();
        let radius_m = params.radius_multiplier * r_star;
        let r2 = radius_m * radius_m;
        let area_m2 = std::f64::consts::PI * r2;
        let inertia_m4 = 0.25 * area_m2 * r2;
        let polar_m4 = 2.0 * inertia_m4;
        let kn = params.modulus_pa / (enclosing_radius_a_m + enclosing_radius_b_m);
        let ks = kn / params.stiffness_ratio;
        let n = normal_world.normalize();
        Bond {
            face_area_m2,
            radius_m,
            area_m2,
            inertia_m4,
            polar_m4,
            kn_pa_per_m: kn,
            ks_pa_per_m: ks,
            k_normal_n_per_m: kn * area_m2,
            k_shear_n_per_m: ks * area_m2,
            k_twist_nm_per_rad: ks * polar_m4,
            k_bend_nm_per_rad: kn * inertia_m4,
            tensile_strength_pa: params.tensile_strength_pa,
            shear_strength_pa: params.shear_strength_pa,
            inv_area: 1.0 / area_m2,
            r_over_i: radius_m / inertia_m4,
            r_over_j: radius_m / polar_m4,
            half_inv_k: [0.5 / (kn * area_m2), 0.5 / (ks * area_m2), 0.5 / (ks * polar_m4), 0.5 / (kn * inertia_m4)],
            point_in_a: contact_point_world.coords,
            point_in_b: contact_point_world.coords,
            normal_in_a: n,
            normal_in_b: n,
            normal: n,
            normal_force_n: 0.0,
            shear_force_n: Vector3::zeros(),
            twist_moment_nm: 0.0,
            bending_moment_nm: Vector3::zeros(),
            broken: None,
        }
    }

    /// [`Bond::new`] with its inputs checked: use this where the face comes from a file,
    /// and report the error as the reason the face was not bonded.
    pub fn try_new(
        contact_point_world: Point3<f64>,
        normal_world: Vector3<f64>,
        face_area_m2: f64,
        enclosing_radius_a_m: f64,
        enclosing_radius_b_m: f64,
        params: &BondParams,
    ) -> Result<Bond, BondError> {
        params.validate()?;
        if !(face_area_m2.is_finite() && face_area_m2 > 0.0) {
            return Err(BondError::BadArea { area_m2: face_area_m2 });
        }
        let radii_ok = |r: f64| r.is_finite() && r > 0.0;
        if !(radii_ok(enclosing_radius_a_m) && radii_ok(enclosing_radius_b_m)) {
            return Err(BondError::BadRadius { radius_a_m: enclosing_radius_a_m, radius_b_m: enclosing_radius_b_m });
        }
        let len = normal_world.norm();
        if !(len.is_finite() && len > 0.0 && contact_point_world.coords.iter().all(|v| v.is_finite())) {
            return Err(BondError::BadNormal { normal: [normal_world.x, normal_world.y, normal_world.z] });
        }
        Ok(Self::new(
            contact_point_world,
            normal_world,
            face_area_m2,
            enclosing_radius_a_m,
            enclosing_radius_b_m,
            params,
        ))
    }

    /// Stores the bond geometry in both blocks' body frames, given their poses (body → world,
    /// translation = centroid) at the moment of bonding.
    pub fn attached(mut self, pose_a: &Isometry3<f64>, pose_b: &Isometry3<f64>) -> Bond {
        let c = Point3::from(self.point_in_a);
        let n = self.normal;
        self.point_in_a = pose_a.inverse_transform_point(&c).coords;
        self.point_in_b = pose_b.inverse_transform_point(&c).coords;
        self.normal_in_a = pose_a.inverse_transform_vector(&n);
        self.normal_in_b = pose_b.inverse_transform_vector(&n);
        self
    }

    /// World contact point, normal and normal gap from the current poses: the midpoint of the
    /// bonded point's images in A and B, the normalized mean of the normal's images.
    #[inline]
    pub fn current_geometry(&self, pose_a: &Isometry3<f64>, pose_b: &Isometry3<f64>) -> BondGeometry {
        self.current_geometry_rm(
            pose_a.rotation.to_rotation_matrix().matrix(),
            &pose_a.translation.vector,
            pose_b.rotation.to_rotation_matrix().matrix(),
            &pose_b.translation.vector,
        )
    }

    /// [`Bond::current_geometry`] from the poses' rotation matrices and translations (the
    /// engine caches the matrices once per body and step).
    #[inline]
    pub fn current_geometry_rm(
        &self,
        rot_a: &nalgebra::Matrix3<f64>,
        x_a: &Vector3<f64>,
        rot_b: &nalgebra::Matrix3<f64>,
        x_b: &Vector3<f64>,
    ) -> BondGeometry {
        let pa = rot_a * self.point_in_a + x_a;
        let pb = rot_b * self.point_in_b + x_b;
        let n = (rot_a * self.normal_in_a + rot_b * self.normal_in_b).normalize();
        BondGeometry { point: Point3::from((pa + pb) * 0.5), normal: n, gap_m: (pb - pa).dot(&n) }
    }

    /// Bonded point in A's body frame (relative to A's centroid), m.
    pub fn contact_point_in_a(&self) -> Point3<f64> {
        Point3::from(self.point_in_a)
    }
    /// Bonded point in B's body frame (relative to B's centroid), m.
    pub fn contact_point_in_b(&self) -> Point3<f64> {
        Point3::from(self.point_in_b)
    }
    /// Bond normal (A → B) in A's body frame.
    pub fn normal_in_a(&self) -> Vector3<f64> {
        self.normal_in_a
    }
    /// Bond normal (A → B) in B's body frame.
    pub fn normal_in_b(&self) -> Vector3<f64> {
        self.normal_in_b
    }

    /// One step: carry shear force and bending moment into the new contact plane, add the
    /// elastic increments, check strength. A broken bond ignores the call.
    #[inline]
    pub fn update(&mut self, kin: &BondKinematics) -> BondOutcome {
        if self.broken.is_some() {
            return BondOutcome::Intact;
        }
        let n = kin.normal;
        // Tilt: exact minimal rotation n_old → n_new (Rodrigues without trigonometry:
        // R v = c v + k×v + k (k·v)/(1+c), k = n_old×n_new, c = n_old·n_new).
        let k = self.normal.cross(&n);
        let c = self.normal.dot(&n);
        if k.norm_squared() > 0.0 && c > -0.5 {
            let inv = 1.0 / (1.0 + c);
            self.shear_force_n =
                self.shear_force_n * c + k.cross(&self.shear_force_n) + k * (k.dot(&self.shear_force_n) * inv);
            self.bending_moment_nm = self.bending_moment_nm * c
                + k.cross(&self.bending_moment_nm)
                + k * (k.dot(&self.bending_moment_nm) * inv);
        }
        // Twirl about the new normal by the mean spin.
        let phi = kin.mean_spin_increment_rad;
        if phi != 0.0 {
            let (s, co) = small_sin_cos(phi);
            self.shear_force_n = self.shear_force_n * co + n.cross(&self.shear_force_n) * s;
            self.bending_moment_nm = self.bending_moment_nm * co + n.cross(&self.bending_moment_nm) * s;
        }
        // Remove any normal component left by rounding or a non-exact normal.
        self.shear_force_n -= n * n.dot(&self.shear_force_n);
        self.bending_moment_nm -= n * n.dot(&self.bending_moment_nm);
        self.normal = n;

        let du = kin.displacement_increment_m;
        let du_n = n.dot(&du);
        let du_s = du - n * du_n;
        let dth = kin.rotation_increment_rad;
        let dth_t = n.dot(&dth);
        let dth_b = dth - n * dth_t;
        self.normal_force_n -= self.k_normal_n_per_m * du_n;
        self.shear_force_n -= du_s * self.k_shear_n_per_m;
        self.twist_moment_nm -= self.k_twist_nm_per_rad * dth_t;
        self.bending_moment_nm -= dth_b * self.k_bend_nm_per_rad;

        let mode = if self.normal_stress_pa() > self.tensile_strength_pa {
            BreakMode::Tension
        } else if self.shear_stress_pa() > self.shear_strength_pa {
            BreakMode::Shear
        } else {
            return BondOutcome::Intact;
        };
        let released_energy_j = self.strain_energy_j();
        self.broken = Some(mode);
        self.normal_force_n = 0.0;
        self.shear_force_n = Vector3::zeros();
        self.twist_moment_nm = 0.0;
        self.bending_moment_nm = Vector3::zeros();
        BondOutcome::Broken { mode, released_energy_j }
    }

    /// Bond force acting on B (N̄ n + S̄), N; its negative acts on A.
    #[inline]
    pub fn force_on_b(&self) -> Vector3<f64> {
        self.normal * self.normal_force_n + self.shear_force_n
    }

    /// Bond moment about the contact point acting on B (M̄_t n + M̄_b), N m; its negative
    /// acts on A. The torque about B's centroid adds (c − x_B) × force_on_b.
    #[inline]
    pub fn moment_on_b(&self) -> Vector3<f64> {
        self.normal * self.twist_moment_nm + self.bending_moment_nm
    }

    /// Bond strain energy ½[N̄²/K̄n + |S̄|²/K̄s + M̄t²/K̄t + |M̄b|²/K̄b], J.
    #[inline]
    pub fn strain_energy_j(&self) -> f64 {
        let h = &self.half_inv_k;
        self.normal_force_n * self.normal_force_n * h[0]
            + self.shear_force_n.norm_squared() * h[1]
            + self.twist_moment_nm * self.twist_moment_nm * h[2]
            + self.bending_moment_nm.norm_squared() * h[3]
    }

    /// Whether the bond still carries load.
    #[inline]
    pub fn is_intact(&self) -> bool {
        self.broken.is_none()
    }

    /// How the bond broke, if it did.
    pub fn break_mode(&self) -> Option<BreakMode> {
        self.broken
    }

    /// Peak normal stress σ̄ = −N̄/Ā + |M̄b|R̄/Ī, Pa, tension positive.
    #[inline]
    pub fn normal_stress_pa(&self) -> f64 {
        -self.normal_force_n * self.inv_area + self.bending_moment_nm.norm() * self.r_over_i
    }

    /// Peak shear stress τ̄ = |S̄|/Ā + |M̄t|R̄/J̄, Pa.
    #[inline]
    pub fn shear_stress_pa(&self) -> f64 {
        self.shear_force_n.norm() * self.inv_area + self.twist_moment_nm.abs() * self.r_over_j
    }

    /// Bond normal force N̄, N, compression positive.
    pub fn normal_force_n(&self) -> f64 {
        self.normal_force_n
    }
    /// Bond shear force S̄ on B, N (world frame, in the contact plane).
    pub fn shear_force_n(&self) -> Vector3<f64> {
        self.shear_force_n
    }
    /// Twisting moment M̄t on B about n, N m.
    pub fn twist_moment_nm(&self) -> f64 {
        self.twist_moment_nm
    }
    /// Bending moment M̄b on B, N m (world frame, in the contact plane).
    pub fn bending_moment_nm(&self) -> Vector3<f64> {
        self.bending_moment_nm
    }
    /// Normal last used by [`Bond::update`] (the bonding normal before the first update).
    pub fn normal(&self) -> Vector3<f64> {
        self.normal
    }
    /// Shared face area the bond was built on, m².
    pub fn face_area_m2(&self) -> f64 {
        self.face_area_m2
    }
    /// Bond radius R̄ = λ√(A_face/π), m.
    pub fn radius_m(&self) -> f64 {
        self.radius_m
    }
    /// Bond cross-section Ā = πR̄², m².
    pub fn area_m2(&self) -> f64 {
        self.area_m2
    }
    /// Bond moment of inertia Ī = πR̄⁴/4, m⁴.
    pub fn inertia_m4(&self) -> f64 {
        self.inertia_m4
    }
    /// Bond polar moment J̄ = πR̄⁴/2, m⁴.
    pub fn polar_m4(&self) -> f64 {
        self.polar_m4
    }
    /// Normal stiffness per unit area k̄n = Ē/(R1+R2), Pa/m.
    pub fn kn_pa_per_m(&self) -> f64 {
        self.kn_pa_per_m
    }
    /// Shear stiffness per unit area k̄s = k̄n/κ̄, Pa/m.
    pub fn ks_pa_per_m(&self) -> f64 {
        self.ks_pa_per_m
    }
    /// Translational stiffnesses (K̄n, K̄s), N/m: for the timestep estimate.
    pub fn translational_stiffness_n_per_m(&self) -> (f64, f64) {
        (self.k_normal_n_per_m, self.k_shear_n_per_m)
    }
    /// Rotational stiffnesses (K̄t, K̄b), N m/rad: for the timestep estimate.
    pub fn rotational_stiffness_nm_per_rad(&self) -> (f64, f64) {
        (self.k_twist_nm_per_rad, self.k_bend_nm_per_rad)
    }
    /// Tensile strength σc, Pa.
    pub fn tensile_strength_pa(&self) -> f64 {
        self.tensile_strength_pa
    }
    /// Shear strength τc, Pa.
    pub fn shear_strength_pa(&self) -> f64 {
        self.shear_strength_pa
    }
}

/// sin and cos, by a Taylor series for the tiny angles of one step (exact to rounding for
/// |φ| < 1e-3), else the library call.
#[inline]
pub(crate) fn small_sin_cos(phi: f64) -> (f64, f64) {
    if phi.abs() < 1e-3 {
        let p2 = phi * phi;
        (phi * (1.0 - p2 * (1.0 / 6.0) * (1.0 - p2 * (1.0 / 20.0))), 1.0 - 0.5 * p2 * (1.0 - p2 * (1.0 / 12.0)))
    } else {
        phi.sin_cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    const R: f64 = 50e-6;
    const FACE: f64 = 1.3e-9;

    fn bond_z() -> Bond {
        Bond::new(Point3::origin(), Vector3::z(), FACE, R, R, &BondParams::default())
    }

    fn kin(du: Vector3<f64>, dth: Vector3<f64>) -> BondKinematics {
        BondKinematics {
            normal: Vector3::z(),
            displacement_increment_m: du,
            rotation_increment_rad: dth,
            mean_spin_increment_rad: 0.0,
        }
    }

    /// Drives the bond with a fixed increment until it breaks; returns (largest load magnitude
    /// seen while intact, load that broke it, mode, released energy).
    fn load_to_break(b: &mut Bond, k: BondKinematics, load: impl Fn(&Bond) -> f64) -> (f64, f64, BreakMode, f64) {
        let mut last = 0.0;
        for _ in 0..100_000 {
            let before = b.clone();
            match b.update(&k) {
                BondOutcome::Intact => last = load(b),
                BondOutcome::Broken { mode, released_energy_j } => {
                    let mut probe = before;
                    probe.tensile_strength_pa = f64::INFINITY;
                    probe.shear_strength_pa = f64::INFINITY;
                    probe.update(&k);
                    return (last, load(&probe), mode, released_energy_j);
                }
            }
        }
        panic!("bond never broke");
    }

    #[test]
    fn cross_section_and_stiffness_follow_table_1() {
        let b = bond_z();
        let r = (FACE / std::f64::consts::PI).sqrt();
        assert!((b.radius_m() - r).abs() < 1e-18);
        assert!((b.area_m2() - FACE).abs() < 1e-22);
        assert!((b.inertia_m4() - std::f64::consts::PI * r.powi(4) / 4.0).abs() < 1e-30);
        assert!((b.polar_m4() - 2.0 * b.inertia_m4()).abs() < 1e-30);
        // k̄n = 70 GPa / 100 µm = 7e14 Pa/m; K̄n = k̄n Ā ≈ 9.1e5 N/m (dem-notes §1.4 estimate 8e5).
        assert!((b.kn_pa_per_m() - 7e14).abs() / 7e14 < 1e-12);
        assert!((b.ks_pa_per_m() - 3.5e14).abs() / 3.5e14 < 1e-12);
        let (kn, ks) = b.translational_stiffness_n_per_m();
        assert!((kn - 7e14 * FACE).abs() / kn < 1e-12 && (ks - kn / 2.0).abs() / ks < 1e-12);
        let half = Bond::new(
            Point3::origin(),
            Vector3::z(),
            FACE,
            R,
            R,
            &BondParams { radius_multiplier: 0.5, ..Default::default() },
        );
        assert!((half.area_m2() - FACE / 4.0).abs() / FACE < 1e-12);
    }

    #[test]
    fn try_new_rejects_degenerate_faces() {
        let p = BondParams::default();
        assert!(matches!(Bond::try_new(Point3::origin(), Vector3::z(), 0.0, R, R, &p), Err(BondError::BadArea { .. })));
        assert!(matches!(
            Bond::try_new(Point3::origin(), Vector3::z(), FACE, -1.0, R, &p),
            Err(BondError::BadRadius { .. })
        ));
        assert!(matches!(
            Bond::try_new(Point3::origin(), Vector3::zeros(), FACE, R, R, &p),
            Err(BondError::BadNormal { .. })
        ));
        let bad = BondParams { tensile_strength_pa: f64::NAN, ..p };
        assert!(matches!(
            Bond::try_new(Point3::origin(), Vector3::z(), FACE, R, R, &bad),
            Err(BondError::BadParameter { .. })
        ));
        assert!(Bond::try_new(Point3::origin(), Vector3::z(), FACE, R, R, &p).is_ok());
    }

    #[test]
    fn compression_is_positive_and_restoring() {
        let mut b = bond_z();
        b.update(&kin(Vector3::new(0.0, 0.0, -1e-9), Vector3::zeros()));
        assert!(b.normal_force_n() > 0.0);
        assert!(b.force_on_b().z > 0.0, "compressed bond pushes B away from A");
        assert!(b.normal_stress_pa() < 0.0);
        let mut t = bond_z();
        t.update(&kin(Vector3::new(0.0, 0.0, 1e-9), Vector3::zeros()));
        assert!(t.force_on_b().z < 0.0, "stretched bond pulls B back");
        let mut s = bond_z();
        s.update(&kin(Vector3::new(1e-9, 0.0, 0.0), Vector3::new(0.0, 0.0, 1e-6)));
        assert!(s.force_on_b().x < 0.0 && s.moment_on_b().z < 0.0);
    }

    #[test]
    fn pulled_apart_breaks_at_tensile_strength_times_area() {
        let mut b = bond_z();
        let target = 290e6 * b.area_m2();
        let (kn, _) = b.translational_stiffness_n_per_m();
        let step = target / kn / 2000.0;
        let (last, breaking, mode, energy) =
            load_to_break(&mut b, kin(Vector3::new(0.0, 0.0, step), Vector3::zeros()), |b| -b.normal_force_n());
        assert_eq!(mode, BreakMode::Tension);
        assert!(last <= target && breaking > target, "{last} {breaking} {target}");
        assert!((last - target).abs() / target < 0.005 && (breaking - target).abs() / target < 0.005);
        assert!((energy - breaking * breaking / (2.0 * kn)).abs() / energy < 1e-9);
        assert!(!b.is_intact() && b.force_on_b() == Vector3::zeros() && b.strain_energy_j() == 0.0);
        // A broken bond stays broken and carries nothing.
        assert_eq!(b.update(&kin(Vector3::new(0.0, 0.0, -step), Vector3::zeros())), BondOutcome::Intact);
        assert_eq!(b.force_on_b(), Vector3::zeros());
    }

    #[test]
    fn compression_never_breaks_in_tension() {
        let mut b = bond_z();
        let (kn, _) = b.translational_stiffness_n_per_m();
        let step = 290e6 * b.area_m2() / kn / 100.0;
        for _ in 0..1000 {
            assert_eq!(b.update(&kin(Vector3::new(0.0, 0.0, -step), Vector3::zeros())), BondOutcome::Intact);
        }
        assert!(b.normal_force_n() > 9.0 * 290e6 * b.area_m2());
    }

    #[test]
    fn sheared_breaks_at_shear_strength_times_area() {
        let mut b = bond_z();
        let target = 290e6 * b.area_m2();
        let (_, ks) = b.translational_stiffness_n_per_m();
        let step = target / ks / 2000.0;
        let dir = Vector3::new(0.6, 0.8, 0.0);
        let (last, breaking, mode, energy) =
            load_to_break(&mut b, kin(dir * step, Vector3::zeros()), |b| b.shear_force_n().norm());
        assert_eq!(mode, BreakMode::Shear);
        assert!((last - target).abs() / target < 0.005 && (breaking - target).abs() / target < 0.005);
        assert!((energy - breaking * breaking / (2.0 * ks)).abs() / energy < 1e-9);
    }

    #[test]
    fn bent_breaks_at_tensile_strength_moment() {
        let mut b = bond_z();
        let target = 290e6 * b.inertia_m4() / b.radius_m();
        let (_, kb) = b.rotational_stiffness_nm_per_rad();
        let step = target / kb / 2000.0;
        let (last, breaking, mode, _) =
            load_to_break(&mut b, kin(Vector3::zeros(), Vector3::new(step, 0.0, 0.0)), |b| {
                b.bending_moment_nm().norm()
            });
        assert_eq!(mode, BreakMode::Tension);
        assert!((last - target).abs() / target < 0.005 && (breaking - target).abs() / target < 0.005);
    }

    #[test]
    fn twisted_breaks_at_shear_strength_moment() {
        let mut b = bond_z();
        let target = 290e6 * b.polar_m4() / b.radius_m();
        let (kt, _) = b.rotational_stiffness_nm_per_rad();
        let step = target / kt / 2000.0;
        let (last, breaking, mode, _) =
            load_to_break(&mut b, kin(Vector3::zeros(), Vector3::new(0.0, 0.0, -step)), |b| b.twist_moment_nm().abs());
        assert_eq!(mode, BreakMode::Shear);
        assert!((last - target).abs() / target < 0.005 && (breaking - target).abs() / target < 0.005);
    }

    #[test]
    fn elastic_load_unload_returns_zero_and_energy_equals_work() {
        let mut b = bond_z();
        let du = Vector3::new(2e-11, -1e-11, 3e-11);
        let dth = Vector3::new(1e-7, 2e-7, -1.5e-7);
        let mut work = 0.0;
        let n = 400;
        let step = |b: &mut Bond, sign: f64| {
            let f0 = b.force_on_b();
            let m0 = b.moment_on_b();
            assert_eq!(b.update(&kin(du * sign, dth * sign)), BondOutcome::Intact);
            // Work done on B against the bond: −∫ F·du (trapezoid, exact for a linear spring).
            -(0.5 * (f0 + b.force_on_b()).dot(&(du * sign)) + 0.5 * (m0 + b.moment_on_b()).dot(&(dth * sign)))
        };
        for _ in 0..n {
            work += step(&mut b, 1.0);
        }
        let e = b.strain_energy_j();
        assert!(e > 0.0 && b.normal_stress_pa() > 0.0);
        assert!((e - work).abs() / e < 1e-9, "energy {e} work {work}");
        for _ in 0..n {
            work += step(&mut b, -1.0);
        }
        let (kn, _) = b.translational_stiffness_n_per_m();
        assert!(b.force_on_b().norm() < 1e-9 * kn * du.norm() * n as f64);
        assert!(b.strain_energy_j() < 1e-12 * e && work.abs() < 1e-9 * e);
    }

    #[test]
    fn shear_force_rotates_with_the_pair() {
        // Shear the bond, then rigidly rotate the normal through 90° in small steps: the shear
        // force keeps its magnitude and stays in the contact plane, following the rotation.
        let mut b = bond_z();
        b.update(&kin(Vector3::new(1e-10, 0.0, 0.0), Vector3::zeros()));
        let s0 = b.shear_force_n();
        let steps = 1000;
        for i in 1..=steps {
            let a = std::f64::consts::FRAC_PI_2 * i as f64 / steps as f64;
            let n = Vector3::new(0.0, a.sin(), a.cos());
            b.update(&BondKinematics {
                normal: n,
                displacement_increment_m: Vector3::zeros(),
                rotation_increment_rad: Vector3::zeros(),
                mean_spin_increment_rad: 0.0,
            });
        }
        let s = b.shear_force_n();
        assert!((s.norm() - s0.norm()).abs() / s0.norm() < 1e-12);
        assert!(s.dot(&b.normal()).abs() < 1e-12 * s.norm());
        assert!((s - s0).norm() < 1e-9 * s0.norm(), "tilt about x keeps an x shear: {s:?}");
        // Twirl: spinning 90° about the normal turns the shear force by 90°.
        let n = b.normal();
        for _ in 0..steps {
            b.update(&BondKinematics {
                normal: n,
                displacement_increment_m: Vector3::zeros(),
                rotation_increment_rad: Vector3::zeros(),
                mean_spin_increment_rad: std::f64::consts::FRAC_PI_2 / steps as f64,
            });
        }
        let t = b.shear_force_n();
        let expect = n.cross(&s0);
        assert!((t - expect).norm() < 1e-9 * s0.norm(), "{t:?} vs {expect:?}");
    }

    #[test]
    fn geometry_follows_the_bodies() {
        let c = Point3::new(1e-4, 2e-4, 3e-4);
        let n = Vector3::new(1.0, 1.0, 0.0).normalize();
        let pa = Isometry3::from_parts(
            Translation3::new(0.5e-4, 1.5e-4, 3e-4),
            UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3),
        );
        let pb = Isometry3::from_parts(
            Translation3::new(1.5e-4, 2.5e-4, 3e-4),
            UnitQuaternion::from_euler_angles(-0.3, 0.1, 0.7),
        );
        let b = Bond::new(c, n, FACE, R, R, &BondParams::default()).attached(&pa, &pb);
        let g = b.current_geometry(&pa, &pb);
        assert!((g.point - c).norm() < 1e-18 && (g.normal - n).norm() < 1e-14 && g.gap_m.abs() < 1e-18);
        // Rigid motion of the pair: the geometry moves with it, the gap stays zero.
        let m = Isometry3::from_parts(
            Translation3::new(1e-5, -2e-5, 3e-5),
            UnitQuaternion::from_euler_angles(0.4, -0.2, 0.9),
        );
        let g2 = b.current_geometry(&(m * pa), &(m * pb));
        assert!((g2.point - m.transform_point(&c)).norm() < 1e-18);
        assert!((g2.normal - m.transform_vector(&n)).norm() < 1e-14 && g2.gap_m.abs() < 1e-18);
        // Moving B along n by 1 nm opens the gap by 1 nm.
        let pb2 = Isometry3::from_parts(Translation3::from(pb.translation.vector + n * 1e-9), pb.rotation);
        let g3 = b.current_geometry(&pa, &pb2);
        assert!((g3.gap_m - 1e-9).abs() < 1e-18);
    }

    #[test]
    fn from_motion_matches_rigid_body_kinematics() {
        let c = Point3::new(0.0, 0.0, 1.0);
        let a = RigidMotion {
            centroid: Point3::origin(),
            velocity: Vector3::new(1.0, 0.0, 0.0),
            angular_velocity: Vector3::new(0.0, 2.0, 0.0),
        };
        let b = RigidMotion {
            centroid: Point3::new(0.0, 0.0, 2.0),
            velocity: Vector3::zeros(),
            angular_velocity: Vector3::new(0.0, 0.0, 4.0),
        };
        let k = BondKinematics::from_motion(&c, &Vector3::z(), &a, &b, 0.5);
        // v_A(c) = (1,0,0) + (0,2,0)×(0,0,1) = (3,0,0); v_B(c) = (0,0,4)×(0,0,-1) = 0.
        assert!((k.displacement_increment_m - Vector3::new(-1.5, 0.0, 0.0)).norm() < 1e-15);
        assert!((k.rotation_increment_rad - Vector3::new(0.0, -1.0, 2.0)).norm() < 1e-15);
        assert!((k.mean_spin_increment_rad - 1.0).abs() < 1e-15);
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(24))]
        /// Any elastic load path with tilting normals, spins, displacements and rotations, run
        /// forward then exactly backward, leaves the bond unloaded: the update is reversible.
        #[test]
        fn elastic_path_run_backward_unloads(
            path in proptest::collection::vec(
                ([-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0], [-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0],
                 [-1.0f64..1.0, -1.0f64..1.0], -1.0f64..1.0),
                1..40,
            )
        ) {
            let mut b = bond_z();
            let (kn, _) = b.translational_stiffness_n_per_m();
            let du_max = 290e6 * b.area_m2() / kn / 200.0; // far inside the elastic range
            let dth_max = 290e6 / (b.kn_pa_per_m() * b.radius_m()) / 200.0;
            let mut normals = vec![Vector3::z()];
            let mut steps = Vec::new();
            for (du, dth, tilt, spin) in &path {
                let prev = *normals.last().unwrap();
                let n = (prev + Vector3::new(tilt[0], tilt[1], 0.0) * 1e-3).normalize();
                normals.push(n);
                steps.push((Vector3::from(*du) * du_max, Vector3::from(*dth) * dth_max, spin * 1e-3));
            }
            for (i, (du, dth, spin)) in steps.iter().enumerate() {
                let k = BondKinematics { normal: normals[i + 1], displacement_increment_m: *du,
                                         rotation_increment_rad: *dth, mean_spin_increment_rad: *spin };
                proptest::prop_assert_eq!(b.update(&k), BondOutcome::Intact);
            }
            let loaded = b.strain_energy_j();
            // Backward: undo each step's increments in its own plane, then undo the plane change.
            for (i, (du, dth, spin)) in steps.iter().enumerate().rev() {
                let undo = BondKinematics { normal: normals[i + 1], displacement_increment_m: -du,
                                            rotation_increment_rad: -dth, mean_spin_increment_rad: 0.0 };
                b.update(&undo);
                let back = BondKinematics { normal: normals[i + 1], displacement_increment_m: Vector3::zeros(),
                                            rotation_increment_rad: Vector3::zeros(), mean_spin_increment_rad: -spin };
                b.update(&back);
                let tilt_back = BondKinematics { normal: normals[i], displacement_increment_m: Vector3::zeros(),
                                                 rotation_increment_rad: Vector3::zeros(), mean_spin_increment_rad: 0.0 };
                b.update(&tilt_back);
            }
            proptest::prop_assert!(b.force_on_b().norm() < 1e-9 * kn * du_max);
            proptest::prop_assert!(b.strain_energy_j() <= 1e-12 * loaded.max(1e-30));
        }
    }
}
