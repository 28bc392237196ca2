//! Round trips: every dtype through TIFF (classic and BigTIFF), raw, and a slice folder.
use bbm_volume::*;
use ndarray::Array3;
use proptest::prelude::*;
use std::path::Path;

fn files_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> =
        std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    v.sort();
    v
}

/// Voxel sizes survive files to 1e-9 relative (decimal text and 32-bit rationals).
fn assert_close(a: Spacing, b: Spacing) {
    for (x, y) in [(a.x_um, b.x_um), (a.y_um, b.y_um), (a.z_um, b.z_um)] {
        assert!((x - y).abs() <= y.abs() * 1e-9, "spacing {a:?} vs {b:?}");
    }
}

fn check_all_formats<T: Voxel>(vol: Volume<T>) {
    let dir = tempfile::tempdir().unwrap();
    let any = AnyVolume::from(vol.clone());
    let tif = dir.path().join("v.tif");
    write_tiff(&vol, &tif).unwrap();
    let back = read_volume(&tif).unwrap();
    assert_eq!(back.dtype(), T::DTYPE);
    assert_eq!(back.as_typed::<T>().unwrap().data, vol.data);
    assert_close(back.spacing(), vol.spacing);
    assert_eq!(back.origin(), vol.origin, "TIFF keeps the origin (bbm_origin_um, exact)");

    let big = dir.path().join("big.tif");
    write_tiff_with(&vol, &big, &TiffWriteOptions { kind: TiffKindChoice::Big }).unwrap();
    let bytes = std::fs::read(&big).unwrap();
    assert_eq!(&bytes[2..4], &[43, 0], "BigTIFF magic");
    let back_big = read_volume(&big).unwrap();
    assert_eq!(back_big.as_typed::<T>().unwrap().data, vol.data);
    assert_eq!(back_big.origin(), vol.origin);

    let raw = dir.path().join("v.raw");
    any.write_raw(&raw).unwrap();
    let back = read_volume(&raw).unwrap();
    assert_eq!(back.as_typed::<T>().unwrap().data, vol.data);
    assert_close(back.spacing(), vol.spacing);
    let o = back.origin();
    assert_close(Spacing { x_um: o.x_um, y_um: o.y_um, z_um: o.z_um }, {
        let o = vol.origin;
        Spacing { x_um: o.x_um, y_um: o.y_um, z_um: o.z_um }
    });
    let via_json = read_volume(&dir.path().join("v.json")).unwrap();
    assert_eq!(via_json, back, "sidecar path reads the same volume");
    assert_eq!(files_in(dir.path()), vec!["big.tif", "v.json", "v.raw", "v.tif"], "no temp files left");
}

fn vol_of<T: Voxel>(shape: (usize, usize, usize), f: impl Fn(usize) -> T, sp: Spacing) -> Volume<T> {
    let n = shape.0 * shape.1 * shape.2;
    let mut v = Volume::new(Array3::from_shape_vec(shape, (0..n).map(f).collect()).unwrap(), sp);
    v.origin = Origin { x_um: 1.5, y_um: -2.0, z_um: 0.25 };
    v
}

#[test]
fn every_dtype_round_trips_tiff_bigtiff_and_raw() {
    let sp = Spacing { x_um: 1.98, y_um: 2.5, z_um: 4.95 };
    check_all_formats(vol_of((3, 4, 5), |i| (i * 37 % 256) as u8, sp));
    check_all_formats(vol_of((3, 4, 5), |i| (i * 4099 % 65536) as u16, sp));
    check_all_formats(vol_of((3, 4, 5), |i| (i as u32).wrapping_mul(2_654_435_761), sp));
    check_all_formats(vol_of((3, 4, 5), |i| i as f32 * -0.37 + 1e-3, sp));
}

#[test]
fn single_slice_volume_round_trips() {
    check_all_formats(vol_of((1, 7, 3), |i| i as u16, Spacing::isotropic(0.7)));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]
    #[test]
    fn random_small_volumes_round_trip(
        nz in 1usize..5, ny in 1usize..9, nx in 1usize..9, seed in any::<u64>(),
        dt in 0usize..4, sx in 0.1f64..50.0, sz in 0.1f64..50.0,
    ) {
        let sp = Spacing { x_um: sx, y_um: sx, z_um: sz };
        let h = move |i: usize| (seed ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        match dt {
            0 => check_all_formats(vol_of((nz, ny, nx), |i| h(i) as u8, sp)),
            1 => check_all_formats(vol_of((nz, ny, nx), |i| h(i) as u16, sp)),
            2 => check_all_formats(vol_of((nz, ny, nx), |i| h(i) as u32, sp)),
            _ => check_all_formats(vol_of((nz, ny, nx), |i| f32::from_bits((h(i) as u32 & 0x3fff_ffff) | 0x0080_0000), sp)),
        }
    }
}

#[test]
fn slice_folder_reads_in_natural_name_order() {
    let dir = tempfile::tempdir().unwrap();
    let sp = Spacing::isotropic(3.0);
    // Names chosen so that plain string order (s1, s10, s2) would be wrong.
    for z in [1usize, 2, 10] {
        let v = vol_of((1, 3, 4), move |i| (i + 100 * z) as u16, sp);
        write_tiff(&v, &dir.path().join(format!("s{z}.tif"))).unwrap();
    }
    std::fs::write(dir.path().join("notes.txt"), "ignored").unwrap();
    let v = read_volume(dir.path()).unwrap();
    assert_eq!(v.shape_zyx(), [3, 3, 4]);
    let d = &v.as_typed::<u16>().unwrap().data;
    assert_eq!([d[[0, 0, 0]], d[[1, 0, 0]], d[[2, 0, 0]]], [100, 200, 1000]);
    assert_eq!(v.spacing(), sp);
}

#[test]
fn to_labels_accepts_whole_floats_and_rejects_fractions() {
    let v = AnyVolume::from(vol_of((1, 2, 2), |i| i as f32, Spacing::default()));
    assert_eq!(v.to_labels_u32().unwrap().data.as_slice().unwrap(), &[0, 1, 2, 3]);
    let bad = AnyVolume::from(vol_of((1, 2, 2), |i| i as f32 + 0.5, Spacing::default()));
    assert!(matches!(bad.to_labels_u32(), Err(VolumeError::NotLabels { .. })));
    for v in [-1.0f32, 4_294_967_296.0, f32::NAN] {
        let bad = AnyVolume::from(vol_of((1, 1, 1), |_| v, Spacing::default()));
        assert!(matches!(bad.to_labels_u32(), Err(VolumeError::NotLabels { .. })), "{v}");
    }
    let u = AnyVolume::from(vol_of((2, 1, 1), |i| i as u16 + 7, Spacing::default()));
    assert_eq!(u.to_labels_u32().unwrap().data.as_slice().unwrap(), &[7, 8]);
    assert_eq!(u.to_f32().data.as_slice().unwrap(), &[7.0, 8.0]);
}

#[test]
fn atomic_writer_leaves_nothing_when_the_closure_fails() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("report.json");
    let r = atomic::write_file_atomic(&p, |w| {
        w.write_all(b"{half")?;
        Err(std::io::Error::other("interrupted"))
    });
    assert!(matches!(r, Err(VolumeError::Write { .. })));
    assert!(files_in(dir.path()).is_empty(), "{:?}", files_in(dir.path()));
    atomic::write_json_atomic(&p, &serde_json::json!({"ok": true})).unwrap();
    assert_eq!(files_in(dir.path()), vec!["report.json"]);
    let back: serde_json::Value = serde_json::from_slice(&std::fs::read(&p).unwrap()).unwrap();
    assert_eq!(back["ok"], true);
}

/// ImageJ/Fiji read an ImageJ stack from its first IFD and assume the pages are contiguous:
/// a writer that puts IFDs between pages makes Fiji show garbage from slice 2 on.
#[test]
fn imagej_stack_pages_are_contiguous_so_fiji_reads_them() {
    use tiff::decoder::Decoder;
    use tiff::tags::Tag;
    let dir = tempfile::tempdir().unwrap();
    for (name, big) in [("c.tif", TiffKindChoice::Classic), ("b.tif", TiffKindChoice::Big)] {
        let p = dir.path().join(name);
        // 5 x 7 u8 pages: odd page size, so padding mistakes would show.
        let v = vol_of((3, 5, 7), |i| i as u8, Spacing { x_um: 1.98, y_um: 1.98, z_um: 4.95 });
        write_tiff_with(&v, &p, &TiffWriteOptions { kind: big }).unwrap();
        let mut dec = Decoder::new(std::fs::File::open(&p).unwrap()).unwrap();
        let desc = dec.get_tag_ascii_string(Tag::ImageDescription).unwrap();
        assert!(
            desc.starts_with("ImageJ=") && desc.contains("images=3\n") && desc.contains("spacing=4.95\n"),
            "{desc}"
        );
        assert!(desc.contains("unit=micron\n"), "{desc}");
        let mut starts = vec![];
        loop {
            starts.push(dec.get_tag_u64_vec(Tag::StripOffsets).unwrap()[0]);
            assert_eq!(dec.get_tag_u32(Tag::ResolutionUnit).unwrap(), 1);
            if !dec.more_images() {
                break;
            }
            dec.next_image().unwrap();
        }
        assert_eq!(starts.len(), 3);
        for (z, s) in starts.iter().enumerate() {
            assert_eq!(*s, starts[0] + z as u64 * 35, "{name}: page {z} not contiguous");
        }
    }
}
