//! The decision log: every decision the service answers is recorded, in one of two modes.
//!
//! - **`async`** (the default): a decision is answered once its record is in the log's
//!   bounded buffer; a background task writes the buffer in batches. Nothing acknowledged is
//!   dropped while the process runs: when the buffer is full, a request waits up to
//!   `--log-wait-ms` for room and is otherwise refused with 503 (its decision not made, not
//!   answered). A crash of the process (SIGKILL, power loss) loses at most what was buffered
//!   and not yet written: up to the buffer's capacity plus one batch in flight.
//! - **`sync`**: group commit. A decision is answered only after the transaction holding its
//!   record has committed, so a crash loses no answered decision. Concurrent requests share
//!   each batch's transaction, so the cost is latency (one commit), not one commit per
//!   decision.
//!
//! One background task takes records in batches of up to [`BATCH`] (in `async` mode at most
//! one write every 5 ms, gathering what arrived meanwhile) and writes each batch in one
//! transaction, retrying with backoff while the database is unavailable (requests in
//! `sync` mode then time out with 503, never a false acknowledgement); on shutdown it drains
//! the buffer and makes a last, bounded number of attempts, counting what it gives up as
//! `lost`.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use tokio::sync::{mpsc, oneshot, watch};
use tokio::task::JoinHandle;

use super::db::{Db, DecisionRow};
use dcmrta_api::LogStats;

use super::problem::ApiError;

/// Largest batch written in one transaction.
const BATCH: usize = 2000;
/// Attempts per batch after shutdown was asked for.
const FINAL_ATTEMPTS: u32 = 3;
/// In `async` mode, the least time from the start of one write to the next.
const ASYNC_LINGER: Duration = Duration::from_millis(5);
/// Shortest interval between two warnings about refused decisions.
const WARN_EVERY: Duration = Duration::from_secs(10);

/// When a decision is answered relative to its record reaching the database.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LogMode {
    /// Answered once buffered; written within milliseconds (a crash loses the buffer).
    #[default]
    Async,
    /// Answered once committed (group commit): a crash loses no answered decision.
    Sync,
}

impl LogMode {
    /// Every mode, by its name.
    pub const NAMES: [&'static str; 2] = ["async", "sync"];
}

impl std::str::FromStr for LogMode {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "async" => Ok(LogMode::Async),
            "sync" => Ok(LogMode::Sync),
            other => Err(format!("unknown log mode '{other}', expected async or sync")),
        }
    }
}

impl std::fmt::Display for LogMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            LogMode::Async => "async",
            LogMode::Sync => "sync",
        })
    }
}

/// How the log is run.
#[derive(Debug, Clone, Copy)]
pub struct LogConfig {
    /// Records the buffer holds.
    pub capacity: usize,
    /// The mode.
    pub mode: LogMode,
    /// Longest a request waits for room in a full buffer (async) or for its commit (sync)
    /// before it is refused with 503.
    pub wait: Duration,
}

impl Default for LogConfig {
    fn default() -> Self {
        LogConfig { capacity: 10_000, mode: LogMode::Async, wait: Duration::from_secs(2) }
    }
}

/// Counters of the decision log.
#[derive(Debug, Default)]
struct Counters {
    written: AtomicU64,
    refused: AtomicU64,
    failed_attempts: AtomicU64,
    lost: AtomicU64,
    /// Milliseconds since `started` of the last warning about refusals (0: none yet).
    warned_ms: AtomicU64,
}

struct Entry {
    row: DecisionRow,
    /// In `sync` mode: told whether the row's transaction committed.
    durable: Option<oneshot::Sender<bool>>,
}

/// The sending side, kept in the service state.
#[derive(Clone)]
pub struct DecisionLog {
    tx: mpsc::Sender<Entry>,
    config: LogConfig,
    counters: Arc<Counters>,
    started: Instant,
}

impl std::fmt::Debug for DecisionLog {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DecisionLog").field("config", &self.config).finish_non_exhaustive()
    }
}

/// The background writer; [`LogWriter::shutdown`] flushes and stops it.
#[derive(Debug)]
pub struct LogWriter {
    stop: watch::Sender<bool>,
    handle: JoinHandle<()>,
}

impl DecisionLog {
    /// Starts the writer on the current runtime.
    pub fn start(db: Db, config: LogConfig) -> (DecisionLog, LogWriter) {
        let config = LogConfig { capacity: config.capacity.max(1), ..config };
        let (tx, rx) = mpsc::channel(config.capacity);
        let (stop, stop_rx) = watch::channel(false);
        let counters = Arc::new(Counters::default());
        // Async: gather records for a few milliseconds between writes, so a writer faster than
        // the request rate does not wake (and commit) for every few records; each wake-up is
        // two thread hand-offs, which cost the request path more CPU than the writes
        // themselves. Sync: no pause; requests wait for the commit, and records arriving while
        // one commits form the next group anyway.
        let linger = match config.mode {
            LogMode::Async => ASYNC_LINGER,
            LogMode::Sync => Duration::ZERO,
        };
        let handle = tokio::spawn(write_loop(db, rx, stop_rx, Arc::clone(&counters), linger));
        let log = DecisionLog { tx, config, counters, started: Instant::now() };
        (log, LogWriter { stop, handle })
    }

    /// Records the decisions of one request, all or none: returns once they are buffered
    /// (async) or committed (sync). Refused with 503 when that takes longer than the
    /// configured wait; the caller must then not answer the decisions.
    pub async fn commit(&self, rows: Vec<DecisionRow>) -> Result<(), ApiError> {
        if rows.is_empty() {
            return Ok(());
        }
        let n = rows.len();
        let deadline = tokio::time::Instant::now() + self.config.wait;
        let mut acks = Vec::new();
        let mut rows = rows.into_iter();
        // Room for every row of the request first, so a refused request leaves no record.
        // A request larger than the whole buffer goes in buffer-sized parts.
        while rows.len() > 0 {
            let part = rows.len().min(self.tx.max_capacity());
            let permits = match tokio::time::timeout_at(deadline, self.tx.reserve_many(part)).await
            {
                Ok(Ok(permits)) => permits,
                Ok(Err(_)) => return Err(self.refuse(n, "the decision log has stopped")),
                Err(_) => {
                    return Err(self.refuse(
                        n,
                        &format!(
                            "the decision log is behind ({} records waiting)",
                            self.stats().pending
                        ),
                    ));
                }
            };
            for (permit, row) in permits.zip(rows.by_ref()) {
                let durable = match self.config.mode {
                    LogMode::Async => None,
                    LogMode::Sync => {
                        let (tx, rx) = oneshot::channel();
                        acks.push(rx);
                        Some(tx)
                    }
                };
                permit.send(Entry { row, durable });
            }
        }
        for ack in acks {
            match tokio::time::timeout_at(deadline, ack).await {
                Ok(Ok(true)) => {}
                Ok(Ok(false) | Err(_)) => {
                    return Err(self.refuse(n, "the decision could not be written"));
                }
                Err(_) => return Err(self.refuse(n, "the database did not confirm in time")),
            }
        }
        Ok(())
    }

    /// Counts a refusal, warns at most every [`WARN_EVERY`], and words the 503.
    fn refuse(&self, n: usize, why: &str) -> ApiError {
        let total = self.counters.refused.fetch_add(n as u64, Ordering::Relaxed) + n as u64;
        let now = u64::try_from(self.started.elapsed().as_millis()).unwrap_or(u64::MAX).max(1);
        let last = self.counters.warned_ms.load(Ordering::Relaxed);
        if (last == 0 || now.saturating_sub(last) >= WARN_EVERY.as_millis() as u64)
            && self
                .counters
                .warned_ms
                .compare_exchange(last, now, Ordering::Relaxed, Ordering::Relaxed)
                .is_ok()
        {
            tracing::warn!(refused_total = total, reason = why, "decisions refused by the log");
        }
        ApiError::Overloaded(format!(
            "{why}; the decision was not made, retry shortly (--log-wait-ms {})",
            self.config.wait.as_millis()
        ))
    }

    /// The counters now.
    pub fn stats(&self) -> LogStats {
        let c = &self.counters;
        LogStats {
            written: c.written.load(Ordering::Relaxed),
            refused: c.refused.load(Ordering::Relaxed),
            pending: (self.tx.max_capacity() - self.tx.capacity()) as u64,
            failed_attempts: c.failed_attempts.load(Ordering::Relaxed),
            lost: c.lost.load(Ordering::Relaxed),
        }
    }
}

impl LogWriter {
    /// Asks the writer to flush what is buffered and stop, and waits for it.
    pub async fn shutdown(self) {
        let _ = self.stop.send(true);
        if let Err(e) = self.handle.await {
            tracing::error!(error = %e, "decision log writer failed");
        }
    }
}

async fn write_loop(
    db: Db,
    mut rx: mpsc::Receiver<Entry>,
    mut stop: watch::Receiver<bool>,
    counters: Arc<Counters>,
    linger: Duration,
) {
    let mut batch = Vec::with_capacity(BATCH);
    let mut last_write = tokio::time::Instant::now();
    loop {
        if !linger.is_zero() && !*stop.borrow() {
            tokio::select! {
                _ = tokio::time::sleep_until(last_write + linger) => {}
                _ = stop.changed() => {}
            }
        }
        // The flag itself, not only its change: a change seen inside `write_batch` (while it
        // waited out a backoff) must still stop the loop.
        let stopping = *stop.borrow()
            || tokio::select! {
                n = rx.recv_many(&mut batch, BATCH) => n == 0,
                _ = stop.changed() => true,
            };
        if stopping {
            // Drain what is left; the channel may still be referenced by handlers that are
            // finishing, but nothing new is accepted after the server stopped.
            while let Ok(entry) = rx.try_recv() {
                batch.push(entry);
            }
            while !batch.is_empty() {
                let rest = batch.split_off(batch.len().min(BATCH));
                write_batch(&db, std::mem::replace(&mut batch, rest), &counters, &mut stop).await;
            }
            return;
        }
        last_write = tokio::time::Instant::now();
        write_batch(&db, std::mem::take(&mut batch), &counters, &mut stop).await;
        batch.reserve(BATCH);
    }
}

/// Writes one batch in one transaction, retrying with exponential backoff (100 ms doubling
/// to 5 s) until it succeeds; once shutdown is asked for, at most [`FINAL_ATTEMPTS`] more
/// tries. Tells each `sync` request whether its record committed.
async fn write_batch(
    db: &Db,
    entries: Vec<Entry>,
    counters: &Counters,
    stop: &mut watch::Receiver<bool>,
) {
    if entries.is_empty() {
        return;
    }
    let (rows, acks): (Vec<DecisionRow>, Vec<Option<oneshot::Sender<bool>>>) =
        entries.into_iter().map(|e| (e.row, e.durable)).unzip();
    let mut delay = Duration::from_millis(100);
    let mut tried = 0;
    let mut final_tries = 0;
    let written = loop {
        tried += 1;
        if *stop.borrow() {
            final_tries += 1;
        }
        match db.insert_decisions(&rows).await {
            Ok(()) => {
                counters.written.fetch_add(rows.len() as u64, Ordering::Relaxed);
                break true;
            }
            Err(e) => {
                counters.failed_attempts.fetch_add(1, Ordering::Relaxed);
                if tried == 1 {
                    tracing::warn!(error = %e, "decision log insert failed, retrying");
                }
                if final_tries >= FINAL_ATTEMPTS {
                    counters.lost.fetch_add(rows.len() as u64, Ordering::Relaxed);
                    tracing::error!(error = %e, lost = rows.len(), "decisions not logged");
                    break false;
                }
            }
        }
        if !*stop.borrow() {
            // Wake early when shutdown is asked for, so stopping never waits a full backoff.
            tokio::select! {
                _ = tokio::time::sleep(delay) => {}
                _ = stop.changed() => {}
            }
        }
        delay = (delay * 2).min(Duration::from_secs(5));
    };
    for ack in acks.into_iter().flatten() {
        let _ = ack.send(written);
    }
}
