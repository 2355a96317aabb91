//! What a run is given: the simulator's parameters ([`SimConfig`], and [`MotionConfig`] for the
//! continuous modes), the checks every run makes on them and on its tasks before it starts,
//! and why a run can fail ([`SimError`]).

use dcmrta_alloc::{PolicyError, Task};
use dcmrta_layout::{Cell, Layout};
use dcmrta_orca::AgentParams;
use rand::seq::index::sample;
use serde::Serialize;
use thiserror::Error;

use crate::noise::NoiseModel;
use crate::rng::{Stream, stream};

/// Parameters of one run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SimConfig {
    /// Number of robots `M`.
    pub robots: usize,
    /// Visible queue length `N` (the paper uses 10).
    pub queue: usize,
    /// Run seed: robot starts, policy randomness and noise are drawn from its streams.
    pub seed: u64,
    /// How much longer than planned each task takes (see [`NoiseModel`]); `none` by default.
    /// Policies never see the delay before it has happened: they are told planned times.
    pub noise: NoiseModel,
    /// Start cells, one per robot; `None` draws distinct cells of the main area from the seed.
    pub starts: Option<Vec<Cell>>,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self { robots: 10, queue: 10, seed: 1, noise: NoiseModel::None, starts: None }
    }
}

/// How robots move between cells.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum MotionMode {
    /// A* paths with ORCA collision avoidance between robots and against walls.
    Orca,
    /// A* paths followed at top speed; robots ignore each other (collisions are only counted).
    Free,
}

impl MotionMode {
    /// The name used for `--nav`: `orca` or `astar-continuous`.
    pub fn nav_name(self) -> &'static str {
        match self {
            MotionMode::Orca => "orca",
            MotionMode::Free => "astar-continuous",
        }
    }
}

/// The largest robot radius of the continuous modes, in cells: the paper's 1.5 units at 2 units
/// per cell. Robots wider than half a cell are a sensitivity check (see [`crate::motion`]).
pub const MAX_RADIUS: f64 = 0.75;

/// A monotonic clock in seconds from any fixed origin, for [`MotionConfig::clock`]. Every
/// clock compares equal to every other: it cannot change a run's results.
#[derive(Clone, Copy)]
pub struct StepClock(pub fn() -> f64);

impl PartialEq for StepClock {
    fn eq(&self, _: &StepClock) -> bool {
        true
    }
}

impl std::fmt::Debug for StepClock {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("StepClock")
    }
}

/// Parameters of the continuous modes (see [`crate::motion`] for the units).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MotionConfig {
    /// ORCA or free path following.
    pub mode: MotionMode,
    /// Robot radius, speed and ORCA parameters, in cells and seconds.
    pub agent: AgentParams,
    /// Simulation step in seconds.
    pub time_step: f64,
    /// A robot is at its pickup or drop when its centre is this close to the cell centre (or
    /// when it is inside that cell and counts as stuck).
    pub goal_tolerance: f64,
    /// Distance at which a robot moves on to its next waypoint.
    pub waypoint_tolerance: f64,
    /// Seconds without progress after which a robot counts as stuck and recovers.
    pub stuck_after: f64,
    /// Simulated-time cap; `None` for `1000 + 20 · tasks · (width + height) / robots` seconds.
    pub max_time: Option<f64>,
    /// Threads for the ORCA velocity computation, on one pool built per run (results are
    /// identical for any count; crowds of fewer than 512 robots use the calling thread alone).
    pub threads: usize,
    /// The clock that times each motion step, so that with more than one thread a
    /// [`Governor`](dcmrta_orca::Governor) runs each step on the pool or on the calling
    /// thread, whichever recent steps say is faster (a loaded machine can make the pool
    /// slower). `None`: every step on the pool. Given by the caller because this crate never
    /// reads the clock; it changes only the speed, never the results.
    #[serde(skip)]
    pub clock: Option<StepClock>,
    /// Whether ORCA scales velocities that rounding makes a hair faster than the top speed
    /// back onto it (`dcmrta_orca::Simulator::set_speed_clamp`; on by default, off is RVO2's
    /// arithmetic bit for bit).
    pub speed_clamp: bool,
}

impl MotionConfig {
    /// The defaults for `mode`: radius 0.4 cells, top speed 1 cell/s, Δt 0.25 s, neighbour
    /// distance 3 cells, 10 neighbours, time horizons 2 s (robots) and 1 s (walls), goal
    /// tolerance 0.5 cells (the robot is over its goal cell), stuck after 30 s without progress.
    pub fn new(mode: MotionMode) -> Self {
        Self {
            mode,
            agent: AgentParams {
                neighbor_dist: 3.0,
                max_neighbors: 10,
                time_horizon: 2.0,
                time_horizon_obst: 1.0,
                radius: 0.4,
                max_speed: 1.0,
            },
            time_step: 0.25,
            goal_tolerance: 0.5,
            waypoint_tolerance: 0.5,
            stuck_after: 30.0,
            max_time: None,
            threads: 1,
            clock: None,
            speed_clamp: true,
        }
    }

    /// Checks that the parameters a continuous run divides by or compares with are finite and
    /// positive, and that the radius is at most [`MAX_RADIUS`].
    pub(crate) fn check(&self) -> Result<(), SimError> {
        let a = self.agent;
        if !(a.radius > 0.0 && a.radius <= MAX_RADIUS) {
            return Err(SimError::Config(format!(
                "robot radius {} cells: give more than 0 and at most {MAX_RADIUS}",
                a.radius
            )));
        }
        let params_ok = a.max_speed > 0.0
            && self.time_step > 0.0
            && self.goal_tolerance > 0.0
            && self.stuck_after > 0.0
            && [a.radius, a.max_speed, self.time_step, self.goal_tolerance, self.stuck_after]
                .iter()
                .all(|v| v.is_finite());
        if !params_ok {
            return Err(SimError::Config("motion parameters must be finite and positive".into()));
        }
        Ok(())
    }

    /// The simulated-time cap of a run of `tasks` tasks and `robots` robots on `layout`.
    pub(crate) fn time_cap(&self, layout: &Layout, tasks: usize, robots: usize) -> f64 {
        self.max_time.unwrap_or_else(|| {
            1000.0
                + 20.0 * tasks as f64 * f64::from(layout.width() + layout.height()) / robots as f64
        })
    }
}

/// Why a run could not be completed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SimError {
    /// A parameter is out of range.
    #[error("invalid configuration: {0}")]
    Config(String),
    /// A task's cell is not in the layout's main area.
    #[error("task {id}: {which} {cell} is not a reachable free cell of layout '{layout}'")]
    BadTask {
        /// Task id.
        id: u64,
        /// `origin` or `destination`.
        which: &'static str,
        /// The cell.
        cell: Cell,
        /// Layout name.
        layout: String,
    },
    /// The navigation metric cannot connect two cells the run needs.
    #[error("no path from {from} to {to}")]
    Unreachable {
        /// Start.
        from: Cell,
        /// Goal.
        to: Cell,
    },
    /// The policy failed or returned an index outside the queue.
    #[error("policy '{policy}' failed at t = {time}: {error}")]
    Policy {
        /// Policy name.
        policy: String,
        /// Time of the decision.
        time: f64,
        /// What went wrong.
        error: PolicyError,
    },
}

/// Seeded distinct start cells in the layout's main area.
pub fn start_cells(layout: &Layout, robots: usize, seed: u64) -> Result<Vec<Cell>, SimError> {
    let area = layout.main_area();
    if robots > area.len() {
        return Err(SimError::Config(format!(
            "cannot place {robots} robots on the {} reachable free cells of layout '{}'",
            area.len(),
            layout.name()
        )));
    }
    let mut rng = stream(seed, Stream::Starts);
    Ok(sample(&mut rng, area.len(), robots).into_iter().map(|i| area[i]).collect())
}

/// Checks the configuration and tasks against the layout and returns the robots' start cells.
pub(crate) fn prepare(
    layout: &Layout,
    tasks: &[Task],
    config: &SimConfig,
) -> Result<Vec<Cell>, SimError> {
    if config.robots == 0 {
        return Err(SimError::Config("at least one robot is needed".into()));
    }
    if config.queue == 0 {
        return Err(SimError::Config("the queue must hold at least one task".into()));
    }
    if tasks.is_empty() {
        return Err(SimError::Config("at least one task is needed".into()));
    }
    for t in tasks {
        for (which, cell) in [("origin", t.origin), ("destination", t.destination)] {
            if !layout.in_main_area(cell) {
                return Err(SimError::BadTask {
                    id: t.id,
                    which,
                    cell,
                    layout: layout.name().into(),
                });
            }
        }
    }
    match &config.starts {
        None => start_cells(layout, config.robots, config.seed),
        Some(s) if s.len() != config.robots => Err(SimError::Config(format!(
            "{} start cells given for {} robots",
            s.len(),
            config.robots
        ))),
        Some(s) => match s.iter().find(|c| !layout.in_main_area(**c)) {
            Some(bad) => {
                Err(SimError::Config(format!("start cell {bad} is not a reachable free cell")))
            }
            None => Ok(s.clone()),
        },
    }
}
