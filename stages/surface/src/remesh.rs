//! Isotropic remeshing to a target edge length (Botsch & Kobbelt 2004, "A remeshing approach
//! to multiresolution modeling"): per iteration split edges longer than 4/3 L, collapse edges
//! shorter than 4/5 L, flip edges to bring valences towards 6, relax vertices tangentially and
//! project them back onto the input surface (closest point, over a grid of its triangles).
//!
//! Every collapse and flip is checked first: the link condition (so the mesh stays a
//! 2-manifold of the same topology), no vertex below valence 3, no new edge above 4/3 L, and
//! no triangle whose normal turns by more than [`RemeshOptions::max_normal_turn_deg`] or
//! becomes degenerate. A relaxation step that would flip a triangle is undone for its
//! vertices. A final offset along the vertex normals restores the enclosed volume.

use crate::spatial::TriangleGrid;
use crate::{SurfaceError, TriMesh};
use rayon::prelude::*;

/// Remeshing parameters.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RemeshOptions {
    /// Split / collapse / flip / relax rounds.
    pub iterations: usize,
    /// Largest turn of any triangle normal a collapse or flip may cause, degrees.
    pub max_normal_turn_deg: f64,
    /// Restore the input's enclosed volume by a normal offset at the end.
    pub restore_volume: bool,
    /// Relative volume tolerance of that restoration.
    pub volume_tolerance: f64,
    /// Check the result for self-intersections; if it has some, remesh again with half the
    /// allowed normal turn (twice at most), then give up with [`SurfaceError::InvalidMesh`].
    pub check_self_intersections: bool,
}

impl Default for RemeshOptions {
    fn default() -> Self {
        RemeshOptions {
            iterations: 6,
            max_normal_turn_deg: 60.0,
            restore_volume: true,
            volume_tolerance: 1e-4,
            check_self_intersections: true,
        }
    }
}

type V3 = [f64; 3];
fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn scale(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: V3, b: V3) -> V3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
fn len(a: V3) -> f64 {
    dot(a, a).sqrt()
}
fn tri_n(a: V3, b: V3, c: V3) -> V3 {
    cross(sub(b, a), sub(c, a))
}

/// A mutable triangle mesh with vertex-to-face lists.
struct Work {
    p: Vec<V3>,
    tri: Vec<[u32; 3]>,
    alive: Vec<bool>,
    vf: Vec<Vec<u32>>,
    /// Cosine of the largest allowed normal turn.
    cos_turn: f64,
    /// Smallest allowed doubled triangle area, µm².
    min_n: f64,
}

impl Work {
    fn new(m: &TriMesh, cos_turn: f64, l: f64) -> Self {
        let mut vf = vec![Vec::new(); m.vertices.len()];
        for (f, t) in m.triangles.iter().enumerate() {
            for &v in t {
                vf[v as usize].push(f as u32);
            }
        }
        Work {
            p: m.vertices.clone(),
            tri: m.triangles.clone(),
            alive: vec![true; m.triangles.len()],
            vf,
            cos_turn,
            min_n: 1e-8 * l * l,
        }
    }

    fn normal(&self, f: u32) -> V3 {
        let t = self.tri[f as usize];
        tri_n(self.p[t[0] as usize], self.p[t[1] as usize], self.p[t[2] as usize])
    }

    /// The faces (a, b, c) and (b, a, d) of edge a-b, with c and d; None unless exactly two.
    fn edge(&self, a: u32, b: u32) -> Option<(u32, u32, u32, u32)> {
        let (mut f1, mut f2) = (None, None);
        let mut n = 0;
        for &f in &self.vf[a as usize] {
            let t = self.tri[f as usize];
            let i = t.iter().position(|&x| x == a)?;
            let (nx, pv) = (t[(i + 1) % 3], t[(i + 2) % 3]);
            if nx == b {
                f1 = Some((f, pv));
                n += 1;
            } else if pv == b {
                f2 = Some((f, nx));
                n += 1;
            }
        }
        match (f1, f2) {
            (Some((f1, c)), Some((f2, d))) if n == 2 => Some((f1, f2, c, d)),
            _ => None,
        }
    }

    fn neighbours(&self, v: u32, out: &mut Vec<u32>) {
        out.clear();
        // Closed manifold: each neighbour is the successor of v in exactly one face.
        for &f in &self.vf[v as usize] {
            let t = self.tri[f as usize];
            let i = if t[0] == v {
                0
            } else if t[1] == v {
                1
            } else {
                2
            };
            let w = t[(i + 1) % 3];
            if !out.contains(&w) {
                out.push(w);
            }
        }
    }

    fn edges(&self) -> Vec<(u32, u32)> {
        let mut e = Vec::with_capacity(self.tri.len() * 3 / 2);
        for (f, t) in self.tri.iter().enumerate() {
            if !self.alive[f] {
                continue;
            }
            for j in 0..3 {
                let (a, b) = (t[j], t[(j + 1) % 3]);
                if a < b {
                    e.push((a, b));
                }
            }
        }
        e
    }

    fn elen(&self, a: u32, b: u32) -> f64 {
        len(sub(self.p[a as usize], self.p[b as usize]))
    }

    fn remove_face_from(&mut self, v: u32, f: u32) {
        let l = &mut self.vf[v as usize];
        if let Some(i) = l.iter().position(|&x| x == f) {
            l.swap_remove(i);
        }
    }

    fn split(&mut self, a: u32, b: u32) -> bool {
        let Some((f1, f2, c, d)) = self.edge(a, b) else { return false };
        let m = self.p.len() as u32;
        self.p.push(scale(add(self.p[a as usize], self.p[b as usize]), 0.5));
        self.vf.push(Vec::new());
        let f3 = self.tri.len() as u32;
        let f4 = f3 + 1;
        self.tri[f1 as usize] = [a, m, c];
        self.tri.push([m, b, c]);
        self.tri[f2 as usize] = [b, m, d];
        self.tri.push([m, a, d]);
        self.alive.push(true);
        self.alive.push(true);
        self.remove_face_from(a, f2);
        self.vf[a as usize].push(f4);
        self.remove_face_from(b, f1);
        self.vf[b as usize].push(f3);
        self.vf[c as usize].push(f3);
        self.vf[d as usize].push(f4);
        self.vf[m as usize].extend_from_slice(&[f1, f3, f2, f4]);
        true
    }

    /// Whether moving the faces of `vs` (except `skip`) by substituting `subst` keeps
    /// every normal within the allowed turn and non-degenerate.
    fn faces_ok(&self, vs: &[u32], skip: &[u32], subst: &dyn Fn(u32) -> V3) -> bool {
        // The neighbourhood's mean normal: a reference that successive operations cannot
        // turn step by step into a fold.
        let mut nn = [0.0; 3];
        for &v in vs {
            for &f in &self.vf[v as usize] {
                nn = add(nn, self.normal(f));
            }
        }
        let lnn = len(nn);
        for &v in vs {
            for &f in &self.vf[v as usize] {
                if skip.contains(&f) {
                    continue;
                }
                let t = self.tri[f as usize];
                let old = self.normal(f);
                let new = tri_n(subst(t[0]), subst(t[1]), subst(t[2]));
                let (lo, ln) = (len(old), len(new));
                if ln <= self.min_n || dot(nn, new) < self.cos_turn * lnn * ln {
                    return false;
                }
                if lo > self.min_n && dot(old, new) < self.cos_turn * lo * ln {
                    return false;
                }
                if lo <= self.min_n && dot(old, new) < 0.0 {
                    return false;
                }
            }
        }
        true
    }

    fn collapse(&mut self, a: u32, b: u32, hi: f64, na: &mut Vec<u32>, nb: &mut Vec<u32>) -> bool {
        let Some((f1, f2, c, d)) = self.edge(a, b) else { return false };
        if c == d || self.vf[c as usize].len() <= 3 || self.vf[d as usize].len() <= 3 {
            return false;
        }
        self.neighbours(a, na);
        self.neighbours(b, nb);
        // Link condition: a and b share exactly the neighbours c and d.
        let common = na.iter().filter(|x| nb.contains(x)).count();
        if common != 2 {
            return false;
        }
        let m = scale(add(self.p[a as usize], self.p[b as usize]), 0.5);
        if na.iter().chain(nb.iter()).any(|&w| w != a && w != b && len(sub(self.p[w as usize], m)) > hi) {
            return false;
        }
        let subst = |v: u32| if v == a || v == b { m } else { self.p[v as usize] };
        if !self.faces_ok(&[a, b], &[f1, f2], &subst) {
            return false;
        }
        // Apply: a disappears into b, which moves to the midpoint.
        self.alive[f1 as usize] = false;
        self.alive[f2 as usize] = false;
        for v in [a, b, c, d] {
            self.remove_face_from(v, f1);
            self.remove_face_from(v, f2);
        }
        let fa = std::mem::take(&mut self.vf[a as usize]);
        for &f in &fa {
            for x in self.tri[f as usize].iter_mut() {
                if *x == a {
                    *x = b;
                }
            }
        }
        self.vf[b as usize].extend_from_slice(&fa);
        self.p[b as usize] = m;
        true
    }

    fn flip(&mut self, a: u32, b: u32, buf: &mut Vec<u32>) -> bool {
        let Some((f1, f2, c, d)) = self.edge(a, b) else { return false };
        if c == d {
            return false;
        }
        let val = |v: u32| self.vf[v as usize].len() as i64;
        let (va, vb, vc, vd) = (val(a), val(b), val(c), val(d));
        if va <= 3 || vb <= 3 {
            return false;
        }
        let dev = |x: i64| (x - 6) * (x - 6);
        let before = dev(va) + dev(vb) + dev(vc) + dev(vd);
        let after = dev(va - 1) + dev(vb - 1) + dev(vc + 1) + dev(vd + 1);
        if after >= before {
            return false;
        }
        self.neighbours(c, buf);
        if buf.contains(&d) {
            return false;
        }
        let [pa, pb, pc, pd] = [a, b, c, d].map(|v| self.p[v as usize]);
        let (n1, n2) = (tri_n(pa, pd, pc), tri_n(pd, pb, pc));
        let (o1, o2) = (self.normal(f1), self.normal(f2));
        for n in [n1, n2] {
            let ln = len(n);
            if ln <= self.min_n {
                return false;
            }
            for o in [o1, o2] {
                let lo = len(o);
                if lo > self.min_n && dot(n, o) < self.cos_turn * ln * lo {
                    return false;
                }
            }
        }
        if dot(n1, n2) < self.cos_turn * len(n1) * len(n2) {
            return false;
        }
        self.tri[f1 as usize] = [a, d, c];
        self.tri[f2 as usize] = [d, b, c];
        self.remove_face_from(b, f1);
        self.vf[d as usize].push(f1);
        self.remove_face_from(a, f2);
        self.vf[c as usize].push(f2);
        true
    }

    fn vertex_normal(&self, v: u32) -> V3 {
        let mut n = [0.0; 3];
        for &f in &self.vf[v as usize] {
            n = add(n, self.normal(f));
        }
        let l = len(n);
        if l > 0.0 {
            scale(n, 1.0 / l)
        } else {
            n
        }
    }

    /// Tangential relaxation towards the neighbour centroid, then projection onto `target`.
    fn relax_project(&mut self, target: &TriangleGrid) {
        let nv = self.p.len();
        let live: Vec<bool> = (0..nv).map(|v| !self.vf[v].is_empty()).collect();
        let newp: Vec<V3> = (0..nv)
            .into_par_iter()
            .map(|v| {
                if !live[v] {
                    return self.p[v];
                }
                let mut nb = Vec::new();
                self.neighbours(v as u32, &mut nb);
                let mut q = [0.0; 3];
                for &w in &nb {
                    q = add(q, self.p[w as usize]);
                }
                q = scale(q, 1.0 / nb.len() as f64);
                let n = self.vertex_normal(v as u32);
                let p = self.p[v];
                let d = sub(q, p);
                let t = add(p, sub(d, scale(n, dot(n, d))));
                target.closest_point(t).map_or(t, |c| c.0)
            })
            .collect();
        let old = std::mem::replace(&mut self.p, newp);
        // Undo the move of the corners of any triangle that turned too far.
        for _ in 0..10 {
            let mut bad = Vec::new();
            for (f, t) in self.tri.iter().enumerate() {
                if !self.alive[f] {
                    continue;
                }
                let on = tri_n(old[t[0] as usize], old[t[1] as usize], old[t[2] as usize]);
                let nn = self.normal(f as u32);
                if len(nn) <= self.min_n || dot(on, nn) < self.cos_turn * len(on) * len(nn) {
                    bad.extend_from_slice(t);
                }
            }
            if bad.is_empty() {
                break;
            }
            for v in bad {
                self.p[v as usize] = old[v as usize];
            }
        }
    }

    fn to_mesh(&self) -> TriMesh {
        let mut m = TriMesh {
            vertices: self.p.clone(),
            triangles: self.tri.iter().zip(&self.alive).filter(|x| *x.1).map(|x| *x.0).collect(),
        };
        m.compact();
        m
    }
}

/// Remesh the closed manifold `mesh` towards edges of `target_edge_um`, keeping it on the
/// input surface, closed, manifold, outward, and (with `restore_volume`) of the same volume.
pub fn isotropic_remesh(mesh: &TriMesh, target_edge_um: f64, opts: &RemeshOptions) -> Result<TriMesh, SurfaceError> {
    if !(target_edge_um.is_finite() && target_edge_um > 0.0) {
        return Err(SurfaceError::BadParameter {
            name: "target_edge_um",
            value: target_edge_um.to_string(),
            reason: "must be a positive length in micrometres",
        });
    }
    if !(opts.max_normal_turn_deg > 0.0 && opts.max_normal_turn_deg < 180.0) {
        return Err(SurfaceError::BadParameter {
            name: "max_normal_turn_deg",
            value: opts.max_normal_turn_deg.to_string(),
            reason: "must lie strictly between 0 and 180 degrees",
        });
    }
    let topo = mesh.topology();
    if !(topo.is_watertight() && topo.is_manifold()) || mesh.triangles.is_empty() {
        return Err(SurfaceError::InvalidMesh(format!(
            "remeshing needs a closed, consistently oriented manifold; this one has {} boundary, {} non-manifold \
             and {} misoriented edges and {} pinched vertices",
            topo.boundary_edges, topo.nonmanifold_edges, topo.misoriented_edges, topo.nonmanifold_vertices
        )));
    }
    let target = TriangleGrid::new(mesh, 0.0);
    let mut turn = opts.max_normal_turn_deg;
    for attempt in 0..3 {
        let out = remesh_once(mesh, &target, target_edge_um, turn, opts);
        if !opts.check_self_intersections || crate::spatial::self_intersections(&out).is_empty() {
            return Ok(out);
        }
        if attempt == 2 {
            break;
        }
        turn *= 0.5;
    }
    Err(SurfaceError::InvalidMesh(format!(
        "the remeshed surface intersects itself even with normal turns limited to {turn:.0} degrees: the target \
         edge {target_edge_um} um is too coarse for this grain's shape; use a smaller target edge"
    )))
}

fn remesh_once(mesh: &TriMesh, target: &TriangleGrid, l: f64, turn_deg: f64, opts: &RemeshOptions) -> TriMesh {
    let (lo, hi) = (0.8 * l, 4.0 / 3.0 * l);
    let v0 = mesh.signed_volume();
    let mut w = Work::new(mesh, turn_deg.to_radians().cos(), l);
    let (mut b1, mut b2) = (Vec::new(), Vec::new());
    for _ in 0..opts.iterations {
        for _ in 0..8 {
            let mut n = 0;
            for (a, b) in w.edges() {
                if w.elen(a, b) > hi && w.split(a, b) {
                    n += 1;
                }
            }
            if n == 0 {
                break;
            }
        }
        for _ in 0..8 {
            let mut n = 0;
            for (a, b) in w.edges() {
                if w.vf[a as usize].is_empty() || w.vf[b as usize].is_empty() {
                    continue;
                }
                if w.elen(a, b) < lo && w.collapse(a, b, hi, &mut b1, &mut b2) {
                    n += 1;
                }
            }
            if n == 0 {
                break;
            }
        }
        for _ in 0..2 {
            let mut n = 0;
            for (a, b) in w.edges() {
                if w.flip(a, b, &mut b1) {
                    n += 1;
                }
            }
            if n == 0 {
                break;
            }
        }
        w.relax_project(target);
    }
    let mut out = w.to_mesh();
    if opts.restore_volume {
        restore_volume(&mut out, v0, opts.volume_tolerance);
    }
    out
}

/// Offset every vertex along its area-weighted normal so the enclosed volume becomes `v0`
/// (first order: δ = ΔV / A, a few rounds).
pub fn restore_volume(m: &mut TriMesh, v0: f64, tol: f64) {
    for _ in 0..4 {
        let v = m.signed_volume();
        if (v - v0).abs() <= tol * v0.abs() {
            return;
        }
        let a = m.area();
        if a <= 0.0 {
            return;
        }
        let delta = (v0 - v) / a;
        let mut n = vec![[0.0; 3]; m.vertices.len()];
        for (t, tri) in m.triangles.iter().enumerate() {
            let fnrm = m.triangle_normal2(t);
            for &v in tri {
                n[v as usize] = add(n[v as usize], fnrm);
            }
        }
        for (p, n) in m.vertices.iter_mut().zip(&n) {
            let l = len(*n);
            if l > 0.0 {
                *p = add(*p, scale(*n, delta / l));
            }
        }
    }
}
