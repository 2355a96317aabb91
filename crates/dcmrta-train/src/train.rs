//! Policy-gradient training: PPO with generalised advantage estimation (the paper's algorithm),
//! or REINFORCE with a learned critic; Adam, entropy bonus.
//!
//! One iteration: `episodes` rollouts of the sampling policy, spread over the training settings
//! (layout × robot count), each with an execution-time noise model drawn from its seed among
//! the configured ones, and seeded from the training seed base. Rewards are minus the
//! normalised travel delay of each decision. Then `epochs` passes of minibatches over the
//! decisions, grouped by `(N, M)` so nothing is padded:
//!
//! ```text
//! PPO:        A = normalise(GAE_λ(r, V_old))   (per minibatch),  ρ = π(a|s) / π_old(a|s)
//!             loss = −mean(min(ρA, clip(ρ, 1 − ε, 1 + ε)A)) + c_v · mean((V(s) − (A_raw + V_old))²) − β · H
//! REINFORCE:  A = normalise(G − V(s))
//!             loss = −mean(A · log π(a|s)) + c_v · mean((V(s) − G)²) − β · H
//! distill:    q = softmax(−(T − min T) / τ)   (T: the clairvoyant reference's rollout totals)
//!             loss = −mean(Σ_i q_i · log π(i|s)) + c_v · mean((V(s) − G)²) − β · H
//! ```
//!
//! `distill` imitates the clairvoyant reference `oracle-rollout:H` on the states the policy
//! itself visits (DAgger: the episodes run the current policy's greedy choices); its labels
//! use the future, its inputs never do.
//!
//! `V_old` is the critic before the iteration's update; `π_old` the policy that sampled the
//! episode (the log-probability recorded with each decision).
//!
//! Every random choice (episode seeds, minibatch order, the initial weights) comes from the
//! configuration's seed, and burn's CPU backend is deterministic here, so the same
//! configuration gives the same weights.

use std::collections::BTreeMap;
use std::sync::Arc;

use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use dcmrta_layout::Layout;
use dcmrta_nav::DistanceOracle;
use dcmrta_policy::features::{FREE_FEATURES, ROBOT_FEATURES, TASK_FEATURES};
use dcmrta_policy::{Dense, Init, Network};
use dcmrta_sim::{NoiseModel, Rollout, SimConfig, SimError, TaskMode, generate_tasks};
use rand::Rng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use rayon::ThreadPool;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::model::{Batch, Model, critic_init};
use crate::rollout::{Episode, Step, episode, expert_episode, gae, returns};

/// The smallest training seed: seeds below it are evaluation seeds and never trained on.
pub const MIN_TRAINING_SEED: u64 = 1_000_000;

/// Logit given to an unreachable task: large and finite (never −∞, which turns into NaN
/// in the softmax's gradient).
const MASKED: f32 = -1.0e9;

/// One layout and fleet size to train on.
#[derive(Clone)]
pub struct Setting {
    /// Label, e.g. `A/100`.
    pub label: String,
    /// The layout.
    pub layout: Arc<Layout>,
    /// Its navigation metric.
    pub nav: Arc<dyn DistanceOracle>,
    /// Number of robots.
    pub robots: usize,
}

/// Hyper-parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    /// Hidden width `H`.
    pub hidden: usize,
    /// How the policy starts: `regret`, `nearest`, `lookahead`, `blend` or `random`.
    pub init: String,
    /// Logit gain of a heuristic start (`regret`, `nearest`; the regret part of `blend`).
    pub init_gain: f32,
    /// Logit gain of the look-ahead advantage (`lookahead`; the look-ahead part of `blend`).
    pub init_lookahead_gain: f32,
    /// Seed of everything random; episode seeds are `seed + i` (`seed ≥ 1 000 000`).
    pub seed: u64,
    /// Iterations.
    pub iterations: usize,
    /// Episodes per iteration.
    pub episodes: usize,
    /// Tasks per episode.
    pub tasks: usize,
    /// Visible queue length `N`.
    pub queue: usize,
    /// Discount γ.
    pub gamma: f32,
    /// Adam learning rate.
    pub lr: f64,
    /// The learning rate of the last iteration: the rate falls linearly from `lr` to it over
    /// the iterations. `None`: constant.
    #[serde(default)]
    pub lr_end: Option<f64>,
    /// Entropy bonus β.
    pub entropy: f32,
    /// Critic loss weight.
    pub value_coef: f32,
    /// Minibatch size (decisions).
    pub batch: usize,
    /// Passes over an iteration's decisions.
    pub epochs: usize,
    /// `ppo` (clipped surrogate, GAE advantages) or `reinforce` (returns minus the critic).
    #[serde(default = "reinforce")]
    pub algorithm: String,
    /// GAE's λ (PPO).
    #[serde(default)]
    pub gae_lambda: f32,
    /// PPO's clip ε: the probability ratio counts within `[1 − ε, 1 + ε]`.
    #[serde(default)]
    pub clip: f32,
    /// Execution-time noise models (`none`, `paper`, `exp:F`); each training episode draws one
    /// from its seed ([`episode_noise`]).
    #[serde(default = "no_noise")]
    pub noise: Vec<String>,
    /// `distill`: the horizon `H` of the reference's rollouts.
    #[serde(default)]
    pub horizon: usize,
    /// `distill`: the temperature τ of the targets, in seconds of rollout travel delay.
    #[serde(default)]
    pub temperature: f32,
    /// `distill`: 0 labels with the clairvoyant `oracle-rollout:H`; `S` with
    /// `sampled-rollout:H:S`, which knows only the plan and the tasks seen so far.
    #[serde(default)]
    pub samples: usize,
}

/// What a configuration written before PPO and noise trained with.
fn reinforce() -> String {
    "reinforce".into()
}

fn no_noise() -> Vec<String> {
    vec!["none".into()]
}

/// The noise model of the training episode of `seed`: drawn uniformly from `models` by a
/// stream of the seed of its own, so it does not depend on the order episodes run in.
pub fn episode_noise(models: &[NoiseModel], seed: u64) -> NoiseModel {
    match models {
        [] => NoiseModel::None,
        [one] => *one,
        _ => {
            let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x6e01_5e00);
            models[rng.random_range(0..models.len())]
        }
    }
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            hidden: 32,
            init: "regret".into(),
            init_gain: 20.0,
            init_lookahead_gain: 20.0,
            seed: MIN_TRAINING_SEED,
            iterations: 60,
            episodes: 8,
            tasks: 500,
            queue: 10,
            gamma: 0.95,
            lr: 1e-3,
            lr_end: None,
            entropy: 0.01,
            value_coef: 0.5,
            batch: 256,
            epochs: 1,
            algorithm: "ppo".into(),
            gae_lambda: 0.95,
            clip: 0.2,
            noise: no_noise(),
            horizon: 30,
            temperature: 0.5,
            samples: 0,
        }
    }
}

impl TrainConfig {
    /// Checks the values, with a message naming the bad one.
    pub fn validate(&self) -> Result<Init, String> {
        if self.seed < MIN_TRAINING_SEED {
            return Err(format!(
                "--seed {} is an evaluation seed: training seeds start at {MIN_TRAINING_SEED}",
                self.seed
            ));
        }
        let positive = [
            ("hidden", self.hidden),
            ("episodes", self.episodes),
            ("tasks", self.tasks),
            ("queue", self.queue),
            ("batch", self.batch),
            ("epochs", self.epochs),
        ];
        if let Some((name, _)) = positive.iter().find(|(_, v)| *v == 0) {
            return Err(format!("--{name} must be at least 1"));
        }
        if !(0.0..=1.0).contains(&self.gamma) {
            return Err(format!("--gamma {} is outside [0, 1]", self.gamma));
        }
        if !(self.lr > 0.0 && self.lr.is_finite()) {
            return Err(format!("--lr {} must be positive", self.lr));
        }
        if let Some(end) = self.lr_end.filter(|e| !(*e >= 0.0 && *e <= self.lr)) {
            return Err(format!("--lr-end {end} must be between 0 and --lr {}", self.lr));
        }
        if !matches!(self.algorithm.as_str(), "ppo" | "reinforce" | "distill") {
            return Err(format!(
                "--algorithm '{}': expected ppo, reinforce or distill",
                self.algorithm
            ));
        }
        if self.algorithm == "distill" {
            if self.samples > dcmrta_sim::rollout::MAX_SAMPLES {
                return Err(format!(
                    "--samples {} must be from 0 to {}",
                    self.samples,
                    dcmrta_sim::rollout::MAX_SAMPLES
                ));
            }
            if Rollout::new(self.horizon).is_none() {
                return Err(format!(
                    "--horizon {} must be from 1 to {}",
                    self.horizon,
                    dcmrta_sim::rollout::MAX_HORIZON
                ));
            }
            if !(self.temperature >= 0.0 && self.temperature.is_finite()) {
                return Err(format!("--temperature {} must be 0 or more", self.temperature));
            }
        }
        if !(0.0..=1.0).contains(&self.gae_lambda) {
            return Err(format!("--gae-lambda {} is outside [0, 1]", self.gae_lambda));
        }
        if self.algorithm == "ppo" && !(self.clip > 0.0 && self.clip < 1.0) {
            return Err(format!("--clip {} must be above 0 and below 1", self.clip));
        }
        self.noise_models()?;
        match self.init.as_str() {
            "regret" => Ok(Init::Regret { gain: self.init_gain }),
            "nearest" => Ok(Init::Nearest { gain: self.init_gain }),
            "lookahead" => Ok(Init::Lookahead { gain: self.init_lookahead_gain }),
            "blend" => {
                Ok(Init::Blend { regret: self.init_gain, lookahead: self.init_lookahead_gain })
            }
            "random" => Ok(Init::Random),
            other => Err(format!(
                "--init '{other}': expected regret, nearest, lookahead, blend or random"
            )),
        }
    }
}

impl TrainConfig {
    /// The parsed noise models (at least one).
    pub fn noise_models(&self) -> Result<Vec<NoiseModel>, String> {
        if self.noise.is_empty() {
            return Err("--noise needs at least one model".into());
        }
        self.noise
            .iter()
            .map(|n| n.parse::<NoiseModel>().map_err(|e| format!("--noise: {e}")))
            .collect()
    }
}

/// Everything needed to resume: the weights and where training stood.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Checkpoint {
    /// Iterations done.
    pub iteration: usize,
    /// The policy.
    pub network: Network,
    /// The critic.
    pub critic: [Dense; 2],
}

/// What one update did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateStats {
    /// Mean total TTD of the iteration's episodes (seconds).
    pub mean_ttd: f64,
    /// Mean policy loss.
    pub policy_loss: f64,
    /// Mean critic loss.
    pub value_loss: f64,
    /// Mean entropy of the policy (nats).
    pub entropy: f64,
    /// Decisions trained on.
    pub decisions: usize,
}

/// The training state.
pub struct Trainer {
    config: TrainConfig,
    settings: Vec<Setting>,
    model: Model,
    optim: ModuleOptimizer,
    device: Device,
    rng: ChaCha8Rng,
    iteration: usize,
    noise: Vec<NoiseModel>,
}

impl Trainer {
    /// A fresh trainer, or one resumed from `checkpoint`. Adam's moment estimates are not
    /// checkpointed: a resumed run restarts them.
    pub fn new(
        config: TrainConfig,
        settings: Vec<Setting>,
        checkpoint: Option<Checkpoint>,
    ) -> Result<Self, String> {
        let init = config.validate()?;
        let noise = config.noise_models()?;
        if settings.is_empty() {
            return Err("no training settings".into());
        }
        let device = Device::default().autodiff();
        let (iteration, network, critic) = match checkpoint {
            Some(c) => {
                c.network.validate()?;
                if c.network.hidden != config.hidden {
                    return Err(format!(
                        "the checkpoint's hidden width is {}, the configuration's {}",
                        c.network.hidden, config.hidden
                    ));
                }
                (c.iteration, c.network, c.critic)
            }
            None => (
                0,
                Network::init(config.hidden, init, config.seed),
                critic_init(config.hidden, config.seed ^ 0x5eed),
            ),
        };
        let model = Model::from_network(&network, &critic, &device);
        // Minibatch order: its own stream, advanced to where the checkpoint left it.
        let rng = ChaCha8Rng::seed_from_u64(config.seed.wrapping_add(iteration as u64) ^ 0xba7c);
        let optim = AdamConfig::new().init();
        Ok(Self { config, settings, model, optim, device, rng, iteration, noise })
    }

    /// Iterations done.
    pub fn iteration(&self) -> usize {
        self.iteration
    }

    /// The configuration.
    pub fn config(&self) -> &TrainConfig {
        &self.config
    }

    /// The current policy.
    pub fn network(&self) -> Network {
        self.model.network()
    }

    /// A checkpoint of the current state.
    pub fn checkpoint(&self) -> Checkpoint {
        Checkpoint {
            iteration: self.iteration,
            network: self.model.network(),
            critic: self.model.critic(),
        }
    }

    /// The episodes of the next iteration: `(setting index, seed)`.
    pub fn jobs(&self) -> Vec<(usize, u64)> {
        let e = self.config.episodes;
        (0..e)
            .map(|j| {
                let seed = self.config.seed + (self.iteration * e + j) as u64;
                (j % self.settings.len(), seed)
            })
            .collect()
    }

    /// Runs the next iteration's episodes on `pool` (results in job order, so the outcome does
    /// not depend on the pool's size).
    pub fn rollouts(&self, pool: &ThreadPool) -> Result<Vec<Episode>, SimError> {
        let net = self.model.network();
        let jobs = self.jobs();
        run_parallel(pool, &jobs, |&(s, seed)| {
            let setting = &self.settings[s];
            let tasks =
                generate_tasks(&setting.layout, TaskMode::Gaussian, self.config.tasks, seed)
                    .map_err(|e| SimError::Config(e.to_string()))?;
            let config = SimConfig {
                robots: setting.robots,
                queue: self.config.queue,
                seed,
                noise: episode_noise(&self.noise, seed),
                starts: None,
            };
            let nav = setting.nav.as_ref();
            let teacher = match self.config.samples {
                0 => Rollout::new(self.config.horizon),
                s => Rollout::sampled(self.config.horizon, s),
            };
            match teacher.filter(|_| self.distills()) {
                Some(oracle) => expert_episode(
                    &setting.layout,
                    nav,
                    &net,
                    &tasks,
                    &config,
                    &oracle,
                    self.config.temperature,
                ),
                None => episode(&setting.layout, nav, &net, &tasks, &config),
            }
        })
    }

    /// Whether the policy learns by imitating the clairvoyant reference.
    fn distills(&self) -> bool {
        self.config.algorithm == "distill"
    }

    /// One policy-gradient update from `episodes` (normally [`Trainer::rollouts`]'s).
    pub fn update(&mut self, episodes: &[Episode]) -> UpdateStats {
        let mean_ttd = episodes.iter().map(|e| e.ttd).sum::<f64>() / episodes.len().max(1) as f64;
        let ppo = self.config.algorithm == "ppo";
        let values = if ppo { self.values(episodes) } else { Vec::new() };
        // Group decisions by shape; a group's decisions become minibatches. Each decision
        // carries the critic's target and (PPO) its advantage.
        let mut groups: BTreeMap<(usize, usize), Vec<Item<'_>>> = BTreeMap::new();
        for (i, e) in episodes.iter().enumerate() {
            let (adv, targets) = if ppo {
                gae(&e.steps, &values[i], self.config.gamma, self.config.gae_lambda)
            } else {
                (vec![0.0; e.steps.len()], returns(&e.steps, self.config.gamma))
            };
            for ((step, target), adv) in e.steps.iter().zip(targets).zip(adv) {
                let shape = (step.inputs.n(), step.inputs.m());
                groups.entry(shape).or_default().push(Item { step, target, adv });
            }
        }
        let mut batches: Vec<Vec<Item<'_>>> = Vec::new();
        for (_, mut items) in groups {
            items.shuffle(&mut self.rng);
            for chunk in items.chunks(self.config.batch) {
                batches.push(chunk.to_vec());
            }
        }
        let (mut pl, mut vl, mut ent, mut count) = (0.0, 0.0, 0.0, 0usize);
        for _ in 0..self.config.epochs {
            batches.shuffle(&mut self.rng);
            for minibatch in &batches {
                let (p, v, h) = self.step(minibatch);
                let w = minibatch.len();
                pl += p * w as f64;
                vl += v * w as f64;
                ent += h * w as f64;
                count += w;
            }
        }
        self.iteration += 1;
        let c = count.max(1) as f64;
        UpdateStats {
            mean_ttd,
            policy_loss: pl / c,
            value_loss: vl / c,
            entropy: ent / c,
            decisions: count / self.config.epochs,
        }
    }

    /// This iteration's learning rate (see [`TrainConfig::lr_end`]).
    fn learning_rate(&self) -> f64 {
        match self.config.lr_end {
            Some(end) if self.config.iterations > 1 => {
                let done = self.iteration.min(self.config.iterations - 1) as f64;
                let span = (self.config.iterations - 1) as f64;
                self.config.lr + (end - self.config.lr) * done / span
            }
            _ => self.config.lr,
        }
    }

    /// The critic's values of every episode's decisions, by the weights before this update
    /// (no gradient is kept).
    fn values(&self, episodes: &[Episode]) -> Vec<Vec<f32>> {
        let device = Device::default();
        let model = Model::from_network(&self.model.network(), &self.model.critic(), &device);
        let mut out: Vec<Vec<f32>> = episodes.iter().map(|e| vec![0.0; e.steps.len()]).collect();
        let mut groups: BTreeMap<(usize, usize), Vec<(usize, usize)>> = BTreeMap::new();
        for (i, e) in episodes.iter().enumerate() {
            for (j, s) in e.steps.iter().enumerate() {
                groups.entry((s.inputs.n(), s.inputs.m())).or_default().push((i, j));
            }
        }
        for at in groups.values() {
            for chunk in at.chunks(self.config.batch) {
                let steps: Vec<&Step> = chunk.iter().map(|&(i, j)| &episodes[i].steps[j]).collect();
                let values = model.forward(&batch(&steps, &device)).values;
                let values: Vec<f32> = values.into_data().try_to_vec().unwrap_or_default();
                for (&(i, j), v) in chunk.iter().zip(values) {
                    out[i][j] = v;
                }
            }
        }
        out
    }

    fn step(&mut self, items: &[Item<'_>]) -> (f64, f64, f64) {
        let b = items.len();
        let n = items[0].step.inputs.n();
        let distill = self.distills();
        // Each decision's weight on each task: the chosen one (policy gradient), or the
        // targets' distribution (`distill`, whose loss is then their cross-entropy).
        let mut weights = vec![0.0f32; b * n];
        for (i, item) in items.iter().enumerate() {
            if distill {
                weights[i * n..(i + 1) * n].copy_from_slice(&item.step.expert);
            } else {
                weights[i * n + item.step.action] = 1.0;
            }
        }
        let d = &self.device;
        let steps: Vec<&Step> = items.iter().map(|i| i.step).collect();
        let batch = batch(&steps, d);
        let vector = |v: Vec<f32>| Tensor::<1>::from_data(TensorData::new(v, [b]), d);
        let weights = Tensor::<2>::from_data(TensorData::new(weights, [b, n]), d);
        let target = vector(items.iter().map(|i| i.target).collect());

        let out = self.model.forward(&batch);
        let logp = (out.log_probs.clone() * weights).sum_dim(1).reshape([b]);
        let policy_loss = if distill {
            logp.mean().neg()
        } else if self.config.algorithm == "ppo" {
            let adv = normalise(vector(items.iter().map(|i| i.adv).collect()));
            let old = vector(items.iter().map(|i| i.step.logp).collect());
            let ratio = (logp - old).exp();
            let clip = self.config.clip;
            let clipped = ratio.clone().clamp(1.0 - clip, 1.0 + clip) * adv.clone();
            (ratio * adv).min_pair(clipped).mean().neg()
        } else {
            let adv = normalise(target.clone() - out.values.clone().detach());
            (logp * adv).mean().neg()
        };
        let value_loss = (out.values - target).powf_scalar(2.0).mean();
        let entropy = (out.log_probs.clone().exp() * out.log_probs).sum_dim(1).mean().neg();
        let loss = policy_loss.clone() + value_loss.clone().mul_scalar(self.config.value_coef)
            - entropy.clone().mul_scalar(self.config.entropy);
        let grads = GradientsParams::from_grads(loss.backward(), &self.model);
        // The optimiser takes the module by value; a clone shares the tensors.
        self.model = self.optim.step(self.learning_rate(), self.model.clone(), grads);
        let scalar = |t: Tensor<1>| f64::from(t.into_scalar::<f32>());
        (scalar(policy_loss), scalar(value_loss), scalar(entropy))
    }
}

/// One decision in a minibatch: the critic's target and, for PPO, its advantage.
#[derive(Clone, Copy)]
struct Item<'a> {
    step: &'a Step,
    target: f32,
    adv: f32,
}

/// The network's inputs of `steps` (all of one `N` and `M`) as one batch.
fn batch(steps: &[&Step], device: &Device) -> Batch {
    let b = steps.len();
    let (n, m) = (steps[0].inputs.n(), steps[0].inputs.m());
    let mut tasks = Vec::with_capacity(b * n * TASK_FEATURES);
    let mut robots = Vec::with_capacity(b * m * ROBOT_FEATURES);
    let mut free = Vec::with_capacity(b * FREE_FEATURES);
    let mut mask = Vec::with_capacity(b * n);
    for step in steps {
        tasks.extend_from_slice(&step.inputs.tasks);
        robots.extend_from_slice(&step.inputs.robots);
        free.extend_from_slice(&step.inputs.free);
        mask.extend(step.inputs.reachable.iter().map(|&r| if r { 0.0 } else { MASKED }));
    }
    Batch {
        tasks: Tensor::from_data(TensorData::new(tasks, [b, n, TASK_FEATURES]), device),
        robots: Tensor::from_data(TensorData::new(robots, [b, m, ROBOT_FEATURES]), device),
        free: Tensor::from_data(TensorData::new(free, [b, 1, FREE_FEATURES]), device),
        mask: Tensor::from_data(TensorData::new(mask, [b, n]), device),
    }
}

/// Zero mean and unit spread over the minibatch (left alone for a single decision).
fn normalise(adv: Tensor<1>) -> Tensor<1> {
    if adv.dims()[0] < 2 {
        return adv;
    }
    let mean = adv.clone().mean();
    let centred = adv - mean.unsqueeze();
    let sd = centred.clone().powf_scalar(2.0).mean().sqrt().add_scalar(1e-6);
    centred / sd.unsqueeze()
}

/// Runs `f` over `jobs` on `pool`; results in job order. If jobs fail, one of their errors is
/// returned and jobs not yet started are skipped.
pub fn run_parallel<J: Sync, T: Send, E: Send>(
    pool: &ThreadPool,
    jobs: &[J],
    f: impl Fn(&J) -> Result<T, E> + Sync,
) -> Result<Vec<T>, E> {
    pool.install(|| jobs.par_iter().map(&f).collect())
}

#[cfg(test)]
mod tests {
    use dcmrta_layout::{CellKind, Layout};
    use dcmrta_nav::Direct;
    use dcmrta_policy::NetworkPolicy;
    use dcmrta_sim::simulate;

    use super::*;
    use crate::model::Output;

    fn toy() -> Vec<Setting> {
        let layout =
            Arc::new(Layout::new("open", 16, 16, vec![CellKind::Free; 256]).expect("a valid grid"));
        vec![Setting { label: "toy/4".into(), layout, nav: Arc::new(Direct), robots: 4 }]
    }

    fn tiny(seed: u64) -> TrainConfig {
        TrainConfig {
            hidden: 8,
            init: "random".into(),
            seed,
            episodes: 2,
            tasks: 40,
            queue: 5,
            batch: 32,
            ..TrainConfig::default()
        }
    }

    fn pool(threads: usize) -> ThreadPool {
        rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("a thread pool")
    }

    fn train(config: TrainConfig, iterations: usize) -> Trainer {
        let mut t = Trainer::new(config, toy(), None).expect("a valid configuration");
        let pool = pool(2);
        for _ in 0..iterations {
            let episodes = t.rollouts(&pool).expect("episodes run");
            t.update(&episodes);
        }
        t
    }

    #[test]
    fn same_seed_same_weights_any_thread_count() {
        let a = train(tiny(MIN_TRAINING_SEED), 3).network();
        let b = train(tiny(MIN_TRAINING_SEED), 3).network();
        assert_eq!(a, b);
        let c = train(tiny(MIN_TRAINING_SEED + 1), 3).network();
        assert_ne!(a, c);
        // Rollouts on one thread give the same episodes as on two.
        let t = Trainer::new(tiny(MIN_TRAINING_SEED), toy(), None).unwrap();
        let one: Vec<f64> = t.rollouts(&pool(1)).unwrap().iter().map(|e| e.ttd).collect();
        let two: Vec<f64> = t.rollouts(&pool(2)).unwrap().iter().map(|e| e.ttd).collect();
        assert_eq!(one, two);
    }

    #[test]
    fn burn_forward_matches_the_plain_forward() {
        let t = train(tiny(MIN_TRAINING_SEED), 1);
        let net = t.network();
        let episodes = t.rollouts(&pool(1)).unwrap();
        let steps: Vec<&Step> = episodes[0].steps.iter().take(7).collect();
        let n = steps[0].inputs.n();
        // The trainer's own batching (every task of the toy grid is reachable: no mask).
        assert!(steps.iter().all(|s| s.inputs.reachable.iter().all(|&r| r)));
        let batch = batch(&steps, &t.device);
        let Output { log_probs, .. } = t.model.forward(&batch);
        let burn: Vec<f32> = log_probs.exp().into_data().try_to_vec().unwrap();
        for (i, s) in steps.iter().enumerate() {
            let plain = net.probabilities(&s.inputs);
            for (a, b) in plain.iter().zip(&burn[i * n..(i + 1) * n]) {
                assert!((a - b).abs() < 1e-5, "plain {a} vs burn {b}");
            }
        }
    }

    #[test]
    fn training_improves_on_the_random_start() {
        // A toy warehouse: 4 robots, queue 5, 40 tasks, direct metric. Evaluated greedily on
        // seeds the training never saw (training-side seeds, not evaluation seeds).
        for algorithm in ["ppo", "reinforce", "distill"] {
            let config = TrainConfig {
                iterations: 30,
                episodes: 4,
                lr: 3e-3,
                algorithm: algorithm.into(),
                ..tiny(MIN_TRAINING_SEED)
            };
            improves(config);
        }
    }

    fn improves(config: TrainConfig) {
        let algorithm = config.algorithm.clone();
        let start = Trainer::new(config.clone(), toy(), None).unwrap().network();
        let trained = train(config, 30).network();
        let s = &toy()[0];
        let score = |net: &Network| -> f64 {
            let policy = NetworkPolicy::new("p", net.clone());
            (0..8)
                .map(|i| {
                    let seed = 5_000_000 + i;
                    let tasks = generate_tasks(&s.layout, TaskMode::Gaussian, 40, seed).unwrap();
                    let cfg = SimConfig {
                        robots: 4,
                        queue: 5,
                        seed,
                        noise: NoiseModel::None,
                        starts: None,
                    };
                    simulate(&s.layout, s.nav.as_ref(), &policy, &tasks, &cfg, None).unwrap().ttd
                })
                .sum()
        };
        let (before, after) = (score(&start), score(&trained));
        assert!(after < 0.9 * before, "{algorithm}: TTD before {before:.1}, after {after:.1}");
    }

    #[test]
    fn gae_spans_one_step_td_to_the_discounted_return() {
        let t = Trainer::new(tiny(MIN_TRAINING_SEED), toy(), None).unwrap();
        let episodes = t.rollouts(&pool(1)).unwrap();
        let steps = &episodes[0].steps;
        let values: Vec<f32> = (0..steps.len()).map(|i| -(i as f32) * 0.01).collect();
        // λ = 1 with a zero critic: the advantage is the discounted return.
        let (adv, targets) = gae(steps, &vec![0.0; steps.len()], 0.9, 1.0);
        let g = returns(steps, 0.9);
        for ((a, t), g) in adv.iter().zip(&targets).zip(&g) {
            assert!((a - g).abs() < 1e-5 && (t - g).abs() < 1e-5, "{a} {t} {g}");
        }
        // λ = 0: the one-step temporal difference, and the target is r + γV'.
        let (adv, targets) = gae(steps, &values, 0.9, 0.0);
        for i in 0..steps.len() {
            let next = values.get(i + 1).copied().unwrap_or(0.0);
            let delta = steps[i].reward() + 0.9 * next - values[i];
            assert!((adv[i] - delta).abs() < 1e-6);
            assert!((targets[i] - (steps[i].reward() + 0.9 * next)).abs() < 1e-6);
        }
    }

    #[test]
    fn every_noise_model_is_drawn_and_the_draw_is_the_seeds() {
        let models: Vec<NoiseModel> =
            ["none", "paper", "exp:0.3"].iter().map(|m| m.parse().unwrap()).collect();
        let draws: Vec<NoiseModel> =
            (0..60).map(|i| episode_noise(&models, MIN_TRAINING_SEED + i)).collect();
        for m in &models {
            assert!(draws.contains(m), "{m:?} never drawn");
        }
        let again: Vec<NoiseModel> =
            (0..60).map(|i| episode_noise(&models, MIN_TRAINING_SEED + i)).collect();
        assert_eq!(draws, again);
        // Noisy episodes differ from quiet ones of the same seed (same tasks, same policy).
        let quiet = Trainer::new(tiny(MIN_TRAINING_SEED), toy(), None).unwrap();
        let noisy = Trainer::new(
            TrainConfig { noise: vec!["exp:0.5".into()], ..tiny(MIN_TRAINING_SEED) },
            toy(),
            None,
        )
        .unwrap();
        let ttd = |t: &Trainer| -> Vec<f64> {
            t.rollouts(&pool(1)).unwrap().iter().map(|e| e.ttd).collect()
        };
        assert_ne!(ttd(&quiet), ttd(&noisy));
    }

    #[test]
    fn bad_configurations_are_refused() {
        let bad = |c: TrainConfig| Trainer::new(c, toy(), None).err().expect("refused");
        assert!(
            bad(TrainConfig { seed: 42, ..tiny(MIN_TRAINING_SEED) }).contains("evaluation seed")
        );
        assert!(
            bad(TrainConfig { init: "best".into(), ..tiny(MIN_TRAINING_SEED) }).contains("--init")
        );
        assert!(bad(TrainConfig { episodes: 0, ..tiny(MIN_TRAINING_SEED) }).contains("--episodes"));
        let noise = |n: &str| TrainConfig { noise: vec![n.into()], ..tiny(MIN_TRAINING_SEED) };
        assert!(bad(noise("loud")).contains("--noise"));
        assert!(bad(TrainConfig { noise: vec![], ..tiny(MIN_TRAINING_SEED) }).contains("--noise"));
        assert!(bad(TrainConfig { clip: 1.5, ..tiny(MIN_TRAINING_SEED) }).contains("--clip"));
        assert!(
            bad(TrainConfig { algorithm: "sac".into(), ..tiny(MIN_TRAINING_SEED) })
                .contains("--algorithm")
        );
        let distill = TrainConfig { algorithm: "distill".into(), ..tiny(MIN_TRAINING_SEED) };
        assert!(bad(TrainConfig { horizon: 0, ..distill.clone() }).contains("--horizon 0"));
        assert!(bad(TrainConfig { horizon: 1001, ..distill.clone() }).contains("--horizon"));
        assert!(bad(TrainConfig { samples: 257, ..distill.clone() }).contains("--samples 257"));
        assert!(
            bad(TrainConfig { temperature: -1.0, ..distill.clone() }).contains("--temperature")
        );
        assert!(bad(TrainConfig { temperature: f32::NAN, ..distill }).contains("--temperature"));
    }
}
