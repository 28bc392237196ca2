//! Write a synthetic pack scan (u16) and its truth labels as TIFFs, for benchmarks:
//! `cargo run --release -p bbm-segment --example make_phantom -- N GRAINS SNR OUTDIR`
//! Grain radii scale with N so that GRAINS spheres fill about a third of the volume.

use bbm_segment::synth;
use bbm_volume::{write_tiff, Spacing, Volume};
use std::path::PathBuf;

fn main() -> anyhow::Result<()> {
    let a: Vec<String> = std::env::args().collect();
    let n: usize = a.get(1).map(|s| s.parse()).transpose()?.unwrap_or(256);
    let count: usize = a.get(2).map(|s| s.parse()).transpose()?.unwrap_or(30);
    let snr: f64 = a.get(3).map(|s| s.parse()).transpose()?.unwrap_or(10.0);
    let out = PathBuf::from(a.get(4).cloned().unwrap_or_else(|| "bench/out".into()));
    std::fs::create_dir_all(&out)?;
    // mean radius so that count spheres take ~30 % of n³
    let r = (0.3 * (n as f64).powi(3) / count as f64 * 3.0 / (4.0 * std::f64::consts::PI)).cbrt();
    let scene = synth::pack(n, count, 0.8 * r, 1.2 * r, snr, 7);
    let s = synth::render(&scene);
    let sp = Spacing::isotropic(4.95);
    write_tiff(&Volume::new(s.grey, sp), &out.join(format!("pack{n}.tif")))?;
    write_tiff(&Volume::new(s.truth, sp), &out.join(format!("pack{n}_truth.tif")))?;
    println!("{} grains, r ≈ {r:.1} voxels -> {}", scene.spheres.len(), out.display());
    Ok(())
}
