//! Slow and surplus clients: the accept loop's header and body timeouts, the idle keep-alive
//! timeout, and the connection and WebSocket session limits.

use std::io::Write;
use std::net::TcpStream;
use std::time::{Duration, Instant};

use dcmrta_api::{PROBLEM_JSON, Problem, ProblemKind};
use futures_util::StreamExt;

use super::support::*;

/// `/healthz` on a new connection, answered within `within` (the read timeout).
fn healthz_within(addr: &str, within: Duration) -> u16 {
    let request = "GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n";
    exchange(addr, request, within).expect("/healthz answers").status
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
        let opened = Instant::now();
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
            assert!(text.contains(PROBLEM_JSON), "{text}");
            assert!(text.contains(&ProblemKind::BodyTimeout.uri()), "{text}");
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
        let r = read_response(&mut stream);
        assert_eq!(r.status, 200, "{}", r.head);
        std::thread::sleep(Duration::from_millis(300));
    }
    write!(stream, "GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n").unwrap();
    assert_eq!(read_response(&mut stream).status, 200);
    let answered = Instant::now();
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
    let got = read_until_closed(&mut extra, Instant::now() + Duration::from_secs(5))
        .expect("the surplus connection is closed at once");
    let text = String::from_utf8(got).unwrap();
    let (head, body) = text.split_once("\r\n\r\n").unwrap();
    assert!(head.starts_with("HTTP/1.1 503 Service Unavailable\r\n"), "{head}");
    for line in ["content-type: application/problem+json", "retry-after: 1", "connection: close"] {
        assert!(head.lines().any(|l| l == line), "no {line:?} in {head}");
    }
    let problem: Problem = serde_json::from_str(body).unwrap();
    assert_eq!(problem.problem_kind(), Some(ProblemKind::TooManyConnections), "{problem:?}");
    assert_eq!(problem.status, 503);
    // The connections already open are served.
    write!(held[0], "GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n").unwrap();
    held[0].set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    assert_eq!(read_response(&mut held[0]).status, 200);
    drop(held);
    // The server notices the closes on its own time: bounded retries.
    let mut status = None;
    for _ in 0..50 {
        status = try_request(&server.addr, "GET", "/healthz", "", "").map(|r| r.status);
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
    let url = server.ws_url();
    runtime().block_on(async {
        let (mut first, _) = tokio_tungstenite::connect_async(&url).await.unwrap();
        let (_second, _) = tokio_tungstenite::connect_async(&url).await.unwrap();
        let refused = tokio_tungstenite::connect_async(&url).await;
        let Err(WsError::Http(response)) = refused else {
            panic!("the third upgrade was not refused: {refused:?}");
        };
        assert_eq!(response.status().as_u16(), 503);
        assert_eq!(response.headers()["content-type"], PROBLEM_JSON);
        assert_eq!(response.headers()["retry-after"], "1");
        let problem: Problem = serde_json::from_slice(response.body().as_deref().unwrap()).unwrap();
        assert_eq!(problem.problem_kind(), Some(ProblemKind::TooManySessions), "{problem:?}");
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
