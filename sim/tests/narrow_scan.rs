//! The contact loop's scan of far candidates (`contact::scan_near`): the AVX2 build gives the
//! portable reference's list, index for index, on boxes that overlap, touch exactly (equal
//! coordinates: the ≤ borderline) or miss along one axis only, with live flags mixed in.

use bbm_sim::contact::{scan_near_scalar, Aabb};
use nalgebra::Point3;
use proptest::prelude::*;

/// A box from integer corners on a coarse grid, so that equal coordinates (touching faces) are common.
fn grid_box(c: [u8; 6]) -> Aabb {
    let (lo, hi) = (c[..3].iter().map(|&x| (x % 8) as f64 * 0.25), c[3..].iter().map(|&x| (x % 4) as f64 * 0.25));
    let lo: Vec<f64> = lo.collect();
    let ext: Vec<f64> = hi.collect();
    Aabb { min: Point3::new(lo[0], lo[1], lo[2]), max: Point3::new(lo[0] + ext[0], lo[1] + ext[1], lo[2] + ext[2]) }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn near_scan_avx2_matches_scalar(
        corners in proptest::collection::vec(proptest::array::uniform6(0u8..255), 2..40),
        pairs in proptest::collection::vec((0usize..1000, 0usize..1000, proptest::bool::weighted(0.2)), 0..300),
    ) {
        let boxes: Vec<Aabb> = corners.into_iter().map(grid_box).collect();
        let n = boxes.len();
        let keys: Vec<(u32, u32)> = pairs.iter().map(|&(a, b, _)| ((a % n) as u32, (b % n) as u32)).collect();
        let sparse: Vec<bool> = pairs.iter().map(|p| p.2).collect();
        // and with runs of eight and more live contacts (the AVX2 build lists a run of eight at once)
        let runs: Vec<bool> = sparse.iter().enumerate().map(|(j, &l)| l || (j / 8) % 3 != 1).collect();
        for live in [sparse, runs] {
        let mut want = vec![0u16; keys.len()];
        let nw = scan_near_scalar(&live, &keys, &boxes, &mut want);
        // the reference is the plain test
        let brute: Vec<u16> = (0..keys.len())
            .filter(|&j| live[j] || boxes[keys[j].0 as usize].overlaps(&boxes[keys[j].1 as usize]))
            .map(|j| j as u16)
            .collect();
        prop_assert_eq!(&want[..nw], &brute[..]);
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            let mut got = vec![0u16; keys.len()];
            // SAFETY: the CPU has AVX2 (checked above).
            let ng = unsafe { bbm_sim::contact::scan_near_avx2(&live, &keys, &boxes, &mut got) };
            prop_assert_eq!(&got[..ng], &want[..nw]);
        }
        let mut via = vec![0u16; keys.len()];
        let nv = bbm_sim::contact::scan_near(&live, &keys, &boxes, &mut via);
        prop_assert_eq!(&via[..nv], &want[..nw]);
        }
    }
}
