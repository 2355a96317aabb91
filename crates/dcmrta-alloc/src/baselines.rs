//! The baseline policies of the DC-MRTA paper (§V-B) and a random reference.

use rand::{Rng, RngCore};

use crate::{AllocationRequest, Choice, Policy, PolicyError, argmax};

/// Picks a task uniformly at random among those whose pickup is reachable.
#[derive(Debug, Clone, Copy, Default)]
pub struct RandomPolicy;

impl Policy for RandomPolicy {
    fn name(&self) -> &str {
        "random"
    }

    fn draws_randomness(&self) -> bool {
        true
    }

    fn choose(
        &self,
        request: &AllocationRequest<'_>,
        rng: &mut dyn RngCore,
    ) -> Result<Choice, PolicyError> {
        let k = checked_distances(request)?;
        let reachable: Vec<usize> = (0..k.len()).filter(|&i| k[i].is_some()).collect();
        let index = reachable[rng.random_range(0..reachable.len())];
        let p = 1.0 / reachable.len() as f64;
        let scores = k.iter().map(|d| if d.is_some() { p } else { f64::NEG_INFINITY }).collect();
        Ok(Choice { index, scores })
    }
}

/// Myopic pickup-distance minimisation: the task whose pickup is nearest to the free robot by
/// the navigation metric in use. Score = −k. Ties go to the oldest task.
#[derive(Debug, Clone, Copy, Default)]
pub struct Mpdm;

impl Policy for Mpdm {
    fn name(&self) -> &str {
        "mpdm"
    }

    fn choose(
        &self,
        request: &AllocationRequest<'_>,
        _rng: &mut dyn RngCore,
    ) -> Result<Choice, PolicyError> {
        let k = checked_distances(request)?;
        let scores: Vec<f64> = k.iter().map(|d| d.map_or(f64::NEG_INFINITY, |d| -d)).collect();
        let index = argmax(&scores).expect("checked_distances guarantees a reachable task");
        Ok(Choice { index, scores })
    }
}

/// Regret-based task selection, as the DC-MRTA paper describes it (§V-B, after Ma et al.):
///
/// for each queued task *i*, `regret(i) = min over every other robot j of d(p_j, o_i) − d(p_free, o_i)`,
/// and the task with the largest regret is chosen (ties: the oldest task). The regret is how
/// much worse off the fleet would be if the free robot left task *i* to the best other robot.
///
/// Exactly which robots count and from where: **all robots except the free one, busy or not**,
/// each from its [`RobotState::position`] — in the event-driven simulator that is the cell where
/// a busy robot will become free. Remaining time is *not* added (the paper speaks of distance
/// only). Robots that cannot reach the pickup are skipped. If no other robot can reach it (or
/// there is no other robot), the first term is 0, so RBTS falls back to MPDM for that task.
/// Tasks the free robot cannot reach score `−∞` and are never chosen.
#[derive(Debug, Clone, Copy, Default)]
pub struct Rbts;

impl Policy for Rbts {
    fn name(&self) -> &str {
        "rbts"
    }

    /// Every robot's distance to every pickup.
    fn cost(&self, robots: usize, tasks: usize) -> u64 {
        (robots as u64).saturating_add(1).saturating_mul(tasks as u64)
    }

    fn choose(
        &self,
        request: &AllocationRequest<'_>,
        _rng: &mut dyn RngCore,
    ) -> Result<Choice, PolicyError> {
        let k = checked_distances(request)?;
        let others: Vec<_> = request
            .robots
            .iter()
            .enumerate()
            .filter(|&(i, _)| i != request.free_robot)
            .map(|(_, r)| r.position)
            .collect();
        let mut d = Vec::with_capacity(others.len());
        let scores: Vec<f64> = request
            .queue
            .iter()
            .zip(&k)
            .map(|(task, k)| {
                let Some(k) = *k else { return f64::NEG_INFINITY };
                request.nav.distances_to(task.origin, &others, &mut d);
                let closest = d.iter().flatten().copied().fold(f64::INFINITY, f64::min);
                let closest = if closest.is_finite() { closest } else { 0.0 };
                closest - k
            })
            .collect();
        let index = argmax(&scores).expect("checked_distances guarantees a reachable task");
        Ok(Choice { index, scores })
    }
}

/// `k` for every queued task, after checking that the queue is non-empty and that at least one
/// pickup is reachable.
fn checked_distances(request: &AllocationRequest<'_>) -> Result<Vec<Option<f64>>, PolicyError> {
    if request.queue.is_empty() {
        return Err(PolicyError::EmptyQueue);
    }
    let k = request.pickup_distances()?;
    if k.iter().all(Option::is_none) {
        return Err(PolicyError::NoReachableTask { from: request.free()?.position });
    }
    Ok(k)
}

#[cfg(test)]
mod tests {
    use dcmrta_layout::Cell;
    use dcmrta_nav::{Direct, DistanceOracle};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    use crate::{AllocationRequest, PolicyError, RobotState, Task, baseline};

    fn robot(id: u32, x: u32, y: u32) -> RobotState {
        RobotState { id, position: Cell::new(x, y), remaining_time: 0.0, destination: None }
    }

    fn task(id: u64, x: u32, y: u32) -> Task {
        Task { id, origin: Cell::new(x, y), destination: Cell::new(0, 0) }
    }

    /// Runs `policy` on the request and checks the chosen index and scores.
    fn check(
        policy: &str,
        robots: &[RobotState],
        queue: &[Task],
        nav: &dyn DistanceOracle,
        index: usize,
        scores: &[f64],
    ) {
        let p = baseline(policy).unwrap();
        let req =
            AllocationRequest { time: 0.0, free_robot: 0, robots, queue, nav, extent: (64, 64) };
        let c = p.choose(&req, &mut ChaCha8Rng::seed_from_u64(1)).unwrap();
        assert_eq!(c.index, index, "{policy}: scores {:?}", c.scores);
        assert_eq!(c.scores.len(), scores.len());
        for (a, b) in c.scores.iter().zip(scores) {
            assert!((a - b).abs() < 1e-9 || a == b, "{policy}: {:?} vs {scores:?}", c.scores);
        }
    }

    /// Hand-computed case, direct metric. Free robot R0 at (0,0); R1 at (10,0); R2 at (0,8).
    /// Tasks: T0 at (3,4) → k=5; T1 at (6,0) → k=6; T2 at (0,7) → k=7.
    /// Closest other robot: T0: R1 √(49+16)=8.062, R2 √(9+16)=5 → 5 → regret 0.
    /// T1: R1 4, R2 10 → 4 → regret −2. T2: R1 √(100+49)=12.2, R2 1 → 1 → regret −6.
    /// MPDM picks T0 (k=5). RBTS picks T0 (regret 0).
    #[test]
    fn only_random_draws_randomness() {
        for name in crate::BASELINE_NAMES {
            let p = crate::baseline(name).unwrap();
            assert_eq!(p.draws_randomness(), *name == "random", "{name}");
        }
    }

    #[test]
    fn hand_computed_direct() {
        let robots = [robot(0, 0, 0), robot(1, 10, 0), robot(2, 0, 8)];
        let queue = [task(0, 3, 4), task(1, 6, 0), task(2, 0, 7)];
        check("mpdm", &robots, &queue, &Direct, 0, &[-5.0, -6.0, -7.0]);
        check("rbts", &robots, &queue, &Direct, 0, &[0.0, -2.0, -6.0]);
    }

    /// RBTS differs from MPDM: free R0 at (0,0), R1 at (2,0). T0 at (3,0): k=3, closest other
    /// 1 → regret −2. T1 at (0,5): k=5, closest other √29=5.385 → regret 0.385. RBTS leaves
    /// T0 to R1 and takes T1; MPDM takes T0.
    #[test]
    fn rbts_leaves_task_to_closer_robot() {
        let robots = [robot(0, 0, 0), robot(1, 2, 0)];
        let queue = [task(0, 3, 0), task(1, 0, 5)];
        check("mpdm", &robots, &queue, &Direct, 0, &[-3.0, -5.0]);
        check("rbts", &robots, &queue, &Direct, 1, &[-2.0, 29f64.sqrt() - 5.0]);
    }

    /// With a single robot RBTS is MPDM (no other robot: the first term is 0).
    #[test]
    fn rbts_single_robot_is_mpdm() {
        let robots = [robot(0, 0, 0)];
        let queue = [task(0, 0, 9), task(1, 4, 0)];
        check("rbts", &robots, &queue, &Direct, 1, &[-9.0, -4.0]);
    }

    #[test]
    fn ties_go_to_oldest_task() {
        let robots = [robot(0, 5, 5)];
        let queue = [task(7, 5, 8), task(3, 8, 5), task(1, 2, 5)];
        check("mpdm", &robots, &queue, &Direct, 0, &[-3.0, -3.0, -3.0]);
    }

    #[test]
    fn errors_are_typed() {
        let robots = [robot(0, 0, 0)];
        for name in crate::BASELINE_NAMES {
            let p = baseline(name).unwrap();
            let mut rng = ChaCha8Rng::seed_from_u64(0);
            let empty = AllocationRequest {
                time: 0.0,
                free_robot: 0,
                robots: &robots,
                queue: &[],
                nav: &Direct,
                extent: (64, 64),
            };
            assert_eq!(p.choose(&empty, &mut rng), Err(PolicyError::EmptyQueue));
            let q = [task(0, 1, 1)];
            let bad = AllocationRequest {
                time: 0.0,
                free_robot: 3,
                robots: &robots,
                queue: &q,
                nav: &Direct,
                extent: (64, 64),
            };
            assert_eq!(
                p.choose(&bad, &mut rng),
                Err(PolicyError::FreeRobotOutOfRange { index: 3, robots: 1 })
            );
        }
    }

    #[test]
    fn random_is_seeded_and_uniform_over_reachable() {
        let robots = [robot(0, 0, 0)];
        let queue: Vec<Task> = (0..4).map(|i| task(i, i as u32, 1)).collect();
        let p = baseline("random").unwrap();
        let req = AllocationRequest {
            time: 0.0,
            free_robot: 0,
            robots: &robots,
            queue: &queue,
            nav: &Direct,
            extent: (64, 64),
        };
        let draw = |seed| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            (0..400).map(|_| p.choose(&req, &mut rng).unwrap().index).collect::<Vec<_>>()
        };
        let a = draw(9);
        assert_eq!(a, draw(9));
        for i in 0..4 {
            let n = a.iter().filter(|&&x| x == i).count();
            assert!((60..140).contains(&n), "task {i} drawn {n} times of 400");
        }
    }
}
