//! Linear-parallel bond (Potyondy & Cundall 2004) between two blocks of one grain.
//!
//! INTERFACE AGREED BETWEEN sim-core (the contact loop) AND sim-bond (this module's owner).
//! sim-bond fills in the bodies; sim-core calls exactly these items. Conventions follow
//! /work/shared/reference/dem-notes.md §1.1: normal n points from A to B, forces and moments
//! are those acting on B (their negatives act on A), compression positive, SI units.

use nalgebra::{Point3, Vector3};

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

/// How a bond broke.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BreakMode {
    Tension,
    Shear,
}

/// Relative motion of B with respect to A at the bond point over one step, in world frame.
#[derive(Debug, Clone, Copy)]
pub struct BondKinematics {
    /// Current unit normal (A → B) in world frame (the bond normal carried by A's rotation).
    pub normal: Vector3<f64>,
    /// Relative displacement increment v_rel·Δt at the bond point, m.
    pub displacement_increment_m: Vector3<f64>,
    /// Relative rotation increment (ω_B − ω_A)·Δt, rad.
    pub rotation_increment_rad: Vector3<f64>,
}

/// Result of one bond update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BondOutcome {
    Intact,
    /// The bond broke this step; its force and moment are now zero.
    Broken { mode: BreakMode, released_energy_j: f64 },
}
