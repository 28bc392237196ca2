//! `bbm-tradeoff --stage STAGE RUN... --out FILE.svg`: accuracy against wall time of one stage's
//! settings (each RUN a pipeline run folder named after its setting), labelled points and the
//! Pareto front; a JSON record of the points beside the chart (same name, .json).
// The options' doc comments are their `--help` text, where `<stage>` is meant literally.
#![allow(rustdoc::invalid_html_tags)]
use anyhow::Context;
use bbm_report::tradeoff::{self, Stage};
use clap::Parser;
use std::path::PathBuf;

/// Chart what each setting of a stage costs in wall time against what it buys in accuracy.
/// Accuracy: segment = 1 − mean Dice against truth (segment/segment.json); surface = enclosed
/// volume and area against the phantom's analytic grains (mesh/mesh.json, phantom/phantom.json);
/// blocks, sim, pipeline = peak load and breakage energy against the reference run
/// (sim/summary.json). Every input is read before anything is written.
#[derive(Parser)]
#[command(version)]
struct Args {
    /// Run folders, one per setting, each named after its setting (the point's label).
    #[arg(required = true)]
    runs: Vec<PathBuf>,
    /// segment, surface, blocks, sim or pipeline.
    #[arg(long)]
    stage: String,
    /// SVG file to write; the record goes to the same name with .json.
    #[arg(long)]
    out: PathBuf,
    /// Reference run (the finest setting) for blocks, sim and pipeline [default: the first RUN].
    #[arg(long)]
    reference: Option<PathBuf>,
    /// Chart title [default: "<stage>: accuracy against wall time"].
    #[arg(long)]
    title: Option<String>,
}

fn main() -> std::process::ExitCode {
    let a = Args::parse();
    let Some(stage) = Stage::parse(&a.stage) else {
        eprintln!("bbm-tradeoff: error: --stage '{}' is not one of segment, surface, blocks, sim, pipeline", a.stage);
        return std::process::ExitCode::from(2);
    };
    match run(&a, stage) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("bbm-tradeoff: error: {e:#}");
            std::process::ExitCode::from(1)
        }
    }
}

fn run(a: &Args, stage: Stage) -> anyhow::Result<()> {
    let points = tradeoff::read_points(&a.runs, stage, a.reference.as_deref())?;
    let title = a.title.clone().unwrap_or_else(|| format!("{}: accuracy against wall time", a.stage));
    let chart = tradeoff::tradeoff_chart(&points, stage, &title);
    let reference = match stage {
        Stage::Segment => Some("truth.tif".to_string()),
        Stage::Surface => Some("phantom.json analytic grains".to_string()),
        _ => Some(a.reference.as_ref().unwrap_or(&a.runs[0]).display().to_string()),
    };
    let record = tradeoff::tradeoff_record(&points, stage, reference.as_deref());
    let svg = bbm_chart::render_svg(&chart).with_context(|| format!("drawing {}", a.out.display()))?;
    let json = a.out.with_extension("json");
    bbm_volume::atomic::write_json_atomic(&json, &record)
        .with_context(|| format!("cannot write {}", json.display()))?;
    bbm_chart::write_svg_text(&svg, &a.out).with_context(|| format!("cannot write {}", a.out.display()))?;
    for p in &points {
        let errs: Vec<String> = p.errors.iter().map(|(k, e)| format!("{k} {:.4}", e)).collect();
        println!(
            "{:<16} {:>8.2} s  {}{}",
            p.label,
            p.time_s,
            errs.join(", "),
            if p.on_front { "  [front]" } else { "" }
        );
    }
    println!("chart: {}\nrecord: {}", a.out.display(), json.display());
    Ok(())
}
