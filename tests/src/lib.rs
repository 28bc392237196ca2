//! Cross-stage tests live in `tests/` of this crate; there is no library code.
