//! Helper for bench/volume/compare_tifffile.sh:
//!   volbench write PATH N [SPACING_UM]  writes an N^3 u16 volume as TIFF (or PATH.raw + .json)
//!   volbench read PATH [REPEATS]        reads it REPEATS times, prints the best MB/s
use bbm_volume::{read_volume, write_raw, write_tiff, Spacing, Volume};
use ndarray::Array3;
use std::path::Path;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let usage = "usage: volbench write PATH N [SPACING_UM] | volbench read PATH [REPEATS]";
    match args.get(1).map(String::as_str) {
        Some("write") if args.len() >= 4 => {
            let path = Path::new(&args[2]);
            let n: usize = args[3].parse().expect("N");
            let sp: f64 = args.get(4).map(|s| s.parse().expect("SPACING_UM")).unwrap_or(4.95);
            let data = Array3::from_shape_fn((n, n, n), |(z, y, x)| ((z * 131 + y * 17 + x * 3) % 65521) as u16);
            let vol = Volume::new(data, Spacing::isotropic(sp));
            let t = Instant::now();
            if path.extension().is_some_and(|e| e == "raw") {
                write_raw(&vol, path).expect("write raw");
            } else {
                write_tiff(&vol, path).expect("write tiff");
            }
            let s = t.elapsed().as_secs_f64();
            println!("write {} {:.3} s {:.0} MB/s", path.display(), s, (n * n * n * 2) as f64 / s / 1e6);
        }
        Some("read") if args.len() >= 3 => {
            let path = Path::new(&args[2]);
            let reps: usize = args.get(3).map(|s| s.parse().expect("REPEATS")).unwrap_or(5);
            let mut best = f64::INFINITY;
            let mut bytes = 0usize;
            for _ in 0..reps {
                let t = Instant::now();
                let v = read_volume(path).expect("read");
                best = best.min(t.elapsed().as_secs_f64());
                let [z, y, x] = v.shape_zyx();
                bytes = z * y * x * v.dtype().size_bytes();
            }
            println!("bbm_read_s {best:.4}");
            println!("bbm_read_MBps {:.0}", bytes as f64 / best / 1e6);
        }
        _ => {
            eprintln!("{usage}");
            std::process::exit(2);
        }
    }
}
