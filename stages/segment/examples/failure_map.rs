//! Failure map of the default segmentation on two-grain phantoms: noise (SNR) × contact width
//! (neck radius / grain radius). Writes docs/segment_failure_map.svg (bbm-chart CategoryMap)
//! and rewrites the table between the failure-map markers of docs/segment.md.
//!
//! `cargo run --release -p bbm-segment --example failure_map [-- RADIUS_VOX SEEDS]`

use bbm_chart::{write_category_map, CategoryMap};
use bbm_segment::failure::{classify_two_grains, Outcome};
use bbm_segment::SegmentParams;
use std::path::Path;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let r: f64 = args.get(1).map(|s| s.parse()).transpose()?.unwrap_or(15.0);
    let seeds: u64 = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(3);
    let snrs = [20.0, 10.0, 5.0, 3.0];
    let necks = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9];
    let params = SegmentParams::default();
    let mut cells = Vec::new();
    let mut table = String::new();
    table += &format!(
        "Two equal spheres of radius {r} voxels, blur σ = 1 voxel, {seeds} noise seeds per cell, default parameters \
         (marker h = {} voxels, {} diffusion iterations). Cell = majority outcome (count of seeds).\n\n",
        params.marker_h, params.diffusion.iterations
    );
    table += "| SNR \\ neck/r |";
    for n in necks {
        table += &format!(" {n:.1} |");
    }
    table += "\n|---|";
    table += &"---|".repeat(necks.len());
    table += "\n";
    for &snr in &snrs {
        let mut row = Vec::new();
        table += &format!("| {snr} |");
        for &neck in &necks {
            let outs: Vec<Outcome> = (0..seeds).map(|s| classify_two_grains(r, neck, snr, 100 + s, &params)).collect();
            let best = Outcome::ALL
                .iter()
                .copied()
                .max_by_key(|o| (outs.iter().filter(|x| *x == o).count(), std::cmp::Reverse(*o)))
                .unwrap();
            let k = outs.iter().filter(|x| **x == best).count();
            eprintln!("snr {snr} neck {neck}: {outs:?}");
            table += &format!(" {} {k}/{seeds} |", best.name());
            row.push(Outcome::ALL.iter().position(|o| *o == best).unwrap());
        }
        table += "\n";
        cells.push(row);
    }
    let map = CategoryMap {
        title: format!("bbm-segment on two spheres (r = {r} voxels), default parameters"),
        x_label: "neck radius / grain radius".into(),
        y_label: "SNR (contrast / noise sigma)".into(),
        x_ticks: necks.iter().map(|n| format!("{n:.1}")).collect(),
        y_ticks: snrs.iter().map(|s| format!("{s}")).collect(),
        cells,
        classes: Outcome::ALL.iter().map(|o| o.name().to_string()).collect(),
    };
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs");
    write_category_map(&map, &root.join("segment_failure_map.svg"))?;
    let doc = root.join("segment.md");
    let (begin, end) = ("<!-- failure-map:begin -->", "<!-- failure-map:end -->");
    if let Ok(text) = std::fs::read_to_string(&doc) {
        if let (Some(a), Some(b)) = (text.find(begin), text.find(end)) {
            let new = format!("{}{begin}\n{table}{}", &text[..a], &text[b..]);
            bbm_volume::atomic::write_bytes_atomic(&doc, new.as_bytes())?;
        }
    }
    println!("{table}");
    Ok(())
}
