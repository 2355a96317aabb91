//! Hostile input and decision denial against a real server: every case is answered with a
//! precise problem, costs nothing that outlives it, and leaves the server answering at once.

use std::time::{Duration, Instant};

use dcmrta_alloc::{Lookahead, Policy};
use dcmrta_api::{AllocateBody, Decision, PROBLEM_JSON, Problem, ProblemKind, Unit};

use super::support::*;

/// The resident set of process `pid`, in KiB.
fn rss_kib(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .expect("VmRSS in /proc/PID/status")
}

/// How long `/healthz` takes: the best of three tries, so one scheduler hiccup of this shared
/// machine is not taken for a server that is busy.
fn healthz_latency(server: &Server) -> Duration {
    (0..3)
        .map(|_| {
            let started = Instant::now();
            assert_eq!(server.get("/healthz").status, 200);
            started.elapsed()
        })
        .min()
        .unwrap()
}

/// Cells requests may use on `layout`: its main area (every cell of a 64×64 floor for the
/// `direct` and `gen` forms), spread out so that consecutive robots and tasks are far apart.
fn usable_cells(layout: &str) -> Vec<(u32, u32)> {
    // The refused forms never get as far as the cells.
    let mut cells: Vec<(u32, u32)> = if layout.starts_with("direct") || layout.starts_with("gen:") {
        (0..64).flat_map(|y| (0..64).map(move |x| (x, y))).collect()
    } else {
        let l = dcmrta_layout::builtin(layout).unwrap();
        l.main_area().iter().map(|c| (c.x, c.y)).collect()
    };
    // A fixed stride through the cells, coprime with their number.
    let n = cells.len();
    let stride = (1..).map(|k| 97 * k + 1).find(|s| gcd(*s, n) == 1).unwrap();
    cells = (0..n).map(|i| cells[(i * stride) % n]).collect();
    cells
}

fn gcd(a: usize, b: usize) -> usize {
    if b == 0 { a } else { gcd(b, a % b) }
}

/// An allocation over `robots` robots and `tasks` tasks on `layout`, every robot but the
/// free one with `remaining` seconds left.
fn body(layout: &str, policy: &str, robots: usize, tasks: usize, remaining: f64) -> String {
    let cells = usable_cells(layout);
    let at = |i: usize| cells[i % cells.len()];
    let body = AllocateBody {
        layout: layout.to_owned(),
        robots: (0..robots)
            .map(|i| robot(i as u64, at(i), if i == 0 { 0.0 } else { remaining }))
            .collect(),
        queue: (0..tasks).map(|i| task(1000 + i as u64, at(3 * i + 1), at(3 * i + 2))).collect(),
        free_robot: 0,
        policy: Some(policy.to_owned()),
        ..allocate_body(layout)
    };
    serde_json::to_string(&body).unwrap()
}

/// Method, path, whether to send the admin token, body.
type Request = (&'static str, String, bool, String);

/// The problem kind of an answer, `None` for an answer that is not a known problem.
fn kind_of(r: &Response) -> Option<ProblemKind> {
    serde_json::from_str::<Problem>(&r.body).ok().and_then(|p| p.problem_kind())
}

/// The most tasks of a `lookahead` request over `robots` robots that `--max-decision-cost`
/// `limit` accepts: the costliest accepted lookahead decision.
fn largest_accepted_lookahead(robots: usize, limit: u64) -> usize {
    (1..=1000).take_while(|&n| Lookahead::default().cost(robots, n) <= limit).last().unwrap()
}

#[test]
fn hostile_inputs_are_refused_precisely_and_cost_nothing_lasting() {
    let dir = temp_dir("hostile");
    let server = Server::start(&sqlite_url(&dir), &[]);
    let pid = server.child.id();
    // Warm up: the first decision loads what every later one shares.
    let r = server.http("POST", "/v1/allocate", false, &body("direct", "mpdm", 3, 3, 1.0));
    assert_eq!(r.status, 200, "{r}");
    let rss_before = rss_kib(pid);
    let allocate = |layout: &str, policy: &str, robots, tasks, remaining| {
        ("POST", "/v1/allocate".to_owned(), false, body(layout, policy, robots, tasks, remaining))
    };
    let lookahead_max = largest_accepted_lookahead(1000, 200_000_000);
    #[rustfmt::skip]
    let cases: Vec<(Request, u16, Option<ProblemKind>)> = vec![
        // Sizes are checked before anything is built.
        (allocate("direct:100000x100000", "mpdm", 2, 2, 1.0), 422, Some(ProblemKind::InvalidSize)),
        (allocate("direct:40000x40000", "mpdm", 2, 2, 1.0), 422, Some(ProblemKind::InvalidSize)),
        (allocate("direct:4294967295x4294967295", "mpdm", 2, 2, 1.0), 422, Some(ProblemKind::InvalidSize)),
        (allocate("direct:99999999999x1", "mpdm", 2, 2, 1.0), 422, Some(ProblemKind::UnknownLayout)),
        (allocate("direct:0x64", "mpdm", 2, 2, 1.0), 422, Some(ProblemKind::InvalidSize)),
        // A valid large direct floor is only its bounds: answered, and cheap.
        (allocate("direct:4096x4096", "mpdm", 2, 2, 1.0), 200, None),
        (allocate("direct:4096X4096", "rbts", 2, 2, 1.0), 200, None),
        // Generated layouts are capped by area (and aliases are one name).
        (allocate("gen:4096x4096", "mpdm", 2, 2, 1.0), 422, Some(ProblemKind::LayoutTooLarge)),
        (allocate("gen:04096x4096", "mpdm", 2, 2, 1.0), 422, Some(ProblemKind::LayoutTooLarge)),
        (allocate("gen:4096X4096", "mpdm", 2, 2, 1.0), 422, Some(ProblemKind::LayoutTooLarge)),
        (allocate("gen:1x1", "mpdm", 2, 2, 1.0), 422, Some(ProblemKind::InvalidSize)),
        (allocate("gen:4097x1", "mpdm", 2, 2, 1.0), 422, Some(ProblemKind::InvalidSize)),
        // Policies' costs are bounded before they start.
        (allocate("direct", "lookahead", 1000, 1000, 1.0), 422, Some(ProblemKind::TooExpensive)),
        (allocate("direct", "lookahead", 1000, lookahead_max + 1, 1.0), 422, Some(ProblemKind::TooExpensive)),
        // Every accepted number stays finite through the network.
        (allocate("direct", "dcmrta/A", 5, 5, 1e308), 422, Some(ProblemKind::InvalidNumber)),
        (allocate("direct", "mpdm", 5, 5, 1e308), 422, Some(ProblemKind::InvalidNumber)),
        (allocate("direct", "mpdm", 5, 5, 1e6 + 1.0), 422, Some(ProblemKind::InvalidNumber)),
        (allocate("direct", "dcmrta/A", 5, 5, 1e6), 200, None),
        (allocate("direct", "lookahead", 5, 5, 1e6), 200, None),
        // Names by one rule: no '.', '..' or hidden names anywhere.
        (("PUT", "/v1/layouts/..".to_owned(), true, SMALL_MAP.to_owned()), 422, Some(ProblemKind::InvalidLayoutName)),
        (("PUT", "/v1/layouts/.".to_owned(), true, SMALL_MAP.to_owned()), 422, Some(ProblemKind::InvalidLayoutName)),
        (("PUT", "/v1/layouts/%2E%2E".to_owned(), true, SMALL_MAP.to_owned()), 422, Some(ProblemKind::InvalidLayoutName)),
        (("PUT", "/v1/layouts/.hidden".to_owned(), true, SMALL_MAP.to_owned()), 422, Some(ProblemKind::InvalidLayoutName)),
        (("PUT", "/v1/policies/..".to_owned(), true, "x".to_owned()), 422, Some(ProblemKind::InvalidPolicyName)),
        (("POST", "/v1/experiments".to_owned(), true,
          serde_json::to_string(&two_arms("..", Unit::Robot)).unwrap()),
         422, Some(ProblemKind::InvalidExperimentName)),
        // Every error body is problem JSON, the API page's files included.
        (("GET", "/docs/no-such-file.js".to_owned(), false, String::new()), 404, Some(ProblemKind::NotFound)),
    ];
    for ((method, path, auth, body), status, expected) in &cases {
        let r = server.http(method, path, *auth, body);
        let shown = format!("{method} {path} {}", &body[..body.len().min(120)]);
        assert_eq!(r.status, *status, "{shown}: {r}");
        if expected.is_some() {
            assert_eq!(r.content_type(), PROBLEM_JSON, "{shown}: {r}");
            assert_eq!(r.problem().problem_kind(), *expected, "{shown}: {r}");
        } else {
            assert!(!r.json::<Decision>().scores.is_empty(), "{r}");
        }
        let latency = healthz_latency(&server);
        assert!(latency < Duration::from_millis(100), "{shown}: /healthz took {latency:?}");
    }
    // Unknown learned policies are not remembered.
    for i in 0..3000 {
        let policy = format!("dcmrta/no-such-policy-{i}");
        let r = server.http("POST", "/v1/allocate", false, &body("direct", &policy, 2, 2, 1.0));
        assert_eq!((r.status, kind_of(&r)), (422, Some(ProblemKind::UnknownPolicy)), "{r}");
    }
    let grown_mib = rss_kib(pid).saturating_sub(rss_before) / 1024;
    assert!(grown_mib < 64, "RSS grew by {grown_mib} MiB over the hostile inputs");
    assert!(server.stop().success());
}

/// The costliest accepted decision of every policy, 100 of them at once: the service sheds
/// what is over its in-flight limit, times out what runs too long and stops that work, so a
/// cheap decision right afterwards is answered within a second.
#[test]
fn worst_case_decisions_cannot_deny_service() {
    let dir = temp_dir("denial");
    let server =
        Server::start(&sqlite_url(&dir), &["--decision-timeout-ms", "2000", "--log-mode", "sync"]);
    let lookahead_max = largest_accepted_lookahead(1000, 200_000_000);
    let worst = [
        body("direct", "lookahead", 1000, lookahead_max, 1.0),
        body("direct", "dcmrta/A", 1000, 1000, 1.0),
        body("C-256", "dcmrta/general", 1000, 1000, 1.0),
        body("A", "rbts", 1000, 1000, 1.0),
        body("C-256", "lookahead", 1000, lookahead_max, 1.0),
    ];
    let started = Instant::now();
    let answers: Vec<Response> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..100)
            .map(|i| {
                let body = &worst[i % worst.len()];
                let addr = server.addr.clone();
                scope.spawn(move || {
                    try_request(&addr, "POST", "/v1/allocate", "", body)
                        .expect("an answer, not a reset")
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let took = started.elapsed();
    let mut by_status = std::collections::BTreeMap::<(u16, &str), usize>::new();
    for r in &answers {
        let kind = if r.status == 200 { None } else { kind_of(r) };
        *by_status.entry((r.status, kind.map_or("", ProblemKind::slug))).or_default() += 1;
    }
    println!("100 worst-case decisions in {took:?}: {by_status:?}");
    for r in &answers {
        let kind = kind_of(r);
        assert!(
            r.status == 200
                || (r.status == 503
                    && matches!(kind, Some(ProblemKind::Overloaded | ProblemKind::Timeout))),
            "unexpected answer {r}: {by_status:?}"
        );
    }
    let started = Instant::now();
    let r = server.post("/v1/allocate", &allocate_body("direct"));
    let cheap = started.elapsed();
    assert_eq!(r.status, 200, "{r}");
    assert!(cheap < Duration::from_secs(1), "an MPDM decision afterwards took {cheap:?}");
    assert!(server.stop().success());
}

/// SIGKILL while 4 clients allocate; returns (answered, missing from the database).
fn sigkill_under_load(url: &str, mode: &str) -> (usize, usize) {
    let server = Server::start(url, &["--log-mode", mode]);
    let stop = std::sync::atomic::AtomicBool::new(false);
    let answered: Vec<String> = std::thread::scope(|scope| {
        let clients: Vec<_> = (0..4)
            .map(|_| {
                let addr = server.addr.clone();
                let stop = &stop;
                scope.spawn(move || {
                    let mut ids = Vec::new();
                    let body = serde_json::to_string(&allocate_body("direct")).unwrap();
                    while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                        match try_request(&addr, "POST", "/v1/allocate", "", &body) {
                            Some(r) if r.status == 200 => {
                                ids.push(r.json::<Decision>().decision_id)
                            }
                            Some(r) => panic!("{r}"),
                            None => break, // the server is gone
                        }
                    }
                    ids
                })
            })
            .collect();
        std::thread::sleep(Duration::from_millis(1500));
        server.signal("KILL");
        std::thread::sleep(Duration::from_millis(200));
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
        clients.into_iter().flat_map(|c| c.join().unwrap()).collect()
    });
    drop(server);
    assert!(answered.len() > 50, "only {} decisions answered before the kill", answered.len());
    let logged: std::collections::HashSet<String> = logged_ids(url).into_iter().collect();
    let missing = answered.iter().filter(|id| !logged.contains(*id)).count();
    println!(
        "{mode} mode: {} answered before SIGKILL, {} logged, {missing} missing",
        answered.len(),
        logged.len()
    );
    (answered.len(), missing)
}

/// SIGKILL in `sync` mode while clients allocate: every decision a client got an answer
/// for is in the database.
fn sigkill_in_sync_mode_loses_no_answered_decision(url: &str) {
    let (_, missing) = sigkill_under_load(url, "sync");
    assert_eq!(missing, 0, "answered decisions are not in the database");
}

/// In `async` mode a SIGKILL loses at most what was buffered: the log's capacity plus one
/// batch (the bound the README states); the test prints how many it lost.
#[test]
fn sigkill_in_async_mode_loses_at_most_the_buffer() {
    let dir = temp_dir("sigkill-async");
    let (_, missing) = sigkill_under_load(&sqlite_url(&dir), "async");
    assert!(missing <= 10_000 + 2000, "{missing} answered decisions lost");
}

#[test]
fn sigkill_in_sync_mode_loses_no_answered_decision_sqlite() {
    let dir = temp_dir("sigkill");
    sigkill_in_sync_mode_loses_no_answered_decision(&sqlite_url(&dir));
}

#[test]
fn sigkill_in_sync_mode_loses_no_answered_decision_postgres() {
    let Some(database) = TestDatabase::create() else { return };
    sigkill_in_sync_mode_loses_no_answered_decision(database.url());
}

/// Limits beyond what the runtime can represent are clamped, not a panic at start.
#[test]
fn absurd_limit_flags_start_a_working_server() {
    let dir = temp_dir("absurd-flags");
    let max = u64::MAX.to_string();
    let server = Server::start(&sqlite_url(&dir), &["--max-in-flight", &max]);
    let r = server.post("/v1/allocate", &allocate_body("direct"));
    assert_eq!(r.status, 200, "{r}");
    assert!(server.stop().success());
}
