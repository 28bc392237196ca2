//! Surface files: binary STL and PLY (binary little-endian or ASCII), lengths in
//! micrometres ([`LENGTH_UNIT`]). Writes are atomic (bbm-volume's temp file + rename).
//!
//! STL stores unwelded f32 triangles; reading welds vertices of bit-identical position.
//! PLY stores the indexed mesh (f64 vertices, so nothing is lost) with a
//! `comment length_unit um` header line.

use crate::{SurfaceError, TriMesh};
use std::io::Write;
use std::path::Path;

/// The length unit of every coordinate in our STL and PLY files.
pub const LENGTH_UNIT: &str = "um";

/// PLY body encoding.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlyFormat {
    BinaryLittleEndian,
    Ascii,
}

/// How a surface file is read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ReadOptions {
    /// Reject meshes that are not closed, consistently oriented 2-manifolds
    /// ([`SurfaceError::NotClosed`]).
    pub validate: bool,
}

fn wr(path: &Path, e: bbm_volume::VolumeError) -> SurfaceError {
    SurfaceError::Io { path: path.display().to_string(), source: std::io::Error::other(e.to_string()) }
}

fn unit_normal(m: &TriMesh, t: usize) -> [f32; 3] {
    let n = m.triangle_normal2(t);
    let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    if l > 0.0 {
        n.map(|x| (x / l) as f32)
    } else {
        [0.0; 3]
    }
}

/// Binary STL bytes (80-byte header naming the unit, then one record per triangle).
pub fn stl_bytes(mesh: &TriMesh) -> Vec<u8> {
    let mut out = Vec::with_capacity(84 + 50 * mesh.triangles.len());
    let mut header = [b' '; 80];
    let h = format!("bbm-surface binary STL, length_unit {LENGTH_UNIT}");
    header[..h.len()].copy_from_slice(h.as_bytes());
    out.extend_from_slice(&header);
    out.extend_from_slice(&(mesh.triangles.len() as u32).to_le_bytes());
    for (t, tri) in mesh.triangles.iter().enumerate() {
        for x in unit_normal(mesh, t) {
            out.extend_from_slice(&x.to_le_bytes());
        }
        for &v in tri {
            for x in mesh.vertices[v as usize] {
                out.extend_from_slice(&(x as f32).to_le_bytes());
            }
        }
        out.extend_from_slice(&0u16.to_le_bytes());
    }
    out
}

/// Write `mesh` as binary STL (µm), atomically.
pub fn write_stl(mesh: &TriMesh, path: &Path) -> Result<(), SurfaceError> {
    let bytes = stl_bytes(mesh);
    bbm_volume::atomic::write_bytes_atomic(path, &bytes).map_err(|e| wr(path, e))
}

/// PLY bytes of `mesh` in `format`.
pub fn ply_bytes(mesh: &TriMesh, format: PlyFormat) -> Vec<u8> {
    let mut out = Vec::new();
    let fmt = match format {
        PlyFormat::BinaryLittleEndian => "binary_little_endian",
        PlyFormat::Ascii => "ascii",
    };
    let header = format!(
        "ply\nformat {fmt} 1.0\ncomment bbm-surface\ncomment length_unit {LENGTH_UNIT}\nelement vertex {}\n\
         property double x\nproperty double y\nproperty double z\nelement face {}\n\
         property list uchar int vertex_indices\nend_header\n",
        mesh.vertices.len(),
        mesh.triangles.len()
    );
    out.extend_from_slice(header.as_bytes());
    match format {
        PlyFormat::BinaryLittleEndian => {
            for p in &mesh.vertices {
                for x in p {
                    out.extend_from_slice(&x.to_le_bytes());
                }
            }
            for t in &mesh.triangles {
                out.push(3);
                for &v in t {
                    out.extend_from_slice(&(v as i32).to_le_bytes());
                }
            }
        }
        PlyFormat::Ascii => {
            for p in &mesh.vertices {
                // `{:?}` prints the shortest string that reads back to the same f64.
                let _ = writeln!(out, "{:?} {:?} {:?}", p[0], p[1], p[2]);
            }
            for t in &mesh.triangles {
                let _ = writeln!(out, "3 {} {} {}", t[0], t[1], t[2]);
            }
        }
    }
    out
}

/// Write `mesh` as PLY (µm), atomically.
pub fn write_ply(mesh: &TriMesh, path: &Path, format: PlyFormat) -> Result<(), SurfaceError> {
    let bytes = ply_bytes(mesh, format);
    bbm_volume::atomic::write_bytes_atomic(path, &bytes).map_err(|e| wr(path, e))
}

fn read_all(path: &Path) -> Result<Vec<u8>, SurfaceError> {
    std::fs::read(path).map_err(|e| SurfaceError::Io { path: path.display().to_string(), source: e })
}

fn validate(mesh: &TriMesh, path: &str, opts: &ReadOptions) -> Result<(), SurfaceError> {
    if !opts.validate {
        return Ok(());
    }
    let t = mesh.topology();
    if !(t.is_watertight() && t.is_manifold()) || mesh.triangles.is_empty() {
        return Err(SurfaceError::NotClosed {
            path: path.to_string(),
            boundary_edges: t.boundary_edges,
            nonmanifold_edges: t.nonmanifold_edges,
            misoriented_edges: t.misoriented_edges,
            nonmanifold_vertices: t.nonmanifold_vertices,
        });
    }
    Ok(())
}

/// Parse binary STL bytes, welding bit-identical vertices. `name` is used in errors.
pub fn parse_stl(bytes: &[u8], name: &str, opts: &ReadOptions) -> Result<TriMesh, SurfaceError> {
    let bad = |reason: String| SurfaceError::Format { path: name.to_string(), format: "binary STL", reason };
    if bytes.len() < 84 {
        return Err(bad(format!("{} bytes is shorter than the 84-byte header", bytes.len())));
    }
    if bytes.starts_with(b"solid")
        && bytes.len() != 84 + 50 * u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as usize
    {
        return Err(bad("this looks like ASCII STL; only binary STL is read".into()));
    }
    let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as usize;
    if bytes.len() != 84 + 50 * n {
        return Err(bad(format!(
            "header says {n} triangles ({} bytes) but the file has {} bytes",
            84 + 50 * n,
            bytes.len()
        )));
    }
    let mut mesh = TriMesh::default();
    let mut index: std::collections::HashMap<[u32; 3], u32> = std::collections::HashMap::with_capacity(n);
    for t in 0..n {
        let rec = &bytes[84 + 50 * t..84 + 50 * (t + 1)];
        let mut tri = [0u32; 3];
        for (j, v) in tri.iter_mut().enumerate() {
            let mut key = [0u32; 3];
            for (k, kk) in key.iter_mut().enumerate() {
                let o = 12 + 12 * j + 4 * k;
                *kk = u32::from_le_bytes([rec[o], rec[o + 1], rec[o + 2], rec[o + 3]]);
            }
            if key.iter().any(|&b| !f32::from_bits(b).is_finite()) {
                return Err(bad(format!("triangle {t} has a non-finite coordinate")));
            }
            // +0 and -0 are the same point.
            let key = key.map(|b| if b == 0x8000_0000 { 0 } else { b });
            let next = mesh.vertices.len() as u32;
            *v = *index.entry(key).or_insert_with(|| {
                mesh.vertices.push(key.map(|b| f32::from_bits(b) as f64));
                next
            });
        }
        mesh.triangles.push(tri);
    }
    validate(&mesh, name, opts)?;
    Ok(mesh)
}

/// Read a binary STL file.
pub fn read_stl(path: &Path, opts: &ReadOptions) -> Result<TriMesh, SurfaceError> {
    parse_stl(&read_all(path)?, &path.display().to_string(), opts)
}

#[derive(Clone, Copy)]
enum Ty {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}
impl Ty {
    fn parse(s: &str) -> Option<Ty> {
        Some(match s {
            "char" | "int8" => Ty::I8,
            "uchar" | "uint8" => Ty::U8,
            "short" | "int16" => Ty::I16,
            "ushort" | "uint16" => Ty::U16,
            "int" | "int32" => Ty::I32,
            "uint" | "uint32" => Ty::U32,
            "float" | "float32" => Ty::F32,
            "double" | "float64" => Ty::F64,
            _ => return None,
        })
    }
    fn size(self) -> usize {
        match self {
            Ty::I8 | Ty::U8 => 1,
            Ty::I16 | Ty::U16 => 2,
            Ty::I32 | Ty::U32 | Ty::F32 => 4,
            Ty::F64 => 8,
        }
    }
    fn read_le(self, b: &[u8]) -> f64 {
        match self {
            Ty::I8 => b[0] as i8 as f64,
            Ty::U8 => b[0] as f64,
            Ty::I16 => i16::from_le_bytes([b[0], b[1]]) as f64,
            Ty::U16 => u16::from_le_bytes([b[0], b[1]]) as f64,
            Ty::I32 => i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Ty::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Ty::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Ty::F64 => f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]),
        }
    }
}

enum Prop {
    Scalar(String, Ty),
    List(String, Ty, Ty),
}

/// Parse PLY bytes (ASCII or binary little-endian; vertex x, y, z and triangular faces).
pub fn parse_ply(bytes: &[u8], name: &str, opts: &ReadOptions) -> Result<TriMesh, SurfaceError> {
    let bad = |reason: String| SurfaceError::Format { path: name.to_string(), format: "PLY", reason };
    let end = bytes.windows(11).position(|w| w == b"end_header\n").ok_or_else(|| bad("no 'end_header' line".into()))?;
    let header = std::str::from_utf8(&bytes[..end]).map_err(|_| bad("header is not text".into()))?;
    let body = &bytes[end + 11..];
    let mut lines = header.lines();
    if lines.next().map(str::trim) != Some("ply") {
        return Err(bad("first line is not 'ply'".into()));
    }
    let mut binary = None;
    let mut elements: Vec<(String, usize, Vec<Prop>)> = Vec::new();
    for line in lines {
        let w: Vec<&str> = line.split_whitespace().collect();
        match w.as_slice() {
            ["format", "ascii", _] => binary = Some(false),
            ["format", "binary_little_endian", _] => binary = Some(true),
            ["format", f, _] => {
                return Err(bad(format!("format '{f}' is not supported (ascii or binary_little_endian)")))
            }
            ["element", n, c] => {
                let c = c.parse().map_err(|_| bad(format!("bad element count '{c}'")))?;
                elements.push((n.to_string(), c, Vec::new()));
            }
            ["property", "list", ct, it, n] => {
                let (ct, it) = (Ty::parse(ct), Ty::parse(it));
                let e = elements.last_mut().ok_or_else(|| bad("property before any element".into()))?;
                match (ct, it) {
                    (Some(c), Some(i)) => e.2.push(Prop::List(n.to_string(), c, i)),
                    _ => return Err(bad(format!("unknown list type in '{line}'"))),
                }
            }
            ["property", t, n] => {
                let t = Ty::parse(t).ok_or_else(|| bad(format!("unknown property type in '{line}'")))?;
                let e = elements.last_mut().ok_or_else(|| bad("property before any element".into()))?;
                e.2.push(Prop::Scalar(n.to_string(), t));
            }
            _ => {}
        }
    }
    let binary = binary.ok_or_else(|| bad("no 'format' line".into()))?;
    let mut mesh = TriMesh::default();
    let mut pos = 0usize;
    let text = if binary { None } else { Some(std::str::from_utf8(body).map_err(|_| bad("body is not text".into()))?) };
    let mut tokens = text.map(|t| t.split_ascii_whitespace());
    let mut next = |ty: Ty| -> Result<f64, SurfaceError> {
        if let Some(tok) = tokens.as_mut() {
            let s = tok.next().ok_or_else(|| bad("body ends early".into()))?;
            s.parse::<f64>().map_err(|_| bad(format!("'{s}' is not a number")))
        } else {
            let sz = ty.size();
            let b = body.get(pos..pos + sz).ok_or_else(|| bad("body ends early".into()))?;
            pos += sz;
            Ok(ty.read_le(b))
        }
    };
    for (ename, count, props) in &elements {
        for i in 0..*count {
            let mut p = [f64::NAN; 3];
            for prop in props {
                match prop {
                    Prop::Scalar(n, t) => {
                        let v = next(*t)?;
                        if ename == "vertex" {
                            match n.as_str() {
                                "x" => p[0] = v,
                                "y" => p[1] = v,
                                "z" => p[2] = v,
                                _ => {}
                            }
                        }
                    }
                    Prop::List(n, ct, it) => {
                        let k = next(*ct)? as usize;
                        let mut idx = Vec::with_capacity(k);
                        for _ in 0..k {
                            idx.push(next(*it)?);
                        }
                        if ename == "face" && (n == "vertex_indices" || n == "vertex_index") {
                            if k != 3 {
                                return Err(bad(format!("face {i} has {k} vertices; only triangles are read")));
                            }
                            mesh.triangles.push([idx[0] as u32, idx[1] as u32, idx[2] as u32]);
                        }
                    }
                }
            }
            if ename == "vertex" {
                if p.iter().any(|x| !x.is_finite()) {
                    return Err(bad(format!("vertex {i} lacks a finite x, y or z")));
                }
                mesh.vertices.push(p);
            }
        }
    }
    if let Some(t) = mesh.triangles.iter().position(|t| t.iter().any(|&v| v as usize >= mesh.vertices.len())) {
        return Err(bad(format!("face {t} refers to a vertex beyond the {} vertices", mesh.vertices.len())));
    }
    validate(&mesh, name, opts)?;
    Ok(mesh)
}

/// Read a PLY file.
pub fn read_ply(path: &Path, opts: &ReadOptions) -> Result<TriMesh, SurfaceError> {
    parse_ply(&read_all(path)?, &path.display().to_string(), opts)
}
