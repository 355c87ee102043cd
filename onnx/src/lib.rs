//! Reading an ONNX file into tract: the part every model loader of the project shares
//! (the generator, the markerless pose source). What a model must look like is each
//! loader's business; this crate only gets it from the file into tract, and says which
//! file and what failed when it cannot.

use std::path::{Path, PathBuf};

use tract_onnx::pb;
use tract_onnx::prelude::*;

/// Why a file could not be read as an ONNX model.
#[derive(Debug, thiserror::Error)]
pub enum OnnxFileError {
    #[error("{path}: no such file")]
    MissingFile { path: PathBuf },
    // The cause is in the message, so it is not also a `source` (which `{:#}` would print
    // a second time).
    #[error("{path}: cannot read it: {cause}")]
    Read {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("{path}: not an ONNX model: {reason}")]
    NotOnnx { path: PathBuf, reason: String },
    /// The graph breaks ONNX's rules in a way tract would not survive (checked before
    /// tract sees it).
    #[error("{path}: broken graph: {problem}")]
    Graph {
        path: PathBuf,
        problem: GraphProblem,
    },
    #[error("{path}: tract cannot prepare it: {reason}")]
    Prepare { path: PathBuf, reason: String },
    /// tract panicked on the model (a bug of tract's, caught at the boundary).
    #[error("{path}: tract failed on this model while {doing} ({message})")]
    Panic {
        path: PathBuf,
        doing: &'static str,
        message: String,
    },
}

/// How an ONNX graph breaks the rules [`check_graph`] checks.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum GraphProblem {
    #[error("node {node} (`{name}`, {op}) reads `{input}`, which is no graph input, initializer or node output")]
    UndefinedInput {
        node: usize,
        name: String,
        op: String,
        input: String,
    },
    #[error("graph output `{output}` is no graph input, initializer or node output")]
    UndefinedOutput { output: String },
    #[error("`{name}` is produced twice")]
    Duplicate { name: String },
    #[error("initializer `{name}` has dims {dims:?}, not sizes of a tensor")]
    BadDims { name: String, dims: Vec<i64> },
    #[error("initializer `{name}`: dims {dims:?} hold {expected} values, its data has {found}")]
    DataSize {
        name: String,
        dims: Vec<i64>,
        expected: u64,
        found: u64,
    },
    #[error("the graph has no output")]
    NoOutput,
}

/// Largest number of values of one initializer: 2^32 (16 GiB of float32), far more than
/// any model of the project; a product of dims past it is a corrupt file.
const MAX_INITIALIZER_VALUES: u64 = 1 << 32;

/// Size in bytes of one value of an ONNX data type, for the fixed-size types.
fn element_size(data_type: i32) -> Option<u64> {
    use pb::tensor_proto::DataType as D;
    let size = match D::try_from(data_type).ok()? {
        D::Uint8 | D::Int8 | D::Bool => 1,
        D::Uint16 | D::Int16 | D::Float16 | D::Bfloat16 => 2,
        D::Float | D::Int32 | D::Uint32 => 4,
        D::Int64 | D::Uint64 | D::Double | D::Complex64 => 8,
        D::Complex128 => 16,
        _ => return None,
    };
    Some(size)
}

/// Checks an initializer's dims against its data, when its data is in the file.
fn check_initializer(t: &pb::TensorProto) -> Result<(), GraphProblem> {
    let bad_dims = || GraphProblem::BadDims {
        name: t.name.clone(),
        dims: t.dims.clone(),
    };
    let expected = t.dims.iter().try_fold(1u64, |n, &d| {
        u64::try_from(d)
            .ok()
            .and_then(|d| n.checked_mul(d))
            .filter(|&n| n <= MAX_INITIALIZER_VALUES)
    });
    let expected = expected.ok_or_else(bad_dims)?;
    let external = t.data_location == Some(pb::tensor_proto::DataLocation::External as i32);
    let found = if !t.raw_data.is_empty() {
        match element_size(t.data_type) {
            Some(size) => t.raw_data.len() as u64 / size,
            None => return Ok(()),
        }
    } else {
        [
            t.float_data.len(),
            t.int32_data.len(),
            t.int64_data.len(),
            t.double_data.len(),
            t.uint64_data.len(),
            t.string_data.len(),
        ]
        .into_iter()
        .max()
        .unwrap_or(0) as u64
    };
    let complex = matches!(
        pb::tensor_proto::DataType::try_from(t.data_type),
        Ok(pb::tensor_proto::DataType::Complex64 | pb::tensor_proto::DataType::Complex128)
    );
    // Complex numbers take two entries of the typed fields; half floats are packed in
    // int32_data; leave those, and external data, to tract.
    if external || complex || (t.raw_data.is_empty() && found == 0 && expected > 0) {
        return Ok(());
    }
    let packed = t.raw_data.is_empty() && !t.int32_data.is_empty();
    if found != expected && !packed {
        return Err(GraphProblem::DataSize {
            name: t.name.clone(),
            dims: t.dims.clone(),
            expected,
            found,
        });
    }
    Ok(())
}

/// The graphs held by a node's attributes (the branches of `If`, the bodies of `Loop`
/// and `Scan`).
fn subgraphs(node: &pb::NodeProto) -> impl Iterator<Item = &pb::GraphProto> {
    node.attribute
        .iter()
        .flat_map(|a| a.g.iter().chain(a.graphs.iter()))
}

/// Checks what tract 0.23 trusts in a graph: every node input and graph output names a
/// graph input, an initializer or a node output (of this graph or, in a subgraph, of the
/// graphs around it), no name is produced twice, and every initializer's dims are sizes
/// that match its data. tract panics ("no entry found for key") on a graph output that
/// nothing produces (docs/upstream/tract-onnx-missing-node-panic.md).
pub fn check_graph(graph: &pb::GraphProto) -> Result<(), GraphProblem> {
    check_scope(graph, &std::collections::HashSet::new(), true)
}

fn check_scope(
    graph: &pb::GraphProto,
    outer: &std::collections::HashSet<&str>,
    top: bool,
) -> Result<(), GraphProblem> {
    let mut defined: std::collections::HashSet<&str> = outer.clone();
    let mut own = std::collections::HashSet::new();
    for t in &graph.initializer {
        check_initializer(t)?;
    }
    let produced = graph
        .input
        .iter()
        .map(|i| i.name.as_str())
        .chain(graph.initializer.iter().map(|t| t.name.as_str()))
        .chain(
            graph
                .sparse_initializer
                .iter()
                .filter_map(|t| t.values.as_ref().map(|v| v.name.as_str())),
        );
    for name in produced {
        // A graph input may also be an initializer (its default): that is one name.
        own.insert(name);
        defined.insert(name);
    }
    for node in &graph.node {
        for output in node.output.iter().filter(|o| !o.is_empty()) {
            if !own.insert(output.as_str()) {
                return Err(GraphProblem::Duplicate {
                    name: output.clone(),
                });
            }
            defined.insert(output.as_str());
        }
    }
    for (i, node) in graph.node.iter().enumerate() {
        for input in node.input.iter().filter(|s| !s.is_empty()) {
            if !defined.contains(input.as_str()) {
                return Err(GraphProblem::UndefinedInput {
                    node: i,
                    name: node.name.clone(),
                    op: node.op_type.clone(),
                    input: input.clone(),
                });
            }
        }
        for sub in subgraphs(node) {
            check_scope(sub, &defined, false)?;
        }
    }
    if top && graph.output.is_empty() {
        return Err(GraphProblem::NoOutput);
    }
    for output in &graph.output {
        if !defined.contains(output.name.as_str()) {
            return Err(GraphProblem::UndefinedOutput {
                output: output.name.clone(),
            });
        }
    }
    Ok(())
}

/// Runs `step` (a use of tract on the model at `path`) and turns a panic inside it into
/// an error naming the file and what was being done: the last resort behind
/// [`check_graph`].
pub fn catching_panics<T, E: From<OnnxFileError>>(
    path: &Path,
    doing: &'static str,
    step: impl FnOnce() -> Result<T, E>,
) -> Result<T, E> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(step)).unwrap_or_else(|payload| {
        Err(E::from(OnnxFileError::Panic {
            path: path.to_path_buf(),
            doing,
            message: panic_message(payload.as_ref()),
        }))
    })
}

/// The text of a panic's payload (a `&str` or a `String`, as `panic!` makes them).
pub fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic without a message".into())
}

impl OnnxFileError {
    /// Tract could not type, fix or optimise the model at `path`.
    pub fn prepare(path: &Path, error: TractError) -> Self {
        OnnxFileError::Prepare {
            path: path.to_path_buf(),
            reason: format!("{error:#}"),
        }
    }
}

/// Reads `path` as an ONNX protobuf with a graph, checks the graph ([`check_graph`]) and
/// turns it into tract's model, not yet typed or optimised (the caller checks and fixes
/// its inputs first).
pub fn read_model(path: &Path) -> Result<InferenceModel, OnnxFileError> {
    // A directory exists but is no file: reading it says so more precisely than this.
    if !path.exists() {
        return Err(OnnxFileError::MissingFile {
            path: path.to_path_buf(),
        });
    }
    let bytes = std::fs::read(path).map_err(|cause| OnnxFileError::Read {
        path: path.to_path_buf(),
        cause,
    })?;
    let onnx = tract_onnx::onnx();
    let not_onnx = |reason: String| OnnxFileError::NotOnnx {
        path: path.to_path_buf(),
        reason,
    };
    let proto = onnx
        .proto_model_for_read(&mut bytes.as_slice())
        .map_err(|e| not_onnx(format!("{e:#}")))?;
    let Some(graph) = &proto.graph else {
        return Err(not_onnx("no graph in the protobuf".into()));
    };
    check_graph(graph).map_err(|problem| OnnxFileError::Graph {
        path: path.to_path_buf(),
        problem,
    })?;
    catching_panics(path, "reading the graph", || {
        onnx.model_for_proto_model(&proto)
            .map_err(|e| OnnxFileError::prepare(path, e))
    })
}

/// A tensor's type and shape for messages: `F32 [1, 256, 256, 3]`.
pub fn describe_fact(fact: &TypedFact) -> String {
    let dims: Vec<String> = fact.shape.iter().map(|d| d.to_string()).collect();
    format!("{:?} [{}]", fact.datum_type, dims.join(", "))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_name_the_file() {
        let missing = read_model(Path::new("/nonexistent/m.onnx")).unwrap_err();
        assert!(matches!(missing, OnnxFileError::MissingFile { .. }));
        assert!(missing.to_string().contains("/nonexistent/m.onnx"));
        let dir = tempfile::tempdir().unwrap();
        let junk = dir.path().join("junk.onnx");
        std::fs::write(&junk, b"this is not a protobuf of a model").unwrap();
        let e = read_model(&junk).unwrap_err();
        assert!(matches!(e, OnnxFileError::NotOnnx { .. }), "{e}");
        assert!(e.to_string().contains("junk.onnx"));
    }

    fn node(op: &str, inputs: &[&str], output: &str) -> pb::NodeProto {
        pb::NodeProto {
            op_type: op.into(),
            name: output.into(),
            input: inputs.iter().map(|s| s.to_string()).collect(),
            output: vec![output.into()],
            ..Default::default()
        }
    }

    fn value(name: &str) -> pb::ValueInfoProto {
        pb::ValueInfoProto {
            name: name.into(),
            ..Default::default()
        }
    }

    /// x -> Relu -> a -> Mul(a, w) -> y.
    fn graph() -> pb::GraphProto {
        pb::GraphProto {
            node: vec![node("Relu", &["x"], "a"), node("Mul", &["a", "w"], "y")],
            initializer: vec![pb::TensorProto {
                name: "w".into(),
                dims: vec![2],
                data_type: pb::tensor_proto::DataType::Float as i32,
                float_data: vec![1.0, 2.0],
                ..Default::default()
            }],
            input: vec![value("x")],
            output: vec![value("y")],
            ..Default::default()
        }
    }

    #[test]
    fn a_graph_with_a_node_removed_is_refused_by_name() {
        assert_eq!(check_graph(&graph()), Ok(()));
        let mut g = graph();
        g.node.remove(0);
        assert!(matches!(
            check_graph(&g),
            Err(GraphProblem::UndefinedInput { ref input, .. }) if input == "a"
        ));
        let mut g = graph();
        g.node.remove(1);
        assert_eq!(
            check_graph(&g),
            Err(GraphProblem::UndefinedOutput { output: "y".into() })
        );
        let mut g = graph();
        g.initializer[0].dims = vec![i64::MAX, 4];
        assert!(matches!(check_graph(&g), Err(GraphProblem::BadDims { .. })));
        let mut g = graph();
        g.initializer[0].dims = vec![3];
        assert!(matches!(
            check_graph(&g),
            Err(GraphProblem::DataSize { .. })
        ));
    }

    #[test]
    fn a_file_whose_graph_output_nothing_produces_is_an_error_naming_it() {
        let mut g = graph();
        g.node.remove(1);
        let model = pb::ModelProto {
            ir_version: 7,
            opset_import: vec![pb::OperatorSetIdProto {
                domain: String::new(),
                version: 13,
            }],
            graph: Some(g),
            ..Default::default()
        };
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cut.onnx");
        std::fs::write(&path, prost::Message::encode_to_vec(&model)).unwrap();
        let e = read_model(&path).unwrap_err().to_string();
        assert!(
            e.contains("cut.onnx") && e.contains("graph output `y`"),
            "{e}"
        );
    }

    /// The upstream bug `check_graph` stands in front of
    /// (docs/upstream/tract-onnx-missing-node-panic.md): when this test fails, tract no
    /// longer panics and the check is a second line only.
    #[test]
    fn tract_itself_panics_on_a_graph_output_nothing_produces() {
        use pb::tensor_shape_proto::{dimension::Value, Dimension};
        let typed = pb::ValueInfoProto {
            name: "x".into(),
            r#type: Some(pb::TypeProto {
                value: Some(pb::type_proto::Value::TensorType(pb::type_proto::Tensor {
                    elem_type: pb::tensor_proto::DataType::Float as i32,
                    shape: Some(pb::TensorShapeProto {
                        dim: vec![Dimension {
                            value: Some(Value::DimValue(2)),
                            ..Default::default()
                        }],
                    }),
                })),
                ..Default::default()
            }),
            ..Default::default()
        };
        // x -> Relu -> y was the graph; the Relu node is gone, `y` is still its output.
        let graph = pb::GraphProto {
            input: vec![typed],
            output: vec![value("y")],
            ..Default::default()
        };
        let model = pb::ModelProto {
            ir_version: 7,
            opset_import: vec![pb::OperatorSetIdProto {
                domain: String::new(),
                version: 13,
            }],
            graph: Some(graph),
            ..Default::default()
        };
        let bytes = prost::Message::encode_to_vec(&model);
        let outcome = std::panic::catch_unwind(|| {
            tract_onnx::onnx()
                .model_for_read(&mut bytes.as_slice())
                .map(|_| ())
        });
        let message = panic_message(outcome.unwrap_err().as_ref());
        assert!(message.contains("no entry found for key"), "{message}");
    }

    #[test]
    fn the_project_models_pass_the_check() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let mut paths = vec![
            root.join("generator/models/default.onnx"),
            root.join("publishers/models/pose_landmark_lite.onnx"),
        ];
        // The larger pose model, where the machine has it.
        let full = root.join("../shared/models/pose_landmark_full.onnx");
        if full.exists() {
            paths.push(full);
        }
        for path in paths {
            if let Err(e) = read_model(&path) {
                panic!("{e}");
            }
        }
    }
}
