//! Scenes: which grains go where, and their true contacts.
//!
//! Stacking is a vertical drop on a height map: every grain's bottom and top profile is
//! sampled on a square grid of vertical lines (bisection on the gauge), and the grain falls
//! until its bottom profile meets the current height map (the floor, then earlier grains);
//! it is then lowered by `contact_overlap_um` more, so every support is a small real
//! overlap (a contact area, as with grains pressed together in a scan). Grains do not roll.

use crate::contact::{self, ContactGeometry, PlaneWall, TubeWall};
use crate::geom::{self, Aabb, Rotation};
use crate::render::{Grid, Mold};
use crate::shape::{two_grains_unequal, RoughGrain, Shape};
use crate::PhantomError;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

/// ASTM 20-30 sieve range (US #30 to #20): grain equivalent diameters are drawn from it.
pub const ASTM_20_30_UM: (f64, f64) = (600.0, 850.0);

/// The scene kinds of `bbm-phantom`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SceneKind {
    Cube,
    Grain,
    Column3,
    Pack,
    TwoGrains,
}

impl SceneKind {
    pub fn name(self) -> &'static str {
        match self {
            SceneKind::Cube => "cube",
            SceneKind::Grain => "grain",
            SceneKind::Column3 => "column3",
            SceneKind::Pack => "pack",
            SceneKind::TwoGrains => "two-grains",
        }
    }
    pub fn from_name(s: &str) -> Option<SceneKind> {
        [SceneKind::Cube, SceneKind::Grain, SceneKind::Column3, SceneKind::Pack, SceneKind::TwoGrains]
            .into_iter()
            .find(|k| k.name() == s)
    }
    /// Default voxel edge, µm (pack: derived from size and grain count when `None`).
    pub fn default_voxel_um(self) -> Option<f64> {
        match self {
            SceneKind::Cube => Some(10.0),
            SceneKind::Grain => Some(6.0),
            SceneKind::Column3 => Some(4.95),
            SceneKind::Pack => None,
            SceneKind::TwoGrains => Some(5.0),
        }
    }
}

/// Container of a pack.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ContainerKind {
    Box,
    Cylinder,
}

/// Scene parameters (`None` = scene default).
#[derive(Debug, Clone, PartialEq)]
pub struct SceneParams {
    pub kind: SceneKind,
    pub seed: u64,
    pub voxel_um: Option<f64>,
    /// Pack grid edge, voxels (default 256).
    pub size: Option<usize>,
    /// Pack grain count (default 40).
    pub grains: Option<usize>,
    /// two-grains: neck radius / smaller radius (default 0.3).
    pub neck_ratio: f64,
    /// two-grains: second radius / first (default 1).
    pub radius_ratio: f64,
    /// two-grains: first radius, µm (default 100).
    pub grain_radius_um: f64,
    pub container: ContainerKind,
    /// Extra vertical overlap at each stacking contact, voxels (default 1).
    pub contact_overlap_vox: f64,
    /// Relative amplitude of the degree-3 roughness mode (default 0.04).
    pub roughness: f64,
    /// Voxels of margin around the specimen (default 8).
    pub margin_vox: usize,
}

impl SceneParams {
    pub fn new(kind: SceneKind) -> Self {
        SceneParams {
            kind,
            seed: 1,
            voxel_um: None,
            size: None,
            grains: None,
            neck_ratio: 0.3,
            radius_ratio: 1.0,
            grain_radius_um: 100.0,
            container: ContainerKind::Box,
            contact_overlap_vox: 1.0,
            roughness: 0.04,
            margin_vox: 8,
        }
    }
}

/// A grain-grain contact (indices into `Scene::grains`, a < b).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    pub a: usize,
    pub b: usize,
    pub geometry: ContactGeometry,
}

/// A grain touching a wall.
#[derive(Debug, Clone, PartialEq)]
pub struct WallContact {
    pub grain: usize,
    pub wall: &'static str,
    pub geometry: ContactGeometry,
}

/// Placement region: an axis-aligned box, or a vertical cylinder inscribed in it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Container {
    pub kind: ContainerKind,
    pub bounds: Aabb,
}

impl Container {
    pub fn radius_um(&self) -> f64 {
        0.5 * (self.bounds.max[0] - self.bounds.min[0]).min(self.bounds.max[1] - self.bounds.min[1])
    }
    pub fn axis_xy_um(&self) -> [f64; 2] {
        [0.5 * (self.bounds.min[0] + self.bounds.max[0]), 0.5 * (self.bounds.min[1] + self.bounds.max[1])]
    }
}

/// A built scene, ready to render.
#[derive(Debug, Clone)]
pub struct Scene {
    pub params: SceneParams,
    pub voxel_um: f64,
    pub grains: Vec<Shape>,
    pub mold: Option<Mold>,
    pub container: Option<Container>,
    pub grid: Grid,
    pub contacts: Vec<Contact>,
    pub wall_contacts: Vec<WallContact>,
}

fn invalid(name: &'static str, value: impl ToString, why: &str) -> PhantomError {
    PhantomError::InvalidParameter { name, value: value.to_string(), why: why.to_string() }
}

/// Reject parameters that make no sense before doing any work.
pub fn validate(p: &SceneParams) -> Result<(), PhantomError> {
    if let Some(v) = p.voxel_um {
        if !(v.is_finite() && v > 0.0) {
            return Err(invalid("voxel_um", v, "the voxel size must be a positive number of µm"));
        }
    }
    if let Some(s) = p.size {
        if !(16..=1024).contains(&s) {
            return Err(invalid("size", s, "the pack grid edge must be between 16 and 1024 voxels"));
        }
    }
    if let Some(n) = p.grains {
        if !(1..=100_000).contains(&n) {
            return Err(invalid("grains", n, "the grain count must be between 1 and 100000"));
        }
    }
    if !(0.0..0.95).contains(&p.neck_ratio) {
        return Err(invalid("neck_ratio", p.neck_ratio, "the neck ratio must be in [0, 0.95)"));
    }
    if !(p.radius_ratio > 0.05 && p.radius_ratio <= 20.0) {
        return Err(invalid("radius_ratio", p.radius_ratio, "the radius ratio must be in (0.05, 20]"));
    }
    if !(p.grain_radius_um.is_finite() && p.grain_radius_um > 0.0) {
        return Err(invalid("grain_radius_um", p.grain_radius_um, "the grain radius must be a positive number of µm"));
    }
    if !(0.0..=5.0).contains(&p.contact_overlap_vox) {
        return Err(invalid("contact_overlap_vox", p.contact_overlap_vox, "the contact overlap must be 0 to 5 voxels"));
    }
    if !(0.0..=0.1).contains(&p.roughness) {
        return Err(invalid("roughness", p.roughness, "the roughness must be in [0, 0.1]"));
    }
    Ok(())
}

/// Bottom/top profile of a shape centred at the origin, on vertical lines at (i·cell, j·cell).
#[derive(Debug, Clone)]
pub struct Profile {
    /// (i, j, bottom z, top z) relative to the shape's centre.
    pub lines: Vec<(i64, i64, f64, f64)>,
}

impl Profile {
    pub fn of(shape: &Shape, cell_um: f64) -> Profile {
        let c = shape.center_um();
        let b = shape.bounding_box();
        let (i0, i1) = (((b.min[0] - c[0]) / cell_um).floor() as i64, ((b.max[0] - c[0]) / cell_um).ceil() as i64);
        let (j0, j1) = (((b.min[1] - c[1]) / cell_um).floor() as i64, ((b.max[1] - c[1]) / cell_um).ceil() as i64);
        let n = 24;
        let (z0, z1) = (b.min[2], b.max[2]);
        let dz = (z1 - z0) / n as f64;
        let mut lines = Vec::new();
        for j in j0..=j1 {
            for i in i0..=i1 {
                let (x, y) = (c[0] + i as f64 * cell_um, c[1] + j as f64 * cell_um);
                let inside = |z: f64| shape.gauge([x, y, z]) < 0.0;
                let first = (0..=n).find(|&k| inside(z0 + k as f64 * dz));
                let Some(first) = first else { continue };
                let last = (first..=n).rev().find(|&k| inside(z0 + k as f64 * dz)).unwrap_or(first);
                // Bisect the entry below `first` and the exit above `last`.
                let bisect = |mut out: f64, mut inn: f64| {
                    for _ in 0..20 {
                        let m = 0.5 * (out + inn);
                        if inside(m) {
                            inn = m
                        } else {
                            out = m
                        }
                    }
                    0.5 * (out + inn)
                };
                let zf = z0 + first as f64 * dz;
                let zl = z0 + last as f64 * dz;
                let bottom = bisect(zf - dz, zf);
                let top = bisect(zl + dz, zl);
                lines.push((i, j, bottom - c[2], top - c[2]));
            }
        }
        Profile { lines }
    }
}

/// Height map of the deposit: highest solid z on each vertical line of a square grid.
#[derive(Debug, Clone)]
pub struct HeightMap {
    pub min_xy: [f64; 2],
    pub cell_um: f64,
    pub nx: usize,
    pub ny: usize,
    pub heights: Vec<f64>,
}

impl HeightMap {
    pub fn new(min_xy: [f64; 2], max_xy: [f64; 2], cell_um: f64, floor_z: f64) -> HeightMap {
        let nx = ((max_xy[0] - min_xy[0]) / cell_um).floor() as usize + 1;
        let ny = ((max_xy[1] - min_xy[1]) / cell_um).floor() as usize + 1;
        HeightMap { min_xy, cell_um, nx, ny, heights: vec![floor_z; nx * ny] }
    }
    pub fn xy(&self, ci: i64, cj: i64) -> [f64; 2] {
        [self.min_xy[0] + ci as f64 * self.cell_um, self.min_xy[1] + cj as f64 * self.cell_um]
    }
    /// Centre z at which a grain with `profile`, centred over line (ci, cj), first touches.
    pub fn drop_z(&self, profile: &Profile, ci: i64, cj: i64) -> Option<f64> {
        let mut z = f64::NEG_INFINITY;
        for &(i, j, bottom, _) in &profile.lines {
            let (a, b) = (ci + i, cj + j);
            if a < 0 || b < 0 || a >= self.nx as i64 || b >= self.ny as i64 {
                return None;
            }
            z = z.max(self.heights[b as usize * self.nx + a as usize] - bottom);
        }
        Some(z)
    }
    pub fn add(&mut self, profile: &Profile, ci: i64, cj: i64, zc: f64) {
        for &(i, j, _, top) in &profile.lines {
            let k = (cj + j) as usize * self.nx + (ci + i) as usize;
            self.heights[k] = self.heights[k].max(zc + top);
        }
    }
}

/// Whether every profile line of a grain centred at `xy` lies inside the container, `gap_um`
/// clear of its side walls.
fn fits(container: &Container, profile: &Profile, cell_um: f64, xy: [f64; 2], gap_um: f64) -> bool {
    let half = 0.5 * cell_um;
    match container.kind {
        ContainerKind::Box => profile.lines.iter().all(|&(i, j, _, _)| {
            let (x, y) = (xy[0] + i as f64 * cell_um, xy[1] + j as f64 * cell_um);
            x - half >= container.bounds.min[0] + gap_um
                && x + half <= container.bounds.max[0] - gap_um
                && y - half >= container.bounds.min[1] + gap_um
                && y + half <= container.bounds.max[1] - gap_um
        }),
        ContainerKind::Cylinder => {
            let a = container.axis_xy_um();
            let r = container.radius_um() - gap_um - half * std::f64::consts::SQRT_2;
            profile.lines.iter().all(|&(i, j, _, _)| {
                let (x, y) = (xy[0] + i as f64 * cell_um - a[0], xy[1] + j as f64 * cell_um - a[1]);
                x * x + y * y <= r * r
            })
        }
    }
}

/// Drop `shapes` (any positions; only shape and orientation matter) one after the other into
/// `container`. For each grain `tries` random lateral positions that fit are drawn and the
/// lowest resting place is kept (`tries = 1`: a plain random drop). Returns the placed shapes,
/// or `DoesNotFit` when a grain cannot be placed below the container's top.
pub fn deposit<R: Rng>(
    shapes: Vec<Shape>,
    container: &Container,
    cell_um: f64,
    overlap_um: f64,
    tries: usize,
    rng: &mut R,
) -> Result<Vec<Shape>, PhantomError> {
    let requested = shapes.len();
    // At most ~200 profile lines across a grain: finer grids only cost time.
    let widest = shapes.iter().map(|s| {
        let b = s.bounding_box();
        (b.max[0] - b.min[0]).max(b.max[1] - b.min[1])
    });
    let widest = widest.fold(0.0, f64::max);
    let cell_um = cell_um.max(widest / 200.0);
    let b = container.bounds;
    if widest > (b.max[0] - b.min[0]).min(b.max[1] - b.min[1]) {
        let hint = "the container is narrower than a grain: use a larger --size or --voxel-um".to_string();
        return Err(PhantomError::DoesNotFit { placed: 0, requested, hint });
    }
    let centred: Vec<Shape> = shapes
        .into_iter()
        .map(|mut s| {
            let c = s.center_um();
            s.translate(geom::scale(c, -1.0));
            s
        })
        .collect();
    let profiles: Vec<Profile> = centred.par_iter().map(|s| Profile::of(s, cell_um)).collect();
    let mut map = HeightMap::new([b.min[0], b.min[1]], [b.max[0], b.max[1]], cell_um, b.min[2]);
    let mut placed = Vec::with_capacity(requested);
    let gap = 0.25 * cell_um;
    for (shape, profile) in centred.into_iter().zip(&profiles) {
        let mut best: Option<(f64, i64, i64)> = None;
        let mut attempts = 0;
        let mut found = 0;
        while found < tries && attempts < 200 * tries {
            attempts += 1;
            let ci = rng.gen_range(0..map.nx as i64);
            let cj = rng.gen_range(0..map.ny as i64);
            if !fits(container, profile, cell_um, map.xy(ci, cj), gap) {
                continue;
            }
            found += 1;
            if let Some(z) = map.drop_z(profile, ci, cj) {
                let better = match best {
                    None => true,
                    Some((bz, _, _)) => z < bz,
                };
                if better {
                    best = Some((z, ci, cj));
                }
            }
        }
        let hint = "use a larger --size, a larger --voxel-um or fewer --grains".to_string();
        let Some((z, ci, cj)) = best else {
            return Err(PhantomError::DoesNotFit { placed: placed.len(), requested, hint });
        };
        let zc = z - overlap_um;
        let top = profile.lines.iter().map(|l| l.3).fold(f64::NEG_INFINITY, f64::max);
        if zc + top > b.max[2] {
            return Err(PhantomError::DoesNotFit { placed: placed.len(), requested, hint });
        }
        map.add(profile, ci, cj, zc);
        let xy = map.xy(ci, cj);
        let mut s = shape;
        s.translate([xy[0], xy[1], zc]);
        placed.push(s);
    }
    Ok(placed)
}

/// All overlapping grain pairs (bounding boxes first, then the signed functions), in order.
pub fn grain_contacts(grains: &[Shape]) -> Vec<Contact> {
    let boxes: Vec<Aabb> = grains.iter().map(|g| g.bounding_box()).collect();
    let mut pairs = Vec::new();
    for a in 0..grains.len() {
        for b in a + 1..grains.len() {
            if boxes[a].overlaps(&boxes[b], 0.0) {
                pairs.push((a, b));
            }
        }
    }
    pairs
        .par_iter()
        .filter_map(|&(a, b)| contact::shape_contact(&grains[a], &grains[b]).map(|geometry| Contact { a, b, geometry }))
        .collect()
}

fn random_grain(rng: &mut ChaCha8Rng, roughness: f64) -> Shape {
    let d = rng.gen_range(ASTM_20_30_UM.0..ASTM_20_30_UM.1);
    Shape::Rough(RoughGrain::random(rng, [0.0; 3], d, roughness))
}

/// `n` random grains, built in parallel from per-grain seeds drawn in order (deterministic).
fn random_grains(rng: &mut ChaCha8Rng, n: usize, roughness: f64) -> Vec<Shape> {
    let seeds: Vec<u64> = (0..n).map(|_| rng.gen()).collect();
    seeds.par_iter().map(|&s| random_grain(&mut ChaCha8Rng::seed_from_u64(s), roughness)).collect()
}

/// Largest horizontal distance of the surface from the shape's centre, µm.
fn lateral_extent(shape: &Shape) -> f64 {
    let c = shape.center_um();
    geom::fibonacci_sphere(2000)
        .into_iter()
        .map(|w| {
            let p = geom::sub(shape.surface_point(w), c);
            (p[0] * p[0] + p[1] * p[1]).sqrt()
        })
        .fold(0.0, f64::max)
}

/// Column of the paper: 1 mm inner-diameter acrylic mold.
pub const COLUMN_INNER_RADIUS_UM: f64 = 500.0;
/// Outer radius of the acrylic tube (it fills the field of view beyond the bore).
pub const COLUMN_OUTER_RADIUS_UM: f64 = 700.0;
/// Field of view across the column, voxels (at 4.95 µm: 1109 µm, the bore plus ~11 voxels of wall).
pub const COLUMN_FOV_VOX: usize = 224;

/// Build a scene from its parameters.
pub fn build(params: &SceneParams) -> Result<Scene, PhantomError> {
    validate(params)?;
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
    rng.set_stream(1 << 40); // distinct from the noise streams (one per slice)
    let margin = params.margin_vox;
    match params.kind {
        SceneKind::Cube => {
            let voxel = params.voxel_um.unwrap_or(10.0);
            let cube = Shape::Cube { center_um: [500.0; 3], edge_um: 1000.0, rotation: Rotation::IDENTITY };
            let mut grid = Grid::around(&cube.bounding_box(), voxel, margin);
            // Faces cut voxels at 0.3 of their width, as in a real scan.
            grid.origin_um = geom::add(grid.origin_um, [0.3 * voxel; 3]);
            Ok(finish(params, voxel, vec![cube], None, None, grid))
        }
        SceneKind::Grain => {
            let voxel = params.voxel_um.unwrap_or(6.0);
            let g = random_grain(&mut rng, params.roughness);
            let grid = Grid::around(&g.bounding_box(), voxel, margin);
            Ok(finish(params, voxel, vec![g], None, None, grid))
        }
        SceneKind::TwoGrains => {
            let voxel = params.voxel_um.unwrap_or(5.0);
            let grains = two_grains_unequal([0.0; 3], params.grain_radius_um, params.radius_ratio, params.neck_ratio);
            let bb = grains[0].bounding_box().union(&grains[1].bounding_box());
            let grid = Grid::around(&bb, voxel, margin);
            Ok(finish(params, voxel, grains.to_vec(), None, None, grid))
        }
        SceneKind::Column3 => {
            let voxel = params.voxel_um.unwrap_or(4.95);
            let r_in = COLUMN_INNER_RADIUS_UM;
            // Refuse early a grid that cannot be rendered (the stack is < 3 × 1.2 mm tall).
            let nz_max = (3600.0 / voxel) as usize + 2 * margin;
            let est =
                Grid { shape_zyx: [nz_max, COLUMN_FOV_VOX, COLUMN_FOV_VOX], voxel_um: voxel, origin_um: [0.0; 3] };
            est.check()?;
            let overlap = params.contact_overlap_vox * voxel;
            let mut shapes = Vec::new();
            while shapes.len() < 3 {
                let g = random_grain(&mut rng, params.roughness);
                // Keep grains that fit the bore with room to be offset a little.
                if lateral_extent(&g) < r_in - 30.0 {
                    shapes.push(g);
                }
            }
            let container = Container {
                kind: ContainerKind::Cylinder,
                bounds: Aabb { min: [-r_in, -r_in, 0.0], max: [r_in, r_in, 10_000.0] },
            };
            let grains = deposit(shapes, &container, voxel, overlap, 1, &mut rng)?;
            let top = grains.iter().map(top_z).fold(f64::NEG_INFINITY, f64::max);
            let top_plate = top - overlap;
            let mold = Mold {
                axis_xy_um: [0.0, 0.0],
                inner_radius_um: r_in,
                outer_radius_um: COLUMN_OUTER_RADIUS_UM,
                bottom_plate_z_um: 0.0,
                top_plate_z_um: top_plate,
            };
            let half = 0.5 * COLUMN_FOV_VOX as f64 * voxel;
            let region = Aabb { min: [-half, -half, 0.0], max: [half, half, top_plate] };
            let mut grid = Grid::around(&region, voxel, 0);
            let nz = ((top_plate / voxel).ceil() as usize) + 2 * margin;
            grid.shape_zyx[0] = nz;
            grid.origin_um[2] = 0.5 * top_plate - 0.5 * (nz as f64 - 1.0) * voxel;
            let container =
                Container { bounds: Aabb { max: [r_in, r_in, top_plate], ..container.bounds }, ..container };
            Ok(finish(params, voxel, grains, Some(mold), Some(container), grid))
        }
        SceneKind::Pack => {
            let size = params.size.unwrap_or(256);
            let n = params.grains.unwrap_or(40);
            let mean_d = 0.5 * (ASTM_20_30_UM.0 + ASTM_20_30_UM.1);
            // Box edge for ~25% solid fraction, so that a loose drop deposit fits.
            let auto_l = mean_d * (n as f64 * std::f64::consts::PI / 6.0 / 0.25).cbrt();
            let shapes = random_grains(&mut rng, n, params.roughness);
            // With an automatic voxel size, grow the box by 10% until the drop deposit fits
            // (few grains pack loosely against the walls).
            let mut voxel = params.voxel_um.unwrap_or(auto_l / (size - 2 * margin.min(size / 4)) as f64);
            let mut attempt = 0;
            let (grains, container, l, m) = loop {
                let m = margin.min(size / 4) as f64 * voxel;
                let l = size as f64 * voxel;
                let overlap = params.contact_overlap_vox * voxel;
                let container = Container { kind: params.container, bounds: Aabb { min: [m; 3], max: [l - m; 3] } };
                let mut drop_rng = rng.clone();
                match deposit(shapes.clone(), &container, 2.0 * voxel, overlap, 8, &mut drop_rng) {
                    Ok(g) => break (g, container, l, m),
                    Err(e @ PhantomError::DoesNotFit { .. }) if params.voxel_um.is_some() || attempt >= 12 => {
                        return Err(e)
                    }
                    Err(PhantomError::DoesNotFit { .. }) => {
                        voxel *= 1.1;
                        attempt += 1;
                    }
                    Err(e) => return Err(e),
                }
            };
            let grid = Grid { shape_zyx: [size; 3], voxel_um: voxel, origin_um: [0.5 * voxel; 3] };
            let mold = (params.container == ContainerKind::Cylinder).then(|| Mold {
                axis_xy_um: container.axis_xy_um(),
                inner_radius_um: container.radius_um(),
                outer_radius_um: 10.0 * l,
                bottom_plate_z_um: m,
                top_plate_z_um: f64::INFINITY,
            });
            Ok(finish(params, voxel, grains, mold, Some(container), grid))
        }
    }
}

fn top_z(g: &Shape) -> f64 {
    geom::fibonacci_sphere(4000).into_iter().map(|w| g.surface_point(w)[2]).fold(f64::NEG_INFINITY, f64::max)
}

fn finish(
    params: &SceneParams,
    voxel_um: f64,
    grains: Vec<Shape>,
    mold: Option<Mold>,
    container: Option<Container>,
    grid: Grid,
) -> Scene {
    let contacts = grain_contacts(&grains);
    let mut wall_contacts = Vec::new();
    if let Some(c) = &container {
        let floor_name = if mold.is_some() { "bottom_plate" } else { "floor" };
        let floor = PlaneWall { point_um: [0.0, 0.0, c.bounds.min[2]], normal: [0.0, 0.0, 1.0] };
        let top = mold
            .filter(|m| m.top_plate_z_um.is_finite())
            .map(|m| PlaneWall { point_um: [0.0, 0.0, m.top_plate_z_um], normal: [0.0, 0.0, -1.0] });
        let tube = (c.kind == ContainerKind::Cylinder)
            .then(|| TubeWall { axis_xy_um: c.axis_xy_um(), radius_um: c.radius_um() });
        let found: Vec<Vec<WallContact>> = grains
            .par_iter()
            .enumerate()
            .map(|(i, g)| {
                let mut v = Vec::new();
                if let Some(geometry) = contact::contact_with(g, &floor) {
                    v.push(WallContact { grain: i, wall: floor_name, geometry });
                }
                if let Some(t) = &top {
                    if let Some(geometry) = contact::contact_with(g, t) {
                        v.push(WallContact { grain: i, wall: "top_plate", geometry });
                    }
                }
                if let Some(t) = &tube {
                    if let Some(geometry) = contact::contact_with(g, t) {
                        v.push(WallContact { grain: i, wall: "mold_wall", geometry });
                    }
                }
                v
            })
            .collect();
        wall_contacts = found.into_iter().flatten().collect();
    }
    Scene { params: params.clone(), voxel_um, grains, mold, container, grid, contacts, wall_contacts }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deposit_rests_on_floor_with_requested_overlap() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let container =
            Container { kind: ContainerKind::Box, bounds: Aabb { min: [0.0, 0.0, 0.0], max: [100.0, 100.0, 200.0] } };
        let g = deposit(vec![Shape::sphere([0.0; 3], 10.0)], &container, 1.0, 0.5, 1, &mut rng).unwrap();
        assert!((g[0].center_um()[2] - 9.5).abs() < 1e-6, "{:?}", g[0].center_um());
        // A second sphere lands on the first or the floor, never floating.
        let g = deposit(vec![Shape::sphere([0.0; 3], 10.0); 12], &container, 1.0, 0.5, 4, &mut rng).unwrap();
        let contacts = grain_contacts(&g);
        for (i, s) in g.iter().enumerate() {
            let on_floor = (s.center_um()[2] - 9.5).abs() < 1e-6;
            let supported = contacts.iter().any(|c| c.b == i || c.a == i);
            assert!(on_floor || supported, "grain {i} floats at {:?}", s.center_um());
        }
    }

    #[test]
    fn pack_requesting_too_many_grains_is_an_error() {
        let mut p = SceneParams::new(SceneKind::Pack);
        p.size = Some(32);
        p.grains = Some(60);
        p.voxel_um = Some(20.0);
        assert!(matches!(build(&p), Err(PhantomError::DoesNotFit { .. })));
    }
}
