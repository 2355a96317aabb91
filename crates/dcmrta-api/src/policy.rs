//! The policy registry: `/v1/policies`.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// One version of a policy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct PolicyVersion {
    /// Name it with `dcmrta/<name>@<version>`.
    pub version: String,
    /// `builtin` (a baseline), `shipped` (compiled into the binary, or a file of
    /// `--policies-dir`) or `uploaded`
    /// (stored in the database).
    pub source: String,
    /// Size of the ONNX model (0 for baselines).
    pub size_bytes: u64,
    /// Unix milliseconds of the upload.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub created_at_ms: Option<i64>,
    /// The policy card: how it was trained and how it scores (for shipped policies
    /// `<name>.card.json`, else the card inside the model).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<Object>)]
    pub card: Option<serde_json::Value>,
}

/// A policy and its versions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[schema(example = json!({
    "name": "dcmrta/A", "kind": "learned", "latest": "2",
    "versions": [
        {"version": "1", "source": "shipped", "size_bytes": 31764,
         "card": {"name": "A", "version": "1", "hidden": 32, "layouts": ["A"]}},
        {"version": "2", "source": "uploaded", "size_bytes": 31764, "created_at_ms": 1765767780000_i64}
    ],
    "card": null
}))]
pub struct PolicyInfo {
    /// The name requests use: `mpdm`, or `dcmrta/A` (the registry's paths take `A`).
    pub name: String,
    /// `baseline` or `learned`.
    pub kind: String,
    /// The version a request without `@<version>` gets: the greatest in natural order.
    pub latest: String,
    /// Every version, in natural order (the latest last).
    pub versions: Vec<PolicyVersion>,
    /// The latest version's card, if it has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<Object>)]
    pub card: Option<serde_json::Value>,
}

/// All policies.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[schema(example = json!({"policies": [
    {"name": "mpdm", "kind": "baseline", "latest": "0.1.0",
     "versions": [{"version": "0.1.0", "source": "builtin", "size_bytes": 0}]},
    {"name": "dcmrta/A", "kind": "learned", "latest": "1",
     "versions": [{"version": "1", "source": "shipped", "size_bytes": 31764,
                   "card": {"name": "A", "version": "1", "hidden": 32}}],
     "card": {"name": "A", "version": "1", "hidden": 32}}
]}))]
pub struct PolicyList {
    /// The baselines, then the learned policies by name.
    pub policies: Vec<PolicyInfo>,
}

/// The answer to an upload.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[schema(example = json!({"name": "dcmrta/A", "version": "2", "source": "uploaded",
    "size_bytes": 31764, "created_at_ms": 1765767780000_i64}))]
pub struct PolicyUpload {
    /// The policy's request name, `dcmrta/<name>`.
    pub name: String,
    /// The stored version.
    #[serde(flatten)]
    pub version: PolicyVersion,
}

/// An ONNX model with the `tasks`, `robots`, `free` → `logits` interface: the OpenAPI schema
/// of the upload body (the service reads the bytes themselves).
#[derive(ToSchema)]
#[schema(value_type = String, format = Binary)]
pub struct OnnxModel(pub Vec<u8>);
