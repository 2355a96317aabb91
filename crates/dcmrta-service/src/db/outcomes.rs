//! The `outcomes` table: the observed outcome of a decision, at most one each.

use sqlx::Row;

use dcmrta_stats::report::ArmOutcomes;

use super::Db;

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

impl Db {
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
}
