//! Limits and hostile input: load shedding, decision and body timeouts, and fuzzed JSON bodies
//! and WebSocket frames, none of which may be a server error or a panic.

use std::sync::Arc;
use std::time::Duration;

use axum::body::Body;
use axum::http::{Request, StatusCode, header};
use dcmrta_api::{ClientMessage, OutcomeBody, ProblemKind, Reply, Unit};
use serde_json::{Value, json};

use super::support::*;
use crate::ws::Frame;
use crate::{Limits, app};

/// With every decision permit taken a request is shed with 503 `overloaded` at once (no
/// queueing), and a permit comes back when its decision ends.
#[tokio::test]
async fn overload_is_shed_with_503_and_permits_return() {
    let (state, _writer) = state(Limits { max_in_flight: 1, ..Limits::default() }).await;
    let held = Arc::clone(&state.in_flight).try_acquire_owned().unwrap();
    let app = app(state.clone());
    let r = post(&app, "/v1/allocate", &direct_body()).await;
    let detail = "1 decisions are already in flight";
    assert_problem(&r, 503, ProblemKind::Overloaded, detail, "shed");
    let r = post(&app, "/v1/allocate/batch", &batch_of(direct_body(), vec![1])).await;
    assert_problem(&r, 503, ProblemKind::Overloaded, "already in flight", "shed batch");
    drop(held);
    let r = post(&app, "/v1/allocate", &direct_body()).await;
    assert_eq!(r.status, StatusCode::OK, "{r}");
    assert_eq!(state.in_flight.available_permits(), 1, "the decision's permit came back");
}

/// A decision slower than the timeout is answered with 503 `timeout`.
#[tokio::test]
async fn slow_work_times_out_with_503() {
    let err = crate::allocate::within(Duration::from_millis(20), std::future::pending::<()>())
        .await
        .unwrap_err();
    let p = err.problem();
    assert_eq!((p.status, p.problem_kind()), (503, Some(ProblemKind::Timeout)));
    assert_eq!(p.detail, "the decision took longer than 20 ms");
    assert_eq!(crate::allocate::within(Duration::from_secs(1), async { 7 }).await.unwrap(), 7);
}

/// A body that sends its first ten bytes and then nothing, never ending.
fn stalled_body() -> Body {
    use futures_util::StreamExt;
    let first = futures_util::stream::iter([Ok::<_, std::io::Error>(
        axum::body::Bytes::from_static(b"{\"layout\":"),
    )]);
    Body::from_stream(first.chain(futures_util::stream::pending()))
}

/// A body that does not arrive in full within the body timeout is answered 408 as a problem,
/// on the JSON routes and on the layout and policy uploads, which read their bodies themselves.
#[tokio::test]
async fn a_stalled_body_is_answered_408_after_the_body_timeout() {
    let limits = Limits { body_timeout: Duration::from_millis(200), ..Limits::default() };
    let (state, _writer) = state(limits).await;
    let app = app(state);
    let bearer = bearer();
    let cases = [
        ("POST", "/v1/allocate", None),
        ("POST", "/v1/experiments", Some(bearer.as_str())),
        ("PUT", "/v1/layouts/slow", Some(bearer.as_str())),
        ("PUT", "/v1/policies/slow", Some(bearer.as_str())),
    ];
    for (method, uri, auth) in cases {
        let reply = tokio::time::timeout(
            Duration::from_secs(10),
            call(&app, method, uri, auth, stalled_body()),
        )
        .await
        .unwrap_or_else(|_| panic!("{method} {uri}: no answer"));
        let case = format!("{method} {uri}");
        assert_problem(&reply, 408, ProblemKind::BodyTimeout, "within 200 ms", &case);
    }
    // A body that arrives in time is unaffected.
    let r = post(&app, "/v1/allocate", &direct_body()).await;
    assert_eq!(r.status, StatusCode::OK, "{r}");
}

/// Mutations for the property test: values that are wrong in every way a client can be wrong.
fn nasty_values(rng: &mut rand_chacha::ChaCha8Rng) -> Value {
    use rand::Rng;
    let deep = |n: usize| {
        let mut v = json!(1);
        for _ in 0..n {
            v = json!([v]);
        }
        v
    };
    match rng.random_range(0..16) {
        0 => json!("NaN"),
        1 => json!("Infinity"),
        2 => json!(-1),
        3 => json!(u64::MAX),
        4 => json!(i64::MIN),
        5 => json!(1e300),
        6 => json!("ロボット🤖\u{0}\u{202e}"),
        7 => Value::Null,
        8 => json!([]),
        9 => json!({}),
        10 => deep(rng.random_range(1..200)),
        11 => json!(true),
        12 => json!("x".repeat(rng.random_range(0..5000))),
        13 => json!(-0.0),
        14 => json!(4_294_967_296_u64),
        _ => json!(rng.random::<u32>()),
    }
}

/// Replaces a random node of `v` (an object field or array element, at any depth) with a
/// nasty value, or deletes it.
fn mutate(v: &mut Value, rng: &mut rand_chacha::ChaCha8Rng) {
    use rand::Rng;
    match v {
        Value::Object(map) if !map.is_empty() => {
            let keys: Vec<String> = map.keys().cloned().collect();
            let key = &keys[rng.random_range(0..keys.len())];
            match rng.random_range(0..4) {
                0 => {
                    map.remove(key);
                }
                1 => {
                    map.insert(format!("{key}_extra"), nasty_values(rng));
                }
                2 => mutate(map.get_mut(key).unwrap(), rng),
                _ => {
                    map.insert(key.clone(), nasty_values(rng));
                }
            }
        }
        Value::Array(items) if !items.is_empty() => {
            let i = rng.random_range(0..items.len());
            if rng.random_bool(0.5) {
                mutate(&mut items[i], rng)
            } else {
                items[i] = nasty_values(rng)
            }
        }
        other => *other = nasty_values(rng),
    }
}

/// Random and mutated bodies on every JSON endpoint never produce a 5xx or a panic; every
/// refusal is a problem-details object.
#[tokio::test]
async fn fuzzed_json_bodies_are_never_a_server_error() {
    use rand::{Rng, SeedableRng};
    let limits = Limits { outcome_wait: Duration::ZERO, ..Limits::default() };
    let (state, _writer) = state(limits).await;
    let app = app(state);
    let r = post_admin(&app, "/v1/experiments", &two_arms("fz", Unit::Fleet)).await;
    assert_eq!(r.status, StatusCode::CREATED);
    let decision: dcmrta_api::Decision = post(&app, "/v1/allocate", &direct_body()).await.json();
    let outcome_uri = format!("/v1/decisions/{}/outcome", decision.decision_id);
    let in_experiment = dcmrta_api::AllocateBody {
        fleet: Some("f".to_owned()),
        time_s: None,
        layout: "A".to_owned(),
        ..experiment_body("fz", 1)
    };
    let seeds: [(&str, Value); 5] = [
        ("/v1/allocate", tree(direct_body())),
        ("/v1/allocate", tree(in_experiment)),
        ("/v1/allocate/batch", tree(batch_of(direct_body(), vec![1]))),
        ("/v1/experiments", tree(two_arms("fz2", Unit::Robot))),
        (outcome_uri.as_str(), tree(OutcomeBody { ttd: 1.0, completion_s: Some(2.0) })),
    ];
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
    let mut statuses = std::collections::BTreeMap::new();
    for i in 0..600 {
        let (uri, seed) = &seeds[i % seeds.len()];
        let mut body = seed.clone();
        for _ in 0..rng.random_range(1..4) {
            mutate(&mut body, &mut rng);
        }
        let text = match rng.random_range(0..10) {
            // Truncated, or raw garbage.
            0 => {
                let t = body.to_string().into_bytes();
                String::from_utf8_lossy(&t[..rng.random_range(0..t.len())]).into_owned()
            }
            1 => String::from_utf8_lossy(&(0..64).map(|_| rng.random::<u8>()).collect::<Vec<_>>())
                .into_owned(),
            2 => format!("{}{}", "[".repeat(100_000), "]".repeat(100_000)),
            3 => body.to_string().replace("1.0", "1e999"),
            _ => body.to_string(),
        };
        let request = Request::builder()
            .method("POST")
            .uri(*uri)
            .header(header::CONTENT_TYPE, "application/json")
            .header(header::AUTHORIZATION, bearer())
            .body(Body::from(text.clone()))
            .unwrap();
        let r = send(&app, request).await;
        let status = r.status.as_u16();
        assert!(status < 500, "{uri} {text:.300}: {r}");
        if status >= 400 {
            assert_eq!(r.problem().status, status, "{text:.300}");
        }
        *statuses.entry(status).or_insert(0) += 1;
    }
    // The mutations reach deep enough to be refused for many reasons, and some still pass.
    assert!(statuses.len() >= 4, "{statuses:?}");
}

/// Garbage WebSocket frames are answered with errors and never end the session early or
/// panic; the last good request is still answered.
#[tokio::test]
async fn fuzzed_websocket_frames_are_answered_with_errors() {
    use rand::{Rng, SeedableRng};
    let (state, _writer) = state(Limits::default()).await;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let good = |seq| ClientMessage::Allocate { seq, body: Box::new(direct_body()) };
    let mut frames = Vec::new();
    for seq in 0..50u64 {
        let frame = match rng.random_range(0..6) {
            0 => Frame::Binary((0..rng.random_range(0..2000)).map(|_| rng.random()).collect()),
            1 => Frame::Text("\u{feff}garbage ✗".repeat(rng.random_range(1..100))),
            2 => Frame::Text(format!("{}1{}", "{\"a\":[".repeat(5000), "]}".repeat(5000))),
            3 => Frame::Ping(vec![1, 2, 3]),
            _ => {
                let mut m = tree(good(seq));
                mutate(&mut m, &mut rng);
                Frame::Text(m.to_string())
            }
        };
        frames.push(frame);
    }
    frames.push(text_frame(&good(999)));
    let out = ws_run(state, frames, 4).await;
    assert_eq!(out.last(), Some(&Frame::Close));
    let replies = server_messages(&out);
    for r in &replies {
        if let Reply::Error { problem } = &r.reply {
            assert!(problem.status < 500, "{r:?}");
        }
    }
    assert!(
        replies.iter().any(|r| r.seq == Some(999) && matches!(r.reply, Reply::Decision(_))),
        "{replies:?}"
    );
}

/// Mutated scene updates are refused without a 5xx and change nothing: the updates that were
/// decided, sent alone to a fresh scene session, get the same decisions.
#[tokio::test]
async fn fuzzed_scene_updates_change_nothing_unless_decided() {
    use rand::{Rng, SeedableRng};
    let (state, _writer) = state(Limits::default()).await;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let opening = dcmrta_api::UpdateBody::opening(direct_body(), 0.0);
    let step = |k: u64| {
        let c = |m: u64| ((k * m) % 10) as u32;
        dcmrta_api::UpdateBody {
            robots: vec![robot(1 + k % 2, c(1), c(3), 0.0)],
            queue: vec![task(100 + k, (c(7), c(5)), (c(3), c(9)))],
            ..dcmrta_api::UpdateBody::at(k as f64, 1 + k % 2)
        }
    };
    let message = |seq, body| ClientMessage::Update { seq, body: Box::new(body) };
    let mut frames = vec![text_frame(&message(0, opening))];
    for k in 1..=60 {
        let good = message(k, step(k));
        if rng.random_bool(0.5) {
            let mut m = tree(&good);
            mutate(&mut m, &mut rng);
            frames.push(Frame::Text(m.to_string()));
        } else {
            frames.push(text_frame(&good));
        }
    }
    // At the clock's limit: a mutation may have moved the scene's clock far on.
    let last = dcmrta_api::UpdateBody { time_s: dcmrta_api::MAX_CLOCK_S, ..step(61) };
    frames.push(text_frame(&message(999, last)));
    let scene = || crate::ws::Mode::scene();
    let replies = server_messages(&ws_run_in(state.clone(), scene(), frames.clone(), 4).await);
    // One answer per message, in order: the scene socket answers one at a time.
    assert_eq!(replies.len(), frames.len());
    let mut refused = 0;
    for r in &replies {
        if let Reply::Error { problem } = &r.reply {
            assert!(problem.status < 500, "{r:?}");
            refused += 1;
        }
    }
    assert!(refused >= 20, "the mutations were refused: {refused}");
    let decided: Vec<usize> =
        (0..frames.len()).filter(|&i| matches!(replies[i].reply, Reply::Decision(_))).collect();
    assert_eq!(replies.last().map(|r| r.seq), Some(Some(999)));
    assert!(matches!(replies.last().unwrap().reply, Reply::Decision(_)), "{replies:?}");
    let kept = decided.iter().map(|&i| frames[i].clone()).collect();
    let again = server_messages(&ws_run_in(state, scene(), kept, 4).await);
    assert_eq!(again.len(), decided.len());
    for (&i, r) in decided.iter().zip(&again) {
        let (a, b) = (decision_of(&replies[i]), decision_of(r));
        assert_eq!((a.task_id, &a.scores, &a.distances), (b.task_id, &b.scores, &b.distances));
    }
}
