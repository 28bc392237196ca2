//! `blocks.json` (the [`bbm_contracts::blocks`] contract) and `blocks.vtu` (VTK XML
//! UnstructuredGrid, version 1.0, VTK_POLYHEDRON cells with `faces` + `faceoffsets`).

use crate::delaunay::{tet_volume, FACE};
use crate::fill::TetMesh;
use crate::geom::*;
use crate::merge::Merged;
use bbm_contracts::blocks::{BlockRecord, BlocksFile, GrainRecord, SharedFace, BLOCKS_FORMAT_VERSION};
use std::collections::HashMap;
use std::fmt::Write as _;

/// One filled grain, ready to write.
pub struct GrainBlocks<'a> {
    /// Label in labels.tif, or 1-based input surface index.
    pub label: u32,
    pub mesh: &'a TetMesh,
    /// Surface file relative to the blocks file.
    pub surface_file: Option<String>,
    /// Convex polyhedra fused from the tets (`--merge`); `None`: one block per tet.
    pub merged: Option<&'a Merged>,
}

/// Build the blocks file: one block per tet, faces outward, shared faces within each grain.
pub fn blocks_file(grains: &[GrainBlocks]) -> BlocksFile {
    let mut out = BlocksFile {
        format: "bbm-blocks".into(),
        format_version: BLOCKS_FORMAT_VERSION,
        length_unit: "um".into(),
        grains: Vec::new(),
        blocks: Vec::new(),
        shared_faces: Vec::new(),
    };
    for (gi, g) in grains.iter().enumerate() {
        let m = g.mesh;
        let base = out.blocks.len() as u32;
        let mut vol = 0.0;
        let mut cen = [0.0; 3];
        if let Some(mg) = g.merged {
            for (bi, pb) in mg.blocks.iter().enumerate() {
                for &t in &pb.tets {
                    let p = m.tets[t as usize].map(|i| m.points[i as usize]);
                    let v = tet_volume(&p[0], &p[1], &p[2], &p[3]);
                    vol += v;
                    let c = scale(&add(&add(&p[0], &p[1]), &add(&p[2], &p[3])), 0.25);
                    cen = add(&cen, &scale(&c, v));
                }
                let mut ids: Vec<u32> = pb.faces.iter().flatten().copied().collect();
                ids.sort_unstable();
                ids.dedup();
                let local = |v: u32| ids.binary_search(&v).unwrap() as u32;
                out.blocks.push(BlockRecord {
                    id: base + bi as u32,
                    grain: gi as u32,
                    vertices: ids.iter().map(|&i| m.points[i as usize]).collect(),
                    faces: pb.faces.iter().map(|f| f.iter().map(|&v| local(v)).collect()).collect(),
                });
            }
            out.shared_faces.extend(mg.shared.iter().map(|&(a, b, area, centroid, normal)| SharedFace {
                a: base + a,
                b: base + b,
                area,
                centroid,
                normal,
            }));
            out.grains.push(GrainRecord {
                id: gi as u32,
                label: g.label,
                volume: vol,
                centroid: if vol > 0.0 { scale(&cen, 1.0 / vol) } else { cen },
                surface_file: g.surface_file.clone(),
            });
            continue;
        }
        let mut faces: HashMap<[u32; 3], (u32, usize)> = HashMap::with_capacity(m.tets.len() * 2);
        let mut shared: Vec<SharedFace> = Vec::new();
        for (ti, t) in m.tets.iter().enumerate() {
            let p = t.map(|i| m.points[i as usize]);
            let v = tet_volume(&p[0], &p[1], &p[2], &p[3]);
            vol += v;
            let c = scale(&add(&add(&p[0], &p[1]), &add(&p[2], &p[3])), 0.25);
            cen = add(&cen, &scale(&c, v));
            let id = base + ti as u32;
            out.blocks.push(BlockRecord {
                id,
                grain: gi as u32,
                vertices: p.to_vec(),
                faces: FACE.iter().map(|f| f.iter().map(|&k| k as u32).collect()).collect(),
            });
            for (j, f) in FACE.iter().enumerate() {
                let mut key = [t[f[0]], t[f[1]], t[f[2]]];
                key.sort_unstable();
                if let Some((other, oj)) = faces.remove(&key) {
                    // `other` was seen first (smaller id): normal from other into this block.
                    let op = &out.blocks[other as usize].vertices;
                    let fo = FACE[oj];
                    let (a, b, c) = (op[fo[0]], op[fo[1]], op[fo[2]]);
                    let n = cross(&sub(&b, &a), &sub(&c, &a));
                    let l = norm(&n);
                    shared.push(SharedFace {
                        a: other,
                        b: id,
                        area: 0.5 * l,
                        centroid: scale(&add(&add(&a, &b), &c), 1.0 / 3.0),
                        normal: scale(&n, 1.0 / l),
                    });
                } else {
                    faces.insert(key, (id, j));
                }
            }
        }
        shared.sort_by_key(|s| (s.a, s.b));
        out.shared_faces.extend(shared);
        out.grains.push(GrainRecord {
            id: gi as u32,
            label: g.label,
            volume: vol,
            centroid: if vol > 0.0 { scale(&cen, 1.0 / vol) } else { cen },
            surface_file: g.surface_file.clone(),
        });
    }
    out
}

/// VTK XML UnstructuredGrid (version 1.0, ascii) of the blocks as VTK_POLYHEDRON (42) cells,
/// with `faces`/`faceoffsets` and cell data `block_id`, `grain_id`. Each block's vertices
/// are written once per block, so blocks are independent bodies, as in blocks.json.
pub fn blocks_vtu(file: &BlocksFile) -> String {
    let mut s = String::new();
    let npts: usize = file.blocks.iter().map(|b| b.vertices.len()).sum();
    s.push_str("<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n<UnstructuredGrid>\n");
    let _ = writeln!(s, "<Piece NumberOfPoints=\"{npts}\" NumberOfCells=\"{}\">", file.blocks.len());
    s.push_str("<Points>\n<DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"ascii\">\n");
    for b in &file.blocks {
        for v in &b.vertices {
            let _ = writeln!(s, "{} {} {}", v[0], v[1], v[2]);
        }
    }
    s.push_str("</DataArray>\n</Points>\n<Cells>\n<DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\">\n");
    let mut off = 0usize;
    let mut offsets = Vec::with_capacity(file.blocks.len());
    for b in &file.blocks {
        let ids: Vec<String> = (0..b.vertices.len()).map(|i| (off + i).to_string()).collect();
        s.push_str(&ids.join(" "));
        s.push('\n');
        off += b.vertices.len();
        offsets.push(off);
    }
    s.push_str("</DataArray>\n<DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">\n");
    s.push_str(&offsets.iter().map(|o| o.to_string()).collect::<Vec<_>>().join(" "));
    s.push_str("\n</DataArray>\n<DataArray type=\"UInt8\" Name=\"types\" format=\"ascii\">\n");
    s.push_str(&vec!["42"; file.blocks.len()].join(" "));
    s.push_str("\n</DataArray>\n<DataArray type=\"Int64\" Name=\"faces\" format=\"ascii\">\n");
    let mut base = 0usize;
    let mut foff = 0usize;
    let mut faceoffsets = Vec::with_capacity(file.blocks.len());
    for b in &file.blocks {
        let mut stream = vec![b.faces.len()];
        for f in &b.faces {
            stream.push(f.len());
            stream.extend(f.iter().map(|&k| base + k as usize));
        }
        foff += stream.len();
        faceoffsets.push(foff);
        s.push_str(&stream.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(" "));
        s.push('\n');
        base += b.vertices.len();
    }
    s.push_str("</DataArray>\n<DataArray type=\"Int64\" Name=\"faceoffsets\" format=\"ascii\">\n");
    s.push_str(&faceoffsets.iter().map(|o| o.to_string()).collect::<Vec<_>>().join(" "));
    s.push_str("\n</DataArray>\n</Cells>\n<CellData Scalars=\"block_id\">\n<DataArray type=\"Int32\" Name=\"block_id\" format=\"ascii\">\n");
    s.push_str(&file.blocks.iter().map(|b| b.id.to_string()).collect::<Vec<_>>().join(" "));
    s.push_str("\n</DataArray>\n<DataArray type=\"Int32\" Name=\"grain_id\" format=\"ascii\">\n");
    s.push_str(&file.blocks.iter().map(|b| b.grain.to_string()).collect::<Vec<_>>().join(" "));
    s.push_str("\n</DataArray>\n</CellData>\n</Piece>\n</UnstructuredGrid>\n</VTKFile>\n");
    s
}

/// Volume of a convex block from its outward faces (divergence theorem, fan triangulation).
pub fn block_volume(b: &BlockRecord) -> f64 {
    let mut v = 0.0;
    for f in &b.faces {
        let p0 = b.vertices[f[0] as usize];
        for k in 1..f.len() - 1 {
            v += tet_volume(&[0.0; 3], &p0, &b.vertices[f[k] as usize], &b.vertices[f[k + 1] as usize]);
        }
    }
    v
}
