//! Cut one grain out of a labels.tif into a run-length fixture for a regression test:
//! `cargo run --release -p bbm-surface --example extract_grain LABELS.tif LABEL OUT.rle [OUT.tif]`.
//! Format (little endian): "BBMRLE1\n", voxel_um f64, nz ny nx u32, then u16 run lengths
//! alternating outside / inside over the (z, y, x) array (a run over 65535 is split by a
//! zero-length run). The box keeps one background voxel all round.
use bbm_volume::Volume;
use ndarray::{s, Array3};
use std::io::Write;

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let v = bbm_volume::read_volume(std::path::Path::new(&a[0])).unwrap().to_labels_u32().unwrap();
    let label: u32 = a[1].parse().unwrap();
    let b = bbm_surface::label_boxes(&v)[&label];
    let sh = v.shape_zyx();
    let lo: [usize; 3] = std::array::from_fn(|k| b.lo[k].saturating_sub(1));
    let hi: [usize; 3] = std::array::from_fn(|k| (b.hi[k] + 2).min(sh[k]));
    let crop = v.data.slice(s![lo[0]..hi[0], lo[1]..hi[1], lo[2]..hi[2]]);
    let mask: Array3<u32> = crop.mapv(|x| u32::from(x == label));
    let mut out = b"BBMRLE1\n".to_vec();
    out.extend_from_slice(&v.spacing.x_um.to_le_bytes());
    for d in mask.shape() {
        out.extend_from_slice(&(*d as u32).to_le_bytes());
    }
    let (mut cur, mut run) = (0u32, 0u32);
    for &x in mask.iter() {
        if x != cur {
            out.extend_from_slice(&(run as u16).to_le_bytes());
            cur = x;
            run = 0;
        }
        if run == 65535 {
            out.extend_from_slice(&65535u16.to_le_bytes());
            out.extend_from_slice(&0u16.to_le_bytes());
            run = 0;
        }
        run += 1;
    }
    out.extend_from_slice(&(run as u16).to_le_bytes());
    std::fs::File::create(&a[2]).unwrap().write_all(&out).unwrap();
    println!("{:?} box, {} voxels, {} bytes", mask.shape(), b.voxels, out.len());
    if let Some(t) = a.get(3) {
        let mut m = Volume::new(mask, v.spacing);
        m.origin = v.origin;
        bbm_volume::write_tiff(&m, std::path::Path::new(t)).unwrap();
    }
}
