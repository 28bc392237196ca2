//! A whole run: build, stages (settle, load), records, outputs, summary.

use crate::error::SimError;
use crate::model::{EnergyBooks, Model};
use crate::output::{frame_vtu, history_csv, pvd, HistoryRow, Staging};
use crate::setup::{build, read_scene};
use crate::wall::{WallRole, WallShape};
use bbm_contracts::scene::{SceneFile, Stage};
use bbm_contracts::summary::{StageSummary, SummaryFile, SUMMARY_FORMAT_VERSION};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// Command-line level options.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Overrides `timestep.dt_factor`.
    pub dt_factor: Option<f64>,
    /// Overrides `threads`.
    pub threads: Option<usize>,
    /// Set from elsewhere (a Ctrl-C handler, another thread) to end the run early: the current stage ends
    /// after its step with `end_reason` "interrupted", later stages are skipped, and the outputs are written
    /// as for any other end, so an hour-long run stopped by hand keeps its history, peak and summary.
    pub stop: Option<Arc<AtomicBool>>,
}

/// A stage's `end_reason` when [`RunOptions::stop`] ended it (the stages after it are not run).
pub const INTERRUPTED: &str = "interrupted";

/// What a progress callback sees.
#[derive(Debug, Clone, Copy)]
pub struct Progress<'a> {
    pub stage: &'a str,
    pub stage_step: u64,
    pub stage_max_steps: u64,
    pub step: u64,
    pub time_s: f64,
    pub top_plate_force_n: f64,
    pub steps_per_s: f64,
}

/// Outcome of a run (the summary is also written to summary.json).
pub struct RunResult {
    pub summary: SummaryFile,
    pub history: Vec<HistoryRow>,
}

/// Load stage force–displacement samples and peak tracking.
#[derive(Default)]
struct LoadTrace {
    samples: Vec<(f64, f64)>,
    peak: (f64, f64),
}

/// Least-squares slope of force against displacement over the pre-peak samples whose force
/// lies in `[lo, hi]` × peak. Returns (slope, [d_min, d_max]).
pub fn stiffness_fit(samples: &[(f64, f64)], peak_n: f64, frac: [f64; 2]) -> Option<(f64, [f64; 2])> {
    let ipk = samples.iter().enumerate().max_by(|a, b| a.1 .1.total_cmp(&b.1 .1))?.0;
    let pts: Vec<(f64, f64)> =
        samples[..=ipk].iter().copied().filter(|&(_, f)| f >= frac[0] * peak_n && f <= frac[1] * peak_n).collect();
    if pts.len() < 2 {
        return None;
    }
    let n = pts.len() as f64;
    let mx = pts.iter().map(|p| p.0).sum::<f64>() / n;
    let my = pts.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx) * (p.0 - mx)).sum();
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    if sxx <= 0.0 {
        return None;
    }
    let dmin = pts.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
    let dmax = pts.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max);
    Some((sxy / sxx, [dmin, dmax]))
}

/// CPU time this process has used (user + system, all threads), s: the stage loops' share is
/// reported beside their wall time (a shared host's other load shows in the wall time, not in
/// the CPU time; peers such as YADE time their step loops this way). None where the platform
/// gives none.
pub fn process_cpu_s() -> Option<f64> {
    #[cfg(unix)]
    {
        let mut u = std::mem::MaybeUninit::<libc::rusage>::zeroed();
        // SAFETY: getrusage writes the struct it is given; RUSAGE_SELF is always valid.
        let rc = unsafe { libc::getrusage(libc::RUSAGE_SELF, u.as_mut_ptr()) };
        if rc != 0 {
            return None;
        }
        // SAFETY: initialised by the successful call above (and zeroed before).
        let u = unsafe { u.assume_init() };
        let s = |t: libc::timeval| t.tv_sec as f64 + 1e-6 * t.tv_usec as f64;
        Some(s(u.ru_utime) + s(u.ru_stime))
    }
    #[cfg(not(unix))]
    {
        None
    }
}

fn frame_name(k: usize) -> String {
    format!("frames/{k:05}.vtu")
}

/// Run a scene file; all outputs go to `out_dir` at the end (none on failure).
pub fn run_file(
    scene_path: &Path,
    out_dir: &Path,
    opts: &RunOptions,
    progress: &mut dyn FnMut(&Progress),
) -> Result<RunResult, SimError> {
    let scene = read_scene(scene_path)?;
    let dir = scene_path.parent().unwrap_or(Path::new("."));
    run_scene(scene, dir, &scene_path.display().to_string(), out_dir, opts, progress)
}

/// Run a parsed scene whose relative paths are relative to `scene_dir`.
pub fn run_scene(
    mut scene: SceneFile,
    scene_dir: &Path,
    scene_name: &str,
    out_dir: &Path,
    opts: &RunOptions,
    progress: &mut dyn FnMut(&Progress),
) -> Result<RunResult, SimError> {
    let t0 = Instant::now();
    if let Some(f) = opts.dt_factor {
        scene.timestep.dt_factor = f;
    }
    let threads = opts
        .threads
        .or(scene.threads)
        .unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1));
    if threads == 0 {
        return Err(SimError::param("threads", 0, "must be >= 1"));
    }
    let built = build(&scene, scene_dir, scene.timestep.dt_factor, threads)?;
    let staging = Staging::new(out_dir)?;
    let mut model = built.model;
    // intact bonds' state stays in the engine's bond lanes; the records are synced before every
    // read below (`sync_contacts`: history rows, frames, settle checks, the summary)
    model.lazy_contacts = true;
    let faces = built.faces;
    let body_density_scaling = built.body_scaling;
    let mut history = vec![HistoryRow::of(&model, 0.0)];
    let mut frames: Vec<(f64, String)> = Vec::new();
    let bonded = built.bonds.is_some();
    let write_frame = |m: &Model, frames: &mut Vec<(f64, String)>| -> Result<(), SimError> {
        let name = frame_name(frames.len());
        // blocks coloured by fragment (connected components over intact bonds) when bonds exist
        let frag = if bonded { Some(crate::fracture::model_fragments(m)) } else { None };
        staging.write(&name, frame_vtu(m, &faces, frag.as_deref()).as_bytes())?;
        frames.push((m.time_s, name));
        Ok(())
    };
    write_frame(&model, &mut frames)?;
    // fracture log (breaks, energy samples) for the breakage energy, synced at every history row
    let mut fracture_log = crate::fracture::FractureLog::new();
    if bonded {
        fracture_log.sync(&model);
    }
    let every = scene.output.history_every_steps;
    let frame_every = scene.output.frame_every_steps;
    let top = model.wall_index(WallRole::TopPlate);
    let mut trace = LoadTrace::default();
    let mut plate_disp = 0.0;
    let mut stages = Vec::new();
    let t_loop = Instant::now();
    let cpu_loop = process_cpu_s();
    let mut last_progress = Instant::now();
    for stage in scene.stages.clone() {
        let (kind, max_steps) = match &stage {
            Stage::Settle { max_steps, .. } => ("settle", *max_steps),
            Stage::Load { max_steps, .. } => ("load", *max_steps),
        };
        let mut end_reason = "max_steps".to_string();
        if let Stage::Load { plate_speed_m_per_s, start_at_contact, .. } = &stage {
            let k = top.expect("validated: load needs a top plate");
            let n = match model.walls[k].shape {
                WallShape::Plane { normal, .. } => normal,
                _ => unreachable!("the top plate is a plane"),
            };
            if *start_at_contact {
                let (gap, _) = model.wall_clearance(k);
                if gap.is_finite() && gap > 0.0 {
                    model.translate_wall(k, n * gap);
                }
            }
            model.walls[k].velocity = n * *plate_speed_m_per_s;
        }
        let mut ke_peak: f64 = 0.0;
        let mut s = 0u64;
        while s < max_steps {
            // the steps run inline on a thread of the model's pool until a progress report is due
            // (`Model::in_pool`): one hand-off to the pool per report instead of one per step
            let (done, report) = model.in_pool(|model| -> Result<(bool, bool), SimError> {
                while s < max_steps {
                    model.step()?;
                    s += 1;
                    if let Stage::Load { plate_speed_m_per_s, max_displacement_m, stop_at_fraction_of_peak, .. } =
                        &stage
                    {
                        plate_disp += plate_speed_m_per_s * model.dt_s;
                        let f = model.wall_normal_force_n(top.unwrap());
                        trace.samples.push((plate_disp, f));
                        if f > trace.peak.1 {
                            trace.peak = (plate_disp, f);
                        }
                        if max_displacement_m.is_some_and(|d| plate_disp >= d) {
                            end_reason = "max_displacement".into();
                        }
                        if let Some(fr) = stop_at_fraction_of_peak {
                            if trace.peak.1 > 0.0 && f < fr * trace.peak.1 && plate_disp > 1.5 * trace.peak.0 {
                                end_reason = "force_dropped".into();
                            }
                        }
                    }
                    if let Stage::Settle { min_steps, unbalanced_force_ratio, kinetic_energy_ratio, .. } = &stage {
                        ke_peak = ke_peak.max(model.energy.kinetic_j);
                        if s >= *min_steps && s.is_multiple_of(10) {
                            if let Some(r) = unbalanced_force_ratio {
                                model.sync_contacts();
                                if model.unbalanced_force_ratio() < *r {
                                    end_reason = "unbalanced_force_ratio".into();
                                }
                            }
                            if let Some(r) = kinetic_energy_ratio {
                                if ke_peak > 0.0 && model.energy.kinetic_j < r * ke_peak {
                                    end_reason = "kinetic_energy_ratio".into();
                                }
                            }
                        }
                    }
                    if opts.stop.as_ref().is_some_and(|f| f.load(Ordering::Relaxed)) {
                        end_reason = INTERRUPTED.into();
                    }
                    let done = end_reason != "max_steps";
                    if model.step.is_multiple_of(every) || done {
                        model.sync_contacts();
                        history.push(HistoryRow::of(model, plate_disp));
                        if bonded {
                            fracture_log.sync(model);
                        }
                    }
                    if frame_every > 0 && model.step.is_multiple_of(frame_every) {
                        model.sync_contacts();
                        write_frame(model, &mut frames)?;
                    }
                    let report = last_progress.elapsed().as_millis() >= 200;
                    if done || report {
                        return Ok((done, report));
                    }
                }
                Ok((false, false))
            })?;
            if report {
                last_progress = Instant::now();
                let el = t_loop.elapsed().as_secs_f64();
                progress(&Progress {
                    stage: kind,
                    stage_step: s,
                    stage_max_steps: max_steps,
                    step: model.step,
                    time_s: model.time_s,
                    top_plate_force_n: top.map(|k| model.wall_normal_force_n(k)).unwrap_or(0.0),
                    steps_per_s: model.step as f64 / el.max(1e-9),
                });
            }
            if done {
                break;
            }
        }
        if let Some(k) = top {
            model.walls[k].velocity = nalgebra::Vector3::zeros();
        }
        if history.last().map(|r| r.step) != Some(model.step) {
            model.sync_contacts();
            history.push(HistoryRow::of(&model, plate_disp));
            if bonded {
                fracture_log.sync(&model);
            }
        }
        let interrupted = end_reason == INTERRUPTED;
        stages.push(StageSummary { kind: kind.into(), steps: s, end_time_s: model.time_s, end_reason });
        if interrupted {
            break;
        }
    }
    let loop_cpu_s = cpu_loop.zip(process_cpu_s()).map(|(a, b)| b - a);
    model.sync_contacts();
    if frames.last().map(|f| f.0) != Some(model.time_s) {
        write_frame(&model, &mut frames)?;
    }
    let loop_s = t_loop.elapsed().as_secs_f64();
    staging.write("history.csv", history_csv(&history).as_bytes())?;
    staging.write("run.pvd", pvd(&frames).as_bytes())?;
    let (stiff, range) = match stiffness_fit(&trace.samples, trace.peak.1, scene.output.stiffness_fit_fraction_of_peak)
    {
        Some((k, r)) => (Some(k), Some(r)),
        None => (None, None),
    };
    if trace.samples.len() >= 2 {
        let step = (trace.samples.len() / 2000).max(1);
        let pts: Vec<(f64, f64)> = trace.samples.iter().step_by(step).map(|&(d, f)| (d * 1e3, f)).collect();
        let chart =
            bbm_chart::Chart::new("Top plate force against displacement", "plate displacement (mm)", "force (N)")
                .with_series(bbm_chart::Series::new("bbm-simulate", pts, bbm_chart::Style::Line));
        let svg = bbm_chart::render_svg(&chart)
            .map_err(|e| SimError::Output { path: "force_displacement.svg".into(), reason: e.to_string() })?;
        staging.write("force_displacement.svg", svg.as_bytes())?;
    }
    let e = model.energy;
    let mut bonds = built.bonds;
    if let Some(b) = bonds.as_mut() {
        b.broken_tension = model.breaks.iter().filter(|r| r.mode == crate::bond::BreakMode::Tension).count();
        b.broken_shear = model.breaks.iter().filter(|r| r.mode == crate::bond::BreakMode::Shear).count();
    }
    let fracture = if bonded {
        let fs = fracture_log.summary_of_model(&model, crate::fracture::DEFAULT_MIN_FRAGMENT_FRACTION);
        Some(
            serde_json::to_value(&fs)
                .map_err(|e| SimError::Output { path: "summary.json".into(), reason: e.to_string() })?,
        )
    } else {
        None
    };
    let wall_time_s = t0.elapsed().as_secs_f64();
    let summary = SummaryFile {
        tool: "bbm-simulate".into(),
        version: env!("CARGO_PKG_VERSION").into(),
        format_version: SUMMARY_FORMAT_VERSION,
        scene_file: scene_name.into(),
        dt_factor: scene.timestep.dt_factor,
        threads,
        n_blocks: model.bodies.len(),
        n_grains: built.n_grains,
        peak_load_n: trace.peak.1,
        displacement_at_peak_m: trace.peak.0,
        stiffness_n_per_m: stiff,
        stiffness_range_m: range,
        stiffness_fit_fraction_of_peak: scene.output.stiffness_fit_fraction_of_peak,
        dt_s: model.dt_s,
        dt_critical_s: model.dt_critical_s,
        dt_limit: model.dt_limit.clone(),
        density_scaling: scene.density_scaling,
        steps: model.step,
        simulated_time_s: model.time_s,
        wall_time_s,
        steps_per_s: model.step as f64 / loop_s.max(1e-9),
        loop_cpu_s,
        contact_steps: model.contact_steps,
        contact_steps_per_s: model.contact_steps as f64 / loop_s.max(1e-9),
        wall_contact_steps: model.wall_contact_steps,
        energy: e,
        energy_balance_error: e.balance_error(),
        stages,
        bonds,
        fracture,
        body_density_scaling,
        scene,
    };
    let json = serde_json::to_string_pretty(&summary)
        .map_err(|e| SimError::Output { path: "summary.json".into(), reason: e.to_string() })?;
    staging.write("summary.json", json.as_bytes())?;
    staging.commit()?;
    Ok(RunResult { summary, history })
}
