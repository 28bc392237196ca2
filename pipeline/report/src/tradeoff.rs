//! Speed against accuracy: what each setting of a stage costs in wall time and buys in
//! accuracy, with the Pareto front (the settings no other setting beats on both).
//!
//! Every point is a run folder of the pipeline (phantom/, segment/, mesh/, sim/, as the make
//! rules write them) named after its setting. Accuracy is measured against ground truth where
//! the phantom gives one (segmentation Dice against truth.tif; the surface's volume and area
//! against the phantom's analytic grains) and against a reference run (the finest setting)
//! otherwise (peak load, breakage energy). Times are the stages' own reports (segment.json
//! `total_wall_s`, mesh.json `time_s`, summary.json `wall_time_s`).

use crate::{collect, find_key, ReportError, Run};
use bbm_chart::{Chart, Series, Style};
use serde::Serialize;
use serde_json::Value;
use std::path::{Path, PathBuf};

/// What can go wrong while reading the points.
#[derive(Debug, thiserror::Error)]
pub enum TradeoffError {
    #[error(transparent)]
    Report(#[from] ReportError),
    #[error("{run}: no {what} (expected in {file}); did that stage run in this folder?")]
    Missing { run: String, what: String, file: String },
    #[error("no run folder given")]
    NoRuns,
}

/// Which trade-off a chart shows, and so which time and which accuracy are read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// Voxel size, diffusion iterations: 1 − mean Dice against truth; segment time.
    Segment,
    /// Surface edge: area and enclosed volume against the phantom's analytic grains; mesh time.
    Surface,
    /// Block edge, grading: peak load and breakage energy against the reference; mesh + sim time.
    Blocks,
    /// dt factor, density scaling: peak load and breakage energy against the reference; sim time.
    Sim,
    /// The whole chain: peak load and breakage energy against the reference; segment + mesh + sim time.
    Pipeline,
}

impl Stage {
    pub fn parse(s: &str) -> Option<Stage> {
        Some(match s {
            "segment" => Stage::Segment,
            "surface" => Stage::Surface,
            "blocks" => Stage::Blocks,
            "sim" => Stage::Sim,
            "pipeline" => Stage::Pipeline,
            _ => return None,
        })
    }
    fn name(self) -> &'static str {
        match self {
            Stage::Segment => "segment",
            Stage::Surface => "surface",
            Stage::Blocks => "blocks",
            Stage::Sim => "sim",
            Stage::Pipeline => "pipeline",
        }
    }
    fn time_label(self) -> &'static str {
        match self {
            Stage::Segment => "bbm-segment wall time (s)",
            Stage::Surface => "bbm-mesh wall time (s)",
            Stage::Blocks => "bbm-mesh + bbm-simulate wall time (s)",
            Stage::Sim => "bbm-simulate wall time (s)",
            Stage::Pipeline => "segment + mesh + simulate wall time (s)",
        }
    }
}

/// One setting: its wall time and its errors (relative, ≥ 0; the first is the primary one the
/// front is drawn on).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Point {
    pub label: String,
    pub run: String,
    pub time_s: f64,
    pub errors: Vec<(String, f64)>,
    pub on_front: bool,
}

fn label_of(run: &Path) -> String {
    run.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| run.display().to_string())
}

fn need(run: &Run, v: &Option<Value>, key: &str, file: &str) -> Result<f64, TradeoffError> {
    v.as_ref().and_then(|v| find_key(v, key)).and_then(Value::as_f64).filter(|x| x.is_finite()).ok_or_else(|| {
        TradeoffError::Missing { run: run.root.display().to_string(), what: format!("\"{key}\""), file: file.into() }
    })
}

fn opt(v: &Option<Value>, key: &str) -> Option<f64> {
    v.as_ref().and_then(|v| find_key(v, key)).and_then(Value::as_f64).filter(|x| x.is_finite())
}

/// Sum of `key` over the objects of the array `list` (e.g. every grain's volume).
fn sum_over(v: &Option<Value>, list: &str, key: &str) -> Option<f64> {
    let items = v.as_ref()?.get(list)?.as_array()?;
    let mut s = 0.0;
    for it in items {
        s += find_key(it, key)?.as_f64()?;
    }
    (!items.is_empty()).then_some(s)
}

fn rel(x: f64, reference: f64) -> f64 {
    ((x - reference) / reference).abs()
}

/// The reference values of the simulation-based stages (peak load N, breakage energy N/m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reference {
    pub peak_load_n: f64,
    pub breakage_energy_n_per_m: Option<f64>,
}

pub fn reference_of(run: &Run) -> Result<Reference, TradeoffError> {
    Ok(Reference {
        peak_load_n: need(run, &run.summary, "peak_load_n", "sim/summary.json")?,
        breakage_energy_n_per_m: opt(&run.summary, "breakage_energy_n_per_m"),
    })
}

/// Read one point of `stage` from a run folder.
pub fn read_point(run_dir: &Path, stage: Stage, reference: Option<&Reference>) -> Result<Point, TradeoffError> {
    let run = collect(run_dir)?;
    let seg_t = || need(&run, &run.segment, "total_wall_s", "segment/segment.json");
    let mesh_t = || need(&run, &run.mesh, "time_s", "mesh/mesh.json");
    let sim_t = || need(&run, &run.summary, "wall_time_s", "sim/summary.json");
    let (time_s, errors) = match stage {
        Stage::Segment => {
            let dice = need(&run, &run.segment, "mean_dice", "segment/segment.json")?;
            let mut e = vec![("1 − mean Dice".to_string(), 1.0 - dice)];
            if let Some(r) = opt(&run.segment, "adapted_rand_error") {
                e.push(("adapted Rand error".into(), r));
            }
            (seg_t()?, e)
        }
        Stage::Surface => {
            let missing = |what: &str, file: &str| TradeoffError::Missing {
                run: run.root.display().to_string(),
                what: what.into(),
                file: file.into(),
            };
            let v_true = sum_over(&run.phantom, "grains", "volume_um3")
                .ok_or_else(|| missing("analytic grain volumes", "phantom/phantom.json"))?;
            let v = sum_over(&run.mesh, "grains", "enclosed_volume_um3")
                .ok_or_else(|| missing("surface enclosed volumes", "mesh/mesh.json"))?;
            // Area first: the remesh keeps the volume (its error is the voxels'), the area shows
            // what the surface edge costs.
            let mut e = Vec::new();
            if let (Some(a_true), Some(a)) =
                (sum_over(&run.phantom, "grains", "surface_area_um2"), sum_over(&run.mesh, "grains", "area_um2"))
            {
                e.push(("surface area error".to_string(), rel(a, a_true)));
            }
            e.push(("surface volume error".to_string(), rel(v, v_true)));
            (mesh_t()?, e)
        }
        Stage::Blocks | Stage::Sim | Stage::Pipeline => {
            let r = reference.ok_or(TradeoffError::NoRuns)?;
            let peak = need(&run, &run.summary, "peak_load_n", "sim/summary.json")?;
            let mut e = vec![("peak load error".to_string(), rel(peak, r.peak_load_n))];
            if let (Some(b), Some(b_ref)) = (opt(&run.summary, "breakage_energy_n_per_m"), r.breakage_energy_n_per_m) {
                e.push(("breakage energy error".into(), rel(b, b_ref)));
            }
            let t = match stage {
                Stage::Blocks => mesh_t()? + sim_t()?,
                Stage::Sim => sim_t()?,
                _ => seg_t()? + mesh_t()? + sim_t()?,
            };
            (t, e)
        }
    };
    Ok(Point { label: label_of(run_dir), run: run_dir.display().to_string(), time_s, errors, on_front: false })
}

/// Mark the Pareto front on the primary error: a point is on it when no other point is at
/// least as fast and at least as accurate, and strictly better in one.
pub fn mark_front(points: &mut [Point]) {
    let key = |p: &Point| (p.time_s, p.errors.first().map(|e| e.1).unwrap_or(f64::INFINITY));
    let keys: Vec<(f64, f64)> = points.iter().map(key).collect();
    for (i, p) in points.iter_mut().enumerate() {
        let (t, e) = keys[i];
        p.on_front = !keys.iter().enumerate().any(|(j, &(tj, ej))| j != i && tj <= t && ej <= e && (tj < t || ej < e));
    }
}

/// Read every run as a point of `stage`; the reference (for simulation-based stages) is
/// `reference` or else the first run. Points keep the order given; the front is marked.
pub fn read_points(runs: &[PathBuf], stage: Stage, reference: Option<&Path>) -> Result<Vec<Point>, TradeoffError> {
    let first = runs.first().ok_or(TradeoffError::NoRuns)?;
    let r = match stage {
        Stage::Segment | Stage::Surface => None,
        _ => Some(reference_of(&collect(reference.unwrap_or(first))?)?),
    };
    let mut pts = runs.iter().map(|run| read_point(run, stage, r.as_ref())).collect::<Result<Vec<_>, _>>()?;
    mark_front(&mut pts);
    Ok(pts)
}

/// Error against wall time, one point series per error kind, every primary point labelled by its
/// setting, and the Pareto front of the primary error as a line.
pub fn tradeoff_chart(points: &[Point], stage: Stage, title: &str) -> Chart {
    // Log error axis when every error is positive (against truth they span decades); linear when
    // the reference itself is a point (error 0).
    let log_y = points.iter().all(|p| p.errors.iter().all(|e| e.1 > 0.0));
    let y_label = if log_y { "relative error (log)" } else { "relative error (0 = the reference run)" };
    let mut chart = Chart::new(title, stage.time_label(), y_label);
    chart.log_y = log_y;
    let kinds: Vec<String> = points.first().map(|p| p.errors.iter().map(|e| e.0.clone()).collect()).unwrap_or_default();
    let mut front: Vec<(f64, f64)> = points.iter().filter(|p| p.on_front).map(|p| (p.time_s, p.errors[0].1)).collect();
    front.sort_by(|a, b| a.0.total_cmp(&b.0));
    chart.series.push(Series::new(
        format!("Pareto front ({})", kinds.first().cloned().unwrap_or_default()),
        front,
        Style::Line,
    ));
    for (k, kind) in kinds.iter().enumerate() {
        let pts = points
            .iter()
            .filter_map(|p| p.errors.iter().find(|e| &e.0 == kind).map(|e| (p.time_s, e.1)))
            .collect::<Vec<_>>();
        chart.series.push(Series::new(kind.clone(), pts, Style::Points));
        if k == 0 {
            chart.point_labels = points.iter().map(|p| (p.time_s, p.errors[0].1, format!("  {}", p.label))).collect();
        }
    }
    chart
}

/// The JSON record of a trade-off chart.
pub fn tradeoff_record(points: &[Point], stage: Stage, reference: Option<&str>) -> Value {
    serde_json::json!({
        "tool": "bbm-tradeoff",
        "version": env!("CARGO_PKG_VERSION"),
        "stage": stage.name(),
        "time": stage.time_label(),
        "reference": reference,
        "points": points,
        "front": points.iter().filter(|p| p.on_front).map(|p| p.label.clone()).collect::<Vec<_>>(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pt(label: &str, t: f64, e: f64) -> Point {
        Point { label: label.into(), run: label.into(), time_s: t, errors: vec![("e".into(), e)], on_front: false }
    }

    #[test]
    fn front_keeps_only_undominated_settings() {
        let mut p = vec![
            pt("fast", 1.0, 0.3),
            pt("mid", 2.0, 0.1),
            pt("bad", 3.0, 0.2),
            pt("fine", 9.0, 0.0),
            pt("tie", 2.0, 0.1),
        ];
        mark_front(&mut p);
        let on: Vec<&str> = p.iter().filter(|p| p.on_front).map(|p| p.label.as_str()).collect();
        assert_eq!(on, vec!["fast", "mid", "fine", "tie"]);
    }

    fn write(dir: &Path, rel: &str, text: &str) {
        let p = dir.join(rel);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, text).unwrap();
    }

    #[test]
    fn segment_surface_and_sim_points_read_their_reports() {
        let d = tempfile::tempdir().unwrap();
        let a = d.path().join("vox10");
        write(
            &a,
            "segment/segment.json",
            r#"{"total_wall_s": 2.0, "accuracy": {"mean_dice": 0.99, "adapted_rand_error": 0.01}}"#,
        );
        write(
            &a,
            "phantom/phantom.json",
            r#"{"grains": [{"volume_um3": 100.0, "surface_area_um2": 50.0}, {"volume_um3": 100.0, "surface_area_um2": 50.0}]}"#,
        );
        write(
            &a,
            "mesh/mesh.json",
            r#"{"time_s": 0.5, "grains": [{"surface": {"enclosed_volume_um3": 98.0, "area_um2": 51.0}}, {"surface": {"enclosed_volume_um3": 98.0, "area_um2": 51.0}}]}"#,
        );
        write(
            &a,
            "sim/summary.json",
            r#"{"wall_time_s": 10.0, "peak_load_n": 100.0, "fracture": {"breakage_energy_n_per_m": 50.0}}"#,
        );
        let b = d.path().join("ds1e4");
        write(
            &b,
            "sim/summary.json",
            r#"{"wall_time_s": 1.0, "peak_load_n": 110.0, "fracture": {"breakage_energy_n_per_m": 40.0}}"#,
        );
        let s = read_point(&a, Stage::Segment, None).unwrap();
        assert_eq!(s.time_s, 2.0);
        assert!((s.errors[0].1 - 0.01).abs() < 1e-12);
        let m = read_point(&a, Stage::Surface, None).unwrap();
        assert_eq!(m.errors[0].0, "surface area error");
        assert!((m.errors[0].1 - 0.02).abs() < 1e-12 && (m.errors[1].1 - 0.02).abs() < 1e-12, "{m:?}");
        let pts = read_points(&[a.clone(), b.clone()], Stage::Sim, None).unwrap();
        assert_eq!(pts[0].errors[0].1, 0.0);
        assert!((pts[1].errors[0].1 - 0.1).abs() < 1e-12 && (pts[1].errors[1].1 - 0.2).abs() < 1e-12);
        assert!(pts[0].on_front && pts[1].on_front);
        let whole =
            read_point(&a, Stage::Pipeline, Some(&Reference { peak_load_n: 100.0, breakage_energy_n_per_m: None }))
                .unwrap();
        assert_eq!(whole.time_s, 12.5);
        let chart = tradeoff_chart(&pts, Stage::Sim, "t");
        assert!(bbm_chart::render_svg(&chart).unwrap().contains("ds1e4"));
        // A segment point without a segmentation names the folder and the file.
        let err = read_point(&b, Stage::Segment, None).unwrap_err().to_string();
        assert!(err.contains("ds1e4") && err.contains("segment.json"), "{err}");
    }
}
