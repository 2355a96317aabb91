//! Training the DC-MRTA attention policy (paper §IV-C) by policy gradient, in burn.
//!
//! - [`model`]: the network of `dcmrta_policy::net` in burn, batched, with a critic.
//! - [`rollout`]: episodes of the event-driven simulator with a sampling policy.
//! - [`train`]: PPO with GAE (or REINFORCE with a learned critic), Adam, noise per episode; checkpoints.
//!
//! This crate is the only one that compiles burn; the service and the CLI use the exported
//! ONNX file through `dcmrta-policy`. Its library does no I/O and starts no threads:
//! [`train::Trainer::rollouts`] runs on the rayon pool its caller passes in. The `dcmrta-train`
//! binary is the edge: arguments, files, progress, and the one pool of a training run.

pub mod model;
pub mod rollout;
pub mod train;

pub use train::{Checkpoint, Setting, TrainConfig, Trainer, UpdateStats};
