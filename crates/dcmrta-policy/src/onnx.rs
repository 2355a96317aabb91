//! Export of a [`Network`] to ONNX, written by hand through the protobuf types of
//! `tract_onnx::pb` (no Python, no exporter framework).
//!
//! The graph is the computation of [`crate::net`]'s module doc, node for node, in ONNX opset
//! [`OPSET`] (IR version [`IR_VERSION`]):
//!
//! | name | type | shape | |
//! | --- | --- | --- | --- |
//! | `tasks` | float | `[N, TASK_FEATURES]` | input, [`crate::features`] per task |
//! | `robots` | float | `[M, ROBOT_FEATURES]` | input, per robot (the free one included) |
//! | `free` | float | `[1, FREE_FEATURES]` | input, the free robot |
//! | `logits` | float | `[N, 1]` | output, one logit per task |
//! | `probabilities` | float | `[N, 1]` | output, softmax of the logits over all `N` tasks |
//!
//! (`TASK_FEATURES` and the others are [`crate::features`]' constants.) `N` and `M` are
//! symbolic dimensions of those names. The outputs keep the column shape
//! `[N, 1]` of the matrix products that produce them: a squeeze would only add a node.
//!
//! Masking of unreachable tasks is *not* in the graph: `probabilities` is the unmasked
//! softmax, and a policy takes `logits` and applies [`crate::net::masked_softmax`] with its
//! reachability mask. Keeping `−∞` out of the graph keeps every value finite, and the mask
//! needs no fourth (boolean) input that other runtimes handle unevenly.
//!
//! Every parameter is an initializer named after its layer in [`Network::layers`]:
//! `task1.weight` (`[inputs, outputs]`, row-major, as stored), `task1.bias` (`[outputs]`;
//! absent for layers without bias). The model's `metadata_props` make one `.onnx` file
//! self-describing: [`META_FORMAT`] (this export format, [`FORMAT_VERSION`]), [`META_HIDDEN`]
//! (the hidden width) and, when given, [`META_CARD`] (the policy's [`Card`] as JSON).

use prost::Message;
use tract_onnx::pb::attribute_proto::AttributeType;
use tract_onnx::pb::tensor_proto::DataType;
use tract_onnx::pb::tensor_shape_proto::{Dimension, dimension};
use tract_onnx::pb::type_proto::{Tensor as TensorType, Value as TypeValue};
use tract_onnx::pb::{
    AttributeProto, GraphProto, ModelProto, NodeProto, OperatorSetIdProto, StringStringEntryProto,
    TensorProto, TensorShapeProto, TypeProto, ValueInfoProto,
};

use crate::card::Card;
use crate::features::{FREE_FEATURES, ROBOT_FEATURES, TASK_FEATURES};
use crate::model::ModelError;
use crate::net::{Dense, Network};

/// The ONNX operator set the graph is written in.
pub const OPSET: i64 = 13;
/// The ONNX IR version that goes with [`OPSET`].
pub const IR_VERSION: i64 = 7;
/// The version of this export format (graph interface and metadata keys). A loader refuses
/// models of another version rather than misreading them.
pub const FORMAT_VERSION: u32 = 1;

/// Metadata key of the export format version.
pub const META_FORMAT: &str = "dcmrta.format_version";
/// Metadata key of the hidden width.
pub const META_HIDDEN: &str = "dcmrta.hidden";
/// Metadata key of the policy card (JSON).
pub const META_CARD: &str = "dcmrta.card";

/// Name of the task feature input.
pub const INPUT_TASKS: &str = "tasks";
/// Name of the robot feature input.
pub const INPUT_ROBOTS: &str = "robots";
/// Name of the free-robot input.
pub const INPUT_FREE: &str = "free";
/// Name of the logits output.
pub const OUTPUT_LOGITS: &str = "logits";
/// Name of the (unmasked) probabilities output.
pub const OUTPUT_PROBABILITIES: &str = "probabilities";

/// The network as ONNX model bytes, with `card` (if any) in the metadata.
///
/// Fails if the network is inconsistent ([`Network::validate`]) or the card's hidden width
/// differs from the network's.
pub fn export(net: &Network, card: Option<&Card>) -> Result<Vec<u8>, ModelError> {
    net.validate().map_err(ModelError::InvalidNetwork)?;
    if let Some(card) = card
        && card.hidden != net.hidden
    {
        return Err(ModelError::Metadata(format!(
            "the card says hidden width {}, the network has {}",
            card.hidden, net.hidden
        )));
    }
    Ok(model_proto(net, card).encode_to_vec())
}

/// The network whose export `proto`'s graph is, if it is one: the layers are read back from
/// the initializers named after them, and the graph must equal, node for node and value for
/// value, the graph [`export`] writes for those layers. Any other graph (another exporter's,
/// weights stored as raw bytes, an extra node) gives `None`.
///
/// A policy uses this to run a model it recognises with [`Network::logits`] (the same
/// computation, without an interpreter's per-node overhead) and leaves every other model to
/// tract.
pub fn network_of(proto: &ModelProto) -> Option<Network> {
    let graph = proto.graph.as_ref()?;
    let layer = |name: &str, bias: bool| -> Option<Dense> {
        let find = |key: String| graph.initializer.iter().find(|t| t.name == key);
        let w = find(format!("{name}.weight"))?;
        let [inputs, outputs] = w.dims[..] else { return None };
        let (inputs, outputs) = (usize::try_from(inputs).ok()?, usize::try_from(outputs).ok()?);
        let bias = if bias { find(format!("{name}.bias"))?.float_data.clone() } else { Vec::new() };
        Some(Dense { inputs, outputs, weight: w.float_data.clone(), bias })
    };
    let hidden = layer("task2", true)?.inputs;
    let net = Network {
        hidden,
        task1: layer("task1", true)?,
        task2: layer("task2", true)?,
        robot1: layer("robot1", true)?,
        robot2: layer("robot2", true)?,
        task_query: layer("task_query", false)?,
        robot_query: layer("robot_query", false)?,
        free: layer("free", true)?,
        context: layer("context", true)?,
        score: layer("score", true)?,
        out: layer("out", true)?,
        skip: layer("skip", false)?,
    };
    net.validate().ok()?;
    let ours = model_proto(&net, None).graph?;
    (ours.node == graph.node
        && ours.initializer == graph.initializer
        && ours.input == graph.input
        && ours.output == graph.output)
        .then_some(net)
}

/// The ONNX model of `net` (which must be valid).
fn model_proto(net: &Network, card: Option<&Card>) -> ModelProto {
    let mut g = GraphBuilder::default();
    let e_t = g.mlp("task1", &net.task1, "task2", &net.task2, INPUT_TASKS);
    let e_r = g.mlp("robot1", &net.robot1, "robot2", &net.robot2, INPUT_ROBOTS);
    let g_t = g.pool("task_query", &net.task_query, &e_t);
    let g_r = g.pool("robot_query", &net.robot_query, &e_r);
    let f = g.dense("free", &net.free, INPUT_FREE);
    let f = g.relu("free", &f);
    let ctx_in = g.node("Concat", "context.concat", &[&g_t, &g_r, &f], vec![int_attr("axis", 1)]);
    let ctx = g.dense("context", &net.context, &ctx_in);
    let s = g.dense("score", &net.score, &e_t);
    let s = g.node("Add", "score.context", &[&s, &ctx], vec![]);
    let s = g.relu("score", &s);
    let z = g.dense("out", &net.out, &s);
    let k = g.dense("skip", &net.skip, INPUT_TASKS);
    let logits = g.node("Add", OUTPUT_LOGITS, &[&z, &k], vec![]);
    g.node("Softmax", OUTPUT_PROBABILITIES, &[&logits], vec![int_attr("axis", 0)]);

    let n = || Dim::Symbol("N");
    let graph = GraphProto {
        name: "dcmrta_policy".into(),
        node: g.nodes,
        initializer: g.initializers,
        input: vec![
            value_info(INPUT_TASKS, &[n(), Dim::Fixed(TASK_FEATURES)]),
            value_info(INPUT_ROBOTS, &[Dim::Symbol("M"), Dim::Fixed(ROBOT_FEATURES)]),
            value_info(INPUT_FREE, &[Dim::Fixed(1), Dim::Fixed(FREE_FEATURES)]),
        ],
        output: vec![
            value_info(OUTPUT_LOGITS, &[n(), Dim::Fixed(1)]),
            value_info(OUTPUT_PROBABILITIES, &[n(), Dim::Fixed(1)]),
        ],
        ..Default::default()
    };
    let mut metadata = vec![
        entry(META_FORMAT, FORMAT_VERSION.to_string()),
        entry(META_HIDDEN, net.hidden.to_string()),
    ];
    if let Some(card) = card {
        metadata.push(entry(META_CARD, card.to_json()));
    }
    ModelProto {
        ir_version: IR_VERSION,
        opset_import: vec![OperatorSetIdProto { domain: String::new(), version: OPSET }],
        producer_name: "dcmrta".into(),
        producer_version: env!("CARGO_PKG_VERSION").into(),
        doc_string: "DC-MRTA task allocation policy: per-task logits of the attention network"
            .into(),
        graph: Some(graph),
        metadata_props: metadata,
        ..Default::default()
    }
}

/// Nodes and initializers in the order they are added (already topological).
#[derive(Default)]
struct GraphBuilder {
    nodes: Vec<NodeProto>,
    initializers: Vec<TensorProto>,
}

impl GraphBuilder {
    /// Adds node `op` whose single output (and node name) is `output`; returns `output`.
    fn node(
        &mut self,
        op: &str,
        output: &str,
        inputs: &[&str],
        attribute: Vec<AttributeProto>,
    ) -> String {
        self.nodes.push(NodeProto {
            input: inputs.iter().map(|s| s.to_string()).collect(),
            output: vec![output.into()],
            name: output.into(),
            op_type: op.into(),
            attribute,
            ..Default::default()
        });
        output.into()
    }

    fn initializer(&mut self, name: String, dims: &[usize], values: &[f32]) -> String {
        self.initializers.push(TensorProto {
            dims: dims.iter().map(|&d| d as i64).collect(),
            data_type: DataType::Float as i32,
            float_data: values.to_vec(),
            name: name.clone(),
            ..Default::default()
        });
        name
    }

    /// `x·W + b` with the layer's parameters as initializers `{name}.weight`, `{name}.bias`.
    fn dense(&mut self, name: &str, layer: &Dense, x: &str) -> String {
        let w = self.initializer(
            format!("{name}.weight"),
            &[layer.inputs, layer.outputs],
            &layer.weight,
        );
        let y = self.node("MatMul", &format!("{name}.matmul"), &[x, &w], vec![]);
        if layer.bias.is_empty() {
            return y;
        }
        let b = self.initializer(format!("{name}.bias"), &[layer.outputs], &layer.bias);
        self.node("Add", &format!("{name}.add"), &[&y, &b], vec![])
    }

    fn relu(&mut self, name: &str, x: &str) -> String {
        self.node("Relu", &format!("{name}.relu"), &[x], vec![])
    }

    /// Two dense layers, each followed by a ReLU.
    fn mlp(&mut self, n1: &str, l1: &Dense, n2: &str, l2: &Dense, x: &str) -> String {
        let a = self.dense(n1, l1, x);
        let a = self.relu(n1, &a);
        let e = self.dense(n2, l2, &a);
        self.relu(n2, &e)
    }

    /// Attention pooling of the rows of `e` (`[rows, H]`): `softmax_rows(e·q)ᵀ·e`, `[1, H]`.
    fn pool(&mut self, name: &str, query: &Dense, e: &str) -> String {
        let scores = self.dense(name, query, e);
        let a =
            self.node("Softmax", &format!("{name}.softmax"), &[&scores], vec![int_attr("axis", 0)]);
        let at = self.node(
            "Transpose",
            &format!("{name}.transpose"),
            &[&a],
            vec![ints_attr("perm", &[1, 0])],
        );
        self.node("MatMul", &format!("{name}.pool"), &[&at, e], vec![])
    }
}

/// One dimension of a graph input or output.
enum Dim {
    Fixed(usize),
    Symbol(&'static str),
}

fn value_info(name: &str, dims: &[Dim]) -> ValueInfoProto {
    let dim = dims
        .iter()
        .map(|d| Dimension {
            value: Some(match d {
                Dim::Fixed(v) => dimension::Value::DimValue(*v as i64),
                Dim::Symbol(s) => dimension::Value::DimParam((*s).into()),
            }),
            ..Default::default()
        })
        .collect();
    ValueInfoProto {
        name: name.into(),
        r#type: Some(TypeProto {
            value: Some(TypeValue::TensorType(TensorType {
                elem_type: DataType::Float as i32,
                shape: Some(TensorShapeProto { dim }),
            })),
            ..Default::default()
        }),
        ..Default::default()
    }
}

fn int_attr(name: &str, i: i64) -> AttributeProto {
    AttributeProto { name: name.into(), r#type: AttributeType::Int as i32, i, ..Default::default() }
}

fn ints_attr(name: &str, ints: &[i64]) -> AttributeProto {
    AttributeProto {
        name: name.into(),
        r#type: AttributeType::Ints as i32,
        ints: ints.to_vec(),
        ..Default::default()
    }
}

fn entry(key: &str, value: String) -> StringStringEntryProto {
    StringStringEntryProto { key: key.into(), value }
}
