//! The shipped learned policies, compiled into the binary: every `policies/<name>.onnx` of the
//! repository with its `<name>.card.json`, requested as `dcmrta/<name>`.
//!
//! The list is written out (a test checks that it is exactly the directory's `*.onnx` files and
//! that the embedded bytes are the files'), so a build never depends on what else lies in the
//! directory. The learning curves and golden files are not embedded: they are for the tests and
//! for people.

/// One shipped policy: its model and its card, as the files hold them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ShippedPolicy {
    /// The bare name: `A` for `dcmrta/A` (the file stem).
    pub name: &'static str,
    /// The ONNX model's bytes (`<name>.onnx`).
    pub model: &'static [u8],
    /// The card file's text (`<name>.card.json`), which adds the evaluation to the card inside
    /// the model; `None` when the policy ships without one.
    pub card: Option<&'static str>,
}

macro_rules! shipped {
    ($($name:literal),* $(,)?) => {
        &[$(ShippedPolicy {
            name: $name,
            model: include_bytes!(concat!(env!("CARGO_MANIFEST_DIR"), "/../../policies/", $name, ".onnx")),
            card: Some(include_str!(concat!(
                env!("CARGO_MANIFEST_DIR"), "/../../policies/", $name, ".card.json"
            ))),
        }),*]
    };
}

/// Sorted by name, as the directory's files sort.
static SHIPPED: &[ShippedPolicy] = shipped!["A", "B", "C", "D", "Direct", "E", "general"];

/// The shipped policies, sorted by name.
pub fn shipped() -> &'static [ShippedPolicy] {
    SHIPPED
}

/// The shipped policy of bare name `name` (`A` for `dcmrta/A`).
pub fn shipped_policy(name: &str) -> Option<&'static ShippedPolicy> {
    SHIPPED.iter().find(|p| p.name == name)
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;
    use crate::{Card, OnnxPolicy};

    /// The written list is the directory's `*.onnx` files, byte for byte, each with its card.
    #[test]
    fn the_list_is_the_policies_directory() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../policies");
        let mut stems: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "onnx"))
            .map(|p| p.file_stem().unwrap().to_str().unwrap().to_owned())
            .collect();
        stems.sort();
        let names: Vec<&str> = shipped().iter().map(|p| p.name).collect();
        assert_eq!(names, stems, "the list in shipped.rs differs from {}", dir.display());
        for p in shipped() {
            assert_eq!(p.model, std::fs::read(dir.join(format!("{}.onnx", p.name))).unwrap());
            let card = std::fs::read_to_string(dir.join(format!("{}.card.json", p.name))).ok();
            assert_eq!(p.card, card.as_deref(), "{}.card.json", p.name);
            assert_eq!(shipped_policy(p.name), Some(p));
        }
        assert_eq!(shipped_policy("Nope"), None);
        assert_eq!(shipped_policy("dcmrta/A"), None, "names are bare");
    }

    /// Every embedded model loads and its card names it.
    #[test]
    fn every_shipped_policy_loads() {
        for p in shipped() {
            let policy = OnnxPolicy::from_bytes(&format!("dcmrta/{}", p.name), p.model)
                .unwrap_or_else(|e| panic!("{}: {e}", p.name));
            let card = Card::from_json(p.card.unwrap()).unwrap();
            assert_eq!(card.name, p.name);
            assert_eq!(policy.hidden(), Some(card.hidden), "{}", p.name);
        }
    }
}
