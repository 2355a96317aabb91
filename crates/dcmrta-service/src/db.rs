//! The database: one `sqlx::AnyPool` for SQLite or PostgreSQL, migrations, and the few queries
//! the service makes (layouts and the decision log).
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
use sqlx::{AnyPool, Row, SqlStr};

use crate::problem::ApiError;

/// A connected, migrated database.
#[derive(Debug, Clone)]
pub struct Db {
    pool: AnyPool,
    /// SQLite (else PostgreSQL): the decision log's insert differs.
    sqlite: bool,
    /// Failed operations answered 503 ([`Db::unavailable`]), for `/metrics`.
    errors: Arc<AtomicU64>,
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
    /// The experiment the request named, if any.
    pub experiment: Option<String>,
    /// The experiment's arm that decided (its policy name), if any.
    pub arm: Option<String>,
}

/// An experiment as stored.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredExperiment {
    /// Name (the experiment's id).
    pub name: String,
    /// The arms as JSON text.
    pub arms: String,
    /// `robot`, `fleet` or `request`.
    pub unit: String,
    /// Outcomes per arm before the report calls a winner.
    pub min_outcomes: i64,
    /// Unix milliseconds of creation.
    pub created_at_ms: i64,
    /// Requests are routed from this time on (always, if `None`).
    pub starts_at_ms: Option<i64>,
    /// Requests are refused from this time on (never, if `None`).
    pub stops_at_ms: Option<i64>,
    /// When it was stopped through the API.
    pub stopped_at_ms: Option<i64>,
}

/// An outcome as stored.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredOutcome {
    /// The decision it belongs to.
    pub decision_id: String,
    /// The decision's experiment.
    pub experiment: Option<String>,
    /// The decision's arm.
    pub arm: Option<String>,
    /// Observed travel delay to the pickup, seconds.
    pub ttd: f64,
    /// Observed completion time, seconds.
    pub completion_s: Option<f64>,
    /// Unix milliseconds it was reported.
    pub reported_at_ms: i64,
}

/// Per-arm aggregates of an experiment's outcomes.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmOutcomes {
    /// Arm (policy name).
    pub arm: String,
    /// Number of outcomes.
    pub n: i64,
    /// Mean TTD.
    pub mean: f64,
    /// Sum of squared deviations from `mean` (a second pass, so no cancellation).
    pub sum_sq_dev: f64,
}

const EXPERIMENT_COLUMNS: &str =
    "name, arms, unit, min_outcomes, created_at_ms, starts_at_ms, stops_at_ms, stopped_at_ms";

fn experiment_row(r: &sqlx::any::AnyRow) -> Result<StoredExperiment, sqlx::Error> {
    Ok(StoredExperiment {
        name: r.try_get(0)?,
        arms: r.try_get(1)?,
        unit: r.try_get(2)?,
        min_outcomes: r.try_get(3)?,
        created_at_ms: r.try_get(4)?,
        starts_at_ms: r.try_get(5)?,
        stops_at_ms: r.try_get(6)?,
        stopped_at_ms: r.try_get(7)?,
    })
}

/// Binds one decision's 11 columns in table order.
fn bind_decision<'q>(
    query: sqlx::query::Query<'q, sqlx::Any, sqlx::any::AnyArguments>,
    r: &DecisionRow,
) -> sqlx::query::Query<'q, sqlx::Any, sqlx::any::AnyArguments> {
    query
        .bind(r.id.clone())
        .bind(r.decided_at_ms)
        .bind(r.layout.clone())
        .bind(r.policy.clone())
        .bind(r.version.clone())
        .bind(r.free_robot)
        .bind(r.task_id)
        .bind(r.candidates)
        .bind(r.latency_us)
        .bind(r.experiment.clone())
        .bind(r.arm.clone())
}

fn migrator(url: &str) -> Migrator {
    let migrations: [(&'static str, &'static str); 3] = if url.starts_with("postgres") {
        [
            (include_str!("../../../migrations/postgres/0001_init.sql"), "init (postgres)"),
            (include_str!("../../../migrations/postgres/0002_experiments.sql"), "experiments"),
            (include_str!("../../../migrations/postgres/0003_policies.sql"), "policies"),
        ]
    } else {
        [
            (include_str!("../../../migrations/sqlite/0001_init.sql"), "init (sqlite)"),
            (include_str!("../../../migrations/sqlite/0002_experiments.sql"), "experiments"),
            (include_str!("../../../migrations/sqlite/0003_policies.sql"), "policies"),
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

    /// The pool, for modules that own their tables' queries (`policies`).
    pub(crate) fn pool(&self) -> &AnyPool {
        &self.pool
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
    ///
    /// On SQLite the placeholders are anonymous `?`: binding looks each parameter's name up
    /// by a linear scan of the statement's names, so a 1100-parameter statement with `$N`
    /// names costs quadratically (it took a third of the process's CPU under load), while `?`
    /// parameters have no names to scan. PostgreSQL numbers them `$N`. Full chunks reuse one
    /// prepared statement per connection.
    pub async fn insert_decisions(&self, rows: &[DecisionRow]) -> Result<(), sqlx::Error> {
        const COLUMNS: usize = 11;
        let mut tx = self.pool.begin().await?;
        for chunk in rows.chunks(100) {
            let mut sql = String::from(
                "INSERT INTO decisions (id, decided_at_ms, layout, policy, version, free_robot, \
                 task_id, candidates, latency_us, experiment, arm) VALUES ",
            );
            for i in 0..chunk.len() {
                sql.push_str(if i == 0 { "(" } else { ", (" });
                for c in 0..COLUMNS {
                    if c > 0 {
                        sql.push_str(", ");
                    }
                    if self.sqlite {
                        sql.push('?');
                    } else {
                        sql.push_str(&format!("${}", i * COLUMNS + c + 1));
                    }
                }
                sql.push(')');
            }
            let mut query = sqlx::query(sqlx::AssertSqlSafe(sql));
            for r in chunk {
                query = bind_decision(query, r);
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
             latency_us, experiment, arm FROM decisions ORDER BY decided_at_ms, id LIMIT $1",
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
                    experiment: r.try_get(9)?,
                    arm: r.try_get(10)?,
                })
            })
            .collect()
    }

    /// Inserts a new experiment; `false` if one of that name exists.
    pub async fn insert_experiment(&self, e: &StoredExperiment) -> Result<bool, sqlx::Error> {
        let sql = format!(
            "INSERT INTO experiments ({EXPERIMENT_COLUMNS}) VALUES ($1, $2, $3, $4, $5, $6, $7, \
             $8) ON CONFLICT (name) DO NOTHING"
        );
        let done = sqlx::query(sqlx::AssertSqlSafe(sql))
            .bind(e.name.clone())
            .bind(e.arms.clone())
            .bind(e.unit.clone())
            .bind(e.min_outcomes)
            .bind(e.created_at_ms)
            .bind(e.starts_at_ms)
            .bind(e.stops_at_ms)
            .bind(e.stopped_at_ms)
            .execute(&self.pool)
            .await?;
        Ok(done.rows_affected() > 0)
    }

    /// The experiment `name`, if any.
    pub async fn experiment(&self, name: &str) -> Result<Option<StoredExperiment>, sqlx::Error> {
        let sql = format!("SELECT {EXPERIMENT_COLUMNS} FROM experiments WHERE name = $1");
        let row = sqlx::query(sqlx::AssertSqlSafe(sql))
            .bind(name.to_owned())
            .fetch_optional(&self.pool)
            .await?;
        row.as_ref().map(experiment_row).transpose()
    }

    /// All experiments, newest first.
    pub async fn experiments(&self) -> Result<Vec<StoredExperiment>, sqlx::Error> {
        let sql = format!(
            "SELECT {EXPERIMENT_COLUMNS} FROM experiments ORDER BY created_at_ms DESC, name"
        );
        let rows = sqlx::query(sqlx::AssertSqlSafe(sql)).fetch_all(&self.pool).await?;
        rows.iter().map(experiment_row).collect()
    }

    /// Marks an experiment stopped at `at_ms` (keeping an earlier stop); `false` if unknown.
    pub async fn stop_experiment(&self, name: &str, at_ms: i64) -> Result<bool, sqlx::Error> {
        let done = sqlx::query(
            "UPDATE experiments SET stopped_at_ms = COALESCE(stopped_at_ms, $2) WHERE name = $1",
        )
        .bind(name.to_owned())
        .bind(at_ms)
        .execute(&self.pool)
        .await?;
        Ok(done.rows_affected() > 0)
    }

    /// The experiment and arm of a logged decision: `None` if it is not (yet) in the database.
    #[allow(clippy::type_complexity)]
    pub async fn decision_arm(
        &self,
        id: &str,
    ) -> Result<Option<(Option<String>, Option<String>)>, sqlx::Error> {
        let row = sqlx::query("SELECT experiment, arm FROM decisions WHERE id = $1")
            .bind(id.to_owned())
            .fetch_optional(&self.pool)
            .await?;
        row.map(|r| Ok((r.try_get(0)?, r.try_get(1)?))).transpose()
    }

    /// Stores an outcome unless one exists for the decision; returns the stored one when
    /// there was one already (the new one is then not written).
    pub async fn insert_outcome(
        &self,
        o: &StoredOutcome,
    ) -> Result<Option<StoredOutcome>, sqlx::Error> {
        let done = sqlx::query(
            "INSERT INTO outcomes (decision_id, experiment, arm, ttd, completion_s, \
             reported_at_ms) VALUES ($1, $2, $3, $4, $5, $6) ON CONFLICT (decision_id) DO NOTHING",
        )
        .bind(o.decision_id.clone())
        .bind(o.experiment.clone())
        .bind(o.arm.clone())
        .bind(o.ttd)
        .bind(o.completion_s)
        .bind(o.reported_at_ms)
        .execute(&self.pool)
        .await?;
        if done.rows_affected() > 0 {
            return Ok(None);
        }
        let row = sqlx::query(
            "SELECT decision_id, experiment, arm, ttd, completion_s, reported_at_ms FROM \
             outcomes WHERE decision_id = $1",
        )
        .bind(o.decision_id.clone())
        .fetch_one(&self.pool)
        .await?;
        Ok(Some(StoredOutcome {
            decision_id: row.try_get(0)?,
            experiment: row.try_get(1)?,
            arm: row.try_get(2)?,
            ttd: row.try_get(3)?,
            completion_s: row.try_get(4)?,
            reported_at_ms: row.try_get(5)?,
        }))
    }

    /// Decisions logged per arm of an experiment.
    pub async fn decisions_per_arm(
        &self,
        experiment: &str,
    ) -> Result<Vec<(String, i64)>, sqlx::Error> {
        let rows = sqlx::query(
            "SELECT arm, COUNT(*) FROM decisions WHERE experiment = $1 AND arm IS NOT NULL \
             GROUP BY arm ORDER BY arm",
        )
        .bind(experiment.to_owned())
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(|r| Ok((r.try_get(0)?, r.try_get(1)?))).collect()
    }

    /// Outcome count, mean TTD and sum of squared deviations per arm of an experiment (two
    /// passes: the means, then the deviations from them).
    pub async fn outcomes_per_arm(
        &self,
        experiment: &str,
    ) -> Result<Vec<ArmOutcomes>, sqlx::Error> {
        let rows = sqlx::query(
            "SELECT arm, COUNT(*), AVG(ttd) FROM outcomes WHERE experiment = $1 AND arm IS NOT \
             NULL GROUP BY arm ORDER BY arm",
        )
        .bind(experiment.to_owned())
        .fetch_all(&self.pool)
        .await?;
        let mut out = Vec::with_capacity(rows.len());
        for r in &rows {
            let arm: String = r.try_get(0)?;
            let n: i64 = r.try_get(1)?;
            let mean: f64 = r.try_get(2)?;
            let row = sqlx::query(
                "SELECT SUM((ttd - $3) * (ttd - $3)) FROM outcomes WHERE experiment = $1 AND \
                 arm = $2",
            )
            .bind(experiment.to_owned())
            .bind(arm.clone())
            .bind(mean)
            .fetch_one(&self.pool)
            .await?;
            let sum_sq_dev: Option<f64> = row.try_get(0)?;
            out.push(ArmOutcomes { arm, n, mean, sum_sq_dev: sum_sq_dev.unwrap_or(0.0) });
        }
        Ok(out)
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
