//! `scene.json`: what `bbm-simulate` runs (docs/contracts.d/sim.md, "Scene file").
//!
//! SI units throughout; every key carries its unit (`_m`, `_pa`, `_kg_per_m3`, ...) or is
//! dimensionless (ratios, friction coefficients, unit normals). Defaults are the paper's
//! Table 1 values and PFC's usual choices; a field left out takes its default.

use serde::{Deserialize, Serialize};

/// Current value of [`SceneFile::format_version`].
pub const SCENE_FORMAT_VERSION: u32 = 1;

/// The whole scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    /// Always "bbm-scene".
    pub format: String,
    pub format_version: u32,
    /// The blocks file (bbm-mesh's blocks.json), relative to the scene file's folder.
    pub blocks_file: String,
    pub materials: Materials,
    /// Gravity acceleration vector, m/s² (default [0, 0, −9.81]).
    #[serde(default = "default_gravity")]
    pub gravity_m_per_s2: [f64; 3],
    #[serde(default)]
    pub damping: Damping,
    #[serde(default)]
    pub walls: Walls,
    /// Regions whose blocks (by centroid at the start) are fixed or move at a prescribed velocity.
    #[serde(default)]
    pub fixity: Vec<Fixity>,
    /// Run in order: typically one `settle` then one `load`.
    pub stages: Vec<Stage>,
    #[serde(default)]
    pub timestep: Timestep,
    #[serde(default)]
    pub output: Output,
    /// Worker threads (default: all cores; `--threads` overrides).
    #[serde(default)]
    pub threads: Option<usize>,
    /// Largest allowed initial penetration between blocks of different grains and between a
    /// wall and a block, m (default: 1% of the smallest enclosing-sphere radius).
    #[serde(default)]
    pub initial_overlap_tolerance_m: Option<f64>,
    /// Density scaling: the inertial mass and inertia of every block are multiplied by this
    /// factor (≥ 1), gravity still acts on the real mass; dt grows by its square root.
    /// 1 = none. Stated in summary.json.
    #[serde(default = "one")]
    pub density_scaling: f64,
    /// Per-body density scaling (PFC's sense): every free block whose a-priori critical time
    /// step is below this fraction (0 < f ≤ 1) of the median free block's gets its inertial
    /// mass (translation) and inertia (rotation) raised until it reaches it; on top of
    /// `density_scaling`, gravity still acts on the real mass. Absent = off (docs/sim.md
    /// "Per-body density scaling"). Stated in summary.json as `body_density_scaling`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub body_dt_floor_fraction: Option<f64>,
}

fn default_gravity() -> [f64; 3] {
    [0.0, 0.0, -9.81]
}
fn one() -> f64 {
    1.0
}

/// Material parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Materials {
    /// Block density, kg/m³ (quartz 2650).
    pub density_kg_per_m3: f64,
    #[serde(default)]
    pub linear: LinearGroup,
    /// Linear-parallel bond group on shared faces of one grain; absent = no bonds.
    #[serde(default)]
    pub bond: Option<BondGroup>,
    #[serde(default)]
    pub wall: WallGroup,
}

/// PFC linear model between blocks: kn = A·E/(R1+R2), ks = kn/κ, Coulomb μ.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinearGroup {
    /// Effective modulus E, Pa (70e9).
    #[serde(default = "e70")]
    pub modulus_pa: f64,
    /// Normal-to-shear stiffness ratio κ (2).
    #[serde(default = "two")]
    pub stiffness_ratio: f64,
    /// Friction coefficient μ (0.5).
    #[serde(default = "half")]
    pub friction: f64,
    /// Also evaluate the linear part on intact bonded faces while the face is compressed (its
    /// overlap is the bond's own normal deformation), in parallel with the bond as PFC's
    /// linearpbond does, so it carries on unchanged when the bond breaks (true, the default);
    /// false = linear part inactive until the bond breaks, and the break then creates the
    /// start-up energy of the overlap the bond carried (docs/sim.md §4).
    #[serde(default = "yes")]
    pub active_on_bonded_faces: bool,
}

impl Default for LinearGroup {
    fn default() -> Self {
        LinearGroup { modulus_pa: e70(), stiffness_ratio: 2.0, friction: 0.5, active_on_bonded_faces: yes() }
    }
}

fn e70() -> f64 {
    70e9
}
fn two() -> f64 {
    2.0
}
fn half() -> f64 {
    0.5
}
fn s290() -> f64 {
    290e6
}

/// Linear-parallel bond group (paper Table 1 defaults).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BondGroup {
    /// Bond effective modulus Ē, Pa (70e9).
    #[serde(default = "e70")]
    pub modulus_pa: f64,
    /// Bond normal-to-shear stiffness ratio κ̄ (2).
    #[serde(default = "two")]
    pub stiffness_ratio: f64,
    /// Radius multiplier λ (1).
    #[serde(default = "one")]
    pub radius_multiplier: f64,
    /// How the bond radius R̄ is set from the pair (default `face_area`, issue 7's rule).
    #[serde(default)]
    pub radius_rule: RadiusRule,
    /// The length L of k̄n = Ē/L (default `enclosing_radii`, issue 7's L = R_A + R_B).
    #[serde(default)]
    pub stiffness_length: StiffnessLength,
    /// Tensile strength σc, Pa (290e6).
    #[serde(default = "s290")]
    pub tensile_strength_pa: f64,
    /// Shear strength τc, Pa (290e6).
    #[serde(default = "s290")]
    pub shear_strength_pa: f64,
}

impl Default for BondGroup {
    fn default() -> Self {
        BondGroup {
            modulus_pa: e70(),
            stiffness_ratio: 2.0,
            radius_multiplier: 1.0,
            radius_rule: RadiusRule::FaceArea,
            stiffness_length: StiffnessLength::EnclosingRadii,
            tensile_strength_pa: s290(),
            shear_strength_pa: s290(),
        }
    }
}

/// Bond radius rule: R̄ (m), from which Ā = πR̄² (m²), Ī = πR̄⁴/4 and J̄ = πR̄⁴/2 (m⁴) follow.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RadiusRule {
    /// R̄ = λ·√(A_face/π): the disc with the shared face's area (the reference paper, issue 7).
    #[default]
    FaceArea,
    /// R̄ = λ·min(R_A, R_B), R the blocks' minimal enclosing sphere radii: PFC's parallel-bond
    /// rule between balls (Potyondy & Cundall 2004; dem-notes §1.3), here with the blocks'
    /// enclosing spheres standing in for the balls. Ā can exceed the face.
    MinEnclosing,
}

impl RadiusRule {
    /// The name used in scene files ("face_area", "min_enclosing").
    pub fn as_str(&self) -> &'static str {
        match self {
            RadiusRule::FaceArea => "face_area",
            RadiusRule::MinEnclosing => "min_enclosing",
        }
    }
}

/// The length L (m) in the bond's normal stiffness per area k̄n = Ē/L (Pa/m; k̄s = k̄n/κ̄): the
/// length of material each bond spring stands for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StiffnessLength {
    /// L = R_A + R_B, the blocks' minimal enclosing sphere radii (issue 7; PFC's
    /// `pb_deformability` between balls, where R_A + R_B is the centre distance).
    #[default]
    EnclosingRadii,
    /// L = |(x_B − x_A)·n|, the distance between the two blocks' centroids along the face
    /// normal: the centre distance that R_A + R_B is for touching balls (for two regular
    /// tetrahedra sharing a face it is 1/3 of R_A + R_B).
    CentroidDistance,
    /// L = 2√(A_face/π), PFC 7's `pb_deformability` once a contact area is set (rblock
    /// contacts; dem-notes §1.4).
    FaceDiameter,
}

impl StiffnessLength {
    /// The name used in scene files.
    pub fn as_str(&self) -> &'static str {
        match self {
            StiffnessLength::EnclosingRadii => "enclosing_radii",
            StiffnessLength::CentroidDistance => "centroid_distance",
            StiffnessLength::FaceDiameter => "face_diameter",
        }
    }
}

/// Block–wall contacts (linear model with their own stiffness, calibrated separately in the
/// paper). Give exactly one of `normal_stiffness_n_per_m` (constant kn) or `modulus_pa`
/// (kn = A·E/R_block, a wall adding nothing to the length).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WallGroup {
    /// Constant normal stiffness, N/m.
    #[serde(default)]
    pub normal_stiffness_n_per_m: Option<f64>,
    /// Effective modulus, Pa (default 70e9 when no constant stiffness is given).
    #[serde(default)]
    pub modulus_pa: Option<f64>,
    /// kn/ks (2).
    #[serde(default = "two")]
    pub stiffness_ratio: f64,
    /// Friction of the plates (0.5); the mold is always frictionless.
    #[serde(default = "half")]
    pub plate_friction: f64,
}

impl Default for WallGroup {
    fn default() -> Self {
        WallGroup { normal_stiffness_n_per_m: None, modulus_pa: None, stiffness_ratio: 2.0, plate_friction: 0.5 }
    }
}

/// Damping of body motion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Damping {
    /// Cundall's local non-viscous damping, F_i ← F_i − α|F_i| sign(v_i) (α default 0.7).
    Local {
        #[serde(default = "alpha")]
        coefficient: f64,
    },
    None,
}

fn alpha() -> f64 {
    0.7
}

impl Default for Damping {
    fn default() -> Self {
        Damping::Local { coefficient: 0.7 }
    }
}

/// The rigid walls.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Walls {
    /// Fixed plate; its force is measured.
    #[serde(default)]
    pub bottom_plate: Option<Plate>,
    /// Plate moved by the `load` stage along its normal; its force is measured.
    #[serde(default)]
    pub top_plate: Option<Plate>,
    /// Frictionless cylindrical mold (blocks inside).
    #[serde(default)]
    pub mold: Option<Mold>,
}

/// A plane wall through `point_m` whose unit `normal` points into the sample.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plate {
    pub point_m: [f64; 3],
    pub normal: [f64; 3],
}

/// A cylinder: axis through `axis_point_m` along `axis_direction`, radius `radius_m`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mold {
    pub axis_point_m: [f64; 3],
    pub axis_direction: [f64; 3],
    pub radius_m: f64,
}

/// A fixity region and what it imposes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fixity {
    pub region: Region,
    /// Prescribed velocity, m/s (no rotation); absent = fixed in place.
    #[serde(default)]
    pub velocity_m_per_s: Option<[f64; 3]>,
}

/// A region of space (a block belongs to it when its initial centroid does).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Region {
    /// Axis-aligned box, m.
    Box { min_m: [f64; 3], max_m: [f64; 3] },
    /// The side of the plane through `point_m` that `normal` points to.
    HalfSpace { point_m: [f64; 3], normal: [f64; 3] },
}

/// One stage of the run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Stage {
    /// Cycle with the plates still until equilibrium: stop when the mean unbalanced force over
    /// the mean contact force falls below `unbalanced_force_ratio`, or the kinetic energy falls
    /// below `kinetic_energy_ratio` times its peak in this stage (after `min_steps`), or at `max_steps`.
    Settle {
        max_steps: u64,
        #[serde(default)]
        min_steps: u64,
        #[serde(default)]
        unbalanced_force_ratio: Option<f64>,
        #[serde(default)]
        kinetic_energy_ratio: Option<f64>,
    },
    /// Move the top plate along its normal at `plate_speed_m_per_s` (0.035, the paper's rate)
    /// until its displacement reaches `max_displacement_m`, or the top plate force drops below
    /// `stop_at_fraction_of_peak` × its peak, or `max_steps`.
    Load {
        #[serde(default = "plate_speed")]
        plate_speed_m_per_s: f64,
        #[serde(default)]
        max_displacement_m: Option<f64>,
        #[serde(default)]
        stop_at_fraction_of_peak: Option<f64>,
        max_steps: u64,
        /// Move the plate to touch the highest block first (no contact-free travel).
        #[serde(default = "yes")]
        start_at_contact: bool,
    },
}

fn plate_speed() -> f64 {
    0.035
}
fn yes() -> bool {
    true
}

/// Time step control.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Timestep {
    /// Safety factor on the critical estimate min √(m/k), √(I/k_rot) (0.8; `--dt-factor` overrides).
    #[serde(default = "dtf")]
    pub dt_factor: f64,
    /// A fixed time step, s (disables the automatic choice; the estimate is still reported).
    #[serde(default)]
    pub fixed_dt_s: Option<f64>,
}

fn dtf() -> f64 {
    0.8
}

impl Default for Timestep {
    fn default() -> Self {
        Timestep { dt_factor: 0.8, fixed_dt_s: None }
    }
}

/// What is written and how often.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Output {
    /// A history.csv row every this many steps (100).
    #[serde(default = "hundred")]
    pub history_every_steps: u64,
    /// A frames/NNNNN.vtu every this many steps (0 = only the first and last).
    #[serde(default)]
    pub frame_every_steps: u64,
    /// Average stiffness = least-squares slope of top plate force against displacement over
    /// the pre-peak points whose force lies in this fraction range of the peak ([0.1, 0.9]).
    #[serde(default = "stiff_range")]
    pub stiffness_fit_fraction_of_peak: [f64; 2],
}

fn hundred() -> u64 {
    100
}
fn stiff_range() -> [f64; 2] {
    [0.1, 0.9]
}

impl Default for Output {
    fn default() -> Self {
        Output { history_every_steps: 100, frame_every_steps: 0, stiffness_fit_fraction_of_peak: stiff_range() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn minimal_scene_takes_defaults() {
        let s: SceneFile = serde_json::from_str(
            r#"{"format":"bbm-scene","format_version":1,"blocks_file":"blocks.json",
                "materials":{"density_kg_per_m3":2650},
                "stages":[{"kind":"settle","max_steps":10},{"kind":"load","max_steps":5}]}"#,
        )
        .unwrap();
        assert_eq!(s.materials.linear, LinearGroup::default());
        // the linear part runs in parallel with the bond unless switched off, from `{}` too
        assert!(s.materials.linear.active_on_bonded_faces);
        let l: LinearGroup = serde_json::from_str("{}").unwrap();
        assert!(l.active_on_bonded_faces);
        let l: LinearGroup = serde_json::from_str(r#"{"active_on_bonded_faces": false}"#).unwrap();
        assert!(!l.active_on_bonded_faces);
        assert_eq!(s.damping, Damping::Local { coefficient: 0.7 });
        assert_eq!(s.gravity_m_per_s2, [0.0, 0.0, -9.81]);
        assert!(matches!(s.stages[1], Stage::Load { plate_speed_m_per_s, .. } if plate_speed_m_per_s == 0.035));
        let back: SceneFile = serde_json::from_str(&serde_json::to_string(&s).unwrap()).unwrap();
        assert_eq!(back, s);
    }

    #[test]
    fn bond_radius_rule_defaults_to_face_area_and_rejects_unknown_names() {
        let b: BondGroup = serde_json::from_str("{}").unwrap();
        assert_eq!(b.radius_rule, RadiusRule::FaceArea);
        assert_eq!(b, BondGroup::default());
        let b: BondGroup = serde_json::from_str(r#"{"radius_rule": "min_enclosing"}"#).unwrap();
        assert_eq!(b.radius_rule, RadiusRule::MinEnclosing);
        assert_eq!(serde_json::to_value(b.radius_rule).unwrap(), serde_json::json!(b.radius_rule.as_str()));
        let e = serde_json::from_str::<BondGroup>(r#"{"radius_rule": "min"}"#).unwrap_err().to_string();
        assert!(e.contains("face_area") && e.contains("min_enclosing"), "{e}");
    }

    #[test]
    fn bond_stiffness_length_defaults_to_enclosing_radii_and_rejects_unknown_names() {
        let b: BondGroup = serde_json::from_str("{}").unwrap();
        assert_eq!(b.stiffness_length, StiffnessLength::EnclosingRadii);
        for l in [StiffnessLength::EnclosingRadii, StiffnessLength::CentroidDistance, StiffnessLength::FaceDiameter] {
            let text = format!(r#"{{"stiffness_length": "{}"}}"#, l.as_str());
            assert_eq!(serde_json::from_str::<BondGroup>(&text).unwrap().stiffness_length, l);
        }
        let e = serde_json::from_str::<BondGroup>(r#"{"stiffness_length": "centroid"}"#).unwrap_err().to_string();
        assert!(e.contains("centroid_distance") && e.contains("enclosing_radii"), "{e}");
    }

    #[test]
    fn unknown_keys_are_rejected() {
        let r: Result<SceneFile, _> = serde_json::from_str(
            r#"{"format":"bbm-scene","format_version":1,"blocks_file":"b","materials":{"density":1},"stages":[]}"#,
        );
        assert!(r.is_err());
    }
}
