//! Tests of the export, the tract policy, cards and golden files, through the public API.

use std::path::Path;

use dcmrta_alloc::{AllocationRequest, Policy, RobotState, Task};
use dcmrta_layout::Cell;
use dcmrta_nav::DistanceOracle;
use prost::Message;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use tract_onnx::pb::tensor_proto::DataType;
use tract_onnx::pb::tensor_shape_proto::dimension;
use tract_onnx::pb::type_proto::Value as TypeValue;
use tract_onnx::pb::{ModelProto, NodeProto};

use crate::features::TASK_FEATURES;
use crate::golden::random_inputs;
use crate::net::masked_softmax;
use crate::onnx::{META_CARD, META_FORMAT, META_HIDDEN};
use crate::{
    Card, Dense, GOLDEN_TOLERANCE, Golden, Init, Inputs, Network, NetworkPolicy, OnnxPolicy,
    check_golden, export, golden,
};

/// A random network whose every layer matters: the skip and output layers are random too.
fn random_network(hidden: usize, seed: u64) -> Network {
    let mut net = Network::init(hidden, Init::Random, seed);
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
    for v in net.skip.weight.iter_mut().chain(&mut net.out.bias).chain(&mut net.task1.bias) {
        *v = rng.random_range(-1.0..1.0);
    }
    net
}

fn load(net: &Network) -> OnnxPolicy {
    OnnxPolicy::from_bytes("test", &export(net, None).unwrap()).unwrap()
}

fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

/// The exported graph, run by tract, reproduces the reference forward for varying N and M;
/// the policy itself runs that forward (the model is recognised as dcmrta's export).
#[test]
fn export_matches_reference_forward() {
    let sizes = [(1, 1), (1, 9), (7, 1), (10, 100), (33, 2), (64, 1000)];
    for (hidden, seed) in [(4, 1), (32, 2), (64, 3)] {
        let net = random_network(hidden, seed);
        let policy = load(&net);
        assert_eq!(policy.runtime(), "native");
        for (i, &(n, m)) in sizes.iter().enumerate() {
            let inputs = random_inputs(n, m, 100 * seed + i as u64);
            let expected = net.logits(&inputs);
            let got = policy.tract_logits(&inputs).unwrap();
            let d = max_abs_diff(&got, &expected);
            assert!(d <= 1e-5, "H={hidden} N={n} M={m}: logits differ by {d}");
            let tract = masked_softmax(&got, &inputs.reachable);
            let d = max_abs_diff(&tract, &net.probabilities(&inputs));
            assert!(d <= 1e-5, "H={hidden} N={n} M={m}: probabilities differ by {d}");
            assert_eq!(policy.logits(&inputs).unwrap(), expected);
        }
    }
}

/// Only a graph that is exactly dcmrta's export runs natively: a node with a doc string,
/// weights stored as raw bytes or an extra node leave the model to tract, which still answers
/// what the graph computes.
#[test]
fn other_graphs_run_in_tract() {
    // The network `edited` starts from.
    let net = random_network(4, 9);
    let inputs = random_inputs(5, 7, 21);
    let expected = net.logits(&inputs);
    let renamed = edited(|p| p.graph.as_mut().unwrap().node[0].doc_string = "edited".into());
    let raw = edited(|p| {
        let w = &mut p.graph.as_mut().unwrap().initializer[0];
        w.raw_data = w.float_data.iter().flat_map(|v| v.to_le_bytes()).collect();
        w.float_data.clear();
    });
    for (what, bytes) in [("documented node", renamed), ("raw weights", raw)] {
        let policy = OnnxPolicy::from_bytes("p", &bytes).unwrap();
        assert_eq!(policy.runtime(), "tract", "{what}");
        let d = max_abs_diff(&policy.logits(&inputs).unwrap(), &expected);
        assert!(d <= 1e-5, "{what}: logits differ by {d}");
    }
    // A graph with an extra node (a second Relu on the output) computes something else.
    let extra = edited(|p| {
        let g = p.graph.as_mut().unwrap();
        let last = g.node.iter().position(|n| n.output[0] == "logits").unwrap();
        g.node[last].output[0] = "logits.pre".into();
        g.node[last].name = "logits.pre".into();
        g.node.insert(
            last + 1,
            NodeProto {
                input: vec!["logits.pre".into()],
                output: vec!["logits".into()],
                name: "logits".into(),
                op_type: "Relu".into(),
                ..Default::default()
            },
        );
    });
    let policy = OnnxPolicy::from_bytes("p", &extra).unwrap();
    assert_eq!(policy.runtime(), "tract");
    let relu: Vec<f32> = expected.iter().map(|v| v.max(0.0)).collect();
    assert!(max_abs_diff(&policy.logits(&inputs).unwrap(), &relu) <= 1e-5);
}

/// The graph's own `probabilities` output is the unmasked softmax of its logits.
#[test]
fn graph_probabilities_output_is_the_softmax_of_logits() {
    use tract_onnx::prelude::*;
    let net = random_network(8, 4);
    let bytes = export(&net, None).unwrap();
    let model = tract_onnx::onnx()
        .model_for_read(&mut bytes.as_slice())
        .unwrap()
        .into_optimized()
        .unwrap()
        .into_runnable()
        .unwrap();
    let inputs = random_inputs(6, 4, 9);
    let outputs = model
        .run(tvec![
            Tensor::from_shape(&[6, TASK_FEATURES], &inputs.tasks).unwrap().into(),
            Tensor::from_shape(&[4, 3], &inputs.robots).unwrap().into(),
            Tensor::from_shape(&[1, 3], &inputs.free).unwrap().into(),
        ])
        .unwrap();
    let column = |t: &TValue| {
        assert_eq!(t.shape(), &[6, 1]);
        t.to_plain_array_view::<f32>().unwrap().iter().copied().collect::<Vec<f32>>()
    };
    let (logits, p) = (column(&outputs[0]), column(&outputs[1]));
    assert!(max_abs_diff(&logits, &net.logits(&inputs)) <= 1e-5);
    assert!(max_abs_diff(&p, &masked_softmax(&logits, &[true; 6])) <= 1e-6);
}

#[test]
fn metadata_and_card_travel_in_the_model() {
    let net = random_network(16, 5);
    let card = Card::from_json(
        r#"{"name": "A", "version": "3", "hidden": 16, "layouts": ["A"], "robots": [10, 100],
            "training": {"lr": 0.001}, "seeds": "1..100"}"#,
    )
    .unwrap();
    let policy = OnnxPolicy::from_bytes("dcmrta/A", &export(&net, Some(&card)).unwrap()).unwrap();
    assert_eq!(policy.name(), "dcmrta/A");
    assert_eq!(policy.format_version(), Some(1));
    assert_eq!(policy.hidden(), Some(16));
    assert_eq!(policy.card(), Some(&card));
    assert_eq!(policy.version(), Some("3"));
    assert_eq!(policy.metadata()[META_HIDDEN], "16");

    let plain = OnnxPolicy::from_bytes("plain", &export(&net, None).unwrap()).unwrap();
    assert_eq!((plain.card(), plain.version()), (None, None));

    let wrong = Card { hidden: 8, ..card };
    assert_eq!(
        export(&net, Some(&wrong)).unwrap_err().to_string(),
        "bad model metadata: the card says hidden width 8, the network has 16"
    );
}

#[test]
fn invalid_networks_are_not_exported() {
    let mut net = random_network(4, 6);
    net.score.bias.pop();
    let e = export(&net, None).unwrap_err().to_string();
    assert!(e.starts_with("invalid network: layer score: expected [4, 4] with 4 biases"), "{e}");
    let mut net = random_network(4, 6);
    net.out.weight[0] = f32::NAN;
    assert_eq!(
        export(&net, None).unwrap_err().to_string(),
        "invalid network: layer out holds a non-finite value"
    );
}

/// A distance oracle on an open plane where every cell with `x >= 8` is cut off.
struct Cut;

impl DistanceOracle for Cut {
    fn distance(&self, from: Cell, to: Cell) -> Option<f64> {
        (from.x < 8 && to.x < 8).then(|| f64::from(from.x.abs_diff(to.x) + from.y.abs_diff(to.y)))
    }

    fn path(&self, _from: Cell, _to: Cell) -> Option<Vec<Cell>> {
        None
    }

    fn metric_name(&self) -> &'static str {
        "cut"
    }
}

fn robot(id: u32, x: u32, y: u32, remaining_time: f64) -> RobotState {
    RobotState { id, position: Cell { x, y }, remaining_time, destination: None }
}

fn task(id: u64, ox: u32, dx: u32) -> Task {
    Task { id, origin: Cell { x: ox, y: 1 }, destination: Cell { x: dx, y: 5 } }
}

/// Unreachable tasks get probability 0 and are never chosen, even when the network's logit
/// prefers them: with the regret init an unreachable task's logit is `gain·(2 − 2) = 0`,
/// above every reachable task's here (their regret `c − k` is negative).
#[test]
fn unreachable_tasks_are_masked() {
    let net = Network::init(8, Init::Regret { gain: 5.0 }, 7);
    let onnx = load(&net);
    let plain = NetworkPolicy::new("plain", net);
    let robots = [robot(0, 7, 1, 0.0), robot(1, 0, 1, 0.0), robot(2, 1, 1, 3.0)];
    let queue = [task(1, 9, 2), task(2, 0, 3), task(3, 12, 3), task(4, 1, 1), task(5, 2, 1)];
    let request = AllocationRequest {
        time: 0.0,
        free_robot: 0,
        robots: &robots,
        queue: &queue,
        nav: &Cut,
        extent: (16, 16),
    };
    let inputs = crate::encode(&request).unwrap();
    assert_eq!(inputs.reachable, [false, true, false, true, true]);
    let logits = onnx.logits(&inputs).unwrap();
    let best_reachable =
        (0..5).filter(|&i| inputs.reachable[i]).map(|i| logits[i]).fold(f32::MIN, f32::max);
    assert!(logits[0] > best_reachable, "the test needs an unmasked favourite: {logits:?}");

    let p = onnx.probabilities(&inputs).unwrap();
    assert_eq!((p[0], p[2]), (0.0, 0.0));
    assert!((p.iter().sum::<f32>() - 1.0).abs() < 1e-6);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for policy in [&onnx as &dyn Policy, &plain] {
        let choice = policy.choose(&request, &mut rng).unwrap();
        assert!(
            inputs.reachable[choice.index],
            "{} chose unreachable {}",
            policy.name(),
            choice.index
        );
        assert_eq!(choice.scores[0], f64::NEG_INFINITY);
        assert_eq!(choice.scores[2], f64::NEG_INFINITY);
    }
    assert_eq!(
        onnx.choose(&request, &mut rng).unwrap().index,
        plain.choose(&request, &mut rng).unwrap().index
    );
}

#[test]
fn same_bytes_give_the_same_choices() {
    let bytes = export(&random_network(32, 8), None).unwrap();
    let (a, b) = (
        OnnxPolicy::from_bytes("a", &bytes).unwrap(),
        OnnxPolicy::from_bytes("b", &bytes).unwrap(),
    );
    for seed in 0..20 {
        let inputs = random_inputs(1 + seed as usize % 12, 1 + seed as usize * 7, seed);
        let la = a.logits(&inputs).unwrap();
        assert_eq!(la, b.logits(&inputs).unwrap(), "seed {seed}");
        assert_eq!(la, a.logits(&inputs).unwrap(), "seed {seed}, second run");
    }
    assert_eq!(export(&random_network(32, 8), None).unwrap(), bytes, "export is deterministic");
}

/// Decodes an exported model, lets `edit` change it and re-encodes it.
fn edited(edit: impl FnOnce(&mut ModelProto)) -> Vec<u8> {
    edited_net(&random_network(4, 9), edit)
}

fn input_dims(
    proto: &mut ModelProto,
    input: usize,
) -> &mut Vec<tract_onnx::pb::tensor_shape_proto::Dimension> {
    let graph = proto.graph.as_mut().unwrap();
    let Some(TypeValue::TensorType(t)) = graph.input[input].r#type.as_mut().unwrap().value.as_mut()
    else {
        unreachable!()
    };
    &mut t.shape.as_mut().unwrap().dim
}

fn rename_input(proto: &mut ModelProto, from: &str, to: &str) {
    let graph = proto.graph.as_mut().unwrap();
    for i in graph.input.iter_mut().filter(|i| i.name == from) {
        i.name = to.into();
    }
    for node in &mut graph.node {
        for i in node.input.iter_mut().filter(|i| *i == from) {
            *i = to.into();
        }
    }
}

fn error(bytes: &[u8]) -> String {
    OnnxPolicy::from_bytes("bad", bytes).unwrap_err().to_string()
}

#[test]
fn bad_bytes_are_clear_errors() {
    assert_eq!(error(b""), "not an ONNX model: no bytes");
    let e = error(b"\xff\xff\xff\xff garbage, not a protobuf");
    assert!(e.starts_with("not an ONNX model: failed to decode Protobuf message"), "{e}");
    // Valid protobuf of no model at all.
    assert_eq!(error(b"\x08\x07"), "not an ONNX model: it has no graph");
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    for len in [1, 2, 3, 10, 100, 1000] {
        let bytes: Vec<u8> = (0..len).map(|_| rng.random()).collect();
        assert!(OnnxPolicy::from_bytes("random", &bytes).is_err());
    }
    // A truncated model.
    let bytes = export(&random_network(4, 9), None).unwrap();
    assert!(error(&bytes[..bytes.len() / 2]).starts_with("not an ONNX model"));
}

#[test]
fn wrong_interfaces_are_clear_errors() {
    let tasks_width = format!("input 'tasks' has 6 features, expected {TASK_FEATURES}");
    let cases: Vec<(Vec<u8>, &str)> = vec![
        (
            edited(|p| rename_input(p, "tasks", "queue")),
            "the model has no input 'tasks' (its inputs: queue, robots, free)",
        ),
        (
            edited(|p| {
                input_dims(p, 0)[1].value = Some(dimension::Value::DimValue(6));
            }),
            &tasks_width,
        ),
        (
            edited(|p| {
                input_dims(p, 1)[1].value = Some(dimension::Value::DimParam("F".into()));
            }),
            "input 'robots' has 'F' features, expected 3",
        ),
        (
            edited(|p| {
                input_dims(p, 0)[0].value = Some(dimension::Value::DimValue(10));
            }),
            "input 'tasks' has a fixed number of rows (10), expected a symbolic dimension",
        ),
        (
            edited(|p| {
                input_dims(p, 2).pop();
            }),
            "input 'free' has rank 1, expected 2",
        ),
        (
            edited(|p| {
                let graph = p.graph.as_mut().unwrap();
                let Some(TypeValue::TensorType(t)) =
                    graph.input[1].r#type.as_mut().unwrap().value.as_mut()
                else {
                    unreachable!()
                };
                t.elem_type = DataType::Int64 as i32;
            }),
            "input 'robots' has element type INT64, expected FLOAT",
        ),
        (
            edited(|p| {
                let graph = p.graph.as_mut().unwrap();
                let extra = graph.input[2].clone();
                graph.input.push(tract_onnx::pb::ValueInfoProto { name: "mask".into(), ..extra });
            }),
            "unexpected input 'mask' (expected tasks, robots and free)",
        ),
        (
            edited(|p| {
                let graph = p.graph.as_mut().unwrap();
                graph.output.retain(|o| o.name != "logits");
            }),
            "the model has no output 'logits' (its outputs: probabilities)",
        ),
        (
            edited(|p| {
                p.metadata_props.iter_mut().find(|e| e.key == META_FORMAT).unwrap().value =
                    "2".into()
            }),
            "bad model metadata: format version 2 is not supported (this build reads 1)",
        ),
        (
            edited(|p| {
                p.metadata_props.iter_mut().find(|e| e.key == META_HIDDEN).unwrap().value =
                    "wide".into()
            }),
            "bad model metadata: dcmrta.hidden is 'wide', expected a positive integer",
        ),
        (
            edited(|p| {
                p.metadata_props.push(tract_onnx::pb::StringStringEntryProto {
                    key: META_CARD.into(),
                    value: r#"{"name": "x", "version": "1", "hidden": 5}"#.into(),
                })
            }),
            "bad model metadata: the card says hidden width 5, dcmrta.hidden says 4",
        ),
    ];
    for (bytes, expected) in cases {
        assert_eq!(error(&bytes), expected);
    }
}

/// A model with the right interface whose weights do not fit: tract's error, not a panic.
#[test]
fn inconsistent_weights_are_tract_errors() {
    let bytes = edited(|p| {
        let graph = p.graph.as_mut().unwrap();
        let w = graph.initializer.iter_mut().find(|t| t.name == "task2.weight").unwrap();
        w.dims = vec![3, 4];
        w.float_data.truncate(12);
    });
    let e = error(&bytes);
    assert!(e.starts_with("tract cannot load the model: "), "{e}");
}

#[test]
fn inputs_that_do_not_fit_are_inference_errors() {
    let policy = load(&random_network(4, 11));
    let mut inputs: Inputs = random_inputs(3, 2, 1);
    inputs.tasks.pop();
    let e = policy.logits(&inputs).unwrap_err().to_string();
    assert!(e.starts_with("inference failed: "), "{e}");
    let e = policy.tract_logits(&inputs).unwrap_err().to_string();
    assert!(e.starts_with("inference failed: "), "{e}");
}

#[test]
fn golden_files_check_the_runtime() {
    let net = random_network(32, 12);
    let policy = load(&net);
    let g = golden(&net, 1);
    assert_eq!(g.cases.len(), 4);
    assert!(g.cases.iter().any(|c| c.reachable.contains(&false)));
    let json = g.to_json();
    assert_eq!(Golden::from_json(&json).unwrap(), g);
    let d = check_golden(&policy, &json).unwrap();
    assert!(d <= GOLDEN_TOLERANCE, "{d}");

    // Another network's golden file is far off; a broken one is an error.
    let other = golden(&random_network(32, 13), 1).to_json();
    assert!(check_golden(&policy, &other).unwrap() > 1e-3);
    let narrow = golden(&random_network(8, 13), 1).to_json();
    assert_eq!(
        check_golden(&policy, &narrow).unwrap_err().to_string(),
        "invalid golden file: it is for hidden width 8, the model has 32"
    );
    let mut short = g.clone();
    short.cases[1].logits.pop();
    let e = check_golden(&policy, &short.to_json()).unwrap_err().to_string();
    assert!(e.starts_with("invalid golden file: case 1: 3 reachable flags"), "{e}");
    assert!(
        check_golden(&policy, "{}").unwrap_err().to_string().starts_with("invalid golden file: ")
    );
}

/// Every shipped policy `policies/<name>.onnx` loads, has a card, and reproduces its golden
/// file. Without shipped policies the test says so and passes.
#[test]
fn shipped_policies_reproduce_their_golden_files() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../policies");
    let mut models: Vec<_> = std::fs::read_dir(&dir)
        .map(|entries| {
            entries
                .map(|e| e.unwrap().path())
                .filter(|p| p.extension().is_some_and(|e| e == "onnx"))
                .collect()
        })
        .unwrap_or_default();
    models.sort();
    assert!(!models.is_empty(), "no shipped policies found in {}", dir.display());
    for model in models {
        let stem = model.file_stem().unwrap().to_str().unwrap();
        let read = |suffix: &str| {
            let path = dir.join(format!("{stem}{suffix}"));
            std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        };
        let bytes = std::fs::read(&model).unwrap();
        let policy = OnnxPolicy::from_bytes(&format!("dcmrta/{stem}"), &bytes)
            .unwrap_or_else(|e| panic!("{}: {e}", model.display()));
        let card = Card::from_json(&read(".card.json")).unwrap();
        assert_eq!(card.name, stem, "{stem}.card.json names another policy");
        // The card inside the model is the training card; the card file adds the evaluation
        // on the held-out seeds, which only exists after export.
        let inside = policy.card().unwrap_or_else(|| panic!("{stem}: the model carries no card"));
        let training_part = Card { evaluation: inside.evaluation.clone(), ..card.clone() };
        assert_eq!(
            inside, &training_part,
            "{stem}: the card in the model differs from the card file"
        );
        assert!(!card.evaluation.is_null(), "{stem}.card.json has no evaluation");
        assert_eq!(policy.runtime(), "native", "{stem} is dcmrta's export");
        let d = check_golden(&policy, &read(".golden.json")).unwrap();
        assert!(d <= GOLDEN_TOLERANCE, "{stem}: golden differs by {d}");
        println!("{stem}: golden max |diff| {d:e}");
    }
}

/// The blocked, vectorised `Dense::apply` equals the textbook row-by-row product on shapes
/// around its blocks (rows not a multiple of 4, outputs not a multiple of 8 or 16, one output,
/// no inputs), exactly where it keeps the textbook's order and to 1e-5 in the one-output dot
/// products it sums in lanes; and the portable path equals it bit for bit, so a machine with
/// AVX2 and one without make the same decisions.
#[test]
fn dense_apply_equals_the_textbook_product() {
    #[cfg(target_arch = "x86_64")]
    println!("AVX2 path taken by Dense::apply: {}", pulp::x86::V3::try_new().is_some());
    let mut rng = ChaCha8Rng::seed_from_u64(31);
    for (inputs, outputs, rows, bias) in [
        (3, 32, 100, true),
        (32, 32, 10, true),
        (32, 64, 9, false),
        (7, 24, 6, true),
        (9, 40, 5, true),
        (6, 16, 1, false),
        (96, 32, 1, true),
        (32, 1, 101, false),
        (8, 1, 7, false),
        (32, 1, 3, true),
        (5, 13, 6, true),
        (17, 9, 5, false),
        (0, 4, 3, true),
        (0, 1, 2, true),
        (4, 8, 0, true),
    ] {
        let mut layer = Dense::zeros(inputs, outputs, bias);
        for v in layer.weight.iter_mut().chain(&mut layer.bias) {
            *v = rng.random_range(-1.0..1.0);
        }
        let x: Vec<f32> = (0..rows * inputs)
            .map(|_| if rng.random_bool(0.3) { 0.0 } else { rng.random_range(-1.0..1.0) })
            .collect();
        let mut expected = vec![0.0f32; rows * outputs];
        for r in 0..rows {
            for j in 0..outputs {
                let mut y = layer.bias.get(j).copied().unwrap_or(0.0);
                for i in 0..inputs {
                    y += x[r * inputs + i] * layer.weight[i * outputs + j];
                }
                expected[r * outputs + j] = y;
            }
        }
        let mut got = vec![99.0];
        layer.apply(&x, rows, &mut got);
        let shape = format!("[{rows}, {inputs}] x [{inputs}, {outputs}]");
        let mut portable = vec![-7.0; 3];
        layer.apply_portable(&x, rows, &mut portable);
        assert_eq!(
            got.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            portable.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            "{shape}: the AVX2 and portable paths differ"
        );
        if outputs == 1 && inputs > 0 {
            let d = max_abs_diff(&got, &expected);
            assert!(d <= 1e-5, "{shape}: differs by {d}");
        } else {
            assert_eq!(got, expected, "{shape}");
        }
    }
}

/// A recognised export is costed by the width of the network that runs, not by metadata that
/// says otherwise.
#[test]
fn a_native_model_is_costed_by_its_own_width() {
    let net = random_network(16, 5);
    let honest = load(&net);
    let lying = edited_net(&net, |p| {
        p.metadata_props.retain(|e| e.key != META_HIDDEN);
        p.metadata_props.push(tract_onnx::pb::StringStringEntryProto {
            key: META_HIDDEN.into(),
            value: "1".into(),
        });
    });
    let lying = OnnxPolicy::from_bytes("lying", &lying).unwrap();
    assert_eq!((lying.runtime(), lying.hidden()), ("native", Some(1)));
    assert_eq!(lying.cost(100, 10), honest.cost(100, 10));
}

/// The learned cost in steps: the features' look-ahead (2·9·10 per task, plus 10 per task
/// and one per robot), every robot's distance to every pickup, and `4 H²` multiply-adds per
/// row counted 64 to a step in the native forward and 8 when tract runs the model.
#[test]
fn the_learned_cost_counts_the_network_by_its_runtime() {
    let net = random_network(32, 5);
    let native = load(&net);
    assert_eq!(native.runtime(), "native");
    let (robots, tasks) = (100u64, 10u64);
    let features = 2 * 9 * 10 * tasks + 10 * tasks + robots + robots * tasks;
    let macs = (robots + tasks + 1) * 4 * 32 * 32;
    assert_eq!(native.cost(100, 10), features + macs.div_ceil(64));
    assert_eq!(
        NetworkPolicy::new("plain", net.clone()).cost(100, 10),
        features + macs.div_ceil(64)
    );
    // A documented node makes it another exporter's graph: tract runs it.
    let foreign = edited_net(&net, |p| {
        p.graph.as_mut().unwrap().node[0].doc_string = "edited".into();
    });
    let foreign = OnnxPolicy::from_bytes("foreign", &foreign).unwrap();
    assert_eq!(foreign.runtime(), "tract");
    assert_eq!(foreign.cost(100, 10), features + macs.div_ceil(8));
}

fn edited_net(net: &Network, edit: impl FnOnce(&mut ModelProto)) -> Vec<u8> {
    let mut proto = ModelProto::decode(export(net, None).unwrap().as_slice()).unwrap();
    edit(&mut proto);
    proto.encode_to_vec()
}
