//! The incremental fragment update (`contact::split_pieces` + `contact::renumber_by_first`,
//! what `Model::update_fragments` runs after breaks) against the full union-find
//! (`fracture::fragments`) on random bond graphs with random breaks: the same labels.

use bbm_sim::contact::{renumber_by_first, split_pieces};
use bbm_sim::fracture::fragments;
use proptest::prelude::*;

/// Body → contact adjacency as the model keeps it: entries `contact << 1 | side`, contact order.
fn csr(n: usize, keys: &[(u32, u32)]) -> (Vec<u32>, Vec<u32>) {
    let mut start = vec![0u32; n + 1];
    for &(a, b) in keys {
        start[a as usize + 1] += 1;
        start[b as usize + 1] += 1;
    }
    for i in 0..n {
        start[i + 1] += start[i];
    }
    let mut fill = start.clone();
    let mut adj = vec![0u32; 2 * keys.len()];
    for (c, &(a, b)) in keys.iter().enumerate() {
        adj[fill[a as usize] as usize] = (c as u32) << 1;
        fill[a as usize] += 1;
        adj[fill[b as usize] as usize] = ((c as u32) << 1) | 1;
        fill[b as usize] += 1;
    }
    (start, adj)
}

/// Labels after breaking `broken` (contact indices) of the intact `keys`, incrementally.
fn incremental(n: usize, keys: &[(u32, u32)], intact: &[bool], broken: &[usize]) -> (Vec<u32>, Vec<Vec<u32>>) {
    let bonds = keys.iter().zip(intact).filter(|(_, &i)| i).map(|(&k, _)| k);
    let mut label = fragments(n, bonds);
    let mut now = intact.to_vec();
    for &c in broken {
        now[c] = false;
    }
    let ends: Vec<(u32, u32)> = broken.iter().map(|&c| keys[c]).collect();
    let (start, adj) = csr(n, keys);
    let pieces = split_pieces(&start, &adj, keys, &now, &label, &ends);
    let mut next = label.iter().copied().max().unwrap_or(0);
    for p in &pieces {
        next += 1;
        for &x in p {
            label[x as usize] = next;
        }
    }
    renumber_by_first(&mut label);
    (label, pieces)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]
    #[test]
    fn split_pieces_match_fragments(
        n in 2usize..40,
        edges in proptest::collection::vec((0u32..40, 0u32..40, proptest::bool::weighted(0.8)), 1..90),
        picks in proptest::collection::vec(0usize..1000, 1..8),
    ) {
        let mut keys: Vec<(u32, u32)> = edges
            .iter()
            .map(|&(a, b, _)| (a % n as u32, b % n as u32))
            .filter(|&(a, b)| a != b)
            .map(|(a, b)| (a.min(b), a.max(b)))
            .collect();
        keys.sort_unstable();
        keys.dedup();
        prop_assume!(!keys.is_empty());
        let intact: Vec<bool> = (0..keys.len()).map(|c| edges[c % edges.len()].2).collect();
        let bonded: Vec<usize> = (0..keys.len()).filter(|&c| intact[c]).collect();
        prop_assume!(!bonded.is_empty());
        let mut broken: Vec<usize> = picks.iter().map(|&p| bonded[p % bonded.len()]).collect();
        broken.sort_unstable();
        broken.dedup();
        let (got, pieces) = incremental(n, &keys, &intact, &broken);
        let mut now = intact.clone();
        for &c in &broken {
            now[c] = false;
        }
        let want = fragments(n, keys.iter().zip(&now).filter(|(_, &i)| i).map(|(&k, _)| k));
        prop_assert_eq!(&got, &want);
        // no split, no piece; a split lists at least one piece
        let before = fragments(n, keys.iter().zip(&intact).filter(|(_, &i)| i).map(|(&k, _)| k));
        prop_assert_eq!(pieces.is_empty(), before == want);
    }
}

/// A chain 0–1–…–9 with the bonds 2–3 and 6–7 broken at once: three fragments; the searches
/// from the four ends must not leave 0–2 and 7–9 with one label (the middle piece 3–6 is
/// reached from both breaks).
#[test]
fn chain_cut_twice_gives_three_fragments() {
    let keys: Vec<(u32, u32)> = (0..9).map(|i| (i, i + 1)).collect();
    let intact = vec![true; keys.len()];
    let (got, pieces) = incremental(10, &keys, &intact, &[2, 6]);
    assert_eq!(got, vec![0, 0, 0, 1, 1, 1, 1, 2, 2, 2]);
    assert!(!pieces.is_empty());
}
