//! Whole-run benchmarks at the paper's scalability setting (Table IV): 1000 robots, 5000
//! tasks, MPDM and RBTS, A* on a 256×256 layout (C expanded ×4, as the paper's text says) and
//! direct navigation on an obstacle-free 300×300 grid.
//!
//! Each iteration builds a fresh `GridNav`, so the time includes computing every distance
//! field the run needs (a cold cache), as a user's first run would.
//!
//! Also the A*+ORCA run of the paper's Table II at 100 robots.
//!
//! Run: `cargo bench -p dcmrta-sim --bench sim`.

use std::hint::black_box;
use std::sync::Arc;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use dcmrta_alloc::{Mpdm, Policy, Rbts};
use dcmrta_layout::builtin;
use dcmrta_nav::{Connectivity, Direct, GridNav};
use dcmrta_sim::{
    MotionConfig, MotionMode, NoiseModel, SimConfig, TaskMode, generate_tasks, simulate,
    simulate_motion,
};

fn table_iv(c: &mut Criterion) {
    let mut group = c.benchmark_group("table_iv_1000_robots_5000_tasks");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(20))
        .warm_up_time(Duration::from_secs(2));
    let config =
        SimConfig { robots: 1000, queue: 10, seed: 1, noise: NoiseModel::None, starts: None };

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

/// The paper's Table II setting at its larger size: 100 robots, 500 tasks, A*+ORCA on layout A
/// (and the same motion without avoidance).
fn table_ii(c: &mut Criterion) {
    let mut group = c.benchmark_group("table_ii_100_robots_500_tasks");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(10))
        .warm_up_time(Duration::from_secs(1));
    let layout = Arc::new(builtin("A").expect("built-in layout"));
    let tasks = generate_tasks(&layout, TaskMode::Gaussian, 500, 1).expect("tasks");
    let config =
        SimConfig { robots: 100, queue: 10, seed: 1, noise: NoiseModel::None, starts: None };
    for mode in [MotionMode::Orca, MotionMode::Free] {
        group.bench_function(format!("{}_A_mpdm", mode.nav_name()), |b| {
            b.iter(|| {
                let nav = GridNav::new(Arc::clone(&layout), Connectivity::Four);
                let motion = MotionConfig::new(mode);
                black_box(
                    simulate_motion(&layout, &nav, &Mpdm, &tasks, &config, &motion, None)
                        .expect("run"),
                )
            })
        });
    }
    group.finish();
}

criterion_group!(benches, table_iv, table_ii);
criterion_main!(benches);
