//! Grain shapes with exact ground truth: inside test, signed function, bounding box,
//! volume, centroid and surface area.
//!
//! Every shape is star-shaped about its centre and is described in its local frame by a
//! radial function r(ω) (distance from the centre to the surface along the unit direction
//! ω). Its *gauge* `g(p) = |q| / r(q/|q|) - 1` (q = local coordinates of p) is negative
//! inside, zero on the surface and positive outside, for every shape. The *signed*
//! function (µm) is the exact Euclidean signed distance for spheres and cubes, and the
//! radial distance `|q| - r(q̂)` for ellipsoids and rough grains (same zero set, smooth,
//! never smaller in magnitude than the true distance).
//!
//! The rough grain is an ellipsoid whose radius is modulated by random zonal modes,
//! `r(ω) = r_ellipsoid(ω) · (1 + Σ_k a_k T_{n_k}(ω·d_k))`, with Tₙ the Chebyshev polynomial
//! (Tₙ(cos θ) = cos nθ: a Fourier mode of the angle to a random axis d_k). Each mode is a
//! polynomial in ω, i.e. a combination of spherical harmonics of degree ≤ n, so r is smooth,
//! and evaluating it needs no trigonometry (it is the hot loop of rendering). Volume,
//! centroid and area of non-exact shapes come from Gauss–Legendre × trapezoid quadrature
//! over directions (V = ⅓∮ r³ dω), accurate to about 1e-10 for these smooth functions.

use crate::geom::{self, Aabb, Rotation, V3};
use rand::Rng;
use std::f64::consts::PI;

/// Quadrature order (nodes in cos θ) for volume, centroid and area of rough grains and
/// ellipsoids.
const QUAD_THETA: usize = 64;

/// One zonal roughness mode of a [`RoughGrain`]: `amplitude · T_degree(ω · axis)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoughMode {
    pub degree: u32,
    /// Unit axis in the grain's local frame.
    pub axis: V3,
    /// Relative amplitude (fraction of the ellipsoid radius).
    pub amplitude: f64,
}

/// A rounded, rough sand grain: a perturbed ellipsoid (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct RoughGrain {
    pub center_um: V3,
    /// Ellipsoid semi-axes along the local x, y, z axes, µm.
    pub semi_axes_um: V3,
    pub rotation: Rotation,
    pub modes: Vec<RoughMode>,
    // Derived (kept consistent by the constructors).
    inv_a2: V3,
    amp_sum: f64,
    /// Bounds of the modulation 1 + Σ a_k T(ω·d_k) over all directions (sampled, padded).
    mod_lo: f64,
    mod_hi: f64,
    volume_um3: f64,
    area_um2: f64,
    centroid_local_um: V3,
}

impl RoughGrain {
    /// A grain from explicit parameters. `Σ|a_k|` must be below 1 so that r > 0.
    pub fn new(center_um: V3, semi_axes_um: V3, rotation: Rotation, modes: Vec<RoughMode>) -> Self {
        let amp_sum = modes.iter().map(|m| m.amplitude.abs()).sum();
        let inv_a2 = semi_axes_um.map(|a| 1.0 / (a * a));
        let mut g = RoughGrain {
            center_um,
            semi_axes_um,
            rotation,
            modes,
            inv_a2,
            amp_sum,
            mod_lo: 1.0 - amp_sum,
            mod_hi: 1.0 + amp_sum,
            volume_um3: 0.0,
            area_um2: 0.0,
            centroid_local_um: [0.0; 3],
        };
        // Sampled bounds of the modulation: the modes have degree ≤ 8, so between samples
        // ~0.03 rad apart it cannot stray by more than ~3e-3 (pad 0.01, clamp to the hard bound).
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for w in geom::fibonacci_sphere(12_000) {
            let m = g.modulation(w);
            lo = lo.min(m);
            hi = hi.max(m);
        }
        g.mod_lo = (lo - 0.01).max(1.0 - amp_sum);
        g.mod_hi = (hi + 0.01).min(1.0 + amp_sum);
        let (v, c, a) = quadrature_mass_properties(|w| g.radius_local(w));
        g.volume_um3 = v;
        g.centroid_local_um = c;
        g.area_um2 = a;
        g
    }

    /// A random Ottawa-like grain (rounded, aspect ratios 0.75–0.95, smooth bumps of relative
    /// size `roughness` at degree 3 falling off as n^-1.5 up to degree 8), scaled so that its
    /// volume equals that of a sphere of diameter `eq_diameter_um`.
    pub fn random<R: Rng>(rng: &mut R, center_um: V3, eq_diameter_um: f64, roughness: f64) -> Self {
        let b = rng.gen_range(0.75..0.95);
        let c = b * rng.gen_range(0.8..1.0);
        let mut modes = Vec::new();
        for degree in 3..=8u32 {
            for _ in 0..2 {
                let axis = geom::direction(rng.gen_range(-1.0..1.0), rng.gen_range(0.0..2.0 * PI));
                let amplitude = roughness * (3.0 / degree as f64).powf(1.5) * rng.gen_range(-1.0..1.0);
                modes.push(RoughMode { degree, axis, amplitude });
            }
        }
        let sum: f64 = modes.iter().map(|m| m.amplitude.abs()).sum();
        if sum > 0.4 {
            modes.iter_mut().for_each(|m| m.amplitude *= 0.4 / sum);
        }
        let rotation = Rotation::random(rng);
        let unit = RoughGrain::new([0.0; 3], [1.0, b, c], rotation, modes);
        let target = PI / 6.0 * eq_diameter_um.powi(3);
        let s = (target / unit.volume_um3).cbrt();
        let mut g = unit;
        g.semi_axes_um = g.semi_axes_um.map(|a| a * s);
        g.inv_a2 = g.semi_axes_um.map(|a| 1.0 / (a * a));
        g.volume_um3 *= s * s * s;
        g.area_um2 *= s * s;
        g.centroid_local_um = geom::scale(g.centroid_local_um, s);
        g.center_um = center_um;
        g
    }

    /// 1 + Σ a_k T_{n_k}(ω·d_k) for a unit local direction.
    #[inline]
    fn modulation(&self, w: V3) -> f64 {
        let mut s = 1.0;
        for m in &self.modes {
            let x = geom::dot(w, m.axis);
            let (mut t0, mut t1) = (1.0, x);
            for _ in 1..m.degree {
                let t2 = 2.0 * x * t1 - t0;
                t0 = t1;
                t1 = t2;
            }
            s += m.amplitude * t1;
        }
        s
    }

    #[inline]
    fn radius_local(&self, w: V3) -> f64 {
        let e = w[0] * w[0] * self.inv_a2[0] + w[1] * w[1] * self.inv_a2[1] + w[2] * w[2] * self.inv_a2[2];
        self.modulation(w) / e.sqrt()
    }

    /// Local radial bounds (r_min, r_max) of the surface.
    pub fn radial_bounds_um(&self) -> (f64, f64) {
        let a = self.semi_axes_um;
        (a[0].min(a[1]).min(a[2]) * (1.0 - self.amp_sum), a[0].max(a[1]).max(a[2]) * (1.0 + self.amp_sum))
    }
}

/// Volume, local centroid and surface area of a star-shaped body from its radial function.
fn quadrature_mass_properties(r: impl Fn(V3) -> f64) -> (f64, V3, f64) {
    let (mut v, mut m, mut a) = (0.0, [0.0; 3], 0.0);
    let h = 1e-4;
    for (w, wt) in geom::sphere_quadrature(QUAD_THETA) {
        let rw = r(w);
        v += wt * rw.powi(3) / 3.0;
        m = geom::add(m, geom::scale(w, wt * rw.powi(4) / 4.0));
        // Surface gradient of r by central differences along two tangents.
        let t1 = geom::normalize(geom::cross(w, if w[2].abs() < 0.9 { [0.0, 0.0, 1.0] } else { [1.0, 0.0, 0.0] }));
        let t2 = geom::cross(w, t1);
        let d1 = (r(geom::normalize(geom::add(w, geom::scale(t1, h))))
            - r(geom::normalize(geom::sub(w, geom::scale(t1, h)))))
            / (2.0 * h);
        let d2 = (r(geom::normalize(geom::add(w, geom::scale(t2, h))))
            - r(geom::normalize(geom::sub(w, geom::scale(t2, h)))))
            / (2.0 * h);
        a += wt * rw * (rw * rw + d1 * d1 + d2 * d2).sqrt();
    }
    (v, geom::scale(m, 1.0 / v), a)
}

/// A grain or specimen shape in physical µm coordinates.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    Sphere {
        center_um: V3,
        radius_um: f64,
    },
    Ellipsoid {
        center_um: V3,
        semi_axes_um: V3,
        rotation: Rotation,
    },
    /// A cube of edge `edge_um` centred on `center_um`, faces along the rotated local axes.
    Cube {
        center_um: V3,
        edge_um: f64,
        rotation: Rotation,
    },
    Rough(RoughGrain),
}

/// Bounds along one grid row (see [`Shape::row_span`]): x intervals in µm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RowSpan {
    /// Outside this interval (or everywhere if `None`) the row is `Far`.
    pub near: Option<(f64, f64)>,
    /// Inside this interval the row is `Deep`.
    pub deep: Option<(f64, f64)>,
}

/// Result of a fast inside/outside test with a margin (see [`Shape::classify`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Class {
    /// Inside, farther than the margin from the surface.
    Deep,
    /// Outside, farther than the margin from the surface.
    Far,
    /// Within the margin of the surface (or not decidable cheaply): gauge and signed value.
    Near { gauge: f64, signed_um: f64 },
}

impl Shape {
    pub fn sphere(center_um: V3, radius_um: f64) -> Shape {
        Shape::Sphere { center_um, radius_um }
    }

    /// Centre the shape is star-shaped about (not its centroid for a rough grain).
    pub fn center_um(&self) -> V3 {
        match self {
            Shape::Sphere { center_um, .. } | Shape::Ellipsoid { center_um, .. } | Shape::Cube { center_um, .. } => {
                *center_um
            }
            Shape::Rough(g) => g.center_um,
        }
    }

    fn rotation(&self) -> Rotation {
        match self {
            Shape::Sphere { .. } => Rotation::IDENTITY,
            Shape::Ellipsoid { rotation, .. } | Shape::Cube { rotation, .. } => *rotation,
            Shape::Rough(g) => g.rotation,
        }
    }

    /// Move the shape by `d` µm.
    pub fn translate(&mut self, d: V3) {
        match self {
            Shape::Sphere { center_um, .. } | Shape::Ellipsoid { center_um, .. } | Shape::Cube { center_um, .. } => {
                *center_um = geom::add(*center_um, d)
            }
            Shape::Rough(g) => g.center_um = geom::add(g.center_um, d),
        }
    }

    #[inline]
    fn local(&self, p: V3) -> V3 {
        let d = geom::sub(p, self.center_um());
        match self {
            Shape::Sphere { .. } => d,
            _ => self.rotation().to_local(d),
        }
    }

    /// Surface radius along the unit local direction `w`, µm.
    pub fn radius_local(&self, w: V3) -> f64 {
        match self {
            Shape::Sphere { radius_um, .. } => *radius_um,
            Shape::Ellipsoid { semi_axes_um: a, .. } => {
                1.0 / (w[0] * w[0] / (a[0] * a[0]) + w[1] * w[1] / (a[1] * a[1]) + w[2] * w[2] / (a[2] * a[2])).sqrt()
            }
            Shape::Cube { edge_um, .. } => 0.5 * edge_um / w[0].abs().max(w[1].abs()).max(w[2].abs()),
            Shape::Rough(g) => g.radius_local(w),
        }
    }

    /// Surface point (world, µm) along the unit local direction `w`.
    pub fn surface_point(&self, w: V3) -> V3 {
        let q = geom::scale(w, self.radius_local(w));
        geom::add(self.center_um(), self.rotation().to_world(q))
    }

    /// (gauge, signed) at `p`; see the module docs.
    #[inline]
    pub fn eval(&self, p: V3) -> (f64, f64) {
        let q = self.local(p);
        match self {
            Shape::Sphere { radius_um, .. } => {
                let n = geom::norm(q);
                (n / radius_um - 1.0, n - radius_um)
            }
            Shape::Ellipsoid { semi_axes_um: a, .. } => {
                let e = ((q[0] / a[0]).powi(2) + (q[1] / a[1]).powi(2) + (q[2] / a[2]).powi(2)).sqrt();
                let g = e - 1.0;
                (g, radial_signed(geom::norm(q), g))
            }
            Shape::Cube { edge_um, .. } => {
                let h = 0.5 * edge_um;
                let d = q.map(|c| c.abs() - h);
                let m = d[0].max(d[1]).max(d[2]);
                let out = geom::norm(d.map(|c| c.max(0.0)));
                ((m + h) / h - 1.0, out + m.min(0.0))
            }
            Shape::Rough(g) => {
                let n = geom::norm(q);
                if n == 0.0 {
                    return (-1.0, -g.radial_bounds_um().0);
                }
                let e = (q[0] * q[0] * g.inv_a2[0] + q[1] * q[1] * g.inv_a2[1] + q[2] * q[2] * g.inv_a2[2]).sqrt();
                let gauge = e / g.modulation(geom::scale(q, 1.0 / n)) - 1.0;
                (gauge, radial_signed(n, gauge))
            }
        }
    }

    /// The gauge `|q|/r(q̂) - 1`: negative inside, 0 on the surface.
    pub fn gauge(&self, p: V3) -> f64 {
        self.eval(p).0
    }

    /// Signed function in µm, negative inside (exact distance for spheres and cubes,
    /// radial distance for ellipsoids and rough grains).
    pub fn signed_um(&self, p: V3) -> f64 {
        self.eval(p).1
    }

    /// Whether `p` lies strictly inside.
    pub fn contains(&self, p: V3) -> bool {
        self.eval(p).0 < 0.0
    }

    /// Cheap classification: for rough grains the radial bounds decide most points without
    /// evaluating the modes.
    #[inline]
    pub fn classify(&self, p: V3, margin_um: f64) -> Class {
        if let Shape::Rough(g) = self {
            // Bounds from the ellipsoid gauge e and the modulation range [lo, hi]:
            // gauge ∈ [e/hi − 1, e/lo − 1], and the radial distance n·g/(1+g) grows with g.
            let q = g.rotation.to_local(geom::sub(p, g.center_um));
            let n = geom::norm(q);
            if n == 0.0 {
                return Class::Deep;
            }
            let e = (q[0] * q[0] * g.inv_a2[0] + q[1] * q[1] * g.inv_a2[1] + q[2] * q[2] * g.inv_a2[2]).sqrt();
            let g_hi = e / g.mod_lo - 1.0;
            if g_hi < 0.0 && n * g_hi / (1.0 + g_hi) < -margin_um {
                return Class::Deep;
            }
            let g_lo = e / g.mod_hi - 1.0;
            if g_lo > 0.0 && n * g_lo / (1.0 + g_lo) > margin_um {
                return Class::Far;
            }
            let gauge = e / g.modulation(geom::scale(q, 1.0 / n)) - 1.0;
            let signed_um = radial_signed(n, gauge);
            return if signed_um < -margin_um {
                Class::Deep
            } else if signed_um > margin_um {
                Class::Far
            } else {
                Class::Near { gauge, signed_um }
            };
        }
        let (gauge, signed_um) = self.eval(p);
        if signed_um < -margin_um {
            Class::Deep
        } else if signed_um > margin_um {
            Class::Far
        } else {
            Class::Near { gauge, signed_um }
        }
    }

    /// For the line {(x, y, z) : x ∈ ℝ}: the x interval outside which every point is `Far`
    /// and the x interval inside which every point is `Deep` for [`Shape::classify`] with
    /// `margin_um` (conservative; from the ellipsoid gauge, quadratic along the line).
    /// `None` for shapes without such bounds (cube): classify every point.
    pub fn row_span(&self, y: f64, z: f64, margin_um: f64) -> Option<RowSpan> {
        let (c, rot, inv_a2, lo, hi, a_min) = match self {
            Shape::Sphere { center_um, radius_um } => {
                (*center_um, Rotation::IDENTITY, [1.0 / (radius_um * radius_um); 3], 1.0, 1.0, *radius_um)
            }
            Shape::Ellipsoid { center_um, semi_axes_um: a, rotation } => {
                (*center_um, *rotation, a.map(|v| 1.0 / (v * v)), 1.0, 1.0, a[0].min(a[1]).min(a[2]))
            }
            Shape::Rough(g) => {
                let a = g.semi_axes_um;
                (g.center_um, g.rotation, g.inv_a2, g.mod_lo, g.mod_hi, a[0].min(a[1]).min(a[2]))
            }
            Shape::Cube { .. } => return None,
        };
        // e(x)² = A x² + B x + C along the line, with e the ellipsoid gauge + 1.
        let q0 = rot.to_local(geom::sub([0.0, y, z], c));
        let r = rot.to_local([1.0, 0.0, 0.0]);
        let (mut qa, mut qb, mut qc) = (0.0, 0.0, 0.0);
        for i in 0..3 {
            qa += r[i] * r[i] * inv_a2[i];
            qb += 2.0 * q0[i] * r[i] * inv_a2[i];
            qc += q0[i] * q0[i] * inv_a2[i];
        }
        let solve = |e: f64| -> Option<(f64, f64)> {
            let disc = qb * qb - 4.0 * qa * (qc - e * e);
            (disc >= 0.0).then(|| {
                let sq = disc.sqrt();
                ((-qb - sq) / (2.0 * qa), (-qb + sq) / (2.0 * qa))
            })
        };
        // Far when a_min (e − hi) > margin; Deep when a_min (lo − e) > margin (see classify).
        let e_far = hi + margin_um / a_min;
        let e_deep = lo - margin_um / a_min;
        let near = solve(e_far);
        let deep = if e_deep > 0.0 { solve(e_deep) } else { None };
        Some(RowSpan { near, deep })
    }

    /// An axis-aligned box enclosing the shape (tight for sphere, ellipsoid and cube).
    pub fn bounding_box(&self) -> Aabb {
        let c = self.center_um();
        let r = self.rotation().0;
        let half: V3 = match self {
            Shape::Sphere { radius_um, .. } => [*radius_um; 3],
            Shape::Ellipsoid { semi_axes_um: a, .. } => {
                std::array::from_fn(|j| (0..3).map(|i| (r[i][j] * a[i]).powi(2)).sum::<f64>().sqrt())
            }
            Shape::Cube { edge_um, .. } => {
                std::array::from_fn(|j| 0.5 * edge_um * (0..3).map(|i| r[i][j].abs()).sum::<f64>())
            }
            Shape::Rough(g) => {
                let s = 1.0 + g.amp_sum;
                std::array::from_fn(|j| s * (0..3).map(|i| (r[i][j] * g.semi_axes_um[i]).powi(2)).sum::<f64>().sqrt())
            }
        };
        Aabb { min: geom::sub(c, half), max: geom::add(c, half) }
    }

    /// Enclosed volume, µm³ (exact for sphere, ellipsoid and cube; quadrature for rough grains).
    pub fn volume_um3(&self) -> f64 {
        match self {
            Shape::Sphere { radius_um, .. } => 4.0 / 3.0 * PI * radius_um.powi(3),
            Shape::Ellipsoid { semi_axes_um: a, .. } => 4.0 / 3.0 * PI * a[0] * a[1] * a[2],
            Shape::Cube { edge_um, .. } => edge_um.powi(3),
            Shape::Rough(g) => g.volume_um3,
        }
    }

    /// Centroid (x, y, z), µm.
    pub fn centroid_um(&self) -> V3 {
        match self {
            Shape::Rough(g) => geom::add(g.center_um, g.rotation.to_world(g.centroid_local_um)),
            _ => self.center_um(),
        }
    }

    /// Surface area, µm² (exact for sphere and cube; quadrature otherwise).
    pub fn surface_area_um2(&self) -> f64 {
        match self {
            Shape::Sphere { radius_um, .. } => 4.0 * PI * radius_um.powi(2),
            Shape::Cube { edge_um, .. } => 6.0 * edge_um.powi(2),
            Shape::Ellipsoid { .. } => quadrature_mass_properties(|w| self.radius_local(w)).2,
            Shape::Rough(g) => g.area_um2,
        }
    }

    /// Diameter of the sphere of equal volume, µm.
    pub fn equivalent_diameter_um(&self) -> f64 {
        (6.0 * self.volume_um3() / PI).cbrt()
    }

    /// Outward unit normal of the level set through `p` (numerical gradient of the gauge).
    pub fn normal(&self, p: V3) -> V3 {
        let h = 1e-4
            * self
                .bounding_box()
                .max
                .iter()
                .zip(self.bounding_box().min.iter())
                .map(|(a, b)| a - b)
                .fold(0.0, f64::max);
        let g: V3 = std::array::from_fn(|i| {
            let mut a = p;
            let mut b = p;
            a[i] += h;
            b[i] -= h;
            self.gauge(a) - self.gauge(b)
        });
        geom::normalize(g)
    }

    /// The 8 corners of a cube shape, or `None` for other shapes.
    pub fn cube_corners(&self) -> Option<[V3; 8]> {
        if let Shape::Cube { center_um, edge_um, rotation } = self {
            let h = 0.5 * edge_um;
            Some(std::array::from_fn(|i| {
                let q =
                    [if i & 1 == 0 { -h } else { h }, if i & 2 == 0 { -h } else { h }, if i & 4 == 0 { -h } else { h }];
                geom::add(*center_um, rotation.to_world(q))
            }))
        } else {
            None
        }
    }
}

/// Radial signed distance `|q| - r` from |q| and the gauge `|q|/r - 1`.
#[inline]
fn radial_signed(n: f64, g: f64) -> f64 {
    n * g / (1.0 + g)
}

/// Two spheres of radius `radius_um` and `radius_um * radius_ratio` overlapping so that the
/// circle where their surfaces meet (the contact neck) has radius
/// `neck_ratio * radius_um`; the centres lie on a line parallel to x through `center_um`, the
/// neck plane is x = `center_um[0]`. `neck_ratio` in [0, 1).
pub fn two_grains(center_um: V3, radius_um: f64, neck_ratio: f64) -> [Shape; 2] {
    two_grains_unequal(center_um, radius_um, 1.0, neck_ratio)
}

/// Unequal variant of [`two_grains`]: radii r₁ = `radius_um`, r₂ = `radius_ratio · radius_um`,
/// neck radius a = `neck_ratio · min(r₁, r₂)`, centre distance √(r₁²−a²) + √(r₂²−a²), with the
/// neck plane at x = `center_um[0]`.
pub fn two_grains_unequal(center_um: V3, radius_um: f64, radius_ratio: f64, neck_ratio: f64) -> [Shape; 2] {
    let r1 = radius_um;
    let r2 = radius_um * radius_ratio;
    let a = neck_ratio * r1.min(r2);
    let d1 = (r1 * r1 - a * a).max(0.0).sqrt();
    let d2 = (r2 * r2 - a * a).max(0.0).sqrt();
    [Shape::sphere(geom::sub(center_um, [d1, 0.0, 0.0]), r1), Shape::sphere(geom::add(center_um, [d2, 0.0, 0.0]), r2)]
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn rough(seed: u64) -> Shape {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        Shape::Rough(RoughGrain::random(&mut rng, [10.0, -5.0, 3.0], 700.0, 0.05))
    }

    #[test]
    fn ellipsoid_quadrature_matches_closed_form() {
        let e = Shape::Ellipsoid {
            center_um: [0.0; 3],
            semi_axes_um: [30.0, 20.0, 12.0],
            rotation: Rotation::about_axis([1.0, 2.0, 0.5], 0.7),
        };
        let (v, c, _) = quadrature_mass_properties(|w| e.radius_local(w));
        assert!((v / e.volume_um3() - 1.0).abs() < 1e-9, "{v}");
        assert!(geom::norm(c) < 1e-9);
        // Sphere area through the same quadrature path.
        let (_, _, a) = quadrature_mass_properties(|_| 7.0);
        assert!((a / (4.0 * PI * 49.0) - 1.0).abs() < 1e-9);
    }

    #[test]
    fn rough_grain_has_requested_equivalent_diameter_and_surface_on_zero_gauge() {
        let s = rough(11);
        assert!((s.equivalent_diameter_um() - 700.0).abs() < 1e-6);
        for w in geom::fibonacci_sphere(200) {
            let p = s.surface_point(w);
            let (g, d) = s.eval(p);
            assert!(g.abs() < 1e-9 && d.abs() < 1e-6, "{g} {d}");
            let bb = s.bounding_box();
            assert!((0..3).all(|i| p[i] >= bb.min[i] && p[i] <= bb.max[i]));
            let c = s.center_um();
            assert!(s.contains(geom::add(c, geom::scale(geom::sub(p, c), 0.99))));
            assert!(!s.contains(geom::add(c, geom::scale(geom::sub(p, c), 1.01))));
        }
    }

    #[test]
    fn rough_normals_stay_within_51_degrees_of_radius() {
        // The renderer's supersampling margin (1.6 × half-diagonal) relies on this.
        for seed in 0..8 {
            let s = rough(seed);
            for w in geom::fibonacci_sphere(500) {
                let p = s.surface_point(w);
                let n = s.normal(p);
                let radial = geom::normalize(geom::sub(p, s.center_um()));
                assert!(geom::dot(n, radial) > 1.0 / 1.6, "seed {seed}: cos = {}", geom::dot(n, radial));
            }
        }
    }

    #[test]
    fn row_span_agrees_with_classify() {
        let s = rough(21);
        let e = Shape::Ellipsoid {
            center_um: [3.0; 3],
            semi_axes_um: [300.0, 200.0, 150.0],
            rotation: Rotation::about_axis([1.0, 0.2, 0.1], 0.9),
        };
        for shape in [s, e] {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
            for _ in 0..200 {
                let (y, z) = (rng.gen_range(-400.0..400.0), rng.gen_range(-400.0..400.0));
                let span = shape.row_span(y, z, 5.0).unwrap();
                for k in 0..100 {
                    let x = -500.0 + 10.0 * k as f64;
                    let c = shape.classify([x, y, z], 5.0);
                    let in_near = span.near.is_some_and(|(a, b)| a <= x && x <= b);
                    let in_deep = span.deep.is_some_and(|(a, b)| a <= x && x <= b);
                    if !in_near {
                        assert_eq!(c, Class::Far);
                    }
                    if in_deep {
                        assert_eq!(c, Class::Deep);
                    }
                }
            }
        }
    }

    #[test]
    fn cube_signed_distance_is_euclidean() {
        let c = Shape::Cube { center_um: [0.0; 3], edge_um: 2.0, rotation: Rotation::IDENTITY };
        assert!((c.signed_um([3.0, 0.0, 0.0]) - 2.0).abs() < 1e-12);
        assert!((c.signed_um([2.0, 2.0, 0.0]) - 2f64.sqrt()).abs() < 1e-12);
        assert!((c.signed_um([0.5, 0.0, 0.0]) + 0.5).abs() < 1e-12);
        assert_eq!(c.cube_corners().unwrap().len(), 8);
    }

    #[test]
    fn classify_agrees_with_eval() {
        let s = rough(5);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        for _ in 0..2000 {
            let p = [rng.gen_range(-500.0..500.0), rng.gen_range(-500.0..500.0), rng.gen_range(-500.0..500.0)];
            let (g, _) = s.eval(p);
            match s.classify(p, 3.0) {
                Class::Deep => assert!(g < 0.0),
                Class::Far => assert!(g > 0.0),
                Class::Near { gauge, .. } => assert_eq!(gauge, g),
            }
        }
    }

    #[test]
    fn two_grains_neck_radius_matches_request() {
        for &(ratio, neck) in &[(1.0, 0.1), (1.0, 0.6), (0.6, 0.3)] {
            let [a, b] = two_grains_unequal([0.0; 3], 20.0, ratio, neck);
            // A point on the neck circle is on both surfaces.
            let r = neck * 20f64.min(20.0 * ratio);
            let p = [0.0, r, 0.0];
            assert!(a.signed_um(p).abs() < 1e-9 && b.signed_um(p).abs() < 1e-9);
        }
    }
}
