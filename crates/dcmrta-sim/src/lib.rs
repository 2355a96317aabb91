//! Lifelong pickup-and-delivery simulation (DC-MRTA paper §IV–V).
//!
//! - [`tasks`]: seeded task streams (the paper's "designated" generator, in Gaussian-cluster and
//!   region modes) and task lists parsed from CSV or JSON text.
//! - [`config`]: what a run is given ([`SimConfig`], [`MotionConfig`]), the checks made before
//!   it starts, and why it can fail ([`SimError`]).
//! - [`sim`]: the event-driven simulator for the direct and A* modes: robots become free one at
//!   a time, a [`dcmrta_alloc::Policy`] picks a task, the navigation metric gives the travel
//!   delay.
//! - [`motion`]: the continuous modes: robots follow A* paths in continuous space, with ORCA
//!   collision avoidance or without it. Both simulators allocate through one dispatcher.
//! - [`report`]: what a run reports ([`Report`]) and the record of each decision
//!   ([`DecisionRecord`]); [`trace`]: observers of decisions and frames for replays.
//! - [`nav_kind`]: the navigation modes by name ([`NavKind`]).
//! - [`noise`]: execution-time models ([`NoiseModel`]: `none`, `paper`, `exp:F`), the delay a
//!   task takes beyond its plan.
//! - [`rollout`]: the rollout references ([`Rollout`]), simulator only: each decision rolls
//!   the future forward with MPDM for every queued task — the true future (`oracle-rollout:H`,
//!   clairvoyant) or futures sampled from what the plan knows (`sampled-rollout:H`).
//! - [`stats`]: mean and 95% confidence intervals over seeds (from `dcmrta-stats`).
//! - [`experiment`]: A/B experiments in process, routed and reported as the service does.
//! - [`table`]: the paper's Table I as a grid of runs, aggregated and rendered as markdown/CSV.
//!
//! Nothing here does I/O or reads the clock: the caller passes text in and gets values out, so
//! the same seed gives the same report everywhere.

pub mod config;
mod dispatch;
pub mod experiment;
pub mod motion;
pub mod nav_kind;
pub mod noise;
pub mod report;
pub mod rng;
pub mod rollout;
pub mod sim;
pub mod stats;
pub mod table;
pub mod tasks;
pub mod trace;
pub mod walls;

pub use config::{MotionConfig, MotionMode, SimConfig, SimError, StepClock};
pub use motion::simulate_motion;
pub use nav_kind::NavKind;
pub use noise::{NoiseError, NoiseModel};
pub use report::{DecisionRecord, MotionStats, QueuedTaskRecord, Report};
pub use rollout::Rollout;
pub use sim::{simulate, simulate_rollout, simulate_with_rollouts};
pub use tasks::{TaskError, TaskMode, generate_tasks, parse_tasks};
pub use trace::{Frame, FrameRecorder, Observer, RobotFrame, RobotPhase};
