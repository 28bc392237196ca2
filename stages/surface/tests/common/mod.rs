//! Analytic shapes for the accuracy tests: implicit functions (negative inside) with a
//! distance to the true surface, voxelised by sampling voxel centres.
#![allow(dead_code)]

use bbm_surface::spatial::TriangleGrid;
use bbm_surface::TriMesh;
use bbm_volume::{Spacing, Volume};
use ndarray::Array3;

/// A closed analytic shape centred in a grid.
pub trait Shape {
    /// Signed distance (or a first-order approximation of it), negative inside, µm.
    fn distance(&self, p: [f64; 3]) -> f64;
    fn volume(&self) -> f64;
    /// Points on the true surface, for the surface-to-mesh direction of the Hausdorff distance.
    fn samples(&self, n: usize) -> Vec<[f64; 3]>;
}

pub struct Sphere {
    pub c: [f64; 3],
    pub r: f64,
}
impl Shape for Sphere {
    fn distance(&self, p: [f64; 3]) -> f64 {
        norm(sub(p, self.c)) - self.r
    }
    fn volume(&self) -> f64 {
        4.0 / 3.0 * std::f64::consts::PI * self.r.powi(3)
    }
    fn samples(&self, n: usize) -> Vec<[f64; 3]> {
        fib(n).into_iter().map(|d| add(self.c, scale(d, self.r))).collect()
    }
}

pub struct Ellipsoid {
    pub c: [f64; 3],
    pub a: [f64; 3],
}
impl Shape for Ellipsoid {
    fn distance(&self, p: [f64; 3]) -> f64 {
        // g = |q| - 1 with q = (p - c) / a; distance ≈ g / |∇g| (first order, fine near the surface).
        let q: [f64; 3] = std::array::from_fn(|k| (p[k] - self.c[k]) / self.a[k]);
        let nq = norm(q).max(1e-12);
        let grad: [f64; 3] = std::array::from_fn(|k| q[k] / (nq * self.a[k]));
        (nq - 1.0) / norm(grad)
    }
    fn volume(&self) -> f64 {
        4.0 / 3.0 * std::f64::consts::PI * self.a[0] * self.a[1] * self.a[2]
    }
    fn samples(&self, n: usize) -> Vec<[f64; 3]> {
        fib(n).into_iter().map(|d| std::array::from_fn(|k| self.c[k] + d[k] * self.a[k])).collect()
    }
}

/// Axis-aligned box, centre c, half sizes h.
pub struct Cuboid {
    pub c: [f64; 3],
    pub h: [f64; 3],
}
impl Shape for Cuboid {
    fn distance(&self, p: [f64; 3]) -> f64 {
        let q: [f64; 3] = std::array::from_fn(|k| (p[k] - self.c[k]).abs() - self.h[k]);
        let out = norm([q[0].max(0.0), q[1].max(0.0), q[2].max(0.0)]);
        out + q[0].max(q[1]).max(q[2]).min(0.0)
    }
    fn volume(&self) -> f64 {
        8.0 * self.h[0] * self.h[1] * self.h[2]
    }
    fn samples(&self, n: usize) -> Vec<[f64; 3]> {
        // Grid points on each face.
        let m = ((n / 6) as f64).sqrt().ceil() as usize + 1;
        let mut out = Vec::new();
        for k in 0..3 {
            for s in [-1.0, 1.0] {
                for i in 0..=m {
                    for j in 0..=m {
                        let (u, v) = ((k + 1) % 3, (k + 2) % 3);
                        let mut p = self.c;
                        p[k] += s * self.h[k];
                        p[u] += self.h[u] * (2.0 * i as f64 / m as f64 - 1.0);
                        p[v] += self.h[v] * (2.0 * j as f64 / m as f64 - 1.0);
                        out.push(p);
                    }
                }
            }
        }
        out
    }
}

/// A rough grain: a sphere whose radius varies with direction by a few low-order lobes,
/// r(d) = r0 (1 + Σ a_i (d·u_i)^p_i ...), star-shaped so distance ≈ (|p-c| - r(d)) / |∇|.
pub struct Rough {
    pub c: [f64; 3],
    pub r0: f64,
}
impl Rough {
    pub fn radius(&self, d: [f64; 3]) -> f64 {
        let (x, y, z) = (d[0], d[1], d[2]);
        self.r0
            * (1.0
                + 0.12 * (3.0 * x * y)
                + 0.10 * (z * z - 0.33)
                + 0.08 * (x * x * x - 0.6 * x * y * z)
                + 0.06 * (2.0 * y * z))
    }
    fn g(&self, p: [f64; 3]) -> f64 {
        let q = sub(p, self.c);
        let n = norm(q).max(1e-12);
        n - self.radius(scale(q, 1.0 / n))
    }
}
impl Shape for Rough {
    fn distance(&self, p: [f64; 3]) -> f64 {
        let e = 1e-4 * self.r0;
        let grad: [f64; 3] = std::array::from_fn(|k| {
            let mut a = p;
            let mut b = p;
            a[k] += e;
            b[k] -= e;
            (self.g(a) - self.g(b)) / (2.0 * e)
        });
        self.g(p) / norm(grad)
    }
    fn volume(&self) -> f64 {
        // ∫ r³/3 dΩ by a fine Fibonacci quadrature.
        let n = 200_000;
        fib(n).into_iter().map(|d| self.radius(d).powi(3) / 3.0).sum::<f64>() * 4.0 * std::f64::consts::PI / n as f64
    }
    fn samples(&self, n: usize) -> Vec<[f64; 3]> {
        fib(n).into_iter().map(|d| add(self.c, scale(d, self.radius(d)))).collect()
    }
}

pub fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
pub fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
pub fn scale(a: [f64; 3], s: f64) -> [f64; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}
pub fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

/// Fibonacci-sphere unit directions.
pub fn fib(n: usize) -> Vec<[f64; 3]> {
    let ga = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).sqrt();
            let t = ga * i as f64;
            [r * t.cos(), r * t.sin(), z]
        })
        .collect()
}

/// Label volume (z, y, x) of `n` voxels per side with label 1 where the shape's distance at
/// the voxel centre is negative; voxel centre (i, j, k) is at (k, j, i)·h µm.
pub fn voxelise(shape: &dyn Shape, n: [usize; 3], h: f64) -> Volume<u32> {
    let data = Array3::from_shape_fn((n[0], n[1], n[2]), |(z, y, x)| {
        u32::from(shape.distance([x as f64 * h, y as f64 * h, z as f64 * h]) < 0.0)
    });
    Volume::new(data, Spacing::isotropic(h))
}

/// (mean |distance| of vertices to the true surface, Hausdorff distance both ways), µm.
pub fn surface_errors(shape: &dyn Shape, mesh: &TriMesh) -> (f64, f64) {
    let d: Vec<f64> = mesh.vertices.iter().map(|&p| shape.distance(p).abs()).collect();
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    let mut h = d.iter().copied().fold(0.0, f64::max);
    let grid = TriangleGrid::new(mesh, 0.0);
    for p in shape.samples(4000) {
        let (_, _, dist) = grid.closest_point(p).expect("non-empty mesh");
        h = h.max(dist);
    }
    (mean, h)
}
