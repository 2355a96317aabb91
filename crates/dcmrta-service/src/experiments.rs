//! A/B experiments: `POST|GET /v1/experiments`, `GET /v1/experiments/{name}`,
//! `POST /v1/experiments/{name}/stop` and `GET /v1/experiments/{name}/report` (the handlers
//! are in [`experiment_routes`](crate::experiment_routes)).
//!
//! An experiment has a name (its id), two or more arms `{policy, weight}` and an assignment
//! unit. An allocation request that names the experiment instead of a policy is routed to an
//! arm by the unit:
//!
//! - `switchback`: the window of the request's `time_s` (the fleet's clock), each fleet with
//!   its own seeded, balanced order of arms ([`dcmrta_stats::assign::switchback_arm`]);
//! - `fleet`: [`unit_hash`] of the request's `fleet` field, so a whole fleet runs one arm;
//! - `robot`: the hash of the free robot's id (in decimal);
//! - `request`: the hash of the decision id (a fresh UUID), every decision drawn on its own.
//!
//! The rule is [`dcmrta_stats::assign::route`]: the arm depends on nothing but the request and
//! the experiment, so every replica routes a
//! unit to the same arm without sharing memory. `robot` and `request` let arms that share a
//! fleet interfere (each arm's decisions change what the other's robots can take next), so
//! creating one needs `allow_interference`, and its report carries a warning.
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
use dcmrta_stats::assign::MAX_SWITCHBACK_BLOCK;
pub use dcmrta_stats::assign::MAX_WINDOW_S;
use dcmrta_stats::report::DEFAULT_PLANNED_UNITS;

/// Most arms of one experiment.
pub const MAX_ARMS: usize = 16;
/// Largest weight of one arm.
pub const MAX_WEIGHT: u32 = 1_000_000;
/// Default minimum number of outcomes per arm before a report calls a winner.
pub const DEFAULT_MIN_OUTCOMES: u64 = 30;
/// Most units per arm of a fixed horizon.
pub const MAX_PLANNED_UNITS: u64 = 1_000_000;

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
        window_s: s.window_s,
        burn_in_s: s.burn_in_s,
        planned_units: s.planned_units.and_then(|n| u64::try_from(n).ok()),
        allow_interference: s.allow_interference,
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

fn invalid_design(detail: String) -> ApiError {
    ApiError::unprocessable(ProblemKind::InvalidDesign, detail)
}

/// The design fields of `e` checked against its unit: (window_s, burn_in_s, planned_units).
#[allow(clippy::type_complexity)]
fn check_design(e: &NewExperiment) -> Result<(Option<f64>, Option<f64>, Option<u64>), ApiError> {
    let unit = e.unit;
    if unit != Unit::Switchback {
        for (field, given) in
            [("window_s", e.window_s.is_some()), ("burn_in_s", e.burn_in_s.is_some())]
        {
            if given {
                return Err(invalid_design(format!(
                    "{field} is for unit `switchback`, not `{unit}`"
                )));
            }
        }
    }
    if unit.interferes() {
        if e.planned_units.is_some() {
            return Err(invalid_design(format!(
                "planned_units is for units `switchback` and `fleet`, not `{unit}` (it uses \
                 min_outcomes)"
            )));
        }
        if !e.allow_interference {
            return Err(invalid_design(format!(
                "with unit `{unit}` the arms share one fleet and one queue, so each arm's \
                 decisions change what the other's robots can take next and the comparison is \
                 biased for any policies that interact through the queue; use unit \
                 `switchback` or `fleet`, or set \"allow_interference\": true for policies \
                 that do not interact"
            )));
        }
        return Ok((None, None, None));
    }
    if e.allow_interference {
        return Err(invalid_design(format!(
            "allow_interference is for units `robot` and `request`; `{unit}` has no interference \
             to allow"
        )));
    }
    let planned = e.planned_units.unwrap_or(DEFAULT_PLANNED_UNITS);
    if !(2..=MAX_PLANNED_UNITS).contains(&planned) {
        return Err(invalid_design(format!(
            "planned_units {planned} is outside 2..={MAX_PLANNED_UNITS}"
        )));
    }
    if unit == Unit::Fleet {
        return Ok((None, None, Some(planned)));
    }
    let Some(window) = e.window_s else {
        return Err(invalid_design(
            "a switchback experiment needs window_s, the window length in seconds".to_owned(),
        ));
    };
    if !(1.0..=MAX_WINDOW_S).contains(&window) {
        return Err(invalid_design(format!(
            "window_s {window} is outside 1 ..= {MAX_WINDOW_S} seconds"
        )));
    }
    let burn_in = e.burn_in_s.unwrap_or(0.0);
    if !(0.0..window).contains(&burn_in) {
        return Err(invalid_design(format!(
            "burn_in_s {burn_in} is outside 0 ..< window_s ({window})"
        )));
    }
    let total: u32 = e.arms.iter().map(|a| a.weight).sum();
    if total > MAX_SWITCHBACK_BLOCK {
        return Err(invalid_design(format!(
            "a switchback runs every arm `weight` times per block of windows; the weights add \
             up to {total}, more than {MAX_SWITCHBACK_BLOCK}"
        )));
    }
    Ok((Some(window), Some(burn_in), Some(planned)))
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
    let (window_s, burn_in_s, planned_units) = check_design(&e)?;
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
        window_s,
        burn_in_s,
        planned_units: planned_units.map(|n| i64::try_from(n).unwrap_or(i64::MAX)),
        allow_interference: e.allow_interference,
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
