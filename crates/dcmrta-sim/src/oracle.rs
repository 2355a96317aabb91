//! A clairvoyant reference: how much a perfect look at the future would win.
//!
//! `oracle-rollout:H` decides for the free robot by trying every queued task in turn: for each,
//! it runs a copy of the simulation on from that choice for `H` decisions in all (the choice and
//! `H − 1` more), the copy's later decisions made by MPDM, and adds up their travel delays. It
//! takes the task whose rollout has the smallest total (ties: the oldest task). The copies carry
//! on with the *true* future — the tasks the stream will bring and the delays the run's noise
//! model will draw — which no deployed policy knows. That makes it a reference for what is left
//! to win, not a policy: it runs only inside the event-driven simulator ([`simulate_oracle`]),
//! never in the service, and it does not implement [`dcmrta_alloc::Policy`].
//!
//! Its cost is `N · H` MPDM decisions per decision for a queue of `N`; [`MAX_HORIZON`] bounds
//! `H`. This module names and parses it; the rollouts run in [`crate::sim`], on copies of the
//! event loop's state.
//!
//! [`simulate_oracle`]: crate::sim::simulate_oracle

use std::fmt;
use std::str::FromStr;

use thiserror::Error;

/// The name of the reference, before `:H`.
pub const NAME: &str = "oracle-rollout";

/// The horizon of a bare `oracle-rollout`.
pub const DEFAULT_HORIZON: usize = 30;

/// The longest horizon accepted: far beyond where a decision's effect fades, and it keeps a
/// decision's cost at most `N · 1000` MPDM decisions.
pub const MAX_HORIZON: usize = 1000;

/// The clairvoyant reference `oracle-rollout:H` (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OracleRollout {
    horizon: usize,
}

/// Why a reference name was not understood.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum OracleError {
    /// Not `oracle-rollout` or `oracle-rollout:H`.
    #[error("{0:?} is not the clairvoyant reference: expected {NAME} or {NAME}:H (e.g. {NAME}:30)")]
    NotOracle(String),
    /// `H` is not a whole number from 1 to [`MAX_HORIZON`].
    #[error("{0:?}: the horizon H of {NAME}:H must be a whole number from 1 to {MAX_HORIZON}")]
    BadHorizon(String),
}

impl OracleRollout {
    /// The reference with horizon `horizon`, from 1 to [`MAX_HORIZON`] decisions.
    pub fn new(horizon: usize) -> Option<Self> {
        (1..=MAX_HORIZON).contains(&horizon).then_some(OracleRollout { horizon })
    }

    /// Decisions each rollout covers, its first choice included.
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// Whether `name` asks for the reference (`oracle-rollout` or `oracle-rollout:…`), so that
    /// a caller can parse it as one rather than as a policy.
    pub fn is_named(name: &str) -> bool {
        name.strip_prefix(NAME).is_some_and(|rest| rest.is_empty() || rest.starts_with(':'))
    }
}

impl Default for OracleRollout {
    fn default() -> Self {
        OracleRollout { horizon: DEFAULT_HORIZON }
    }
}

impl FromStr for OracleRollout {
    type Err = OracleError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s == NAME {
            return Ok(OracleRollout::default());
        }
        let horizon = s
            .strip_prefix(NAME)
            .and_then(|rest| rest.strip_prefix(':'))
            .ok_or_else(|| OracleError::NotOracle(s.into()))?;
        horizon
            .parse()
            .ok()
            .and_then(OracleRollout::new)
            .ok_or_else(|| OracleError::BadHorizon(s.into()))
    }
}

impl fmt::Display for OracleRollout {
    /// `oracle-rollout:H`, which parses back to the same reference.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{NAME}:{}", self.horizon)
    }
}

#[cfg(test)]
mod tests {
    use dcmrta_alloc::{Lookahead, Mpdm, Policy, Rbts, Task};
    use dcmrta_layout::{Cell, CellKind, Layout};
    use dcmrta_nav::Direct;

    use super::*;
    use crate::sim::{simulate, simulate_oracle, simulate_with_rollouts};
    use crate::tasks::{TaskMode, generate_tasks};
    use crate::{DecisionRecord, NoiseModel, SimConfig};

    fn open(w: u32, h: u32) -> Layout {
        Layout::new("open", w, h, vec![CellKind::Free; (w * h) as usize]).unwrap()
    }

    #[test]
    fn names_parse_and_print() {
        assert_eq!("oracle-rollout".parse(), Ok(OracleRollout { horizon: 30 }));
        assert_eq!("oracle-rollout:5".parse(), Ok(OracleRollout { horizon: 5 }));
        assert_eq!(OracleRollout { horizon: 7 }.to_string(), "oracle-rollout:7");
        for bad in
            ["oracle-rollout:0", "oracle-rollout:1001", "oracle-rollout:x", "oracle-rollout:"]
        {
            let e = bad.parse::<OracleRollout>().unwrap_err();
            assert_eq!(e, OracleError::BadHorizon(bad.into()), "{bad}");
            assert!(e.to_string().contains("from 1 to 1000"), "{e}");
        }
        assert_eq!(
            "oracle-rolloutx".parse::<OracleRollout>(),
            Err(OracleError::NotOracle("oracle-rolloutx".into()))
        );
        assert!(
            OracleRollout::is_named("oracle-rollout")
                && OracleRollout::is_named("oracle-rollout:x")
        );
        assert!(!OracleRollout::is_named("mpdm") && !OracleRollout::is_named("oracle-rolloutx"));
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
        let oracle = OracleRollout::new(2).unwrap();
        let run = |tasks: &[Task]| {
            let mut chosen = Vec::new();
            let mut obs = |d: &DecisionRecord| chosen.push((d.chosen, d.ttd));
            let r =
                simulate_oracle(&layout, &Direct, &oracle, tasks, &config, Some(&mut obs)).unwrap();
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
        let oracle = OracleRollout::new(8).unwrap();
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
            simulate_oracle(&layout, &Direct, &oracle, &tasks, &config, Some(&mut obs)).unwrap();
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
                let one = OracleRollout::new(1).unwrap();
                simulate_oracle(&layout, &Direct, &one, &tasks, &config, Some(&mut obs))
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
            let oracle = OracleRollout::new(10).unwrap();
            let o = simulate_oracle(&layout, &Direct, &oracle, &tasks, &config, None).unwrap();
            assert_eq!(
                o,
                simulate_oracle(&layout, &Direct, &oracle, &tasks, &config, None).unwrap()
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
