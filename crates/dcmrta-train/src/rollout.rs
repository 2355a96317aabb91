//! Episodes from the simulator with a sampling policy, recorded for training.
//!
//! The sampling policy draws the task from the network's probabilities with the simulator's
//! seeded policy stream, so an episode is a pure function of the network and its seed. Each
//! decision is recorded with its inputs and the chosen index; its reward is minus the travel
//! delay the navigation layer gives it (the normalised `k` of the chosen task), the paper's
//! coupling of allocation and navigation. For `distill` ([`expert_episode`]) the network
//! chooses greedily instead, and each decision is labelled with the clairvoyant reference's
//! rollouts.

use std::sync::Mutex;

use dcmrta_alloc::{AllocationRequest, Choice, Policy, PolicyError, Task};
use dcmrta_layout::Layout;
use dcmrta_nav::DistanceOracle;
use dcmrta_policy::{Inputs, Network, choice_from_probabilities, encode};
use dcmrta_sim::{Rollout, SimConfig, SimError, simulate, simulate_with_rollouts};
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
    /// `distill`: the distribution over the queue the policy is trained towards (from the
    /// clairvoyant reference's rollouts, [`expert_targets`]); empty otherwise.
    pub expert: Vec<f32>,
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
    greedy: bool,
}

impl<'a> Sampler<'a> {
    /// A sampler over `net`.
    pub fn new(net: &'a Network) -> Self {
        Self { net, steps: Mutex::new(Vec::new()), greedy: false }
    }

    /// A recorder of `net`'s greedy choices (the most probable task; no draw).
    pub fn greedy(net: &'a Network) -> Self {
        Self { net, steps: Mutex::new(Vec::new()), greedy: true }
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
        let choice = if self.greedy {
            choice_from_probabilities(&p, &inputs.reachable)?
        } else {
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
            choice
        };
        let action = choice.index;
        // A chosen task has p > 0; the floor only keeps a rounding 0 finite.
        let logp = p[action].max(f32::MIN_POSITIVE).ln();
        let step = Step { inputs, action, logp, expert: Vec::new() };
        self.steps.lock().unwrap_or_else(|e| e.into_inner()).push(step);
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

/// Runs one episode with the network's greedy choices and labels every decision with the
/// rollout reference `oracle`'s view of it ([`expert_targets`] of its rollout totals at
/// `temperature`): the states are the ones the policy visits itself (DAgger), the labels what
/// a rollout says of each queued task — with the true future (`oracle-rollout`) or with
/// sampled ones (`sampled-rollout`). The policy's inputs are what it always sees; only the
/// labels may come from the future.
pub fn expert_episode(
    layout: &Layout,
    nav: &dyn DistanceOracle,
    net: &Network,
    tasks: &[Task],
    config: &SimConfig,
    oracle: &Rollout,
    temperature: f32,
) -> Result<Episode, SimError> {
    let sampler = Sampler::greedy(net);
    let mut labels = Vec::with_capacity(tasks.len());
    let mut expert = |totals: &[Option<f64>]| labels.push(expert_targets(totals, temperature));
    let report = simulate_with_rollouts(layout, nav, &sampler, oracle, tasks, config, &mut expert)?;
    let mut steps = sampler.into_steps();
    if steps.len() != labels.len() {
        return Err(SimError::Config(format!(
            "{} decisions but {} rollout labels",
            steps.len(),
            labels.len()
        )));
    }
    for (step, label) in steps.iter_mut().zip(labels) {
        step.expert = label;
    }
    Ok(Episode { steps, ttd: report.ttd })
}

/// The distribution a decision is trained towards from the rollout totals of its queued tasks
/// (seconds of travel delay; `None`: unreachable, probability 0): `exp(−(T_i − T_min) / τ)`,
/// normalised, with `τ = temperature` seconds; at `τ = 0` all the weight is on the first
/// smallest total, the reference's own choice.
pub fn expert_targets(totals: &[Option<f64>], temperature: f32) -> Vec<f32> {
    let min = totals.iter().flatten().copied().fold(f64::INFINITY, f64::min);
    let mut out = vec![0.0f32; totals.len()];
    if !min.is_finite() {
        return out;
    }
    if temperature <= 0.0 {
        if let Some(i) = totals.iter().position(|t| *t == Some(min)) {
            out[i] = 1.0;
        }
        return out;
    }
    let tau = f64::from(temperature);
    let mut sum = 0.0;
    for (o, t) in out.iter_mut().zip(totals) {
        if let Some(t) = t {
            let w = (-(t - min) / tau).exp();
            *o = w as f32;
            sum += w;
        }
    }
    for o in &mut out {
        *o = (f64::from(*o) / sum) as f32;
    }
    out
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

#[cfg(test)]
mod tests {
    use super::expert_targets;

    #[test]
    fn expert_targets_weigh_by_the_rollout_totals() {
        let totals = [Some(12.0), None, Some(10.0), Some(10.0 + 2.0 * std::f64::consts::LN_2)];
        // τ = 0: the reference's own choice, the first smallest total.
        assert_eq!(expert_targets(&totals, 0.0), vec![0.0, 0.0, 1.0, 0.0]);
        assert_eq!(expert_targets(&[Some(3.0), Some(3.0)], 0.0), vec![1.0, 0.0]);
        // τ = 2: weights e^{-1}, 0, 1, 1/2, normalised; unreachable tasks get nothing.
        let q = expert_targets(&totals, 2.0);
        let e = (-1.0f64).exp();
        let sum = e + 1.0 + 0.5;
        for (got, want) in q.iter().zip([e / sum, 0.0, 1.0 / sum, 0.5 / sum]) {
            assert!((f64::from(*got) - want).abs() < 1e-6, "{q:?}");
        }
        assert_eq!(expert_targets(&[None, None], 2.0), vec![0.0, 0.0]);
    }
}
