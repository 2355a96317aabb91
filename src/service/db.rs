//! The database: one `sqlx::AnyPool` for SQLite or PostgreSQL, migrations, and the few queries
//! the service makes (layouts and the decision log).
//!
//! Queries use `$N` placeholders, which both SQLite and PostgreSQL accept, so each is written
//! once. Migrations are compiled into the binary (`migrations/sqlite`, `migrations/postgres`)
//! and applied at start; the backend is chosen by the URL scheme.

use std::borrow::Cow;
use std::time::Duration;

use sqlx::any::AnyPoolOptions;
use sqlx::migrate::{Migration, MigrationType, Migrator};
use sqlx::{AnyPool, Row, SqlStr};

/// A connected, migrated database.
#[derive(Debug, Clone)]
pub struct Db {
    pool: AnyPool,
}

/// A registered layout as stored.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredLayout {
    /// Registry name.
    pub name: String,
    /// The uploaded text.
    pub source: String,
    /// Columns.
    pub width: i64,
    /// Rows.
    pub height: i64,
    /// Changes on every write.
    pub revision: String,
    /// Unix milliseconds of the last write.
    pub updated_at_ms: i64,
}

/// One decision as logged.
#[derive(Debug, Clone, PartialEq)]
pub struct DecisionRow {
    /// The decision's UUID.
    pub id: String,
    /// Unix milliseconds.
    pub decided_at_ms: i64,
    /// Layout name (`direct:WxH` for the direct metric).
    pub layout: String,
    /// Policy name.
    pub policy: String,
    /// Policy version.
    pub version: String,
    /// The free robot's id.
    pub free_robot: i64,
    /// The chosen task's id.
    pub task_id: i64,
    /// Number of queued tasks the policy chose from.
    pub candidates: i64,
    /// Time to decide, in microseconds.
    pub latency_us: i64,
}

fn migrator(url: &str) -> Migrator {
    let (sql, description): (&'static str, &'static str) = if url.starts_with("postgres") {
        (include_str!("../../migrations/postgres/0001_init.sql"), "init (postgres)")
    } else {
        (include_str!("../../migrations/sqlite/0001_init.sql"), "init (sqlite)")
    };
    Migrator::with_migrations(vec![Migration::new(
        1,
        Cow::Borrowed(description),
        MigrationType::Simple,
        SqlStr::from_static(sql),
        false,
    )])
}

impl Db {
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
        Ok(Db { pool })
    }

    /// Whether the database answers within a second (health checks must not hang on it).
    pub async fn ping(&self) -> bool {
        let query = sqlx::query("SELECT 1").execute(&self.pool);
        matches!(tokio::time::timeout(Duration::from_secs(1), query).await, Ok(Ok(_)))
    }

    /// The registered layout `name`, if any.
    pub async fn layout(&self, name: &str) -> Result<Option<StoredLayout>, sqlx::Error> {
        let row = sqlx::query(
            "SELECT name, source, width, height, revision, updated_at_ms FROM layouts \
             WHERE name = $1",
        )
        .bind(name.to_owned())
        .fetch_optional(&self.pool)
        .await?;
        row.map(|r| {
            Ok(StoredLayout {
                name: r.try_get(0)?,
                source: r.try_get(1)?,
                width: r.try_get(2)?,
                height: r.try_get(3)?,
                revision: r.try_get(4)?,
                updated_at_ms: r.try_get(5)?,
            })
        })
        .transpose()
    }

    /// The revision of the registered layout `name`, if any (cheaper than [`Db::layout`]).
    pub async fn layout_revision(&self, name: &str) -> Result<Option<String>, sqlx::Error> {
        let row = sqlx::query("SELECT revision FROM layouts WHERE name = $1")
            .bind(name.to_owned())
            .fetch_optional(&self.pool)
            .await?;
        row.map(|r| r.try_get(0)).transpose()
    }

    /// All registered layouts without their source, ordered by name.
    pub async fn layouts(&self) -> Result<Vec<StoredLayout>, sqlx::Error> {
        let rows = sqlx::query(
            "SELECT name, width, height, revision, updated_at_ms FROM layouts ORDER BY name",
        )
        .fetch_all(&self.pool)
        .await?;
        rows.into_iter()
            .map(|r| {
                Ok(StoredLayout {
                    name: r.try_get(0)?,
                    source: String::new(),
                    width: r.try_get(1)?,
                    height: r.try_get(2)?,
                    revision: r.try_get(3)?,
                    updated_at_ms: r.try_get(4)?,
                })
            })
            .collect()
    }

    /// Inserts or replaces a layout; returns whether it existed before.
    pub async fn put_layout(&self, layout: &StoredLayout) -> Result<bool, sqlx::Error> {
        let mut tx = self.pool.begin().await?;
        let existed = sqlx::query("SELECT 1 FROM layouts WHERE name = $1")
            .bind(layout.name.clone())
            .fetch_optional(&mut *tx)
            .await?
            .is_some();
        sqlx::query(
            "INSERT INTO layouts (name, source, width, height, revision, updated_at_ms) \
             VALUES ($1, $2, $3, $4, $5, $6) \
             ON CONFLICT (name) DO UPDATE SET source = excluded.source, \
             width = excluded.width, height = excluded.height, revision = excluded.revision, \
             updated_at_ms = excluded.updated_at_ms",
        )
        .bind(layout.name.clone())
        .bind(layout.source.clone())
        .bind(layout.width)
        .bind(layout.height)
        .bind(layout.revision.clone())
        .bind(layout.updated_at_ms)
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(existed)
    }

    /// Deletes a layout; returns whether it existed.
    pub async fn delete_layout(&self, name: &str) -> Result<bool, sqlx::Error> {
        let done = sqlx::query("DELETE FROM layouts WHERE name = $1")
            .bind(name.to_owned())
            .execute(&self.pool)
            .await?;
        Ok(done.rows_affected() > 0)
    }

    /// Inserts decisions in one transaction (statements of up to 100 rows): all or none.
    pub async fn insert_decisions(&self, rows: &[DecisionRow]) -> Result<(), sqlx::Error> {
        const COLUMNS: usize = 9;
        let mut tx = self.pool.begin().await?;
        // Full chunks reuse one prepared statement; 900 parameters is far below the limits.
        for chunk in rows.chunks(100) {
            let mut sql = String::from(
                "INSERT INTO decisions (id, decided_at_ms, layout, policy, version, free_robot, \
                 task_id, candidates, latency_us) VALUES ",
            );
            for i in 0..chunk.len() {
                if i > 0 {
                    sql.push_str(", ");
                }
                sql.push('(');
                for c in 0..COLUMNS {
                    if c > 0 {
                        sql.push_str(", ");
                    }
                    sql.push_str(&format!("${}", i * COLUMNS + c + 1));
                }
                sql.push(')');
            }
            let mut query = sqlx::query(sqlx::AssertSqlSafe(sql));
            for r in chunk {
                query = query
                    .bind(r.id.clone())
                    .bind(r.decided_at_ms)
                    .bind(r.layout.clone())
                    .bind(r.policy.clone())
                    .bind(r.version.clone())
                    .bind(r.free_robot)
                    .bind(r.task_id)
                    .bind(r.candidates)
                    .bind(r.latency_us);
            }
            query.execute(&mut *tx).await?;
        }
        tx.commit().await
    }

    /// Logged decisions, oldest first (for tests).
    #[cfg(test)]
    pub async fn decisions(&self, limit: i64) -> Result<Vec<DecisionRow>, sqlx::Error> {
        let rows = sqlx::query(
            "SELECT id, decided_at_ms, layout, policy, version, free_robot, task_id, candidates, \
             latency_us FROM decisions ORDER BY decided_at_ms, id LIMIT $1",
        )
        .bind(limit)
        .fetch_all(&self.pool)
        .await?;
        rows.into_iter()
            .map(|r| {
                Ok(DecisionRow {
                    id: r.try_get(0)?,
                    decided_at_ms: r.try_get(1)?,
                    layout: r.try_get(2)?,
                    policy: r.try_get(3)?,
                    version: r.try_get(4)?,
                    free_robot: r.try_get(5)?,
                    task_id: r.try_get(6)?,
                    candidates: r.try_get(7)?,
                    latency_us: r.try_get(8)?,
                })
            })
            .collect()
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
