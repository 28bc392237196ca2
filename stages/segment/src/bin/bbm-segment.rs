//! `bbm-segment INPUT --out DIR`: one label per sand grain (docs/segment.md).
//!
//! Exit codes: 0 done, 1 failed (bad input data, I/O), 2 bad usage (parameters).
//! Nothing is left in DIR on failure: outputs are staged in a hidden folder inside DIR and
//! moved in only when everything has been written.

use anyhow::{bail, Context};
use bbm_contracts::segment::{
    EdgeCheckRecord, InputRecord, SegmentParameters, SegmentReport, ThresholdRecord, SEGMENT_FORMAT_VERSION,
};
use bbm_contracts::ToolHeader;
use bbm_segment::accuracy::compare_labels;
use bbm_segment::diffusion::{DiffusionParams, MAX_DT};
use bbm_segment::pipeline::{segment_owned, Observer, SegmentOutput, SegmentParams, STEPS};
use bbm_segment::threshold::ThresholdMode;
use bbm_segment::{Connectivity, Dims, SegmentError};
use bbm_volume::atomic::write_json_atomic;
use bbm_volume::{read_volume, AnyVolume, Volume};
use clap::Parser;
use indicatif::{ProgressBar, ProgressStyle};
use ndarray::ArrayView3;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Segment a micro-CT volume of sand into one label per grain: anisotropic diffusion,
/// Otsu threshold (3-class when a mold is present), clean-up, exact distance transform,
/// h-maxima markers and a marker-controlled watershed. Writes DIR/labels.tif and
/// DIR/segment.json.
#[derive(Parser, Debug)]
#[command(name = "bbm-segment", version)]
struct Args {
    /// Input volume: multi-page TIFF, folder of TIFF slices, or raw + JSON sidecar (u8, u16, u32 or f32).
    input: PathBuf,
    /// Output folder (created if missing). Gets labels.tif and segment.json.
    #[arg(long)]
    out: PathBuf,
    /// Diffusion iterations (0 = no filtering).
    #[arg(long, default_value_t = 10, allow_negative_numbers = true)]
    iterations: i64,
    /// Diffusion conductance K, in grey values [default: 2 × the estimated noise σ].
    #[arg(long, allow_negative_numbers = true)]
    conductance: Option<f32>,
    /// Diffusion time step (at most 1/16, the stable bound of the 3D scheme).
    #[arg(long, default_value_t = MAX_DT)]
    dt: f32,
    /// Sand grey range LO:HI of the filtered image, inclusive, instead of Otsu (Avizo's interactive thresholding).
    #[arg(long, value_name = "LO:HI", allow_hyphen_values = true)]
    threshold: Option<String>,
    /// Phases in the scan: 2 (air, sand), 3 (air, mold, sand; the mold never becomes sand) or auto (count histogram peaks).
    #[arg(long, default_value = "auto")]
    phases: String,
    /// Remove sand components smaller than this many voxels.
    #[arg(long, default_value_t = 100)]
    min_voxels: u64,
    /// h of the h-maxima markers, in voxels (Avizo's marker extent); > 0. Larger merges more.
    #[arg(long, default_value_t = 2.0, allow_negative_numbers = true)]
    marker_h: f32,
    /// Watershed connectivity: 6 or 26.
    #[arg(long, default_value_t = 6)]
    connectivity: u32,
    /// Truth label volume (same shape): adds an accuracy block to segment.json.
    #[arg(long)]
    truth: Option<PathBuf>,
    /// Also write the intermediates filtered.tif (f32), binary.tif (u8) and distance.tif (f32, voxels).
    #[arg(long)]
    keep: bool,
    /// Do not fill air cavities enclosed in sand.
    #[arg(long)]
    no_fill: bool,
    /// Skip the ambiguity checks (second marker pass, convexity sampling).
    #[arg(long)]
    no_checks: bool,
    /// Worker threads [default: all cores].
    #[arg(long)]
    threads: Option<usize>,
    /// No progress bar and no summary.
    #[arg(long)]
    quiet: bool,
}

/// Errors that are the user's parameters (exit 2) rather than the data (exit 1).
#[derive(Debug)]
struct Usage(String);
impl std::fmt::Display for Usage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for Usage {}

fn usage(msg: impl Into<String>) -> anyhow::Error {
    anyhow::Error::new(Usage(msg.into()))
}

fn params_from(a: &Args) -> anyhow::Result<SegmentParams> {
    if a.iterations < 0 {
        return Err(usage(format!("--iterations {} is negative: give 0 (no filtering) or more", a.iterations)));
    }
    let iterations = u32::try_from(a.iterations).map_err(|_| usage("--iterations is too large"))?;
    let threshold = match (&a.threshold, a.phases.as_str()) {
        (Some(r), _) => {
            let (lo, hi) = r.split_once(':').ok_or_else(|| usage(format!("--threshold {r}: expected LO:HI")))?;
            let lo: f32 = lo.trim().parse().map_err(|_| usage(format!("--threshold {r}: LO is not a number")))?;
            let hi: f32 = hi.trim().parse().map_err(|_| usage(format!("--threshold {r}: HI is not a number")))?;
            if !(lo.is_finite() && hi.is_finite()) || lo > hi {
                return Err(usage(format!("--threshold {r}: need finite LO <= HI")));
            }
            ThresholdMode::Range { lo, hi }
        }
        (None, "auto") => ThresholdMode::Auto,
        (None, "2") => ThresholdMode::Otsu2,
        (None, "3") => ThresholdMode::Otsu3,
        (None, p) => return Err(usage(format!("--phases {p}: expected 2, 3 or auto"))),
    };
    let connectivity = Connectivity::from_count(a.connectivity)
        .ok_or_else(|| usage(format!("--connectivity {}: expected 6 or 26", a.connectivity)))?;
    let p = SegmentParams {
        diffusion: DiffusionParams { iterations, conductance: a.conductance, dt: a.dt },
        threshold,
        fill_cavities: !a.no_fill,
        min_voxels: a.min_voxels,
        marker_h: a.marker_h,
        connectivity,
        checks: !a.no_checks,
    };
    p.validate().map_err(|e| usage(e.to_string()))?;
    if a.threads == Some(0) {
        return Err(usage("--threads 0: give at least 1"));
    }
    Ok(p)
}

/// Progress bar and the writer of intermediates into the staging folder.
struct Cli {
    bar: Option<ProgressBar>,
    stage: PathBuf,
    keep: bool,
    spacing: bbm_volume::Spacing,
    origin: bbm_volume::Origin,
}

impl Cli {
    fn write<T: bbm_volume::Voxel>(&self, name: &str, v: ArrayView3<T>) -> Result<(), String> {
        let vol = Volume { data: v.to_owned(), spacing: self.spacing, origin: self.origin };
        let p = self.stage.join(name);
        bbm_volume::write_tiff(&vol, &p).map_err(|e| format!("{}: {e}", p.display()))
    }
}

impl Observer for Cli {
    fn step(&mut self, name: &str, index: usize, total: usize) {
        if let Some(b) = &self.bar {
            b.set_length(total as u64);
            b.set_position(index as u64);
            b.set_message(name.to_string());
        }
    }
    fn wants_intermediates(&self) -> bool {
        self.keep
    }
    fn filtered(&mut self, v: ArrayView3<f32>) -> Result<(), String> {
        self.write("filtered.tif", v)
    }
    fn binary(&mut self, v: ArrayView3<u8>) -> Result<(), String> {
        self.write("binary.tif", v)
    }
    fn distance(&mut self, v: ArrayView3<f32>) -> Result<(), String> {
        self.write("distance.tif", v)
    }
}

fn run_pipeline(vol: AnyVolume, p: &SegmentParams, obs: &mut Cli) -> Result<SegmentOutput, SegmentError> {
    let (s, o) = (vol.spacing(), vol.origin());
    match vol {
        AnyVolume::U8(v) => segment_owned(v.data, s, o, p, obs),
        AnyVolume::U16(v) => segment_owned(v.data, s, o, p, obs),
        AnyVolume::U32(v) => segment_owned(v.data, s, o, p, obs),
        AnyVolume::F32(v) => segment_owned(v.data, s, o, p, obs),
    }
}

/// What the report needs to know of the input once the input itself is gone.
struct InputInfo {
    dtype: &'static str,
    shape_zyx: [usize; 3],
    spacing: bbm_volume::Spacing,
    origin: bbm_volume::Origin,
}

fn build_report(a: &Args, p: &SegmentParams, vol: &InputInfo, out: &SegmentOutput, threads: usize) -> SegmentReport {
    let r = &out.report;
    let s = vol.spacing;
    let o = vol.origin;
    let t = &r.threshold;
    SegmentReport {
        header: ToolHeader { tool: "bbm-segment".into(), version: env!("CARGO_PKG_VERSION").into() },
        format_version: SEGMENT_FORMAT_VERSION,
        input: InputRecord {
            path: a.input.display().to_string(),
            dtype: vol.dtype.into(),
            shape_zyx: vol.shape_zyx,
            spacing_um: [s.x_um, s.y_um, s.z_um],
            origin_um: [o.x_um, o.y_um, o.z_um],
        },
        parameters: SegmentParameters {
            iterations: r.diffusion.iterations,
            conductance: r.diffusion.conductance,
            conductance_auto: p.diffusion.conductance.is_none(),
            dt: r.diffusion.dt,
            phases: if a.threshold.is_some() { "range".into() } else { a.phases.clone() },
            threshold_range: match p.threshold {
                ThresholdMode::Range { lo, hi } => Some([lo, hi]),
                _ => None,
            },
            fill_cavities: p.fill_cavities,
            min_voxels: p.min_voxels,
            marker_h_vox: p.marker_h,
            connectivity: p.connectivity.count(),
            threads,
        },
        noise_sigma: r.diffusion.noise_sigma,
        threshold: ThresholdRecord {
            method: t.method.into(),
            phases: t.phases,
            thresholds: t.thresholds.clone(),
            sand_lo: t.sand_lo,
            sand_hi: t.sand_hi.is_finite().then_some(t.sand_hi),
            mold_sand_lo: t.mold_level,
            sand_fraction: r.sand_fraction,
        },
        edge_check: EdgeCheckRecord {
            mid_level: r.edge.mid_level,
            samples: r.edge.samples,
            mean_shift_vox: r.edge.mean_shift_vox,
            p95_shift_vox: r.edge.p95_shift_vox,
        },
        cleanup: r.cleanup.clone(),
        markers: r.markers,
        grains_found: out.n_grains,
        label_dtype: if out.n_grains <= u16::MAX as u32 { "u16".into() } else { "u32".into() },
        label_order: "marker first voxel, z-y-x raster order".into(),
        grains: r.grains.clone(),
        steps: r.steps.clone(),
        total_wall_s: r.total_wall_s,
        peak_rss_mib: r.peak_rss_mib,
        accuracy: None,
        warnings: r.warnings.clone(),
    }
}

fn real_main(a: &Args) -> anyhow::Result<()> {
    let params = params_from(a)?;
    let pool = {
        let mut b = rayon::ThreadPoolBuilder::new();
        if let Some(n) = a.threads {
            b = b.num_threads(n);
        }
        b.build().context("cannot start the worker threads")?
    };
    let vol = read_volume(&a.input).with_context(|| format!("reading input volume {}", a.input.display()))?;
    let info = InputInfo {
        dtype: vol.dtype().name(),
        shape_zyx: vol.shape_zyx(),
        spacing: vol.spacing(),
        origin: vol.origin(),
    };
    if let Some(t) = &a.truth {
        if !t.exists() {
            bail!("truth labels {} do not exist", t.display());
        }
    }
    let created = !a.out.exists();
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating output folder {}", a.out.display()))?;
    let stage = a.out.join(format!(".bbm-segment.tmp-{}", std::process::id()));
    let cleanup = |stage: &Path| {
        let _ = std::fs::remove_dir_all(stage);
        if created {
            let _ = std::fs::remove_dir(&a.out);
        }
    };
    let result = (|| -> anyhow::Result<(SegmentReport, Vec<String>)> {
        std::fs::create_dir_all(&stage).with_context(|| format!("creating {}", stage.display()))?;
        let bar = (!a.quiet).then(|| {
            let b = ProgressBar::new(STEPS.len() as u64);
            b.set_style(
                ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} {msg}")
                    .expect("valid template"),
            );
            b
        });
        let mut cli = Cli { bar, stage: stage.clone(), keep: a.keep, spacing: info.spacing, origin: info.origin };
        let (out, threads) = pool.install(|| (run_pipeline(vol, &params, &mut cli), rayon::current_num_threads()));
        if let Some(b) = &cli.bar {
            b.finish_and_clear();
        }
        let out = out.map_err(|e| match e {
            SegmentError::InvalidParameter { .. } => usage(e.to_string()),
            e => anyhow::Error::new(e).context(format!("segmenting {}", a.input.display())),
        })?;
        let mut report = build_report(a, &params, &info, &out, threads);
        if let Some(tp) = &a.truth {
            let tv = read_volume(tp).with_context(|| format!("reading truth labels {}", tp.display()))?;
            let t = tv.to_labels_u32().with_context(|| format!("truth {} is not a label volume", tp.display()))?;
            drop(tv);
            if t.shape_zyx() != info.shape_zyx {
                bail!(
                    "truth {} has shape {:?} (z, y, x) but the input has {:?}",
                    tp.display(),
                    t.shape_zyx(),
                    info.shape_zyx
                );
            }
            let dims = Dims::of(&out.labels.view());
            let mut acc = compare_labels(
                t.data.as_slice().context("truth layout")?,
                out.labels.as_slice().context("labels layout")?,
                dims,
            )?;
            acc.truth_path = a.truth.as_ref().map(|p| p.display().to_string());
            report.accuracy = Some(acc);
        }
        let labels_path = stage.join("labels.tif");
        let (s, o) = (info.spacing, info.origin);
        if out.n_grains <= u16::MAX as u32 {
            let v = Volume { data: out.labels.mapv(|l| l as u16), spacing: s, origin: o };
            bbm_volume::write_tiff(&v, &labels_path)
        } else {
            let v = Volume { data: out.labels, spacing: s, origin: o };
            bbm_volume::write_tiff(&v, &labels_path)
        }
        .with_context(|| format!("writing {}", labels_path.display()))?;
        let json_path = stage.join("segment.json");
        write_json_atomic(&json_path, &report).with_context(|| format!("writing {}", json_path.display()))?;
        let mut names = vec!["labels.tif".to_string(), "segment.json".to_string()];
        if a.keep {
            names.extend(["filtered.tif", "binary.tif", "distance.tif"].map(String::from));
        }
        Ok((report, names))
    })();
    let (report, names) = match result {
        Ok(r) => r,
        Err(e) => {
            cleanup(&stage);
            return Err(e);
        }
    };
    for n in &names {
        let (from, to) = (stage.join(n), a.out.join(n));
        if let Err(e) = std::fs::rename(&from, &to) {
            for m in &names {
                let _ = std::fs::remove_file(a.out.join(m));
            }
            cleanup(&stage);
            return Err(e).with_context(|| format!("moving {} into place", to.display()));
        }
    }
    let _ = std::fs::remove_dir(&stage);
    for w in &report.warnings {
        eprintln!("warning: {}", w.message);
    }
    if !a.quiet {
        let mut line = format!(
            "{} grains in {:.2} s ({} threads, peak {:.0} MiB) -> {}",
            report.grains_found,
            report.total_wall_s,
            report.parameters.threads,
            report.peak_rss_mib,
            a.out.display()
        );
        if let Some(acc) = &report.accuracy {
            line += &format!(
                "; truth {} grains, matched {}, mean Dice {:.4}, min Dice {:.4}, adapted Rand error {:.4}",
                acc.grains_true, acc.matched, acc.mean_dice, acc.min_dice, acc.adapted_rand_error
            );
        }
        println!("{line}");
    }
    Ok(())
}

fn main() -> ExitCode {
    let args = Args::parse();
    match real_main(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("bbm-segment: error: {e:#}");
            if e.downcast_ref::<Usage>().is_some() {
                ExitCode::from(2)
            } else {
                ExitCode::from(1)
            }
        }
    }
}
