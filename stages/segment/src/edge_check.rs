//! The paper's edge check ("filtered images were subtracted from unfiltered images to
//! verify that filtering did not affect the spatial position of particles' edges"), made a
//! number: how far the mid-grey iso-surface moved between the raw and the filtered image.
//!
//! At a boundary voxel of the filtered image (where it crosses the mid level m between
//! two face neighbours), a first-order expansion gives the iso-surface displacement
//! `s = (r̄ − f̄) / |∇f|` in voxels, where r̄ − f̄ is the raw-minus-filtered difference averaged
//! over the 3×3×3 neighbourhood (to average out the raw noise, which would otherwise
//! dominate) and ∇f the central-difference gradient of the filtered image. We report the
//! mean and the 95th percentile of |s|.

use crate::grid::{Dims, Grey};
use rayon::prelude::*;

/// Mean and 95th percentile of the boundary shift.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdgeCheck {
    pub mid_level: f32,
    pub samples: u64,
    pub mean_shift_vox: f32,
    pub p95_shift_vox: f32,
}

/// Measure the iso-level shift between `raw` and `filtered` at level `mid_level`.
/// Voxels where `skip` is non-zero (e.g. the mold zone of a three-phase scan) are ignored.
pub fn edge_shift<T: Grey>(raw: &[T], filtered: &[f32], dims: Dims, mid_level: f32, skip: Option<&[u8]>) -> EdgeCheck {
    let (nz, ny, nx) = (dims.nz, dims.ny, dims.nx);
    let m = mid_level;
    if nz < 3 || ny < 3 || nx < 3 {
        return EdgeCheck { mid_level: m, samples: 0, mean_shift_vox: 0.0, p95_shift_vox: 0.0 };
    }
    let (sx, sy, sz) = (1usize, nx, nx * ny);
    let mut shifts: Vec<f32> = (1..nz - 1)
        .into_par_iter()
        .flat_map_iter(|z| {
            let mut out = Vec::new();
            for y in 1..ny - 1 {
                for x in 1..nx - 1 {
                    let i = dims.idx(z, y, x);
                    if skip.is_some_and(|s| s[i] != 0) {
                        continue;
                    }
                    let v = filtered[i] - m;
                    let crosses = [sx, sy, sz]
                        .iter()
                        .any(|&s| (filtered[i + s] - m) * v <= 0.0 && filtered[i + s] != filtered[i]);
                    if !crosses {
                        continue;
                    }
                    let gx = 0.5 * (filtered[i + sx] - filtered[i - sx]);
                    let gy = 0.5 * (filtered[i + sy] - filtered[i - sy]);
                    let gz = 0.5 * (filtered[i + sz] - filtered[i - sz]);
                    let g = (gx * gx + gy * gy + gz * gz).sqrt();
                    if g <= f32::EPSILON * m.abs().max(1.0) {
                        continue;
                    }
                    let mut diff = 0f32;
                    for dz in [sz.wrapping_neg(), 0, sz] {
                        for dy in [sy.wrapping_neg(), 0, sy] {
                            for dx in [usize::MAX, 0, 1] {
                                let j = i.wrapping_add(dz).wrapping_add(dy).wrapping_add(dx);
                                diff += raw[j].to_f32() - filtered[j];
                            }
                        }
                    }
                    out.push((diff / 27.0 / g).abs());
                }
            }
            out.into_iter()
        })
        .collect();
    let samples = shifts.len() as u64;
    if shifts.is_empty() {
        return EdgeCheck { mid_level: m, samples: 0, mean_shift_vox: 0.0, p95_shift_vox: 0.0 };
    }
    let mean = (shifts.iter().map(|&s| s as f64).sum::<f64>() / shifts.len() as f64) as f32;
    let k = ((shifts.len() as f64 * 0.95) as usize).min(shifts.len() - 1);
    let (_, p95, _) = shifts.select_nth_unstable_by(k, |a, b| a.total_cmp(b));
    EdgeCheck { mid_level: m, samples, mean_shift_vox: mean, p95_shift_vox: *p95 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_shifted_ramp_reports_its_shift() {
        // filtered: ramp of slope 10 per voxel along x; raw = filtered + 5 → iso-level moves 0.5 voxel
        let d = Dims::new(5, 5, 12);
        let f: Vec<f32> = (0..d.len()).map(|i| 10.0 * (i % 12) as f32).collect();
        let r: Vec<f32> = f.iter().map(|v| v + 5.0).collect();
        let e = edge_shift(&r, &f, d, 55.0, None);
        assert!(e.samples > 0);
        assert!((e.mean_shift_vox - 0.5).abs() < 1e-5, "{e:?}");
        assert!((e.p95_shift_vox - 0.5).abs() < 1e-5);
        let same = edge_shift(&f, &f, d, 55.0, None);
        assert_eq!(same.mean_shift_vox, 0.0);
    }
}
