//! Binary and grey-level morphology on flat z-y-x buffers:
//! connected components on x-runs (union–find over runs, the run-based labelling of
//! He, Chao & Suzuki 2008, "A run-based two-scan labeling algorithm", IEEE TIP 17(5)),
//! cavity filling, speck removal, grey reconstruction by dilation (Vincent 1993,
//! "Morphological grayscale reconstruction in image analysis", IEEE TIP 2(2), hybrid
//! algorithm) and h-maxima markers (Soille 2003, "Morphological Image Analysis", §6.3.4).

use crate::grid::{Connectivity, Dims, Neighbours, Unravel};
use rayon::prelude::*;
use std::collections::VecDeque;

/// The x-runs of voxels satisfying a predicate, line by line (line l = z·ny + y).
#[derive(Debug, Clone, Default)]
pub struct Runs {
    /// Runs of line l are `x0[line_start[l]..line_start[l + 1]]`.
    pub line_start: Vec<u32>,
    pub x0: Vec<u32>,
    /// Exclusive end.
    pub x1: Vec<u32>,
}

impl Runs {
    pub fn len(&self) -> usize {
        self.x0.len()
    }
    pub fn is_empty(&self) -> bool {
        self.x0.is_empty()
    }
    fn line(&self, l: usize) -> std::ops::Range<usize> {
        self.line_start[l] as usize..self.line_start[l + 1] as usize
    }
}

/// Extract the runs of `pred` (parallel over z-planes, concatenated in raster order).
pub fn runs_where<T: Sync>(data: &[T], dims: Dims, pred: impl Fn(&T) -> bool + Sync) -> Runs {
    let per_plane: Vec<(Vec<u32>, Vec<u32>, Vec<u32>)> = (0..dims.nz)
        .into_par_iter()
        .map(|z| {
            let (mut counts, mut x0, mut x1) = (Vec::with_capacity(dims.ny), Vec::new(), Vec::new());
            for y in 0..dims.ny {
                let row = &data[dims.idx(z, y, 0)..dims.idx(z, y, 0) + dims.nx];
                let before = x0.len();
                let mut x = 0;
                while x < dims.nx {
                    if pred(&row[x]) {
                        let s = x;
                        while x < dims.nx && pred(&row[x]) {
                            x += 1;
                        }
                        x0.push(s as u32);
                        x1.push(x as u32);
                    } else {
                        x += 1;
                    }
                }
                counts.push((x0.len() - before) as u32);
            }
            (counts, x0, x1)
        })
        .collect();
    let total: usize = per_plane.iter().map(|p| p.1.len()).sum();
    let mut r = Runs {
        line_start: Vec::with_capacity(dims.nz * dims.ny + 1),
        x0: Vec::with_capacity(total),
        x1: Vec::with_capacity(total),
    };
    r.line_start.push(0);
    let mut acc = 0u32;
    for (counts, x0, x1) in per_plane {
        for c in counts {
            acc += c;
            r.line_start.push(acc);
        }
        r.x0.extend(x0);
        r.x1.extend(x1);
    }
    r
}

fn find(parent: &mut [u32], mut a: u32) -> u32 {
    while parent[a as usize] != a {
        let p = parent[a as usize];
        parent[a as usize] = parent[p as usize];
        a = p;
    }
    a
}

fn union(parent: &mut [u32], a: u32, b: u32) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    if ra != rb {
        // smaller index becomes the root: roots are then first runs in raster order
        let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
        parent[hi as usize] = lo;
    }
}

/// Connected components of a run set.
#[derive(Debug, Clone)]
pub struct Components {
    pub runs: Runs,
    /// Component (1-based) of each run; components are numbered by their first voxel in
    /// z, y, x raster order.
    pub run_label: Vec<u32>,
    /// Voxel count of component c at index c − 1.
    pub sizes: Vec<u64>,
}

impl Components {
    pub fn count(&self) -> usize {
        self.sizes.len()
    }
}

/// Label the connected components of `runs` with 6- or 26-connectivity.
pub fn label_runs(runs: Runs, dims: Dims, conn: Connectivity) -> Components {
    let n = runs.len();
    let mut parent: Vec<u32> = (0..n as u32).collect();
    // previous lines (dz, dy) that can touch line (z, y), and whether diagonal x-contact counts
    let prev: &[(isize, isize)] = match conn {
        Connectivity::Six => &[(0, -1), (-1, 0)],
        Connectivity::TwentySix => &[(0, -1), (-1, -1), (-1, 0), (-1, 1)],
    };
    let diag = matches!(conn, Connectivity::TwentySix) as u32;
    for z in 0..dims.nz {
        for y in 0..dims.ny {
            let l = z * dims.ny + y;
            let cur = runs.line(l);
            if cur.is_empty() {
                continue;
            }
            for &(dz, dy) in prev {
                let (zz, yy) = (z as isize + dz, y as isize + dy);
                if zz < 0 || yy < 0 || yy as usize >= dims.ny {
                    continue;
                }
                let other = runs.line(zz as usize * dims.ny + yy as usize);
                let (mut i, mut j) = (cur.start, other.start);
                while i < cur.end && j < other.end {
                    // overlap (with one voxel of slack for diagonal contact)
                    if runs.x0[i] < runs.x1[j] + diag && runs.x0[j] < runs.x1[i] + diag {
                        union(&mut parent, i as u32, j as u32);
                    }
                    if runs.x1[i] < runs.x1[j] {
                        i += 1;
                    } else {
                        j += 1;
                    }
                }
            }
        }
    }
    let mut label_of_root = vec![0u32; n];
    let mut run_label = vec![0u32; n];
    let mut sizes = Vec::new();
    for r in 0..n {
        let root = find(&mut parent, r as u32) as usize;
        if label_of_root[root] == 0 {
            sizes.push(0);
            label_of_root[root] = sizes.len() as u32;
        }
        let c = label_of_root[root];
        run_label[r] = c;
        sizes[c as usize - 1] += (runs.x1[r] - runs.x0[r]) as u64;
    }
    Components { runs, run_label, sizes }
}

/// Call `f(line, x0, x1, component)` for every run.
pub fn for_each_run(c: &Components, dims: Dims, mut f: impl FnMut(usize, usize, usize, u32)) {
    for l in 0..dims.nz * dims.ny {
        for r in c.runs.line(l) {
            f(l, c.runs.x0[r] as usize, c.runs.x1[r] as usize, c.run_label[r]);
        }
    }
}

/// Paint component labels into a u32 image (0 elsewhere must already be set).
pub fn paint_labels(c: &Components, dims: Dims, out: &mut [u32]) {
    for_each_run(c, dims, |l, x0, x1, lab| out[l * dims.nx + x0..l * dims.nx + x1].fill(lab));
}

/// What speck removal did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SpeckReport {
    pub components: u64,
    pub removed: u64,
    pub removed_voxels: u64,
    pub largest: u64,
}

/// Remove sand components (with `conn` connectivity) of fewer than `min_voxels` voxels.
pub fn remove_specks(mask: &mut [u8], dims: Dims, min_voxels: u64, conn: Connectivity) -> SpeckReport {
    let c = label_runs(runs_where(mask, dims, |&b| b != 0), dims, conn);
    let largest = c.sizes.iter().copied().max().unwrap_or(0);
    let mut rep = SpeckReport { components: c.count() as u64, removed: 0, removed_voxels: 0, largest };
    for s in &c.sizes {
        if *s < min_voxels {
            rep.removed += 1;
            rep.removed_voxels += s;
        }
    }
    if rep.removed > 0 {
        for_each_run(&c, dims, |l, x0, x1, lab| {
            if c.sizes[lab as usize - 1] < min_voxels {
                mask[l * dims.nx + x0..l * dims.nx + x1].fill(0);
            }
        });
    }
    rep
}

/// Fill cavities: air components (6-connected, the dual of 26-connected sand) that do not
/// touch the volume border become sand. Returns the number of voxels filled.
///
/// A pore enclosed by several grains would be filled too; in a 3D granular pack the pore
/// space is connected to the border, so in practice only voids inside grains are filled.
pub fn fill_cavities(mask: &mut [u8], dims: Dims) -> u64 {
    let c = label_runs(runs_where(mask, dims, |&b| b == 0), dims, Connectivity::Six);
    let mut border = vec![false; c.count()];
    for_each_run(&c, dims, |l, x0, x1, lab| {
        let (z, y) = (l / dims.ny, l % dims.ny);
        if z == 0 || y == 0 || z + 1 == dims.nz || y + 1 == dims.ny || x0 == 0 || x1 == dims.nx {
            border[lab as usize - 1] = true;
        }
    });
    let mut filled = 0;
    for_each_run(&c, dims, |l, x0, x1, lab| {
        if !border[lab as usize - 1] {
            mask[l * dims.nx + x0..l * dims.nx + x1].fill(1);
            filled += (x1 - x0) as u64;
        }
    });
    filled
}

/// Grey reconstruction by dilation of `marker` under `mask` (marker <= mask pointwise),
/// in place: Vincent's (1993) hybrid algorithm — one raster and one anti-raster scan, then
/// a FIFO propagation from the voxels the scans could not settle. Voxels where mask is
/// `<= floor` (background) are skipped: they cannot change when marker = mask there.
pub fn reconstruct_by_dilation(marker: &mut [f32], mask: &[f32], dims: Dims, conn: Connectivity, floor: f32) {
    assert_eq!(marker.len(), mask.len());
    let before = Neighbours::causal(dims, conn);
    let after = Neighbours::anticausal(dims, conn);
    let all = Neighbours::new(dims, conn);
    let j = marker;
    // forward scan
    let mut i = 0usize;
    for z in 0..dims.nz {
        for y in 0..dims.ny {
            for x in 0..dims.nx {
                if mask[i] > floor {
                    let mut m = j[i];
                    before.for_each(i, z, y, x, |q| m = m.max(j[q]));
                    j[i] = m.min(mask[i]);
                }
                i += 1;
            }
        }
    }
    // backward scan, seeding the FIFO
    let mut fifo: VecDeque<u32> = VecDeque::new();
    for z in (0..dims.nz).rev() {
        for y in (0..dims.ny).rev() {
            for x in (0..dims.nx).rev() {
                i -= 1;
                if mask[i] > floor {
                    let mut m = j[i];
                    after.for_each(i, z, y, x, |q| m = m.max(j[q]));
                    let v = m.min(mask[i]);
                    j[i] = v;
                    let mut push = false;
                    after.for_each(i, z, y, x, |q| push |= j[q] < v && j[q] < mask[q]);
                    if push {
                        fifo.push_back(i as u32);
                    }
                }
            }
        }
    }
    // propagation
    let un = Unravel::new(dims);
    while let Some(p) = fifo.pop_front() {
        let p = p as usize;
        let (z, y, x) = un.zyx(p);
        let v = j[p];
        all.for_each(p, z, y, x, |q| {
            if j[q] < v && mask[q] != j[q] {
                j[q] = v.min(mask[q]);
                fifo.push_back(q as u32);
            }
        });
    }
}

/// Markers found by [`h_maxima_markers`].
#[derive(Debug, Clone)]
pub struct Markers {
    /// Marker label per voxel (0 = none), numbered 1.. by each marker's first voxel in
    /// z, y, x raster order.
    pub labels: Vec<u32>,
    pub count: u32,
    /// Height of each marker's plateau in the reconstruction (= its maximum of `d` − h).
    pub plateau: Vec<f32>,
}

/// h-maxima markers of `d` (e.g. a distance map, > 0 inside the foreground): the regional
/// maxima of the reconstruction by dilation of (d − h) under d. Each connected plateau of
/// the reconstruction (26-connected) is ONE marker — the raw h-maxima of a discrete distance
/// map have tied plateaus, and labelling those separately over-segments flat grains.
/// `h` is in the units of `d` and must be > 0.
pub fn h_maxima_markers(d: &[f32], dims: Dims, h: f32) -> Markers {
    let (rec, c) = h_maxima_components(d, dims, h);
    let mut labels = vec![0u32; d.len()];
    paint_labels(&c, dims, &mut labels);
    let plateau = first_voxel_values(&c, dims, &rec);
    Markers { labels, count: c.count() as u32, plateau }
}

/// The h-maxima plateaus as run components (no label image), with the reconstruction.
pub fn h_maxima_components(d: &[f32], dims: Dims, h: f32) -> (Vec<f32>, Components) {
    let mut rec: Vec<f32> =
        d.par_iter().with_min_len(1 << 16).map(|&v| if v > 0.0 { (v - h).max(0.0) } else { 0.0 }).collect();
    // 6-connected reconstruction (4× fewer neighbour reads than 26; the distance map is
    // 1-Lipschitz, so domes are reconstructed alike), 26-connected plateaus.
    reconstruct_by_dilation(&mut rec, d, dims, Connectivity::Six, 0.0);
    let c = regional_maxima(&rec, dims, |i| d[i] > 0.0, Connectivity::TwentySix);
    (rec, c)
}

/// Flat index of the first voxel of each component (raster order), by component − 1.
pub fn first_voxels(c: &Components, dims: Dims) -> Vec<usize> {
    let mut first = vec![usize::MAX; c.count()];
    for_each_run(c, dims, |l, x0, _, lab| {
        let f = &mut first[lab as usize - 1];
        if *f == usize::MAX {
            *f = l * dims.nx + x0;
        }
    });
    first
}

fn first_voxel_values(c: &Components, dims: Dims, f: &[f32]) -> Vec<f32> {
    first_voxels(c, dims).into_iter().map(|i| f[i]).collect()
}

/// Regional maxima of `f` restricted to voxels where `inside(i)`: connected plateaus with no
/// higher neighbour, labelled 1.. in raster order of their first voxel.
pub fn regional_maxima(f: &[f32], dims: Dims, inside: impl Fn(usize) -> bool + Sync, conn: Connectivity) -> Components {
    let nb = Neighbours::new(dims, conn);
    // 1: candidate = no strictly higher neighbour
    let mut cand = vec![0u8; f.len()];
    cand.par_chunks_mut(dims.plane()).enumerate().for_each(|(z, plane)| {
        for y in 0..dims.ny {
            for x in 0..dims.nx {
                let i = dims.idx(z, y, x);
                if !inside(i) {
                    continue;
                }
                let v = f[i];
                let mut ok = true;
                nb.for_each(i, z, y, x, |q| ok &= f[q] <= v);
                plane[y * dims.nx + x] = ok as u8;
            }
        }
    });
    // 2: a candidate with an equal-valued non-candidate neighbour (inside) is on a plateau
    //    that reaches higher ground: flood those plateaus out.
    let mut stack: Vec<u32> = Vec::new();
    for i in 0..f.len() {
        if cand[i] == 1 {
            let (z, y, x) = dims.zyx(i);
            let mut bad = false;
            nb.for_each(i, z, y, x, |q| bad |= cand[q] == 0 && f[q] == f[i] && inside(q));
            if bad {
                cand[i] = 0;
                stack.push(i as u32);
            }
        }
    }
    while let Some(p) = stack.pop() {
        let p = p as usize;
        let (z, y, x) = dims.zyx(p);
        nb.for_each(p, z, y, x, |q| {
            if cand[q] == 1 && f[q] == f[p] {
                cand[q] = 0;
                stack.push(q as u32);
            }
        });
    }
    label_runs(runs_where(&cand, dims, |&b| b == 1), dims, conn)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dims() -> Dims {
        Dims::new(6, 7, 8)
    }

    #[test]
    fn runs_label_six_vs_twentysix() {
        let d = dims();
        let mut m = vec![0u8; d.len()];
        m[d.idx(1, 1, 1)] = 1;
        m[d.idx(2, 2, 2)] = 1; // diagonal to the first
        m[d.idx(4, 4, 4)] = 1;
        m[d.idx(4, 4, 5)] = 1;
        let c6 = label_runs(runs_where(&m, d, |&b| b == 1), d, Connectivity::Six);
        assert_eq!(c6.sizes, vec![1, 1, 2]);
        let c26 = label_runs(runs_where(&m, d, |&b| b == 1), d, Connectivity::TwentySix);
        assert_eq!(c26.sizes, vec![2, 2]);
    }

    #[test]
    fn fill_cavities_fills_only_enclosed_air() {
        let d = dims();
        let mut m = vec![0u8; d.len()];
        for z in 1..5 {
            for y in 1..5 {
                for x in 1..5 {
                    m[d.idx(z, y, x)] = 1;
                }
            }
        }
        m[d.idx(2, 2, 2)] = 0; // cavity
        m[d.idx(2, 3, 1)] = 0; // dent open to the outside through x = 0
        let filled = fill_cavities(&mut m, d);
        assert_eq!(filled, 1);
        assert_eq!(m[d.idx(2, 2, 2)], 1);
        assert_eq!(m[d.idx(2, 3, 1)], 0);
    }

    #[test]
    fn specks_below_min_are_removed() {
        let d = dims();
        let mut m = vec![0u8; d.len()];
        m[d.idx(0, 0, 0)] = 1;
        for x in 2..8 {
            m[d.idx(3, 3, x)] = 1;
        }
        let r = remove_specks(&mut m, d, 2, Connectivity::TwentySix);
        assert_eq!((r.components, r.removed, r.removed_voxels, r.largest), (2, 1, 1, 6));
        assert_eq!(m.iter().map(|&b| b as u32).sum::<u32>(), 6);
    }

    /// Brute-force reconstruction: iterate geodesic dilations to stability.
    fn naive_reconstruct(marker: &[f32], mask: &[f32], d: Dims) -> Vec<f32> {
        let nb = Neighbours::new(d, Connectivity::TwentySix);
        let mut j = marker.to_vec();
        loop {
            let mut changed = false;
            let prev = j.clone();
            for i in 0..j.len() {
                let (z, y, x) = d.zyx(i);
                let mut m = prev[i];
                nb.for_each(i, z, y, x, |q| m = m.max(prev[q]));
                let v = m.min(mask[i]);
                if v != j[i] {
                    j[i] = v;
                    changed = true;
                }
            }
            if !changed {
                return j;
            }
        }
    }

    #[test]
    fn hybrid_reconstruction_equals_iterated_dilation() {
        let d = dims();
        let mask: Vec<f32> = (0..d.len()).map(|i| ((i * 7919) % 23) as f32).collect();
        let marker: Vec<f32> = mask.iter().map(|&v| (v - 5.0).max(0.0)).collect();
        let want = naive_reconstruct(&marker, &mask, d);
        let mut got = marker.clone();
        reconstruct_by_dilation(&mut got, &mask, d, Connectivity::TwentySix, f32::NEG_INFINITY);
        assert_eq!(got, want);
    }

    /// Regression for the h-maxima plateau trap: tied maxima (a flat top) are one marker,
    /// and two peaks are merged exactly when their dip is shallower than h.
    #[test]
    fn tied_plateau_gives_one_marker() {
        let d = Dims::new(3, 3, 12);
        let row = |vals: &dyn Fn(usize) -> f32| {
            let mut f = vec![0f32; d.len()];
            for x in 1..11 {
                f[d.idx(1, 1, x)] = vals(x);
            }
            f
        };
        // a flat top of six tied voxels
        let flat = row(&|x| if (3..9).contains(&x) { 5.0 } else { 4.0 });
        assert_eq!(h_maxima_markers(&flat, d, 0.25).count, 1);
        // two equal peaks at x = 3 and 8 over a ridge 0.5 lower
        let two = row(&|x| if x == 3 || x == 8 { 5.0 } else { 4.5 });
        assert_eq!(h_maxima_markers(&two, d, 1.0).count, 1);
        assert_eq!(h_maxima_markers(&two, d, 0.25).count, 2);
    }
}
