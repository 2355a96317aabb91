//! Rollout references: how much looking ahead would win, with and without the future.
//!
//! A rollout reference decides for the free robot by trying every queued task in turn: for
//! each, it runs a copy of the simulation on from that choice for `H` decisions in all (the
//! choice and `H − 1` more), the copy's later decisions made by MPDM, and adds up their travel
//! delays. It takes the task whose rollout has the smallest total (ties: the oldest task).
//!
//! - **`oracle-rollout:H`** is clairvoyant: its copies carry on with the *true* future — the
//!   tasks the stream will bring and the delays the run's noise model will draw — which no
//!   deployed policy knows. It tells what is left to win, not what can be won.
//! - **`sampled-rollout:H[:S]`** knows only what a warehouse knows when it decides: the plan
//!   (each busy robot free at its planned time, or now if that has passed and it is still
//!   busy) and the orders seen so far. Each of its `S` sampled futures (16 by default) brings
//!   tasks drawn at random from those that have entered the queue so far, every task taking
//!   exactly its planned time; every queued task is rolled out on each future, and it takes the
//!   task with the least mean total. The draws come from the run's own rollout stream, so a
//!   seed gives the same run. Its decisions never change when only the future tasks or delays
//!   do (tests check both).
//!
//! Neither is a policy: they run only inside the event-driven simulator
//! ([`simulate_rollout`]), on copies of the event loop, never in the service, and they do not
//! implement [`dcmrta_alloc::Policy`]. A decision costs `N · H` MPDM decisions for a queue of
//! `N` (times `S` for the sampled one); [`MAX_HORIZON`] and [`MAX_SAMPLES`] bound them. This
//! module names and parses them; the rollouts run in [`crate::sim`].
//!
//! [`simulate_rollout`]: crate::sim::simulate_rollout

use std::fmt;
use std::str::FromStr;

use thiserror::Error;

/// The name of the clairvoyant reference, before `:H`.
pub const NAME: &str = "oracle-rollout";

/// The name of the reference that samples its futures, before `:H`.
pub const SAMPLED_NAME: &str = "sampled-rollout";

/// The horizon of a bare `oracle-rollout` or `sampled-rollout`.
pub const DEFAULT_HORIZON: usize = 30;

/// The futures `sampled-rollout` draws per queued task unless told `:S`.
pub const DEFAULT_SAMPLES: usize = 16;

/// The longest horizon accepted: far beyond where a decision's effect fades, and it keeps a
/// decision's cost at most `N · 1000` MPDM decisions (times the samples).
pub const MAX_HORIZON: usize = 1000;

/// The most futures `sampled-rollout` draws per queued task.
pub const MAX_SAMPLES: usize = 256;

/// What a rollout's copies carry on with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Future {
    /// The run's own future tasks and delays (clairvoyant).
    True,
    /// `samples` futures per task, each of tasks drawn from those seen so far, taking their
    /// planned times.
    Sampled {
        /// Futures per queued task.
        samples: usize,
    },
}

/// A rollout reference (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rollout {
    horizon: usize,
    future: Future,
}

/// Why a reference name was not understood.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum RolloutError {
    /// Not `oracle-rollout[:H]` or `sampled-rollout[:H[:S]]`.
    #[error(
        "{0:?} is not a rollout reference: expected {NAME}[:H] or {SAMPLED_NAME}[:H[:S]] (e.g. {NAME}:30)"
    )]
    NotRollout(String),
    /// `H` is not a whole number from 1 to [`MAX_HORIZON`].
    #[error("{0:?}: the horizon H must be a whole number from 1 to {MAX_HORIZON}")]
    BadHorizon(String),
    /// `S` is not a whole number from 1 to [`MAX_SAMPLES`].
    #[error(
        "{0:?}: the samples S of {SAMPLED_NAME}:H:S must be a whole number from 1 to {MAX_SAMPLES}"
    )]
    BadSamples(String),
}

impl Rollout {
    /// The clairvoyant reference with horizon `horizon`, from 1 to [`MAX_HORIZON`] decisions.
    pub fn new(horizon: usize) -> Option<Self> {
        (1..=MAX_HORIZON).contains(&horizon).then_some(Rollout { horizon, future: Future::True })
    }

    /// The reference that samples `samples` futures (1 to [`MAX_SAMPLES`]) of `horizon`
    /// decisions.
    pub fn sampled(horizon: usize, samples: usize) -> Option<Self> {
        let future = Future::Sampled { samples };
        Rollout::new(horizon)
            .filter(|_| (1..=MAX_SAMPLES).contains(&samples))
            .map(|r| Rollout { future, ..r })
    }

    /// Decisions each rollout covers, its first choice included.
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// What its copies carry on with.
    pub fn future(&self) -> Future {
        self.future
    }

    /// Whether it sees the true future.
    pub fn is_clairvoyant(&self) -> bool {
        self.future == Future::True
    }

    /// Whether `name` asks for a rollout reference (`oracle-rollout`, `sampled-rollout`, or
    /// either followed by `:…`), so that a caller can parse it as one rather than as a policy.
    pub fn is_named(name: &str) -> bool {
        [NAME, SAMPLED_NAME].iter().any(|n| {
            name.strip_prefix(n).is_some_and(|rest| rest.is_empty() || rest.starts_with(':'))
        })
    }
}

impl Default for Rollout {
    fn default() -> Self {
        Rollout { horizon: DEFAULT_HORIZON, future: Future::True }
    }
}

impl FromStr for Rollout {
    type Err = RolloutError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (sampled, rest) = if let Some(rest) = s.strip_prefix(SAMPLED_NAME) {
            (true, rest)
        } else if let Some(rest) = s.strip_prefix(NAME) {
            (false, rest)
        } else {
            return Err(RolloutError::NotRollout(s.into()));
        };
        let fields: Vec<&str> = match rest {
            "" => Vec::new(),
            _ => rest
                .strip_prefix(':')
                .ok_or_else(|| RolloutError::NotRollout(s.into()))?
                .split(':')
                .collect(),
        };
        let number = |text: &str, max: usize| text.parse().ok().filter(|n| (1..=max).contains(n));
        let horizon = match fields.first() {
            None => DEFAULT_HORIZON,
            Some(h) => number(h, MAX_HORIZON).ok_or_else(|| RolloutError::BadHorizon(s.into()))?,
        };
        let samples = match (fields.get(1), sampled) {
            (None, _) => DEFAULT_SAMPLES,
            (Some(n), true) if fields.len() == 2 => {
                number(n, MAX_SAMPLES).ok_or_else(|| RolloutError::BadSamples(s.into()))?
            }
            (Some(_), true) => return Err(RolloutError::BadSamples(s.into())),
            (Some(_), false) => return Err(RolloutError::BadHorizon(s.into())),
        };
        let future = if sampled { Future::Sampled { samples } } else { Future::True };
        Ok(Rollout { horizon, future })
    }
}

impl fmt::Display for Rollout {
    /// `oracle-rollout:H` or `sampled-rollout:H:S`, which parse back to the same reference.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.future {
            Future::True => write!(f, "{NAME}:{}", self.horizon),
            Future::Sampled { samples } => write!(f, "{SAMPLED_NAME}:{}:{samples}", self.horizon),
        }
    }
}

#[cfg(test)]
mod tests {
    use dcmrta_alloc::{Lookahead, Mpdm, Policy, Rbts, Task};
    use dcmrta_layout::{Cell, CellKind, Layout};
    use dcmrta_nav::Direct;

    use super::*;
    use crate::sim::{simulate, simulate_rollout, simulate_with_rollouts};
    use crate::tasks::{TaskMode, generate_tasks};
    use crate::{DecisionRecord, NoiseModel, SimConfig};

    fn open(w: u32, h: u32) -> Layout {
        Layout::new("open", w, h, vec![CellKind::Free; (w * h) as usize]).unwrap()
    }

    #[test]
    fn names_parse_and_print() {
        assert_eq!("oracle-rollout".parse(), Ok(Rollout::new(30).unwrap()));
        assert_eq!("oracle-rollout:5".parse(), Ok(Rollout::new(5).unwrap()));
        assert_eq!(Rollout::new(7).unwrap().to_string(), "oracle-rollout:7");
        for bad in
            ["oracle-rollout:0", "oracle-rollout:1001", "oracle-rollout:x", "oracle-rollout:"]
        {
            let e = bad.parse::<Rollout>().unwrap_err();
            assert_eq!(e, RolloutError::BadHorizon(bad.into()), "{bad}");
            assert!(e.to_string().contains("from 1 to 1000"), "{e}");
        }
        assert_eq!(
            "oracle-rolloutx".parse::<Rollout>(),
            Err(RolloutError::NotRollout("oracle-rolloutx".into()))
        );
        assert!(Rollout::is_named("oracle-rollout") && Rollout::is_named("oracle-rollout:x"));
        assert!(!Rollout::is_named("mpdm") && !Rollout::is_named("oracle-rolloutx"));
    }

    #[test]
    fn sampled_names_parse_and_print() {
        let sampled = |h, s| Rollout::sampled(h, s).unwrap();
        assert_eq!("sampled-rollout".parse(), Ok(sampled(30, 16)));
        assert_eq!("sampled-rollout:8".parse(), Ok(sampled(8, 16)));
        assert_eq!("sampled-rollout:8:4".parse(), Ok(sampled(8, 4)));
        assert_eq!(sampled(8, 4).to_string(), "sampled-rollout:8:4");
        assert_eq!(sampled(8, 4).future(), Future::Sampled { samples: 4 });
        assert!(!sampled(8, 4).is_clairvoyant() && Rollout::default().is_clairvoyant());
        assert!(Rollout::is_named("sampled-rollout") && Rollout::is_named("sampled-rollout:x"));
        assert!(!Rollout::is_named("sampled-rolloutx"));
        for bad in [
            "sampled-rollout:0",
            "sampled-rollout:1001:2",
            "sampled-rollout:",
            "sampled-rollout:x:2",
        ] {
            let e = bad.parse::<Rollout>().unwrap_err();
            assert_eq!(e, RolloutError::BadHorizon(bad.into()), "{bad}");
        }
        for bad in [
            "sampled-rollout:5:0",
            "sampled-rollout:5:257",
            "sampled-rollout:5:",
            "sampled-rollout:5:2:1",
        ] {
            let e = bad.parse::<Rollout>().unwrap_err();
            assert_eq!(e, RolloutError::BadSamples(bad.into()), "{bad}");
            assert!(e.to_string().contains("from 1 to 256"), "{e}");
        }
        assert_eq!(
            "oracle-rollout:5:2".parse::<Rollout>(),
            Err(RolloutError::BadHorizon("oracle-rollout:5:2".into()))
        );
        assert_eq!(Rollout::sampled(5, 0), None);
        assert_eq!(Rollout::sampled(0, 5), None);
    }

    /// `sampled-rollout` never reads the tasks to come: two streams that agree on their first
    /// `queue + j` tasks and differ after give the same first `j + 1` decisions (decision `j` is
    /// the last one made before a differing task enters the queue), under noise too. The
    /// clairvoyant reference, which rolls the true stream on, decides differently there.
    #[test]
    fn future_tasks_do_not_reach_the_sampled_rollout() {
        let layout = open(40, 30);
        let queue = 5;
        let mut oracle_differs = 0;
        for (seed, j) in [(21u64, 3usize), (22, 20), (23, 60)] {
            let a = generate_tasks(&layout, TaskMode::Gaussian, 120, seed).unwrap();
            let other = generate_tasks(&layout, TaskMode::Gaussian, 120, seed + 500).unwrap();
            let b: Vec<Task> = a[..queue + j].iter().chain(&other[queue + j..]).copied().collect();
            let noise = NoiseModel::Exponential { factor: 0.3 };
            let config = SimConfig { robots: 8, queue, seed, noise, starts: None };
            let rollouts =
                [(Rollout::sampled(8, 3).unwrap(), false), (Rollout::new(8).unwrap(), true)];
            for (rollout, clairvoyant) in rollouts {
                let run = |tasks: &[Task]| {
                    let mut seen = Vec::new();
                    let mut obs =
                        |d: &DecisionRecord| seen.push((d.time.to_bits(), d.robot, d.chosen));
                    simulate_rollout(&layout, &Direct, &rollout, tasks, &config, Some(&mut obs))
                        .unwrap();
                    seen.truncate(j + 1);
                    seen
                };
                let (ra, rb) = (run(&a), run(&b));
                assert_eq!(ra.len(), j + 1);
                if clairvoyant {
                    oracle_differs += usize::from(ra != rb);
                } else {
                    assert_eq!(ra, rb, "seed {seed}, j {j}");
                }
            }
        }
        assert!(oracle_differs >= 1, "the clairvoyant reference must be caught reading the stream");
    }

    /// One robot at (0, 0) on a corridor, a 2-task queue and two tasks, horizon 2. T0 picks up
    /// at x = 3 and drops at 4; T1 picks up at 2 and drops at 9. MPDM takes the nearer T1 (k 2)
    /// and walks back from 9 to 3 (k 6): TTD 8. The oracle tries both orders: T0 then T1 costs
    /// 3 + 2 = 5, T1 then T0 2 + 6 = 8, so it takes T0. With T1's drop moved to x = 1, T1 first
    /// costs 2 + 2 = 4 against 3 + 2 = 5, and the oracle follows MPDM.
    #[test]
    fn hand_computed_corridor() {
        let layout = open(10, 1);
        let t =
            |id, o: u32, d: u32| Task { id, origin: Cell::new(o, 0), destination: Cell::new(d, 0) };
        let config = SimConfig {
            robots: 1,
            queue: 2,
            starts: Some(vec![Cell::new(0, 0)]),
            ..SimConfig::default()
        };
        let oracle = Rollout::new(2).unwrap();
        let run = |tasks: &[Task]| {
            let mut chosen = Vec::new();
            let mut obs = |d: &DecisionRecord| chosen.push((d.chosen, d.ttd));
            let r = simulate_rollout(&layout, &Direct, &oracle, tasks, &config, Some(&mut obs))
                .unwrap();
            (chosen, r.ttd)
        };
        let far = [t(0, 3, 4), t(1, 2, 9)];
        assert_eq!(run(&far), (vec![(0, 3.0), (1, 2.0)], 5.0));
        let mpdm = simulate(&layout, &Direct, &Mpdm, &far, &config, None).unwrap();
        assert_eq!(mpdm.ttd, 8.0);
        let near = [t(0, 3, 4), t(1, 2, 1)];
        assert_eq!(run(&near), (vec![(1, 2.0), (0, 2.0)], 4.0));
        // The same rollouts as labels, MPDM deciding: T0 first 5, T1 first 8; MPDM takes T1,
        // and then T0's rollout is its own 6. The run is MPDM's, decision for decision.
        let mut labels = Vec::new();
        let mut expert = |totals: &[Option<f64>]| labels.push(totals.to_vec());
        let told =
            simulate_with_rollouts(&layout, &Direct, &Mpdm, &oracle, &far, &config, &mut expert)
                .unwrap();
        assert_eq!(labels, vec![vec![Some(5.0), Some(8.0)], vec![Some(6.0)]]);
        assert_eq!(told, mpdm);
    }

    /// Labels change nothing: on random runs with noise, a run told the rollouts is the run
    /// without them, for a policy that draws randomness too; and the smallest label of each
    /// decision is the task the reference takes from the same state (its first decision).
    #[test]
    fn rollout_labels_leave_the_run_alone() {
        let layout = open(40, 30);
        let oracle = Rollout::new(8).unwrap();
        for seed in 0..4u64 {
            let tasks = generate_tasks(&layout, TaskMode::Gaussian, 120, 300 + seed).unwrap();
            let noise = NoiseModel::Exponential { factor: 0.3 };
            let config = SimConfig { robots: 6, queue: 5, seed: 300 + seed, noise, starts: None };
            let random = dcmrta_alloc::baseline("random").unwrap();
            let mut labels = Vec::new();
            let mut expert = |totals: &[Option<f64>]| labels.push(totals.to_vec());
            let told = simulate_with_rollouts(
                &layout,
                &Direct,
                random.as_ref(),
                &oracle,
                &tasks,
                &config,
                &mut expert,
            )
            .unwrap();
            let plain = simulate(&layout, &Direct, random.as_ref(), &tasks, &config, None).unwrap();
            assert_eq!(told, plain);
            assert_eq!(labels.len(), 120);
            let mut first = None;
            let mut obs = |d: &DecisionRecord| {
                first.get_or_insert_with(|| d.queue.iter().position(|q| q.id == d.chosen).unwrap());
            };
            simulate_rollout(&layout, &Direct, &oracle, &tasks, &config, Some(&mut obs)).unwrap();
            let totals: Vec<f64> = labels[0].iter().map(|t| t.unwrap()).collect();
            let best = totals.iter().copied().fold(f64::INFINITY, f64::min);
            assert_eq!(first, totals.iter().position(|&t| t == best), "{totals:?}");
        }
    }

    /// A rollout of one decision is the nearest pickup, so `oracle-rollout:1` decides as MPDM
    /// does, decision for decision.
    #[test]
    fn a_horizon_of_one_is_mpdm() {
        let layout = open(40, 30);
        let tasks = generate_tasks(&layout, TaskMode::Gaussian, 150, 9).unwrap();
        let noise = NoiseModel::Exponential { factor: 0.3 };
        let config = SimConfig { robots: 12, queue: 8, seed: 9, noise, starts: None };
        let chosen = |oracle: bool| {
            let mut seen = Vec::new();
            let mut obs = |d: &DecisionRecord| seen.push((d.robot, d.chosen));
            let r = if oracle {
                let one = Rollout::new(1).unwrap();
                simulate_rollout(&layout, &Direct, &one, &tasks, &config, Some(&mut obs))
            } else {
                simulate(&layout, &Direct, &Mpdm, &tasks, &config, Some(&mut obs))
            };
            (r.unwrap().ttd, seen)
        };
        assert_eq!(chosen(true), chosen(false));
    }

    /// On random runs with and without noise: the same seed gives the same report, which names
    /// the reference, and summed over the seeds its TTD is below MPDM's, RBTS's and
    /// lookahead's.
    #[test]
    fn it_beats_the_baselines_it_looks_ahead_with() {
        let layout = open(40, 30);
        let mut sums = [0.0f64; 4];
        for seed in 0..6u64 {
            let tasks = generate_tasks(&layout, TaskMode::Gaussian, 200, 100 + seed).unwrap();
            let noise =
                [NoiseModel::None, NoiseModel::Exponential { factor: 0.3 }][seed as usize % 2];
            let config = SimConfig { robots: 8, queue: 6, seed: 100 + seed, noise, starts: None };
            let oracle = Rollout::new(10).unwrap();
            let o = simulate_rollout(&layout, &Direct, &oracle, &tasks, &config, None).unwrap();
            assert_eq!(
                o,
                simulate_rollout(&layout, &Direct, &oracle, &tasks, &config, None).unwrap()
            );
            assert_eq!(o.policy, "oracle-rollout:10");
            assert_eq!(o.decisions, 200);
            let policies: [&dyn Policy; 3] = [&Mpdm, &Rbts, &Lookahead::default()];
            sums[0] += o.ttd;
            for (sum, p) in sums[1..].iter_mut().zip(policies) {
                *sum += simulate(&layout, &Direct, p, &tasks, &config, None).unwrap().ttd;
            }
        }
        let [oracle, mpdm, rbts, lookahead] = sums;
        assert!(oracle < mpdm && oracle < rbts && oracle < lookahead, "{sums:?}");
    }
}
