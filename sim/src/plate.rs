//! Block–wall contact for tetrahedral blocks in closed form (the loading plates of a meshed
//! grain touch ~1,500 tetrahedra every step).
//!
//! The contact law is that of [`crate::wall::evaluate_wall`] (linear law on the block's overlap
//! with the wall's solid half-space: depth = deepest vertex, point = centroid of the clipped
//! part, area = clipped volume / depth), but the clipped part of a tetrahedron by a plane is
//! found from its four vertex distances without polygon clipping: with k vertices below the
//! plane it is the whole tetrahedron (k = 4), a small tetrahedron at the one vertex below
//! (k = 1), or a triangular prism between the vertices below and the cut points on the edges to
//! the vertices above (k = 2: a wedge along the edge below; k = 3: the frustum on the face
//! below), cut into three tetrahedra. Every piece has a volume ≥ 0 and the centroid is their
//! volume-weighted mean about the deepest vertex, so a sliver overlap keeps its centroid on the
//! overlap (the property `halfspace_overlap` documents). The result equals the polygon clipper
//! to rounding (test `tet_overlap_matches_polygon_clipping`).

#[cfg(target_arch = "x86_64")]
mod lanes;
#[cfg(target_arch = "x86_64")]
pub use lanes::{available as lanes_available, evaluate_plates_tet4};

/// Whether the wall pass may take the plate lanes ([`evaluate_plates_tet4`]; default true, false:
/// the scalar path, as with `BBM_NO_PLATE_LANES=1`). Process-wide; both give the same bits, so this
/// is for comparing them (sim/tests/lane_builds.rs).
#[doc(hidden)]
pub fn allow_plate_lanes(allow: bool) {
    #[cfg(target_arch = "x86_64")]
    lanes::ALLOW.store(allow, std::sync::atomic::Ordering::Relaxed);
    #[cfg(not(target_arch = "x86_64"))]
    let _ = allow;
}

use crate::contact::LinearState;
use crate::geom::OverlapVolume;
use crate::wall::{wall_response, Wall, WallOut};
use nalgebra::{Matrix3, Point3, Vector3};

/// Volume ≥ 0 and centroid (about the reference `r`) of the tetrahedron (a, b, c, d), all given
/// relative to `r`; accumulated into `vol` and `mom` (first moment about `r`).
#[inline]
fn add_tet(
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    c: &Vector3<f64>,
    d: &Vector3<f64>,
    vol: &mut f64,
    mom: &mut Vector3<f64>,
) {
    let v = ((b - a).dot(&(c - a).cross(&(d - a))) * (1.0 / 6.0)).abs();
    *vol += v;
    *mom += (a + b + c + d) * (0.25 * v);
}

/// Triangular prism with corresponding corners (a0, b0, c0) and (a1, b1, c1) (lateral edges
/// a0a1, b0b1, c0c1; planar lateral faces, convex), as three tetrahedra.
#[inline]
#[allow(clippy::too_many_arguments)]
fn add_prism(
    a0: &Vector3<f64>,
    b0: &Vector3<f64>,
    c0: &Vector3<f64>,
    a1: &Vector3<f64>,
    b1: &Vector3<f64>,
    c1: &Vector3<f64>,
    vol: &mut f64,
    mom: &mut Vector3<f64>,
) {
    add_tet(a0, b0, c0, a1, vol, mom);
    add_tet(b0, c0, a1, b1, vol, mom);
    add_tet(c0, a1, b1, c1, vol, mom);
}

/// Overlap of the tetrahedron `v` with the half-space {x : n·(x − p) < 0} (the wall's solid
/// side of the plane through `p` with unit normal `n` pointing into the sample), and the
/// smallest signed vertex distance to the plane (< 0 = penetration).
pub fn tet_halfspace_overlap(v: &[Point3<f64>; 4], p: &Point3<f64>, n: &Vector3<f64>) -> (OverlapVolume, f64) {
    let d0 = n.dot(&p.coords);
    let d = [n.dot(&v[0].coords) - d0, n.dot(&v[1].coords) - d0, n.dot(&v[2].coords) - d0, n.dot(&v[3].coords) - d0];
    let mut deepest = 0usize;
    for k in 1..4 {
        if d[k] < d[deepest] {
            deepest = k;
        }
    }
    let min_d = d[deepest];
    let empty = OverlapVolume { volume: 0.0, centroid: v[deepest] };
    if min_d >= 0.0 {
        return (empty, min_d);
    }
    let mut below = [0usize; 4];
    let mut above = [0usize; 4];
    let (mut nb, mut na) = (0usize, 0usize);
    for (k, &dk) in d.iter().enumerate() {
        if dk < 0.0 {
            below[nb] = k;
            nb += 1;
        } else {
            above[na] = k;
            na += 1;
        }
    }
    let r = v[deepest];
    let rel = |k: usize| v[k] - r;
    // cut point on edge (i below, j above), relative to r
    let cut = |i: usize, j: usize| {
        let (vi, vj) = (v[i] - r, v[j] - r);
        vi + (vj - vi) * (d[i] / (d[i] - d[j]))
    };
    let mut vol = 0.0;
    let mut mom = Vector3::zeros();
    match nb {
        1 => {
            let i = below[0];
            add_tet(&rel(i), &cut(i, above[0]), &cut(i, above[1]), &cut(i, above[2]), &mut vol, &mut mom);
        }
        2 => {
            let (i0, i1, j0, j1) = (below[0], below[1], above[0], above[1]);
            add_prism(&rel(i0), &cut(i0, j0), &cut(i0, j1), &rel(i1), &cut(i1, j0), &cut(i1, j1), &mut vol, &mut mom);
        }
        3 => {
            let (i0, i1, i2, j) = (below[0], below[1], below[2], above[0]);
            add_prism(&rel(i0), &rel(i1), &rel(i2), &cut(i0, j), &cut(i1, j), &cut(i2, j), &mut vol, &mut mom);
        }
        _ => add_tet(&rel(0), &rel(1), &rel(2), &rel(3), &mut vol, &mut mom),
    }
    if vol.is_nan() || vol <= 0.0 {
        return (empty, min_d);
    }
    (OverlapVolume { volume: vol, centroid: r + mom / vol }, min_d)
}

/// A tetrahedral block as a wall contact reads it (world frame, SI).
#[derive(Debug, Clone, Copy)]
pub struct TetBody {
    pub verts: [Point3<f64>; 4],
    pub centroid: Point3<f64>,
    pub velocity: Vector3<f64>,
    pub omega: Vector3<f64>,
    pub enclosing_radius_m: f64,
}

/// A tetrahedral block as the plate lanes read it: its body-frame vertices and the rotation
/// matrix of its pose (the world vertices rm·v + x are formed in the lanes; [`TetPose::world`]
/// forms them for the scalar path, with the same operations).
#[derive(Debug, Clone, Copy)]
pub struct TetPose<'a> {
    /// The four vertices in the body frame, m.
    pub verts: &'a [Point3<f64>],
    pub rotation: &'a Matrix3<f64>,
    pub centroid: Point3<f64>,
    pub velocity: Vector3<f64>,
    pub omega: Vector3<f64>,
    pub enclosing_radius_m: f64,
}

impl TetPose<'_> {
    /// The block in the world frame.
    #[inline]
    pub fn world(&self) -> TetBody {
        let (rm, v, t) = (self.rotation, self.verts, &self.centroid.coords);
        TetBody {
            // written out (`array::map` stays a call here)
            verts: [
                Point3::from(rm * v[0].coords + t),
                Point3::from(rm * v[1].coords + t),
                Point3::from(rm * v[2].coords + t),
                Point3::from(rm * v[3].coords + t),
            ],
            centroid: self.centroid,
            velocity: self.velocity,
            omega: self.omega,
            enclosing_radius_m: self.enclosing_radius_m,
        }
    }
}

/// [`crate::wall::evaluate_wall`] for a tetrahedral block whose bounding sphere reaches the
/// wall (the caller has done the `is_far` test): the same plane, depth, stiffness and linear
/// law, with the overlap from [`tet_halfspace_overlap`].
pub fn evaluate_wall_tet(st: &mut LinearState, w: &Wall, b: &TetBody, dt: f64) -> WallOut {
    // a plate is its own plane (`local_plane`'s vertex minimum is not needed: the overlap below
    // measures the same distances); the mold's tangent plane depends on the vertices
    let (p, n) = match w.shape {
        crate::wall::WallShape::Plane { point, normal } => (point, normal),
        crate::wall::WallShape::Cylinder { .. } => {
            let (p, n, _) = w.local_plane(&b.verts);
            (p, n)
        }
    };
    let (ov, min_dist) = tet_halfspace_overlap(&b.verts, &p, &n);
    if min_dist >= 0.0 || ov.volume <= 0.0 {
        return WallOut { residual_j: st.deactivate(), ..WallOut::default() };
    }
    wall_response(st, w, &n, -min_dist, &ov, &b.centroid, &b.velocity, &b.omega, b.enclosing_radius_m, dt)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::build_shape;
    use crate::geom::{halfspace_overlap, with_scratch, PosedBuf};
    use crate::wall::WallStiffness;
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};
    use proptest::prelude::*;

    fn tet_faces() -> Vec<Vec<u32>> {
        vec![vec![0, 2, 1], vec![0, 1, 3], vec![0, 3, 2], vec![1, 2, 3]]
    }

    /// The clipped volume and centroid of a posed tetrahedron, both ways.
    fn both(v: [Point3<f64>; 4], p: Point3<f64>, n: Vector3<f64>) -> (OverlapVolume, OverlapVolume, f64) {
        let (shape, c, q) = build_shape(0, &v, &tet_faces()).unwrap();
        let iso = Isometry3::from_parts(Translation3::from(c.coords), q);
        let mut pb = PosedBuf::from_shape(&shape);
        pb.update(&shape, &iso);
        let w: [Point3<f64>; 4] = [pb.verts[0], pb.verts[1], pb.verts[2], pb.verts[3]];
        let (fast, min_d) = tet_halfspace_overlap(&w, &p, &n);
        let slow = with_scratch(|s| halfspace_overlap(&pb.posed(), &p, &n, s));
        (fast, slow, min_d)
    }

    #[test]
    fn unit_tet_cut_through_each_case() {
        // the corner tetrahedron (0,0,0), (1,0,0), (0,1,0), (0,0,1), volume 1/6
        let v = [Point3::origin(), Point3::new(1.0, 0.0, 0.0), Point3::new(0.0, 1.0, 0.0), Point3::new(0.0, 0.0, 1.0)];
        // plane z = h, solid below (n = +z points into the sample above): k = 3 below, the
        // frustum of volume (1 − (1−h)³)/6
        for h in [1e-9, 0.25, 0.5, 0.999] {
            let (fast, slow, min_d) = both(v, Point3::new(0.0, 0.0, h), Vector3::z());
            let want = (1.0 - (1.0f64 - h).powi(3)) / 6.0;
            // (posing through the principal frame moves the vertices by ~1e-16: area 1/2 × that)
            assert!((fast.volume - want).abs() <= 1e-12 * want + 1e-15, "h {h}: {} vs {want}", fast.volume);
            assert!((fast.volume - slow.volume).abs() <= 1e-12 * want + 1e-15);
            // a sliver of thickness h: a vertex error of 1e-16 tilts it by 1e-16/h
            let tol = 1e-12 + 1e-15 / h;
            assert!((fast.centroid - slow.centroid).norm() < tol, "{:?} {:?}", fast.centroid, slow.centroid);
            // analytic: cross-sections (1−z)²/2 with centroid x = y = (1−z)/3
            let (a, b) = ((1.0 - (1.0 - h).powi(3)) / 3.0, (1.0 - (1.0 - h).powi(4)) / 4.0);
            let want_c = Point3::new(b / 3.0 / a, b / 3.0 / a, (a - b) / a);
            assert!((fast.centroid - want_c).norm() < tol, "{:?} vs {want_c:?}", fast.centroid);
            assert!((min_d + h).abs() < 1e-12);
        }
        // the solid above z = h (n = −z): k = 1, the corner (0,0,1) tetrahedron of volume (1−h)³/6
        let (fast, _, _) = both(v, Point3::new(0.0, 0.0, 0.5), -Vector3::z());
        assert!((fast.volume - 0.125 / 6.0).abs() < 1e-15);
        assert!((fast.centroid - Point3::new(0.125, 0.125, 0.625)).norm() < 1e-12);
        // the plane x + y = 1/2 keeps an edge wedge (k = 2: vertices 0 and 3 below)
        let n = Vector3::new(1.0, 1.0, 0.0).normalize();
        let (fast, slow, _) = both(v, Point3::new(0.25, 0.25, 0.0), n);
        assert!((fast.volume - slow.volume).abs() < 1e-14 && fast.volume > 0.0);
        // no overlap, and the whole block
        let (fast, _, min_d) = both(v, Point3::new(0.0, 0.0, -1.0), Vector3::z());
        assert!(fast.volume == 0.0 && (min_d - 1.0).abs() < 1e-12);
        let (fast, _, _) = both(v, Point3::new(0.0, 0.0, 2.0), Vector3::z());
        assert!((fast.volume - 1.0 / 6.0).abs() < 1e-15);
        assert!((fast.centroid - Point3::new(0.25, 0.25, 0.25)).norm() < 1e-15);
    }

    /// The closed-form path gives the polygon clipper's wall contact for a tetrahedron pressed
    /// into a plate and into the mold (tangent plane at the farthest vertex), force and torque.
    #[test]
    fn tet_wall_contact_matches_the_general_path_for_plate_and_mold() {
        use crate::contact::LinearState;
        use crate::wall::{evaluate_wall, WallBody, WallRole, WallShape};
        let v = [
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1e-4, 0.0, 0.0),
            Point3::new(0.0, 1e-4, 0.0),
            Point3::new(0.2e-4, 0.3e-4, 1e-4),
        ];
        let (shape, c, q) = build_shape(0, &v, &tet_faces()).unwrap();
        let iso = Isometry3::from_parts(Translation3::from(c.coords), q);
        let mut pb = PosedBuf::from_shape(&shape);
        pb.update(&shape, &iso);
        let walls = [
            (WallRole::BottomPlate, WallShape::Plane { point: Point3::new(0.0, 0.0, 2e-6), normal: Vector3::z() }),
            (
                WallRole::Mold,
                WallShape::Cylinder {
                    axis_point: Point3::new(-0.9e-3, 0.0, 0.0),
                    axis: Vector3::z(),
                    radius: 0.998e-3,
                },
            ),
        ];
        for (role, shape_w) in walls {
            let w = Wall {
                name: "w".into(),
                role,
                shape: shape_w,
                velocity: Vector3::new(0.0, 0.0, 0.01),
                friction: 0.3,
                stiffness: WallStiffness::Modulus(70e9),
                stiffness_ratio: 2.0,
            };
            let (vel, omega) = (Vector3::new(1e-3, -2e-3, 0.0), Vector3::new(5.0, -3.0, 2.0));
            let wb = WallBody {
                pose: iso,
                velocity: vel,
                omega,
                enclosing_radius_m: shape.enclosing_radius_m,
                bounding_radius_m: shape.bounding_radius_m,
                posed: pb.posed(),
            };
            let tb = TetBody {
                verts: [pb.verts[0], pb.verts[1], pb.verts[2], pb.verts[3]],
                centroid: c,
                velocity: vel,
                omega,
                enclosing_radius_m: shape.enclosing_radius_m,
            };
            let (mut s1, mut s2) = (LinearState::default(), LinearState::default());
            let slow = with_scratch(|s| evaluate_wall(&mut s1, &w, &wb, 1e-8, s));
            let fast = evaluate_wall_tet(&mut s2, &w, &tb, 1e-8);
            assert!(slow.k_normal > 0.0 && s1.active && s2.active, "{role:?}: the block must touch the wall");
            let f = slow.force_on_block.norm();
            assert!((fast.force_on_block - slow.force_on_block).norm() < 1e-9 * f, "{role:?}");
            assert!((fast.torque_on_block - slow.torque_on_block).norm() < 1e-9 * f * 1e-4, "{role:?}");
            assert!((fast.k_normal - slow.k_normal).abs() < 1e-9 * slow.k_normal);
            assert!((s2.point - s1.point).norm() < 1e-12 && (s2.area_m2 - s1.area_m2).abs() < 1e-9 * s1.area_m2);
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        /// Random tetrahedra (a regular one distorted and rotated) cut by random planes: the
        /// closed form equals the polygon clipper of `halfspace_overlap` to rounding.
        #[test]
        fn tet_overlap_matches_polygon_clipping(
            jit in proptest::collection::vec(-0.3f64..0.3, 12),
            rot in (-3.0f64..3.0, -3.0f64..3.0, -3.0f64..3.0),
            dir in (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0),
            off in -1.2f64..1.2,
        ) {
            let base = [[1.0, 1.0, 1.0], [1.0, -1.0, -1.0], [-1.0, 1.0, -1.0], [-1.0, -1.0, 1.0]];
            let q = UnitQuaternion::from_euler_angles(rot.0, rot.1, rot.2);
            let v: Vec<Point3<f64>> = (0..4)
                .map(|k| q * Point3::new(base[k][0] + jit[3 * k], base[k][1] + jit[3 * k + 1], base[k][2] + jit[3 * k + 2]) * 5e-5)
                .collect();
            let n = Vector3::new(dir.0, dir.1, dir.2);
            prop_assume!(n.norm() > 0.1);
            let n = n.normalize();
            // orient faces outward whatever the jitter did
            let vol = (v[1] - v[0]).dot(&(v[2] - v[0]).cross(&(v[3] - v[0])));
            let v = if vol > 0.0 { [v[0], v[1], v[2], v[3]] } else { [v[0], v[2], v[1], v[3]] };
            let (fast, slow, _) = both(v, Point3::from(n * off * 8e-5), n);
            let scale = 1e-4f64;
            prop_assert!((fast.volume - slow.volume).abs() <= 1e-10 * scale.powi(3), "{} vs {}", fast.volume, slow.volume);
            if slow.volume > 1e-8 * scale.powi(3) {
                prop_assert!((fast.centroid - slow.centroid).norm() <= 1e-8 * scale, "{:?} vs {:?}", fast.centroid, slow.centroid);
            }
        }
    }
}
