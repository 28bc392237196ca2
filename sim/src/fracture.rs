//! Fracture results: fragments over intact bonds, the grain that fractured first, breakage
//! energy and the contact measures of the reference paper ("Breakage Energy", Eq. 3, Fig. 7–8).
//!
//! Everything here is post-processing on plain data (block ids, bond pairs, break records,
//! energy samples), so the contact loop stays free of it and the results are deterministic:
//! fragment ids are ordered by their smallest block id, every tie is broken by the lower id.

use nalgebra::{Point3, Vector3};

use crate::bond::BreakMode;

/// Default size a fragment must reach to count when deciding that a grain has fractured:
/// 10 % of the grain's volume. Smaller pieces (a chipped corner, a lone block) do not count.
pub const DEFAULT_MIN_FRAGMENT_FRACTION: f64 = 0.10;

/// One bond break, as the contact loop records it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BondBreak {
    /// Simulated time of the step in which the bond broke, s.
    pub time_s: f64,
    /// Blocks the bond joined (A, B).
    pub block_a: u32,
    pub block_b: u32,
    /// Grain of both blocks.
    pub grain: u32,
    pub mode: BreakMode,
    /// Shared face area of the bond, m² (the new surface is twice this).
    pub area_m2: f64,
    /// Contact point at the break, m.
    pub position: Point3<f64>,
    /// Bond strain energy released, J.
    pub released_energy_j: f64,
}

impl From<&crate::model::BreakRecord> for BondBreak {
    /// The engine's break record. Its `area_m2` is taken as the new-surface area of the break.
    fn from(r: &crate::model::BreakRecord) -> Self {
        BondBreak {
            time_s: r.time_s,
            block_a: r.a,
            block_b: r.b,
            grain: r.grain,
            mode: r.mode,
            area_m2: r.area_m2,
            position: r.point,
            released_energy_j: r.released_energy_j,
        }
    }
}

/// Disjoint-set forest over block ids (union by size, path halving).
#[derive(Debug, Clone)]
struct UnionFind {
    parent: Vec<u32>,
    size: Vec<u32>,
}

impl UnionFind {
    fn new(n: usize) -> Self {
        Self { parent: (0..n as u32).collect(), size: vec![1; n] }
    }

    fn find(&mut self, mut x: u32) -> u32 {
        while self.parent[x as usize] != x {
            let gp = self.parent[self.parent[x as usize] as usize];
            self.parent[x as usize] = gp;
            x = gp;
        }
        x
    }

    /// Joins the sets of `a` and `b`; returns (new root, absorbed root) if they differed.
    fn union(&mut self, a: u32, b: u32) -> Option<(u32, u32)> {
        let (mut ra, mut rb) = (self.find(a), self.find(b));
        if ra == rb {
            return None;
        }
        if self.size[ra as usize] < self.size[rb as usize]
            || (self.size[ra as usize] == self.size[rb as usize] && rb < ra)
        {
            std::mem::swap(&mut ra, &mut rb);
        }
        self.parent[rb as usize] = ra;
        self.size[ra as usize] += self.size[rb as usize];
        Some((ra, rb))
    }
}

/// Fragment id of every block: connected components of blocks over intact bonds. Ids are
/// 0, 1, … in order of each fragment's smallest block id (block 0 is in fragment 0), so the
/// result does not depend on the order of `intact_bonds`. Pairs naming a block ≥ `n_blocks`
/// are ignored.
pub fn fragments(n_blocks: usize, intact_bonds: impl IntoIterator<Item = (u32, u32)>) -> Vec<u32> {
    let mut uf = UnionFind::new(n_blocks);
    for (a, b) in intact_bonds {
        if (a as usize) < n_blocks && (b as usize) < n_blocks {
            uf.union(a, b);
        }
    }
    relabel(&mut uf, n_blocks)
}

fn relabel(uf: &mut UnionFind, n_blocks: usize) -> Vec<u32> {
    let mut label = vec![u32::MAX; n_blocks];
    let mut out = vec![0u32; n_blocks];
    let mut next = 0u32;
    for i in 0..n_blocks as u32 {
        let r = uf.find(i) as usize;
        if label[r] == u32::MAX {
            label[r] = next;
            next += 1;
        }
        out[i as usize] = label[r];
    }
    out
}

/// One fragment of a grain.
#[derive(Debug, Clone, PartialEq)]
pub struct FragmentInfo {
    /// Fragment id (from [`fragments`]).
    pub id: u32,
    pub block_count: usize,
    pub volume_m3: f64,
}

/// The fragments of one grain, in fragment-id order.
#[derive(Debug, Clone, PartialEq)]
pub struct GrainFragments {
    pub grain: u32,
    /// Sum of the grain's block volumes, m³.
    pub volume_m3: f64,
    pub fragments: Vec<FragmentInfo>,
}

impl GrainFragments {
    /// Number of fragments whose volume is at least `fraction` of the grain's.
    pub fn count_at_least(&self, fraction: f64) -> usize {
        self.fragments.iter().filter(|f| f.volume_m3 >= fraction * self.volume_m3).count()
    }

    /// Volume of the largest fragment over the grain's volume (1 = intact).
    pub fn largest_fraction(&self) -> f64 {
        let largest = self.fragments.iter().map(|f| f.volume_m3).fold(0.0, f64::max);
        if self.volume_m3 > 0.0 {
            largest / self.volume_m3
        } else {
            0.0
        }
    }

    /// Whether the grain has split into at least two fragments each ≥ `fraction` of its volume.
    pub fn is_fractured(&self, fraction: f64) -> bool {
        self.count_at_least(fraction) >= 2
    }
}

/// Fragments per grain (grains 0..=max id, in order; a grain with no blocks has none). A
/// fragment that spans two grains (only if bonds crossed grains) is listed in each of them
/// with the blocks it has there.
pub fn grain_fragments(fragment_of: &[u32], grain_of: &[u32], volume_m3: &[f64]) -> Vec<GrainFragments> {
    assert_eq!(fragment_of.len(), grain_of.len(), "one fragment id per block");
    assert_eq!(volume_m3.len(), grain_of.len(), "one volume per block");
    let n_grains = grain_of.iter().map(|&g| g as usize + 1).max().unwrap_or(0);
    let mut out: Vec<GrainFragments> =
        (0..n_grains as u32).map(|grain| GrainFragments { grain, volume_m3: 0.0, fragments: Vec::new() }).collect();
    // Blocks sorted by (grain, fragment, block) for a deterministic summation order.
    let mut order: Vec<usize> = (0..grain_of.len()).collect();
    order.sort_unstable_by_key(|&i| (grain_of[i], fragment_of[i], i));
    for i in order {
        let g = &mut out[grain_of[i] as usize];
        g.volume_m3 += volume_m3[i];
        match g.fragments.last_mut() {
            Some(f) if f.id == fragment_of[i] => {
                f.block_count += 1;
                f.volume_m3 += volume_m3[i];
            }
            _ => g.fragments.push(FragmentInfo { id: fragment_of[i], block_count: 1, volume_m3: volume_m3[i] }),
        }
    }
    out
}

/// The grain that fractured first and when.
#[derive(Debug, Clone, PartialEq)]
pub struct FirstFracture {
    pub grain: u32,
    /// Time of the break that completed the split, s.
    pub time_s: f64,
    /// Index of that break in the break list.
    pub break_index: usize,
    /// The grain's fragments just after that step.
    pub fragments: GrainFragments,
}

/// The first grain to split into two fragments each of at least `min_fraction` of its volume
/// (see [`DEFAULT_MIN_FRAGMENT_FRACTION`]), from the bonds still intact at the end and the
/// breaks in the order they happened. Breaks sharing a time are one step: the state is judged
/// only after all of them. Grains already split before any break (e.g. faces left unbonded)
/// are skipped. Ties between grains at the same step go to the lower grain id. Bonds join
/// blocks of one grain; a pair across grains is ignored here.
///
/// Exact and O((bonds + breaks)·α): bonds are added back in reverse time with a union-find
/// that keeps, per grain, the number of components at or above the size threshold.
pub fn first_fractured_grain(
    grain_of: &[u32],
    volume_m3: &[f64],
    final_intact_bonds: impl IntoIterator<Item = (u32, u32)> + Clone,
    breaks: &[BondBreak],
    min_fraction: f64,
) -> Option<FirstFracture> {
    let n = grain_of.len();
    assert_eq!(volume_m3.len(), n, "one volume per block");
    let same_grain = move |&(a, b): &(u32, u32)| {
        (a as usize) < n && (b as usize) < n && grain_of[a as usize] == grain_of[b as usize]
    };
    let broken = || breaks.iter().map(|b| (b.block_a, b.block_b));
    let n_grains = grain_of.iter().map(|&g| g as usize + 1).max().unwrap_or(0);
    let mut grain_volume = vec![0.0; n_grains];
    for i in 0..n {
        grain_volume[grain_of[i] as usize] += volume_m3[i];
    }
    let threshold: Vec<f64> = grain_volume.iter().map(|v| min_fraction * v).collect();
    let is_big = |v: f64, g: usize| v >= threshold[g];

    // State before any break: grains split already are left out.
    let initial = fragments(n, final_intact_bonds.clone().into_iter().chain(broken()).filter(same_grain));
    let skip: Vec<bool> =
        grain_fragments(&initial, grain_of, volume_m3).iter().map(|g| g.is_fractured(min_fraction)).collect();

    // Final state; then add broken bonds back, latest first.
    let mut uf = UnionFind::new(n);
    let mut comp_volume = volume_m3.to_vec();
    let mut big = vec![0usize; n_grains];
    for i in 0..n {
        if is_big(comp_volume[i], grain_of[i] as usize) {
            big[grain_of[i] as usize] += 1;
        }
    }
    let mut fractured = (0..n_grains).filter(|&g| !skip[g] && big[g] >= 2).count();
    let mut join = |a: u32, b: u32, big: &mut Vec<usize>, fractured: &mut usize| {
        let g = grain_of[a as usize] as usize;
        let (ra, rb) = (uf.find(a) as usize, uf.find(b) as usize);
        let (va, vb) = (comp_volume[ra], comp_volume[rb]);
        if let Some((root, _)) = uf.union(a, b) {
            let was = !skip[g] && big[g] >= 2;
            big[g] -= is_big(va, g) as usize + is_big(vb, g) as usize;
            comp_volume[root as usize] = va + vb;
            big[g] += is_big(va + vb, g) as usize;
            let now = !skip[g] && big[g] >= 2;
            *fractured = *fractured + now as usize - was as usize;
        }
    };
    for (a, b) in final_intact_bonds.clone().into_iter().filter(same_grain) {
        join(a, b, &mut big, &mut fractured);
    }
    let mut earliest: Option<usize> = None;
    for i in (0..breaks.len()).rev() {
        let step_end = i + 1 == breaks.len() || breaks[i + 1].time_s != breaks[i].time_s;
        if step_end && fractured > 0 {
            earliest = Some(i);
        }
        let pair = (breaks[i].block_a, breaks[i].block_b);
        if same_grain(&pair) {
            join(pair.0, pair.1, &mut big, &mut fractured);
        }
    }
    let i = earliest?;
    // That state, forward: final bonds plus the bonds that broke after break i.
    let state = fragments(n, final_intact_bonds.into_iter().chain(broken().skip(i + 1)).filter(same_grain));
    let fractured_grain = grain_fragments(&state, grain_of, volume_m3)
        .into_iter()
        .find(|g| !skip[g.grain as usize] && g.is_fractured(min_fraction))?;
    Some(FirstFracture {
        grain: fractured_grain.grain,
        time_s: breaks[i].time_s,
        break_index: i,
        fragments: fractured_grain,
    })
}

/// One history sample for the breakage-energy fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnergySample {
    pub time_s: f64,
    /// Work done by the plates on the assembly so far, J.
    pub boundary_work_j: f64,
    /// Slip dissipation so far, J.
    pub slip_j: f64,
    /// Cumulative new surface, 2 × Σ area of broken bonds, m².
    pub new_area_m2: f64,
}

impl EnergySample {
    /// Net work of the load: boundary work − slip dissipation, J (the paper's Fig. 8 ordinate).
    pub fn net_work_j(&self) -> f64 {
        self.boundary_work_j - self.slip_j
    }
}

/// New surface made by a list of breaks: twice the area of each broken bond, m².
pub fn new_surface_area_m2(breaks: &[BondBreak]) -> f64 {
    breaks.iter().map(|b| 2.0 * b.area_m2).sum()
}

/// A least-squares line y = slope·x + intercept.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineFit {
    pub slope: f64,
    pub intercept: f64,
    /// Coefficient of determination (1 = all points on the line; 1 too when y is constant).
    pub r_squared: f64,
    pub samples: usize,
}

/// Ordinary least squares of y on x (centred sums, stable). None with fewer than two points
/// or when all x are equal.
pub fn least_squares_line(xs: &[f64], ys: &[f64]) -> Option<LineFit> {
    assert_eq!(xs.len(), ys.len(), "one y per x");
    let n = xs.len();
    if n < 2 {
        return None;
    }
    let mx = xs.iter().sum::<f64>() / n as f64;
    let my = ys.iter().sum::<f64>() / n as f64;
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for (x, y) in xs.iter().zip(ys) {
        let (dx, dy) = (x - mx, y - my);
        sxx += dx * dx;
        sxy += dx * dy;
        syy += dy * dy;
    }
    if sxx.is_nan() || sxx <= 0.0 {
        return None;
    }
    let slope = sxy / sxx;
    let r_squared = if syy > 0.0 { sxy * sxy / (sxx * syy) } else { 1.0 };
    Some(LineFit { slope, intercept: my - slope * mx, r_squared, samples: n })
}

/// Below this R² the least-squares line of net work against new surface explains too little of
/// the samples to stand for a breakage energy, and the summary says so (`breakage_energy_warning`).
/// Measured: 0.95–0.999 on the cube and the demo column while bonds keep breaking to the end;
/// 0.0009 on the quasi-static cube (density scaling 1e2), which splits in two at the peak and then
/// mostly slides, so net work stops following new area.
pub const MIN_BREAKAGE_FIT_R_SQUARED: f64 = 0.5;

/// Why a breakage-energy fit does not stand for a breakage energy, if it does not: a slope that
/// is not positive (net work falling while new surface grows: slip outpacing the plates' work,
/// seen on the unscaled cube stopped just after its peak, −3,257 N/m with R² 0.95), or one that
/// explains too little of the samples.
pub fn breakage_fit_warning(fit: &LineFit) -> Option<String> {
    if fit.slope.is_nan() || fit.slope <= 0.0 {
        return Some(format!(
            "breakage energy {:.4} N/m is not meaningful: net work does not grow with new surface (slope ≤ 0, R² = {:.4}, \
             {} samples); after fracture starts this run's slip dissipation outpaces the boundary work (see slip_fraction), \
             so load on until more bonds break, or read the net work against new area in history.csv",
            fit.slope, fit.r_squared, fit.samples
        ));
    }
    (fit.r_squared < MIN_BREAKAGE_FIT_R_SQUARED).then(|| {
        format!(
            "breakage energy {:.4} N/m is not meaningful: net work follows new surface with R² = {:.4} (< {}) over {} samples; \
             after fracture starts this run's work goes mostly elsewhere (e.g. fragments sliding: see slip_fraction), \
             so read the net work against new area in history.csv, or load on until more bonds break",
            fit.slope, fit.r_squared, MIN_BREAKAGE_FIT_R_SQUARED, fit.samples
        )
    })
}

/// Breakage energy as in the reference paper ("Breakage Energy", Fig. 8): the least-squares
/// slope of net work (boundary work − slip) against cumulative new surface area, over the
/// samples at or after `fracture_start_s` that have some new area, N/m (J/m²). None when
/// fewer than two distinct areas are available.
pub fn breakage_energy_fit(samples: &[EnergySample], fracture_start_s: f64) -> Option<LineFit> {
    let (xs, ys): (Vec<f64>, Vec<f64>) = samples
        .iter()
        .filter(|s| s.time_s >= fracture_start_s && s.new_area_m2 > 0.0)
        .map(|s| (s.new_area_m2, s.net_work_j()))
        .unzip();
    least_squares_line(&xs, &ys)
}

/// [`breakage_energy_fit`]'s slope, N/m (`breakage_energy_n_per_m` in summary.json).
pub fn breakage_energy_n_per_m(samples: &[EnergySample], fracture_start_s: f64) -> Option<f64> {
    breakage_energy_fit(samples, fracture_start_s).map(|f| f.slope)
}

/// Slip dissipation over boundary work (`slip_fraction`; the paper saw 0.25–0.35). None when
/// no work was done.
pub fn slip_fraction(slip_j: f64, boundary_work_j: f64) -> Option<f64> {
    (boundary_work_j > 0.0).then(|| slip_j / boundary_work_j)
}

/// Hiramatsu & Oka (1966) maximum tensile stress of a diametrically loaded sphere,
/// σ = 0.9·F/d², Pa (paper Eq. 3), with F the load at failure (N) and d the loading
/// distance (m): the plate distance d_f, or the loading distance d* of [`loading_distance`].
pub fn hiramatsu_oka_stress_pa(load_n: f64, distance_m: f64) -> f64 {
    0.9 * load_n / (distance_m * distance_m)
}

/// One contact of a grain with another grain or a plate: where, and the normal pointing out of
/// the grain (towards the other body).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GrainContact {
    pub point: Point3<f64>,
    pub outward_normal: Vector3<f64>,
}

/// Upper and lower contacts of a grain, and its loading distance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoadingDistance {
    pub upper_contacts: usize,
    pub lower_contacts: usize,
    /// d* = mean height of the upper contacts − mean height of the lower ones (= the mean
    /// vertical distance over all upper–lower pairs), m. None unless both sets are non-empty.
    pub distance_m: Option<f64>,
}

/// Smallest |n_z| of a contact normal for the contact to count as upper or lower in
/// [`loading_distance`]: normals more than 60° from vertical (mould, side neighbours) are left out.
pub const VERTICAL_CONTACT_MIN_NZ: f64 = 0.5;

/// Loading distance d* of a grain (paper, discussion of Eq. 3 and Fig. 7): the average vertical
/// (z) distance between its upper contacts (the other body above: outward n_z ≥ 0.5) and its
/// lower contacts (n_z ≤ −0.5), grain–grain and grain–plate alike.
pub fn loading_distance(contacts: &[GrainContact]) -> LoadingDistance {
    let (mut up, mut nu, mut low, mut nl) = (0.0, 0usize, 0.0, 0usize);
    for c in contacts {
        let len = c.outward_normal.norm();
        if len.is_nan() || len <= 0.0 {
            continue;
        }
        let nz = c.outward_normal.z / len;
        if nz >= VERTICAL_CONTACT_MIN_NZ {
            up += c.point.z;
            nu += 1;
        } else if nz <= -VERTICAL_CONTACT_MIN_NZ {
            low += c.point.z;
            nl += 1;
        }
    }
    let distance_m = (nu > 0 && nl > 0).then(|| up / nu as f64 - low / nl as f64);
    LoadingDistance { upper_contacts: nu, lower_contacts: nl, distance_m }
}

/// Per grain (0..n_grains), the number of block–block contacts with blocks of another grain,
/// from the grain ids of each contact's two blocks (paper Table 4 / Fig. 7). Same-grain pairs
/// are not counted; a grain id ≥ n_grains is ignored.
pub fn contacts_with_other_grains(n_grains: usize, contact_grains: impl IntoIterator<Item = (u32, u32)>) -> Vec<usize> {
    let mut count = vec![0usize; n_grains];
    for (ga, gb) in contact_grains {
        if ga == gb {
            continue;
        }
        for g in [ga, gb] {
            if let Some(c) = count.get_mut(g as usize) {
                *c += 1;
            }
        }
    }
    count
}

/// Collects breaks and energy samples during a run and turns them into the fracture part of
/// the run summary. The contact loop calls [`FractureLog::record_break`] for each break (in
/// contact order, so the log is deterministic) and [`FractureLog::record_sample`] at each
/// history record.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FractureLog {
    breaks: Vec<BondBreak>,
    samples: Vec<EnergySample>,
    new_area_m2: f64,
    released_energy_j: f64,
}

impl FractureLog {
    pub fn new() -> Self {
        Self::default()
    }

    /// Records one break: adds twice its face area to the new surface and its energy to the
    /// released total.
    pub fn record_break(&mut self, b: BondBreak) {
        self.new_area_m2 += 2.0 * b.area_m2;
        self.released_energy_j += b.released_energy_j;
        self.breaks.push(b);
    }

    /// Records one history sample (boundary work and slip dissipation so far, J).
    pub fn record_sample(&mut self, time_s: f64, boundary_work_j: f64, slip_j: f64) {
        self.samples.push(EnergySample { time_s, boundary_work_j, slip_j, new_area_m2: self.new_area_m2 });
    }

    pub fn breaks(&self) -> &[BondBreak] {
        &self.breaks
    }
    pub fn samples(&self) -> &[EnergySample] {
        &self.samples
    }
    /// Cumulative new surface, m².
    pub fn new_area_m2(&self) -> f64 {
        self.new_area_m2
    }
    /// Bond strain energy released by all breaks so far, J (the E_broken of the balance).
    pub fn released_energy_j(&self) -> f64 {
        self.released_energy_j
    }

    /// The fracture summary at the end of a run. `final_intact_bonds` are the pairs whose bond
    /// is still intact; `min_fraction` the fragment size that counts for first fracture.
    pub fn summary(
        &self,
        grain_of: &[u32],
        volume_m3: &[f64],
        final_intact_bonds: impl IntoIterator<Item = (u32, u32)> + Clone,
        min_fraction: f64,
    ) -> FractureSummary {
        let first = first_fractured_grain(grain_of, volume_m3, final_intact_bonds.clone(), &self.breaks, min_fraction);
        let (fracture_start_s, fracture_start_rule) = match (&first, self.breaks.first()) {
            (Some(f), _) => (Some(f.time_s), "first_fractured_grain"),
            (None, Some(b)) => (Some(b.time_s), "first_bond_break"),
            (None, None) => (None, "none"),
        };
        let fit = fracture_start_s.and_then(|t| breakage_energy_fit(&self.samples, t));
        let last = self.samples.last();
        let frag = fragments(grain_of.len(), final_intact_bonds);
        let grains = grain_fragments(&frag, grain_of, volume_m3)
            .into_iter()
            .map(|g| GrainFractureSummary {
                grain: g.grain,
                volume_m3: g.volume_m3,
                fragments: g.fragments.len(),
                fragments_at_least_min_fraction: g.count_at_least(min_fraction),
                largest_fragment_fraction: g.largest_fraction(),
                fragment_volumes_m3: g.fragments.iter().map(|f| f.volume_m3).collect(),
            })
            .collect();
        FractureSummary {
            bonds_broken: self.breaks.len(),
            broken_in_tension: self.breaks.iter().filter(|b| b.mode == BreakMode::Tension).count(),
            broken_in_shear: self.breaks.iter().filter(|b| b.mode == BreakMode::Shear).count(),
            new_surface_area_m2: self.new_area_m2,
            released_energy_j: self.released_energy_j,
            min_fragment_fraction: min_fraction,
            first_fractured_grain: first.as_ref().map(|f| FirstFractureSummary {
                grain: f.grain,
                time_s: f.time_s,
                bonds_broken_by_then: f.break_index + 1,
                fragment_volume_fractions: f
                    .fragments
                    .fragments
                    .iter()
                    .map(|x| if f.fragments.volume_m3 > 0.0 { x.volume_m3 / f.fragments.volume_m3 } else { 0.0 })
                    .collect(),
            }),
            fracture_start_s,
            fracture_start_rule,
            breakage_energy_n_per_m: fit.map(|f| f.slope),
            breakage_energy_fit_r_squared: fit.map(|f| f.r_squared),
            breakage_energy_fit_samples: fit.map_or(0, |f| f.samples),
            breakage_energy_warning: fit.as_ref().and_then(breakage_fit_warning),
            slip_fraction: last.and_then(|s| slip_fraction(s.slip_j, s.boundary_work_j)),
            grains,
        }
    }
}

/// Pairs of bodies (model indices, which are the block ids) whose bond is still intact.
pub fn intact_bond_pairs(m: &crate::model::Model) -> Vec<(u32, u32)> {
    m.contacts.iter().filter(|c| c.has_intact_bond()).map(|c| (c.a, c.b)).collect()
}

/// Fragment id of every body of the model over its intact bonds (for frames: colour by fragment).
pub fn model_fragments(m: &crate::model::Model) -> Vec<u32> {
    fragments(m.bodies.len(), intact_bond_pairs(m))
}

impl FractureLog {
    /// A log holding the model's break records so far (in order).
    pub fn from_model(m: &crate::model::Model) -> Self {
        let mut log = FractureLog::new();
        for b in &m.breaks {
            log.record_break(b.into());
        }
        log
    }

    /// Call at each history record during a run: logs the model's breaks not yet logged, then
    /// an energy sample (time, boundary work, slip) with the new area so far.
    pub fn sync(&mut self, m: &crate::model::Model) {
        for b in &m.breaks[self.breaks.len().min(m.breaks.len())..] {
            self.record_break(b.into());
        }
        self.record_sample(m.time_s, m.energy.boundary_work_j, m.energy.slip_j);
    }

    /// [`FractureLog::summary`] with the grains, block volumes and intact bonds of `m`.
    pub fn summary_of_model(&self, m: &crate::model::Model, min_fraction: f64) -> FractureSummary {
        let grain_of: Vec<u32> = m.bodies.iter().map(|b| b.grain).collect();
        let volume_m3: Vec<f64> = m.shapes.iter().map(|s| s.volume_m3).collect();
        self.summary(&grain_of, &volume_m3, intact_bond_pairs(m), min_fraction)
    }
}

/// Fracture results of a run (`summary.json`, SI units in every key).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FractureSummary {
    pub bonds_broken: usize,
    pub broken_in_tension: usize,
    pub broken_in_shear: usize,
    /// 2 × Σ face area of broken bonds, m².
    pub new_surface_area_m2: f64,
    /// Σ bond strain energy released at breaks, J.
    pub released_energy_j: f64,
    /// Fragment size (fraction of the grain volume) that counts for first fracture.
    pub min_fragment_fraction: f64,
    pub first_fractured_grain: Option<FirstFractureSummary>,
    /// Start of the breakage-energy fit, s, and which rule set it.
    pub fracture_start_s: Option<f64>,
    pub fracture_start_rule: &'static str,
    /// Slope of net work (boundary − slip) against new surface after fracture starts, N/m.
    pub breakage_energy_n_per_m: Option<f64>,
    pub breakage_energy_fit_r_squared: Option<f64>,
    pub breakage_energy_fit_samples: usize,
    /// Set when the fit's R² is below [`MIN_BREAKAGE_FIT_R_SQUARED`]: the slope is then no breakage
    /// energy (the message says why and what to do); also printed by bbm-simulate.
    pub breakage_energy_warning: Option<String>,
    /// Slip dissipation / boundary work at the end of the run.
    pub slip_fraction: Option<f64>,
    pub grains: Vec<GrainFractureSummary>,
}

/// The first fracture, for the summary.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FirstFractureSummary {
    pub grain: u32,
    pub time_s: f64,
    pub bonds_broken_by_then: usize,
    /// The grain's fragments just after, as fractions of its volume (fragment-id order).
    pub fragment_volume_fractions: Vec<f64>,
}

/// One grain at the end of a run.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct GrainFractureSummary {
    pub grain: u32,
    pub volume_m3: f64,
    pub fragments: usize,
    pub fragments_at_least_min_fraction: usize,
    pub largest_fragment_fraction: f64,
    pub fragment_volumes_m3: Vec<f64>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// n³ lattice of unit blocks, id = i + n(j + nk); bonds between face neighbours.
    fn lattice(n: u32) -> Vec<(u32, u32)> {
        let id = |i, j, k| i + n * (j + n * k);
        let mut bonds = Vec::new();
        for k in 0..n {
            for j in 0..n {
                for i in 0..n {
                    if i + 1 < n {
                        bonds.push((id(i, j, k), id(i + 1, j, k)));
                    }
                    if j + 1 < n {
                        bonds.push((id(i, j, k), id(i, j + 1, k)));
                    }
                    if k + 1 < n {
                        bonds.push((id(i, j, k), id(i, j, k + 1)));
                    }
                }
            }
        }
        bonds
    }

    fn brk(time_s: f64, a: u32, b: u32) -> BondBreak {
        BondBreak {
            time_s,
            block_a: a,
            block_b: b,
            grain: 0,
            mode: BreakMode::Tension,
            area_m2: 1e-9,
            position: Point3::origin(),
            released_energy_j: 0.0,
        }
    }

    #[test]
    fn cube_cut_by_a_plane_of_broken_bonds_gives_two_fragments() {
        let n = 5;
        let bonds = lattice(n);
        let x = |id: u32| id % n;
        // Break every bond crossing the plane between x = 1 and x = 2.
        let intact: Vec<_> =
            bonds.iter().copied().filter(|&(a, b)| !(x(a).min(x(b)) == 1 && x(a).max(x(b)) == 2)).collect();
        assert_eq!(bonds.len() - intact.len(), (n * n) as usize);
        let f = fragments((n * n * n) as usize, intact.iter().copied());
        let count = *f.iter().max().unwrap() + 1;
        assert_eq!(count, 2);
        for id in 0..n * n * n {
            assert_eq!(f[id as usize], (x(id) >= 2) as u32, "block {id}");
        }
        let grain = vec![0; f.len()];
        let vol = vec![1.0; f.len()];
        let g = grain_fragments(&f, &grain, &vol);
        assert_eq!(g.len(), 1);
        assert_eq!(g[0].fragments.len(), 2);
        assert_eq!((g[0].fragments[0].block_count, g[0].fragments[1].block_count), (50, 75));
        assert!((g[0].largest_fraction() - 0.6).abs() < 1e-12);
        assert!(g[0].is_fractured(0.1) && !g[0].is_fractured(0.45));
        // Intact cube: one fragment.
        assert_eq!(fragments(125, bonds.iter().copied()), vec![0; 125]);
    }

    #[test]
    fn fragment_ids_follow_smallest_block_id_and_ignore_bond_order() {
        let bonds = [(4, 2), (3, 0), (5, 5), (9, 1), (1, 7)];
        let f = fragments(10, bonds);
        // Components: {0,3} {1,7,9} {2,4} {5} {6} {8}.
        assert_eq!(f, vec![0, 1, 2, 0, 2, 3, 4, 1, 5, 1]);
        let mut rev = bonds;
        rev.reverse();
        let swapped: Vec<_> = rev.iter().map(|&(a, b)| (b, a)).collect();
        assert_eq!(fragments(10, swapped), f);
        assert_eq!(fragments(3, [(0, 7)]), vec![0, 1, 2], "out-of-range pairs are ignored");
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(32))]
        #[test]
        fn fragments_match_graph_search(n in 1usize..40, raw in proptest::collection::vec((0u32..40, 0u32..40), 0..60), seed in 0u64..1000) {
            let bonds: Vec<(u32, u32)> = raw.into_iter().map(|(a, b)| (a % n as u32, b % n as u32)).collect();
            let f = fragments(n, bonds.iter().copied());
            // Reference: flood fill.
            let mut label = vec![u32::MAX; n];
            let mut next = 0;
            for s in 0..n {
                if label[s] != u32::MAX { continue; }
                let mut stack = vec![s];
                label[s] = next;
                while let Some(v) = stack.pop() {
                    for &(a, b) in &bonds {
                        for (p, q) in [(a, b), (b, a)] {
                            if p as usize == v && label[q as usize] == u32::MAX {
                                label[q as usize] = next;
                                stack.push(q as usize);
                            }
                        }
                    }
                }
                next += 1;
            }
            prop_assert_eq!(&f, &label);
            // Any permutation of the bonds gives the same labels.
            let mut perm = bonds.clone();
            let len = perm.len();
            for i in 0..len {
                perm.swap(i, (seed as usize * 7 + i * 13) % len);
            }
            prop_assert_eq!(fragments(n, perm), f);
        }
    }

    #[test]
    fn first_fracture_needs_two_big_fragments() {
        // Grain 0: a 4x1x1 bar (blocks 0-3); grain 1: a bar of 4 (blocks 4-7). Volumes 1 each.
        let grain = vec![0, 0, 0, 0, 1, 1, 1, 1];
        let vol = vec![1.0; 8];
        let all = [(0, 1), (1, 2), (2, 3), (4, 5), (5, 6), (6, 7)];
        // t=1: grain 1 loses an end block (25 %, counts at 10 %, not at 30 %);
        // t=2: grain 0 splits in halves (two 50 % pieces).
        let breaks = [brk(1.0, 6, 7), brk(2.0, 1, 2)];
        let broken: Vec<_> = breaks.iter().map(|b| (b.block_a, b.block_b)).collect();
        let intact: Vec<_> = all.iter().copied().filter(|p| !broken.contains(p)).collect();
        let at10 = first_fractured_grain(&grain, &vol, intact.clone(), &breaks, 0.10).unwrap();
        assert_eq!((at10.grain, at10.time_s, at10.break_index), (1, 1.0, 0));
        assert_eq!(at10.fragments.fragments.len(), 2);
        let at30 = first_fractured_grain(&grain, &vol, intact.clone(), &breaks, 0.30).unwrap();
        assert_eq!((at30.grain, at30.time_s, at30.break_index), (0, 2.0, 1));
        assert!(first_fractured_grain(&grain, &vol, intact.clone(), &breaks, 0.6).is_none());
        assert!(first_fractured_grain(&grain, &vol, all, &[], 0.1).is_none());
    }

    #[test]
    fn first_fracture_judges_whole_steps_and_survives_later_shattering() {
        // One grain, bar of 10 blocks. t=1: two breaks in the same step cut off blocks 0 and 9
        // (10 % each): judged together -> fractured at the step, index of its last break.
        // Later everything shatters into single blocks (none >= 20 %), which must not hide
        // the earlier fracture at 20 % threshold: t=1 pieces are 10/80/10 %, no; t=2 cut 4-5
        // gives 10/40/40/10 -> fractured at t=2; t=3 all broken.
        let grain = vec![0; 10];
        let vol = vec![1.0; 10];
        let mut breaks = vec![brk(1.0, 0, 1), brk(1.0, 8, 9), brk(2.0, 4, 5)];
        for i in [1, 2, 3, 5, 6, 7] {
            breaks.push(brk(3.0, i, i + 1));
        }
        let at10 = first_fractured_grain(&grain, &vol, Vec::<(u32, u32)>::new(), &breaks, 0.10).unwrap();
        assert_eq!((at10.time_s, at10.break_index), (1.0, 1));
        let at20 = first_fractured_grain(&grain, &vol, Vec::<(u32, u32)>::new(), &breaks, 0.20).unwrap();
        assert_eq!((at20.time_s, at20.break_index), (2.0, 2));
        let sizes: Vec<_> = at20.fragments.fragments.iter().map(|f| f.block_count).collect();
        assert_eq!(sizes, vec![1, 4, 4, 1]);
    }

    #[test]
    fn grains_split_from_the_start_are_skipped() {
        // Grain 0 has two unbonded halves from the start; grain 1 splits at t=5.
        let grain = vec![0, 0, 1, 1];
        let vol = vec![1.0; 4];
        let breaks = [brk(5.0, 2, 3)];
        let first = first_fractured_grain(&grain, &vol, Vec::<(u32, u32)>::new(), &breaks, 0.1).unwrap();
        assert_eq!((first.grain, first.time_s), (1, 5.0));
    }

    #[test]
    fn slope_fit_recovers_a_known_line() {
        let xs: Vec<f64> = (0..50).map(|i| 1e-8 * i as f64 + 3e-9 * ((i * 7) % 5) as f64).collect();
        let ys: Vec<f64> = xs.iter().map(|x| 250.0 * x + 1e-4).collect();
        let fit = least_squares_line(&xs, &ys).unwrap();
        assert!((fit.slope - 250.0).abs() < 1e-6, "{fit:?}");
        assert!((fit.intercept - 1e-4).abs() < 1e-15);
        assert!((fit.r_squared - 1.0).abs() < 1e-12);
        // Noise symmetric about the line at each x (pairs of points) leaves the slope alone.
        let xs2: Vec<f64> = (0..50).map(|i| 1e-8 * (i / 2) as f64).collect();
        let pairs: Vec<f64> =
            xs2.iter().enumerate().map(|(i, x)| 90.0 * x + if i % 2 == 0 { 1e-7 } else { -1e-7 }).collect();
        let fit2 = least_squares_line(&xs2, &pairs).unwrap();
        assert!((fit2.slope - 90.0).abs() < 1e-9 * 90.0, "{fit2:?}");
        assert!(fit2.r_squared < 1.0);
        assert!(least_squares_line(&[1.0], &[2.0]).is_none());
        assert!(least_squares_line(&[1.0, 1.0], &[2.0, 3.0]).is_none());
    }

    #[test]
    fn breakage_energy_uses_net_work_after_fracture_starts() {
        // Before t = 1: elastic loading (work grows, no area). After: net work = 400 N/m × area
        // + offset, with slip = 30 % of the boundary work.
        let mut samples = Vec::new();
        for i in 0..100 {
            let t = i as f64 * 0.02;
            let area = if t < 1.0 { 0.0 } else { 1e-9 * (t - 1.0) * 100.0 };
            let net = if t < 1.0 { 1e-6 * t } else { 1e-6 + 400.0 * area };
            samples.push(EnergySample {
                time_s: t,
                boundary_work_j: net / 0.7,
                slip_j: 0.3 * net / 0.7,
                new_area_m2: area,
            });
        }
        let fit = breakage_energy_fit(&samples, 1.0).unwrap();
        assert!((fit.slope - 400.0).abs() < 1e-6, "{fit:?}");
        assert!((breakage_energy_n_per_m(&samples, 1.0).unwrap() - 400.0).abs() < 1e-6);
        assert_eq!(fit.samples, 49, "samples at t >= 1 with new area");
        let last = samples.last().unwrap();
        assert!((slip_fraction(last.slip_j, last.boundary_work_j).unwrap() - 0.3).abs() < 1e-12);
        assert!(slip_fraction(1.0, 0.0).is_none());
        assert!(breakage_energy_n_per_m(&samples[..10], 0.0).is_none(), "no fracture, no breakage energy");
        assert!((new_surface_area_m2(&[brk(0.0, 0, 1), brk(0.0, 1, 2)]) - 4e-9).abs() < 1e-24);
    }

    #[test]
    fn hiramatsu_oka_and_loading_distance() {
        assert!((hiramatsu_oka_stress_pa(100.0, 1e-3) - 9e7).abs() < 1e-6);
        let c = |z: f64, nz: f64| GrainContact {
            point: Point3::new(0.3, -0.2, z),
            outward_normal: Vector3::new(0.2, 0.0, nz),
        };
        // Upper at z = 0.9, 1.1 (mean 1.0); lower at 0.1, 0.2, 0.3 (mean 0.2); a side contact
        // (mould) ignored.
        let contacts = [c(0.9, 1.0), c(1.1, 0.8), c(0.1, -1.0), c(0.2, -0.9), c(0.3, -0.7), c(0.5, 0.1)];
        let d = loading_distance(&contacts);
        assert_eq!((d.upper_contacts, d.lower_contacts), (2, 3));
        assert!((d.distance_m.unwrap() - 0.8).abs() < 1e-12);
        // Equals the mean over upper–lower pairs.
        let mut s = 0.0_f64;
        for u in [0.9, 1.1] {
            for l in [0.1, 0.2, 0.3] {
                s += u - l;
            }
        }
        assert!((s / 6.0 - 0.8).abs() < 1e-12);
        assert!(loading_distance(&contacts[..2]).distance_m.is_none());
    }

    #[test]
    fn contacts_with_other_grains_counts_both_sides() {
        let counts = contacts_with_other_grains(3, [(0, 1), (1, 1), (1, 2), (2, 0), (0, 9)]);
        assert_eq!(counts, vec![3, 2, 2]);
    }

    #[test]
    fn fracture_log_summarises_a_run() {
        // One grain: a bar of 10 blocks (volume 1 each) loaded until it snaps in the middle at
        // t = 1 after chipping an end at t = 0.5; net work grows by 300 N/m of new area after.
        let grain = vec![0; 10];
        let vol = vec![1.0; 10];
        let mut log = FractureLog::new();
        let mut t = 0.0;
        let mut work = 0.0;
        let mut breaks_left = vec![brk(0.5, 0, 1), brk(1.0, 4, 5), brk(1.2, 6, 7), brk(1.4, 7, 8)];
        breaks_left.reverse();
        for _ in 0..200 {
            t += 0.01;
            while breaks_left.last().is_some_and(|b| b.time_s <= t + 1e-12) {
                let area_before = log.new_area_m2();
                let b = breaks_left.pop().unwrap();
                log.record_break(b);
                if b.time_s >= 1.0 {
                    work += 300.0 * (log.new_area_m2() - area_before);
                }
            }
            if t < 1.0 {
                work += 1e-9; // elastic loading before the main fracture
            }
            log.record_sample(t, work / 0.75, 0.25 * work / 0.75);
        }
        let intact: Vec<(u32, u32)> = (0..9).map(|i| (i, i + 1)).filter(|&(a, _)| ![0, 4, 6, 7].contains(&a)).collect();
        let s = log.summary(&grain, &vol, intact, DEFAULT_MIN_FRAGMENT_FRACTION);
        assert_eq!((s.bonds_broken, s.broken_in_tension, s.broken_in_shear), (4, 4, 0));
        assert!((s.new_surface_area_m2 - 8e-9).abs() < 1e-22);
        let first = s.first_fractured_grain.as_ref().unwrap();
        // The chip at t = 0.5 is 10 %: already two fragments ≥ 10 % (10 % and 90 %).
        assert_eq!((first.grain, first.time_s, first.bonds_broken_by_then), (0, 0.5, 1));
        assert_eq!(first.fragment_volume_fractions, vec![0.1, 0.9]);
        assert_eq!(s.fracture_start_rule, "first_fractured_grain");
        assert_eq!(s.grains[0].fragments, 5);
        assert_eq!(s.grains[0].fragment_volumes_m3, vec![1.0, 4.0, 2.0, 1.0, 2.0]);
        assert!((s.slip_fraction.unwrap() - 0.25).abs() < 1e-12);
        // Fitted from t = 0.5: the chip adds area without the 300 N/m work, so use a strict
        // threshold to fit from the big break instead.
        let s2 =
            log.summary(&grain, &vol, (0..9).map(|i| (i, i + 1)).filter(|&(a, _)| ![0, 4, 6, 7].contains(&a)), 0.3);
        assert_eq!(s2.first_fractured_grain.as_ref().unwrap().time_s, 1.0);
        let be = s2.breakage_energy_n_per_m.unwrap();
        assert!((be - 300.0).abs() / 300.0 < 1e-9, "{be}");
        assert!((s2.breakage_energy_fit_r_squared.unwrap() - 1.0).abs() < 1e-9);
        assert_eq!(s2.breakage_energy_warning, None, "a clean line is a breakage energy");
        let json = serde_json::to_string(&s2).unwrap();
        assert!(json.contains("\"breakage_energy_n_per_m\""));
    }

    #[test]
    fn breakage_energy_fit_that_explains_nothing_is_flagged() {
        // net work flat and noisy while new area grows (fragments sliding after a split)
        let xs: Vec<f64> = (1..=20).map(|i| i as f64 * 1e-7).collect();
        let ys: Vec<f64> = (1..=20).map(|i| 1e-3 + if i % 2 == 0 { 1e-5 } else { -1e-5 }).collect();
        let fit = least_squares_line(&xs, &ys).unwrap();
        assert!(fit.r_squared < MIN_BREAKAGE_FIT_R_SQUARED, "{fit:?}");
        let w = breakage_fit_warning(&fit).expect("flagged");
        assert!(w.contains("not meaningful") && w.contains("R²"), "{w}");
        let line: Vec<f64> = xs.iter().map(|x| 300.0 * x + 1e-3).collect();
        assert_eq!(breakage_fit_warning(&least_squares_line(&xs, &line).unwrap()), None);
    }

    #[test]
    fn negative_breakage_energy_with_a_good_fit_is_flagged() {
        // net work falling along a clean line while new surface grows (the unscaled cube stopped
        // just after its peak: −3,257 N/m at R² 0.95 went out unflagged)
        let xs: Vec<f64> = (1..=20).map(|i| i as f64 * 1e-7).collect();
        let falling: Vec<f64> = xs.iter().map(|x| 1e-3 - 3000.0 * x).collect();
        let fit = least_squares_line(&xs, &falling).unwrap();
        assert!(fit.r_squared > 0.99 && fit.slope < 0.0, "{fit:?}");
        let w = breakage_fit_warning(&fit).expect("flagged");
        assert!(w.contains("not meaningful") && w.contains("slope ≤ 0"), "{w}");
        // flat: zero slope is no breakage energy either
        let flat = vec![1e-3; xs.len()];
        assert!(breakage_fit_warning(&least_squares_line(&xs, &flat).unwrap()).is_some());
    }
}
