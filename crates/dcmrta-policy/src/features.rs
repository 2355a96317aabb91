//! The network's inputs, computed from an allocation request.
//!
//! Everything is divided by the layout's scale `s = max(width, height)` so that one network
//! can serve layouts of different sizes:
//!
//! - per task, [`TASK_FEATURES`] = 7 values: origin x, y; destination x, y (cell centres);
//!   `k`, the navigation distance from the free robot to the origin; `l`, the task length
//!   (origin to destination); and `c`, the earliest time any *other* robot could reach the
//!   origin (its remaining time plus its navigation distance from where it becomes free;
//!   [`dcmrta_nav::DistanceOracle::earliest_arrival`], which skips robots that cannot beat
//!   the best found without changing the minimum).
//!   The first six are the paper's (§IV-B); `c` is ours: it lets the network see what the
//!   regret-based baseline sees (the fleet's alternative to the free robot), which the paper's
//!   features only give through robot positions and straight lines. Last, `a` (also ours), the
//!   look-ahead advantage: how much later, in total, the free robot and the robots free next
//!   reach their pickups if the free robot takes this task than in their best assignment
//!   (`dcmrta_alloc::Lookahead`'s scores, with at most [`LOOKAHEAD_OTHERS`] other robots),
//!   negated: 0 for the task of the best assignment, negative for the others.
//! - per robot (all robots, the free one included), [`ROBOT_FEATURES`] = 3: x, y, remaining
//!   time (robots move one cell per second, so time and distance share the scale).
//! - the free robot, [`FREE_FEATURES`] = 3: x, y, and `ln(M) / 10` (its remaining time, the
//!   paper's third value, is always 0; the fleet size is what the pooled robot embedding
//!   cannot tell, and which heuristic wins depends on it).
//!
//! A task whose origin the free robot cannot reach gets `k = c = 2` (twice the scale), `a = −2`,
//! and is marked unreachable: the policy never picks it.

use dcmrta_alloc::{AllocationRequest, Lookahead, Policy, PolicyError};
use dcmrta_layout::Cell;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;

/// Values per task.
pub const TASK_FEATURES: usize = 8;
/// Other robots the look-ahead feature matches at most (the 9 free soonest).
pub const LOOKAHEAD_OTHERS: usize = 9;
/// Values per robot.
pub const ROBOT_FEATURES: usize = 3;
/// Values for the free robot.
pub const FREE_FEATURES: usize = 3;

/// The network's inputs for one decision, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Inputs {
    /// `[n, TASK_FEATURES]`.
    pub tasks: Vec<f32>,
    /// `[m, ROBOT_FEATURES]`.
    pub robots: Vec<f32>,
    /// `[FREE_FEATURES]`.
    pub free: [f32; FREE_FEATURES],
    /// Whether the free robot can reach each task's origin.
    pub reachable: Vec<bool>,
}

impl Inputs {
    /// Number of tasks `N`.
    pub fn n(&self) -> usize {
        self.reachable.len()
    }

    /// Number of robots `M`.
    pub fn m(&self) -> usize {
        self.robots.len() / ROBOT_FEATURES
    }
}

/// The normalisation scale of a grid: `max(width, height)`, at least 1.
pub fn scale(extent: (u32, u32)) -> f64 {
    f64::from(extent.0.max(extent.1).max(1))
}

fn centre(c: Cell) -> (f64, f64) {
    (f64::from(c.x) + 0.5, f64::from(c.y) + 0.5)
}

/// Work of [`encode`] for `robots` robots and `tasks` tasks, in the steps of
/// [`Policy::cost`]: the look-ahead matching and every other robot's distance to every pickup.
pub fn encode_cost(robots: usize, tasks: usize) -> u64 {
    Lookahead { horizon: None, others: Some(LOOKAHEAD_OTHERS) }
        .cost(robots, tasks)
        .saturating_add((robots as u64).saturating_mul(tasks as u64))
}

/// Multiply-adds of the network counted as one step of [`Policy::cost`] when the native
/// forward runs it. Measured on the decision bench (N = 10, M = 100, H = 32, 454 656
/// multiply-adds, AMD EPYC with AVX2): the forward took 7.4 µs and the features 7.8 µs for
/// their 3 000 steps, so a step of the features took 2.6 ns and the forward ran about
/// 160 multiply-adds in that time. 64 leaves a margin of 2.5×, for CPUs without AVX2 too.
pub const NATIVE_MACS_PER_STEP: u64 = 64;
/// The same for a model tract runs: 41 µs for that forward is about 29 multiply-adds per
/// step; 8 (one vector) leaves a margin of 3.6×.
pub const TRACT_MACS_PER_STEP: u64 = 8;

/// Work of the network's forward pass with hidden width `hidden`: a few `H × H` layers per
/// task and per robot, `4 H²` multiply-adds per row, counted `macs_per_step` to a step
/// ([`NATIVE_MACS_PER_STEP`], [`TRACT_MACS_PER_STEP`]).
pub fn network_cost(hidden: usize, robots: usize, tasks: usize, macs_per_step: u64) -> u64 {
    let h2 = (hidden as u64).saturating_mul(hidden as u64);
    (robots as u64)
        .saturating_add(tasks as u64)
        .saturating_add(1)
        .saturating_mul(h2.saturating_mul(4))
        .div_ceil(macs_per_step.max(1))
}

/// Computes the inputs for `request`. Fails on an empty queue, a free-robot index out of range,
/// or a queue none of whose origins the free robot can reach.
pub fn encode(request: &AllocationRequest<'_>) -> Result<Inputs, PolicyError> {
    encode_until(request, &|| false)
}

/// [`encode`], giving up with [`PolicyError::Stopped`] when `stop()` says so (checked through
/// the look-ahead matchings, the costly part).
pub fn encode_until(
    request: &AllocationRequest<'_>,
    stop: &dyn Fn() -> bool,
) -> Result<Inputs, PolicyError> {
    if request.queue.is_empty() {
        return Err(PolicyError::EmptyQueue);
    }
    let free = *request.free()?;
    let s = scale(request.extent);
    let unreachable = 2.0 * s;
    // The other robots as (time they can start, where), soonest first: what `c` minimises
    // over, in the order that lets the oracle stop early.
    let mut others: Vec<(f64, Cell)> = (0..request.robots.len())
        .filter(|&i| i != request.free_robot)
        .map(|i| (request.robots[i].remaining_time.max(0.0), request.robots[i].position))
        .collect();
    others.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));

    // The look-ahead is deterministic and ignores the generator it is handed.
    let ahead = Lookahead { horizon: None, others: Some(LOOKAHEAD_OTHERS) }
        .choose_until(request, &mut ChaCha8Rng::seed_from_u64(0), stop)?
        .scores;
    let best = ahead.iter().copied().filter(|v| v.is_finite()).fold(f64::NEG_INFINITY, f64::max);
    let mut tasks = Vec::with_capacity(request.queue.len() * TASK_FEATURES);
    let mut reachable = Vec::with_capacity(request.queue.len());
    for (task, &score) in request.queue.iter().zip(&ahead) {
        let k = request.nav.distance(free.position, task.origin);
        let c = request.nav.earliest_arrival(task.origin, &others).unwrap_or(f64::INFINITY);
        let l = request.nav.distance(task.destination, task.origin).unwrap_or(unreachable);
        let (ox, oy) = centre(task.origin);
        let (dx, dy) = centre(task.destination);
        reachable.push(k.is_some());
        let (k, c) = match k {
            Some(k) => (k, if c.is_finite() { c } else { k }),
            None => (unreachable, unreachable),
        };
        let a = if score.is_finite() { score - best } else { -unreachable };
        tasks.extend([ox, oy, dx, dy, k, l, c, a].map(|v| (v / s) as f32));
    }
    if !reachable.iter().any(|&r| r) {
        return Err(PolicyError::NoReachableTask { from: free.position });
    }
    let mut robots = Vec::with_capacity(request.robots.len() * ROBOT_FEATURES);
    for r in request.robots {
        let (x, y) = centre(r.position);
        robots.extend([x, y, r.remaining_time.max(0.0)].map(|v| (v / s) as f32));
    }
    let (fx, fy) = centre(free.position);
    let fleet = (request.robots.len() as f64).ln() / 10.0;
    let free = [(fx / s) as f32, (fy / s) as f32, fleet as f32];
    Ok(Inputs { tasks, robots, free, reachable })
}
