//! `bbm-report`: reads the reports a pipeline run left in one folder (phantom.json,
//! segment.json, mesh.json, summary.json, *.svg) and condenses them into the few figures a
//! researcher looks at first, plus a self-contained HTML page with the charts inline and the
//! reference paper's numbers beside ours.
//!
//! Reports are read as untyped JSON on purpose: the page must still render when a stage's
//! contract grows, and a missing figure is shown as missing, never invented.

pub mod calibrate;
pub mod curves;
pub mod scene;
pub mod stability;
pub mod tradeoff;

use serde_json::Value;
use std::path::{Path, PathBuf};

/// What can go wrong while collecting a run.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("{0}: not a folder; pass the run folder that holds the stage outputs")]
    NotAFolder(String),
    #[error("{path}: cannot read: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("{path}: not valid JSON: {source}")]
    Json { path: String, source: serde_json::Error },
    #[error("{0}: no stage report (phantom.json, segment.json, mesh.json or summary.json) found below it")]
    NothingFound(String),
}

/// The stage reports found in a run folder.
#[derive(Debug, Default, Clone)]
pub struct Run {
    pub root: PathBuf,
    pub phantom: Option<Value>,
    pub segment: Option<Value>,
    pub mesh: Option<Value>,
    pub summary: Option<Value>,
    /// Every SVG chart below the run folder, sorted by path.
    pub charts: Vec<PathBuf>,
}

fn walk(dir: &Path, out: &mut Vec<PathBuf>) -> Result<(), ReportError> {
    let io = |source| ReportError::Io { path: dir.display().to_string(), source };
    let mut entries: Vec<PathBuf> =
        std::fs::read_dir(dir).map_err(io)?.filter_map(|e| e.ok().map(|e| e.path())).collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            walk(&p, out)?;
        } else {
            out.push(p);
        }
    }
    Ok(())
}

fn read_json(path: &Path) -> Result<Value, ReportError> {
    let text =
        std::fs::read_to_string(path).map_err(|source| ReportError::Io { path: path.display().to_string(), source })?;
    serde_json::from_str(&text).map_err(|source| ReportError::Json { path: path.display().to_string(), source })
}

/// Collect the reports below `root` (the first file of each name in sorted path order).
pub fn collect(root: &Path) -> Result<Run, ReportError> {
    if !root.is_dir() {
        return Err(ReportError::NotAFolder(root.display().to_string()));
    }
    let mut files = Vec::new();
    walk(root, &mut files)?;
    let mut run = Run { root: root.to_path_buf(), ..Default::default() };
    for f in &files {
        let name = f.file_name().and_then(|n| n.to_str()).unwrap_or("");
        let slot = match name {
            "phantom.json" => &mut run.phantom,
            "segment.json" => &mut run.segment,
            "mesh.json" => &mut run.mesh,
            "summary.json" => &mut run.summary,
            _ => {
                if name.ends_with(".svg") {
                    run.charts.push(f.clone());
                }
                continue;
            }
        };
        if slot.is_none() {
            *slot = Some(read_json(f)?);
        }
    }
    if run.phantom.is_none() && run.segment.is_none() && run.mesh.is_none() && run.summary.is_none() {
        return Err(ReportError::NothingFound(root.display().to_string()));
    }
    Ok(run)
}

/// Path of `target` relative to folder `base` (both absolute), e.g. for a scene's `blocks_file`.
pub fn relative_path(target: &Path, base: &Path) -> String {
    let t: Vec<_> = target.components().collect();
    let b: Vec<_> = base.components().collect();
    let common = t.iter().zip(&b).take_while(|(x, y)| x == y).count();
    let mut p = PathBuf::new();
    for _ in common..b.len() {
        p.push("..");
    }
    for c in &t[common..] {
        p.push(c);
    }
    p.display().to_string()
}

/// The first value stored under `key` anywhere in `v` (depth first, object keys in file order).
pub fn find_key<'a>(v: &'a Value, key: &str) -> Option<&'a Value> {
    match v {
        Value::Object(map) => {
            if let Some(x) = map.get(key) {
                return Some(x);
            }
            map.values().find_map(|x| find_key(x, key))
        }
        Value::Array(items) => items.iter().find_map(|x| find_key(x, key)),
        _ => None,
    }
}

fn num(v: &Option<Value>, keys: &[&str]) -> Option<f64> {
    let v = v.as_ref()?;
    keys.iter().find_map(|k| find_key(v, k).and_then(Value::as_f64))
}

/// The breakage energy, marked when bbm-simulate flagged its fit (`breakage_energy_warning`:
/// a slope ≤ 0, or R² too low for the slope to mean a breakage energy), with the reason.
fn breakage_energy(summary: &Option<Value>) -> Option<String> {
    let value = num(summary, &["breakage_energy_n_per_m"]);
    let be = fmt(value, 2)?;
    let flagged = summary.as_ref().and_then(|v| find_key(v, "breakage_energy_warning")).is_some_and(Value::is_string);
    let falling = value.is_some_and(|v| v <= 0.0);
    Some(match (flagged, falling, num(summary, &["breakage_energy_fit_r_squared"])) {
        (true, true, _) => format!("{be} (NOT MEANINGFUL: net work falls as new surface grows)"),
        (true, false, Some(r2)) => format!("{be} (NOT MEANINGFUL: fit R² {r2:.4})"),
        (true, false, None) => format!("{be} (NOT MEANINGFUL)"),
        _ => be,
    })
}

/// The first grain to split into two large fragments; "none" when the run reported that no grain did.
fn first_fracture(summary: &Option<Value>) -> Option<String> {
    let v = find_key(summary.as_ref()?, "first_fractured_grain")?;
    match v {
        Value::Null => Some("none (no grain split into two large fragments)".to_string()),
        Value::Object(o) => Some(
            ["grain", "label", "time_s"]
                .iter()
                .filter_map(|k| o.get(*k).map(|x| format!("{k} {x}")))
                .collect::<Vec<_>>()
                .join(", "),
        ),
        other => Some(other.to_string()),
    }
}

/// One line of the headline table: what, our value, the unit, the paper's value if any.
#[derive(Debug, Clone, PartialEq)]
pub struct Headline {
    pub what: &'static str,
    pub value: Option<String>,
    pub unit: &'static str,
}

fn fmt(x: Option<f64>, digits: usize) -> Option<String> {
    x.map(|x| format!("{x:.digits$}"))
}

/// The figures `make demo` prints, in order. Missing ones are `None`.
pub fn headlines(run: &Run) -> Vec<Headline> {
    let true_grains = num(&run.segment, &["grains_true"]).or_else(|| {
        run.phantom.as_ref().and_then(|p| find_key(p, "grains")).and_then(Value::as_array).map(|a| a.len() as f64)
    });
    let blocks = run
        .mesh
        .as_ref()
        .and_then(|m| m.get("totals"))
        .and_then(|t| t.get("blocks"))
        .and_then(Value::as_f64)
        .or_else(|| num(&run.mesh, &["total_blocks", "block_count"]));
    let m_to_mm = |x: Option<f64>| x.map(|x| x * 1e3);
    vec![
        Headline { what: "grains in the phantom (truth)", value: fmt(true_grains, 0), unit: "" },
        Headline { what: "grains found by bbm-segment", value: fmt(num(&run.segment, &["grains_found"]), 0), unit: "" },
        Headline { what: "mean Dice of matched grains", value: fmt(num(&run.segment, &["mean_dice"]), 4), unit: "" },
        Headline { what: "min Dice of matched grains", value: fmt(num(&run.segment, &["min_dice"]), 4), unit: "" },
        Headline { what: "blocks", value: fmt(blocks, 0), unit: "" },
        Headline {
            what: "bonds installed",
            value: fmt(num(&run.summary, &["bonds_created", "bonds_installed"]), 0),
            unit: "",
        },
        Headline { what: "peak load", value: fmt(num(&run.summary, &["peak_load_n"]), 3), unit: "N" },
        Headline {
            what: "displacement at peak",
            value: fmt(m_to_mm(num(&run.summary, &["displacement_at_peak_m"])), 5),
            unit: "mm",
        },
        Headline { what: "first grain to fracture", value: first_fracture(&run.summary), unit: "" },
        Headline { what: "breakage energy", value: breakage_energy(&run.summary), unit: "N/m" },
        Headline {
            what: "slip fraction of boundary work",
            value: fmt(num(&run.summary, &["slip_fraction"]), 3),
            unit: "",
        },
        Headline {
            what: "energy balance error",
            value: fmt(num(&run.summary, &["energy_balance_error"]), 4),
            unit: "of boundary work",
        },
    ]
}

/// Plain-text summary for the terminal.
pub fn summary_text(run: &Run) -> String {
    let mut s = String::new();
    for h in headlines(run) {
        let v = h.value.clone().unwrap_or_else(|| "(not reported)".to_string());
        s.push_str(&format!("{:<34} {} {}\n", h.what, v, h.unit).replace(" \n", "\n"));
    }
    for c in &run.charts {
        s.push_str(&format!("chart: {}\n", c.display()));
    }
    s
}

/// The reference paper's numbers (Jarrar, Alshibli & Al-Raoush; Tables 2–4).
pub const PAPER_TABLE: &[(&str, &str, &str)] = &[
    ("cube: peak load (N)", "1,605.1", "1,640.3"),
    ("cube: displacement at peak (mm)", "0.0220", "0.0196"),
    ("cube: average stiffness (N/mm)", "86,334", "87,043"),
    ("single grain: peak load (N)", "135.7", "129.8"),
    ("column test 1: peak load (N)", "35.4", "38.3"),
    ("column test 2: peak load (N)", "34.2", "33.7"),
    ("column test 3: peak load (N)", "57.9", "60.5"),
    ("column tests: breakage energy (N/m)", "90.3–605.6", "80.2–514.6"),
    ("column tests: slip / boundary work", "", "25–35%"),
];

fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// A self-contained HTML page: headline figures, the paper's numbers, every chart inline.
pub fn html(run: &Run) -> Result<String, ReportError> {
    let mut h = String::from(
        "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>bbm run report</title>\n<style>body{font-family:sans-serif;max-width:1000px;margin:2em auto}table{border-collapse:collapse}td,th{border:1px solid #999;padding:4px 8px}</style></head><body>\n",
    );
    h.push_str(&format!(
        "<h1>bbm run: {}</h1>\n<h2>Our figures</h2>\n<table><tr><th>figure</th><th>value</th><th>unit</th></tr>\n",
        escape(&run.root.display().to_string())
    ));
    for x in headlines(run) {
        h.push_str(&format!(
            "<tr><td>{}</td><td>{}</td><td>{}</td></tr>\n",
            x.what,
            escape(x.value.as_deref().unwrap_or("not reported")),
            x.unit
        ));
    }
    h.push_str("</table>\n<h2>The reference paper (experiment, BBM)</h2>\n<table><tr><th>figure</th><th>experiment</th><th>paper's BBM</th></tr>\n");
    for (what, exp, bbm) in PAPER_TABLE {
        h.push_str(&format!("<tr><td>{what}</td><td>{exp}</td><td>{bbm}</td></tr>\n"));
    }
    h.push_str("</table>\n<h2>Charts</h2>\n");
    for c in &run.charts {
        let svg =
            std::fs::read_to_string(c).map_err(|source| ReportError::Io { path: c.display().to_string(), source })?;
        let rel = c.strip_prefix(&run.root).unwrap_or(c);
        h.push_str(&format!("<h3>{}</h3>\n{}\n", escape(&rel.display().to_string()), svg));
    }
    h.push_str("</body></html>\n");
    Ok(h)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn find_key_searches_nested_objects_and_arrays() {
        let v: Value = serde_json::json!({"a": {"b": [{"c": 1}, {"peak_load_n": 2.5}]}});
        assert_eq!(find_key(&v, "peak_load_n").and_then(Value::as_f64), Some(2.5));
        assert!(find_key(&v, "missing").is_none());
    }

    #[test]
    fn collect_reads_reports_and_charts_and_reports_missing_figures() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir(dir.path().join("sim")).unwrap();
        std::fs::write(dir.path().join("sim/summary.json"), r#"{"peak_load_n": 12.5, "slip_fraction": 0.3}"#).unwrap();
        std::fs::write(dir.path().join("sim/f.svg"), "<svg></svg>").unwrap();
        let run = collect(dir.path()).unwrap();
        assert_eq!(run.charts.len(), 1);
        let text = summary_text(&run);
        assert!(text.contains("12.500 N"), "{text}");
        assert!(text.contains("grains found by bbm-segment") && text.contains("(not reported)"));
        let page = html(&run).unwrap();
        assert!(page.contains("<svg></svg>") && page.contains("1,640.3"));
    }

    #[test]
    fn flagged_breakage_energy_is_marked_not_meaningful() {
        let ok = Some(serde_json::json!({"fracture": {"breakage_energy_n_per_m": 915.0,
            "breakage_energy_fit_r_squared": 0.99, "breakage_energy_warning": null}}));
        assert_eq!(breakage_energy(&ok).as_deref(), Some("915.00"));
        let bad = Some(serde_json::json!({"fracture": {"breakage_energy_n_per_m": 24.69,
            "breakage_energy_fit_r_squared": 0.00086, "breakage_energy_warning": "not meaningful"}}));
        assert_eq!(breakage_energy(&bad).as_deref(), Some("24.69 (NOT MEANINGFUL: fit R² 0.0009)"));
        // a good fit of a falling line: the reason is the sign, not the R²
        let falling = Some(serde_json::json!({"fracture": {"breakage_energy_n_per_m": -3256.59,
            "breakage_energy_fit_r_squared": 0.947, "breakage_energy_warning": "not meaningful: slope ≤ 0"}}));
        assert_eq!(
            breakage_energy(&falling).as_deref(),
            Some("-3256.59 (NOT MEANINGFUL: net work falls as new surface grows)")
        );
    }

    #[test]
    fn empty_folder_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        assert!(matches!(collect(dir.path()), Err(ReportError::NothingFound(_))));
        assert!(matches!(collect(&dir.path().join("nope")), Err(ReportError::NotAFolder(_))));
    }

    #[test]
    fn malformed_json_names_the_file() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("mesh.json"), "{not json").unwrap();
        let err = collect(dir.path()).unwrap_err().to_string();
        assert!(err.contains("mesh.json"), "{err}");
    }
}
