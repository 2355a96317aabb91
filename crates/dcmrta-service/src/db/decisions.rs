//! The `decisions` table: the decision log, written in batches by the log's writer.

use sqlx::Row;

use dcmrta_stats::report::UnitOutcomes;

use super::Db;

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
    /// The request's fleet id.
    pub fleet: Option<String>,
    /// The request's clock, seconds.
    pub time_s: Option<f64>,
    /// The switchback window of `time_s`.
    pub window_index: Option<i64>,
    /// Whether the analysis counts it (not in a switchback window's burn-in).
    pub analysed: bool,
}

/// Binds one decision's 15 columns in table order.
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
        .bind(r.fleet.clone())
        .bind(r.time_s)
        .bind(r.window_index)
        .bind(i64::from(r.analysed))
}

impl Db {
    /// Inserts decisions in one transaction (statements of up to 100 rows): all or none.
    ///
    /// Idempotent: a row whose id is already stored is skipped (`ON CONFLICT (id) DO
    /// NOTHING`). A commit can reach the database while its acknowledgement is lost with the
    /// connection; the decision log then retries the same batch, which must succeed instead of
    /// failing on the ids it already wrote, forever.
    ///
    /// On SQLite the placeholders are anonymous `?`: binding looks each parameter's name up
    /// by a linear scan of the statement's names, so a 1100-parameter statement with `$N`
    /// names costs quadratically (it took a third of the process's CPU under load), while `?`
    /// parameters have no names to scan. PostgreSQL numbers them `$N`. Full chunks reuse one
    /// prepared statement per connection.
    pub async fn insert_decisions(&self, rows: &[DecisionRow]) -> Result<(), sqlx::Error> {
        const COLUMNS: usize = 15;
        let mut tx = self.pool.begin().await?;
        for chunk in rows.chunks(100) {
            let mut sql = String::from(
                "INSERT INTO decisions (id, decided_at_ms, layout, policy, version, free_robot, \
                 task_id, candidates, latency_us, experiment, arm, fleet, time_s, window_index, \
                 analysed) VALUES ",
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
            sql.push_str(" ON CONFLICT (id) DO NOTHING");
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
             latency_us, experiment, arm, fleet, time_s, window_index, analysed FROM decisions \
             ORDER BY decided_at_ms, id LIMIT $1",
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
                    fleet: r.try_get(11)?,
                    time_s: r.try_get(12)?,
                    window_index: r.try_get(13)?,
                    analysed: r.try_get::<i64, _>(14)? != 0,
                })
            })
            .collect()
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

    /// The candidate units of analysis of an experiment: its analysed decisions grouped by arm,
    /// fleet and window (switchback) or by arm and fleet (fleet), with their outcomes.
    pub async fn units(&self, experiment: &str) -> Result<Vec<UnitOutcomes>, sqlx::Error> {
        let rows = sqlx::query(
            "SELECT d.arm, COALESCE(d.fleet, ''), d.window_index, COUNT(*), COUNT(o.ttd), \
             AVG(o.ttd), MIN(d.time_s), MAX(d.time_s) FROM decisions d LEFT JOIN outcomes o ON \
             o.decision_id = d.id WHERE d.experiment = $1 AND d.arm IS NOT NULL AND d.analysed \
             = 1 GROUP BY d.arm, COALESCE(d.fleet, ''), d.window_index",
        )
        .bind(experiment.to_owned())
        .fetch_all(&self.pool)
        .await?;
        rows.iter()
            .map(|r| {
                Ok(UnitOutcomes {
                    arm: r.try_get(0)?,
                    fleet: r.try_get(1)?,
                    window: r.try_get(2)?,
                    decisions: r.try_get(3)?,
                    outcomes: r.try_get(4)?,
                    mean_ttd: r.try_get(5)?,
                    first_s: r.try_get(6)?,
                    last_s: r.try_get(7)?,
                })
            })
            .collect()
    }

    /// Every fleet's clock in an experiment: the latest `time_s` of its decisions.
    pub async fn clocks(&self, experiment: &str) -> Result<Vec<(String, f64)>, sqlx::Error> {
        let rows = sqlx::query(
            "SELECT COALESCE(fleet, ''), MAX(time_s) FROM decisions WHERE experiment = $1 AND \
             time_s IS NOT NULL GROUP BY COALESCE(fleet, '')",
        )
        .bind(experiment.to_owned())
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(|r| Ok((r.try_get(0)?, r.try_get(1)?))).collect()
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
}
