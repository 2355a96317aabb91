//! `dcmrta serve` as an operator runs it: a real server on a random port with a fresh SQLite
//! file per test (or a fresh PostgreSQL database when `DCMRTA_TEST_POSTGRES_URL` is set),
//! talked to over HTTP and WebSocket, stopped with SIGTERM.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::Duration;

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

/// The same against PostgreSQL, in a fresh database per run.
#[test]
fn postgres_replicas_share_layouts_and_log_decisions() {
    let Ok(base) = std::env::var("DCMRTA_TEST_POSTGRES_URL") else {
        println!("SKIPPED: DCMRTA_TEST_POSTGRES_URL not set");
        return;
    };
    let name = format!("dcmrta_test_{}", uuid::Uuid::new_v4().simple());
    let rt = runtime();
    rt.block_on(admin_sql(&base, &format!("CREATE DATABASE {name}")));
    // Dropped on every exit, a failed assertion included.
    let _guard = DropDatabase { base: base.clone(), name: name.clone() };
    let (prefix, _) = base.rsplit_once('/').expect("the URL names a database");
    let url = format!("{prefix}/{name}");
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
        "regenerate: cargo run -- serve --print-openapi > openapi/openapi.json"
    );
}

/// Issue 5: `dcmrta sim --server` drives the service over WebSocket, and for the same seed the
/// report equals the in-process run exactly (every deterministic policy, a grid layout with
/// A*, a direct layout, and continuous ORCA motion).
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
    let cases: [&[&str]; 5] = [
        &["--layout", "A", "--nav", "astar", "--policy", "mpdm"],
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
