//! Where marching cubes of a voxelised grain stops being trustworthy: spheres and rough
//! grains of equivalent diameter 3 to 64 voxels (3 sub-voxel centre offsets each), volume,
//! area, mean and Hausdorff distance to the true surface.
//!
//! `cargo run --release -p bbm-surface --example resolution_sweep [-- OUT_DIR]` writes
//! `surface-resolution-volume.svg` and `surface-resolution-distance.svg` (default
//! docs/bench/) and prints the markdown table of docs/mesh.md.
use bbm_chart::{write_chart, Chart, Series, Style};
use bbm_surface::spatial::TriangleGrid;
use bbm_surface::{grain_surface, SurfaceOptions};
use bbm_volume::{Spacing, Volume};
use ndarray::Array3;
use std::path::PathBuf;

fn fib(n: usize) -> Vec<[f64; 3]> {
    let ga = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).sqrt();
            let t = ga * i as f64;
            [r * t.cos(), r * t.sin(), z]
        })
        .collect()
}

/// Star-shaped grain: radius r0 · (1 + a · lobes(direction)); a = 0 is a sphere.
fn radius(r0: f64, a: f64, d: [f64; 3]) -> f64 {
    r0 * (1.0 + a * (3.0 * d[0] * d[1] + 0.8 * (d[2] * d[2] - 0.33) + 0.6 * d[0] * d[0] * d[0] + 0.5 * d[1] * d[2]))
}

type Points = Vec<(f64, f64)>;

struct Row {
    voxel_err: f64,
    volume_err: f64,
    area_err: f64,
    mean_vox: f64,
    haus_vox: f64,
}

fn measure(dia: f64, a: f64, off: [f64; 3]) -> Option<Row> {
    let r0 = dia / 2.0;
    let n = (dia * 1.4 + 6.0).ceil() as usize;
    let c: [f64; 3] = std::array::from_fn(|k| n as f64 / 2.0 + off[k]);
    let g = |p: [f64; 3]| {
        let q = [p[0] - c[0], p[1] - c[1], p[2] - c[2]];
        let l = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).sqrt().max(1e-12);
        l - radius(r0, a, [q[0] / l, q[1] / l, q[2] / l])
    };
    let data = Array3::from_shape_fn((n, n, n), |(z, y, x)| u32::from(g([x as f64, y as f64, z as f64]) < 0.0));
    let v = Volume::new(data, Spacing::isotropic(1.0));
    let s =
        grain_surface(&v, 1, &SurfaceOptions { min_voxels: 1, warn_diameter_vox: 0.0, ..Default::default() }).ok()?;
    let dirs = fib(100_000);
    let vol: f64 = dirs.iter().map(|&d| radius(r0, a, d).powi(3) / 3.0).sum::<f64>() * 4.0 * std::f64::consts::PI
        / dirs.len() as f64;
    // True area: ∫ r² / cos(angle between radius and normal) dΩ, same quadrature.
    let e = 1e-5 * r0;
    let dist = |p: [f64; 3]| {
        let gr: [f64; 3] = std::array::from_fn(|k| {
            let (mut a1, mut b1) = (p, p);
            a1[k] += e;
            b1[k] -= e;
            (g(a1) - g(b1)) / (2.0 * e)
        });
        g(p) / (gr[0] * gr[0] + gr[1] * gr[1] + gr[2] * gr[2]).sqrt()
    };
    let area: f64 = dirs
        .iter()
        .map(|&d| {
            let r = radius(r0, a, d);
            let p = [c[0] + r * d[0], c[1] + r * d[1], c[2] + r * d[2]];
            let gr: [f64; 3] = std::array::from_fn(|k| {
                let (mut a1, mut b1) = (p, p);
                a1[k] += e;
                b1[k] -= e;
                (g(a1) - g(b1)) / (2.0 * e)
            });
            let gl = (gr[0] * gr[0] + gr[1] * gr[1] + gr[2] * gr[2]).sqrt();
            let cosang = (gr[0] * d[0] + gr[1] * d[1] + gr[2] * d[2]) / gl;
            r * r / cosang
        })
        .sum::<f64>()
        * 4.0
        * std::f64::consts::PI
        / dirs.len() as f64;
    let dv: Vec<f64> = s.mesh.vertices.iter().map(|&p| dist(p).abs()).collect();
    let mean = dv.iter().sum::<f64>() / dv.len() as f64;
    let mut haus = dv.iter().copied().fold(0.0, f64::max);
    let grid = TriangleGrid::new(&s.mesh, 0.0);
    for &d in dirs.iter().step_by(25) {
        let r = radius(r0, a, d);
        let p = [c[0] + r * d[0], c[1] + r * d[1], c[2] + r * d[2]];
        haus = haus.max(grid.closest_point(p)?.2);
    }
    Some(Row {
        voxel_err: s.voxel_volume_um3 / vol - 1.0,
        volume_err: s.enclosed_volume_um3 / vol - 1.0,
        area_err: s.area_um2 / area - 1.0,
        mean_vox: mean,
        haus_vox: haus,
    })
}

fn main() {
    let out = std::env::args().nth(1).map(PathBuf::from).unwrap_or_else(|| PathBuf::from("docs/bench"));
    std::fs::create_dir_all(&out).expect("output folder");
    let diameters = [3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 12.0, 16.0, 24.0, 32.0, 48.0, 64.0];
    let offsets = [[0.0, 0.0, 0.0], [0.31, 0.17, 0.44], [0.5, 0.5, 0.5]];
    println!("| shape | diameter (voxels) | voxel-count volume error % | surface volume error % | area error % | mean distance (voxels) | Hausdorff (voxels) |");
    println!("|---|---|---|---|---|---|---|");
    let mut series: Vec<(String, Points, Points, Points)> = Vec::new();
    for (name, a) in [("sphere", 0.0), ("rough grain", 0.12)] {
        let (mut sv, mut sm, mut sh) = (Vec::new(), Vec::new(), Vec::new());
        for &d in &diameters {
            let rows: Vec<Row> = offsets.iter().filter_map(|&o| measure(d, a, o)).collect();
            if rows.is_empty() {
                println!("| {name} | {d} | no surface | | | | |");
                continue;
            }
            let worst = |f: &dyn Fn(&Row) -> f64| {
                rows.iter().map(f).fold(0.0, |m: f64, x| if x.abs() > m.abs() { x } else { m })
            };
            let (vx, v, ar, m, h) = (
                worst(&|r| r.voxel_err),
                worst(&|r| r.volume_err),
                worst(&|r| r.area_err),
                worst(&|r| r.mean_vox),
                worst(&|r| r.haus_vox),
            );
            println!(
                "| {name} | {d} | {:.2} | {:.2} | {:.1} | {:.3} | {:.2} |",
                100.0 * vx,
                100.0 * v,
                100.0 * ar,
                m,
                h
            );
            sv.push((d, 100.0 * v.abs()));
            sm.push((d, m));
            sh.push((d, h));
        }
        series.push((name.to_string(), sv, sm, sh));
    }
    let mut cv =
        Chart::new("Grain volume error against resolution", "equivalent diameter (voxels)", "|volume error| (%)");
    cv.log_x = true;
    cv.log_y = true;
    let mut cd = Chart::new(
        "Distance to the true surface against resolution",
        "equivalent diameter (voxels)",
        "distance (voxels)",
    );
    cd.log_x = true;
    for (name, sv, sm, sh) in series {
        cv = cv.with_series(Series::new(
            name.clone(),
            sv.into_iter().map(|(d, v)| (d, v.max(1e-3))).collect(),
            Style::LinePoints,
        ));
        cd = cd.with_series(Series::new(format!("{name}: mean"), sm, Style::LinePoints));
        cd = cd.with_series(Series::new(format!("{name}: Hausdorff"), sh, Style::LinePoints));
    }
    write_chart(&cv, &out.join("surface-resolution-volume.svg")).expect("chart");
    write_chart(&cd, &out.join("surface-resolution-distance.svg")).expect("chart");
    eprintln!("charts in {}", out.display());
}
