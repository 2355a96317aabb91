//! Mock AGVs that behave as VDA 5050 2.1.0 vehicles: the pure core of `dcmrta agvs`, which puts
//! them on MQTT so that a fleet adapter (`dcmrta fleet`, or any master control) can drive them
//! as it would drive real ones.
//!
//! - [`fleet`]: [`MockFleet`], N vehicles (`agv-1` … `agv-N`) on a layout, starting where the
//!   simulator's seeded robots start, driving A*+ORCA as the simulator's do; it takes
//!   [`Order`](dcmrta_vda5050::Order)s and [`InstantActions`](dcmrta_vda5050::InstantActions),
//!   steps time and reports a [`State`](dcmrta_vda5050::State) per vehicle, and tells which
//!   vehicles had an [`Event`] so that the edge publishes at once; a vehicle stuck short of
//!   its next node (an ORCA deadlock) recovers by the simulator's rule, wandering off for 2 s;
//! - [`fault`]: [`Fault`]s to inject per vehicle (drop off the broker, a FATAL error, a stall).
//!
//! The rules, after the spec: a new `orderId` is taken when the vehicle has no nodes left and
//! no action active, its nodes are on the vehicle's map and on free cells, consecutive nodes
//! see each other past the walls, and its first node is within one cell of the vehicle;
//! otherwise it is refused with an `orderError` WARNING (references `orderId` and
//! `orderUpdateId`) and not driven. The same `orderId` with a higher `orderUpdateId` must go on
//! from the end of the current base (else `orderUpdateError`), a lower one is refused
//! (`orderUpdateError`) and the same one is ignored. At a node with actions the vehicle stops
//! and runs them in order: `pick` and `drop` take their `duration` parameter (else the
//! configured default), WAITING → RUNNING → FINISHED, and load or unload its one load place;
//! other node actions fail, and so do edge actions once their edge is done (the mock runs
//! nothing while driving). Instant actions: `cancelOrder` (on to the next node, the order's
//! open actions FAILED, then the cancel FINISHED; `noOrderToCancel` without an order),
//! `startPause` / `stopPause`, `stateRequest`; others fail with an `unknownActionType` WARNING.
//!
//! Pure: no I/O, no clock (the caller passes header timestamps and calls [`MockFleet::step`]
//! for every 0.25 simulated seconds), no threads, no randomness beyond the seeded starts and
//! wander directions. The
//! MQTT connections, the wall clock and signals are the binary's (`src/agvs_cmd.rs`).

pub mod fault;
pub mod fleet;
mod vehicle;

// The schema checker of dcmrta-vda5050's tests, shared by path rather than copied: the same
// schemas, the same `DCMRTA_REQUIRE_SCHEMAS` rule.
#[cfg(test)]
#[path = "../../dcmrta-vda5050/src/schema.rs"]
mod schema;
#[cfg(test)]
mod tests;

pub use fault::{Fault, FaultError, FaultKind};
pub use fleet::{AgvsError, Event, EventKind, FleetConfig, MockFleet};
pub use vehicle::{
    INJECTED_FAULT, NO_ORDER_TO_CANCEL, ORDER_ERROR, ORDER_UPDATE_ERROR, UNKNOWN_ACTION,
    VALIDATION_ERROR,
};
