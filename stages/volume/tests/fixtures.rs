//! TIFFs written by another program (tifffile; fixtures/make_fixtures.py) read correctly,
//! values and voxel size included.
use bbm_volume::*;
use serde_json::Value;
use std::path::PathBuf;

fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/volume")
}

fn expected() -> Value {
    let text = std::fs::read_to_string(fixtures().join("expected.json")).expect("fixtures/volume/expected.json");
    serde_json::from_str(&text).unwrap()
}

fn value_at(v: &AnyVolume, z: usize, y: usize, x: usize) -> f64 {
    match v {
        AnyVolume::U8(v) => v.data[[z, y, x]] as f64,
        AnyVolume::U16(v) => v.data[[z, y, x]] as f64,
        AnyVolume::U32(v) => v.data[[z, y, x]] as f64,
        AnyVolume::F32(v) => v.data[[z, y, x]] as f64,
    }
}

fn sum(v: &AnyVolume) -> f64 {
    match v {
        AnyVolume::U8(v) => v.data.iter().map(|&x| x as f64).sum(),
        AnyVolume::U16(v) => v.data.iter().map(|&x| x as f64).sum(),
        AnyVolume::U32(v) => v.data.iter().map(|&x| x as f64).sum(),
        AnyVolume::F32(v) => v.data.iter().map(|&x| x as f64).sum(),
    }
}

#[test]
fn tifffile_fixtures_read_with_values_and_voxel_size() {
    let exp = expected();
    let files = exp["files"].as_object().unwrap();
    let mut good = 0;
    for (name, e) in files {
        let path = fixtures().join(name);
        if let Some(err) = e.get("error") {
            let got = read_volume(&path).expect_err(name);
            let kind = format!("{got:?}");
            assert!(kind.starts_with(err.as_str().unwrap()), "{name}: expected {err}, got {kind}");
            assert!(got.to_string().contains(name.as_str()), "{name}: message names the file: {got}");
            continue;
        }
        let v = read_volume(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        let shape: Vec<usize> =
            e["shape_zyx"].as_array().unwrap().iter().map(|x| x.as_u64().unwrap() as usize).collect();
        assert_eq!(v.shape_zyx().to_vec(), shape, "{name}");
        assert_eq!(v.dtype().name(), e["dtype"].as_str().unwrap(), "{name}");
        let sp = v.spacing();
        for (got, key) in [(sp.x_um, "x_um"), (sp.y_um, "y_um"), (sp.z_um, "z_um")] {
            let want = e["spacing"][key].as_f64().unwrap();
            assert!((got - want).abs() <= want * 1e-6, "{name}: {key} = {got}, expected {want}");
        }
        assert_eq!(sum(&v), e["sum"].as_f64().unwrap(), "{name}: sum of voxels");
        for p in e["probes_zyx_value"].as_array().unwrap() {
            let p: Vec<f64> = p.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
            let got = value_at(&v, p[0] as usize, p[1] as usize, p[2] as usize);
            assert_eq!(got, p[3], "{name}: voxel {p:?}");
        }
        good += 1;
    }
    assert!(good >= 8, "all readable fixtures were checked ({good})");
}

#[test]
fn our_rewrite_of_a_tifffile_fixture_is_identical() {
    let v = read_volume(&fixtures().join("u16_be_deflate_tiled_cm.tif")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("again.tif");
    v.write_tiff(&out).unwrap();
    let back = read_volume(&out).unwrap();
    assert_eq!(back.as_typed::<u16>().unwrap().data, v.as_typed::<u16>().unwrap().data);
    assert!((back.spacing().x_um - 3.0).abs() < 1e-9);
}
