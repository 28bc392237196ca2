//! Accuracy of a label image against a truth label image (0 = background in both):
//! matching by maximal overlap, Dice per matched grain, over/under-segmentation counts and
//! the adapted Rand error (Arganda-Carreras et al. 2015, "Crowdsourcing the creation of
//! image segmentation algorithms for connectomics", Front. Neuroanat. 9 — the SNEMI3D
//! metric, computed on the truth foreground; found background counts as one segment).

use crate::error::{Result, SegmentError};
use crate::grid::Dims;
use bbm_contracts::segment::{AccuracyRecord, MatchRecord};
use rayon::prelude::*;
use std::collections::HashMap;

/// Fraction of a grain that makes an overlap count for over/under-segmentation.
pub const SIGNIFICANT_OVERLAP: f64 = 0.10;

/// Compare `found` with `truth` (same shape). Labels may be any u32 values.
pub fn compare_labels(truth: &[u32], found: &[u32], dims: Dims) -> Result<AccuracyRecord> {
    if truth.len() != found.len() || truth.len() != dims.len() {
        return Err(SegmentError::ShapeMismatch { what: "truth labels", got: dims.shape(), expected: dims.shape() });
    }
    // contingency table over the union of the foregrounds (fixed chunks, merged in order)
    let tables: Vec<HashMap<(u32, u32), u64>> = truth
        .par_chunks(1 << 18)
        .zip(found.par_chunks(1 << 18))
        .map(|(t, f)| {
            let mut h: HashMap<(u32, u32), u64> = HashMap::new();
            let mut last = (u32::MAX, u32::MAX);
            let mut run = 0u64;
            for (&a, &b) in t.iter().zip(f) {
                if a == 0 && b == 0 {
                    continue;
                }
                if (a, b) == last {
                    run += 1;
                } else {
                    if run > 0 {
                        *h.entry(last).or_insert(0) += run;
                    }
                    last = (a, b);
                    run = 1;
                }
            }
            if run > 0 {
                *h.entry(last).or_insert(0) += run;
            }
            h
        })
        .collect();
    let mut table: HashMap<(u32, u32), u64> = HashMap::new();
    for t in tables {
        for (k, v) in t {
            *table.entry(k).or_insert(0) += v;
        }
    }
    let mut cells: Vec<((u32, u32), u64)> = table.into_iter().collect();
    cells.sort_unstable();
    let mut size_t: HashMap<u32, u64> = HashMap::new();
    let mut size_f: HashMap<u32, u64> = HashMap::new();
    for &((a, b), n) in &cells {
        if a != 0 {
            *size_t.entry(a).or_insert(0) += n;
        }
        if b != 0 {
            *size_f.entry(b).or_insert(0) += n;
        }
    }
    // best partner each way (ties to the smaller label: cells are sorted)
    let mut best_t: HashMap<u32, (u64, u32)> = HashMap::new();
    let mut best_f: HashMap<u32, (u64, u32)> = HashMap::new();
    let mut split_count: HashMap<u32, u32> = HashMap::new();
    let mut merge_count: HashMap<u32, u32> = HashMap::new();
    for &((a, b), n) in &cells {
        if a == 0 || b == 0 {
            continue;
        }
        let e = best_t.entry(a).or_insert((0, 0));
        if n > e.0 {
            *e = (n, b);
        }
        let e = best_f.entry(b).or_insert((0, 0));
        if n > e.0 {
            *e = (n, a);
        }
        if n as f64 >= SIGNIFICANT_OVERLAP * size_f[&b] as f64 {
            *split_count.entry(a).or_insert(0) += 1;
        }
        if n as f64 >= SIGNIFICANT_OVERLAP * size_t[&a] as f64 {
            *merge_count.entry(b).or_insert(0) += 1;
        }
    }
    let mut truths: Vec<u32> = size_t.keys().copied().collect();
    truths.sort_unstable();
    let mut pairs = Vec::new();
    for &t in &truths {
        if let Some(&(n, f)) = best_t.get(&t) {
            if best_f.get(&f).map(|x| x.1) == Some(t) {
                let dice = 2.0 * n as f64 / (size_t[&t] + size_f[&f]) as f64;
                pairs.push(MatchRecord { truth: t, found: f, dice });
            }
        }
    }
    let mean_dice = if pairs.is_empty() { 0.0 } else { pairs.iter().map(|p| p.dice).sum::<f64>() / pairs.len() as f64 };
    let min_dice = pairs.iter().map(|p| p.dice).fold(if pairs.is_empty() { 0.0 } else { 1.0 }, f64::min);
    // adapted Rand error on truth foreground
    let (mut sum_ab, mut n_fg) = (0f64, 0f64);
    let mut col: HashMap<u32, f64> = HashMap::new();
    for &((a, b), n) in &cells {
        if a == 0 {
            continue;
        }
        let n = n as f64;
        sum_ab += n * n;
        n_fg += n;
        *col.entry(b).or_insert(0.0) += n;
    }
    let sum_a: f64 = size_t.values().map(|&v| (v as f64) * (v as f64)).sum();
    let sum_b: f64 = col.values().map(|v| v * v).sum();
    let are = if n_fg == 0.0 {
        1.0
    } else {
        let p = sum_ab / sum_b;
        let r = sum_ab / sum_a;
        1.0 - 2.0 * p * r / (p + r)
    };
    Ok(AccuracyRecord {
        truth_path: None,
        grains_true: size_t.len() as u32,
        grains_found: size_f.len() as u32,
        matched: pairs.len() as u32,
        mean_dice,
        min_dice,
        adapted_rand_error: are,
        over_segmented: split_count.values().filter(|&&c| c >= 2).count() as u32,
        under_segmented: merge_count.values().filter(|&&c| c >= 2).count() as u32,
        pairs,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identical_labels_are_perfect_and_renumbering_does_not_matter() {
        let d = Dims::new(1, 2, 6);
        let t = vec![0, 1, 1, 2, 2, 0, 3, 3, 3, 0, 0, 0];
        let f: Vec<u32> = t.iter().map(|&v| if v == 0 { 0 } else { 10 - v }).collect();
        let a = compare_labels(&t, &f, d).unwrap();
        assert_eq!((a.grains_true, a.grains_found, a.matched), (3, 3, 3));
        assert_eq!((a.mean_dice, a.min_dice, a.adapted_rand_error), (1.0, 1.0, 0.0));
        assert_eq!((a.over_segmented, a.under_segmented), (0, 0));
    }

    #[test]
    fn merge_and_split_are_counted() {
        let d = Dims::new(1, 1, 12);
        let t = vec![1, 1, 1, 2, 2, 2, 3, 3, 3, 3, 0, 0];
        let f = vec![5, 5, 5, 5, 5, 5, 6, 6, 7, 7, 0, 0];
        let a = compare_labels(&t, &f, d).unwrap();
        assert_eq!(a.under_segmented, 1); // 5 holds all of 1 and 2
        assert_eq!(a.over_segmented, 1); // 3 is split in 6 and 7
        assert!(a.adapted_rand_error > 0.2);
        assert!(a.matched < 3);
    }
}
