//! Time of the one pass over a label volume (`label_boxes`: boxes, voxel counts and runs),
//! fastest of `BBM_REPS` (default 30), on n³ little-endian u32 labels written by the pack
//! example: `cargo run --release -p bbm-surface --example label_scan -- labels.raw 256`.
use bbm_volume::{Spacing, Volume};
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let path = args.first().expect("labels.raw");
    let n: usize = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(256);
    let bytes = std::fs::read(path).expect("raw labels");
    assert_eq!(bytes.len(), 4 * n * n * n, "{path} is not {n}³ u32 labels");
    let data: Vec<u32> = bytes.chunks_exact(4).map(|c| u32::from_le_bytes(c.try_into().unwrap())).collect();
    let v = Volume::new(ndarray::Array3::from_shape_vec((n, n, n), data).unwrap(), Spacing::isotropic(5.0));
    let reps: usize = std::env::var("BBM_REPS").ok().and_then(|s| s.parse().ok()).unwrap_or(30);
    let mut best = f64::INFINITY;
    let mut labels = 0;
    for _ in 0..reps {
        let t = Instant::now();
        labels = bbm_surface::label_boxes(&v).len();
        best = best.min(t.elapsed().as_secs_f64());
    }
    println!("{labels} labels, label_boxes fastest of {reps}: {:.2} ms", best * 1e3);
}
