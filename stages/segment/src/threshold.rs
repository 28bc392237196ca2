//! Binarisation: Otsu's method (Otsu 1979, "A threshold selection method from gray-level
//! histograms", IEEE SMC 9(1)) on a 256-bin histogram, its three-class extension
//! (Liao, Chen & Chung 2001, "A fast algorithm for multilevel thresholding") for scans with
//! a third phase such as the acrylic mold of a sand column, or a user range LO:HI as in
//! Avizo's interactive thresholding. Sand = 1, air (and mold) = 0.

use crate::error::{invalid, Result, SegmentError};
use rayon::prelude::*;

/// Bins of the histogram the automatic thresholds are computed on (as scikit-image).
pub const BINS: usize = 256;

/// How to choose the sand grey range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ThresholdMode {
    /// Count the phases from the histogram ([`count_phases`]), then Otsu (2) or 3-class Otsu (3).
    Auto,
    /// Two phases: sand is above the Otsu threshold.
    Otsu2,
    /// Three phases (air < mold < sand): sand is above the upper 3-class Otsu threshold,
    /// so the middle phase never becomes a grain.
    Otsu3,
    /// Sand is every voxel with lo <= value <= hi (filtered grey values).
    Range { lo: f32, hi: f32 },
}

/// A fixed-bin histogram over [lo, hi].
#[derive(Debug, Clone, PartialEq)]
pub struct Histogram {
    pub lo: f32,
    pub hi: f32,
    pub counts: Vec<u64>,
}

impl Histogram {
    pub fn bin_width(&self) -> f32 {
        (self.hi - self.lo) / self.counts.len() as f32
    }
    /// Grey value of the upper edge of bin k (values in bins <= k lie below it).
    pub fn upper_edge(&self, k: usize) -> f32 {
        self.lo + (k + 1) as f32 * self.bin_width()
    }
    pub fn centre(&self, k: usize) -> f32 {
        self.lo + (k as f32 + 0.5) * self.bin_width()
    }
}

/// Histogram of `data` with `bins` bins between its min and max (parallel, integer counts
/// combined in a fixed order, so the same for any thread count).
pub fn histogram(data: &[f32], bins: usize) -> Result<Histogram> {
    let (lo, hi) = data
        .par_chunks(1 << 16)
        .map(|c| c.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v))))
        .reduce(|| (f32::INFINITY, f32::NEG_INFINITY), |(a, b), (c, d)| (a.min(c), b.max(d)));
    if data.is_empty() {
        return Err(invalid("volume", "empty", "nothing to threshold"));
    }
    if hi.partial_cmp(&lo) != Some(std::cmp::Ordering::Greater) {
        return Err(SegmentError::Constant(lo));
    }
    let scale = bins as f32 / (hi - lo);
    let counts = data
        .par_chunks(1 << 16)
        .map(|c| {
            let mut h = vec![0u64; bins];
            for &v in c {
                let k = (((v - lo) * scale) as usize).min(bins - 1);
                h[k] += 1;
            }
            h
        })
        .reduce(
            || vec![0u64; bins],
            |mut a, b| {
                a.iter_mut().zip(&b).for_each(|(x, y)| *x += y);
                a
            },
        );
    Ok(Histogram { lo, hi, counts })
}

/// Otsu's threshold: the bin k maximising the between-class variance of {0..=k} and
/// {k+1..}. Returns the grey value of bin k's upper edge.
pub fn otsu(h: &Histogram) -> f32 {
    let n = h.counts.len();
    let total: f64 = h.counts.iter().map(|&c| c as f64).sum();
    let sum_all: f64 = h.counts.iter().enumerate().map(|(k, &c)| k as f64 * c as f64).sum();
    let (mut w0, mut s0) = (0f64, 0f64);
    let mut between = vec![-1f64; n - 1];
    for (k, b) in between.iter_mut().enumerate() {
        w0 += h.counts[k] as f64;
        s0 += k as f64 * h.counts[k] as f64;
        let w1 = total - w0;
        if w0 == 0.0 || w1 == 0.0 {
            continue;
        }
        let d = s0 / w0 - (sum_all - s0) / w1;
        *b = w0 * w1 * d * d;
    }
    let best = between.iter().cloned().fold(-1f64, f64::max);
    // a flat maximum (empty bins between the modes) is split in its middle
    let tol = best * 1e-12;
    let first = between.iter().position(|&b| b >= best - tol).unwrap_or(0);
    let last = between.iter().rposition(|&b| b >= best - tol).unwrap_or(0);
    let best_k = (first + last) / 2;
    h.upper_edge(best_k)
}

/// Three-class Otsu: bins (k1, k2) maximising Σ w_c μ_c² over classes {0..=k1}, {k1+1..=k2},
/// {k2+1..} (O(bins²) with cumulative sums). Returns the two grey thresholds, ascending.
pub fn otsu3(h: &Histogram) -> (f32, f32) {
    let n = h.counts.len();
    let mut p = vec![0f64; n + 1];
    let mut s = vec![0f64; n + 1];
    for k in 0..n {
        p[k + 1] = p[k] + h.counts[k] as f64;
        s[k + 1] = s[k] + k as f64 * h.counts[k] as f64;
    }
    let term = |a: usize, b: usize| {
        // classes cover bins a..b (exclusive)
        let w = p[b] - p[a];
        if w > 0.0 {
            let m = s[b] - s[a];
            m * m / w
        } else {
            0.0
        }
    };
    let (mut best, mut bk) = (-1f64, (0usize, 1usize));
    for k1 in 0..n - 2 {
        let t0 = term(0, k1 + 1);
        for k2 in k1 + 1..n - 1 {
            let v = t0 + term(k1 + 1, k2 + 1) + term(k2 + 1, n);
            if v > best {
                best = v;
                bk = (k1, k2);
            }
        }
    }
    // flat maxima (empty bins) are split in their middle, one threshold at a time
    let tol = best * 1e-12;
    let val = |k1: usize, k2: usize| term(0, k1 + 1) + term(k1 + 1, k2 + 1) + term(k2 + 1, n);
    let (mut a, mut b) = (bk.1, bk.1);
    while a > bk.0 + 1 && val(bk.0, a - 1) >= best - tol {
        a -= 1;
    }
    while b + 2 < n && val(bk.0, b + 1) >= best - tol {
        b += 1;
    }
    let k2 = (a + b) / 2;
    let (mut a, mut b) = (bk.0, bk.0);
    while a > 0 && val(a - 1, k2) >= best - tol {
        a -= 1;
    }
    while b + 1 < k2 && val(b + 1, k2) >= best - tol {
        b += 1;
    }
    let bk = ((a + b) / 2, k2);
    (h.upper_edge(bk.0), h.upper_edge(bk.1))
}

/// Number of phases seen in the histogram: peaks of the histogram smoothed by a Gaussian
/// of 2 bins whose topographic prominence is at least 2 % of the highest bin. Returns 3 when
/// three or more such peaks exist, else 2. (A blurred two-phase scan shows two peaks with a
/// partial-volume valley between them; a mold adds a third.)
pub fn count_phases(h: &Histogram) -> u8 {
    let n = h.counts.len();
    let sigma = 2.0f64;
    let r = 6usize;
    let w: Vec<f64> = (0..=2 * r).map(|i| (-((i as f64 - r as f64).powi(2)) / (2.0 * sigma * sigma)).exp()).collect();
    let sm: Vec<f64> = (0..n)
        .map(|k| {
            let (mut a, mut ws) = (0.0, 0.0);
            for (i, wi) in w.iter().enumerate() {
                let j = k as isize + i as isize - r as isize;
                if j >= 0 && (j as usize) < n {
                    a += wi * h.counts[j as usize] as f64;
                    ws += wi;
                }
            }
            a / ws
        })
        .collect();
    let top = sm.iter().cloned().fold(0.0, f64::max);
    let mut peaks = 0;
    for k in 0..n {
        let left_ok = k == 0 || sm[k] > sm[k - 1];
        let right_ok = k + 1 == n || sm[k] >= sm[k + 1];
        if !(left_ok && right_ok) {
            continue;
        }
        // prominence: height above the higher of the two lowest points before reaching a higher peak
        let mut lmin = sm[k];
        let mut j = k;
        while j > 0 && sm[j - 1] <= sm[k] {
            j -= 1;
            lmin = lmin.min(sm[j]);
        }
        let lmin = if j == 0 { lmin.min(0.0) } else { lmin };
        let mut rmin = sm[k];
        let mut j = k;
        while j + 1 < n && sm[j + 1] <= sm[k] {
            j += 1;
            rmin = rmin.min(sm[j]);
        }
        let rmin = if j + 1 == n { rmin.min(0.0) } else { rmin };
        if sm[k] - lmin.max(rmin) >= 0.02 * top {
            peaks += 1;
        }
    }
    if peaks >= 3 {
        3
    } else {
        2
    }
}

/// The thresholds chosen and what they mean.
#[derive(Debug, Clone, PartialEq)]
pub struct ThresholdResult {
    /// "otsu", "otsu3" or "range".
    pub method: &'static str,
    /// Phases assumed (2 or 3).
    pub phases: u8,
    /// Automatic thresholds (1 for Otsu, 2 for 3-class Otsu, empty for a user range).
    pub thresholds: Vec<f32>,
    /// Sand = lo <= value <= hi.
    pub sand_lo: f32,
    pub sand_hi: f32,
    /// Grey level of the sand/background boundary (midpoint of the two class means adjacent
    /// to the sand threshold), used by the edge check.
    pub mid_level: f32,
}

fn class_mean(h: &Histogram, lo: f32, hi: f32) -> Option<f32> {
    let (mut w, mut s) = (0f64, 0f64);
    for (k, &c) in h.counts.iter().enumerate() {
        let v = h.centre(k);
        if v >= lo && v <= hi {
            w += c as f64;
            s += c as f64 * v as f64;
        }
    }
    (w > 0.0).then(|| (s / w) as f32)
}

/// Choose the sand grey range of `filtered` according to `mode`.
pub fn choose_threshold(filtered: &[f32], mode: ThresholdMode) -> Result<ThresholdResult> {
    if let ThresholdMode::Range { lo, hi } = mode {
        if !(lo.is_finite() && hi.is_finite()) || lo > hi {
            return Err(invalid("threshold", format!("{lo}:{hi}"), "give finite LO:HI with LO <= HI"));
        }
        return Ok(ThresholdResult {
            method: "range",
            phases: 2,
            thresholds: vec![],
            sand_lo: lo,
            sand_hi: hi,
            mid_level: lo,
        });
    }
    let h = histogram(filtered, BINS)?;
    let phases = match mode {
        ThresholdMode::Auto => count_phases(&h),
        ThresholdMode::Otsu2 => 2,
        _ => 3,
    };
    let (method, thresholds, t) = if phases == 3 {
        let (t1, t2) = otsu3(&h);
        ("otsu3", vec![t1, t2], t2)
    } else {
        let t = otsu(&h);
        ("otsu", vec![t], t)
    };
    let below_lo = if phases == 3 { thresholds[0] } else { h.lo };
    let m_below = class_mean(&h, below_lo, t).unwrap_or(t);
    let m_sand = class_mean(&h, t, h.hi).unwrap_or(t);
    Ok(ThresholdResult {
        method,
        phases,
        thresholds,
        sand_lo: t,
        sand_hi: f32::INFINITY,
        mid_level: 0.5 * (m_below + m_sand),
    })
}

/// Sand mask (1 = sand) of `filtered` for the range [lo, hi]; refuses all-air or all-sand.
pub fn binarize(filtered: &[f32], t: &ThresholdResult) -> Result<Vec<u8>> {
    let (lo, hi) = (t.sand_lo, t.sand_hi);
    let mask: Vec<u8> = filtered.par_iter().with_min_len(1 << 16).map(|&v| (v >= lo && v <= hi) as u8).collect();
    let sand: usize = mask.par_chunks(1 << 16).map(|c| c.iter().map(|&b| b as usize).sum::<usize>()).sum();
    if sand == 0 {
        return Err(SegmentError::AllAir { lo, hi });
    }
    if sand == mask.len() {
        return Err(SegmentError::AllSand { lo, hi });
    }
    Ok(mask)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gaussian_mix(parts: &[(f32, f32, usize)]) -> Vec<f32> {
        // deterministic pseudo-normal values via inverse-CDF-free sum of uniforms
        let mut v = Vec::new();
        let mut s = 12345u64;
        for &(m, sd, n) in parts {
            for _ in 0..n {
                let mut acc = 0f32;
                for _ in 0..12 {
                    s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                    acc += (s >> 40) as f32 / (1u64 << 24) as f32;
                }
                v.push(m + sd * (acc - 6.0));
            }
        }
        v
    }

    #[test]
    fn otsu_splits_two_modes_between_them() {
        let v = gaussian_mix(&[(50.0, 5.0, 20000), (150.0, 5.0, 10000)]);
        let t = otsu(&histogram(&v, BINS).unwrap());
        assert!(t > 80.0 && t < 120.0, "t = {t}");
        let h = histogram(&v, BINS).unwrap();
        assert_eq!(count_phases(&h), 2);
    }

    #[test]
    fn three_phases_are_detected_and_mold_stays_background() {
        let v = gaussian_mix(&[(20.0, 5.0, 30000), (90.0, 5.0, 8000), (180.0, 5.0, 15000)]);
        let h = histogram(&v, BINS).unwrap();
        assert_eq!(count_phases(&h), 3);
        let (t1, t2) = otsu3(&h);
        assert!(t1 > 35.0 && t1 < 75.0 && t2 > 105.0 && t2 < 165.0, "{t1} {t2}");
        let r = choose_threshold(&v, ThresholdMode::Auto).unwrap();
        assert_eq!(r.phases, 3);
        let m = binarize(&v, &r).unwrap();
        // no voxel of the middle (mold) class becomes sand
        assert_eq!(m[30000..38000].iter().filter(|&&b| b == 1).count(), 0);
        assert!(m[38000..].iter().all(|&b| b == 1));
    }

    #[test]
    fn range_rejects_lo_above_hi_and_all_air() {
        let v = vec![1.0f32, 2.0, 3.0];
        assert!(choose_threshold(&v, ThresholdMode::Range { lo: 3.0, hi: 1.0 }).is_err());
        let r = choose_threshold(&v, ThresholdMode::Range { lo: 10.0, hi: 11.0 }).unwrap();
        assert!(matches!(binarize(&v, &r), Err(SegmentError::AllAir { .. })));
        let r = choose_threshold(&v, ThresholdMode::Range { lo: 0.0, hi: 11.0 }).unwrap();
        assert!(matches!(binarize(&v, &r), Err(SegmentError::AllSand { .. })));
    }

    #[test]
    fn constant_image_is_an_error() {
        assert!(matches!(choose_threshold(&[4.0; 10], ThresholdMode::Auto), Err(SegmentError::Constant(_))));
    }
}
