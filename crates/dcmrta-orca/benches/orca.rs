//! Throughput of the ORCA step in agent-steps per second.
//!
//! Each benchmark warms a scenario up from step 0 to step 100 (so the agents
//! are moving and interacting), then measures the fixed window of steps
//! 100..110 on a fresh clone of that state in every iteration. Criterion's
//! throughput line ("elem/s") is agents × 10 steps divided by the time of one
//! window, i.e. agent-steps per second. A window includes setting the preferred
//! velocities, as in RVO2's example loop.
//!
//! `circle1000_pool2` calls `step_in` on a two-thread rayon pool built once,
//! before the measurement, as `dcmrta orca --threads 2` does.

use std::hint::black_box;
use std::time::Duration;

use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use dcmrta_orca::Scenario;
use dcmrta_orca::scenario::Circle;
use rayon::{ThreadPool, ThreadPoolBuilder};

const WARM_UP_STEPS: usize = 100;
const WINDOW_STEPS: usize = 10;

fn circle(n: usize, radius: f64) -> Scenario {
    let mut scenario = Scenario::from_json(include_str!("../scenarios/circle.json"))
        .expect("circle.json is valid");
    scenario.circle = Some(Circle { n, radius });
    scenario
}

fn blocks() -> Scenario {
    Scenario::from_json(include_str!("../scenarios/blocks.json")).expect("blocks.json is valid")
}

/// How a window of steps is run: `Simulator::step` on the calling thread
/// (`None`), or `Simulator::step_in` on the pool.
fn bench_window(c: &mut Criterion, name: &str, scenario: &Scenario, pool: Option<&ThreadPool>) {
    let mut warm = scenario.start().expect("scenario builds");
    for _ in 0..WARM_UP_STEPS {
        warm.advance();
    }
    let agents = warm.simulator().num_agents();
    let mut group = c.benchmark_group("orca");
    group.throughput(Throughput::Elements((agents * WINDOW_STEPS) as u64));
    group.sample_size(60);
    group.measurement_time(Duration::from_secs(6));
    group.bench_function(name, |b| {
        b.iter_batched_ref(
            || warm.clone(),
            |run| {
                for _ in 0..WINDOW_STEPS {
                    match pool {
                        None => run.advance(),
                        Some(pool) => run.advance_in(pool),
                    }
                }
                black_box(run.simulator().position(0))
            },
            BatchSize::SmallInput,
        );
    });
    group.finish();
}

fn orca(c: &mut Criterion) {
    let circle_1000 = circle(1000, 800.0);
    let pool2 = ThreadPoolBuilder::new().num_threads(2).build().expect("two threads");
    bench_window(c, "circle1000_seq", &circle_1000, None);
    bench_window(c, "circle1000_pool2", &circle_1000, Some(&pool2));
    bench_window(c, "blocks100_seq", &blocks(), None);
}

criterion_group!(benches, orca);
criterion_main!(benches);
