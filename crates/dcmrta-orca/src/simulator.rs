//! The simulation driver (RVO2's `RVOSimulator`): owns the agents and
//! obstacles, and advances everything by one time step at a time.
//!
//! A step is two-phase, as in RVO2: first every agent's new velocity is
//! computed from the state at the start of the step (agent k-d tree, neighbour
//! search, ORCA lines, linear programs); only then are all velocities and
//! positions updated. The outcome of a step therefore does not depend on the
//! order in which agents are processed, which is what makes
//! [`Simulator::step_in`] (on a rayon pool) bit-for-bit identical to
//! [`Simulator::step`].

use rayon::prelude::*;

use crate::agent::{Agent, AgentParams, Scratch, World, compute_new_velocity};
use crate::candidates::{Candidates, Motion};
use crate::error::OrcaError;
use crate::kdtree::AgentTree;
use crate::math::{Real, Vector, abs_sq, is_finite};
use crate::obstacle::{Obstacle, push_polygon};
use crate::obstacle_tree::ObstacleTree;

/// Fewest agents per thread for which [`Simulator::step_in`] uses another
/// thread. With 1000 agents a step takes about 0.2 ms on the 2-core
/// development VM; with a few hundred agents handing the work to the pool costs
/// about what a second thread saves. Tests use 1 so that even tiny crowds
/// exercise the pool.
const MIN_AGENTS_PER_THREAD: usize = if cfg!(test) { 1 } else { 256 };

/// Blocks of agents per pool thread in [`Simulator::step_in`]: more than one, so
/// that a thread the operating system runs late (the machine is shared) has its
/// blocks taken over by the others instead of holding up the step.
const BLOCKS_PER_THREAD: usize = 4;

/// A 2-D crowd of disc-shaped agents moving among static polygonal obstacles,
/// each agent choosing its velocity with ORCA.
///
/// Agents are numbered `0, 1, …` in the order they are added. Accessors that
/// take an agent index panic on an index that is out of range (like slice
/// indexing); setters return [`OrcaError::AgentOutOfRange`] instead.
#[derive(Clone, Debug)]
pub struct Simulator {
    time_step: Real,
    global_time: Real,
    defaults: AgentParams,
    agents: Vec<Agent>,
    obstacles: Vec<Obstacle>,
    /// Obstacles were added since the obstacle tree was last built.
    obstacles_dirty: bool,
    obstacle_tree: ObstacleTree,
    agent_tree: AgentTree,
    /// New velocities of the current step (phase one's output).
    new_velocities: Vec<Vector>,
    /// By agent, its candidate list and how far its neighbours reached in the step before
    /// (phase one reads and rewrites them; see [`compute_new_velocity`]).
    near: Vec<Candidates>,
    /// How far the agents have moved, for the candidate lists (see [`crate::candidates`]).
    motion: Motion,
    /// One scratch set per block of agents of `step_in` (index 0 also serves
    /// `step`), kept across steps for the capacity of their buffers.
    scratch: Vec<Scratch>,
    /// Clamp rounding overshoots of the speed limit (deviation 6 of the crate
    /// docs); off, the step is RVO2's arithmetic bit for bit.
    clamp_speed: bool,
}

impl Simulator {
    /// Creates an empty simulator with time step `time_step` (seconds per step)
    /// and the parameters that [`add_agent`](Self::add_agent) gives new agents.
    pub fn new(time_step: Real, defaults: AgentParams) -> Result<Self, OrcaError> {
        if !(time_step.is_finite() && time_step > 0.0) {
            return Err(OrcaError::InvalidTimeStep(time_step));
        }
        defaults.validate()?;
        Ok(Simulator {
            time_step,
            global_time: 0.0,
            defaults,
            agents: Vec::new(),
            obstacles: Vec::new(),
            obstacles_dirty: false,
            obstacle_tree: ObstacleTree::default(),
            agent_tree: AgentTree::default(),
            new_velocities: Vec::new(),
            near: Vec::new(),
            motion: Motion { travelled: 0.0, epoch: 0 },
            scratch: vec![Scratch::default()],
            clamp_speed: true,
        })
    }

    /// Adds an agent at `position` with the default parameters and zero
    /// velocity; returns its index.
    pub fn add_agent(&mut self, position: Vector) -> Result<usize, OrcaError> {
        self.add_agent_with(position, self.defaults, Vector::zeros())
    }

    /// Adds an agent at `position` with its own parameters and initial velocity;
    /// returns its index. Its preferred velocity starts at zero.
    pub fn add_agent_with(
        &mut self,
        position: Vector,
        params: AgentParams,
        velocity: Vector,
    ) -> Result<usize, OrcaError> {
        check_finite("position", position)?;
        check_finite("velocity", velocity)?;
        params.validate()?;
        self.agents.push(Agent::new(position, params, velocity));
        self.new_velocities.push(velocity);
        self.near.push(Candidates::default());
        // No candidate list holds the new agent.
        self.motion.epoch += 1;
        Ok(self.agents.len() - 1)
    }

    /// Adds a polygonal obstacle whose vertices are listed counter-clockwise
    /// (two vertices make a segment that blocks from both sides; concave
    /// polygons are fine) and returns the index of its first vertex, as RVO2's
    /// `addObstacle`. Consecutive vertices must differ.
    ///
    /// The obstacle takes effect once the obstacle tree is rebuilt, by
    /// [`process_obstacles`](Self::process_obstacles) or automatically at the
    /// next step.
    pub fn add_obstacle(&mut self, vertices: &[Vector]) -> Result<usize, OrcaError> {
        let first = push_polygon(&mut self.obstacles, vertices)?;
        self.obstacles_dirty = true;
        Ok(first)
    }

    /// Builds the obstacle BSP tree (RVO2's `processObstacles`), splitting
    /// obstacle edges that straddle a partition line; the split pieces count as
    /// extra vertices in [`obstacle_count`](Self::obstacle_count). Call it once
    /// after adding the obstacles. Calling it again rebuilds the tree over all
    /// current vertices, split pieces included, as RVO2 does.
    pub fn process_obstacles(&mut self) {
        self.obstacle_tree = ObstacleTree::build(&mut self.obstacles);
        self.obstacles_dirty = false;
    }

    /// Switches the speed clamp (deviation 6 of the crate docs) on or off; it
    /// is on in a new simulator. On, a velocity the linear programs return a
    /// hair faster than `max_speed` (through rounding) is scaled back onto the
    /// speed circle. Off, every step is RVO2's arithmetic (built with `double`)
    /// bit for bit, and a speed may exceed `max_speed` by about 1e-9 relative.
    pub fn set_speed_clamp(&mut self, on: bool) {
        self.clamp_speed = on;
    }

    /// Whether the speed clamp is on (see [`set_speed_clamp`](Self::set_speed_clamp)).
    pub fn speed_clamp(&self) -> bool {
        self.clamp_speed
    }

    /// Sets the velocity agent `agent` would like to move with (typically
    /// towards its goal); ORCA picks the permitted velocity closest to it.
    pub fn set_pref_velocity(&mut self, agent: usize, v: Vector) -> Result<(), OrcaError> {
        check_finite("preferred velocity", v)?;
        self.agent_mut(agent)?.pref_velocity = v;
        Ok(())
    }

    /// Moves agent `agent` to `p` instantly (a teleport: no collision check, the
    /// velocity is kept).
    pub fn set_position(&mut self, agent: usize, p: Vector) -> Result<(), OrcaError> {
        check_finite("position", p)?;
        self.agent_mut(agent)?.position = p;
        // The candidate lists assume that agents move only by their velocities.
        self.motion.epoch += 1;
        Ok(())
    }

    /// Overrides agent `agent`'s current velocity (the one its neighbours
    /// reciprocate against in the next step).
    pub fn set_velocity(&mut self, agent: usize, v: Vector) -> Result<(), OrcaError> {
        check_finite("velocity", v)?;
        self.agent_mut(agent)?.velocity = v;
        Ok(())
    }

    /// Replaces agent `agent`'s parameters.
    pub fn set_params(&mut self, agent: usize, params: AgentParams) -> Result<(), OrcaError> {
        params.validate()?;
        self.agent_mut(agent)?.params = params;
        Ok(())
    }

    /// Advances the simulation by one time step on the calling thread.
    pub fn step(&mut self) {
        self.refresh_obstacles();
        self.agent_tree.build(&self.agents);
        let (world, velocities, near, scratch) = self.parts();
        let scratch = &mut scratch[0];
        for (i, (v, near)) in velocities.iter_mut().zip(near).enumerate() {
            *v = compute_new_velocity(&world, i, near, scratch);
        }
        self.finish_step();
    }

    /// How many of `pool`'s threads [`step_in`](Self::step_in) shares the
    /// current crowd among: one thread per 256 agents at most, and 1 means that
    /// it steps on the calling thread without entering the pool.
    pub fn pool_threads(&self, pool: &rayon::ThreadPool) -> usize {
        self.threads_for(pool.current_num_threads())
    }

    /// How many of `threads` a pool of that size would share the current crowd among
    /// ([`pool_threads`](Self::pool_threads)), known before the pool is built: 1 means that a
    /// pool would go unused.
    pub fn threads_for(&self, threads: usize) -> usize {
        threads.min(self.agents.len() / MIN_AGENTS_PER_THREAD).max(1)
    }

    /// Advances the simulation by one time step, building the agent tree and
    /// computing the new velocities on the threads of `pool`. The result is
    /// bit-for-bit the one of [`step`](Self::step): each agent's new velocity depends only on the state
    /// at the start of the step, so it does not matter which thread computes it
    /// or in which order.
    ///
    /// The agents are cut into a few contiguous blocks per pool thread, so that
    /// rayon's work stealing evens out a thread that the operating system has
    /// descheduled; each block keeps its own scratch buffers across steps. A
    /// crowd is shared out as if among one thread per 256 agents at most, so a
    /// crowd of fewer than 512 agents, too small to gain from sharing, is
    /// computed on the calling thread without entering the pool.
    pub fn step_in(&mut self, pool: &rayon::ThreadPool) {
        let n = self.agents.len();
        let threads = self.pool_threads(pool);
        if threads <= 1 {
            self.step();
            return;
        }
        self.refresh_obstacles();
        let blocks = threads * BLOCKS_PER_THREAD;
        if self.scratch.len() < blocks {
            self.scratch.resize_with(blocks, Scratch::default);
        }
        let block_len = n.div_ceil(blocks);
        // The tree is built in the same pool visit as the velocities, so the pool's threads
        // do not fall asleep between the two.
        pool.install(|| {
            self.agent_tree.build_parallel(&self.agents);
            let (world, velocities, near, scratch) = self.parts();
            let blocks = velocities.par_chunks_mut(block_len).zip(near.par_chunks_mut(block_len));
            blocks.zip(scratch.par_iter_mut()).enumerate().for_each(
                |(k, ((out, near), scratch))| {
                    let first = k * block_len;
                    for (j, (v, near)) in out.iter_mut().zip(near).enumerate() {
                        *v = compute_new_velocity(&world, first + j, near, scratch);
                    }
                },
            );
        });
        self.finish_step();
    }

    /// The read-only view that the velocity computation needs, beside the buffers
    /// it writes: the new velocities, the candidate lists and the scratch sets.
    fn parts(&mut self) -> (World<'_>, &mut [Vector], &mut [Candidates], &mut [Scratch]) {
        let world = World {
            agents: &self.agents,
            tree: &self.agent_tree,
            obstacles: &self.obstacles,
            obstacle_tree: &self.obstacle_tree,
            time_step: self.time_step,
            motion: self.motion,
            clamp_speed: self.clamp_speed,
        };
        (world, &mut self.new_velocities, &mut self.near, &mut self.scratch)
    }

    /// Phase zero, first half: make sure the obstacle tree describes the current obstacles
    /// (the agent tree is built next, on the calling thread or on the pool).
    fn refresh_obstacles(&mut self) {
        if self.obstacles_dirty {
            self.process_obstacles();
        }
    }

    /// Phase two (RVO2's `Agent::update` for all agents): apply the new velocities.
    fn finish_step(&mut self) {
        let dt = self.time_step;
        let (mut fastest_sq, mut furthest): (Real, Real) = (0.0, 0.0);
        for (agent, &v) in self.agents.iter_mut().zip(&self.new_velocities) {
            agent.velocity = v;
            agent.position += v * dt;
            fastest_sq = fastest_sq.max(abs_sq(v));
            furthest = furthest.max(agent.position.x.abs()).max(agent.position.y.abs());
        }
        // The largest move of the step, from above: `|v| dt`, plus the rounding of `v * dt`
        // (relative) and of the sum (an ulp or so of the coordinate), generously. A move that
        // is not finite leaves `travelled` so, and no candidate list is used after it.
        let longest = fastest_sq.sqrt() * dt * (1.0 + 1e-9) + 8.0 * Real::EPSILON * furthest;
        self.motion.travelled += longest;
        self.global_time += dt;
    }

    /// Number of agents.
    pub fn num_agents(&self) -> usize {
        self.agents.len()
    }

    /// Current position of agent `i` (centre of its disc).
    pub fn position(&self, i: usize) -> Vector {
        self.agents[i].position
    }

    /// Current velocity of agent `i` (the one used in the last step).
    pub fn velocity(&self, i: usize) -> Vector {
        self.agents[i].velocity
    }

    /// Current preferred velocity of agent `i`.
    pub fn pref_velocity(&self, i: usize) -> Vector {
        self.agents[i].pref_velocity
    }

    /// Parameters of agent `i`.
    pub fn params(&self, i: usize) -> &AgentParams {
        &self.agents[i].params
    }

    /// The parameters [`add_agent`](Self::add_agent) uses.
    pub fn defaults(&self) -> &AgentParams {
        &self.defaults
    }

    /// Simulated time in seconds: the number of steps taken times the time step
    /// (accumulated step by step, as in RVO2).
    pub fn global_time(&self) -> Real {
        self.global_time
    }

    /// Seconds of simulated time per step.
    pub fn time_step(&self) -> Real {
        self.time_step
    }

    /// Number of obstacle vertices (equivalently, edges), including the pieces
    /// created by splitting edges during processing (RVO2's
    /// `getNumObstacleVertices`).
    pub fn obstacle_count(&self) -> usize {
        self.obstacles.len()
    }

    /// Position of obstacle vertex `i`.
    pub fn obstacle_vertex(&self, i: usize) -> Vector {
        self.obstacles[i].point
    }

    /// Index of the vertex following vertex `i` on its polygon (the other end of
    /// the edge leaving `i`).
    pub fn next_obstacle_vertex(&self, i: usize) -> usize {
        self.obstacles[i].next
    }

    fn agent_mut(&mut self, index: usize) -> Result<&mut Agent, OrcaError> {
        let count = self.agents.len();
        self.agents.get_mut(index).ok_or(OrcaError::AgentOutOfRange { index, count })
    }
}

fn check_finite(what: &'static str, v: Vector) -> Result<(), OrcaError> {
    if is_finite(v) { Ok(()) } else { Err(OrcaError::NonFinite { what, x: v.x, y: v.y }) }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::{
        assert_sane, deepest_overlap, distance_to_boundary, point_in_polygon,
    };
    use proptest::prelude::*;

    fn params(radius: Real, max_speed: Real) -> AgentParams {
        AgentParams {
            neighbor_dist: 15.0,
            max_neighbors: 10,
            time_horizon: 10.0,
            time_horizon_obst: 10.0,
            radius,
            max_speed,
        }
    }

    fn v(x: Real, y: Real) -> Vector {
        Vector::new(x, y)
    }

    /// Steers every agent towards its goal as RVO2's examples do (unit preferred
    /// speed, slowing within one unit) and steps until all are within
    /// `tolerance` or `max_steps` have passed; checks sanity and overlap every
    /// step. Returns (steps taken, deepest overlap seen).
    fn drive(
        sim: &mut Simulator,
        goals: &[Vector],
        tolerance: Real,
        max_steps: usize,
    ) -> (usize, Real) {
        let mut worst: Real = 0.0;
        for step in 1..=max_steps {
            for (i, &g) in goals.iter().enumerate() {
                let mut d = g - sim.position(i);
                if d.norm_squared() > 1.0 {
                    d = d.normalize();
                }
                sim.set_pref_velocity(i, d).unwrap();
            }
            sim.step();
            assert_sane(sim, &format!("step {step}"));
            worst = worst.max(deepest_overlap(sim));
            if goals.iter().enumerate().all(|(i, &g)| (sim.position(i) - g).norm() <= tolerance) {
                return (step, worst);
            }
        }
        (max_steps, worst)
    }

    #[test]
    fn head_on_pairs_pass_without_overlap() {
        // (lateral offset, radius of a, radius of b, speed limit, time step)
        let cases = [
            (0.0, 1.5, 1.5, 2.0, 0.25),
            (0.0, 0.5, 2.0, 1.0, 0.1),
            (0.3, 1.0, 1.0, 2.0, 0.25),
            (-1.0, 1.0, 1.5, 3.0, 0.5),
            (1e-12, 1.0, 1.0, 1.0, 0.05),
        ];
        for (k, &(offset, ra, rb, max_speed, dt)) in cases.iter().enumerate() {
            let mut sim = Simulator::new(dt, params(ra, max_speed)).unwrap();
            sim.add_agent(v(-10.0, 0.0)).unwrap();
            sim.add_agent_with(v(10.0, offset), params(rb, max_speed), Vector::zeros()).unwrap();
            let goals = [v(10.0, 0.0), v(-10.0, offset)];
            let (steps, overlap) = drive(&mut sim, &goals, 0.1, 2000);
            assert!(steps < 2000, "case {k}: goals not reached");
            assert_eq!(overlap, 0.0, "case {k}: discs overlapped");
        }
    }

    #[test]
    fn agents_driven_at_walls_never_enter_them() {
        let square = vec![v(-2.0, -2.0), v(2.0, -2.0), v(2.0, 2.0), v(-2.0, 2.0)];
        // Concave U opening upwards (counter-clockwise), the notch is 2 wide.
        let cup = vec![
            v(-3.0, -3.0),
            v(3.0, -3.0),
            v(3.0, 3.0),
            v(1.0, 3.0),
            v(1.0, -1.0),
            v(-1.0, -1.0),
            v(-1.0, 3.0),
            v(-3.0, 3.0),
        ];
        // (polygon, start, target behind the polygon, agent radius)
        let cases: Vec<(Vec<Vector>, Vector, Vector, Real)> = vec![
            (square.clone(), v(-10.0, 0.0), v(10.0, 0.0), 0.5),
            (square.clone(), v(-10.0, -10.0), v(10.0, 10.0), 0.5),
            (square.clone(), v(0.0, 9.0), v(0.0, -9.0), 1.0),
            (square.clone(), v(-8.0, 2.0), v(8.0, 2.0), 0.3),
            (cup.clone(), v(0.0, 10.0), v(0.0, -10.0), 0.4),
            (cup.clone(), v(0.0, 10.0), v(0.0, -10.0), 1.2),
            (cup, v(-10.0, 0.0), v(10.0, 0.0), 0.5),
        ];
        for (k, (polygon, start, target, radius)) in cases.into_iter().enumerate() {
            let mut sim = Simulator::new(0.1, params(radius, 2.0)).unwrap();
            sim.add_agent(start).unwrap();
            sim.add_obstacle(&polygon).unwrap();
            sim.process_obstacles();
            for step in 0..600 {
                // Always push straight at the target, through the obstacle.
                sim.set_pref_velocity(0, (target - sim.position(0)).normalize() * 2.0).unwrap();
                sim.step();
                assert_sane(&sim, &format!("case {k}"));
                let p = sim.position(0);
                assert!(
                    !point_in_polygon(p, &polygon),
                    "case {k}, step {step}: centre {p:?} inside"
                );
                let gap = distance_to_boundary(p, &polygon);
                assert!(
                    gap >= 0.7 * radius,
                    "case {k}, step {step}: {gap} from the wall, radius {radius}"
                );
            }
        }
    }

    #[test]
    fn segments_block_from_both_sides() {
        let wall = [v(0.0, -5.0), v(0.0, 5.0)];
        for &(sx, tx) in &[(-6.0, 6.0), (6.0, -6.0)] {
            let mut sim = Simulator::new(0.25, params(0.5, 1.0)).unwrap();
            sim.add_agent(v(sx, 0.0)).unwrap();
            sim.add_obstacle(&wall).unwrap();
            sim.process_obstacles();
            for _ in 0..200 {
                sim.set_pref_velocity(0, v((tx - sx).signum(), 0.0)).unwrap();
                sim.step();
                let p = sim.position(0);
                assert_eq!(p.x.signum(), sx.signum(), "crossed the wall: {p:?}");
                assert!(distance_to_boundary(p, &wall) >= 0.35, "{p:?}");
            }
        }
    }

    #[test]
    fn boxed_in_agents_get_finite_bounded_velocities() {
        // (neighbours, ring radius, agent radius, neighbour speed towards the centre, with a box around)
        let cases = [
            (10usize, 2.0, 1.5, 2.0, false),
            (16, 1.0, 1.5, 2.0, false),
            (30, 3.5, 1.0, 1.0, true),
            (6, 0.0, 1.0, 0.0, false), // everybody on the same spot
            (12, 2.9, 1.5, 2.0, true),
        ];
        for (k, &(n, ring, radius, inward, boxed)) in cases.iter().enumerate() {
            let mut p = params(radius, 2.0);
            p.max_neighbors = n;
            let mut sim = Simulator::new(0.25, p).unwrap();
            let centre = sim.add_agent(v(0.0, 0.0)).unwrap();
            sim.set_pref_velocity(centre, v(2.0, 0.0)).unwrap();
            for j in 0..n {
                let a = j as Real * std::f64::consts::TAU / n as Real;
                let dir = v(libm::cos(a), libm::sin(a));
                let id = sim.add_agent_with(ring * dir, p, -inward * dir).unwrap();
                sim.set_pref_velocity(id, -2.0 * dir).unwrap();
            }
            if boxed {
                let h = ring + radius + 0.5;
                sim.add_obstacle(&[v(-h, -h), v(h, -h), v(h, h), v(-h, h)].map(|c| c * 1.0))
                    .unwrap();
                // Counter-clockwise ring seen from inside is an obstacle to escape from:
                // use the clockwise (hollow) version as four walls instead.
                sim.add_obstacle(&[v(-h - 1.0, -h), v(-h - 1.0, h)]).unwrap();
            }
            sim.process_obstacles();
            for step in 0..20 {
                sim.step();
                assert_sane(&sim, &format!("case {k}, step {step}"));
            }
        }
    }

    #[test]
    fn coincident_agents_separate() {
        // Deviation 4: two agents on the same spot with the same velocity.
        let mut sim = Simulator::new(0.25, params(1.0, 2.0)).unwrap();
        sim.add_agent(v(3.0, 3.0)).unwrap();
        sim.add_agent(v(3.0, 3.0)).unwrap();
        sim.step();
        assert_sane(&sim, "after one step");
        assert!(
            sim.position(0).x < 3.0 && sim.position(1).x > 3.0,
            "{:?} {:?}",
            sim.position(0),
            sim.position(1)
        );
        for _ in 0..20 {
            sim.step();
        }
        assert!(deepest_overlap(&sim) <= 0.0, "still overlapping");
    }

    #[test]
    fn agent_centred_on_a_vertex_is_pushed_out() {
        // Deviation 3: the agent's centre exactly on a convex vertex.
        let square = [v(0.0, 0.0), v(2.0, 0.0), v(2.0, 2.0), v(0.0, 2.0)];
        for &corner in &square {
            let mut sim = Simulator::new(0.1, params(0.5, 1.0)).unwrap();
            sim.add_agent(corner).unwrap();
            sim.add_obstacle(&square).unwrap();
            sim.set_pref_velocity(0, v(1.0, 1.0) - corner).unwrap();
            for _ in 0..30 {
                sim.step();
                assert_sane(&sim, "vertex start");
            }
            assert!(!point_in_polygon(sim.position(0), &square), "corner {corner:?}: ended inside");
        }
    }

    #[test]
    fn obstacles_added_after_processing_take_effect() {
        // Deviation 8, and process_obstacles being optional before the first step.
        for explicit in [false, true] {
            let mut sim = Simulator::new(0.25, params(0.5, 1.0)).unwrap();
            sim.add_agent(v(-5.0, 0.0)).unwrap();
            sim.process_obstacles();
            sim.add_obstacle(&[v(0.0, -5.0), v(0.0, 5.0)]).unwrap();
            if explicit {
                sim.process_obstacles();
            }
            for _ in 0..100 {
                sim.set_pref_velocity(0, v(1.0, 0.0)).unwrap();
                sim.step();
            }
            assert!(sim.position(0).x < -0.3, "explicit={explicit}: {:?}", sim.position(0));
        }
    }

    #[test]
    fn invalid_inputs_are_rejected() {
        let mut sim = Simulator::new(0.25, params(1.0, 1.0)).unwrap();
        sim.add_agent(v(0.0, 0.0)).unwrap();
        let nan = Real::NAN;
        let out_of_range = OrcaError::AgentOutOfRange { index: 1, count: 1 };
        let results: Vec<(Result<(), OrcaError>, Result<(), OrcaError>)> = vec![
            (
                Simulator::new(0.0, params(1.0, 1.0)).map(|_| ()),
                Err(OrcaError::InvalidTimeStep(0.0)),
            ),
            (
                Simulator::new(-0.1, params(1.0, 1.0)).map(|_| ()),
                Err(OrcaError::InvalidTimeStep(-0.1)),
            ),
            (sim.set_pref_velocity(1, v(0.0, 0.0)), Err(out_of_range.clone())),
            (sim.set_position(1, v(0.0, 0.0)), Err(out_of_range.clone())),
            (sim.set_velocity(1, v(0.0, 0.0)), Err(out_of_range.clone())),
            (sim.set_params(1, params(1.0, 1.0)), Err(out_of_range)),
            (
                sim.set_position(0, v(1.0, Real::INFINITY)),
                Err(OrcaError::NonFinite { what: "position", x: 1.0, y: Real::INFINITY }),
            ),
            (
                sim.add_agent(v(0.0, -Real::INFINITY)).map(|_| ()),
                Err(OrcaError::NonFinite { what: "position", x: 0.0, y: -Real::INFINITY }),
            ),
            (
                sim.add_agent_with(v(0.0, 0.0), params(-1.0, 1.0), Vector::zeros()).map(|_| ()),
                Err(OrcaError::InvalidParam {
                    name: "radius",
                    value: -1.0,
                    requirement: "finite and non-negative",
                }),
            ),
            (sim.add_obstacle(&[v(0.0, 0.0)]).map(|_| ()), Err(OrcaError::TooFewVertices(1))),
            (sim.set_pref_velocity(0, v(2.0, 3.0)), Ok(())),
        ];
        for (k, (got, want)) in results.into_iter().enumerate() {
            assert_eq!(got, want, "case {k}");
        }
        // NaN never compares equal, so check that case by shape.
        assert!(matches!(
            sim.set_velocity(0, v(nan, 0.0)),
            Err(OrcaError::NonFinite { what: "velocity", .. })
        ));
        assert_eq!(sim.num_agents(), 1, "rejected agents must not be added");
        assert_eq!(sim.pref_velocity(0), v(2.0, 3.0));
    }

    #[test]
    fn accessors_report_the_state() {
        let mut sim = Simulator::new(0.5, params(1.0, 2.0)).unwrap();
        let a = sim.add_agent_with(v(1.0, 2.0), params(0.7, 3.0), v(1.0, 0.0)).unwrap();
        assert_eq!(
            (sim.position(a), sim.velocity(a), sim.params(a).radius),
            (v(1.0, 2.0), v(1.0, 0.0), 0.7)
        );
        assert_eq!(*sim.defaults(), params(1.0, 2.0));
        sim.set_pref_velocity(a, v(1.0, 0.0)).unwrap();
        sim.step();
        sim.step();
        assert_eq!(sim.global_time(), 1.0);
        assert_eq!(sim.time_step(), 0.5);
        assert_eq!(sim.position(a), v(2.0, 2.0));
        let first = sim.add_obstacle(&[v(5.0, 5.0), v(6.0, 5.0), v(6.0, 6.0)]).unwrap();
        assert_eq!((first, sim.obstacle_count(), sim.next_obstacle_vertex(2)), (0, 3, 0));
        assert_eq!(sim.obstacle_vertex(1), v(6.0, 5.0));
    }

    /// A busy little world: a crowd criss-crossing among assorted obstacles.
    fn busy_world(n: usize) -> (Simulator, Vec<Vector>) {
        let mut sim = Simulator::new(0.2, params(0.8, 1.5)).unwrap();
        let mut goals = Vec::new();
        for k in 0..n {
            let a = k as Real * std::f64::consts::TAU / n as Real;
            let p = 20.0 * v(libm::cos(a), libm::sin(a));
            let mut own = params(0.5 + (k % 3) as Real * 0.3, 1.0 + (k % 4) as Real * 0.4);
            own.max_neighbors = 3 + k % 8;
            sim.add_agent_with(p, own, Vector::zeros()).unwrap();
            goals.push(-p + v((k % 5) as Real, 0.0));
        }
        sim.add_obstacle(&[
            v(-3.0, -3.0),
            v(3.0, -3.0),
            v(3.0, -1.0),
            v(-1.0, -1.0),
            v(-1.0, 3.0),
            v(-3.0, 3.0),
        ])
        .unwrap();
        sim.add_obstacle(&[v(5.0, 5.0), v(9.0, 7.0)]).unwrap();
        sim.add_obstacle(&[v(-8.0, 6.0), v(-6.0, 6.0), v(-7.0, 9.0)]).unwrap();
        sim.process_obstacles();
        (sim, goals)
    }

    fn set_prefs(sim: &mut Simulator, goals: &[Vector]) {
        for (i, &g) in goals.iter().enumerate() {
            let mut d = g - sim.position(i);
            if d.norm_squared() > 1.0 {
                d = d.normalize();
            }
            sim.set_pref_velocity(i, d).unwrap();
        }
    }

    fn bits(sim: &Simulator) -> Vec<[u64; 4]> {
        (0..sim.num_agents())
            .map(|i| {
                let (p, v) = (sim.position(i), sim.velocity(i));
                [p.x.to_bits(), p.y.to_bits(), v.x.to_bits(), v.y.to_bits()]
            })
            .collect()
    }

    #[test]
    fn identical_inputs_give_identical_bits() {
        let (mut a, goals) = busy_world(48);
        let (mut b, _) = busy_world(48);
        for step in 0..150 {
            set_prefs(&mut a, &goals);
            set_prefs(&mut b, &goals);
            a.step();
            b.step();
            assert_eq!(bits(&a), bits(&b), "diverged at step {step}");
        }
        // A clone continues identically too (the scratch buffers carry no state).
        let mut c = a.clone();
        for _ in 0..20 {
            set_prefs(&mut a, &goals);
            set_prefs(&mut c, &goals);
            a.step();
            c.step();
        }
        assert_eq!(bits(&a), bits(&c));
    }

    /// Candidate lists change the work of a step, never its result: a crowd on a lattice
    /// (exactly equal distances everywhere, so RVO2's order of equal distances decides the
    /// neighbours) steps bit-identically with its lists and with every list forgotten
    /// before every step, one agent moved by hand now and then.
    #[test]
    fn candidate_lists_never_change_a_step() {
        let params = AgentParams {
            neighbor_dist: 3.0,
            max_neighbors: 6,
            time_horizon: 2.0,
            time_horizon_obst: 2.0,
            radius: 0.3,
            max_speed: 1.0,
        };
        let mut listed = Simulator::new(0.25, params).unwrap();
        let mut goals = Vec::new();
        for i in 0..150 {
            let p = v((i % 15) as Real, (i / 15) as Real);
            listed.add_agent(p).unwrap();
            goals.push(v(14.0 - p.x, 9.0 - p.y));
        }
        let mut plain = listed.clone();
        for step in 0..80 {
            if step % 25 == 24 {
                for sim in [&mut listed, &mut plain] {
                    let p = sim.position(7) + v(0.0, 2.0);
                    sim.set_position(7, p).unwrap();
                }
            }
            for near in plain.near.iter_mut() {
                near.forget();
            }
            for sim in [&mut listed, &mut plain] {
                set_prefs(sim, &goals);
                sim.step();
            }
            assert_eq!(bits(&listed), bits(&plain), "step {step}");
        }
    }

    fn pool(threads: usize) -> rayon::ThreadPool {
        rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("a thread pool")
    }

    #[test]
    fn pool_steps_equal_sequential_bit_for_bit() {
        for threads in [1usize, 2, 3, 5, 64] {
            let pool = pool(threads);
            let (mut seq, goals) = busy_world(48);
            let (mut par, _) = busy_world(48);
            for step in 0..120 {
                set_prefs(&mut seq, &goals);
                set_prefs(&mut par, &goals);
                if step == 7 {
                    // A teleport and a new agent mid-run.
                    for sim in [&mut seq, &mut par] {
                        sim.set_position(3, v(0.0, 15.0)).unwrap();
                        sim.add_agent(v(-15.0, 15.0)).unwrap();
                    }
                }
                seq.step();
                // Steps on the pool mixed with steps on the calling thread.
                if step % 11 == 5 {
                    par.step()
                } else {
                    par.step_in(&pool)
                }
                assert_eq!(bits(&seq), bits(&par), "threads={threads}: diverged at step {step}");
            }
            assert_eq!(seq.global_time().to_bits(), par.global_time().to_bits());
        }
        // The empty simulator and a lone agent are fine as well.
        let pool = pool(4);
        let mut empty = Simulator::new(0.1, params(1.0, 1.0)).unwrap();
        empty.step_in(&pool);
        assert_eq!(empty.num_agents(), 0);
        let mut lone = Simulator::new(0.1, params(1.0, 1.0)).unwrap();
        lone.add_agent(v(0.0, 0.0)).unwrap();
        lone.set_pref_velocity(0, v(1.0, 0.0)).unwrap();
        lone.step_in(&pool);
        assert_eq!(lone.position(0), v(0.1, 0.0));
    }

    /// `threads_for` tells before a pool exists what `pool_threads` says of one that size
    /// (in tests one agent per thread is enough to share out).
    #[test]
    fn threads_for_a_crowd_are_known_before_the_pool() {
        let (sim, _) = busy_world(3);
        let agents = sim.num_agents();
        for threads in [1usize, 2, 3, 5] {
            assert_eq!(sim.threads_for(threads), sim.pool_threads(&pool(threads)), "{threads}");
            assert_eq!(sim.threads_for(threads), threads.min(agents).max(1), "{threads}");
        }
        assert_eq!(sim.threads_for(0), 1);
        let empty = Simulator::new(0.1, params(1.0, 1.0)).unwrap();
        assert_eq!(empty.threads_for(8), 1);
    }

    #[test]
    fn one_pool_serves_many_simulators_at_once() {
        // Simulators stepped from the pool's own threads (as jobs spread over a pool do) still
        // match their sequential twins.
        let pool = pool(3);
        let results: Vec<bool> = pool.install(|| {
            (0..4usize)
                .into_par_iter()
                .map(|k| {
                    let (mut seq, goals) = busy_world(30 + k);
                    let (mut par, _) = busy_world(30 + k);
                    for _ in 0..40 {
                        set_prefs(&mut seq, &goals);
                        set_prefs(&mut par, &goals);
                        seq.step();
                        par.step_in(&pool);
                    }
                    bits(&seq) == bits(&par)
                })
                .collect()
        });
        assert_eq!(results, vec![true; 4]);
    }

    /// Random small worlds: agents with random parameters, random box obstacles.
    /// (start, goal, parameters) per agent, (corner, size) per box, time step.
    type RandomWorld = (Vec<(Vector, Vector, AgentParams)>, Vec<(Vector, Vector)>, Real);

    fn arb_world() -> impl Strategy<Value = RandomWorld> {
        let agent = (
            (-15.0..15.0f64, -15.0..15.0f64),
            (-15.0..15.0f64, -15.0..15.0f64),
            (0.1..20.0f64, 0usize..12, 0.1..12.0f64, 0.1..12.0f64, 0.0..2.5f64, 0.0..3.0f64),
        )
            .prop_map(|((x, y), (gx, gy), (nd, mn, th, tho, r, ms))| {
                (
                    v(x, y),
                    v(gx, gy),
                    AgentParams {
                        neighbor_dist: nd,
                        max_neighbors: mn,
                        time_horizon: th,
                        time_horizon_obst: tho,
                        radius: r,
                        max_speed: ms,
                    },
                )
            });
        let obstacle = ((-12.0..12.0f64, -12.0..12.0f64), (0.2..6.0f64, 0.2..6.0f64))
            .prop_map(|((x, y), (w, h))| (v(x, y), v(w, h)));
        (
            proptest::collection::vec(agent, 1..14),
            proptest::collection::vec(obstacle, 0..4),
            0.01..1.0f64,
        )
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

        #[test]
        fn random_worlds_stay_finite_and_within_speed_limits((agents, boxes, dt) in arb_world()) {
            let mut sim = Simulator::new(dt, agents[0].2).unwrap();
            let mut goals = Vec::new();
            for &(p, g, params) in &agents {
                sim.add_agent_with(p, params, Vector::zeros()).unwrap();
                goals.push(g);
            }
            for &(c, size) in &boxes {
                let (x0, y0, x1, y1) = (c.x, c.y, c.x + size.x, c.y + size.y);
                sim.add_obstacle(&[v(x0, y0), v(x1, y0), v(x1, y1), v(x0, y1)]).unwrap();
            }
            sim.process_obstacles();
            let pool = pool(2);
            for step in 0..50 {
                set_prefs(&mut sim, &goals);
                if step % 7 == 3 {
                    sim.step_in(&pool);
                } else {
                    sim.step();
                }
                assert_sane(&sim, &format!("step {step}"));
            }
        }

        /// The candidate lists and the reach a neighbour search starts from change what a
        /// step visits, never what it finds: a crowd stepped with its own lists and reaches,
        /// one whose lists are forgotten and whose searches all start from `neighbor_dist`
        /// (RVO2's) before every step, and one given arbitrary reaches (zero, too small,
        /// huge: its lists are made that wide) before every step stay bit-identical, also
        /// when agents are moved by hand.
        #[test]
        fn the_starting_reach_never_changes_a_step(
            (agents, boxes, dt) in arb_world(),
            hints in proptest::collection::vec(
                prop_oneof![Just(0.0f64), 0.0..4.0f64, 0.0..400.0f64, Just(Real::INFINITY)],
                14,
            ),
        ) {
            let mut own = Simulator::new(dt, agents[0].2).unwrap();
            let mut goals = Vec::new();
            for &(p, g, mut params) in &agents {
                // Crowded enough that most searches fill their lists.
                params.max_neighbors = params.max_neighbors.min(4);
                params.neighbor_dist += 10.0;
                own.add_agent_with(0.5 * p, params, Vector::zeros()).unwrap();
                goals.push(g);
            }
            for &(c, size) in &boxes {
                let (x0, y0, x1, y1) = (c.x, c.y, c.x + size.x, c.y + size.y);
                own.add_obstacle(&[v(x0, y0), v(x1, y0), v(x1, y1), v(x0, y1)]).unwrap();
            }
            own.process_obstacles();
            let (mut plain, mut arbitrary) = (own.clone(), own.clone());
            let mut rotation = hints.iter().cycle();
            for step in 0..40 {
                if step % 11 == 10 {
                    let jump = v(3.0, -2.0);
                    for sim in [&mut own, &mut plain, &mut arbitrary] {
                        let p = sim.position(0) + jump;
                        sim.set_position(0, p).unwrap();
                    }
                }
                for near in plain.near.iter_mut() {
                    near.reach_sq = Real::INFINITY;
                    near.forget();
                }
                for near in arbitrary.near.iter_mut() {
                    near.reach_sq = *rotation.next().unwrap();
                }
                for sim in [&mut own, &mut plain, &mut arbitrary] {
                    set_prefs(sim, &goals);
                    sim.step();
                }
                prop_assert_eq!(bits(&own), bits(&plain), "step {}", step);
                prop_assert_eq!(bits(&arbitrary), bits(&plain), "step {}", step);
            }
        }
    }
}
