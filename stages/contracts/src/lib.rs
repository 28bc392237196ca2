//! `bbm-contracts`: the serde types of every JSON file that crosses a stage boundary,
//! so that writer and reader can never drift. Each module is one file contract
//! (docs/contracts.md documents them in prose, with units).
//!
//! Every report starts with a [`ToolHeader`] (tool name, version, parameters used).

pub mod blocks;
pub mod mesh;
pub mod phantom;
pub mod scene;
pub mod segment;
pub mod summary;

use serde::{Deserialize, Serialize};

/// First fields of every stage report: who wrote it and with which version.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ToolHeader {
    /// Binary name, e.g. "bbm-segment".
    pub tool: String,
    /// Crate version that wrote the file.
    pub version: String,
}
