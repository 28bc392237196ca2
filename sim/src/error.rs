//! The one error type of `bbm-sim`: every variant says what is wrong and how to fix it.

use thiserror::Error;

/// Everything that can go wrong while loading a scene or running it.
#[derive(Debug, Error)]
pub enum SimError {
    #[error("cannot read {path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("{path} is not valid JSON for {what}: {source} (see docs/contracts.d/sim.md)")]
    Json { path: String, what: &'static str, source: serde_json::Error },
    #[error("blocks file: unknown length_unit '{0}' (use \"m\", \"mm\" or \"um\")")]
    LengthUnit(String),
    #[error("block {block}: {reason}")]
    BadBlock { block: u32, reason: String },
    #[error("scene: {key} = {value} is invalid: {reason}")]
    BadParameter { key: String, value: String, reason: String },
    #[error(
        "blocks {a} (grain {grain_a}) and {b} (grain {grain_b}) overlap by {depth_m:.3e} m at the start, more than the \
         tolerance {tolerance_m:.3e} m: separate the grains in the blocks file or raise initial_overlap_tolerance_m"
    )]
    InitialOverlap { a: u32, b: u32, grain_a: u32, grain_b: u32, depth_m: f64, tolerance_m: f64 },
    #[error(
        "wall '{wall}' starts inside block {block} (penetration {depth_m:.3e} m > tolerance {tolerance_m:.3e} m): \
         move the wall outside the blocks"
    )]
    WallInsideBlock { wall: String, block: u32, depth_m: f64, tolerance_m: f64 },
    #[error(
        "unstable run at step {step} (t = {time_s:.3e} s): {reason}; dt = {dt_s:.3e} s is {dt_factor} x the \
         critical estimate: lower --dt-factor (e.g. to 0.5), raise the density scaling, or lower the stiffnesses"
    )]
    Unstable { step: u64, time_s: f64, dt_s: f64, dt_factor: f64, reason: String },
    #[error("cannot write output {path}: {reason}")]
    Output { path: String, reason: String },
}

impl SimError {
    #[allow(dead_code)]
    pub(crate) fn param(key: &str, value: impl std::fmt::Display, reason: &str) -> Self {
        SimError::BadParameter { key: key.to_string(), value: value.to_string(), reason: reason.to_string() }
    }
}
