//! What the benches share.

pub mod scene;
