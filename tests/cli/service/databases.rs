//! The database behind the service: layouts shared by replicas and kept across restarts, the
//! decision log in PostgreSQL, and a PostgreSQL outage buffered until recovery.

use std::net::TcpStream;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use dcmrta_api::{Decision, Health, LayoutDetail, LayoutList};

use super::support::*;

/// Layouts live in the database: a layout registered through one replica is used by another,
/// and survives a restart; a deleted one disappears everywhere.
fn layouts_are_shared_between_replicas(url: &str) {
    let ttl = ["--layout-ttl-secs", "0"];
    let a = Server::start(url, &ttl);
    let b = Server::start(url, &ttl);
    let r = a.http("PUT", "/v1/layouts/small", true, SMALL_MAP);
    assert_eq!(r.status, 201, "{r}");
    let r = b.post("/v1/allocate", &allocate_body("small"));
    assert_eq!(r.status, 200, "{r}");
    assert_eq!(r.json::<Decision>().task_id, 8);
    let list: LayoutList = b.get("/v1/layouts").json();
    assert!(list.layouts.iter().any(|l| l.name == "small"));
    assert!(a.stop().success());
    let a = Server::start(url, &ttl);
    let r = a.get("/v1/layouts/small");
    assert_eq!((r.status, r.json::<LayoutDetail>().grid.as_str()), (200, "...#.\n...#.\n...#.\n"));
    let r = a.http("DELETE", "/v1/layouts/small", true, "");
    assert_eq!(r.status, 204);
    let r = b.post("/v1/allocate", &allocate_body("small"));
    assert_eq!(r.status, 422);
    assert!(r.problem().detail.starts_with("unknown layout 'small'"));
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
    // Dropped on every exit, a failed assertion included.
    let Some(database) = TestDatabase::create() else { return };
    let url = database.url();
    layouts_are_shared_between_replicas(url);
    let server = Server::start(url, &[]);
    for layout in ["B", "direct"] {
        let r = server.post("/v1/allocate", &allocate_body(layout));
        assert_eq!(r.status, 200, "{r}");
    }
    assert!(server.stop().success());
    let logged = logged_decisions(url);
    let mut got: Vec<&str> = logged.iter().map(|r| r.1.as_str()).collect();
    let mut expected = vec!["small", "B", "direct:64x64"];
    expected.sort_unstable();
    got.sort_unstable();
    assert_eq!(got, expected, "the replica test's decision and these two");
}

/// A TCP proxy the test can cut: while down it closes every connection, open or new.
struct Proxy {
    addr: String,
    up: Arc<AtomicBool>,
    open: Arc<Mutex<Vec<TcpStream>>>,
}

impl Proxy {
    fn start(target: String) -> Proxy {
        let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = listener.local_addr().unwrap().to_string();
        let up = Arc::new(AtomicBool::new(true));
        let open = Arc::new(Mutex::new(Vec::<TcpStream>::new()));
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
        self.up.store(false, Ordering::SeqCst);
        for s in self.open.lock().unwrap().drain(..) {
            let _ = s.shutdown(std::net::Shutdown::Both);
        }
    }

    fn restore(&self) {
        self.up.store(true, Ordering::SeqCst);
    }
}

/// PostgreSQL goes away mid-run (a proxy between the service and the server is cut):
/// allocations keep answering, readiness says 503, the records wait in the buffer, and after
/// recovery every decision made during the outage is in the database.
#[test]
fn postgres_outage_buffers_decisions_until_recovery() {
    let Some(database) = TestDatabase::create() else { return };
    let url = database.url();
    let rest = url.split_once("://").unwrap().1;
    let (userinfo, hostpath) = rest.split_once('@').unwrap();
    let (host, db) = hostpath.split_once('/').unwrap();
    let proxy = Proxy::start(host.to_owned());
    let proxied = format!("postgres://{userinfo}@{}/{db}", proxy.addr);
    let server = Server::start(&proxied, &[]);
    let mut ids = Vec::new();
    let decide = |ids: &mut Vec<String>| {
        let r = server.post("/v1/allocate", &allocate_body("direct"));
        assert_eq!(r.status, 200, "{r}");
        ids.push(r.json::<Decision>().decision_id);
    };
    for _ in 0..5 {
        decide(&mut ids);
    }
    proxy.cut();
    for _ in 0..30 {
        decide(&mut ids);
    }
    let r = server.get("/readyz");
    assert_eq!(r.status, 503, "{r}");
    let health: Health = server.get("/healthz").json();
    assert_eq!(health.database, "unavailable");
    assert_eq!(health.decision_log.refused, 0);
    proxy.restore();
    let mut health = health;
    // The writer retries with a backoff that doubles up to 5 s, and an attempt can wait out the
    // pool's 5 s acquire timeout: on a loaded machine the first attempt after the restore can
    // come more than 10 s later. A batch whose commit reached the server just before the cut
    // is retried too and must not fail on its own ids (the service's
    // `*_a_retried_commit_writes_each_row_once` tests pin that down without a race).
    for _ in 0..300 {
        health = server.get("/healthz").json();
        if health.decision_log.written == 35 {
            break;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    assert_eq!(health.decision_log.written, 35, "{health:?}");
    assert!(health.decision_log.failed_attempts >= 1, "{health:?}");
    assert_eq!(server.get("/readyz").status, 200);
    let metrics = server.get("/metrics").body;
    let errors = metrics.lines().find_map(|l| l.strip_prefix("dcmrta_db_errors_total ")).unwrap();
    assert!(errors.parse::<u64>().unwrap() >= 1, "{metrics}");
    assert!(server.stop().success());
    let mut logged = logged_ids(url);
    logged.sort();
    ids.sort();
    assert_eq!(logged, ids);
}
