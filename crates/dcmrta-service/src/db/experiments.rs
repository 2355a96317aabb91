//! The `experiments` table: A/B experiments and their schedule.

use sqlx::Row;

use super::Db;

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
    /// Switchback window, seconds.
    pub window_s: Option<f64>,
    /// Switchback burn-in, seconds.
    pub burn_in_s: Option<f64>,
    /// Units per arm of the fixed horizon.
    pub planned_units: Option<i64>,
    /// Created with `allow_interference`.
    pub allow_interference: bool,
    /// Unix milliseconds of creation.
    pub created_at_ms: i64,
    /// Requests are routed from this time on (always, if `None`).
    pub starts_at_ms: Option<i64>,
    /// Requests are refused from this time on (never, if `None`).
    pub stops_at_ms: Option<i64>,
    /// When it was stopped through the API.
    pub stopped_at_ms: Option<i64>,
}

const EXPERIMENT_COLUMNS: &str = "name, arms, unit, min_outcomes, created_at_ms, starts_at_ms, \
     stops_at_ms, stopped_at_ms, window_s, burn_in_s, planned_units, allow_interference";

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
        window_s: r.try_get(8)?,
        burn_in_s: r.try_get(9)?,
        planned_units: r.try_get(10)?,
        allow_interference: r.try_get::<i64, _>(11)? != 0,
    })
}

impl Db {
    /// Inserts a new experiment; `false` if one of that name exists.
    pub async fn insert_experiment(&self, e: &StoredExperiment) -> Result<bool, sqlx::Error> {
        let sql = format!(
            "INSERT INTO experiments ({EXPERIMENT_COLUMNS}) VALUES ($1, $2, $3, $4, $5, $6, $7, \
             $8, $9, $10, $11, $12) ON CONFLICT (name) DO NOTHING"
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
            .bind(e.window_s)
            .bind(e.burn_in_s)
            .bind(e.planned_units)
            .bind(i64::from(e.allow_interference))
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
}
