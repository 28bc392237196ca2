//! The intact bonds' hot data as lanes of four, kept by the engine between steps (structure of
//! arrays per contact chunk): what the batched bonded step ([`super::simd`]) reads and writes,
//! with plain 256-bit loads and stores instead of gathers from the 656-byte contact records and
//! transposed stores back into them.
//!
//! Per group of four bonds ([`Group`]): the bond's constants (stiffnesses, reciprocals,
//! strengths), its body-frame geometry, its state (normal, forces, moments), the linear part's
//! state, the face's constant linear stiffnesses (computed once, with the kernel's arithmetic),
//! and the pair. (The force on B, which the record also holds, is not kept:
//! [`super::simd::sync_group`] recomputes it from the state with the kernel's operations; nor are
//! the linear part's normal, area and stiffnesses, which are the bond's normal and the face's
//! `kl`, `ksl` while the part is active and its zero defaults while not; nor the reciprocals the
//! kernel forms with the same bits (R̄/J̄, ½/K̄), nor the blocks' bounding radii, which the kernel
//! reads from the model's radius array: thirteen values per bond fewer to read every step.) The last group of a chunk is padded with copies of its last bond (the kernel's
//! padding), whose results are never stored.
//!
//! **Who holds the truth.** The lanes are authoritative for the state of the bonds they hold. In
//! the default (eager) mode the kernel also writes every step's state into the contact records,
//! so `Model::contacts` is always current (what every library user and test sees). In lazy mode
//! (`Model::lazy_contacts`, set by the `bbm-simulate` run loop) it does not: the records of
//! intact bonds are written only by [`super::simd::sync_group`] when someone is about to read
//! them (`Model::sync_contacts`), when a bond in the chunk breaks, and before the lanes are
//! rebuilt (list re-indexed, parameters changed, scalar path chosen). After a sweep re-sorted the
//! contact list, the lanes find their records again by pair key ([`Group::keys`]).
//!
//! The lanes are built from the contact records (which are current whenever they are built) and
//! hold no information the records do not: a rebuild at any step gives the same bits.

use super::Bond;
use crate::body::Shape;
use crate::contact::{Contact, LinearParams};

/// Four lanes of f64.
pub(crate) type L = [f64; 4];

/// Four bonds' hot data, one lane each (`repr(C)`, 32-byte aligned: every field is one aligned
/// 256-bit load).
#[derive(Clone, Copy, Default)]
#[repr(C, align(32))]
pub(crate) struct Group {
    // constants of the bond
    pub kn: L,
    pub ks: L,
    pub kt: L,
    pub kb: L,
    pub inv_area: L,
    /// R̄/Ī (R̄/J̄ is half of it, exactly: J̄ = 2Ī).
    pub r_over_i: L,
    pub tensile: L,
    pub shear_strength: L,
    pub face: L,
    /// The linear part's stiffnesses on the face (k̄ = A E / (r_A + r_B), k̄/κ), N/m.
    pub kl: L,
    pub ksl: L,
    // body-frame geometry
    pub pia: [L; 3],
    pub pib: [L; 3],
    pub nia: [L; 3],
    pub nib: [L; 3],
    // bond state
    pub n: [L; 3],
    pub fnorm: L,
    pub sf: [L; 3],
    pub mt: L,
    pub bm: [L; 3],
    // linear state (with the linear part on bonded faces)
    pub l_p: [L; 3],
    pub l_overlap: L,
    pub l_fn: L,
    pub l_s: [L; 3],
    pub l_e: L,
    /// The record's flags word: `active` in byte 0, `slipping` in byte 1 (as f64 bits).
    pub l_word: L,
    /// Bodies A and B per lane (the pair: it also finds the record after a sweep re-sorted the
    /// list).
    pub ia: [u32; 4],
    pub ib: [u32; 4],
    /// Contact index within the chunk, per lane (padding lanes repeat the last bond).
    pub ju: [u32; 4],
    /// Lanes that are real bonds (1..=4).
    pub valid: u32,
}

/// The lanes of one contact chunk.
#[derive(Default)]
pub(crate) struct ChunkLanes {
    /// The chunk's intact bonds (indices within the chunk) the groups were built for.
    pub sel: Vec<u32>,
    pub groups: Vec<Group>,
    /// Built and current (false: rebuild from the records before the next step).
    pub valid: bool,
    /// The lanes hold state the records do not (lazy mode, since the last sync).
    pub dirty: bool,
}

/// What the lanes were built for: a change of any of these rebuilds them.
#[derive(Clone, Copy, PartialEq, Debug, Default)]
pub(crate) struct Generation {
    /// Length of the contact list.
    pub contacts: usize,
    /// Sweeps so far (a sweep re-sorts the list).
    pub sweeps: u64,
    /// The linear part on bonded faces, and its parameters' bits.
    pub lob: Option<[u64; 3]>,
}

/// The engine's bond lanes, one [`ChunkLanes`] per contact chunk.
#[derive(Default)]
pub(crate) struct BondLanes {
    pub(crate) chunks: Vec<ChunkLanes>,
    pub(crate) generation: Generation,
}

impl Generation {
    pub(crate) fn of(contacts: usize, sweeps: u64, lob: Option<&LinearParams>) -> Generation {
        Generation {
            contacts,
            sweeps,
            lob: lob.map(|p| [p.modulus_pa.to_bits(), p.stiffness_ratio.to_bits(), p.friction.to_bits()]),
        }
    }
}

impl BondLanes {
    /// Whether any chunk holds state its records do not.
    pub(crate) fn dirty(&self) -> bool {
        self.chunks.iter().any(|c| c.dirty)
    }
}

/// Offset of the `Bond` payload of `Some` inside a contact record (fixed by the type; measured
/// once on a probe record).
pub(crate) fn bond_offset() -> usize {
    static OFF: std::sync::OnceLock<usize> = std::sync::OnceLock::new();
    *OFF.get_or_init(|| {
        let mut c = Contact::new(0, 1);
        let params = super::BondParams::default();
        c.bond = Some(Bond::new(nalgebra::Point3::origin(), nalgebra::Vector3::z(), 1.0, 1.0, 1.0, &params));
        c.bond.as_ref().map_or(0, |b| b as *const Bond as usize) - &c as *const Contact as usize
    })
}

impl ChunkLanes {
    /// Rebuilds the groups from the chunk's records `cs` (current) for its intact bonds `sel`.
    pub(crate) fn build(
        &mut self,
        cs: &[Contact],
        keys: &[(u32, u32)],
        sel: &[u32],
        shapes: &[Shape],
        lob: Option<&LinearParams>,
    ) {
        self.sel.clear();
        self.sel.extend_from_slice(sel);
        self.groups.clear();
        for group in sel.chunks(4) {
            let mut g = Group { valid: group.len() as u32, ..Group::default() };
            for l in 0..4 {
                let j = group[l.min(group.len() - 1)] as usize;
                fill_lane(&mut g, l, j, &cs[j], keys[j], shapes, lob);
            }
            self.groups.push(g);
        }
        self.valid = true;
        self.dirty = false;
    }
}

/// Lane `l` of `g` from contact `j` of the chunk (record `c`, pair `key`).
fn fill_lane(
    g: &mut Group,
    l: usize,
    j: usize,
    c: &Contact,
    key: (u32, u32),
    shapes: &[Shape],
    lob: Option<&LinearParams>,
) {
    let b = c.bond.as_ref().expect("an intact bond");
    let (ia, ib) = (key.0 as usize, key.1 as usize);
    g.kn[l] = b.k_normal_n_per_m;
    g.ks[l] = b.k_shear_n_per_m;
    g.kt[l] = b.k_twist_nm_per_rad;
    g.kb[l] = b.k_bend_nm_per_rad;
    g.inv_area[l] = b.inv_area;
    g.r_over_i[l] = b.r_over_i;
    // Not kept, as the kernel forms them with the same bits: R̄/J̄ = ½ R̄/Ī (J̄ = 2Ī, so the
    // quotient halves exactly), and the strain energy's ½/K̄ (each K̄ the product `Bond::new`
    // divided by): five values per bond fewer to read every step.
    debug_assert!(b.r_over_j == 0.5 * b.r_over_i, "R/J is half of R/I");
    debug_assert!(
        b.half_inv_k
            == [
                0.5 / b.k_normal_n_per_m,
                0.5 / b.k_shear_n_per_m,
                0.5 / b.k_twist_nm_per_rad,
                0.5 / b.k_bend_nm_per_rad
            ],
        "the energy's reciprocals are those of the stiffnesses"
    );
    g.tensile[l] = b.tensile_strength_pa;
    g.shear_strength[l] = b.shear_strength_pa;
    g.face[l] = b.face_area_m2;
    if let Some(lp) = lob {
        // the kernel's (and `bond_step_linear`'s) arithmetic: (A E) / (r_A + r_B), then / κ
        let kl = b.face_area_m2 * lp.modulus_pa / (shapes[ia].enclosing_radius_m + shapes[ib].enclosing_radius_m);
        g.kl[l] = kl;
        g.ksl[l] = kl / lp.stiffness_ratio;
    }
    let put3 = |dst: &mut [L; 3], v: &nalgebra::Vector3<f64>| {
        for k in 0..3 {
            dst[k][l] = v[k];
        }
    };
    put3(&mut g.pia, &b.point_in_a);
    put3(&mut g.pib, &b.point_in_b);
    put3(&mut g.nia, &b.normal_in_a);
    put3(&mut g.nib, &b.normal_in_b);
    put3(&mut g.n, &b.normal);
    g.fnorm[l] = b.normal_force_n;
    put3(&mut g.sf, &b.shear_force_n);
    g.mt[l] = b.twist_moment_nm;
    put3(&mut g.bm, &b.bending_moment_nm);
    let s = &c.linear;
    // The linear state's normal is not kept: where the linear part is active it is the bond's
    // normal (both paths give it the bond's new normal every step), and where it is not the
    // kernel does not read it.
    debug_assert!(
        lob.is_none() || !s.active || s.normal == b.normal,
        "an active linear part on a bonded face has the bond's normal"
    );
    // Nor its area and stiffnesses: the face's while active (the kernel's `kl`, `ksl`), and zero
    // (the defaults, which a part that closes is reset to) while not.
    debug_assert!(
        lob.is_none() || s.active || (s.area_m2 == 0.0 && s.kn_n_per_m == 0.0 && s.ks_n_per_m == 0.0),
        "an open linear part on a bonded face has its default area and stiffnesses"
    );
    put3(&mut g.l_p, &s.point.coords);
    g.l_overlap[l] = s.overlap_m;
    g.l_fn[l] = s.normal_force_n;
    put3(&mut g.l_s, &s.shear_force_n);
    g.l_e[l] = s.energy_j;
    g.l_word[l] = f64::from_bits(s.active as u64 | (s.slipping as u64) << 8);
    g.ia[l] = key.0;
    g.ib[l] = key.1;
    g.ju[l] = j as u32;
}
