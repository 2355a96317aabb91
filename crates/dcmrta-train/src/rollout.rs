//! Episodes from the simulator with a sampling policy, recorded for training.
//!
//! The sampling policy draws the task from the network's probabilities with the simulator's
//! seeded policy stream, so an episode is a pure function of the network and its seed. Each
//! decision is recorded with its inputs and the chosen index; its reward is minus the travel
//! delay the navigation layer gives it (the normalised `k` of the chosen task), the paper's
//! coupling of allocation and navigation.

use std::sync::Mutex;

use dcmrta_alloc::{AllocationRequest, Choice, Policy, PolicyError, Task};
use dcmrta_layout::Layout;
use dcmrta_nav::DistanceOracle;
use dcmrta_policy::{Inputs, Network, choice_from_probabilities, encode};
use dcmrta_sim::{SimConfig, SimError, simulate};
use rand::{Rng, RngCore};

/// One recorded decision.
#[derive(Debug, Clone)]
pub struct Step {
    /// What the network saw.
    pub inputs: Inputs,
    /// The index it chose.
    pub action: usize,
    /// The log-probability of that choice under the sampling policy (PPO's old policy).
    pub logp: f32,
}

impl Step {
    /// The reward: minus the chosen task's normalised travel delay.
    pub fn reward(&self) -> f32 {
        -self.inputs.tasks[self.action * dcmrta_policy::features::TASK_FEATURES + 4]
    }
}

/// Samples from the network's probabilities and records every decision.
pub struct Sampler<'a> {
    net: &'a Network,
    steps: Mutex<Vec<Step>>,
}

impl<'a> Sampler<'a> {
    /// A sampler over `net`.
    pub fn new(net: &'a Network) -> Self {
        Self { net, steps: Mutex::new(Vec::new()) }
    }

    /// The decisions recorded so far.
    pub fn into_steps(self) -> Vec<Step> {
        self.steps.into_inner().unwrap_or_else(|e| e.into_inner())
    }
}

impl Policy for Sampler<'_> {
    fn name(&self) -> &str {
        "sampler"
    }

    fn choose(
        &self,
        request: &AllocationRequest<'_>,
        rng: &mut dyn RngCore,
    ) -> Result<Choice, PolicyError> {
        let inputs = encode(request)?;
        let p = self.net.probabilities(&inputs);
        let u: f32 = rng.random();
        let mut acc = 0.0;
        let mut action = None;
        for (i, (&pi, &r)) in p.iter().zip(&inputs.reachable).enumerate() {
            if !r {
                continue;
            }
            acc += pi;
            action = Some(i);
            if u < acc {
                break;
            }
        }
        let action =
            action.ok_or(PolicyError::NoReachableTask { from: request.free()?.position })?;
        let mut choice = choice_from_probabilities(&p, &inputs.reachable)?;
        choice.index = action;
        // A sampled task has p > 0; the floor only keeps a rounding 0 finite.
        let logp = p[action].max(f32::MIN_POSITIVE).ln();
        self.steps.lock().unwrap_or_else(|e| e.into_inner()).push(Step { inputs, action, logp });
        Ok(choice)
    }
}

/// A finished episode.
pub struct Episode {
    /// Every decision, in order.
    pub steps: Vec<Step>,
    /// The run's total travel delay, in seconds.
    pub ttd: f64,
}

/// Runs one episode with the sampling policy.
pub fn episode(
    layout: &Layout,
    nav: &dyn DistanceOracle,
    net: &Network,
    tasks: &[Task],
    config: &SimConfig,
) -> Result<Episode, SimError> {
    let sampler = Sampler::new(net);
    let report = simulate(layout, nav, &sampler, tasks, config, None)?;
    Ok(Episode { steps: sampler.into_steps(), ttd: report.ttd })
}

/// Generalised advantage estimates of an episode (Schulman et al. 2016): with the critic's
/// `values` of its steps, `δ_t = r_t + γ·V_{t+1} − V_t` (`V` after the last step is 0: the
/// episode ends with its last task) and `A_t = δ_t + γλ·A_{t+1}`. Returns `(A_t, A_t + V_t)`,
/// the advantages and the critic's targets.
pub fn gae(steps: &[Step], values: &[f32], gamma: f32, lambda: f32) -> (Vec<f32>, Vec<f32>) {
    let mut adv = vec![0.0; steps.len()];
    let mut next_value = 0.0;
    let mut next_adv = 0.0;
    for i in (0..steps.len()).rev() {
        let delta = steps[i].reward() + gamma * next_value - values[i];
        next_adv = delta + gamma * lambda * next_adv;
        adv[i] = next_adv;
        next_value = values[i];
    }
    let targets = adv.iter().zip(values).map(|(a, v)| a + v).collect();
    (adv, targets)
}

/// Discounted returns `G_t = r_t + γ·G_{t+1}` of an episode's rewards.
pub fn returns(steps: &[Step], gamma: f32) -> Vec<f32> {
    let mut g = 0.0;
    let mut out = vec![0.0; steps.len()];
    for (i, s) in steps.iter().enumerate().rev() {
        g = s.reward() + gamma * g;
        out[i] = g;
    }
    out
}
