//! Decision latency of the learned policy: one `Policy::choose` (encode the request, run the
//! network, pick the task) of an [`OnnxPolicy`] (which runs dcmrta's exports natively), beside
//! the same decision with the network run by tract (`choose_tract`, the anchor), and the
//! plain-Rust [`NetworkPolicy`], at hidden widths 32 and 64.
//!
//! - N = 10 tasks, M = 100 robots on layout A with A* (target: median ≤ 30 µs);
//! - N = 64 tasks, M = 1000 robots on C-256 with A* (target: median ≤ 300 µs).
//!
//! The distance fields of every task origin are computed before timing (one warm-up
//! decision), as in a running simulation, where the queue's fields are cached. `encode` alone
//! and the tract run alone are measured too, to see where the time goes.
//!
//! Run: `cargo bench -p dcmrta-policy --bench policy`.

use std::hint::black_box;
use std::sync::Arc;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use dcmrta_alloc::{AllocationRequest, Policy, RobotState, Task};
use dcmrta_layout::{Layout, builtin};
use dcmrta_nav::{Connectivity, GridNav};
use dcmrta_policy::net::masked_softmax;
use dcmrta_policy::{
    Init, Network, NetworkPolicy, OnnxPolicy, choice_from_probabilities, encode, export,
};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;

/// A request's data: `n` queued tasks between the pickup and drop regions, `m` robots in the
/// main area (robot 0 free, the others busy for up to a minute).
fn scene(layout: &Layout, n: usize, m: usize, seed: u64) -> (Vec<RobotState>, Vec<Task>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (pickups, drops, area) = (layout.pickup_region(), layout.drop_region(), layout.main_area());
    let pick = |cells: &[_], rng: &mut ChaCha8Rng| cells[rng.random_range(0..cells.len())];
    let tasks = (0..n as u64)
        .map(|id| Task {
            id,
            origin: pick(&pickups, &mut rng),
            destination: pick(&drops, &mut rng),
        })
        .collect();
    let robots = (0..m as u32)
        .map(|id| RobotState {
            id,
            position: pick(&area, &mut rng),
            remaining_time: if id == 0 { 0.0 } else { rng.random_range(0.0..60.0) },
            destination: None,
        })
        .collect();
    (robots, tasks)
}

fn decisions(c: &mut Criterion) {
    let mut group = c.benchmark_group("decision");
    group.warm_up_time(Duration::from_secs(1)).measurement_time(Duration::from_secs(3));
    for (layout_name, n, m) in [("A", 10, 100), ("C-256", 64, 1000)] {
        let layout = Arc::new(builtin(layout_name).expect("built-in layout"));
        let nav = GridNav::new(Arc::clone(&layout), Connectivity::Four);
        let (robots, queue) = scene(&layout, n, m, 1);
        let request = AllocationRequest {
            time: 0.0,
            free_robot: 0,
            robots: &robots,
            queue: &queue,
            nav: &nav,
            extent: (layout.width(), layout.height()),
        };
        let inputs = encode(&request).expect("encode");
        let size = format!("{layout_name}_N{n}_M{m}");
        group.bench_function(format!("encode/{size}"), |b| {
            b.iter(|| black_box(encode(black_box(&request)).expect("encode")))
        });
        for hidden in [32, 64] {
            let net = Network::init(hidden, Init::Regret { gain: 4.0 }, 1);
            let onnx =
                OnnxPolicy::from_bytes("onnx", &export(&net, None).expect("export")).expect("load");
            let plain = NetworkPolicy::new("plain", net);
            let mut rng = ChaCha8Rng::seed_from_u64(1);
            assert_eq!(onnx.runtime(), "native");
            group.bench_function(format!("tract_run/{size}_H{hidden}"), |b| {
                b.iter(|| black_box(onnx.tract_logits(black_box(&inputs)).expect("run")))
            });
            group.bench_function(format!("native_run/{size}_H{hidden}"), |b| {
                b.iter(|| black_box(onnx.logits(black_box(&inputs)).expect("run")))
            });
            group.bench_function(format!("choose_tract/{size}_H{hidden}"), |b| {
                b.iter(|| {
                    let inputs = encode(black_box(&request)).expect("encode");
                    let logits = onnx.tract_logits(&inputs).expect("run");
                    let p = masked_softmax(&logits, &inputs.reachable);
                    black_box(choice_from_probabilities(&p, &inputs.reachable).expect("choice"))
                })
            });
            group.bench_function(format!("plain_forward/{size}_H{hidden}"), |b| {
                b.iter(|| black_box(plain.network().logits(black_box(&inputs))))
            });
            for (kind, policy) in [("onnx", &onnx as &dyn Policy), ("plain", &plain)] {
                group.bench_function(format!("choose_{kind}/{size}_H{hidden}"), |b| {
                    b.iter(|| {
                        black_box(policy.choose(black_box(&request), &mut rng).expect("choose"))
                    })
                });
            }
        }
    }
    group.finish();
}

criterion_group!(benches, decisions);
criterion_main!(benches);
