//! The simulation state and one explicit cycle (dem-notes §1.10):
//! forces at x^t (contacts, bonds, walls; scattered serially in a fixed order) → timestep →
//! local damping, kick and drift of every body (translation leapfrog, rotation DLM splitting)
//! → walls advance → pose caches and broad phase → stability watchdog.
//!
//! Determinism: every contact is evaluated independently in parallel and every sum is taken
//! serially in contact/body order, so the history is bit-identical whatever the thread count.

use crate::body::Shape;
use crate::bond::{BondParams, BreakMode};
use crate::contact::{
    candidate_pairs, evaluate, merge_contacts_outside_fragments, Aabb, BodyView, Contact, LinearParams, LinearState,
};
use crate::error::SimError;
use crate::geom::{with_scratch, PosedBuf};
use crate::integrate::{free_rotation, local_damping};
use crate::wall::{evaluate_wall, Wall, WallBody, WallOut, WallRole};
use nalgebra::{Isometry3, Matrix3, Point3, Translation3, UnitQuaternion, Vector3};
use rayon::prelude::*;

/// Per body, the indices of the pairs it is in (CSR: `start[i]..start[i + 1]` of the second
/// vector), ascending: the last sweep's pairs visited from a few bodies
/// ([`Model::add_split_pairs`]).
fn pair_adjacency(n: usize, pairs: &[(u32, u32)]) -> (Vec<u32>, Vec<u32>) {
    let mut start = vec![0u32; n + 1];
    for &(a, b) in pairs {
        start[a as usize + 1] += 1;
        start[b as usize + 1] += 1;
    }
    for i in 0..n {
        start[i + 1] += start[i];
    }
    let mut fill = start.clone();
    let mut adj = vec![0u32; 2 * pairs.len()];
    for (k, &(a, b)) in pairs.iter().enumerate() {
        adj[fill[a as usize] as usize] = k as u32;
        fill[a as usize] += 1;
        adj[fill[b as usize] as usize] = k as u32;
        fill[b as usize] += 1;
    }
    (start, adj)
}

/// Contacts per evaluation chunk: the unit of parallel work and of the order-fixed energy sums.
const CHUNK: usize = 512;

/// How many bodies ahead the per-body gather asks for its contacts' scatter records.
#[cfg(target_arch = "x86_64")]
const GATHER_PREFETCH: usize = 2;

/// What one contact hands to its bodies in a step (compact, for the per-body gather).
#[derive(Debug, Clone, Copy, Default)]
struct Scatter {
    force_on_b: Vector3<f64>,
    torque_on_a: Vector3<f64>,
    torque_on_b: Vector3<f64>,
    /// Translational stiffness per world axis (same for both bodies), N/m.
    k_tr: Vector3<f64>,
    /// Rotational stiffness per world axis on A and on B, N m/rad.
    k_rot_a: Vector3<f64>,
    k_rot_b: Vector3<f64>,
}

/// Per-chunk sums, in contact order.
#[derive(Default)]
struct ChunkSums {
    strain: f64,
    bond_strain: f64,
    slip: f64,
    residual: f64,
    evaluated: u64,
    /// Contacts with a nonzero status this step (something to gather), in contact order.
    hits: Vec<u32>,
    /// Contacts whose bond broke this step, and the event.
    broke: Vec<(u32, crate::contact::BreakEvent)>,
    /// The bond kernel added the chunk's scatter values into the bodies' sums itself
    /// (`simd::Fused::body_sums`, one thread): no records to add.
    summed: bool,
}

/// The bonded path of the contact loop for an intact bond (no narrow phase, no linear part):
/// geometry from the cached rotation matrices, the bond update, and the scatter record built
/// directly (only `out.force_on_b` of the contact record is written, for the unbalanced-force
/// ratio). Adds the bond's energy (and a closing linear part's residual) to `sums`.
#[allow(clippy::too_many_arguments)]
#[inline]
fn bond_step(
    c: &mut Contact,
    a: usize,
    b: usize,
    bodies: &[Body],
    rotm: &[Matrix3<f64>],
    shapes: &[Shape],
    dt: f64,
    lob: Option<&LinearParams>,
    sums: &mut ChunkSums,
    index: usize,
) -> Scatter {
    use crate::bond::{BondKinematics, BondOutcome, RigidMotion};
    if lob.is_none() && c.linear.active {
        sums.residual += c.linear.deactivate();
    }
    let bond = c.bond.as_mut().expect("bonded path");
    let (ba, bb) = (&bodies[a], &bodies[b]);
    let (xa, xb) = (ba.pose.translation.vector, bb.pose.translation.vector);
    let g = bond.current_geometry_rm(&rotm[a], &xa, &rotm[b], &xb);
    let ma = RigidMotion { centroid: Point3::from(xa), velocity: ba.velocity, angular_velocity: ba.omega };
    let mb = RigidMotion { centroid: Point3::from(xb), velocity: bb.velocity, angular_velocity: bb.omega };
    let kin = BondKinematics::from_motion(&g.point, &g.normal, &ma, &mb, dt);
    let outcome = bond.update(&kin);
    if let Some(lp) = lob {
        return bond_step_linear(c, a, b, &g, &kin, outcome, bodies, shapes, lp, sums, index);
    }
    if let BondOutcome::Broken { mode, released_energy_j } = outcome {
        sums.broke.push((index as u32, crate::contact::BreakEvent { mode, released_energy_j, point: g.point }));
        c.fresh_break = true;
        c.out = Default::default();
        return Scatter::default();
    }
    sums.bond_strain += bond.strain_energy_j();
    let f = bond.force_on_b();
    let m = bond.moment_on_b();
    let (kn, ks) = bond.translational_stiffness_n_per_m();
    let (kt, kb) = bond.rotational_stiffness_nm_per_rad();
    c.out.force_on_b = f;
    let ra = g.point.coords - xa;
    let rb = g.point.coords - xb;
    let kmax = kn.max(ks);
    let krot = Vector3::repeat(kt.max(kb));
    Scatter {
        force_on_b: f,
        torque_on_a: -ra.cross(&f) - m,
        torque_on_b: rb.cross(&f) + m,
        k_tr: gersh(&g.normal, kn, ks),
        k_rot_a: rot_k(&ra, kmax, shapes[a].bounding_radius_m) + krot,
        k_rot_b: rot_k(&rb, kmax, shapes[b].bounding_radius_m) + krot,
    }
}

/// The rest of [`bond_step`] with the linear contact in parallel on the bonded face
/// (`active_on_bonded_faces`): the same arithmetic, in the same order, as [`evaluate`]'s
/// bonded branch followed by the generic scatter of the contact loop (bit-identical results),
/// without building body views, the full contact record or the scratch.
#[allow(clippy::too_many_arguments)]
#[inline]
fn bond_step_linear(
    c: &mut Contact,
    a: usize,
    b: usize,
    g: &crate::bond::BondGeometry,
    kin: &crate::bond::BondKinematics,
    outcome: crate::bond::BondOutcome,
    bodies: &[Body],
    shapes: &[Shape],
    lp: &LinearParams,
    sums: &mut ChunkSums,
    index: usize,
) -> Scatter {
    let bond = c.bond.as_ref().expect("bonded path");
    let (xa, xb) = (bodies[a].pose.translation.vector, bodies[b].pose.translation.vector);
    let mut f = bond.force_on_b();
    let m = bond.moment_on_b();
    let (mut kn, mut ks) = bond.translational_stiffness_n_per_m();
    let (kt, kb) = bond.rotational_stiffness_nm_per_rad();
    let ra = g.point.coords - xa;
    let rb = g.point.coords - xb;
    let mut torque_on_b = rb.cross(&f) + m;
    let mut torque_on_a = -ra.cross(&f) - m;
    let k_rot = kt.max(kb);
    if let crate::bond::BondOutcome::Broken { mode, released_energy_j } = outcome {
        sums.broke.push((index as u32, crate::contact::BreakEvent { mode, released_energy_j, point: g.point }));
        c.fresh_break = !c.linear.active;
    }
    // the face's compression measured like the bond's, not its geometric gap (contact.rs)
    let depth = crate::contact::bonded_face_overlap_m(&c.linear, &g.normal, &kin.displacement_increment_m);
    let mut slip = 0.0;
    let mut residual = 0.0;
    if depth > 0.0 {
        let area = bond.face_area_m2();
        let kl = area * lp.modulus_pa / (shapes[a].enclosing_radius_m + shapes[b].enclosing_radius_m);
        let ksl = kl / lp.stiffness_ratio;
        slip = crate::contact::linear_update(
            &mut c.linear,
            g.normal,
            g.point,
            depth,
            area,
            kl,
            ksl,
            lp.friction,
            kin.displacement_increment_m,
            kin.mean_spin_increment_rad,
        );
        let fl = g.normal * c.linear.normal_force_n + c.linear.shear_force_n;
        f += fl;
        torque_on_b += rb.cross(&fl);
        torque_on_a -= ra.cross(&fl);
        kn += kl;
        ks += ksl;
    } else {
        residual = c.linear.deactivate();
        c.linear.normal = g.normal;
        c.linear.point = g.point;
        c.linear.overlap_m = depth;
    }
    c.out.force_on_b = f;
    sums.slip += slip;
    sums.residual += residual;
    sums.strain += c.linear.strain_energy_j();
    sums.bond_strain += bond.strain_energy_j();
    // c.linear.normal/point are g's here (set above or by the linear update)
    let kmax = kn.max(ks);
    let krot = Vector3::repeat(k_rot);
    Scatter {
        force_on_b: f,
        torque_on_a,
        torque_on_b,
        k_tr: gersh(&c.linear.normal, kn, ks),
        k_rot_a: rot_k(&ra, kmax, shapes[a].bounding_radius_m) + krot,
        k_rot_b: rot_k(&rb, kmax, shapes[b].bounding_radius_m) + krot,
    }
}

#[cfg(target_arch = "x86_64")]
thread_local! {
    /// Per thread: the intact bonds of the chunk being evaluated and their batched results.
    static BATCH: std::cell::RefCell<(Vec<u32>, Vec<crate::bond::simd::BondOut>)> =
        const { std::cell::RefCell::new((Vec::new(), Vec::new())) };
}

/// The scatter record as 18 consecutive f64 in declaration order: the batched bonded step then
/// writes it directly ([`crate::bond::simd::step_bonds`]), else the contact loop copies it.
#[cfg(target_arch = "x86_64")]
const SCATTER_PACKED: bool = std::mem::offset_of!(Scatter, force_on_b) == 0
    && std::mem::offset_of!(Scatter, torque_on_a) == 24
    && std::mem::offset_of!(Scatter, torque_on_b) == 48
    && std::mem::offset_of!(Scatter, k_tr) == 72
    && std::mem::offset_of!(Scatter, k_rot_a) == 96
    && std::mem::offset_of!(Scatter, k_rot_b) == 120
    && std::mem::size_of::<Scatter>() == crate::bond::simd::SCATTER_BYTES;

/// Adds a chunk's scatter records (`scs`, the chunk's contacts from `base` on, pairs `kys`) into
/// the bodies' contact sums `acc` (force, torque, translational and rotational stiffness), contact
/// by contact in `hits` order: [`GatherCtx::contacts`]'s additions in its order, so one thread gets
/// the gather's bits without reading the records back from memory after the whole list.
#[inline(never)]
fn add_chunk_scatter(acc: &mut [[Vector3<f64>; 4]], hits: &[u32], base: usize, scs: &[Scatter], kys: &[(u32, u32)]) {
    for &ci in hits {
        let j = ci as usize - base;
        let (sc, (a, b)) = (&scs[j], kys[j]);
        let sa = &mut acc[a as usize];
        sa[0] -= sc.force_on_b;
        sa[1] += sc.torque_on_a;
        sa[2] += sc.k_tr;
        sa[3] += sc.k_rot_a;
        let sb = &mut acc[b as usize];
        sb[0] += sc.force_on_b;
        sb[1] += sc.torque_on_b;
        sb[2] += sc.k_tr;
        sb[3] += sc.k_rot_b;
    }
}

/// The contact-order part of the batched bonded step ([`crate::bond::simd`]): the energy terms
/// added to `sums` in the order of [`bond_step`] / [`bond_step_linear`], the break recorded, and
/// the scatter record (none where the kernel wrote it, [`SCATTER_PACKED`]).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn batched_bond_sums(r: &crate::bond::simd::BondOut, lob: bool, sums: &mut ChunkSums, index: usize) -> Option<Scatter> {
    if lob {
        if let Some(ev) = r.broke() {
            sums.broke.push((index as u32, ev));
        }
        sums.slip += r.slip_j;
        sums.residual += r.residual_j;
        sums.strain += r.strain_j;
        sums.bond_strain += r.bond_strain_j;
    } else {
        if r.residual_first {
            sums.residual += r.residual_first_j;
        }
        if let Some(ev) = r.broke() {
            sums.broke.push((index as u32, ev));
            return Some(Scatter::default());
        }
        sums.bond_strain += r.bond_strain_j;
    }
    if SCATTER_PACKED {
        return None;
    }
    Some(Scatter {
        force_on_b: r.force_on_b,
        torque_on_a: r.torque_on_a,
        torque_on_b: r.torque_on_b,
        k_tr: r.k_tr,
        k_rot_a: r.k_rot_a,
        k_rot_b: r.k_rot_b,
    })
}

impl Model {
    /// Writes into `contacts` the state of intact bonds that only the bond lanes hold
    /// ([`Model::lazy_contacts`]); nothing to do in the default mode. After a sweep re-sorted the
    /// list, each lane finds its record by pair.
    pub fn sync_contacts(&mut self) {
        #[cfg(target_arch = "x86_64")]
        {
            let lanes = &mut self.bond_lanes;
            if !lanes.dirty() {
                return;
            }
            let lob = lanes.generation.lob.is_some();
            let bond_off = crate::bond::soa::bond_offset();
            // the indices the lanes were built for hold unless a sweep re-sorted the list since
            // (appended pairs go at its end)
            let moved = lanes.generation.sweeps != self.broadphase_rebuilds;
            let at: Option<std::collections::HashMap<(u32, u32), usize>> =
                moved.then(|| self.contacts.iter().enumerate().map(|(i, c)| ((c.a, c.b), i)).collect());
            let cp = self.contacts.as_mut_ptr();
            let nc = self.contacts.len();
            for (k, ch) in lanes.chunks.iter_mut().enumerate() {
                if !ch.dirty || !ch.valid {
                    ch.dirty = false;
                    continue;
                }
                for g in &ch.groups {
                    let last = g.valid as usize - 1;
                    let idx = |l: usize| -> usize {
                        let l = l.min(last);
                        match &at {
                            Some(map) => map[&(g.ia[l], g.ib[l])],
                            None => k * CHUNK + g.ju[l] as usize,
                        }
                    };
                    let recs = [idx(0), idx(1), idx(2), idx(3)];
                    assert!(recs.iter().all(|&i| i < nc), "bond lanes out of step with the contact list");
                    // SAFETY: the lanes exist only where AVX2 is (`batch`); each index is a contact
                    // with the lane's pair, an intact bond (bonded pairs are never dropped, and a
                    // break syncs its chunk at once)
                    unsafe {
                        let recs = [
                            cp.add(recs[0]) as *mut u8,
                            cp.add(recs[1]) as *mut u8,
                            cp.add(recs[2]) as *mut u8,
                            cp.add(recs[3]) as *mut u8,
                        ];
                        crate::bond::simd::sync_group(g, recs, lob, bond_off);
                    }
                }
                ch.dirty = false;
            }
        }
    }
}

/// Kick, damp and drift one body (see [`Model::integrate`]); `e` receives its energy terms
/// (damping, body work, boundary work of a prescribed body, kinetic, half-step contact work).
#[inline]
fn integrate_body(b: &mut Body, e: &mut [f64; 5], dt: f64, h: f64, alpha: f64, g: Vector3<f64>) {
    *e = [0.0; 5];
    match b.fix {
        Fix::Fixed => {
            b.velocity = Vector3::zeros();
            b.ang_mom_body = Vector3::zeros();
            return;
        }
        Fix::Velocity(v) => {
            b.velocity = v;
            b.ang_mom_body = Vector3::zeros();
            e[2] = -b.force.dot(&v) * dt;
            e[4] = -0.5 * b.force.dot(&v) * dt;
            b.pose.translation.vector += v * dt;
            return;
        }
        Fix::Free => {}
    }
    let fg = g * b.mass_kg;
    let f = b.force + fg;
    let inv_m = 1.0 / b.inertial_mass_kg;
    let v_est = b.velocity + f * (0.5 * h * inv_m);
    let fd = local_damping(f, v_est, alpha);
    let v_new = b.velocity + fd * (h * inv_m);
    let v_mid = (b.velocity + v_new) * 0.5;
    e[0] = -(fd - f).dot(&v_mid) * h;
    e[1] = fg.dot(&v_mid) * h;
    b.velocity = v_new;
    b.pose.translation.vector += v_new * dt;
    // rotation
    let rot = b.pose.rotation;
    let td = local_damping(b.torque, b.omega, alpha);
    let pi_new = b.ang_mom_body + rot.inverse() * td * h;
    let w_mid = rot * (b.ang_mom_body + pi_new).component_mul(&b.inv_inertia) * 0.5;
    e[0] -= (td - b.torque).dot(&w_mid) * h;
    b.ang_mom_body = pi_new;
    let mut q = b.pose.rotation;
    free_rotation(&mut q, &mut b.ang_mom_body, &b.inv_inertia, dt);
    b.pose.rotation = q;
    let w_new = q * b.ang_mom_body.component_mul(&b.inv_inertia);
    e[4] = -0.5 * (b.force.dot(&v_new) + b.torque.dot(&w_new)) * dt;
    e[3] = b.kinetic_energy_j();
}

/// What the per-body cache update reads (see [`Model::update_caches`]).
struct CacheCtx<'a> {
    shapes: &'a [Shape],
    /// The shapes' bounding radii ([`Model::bound_r`]).
    bound_r: &'a [f64],
    inflated: &'a [Aabb],
    walls: &'a [Wall],
    unbonded: &'a [bool],
    tet: &'a [bool],
}

/// The pose at which a body's tight box was last computed exactly, and how far its vertices may
/// move from there with the box still inside the inflated box (squared, m²; < 0: no room).
///
/// A block with only intact bonds needs its tight box for one thing: the broad-phase trigger
/// (the box left its inflated box). From the reference pose (x₀, q₀) every vertex p = R(q)v + x
/// has moved by at most |x − x₀| + 2|q − q₀|·|v| (R(q)v = q v q̄, so ‖R(q) − R(q₀)‖ ≤ 2|q − q₀|
/// for unit q, either sign of q₀), so while that bound stays below the room left between the
/// reference box and the inflated box the exact box is inside too and need not be computed. The
/// trigger fires at the same step as with the exact boxes (the bound only skips steps where the
/// exact test would pass), and every box that is read (the sweep; the contact loop, for bodies
/// with an unbonded contact) is made exact first: the results are the same bits.
#[derive(Debug, Clone, Copy)]
struct BoxRef {
    x: Vector3<f64>,
    q: [f64; 4],
    room2: f64,
    /// The tight box is that of the current pose.
    exact: bool,
}

impl Default for BoxRef {
    fn default() -> Self {
        BoxRef { x: Vector3::zeros(), q: [0.0; 4], room2: -1.0, exact: false }
    }
}

impl BoxRef {
    /// Reference at the pose `(x, q)` whose exact box is `t`, inside `inflated` or not; the room
    /// is shrunk by a rounding allowance far above the errors of posing a vertex (≈ 1e-16 of the
    /// coordinates) and far below the broad-phase margin.
    #[inline]
    fn set(&mut self, x: &Vector3<f64>, q: &UnitQuaternion<f64>, t: &Aabb, inflated: &Aabb, rb: f64) {
        let c = q.coords;
        self.x = *x;
        self.q = [c.x, c.y, c.z, c.w];
        let mut room = f64::INFINITY;
        for k in 0..3 {
            room = room.min(t.min[k] - inflated.min[k]).min(inflated.max[k] - t.max[k]);
        }
        let slack = 1e-9 * (x.amax() + rb);
        let room = room - slack;
        self.room2 = if room > 0.0 { room * room } else { -1.0 };
        self.exact = true;
    }

    /// The vertices of a block of bounding radius `rb` posed at `(x, q)` provably stay inside
    /// the room of the reference pose.
    #[inline]
    fn holds(&self, x: &Vector3<f64>, q: &UnitQuaternion<f64>, rb: f64) -> bool {
        let c = q.coords;
        let dx = x - self.x;
        let dq = [c.x - self.q[0], c.y - self.q[1], c.z - self.q[2], c.w - self.q[3]];
        let dq2 = dq[0] * dq[0] + dq[1] * dq[1] + dq[2] * dq[2] + dq[3] * dq[3];
        // (|dx| + 2|dq| rb)² ≤ 2(|dx|² + 4|dq|² rb²)
        2.0 * (dx.norm_squared() + 4.0 * dq2 * rb * rb) < self.room2
    }
}

impl CacheCtx<'_> {
    /// Rotation matrix and world angular velocity (unless `pre`: the caller has set both), pose
    /// cache (only where needed) or tight box (only where it may have left the inflated box,
    /// [`BoxRef`]) of body `i` at its current pose; true when the tight box left the inflated box.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn body(
        &self,
        i: usize,
        b: &mut Body,
        p: &mut PosedBuf,
        t: &mut Aabb,
        rm: &mut Matrix3<f64>,
        fresh: &mut bool,
        br: &mut BoxRef,
        pre: bool,
    ) -> bool {
        if !pre {
            *rm = *b.pose.rotation.to_rotation_matrix().matrix();
            b.omega = b.pose.rotation * b.ang_mom_body.component_mul(&b.inv_inertia);
        }
        let (s, rb) = (&self.shapes[i], self.bound_r[i]);
        let x = b.pose.translation.vector;
        let need = self.unbonded[i] || (!self.tet[i] && self.walls.iter().any(|w| !w.is_far(&Point3::from(x), rb)));
        *fresh = need;
        let q = &b.pose.rotation;
        if need {
            p.update_with_matrix(s, rm, &x);
            *t = Aabb::of(&p.verts);
        } else if br.holds(&x, q, rb) {
            br.exact = false;
            return false;
        } else {
            *t = posed_box(s, rm, &x);
        }
        br.set(&x, q, t, &self.inflated[i], rb);
        !self.inflated[i].contains(t)
    }
}

/// Tight box of a shape's vertices posed by rotation `r` and translation `t`, with the
/// arithmetic of [`PosedBuf::update_with_matrix`] (same bits), without storing them.
#[inline]
fn posed_box(s: &Shape, r: &Matrix3<f64>, t: &Vector3<f64>) -> Aabb {
    let mut min = Point3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY);
    let mut max = Point3::new(f64::NEG_INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
    for v in &s.verts {
        let p = r * v.coords + t;
        for k in 0..3 {
            // plain selects (minsd/maxsd): the same values as `inf`/`sup` for finite input
            min[k] = if p[k] < min[k] { p[k] } else { min[k] };
            max[k] = if p[k] > max[k] { p[k] } else { max[k] };
        }
    }
    Aabb { min, max }
}

/// What the per-body gather of [`Model::compute_forces`] reads.
struct GatherCtx<'a> {
    /// Body → contact entries `contact << 1 | side` (CSR), in contact order.
    adj: &'a [u32],
    adj_start: &'a [u32],
    status: &'a [u8],
    scatter: &'a [Scatter],
    /// The CSR lists only contacts with a nonzero status.
    compact: bool,
    wall_states: &'a [LinearState],
    wall_out: &'a [WallOut],
    wall_live: &'a [bool],
    /// Per body: some pair in `wall_live` is set (the wall pass keeps it): its walls are visited.
    wall_any: &'a [bool],
    k_floor: &'a [(f64, f64)],
    shapes: &'a [Shape],
    nw: usize,
}

impl GatherCtx<'_> {
    /// Body `i`'s contacts: its scatter records (a contact with status 0 skipped unless
    /// `compact`) summed into force, torque and the two stiffness sums, in contact order.
    #[inline]
    fn contacts(&self, i: usize) -> [Vector3<f64>; 4] {
        let mut f = Vector3::zeros();
        let mut t = Vector3::zeros();
        let mut ktr = Vector3::zeros();
        let mut krot = Vector3::zeros();
        for &e in &self.adj[self.adj_start[i] as usize..self.adj_start[i + 1] as usize] {
            let ci = (e >> 1) as usize;
            if !self.compact && self.status[ci] == 0 {
                continue;
            }
            let sc = &self.scatter[ci];
            if e & 1 == 0 {
                f -= sc.force_on_b;
                t += sc.torque_on_a;
                krot += sc.k_rot_a;
            } else {
                f += sc.force_on_b;
                t += sc.torque_on_b;
                krot += sc.k_rot_b;
            }
            ktr += sc.k_tr;
        }
        [f, t, ktr, krot]
    }

    /// Asks the cache for the scatter records body `i` will read: the records of the contacts
    /// where it is the second body lie anywhere in the list, and their misses otherwise stall the
    /// gather.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn prefetch_records(&self, i: usize) {
        use std::arch::x86_64::*;
        let base = self.scatter.as_ptr() as *const i8;
        let size = std::mem::size_of::<Scatter>();
        for &e in &self.adj[self.adj_start[i] as usize..self.adj_start[i + 1] as usize] {
            let rec = base.add((e >> 1) as usize * size);
            _mm_prefetch::<_MM_HINT_T0>(rec);
            _mm_prefetch::<_MM_HINT_T0>(rec.add(64));
            _mm_prefetch::<_MM_HINT_T0>(rec.add(size - 8));
        }
    }

    /// [`GatherCtx::contacts`] with each 3-vector in an AVX register (lanes x, y, z, 0; masked
    /// loads of the record's fields): the same additions per component in the same order.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    #[inline]
    unsafe fn contacts_avx(&self, i: usize) -> [Vector3<f64>; 4] {
        use std::arch::x86_64::*;
        use std::mem::{offset_of, size_of};
        let mask = _mm256_set_epi64x(0, -1, -1, -1);
        let base = self.scatter.as_ptr() as *const u8;
        let n = self.scatter.len();
        // a masked load reads only the field's three f64 (x, y, z contiguous in a Vector3)
        let (mut f, mut t) = (_mm256_setzero_pd(), _mm256_setzero_pd());
        let (mut ktr, mut krot) = (_mm256_setzero_pd(), _mm256_setzero_pd());
        // branch-free sides: side A subtracts the force (f − F = f + (−F) exactly in IEEE, signed
        // zeros included) and reads the torque and rotational stiffness of A, side B those of B
        let sign = [_mm256_set1_pd(-0.0), _mm256_setzero_pd()];
        const T_A: usize = offset_of!(Scatter, torque_on_a);
        const K_A: usize = offset_of!(Scatter, k_rot_a);
        const T_STEP: usize = offset_of!(Scatter, torque_on_b) - T_A;
        const K_STEP: usize = offset_of!(Scatter, k_rot_b) - K_A;
        let status = self.status;
        for &e in &self.adj[self.adj_start[i] as usize..self.adj_start[i + 1] as usize] {
            let ci = (e >> 1) as usize;
            assert!(ci < n && ci < status.len(), "gather entry out of range");
            if !self.compact && *status.get_unchecked(ci) == 0 {
                continue;
            }
            let side = (e & 1) as usize;
            let rec = base.add(ci * size_of::<Scatter>());
            let fv = _mm256_xor_pd(
                _mm256_maskload_pd(rec.add(offset_of!(Scatter, force_on_b)) as *const f64, mask),
                sign[side],
            );
            f = _mm256_add_pd(f, fv);
            t = _mm256_add_pd(t, _mm256_maskload_pd(rec.add(T_A + side * T_STEP) as *const f64, mask));
            krot = _mm256_add_pd(krot, _mm256_maskload_pd(rec.add(K_A + side * K_STEP) as *const f64, mask));
            ktr = _mm256_add_pd(ktr, _mm256_maskload_pd(rec.add(offset_of!(Scatter, k_tr)) as *const f64, mask));
        }
        let out = |v: __m256d| {
            let mut a = [0.0; 4];
            _mm256_storeu_pd(a.as_mut_ptr(), v);
            Vector3::new(a[0], a[1], a[2])
        };
        [out(f), out(t), out(ktr), out(krot)]
    }

    /// The rest of body `i`'s gather after its contacts: its walls, the sums into the body, and
    /// its time-step candidate (Δt², 0 = translation / 1 = rotation, free) for `choose_dt`.
    #[inline(always)]
    fn finish(
        &self,
        i: usize,
        b: &mut Body,
        dc: &mut (f64, u8, bool),
        ks: &mut [Vector3<f64>; 2],
        sums: [Vector3<f64>; 4],
    ) {
        let [mut f, mut t, mut ktr, mut krot] = sums;
        // (a block with no live wall pair, most of them, adds nothing: its walls are not visited)
        let nw = self.nw;
        let visit = if self.wall_any[i] { nw } else { 0 };
        for k in 0..visit {
            if !self.wall_live[i * nw + k] {
                continue;
            }
            let o = &self.wall_out[i * nw + k];
            if o.k_normal == 0.0 {
                continue;
            }
            let st = &self.wall_states[i * nw + k];
            f += o.force_on_block;
            t += o.torque_on_block;
            ktr += gersh(&st.normal, o.k_normal, o.k_shear);
            let r = st.point - b.pose.translation.vector;
            krot += rot_k(&r.coords, o.k_normal.max(o.k_shear), self.shapes[i].bounding_radius_m);
        }
        b.force = f;
        b.torque = t;
        *ks = [ktr, krot];
        let (kf, kfr) = self.k_floor[i];
        let dtt2 = b.inertial_mass_kg / ktr.max().max(kf);
        let dtr2 = b.inertia.min() / krot.max().max(kfr);
        *dc = if dtr2 < dtt2 { (dtr2, 1, b.is_free()) } else { (dtt2, 0, b.is_free()) };
    }

    /// Body `i`'s whole gather.
    #[inline]
    fn body(&self, i: usize, b: &mut Body, dc: &mut (f64, u8, bool), ks: &mut [Vector3<f64>; 2]) {
        let sums = self.contacts(i);
        self.finish(i, b, dc, ks, sums);
    }

    /// [`GatherCtx::body`] for the bodies `i0..` of `bs` (and their candidates `dcs`), compiled
    /// for AVX, the contact sums in vector registers (same bits); one call per run of bodies, so
    /// the call and the loop's constants are paid once per run, not per body.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    unsafe fn bodies_avx(
        &self,
        i0: usize,
        bs: &mut [Body],
        dcs: &mut [(f64, u8, bool)],
        kss: &mut [[Vector3<f64>; 2]],
    ) {
        let n = bs.len();
        for (j, ((b, dc), ks)) in bs.iter_mut().zip(dcs.iter_mut()).zip(kss.iter_mut()).enumerate() {
            if j + GATHER_PREFETCH < n {
                self.prefetch_records(i0 + j + GATHER_PREFETCH);
            }
            let sums = self.contacts_avx(i0 + j);
            self.finish(i0 + j, b, dc, ks, sums);
        }
    }
}

/// Gershgorin translational stiffness per world axis of a contact with normal `n`.
#[inline]
fn gersh(n: &Vector3<f64>, kn: f64, ks: f64) -> Vector3<f64> {
    n.map(|x| kn * x * x + ks * (1.0 - x * x))
}

/// k·|r × e_i|² per world axis, with the lever arm capped at the block's bounding radius: a
/// contact point lies in the block, so a longer arm is rounding in a sliver overlap's centroid
/// (the dt collapse with a constant plate stiffness, docs/sim.md "Time step").
#[inline]
fn rot_k(r: &Vector3<f64>, k: f64, rmax: f64) -> Vector3<f64> {
    let l2 = r.norm_squared();
    let r = if l2 > rmax * rmax { r * (rmax / l2.sqrt()) } else { *r };
    Vector3::new(r.y * r.y + r.z * r.z, r.x * r.x + r.z * r.z, r.x * r.x + r.y * r.y) * k
}

/// Kinematic constraint on a body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fix {
    Free,
    Fixed,
    /// Prescribed translational velocity, m/s (no rotation).
    Velocity(Vector3<f64>),
}

/// One rigid block's dynamic state (SI units, world frame unless stated).
#[derive(Debug, Clone)]
pub struct Body {
    pub block_id: u32,
    pub grain: u32,
    /// Real (gravitational) mass, kg.
    pub mass_kg: f64,
    /// Inertial mass (density-scaled), kg.
    pub inertial_mass_kg: f64,
    /// Principal moments (density-scaled), kg m².
    pub inertia: Vector3<f64>,
    pub inv_inertia: Vector3<f64>,
    /// Body → world: translation = centroid, rotation = principal frame orientation.
    pub pose: Isometry3<f64>,
    /// Mid-step centroid velocity v^{t−½}, m/s.
    pub velocity: Vector3<f64>,
    /// Mid-step body-frame angular momentum π, kg m²/s.
    pub ang_mom_body: Vector3<f64>,
    /// Angular velocity R(q^t) I⁻¹ π, rad/s (derived each step).
    pub omega: Vector3<f64>,
    pub fix: Fix,
    /// Force and torque about the centroid from contacts this step, N and N m.
    pub force: Vector3<f64>,
    pub torque: Vector3<f64>,
}

impl Body {
    pub fn position(&self) -> Point3<f64> {
        Point3::from(self.pose.translation.vector)
    }
    /// Kinetic energy ½m|v|² + ½π·I⁻¹π with the mid-step velocities, J.
    pub fn kinetic_energy_j(&self) -> f64 {
        0.5 * self.inertial_mass_kg * self.velocity.norm_squared()
            + 0.5 * self.ang_mom_body.component_mul(&self.inv_inertia).dot(&self.ang_mom_body)
    }
    /// World angular momentum R π, kg m²/s.
    pub fn angular_momentum(&self) -> Vector3<f64> {
        self.pose.rotation * self.ang_mom_body
    }
    pub fn is_free(&self) -> bool {
        self.fix == Fix::Free
    }
}

/// Model parameters (SI).
#[derive(Debug, Clone)]
pub struct Params {
    pub linear: LinearParams,
    /// Local damping coefficient α (0 = none).
    pub damping: f64,
    pub gravity: Vector3<f64>,
    pub dt_factor: f64,
    pub fixed_dt_s: Option<f64>,
    pub density_scaling: f64,
    pub bond: Option<BondParams>,
}

/// Energy partitions, J (dem-notes §1.9; dissipations ≥ 0, work on the assembly > 0): the
/// summary contract's type itself, so the run writes it as it is; the balance arithmetic is
/// [`EnergyBooks`]. `contact_residual_j` is the elastic energy left in linear contacts when they
/// closed (the geometric contact law is not exactly conservative when the contact area changes
/// with more than the overlap).
pub use bbm_contracts::summary::EnergySummary as Energy;

/// The energy balance over [`Energy`].
pub trait EnergyBooks {
    /// Energy put in: boundary + body work + initial energy.
    fn input_j(&self) -> f64;
    /// Stored + dissipated.
    fn accounted_j(&self) -> f64;
    /// |in − accounted| / (|boundary| + |body| + initial).
    fn balance_error(&self) -> f64;
}

impl EnergyBooks for Energy {
    fn input_j(&self) -> f64 {
        self.boundary_work_j + self.body_work_j + self.initial_j
    }
    fn accounted_j(&self) -> f64 {
        self.kinetic_j
            + self.strain_j
            + self.bond_strain_j
            + self.slip_j
            + self.damping_j
            + self.broken_bond_j
            + self.contact_residual_j
    }
    fn balance_error(&self) -> f64 {
        let den = self.boundary_work_j.abs() + self.body_work_j.abs() + self.initial_j.abs();
        if den > 0.0 {
            (self.input_j() - self.accounted_j()).abs() / den
        } else {
            0.0
        }
    }
}

/// A bond break, as recorded by the model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BreakRecord {
    pub step: u64,
    pub time_s: f64,
    pub a: u32,
    pub b: u32,
    pub grain: u32,
    pub mode: BreakMode,
    /// Shared face area of the bond (the new surface is twice this), m².
    pub area_m2: f64,
    pub point: Point3<f64>,
    pub released_energy_j: f64,
}

/// The whole simulated system.
pub struct Model {
    pub shapes: Vec<Shape>,
    pub bodies: Vec<Body>,
    /// Posed copies (world vertices, face planes, edges) for the narrow phase, kept fresh only
    /// for the bodies that need one this step (`fresh`): those with a contact other than an
    /// intact bond, and non-tetrahedral blocks in reach of a wall. A block of an intact fragment
    /// away from the walls is never re-posed (its bonds read the rotation matrix, its box comes
    /// from the vertices without storing them). World vertices for anyone else:
    /// [`Model::world_vertices`].
    posed: Vec<PosedBuf>,
    fresh: Vec<bool>,
    /// Per body: it has a contact in the list that is not an intact bond (needs its pose cache).
    unbonded: Vec<bool>,
    /// Per body: the block is a tetrahedron (closed-form wall contact, crate::plate).
    tet: Vec<bool>,
    /// Tight boxes of the current poses, and the inflated ones of the last broad phase.
    tight: Vec<Aabb>,
    inflated: Vec<Aabb>,
    /// Per body: where its tight box was last computed exactly ([`BoxRef`]); a body with only
    /// intact bonds skips the box while it provably stays inside its inflated box.
    box_ref: Vec<BoxRef>,
    pub margin_m: f64,
    pub contacts: Vec<Contact>,
    /// Compact per-contact data aligned with `contacts`: the pair, and whether the contact is
    /// "live" (bonded or active), so that far, dead candidates are skipped without touching
    /// their (large) records; `touched` lists the contacts evaluated this step, in order.
    keys: Vec<(u32, u32)>,
    live: Vec<bool>,
    /// Per contact: it carries an intact bond (the fragments are computed over these).
    intact: Vec<bool>,
    /// Per contact: 0 = not evaluated this step, 1 = evaluated and dead, 3 = evaluated and live.
    status: Vec<u8>,
    /// Per contact: what it hands to its two bodies this step (valid where `status` ≠ 0).
    scatter: Vec<Scatter>,
    /// Per body, its contacts' sums (force, torque, translational and rotational stiffness)
    /// added chunk by chunk on one thread (the gather's additions, in its order).
    acc: Vec<[Vector3<f64>; 4]>,
    /// Per body, its shape's bounding radius, m, apart from the shapes (built at the first
    /// pose-cache pass; the shapes do not change): the integration pass reads it for every
    /// body every step, and each shape's would be a cache line of its own.
    bound_r: Vec<f64>,
    /// One chunk's scatter records on one thread (reused chunk after chunk).
    scatter_chunk: Vec<Scatter>,
    /// Body → contact adjacency (CSR): entries `contact << 1 | side` (side 1 = B), contact order.
    adj_start: Vec<u32>,
    adj: Vec<u32>,
    /// The same CSR over this step's contacts with a nonzero status only, rebuilt each step when
    /// they are few (a loose pack: most candidates far), so the gather skips the far ones unseen.
    hit_start: Vec<u32>,
    hit_adj: Vec<u32>,
    /// Length of the contact list the arrays above were built for.
    indexed_len: usize,
    /// Rotation matrix of each body's pose (cache for the bond kinematics).
    rotm: Vec<Matrix3<f64>>,
    /// Per-body energy terms of the last integration (damping, body work, boundary work, kinetic),
    /// kept to avoid an allocation per step.
    per_body: Vec<[f64; 5]>,
    pub walls: Vec<Wall>,
    /// Block–wall linear states, body-major (`body * walls.len() + wall`).
    pub wall_states: Vec<LinearState>,
    wall_out: Vec<WallOut>,
    /// Per block–wall pair: its state is active or its last output is not the default. A far
    /// pair that is not live is skipped without touching its state or output (they are already
    /// what the far path would write): most blocks are far from every wall.
    wall_live: Vec<bool>,
    /// Per body: bit k set when its bounding sphere reaches wall k (`!is_far`) at the poses and
    /// wall positions of the last integration pass (valid while `wall_near_valid` and the walls
    /// are still at `wall_near_shapes`): the wall pass then visits only these blocks and those
    /// with a live pair.
    wall_near: Vec<u8>,
    /// Per body: any of its block–wall pairs is live (`wall_live`), kept by the wall pass.
    wall_any: Vec<bool>,
    /// Blocks the last wall pass visited (the next one's list capacity).
    wall_todo_len: usize,
    /// The plate lanes' (block, wall) pairs of the last wall pass (a buffer kept between steps).
    plate_jobs: Vec<(u32, u32)>,
    /// The wall pass's blocks with a pair for the scalar path (a buffer kept between steps).
    wall_scalar: Vec<u32>,
    wall_near_valid: bool,
    wall_near_shapes: Vec<crate::wall::WallShape>,
    /// The half-step contact work added to `energy.strain_j` by the last integration, J.
    half_step_j: f64,
    /// Force exerted by each wall on the blocks this step, N.
    pub wall_force: Vec<Vector3<f64>>,
    pub params: Params,
    pub time_s: f64,
    pub step: u64,
    /// Step used for the next/last advance, s.
    pub dt_s: f64,
    dt_prev_s: f64,
    /// Critical estimate min √(m/k), √(I/k_rot) and what set it.
    pub dt_critical_s: f64,
    pub dt_limit: String,
    /// A-priori stiffness floor per body (translational N/m, rotational N m/rad).
    k_floor: Vec<(f64, f64)>,
    /// Per body, from the last gather: time-step candidate Δt², its kind (0 = translation,
    /// 1 = rotation) and whether the body is free ([`Model::choose_dt`] reduces these).
    dt_cand: Vec<(f64, u8, bool)>,
    /// Per body: the Gershgorin stiffness sums for the time step (translational N/m and
    /// rotational N m/rad per world axis) of the last gather (kept apart from `Body`: only the
    /// gather writes them, and the passes over the bodies then move fewer bytes).
    k_sums: Vec<[Vector3<f64>; 2]>,
    /// (body, kind) that `dt_limit` describes.
    dt_limit_key: (usize, u8),
    pub energy: Energy,
    pub breaks: Vec<BreakRecord>,
    /// Block–block contact evaluations so far (narrow phase or bond update).
    pub contact_steps: u64,
    /// Block–wall contacts active after each wall pass, summed over the passes so far (the
    /// interactions a plate or the mold adds to `contact_steps`; YADE counts a body–wall
    /// interaction as real in the same way).
    pub wall_contact_steps: u64,
    pub broadphase_rebuilds: u64,
    /// A new sweep is due (set at start and by `translate_wall`-like edits).
    needs_rebuild: bool,
    /// Every candidate pair of the last sweep (boxes overlap, not both fixed), before the
    /// fragment filter: a break that splits a fragment re-filters these without a new sweep.
    all_pairs: Vec<(u32, u32)>,
    /// Fragment of each body over intact bonds ([`crate::fracture::fragments`]), and how many
    /// breaks it accounts for. Unbonded pairs inside one fragment never reach the contact list.
    fragment: Vec<u32>,
    fragment_breaks: usize,
    initial_recorded: bool,
    /// First free block (body order) whose last drift exceeded 0.2 of its bounding radius.
    first_fast: Option<usize>,
    /// Largest energy input seen so far (watchdog reference), J.
    input_peak_j: f64,
    /// Shared so that [`Model::step`] can enter it once per step: the parallel loops inside then
    /// run on its threads without a hand-off to the pool each (five per step otherwise).
    pool: std::sync::Arc<rayon::ThreadPool>,
    pub threads: usize,
    /// Evaluate the linear part of intact bonded pairs too (see [`crate::contact::evaluate`]); default true,
    /// as the scene contract's `active_on_bonded_faces`.
    pub linear_on_bonded_faces: bool,
    /// The watchdog's energy test fires when the stored energy exceeds this factor times the
    /// largest energy input so far (1.5). A run starting from large overlaps of vertex contacts,
    /// whose initial strain energy ½N·d is only an estimate, may need more (or ∞: velocity test only).
    pub watchdog_energy_factor: f64,
    /// Step the intact bonds four at a time with AVX2 where the CPU has it
    /// (`crate::bond::simd`; the same bits as one at a time). Default true; false runs the
    /// scalar reference path (`bond_step`).
    pub batch_bonds: bool,
    /// (block id, body) sorted by block id, built at the first incremental fragment update
    /// (empty when block ids repeat: no look-up, the full recomputation runs).
    body_of_block: Option<Vec<(u32, u32)>>,
    /// The blocks of the pieces the last [`Model::update_fragments`] split off, where it was
    /// incremental (`None`: [`Model::add_split_pairs`] filters every swept pair).
    split_bodies: Option<Vec<u32>>,
    /// Per-body adjacency of `all_pairs` (indices, CSR) for [`Model::add_split_pairs`], and the
    /// sweep (`broadphase_rebuilds`) it was built for.
    pair_start: Vec<u32>,
    pair_adj: Vec<u32>,
    pair_adj_of: u64,
    /// Let the wall pass visit only the blocks whose reach masks (from the integration pass) or
    /// live pairs say a wall may touch them. Default true; false visits every block with the
    /// `is_far` test (the reference the fast path is tested against: the same bits).
    pub wall_reach_masks: bool,
    /// The intact bonds' hot data in lanes of four, kept between steps (`crate::bond::soa`):
    /// what the batched bonded step reads and writes instead of the contact records.
    bond_lanes: crate::bond::soa::BondLanes,
    /// Lazy contact records (default false): the batched bonded step leaves the state of intact
    /// bonds in its lanes only, and `contacts` shows it after [`Model::sync_contacts`] (call it
    /// before reading `contacts`, or anything derived from them: [`Model::counts`],
    /// [`Model::unbalanced_force_ratio`], output). Saves writing ≈ 6 cache lines per bond and
    /// step; the `bbm-simulate` run loop sets it. False: the records are current after every step.
    pub lazy_contacts: bool,
}

/// Counts of contacts by kind at the current step.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ContactCounts {
    pub active_linear: usize,
    pub intact_bonds: usize,
    pub broken_bonds: usize,
    pub wall_active: usize,
}

impl Model {
    /// Assemble a model. `shapes[i]`/`poses[i]` come from [`crate::body::build_shape`]; the
    /// contact list starts with the bonded pairs given (already attached).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        shapes: Vec<Shape>,
        poses: Vec<(Point3<f64>, UnitQuaternion<f64>)>,
        block_ids: Vec<u32>,
        grains: Vec<u32>,
        density_kg_per_m3: f64,
        fixes: Vec<Fix>,
        walls: Vec<Wall>,
        bonded: Vec<Contact>,
        params: Params,
        threads: usize,
    ) -> Result<Model, SimError> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads.max(1))
            .build()
            .map_err(|e| SimError::param("threads", threads, &e.to_string()))?;
        let n = shapes.len();
        let mut bodies = Vec::with_capacity(n);
        for i in 0..n {
            let s = &shapes[i];
            let mass = density_kg_per_m3 * s.volume_m3;
            let inertia = s.principal_inertia_per_density * density_kg_per_m3 * params.density_scaling;
            let (c, q) = poses[i];
            let v0 = match fixes[i] {
                Fix::Velocity(v) => v,
                _ => Vector3::zeros(),
            };
            bodies.push(Body {
                block_id: block_ids[i],
                grain: grains[i],
                mass_kg: mass,
                inertial_mass_kg: mass * params.density_scaling,
                inertia,
                inv_inertia: inertia.map(|x| if x > 0.0 { 1.0 / x } else { 0.0 }),
                pose: Isometry3::from_parts(Translation3::from(c.coords), q),
                velocity: v0,
                ang_mom_body: Vector3::zeros(),
                omega: Vector3::zeros(),
                fix: fixes[i],
                force: Vector3::zeros(),
                torque: Vector3::zeros(),
            });
        }
        let posed: Vec<PosedBuf> = shapes.iter().map(PosedBuf::from_shape).collect();
        let tet: Vec<bool> = shapes
            .iter()
            .map(|s| s.verts.len() == 4 && s.faces.len() == 4 && s.faces.iter().all(|f| f.len() == 3))
            .collect();
        let mut radii: Vec<f64> = shapes.iter().map(|s| s.enclosing_radius_m).collect();
        radii.sort_by(f64::total_cmp);
        let margin_m = 0.05 * radii.get(n / 2).copied().unwrap_or(0.0);
        let wall_k_floor = |s: &Shape| -> f64 {
            walls
                .iter()
                .map(|w| match w.stiffness {
                    crate::wall::WallStiffness::Constant(k) => k,
                    crate::wall::WallStiffness::Modulus(e) => e * s.max_face_area_m2 / s.enclosing_radius_m,
                })
                .fold(0.0, f64::max)
        };
        let k_floor = shapes
            .iter()
            .map(|s| {
                let k =
                    (params.linear.modulus_pa * s.max_face_area_m2 / (2.0 * s.enclosing_radius_m)).max(wall_k_floor(s));
                (k, k * s.bounding_radius_m * s.bounding_radius_m)
            })
            .collect();
        let nw = walls.len();
        let mut bonded = bonded;
        bonded.sort_by_key(|c| (c.a, c.b));
        let mut m = Model {
            shapes,
            bodies,
            posed,
            fresh: vec![false; n],
            unbonded: vec![false; n],
            tet,
            tight: vec![Aabb { min: Point3::origin(), max: Point3::origin() }; n],
            inflated: vec![Aabb { min: Point3::origin(), max: Point3::origin() }; n],
            box_ref: vec![BoxRef::default(); n],
            margin_m,
            contacts: bonded,
            keys: Vec::new(),
            live: Vec::new(),
            intact: Vec::new(),
            status: Vec::new(),
            scatter: Vec::new(),
            acc: Vec::new(),
            bound_r: Vec::new(),
            scatter_chunk: Vec::new(),
            adj_start: Vec::new(),
            adj: Vec::new(),
            hit_start: Vec::new(),
            hit_adj: Vec::new(),
            indexed_len: usize::MAX,
            rotm: vec![Matrix3::identity(); n],
            per_body: Vec::new(),
            half_step_j: 0.0,
            wall_force: vec![Vector3::zeros(); nw],
            walls,
            wall_states: vec![LinearState::default(); n * nw],
            wall_out: vec![WallOut::default(); n * nw],
            wall_live: vec![false; n * nw],
            wall_near: vec![0; n],
            wall_any: vec![false; n],
            wall_todo_len: 0,
            plate_jobs: Vec::new(),
            wall_scalar: Vec::new(),
            wall_near_valid: false,
            wall_near_shapes: Vec::new(),
            params,
            time_s: 0.0,
            step: 0,
            dt_s: 0.0,
            dt_prev_s: 0.0,
            dt_critical_s: 0.0,
            dt_limit: String::new(),
            k_floor,
            dt_cand: Vec::new(),
            k_sums: Vec::new(),
            dt_limit_key: (usize::MAX, u8::MAX),
            energy: Energy::default(),
            breaks: Vec::new(),
            contact_steps: 0,
            wall_contact_steps: 0,
            broadphase_rebuilds: 0,
            needs_rebuild: true,
            all_pairs: Vec::new(),
            fragment: Vec::new(),
            fragment_breaks: usize::MAX,
            initial_recorded: false,
            input_peak_j: 0.0,
            first_fast: None,
            pool: std::sync::Arc::new(pool),
            threads: threads.max(1),
            linear_on_bonded_faces: true,
            watchdog_energy_factor: 1.5,
            batch_bonds: true,
            body_of_block: None,
            split_bodies: None,
            pair_start: Vec::new(),
            pair_adj: Vec::new(),
            pair_adj_of: u64::MAX,
            wall_reach_masks: true,
            bond_lanes: Default::default(),
            lazy_contacts: false,
        };
        m.update_caches();
        m.compute_forces();
        m.choose_dt();
        Ok(m)
    }

    /// [`Model::bound_r`] from the shapes, where it is not built yet.
    fn ensure_bound_r(&mut self) {
        if self.bound_r.len() != self.shapes.len() {
            self.bound_r = self.shapes.iter().map(|s| s.bounding_radius_m).collect();
        }
    }

    /// Pose caches, world angular velocities, tight boxes, broad-phase trigger.
    ///
    /// Only the bodies that need a pose cache get one ([`Model::posed`]'s field docs); every
    /// other body's tight box is taken from its vertices posed on the fly, with the same
    /// arithmetic as the cache (so the boxes, the broad phase and the results are the same bits).
    fn update_caches(&mut self) {
        if self.keys.len() != self.contacts.len() || self.indexed_len != self.contacts.len() {
            self.index_contacts();
        }
        self.ensure_bound_r();
        let ctx = CacheCtx {
            shapes: &self.shapes,
            bound_r: &self.bound_r,
            inflated: &self.inflated,
            walls: &self.walls,
            unbonded: &self.unbonded,
            tet: &self.tet,
        };
        let any_out = self.pool.install(|| {
            self.bodies
                .par_iter_mut()
                .zip(self.posed.par_iter_mut())
                .zip(self.tight.par_iter_mut())
                .zip(self.rotm.par_iter_mut())
                .zip(self.fresh.par_iter_mut())
                .zip(self.box_ref.par_iter_mut())
                .enumerate()
                .with_min_len(64)
                .map(|(i, (((((b, p), t), rm), fr), br))| ctx.body(i, b, p, t, rm, fr, br, false))
                .reduce(|| false, |x, y| x || y)
        });
        self.after_caches(any_out);
    }

    /// The broad-phase part of [`Model::update_caches`], once every body's caches are fresh:
    /// a new sweep when a tight box left its inflated box, else the fragment split after breaks.
    #[inline(never)]
    fn after_caches(&mut self, any_out: bool) {
        if any_out || self.needs_rebuild {
            self.rebuild_broadphase();
            self.pose_missing();
        } else if self.fragment_breaks != self.breaks.len() {
            let before = self.fragment.clone();
            if self.update_fragments() {
                self.add_split_pairs(&before);
            }
            self.pose_missing();
        }
    }

    /// Pose caches for the bodies that gained an unbonded contact since the pass of
    /// [`Model::update_caches`] (a new sweep, a fragment split, a bond break).
    fn pose_missing(&mut self) {
        for i in 0..self.bodies.len() {
            if self.unbonded[i] && !self.fresh[i] {
                let x = self.bodies[i].pose.translation.vector;
                self.posed[i].update_with_matrix(&self.shapes[i], &self.rotm[i], &x);
                self.fresh[i] = true;
                // the contact loop reads its tight box from now on
                if !self.box_ref[i].exact {
                    self.exact_box(i);
                }
            }
        }
    }

    /// The exact tight box of body `i` at its current pose (the arithmetic of the cache pass),
    /// with its [`BoxRef`] there.
    fn exact_box(&mut self, i: usize) {
        let (b, s) = (&self.bodies[i], &self.shapes[i]);
        let x = b.pose.translation.vector;
        self.tight[i] = posed_box(s, &self.rotm[i], &x);
        self.box_ref[i].set(&x, &b.pose.rotation, &self.tight[i], &self.inflated[i], s.bounding_radius_m);
    }

    /// World vertices of block `i` at the current pose (the pose caches' arithmetic), m.
    pub fn world_vertices(&self, i: usize) -> impl ExactSizeIterator<Item = Point3<f64>> + '_ {
        let (r, x) = (&self.rotm[i], self.bodies[i].pose.translation.vector);
        self.shapes[i].verts.iter().map(move |v| Point3::from(r * v.coords + x))
    }

    /// Recompute the fragments over intact bonds after breaks; true when the partition changed
    /// (most breaks do not split a fragment).
    ///
    /// Incremental where the compact per-contact arrays and the adjacency are current: only the
    /// pieces that split off are searched, from the broken bonds' ends
    /// ([`crate::contact::split_pieces`]), instead of a union-find over every intact bond per
    /// break step; the labels are then renumbered as [`crate::fracture::fragments`] numbers them
    /// (by first block), so `fragment` is the same vector either way (checked against the full
    /// recomputation in dev-profile builds). The pieces' blocks go to `split_bodies` for
    /// [`Model::add_split_pairs`].
    fn update_fragments(&mut self) -> bool {
        self.split_bodies = None;
        if let Some(ends) = self.broken_ends() {
            let pieces = crate::contact::split_pieces(
                &self.adj_start,
                &self.adj,
                &self.keys,
                &self.intact,
                &self.fragment,
                &ends,
            );
            self.fragment_breaks = self.breaks.len();
            let changed = !pieces.is_empty();
            if changed {
                let mut next = self.fragment.iter().copied().max().unwrap_or(0);
                for p in &pieces {
                    next += 1;
                    for &x in p {
                        self.fragment[x as usize] = next;
                    }
                }
                crate::contact::renumber_by_first(&mut self.fragment);
            }
            debug_assert_eq!(self.fragment, self.full_fragments(), "incremental fragments differ");
            self.split_bodies = Some(pieces.concat());
            return changed;
        }
        let f = self.full_fragments();
        self.fragment_breaks = self.breaks.len();
        let changed = f != self.fragment;
        self.fragment = f;
        changed
    }

    /// The fragments over intact bonds, by union-find over all of them.
    fn full_fragments(&self) -> Vec<u32> {
        if self.keys.len() == self.contacts.len() && self.intact.len() == self.contacts.len() {
            // the compact per-contact arrays (kept in step with breaks and appended pairs)
            let intact = self.keys.iter().zip(&self.intact).filter(|(_, &i)| i).map(|(&k, _)| k);
            crate::fracture::fragments(self.bodies.len(), intact)
        } else {
            let intact = self.contacts.iter().filter(|c| c.has_intact_bond());
            crate::fracture::fragments(self.bodies.len(), intact.map(|c| (c.a, c.b)))
        }
    }

    /// The body pairs of the bonds broken since the fragments were last computed, when the
    /// incremental update of [`Model::update_fragments`] applies: fragments computed before,
    /// the compact arrays and the adjacency current, and every break's block ids mapping to one
    /// body each. `None` otherwise (the full recomputation then runs).
    fn broken_ends(&mut self) -> Option<Vec<(u32, u32)>> {
        let (n, nc) = (self.bodies.len(), self.contacts.len());
        let current = self.fragment.len() == n
            && self.fragment_breaks <= self.breaks.len()
            && self.keys.len() == nc
            && self.intact.len() == nc
            && self.indexed_len == nc
            && self.adj_start.len() == n + 1
            && self.adj.len() == 2 * nc;
        if !current {
            return None;
        }
        if self.body_of_block.is_none() {
            let mut map: Vec<(u32, u32)> =
                self.bodies.iter().enumerate().map(|(i, b)| (b.block_id, i as u32)).collect();
            map.sort_unstable();
            if map.windows(2).any(|w| w[0].0 == w[1].0) {
                map.clear(); // block ids not unique: no look-up
            }
            self.body_of_block = Some(map);
        }
        let map = self.body_of_block.as_deref()?;
        let body = |id: u32| map.binary_search_by_key(&id, |e| e.0).ok().map(|k| map[k].1);
        self.breaks[self.fragment_breaks..].iter().map(|r| Some((body(r.a)?, body(r.b)?))).collect()
    }

    /// After a fragment split: append contacts for the swept pairs that were inside one fragment
    /// and are not any more (fragments only split, bonds never re-form). Appending keeps the
    /// list's order deterministic; it is sorted again at the next sweep.
    ///
    /// Such a pair has a block in a piece that split off (the rest of the old fragment keeps
    /// one label), so where [`Model::update_fragments`] listed the pieces (`split_bodies`) only
    /// their blocks' swept pairs are tested (a per-body adjacency of the last sweep's pairs,
    /// built at the first split after it), in the sweep's order: the same pairs as filtering
    /// all of them. The contact index is then extended for the appended pairs
    /// ([`Model::append_index`]) instead of rebuilt.
    fn add_split_pairs(&mut self, before: &[u32]) {
        let f = &self.fragment;
        let split = |&(a, b): &(u32, u32)| {
            let (a, b) = (a as usize, b as usize);
            before[a] == before[b] && f[a] != f[b]
        };
        let fresh: Vec<(u32, u32)> = match &self.split_bodies {
            Some(pieces) => {
                if self.pair_adj_of != self.broadphase_rebuilds {
                    (self.pair_start, self.pair_adj) = pair_adjacency(self.bodies.len(), &self.all_pairs);
                    self.pair_adj_of = self.broadphase_rebuilds;
                }
                let mut at: Vec<u32> = Vec::new();
                for &x in pieces {
                    let x = x as usize;
                    at.extend_from_slice(&self.pair_adj[self.pair_start[x] as usize..self.pair_start[x + 1] as usize]);
                }
                at.sort_unstable();
                at.dedup();
                at.iter().map(|&k| self.all_pairs[k as usize]).filter(split).collect()
            }
            None => self.all_pairs.iter().copied().filter(split).collect(),
        };
        if fresh.is_empty() {
            return;
        }
        // bonded pairs and still-active ones are already listed. The list is sorted by pair up to
        // the pairs appended since the last sweep (`filter_contacts` sorts it): a binary search
        // in that prefix and in a sorted copy of the short tail give the membership a sort of the
        // whole list gave (≈ 40,000 keys after fracture, at every split)
        let listed: std::borrow::Cow<[(u32, u32)]> = if self.keys.len() == self.contacts.len() {
            std::borrow::Cow::Borrowed(&self.keys[..])
        } else {
            std::borrow::Cow::Owned(self.contacts.iter().map(|c| (c.a, c.b)).collect())
        };
        let sorted = listed.windows(2).position(|w| w[0] > w[1]).map_or(listed.len(), |p| p + 1);
        let (head, tail) = listed.split_at(sorted);
        let mut tail = tail.to_vec();
        tail.sort_unstable();
        let absent: Vec<(u32, u32)> =
            fresh.into_iter().filter(|k| head.binary_search(k).is_err() && tail.binary_search(k).is_err()).collect();
        drop(listed);
        let from = self.contacts.len();
        let indexed = self.indexed_len == from && self.keys.len() == from && self.intact.len() == from;
        for (a, b) in absent {
            self.contacts.push(Contact::new(a, b));
            self.keys.push((a, b));
            self.live.push(false);
            self.intact.push(false);
            self.unbonded[a as usize] = true;
            self.unbonded[b as usize] = true;
        }
        if indexed {
            self.append_index(from);
        }
        // the appended pairs are not intact bonds and leave every earlier index where it was, so
        // the bond lanes built for the list up to `from` still hold: only the length they were
        // built for moves on (rebuilding them all at every split cost ≈ 4 M instructions per
        // fracturing step of the bonded cube, docs/bench/sim-narrow3.md)
        let lanes = &mut self.bond_lanes.generation;
        if lanes.contacts == from && lanes.sweeps == self.broadphase_rebuilds {
            lanes.contacts = self.contacts.len();
        }
    }

    /// [`Model::index_contacts`] after contacts `from..` were appended (with their keys, flags
    /// and bodies' `unbonded` marks, as [`Model::add_split_pairs`] appends them) to a list
    /// indexed up to `from`: the same arrays without a pass over the contact records. Between
    /// two index builds the list only grows and bonds only break, so the kept keys, `live`,
    /// `intact` and `unbonded` are what a rebuild derives (checked in dev-profile builds); each
    /// body's new adjacency entries have the largest contact indices, so they go at the end of
    /// its run, in contact order.
    fn append_index(&mut self, from: usize) {
        let (n, nc) = (self.bodies.len(), self.contacts.len());
        #[cfg(debug_assertions)]
        for (j, c) in self.contacts.iter().enumerate() {
            assert_eq!(self.keys[j], (c.a, c.b), "keys are stale");
            assert_eq!(self.live[j], c.bond.is_some() || c.linear.active, "live flags are stale");
            assert_eq!(self.intact[j], c.has_intact_bond(), "intact flags are stale");
            if !self.intact[j] {
                assert!(self.unbonded[c.a as usize] && self.unbonded[c.b as usize], "unbonded marks are stale");
            }
        }
        self.status.clear();
        self.status.resize(nc, 0);
        self.scatter.resize(nc, Scatter::default());
        let mut extra = vec![0u32; n + 1];
        for &(a, b) in &self.keys[from..] {
            extra[a as usize + 1] += 1;
            extra[b as usize + 1] += 1;
        }
        for i in 0..n {
            extra[i + 1] += extra[i];
        }
        let mut adj = vec![0u32; 2 * nc];
        let mut start = vec![0u32; n + 1];
        let mut fill = vec![0u32; n];
        for i in 0..n {
            let (s, e) = (self.adj_start[i] as usize, self.adj_start[i + 1] as usize);
            let at = s + extra[i] as usize;
            adj[at..at + (e - s)].copy_from_slice(&self.adj[s..e]);
            start[i] = at as u32;
            fill[i] = (at + (e - s)) as u32;
        }
        start[n] = (2 * nc) as u32;
        for (ci, &(a, b)) in self.keys.iter().enumerate().skip(from) {
            adj[fill[a as usize] as usize] = (ci as u32) << 1;
            fill[a as usize] += 1;
            adj[fill[b as usize] as usize] = ((ci as u32) << 1) | 1;
            fill[b as usize] += 1;
        }
        self.adj_start = start;
        self.adj = adj;
        self.indexed_len = nc;
    }

    /// Sort-and-sweep over the inflated boxes, then the fragment filter.
    fn rebuild_broadphase(&mut self) {
        let margin = self.margin_m;
        for i in 0..self.bodies.len() {
            if !self.box_ref[i].exact {
                self.exact_box(i);
            }
        }
        for (inf, t) in self.inflated.iter_mut().zip(&self.tight) {
            *inf = t.inflate(margin);
        }
        for i in 0..self.bodies.len() {
            let b = &self.bodies[i];
            let rb = self.shapes[i].bounding_radius_m;
            self.box_ref[i].set(&b.pose.translation.vector, &b.pose.rotation, &self.tight[i], &self.inflated[i], rb);
        }
        if self.fragment_breaks != self.breaks.len() {
            self.update_fragments();
        }
        let bodies = &self.bodies;
        let inflated = &self.inflated;
        self.all_pairs = self.pool.install(|| {
            candidate_pairs(inflated, |i, j| {
                bodies[i as usize].fix == Fix::Fixed && bodies[j as usize].fix == Fix::Fixed
            })
        });
        self.filter_contacts();
        self.needs_rebuild = false;
        self.broadphase_rebuilds += 1;
    }

    /// The contact list from the last sweep's pairs: blocks of one intact fragment move together
    /// up to elastic bond strains, so their edge- and vertex-touching unbonded neighbours carry
    /// no contact; skipping them removes ~95% of the narrow phase of a tetrahedral grain
    /// (docs/sim.md, "Contacts inside a fragment"). Bonded pairs are always kept.
    fn filter_contacts(&mut self) {
        let mut old = std::mem::take(&mut self.contacts);
        if !old.is_sorted_by_key(|c| (c.a, c.b)) {
            // sorted up to the pairs appended at fragment splits: the stable sort finds that
            // run and merges the sorted tail into it (a few moves per ~650-byte record instead
            // of the unstable sort's log n); the pairs are unique, so the order is the same
            old.sort_by_key(|c| (c.a, c.b));
        }
        self.contacts = merge_contacts_outside_fragments(old, &self.all_pairs, &self.fragment);
        self.index_contacts();
    }

    /// Re-derive the arrays aligned with `contacts` (pair keys, liveness, per-contact status and
    /// scatter records) and the body → contact adjacency, after the list changed.
    fn index_contacts(&mut self) {
        let nc = self.contacts.len();
        // one pass over the (large) contact records
        self.keys.clear();
        self.live.clear();
        self.intact.clear();
        self.unbonded.clear();
        self.unbonded.resize(self.bodies.len(), false);
        for c in &self.contacts {
            self.keys.push((c.a, c.b));
            self.live.push(c.bond.is_some() || c.linear.active);
            let intact = c.has_intact_bond();
            self.intact.push(intact);
            if !intact {
                self.unbonded[c.a as usize] = true;
                self.unbonded[c.b as usize] = true;
            }
        }
        // every contact writes its status each step before any scatter record is read, so the
        // old records can stay (no 144 B × contacts re-initialisation per list change)
        self.status.clear();
        self.status.resize(nc, 0);
        self.scatter.resize(nc, Scatter::default());
        // CSR: for each body its (contact << 1 | side) entries in contact order, side 0 = A
        let n = self.bodies.len();
        let mut count = vec![0u32; n + 1];
        for &(a, b) in &self.keys {
            count[a as usize + 1] += 1;
            count[b as usize + 1] += 1;
        }
        for i in 0..n {
            count[i + 1] += count[i];
        }
        let mut fill = count.clone();
        let mut adj = vec![0u32; 2 * nc];
        for (ci, &(a, b)) in self.keys.iter().enumerate() {
            adj[fill[a as usize] as usize] = (ci as u32) << 1;
            fill[a as usize] += 1;
            adj[fill[b as usize] as usize] = ((ci as u32) << 1) | 1;
            fill[b as usize] += 1;
        }
        self.adj_start = count;
        self.adj = adj;
        self.indexed_len = nc;
    }

    /// Evaluate every contact and wall contact at the current poses and gather forces,
    /// stiffnesses and energies.
    ///
    /// Contacts are evaluated in parallel in fixed chunks of `CHUNK` contacts; each writes its
    /// force, torques and timestep stiffness contributions into a compact `Scatter` record,
    /// and each chunk sums its energies in contact order (chunk sums then combined in order).
    /// Bodies then gather in parallel, each over its own contacts in contact order (CSR
    /// adjacency), then its walls; on one thread the chunks run in order and each chunk's records
    /// are added into its bodies' sums as it finishes (the same additions in the same order),
    /// so the gather only adds the walls. Every sum has a fixed order, so results are
    /// bit-identical whatever the thread count.
    pub fn compute_forces(&mut self) {
        self.ensure_bound_r();
        let dt = self.dt_prev_s;
        let nc = self.contacts.len();
        if self.keys.len() != nc || self.indexed_len != nc || self.intact.len() != nc {
            // the contact list was edited (split pairs appended, or from outside)
            self.index_contacts();
        }
        // the bond lanes: rebuilt (after the records took what they held) when the list, its order
        // or the linear part changed, or the scalar path runs
        #[cfg(target_arch = "x86_64")]
        let batch = self.batch_bonds && crate::bond::simd::available();
        #[cfg(not(target_arch = "x86_64"))]
        let batch = false;
        {
            let lin = if self.linear_on_bonded_faces { Some(&self.params.linear) } else { None };
            let generation = crate::bond::soa::Generation::of(nc, self.broadphase_rebuilds, lin);
            if !batch || generation != self.bond_lanes.generation {
                self.sync_contacts();
                for ch in &mut self.bond_lanes.chunks {
                    ch.valid = false;
                }
                self.bond_lanes.generation = generation;
            }
            self.bond_lanes.chunks.resize_with(nc.div_ceil(CHUNK), Default::default);
        }
        #[cfg(target_arch = "x86_64")]
        let (write_records, bond_off) = (!self.lazy_contacts, crate::bond::soa::bond_offset());
        let bodies = &self.bodies;
        let posed = &self.posed;
        let shapes = &self.shapes;
        let bound_r = &self.bound_r;
        let tight = &self.tight;
        let rotm = &self.rotm;
        let lp = self.params.linear;
        let lob = self.linear_on_bonded_faces;
        let fresh = &self.fresh;
        let view = |i: usize| BodyView {
            pose: &bodies[i].pose,
            rot: &rotm[i],
            velocity: &bodies[i].velocity,
            omega: &bodies[i].omega,
            enclosing_radius_m: shapes[i].enclosing_radius_m,
            posed: posed[i].posed(),
        };
        // One thread: the chunks in order, each chunk's scatter values added into its bodies'
        // sums right after it (still in cache), in contact order, which is the gather's order per
        // body (its contacts in contact order), so the sums have the gather's bits. A chunk of
        // intact bonds only has the kernel add them itself (`Fused::body_sums`).
        let direct = self.pool.current_num_threads() == 1;
        if direct {
            // (zero: the last gather zeroed every entry it read)
            self.acc.resize(bodies.len(), [Vector3::zeros(); 4]);
        }
        /// The bodies' sums for the kernel, or null (two threads: the records and the gather).
        #[derive(Clone, Copy)]
        struct BodySums(*mut f64);
        // SAFETY: only the one-thread loop below runs chunks with a non-null pointer
        unsafe impl Sync for BodySums {}
        unsafe impl Send for BodySums {}
        impl BodySums {
            // (a method, so that closures capture the whole `Sync` wrapper, not its field)
            fn ptr(self) -> *mut f64 {
                self.0
            }
        }
        // (one pointer for the kernel's additions and the loop's: a `&mut` to the sums taken
        // between them would invalidate the kernel's)
        let (acc_base, acc_len) = (self.acc.as_mut_ptr(), self.acc.len());
        // (read only by chunks of intact bonds only, which need `SCATTER_PACKED` themselves)
        let body_sums = BodySums(if direct { acc_base as *mut f64 } else { std::ptr::null_mut() });
        const { assert!(std::mem::size_of::<[Vector3<f64>; 4]>() == 96, "the bodies' sums are 12 f64 each") };
        let eps_rel = 1e-12;
        // status per contact: 0 = not evaluated or found separated while dead (nothing to scatter,
        // its record untouched but for the cached axis), 1 = evaluated, dead after, 3 = evaluated, live
        type ChunkArgs<'c> = (
            usize,
            (
                (
                    ((((&'c mut [Contact], &'c mut [u8]), &'c mut [bool]), &'c mut [Scatter]), &'c [(u32, u32)]),
                    &'c [bool],
                ),
                &'c mut crate::bond::soa::ChunkLanes,
            ),
        );
        let eval_chunk = |(k, ((((((cs, sts), lives), scs), kys), ints), lanes)): ChunkArgs<'_>| {
            let mut sums = ChunkSums::default();
            #[cfg(not(target_arch = "x86_64"))]
            let _ = (ints, lanes, batch);
            // intact bonds (always live): their whole bonded step first, four at a time
            // (each reads only the poses and its own record, so the order is free); their
            // energies and scatter records below, in contact order
            #[cfg(target_arch = "x86_64")]
            let mut batched = BATCH.with_borrow_mut(std::mem::take);
            #[cfg(target_arch = "x86_64")]
            if batch {
                let (sel, out) = (&mut batched.0, &mut batched.1);
                sel.clear();
                // from the compact flags (kept in step with breaks and appended pairs), not
                // the ~650-byte records: reading one byte of each record was a cache miss
                // per contact, ~1/3 of this closure's time after fracture
                if ints.iter().zip(lives.iter()).all(|(&int, &live)| int && live) {
                    // every contact a live intact bond (an intact fragment): all of them
                    debug_assert!(
                        cs.iter().all(|c| c.bond.as_ref().is_some_and(|b| b.is_intact())),
                        "intact flags are stale"
                    );
                    sel.extend(0..cs.len() as u32);
                } else {
                    for (j, (&int, &live)) in ints.iter().zip(lives.iter()).enumerate() {
                        debug_assert_eq!(
                            int,
                            cs[j].bond.as_ref().is_some_and(|b| b.is_intact()),
                            "intact flags are stale"
                        );
                        if live && int {
                            sel.push(j as u32);
                        }
                    }
                }
                let lin = if lob { Some(&lp) } else { None };
                if !lanes.valid || lanes.sel != *sel {
                    if lanes.valid && lanes.dirty {
                        // SAFETY: AVX2 (`batch`); the lanes were built from this chunk
                        unsafe { crate::bond::simd::sync_chunk(cs, lanes, lob, bond_off) };
                    }
                    // the records are current here: the lanes start from them
                    lanes.build(cs, kys, sel, shapes, lin);
                }
                let pass = crate::bond::simd::Pass { bodies, rotm, bound_r, dt_s: dt, lob: lin };
                // SAFETY: AVX2 is available (`batch`); the lanes were built from `cs` for
                // its intact bonds `sel` (valid body indices).
                let direct = if SCATTER_PACKED { Some(scs.as_mut_ptr() as *mut u8) } else { None };
                // a chunk of intact bonds only (an intact fragment: the usual case before
                // fracture): every contact is live and batched in contact order, so the
                // kernel adds the energy sums itself (the same additions, same order)
                let all = sel.len() == cs.len() && SCATTER_PACKED;
                let mut fused = crate::bond::simd::Fused {
                    acc: [sums.strain, sums.bond_strain, sums.slip, sums.residual],
                    broke: &mut sums.broke,
                    base: (k * CHUNK) as u32,
                    body_sums: body_sums.ptr(),
                };
                let into = if all { Some(&mut fused) } else { None };
                let broke = unsafe {
                    crate::bond::simd::step_bonds(cs, lanes, &pass, out, direct, write_records, bond_off, into)
                };
                let fused_acc = fused.acc;
                if broke {
                    // the chunk's intact bonds change: its records take the lanes' state,
                    // the lanes are rebuilt next step
                    if !write_records {
                        // SAFETY: as above
                        unsafe { crate::bond::simd::sync_chunk(cs, lanes, lob, bond_off) };
                    }
                    lanes.valid = false;
                }
                lanes.dirty = !write_records && !broke;
                // (the chunk of intact bonds only: nothing left of the walk below but its flags)
                if all {
                    let base = k * CHUNK;
                    sums.summed = !body_sums.ptr().is_null();
                    [sums.strain, sums.bond_strain, sums.slip, sums.residual] = fused_acc;
                    sums.evaluated += cs.len() as u64;
                    sums.hits.extend(base as u32..(base + cs.len()) as u32);
                    sts.fill(3);
                    BATCH.with_borrow_mut(|b| *b = batched);
                    return sums;
                }
            }
            #[cfg(target_arch = "x86_64")]
            let mut next_batched = 0;
            // the contacts to visit, from the compact flags and keys in one tight pass: live
            // ones and dead candidates whose tight boxes overlap. Every other one is a far
            // dead candidate (most of the list: the broad phase's margin): status 0, its
            // record untouched, as the visit would leave it
            // clipping buffers for the general polyhedron path, per chunk (two tetrahedra
            // never touch them, and an unused `Scratch` holds no allocation: no
            // thread-local look-up per evaluated pair)
            let mut scratch = crate::geom::Scratch::default();
            const { assert!(CHUNK <= 1 << 16, "contact indices within a chunk are u16") };
            let mut todo = [0u16; CHUNK];
            let nt = crate::contact::scan_near(lives, kys, tight, &mut todo);
            sts.fill(0);
            for &j in &todo[..nt] {
                let j = j as usize;
                let (c, st, live, sc) = (&mut cs[j], &mut sts[j], &mut lives[j], &mut scs[j]);
                let (a, b) = (kys[j].0 as usize, kys[j].1 as usize);
                debug_assert_eq!((c.a as usize, c.b as usize), (a, b), "contact keys are stale");
                sums.evaluated += 1;
                #[cfg(target_arch = "x86_64")]
                if batch && batched.0.get(next_batched) == Some(&(j as u32)) {
                    let r = &batched.1[next_batched];
                    next_batched += 1;
                    if let Some(x) = batched_bond_sums(r, lob, &mut sums, k * CHUNK + j) {
                        *sc = x;
                    }
                    *st = 3;
                    sums.hits.push((k * CHUNK + j) as u32);
                    *live = true;
                    continue;
                }
                let bonded_intact = c.bond.as_ref().is_some_and(|b| b.is_intact());
                if bonded_intact {
                    let lin = if lob { Some(&lp) } else { None };
                    *sc = bond_step(c, a, b, bodies, rotm, shapes, dt, lin, &mut sums, k * CHUNK + j);
                    *st = 3;
                    sums.hits.push((k * CHUNK + j) as u32);
                    *live = true;
                    continue;
                }
                if !bonded_intact && !c.linear.active {
                    // dead pair: only a separation test, no writes unless it now penetrates
                    debug_assert!(fresh[a] && fresh[b], "pose cache of an unbonded pair is stale");
                    let eps = eps_rel * shapes[a].enclosing_radius_m.min(shapes[b].enclosing_radius_m);
                    let separated =
                        crate::geom::penetration_cached(&posed[a].posed(), &posed[b].posed(), eps, &mut c.sep_axis)
                            .is_none();
                    if separated {
                        *st = 0;
                        continue;
                    }
                    evaluate(c, &view(a), &view(b), &lp, lob, dt, &mut scratch);
                } else if !bonded_intact && !tight[a].overlaps(&tight[b]) {
                    c.out = Default::default();
                    c.out.residual_j = c.linear.deactivate();
                } else {
                    debug_assert!(fresh[a] && fresh[b], "pose cache of an unbonded pair is stale");
                    evaluate(c, &view(a), &view(b), &lp, lob, dt, &mut scratch);
                }
                *st = if c.bond.is_some() || c.linear.active { 3 } else { 1 };
                *live = *st == 3;
                sums.hits.push((k * CHUNK + j) as u32);
                let o = &c.out;
                sums.slip += o.slip_j;
                sums.residual += o.residual_j;
                sums.strain += c.linear.strain_energy_j();
                if let Some(bd) = &c.bond {
                    sums.bond_strain += bd.strain_energy_j();
                }
                if let Some(ev) = o.broke {
                    sums.broke.push(((k * CHUNK + j) as u32, ev));
                }
                *sc = if o.k_normal == 0.0 && o.force_on_b == Vector3::zeros() {
                    Scatter::default()
                } else {
                    let kt = gersh(&c.linear.normal, o.k_normal, o.k_shear);
                    let kmax = o.k_normal.max(o.k_shear);
                    let point = c.linear.point;
                    let ra = point - bodies[a].position();
                    let rb = point - bodies[b].position();
                    Scatter {
                        force_on_b: o.force_on_b,
                        torque_on_a: o.torque_on_a,
                        torque_on_b: o.torque_on_b,
                        k_tr: kt,
                        k_rot_a: rot_k(&ra, kmax, shapes[a].bounding_radius_m) + Vector3::repeat(o.k_rot),
                        k_rot_b: rot_k(&rb, kmax, shapes[b].bounding_radius_m) + Vector3::repeat(o.k_rot),
                    }
                };
            }
            #[cfg(target_arch = "x86_64")]
            BATCH.with_borrow_mut(|b| *b = batched);
            sums
        };
        let chunks: Vec<ChunkSums> = if direct {
            // one chunk's records, reused (the whole list's would be written and read back
            // from memory: 144 bytes per contact)
            let local = &mut self.scatter_chunk;
            local.resize(CHUNK, Scatter::default());
            let mut out = Vec::with_capacity(nc.div_ceil(CHUNK));
            for (k, (((((cs, sts), lives), kys), ints), lanes)) in self
                .contacts
                .chunks_mut(CHUNK)
                .zip(self.status.chunks_mut(CHUNK))
                .zip(self.live.chunks_mut(CHUNK))
                .zip(self.keys.chunks(CHUNK))
                .zip(self.intact.chunks(CHUNK))
                .zip(self.bond_lanes.chunks.iter_mut())
                .enumerate()
            {
                let scs = &mut local[..cs.len()];
                let sums = eval_chunk((k, ((((((cs, sts), lives), &mut *scs), kys), ints), lanes)));
                if !sums.summed {
                    // SAFETY: `acc_base` is `self.acc`'s buffer of `acc_len` entries, neither
                    // resized nor borrowed otherwise in this loop; the kernel's additions through
                    // the same pointer are done
                    let acc = unsafe { std::slice::from_raw_parts_mut(acc_base, acc_len) };
                    add_chunk_scatter(acc, &sums.hits, k * CHUNK, scs, kys);
                }
                out.push(sums);
            }
            out
        } else {
            self.pool.install(|| {
                self.contacts
                    .par_chunks_mut(CHUNK)
                    .zip(self.status.par_chunks_mut(CHUNK))
                    .zip(self.live.par_chunks_mut(CHUNK))
                    .zip(self.scatter.par_chunks_mut(CHUNK))
                    .zip(self.keys.par_chunks(CHUNK))
                    .zip(self.intact.par_chunks(CHUNK))
                    .zip(self.bond_lanes.chunks.par_iter_mut())
                    .enumerate()
                    .map(eval_chunk)
                    .collect()
            })
        };
        self.wall_pass(dt);
        self.gather(&chunks, direct);
        let nw = self.walls.len();
        let mut strain = 0.0;
        let mut bond_strain = 0.0;
        let mut slip = 0.0;
        let mut residual = 0.0;
        let mut evaluated_all = 0u64;
        for c in &chunks {
            strain += c.strain;
            bond_strain += c.bond_strain;
            slip += c.slip;
            residual += c.residual;
            evaluated_all += c.evaluated;
        }
        for w in self.wall_force.iter_mut() {
            *w = Vector3::zeros();
        }
        if nw > 0 {
            // only the blocks with a live pair (`wall_any`, kept by the wall pass): the others add
            // nothing, and skipping them keeps the order of the additions
            for (i, _) in self.wall_any.iter().enumerate().filter(|(_, &any)| any) {
                let r = i * nw..(i + 1) * nw;
                let (st, out, live) = (&self.wall_states[r.clone()], &self.wall_out[r.clone()], &self.wall_live[r]);
                for k in 0..nw {
                    if !live[k] {
                        continue; // default output, inactive state: adds nothing
                    }
                    let o = &out[k];
                    residual += o.residual_j;
                    if o.k_normal == 0.0 {
                        continue;
                    }
                    strain += st[k].strain_energy_j();
                    slip += o.slip_j;
                    self.wall_force[k] += o.force_on_block;
                }
            }
        }
        // bond breaks, in contact order
        for &(ci, ev) in chunks.iter().flat_map(|c| c.broke.iter()) {
            let c = &self.contacts[ci as usize];
            // the pair goes through the narrow phase from the next step on
            if let Some(x) = self.intact.get_mut(ci as usize) {
                *x = false;
            }
            self.unbonded[c.a as usize] = true;
            self.unbonded[c.b as usize] = true;
            {
                let area = c.bond.as_ref().map(|b| b.face_area_m2()).unwrap_or(0.0);
                self.energy.broken_bond_j += ev.released_energy_j;
                self.breaks.push(BreakRecord {
                    step: self.step,
                    time_s: self.time_s,
                    a: self.bodies[c.a as usize].block_id,
                    b: self.bodies[c.b as usize].block_id,
                    grain: self.bodies[c.a as usize].grain,
                    mode: ev.mode,
                    area_m2: area,
                    point: ev.point,
                    released_energy_j: ev.released_energy_j,
                });
            }
        }
        self.contact_steps += evaluated_all;
        self.energy.strain_j = strain;
        self.energy.bond_strain_j = bond_strain;
        self.energy.slip_j += slip;
        self.energy.contact_residual_j += residual;
        if !self.initial_recorded {
            self.energy.kinetic_j = self.bodies.iter().map(|b| b.kinetic_energy_j()).sum();
            self.energy.initial_j = self.energy.kinetic_j + strain + bond_strain;
            self.initial_recorded = true;
        }
    }

    /// Block–wall contacts of every block at the current poses (part of
    /// [`Model::compute_forces`]; kept out of line so that profiles show it).
    #[inline(never)]
    fn wall_pass(&mut self, dt: f64) {
        let (bodies, shapes, posed, rotm, tet, fresh) =
            (&self.bodies, &self.shapes, &self.posed, &self.rotm, &self.tet, &self.fresh);
        let nw = self.walls.len();
        if nw > 0 {
            let walls = &self.walls;
            // The blocks to visit: with the reach masks of the integration pass (the same `is_far`
            // test at the same poses and wall positions), only those in reach of a wall or with a
            // live pair; every other block's pairs are far and not live, which the loop below
            // skips untouched anyway.
            let near = &self.wall_near;
            let use_near = self.wall_reach_masks
                && self.wall_near_valid
                && near.len() == bodies.len()
                && self.wall_near_shapes.len() == nw
                && walls.iter().zip(&self.wall_near_shapes).all(|(w, s)| w.shape == *s);
            // the blocks to visit, in body order
            let mut todo: Vec<u32> = Vec::with_capacity(self.wall_todo_len);
            let any_of = &self.wall_any;
            if use_near {
                todo.extend((0..bodies.len() as u32).filter(|&i| near[i as usize] != 0 || any_of[i as usize]));
            } else {
                todo.extend(0..bodies.len() as u32);
            }
            self.wall_todo_len = todo.len();
            /// The block–wall pair arrays as the workers share them: each worker touches only the
            /// pairs of its own block (or, in the plate lanes, its own pairs), and `todo` lists
            /// each block once, so the ranges are disjoint.
            struct Pairs {
                st: *mut LinearState,
                out: *mut WallOut,
                live: *mut bool,
                nw: usize,
                n: usize,
            }
            // SAFETY: the pointers are only dereferenced through `Pairs::of` and `Pairs::one`, for
            // distinct blocks or pairs
            unsafe impl Sync for Pairs {}
            impl Pairs {
                /// Block `i`'s pairs. SAFETY: no other reference to block `i`'s pairs is live.
                #[allow(clippy::mut_from_ref)]
                #[inline(always)]
                unsafe fn of(&self, i: usize) -> (&mut [LinearState], &mut [WallOut], &mut [bool]) {
                    assert!(i < self.n, "wall pass block out of range");
                    let (a, nw) = (i * self.nw, self.nw);
                    (
                        std::slice::from_raw_parts_mut(self.st.add(a), nw),
                        std::slice::from_raw_parts_mut(self.out.add(a), nw),
                        std::slice::from_raw_parts_mut(self.live.add(a), nw),
                    )
                }
                /// Block `i`'s pair with wall `k`. SAFETY: no other reference to it is live.
                #[allow(clippy::mut_from_ref)]
                #[inline(always)]
                unsafe fn one(&self, i: usize, k: usize) -> (&mut LinearState, &mut WallOut, &mut bool) {
                    assert!(i < self.n && k < self.nw, "wall pass pair out of range");
                    let a = i * self.nw + k;
                    (&mut *self.st.add(a), &mut *self.out.add(a), &mut *self.live.add(a))
                }
            }
            let n = bodies.len();
            assert!(
                self.wall_states.len() == n * nw
                    && self.wall_out.len() == n * nw
                    && self.wall_live.len() == n * nw
                    && self.wall_any.len() == n,
                "block–wall pair arrays out of step with the bodies"
            );
            let pairs = Pairs {
                st: self.wall_states.as_mut_ptr(),
                out: self.wall_out.as_mut_ptr(),
                live: self.wall_live.as_mut_ptr(),
                nw,
                n,
            };
            let pairs = &pairs;
            // the plate lanes' (block, wall) pairs (a buffer kept between steps)
            let mut jobs = std::mem::take(&mut self.plate_jobs);
            // with the reach masks: a wall is far exactly when its bit is clear (the same
            // `is_far` test at the same poses and wall positions)
            let far_of = |i: usize, k: usize, w: &Wall| {
                if use_near {
                    near[i] & (1 << k) == 0
                } else {
                    w.is_far(&bodies[i].position(), shapes[i].bounding_radius_m)
                }
            };
            // a tetrahedron's pair with a plate in reach goes to the plate lanes (four at a time)
            #[cfg(target_arch = "x86_64")]
            let lanes = crate::plate::lanes_available();
            #[cfg(not(target_arch = "x86_64"))]
            let lanes = false;
            let to_lanes =
                |i: usize, w: &Wall| lanes && tet[i] && matches!(w.shape, crate::wall::WallShape::Plane { .. });
            let tet_pose = |i: usize| crate::plate::TetPose {
                verts: &shapes[i].verts,
                rotation: &rotm[i],
                centroid: bodies[i].position(),
                velocity: bodies[i].velocity,
                omega: bodies[i].omega,
                enclosing_radius_m: shapes[i].enclosing_radius_m,
            };
            // One serial pass over `todo`: the plate lanes' (block, wall) pairs, and the blocks with a
            // pair for the scalar path (one in reach that the lanes do not take, or a live one out of
            // reach: none in a cube of tetrahedra between plates, whose pass then skips the parallel
            // visit of every block in reach).
            jobs.clear();
            let mut scalar = std::mem::take(&mut self.wall_scalar);
            scalar.clear();
            for &i in &todo {
                let iu = i as usize;
                let mut needs_scalar = false;
                for (k, w) in walls.iter().enumerate() {
                    let far = far_of(iu, k, w);
                    if !far && to_lanes(iu, w) {
                        jobs.push((i, k as u32));
                    } else if !far || self.wall_live[iu * nw + k] {
                        needs_scalar = true;
                    }
                }
                if needs_scalar {
                    scalar.push(i);
                }
            }
            self.pool.install(|| {
                scalar.par_iter().with_min_len(16).for_each(|&i| {
                    let i = i as usize;
                    // SAFETY: `scalar` holds distinct blocks, each visited by one worker
                    let (st, out, live) = unsafe { pairs.of(i) };
                    // the block view only for a wall in reach (most blocks have none)
                    let wb = || WallBody {
                        pose: bodies[i].pose,
                        velocity: bodies[i].velocity,
                        omega: bodies[i].omega,
                        enclosing_radius_m: shapes[i].enclosing_radius_m,
                        bounding_radius_m: shapes[i].bounding_radius_m,
                        posed: posed[i].posed(),
                    };
                    for (k, w) in walls.iter().enumerate() {
                        let far = far_of(i, k, w);
                        if far && !live[k] || !far && to_lanes(i, w) {
                            continue;
                        }
                        out[k] = if far {
                            WallOut { residual_j: st[k].deactivate(), ..WallOut::default() }
                        } else if tet[i] {
                            crate::plate::evaluate_wall_tet(&mut st[k], w, &tet_pose(i).world(), dt)
                        } else {
                            debug_assert!(fresh[i], "pose cache of a block at a wall is stale");
                            with_scratch(|s| evaluate_wall(&mut st[k], w, &wb(), dt, s))
                        };
                        live[k] = st[k].active || out[k] != WallOut::default();
                    }
                });
                #[cfg(target_arch = "x86_64")]
                if lanes {
                    // each pair's result is its own (the sums come later, in the gather), so the
                    // lanes' order is free
                    // Asks the cache for a group's blocks, vertices and pair records: they lie
                    // anywhere in a few MB, and their misses otherwise stall the lanes.
                    let prefetch = |g: &[(u32, u32)]| {
                        use std::arch::x86_64::*;
                        for &(i, k) in g {
                            let (i, k) = (i as usize, k as usize);
                            // SAFETY: addresses inside the arrays (prefetches never fault anyway)
                            unsafe {
                                let b = (&bodies[i] as *const Body).cast::<i8>();
                                _mm_prefetch::<_MM_HINT_T0>(b.add(std::mem::offset_of!(Body, pose)));
                                _mm_prefetch::<_MM_HINT_T0>(b.add(std::mem::offset_of!(Body, omega)));
                                _mm_prefetch::<_MM_HINT_T0>((&rotm[i] as *const Matrix3<f64>).cast::<i8>());
                                _mm_prefetch::<_MM_HINT_T0>(shapes[i].verts.as_ptr().cast::<i8>());
                                _mm_prefetch::<_MM_HINT_T0>(shapes[i].verts.as_ptr().cast::<i8>().add(64));
                                let st = pairs.st.add(i * nw + k).cast::<i8>();
                                _mm_prefetch::<_MM_HINT_T0>(st);
                                _mm_prefetch::<_MM_HINT_T0>(st.add(64));
                                _mm_prefetch::<_MM_HINT_T0>(pairs.out.add(i * nw + k).cast::<i8>());
                            }
                        }
                    };
                    // one group's references, their buffers made once per worker task (not per chunk)
                    let bufs = || (Vec::with_capacity(4), Vec::with_capacity(4), Vec::with_capacity(4));
                    jobs.par_chunks(64).for_each_init(bufs, |(sts, outs, ws), c| {
                        prefetch(&c[..c.len().min(4)]);
                        for (gi, g) in c.chunks(4).enumerate() {
                            prefetch(c.get(4 * gi + 4..(4 * gi + 8).min(c.len())).unwrap_or(&[]));
                            sts.clear();
                            outs.clear();
                            ws.clear();
                            for &(i, k) in g {
                                // SAFETY: `jobs` holds distinct pairs, each visited by one worker
                                let (s, o, l) = unsafe { pairs.one(i as usize, k as usize) };
                                sts.push(s);
                                outs.push((o, l));
                                ws.push(&walls[k as usize]);
                            }
                            let res = crate::plate::evaluate_plates_tet4(sts, ws, |l| tet_pose(g[l].0 as usize), dt);
                            for ((o, l), (s, r)) in outs.drain(..).zip(sts.iter().zip(res)) {
                                *o = r;
                                *l = s.active || r != WallOut::default();
                            }
                        }
                    });
                }
            });
            self.plate_jobs = jobs;
            self.wall_scalar = scalar;
            // (a block not in `todo` is far from every wall with no live pair: none active)
            let mut active = 0u64;
            for &i in &todo {
                let i = i as usize;
                self.wall_any[i] = self.wall_live[i * nw..(i + 1) * nw].iter().any(|&l| l);
                active += self.wall_states[i * nw..(i + 1) * nw].iter().filter(|s| s.active).count() as u64;
            }
            self.wall_contact_steps += active;
        }
    }

    /// The per-body gather of [`Model::compute_forces`] (forces, torques, stiffness sums and the
    /// time-step candidates) from this step's scatter records and wall outputs (`direct`: the
    /// contact sums are already in [`Model::acc`], added chunk by chunk on one thread).
    #[inline(never)]
    fn gather(&mut self, chunks: &[ChunkSums], direct: bool) {
        let nw = self.walls.len();
        let shapes = &self.shapes;
        // ---- gather per body, fixed order: its contacts in contact order, then its walls ----
        // Few contacts to gather (most candidates far): a CSR over those alone, same entries in
        // the same order as `adj` filtered by status ≠ 0, so the sums are bit-identical.
        // (`direct`: the contact sums are in `acc` already, added chunk by chunk.)
        let nh: usize = chunks.iter().map(|c| c.hits.len()).sum();
        let compact = !direct && 4 * nh < self.contacts.len();
        if compact {
            let n = self.bodies.len();
            let (hs, ha) = (&mut self.hit_start, &mut self.hit_adj);
            hs.clear();
            hs.resize(n + 1, 0);
            for &ci in chunks.iter().flat_map(|c| &c.hits) {
                let (a, b) = self.keys[ci as usize];
                hs[a as usize + 1] += 1;
                hs[b as usize + 1] += 1;
            }
            for i in 0..n {
                hs[i + 1] += hs[i];
            }
            ha.clear();
            ha.resize(2 * nh, 0);
            // fill from each body's start, then shift the starts back (hs[i] ends as start of i+1)
            for &ci in chunks.iter().flat_map(|c| &c.hits) {
                let (a, b) = self.keys[ci as usize];
                ha[hs[a as usize] as usize] = ci << 1;
                hs[a as usize] += 1;
                ha[hs[b as usize] as usize] = (ci << 1) | 1;
                hs[b as usize] += 1;
            }
            for i in (0..n).rev() {
                hs[i + 1] = hs[i];
            }
            hs[0] = 0;
        }
        let (adj, adj_start) = if compact { (&self.hit_adj, &self.hit_start) } else { (&self.adj, &self.adj_start) };
        let ctx = GatherCtx {
            adj,
            adj_start,
            status: &self.status,
            scatter: &self.scatter,
            compact,
            wall_states: &self.wall_states,
            wall_out: &self.wall_out,
            wall_live: &self.wall_live,
            wall_any: &self.wall_any,
            k_floor: &self.k_floor,
            shapes,
            nw,
        };
        let mut dt_cand = std::mem::take(&mut self.dt_cand);
        dt_cand.resize(self.bodies.len(), (0.0, 0, false));
        let mut k_sums = std::mem::take(&mut self.k_sums);
        k_sums.resize(self.bodies.len(), [Vector3::zeros(); 2]);
        #[cfg(target_arch = "x86_64")]
        let avx = crate::integrate::free4_available();
        if direct {
            // from the last body back: the integration pass that follows starts at the first,
            // whose records are then the ones still in cache (each body's finish is its own)
            for (i, (((b, dc), ks), sums)) in self
                .bodies
                .iter_mut()
                .zip(dt_cand.iter_mut())
                .zip(k_sums.iter_mut())
                .zip(self.acc.iter_mut())
                .enumerate()
                .rev()
            {
                ctx.finish(i, b, dc, ks, std::mem::replace(sums, [Vector3::zeros(); 4]));
            }
            self.dt_cand = dt_cand;
            self.k_sums = k_sums;
            return;
        }
        self.pool.install(|| {
            // runs of GATHER_RUN bodies (each body's gather is independent of the others')
            const GATHER_RUN: usize = 64;
            self.bodies
                .par_chunks_mut(GATHER_RUN)
                .zip(dt_cand.par_chunks_mut(GATHER_RUN))
                .zip(k_sums.par_chunks_mut(GATHER_RUN))
                .enumerate()
                .with_min_len(4)
                .for_each(|(c, ((bs, dcs), kss))| {
                    let i0 = c * GATHER_RUN;
                    #[cfg(target_arch = "x86_64")]
                    if avx {
                        // SAFETY: AVX is present (`avx`)
                        unsafe { ctx.bodies_avx(i0, bs, dcs, kss) };
                        return;
                    }
                    for (j, ((b, dc), ks)) in bs.iter_mut().zip(dcs.iter_mut()).zip(kss.iter_mut()).enumerate() {
                        ctx.body(i0 + j, b, dc, ks);
                    }
                });
        });
        self.dt_cand = dt_cand;
        self.k_sums = k_sums;
    }

    /// Critical time step from the current contact stiffnesses (with the a-priori floor), and
    /// the step for the next advance.
    #[inline(never)]
    fn choose_dt(&mut self) {
        // the per-body candidates (Δt², 0 = translation / 1 = rotation, free) of the last gather
        let cand = &self.dt_cand;
        let any_free = cand.iter().any(|c| c.2);
        // (Δt², body, kind): the lexicographic minimum is the first smallest in body order,
        // whatever the parallel split (no square root per body)
        // (one plain pass: ~10 instructions per body, where the parallel filter–map–reduce took
        // ~60; the same minimum, which is order-free)
        let mut best = (f64::INFINITY, usize::MAX, 0u8);
        for (i, c) in cand.iter().enumerate() {
            if any_free && !c.2 {
                continue;
            }
            let y = (c.0, i, c.1);
            if (y.0, y.1, y.2) < (best.0, best.1, best.2) || best.0.is_nan() {
                best = y;
            }
        }
        // the description only when the limiting block or kind changed (no string per step)
        if (best.1, best.2) != self.dt_limit_key || self.dt_limit.is_empty() {
            self.dt_limit = if best.1 == usize::MAX {
                String::from("no free block")
            } else {
                let kind = if best.2 == 0 { "translation" } else { "rotation" };
                format!("{kind} of block {}", self.bodies[best.1].block_id)
            };
            self.dt_limit_key = (best.1, best.2);
        }
        self.dt_critical_s = if best.1 == usize::MAX { f64::INFINITY } else { best.0.sqrt() };
        let auto = self.params.dt_factor * self.dt_critical_s;
        self.dt_s = match self.params.fixed_dt_s {
            Some(dt) => dt,
            None if self.dt_s > 0.0 => auto.min(self.dt_s * 1.05),
            None => auto,
        };
    }

    /// Kick, damp, drift every body; move the walls; account energies. The very first kick
    /// is a half kick, turning the initial velocities v⁰ into v^{½} (velocity Verlet start).
    /// Each moved body's caches are refreshed in the same pass (one sweep over the bodies
    /// instead of two); returns whether a tight box left its inflated box (for
    /// [`Model::after_caches`]).
    #[inline(never)]
    fn integrate(&mut self) -> bool {
        let dt = self.dt_s;
        let h = if self.step == 0 { 0.5 * dt } else { dt };
        let alpha = self.params.damping;
        let g = self.params.gravity;
        // per-body (damping, body work, boundary work of prescribed bodies, kinetic, half-step
        // contact work −½ F_c·Δx − ½ T_c·Δθ over the coming drift)
        let mut per = std::mem::take(&mut self.per_body);
        per.resize(self.bodies.len(), [0.0; 5]);
        // the walls move first: the caches of the moved bodies (same pass) test them
        for w in self.walls.iter_mut() {
            w.advance(dt);
        }
        self.ensure_bound_r();
        let ctx = CacheCtx {
            shapes: &self.shapes,
            bound_r: &self.bound_r,
            inflated: &self.inflated,
            walls: &self.walls,
            unbonded: &self.unbonded,
            tet: &self.tet,
        };
        let simd = crate::integrate::free4_available();
        let wide = simd && crate::integrate::free8_available();
        // the plates' planes for the reach masks (at most 8 walls are masked)
        let planes: Vec<Option<(Point3<f64>, Vector3<f64>)>> = self
            .walls
            .iter()
            .take(8)
            .map(|w| match w.shape {
                crate::wall::WallShape::Plane { point, normal } => Some((point, normal)),
                crate::wall::WallShape::Cylinder { .. } => None,
            })
            .collect();
        // the plates among them for the lane kernel's reach tests, and the other masked walls
        let lane_planes: Vec<(u8, Point3<f64>, Vector3<f64>)> =
            planes.iter().enumerate().filter_map(|(k, pl)| pl.map(|(p, n)| (k as u8, p, n))).collect();
        let other_walls: Vec<usize> = (0..planes.len()).filter(|&k| planes[k].is_none()).collect();
        // groups of four bodies: four free ones go through the lane kernel (the same bits as
        // `integrate_body`, and its reach masks and speed test those of the loop below), any
        // other group body by body
        // one rayon item per run of INTEGRATE_RUN bodies (16 groups), not per group: the
        // producer's split and the zipped iterator's step are paid once per run (the gather's runs,
        // docs/bench/sim-bodysoa.md); the OR and the minimum index are order-free
        // one group of four bodies (index gi): whether a box left its inflated box, and the first
        // body too fast for the watchdog (usize::MAX: none)
        let group = |gi: usize,
                     bs: &mut [Body],
                     es: &mut [[f64; 5]],
                     ps: &mut [PosedBuf],
                     ts: &mut [Aabb],
                     rms: &mut [Matrix3<f64>],
                     frs: &mut [bool],
                     brs: &mut [BoxRef],
                     nears: &mut [u8],
                     done: Option<crate::integrate::LaneFlags<4>>|
         -> (bool, usize) {
            // per body: its new ω and rotation matrix are already set (by the lane kernel)
            let mut pre = [false; 4];
            let mut flags = crate::integrate::LaneFlags { near: [0; 4], fast: 0 };
            let lanes = simd && bs.len() == 4 && bs.iter().all(|b| b.fix == Fix::Free);
            if let Some(f) = done {
                // the eight-lane kernel has kicked and drifted these four
                flags = f;
                pre = [true; 4];
            } else if let (true, Ok(b4), Ok(e4), Ok(r4)) = (
                lanes,
                <&mut [Body; 4]>::try_from(&mut *bs),
                <&mut [[f64; 5]; 4]>::try_from(&mut *es),
                <&mut [Matrix3<f64>; 4]>::try_from(&mut *rms),
            ) {
                let r = |l: usize| ctx.bound_r[4 * gi + l];
                let tests = crate::integrate::LaneTests { planes: &lane_planes, radius_m: [r(0), r(1), r(2), r(3)] };
                flags = crate::integrate::kick_drift_free4(b4, e4, r4, dt, h, alpha, &g, &tests);
                pre = [true; 4];
            } else {
                for (b, e) in bs.iter_mut().zip(es.iter_mut()) {
                    integrate_body(b, e, dt, h, alpha, g);
                }
            }
            let mut out = (false, usize::MAX);
            for (l, ((((((b, p), t), rm), fr), br), near)) in
                bs.iter_mut().zip(ps).zip(ts).zip(rms).zip(frs).zip(brs).zip(nears).enumerate()
            {
                let i = 4 * gi + l;
                // the walls this block's sphere reaches (for the next wall pass)
                let (x, r) = (b.position(), ctx.bound_r[i]);
                let fast = if pre[l] {
                    // the lane kernel tested the plates and the speed
                    let mut m = flags.near[l];
                    for &k in &other_walls {
                        if !ctx.walls[k].is_far(&x, r) {
                            m |= 1 << k;
                        }
                    }
                    *near = m;
                    flags.fast & (1 << l) != 0
                } else {
                    let mut m = 0u8;
                    for (k, (w, pl)) in ctx.walls.iter().zip(&planes).enumerate() {
                        // a plate's `is_far` with its plane at hand (the same arithmetic)
                        let far = match pl {
                            Some((p, n)) => n.dot(&(x - p)) > r,
                            None => w.is_far(&x, r),
                        };
                        if !far {
                            m |= 1 << k;
                        }
                    }
                    *near = m;
                    // the watchdog's velocity test, here where the new velocity is at hand
                    let lim = 0.2 * r;
                    b.is_free() && b.velocity.norm_squared() * dt * dt > lim * lim
                };
                out.0 |= ctx.body(i, b, p, t, rm, fr, br, pre[l]);
                if fast && out.1 == usize::MAX {
                    out.1 = i;
                }
            }
            out
        };
        const INTEGRATE_RUN: usize = 64;
        let any_out = self.pool.install(|| {
            self.bodies
                .par_chunks_mut(INTEGRATE_RUN)
                .zip(per.par_chunks_mut(INTEGRATE_RUN))
                .zip(self.posed.par_chunks_mut(INTEGRATE_RUN))
                .zip(self.tight.par_chunks_mut(INTEGRATE_RUN))
                .zip(self.rotm.par_chunks_mut(INTEGRATE_RUN))
                .zip(self.fresh.par_chunks_mut(INTEGRATE_RUN))
                .zip(self.box_ref.par_chunks_mut(INTEGRATE_RUN))
                .zip(self.wall_near.par_chunks_mut(INTEGRATE_RUN))
                .enumerate()
                .map(|(ri, (((((((bs, es), ps), ts), rms), frs), brs), nears))| {
                    // eight free bodies at a time in AVX-512 registers where the CPU has them
                    // (the same bits as two groups of four), then each four's caches
                    bs.chunks_mut(8)
                        .zip(es.chunks_mut(8))
                        .zip(ps.chunks_mut(8))
                        .zip(ts.chunks_mut(8))
                        .zip(rms.chunks_mut(8))
                        .zip(frs.chunks_mut(8))
                        .zip(brs.chunks_mut(8))
                        .zip(nears.chunks_mut(8))
                        .enumerate()
                        .map(|(g8, (((((((bs, es), ps), ts), rms), frs), brs), nears))| {
                            let i0 = ri * INTEGRATE_RUN + 8 * g8;
                            let mut done = [None, None];
                            if let (true, Ok(b8), Ok(e8), Ok(r8)) = (
                                wide && bs.iter().all(|b| b.fix == Fix::Free),
                                <&mut [Body; 8]>::try_from(&mut *bs),
                                <&mut [[f64; 5]; 8]>::try_from(&mut *es),
                                <&mut [Matrix3<f64>; 8]>::try_from(&mut *rms),
                            ) {
                                let tests = crate::integrate::LaneTests {
                                    planes: &lane_planes,
                                    radius_m: std::array::from_fn(|l| ctx.bound_r[i0 + l]),
                                };
                                let f = crate::integrate::kick_drift_free8(b8, e8, r8, dt, h, alpha, &g, &tests);
                                let half = |k: usize| crate::integrate::LaneFlags {
                                    near: std::array::from_fn(|l| f.near[4 * k + l]),
                                    fast: (f.fast >> (4 * k)) & 0xf,
                                };
                                done = [Some(half(0)), Some(half(1))];
                            }
                            bs.chunks_mut(4)
                                .zip(es.chunks_mut(4))
                                .zip(ps.chunks_mut(4))
                                .zip(ts.chunks_mut(4))
                                .zip(rms.chunks_mut(4))
                                .zip(frs.chunks_mut(4))
                                .zip(brs.chunks_mut(4))
                                .zip(nears.chunks_mut(4))
                                .zip(done)
                                .enumerate()
                                .map(|(k, ((((((((bs, es), ps), ts), rms), frs), brs), nears), done))| {
                                    group(i0 / 4 + k, bs, es, ps, ts, rms, frs, brs, nears, done)
                                })
                                .fold((false, usize::MAX), |x, y| (x.0 || y.0, x.1.min(y.1)))
                        })
                        .fold((false, usize::MAX), |x, y| (x.0 || y.0, x.1.min(y.1)))
                })
                .reduce(|| (false, usize::MAX), |x, y| (x.0 || y.0, x.1.min(y.1)))
        });
        let (any_out, first_fast) = any_out;
        self.wall_near_valid = self.walls.len() <= 8;
        self.wall_near_shapes.clear();
        self.wall_near_shapes.extend(self.walls.iter().map(|w| w.shape));
        self.first_fast = (first_fast != usize::MAX).then_some(first_fast);
        let mut damp = 0.0;
        let mut body_w = 0.0;
        let mut bound = 0.0;
        let mut ke = 0.0;
        let mut half = 0.0;
        for e in &per {
            damp += e[0];
            body_w += e[1];
            bound += e[2];
            ke += e[3];
            half += e[4];
        }
        self.per_body = per;
        for (w, f) in self.walls.iter().zip(&self.wall_force) {
            bound += f.dot(&w.velocity) * dt;
            half += 0.5 * f.dot(&w.velocity) * dt;
        }
        self.energy.damping_j += damp;
        self.energy.body_work_j += body_w;
        self.energy.boundary_work_j += bound;
        self.energy.kinetic_j = ke;
        // Strain energy at the kinetic energy's time level t+½: the contacts' stored energy at x^t
        // plus the work their forces F^t take over the first half of the coming drift. Kinetic
        // energy (mid-step velocities) and boundary work (F^t·v_w Δt) already reach t+½; without
        // this term the balance lags by ½ F^t·Δu per contact, which is the whole error of a fast
        // monotonic load (docs/sim.md §6).
        self.energy.strain_j += half;
        self.half_step_j = half;
        any_out
    }

    /// Runs `f` on a thread of the model's pool, so that the [`Model::step`] calls inside it run
    /// inline instead of each handing the step to the pool and waiting for it: a run of short
    /// steps then pays one hand-off instead of one per step, and on one thread no second thread
    /// spins between steps.
    pub fn in_pool<R: Send>(&mut self, f: impl FnOnce(&mut Model) -> R + Send) -> R {
        let pool = std::sync::Arc::clone(&self.pool);
        pool.install(|| f(self))
    }

    /// One explicit cycle. Fails with [`SimError::Unstable`] when the motion blows up.
    pub fn step(&mut self) -> Result<(), SimError> {
        self.in_pool(Model::step_in_pool)
    }

    /// [`Model::step`] on a thread of the model's pool (the inner `install` calls run inline).
    fn step_in_pool(&mut self) -> Result<(), SimError> {
        self.compute_forces();
        self.choose_dt();
        let any_out = self.integrate();
        self.dt_prev_s = self.dt_s;
        self.time_s += self.dt_s;
        self.step += 1;
        self.after_caches(any_out);
        self.watchdog()
    }

    #[inline(never)]
    fn watchdog(&mut self) -> Result<(), SimError> {
        self.input_peak_j = self.input_peak_j.max(self.energy.input_j());
        let unstable = |reason: String| SimError::Unstable {
            step: self.step,
            time_s: self.time_s,
            dt_s: self.dt_s,
            dt_factor: if self.dt_critical_s > 0.0 { self.dt_s / self.dt_critical_s } else { f64::NAN },
            reason,
        };
        let e = &self.energy;
        if !e.kinetic_j.is_finite() || !e.strain_j.is_finite() || !e.bond_strain_j.is_finite() {
            return Err(unstable("the energy is not finite".into()));
        }
        // the first free block that moved more than 0.2 of its radius (found in the integration pass)
        if let Some((i, b)) = self.first_fast.map(|i| (i, &self.bodies[i])) {
            let travel = b.velocity.norm() * self.dt_s;
            return Err(unstable(format!(
                "block {} moved {:.2} of its radius in one step (speed {:.3e} m/s)",
                b.block_id,
                travel / self.shapes[i].bounding_radius_m,
                b.velocity.norm()
            )));
        }
        // the state at x^t, without the half-step term (in an unstable mode, F^t·Δx^{t+½} cancels
        // the strain energy, which would hide the blow-up)
        let stored = e.kinetic_j + (e.strain_j - self.half_step_j) + e.bond_strain_j;
        let input = self.input_peak_j;
        if self.step > 2 && input > 0.0 && stored > self.watchdog_energy_factor * input {
            return Err(unstable(format!(
                "the stored energy {stored:.3e} J exceeds the energy put in {input:.3e} J (energy blow-up)"
            )));
        }
        Ok(())
    }

    /// Stiffness sums of body `i` used by the time step (translational N/m per world axis,
    /// rotational N m/rad per world axis), as gathered by the last force evaluation.
    pub fn stiffness_sums(&self, i: usize) -> (Vector3<f64>, Vector3<f64>) {
        self.k_sums.get(i).map_or((Vector3::zeros(), Vector3::zeros()), |k| (k[0], k[1]))
    }

    /// Contact counts at the current step.
    pub fn counts(&self) -> ContactCounts {
        let mut c = ContactCounts::default();
        for k in &self.contacts {
            c.active_linear += k.linear.active as usize;
            if let Some(b) = &k.bond {
                if b.is_intact() {
                    c.intact_bonds += 1;
                } else {
                    c.broken_bonds += 1;
                }
            }
        }
        c.wall_active = self.wall_states.iter().filter(|s| s.active).count();
        c
    }

    /// Index of the first wall with this role.
    pub fn wall_index(&self, role: WallRole) -> Option<usize> {
        self.walls.iter().position(|w| w.role == role)
    }

    /// Compressive force the blocks exert on a wall along its normal, N (> 0 = pushed).
    pub fn wall_normal_force_n(&self, k: usize) -> f64 {
        match self.walls[k].shape {
            crate::wall::WallShape::Plane { normal, .. } => normal.dot(&self.wall_force[k]),
            crate::wall::WallShape::Cylinder { .. } => self.wall_force[k].norm(),
        }
    }

    /// Translate a wall by `d` (e.g. to bring a plate into contact), keeping the energy books.
    pub fn translate_wall(&mut self, k: usize, d: Vector3<f64>) {
        let w = &mut self.walls[k];
        let v = w.velocity;
        w.velocity = d;
        w.advance(1.0);
        w.velocity = v;
        for i in 0..self.bodies.len() {
            self.energy.contact_residual_j += self.wall_states[i * self.walls.len() + k].deactivate();
        }
    }

    /// Smallest signed distance of any block vertex to wall `k` (< 0 = penetration), and the block.
    pub fn wall_clearance(&self, k: usize) -> (f64, Option<u32>) {
        let mut best = (f64::INFINITY, None);
        let mut verts = Vec::new();
        for i in 0..self.bodies.len() {
            if !self.bodies[i].is_free() {
                continue;
            }
            verts.clear();
            verts.extend(self.world_vertices(i));
            let (_, _, d) = self.walls[k].local_plane(&verts);
            if d < best.0 {
                best = (d, Some(self.bodies[i].block_id));
            }
        }
        best
    }

    /// Mean unbalanced force over mean contact force magnitude (PFC's average ratio).
    pub fn unbalanced_force_ratio(&self) -> f64 {
        let g = self.params.gravity;
        let mut unbal = 0.0;
        let mut nfree = 0usize;
        for b in self.bodies.iter().filter(|b| b.is_free()) {
            unbal += (b.force + g * b.mass_kg).norm();
            nfree += 1;
        }
        let mut cf = 0.0;
        let mut nc = 0usize;
        for c in &self.contacts {
            let f = c.out.force_on_b.norm();
            if f > 0.0 {
                cf += f;
                nc += 1;
            }
        }
        for (w, o) in self.wall_states.iter().zip(&self.wall_out) {
            if w.active {
                cf += o.force_on_block.norm();
                nc += 1;
            }
        }
        if nfree == 0 {
            return 0.0;
        }
        if nc == 0 || cf == 0.0 {
            return f64::INFINITY;
        }
        (unbal / nfree as f64) / (cf / nc as f64)
    }

    /// Largest initial penetration between blocks of different grains: (depth, a, b).
    pub fn deepest_intergrain_overlap(&self) -> Option<(f64, usize, usize)> {
        self.contacts
            .iter()
            .filter(|c| c.linear.active && self.bodies[c.a as usize].grain != self.bodies[c.b as usize].grain)
            .map(|c| (c.linear.overlap_m, c.a as usize, c.b as usize))
            .max_by(|x, y| x.0.total_cmp(&y.0))
    }
}

#[cfg(test)]
mod body_step_tests {
    use super::*;
    use proptest::prelude::*;

    fn bits(b: &Body) -> Vec<u64> {
        let mut v = Vec::new();
        v.extend(b.velocity.iter().map(|x| x.to_bits()));
        v.extend(b.pose.translation.vector.iter().map(|x| x.to_bits()));
        v.extend(b.pose.rotation.coords.iter().map(|x| x.to_bits()));
        v.extend(b.ang_mom_body.iter().map(|x| x.to_bits()));
        v
    }

    /// A free body from 22 numbers in [−1, 1] (`zero` forces some components to ±0, the
    /// φ = 0 and sign(v) = 0 branches); `spin` scales the angular momentum so that the free
    /// rotation's half angles cover both sides of the Taylor threshold 1e-3.
    fn body(x: &[f64], zero: u32, spin: f64) -> Body {
        let z = |k: u32, v: f64| {
            if zero & (1 << k) != 0 {
                if v < 0.0 {
                    -0.0
                } else {
                    0.0
                }
            } else {
                v
            }
        };
        let v3 = |o: usize, k: u32| Vector3::new(z(k, x[o]), z(k + 1, x[o + 1]), z(k + 2, x[o + 2]));
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(x[0] + 1.5, x[1], x[2], x[3]));
        let inertia = Vector3::new(1.0 + x[4].abs(), 1.5 + x[5].abs(), 2.0 + x[6].abs()) * 1e-6;
        Body {
            block_id: 0,
            grain: 0,
            mass_kg: 1e-3 * (1.0 + x[7].abs()),
            inertial_mass_kg: 1e-2 * (1.0 + x[8].abs()),
            inertia,
            inv_inertia: inertia.map(|i| 1.0 / i),
            pose: Isometry3::from_parts(Translation3::new(x[9], x[10], x[11]), q),
            velocity: v3(12, 0),
            ang_mom_body: v3(15, 3) * spin,
            omega: v3(18, 6) * 0.1,
            fix: Fix::Free,
            force: v3(19, 9),
            torque: v3(16, 12) * 1e-3,
        }
    }

    /// Runs `kick` on N random free bodies and checks every lane against the scalar path
    /// (`integrate_body`): state, energy terms, the new angular velocity and rotation matrix,
    /// the reach masks and the speed test.
    #[allow(clippy::too_many_arguments)]
    fn check_lanes<const N: usize>(
        xs: &[Vec<f64>],
        zeros: &[u32],
        spins: &[f64],
        radii: &[f64],
        dt: f64,
        first: bool,
        damped: bool,
        tilt: f64,
        kick: impl Fn(
            &mut [Body; N],
            &mut [[f64; 5]; N],
            &mut [Matrix3<f64>; N],
            f64,
            f64,
            f64,
            &Vector3<f64>,
            &crate::integrate::LaneTests<N>,
        ) -> crate::integrate::LaneFlags<N>,
    ) -> Result<(), TestCaseError> {
        let h = if first { 0.5 * dt } else { dt };
        let alpha = if damped { 0.7 } else { 0.0 };
        let g = Vector3::new(0.0, -0.0, -9.81);
        let mut lanes: [Body; N] = std::array::from_fn(|l| body(&xs[l], zeros[l], spins[l]));
        let mut scalar = lanes.clone();
        let mut es = [[0.0; 5]; N];
        let mut rms = [Matrix3::zeros(); N];
        // two plates (walls 0 and 2 of the masks) for the reach tests
        let planes = [
            (0u8, Point3::new(0.0, 0.0, -0.2), Vector3::z()),
            (2u8, Point3::new(0.1, 0.3, 0.5), Vector3::new(1.0, -2.0, tilt).normalize()),
        ];
        let radius_m: [f64; N] = std::array::from_fn(|l| radii[l]);
        let tests = crate::integrate::LaneTests { planes: &planes, radius_m };
        let flags = kick(&mut lanes, &mut es, &mut rms, dt, h, alpha, &g, &tests);
        for l in 0..N {
            let mut e = [0.0; 5];
            let b = &mut scalar[l];
            integrate_body(b, &mut e, dt, h, alpha, g);
            // what CacheCtx::body computes for a body the kernel did not handle
            let w = b.pose.rotation * b.ang_mom_body.component_mul(&b.inv_inertia);
            let rm = *b.pose.rotation.to_rotation_matrix().matrix();
            prop_assert_eq!(bits(&lanes[l]), bits(b), "lane {}", l);
            prop_assert_eq!(e.map(f64::to_bits), es[l].map(f64::to_bits), "energies of lane {}", l);
            prop_assert_eq!(w.map(f64::to_bits), lanes[l].omega.map(f64::to_bits), "omega of lane {}", l);
            prop_assert_eq!(rm.map(f64::to_bits), rms[l].map(f64::to_bits), "rotation matrix of lane {}", l);
            // the integration pass's scalar reach masks and speed test
            let (x, r) = (b.position(), radius_m[l]);
            let mut near = 0u8;
            for &(k, p, n) in &planes {
                if n.dot(&(x - p)) <= r || n.dot(&(x - p)).is_nan() {
                    near |= 1 << k;
                }
            }
            prop_assert_eq!(near, flags.near[l], "reach mask of lane {}", l);
            let lim = 0.2 * r;
            let fast = b.is_free() && b.velocity.norm_squared() * dt * dt > lim * lim;
            prop_assert_eq!(fast, flags.fast & (1 << l) != 0, "speed test of lane {}", l);
        }
        Ok(())
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        /// The four-lane kick–drift gives every free body the bits of the scalar path.
        #[test]
        fn free4_lanes_equal_scalar_bodies(
            xs in proptest::collection::vec(proptest::collection::vec(-1.0f64..1.0, 22), 4),
            zeros in proptest::collection::vec(0u32..(1 << 15), 4),
            spins in proptest::collection::vec(prop_oneof![Just(0.0), 1e-9f64..1e-6, 1e-4f64..1e-2], 4),
            dt in prop_oneof![1e-8f64..1e-6, 1e-4f64..1e-2],
            first in any::<bool>(),
            damped in any::<bool>(),
            radii in proptest::collection::vec(prop_oneof![1e-5f64..1e-2, 0.1f64..1.0], 4),
            tilt in -1.0f64..1.0,
        ) {
            prop_assume!(crate::integrate::free4_available());
            check_lanes::<4>(&xs, &zeros, &spins, &radii, dt, first, damped, tilt, crate::integrate::kick_drift_free4)?;
        }

        /// The eight-lane kick–drift (AVX-512) gives every free body the bits of the scalar path:
        /// a value swapped between the two halves, or a lane of the upper half left out, fails.
        #[test]
        fn free8_lanes_equal_scalar_bodies(
            xs in proptest::collection::vec(proptest::collection::vec(-1.0f64..1.0, 22), 8),
            zeros in proptest::collection::vec(0u32..(1 << 15), 8),
            spins in proptest::collection::vec(prop_oneof![Just(0.0), 1e-9f64..1e-6, 1e-4f64..1e-2], 8),
            dt in prop_oneof![1e-8f64..1e-6, 1e-4f64..1e-2],
            first in any::<bool>(),
            damped in any::<bool>(),
            radii in proptest::collection::vec(prop_oneof![1e-5f64..1e-2, 0.1f64..1.0], 8),
            tilt in -1.0f64..1.0,
        ) {
            prop_assume!(crate::integrate::free8_available());
            check_lanes::<8>(&xs, &zeros, &spins, &radii, dt, first, damped, tilt, crate::integrate::kick_drift_free8)?;
        }
    }
}
