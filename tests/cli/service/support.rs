//! What the `dcmrta serve` tests share: one way to start a server process and stop it, one raw
//! HTTP/1.1 client (a request per connection, or a response read off a kept-alive one), the
//! database helpers (SQLite files, the shared PostgreSQL scaffolding, the logged decisions)
//! and the typed request bodies the tests start from.

use std::fmt;
use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use dcmrta_api::{AllocateBody, Arm, NewExperiment, Point, Problem, RobotBody, TaskBody, Unit};
use serde::Serialize;
use serde::de::DeserializeOwned;
use sqlx::Row;

// The PostgreSQL scaffolding the service's unit tests share.
#[path = "../../support/postgres.rs"]
mod postgres;
pub use postgres::TestDatabase;

// Starting a server process, as the benches do.
#[path = "../../support/serve.rs"]
mod serve;

/// The admin token every server is started with.
pub const TOKEN: &str = "integration-token";

/// A 5×3 MovingAI map whose main area is the left 3×3 block.
pub const SMALL_MAP: &str = "type octile\nheight 3\nwidth 5\nmap\n...@.\n...@.\n...@.\n";

/// A fresh directory for one test.
pub fn temp_dir(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dcmrta-serve-{}-{test}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A SQLite file in `dir`, created by the server.
pub fn sqlite_url(dir: &Path) -> String {
    format!("sqlite://{}?mode=rwc", dir.join("dcmrta.db").display())
}

/// A runtime for the async clients (WebSocket, sqlx) of a plain test.
pub fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap()
}

/// The decision log's rows in the database of `url`: id, layout and task id, by id.
pub fn logged_decisions(url: &str) -> Vec<(String, String, i64)> {
    runtime().block_on(async {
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
    })
}

/// The ids of the logged decisions in the database of `url`, sorted.
pub fn logged_ids(url: &str) -> Vec<String> {
    logged_decisions(url).into_iter().map(|r| r.0).collect()
}

/// A `dcmrta serve` process.
pub struct Server {
    pub child: Child,
    /// `host:port` it listens on.
    pub addr: String,
}

impl Server {
    /// `dcmrta serve` on a random port over `database_url`, with `extra` flags and the admin
    /// token [`TOKEN`]; its standard error is the test's.
    pub fn command(database_url: &str, extra: &[&str]) -> Command {
        let mut command = Command::new(env!("CARGO_BIN_EXE_dcmrta"));
        command
            .args(["serve", "--listen", "127.0.0.1:0", "--database-url", database_url])
            .args(extra)
            .env("DCMRTA_ADMIN_TOKEN", TOKEN)
            .stderr(Stdio::inherit());
        command
    }

    /// Starts `command` (a `dcmrta serve`) and reads the address it prints first.
    pub fn spawn(command: Command) -> Server {
        let (child, addr) = serve::spawn(command);
        Server { child, addr }
    }

    /// [`Server::command`], started.
    pub fn start(database_url: &str, extra: &[&str]) -> Server {
        Server::spawn(Server::command(database_url, extra))
    }

    /// The WebSocket URL of the server.
    pub fn ws_url(&self) -> String {
        format!("ws://{}/v1/ws", self.addr)
    }

    /// One request on a connection of its own, with the admin token if `auth`.
    pub fn http(&self, method: &str, path: &str, auth: bool, body: &str) -> Response {
        let auth = if auth { format!("Authorization: Bearer {TOKEN}\r\n") } else { String::new() };
        try_request(&self.addr, method, path, &auth, body)
            .unwrap_or_else(|| panic!("{method} {path}: the server did not answer"))
    }

    /// `GET path` without a token.
    pub fn get(&self, path: &str) -> Response {
        self.http("GET", path, false, "")
    }

    /// `POST path` with `body` as JSON, without a token.
    pub fn post(&self, path: &str, body: &impl Serialize) -> Response {
        self.http("POST", path, false, &serde_json::to_string(body).unwrap())
    }

    /// `POST path` with `body` as JSON and the admin token.
    pub fn post_admin(&self, path: &str, body: &impl Serialize) -> Response {
        self.http("POST", path, true, &serde_json::to_string(body).unwrap())
    }

    /// Sends `signal` (`TERM`, `KILL`) to the process.
    pub fn signal(&self, signal: &str) {
        let pid = self.child.id().to_string();
        let sent = Command::new("kill").args([&format!("-{signal}"), &pid]).status().unwrap();
        assert!(sent.success(), "kill -{signal} {pid}");
    }

    /// Waits for the process to end.
    pub fn wait(mut self) -> ExitStatus {
        self.child.wait().unwrap()
    }

    /// SIGTERM, then waits for the process to end.
    pub fn stop(self) -> ExitStatus {
        self.signal("TERM");
        self.wait()
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        // Only of use when a test fails before `stop`; `kill` on an exited child is harmless.
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// An HTTP/1.1 response: status, head (status line and headers) and body.
pub struct Response {
    pub status: u16,
    pub head: String,
    pub body: String,
}

impl Response {
    /// `head` and `body` as read off the wire; `None` when the head has no status.
    fn new(head: &str, body: String) -> Option<Response> {
        let status = head.split(' ').nth(1)?.parse().ok()?;
        Some(Response { status, head: head.to_owned(), body })
    }

    /// The value of header `name` (any case), if present.
    pub fn header(&self, name: &str) -> Option<&str> {
        self.head.lines().skip(1).find_map(|l| {
            let (n, v) = l.split_once(':')?;
            n.eq_ignore_ascii_case(name).then(|| v.trim())
        })
    }

    /// The content type, or "" without one.
    pub fn content_type(&self) -> &str {
        self.header("content-type").unwrap_or_default()
    }

    /// The body as `T`; panics with the response when it is not one.
    pub fn json<T: DeserializeOwned>(&self) -> T {
        serde_json::from_str(&self.body)
            .unwrap_or_else(|e| panic!("{self}: not a {}: {e}", std::any::type_name::<T>()))
    }

    /// The body as problem details.
    pub fn problem(&self) -> Problem {
        self.json()
    }
}

impl fmt::Display for Response {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} {}", self.status, self.body)
    }
}

/// Sends `request` (a whole HTTP/1.1 request that asks for `Connection: close`) on a new
/// connection to `addr` and reads the response to the close, waiting at most `timeout` for
/// each read; `None` when the server is gone (refused, reset or closed early).
pub fn exchange(addr: &str, request: &str, timeout: Duration) -> Option<Response> {
    let mut stream = TcpStream::connect(addr).ok()?;
    stream.set_read_timeout(Some(timeout)).ok()?;
    stream.write_all(request.as_bytes()).ok()?;
    let mut raw = String::new();
    stream.read_to_string(&mut raw).ok()?;
    let (head, body) = raw.split_once("\r\n\r\n")?;
    Response::new(head, body.to_owned())
}

/// `method path` with a JSON `body` and the extra header lines `headers` (each ending in
/// `\r\n`) on a connection of its own; `None` when the server is gone.
pub fn try_request(
    addr: &str,
    method: &str,
    path: &str,
    headers: &str,
    body: &str,
) -> Option<Response> {
    let request = format!(
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\
         Content-Type: application/json\r\n{headers}Content-Length: {}\r\n\r\n{body}",
        body.len()
    );
    exchange(addr, &request, Duration::from_secs(30))
}

/// Reads one response (head and `Content-Length` body) from a kept-alive connection.
pub fn read_response(stream: &mut TcpStream) -> Response {
    let mut raw = Vec::new();
    let mut byte = [0u8; 1];
    while !raw.ends_with(b"\r\n\r\n") {
        assert_eq!(stream.read(&mut byte).unwrap(), 1, "the connection closed mid-head: {raw:?}");
        raw.push(byte[0]);
    }
    let head = String::from_utf8(raw).unwrap();
    let head = head.trim_end();
    let mut response = Response::new(head, String::new()).expect("a status line");
    let length: usize = response.header("content-length").map_or(0, |v| v.parse().unwrap());
    let mut body = vec![0u8; length];
    stream.read_exact(&mut body).unwrap();
    response.body = String::from_utf8(body).unwrap();
    response
}

/// Waits until the server closes `stream` or `deadline` passes; returns what was read before
/// the close, or `None` if the connection is still open at the deadline.
pub fn read_until_closed(stream: &mut TcpStream, deadline: Instant) -> Option<Vec<u8>> {
    let mut got = Vec::new();
    let mut buf = [0u8; 4096];
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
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

/// A robot at (`x`, `y`) with `remaining_time` seconds of work left.
pub fn robot(id: u64, (x, y): (u32, u32), remaining_time: f64) -> RobotBody {
    RobotBody { id, position: Point { x, y }, remaining_time, destination: None }
}

/// A task from `origin` to `destination`.
pub fn task(id: u64, (ox, oy): (u32, u32), (dx, dy): (u32, u32)) -> TaskBody {
    TaskBody { id, origin: Point { x: ox, y: oy }, destination: Point { x: dx, y: dy } }
}

/// An MPDM request on `layout`: robot 1 at (0, 0) is free, task 8's pickup is next to it.
pub fn allocate_body(layout: &str) -> AllocateBody {
    AllocateBody {
        layout: layout.to_owned(),
        width: None,
        height: None,
        robots: vec![robot(1, (0, 0), 0.0), robot(2, (2, 2), 3.5)],
        queue: vec![task(7, (2, 1), (0, 2)), task(8, (1, 0), (2, 2))],
        free_robot: 1,
        policy: Some("mpdm".to_owned()),
        experiment: None,
        fleet: None,
        time_s: None,
        seed: None,
    }
}

/// [`allocate_body`] on `direct` routed by `experiment` instead of a policy, for robot `free`.
pub fn experiment_request(experiment: &str, free: u64) -> AllocateBody {
    AllocateBody {
        policy: None,
        experiment: Some(experiment.to_owned()),
        free_robot: free,
        ..allocate_body("direct")
    }
}

/// The experiment `name`: mpdm against rbts, weight 1 each.
pub fn two_arms(name: &str, unit: Unit) -> NewExperiment {
    NewExperiment {
        name: name.to_owned(),
        arms: ["mpdm", "rbts"].map(|p| Arm { policy: p.to_owned(), weight: 1 }).to_vec(),
        unit,
        window_s: (unit == Unit::Switchback).then_some(600.0),
        burn_in_s: None,
        planned_units: None,
        allow_interference: unit.interferes(),
        starts_at_ms: None,
        stops_at_ms: None,
        min_outcomes: None,
    }
}

/// Creates [`two_arms`] `name` with `min_outcomes` on `server`.
pub fn create_experiment(server: &Server, name: &str, unit: Unit, min_outcomes: u64) {
    let experiment = NewExperiment { min_outcomes: Some(min_outcomes), ..two_arms(name, unit) };
    let r = server.post_admin("/v1/experiments", &experiment);
    assert_eq!(r.status, 201, "{r}");
}
