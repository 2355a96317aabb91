//! The pure core of a VDA 5050 fleet adapter: what `dcmrta fleet` needs to drive real AGVs
//! that speak VDA 5050 2.1.0 (JSON over MQTT), without the MQTT.
//!
//! - [`message`]: the messages as serde types — [`Order`] and [`InstantActions`] (sent),
//!   [`State`] and [`Connection`] (read), their [`Header`];
//! - [`topic`]: [`Topic`] (`uagv/v2/{manufacturer}/{serialNumber}/{subtopic}`, parsed and
//!   formatted), [`VehicleId`], [`Subtopic`];
//! - [`frame`]: [`MapFrame`], layout cells to metres on a VDA 5050 map and back;
//! - [`order`]: [`build_order`], a planned pickup-and-delivery [`Transport`] as an order;
//! - [`vehicle`]: [`VehicleStatus`] / [`is_free`] and [`progress`], read from a state;
//! - [`header`]: [`HeaderCounter`], the per-topic header ids;
//! - [`time`]: [`Timestamp`], RFC 3339 from a Unix time the caller passes.
//!
//! Conventions. Positions are metres in the map's right-handed frame, y up, headings
//! counter-clockwise from x; the grid's bottom-left corner is the frame's origin and row 0 of a
//! layout is its top row (see [`frame`]). Orders are base only: every node and edge released,
//! sequence ids 0, 1, 2, ... with nodes even and edges odd, `orderUpdateId` 0. What this crate
//! serialises validates against the 2.1.0 JSON schemas (the tests check it); what it parses
//! accepts any schema-valid message and ignores fields it does not model.
//!
//! The other side of the protocol uses the same types: the mock vehicles of `dcmrta-agvs` read
//! [`Order`]s and [`InstantActions`] and build [`State`]s and [`Connection`]s with them, so the
//! adapter and its test vehicles cannot disagree on a field's name.
//!
//! Pure functions of their inputs: no I/O, no network, no clock (timestamps and header ids are
//! passed in), no threads. The adapter's MQTT client, its clock and its loop sit on top.

pub mod frame;
pub mod header;
pub mod message;
pub mod order;
pub mod time;
pub mod topic;
pub mod vehicle;

#[cfg(test)]
mod schema;

pub use frame::{FrameError, MapFrame};
pub use header::HeaderCounter;
pub use message::{
    Action, ActionParameter, ActionState, ActionStatus, AgvPosition, BatteryState, BlockingType,
    Connection, ConnectionState, EStop, Edge, EdgeState, ErrorLevel, ErrorReference, Header,
    InstantActions, Load, MessageError, Node, NodePosition, NodeState, OperatingMode, Order,
    PROTOCOL_VERSION, ParameterValue, SafetyState, State, VehicleError, Velocity,
};
pub use order::{Leg, OrderError, Transport, build_order};
pub use time::{Timestamp, TimestampError};
pub use topic::{Subtopic, Topic, TopicError, VehicleId};
pub use vehicle::{BusyReason, Progress, Step, VehicleStatus, is_free, progress};
