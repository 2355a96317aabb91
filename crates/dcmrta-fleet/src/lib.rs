//! `dcmrta fleet` as a library: a VDA 5050 fleet adapter that closes the loop between a
//! warehouse system, a dcmrta policy and AGVs.
//!
//! The warehouse system posts transport orders over REST ([`rest`]); they are stored
//! ([`store`]) before they are answered. Vehicles report `state` and `connection` over MQTT
//! ([`mqtt`]). The [`manager`] — pure, no I/O — keeps every vehicle's state and every order's
//! progress: when a vehicle is free it builds the allocation request (cells through the
//! layout's [`MapFrame`](dcmrta_vda5050::MapFrame), remaining times from the vehicles'
//! remaining paths), asks the policy, and answers with the VDA 5050 order to publish (nodes
//! along the A* path to the pickup and on to the drop, `pick` and `drop` actions). It follows
//! execution from the action states and takes orders back from vehicles that drop off, fail
//! or report something else. [`run`] wires them: the manager on its own thread, the MQTT link,
//! the database writer and the API on tokio. Health and [`metrics`] as the service has them.

pub mod manager;
pub mod metrics;
pub mod mqtt;
mod rest;
pub mod run;
pub mod store;

pub use manager::{Clock, Effect, Fleet, Notice, Outgoing, Settings, Stored};
pub use run::{Config, FleetError, run};

// The VDA 5050 schema checks of the protocol crate's tests, shared by path.
#[cfg(test)]
#[path = "../../dcmrta-vda5050/src/schema.rs"]
mod schema;
