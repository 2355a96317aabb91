//! A/B experiments: `POST|GET /v1/experiments`, `GET /v1/experiments/{name}`,
//! `POST /v1/experiments/{name}/stop` and `GET /v1/experiments/{name}/report` (the handlers
//! are in [`experiment_routes`](crate::experiment_routes)).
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

use std::collections::HashSet;
use std::sync::Arc;
use std::time::Duration;

use dcmrta_api::{Arm, Experiment, NewExperiment, Unit};

use super::cache::{Cached, Expiring, stale_or_unavailable};
use super::db::now_ms;
use super::db::{Db, StoredExperiment};
use super::problem::{ApiError, ProblemKind};
use dcmrta_stats::{arm_index, unit_hash};

/// Most arms of one experiment.
pub const MAX_ARMS: usize = 16;
/// Largest weight of one arm.
pub const MAX_WEIGHT: u32 = 1_000_000;
/// Default minimum number of outcomes per arm before a report calls a winner.
pub const DEFAULT_MIN_OUTCOMES: u64 = 30;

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
pub(crate) fn from_stored(s: StoredExperiment) -> Result<Experiment, ApiError> {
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
pub(crate) fn parse_new(e: NewExperiment, now: i64) -> Result<StoredExperiment, ApiError> {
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

    pub(crate) fn forget(&self, name: &str) {
        self.cache.forget(name);
    }
}

/// No experiment `name`: 404 for its own resource, `kind` (422) for a request naming it.
pub(crate) fn unknown_experiment(name: &str, kind: ProblemKind) -> ApiError {
    let detail = format!("no experiment named '{name}'");
    if kind == ProblemKind::NotFound {
        ApiError::NotFound(detail)
    } else {
        ApiError::unprocessable(kind, detail)
    }
}
