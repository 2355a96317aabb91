//! What a run reports: the [`Report`] of its totals (with [`MotionStats`] for the continuous
//! modes), and the [`DecisionRecord`] of every allocation decision, for auditing a run.

use dcmrta_alloc::Task;
use dcmrta_layout::{Cell, Layout};
use serde::Serialize;

use crate::config::{MotionConfig, MotionMode, SimConfig};
use crate::stats::percentile;

/// The outcome of a run. Everything in it follows from the inputs and the seed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    /// Layout name.
    pub layout: String,
    /// Navigation metric name.
    pub nav: String,
    /// Policy name.
    pub policy: String,
    /// Number of robots.
    pub robots: usize,
    /// Number of tasks completed.
    pub tasks: usize,
    /// Visible queue length.
    pub queue: usize,
    /// Run seed.
    pub seed: u64,
    /// Total travel delay: the sum over tasks of the time from assignment to arrival at the
    /// pickup, in seconds (the paper's metric).
    pub ttd: f64,
    /// Mean travel delay per task.
    pub mean_ttd: f64,
    /// Time at which the last task was completed.
    pub makespan: f64,
    /// Mean wait per task: from the task's entry into the visible queue to its pickup.
    pub mean_wait: f64,
    /// 95th percentile (nearest rank) of the wait per task.
    pub p95_wait: f64,
    /// Busy time (driving to pickups and carrying) over `robots × makespan`.
    pub utilisation: f64,
    /// Number of allocation decisions made (one per task).
    pub decisions: usize,
    /// Collisions, stuck robots and completion, for the continuous motion modes only.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub motion: Option<MotionStats>,
}

/// One queued task as the policy saw it, for the decision log.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct QueuedTaskRecord {
    /// Task id.
    pub id: u64,
    /// Pickup cell.
    pub origin: Cell,
    /// Drop cell.
    pub destination: Cell,
    /// Distance from the free robot to the pickup (`null` if unreachable).
    pub k: Option<f64>,
    /// Task length, pickup to drop.
    pub l: f64,
}

/// One allocation decision, for auditing a run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DecisionRecord {
    /// Time of the decision.
    pub time: f64,
    /// Id of the free robot.
    pub robot: u32,
    /// Its position.
    pub position: Cell,
    /// The visible queue, oldest first.
    pub queue: Vec<QueuedTaskRecord>,
    /// Id of the chosen task.
    pub chosen: u64,
    /// Travel delay of the chosen task by the navigation metric (`k` of the chosen task). In
    /// the event-driven modes this is the realised delay; in the continuous modes the realised
    /// delay comes from the motion and is summed in the report.
    pub ttd: f64,
}

/// What the continuous modes add to a [`Report`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MotionStats {
    /// ORCA or free.
    pub mode: MotionMode,
    /// Robot radius in cells.
    pub radius: f64,
    /// Simulation step in seconds.
    pub time_step: f64,
    /// Steps simulated.
    pub steps: u64,
    /// Robot pairs whose disks overlapped by more than 1% of the radius, counted once per
    /// contiguous overlap interval.
    pub robot_collisions: u64,
    /// Robots that penetrated a wall by more than 1% of the radius, once per interval.
    pub wall_collisions: u64,
    /// Deepest robot–robot overlap seen, as a fraction of the radius.
    pub max_overlap: f64,
    /// Times a robot was found stuck and recovered.
    pub stuck_events: u64,
    /// Pickups and drops reached by the stuck rule, not by the goal tolerance: the robot was
    /// inside its goal cell but kept from its centre (by other robots, or by walls) for as long
    /// as counts as stuck.
    pub stuck_arrivals: u64,
    /// Tasks delivered.
    pub completed: usize,
    /// Whether the run hit the time cap before every task was delivered.
    pub incomplete: bool,
}

impl MotionStats {
    /// Nothing counted yet, for a run with `motion`.
    pub(crate) fn new(motion: &MotionConfig) -> Self {
        Self {
            mode: motion.mode,
            radius: motion.agent.radius,
            time_step: motion.time_step,
            steps: 0,
            robot_collisions: 0,
            wall_collisions: 0,
            max_overlap: 0.0,
            stuck_events: 0,
            stuck_arrivals: 0,
            completed: 0,
            incomplete: false,
        }
    }
}

/// What a run adds up to, for [`report`].
pub(crate) struct Totals {
    /// Sum of the travel delays of the tasks picked up.
    pub ttd: f64,
    /// Wait (queue entry to pickup) of every task picked up.
    pub waits: Vec<f64>,
    /// When the run ended: the last delivery, or the time cap.
    pub end: f64,
    /// Robot-seconds spent busy.
    pub busy: f64,
    /// Decisions made.
    pub decisions: usize,
}

/// The report of a run; means are over the tasks picked up (all of them unless a continuous
/// run hit its time cap).
pub(crate) fn report(
    layout: &Layout,
    nav: &str,
    policy: &str,
    tasks: &[Task],
    config: &SimConfig,
    totals: Totals,
    motion: Option<MotionStats>,
) -> Report {
    let Totals { ttd, waits, end, busy, decisions } = totals;
    let picked = waits.len().max(1) as f64;
    Report {
        layout: layout.name().to_string(),
        nav: nav.to_string(),
        policy: policy.to_string(),
        robots: config.robots,
        tasks: tasks.len(),
        queue: config.queue,
        seed: config.seed,
        ttd,
        mean_ttd: ttd / picked,
        makespan: end,
        mean_wait: waits.iter().sum::<f64>() / picked,
        p95_wait: percentile(&waits, 95.0).unwrap_or(0.0),
        utilisation: if end > 0.0 { busy / (config.robots as f64 * end) } else { 0.0 },
        decisions,
        motion,
    }
}
