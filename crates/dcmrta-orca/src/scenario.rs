//! Declarative scenarios: agents with start and goal positions, obstacles, and
//! the goal-seeking loop of RVO2's example programs, all pure (the caller
//! reads and writes any files).
//!
//! # JSON format
//!
//! ```json
//! {
//!   "time_step": 0.25,
//!   "defaults": {
//!     "neighbor_dist": 15.0, "max_neighbors": 10,
//!     "time_horizon": 10.0, "time_horizon_obst": 10.0,
//!     "radius": 1.5, "max_speed": 2.0
//!   },
//!   "agents": [
//!     { "start": [-20.0, 0.0], "goal": [20.0, 0.0] },
//!     { "start": [20.0, 0.0], "goal": [-20.0, 0.0], "params": { "radius": 1.0, "max_speed": 1.5 } }
//!   ],
//!   "circle": { "n": 250, "radius": 200.0 },
//!   "obstacles": [ [[-10.0, 40.0], [-40.0, 40.0], [-40.0, 10.0], [-10.0, 10.0]] ],
//!   "perturbation": { "seed": 1, "magnitude": 0.0001 },
//!   "speed_clamp": true
//! }
//! ```
//!
//! * `time_step` (seconds per step) and `defaults` (every field of
//!   [`AgentParams`]) are required.
//! * `agents` (optional, default none): each has a `start` position, a `goal`
//!   position and optional `params` overriding any subset of the defaults.
//! * `circle` (optional): generates `n` agents with the default parameters,
//!   evenly spaced on a circle of the given radius around the origin (agent `k`
//!   at angle `2πk/n`), each heading for the antipodal point (RVO2's Circle
//!   example). They are numbered after the explicit `agents`.
//! * `obstacles` (optional, default none): polygons as lists of `[x, y]`
//!   vertices in counter-clockwise order (two vertices make a segment).
//! * `perturbation` (optional): adds, every step and to every agent's preferred
//!   velocity, a vector of random direction and random length in
//!   `[0, magnitude)`, drawn from a generator seeded with `seed`, to break the
//!   perfect symmetries that can deadlock ORCA (RVO2's Blocks example does this
//!   with `rand()` and magnitude 0.0001).
//! * `speed_clamp` (optional, default `true`): whether velocities that rounding
//!   makes a hair faster than `max_speed` are scaled back onto the speed circle
//!   ([`Simulator::set_speed_clamp`]); `false` reproduces RVO2 (built with
//!   `double`) bit for bit.
//!
//! Unknown fields are errors, so that a misspelt parameter is not silently
//! replaced by its default. Numbers are read correctly rounded (serde_json's
//! `float_roundtrip` parser, which the workspace enables), so a coordinate
//! written with Rust's shortest round-trip formatting, as [`write_csv_rows`]
//! writes them, reads back bit for bit.
//!
//! # Preferred velocities
//!
//! Each step, before the simulator step, every agent's preferred velocity is set
//! as in RVO2's examples: `g = goal − position`, normalised to unit length when
//! `|g|² > 1` (so the preferred speed is 1 length unit per second, slowing down
//! only within one unit of the goal), then perturbed if the scenario says so.
//!
//! # Differences from RVO2's example programs
//!
//! * The perturbation draws from SplitMix64 (uniform in `[0, 1)`), not from the
//!   C library's `rand()` (uniform in `[0, 1]`), and only when the scenario asks
//!   for it; RVO2 hard-codes it into Blocks and seeds it from the clock.
//! * Circle positions are computed in `f64` with `libm`'s `cos`/`sin`.
//! * With RVO2's Circle parameters, rings of fewer than about 100 agents jam in
//!   a closed ring of touching discs around the centre (each agent's preferred
//!   velocity, straight inwards, is projected to zero). RVO2 itself does the
//!   same; a perturbation (magnitude 1e-4 from about 60 agents on, 0.1 for
//!   smaller rings) resolves it.

use std::fmt;

use serde::Deserialize;

use crate::agent::AgentParams;
use crate::error::OrcaError;
use crate::math::{Real, Vector, abs_sq, is_finite, normalize};
use crate::obstacle::push_polygon;
use crate::simulator::Simulator;

/// A validated scenario. Fields are public so that a scenario can also be
/// built or tweaked in code; [`Scenario::build`] re-validates through the
/// simulator.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// Seconds of simulated time per step.
    pub time_step: Real,
    /// Parameters of agents that do not override them (and of all circle agents).
    pub defaults: AgentParams,
    /// The explicitly listed agents, with their parameters fully resolved.
    pub agents: Vec<ScenarioAgent>,
    /// The optional circle generator; its agents come after [`Scenario::agents`].
    pub circle: Option<Circle>,
    /// Obstacle polygons, counter-clockwise.
    pub obstacles: Vec<Vec<Vector>>,
    /// Optional random perturbation of the preferred velocities.
    pub perturbation: Option<Perturbation>,
    /// Whether the simulator clamps rounding overshoots of the speed limit
    /// ([`Simulator::set_speed_clamp`]; `true` unless the scenario says otherwise).
    pub speed_clamp: bool,
}

/// One explicitly placed agent.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScenarioAgent {
    /// Where the agent starts.
    pub start: Vector,
    /// Where it wants to go.
    pub goal: Vector,
    /// Its ORCA parameters (the defaults with the agent's overrides applied).
    pub params: AgentParams,
}

/// RVO2's Circle setup: `n` agents on a circle going to the antipode.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Circle {
    /// Number of agents.
    pub n: usize,
    /// Radius of the circle they start on (centred at the origin).
    pub radius: Real,
}

/// A tiny seeded perturbation of every preferred velocity, every step.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Perturbation {
    /// Seed of the deterministic generator.
    pub seed: u64,
    /// Upper bound of the perturbation's length (velocity units).
    pub magnitude: Real,
}

/// Why a scenario could not be read.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ScenarioError {
    /// The text is not valid JSON, or does not have the scenario's shape.
    #[error("scenario JSON, line {line}, column {column}: {message}")]
    Json {
        /// 1-based line of the error.
        line: usize,
        /// 1-based column of the error.
        column: usize,
        /// What serde_json found wrong.
        message: String,
    },
    /// The time step is invalid.
    #[error("time_step: {0}")]
    TimeStep(OrcaError),
    /// A default parameter is invalid.
    #[error("defaults: {0}")]
    Defaults(OrcaError),
    /// An explicit agent is invalid (its start, goal, or resolved parameters).
    #[error("agent {index}: {source}")]
    Agent {
        /// Index in the `agents` list.
        index: usize,
        /// What is wrong with it.
        source: OrcaError,
    },
    /// An obstacle polygon is invalid.
    #[error("obstacle {index}: {source}")]
    Obstacle {
        /// Index in the `obstacles` list.
        index: usize,
        /// What is wrong with it.
        source: OrcaError,
    },
    /// The circle generator's radius is negative or not finite.
    #[error("circle: radius must be finite and non-negative, got {0}")]
    CircleRadius(Real),
    /// The perturbation magnitude is negative or not finite.
    #[error("perturbation: magnitude must be finite and non-negative, got {0}")]
    PerturbationMagnitude(Real),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScenario {
    time_step: Real,
    defaults: AgentParams,
    #[serde(default)]
    agents: Vec<RawAgent>,
    circle: Option<Circle>,
    #[serde(default)]
    obstacles: Vec<Vec<Point>>,
    perturbation: Option<Perturbation>,
    #[serde(default = "clamp_by_default")]
    speed_clamp: bool,
}

fn clamp_by_default() -> bool {
    true
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAgent {
    start: Point,
    goal: Point,
    #[serde(default)]
    params: ParamsOverride,
}

#[derive(Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct ParamsOverride {
    neighbor_dist: Option<Real>,
    max_neighbors: Option<usize>,
    time_horizon: Option<Real>,
    time_horizon_obst: Option<Real>,
    radius: Option<Real>,
    max_speed: Option<Real>,
}

impl ParamsOverride {
    fn apply(&self, d: AgentParams) -> AgentParams {
        AgentParams {
            neighbor_dist: self.neighbor_dist.unwrap_or(d.neighbor_dist),
            max_neighbors: self.max_neighbors.unwrap_or(d.max_neighbors),
            time_horizon: self.time_horizon.unwrap_or(d.time_horizon),
            time_horizon_obst: self.time_horizon_obst.unwrap_or(d.time_horizon_obst),
            radius: self.radius.unwrap_or(d.radius),
            max_speed: self.max_speed.unwrap_or(d.max_speed),
        }
    }
}

/// A JSON `[x, y]` pair. Read through a list so that a wrong length gets a
/// clear message (a fixed-size array would report "trailing characters").
#[derive(Clone, Copy, Deserialize)]
#[serde(try_from = "Vec<Real>")]
struct Point(Vector);

impl TryFrom<Vec<Real>> for Point {
    type Error = String;

    fn try_from(v: Vec<Real>) -> Result<Self, String> {
        match v[..] {
            [x, y] => Ok(Point(Vector::new(x, y))),
            _ => Err(format!("a point must be [x, y], got {} numbers", v.len())),
        }
    }
}

fn check_finite(what: &'static str, v: Vector) -> Result<(), OrcaError> {
    if is_finite(v) { Ok(()) } else { Err(OrcaError::NonFinite { what, x: v.x, y: v.y }) }
}

impl Scenario {
    /// Parses and validates a scenario in the JSON format of the module
    /// documentation.
    pub fn from_json(text: &str) -> Result<Scenario, ScenarioError> {
        let raw: RawScenario = serde_json::from_str(text).map_err(|e| {
            let (line, column) = (e.line(), e.column());
            let full = e.to_string();
            // serde_json appends the position to its message; it is reported separately.
            let suffix = format!(" at line {line} column {column}");
            let message = full.strip_suffix(&suffix).unwrap_or(&full).to_owned();
            ScenarioError::Json { line, column, message }
        })?;

        if !(raw.time_step.is_finite() && raw.time_step > 0.0) {
            return Err(ScenarioError::TimeStep(OrcaError::InvalidTimeStep(raw.time_step)));
        }
        raw.defaults.validate().map_err(ScenarioError::Defaults)?;

        let mut agents = Vec::with_capacity(raw.agents.len());
        for (index, a) in raw.agents.iter().enumerate() {
            let agent = ScenarioAgent {
                start: a.start.0,
                goal: a.goal.0,
                params: a.params.apply(raw.defaults),
            };
            check_finite("start", agent.start)
                .and_then(|()| check_finite("goal", agent.goal))
                .and_then(|()| agent.params.validate())
                .map_err(|source| ScenarioError::Agent { index, source })?;
            agents.push(agent);
        }

        if let Some(c) = raw.circle
            && !(c.radius.is_finite() && c.radius >= 0.0)
        {
            return Err(ScenarioError::CircleRadius(c.radius));
        }

        let obstacles: Vec<Vec<Vector>> =
            raw.obstacles.iter().map(|poly| poly.iter().map(|p| p.0).collect()).collect();
        for (index, poly) in obstacles.iter().enumerate() {
            // The simulator's own checks, so that build() cannot fail later.
            push_polygon(&mut Vec::new(), poly)
                .map_err(|source| ScenarioError::Obstacle { index, source })?;
        }

        if let Some(p) = raw.perturbation
            && !(p.magnitude.is_finite() && p.magnitude >= 0.0)
        {
            return Err(ScenarioError::PerturbationMagnitude(p.magnitude));
        }

        Ok(Scenario {
            time_step: raw.time_step,
            defaults: raw.defaults,
            agents,
            circle: raw.circle,
            obstacles,
            perturbation: raw.perturbation,
            speed_clamp: raw.speed_clamp,
        })
    }

    /// Start positions of the circle agents. The angle and trigonometry use
    /// `libm` so that scenarios are bit-reproducible across platforms (the
    /// standard library's `sin`/`cos` defer to the platform's maths library).
    fn circle_starts(&self) -> impl Iterator<Item = Vector> + '_ {
        self.circle.iter().flat_map(|c| {
            (0..c.n).map(move |k| {
                let angle = k as Real * 2.0 * std::f64::consts::PI / c.n as Real;
                c.radius * Vector::new(libm::cos(angle), libm::sin(angle))
            })
        })
    }

    /// Every agent's goal, in agent-index order (explicit agents, then circle agents).
    pub fn goals(&self) -> Vec<Vector> {
        self.agents.iter().map(|a| a.goal).chain(self.circle_starts().map(|p| -p)).collect()
    }

    /// Number of agents the scenario creates.
    pub fn num_agents(&self) -> usize {
        self.agents.len() + self.circle.map_or(0, |c| c.n)
    }

    /// Creates the simulator in its initial state: all agents at their starts
    /// with zero velocity, obstacles processed.
    pub fn build(&self) -> Result<Simulator, OrcaError> {
        let mut sim = Simulator::new(self.time_step, self.defaults)?;
        sim.set_speed_clamp(self.speed_clamp);
        for a in &self.agents {
            sim.add_agent_with(a.start, a.params, Vector::zeros())?;
        }
        for p in self.circle_starts() {
            sim.add_agent(p)?;
        }
        for poly in &self.obstacles {
            sim.add_obstacle(poly)?;
        }
        sim.process_obstacles();
        Ok(sim)
    }

    /// Builds the simulator and wraps it in a runner that steers the agents to
    /// their goals.
    pub fn start(&self) -> Result<ScenarioRun, OrcaError> {
        Ok(ScenarioRun {
            sim: self.build()?,
            goals: self.goals(),
            perturbation: self.perturbation.map(|p| (SplitMix64(p.seed), p.magnitude)),
            steps: 0,
        })
    }

    /// Runs `steps` steps, calling `record(k, sim)` for the initial state
    /// (`k = 0`) and after each step `k = 1..=steps`; returns the runner so the
    /// caller may continue.
    pub fn run(
        &self,
        steps: usize,
        mut record: impl FnMut(usize, &Simulator),
    ) -> Result<ScenarioRun, OrcaError> {
        let mut run = self.start()?;
        record(0, run.simulator());
        for k in 1..=steps {
            run.advance();
            record(k, run.simulator());
        }
        Ok(run)
    }

    /// Whether every agent of `sim` is within `tolerance` of its goal (RVO2's
    /// `reachedGoal`; the Circle example uses the agent radius, Blocks 20).
    pub fn reached_goals(&self, sim: &Simulator, tolerance: Real) -> bool {
        all_within(sim, &self.goals(), tolerance)
    }

    /// Runs the scenario up to the largest step in `steps` and returns CSV text
    /// with header `step,id,x,y` and one row per agent for each requested step
    /// (step 0 is the initial state), in increasing step order.
    pub fn trajectory_csv(&self, steps: &[usize]) -> Result<String, OrcaError> {
        let mut wanted = steps.to_vec();
        wanted.sort_unstable();
        wanted.dedup();
        let mut out = String::from(CSV_HEADER);
        let last = wanted.last().copied().unwrap_or(0);
        self.run(last, |k, sim| {
            if wanted.binary_search(&k).is_ok() {
                // Writing to a String cannot fail.
                let _ = write_csv_rows(&mut out, k, sim);
            }
        })?;
        Ok(out)
    }
}

/// A scenario in progress: the simulator plus what steers its agents.
#[derive(Clone, Debug)]
pub struct ScenarioRun {
    sim: Simulator,
    goals: Vec<Vector>,
    perturbation: Option<(SplitMix64, Real)>,
    steps: usize,
}

impl ScenarioRun {
    /// The simulator in its current state.
    pub fn simulator(&self) -> &Simulator {
        &self.sim
    }

    /// The simulator, for outside intervention (e.g. teleports).
    pub fn simulator_mut(&mut self) -> &mut Simulator {
        &mut self.sim
    }

    /// The goal of each agent, by index.
    pub fn goals(&self) -> &[Vector] {
        &self.goals
    }

    /// Steps taken so far.
    pub fn steps_taken(&self) -> usize {
        self.steps
    }

    /// Sets every agent's preferred velocity towards its goal (see the module
    /// docs), advancing the perturbation generator if there is one.
    pub fn set_preferred_velocities(&mut self) {
        steer(&mut self.sim, &self.goals, &mut self.perturbation);
    }

    /// One scenario step: preferred velocities, then [`Simulator::step`].
    pub fn advance(&mut self) {
        self.set_preferred_velocities();
        self.sim.step();
        self.steps += 1;
    }

    /// Like [`advance`](Self::advance) with [`Simulator::step_in`]: the
    /// velocities are computed on `pool`, bit for bit as on the calling thread.
    pub fn advance_in(&mut self, pool: &rayon::ThreadPool) {
        self.set_preferred_velocities();
        self.sim.step_in(pool);
        self.steps += 1;
    }

    /// Whether every agent is within `tolerance` of its goal.
    pub fn reached_goals(&self, tolerance: Real) -> bool {
        all_within(&self.sim, &self.goals, tolerance)
    }
}

/// RVO2's `setPreferredVelocities`: towards the goal at unit speed at most, plus
/// the optional perturbation.
fn steer(sim: &mut Simulator, goals: &[Vector], perturbation: &mut Option<(SplitMix64, Real)>) {
    for (i, &goal) in goals.iter().enumerate() {
        let mut g = goal - sim.position(i);
        if abs_sq(g) > 1.0 {
            g = normalize(g);
        }
        if let Some((rng, magnitude)) = perturbation {
            // Same draw order as RVO2's Blocks example: angle first, then length.
            let angle = rng.next_unit() * 2.0 * std::f64::consts::PI;
            let dist = rng.next_unit() * *magnitude;
            g += dist * Vector::new(libm::cos(angle), libm::sin(angle));
        }
        // Finite by construction: positions and goals are finite.
        let _ = sim.set_pref_velocity(i, g);
    }
}

fn all_within(sim: &Simulator, goals: &[Vector], tolerance: Real) -> bool {
    goals.iter().enumerate().all(|(i, &g)| abs_sq(sim.position(i) - g) <= tolerance * tolerance)
}

/// Header line of the trajectory CSV format.
pub const CSV_HEADER: &str = "step,id,x,y\n";

/// Appends one CSV row `step,id,x,y` per agent of `sim` to `out`. Numbers use
/// Rust's shortest round-trip formatting, so the text reproduces the positions
/// exactly.
pub fn write_csv_rows(out: &mut impl fmt::Write, step: usize, sim: &Simulator) -> fmt::Result {
    for i in 0..sim.num_agents() {
        let p = sim.position(i);
        writeln!(out, "{step},{i},{},{}", p.x, p.y)?;
    }
    Ok(())
}

/// SplitMix64 (Steele, Lea, Flood 2014): a few lines, statistically fine for
/// symmetry-breaking noise, and fully specified here, so perturbed runs are
/// reproducible without depending on a random-number crate's algorithm choices
/// across versions.
#[derive(Clone, Debug)]
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1), with 53 random bits.
    fn next_unit(&mut self) -> Real {
        (self.next_u64() >> 11) as Real * (1.0 / (1u64 << 53) as Real)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::{assert_sane, deepest_overlap};

    const CIRCLE: &str = include_str!("../scenarios/circle.json");
    const BLOCKS: &str = include_str!("../scenarios/blocks.json");

    /// The example of the module documentation.
    const DOC_EXAMPLE: &str = r#"{
      "time_step": 0.25,
      "defaults": {
        "neighbor_dist": 15.0, "max_neighbors": 10,
        "time_horizon": 10.0, "time_horizon_obst": 10.0,
        "radius": 1.5, "max_speed": 2.0
      },
      "agents": [
        { "start": [-20.0, 0.0], "goal": [20.0, 0.0] },
        { "start": [20.0, 0.0], "goal": [-20.0, 0.0], "params": { "radius": 1.0, "max_speed": 1.5 } }
      ],
      "circle": { "n": 250, "radius": 200.0 },
      "obstacles": [ [[-10.0, 40.0], [-40.0, 40.0], [-40.0, 10.0], [-10.0, 10.0]] ],
      "perturbation": { "seed": 1, "magnitude": 0.0001 }
    }"#;

    fn v(x: Real, y: Real) -> Vector {
        Vector::new(x, y)
    }

    #[test]
    fn shipped_scenarios_and_the_doc_example_parse() {
        let circle = Scenario::from_json(CIRCLE).unwrap();
        assert_eq!(circle.num_agents(), 250);
        assert_eq!(circle.circle, Some(Circle { n: 250, radius: 200.0 }));
        assert_eq!(
            (circle.time_step, circle.defaults.radius, circle.defaults.max_speed),
            (0.25, 1.5, 2.0)
        );
        assert_eq!((circle.defaults.time_horizon, circle.defaults.time_horizon_obst), (10.0, 10.0));
        assert_eq!(circle.goals()[0], v(-200.0, -0.0));
        assert!(circle.perturbation.is_none() && circle.obstacles.is_empty());

        let blocks = Scenario::from_json(BLOCKS).unwrap();
        assert_eq!(blocks.num_agents(), 100);
        assert_eq!(
            (blocks.agents[0].start, blocks.agents[0].goal),
            (v(55.0, 55.0), v(-75.0, -75.0))
        );
        assert_eq!(
            (blocks.agents[3].start, blocks.agents[3].goal),
            (v(-55.0, -55.0), v(75.0, 75.0))
        );
        assert_eq!(blocks.agents[99].start, v(-95.0, -95.0));
        assert_eq!(blocks.obstacles.len(), 4);
        assert_eq!(
            (
                blocks.defaults.radius,
                blocks.defaults.time_horizon,
                blocks.defaults.time_horizon_obst
            ),
            (2.0, 5.0, 5.0)
        );
        assert_eq!(blocks.perturbation, Some(Perturbation { seed: 1, magnitude: 0.0001 }));
        let sim = blocks.build().unwrap();
        assert_eq!(sim.obstacle_count(), 16, "the blocks need no splitting");

        let doc = Scenario::from_json(DOC_EXAMPLE).unwrap();
        assert_eq!(doc.num_agents(), 252);
        assert_eq!(doc.agents[1].params.radius, 1.0);
        assert_eq!(doc.agents[1].params.max_speed, 1.5);
        assert_eq!(doc.agents[1].params.neighbor_dist, 15.0, "not overridden: the default");
        let sim = doc.build().unwrap();
        assert_eq!((sim.num_agents(), sim.params(1).radius, sim.params(2).radius), (252, 1.0, 1.5));
    }

    #[test]
    fn bad_scenarios_report_precise_errors() {
        const D: &str = r#""defaults": {"neighbor_dist": 15, "max_neighbors": 10, "time_horizon": 5, "time_horizon_obst": 5, "radius": 2, "max_speed": 2}"#;
        let cases: Vec<(String, &str)> = vec![
            ("{".into(), "scenario JSON, line 1, column 1: EOF while parsing an object"),
            (format!("{{{D}}}"), "scenario JSON, line 1, column 128: missing field `time_step`"),
            (
                format!("{{\"time_step\": \"0.25\", {D}}}"),
                "scenario JSON, line 1, column 20: invalid type: string \"0.25\", expected f64",
            ),
            (
                r#"{"time_step": 0.25, "defaults": {"radus": 1}}"#.into(),
                "scenario JSON, line 1, column 40: unknown field `radus`, expected one of `neighbor_dist`, \
                 `max_neighbors`, `time_horizon`, `time_horizon_obst`, `radius`, `max_speed`",
            ),
            (
                format!("{{\"time_step\": 0.25, {D},\n \"agents\": [{{\"start\": [0, 0], \"goal\": [1, 1], \"params\": {{\"speed\": 1}}}}]}}"),
                "scenario JSON, line 2, column 64: unknown field `speed`, expected one of `neighbor_dist`, \
                 `max_neighbors`, `time_horizon`, `time_horizon_obst`, `radius`, `max_speed`",
            ),
            (
                format!("{{\"time_step\": 0.25, {D},\n \"agents\": [{{\"start\": [0, 0, 1], \"goal\": [1, 1]}}]}}"),
                "scenario JSON, line 2, column 31: a point must be [x, y], got 3 numbers",
            ),
            (
                format!("{{\"time_step\": 0.25, {D}, \"agents\": [{{\"start\": [1e999, 0], \"goal\": [1, 1]}}]}}"),
                "scenario JSON, line 1, column 175: number out of range",
            ),
            (
                format!("{{\"time_step\": 0.25, {D}, \"circles\": {{\"n\": 3, \"radius\": 1}}}}"),
                "scenario JSON, line 1, column 157: unknown field `circles`, expected one of `time_step`, \
                 `defaults`, `agents`, `circle`, `obstacles`, `perturbation`, `speed_clamp`",
            ),
            (format!("{{\"time_step\": 0, {D}}}"), "time_step: time step must be finite and positive, got 0"),
            (
                r#"{"time_step": 1, "defaults": {"neighbor_dist": 15, "max_neighbors": 10, "time_horizon": 5, "time_horizon_obst": 5, "radius": -2, "max_speed": 2}}"#.into(),
                "defaults: agent parameter `radius` must be finite and non-negative, got -2",
            ),
            (
                format!(
                    "{{\"time_step\": 0.25, {D}, \"agents\": [{{\"start\": [0, 0], \"goal\": [1, 1]}}, \
                     {{\"start\": [5, 0], \"goal\": [1, 1], \"params\": {{\"max_speed\": -2}}}}]}}"
                ),
                "agent 1: agent parameter `max_speed` must be finite and non-negative, got -2",
            ),
            (
                format!("{{\"time_step\": 0.25, {D}, \"agents\": [{{\"start\": [0, 0], \"goal\": [1, 1], \"params\": {{\"time_horizon\": 0}}}}]}}"),
                "agent 0: agent parameter `time_horizon` must be finite and positive, got 0",
            ),
            (
                format!("{{\"time_step\": 0.25, {D}, \"obstacles\": [[[0, 0]]]}}"),
                "obstacle 0: an obstacle needs at least 2 vertices, got 1",
            ),
            (
                format!("{{\"time_step\": 0.25, {D}, \"obstacles\": [[[0, 0], [1, 0]], [[0, 0], [1, 0], [1, 0]]]}}"),
                "obstacle 1: obstacle vertices 1 and 2 coincide (zero-length edge)",
            ),
            (
                format!("{{\"time_step\": 0.25, {D}, \"circle\": {{\"n\": 3, \"radius\": -5}}}}"),
                "circle: radius must be finite and non-negative, got -5",
            ),
            (
                format!("{{\"time_step\": 0.25, {D}, \"perturbation\": {{\"seed\": 3, \"magnitude\": -0.5}}}}"),
                "perturbation: magnitude must be finite and non-negative, got -0.5",
            ),
        ];
        for (text, message) in cases {
            let error = Scenario::from_json(&text).expect_err(&text);
            assert_eq!(error.to_string(), message, "for {text}");
        }
    }

    #[test]
    fn circle_crowds_reach_their_antipodes_without_deep_overlap() {
        // RVO2's Circle parameters, with RVO2's spacing (about 5 units between
        // neighbours on the circle) at test-friendly sizes. Without perturbation,
        // rings of fewer than about 100 agents jam into a closed ring of touching
        // discs around the centre (every agent's inward preferred velocity
        // projects to zero); RVO2's own code, in float and in double, jams the
        // same way. A perturbation breaks the ring: RVO2 Blocks' 1e-4 suffices
        // from about 60 agents on, smaller rings need 0.1.
        // (agents, perturbation magnitude, steps bound)
        for &(n, magnitude, bound) in &[(32usize, 0.1, 1000), (60, 1e-4, 1500)] {
            let mut scenario = Scenario::from_json(CIRCLE).unwrap();
            scenario.circle = Some(Circle { n, radius: n as Real * 5.0 / std::f64::consts::TAU });
            scenario.perturbation = Some(Perturbation { seed: 1, magnitude });
            let mut run = scenario.start().unwrap();
            let mut worst: Real = 0.0;
            // The tolerance is RVO2's: one agent radius.
            while !run.reached_goals(scenario.defaults.radius) {
                assert!(
                    run.steps_taken() < bound,
                    "n={n}: not all at their goals after {bound} steps"
                );
                run.advance();
                assert_sane(run.simulator(), "circle");
                worst = worst.max(deepest_overlap(run.simulator()));
            }
            assert!(worst <= 0.3, "n={n}: overlap of {worst} radii");
        }
    }

    #[test]
    fn symmetric_four_way_crossing_resolves_with_perturbation() {
        // Agents swapping places through one point. Exactly symmetric, ORCA (like
        // RVO2) stalls: every agent slows down by the same amount and nobody gives
        // way. RVO2's Blocks example breaks such symmetries with a tiny random
        // perturbation of the preferred velocities; so do we.
        let text = |n: usize, ring: Real, magnitude: Real| {
            format!(
                r#"{{"time_step": 0.25, "defaults": {{"neighbor_dist": 15, "max_neighbors": 10, "time_horizon": 10,
                    "time_horizon_obst": 10, "radius": 1.5, "max_speed": 2}}, "circle": {{"n": {n}, "radius": {ring}}},
                    "perturbation": {{"seed": 7, "magnitude": {magnitude}}}}}"#
            )
        };
        // (agents, ring radius, perturbation magnitude)
        for &(n, ring, magnitude) in &[(4usize, 20.0, 1e-4), (4, 30.0, 1e-4), (8, 20.0, 0.1)] {
            let scenario = Scenario::from_json(&text(n, ring, magnitude)).unwrap();
            let mut run = scenario.start().unwrap();
            let mut worst: Real = 0.0;
            while !run.reached_goals(1.5) {
                assert!(
                    run.steps_taken() < 2000,
                    "n={n}, ring={ring}: deadlocked at {:?}",
                    run.simulator().position(0)
                );
                run.advance();
                worst = worst.max(deepest_overlap(run.simulator()));
            }
            assert!(worst <= 0.05, "n={n}, ring={ring}: overlap of {worst} radii");
        }
        let mut stalled = Scenario::from_json(&text(4, 20.0, 0.0)).unwrap().start().unwrap();
        for _ in 0..400 {
            stalled.advance();
        }
        let sim = stalled.simulator();
        // Stuck in a square of touching discs around the centre: 1.5·√2 from it.
        for i in 0..4 {
            assert!(sim.velocity(i).norm() < 1e-3, "agent {i} still moving");
            assert!(
                (sim.position(i).norm() - 1.5 * std::f64::consts::SQRT_2).abs() < 0.01,
                "agent {i}"
            );
        }
    }

    #[test]
    fn blocks_agents_all_reach_their_corners() {
        let scenario = Scenario::from_json(BLOCKS).unwrap();
        let mut run = scenario.start().unwrap();
        let mut worst: Real = 0.0;
        // The tolerance is RVO2's Blocks example's: 20 units.
        while !run.reached_goals(20.0) {
            assert!(run.steps_taken() < 4000, "not all agents home after 4000 steps");
            run.advance();
            if run.steps_taken().is_multiple_of(4) {
                // Checking every fourth step keeps the O(n²) check cheap in debug builds.
                assert_sane(run.simulator(), "blocks");
                worst = worst.max(deepest_overlap(run.simulator()));
            }
        }
        assert!(worst <= 0.3, "overlap of {worst} radii");
    }

    #[test]
    fn runs_on_a_pool_match_the_sequential_run_bit_for_bit() {
        // Blocks has obstacles and a perturbation, whose draws must stay in step too.
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let scenario = Scenario::from_json(BLOCKS).unwrap();
        let (mut seq, mut par) = (scenario.start().unwrap(), scenario.start().unwrap());
        for step in 0..150 {
            seq.advance();
            par.advance_in(&pool);
            let sim = (seq.simulator(), par.simulator());
            for i in 0..sim.0.num_agents() {
                let (a, b) = (sim.0.position(i), sim.1.position(i));
                assert_eq!(
                    (a.x.to_bits(), a.y.to_bits()),
                    (b.x.to_bits(), b.y.to_bits()),
                    "agent {i}, step {step}"
                );
            }
        }
        assert_eq!(seq.steps_taken(), par.steps_taken());
    }

    /// Positions after 300 steps of a mixed scenario (concave and convex
    /// polygons, a segment, an edge split by the obstacle tree, per-agent
    /// parameters, a circle crowd), as printed (`%a`) by RVO2's own
    /// `Agent.cpp`/`KdTree.cpp` compiled with `float` replaced by `double`.
    /// With the speed clamp off this port reproduces them bit for bit; with it
    /// on (the default) it stays within 1e-6 of them.
    #[test]
    fn reproduces_the_rvo2_reference_bit_for_bit() {
        let mixed = r#"{"time_step": 0.1, "defaults": {"neighbor_dist": 8.0, "max_neighbors": 6, "time_horizon": 3.0,
              "time_horizon_obst": 2.0, "radius": 0.6, "max_speed": 1.5},
          "agents": [
            {"start": [-12, 0.3], "goal": [12, 0]}, {"start": [12, -0.2], "goal": [-12, 0], "params": {"radius": 0.9}},
            {"start": [0, -12], "goal": [0.5, 12], "params": {"max_speed": 2.5, "time_horizon": 6}},
            {"start": [0.2, 12], "goal": [0, -12]},
            {"start": [-8, -8], "goal": [8, 8]}, {"start": [8, 8], "goal": [-8, -8], "params": {"max_neighbors": 1}},
            {"start": [-8, 8], "goal": [8, -8], "params": {"time_horizon_obst": 6}},
            {"start": [8, -8], "goal": [-8, 8], "params": {"neighbor_dist": 2}}
          ],
          "circle": {"n": 24, "radius": 15},
          "obstacles": [
            [[-3, -1], [-1, -1], [-1, -3], [1, -3], [1, 1], [-3, 1]],
            [[4, 4], [6, 4.5]],
            [[-6, 3], [-4, 3], [-4, 6], [-5, 4], [-6, 6]],
            [[2, -7], [5, -6], [3, -4]]
          ]}"#;
        let expected: [(Real, Real); 32] = [
            (10.978085079466078, 0.3645344410264657),
            (2.0038102727506772, 0.2839291904498792),
            (1.7942768821313602, -5.660076899325355),
            (-1.4867848629154554, -10.218541607622003),
            (-1.6000109254791386, -1.6000109254791386),
            (-7.985140804769498, -7.967978960836703),
            (0.8503036377503204, -7.8708433258258825),
            (-7.961304445058845, 7.986821705103073),
            (0.6922412485076977, 1.683468606913801),
            (-3.6842769977852905, 2.484389727878429),
            (2.4228652097374983, -2.2037625876241873),
            (4.089533077708699, -3.9492928961227696),
            (-6.276562175293682, -8.572259114342222),
            (3.1142768371974294, -3.250095725901191),
            (1.600001227586647, -1.3299746881615757),
            (-0.13099553993660093, 2.557069468662476),
            (-0.9020971501472382, 1.6019033352310197),
            (-5.000728688245626, 5.343098320810179),
            (-1.4138792196838064, 2.687135726108159),
            (-0.8704861523693374, -4.176494331496904),
            (-1.700203417274465, -2.954891533021631),
            (0.38332185327863016, -3.604476286072842),
            (-2.926348678894284, -3.3953148712718813),
            (-2.1095372470923395, -4.793491725946577),
            (-1.1822086997657941, -5.555212188855383),
            (0.005391055024691281, -5.3830022268650355),
            (0.9960582789886987, -4.700313828521954),
            (0.800608827977531, -6.357316553572532),
            (-0.4146607237772211, -6.64556387232878),
            (1.9155500863236696, -3.2906010075143644),
            (2.173128966609552, -4.4668962136798385),
            (4.794176234459275, -4.938798078017196),
        ];
        // 300 steps; the agent-steps whose speed exceeds `max_speed` and the largest excess
        // (relative).
        let run_300 = |text: &str| {
            let mut run = Scenario::from_json(text).unwrap().start().unwrap();
            let (mut overshoots, mut worst): (usize, Real) = (0, 0.0);
            for _ in 0..300 {
                run.advance();
                let sim = run.simulator();
                for i in 0..sim.num_agents() {
                    let (speed, max) = (sim.velocity(i).norm(), sim.params(i).max_speed);
                    if abs_sq(sim.velocity(i)) > max * max {
                        overshoots += 1;
                        worst = worst.max(speed / max - 1.0);
                    }
                }
            }
            (run, overshoots, worst)
        };

        // With the clamp off, RVO2's arithmetic: its rounding overshoots the speed limit now
        // and then, by a hair, and every position is RVO2's bit for bit.
        let unclamped =
            mixed.replacen(r#"{"time_step""#, r#"{"speed_clamp": false, "time_step""#, 1);
        assert!(!Scenario::from_json(&unclamped).unwrap().speed_clamp);
        let (run, overshoots, worst) = run_300(&unclamped);
        assert!(!run.simulator().speed_clamp());
        assert!(overshoots > 0 && worst < 1e-9, "{overshoots} overshoots, worst {worst}");
        let sim = run.simulator();
        assert_eq!(sim.obstacle_count(), 17, "one edge split, as in RVO2");
        for (i, &(x, y)) in expected.iter().enumerate() {
            assert_eq!(sim.position(i), v(x, y), "agent {i}");
        }

        // With the clamp on (the default), speeds stay within the limit up to one rounding;
        // the trajectories in which a speed was clamped leave RVO2's by far less than a
        // radius.
        assert!(Scenario::from_json(mixed).unwrap().speed_clamp);
        let (run, overshoots, worst) = run_300(mixed);
        assert!(run.simulator().speed_clamp());
        assert!(worst <= 2.0 * Real::EPSILON, "{overshoots} overshoots, worst {worst}");
        let sim = run.simulator();
        let moved: Vec<Real> = expected
            .iter()
            .enumerate()
            .map(|(i, &(x, y))| (sim.position(i) - v(x, y)).norm())
            .collect();
        assert!(moved.iter().any(|&d| d > 0.0), "the clamp changed no position");
        let largest = moved.iter().copied().fold(0.0, Real::max);
        assert!(largest < 1e-6, "a clamped trajectory moved {largest} from RVO2's");
    }

    /// Coordinates are read correctly rounded. These are `f32` values printed as `f64` by
    /// Rust's shortest round-trip formatting (as the trajectory CSV writes numbers); serde_json's
    /// default parser reads each of them one ulp off, its `float_roundtrip` parser exactly.
    #[test]
    fn coordinates_read_bit_exactly() {
        let texts = [
            "3.2948875427246094",
            "24.482257843017578",
            "37.332679748535156",
            "7.6722869873046875",
        ];
        for text in texts {
            let x: Real = text.parse().unwrap();
            assert_eq!(Real::from(x as f32), x, "{text} is an f32 value");
            assert_eq!(x.to_string(), text, "{text} is the shortest text of its value");
        }
        let [a, b, c, d] = texts;
        let scenario = Scenario::from_json(&format!(
            r#"{{"time_step": 0.25, "defaults": {{"neighbor_dist": 15, "max_neighbors": 10,
                "time_horizon": 5, "time_horizon_obst": 5, "radius": 1, "max_speed": 2}},
                "agents": [{{"start": [{a}, {b}], "goal": [{c}, {d}]}}],
                "obstacles": [[[{d}, {c}], [{b}, {a}]]]}}"#
        ))
        .unwrap();
        let bits = |v: Vector| (v.x.to_bits(), v.y.to_bits());
        let exact = |x: &str, y: &str| bits(v(x.parse().unwrap(), y.parse().unwrap()));
        assert_eq!(bits(scenario.agents[0].start), exact(a, b));
        assert_eq!(bits(scenario.agents[0].goal), exact(c, d));
        assert_eq!(bits(scenario.obstacles[0][0]), exact(d, c));
        assert_eq!(bits(scenario.obstacles[0][1]), exact(b, a));
    }

    #[test]
    fn runs_record_every_step_and_csv_lists_the_requested_ones() {
        let scenario = Scenario::from_json(
            r#"{"time_step": 0.5, "defaults": {"neighbor_dist": 5, "max_neighbors": 4, "time_horizon": 2,
                "time_horizon_obst": 2, "radius": 0.5, "max_speed": 1},
                "agents": [{"start": [0, 0], "goal": [10, 0]}, {"start": [0, 5], "goal": [0, 5.25]}]}"#,
        )
        .unwrap();
        let mut seen = Vec::new();
        let run = scenario.run(3, |k, sim| seen.push((k, sim.global_time()))).unwrap();
        assert_eq!(seen, [(0, 0.0), (1, 0.5), (2, 1.0), (3, 1.5)]);
        assert_eq!(run.steps_taken(), 3);
        assert_eq!(run.goals(), [v(10.0, 0.0), v(0.0, 5.25)]);
        // Within one unit of its goal the preferred velocity is the remaining
        // displacement itself (RVO2's rule), so agent 1 closes half the gap per
        // step here: 5 → 5.125 → 5.1875 → 5.21875.
        assert_eq!(run.simulator().position(1), v(0.0, 5.21875));

        let csv = scenario.trajectory_csv(&[2, 0, 2]).unwrap();
        assert_eq!(csv, "step,id,x,y\n0,0,0,0\n0,1,0,5\n2,0,1,0\n2,1,0,5.1875\n");
        assert_eq!(scenario.trajectory_csv(&[]).unwrap(), "step,id,x,y\n");
        assert!(scenario.reached_goals(&run.simulator().clone(), 8.5));
        assert!(!scenario.reached_goals(run.simulator(), 8.4));
    }

    #[test]
    fn perturbation_is_seeded_and_bounded() {
        let base = r#"{"time_step": 0.25, "defaults": {"neighbor_dist": 15, "max_neighbors": 10, "time_horizon": 5,
            "time_horizon_obst": 5, "radius": 1, "max_speed": 2}, "circle": {"n": 12, "radius": 10}"#;
        let with = |seed: u64| {
            let text =
                format!(r#"{base}, "perturbation": {{"seed": {seed}, "magnitude": 0.001}}}}"#);
            let mut run = Scenario::from_json(&text).unwrap().start().unwrap();
            run.set_preferred_velocities();
            let sim = run.simulator();
            (0..12).map(|i| sim.pref_velocity(i)).collect::<Vec<_>>()
        };
        let mut plain = Scenario::from_json(&format!("{base}}}")).unwrap().start().unwrap();
        plain.set_preferred_velocities();
        let unperturbed: Vec<Vector> =
            (0..12).map(|i| plain.simulator().pref_velocity(i)).collect();

        assert_eq!(with(1), with(1), "same seed, same noise");
        assert_ne!(with(1), with(2), "different seed, different noise");
        for (p, q) in with(1).iter().zip(&unperturbed) {
            let d = (p - q).norm();
            assert!(d > 0.0 && d < 0.001, "perturbation of {d}");
        }
    }
}
