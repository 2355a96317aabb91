//! What reading and writing the service's messages costs: the 100-robot, 10-task allocate
//! message of `benches/ws_roundtrip.rs` parsed as a WebSocket message and as the REST body,
//! and a decision's answer written.
//!
//!   cargo bench -p dcmrta-api --bench messages

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use dcmrta_api::{AllocateBody, ClientMessage, Decision, Distance, Reply, Score, ServerMessage};

mod support;

fn decision() -> ServerMessage {
    let scores =
        (0..10).map(|i| Score { task_id: 100 + i, score: Some(-3.5 * i as f64) }).collect();
    let distances = (0..10)
        .map(|i| Distance { task_id: 100 + i, k: 12.0 + i as f64, l: 30.0 - i as f64 })
        .collect();
    ServerMessage {
        seq: Some(7),
        reply: Reply::Decision(Decision {
            decision_id: "0193b6a4-2f4e-7c3a-9d1e-5f6a7b8c9d0e".to_owned(),
            robot_id: 1,
            task_id: 100,
            policy: "mpdm".to_owned(),
            version: "builtin".to_owned(),
            seed: None,
            experiment: None,
            arm: None,
            scores,
            distances,
            latency_us: 12,
        }),
    }
}

fn messages(c: &mut Criterion) {
    let body = support::scene::allocate_body("mpdm", 100);
    let rest = serde_json::to_string(&body).unwrap();
    let ws =
        serde_json::to_string(&ClientMessage::Allocate { seq: 1, body: Box::new(body) }).unwrap();
    let answer = decision();
    let mut g = c.benchmark_group("messages");
    g.bench_function("parse_ws_allocate_100x10", |b| {
        b.iter(|| ClientMessage::parse(black_box(&ws)).unwrap())
    });
    g.bench_function("parse_rest_body_100x10", |b| {
        b.iter(|| serde_json::from_str::<AllocateBody>(black_box(&rest)).unwrap())
    });
    g.bench_function("write_decision_10", |b| {
        b.iter(|| serde_json::to_string(black_box(&answer)).unwrap())
    });
    g.finish();
    println!(
        "message sizes: ws {} bytes, rest {} bytes, answer {} bytes",
        ws.len(),
        rest.len(),
        serde_json::to_string(&answer).unwrap().len()
    );
}

criterion_group!(benches, messages);
criterion_main!(benches);
