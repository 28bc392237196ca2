//! A header claiming 10^12 voxels must be refused without trying to allocate them: this test
//! binary counts the largest single allocation while reading such files.
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Tracking;
static LARGEST: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Tracking {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        LARGEST.fetch_max(l.size(), Ordering::Relaxed);
        System.alloc(l)
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        System.dealloc(p, l)
    }
    unsafe fn alloc_zeroed(&self, l: Layout) -> *mut u8 {
        LARGEST.fetch_max(l.size(), Ordering::Relaxed);
        System.alloc_zeroed(l)
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        LARGEST.fetch_max(n, Ordering::Relaxed);
        System.realloc(p, l, n)
    }
}

#[global_allocator]
static A: Tracking = Tracking;

fn tiff_claiming(w: u32, h: u32, pages: usize) -> Vec<u8> {
    // Little-endian classic TIFF, `pages` IFDs of an uncompressed 8-bit w x h page, strip at 8.
    let entries: [(u16, u16, u32); 9] = [
        (256, 4, w),
        (257, 4, h),
        (258, 3, 8),
        (259, 3, 1),
        (262, 3, 1),
        (273, 4, 8),
        (277, 3, 1),
        (278, 4, h),
        (279, 4, 100),
    ];
    let ifd_len = 2 + 12 * entries.len() + 4;
    let mut b = b"II*\0".to_vec();
    b.extend_from_slice(&8u32.to_le_bytes());
    for p in 0..pages {
        b.extend_from_slice(&(entries.len() as u16).to_le_bytes());
        for (tag, ty, v) in entries {
            b.extend_from_slice(&tag.to_le_bytes());
            b.extend_from_slice(&ty.to_le_bytes());
            b.extend_from_slice(&1u32.to_le_bytes());
            b.extend_from_slice(&v.to_le_bytes());
        }
        let next = if p + 1 < pages { (8 + (p + 1) * ifd_len) as u32 } else { 0 };
        b.extend_from_slice(&next.to_le_bytes());
    }
    b.extend_from_slice(&[0u8; 128]);
    b
}

#[test]
fn terapixel_claims_allocate_nothing_big() {
    let before = LARGEST.load(Ordering::Relaxed);
    // One 10^12-voxel page; and 200 pages of 10^4 x 10^4 (2 * 10^10 voxels) each "fitting" 100 bytes.
    for bytes in [tiff_claiming(1_000_000, 1_000_000, 1), tiff_claiming(10_000, 10_000, 200)] {
        let e = bbm_volume::read_tiff_bytes(&bytes).expect_err("must be refused");
        assert!(
            matches!(e, bbm_volume::VolumeError::ClaimsTooMuch { .. } | bbm_volume::VolumeError::CorruptTiff { .. }),
            "{e:?}"
        );
    }
    let sidecar = br#"{"shape_zyx":[10000,10000,10000],"dtype":"f32","spacing":{"x_um":1,"y_um":1,"z_um":1}}"#;
    assert!(matches!(
        bbm_volume::read_raw_bytes(sidecar, &[0u8; 64]),
        Err(bbm_volume::VolumeError::RawSizeMismatch { .. })
    ));
    let largest = LARGEST.load(Ordering::Relaxed).max(before);
    assert!(largest < 64 << 20, "largest allocation {largest} bytes");
}
