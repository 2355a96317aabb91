//! The attention network (paper §IV-B, Fig. 1) as plain data and a plain-Rust forward pass.
//!
//! This is the reference forward: the trainer's rollouts use it, the ONNX export writes the same
//! computation as a graph, and tests check that the two agree. With `H` the hidden width, the
//! input feature matrices `T [N, 8]`, `R [M, 3]` and the free robot `F [1, 3]`:
//!
//! ```text
//! E_t = relu(relu(T·W_t1 + b_t1)·W_t2 + b_t2)            [N, H]  task embeddings
//! E_r = relu(relu(R·W_r1 + b_r1)·W_r2 + b_r2)            [M, H]  robot embeddings
//! a_t = softmax over N of (E_t·q_t)                      [N, 1]  attention weights
//! g_t = a_tᵀ·E_t                                         [1, H]  global task embedding
//! g_r = softmax over M of (E_r·q_r), pooled likewise     [1, H]  global robot embedding
//! f   = relu(F·W_f + b_f)                                [1, H]  free robot embedding
//! ctx = [g_t, g_r, f]·W_c + b_c                          [1, H]
//! z   = relu(E_t·W_s + b_s + ctx)·w_o + b_o + T·w_k      [N, 1]  one logit per task
//! p   = softmax over N of z                              [N, 1]
//! ```
//!
//! The last term, `T·w_k`, is a linear skip from the raw task features to the logit: a
//! heuristic such as "nearest pickup" (`−k`) or "largest regret" (`c − k`) is then one
//! weight vector, and training can start from one (see [`Network::init`]). `N` and `M` are
//! free: nothing is padded.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use serde::{Deserialize, Serialize};
use wide::f32x8;

use crate::features::{FREE_FEATURES, Inputs, ROBOT_FEATURES, TASK_FEATURES};

/// Rows of a block in [`Dense::apply`].
const ROWS: usize = 4;
/// Outputs of a block in [`Dense::apply`].
const LANES: usize = 8;

/// A fully connected layer `y = x·W + b`, `W` stored row-major as `[inputs, outputs]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Dense {
    /// Input width.
    pub inputs: usize,
    /// Output width.
    pub outputs: usize,
    /// `[inputs, outputs]`, row-major.
    pub weight: Vec<f32>,
    /// `[outputs]`; empty for a layer without bias.
    pub bias: Vec<f32>,
}

impl Dense {
    /// A layer with Glorot-uniform weights and zero bias.
    pub fn glorot(inputs: usize, outputs: usize, bias: bool, rng: &mut ChaCha8Rng) -> Self {
        let limit = (6.0 / (inputs + outputs) as f32).sqrt();
        let weight = (0..inputs * outputs).map(|_| rng.random_range(-limit..limit)).collect();
        let bias = if bias { vec![0.0; outputs] } else { Vec::new() };
        Self { inputs, outputs, weight, bias }
    }

    /// A layer of zeros.
    pub fn zeros(inputs: usize, outputs: usize, bias: bool) -> Self {
        let bias = if bias { vec![0.0; outputs] } else { Vec::new() };
        Self { inputs, outputs, weight: vec![0.0; inputs * outputs], bias }
    }

    /// `x·W + b` for the `rows` rows of `x` (`[rows, inputs]`), into `out` (`[rows, outputs]`).
    ///
    /// Each output is summed `b_j + x_0·w_0j + x_1·w_1j + …` in that order, a multiply then
    /// an add (never fused), so the result is the textbook product's, bit for bit, on every
    /// machine and on either path below. A layer of one output (the attention queries, the
    /// output and skip layers) is one dot product per row, summed in eight lanes: the same
    /// lanes on every machine, within 1e-5 of the textbook sum.
    ///
    /// On an x86-64 CPU with AVX2 the other layers run 256-bit vectors (`pulp`'s run-time
    /// dispatch, [`Blocks`]); elsewhere [`Dense::apply_portable`] runs `wide`'s 8-wide vectors
    /// as the build targets them (SSE2 on a default x86-64 build). `pulp`'s FMA is not used:
    /// a fused multiply-add rounds once, which would make AVX2 machines disagree with the
    /// others in the last bit, and a decision could then differ between two machines.
    pub fn apply(&self, x: &[f32], rows: usize, out: &mut Vec<f32>) {
        self.apply_on(x, rows, out, true);
    }

    /// [`Dense::apply`] without the AVX2 path (tests compare the two).
    pub fn apply_portable(&self, x: &[f32], rows: usize, out: &mut Vec<f32>) {
        self.apply_on(x, rows, out, false);
    }

    /// [`Dense::apply`], taking the AVX2 path only if `avx2` allows it and the CPU has it.
    fn apply_on(&self, x: &[f32], rows: usize, out: &mut Vec<f32>, avx2: bool) {
        let (ni, no) = (self.inputs, self.outputs);
        out.clear();
        out.resize(rows * no, 0.0);
        if no == 1 && ni > 0 {
            let b = self.bias.first().copied().unwrap_or(0.0);
            for (y, row) in out.iter_mut().zip(x.chunks_exact(ni)) {
                *y = b + dot(row, &self.weight);
            }
            return;
        }
        #[cfg(target_arch = "x86_64")]
        if let Some(simd) = pulp::x86::V3::try_new().filter(|_| avx2) {
            simd.vectorize(Blocks { simd, layer: self, x, rows, out });
            return;
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = avx2;
        self.blocks_portable(x, rows, out);
    }

    /// Outputs `j0..` of rows `r0..r0 + nr`, one scalar sum each in the textbook order: the
    /// outputs left over after the last whole vector, on either path.
    fn scalar_tail(&self, x: &[f32], r0: usize, nr: usize, j0: usize, out: &mut [f32]) {
        let (ni, no) = (self.inputs, self.outputs);
        for r in r0..r0 + nr {
            let xr = &x[r * ni..][..ni];
            for j in j0..no {
                let mut y = self.bias.get(j).copied().unwrap_or(0.0);
                for (i, &xi) in xr.iter().enumerate() {
                    y += xi * self.weight[i * no + j];
                }
                out[r * no + j] = y;
            }
        }
    }

    /// The layer blocked by [`ROWS`] rows × [`LANES`] outputs with the accumulators in
    /// registers (`wide`'s safe 8-wide vectors), into `out`, already `[rows, outputs]`.
    fn blocks_portable(&self, x: &[f32], rows: usize, out: &mut [f32]) {
        let (ni, no) = (self.inputs, self.outputs);
        for r0 in (0..rows).step_by(ROWS) {
            let nr = ROWS.min(rows - r0);
            let row = |r: usize| &x[(r0 + r) * ni..][..ni];
            for j0 in (0..no).step_by(LANES) {
                if no - j0 < LANES {
                    self.scalar_tail(x, r0, nr, j0, out);
                    continue;
                }
                let lanes =
                    |w: &[f32]| f32x8::new(w[j0..j0 + LANES].try_into().expect("LANES values"));
                let start = if self.bias.is_empty() { f32x8::ZERO } else { lanes(&self.bias) };
                let mut v = [start; ROWS];
                if nr == ROWS {
                    let (x0, x1, x2, x3) = (row(0), row(1), row(2), row(3));
                    for (i, w) in self.weight.chunks_exact(no).enumerate() {
                        let w = lanes(w);
                        v[0] += f32x8::splat(x0[i]) * w;
                        v[1] += f32x8::splat(x1[i]) * w;
                        v[2] += f32x8::splat(x2[i]) * w;
                        v[3] += f32x8::splat(x3[i]) * w;
                    }
                } else {
                    for (r, vr) in v[..nr].iter_mut().enumerate() {
                        for (&xi, w) in row(r).iter().zip(self.weight.chunks_exact(no)) {
                            *vr += f32x8::splat(xi) * lanes(w);
                        }
                    }
                }
                // Whole blocks are copied at a length known when compiling (a variable length
                // is a call to memmove: an eighth of the forward pass's time).
                for (r, v) in v[..nr].iter().enumerate() {
                    let dst: &mut [f32; LANES] =
                        (&mut out[(r0 + r) * no + j0..][..LANES]).try_into().expect("LANES");
                    *dst = v.to_array();
                }
            }
        }
    }

    /// Number of parameters.
    pub fn parameters(&self) -> usize {
        self.weight.len() + self.bias.len()
    }
}

/// [`Dense::apply`]'s AVX2 path, run by `pulp::x86::V3::vectorize` (which enables the CPU
/// features for the inlined body; pulp's safe dispatch is why no `unsafe` is needed here).
/// Blocks of 4 rows × 16 outputs keep eight 256-bit accumulators in registers; narrower and
/// shorter blocks take the same order of operations.
#[cfg(target_arch = "x86_64")]
struct Blocks<'a> {
    simd: pulp::x86::V3,
    layer: &'a Dense,
    x: &'a [f32],
    rows: usize,
    out: &'a mut [f32],
}

#[cfg(target_arch = "x86_64")]
impl pulp::NullaryFnOnce for Blocks<'_> {
    type Output = ();

    #[inline(always)]
    fn call(self) {
        let Blocks { simd, layer, x, rows, out } = self;
        let no = layer.outputs;
        for r0 in (0..rows).step_by(ROWS) {
            let nr = ROWS.min(rows - r0);
            let mut j0 = 0;
            while j0 + LANES <= no {
                let two = j0 + 2 * LANES <= no;
                match (nr, two) {
                    (4, true) => block::<4, 2>(simd, layer, x, r0, j0, out),
                    (3, true) => block::<3, 2>(simd, layer, x, r0, j0, out),
                    (2, true) => block::<2, 2>(simd, layer, x, r0, j0, out),
                    (1, true) => block::<1, 2>(simd, layer, x, r0, j0, out),
                    (4, false) => block::<4, 1>(simd, layer, x, r0, j0, out),
                    (3, false) => block::<3, 1>(simd, layer, x, r0, j0, out),
                    (2, false) => block::<2, 1>(simd, layer, x, r0, j0, out),
                    _ => block::<1, 1>(simd, layer, x, r0, j0, out),
                }
                j0 += if two { 2 * LANES } else { LANES };
            }
            layer.scalar_tail(x, r0, nr, j0, out);
        }
    }
}

/// `R` rows from `r0` × `B` vectors of [`LANES`] outputs from `j0` of `x·W + b`, into `out`.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn block<const R: usize, const B: usize>(
    simd: pulp::x86::V3,
    layer: &Dense,
    x: &[f32],
    r0: usize,
    j0: usize,
    out: &mut [f32],
) {
    use pulp::Simd;
    type V = pulp::f32x8;
    let (ni, no) = (layer.inputs, layer.outputs);
    let load = |s: &[f32], at: usize| -> V {
        let lanes: [f32; LANES] = s[at..at + LANES].try_into().expect("LANES values");
        pulp::cast(lanes)
    };
    let start: [V; B] = std::array::from_fn(|b| {
        if layer.bias.is_empty() { simd.splat_f32s(0.0) } else { load(&layer.bias, j0 + b * LANES) }
    });
    let mut acc = [start; R];
    let rows: [&[f32]; R] = std::array::from_fn(|r| &x[(r0 + r) * ni..][..ni]);
    for (i, w) in layer.weight.chunks_exact(no).enumerate() {
        let w: [V; B] = std::array::from_fn(|b| load(w, j0 + b * LANES));
        for (a, row) in acc.iter_mut().zip(&rows) {
            let xi = simd.splat_f32s(row[i]);
            for (ab, wb) in a.iter_mut().zip(&w) {
                *ab = simd.add_f32s(*ab, simd.mul_f32s(xi, *wb));
            }
        }
    }
    for (r, a) in acc.iter().enumerate() {
        for (b, v) in a.iter().enumerate() {
            let dst: &mut [f32; LANES] =
                (&mut out[(r0 + r) * no + j0 + b * LANES..][..LANES]).try_into().expect("LANES");
            *dst = pulp::cast(*v);
        }
    }
}

/// The network's parameters. Field names are the ONNX initializer prefixes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Network {
    /// Hidden width `H`.
    pub hidden: usize,
    /// Task MLP, first layer `[8, H]`.
    pub task1: Dense,
    /// Task MLP, second layer `[H, H]`.
    pub task2: Dense,
    /// Robot MLP, first layer `[3, H]`.
    pub robot1: Dense,
    /// Robot MLP, second layer `[H, H]`.
    pub robot2: Dense,
    /// Task attention query `[H, 1]`, no bias.
    pub task_query: Dense,
    /// Robot attention query `[H, 1]`, no bias.
    pub robot_query: Dense,
    /// Free-robot embedding `[3, H]`.
    pub free: Dense,
    /// Context from `[g_t, g_r, f]`: `[3H, H]`.
    pub context: Dense,
    /// Per-task score hidden layer `[H, H]`.
    pub score: Dense,
    /// Per-task score output `[H, 1]`.
    pub out: Dense,
    /// Linear skip from the task features to the logit `[8, 1]`, no bias.
    pub skip: Dense,
}

/// How to start a network before training.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Init {
    /// Random (Glorot) weights everywhere.
    Random,
    /// Random weights with the output layer at zero, and the skip set so the initial logit of
    /// a task is `gain · (c − k)`: the regret heuristic, as a softmax policy.
    Regret {
        /// Logit per unit of normalised regret.
        gain: f32,
    },
    /// As `Regret`, but the skip is `−gain · k`: nearest pickup first.
    Nearest {
        /// Logit per unit of normalised distance.
        gain: f32,
    },
    /// As `Regret`, but the skip is `gain · a`: the look-ahead assignment's task first.
    Lookahead {
        /// Logit per unit of normalised look-ahead advantage.
        gain: f32,
    },
    /// `regret · (c − k) + lookahead · a`: a blend of the two.
    Blend {
        /// Logit per unit of normalised regret.
        regret: f32,
        /// Logit per unit of normalised look-ahead advantage.
        lookahead: f32,
    },
}

/// Index of `k`, `c` and `a` in the task features.
const K: usize = 4;
const C: usize = 6;
const A: usize = 7;

impl Network {
    /// A seeded network of hidden width `hidden`.
    pub fn init(hidden: usize, init: Init, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let h = hidden;
        let mut net = Self {
            hidden,
            task1: Dense::glorot(TASK_FEATURES, h, true, &mut rng),
            task2: Dense::glorot(h, h, true, &mut rng),
            robot1: Dense::glorot(ROBOT_FEATURES, h, true, &mut rng),
            robot2: Dense::glorot(h, h, true, &mut rng),
            task_query: Dense::glorot(h, 1, false, &mut rng),
            robot_query: Dense::glorot(h, 1, false, &mut rng),
            free: Dense::glorot(FREE_FEATURES, h, true, &mut rng),
            context: Dense::glorot(3 * h, h, true, &mut rng),
            score: Dense::glorot(h, h, true, &mut rng),
            out: Dense::glorot(h, 1, true, &mut rng),
            skip: Dense::zeros(TASK_FEATURES, 1, false),
        };
        match init {
            Init::Random => {}
            Init::Regret { gain } => {
                net.out.weight.iter_mut().for_each(|w| *w = 0.0);
                net.skip.weight[K] = -gain;
                net.skip.weight[C] = gain;
            }
            Init::Nearest { gain } => {
                net.out.weight.iter_mut().for_each(|w| *w = 0.0);
                net.skip.weight[K] = -gain;
            }
            Init::Lookahead { gain } => {
                net.out.weight.iter_mut().for_each(|w| *w = 0.0);
                net.skip.weight[A] = gain;
            }
            Init::Blend { regret, lookahead } => {
                net.out.weight.iter_mut().for_each(|w| *w = 0.0);
                net.skip.weight[K] = -regret;
                net.skip.weight[C] = regret;
                net.skip.weight[A] = lookahead;
            }
        }
        net
    }

    /// Every layer with its name, in a fixed order.
    pub fn layers(&self) -> [(&'static str, &Dense); 11] {
        [
            ("task1", &self.task1),
            ("task2", &self.task2),
            ("robot1", &self.robot1),
            ("robot2", &self.robot2),
            ("task_query", &self.task_query),
            ("robot_query", &self.robot_query),
            ("free", &self.free),
            ("context", &self.context),
            ("score", &self.score),
            ("out", &self.out),
            ("skip", &self.skip),
        ]
    }

    /// Number of parameters.
    pub fn parameters(&self) -> usize {
        self.layers().iter().map(|(_, l)| l.parameters()).sum()
    }

    /// Checks that every layer has the shape the hidden width implies and finite values.
    pub fn validate(&self) -> Result<(), String> {
        let h = self.hidden;
        let expect = [
            (TASK_FEATURES, h, true),
            (h, h, true),
            (ROBOT_FEATURES, h, true),
            (h, h, true),
            (h, 1, false),
            (h, 1, false),
            (FREE_FEATURES, h, true),
            (3 * h, h, true),
            (h, h, true),
            (h, 1, true),
            (TASK_FEATURES, 1, false),
        ];
        if h == 0 {
            return Err("hidden width is 0".into());
        }
        for ((name, l), (i, o, bias)) in self.layers().iter().zip(expect) {
            let bias_len = if bias { o } else { 0 };
            if l.inputs != i
                || l.outputs != o
                || l.weight.len() != i * o
                || l.bias.len() != bias_len
            {
                return Err(format!(
                    "layer {name}: expected [{i}, {o}] with {bias_len} biases, found [{}, {}] with {} weights and {} biases",
                    l.inputs,
                    l.outputs,
                    l.weight.len(),
                    l.bias.len()
                ));
            }
            if l.weight.iter().chain(&l.bias).any(|v| !v.is_finite()) {
                return Err(format!("layer {name} holds a non-finite value"));
            }
        }
        Ok(())
    }

    /// The logit of every task (before masking and softmax).
    pub fn logits(&self, inputs: &Inputs) -> Vec<f32> {
        let (n, m, h) = (inputs.n(), inputs.m(), self.hidden);
        let mut a = Vec::new();
        let mut e_t = Vec::new();
        self.task1.apply(&inputs.tasks, n, &mut a);
        relu(&mut a);
        self.task2.apply(&a, n, &mut e_t);
        relu(&mut e_t);
        let mut e_r = Vec::new();
        self.robot1.apply(&inputs.robots, m, &mut a);
        relu(&mut a);
        self.robot2.apply(&a, m, &mut e_r);
        relu(&mut e_r);

        let mut ctx_in = Vec::with_capacity(3 * h);
        ctx_in.extend(pool(&self.task_query, &e_t, n, h));
        ctx_in.extend(pool(&self.robot_query, &e_r, m, h));
        let mut f = Vec::new();
        self.free.apply(&inputs.free, 1, &mut f);
        relu(&mut f);
        ctx_in.extend(f);
        let mut ctx = Vec::new();
        self.context.apply(&ctx_in, 1, &mut ctx);

        let mut s = Vec::new();
        self.score.apply(&e_t, n, &mut s);
        for row in s.chunks_mut(h) {
            for (v, c) in row.iter_mut().zip(&ctx) {
                *v = (*v + c).max(0.0);
            }
        }
        let mut z = Vec::new();
        self.out.apply(&s, n, &mut z);
        let mut k = Vec::new();
        self.skip.apply(&inputs.tasks, n, &mut k);
        z.iter().zip(&k).map(|(a, b)| a + b).collect()
    }

    /// Task probabilities: the softmax of the logits over the reachable tasks (unreachable
    /// tasks get 0).
    pub fn probabilities(&self, inputs: &Inputs) -> Vec<f32> {
        masked_softmax(&self.logits(inputs), &inputs.reachable)
    }
}

/// `Σ a_i·b_i`, in eight lane sums added at the end.
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut lanes = f32x8::ZERO;
    let (ac, bc) = (a.chunks_exact(LANES), b.chunks_exact(LANES));
    let tail: f32 = ac.remainder().iter().zip(bc.remainder()).map(|(x, y)| x * y).sum();
    for (x, y) in ac.zip(bc) {
        let x = f32x8::new(x.try_into().expect("LANES values"));
        lanes += x * f32x8::new(y.try_into().expect("LANES values"));
    }
    lanes.to_array().iter().sum::<f32>() + tail
}

fn relu(x: &mut [f32]) {
    x.iter_mut().for_each(|v| *v = v.max(0.0));
}

/// Attention pooling: softmax over the rows of `e·q`, then the weighted mean of the rows.
fn pool(query: &Dense, e: &[f32], rows: usize, h: usize) -> Vec<f32> {
    let mut scores = Vec::new();
    query.apply(e, rows, &mut scores);
    let weights = masked_softmax(&scores, &vec![true; rows]);
    let mut g = vec![0.0f32; h];
    for (row, w) in e.chunks(h).zip(&weights) {
        for (gj, v) in g.iter_mut().zip(row) {
            *gj += w * v;
        }
    }
    g
}

/// Softmax of `z` over the entries where `keep` is true; 0 elsewhere.
pub fn masked_softmax(z: &[f32], keep: &[bool]) -> Vec<f32> {
    let max =
        z.iter().zip(keep).filter(|(_, k)| **k).map(|(v, _)| *v).fold(f32::NEG_INFINITY, f32::max);
    let e: Vec<f32> =
        z.iter().zip(keep).map(|(v, k)| if *k { (v - max).exp() } else { 0.0 }).collect();
    let sum: f32 = e.iter().sum();
    e.iter().map(|v| v / sum).collect()
}
