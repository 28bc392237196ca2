//! The whole segmentation, step by step, as the paper did it in Avizo: diffusion → edge check
//! → threshold → clean-up → distance → h-maxima markers → watershed → measurements → checks.
//! Collects per-step wall time, CPU time and peak memory (VmHWM), and warnings.

use crate::diffusion::{anisotropic_diffusion, DiffusionParams, DiffusionReport};
use crate::distance::distance_transform;
use crate::edge_check::{edge_shift, EdgeCheck};
use crate::error::{invalid, Result, SegmentError};
use crate::grid::{contiguous, to_array, Connectivity, Dims, Grey};
use crate::measure::measure_grains;
use crate::morphology::{fill_cavities, h_maxima_markers, remove_specks};
use crate::threshold::{binarize, choose_threshold, ThresholdMode, ThresholdResult};
use crate::watershed::watershed_from_markers;
use bbm_contracts::segment::{CleanupRecord, GrainRecord, StepRecord, WarningRecord};
use bbm_volume::{Origin, Spacing};
use ndarray::{Array3, ArrayView3};
use rand::{Rng, SeedableRng};
use std::time::Instant;

/// Convexity below which a grain is reported as far from convex.
pub const CONVEXITY_WARN: f32 = 0.75;

/// Every parameter of the segmentation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentParams {
    pub diffusion: DiffusionParams,
    pub threshold: ThresholdMode,
    /// Fill air cavities enclosed in sand.
    pub fill_cavities: bool,
    /// Sand components smaller than this are removed (voxels).
    pub min_voxels: u64,
    /// h of the h-maxima markers, in voxels (Avizo's "marker extent"); > 0.
    pub marker_h: f32,
    /// Watershed flooding connectivity.
    pub connectivity: Connectivity,
    /// Run the ambiguity checks (second h/2 marker pass and convexity sampling).
    pub checks: bool,
}

impl Default for SegmentParams {
    fn default() -> Self {
        SegmentParams {
            diffusion: DiffusionParams::default(),
            threshold: ThresholdMode::Auto,
            fill_cavities: true,
            min_voxels: 100,
            marker_h: 2.0,
            connectivity: Connectivity::Six,
            checks: true,
        }
    }
}

impl SegmentParams {
    /// Refuse nonsensical values before any work is done.
    pub fn validate(&self) -> Result<()> {
        if !(self.marker_h.is_finite() && self.marker_h > 0.0) {
            return Err(invalid("marker_h", self.marker_h, "h of the h-maxima must be a positive number of voxels"));
        }
        if let ThresholdMode::Range { lo, hi } = self.threshold {
            if !(lo.is_finite() && hi.is_finite()) || lo > hi {
                return Err(invalid("threshold", format!("{lo}:{hi}"), "give finite LO:HI with LO <= HI"));
            }
        }
        let dt = self.diffusion.dt;
        if !(dt > 0.0 && dt <= crate::diffusion::MAX_DT) {
            return Err(invalid("dt", dt, format!("must be in (0, {}]", crate::diffusion::MAX_DT)));
        }
        if let Some(k) = self.diffusion.conductance {
            if !(k.is_finite() && k > 0.0) {
                return Err(invalid("conductance", k, "must be a positive grey-value difference"));
            }
        }
        Ok(())
    }
}

/// Receives progress and, if it asks for them, the intermediate volumes (each is dropped
/// right after the call, so writing it there keeps peak memory low).
pub trait Observer {
    /// Step `index` of `total` is starting.
    fn step(&mut self, _name: &str, _index: usize, _total: usize) {}
    /// Whether to call the intermediate hooks.
    fn wants_intermediates(&self) -> bool {
        false
    }
    fn filtered(&mut self, _v: ArrayView3<f32>) -> std::result::Result<(), String> {
        Ok(())
    }
    fn binary(&mut self, _v: ArrayView3<u8>) -> std::result::Result<(), String> {
        Ok(())
    }
    fn distance(&mut self, _v: ArrayView3<f32>) -> std::result::Result<(), String> {
        Ok(())
    }
}

/// An observer that does nothing.
pub struct Silent;
impl Observer for Silent {}

/// Everything the run found besides the labels.
#[derive(Debug, Clone)]
pub struct PipelineReport {
    pub diffusion: DiffusionReport,
    pub threshold: ThresholdResult,
    pub sand_fraction: f64,
    pub edge: EdgeCheck,
    pub cleanup: CleanupRecord,
    pub markers: u32,
    pub grains: Vec<GrainRecord>,
    pub steps: Vec<StepRecord>,
    pub total_wall_s: f64,
    pub peak_rss_mib: f64,
    pub warnings: Vec<WarningRecord>,
}

/// Labels (0 = air, 1..=n grains) and the report.
#[derive(Debug, Clone)]
pub struct SegmentOutput {
    pub labels: Array3<u32>,
    pub n_grains: u32,
    pub report: PipelineReport,
}

/// Peak resident set size of this process (VmHWM of /proc/self/status), MiB; 0 if unknown.
pub fn peak_rss_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines().find(|l| l.starts_with("VmHWM:")).and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map(|kb| kb / 1024.0)
        .unwrap_or(0.0)
}

/// CPU time (user + system, all threads) of this process, seconds; 0 if unknown.
/// Read from /proc/self/stat, in clock ticks of 1/100 s (the Linux USER_HZ).
pub fn process_cpu_s() -> f64 {
    std::fs::read_to_string("/proc/self/stat")
        .ok()
        .and_then(|s| {
            let rest = &s[s.rfind(')')? + 2..];
            let f: Vec<&str> = rest.split_whitespace().collect();
            let u: f64 = f.get(11)?.parse().ok()?;
            let k: f64 = f.get(12)?.parse().ok()?;
            Some((u + k) / 100.0)
        })
        .unwrap_or(0.0)
}

struct Timer {
    steps: Vec<StepRecord>,
    t: Instant,
    c: f64,
}

impl Timer {
    fn new() -> Self {
        Timer { steps: Vec::new(), t: Instant::now(), c: process_cpu_s() }
    }
    fn lap(&mut self, name: &str) {
        let c = process_cpu_s();
        self.steps.push(StepRecord {
            name: name.into(),
            wall_s: self.t.elapsed().as_secs_f64(),
            cpu_s: c - self.c,
            peak_rss_mib: peak_rss_mib(),
        });
        self.t = Instant::now();
        self.c = c;
    }
}

/// Names of the steps, in order (for progress bars).
pub const STEPS: [&str; 9] =
    ["diffusion", "threshold", "edge_check", "cleanup", "distance", "markers", "watershed", "measure", "checks"];

/// Run the whole segmentation on a grey volume.
pub fn segment<T: Grey>(
    input: ArrayView3<T>,
    spacing: Spacing,
    origin: Origin,
    params: &SegmentParams,
    obs: &mut dyn Observer,
) -> Result<SegmentOutput> {
    run(Input::View(input), spacing, origin, params, obs)
}

/// As [`segment`], taking ownership of the input so that it is freed right after the edge
/// check (it is not needed afterwards): lower peak memory for the binary.
pub fn segment_owned<T: Grey>(
    input: Array3<T>,
    spacing: Spacing,
    origin: Origin,
    params: &SegmentParams,
    obs: &mut dyn Observer,
) -> Result<SegmentOutput> {
    run(Input::Owned(input), spacing, origin, params, obs)
}

enum Input<'a, T> {
    View(ArrayView3<'a, T>),
    Owned(Array3<T>),
}

impl<T> Input<'_, T> {
    fn view(&self) -> ArrayView3<'_, T> {
        match self {
            Input::View(v) => v.view(),
            Input::Owned(a) => a.view(),
        }
    }
}

fn run<T: Grey>(
    input: Input<'_, T>,
    spacing: Spacing,
    origin: Origin,
    params: &SegmentParams,
    obs: &mut dyn Observer,
) -> Result<SegmentOutput> {
    params.validate()?;
    let dims = Dims::of(&input.view());
    if dims.is_empty() {
        return Err(SegmentError::EmptyVolume(dims.shape()));
    }
    let out_err =
        |e: String| SegmentError::InvalidParameter { name: "output", value: "intermediate".into(), reason: e };
    let total_t = Instant::now();
    let mut timer = Timer::new();
    let n_steps = if params.checks { STEPS.len() } else { STEPS.len() - 1 };

    obs.step(STEPS[0], 0, n_steps);
    let (filtered, diff) = anisotropic_diffusion(input.view(), &params.diffusion)?;
    timer.lap(STEPS[0]);

    obs.step(STEPS[1], 1, n_steps);
    let fslice = filtered.as_slice().expect("owned standard layout");
    let mut thr = choose_threshold(fslice, params.threshold)?;
    let mut mold = None;
    if thr.phases == 3 && thr.thresholds.len() == 2 {
        let (zone, core) = crate::threshold::mold_zone(fslice, dims, thr.thresholds[0], thr.thresholds[1]);
        if let Some(core) = core {
            thr.mold_level = Some(0.5 * (core + thr.sand_mean));
            mold = Some(zone);
        }
    }
    let mut mask = binarize(fslice, &thr, mold.as_deref())?;
    let sand = mask.iter().map(|&b| b as u64).sum::<u64>();
    let sand_fraction = sand as f64 / dims.len() as f64;
    timer.lap(STEPS[1]);

    obs.step(STEPS[2], 2, n_steps);
    let edge = {
        let v = input.view();
        let raw = contiguous(&v);
        edge_shift(&raw, fslice, dims, thr.mid_level, mold.as_deref())
    };
    drop(input);
    if obs.wants_intermediates() {
        obs.filtered(filtered.view()).map_err(out_err)?;
    }
    drop(filtered);
    drop(mold);
    timer.lap(STEPS[2]);

    obs.step(STEPS[3], 3, n_steps);
    let filled = if params.fill_cavities { fill_cavities(&mut mask, dims) } else { 0 };
    let specks = remove_specks(&mut mask, dims, params.min_voxels, Connectivity::TwentySix);
    if specks.removed == specks.components {
        return Err(SegmentError::NoGrain { min_voxels: params.min_voxels, largest: specks.largest });
    }
    if mask.iter().all(|&b| b != 0) {
        return Err(SegmentError::AllSand { lo: thr.sand_lo, hi: thr.sand_hi });
    }
    let cleanup = CleanupRecord {
        cavity_voxels_filled: filled,
        components: specks.components,
        specks_removed: specks.removed,
        speck_voxels_removed: specks.removed_voxels,
    };
    timer.lap(STEPS[3]);

    obs.step(STEPS[4], 4, n_steps);
    let dist = distance_transform(&mask, dims, spacing);
    if obs.wants_intermediates() {
        obs.binary(to_array(dims, mask).view()).map_err(out_err)?;
    } else {
        drop(mask);
    }
    let d = dist.as_slice().expect("owned standard layout");
    timer.lap(STEPS[4]);

    obs.step(STEPS[5], 5, n_steps);
    let markers = h_maxima_markers(d, dims, params.marker_h);
    let n = markers.count;
    let mut labels = markers.labels;
    timer.lap(STEPS[5]);

    obs.step(STEPS[6], 6, n_steps);
    watershed_from_markers(d, dims, &mut labels, params.connectivity);
    timer.lap(STEPS[6]);

    obs.step(STEPS[7], 7, n_steps);
    let mut grains = measure_grains(&labels, dims, n, spacing, origin, Some(d));
    timer.lap(STEPS[7]);

    let mut warnings = Vec::new();
    if edge.p95_shift_vox > 0.5 {
        warnings.push(WarningRecord {
            kind: "edge-shift".into(),
            label: None,
            message: format!(
                "filtering moved the material boundary by {:.2} voxel (95th percentile) > 0.5: use fewer --iterations or a smaller --conductance",
                edge.p95_shift_vox
            ),
        });
    }
    if obs.wants_intermediates() {
        obs.distance(dist.view()).map_err(out_err)?;
    }
    if params.checks {
        obs.step(STEPS[8], 8, n_steps);
        let mut d = dist.into_raw_vec_and_offset().0;
        warnings.extend(ambiguity_warnings(&mut d, &labels, dims, params.marker_h, &mut grains));
        timer.lap(STEPS[8]);
    } else {
        drop(dist);
    }
    Ok(SegmentOutput {
        labels: to_array(dims, labels),
        n_grains: n,
        report: PipelineReport {
            diffusion: diff,
            threshold: thr,
            sand_fraction,
            edge,
            cleanup,
            markers: n,
            grains,
            steps: timer.steps,
            total_wall_s: total_t.elapsed().as_secs_f64(),
            peak_rss_mib: peak_rss_mib(),
            warnings,
        },
    })
}

/// Sampled-chord convexity of one grain: the fraction of random voxel pairs (drawn in its
/// bounding box, seeded by the label) whose segment, probed at 7 interior points, stays in
/// the grain. A convex digital shape scores ≈ 1; two grains merged through a neck ≈ 0.6–0.8.
pub fn convexity(labels: &[u32], dims: Dims, g: &GrainRecord, pairs: usize) -> f32 {
    let l = g.label;
    let lo = g.bbox_min_xyz;
    let hi = g.bbox_max_xyz;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0xc0ffee ^ l as u64);
    let draw = |rng: &mut rand_chacha::ChaCha8Rng| -> Option<[f64; 3]> {
        for _ in 0..200 {
            let p = [0, 1, 2].map(|k| rng.gen_range(lo[k]..=hi[k]));
            if labels[dims.idx(p[2] as usize, p[1] as usize, p[0] as usize)] == l {
                return Some(p.map(|v| v as f64));
            }
        }
        None
    };
    let (mut inside, mut total) = (0usize, 0usize);
    for _ in 0..pairs {
        let (Some(a), Some(b)) = (draw(&mut rng), draw(&mut rng)) else { break };
        total += 1;
        let ok = (1..=7).all(|k| {
            let t = k as f64 / 8.0;
            let p = [0, 1, 2].map(|c| (a[c] + t * (b[c] - a[c])).round() as usize);
            labels[dims.idx(p[2], p[1], p[0])] == l
        });
        inside += ok as usize;
    }
    if total == 0 {
        1.0
    } else {
        inside as f32 / total as f32
    }
}

/// Warnings for ambiguous markers: (1) a label holding two or more h/2-maxima of the distance
/// map whose peaks are each at least half the label's inscribed radius ("two strong maxima
/// under one label", a grain pair close to the merge boundary); (2) a label whose
/// [`convexity`] is below [`CONVEXITY_WARN`]. Fills `grains[..].convexity`.
///
/// To keep the cost low, the h/2 pass runs on the distance map masked (in place: `d` is
/// overwritten) to the voxels of each label deeper than half its inscribed radius minus
/// h/2: two strong maxima joined only through shallower voxels dip by more than h/2 anyway,
/// so the strong h/2-maxima are the same as on the whole map.
pub fn ambiguity_warnings(
    d: &mut [f32],
    labels: &[u32],
    dims: Dims,
    h: f32,
    grains: &mut [GrainRecord],
) -> Vec<WarningRecord> {
    use rayon::prelude::*;
    let mut w = Vec::new();
    let floor: Vec<f32> =
        std::iter::once(f32::INFINITY).chain(grains.iter().map(|g| 0.5 * g.max_distance_vox - 0.5 * h)).collect();
    d.par_iter_mut().zip(labels.par_iter()).with_min_len(1 << 16).for_each(|(v, &l)| {
        if (l as usize) < floor.len() && *v < floor[l as usize] {
            *v = 0.0;
        }
    });
    let (rec, half) = crate::morphology::h_maxima_components(d, dims, 0.5 * h);
    let mut strong: Vec<Vec<f32>> = vec![Vec::new(); grains.len() + 1];
    for i in crate::morphology::first_voxels(&half, dims) {
        let l = labels[i] as usize;
        if l == 0 || l > grains.len() {
            continue;
        }
        let peak = rec[i] + 0.5 * h;
        if peak >= 0.5 * grains[l - 1].max_distance_vox {
            strong[l].push(peak);
        }
    }
    drop(rec);
    for g in grains.iter_mut() {
        let s = &strong[g.label as usize];
        if s.len() >= 2 {
            w.push(WarningRecord {
                kind: "two-maxima".into(),
                label: Some(g.label),
                message: format!(
                    "grain {} holds {} distance maxima deeper than h/2 = {:.2} voxels (peaks {:?} voxels): it may be grains merged at a wide contact; try a smaller --marker-h",
                    g.label,
                    s.len(),
                    0.5 * h,
                    s.iter().map(|v| (v * 100.0).round() / 100.0).collect::<Vec<_>>()
                ),
            });
        }
        g.convexity = convexity(labels, dims, g, 96);
        if g.convexity < CONVEXITY_WARN {
            w.push(WarningRecord {
                kind: "non-convex".into(),
                label: Some(g.label),
                message: format!(
                    "grain {} is far from convex (chord convexity {:.2} < {CONVEXITY_WARN}): it may be two grains merged, or a grain split badly",
                    g.label, g.convexity
                ),
            });
        }
    }
    w
}
