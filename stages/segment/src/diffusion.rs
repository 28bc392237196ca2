//! Edge-preserving anisotropic diffusion (Perona & Malik 1990, "Scale-space and edge
//! detection using anisotropic diffusion", IEEE PAMI 12(7)), explicit 3D scheme on the
//! 6 face neighbours with zero-flux (Neumann) borders:
//!
//! u ← u + dt · Σ_n g(∇_n u) ∇_n u,  with g(d) = 1 / (1 + (d/K)²)  (their second conductance).
//!
//! Differences much larger than K (material edges) diffuse little; noise (differences of the
//! order of the noise σ) is smoothed. The default K is derived from a robust noise estimate
//! ([`estimate_noise_sigma`]), so a typical scan needs no tuning.

use crate::error::{invalid, Result, SegmentError};
use crate::grid::{contiguous, to_array, Dims, Grey};
use ndarray::{Array3, ArrayView3};
use rayon::prelude::*;

/// Largest time step accepted: the stable bound used for the explicit 3D 6-neighbour scheme.
pub const MAX_DT: f32 = 1.0 / 16.0;
/// Default conductance as a multiple of the estimated noise σ.
pub const DEFAULT_K_PER_SIGMA: f32 = 2.0;

/// Parameters of [`anisotropic_diffusion`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiffusionParams {
    /// Number of explicit steps (0 = no filtering).
    pub iterations: u32,
    /// Conductance K in grey values; `None` = [`DEFAULT_K_PER_SIGMA`] × estimated noise σ.
    pub conductance: Option<f32>,
    /// Time step, 0 < dt ≤ [`MAX_DT`].
    pub dt: f32,
}

impl Default for DiffusionParams {
    fn default() -> Self {
        DiffusionParams { iterations: 10, conductance: None, dt: MAX_DT }
    }
}

/// What the filter actually used.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiffusionReport {
    pub iterations: u32,
    pub conductance: f32,
    pub dt: f32,
    /// Robust noise σ of the input (grey values).
    pub noise_sigma: f32,
}

/// Robust noise σ from the median absolute forward difference along x (Donoho-style MAD):
/// for white noise a difference has σ√2, and the median ignores the few edge voxels.
/// `σ = 1.4826 · median|Δx u| / √2`. Falls back to the mean absolute difference
/// (`1.2533 · mean|Δ| / √2`) when more than half the differences are exactly zero
/// (quantised or padded images). Samples at most ~2 M differences, on a fixed stride.
pub fn estimate_noise_sigma(data: &[f32], dims: Dims) -> f32 {
    if dims.nx < 2 {
        return 0.0;
    }
    let lines = dims.nz * dims.ny;
    let per_line = dims.nx - 1;
    let stride = ((lines * per_line) / 2_000_000).max(1);
    let mut d: Vec<f32> = (0..lines)
        .step_by(stride)
        .flat_map(|l| {
            let row = &data[l * dims.nx..(l + 1) * dims.nx];
            row.windows(2).map(|w| (w[1] - w[0]).abs())
        })
        .collect();
    if d.is_empty() {
        return 0.0;
    }
    let mid = d.len() / 2;
    let (_, m, _) = d.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
    let med = *m;
    if med > 0.0 {
        1.4826 * med / std::f32::consts::SQRT_2
    } else {
        let mean = d.iter().map(|&v| v as f64).sum::<f64>() / d.len() as f64;
        (1.2533 * mean / std::f64::consts::SQRT_2) as f32
    }
}

#[inline(always)]
fn flux(d: f32, inv_k2: f32) -> f32 {
    d / (1.0 + d * d * inv_k2)
}

/// One explicit step for output plane z, reading `src` (whole volume). The flux function is
/// odd, so each face flux is evaluated once and used with both signs: per voxel one x face,
/// one y face (carried from the previous row) and the two z faces — 4 evaluations, not 6.
/// `scratch` holds 3 rows (x faces, y faces below and above).
fn step_plane(src: &[f32], dst: &mut [f32], scratch: &mut [f32], z: usize, dims: Dims, inv_k2: f32, dt: f32) {
    let (ny, nx) = (dims.ny, dims.nx);
    let row = |zz: usize, yy: usize| &src[(zz * ny + yy) * nx..(zz * ny + yy + 1) * nx];
    let (fx, rest) = scratch.split_at_mut(nx);
    let (fy_lo, fy_hi) = rest.split_at_mut(nx);
    fy_lo.fill(0.0); // no face below row 0
    for y in 0..ny {
        let c = row(z, y);
        // x faces: fx[i] = flux(c[i + 1] − c[i]); fx[nx − 1] = 0 (border)
        for i in 0..nx - 1 {
            fx[i] = flux(c[i + 1] - c[i], inv_k2);
        }
        fx[nx - 1] = 0.0;
        // y faces above this row
        if y + 1 < ny {
            let n = row(z, y + 1);
            for i in 0..nx {
                fy_hi[i] = flux(n[i] - c[i], inv_k2);
            }
        } else {
            fy_hi.fill(0.0);
        }
        let out = &mut dst[y * nx..(y + 1) * nx];
        let zl = if z > 0 { Some(row(z - 1, y)) } else { None };
        let zh = if z + 1 < dims.nz { Some(row(z + 1, y)) } else { None };
        // x: + fx[i] − fx[i − 1]
        out[0] = fx[0];
        for i in 1..nx {
            out[i] = fx[i] - fx[i - 1];
        }
        for i in 0..nx {
            out[i] += fy_hi[i] - fy_lo[i];
        }
        if let Some(zl) = zl {
            for i in 0..nx {
                out[i] += flux(zl[i] - c[i], inv_k2);
            }
        }
        if let Some(zh) = zh {
            for i in 0..nx {
                out[i] += flux(zh[i] - c[i], inv_k2);
            }
        }
        for i in 0..nx {
            out[i] = c[i] + dt * out[i];
        }
        fy_lo.copy_from_slice(fy_hi);
    }
}

/// Convert any grey volume to a flat f32 buffer, refusing NaN/inf.
pub fn to_f32_checked<T: Grey>(input: &ArrayView3<T>) -> Result<Vec<f32>> {
    let src = contiguous(input);
    let v: Vec<f32> = src.par_iter().with_min_len(1 << 16).map(|&x| x.to_f32()).collect();
    if let Some(i) = v.par_iter().position_first(|x| !x.is_finite()) {
        return Err(SegmentError::NonFinite { index: i, value: v[i] });
    }
    Ok(v)
}

/// Perona–Malik diffusion of `input` (any grey type) into an f32 volume.
///
/// Parallel over z-planes (rayon), double-buffered: two f32 buffers (and 3 rows of face fluxes per plane) are
/// allocated once, no allocation per iteration. The result is bit-identical for any thread count (each
/// voxel's update reads only the previous buffer).
pub fn anisotropic_diffusion<T: Grey>(
    input: ArrayView3<T>,
    params: &DiffusionParams,
) -> Result<(Array3<f32>, DiffusionReport)> {
    let dims = Dims::of(&input);
    if dims.is_empty() {
        return Err(SegmentError::EmptyVolume(dims.shape()));
    }
    if !(params.dt > 0.0 && params.dt <= MAX_DT) {
        return Err(invalid("dt", params.dt, format!("the explicit 3D scheme is stable only for 0 < dt <= {MAX_DT}")));
    }
    let mut a = to_f32_checked(&input)?;
    let sigma = estimate_noise_sigma(&a, dims);
    let k = match params.conductance {
        Some(k) if k.is_finite() && k > 0.0 => k,
        Some(k) => return Err(invalid("conductance", k, "must be a positive grey-value difference")),
        None => (DEFAULT_K_PER_SIGMA * sigma).max(f32::MIN_POSITIVE.sqrt()),
    };
    let report = DiffusionReport { iterations: params.iterations, conductance: k, dt: params.dt, noise_sigma: sigma };
    if params.iterations == 0 {
        return Ok((to_array(dims, a), report));
    }
    let inv_k2 = 1.0 / (k * k);
    let mut b = vec![0f32; a.len()];
    let mut scratch = vec![0f32; 3 * dims.nx * dims.nz];
    for _ in 0..params.iterations {
        {
            let src = &a;
            b.par_chunks_mut(dims.plane())
                .zip(scratch.par_chunks_mut(3 * dims.nx))
                .enumerate()
                .for_each(|(z, (dst, scr))| step_plane(src, dst, scr, z, dims, inv_k2, params.dt));
        }
        std::mem::swap(&mut a, &mut b);
    }
    drop(b);
    Ok((to_array(dims, a), report))
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::Array3;

    #[test]
    fn constant_image_stays_constant() {
        let a = Array3::<f32>::from_elem((5, 6, 7), 3.5);
        let (f, _) =
            anisotropic_diffusion(a.view(), &DiffusionParams { iterations: 4, conductance: Some(1.0), dt: MAX_DT })
                .unwrap();
        assert!(f.iter().all(|&v| (v - 3.5).abs() < 1e-6));
    }

    #[test]
    fn mean_is_conserved_with_zero_flux_borders() {
        let a = Array3::from_shape_fn((8, 9, 10), |(z, y, x)| ((z * 7 + y * 3 + x * 11) % 13) as f32);
        let m0: f64 = a.iter().map(|&v| v as f64).sum();
        let (f, _) =
            anisotropic_diffusion(a.view(), &DiffusionParams { iterations: 6, conductance: Some(5.0), dt: MAX_DT })
                .unwrap();
        let m1: f64 = f.iter().map(|&v| v as f64).sum();
        assert!((m0 - m1).abs() / m0 < 1e-5, "{m0} vs {m1}");
        // and it smooths: variance drops
        let var = |it: &Array3<f32>| {
            let m = it.mean().unwrap();
            it.iter().map(|v| (v - m) * (v - m)).sum::<f32>()
        };
        assert!(var(&f) < var(&a));
    }

    /// The face-sharing kernel equals the textbook 6-flux update.
    #[test]
    fn face_shared_step_matches_naive_six_flux_update() {
        let d = Dims::new(5, 6, 7);
        let a = Array3::from_shape_fn((5, 6, 7), |(z, y, x)| ((z * 31 + y * 17 + x * 7) % 11) as f32 * 3.0);
        let (k, dt) = (4.0f32, MAX_DT);
        let (f, _) =
            anisotropic_diffusion(a.view(), &DiffusionParams { iterations: 1, conductance: Some(k), dt }).unwrap();
        let src = a.as_slice().unwrap();
        for z in 0..d.nz {
            for y in 0..d.ny {
                for x in 0..d.nx {
                    let v = src[d.idx(z, y, x)];
                    let mut s = 0.0;
                    for (dz, dy, dx) in [(-1, 0, 0), (1, 0, 0), (0, -1, 0), (0, 1, 0), (0, 0, -1), (0, 0, 1)] {
                        let (zz, yy, xx) = (z as i64 + dz, y as i64 + dy, x as i64 + dx);
                        if zz < 0 || yy < 0 || xx < 0 || zz >= 5 || yy >= 6 || xx >= 7 {
                            continue;
                        }
                        s += flux(src[d.idx(zz as usize, yy as usize, xx as usize)] - v, 1.0 / (k * k));
                    }
                    let want = v + dt * s;
                    assert!((f[[z, y, x]] - want).abs() < 1e-4, "({z},{y},{x}): {} vs {want}", f[[z, y, x]]);
                }
            }
        }
    }

    #[test]
    fn rejects_unstable_dt_and_bad_conductance() {
        let a = Array3::<u8>::zeros((3, 3, 3));
        let p = DiffusionParams { iterations: 1, conductance: None, dt: 0.2 };
        assert!(matches!(anisotropic_diffusion(a.view(), &p), Err(SegmentError::InvalidParameter { .. })));
        let p = DiffusionParams { iterations: 1, conductance: Some(-1.0), dt: 0.05 };
        assert!(matches!(anisotropic_diffusion(a.view(), &p), Err(SegmentError::InvalidParameter { .. })));
    }

    #[test]
    fn rejects_nan() {
        let mut a = Array3::<f32>::zeros((3, 3, 3));
        a[[1, 2, 0]] = f32::NAN;
        let r = anisotropic_diffusion(a.view(), &DiffusionParams::default());
        assert!(matches!(r, Err(SegmentError::NonFinite { index: 15, .. })));
    }

    #[test]
    fn noise_estimate_recovers_sigma_of_white_noise() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let dims = Dims::new(16, 32, 64);
        let sigma = 3.0f32;
        let data: Vec<f32> = (0..dims.len())
            .map(|_| {
                // Box-Muller
                let (u1, u2): (f32, f32) = (rng.gen_range(1e-7..1.0), rng.gen());
                100.0 + sigma * (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
            })
            .collect();
        let est = estimate_noise_sigma(&data, dims);
        assert!((est - sigma).abs() / sigma < 0.05, "estimated {est}");
    }
}
