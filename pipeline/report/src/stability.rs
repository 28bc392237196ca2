//! One page of failure maps: where each stage stops working.
//!
//! Collected, not recomputed, where a stage already keeps its map in docs (segmentation against
//! noise and contact width, `docs/segment.md`; surfaces against resolution, `docs/mesh.md`):
//! their SVGs are inlined and their tables converted. The DEM map (outcome against dt factor and
//! density scaling) is cheap and made here from a sweep of run folders named `ds<S>-dt<F>`, each
//! holding either `sim/summary.json` (finished) or `sim.err` (bbm-simulate's error output).

use crate::{find_key, ReportError};
use bbm_chart::CategoryMap;
use serde_json::Value;
use std::path::{Path, PathBuf};

/// Outcome of one DEM run of the sweep.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DemOutcome {
    /// Finished, energy balance within tolerance, peak within tolerance of the reference.
    Stable,
    /// Finished, but the energy balance error or the peak's deviation exceeds the tolerance.
    Inaccurate,
    /// Stopped by the simulator's stability watchdog.
    Unstable,
    /// Failed for another reason, or left nothing.
    Failed,
}

impl DemOutcome {
    pub const CLASSES: [&'static str; 4] = ["stable", "inaccurate", "unstable (watchdog)", "failed"];
    fn index(self) -> usize {
        self as usize
    }
}

/// One cell of the DEM map.
#[derive(Debug, Clone, PartialEq)]
pub struct DemCell {
    pub run: PathBuf,
    pub density_scaling: f64,
    pub dt_factor: f64,
    pub outcome: DemOutcome,
    pub peak_load_n: Option<f64>,
    pub energy_balance_error: Option<f64>,
    pub note: String,
}

/// `ds1e4-dt0.8` → (1e4, 0.8).
pub fn parse_setting(name: &str) -> Option<(f64, f64)> {
    let (ds, dt) = name.split_once('-')?;
    Some((ds.strip_prefix("ds")?.parse().ok()?, dt.strip_prefix("dt")?.parse().ok()?))
}

fn read_json(path: &Path) -> Result<Value, ReportError> {
    let text =
        std::fs::read_to_string(path).map_err(|source| ReportError::Io { path: path.display().to_string(), source })?;
    serde_json::from_str(&text).map_err(|source| ReportError::Json { path: path.display().to_string(), source })
}

/// Classify the sweep. The reference peak is the finished run with the smallest density scaling
/// and, among those, the smallest dt factor (the most accurate setting); `tolerance` applies to
/// both the peak's deviation from it and the energy balance error.
pub fn dem_cells(runs: &[PathBuf], tolerance: f64) -> Result<Vec<DemCell>, ReportError> {
    let mut cells = Vec::new();
    for run in runs {
        let name = run.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let (ds, dt) = parse_setting(&name).ok_or_else(|| {
            ReportError::NotAFolder(format!(
                "{}: name the sweep folders ds<density scaling>-dt<dt factor>, e.g. ds1e4-dt0.8",
                run.display()
            ))
        })?;
        let summary = run.join("sim/summary.json");
        let err = run.join("sim.err");
        let mut cell = DemCell {
            run: run.clone(),
            density_scaling: ds,
            dt_factor: dt,
            outcome: DemOutcome::Failed,
            peak_load_n: None,
            energy_balance_error: None,
            note: String::new(),
        };
        if summary.is_file() {
            let v = read_json(&summary)?;
            cell.peak_load_n = find_key(&v, "peak_load_n").and_then(Value::as_f64);
            cell.energy_balance_error = find_key(&v, "energy_balance_error").and_then(Value::as_f64);
            cell.outcome = DemOutcome::Stable;
        } else if err.is_file() {
            let text = std::fs::read_to_string(&err)
                .map_err(|source| ReportError::Io { path: err.display().to_string(), source })?;
            cell.outcome = if text.contains("unstable") { DemOutcome::Unstable } else { DemOutcome::Failed };
            cell.note = text.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or("").trim().to_string();
        } else {
            cell.note = "no summary.json and no sim.err".into();
        }
        cells.push(cell);
    }
    // Reference: the finished run of smallest dt factor at the smallest density scaling.
    let reference = cells
        .iter()
        .filter(|c| c.outcome == DemOutcome::Stable && c.peak_load_n.is_some())
        .min_by(|a, b| a.density_scaling.total_cmp(&b.density_scaling).then(a.dt_factor.total_cmp(&b.dt_factor)))
        .and_then(|c| c.peak_load_n);
    for c in cells.iter_mut().filter(|c| c.outcome == DemOutcome::Stable) {
        let ok_energy = c.energy_balance_error.is_some_and(|e| e.abs() <= tolerance);
        let dev = match (c.peak_load_n, reference) {
            (Some(p), Some(r)) if r != 0.0 => ((p - r) / r).abs(),
            _ => f64::INFINITY,
        };
        if !ok_energy || dev.is_nan() || dev > tolerance {
            c.outcome = DemOutcome::Inaccurate;
        }
        c.note = format!(
            "peak {:.2} N ({:+.1}% of the reference), energy balance error {:.1}%",
            c.peak_load_n.unwrap_or(f64::NAN),
            100.0 * (c.peak_load_n.unwrap_or(f64::NAN) / reference.unwrap_or(f64::NAN) - 1.0),
            100.0 * c.energy_balance_error.unwrap_or(f64::NAN)
        );
    }
    Ok(cells)
}

/// The DEM map: dt factor across, density scaling down.
pub fn dem_map(cells: &[DemCell], tolerance: f64) -> CategoryMap {
    let mut dts: Vec<f64> = cells.iter().map(|c| c.dt_factor).collect();
    let mut dss: Vec<f64> = cells.iter().map(|c| c.density_scaling).collect();
    for v in [&mut dts, &mut dss] {
        v.sort_by(f64::total_cmp);
        v.dedup();
    }
    let cells_grid = dss
        .iter()
        .map(|ds| {
            dts.iter()
                .map(|dt| {
                    cells
                        .iter()
                        .find(|c| c.dt_factor == *dt && c.density_scaling == *ds)
                        .map(|c| c.outcome.index())
                        .unwrap_or(DemOutcome::Failed.index())
                })
                .collect()
        })
        .collect();
    CategoryMap {
        title: format!("DEM: outcome against dt factor (tolerance {:.0}%)", tolerance * 100.0),
        x_label: "dt factor (fraction of the critical step)".into(),
        y_label: "density scaling".into(),
        x_ticks: dts.iter().map(|d| format!("{d}")).collect(),
        y_ticks: dss.iter().map(|d| format!("{d:e}")).collect(),
        cells: cells_grid,
        classes: DemOutcome::CLASSES.iter().map(|s| s.to_string()).collect(),
    }
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// Markdown pipe tables of `text` (lines starting with `|`) as HTML tables; other lines as
/// paragraphs. Enough for the tables the docs keep between markers.
pub fn markdown_tables_to_html(text: &str) -> String {
    let mut h = String::new();
    let mut in_table = false;
    let mut header = true;
    for line in text.lines() {
        let l = line.trim();
        if l.starts_with('|') {
            if !in_table {
                h.push_str("<table>\n");
                in_table = true;
                header = true;
            }
            let cells: Vec<&str> = l.trim_matches('|').split('|').map(str::trim).collect();
            if cells.iter().all(|c| !c.is_empty() && c.chars().all(|ch| ch == '-' || ch == ':')) {
                continue;
            }
            let tag = if header { "th" } else { "td" };
            h.push_str("<tr>");
            for c in cells {
                h.push_str(&format!("<{tag}>{}</{tag}>", escape(c)));
            }
            h.push_str("</tr>\n");
            header = false;
        } else {
            if in_table {
                h.push_str("</table>\n");
                in_table = false;
            }
            if !l.is_empty() && !l.starts_with("<!--") {
                h.push_str(&format!("<p>{}</p>\n", escape(l)));
            }
        }
    }
    if in_table {
        h.push_str("</table>\n");
    }
    h
}

/// The text of a markdown file between `<!-- NAME:begin -->` and `<!-- NAME:end -->`, or from a
/// heading line `## NAME`/`### NAME` to the next heading when there are no such markers.
pub fn doc_section(text: &str, name: &str) -> Option<String> {
    let (b, e) = (format!("<!-- {name}:begin -->"), format!("<!-- {name}:end -->"));
    if let (Some(i), Some(j)) = (text.find(&b), text.find(&e)) {
        return (i < j).then(|| text[i + b.len()..j].to_string());
    }
    let mut lines = text.lines().skip_while(|l| l.trim_start_matches('#').trim() != name || !l.starts_with('#'));
    lines.next()?;
    Some(lines.take_while(|l| !l.starts_with('#')).collect::<Vec<_>>().join("\n"))
}

/// A section of the page: a title, a source line (where it comes from, how to regenerate), HTML.
pub struct Section {
    pub title: String,
    pub source: String,
    pub html: String,
}

/// The whole page.
pub fn page(sections: &[Section]) -> String {
    let mut h = String::from(
        "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>bbm failure maps</title>\n<style>body{font-family:sans-serif;max-width:1000px;margin:2em auto}table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #999;padding:3px 6px;font-size:90%}.src{color:#555;font-size:90%}</style></head><body>\n<h1>bbm: where each stage stops working</h1>\n",
    );
    for s in sections {
        h.push_str(&format!("<h2>{}</h2>\n<p class=\"src\">{}</p>\n{}\n", escape(&s.title), escape(&s.source), s.html));
    }
    h.push_str("</body></html>\n");
    h
}

/// The DEM section: map and a table of every run.
pub fn dem_section(cells: &[DemCell], tolerance: f64, specimen: &str) -> Result<Section, bbm_chart::ChartError> {
    let svg = bbm_chart::render_category_map_svg(&dem_map(cells, tolerance))?;
    let mut html = svg;
    html.push_str(
        "\n<table><tr><th>run</th><th>density scaling</th><th>dt factor</th><th>outcome</th><th>detail</th></tr>\n",
    );
    for c in cells {
        html.push_str(&format!(
            "<tr><td>{}</td><td>{:e}</td><td>{}</td><td>{}</td><td>{}</td></tr>\n",
            escape(&c.run.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()),
            c.density_scaling,
            c.dt_factor,
            DemOutcome::CLASSES[c.outcome.index()],
            escape(&c.note)
        ));
    }
    html.push_str("</table>\n");
    Ok(Section {
        title: "DEM: dt factor and density scaling".into(),
        source: format!(
            "Run here (make stability): {specimen}. Stable = finished with the energy balance error and the peak's \
             deviation from the reference (smallest density scaling, smallest dt factor) both within {:.0}%; \
             unstable = stopped by bbm-simulate's watchdog (docs/sim.md).",
            tolerance * 100.0
        ),
        html,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_parse_from_folder_names() {
        assert_eq!(parse_setting("ds1e4-dt0.8"), Some((1e4, 0.8)));
        assert_eq!(parse_setting("ds100-dt2"), Some((100.0, 2.0)));
        assert_eq!(parse_setting("base"), None);
        assert_eq!(parse_setting("ds1e4-x"), None);
    }

    #[test]
    fn sweep_is_classified_against_the_most_accurate_finished_run() {
        let d = tempfile::tempdir().unwrap();
        let w = |name: &str, summary: Option<&str>, err: Option<&str>| {
            let r = d.path().join(name);
            std::fs::create_dir_all(r.join("sim")).unwrap();
            if let Some(s) = summary {
                std::fs::write(r.join("sim/summary.json"), s).unwrap();
            }
            if let Some(e) = err {
                std::fs::write(r.join("sim.err"), e).unwrap();
            }
            r
        };
        let runs = vec![
            w("ds1e3-dt0.4", Some(r#"{"peak_load_n": 100.0, "energy_balance_error": 0.01}"#), None),
            w("ds1e3-dt0.8", Some(r#"{"peak_load_n": 103.0, "energy_balance_error": 0.02}"#), None),
            w("ds1e3-dt1.6", Some(r#"{"peak_load_n": 130.0, "energy_balance_error": 0.02}"#), None),
            w("ds1e3-dt3", None, Some("bbm-simulate: error: unstable at step 12: lower --dt-factor\n")),
            w("ds1e4-dt0.4", None, None),
        ];
        let cells = dem_cells(&runs, 0.05).unwrap();
        let o: Vec<DemOutcome> = cells.iter().map(|c| c.outcome).collect();
        use DemOutcome::*;
        assert_eq!(o, vec![Stable, Stable, Inaccurate, Unstable, Failed]);
        let map = dem_map(&cells, 0.05);
        assert_eq!(map.x_ticks, vec!["0.4", "0.8", "1.6", "3"]);
        assert_eq!(map.cells.len(), 2);
        assert_eq!(map.cells[0], vec![0, 0, 1, 2]);
        let s = dem_section(&cells, 0.05, "test").unwrap();
        assert!(s.html.contains("<svg") && s.html.contains("unstable (watchdog)"));
    }

    #[test]
    fn doc_sections_and_tables_convert() {
        let md = "# T\n## Failure map\ntext a\n| a | b |\n|---|---|\n| 1 | <2> |\n## Next\nno\n<!-- m:begin -->\n| x |\n|---|\n| y |\n<!-- m:end -->\n";
        let s = doc_section(md, "Failure map").unwrap();
        assert!(s.contains("text a") && !s.contains("no"));
        let h = markdown_tables_to_html(&s);
        assert!(h.contains("<th>a</th>") && h.contains("<td>&lt;2&gt;</td>") && h.contains("<p>text a</p>"), "{h}");
        let m = doc_section(md, "m").unwrap();
        assert!(markdown_tables_to_html(&m).contains("<td>y</td>"));
        assert!(doc_section(md, "absent").is_none());
    }
}
