//! `dcmrta serve` as an operator runs it: a real server on a random port with a fresh SQLite
//! file per test (or a fresh PostgreSQL database when `DCMRTA_TEST_POSTGRES_URL` is set),
//! talked to over HTTP and WebSocket, stopped with SIGTERM. One module per concern; requests
//! are built and answers read with the `dcmrta-api` types, except where a test sends garbage
//! on purpose.

pub(crate) mod support;

mod allocate;
mod databases;
mod experiments;
mod hostile;
mod lifecycle;
mod limits;
mod websocket;
