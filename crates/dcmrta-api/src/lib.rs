//! The wire protocol of the DC-MRTA allocation service (`dcmrta serve`) and of the fleet
//! adapter's REST API (`dcmrta fleet`), and nothing else.
//!
//! Every request and answer of the REST API and every WebSocket message is a type here, with
//! its serde form and its OpenAPI schema. The service reads and writes these types; so do the
//! CLI's clients (`dcmrta sim --server`, `dcmrta ab`), the benches and the tests, so the
//! protocol is written once.
//!
//! - [`allocate`]: an allocation request ([`AllocateBody`], [`BatchBody`]) and its
//!   [`Decision`];
//! - [`ws`]: the WebSocket messages, [`ClientMessage`] and [`ServerMessage`];
//! - [`outcome`], [`experiment`], [`layout`], [`policy`], [`health`]: the other resources;
//! - [`fleet`]: the REST API of the fleet adapter (`dcmrta fleet`): [`NewTransportOrder`],
//!   [`TransportOrder`], [`VehicleList`];
//! - [`problem`]: RFC 9457 problem details and every [`ProblemKind`] the service answers.

pub mod allocate;
pub mod experiment;
pub mod fleet;
pub mod health;
pub mod layout;
pub mod outcome;
pub mod policy;
pub mod problem;
pub mod scene;
pub mod ws;

pub use allocate::{
    AllocateBody, BatchBody, BatchDecision, Decision, Distance, MAX_CLOCK_S, MAX_ID,
    MAX_REMAINING_TIME, Point, RobotBody, SceneRef, Score, TaskBody,
};
pub use experiment::{
    Arm, ArmReport, Comparison, Experiment, ExperimentList, NewExperiment, Report, Unit,
};
pub use fleet::{
    FleetReady, MapPoint, NewTransportOrder, Place, TransportOrder, TransportStatus, VehicleList,
    VehiclePosition, VehicleView,
};
pub use health::{Health, LogStats, Ready};
pub use layout::{LayoutDetail, LayoutInfo, LayoutList};
pub use outcome::{Outcome, OutcomeBody, RecordedOutcome};
pub use policy::{OnnxModel, PolicyInfo, PolicyList, PolicyUpload, PolicyVersion};
pub use problem::{PROBLEM_JSON, PROBLEM_PATH, Problem, ProblemKind, ProblemType};
pub use scene::{DeltaRef, SceneDelta, SceneError, SceneState};
pub use ws::{ClientMessage, MessageError, Reply, ServerMessage, UpdateBody};
