//! `dcmrta serve` as an operator runs it: a real server on a random port with a fresh SQLite
//! file per test (or a fresh PostgreSQL database when `DCMRTA_TEST_POSTGRES_URL` is set),
//! talked to over HTTP and WebSocket, stopped with SIGTERM.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::Duration;

mod hostile;

use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use sqlx::Row;

const TOKEN: &str = "integration-token";

/// A fresh directory for one test.
fn temp_dir(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dcmrta-serve-{}-{test}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn sqlite_url(dir: &std::path::Path) -> String {
    format!("sqlite://{}?mode=rwc", dir.join("dcmrta.db").display())
}

struct Server {
    child: Child,
    addr: String,
}

impl Server {
    /// Starts `dcmrta serve` on port 0 and reads the address it prints.
    fn start(database_url: &str, extra: &[&str]) -> Server {
        let mut child = Command::new(env!("CARGO_BIN_EXE_dcmrta"))
            .args(["serve", "--listen", "127.0.0.1:0", "--database-url", database_url])
            .args(extra)
            .env("DCMRTA_ADMIN_TOKEN", TOKEN)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("the binary runs");
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
        let addr = line
            .trim()
            .strip_prefix("dcmrta serve: listening on http://")
            .unwrap_or_else(|| panic!("unexpected first line {line:?}"))
            .to_owned();
        Server { child, addr }
    }

    /// One HTTP/1.1 request; returns status, content type and body.
    fn http(&self, method: &str, path: &str, auth: bool, body: &str) -> (u16, String, String) {
        let mut stream = TcpStream::connect(&self.addr).unwrap();
        stream.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
        let auth = if auth { format!("Authorization: Bearer {TOKEN}\r\n") } else { String::new() };
        write!(
            stream,
            "{method} {path} HTTP/1.1\r\nHost: {}\r\nConnection: close\r\n\
             Content-Type: application/json\r\n{auth}Content-Length: {}\r\n\r\n{body}",
            self.addr,
            body.len()
        )
        .unwrap();
        let mut raw = String::new();
        stream.read_to_string(&mut raw).unwrap();
        let (head, body) = raw.split_once("\r\n\r\n").unwrap();
        let status = head.split(' ').nth(1).unwrap().parse().unwrap();
        let content_type = head
            .lines()
            .find_map(|l| l.strip_prefix("content-type: "))
            .unwrap_or_default()
            .to_owned();
        (status, content_type, body.to_owned())
    }

    fn json(&self, method: &str, path: &str, auth: bool, body: &str) -> (u16, Value) {
        let (status, _, body) = self.http(method, path, auth, body);
        (status, if body.is_empty() { Value::Null } else { serde_json::from_str(&body).unwrap() })
    }

    /// SIGTERM, then waits for the process to end.
    fn stop(mut self) -> ExitStatus {
        let pid = self.child.id().to_string();
        assert!(Command::new("kill").args(["-TERM", &pid]).status().unwrap().success());
        self.child.wait().unwrap()
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        // Only reached when a test fails before `stop`; `kill` on an exited child is harmless.
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn allocate_body(layout: &str) -> String {
    json!({
        "layout": layout,
        "robots": [
            {"id": 1, "position": {"x": 0, "y": 0}, "remaining_time": 0},
            {"id": 2, "position": {"x": 2, "y": 2}, "remaining_time": 3.5}
        ],
        "queue": [
            {"id": 7, "origin": {"x": 2, "y": 1}, "destination": {"x": 0, "y": 2}},
            {"id": 8, "origin": {"x": 1, "y": 0}, "destination": {"x": 2, "y": 2}}
        ],
        "free_robot": 1, "policy": "mpdm"
    })
    .to_string()
}

/// A 5×3 MovingAI map whose main area is the left 3×3 block.
const SMALL_MAP: &str = "type octile\nheight 3\nwidth 5\nmap\n...@.\n...@.\n...@.\n";

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap()
}

async fn logged_decisions(url: &str) -> Vec<(String, String, i64)> {
    sqlx::any::install_default_drivers();
    let pool = sqlx::AnyPool::connect(url).await.unwrap();
    let rows = sqlx::query("SELECT id, layout, task_id FROM decisions ORDER BY id")
        .fetch_all(&pool)
        .await
        .unwrap();
    let out = rows
        .iter()
        .map(|r| (r.get::<String, _>(0), r.get::<String, _>(1), r.get::<i64, _>(2)))
        .collect();
    pool.close().await;
    out
}

#[test]
fn serve_allocates_over_http_and_logs_every_decision_by_shutdown() {
    let dir = temp_dir("http");
    let url = sqlite_url(&dir);
    let server = Server::start(&url, &[]);
    let (status, content_type, body) =
        server.http("POST", "/v1/allocate", false, &allocate_body("direct"));
    assert_eq!((status, content_type.as_str()), (200, "application/json"), "{body}");
    let decision: Value = serde_json::from_str(&body).unwrap();
    assert_eq!(decision["task_id"], 8);
    let (status, content_type, body) = server.http("POST", "/v1/allocate", false, "{\"layout\": ");
    assert_eq!((status, content_type.as_str()), (400, "application/problem+json"), "{body}");
    let (status, health) = server.json("GET", "/healthz", false, "");
    assert_eq!(status, 200);
    assert_eq!(health["database"], "ok");
    let mut ids = vec![decision["decision_id"].as_str().unwrap().to_owned()];
    for _ in 0..20 {
        let (_, d) = server.json("POST", "/v1/allocate", false, &allocate_body("direct"));
        ids.push(d["decision_id"].as_str().unwrap().to_owned());
    }
    let (status, openapi) = server.json("GET", "/openapi.json", false, "");
    assert_eq!(status, 200);
    assert_eq!(openapi["openapi"], "3.1.0");
    assert!(server.stop().success());
    ids.sort();
    let logged = runtime().block_on(logged_decisions(&url));
    assert_eq!(logged.iter().map(|r| r.0.clone()).collect::<Vec<_>>(), ids);
    assert!(logged.iter().all(|r| r.1 == "direct:64x64" && r.2 == 8));
}

/// Layouts live in the database: a layout registered through one replica is used by another,
/// and survives a restart; a deleted one disappears everywhere.
fn layouts_are_shared_between_replicas(url: &str) {
    let ttl = ["--layout-ttl-secs", "0"];
    let a = Server::start(url, &ttl);
    let b = Server::start(url, &ttl);
    let (status, body) = a.json("PUT", "/v1/layouts/small", true, SMALL_MAP);
    assert_eq!(status, 201, "{body}");
    let (status, decision) = b.json("POST", "/v1/allocate", false, &allocate_body("small"));
    assert_eq!(status, 200, "{decision}");
    assert_eq!(decision["task_id"], 8);
    let (_, list) = b.json("GET", "/v1/layouts", false, "");
    assert!(list["layouts"].as_array().unwrap().iter().any(|l| l["name"] == "small"));
    assert!(a.stop().success());
    let a = Server::start(url, &ttl);
    let (status, got) = a.json("GET", "/v1/layouts/small", false, "");
    assert_eq!((status, got["grid"].clone()), (200, json!("...#.\n...#.\n...#.\n")));
    let (status, _) = a.json("DELETE", "/v1/layouts/small", true, "");
    assert_eq!(status, 204);
    let (status, problem) = b.json("POST", "/v1/allocate", false, &allocate_body("small"));
    assert_eq!(status, 422);
    assert!(problem["detail"].as_str().unwrap().starts_with("unknown layout 'small'"));
    assert!(a.stop().success());
    assert!(b.stop().success());
}

#[test]
fn sqlite_replicas_share_layouts() {
    let dir = temp_dir("replicas");
    layouts_are_shared_between_replicas(&sqlite_url(&dir));
}

/// A fresh PostgreSQL database on the server `DCMRTA_TEST_POSTGRES_URL` names, dropped with
/// the guard; `None` (and a SKIPPED line) without the variable.
fn fresh_postgres() -> Option<(String, DropDatabase)> {
    let Ok(base) = std::env::var("DCMRTA_TEST_POSTGRES_URL") else {
        println!("SKIPPED: DCMRTA_TEST_POSTGRES_URL not set");
        return None;
    };
    let name = format!("dcmrta_test_{}", uuid::Uuid::new_v4().simple());
    runtime().block_on(admin_sql(&base, &format!("CREATE DATABASE {name}")));
    let (prefix, _) = base.rsplit_once('/').expect("the URL names a database");
    let url = format!("{prefix}/{name}");
    Some((url, DropDatabase { base, name }))
}

/// The same against PostgreSQL, in a fresh database per run.
#[test]
fn postgres_replicas_share_layouts_and_log_decisions() {
    // Dropped on every exit, a failed assertion included.
    let Some((url, _guard)) = fresh_postgres() else { return };
    let rt = runtime();
    layouts_are_shared_between_replicas(&url);
    let server = Server::start(&url, &[]);
    for layout in ["B", "direct"] {
        let (status, d) = server.json("POST", "/v1/allocate", false, &allocate_body(layout));
        assert_eq!(status, 200, "{d}");
    }
    assert!(server.stop().success());
    let logged = rt.block_on(logged_decisions(&url));
    let layouts: Vec<&str> = logged.iter().map(|r| r.1.as_str()).collect();
    let mut expected = vec!["small", "B", "direct:64x64"];
    let mut got = layouts.clone();
    expected.sort_unstable();
    got.sort_unstable();
    assert_eq!(got, expected, "the replica test's decision and these two");
}

async fn admin_sql(base: &str, sql: &str) {
    sqlx::any::install_default_drivers();
    let pool = sqlx::AnyPool::connect(base).await.expect("DCMRTA_TEST_POSTGRES_URL connects");
    sqlx::query(sqlx::AssertSqlSafe(sql.to_owned())).execute(&pool).await.unwrap();
    pool.close().await;
}

struct DropDatabase {
    base: String,
    name: String,
}

impl Drop for DropDatabase {
    fn drop(&mut self) {
        let sql = format!("DROP DATABASE IF EXISTS {} WITH (FORCE)", self.name);
        runtime().block_on(admin_sql(&self.base, &sql));
    }
}

#[test]
fn websocket_pipelines_and_survives_bad_messages() {
    let dir = temp_dir("ws");
    let server = Server::start(&sqlite_url(&dir), &["--ws-window", "4"]);
    let url = format!("ws://{}/v1/ws", server.addr);
    let replies = runtime().block_on(async {
        let (mut socket, _) = tokio_tungstenite::connect_async(url).await.unwrap();
        let mut good: Value = serde_json::from_str(&allocate_body("direct")).unwrap();
        good["type"] = json!("allocate");
        for seq in 0..10u64 {
            let text = if seq == 3 {
                "not json".to_owned()
            } else {
                good["seq"] = json!(seq);
                good.to_string()
            };
            socket.send(tokio_tungstenite::tungstenite::Message::text(text)).await.unwrap();
        }
        let mut replies = Vec::new();
        while replies.len() < 10 {
            if let tokio_tungstenite::tungstenite::Message::Text(t) =
                socket.next().await.unwrap().unwrap()
            {
                replies.push(serde_json::from_str::<Value>(&t).unwrap());
            }
        }
        socket.close(None).await.unwrap();
        replies
    });
    let mut decided: Vec<u64> = replies
        .iter()
        .filter(|r| r["type"] == "decision")
        .map(|r| r["seq"].as_u64().unwrap())
        .collect();
    decided.sort_unstable();
    assert_eq!(decided, vec![0, 1, 2, 4, 5, 6, 7, 8, 9]);
    let error = replies.iter().find(|r| r["type"] == "error").unwrap();
    assert_eq!(error["problem"]["status"], 400);
    assert!(server.stop().success());
}

/// Limits come from `DCMRTA_*` variables when no flag is given.
#[test]
fn serve_takes_limits_from_the_environment() {
    let dir = temp_dir("env");
    let mut child = Command::new(env!("CARGO_BIN_EXE_dcmrta"))
        .args(["serve", "--database-url", &sqlite_url(&dir)])
        .env("DCMRTA_LISTEN", "127.0.0.1:0")
        .env("DCMRTA_MAX_ROBOTS", "1")
        .env_remove("DCMRTA_ADMIN_TOKEN")
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
    let addr = line.trim().strip_prefix("dcmrta serve: listening on http://").unwrap().to_owned();
    let server = Server { child, addr };
    let (status, problem) = server.json("POST", "/v1/allocate", false, &allocate_body("direct"));
    assert_eq!(status, 413, "{problem}");
    assert_eq!(problem["detail"], "2 robots, more than the limit of 1");
    let (status, problem) = server.json("PUT", "/v1/layouts/x", true, SMALL_MAP);
    assert_eq!(status, 401, "no admin token configured: {problem}");
    assert!(server.stop().success());
}

#[test]
fn serve_reports_an_unusable_database_and_exits_2() {
    let o = Command::new(env!("CARGO_BIN_EXE_dcmrta"))
        .args([
            "serve",
            "--listen",
            "127.0.0.1:0",
            "--database-url",
            "sqlite:///nonexistent-dir/x/db.sqlite",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("error: database sqlite:///nonexistent-dir/x/db.sqlite:"), "{err}");
}

#[test]
fn serve_print_openapi_is_the_committed_file() {
    let o = Command::new(env!("CARGO_BIN_EXE_dcmrta"))
        .args(["serve", "--print-openapi"])
        .output()
        .unwrap();
    assert!(o.status.success());
    let committed =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/openapi/openapi.json"))
            .unwrap();
    assert_eq!(
        String::from_utf8(o.stdout).unwrap(),
        committed,
        "regenerate: cargo run -p dcmrta -- serve --print-openapi > openapi/openapi.json"
    );
}

/// Issue 5: `dcmrta sim --server` drives the service over WebSocket, and for the same seed the
/// report equals the in-process run exactly (every deterministic policy and a learned one, grid
/// layouts with A* — a generated one too —, a direct layout, and continuous ORCA motion).
#[test]
fn sim_over_websocket_equals_in_process() {
    let dir = temp_dir("sim-parity");
    let server = Server::start(&sqlite_url(&dir), &[]);
    let url = format!("ws://{}/v1/ws", server.addr);
    let report = |args: &[&str]| -> Value {
        let o = Command::new(env!("CARGO_BIN_EXE_dcmrta")).args(args).output().unwrap();
        assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
        let mut v: Value = serde_json::from_slice(&o.stdout).unwrap();
        v.as_object_mut().unwrap().remove("wall_time_s");
        v
    };
    let cases: [&[&str]; 7] = [
        &["--layout", "A", "--nav", "astar", "--policy", "mpdm"],
        &["--layout", "gen:48x40", "--nav", "astar", "--policy", "rbts"],
        &["--layout", "E", "--nav", "astar", "--policy", "dcmrta/E"],
        &["--layout", "D", "--nav", "astar", "--policy", "rbts"],
        &["--layout", "B", "--nav", "astar", "--policy", "lookahead"],
        &["--layout", "direct:40x30", "--nav", "direct", "--policy", "rbts"],
        &["--layout", "C", "--nav", "orca", "--policy", "rbts"],
    ];
    for case in cases {
        let mut local = vec!["sim", "--json", "--robots", "12", "--tasks", "80", "--seed", "5"];
        local.extend_from_slice(case);
        let mut remote = local.clone();
        remote.extend(["--server", url.as_str()]);
        let (a, b) = (report(&local), report(&remote));
        assert_eq!(a, b, "{case:?}");
        assert_eq!(a["decisions"], 80);
    }
    // Combinations the service cannot answer are refused before the run.
    let o = Command::new(env!("CARGO_BIN_EXE_dcmrta"))
        .args(["sim", "--layout", "A", "--nav", "astar8", "--server", &url])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("cannot be served"));
    server.stop();
}

// ---- Issue 6: experiments across replicas, `dcmrta ab`, faults. ----

fn create_experiment(server: &Server, name: &str, unit: &str, min_outcomes: u64) {
    let body = json!({"name": name, "unit": unit, "min_outcomes": min_outcomes,
                      "arms": [{"policy": "mpdm", "weight": 1}, {"policy": "rbts", "weight": 1}]});
    let (status, reply) = server.json("POST", "/v1/experiments", true, &body.to_string());
    assert_eq!(status, 201, "{reply}");
}

/// `allocate_body` routed by `experiment` instead of a policy, for robot `free`.
fn experiment_request(experiment: &str, free: u64) -> String {
    let mut body: Value = serde_json::from_str(&allocate_body("direct")).unwrap();
    body.as_object_mut().unwrap().remove("policy");
    body["experiment"] = json!(experiment);
    body["free_robot"] = json!(free);
    body.to_string()
}

/// Issue 6: two replicas on one PostgreSQL database serve one experiment; outcomes are posted
/// to the other replica than the one that decided, at once (so the decision may still be in
/// the deciding replica's log buffer); both replicas report the same, complete numbers.
#[test]
fn postgres_replicas_report_one_experiment() {
    let Some((url, _guard)) = fresh_postgres() else { return };
    let a = Server::start(&url, &[]);
    let b = Server::start(&url, &[]);
    create_experiment(&a, "shared", "request", 5);
    let mut per_arm = std::collections::HashMap::new();
    for i in 0..40u64 {
        let (decider, reporter) = if i % 2 == 0 { (&a, &b) } else { (&b, &a) };
        let (status, d) =
            decider.json("POST", "/v1/allocate", false, &experiment_request("shared", 1));
        assert_eq!(status, 200, "{d}");
        let arm = d["arm"].as_str().unwrap().to_owned();
        let ttd = if arm == "mpdm" { 4.0 } else { 2.0 } + (i % 3) as f64;
        let path = format!("/v1/decisions/{}/outcome", d["decision_id"].as_str().unwrap());
        let (status, o) = reporter.json("POST", &path, false, &json!({"ttd": ttd}).to_string());
        assert_eq!(status, 201, "{o}");
        assert_eq!(o["arm"], arm.as_str());
        *per_arm.entry(arm).or_insert(0u64) += 1;
    }
    let (_, from_a) = a.json("GET", "/v1/experiments/shared/report", false, "");
    let (_, from_b) = b.json("GET", "/v1/experiments/shared/report", false, "");
    assert_eq!(from_a, from_b, "every replica reports from the one database");
    for arm in from_a["arms"].as_array().unwrap() {
        let n = per_arm[arm["policy"].as_str().unwrap()];
        assert_eq!(
            (arm["decisions"].as_u64(), arm["outcomes"].as_u64()),
            (Some(n), Some(n)),
            "{from_a}"
        );
    }
    assert!(
        from_a["verdict"].as_str().unwrap().starts_with("rbts has a lower (better) mean TTD"),
        "{from_a}"
    );
    assert!(a.stop().success());
    assert!(b.stop().success());
}

/// Issue 6: `dcmrta ab` runs the simulator under an experiment, reports one outcome per
/// decision and prints the report; a second run adds to the same experiment.
#[test]
fn ab_runs_an_experiment_end_to_end() {
    let dir = temp_dir("ab");
    let server = Server::start(&sqlite_url(&dir), &[]);
    create_experiment(&server, "e2e", "robot", 30);
    let ws = format!("ws://{}/v1/ws", server.addr);
    let ab = |extra: &[&str]| {
        let mut args = vec![
            "ab",
            "--server",
            ws.as_str(),
            "--experiment",
            "e2e",
            "--layout",
            "B",
            "--robots",
            "8",
            "--tasks",
            "120",
            "--seed",
            "2",
        ];
        args.extend_from_slice(extra);
        Command::new(env!("CARGO_BIN_EXE_dcmrta")).args(&args).output().unwrap()
    };
    let o = ab(&["--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        (v["run"]["decisions"].clone(), v["run"]["outcomes_reported"].clone()),
        (json!(120), json!(120))
    );
    let arms = v["report"]["arms"].as_array().unwrap();
    let total: u64 = arms.iter().map(|a| a["outcomes"].as_u64().unwrap()).sum();
    assert_eq!(total, 120, "{v}");
    for arm in arms {
        let run = v["run"]["arms"].as_array().unwrap().iter().find(|r| r["arm"] == arm["policy"]);
        let n = run.map_or(0, |r| r["decisions"].as_u64().unwrap());
        assert_eq!(arm["outcomes"].as_u64(), Some(n), "{v}");
        assert_eq!(arm["decisions"].as_u64(), Some(n), "{v}");
        if let Some(r) = run {
            let (a, b) = (arm["mean_ttd"].as_f64().unwrap(), r["mean_ttd"].as_f64().unwrap());
            assert!((a - b).abs() < 1e-9, "the report's mean is the run's: {a} vs {b}");
        }
    }
    let o = ab(&[]);
    let text = String::from_utf8(o.stdout).unwrap();
    assert!(o.status.success(), "{text}");
    assert!(text.contains("outcomes     120 reported"), "{text}");
    assert!(text.contains("verdict      "), "{text}");
    let (_, report) = server.json("GET", "/v1/experiments/e2e/report", false, "");
    let total: u64 =
        report["arms"].as_array().unwrap().iter().map(|a| a["outcomes"].as_u64().unwrap()).sum();
    assert_eq!(total, 240);
    let o = Command::new(env!("CARGO_BIN_EXE_dcmrta"))
        .args(["ab", "--server", &ws, "--experiment", "nope", "--tasks", "5"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no experiment named 'nope'"));
    assert!(server.stop().success());
}

/// A TCP proxy the test can cut: while down it closes every connection, open or new.
struct Proxy {
    addr: String,
    up: std::sync::Arc<std::sync::atomic::AtomicBool>,
    open: std::sync::Arc<std::sync::Mutex<Vec<TcpStream>>>,
}

impl Proxy {
    fn start(target: String) -> Proxy {
        use std::sync::atomic::Ordering;
        let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = listener.local_addr().unwrap().to_string();
        let up = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(true));
        let open = std::sync::Arc::new(std::sync::Mutex::new(Vec::<TcpStream>::new()));
        let (up2, open2) = (up.clone(), open.clone());
        std::thread::spawn(move || {
            for client in listener.incoming() {
                let Ok(client) = client else { continue };
                if !up2.load(Ordering::SeqCst) {
                    drop(client);
                    continue;
                }
                let Ok(server) = TcpStream::connect(&target) else { continue };
                let mut guard = open2.lock().unwrap();
                guard.push(client.try_clone().unwrap());
                guard.push(server.try_clone().unwrap());
                for (mut from, mut to) in
                    [(client.try_clone().unwrap(), server.try_clone().unwrap()), (server, client)]
                {
                    std::thread::spawn(move || {
                        let _ = std::io::copy(&mut from, &mut to);
                        let _ = to.shutdown(std::net::Shutdown::Both);
                    });
                }
            }
        });
        Proxy { addr, up, open }
    }

    fn cut(&self) {
        self.up.store(false, std::sync::atomic::Ordering::SeqCst);
        for s in self.open.lock().unwrap().drain(..) {
            let _ = s.shutdown(std::net::Shutdown::Both);
        }
    }

    fn restore(&self) {
        self.up.store(true, std::sync::atomic::Ordering::SeqCst);
    }
}

/// Issue 6: PostgreSQL goes away mid-run (a proxy between the service and the server is cut):
/// allocations keep answering, readiness says 503, the records wait in the buffer, and after
/// recovery every decision made during the outage is in the database.
#[test]
fn postgres_outage_buffers_decisions_until_recovery() {
    let Some((url, _guard)) = fresh_postgres() else { return };
    let rest = url.split_once("://").unwrap().1;
    let (userinfo, hostpath) = rest.split_once('@').unwrap();
    let (host, db) = hostpath.split_once('/').unwrap();
    let proxy = Proxy::start(host.to_owned());
    let proxied = format!("postgres://{userinfo}@{}/{db}", proxy.addr);
    let server = Server::start(&proxied, &[]);
    let mut ids = Vec::new();
    let decide = |ids: &mut Vec<String>| {
        let (status, d) = server.json("POST", "/v1/allocate", false, &allocate_body("direct"));
        assert_eq!(status, 200, "{d}");
        ids.push(d["decision_id"].as_str().unwrap().to_owned());
    };
    for _ in 0..5 {
        decide(&mut ids);
    }
    proxy.cut();
    for _ in 0..30 {
        decide(&mut ids);
    }
    let (status, problem) = server.json("GET", "/readyz", false, "");
    assert_eq!(status, 503, "{problem}");
    let (_, health) = server.json("GET", "/healthz", false, "");
    assert_eq!(health["database"], "unavailable");
    assert_eq!(health["decision_log"]["refused"], 0);
    proxy.restore();
    let mut health = Value::Null;
    for _ in 0..150 {
        health = server.json("GET", "/healthz", false, "").1;
        if health["decision_log"]["written"] == 35 {
            break;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    assert_eq!(health["decision_log"]["written"], 35, "{health}");
    assert!(health["decision_log"]["failed_attempts"].as_u64().unwrap() >= 1, "{health}");
    let (status, _) = server.json("GET", "/readyz", false, "");
    assert_eq!(status, 200);
    let (_, _, metrics) = server.http("GET", "/metrics", false, "");
    let errors = metrics.lines().find_map(|l| l.strip_prefix("dcmrta_db_errors_total ")).unwrap();
    assert!(errors.parse::<u64>().unwrap() >= 1, "{metrics}");
    assert!(server.stop().success());
    let mut logged: Vec<String> =
        runtime().block_on(logged_decisions(&url)).into_iter().map(|r| r.0).collect();
    logged.sort();
    ids.sort();
    assert_eq!(logged, ids);
}

/// Issue 6: SIGTERM while clients allocate and report outcomes: every acknowledged outcome is
/// in the database, and so is every decision that was answered.
#[test]
fn sigterm_under_load_loses_no_acknowledged_outcome() {
    let dir = temp_dir("sigterm-load");
    let url = sqlite_url(&dir);
    let server = Server::start(&url, &[]);
    create_experiment(&server, "load", "request", 30);
    let addr = server.addr.clone();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let workers: Vec<_> = (0..4)
        .map(|w| {
            let (addr, stop) = (addr.clone(), stop.clone());
            std::thread::spawn(move || {
                let (mut decided, mut acknowledged) = (Vec::new(), Vec::new());
                let mut i = 0u64;
                while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                    let Some((200, d)) = try_json(
                        &addr,
                        "POST",
                        "/v1/allocate",
                        &experiment_request("load", 1 + (i + w) % 2),
                    ) else {
                        break;
                    };
                    let id = d["decision_id"].as_str().unwrap().to_owned();
                    decided.push(id.clone());
                    let path = format!("/v1/decisions/{id}/outcome");
                    match try_json(&addr, "POST", &path, &json!({"ttd": i as f64}).to_string()) {
                        Some((201, _)) => acknowledged.push(id),
                        Some((status, body)) => panic!("outcome refused: {status} {body}"),
                        None => break,
                    }
                    i += 1;
                }
                (decided, acknowledged)
            })
        })
        .collect();
    std::thread::sleep(Duration::from_millis(700));
    assert!(server.stop().success());
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let (mut decided, mut acknowledged) = (Vec::new(), Vec::new());
    for w in workers {
        let (d, a) = w.join().unwrap();
        decided.extend(d);
        acknowledged.extend(a);
    }
    assert!(acknowledged.len() >= 10, "the load ran: {}", acknowledged.len());
    let rt = runtime();
    let mut logged: Vec<String> =
        rt.block_on(logged_decisions(&url)).into_iter().map(|r| r.0).collect();
    logged.sort();
    decided.sort();
    let missing: Vec<&String> =
        decided.iter().filter(|d| logged.binary_search(d).is_err()).collect();
    assert!(missing.is_empty(), "answered decisions not logged: {missing:?}");
    let outcomes: Vec<String> = rt.block_on(async {
        let pool = sqlx::AnyPool::connect(&url).await.unwrap();
        let rows = sqlx::query("SELECT decision_id FROM outcomes").fetch_all(&pool).await.unwrap();
        rows.iter().map(|r| r.get::<String, _>(0)).collect()
    });
    let missing: Vec<&String> = acknowledged.iter().filter(|a| !outcomes.contains(a)).collect();
    assert!(missing.is_empty(), "acknowledged outcomes lost: {missing:?}");
}

/// Issue 6: a bounded load run on loopback — four clients for five seconds, a quarter of the
/// requests with the learned policy — answers every request without a 5xx, drops no decision
/// record, and has every answered decision in the database after shutdown. Throughput and
/// latency are printed (this is a check, not a benchmark: `benches/service_load.sh` measures).
#[test]
fn load_run_has_no_5xx_and_drops_no_decision_record() {
    let dir = temp_dir("load");
    let url = sqlite_url(&dir);
    let server = Server::start(&url, &[]);
    let learned = allocate_body("direct").replace("\"mpdm\"", "\"dcmrta/Direct\"");
    let run_for = Duration::from_secs(5);
    let start = std::time::Instant::now();
    let workers: Vec<_> = (0..4)
        .map(|w| {
            let addr = server.addr.clone();
            let bodies = [allocate_body("direct"), learned.clone()];
            std::thread::spawn(move || {
                let (mut ids, mut latencies, mut statuses) = (Vec::new(), Vec::new(), Vec::new());
                let mut i = 0usize;
                while start.elapsed() < run_for {
                    let body = &bodies[usize::from((i + w).is_multiple_of(4))];
                    let t = std::time::Instant::now();
                    let (status, d) =
                        try_json(&addr, "POST", "/v1/allocate", body).expect("the server answers");
                    latencies.push(t.elapsed());
                    statuses.push(status);
                    if status == 200 {
                        ids.push(d["decision_id"].as_str().unwrap().to_owned());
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
    let (_, health) = server.json("GET", "/healthz", false, "");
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
    assert_eq!(health["decision_log"]["refused"], 0, "{health}");
    let mut logged: Vec<String> =
        runtime().block_on(logged_decisions(&url)).into_iter().map(|r| r.0).collect();
    logged.sort();
    ids.sort();
    assert_eq!(logged, ids, "every answered decision is in the database");
}

/// One request, or `None` when the server is gone (refused, reset or closed early).
fn try_json(addr: &str, method: &str, path: &str, body: &str) -> Option<(u16, Value)> {
    let mut stream = TcpStream::connect(addr).ok()?;
    stream.set_read_timeout(Some(Duration::from_secs(30))).ok()?;
    write!(
        stream,
        "{method} {path} HTTP/1.1\r\nHost: {}\r\nConnection: close\r\n\
         Content-Type: application/json\r\nContent-Length: {}\r\n\r\n{body}",
        addr,
        body.len()
    )
    .ok()?;
    let mut raw = String::new();
    stream.read_to_string(&mut raw).ok()?;
    let (head, body) = raw.split_once("\r\n\r\n")?;
    let status = head.split(' ').nth(1)?.parse().ok()?;
    Some((status, serde_json::from_str(body).unwrap_or(Value::Null)))
}

/// Issue 6: every admin endpoint refuses missing, malformed and wrong tokens over the wire,
/// and the token never appears in the service's logs.
#[test]
fn admin_endpoints_refuse_bad_tokens() {
    let dir = temp_dir("auth");
    let mut child = Command::new(env!("CARGO_BIN_EXE_dcmrta"))
        .args(["serve", "--listen", "127.0.0.1:0", "--database-url", &sqlite_url(&dir)])
        .env("DCMRTA_ADMIN_TOKEN", TOKEN)
        .env("RUST_LOG", "debug")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
    let addr = line.trim().strip_prefix("dcmrta serve: listening on http://").unwrap().to_owned();
    let mut stderr = child.stderr.take().unwrap();
    let server = Server { child, addr };
    let experiment =
        json!({"name": "x", "unit": "robot", "arms": [{"policy": "mpdm"}, {"policy": "rbts"}]})
            .to_string();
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
            let mut stream = TcpStream::connect(&server.addr).unwrap();
            write!(
                stream,
                "{method} {path} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n{h}\
                   Content-Type: application/json\r\nContent-Length: {}\r\n\r\n{body}",
                body.len()
            )
            .unwrap();
            let mut raw = String::new();
            stream.read_to_string(&mut raw).unwrap();
            assert!(raw.starts_with("HTTP/1.1 401"), "{method} {path} with {h:?}: {raw}");
            assert!(raw.contains("application/problem+json"), "{raw}");
        }
    }
    let (status, _) = server.json("POST", "/v1/experiments", true, &experiment);
    assert_eq!(status, 201);
    assert!(server.stop().success());
    let mut logs = String::new();
    stderr.read_to_string(&mut logs).unwrap();
    assert!(logs.contains("request"), "debug request logs are written: {logs}");
    assert!(!logs.contains(TOKEN), "the admin token leaked into the logs: {logs}");
}

/// Issue 6: over a real socket, binary and garbage frames get error answers, an oversize
/// message ends only its own connection, and the server keeps serving.
#[test]
fn websocket_garbage_and_oversize_frames_do_not_hurt_the_server() {
    use tokio_tungstenite::tungstenite::Message;
    let dir = temp_dir("ws-garbage");
    let server = Server::start(&sqlite_url(&dir), &["--max-body-bytes", "65536"]);
    let url = format!("ws://{}/v1/ws", server.addr);
    runtime().block_on(async {
        let (mut socket, _) = tokio_tungstenite::connect_async(&url).await.unwrap();
        socket.send(Message::binary(vec![0xff, 0, 1])).await.unwrap();
        socket.send(Message::text("\u{0}{{{{ ✗")).await.unwrap();
        let mut errors = 0;
        while errors < 2 {
            if let Message::Text(t) = socket.next().await.unwrap().unwrap() {
                let v: Value = serde_json::from_str(&t).unwrap();
                assert_eq!(v["type"], "error", "{v}");
                assert!(v["problem"]["status"].as_u64().unwrap() < 500, "{v}");
                errors += 1;
            }
        }
        // Over the 64 KiB limit: the server ends this connection (no answer, no crash).
        let _ = socket.send(Message::text("x".repeat(200_000))).await;
        let ended = loop {
            match socket.next().await {
                None | Some(Err(_)) | Some(Ok(Message::Close(_))) => break true,
                Some(Ok(_)) => {}
            }
        };
        assert!(ended);
    });
    let (status, d) = server.json("POST", "/v1/allocate", false, &allocate_body("direct"));
    assert_eq!(status, 200, "{d}");
    assert!(server.stop().success());
}

/// Issue 5: SIGTERM with a WebSocket open — the client's answers all arrive, then a close
/// frame with 1001 (going away), and the server exits well before `--drain-secs`, with every
/// answered decision in the database.
#[test]
fn sigterm_drains_open_websockets() {
    use tokio_tungstenite::tungstenite::Message;
    use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;
    let dir = temp_dir("ws-drain");
    let url = sqlite_url(&dir);
    let server = Server::start(&url, &["--drain-secs", "30"]);
    let pid = server.child.id().to_string();
    let ws_url = format!("ws://{}/v1/ws", server.addr);
    let (decided, close) = runtime().block_on(async {
        let (mut socket, _) = tokio_tungstenite::connect_async(ws_url).await.unwrap();
        let mut good: Value = serde_json::from_str(&allocate_body("direct")).unwrap();
        good["type"] = json!("allocate");
        let mut decided = Vec::new();
        for seq in 0..5u64 {
            good["seq"] = json!(seq);
            socket.send(Message::text(good.to_string())).await.unwrap();
            if let Message::Text(t) = socket.next().await.unwrap().unwrap() {
                let reply: Value = serde_json::from_str(&t).unwrap();
                decided.push(reply["decision_id"].as_str().unwrap().to_owned());
            }
        }
        assert!(Command::new("kill").args(["-TERM", &pid]).status().unwrap().success());
        let close = loop {
            match tokio::time::timeout(Duration::from_secs(10), socket.next()).await {
                Ok(Some(Ok(Message::Close(frame)))) => break frame,
                Ok(Some(Ok(_))) => {}
                other => panic!("no close frame: {other:?}"),
            }
        };
        (decided, close)
    });
    let close = close.expect("a close frame with a code");
    assert_eq!(close.code, CloseCode::Away, "{close:?}");
    let started = std::time::Instant::now();
    let status = {
        let mut server = server;
        let status = server.child.wait().unwrap();
        std::mem::forget(server);
        status
    };
    assert!(status.success(), "{status}");
    assert!(started.elapsed() < Duration::from_secs(10), "exit took {:?}", started.elapsed());
    let mut logged: Vec<String> =
        runtime().block_on(logged_decisions(&url)).into_iter().map(|r| r.0).collect();
    logged.sort();
    let mut decided = decided;
    decided.sort();
    assert_eq!(logged, decided);
}

/// Issue 5: with `--client-token`, `dcmrta sim --server` needs `--token`; with it the run
/// equals the in-process one.
#[test]
fn client_token_is_required_and_accepted_end_to_end() {
    let dir = temp_dir("client-token");
    let server = Server::start(&sqlite_url(&dir), &["--client-token", "fleet-secret"]);
    let (status, _, body) = server.http("POST", "/v1/allocate", false, &allocate_body("direct"));
    assert_eq!(status, 401, "{body}");
    let ws = format!("ws://{}/v1/ws", server.addr);
    let run = ["sim", "--layout", "A", "--robots", "4", "--tasks", "30", "--json", "--seed", "3"];
    let refused = Command::new(env!("CARGO_BIN_EXE_dcmrta"))
        .args(run)
        .args(["--server", &ws])
        .env_remove("DCMRTA_TOKEN")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&refused.stderr);
    assert_eq!(refused.status.code(), Some(2), "{err}");
    assert!(err.contains("requires the client token") && err.contains("--token"), "{err}");
    let remote = Command::new(env!("CARGO_BIN_EXE_dcmrta"))
        .args(run)
        .args(["--server", &ws, "--token", "fleet-secret"])
        .output()
        .unwrap();
    assert!(remote.status.success(), "{}", String::from_utf8_lossy(&remote.stderr));
    let local = Command::new(env!("CARGO_BIN_EXE_dcmrta")).args(run).output().unwrap();
    let strip = |o: &std::process::Output| {
        let mut v: Value = serde_json::from_slice(&o.stdout).unwrap();
        v.as_object_mut().unwrap().remove("wall_time_s");
        v
    };
    assert_eq!(strip(&remote)["ttd"], strip(&local)["ttd"]);
    assert!(server.stop().success());
}

/// Issue 5: the API page renders in a browser that can reach nothing but the service: the
/// operations of the description appear.
#[test]
fn api_page_renders_offline_in_chromium() {
    let Some(dom) = super::replay::with_chromium(|bin, work| {
        let dir = temp_dir("docs");
        let server = Server::start(&sqlite_url(&dir), &[]);
        let url = format!("http://{}/docs/", server.addr);
        let dom = super::replay::run_chromium(
            bin,
            work,
            &[
                "--virtual-time-budget=10000".into(),
                // Every host name but the service's fails to resolve: no CDN can be used.
                "--host-resolver-rules=MAP * ~NOTFOUND , EXCLUDE 127.0.0.1".into(),
                "--dump-dom".into(),
                url,
            ],
        );
        assert!(server.stop().success());
        dom
    }) else {
        return;
    };
    for path in ["/v1/allocate", "/v1/ws", "/v1/experiments/{name}/report", "/healthz"] {
        assert!(dom.contains(&format!("data-path=\"{path}\"")), "{path} not on the page");
    }
    assert!(dom.contains("dcmrta allocation service"), "no title on the page");
}

// ---- Slow and surplus clients: timeouts and limits of the accept loop. ----

/// Reads one HTTP/1.1 response (head and `Content-Length` body) from a keep-alive connection;
/// returns the status line's code, the head in lower case and the body.
fn read_response(stream: &mut TcpStream) -> (u16, String, String) {
    let mut raw = Vec::new();
    let mut byte = [0u8; 1];
    while !raw.ends_with(b"\r\n\r\n") {
        assert_eq!(stream.read(&mut byte).unwrap(), 1, "the connection closed mid-head: {raw:?}");
        raw.push(byte[0]);
    }
    let head = String::from_utf8(raw).unwrap().to_ascii_lowercase();
    let length: usize = head
        .lines()
        .find_map(|l| l.strip_prefix("content-length: "))
        .map_or(0, |v| v.trim().parse().unwrap());
    let mut body = vec![0u8; length];
    stream.read_exact(&mut body).unwrap();
    let status = head.split(' ').nth(1).unwrap().parse().unwrap();
    (status, head, String::from_utf8(body).unwrap())
}

/// Waits until the server closes `stream` or `deadline` passes; returns what was read before
/// the close, or `None` if the connection is still open at the deadline.
fn read_until_closed(stream: &mut TcpStream, deadline: std::time::Instant) -> Option<Vec<u8>> {
    let mut got = Vec::new();
    let mut buf = [0u8; 4096];
    loop {
        let left = deadline.saturating_duration_since(std::time::Instant::now());
        if left.is_zero() {
            return None;
        }
        stream.set_read_timeout(Some(left)).unwrap();
        match stream.read(&mut buf) {
            Ok(0) => return Some(got),
            Ok(n) => got.extend_from_slice(&buf[..n]),
            Err(e) if e.kind() == std::io::ErrorKind::ConnectionReset => return Some(got),
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                return None;
            }
            Err(e) => panic!("read failed: {e}"),
        }
    }
}

/// `/healthz` on a new connection, answered within `within` (the read timeout).
fn healthz_within(addr: &str, within: Duration) -> u16 {
    let mut stream = TcpStream::connect(addr).unwrap();
    stream.set_read_timeout(Some(within)).unwrap();
    write!(stream, "GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n").unwrap();
    read_response(&mut stream).0
}

/// 200 connections stalled in their request head and 100 stalled in a body announced as 10^12
/// bytes (10 sent): `/healthz` answers throughout, every stalled connection is closed by the
/// server — the first without an answer, the second with a 408 problem — no earlier than the
/// timeout and within it plus a generous margin.
#[test]
fn stalled_heads_and_bodies_are_cut_off_while_the_server_keeps_answering() {
    let dir = temp_dir("slow-clients");
    let timeout = Duration::from_millis(500);
    let server = Server::start(
        &sqlite_url(&dir),
        &["--header-timeout-ms", "500", "--body-timeout-ms", "500", "--max-connections", "330"],
    );
    let (heads, bodies) = (200, 100);
    let mut stalled = Vec::new();
    for i in 0..heads + bodies {
        let mut stream = TcpStream::connect(&server.addr).unwrap();
        let opened = std::time::Instant::now();
        if i < heads {
            write!(stream, "GET /healthz HTTP/1.1\r\nHost: x\r\n").unwrap();
        } else {
            write!(
                stream,
                "POST /v1/allocate HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n\
                 Content-Length: 1000000000000\r\n\r\n{{\"layout\":"
            )
            .unwrap();
        }
        stalled.push((stream, opened, i < heads));
    }
    for _ in 0..3 {
        assert_eq!(healthz_within(&server.addr, Duration::from_secs(2)), 200);
        std::thread::sleep(Duration::from_millis(150));
    }
    let margin = Duration::from_secs(4);
    let mut slowest = Duration::ZERO;
    for (n, (mut stream, opened, head)) in stalled.into_iter().enumerate() {
        let got = read_until_closed(&mut stream, opened + timeout + margin).unwrap_or_else(|| {
            panic!("connection {n} still open {:?} after opening", timeout + margin)
        });
        let took = opened.elapsed();
        assert!(
            took >= timeout - Duration::from_millis(50),
            "connection {n} closed after {took:?}"
        );
        slowest = slowest.max(took);
        let text = String::from_utf8_lossy(&got);
        if head {
            assert!(got.is_empty(), "a stalled head is closed without an answer: {text}");
        } else {
            assert!(text.starts_with("HTTP/1.1 408 "), "connection {n}: {text}");
            assert!(text.contains("application/problem+json"), "{text}");
            assert!(text.contains("problems/body-timeout"), "{text}");
        }
    }
    println!(
        "the last of {} stalled connections was seen closed {slowest:?} after opening",
        heads + bodies
    );
    assert_eq!(healthz_within(&server.addr, Duration::from_secs(2)), 200);
    assert!(server.stop().success());
}

/// The header-read timeout also bounds the idle time of a keep-alive connection: requests on
/// one connection are answered while the gaps stay under it, and the connection is closed
/// that long after its last response.
#[test]
fn an_idle_keep_alive_connection_is_closed_after_the_header_timeout() {
    let dir = temp_dir("keep-alive");
    let timeout = Duration::from_millis(1500);
    let server = Server::start(&sqlite_url(&dir), &["--header-timeout-ms", "1500"]);
    let mut stream = TcpStream::connect(&server.addr).unwrap();
    stream.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    for _ in 0..3 {
        write!(stream, "GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n").unwrap();
        let (status, head, _) = read_response(&mut stream);
        assert_eq!(status, 200, "{head}");
        std::thread::sleep(Duration::from_millis(300));
    }
    write!(stream, "GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n").unwrap();
    assert_eq!(read_response(&mut stream).0, 200);
    let answered = std::time::Instant::now();
    let got = read_until_closed(&mut stream, answered + timeout + Duration::from_secs(4))
        .expect("the idle connection is closed");
    let idle = answered.elapsed();
    assert!(got.is_empty(), "closed without an answer: {}", String::from_utf8_lossy(&got));
    assert!(idle >= timeout - Duration::from_millis(50), "closed after only {idle:?}");
    println!("an idle keep-alive connection was closed {idle:?} after its last response");
    assert!(server.stop().success());
}

/// With `--max-connections 4` and four connections open, a fifth is answered at once with a
/// 503 problem and closed; the four are still served, and once they close the server accepts
/// again.
#[test]
fn a_connection_beyond_the_limit_gets_503_and_the_server_recovers() {
    let dir = temp_dir("max-connections");
    let server = Server::start(&sqlite_url(&dir), &["--max-connections", "4"]);
    let mut held: Vec<TcpStream> =
        (0..4).map(|_| TcpStream::connect(&server.addr).unwrap()).collect();
    // The fifth: the answer comes without a request (none is read), then the close.
    let mut extra = TcpStream::connect(&server.addr).unwrap();
    let got = read_until_closed(&mut extra, std::time::Instant::now() + Duration::from_secs(5))
        .expect("the surplus connection is closed at once");
    let text = String::from_utf8(got).unwrap();
    let (head, body) = text.split_once("\r\n\r\n").unwrap();
    assert!(head.starts_with("HTTP/1.1 503 Service Unavailable\r\n"), "{head}");
    for line in ["content-type: application/problem+json", "retry-after: 1", "connection: close"] {
        assert!(head.lines().any(|l| l == line), "no {line:?} in {head}");
    }
    let problem: Value = serde_json::from_str(body).unwrap();
    assert_eq!(problem["type"], "/problems/too-many-connections", "{problem}");
    assert_eq!(problem["status"], 503);
    // The connections already open are served.
    write!(held[0], "GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n").unwrap();
    held[0].set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    assert_eq!(read_response(&mut held[0]).0, 200);
    drop(held);
    // The server notices the closes on its own time: bounded retries.
    let mut status = None;
    for _ in 0..50 {
        status = try_json(&server.addr, "GET", "/healthz", "").map(|(s, _)| s);
        if status == Some(200) {
            break;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    assert_eq!(status, Some(200), "the server accepts again once connections close");
    assert!(server.stop().success());
}

/// With `--max-ws-sessions 2`, a third upgrade is answered 503 (`too-many-sessions`) without
/// upgrading; once a session closes, a new one is accepted.
#[test]
fn a_websocket_session_beyond_the_limit_gets_503() {
    use tokio_tungstenite::tungstenite::Error as WsError;
    let dir = temp_dir("max-ws");
    let server = Server::start(&sqlite_url(&dir), &["--max-ws-sessions", "2"]);
    let url = format!("ws://{}/v1/ws", server.addr);
    runtime().block_on(async {
        let (mut first, _) = tokio_tungstenite::connect_async(&url).await.unwrap();
        let (_second, _) = tokio_tungstenite::connect_async(&url).await.unwrap();
        let refused = tokio_tungstenite::connect_async(&url).await;
        let Err(WsError::Http(response)) = refused else {
            panic!("the third upgrade was not refused: {refused:?}");
        };
        assert_eq!(response.status().as_u16(), 503);
        assert_eq!(response.headers()["content-type"], "application/problem+json");
        assert_eq!(response.headers()["retry-after"], "1");
        let problem: Value = serde_json::from_slice(response.body().as_deref().unwrap()).unwrap();
        assert_eq!(problem["type"], "/problems/too-many-sessions", "{problem}");
        first.close(None).await.unwrap();
        while let Some(Ok(_)) = first.next().await {}
        let mut reopened = None;
        for _ in 0..50 {
            if let Ok((socket, _)) = tokio_tungstenite::connect_async(&url).await {
                reopened = Some(socket);
                break;
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        assert!(reopened.is_some(), "a session is accepted again after one closed");
    });
    assert!(server.stop().success());
}
