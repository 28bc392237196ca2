//! [`grain_surfaces`](crate::grain_surfaces) on standard-layout labels with the label scan
//! and the grains' work overlapped.
//!
//! The scan of the label volume (one z-slab at a time, [`scan_slab`]) is memory-bound; the
//! grains' work is compute-bound. With a barrier between them, every thread scans, then every
//! thread waits for the slowest, then one thread alone gathers the boxes and runs, and only
//! then do the grains start. Here the threads take tasks from one shared list instead: a
//! grain whose label is missing from a scanned slab after its last one (so, unless it shows
//! up again further on, its box and runs are complete) is queued, and a thread takes the
//! largest queued grain, else the next slab. A label that does show up again after its grain
//! was started (a label in pieces along z) is made again at the end with all its runs, so
//! the result never depends on the schedule: each grain's surface is made from its complete
//! runs, by the same code as [`grain_surface`](crate::grain_surface).
use super::{grow, scan_slab, surface_in_box, GrainResult, GrainSurface, LabelBox, LabelRuns, SlabRuns, SurfaceError};
use super::{SurfaceOptions, Volume};
use rayon::prelude::*;
use std::cmp::Reverse;
use std::collections::{BTreeMap, BinaryHeap};
use std::sync::{Condvar, Mutex, OnceLock};

/// Where a label's grain stands.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Stage {
    /// Its last scanned slab held it (or nothing after it is scanned yet).
    Open,
    /// Queued: a slab after its last one lacks it.
    Queued,
    /// Its surface was started with this box.
    Started(LabelBox),
}

struct Label<'a> {
    b: LabelBox,
    runs: LabelRuns<'a>,
    stage: Stage,
}

struct State<'a> {
    /// The next slab to scan.
    next_slab: usize,
    /// A slab being scanned a second time (see the task loop), or `usize::MAX`.
    rescan: usize,
    /// Slabs scanned, and how many from z = 0 are scanned and gathered into `labels`.
    done: Vec<bool>,
    prefix: usize,
    labels: BTreeMap<u32, Label<'a>>,
    /// The labels of slab `prefix - 1`, sorted.
    last: Vec<u32>,
    /// Queued grains, largest box first.
    ready: BinaryHeap<(usize, Reverse<u32>)>,
    results: Vec<(u32, LabelBox, Result<GrainSurface, SurfaceError>)>,
}

enum Task<'a> {
    /// A slab to scan, and whether it is a second scan.
    Slab(usize, bool),
    Grain(u32, LabelBox, LabelRuns<'a>),
    Done,
}

fn box_voxels(b: &LabelBox) -> usize {
    (0..3).map(|k| b.hi[k] + 1 - b.lo[k]).product()
}

impl<'a> State<'a> {
    fn queue(&mut self, l: u32) {
        let g = self.labels.get_mut(&l).expect("a scanned label");
        if g.stage == Stage::Open {
            g.stage = Stage::Queued;
            self.ready.push((box_voxels(&g.b), Reverse(l)));
        }
    }

    /// Gathers scanned slab `p` (= `prefix`) into the labels' boxes and runs, and queues the
    /// wanted labels it lacks that slab `p - 1` held (all still open ones at the last slab).
    fn gather(&mut self, p: usize, slab: &'a SlabRuns, nz: usize, want: &impl Fn(u32) -> bool) {
        let mut present = Vec::with_capacity(slab.len());
        for (l, b, runs) in slab {
            present.push(*l);
            self.labels
                .entry(*l)
                .and_modify(|g| {
                    grow(&mut g.b, b);
                    g.runs.push((p, &runs[..]));
                })
                .or_insert_with(|| Label { b: *b, runs: vec![(p, &runs[..])], stage: Stage::Open });
        }
        present.sort_unstable();
        let before = std::mem::replace(&mut self.last, present);
        for l in before {
            if self.last.binary_search(&l).is_err() && want(l) {
                self.queue(l);
            }
        }
        if p + 1 == nz {
            let open: Vec<u32> =
                self.labels.iter().filter(|(&l, g)| g.stage == Stage::Open && want(l)).map(|(&l, _)| l).collect();
            for l in open {
                self.queue(l);
            }
        }
        self.prefix = p + 1;
    }
}

/// The surfaces of the grains `wanted` (sorted, no duplicates; all labels when `None`) of
/// the standard-layout labels `flat` (= `labels.data`), in label order.
pub(crate) fn grain_surfaces_overlapped(
    labels: &Volume<u32>,
    flat: &[u32],
    wanted: Option<&[u32]>,
    opts: &SurfaceOptions,
) -> Vec<GrainResult> {
    let shape = labels.shape_zyx();
    let nz = shape[0];
    let want = |l: u32| wanted.is_none_or(|w| w.binary_search(&l).is_ok());
    let slots: Vec<OnceLock<SlabRuns>> = (0..nz).map(|_| OnceLock::new()).collect();
    let state = Mutex::new(State {
        next_slab: 0,
        rescan: usize::MAX,
        done: vec![false; nz],
        prefix: 0,
        labels: BTreeMap::new(),
        last: Vec::new(),
        ready: BinaryHeap::new(),
        results: Vec::new(),
    });
    let wake = Condvar::new();
    let lock = || state.lock().expect("no task panics holding the lock");
    let worker = || loop {
        let task = {
            let mut s = lock();
            loop {
                if let Some((_, Reverse(l))) = s.ready.pop() {
                    let g = s.labels.get_mut(&l).expect("a queued label");
                    g.stage = Stage::Started(g.b);
                    break Task::Grain(l, g.b, g.runs.clone());
                }
                if s.next_slab < nz {
                    s.next_slab += 1;
                    break Task::Slab(s.next_slab - 1, false);
                }
                if s.prefix == nz {
                    break Task::Done;
                }
                // Every slab is handed out and the first one not gathered is still being
                // scanned by another thread, which may be descheduled (on a loaded machine)
                // while all the remaining work waits on it: scan it again here rather than
                // wait (the same runs; whichever scan ends first is kept). One such scan at
                // a time; the other threads wait.
                if s.rescan != s.prefix {
                    s.rescan = s.prefix;
                    break Task::Slab(s.prefix, true);
                }
                // Slabs are being scanned by other threads: their end may queue grains.
                s = wake.wait(s).expect("no task panics holding the lock");
            }
        };
        match task {
            Task::Slab(z, again) => {
                #[cfg(test)]
                test_hooks::slab_scan(z, nz, again);
                let _ = again;
                let runs = scan_slab(flat, shape, z);
                // A slab scanned twice (above) keeps the first scan's runs (the same).
                let _ = slots[z].set(runs);
                let mut s = lock();
                s.done[z] = true;
                let p0 = s.prefix;
                while s.prefix < nz && s.done[s.prefix] {
                    let p = s.prefix;
                    s.gather(p, slots[p].get().expect("a scanned slab"), nz, &want);
                }
                if s.prefix > p0 {
                    drop(s);
                    wake.notify_all();
                }
            }
            Task::Grain(l, b, runs) => {
                // With no grain queued behind this one, its smoothing and contour go in chunks
                // that threads running out of tasks take over (the same bits either way).
                let split = || lock().ready.is_empty();
                let r = surface_in_box(labels, l, &b, Some(&runs), opts, &split);
                lock().results.push((l, b, r));
            }
            // The thread is free for other rayon work now, such as a grain's chunks.
            Task::Done => return,
        }
    };
    rayon::scope(|sc| {
        for _ in 0..rayon::current_num_threads().max(1) {
            sc.spawn(|_| worker());
        }
    });
    let s = state.into_inner().expect("no task panicked");
    let mut done: BTreeMap<u32, Result<GrainSurface, SurfaceError>> = BTreeMap::new();
    let mut again = Vec::new();
    for (l, b, r) in s.results {
        if s.labels[&l].b == b {
            done.insert(l, r);
        } else {
            // More of the label came after its grain was started.
            again.push(l);
        }
    }
    let labels_all = &s.labels;
    let redone: Vec<_> = again
        .par_iter()
        .map(|&l| {
            let g = &labels_all[&l];
            (l, surface_in_box(labels, l, &g.b, Some(&g.runs), opts, &|| again.len() == 1))
        })
        .collect();
    done.extend(redone);
    match wanted {
        None => done.into_iter().collect(),
        Some(w) => {
            w.iter().map(|&l| (l, done.remove(&l).unwrap_or(Err(SurfaceError::LabelAbsent { label: l })))).collect()
        }
    }
}

/// Tests: make one slab's first scan slow (a descheduled thread) and count second scans.
#[cfg(test)]
pub(crate) mod test_hooks {
    use std::sync::atomic::{AtomicUsize, Ordering};
    /// `nz * 1000 + z`: slab z of volumes of nz slabs (a size no other test uses) has its
    /// first scan held until a second scan of some slab has run (at most 20 s).
    pub(crate) static SLOW_SLAB: AtomicUsize = AtomicUsize::new(usize::MAX);
    pub(crate) static RESCANS: AtomicUsize = AtomicUsize::new(0);

    pub(super) fn slab_scan(z: usize, nz: usize, again: bool) {
        if again {
            RESCANS.fetch_add(1, Ordering::SeqCst);
        } else if nz * 1000 + z == SLOW_SLAB.load(Ordering::SeqCst) {
            let before = RESCANS.load(Ordering::SeqCst);
            let t = std::time::Instant::now();
            while RESCANS.load(Ordering::SeqCst) == before && t.elapsed().as_secs() < 20 {
                std::thread::sleep(std::time::Duration::from_millis(2));
            }
        }
    }
}
