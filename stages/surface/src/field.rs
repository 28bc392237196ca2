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

/// `d[x] += k[j] s[x + j - r]` for the source span [lo, hi) of one row, one tap at a time
/// (each tap's loop vectorises).
#[inline(always)]
fn x_taps(d: &mut [f32], s: &[f32], k: &[f32], lo: usize, hi: usize) {
    let (r, nx) = (k.len() / 2, d.len());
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

/// `out[m] = k0 b[m] + k1 b[m + 1] + ... + k4 b[m + 4]`, summed in that order: the five-tap
/// x pass of one row with all taps in registers (one store per point instead of one per tap).
#[inline(always)]
fn x_taps5(out: &mut [f32], b: &[f32], k: &[f32; 5]) {
    let n = out.len();
    let (b0, b1, b2, b3, b4) = (&b[..n], &b[1..n + 1], &b[2..n + 2], &b[3..n + 3], &b[4..n + 4]);
    for m in 0..n {
        out[m] = k[0] * b0[m] + k[1] * b1[m] + k[2] * b2[m] + k[3] * b3[m] + k[4] * b4[m];
    }
}

/// The x pass of [`smooth_impl`]: `dst` gets, within each row's range `ext_x[row]` (the
/// source range `ext[row]` widened by the kernel radius), the convolution of the source row
/// over `ext[row]` (zero outside it); the rest of `dst` is left as it was.
///
/// With the default five taps and no clipping at the row's ends (the padded box's usual
/// case), the source span is copied between zeros and all taps are summed in registers:
/// the same terms in the same order as the tap-at-a-time loop, whose skipped terms (sources
/// outside the span) are the `k * 0.0 = +0.0` added here, so the same bits.
#[inline(always)]
fn x_pass(src: &[f32], dst: &mut [f32], dims: [usize; 3], k: &[f32], ext: &[(usize, usize)], ext_x: &[(usize, usize)]) {
    x_pass_buf(src, dst, dims, k, ext, ext_x, &mut Vec::new());
}

/// [`x_pass`] with the zero-padded row copy in `buf` (reused across calls).
#[inline(always)]
fn x_pass_buf(
    src: &[f32],
    dst: &mut [f32],
    dims: [usize; 3],
    k: &[f32],
    ext: &[(usize, usize)],
    ext_x: &[(usize, usize)],
    buf: &mut Vec<f32>,
) {
    let [nz, ny, nx] = dims;
    let r = k.len() / 2;
    let k5: Option<&[f32; 5]> = k.try_into().ok();
    for i in 0..nz * ny {
        let (lo, hi) = ext[i];
        if lo == hi {
            continue;
        }
        let s = &src[i * nx..(i + 1) * nx];
        let d = &mut dst[i * nx..(i + 1) * nx];
        if let Some(k5) = k5.filter(|_| lo >= r && hi + r <= nx) {
            buf.clear();
            buf.resize(2 * r, 0.0);
            buf.extend_from_slice(&s[lo..hi]);
            buf.resize(hi - lo + 4 * r, 0.0);
            x_taps5(&mut d[lo - r..hi + r], buf, k5);
            continue;
        }
        let (dlo, dhi) = ext_x[i];
        d[dlo..dhi].iter_mut().for_each(|v| *v = 0.0);
        x_taps(d, s, k, lo, hi);
    }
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
                x_taps(d, s, k, lo, hi);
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
                    // An output row whose written range is empty gets no tap (all its
                    // source rows are empty).
                    if dst_extent.is_some_and(|e| e[z * ny + y].0 >= e[z * ny + y].1) {
                        continue;
                    }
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
    x_pass(a, tmp, dims, k, ext, &ext_x);
    convolve_axis(tmp, a, dims, k, 1, &ext_x, Some(&ext_xy));
    convolve_axis(a, tmp, dims, k, 0, &ext_xy, None);
    std::mem::swap(a, tmp);
}

/// Work buffers of [`smooth_planes_with_extents`], reused across calls (no allocation per grain).
#[derive(Debug, Default)]
pub struct PlaneScratch {
    planes: Vec<f32>,
    /// Row ranges as spans ([`spans_of`]).
    ext_x: Vec<u32>,
    ext_xy: Vec<u32>,
    /// Per row, the x range the x pass writes (zeros beyond its support) and the one the y
    /// pass writes, so that every source row the next pass reads is valid over its output range.
    write_x: Vec<u32>,
    write_y: Vec<u32>,
    /// Per row, the x range the z pass writes.
    out_range: Vec<u32>,
    /// The x pass's zero-padded copy of one row.
    row_buf: Vec<f32>,
}

/// Row ranges as flat `u32` pairs `(lo, !hi)`, two per row, so that the hull of two ranges is
/// their lane-wise minimum (an empty range is `(u32::MAX, u32::MAX)`, the minimum's identity)
/// and the hulls over a window of rows are a few whole-slice minima that vectorise, instead
/// of a fold over the window per row.
#[inline(always)]
fn spans_of(ranges: impl Iterator<Item = (usize, usize)>, out: &mut Vec<u32>) {
    out.clear();
    for (lo, hi) in ranges {
        if lo < hi {
            out.extend([lo as u32, !(hi as u32)]);
        } else {
            out.extend([u32::MAX, u32::MAX]);
        }
    }
}

/// The range `[lo, hi)` of row `i` of `spans` (`lo >= hi` when empty).
#[inline(always)]
fn range_of(spans: &[u32], i: usize) -> (usize, usize) {
    (spans[2 * i] as usize, !spans[2 * i + 1] as usize)
}

/// `out[i] = min(out[i], src[i + shift])` where both are in bounds, and the same for
/// `i - shift`: the hull with the rows `shift` pairs up and down.
#[inline(always)]
fn hull_shifted(out: &mut [u32], src: &[u32], shift: usize) {
    let n = out.len();
    if shift >= n {
        return;
    }
    for (o, &v) in out[..n - shift].iter_mut().zip(&src[shift..]) {
        *o = (*o).min(v);
    }
    for (o, &v) in out[shift..].iter_mut().zip(&src[..n - shift]) {
        *o = (*o).min(v);
    }
}

/// Per row (z, y), the hull of the spans of rows (z, y - d ..= y + d) in the plane (`along_z`
/// false) or of rows (z - d ..= z + d, y) (`along_z` true).
#[inline(always)]
fn hull_window(src: &[u32], out: &mut Vec<u32>, [nz, ny]: [usize; 2], d: usize, along_z: bool) {
    out.clear();
    out.extend_from_slice(src);
    for s in 1..=d {
        if along_z {
            hull_shifted(out, src, 2 * ny * s);
        } else {
            for z in 0..nz {
                let p = 2 * ny * z..2 * ny * (z + 1);
                hull_shifted(&mut out[p.clone()], &src[p], 2 * s);
            }
        }
    }
}

/// `d[m] = ((((k0 s0[m] + k1 s1[m]) + k2 s2[m]) + k3 s3[m]) + k4 s4[m])`: one output row of
/// the y or z pass from its five source rows in one sweep (one store per point). The
/// tap-at-a-time sum `0 + k0 s0 + ...` in the same order, so the same bits.
#[inline(always)]
fn taps5_rows(d: &mut [f32], s: [&[f32]; 5], k: &[f32; 5]) {
    let n = d.len();
    let (s0, s1, s2, s3, s4) = (&s[0][..n], &s[1][..n], &s[2][..n], &s[3][..n], &s[4][..n]);
    for m in 0..n {
        d[m] = k[0] * s0[m] + k[1] * s1[m] + k[2] * s2[m] + k[3] * s3[m] + k[4] * s4[m];
    }
}

/// Zeros over the write range `[wl, wh)` of row `d` outside the support `[lo, hi)` (which it
/// holds), all of it where the support is empty (`None`); else the support, to be summed.
#[inline(always)]
fn zero_outside(d: &mut [f32], (wl, wh): (usize, usize), (lo, hi): (usize, usize)) -> Option<(usize, usize)> {
    if lo >= hi {
        d[wl..wh].iter_mut().for_each(|v| *v = 0.0);
        return None;
    }
    d[wl..lo].iter_mut().for_each(|v| *v = 0.0);
    d[hi..wh].iter_mut().for_each(|v| *v = 0.0);
    Some((lo, hi))
}

/// A 0/1 indicator value.
#[inline(always)]
fn indicator(inside: bool) -> f32 {
    f32::from(u8::from(inside))
}

/// [`smooth_in_place_with_extents`] of the 0/1 indicator `a` (given as flags: a quarter of
/// the memory an f32 indicator reads, and the grain's crop need not write one), z-plane by
/// z-plane, the result in `out`: each plane's x
/// and y passes go into one plane (`scratch`) and a ring of `k.len()` planes, and each output
/// plane is summed from the ring as soon as its source planes are there. The same terms in
/// the same order as the three whole-box passes (so the same bits), but the box is read once
/// and written once (the passes' buffers stay in cache; no whole-box zeroing).
///
/// Each pass writes its rows over ranges wide enough (zeros beyond the support) that every
/// source row the next pass reads holds valid values over the whole output range: the y and
/// z passes then sum the five taps of a point in one sweep (the default kernel) instead of
/// one read-modify-write sweep per tap. The added terms are `k * 0.0 = +0.0`: the same bits.
///
/// `out` is written, in each row (z, y), only over the hull of the ranges the z pass adds to
/// (those of the rows z - r ..= z + r after the x and y passes); elsewhere it keeps what it
/// held. Every point within one grid step of a point set in `a` lies in those ranges
/// (that is all a sign-preserving contour reads: crossed edges' ends and the corners of
/// ambiguous faces, each next to an inside point), and outside them the whole-box result is 0.
#[inline(always)]
pub fn smooth_planes_with_extents(
    a: &[bool],
    out: &mut Vec<f32>,
    scratch: &mut PlaneScratch,
    dims: [usize; 3],
    k: &[f32],
    ext: &[(usize, usize)],
    chunk_planes: Option<usize>,
) {
    let [nz, ny, nx] = dims;
    let (plane, taps) = (ny * nx, k.len());
    let r = taps / 2;
    if out.len() < a.len() {
        out.resize(a.len(), 0.0);
    }
    if taps <= 1 {
        out.iter_mut().zip(a).for_each(|(o, &v)| *o = indicator(v));
        return;
    }
    let PlaneScratch { planes, ext_x, ext_xy, write_x, write_y, out_range, row_buf } = scratch;
    // Supports: after the x pass (each row widened by r), after the y pass (the hull of the
    // y-neighbours'), after the z pass (`out_range`, the z-neighbours'); and the ranges
    // written: the x pass's must cover the y pass's reads (its rows' neighbours' supports, 2r
    // rows away), the y pass's the z pass's (2r planes). As spans (`spans_of`).
    let rows = [nz, ny];
    spans_of(
        ext.iter().map(|&(lo, hi)| if lo == hi { (0, 0) } else { (lo.saturating_sub(r), (hi + r).min(nx)) }),
        ext_x,
    );
    hull_window(ext_x, ext_xy, rows, r, false);
    hull_window(ext_xy, write_x, rows, r, false);
    hull_window(ext_xy, out_range, rows, r, true);
    hull_window(out_range, write_y, rows, r, true);
    let spans = Spans {
        ext_x: &ext_x[..],
        ext_xy: &ext_xy[..],
        write_x: &write_x[..],
        write_y: &write_y[..],
        out_range: &out_range[..],
    };
    let out = &mut out[..nz * plane];
    match chunk_planes {
        Some(chunk) if chunk < nz => {
            use rayon::prelude::*;
            out.par_chunks_mut(chunk * plane).enumerate().for_each(|(c, o)| {
                let (z0, z1) = (c * chunk, ((c + 1) * chunk).min(nz));
                CHUNK_PLANES.with(|cell| {
                    let mut bufs = cell.take();
                    let (planes, row_buf) = (&mut bufs.0, &mut bufs.1);
                    smooth_z_range_avx2(a, o, [z0, z1], planes, row_buf, &spans, dims, k, ext);
                    cell.set(bufs);
                })
            });
        }
        _ => smooth_z_range(a, out, [0, nz], planes, row_buf, &spans, dims, k, ext),
    }
}

/// The row ranges of [`smooth_planes_with_extents`]'s passes, as spans ([`spans_of`]).
struct Spans<'a> {
    ext_x: &'a [u32],
    ext_xy: &'a [u32],
    write_x: &'a [u32],
    write_y: &'a [u32],
    out_range: &'a [u32],
}

thread_local! {
    /// A thread's plane and row buffers for the chunks of a split smoothing (its own grain's
    /// are in use by that grain).
    static CHUNK_PLANES: std::cell::Cell<(Vec<f32>, Vec<f32>)> = const { std::cell::Cell::new((Vec::new(), Vec::new())) };
}

avx2_where_available!(
    /// [`smooth_z_range`], for a chunk run by another thread.
    fn smooth_z_range_avx2 = smooth_z_range(
        a: &[bool],
        out: &mut [f32],
        zr: [usize; 2],
        planes: &mut Vec<f32>,
        row_buf: &mut Vec<f32>,
        spans: &Spans,
        dims: [usize; 3],
        k: &[f32],
        ext: &[(usize, usize)],
    ) -> ()
);

/// [`smooth_planes_with_extents`]'s passes for the output planes z0..z1 (into `out`, plane
/// z0 first): the x and y passes run from plane z0 - r on, so the ring holds every source
/// plane of each output plane, and each output point is computed as in the whole run.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn smooth_z_range(
    a: &[bool],
    out: &mut [f32],
    [z0, z1]: [usize; 2],
    planes: &mut Vec<f32>,
    row_buf: &mut Vec<f32>,
    spans: &Spans,
    dims: [usize; 3],
    k: &[f32],
    ext: &[(usize, usize)],
) {
    let [nz, ny, nx] = dims;
    let (plane, taps) = (ny * nx, k.len());
    let r = taps / 2;
    let k5: Option<&[f32; 5]> = k.try_into().ok();
    let Spans { ext_x, ext_xy, write_x, write_y, out_range } = *spans;
    // One x-pass plane, then the ring of y-pass planes (plane z in slot z % taps).
    if planes.len() < (taps + 1) * plane {
        planes.resize((taps + 1) * plane, 0.0);
    }
    let (xp, ring) = planes.split_at_mut(plane);
    // The x pass's row copy: 2r zeros (never written), the run, 2r zeros (written per row).
    if row_buf.len() < nx + 4 * r {
        row_buf.resize(nx + 4 * r, 0.0);
    }
    row_buf[..2 * r].iter_mut().for_each(|v| *v = 0.0);
    for z in z0.saturating_sub(r)..z1 + r {
        if z < nz
            && (z * ny..(z + 1) * ny).any(|i| {
                let (lo, hi) = range_of(write_y, i);
                lo < hi
            })
        {
            let src = &a[z * plane..(z + 1) * plane];
            // The x pass, over each row's write range.
            for y in 0..ny {
                let i = z * ny + y;
                let (wl, wh) = range_of(write_x, i);
                if wl >= wh {
                    continue;
                }
                let d = &mut xp[y * nx..(y + 1) * nx];
                let Some((dlo, dhi)) = zero_outside(d, (wl, wh), range_of(ext_x, i)) else {
                    continue;
                };
                let (lo, hi) = ext[i];
                let s = &src[y * nx..(y + 1) * nx];
                if let Some(k5) = k5.filter(|_| lo >= r && hi + r <= nx) {
                    // The span between zeros, all taps in registers (see `x_pass`).
                    let len = hi - lo;
                    let buf = &mut row_buf[..len + 4 * r];
                    buf[2 * r..2 * r + len].iter_mut().zip(&s[lo..hi]).for_each(|(o, &v)| *o = indicator(v));
                    buf[2 * r + len..].iter_mut().for_each(|v| *v = 0.0);
                    x_taps5(&mut d[dlo..dhi], buf, k5);
                } else {
                    d[dlo..dhi].iter_mut().for_each(|v| *v = 0.0);
                    // The row as values over [lo, hi) (only those are read).
                    let buf = &mut row_buf[..nx];
                    buf[lo..hi].iter_mut().zip(&s[lo..hi]).for_each(|(o, &v)| *o = indicator(v));
                    x_taps(d, buf, k, lo, hi);
                    // The copy's leading zeros again, for the next row.
                    row_buf[..2 * r].iter_mut().for_each(|v| *v = 0.0);
                }
            }
            // The y pass into the ring, over each row's write range.
            let slot = &mut ring[(z % taps) * plane..(z % taps + 1) * plane];
            for y in 0..ny {
                let i = z * ny + y;
                let (wl, wh) = range_of(write_y, i);
                if wl >= wh {
                    continue;
                }
                let d = &mut slot[y * nx..(y + 1) * nx];
                let Some((lo, hi)) = zero_outside(d, (wl, wh), range_of(ext_xy, i)) else {
                    continue;
                };
                let row = |yy: usize| &xp[yy * nx + lo..yy * nx + hi];
                match k5 {
                    Some(k5) if y >= r && y + r < ny => {
                        taps5_rows(&mut d[lo..hi], [row(y - 2), row(y - 1), row(y), row(y + 1), row(y + 2)], k5)
                    }
                    _ => {
                        let d = &mut d[lo..hi];
                        d.iter_mut().for_each(|v| *v = 0.0);
                        for (j, &w) in k.iter().enumerate() {
                            if let Some(yy) = (y + j).checked_sub(r).filter(|&yy| yy < ny) {
                                for (dv, &sv) in d.iter_mut().zip(row(yy)) {
                                    *dv += w * sv;
                                }
                            }
                        }
                    }
                }
            }
        }
        // Output plane zo = z - r: its source planes zo - r ..= zo + r = z are all in the ring.
        let Some(zo) = z.checked_sub(r).filter(|&zo| zo >= z0) else {
            continue;
        };
        for y in 0..ny {
            let (lo, hi) = range_of(out_range, zo * ny + y);
            if lo >= hi {
                continue;
            }
            let d0 = (zo - z0) * plane + y * nx;
            let d = &mut out[d0 + lo..d0 + hi];
            let row = |p: usize| &ring[(p % taps) * plane + y * nx + lo..(p % taps) * plane + y * nx + hi];
            match k5 {
                Some(k5) if zo >= r && zo + r < nz => {
                    taps5_rows(d, [row(zo - 2), row(zo - 1), row(zo), row(zo + 1), row(zo + 2)], k5)
                }
                _ => {
                    d.iter_mut().for_each(|v| *v = 0.0);
                    for (j, &w) in k.iter().enumerate() {
                        if let Some(p) = (zo + j).checked_sub(r).filter(|&p| p < nz) {
                            for (dv, &sv) in d.iter_mut().zip(row(p)) {
                                *dv += w * sv;
                            }
                        }
                    }
                }
            }
        }
    }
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

    /// Whether the point (z, y, x) or one of its six face neighbours in the box is non-zero in
    /// `a`: the points a sign-preserving contour may read the smoothed field at.
    fn next_to_grain(a: &[f32], dims: [usize; 3], [z, y, x]: [usize; 3]) -> bool {
        [[0isize, 0, 0], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]].iter().any(|d| {
            let p = [z as isize + d[0], y as isize + d[1], x as isize + d[2]];
            (0..3).all(|q| (0..dims[q] as isize).contains(&p[q]))
                && a[(p[0] as usize * dims[1] + p[1] as usize) * dims[2] + p[2] as usize] != 0.0
        })
    }

    /// A small deterministic generator for the random test boxes.
    fn lcg(seed: u64) -> impl FnMut() -> usize {
        let mut state = seed;
        move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 33) as usize
        }
    }

    #[test]
    fn span_window_hulls_match_a_fold_over_the_window() {
        // Random row ranges (a third empty) on boxes from one row to many: the spans' window
        // hulls along y and z give each row the hull of the non-empty ranges of its window
        // rows in the box (empty when they are all empty), as a fold over the window would.
        let mut rnd = lcg(5);
        for case in 0..40 {
            let (nz, ny) = (1 + rnd() % 9, 1 + rnd() % 9);
            let d = case % 5;
            let ranges: Vec<(usize, usize)> = (0..nz * ny)
                .map(|_| if rnd().is_multiple_of(3) { (0, 0) } else { (rnd() % 30, 31 + rnd() % 30) })
                .collect();
            let mut spans = Vec::new();
            spans_of(ranges.iter().copied(), &mut spans);
            for along_z in [false, true] {
                let mut got = Vec::new();
                hull_window(&spans, &mut got, [nz, ny], d, along_z);
                for z in 0..nz {
                    for y in 0..ny {
                        let (mut lo, mut hi) = (usize::MAX, 0);
                        for zz in z.saturating_sub(d)..(z + d + 1).min(nz) {
                            for yy in y.saturating_sub(d)..(y + d + 1).min(ny) {
                                if (along_z && yy != y) || (!along_z && zz != z) {
                                    continue;
                                }
                                let (l, h) = ranges[zz * ny + yy];
                                if l < h {
                                    lo = lo.min(l);
                                    hi = hi.max(h);
                                }
                            }
                        }
                        let (gl, gh) = range_of(&got, z * ny + y);
                        if lo < hi {
                            assert_eq!((gl, gh), (lo, hi), "case {case} along_z {along_z} ({z},{y})");
                        } else {
                            assert!(gl >= gh, "case {case} along_z {along_z} ({z},{y}): not empty");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn five_tap_x_pass_in_registers_gives_the_tap_at_a_time_bits() {
        // Rows of a padded box: binary spans away from the ends (the register path), spans
        // touching the ends (the clipped tap-at-a-time path) and empty rows; stale values
        // outside each span and in `dst` must not leak in.
        let k = gaussian_kernel(0.7);
        assert_eq!(k.len(), 5);
        let dims = [3, 4, 23];
        let nx = dims[2];
        let mut rnd = lcg(99);
        let spans =
            [(2, 21), (5, 9), (0, 7), (18, 23), (3, 4), (0, 0), (7, 20), (2, 3), (10, 21), (0, 23), (4, 15), (6, 6)];
        let mut src = vec![7.5f32; 12 * nx];
        let mut want = vec![0.0f32; 12 * nx];
        for (i, &(lo, hi)) in spans.iter().enumerate() {
            for x in lo..hi {
                src[i * nx + x] = f32::from(u8::from(!rnd().is_multiple_of(3)));
            }
            if lo < hi {
                let (s, d) = (&src[i * nx..(i + 1) * nx], &mut want[i * nx..(i + 1) * nx]);
                x_taps(d, s, &k, lo, hi);
            }
        }
        let ext_x: Vec<(usize, usize)> = spans
            .iter()
            .map(|&(lo, hi)| if lo == hi { (0, 0) } else { (lo.saturating_sub(2), (hi + 2).min(nx)) })
            .collect();
        let mut got = vec![-3.0f32; 12 * nx];
        x_pass(&src, &mut got, dims, &k, &spans, &ext_x);
        for (i, &(lo, hi)) in ext_x.iter().enumerate() {
            for x in lo..hi {
                let j = i * nx + x;
                assert_eq!(got[j].to_bits(), want[j].to_bits(), "row {i} x {x}");
            }
            assert!(lo == hi || want[i * nx + lo..i * nx + hi].iter().any(|&v| v > 0.0));
        }
    }

    #[test]
    fn plane_by_plane_smoothing_gives_the_whole_box_passes_bits_where_a_contour_reads() {
        // Random sparse 0/1 boxes (thin features, empty rows and planes, points at the box
        // faces), the default kernel and two others: the plane-by-plane result equals the
        // three whole-box passes bit for bit at every point within one step of a non-zero
        // input point, and the whole-box result is 0 wherever the planes left `out` alone.
        let mut rnd = lcg(7);
        for (case, sigma) in [0.7, 0.7, 1.2, 0.4, 0.7, 0.0].into_iter().enumerate() {
            let k = gaussian_kernel(sigma);
            let dims = [5 + rnd() % 9, 4 + rnd() % 9, 3 + rnd() % 14];
            let [nz, ny, nx] = dims;
            let n = nz * ny * nx;
            let fill = 2 + rnd() % 5;
            let a: Vec<f32> = (0..n).map(|_| f32::from(u8::from(rnd() % 10 < fill && case != 4))).collect();
            let ext = row_extents(&a, dims);
            let mut dense = a.clone();
            let mut tmp = Vec::new();
            smooth_in_place_with_extents(&mut dense, &mut tmp, dims, &k, &ext);
            let stale = -7.25f32;
            let (mut out, mut scratch) = (vec![stale; n], PlaneScratch::default());
            scratch.planes = vec![stale; 3];
            let flags: Vec<bool> = a.iter().map(|&v| v != 0.0).collect();
            smooth_planes_with_extents(&flags, &mut out, &mut scratch, dims, &k, &ext, None);
            let at = |z: usize, y: usize, x: usize| (z * ny + y) * nx + x;
            for z in 0..nz {
                for y in 0..ny {
                    for x in 0..nx {
                        let i = at(z, y, x);
                        let near = next_to_grain(&a, dims, [z, y, x]);
                        if near {
                            assert_eq!(out[i].to_bits(), dense[i].to_bits(), "case {case} ({z},{y},{x})");
                        }
                        if out[i].to_bits() == stale.to_bits() {
                            assert_eq!(dense[i], 0.0, "case {case} ({z},{y},{x})");
                        } else {
                            assert_eq!(out[i].to_bits(), dense[i].to_bits(), "case {case} ({z},{y},{x})");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn fused_and_split_tap_passes_read_no_value_outside_the_rows_ranges() {
        // The crop leaves the flags stale outside each row's range and the ring planes hold
        // the last grain's values: here `true` (a stale grain voxel) everywhere the x pass
        // must not read and NaN in the ring (a read of either would reach the result).
        // Padded and unpadded boxes, sparse and compact grains, every kernel size: the
        // plane-by-plane result equals the whole-box passes bit for bit wherever it writes,
        // and writes every point next to a grain voxel.
        let mut rnd = lcg(11);
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        for case in 0..60 {
            let sigma = [0.7, 0.7, 0.7, 1.2, 0.4, 1.6][case % 6];
            let k = gaussian_kernel(sigma);
            let pad = if case % 2 == 0 { k.len() / 2 + 1 } else { 0 };
            let core = [2 + rnd() % 12, 2 + rnd() % 12, 2 + rnd() % 20];
            let dims = core.map(|c| c + 2 * pad);
            let [nz, ny, nx] = dims;
            let at = |z: usize, y: usize, x: usize| (z * ny + y) * nx + x;
            let inside = |p: usize, n: usize| p >= pad && p < n - pad;
            // A ball (compact) or random voxels (sparse) inside the core.
            let c = core.map(|c| c as f64 / 2.0 - 0.5);
            let rad = (rnd() % 7) as f64;
            let fill = rnd() % 10;
            let mut clean = vec![0.0f32; nz * ny * nx];
            for z in 0..nz {
                for y in 0..ny {
                    for x in 0..nx {
                        if !(inside(z, nz) && inside(y, ny) && inside(x, nx)) {
                            continue;
                        }
                        let d = [z - pad, y - pad, x - pad]
                            .iter()
                            .zip(c)
                            .map(|(&p, c)| (p as f64 - c).powi(2))
                            .sum::<f64>();
                        let on = if case % 3 == 0 { rnd() % 10 < fill } else { d <= rad * rad };
                        clean[at(z, y, x)] = f32::from(u8::from(on));
                    }
                }
            }
            let ext = row_extents(&clean, dims);
            let mut a: Vec<bool> = clean.iter().map(|&v| v != 0.0).collect();
            for (i, &(lo, hi)) in ext.iter().enumerate() {
                for x in 0..nx {
                    if x < lo || x >= hi {
                        a[i * nx + x] = true;
                    }
                }
            }
            let mut dense = clean.clone();
            smooth_in_place_with_extents(&mut dense, &mut Vec::new(), dims, &k, &ext);
            let stale = -7.25f32;
            let (mut out, mut scratch) = (vec![stale; nz * ny * nx], PlaneScratch::default());
            scratch.planes = vec![f32::NAN; (k.len() + 1) * ny * nx];
            smooth_planes_with_extents(&a, &mut out, &mut scratch, dims, &k, &ext, None);
            for z in 0..nz {
                for y in 0..ny {
                    for x in 0..nx {
                        let i = at(z, y, x);
                        let near = next_to_grain(&clean, dims, [z, y, x]);
                        if out[i].to_bits() == stale.to_bits() {
                            assert!(!near && dense[i] == 0.0, "case {case} ({z},{y},{x}) not written");
                        } else {
                            assert_eq!(out[i].to_bits(), dense[i].to_bits(), "case {case} ({z},{y},{x})");
                        }
                    }
                }
            }
            // Split into chunks of planes run by two threads (their buffers hold earlier
            // cases' planes): the same bits, written at the same points.
            for chunk in [1, 2, 3, nz / 2 + 1, nz - 1] {
                if chunk == 0 || chunk >= nz {
                    continue;
                }
                let mut split = vec![stale; nz * ny * nx];
                pool.install(|| {
                    smooth_planes_with_extents(
                        &a,
                        &mut split,
                        &mut PlaneScratch::default(),
                        dims,
                        &k,
                        &ext,
                        Some(chunk),
                    )
                });
                let same = split.iter().zip(&out).all(|(s, o)| s.to_bits() == o.to_bits());
                assert!(same, "case {case}: chunks of {chunk} planes");
            }
        }
    }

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
