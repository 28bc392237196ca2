//! A deterministic multi-grain label volume (rough ellipsoidal grains in contact), our
//! surfaces of all of it, timed; optionally the labels as raw u32 for the peer script.
//!
//! `cargo run --release -p bbm-surface --example pack -- [n=256] [grains=60] [raw_out] [stl_out]`
//! prints one JSON line: grains, triangles, seconds, triangles per second, closed grains
//! (`BBM_LABELS_TIF=labels.tif`: that volume instead of the generated pack; `BBM_AB_SHARE=1`:
//! repetitions alternate without and with `SurfaceOptions::share_grains`, an A/B in one process).
use bbm_surface::{grain_surfaces, io, SurfaceOptions};
use bbm_volume::{Spacing, Volume};
use ndarray::Array3;
use rand::{Rng, SeedableRng};
use std::io::Write;
use std::time::Instant;

pub fn pack(n: usize, grains: usize, seed: u64) -> Volume<u32> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut labels = Array3::<u32>::zeros((n, n, n));
    let mut best = Array3::<f32>::from_elem((n, n, n), 1.0);
    // Radii so that the grains fill roughly half of the volume.
    let r_mean = (0.5 * (n * n * n) as f64 / grains as f64 * 3.0 / (4.0 * std::f64::consts::PI)).cbrt();
    for g in 0..grains {
        let r = r_mean * rng.gen_range(0.7..1.3);
        let c: [f64; 3] = std::array::from_fn(|_| rng.gen_range(0.0..n as f64));
        let ax: [f64; 3] = [1.0, rng.gen_range(0.7..1.0), rng.gen_range(0.55..0.9)];
        let ph: [f64; 3] = std::array::from_fn(|_| rng.gen_range(0.0..6.3));
        let ext = (r * 1.2).ceil() as isize;
        for z in (c[2] as isize - ext).max(0)..(c[2] as isize + ext).min(n as isize) {
            for y in (c[1] as isize - ext).max(0)..(c[1] as isize + ext).min(n as isize) {
                for x in (c[0] as isize - ext).max(0)..(c[0] as isize + ext).min(n as isize) {
                    let d = [x as f64 - c[0], y as f64 - c[1], z as f64 - c[2]];
                    let q = ((d[0] / ax[0]).powi(2) + (d[1] / ax[1]).powi(2) + (d[2] / ax[2]).powi(2)).sqrt();
                    let dir = |k: usize| d[k] / q.max(1e-9);
                    let rough = 1.0
                        + 0.08 * ((3.0 * dir(0) / r + ph[0]).sin() * (2.0 * dir(1) / r + ph[1]).cos())
                        + 0.05 * (4.0 * dir(2) / r + ph[2]).sin();
                    let s = (q / (r * rough)) as f32;
                    let idx = [z as usize, y as usize, x as usize];
                    if s < 1.0 && s < best[idx] {
                        best[idx] = s;
                        labels[idx] = g as u32 + 1;
                    }
                }
            }
        }
    }
    Volume::new(labels, Spacing::isotropic(5.0))
}

#[allow(dead_code)]
fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let n: usize = args.first().and_then(|a| a.parse().ok()).unwrap_or(256);
    let grains: usize = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(60);
    // BBM_LABELS_RAW: read the labels (n³ little-endian u32, as written below) instead of
    // generating them, so that an instruction count of this run is mostly `grain_surfaces`.
    // BBM_LABELS_TIF: a label volume from the pipeline (bbm-phantom's truth.tif, bbm-segment's
    // labels.tif) instead of the generated pack: any shape; `n` and `grains` are then ignored.
    let tif = std::env::var("BBM_LABELS_TIF").ok().filter(|p| !p.is_empty());
    let v = match std::env::var("BBM_LABELS_RAW") {
        _ if tif.is_some() => {
            let p = tif.as_deref().expect("checked");
            let vol = bbm_volume::read_volume(std::path::Path::new(p)).unwrap_or_else(|e| panic!("{p}: {e}"));
            vol.to_labels_u32().unwrap_or_else(|e| panic!("{p}: not a label volume: {e}"))
        }
        Ok(p) => {
            let bytes = std::fs::read(&p).expect("raw labels");
            assert_eq!(bytes.len(), 4 * n * n * n, "{p} is not {n}³ u32 labels");
            let data: Vec<u32> = bytes.chunks_exact(4).map(|c| u32::from_le_bytes(c.try_into().unwrap())).collect();
            Volume::new(Array3::from_shape_vec((n, n, n), data).unwrap(), Spacing::isotropic(5.0))
        }
        Err(_) => pack(n, grains, 7),
    };
    if let Some(p) = args.get(2) {
        let mut f = std::io::BufWriter::new(std::fs::File::create(p).expect("raw output"));
        for &l in v.data.iter() {
            f.write_all(&l.to_le_bytes()).unwrap();
        }
    }
    // BBM_SIGMA / BBM_NO_MATCH: see what smoothing and volume matching cost; BBM_BALANCE:
    // how evenly the grains split over the threads.
    let mut opts = SurfaceOptions { min_voxels: 1, ..SurfaceOptions::default() };
    if let Some(s) = std::env::var("BBM_SIGMA").ok().and_then(|s| s.parse().ok()) {
        opts.sigma_vox = s;
    }
    if std::env::var("BBM_NO_MATCH").is_ok() {
        opts.match_voxel_volume = false;
    }
    let mut times = Vec::new();
    let mut out = Vec::new();
    // BBM_REPS repetitions (default 3): the median is reported, the fastest on stderr (the
    // least disturbed by other load on a shared machine).
    let reps: usize = std::env::var("BBM_REPS").ok().and_then(|s| s.parse().ok()).unwrap_or(3);
    // BBM_AB_SHARE: repetitions alternate without and with grains shared by idle threads
    // (SurfaceOptions::share_grains), and the fastest of each is printed.
    let ab = std::env::var("BBM_AB_SHARE").is_ok();
    let mut ab_times: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
    for rep in 0..reps.max(1) {
        // The last repetition's surfaces are freed before the clock starts (peers.py does the
        // same for the peers): only the making of the surfaces is timed.
        drop(std::mem::take(&mut out));
        let o = if ab { SurfaceOptions { share_grains: rep % 2 == 1, ..opts } } else { opts };
        let t = Instant::now();
        out = grain_surfaces(&v, None, &o).unwrap();
        let dt = t.elapsed().as_secs_f64();
        times.push(dt);
        ab_times[rep % 2].push(dt);
    }
    if ab {
        let [mut off, mut on] = ab_times;
        off.sort_by(f64::total_cmp);
        on.sort_by(f64::total_cmp);
        let med = |t: &[f64]| t.get(t.len() / 2).copied().unwrap_or(f64::NAN);
        let first = |t: &[f64]| t.first().copied().unwrap_or(f64::NAN);
        eprintln!(
            "without / with shared grains: fastest {:.4} / {:.4} s, median {:.4} / {:.4} s",
            first(&off),
            first(&on),
            med(&off),
            med(&on)
        );
    }
    times.sort_by(f64::total_cmp);
    let secs = times[times.len() / 2];
    eprintln!("fastest of {}: {:.4} s", times.len(), times[0]);
    let ok: Vec<_> = out.iter().filter_map(|(_, r)| r.as_ref().ok()).collect();
    let tris: usize = ok.iter().map(|g| g.triangles).sum();
    let closed = ok.iter().filter(|g| g.watertight && g.manifold).count();
    let passes: usize = ok.iter().map(|g| g.contour_passes).sum();
    eprintln!("contour passes: {:.2} per grain", passes as f64 / ok.len() as f64);
    if std::env::var("BBM_DIGEST").is_ok() {
        // Every bit of every grain's result, to check that a speed change keeps the output.
        use std::hash::{Hash, Hasher};
        let mut h = std::collections::hash_map::DefaultHasher::new();
        for g in &ok {
            g.mesh.triangles.hash(&mut h);
            for p in &g.mesh.vertices {
                p.map(f64::to_bits).hash(&mut h);
            }
            [g.area_um2, g.enclosed_volume_um3, g.iso].map(f64::to_bits).hash(&mut h);
            (g.euler_characteristic, g.components, g.watertight, g.manifold).hash(&mut h);
        }
        eprintln!("digest: {:016x}", h.finish());
    }
    if std::env::var("BBM_GEOMETRY_DIGEST").is_ok() {
        // The same without the vertex numbering: each triangle's three vertex positions
        // (bits, in the triangle's order), in triangle order, and the grain's figures, to
        // check that a change of the walk keeps the surfaces while renumbering vertices.
        use std::hash::{Hash, Hasher};
        let mut h = std::collections::hash_map::DefaultHasher::new();
        for g in &ok {
            for t in &g.mesh.triangles {
                t.map(|v| g.mesh.vertices[v as usize].map(f64::to_bits)).hash(&mut h);
            }
            g.mesh.vertices.len().hash(&mut h);
            [g.area_um2, g.enclosed_volume_um3, g.iso].map(f64::to_bits).hash(&mut h);
            (g.euler_characteristic, g.components, g.watertight, g.manifold).hash(&mut h);
        }
        eprintln!("geometry digest: {:016x}", h.finish());
    }
    if std::env::var("BBM_BALANCE").is_ok() {
        // How evenly the grains split over the threads (triangles as the proxy for work):
        // the largest grain's share, and the longest thread of the largest-first greedy
        // schedule against a perfect split.
        let threads = rayon::current_num_threads().max(1);
        let mut t: Vec<usize> = ok.iter().map(|g| g.triangles).collect();
        t.sort_unstable_by(|a, b| b.cmp(a));
        let mut load = vec![0usize; threads];
        for &w in &t {
            *load.iter_mut().min().expect("a thread") += w;
        }
        let longest = *load.iter().max().unwrap_or(&0);
        eprintln!(
            "balance: largest grain {:.1}% of the triangles; greedy {threads}-thread schedule {:.3}x a perfect split",
            100.0 * t.first().copied().unwrap_or(0) as f64 / tris.max(1) as f64,
            longest as f64 * threads as f64 / tris.max(1) as f64
        );
    }
    if let Some(p) = args.get(3) {
        // The largest interior grain, for the trimesh check.
        let g = ok.iter().filter(|g| !g.touches_border).max_by_key(|g| g.voxels).expect("an interior grain");
        io::write_stl(&g.mesh, std::path::Path::new(p)).unwrap();
        eprintln!(
            "wrote grain {} ({} triangles, volume {:.6e} um3) to {p}",
            g.label, g.triangles, g.enclosed_volume_um3
        );
        println!(
            "{{\"stl_label\": {}, \"stl_volume_um3\": {}, \"stl_triangles\": {}}}",
            g.label, g.enclosed_volume_um3, g.triangles
        );
    }
    let [sz, sy, sx] = v.shape_zyx();
    println!(
        "{{\"tool\": \"bbm-surface\", \"n\": {n}, \"shape_zyx\": [{sz}, {sy}, {sx}], \"grains\": {}, \"triangles\": {tris}, \"seconds\": {secs:.4}, \
         \"triangles_per_s\": {:.0}, \"fastest_seconds\": {:.4}, \"fastest_triangles_per_s\": {:.0}, \
         \"repetitions\": {}, \"closed_manifold\": {closed}, \"threads\": {}}}",
        ok.len(),
        tris as f64 / secs,
        times[0],
        tris as f64 / times[0],
        times.len(),
        rayon::current_num_threads()
    );
}
