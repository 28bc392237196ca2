//! Contacts: the per-pair record shared by bonded and unbonded pairs, the PFC linear law,
//! and the broad phase.
//!
//! One record per block pair ([`Contact`]) with an `Option<Bond>` slot. While the bond is
//! intact the pair is never intersected geometrically: its point and normal come from the
//! bond's body-frame geometry, and the linear part in parallel (scene default
//! `active_on_bonded_faces: true`, PFC's linearpbond) runs on the face while the bond's own
//! normal deformation compresses it ([`bonded_face_overlap_m`]), with the face's area; with
//! the option off it is held inactive. Once the bond breaks, the pair goes through the same
//! narrow phase as an unbonded pair and the linear law carries compression and friction.

use crate::bond::{Bond, BondKinematics, BondOutcome, BreakMode, RigidMotion};
use crate::geom::{contact_geometry, Posed, Scratch};
use nalgebra::{Isometry3, Point3, Vector3};
use rayon::prelude::*;

/// State of the linear (frictional, no-tension) part of a contact.
///
/// `repr(C)`, the f64 fields first: 15 consecutive f64 and the two flags in the 16th word, which
/// the batched bonded step (`crate::bond::simd`) writes four contacts at a time.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
pub struct LinearState {
    /// Unit normal A → B (for walls: wall → block).
    pub normal: Vector3<f64>,
    /// Contact point (overlap centroid), m.
    pub point: Point3<f64>,
    /// Contact area = overlap volume / penetration depth, m².
    pub area_m2: f64,
    /// Penetration depth, m. On an intact bonded face: the face's compression tracked from the
    /// bond's kinematics ([`bonded_face_overlap_m`]), kept (≤ 0) while the record is inactive.
    pub overlap_m: f64,
    pub kn_n_per_m: f64,
    pub ks_n_per_m: f64,
    /// Normal force N, compression positive, N.
    pub normal_force_n: f64,
    /// Shear force S acting on B, N (in the contact plane).
    pub shear_force_n: Vector3<f64>,
    /// Elastic energy stored in the contact: the accumulated work of its normal and shear
    /// springs (trapezoid rule per step), J. Equals ½(N²/kn + |S|²/ks) when kn, ks are constant.
    pub energy_j: f64,
    pub active: bool,
    pub slipping: bool,
}

impl Default for LinearState {
    fn default() -> Self {
        LinearState {
            active: false,
            normal: Vector3::z(),
            point: Point3::origin(),
            area_m2: 0.0,
            overlap_m: 0.0,
            kn_n_per_m: 0.0,
            ks_n_per_m: 0.0,
            normal_force_n: 0.0,
            shear_force_n: Vector3::zeros(),
            slipping: false,
            energy_j: 0.0,
        }
    }
}

impl LinearState {
    /// Strain energy stored in the contact, J: the accumulated elastic work [`LinearState::energy_j`].
    /// With an area-dependent stiffness (vertex/edge contacts: A grows with the overlap) PFC's
    /// ½(N²/kn + |S|²/ks) is not the work done on the contact; the accumulated work is, so the
    /// energy balance closes (docs/sim.md §4).
    pub fn strain_energy_j(&self) -> f64 {
        if self.active {
            self.energy_j
        } else {
            0.0
        }
    }

    /// PFC's state-function strain energy ½(N²/kn + |S|²/ks), J (for comparison).
    pub fn pfc_strain_energy_j(&self) -> f64 {
        if !self.active || self.kn_n_per_m <= 0.0 {
            return 0.0;
        }
        0.5 * (self.normal_force_n * self.normal_force_n / self.kn_n_per_m
            + if self.ks_n_per_m > 0.0 { self.shear_force_n.norm_squared() / self.ks_n_per_m } else { 0.0 })
    }

    /// Deactivate; returns the elastic energy left in the contact (J), which a geometric
    /// contact law with changing area need not bring back to zero at separation.
    ///
    /// An inactive state is left as it is (no write: every far wall and every bonded face with a
    /// gap calls this each step). Only its `normal`, `point` and, on an intact bonded face,
    /// `overlap_m` (the face's tracked compression, [`bonded_face_overlap_m`]) can differ from
    /// the default there; the next [`linear_update`] rewrites all fields.
    pub fn deactivate(&mut self) -> f64 {
        if !self.active {
            return 0.0;
        }
        let left = self.energy_j;
        *self = LinearState { normal: self.normal, ..LinearState::default() };
        left
    }
}

/// Exact minimal rotation of `v` taking unit `from` to unit `to` (Rodrigues without trig).
#[inline]
pub fn rotate_minimal(v: &Vector3<f64>, from: &Vector3<f64>, to: &Vector3<f64>) -> Vector3<f64> {
    let k = from.cross(to);
    let c = from.dot(to);
    if c <= -1.0 + 1e-12 {
        return -v; // normal flipped: reverse (degenerate, rare)
    }
    v * c + k.cross(v) + k * (k.dot(v) / (1.0 + c))
}

/// Rotate `v` about unit `axis` by `angle` (rad); sin and cos by the bond's short Taylor series
/// for one step's tiny angles (may differ from the library call in the last bit).
#[inline]
fn rotate_about(v: &Vector3<f64>, axis: &Vector3<f64>, angle: f64) -> Vector3<f64> {
    if angle == 0.0 {
        return *v;
    }
    let (s, c) = crate::bond::small_sin_cos(angle);
    v * c + axis.cross(v) * s + axis * (axis.dot(v) * (1.0 - c))
}

/// Linear law, one step (dem-notes §1.2, absolute normal mode): given the new geometry
/// (normal, depth, area-based stiffness), the relative displacement increment Δu at the
/// contact point and the mean spin about the normal, update N and S; returns the slip
/// dissipation of this step, J (≥ 0).
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn linear_update(
    st: &mut LinearState,
    normal: Vector3<f64>,
    point: Point3<f64>,
    depth_m: f64,
    area_m2: f64,
    kn: f64,
    ks: f64,
    friction: f64,
    du: Vector3<f64>,
    spin_rad: f64,
) -> f64 {
    let was_active = st.active;
    let s_rot = if was_active {
        let s = rotate_minimal(&st.shear_force_n, &st.normal, &normal);
        let s = rotate_about(&s, &normal, spin_rad);
        s - normal * normal.dot(&s)
    } else {
        Vector3::zeros()
    };
    let n_force = (kn * depth_m).max(0.0);
    let dus = du - normal * normal.dot(&du);
    let trial = s_rot - dus * ks;
    let limit = friction * n_force;
    let tn = trial.norm();
    let (s_new, slipping) =
        if tn > limit { (if tn > 0.0 { trial * (limit / tn) } else { trial }, true) } else { (trial, false) };
    let mut slip_j = 0.0;
    let mut du_slip = Vector3::zeros();
    if slipping && ks > 0.0 {
        du_slip = dus + (s_new - s_rot) / ks;
        slip_j = (-0.5 * (s_rot + s_new).dot(&du_slip)).max(0.0);
    }
    // elastic work done on the contact by the relative motion of the bodies at the contact point:
    // normal −½(N_old + N)Δu_n (Δu_n > 0 opening) + shear over the elastic part of Δu_s. It is the
    // work the contact forces take from the bodies, so the balance closes whatever the geometry does.
    let energy_j = if was_active {
        st.energy_j
            - 0.5 * (st.normal_force_n + n_force) * normal.dot(&du)
            - 0.5 * (s_rot + s_new).dot(&(dus - du_slip))
    } else {
        0.5 * n_force * depth_m.max(0.0) - 0.5 * s_new.dot(&(dus - du_slip))
    };
    *st = LinearState {
        active: true,
        normal,
        point,
        area_m2,
        overlap_m: depth_m,
        kn_n_per_m: kn,
        ks_n_per_m: ks,
        normal_force_n: n_force,
        shear_force_n: s_new,
        slipping,
        energy_j,
    };
    slip_j
}

/// Normal overlap of an intact bonded face for the linear part in parallel, m (> 0 = compressed):
/// the previous overlap minus this step's relative normal displacement Δu·n, the very increment
/// the bond's normal force takes (N̄ −= K̄n Δu_n), so that the two springs in parallel see one
/// deformation and the overlap starts at zero at bonding.
///
/// Not the geometric gap −(p_B − p_A)·n of the bonded points: the incremental kinematics
/// Δu = v_rel Δt miss the second-order term ½ ω×(ω×(x_A − x_B)) Δt² of a finite rotation, so
/// under rigid rotation the geometric gap drifts away from the bond's own (zero) deformation,
/// linearly in time (1e-9 m over a quarter turn of a 50 µm cluster in 20,000 steps), and a
/// linear part fed the geometric gap pushed against a bond that felt nothing (regression test
/// `linear_part_on_bonded_faces_stays_unloaded_under_rigid_rotation`). While the face is open
/// (overlap ≤ 0) the record is inactive and keeps the overlap for the next step.
#[inline]
pub fn bonded_face_overlap_m(st: &LinearState, normal: &Vector3<f64>, du: &Vector3<f64>) -> f64 {
    st.overlap_m - normal.dot(du)
}

/// A bond broke this step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BreakEvent {
    pub mode: BreakMode,
    pub released_energy_j: f64,
    pub point: Point3<f64>,
}

/// What one contact contributes in one step (scattered serially, in contact order, so the
/// sums are independent of the thread count).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ContactOut {
    pub force_on_b: Vector3<f64>,
    pub torque_on_a: Vector3<f64>,
    pub torque_on_b: Vector3<f64>,
    pub slip_j: f64,
    /// Elastic energy left in a contact that closed this step, J.
    pub residual_j: f64,
    /// Translational stiffness (normal, shear) and rotational stiffness of the contact for the
    /// timestep estimate, N/m and N m/rad.
    pub k_normal: f64,
    pub k_shear: f64,
    pub k_rot: f64,
    /// Narrow phase or bond update was run (a "contact-step").
    pub evaluated: bool,
    pub broke: Option<BreakEvent>,
}

/// One block pair.
#[derive(Debug, Clone, PartialEq)]
pub struct Contact {
    pub a: u32,
    pub b: u32,
    /// Linear-parallel bond, if the pair shares a bonded face (intact or broken).
    pub bond: Option<Bond>,
    pub linear: LinearState,
    pub out: ContactOut,
    /// Index of the axis that last separated the pair (narrow-phase cache).
    pub sep_axis: u32,
    /// The bond broke while the linear part in parallel was held off (option
    /// `active_on_bonded_faces: false`, or the face open): the next narrow-phase evaluation finds the compressed
    /// overlap the bond carried, and the linear contact would start with ½ N d of elastic energy
    /// that no work paid for. That energy is booked (negative) in the contact residual, so the
    /// balance shows the model's switch instead of an unexplained error (docs/sim.md §4).
    pub fresh_break: bool,
}

impl Contact {
    pub fn new(a: u32, b: u32) -> Self {
        Contact {
            a,
            b,
            bond: None,
            linear: LinearState::default(),
            out: ContactOut::default(),
            sep_axis: 0,
            fresh_break: false,
        }
    }

    pub fn has_intact_bond(&self) -> bool {
        self.bond.as_ref().is_some_and(|b| b.is_intact())
    }
}

/// Linear-group parameters for block–block contacts.
#[derive(Debug, Clone, Copy)]
pub struct LinearParams {
    pub modulus_pa: f64,
    pub stiffness_ratio: f64,
    pub friction: f64,
}

/// Body data a contact evaluation reads (borrowed: built twice per evaluated pair, so no copies).
#[derive(Debug, Clone, Copy)]
pub struct BodyView<'a> {
    pub pose: &'a Isometry3<f64>,
    /// Rotation matrix of `pose` (cached per step).
    pub rot: &'a nalgebra::Matrix3<f64>,
    pub velocity: &'a Vector3<f64>,
    pub omega: &'a Vector3<f64>,
    pub enclosing_radius_m: f64,
    pub posed: Posed<'a>,
}

impl BodyView<'_> {
    fn motion(&self) -> RigidMotion {
        RigidMotion {
            centroid: Point3::from(self.pose.translation.vector),
            velocity: *self.velocity,
            angular_velocity: *self.omega,
        }
    }
}

/// Evaluate one contact at the current poses: bond path or narrow phase + linear law.
/// `dt` is the step whose relative motion the mid-step velocities describe.
///
/// `linear_on_bonded_faces`: evaluate the linear part of an intact bonded pair too, at the
/// bond's point and normal, with the bond's normal deformation as overlap
/// ([`bonded_face_overlap_m`]) and the shared face's area, as PFC's `linearpbond` does while
/// the gap is ≤ 0; no narrow phase either way.
pub fn evaluate(
    c: &mut Contact,
    a: &BodyView,
    b: &BodyView,
    lp: &LinearParams,
    linear_on_bonded_faces: bool,
    dt: f64,
    s: &mut Scratch,
) {
    let xa = Point3::from(a.pose.translation.vector);
    let xb = Point3::from(b.pose.translation.vector);
    c.out = ContactOut::default();
    if let Some(bond) = c.bond.as_mut().filter(|b| b.is_intact()) {
        // ---- BONDED PATH: the one place the contact loop calls the bond API (bond.rs) ----
        let g = bond.current_geometry_rm(a.rot, &a.pose.translation.vector, b.rot, &b.pose.translation.vector);
        let kin = BondKinematics::from_motion(&g.point, &g.normal, &a.motion(), &b.motion(), dt);
        let outcome = bond.update(&kin);
        let f = bond.force_on_b();
        let m = bond.moment_on_b();
        let (kn, ks) = bond.translational_stiffness_n_per_m();
        let (kt, kb) = bond.rotational_stiffness_nm_per_rad();
        c.out.force_on_b = f;
        c.out.torque_on_b = (g.point - xb).cross(&f) + m;
        c.out.torque_on_a = -(g.point - xa).cross(&f) - m;
        c.out.k_normal = kn;
        c.out.k_shear = ks;
        c.out.k_rot = kt.max(kb);
        c.out.evaluated = true;
        if let BondOutcome::Broken { mode, released_energy_j } = outcome {
            c.out.broke = Some(BreakEvent { mode, released_energy_j, point: g.point });
            c.fresh_break = !c.linear.active;
        }
        // the face's compression measured like the bond's (incremental), not its geometric gap
        let depth = bonded_face_overlap_m(&c.linear, &g.normal, &kin.displacement_increment_m);
        if linear_on_bonded_faces && depth > 0.0 {
            // linear part in parallel from the bond's geometry (option; no narrow phase)
            let area = bond.face_area_m2();
            let kn = area * lp.modulus_pa / (a.enclosing_radius_m + b.enclosing_radius_m);
            let ks = kn / lp.stiffness_ratio;
            let du = kin.displacement_increment_m;
            c.out.slip_j = linear_update(
                &mut c.linear,
                g.normal,
                g.point,
                depth,
                area,
                kn,
                ks,
                lp.friction,
                du,
                kin.mean_spin_increment_rad,
            );
            let fl = g.normal * c.linear.normal_force_n + c.linear.shear_force_n;
            c.out.force_on_b += fl;
            c.out.torque_on_b += (g.point - xb).cross(&fl);
            c.out.torque_on_a -= (g.point - xa).cross(&fl);
            c.out.k_normal += kn;
            c.out.k_shear += ks;
        } else {
            // linear part in parallel: inactive while the bond is intact or the face is open
            c.out.residual_j = c.linear.deactivate();
            c.linear.normal = g.normal;
            c.linear.point = g.point;
            c.linear.overlap_m = if linear_on_bonded_faces { depth } else { 0.0 };
        }
        return;
    }
    // ---- UNBONDED (or broken-bond) PATH: narrow phase ----
    c.out.evaluated = true;
    let fresh_break = std::mem::take(&mut c.fresh_break);
    let scale = a.enclosing_radius_m.min(b.enclosing_radius_m);
    let reference = nalgebra::center(&xa, &xb);
    // penetration (None when the depth is ≤ 1e-12·scale) and overlap in one call (geom.rs)
    let geometry = contact_geometry(&a.posed, &b.posed, 1e-12 * scale, &mut c.sep_axis, &reference, 1e-9 * scale, s);
    let Some((pen, ov)) = geometry else {
        c.out.residual_j = c.linear.deactivate();
        return;
    };
    if ov.volume <= 0.0 {
        c.out.residual_j = c.linear.deactivate();
        return;
    }
    let area = ov.volume / pen.depth;
    let kn = area * lp.modulus_pa / (a.enclosing_radius_m + b.enclosing_radius_m);
    let ks = kn / lp.stiffness_ratio;
    let p = ov.centroid;
    let va = a.velocity + a.omega.cross(&(p - xa));
    let vb = b.velocity + b.omega.cross(&(p - xb));
    let du = (vb - va) * dt;
    let spin = 0.5 * (a.omega + b.omega).dot(&pen.normal) * dt;
    let was_active = c.linear.active;
    c.out.slip_j = linear_update(&mut c.linear, pen.normal, p, pen.depth, area, kn, ks, lp.friction, du, spin);
    if fresh_break && !was_active {
        // the start-up energy ½ N d of an overlap the bond carried (field docs): model-made
        c.out.residual_j = -0.5 * c.linear.normal_force_n * pen.depth;
    }
    let f = pen.normal * c.linear.normal_force_n + c.linear.shear_force_n;
    c.out.force_on_b = f;
    c.out.torque_on_b = (p - xb).cross(&f);
    c.out.torque_on_a = -(p - xa).cross(&f);
    c.out.k_normal = kn;
    c.out.k_shear = ks;
}

/// Axis-aligned box (`repr(C)`: six consecutive f64, min then max, read as lanes by [`scan_near_avx2`]).
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
pub struct Aabb {
    pub min: Point3<f64>,
    pub max: Point3<f64>,
}

impl Aabb {
    pub fn of(points: &[Point3<f64>]) -> Aabb {
        let mut min = Point3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY);
        let mut max = Point3::new(f64::NEG_INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
        for p in points {
            min = min.inf(p);
            max = max.sup(p);
        }
        Aabb { min, max }
    }
    pub fn inflate(&self, m: f64) -> Aabb {
        let d = Vector3::repeat(m);
        Aabb { min: self.min - d, max: self.max + d }
    }
    pub fn contains(&self, o: &Aabb) -> bool {
        (0..3).all(|k| o.min[k] >= self.min[k] && o.max[k] <= self.max[k])
    }
    pub fn overlaps(&self, o: &Aabb) -> bool {
        (0..3).all(|k| o.min[k] <= self.max[k] && o.max[k] >= self.min[k])
    }
}

/// The contacts of one chunk the contact loop must visit: `live` ones and those whose two
/// bodies' boxes (`tight`) overlap ([`Aabb::overlaps`]); their indices, ascending, go to
/// `todo` (at least `keys.len()` long), and the count is returned. Every other entry is a far
/// dead candidate, most of the list where the broad phase's margin is wide (the bench pack:
/// 17,808 candidates for 960 touching pairs), so this scan is built for AVX2 where the CPU has
/// it: one box as two four-lane loads, two ordered ≤ comparisons, one mask: the same booleans
/// as the scalar test (test `near_scan_avx2_matches_scalar`).
pub fn scan_near(live: &[bool], keys: &[(u32, u32)], tight: &[Aabb], todo: &mut [u16]) -> usize {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked just above).
        return unsafe { scan_near_avx2(live, keys, tight, todo) };
    }
    scan_near_scalar(live, keys, tight, todo)
}

/// [`scan_near`], portable (the reference).
pub fn scan_near_scalar(live: &[bool], keys: &[(u32, u32)], tight: &[Aabb], todo: &mut [u16]) -> usize {
    let mut n = 0;
    for (j, (&l, &(a, b))) in live.iter().zip(keys).enumerate() {
        if l || tight[a as usize].overlaps(&tight[b as usize]) {
            todo[n] = j as u16;
            n += 1;
        }
    }
    n
}

/// [`scan_near`] with AVX2: box `i` as (min.x, min.y, min.z, max.x) and (max.x, max.y, max.z, 0)
/// (the second a masked load, so the last box of the slice is never read past), and b.min ≤
/// a.max, a.min ≤ b.max compared in the first three lanes.
///
/// # Safety
/// The CPU must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub unsafe fn scan_near_avx2(live: &[bool], keys: &[(u32, u32)], tight: &[Aabb], todo: &mut [u16]) -> usize {
    use std::arch::x86_64::*;
    let n_keys = live.len().min(keys.len());
    assert!(todo.len() >= n_keys, "todo too short");
    let nb = tight.len();
    let base = tight.as_ptr() as *const f64;
    let mask = _mm256_set_epi64x(0, -1, -1, -1);
    let mut n = 0;
    let one = |j: usize, n: &mut usize, todo: &mut [u16]| {
        if live[j] {
            // a live contact is visited whatever its boxes (after fracture most of the list)
            // SAFETY: n ≤ j < n_keys ≤ todo.len()
            *todo.get_unchecked_mut(*n) = j as u16;
            *n += 1;
            return;
        }
        let (a, b) = keys[j];
        let (a, b) = (a as usize, b as usize);
        assert!(a < nb && b < nb, "contact key out of range");
        // SAFETY: a, b < tight.len(), and `Aabb` is repr(C), six consecutive f64 (min then
        // max): the plain load reads a box's first four, the masked one only its last three
        let (lo_a, hi_a, lo_b, hi_b) = (
            _mm256_loadu_pd(base.add(6 * a)),
            _mm256_maskload_pd(base.add(6 * a + 3), mask),
            _mm256_loadu_pd(base.add(6 * b)),
            _mm256_maskload_pd(base.add(6 * b + 3), mask),
        );
        let ok = _mm256_and_pd(_mm256_cmp_pd::<_CMP_LE_OQ>(lo_b, hi_a), _mm256_cmp_pd::<_CMP_LE_OQ>(lo_a, hi_b));
        let near = _mm256_movemask_pd(ok) & 7 == 7;
        // written always, kept by advancing the count: no branch on the outcome
        // SAFETY: n ≤ j < n_keys ≤ todo.len()
        *todo.get_unchecked_mut(*n) = j as u16;
        *n += near as usize;
    };
    // eight flags at a time: a run of live contacts (intact bonds, pairs in touch) is listed
    // without a test per contact
    let mut j = 0;
    while j + 8 <= n_keys {
        // SAFETY: j + 8 ≤ live.len(); a bool is one byte, 0 or 1
        let w = (live.as_ptr().add(j) as *const u64).read_unaligned();
        if w == 0x0101_0101_0101_0101 {
            for t in 0..8 {
                // SAFETY: n + t ≤ j + t < n_keys ≤ todo.len()
                *todo.get_unchecked_mut(n + t) = (j + t) as u16;
            }
            n += 8;
        } else {
            for t in j..j + 8 {
                one(t, &mut n, todo);
            }
        }
        j += 8;
    }
    for t in j..n_keys {
        one(t, &mut n, todo);
    }
    n
}

/// Candidate pairs (i < j) whose boxes overlap, by sort-and-sweep along x; parallel over the
/// sweep, output sorted (deterministic whatever the thread count). `skip(i, j)` drops pairs.
///
/// The boxes are copied in sweep order into rows of six coordinates, so the inner loop reads
/// contiguous memory and tests [`Aabb::overlaps`]' six comparisons without branches (`&` of
/// the booleans, the same ordered comparisons, hence the same pairs): in a bonded cube most
/// visits are x-overlaps that miss in y or z (≈ 4.5 visits per reported pair).
#[allow(clippy::neg_cmp_op_on_partial_ord)] // `!(min.x ≤ max.x)`: the sweep's end, NaN included
pub fn candidate_pairs(boxes: &[Aabb], skip: impl Fn(u32, u32) -> bool + Sync) -> Vec<(u32, u32)> {
    let mut order: Vec<u32> = (0..boxes.len() as u32).collect();
    order.sort_unstable_by(|&i, &j| boxes[i as usize].min.x.total_cmp(&boxes[j as usize].min.x).then(i.cmp(&j)));
    // rows[k]: the k-th box in sweep order as (min x, y, z, max x, y, z)
    let rows: Vec<[f64; 6]> = order
        .iter()
        .map(|&i| {
            let b = &boxes[i as usize];
            [b.min.x, b.min.y, b.min.z, b.max.x, b.max.y, b.max.z]
        })
        .collect();
    let mut pairs: Vec<(u32, u32)> = (0..rows.len())
        .into_par_iter()
        .with_min_len(256)
        .fold(Vec::new, |mut out, k| {
            let i = order[k];
            let [ax, ay, az, bx, by, bz] = rows[k];
            for (r, &oj) in rows[k + 1..].iter().zip(&order[k + 1..]) {
                if !(r[0] <= bx) {
                    break; // the sweep's end: boxes[j].min.x > bi.max.x
                }
                // bi.overlaps(&boxes[j]): o.min ≤ self.max and o.max ≥ self.min on each axis
                // (x's first half holds here)
                let hit = (r[3] >= ax) & (r[1] <= by) & (r[4] >= ay) & (r[2] <= bz) & (r[5] >= az);
                if hit {
                    let (x, y) = (i.min(oj), i.max(oj));
                    if !skip(x, y) {
                        out.push((x, y));
                    }
                }
            }
            out
        })
        .reduce(Vec::new, |mut a, mut b| {
            a.append(&mut b);
            a
        });
    sort_pairs(&mut pairs, boxes.len());
    pairs
}

/// Sort distinct pairs (a, b), a < `n`, by (a, b): a counting sort by a (one pass to count,
/// one to place), then each a's short run by b. The sweep reports ≈ 10² pairs per body of a
/// bonded cube (≈ 5·10⁵ in all), where a comparison sort of the whole list cost ≈ 200
/// instructions per pair; the pairs are distinct, so any sort gives the same list.
fn sort_pairs(pairs: &mut Vec<(u32, u32)>, n: usize) {
    if pairs.iter().any(|p| p.0 as usize >= n) {
        pairs.sort_unstable(); // not from a sweep over `n` boxes (never here): the plain sort
        return;
    }
    let mut start = vec![0u32; n + 1];
    for &(a, _) in pairs.iter() {
        start[a as usize + 1] += 1;
    }
    for i in 0..n {
        start[i + 1] += start[i];
    }
    let mut fill = start.clone();
    let mut out = vec![(0u32, 0u32); pairs.len()];
    for &p in pairs.iter() {
        let f = &mut fill[p.0 as usize];
        out[*f as usize] = p;
        *f += 1;
    }
    for w in start.windows(2) {
        out[w[0] as usize..w[1] as usize].sort_unstable_by_key(|p| p.1);
    }
    *pairs = out;
}

/// Merge the new candidate pairs into the contact list, keeping the state of pairs that
/// persist and every bonded pair. Both lists are sorted by (a, b); so is the result.
pub fn merge_contacts(old: Vec<Contact>, pairs: &[(u32, u32)]) -> Vec<Contact> {
    merge_contacts_outside_fragments(old, pairs, &[])
}

/// [`merge_contacts`], dropping the pairs of one fragment (`fragment[a] == fragment[b]`) that
/// carry no bond record; an old unbonded contact of such a pair is kept while it is active.
/// An empty `fragment` drops nothing.
pub fn merge_contacts_outside_fragments(old: Vec<Contact>, pairs: &[(u32, u32)], fragment: &[u32]) -> Vec<Contact> {
    // A manual one-element look-ahead: each contact record (~600 bytes) is moved once, when it
    // is pushed (`Peekable::next_if` moves the record out and back on every test).
    let mut out = Vec::with_capacity(old.len().max(pairs.len()) + 16);
    let mut it = old.into_iter();
    let mut head = it.next();
    let key = |h: &Option<Contact>| h.as_ref().map(|c| (c.a, c.b));
    for &(a, b) in pairs {
        while key(&head).is_some_and(|k| k < (a, b)) {
            let c = head.take().expect("head present");
            if c.bond.is_some() || c.linear.active {
                out.push(c);
            }
            head = it.next();
        }
        let same = key(&head) == Some((a, b));
        let inside = !fragment.is_empty() && fragment[a as usize] == fragment[b as usize];
        if inside {
            // kept only with a bond record (else left to the flush above: kept while active)
            if same && head.as_ref().is_some_and(|c| c.bond.is_some()) {
                out.push(head.take().expect("head present"));
                head = it.next();
            }
            continue;
        }
        if same {
            out.push(head.take().expect("head present"));
            head = it.next();
        } else {
            out.push(Contact::new(a, b));
        }
    }
    out.extend(head.into_iter().chain(it).filter(|c| c.bond.is_some() || c.linear.active));
    out
}

/// After bonds broke: the pieces that split off their fragments, found by searching from the
/// broken bonds' ends only (not the union-find over every intact bond of
/// [`crate::fracture::fragments`]).
///
/// `adj_start`/`adj`: the body → contact adjacency (entries `contact << 1 | side`, side 1 = B),
/// `keys` and `intact` per contact, the broken bonds already not intact; `fragment`: the labels
/// before the breaks (components over the intact bonds before them); `ends`: the broken bonds'
/// pairs. A fragment can only split where a bond broke, so every new component of an old
/// fragment holds an end of one of its broken bonds. One breadth-first search starts from
/// every end, all advanced one block at a time in turn; two that meet are one group (their
/// ends are still connected); a group whose searches are all closed is a whole component. Per
/// fragment the searches stop once one group is left: that one is the rest of the fragment
/// and keeps its label, so the cost is bounded by the pieces that split off (a few blocks at a
/// crack), not by the fragment (the whole grain). Returns each piece's blocks, in the order
/// found (deterministic); none when no fragment split. Test `split_pieces_match_fragments`.
pub fn split_pieces(
    adj_start: &[u32],
    adj: &[u32],
    keys: &[(u32, u32)],
    intact: &[bool],
    fragment: &[u32],
    ends: &[(u32, u32)],
) -> Vec<Vec<u32>> {
    struct Search {
        /// Blocks reached, in order; `list[head..]` is the frontier.
        list: Vec<u32>,
        head: usize,
        /// Index into `classes` (the old fragment).
        class: usize,
    }
    let n = fragment.len();
    let mut owner = vec![u32::MAX; n];
    let mut searches: Vec<Search> = Vec::new();
    // (old label, groups still open in it)
    let mut classes: Vec<(u32, usize)> = Vec::new();
    for &(u, v) in ends {
        let (u, v) = (u as usize, v as usize);
        if u >= n || v >= n || fragment[u] != fragment[v] {
            continue;
        }
        let ci = match classes.iter().position(|c| c.0 == fragment[u]) {
            Some(i) => i,
            None => {
                classes.push((fragment[u], 0));
                classes.len() - 1
            }
        };
        for x in [u, v] {
            if owner[x] == u32::MAX {
                owner[x] = searches.len() as u32;
                searches.push(Search { list: vec![x as u32], head: 0, class: ci });
                classes[ci].1 += 1;
            }
        }
    }
    let m = searches.len();
    // groups of searches that met (union-find), and how many of a group's searches are open
    let mut parent: Vec<u32> = (0..m as u32).collect();
    let mut open_in: Vec<u32> = vec![1; m];
    fn find(p: &mut [u32], mut x: u32) -> u32 {
        while p[x as usize] != x {
            let g = p[p[x as usize] as usize];
            p[x as usize] = g;
            x = g;
        }
        x
    }
    let mut pieces = Vec::new();
    let mut unresolved = classes.iter().filter(|c| c.1 > 1).count();
    while unresolved > 0 {
        for k in 0..m {
            let ci = searches[k].class;
            if classes[ci].1 <= 1 || searches[k].head == searches[k].list.len() {
                continue;
            }
            let x = searches[k].list[searches[k].head] as usize;
            searches[k].head += 1;
            let lo = adj_start[x] as usize;
            let hi = adj_start[x + 1] as usize;
            for &e in &adj[lo..hi] {
                let c = (e >> 1) as usize;
                if !intact[c] {
                    continue;
                }
                let y = if e & 1 == 0 { keys[c].1 } else { keys[c].0 } as usize;
                let o = owner[y];
                if o == u32::MAX {
                    owner[y] = k as u32;
                    searches[k].list.push(y as u32);
                    continue;
                }
                let (g, h) = (find(&mut parent, o), find(&mut parent, k as u32));
                if g != h {
                    // two searches met: their ends are still connected
                    parent[g as usize] = h;
                    open_in[h as usize] += open_in[g as usize];
                    classes[ci].1 -= 1;
                    if classes[ci].1 == 1 {
                        unresolved -= 1;
                        break;
                    }
                }
            }
            if classes[ci].1 <= 1 || searches[k].head < searches[k].list.len() {
                continue;
            }
            // this search is closed; its group too once all of its searches are
            let r = find(&mut parent, k as u32) as usize;
            open_in[r] -= 1;
            if open_in[r] == 0 {
                let mut piece = Vec::new();
                for (j, sj) in searches.iter().enumerate() {
                    if find(&mut parent, j as u32) as usize == r {
                        piece.extend_from_slice(&sj.list);
                    }
                }
                pieces.push(piece);
                classes[ci].1 -= 1;
                if classes[ci].1 == 1 {
                    unresolved -= 1;
                }
            }
        }
    }
    pieces
}

/// Renumber labels 0, 1, 2, … in the order of their first appearance: the numbering of
/// [`crate::fracture::fragments`] (each component by its first block), so two labellings of one
/// partition become the same vector.
pub fn renumber_by_first(labels: &mut [u32]) {
    let top = labels.iter().copied().max().map_or(0, |m| m as usize + 1);
    let mut map = vec![u32::MAX; top];
    let mut next = 0u32;
    for l in labels.iter_mut() {
        let m = &mut map[*l as usize];
        if *m == u32::MAX {
            *m = next;
            next += 1;
        }
        *l = *m;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn minimal_rotation_keeps_length_and_plane() {
        let from = Vector3::z();
        let to = Vector3::new(0.1, 0.2, 1.0).normalize();
        let v = Vector3::new(1.0, 0.5, 0.0);
        let r = rotate_minimal(&v, &from, &to);
        assert!((r.norm() - v.norm()).abs() < 1e-12);
        assert!(r.dot(&to).abs() < 1e-12);
    }

    #[test]
    fn coulomb_limit_and_slip_energy() {
        let mut st = LinearState::default();
        let n = Vector3::z();
        // load normally
        linear_update(&mut st, n, Point3::origin(), 1e-3, 1.0, 1000.0, 500.0, 0.5, Vector3::zeros(), 0.0);
        assert!((st.normal_force_n - 1.0).abs() < 1e-12);
        // shear by 0.5 mm: elastic trial 0.25 N < 0.5 N
        let e = linear_update(&mut st, n, Point3::origin(), 1e-3, 1.0, 1000.0, 500.0, 0.5, Vector3::x() * 5e-4, 0.0);
        assert_eq!(e, 0.0);
        assert!((st.shear_force_n.x + 0.25).abs() < 1e-12);
        // another 1 mm: trial −0.75 N -> capped at −0.5 N; slip = 1 mm − 0.25 N/500 N/m = 0.5 mm
        let e = linear_update(&mut st, n, Point3::origin(), 1e-3, 1.0, 1000.0, 500.0, 0.5, Vector3::x() * 1e-3, 0.0);
        assert!(st.slipping && (st.shear_force_n.x + 0.5).abs() < 1e-12);
        assert!((e - 0.5 * (0.25 + 0.5) * 5e-4).abs() < 1e-15, "{e}");
        // no tension: a negative depth gives zero normal force
        linear_update(&mut st, n, Point3::origin(), -1e-3, 1.0, 1000.0, 500.0, 0.5, Vector3::zeros(), 0.0);
        assert_eq!(st.normal_force_n, 0.0);
        assert!(st.shear_force_n.norm() == 0.0);
    }

    #[test]
    fn pair_sort_matches_comparison_sort() {
        // distinct pairs in a scrambled order, with empty, single and long runs per first body
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        let mut pairs = std::collections::BTreeSet::new();
        for _ in 0..3000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let a = ((x >> 8) % 97) as u32 * !(x >> 40).is_multiple_of(3) as u32;
            pairs.insert((a, a + 1 + ((x >> 20) % 300) as u32));
        }
        let mut got: Vec<(u32, u32)> = pairs.iter().copied().collect();
        got.reverse();
        let len = got.len();
        for k in 0..len / 2 {
            got.swap(k, (k * 7919) % len);
        }
        let mut want = got.clone();
        want.sort_unstable();
        sort_pairs(&mut got, 400);
        assert_eq!(got, want);
    }

    #[test]
    fn sweep_matches_brute_force_and_merge_keeps_state() {
        let boxes: Vec<Aabb> = (0..60)
            .map(|i| {
                let x = ((i * 37) % 17) as f64 * 0.3;
                let y = ((i * 11) % 7) as f64 * 0.4;
                let z = ((i * 5) % 3) as f64 * 0.5;
                Aabb { min: Point3::new(x, y, z), max: Point3::new(x + 0.5, y + 0.5, z + 0.6) }
            })
            .collect();
        let got = candidate_pairs(&boxes, |_, _| false);
        let mut want = vec![];
        for i in 0..60u32 {
            for j in i + 1..60 {
                if boxes[i as usize].overlaps(&boxes[j as usize]) {
                    want.push((i, j));
                }
            }
        }
        assert_eq!(got, want);
        let mut old: Vec<Contact> = want.iter().map(|&(a, b)| Contact::new(a, b)).collect();
        old[3].linear.active = true;
        old[3].linear.normal_force_n = 7.0;
        let kept = (old[3].a, old[3].b);
        let merged = merge_contacts(old, &want[4..]);
        assert_eq!(merged[0].linear.normal_force_n, 7.0);
        assert_eq!((merged[0].a, merged[0].b), kept);
        assert_eq!(merged.len(), want.len() - 3);
    }
}
