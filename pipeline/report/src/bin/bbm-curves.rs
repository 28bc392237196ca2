//! `bbm-curves RUN... --out FILE.svg`: the force–displacement curves of several runs on one chart
//! (paper Fig. 3), or with `--peaks-against NAME` their peak loads against the number in each
//! folder's name (paper Fig. 5), printing the coarsest setting within tolerance of the finest.
use anyhow::Context;
use bbm_report::curves;
use clap::Parser;
use std::path::PathBuf;

/// Compare bbm-simulate runs on one SVG chart. Each RUN is a folder holding sim/history.csv
/// (force–displacement mode) and sim/summary.json (peaks mode). Every input is read before the
/// chart is written, so a bad run leaves no chart behind.
#[derive(Parser)]
#[command(version)]
struct Args {
    /// Run folders (each with sim/history.csv, and sim/summary.json for --peaks-against).
    #[arg(required = true)]
    runs: Vec<PathBuf>,
    /// SVG file to write (written atomically). With --peaks-against, a JSON record of the points
    /// and the coarsest setting is written next to it (same name, .json).
    #[arg(long)]
    out: PathBuf,
    /// Label each curve by its path below this folder (default: the run folder's name).
    #[arg(long)]
    label_from: Option<PathBuf>,
    /// Chart peak load (summary.json peak_load_n) against the first number in each folder's name
    /// (e150 → 150); NAME is the x-axis title, e.g. "block edge (µm)".
    #[arg(long, value_name = "NAME")]
    peaks_against: Option<String>,
    /// Peaks mode: relative tolerance on the finest run's peak (0.02 = 2%) [default: 0.02].
    #[arg(long, default_value_t = 0.02)]
    tolerance: f64,
    /// Chart title (default: "force–displacement" or "peak load against NAME").
    #[arg(long)]
    title: Option<String>,
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    if !(args.tolerance.is_finite() && args.tolerance >= 0.0) {
        eprintln!("error: --tolerance must be a finite fraction >= 0 (got {})", args.tolerance);
        std::process::exit(2);
    }
    let out = &args.out;
    match &args.peaks_against {
        None => {
            let title = args.title.clone().unwrap_or_else(|| "force–displacement".to_string());
            let chart = curves::force_displacement_chart(&args.runs, args.label_from.as_deref(), &title)?;
            bbm_chart::write_chart(&chart, out).with_context(|| format!("writing {}", out.display()))?;
            println!("curves: {} runs -> {}", args.runs.len(), out.display());
        }
        Some(x_name) => {
            let points = curves::read_peaks(&args.runs)?;
            let title = args.title.clone().unwrap_or_else(|| format!("peak load against {x_name}"));
            let chart = curves::peaks_chart(&points, x_name, args.tolerance, &title);
            let report = curves::peaks_report(&points, x_name, args.tolerance);
            let json_path = out.with_extension("json");
            let tmp = out.with_extension("json.tmp");
            std::fs::write(&tmp, serde_json::to_string_pretty(&report)? + "\n")
                .with_context(|| format!("writing {}", tmp.display()))?;
            if let Err(e) = bbm_chart::write_chart(&chart, out) {
                let _ = std::fs::remove_file(&tmp);
                return Err(e).with_context(|| format!("writing {}", out.display()));
            }
            std::fs::rename(&tmp, &json_path).with_context(|| format!("writing {}", json_path.display()))?;
            for p in &points {
                println!("{x_name} {:>8}: peak load {:.3} N  ({})", p.x, p.peak_load_n, p.run.display());
            }
            match curves::coarsest_within(&points, args.tolerance) {
                Some(c) => println!(
                    "coarsest {x_name} within {}% of the finest ({}): {} (peak {:.3} N)",
                    args.tolerance * 100.0,
                    points[0].x,
                    c.x,
                    c.peak_load_n
                ),
                None => println!("no run to compare"),
            }
            println!("chart: {}\nrecord: {}", out.display(), json_path.display());
        }
    }
    Ok(())
}
