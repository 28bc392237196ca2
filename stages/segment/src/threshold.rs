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

/// Number of phases seen in the histogram: peaks of the log of the histogram smoothed by a
/// Gaussian of 2 bins whose topographic prominence is at least ln 2 (the peak is twice as high
/// as the higher of its two bounding valleys); 10⁻⁴ of the mean bin count (at least 1) is
/// added before the log so that near-empty bins make no peaks. The log scale lets a small sand fraction count as a phase beside a dominant air
/// peak. Returns 3 when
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
    let total: f64 = h.counts.iter().map(|&c| c as f64).sum();
    let floor = (1e-4 * total / n as f64).max(1.0);
    let sm: Vec<f64> = sm.iter().map(|&v| (v + floor).ln()).collect();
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
        let lmin = if j == 0 { lmin.min(floor.ln()) } else { lmin };
        let mut rmin = sm[k];
        let mut j = k;
        while j + 1 < n && sm[j + 1] <= sm[k] {
            j += 1;
            rmin = rmin.min(sm[j]);
        }
        let rmin = if j + 1 == n { rmin.min(floor.ln()) } else { rmin };
        if sm[k] - lmin.max(rmin) >= std::f64::consts::LN_2 {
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
    /// Three phases: the sand threshold used inside the mold zone (midpoint of the mold and
    /// sand class means), so that grains touching the mold keep their true boundary.
    pub mold_level: Option<f32>,
    /// Mean grey of the sand class (NaN for a user range).
    pub sand_mean: f32,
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
            mold_level: None,
            sand_mean: f32::NAN,
        });
    }
    let h = histogram(filtered, BINS)?;
    let phases = match mode {
        ThresholdMode::Auto => count_phases(&h),
        ThresholdMode::Otsu2 => 2,
        _ => 3,
    };
    if phases == 3 {
        let (t1, t2) = otsu3(&h);
        // sand/air boundaries sit at the midpoint of the air and sand class means; the
        // mold (whose grey lies near that midpoint) is excluded by [`mold_zone`] instead.
        let m_air = class_mean(&h, h.lo, t1).unwrap_or(t1);
        let m_sand = class_mean(&h, t2, h.hi).unwrap_or(t2);
        let t = 0.5 * (m_air + m_sand);
        return Ok(ThresholdResult {
            method: "otsu3",
            phases,
            thresholds: vec![t1, t2],
            sand_lo: t,
            sand_hi: f32::INFINITY,
            mid_level: t,
            // set by the caller from the mold core's mean grey ([`mold_zone`])
            mold_level: None,
            sand_mean: m_sand,
        });
    }
    let t = otsu(&h);
    let m_below = class_mean(&h, h.lo, t).unwrap_or(t);
    let m_sand = class_mean(&h, t, h.hi).unwrap_or(t);
    Ok(ThresholdResult {
        method: "otsu",
        phases,
        thresholds: vec![t],
        sand_lo: t,
        sand_hi: f32::INFINITY,
        mid_level: 0.5 * (m_below + m_sand),
        mold_level: None,
        sand_mean: m_sand,
    })
}

/// Opening radius (voxels) that separates the mold wall from the thin partial-volume shells
/// around grains, whose grey values also fall in the middle class.
pub const MOLD_OPEN_VOX: f32 = 1.5;
/// Margin (voxels) added around the opened mold to cover its blurred rim.
pub const MOLD_MARGIN_VOX: f32 = 2.0;

/// The mold zone of a three-phase scan: voxels of the middle class (t1 <= v < t2) that
/// survive a morphological opening by a ball of [`MOLD_OPEN_VOX`] (thick walls, not the
/// ~2-voxel partial-volume shells around grains), dilated by [`MOLD_MARGIN_VOX`]. Both are
/// done with the exact EDT (opening = {dist to eroded set <= r}). Inside the zone sand must
/// exceed [`ThresholdResult::mold_level`] (the sand/mold midpoint) instead of the sand/air one.
/// Returns the zone and the mean grey of the eroded mold core (None when no mold survives).
pub fn mold_zone(filtered: &[f32], dims: crate::grid::Dims, t1: f32, t2: f32) -> (Vec<u8>, Option<f32>) {
    use crate::distance::distance_transform;
    let iso = bbm_volume::Spacing::isotropic(1.0);
    let mid: Vec<u8> = filtered.par_iter().with_min_len(1 << 16).map(|&v| (v >= t1 && v < t2) as u8).collect();
    let d1 = distance_transform(&mid, dims, iso);
    drop(mid);
    let not_eroded: Vec<u8> = d1
        .as_slice()
        .expect("standard layout")
        .par_iter()
        .with_min_len(1 << 16)
        .map(|&d| (d <= MOLD_OPEN_VOX) as u8)
        .collect();
    drop(d1);
    let (n, s) = not_eroded
        .par_chunks(1 << 16)
        .zip(filtered.par_chunks(1 << 16))
        .map(|(m, f)| {
            m.iter().zip(f).filter(|(&b, _)| b == 0).fold((0u64, 0f64), |(n, s), (_, &v)| (n + 1, s + v as f64))
        })
        .collect::<Vec<_>>()
        .into_iter()
        .fold((0u64, 0f64), |(a, b), (c, d)| (a + c, b + d));
    if n == 0 {
        return (vec![0; filtered.len()], None);
    }
    let d2 = distance_transform(&not_eroded, dims, iso);
    let zone = d2
        .as_slice()
        .expect("standard layout")
        .par_iter()
        .with_min_len(1 << 16)
        .map(|&d| (d <= MOLD_OPEN_VOX + MOLD_MARGIN_VOX) as u8)
        .collect();
    (zone, Some((s / n as f64) as f32))
}

/// Sand mask (1 = sand) of `filtered` for the range [lo, hi]; inside `mold_zone` (if any)
/// the lower bound is [`ThresholdResult::mold_level`]. Refuses all-air or all-sand.
pub fn binarize(filtered: &[f32], t: &ThresholdResult, mold_zone: Option<&[u8]>) -> Result<Vec<u8>> {
    let (lo, hi) = (t.sand_lo, t.sand_hi);
    let mut mask: Vec<u8> = filtered.par_iter().with_min_len(1 << 16).map(|&v| (v >= lo && v <= hi) as u8).collect();
    if let (Some(zone), Some(ml)) = (mold_zone, t.mold_level) {
        mask.par_iter_mut().zip(zone.par_iter().zip(filtered.par_iter())).with_min_len(1 << 16).for_each(
            |(m, (&z, &v))| {
                if z != 0 {
                    *m = (v >= ml && v <= hi) as u8;
                }
            },
        );
    }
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
    fn three_phases_are_detected() {
        let v = gaussian_mix(&[(20.0, 5.0, 30000), (90.0, 5.0, 8000), (180.0, 5.0, 15000)]);
        let h = histogram(&v, BINS).unwrap();
        assert_eq!(count_phases(&h), 3);
        let (t1, t2) = otsu3(&h);
        assert!(t1 > 35.0 && t1 < 75.0 && t2 > 105.0 && t2 < 165.0, "{t1} {t2}");
        let r = choose_threshold(&v, ThresholdMode::Auto).unwrap();
        assert_eq!(r.phases, 3);
        // sand/air boundary at the midpoint of the air and sand means
        assert!((r.sand_lo - 100.0).abs() < 3.0, "{r:?}");
    }

    #[test]
    fn mold_wall_is_excluded_but_grain_rims_are_not() {
        use crate::grid::Dims;
        // a wall of mold grey 6 voxels thick at x in 2..8, a sand block at x >= 14 with a
        // 2-voxel partial-volume rim of the same middle grey at x = 12, 13
        let d = Dims::new(8, 8, 24);
        let f: Vec<f32> = (0..d.len())
            .map(|i| match i % 24 {
                2..=7 => 90.0,
                12 | 13 => 90.0,
                14.. => 180.0,
                _ => 20.0,
            })
            .collect();
        let (zone, core) = mold_zone(&f, d, 50.0, 130.0);
        assert_eq!(core, Some(90.0));
        assert!((0..d.len()).filter(|i| (2..8).contains(&(i % 24))).all(|i| zone[i] == 1));
        assert!((0..d.len()).filter(|i| i % 24 >= 13).all(|i| zone[i] == 0));
        let t = ThresholdResult {
            method: "otsu3",
            phases: 3,
            thresholds: vec![50.0, 130.0],
            sand_lo: 85.0,
            sand_hi: f32::INFINITY,
            mid_level: 85.0,
            mold_level: Some(135.0),
            sand_mean: 180.0,
        };
        let m = binarize(&f, &t, Some(&zone)).unwrap();
        assert!((0..d.len()).all(|i| (m[i] == 1) == (i % 24 >= 13) || i % 24 == 12));
        assert!((0..d.len()).filter(|i| (2..8).contains(&(i % 24))).all(|i| m[i] == 0));
    }

    #[test]
    fn range_rejects_lo_above_hi_and_all_air() {
        let v = vec![1.0f32, 2.0, 3.0];
        assert!(choose_threshold(&v, ThresholdMode::Range { lo: 3.0, hi: 1.0 }).is_err());
        let r = choose_threshold(&v, ThresholdMode::Range { lo: 10.0, hi: 11.0 }).unwrap();
        assert!(matches!(binarize(&v, &r, None), Err(SegmentError::AllAir { .. })));
        let r = choose_threshold(&v, ThresholdMode::Range { lo: 0.0, hi: 11.0 }).unwrap();
        assert!(matches!(binarize(&v, &r, None), Err(SegmentError::AllSand { .. })));
    }

    #[test]
    fn constant_image_is_an_error() {
        assert!(matches!(choose_threshold(&[4.0; 10], ThresholdMode::Auto), Err(SegmentError::Constant(_))));
    }
}
