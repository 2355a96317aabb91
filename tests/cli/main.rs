//! CLI integration tests (filled in with the CLI).
