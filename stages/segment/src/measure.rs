//! Per-grain measurements from a label image: voxel count, volume, centroid, bounding box,
//! equivalent-sphere diameter, inscribed radius, border contact and the grains it touches
//! (shared voxel faces, with a staircase area estimate).

use crate::grid::Dims;
use bbm_contracts::segment::{ContactRecord, GrainRecord};
use bbm_volume::{Origin, Spacing};
use rayon::prelude::*;
use std::collections::BTreeMap;

#[derive(Clone)]
struct Acc {
    n: u64,
    s: [u64; 3], // sums of x, y, z
    lo: [u32; 3],
    hi: [u32; 3],
    border: bool,
    dmax: f32,
}

impl Acc {
    fn new() -> Self {
        Acc { n: 0, s: [0; 3], lo: [u32::MAX; 3], hi: [0; 3], border: false, dmax: 0.0 }
    }
    fn merge(&mut self, o: &Acc) {
        self.n += o.n;
        for k in 0..3 {
            self.s[k] += o.s[k];
            self.lo[k] = self.lo[k].min(o.lo[k]);
            self.hi[k] = self.hi[k].max(o.hi[k]);
        }
        self.border |= o.border;
        self.dmax = self.dmax.max(o.dmax);
    }
}

/// Contacts keyed (smaller label, larger label) → shared faces per axis (x, y, z).
type ContactMap = BTreeMap<(u32, u32), [u64; 3]>;

/// Measure grains 1..=n of `labels`. `distance` (optional) gives each grain's inscribed radius.
/// Parallel over fixed blocks of z-planes; all sums are integers, so the result does not
/// depend on the thread count.
pub fn measure_grains(
    labels: &[u32],
    dims: Dims,
    n: u32,
    spacing: Spacing,
    origin: Origin,
    distance: Option<&[f32]>,
) -> Vec<GrainRecord> {
    let n = n as usize;
    // keep per-block accumulators bounded: blocks × n ≤ ~4 M entries
    let max_blocks = (4_000_000 / (n + 1)).max(1);
    let planes_per_block = dims.nz.div_ceil(max_blocks.min(dims.nz).max(1)).max(1);
    let blocks: Vec<(Vec<Acc>, ContactMap)> = (0..dims.nz.div_ceil(planes_per_block))
        .into_par_iter()
        .map(|b| {
            let mut acc = vec![Acc::new(); n + 1];
            let mut contacts = ContactMap::new();
            let z0 = b * planes_per_block;
            let z1 = (z0 + planes_per_block).min(dims.nz);
            for z in z0..z1 {
                for y in 0..dims.ny {
                    let base = dims.idx(z, y, 0);
                    for x in 0..dims.nx {
                        let i = base + x;
                        let l = labels[i];
                        if l == 0 {
                            continue;
                        }
                        let a = &mut acc[l as usize];
                        a.n += 1;
                        let c = [x as u32, y as u32, z as u32];
                        for k in 0..3 {
                            a.s[k] += c[k] as u64;
                            a.lo[k] = a.lo[k].min(c[k]);
                            a.hi[k] = a.hi[k].max(c[k]);
                        }
                        if x == 0 || y == 0 || z == 0 || x + 1 == dims.nx || y + 1 == dims.ny || z + 1 == dims.nz {
                            a.border = true;
                        }
                        if let Some(d) = distance {
                            a.dmax = a.dmax.max(d[i]);
                        }
                        let mut touch = |j: usize, axis: usize| {
                            let m = labels[j];
                            if m != 0 && m != l {
                                contacts.entry((l.min(m), l.max(m))).or_insert([0; 3])[axis] += 1;
                            }
                        };
                        if x + 1 < dims.nx {
                            touch(i + 1, 0);
                        }
                        if y + 1 < dims.ny {
                            touch(i + dims.nx, 1);
                        }
                        if z + 1 < dims.nz {
                            touch(i + dims.plane(), 2);
                        }
                    }
                }
            }
            (acc, contacts)
        })
        .collect();
    let mut total = vec![Acc::new(); n + 1];
    let mut contacts = ContactMap::new();
    for (acc, c) in blocks {
        for (t, a) in total.iter_mut().zip(&acc) {
            t.merge(a);
        }
        for (k, v) in c {
            let e = contacts.entry(k).or_insert([0; 3]);
            for a in 0..3 {
                e[a] += v[a];
            }
        }
    }
    // face areas by the axis the face is normal to
    let face_area = [spacing.y_um * spacing.z_um, spacing.x_um * spacing.z_um, spacing.x_um * spacing.y_um];
    let mut per_grain: Vec<Vec<ContactRecord>> = vec![Vec::new(); n + 1];
    for (&(a, b), f) in &contacts {
        let faces = f[0] + f[1] + f[2];
        let area = f[0] as f64 * face_area[0] + f[1] as f64 * face_area[1] + f[2] as f64 * face_area[2];
        per_grain[a as usize].push(ContactRecord { label: b, faces, area_um2: area });
        per_grain[b as usize].push(ContactRecord { label: a, faces, area_um2: area });
    }
    let vv = spacing.voxel_volume_um3();
    let sp = [spacing.x_um, spacing.y_um, spacing.z_um];
    let org = [origin.x_um, origin.y_um, origin.z_um];
    (1..=n)
        .map(|l| {
            let a = &total[l];
            let mut c = std::mem::take(&mut per_grain[l]);
            c.sort_by_key(|r| r.label);
            let volume = a.n as f64 * vv;
            let centroid =
                if a.n > 0 { [0, 1, 2].map(|k| org[k] + sp[k] * a.s[k] as f64 / a.n as f64) } else { [f64::NAN; 3] };
            GrainRecord {
                label: l as u32,
                voxels: a.n,
                volume_um3: volume,
                centroid_um: centroid,
                bbox_min_xyz: if a.n > 0 { a.lo } else { [0; 3] },
                bbox_max_xyz: a.hi,
                eq_diameter_um: (6.0 * volume / std::f64::consts::PI).cbrt(),
                max_distance_vox: a.dmax,
                convexity: 1.0,
                touches_border: a.border,
                contacts: c,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_touching_boxes() {
        let d = Dims::new(4, 4, 6);
        let mut lab = vec![0u32; d.len()];
        for z in 1..3 {
            for y in 1..3 {
                for x in 1..5 {
                    lab[d.idx(z, y, x)] = if x < 3 { 1 } else { 2 };
                }
            }
        }
        let sp = Spacing { x_um: 2.0, y_um: 3.0, z_um: 5.0 };
        let g = measure_grains(&lab, d, 2, sp, Origin::default(), None);
        assert_eq!(g.len(), 2);
        assert_eq!(g[0].voxels, 8);
        assert_eq!(g[0].volume_um3, 8.0 * 30.0);
        assert_eq!(g[0].centroid_um, [1.5 * 2.0, 1.5 * 3.0, 1.5 * 5.0]);
        assert_eq!(g[0].bbox_min_xyz, [1, 1, 1]);
        assert_eq!(g[0].bbox_max_xyz, [2, 2, 2]);
        assert!(!g[0].touches_border);
        // 4 faces normal to x, each 3 × 5 µm²
        assert_eq!(g[0].contacts, vec![ContactRecord { label: 2, faces: 4, area_um2: 60.0 }]);
        assert_eq!(g[1].contacts[0].label, 1);
        assert!((g[0].eq_diameter_um - (6.0 * 240.0 / std::f64::consts::PI).cbrt()).abs() < 1e-12);
    }
}
