//! The raw reader with a fuzzed sidecar: the first two bytes (u16 little-endian) give the length
//! of the sidecar JSON, the rest are voxel bytes. Ok or a VolumeError, never a panic or an
//! allocation larger than the data.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if data.len() < 2 {
        return;
    }
    let n = (u16::from_le_bytes([data[0], data[1]]) as usize).min(data.len() - 2);
    let (sidecar, voxels) = data[2..].split_at(n);
    if let Ok(v) = bbm_volume::read_raw_bytes(sidecar, voxels) {
        let [z, y, x] = v.shape_zyx();
        assert_eq!(z * y * x * v.dtype().size_bytes(), voxels.len());
    }
});
