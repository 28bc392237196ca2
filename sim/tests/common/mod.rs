//! Shared helpers for the bbm-sim integration tests: blocks files and scenes built in code.
#![allow(dead_code)]

use bbm_contracts::blocks::{BlockRecord, BlocksFile, GrainRecord, SharedFace};
use std::path::Path;

/// Faces of the 8-vertex box below (CCW seen from outside).
pub const BOX_FACES: [[u32; 4]; 6] =
    [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]];

/// A box block [min, max] (in the file's length unit), vertices rotated by `rot` about `pivot`.
pub fn box_block(id: u32, grain: u32, min: [f64; 3], max: [f64; 3]) -> BlockRecord {
    let vertices = (0..8)
        .map(|i| {
            [
                if i & 1 == 1 { max[0] } else { min[0] },
                if i & 2 == 2 { max[1] } else { min[1] },
                if i & 4 == 4 { max[2] } else { min[2] },
            ]
        })
        .collect();
    BlockRecord { id, grain, vertices, faces: BOX_FACES.iter().map(|f| f.to_vec()).collect() }
}

/// Rotate a block's vertices about the y axis by `theta` (rad) around `pivot`.
pub fn rotate_y(b: &mut BlockRecord, theta: f64, pivot: [f64; 3]) {
    let (s, c) = theta.sin_cos();
    for v in &mut b.vertices {
        let x = v[0] - pivot[0];
        let z = v[2] - pivot[2];
        v[0] = pivot[0] + c * x + s * z;
        v[2] = pivot[2] - s * x + c * z;
    }
}

/// The six tetrahedra of the Kuhn split of a cube [o, o + h]^3 (all sharing the main diagonal).
pub fn cube_tets(first_id: u32, grain: u32, o: [f64; 3], h: f64) -> Vec<BlockRecord> {
    let p = |i: u32| [o[0] + h * (i & 1) as f64, o[1] + h * ((i >> 1) & 1) as f64, o[2] + h * ((i >> 2) & 1) as f64];
    // paths 0 -> 7 through the cube corners
    let paths = [[0, 1, 3, 7], [0, 1, 5, 7], [0, 2, 3, 7], [0, 2, 6, 7], [0, 4, 5, 7], [0, 4, 6, 7]];
    paths
        .iter()
        .enumerate()
        .map(|(k, t)| tet_record(first_id + k as u32, grain, [p(t[0]), p(t[1]), p(t[2]), p(t[3])]))
        .collect()
}

/// A tetrahedron block with outward faces whatever the vertex order.
pub fn tet_record(id: u32, grain: u32, v: [[f64; 3]; 4]) -> BlockRecord {
    let sub = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    let (e1, e2, e3) = (sub(v[1], v[0]), sub(v[2], v[0]), sub(v[3], v[0]));
    let det = e1[0] * (e2[1] * e3[2] - e2[2] * e3[1]) - e1[1] * (e2[0] * e3[2] - e2[2] * e3[0])
        + e1[2] * (e2[0] * e3[1] - e2[1] * e3[0]);
    let faces = if det > 0.0 {
        vec![vec![0, 2, 1], vec![0, 1, 3], vec![1, 2, 3], vec![0, 3, 2]]
    } else {
        vec![vec![0, 1, 2], vec![0, 3, 1], vec![1, 3, 2], vec![0, 2, 3]]
    };
    BlockRecord { id, grain, vertices: v.to_vec(), faces }
}

/// A blocks file (unit "um" unless given) with one grain record per distinct grain id.
pub fn blocks_file(blocks: Vec<BlockRecord>, unit: &str, shared_faces: Vec<SharedFace>) -> BlocksFile {
    let ng = blocks.iter().map(|b| b.grain + 1).max().unwrap_or(0);
    BlocksFile {
        format: "bbm-blocks".into(),
        format_version: 1,
        length_unit: unit.into(),
        grains: (0..ng)
            .map(|g| GrainRecord { id: g, label: g + 1, volume: 0.0, centroid: [0.0; 3], surface_file: None })
            .collect(),
        blocks,
        shared_faces,
    }
}

/// Write blocks.json and scene.json (the scene JSON with "blocks_file": "blocks.json" added).
pub fn write_case(dir: &Path, blocks: &BlocksFile, scene: serde_json::Value) -> std::path::PathBuf {
    std::fs::write(dir.join("blocks.json"), serde_json::to_string(blocks).unwrap()).unwrap();
    let mut scene = scene;
    let obj = scene.as_object_mut().unwrap();
    obj.entry("format").or_insert("bbm-scene".into());
    obj.entry("format_version").or_insert(1.into());
    obj.entry("blocks_file").or_insert("blocks.json".into());
    let p = dir.join("scene.json");
    std::fs::write(&p, serde_json::to_string_pretty(&scene).unwrap()).unwrap();
    p
}

/// Build the model of a case (no run).
pub fn build_model(dir: &Path, blocks: &BlocksFile, scene: serde_json::Value, threads: usize) -> bbm_sim::model::Model {
    let p = write_case(dir, blocks, scene);
    let sc = bbm_sim::setup::read_scene(&p).unwrap();
    let f = sc.timestep.dt_factor;
    bbm_sim::setup::build(&sc, dir, f, threads).unwrap().model
}

/// Shared faces of tetrahedra of one grain that have three vertices in common (unit as the blocks').
pub fn tet_shared_faces(blocks: &[BlockRecord]) -> Vec<SharedFace> {
    let mut out = Vec::new();
    for (i, a) in blocks.iter().enumerate() {
        for b in &blocks[i + 1..] {
            if a.grain != b.grain {
                continue;
            }
            let common: Vec<[f64; 3]> = a.vertices.iter().filter(|v| b.vertices.contains(v)).copied().collect();
            if common.len() != 3 {
                continue;
            }
            let (p, q, r) = (common[0], common[1], common[2]);
            let u = [q[0] - p[0], q[1] - p[1], q[2] - p[2]];
            let w = [r[0] - p[0], r[1] - p[1], r[2] - p[2]];
            let mut n = [u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]];
            let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            let c = [(p[0] + q[0] + r[0]) / 3.0, (p[1] + q[1] + r[1]) / 3.0, (p[2] + q[2] + r[2]) / 3.0];
            // orient from a into b: away from a's vertex not on the face
            let apex = a.vertices.iter().find(|v| !common.contains(v)).unwrap();
            let d = (c[0] - apex[0]) * n[0] + (c[1] - apex[1]) * n[1] + (c[2] - apex[2]) * n[2];
            if d < 0.0 {
                n = [-n[0], -n[1], -n[2]];
            }
            out.push(SharedFace {
                a: a.id,
                b: b.id,
                area: 0.5 * len,
                centroid: c,
                normal: [n[0] / len, n[1] / len, n[2] / len],
            });
        }
    }
    out
}

/// Edge of one cell of [`tet_cube_scene`], µm.
pub const TET_CUBE_CELL_UM: f64 = 50.0;

/// n×n×n cubes of six Kuhn tetrahedra each (one bonded grain, Table 1 bonds on every shared
/// face), between a bottom plate at z = 0 and a top plate on its top face, with a constant
/// plate stiffness `plate_kn` (N/m), local damping, no gravity.
pub fn tet_cube_scene(n: u32, plate_kn: f64) -> (BlocksFile, serde_json::Value) {
    let h = TET_CUBE_CELL_UM;
    let mut blocks = Vec::new();
    for c in 0..n * n * n {
        let o = [h * (c % n) as f64, h * ((c / n) % n) as f64, h * (c / (n * n)) as f64];
        blocks.extend(cube_tets(6 * c, 0, o, h));
    }
    let faces = tet_shared_faces(&blocks);
    let bf = blocks_file(blocks, "um", faces);
    let scene = serde_json::json!({
        "materials": {"density_kg_per_m3": 2650.0, "bond": {},
                      "wall": {"normal_stiffness_n_per_m": plate_kn}},
        "damping": {"kind": "local"},
        "gravity_m_per_s2": [0.0, 0.0, 0.0],
        "walls": {"bottom_plate": {"point_m": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0]},
                  "top_plate": {"point_m": [0.0, 0.0, n as f64 * h * 1e-6], "normal": [0.0, 0.0, -1.0]}},
        "stages": [{"kind": "settle", "max_steps": 1}]
    });
    (bf, scene)
}

/// A 1 mm cube (centroid z = 0.5 mm) and a 1 × 1 × 2 mm box (centroid z = 2 mm) of one grain
/// sharing the 1 mm² face z = 1 mm, with `bond` as the scene's `materials.bond` and one settle
/// step: the pair the bond-rule tests (radius rule, stiffness length) read their bond from.
pub fn bonded_box_pair_scene(bond: serde_json::Value) -> (BlocksFile, serde_json::Value) {
    let face = SharedFace { a: 0, b: 1, area: 1.0, centroid: [0.5, 0.5, 1.0], normal: [0.0, 0.0, 1.0] };
    let blocks = blocks_file(
        vec![box_block(0, 0, [0.0, 0.0, 0.0], [1.0, 1.0, 1.0]), box_block(1, 0, [0.0, 0.0, 1.0], [1.0, 1.0, 3.0])],
        "mm",
        vec![face],
    );
    let scene = serde_json::json!({"materials": {"density_kg_per_m3": 2650.0, "bond": bond},
                       "gravity_m_per_s2": [0.0, 0.0, 0.0], "stages": [{"kind": "settle", "max_steps": 1}]});
    (blocks, scene)
}

/// Small deterministic generator (splitmix64), uniform in [-1, 1).
pub struct Rng(pub u64);
impl Rng {
    pub fn u(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
    pub fn v(&mut self, s: f64) -> nalgebra::Vector3<f64> {
        nalgebra::Vector3::new(self.u() * s, self.u() * s, self.u() * s)
    }
}

/// Everything the step leaves behind, printed exactly (Debug prints each f64 so that it reads
/// back to the same bits, signed zeros included).
pub fn state(m: &bbm_sim::model::Model) -> String {
    format!("{:?}\n{:?}\n{:?}\n{:?}\n{}", m.contacts, m.bodies, m.energy, m.breaks, m.dt_s)
}
