//! `bbm-surface`: closed grain surfaces from labelled volumes (our own marching cubes),
//! isotropic remeshing, and STL/PLY files.
//!
//! Surfaces are in physical (x, y, z) coordinates, micrometres, with outward normals
//! (counter-clockwise triangles seen from outside).

pub mod trimesh;

pub use trimesh::TriMesh;
