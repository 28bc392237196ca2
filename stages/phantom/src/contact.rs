//! Contacts between shapes, and between shapes and walls, from the signed functions.
//!
//! The overlap depth of A into B is `-min_ω B.signed(A.surface_point(ω))`, found on a
//! Fibonacci set of directions and refined by a shrinking pattern search. The contact area is
//! the area of the patch of A's surface inside B projected on the contact normal e:
//! `Σ r² dω |n·e| / (n·ω)` over directions sampled in a cap around the deepest point (for two
//! overlapping spheres this is exactly the neck disc πa²).

use crate::geom::{self, V3};
use crate::shape::Shape;

/// Anything with a signed function (µm, negative inside the solid).
pub trait SignedField: Sync {
    fn signed_um(&self, p: V3) -> f64;
}

impl SignedField for Shape {
    fn signed_um(&self, p: V3) -> f64 {
        Shape::signed_um(self, p)
    }
}

/// A planar wall: solid on the side opposite to `normal` (the free side).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaneWall {
    pub point_um: V3,
    /// Unit normal pointing into the free space.
    pub normal: V3,
}

impl SignedField for PlaneWall {
    fn signed_um(&self, p: V3) -> f64 {
        geom::dot(geom::sub(p, self.point_um), self.normal)
    }
}

/// The inside wall of a tube along z: solid where ρ > radius.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TubeWall {
    pub axis_xy_um: [f64; 2],
    pub radius_um: f64,
}

impl SignedField for TubeWall {
    fn signed_um(&self, p: V3) -> f64 {
        self.radius_um - ((p[0] - self.axis_xy_um[0]).powi(2) + (p[1] - self.axis_xy_um[1]).powi(2)).sqrt()
    }
}

/// Measured contact of shape A with body B.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactGeometry {
    /// Largest penetration of A's surface into B, µm (> 0 for an overlap).
    pub overlap_um: f64,
    /// Deepest point of A's surface inside B (x, y, z), µm.
    pub point_um: V3,
    /// Outward normal of A at that point (from A towards B).
    pub normal: V3,
    /// Contact area (projected overlap patch), µm².
    pub area_um2: f64,
}

fn tangents(w: V3) -> (V3, V3) {
    let t1 = geom::normalize(geom::cross(w, if w[2].abs() < 0.9 { [0.0, 0.0, 1.0] } else { [1.0, 0.0, 0.0] }));
    (t1, geom::cross(w, t1))
}

/// Direction at angle (θ, φ) from `w` in the frame (t1, t2).
fn tilt(w: V3, t1: V3, t2: V3, cos_t: f64, phi: f64) -> V3 {
    let s = (1.0 - cos_t * cos_t).max(0.0).sqrt();
    geom::normalize(geom::add(
        geom::scale(w, cos_t),
        geom::add(geom::scale(t1, s * phi.cos()), geom::scale(t2, s * phi.sin())),
    ))
}

/// Deepest point of A's surface in B: (min signed value, local direction of A).
pub fn deepest(a: &Shape, b: &dyn SignedField) -> (f64, V3) {
    let f = |w: V3| b.signed_um(a.surface_point(w));
    let mut best = (f64::INFINITY, [0.0, 0.0, 1.0]);
    static DIRS: std::sync::OnceLock<Vec<V3>> = std::sync::OnceLock::new();
    for &w in DIRS.get_or_init(|| geom::fibonacci_sphere(1500)) {
        let v = f(w);
        if v < best.0 {
            best = (v, w);
        }
    }
    let mut step = 0.1;
    while step > 1e-7 {
        let (t1, t2) = tangents(best.1);
        let mut moved = false;
        for d in [t1, t2, geom::scale(t1, -1.0), geom::scale(t2, -1.0)] {
            let w = geom::normalize(geom::add(best.1, geom::scale(d, step)));
            let v = f(w);
            if v < best.0 {
                best = (v, w);
                moved = true;
            }
        }
        if !moved {
            step *= 0.5;
        }
    }
    best
}

/// Contact of A with B, or `None` when A's surface does not enter B.
pub fn contact_with(a: &Shape, b: &dyn SignedField) -> Option<ContactGeometry> {
    let (min_s, w0) = deepest(a, b);
    if min_s >= 0.0 {
        return None;
    }
    let point = a.surface_point(w0);
    let e = a.normal(point);
    let rot_w = |w: V3| geom::normalize(geom::sub(a.surface_point(w), a.center_um()));
    let r0 = a.radius_local(w0);
    let (t1, t2) = tangents(w0);
    let m = 2000usize;
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let mut theta = (3.0 * (-min_s / r0).sqrt() + 0.02).min(std::f64::consts::PI);
    let mut area = 0.0;
    for _round in 0..8 {
        let cos_max = theta.cos();
        let dw = 2.0 * std::f64::consts::PI * (1.0 - cos_max) / m as f64;
        let (mut max_in, mut sum) = (0.0f64, 0.0);
        for i in 0..m {
            let cos_t = 1.0 - (1.0 - cos_max) * (i as f64 + 0.5) / m as f64;
            let w = tilt(w0, t1, t2, cos_t, golden * i as f64);
            let p = a.surface_point(w);
            if b.signed_um(p) < 0.0 {
                max_in = max_in.max(cos_t.clamp(-1.0, 1.0).acos());
                let n = a.normal(p);
                let radial = rot_w(w);
                let r = a.radius_local(w);
                sum += r * r * dw * geom::dot(n, e).abs() / geom::dot(n, radial).max(1e-3);
            }
        }
        area = sum;
        if max_in > 0.9 * theta && theta < std::f64::consts::PI {
            theta = (2.0 * theta).min(std::f64::consts::PI);
        } else if max_in < 0.4 * theta && max_in > 0.0 {
            theta = 1.3 * max_in;
        } else {
            break;
        }
    }
    Some(ContactGeometry { overlap_um: -min_s, point_um: point, normal: e, area_um2: area })
}

/// Contact between two shapes: measured both ways, the deeper one reported (normal from A
/// to B). `None` when they do not overlap.
pub fn shape_contact(a: &Shape, b: &Shape) -> Option<ContactGeometry> {
    let ab = contact_with(a, b);
    let ba = contact_with(b, a);
    match (ab, ba) {
        (Some(x), Some(y)) => {
            // Average the two cap estimates; keep the deeper point.
            let area = 0.5 * (x.area_um2 + y.area_um2);
            if x.overlap_um >= y.overlap_um {
                Some(ContactGeometry { area_um2: area, ..x })
            } else {
                Some(ContactGeometry { area_um2: area, normal: geom::scale(y.normal, -1.0), ..y })
            }
        }
        (Some(x), None) => Some(x),
        (None, Some(y)) => Some(ContactGeometry { normal: geom::scale(y.normal, -1.0), ..y }),
        (None, None) => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shape::two_grains_unequal;
    use std::f64::consts::PI;

    #[test]
    fn two_sphere_contact_area_is_the_neck_disc() {
        for &(ratio, neck) in &[(1.0, 0.1), (1.0, 0.3), (1.0, 0.6), (0.6, 0.25)] {
            let [a, b] = two_grains_unequal([5.0, 1.0, -2.0], 20.0, ratio, neck);
            let c = shape_contact(&a, &b).expect("overlapping spheres touch");
            let r = neck * 20f64.min(20.0 * ratio);
            let want = PI * r * r;
            assert!((c.area_um2 / want - 1.0).abs() < 0.03, "ratio {ratio} neck {neck}: {} vs {want}", c.area_um2);
            assert!(c.normal[0] > 0.999, "{:?}", c.normal);
        }
    }

    #[test]
    fn separated_spheres_have_no_contact_and_plane_contact_is_a_disc() {
        let a = Shape::sphere([0.0; 3], 10.0);
        let b = Shape::sphere([20.5, 0.0, 0.0], 10.0);
        assert!(shape_contact(&a, &b).is_none());
        let floor = PlaneWall { point_um: [0.0, 0.0, -9.5], normal: [0.0, 0.0, 1.0] };
        let c = contact_with(&a, &floor).unwrap();
        assert!((c.overlap_um - 0.5).abs() < 1e-6);
        let want = PI * (100.0 - 9.5f64 * 9.5);
        assert!((c.area_um2 / want - 1.0).abs() < 0.03, "{} vs {want}", c.area_um2);
    }
}
