//! bbm-mesh end to end: the calibration cube, determinism, and bad input.

use bbm_contracts::blocks::BlocksFile;
use bbm_contracts::mesh::MeshReport;
use bbm_surface::TriMesh;
use std::path::Path;
use std::process::Command;

fn cube(side: f64, at: [f64; 3]) -> TriMesh {
    let v: Vec<[f64; 3]> = (0..8)
        .map(|i| {
            [at[0] + (i & 1) as f64 * side, at[1] + ((i >> 1) & 1) as f64 * side, at[2] + ((i >> 2) & 1) as f64 * side]
        })
        .collect();
    let q = |a: u32, b: u32, c: u32, d: u32| [[a, b, c], [a, c, d]];
    let mut t = Vec::new();
    for f in [q(0, 2, 3, 1), q(4, 5, 7, 6), q(0, 1, 5, 4), q(2, 6, 7, 3), q(0, 4, 6, 2), q(1, 3, 7, 5)] {
        t.extend(f);
    }
    TriMesh { vertices: v, triangles: t }
}

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_bbm-mesh"))
}

/// `bbm-mesh INPUT --out OUT ARGS...`, quiet.
fn mesh(input: &Path, out: &Path, args: &[&str]) -> std::process::Output {
    bin().arg(input).arg("--out").arg(out).args(args).arg("--quiet").output().unwrap()
}

fn write_stl(m: &TriMesh, p: &Path) {
    bbm_surface::io::write_stl(m, p).unwrap();
}

#[test]
fn calibration_cube_6600_blocks() {
    let d = tempfile::tempdir().unwrap();
    let stl = d.path().join("cube.stl");
    write_stl(&cube(1000.0, [0.0; 3]), &stl);
    let out = d.path().join("out");
    let r = mesh(&stl, &out, &["--blocks", "6600"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let bf: BlocksFile = serde_json::from_slice(&std::fs::read(out.join("blocks.json")).unwrap()).unwrap();
    assert_eq!(bf.length_unit, "um");
    assert_eq!(bf.grains.len(), 1);
    assert!((bf.grains[0].volume - 1e9).abs() <= 1e-9 * 1e9);
    assert!((5940..=7260).contains(&bf.blocks.len()), "{}", bf.blocks.len());
    let rep: MeshReport = serde_json::from_slice(&std::fs::read(out.join("mesh.json")).unwrap()).unwrap();
    assert_eq!(rep.header.tool, "bbm-mesh");
    assert!(rep.totals.min_dihedral_deg >= 10.0);
    assert_eq!(rep.totals.blocks, bf.blocks.len());
    for f in ["blocks.vtu", "surfaces/grain-1.stl", "surfaces/grain-1.ply"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let vtu = std::fs::read_to_string(out.join("blocks.vtu")).unwrap();
    assert!(vtu.contains("version=\"1.0\"") && vtu.contains("Name=\"faceoffsets\""));
}

#[test]
fn same_seed_same_bytes_any_thread_count() {
    let d = tempfile::tempdir().unwrap();
    let a = d.path().join("a.stl");
    let b = d.path().join("b.stl");
    write_stl(&cube(400.0, [0.0; 3]), &a);
    write_stl(&cube(300.0, [500.0, 0.0, 0.0]), &b);
    let run = |threads: &str, name: &str| {
        let out = d.path().join(name);
        let r = bin()
            .arg(&a)
            .arg(&b)
            .arg("--out")
            .arg(&out)
            .args(["--edge-um", "80", "--quiet", "--threads", threads])
            .output()
            .unwrap();
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        std::fs::read(out.join("blocks.json")).unwrap()
    };
    let x = run("1", "o1");
    let y = run("2", "o2");
    let z = run("2", "o3");
    assert_eq!(x, y);
    assert_eq!(y, z);
    let bf: BlocksFile = serde_json::from_slice(&x).unwrap();
    assert_eq!(bf.grains.len(), 2);
    // Shared faces never join blocks of different grains.
    for s in &bf.shared_faces {
        assert_eq!(bf.blocks[s.a as usize].grain, bf.blocks[s.b as usize].grain);
    }
}

fn assert_refused(args: &[&str], stl: &Path, out: &Path, what: &str) {
    let r = mesh(stl, out, args);
    assert!(!r.status.success(), "{what}: accepted");
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("error"), "{what}: {err}");
    assert!(!out.exists(), "{what}: left outputs");
}

/// `--lattice-jitter` reaches the fill and the report: a strongly jittered lattice gives a
/// different, still exact and sliver-free tiling, and `mesh.json` records the value used.
#[test]
fn lattice_jitter_changes_the_tiling_and_is_reported() {
    let d = tempfile::tempdir().unwrap();
    let stl = d.path().join("cube.stl");
    write_stl(&cube(500.0, [0.0; 3]), &stl);
    let run = |jitter: &str, name: &str| {
        let out = d.path().join(name);
        let r = mesh(&stl, &out, &["--edge-um", "80", "--lattice-jitter", jitter]);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        let bf: BlocksFile = serde_json::from_slice(&std::fs::read(out.join("blocks.json")).unwrap()).unwrap();
        let rep: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("mesh.json")).unwrap()).unwrap();
        (bf, rep)
    };
    let (light, light_rep) = run("0.04", "light");
    let (strong, strong_rep) = run("0.3", "strong");
    assert_eq!(light_rep["parameters"]["lattice_jitter"].as_f64(), Some(0.04), "{}", light_rep["parameters"]);
    assert_eq!(strong_rep["parameters"]["lattice_jitter"].as_f64(), Some(0.3), "{}", strong_rep["parameters"]);
    for (bf, rep) in [(&light, &light_rep), (&strong, &strong_rep)] {
        assert!((bf.grains[0].volume - 1.25e8).abs() <= 1e-9 * 1.25e8, "{}", bf.grains[0].volume);
        assert!(rep["totals"]["min_dihedral_deg"].as_f64().unwrap() >= 10.0);
    }
    assert_ne!(
        serde_json::to_string(&light.blocks).unwrap(),
        serde_json::to_string(&strong.blocks).unwrap(),
        "the jitter did not reach the fill"
    );
}

#[test]
fn bad_input_is_refused_without_outputs() {
    let d = tempfile::tempdir().unwrap();
    let good = d.path().join("cube.stl");
    write_stl(&cube(500.0, [0.0; 3]), &good);
    let out = d.path().join("out");
    assert_refused(&["--edge-um", "100", "--min-edge-um", "150"], &good, &out, "min edge above edge");
    assert_refused(&["--edge-um", "2000"], &good, &out, "edge larger than the grain");
    assert_refused(&["--edge-um", "-5"], &good, &out, "negative edge");
    assert_refused(&["--lattice-jitter", "0.6"], &good, &out, "lattice jitter above half a spacing");
    assert_refused(&["--lattice-jitter", "-0.1"], &good, &out, "negative lattice jitter");
    // Two interpenetrating boxes in one closed surface: refused upfront as self-intersecting.
    let mut two = cube(500.0, [0.0; 3]);
    let b = cube(500.0, [200.0, 150.0, 100.0]);
    let n = two.vertices.len() as u32;
    two.vertices.extend(b.vertices);
    two.triangles.extend(b.triangles.iter().map(|t| t.map(|v| v + n)));
    let crossing = d.path().join("crossing.stl");
    write_stl(&two, &crossing);
    assert_refused(&["--edge-um", "100"], &crossing, &out, "self-intersecting surface");
    // The refined 500 µm cube at 100 µm has surface edges near 62.5-125 µm: 90 is refused.
    assert_refused(&["--edge-um", "100", "--min-edge-um", "90"], &good, &out, "surface edges below --min-edge-um");
    let mut open = cube(500.0, [0.0; 3]);
    open.triangles.pop();
    let hole = d.path().join("open.stl");
    write_stl(&open, &hole);
    assert_refused(&[], &hole, &out, "surface with a hole");
    let txt = d.path().join("x.obj");
    std::fs::write(&txt, "nope").unwrap();
    assert_refused(&[], &txt, &out, "unknown format");
}

#[test]
fn min_edge_um_is_enforced_on_the_surface() {
    let d = tempfile::tempdir().unwrap();
    let stl = d.path().join("cube.stl");
    write_stl(&cube(500.0, [0.0; 3]), &stl);
    let run = |min: &str, out: &Path| mesh(&stl, out, &["--edge-um", "100", "--min-edge-um", min]);
    let bad = d.path().join("bad");
    let r = run("90", &bad);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success() && err.contains("shorter than --min-edge-um 90"), "{err}");
    assert!(!bad.exists());
    // Below the shortest refined surface edge it passes, and mesh.json says it was enforced.
    let ok = d.path().join("ok");
    let r = run("30", &ok);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let rep: MeshReport = serde_json::from_slice(&std::fs::read(ok.join("mesh.json")).unwrap()).unwrap();
    assert_eq!(rep.parameters["min_edge_enforced_on_surface"], true);
    let surf = bbm_surface::io::read_stl(&ok.join("surfaces/grain-1.stl"), &Default::default()).unwrap();
    assert!(!surf.triangles.is_empty());
}

/// `bbm-mesh` on a 500 µm cube grain with `--shape sphere` at `edge_um`; returns the output folder.
fn mesh_equal_volume_sphere(d: &Path, edge_um: &str) -> std::path::PathBuf {
    let stl = d.join("cube.stl");
    write_stl(&cube(500.0, [0.0; 3]), &stl);
    let out = d.join("out");
    let r = mesh(&stl, &out, &["--edge-um", edge_um, "--shape", "sphere"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    out
}

#[test]
fn equal_volume_sphere_keeps_volume() {
    let d = tempfile::tempdir().unwrap();
    let out = mesh_equal_volume_sphere(d.path(), "80");
    let rep: MeshReport = serde_json::from_slice(&std::fs::read(out.join("mesh.json")).unwrap()).unwrap();
    let g = &rep.grains[0];
    assert!((g.union_volume_um3 / 1.25e8 - 1.0).abs() < 0.01, "{}", g.union_volume_um3);
    assert!(g.surface.sphericity > 0.98, "{}", g.surface.sphericity);
}

/// Regression: `--shape sphere` used a level-4 icosphere whatever the block edge, so the
/// equivalent spheres of column3 got 2–6× the blocks of the grains they stand for.
#[test]
fn equal_volume_sphere_is_coarsened_to_the_block_scale() {
    let d = tempfile::tempdir().unwrap();
    let out = mesh_equal_volume_sphere(d.path(), "120");
    let s = bbm_surface::io::read_stl(&out.join("surfaces/grain-1.stl"), &Default::default()).unwrap();
    let len = |a: [f64; 3], b: [f64; 3]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
    let mean = s
        .triangles
        .iter()
        .map(|t| {
            let p = t.map(|i| s.vertices[i as usize]);
            len(p[0], p[1]) + len(p[1], p[2]) + len(p[2], p[0])
        })
        .sum::<f64>()
        / (3 * s.triangles.len()) as f64;
    // The grain's own surface would be remeshed to 0.85 × 120 = 102 µm.
    assert!((0.6 * 102.0..=1.3 * 102.0).contains(&mean), "mean surface edge {mean} µm");
    let bf: BlocksFile = serde_json::from_slice(&std::fs::read(out.join("blocks.json")).unwrap()).unwrap();
    // The level-4 icosphere (≈ 20 µm edges) gave 6,868 tets here; at the block scale ≈ 1,600.
    assert!(bf.blocks.len() < 3000, "{} blocks", bf.blocks.len());
}

#[test]
fn merge_fuses_tets_into_fewer_convex_blocks() {
    let d = tempfile::tempdir().unwrap();
    let stl = d.path().join("cube.stl");
    write_stl(&cube(500.0, [0.0; 3]), &stl);
    let run = |out: &str, extra: &[&str]| -> (serde_json::Value, serde_json::Value) {
        let o = d.path().join(out);
        let args: Vec<&str> = ["--edge-um", "100"].into_iter().chain(extra.iter().copied()).collect();
        let r = mesh(&stl, &o, &args);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        let b: serde_json::Value = serde_json::from_slice(&std::fs::read(o.join("blocks.json")).unwrap()).unwrap();
        let m: serde_json::Value = serde_json::from_slice(&std::fs::read(o.join("mesh.json")).unwrap()).unwrap();
        (b, m)
    };
    let (tets, _) = run("tets", &[]);
    let (merged, report) = run("merged", &["--merge"]);
    let nt = tets["blocks"].as_array().unwrap().len();
    let nb = merged["blocks"].as_array().unwrap().len();
    assert!(nb < nt, "{nb} merged blocks vs {nt} tets");
    let mg = &report["grains"][0]["mesher"]["merge"];
    assert_eq!(mg["tets"].as_u64().unwrap() as usize, nt);
    assert_eq!(mg["blocks"].as_u64().unwrap() as usize, nb);
    assert_eq!(report["totals"]["blocks"].as_u64().unwrap() as usize, nb);
    // Some block has more than four faces (it is not a tet).
    assert!(merged["blocks"].as_array().unwrap().iter().any(|b| b["faces"].as_array().unwrap().len() > 4));
}

/// Regression: a small knife-edged grain (480 voxels of 1 µm, synthetic: a noisy ellipsoid cut
/// by the volume corner, `tests/data/knife_edge_corner.tif`). With bbm-surface's remesh before its
/// quality pass, the remeshes at 0.85 × 5 µm and 0.8, 0.65, 0.5 × that all defeated boundary
/// recovery (needles of ~1°, sharp creases at the closed border), like 39 of 42 real CT grains
/// that failed, and only the 0.4 × retry filled it; with the quality pass it fills at once. Either
/// way it must fill exactly, and a retry must be reported with the remesh that was used.
#[test]
fn knife_edged_corner_grain_fills() {
    let d = tempfile::tempdir().unwrap();
    let tif = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/knife_edge_corner.tif");
    let out = d.path().join("out");
    let r = mesh(&tif, &out, &["--edge-um", "5", "--close-border"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let rep: MeshReport = serde_json::from_slice(&std::fs::read(out.join("mesh.json")).unwrap()).unwrap();
    assert_eq!(rep.grains.len(), 1);
    let g = &rep.grains[0];
    if let Some(w) = g.surface.warnings.iter().find(|w| w.contains("could not be filled")) {
        assert!(w.contains("remeshed at 4.25 µm could not be filled") && w.contains(" µm instead"), "{w}");
    }
    assert!(g.blocks > 0);
    assert!((g.union_volume_um3 / g.surface_volume_um3 - 1.0).abs() < 1e-9);
    // The voxel volume is 480 µm³; the remeshed surface keeps it within a few per cent.
    assert!((g.surface_volume_um3 / 480.0 - 1.0).abs() < 0.1, "{}", g.surface_volume_um3);
}
