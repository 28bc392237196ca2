//! `bbm-blocks`: fill closed grain surfaces with bonded convex blocks (our own 3D Delaunay).

pub mod delaunay;
