//! The learned DC-MRTA policy.
//!
//! - [`features`]: the network's inputs computed from an [`AllocationRequest`], normalised by
//!   the layout's size so one network can serve several layouts.
//! - [`net`]: the attention network's parameters and its plain-Rust forward pass (the
//!   reference the ONNX graph must reproduce, and what the trainer's rollouts run).
//! - [`NetworkPolicy`]: a [`Policy`] over the plain forward: the task of highest probability
//!   among those the free robot can reach.
//! - [`onnx`]: export of a network to ONNX bytes (opset 13, symbolic `N` and `M`), written
//!   through tract-onnx's protobuf types.
//! - [`model`]: [`OnnxPolicy`], the same greedy policy over an ONNX model that tract loads,
//!   validates and optimises once; a model that is exactly dcmrta's export
//!   ([`onnx::network_of`]) then runs in the plain forward, any other in tract; [`ModelError`].
//! - [`card`]: the [`Card`] of a shipped policy (how it was trained, how it scores).
//! - [`golden`]: golden input/output pairs of a shipped policy and [`check_golden`].
//! - [`shipped`](mod@shipped): the shipped policies' models and cards, compiled in.
//!
//! Pure: no file is opened here; callers hand over bytes or values (the shipped policies are
//! bytes included at build time).

pub mod card;
pub mod features;
pub mod golden;
pub mod model;
pub mod net;
pub mod onnx;
pub mod shipped;
pub mod spec;
#[cfg(test)]
mod tests;

use dcmrta_alloc::{AllocationRequest, Choice, Policy, PolicyError, argmax};
use rand::RngCore;

pub use card::Card;
pub use features::{Inputs, encode};
pub use golden::{GOLDEN_TOLERANCE, Golden, check_golden, golden};
pub use model::{ModelError, OnnxPolicy};
pub use net::{Dense, Init, Network};
pub use onnx::export;
pub use shipped::{ShippedPolicy, shipped, shipped_policy};
pub use spec::{LEARNED_PREFIX, PolicySpec, PolicySpecError};

/// A greedy policy over the plain-Rust forward of a [`Network`].
#[derive(Debug, Clone)]
pub struct NetworkPolicy {
    name: String,
    net: Network,
}

impl NetworkPolicy {
    /// A policy named `name` over `net`.
    pub fn new(name: impl Into<String>, net: Network) -> Self {
        Self { name: name.into(), net }
    }

    /// The network.
    pub fn network(&self) -> &Network {
        &self.net
    }
}

/// The choice for probabilities `p` over a queue: the reachable task of highest probability
/// (ties: the oldest); scores are the probabilities, `−∞` for unreachable tasks.
pub fn choice_from_probabilities(p: &[f32], reachable: &[bool]) -> Result<Choice, PolicyError> {
    let scores: Vec<f64> = p
        .iter()
        .zip(reachable)
        .map(|(&p, &r)| if r { f64::from(p) } else { f64::NEG_INFINITY })
        .collect();
    let index = argmax(&scores)
        .ok_or_else(|| PolicyError::Failed("the network gave no finite probability".into()))?;
    Ok(Choice { index, scores })
}

impl Policy for NetworkPolicy {
    fn name(&self) -> &str {
        &self.name
    }

    fn choose(
        &self,
        request: &AllocationRequest<'_>,
        rng: &mut dyn RngCore,
    ) -> Result<Choice, PolicyError> {
        self.choose_until(request, rng, &|| false)
    }

    fn choose_until(
        &self,
        request: &AllocationRequest<'_>,
        _rng: &mut dyn RngCore,
        stop: &dyn Fn() -> bool,
    ) -> Result<Choice, PolicyError> {
        choose_learned(request, stop, |inputs| Ok(self.net.probabilities(inputs)))
    }

    fn cost(&self, robots: usize, tasks: usize) -> u64 {
        learned_cost(self.net.hidden, robots, tasks, features::NATIVE_MACS_PER_STEP)
    }
}

/// A learned policy's decision: the features (giving up when `stop` says so), then the task
/// probabilities `forward` computes from them, then the choice.
pub(crate) fn choose_learned(
    request: &AllocationRequest<'_>,
    stop: &dyn Fn() -> bool,
    forward: impl FnOnce(&Inputs) -> Result<Vec<f32>, PolicyError>,
) -> Result<Choice, PolicyError> {
    let inputs = features::encode_until(request, stop)?;
    if stop() {
        return Err(PolicyError::Stopped);
    }
    choice_from_probabilities(&forward(&inputs)?, &inputs.reachable)
}

/// A learned policy's [`Policy::cost`]: its features and a network of hidden width `hidden`
/// whose multiply-adds count `macs_per_step` to a step.
pub(crate) fn learned_cost(hidden: usize, robots: usize, tasks: usize, macs_per_step: u64) -> u64 {
    features::encode_cost(robots, tasks).saturating_add(features::network_cost(
        hidden,
        robots,
        tasks,
        macs_per_step,
    ))
}
