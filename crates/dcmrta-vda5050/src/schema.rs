//! Test support: checks messages against the VDA 5050 2.1.0 JSON schemas in `shared/schemas`,
//! read at test time (the workspace sits beside `shared/`, as on every machine and in CI).
//!
//! Without the schemas directory a check prints a `SKIPPED:` line and passes, unless
//! `DCMRTA_REQUIRE_SCHEMAS=1` is set, in which case it fails.

use std::path::PathBuf;

use serde_json::Value;

fn schema_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/schemas")
}

/// The violations of `message` (JSON text) against `vda5050_release_2.1.0_{name}.schema.json`,
/// with the `date-time` format checked too; `None` (after printing why) when the schema is
/// missing and not required.
pub(crate) fn violations(name: &str, message: &str) -> Option<Vec<String>> {
    let path = schema_dir().join(format!("vda5050_release_2.1.0_{name}.schema.json"));
    let Ok(text) = std::fs::read_to_string(&path) else {
        let required = std::env::var("DCMRTA_REQUIRE_SCHEMAS").is_ok_and(|v| v == "1");
        assert!(!required, "DCMRTA_REQUIRE_SCHEMAS=1 but {} cannot be read", path.display());
        println!("SKIPPED: {} not found, the {name} message was not checked", path.display());
        return None;
    };
    let schema: Value = serde_json::from_str(&text).expect("the schema is JSON");
    let validator = jsonschema::options()
        .should_validate_formats(true)
        .build(&schema)
        .expect("the schema compiles");
    let instance: Value = serde_json::from_str(message).expect("the message is JSON");
    let errors =
        validator.iter_errors(&instance).map(|e| format!("{e} at {}", e.instance_path())).collect();
    Some(errors)
}

/// Asserts that `message` validates against the `name` schema (or that the check was skipped).
pub(crate) fn check(name: &str, message: &str) {
    if let Some(errors) = violations(name, message) {
        assert!(errors.is_empty(), "{name} message does not validate: {errors:#?}\n{message}");
    }
}

mod tests {
    use super::*;

    #[test]
    fn the_schemas_refuse_what_they_should() {
        // The checker itself: an order without nodes, and a timestamp that is no date-time.
        let missing_nodes = r#"{"headerId":0,"timestamp":"2026-01-01T00:00:00Z","version":"2.1.0",
            "manufacturer":"m","serialNumber":"s","orderId":"o","orderUpdateId":0,"edges":[]}"#;
        let bad_time = r#"{"headerId":0,"timestamp":"yesterday","version":"2.1.0",
            "manufacturer":"m","serialNumber":"s","actions":[]}"#;
        for (name, message) in [("order", missing_nodes), ("instantActions", bad_time)] {
            if let Some(errors) = violations(name, message) {
                assert_eq!(errors.len(), 1, "{name}: {errors:?}");
            }
        }
    }
}
