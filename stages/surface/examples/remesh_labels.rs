//! Remesh every grain of a labels.tif to the given edges and report triangles, volume change,
//! self-intersections and time:
//! `cargo run --release -p bbm-surface --example remesh_labels LABELS.tif EDGE_UM...`.
use bbm_surface::remesh::{isotropic_remesh, RemeshOptions};
use bbm_surface::spatial::self_intersections;
use bbm_surface::{grain_surfaces, SurfaceOptions};
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let path = args.first().expect("usage: remesh_labels LABELS.tif EDGE_UM...");
    let edges: Vec<f64> = args[1..].iter().filter_map(|a| a.parse().ok()).collect();
    let v = bbm_volume::read_volume(std::path::Path::new(path)).expect("read labels");
    let v = v.to_labels_u32().expect("integer labels");
    let t0 = Instant::now();
    let gs = grain_surfaces(&v, None, &SurfaceOptions::default()).unwrap();
    println!("surfaces in {:.2} s", t0.elapsed().as_secs_f64());
    let check = std::env::var("NOCHECK").is_err();
    for (l, g) in gs {
        let g = g.unwrap();
        let t2 = Instant::now();
        let x = self_intersections(&g.mesh).len();
        println!(
            "grain {l}: {} triangles, {} voxels, touches border {}, {x} self-intersections (checked in {:.2} s)",
            g.triangles,
            g.voxels,
            g.touches_border,
            t2.elapsed().as_secs_f64()
        );
        for &e in &edges {
            let every = std::env::var("EVERY").is_ok();
            let o = RemeshOptions {
                check_self_intersections: check,
                check_every_operation: every,
                ..RemeshOptions::default()
            };
            let t1 = Instant::now();
            match isotropic_remesh(&g.mesh, e, &o) {
                Ok(r) => {
                    let dt = t1.elapsed().as_secs_f64();
                    let t = r.topology();
                    let (amin, a20, emin, emax) = quality(&r);
                    println!(
                        "  {e} um: {} triangles, dV {:+.4}%, {:.2} s, watertight {} manifold {} euler {} self-x {}, \
                         min angle {amin:.1} deg, {a20} below 20 deg, edges {emin:.1}-{emax:.1} um",
                        r.triangles.len(),
                        100.0 * (r.signed_volume() / g.enclosed_volume_um3 - 1.0),
                        dt,
                        t.is_watertight(),
                        t.is_manifold(),
                        t.euler_characteristic,
                        self_intersections(&r).len()
                    );
                }
                Err(err) => println!("  {e} um: {err} ({:.2} s)", t1.elapsed().as_secs_f64()),
            }
        }
    }
}

/// Smallest triangle angle (degrees), triangles with an angle under 20 degrees, edge range.
fn quality(m: &bbm_surface::TriMesh) -> (f64, usize, f64, f64) {
    let (mut amin, mut n20, mut emin, mut emax) = (180.0f64, 0, f64::INFINITY, 0.0f64);
    for t in 0..m.triangles.len() {
        let p = m.triangle(t);
        let mut tmin = 180.0f64;
        for k in 0..3 {
            let (a, b, c) = (p[k], p[(k + 1) % 3], p[(k + 2) % 3]);
            let u: Vec<f64> = (0..3).map(|i| b[i] - a[i]).collect();
            let v: Vec<f64> = (0..3).map(|i| c[i] - a[i]).collect();
            let lu = u.iter().map(|x| x * x).sum::<f64>().sqrt();
            let lv = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            let cos = u.iter().zip(&v).map(|(x, y)| x * y).sum::<f64>() / (lu * lv);
            tmin = tmin.min(cos.clamp(-1.0, 1.0).acos().to_degrees());
            emin = emin.min(lu);
            emax = emax.max(lu);
        }
        amin = amin.min(tmin);
        if tmin < 20.0 {
            n20 += 1;
        }
    }
    (amin, n20, emin, emax)
}
