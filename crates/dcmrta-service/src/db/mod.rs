//! The database: one `sqlx::AnyPool` for SQLite or PostgreSQL and its migrations; each table's
//! rows and queries are in the submodule named after it.
//!
//! Queries use `$N` placeholders, which both SQLite and PostgreSQL accept, so each is written
//! once. Migrations are compiled into the binary (`migrations/sqlite`, `migrations/postgres`)
//! and applied at start; the backend is chosen by the URL scheme.

use std::borrow::Cow;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use sqlx::any::AnyPoolOptions;
use sqlx::migrate::{Migration, MigrationType, Migrator};
use sqlx::{AnyPool, SqlStr};

use crate::problem::ApiError;

mod decisions;
mod experiments;
mod layouts;
mod outcomes;
mod policies;

pub use dcmrta_stats::report::ArmOutcomes;
pub use decisions::DecisionRow;
pub use experiments::StoredExperiment;
pub use layouts::StoredLayout;
pub use outcomes::StoredOutcome;
pub use policies::StoredVersion;

/// A connected, migrated database.
#[derive(Debug, Clone)]
pub struct Db {
    pool: AnyPool,
    /// SQLite (else PostgreSQL): the decision log's insert differs.
    sqlite: bool,
    /// Failed operations answered 503 ([`Db::unavailable`]), for `/metrics`.
    errors: Arc<AtomicU64>,
}

fn migrator(url: &str) -> Migrator {
    let migrations: [(&'static str, &'static str); 4] = if url.starts_with("postgres") {
        [
            (include_str!("../../../../migrations/postgres/0001_init.sql"), "init (postgres)"),
            (include_str!("../../../../migrations/postgres/0002_experiments.sql"), "experiments"),
            (include_str!("../../../../migrations/postgres/0003_policies.sql"), "policies"),
            (include_str!("../../../../migrations/postgres/0004_designs.sql"), "designs"),
        ]
    } else {
        [
            (include_str!("../../../../migrations/sqlite/0001_init.sql"), "init (sqlite)"),
            (include_str!("../../../../migrations/sqlite/0002_experiments.sql"), "experiments"),
            (include_str!("../../../../migrations/sqlite/0003_policies.sql"), "policies"),
            (include_str!("../../../../migrations/sqlite/0004_designs.sql"), "designs"),
        ]
    };
    Migrator::with_migrations(
        migrations
            .into_iter()
            .zip(1..)
            .map(|((sql, description), version)| {
                Migration::new(
                    version,
                    Cow::Borrowed(description),
                    MigrationType::Simple,
                    SqlStr::from_static(sql),
                    false,
                )
            })
            .collect(),
    )
}

impl Db {
    /// The 503 for a failed database operation: counted for `/metrics` and logged with its
    /// cause, which the answer does not carry.
    pub fn unavailable(&self, e: sqlx::Error) -> ApiError {
        self.errors.fetch_add(1, Ordering::Relaxed);
        tracing::warn!(error = %e, "database error");
        ApiError::Unavailable("the database is unavailable; try again".to_owned())
    }

    /// Failed operations so far ([`Db::unavailable`]).
    pub fn errors(&self) -> u64 {
        self.errors.load(Ordering::Relaxed)
    }

    /// Connects to `url` (`sqlite://file?mode=rwc`, `sqlite::memory:`, `postgres://...`) and
    /// applies the migrations.
    pub async fn connect(url: &str, max_connections: u32) -> Result<Db, sqlx::Error> {
        sqlx::any::install_default_drivers();
        let pool = AnyPoolOptions::new()
            .max_connections(max_connections)
            .acquire_timeout(Duration::from_secs(5))
            .connect(url)
            .await?;
        migrator(url).run(&pool).await?;
        if url.starts_with("sqlite") && !url.contains(":memory:") {
            // Write-ahead logging lets replicas on one file read while another writes, and
            // makes the decision log's batched commits cheaper; the mode is kept in the file.
            sqlx::query("PRAGMA journal_mode = WAL").execute(&pool).await?;
        }
        Ok(Db { pool, sqlite: !url.starts_with("postgres"), errors: Arc::default() })
    }

    /// Whether the database answers within a second (health checks must not hang on it).
    pub async fn ping(&self) -> bool {
        let query = sqlx::query("SELECT 1").execute(&self.pool);
        let ok = matches!(tokio::time::timeout(Duration::from_secs(1), query).await, Ok(Ok(_)));
        if !ok {
            self.errors.fetch_add(1, Ordering::Relaxed);
        }
        ok
    }

    /// Runs one statement (tests simulate outages with it).
    #[cfg(test)]
    pub async fn execute_for_tests(&self, sql: &str) {
        sqlx::query(sqlx::AssertSqlSafe(sql.to_owned())).execute(&self.pool).await.unwrap();
    }

    /// Closes the pool, waiting for connections to be returned.
    pub async fn close(&self) {
        self.pool.close().await;
    }
}

/// Unix milliseconds now: the timestamps the tables store.
pub fn now_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_millis()).unwrap_or(i64::MAX))
}
