//! A/B experiments: `/v1/experiments` and their reports.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// What the hash of an experiment assigns to arms.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum Unit {
    /// The free robot's id.
    Robot,
    /// The request's `fleet` field.
    Fleet,
    /// The decision id: every request is assigned independently.
    Request,
}

impl Unit {
    /// The unit's name on the wire.
    pub fn as_str(self) -> &'static str {
        match self {
            Unit::Robot => "robot",
            Unit::Fleet => "fleet",
            Unit::Request => "request",
        }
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
        [Unit::Robot, Unit::Fleet, Unit::Request]
            .into_iter()
            .find(|u| u.as_str() == s)
            .ok_or_else(|| format!("unknown unit '{s}', expected robot, fleet or request"))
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
    "name": "rbts-vs-mpdm", "unit": "robot",
    "arms": [{"policy": "mpdm", "weight": 1}, {"policy": "rbts", "weight": 1}]
}))]
pub struct NewExperiment {
    /// 1–64 characters of `A–Z a–z 0–9 _ - .`; the experiment's id.
    pub name: String,
    /// Two or more arms with distinct policies; the first is the control the others are
    /// compared with in the report.
    pub arms: Vec<Arm>,
    /// What is assigned to arms: `robot`, `fleet` or `request`.
    pub unit: Unit,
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
    /// Outcomes per arm before a winner is called.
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
    /// Decisions logged under this arm (written to the database so far).
    pub decisions: u64,
    /// Outcomes reported for them.
    pub outcomes: u64,
    /// Mean observed TTD, seconds; `null` without outcomes.
    pub mean_ttd: Option<f64>,
    /// Sample standard deviation of the TTD; `null` below 2 outcomes.
    pub sd_ttd: Option<f64>,
    /// 95% confidence interval of the mean (Student's t); `null` below 2 outcomes.
    pub ci95: Option<[f64; 2]>,
}

/// One arm compared with the control (the first arm).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Comparison {
    /// The control arm's policy.
    pub control: String,
    /// The compared arm's policy.
    pub treatment: String,
    /// `mean_ttd(treatment) − mean_ttd(control)`, seconds (negative: the treatment is faster).
    pub difference: f64,
    /// 95% confidence interval of the difference (Welch).
    pub ci95: [f64; 2],
    /// Welch's t statistic.
    pub t: f64,
    /// Welch–Satterthwaite degrees of freedom.
    pub df: f64,
    /// Two-sided p-value of Welch's t test.
    pub p_value: f64,
}

/// `GET /v1/experiments/{name}/report`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[schema(example = json!({
    "experiment": "rbts-vs-mpdm", "status": "running", "min_outcomes": 30,
    "significance": 0.05,
    "arms": [
        {"policy": "mpdm", "weight": 1, "decisions": 412, "outcomes": 412, "mean_ttd": 9.84, "sd_ttd": 6.1, "ci95": [9.25, 10.43]},
        {"policy": "rbts", "weight": 1, "decisions": 388, "outcomes": 388, "mean_ttd": 8.71, "sd_ttd": 5.7, "ci95": [8.14, 9.28]}
    ],
    "comparisons": [{"control": "mpdm", "treatment": "rbts", "difference": -1.13, "ci95": [-1.95, -0.31], "t": -2.7, "df": 797.1, "p_value": 0.007}],
    "verdict": "rbts has a lower (better) mean TTD than mpdm: -1.13 s (95% CI -1.95 to -0.31 s, p = 0.007)."
}))]
pub struct Report {
    /// The experiment.
    pub experiment: String,
    /// Its status.
    pub status: String,
    /// Outcomes per arm needed before a winner is called.
    pub min_outcomes: u64,
    /// The significance level each comparison is held to (0.05 / number of comparisons).
    pub significance: f64,
    /// Per arm, in the experiment's order.
    pub arms: Vec<ArmReport>,
    /// Every arm after the first against the first; empty while an arm has fewer than 2
    /// outcomes or no spread.
    pub comparisons: Vec<Comparison>,
    /// The result in one sentence per comparison.
    pub verdict: String,
}
