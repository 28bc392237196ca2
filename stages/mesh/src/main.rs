//! `bbm-mesh INPUT --out DIR`: grain surfaces and bonded convex blocks.
//!
//! INPUT is labels.tif (bbm-segment; surfaces by bbm-surface's marching cubes) or one or
//! more closed .stl/.ply surfaces (each a grain, µm). Writes surfaces/grain-<label>.stl and
//! .ply, blocks.json, blocks.vtu and mesh.json into DIR, all atomically and only after
//! every grain succeeded.

use anyhow::{bail, Context, Result};
use bbm_blocks::merge::Merged;
use bbm_blocks::output::{blocks_file, blocks_vtu, GrainBlocks};
use bbm_blocks::{fill_sized, quality, BlocksError, FillOptions, Sizing, TetMesh};
use bbm_contracts::mesh::{GrainMeshReport, MeshReport, MeshTotals, SurfaceStats};
use bbm_contracts::ToolHeader;
use bbm_surface::TriMesh;
use clap::Parser;
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Parser, Debug)]
#[command(
    name = "bbm-mesh",
    version,
    about = "Fill each grain with bonded convex blocks (tetrahedra) that tile it exactly"
)]
struct Args {
    /// labels.tif from bbm-segment, or one or more closed .stl/.ply surfaces in µm (each a grain).
    #[arg(required = true)]
    input: Vec<PathBuf>,
    /// Output folder (created).
    #[arg(long)]
    out: PathBuf,
    /// Target maximum block edge, µm.
    #[arg(long, default_value_t = 60.0)]
    edge_um: f64,
    /// Minimum block edge, µm (default: edge / 3, then only reported). Given explicitly, a grain
    /// whose prepared surface (remeshed, refined) has a shorter edge is refused; interior and
    /// boundary-recovery edges are still only reported (edges_in_bounds_fraction in mesh.json).
    #[arg(long)]
    min_edge_um: Option<f64>,
    /// Target block count per grain instead of --edge-um (sized by mean block volume).
    #[arg(long)]
    blocks: Option<usize>,
    /// Surface edge target, µm: labels input is remeshed to it (default 0.85 × --edge-um, so
    /// remeshed edges stay under the max), and any surface is refined by bisection to at most
    /// 1.25 × it (default: 1.25 × --edge-um).
    #[arg(long)]
    surface_edge_um: Option<f64>,
    /// Grade: fine blocks within two edges of the surface, double-size lattice deeper inside.
    #[arg(long)]
    grade: bool,
    /// Merge neighbouring tets of each grain into convex polyhedra (exactly convex, coplanar
    /// triangles fused into polygon faces; edges at most --edge-um or their tets' longest,
    /// diameter at most 2 × --edge-um): fewer, grain-like blocks; one shared face per block pair.
    #[arg(long)]
    merge: bool,
    /// Replace each grain by a shape of equal volume at its centroid: "sphere".
    #[arg(long)]
    shape: Option<String>,
    /// Labels to mesh (labels input), comma-separated; default all.
    #[arg(long, value_delimiter = ',')]
    labels: Option<Vec<u32>>,
    /// Close grains touching the volume border against it (labels input).
    #[arg(long)]
    close_border: bool,
    /// Seed of the interior jitter and sliver perturbation.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Interior lattice jitter, fraction of the lattice spacing (0 to 0.5): each body-centred cubic
    /// lattice point moves by up to this much along each axis. The default's light jitter keeps the
    /// lattice's aligned planes of faces; larger values give an unstructured Delaunay mesh (and more
    /// sliver repair).
    #[arg(long, default_value_t = bbm_blocks::DEFAULT_LATTICE_JITTER)]
    lattice_jitter: f64,
    /// Worker threads (0 = all cores). Results do not depend on it.
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

struct Grain {
    label: u32,
    mesh: TriMesh,
    voxel_volume_um3: Option<f64>,
    voxel_um: Option<f64>,
    warnings: Vec<String>,
    /// Labels input: the marching-cubes surface before the remesh, and the remesh target, µm
    /// (for a finer retry when the remeshed surface cannot be filled).
    raw: Option<(TriMesh, f64)>,
}

/// Below this fraction of the mean block volume a block is flagged: an explicit DEM's time step
/// scales with the smallest block (√(m/k) ∝ size, and the rotational limit faster still), so one
/// such block can make the whole simulation several times longer (measured on the demo: a block of
/// 1% of the mean, edges 20–48 µm at a 150 µm target, cut dt 3.4×; it comes from the remeshed
/// surface: seeds 1–3 all keep it, `--surface-edge-um 110` instead of the default 127.5 removes it).
const SMALL_BLOCK_FRACTION: f64 = 0.05;

/// A warning when the grain's smallest block is under [`SMALL_BLOCK_FRACTION`] of the mean.
fn small_block_warning(min_um3: f64, mean_um3: f64, edge_min_um: f64) -> Option<String> {
    (mean_um3 > 0.0 && min_um3 < SMALL_BLOCK_FRACTION * mean_um3).then(|| {
        format!(
            "smallest block is {:.1}% of the mean block volume (shortest edge {edge_min_um:.1} um): it may set the \
             simulator's time step for the whole model (bbm-simulate's summary names the block in dt_limit); a \
             different --surface-edge-um may avoid it",
            100.0 * min_um3 / mean_um3
        )
    })
}

fn surface_stats(m: &TriMesh, voxel_volume_um3: Option<f64>, warnings: Vec<String>) -> SurfaceStats {
    let topo = m.topology();
    let a = m.area();
    let v = m.signed_volume();
    SurfaceStats {
        triangles: m.triangles.len(),
        vertices: m.vertices.len(),
        area_um2: a,
        enclosed_volume_um3: v,
        voxel_volume_um3,
        watertight: topo.is_watertight(),
        manifold: topo.is_manifold(),
        euler_characteristic: topo.euler_characteristic,
        sphericity: if a > 0.0 { std::f64::consts::PI.cbrt() * (6.0 * v.abs()).powf(2.0 / 3.0) / a } else { 0.0 },
        warnings,
    }
}

fn read_grains(args: &Args) -> Result<Vec<Grain>> {
    let first = &args.input[0];
    let ext = |p: &Path| p.extension().map(|e| e.to_string_lossy().to_lowercase()).unwrap_or_default();
    if matches!(ext(first).as_str(), "tif" | "tiff") {
        if args.input.len() > 1 {
            bail!("give one labels.tif, or one or more .stl/.ply surfaces, not a mix");
        }
        let vol = bbm_volume::read_volume(first).with_context(|| format!("reading {}", first.display()))?;
        let labels = vol.to_labels_u32().with_context(|| {
            format!("{}: not an integer label volume (give labels.tif from bbm-segment)", first.display())
        })?;
        let vox = labels.spacing.voxel_volume_um3().cbrt();
        let opts = bbm_surface::SurfaceOptions { close_border: args.close_border, ..Default::default() };
        let res = bbm_surface::grain_surfaces(&labels, args.labels.as_deref(), &opts)
            .with_context(|| format!("surfaces of {}", first.display()))?;
        if res.is_empty() {
            bail!("{}: holds no grains (no non-zero label)", first.display());
        }
        let mut out = Vec::new();
        for (l, r) in res {
            let s = r.with_context(|| format!("{}: grain {l}", first.display()))?;
            if !s.watertight {
                bail!("{}: grain {l} touches the volume border and its surface is cut open; pass --close-border to close it against the border", first.display());
            }
            out.push(Grain {
                label: l,
                mesh: s.mesh,
                voxel_volume_um3: Some(s.voxel_volume_um3),
                voxel_um: Some(vox),
                warnings: s.warnings,
                raw: None,
            });
        }
        Ok(out)
    } else {
        let ro = bbm_surface::io::ReadOptions { validate: true };
        args.input
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let mesh = match ext(p).as_str() {
                    "stl" => bbm_surface::io::read_stl(p, &ro),
                    "ply" => bbm_surface::io::read_ply(p, &ro),
                    _ => bail!("{}: unknown input type; give labels.tif or closed .stl/.ply surfaces", p.display()),
                }
                .with_context(|| format!("reading {}", p.display()))?;
                bbm_blocks::fill::check_closed(&mesh).with_context(|| format!("{}", p.display()))?;
                Ok(Grain {
                    label: i as u32 + 1,
                    mesh,
                    voxel_volume_um3: None,
                    voxel_um: None,
                    warnings: Vec::new(),
                    raw: None,
                })
            })
            .collect()
    }
}

/// Remesh targets (fractions of the first) of the retries of a grain that cannot be filled.
/// The finer ones (0.4, 0.3) rescue knife-edged real CT grains (1 µm voxels at `--edge-um 5`)
/// whose coarser remeshes all defeat recovery (docs/blocks.md).
const RETRY_FACTORS: [f64; 5] = [0.8, 0.65, 0.5, 0.4, 0.3];

/// Fill a grain; for labels input whose remeshed surface crosses itself or defeats boundary
/// recovery (needle/cap triangles from the remesh, knife-edge grains, the closed volume border),
/// remesh the marching-cubes surface finer ([`RETRY_FACTORS`] of the target) and retry, saying so.
fn fill_with_retry(g: &Grain, sizing: Sizing, base: &FillOptions) -> Result<(TetMesh, Option<String>)> {
    let e = match fill_sized(&g.mesh, sizing, base) {
        Ok(m) => return Ok((m, None)),
        Err(e) => e,
    };
    let retryable = matches!(e, BlocksError::Recovery { .. } | BlocksError::SelfIntersecting { .. });
    let Some((raw, target)) = g.raw.as_ref().filter(|_| retryable) else {
        return Err(e.into());
    };
    let mut last = e;
    for f in RETRY_FACTORS {
        let t = target * f;
        let Ok(s) = bbm_surface::remesh::isotropic_remesh(raw, t, &Default::default()) else {
            continue;
        };
        let mut o = base.clone();
        o.surface_edge_um = o.surface_edge_um.min(t / 0.85);
        if f < 0.5 {
            // Fine surfaces make many surface slivers; each perturbation round rebuilds the
            // whole grain, so bound the work (what remains is reported in mesh.json).
            o.perturb_rounds = o.perturb_rounds.min(2);
        }
        match fill_sized(&s, sizing, &o) {
            Ok(m) => {
                let w = format!(
                    "the surface remeshed at {target:.2} µm could not be filled ({last}); remeshed at {t:.2} µm instead (surface figures above are of the first remesh)"
                );
                return Ok((m, Some(w)));
            }
            Err(e) => last = e,
        }
    }
    Err(anyhow::Error::new(last).context(format!("also after remeshing finer than {target:.2} µm")))
}

/// The sphere of the grain's volume at its centroid: the coarsest icosphere whose mean edge is
/// at most `target_edge_um` (the surface edge the grain's own surface is remeshed to), remeshed
/// isotropically to that edge like the grain, so the equivalent-sphere model gets blocks of the
/// same size as the grain model it is compared with (an unrefined level-4 icosphere gave 2–6×
/// the grain model's block count).
fn equal_volume_sphere(m: &TriMesh, target_edge_um: f64) -> Result<TriMesh> {
    let v = m.signed_volume();
    let c = m.centroid();
    let mut subdiv = 0;
    let s = loop {
        let mut s = bbm_blocks::geom::icosphere(subdiv);
        // Scale so the polyhedron (not the ideal sphere) has the grain's volume.
        let k = (v / s.signed_volume()).cbrt();
        for p in s.vertices.iter_mut() {
            *p = [c[0] + k * p[0], c[1] + k * p[1], c[2] + k * p[2]];
        }
        if mean_edge_um(&s) <= target_edge_um || subdiv >= 6 {
            break s;
        }
        subdiv += 1;
    };
    bbm_surface::remesh::isotropic_remesh(&s, target_edge_um, &Default::default())
        .with_context(|| format!("remeshing the equivalent sphere to {target_edge_um:.1} µm"))
}

/// Mean edge length of a closed triangle mesh (each edge counted from both of its triangles).
fn mean_edge_um(m: &TriMesh) -> f64 {
    let d = |a: [f64; 3], b: [f64; 3]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
    let total: f64 = m
        .triangles
        .iter()
        .map(|t| {
            let p = t.map(|i| m.vertices[i as usize]);
            d(p[0], p[1]) + d(p[1], p[2]) + d(p[2], p[0])
        })
        .sum();
    total / (3 * m.triangles.len()).max(1) as f64
}

/// The surface edge a grain is remeshed to: `--surface-edge-um`, or just below the block edge,
/// or the mean edge of a regular tetrahedron of the mean block volume under `--blocks`.
fn surface_target_um(args: &Args, grain_volume_um3: f64) -> f64 {
    match (args.surface_edge_um, args.blocks) {
        (Some(s), _) => s,
        // Remeshed edges spread about ±20 % around the target: aim below the max
        // edge so that the blocks' surface edges stay within it.
        (None, None) => 0.85 * args.edge_um,
        // Mean edge of a regular tetrahedron of the mean block volume.
        (None, Some(n)) => (grain_volume_um3 / n as f64 * 6.0 * std::f64::consts::SQRT_2).cbrt(),
    }
}

/// `--edge-um` against each grain's size (equivalent diameter from its surface's volume) and voxel.
fn check_edge_fits(args: &Args, grains: &[Grain]) -> Result<()> {
    for g in grains {
        let v = g.mesh.signed_volume();
        let d = (6.0 * v / std::f64::consts::PI).cbrt();
        if args.blocks.is_none() && args.edge_um > d {
            bail!(
                "grain {}: --edge-um {} is larger than the grain (equivalent diameter {d:.1} µm); use a smaller edge",
                g.label,
                args.edge_um
            );
        }
        if let Some(vx) = g.voxel_um {
            if args.blocks.is_none() && args.edge_um < 2.0 * vx {
                bail!(
                    "--edge-um {} is smaller than two voxels ({:.2} µm): the surface cannot carry blocks that small",
                    args.edge_um,
                    2.0 * vx
                );
            }
        }
    }
    Ok(())
}

fn run(args: Args) -> Result<()> {
    let t0 = Instant::now();
    if !(args.edge_um > 0.0 && args.edge_um.is_finite()) {
        bail!("--edge-um {} must be a positive length in µm", args.edge_um);
    }
    let min_edge = args.min_edge_um.unwrap_or(args.edge_um / 3.0);
    if min_edge.is_nan() || min_edge <= 0.0 || min_edge > args.edge_um {
        bail!("--min-edge-um {min_edge} must be positive and not above --edge-um {}", args.edge_um);
    }
    if let Some(s) = &args.shape {
        if s != "sphere" {
            bail!("--shape {s}: only \"sphere\" is known");
        }
    }
    if args.blocks == Some(0) {
        bail!("--blocks must be at least 1");
    }
    let mut grains = read_grains(&args)?;
    // before the remeshing (seconds on a real CT volume): its volume is held within 0.5%, and
    // an equal-volume sphere keeps it
    check_edge_fits(&args, &grains)?;
    let pool = rayon::ThreadPoolBuilder::new().num_threads(args.threads).build().context("thread pool")?;
    // Surfaces from voxels are far finer than the blocks: remesh them isotropically to the block
    // scale first (issue 4), or the mesher fills every staircase triangle with its own sliver-prone
    // block. Closed STL/PLY inputs (e.g. the exact cube.stl) are used as given.
    if args.shape.is_none() {
        pool.install(|| {
            grains.par_iter_mut().filter(|g| g.voxel_um.is_some()).try_for_each(|g| -> Result<()> {
                let target = surface_target_um(&args, g.mesh.signed_volume());
                if !(target.is_finite() && target > 0.0) {
                    bail!("grain {}: surface edge {target} µm must be a positive length", g.label);
                }
                let remeshed = bbm_surface::remesh::isotropic_remesh(&g.mesh, target, &Default::default())
                    .with_context(|| format!("remeshing grain {} to {target:.1} µm", g.label))?;
                // a pinch the remesher could not lift below its promised angle: say so in mesh.json
                g.warnings.extend(bbm_surface::remesh::angle_warning(&remeshed));
                g.raw = Some((std::mem::replace(&mut g.mesh, remeshed), target));
                Ok(())
            })
        })?;
    }
    if args.shape.is_some() {
        for g in grains.iter_mut() {
            let target = surface_target_um(&args, g.mesh.signed_volume());
            g.mesh = equal_volume_sphere(&g.mesh, target).with_context(|| format!("grain {}", g.label))?;
        }
    }
    let sizing = match args.blocks {
        Some(n) => Sizing::Blocks(n),
        None => Sizing::EdgeUm(args.edge_um),
    };
    let mut base = FillOptions::for_edge(args.edge_um);
    base.seed = args.seed;
    bbm_blocks::check_lattice_jitter(args.lattice_jitter).context("--lattice-jitter")?;
    base.jitter = args.lattice_jitter;
    base.grade = args.grade;
    base.min_surface_edge_um = args.min_edge_um.unwrap_or(0.0);
    if let Some(s) = args.surface_edge_um {
        if s.is_nan() || s <= 0.0 {
            bail!("--surface-edge-um {s} must be positive");
        }
        base.surface_edge_um = s;
    }
    let bar = if args.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        let b = indicatif::ProgressBar::new(grains.len() as u64);
        b.set_style(indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} grains {elapsed}").unwrap());
        b
    };
    type Filled = (TetMesh, f64, Option<(Merged, f64)>, Option<String>);
    let results: Vec<Result<Filled>> = pool.install(|| {
        grains
            .par_iter()
            .map(|g| {
                let t = Instant::now();
                let (m, retry) = fill_with_retry(g, sizing, &base).with_context(|| format!("grain {}", g.label))?;
                let fill_s = t.elapsed().as_secs_f64();
                let merged = args.merge.then(|| {
                    let t = Instant::now();
                    let max_edge = if args.blocks.is_some() { m.stats.spacing_um / 0.9 } else { args.edge_um };
                    let mg = bbm_blocks::merge::merge(&m.points, &m.tets, max_edge);
                    (mg, t.elapsed().as_secs_f64())
                });
                bar.inc(1);
                Ok((m, fill_s, merged, retry))
            })
            .collect()
    });
    bar.finish_and_clear();
    let mut meshes = Vec::new();
    let mut merges = Vec::new();
    let failed: Vec<u32> = grains.iter().zip(&results).filter(|(_, r)| r.is_err()).map(|(g, _)| g.label).collect();
    if !failed.is_empty() {
        let n = grains.len();
        let mut errs = results.into_iter().filter_map(|r| r.err());
        let first = errs.next().unwrap();
        // Every failed grain with its reason, not only the first.
        let rest: String = errs.map(|e| format!("\n  {e:#}")).collect();
        let list: Vec<String> = failed.iter().map(|l| l.to_string()).collect();
        return Err(first.context(format!(
            "{} of {n} grains could not be filled (labels {}); nothing was written; mesh the others with --labels{}{}",
            failed.len(),
            list.join(", "),
            if rest.is_empty() { "" } else { "\nthe others:" },
            rest
        )));
    }
    for (g, r) in grains.iter_mut().zip(results) {
        let (m, s, mg, retry) = r?;
        meshes.push((m, s));
        merges.push(mg);
        g.warnings.extend(retry);
    }

    // Everything is built in memory before anything is written.
    let gb: Vec<GrainBlocks> = grains
        .iter()
        .zip(meshes.iter().zip(&merges))
        .map(|(g, ((m, _), mg))| GrainBlocks {
            label: g.label,
            mesh: m,
            surface_file: Some(format!("surfaces/grain-{}.stl", g.label)),
            merged: mg.as_ref().map(|x| &x.0),
        })
        .collect();
    let bf = blocks_file(&gb);
    let vtu = blocks_vtu(&bf);
    let mut reports = Vec::new();
    let mut totals = MeshTotals {
        grains: grains.len(),
        blocks: bf.blocks.len(),
        shared_faces: bf.shared_faces.len(),
        union_volume_um3: 0.0,
        surface_volume_um3: 0.0,
        min_dihedral_deg: 180.0,
        blocks_below_10deg: 0,
    };
    for ((g, (m, time_s)), mg) in grains.iter().zip(&meshes).zip(&merges) {
        let q = quality::measure(&m.points, &m.tets, (min_edge, args.edge_um));
        let mut mesher = serde_json::to_value(&m.stats)?;
        let mut n_blocks = q.blocks;
        if let Some((mg, merge_s)) = mg {
            n_blocks = mg.blocks.len();
            let per: Vec<usize> = mg.blocks.iter().map(|b| b.tets.len()).collect();
            let faces: usize = mg.blocks.iter().map(|b| b.faces.len()).sum();
            let polygons = mg.blocks.iter().flat_map(|b| &b.faces).filter(|f| f.len() > 3).count();
            let min_dih = mg
                .blocks
                .iter()
                .map(|b| bbm_blocks::merge::block_min_dihedral_deg(&m.points, &b.faces))
                .fold(180.0, f64::min);
            mesher["merge"] = serde_json::json!({
                "tets": q.blocks,
                "blocks": mg.blocks.len(),
                "tets_per_block_mean": q.blocks as f64 / mg.blocks.len().max(1) as f64,
                "tets_per_block_max": per.iter().max(),
                "faces_per_block_mean": faces as f64 / mg.blocks.len().max(1) as f64,
                "polygon_faces": polygons,
                "shared_faces": mg.shared.len(),
                "min_dihedral_deg": min_dih,
                "time_s": merge_s,
            });
        }
        totals.union_volume_um3 += m.stats.union_volume_um3;
        totals.surface_volume_um3 += m.stats.surface_volume_um3;
        totals.min_dihedral_deg = totals.min_dihedral_deg.min(q.min_dihedral_deg);
        totals.blocks_below_10deg += q.blocks_below_10deg;
        reports.push(GrainMeshReport {
            label: g.label,
            surface_file: format!("surfaces/grain-{}.stl", g.label),
            surface: surface_stats(&g.mesh, g.voxel_volume_um3, g.warnings.clone()),
            blocks: n_blocks,
            spacing_um: m.stats.spacing_um,
            edge_min_um: q.edge_min_um,
            edge_mean_um: q.edge_mean_um,
            edge_max_um: q.edge_max_um,
            edges_in_bounds_fraction: q.edges_in_bounds_fraction,
            union_volume_um3: m.stats.union_volume_um3,
            surface_volume_um3: m.stats.surface_volume_um3,
            min_dihedral_deg: q.min_dihedral_deg,
            max_dihedral_deg: q.max_dihedral_deg,
            blocks_below_10deg: q.blocks_below_10deg,
            min_volume_edge_ratio: q.min_volume_edge_ratio,
            block_volume_min_um3: q.block_volume_min_um3,
            block_volume_mean_um3: q.block_volume_mean_um3,
            block_warnings: small_block_warning(q.block_volume_min_um3, q.block_volume_mean_um3, q.edge_min_um)
                .into_iter()
                .collect(),
            mesher,
            histograms: serde_json::json!({
                "min_dihedral_deg": q.min_dihedral_histogram,
                "volume_edge_ratio": q.volume_edge_histogram,
                "edge_over_edge_um": q.edge_histogram,
            }),
            time_s: *time_s,
        });
    }
    let report = MeshReport {
        header: ToolHeader { tool: "bbm-mesh".into(), version: env!("CARGO_PKG_VERSION").into() },
        length_unit: "um".into(),
        parameters: serde_json::json!({
            "input": args.input.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
            "edge_um": args.edge_um,
            "min_edge_um": min_edge,
            "min_edge_enforced_on_surface": args.min_edge_um.is_some(),
            "blocks": args.blocks,
            "surface_edge_um": base.surface_edge_um,
            "grade": args.grade,
            "merge": args.merge,
            "shape": args.shape,
            "labels": args.labels,
            "close_border": args.close_border,
            "seed": args.seed,
            "threads": args.threads,
            "min_dihedral_target_deg": base.min_dihedral_deg,
            "interior_gap_spacings": base.gap,
            "lattice_jitter": base.jitter,
        }),
        grains: reports,
        totals,
        time_s: t0.elapsed().as_secs_f64(),
    };
    let json = serde_json::to_string(&bf)?;

    let out = &args.out;
    std::fs::create_dir_all(out.join("surfaces")).with_context(|| format!("creating {}", out.display()))?;
    for (g, (m, _)) in grains.iter().zip(&meshes) {
        let stl = out.join(format!("surfaces/grain-{}.stl", g.label));
        bbm_surface::io::write_stl(&m.surface, &stl).with_context(|| format!("writing {}", stl.display()))?;
        let ply = out.join(format!("surfaces/grain-{}.ply", g.label));
        bbm_surface::io::write_ply(&m.surface, &ply, bbm_surface::io::PlyFormat::BinaryLittleEndian)
            .with_context(|| format!("writing {}", ply.display()))?;
    }
    let w = |name: &str, bytes: &[u8]| -> Result<()> {
        let p = out.join(name);
        bbm_volume::atomic::write_bytes_atomic(&p, bytes).with_context(|| format!("writing {}", p.display()))
    };
    w("blocks.json", json.as_bytes())?;
    w("blocks.vtu", vtu.as_bytes())?;
    let mj = serde_json::to_string_pretty(&report)? + "\n";
    w("mesh.json", mj.as_bytes())?;
    for g in &report.grains {
        for msg in g.surface.warnings.iter().chain(&g.block_warnings) {
            eprintln!("bbm-mesh: warning: grain {}: {msg}", g.label);
        }
    }
    if !args.quiet {
        eprintln!(
            "bbm-mesh: {} grains, {} blocks, {} bonds, min dihedral {:.1}°, union/surface volume {:.12}, {:.2} s -> {}",
            report.totals.grains,
            report.totals.blocks,
            report.totals.shared_faces,
            report.totals.min_dihedral_deg,
            report.totals.union_volume_um3 / report.totals.surface_volume_um3,
            report.time_s,
            out.display()
        );
    }
    Ok(())
}

fn main() {
    let args = Args::parse();
    if let Err(e) = run(args) {
        eprintln!("bbm-mesh: error: {e:#}");
        std::process::exit(1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_block_of_one_percent_of_the_mean_is_flagged_and_an_even_mesh_is_not() {
        // the demo's case: 1% of the mean volume, shortest edge 19.8 um
        let w = small_block_warning(1.6e3, 1.5e5, 19.8).expect("flagged");
        assert!(w.contains("1.1% of the mean") && w.contains("dt_limit"), "{w}");
        assert_eq!(small_block_warning(0.2 * 1.5e5, 1.5e5, 60.0), None);
        assert_eq!(small_block_warning(0.0, 0.0, 0.0), None, "no blocks, no warning");
    }
}
