//! `bbm-simulate SCENE.json --out DIR`: run a bonded-block DEM scene (docs/sim.md).

use anyhow::Context;
use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Run a DEM scene of rigid convex blocks (bbm-mesh's blocks.json) between loading plates.
///
/// Writes to DIR: history.csv, summary.json, frames/NNNNN.vtu + run.pvd (ParaView) and
/// force_displacement.svg. Outputs appear only when the run succeeds. Ctrl-C (or SIGTERM)
/// ends a run early: the step in progress finishes and the outputs of the run so far are
/// written (its stage's `end_reason` is "interrupted"); a second Ctrl-C aborts with no
/// outputs. Exit codes: 0 ok, 1 failed (bad input, unstable run, I/O), 2 bad usage,
/// 130 interrupted (outputs written).
#[derive(Parser, Debug)]
#[command(name = "bbm-simulate", version)]
struct Args {
    /// Scene file (JSON, "bbm-scene"; docs/contracts.d/sim.md). Its blocks_file is read
    /// relative to the scene file's folder.
    scene: PathBuf,
    /// Output folder (created if missing; files of the same names are replaced).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Time step safety factor: dt = F × min over blocks of √(m/k) and √(I/k_rot)
    /// (dimensionless; default: the scene's timestep.dt_factor, itself 0.8 by default).
    /// Above about 1.4 the explicit scheme is unstable and the run stops with a message.
    #[arg(long, value_name = "F")]
    dt_factor: Option<f64>,
    /// Worker threads (default: the scene's `threads`, else all cores). Results are
    /// bit-identical for any thread count.
    #[arg(long, value_name = "N")]
    threads: Option<usize>,
    /// No progress bar and no summary line (for scripts).
    #[arg(long)]
    quiet: bool,
}

fn main() -> ExitCode {
    let args = match Args::try_parse() {
        Ok(a) => a,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    match run(&args) {
        Ok(false) => ExitCode::SUCCESS,
        Ok(true) => ExitCode::from(130),
        Err(e) => {
            eprintln!("bbm-simulate: error: {e:#}");
            ExitCode::from(1)
        }
    }
}

/// Runs the scene; `Ok(true)` when Ctrl-C ended it early (its outputs are written).
fn run(args: &Args) -> anyhow::Result<bool> {
    let stop = Arc::new(AtomicBool::new(false));
    let opts = bbm_sim::run::RunOptions { dt_factor: args.dt_factor, threads: args.threads, stop: Some(stop.clone()) };
    let bar = if args.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        let b = indicatif::ProgressBar::new(1);
        b.set_style(
            indicatif::ProgressStyle::with_template("{spinner} {msg} [{bar:30}] {pos}/{len} steps")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b
    };
    let handler_bar = bar.clone();
    ctrlc::set_handler(move || {
        if stop.swap(true, Ordering::Relaxed) {
            // second request: give up at once, leaving no outputs (they are staged until the end)
            std::process::exit(130);
        }
        handler_bar.println(
            "bbm-simulate: interrupted: finishing this step and writing the outputs of the run so far \
             (Ctrl-C again to abort without outputs)",
        );
    })
    .context("installing the Ctrl-C handler")?;
    let mut cb = |p: &bbm_sim::run::Progress| {
        bar.set_length(p.stage_max_steps);
        bar.set_position(p.stage_step);
        bar.set_message(format!(
            "{} | t = {:.3e} s | {:.0} steps/s | load {:.3} N",
            p.stage, p.time_s, p.steps_per_s, p.top_plate_force_n
        ));
    };
    let res = bbm_sim::run::run_file(&args.scene, &args.out, &opts, &mut cb)
        .with_context(|| format!("running scene {}", args.scene.display()))?;
    bar.finish_and_clear();
    let interrupted = res.summary.stages.last().is_some_and(|s| s.end_reason == bbm_sim::run::INTERRUPTED);
    if interrupted {
        eprintln!(
            "bbm-simulate: interrupted at step {} (t = {:.4e} s): the outputs in {} hold the run up to there",
            res.summary.steps,
            res.summary.simulated_time_s,
            args.out.display()
        );
    }
    // a result that is not what its name says is reported even with --quiet
    if let Some(w) = res.summary.fracture.as_ref().and_then(|f| f["breakage_energy_warning"].as_str()) {
        eprintln!("bbm-simulate: warning: {w}");
    }
    if !args.quiet {
        let s = &res.summary;
        println!(
            "bbm-simulate: {} blocks, {} steps (dt {:.3e} s, {}), peak load {:.4e} N at {:.4e} m, energy balance error {:.2e}, {:.1} s -> {}",
            s.n_blocks,
            s.steps,
            s.dt_s,
            s.dt_limit,
            s.peak_load_n,
            s.displacement_at_peak_m,
            s.energy_balance_error,
            s.wall_time_s,
            args.out.display()
        );
        if let Some(b) = &s.body_density_scaling {
            println!(
                "bbm-simulate: per-body density scaling to {} x the median critical step: {} of {} free blocks scaled \
                 (mass x{:.3} at most, inertia x{:.3}), +{:.2} % inertial mass, a-priori dt x{:.3} ({} -> {})",
                b.floor_fraction,
                b.bodies_scaled,
                b.free_bodies,
                b.largest_mass_factor,
                b.largest_inertia_factor,
                100.0 * b.added_inertial_mass_fraction,
                b.dt_gain,
                b.limit_before,
                b.limit_after
            );
        }
    }
    Ok(interrupted)
}
