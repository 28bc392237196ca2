//! The field a grain is contoured on: its indicator on a padded bounding box, smoothed by a
//! separable, truncated, normalised Gaussian.

use ndarray::Array3;

/// Normalised Gaussian taps for standard deviation `sigma_vox` (voxels), truncated at
/// radius `ceil(2.5 sigma)` (5 taps for the default 0.7: the dropped taps weigh < 1e-4 of
/// the centre). `sigma_vox <= 0` gives the identity kernel.
pub fn gaussian_kernel(sigma_vox: f64) -> Vec<f32> {
    if sigma_vox <= 0.0 {
        return vec![1.0];
    }
    let r = (2.5 * sigma_vox).ceil() as i64;
    let w: Vec<f64> = (-r..=r).map(|i| (-(i * i) as f64 / (2.0 * sigma_vox * sigma_vox)).exp()).collect();
    let s: f64 = w.iter().sum();
    w.iter().map(|v| (v / s) as f32).collect()
}

/// Convolve `a` along `axis` with the odd-length kernel `k`, zero outside the array.
/// Along z and y whole x-rows are combined (contiguous, vectorisable); along x each row is
/// convolved directly. Only the non-zero span of each source row is used.
/// `extent[row]` is an x-range [lo, hi) of each source row outside which it is zero (lo == hi:
/// all zero); a wider range than the true one gives the same bits (it adds `w * 0.0`).
/// `dst` is zeroed where it is written: wholly, or (`dst_extent`) only each row's range,
/// which must hold every range written; the rest is then left as it was (stale), for a
/// caller that reads only inside those ranges.
#[inline(always)]
fn convolve_axis(
    src: &[f32],
    dst: &mut [f32],
    dims: [usize; 3],
    k: &[f32],
    axis: usize,
    extent: &[(usize, usize)],
    dst_extent: Option<&[(usize, usize)]>,
) {
    let r = k.len() / 2;
    let [nz, ny, nx] = dims;
    match dst_extent {
        None => dst.iter_mut().for_each(|v| *v = 0.0),
        Some(e) => {
            for (i, &(lo, hi)) in e.iter().enumerate() {
                dst[i * nx + lo..i * nx + hi].iter_mut().for_each(|v| *v = 0.0);
            }
        }
    }
    let row = |z: usize, y: usize| (z * ny + y) * nx;
    match axis {
        2 => {
            for i in 0..nz * ny {
                let (lo, hi) = extent[i];
                if lo == hi {
                    continue;
                }
                let s = &src[i * nx..(i + 1) * nx];
                let d = &mut dst[i * nx..(i + 1) * nx];
                // d[x] += k[j] s[x + j - r] for the source span, one tap at a time (vectorises).
                for (j, &w) in k.iter().enumerate() {
                    // Source x in [lo, hi) lands on x + r - j, kept inside the row.
                    let (a, b) = ((lo + r).saturating_sub(j), (hi + r).saturating_sub(j).min(nx));
                    if a >= b {
                        continue;
                    }
                    let sa = a + j - r;
                    for (dv, &sv) in d[a..b].iter_mut().zip(&s[sa..sa + (b - a)]) {
                        *dv += w * sv;
                    }
                }
            }
        }
        _ => {
            let n = if axis == 0 { nz } else { ny };
            // Along z, y outermost: consecutive output rows then share four of their five
            // source rows (still in L1); the same sums either way.
            let (outer, inner) = if axis == 0 { (ny, nz) } else { (nz, ny) };
            for o in 0..outer {
                for q in 0..inner {
                    let (z, y) = if axis == 0 { (q, o) } else { (o, q) };
                    let i = if axis == 0 { z } else { y };
                    // Output row (z, y) gathers source rows at offset j - r along `axis`.
                    let d0 = row(z, y);
                    for (j, &w) in k.iter().enumerate() {
                        let p = i as isize + j as isize - r as isize;
                        if p < 0 || p >= n as isize {
                            continue;
                        }
                        let (sz, sy) = if axis == 0 { (p as usize, y) } else { (z, p as usize) };
                        let (lo, hi) = extent[sz * ny + sy];
                        if lo == hi {
                            continue;
                        }
                        let s0 = row(sz, sy);
                        let (s, d) = (&src[s0 + lo..s0 + hi], &mut dst[d0 + lo..d0 + hi]);
                        for (dv, &sv) in d.iter_mut().zip(s) {
                            *dv += w * sv;
                        }
                    }
                }
            }
        }
    }
}

/// Smooth `a` with the separable kernel `k` along z, y and x.
pub fn smooth(a: Array3<f32>, k: &[f32]) -> Array3<f32> {
    let (nz, ny, nx) = a.dim();
    let a = if a.is_standard_layout() { a } else { a.as_standard_layout().into_owned() };
    let mut v = a.into_raw_vec_and_offset().0;
    let mut tmp = Vec::new();
    smooth_in_place(&mut v, &mut tmp, [nz, ny, nx], k);
    Array3::from_shape_vec((nz, ny, nx), v).expect("same shape")
}

/// [`smooth`] on a standard-layout (z, y, x) buffer `a`, result in `a`, with `tmp` as the
/// second buffer (both reused across grains: no fresh pages per grain).
pub fn smooth_in_place(a: &mut Vec<f32>, tmp: &mut Vec<f32>, dims: [usize; 3], k: &[f32]) {
    if k.len() <= 1 {
        return;
    }
    let ext = row_extents(a, dims);
    smooth_in_place_with_extents(a, tmp, dims, k, &ext);
}

/// Non-zero x-range [lo, hi) of each (z, y) row of `a` (lo == hi: all zero).
#[inline(always)]
pub fn row_extents(a: &[f32], dims: [usize; 3]) -> Vec<(usize, usize)> {
    let [nz, ny, nx] = dims;
    (0..nz * ny)
        .map(|i| {
            let s = &a[i * nx..(i + 1) * nx];
            match s.iter().position(|&v| v != 0.0) {
                None => (0, 0),
                Some(lo) => (lo, nx - s.iter().rev().position(|&v| v != 0.0).unwrap_or(0)),
            }
        })
        .collect()
}

/// [`smooth_in_place`] of a non-negative `a` given its [`row_extents`] `ext` (or wider ranges).
/// Only the values of `a` inside those ranges are read: outside them it may hold anything.
#[inline(always)]
pub fn smooth_in_place_with_extents(
    a: &mut Vec<f32>,
    tmp: &mut Vec<f32>,
    dims: [usize; 3],
    k: &[f32],
    ext: &[(usize, usize)],
) {
    if k.len() <= 1 {
        return;
    }
    tmp.resize(a.len(), 0.0);
    let [nz, ny, nx] = dims;
    let r = k.len() / 2;
    // Only the non-zero part of a row contributes, and most of a padded box's rows are
    // partly or wholly empty. The taps are positive and the input non-negative, so after
    // the x pass a row is non-zero at most r further each way, and after the y pass a row's
    // extent is the union of its y-neighbours'.
    let ext_x: Vec<(usize, usize)> =
        ext.iter().map(|&(lo, hi)| if lo == hi { (0, 0) } else { (lo.saturating_sub(r), (hi + r).min(nx)) }).collect();
    let mut ext_xy = vec![(0usize, 0usize); nz * ny];
    for z in 0..nz {
        for y in 0..ny {
            let (mut lo, mut hi) = (usize::MAX, 0);
            for yy in y.saturating_sub(r)..(y + r + 1).min(ny) {
                let (l, h) = ext_x[z * ny + yy];
                if l < h {
                    lo = lo.min(l);
                    hi = hi.max(h);
                }
            }
            if lo < hi {
                ext_xy[z * ny + y] = (lo, hi);
            }
        }
    }
    // The x and y passes write and the next pass reads only inside the rows' ranges, so
    // only those are zeroed; the last pass's result is read anywhere, so it is zeroed whole.
    convolve_axis(a, tmp, dims, k, 2, ext, Some(&ext_x));
    convolve_axis(tmp, a, dims, k, 1, &ext_x, Some(&ext_xy));
    convolve_axis(a, tmp, dims, k, 0, &ext_xy, None);
    std::mem::swap(a, tmp);
}

/// The smoothed field with its sign at every voxel centre forced to the segmentation's:
/// grain voxels at least `iso + margin`, others at most `iso - margin`. The contour then has
/// the topology of the voxel set (no thin feature vanishes, no gap closes) while keeping
/// the sub-voxel positions of the smoothing wherever it agrees with the labels.
pub fn sign_preserving(smooth: &Array3<f32>, inside: &[bool], iso: f32, margin: f32) -> Array3<f32> {
    let mut f = smooth.clone();
    for (v, &ins) in f.iter_mut().zip(inside) {
        *v = if ins { v.max(iso + margin) } else { v.min(iso - margin) };
    }
    f
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn smoothing_matches_a_direct_3d_convolution_and_keeps_mass() {
        let a = Array3::from_shape_fn((7, 8, 9), |(z, y, x)| f32::from(u8::from((x * 7 + y * 3 + z * 5) % 4 == 0)));
        let k = gaussian_kernel(0.8);
        let r = (k.len() / 2) as isize;
        let s = smooth(a.clone(), &k);
        let (nz, ny, nx) = a.dim();
        for z in 0..nz as isize {
            for y in 0..ny as isize {
                for x in 0..nx as isize {
                    let mut acc = 0.0f64;
                    for dz in -r..=r {
                        for dy in -r..=r {
                            for dx in -r..=r {
                                let (pz, py, px) = (z + dz, y + dy, x + dx);
                                if pz < 0
                                    || py < 0
                                    || px < 0
                                    || pz >= nz as isize
                                    || py >= ny as isize
                                    || px >= nx as isize
                                {
                                    continue;
                                }
                                let w = k[(dz + r) as usize] * k[(dy + r) as usize] * k[(dx + r) as usize];
                                acc += (w * a[[pz as usize, py as usize, px as usize]]) as f64;
                            }
                        }
                    }
                    let got = s[[z as usize, y as usize, x as usize]] as f64;
                    assert!((got - acc).abs() < 1e-5, "({z},{y},{x}): {got} vs {acc}");
                }
            }
        }
        assert!((k.iter().sum::<f32>() - 1.0).abs() < 1e-6);
    }
}
