//! Unit tests of the service, one module per resource: through its router
//! (`tower::ServiceExt::oneshot`, no socket), the decision log directly, and the WebSocket
//! session over channels. Requests are built and answers read with the `dcmrta-api` types;
//! a JSON tree appears only where a test sends a malformed body on purpose.

mod support;
// The PostgreSQL scaffolding the CLI's integration tests share.
#[path = "../../../../tests/support/postgres.rs"]
mod postgres;

mod allocate;
mod decision_log;
mod experiments;
mod health;
mod layouts;
mod limits;
mod policies;
mod websocket;
