//! Benchmarks of the grid oracle on a 256 × 256 warehouse: cached distance queries, a batch of
//! 1000 distances to one target, and computing one distance field (4- and 8-connected).

use std::hint::black_box;
use std::sync::Arc;

use criterion::{Criterion, criterion_group, criterion_main};
use dcmrta_layout::{Cell, CellKind, Layout};
use dcmrta_nav::{Connectivity, DistanceField, DistanceOracle, GridNav, astar};

/// A 64 × 64 warehouse (shelf blocks 2 deep × 10 long, 2-wide aisles, a 2-cell margin)
/// expanded ×4 to 256 × 256, the way the DC-MRTA authors scaled their layouts.
fn warehouse() -> Layout {
    let side = 64u32;
    let mut cells = vec![CellKind::Free; (side * side) as usize];
    for y in 0..side {
        for x in 0..side {
            let in_x = (2..62).contains(&x) && (x - 2) % 12 < 10;
            let in_y = (2..60).contains(&y) && (y - 2) % 4 < 2;
            if in_x && in_y {
                cells[(y * side + x) as usize] = CellKind::Blocked;
            }
        }
    }
    Layout::new("bench64", side, side, cells).unwrap().expand(4, "bench256").unwrap()
}

/// `n` passable cells spread over the layout by a fixed linear congruential sequence (no RNG
/// dependency, same cells every run).
fn passable_cells(layout: &Layout, n: usize) -> Vec<Cell> {
    let mut state: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        state =
            state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        let i = (state >> 33) as usize % layout.len();
        let cell = layout.cell(i);
        if layout.is_passable(cell) {
            out.push(cell);
        }
    }
    out
}

fn benches(c: &mut Criterion) {
    let layout = Arc::new(warehouse());
    let target = Cell::new(1, 1);
    let sources = passable_cells(&layout, 1000);

    for conn in [Connectivity::Four, Connectivity::Eight] {
        let nav = GridNav::new(Arc::clone(&layout), conn);
        nav.field(target).unwrap(); // warm the cache: (a) and (b) measure hits only
        let name = nav.metric_name();

        let mut k = 0;
        c.bench_function(&format!("{name}/distance_cached"), |b| {
            b.iter(|| {
                k = (k + 1) % sources.len();
                nav.distance(black_box(sources[k]), black_box(target))
            })
        });

        let mut out = Vec::with_capacity(sources.len());
        c.bench_function(&format!("{name}/distances_to_1000"), |b| {
            b.iter(|| {
                nav.distances_to(black_box(target), black_box(&sources), &mut out);
                out.len()
            })
        });

        c.bench_function(&format!("{name}/field_256x256"), |b| {
            b.iter(|| DistanceField::compute(&layout, black_box(target), conn))
        });

        // For scale: one A* across the warehouse, corner to corner.
        let far = Cell::new(254, 254);
        c.bench_function(&format!("{name}/astar_corner_to_corner"), |b| {
            b.iter(|| astar(&layout, black_box(target), black_box(far), conn))
        });
    }
}

criterion_group!(nav, benches);
criterion_main!(nav);
