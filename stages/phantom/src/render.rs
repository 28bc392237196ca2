//! Rendering a scene like a scan: truth labels by voxel-centre test, partial-volume grey
//! values by supersampling boundary voxels, separable Gaussian point spread, and additive
//! Gaussian (optionally Poisson) noise, quantised to 16 bits.
//!
//! Determinism: every voxel value is a function of the scene alone, the blur is a fixed
//! sequence of passes, and the noise of slice z comes from its own ChaCha8 stream
//! (`seed`, stream z), so the same seed gives the same bytes for any thread count.

use crate::geom::{self, Aabb, V3};
use crate::shape::{Class, Shape};
use crate::PhantomError;
use bbm_volume::{Origin, Spacing, Volume};
use ndarray::{Array3, ArrayViewMut2, Axis};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

/// Largest volume rendered (voxels): 1024³.
pub const MAX_VOXELS: usize = 1 << 30;

/// 16-bit grey values of the three materials before blur and noise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GreyLevels {
    pub air: f64,
    pub acrylic: f64,
    pub quartz: f64,
}

impl Default for GreyLevels {
    /// Air 12000, acrylic 22000, quartz 36000: contrast 24000 leaves room for noise
    /// down to SNR ≈ 3 before clipping at 0 or 65535.
    fn default() -> Self {
        GreyLevels { air: 12000.0, acrylic: 22000.0, quartz: 36000.0 }
    }
}

/// How the scan is simulated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScanParams {
    pub grey: GreyLevels,
    /// (quartz − air) / noise σ; `f64::INFINITY` for no noise.
    pub snr: f64,
    /// Gaussian point-spread σ in voxels (0 = none).
    pub blur_sigma_vox: f64,
    /// Signal-dependent (Poisson) noise instead of additive Gaussian, with the same σ at quartz.
    pub poisson: bool,
    /// Sub-samples per axis in boundary voxels (4 → 64 sub-samples).
    pub supersample: usize,
    pub seed: u64,
}

impl Default for ScanParams {
    fn default() -> Self {
        ScanParams {
            grey: GreyLevels::default(),
            snr: 10.0,
            blur_sigma_vox: 1.0,
            poisson: false,
            supersample: 4,
            seed: 1,
        }
    }
}

impl ScanParams {
    /// Noise σ in grey levels at the quartz level.
    pub fn noise_sigma(&self) -> f64 {
        (self.grey.quartz - self.grey.air) / self.snr
    }
}

/// The voxel grid: isotropic voxels, `origin_um` is the centre of voxel (0, 0, 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    /// (nz, ny, nx)
    pub shape_zyx: [usize; 3],
    pub voxel_um: f64,
    /// Centre of voxel (0,0,0), (x, y, z) µm.
    pub origin_um: V3,
}

impl Grid {
    /// The smallest grid covering `bbox` plus `margin_vox` voxels on every side.
    pub fn around(bbox: &Aabb, voxel_um: f64, margin_vox: usize) -> Grid {
        let n: [usize; 3] =
            std::array::from_fn(|i| ((bbox.max[i] - bbox.min[i]) / voxel_um).ceil() as usize + 2 * margin_vox);
        // Centre the box in the grid.
        let origin_um: V3 = std::array::from_fn(|i| {
            let mid = 0.5 * (bbox.max[i] + bbox.min[i]);
            mid - 0.5 * (n[i] as f64 - 1.0) * voxel_um
        });
        Grid { shape_zyx: [n[2], n[1], n[0]], voxel_um, origin_um }
    }

    pub fn len(&self) -> usize {
        self.shape_zyx.iter().product()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn spacing(&self) -> Spacing {
        Spacing::isotropic(self.voxel_um)
    }

    pub fn origin(&self) -> Origin {
        Origin { x_um: self.origin_um[0], y_um: self.origin_um[1], z_um: self.origin_um[2] }
    }

    /// Centre of voxel (z, y, x), µm.
    #[inline]
    pub fn center(&self, z: usize, y: usize, x: usize) -> V3 {
        [
            self.origin_um[0] + x as f64 * self.voxel_um,
            self.origin_um[1] + y as f64 * self.voxel_um,
            self.origin_um[2] + z as f64 * self.voxel_um,
        ]
    }

    /// Physical extent covered by the voxels (outer faces), µm.
    pub fn bounds(&self) -> Aabb {
        let h = 0.5 * self.voxel_um;
        let [nz, ny, nx] = self.shape_zyx;
        Aabb {
            min: geom::sub(self.origin_um, [h; 3]),
            max: geom::add(self.center(nz.saturating_sub(1), ny.saturating_sub(1), nx.saturating_sub(1)), [h; 3]),
        }
    }

    /// Error when the grid is empty or too large to render.
    pub fn check(&self) -> Result<(), PhantomError> {
        let [nz, ny, nx] = self.shape_zyx;
        let n = nx.checked_mul(ny).and_then(|v| v.checked_mul(nz)).unwrap_or(usize::MAX);
        if n > MAX_VOXELS {
            return Err(PhantomError::TooLarge { nx, ny, nz, limit: MAX_VOXELS });
        }
        if n == 0 {
            return Err(PhantomError::InvalidParameter {
                name: "grid",
                value: format!("{nx}x{ny}x{nz}"),
                why: "the volume has no voxels".into(),
            });
        }
        Ok(())
    }
}

/// Acrylic parts of a column: a tube along z with pistons (plates) closing it below and above.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mold {
    /// Axis position (x, y), µm.
    pub axis_xy_um: [f64; 2],
    pub inner_radius_um: f64,
    pub outer_radius_um: f64,
    /// Top face of the bottom piston (z, µm); acrylic fills the bore below it.
    pub bottom_plate_z_um: f64,
    /// Bottom face of the top piston (z, µm); acrylic fills the bore above it.
    pub top_plate_z_um: f64,
}

impl Mold {
    /// Conservative signed function of the acrylic (negative inside): |value| never exceeds
    /// the true distance, so it is safe for deciding which voxels need supersampling.
    #[inline]
    pub fn signed_um(&self, p: V3) -> f64 {
        let rho = ((p[0] - self.axis_xy_um[0]).powi(2) + (p[1] - self.axis_xy_um[1]).powi(2)).sqrt();
        let tube = (self.inner_radius_um - rho).max(rho - self.outer_radius_um);
        let bottom = (rho - self.outer_radius_um).max(p[2] - self.bottom_plate_z_um);
        let top = (rho - self.outer_radius_um).max(self.top_plate_z_um - p[2]);
        tube.min(bottom).min(top)
    }
}

/// What to render.
#[derive(Debug, Clone, Copy)]
pub struct RenderInput<'a> {
    pub grains: &'a [Shape],
    pub mold: Option<&'a Mold>,
    pub grid: Grid,
}

/// Rendered scan and truth.
#[derive(Debug, Clone)]
pub struct Rendered {
    /// 16-bit grey volume.
    pub grey: Volume<u16>,
    /// Labels: 0 air (and acrylic), i + 1 for `grains[i]`.
    pub truth: Volume<u32>,
}

/// Margin (µm) within which a voxel of `shape` gets supersampled: the voxel half-diagonal,
/// widened for shapes whose signed function is a radial (not Euclidean) distance. The radial
/// distance overstates the true one by 1/cos α (α: angle between normal and radius), and
/// 1.6 covers α up to 51°, well beyond the grains generated here.
fn boundary_margin(shape: &Shape, half_diag: f64) -> f64 {
    match shape {
        Shape::Sphere { .. } | Shape::Cube { .. } => half_diag,
        _ => 1.6 * half_diag,
    }
}

struct Candidate<'a> {
    shape: &'a Shape,
    label: u32,
    margin: f64,
    /// Voxel index range [x0, x1) where the shape may not be `Far` on this row.
    x0: usize,
    x1: usize,
    /// Voxel index range [d0, d1) where it is certainly `Deep`.
    d0: usize,
    d1: usize,
}

/// How a boundary voxel's sub-samples test one nearby grain.
enum Sub<'a> {
    Exact(&'a Shape),
    /// Signed value and gradient at the voxel centre.
    Linear(f64, V3),
}

/// Labels and noise-free, unblurred grey values (f32) of the scene.
pub fn render_clean(
    input: &RenderInput,
    params: &ScanParams,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<(Array3<f32>, Array3<u32>), PhantomError> {
    input.grid.check()?;
    if params.supersample == 0 || params.supersample > 16 {
        return Err(PhantomError::InvalidParameter {
            name: "supersample",
            value: params.supersample.to_string(),
            why: "must be between 1 and 16 sub-samples per axis".into(),
        });
    }
    let grid = input.grid;
    let [nz, ny, nx] = grid.shape_zyx;
    let dx = grid.voxel_um;
    let half_diag = 0.5 * 3f64.sqrt() * dx;
    let n_ss = params.supersample;
    let offsets: Vec<f64> = (0..n_ss).map(|k| ((k as f64 + 0.5) / n_ss as f64 - 0.5) * dx).collect();
    let inv_count = 1.0 / (n_ss * n_ss * n_ss) as f64;
    let eps = 1e-3 * dx;
    let g = params.grey;
    let grains: Vec<(usize, &Shape, f64, Aabb)> = input
        .grains
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let m = boundary_margin(s, half_diag);
            let b = s.bounding_box();
            (i, s, m, Aabb { min: geom::sub(b.min, [m + dx; 3]), max: geom::add(b.max, [m + dx; 3]) })
        })
        .collect();

    let mut grey = Array3::<f32>::zeros((nz, ny, nx));
    let mut labels = Array3::<u32>::zeros((nz, ny, nx));
    grey.axis_iter_mut(Axis(0))
        .into_par_iter()
        .zip(labels.axis_iter_mut(Axis(0)).into_par_iter())
        .enumerate()
        .for_each(|(z, (mut gs, mut ls))| {
            let zc = grid.center(z, 0, 0)[2];
            let slab: Vec<_> = grains.iter().filter(|c| c.3.min[2] <= zc && zc <= c.3.max[2]).collect();
            let mut row: Vec<Candidate> = Vec::new();
            let mut active: Vec<usize> = Vec::new();
            let mut subs: Vec<Sub> = Vec::new();
            let mut nears: Vec<(usize, f64)> = Vec::new();
            for y in 0..ny {
                let yc = grid.center(z, y, 0)[1];
                row.clear();
                for &&(i, s, m, b) in &slab {
                    if b.min[1] <= yc && yc <= b.max[1] {
                        let to_ix = |v: f64| ((v - grid.origin_um[0]) / dx).clamp(-1.0, nx as f64 + 1.0);
                        let (mut lo, mut hi) = (b.min[0], b.max[0]);
                        let (mut d0, mut d1) = (0usize, 0usize);
                        match s.row_span(yc, zc, m) {
                            None => {}
                            Some(span) => {
                                let Some((a, bb)) = span.near else { continue };
                                lo = lo.max(a - 1e-6);
                                hi = hi.min(bb + 1e-6);
                                if let Some((a, bb)) = span.deep {
                                    d0 = (to_ix(a + 1e-6).ceil().max(0.0)) as usize;
                                    d1 = ((to_ix(bb - 1e-6).floor() + 1.0).max(0.0)) as usize;
                                }
                            }
                        }
                        let x0 = to_ix(lo).ceil().max(0.0) as usize;
                        let x1 = (to_ix(hi).floor() + 1.0).clamp(0.0, nx as f64) as usize;
                        if x0 < x1 {
                            row.push(Candidate { shape: s, label: i as u32 + 1, margin: m, x0, x1, d0, d1 });
                        }
                    }
                }
                for x in 0..nx {
                    let p = grid.center(z, y, x);
                    active.clear();
                    active.extend((0..row.len()).filter(|&i| row[i].x0 <= x && x < row[i].x1));
                    let mut label = 0u32;
                    let mut best = f64::NAN; // gauge of `label`, computed lazily
                    let mut boundary = false;
                    let mut any_deep = false;
                    nears.clear();
                    for &ci in &active {
                        let c = &row[ci];
                        let cls = if c.d0 <= x && x < c.d1 { Class::Deep } else { c.shape.classify(p, c.margin) };
                        let (inside, gauge) = match cls {
                            Class::Deep => {
                                any_deep = true;
                                (true, f64::NAN)
                            }
                            Class::Far => (false, f64::NAN),
                            Class::Near { gauge, signed_um } => {
                                boundary = true;
                                nears.push((ci, signed_um));
                                (gauge < 0.0, gauge)
                            }
                        };
                        if inside {
                            if label == 0 {
                                label = c.label;
                                best = gauge;
                            } else {
                                // Overlap lens of two grains: the lower gauge wins.
                                if best.is_nan() {
                                    best = input.grains[label as usize - 1].gauge(p);
                                }
                                let gv = if gauge.is_nan() { c.shape.gauge(p) } else { gauge };
                                if gv < best {
                                    best = gv;
                                    label = c.label;
                                }
                            }
                        }
                    }
                    let mold_s = input.mold.map(|m| m.signed_um(p));
                    if let Some(s) = mold_s {
                        boundary |= s.abs() < half_diag;
                    }
                    let value = if !boundary {
                        if label > 0 {
                            g.quartz
                        } else if mold_s.is_some_and(|s| s < 0.0) {
                            g.acrylic
                        } else {
                            g.air
                        }
                    } else {
                        // Each nearby grain is tested exactly (sphere, cube: cheap) or through
                        // its tangent model s + ∇s·δ (ellipsoid, rough: error ~ δ²/2R, far
                        // below a sub-sample for grains tens of voxels across).
                        // A `Deep` grain covers the whole voxel; `Far` ones touch none of it.
                        subs.clear();
                        let mut all_quartz = any_deep;
                        for &(i, s0) in &nears {
                            if all_quartz {
                                break;
                            }
                            let c = &row[i];
                            match c.shape {
                                Shape::Sphere { .. } | Shape::Cube { .. } => subs.push(Sub::Exact(c.shape)),
                                _ => {
                                    let gr: V3 = std::array::from_fn(|k| {
                                        let mut q = p;
                                        q[k] += eps;
                                        (c.shape.signed_um(q) - s0) / eps
                                    });
                                    let reach = (gr[0].abs() + gr[1].abs() + gr[2].abs()) * 0.5 * dx;
                                    if s0 < -reach {
                                        all_quartz = true;
                                    } else if s0 <= reach {
                                        subs.push(Sub::Linear(s0, gr));
                                    }
                                }
                            }
                        }
                        let mold_near = mold_s.is_some_and(|s| s.abs() < half_diag);
                        let centre_acrylic = mold_s.is_some_and(|s| s < 0.0);
                        if all_quartz {
                            g.quartz
                        } else if subs.is_empty() && !mold_near {
                            if label > 0 {
                                g.quartz
                            } else if centre_acrylic {
                                g.acrylic
                            } else {
                                g.air
                            }
                        } else {
                            let (mut nq, mut na) = (0usize, 0usize);
                            for &oz in &offsets {
                                for &oy in &offsets {
                                    for &ox in &offsets {
                                        let d = [ox, oy, oz];
                                        let q = [p[0] + ox, p[1] + oy, p[2] + oz];
                                        let quartz = subs.iter().any(|s| match s {
                                            Sub::Exact(shape) => shape.contains(q),
                                            Sub::Linear(s0, gr) => s0 + geom::dot(*gr, d) < 0.0,
                                        });
                                        if quartz {
                                            nq += 1;
                                        } else if mold_near {
                                            if input.mold.is_some_and(|m| m.signed_um(q) < 0.0) {
                                                na += 1;
                                            }
                                        } else if centre_acrylic {
                                            na += 1;
                                        }
                                    }
                                }
                            }
                            let nair = n_ss * n_ss * n_ss - nq - na;
                            (nq as f64 * g.quartz + na as f64 * g.acrylic + nair as f64 * g.air) * inv_count
                        }
                    };
                    gs[[y, x]] = value as f32;
                    ls[[y, x]] = label;
                }
            }
            progress(1);
        });
    Ok((grey, labels))
}

/// Normalised Gaussian kernel of σ voxels, radius ⌈3σ⌉.
fn gaussian_kernel(sigma: f64) -> Vec<f32> {
    let r = (3.0 * sigma).ceil() as i64;
    let w: Vec<f64> = (-r..=r).map(|i| (-0.5 * (i as f64 / sigma).powi(2)).exp()).collect();
    let s: f64 = w.iter().sum();
    w.iter().map(|v| (v / s) as f32).collect()
}

/// Convolve one contiguous line in place with `k` (edges replicated).
fn convolve_line(line: &mut [f32], buf: &mut Vec<f32>, k: &[f32]) {
    let r = k.len() / 2;
    let n = line.len();
    buf.clear();
    buf.extend_from_slice(line);
    for (i, out) in line.iter_mut().enumerate() {
        let mut acc = 0.0f32;
        if i >= r && i + r < n {
            for (w, v) in k.iter().zip(&buf[i - r..=i + r]) {
                acc += w * v;
            }
        } else {
            for (j, &w) in k.iter().enumerate() {
                let idx = (i as i64 + j as i64 - r as i64).clamp(0, n as i64 - 1) as usize;
                acc += w * buf[idx];
            }
        }
        *out = acc;
    }
}

/// Blur a plane along its rows (axis 1, contiguous x).
fn blur_along_rows(mut plane: ArrayViewMut2<f32>, k: &[f32]) {
    let mut buf = Vec::new();
    let mut line = Vec::new();
    for mut row in plane.rows_mut() {
        if let Some(s) = row.as_slice_mut() {
            convolve_line(s, &mut buf, k);
        } else {
            line.clear();
            line.extend(row.iter().copied());
            convolve_line(&mut line, &mut buf, k);
            row.iter_mut().zip(&line).for_each(|(o, v)| *o = *v);
        }
    }
}

/// Blur a plane along axis 0 by combining whole rows (cache-friendly for y and z).
fn blur_across_rows(mut plane: ArrayViewMut2<f32>, k: &[f32]) {
    let (na, nx) = plane.dim();
    let r = (k.len() / 2) as i64;
    let buf: Vec<f32> = plane.iter().copied().collect(); // row-major (a, x)
    let mut acc = vec![0.0f32; nx];
    for a in 0..na {
        acc.fill(0.0);
        for (j, &w) in k.iter().enumerate() {
            let src = (a as i64 + j as i64 - r).clamp(0, na as i64 - 1) as usize;
            let src_row = &buf[src * nx..(src + 1) * nx];
            acc.iter_mut().zip(src_row).for_each(|(o, v)| *o += w * v);
        }
        let mut out = plane.row_mut(a);
        match out.as_slice_mut() {
            Some(o) => o.copy_from_slice(&acc),
            None => out.iter_mut().zip(&acc).for_each(|(o, v)| *o = *v),
        }
    }
}

/// Separable Gaussian blur with σ voxels along every axis, in place (edges replicated).
pub fn gaussian_blur(data: &mut Array3<f32>, sigma_vox: f64) {
    if sigma_vox <= 0.0 {
        return;
    }
    let k = gaussian_kernel(sigma_vox);
    // x: rows of each z plane; y: across rows of each z plane; z: across rows of each y plane.
    data.axis_iter_mut(Axis(0)).into_par_iter().for_each(|p| blur_along_rows(p, &k));
    data.axis_iter_mut(Axis(0)).into_par_iter().for_each(|p| blur_across_rows(p, &k));
    data.axis_iter_mut(Axis(1)).into_par_iter().for_each(|p| blur_across_rows(p, &k));
}

/// One standard normal variate pair (Marsaglia's polar method: no trigonometry).
#[inline]
fn normal_pair(rng: &mut ChaCha8Rng) -> (f64, f64) {
    loop {
        // 32-bit uniforms are plenty for image noise and halve the ChaCha output needed.
        const S: f64 = 2.0 / 4294967296.0;
        let u = rng.gen::<u32>() as f64 * S - 1.0;
        let v = rng.gen::<u32>() as f64 * S - 1.0;
        let s = u * u + v * v;
        if s > 0.0 && s < 1.0 {
            let f = (-2.0 * s.ln() / s).sqrt();
            return (u * f, v * f);
        }
    }
}

/// Poisson variate: Knuth's product method below λ = 64, normal approximation above.
#[inline]
fn poisson(rng: &mut ChaCha8Rng, lambda: f64, spare_normal: f64) -> f64 {
    if lambda >= 64.0 {
        (lambda + lambda.sqrt() * spare_normal).round().max(0.0)
    } else {
        let l = (-lambda).exp();
        let (mut k, mut p) = (0.0, 1.0);
        loop {
            p *= rng.gen::<f64>();
            if p <= l {
                return k;
            }
            k += 1.0;
        }
    }
}

/// Add noise to `clean` and quantise to u16 (rounded, clipped to 0..=65535).
pub fn add_noise_u16(clean: &Array3<f32>, params: &ScanParams, progress: &(dyn Fn(u64) + Sync)) -> Array3<u16> {
    let [nz, ny, nx] = [clean.shape()[0], clean.shape()[1], clean.shape()[2]];
    let mut out = Array3::<u16>::zeros((nz, ny, nx));
    let sigma = params.noise_sigma();
    let noisy = sigma.is_finite() && sigma > 0.0;
    // Poisson: counts = Poisson(k·I)/k with k chosen so that σ at quartz equals `sigma`.
    let k = params.grey.quartz / (sigma * sigma);
    out.axis_iter_mut(Axis(0)).into_par_iter().zip(clean.axis_iter(Axis(0)).into_par_iter()).enumerate().for_each(
        |(z, (mut o, c))| {
            let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
            rng.set_stream(z as u64);
            let mut spare: Option<f64> = None;
            let mut next_normal = |rng: &mut ChaCha8Rng| match spare.take() {
                Some(v) => v,
                None => {
                    let (a, b) = normal_pair(rng);
                    spare = Some(b);
                    a
                }
            };
            for (ov, &cv) in o.iter_mut().zip(c.iter()) {
                let v = cv as f64;
                let noisy_v = if !noisy {
                    v
                } else if params.poisson {
                    let n = next_normal(&mut rng);
                    poisson(&mut rng, (k * v).max(0.0), n) / k
                } else {
                    v + sigma * next_normal(&mut rng)
                };
                *ov = (noisy_v.clamp(0.0, 65535.0) + 0.5) as u16; // round half up
            }
            progress(1);
        },
    );
    out
}

/// Render `input` as a scan: clean phases, blur, noise. `progress` receives increments of
/// work units; the total is `2 · nz`.
pub fn render(
    input: &RenderInput,
    params: &ScanParams,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<Rendered, PhantomError> {
    validate(params)?;
    let (mut clean, labels) = render_clean(input, params, progress)?;
    gaussian_blur(&mut clean, params.blur_sigma_vox);
    let grey = add_noise_u16(&clean, params, progress);
    drop(clean);
    let spacing = input.grid.spacing();
    let origin = input.grid.origin();
    Ok(Rendered { grey: Volume { data: grey, spacing, origin }, truth: Volume { data: labels, spacing, origin } })
}

/// Reject scan parameters out of range.
pub fn validate(params: &ScanParams) -> Result<(), PhantomError> {
    if params.snr.is_nan() || params.snr <= 0.0 {
        return Err(PhantomError::InvalidParameter {
            name: "snr",
            value: params.snr.to_string(),
            why: "the signal-to-noise ratio must be > 0 (use inf for no noise)".into(),
        });
    }
    if !(params.blur_sigma_vox >= 0.0 && params.blur_sigma_vox <= 20.0) {
        return Err(PhantomError::InvalidParameter {
            name: "blur_sigma_vox",
            value: params.blur_sigma_vox.to_string(),
            why: "the point-spread sigma must be between 0 and 20 voxels".into(),
        });
    }
    if params.supersample == 0 || params.supersample > 16 {
        return Err(PhantomError::InvalidParameter {
            name: "supersample",
            value: params.supersample.to_string(),
            why: "must be between 1 and 16 sub-samples per axis".into(),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::Rotation;
    use crate::shape::RoughGrain;

    fn truth_volume(shape: Shape, voxel_um: f64) -> f64 {
        let grains = [shape];
        let grid = Grid::around(&grains[0].bounding_box(), voxel_um, 2);
        let input = RenderInput { grains: &grains, mold: None, grid };
        let (_, labels) = render_clean(&input, &ScanParams::default(), &|_| {}).unwrap();
        labels.iter().filter(|&&l| l == 1).count() as f64 * voxel_um.powi(3)
    }

    fn rel(a: f64, b: f64) -> f64 {
        (a / b - 1.0).abs()
    }

    #[test]
    fn truth_voxel_count_matches_analytic_volume_sphere_and_cube() {
        let s = Shape::sphere([1.3, -0.4, 0.7], 20.0);
        let v = truth_volume(s.clone(), 1.0);
        assert!(rel(v, s.volume_um3()) < 0.01, "sphere {v} vs {}", s.volume_um3());
        let c = Shape::Cube {
            center_um: [0.2, 0.1, -0.3],
            edge_um: 30.0,
            rotation: Rotation::about_axis([1.0, 1.0, 0.3], 0.4),
        };
        let v = truth_volume(c.clone(), 1.0);
        assert!(rel(v, c.volume_um3()) < 0.01, "cube {v} vs {}", c.volume_um3());
    }

    #[test]
    fn truth_voxel_count_matches_analytic_volume_ellipsoid_and_rough_grain() {
        let e = Shape::Ellipsoid {
            center_um: [0.3; 3],
            semi_axes_um: [24.0, 17.0, 13.0],
            rotation: Rotation::about_axis([0.2, 1.0, 0.5], 1.1),
        };
        let v = truth_volume(e.clone(), 1.0);
        assert!(rel(v, e.volume_um3()) < 0.01, "ellipsoid {v} vs {}", e.volume_um3());
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let r = Shape::Rough(RoughGrain::random(&mut rng, [0.0; 3], 700.0, 0.05));
        let v = truth_volume(r.clone(), 17.5); // 40 voxels across
        assert!(rel(v, r.volume_um3()) < 0.01, "rough {v} vs {}", r.volume_um3());
    }

    #[test]
    fn partial_volume_grey_sum_matches_volume() {
        // Without blur or noise the summed quartz fraction is the solid volume (in voxels),
        // through the exact path (sphere) and the tangent-model path (rough grain).
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let rough = Shape::Rough(RoughGrain::random(&mut rng, [0.2, 0.4, 0.1], 24.0, 0.05));
        for s in [Shape::sphere([0.37, 0.11, -0.2], 9.0), rough] {
            let grains = [s];
            let grid = Grid::around(&grains[0].bounding_box(), 1.0, 3);
            let input = RenderInput { grains: &grains, mold: None, grid };
            let p = ScanParams::default();
            let (grey, _) = render_clean(&input, &p, &|_| {}).unwrap();
            let frac: f64 = grey.iter().map(|&v| (v as f64 - p.grey.air) / (p.grey.quartz - p.grey.air)).sum();
            let want = grains[0].volume_um3();
            assert!(rel(frac, want) < 0.003, "{frac} vs {want}");
        }
    }

    #[test]
    fn blur_preserves_mean_and_noise_has_requested_sigma() {
        let mut a = Array3::<f32>::zeros((9, 10, 11));
        a[[4, 5, 5]] = 1000.0;
        gaussian_blur(&mut a, 1.0);
        let s: f32 = a.iter().sum();
        assert!((s - 1000.0).abs() < 0.1, "{s}");
        assert!(a[[4, 5, 5]] < 100.0 && a[[3, 5, 5]] > 0.0);
        let clean = Array3::<f32>::from_elem((4, 50, 50), 20000.0);
        let p = ScanParams { snr: 10.0, ..ScanParams::default() };
        let out = add_noise_u16(&clean, &p, &|_| {});
        let n = out.len() as f64;
        let mean = out.iter().map(|&v| v as f64).sum::<f64>() / n;
        let sd = (out.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / n).sqrt();
        assert!((mean - 20000.0).abs() < 3.0 * p.noise_sigma() / n.sqrt() + 1.0, "{mean}");
        assert!(rel(sd, p.noise_sigma()) < 0.05, "{sd}");
    }

    #[test]
    fn same_seed_same_bytes_for_any_thread_count() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let grains = vec![
            Shape::Rough(RoughGrain::random(&mut rng, [0.0, 0.0, 0.0], 30.0, 0.05)),
            Shape::sphere([26.0, 3.0, 1.0], 12.0),
        ];
        let bb = grains[0].bounding_box().union(&grains[1].bounding_box());
        let grid = Grid::around(&bb, 1.0, 4);
        let params = ScanParams { poisson: false, ..ScanParams::default() };
        let run = |threads: usize, params: ScanParams| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| render(&RenderInput { grains: &grains, mold: None, grid }, &params, &|_| {}).unwrap())
        };
        let a = run(1, params);
        let b = run(2, params);
        assert_eq!(a.grey.data, b.grey.data);
        assert_eq!(a.truth.data, b.truth.data);
        let c = run(2, ScanParams { seed: 99, ..params });
        assert_ne!(a.grey.data, c.grey.data, "a different seed must change the noise");
        let pa = run(1, ScanParams { poisson: true, ..params });
        let pb = run(2, ScanParams { poisson: true, ..params });
        assert_eq!(pa.grey.data, pb.grey.data);
    }
}
