//! The one error type of `bbm-blocks`.

/// Everything that can stop a grain from being filled with blocks.
#[derive(Debug, thiserror::Error)]
pub enum BlocksError {
    /// The surface has a hole, a non-manifold edge or inconsistent orientation.
    #[error("surface is not closed: {detail}; give one closed, consistently oriented surface per grain (every edge in exactly two triangles)")]
    NotClosed { detail: String },

    /// The surface encloses no (or negative) volume.
    #[error("surface encloses volume {volume_um3:.3e} um^3; triangles must be counter-clockwise seen from outside and the grain non-empty")]
    EmptyVolume { volume_um3: f64 },

    /// A size parameter is out of range.
    #[error("bad size: {detail}")]
    BadSize { detail: String },

    /// The interior lattice's jitter is out of range.
    #[error("lattice jitter {jitter} is out of range: give 0 to {max} (a fraction of the lattice spacing)")]
    BadJitter { jitter: f64, max: f64 },

    /// The surface has edges shorter than the minimum block edge.
    #[error("surface has {short} edges shorter than --min-edge-um {min_um} um (shortest {shortest_um:.3} um); blocks take the surface's edges, so remesh the surface coarser (--surface-edge-um) or lower --min-edge-um")]
    ShortSurfaceEdge { short: usize, shortest_um: f64, min_um: f64 },

    /// The surface crosses itself (or has zero-area triangles), so it bounds no solid.
    #[error("surface intersects itself: {crossings} crossing triangle pairs{more}, {degenerate} zero-area triangles; first: {first}; blocks can only tile a surface that bounds a solid: repair it there (or remesh the grain with another --surface-edge-um so the fold disappears) and retry")]
    SelfIntersecting { crossings: usize, degenerate: usize, more: &'static str, first: String },

    /// Boundary recovery did not converge, or gave up at its work budget.
    #[error("could not recover {missing} surface triangles as block faces after {rounds} rounds and {steiner} surface Steiner points (budget {budget}); first missing: {first}; the surface's smallest triangle angle is {min_angle_deg:.1} deg and its sharpest crease {sharpest_crease_deg:.1} deg: it is badly shaped (needle or cap triangles, folds) or nearly self-touching there; remesh it more isotropically (--surface-edge-um) or use a smaller --edge-um")]
    Recovery {
        missing: usize,
        rounds: usize,
        steiner: usize,
        budget: usize,
        first: String,
        /// Smallest triangle angle of the prepared surface, degrees.
        min_angle_deg: f64,
        /// Sharpest crease (interior dihedral between neighbouring triangles), degrees.
        sharpest_crease_deg: f64,
    },

    /// Writing an output failed.
    #[error("{path}: {detail}")]
    Write { path: String, detail: String },
}
