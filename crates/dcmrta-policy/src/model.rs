//! [`OnnxPolicy`]: a policy over an ONNX model run by tract, and [`ModelError`], everything that
//! can be wrong with model bytes.
//!
//! Loading is parse, don't validate: [`OnnxPolicy::from_bytes`] checks the model's interface
//! against [`crate::onnx`]'s (input names, element types, ranks, feature widths, symbolic
//! `N` and `M`, the `logits` output, the metadata), lets tract type and optimise it once, and
//! runs it on a 1-task, 1-robot probe. A policy that exists therefore runs; what remains
//! possible at decision time is only tract failing on a shape, reported as an error.
//!
//! The model may come from elsewhere (a PyTorch export, say) as long as it has the interface;
//! the `dcmrta.*` metadata is then optional. Unreachable tasks are masked after inference: the
//! policy reads `logits` and applies [`masked_softmax`] with the request's reachability mask.

use std::collections::BTreeMap;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::{Arc, Mutex};

use dcmrta_alloc::{AllocationRequest, Choice, Policy, PolicyError};
use prost::Message;
use rand::RngCore;
use thiserror::Error;
use tract_onnx::pb::tensor_proto::DataType;
use tract_onnx::pb::tensor_shape_proto::dimension;
use tract_onnx::pb::type_proto::Value as TypeValue;
use tract_onnx::pb::{ModelProto, ValueInfoProto};
use tract_onnx::prelude::{
    Framework, InferenceModelExt, IntoRunnable, TValue, TVec, Tensor, TypedSimplePlan,
    TypedSimpleState, tvec,
};

use crate::card::Card;
use crate::features::{FREE_FEATURES, Inputs, ROBOT_FEATURES, TASK_FEATURES};
use crate::net::{Network, masked_softmax};
use crate::onnx::{
    FORMAT_VERSION, INPUT_FREE, INPUT_ROBOTS, INPUT_TASKS, META_CARD, META_FORMAT, META_HIDDEN,
    OUTPUT_LOGITS,
};

/// What can be wrong with a model, its card or its golden file.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ModelError {
    /// The bytes are not an ONNX model.
    #[error("not an ONNX model: {0}")]
    NotOnnx(String),
    /// A required graph input is missing.
    #[error("the model has no input '{name}' (its inputs: {found})")]
    MissingInput {
        /// The input expected.
        name: &'static str,
        /// The inputs the model has, comma-separated.
        found: String,
    },
    /// The graph has an input the policy cannot feed.
    #[error("unexpected input '{0}' (expected tasks, robots and free)")]
    UnexpectedInput(String),
    /// An input or output is not what the interface says.
    #[error("input '{name}' {problem}")]
    Input {
        /// The input.
        name: &'static str,
        /// What is wrong, as a phrase (`has 6 features, expected 7`).
        problem: String,
    },
    /// The `logits` output is missing.
    #[error("the model has no output 'logits' (its outputs: {0})")]
    MissingOutput(String),
    /// The `dcmrta.*` metadata is unreadable or inconsistent.
    #[error("bad model metadata: {0}")]
    Metadata(String),
    /// A card is not valid JSON of a [`Card`].
    #[error("invalid card: {0}")]
    Card(String),
    /// A network to export is inconsistent.
    #[error("invalid network: {0}")]
    InvalidNetwork(String),
    /// tract could not type or optimise the model.
    #[error("tract cannot load the model: {0}")]
    Tract(String),
    /// The model loads but fails on (or answers nonsense to) the 1-task, 1-robot probe.
    #[error("the model fails on a 1-task, 1-robot probe: {0}")]
    Probe(String),
    /// Inference failed at decision time.
    #[error("inference failed: {0}")]
    Inference(String),
    /// A golden file is unreadable or does not fit the model.
    #[error("invalid golden file: {0}")]
    Golden(String),
}

impl From<ModelError> for PolicyError {
    fn from(e: ModelError) -> Self {
        PolicyError::Failed(e.to_string())
    }
}

/// Which of the three feature matrices a plan input takes.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Slot {
    Tasks,
    Robots,
    Free,
}

/// A greedy policy over an ONNX model run by tract: the reachable task of highest
/// probability. Cheap to clone (the optimised plan is shared).
#[derive(Debug, Clone)]
pub struct OnnxPolicy {
    name: String,
    plan: Arc<TypedSimplePlan>,
    /// The feature matrix each plan input takes, in plan input order.
    slots: [Slot; 3],
    format_version: Option<u32>,
    hidden: Option<usize>,
    card: Option<Card>,
    metadata: BTreeMap<String, String>,
    /// The network, when the model is exactly dcmrta's export of one
    /// ([`crate::onnx::network_of`]): decisions then run its plain-Rust forward, which computes
    /// the same graph without tract's per-node overhead (tract still loads and probes the
    /// model, and [`OnnxPolicy::tract_logits`] runs it).
    native: Option<Arc<Network>>,
    /// Idle run states of the plan, reused across decisions: spawning a state per run
    /// allocates per node. A state holds no result between runs (tract resets it at the end
    /// of each), so reuse cannot change a decision; it is a cache, not per-run state.
    states: Arc<Mutex<Vec<TypedSimpleState>>>,
}

impl OnnxPolicy {
    /// Loads, validates and optimises the ONNX model `bytes` as the policy `name`.
    ///
    /// Never panics on bad bytes: a panic inside tract while loading is caught and reported
    /// as [`ModelError::Tract`], since tract's loaders are not written against hostile input.
    pub fn from_bytes(name: &str, bytes: &[u8]) -> Result<OnnxPolicy, ModelError> {
        if bytes.is_empty() {
            return Err(ModelError::NotOnnx("no bytes".into()));
        }
        let proto = ModelProto::decode(bytes).map_err(|e| ModelError::NotOnnx(e.to_string()))?;
        let metadata: BTreeMap<String, String> =
            proto.metadata_props.iter().map(|e| (e.key.clone(), e.value.clone())).collect();
        let (format_version, hidden, card) = read_metadata(&metadata)?;
        check_interface(&proto)?;
        let (plan, slots) = catch_unwind(AssertUnwindSafe(|| optimise(&proto)))
            .unwrap_or_else(|panic| Err(ModelError::Tract(panic_message(&panic))))?;
        let policy = OnnxPolicy {
            name: name.into(),
            plan,
            slots,
            format_version,
            hidden,
            card,
            metadata,
            native: crate::onnx::network_of(&proto).map(Arc::new),
            states: Arc::default(),
        };
        policy.probe()?;
        Ok(policy)
    }

    /// The export format version ([`crate::onnx::META_FORMAT`]), if the model says.
    pub fn format_version(&self) -> Option<u32> {
        self.format_version
    }

    /// The hidden width ([`crate::onnx::META_HIDDEN`]), if the model says.
    pub fn hidden(&self) -> Option<usize> {
        self.hidden
    }

    /// The card stored in the model ([`crate::onnx::META_CARD`]), if any.
    pub fn card(&self) -> Option<&Card> {
        self.card.as_ref()
    }

    /// The card's version, if the model has a card.
    pub fn version(&self) -> Option<&str> {
        self.card.as_ref().map(|c| c.version.as_str())
    }

    /// All of the model's `metadata_props`.
    pub fn metadata(&self) -> &BTreeMap<String, String> {
        &self.metadata
    }

    /// What runs this policy's decisions: `native` for a model that is dcmrta's export of a
    /// network (its plain-Rust forward), `tract` for any other.
    pub fn runtime(&self) -> &'static str {
        if self.native.is_some() { "native" } else { "tract" }
    }

    /// The logit of every task, from the model, by [`OnnxPolicy::runtime`].
    pub fn logits(&self, inputs: &Inputs) -> Result<Vec<f32>, ModelError> {
        match &self.native {
            Some(net) => {
                // What tract's shape check would refuse, refused before the forward indexes.
                if inputs.tasks.len() != inputs.n() * TASK_FEATURES
                    || !inputs.robots.len().is_multiple_of(ROBOT_FEATURES)
                {
                    return Err(ModelError::Inference(format!(
                        "{} task values for {} tasks and {} robot values do not fit [N, {TASK_FEATURES}] and [M, {ROBOT_FEATURES}]",
                        inputs.tasks.len(),
                        inputs.n(),
                        inputs.robots.len()
                    )));
                }
                Ok(net.logits(inputs))
            }
            None => self.tract_logits(inputs),
        }
    }

    /// The logit of every task, run by tract whatever the runtime.
    pub fn tract_logits(&self, inputs: &Inputs) -> Result<Vec<f32>, ModelError> {
        let (n, m) = (inputs.n(), inputs.m());
        let fail = |e: tract_onnx::prelude::TractError| ModelError::Inference(format!("{e:#}"));
        let mut values: TVec<TValue> = tvec![];
        for slot in self.slots {
            let tensor = match slot {
                Slot::Tasks => Tensor::from_shape(&[n, TASK_FEATURES], &inputs.tasks),
                Slot::Robots => Tensor::from_shape(&[m, ROBOT_FEATURES], &inputs.robots),
                Slot::Free => Tensor::from_shape(&[1, FREE_FEATURES], &inputs.free),
            }
            .map_err(fail)?;
            values.push(tensor.into());
        }
        // A poisoned pool only means another thread panicked mid-run: its state was dropped
        // with it, the idle ones are intact.
        let idle = self.states.lock().unwrap_or_else(|p| p.into_inner()).pop();
        let mut state = match idle {
            Some(state) => state,
            None => self.plan.spawn().map_err(fail)?,
        };
        // A state whose run failed is dropped rather than returned to the pool.
        let outputs = state.run(values).map_err(fail)?;
        self.states.lock().unwrap_or_else(|p| p.into_inner()).push(state);
        let logits = outputs
            .first()
            .ok_or_else(|| ModelError::Inference("the plan has no output".into()))?
            .to_plain_array_view::<f32>()
            .map_err(fail)?;
        if logits.len() != n {
            return Err(ModelError::Inference(format!(
                "'logits' has shape {:?} for {n} tasks, expected [{n}, 1]",
                logits.shape()
            )));
        }
        Ok(logits.iter().copied().collect())
    }

    /// Task probabilities: the softmax of the model's logits over the reachable tasks
    /// (unreachable tasks get 0), as [`crate::Network::probabilities`] computes them.
    pub fn probabilities(&self, inputs: &Inputs) -> Result<Vec<f32>, ModelError> {
        Ok(masked_softmax(&self.logits(inputs)?, &inputs.reachable))
    }

    /// Runs a 1-task, 1-robot input through tract: the model must answer one finite logit.
    fn probe(&self) -> Result<(), ModelError> {
        let inputs = Inputs {
            tasks: vec![0.5; TASK_FEATURES],
            robots: vec![0.5; ROBOT_FEATURES],
            free: [0.5, 0.5, 0.0],
            reachable: vec![true],
        };
        let logits = catch_unwind(AssertUnwindSafe(|| self.tract_logits(&inputs)))
            .unwrap_or_else(|panic| Err(ModelError::Inference(panic_message(&panic))))
            .map_err(|e| ModelError::Probe(e.to_string()))?;
        if !logits[0].is_finite() {
            return Err(ModelError::Probe(format!("the logit is {}", logits[0])));
        }
        Ok(())
    }
}

impl Policy for OnnxPolicy {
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
        crate::choose_learned(request, stop, |inputs| Ok(self.probabilities(inputs)?))
    }

    /// As the plain network's, with the width of the network that runs: a recognised export's
    /// own (whatever its metadata says), else the metadata's; a model with neither is costed
    /// as the widest shipped one (64). A model tract runs counts fewer multiply-adds to a step
    /// ([`crate::features::TRACT_MACS_PER_STEP`]): tract is slower per multiply-add.
    fn cost(&self, robots: usize, tasks: usize) -> u64 {
        let (hidden, per_step) = match &self.native {
            Some(net) => (net.hidden, crate::features::NATIVE_MACS_PER_STEP),
            None => (self.hidden.unwrap_or(64), crate::features::TRACT_MACS_PER_STEP),
        };
        crate::learned_cost(hidden, robots, tasks, per_step)
    }
}

type Metadata = (Option<u32>, Option<usize>, Option<Card>);

/// The `dcmrta.*` metadata: each entry is optional, but a present one must be readable.
fn read_metadata(metadata: &BTreeMap<String, String>) -> Result<Metadata, ModelError> {
    let bad = |key: &str, value: &str| {
        ModelError::Metadata(format!("{key} is '{value}', expected a positive integer"))
    };
    let format_version = match metadata.get(META_FORMAT) {
        None => None,
        Some(v) => {
            let version: u32 = v.trim().parse().map_err(|_| bad(META_FORMAT, v))?;
            if version != FORMAT_VERSION {
                return Err(ModelError::Metadata(format!(
                    "format version {version} is not supported (this build reads {FORMAT_VERSION})"
                )));
            }
            Some(version)
        }
    };
    let hidden = match metadata.get(META_HIDDEN) {
        None => None,
        Some(v) => Some(
            v.trim().parse().ok().filter(|&h: &usize| h > 0).ok_or_else(|| bad(META_HIDDEN, v))?,
        ),
    };
    let card = metadata.get(META_CARD).map(|text| Card::from_json(text)).transpose()?;
    if let (Some(card), Some(h)) = (&card, hidden)
        && card.hidden != h
    {
        return Err(ModelError::Metadata(format!(
            "the card says hidden width {}, {META_HIDDEN} says {h}",
            card.hidden
        )));
    }
    Ok((format_version, hidden, card))
}

/// Checks the graph's inputs and outputs against the interface of [`crate::onnx`].
fn check_interface(proto: &ModelProto) -> Result<(), ModelError> {
    let graph =
        proto.graph.as_ref().ok_or_else(|| ModelError::NotOnnx("it has no graph".into()))?;
    if graph.node.is_empty() {
        return Err(ModelError::NotOnnx("its graph has no nodes".into()));
    }
    // Older exporters also list every initializer as a graph input; those are not fed.
    let inputs: Vec<&ValueInfoProto> = graph
        .input
        .iter()
        .filter(|i| !graph.initializer.iter().any(|t| t.name == i.name))
        .collect();
    let names = |list: &[&ValueInfoProto]| {
        let names: Vec<&str> = list.iter().map(|i| i.name.as_str()).collect();
        if names.is_empty() { "none".to_string() } else { names.join(", ") }
    };
    for (name, features, rows_symbolic) in [
        (INPUT_TASKS, TASK_FEATURES, true),
        (INPUT_ROBOTS, ROBOT_FEATURES, true),
        (INPUT_FREE, FREE_FEATURES, false),
    ] {
        let info = inputs
            .iter()
            .find(|i| i.name == name)
            .ok_or_else(|| ModelError::MissingInput { name, found: names(&inputs) })?;
        check_input(name, info, features, rows_symbolic)?;
    }
    // After the missing ones: a renamed input is then reported as missing, which names both.
    for input in &inputs {
        if ![INPUT_TASKS, INPUT_ROBOTS, INPUT_FREE].contains(&input.name.as_str()) {
            return Err(ModelError::UnexpectedInput(input.name.clone()));
        }
    }
    if !graph.output.iter().any(|o| o.name == OUTPUT_LOGITS) {
        let outputs: Vec<&ValueInfoProto> = graph.output.iter().collect();
        return Err(ModelError::MissingOutput(names(&outputs)));
    }
    Ok(())
}

/// Checks one input: float, rank 2, `features` columns, and rows that may vary (`N`, `M`) or,
/// for `free`, one row.
fn check_input(
    name: &'static str,
    info: &ValueInfoProto,
    features: usize,
    rows_symbolic: bool,
) -> Result<(), ModelError> {
    let problem = |problem: String| ModelError::Input { name, problem };
    let Some(TypeValue::TensorType(tensor)) = info.r#type.as_ref().and_then(|t| t.value.as_ref())
    else {
        return Err(problem("is not a tensor".into()));
    };
    if tensor.elem_type != DataType::Float as i32 {
        let found = DataType::try_from(tensor.elem_type)
            .map(|t| t.as_str_name().to_string())
            .unwrap_or_else(|_| format!("#{}", tensor.elem_type));
        return Err(problem(format!("has element type {found}, expected FLOAT")));
    }
    let Some(shape) = &tensor.shape else {
        return Err(problem("has no shape".into()));
    };
    if shape.dim.len() != 2 {
        return Err(problem(format!("has rank {}, expected 2", shape.dim.len())));
    }
    match &shape.dim[1].value {
        Some(dimension::Value::DimValue(v)) if *v == features as i64 => {}
        Some(dimension::Value::DimValue(v)) => {
            return Err(problem(format!("has {v} features, expected {features}")));
        }
        Some(dimension::Value::DimParam(p)) => {
            return Err(problem(format!("has '{p}' features, expected {features}")));
        }
        None => {
            return Err(problem(format!("has an unknown number of features, expected {features}")));
        }
    }
    match (&shape.dim[0].value, rows_symbolic) {
        (Some(dimension::Value::DimValue(v)), true) => {
            Err(problem(format!("has a fixed number of rows ({v}), expected a symbolic dimension")))
        }
        (Some(dimension::Value::DimValue(v)), false) if *v != 1 => {
            Err(problem(format!("has {v} rows, expected 1")))
        }
        _ => Ok(()),
    }
}

/// Types and optimises the model with symbolic `N` and `M`, keeping only the `logits` output
/// (tract then drops the graph's own softmax). Returns the plan and its input slots.
fn optimise(proto: &ModelProto) -> Result<(Arc<TypedSimplePlan>, [Slot; 3]), ModelError> {
    let tract = |e: tract_onnx::prelude::TractError| ModelError::Tract(format!("{e:#}"));
    let mut model = tract_onnx::onnx().model_for_proto_model(proto).map_err(tract)?;
    model.select_outputs_by_name([OUTPUT_LOGITS]).map_err(tract)?;
    let model = model.into_optimized().map_err(tract)?;
    let mut slots = [Slot::Tasks; 3];
    let outlets = model.input_outlets().map_err(tract)?;
    if outlets.len() != 3 {
        return Err(ModelError::Tract(format!(
            "{} inputs after typing, expected 3",
            outlets.len()
        )));
    }
    for (slot, outlet) in slots.iter_mut().zip(outlets) {
        *slot = match model.node(outlet.node).name.as_str() {
            INPUT_TASKS => Slot::Tasks,
            INPUT_ROBOTS => Slot::Robots,
            INPUT_FREE => Slot::Free,
            other => return Err(ModelError::UnexpectedInput(other.into())),
        };
    }
    let plan = model.into_runnable().map_err(tract)?;
    Ok((plan, slots))
}

fn panic_message(panic: &Box<dyn std::any::Any + Send>) -> String {
    let text = panic
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into());
    format!("tract panicked: {text}")
}
