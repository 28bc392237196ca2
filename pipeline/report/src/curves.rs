//! `bbm-curves`: compare runs on one chart.
//!
//! Two views of a set of run folders (each holding `sim/history.csv` and `sim/summary.json`
//! written by bbm-simulate):
//! - force–displacement curves of the top plate, one per run (the paper's Fig. 3 one-at-a-time
//!   sensitivity study);
//! - peak load against a number read from each folder's name (the paper's Fig. 5 convergence:
//!   folders `e150`, `e120`, ... give the block edge), with the coarsest setting whose peak is
//!   within a tolerance of the finest's, so later runs can model no more than they need.
//!
//! Every input is read before anything is drawn, so a missing or malformed run leaves no chart.

use bbm_chart::{Chart, Series, Style};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// What can go wrong while reading runs or drawing their chart.
#[derive(Debug, thiserror::Error)]
pub enum CurvesError {
    #[error("{path}: cannot read: {source}; pass run folders that hold sim/history.csv and sim/summary.json")]
    Io { path: String, source: std::io::Error },
    #[error("{path}: {reason}")]
    Csv { path: String, reason: String },
    #[error("{path}: not valid JSON: {source}")]
    Json { path: String, source: serde_json::Error },
    #[error("{path}: no finite number under \"peak_load_n\"; is it a bbm-simulate summary.json?")]
    NoPeak { path: String },
    #[error("{0}: the folder name holds no number to chart peak load against (name folders like e150, e120)")]
    NoNumberInName(String),
    #[error("no run folder given")]
    NoRuns,
    #[error(transparent)]
    Chart(#[from] bbm_chart::ChartError),
}

/// Column of history.csv holding the plate displacement (m).
pub const DISPLACEMENT_COLUMN: &str = "plate_displacement_m";
/// Column of history.csv holding the top plate's normal force (N).
pub const FORCE_COLUMN: &str = "top_plate_force_n";

fn io_err(path: &Path) -> impl Fn(std::io::Error) -> CurvesError + '_ {
    move |source| CurvesError::Io { path: path.display().to_string(), source }
}

/// The (plate displacement m, top plate force N) pairs of a history.csv, in file order.
/// Columns are found by their header names, so added columns do not break the reader.
pub fn parse_history(text: &str, path: &Path) -> Result<Vec<(f64, f64)>, CurvesError> {
    let err = |reason: String| CurvesError::Csv { path: path.display().to_string(), reason };
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let header: Vec<&str> = lines.next().ok_or_else(|| err("empty file: no header row".into()))?.split(',').collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| h.trim() == name)
            .ok_or_else(|| err(format!("no \"{name}\" column in the header; is it a bbm-simulate history.csv?")))
    };
    let (cd, cf) = (col(DISPLACEMENT_COLUMN)?, col(FORCE_COLUMN)?);
    let mut points = Vec::new();
    for (i, line) in lines.enumerate() {
        let cells: Vec<&str> = line.split(',').collect();
        let cell = |c: usize| -> Result<f64, CurvesError> {
            let s = cells.get(c).ok_or_else(|| err(format!("row {}: only {} columns", i + 2, cells.len())))?;
            s.trim().parse::<f64>().map_err(|_| err(format!("row {}: \"{s}\" is not a number", i + 2)))
        };
        points.push((cell(cd)?, cell(cf)?));
    }
    if points.is_empty() {
        return Err(err("no data rows below the header".into()));
    }
    Ok(points)
}

/// `run/sim/history.csv` as (displacement m, force N) pairs.
pub fn read_history(run: &Path) -> Result<Vec<(f64, f64)>, CurvesError> {
    let path = run.join("sim").join("history.csv");
    let text = std::fs::read_to_string(&path).map_err(io_err(&path))?;
    parse_history(&text, &path)
}

/// `peak_load_n` of `run/sim/summary.json`, N.
pub fn read_peak_load_n(run: &Path) -> Result<f64, CurvesError> {
    let path = run.join("sim").join("summary.json");
    let text = std::fs::read_to_string(&path).map_err(io_err(&path))?;
    let v: Value =
        serde_json::from_str(&text).map_err(|source| CurvesError::Json { path: path.display().to_string(), source })?;
    crate::find_key(&v, "peak_load_n")
        .and_then(Value::as_f64)
        .filter(|x| x.is_finite())
        .ok_or_else(|| CurvesError::NoPeak { path: path.display().to_string() })
}

/// The label of a run: its path below `label_from` when given (and a prefix of it), else its
/// folder name.
pub fn run_label(run: &Path, label_from: Option<&Path>) -> String {
    if let Some(rel) = label_from.and_then(|base| run.strip_prefix(base).ok()) {
        let s = rel.display().to_string();
        if !s.is_empty() {
            return s;
        }
    }
    run.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| run.display().to_string())
}

/// The first decimal number in a name: `e150` → 150, `edge-62.5um` → 62.5.
pub fn number_in_name(name: &str) -> Option<f64> {
    let bytes = name.as_bytes();
    let start = bytes.iter().position(u8::is_ascii_digit)?;
    let mut end = start;
    let mut seen_dot = false;
    while end < bytes.len() && (bytes[end].is_ascii_digit() || (bytes[end] == b'.' && !seen_dot)) {
        seen_dot |= bytes[end] == b'.';
        end += 1;
    }
    name[start..end].trim_end_matches('.').parse().ok()
}

/// Force–displacement chart of several runs (displacement in mm, force in N), one line each,
/// in the order given.
pub fn force_displacement_chart(
    runs: &[PathBuf],
    label_from: Option<&Path>,
    title: &str,
) -> Result<Chart, CurvesError> {
    if runs.is_empty() {
        return Err(CurvesError::NoRuns);
    }
    let mut chart = Chart::new(title, "plate displacement (mm)", "top plate force (N)");
    for run in runs {
        let points = read_history(run)?.into_iter().map(|(d_m, f_n)| (d_m * 1e3, f_n)).collect();
        chart.series.push(Series::new(run_label(run, label_from), points, Style::Line));
    }
    Ok(chart)
}

/// One run's peak load against the number in its folder name.
#[derive(Debug, Clone, PartialEq)]
pub struct PeakPoint {
    pub run: PathBuf,
    pub x: f64,
    pub peak_load_n: f64,
}

/// Peak loads against the number in each folder's name, sorted by that number.
pub fn read_peaks(runs: &[PathBuf]) -> Result<Vec<PeakPoint>, CurvesError> {
    if runs.is_empty() {
        return Err(CurvesError::NoRuns);
    }
    let mut points = Vec::with_capacity(runs.len());
    for run in runs {
        let name = run_label(run, None);
        let x = number_in_name(&name).ok_or_else(|| CurvesError::NoNumberInName(run.display().to_string()))?;
        points.push(PeakPoint { run: run.clone(), x, peak_load_n: read_peak_load_n(run)? });
    }
    points.sort_by(|a, b| a.x.total_cmp(&b.x));
    Ok(points)
}

/// The largest x (coarsest setting) whose peak is within `tolerance` (a fraction, e.g. 0.02) of
/// the peak at the smallest x (the finest setting). The finest itself always qualifies, so this is
/// `None` only for no points.
pub fn coarsest_within(points: &[PeakPoint], tolerance: f64) -> Option<&PeakPoint> {
    let finest = points.iter().min_by(|a, b| a.x.total_cmp(&b.x))?;
    let scale = finest.peak_load_n.abs();
    points
        .iter()
        .filter(|p| (p.peak_load_n - finest.peak_load_n).abs() <= tolerance * scale)
        .max_by(|a, b| a.x.total_cmp(&b.x))
}

/// Peak load against the number in the folder names, each point labelled by its folder, with the
/// ±tolerance band of the finest run drawn as two horizontal lines.
pub fn peaks_chart(points: &[PeakPoint], x_name: &str, tolerance: f64, title: &str) -> Chart {
    let mut chart = Chart::new(title, x_name, "peak load (N)").with_series(Series::new(
        "peak load",
        points.iter().map(|p| (p.x, p.peak_load_n)).collect(),
        Style::LinePoints,
    ));
    if let (Some(first), Some(last)) = (points.first(), points.last()) {
        let f = first.peak_load_n;
        for (sign, name) in [(1.0, "finest + tol"), (-1.0, "finest - tol")] {
            let y = f + sign * tolerance * f.abs();
            chart.series.push(Series::new(
                format!("{name} ({:.0}%)", tolerance * 100.0),
                vec![(first.x, y), (last.x, y)],
                Style::Line,
            ));
        }
    }
    chart.point_labels = points.iter().map(|p| (p.x, p.peak_load_n, run_label(&p.run, None))).collect();
    chart
}

/// The JSON record of a peaks chart: every point and the coarsest setting within tolerance.
pub fn peaks_report(points: &[PeakPoint], x_name: &str, tolerance: f64) -> Value {
    let coarsest = coarsest_within(points, tolerance);
    serde_json::json!({
        "tool": "bbm-curves",
        "version": env!("CARGO_PKG_VERSION"),
        "x_name": x_name,
        "tolerance": tolerance,
        "points": points.iter().map(|p| serde_json::json!({
            "run": p.run.display().to_string(),
            "x": p.x,
            "peak_load_n": p.peak_load_n,
        })).collect::<Vec<_>>(),
        "finest_x": points.first().map(|p| p.x),
        "coarsest_within_tolerance_x": coarsest.map(|p| p.x),
        "coarsest_within_tolerance_run": coarsest.map(|p| p.run.display().to_string()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEADER: &str = "step,time_s,plate_displacement_m,top_plate_force_n,bottom_plate_force_n";

    fn write_run(root: &Path, name: &str, rows: &[(f64, f64)], peak: Option<f64>) -> PathBuf {
        let run = root.join(name);
        std::fs::create_dir_all(run.join("sim")).unwrap();
        let mut csv = format!("{HEADER}\n");
        for (i, (d, f)) in rows.iter().enumerate() {
            csv.push_str(&format!("{i},{},{d:e},{f:e},0\n", i as f64 * 1e-6));
        }
        std::fs::write(run.join("sim/history.csv"), csv).unwrap();
        if let Some(p) = peak {
            std::fs::write(run.join("sim/summary.json"), format!(r#"{{"tool":"bbm-simulate","peak_load_n":{p}}}"#))
                .unwrap();
        }
        run
    }

    #[test]
    fn history_columns_are_found_by_name_not_position() {
        let text = "top_plate_force_n,x,plate_displacement_m\n5,9,1e-5\n7,9,2e-5\n";
        let pts = parse_history(text, Path::new("h.csv")).unwrap();
        assert_eq!(pts, vec![(1e-5, 5.0), (2e-5, 7.0)]);
    }

    #[test]
    fn history_without_force_column_names_file_and_column() {
        let err = parse_history("step,plate_displacement_m\n0,0\n", Path::new("a/h.csv")).unwrap_err().to_string();
        assert!(err.contains("a/h.csv") && err.contains("top_plate_force_n"), "{err}");
        let err = parse_history(&format!("{HEADER}\n0,0,abc,1,0\n"), Path::new("b.csv")).unwrap_err().to_string();
        assert!(err.contains("row 2") && err.contains("abc"), "{err}");
        assert!(parse_history(&format!("{HEADER}\n"), Path::new("c.csv")).is_err());
    }

    #[test]
    fn force_displacement_chart_has_one_labelled_series_per_run_in_mm() {
        let dir = tempfile::tempdir().unwrap();
        let a = write_run(dir.path(), "base", &[(0.0, 0.0), (1e-5, 10.0), (2e-5, 15.0)], None);
        let b = write_run(dir.path(), "strength-high", &[(0.0, 0.0), (1e-5, 12.0)], None);
        let chart = force_displacement_chart(&[a, b], None, "t").unwrap();
        assert_eq!(chart.series.len(), 2);
        assert_eq!(chart.series[0].name, "base");
        assert_eq!(chart.series[1].name, "strength-high");
        assert!((chart.series[0].points[2].0 - 0.02).abs() < 1e-12, "displacement in mm");
        assert_eq!(chart.series[0].points[2].1, 15.0);
        let svg = bbm_chart::render_svg(&chart).unwrap();
        assert!(svg.contains("strength-high") && svg.contains("top plate force (N)"));
    }

    #[test]
    fn label_from_gives_the_path_below_it() {
        let base = Path::new("/x/out/sensitivity");
        assert_eq!(run_label(&base.join("friction/low"), Some(base)), "friction/low");
        assert_eq!(run_label(Path::new("/y/e150"), Some(base)), "e150");
        assert_eq!(run_label(Path::new("/y/e150"), None), "e150");
    }

    #[test]
    fn numbers_are_read_from_folder_names() {
        assert_eq!(number_in_name("e150"), Some(150.0));
        assert_eq!(number_in_name("edge-62.5um"), Some(62.5));
        assert_eq!(number_in_name("e80."), Some(80.0));
        assert_eq!(number_in_name("base"), None);
    }

    #[test]
    fn coarsest_within_two_percent_of_finest() {
        let dir = tempfile::tempdir().unwrap();
        // finest e60 = 100 N; e80 within 1.5%, e100 within 1.9%, e120 off by 5%, e150 off by 10%.
        let runs: Vec<PathBuf> = [("e150", 110.0), ("e120", 95.0), ("e100", 101.9), ("e80", 98.5), ("e60", 100.0)]
            .iter()
            .map(|(n, p)| write_run(dir.path(), n, &[(0.0, 0.0), (1e-5, *p)], Some(*p)))
            .collect();
        let pts = read_peaks(&runs).unwrap();
        assert_eq!(pts.iter().map(|p| p.x).collect::<Vec<_>>(), vec![60.0, 80.0, 100.0, 120.0, 150.0]);
        assert_eq!(coarsest_within(&pts, 0.02).unwrap().x, 100.0);
        assert_eq!(coarsest_within(&pts, 0.01).unwrap().x, 60.0);
        assert_eq!(coarsest_within(&pts, 0.2).unwrap().x, 150.0);
        let report = peaks_report(&pts, "block edge (µm)", 0.02);
        assert_eq!(report["coarsest_within_tolerance_x"], 100.0);
        assert_eq!(report["finest_x"], 60.0);
        let chart = peaks_chart(&pts, "block edge (µm)", 0.02, "t");
        assert_eq!(chart.point_labels.len(), 5);
        assert!(bbm_chart::render_svg(&chart).unwrap().contains("e120"));
    }

    #[test]
    fn missing_history_names_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let err = read_history(&dir.path().join("nope")).unwrap_err().to_string();
        assert!(err.contains("nope/sim/history.csv"), "{err}");
    }

    #[test]
    fn peaks_need_a_number_in_the_name_and_a_peak_in_the_summary() {
        let dir = tempfile::tempdir().unwrap();
        let base = write_run(dir.path(), "base", &[(0.0, 1.0)], Some(1.0));
        assert!(matches!(read_peaks(&[base]), Err(CurvesError::NoNumberInName(_))));
        let e = write_run(dir.path(), "e50", &[(0.0, 1.0)], None);
        std::fs::write(e.join("sim/summary.json"), r#"{"peak_load_n": null}"#).unwrap();
        let err = read_peaks(&[e]).unwrap_err().to_string();
        assert!(err.contains("e50/sim/summary.json") && err.contains("peak_load_n"), "{err}");
        assert!(matches!(read_peaks(&[]), Err(CurvesError::NoRuns)));
    }
}
