//! Golden input/output pairs: a shipped model's check that the runtime still computes what the
//! trainer computed.
//!
//! [`golden`] runs the plain-Rust reference forward of a [`Network`] on a few seeded inputs
//! (including one task and one robot, and some unreachable tasks) and records logits and
//! masked probabilities; [`Golden::to_json`] is what ships as `<name>.golden.json` next to
//! `<name>.onnx`. [`check_golden`] runs an [`OnnxPolicy`] on the same inputs and returns the
//! largest absolute difference, to compare with [`GOLDEN_TOLERANCE`].

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use serde::{Deserialize, Serialize};

use crate::features::{FREE_FEATURES, Inputs, ROBOT_FEATURES, TASK_FEATURES};
use crate::model::{ModelError, OnnxPolicy};
use crate::net::{Network, masked_softmax};

/// How far a runtime may drift from the reference forward on a golden case.
pub const GOLDEN_TOLERANCE: f32 = 1e-5;

/// `(N, M)` of the cases [`golden`] writes: the smallest input, a typical queue, a big fleet.
pub const GOLDEN_SIZES: [(usize, usize); 4] = [(1, 1), (3, 5), (10, 100), (64, 200)];

/// One input and the reference outputs for it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GoldenCase {
    /// `[N, TASK_FEATURES]`, row-major.
    pub tasks: Vec<f32>,
    /// `[M, 3]`, row-major.
    pub robots: Vec<f32>,
    /// `[3]`.
    pub free: [f32; FREE_FEATURES],
    /// `[N]`.
    pub reachable: Vec<bool>,
    /// The reference logits, `[N]`.
    pub logits: Vec<f32>,
    /// The reference masked probabilities, `[N]`.
    pub probabilities: Vec<f32>,
}

impl GoldenCase {
    /// The case's inputs.
    pub fn inputs(&self) -> Inputs {
        Inputs {
            tasks: self.tasks.clone(),
            robots: self.robots.clone(),
            free: self.free,
            reachable: self.reachable.clone(),
        }
    }

    /// Checks that the lengths agree with each other.
    fn check(&self, i: usize) -> Result<(), ModelError> {
        let n = self.reachable.len();
        let ok = n > 0
            && self.tasks.len() == n * TASK_FEATURES
            && self.robots.len().is_multiple_of(ROBOT_FEATURES)
            && !self.robots.is_empty()
            && self.logits.len() == n
            && self.probabilities.len() == n;
        if ok {
            Ok(())
        } else {
            Err(ModelError::Golden(format!(
                "case {i}: {} reachable flags, {} task values, {} robot values, {} logits and {} probabilities do not fit together",
                n,
                self.tasks.len(),
                self.robots.len(),
                self.logits.len(),
                self.probabilities.len()
            )))
        }
    }
}

/// A golden file: cases for one network.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Golden {
    /// Hidden width of the network that produced it.
    pub hidden: usize,
    /// The cases.
    pub cases: Vec<GoldenCase>,
}

impl Golden {
    /// Parses a golden file.
    pub fn from_json(text: &str) -> Result<Golden, ModelError> {
        let golden: Golden =
            serde_json::from_str(text).map_err(|e| ModelError::Golden(e.to_string()))?;
        if golden.cases.is_empty() {
            return Err(ModelError::Golden("no cases".into()));
        }
        for (i, case) in golden.cases.iter().enumerate() {
            case.check(i)?;
        }
        Ok(golden)
    }

    /// The golden file as JSON (compact: it is data, and shipped).
    pub fn to_json(&self) -> String {
        // Numbers and booleans only: serialising cannot fail (the values are finite).
        serde_json::to_string(self).expect("a golden file serialises")
    }
}

/// Seeded inputs with `n` tasks and `m` robots, feature values in the ranges [`crate::encode`]
/// produces: positions in `[0, 1]`; `k`, `l`, `c` in `[0, 1.5]`; any further task feature (the
/// look-ahead advantage) in `[−1, 0]`; the free robot's third value `ln(M) / 10`. About one
/// task in five is unreachable (`k = c = 2`, further features `−2`), never all of them.
pub fn random_inputs(n: usize, m: usize, seed: u64) -> Inputs {
    const { assert!(TASK_FEATURES >= 7, "positions, k, l and c come first") };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut tasks = Vec::with_capacity(n * TASK_FEATURES);
    let mut reachable = Vec::with_capacity(n);
    for i in 0..n {
        let r = i == 0 || rng.random_range(0.0..1.0) > 0.2;
        let row: [f32; TASK_FEATURES] = std::array::from_fn(|f| match f {
            0..4 => rng.random_range(0.0..1.0),
            4 | 6 if !r => 2.0,
            4..7 => rng.random_range(0.0..1.5),
            _ if !r => -2.0,
            _ => rng.random_range(-1.0..0.0),
        });
        tasks.extend(row);
        reachable.push(r);
    }
    // Move the always-reachable task to a random place, so it is not always the first.
    if n > 1 {
        let j = rng.random_range(0..n);
        reachable.swap(0, j);
        for f in 0..TASK_FEATURES {
            tasks.swap(f, j * TASK_FEATURES + f);
        }
    }
    let mut robots = Vec::with_capacity(m * ROBOT_FEATURES);
    for _ in 0..m {
        robots.extend([
            rng.random_range(0.0..1.0),
            rng.random_range(0.0..1.0),
            rng.random_range(0.0..0.5),
        ]);
    }
    // Robot 0 is the free one.
    robots[2] = 0.0;
    let free = [robots[0], robots[1], (m as f32).ln() / 10.0];
    Inputs { tasks, robots, free, reachable }
}

/// The golden file of `net`: the reference forward on [`GOLDEN_SIZES`] seeded inputs.
pub fn golden(net: &Network, seed: u64) -> Golden {
    let cases = GOLDEN_SIZES
        .iter()
        .enumerate()
        .map(|(i, &(n, m))| {
            let inputs = random_inputs(n, m, seed.wrapping_add(i as u64));
            let logits = net.logits(&inputs);
            let probabilities = net.probabilities(&inputs);
            let Inputs { tasks, robots, free, reachable } = inputs;
            GoldenCase { tasks, robots, free, reachable, logits, probabilities }
        })
        .collect();
    Golden { hidden: net.hidden, cases }
}

/// Runs `policy` on every case of `golden_json` and returns the largest absolute difference
/// from the recorded logits and probabilities (compare with [`GOLDEN_TOLERANCE`]), over both
/// tract's run and the policy's own runtime ([`OnnxPolicy::runtime`]) when that is another.
pub fn check_golden(policy: &OnnxPolicy, golden_json: &str) -> Result<f32, ModelError> {
    let golden = Golden::from_json(golden_json)?;
    if let Some(h) = policy.hidden()
        && h != golden.hidden
    {
        return Err(ModelError::Golden(format!(
            "it is for hidden width {}, the model has {h}",
            golden.hidden
        )));
    }
    let mut worst = 0.0f32;
    for case in &golden.cases {
        let inputs = case.inputs();
        let mut runs = vec![policy.tract_logits(&inputs)?];
        if policy.runtime() != "tract" {
            runs.push(policy.logits(&inputs)?);
        }
        for logits in runs {
            let probabilities = masked_softmax(&logits, &inputs.reachable);
            let pairs = logits
                .iter()
                .zip(&case.logits)
                .chain(probabilities.iter().zip(&case.probabilities));
            for (a, b) in pairs {
                let d = (a - b).abs();
                // NaN compares false: make it the worst difference rather than hiding it.
                worst = if d.is_nan() { f32::INFINITY } else { worst.max(d) };
            }
        }
    }
    Ok(worst)
}
