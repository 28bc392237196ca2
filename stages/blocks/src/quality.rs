//! Block quality: dihedral angles, volume/edge³, edge lengths, and their distributions.

#![allow(clippy::needless_range_loop)]

use crate::geom::*;
use serde::Serialize;

/// Distribution of a quantity in fixed bins.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Histogram {
    /// Bin edges (len = counts + 1).
    pub edges: Vec<f64>,
    pub counts: Vec<usize>,
}

impl Histogram {
    pub fn new(lo: f64, hi: f64, bins: usize, values: impl Iterator<Item = f64>) -> Self {
        let edges: Vec<f64> = (0..=bins).map(|i| lo + (hi - lo) * i as f64 / bins as f64).collect();
        let mut counts = vec![0; bins];
        for v in values {
            let k = (((v - lo) / (hi - lo)) * bins as f64).floor();
            let k = (k.max(0.0) as usize).min(bins - 1);
            counts[k] += 1;
        }
        Histogram { edges, counts }
    }
}

/// Quality summary of a set of tetrahedra.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Quality {
    pub blocks: usize,
    pub edges: usize,
    pub edge_min_um: f64,
    pub edge_mean_um: f64,
    pub edge_max_um: f64,
    /// Fraction of (unique) edges within [min_edge, max_edge].
    pub edges_in_bounds_fraction: f64,
    pub min_dihedral_deg: f64,
    pub max_dihedral_deg: f64,
    /// Blocks with a dihedral angle below 10°.
    pub blocks_below_10deg: usize,
    /// Worst 6√2·V/l_max³ (1 = regular tetrahedron).
    pub min_volume_edge_ratio: f64,
    pub block_volume_min_um3: f64,
    pub block_volume_mean_um3: f64,
    pub block_volume_max_um3: f64,
    /// Per-block minimum dihedral angle, 0–90° in 5° bins.
    pub min_dihedral_histogram: Histogram,
    /// Per-block 6√2·V/l_max³, 0–1 in 0.05 bins.
    pub volume_edge_histogram: Histogram,
    /// Edge lengths relative to the max edge, 0–2 in 0.1 bins.
    pub edge_histogram: Histogram,
}

/// Measure `tets` over `points`; `bounds` = (min_edge, max_edge) in µm.
pub fn measure(points: &[P3], tets: &[[u32; 4]], bounds: (f64, f64)) -> Quality {
    let mut edges: Vec<(u32, u32)> = Vec::with_capacity(tets.len() * 6);
    for t in tets {
        for i in 0..4 {
            for j in i + 1..4 {
                edges.push((t[i].min(t[j]), t[i].max(t[j])));
            }
        }
    }
    edges.sort_unstable();
    edges.dedup();
    let lens: Vec<f64> = edges.iter().map(|&(a, b)| dist(&points[a as usize], &points[b as usize])).collect();
    let ne = lens.len().max(1) as f64;
    let pts: Vec<[P3; 4]> = tets.iter().map(|t| t.map(|i| points[i as usize])).collect();
    let mind: Vec<f64> = pts.iter().map(min_dihedral_deg).collect();
    let maxd = pts.iter().map(|p| dihedral_angles_deg(p).iter().cloned().fold(0.0, f64::max)).fold(0.0, f64::max);
    let ratio: Vec<f64> = pts.iter().map(volume_edge_ratio).collect();
    let vols: Vec<f64> = pts.iter().map(|p| crate::delaunay::tet_volume(&p[0], &p[1], &p[2], &p[3])).collect();
    let nb = tets.len().max(1) as f64;
    Quality {
        blocks: tets.len(),
        edges: lens.len(),
        edge_min_um: lens.iter().cloned().fold(f64::INFINITY, f64::min),
        edge_mean_um: lens.iter().sum::<f64>() / ne,
        edge_max_um: lens.iter().cloned().fold(0.0, f64::max),
        edges_in_bounds_fraction: lens.iter().filter(|&&l| l >= bounds.0 && l <= bounds.1).count() as f64 / ne,
        min_dihedral_deg: mind.iter().cloned().fold(180.0, f64::min),
        max_dihedral_deg: maxd,
        blocks_below_10deg: mind.iter().filter(|&&d| d < 10.0).count(),
        min_volume_edge_ratio: ratio.iter().cloned().fold(1.0, f64::min),
        block_volume_min_um3: vols.iter().cloned().fold(f64::INFINITY, f64::min),
        block_volume_mean_um3: vols.iter().sum::<f64>() / nb,
        block_volume_max_um3: vols.iter().cloned().fold(0.0, f64::max),
        min_dihedral_histogram: Histogram::new(0.0, 90.0, 18, mind.iter().cloned()),
        volume_edge_histogram: Histogram::new(0.0, 1.0, 20, ratio.iter().cloned()),
        edge_histogram: Histogram::new(0.0, 2.0, 20, lens.iter().map(|l| l / bounds.1)),
    }
}
