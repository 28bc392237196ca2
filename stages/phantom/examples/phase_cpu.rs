//! CPU seconds (user + system, all threads) of each phase of a pack phantom, read from
//! /proc/self/stat so that the numbers mean something on a busy machine.
//! `cargo run --release -p bbm-phantom --example phase_cpu -- 512 200`
use bbm_phantom::render::{self, RenderInput, ScanParams};
use bbm_phantom::scene::{self, SceneKind, SceneParams};
use std::time::Instant;

fn cpu_s() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let f: Vec<&str> = s.rsplit(')').next().unwrap_or("").split_whitespace().collect();
    let t = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (t(11) + t(12)) / 100.0
}

fn main() {
    let a: Vec<usize> = std::env::args().skip(1).filter_map(|v| v.parse().ok()).collect();
    let mut p = SceneParams::new(SceneKind::Pack);
    p.size = Some(*a.first().unwrap_or(&512));
    p.grains = Some(*a.get(1).unwrap_or(&200));
    let scan = ScanParams::default();
    let mut mark = (cpu_s(), Instant::now());
    let mut lap = |name: &str| {
        let now = (cpu_s(), Instant::now());
        println!("{name:>8}: cpu {:6.2} s  wall {:6.2} s", now.0 - mark.0, (now.1 - mark.1).as_secs_f64());
        mark = now;
    };
    let sc = scene::build(&p).unwrap();
    lap("build");
    let input = RenderInput { grains: &sc.grains, mold: sc.mold.as_ref(), grid: sc.grid };
    let (mut clean, _labels) = render::render_clean(&input, &scan, &|_| {}).unwrap();
    lap("clean");
    render::gaussian_blur(&mut clean, scan.blur_sigma_vox);
    lap("blur");
    let grey = render::add_noise_u16(&clean, &scan, &|_| {});
    lap("noise");
    println!("{} grains, {} contacts, {} voxels", sc.grains.len(), sc.contacts.len(), grey.len());
}
