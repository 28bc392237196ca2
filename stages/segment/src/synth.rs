//! A tiny scan simulator for tests, benchmarks and the failure map: spheres (and an optional
//! cylindrical mold shell, a third phase) with partial volume, Gaussian blur and Gaussian
//! noise at a given SNR (contrast / noise σ), plus the truth labels.
//!
//! The project's full phantom generator is `bbm-phantom`; this one exists so that the
//! segmentation can be tested against simple shapes whose geometry is known exactly
//! (e.g. two spheres with a prescribed neck radius).

use crate::grid::{to_array, Dims};
use ndarray::Array3;
use rand::{Rng, SeedableRng};

/// Grey value of air.
pub const AIR: f32 = 1000.0;
/// Grey value of sand.
pub const SAND: f32 = 3000.0;
/// Grey value of the mold phase.
pub const MOLD: f32 = 2000.0;

/// One spherical grain, in voxel coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sphere {
    pub centre_zyx: [f64; 3],
    pub radius: f64,
}

/// A scene to render.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    pub dims: Dims,
    pub spheres: Vec<Sphere>,
    /// Cylindrical shell along z around the volume axis: (inner, outer) radius in voxels.
    pub mold: Option<(f64, f64)>,
    /// Gaussian blur σ, voxels.
    pub blur_sigma: f64,
    /// (SAND − AIR) / noise σ; infinite = no noise.
    pub snr: f64,
    pub seed: u64,
}

/// Rendered scan and its truth.
#[derive(Debug, Clone)]
pub struct Rendered {
    pub grey: Array3<u16>,
    /// Truth labels: sphere k is label k + 1; a voxel inside several spheres goes to the one
    /// whose surface is farthest (largest r − distance).
    pub truth: Array3<u32>,
}

fn gauss_kernel(sigma: f64) -> Vec<f32> {
    if sigma <= 0.0 {
        return vec![1.0];
    }
    let r = (3.0 * sigma).ceil() as isize;
    let w: Vec<f64> = (-r..=r).map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp()).collect();
    let s: f64 = w.iter().sum();
    w.iter().map(|v| (v / s) as f32).collect()
}

fn blur_axis(a: &mut [f32], dims: Dims, axis: usize, k: &[f32]) {
    let r = (k.len() / 2) as isize;
    let (n, stride) = match axis {
        0 => (dims.nz, dims.plane()),
        1 => (dims.ny, dims.nx),
        _ => (dims.nx, 1),
    };
    let mut line = vec![0f32; n];
    let mut out = vec![0f32; n];
    for start in 0..dims.len() {
        let (z, y, x) = dims.zyx(start);
        let first = match axis {
            0 => z == 0,
            1 => y == 0,
            _ => x == 0,
        };
        if !first {
            continue;
        }
        for i in 0..n {
            line[i] = a[start + i * stride];
        }
        for i in 0..n {
            let mut s = 0f32;
            for (j, w) in k.iter().enumerate() {
                let q = (i as isize + j as isize - r).clamp(0, n as isize - 1) as usize;
                s += w * line[q];
            }
            out[i] = s;
        }
        for i in 0..n {
            a[start + i * stride] = out[i];
        }
    }
}

/// Render `scene`.
pub fn render(scene: &Scene) -> Rendered {
    let d = scene.dims;
    let mut occ = vec![0f32; d.len()]; // sand fraction
    let mut best = vec![f64::NEG_INFINITY; d.len()];
    let mut truth = vec![0u32; d.len()];
    for (k, s) in scene.spheres.iter().enumerate() {
        let lo = |c: f64| ((c - s.radius - 2.0).floor().max(0.0)) as usize;
        let hi = |c: f64, n: usize| (((c + s.radius + 2.0).ceil()) as usize).min(n.saturating_sub(1));
        let [cz, cy, cx] = s.centre_zyx;
        for z in lo(cz)..=hi(cz, d.nz) {
            for y in lo(cy)..=hi(cy, d.ny) {
                for x in lo(cx)..=hi(cx, d.nx) {
                    let dist = ((z as f64 - cz).powi(2) + (y as f64 - cy).powi(2) + (x as f64 - cx).powi(2)).sqrt();
                    let depth = s.radius - dist;
                    let i = d.idx(z, y, x);
                    occ[i] = occ[i].max((depth + 0.5).clamp(0.0, 1.0) as f32);
                    if depth > 0.0 && depth > best[i] {
                        best[i] = depth;
                        truth[i] = k as u32 + 1;
                    }
                }
            }
        }
    }
    let mut g: Vec<f32> = occ.iter().map(|&o| AIR + o * (SAND - AIR)).collect();
    if let Some((ri, ro)) = scene.mold {
        let (cy, cx) = ((d.ny as f64 - 1.0) / 2.0, (d.nx as f64 - 1.0) / 2.0);
        for z in 0..d.nz {
            for y in 0..d.ny {
                for x in 0..d.nx {
                    let r = ((y as f64 - cy).powi(2) + (x as f64 - cx).powi(2)).sqrt();
                    let f = ((r - ri + 0.5).clamp(0.0, 1.0) * (ro - r + 0.5).clamp(0.0, 1.0)) as f32;
                    let i = d.idx(z, y, x);
                    g[i] += f * (1.0 - occ[i]) * (MOLD - AIR);
                }
            }
        }
    }
    let k = gauss_kernel(scene.blur_sigma);
    for axis in 0..3 {
        blur_axis(&mut g, d, axis, &k);
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(scene.seed);
    let sd = if scene.snr.is_finite() && scene.snr > 0.0 { (SAND - AIR) as f64 / scene.snr } else { 0.0 };
    let grey: Vec<u16> = g
        .iter()
        .map(|&v| {
            let n = if sd > 0.0 {
                let u1: f64 = rng.gen_range(1e-12..1.0);
                let u2: f64 = rng.gen();
                sd * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
            } else {
                0.0
            };
            (v as f64 + n).round().clamp(0.0, 65535.0) as u16
        })
        .collect();
    Rendered { grey: to_array(d, grey), truth: to_array(d, truth) }
}

/// Two equal spheres of radius `r` along x whose overlap is a disc of radius
/// `neck_ratio · r` (centre distance 2r√(1 − ρ²)), centred in a volume with a 4-voxel margin.
pub fn two_grains(r: f64, neck_ratio: f64, snr: f64, seed: u64) -> Scene {
    let half = r * (1.0 - neck_ratio * neck_ratio).sqrt();
    let nx = (2.0 * (half + r) + 9.0).ceil() as usize;
    let n = (2.0 * r + 9.0).ceil() as usize;
    let c = (n as f64 - 1.0) / 2.0;
    let cx = (nx as f64 - 1.0) / 2.0;
    Scene {
        dims: Dims::new(n, n, nx),
        spheres: vec![
            Sphere { centre_zyx: [c, c, cx - half], radius: r },
            Sphere { centre_zyx: [c, c, cx + half], radius: r },
        ],
        mold: None,
        blur_sigma: 1.0,
        snr,
        seed,
    }
}

/// A loose random pack of `count` spheres with radii in [r_min, r_max] in an n³ volume,
/// placed by random sequential addition with overlaps limited so that contacts have necks of
/// at most ~0.5 r (centre distance ≥ 0.87 (r1 + r2)).
pub fn pack(n: usize, count: usize, r_min: f64, r_max: f64, snr: f64, seed: u64) -> Scene {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
    let mut spheres: Vec<Sphere> = Vec::new();
    let mut tries = 0;
    while spheres.len() < count && tries < 200_000 {
        tries += 1;
        let r = rng.gen_range(r_min..=r_max);
        let m = r * 0.6;
        let c = [0, 1, 2].map(|_| rng.gen_range(m..(n as f64 - 1.0 - m)));
        let ok = spheres.iter().all(|s| {
            let dd = ((s.centre_zyx[0] - c[0]).powi(2)
                + (s.centre_zyx[1] - c[1]).powi(2)
                + (s.centre_zyx[2] - c[2]).powi(2))
            .sqrt();
            dd >= 0.87 * (s.radius + r)
        });
        if ok {
            spheres.push(Sphere { centre_zyx: c, radius: r });
        }
    }
    Scene { dims: Dims::new(n, n, n), spheres, mold: None, blur_sigma: 1.0, snr, seed }
}

/// Three grains stacked along z inside a thick-walled cylindrical acrylic mold (the paper's
/// sand column; wall 0.4 × bore radius, as in bbm-phantom's column3).
pub fn column3(n: usize, snr: f64, seed: u64) -> Scene {
    let c = (n as f64 - 1.0) / 2.0;
    let r = n as f64 * 0.16;
    let ri = r * 1.25;
    let spheres = vec![
        Sphere { centre_zyx: [c - 1.85 * r, c + 0.1 * r, c - 0.05 * r], radius: r },
        Sphere { centre_zyx: [c, c - 0.1 * r, c + 0.1 * r], radius: r * 0.95 },
        Sphere { centre_zyx: [c + 1.85 * r, c + 0.05 * r, c], radius: r },
    ];
    Scene { dims: Dims::new(n, n, n), spheres, mold: Some((ri, 1.4 * ri)), blur_sigma: 1.0, snr, seed }
}
