//! Incremental 3D Delaunay triangulation (Bowyer–Watson) with exact predicates.
//!
//! * Predicates: Shewchuk's adaptive exact `orient3d`/`insphere` (`robust` crate), so no
//!   tetrahedron is ever inverted by round-off.
//! * Co-spherical points: symbolic perturbation of the lifted points (Devillers & Teillaud,
//!   "Perturbations and vertex removal in a 3D Delaunay triangulation", SODA 2003, the scheme
//!   of CGAL's `side_of_oriented_sphere`), ordered by input index, so ties are broken
//!   consistently and the result is unique.
//! * Insertion order: BRIO (Amenta, Choi & Rote 2003) rounds, each sorted along a Hilbert
//!   curve, so the walking point location (remembering stochastic walk, Devillers, Pion &
//!   Teillaud 2002) from the previous insertion is short.
//! * Infinity: a bounding tetrahedron 1e5 times the point set's size; tets touching its four
//!   vertices are not part of [`Delaunay::finite_tets`].
//!
//! Tetrahedra are positively oriented: `orient(a, b, c, d) > 0`, i.e. the right-handed volume
//! `det[b-a, c-a, d-a] / 6` is positive.

#![allow(clippy::needless_range_loop)]

use crate::geom::bbox;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use robust::Coord3D;

/// Marker for "no tetrahedron".
pub const NONE: u32 = u32::MAX;

/// Vertices of the face opposite vertex `j`, counter-clockwise seen from outside the tet.
pub const FACE: [[usize; 3]; 4] = [[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]];

#[inline]
fn c3(p: &[f64; 3]) -> Coord3D<f64> {
    Coord3D { x: p[0], y: p[1], z: p[2] }
}

/// Exact orientation: positive when `(a, b, c, d)` has positive right-handed volume
/// (`d` on the side of plane `abc` where `abc` is seen clockwise... i.e. `abc` counter-clockwise
/// seen from the side opposite `d`).
#[inline]
pub fn orient(a: &[f64; 3], b: &[f64; 3], c: &[f64; 3], d: &[f64; 3]) -> f64 {
    -robust::orient3d(c3(a), c3(b), c3(c), c3(d))
}

/// Exact in-sphere test: positive when `e` is strictly inside the sphere through the
/// positively oriented tet `(a, b, c, d)`, negative outside, zero on it.
#[inline]
pub fn insphere(a: &[f64; 3], b: &[f64; 3], c: &[f64; 3], d: &[f64; 3], e: &[f64; 3]) -> f64 {
    robust::insphere(c3(b), c3(a), c3(c), c3(d), c3(e))
}

/// Hilbert-curve index of a point quantised to `bits` bits per axis (Skilling 2004,
/// "Programming the Hilbert curve").
fn hilbert_index(mut x: [u32; 3], bits: u32) -> u64 {
    let m = 1u32 << (bits - 1);
    let mut q = m;
    while q > 1 {
        let p = q - 1;
        for i in 0..3 {
            if x[i] & q != 0 {
                x[0] ^= p;
            } else {
                let t = (x[0] ^ x[i]) & p;
                x[0] ^= t;
                x[i] ^= t;
            }
        }
        q >>= 1;
    }
    for i in 1..3 {
        x[i] ^= x[i - 1];
    }
    let mut t = 0;
    q = m;
    while q > 1 {
        if x[2] & q != 0 {
            t ^= q - 1;
        }
        q >>= 1;
    }
    for v in x.iter_mut() {
        *v ^= t;
    }
    let mut h = 0u64;
    for b in (0..bits).rev() {
        for v in x {
            h = (h << 1) | ((v >> b) & 1) as u64;
        }
    }
    h
}

/// BRIO insertion order: random rounds of doubling size, each sorted along a Hilbert curve.
pub fn brio_order(points: &[[f64; 3]], seed: u64) -> Vec<u32> {
    let n = points.len();
    let mut order: Vec<u32> = (0..n as u32).collect();
    if n == 0 {
        return order;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x6272_696f);
    order.shuffle(&mut rng);
    let (lo, hi) = bbox(points);
    let ext = (0..3).map(|k| hi[k] - lo[k]).fold(0.0f64, f64::max).max(f64::MIN_POSITIVE);
    const BITS: u32 = 10;
    let scale = ((1u32 << BITS) - 1) as f64 / ext;
    let key = |i: u32| {
        let p = points[i as usize];
        let q = [0, 1, 2].map(|k| (((p[k] - lo[k]) * scale) as u32).min((1 << BITS) - 1));
        hilbert_index(q, BITS)
    };
    // Rounds: [0, n/2^k), ..., [n/4, n/2), [n/2, n).
    let mut bounds = vec![n];
    let mut m = n;
    while m > 64 {
        m /= 2;
        bounds.push(m);
    }
    bounds.push(0);
    bounds.reverse();
    // Keys computed once per point (not per comparison: that was ~13 % of a column3 run).
    let keys: Vec<u64> = (0..n as u32).map(key).collect();
    for w in bounds.windows(2) {
        order[w[0]..w[1]].sort_unstable_by_key(|&i| (keys[i as usize], i));
    }
    order
}

/// A Delaunay tetrahedralisation of a point set.
#[derive(Debug, Clone)]
pub struct Delaunay {
    /// Input points followed by the four bounding vertices.
    pub points: Vec<[f64; 3]>,
    /// Number of input points (vertex ids below this are real points).
    pub n_input: usize,
    /// Tet vertex ids, positively oriented (dead slots included, see `alive`).
    pub tets: Vec<[u32; 4]>,
    /// `nbr[t][j]`: tet across the face opposite vertex `j`, or [`NONE`].
    pub nbr: Vec<[u32; 4]>,
    /// Whether each tet slot is in use.
    pub alive: Vec<bool>,
    /// Input points not inserted because they duplicate an earlier point.
    pub duplicates: Vec<u32>,
    free: Vec<u32>,
    mark: Vec<u32>,
    epoch: u32,
    rng: u64,
}

/// What a point insertion did.
enum Inserted {
    Done(u32),
    Duplicate,
}

impl Delaunay {
    /// Triangulate `points` (any number, duplicates skipped); `seed` fixes the insertion order.
    pub fn new(points: &[[f64; 3]], seed: u64) -> Delaunay {
        let n = points.len();
        let (lo, hi) = if n > 0 { bbox(points) } else { ([0.0; 3], [1.0; 3]) };
        let c = [0, 1, 2].map(|k| 0.5 * (lo[k] + hi[k]));
        let r = (0..3).map(|k| hi[k] - lo[k]).fold(0.0f64, f64::max).max(1.0);
        let s = 1e5 * r;
        let mut pts = points.to_vec();
        let dirs = [[1.0, 1.0, 1.0], [1.0, -1.0, -1.0], [-1.0, 1.0, -1.0], [-1.0, -1.0, 1.0]];
        for d in dirs {
            pts.push([c[0] + s * d[0], c[1] + s * d[1], c[2] + s * d[2]]);
        }
        let b = n as u32;
        let mut t0 = [b, b + 1, b + 2, b + 3];
        if orient(&pts[t0[0] as usize], &pts[t0[1] as usize], &pts[t0[2] as usize], &pts[t0[3] as usize]) < 0.0 {
            t0.swap(2, 3);
        }
        let mut dt = Delaunay {
            points: pts,
            n_input: n,
            tets: vec![t0],
            nbr: vec![[NONE; 4]],
            alive: vec![true],
            duplicates: Vec::new(),
            free: Vec::new(),
            mark: vec![0],
            epoch: 0,
            rng: seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1,
        };
        let order = brio_order(points, seed);
        let mut last = 0u32;
        for &i in &order {
            match dt.insert(i, last) {
                Inserted::Done(t) => last = t,
                Inserted::Duplicate => dt.duplicates.push(i),
            }
        }
        dt.duplicates.sort_unstable();
        dt
    }

    /// Insert more points into the triangulation (BRIO order, `seed`): they get ids
    /// `n_input..n_input + new.len()` and the bounding vertices move after them, so the
    /// result indexes like `Delaunay::new` of the concatenated points (the same tets: the
    /// perturbed Delaunay triangulation does not depend on insertion order). The points must
    /// lie within the bounding tetrahedron (within ~1e5 times the first points' extent).
    /// Saves the full rebuild when the fill adds boundary-layer points.
    pub fn insert_points(&mut self, new: &[[f64; 3]], seed: u64) {
        let (n, m) = (self.n_input as u32, new.len() as u32);
        if m == 0 {
            return;
        }
        let bounding: Vec<[f64; 3]> = self.points.split_off(n as usize);
        self.points.extend_from_slice(new);
        self.points.extend(bounding);
        for tv in self.tets.iter_mut() {
            for v in tv.iter_mut() {
                if *v >= n {
                    *v += m;
                }
            }
        }
        self.n_input += m as usize;
        let mut last = self.alive.iter().position(|&a| a).unwrap() as u32;
        for i in brio_order(new, seed) {
            let q = n + i;
            match self.insert(q, last) {
                Inserted::Done(t) => last = t,
                Inserted::Duplicate => self.duplicates.push(q),
            }
        }
        self.duplicates.sort_unstable();
    }

    #[inline]
    fn p(&self, i: u32) -> &[f64; 3] {
        &self.points[i as usize]
    }

    #[inline]
    fn next_rand(&mut self) -> u64 {
        // xorshift64*: deterministic, only steers the walk.
        self.rng ^= self.rng >> 12;
        self.rng ^= self.rng << 25;
        self.rng ^= self.rng >> 27;
        self.rng.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    /// Remembering stochastic walk to a tet containing point `q`.
    fn locate(&mut self, q: u32, start: u32) -> u32 {
        let mut t = if self.alive[start as usize] { start } else { self.alive.iter().position(|&a| a).unwrap() as u32 };
        let mut prev = NONE;
        let pq = *self.p(q);
        loop {
            let off = (self.next_rand() % 4) as usize;
            let mut moved = false;
            for k in 0..4 {
                let j = (k + off) % 4;
                let n = self.nbr[t as usize][j];
                if n == prev && n != NONE {
                    continue;
                }
                let tv = self.tets[t as usize];
                let f = FACE[j];
                let (a, b, c) = (self.p(tv[f[0]]), self.p(tv[f[1]]), self.p(tv[f[2]]));
                if orient(&pq, a, b, c) < 0.0 {
                    if n == NONE {
                        // Outside the bounding tet: cannot happen for points within the box.
                        break;
                    }
                    prev = t;
                    t = n;
                    moved = true;
                    break;
                }
            }
            if !moved {
                return t;
            }
        }
    }

    /// Perturbed in-sphere: is point `q` in conflict with (strictly inside the circumsphere of) tet `t`?
    fn conflict(&self, t: u32, q: u32) -> bool {
        let tv = self.tets[t as usize];
        let [p0, p1, p2, p3] = tv.map(|i| self.p(i));
        let pq = self.p(q);
        let s = insphere(p0, p1, p2, p3, pq);
        if s != 0.0 {
            return s > 0.0;
        }
        // Symbolic perturbation: the point of highest index is lifted most.
        let mut ids = [tv[0], tv[1], tv[2], tv[3], q];
        ids.sort_unstable();
        for i in (1..5).rev() {
            let v = ids[i];
            if v == q {
                return false;
            }
            let o = if v == tv[3] {
                orient(p0, p1, p2, pq)
            } else if v == tv[2] {
                orient(p0, p1, pq, p3)
            } else if v == tv[1] {
                orient(p0, pq, p2, p3)
            } else {
                orient(pq, p1, p2, p3)
            };
            if o != 0.0 {
                return o > 0.0;
            }
        }
        false
    }

    fn new_tet(&mut self, v: [u32; 4]) -> u32 {
        if let Some(t) = self.free.pop() {
            self.tets[t as usize] = v;
            self.nbr[t as usize] = [NONE; 4];
            self.alive[t as usize] = true;
            t
        } else {
            self.tets.push(v);
            self.nbr.push([NONE; 4]);
            self.alive.push(true);
            self.mark.push(0);
            (self.tets.len() - 1) as u32
        }
    }

    fn insert(&mut self, q: u32, start: u32) -> Inserted {
        let t0 = self.locate(q, start);
        let pq = *self.p(q);
        if self.tets[t0 as usize].iter().any(|&v| *self.p(v) == pq) {
            return Inserted::Duplicate;
        }
        // Cavity by breadth-first search over conflicting tets.
        self.epoch = self.epoch.wrapping_add(2);
        if self.epoch < 2 {
            self.mark.iter_mut().for_each(|m| *m = 0);
            self.epoch = 2;
        }
        let in_cav = self.epoch;
        let not_cav = self.epoch + 1;
        let mut cavity = vec![t0];
        self.mark[t0 as usize] = in_cav;
        let mut boundary: Vec<(u32, usize, u32)> = Vec::new();
        let mut i = 0;
        while i < cavity.len() {
            let t = cavity[i];
            i += 1;
            for j in 0..4 {
                let n = self.nbr[t as usize][j];
                if n == NONE {
                    boundary.push((t, j, n));
                    continue;
                }
                let m = self.mark[n as usize];
                if m == in_cav {
                    continue;
                }
                if m != not_cav && self.conflict(n, q) {
                    self.mark[n as usize] = in_cav;
                    cavity.push(n);
                } else {
                    self.mark[n as usize] = not_cav;
                    boundary.push((t, j, n));
                }
            }
        }
        // Star the cavity from q.
        let mut edges: Vec<((u32, u32), u32, usize)> = Vec::with_capacity(boundary.len() * 3);
        let mut first = NONE;
        for &(t, j, n) in &boundary {
            let tv = self.tets[t as usize];
            let f = FACE[j];
            let (a, b, c) = (tv[f[0]], tv[f[1]], tv[f[2]]);
            let nt = self.new_tet([q, a, b, c]);
            if first == NONE {
                first = nt;
            }
            self.nbr[nt as usize][0] = n;
            if n != NONE {
                let slot = self.nbr[n as usize].iter().position(|&x| x == t).unwrap();
                self.nbr[n as usize][slot] = nt;
            }
            // Slot 1 is opposite a (edge b-c), slot 2 opposite b (a-c), slot 3 opposite c (a-b).
            for (slot, (u, v)) in [(1usize, (b, c)), (2, (a, c)), (3, (a, b))] {
                edges.push(((u.min(v), u.max(v)), nt, slot));
            }
        }
        edges.sort_unstable_by_key(|e| e.0);
        for w in edges.chunks(2) {
            debug_assert!(w.len() == 2 && w[0].0 == w[1].0);
            self.nbr[w[0].1 as usize][w[0].2] = w[1].1;
            self.nbr[w[1].1 as usize][w[1].2] = w[0].1;
        }
        for &t in &cavity {
            self.alive[t as usize] = false;
            self.free.push(t);
        }
        Inserted::Done(first)
    }

    /// Whether live tet `t` has only real (input) vertices.
    pub fn is_finite(&self, t: usize) -> bool {
        self.alive[t] && self.tets[t].iter().all(|&v| (v as usize) < self.n_input)
    }

    /// All tets whose four vertices are input points, positively oriented.
    pub fn finite_tets(&self) -> Vec<[u32; 4]> {
        (0..self.tets.len()).filter(|&t| self.is_finite(t)).map(|t| self.tets[t]).collect()
    }
}

/// Right-handed volume of a tet.
pub fn tet_volume(a: &[f64; 3], b: &[f64; 3], c: &[f64; 3], d: &[f64; 3]) -> f64 {
    let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
    let w = [d[0] - a[0], d[1] - a[1], d[2] - a[2]];
    (u[0] * (v[1] * w[2] - v[2] * w[1]) - u[1] * (v[0] * w[2] - v[2] * w[0]) + u[2] * (v[0] * w[1] - v[1] * w[0])) / 6.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::collections::HashMap;

    #[test]
    fn orient_sign_is_right_handed() {
        let o = [0.0; 3];
        assert!(orient(&o, &[1.0, 0.0, 0.0], &[0.0, 1.0, 0.0], &[0.0, 0.0, 1.0]) > 0.0);
        assert!(tet_volume(&o, &[1.0, 0.0, 0.0], &[0.0, 1.0, 0.0], &[0.0, 0.0, 1.0]) > 0.0);
        let t = [o, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        assert!(insphere(&t[0], &t[1], &t[2], &t[3], &[0.1, 0.1, 0.1]) > 0.0);
        assert!(insphere(&t[0], &t[1], &t[2], &t[3], &[2.0, 2.0, 2.0]) < 0.0);
    }

    /// Exact checks: orientation, empty circumsphere (no point strictly inside), face
    /// adjacency consistent, and the finite tets' union is convex (its boundary faces have
    /// every point on their inner side), hence equals the convex hull.
    fn check(points: &[[f64; 3]], dt: &Delaunay) {
        let tets = dt.finite_tets();
        let p = |i: u32| &dt.points[i as usize];
        for t in &tets {
            assert!(orient(p(t[0]), p(t[1]), p(t[2]), p(t[3])) > 0.0, "inverted or flat tet {t:?}");
            for (i, q) in points.iter().enumerate() {
                if t.contains(&(i as u32)) || dt.duplicates.contains(&(i as u32)) {
                    continue;
                }
                assert!(insphere(p(t[0]), p(t[1]), p(t[2]), p(t[3]), q) <= 0.0, "point {i} inside sphere of {t:?}");
            }
        }
        let mut faces: HashMap<[u32; 3], u32> = HashMap::new();
        for t in &tets {
            for f in FACE {
                let mut k = [t[f[0]], t[f[1]], t[f[2]]];
                k.sort_unstable();
                *faces.entry(k).or_default() += 1;
            }
        }
        let mut hull_volume = 0.0;
        for t in &tets {
            for f in FACE {
                let tri = [t[f[0]], t[f[1]], t[f[2]]];
                let mut k = tri;
                k.sort_unstable();
                let c = faces[&k];
                assert!(c <= 2);
                if c == 1 {
                    for q in points {
                        assert!(orient(q, p(tri[0]), p(tri[1]), p(tri[2])) >= 0.0, "union not convex");
                    }
                    hull_volume += tet_volume(&[0.0; 3], p(tri[0]), p(tri[1]), p(tri[2]));
                }
            }
        }
        let vol: f64 = tets.iter().map(|t| tet_volume(p(t[0]), p(t[1]), p(t[2]), p(t[3]))).sum();
        assert!((vol - hull_volume).abs() <= 1e-9 * hull_volume.abs().max(1e-300));
    }

    #[test]
    fn inserted_points_give_a_delaunay_triangulation_of_all() {
        use rand::Rng;
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let a: Vec<[f64; 3]> = (0..200).map(|_| [rng.gen(), rng.gen(), rng.gen()]).collect();
        let b: Vec<[f64; 3]> = (0..150).map(|_| [rng.gen::<f64>() * 0.8 + 0.1, rng.gen(), rng.gen()]).collect();
        let mut dt = Delaunay::new(&a, 3);
        dt.insert_points(&b, 3);
        let mut all = a.clone();
        all.extend_from_slice(&b);
        assert_eq!(dt.n_input, all.len());
        assert_eq!(&dt.points[..all.len()], &all[..]);
        check(&all, &dt);
        let key = |d: &Delaunay| {
            let mut t: Vec<[u32; 4]> = d
                .finite_tets()
                .into_iter()
                .map(|mut t| {
                    t.sort_unstable();
                    t
                })
                .collect();
            t.sort_unstable();
            t
        };
        assert_eq!(key(&dt), key(&Delaunay::new(&all, 3)));
    }

    #[test]
    fn cospherical_lattice_is_triangulated() {
        // A 4x4x4 integer lattice: every cube's corners are co-spherical.
        let mut pts = Vec::new();
        for i in 0..4 {
            for j in 0..4 {
                for k in 0..4 {
                    pts.push([i as f64, j as f64, k as f64]);
                }
            }
        }
        pts.push([1.0, 1.0, 1.0]); // duplicate
        let dt = Delaunay::new(&pts, 7);
        assert_eq!(dt.duplicates, vec![64]);
        check(&pts, &dt);
        let vol: f64 = dt
            .finite_tets()
            .iter()
            .map(|t| tet_volume(&pts[t[0] as usize], &pts[t[1] as usize], &pts[t[2] as usize], &pts[t[3] as usize]))
            .sum();
        assert!((vol - 27.0).abs() < 1e-9);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        #[test]
        fn random_points_are_delaunay(pts in prop::collection::vec((0.0f64..1.0, 0.0f64..1.0, 0.0f64..1.0), 5..60), seed in 0u64..1000) {
            let pts: Vec<[f64; 3]> = pts.into_iter().map(|(x, y, z)| [x, y, z]).collect();
            let dt = Delaunay::new(&pts, seed);
            check(&pts, &dt);
        }

        #[test]
        fn grid_points_are_delaunay(pts in prop::collection::vec((0u8..4, 0u8..4, 0u8..3), 5..40)) {
            let pts: Vec<[f64; 3]> = pts.into_iter().map(|(x, y, z)| [x as f64, y as f64, z as f64]).collect();
            let dt = Delaunay::new(&pts, 1);
            check(&pts, &dt);
        }
    }
}
