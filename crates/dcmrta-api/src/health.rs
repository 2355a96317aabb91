//! Health and readiness: `/healthz`, `/readyz`.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// `GET /healthz`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Health {
    /// Always `ok` while the process answers.
    pub status: String,
    /// `ok` or `unavailable`.
    pub database: String,
    /// The service's version.
    pub version: String,
    /// Decision log counters.
    pub decision_log: LogStats,
}

/// Decision log counters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
pub struct LogStats {
    /// Decisions written to the database.
    pub written: u64,
    /// Decisions refused with 503 (not made, not answered) because the log could not take
    /// them within `--log-wait-ms`: its buffer stayed full (async) or the commit did not come
    /// (sync). No answered decision is ever dropped.
    pub refused: u64,
    /// Decisions waiting to be written.
    pub pending: u64,
    /// Failed insert attempts (each retried).
    pub failed_attempts: u64,
    /// Decisions given up at shutdown because the database stayed unavailable.
    pub lost: u64,
}

/// `GET /readyz`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[schema(example = json!({"status": "ready", "database": "ok", "policies": ["random", "mpdm", "rbts", "lookahead"]}))]
pub struct Ready {
    /// `ready`.
    pub status: String,
    /// `ok`.
    pub database: String,
    /// The policies requests may name.
    pub policies: Vec<String>,
}
