//! `bbm-stability --docs DOCS --out PAGE.html [--dem-runs RUN...]`: one HTML page of every
//! stage's failure map: the segmentation and surface maps kept in the docs (inlined, with how to
//! regenerate them) and the DEM dt-factor map from a sweep of run folders named `ds<S>-dt<F>`.
// The options' doc comments are their `--help` text, where `<density scaling>` is meant literally.
#![allow(rustdoc::invalid_html_tags)]
use anyhow::Context;
use bbm_report::stability::{self, Section};
use clap::Parser;
use std::path::{Path, PathBuf};

/// Collect the failure maps of every stage into one self-contained HTML page.
#[derive(Parser)]
#[command(version)]
struct Args {
    /// The docs folder (holds segment.md, mesh.md and their SVGs).
    #[arg(long)]
    docs: PathBuf,
    /// HTML page to write (atomically).
    #[arg(long)]
    out: PathBuf,
    /// DEM sweep run folders named ds<density scaling>-dt<dt factor>, each with sim/summary.json
    /// or sim.err.
    #[arg(long, num_args = 1..)]
    dem_runs: Vec<PathBuf>,
    /// DEM tolerance on the energy balance error and on the peak's deviation from the reference (0.05).
    #[arg(long, default_value_t = 0.05)]
    dem_tolerance: f64,
    /// What the DEM sweep ran on, for the page.
    #[arg(long, default_value = "the sweep given")]
    dem_specimen: String,
}

fn main() -> std::process::ExitCode {
    let a = Args::parse();
    if !(a.dem_tolerance > 0.0 && a.dem_tolerance.is_finite()) {
        eprintln!("bbm-stability: error: --dem-tolerance must be a positive fraction");
        return std::process::ExitCode::from(2);
    }
    match run(&a) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("bbm-stability: error: {e:#}");
            std::process::ExitCode::from(1)
        }
    }
}

/// An SVG from the docs, inline, or a line saying it is missing.
fn svg(docs: &Path, rel: &str) -> String {
    match std::fs::read_to_string(docs.join(rel)) {
        Ok(s) => s,
        Err(_) => format!("<p>(missing: {rel})</p>"),
    }
}

fn doc(docs: &Path, file: &str) -> anyhow::Result<String> {
    let p = docs.join(file);
    std::fs::read_to_string(&p).with_context(|| format!("cannot read {} (is --docs the docs folder?)", p.display()))
}

fn run(a: &Args) -> anyhow::Result<()> {
    let seg = doc(&a.docs, "segment.md")?;
    let mesh = doc(&a.docs, "mesh.md")?;
    let mut sections = Vec::new();
    let seg_table =
        stability::doc_section(&seg, "failure-map").unwrap_or_else(|| "(no failure-map table in segment.md)".into());
    sections.push(Section {
        title: "Segmentation: noise against contact width".into(),
        source: "From docs/segment.md (not rerun: regenerate with `cargo run --release -p bbm-segment --example failure_map`, \
                 minutes). Two equal spheres joined by a neck, swept over SNR and neck ratio; correct / merged / split."
            .into(),
        html: svg(&a.docs, "segment_failure_map.svg") + &stability::markdown_tables_to_html(&seg_table),
    });
    let sweep =
        stability::doc_section(&mesh, "Resolution sweep").unwrap_or_else(|| "(no resolution sweep in mesh.md)".into());
    sections.push(Section {
        title: "Surfaces: accuracy against resolution".into(),
        source: "From docs/mesh.md (not rerun: regenerate with `cargo run --release -p bbm-surface --example resolution_sweep`). \
                 Below 12 voxels across, the segmentation's own volume is off by up to 7%, at 3–4 voxels by 20–43%; \
                 bbm-surface refuses grains under 34 voxels."
            .into(),
        html: svg(&a.docs, "bench/surface-resolution-volume.svg")
            + &svg(&a.docs, "bench/surface-resolution-distance.svg")
            + &stability::markdown_tables_to_html(&sweep),
    });
    if a.dem_runs.is_empty() {
        sections.push(Section {
            title: "DEM: dt factor and density scaling".into(),
            source: "Not run: pass --dem-runs (make stability runs a small sweep).".into(),
            html: String::new(),
        });
    } else {
        let cells = stability::dem_cells(&a.dem_runs, a.dem_tolerance)?;
        sections.push(stability::dem_section(&cells, a.dem_tolerance, &a.dem_specimen)?);
        for c in &cells {
            println!(
                "{:<16} {}  {}",
                c.run.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
                stability::DemOutcome::CLASSES[c.outcome as usize],
                c.note
            );
        }
    }
    let html = stability::page(&sections);
    bbm_volume::atomic::write_bytes_atomic(&a.out, html.as_bytes())
        .with_context(|| format!("cannot write {}", a.out.display()))?;
    println!("page: {}", a.out.display());
    Ok(())
}
