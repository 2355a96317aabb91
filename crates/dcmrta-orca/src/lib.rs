//! ORCA — Optimal Reciprocal Collision Avoidance for many disc-shaped agents
//! among static polygonal obstacles ("Reciprocal n-body collision avoidance",
//! van den Berg, Guy, Lin, Manocha 2011), ported faithfully from the reference
//! C++ RVO2 library.
//!
//! Each step, every agent looks at its nearest neighbours (an agent k-d tree)
//! and nearby obstacle edges (an obstacle BSP tree), turns each into a
//! half-plane of velocities that keep it collision-free for a time horizon
//! (taking full responsibility for obstacles and half of it for other agents),
//! and picks the permitted velocity closest to its preferred one with a small
//! incremental linear program; when no velocity is permitted, it minimises the
//! largest violation of the agent half-planes while keeping the obstacle ones.
//! All velocities are computed from the same snapshot, then all positions move.
//!
//! ```
//! use dcmrta_orca::{AgentParams, Simulator, Vector};
//!
//! let params = AgentParams {
//!     neighbor_dist: 15.0, max_neighbors: 10, time_horizon: 10.0,
//!     time_horizon_obst: 10.0, radius: 1.5, max_speed: 2.0,
//! };
//! let mut sim = Simulator::new(0.25, params)?;
//! let a = sim.add_agent(Vector::new(-10.0, 0.0))?;
//! let b = sim.add_agent(Vector::new(10.0, 0.0))?;
//! sim.set_pref_velocity(a, Vector::new(1.0, 0.0))?;
//! sim.set_pref_velocity(b, Vector::new(-1.0, 0.0))?;
//! for _ in 0..100 {
//!     sim.step();
//! }
//! assert!(sim.position(a).x > 10.0 && sim.position(b).x < -10.0);
//! # Ok::<(), dcmrta_orca::OrcaError>(())
//! ```
//!
//! The [`scenario`] module adds a JSON scenario format and the goal-seeking
//! loop of RVO2's examples. The crate does no I/O of any kind (no files, no
//! clock, no printing) and starts no threads: [`Simulator::step_in`] computes
//! the velocities on a rayon thread pool that the caller builds and passes in,
//! and the [`governor`] tells the caller, from step times the caller measures,
//! whether the pool or the calling thread has lately been faster.
//!
//! # Determinism
//!
//! The same inputs give bit-identical outputs: the geometry uses only `+ − × ÷`
//! and `sqrt` (all correctly rounded IEEE 754 operations) in a fixed order, and
//! neighbour order is fully determined by the data. [`Simulator::step_in`]
//! gives bit-for-bit the result of [`Simulator::step`], because each agent's new
//! velocity depends only on the snapshot at the start of the step. The scenario
//! module's trigonometry goes through `libm`, so scenario runs are reproducible
//! across platforms as well.
//!
//! # Faithfulness check
//!
//! During development, RVO2's own `Agent.cpp` and `KdTree.cpp` were compiled
//! with `float` replaced by `double` and run side by side with this crate on
//! RVO2's Circle (250 agents) and Blocks (100 agents, 4 obstacles) set-ups and
//! on a mixed scenario (concave and convex polygons, a segment, an edge split by
//! the obstacle tree, per-agent parameters) for 1500 steps each: every position
//! of every step agreed bit for bit with the speed clamp of deviation 6
//! switched off ([`Simulator::set_speed_clamp`], a scenario's
//! `"speed_clamp": false`, `dcmrta orca --no-speed-clamp`); with the clamp on,
//! the default, the trajectories in which a speed overshoots differ from
//! RVO2's from that step on. The test
//! `scenario::tests::reproduces_the_rvo2_reference_bit_for_bit` pins the
//! reference's positions after 300 steps of the mixed scenario. Reproducing
//! the reference's rounding is also why vector-by-scalar division multiplies
//! by the reciprocal, as RVO2's `Vector2` does.
//!
//! # Deviations from RVO2
//!
//! The algorithm (neighbour search, ORCA lines for obstacles and agents, the
//! three linear programs, line order, tolerances, the obstacle-tree splitting)
//! follows RVO2 statement by statement. The differences are:
//!
//! 1. **Precision**: [`Real`] is `f64` (RVO2 uses `float`); `RVO_EPSILON` keeps
//!    its value 1e-5. Results therefore differ from those of RVO2 as shipped
//!    (in `float`) by rounding, and match RVO2 compiled for `double` (see the
//!    faithfulness check above).
//! 2. **Validation instead of garbage**: invalid inputs are rejected with an
//!    [`OrcaError`] where RVO2 accepts them: non-finite positions, velocities,
//!    preferred velocities or vertices; negative or non-finite radius, speed or
//!    neighbour distance; non-positive time horizons or time step (RVO2 divides
//!    by them); obstacles with fewer than two vertices (RVO2 returns
//!    `RVO_ERROR`) or with two coincident consecutive vertices (a zero-length
//!    edge, whose direction RVO2 computes as NaN); agent indices out of range in
//!    setters (RVO2 has undefined behaviour).
//! 3. **Agent centre exactly on an obstacle vertex**: RVO2 normalises the zero
//!    vector (NaN). Here the ORCA line then uses the outward side of the edge
//!    being processed, as for a collision with the edge itself.
//! 4. **Two overlapping agents with relative velocity exactly at the
//!    one-time-step cut-off centre** (`w = 0`, e.g. two agents at the same spot
//!    with the same velocity): RVO2 divides by `|w| = 0`. Here the relative
//!    velocity is pushed straight away from the other agent, or, if the centres
//!    coincide too, along −x for the lower index and +x for the higher one, so
//!    the pair separates.
//! 5. **Obstacle legs**: `sqrt(|p|² − r²)` is taken of `max(0, |p|² − r²)`, so
//!    that rounding at the boundary between RVO2's "collision" and "no
//!    collision" branches cannot produce NaN. For any input where RVO2's value is
//!    a number, the value is unchanged.
//! 6. **Hard speed limit**: RVO2's linear programs occasionally return a
//!    velocity a hair faster than `max_speed` (rounding in `linearProgram1`'s
//!    discriminant; up to ~1e-7 relative was seen in random tests, when
//!    `linearProgram3` intersects two nearly parallel lines far from the
//!    origin). Such a result is scaled back onto the speed circle, so
//!    `|v| ≤ max_speed` holds up to one rounding. This changes the bits of the
//!    trajectories in which it happens (in the reference comparison above, 3
//!    agent-steps of 9600 overshot, by less than 1e-9 relative). The clamp is
//!    on by default and can be switched off
//!    ([`Simulator::set_speed_clamp`]) to reproduce RVO2 exactly.
//! 7. **Last-resort NaN guard**: if a computed velocity is nevertheless not
//!    finite (only possible through overflow with extreme coordinates), the
//!    agent keeps its previous velocity, scaled down to `max_speed` if faster.
//!    RVO2 would propagate the NaN into the position.
//! 8. **Obstacles added after processing** take effect at the next step (the
//!    tree is rebuilt automatically); RVO2 ignores them until
//!    `processObstacles` is called again. Calling
//!    [`Simulator::process_obstacles`] explicitly, as RVO2 requires, behaves
//!    identically.
//! 9. **[`Simulator::add_agent`]** gives the new agent zero velocity; RVO2's
//!    agent defaults also carry an initial velocity (use
//!    [`Simulator::add_agent_with`] for that).
//! 10. **Parallelism**: RVO2 parallelises both the velocity and the update loop
//!     with OpenMP; here only the velocity computation is parallel (the update
//!     is a trivial loop), in contiguous blocks of agent indices on a rayon
//!     pool the caller passes in; a crowd is shared out as if among one
//!     thread per 256 agents at most, so below 512 agents it stays on the
//!     calling thread. The results are identical either way.
//! 11. **Not ported**: `queryVisibility`, `removeObstacle`/`clearObstacle`, the
//!     per-parameter setters (replaced by [`Simulator::set_params`]) and the
//!     neighbour/ORCA-line introspection getters.
//!
//! Implementation choices that do not change results: the agent k-d tree keeps
//! RVO2's in-place partitioning of a persistent agent order but stores copies
//! of position, velocity and radius instead of pointers (they are a snapshot of
//! the start of the step either way), and all buffers (neighbour lists, ORCA
//! lines, `linearProgram3`'s projected lines) are reused across agents and steps
//! instead of being allocated. Each agent keeps a candidate list (the agents within a
//! margin of its neighbour reach when the list was made) and picks its neighbours from it
//! while the distance every agent has moved since guarantees that they are RVO2's, equal
//! distances ordered as RVO2's tree traversal visits them; otherwise it searches the tree
//! and makes a new list (`candidates` module). Either way it finds RVO2's neighbours in
//! RVO2's order, so the step is the same bit for bit.
//!
//! Scenario-level differences from RVO2's example programs are listed in the
//! [`scenario`] module.

mod agent;
mod candidates;
mod error;
pub mod governor;
mod kdtree;
pub mod line;
pub mod linear_program;
pub mod math;
mod obstacle;
mod obstacle_tree;
pub mod scenario;
mod simulator;
#[cfg(test)]
mod test_support;

pub use agent::AgentParams;
pub use error::OrcaError;
pub use governor::{Governor, Way};
pub use line::Line;
pub use math::{Real, Vector};
pub use scenario::{Scenario, ScenarioError, ScenarioRun};
pub use simulator::Simulator;
