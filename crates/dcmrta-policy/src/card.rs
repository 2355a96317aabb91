//! The card of a shipped policy: what it is, how it was trained and how it scores.
//!
//! A card travels twice: as `<name>.card.json` next to `<name>.onnx`, for people, and inside
//! the `.onnx` file's metadata ([`crate::onnx::META_CARD`]), so the model alone says what it
//! is. Only `name`, `version` and `hidden` are required; everything else defaults to empty, so
//! a card can grow fields without breaking older files. The training configuration and the
//! evaluation are free-form JSON: they belong to the trainer and the evaluation tables, whose
//! shape this crate should not freeze.

use serde::{Deserialize, Serialize};

use crate::model::ModelError;

/// A shipped policy's card.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Card {
    /// Policy name (`A` for `dcmrta/A`).
    pub name: String,
    /// Version of this policy (free text, for example `1` or `2026-12-15`).
    pub version: String,
    /// One paragraph for people.
    #[serde(default)]
    pub description: String,
    /// The layouts it was trained on (built-in names or files).
    #[serde(default)]
    pub layouts: Vec<String>,
    /// The navigation metric of training (`astar`, `direct`, ...).
    #[serde(default)]
    pub navigation: String,
    /// Robot counts of training.
    #[serde(default)]
    pub robots: Vec<usize>,
    /// Visible queue length of training.
    #[serde(default)]
    pub queue: usize,
    /// Hidden width `H` of the network.
    pub hidden: usize,
    /// Number of parameters.
    #[serde(default)]
    pub parameters: usize,
    /// The trainer's configuration, as the trainer writes it.
    #[serde(default)]
    pub training: serde_json::Value,
    /// Training seeds, as range or list text (`1..1000`, `1,2,5`).
    #[serde(default)]
    pub seeds: String,
    /// Training iterations.
    #[serde(default)]
    pub iterations: u64,
    /// Training wall time in seconds.
    #[serde(default)]
    pub wall_seconds: f64,
    /// The commit the trainer was built from.
    #[serde(default)]
    pub commit: String,
    /// When it was trained (RFC 3339 text).
    #[serde(default)]
    pub created: String,
    /// How it scores (for example the comparison table), as the evaluation writes it.
    #[serde(default)]
    pub evaluation: serde_json::Value,
}

impl Card {
    /// Parses a card from JSON.
    pub fn from_json(text: &str) -> Result<Card, ModelError> {
        serde_json::from_str(text).map_err(|e| ModelError::Card(e.to_string()))
    }

    /// The card as pretty-printed JSON.
    pub fn to_json(&self) -> String {
        // A `Card` is strings, numbers and JSON values: serialising it cannot fail.
        serde_json::to_string_pretty(self).expect("a card serialises")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn minimal_card_parses_and_round_trips() {
        let card = Card::from_json(r#"{"name": "A", "version": "1", "hidden": 32}"#).unwrap();
        assert_eq!((card.name.as_str(), card.hidden, card.queue), ("A", 32, 0));
        assert!(card.training.is_null());
        assert_eq!(Card::from_json(&card.to_json()).unwrap(), card);
    }

    #[test]
    fn bad_cards_are_errors_not_panics() {
        for (text, expected) in [
            ("", "invalid card: EOF while parsing"),
            (r#"{"name": "A", "version": "1"}"#, "invalid card: missing field `hidden`"),
            (r#"{"name": "A", "version": "1", "hidden": -1}"#, "invalid card: invalid value"),
        ] {
            let e = Card::from_json(text).unwrap_err().to_string();
            assert!(e.starts_with(expected), "{text}: {e}");
        }
    }
}
