//! Small fixed-size vector helpers, rotations and sphere quadrature used by the shapes.
//!
//! Points are `[f64; 3]` in physical (x, y, z) micrometres.

use rand::Rng;
use std::f64::consts::PI;

pub type V3 = [f64; 3];

#[inline]
pub fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
#[inline]
pub fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline]
pub fn scale(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
#[inline]
pub fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline]
pub fn norm(a: V3) -> f64 {
    dot(a, a).sqrt()
}
#[inline]
pub fn cross(a: V3, b: V3) -> V3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
/// `a / |a|`, or `a` unchanged when it is zero.
#[inline]
pub fn normalize(a: V3) -> V3 {
    let n = norm(a);
    if n > 0.0 {
        scale(a, 1.0 / n)
    } else {
        a
    }
}

/// A proper rotation. Row `i` is local axis `i` written in world coordinates, so
/// `local = R (world - centre)` and `world = centre + Rᵀ local`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rotation(pub [[f64; 3]; 3]);

impl Rotation {
    pub const IDENTITY: Rotation = Rotation([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);

    /// World vector -> local frame.
    #[inline]
    pub fn to_local(&self, v: V3) -> V3 {
        let r = &self.0;
        [dot(r[0], v), dot(r[1], v), dot(r[2], v)]
    }
    /// Local vector -> world frame.
    #[inline]
    pub fn to_world(&self, q: V3) -> V3 {
        let r = &self.0;
        [
            r[0][0] * q[0] + r[1][0] * q[1] + r[2][0] * q[2],
            r[0][1] * q[0] + r[1][1] * q[1] + r[2][1] * q[2],
            r[0][2] * q[0] + r[1][2] * q[1] + r[2][2] * q[2],
        ]
    }
    /// Rotation from a unit quaternion (w, x, y, z); rows are the images of the local axes.
    pub fn from_quaternion(w: f64, x: f64, y: f64, z: f64) -> Self {
        let n = (w * w + x * x + y * y + z * z).sqrt();
        let (w, x, y, z) = (w / n, x / n, y / n, z / n);
        // Standard matrix M maps local -> world; our rows are columns of M, i.e. Mᵀ.
        let m = [
            [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
            [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
            [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
        ];
        Rotation([[m[0][0], m[1][0], m[2][0]], [m[0][1], m[1][1], m[2][1]], [m[0][2], m[1][2], m[2][2]]])
    }
    /// Rotation by `angle` radians about `axis` (right-handed).
    pub fn about_axis(axis: V3, angle: f64) -> Self {
        let a = normalize(axis);
        let (s, c) = (angle / 2.0).sin_cos();
        Self::from_quaternion(c, a[0] * s, a[1] * s, a[2] * s)
    }
    /// Uniformly random rotation (Shoemake's method).
    pub fn random<R: Rng>(rng: &mut R) -> Self {
        let (u1, u2, u3): (f64, f64, f64) = (rng.gen(), rng.gen(), rng.gen());
        let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
        Self::from_quaternion(
            a * (2.0 * PI * u2).sin(),
            a * (2.0 * PI * u2).cos(),
            b * (2.0 * PI * u3).sin(),
            b * (2.0 * PI * u3).cos(),
        )
    }
}

/// Direction of spherical angles (polar angle from +z, azimuth from +x).
#[inline]
pub fn direction(cos_theta: f64, phi: f64) -> V3 {
    let s = (1.0 - cos_theta * cos_theta).max(0.0).sqrt();
    [s * phi.cos(), s * phi.sin(), cos_theta]
}

/// `n` nearly uniform unit vectors (Fibonacci lattice); each stands for 4π/n steradians.
pub fn fibonacci_sphere(n: usize) -> Vec<V3> {
    let golden = PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - (2.0 * i as f64 + 1.0) / n as f64;
            direction(z, golden * i as f64)
        })
        .collect()
}

/// Gauss–Legendre nodes and weights on [-1, 1] (Newton iteration on Pₙ).
pub fn gauss_legendre(n: usize) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let mut x = (PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 0.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0, x);
            for k in 2..=n {
                let p2 = ((2 * k - 1) as f64 * x * p1 - (k - 1) as f64 * p0) / k as f64;
                p0 = p1;
                p1 = p2;
            }
            dp = n as f64 * (x * p1 - p0) / (x * x - 1.0);
            let dx = p1 / dp;
            x -= dx;
            if dx.abs() < 1e-15 {
                break;
            }
        }
        out.push((x, 2.0 / ((1.0 - x * x) * dp * dp)));
    }
    out
}

/// Product rule on the unit sphere: Gauss–Legendre in cos θ times the trapezoid rule in φ
/// (spectrally accurate for smooth integrands). Returns (direction, weight); weights sum to 4π.
pub fn sphere_quadrature(n_theta: usize) -> Vec<(V3, f64)> {
    let n_phi = 2 * n_theta;
    let mut out = Vec::with_capacity(n_theta * n_phi);
    for (mu, w) in gauss_legendre(n_theta) {
        for j in 0..n_phi {
            let phi = 2.0 * PI * (j as f64 + 0.5) / n_phi as f64;
            out.push((direction(mu, phi), w * 2.0 * PI / n_phi as f64));
        }
    }
    out
}

/// An axis-aligned box in µm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    pub min: V3,
    pub max: V3,
}

impl Aabb {
    pub fn overlaps(&self, o: &Aabb, pad: f64) -> bool {
        (0..3).all(|i| self.min[i] - pad <= o.max[i] && o.min[i] - pad <= self.max[i])
    }
    pub fn union(&self, o: &Aabb) -> Aabb {
        Aabb {
            min: [self.min[0].min(o.min[0]), self.min[1].min(o.min[1]), self.min[2].min(o.min[2])],
            max: [self.max[0].max(o.max[0]), self.max[1].max(o.max[1]), self.max[2].max(o.max[2])],
        }
    }
    pub fn translated(&self, d: V3) -> Aabb {
        Aabb { min: add(self.min, d), max: add(self.max, d) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gauss_legendre_integrates_polynomials_exactly() {
        let gl = gauss_legendre(8);
        let sw: f64 = gl.iter().map(|p| p.1).sum();
        assert!((sw - 2.0).abs() < 1e-13);
        // ∫ x^14 dx over [-1,1] = 2/15 (degree 14 < 2n).
        let s: f64 = gl.iter().map(|&(x, w)| w * x.powi(14)).sum();
        assert!((s - 2.0 / 15.0).abs() < 1e-13, "{s}");
    }

    #[test]
    fn rotation_round_trips_and_is_orthonormal() {
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for _ in 0..10 {
            let r = Rotation::random(&mut rng);
            let v = [0.3, -1.2, 2.5];
            let back = r.to_world(r.to_local(v));
            assert!(norm(sub(back, v)) < 1e-12);
            let det = dot(r.0[0], cross(r.0[1], r.0[2]));
            assert!((det - 1.0).abs() < 1e-12);
        }
    }
}
