//! Exact Euclidean distance transform of a binary mask, separable and linear-time
//! (Felzenszwalb & Huttenlocher 2012, "Distance transforms of sampled functions", Theory of
//! Computing 8; the same lower-envelope-of-parabolas idea as Meijster et al. 2000), with
//! anisotropic voxel sizes.
//!
//! Pass 1 runs along x (contiguous lines) and gives the 1D distance to the nearest air voxel;
//! passes 2 (y) and 3 (z) take the lower envelope of parabolas on strided lines, which are
//! transposed into a per-thread buffer so that every memory access is a contiguous run.

use crate::grid::{to_array, Dims, SharedMut};
use bbm_volume::Spacing;
use ndarray::Array3;
use rayon::prelude::*;

/// Lower envelope of the parabolas w²(q − p)² + f(p): `out[q] = min_p (w2 (q − p)² + f[p])`.
/// Infinite samples carry no parabola. Intersections are computed in f64 so that ties of
/// the integer-valued isotropic case are resolved exactly; samples stay f32.
pub fn lower_envelope(f: &[f32], w2: f64, out: &mut [f32], v: &mut [usize], zb: &mut [f64]) {
    let n = f.len();
    // all-air lines (the majority outside grains) need no envelope
    if f.iter().all(|&x| x == 0.0) {
        out[..n].fill(0.0);
        return;
    }
    let mut k: isize = -1;
    for q in 0..n {
        let fq = f[q];
        if !fq.is_finite() {
            continue;
        }
        let (qf, fq) = (q as f64, fq as f64);
        let mut s = f64::NEG_INFINITY;
        while k >= 0 {
            let p = v[k as usize];
            let pf = p as f64;
            s = ((fq + w2 * qf * qf) - (f[p] as f64 + w2 * pf * pf)) / (2.0 * w2 * (qf - pf));
            if s <= zb[k as usize] {
                k -= 1;
            } else {
                break;
            }
        }
        k += 1;
        v[k as usize] = q;
        zb[k as usize] = if k == 0 { f64::NEG_INFINITY } else { s };
        zb[k as usize + 1] = f64::INFINITY;
    }
    if k < 0 {
        out[..n].fill(f32::INFINITY);
        return;
    }
    let mut j = 0usize;
    for (q, o) in out.iter_mut().enumerate().take(n) {
        while zb[j + 1] < q as f64 {
            j += 1;
        }
        let p = v[j];
        let dq = q as f64 - p as f64;
        *o = (w2 * dq * dq + f[p] as f64) as f32;
    }
}

/// Euclidean distance from every sand voxel (mask != 0) to the nearest air voxel, in units of
/// the smallest voxel edge (so "voxels" for cubic voxels); 0 on air. Voxels outside the
/// volume do not count as air. If the mask has no air at all, every voxel is +inf.
pub fn distance_transform(mask: &[u8], dims: Dims, spacing: Spacing) -> Array3<f32> {
    let s = spacing.zyx();
    let smin = s.iter().cloned().fold(f64::INFINITY, f64::min);
    let w = [s[0] / smin, s[1] / smin, s[2] / smin];
    let (nz, ny, nx) = (dims.nz, dims.ny, dims.nx);
    let mut d = vec![0f32; dims.len()];
    let wx = w[2] as f32;
    // pass 1: along x, squared 1D distance to nearest air voxel
    d.par_chunks_mut(nx).zip(mask.par_chunks(nx)).for_each(|(row, m)| {
        let mut last: Option<usize> = None;
        for x in 0..nx {
            if m[x] == 0 {
                last = Some(x);
                row[x] = 0.0;
            } else {
                row[x] = match last {
                    Some(l) => (x - l) as f32,
                    None => f32::INFINITY,
                };
            }
        }
        let mut next: Option<usize> = None;
        for x in (0..nx).rev() {
            if m[x] == 0 {
                next = Some(x);
            } else if let Some(nxt) = next {
                row[x] = row[x].min((nxt - x) as f32);
            }
            row[x] = (row[x] * wx) * (row[x] * wx);
        }
    });
    // pass 2: along y, per z-plane, through a transposed (x-major) copy of the plane
    let w2y = w[1] * w[1];
    d.par_chunks_mut(ny * nx).for_each_init(
        || (vec![0f32; ny * nx], vec![0f32; ny], vec![0usize; ny], vec![0f64; ny + 1]),
        |(t, out, v, zb), plane| {
            for y in 0..ny {
                for x in 0..nx {
                    t[x * ny + y] = plane[y * nx + x];
                }
            }
            for x in 0..nx {
                lower_envelope(&t[x * ny..(x + 1) * ny], w2y, out, v, zb);
                t[x * ny..(x + 1) * ny].copy_from_slice(out);
            }
            for y in 0..ny {
                for x in 0..nx {
                    plane[y * nx + x] = t[x * ny + y];
                }
            }
        },
    );
    // pass 3: along z, per y, through an x-major copy of the (z, x) slice; then sqrt
    let w2z = w[0] * w[0];
    let ptr = SharedMut(d.as_mut_ptr());
    (0..ny).into_par_iter().for_each_init(
        || (vec![0f32; nz * nx], vec![0f32; nz], vec![0usize; nz], vec![0f64; nz + 1]),
        |(t, out, v, zb), y| {
            let p = ptr;
            // SAFETY: iteration y reads and writes only the voxels (z, y, x) for its own y;
            // distinct iterations touch disjoint indices, and `d` outlives the loop.
            for z in 0..nz {
                let row = unsafe { std::slice::from_raw_parts(p.0.add((z * ny + y) * nx), nx) };
                for x in 0..nx {
                    t[x * nz + z] = row[x];
                }
            }
            for x in 0..nx {
                lower_envelope(&t[x * nz..(x + 1) * nz], w2z, out, v, zb);
                t[x * nz..(x + 1) * nz].copy_from_slice(out);
            }
            for z in 0..nz {
                let row = unsafe { std::slice::from_raw_parts_mut(p.0.add((z * ny + y) * nx), nx) };
                for x in 0..nx {
                    row[x] = t[x * nz + z].sqrt();
                }
            }
        },
    );
    to_array(dims, d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn brute(mask: &[u8], d: Dims, s: [f64; 3]) -> Vec<f32> {
        let smin = s.iter().cloned().fold(f64::INFINITY, f64::min);
        let air: Vec<usize> = (0..d.len()).filter(|&i| mask[i] == 0).collect();
        (0..d.len())
            .map(|i| {
                if mask[i] == 0 {
                    return 0.0;
                }
                let (z, y, x) = d.zyx(i);
                air.iter()
                    .map(|&j| {
                        let (zz, yy, xx) = d.zyx(j);
                        let dz = (z as f64 - zz as f64) * s[0] / smin;
                        let dy = (y as f64 - yy as f64) * s[1] / smin;
                        let dx = (x as f64 - xx as f64) * s[2] / smin;
                        dz * dz + dy * dy + dx * dx
                    })
                    .fold(f64::INFINITY, f64::min)
                    .sqrt() as f32
            })
            .collect()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        #[test]
        fn edt_matches_brute_force(bits in proptest::collection::vec(0u8..4, 5 * 6 * 7), sz in 1.0f64..3.0, sy in 1.0f64..2.0) {
            let d = Dims::new(5, 6, 7);
            let mut mask: Vec<u8> = bits.iter().map(|&b| (b != 0) as u8).collect();
            mask[0] = 0; // at least one air voxel
            let spacing = Spacing { x_um: 1.0, y_um: sy, z_um: sz };
            let got = distance_transform(&mask, d, spacing);
            let want = brute(&mask, d, spacing.zyx());
            for (g, w) in got.iter().zip(&want) {
                prop_assert!((g - w).abs() <= 1e-4 * w.max(1.0), "{} vs {}", g, w);
            }
        }
    }

    #[test]
    fn isotropic_distances_are_exact_roots_of_integers() {
        let d = Dims::new(9, 9, 9);
        let mut mask = vec![1u8; d.len()];
        mask[d.idx(0, 0, 0)] = 0;
        let got = distance_transform(&mask, d, Spacing::isotropic(2.0));
        assert_eq!(got[[8, 8, 8]], (3.0f32 * 64.0).sqrt());
        assert_eq!(got[[0, 3, 4]], 5.0);
    }
}
