//! Scene-level truth: column3 grains, contacts and mold; pack counts; files on disk.

use bbm_phantom::output;
use bbm_phantom::render::{self, RenderInput, ScanParams};
use bbm_phantom::scene::{self, SceneKind, SceneParams};

fn small_column() -> scene::Scene {
    // Coarser than the default 4.95 µm so the test stays fast; same geometry in µm.
    let mut p = SceneParams::new(SceneKind::Column3);
    p.voxel_um = Some(12.0);
    p.seed = 7;
    scene::build(&p).unwrap()
}

#[test]
fn column3_has_three_touching_grains_and_an_unlabelled_mold() {
    let sc = small_column();
    assert_eq!(sc.grains.len(), 3);
    // Stacked: each grain touches at least one other grain, and the stack is connected.
    assert!(sc.contacts.len() >= 2, "contacts: {:?}", sc.contacts);
    for i in 0..3 {
        assert!(sc.contacts.iter().any(|c| c.a == i || c.b == i), "grain {i} touches no grain");
    }
    for c in &sc.contacts {
        assert!(c.geometry.overlap_um > 0.0 && c.geometry.area_um2 > 0.0);
        // Small contact areas: well below a grain cross-section.
        assert!(c.geometry.area_um2 < 0.1 * std::f64::consts::PI * 300f64.powi(2), "{:?}", c);
    }
    let walls: Vec<&str> = sc.wall_contacts.iter().map(|w| w.wall).collect();
    assert!(walls.contains(&"bottom_plate") && walls.contains(&"top_plate"), "{walls:?}");
    let mold = sc.mold.expect("column3 has a mold");
    assert_eq!(mold.inner_radius_um, 500.0);

    let scan = ScanParams { snr: f64::INFINITY, blur_sigma_vox: 0.0, ..ScanParams::default() };
    let input = RenderInput { grains: &sc.grains, mold: sc.mold.as_ref(), grid: sc.grid };
    let r = render::render(&input, &scan, &|_| {}).unwrap();
    let labels: std::collections::BTreeSet<u32> = r.truth.data.iter().copied().collect();
    assert_eq!(labels.into_iter().collect::<Vec<_>>(), vec![0, 1, 2, 3]);
    // Truth matches each grain's analytic volume (the small contact lenses aside).
    let counts = output::label_counts(&r.truth, 3);
    for (i, g) in sc.grains.iter().enumerate() {
        let v = counts[i + 1] as f64 * sc.voxel_um.powi(3);
        assert!((v / g.volume_um3() - 1.0).abs() < 0.01, "grain {}: {v} vs {}", i + 1, g.volume_um3());
    }
    // Acrylic voxels (mold wall and pistons) are present in the grey image and are label 0.
    let mut acrylic = 0usize;
    for (g, l) in r.grey.data.iter().zip(r.truth.data.iter()) {
        if *g == scan.grey.acrylic as u16 {
            acrylic += 1;
            assert_eq!(*l, 0, "mold voxel labelled as a grain");
        }
    }
    assert!(acrylic > 1000, "mold not rendered ({acrylic} voxels)");
}

#[test]
fn pack_generates_the_requested_grain_count() {
    let mut p = SceneParams::new(SceneKind::Pack);
    p.size = Some(64);
    p.grains = Some(12);
    let sc = scene::build(&p).unwrap();
    assert_eq!(sc.grains.len(), 12);
    // Dropped grains do not float: each rests on the floor or on another grain.
    for i in 0..12 {
        let on_floor = sc.wall_contacts.iter().any(|w| w.grain == i && w.wall == "floor");
        let on_grain = sc.contacts.iter().any(|c| c.a == i || c.b == i);
        assert!(on_floor || on_grain, "grain {i} floats");
    }
    let scan = ScanParams { supersample: 2, ..ScanParams::default() };
    let input = RenderInput { grains: &sc.grains, mold: None, grid: sc.grid };
    let r = render::render(&input, &scan, &|_| {}).unwrap();
    let counts = output::label_counts(&r.truth, 12);
    assert!(counts[1..].iter().all(|&c| c > 0), "a grain has no voxel: {counts:?}");
}

#[test]
fn written_files_read_back_with_geometry_and_report() {
    let mut p = SceneParams::new(SceneKind::TwoGrains);
    p.neck_ratio = 0.4;
    p.grain_radius_um = 60.0;
    let sc = scene::build(&p).unwrap();
    let scan = ScanParams::default();
    let input = RenderInput { grains: &sc.grains, mold: None, grid: sc.grid };
    let r = render::render(&input, &scan, &|_| {}).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let w = output::write_outputs(dir.path(), &sc, &r, || {
        output::report(
            &sc,
            &scan,
            &r.truth,
            bbm_contracts::phantom::PhantomTimings { build: 0.0, render: 0.0, write: 0.0 },
        )
    })
    .unwrap();
    let grey = bbm_volume::read_volume(&w.volume).unwrap();
    assert_eq!(grey.as_typed::<u16>().unwrap().data, r.grey.data);
    assert!((grey.spacing().x_um - 5.0).abs() < 1e-9);
    let truth = bbm_volume::read_volume(&w.truth).unwrap().to_labels_u32().unwrap();
    assert_eq!(truth.data, r.truth.data);
    let rep: bbm_contracts::phantom::PhantomReport =
        serde_json::from_str(&std::fs::read_to_string(&w.report).unwrap()).unwrap();
    assert_eq!(rep.header.tool, "bbm-phantom");
    assert_eq!(rep.grains.len(), 2);
    assert_eq!(rep.contacts.len(), 1);
    let a = std::f64::consts::PI * (0.4f64 * 60.0).powi(2);
    assert!((rep.contacts[0].area_um2 / a - 1.0).abs() < 0.03, "{} vs {a}", rep.contacts[0].area_um2);
    assert_eq!(
        rep.grains[0].truth_voxels + rep.grains[1].truth_voxels,
        r.truth.data.iter().filter(|&&l| l > 0).count() as u64
    );
}
