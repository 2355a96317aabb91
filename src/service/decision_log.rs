//! The decision log: every decision is recorded without making the decision wait for the
//! database.
//!
//! Handlers [`DecisionLog::record`] into a bounded channel with `try_send`; when the channel is
//! full (the database has been down for a while, or is slower than the request rate) the record
//! is dropped and counted. One background task takes records in batches and inserts each batch
//! in one statement, retrying with backoff while the database is unavailable; on shutdown it
//! drains the channel and makes a last, bounded number of attempts.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use serde::Serialize;
use tokio::sync::{mpsc, watch};
use tokio::task::JoinHandle;
use utoipa::ToSchema;

use super::db::{Db, DecisionRow};

/// Largest batch written in one insert.
const BATCH: usize = 2000;
/// Attempts per batch after shutdown was asked for.
const FINAL_ATTEMPTS: u32 = 3;

/// Counters of the decision log.
#[derive(Debug, Default)]
struct Counters {
    written: AtomicU64,
    dropped: AtomicU64,
    failed_attempts: AtomicU64,
    lost: AtomicU64,
}

/// A snapshot of the decision log's counters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ToSchema)]
pub struct LogStats {
    /// Decisions written to the database.
    pub written: u64,
    /// Decisions dropped because the channel was full.
    pub dropped: u64,
    /// Decisions waiting in the channel.
    pub pending: u64,
    /// Failed insert attempts (each retried).
    pub failed_attempts: u64,
    /// Decisions given up at shutdown because the database stayed unavailable.
    pub lost: u64,
}

/// The sending side, kept in the service state.
#[derive(Debug, Clone)]
pub struct DecisionLog {
    tx: mpsc::Sender<DecisionRow>,
    counters: Arc<Counters>,
}

/// The background writer; [`LogWriter::shutdown`] flushes and stops it.
#[derive(Debug)]
pub struct LogWriter {
    stop: watch::Sender<bool>,
    handle: JoinHandle<()>,
}

impl DecisionLog {
    /// Starts the writer on the current runtime with a channel of `capacity` records.
    pub fn start(db: Db, capacity: usize) -> (DecisionLog, LogWriter) {
        let (tx, rx) = mpsc::channel(capacity.max(1));
        let (stop, stop_rx) = watch::channel(false);
        let counters = Arc::new(Counters::default());
        let handle = tokio::spawn(write_loop(db, rx, stop_rx, Arc::clone(&counters)));
        (DecisionLog { tx, counters }, LogWriter { stop, handle })
    }

    /// Queues a record; never waits. Returns `false` (and counts it) if it was dropped.
    pub fn record(&self, row: DecisionRow) -> bool {
        match self.tx.try_send(row) {
            Ok(()) => true,
            Err(_) => {
                self.counters.dropped.fetch_add(1, Ordering::Relaxed);
                false
            }
        }
    }

    /// The counters now.
    pub fn stats(&self) -> LogStats {
        let c = &self.counters;
        LogStats {
            written: c.written.load(Ordering::Relaxed),
            dropped: c.dropped.load(Ordering::Relaxed),
            pending: (self.tx.max_capacity() - self.tx.capacity()) as u64,
            failed_attempts: c.failed_attempts.load(Ordering::Relaxed),
            lost: c.lost.load(Ordering::Relaxed),
        }
    }
}

impl LogWriter {
    /// Asks the writer to flush what is queued and stop, and waits for it.
    pub async fn shutdown(self) {
        let _ = self.stop.send(true);
        if let Err(e) = self.handle.await {
            tracing::error!(error = %e, "decision log writer failed");
        }
    }
}

async fn write_loop(
    db: Db,
    mut rx: mpsc::Receiver<DecisionRow>,
    mut stop: watch::Receiver<bool>,
    counters: Arc<Counters>,
) {
    let mut batch = Vec::with_capacity(BATCH);
    loop {
        let stopping = tokio::select! {
            n = rx.recv_many(&mut batch, BATCH) => n == 0,
            _ = stop.changed() => true,
        };
        if stopping {
            // Drain what is left; the channel may still be referenced by handlers that are
            // finishing, but nothing new is accepted after the server stopped.
            while let Ok(row) = rx.try_recv() {
                batch.push(row);
            }
            for chunk in batch.chunks(BATCH) {
                write_batch(&db, chunk, &counters, &mut stop).await;
            }
            return;
        }
        write_batch(&db, &batch, &counters, &mut stop).await;
        batch.clear();
    }
}

/// Writes one batch, retrying with exponential backoff (100 ms doubling to 5 s) until it
/// succeeds; once shutdown is asked for, at most [`FINAL_ATTEMPTS`] more tries.
async fn write_batch(
    db: &Db,
    rows: &[DecisionRow],
    counters: &Counters,
    stop: &mut watch::Receiver<bool>,
) {
    if rows.is_empty() {
        return;
    }
    let mut delay = Duration::from_millis(100);
    let mut tried = 0;
    let mut final_tries = 0;
    loop {
        tried += 1;
        if *stop.borrow() {
            final_tries += 1;
        }
        match db.insert_decisions(rows).await {
            Ok(()) => {
                counters.written.fetch_add(rows.len() as u64, Ordering::Relaxed);
                return;
            }
            Err(e) => {
                counters.failed_attempts.fetch_add(1, Ordering::Relaxed);
                if tried == 1 {
                    tracing::warn!(error = %e, "decision log insert failed, retrying");
                }
                if final_tries >= FINAL_ATTEMPTS {
                    counters.lost.fetch_add(rows.len() as u64, Ordering::Relaxed);
                    tracing::error!(error = %e, lost = rows.len(), "decisions not logged");
                    return;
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
    }
}
