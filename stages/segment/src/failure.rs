//! Where the method fails: two equal spheres joined by a neck of radius ρ·r, scanned at a
//! given SNR, segmented with given parameters, classified as correct / merged / split.

use crate::accuracy::compare_labels;
use crate::pipeline::{segment, SegmentParams, Silent};
use crate::synth;
use crate::Dims;
use bbm_volume::{Origin, Spacing};

/// Outcome of one two-grain run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Outcome {
    /// Two grains, each matched to its truth with Dice ≥ 0.9.
    Correct,
    /// One grain (or a found grain holding both truths).
    Merged,
    /// More than two grains.
    Split,
    /// Two grains but badly placed (a matched Dice < 0.9), or the run failed.
    Wrong,
}

impl Outcome {
    pub fn name(self) -> &'static str {
        match self {
            Outcome::Correct => "correct",
            Outcome::Merged => "merged",
            Outcome::Split => "split",
            Outcome::Wrong => "wrong",
        }
    }
    pub const ALL: [Outcome; 4] = [Outcome::Correct, Outcome::Merged, Outcome::Split, Outcome::Wrong];
}

/// Segment a two-grain scene (radius `r` voxels, neck ratio, SNR, noise seed) and classify it.
pub fn classify_two_grains(r: f64, neck_ratio: f64, snr: f64, seed: u64, params: &SegmentParams) -> Outcome {
    let scene = synth::two_grains(r, neck_ratio, snr, seed);
    let s = synth::render(&scene);
    let Ok(out) = segment(s.grey.view(), Spacing::isotropic(1.0), Origin::default(), params, &mut Silent) else {
        return Outcome::Wrong;
    };
    let d = Dims::of(&s.truth.view());
    let Ok(acc) = compare_labels(s.truth.as_slice().expect("layout"), out.labels.as_slice().expect("layout"), d) else {
        return Outcome::Wrong;
    };
    match out.n_grains {
        0 | 1 => Outcome::Merged,
        2 if acc.under_segmented > 0 => Outcome::Merged,
        2 if acc.matched == 2 && acc.min_dice >= 0.9 => Outcome::Correct,
        2 => Outcome::Wrong,
        _ => Outcome::Split,
    }
}
