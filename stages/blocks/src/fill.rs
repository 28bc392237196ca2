//! Fill one closed grain surface with tetrahedral blocks that tile it exactly.
//!
//! 1. The surface is checked (closed, oriented) and refined by longest-edge bisection to the
//!    surface edge target (bisection keeps the piecewise-linear surface, so its enclosed
//!    volume, exactly). On flat axis-aligned patches (a cube's faces) vertices are jittered
//!    in-plane and the patch is made 2D-Delaunay by Lawson flips, so no four surface points
//!    are co-circular and the patch's triangles are Delaunay faces.
//! 2. Interior points: a body-centred cubic lattice of cube side `spacing` (its Delaunay
//!    tetrahedra have dihedral angles of 60° and 90°, no slivers), lightly jittered (seeded
//!    ChaCha), kept inside and at least `gap` spacings from the surface.
//! 3. Delaunay tetrahedralisation ([`crate::delaunay`]); boundary recovery: a surface
//!    triangle that is not a tet face has its diametral ball cleared of interior points, or,
//!    when only surface points encroach, its longest edge is split at the midpoint (a Steiner
//!    point on the surface); repeat until every surface triangle is a face.
//! 4. Tets are classified by a flood fill from the bounding tetrahedron that never crosses a
//!    surface triangle, so the union's boundary is exactly the (refined) surface.
//! 5. Sliver removal: interior vertices of blocks with a dihedral angle below the target are
//!    perturbed (random and circumcentre-directed trials, scored on a local Delaunay
//!    re-triangulation, Tournois et al. 2009 style), then the mesh is rebuilt and re-checked.

#![allow(clippy::needless_range_loop)]

use crate::delaunay::{orient, Delaunay, FACE};
use crate::error::BlocksError;
use crate::geom::*;
use crate::geom::{FastMap as HashMap, FastSet as HashSet};
use bbm_surface::TriMesh;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Default interior lattice jitter, fraction of the spacing: light enough to keep the BCC
/// lattice's sliver-free tetrahedra, enough to break its co-spherical point sets.
pub const DEFAULT_LATTICE_JITTER: f64 = 0.04;

/// The largest lattice jitter, fraction of the spacing: past half a spacing the points of the two
/// sub-lattices can pass each other, and the spacing no longer sets the block size.
pub const MAX_LATTICE_JITTER: f64 = 0.5;

/// How to fill a grain.
#[derive(Debug, Clone)]
pub struct FillOptions {
    /// Interior lattice cube side, µm (BCC: edges 0.87 and 1.0 of it).
    pub spacing_um: f64,
    /// Longest surface edge after refinement, µm.
    pub surface_edge_um: f64,
    /// Seed of the jitter and perturbation.
    pub seed: u64,
    /// Blocks with a smaller dihedral angle are treated as slivers, degrees.
    pub min_dihedral_deg: f64,
    /// Interior points keep this many spacings from the surface.
    pub gap: f64,
    /// Lattice jitter, fraction of the spacing.
    pub jitter: f64,
    /// Grading: coarse lattice (twice the spacing) deeper than `grade_depth` spacings from
    /// the surface, and deeper than that from the given planes.
    pub grade: bool,
    /// Grade depth, spacings.
    pub grade_depth: f64,
    /// Sliver-perturbation rounds.
    pub perturb_rounds: usize,
    /// Refuse a surface (after refinement) with an edge shorter than this, µm; 0 = no check.
    /// Blocks inherit the surface's edges, so a shorter surface edge means shorter blocks.
    pub min_surface_edge_um: f64,
    /// Split boundary-layer edges longer than this, µm (0 = never).
    pub max_edge_um: f64,
}

impl FillOptions {
    /// Defaults for a target block edge of `edge_um`.
    pub fn for_edge(edge_um: f64) -> Self {
        FillOptions {
            spacing_um: 0.9 * edge_um,
            surface_edge_um: edge_um,
            seed: 1,
            min_dihedral_deg: 10.0,
            gap: 0.45,
            jitter: DEFAULT_LATTICE_JITTER,
            grade: false,
            grade_depth: 2.0,
            perturb_rounds: 8,
            min_surface_edge_um: 0.0,
            max_edge_um: edge_um,
        }
    }
}

/// Counters of what the fill did.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct FillStats {
    pub spacing_um: f64,
    pub surface_triangles_in: usize,
    pub surface_triangles: usize,
    pub surface_vertices: usize,
    pub interior_points: usize,
    pub recovery_rounds: usize,
    pub removed_interior_points: usize,
    pub steiner_points: usize,
    /// Interior points added at midpoints of long boundary-layer edges.
    pub boundary_layer_points: usize,
    pub perturbed_vertices: usize,
    /// Blocks under the dihedral target in the first (Delaunay) tetrahedralisation.
    pub slivers_before_perturbation: usize,
    /// Perturbation rounds needed after the flips (0: the flips sufficed).
    pub perturbation_rounds: usize,
    /// Blocks under the dihedral target before the last flip pass.
    pub slivers_before_flips: usize,
    pub flip_edge_removals: usize,
    pub flips23: usize,
    /// Interior Steiner points inserted into slivers no flip could fix.
    pub sliver_insertions: usize,
    pub surface_volume_um3: f64,
    pub union_volume_um3: f64,
}

/// Tetrahedral blocks of one grain.
#[derive(Debug, Clone)]
pub struct TetMesh {
    /// Vertices; the first `n_surface` are the refined surface's.
    pub points: Vec<P3>,
    pub n_surface: usize,
    /// Positively oriented tets (indices into `points`).
    pub tets: Vec<[u32; 4]>,
    /// The refined surface (vertices = `points[..n_surface]`).
    pub surface: TriMesh,
    pub stats: FillStats,
}

/// Refuse a surface with edges shorter than `min_um` (counted once per undirected edge).
pub fn check_min_edge(m: &TriMesh, min_um: f64) -> Result<(), BlocksError> {
    let mut short = 0usize;
    let mut shortest = f64::INFINITY;
    for t in &m.triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            if a < b {
                let l = dist(&m.vertices[a as usize], &m.vertices[b as usize]);
                shortest = shortest.min(l);
                if l < min_um {
                    short += 1;
                }
            }
        }
    }
    if short > 0 {
        return Err(BlocksError::ShortSurfaceEdge { short, shortest_um: shortest, min_um });
    }
    Ok(())
}

/// Check a surface is closed and consistently oriented: every directed edge once, with its
/// reverse once.
pub fn check_closed(m: &TriMesh) -> Result<(), BlocksError> {
    if m.triangles.is_empty() {
        return Err(BlocksError::NotClosed { detail: "no triangles".into() });
    }
    let mut e: HashSet<(u32, u32)> = HashSet::with_capacity_and_hasher(m.triangles.len() * 3, Default::default());
    for t in &m.triangles {
        if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
            return Err(BlocksError::NotClosed { detail: format!("degenerate triangle {t:?}") });
        }
        for k in 0..3 {
            if t.iter().any(|&v| v as usize >= m.vertices.len()) {
                return Err(BlocksError::NotClosed { detail: format!("triangle {t:?} indexes a missing vertex") });
            }
            if !e.insert((t[k], t[(k + 1) % 3])) {
                return Err(BlocksError::NotClosed {
                    detail: format!(
                        "edge {}-{} used twice in one direction (non-manifold or flipped)",
                        t[k],
                        t[(k + 1) % 3]
                    ),
                });
            }
        }
    }
    for &(a, b) in &e {
        if !e.contains(&(b, a)) {
            return Err(BlocksError::NotClosed { detail: format!("edge {a}-{b} is on one triangle only (a hole)") });
        }
    }
    let v = m.signed_volume();
    if v.is_nan() || v <= 0.0 {
        return Err(BlocksError::EmptyVolume { volume_um3: v });
    }
    Ok(())
}

/// Refuse a surface that crosses itself or has zero-area triangles (see [`crate::intersect`]),
/// naming the first offending triangles and where they are.
pub fn check_self_intersection(m: &TriMesh) -> Result<(), BlocksError> {
    use crate::intersect::{surface_defects, Defect};
    const LIMIT: usize = 1000;
    let d = surface_defects(m, LIMIT);
    if d.is_empty() {
        return Ok(());
    }
    let at = |t: u32| {
        let tr = m.triangles[t as usize];
        let c = scale(
            &add(&add(&m.vertices[tr[0] as usize], &m.vertices[tr[1] as usize]), &m.vertices[tr[2] as usize]),
            1.0 / 3.0,
        );
        format!("triangle {t} {tr:?} at ({:.3}, {:.3}, {:.3})", c[0], c[1], c[2])
    };
    let crossings = d.iter().filter(|x| matches!(x, Defect::Crossing(..))).count();
    let first = match &d[0] {
        Defect::Degenerate(t) => format!("{} has zero area", at(*t)),
        Defect::Crossing(a, b) => format!("{} crosses {}", at(*a), at(*b)),
    };
    Err(BlocksError::SelfIntersecting {
        crossings,
        degenerate: d.len() - crossings,
        more: if d.len() >= LIMIT { " (at least; counting stopped)" } else { "" },
        first,
    })
}

/// Smallest triangle angle and sharpest crease (interior dihedral between neighbouring
/// triangles) of a surface, degrees: what makes boundary recovery diverge.
fn surface_shape(m: &TriMesh) -> (f64, f64) {
    let mut amin = 180.0f64;
    for t in &m.triangles {
        let p = t.map(|i| m.vertices[i as usize]);
        for k in 0..3 {
            let u = sub(&p[(k + 1) % 3], &p[k]);
            let w = sub(&p[(k + 2) % 3], &p[k]);
            let c = dot(&u, &w) / (norm(&u) * norm(&w));
            if c.is_finite() {
                amin = amin.min(c.clamp(-1.0, 1.0).acos().to_degrees());
            }
        }
    }
    let n: Vec<P3> = m
        .triangles
        .iter()
        .map(|t| {
            let p = t.map(|i| m.vertices[i as usize]);
            let n = cross(&sub(&p[1], &p[0]), &sub(&p[2], &p[0]));
            scale(&n, 1.0 / norm(&n))
        })
        .collect();
    let e = directed_edges(m);
    let mut crease = 180.0f64;
    for (&(a, b), &i) in &e {
        if let Some(&j) = e.get(&(b, a)) {
            let d = 180.0 - dot(&n[i as usize], &n[j as usize]).clamp(-1.0, 1.0).acos().to_degrees();
            if d.is_finite() {
                crease = crease.min(d);
            }
        }
    }
    (amin, crease)
}

fn directed_edges(m: &TriMesh) -> HashMap<(u32, u32), u32> {
    let mut e = HashMap::with_capacity_and_hasher(m.triangles.len() * 3, Default::default());
    for (i, t) in m.triangles.iter().enumerate() {
        for k in 0..3 {
            e.insert((t[k], t[(k + 1) % 3]), i as u32);
        }
    }
    e
}

/// Split edge `u-v` (shared by triangles `t1 = (u, v, w1)` and `t2 = (v, u, w2)`) at its
/// midpoint. Returns the new vertex.
fn split_edge(m: &mut TriMesh, t1: usize, t2: usize, u: u32, v: u32) -> u32 {
    split_edge_at(m, t1, t2, u, v, 0.5)
}

/// Split edge `u-v` at `u + s (v - u)`, `0 < s < 1`.
fn split_edge_at(m: &mut TriMesh, t1: usize, t2: usize, u: u32, v: u32, s: f64) -> u32 {
    let (pu, pv) = (m.vertices[u as usize], m.vertices[v as usize]);
    let mid = if s == 0.5 { scale(&add(&pu, &pv), 0.5) } else { add(&pu, &scale(&sub(&pv, &pu), s)) };
    let mi = m.vertices.len() as u32;
    m.vertices.push(mid);
    let rot = |t: [u32; 3], a: u32| -> [u32; 3] {
        let k = t.iter().position(|&x| x == a).unwrap();
        [t[k], t[(k + 1) % 3], t[(k + 2) % 3]]
    };
    let a = rot(m.triangles[t1], u); // (u, v, w1)
    let b = rot(m.triangles[t2], v); // (v, u, w2)
    m.triangles[t1] = [u, mi, a[2]];
    m.triangles.push([mi, v, a[2]]);
    m.triangles[t2] = [v, mi, b[2]];
    m.triangles.push([mi, u, b[2]]);
    mi
}

/// Longest-edge bisection until no edge is longer than `max_edge`.
pub fn refine_surface(m: &mut TriMesh, max_edge: f64) {
    loop {
        let e = directed_edges(m);
        let len = |m: &TriMesh, a: u32, b: u32| dist(&m.vertices[a as usize], &m.vertices[b as usize]);
        let mut cand: Vec<(f64, u32, u32)> =
            e.keys().filter(|(a, b)| a < b).map(|&(a, b)| (len(m, a, b), a, b)).filter(|c| c.0 > max_edge).collect();
        if cand.is_empty() {
            return;
        }
        cand.sort_by(|x, y| y.0.total_cmp(&x.0).then((x.1, x.2).cmp(&(y.1, y.2))));
        let mut touched = vec![false; m.triangles.len()];
        let longest_of = |m: &TriMesh, t: usize, l: f64| {
            let tr = m.triangles[t];
            (0..3).all(|k| len(m, tr[k], tr[(k + 1) % 3]) <= l)
        };
        let mut did = false;
        for (l, a, b) in cand {
            let t1 = e[&(a, b)] as usize;
            let t2 = e[&(b, a)] as usize;
            if touched[t1] || touched[t2] || !longest_of(m, t1, l) || !longest_of(m, t2, l) {
                continue;
            }
            touched[t1] = true;
            touched[t2] = true;
            split_edge(m, t1, t2, a, b);
            touched.push(true);
            touched.push(true);
            did = true;
        }
        if !did {
            // Cannot happen (the globally longest edge is longest in both its triangles).
            return;
        }
    }
}

/// Normal axis of a triangle lying in an axis-aligned plane, if it does.
fn axis_plane(m: &TriMesh, t: &[u32; 3]) -> Option<usize> {
    let [a, b, c] = t.map(|i| m.vertices[i as usize]);
    (0..3).find(|&k| a[k] == b[k] && b[k] == c[k])
}

/// Move vertices of flat axis-aligned patches within their plane (or along their axis-aligned
/// crease) by up to `amp` of their shortest edge, never folding a triangle.
pub fn jitter_flat_patches(m: &mut TriMesh, amp: f64, rng: &mut ChaCha8Rng) {
    let n = m.vertices.len();
    let mut vt: Vec<Vec<u32>> = vec![Vec::new(); n];
    for (i, t) in m.triangles.iter().enumerate() {
        for &v in t {
            vt[v as usize].push(i as u32);
        }
    }
    for v in 0..n {
        let mut fixed = [false; 3];
        let mut ok = true;
        for &t in &vt[v] {
            match axis_plane(m, &m.triangles[t as usize]) {
                Some(k) => fixed[k] = true,
                None => ok = false,
            }
        }
        if !ok || fixed.iter().all(|&f| f) {
            continue;
        }
        let area2 = |m: &TriMesh, t: u32| -> f64 {
            let tr = m.triangles[t as usize];
            let k = axis_plane(m, &tr).unwrap();
            let (i, j) = ((k + 1) % 3, (k + 2) % 3);
            let [a, b, c] = tr.map(|q| m.vertices[q as usize]);
            (b[i] - a[i]) * (c[j] - a[j]) - (b[j] - a[j]) * (c[i] - a[i])
        };
        let before: Vec<f64> = vt[v].iter().map(|&t| area2(m, t)).collect();
        let mut lmin = f64::INFINITY;
        for &t in &vt[v] {
            for &q in &m.triangles[t as usize] {
                if q as usize != v {
                    lmin = lmin.min(dist(&m.vertices[v], &m.vertices[q as usize]));
                }
            }
        }
        let old = m.vertices[v];
        let mut p = old;
        for k in 0..3 {
            if !fixed[k] {
                p[k] += amp * lmin * rng.gen_range(-1.0..1.0);
            }
        }
        m.vertices[v] = p;
        let good = vt[v].iter().zip(&before).all(|(&t, &b)| {
            let a = area2(m, t);
            a.signum() == b.signum() && a.abs() > 0.5 * b.abs()
        });
        if !good {
            m.vertices[v] = old;
        }
    }
}

/// Lawson flips inside exactly flat patches until each is 2D-Delaunay.
pub fn delaunay_flip_flat(m: &mut TriMesh) {
    for _pass in 0..50 {
        let e = directed_edges(m);
        let mut touched = vec![false; m.triangles.len()];
        let mut keys: Vec<(u32, u32)> = e.keys().filter(|(a, b)| a < b).cloned().collect();
        keys.sort_unstable();
        let mut did = false;
        for (u, v) in keys {
            let (t1, t2) = (e[&(u, v)] as usize, e[&(v, u)] as usize);
            if touched[t1] || touched[t2] {
                continue;
            }
            let third = |t: [u32; 3]| *t.iter().find(|&&x| x != u && x != v).unwrap();
            let a = third(m.triangles[t1]);
            let b = third(m.triangles[t2]);
            let p = |i: u32| m.vertices[i as usize];
            if orient(&p(u), &p(v), &p(a), &p(b)) != 0.0 || e.contains_key(&(a, b)) || e.contains_key(&(b, a)) {
                continue;
            }
            // Apex off the plane, on the outer side of (u, v, a).
            let nrm = cross(&sub(&p(v), &p(u)), &sub(&p(a), &p(u)));
            let l = norm(&nrm).sqrt();
            if l == 0.0 {
                continue;
            }
            let cen = scale(&add(&add(&p(u), &p(v)), &p(a)), 1.0 / 3.0);
            let apex = add(&cen, &scale(&nrm, 1.0 / l));
            let s = orient(&p(u), &p(v), &p(a), &apex);
            let inc = if s > 0.0 {
                crate::delaunay::insphere(&p(u), &p(v), &p(a), &apex, &p(b))
            } else {
                crate::delaunay::insphere(&p(v), &p(u), &p(a), &apex, &p(b))
            };
            if inc <= 0.0 {
                continue;
            }
            // Quad u, b, v, a (CCW): new triangles (u, b, a) and (b, v, a) must keep the side.
            let s1 = orient(&p(u), &p(b), &p(a), &apex);
            let s2 = orient(&p(b), &p(v), &p(a), &apex);
            if s1.signum() != s.signum() || s2.signum() != s.signum() {
                continue;
            }
            m.triangles[t1] = [u, b, a];
            m.triangles[t2] = [b, v, a];
            touched[t1] = true;
            touched[t2] = true;
            did = true;
        }
        if !did {
            return;
        }
    }
}

/// Interior points: jittered BCC lattice inside the surface, `gap` spacings from it.
fn interior_points(surf: &TriMesh, idx: &SurfaceIndex, o: &FillOptions, rng: &mut ChaCha8Rng) -> Vec<P3> {
    let (lo, hi) = crate::geom::bbox(&surf.vertices);
    let mut out = Vec::new();
    let lattice = |a: f64, keep: &dyn Fn(&P3) -> bool, out: &mut Vec<P3>, rng: &mut ChaCha8Rng| {
        let n = [0, 1, 2].map(|k| ((hi[k] - lo[k]) / a).ceil() as i64 + 1);
        for sub_lattice in 0..2 {
            let off = 0.5 * a * sub_lattice as f64;
            for iz in 0..n[2] {
                for iy in 0..n[1] {
                    for ix in 0..n[0] {
                        let mut p =
                            [lo[0] + off + ix as f64 * a, lo[1] + off + iy as f64 * a, lo[2] + off + iz as f64 * a];
                        for v in p.iter_mut() {
                            *v += o.jitter * a * rng.gen_range(-1.0..1.0);
                        }
                        if keep(&p) && !idx.closer_than(&p, o.gap * o.spacing_um) && idx.inside(&p) {
                            out.push(p);
                        }
                    }
                }
            }
        }
    };
    if o.grade {
        let depth = o.grade_depth * o.spacing_um;
        // Fine lattice near the surface, coarse (double) deep inside.
        lattice(o.spacing_um, &|p: &P3| idx.closer_than(p, depth), &mut out, rng);
        lattice(2.0 * o.spacing_um, &|p: &P3| !idx.closer_than(p, depth + o.spacing_um), &mut out, rng);
    } else {
        lattice(o.spacing_um, &|_| true, &mut out, rng);
    }
    out
}

fn face_key(a: u32, b: u32, c: u32) -> [u32; 3] {
    let mut k = [a, b, c];
    k.sort_unstable();
    k
}

/// Inside tets of a triangulation whose faces include every surface triangle: flood fill from
/// the bounding tetrahedron, never crossing a surface triangle.
fn classify(dt: &Delaunay, surf_faces: &HashSet<[u32; 3]>) -> Vec<bool> {
    let nt = dt.tets.len();
    let mut outside = vec![false; nt];
    let mut stack: Vec<u32> = Vec::new();
    for t in 0..nt {
        if dt.alive[t] && !dt.is_finite(t) {
            outside[t] = true;
            stack.push(t as u32);
        }
    }
    while let Some(t) = stack.pop() {
        let tv = dt.tets[t as usize];
        for j in 0..4 {
            let n = dt.nbr[t as usize][j];
            if n == crate::delaunay::NONE || outside[n as usize] {
                continue;
            }
            let f = FACE[j];
            if surf_faces.contains(&face_key(tv[f[0]], tv[f[1]], tv[f[2]])) {
                continue;
            }
            outside[n as usize] = true;
            stack.push(n);
        }
    }
    (0..nt).map(|t| dt.alive[t] && !outside[t]).collect()
}

struct Built {
    dt: Delaunay,
    inside: Vec<bool>,
}

/// Triangulate, recover the surface (clearing diametral balls, splitting edges), classify.
fn build(
    surf: &mut TriMesh,
    interior: &mut Vec<P3>,
    stats: &mut FillStats,
    seed: u64,
    spacing: f64,
    steiner_budget: usize,
    mut start: Option<Delaunay>,
) -> Result<Built, BlocksError> {
    const MAX_ROUNDS: usize = 40;
    for round in 0..MAX_ROUNDS {
        let ns = surf.vertices.len();
        let mut pts = surf.vertices.clone();
        pts.extend_from_slice(interior);
        // `start`: the triangulation of exactly these points, when the caller has it.
        let dt = match start.take() {
            Some(d) => d,
            None => Delaunay::new(&pts, seed),
        };
        if let Some(&d) = dt.duplicates.first() {
            return Err(BlocksError::NotClosed { detail: format!("point {d} duplicates another vertex") });
        }
        let mut faces: HashSet<[u32; 3]> = HashSet::with_capacity_and_hasher(dt.tets.len() * 2, Default::default());
        for (t, tv) in dt.tets.iter().enumerate() {
            if dt.alive[t] {
                for f in FACE {
                    faces.insert(face_key(tv[f[0]], tv[f[1]], tv[f[2]]));
                }
            }
        }
        let missing: Vec<usize> = (0..surf.triangles.len())
            .filter(|&i| {
                let t = surf.triangles[i];
                !faces.contains(&face_key(t[0], t[1], t[2]))
            })
            .collect();
        stats.recovery_rounds = round;
        if missing.is_empty() {
            let surf_faces: HashSet<[u32; 3]> = surf.triangles.iter().map(|t| face_key(t[0], t[1], t[2])).collect();
            let inside = classify(&dt, &surf_faces);
            return Ok(Built { dt, inside });
        }
        if round + 1 == MAX_ROUNDS || stats.steiner_points > steiner_budget {
            let t = surf.triangles[missing[0]];
            let c = scale(
                &add(&add(&surf.vertices[t[0] as usize], &surf.vertices[t[1] as usize]), &surf.vertices[t[2] as usize]),
                1.0 / 3.0,
            );
            return Err(BlocksError::Recovery {
                missing: missing.len(),
                rounds: round + 1,
                steiner: stats.steiner_points,
                budget: steiner_budget,
                first: format!("triangle near ({:.3}, {:.3}, {:.3})", c[0], c[1], c[2]),
                min_angle_deg: f64::NAN,
                sharpest_crease_deg: f64::NAN,
            });
        }
        let grid = PointGrid::new(interior, spacing);
        let mut remove = vec![false; interior.len()];
        let mut splits: Vec<(u32, u32, f64)> = Vec::new();
        let mut near = Vec::new();
        for &i in &missing {
            let t = surf.triangles[i];
            let [a, b, c] = t.map(|q| surf.vertices[q as usize]);
            let (cc, r) = tri_circumcircle(&a, &b, &c);
            near.clear();
            let l = [dist(&a, &b), dist(&b, &c), dist(&c, &a)];
            let k = (0..3).max_by(|&x, &y| l[x].total_cmp(&l[y])).unwrap();
            let p = [a, b, c];
            let (pu, pv, pw) = (p[k], p[(k + 1) % 3], p[(k + 2) % 3]);
            // A cap (angle > 120° opposite the longest edge) has a huge circumball: clearing it
            // would empty a large region and a midpoint split leaves two caps. Split it at the
            // foot of its apex instead (two near-right triangles of small circumradius).
            let uv = sub(&pv, &pu);
            let (eu, ew) = (sub(&pu, &pw), sub(&pv, &pw));
            let cap = dot(&eu, &ew) < -0.5 * norm(&eu) * norm(&ew);
            if !cap {
                grid.within(interior, &cc, r * (1.0 + 1e-9), &mut near);
            }
            if near.is_empty() {
                let (u, v) = (t[k], t[(k + 1) % 3]);
                let s = if cap { (dot(&sub(&pw, &pu), &uv) / dot(&uv, &uv)).clamp(0.2, 0.8) } else { 0.5 };
                let s = if u < v { s } else { 1.0 - s };
                splits.push((u.min(v), u.max(v), s));
            } else {
                for &q in &near {
                    remove[q as usize] = true;
                }
            }
        }
        let _ = ns;
        let before = interior.len();
        let mut k = 0;
        interior.retain(|_| {
            k += 1;
            !remove[k - 1]
        });
        stats.removed_interior_points += before - interior.len();
        splits.sort_by(|x, y| (x.0, x.1).cmp(&(y.0, y.1)).then(x.2.total_cmp(&y.2)));
        splits.dedup_by_key(|x| (x.0, x.1));
        // One edge map per round, patched after each split: rebuilding it per split made
        // recovery quadratic and coarse grains (few, long surface edges) took minutes.
        let mut e = directed_edges(surf);
        for (u, v, sp) in splits {
            if let (Some(&t1), Some(&t2)) = (e.get(&(u, v)), e.get(&(v, u))) {
                split_edge_at(surf, t1 as usize, t2 as usize, u, v, sp);
                e.remove(&(u, v));
                e.remove(&(v, u));
                let n = surf.triangles.len();
                for t in [t1 as usize, t2 as usize, n - 2, n - 1] {
                    let tr = surf.triangles[t];
                    for k in 0..3 {
                        e.insert((tr[k], tr[(k + 1) % 3]), t as u32);
                    }
                }
                stats.steiner_points += 1;
            }
        }
    }
    unreachable!()
}

fn tet_points(points: &[P3], t: &[u32; 4]) -> [P3; 4] {
    t.map(|i| points[i as usize])
}

/// The lattice jitter must lie in [0, [`MAX_LATTICE_JITTER`]] (a fraction of the lattice spacing).
pub fn check_lattice_jitter(jitter: f64) -> Result<(), BlocksError> {
    if (0.0..=MAX_LATTICE_JITTER).contains(&jitter) {
        Ok(())
    } else {
        Err(BlocksError::BadJitter { jitter, max: MAX_LATTICE_JITTER })
    }
}

/// Fill a closed surface with tetrahedral blocks.
pub fn fill(surface: &TriMesh, o: &FillOptions) -> Result<TetMesh, BlocksError> {
    check_closed(surface)?;
    check_self_intersection(surface)?;
    if !(o.spacing_um > 0.0 && o.surface_edge_um > 0.0) {
        return Err(BlocksError::BadSize { detail: "edge lengths must be positive".into() });
    }
    check_lattice_jitter(o.jitter)?;
    let mut stats =
        FillStats { spacing_um: o.spacing_um, surface_triangles_in: surface.triangles.len(), ..Default::default() };
    let mut rng = ChaCha8Rng::seed_from_u64(o.seed);
    let mut surf = surface.clone();
    // Bisection halves edges: allow 1.25x so the mean surface edge stays near the target.
    refine_surface(&mut surf, 1.25 * o.surface_edge_um);
    jitter_flat_patches(&mut surf, 0.15, &mut rng);
    delaunay_flip_flat(&mut surf);
    if o.min_surface_edge_um > 0.0 {
        check_min_edge(&surf, o.min_surface_edge_um)?;
    }
    stats.surface_volume_um3 = surf.signed_volume();
    let idx_tris = surf.triangles.clone();
    let idx_verts = surf.vertices.clone();
    let idx = SurfaceIndex::new(&idx_verts, &idx_tris, o.spacing_um);
    let mut interior = interior_points(&surf, &idx, o, &mut rng);
    // Recovery work budget: surface Steiner points, relative to the prepared surface. A good
    // surface needs a few per cent; one that keeps splitting is nearly self-touching.
    let steiner_budget = surf.triangles.len() / 2 + 64;
    let shape = surface_shape(&surf);
    let with_shape = |e: BlocksError| match e {
        BlocksError::Recovery { missing, rounds, steiner, budget, first, .. } => BlocksError::Recovery {
            missing,
            rounds,
            steiner,
            budget,
            first,
            min_angle_deg: shape.0,
            sharpest_crease_deg: shape.1,
        },
        e => e,
    };
    let mut built =
        build(&mut surf, &mut interior, &mut stats, o.seed, o.spacing_um, steiner_budget, None).map_err(with_shape)?;

    // Boundary layer: interior points keep `gap` from the surface, so blocks between the
    // surface and the first lattice layer get edges longer than the target. Split such edges
    // (at least one surface end, not a surface edge) at their midpoint where that point is
    // inside, clear of the surface and of other points, then re-triangulate.
    if o.max_edge_um > 0.0 {
        for _ in 0..2 {
            let ns = surf.vertices.len();
            let mut pts = surf.vertices.clone();
            pts.extend_from_slice(&interior);
            let surf_edges: HashSet<(u32, u32)> = surf
                .triangles
                .iter()
                .flat_map(|t| [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])])
                .map(|(a, b)| (a.min(b), a.max(b)))
                .collect();
            let mut long: Vec<(u32, u32)> = Vec::new();
            for t in 0..built.dt.tets.len() {
                if !built.inside[t] {
                    continue;
                }
                let tv = built.dt.tets[t];
                for i in 0..4 {
                    for j in i + 1..4 {
                        let (a, b) = (tv[i].min(tv[j]), tv[i].max(tv[j]));
                        if (a as usize) < ns
                            && !surf_edges.contains(&(a, b))
                            && dist(&pts[a as usize], &pts[b as usize]) > o.max_edge_um
                        {
                            long.push((a, b));
                        }
                    }
                }
            }
            long.sort_unstable();
            long.dedup();
            let grid = PointGrid::new(&pts, 0.5 * o.spacing_um);
            let mut added: Vec<P3> = Vec::new();
            let mut near = Vec::new();
            for (a, b) in long {
                let m = scale(&add(&pts[a as usize], &pts[b as usize]), 0.5);
                near.clear();
                grid.within(&pts, &m, 0.5 * o.max_edge_um, &mut near);
                if !near.is_empty()
                    || added.iter().any(|q| dist(q, &m) < 0.5 * o.max_edge_um)
                    || idx.closer_than(&m, 0.3 * o.spacing_um)
                    || !idx.inside(&m)
                {
                    continue;
                }
                added.push(m);
            }
            if added.is_empty() {
                break;
            }
            stats.boundary_layer_points += added.len();
            interior.extend_from_slice(&added);
            // Insert the new points into the triangulation instead of rebuilding it (the
            // rebuilds were a third of a small grain's fill).
            let mut dt = built.dt;
            dt.insert_points(&added, o.seed);
            built = build(&mut surf, &mut interior, &mut stats, o.seed, o.spacing_um, steiner_budget, Some(dt))
                .map_err(with_shape)?;
        }
    }

    // Sliver removal. First topological moves on the blocks (module `improve`: edge removal,
    // 2-3 flips, star smoothing, interior insertion; they keep the surface); only if slivers
    // remain, perturb interior vertices of the Delaunay slivers, re-triangulate and try again.
    // The flips alone clear column3's slivers at 60 µm and are 4-6x cheaper than a perturbation
    // round (each rebuilds the triangulation).
    let mut round = 0;
    let (ns, pts, tets) = loop {
        let ns = surf.vertices.len();
        let mut pts = surf.vertices.clone();
        pts.extend_from_slice(&interior);
        let mut tets = Vec::new();
        for t in 0..built.dt.tets.len() {
            if built.inside[t] {
                let tv = built.dt.tets[t];
                let tp = tet_points(&pts, &tv);
                if orient(&tp[0], &tp[1], &tp[2], &tp[3]) > 0.0 {
                    tets.push(tv);
                }
            }
        }
        let delaunay_pts = pts.clone();
        let surf_faces: HashSet<[u32; 3]> = surf.triangles.iter().map(|t| face_key(t[0], t[1], t[2])).collect();
        let fs = crate::improve::flip_slivers(&mut pts, &mut tets, &surf_faces, o.min_dihedral_deg);
        if round == 0 {
            stats.slivers_before_perturbation = fs.slivers_before;
        }
        stats.slivers_before_flips = fs.slivers_before;
        stats.flip_edge_removals += fs.edge_removals;
        stats.flips23 += fs.flips23;
        stats.sliver_insertions += fs.insertions;
        stats.perturbation_rounds = round;
        // Perturbation helps a few stubborn slivers; many after the flips means the grain is
        // thinner than the blocks (no placement of interior points helps), so stop there.
        if fs.slivers_after == 0 || round >= o.perturb_rounds || fs.slivers_after > 16 + tets.len() / 50 {
            break (ns, pts, tets);
        }
        let bad: Vec<usize> = (0..built.dt.tets.len())
            .filter(|&t| {
                built.inside[t] && min_dihedral_deg(&tet_points(&delaunay_pts, &built.dt.tets[t])) < o.min_dihedral_deg
            })
            .collect();
        let moved = perturb(&delaunay_pts, ns, &built, &bad, &surf, &idx, o, &mut rng);
        if moved.is_empty() {
            break (ns, pts, tets);
        }
        stats.perturbed_vertices += moved.len();
        for (v, q) in moved {
            interior[v - ns] = q;
        }
        built = build(&mut surf, &mut interior, &mut stats, o.seed, o.spacing_um, steiner_budget, None)
            .map_err(with_shape)?;
        round += 1;
    };
    // Drop points used by no block (interior points cut off by recovery cannot be; keep all
    // surface points so the surface indexing stays valid).
    let mut used = vec![false; pts.len()];
    for t in &tets {
        for &v in t {
            used[v as usize] = true;
        }
    }
    let mut remap = vec![u32::MAX; pts.len()];
    let mut new_pts = Vec::with_capacity(pts.len());
    for (i, p) in pts.iter().enumerate() {
        if i < ns || used[i] {
            remap[i] = new_pts.len() as u32;
            new_pts.push(*p);
        }
    }
    // Deterministic block order: by Hilbert-ish sort of the lowest vertex id after remap.
    let mut tets: Vec<[u32; 4]> = tets.into_iter().map(|t| t.map(|v| remap[v as usize])).collect();
    tets.sort_unstable_by_key(|t| {
        let m = *t.iter().min().unwrap();
        (m, *t)
    });
    stats.surface_triangles = surf.triangles.len();
    stats.surface_vertices = ns;
    stats.interior_points = new_pts.len() - ns;
    stats.union_volume_um3 = tets
        .iter()
        .map(|t| {
            crate::delaunay::tet_volume(
                &new_pts[t[0] as usize],
                &new_pts[t[1] as usize],
                &new_pts[t[2] as usize],
                &new_pts[t[3] as usize],
            )
        })
        .sum();
    Ok(TetMesh { points: new_pts, n_surface: ns, tets, surface: surf, stats })
}

/// One round of sliver-vertex perturbation. Returns (vertex, new position) for accepted moves.
#[allow(clippy::too_many_arguments)]
fn perturb(
    pts: &[P3],
    ns: usize,
    built: &Built,
    bad: &[usize],
    surf: &TriMesh,
    idx: &SurfaceIndex,
    o: &FillOptions,
    rng: &mut ChaCha8Rng,
) -> Vec<(usize, P3)> {
    let dt = &built.dt;
    let n = pts.len();
    let mut vt: Vec<Vec<u32>> = vec![Vec::new(); n];
    for t in 0..dt.tets.len() {
        if dt.is_finite(t) {
            for &v in &dt.tets[t] {
                vt[v as usize].push(t as u32);
            }
        }
    }
    let ring = |v: usize| -> Vec<u32> {
        let mut r: Vec<u32> = vt[v].iter().flat_map(|&t| dt.tets[t as usize]).filter(|&q| q as usize != v).collect();
        r.sort_unstable();
        r.dedup();
        r
    };
    let surf_set: HashSet<[u32; 3]> = surf.triangles.iter().map(|t| face_key(t[0], t[1], t[2])).collect();
    let mut done = vec![false; n];
    let mut moved = Vec::new();
    let mut cur = pts.to_vec();
    for &b in bad {
        let tv = dt.tets[b];
        let tp = tet_points(&cur, &tv);
        if min_dihedral_deg(&tp) >= o.min_dihedral_deg {
            continue;
        }
        let cc = tet_circumcenter(&tp);
        // Movers: the block's interior vertices, else interior neighbours nearest its circumcentre.
        let mut movers: Vec<usize> = tv.iter().map(|&v| v as usize).filter(|&v| v >= ns).collect();
        if movers.is_empty() {
            let mut nb: Vec<u32> = tv.iter().flat_map(|&v| ring(v as usize)).filter(|&q| q as usize >= ns).collect();
            nb.sort_unstable();
            nb.dedup();
            nb.sort_by(|&x, &y| dist(&cur[x as usize], &cc).total_cmp(&dist(&cur[y as usize], &cc)));
            movers = nb.into_iter().take(3).map(|q| q as usize).collect();
        }
        for v in movers {
            if done[v] {
                continue;
            }
            done[v] = true;
            let n1 = ring(v);
            let mut region: Vec<u32> = n1.clone();
            region.extend(tv.iter().filter(|&&q| q as usize != v));
            region.sort_unstable();
            region.dedup();
            let mut local: Vec<u32> =
                region.iter().flat_map(|&q| ring(q as usize)).filter(|&q| q as usize != v).collect();
            local.extend(&region);
            local.sort_unstable();
            local.dedup();
            let lmin = n1.iter().map(|&q| dist(&cur[q as usize], &cur[v])).fold(f64::INFINITY, f64::min);
            let score = |q: &P3| -> f64 {
                let mut lp: Vec<P3> = local.iter().map(|&i| cur[i as usize]).collect();
                lp.push(*q);
                let qi = local.len() as u32;
                let in_region: HashSet<u32> = local
                    .iter()
                    .enumerate()
                    .filter(|(_, g)| region.binary_search(g).is_ok())
                    .map(|(i, _)| i as u32)
                    .chain(std::iter::once(qi))
                    .collect();
                let ldt = Delaunay::new(&lp, 3);
                let gid = |i: u32| if i == qi { v as u32 } else { local[i as usize] };
                let mut s = 180.0f64;
                let mut faces: HashSet<[u32; 3]> = HashSet::default();
                for t in ldt.finite_tets() {
                    if !t.iter().all(|i| in_region.contains(i)) {
                        continue;
                    }
                    let g = t.map(gid);
                    for f in FACE {
                        faces.insert(face_key(g[f[0]], g[f[1]], g[f[2]]));
                    }
                    let p4 = t.map(|i| lp[i as usize]);
                    if g.iter().all(|&x| (x as usize) < ns) {
                        let c = scale(&add(&add(&p4[0], &p4[1]), &add(&p4[2], &p4[3])), 0.25);
                        if !idx.inside(&c) {
                            continue;
                        }
                    }
                    s = s.min(min_dihedral_deg(&p4));
                }
                // Every surface triangle within the region must stay a face.
                for &a in &region {
                    if (a as usize) >= ns {
                        continue;
                    }
                    for &t in &vt[a as usize] {
                        let tt = dt.tets[t as usize];
                        for f in FACE {
                            let k = face_key(tt[f[0]], tt[f[1]], tt[f[2]]);
                            if surf_set.contains(&k)
                                && k.iter().all(|x| region.binary_search(x).is_ok())
                                && !faces.contains(&k)
                            {
                                return -1.0;
                            }
                        }
                    }
                }
                s
            };
            let base = score(&cur[v]);
            let mut best = (base, cur[v]);
            for trial in 0..24 {
                let q = if trial < 6 && !tv.contains(&(v as u32)) {
                    let f = 0.25 + 0.15 * trial as f64;
                    add(&cur[v], &scale(&sub(&cc, &cur[v]), f))
                } else {
                    let r = 0.35 * lmin;
                    let d = [rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)];
                    add(&cur[v], &scale(&d, r))
                };
                if idx.closer_than(&q, 0.2 * o.spacing_um) || !idx.inside(&q) {
                    continue;
                }
                let s = score(&q);
                if s > best.0 {
                    best = (s, q);
                }
                if best.0 >= o.min_dihedral_deg + 5.0 {
                    break;
                }
            }
            if best.0 > base {
                cur[v] = best.1;
                moved.push((v, best.1));
            }
        }
    }
    moved
}
