//! Shape quality of remeshed grains: smallest triangle angle, sharpest crease (dihedral angle
//! between neighbouring faces, 180° = flat), strict crossings and closed contacts (bbm-blocks'
//! test) per grain:
//! `cargo run --release -p bbm-surface --example remesh_quality LABELS.tif EDGE_UM [LABEL...]`
//! (borders closed; `OPEN=1` leaves them open; `ALL=1` prints every grain, not only bad ones).
use bbm_surface::remesh::{isotropic_remesh, RemeshOptions};
use bbm_surface::spatial::{contacts, self_intersections};
use bbm_surface::{grain_surfaces, SurfaceOptions, TriMesh};
use rayon::prelude::*;

/// Smallest angle (deg), sharpest crease (deg), triangles with an angle below 10°.
pub fn quality(m: &TriMesh) -> (f64, f64, usize) {
    let mut amin = 180.0f64;
    let mut bad = 0;
    for t in 0..m.triangles.len() {
        let p = m.triangle(t);
        let mut tmin = 180.0f64;
        for k in 0..3 {
            let (a, b, c) = (p[k], p[(k + 1) % 3], p[(k + 2) % 3]);
            let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
            let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
            let d = u[0] * v[0] + u[1] * v[1] + u[2] * v[2];
            let n = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt() * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            tmin = tmin.min((d / n).clamp(-1.0, 1.0).acos().to_degrees());
        }
        if tmin < 10.0 {
            bad += 1;
            if std::env::var("DEBUG").is_ok() {
                let n = m.triangle_normal2(t);
                let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                let e: Vec<String> = (0..3)
                    .map(|k| {
                        let (a, b) = (p[k], p[(k + 1) % 3]);
                        format!("{:.2}", ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt())
                    })
                    .collect();
                eprintln!(
                    "  bad tri {t}: min {tmin:.2} edges {e:?} normal [{:.2},{:.2},{:.2}] at {:.1?}",
                    n[0] / l,
                    n[1] / l,
                    n[2] / l,
                    p[0]
                );
            }
        }
        amin = amin.min(tmin);
    }
    let mut e = std::collections::HashMap::new();
    let mut cmin = 180.0f64;
    for t in 0..m.triangles.len() {
        let n = m.triangle_normal2(t);
        let tr = m.triangles[t];
        for k in 0..3 {
            let key = (tr[k].min(tr[(k + 1) % 3]), tr[k].max(tr[(k + 1) % 3]));
            if let Some(o) = e.insert(key, n) {
                let o: [f64; 3] = o;
                let d = (o[0] * n[0] + o[1] * n[1] + o[2] * n[2])
                    / ((o[0] * o[0] + o[1] * o[1] + o[2] * o[2]).sqrt()
                        * (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt());
                cmin = cmin.min(180.0 - d.clamp(-1.0, 1.0).acos().to_degrees());
            }
        }
    }
    (amin, cmin, bad)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let path = args.first().expect("usage: remesh_quality LABELS.tif EDGE_UM [LABEL...]");
    let edge: f64 = args.get(1).and_then(|a| a.parse().ok()).expect("EDGE_UM");
    let want: Vec<u32> = args[2..].iter().filter_map(|a| a.parse().ok()).collect();
    let v = bbm_volume::read_volume(std::path::Path::new(path)).expect("read labels");
    let v = v.to_labels_u32().expect("integer labels");
    let so = SurfaceOptions { close_border: std::env::var("OPEN").is_err(), ..SurfaceOptions::default() };
    let gs = grain_surfaces(&v, if want.is_empty() { None } else { Some(&want[..]) }, &so).unwrap();
    let all = std::env::var("ALL").is_ok();
    let t0 = std::time::Instant::now();
    let rows: Vec<(u32, String, bool)> = gs
        .into_par_iter()
        .filter_map(|(l, g)| g.ok().map(|g| (l, g)))
        .map(|(l, g)| match isotropic_remesh(&g.mesh, edge, &RemeshOptions::default()) {
            Ok(r) => {
                let (amin, cmin, bad) = quality(&r);
                let (x, c) = (self_intersections(&r).len(), contacts(&r).len());
                let poor = amin < 10.0 || cmin < 20.0 || x + c > 0;
                let s = format!(
                    "grain {l}: border {} {} -> {} triangles, min angle {amin:.2}, {bad} below 10, sharpest crease {cmin:.1}, crossings {x}, contacts {c}, dV {:+.3}%",
                    g.touches_border,
                    g.triangles,
                    r.triangles.len(),
                    100.0 * (r.signed_volume() / g.mesh.signed_volume() - 1.0)
                );
                (l, s, poor)
            }
            Err(e) => (l, format!("grain {l}: {e}"), true),
        })
        .collect();
    let n_poor = rows.iter().filter(|r| r.2).count();
    for (_, s, poor) in &rows {
        if *poor || all {
            println!("{s}");
        }
    }
    println!(
        "{} grains, {n_poor} poor (angle < 10, crease < 20 or contacts), {:.1} s",
        rows.len(),
        t0.elapsed().as_secs_f64()
    );
}
