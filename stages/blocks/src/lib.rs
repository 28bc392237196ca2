//! `bbm-blocks`: fill closed grain surfaces with bonded convex blocks that tile them exactly
//! (our own 3D Delaunay, boundary recovery, sliver removal), and write blocks.json/blocks.vtu.

pub mod delaunay;
pub mod error;
pub mod fill;
pub mod geom;
pub mod improve;
pub mod intersect;
pub mod merge;
pub mod quality;

pub use error::BlocksError;
pub use fill::{check_lattice_jitter, fill, FillOptions, TetMesh, DEFAULT_LATTICE_JITTER, MAX_LATTICE_JITTER};
pub mod output;

use bbm_surface::TriMesh;

/// How block size is chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Sizing {
    /// Target maximum block edge, µm.
    EdgeUm(f64),
    /// Target number of blocks for the grain (via mean block volume).
    Blocks(usize),
}

/// Fill `surface` with blocks at the requested size. With [`Sizing::Blocks`] the lattice
/// spacing starts from the BCC estimate (12 tets per spacing³) and is corrected twice by
/// the measured count (count ∝ spacing⁻³), keeping the closest.
pub fn fill_sized(surface: &TriMesh, sizing: Sizing, base: &FillOptions) -> Result<TetMesh, BlocksError> {
    match sizing {
        Sizing::EdgeUm(e) => {
            if !(e > 0.0 && e.is_finite()) {
                return Err(BlocksError::BadSize { detail: format!("edge {e} um must be positive") });
            }
            let mut o = base.clone();
            let f = FillOptions::for_edge(e);
            o.spacing_um = f.spacing_um;
            o.max_edge_um = e;
            if o.surface_edge_um <= 0.0 {
                o.surface_edge_um = f.surface_edge_um;
            }
            fill(surface, &o)
        }
        Sizing::Blocks(n) => {
            if n < 1 {
                return Err(BlocksError::BadSize { detail: "--blocks must be at least 1".into() });
            }
            let v = surface.signed_volume();
            let mut spacing = (12.0 * v / n as f64).cbrt();
            let mut best: Option<TetMesh> = None;
            for _ in 0..4 {
                let mut o = base.clone();
                o.spacing_um = spacing;
                o.surface_edge_um = spacing / 0.95;
                // Sized by count: no max edge to enforce (no boundary-layer splitting).
                o.max_edge_um = 0.0;
                let m = fill(surface, &o)?;
                let got = m.tets.len().max(1);
                let err = (got as f64 / n as f64 - 1.0).abs();
                let better = best.as_ref().is_none_or(|b| err < (b.tets.len() as f64 / n as f64 - 1.0).abs());
                spacing *= (got as f64 / n as f64).cbrt();
                if better {
                    best = Some(m);
                }
                if err < 0.02 {
                    break;
                }
            }
            Ok(best.unwrap())
        }
    }
}
