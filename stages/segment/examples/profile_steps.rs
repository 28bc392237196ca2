//! Time single steps on a TIFF (one thread by default): `profile_steps FILE [THREADS]`.
use bbm_segment::diffusion::{anisotropic_diffusion, DiffusionParams};
use bbm_segment::pipeline::process_cpu_s;
use std::time::Instant;

fn main() -> anyhow::Result<()> {
    let a: Vec<String> = std::env::args().collect();
    let threads: usize = a.get(2).map(|s| s.parse()).transpose()?.unwrap_or(1);
    rayon::ThreadPoolBuilder::new().num_threads(threads).build_global()?;
    let v = bbm_volume::read_volume(std::path::Path::new(&a[1]))?;
    let bbm_volume::AnyVolume::U16(v) = v else { anyhow::bail!("u16 expected") };
    let dims = bbm_segment::Dims::of(&v.data.view());
    let (t, c) = (Instant::now(), process_cpu_s());
    let f = bbm_segment::diffusion::to_f32_checked(&v.data.view())?;
    println!("to_f32: {:.3} s wall, {:.2} CPU-s", t.elapsed().as_secs_f64(), process_cpu_s() - c);
    let (t, c) = (Instant::now(), process_cpu_s());
    let s = bbm_segment::diffusion::estimate_noise_sigma(&f, dims);
    println!("noise {s}: {:.3} s wall, {:.2} CPU-s", t.elapsed().as_secs_f64(), process_cpu_s() - c);
    for it in [0u32, 5, 10] {
        let (t, c) = (Instant::now(), process_cpu_s());
        let p = DiffusionParams { iterations: it, ..Default::default() };
        let _ = anisotropic_diffusion(v.data.view(), &p)?;
        println!("diffusion {it:2} it: {:.3} s wall, {:.2} CPU-s", t.elapsed().as_secs_f64(), process_cpu_s() - c);
    }
    Ok(())
}
