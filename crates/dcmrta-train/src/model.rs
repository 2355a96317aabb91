//! The attention network in burn, batched, with a value head (the critic) for training.
//!
//! The policy part computes exactly what `dcmrta_policy::Network::logits` computes (the
//! formula is in that module's doc), over a batch of decisions that share `N` and `M`; the
//! conversions [`Model::from_network`] and [`Model::network`] move weights between the two
//! without reshaping (both store a layer's weight as `[inputs, outputs]`). The critic reads
//! the same pooled context, detached, so its loss does not pull on the policy.

use burn::module::Param;
use burn::nn::Linear;
use burn::prelude::*;
use burn::tensor::activation::{log_softmax, relu, softmax};
use dcmrta_policy::{Dense, Network};
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;

/// Policy and critic.
#[derive(Module, Debug)]
pub struct Model {
    task1: Linear,
    task2: Linear,
    robot1: Linear,
    robot2: Linear,
    task_query: Linear,
    robot_query: Linear,
    free: Linear,
    context: Linear,
    score: Linear,
    out: Linear,
    skip: Linear,
    value1: Linear,
    value2: Linear,
}

/// One batch of decisions with the same `N` and `M`.
pub struct Batch {
    /// `[B, N, 7]`.
    pub tasks: Tensor<3>,
    /// `[B, M, 3]`.
    pub robots: Tensor<3>,
    /// `[B, 1, 3]`.
    pub free: Tensor<3>,
    /// `[B, N]`: 0 where the task is reachable, a large negative number where it is not.
    pub mask: Tensor<2>,
}

/// What the model says about a batch.
pub struct Output {
    /// `[B, N]` log-probabilities of the tasks.
    pub log_probs: Tensor<2>,
    /// `[B]` state values.
    pub values: Tensor<1>,
}

fn linear(dense: &Dense, device: &Device) -> Linear {
    let weight = Tensor::<2>::from_data(
        TensorData::new(dense.weight.clone(), [dense.inputs, dense.outputs]),
        device,
    );
    let bias = (!dense.bias.is_empty()).then(|| {
        Param::from_tensor(Tensor::<1>::from_data(
            TensorData::new(dense.bias.clone(), [dense.outputs]),
            device,
        ))
    });
    Linear { weight: Param::from_tensor(weight), bias }
}

fn dense(linear: &Linear) -> Dense {
    let [inputs, outputs] = linear.weight.val().dims();
    let weight = linear.weight.val().into_data().try_to_vec::<f32>().expect("f32 weights");
    let bias = linear
        .bias
        .as_ref()
        .map(|b| b.val().into_data().try_to_vec::<f32>().expect("f32 biases"))
        .unwrap_or_default();
    Dense { inputs, outputs, weight, bias }
}

impl Model {
    /// A model whose policy is `net` and whose critic is `critic` (see [`critic_init`]).
    pub fn from_network(net: &Network, critic: &[Dense; 2], device: &Device) -> Self {
        Self {
            task1: linear(&net.task1, device),
            task2: linear(&net.task2, device),
            robot1: linear(&net.robot1, device),
            robot2: linear(&net.robot2, device),
            task_query: linear(&net.task_query, device),
            robot_query: linear(&net.robot_query, device),
            free: linear(&net.free, device),
            context: linear(&net.context, device),
            score: linear(&net.score, device),
            out: linear(&net.out, device),
            skip: linear(&net.skip, device),
            value1: linear(&critic[0], device),
            value2: linear(&critic[1], device),
        }
    }

    /// The policy part as a plain network.
    pub fn network(&self) -> Network {
        let task1 = dense(&self.task1);
        Network {
            hidden: task1.outputs,
            task1,
            task2: dense(&self.task2),
            robot1: dense(&self.robot1),
            robot2: dense(&self.robot2),
            task_query: dense(&self.task_query),
            robot_query: dense(&self.robot_query),
            free: dense(&self.free),
            context: dense(&self.context),
            score: dense(&self.score),
            out: dense(&self.out),
            skip: dense(&self.skip),
        }
    }

    /// The critic's weights, for checkpoints.
    pub fn critic(&self) -> [Dense; 2] {
        [dense(&self.value1), dense(&self.value2)]
    }

    /// Log-probabilities and values for a batch.
    pub fn forward(&self, batch: &Batch) -> Output {
        let [b, n, _] = batch.tasks.dims();
        let e_t = relu(self.task2.forward(relu(self.task1.forward(batch.tasks.clone()))));
        let e_r = relu(self.robot2.forward(relu(self.robot1.forward(batch.robots.clone()))));
        let g_t = pool(&self.task_query, e_t.clone());
        let g_r = pool(&self.robot_query, e_r);
        let f = relu(self.free.forward(batch.free.clone()));
        let joint = Tensor::cat(vec![g_t, g_r, f], 2);
        let ctx = self.context.forward(joint.clone());
        let s = relu(self.score.forward(e_t) + ctx);
        let z = self.out.forward(s) + self.skip.forward(batch.tasks.clone());
        let logits = z.reshape([b, n]) + batch.mask.clone();
        let log_probs = log_softmax(logits, 1);
        let v = self.value2.forward(relu(self.value1.forward(joint.detach())));
        Output { log_probs, values: v.reshape([b]) }
    }
}

/// Attention pooling over dimension 1: softmax of `e·q`, then the weighted sum of the rows.
fn pool(query: &Linear, e: Tensor<3>) -> Tensor<3> {
    let weights = softmax(query.forward(e.clone()), 1);
    (weights * e).sum_dim(1)
}

/// A seeded critic for a network of hidden width `hidden`: `[3H, H]` then `[H, 1]`. Seeded by
/// us rather than by burn's generator, so a training run is reproducible from its seed alone.
pub fn critic_init(hidden: usize, seed: u64) -> [Dense; 2] {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    [Dense::glorot(3 * hidden, hidden, true, &mut rng), Dense::glorot(hidden, 1, true, &mut rng)]
}
