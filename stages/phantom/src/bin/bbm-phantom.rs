//! `bbm-phantom SCENE --out DIR`: synthetic SMT-like scan with ground truth
//! (volume.tif, truth.tif, phantom.json; cube.stl for the cube). docs/phantom.md.
//!
//! Exit codes: 0 ok, 1 failed (I/O), 2 bad usage (nothing is written).

use anyhow::Context;
use bbm_contracts::phantom::PhantomTimings;
use bbm_phantom::render::{self, RenderInput, ScanParams};
use bbm_phantom::scene::{self, ContainerKind, SceneKind, SceneParams};
use bbm_phantom::{output, PhantomError};
use clap::{Parser, ValueEnum};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

#[derive(Debug, Clone, Copy, ValueEnum)]
enum SceneArg {
    /// 1 mm single-crystal silica cube (calibration specimen); also writes cube.stl.
    Cube,
    /// One rough Ottawa-like grain, 0.6–0.85 mm.
    Grain,
    /// Three grains stacked in a 1 mm inner-diameter acrylic mold (4.95 µm/voxel).
    Column3,
    /// N grains dropped into a box or cylinder, SIZE³ voxels.
    Pack,
    /// Two overlapping spheres with a chosen neck ratio (segmentation failure map).
    TwoGrains,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum ContainerArg {
    Box,
    Cylinder,
}

/// Synthetic micro-CT scans of sand with exact ground truth.
#[derive(Debug, Parser)]
#[command(name = "bbm-phantom", version, about, long_about = None, allow_negative_numbers = true)]
struct Args {
    /// Scene to generate.
    #[arg(value_enum)]
    scene: SceneArg,
    /// Output folder (created if missing): volume.tif, truth.tif, phantom.json.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Random seed (grain shapes, placement, noise).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Voxel edge in µm [default: cube 10, grain 6, column3 4.95, two-grains 5,
    /// pack: chosen so that the grains fit the SIZE³ grid].
    #[arg(long, value_name = "UM")]
    voxel_um: Option<f64>,
    /// Signal-to-noise ratio (quartz − air grey) / noise σ; "inf" for no noise.
    #[arg(long, default_value_t = 10.0)]
    snr: f64,
    /// Point-spread (Gaussian blur) σ in voxels; 0 for none.
    #[arg(long, value_name = "VOXELS", default_value_t = 1.0)]
    blur_voxels: f64,
    /// Pack only: grid edge in voxels (the volume is SIZE³) [default: 256].
    #[arg(long, value_name = "VOXELS")]
    size: Option<usize>,
    /// Pack only: number of grains [default: 40].
    #[arg(long)]
    grains: Option<usize>,
    /// Pack only: container the grains are dropped into (cylinder adds an acrylic wall).
    #[arg(long, value_enum, default_value_t = ContainerArg::Box)]
    container: ContainerArg,
    /// Two-grains only: contact neck radius / smaller grain radius, in [0, 0.95).
    #[arg(long, default_value_t = 0.3)]
    neck_ratio: f64,
    /// Two-grains only: second sphere radius / first.
    #[arg(long, default_value_t = 1.0)]
    radius_ratio: f64,
    /// Two-grains only: first sphere radius in µm.
    #[arg(long, value_name = "UM", default_value_t = 100.0)]
    grain_radius_um: f64,
    /// Rough grains: relative amplitude of the lowest roughness mode, in [0, 0.1].
    #[arg(long, default_value_t = 0.04)]
    roughness: f64,
    /// Column3/pack: extra overlap at each stacking contact, in voxels (sets the contact areas).
    #[arg(long, value_name = "VOXELS", default_value_t = 1.0)]
    contact_overlap_vox: f64,
    /// Sub-samples per axis in boundary voxels (partial volume), 1 to 16.
    #[arg(long, default_value_t = 4)]
    supersample: usize,
    /// Signal-dependent (Poisson) noise instead of Gaussian, same σ at the quartz level.
    #[arg(long)]
    poisson: bool,
    /// No progress bar and no summary.
    #[arg(long)]
    quiet: bool,
}

enum Failure {
    Usage(anyhow::Error),
    Failed(anyhow::Error),
}

fn usage(e: PhantomError) -> Failure {
    match e {
        PhantomError::InvalidParameter { .. } | PhantomError::DoesNotFit { .. } | PhantomError::TooLarge { .. } => {
            Failure::Usage(e.into())
        }
    }
}

fn run(args: Args) -> Result<(), Failure> {
    let t0 = Instant::now();
    let kind = match args.scene {
        SceneArg::Cube => SceneKind::Cube,
        SceneArg::Grain => SceneKind::Grain,
        SceneArg::Column3 => SceneKind::Column3,
        SceneArg::Pack => SceneKind::Pack,
        SceneArg::TwoGrains => SceneKind::TwoGrains,
    };
    let mut sp = SceneParams::new(kind);
    sp.seed = args.seed;
    sp.voxel_um = args.voxel_um;
    sp.size = args.size;
    sp.grains = args.grains;
    sp.neck_ratio = args.neck_ratio;
    sp.radius_ratio = args.radius_ratio;
    sp.grain_radius_um = args.grain_radius_um;
    sp.roughness = args.roughness;
    sp.contact_overlap_vox = args.contact_overlap_vox;
    sp.container = match args.container {
        ContainerArg::Box => ContainerKind::Box,
        ContainerArg::Cylinder => ContainerKind::Cylinder,
    };
    let scan = ScanParams {
        snr: args.snr,
        blur_sigma_vox: args.blur_voxels,
        poisson: args.poisson,
        supersample: args.supersample,
        seed: args.seed,
        ..ScanParams::default()
    };
    render::validate(&scan).map_err(usage)?;
    scene::validate(&sp).map_err(usage)?;
    let scene = scene::build(&sp).map_err(usage)?;
    scene.grid.check().map_err(usage)?;
    let t_build = t0.elapsed().as_secs_f64();

    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create output folder {}", args.out.display()))
        .map_err(Failure::Failed)?;
    let [nz, ny, nx] = scene.grid.shape_zyx;
    let bar = if args.quiet || scene.grid.len() < 4_000_000 {
        indicatif::ProgressBar::hidden()
    } else {
        let b = indicatif::ProgressBar::new(2 * nz as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template("rendering {bar:40} {pos}/{len} slices {elapsed}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b
    };
    let t1 = Instant::now();
    let input = RenderInput { grains: &scene.grains, mold: scene.mold.as_ref(), grid: scene.grid };
    let rendered = render::render(&input, &scan, &|n| bar.inc(n)).map_err(usage)?;
    bar.finish_and_clear();
    let t_render = t1.elapsed().as_secs_f64();
    let t2 = Instant::now();
    let written = output::write_outputs(&args.out, &scene, &rendered, || {
        let timings = PhantomTimings { build: t_build, render: t_render, write: t2.elapsed().as_secs_f64() };
        output::report(&scene, &scan, &rendered.truth, timings)
    })
    .with_context(|| format!("cannot write the phantom into {}", args.out.display()))
    .map_err(Failure::Failed)?;

    if !args.quiet {
        let d: Vec<f64> = scene.grains.iter().map(|g| g.equivalent_diameter_um()).collect();
        let (dmin, dmax) = d.iter().fold((f64::INFINITY, 0.0f64), |(a, b), &v| (a.min(v), b.max(v)));
        println!("bbm-phantom: scene {} (seed {})", kind.name(), args.seed);
        println!(
            "  volume    {nx} x {ny} x {nz} voxels (x y z), {:.3} um/voxel, u16, SNR {}, blur {} voxel",
            scene.voxel_um, args.snr, args.blur_voxels
        );
        println!(
            "  shapes    {} {} (equivalent diameter {:.0}-{:.0} um), {} grain contacts, {} wall contacts",
            d.len(),
            if kind == SceneKind::Cube { "cube" } else { "grains" },
            dmin,
            dmax,
            scene.contacts.len(),
            scene.wall_contacts.len()
        );
        if let Some(m) = &scene.mold {
            println!("  mold      acrylic, inner diameter {:.0} um (not a grain in truth)", 2.0 * m.inner_radius_um);
        }
        let mut files = vec![written.volume, written.truth, written.report];
        files.extend(written.surface);
        println!("  wrote     {}", files.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", "));
        println!("  time      build {t_build:.2} s, render {t_render:.2} s, write {:.2} s", t2.elapsed().as_secs_f64());
    }
    Ok(())
}

fn main() -> ExitCode {
    let args = Args::parse();
    match run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Usage(e)) => {
            eprintln!("bbm-phantom: error: {e:#}");
            ExitCode::from(2)
        }
        Err(Failure::Failed(e)) => {
            eprintln!("bbm-phantom: error: {e:#}");
            ExitCode::from(1)
        }
    }
}
