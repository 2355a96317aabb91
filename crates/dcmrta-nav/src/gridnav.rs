//! [`GridNav`]: the grid shortest-path oracle, answering from cached distance fields.
//!
//! Every query `(from, to)` is answered from the [`DistanceField`] of `to`; fields are kept in
//! a least-recently-used cache bounded by a memory budget. A 256 × 256 field takes 256 KiB,
//! so the default budget of 256 MiB holds about a thousand targets, more than the pickup and
//! drop cells a simulation touches at once.

use std::num::NonZeroUsize;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};

use dcmrta_layout::{Cell, Layout};
use lru::LruCache;

use crate::connectivity::OpenGrid;
use crate::{Connectivity, DistanceField, DistanceOracle};

/// Default memory budget of the field cache: 256 MiB.
pub const DEFAULT_CACHE_BYTES: usize = 256 << 20;

/// Counters of a [`GridNav`] field cache.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CacheStats {
    /// Lookups answered from the cache.
    pub hits: u64,
    /// Lookups that had to compute a field.
    pub misses: u64,
    /// Fields currently cached.
    pub fields: usize,
    /// Most fields the cache holds.
    pub capacity: usize,
}

type FieldCache = LruCache<Cell, Arc<DistanceField>>;

/// Shortest-path distances on a layout's grid, from per-target distance fields in an LRU
/// cache.
///
/// Every query `(from, to)` is answered from the [`DistanceField`] of `to`. The cache holds
/// `max(1, budget / field size)` fields; the default budget, [`DEFAULT_CACHE_BYTES`] =
/// 256 MiB, is about 1000 fields of a 256 × 256 layout (256 KiB each).
///
/// `GridNav` is `Send + Sync`; one instance can serve many threads. Cache hits take a mutex
/// briefly; misses compute the field *outside* the lock (so other threads keep being served),
/// then insert it. Two threads missing the same target at once both compute it and the first
/// insertion wins; both count as misses.
///
/// Lookups for a target outside the grid or blocked return `None` at once and do not touch
/// the cache or its counters.
pub struct GridNav {
    layout: Arc<Layout>,
    conn: Connectivity,
    /// The layout with a blocked border, prepared once for all field computations.
    grid: OpenGrid,
    cache: Mutex<FieldCache>,
    capacity: usize,
    hits: AtomicU64,
    misses: AtomicU64,
}

// The service shares one oracle between threads; keep that a compile-time guarantee.
const _: () = {
    const fn assert_send_sync<T: Send + Sync>() {}
    assert_send_sync::<GridNav>();
};

impl std::fmt::Debug for GridNav {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GridNav")
            .field("layout", &self.layout.name())
            .field("width", &self.layout.width())
            .field("height", &self.layout.height())
            .field("conn", &self.conn)
            .field("stats", &self.cache_stats())
            .finish()
    }
}

impl GridNav {
    /// A navigator with the default cache budget, [`DEFAULT_CACHE_BYTES`].
    pub fn new(layout: Arc<Layout>, conn: Connectivity) -> Self {
        Self::with_cache_bytes(layout, conn, DEFAULT_CACHE_BYTES)
    }

    /// A navigator whose cache holds `max(1, bytes / field size)` fields, the field size being
    /// [`DistanceField::bytes`] for this layout.
    pub fn with_cache_bytes(layout: Arc<Layout>, conn: Connectivity, bytes: usize) -> Self {
        let field_bytes = DistanceField::bytes_for(layout.width(), layout.height());
        let capacity = NonZeroUsize::new(bytes / field_bytes).unwrap_or(NonZeroUsize::MIN);
        Self {
            grid: OpenGrid::new(&layout),
            layout,
            conn,
            cache: Mutex::new(LruCache::new(capacity)),
            capacity: capacity.get(),
            hits: AtomicU64::new(0),
            misses: AtomicU64::new(0),
        }
    }

    /// The layout this navigator measures.
    pub fn layout(&self) -> &Arc<Layout> {
        &self.layout
    }

    /// The connectivity of the grid graph.
    pub fn connectivity(&self) -> Connectivity {
        self.conn
    }

    /// The distance field of `target`, from the cache or freshly computed (and cached);
    /// `None` if `target` is outside the grid or blocked.
    pub fn field(&self, target: Cell) -> Option<Arc<DistanceField>> {
        self.with_field(target, Arc::clone)
    }

    /// Whether the distance field of `target` is in the cache now (without touching the
    /// cache's recency order or its counters), i.e. whether distances to it cost a lookup
    /// rather than a breadth-first pass.
    pub fn is_cached(&self, target: Cell) -> bool {
        self.lock().contains(&target)
    }

    /// Cache counters; `fields` and `capacity` are exact, `hits`/`misses` are a snapshot
    /// while other threads keep querying.
    pub fn cache_stats(&self) -> CacheStats {
        CacheStats {
            hits: self.hits.load(Ordering::Relaxed),
            misses: self.misses.load(Ordering::Relaxed),
            fields: self.lock().len(),
            capacity: self.capacity,
        }
    }

    /// Runs `read` on the field of `target`. On a hit, `read` runs under the cache lock,
    /// which spares the hot single-distance query an `Arc` clone; keep `read` short.
    fn with_field<R>(
        &self,
        target: Cell,
        read: impl FnOnce(&Arc<DistanceField>) -> R,
    ) -> Option<R> {
        if !self.layout.is_passable(target) {
            return None;
        }
        if let Some(field) = self.lock().get(&target) {
            self.hits.fetch_add(1, Ordering::Relaxed);
            return Some(read(field));
        }
        self.misses.fetch_add(1, Ordering::Relaxed);
        // Outside the lock: a 256 × 256 field takes around a millisecond, too long to make
        // every other thread wait for.
        let computed = Arc::new(DistanceField::compute_on(&self.grid, target, self.conn)?);
        let mut cache = self.lock();
        // If another thread inserted the same target meanwhile, keep (and return) its copy so
        // that all callers share one allocation.
        Some(read(cache.get_or_insert(target, || computed)))
    }

    fn lock(&self) -> MutexGuard<'_, FieldCache> {
        // The cache is consistent after every operation (none can panic halfway through an
        // update that matters), so a poisoned lock is safe to keep using.
        self.cache.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

impl DistanceOracle for GridNav {
    fn distance(&self, from: Cell, to: Cell) -> Option<f64> {
        self.with_field(to, |field| field.get(from)).flatten()
    }

    fn distances_to(&self, to: Cell, froms: &[Cell], out: &mut Vec<Option<f64>>) {
        out.clear();
        // One cache lookup for all sources; read outside the lock.
        match self.field(to) {
            Some(field) => out.extend(froms.iter().map(|&f| field.get(f))),
            None => out.resize(froms.len(), None),
        }
    }

    /// One field for all starts, read in time order: a start is skipped when its time plus
    /// a lower bound of its distance (Manhattan on the 4-connected grid, octile on the
    /// 8-connected one, shrunk by 1e-6 for the field's `f32` rounding) cannot beat the best
    /// arrival so far, and the scan ends when the time alone cannot. Skipped starts arrive no
    /// earlier than the best, so the minimum is the same number.
    fn earliest_arrival(&self, to: Cell, starts: &[(f64, Cell)]) -> Option<f64> {
        debug_assert!(starts.is_sorted_by(|a, b| a.0 <= b.0), "starts are not sorted by time");
        let field = self.field(to)?;
        let mut best = f64::INFINITY;
        for &(t, from) in starts {
            if t >= best {
                break;
            }
            if t + self.conn.lower_bound(from, to) >= best {
                continue;
            }
            if let Some(d) = field.get(from) {
                best = best.min(t + d);
            }
        }
        best.is_finite().then_some(best)
    }

    fn path(&self, from: Cell, to: Cell) -> Option<Vec<Cell>> {
        self.field(to)?.path_from(from)
    }

    fn metric_name(&self) -> &'static str {
        self.conn.metric_name()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::astar;
    use crate::testutil::{assert_valid_path, grid};
    use dcmrta_layout::CellKind;
    use proptest::prelude::*;

    const CONNS: [Connectivity; 2] = [Connectivity::Four, Connectivity::Eight];

    fn nav(rows: &[&str], conn: Connectivity) -> GridNav {
        GridNav::new(Arc::new(grid(rows)), conn)
    }

    #[test]
    fn oracle_answers_and_metric_names() {
        let rows = &[".....", ".###.", "....#"];
        for (conn, name) in [(Connectivity::Four, "astar"), (Connectivity::Eight, "astar8")] {
            let nav = nav(rows, conn);
            assert_eq!(nav.metric_name(), name);
            assert_eq!(nav.connectivity(), conn);
            assert_eq!(nav.layout().width(), 5);
            let (a, b) = (Cell::new(0, 2), Cell::new(3, 2));
            assert_eq!(nav.distance(a, b), Some(3.0));
            assert_eq!(nav.distance(a, a), Some(0.0));
            assert_eq!(nav.path(a, a), Some(vec![a]));
            // Blocked or outside on either end.
            for bad in [Cell::new(4, 2), Cell::new(2, 1), Cell::new(5, 0), Cell::new(0, 3)] {
                assert_eq!(nav.distance(a, bad), None);
                assert_eq!(nav.distance(bad, a), None);
                assert_eq!(nav.path(a, bad), None);
                assert_eq!(nav.path(bad, a), None);
            }
            let path = nav.path(a, Cell::new(4, 0)).unwrap();
            let d = nav.distance(a, Cell::new(4, 0)).unwrap();
            assert_valid_path(nav.layout(), conn, &path, a, Cell::new(4, 0), d);
        }
    }

    #[test]
    fn is_cached_reports_the_cache_without_filling_it() {
        let nav = nav(&["..#..", "..#..", "....."], Connectivity::Four);
        let to = Cell::new(4, 0);
        assert!(!nav.is_cached(to));
        assert_eq!(nav.cache_stats().fields, 0);
        assert_eq!(nav.distance(Cell::new(0, 0), to), Some(8.0));
        assert!(nav.is_cached(to));
        assert!(!nav.is_cached(Cell::new(2, 0)), "a blocked cell has no field");
    }

    #[test]
    fn distances_to_matches_distance() {
        let nav = nav(&["..#..", "..#..", "....."], Connectivity::Four);
        let to = Cell::new(4, 0);
        let froms: Vec<Cell> = (0..6).flat_map(|x| (0..4).map(move |y| Cell::new(x, y))).collect();
        let mut out = vec![Some(99.0)];
        nav.distances_to(to, &froms, &mut out);
        let expected: Vec<_> = froms.iter().map(|&f| nav.distance(f, to)).collect();
        assert_eq!(out, expected);
        assert_eq!(out[0], Some(8.0)); // (0, 0): down 2, across 4, up 2
        // A blocked target: all `None`, still one entry per source.
        nav.distances_to(Cell::new(2, 0), &froms, &mut out);
        assert_eq!(out, vec![None; froms.len()]);
    }

    #[test]
    fn cache_counts_hits_and_misses() {
        let nav = nav(&["....", "....", "...."], Connectivity::Four);
        let (t1, t2) = (Cell::new(0, 0), Cell::new(3, 2));
        assert_eq!(nav.cache_stats(), CacheStats { capacity: nav.capacity, ..Default::default() });
        let mut out = Vec::new();
        nav.distance(Cell::new(1, 1), t1); // miss
        nav.distance(Cell::new(2, 1), t1); // hit
        nav.distances_to(t1, &[Cell::new(1, 1), Cell::new(3, 2)], &mut out); // hit
        nav.path(Cell::new(3, 2), t1); // hit
        nav.field(t2); // miss
        nav.distance(t1, Cell::new(9, 9)); // outside: not counted
        let stats = nav.cache_stats();
        assert_eq!((stats.hits, stats.misses, stats.fields), (3, 2, 2));
        assert!(Arc::ptr_eq(&nav.field(t1).unwrap(), &nav.field(t1).unwrap()));
    }

    #[test]
    fn default_and_minimum_capacity() {
        let layout = Arc::new(grid(&["....", "...."]));
        let field_bytes =
            DistanceField::compute(&layout, Cell::new(0, 0), Connectivity::Four).unwrap().bytes();
        let default = GridNav::new(Arc::clone(&layout), Connectivity::Four);
        assert_eq!(default.cache_stats().capacity, DEFAULT_CACHE_BYTES / field_bytes);
        for (bytes, capacity) in [(0, 1), (field_bytes - 1, 1), (3 * field_bytes + 1, 3)] {
            let nav = GridNav::with_cache_bytes(Arc::clone(&layout), Connectivity::Eight, bytes);
            assert_eq!(nav.cache_stats().capacity, capacity);
        }
    }

    #[test]
    fn lru_bound_and_results_after_eviction() {
        let rows = &["......", ".##.#.", "......", "#.##..", "......"];
        let layout = Arc::new(grid(rows));
        for conn in CONNS {
            let field_bytes = DistanceField::bytes_for(layout.width(), layout.height());
            let nav = GridNav::with_cache_bytes(Arc::clone(&layout), conn, 2 * field_bytes);
            let targets = [Cell::new(0, 0), Cell::new(5, 4), Cell::new(3, 1), Cell::new(1, 3)];
            let cells: Vec<Cell> =
                (0..6).flat_map(|x| (0..5).map(move |y| Cell::new(x, y))).collect();
            let answers = |nav: &GridNav, t: Cell| -> Vec<_> {
                cells.iter().map(|&c| (nav.distance(c, t), nav.path(c, t))).collect()
            };
            let first: Vec<_> = targets.iter().map(|&t| answers(&nav, t)).collect();
            assert_eq!(nav.cache_stats().fields, 2);
            // Every target was computed once: the first query of each missed.
            assert_eq!(nav.cache_stats().misses, 4);
            // t0 was evicted by t2 and t3; asking again recomputes it identically.
            let again = answers(&nav, targets[0]);
            assert_eq!(nav.cache_stats().misses, 5);
            assert_eq!(again, first[0]);
            assert_eq!(nav.cache_stats().fields, 2);
            // The most recently used (t3, then t0) stay; t2 was evicted.
            nav.field(targets[3]);
            assert_eq!(nav.cache_stats().misses, 5);
            nav.field(targets[2]);
            assert_eq!(nav.cache_stats().misses, 6);
            for (t, expected) in targets.iter().zip(&first) {
                assert_eq!(&answers(&nav, *t), expected);
            }
            let fresh = DistanceField::compute(&layout, targets[1], conn).unwrap();
            assert_eq!(*nav.field(targets[1]).unwrap(), fresh);
        }
    }

    #[test]
    fn shared_between_threads() {
        let rows = &["........", ".##..##.", "........", ".##..##.", "........"];
        let nav = nav(rows, Connectivity::Eight);
        let reference: Vec<_> = (0..8)
            .map(|x| astar(nav.layout(), Cell::new(x, 0), Cell::new(7, 4), Connectivity::Eight))
            .collect();
        std::thread::scope(|s| {
            for _ in 0..2 {
                s.spawn(|| {
                    for (x, r) in (0..8).zip(&reference) {
                        let d = nav.distance(Cell::new(x, 0), Cell::new(7, 4));
                        assert!((d.unwrap() - r.as_ref().unwrap().0).abs() < 1e-4);
                    }
                });
            }
        });
        let stats = nav.cache_stats();
        assert_eq!(stats.fields, 1);
        assert_eq!(stats.hits + stats.misses, 16);
    }

    /// A random layout (at least one passable cell, as `Layout` demands) and endpoints that
    /// may be blocked or lie just outside the grid.
    fn random_case() -> impl Strategy<Value = (Layout, Vec<(Cell, Cell)>)> {
        (1u32..=24, 1u32..=24, 0.0f64..0.45)
            .prop_flat_map(|(w, h, density)| {
                let cells = prop::collection::vec(prop::bool::weighted(density), (w * h) as usize);
                let cell = (0..w + 1, 0..h + 1).prop_map(|(x, y)| Cell::new(x, y));
                let pairs = prop::collection::vec((cell.clone(), cell), 1..6);
                (Just(w), Just(h), cells, pairs)
            })
            .prop_map(|(w, h, blocked, pairs)| {
                let mut kinds: Vec<CellKind> = blocked
                    .iter()
                    .map(|&b| if b { CellKind::Blocked } else { CellKind::Free })
                    .collect();
                if !kinds.contains(&CellKind::Free) {
                    kinds[0] = CellKind::Free;
                }
                (Layout::new("random", w, h, kinds).unwrap(), pairs)
            })
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

        #[test]
        fn gridnav_agrees_with_astar((layout, pairs) in random_case()) {
            let layout = Arc::new(layout);
            for conn in CONNS {
                let nav = GridNav::new(Arc::clone(&layout), conn);
                for &(from, to) in &pairs {
                    let reference = astar(&layout, from, to, conn);
                    let got = nav.distance(from, to);
                    prop_assert_eq!(got.is_some(), reference.is_some(), "{:?} {}→{}", conn, from, to);
                    let (Some(d), Some((expected, _))) = (got, &reference) else { continue };
                    match conn {
                        Connectivity::Four => prop_assert_eq!(d, *expected),
                        Connectivity::Eight => prop_assert!((d - expected).abs() < 1e-4, "{} vs {}", d, expected),
                    }
                    let path = nav.path(from, to).expect("reachable target has a path");
                    assert_valid_path(&layout, conn, &path, from, to, *expected);
                    // The graph is undirected: the field of `from` gives the same distance.
                    let back = nav.distance(to, from).unwrap();
                    prop_assert!((back - d).abs() < 1e-4);
                }
            }
        }

        /// The pruned earliest arrival is the plain minimum over every start, to the bit, and
        /// the lower bound it prunes with never exceeds a distance.
        #[test]
        fn earliest_arrival_is_the_plain_minimum(
            (layout, pairs) in random_case(),
            times in proptest::collection::vec(0u32..40, 1..12),
        ) {
            let layout = Arc::new(layout);
            for conn in CONNS {
                let nav = GridNav::new(Arc::clone(&layout), conn);
                let to = pairs[0].1;
                let mut starts: Vec<(f64, Cell)> = pairs
                    .iter()
                    .zip(times.iter().cycle())
                    .map(|(&(from, _), &t)| (f64::from(t) * 0.75, from))
                    .collect();
                starts.sort_by(|a, b| a.0.total_cmp(&b.0));
                let plain = starts
                    .iter()
                    .filter_map(|&(t, from)| nav.distance(from, to).map(|d| t + d))
                    .fold(None, |best: Option<f64>, a| Some(best.map_or(a, |b| b.min(a))));
                prop_assert_eq!(nav.earliest_arrival(to, &starts), plain);
                for &(from, to) in &pairs {
                    if let Some(d) = nav.distance(from, to) {
                        prop_assert!(conn.lower_bound(from, to) <= d, "{:?} {}→{}", conn, from, to);
                    }
                }
            }
        }
    }
}
