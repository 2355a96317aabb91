//! A/B experiments: `POST|GET /v1/experiments`, `GET /v1/experiments/{name}`,
//! `POST /v1/experiments/{name}/stop` and `GET /v1/experiments/{name}/report` (the handlers
//! are in [`routes`]).
//!
//! An experiment has a name (its id), two or more arms `{policy, weight}` and an assignment
//! unit. An allocation request that names the experiment instead of a policy is routed to an
//! arm by [`unit_hash`] of the experiment name and the request's unit id:
//!
//! - `robot`: the free robot's id (in decimal), so a robot always runs under one arm;
//! - `fleet`: the request's `fleet` field, so a whole fleet (warehouse) runs under one arm;
//! - `request`: the decision id (a fresh v4 UUID), so every decision is drawn independently.
//!
//! The hash depends on nothing but those two strings, so every replica routes a unit to the
//! same arm without sharing memory, and a unit stays in its arm for the experiment's life.
//! Experiments live in the database; a replica caches each one for the registry's TTL (so a
//! stop made through another replica is seen within `--layout-ttl-secs`).
//!
//! The report is computed from the database (decisions per arm from the decision log, outcome
//! statistics from the outcomes table), so it counts the work of every replica.

use std::collections::{HashMap, HashSet};
use std::sync::Arc;
use std::time::Duration;

use dcmrta_api::{Arm, ArmReport, Comparison, Experiment, NewExperiment, Report, Unit};

use super::cache::{Cached, Expiring, stale_or_unavailable};
use super::db::now_ms;
use super::db::{Db, StoredExperiment};
use super::problem::{ApiError, ProblemKind};
use dcmrta_stats::{Sample, arm_index, unit_hash, welch};

pub mod routes;

/// Most arms of one experiment.
pub const MAX_ARMS: usize = 16;
/// Largest weight of one arm.
pub const MAX_WEIGHT: u32 = 1_000_000;
/// Default minimum number of outcomes per arm before a report calls a winner.
pub const DEFAULT_MIN_OUTCOMES: u64 = 30;
/// Significance level of the report's verdict (before the Bonferroni correction).
pub const ALPHA: f64 = 0.05;

/// `scheduled`, `running` or `stopped` at Unix milliseconds `now`.
fn status_at(e: &Experiment, now: i64) -> &'static str {
    if e.stopped_at_ms.is_some() || e.stops_at_ms.is_some_and(|t| now >= t) {
        "stopped"
    } else if e.starts_at_ms.is_some_and(|t| now < t) {
        "scheduled"
    } else {
        "running"
    }
}

/// The experiment as the API shows it, from its database row.
fn from_stored(s: StoredExperiment) -> Result<Experiment, ApiError> {
    let arms: Vec<Arm> = serde_json::from_str(&s.arms).map_err(|e| {
        ApiError::Internal(format!("stored experiment '{}' has unreadable arms: {e}", s.name))
    })?;
    let unit = s.unit.parse::<Unit>().map_err(|_| {
        ApiError::Internal(format!("stored experiment '{}' has unit {:?}", s.name, s.unit))
    })?;
    let mut e = Experiment {
        name: s.name,
        arms,
        unit,
        status: String::new(),
        min_outcomes: u64::try_from(s.min_outcomes).unwrap_or(DEFAULT_MIN_OUTCOMES),
        created_at_ms: s.created_at_ms,
        starts_at_ms: s.starts_at_ms,
        stops_at_ms: s.stops_at_ms,
        stopped_at_ms: s.stopped_at_ms,
    };
    e.status = status_at(&e, now_ms()).to_owned();
    Ok(e)
}

/// Whether requests may be routed to `e` now; the problem to answer otherwise.
pub fn check_running(e: &Experiment) -> Result<(), ApiError> {
    match status_at(e, now_ms()) {
        "running" => Ok(()),
        status => Err(ApiError::unprocessable(
            ProblemKind::ExperimentNotRunning,
            format!(
                "experiment '{}' is {status}; name a policy instead, or start a new experiment",
                e.name
            ),
        )),
    }
}

/// The index of the arm of `e` that `unit` is assigned to ([`dcmrta_stats::assign`]).
pub fn arm_for(e: &Experiment, unit: &str) -> usize {
    arm_index(e.arms.iter().map(|a| a.weight), unit_hash(&e.name, unit))
}

fn check_name(name: &str) -> Result<(), ApiError> {
    super::names::check(name, "experiment name", ProblemKind::InvalidExperimentName)
}

/// Checks a new experiment and gives its database row.
fn parse_new(e: NewExperiment, now: i64) -> Result<StoredExperiment, ApiError> {
    check_name(&e.name)?;
    if e.arms.len() < 2 || e.arms.len() > MAX_ARMS {
        return Err(ApiError::unprocessable(
            ProblemKind::InvalidArms,
            format!("an experiment has 2 to {MAX_ARMS} arms, not {}", e.arms.len()),
        ));
    }
    let mut seen = HashSet::new();
    for arm in &e.arms {
        if !seen.insert(arm.policy.as_str()) {
            return Err(ApiError::unprocessable(
                ProblemKind::InvalidArms,
                format!("policy '{}' is in more than one arm", arm.policy),
            ));
        }
        if arm.weight == 0 || arm.weight > MAX_WEIGHT {
            return Err(ApiError::unprocessable(
                ProblemKind::InvalidArms,
                format!("arm '{}': weight {} is outside 1..={MAX_WEIGHT}", arm.policy, arm.weight),
            ));
        }
    }
    let min_outcomes = e.min_outcomes.unwrap_or(DEFAULT_MIN_OUTCOMES);
    if !(2..=1_000_000_000).contains(&min_outcomes) {
        return Err(ApiError::unprocessable(
            ProblemKind::InvalidMinOutcomes,
            format!("min_outcomes {min_outcomes} is outside 2..=1000000000"),
        ));
    }
    for (what, t) in [("starts_at_ms", e.starts_at_ms), ("stops_at_ms", e.stops_at_ms)] {
        if t.is_some_and(|t| t < 0) {
            return Err(ApiError::unprocessable(
                ProblemKind::InvalidTime,
                format!("{what} must be Unix milliseconds ≥ 0"),
            ));
        }
    }
    if let (Some(start), Some(stop)) = (e.starts_at_ms, e.stops_at_ms)
        && stop <= start
    {
        return Err(ApiError::unprocessable(
            ProblemKind::InvalidTime,
            format!("stops_at_ms {stop} is not after starts_at_ms {start}"),
        ));
    }
    let arms = serde_json::to_string(&e.arms)
        .map_err(|e| ApiError::Internal(format!("arms do not serialise: {e}")))?;
    Ok(StoredExperiment {
        name: e.name,
        arms,
        unit: e.unit.to_string(),
        min_outcomes: i64::try_from(min_outcomes).unwrap_or(i64::MAX),
        created_at_ms: now,
        starts_at_ms: e.starts_at_ms,
        stops_at_ms: e.stops_at_ms,
        stopped_at_ms: None,
    })
}

/// The experiments one replica has looked up, each kept for `ttl`.
pub struct ExperimentCache {
    cache: Expiring<Arc<Experiment>>,
}

impl ExperimentCache {
    /// An empty cache whose entries are re-read from the database after `ttl`.
    pub fn new(ttl: Duration) -> Self {
        ExperimentCache { cache: Expiring::new(ttl) }
    }

    /// The experiment `name` for routing a request: from the cache while fresh, else from the
    /// database (a stale copy is used while the database is unavailable).
    pub async fn get(&self, db: &Db, name: &str) -> Result<Arc<Experiment>, ApiError> {
        let cached = self.cache.peek(name);
        if let Some(Cached { value, fresh: true }) = &cached {
            return Ok(Arc::clone(value));
        }
        let stored = match db.experiment(name).await {
            Ok(s) => s,
            Err(e) => return stale_or_unavailable(cached, db, e),
        };
        let Some(stored) = stored else {
            self.cache.forget(name);
            return Err(unknown_experiment(name, ProblemKind::UnknownExperiment));
        };
        let experiment = Arc::new(from_stored(stored)?);
        self.cache.put(name, Arc::clone(&experiment));
        Ok(experiment)
    }

    fn forget(&self, name: &str) {
        self.cache.forget(name);
    }
}

/// No experiment `name`: 404 for its own resource, `kind` (422) for a request naming it.
fn unknown_experiment(name: &str, kind: ProblemKind) -> ApiError {
    let detail = format!("no experiment named '{name}'");
    if kind == ProblemKind::NotFound {
        ApiError::NotFound(detail)
    } else {
        ApiError::unprocessable(kind, detail)
    }
}

fn fmt_s(x: f64) -> String {
    format!("{x:.2}")
}

fn fmt_p(p: f64) -> String {
    if p < 0.001 { "p < 0.001".to_owned() } else { format!("p = {p:.3}") }
}

/// The report from the per-arm counts and outcome moments.
pub fn build_report(
    e: &Experiment,
    decisions: &HashMap<String, i64>,
    outcomes: &[super::db::ArmOutcomes],
) -> Report {
    let samples: Vec<Option<Sample>> = e
        .arms
        .iter()
        .map(|a| {
            outcomes.iter().find(|o| o.arm == a.policy).map(|o| {
                Sample::from_moments(u64::try_from(o.n).unwrap_or(0), o.mean, o.sum_sq_dev)
            })
        })
        .collect();
    let arms: Vec<ArmReport> = e
        .arms
        .iter()
        .zip(&samples)
        .map(|(a, s)| ArmReport {
            policy: a.policy.clone(),
            weight: a.weight,
            decisions: decisions.get(&a.policy).map_or(0, |&n| u64::try_from(n).unwrap_or(0)),
            outcomes: s.map_or(0, |s| s.n),
            mean_ttd: s.filter(|s| s.n > 0).map(|s| s.mean),
            sd_ttd: s.filter(|s| s.n > 1).map(|s| s.var.sqrt()),
            ci95: s.and_then(|s| s.ci95_half_width().map(|h| [s.mean - h, s.mean + h])),
        })
        .collect();
    let comparisons_wanted = e.arms.len().saturating_sub(1).max(1);
    let significance = ALPHA / comparisons_wanted as f64;
    let control = samples[0];
    let mut comparisons = Vec::new();
    for (i, s) in samples.iter().enumerate().skip(1) {
        if let (Some(c), Some(s)) = (control, s)
            && let Some(w) = welch(&c, s)
        {
            comparisons.push(Comparison {
                control: e.arms[0].policy.clone(),
                treatment: e.arms[i].policy.clone(),
                difference: w.difference,
                ci95: [w.difference - w.ci95_half_width, w.difference + w.ci95_half_width],
                t: w.t,
                df: w.df,
                p_value: w.p_value,
            });
        }
    }
    let short: Vec<&ArmReport> = arms.iter().filter(|a| a.outcomes < e.min_outcomes).collect();
    let verdict = if !short.is_empty() {
        format!(
            "Not enough data to call a winner: {} {} fewer than the {} outcomes per arm needed ({}).",
            short.iter().map(|a| a.policy.as_str()).collect::<Vec<_>>().join(", "),
            if short.len() == 1 { "has" } else { "have" },
            e.min_outcomes,
            arms.iter()
                .map(|a| format!("{}: {}", a.policy, a.outcomes))
                .collect::<Vec<_>>()
                .join(", ")
        )
    } else if comparisons.len() < e.arms.len() - 1 {
        "No comparison is possible: an arm's TTDs have no spread.".to_owned()
    } else {
        comparisons
            .iter()
            .map(|c| {
                let ci = format!(
                    "{} s (95% CI {} to {} s, {})",
                    fmt_s(c.difference),
                    fmt_s(c.ci95[0]),
                    fmt_s(c.ci95[1]),
                    fmt_p(c.p_value)
                );
                if c.p_value < significance {
                    let better =
                        if c.difference < 0.0 { "lower (better)" } else { "higher (worse)" };
                    format!("{} has a {better} mean TTD than {}: {ci}.", c.treatment, c.control)
                } else {
                    format!(
                        "No significant difference between {} and {}: {ci}; keep collecting or \
                         accept that they perform alike.",
                        c.treatment, c.control
                    )
                }
            })
            .collect::<Vec<_>>()
            .join(" ")
    };
    Report {
        experiment: e.name.clone(),
        status: e.status.clone(),
        min_outcomes: e.min_outcomes,
        significance,
        arms,
        comparisons,
        verdict,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arms(weights: &[u32]) -> Vec<Arm> {
        weights
            .iter()
            .enumerate()
            .map(|(i, &w)| Arm { policy: format!("p{i}"), weight: w })
            .collect()
    }

    fn experiment(arms: Vec<Arm>, min_outcomes: u64) -> Experiment {
        Experiment {
            name: "e".into(),
            arms,
            unit: Unit::Request,
            status: "running".into(),
            min_outcomes,
            created_at_ms: 0,
            starts_at_ms: None,
            stops_at_ms: None,
            stopped_at_ms: None,
        }
    }

    fn moments(arm: &str, n: i64, mean: f64, sd: f64) -> super::super::db::ArmOutcomes {
        super::super::db::ArmOutcomes {
            arm: arm.into(),
            n,
            mean,
            sum_sq_dev: sd * sd * (n - 1) as f64,
        }
    }

    /// Three arms: two comparisons, each at 0.05 / 2; one clear, one not.
    #[test]
    fn reports_correct_for_several_comparisons_and_refuse_small_samples() {
        let e = experiment(arms(&[1, 1, 1]), 30);
        let decisions = HashMap::from([("p0".to_owned(), 100), ("p1".to_owned(), 100)]);
        let outcomes = [
            moments("p0", 100, 10.0, 3.0),
            moments("p1", 100, 8.0, 3.0),
            moments("p2", 100, 9.7, 3.0),
        ];
        let r = build_report(&e, &decisions, &outcomes);
        assert_eq!(r.significance, 0.025);
        assert_eq!(r.comparisons.len(), 2);
        assert_eq!(r.arms[2].decisions, 0, "no decision rows for p2");
        let c = &r.comparisons[0];
        assert!((c.difference + 2.0).abs() < 1e-12 && c.p_value < 1e-4, "{c:?}");
        assert!(r.comparisons[1].p_value > 0.025, "{:?}", r.comparisons[1]);
        assert!(r.verdict.starts_with("p1 has a lower (better) mean TTD than p0"), "{}", r.verdict);
        assert!(r.verdict.contains("No significant difference between p2 and p0"), "{}", r.verdict);
        let ci = r.arms[0].ci95.unwrap();
        assert!(
            (ci[1] - ci[0] - 2.0 * 1.984_217 * 0.3).abs() < 1e-5,
            "t(0.975, 99) · sd/√n: {ci:?}"
        );
        // Below the minimum sample the verdict refuses, whatever the p-value.
        let r = build_report(&experiment(arms(&[1, 1]), 200), &decisions, &outcomes[..2]);
        assert!(r.verdict.starts_with("Not enough data"), "{}", r.verdict);
        assert_eq!(r.comparisons.len(), 1, "the numbers are still shown");
        // No outcomes at all.
        let r = build_report(&experiment(arms(&[1, 1]), 30), &HashMap::new(), &[]);
        assert!(r.comparisons.is_empty() && r.arms[0].mean_ttd.is_none());
        // No spread in either arm: nothing to test.
        let flat = [moments("p0", 40, 5.0, 0.0), moments("p1", 40, 5.0, 0.0)];
        let r = build_report(&experiment(arms(&[1, 1]), 30), &decisions, &flat);
        assert!(r.verdict.starts_with("No comparison is possible"), "{}", r.verdict);
    }
}
