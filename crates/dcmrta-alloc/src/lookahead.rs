//! `lookahead`: a min-cost assignment over the robots that are free now or soon.

use pathfinding::kuhn_munkres::kuhn_munkres_min;
use pathfinding::matrix::Matrix;
use rand::RngCore;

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

    /// One Kuhn–Munkres solve per task, each `O(r² c)` for `r` matched others and
    /// `c = tasks − 1` columns, plus the cost rows.
    fn cost(&self, robots: usize, tasks: usize) -> u64 {
        let r = self.matched_others(robots, tasks) as u64;
        let n = tasks as u64;
        let solves = n.saturating_mul(r.saturating_mul(r)).saturating_mul(n.saturating_sub(1));
        solves.saturating_add((r + 1).saturating_mul(n)).saturating_add(robots as u64)
    }

    fn choose(
        &self,
        request: &AllocationRequest<'_>,
        rng: &mut dyn RngCore,
    ) -> Result<Choice, PolicyError> {
        self.choose_until(request, rng, &|| false)
    }

    /// Checks `stop` before each of its matchings.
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
        others.sort_by(|&a, &b| {
            request.robots[a]
                .remaining_time
                .total_cmp(&request.robots[b].remaining_time)
                .then(a.cmp(&b))
        });
        others.truncate(self.others.map_or(n - 1, |cap| cap.min(n - 1)));

        let ms = |seconds: f64| (seconds * 1000.0).round() as i64;
        let row = |robot: usize| -> Vec<i64> {
            let r = &request.robots[robot];
            let from = r.destination.unwrap_or(r.position);
            request
                .queue
                .iter()
                .map(|t| {
                    request
                        .nav
                        .distance(from, t.origin)
                        .map_or(UNREACHABLE, |d| ms(r.remaining_time.max(0.0) + d))
                })
                .collect()
        };
        let free_row = row(request.free_robot);
        if free_row.iter().all(|&c| c >= UNREACHABLE) {
            return Err(PolicyError::NoReachableTask { from: free.position });
        }
        let other_rows: Vec<Vec<i64>> = others.iter().map(|&i| row(i)).collect();

        // For each task the free robot could take, the best the others can do with the rest.
        let scores: Vec<f64> = (0..n)
            .map(|t| {
                if free_row[t] >= UNREACHABLE {
                    return Ok(f64::NEG_INFINITY);
                }
                if stop() {
                    return Err(PolicyError::Stopped);
                }
                let rest = if other_rows.is_empty() {
                    0
                } else {
                    let columns: Vec<usize> = (0..n).filter(|&c| c != t).collect();
                    let weights = Matrix::from_rows(
                        other_rows
                            .iter()
                            .map(|r| columns.iter().map(|&c| r[c]).collect::<Vec<_>>()),
                    )
                    .expect("rows have equal length");
                    kuhn_munkres_min(&weights).0
                };
                Ok(-((free_row[t] + rest) as f64) / 1000.0)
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

    /// The cost grows with the matching: quartic without a cap, quadratic in the queue with
    /// one.
    #[test]
    fn cost_follows_the_matching_size() {
        let free = Lookahead::default();
        assert_eq!(free.matched_others(1000, 1000), 999);
        assert!(free.cost(1000, 1000) > 990_000_000_000);
        let capped = Lookahead { horizon: None, others: Some(9) };
        assert_eq!(capped.matched_others(1000, 1000), 9);
        assert_eq!(capped.cost(1000, 1000), 1000 * 81 * 999 + 10 * 1000 + 1000);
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
