//! Rigid convex polyhedral blocks: validation, exact mass properties and the minimal
//! enclosing sphere.
//!
//! Mass properties by tetrahedral decomposition (each face fanned into triangles, each
//! triangle joined to a reference point): for a tetrahedron of signed volume V with
//! vertices x_k relative to the reference, ∫ x xᵀ dV = V/20 (Σ_k x_k x_kᵀ + S Sᵀ), S = Σ_k x_k.
//! The inertia tensor per unit density is I = tr(C)·1 − C with C the second moment about the
//! centroid; its eigen-decomposition gives the principal frame, which is the body frame used
//! by the integrator (origin at the centroid, axes = principal axes, right-handed).

use crate::error::SimError;
use nalgebra::{Matrix3, Point3, Rotation3, UnitQuaternion, Vector3};

/// Relative tolerance for planarity/convexity checks (times the block's size).
const GEOM_TOL_REL: f64 = 1e-7;

/// Geometry of one block in its body frame (centroid at the origin, principal axes), SI units.
#[derive(Debug, Clone)]
pub struct Shape {
    /// Vertices in the body frame, m.
    pub verts: Vec<Point3<f64>>,
    /// Faces: vertex loops, counter-clockwise seen from outside.
    pub faces: Vec<Vec<u32>>,
    /// Outward unit face normals, body frame.
    pub normals: Vec<Vector3<f64>>,
    /// Plane offsets: n·x = offset on the face, m.
    pub offsets: Vec<f64>,
    /// Unique edges (i < j).
    pub edges: Vec<(u32, u32)>,
    /// Volume, m³.
    pub volume_m3: f64,
    /// Principal moments of inertia per unit density (m⁵), ascending.
    pub principal_inertia_per_density: Vector3<f64>,
    /// Radius of the minimal enclosing sphere of the vertices (Welzl), m. This is the R of
    /// kn = A·E/(R1+R2) (paper, eq. 2).
    pub enclosing_radius_m: f64,
    /// Centre of the minimal enclosing sphere, body frame.
    pub enclosing_center: Point3<f64>,
    /// Largest vertex distance from the centroid, m (broad phase and wall pre-checks).
    pub bounding_radius_m: f64,
    /// Largest face area, m² (a-priori timestep estimate).
    pub max_face_area_m2: f64,
}

/// Mass properties of a closed polyhedron in the frame its vertices are given in.
#[derive(Debug, Clone, Copy)]
pub struct MassProps {
    pub volume: f64,
    pub centroid: Point3<f64>,
    /// Inertia tensor per unit density about the centroid.
    pub inertia: Matrix3<f64>,
}

/// Volume, centroid and inertia tensor (per unit density, about the centroid) of a closed
/// polyhedron with outward-oriented faces.
pub fn mass_props(verts: &[Point3<f64>], faces: &[Vec<u32>]) -> MassProps {
    let n = verts.len().max(1) as f64;
    let r = verts.iter().fold(Vector3::zeros(), |s, p| s + p.coords) / n;
    let mut vol = 0.0;
    let mut first = Vector3::zeros();
    let mut second = Matrix3::zeros();
    for f in faces {
        let a = verts[f[0] as usize].coords - r;
        for w in f[1..].windows(2) {
            let b = verts[w[0] as usize].coords - r;
            let c = verts[w[1] as usize].coords - r;
            let v6 = a.dot(&b.cross(&c));
            let v = v6 / 6.0;
            vol += v;
            let s = a + b + c; // fourth vertex is the reference (zero)
            first += s * (v / 4.0);
            second += (a * a.transpose() + b * b.transpose() + c * c.transpose() + s * s.transpose()) * (v / 20.0);
        }
    }
    let cen = if vol != 0.0 { first / vol } else { Vector3::zeros() };
    let c_cen = second - cen * cen.transpose() * vol;
    let inertia = Matrix3::identity() * c_cen.trace() - c_cen;
    MassProps { volume: vol, centroid: Point3::from(cen + r), inertia }
}

/// Principal moments (ascending) and a right-handed rotation whose columns are the principal axes.
pub fn principal_frame(inertia: &Matrix3<f64>) -> (Vector3<f64>, Rotation3<f64>) {
    let sym = (inertia + inertia.transpose()) * 0.5;
    let eig = sym.symmetric_eigen();
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
    let moments = Vector3::new(eig.eigenvalues[idx[0]], eig.eigenvalues[idx[1]], eig.eigenvalues[idx[2]]);
    let e0: Vector3<f64> = eig.eigenvectors.column(idx[0]).into();
    let e1: Vector3<f64> = eig.eigenvectors.column(idx[1]).into();
    let e0 = e0.normalize();
    let e1 = (e1 - e0 * e0.dot(&e1)).normalize();
    let e2 = e0.cross(&e1);
    let m = Matrix3::from_columns(&[e0, e1, e2]);
    (moments, Rotation3::from_matrix_unchecked(m))
}

/// A sphere (centre, radius).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sphere {
    pub center: Point3<f64>,
    pub radius: f64,
}

impl Sphere {
    fn contains(&self, p: &Point3<f64>) -> bool {
        (p - self.center).norm() <= self.radius * (1.0 + 1e-10) + 1e-300
    }
}

fn sphere_from(support: &[Point3<f64>]) -> Sphere {
    match support.len() {
        0 => Sphere { center: Point3::origin(), radius: -1.0 },
        1 => Sphere { center: support[0], radius: 0.0 },
        2 => {
            let c = nalgebra::center(&support[0], &support[1]);
            Sphere { center: c, radius: (support[0] - c).norm() }
        }
        3 => circum3(&support[0], &support[1], &support[2]),
        _ => circum4(support),
    }
}

/// Smallest sphere through three points (circumcircle; for obtuse/degenerate triangles
/// Welzl never asks for it with all three on the boundary unless needed, but we guard).
fn circum3(a: &Point3<f64>, b: &Point3<f64>, c: &Point3<f64>) -> Sphere {
    let ab = b - a;
    let ac = c - a;
    let n = ab.cross(&ac);
    let n2 = n.norm_squared();
    if n2 <= 1e-30 * ab.norm_squared().max(ac.norm_squared()).powi(2) {
        // collinear: the farthest pair
        let pairs = [(a, b), (a, c), (b, c)];
        let (p, q) = pairs.iter().copied().max_by(|x, y| (x.0 - x.1).norm().total_cmp(&(y.0 - y.1).norm())).unwrap();
        let cen = nalgebra::center(p, q);
        return Sphere { center: cen, radius: (p - cen).norm() };
    }
    let off = (n.cross(&ab) * ac.norm_squared() + ac.cross(&n) * ab.norm_squared()) / (2.0 * n2);
    Sphere { center: a + off, radius: off.norm() }
}

fn circum4(s: &[Point3<f64>]) -> Sphere {
    let (a, b, c, d) = (s[0], s[1], s[2], s[3]);
    let m = Matrix3::from_rows(&[(b - a).transpose(), (c - a).transpose(), (d - a).transpose()]);
    let rhs = Vector3::new((b - a).norm_squared(), (c - a).norm_squared(), (d - a).norm_squared()) * 0.5;
    if let Some(x) = m.lu().solve(&rhs) {
        if x.iter().all(|v| v.is_finite()) {
            return Sphere { center: a + x, radius: x.norm() };
        }
    }
    // coplanar: best 3-point sphere containing all four
    let mut best: Option<Sphere> = None;
    for skip in 0..4 {
        let t: Vec<Point3<f64>> = (0..4).filter(|&i| i != skip).map(|i| s[i]).collect();
        let sp = circum3(&t[0], &t[1], &t[2]);
        if s.iter().all(|p| sp.contains(p)) && best.is_none_or(|b| sp.radius < b.radius) {
            best = Some(sp);
        }
    }
    best.unwrap_or_else(|| ritter(s))
}

fn welzl(points: &[Point3<f64>], support: &mut Vec<Point3<f64>>) -> Sphere {
    if points.is_empty() || support.len() == 4 {
        return sphere_from(support);
    }
    let (p, rest) = points.split_last().unwrap();
    let d = welzl(rest, support);
    if d.radius >= 0.0 && d.contains(p) {
        return d;
    }
    support.push(*p);
    let d = welzl(rest, support);
    support.pop();
    d
}

/// Ritter's bounding sphere (not minimal; fallback only).
fn ritter(points: &[Point3<f64>]) -> Sphere {
    let p0 = points[0];
    let far =
        |from: &Point3<f64>| *points.iter().max_by(|a, b| (*a - from).norm().total_cmp(&(*b - from).norm())).unwrap();
    let x = far(&p0);
    let y = far(&x);
    let mut s = Sphere { center: nalgebra::center(&x, &y), radius: (x - y).norm() * 0.5 };
    for p in points {
        let d = (p - s.center).norm();
        if d > s.radius {
            let r = 0.5 * (s.radius + d);
            s.center += (p - s.center) * ((r - s.radius) / d);
            s.radius = r;
        }
    }
    s
}

/// Minimal enclosing sphere of a point set: Welzl's recursive algorithm (move-to-end order,
/// deterministic; blocks have tens of vertices). The result is verified to contain every point
/// and falls back to Ritter's sphere in the (numerically degenerate) case it does not.
pub fn minimal_enclosing_sphere(points: &[Point3<f64>]) -> Sphere {
    if points.is_empty() {
        return Sphere { center: Point3::origin(), radius: 0.0 };
    }
    let mut support = Vec::with_capacity(4);
    let s = welzl(points, &mut support);
    let scale = points.iter().map(|p| (p - points[0]).norm()).fold(0.0, f64::max);
    if points.iter().all(|p| (p - s.center).norm() <= s.radius + 1e-9 * scale) {
        s
    } else {
        ritter(points)
    }
}

/// Build a validated [`Shape`] from world-frame vertices (m) and faces; returns the shape and
/// the pose (centroid, principal-frame orientation) that maps body to world.
pub fn build_shape(
    block: u32,
    verts_world: &[Point3<f64>],
    faces: &[Vec<u32>],
) -> Result<(Shape, Point3<f64>, UnitQuaternion<f64>), SimError> {
    let bad = |reason: String| SimError::BadBlock { block, reason };
    if verts_world.len() < 4 || faces.len() < 4 {
        return Err(bad(format!(
            "has {} vertices and {} faces; a closed polyhedron needs at least 4 of each",
            verts_world.len(),
            faces.len()
        )));
    }
    if verts_world.iter().any(|p| !p.coords.iter().all(|c| c.is_finite())) {
        return Err(bad("has a non-finite vertex coordinate".into()));
    }
    for (fi, f) in faces.iter().enumerate() {
        if f.len() < 3 {
            return Err(bad(format!("face {fi} has {} vertices (needs >= 3)", f.len())));
        }
        if let Some(&v) = f.iter().find(|&&v| v as usize >= verts_world.len()) {
            return Err(bad(format!("face {fi} references vertex {v}, but the block has {}", verts_world.len())));
        }
    }
    // closed 2-manifold: every directed edge exactly once, and its reverse exactly once
    let mut dir_edges: Vec<(u32, u32)> =
        faces.iter().flat_map(|f| (0..f.len()).map(|i| (f[i], f[(i + 1) % f.len()]))).collect();
    dir_edges.sort_unstable();
    if dir_edges.windows(2).any(|w| w[0] == w[1]) {
        return Err(bad("has an edge used twice in the same direction: faces are inconsistently oriented".into()));
    }
    for &(i, j) in &dir_edges {
        if dir_edges.binary_search(&(j, i)).is_err() {
            return Err(bad(format!("is not closed: edge {i}-{j} has no opposite half-edge")));
        }
    }
    let edges: Vec<(u32, u32)> = dir_edges.iter().filter(|(i, j)| i < j).copied().collect();

    let mp = mass_props(verts_world, faces);
    let size = verts_world.iter().map(|p| (p - verts_world[0]).norm()).fold(0.0, f64::max);
    if mp.volume.is_nan() || mp.volume <= 1e-12 * size.powi(3) {
        return Err(bad(format!(
            "has signed volume {:.3e} m^3: faces are inverted (must be counter-clockwise seen from outside) or the block is flat",
            mp.volume
        )));
    }
    let tol = GEOM_TOL_REL * size;
    let (moments, rot) = principal_frame(&mp.inertia);
    let rinv = rot.inverse();
    let verts: Vec<Point3<f64>> = verts_world.iter().map(|p| Point3::from(rinv * (p - mp.centroid))).collect();

    let mut normals = Vec::with_capacity(faces.len());
    let mut offsets = Vec::with_capacity(faces.len());
    let mut max_area = 0.0f64;
    for (fi, f) in faces.iter().enumerate() {
        // Newell normal
        let mut nrm = Vector3::zeros();
        for i in 0..f.len() {
            let p = verts[f[i] as usize].coords;
            let q = verts[f[(i + 1) % f.len()] as usize].coords;
            nrm += p.cross(&q);
        }
        let area = 0.5 * nrm.norm();
        if area <= tol * tol {
            return Err(bad(format!("face {fi} has zero area")));
        }
        max_area = max_area.max(area);
        let nrm = nrm / (2.0 * area);
        let off = f.iter().map(|&v| nrm.dot(&verts[v as usize].coords)).sum::<f64>() / f.len() as f64;
        if f.iter().any(|&v| (nrm.dot(&verts[v as usize].coords) - off).abs() > tol.max(1e-6 * size)) {
            return Err(bad(format!("face {fi} is not planar")));
        }
        if off <= 0.0 {
            return Err(bad(format!(
                "face {fi} faces inwards (the centroid is outside its plane): loops must be counter-clockwise seen from outside"
            )));
        }
        if let Some((vi, _)) = verts.iter().enumerate().find(|(_, p)| nrm.dot(&p.coords) - off > tol.max(1e-6 * size)) {
            return Err(bad(format!("is not convex: vertex {vi} lies outside the plane of face {fi}")));
        }
        normals.push(nrm);
        offsets.push(off);
    }
    let sphere = minimal_enclosing_sphere(&verts);
    let bounding = verts.iter().map(|p| p.coords.norm()).fold(0.0, f64::max);
    let shape = Shape {
        verts,
        faces: faces.to_vec(),
        normals,
        offsets,
        edges,
        volume_m3: mp.volume,
        principal_inertia_per_density: moments,
        enclosing_radius_m: sphere.radius,
        enclosing_center: sphere.center,
        bounding_radius_m: bounding,
        max_face_area_m2: max_area,
    };
    Ok((shape, mp.centroid, UnitQuaternion::from_rotation_matrix(&rot)))
}

/// An axis-aligned box from `min` to `max` as block vertices and outward faces (vertex `i` takes
/// `max` on the axes whose bit is set in `i`: x = 1, y = 2, z = 4). Handy for tests, benches and
/// hand-made scenes.
pub fn box_polyhedron(min: Point3<f64>, max: Point3<f64>) -> (Vec<Point3<f64>>, Vec<Vec<u32>>) {
    let pick = |i: usize, bit: usize, k: usize| if i & bit == bit { max[k] } else { min[k] };
    let v = (0..8).map(|i| Point3::new(pick(i, 1, 0), pick(i, 2, 1), pick(i, 4, 2))).collect();
    let f = vec![
        vec![0, 2, 3, 1],
        vec![4, 5, 7, 6],
        vec![0, 1, 5, 4],
        vec![2, 6, 7, 3],
        vec![0, 4, 6, 2],
        vec![1, 3, 7, 5],
    ];
    (v, f)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    pub(crate) fn box_mesh(lx: f64, ly: f64, lz: f64) -> (Vec<Point3<f64>>, Vec<Vec<u32>>) {
        box_polyhedron(Point3::origin(), Point3::new(lx, ly, lz))
    }

    #[test]
    fn box_mass_properties_are_exact() {
        let (v, f) = box_mesh(1.0, 2.0, 3.0);
        let (s, c, _q) = build_shape(0, &v, &f).unwrap();
        assert!((s.volume_m3 - 6.0).abs() < 1e-12);
        assert!((c - Point3::new(0.5, 1.0, 1.5)).norm() < 1e-12);
        // I = V/12 (b²+c²) ascending: (4+9)/2, (1+9)/2, (1+4)/2
        let want = Vector3::new(5.0, 10.0, 13.0) * (6.0 / 12.0);
        assert!((s.principal_inertia_per_density - want).norm() < 1e-10, "{:?}", s.principal_inertia_per_density);
        assert!((s.enclosing_radius_m - 0.5 * 14f64.sqrt()).abs() < 1e-12);
    }

    /// Volume and centroid agree with parry's convex-hull mass properties. parry3d-f64 0.17's
    /// principal inertia of this tetrahedron is off by ~1% (0.012628 vs 0.012526; a Monte-Carlo
    /// integration with 10⁶ points gives 0.012528), so the inertia is checked against the
    /// closed form C = V/20 Σ_k (x_k − c)(x_k − c)ᵀ of a tetrahedron instead.
    #[test]
    fn tetrahedron_matches_parry_and_closed_form() {
        let v = vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.3, 0.1, 0.0),
            Point3::new(0.2, 0.9, 0.1),
            Point3::new(0.3, 0.2, 1.1),
        ];
        let f = vec![vec![0, 2, 1], vec![0, 1, 3], vec![1, 2, 3], vec![0, 3, 2]];
        let (s, c, _) = build_shape(7, &v, &f).unwrap();
        let hull = parry3d_f64::shape::ConvexPolyhedron::from_convex_hull(&v).unwrap();
        let mp = parry3d_f64::shape::Shape::mass_properties(&hull, 1.0);
        assert!((1.0 / mp.inv_mass - s.volume_m3).abs() < 1e-12);
        assert!((mp.local_com - c).norm() < 1e-12);
        let cov = v.iter().fold(Matrix3::zeros(), |m, p| m + (p - c) * (p - c).transpose()) * (s.volume_m3 / 20.0);
        let inertia = Matrix3::identity() * cov.trace() - cov;
        let (want, _) = principal_frame(&inertia);
        assert!((want - s.principal_inertia_per_density).norm() < 1e-12 * want.norm());
        assert!((want - Vector3::new(0.012528, 0.016367, 0.020159)).norm() < 2e-5, "{want:?}");
    }

    #[test]
    fn inverted_and_nonconvex_blocks_are_named() {
        let (v, f) = box_mesh(1.0, 1.0, 1.0);
        let inv: Vec<Vec<u32>> = f.iter().map(|l| l.iter().rev().copied().collect()).collect();
        let e = build_shape(3, &v, &inv).unwrap_err().to_string();
        assert!(e.contains("block 3") && e.contains("inverted"), "{e}");
        let mut v2 = v.clone();
        v2[7] = Point3::new(0.6, 0.6, 0.6); // dent a corner inwards
        let f2 = vec![
            vec![0, 2, 3, 1],
            vec![4, 5, 7],
            vec![4, 7, 6],
            vec![0, 1, 5, 4],
            vec![2, 6, 7],
            vec![2, 7, 3],
            vec![0, 4, 6, 2],
            vec![1, 3, 7],
            vec![1, 7, 5],
        ];
        let e = build_shape(4, &v2, &f2).unwrap_err().to_string();
        assert!(e.contains("block 4") && e.contains("not convex"), "{e}");
        let open = f[..5].to_vec();
        let e = build_shape(5, &v, &open).unwrap_err().to_string();
        assert!(e.contains("not closed"), "{e}");
    }

    #[test]
    fn enclosing_sphere_of_regular_tetrahedron_is_circumsphere() {
        let v = [
            Point3::new(1.0, 1.0, 1.0),
            Point3::new(1.0, -1.0, -1.0),
            Point3::new(-1.0, 1.0, -1.0),
            Point3::new(-1.0, -1.0, 1.0),
        ];
        let s = minimal_enclosing_sphere(&v);
        assert!((s.radius - 3f64.sqrt()).abs() < 1e-12 && s.center.coords.norm() < 1e-12);
        // obtuse triangle + apex inside: sphere is set by the long edge only
        let w = [
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(10.0, 0.0, 0.0),
            Point3::new(5.0, 1.0, 0.0),
            Point3::new(5.0, 0.0, 1.0),
        ];
        let s = minimal_enclosing_sphere(&w);
        assert!((s.radius - 5.0).abs() < 1e-12);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn enclosing_sphere_contains_points_and_beats_ritter(pts in proptest::collection::vec((-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0), 4..24)) {
            let p: Vec<Point3<f64>> = pts.iter().map(|&(x, y, z)| Point3::new(x, y, z)).collect();
            let s = minimal_enclosing_sphere(&p);
            for q in &p { prop_assert!((q - s.center).norm() <= s.radius + 1e-9); }
            prop_assert!(s.radius <= ritter(&p).radius + 1e-12);
            // minimality: at least two points on the boundary
            let on = p.iter().filter(|q| ((*q - s.center).norm() - s.radius).abs() < 1e-7).count();
            prop_assert!(on >= 2);
        }

        #[test]
        fn rotated_box_inertia_is_invariant(ax in -1.0f64..1.0, ay in -1.0f64..1.0, az in -1.0f64..1.0, t in 0.0f64..3.0) {
            let (v, f) = box_mesh(1.0, 2.0, 3.0);
            let r = Rotation3::new(Vector3::new(ax, ay, az) * t);
            let vr: Vec<Point3<f64>> = v.iter().map(|p| r * p + Vector3::new(3.0, -1.0, 2.0)).collect();
            let (s, _, q) = build_shape(0, &vr, &f).unwrap();
            prop_assert!((s.principal_inertia_per_density - Vector3::new(2.5, 5.0, 6.5)).norm() < 1e-9);
            // body-frame vertices mapped back by the pose reproduce the input
            let (s0, c0, _) = build_shape(0, &vr, &f).unwrap();
            for (pb, pw) in s0.verts.iter().zip(&vr) { prop_assert!(((q * pb + c0.coords) - pw).norm() < 1e-9); }
        }
    }
}
