//! Marker-controlled watershed by priority flooding (Meyer 1991, "Un algorithme optimal de
//! ligne de partage des eaux"; Beucher & Meyer 1993) of the negated distance map inside the
//! foreground: the flood starts at the markers and descends the distance map, so that two
//! grains meet at the narrowest section (the neck) between their centres.

use crate::grid::{Connectivity, Dims, Neighbours, Unravel};
use crate::morphology::{for_each_run, label_runs, runs_where};

/// Priority levels per unit of distance: voxels whose distances differ by less than
/// 1/`LEVELS_PER_UNIT` are flooded in first-come order.
pub const LEVELS_PER_UNIT: f32 = 64.0;

/// Flood `labels` (markers > 0 on input, every foreground voxel labelled on output) through
/// the foreground `distance > 0`, highest distance first.
///
/// A hierarchical FIFO bucket queue (one bucket per quantised level) gives the order;
/// within a level voxels are processed first in, first out, and neighbours are visited in a
/// fixed order, so the result is deterministic (and independent of the thread count — the
/// flood is sequential). A voxel is labelled when first reached, with the label of the voxel
/// that reached it; a neighbour higher than the current level is queued at the current level.
///
/// Shortcut with the same result: a foreground component (same connectivity) holding a
/// single marker is entirely that marker's basin, so it is painted directly; only components
/// with several markers are flooded. Returns the number of voxels labelled.
pub fn watershed_from_markers(distance: &[f32], dims: Dims, labels: &mut [u32], conn: Connectivity) -> u64 {
    assert_eq!(distance.len(), labels.len());
    let comps = label_runs(runs_where(distance, dims, |&d| d > 0.0), dims, conn);
    // marker of each component: 0 none, u32::MAX several
    let mut marker_of = vec![0u32; comps.count()];
    for_each_run(&comps, dims, |l, x0, x1, c| {
        let e = &mut marker_of[c as usize - 1];
        for &m in &labels[l * dims.nx + x0..l * dims.nx + x1] {
            if m != 0 && *e != m {
                *e = if *e == 0 { m } else { u32::MAX };
            }
        }
    });
    let dmax = distance.iter().cloned().filter(|v| v.is_finite()).fold(0f32, f32::max);
    let nlev = (dmax * LEVELS_PER_UNIT) as usize + 2;
    let level = |d: f32| -> usize {
        let d = if d.is_finite() { d } else { dmax };
        (((dmax - d) * LEVELS_PER_UNIT) as usize).min(nlev - 1)
    };
    let mut buckets: Vec<Vec<u32>> = vec![Vec::new(); nlev];
    let mut painted = 0u64;
    for_each_run(&comps, dims, |l, x0, x1, c| {
        let m = marker_of[c as usize - 1];
        let base = l * dims.nx;
        if m == u32::MAX {
            for i in base + x0..base + x1 {
                if labels[i] != 0 {
                    buckets[level(distance[i])].push(i as u32);
                }
            }
        } else if m != 0 {
            let run = &mut labels[base + x0..base + x1];
            painted += run.iter().filter(|&&v| v == 0).count() as u64;
            run.fill(m);
        }
    });
    let nb = Neighbours::new(dims, conn);
    let un = Unravel::new(dims);
    let mut flooded = 0u64;
    for lv in 0..nlev {
        let mut k = 0;
        while k < buckets[lv].len() {
            let p = buckets[lv][k] as usize;
            k += 1;
            let lab = labels[p];
            let (z, y, x) = un.zyx(p);
            let mut pushed: [u32; 26] = [0; 26];
            let mut np = 0;
            nb.for_each(p, z, y, x, |q| {
                if labels[q] == 0 && distance[q] > 0.0 {
                    labels[q] = lab;
                    pushed[np] = q as u32;
                    np += 1;
                }
            });
            for &q in &pushed[..np] {
                let lq = level(distance[q as usize]).max(lv);
                buckets[lq].push(q);
            }
            flooded += np as u64;
        }
        buckets[lv] = Vec::new();
    }
    flooded + painted
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_markers_split_a_dumbbell_at_the_neck() {
        // a 1D-ish dumbbell along x: distance profile with two peaks and a neck at x = 10
        let d = Dims::new(1, 1, 21);
        let dist: Vec<f32> = (0..21i32)
            .map(|x| if x == 0 || x == 20 { 0.0 } else { (6 - (x - 5).abs().min((x - 15).abs())).max(1) as f32 })
            .collect();
        let mut lab = vec![0u32; 21];
        lab[5] = 1;
        lab[15] = 2;
        watershed_from_markers(&dist, d, &mut lab, Connectivity::Six);
        assert_eq!(lab[0], 0);
        assert_eq!(lab[20], 0);
        assert!(lab[1..10].iter().all(|&l| l == 1), "{lab:?}");
        assert!(lab[11..20].iter().all(|&l| l == 2), "{lab:?}");
    }

    #[test]
    fn single_marker_components_are_painted_unmarked_ones_stay_air_label() {
        // three separate bars along x: one marker, two markers, none
        let d = Dims::new(1, 5, 10);
        let mut dist = vec![0f32; d.len()];
        for y in [0usize, 2, 4] {
            for x in 0..10 {
                dist[d.idx(0, y, x)] = 1.0 + (x as f32 - 4.5).abs();
            }
        }
        let mut lab = vec![0u32; d.len()];
        lab[d.idx(0, 0, 3)] = 7;
        lab[d.idx(0, 2, 0)] = 1;
        lab[d.idx(0, 2, 9)] = 2;
        let n = watershed_from_markers(&dist, d, &mut lab, Connectivity::Six);
        assert_eq!(n, 9 + 8);
        assert!((0..10).all(|x| lab[d.idx(0, 0, x)] == 7));
        assert!((0..5).all(|x| lab[d.idx(0, 2, x)] == 1) && (5..10).all(|x| lab[d.idx(0, 2, x)] == 2), "{lab:?}");
        assert!((0..10).all(|x| lab[d.idx(0, 4, x)] == 0));
    }

    #[test]
    fn every_reachable_foreground_voxel_is_labelled() {
        let d = Dims::new(4, 5, 6);
        let dist: Vec<f32> = (0..d.len()).map(|i| if i % 7 == 0 { 0.0 } else { (i % 5) as f32 + 1.0 }).collect();
        let mut lab = vec![0u32; d.len()];
        lab[1] = 1;
        watershed_from_markers(&dist, d, &mut lab, Connectivity::TwentySix);
        for i in 0..d.len() {
            assert_eq!(lab[i] != 0, dist[i] > 0.0, "voxel {i}");
        }
    }
}
