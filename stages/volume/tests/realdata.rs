//! The real sand CT (shared/realdata/sand-pymicro, by path, never copied): the ImageJ TIFF and the
//! headerless raw give identical voxels.
use bbm_volume::*;
use std::path::PathBuf;

#[test]
fn sand_ct_tiff_and_raw_agree() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/realdata/sand-pymicro");
    if !dir.is_dir() {
        println!("skipped: {} not present (real data lives outside the repository)", dir.display());
        return;
    }
    let tif = read_volume(&dir.join("sand_200x200x100_uint8.tif")).expect("read sand tif");
    let raw = read_raw_with(
        &dir.join("sand_200x200x100_uint8.raw"),
        [100, 200, 200],
        Dtype::U8,
        ByteOrder::Little,
        Spacing::default(),
    )
    .expect("read sand raw");
    assert_eq!(tif.shape_zyx(), [100, 200, 200]);
    assert_eq!(tif.dtype(), Dtype::U8);
    let (a, b) = (tif.as_typed::<u8>().unwrap(), raw.as_typed::<u8>().unwrap());
    assert!(a.data == b.data, "TIFF and raw voxels differ");
    // Not a constant image: real grains and air.
    let (lo, hi) = a.data.iter().fold((255u8, 0u8), |(lo, hi), &v| (lo.min(v), hi.max(v)));
    assert!(hi > lo + 50, "range {lo}..{hi}");
    // No physical voxel size recorded: one voxel = one length unit.
    assert_eq!(tif.spacing(), Spacing::default());
}
