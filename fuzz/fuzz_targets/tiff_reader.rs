//! Any byte string given to the TIFF reader returns Ok or a VolumeError: no panic, and (with
//! `-rss_limit_mb`) no unbounded allocation from a lying header.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(v) = bbm_volume::read_tiff_bytes(data) {
        // A successful read must describe a volume no larger than the input can encode
        // (uncompressed) or a bounded expansion of it (compressed).
        let [z, y, x] = v.shape_zyx();
        assert!(z * y * x * v.dtype().size_bytes() <= data.len().max(1) * 1100 * 2);
    }
});
