//! The HTTP edge of `dcmrta serve`: the accept loop that hands connections to hyper, with the
//! limits that keep slow or idle clients from holding the server's file descriptors.
//!
//! `axum::serve` takes no configuration, so this is the same loop over hyper's HTTP/1.1
//! connection (keep-alive, upgrades for the WebSocket, graceful shutdown) with:
//!
//! - a **header-read timeout** (`--header-timeout-ms`): hyper's own
//!   [`http1::Builder::header_read_timeout`]. Its clock starts when hyper first waits for a
//!   request head — as soon as the connection is accepted, and again as soon as the previous
//!   response on a keep-alive connection has been written (hyper 1.x restarts it when the
//!   connection goes idle) — and stops when the head is complete. A connection whose head is
//!   not complete in time is closed without an answer. So it also bounds the idle time between
//!   keep-alive requests: an idle keep-alive connection is closed that long after its last
//!   response, and there is no separate idle timeout.
//! - a **request-body deadline** (`--body-timeout-ms`): [`body_deadline`], a layer of the router
//!   (see [`DeadlineBody`]).
//! - a **connection limit** (`--max-connections`): one semaphore permit per open TCP
//!   connection, held by the socket itself, so an upgraded WebSocket connection keeps counting
//!   until it closes. A connection beyond the limit is answered at once by [`reject`] and
//!   closed: it never reaches hyper and never waits in the accept backlog.
//!
//! The router itself is [`super::app`]; nothing here knows its routes.

use std::future::Future;
use std::io::{Read as _, Write as _};
use std::pin::{Pin, pin};
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::{Duration, Instant};

use axum::Router;
use axum::body::{Body, Bytes, HttpBody};
use axum::extract::{Request, State};
use hyper::server::conn::http1;
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::service::TowerToHyperService;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{OwnedSemaphorePermit, Semaphore, watch};

use super::problem::{ApiError, BodyTimeout, PROBLEM_JSON};

/// The limits of the accept loop (the per-request ones are in [`super::Limits`]).
#[derive(Debug, Clone, Copy)]
pub struct ConnectionLimits {
    /// Longest a connection may take to send a complete request head, counted from the accept
    /// or from the end of the previous response on the connection.
    pub header_timeout: Duration,
    /// Most TCP connections open at once, WebSocket sessions included.
    pub max_connections: usize,
}

/// How often, at most, refused connections are logged (a flood would otherwise flood the log).
const REFUSAL_LOG_INTERVAL: Duration = Duration::from_secs(10);

/// Serves `router` on `listener` until `stop` resolves; then stops accepting, lets the requests
/// in flight finish (idle keep-alive connections close at once) and returns when every HTTP
/// connection has closed. Upgraded WebSocket connections are not waited for: their sessions
/// are drained by [`super::Drain`].
pub async fn serve(
    listener: TcpListener,
    router: Router,
    limits: ConnectionLimits,
    stop: impl Future<Output = ()>,
) {
    let slots = Arc::new(Semaphore::new(limits.max_connections.min(Semaphore::MAX_PERMITS)));
    let refusal = refusal(limits.max_connections);
    let mut builder = http1::Builder::new();
    builder.timer(TokioTimer::new()).keep_alive(true).header_read_timeout(limits.header_timeout);
    // Graceful shutdown by hand, as axum does it: hyper-util's `GracefulShutdown` does not take
    // hyper's `UpgradeableConnection` (only its `auto` builder's, which needs HTTP/2 built in).
    // `stopping` tells each connection task to shut down gracefully; every task holds a clone
    // of `open`, so `closed()` on its sender resolves when the last one has ended.
    let (stopping, stop_seen) = watch::channel(false);
    let (tasks_done, open) = watch::channel(());
    let mut refused: u64 = 0;
    let mut refusals_logged: Option<Instant> = None;
    let mut stop = pin!(stop);
    loop {
        let stream = tokio::select! {
            biased;
            () = &mut stop => break,
            accepted = listener.accept() => match accepted {
                Ok((stream, _)) => stream,
                Err(e) => {
                    // Out of file descriptors (EMFILE/ENFILE) or memory: accepting again at once
                    // would spin, so wait a little; the peer's own errors are not ours.
                    if !is_connection_error(&e) {
                        tracing::error!(error = %e, "accept failed; retrying in 100 ms");
                        tokio::select! {
                            () = &mut stop => break,
                            () = tokio::time::sleep(Duration::from_millis(100)) => {}
                        }
                    }
                    continue;
                }
            },
        };
        let Ok(slot) = Arc::clone(&slots).try_acquire_owned() else {
            reject(stream, &refusal);
            refused += 1;
            if refusals_logged.is_none_or(|t| t.elapsed() >= REFUSAL_LOG_INTERVAL) {
                tracing::warn!(
                    refused,
                    max_connections = limits.max_connections,
                    "connection limit reached; refusing new connections with 503"
                );
                refusals_logged = Some(Instant::now());
                refused = 0;
            }
            continue;
        };
        let io = TokioIo::new(Counted { stream, _slot: slot });
        let connection =
            builder.serve_connection(io, TowerToHyperService::new(router.clone())).with_upgrades();
        let mut stop_seen = stop_seen.clone();
        let open = open.clone();
        tokio::spawn(async move {
            let mut connection = pin!(connection);
            let mut shutting_down = false;
            loop {
                tokio::select! {
                    result = connection.as_mut() => {
                        // Header timeouts, resets and malformed requests end here.
                        if let Err(e) = result {
                            tracing::debug!(error = %e, "connection ended with an error");
                        }
                        break;
                    }
                    _ = stop_seen.wait_for(|s| *s), if !shutting_down => {
                        shutting_down = true;
                        connection.as_mut().graceful_shutdown();
                    }
                }
            }
            drop(open);
        });
    }
    drop(listener);
    stopping.send_replace(true);
    drop(open);
    tasks_done.closed().await;
}

fn is_connection_error(e: &std::io::Error) -> bool {
    matches!(
        e.kind(),
        std::io::ErrorKind::ConnectionRefused
            | std::io::ErrorKind::ConnectionAborted
            | std::io::ErrorKind::ConnectionReset
    )
}

/// The answer to a connection beyond the limit: a complete HTTP/1.1 503 with a problem body.
fn refusal(max_connections: usize) -> Vec<u8> {
    let problem = ApiError::TooManyConnections(format!(
        "the server has {max_connections} connections open, its limit; retry shortly"
    ))
    .problem();
    let body = serde_json::to_string(&problem).unwrap_or_default();
    format!(
        "HTTP/1.1 503 Service Unavailable\r\ncontent-type: {PROBLEM_JSON}\r\n\
         content-length: {}\r\nretry-after: 1\r\nconnection: close\r\n\r\n{body}",
        body.len()
    )
    .into_bytes()
}

/// Answers a connection beyond the limit with `refusal` and closes it, without waiting.
///
/// Written on the raw socket rather than through hyper: hyper would first wait for the
/// request head (for as long as the header timeout), and the point is to free the descriptor
/// now. The socket is taken out of the runtime and used non-blocking: whatever the client has
/// already sent is read and discarded (closing a socket with unread input makes the kernel
/// reset the connection, which can discard the answer), the answer — a few hundred bytes, which
/// a fresh socket's send buffer takes whole — is written, and the socket is shut down and
/// closed. A client that has not read it by then still finds it in its receive buffer.
fn reject(stream: TcpStream, refusal: &[u8]) {
    let Ok(mut socket) = stream.into_std() else {
        return;
    };
    let mut scratch = [0u8; 4096];
    for _ in 0..4 {
        match socket.read(&mut scratch) {
            Ok(n) if n > 0 => {}
            _ => break,
        }
    }
    let _ = socket.write(refusal);
    let _ = socket.shutdown(std::net::Shutdown::Write);
}

/// A connection's socket together with its slot under `--max-connections`: the slot is given
/// back when the socket is closed, whether by hyper or, after an upgrade, by the WebSocket
/// session that took it over.
struct Counted {
    stream: TcpStream,
    _slot: OwnedSemaphorePermit,
}

impl AsyncRead for Counted {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.stream).poll_read(cx, buf)
    }
}

impl AsyncWrite for Counted {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        Pin::new(&mut self.stream).poll_write(cx, buf)
    }

    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[std::io::IoSlice<'_>],
    ) -> Poll<std::io::Result<usize>> {
        Pin::new(&mut self.stream).poll_write_vectored(cx, bufs)
    }

    fn is_write_vectored(&self) -> bool {
        self.stream.is_write_vectored()
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.stream).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.stream).poll_shutdown(cx)
    }
}

/// A request body that fails with [`BodyTimeout`] once its deadline has passed.
///
/// Written here because tower-http's `RequestBodyTimeoutLayer` restarts its timer after every
/// chunk: it bounds the gap between chunks, not the whole body, so a client sending a byte
/// every few seconds would hold the connection for as long as it likes.
pub struct DeadlineBody {
    body: Body,
    deadline: tokio::time::Instant,
    timeout: Duration,
    sleep: Option<Pin<Box<tokio::time::Sleep>>>,
}

impl DeadlineBody {
    /// `body`, to be received in full within `timeout` from now.
    pub fn new(body: Body, timeout: Duration) -> Self {
        DeadlineBody { body, deadline: tokio::time::Instant::now() + timeout, timeout, sleep: None }
    }
}

impl HttpBody for DeadlineBody {
    type Data = Bytes;
    type Error = axum::Error;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<http_body::Frame<Bytes>, axum::Error>>> {
        let this = &mut *self;
        // What has arrived is delivered even after the deadline; only waiting past it fails.
        if let Poll::Ready(frame) = Pin::new(&mut this.body).poll_frame(cx) {
            return Poll::Ready(frame);
        }
        let deadline = this.deadline;
        let sleep = this.sleep.get_or_insert_with(|| Box::pin(tokio::time::sleep_until(deadline)));
        match sleep.as_mut().poll(cx) {
            Poll::Ready(()) => Poll::Ready(Some(Err(axum::Error::new(BodyTimeout(this.timeout))))),
            Poll::Pending => Poll::Pending,
        }
    }

    fn is_end_stream(&self) -> bool {
        self.body.is_end_stream()
    }

    fn size_hint(&self) -> http_body::SizeHint {
        self.body.size_hint()
    }
}

/// Middleware: the request's body must arrive in full within `timeout` of the request head.
/// Requests without a body (GET, WebSocket upgrades) are passed through untouched.
pub async fn body_deadline(State(timeout): State<Duration>, request: Request) -> Request {
    if request.body().is_end_stream() {
        return request;
    }
    request.map(|body| Body::new(DeadlineBody::new(body, timeout)))
}
