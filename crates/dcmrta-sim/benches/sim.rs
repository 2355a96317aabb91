//! Whole-run benchmarks at the paper's scalability setting (Table IV): 1000 robots, 5000
//! tasks, MPDM and RBTS, A* on a 256×256 layout (C expanded ×4, as the paper's text says) and
//! direct navigation on an obstacle-free 300×300 grid.
//!
//! Each iteration builds a fresh `GridNav`, so the time includes computing every distance
//! field the run needs (a cold cache), as a user's first run would.
//!
//! Run: `cargo bench -p dcmrta-sim --bench sim`.

use std::hint::black_box;
use std::sync::Arc;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use dcmrta_alloc::{Mpdm, Policy, Rbts};
use dcmrta_layout::builtin;
use dcmrta_nav::{Connectivity, Direct, GridNav};
use dcmrta_sim::{SimConfig, TaskMode, generate_tasks, simulate};

fn table_iv(c: &mut Criterion) {
    let mut group = c.benchmark_group("table_iv_1000_robots_5000_tasks");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(20))
        .warm_up_time(Duration::from_secs(2));
    let config = SimConfig { robots: 1000, queue: 10, seed: 1, noise: false, starts: None };

    let c256 = Arc::new(builtin("C-256").expect("built-in layout"));
    let tasks = generate_tasks(&c256, TaskMode::Gaussian, 5000, 1).expect("tasks");
    let policies: [(&str, &dyn Policy); 2] = [("mpdm", &Mpdm), ("rbts", &Rbts)];
    for (name, policy) in policies {
        group.bench_function(format!("astar_C-256_{name}"), |b| {
            b.iter(|| {
                let nav = GridNav::new(Arc::clone(&c256), Connectivity::Four);
                black_box(simulate(&c256, &nav, policy, &tasks, &config, None).expect("run"))
            })
        });
    }

    let open = builtin("direct:300x300").expect("built-in layout");
    let tasks = generate_tasks(&open, TaskMode::Gaussian, 5000, 1).expect("tasks");
    for (name, policy) in policies {
        group.bench_function(format!("direct_300x300_{name}"), |b| {
            b.iter(|| {
                black_box(simulate(&open, &Direct, policy, &tasks, &config, None).expect("run"))
            })
        });
    }
    group.finish();
}

criterion_group!(benches, table_iv);
criterion_main!(benches);
