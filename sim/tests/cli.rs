//! The `bbm-simulate` binary: outputs, determinism across thread counts, bad input and an
//! unstable time step (clear message, exit code 1, no partial outputs).

mod common;
use common::*;
use serde_json::json;
use std::path::Path;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_bbm-simulate"))
}

/// Run the binary on a case; returns (exit code, stderr).
fn run(scene: &Path, out: &Path, extra: &[&str]) -> (i32, String) {
    let o = bin().arg(scene).arg("--out").arg(out).arg("--quiet").args(extra).output().unwrap();
    (o.status.code().unwrap_or(-1), String::from_utf8_lossy(&o.stderr).into_owned())
}

fn assert_no_outputs(out: &Path) {
    if !out.exists() {
        return;
    }
    let names: Vec<String> =
        std::fs::read_dir(out).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    assert!(names.is_empty(), "partial outputs left: {names:?}");
}

/// Two cubes of six tetrahedra each (two grains), stacked with a small gap, between plates.
fn pack_case() -> (bbm_contracts::blocks::BlocksFile, serde_json::Value) {
    let mut blocks = cube_tets(0, 0, [0.0, 0.0, 1.0], 100.0);
    blocks.extend(cube_tets(6, 1, [10.0, 5.0, 103.0], 100.0));
    let bf = blocks_file(blocks, "um", vec![]);
    let scene = json!({
        "materials": {"density_kg_per_m3": 2650.0, "linear": {"modulus_pa": 1e9}, "wall": {"normal_stiffness_n_per_m": 1e5}},
        "walls": {"bottom_plate": {"point_m": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0]},
                  "top_plate": {"point_m": [0.0, 0.0, 250e-6], "normal": [0.0, 0.0, -1.0]}},
        "stages": [{"kind": "settle", "max_steps": 300},
                   {"kind": "load", "plate_speed_m_per_s": 0.05, "max_steps": 300, "max_displacement_m": 1e-6}],
        "output": {"history_every_steps": 10, "frame_every_steps": 200}
    });
    (bf, scene)
}

#[test]
fn run_writes_every_output_and_same_bits_on_one_and_two_threads() {
    let dir = tempfile::tempdir().unwrap();
    let (bf, scene) = pack_case();
    let p = write_case(dir.path(), &bf, scene);
    let (out1, out2) = (dir.path().join("out1"), dir.path().join("out2"));
    let (c1, e1) = run(&p, &out1, &["--threads", "1"]);
    assert_eq!(c1, 0, "{e1}");
    let (c2, e2) = run(&p, &out2, &["--threads", "2"]);
    assert_eq!(c2, 0, "{e2}");
    let h1 = std::fs::read(out1.join("history.csv")).unwrap();
    let h2 = std::fs::read(out2.join("history.csv")).unwrap();
    assert_eq!(h1, h2, "history differs between 1 and 2 threads");
    let text = String::from_utf8(h1).unwrap();
    let header = text.lines().next().unwrap();
    for col in ["step", "time_s", "plate_displacement_m", "top_plate_force_n", "kinetic_j", "slip_j", "contacts_active"]
    {
        assert!(header.split(',').any(|c| c == col), "missing column {col}");
    }
    assert!(text.lines().count() > 10);
    let s: bbm_contracts::summary::SummaryFile =
        serde_json::from_str(&std::fs::read_to_string(out1.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s.n_blocks, 12);
    assert_eq!(s.steps, 600);
    assert!(s.dt_s > 0.0 && s.dt_s <= 0.8 * s.dt_critical_s * 1.0000001, "{} vs {}", s.dt_s, s.dt_critical_s);
    assert!(s.peak_load_n > 0.0, "the top plate never touched the pack");
    assert!(s.contact_steps > 0);
    // the loops' CPU time (getrusage), in seconds: positive and within what the pool's threads
    // and the main thread could use in the run's wall time (a unit slip of 10⁶ fails this)
    #[cfg(unix)]
    {
        let cpu = s.loop_cpu_s.expect("loop_cpu_s on unix");
        assert!(
            cpu > 0.0 && cpu <= (s.threads + 1) as f64 * s.wall_time_s + 0.01,
            "{cpu} s against {} s",
            s.wall_time_s
        );
    }
    assert_eq!(s.stages.len(), 2);
    for f in ["run.pvd", "force_displacement.svg", "frames/00000.vtu"] {
        assert!(out1.join(f).exists(), "{f} missing");
    }
    let vtu = std::fs::read_to_string(out1.join("frames/00000.vtu")).unwrap();
    assert!(vtu.contains("Name=\"faceoffsets\"") && vtu.contains("Name=\"grain_id\"") && vtu.contains(" 42 "));
    assert!(!std::fs::read_dir(&out1).unwrap().any(|e| e.unwrap().file_name().to_string_lossy().starts_with(".bbm")));
}

/// `wall_contact_steps` is the plates' active contacts summed over the steps: with a history row
/// every step, the sum of the rows' `wall_contacts_active` (a count per pass, so a pass counted
/// twice or missed fails this).
#[test]
fn wall_contact_steps_sum_the_history_wall_contacts() {
    let dir = tempfile::tempdir().unwrap();
    let (bf, mut scene) = pack_case();
    scene["output"]["history_every_steps"] = json!(1);
    let p = write_case(dir.path(), &bf, scene);
    let out = dir.path().join("out");
    let (c, e) = run(&p, &out, &["--threads", "1"]);
    assert_eq!(c, 0, "{e}");
    let text = std::fs::read_to_string(out.join("history.csv")).unwrap();
    let mut lines = text.lines();
    let cols: Vec<&str> = lines.next().unwrap().split(',').collect();
    let (step, walls) = (
        cols.iter().position(|&c| c == "step").unwrap(),
        cols.iter().position(|&c| c == "wall_contacts_active").unwrap(),
    );
    let rows: Vec<(u64, u64)> = lines
        .map(|l| {
            let v: Vec<&str> = l.split(',').collect();
            (v[step].parse().unwrap(), v[walls].parse::<f64>().unwrap() as u64)
        })
        .collect();
    let s: bbm_contracts::summary::SummaryFile =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let per_step: u64 = rows.iter().filter(|r| r.0 >= 1).map(|r| r.1).sum();
    assert_eq!(rows.iter().filter(|r| r.0 >= 1).count() as u64, s.steps, "a history row per step");
    assert!(per_step > 0, "the plates never touched the pack");
    assert_eq!(s.wall_contact_steps, per_step);
}

#[test]
fn help_documents_every_option() {
    let o = bin().arg("--help").output().unwrap();
    assert!(o.status.success());
    let h = String::from_utf8_lossy(&o.stdout);
    for opt in ["--out", "--dt-factor", "--threads", "--quiet", "default", "0.8"] {
        assert!(h.contains(opt), "--help lacks {opt}");
    }
    let o = bin().output().unwrap();
    assert_eq!(o.status.code(), Some(2), "missing arguments are a usage error");
}

#[test]
fn timestep_above_the_stability_limit_stops_with_advice() {
    let dir = tempfile::tempdir().unwrap();
    let bf = blocks_file(vec![box_block(0, 0, [0.0, 0.0, 0.01], [1.0, 1.0, 1.01])], "mm", vec![]);
    let scene = json!({"materials": {"density_kg_per_m3": 2650.0, "linear": {"modulus_pa": 1e3},
                                     "wall": {"normal_stiffness_n_per_m": 1e4, "plate_friction": 0.0}},
                       "damping": {"kind": "none"},
                       "walls": {"bottom_plate": {"point_m": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0]}},
                       "stages": [{"kind": "settle", "max_steps": 2000}]});
    let p = write_case(dir.path(), &bf, scene);
    let out = dir.path().join("out");
    let (code, err) = run(&p, &out, &["--dt-factor", "3"]);
    assert_eq!(code, 1);
    assert!(err.contains("unstable") && err.contains("--dt-factor"), "{err}");
    assert_no_outputs(&out);
    // the same scene at the default factor runs
    let (code, err) = run(&p, &out, &[]);
    assert_eq!(code, 0, "{err}");
}

fn bad_case(blocks: bbm_contracts::blocks::BlocksFile, scene: serde_json::Value, expect: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let p = write_case(dir.path(), &blocks, scene);
    let out = dir.path().join("out");
    let (code, err) = run(&p, &out, &[]);
    assert_eq!(code, 1, "{err}");
    for e in expect {
        assert!(err.contains(e), "message lacks '{e}': {err}");
    }
    assert_no_outputs(&out);
}

fn one_cube_scene() -> serde_json::Value {
    json!({"materials": {"density_kg_per_m3": 2650.0}, "stages": [{"kind": "settle", "max_steps": 5}]})
}

#[test]
fn missing_blocks_file_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("scene.json");
    let mut s = one_cube_scene();
    s["format"] = "bbm-scene".into();
    s["format_version"] = 1.into();
    s["blocks_file"] = "nowhere/blocks.json".into();
    std::fs::write(&p, s.to_string()).unwrap();
    let out = dir.path().join("out");
    let (code, err) = run(&p, &out, &[]);
    assert_eq!(code, 1);
    assert!(err.contains("nowhere/blocks.json"), "{err}");
    assert_no_outputs(&out);
}

#[test]
fn inverted_block_is_named() {
    let mut b = box_block(3, 0, [0.0, 0.0, 0.0], [1.0, 1.0, 1.0]);
    b.id = 0;
    let mut bad = box_block(1, 0, [2.0, 0.0, 0.0], [3.0, 1.0, 1.0]);
    for f in &mut bad.faces {
        f.reverse();
    }
    bad_case(blocks_file(vec![b, bad], "mm", vec![]), one_cube_scene(), &["block 1", "inverted"]);
}

#[test]
fn nonconvex_block_is_named() {
    let mut b = box_block(0, 0, [0.0, 0.0, 0.0], [1.0, 1.0, 1.0]);
    b.vertices[7] = [0.6, 0.6, 0.6];
    b.faces = vec![
        vec![0, 2, 3, 1],
        vec![4, 5, 7],
        vec![4, 7, 6],
        vec![0, 1, 5, 4],
        vec![2, 6, 7],
        vec![2, 7, 3],
        vec![0, 4, 6, 2],
        vec![1, 3, 7],
        vec![1, 7, 5],
    ];
    bad_case(blocks_file(vec![b], "mm", vec![]), one_cube_scene(), &["block 0", "not convex"]);
}

#[test]
fn zero_density_and_negative_stiffness_are_named() {
    let bf = blocks_file(vec![box_block(0, 0, [0.0, 0.0, 0.0], [1.0, 1.0, 1.0])], "mm", vec![]);
    let mut s = one_cube_scene();
    s["materials"]["density_kg_per_m3"] = 0.0.into();
    bad_case(bf.clone(), s, &["density_kg_per_m3"]);
    let mut s = one_cube_scene();
    s["materials"]["wall"] = json!({"normal_stiffness_n_per_m": -5.0});
    bad_case(bf.clone(), s, &["normal_stiffness_n_per_m"]);
    let mut s = one_cube_scene();
    s["materials"]["linear"] = json!({"modulus_pa": 0.0});
    bad_case(bf, s, &["linear.modulus_pa"]);
}

#[test]
fn overlapping_grains_are_named() {
    let bf = blocks_file(
        vec![box_block(0, 0, [0.0, 0.0, 0.0], [1.0, 1.0, 1.0]), box_block(1, 1, [0.8, 0.0, 0.0], [1.8, 1.0, 1.0])],
        "mm",
        vec![],
    );
    bad_case(bf, one_cube_scene(), &["blocks 0 (grain 0) and 1 (grain 1)", "overlap"]);
}

#[test]
fn plate_inside_blocks_is_named() {
    let bf = blocks_file(vec![box_block(0, 0, [0.0, 0.0, 0.0], [1.0, 1.0, 1.0])], "mm", vec![]);
    let mut s = one_cube_scene();
    s["walls"] = json!({"top_plate": {"point_m": [0.0, 0.0, 0.5e-3], "normal": [0.0, 0.0, -1.0]}});
    bad_case(bf, s, &["top_plate", "block 0"]);
}

/// A bonded Kuhn cube (six tetrahedra of one grain, bonds on their shared faces) crushed between
/// plates: bonds are reported, frames carry fragments, the summary carries fracture results.
#[test]
fn bonded_cube_run_reports_bonds_and_fracture() {
    let dir = tempfile::tempdir().unwrap();
    let blocks = cube_tets(0, 0, [0.0, 0.0, 0.0], 100.0);
    let faces = tet_shared_faces(&blocks);
    assert_eq!(faces.len(), 6);
    let bf = blocks_file(blocks, "um", faces);
    let scene = json!({
        "materials": {"density_kg_per_m3": 2650.0, "bond": {}, "wall": {"normal_stiffness_n_per_m": 1e6}},
        "gravity_m_per_s2": [0.0, 0.0, 0.0],
        "walls": {"bottom_plate": {"point_m": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0]},
                  "top_plate": {"point_m": [0.0, 0.0, 101e-6], "normal": [0.0, 0.0, -1.0]}},
        "stages": [{"kind": "load", "plate_speed_m_per_s": 0.035, "max_steps": 300}],
        "output": {"history_every_steps": 50}
    });
    let p = write_case(dir.path(), &bf, scene);
    let out = dir.path().join("out");
    let (code, err) = run(&p, &out, &[]);
    assert_eq!(code, 0, "{err}");
    let s: bbm_contracts::summary::SummaryFile =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let b = s.bonds.expect("bond summary");
    assert_eq!((b.shared_faces, b.bonds_created), (6, 6), "{:?}", b.not_bonded);
    let f = s.fracture.expect("fracture summary");
    assert!(f.get("bonds_broken").is_some(), "{f}");
    assert!(s.peak_load_n > 0.0);
    let vtu = std::fs::read_to_string(out.join("frames/00000.vtu")).unwrap();
    assert!(vtu.contains("Name=\"fragment\"") && vtu.contains("Name=\"intact_bonds\""));
}

/// Ctrl-C (SIGINT) on a long run: the step in progress finishes, the outputs of the run so far are
/// written (the stage ends "interrupted", the load stage never starts), and the exit code is 130.
#[cfg(unix)]
#[test]
fn interrupt_writes_the_run_so_far_and_exits_130() {
    let dir = tempfile::tempdir().unwrap();
    let (bf, mut scene) = pack_case();
    // a settle stage that would run for hours
    scene["stages"][0] = json!({"kind": "settle", "max_steps": 1_000_000_000u64, "min_steps": 1_000_000_000u64});
    let p = write_case(dir.path(), &bf, scene);
    let out = dir.path().join("out");
    let mut child = bin().arg(&p).arg("--out").arg(&out).arg("--quiet").arg("--threads").arg("1").spawn().unwrap();
    // the staging folder appears once the handler is installed and the run is built
    let staging = out.join(format!(".bbm-simulate.partial-{}", child.id()));
    let t0 = std::time::Instant::now();
    while !staging.exists() {
        assert!(t0.elapsed().as_secs() < 60, "the run never started");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    std::thread::sleep(std::time::Duration::from_millis(300));
    let pid = i32::try_from(child.id()).unwrap();
    // SAFETY: kill(2) on our own child's pid
    assert_eq!(unsafe { libc::kill(pid, libc::SIGINT) }, 0);
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130), "{status:?}");
    let s: bbm_contracts::summary::SummaryFile =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s.stages.len(), 1, "stages after the interrupted one must not run");
    assert_eq!(s.stages[0].end_reason, bbm_sim::run::INTERRUPTED);
    assert!(s.steps > 0 && s.steps < 1_000_000_000);
    let history = std::fs::read_to_string(out.join("history.csv")).unwrap();
    let last_step: u64 = history.lines().last().unwrap().split(',').next().unwrap().parse().unwrap();
    assert_eq!(last_step, s.steps, "the last history row is the step the run stopped at");
    for f in ["run.pvd", "frames/00000.vtu"] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    assert!(!staging.exists(), "staging folder left behind");
}

/// The library side of the stop flag: set before the run, the first stage ends after its first step
/// and the later stages are skipped, with every output written.
#[test]
fn a_stop_flag_set_before_the_run_ends_it_after_one_step() {
    use std::sync::{atomic::AtomicBool, Arc};
    let dir = tempfile::tempdir().unwrap();
    let (bf, scene) = pack_case();
    let p = write_case(dir.path(), &bf, scene);
    let out = dir.path().join("out");
    let opts = bbm_sim::run::RunOptions {
        threads: Some(1),
        stop: Some(Arc::new(AtomicBool::new(true))),
        ..Default::default()
    };
    let res = bbm_sim::run::run_file(&p, &out, &opts, &mut |_| {}).unwrap();
    assert_eq!(res.summary.steps, 1);
    assert_eq!(res.summary.stages.len(), 1);
    assert_eq!(res.summary.stages[0].end_reason, bbm_sim::run::INTERRUPTED);
    assert!(out.join("summary.json").exists() && out.join("history.csv").exists());
}
