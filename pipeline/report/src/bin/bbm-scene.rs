//! `bbm-scene BLOCKS.json --out DIR`: write DIR/scene.json for a specimen made by bbm-mesh,
//! with the loading plates placed on the blocks' extremes (paper Table 1 defaults).
use anyhow::Context;
use bbm_contracts::scene::{BondGroup, RadiusRule, StiffnessLength};
use bbm_report::scene::{make_scene, SceneOptions};
use clap::Parser;
use std::path::PathBuf;

/// Make a bbm-simulate scene file (1D compression between plates) for a blocks file.
/// An option given twice takes its last value, so pipeline defaults can be overridden.
#[derive(Parser)]
#[command(version, args_override_self = true)]
struct Args {
    /// blocks.json written by bbm-mesh.
    input: PathBuf,
    /// Folder to write scene.json into (created if absent).
    #[arg(long)]
    out: PathBuf,
    /// Frictionless cylindrical mold radius, µm (default: none, unconfined).
    #[arg(long)]
    mold_radius_um: Option<f64>,
    /// No bonds: blocks only touch through linear contacts.
    #[arg(long)]
    unbonded: bool,
    /// Bond tensile and shear strength, MPa (290).
    #[arg(long, default_value_t = 290.0)]
    bond_strength_mpa: f64,
    /// Bond effective modulus, GPa (70).
    #[arg(long, default_value_t = 70.0)]
    bond_modulus_gpa: f64,
    /// Bond normal-to-shear stiffness ratio (2).
    #[arg(long, default_value_t = 2.0)]
    bond_kappa: f64,
    /// Bond radius multiplier λ (1).
    #[arg(long, default_value_t = 1.0)]
    bond_radius_multiplier: f64,
    /// Bond radius rule: face-area (R̄ = λ·√(A_face/π), the paper's) or min-enclosing
    /// (R̄ = λ·min(R_A, R_B) with the blocks' minimal enclosing sphere radii, PFC's parallel bond).
    #[arg(long, value_enum, default_value_t = RadiusRuleArg::FaceArea)]
    bond_radius_rule: RadiusRuleArg,
    /// Length L of the bond stiffness k̄n = Ē/L: enclosing-radii (L = R_A + R_B, issue 7's),
    /// centroid-distance (L = the blocks' centroid spacing along the face normal) or
    /// face-diameter (L = 2√(A_face/π), PFC 7 with a contact area); docs/sim-bond.md.
    #[arg(long, value_enum, default_value_t = StiffnessLengthArg::EnclosingRadii)]
    bond_stiffness_length: StiffnessLengthArg,
    /// Linear contact effective modulus, GPa (70).
    #[arg(long, default_value_t = 70.0)]
    linear_modulus_gpa: f64,
    /// Evaluate the linear contact on intact compressed bonded faces too, in parallel with the
    /// bond, as PFC's linearpbond does (the default; kept for old command lines).
    #[arg(long, overrides_with = "no_linear_on_bonded_faces")]
    linear_on_bonded_faces: bool,
    /// Hold the linear contact off on intact bonded faces until the bond breaks (the old default:
    /// the break then hands the pair an overlap nobody paid for, docs/sim.md §4).
    #[arg(long, overrides_with = "linear_on_bonded_faces")]
    no_linear_on_bonded_faces: bool,
    /// Linear contact friction coefficient (0.5).
    #[arg(long, default_value_t = 0.5)]
    friction: f64,
    /// Plate–block normal stiffness, N/m (default: modulus-based, kn = A·E/R).
    #[arg(long, conflicts_with = "plate_modulus_gpa")]
    plate_stiffness_n_per_m: Option<f64>,
    /// Plate–block effective modulus, GPa: kn = A·E_w/R_block (default 70, the block modulus).
    #[arg(long)]
    plate_modulus_gpa: Option<f64>,
    /// Stop loading at this plate displacement, µm (100).
    #[arg(long, default_value_t = 100.0)]
    max_displacement_um: f64,
    /// Stop loading once the force has dropped to this fraction of its peak (0.5; 0 = never).
    #[arg(long, default_value_t = 0.5)]
    stop_fraction: f64,
    /// Plate speed, m/s (0.035, the paper's rate).
    #[arg(long, default_value_t = 0.035)]
    plate_speed_m_per_s: f64,
    /// Settling steps under gravity before loading (2000; 0 = none).
    #[arg(long, default_value_t = 2000)]
    settle_steps: u64,
    /// Upper bound on loading steps (2,000,000).
    #[arg(long, default_value_t = 2_000_000)]
    max_load_steps: u64,
    /// Safety factor on the critical time step (0.8).
    #[arg(long, default_value_t = 0.8)]
    dt_factor: f64,
    /// Inertial density scaling factor, ≥ 1 (1 = none).
    #[arg(long, default_value_t = 1.0)]
    density_scaling: f64,
    /// Per-body density scaling: raise the inertial mass / inertia of every block whose
    /// a-priori critical time step is below this fraction (0 < F ≤ 1) of the median block's
    /// until it reaches it (on top of --density-scaling; gravity keeps the real mass; default
    /// off). Scene key `body_dt_floor_fraction`, docs/sim.md "Per-body density scaling".
    #[arg(long, value_name = "F")]
    body_dt_floor_fraction: Option<f64>,
    /// A history row every this many steps (100).
    #[arg(long, default_value_t = 100)]
    history_every: u64,
    /// Largest initial overlap allowed between grains or a plate and a block, µm (default: the
    /// simulator's, 1% of the smallest block radius). Segmented grains touch over a voxel or so.
    #[arg(long)]
    overlap_tolerance_um: Option<f64>,
    /// A frame every this many steps (0 = first and last only).
    #[arg(long, default_value_t = 0)]
    frame_every: u64,
}

/// `--bond-radius-rule` values (scene `materials.bond.radius_rule`).
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum RadiusRuleArg {
    FaceArea,
    MinEnclosing,
}

impl From<RadiusRuleArg> for RadiusRule {
    fn from(r: RadiusRuleArg) -> Self {
        match r {
            RadiusRuleArg::FaceArea => RadiusRule::FaceArea,
            RadiusRuleArg::MinEnclosing => RadiusRule::MinEnclosing,
        }
    }
}

/// `--bond-stiffness-length` values (scene `materials.bond.stiffness_length`).
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum StiffnessLengthArg {
    EnclosingRadii,
    CentroidDistance,
    FaceDiameter,
}

impl From<StiffnessLengthArg> for StiffnessLength {
    fn from(r: StiffnessLengthArg) -> Self {
        match r {
            StiffnessLengthArg::EnclosingRadii => StiffnessLength::EnclosingRadii,
            StiffnessLengthArg::CentroidDistance => StiffnessLength::CentroidDistance,
            StiffnessLengthArg::FaceDiameter => StiffnessLength::FaceDiameter,
        }
    }
}

fn main() -> std::process::ExitCode {
    match run() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("bbm-scene: error: {e:#}");
            std::process::ExitCode::from(1)
        }
    }
}

fn run() -> anyhow::Result<()> {
    let a = Args::parse();
    let text = std::fs::read_to_string(&a.input).with_context(|| format!("cannot read {}", a.input.display()))?;
    let blocks: bbm_contracts::blocks::BlocksFile =
        serde_json::from_str(&text).with_context(|| format!("{}: not a blocks file", a.input.display()))?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("cannot create {}", a.out.display()))?;
    let out_abs = std::fs::canonicalize(&a.out)?;
    let in_abs = std::fs::canonicalize(&a.input)?;
    let rel = bbm_report::relative_path(&in_abs, &out_abs);
    let mut wall = bbm_contracts::scene::WallGroup { plate_friction: a.friction, ..Default::default() };
    wall.normal_stiffness_n_per_m = a.plate_stiffness_n_per_m;
    wall.modulus_pa = a.plate_modulus_gpa.map(|e| e * 1e9);
    let linear = bbm_contracts::scene::LinearGroup {
        modulus_pa: a.linear_modulus_gpa * 1e9,
        friction: a.friction,
        active_on_bonded_faces: !a.no_linear_on_bonded_faces,
        ..Default::default()
    };
    let opts = SceneOptions {
        blocks_file: rel,
        linear,
        bond: (!a.unbonded).then_some(BondGroup {
            modulus_pa: a.bond_modulus_gpa * 1e9,
            stiffness_ratio: a.bond_kappa,
            radius_multiplier: a.bond_radius_multiplier,
            radius_rule: a.bond_radius_rule.into(),
            stiffness_length: a.bond_stiffness_length.into(),
            tensile_strength_pa: a.bond_strength_mpa * 1e6,
            shear_strength_pa: a.bond_strength_mpa * 1e6,
        }),
        wall,
        mold_radius_m: a.mold_radius_um.map(|r| r * 1e-6),
        max_displacement_m: a.max_displacement_um * 1e-6,
        stop_at_fraction_of_peak: a.stop_fraction,
        plate_speed_m_per_s: a.plate_speed_m_per_s,
        settle_steps: a.settle_steps,
        max_load_steps: a.max_load_steps,
        dt_factor: a.dt_factor,
        density_scaling: a.density_scaling,
        body_dt_floor_fraction: a.body_dt_floor_fraction,
        gravity: true,
        history_every_steps: a.history_every,
        frame_every_steps: a.frame_every,
        ..SceneOptions::default()
    };
    let mut scene = make_scene(&blocks, &opts).with_context(|| format!("{}", a.input.display()))?;
    scene.initial_overlap_tolerance_m = a.overlap_tolerance_um.map(|t| t * 1e-6);
    let path = a.out.join("scene.json");
    bbm_volume::atomic::write_json_atomic(&path, &scene).with_context(|| format!("cannot write {}", path.display()))?;
    println!("scene: {}", path.display());
    Ok(())
}
