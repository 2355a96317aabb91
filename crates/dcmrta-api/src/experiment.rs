//! A/B experiments: `/v1/experiments` and their reports.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// What an experiment assigns to arms (its design).
///
/// Robots share one queue and one floor, so a decision changes what every other robot can take
/// next: with `robot` or `request` the arms interfere and the per-decision comparison is biased.
/// `switchback` (the whole fleet on one arm per time window) and `fleet` (whole fleets on one
/// arm) keep each arm's decisions among themselves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum Unit {
    /// Windows of the fleet's clock (`time_s` of the request): the whole fleet runs one arm
    /// per window, in a seeded, balanced random order.
    Switchback,
    /// The request's `fleet` field: a whole fleet (warehouse) runs under one arm.
    Fleet,
    /// The free robot's id (arms interfere).
    Robot,
    /// The decision id: every request is assigned independently (arms interfere).
    Request,
}

impl Unit {
    /// The unit's name on the wire.
    pub fn as_str(self) -> &'static str {
        match self {
            Unit::Switchback => "switchback",
            Unit::Robot => "robot",
            Unit::Fleet => "fleet",
            Unit::Request => "request",
        }
    }

    /// Whether arms that share a fleet interfere under this unit (the per-decision comparison
    /// is then biased).
    pub fn interferes(self) -> bool {
        matches!(self, Unit::Robot | Unit::Request)
    }
}

impl std::fmt::Display for Unit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for Unit {
    type Err = String;

    fn from_str(s: &str) -> Result<Unit, String> {
        [Unit::Switchback, Unit::Robot, Unit::Fleet, Unit::Request]
            .into_iter()
            .find(|u| u.as_str() == s)
            .ok_or_else(|| {
                format!("unknown unit '{s}', expected switchback, fleet, robot or request")
            })
    }
}

/// One arm: a policy and its share of the units.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Arm {
    /// The policy this arm allocates with; also the arm's name.
    #[schema(example = "rbts")]
    pub policy: String,
    /// Relative weight, 1 to 1 000 000 (default 1).
    #[serde(default = "one")]
    #[schema(example = 1)]
    pub weight: u32,
}

fn one() -> u32 {
    1
}

/// `POST /v1/experiments`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({
    "name": "rbts-vs-mpdm", "unit": "switchback", "window_s": 1800, "burn_in_s": 300,
    "planned_units": 24,
    "arms": [{"policy": "mpdm", "weight": 1}, {"policy": "rbts", "weight": 1}]
}))]
pub struct NewExperiment {
    /// 1–64 characters of `A–Z a–z 0–9 _ - .`; the experiment's id.
    pub name: String,
    /// Two or more arms with distinct policies; the first is the control the others are
    /// compared with in the report.
    pub arms: Vec<Arm>,
    /// What is assigned to arms: `switchback`, `fleet`, `robot` or `request`.
    pub unit: Unit,
    /// `switchback` only: the window length in seconds of the fleet's clock, 1 to 604 800.
    #[serde(default)]
    pub window_s: Option<f64>,
    /// `switchback` only: seconds at the start of every window whose decisions are logged but
    /// not analysed (the fleet still carries the previous arm's assignments), 0 to below
    /// `window_s` (default 0).
    #[serde(default)]
    pub burn_in_s: Option<f64>,
    /// `switchback` and `fleet`: the fixed horizon, units (complete windows, or fleets) per arm
    /// the test is run on; the report calls no winner before every arm has them, and analyses
    /// exactly the first `planned_units` of each (default 20).
    #[serde(default)]
    pub planned_units: Option<u64>,
    /// `robot` and `request` need `true`: their arms share a fleet, so the comparison is biased
    /// whenever the policies interact through the shared queue (all fleet policies do).
    #[serde(default)]
    pub allow_interference: bool,
    /// Unix milliseconds from which requests are routed (default: at once).
    #[serde(default)]
    pub starts_at_ms: Option<i64>,
    /// Unix milliseconds from which requests are refused (default: until stopped).
    #[serde(default)]
    pub stops_at_ms: Option<i64>,
    /// Outcomes per arm the report needs before it calls a winner (default 30, at least 2).
    #[serde(default)]
    pub min_outcomes: Option<u64>,
}

/// An experiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[schema(example = json!({
    "name": "rbts-vs-mpdm", "unit": "robot", "status": "running",
    "arms": [{"policy": "mpdm", "weight": 1}, {"policy": "rbts", "weight": 1}],
    "min_outcomes": 30, "created_at_ms": 1_765_000_000_000_i64
}))]
pub struct Experiment {
    /// Name (id).
    pub name: String,
    /// Arms, the control first.
    pub arms: Vec<Arm>,
    /// Assignment unit.
    pub unit: Unit,
    /// `scheduled` (before `starts_at_ms`), `running` or `stopped`.
    pub status: String,
    /// `switchback`: window length, seconds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window_s: Option<f64>,
    /// `switchback`: seconds of every window not analysed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub burn_in_s: Option<f64>,
    /// `switchback` and `fleet`: units per arm of the fixed horizon.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub planned_units: Option<u64>,
    /// `robot` and `request`: created with `allow_interference`.
    #[serde(default)]
    pub allow_interference: bool,
    /// `robot` and `request`: outcomes per arm before a winner is called.
    pub min_outcomes: u64,
    /// Unix milliseconds of creation.
    pub created_at_ms: i64,
    /// Start, if scheduled.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub starts_at_ms: Option<i64>,
    /// Planned end, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stops_at_ms: Option<i64>,
    /// When it was stopped through the API.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stopped_at_ms: Option<i64>,
}

/// All experiments.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ExperimentList {
    /// Newest first.
    pub experiments: Vec<Experiment>,
}

/// One arm's results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ArmReport {
    /// The arm's policy.
    pub policy: String,
    /// Its weight.
    pub weight: u32,
    /// Decisions logged under this arm (written to the database so far), burn-in included.
    pub decisions: u64,
    /// Outcomes reported for them.
    pub outcomes: u64,
    /// Mean observed TTD over all its outcomes, seconds; `null` without outcomes.
    pub mean_ttd: Option<f64>,
    /// Sample standard deviation of the TTD; `null` below 2 outcomes.
    pub sd_ttd: Option<f64>,
    /// 95% confidence interval of `mean_ttd` as if outcomes were independent (descriptive
    /// only: the test is on `unit_mean_ttd`); `null` below 2 outcomes.
    pub ci95: Option<[f64; 2]>,
    /// Units of analysis with outcomes: complete windows (switchback), fleets (fleet) or
    /// outcomes (robot, request).
    pub units: u64,
    /// Units in the test: the first `planned_units` (switchback, fleet) or all (robot,
    /// request).
    pub analysed_units: u64,
    /// Mean over the analysed units of each unit's mean TTD (the fleet's TTD per task),
    /// seconds.
    pub unit_mean_ttd: Option<f64>,
    /// Standard deviation of the analysed units' mean TTDs.
    pub unit_sd_ttd: Option<f64>,
    /// Tasks assigned per hour over the analysed units (switchback; fleet when its requests
    /// carry `time_s`). A robot is free again when it has completed a task, so in a steady run
    /// this is the completion rate.
    pub throughput_per_h: Option<f64>,
}

/// One arm compared with the control (the first arm) on one metric.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Comparison {
    /// `ttd` (seconds per task, lower is better) or `throughput` (tasks per hour, higher is
    /// better).
    pub metric: String,
    /// The control arm's policy.
    pub control: String,
    /// The compared arm's policy.
    pub treatment: String,
    /// `treatment − control` of the unit means.
    pub difference: f64,
    /// `difference` relative to the control's mean.
    pub relative: f64,
    /// Confidence interval of the difference (Welch) at level `confidence`.
    pub ci: [f64; 2],
    /// The interval's level: `1 − significance` (Bonferroni-adjusted like the test).
    pub confidence: f64,
    /// Welch's t statistic.
    pub t: f64,
    /// Welch–Satterthwaite degrees of freedom, from the number of units.
    pub df: f64,
    /// Two-sided p-value of Welch's t test.
    pub p_value: f64,
}

/// `GET /v1/experiments/{name}/report`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Report {
    /// The experiment.
    pub experiment: String,
    /// Its status.
    pub status: String,
    /// Its assignment unit.
    pub unit: Unit,
    /// The design and its analysis in one sentence.
    pub design: String,
    /// What one unit of analysis is: `window`, `fleet` or `decision`.
    pub unit_of_analysis: String,
    /// Units per arm of the fixed horizon (switchback, fleet).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub planned_units: Option<u64>,
    /// Whether every arm has its planned units (always `true` for robot/request once every arm
    /// has `min_outcomes` outcomes).
    pub horizon_reached: bool,
    /// `robot` and `request`: outcomes per arm needed before a winner is called.
    pub min_outcomes: u64,
    /// The significance level each comparison is held to (0.05 / number of comparisons).
    pub significance: f64,
    /// Per arm, in the experiment's order.
    pub arms: Vec<ArmReport>,
    /// Every arm after the first against the first on TTD; empty while an arm has fewer than 2
    /// units or no spread.
    pub comparisons: Vec<Comparison>,
    /// The same on throughput (switchback, and fleet with `time_s`).
    pub throughput: Vec<Comparison>,
    /// The TTD difference (seconds) the test detects with 80% power at the planned horizon,
    /// from the spread of the units seen so far (switchback, fleet).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub detectable_difference: Option<f64>,
    /// Why the result should not be trusted, if it should not (robot/request: interference).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub warning: Option<String>,
    /// The result in words: the verdict per comparison, or why there is none yet.
    pub verdict: String,
}
