//! Every bad input gets its own error variant, names the file, and leaves no output behind.
use bbm_volume::*;
use ndarray::Array3;
use std::path::{Path, PathBuf};

fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/volume")
}

/// What a stage does: read the input, and only if that worked write the output.
fn convert(input: &Path, out_dir: &Path) -> Result<(), VolumeError> {
    let v = read_volume(input)?;
    v.write_tiff(&out_dir.join("out.tif"))
}

/// Run `convert`, return its error after checking that the output folder stayed empty.
fn fails(input: &Path) -> VolumeError {
    let out = tempfile::tempdir().unwrap();
    let e = convert(input, out.path()).expect_err("bad input must fail");
    let left: Vec<_> = std::fs::read_dir(out.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert!(left.is_empty(), "output left behind: {left:?}");
    let name = input.file_name().unwrap().to_string_lossy().into_owned();
    assert!(e.to_string().contains(&name), "message names the file: {e}");
    e
}

fn small_u16() -> Volume<u16> {
    Volume::new(Array3::from_shape_fn((4, 16, 16), |(z, y, x)| (z * 256 + y * 16 + x) as u16), Spacing::isotropic(2.0))
}

/// A minimal little-endian classic TIFF with one page described by `entries` (tag, type, value).
fn handmade_tiff(entries: &[(u16, u16, u32)], extra: &[u8]) -> Vec<u8> {
    let mut b = b"II*\0".to_vec();
    b.extend_from_slice(&8u32.to_le_bytes());
    b.extend_from_slice(&(entries.len() as u16).to_le_bytes());
    for &(tag, ty, v) in entries {
        b.extend_from_slice(&tag.to_le_bytes());
        b.extend_from_slice(&ty.to_le_bytes());
        b.extend_from_slice(&1u32.to_le_bytes());
        if ty == 3 {
            b.extend_from_slice(&(v as u16).to_le_bytes());
            b.extend_from_slice(&[0, 0]);
        } else {
            b.extend_from_slice(&v.to_le_bytes());
        }
    }
    b.extend_from_slice(&0u32.to_le_bytes());
    b.extend_from_slice(extra);
    b
}

/// Tags of a one-strip 8-bit grayscale page of `w` x `h` whose strip starts at `off`, `bytes` long.
fn gray8_page(w: u32, h: u32, compression: u32, off: u32, bytes: u32) -> Vec<(u16, u16, u32)> {
    vec![
        (256, 4, w),
        (257, 4, h),
        (258, 3, 8),
        (259, 3, compression),
        (262, 3, 1),
        (273, 4, off),
        (277, 3, 1),
        (278, 4, h),
        (279, 4, bytes),
    ]
}

#[test]
fn truncated_tiff_is_corrupt() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("cut.tif");
    write_tiff(&small_u16(), &p).unwrap();
    let bytes = std::fs::read(&p).unwrap();
    for keep in [bytes.len() / 2, bytes.len() - 40, 6] {
        std::fs::write(&p, &bytes[..keep]).unwrap();
        assert!(matches!(fails(&p), VolumeError::CorruptTiff { .. }), "cut at {keep}");
    }
}

#[test]
fn garbage_and_non_tiff_files_are_corrupt() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("text.tif");
    std::fs::write(&p, "this is not an image, just text pretending").unwrap();
    assert!(matches!(fails(&p), VolumeError::CorruptTiff { .. }));
    let p = dir.path().join("garbage.tif");
    let mut b = b"II*\0".to_vec();
    b.extend((0..200u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8));
    std::fs::write(&p, &b).unwrap();
    let e = fails(&p);
    assert!(matches!(e, VolumeError::CorruptTiff { .. } | VolumeError::ClaimsTooMuch { .. }), "{e:?}");
}

#[test]
fn rgb_and_palette_tiffs_are_not_grayscale() {
    for name in ["bad_rgb.tif", "bad_palette.tif"] {
        let e = fails(&fixtures().join(name));
        assert!(matches!(e, VolumeError::NotGrayscale { .. }), "{name}: {e:?}");
    }
    assert!(matches!(fails(&fixtures().join("bad_int16.tif")), VolumeError::UnsupportedSampleType { .. }));
}

#[test]
fn pages_of_different_sizes_or_types_are_refused() {
    use tiff::encoder::{colortype, TiffEncoder};
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("mixed.tif");
    {
        let mut enc = TiffEncoder::new(std::fs::File::create(&p).unwrap()).unwrap();
        enc.write_image::<colortype::Gray8>(4, 3, &[1u8; 12]).unwrap();
        enc.write_image::<colortype::Gray8>(5, 3, &[2u8; 15]).unwrap();
    }
    match fails(&p) {
        VolumeError::InconsistentPages { page, .. } => assert_eq!(page, 1),
        e => panic!("{e:?}"),
    }
    let p = dir.path().join("mixed_type.tif");
    {
        let mut enc = TiffEncoder::new(std::fs::File::create(&p).unwrap()).unwrap();
        enc.write_image::<colortype::Gray8>(4, 3, &[1u8; 12]).unwrap();
        enc.write_image::<colortype::Gray8>(4, 3, &[1u8; 12]).unwrap();
        enc.write_image::<colortype::Gray16>(4, 3, &[2u16; 12]).unwrap();
    }
    match fails(&p) {
        VolumeError::InconsistentPages { page, .. } => assert_eq!(page, 2),
        e => panic!("{e:?}"),
    }
    // Same in a slice folder: the odd file is named.
    let d = dir.path().join("slices");
    std::fs::create_dir(&d).unwrap();
    let a = Volume::new(Array3::<u8>::zeros((1, 3, 4)), Spacing::default());
    let b = Volume::new(Array3::<u8>::zeros((1, 3, 5)), Spacing::default());
    write_tiff(&a, &d.join("z0.tif")).unwrap();
    write_tiff(&b, &d.join("z1.tif")).unwrap();
    let out = tempfile::tempdir().unwrap();
    match convert(&d, out.path()).unwrap_err() {
        VolumeError::InconsistentPages { path, .. } => assert!(path.ends_with("z1.tif")),
        e => panic!("{e:?}"),
    }
    assert_eq!(std::fs::read_dir(out.path()).unwrap().count(), 0);
}

#[test]
fn raw_whose_sidecar_shape_mismatches_the_file_size() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("v.raw");
    write_raw(&small_u16(), &p).unwrap();
    let side = dir.path().join("v.json");
    let text = std::fs::read_to_string(&side).unwrap().replace("16,", "17,");
    std::fs::write(&side, text).unwrap();
    match fails(&p) {
        VolumeError::RawSizeMismatch { expected_bytes, actual_bytes, .. } => {
            assert_eq!(actual_bytes, 4 * 16 * 16 * 2);
            assert_ne!(expected_bytes, actual_bytes as u128);
        }
        e => panic!("{e:?}"),
    }
    // A sidecar claiming 10^12 voxels: error from the length check, no allocation.
    std::fs::write(&side, r#"{"shape_zyx":[10000,10000,10000],"dtype":"u8","byte_order":"little","spacing":{"x_um":1,"y_um":1,"z_um":1}}"#).unwrap();
    assert!(matches!(fails(&p), VolumeError::RawSizeMismatch { .. }));
    std::fs::write(&side, "{ not json").unwrap();
    assert!(matches!(fails(&side), VolumeError::BadSidecar { .. }));
    std::fs::write(&side, r#"{"shape_zyx":[4,16,16],"dtype":"u16","spacing":{"x_um":0,"y_um":1,"z_um":1}}"#).unwrap();
    assert!(matches!(fails(&side), VolumeError::InvalidSpacing { .. }), "names the sidecar");
    std::fs::remove_file(&side).unwrap();
    assert!(matches!(fails(&p), VolumeError::MissingSidecar { .. }));
}

#[test]
fn empty_folder_and_missing_files() {
    let dir = tempfile::tempdir().unwrap();
    let empty = dir.path().join("empty_stack");
    std::fs::create_dir(&empty).unwrap();
    std::fs::write(empty.join("readme.txt"), "no tiffs here").unwrap();
    assert!(matches!(fails(&empty), VolumeError::EmptyFolder { .. }));
    for name in ["missing.tif", "missing.raw", "missing.json", "missing_dir"] {
        assert!(matches!(fails(&dir.path().join(name)), VolumeError::NotFound { .. }), "{name}");
    }
    let odd = dir.path().join("volume.nrrd");
    std::fs::write(&odd, "x").unwrap();
    assert!(matches!(fails(&odd), VolumeError::UnknownFormat { .. }));
}

#[test]
fn header_claiming_a_terapixel_page_is_refused_before_allocating() {
    let dir = tempfile::tempdir().unwrap();
    // 10^6 x 10^6 8-bit page = 10^12 voxels, uncompressed, in a 200-byte file.
    let p = dir.path().join("huge.tif");
    std::fs::write(&p, handmade_tiff(&gray8_page(1_000_000, 1_000_000, 1, 8, 4_000_000_000), &[0; 64])).unwrap();
    match fails(&p) {
        VolumeError::ClaimsTooMuch { claimed_bytes, .. } => assert_eq!(claimed_bytes, 1_000_000_000_000),
        e => panic!("{e:?}"),
    }
    // The same claim with deflate compression and a 50-byte strip: impossible ratio.
    let p = dir.path().join("huge_deflate.tif");
    std::fs::write(&p, handmade_tiff(&gray8_page(1_000_000, 1_000_000, 8, 122, 50), &[0; 64])).unwrap();
    assert!(matches!(fails(&p), VolumeError::ClaimsTooMuch { .. }));
    // A well-formed tiny handmade page reads, so the two above fail for the right reason.
    let p = dir.path().join("tiny.tif");
    let n_entries = 9u32;
    let data_at = 8 + 2 + 12 * n_entries + 4;
    std::fs::write(&p, handmade_tiff(&gray8_page(4, 2, 1, data_at, 8), &[1, 2, 3, 4, 5, 6, 7, 8])).unwrap();
    let v = read_volume(&p).unwrap();
    assert_eq!(v.as_typed::<u8>().unwrap().data.as_slice().unwrap(), &[1, 2, 3, 4, 5, 6, 7, 8]);
}

#[test]
fn hyperstack_with_channels_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("two_channels.tif");
    {
        use tiff::encoder::{colortype, TiffEncoder};
        let mut enc = TiffEncoder::new(std::fs::File::create(&p).unwrap()).unwrap();
        for _ in 0..2 {
            let mut img = enc.new_image::<colortype::Gray8>(2, 2).unwrap();
            img.encoder()
                .write_tag(tiff::tags::Tag::ImageDescription, "ImageJ=1.54f\nimages=2\nchannels=2\nhyperstack=true\n")
                .unwrap();
            img.write_data(&[0u8; 4]).unwrap();
        }
    }
    assert!(matches!(fails(&p), VolumeError::Unsupported { .. }));
}

#[test]
fn bad_writes_leave_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let mut v = small_u16();
    v.spacing.x_um = f64::NAN;
    assert!(matches!(write_tiff(&v, &dir.path().join("a.tif")), Err(VolumeError::InvalidSpacing { .. })));
    assert!(matches!(write_raw(&v, &dir.path().join("a.raw")), Err(VolumeError::InvalidSpacing { .. })));
    let empty = Volume::new(Array3::<u8>::zeros((0, 3, 3)), Spacing::default());
    assert!(matches!(write_tiff(&empty, &dir.path().join("e.tif")), Err(VolumeError::EmptyVolume { .. })));
    // Folder missing: error naming the destination, nothing created anywhere.
    let e = write_tiff(&small_u16(), &dir.path().join("no/such/dir/x.tif")).unwrap_err();
    assert!(matches!(e, VolumeError::NotFound { .. }) && e.to_string().contains("x.tif"), "{e}");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

#[test]
fn over_4_gib_is_bigtiff_or_a_clear_error_for_classic() {
    let five_gib = 5u128 << 30;
    assert!(tiff_kind_for_bytes(five_gib, 1000));
    assert!(!tiff_kind_for_bytes(512 * 512 * 512 * 2, 512));
    assert!(tiff_kind_for_bytes(CLASSIC_TIFF_LIMIT_BYTES as u128, 1), "limit includes tag overhead");
    let p = Path::new("/nonexistent/x.tif");
    let e = check_tiff_size(p, five_gib, 1000, TiffKindChoice::Classic).unwrap_err();
    assert!(matches!(e, VolumeError::TooLargeForClassicTiff { .. }));
    assert!(e.to_string().contains("4 GiB"), "{e}");
    assert!(check_tiff_size(p, five_gib, 1000, TiffKindChoice::Auto).unwrap(), "auto picks BigTIFF");
    assert!(!check_tiff_size(p, 1000, 10, TiffKindChoice::Auto).unwrap());
}

/// Found by `cargo fuzz run tiff_reader`: a BigTIFF entry claiming 2^48 values made tiff 0.9
/// request a 256 TiB buffer. The IFD chain is now checked against the file length first.
#[test]
fn fuzz_crash_tag_claiming_2pow48_values_is_refused() {
    let bytes = std::fs::read(fixtures().join("fuzz/tag_count_2pow48.tif")).unwrap();
    let e = read_tiff_bytes(&bytes).unwrap_err();
    assert!(matches!(e, VolumeError::CorruptTiff { .. }), "{e:?}");
    assert!(e.to_string().contains("beyond the end"), "{e}");
}

#[test]
fn ifd_chain_that_loops_is_corrupt() {
    // One IFD whose next-IFD pointer points to itself.
    let mut b = handmade_tiff(&gray8_page(2, 2, 1, 8, 4), &[0; 8]);
    let next_at = 8 + 2 + 12 * 9;
    b[next_at..next_at + 4].copy_from_slice(&8u32.to_le_bytes());
    let e = read_tiff_bytes(&b).unwrap_err();
    assert!(matches!(e, VolumeError::CorruptTiff { .. }) && e.to_string().contains("loops"), "{e}");
}

/// ImageJ saves stacks over 4 GiB as a single IFD with `images=N` and N contiguous pages; such a
/// file must give N slices (not silently one), and a count the file cannot hold is refused.
#[test]
fn imagej_single_ifd_stack_reads_all_images() {
    let make = |images: u32, data_pages: u32| {
        // Header, IFD (10 entries), description, then data_pages pages of 4 x 2 u8.
        let desc = format!("ImageJ=1.54f\nimages={images}\nslices={images}\n\0");
        let ifd_len = 2 + 12 * 10 + 4;
        let desc_at = 8 + ifd_len;
        let data_at = desc_at + desc.len() as u32 + (desc.len() as u32 % 2);
        let mut e = gray8_page(4, 2, 1, data_at, 8);
        e.push((270, 2, desc_at));
        e.sort_by_key(|x| x.0);
        let mut b = b"II*\0".to_vec();
        b.extend_from_slice(&8u32.to_le_bytes());
        b.extend_from_slice(&10u16.to_le_bytes());
        for (tag, ty, v) in e {
            b.extend_from_slice(&tag.to_le_bytes());
            b.extend_from_slice(&ty.to_le_bytes());
            let count = if tag == 270 { desc.len() as u32 } else { 1 };
            b.extend_from_slice(&count.to_le_bytes());
            if ty == 3 {
                b.extend_from_slice(&(v as u16).to_le_bytes());
                b.extend_from_slice(&[0, 0]);
            } else {
                b.extend_from_slice(&v.to_le_bytes());
            }
        }
        b.extend_from_slice(&0u32.to_le_bytes());
        b.extend_from_slice(desc.as_bytes());
        if desc.len() % 2 == 1 {
            b.push(0);
        }
        assert_eq!(b.len() as u32, data_at);
        b.extend((0..8 * data_pages).map(|i| i as u8));
        b
    };
    let v = read_tiff_bytes(&make(3, 3)).unwrap();
    assert_eq!(v.shape_zyx(), [3, 2, 4]);
    assert_eq!(v.as_typed::<u8>().unwrap().data[[2, 1, 3]], 23);
    let e = read_tiff_bytes(&make(1_000_000, 3)).unwrap_err();
    assert!(matches!(e, VolumeError::ClaimsTooMuch { .. }), "{e:?}");
}
