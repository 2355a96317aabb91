//! `lookahead`: a min-cost assignment over the robots that are free now or soon.

use rand::RngCore;

use crate::assignment::Assignment;
use crate::{AllocationRequest, Choice, Policy, PolicyError, argmax};

/// Cost of a pairing the metric cannot connect: far above any real arrival time, small enough
/// that sums over a queue cannot overflow.
const UNREACHABLE: i64 = 1 << 40;

/// A stronger non-learned baseline than the myopic ones: instead of looking at the free robot
/// alone, it matches the queued tasks to the free robot **and the robots that become free
/// next**, minimising the sum of the times at which the pickups are reached, and gives the free
/// robot its task from that matching.
///
/// - Candidates: the free robot and the `N − 1` other robots with the least remaining time
///   (N = queue length; ties by index), optionally only those free within `horizon` seconds.
/// - A robot's predicted free position is its current destination if it has one, else its
///   position; its predicted free time is its remaining time.
/// - Cost of robot *r* taking task *t*: `remaining_time(r) + d(free position of r, origin(t))`
///   (when the pickup would be reached), in milliseconds, solved exactly by the Hungarian method
///   (Kuhn–Munkres). Every candidate takes exactly one task, so the remaining times add the
///   same to every matching: the optimum is also the matching of least total travel, which is
///   what TTD counts; the times make the scores read as arrival times.
/// - Score of task *t*: minus the optimal total cost when the free robot is fixed to *t*; the
///   largest score wins (ties: the oldest task), which is the optimal matching's choice.
/// - The others are matched once over all tasks ([`Assignment`]); with the free robot on a
///   task they leave unused their optimum stands, and for each task they use one augmenting
///   path re-optimises them without it: exact optima, as one solve per task would give.
#[derive(Debug, Clone, Copy, Default)]
pub struct Lookahead {
    /// Only robots free within this many seconds are matched besides the free one; `None`
    /// for no limit.
    pub horizon: Option<f64>,
    /// At most this many other robots are matched (fewer if fewer exist); `None` for `N − 1`.
    /// A cap keeps the cost bounded for long queues (N solves of `others × (N − 1)`).
    pub others: Option<usize>,
}

impl Lookahead {
    /// The other robots matched for a request of `robots` robots and `tasks` tasks (an upper
    /// bound: the horizon may leave fewer).
    pub fn matched_others(&self, robots: usize, tasks: usize) -> usize {
        let others = robots.saturating_sub(1).min(tasks.saturating_sub(1));
        self.others.map_or(others, |cap| cap.min(others))
    }
}

impl Policy for Lookahead {
    fn name(&self) -> &str {
        "lookahead"
    }

    /// One Hungarian solve of the `r` matched others over the `n` tasks (`r` augmentations of
    /// `r·n` steps), at most `r` re-optimisations without one task (one augmentation each),
    /// and the cost matrix.
    fn cost(&self, robots: usize, tasks: usize) -> u64 {
        let r = self.matched_others(robots, tasks) as u64;
        let n = tasks as u64;
        let solves = r.saturating_mul(r.saturating_add(1)).saturating_mul(n).saturating_mul(2);
        solves.saturating_add((r + 1).saturating_mul(n)).saturating_add(robots as u64)
    }

    fn choose(
        &self,
        request: &AllocationRequest<'_>,
        rng: &mut dyn RngCore,
    ) -> Result<Choice, PolicyError> {
        self.choose_until(request, rng, &|| false)
    }

    /// Checks `stop` before each row of the matching and each re-optimisation.
    fn choose_until(
        &self,
        request: &AllocationRequest<'_>,
        _rng: &mut dyn RngCore,
        stop: &dyn Fn() -> bool,
    ) -> Result<Choice, PolicyError> {
        if request.queue.is_empty() {
            return Err(PolicyError::EmptyQueue);
        }
        let free = request.free()?;
        let n = request.queue.len();
        let mut others: Vec<usize> = (0..request.robots.len())
            .filter(|&i| i != request.free_robot)
            .filter(|&i| self.horizon.is_none_or(|h| request.robots[i].remaining_time <= h))
            .collect();
        // The `keep` soonest (ties by index, a total order): selected in linear time, then
        // sorted.
        let soonest = |&a: &usize, &b: &usize| {
            request.robots[a]
                .remaining_time
                .total_cmp(&request.robots[b].remaining_time)
                .then(a.cmp(&b))
        };
        let keep = self.others.map_or(n - 1, |cap| cap.min(n - 1));
        if keep < others.len() {
            if keep > 0 {
                others.select_nth_unstable_by(keep - 1, soonest);
            }
            others.truncate(keep);
        }
        others.sort_unstable_by(soonest);

        let ms = |seconds: f64| (seconds * 1000.0).round() as i64;
        // The cost matrix, one column (task) at a time: one distance-field lookup per task.
        // Row 0 is the free robot, rows 1..=r the others; row-major in `costs`.
        let rows: Vec<usize> = std::iter::once(request.free_robot).chain(others).collect();
        let froms: Vec<_> = rows
            .iter()
            .map(|&i| request.robots[i].destination.unwrap_or(request.robots[i].position))
            .collect();
        let mut costs = vec![0i64; rows.len() * n];
        let mut d = Vec::with_capacity(rows.len());
        for (t, task) in request.queue.iter().enumerate() {
            request.nav.distances_to(task.origin, &froms, &mut d);
            for (r, (&robot, dist)) in rows.iter().zip(&d).enumerate() {
                let wait = request.robots[robot].remaining_time.max(0.0);
                costs[r * n + t] = dist.map_or(UNREACHABLE, |dist| ms(wait + dist));
            }
        }
        let (free_row, other_rows) = costs.split_at(n);
        if free_row.iter().all(|&c| c >= UNREACHABLE) {
            return Err(PolicyError::NoReachableTask { from: free.position });
        }
        // The others' best matching over every task, then, for each task the free robot could
        // take, the best they can do without it.
        let rest =
            Assignment::solve(other_rows, rows.len() - 1, n, stop).ok_or(PolicyError::Stopped)?;
        let scores: Vec<f64> = (0..n)
            .map(|t| {
                if free_row[t] >= UNREACHABLE {
                    return Ok(f64::NEG_INFINITY);
                }
                if stop() {
                    return Err(PolicyError::Stopped);
                }
                Ok(-((free_row[t] + rest.total_without(t)) as f64) / 1000.0)
            })
            .collect::<Result<_, _>>()?;
        let index = argmax(&scores).expect("the free robot reaches at least one task");
        Ok(Choice { index, scores })
    }
}

#[cfg(test)]
mod tests {
    use dcmrta_layout::Cell;
    use dcmrta_nav::Direct;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    use super::*;
    use crate::{RobotState, Task};

    fn robot(id: u32, x: u32, remaining: f64, dest: Option<u32>) -> RobotState {
        RobotState {
            id,
            position: Cell::new(x, 0),
            remaining_time: remaining,
            destination: dest.map(|d| Cell::new(d, 0)),
        }
    }

    fn task(id: u64, x: u32) -> Task {
        Task { id, origin: Cell::new(x, 0), destination: Cell::new(0, 0) }
    }

    fn choose(policy: Lookahead, robots: &[RobotState], queue: &[Task]) -> Choice {
        let req = AllocationRequest {
            time: 0.0,
            free_robot: 0,
            robots,
            queue,
            nav: &Direct,
            extent: (64, 64),
        };
        policy.choose(&req, &mut ChaCha8Rng::seed_from_u64(0)).unwrap()
    }

    /// Hand-computed on a line. Free R0 at x=0. R1 busy, free in 1 s at its drop x=9.
    /// Tasks at x=2 (T0) and x=8 (T1). MPDM would send R0 to T0 (2 s) and leave T1 to R1
    /// (1 + 1 = 2 s): total 4. The alternative R0→T1 (8) + R1→T0 (1 + 7) = 16. Lookahead picks
    /// T0 with score −4; T1 scores −16.
    #[test]
    fn matches_with_the_robot_about_to_be_free() {
        let robots = [robot(0, 0, 0.0, None), robot(1, 5, 1.0, Some(9))];
        let c = choose(Lookahead::default(), &robots, &[task(0, 2), task(1, 8)]);
        assert_eq!((c.index, c.scores.clone()), (0, vec![-4.0, -16.0]));
    }

    /// Lookahead differs from MPDM. Free R0 at x=2; R1 becomes free in 0.5 s at x=3, right on
    /// T0. MPDM sends R0 to T0 (1 s) and leaves T1 at x=0 to R1 (0.5 + 3): total 4.5. Sending
    /// R0 to T1 (2) and R1 to T0 (0.5) totals 2.5, so lookahead takes T1.
    #[test]
    fn leaves_a_task_to_a_better_placed_robot() {
        let robots = [robot(0, 2, 0.0, None), robot(1, 9, 0.5, Some(3))];
        let c = choose(Lookahead::default(), &robots, &[task(0, 3), task(1, 0)]);
        assert_eq!(c.index, 1, "{:?}", c.scores);
        assert_eq!(c.scores, vec![-4.5, -2.5]);
    }

    /// The horizon drops robots that are free too late; with none left it is MPDM.
    #[test]
    fn horizon_limits_the_candidates() {
        let robots = [robot(0, 2, 0.0, None), robot(1, 9, 0.5, Some(3))];
        let c = choose(
            Lookahead { horizon: Some(0.1), others: None },
            &robots,
            &[task(0, 3), task(1, 0)],
        );
        assert_eq!((c.index, c.scores), (0, vec![-1.0, -2.0]));
    }

    /// A stop asked for ends the matchings with `Stopped`.
    #[test]
    fn stops_when_asked() {
        let robots = [robot(0, 0, 0.0, None), robot(1, 5, 1.0, Some(9))];
        let queue = [task(0, 2), task(1, 8)];
        let req = AllocationRequest {
            time: 0.0,
            free_robot: 0,
            robots: &robots,
            queue: &queue,
            nav: &Direct,
            extent: (64, 64),
        };
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let stopped = Lookahead::default().choose_until(&req, &mut rng, &|| true);
        assert_eq!(stopped, Err(PolicyError::Stopped));
    }

    /// The cost grows with the matching: cubic without a cap, linear in the queue with one.
    #[test]
    fn cost_follows_the_matching_size() {
        let free = Lookahead::default();
        assert_eq!(free.matched_others(1000, 1000), 999);
        assert!(free.cost(1000, 1000) > 1_990_000_000);
        let capped = Lookahead { horizon: None, others: Some(9) };
        assert_eq!(capped.matched_others(1000, 1000), 9);
        assert_eq!(capped.cost(1000, 1000), 2 * 9 * 10 * 1000 + 10 * 1000 + 1000);
        assert_eq!(free.matched_others(1, 5), 0);
        assert_eq!(free.cost(1, 1), 1 + 1);
    }

    /// More robots than tasks: only the soonest N − 1 others are matched.
    #[test]
    fn many_robots_few_tasks() {
        let mut robots = vec![robot(0, 0, 0.0, None)];
        robots.extend((1..50).map(|i| robot(i, 10, f64::from(i), Some(10))));
        let c = choose(Lookahead::default(), &robots, &[task(0, 1), task(1, 9)]);
        // R1 (free in 1 s at x=10) takes T1 (1 + 1); R0 takes T0 (1): total 3.
        assert_eq!((c.index, c.scores[0]), (0, -3.0));
    }
}
