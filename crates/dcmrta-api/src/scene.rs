//! The bookkeeping of a `GET /v1/ws/scene` session's scene ([`crate::UpdateBody`]), shared by
//! the service, which keeps the scene, and by clients, which predict it to send only what
//! differs: one set of rules, so the two cannot disagree.
//!
//! A scene keeps when each robot will be free (`time_s + remaining_time` when it was told,
//! `time_s + k + l` when a decision gave it a task); a request's remaining time is
//! `max(0, free_at - time_s)`. That is the arithmetic of the simulator's plan, so a client that
//! follows the same plan predicts every remaining time bit for bit.

use std::collections::{HashMap, HashSet};

use crate::allocate::{Point, RobotBody, TaskBody};

/// A scene's fleet and queue at its clock.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneState {
    time_s: f64,
    robots: Vec<SceneRobot>,
    queue: Vec<TaskBody>,
}

/// A robot of a scene: as a request describes it, with the time it will be free.
#[derive(Debug, Clone, Copy, PartialEq)]
struct SceneRobot {
    id: u64,
    position: Point,
    destination: Option<Point>,
    /// Scene time, seconds.
    free_at: f64,
}

impl SceneRobot {
    fn told(r: &RobotBody, time_s: f64) -> SceneRobot {
        SceneRobot {
            id: r.id,
            position: r.position,
            destination: r.destination,
            free_at: time_s + r.remaining_time,
        }
    }

    fn at(&self, time_s: f64) -> RobotBody {
        RobotBody {
            id: self.id,
            position: self.position,
            remaining_time: (self.free_at - time_s).max(0.0),
            destination: self.destination,
        }
    }
}

/// Why an update does not apply to a scene.
#[derive(Debug, Clone, PartialEq)]
pub enum SceneError {
    /// `time_s` is earlier than the scene's clock.
    ClockBack {
        /// The update's clock.
        time_s: f64,
        /// The scene's.
        scene_s: f64,
    },
    /// A removed robot is not in the scene.
    UnknownRobot(u64),
    /// A removed task is not in the queue.
    UnknownTask(u64),
    /// A robot id appears twice in the update's `robots` or `removed_robots`.
    DuplicateRobot(u64),
    /// A task id appears twice in the update's `queue` or `removed_tasks`.
    DuplicateTask(u64),
}

/// A delta's lists, borrowed (from a [`SceneDelta`] or an [`crate::UpdateBody`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DeltaRef<'a> {
    /// Robots added or replaced.
    pub robots: &'a [RobotBody],
    /// Tasks added or replaced.
    pub queue: &'a [TaskBody],
    /// Robots gone.
    pub removed_robots: &'a [u64],
    /// Tasks gone.
    pub removed_tasks: &'a [u64],
}

/// What a client sends to bring a scene to a request: the robots and tasks that differ, and
/// the ids that left.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SceneDelta {
    /// Robots added or replaced.
    pub robots: Vec<RobotBody>,
    /// Tasks added or replaced.
    pub queue: Vec<TaskBody>,
    /// Robots gone.
    pub removed_robots: Vec<u64>,
    /// Tasks gone.
    pub removed_tasks: Vec<u64>,
}

impl SceneDelta {
    /// The lists, borrowed.
    pub fn as_ref(&self) -> DeltaRef<'_> {
        DeltaRef {
            robots: &self.robots,
            queue: &self.queue,
            removed_robots: &self.removed_robots,
            removed_tasks: &self.removed_tasks,
        }
    }
}

impl SceneState {
    /// The scene of a whole fleet and queue at `time_s`.
    pub fn open(time_s: f64, robots: &[RobotBody], queue: &[TaskBody]) -> SceneState {
        SceneState {
            time_s,
            robots: robots.iter().map(|r| SceneRobot::told(r, time_s)).collect(),
            queue: queue.to_vec(),
        }
    }

    /// The scene's clock, seconds.
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// The robots as a request at the scene's clock describes them, in order.
    pub fn robots(&self) -> Vec<RobotBody> {
        self.robots.iter().map(|r| r.at(self.time_s)).collect()
    }

    /// The queue, oldest first.
    pub fn queue(&self) -> &[TaskBody] {
        &self.queue
    }

    /// This scene moved to `time_s` with `delta` applied: removals first, then robots and
    /// tasks replaced in place or appended in order (O(scene + delta)).
    pub fn apply(&self, time_s: f64, delta: DeltaRef<'_>) -> Result<SceneState, SceneError> {
        if time_s < self.time_s {
            return Err(SceneError::ClockBack { time_s, scene_s: self.time_s });
        }
        let mut next = self.clone();
        next.time_s = time_s;
        remove(&mut next.robots, delta.removed_robots, |r| r.id).map_err(|e| match e {
            Missing::Absent(id) => SceneError::UnknownRobot(id),
            Missing::Repeated(id) => SceneError::DuplicateRobot(id),
        })?;
        remove(&mut next.queue, delta.removed_tasks, |t| t.id).map_err(|e| match e {
            Missing::Absent(id) => SceneError::UnknownTask(id),
            Missing::Repeated(id) => SceneError::DuplicateTask(id),
        })?;
        let told: Vec<SceneRobot> =
            delta.robots.iter().map(|r| SceneRobot::told(r, time_s)).collect();
        upsert(&mut next.robots, &told, |r| r.id).map_err(SceneError::DuplicateRobot)?;
        upsert(&mut next.queue, delta.queue, |t| t.id).map_err(SceneError::DuplicateTask)?;
        Ok(next)
    }

    /// Records a decision: the robot at `index` took task `task_id` and is busy at `drop` for
    /// `busy` seconds (the decision's `k + l`); the task leaves the queue.
    pub fn decided(&mut self, index: usize, task_id: u64, drop: Point, busy: f64) {
        if let Some(r) = self.robots.get_mut(index) {
            r.position = drop;
            r.destination = Some(drop);
            r.free_at = self.time_s + busy;
        }
        self.queue.retain(|t| t.id != task_id);
    }

    /// The delta that brings this scene to exactly `robots` and `queue` at `time_s` (the same
    /// ids in the same order, every number bit for bit), with the scene it gives; `None` when
    /// no delta can (the clock went back, or the order differs from what additions at the end
    /// give).
    pub fn delta(
        &self,
        time_s: f64,
        robots: &[RobotBody],
        queue: &[TaskBody],
    ) -> Option<(SceneDelta, SceneState)> {
        let ids: HashSet<u64> = robots.iter().map(|r| r.id).collect();
        let tasks: HashSet<u64> = queue.iter().map(|t| t.id).collect();
        let mine: HashMap<u64, RobotBody> =
            self.robots.iter().map(|r| (r.id, r.at(time_s))).collect();
        let queued: HashMap<u64, &TaskBody> = self.queue.iter().map(|t| (t.id, t)).collect();
        let delta = SceneDelta {
            robots: robots
                .iter()
                .filter(|r| mine.get(&r.id).is_none_or(|m| !same_robot(m, r)))
                .cloned()
                .collect(),
            queue: queue
                .iter()
                .filter(|t| queued.get(&t.id).is_none_or(|q| *q != *t))
                .cloned()
                .collect(),
            removed_robots: self
                .robots
                .iter()
                .map(|r| r.id)
                .filter(|id| !ids.contains(id))
                .collect(),
            removed_tasks: self
                .queue
                .iter()
                .map(|t| t.id)
                .filter(|id| !tasks.contains(id))
                .collect(),
        };
        let next = self.apply(time_s, delta.as_ref()).ok()?;
        let exact = next.queue == queue
            && next.robots.len() == robots.len()
            && next.robots().iter().zip(robots).all(|(a, b)| same_robot(a, b));
        exact.then_some((delta, next))
    }
}

/// Equal, remaining times bit for bit.
fn same_robot(a: &RobotBody, b: &RobotBody) -> bool {
    a.id == b.id
        && a.position == b.position
        && a.destination == b.destination
        && a.remaining_time.to_bits() == b.remaining_time.to_bits()
}

/// Why a removal failed.
enum Missing {
    Absent(u64),
    Repeated(u64),
}

/// Removes the items with the ids in `gone` (O(items + gone)).
fn remove<T>(items: &mut Vec<T>, gone: &[u64], id: impl Fn(&T) -> u64) -> Result<(), Missing> {
    if gone.is_empty() {
        return Ok(());
    }
    let present: HashSet<u64> = items.iter().map(&id).collect();
    let mut seen = HashSet::with_capacity(gone.len());
    for &g in gone {
        if !seen.insert(g) {
            return Err(Missing::Repeated(g));
        }
        if !present.contains(&g) {
            return Err(Missing::Absent(g));
        }
    }
    items.retain(|item| !seen.contains(&id(item)));
    Ok(())
}

/// Replaces the items with the ids of `new` and appends the others, in order (O(items + new),
/// or a scan per item for a few); a repeated id in `new` is the error.
fn upsert<T: Clone>(items: &mut Vec<T>, new: &[T], id: impl Fn(&T) -> u64) -> Result<(), u64> {
    if new.is_empty() {
        return Ok(());
    }
    let mut seen = HashSet::with_capacity(new.len());
    if let Some(repeated) = new.iter().map(&id).find(|i| !seen.insert(*i)) {
        return Err(repeated);
    }
    // The usual update names a robot or two: a scan is cheaper than an index.
    if new.len() <= 4 {
        for n in new {
            match items.iter().position(|item| id(item) == id(n)) {
                Some(k) => items[k] = n.clone(),
                None => items.push(n.clone()),
            }
        }
        return Ok(());
    }
    let mut index: HashMap<u64, usize> =
        items.iter().enumerate().map(|(k, item)| (id(item), k)).collect();
    for n in new {
        match index.get(&id(n)) {
            Some(&k) => items[k] = n.clone(),
            None => {
                index.insert(id(n), items.len());
                items.push(n.clone());
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(x: u32, y: u32) -> Point {
        Point { x, y }
    }

    fn robot(id: u64, x: u32, remaining_time: f64) -> RobotBody {
        RobotBody { id, position: at(x, 0), remaining_time, destination: None }
    }

    fn task(id: u64) -> TaskBody {
        TaskBody { id, origin: at(id as u32, 1), destination: at(id as u32, 2) }
    }

    #[test]
    fn upsert_replaces_by_id_and_appends_in_order() {
        let mut items = vec![(1, 'a'), (2, 'b')];
        upsert(&mut items, &[(2, 'B'), (5, 'e'), (3, 'c')], |i| i.0).unwrap();
        assert_eq!(items, [(1, 'a'), (2, 'B'), (5, 'e'), (3, 'c')]);
        // Through the index (more than a few at once): the same rule.
        let new: Vec<(u64, char)> = vec![(3, 'C'), (6, 'f'), (1, 'A'), (7, 'g'), (8, 'h')];
        upsert(&mut items, &new, |i| i.0).unwrap();
        assert_eq!(items, [(1, 'A'), (2, 'B'), (5, 'e'), (3, 'C'), (6, 'f'), (7, 'g'), (8, 'h')]);
        assert_eq!(upsert(&mut items, &[(7, 'x'), (7, 'y')], |i| i.0), Err(7));
        assert_eq!(items.len(), 7, "nothing applied");
    }

    #[test]
    fn the_clock_runs_the_plan_and_updates_apply_in_order() {
        let scene = SceneState::open(10.0, &[robot(1, 0, 0.0), robot(2, 5, 4.5)], &[task(7)]);
        let delta = SceneDelta {
            robots: vec![robot(3, 9, 1.0), robot(1, 2, 0.0)],
            queue: vec![task(8)],
            removed_robots: vec![2],
            removed_tasks: vec![],
        };
        let next = scene.apply(12.0, delta.as_ref()).unwrap();
        assert_eq!(next.robots(), [robot(1, 2, 0.0), robot(3, 9, 1.0)]);
        assert_eq!(next.queue(), [task(7), task(8)]);
        // Robot 2 at 12 s, had it stayed: 4.5 - 2 s left; at 20 s none.
        assert_eq!(scene.apply(12.0, DeltaRef::default()).unwrap().robots()[1], robot(2, 5, 2.5));
        assert_eq!(scene.apply(20.0, DeltaRef::default()).unwrap().robots()[1], robot(2, 5, 0.0));
        let back = scene.apply(9.0, DeltaRef::default());
        assert_eq!(back, Err(SceneError::ClockBack { time_s: 9.0, scene_s: 10.0 }));
        let unknown = SceneDelta { removed_tasks: vec![9], ..SceneDelta::default() };
        assert_eq!(scene.apply(11.0, unknown.as_ref()), Err(SceneError::UnknownTask(9)));
        let twice = SceneDelta { removed_robots: vec![2, 2], ..SceneDelta::default() };
        assert_eq!(scene.apply(11.0, twice.as_ref()), Err(SceneError::DuplicateRobot(2)));
        let twice = SceneDelta { queue: vec![task(8), task(8)], ..SceneDelta::default() };
        assert_eq!(scene.apply(11.0, twice.as_ref()), Err(SceneError::DuplicateTask(8)));
    }

    #[test]
    fn a_decision_makes_its_robot_busy_at_the_drop_and_takes_its_task() {
        let mut scene = SceneState::open(10.0, &[robot(1, 0, 0.0)], &[task(7), task(8)]);
        scene.decided(0, 7, at(7, 2), 3.25);
        assert_eq!(scene.queue(), [task(8)]);
        let busy =
            RobotBody { position: at(7, 2), destination: Some(at(7, 2)), ..robot(1, 0, 3.25) };
        assert_eq!(scene.robots(), [busy]);
    }

    /// What a simulator's plan gives (free at `assigned + busy`, told `max(0, end - now)`) is
    /// predicted bit for bit, so a delta carries only what the plan does not say.
    #[test]
    fn a_delta_sends_only_what_the_plan_does_not_predict() {
        let busy = [3.1, 0.7, 12.9];
        let mut scene = SceneState::open(
            0.0,
            &[robot(1, 0, 0.0), robot(2, 1, 0.0), robot(3, 2, 0.0)],
            &[task(7), task(8), task(9)],
        );
        let mut ends = [0.0f64; 3];
        for (k, (&b, t)) in busy.iter().zip([7, 8, 9]).enumerate() {
            scene.decided(k, t, at(t as u32, 2), b);
            ends[k] = 0.0 + b;
        }
        let now = 0.3 + 0.4;
        let told: Vec<RobotBody> = (0..3)
            .map(|k| {
                let drop = at([7, 8, 9][k], 2);
                RobotBody {
                    id: k as u64 + 1,
                    position: drop,
                    remaining_time: (ends[k] - now).max(0.0),
                    destination: Some(drop).filter(|_| k != 1),
                }
            })
            .collect();
        let queue = [task(10)];
        let (delta, next) =
            scene.delta(now, &told, &queue).expect("a delta reproduces the request");
        // Robot 2 is the free one (no destination); the rest is predicted.
        assert_eq!(delta.robots, [told[1].clone()]);
        assert_eq!(delta.queue, [task(10)]);
        assert!(delta.removed_robots.is_empty() && delta.removed_tasks.is_empty());
        assert_eq!(next, scene.apply(now, delta.as_ref()).unwrap());
        assert_eq!((next.robots(), next.queue()), (told.clone(), &queue[..]));
        // An order that additions at the end cannot give: no delta.
        let swapped = [told[1].clone(), told[0].clone(), told[2].clone()];
        assert_eq!(scene.delta(now, &swapped, &queue), None);
        assert_eq!(scene.delta(-1.0, &told, &queue), None);
    }
}
