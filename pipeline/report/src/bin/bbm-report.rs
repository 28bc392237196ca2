//! `bbm-report RUN_DIR --out DIR`: print a run's headline figures and write DIR/report.html.
use anyhow::Context;
use clap::Parser;
use std::path::PathBuf;

/// Collect the stage reports and charts of one pipeline run into a summary and an HTML page.
#[derive(Parser)]
#[command(version)]
struct Args {
    /// Run folder holding the stage outputs (phantom/, segment/, mesh/, sim/ or the files themselves).
    input: PathBuf,
    /// Folder to write report.html into (created if absent). Default: the run folder.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print nothing but errors.
    #[arg(long)]
    quiet: bool,
}

fn main() -> std::process::ExitCode {
    match run() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("bbm-report: error: {e:#}");
            std::process::ExitCode::from(1)
        }
    }
}

fn run() -> anyhow::Result<()> {
    let args = Args::parse();
    let run = bbm_report::collect(&args.input)?;
    let out = args.out.unwrap_or_else(|| args.input.clone());
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    let page = bbm_report::html(&run)?;
    let path = out.join("report.html");
    bbm_volume::atomic::write_file_atomic(&path, |w| w.write_all(page.as_bytes()))
        .with_context(|| format!("cannot write {}", path.display()))?;
    if !args.quiet {
        print!("{}", bbm_report::summary_text(&run));
        println!("report: {}", path.display());
    }
    Ok(())
}
