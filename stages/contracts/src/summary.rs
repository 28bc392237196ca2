//! `summary.json`: the report `bbm-simulate` writes at the end of a run
//! (docs/contracts.d/sim.md, "Summary file"). SI units in every key name.

use serde::{Deserialize, Serialize};

/// Current value of [`SummaryFile::format_version`].
pub const SUMMARY_FORMAT_VERSION: u32 = 1;

/// The whole summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SummaryFile {
    /// "bbm-simulate".
    pub tool: String,
    pub version: String,
    pub format_version: u32,
    /// The scene file as given on the command line.
    pub scene_file: String,
    /// The scene with every default filled in, as run (repeatable from this alone).
    pub scene: crate::scene::SceneFile,
    /// Command-line overrides in effect.
    pub dt_factor: f64,
    pub threads: usize,
    pub n_blocks: usize,
    pub n_grains: usize,
    /// Largest top-plate force, N (compression positive).
    pub peak_load_n: f64,
    /// Top-plate displacement at the peak, m.
    pub displacement_at_peak_m: f64,
    /// Least-squares slope of force against displacement over `stiffness_range_m`, N/m.
    pub stiffness_n_per_m: Option<f64>,
    /// Displacement range of that fit, m (pre-peak points with force in the stated fraction of the peak).
    pub stiffness_range_m: Option<[f64; 2]>,
    pub stiffness_fit_fraction_of_peak: [f64; 2],
    /// Time step used (the last one when automatic), s.
    pub dt_s: f64,
    /// Critical-step estimate it was derived from and what set it.
    pub dt_critical_s: f64,
    pub dt_limit: String,
    /// Inertial density scaling factor (1 = none).
    pub density_scaling: f64,
    pub steps: u64,
    pub simulated_time_s: f64,
    pub wall_time_s: f64,
    /// Steps per wall-clock second of the stage loops.
    pub steps_per_s: f64,
    /// CPU time (user + system, all threads) of the stage loops, s: setup and output files
    /// excluded, and unlike the wall time not stretched by other load on a shared host (absent
    /// where the platform gives no process CPU time).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub loop_cpu_s: Option<f64>,
    /// Block–block contact evaluations (pairs that reached the narrow phase or a bond update), summed over steps.
    pub contact_steps: u64,
    pub contact_steps_per_s: f64,
    /// Block–wall contacts (plates, mold) active after each step's wall pass, summed over
    /// steps: the interactions the walls add to `contact_steps`.
    #[serde(default)]
    pub wall_contact_steps: u64,
    pub energy: EnergySummary,
    /// |E_in − E_stored − E_dissipated| / max(E_in, tiny), E_in = boundary work + body work.
    pub energy_balance_error: f64,
    pub stages: Vec<StageSummary>,
    /// Bond counts (present when the scene has a bond group).
    pub bonds: Option<BondSummary>,
    /// Fracture results written by the fracture module (breakage energy, fragments, ...).
    #[serde(default)]
    pub fracture: Option<serde_json::Value>,
    /// What the per-body density scaling did (present when the scene's
    /// `body_dt_floor_fraction` is set).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub body_density_scaling: Option<BodyDensityScaling>,
}

/// Per-body density scaling (scene key `body_dt_floor_fraction`; docs/sim.md "Per-body density
/// scaling"). Critical steps are the a-priori ones, √(m/k) and √(I/k_rot) from each block's
/// intact bonds (with the linear part in parallel when it is on) and the stiffness floor, with
/// the uniform `density_scaling` already applied; free blocks only.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct BodyDensityScaling {
    /// The scene's floor, as a fraction of the median block's critical step.
    pub floor_fraction: f64,
    /// Median over the free blocks of min(translational, rotational) critical step, s.
    pub median_dt_critical_s: f64,
    /// floor_fraction × median, s: every free block's critical step is at least this after scaling.
    pub floor_dt_s: f64,
    /// Free blocks whose inertial mass or inertia was raised.
    pub bodies_scaled: usize,
    /// Of those, the ones whose inertial mass (translation) / inertia (rotation) was raised.
    pub bodies_mass_scaled: usize,
    pub bodies_inertia_scaled: usize,
    pub free_bodies: usize,
    /// Largest factor on one block's inertial mass / principal inertia (1 = none).
    pub largest_mass_factor: f64,
    pub largest_inertia_factor: f64,
    /// Inertial mass added, as a fraction of the total inertial mass before (uniform scaling
    /// included), and the same for the sum of the principal inertias.
    pub added_inertial_mass_fraction: f64,
    pub added_inertia_fraction: f64,
    /// Smallest a-priori critical step of a free block before and after, s, and their ratio.
    pub dt_critical_before_s: f64,
    pub dt_critical_after_s: f64,
    pub dt_gain: f64,
    /// The block that set the a-priori step before and after ("rotation of block 2161").
    pub limit_before: String,
    pub limit_after: String,
}

/// Energy partitions at the end of the run, J (dem-notes §1.9; dissipations ≥ 0).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct EnergySummary {
    /// Work done by the walls on the blocks.
    pub boundary_work_j: f64,
    /// Work done by gravity (and prescribed-velocity fixity reactions are excluded).
    pub body_work_j: f64,
    pub kinetic_j: f64,
    /// Linear contact strain energy ½(N²/kn + |S|²/ks), block–block and block–wall.
    pub strain_j: f64,
    pub bond_strain_j: f64,
    pub slip_j: f64,
    pub damping_j: f64,
    /// Bond strain energy released at breakage.
    pub broken_bond_j: f64,
    /// Kinetic + strain at the start (initial state), J.
    pub initial_j: f64,
    /// Elastic energy left in linear contacts when they closed (docs/sim.md §4), J.
    #[serde(default)]
    pub contact_residual_j: f64,
}

/// One stage's outcome.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StageSummary {
    pub kind: String,
    pub steps: u64,
    pub end_time_s: f64,
    /// Why it ended: "max_steps", "unbalanced_force_ratio", "kinetic_energy_ratio",
    /// "max_displacement", "force_dropped".
    pub end_reason: String,
}

/// Bonds installed and broken.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct BondSummary {
    pub shared_faces: usize,
    pub bonds_created: usize,
    /// Each shared face not bonded, with the reason.
    pub not_bonded: Vec<NotBonded>,
    pub broken_tension: usize,
    pub broken_shear: usize,
}

/// A shared face that got no bond.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NotBonded {
    pub a: u32,
    pub b: u32,
    pub reason: String,
}
