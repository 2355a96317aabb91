//! The decision log and the database behind it: every answered decision is written by
//! shutdown, a full or failing log refuses instead of dropping, writes are retried until the
//! database is back, and an outage touches only what needs the database.

use std::time::Duration;

use axum::http::StatusCode;
use dcmrta_api::{AllocateBody, Decision, Health, ProblemKind};

use super::postgres::TestDatabase;
use super::support::*;
use crate::db::{Db, DecisionRow};
use crate::decision_log::{DecisionLog, LogConfig, LogMode};
use crate::{Limits, app};

fn log_row(i: usize) -> DecisionRow {
    DecisionRow {
        id: format!("d{i}"),
        decided_at_ms: i as i64,
        layout: "A".into(),
        policy: "mpdm".into(),
        version: "0".into(),
        free_robot: 1,
        task_id: 1,
        candidates: 1,
        latency_us: 1,
        experiment: None,
        arm: None,
        fleet: None,
        time_s: None,
        window_index: None,
        analysed: true,
    }
}

#[tokio::test]
async fn decisions_are_logged_and_flushed_at_shutdown() {
    let (state, writer) = state(Limits::default()).await;
    let db = state.registry.db().clone();
    let app = app(state.clone());
    let mut ids = Vec::new();
    for _ in 0..5 {
        ids.push(post(&app, "/v1/allocate", &direct_body()).await.json::<Decision>().decision_id);
    }
    writer.shutdown().await;
    let rows = db.decisions(100).await.unwrap();
    assert_eq!(rows.len(), 5);
    let mut logged: Vec<String> = rows.iter().map(|r| r.id.clone()).collect();
    logged.sort();
    ids.sort();
    assert_eq!(logged, ids);
    let r = &rows[0];
    assert_eq!(
        (r.layout.as_str(), r.policy.as_str(), r.free_robot, r.task_id, r.candidates),
        ("direct:10x10", "mpdm", 1, 8, 2)
    );
    assert_eq!(state.log.stats().written, 5);
}

/// A full buffer refuses (503, counted) after the configured wait instead of dropping
/// anything it acknowledged; a request's records go in all or none.
#[tokio::test]
async fn a_full_log_refuses_after_its_wait_and_drops_nothing() {
    let db = Db::connect("sqlite::memory:", 1).await.unwrap();
    // A closed pool fails every insert, as an unreachable database does.
    db.close().await;
    let config = LogConfig { capacity: 2, wait: Duration::from_millis(50), ..LogConfig::default() };
    let (log, writer) = DecisionLog::start(db, config);
    log.commit(vec![log_row(0)]).await.unwrap();
    // The writer holds the first record (retrying); the buffer takes two more.
    tokio::time::sleep(Duration::from_millis(30)).await;
    log.commit(vec![log_row(1), log_row(2)]).await.unwrap();
    let started = std::time::Instant::now();
    let refused = log.commit(vec![log_row(3), log_row(4)]).await.unwrap_err();
    assert!(started.elapsed() >= Duration::from_millis(45), "{:?}", started.elapsed());
    assert_eq!(refused.kind(), ProblemKind::Overloaded, "{refused:?}");
    assert!(refused.problem().detail.contains("the decision was not made"), "{refused:?}");
    let stats = log.stats();
    assert_eq!((stats.refused, stats.pending), (2, 2), "{stats:?}");
    writer.shutdown().await;
    let stats = log.stats();
    assert_eq!((stats.written, stats.lost), (0, 3), "{stats:?}");
    assert!(stats.failed_attempts >= 3, "{stats:?}");
}

/// In `sync` mode a commit returns only once the row is in the database, and a database
/// that does not answer makes it a 503 after the wait, never an acknowledgement.
#[tokio::test]
async fn sync_commits_are_durable_before_they_return() {
    let db = Db::connect("sqlite::memory:", 1).await.unwrap();
    let config = LogConfig { mode: LogMode::Sync, ..LogConfig::default() };
    let (log, writer) = DecisionLog::start(db.clone(), config);
    for i in 0..20 {
        log.commit(vec![log_row(2 * i), log_row(2 * i + 1)]).await.unwrap();
        assert_eq!(db.decisions(1000).await.unwrap().len(), 2 * i + 2);
    }
    db.execute_for_tests("ALTER TABLE decisions RENAME TO decisions_away").await;
    let config = LogConfig { mode: LogMode::Sync, wait: Duration::from_millis(200), capacity: 10 };
    let (failing, failing_writer) = DecisionLog::start(db.clone(), config);
    let e = failing.commit(vec![log_row(100)]).await.unwrap_err();
    assert_eq!(e.kind(), ProblemKind::Overloaded, "{e:?}");
    assert_eq!(failing.stats().refused, 1);
    db.execute_for_tests("ALTER TABLE decisions_away RENAME TO decisions").await;
    failing_writer.shutdown().await;
    writer.shutdown().await;
}

/// Inserts fail while the table is gone and succeed, without losing a record, once it is
/// back: the log retries while the database is unavailable.
#[tokio::test]
async fn the_log_retries_until_the_database_is_back() {
    let db = Db::connect("sqlite::memory:", 1).await.unwrap();
    let (log, writer) = DecisionLog::start(db.clone(), LogConfig::default());
    let rename = |from: &'static str, to: &'static str| {
        let db = db.clone();
        async move { db.execute_for_tests(&format!("ALTER TABLE {from} RENAME TO {to}")).await }
    };
    rename("decisions", "decisions_away").await;
    for i in 0..3 {
        log.commit(vec![log_row(i)]).await.unwrap();
    }
    let mut failed = false;
    for _ in 0..100 {
        if log.stats().failed_attempts >= 2 {
            failed = true;
            break;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert!(failed, "inserts fail while the table is missing: {:?}", log.stats());
    assert_eq!(log.stats().written, 0);
    rename("decisions_away", "decisions").await;
    let mut written = false;
    for _ in 0..200 {
        if log.stats().written == 3 {
            written = true;
            break;
        }
        tokio::time::sleep(Duration::from_millis(25)).await;
    }
    assert!(written, "the batch is written once the table is back: {:?}", log.stats());
    writer.shutdown().await;
    let ids: Vec<String> = db.decisions(10).await.unwrap().into_iter().map(|r| r.id).collect();
    assert_eq!(ids, vec!["d0", "d1", "d2"]);
    assert_eq!((log.stats().refused, log.stats().lost), (0, 0));
}

/// A commit that reached the database while its acknowledgement was lost (the connection cut
/// between the two) leaves the writer retrying rows that are already stored: the retry must
/// succeed, with each row once, not fail on their ids forever (seen with PostgreSQL behind a
/// cut proxy: `written` stayed 0 after the outage while the database answered again).
async fn a_retried_commit_writes_each_row_once(url: &str) {
    let db = Db::connect(url, 1).await.unwrap();
    // The first attempt's commit, as the database saw it.
    db.insert_decisions(&[log_row(0), log_row(1)]).await.unwrap();
    let (log, writer) = DecisionLog::start(db.clone(), LogConfig::default());
    log.commit(vec![log_row(0), log_row(1), log_row(2)]).await.unwrap();
    writer.shutdown().await;
    let stats = log.stats();
    assert_eq!((stats.written, stats.failed_attempts, stats.lost), (3, 0, 0), "{stats:?}");
    let ids: Vec<String> = db.decisions(10).await.unwrap().into_iter().map(|r| r.id).collect();
    assert_eq!(ids, vec!["d0", "d1", "d2"]);
    db.close().await;
}

#[tokio::test]
async fn sqlite_a_retried_commit_writes_each_row_once() {
    a_retried_commit_writes_each_row_once("sqlite::memory:").await;
}

#[tokio::test]
async fn postgres_a_retried_commit_writes_each_row_once() {
    let Some(database) = TestDatabase::create() else { return };
    a_retried_commit_writes_each_row_once(database.url()).await;
}

/// With the database gone, built-in layouts still allocate, registered ones are a 503, and
/// `/healthz` says so (quickly).
#[tokio::test]
async fn a_database_outage_is_a_503_for_registered_layouts_only() {
    let (state, _writer) = state(Limits::default()).await;
    state.registry.db().close().await;
    let app = app(state);
    let r = post(&app, "/v1/allocate", &direct_body()).await;
    assert_eq!(r.status, StatusCode::OK, "{r}");
    let on_registered =
        AllocateBody { layout: "mine".to_owned(), width: None, height: None, ..direct_body() };
    let r = post(&app, "/v1/allocate", &on_registered).await;
    let detail = "the database is unavailable; try again";
    assert_problem(&r, 503, ProblemKind::Unavailable, detail, "outage");
    let r = get(&app, "/healthz").await;
    assert_eq!((r.status, r.json::<Health>().database.as_str()), (StatusCode::OK, "unavailable"));
}
