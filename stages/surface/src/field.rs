//! The field a grain is contoured on: its indicator on a padded bounding box, smoothed by a
//! separable, truncated, normalised Gaussian.

use ndarray::Array3;

/// Normalised Gaussian taps for standard deviation `sigma_vox` (voxels), truncated at
/// `ceil(3 sigma)`. `sigma_vox <= 0` gives the identity kernel.
pub fn gaussian_kernel(sigma_vox: f64) -> Vec<f32> {
    if sigma_vox <= 0.0 {
        return vec![1.0];
    }
    let r = (3.0 * sigma_vox).ceil() as i64;
    let w: Vec<f64> = (-r..=r).map(|i| (-(i * i) as f64 / (2.0 * sigma_vox * sigma_vox)).exp()).collect();
    let s: f64 = w.iter().sum();
    w.iter().map(|v| (v / s) as f32).collect()
}

/// Convolve `a` along `axis` with the odd-length kernel `k`, zero outside the array.
fn convolve_axis(a: &Array3<f32>, k: &[f32], axis: usize) -> Array3<f32> {
    let r = (k.len() / 2) as isize;
    let (nz, ny, nx) = a.dim();
    let src = a.as_slice().expect("standard layout");
    let mut out = Array3::<f32>::zeros((nz, ny, nx));
    let dst = out.as_slice_mut().expect("standard layout");
    let dims = [nz, ny, nx];
    let strides = [ny * nx, nx, 1];
    let n = dims[axis] as isize;
    let st = strides[axis];
    // Walk every line along `axis`.
    let mut starts = Vec::with_capacity(nz * ny * nx / dims[axis].max(1));
    for z in 0..if axis == 0 { 1 } else { nz } {
        for y in 0..if axis == 1 { 1 } else { ny } {
            for x in 0..if axis == 2 { 1 } else { nx } {
                starts.push(z * strides[0] + y * strides[1] + x);
            }
        }
    }
    for s0 in starts {
        // Skip all-zero lines (most of a padded box).
        if (0..n).all(|i| src[s0 + i as usize * st] == 0.0) {
            continue;
        }
        for i in 0..n {
            let mut acc = 0.0f32;
            for (j, &w) in k.iter().enumerate() {
                let p = i + j as isize - r;
                if p >= 0 && p < n {
                    acc += w * src[s0 + p as usize * st];
                }
            }
            dst[s0 + i as usize * st] = acc;
        }
    }
    out
}

/// Smooth `a` with the separable kernel `k` along z, y and x.
pub fn smooth(a: Array3<f32>, k: &[f32]) -> Array3<f32> {
    if k.len() <= 1 {
        return a;
    }
    let a = convolve_axis(&a, k, 2);
    let a = convolve_axis(&a, k, 1);
    convolve_axis(&a, k, 0)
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
