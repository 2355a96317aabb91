//! REST over a real socket: `POST /v1/allocate` answered and logged, a bounded load run, and
//! the admin token guarding the admin endpoints.

use std::io::Read;
use std::process::Stdio;
use std::time::{Duration, Instant};

use dcmrta_api::{AllocateBody, Decision, Health, PROBLEM_JSON, Unit};
use serde_json::Value;

use super::support::*;

#[test]
fn serve_allocates_over_http_and_logs_every_decision_by_shutdown() {
    let dir = temp_dir("http");
    let url = sqlite_url(&dir);
    let server = Server::start(&url, &[]);
    let r = server.post("/v1/allocate", &allocate_body("direct"));
    assert_eq!((r.status, r.content_type()), (200, "application/json"), "{r}");
    let decision: Decision = r.json();
    assert_eq!(decision.task_id, 8);
    let r = server.http("POST", "/v1/allocate", false, "{\"layout\": ");
    assert_eq!((r.status, r.content_type()), (400, PROBLEM_JSON), "{r}");
    let r = server.get("/healthz");
    assert_eq!(r.status, 200);
    assert_eq!(r.json::<Health>().database, "ok");
    let mut ids = vec![decision.decision_id];
    for _ in 0..20 {
        let r = server.post("/v1/allocate", &allocate_body("direct"));
        ids.push(r.json::<Decision>().decision_id);
    }
    // The description itself is not an API type.
    let r = server.get("/openapi.json");
    assert_eq!(r.status, 200);
    assert_eq!(r.json::<Value>()["openapi"], "3.1.0");
    assert!(server.stop().success());
    ids.sort();
    let logged = logged_decisions(&url);
    assert_eq!(logged.iter().map(|r| r.0.clone()).collect::<Vec<_>>(), ids);
    assert!(logged.iter().all(|r| r.1 == "direct:64x64" && r.2 == 8));
}

/// A bounded load run on loopback — four clients for five seconds, a quarter of the requests
/// with the learned policy — answers every request without a 5xx, drops no decision record,
/// and has every answered decision in the database after shutdown. Throughput and latency are
/// printed (this is a check, not a benchmark: `benches/service_load.sh` measures).
#[test]
fn load_run_has_no_5xx_and_drops_no_decision_record() {
    let dir = temp_dir("load");
    let url = sqlite_url(&dir);
    let server = Server::start(&url, &[]);
    let learned =
        AllocateBody { policy: Some("dcmrta/Direct".to_owned()), ..allocate_body("direct") };
    let run_for = Duration::from_secs(5);
    let start = Instant::now();
    let workers: Vec<_> = (0..4)
        .map(|w| {
            let addr = server.addr.clone();
            let bodies = [allocate_body("direct"), learned.clone()]
                .map(|b| serde_json::to_string(&b).unwrap());
            std::thread::spawn(move || {
                let (mut ids, mut latencies, mut statuses) = (Vec::new(), Vec::new(), Vec::new());
                let mut i = 0usize;
                while start.elapsed() < run_for {
                    let body = &bodies[usize::from((i + w).is_multiple_of(4))];
                    let t = Instant::now();
                    let r = try_request(&addr, "POST", "/v1/allocate", "", body)
                        .expect("the server answers");
                    latencies.push(t.elapsed());
                    statuses.push(r.status);
                    if r.status == 200 {
                        ids.push(r.json::<Decision>().decision_id);
                    }
                    i += 1;
                }
                (ids, latencies, statuses)
            })
        })
        .collect();
    let (mut ids, mut latencies, mut statuses) = (Vec::new(), Vec::new(), Vec::new());
    for w in workers {
        let (i, l, s) = w.join().unwrap();
        ids.extend(i);
        latencies.extend(l);
        statuses.extend(s);
    }
    let elapsed = start.elapsed().as_secs_f64();
    let health: Health = server.get("/healthz").json();
    assert!(server.stop().success());

    latencies.sort();
    let pct = |q: f64| latencies[((latencies.len() - 1) as f64 * q) as usize].as_secs_f64() * 1e3;
    println!(
        "load run: {} requests in {elapsed:.1} s ({:.0} req/s, 4 clients, a new connection each), \
         p50 {:.2} ms, p99 {:.2} ms",
        statuses.len(),
        statuses.len() as f64 / elapsed,
        pct(0.5),
        pct(0.99)
    );
    assert!(statuses.len() >= 100, "the load ran: {} requests", statuses.len());
    let errors: Vec<&u16> = statuses.iter().filter(|&&s| s >= 500).collect();
    assert!(errors.is_empty(), "{} 5xx answers", errors.len());
    assert!(statuses.iter().all(|&s| s == 200), "every request was valid: {statuses:?}");
    assert_eq!(health.decision_log.refused, 0, "{health:?}");
    let mut logged = logged_ids(&url);
    logged.sort();
    ids.sort();
    assert_eq!(logged, ids, "every answered decision is in the database");
}

/// Every admin endpoint refuses missing, malformed and wrong tokens over the wire, and the
/// token never appears in the service's logs.
#[test]
fn admin_endpoints_refuse_bad_tokens() {
    let dir = temp_dir("auth");
    let mut command = Server::command(&sqlite_url(&dir), &[]);
    command.env("RUST_LOG", "debug").stderr(Stdio::piped());
    let mut server = Server::spawn(command);
    let mut stderr = server.child.stderr.take().unwrap();
    let experiment = serde_json::to_string(&two_arms("x", Unit::Robot)).unwrap();
    let endpoints = [
        ("POST", "/v1/experiments", experiment.as_str()),
        ("POST", "/v1/experiments/x/stop", ""),
        ("PUT", "/v1/layouts/x", SMALL_MAP),
        ("DELETE", "/v1/layouts/x", ""),
    ];
    let headers = [
        "",
        "Authorization: integration-token\r\n",
        "Authorization: Bearer\r\n",
        "Authorization: bearer integration-token\r\n",
        "Authorization: Bearer integration-tokem\r\n",
        "Authorization: Bearer integration-token-and-more\r\n",
    ];
    for (method, path, body) in endpoints {
        for h in headers {
            let r = try_request(&server.addr, method, path, h, body).expect("an answer");
            assert_eq!(r.status, 401, "{method} {path} with {h:?}: {r}");
            assert_eq!(r.content_type(), PROBLEM_JSON, "{r}");
        }
    }
    let r = server.http("POST", "/v1/experiments", true, &experiment);
    assert_eq!(r.status, 201, "{r}");
    assert!(server.stop().success());
    let mut logs = String::new();
    stderr.read_to_string(&mut logs).unwrap();
    assert!(logs.contains("request"), "debug request logs are written: {logs}");
    assert!(!logs.contains(TOKEN), "the admin token leaked into the logs: {logs}");
}
