//! The VDA 5050 2.1.0 messages the adapter sends (`order`, `instantActions`) and reads
//! (`state`, `connection`), as serde types whose JSON names are the spec's (camelCase enums in
//! upper case, as the schemas spell them).
//!
//! Only the fields the schemas require and the fields the adapter uses are modelled. Incoming
//! messages may carry any other field of the spec (or a vendor's extension): they are ignored,
//! never refused, so a schema-valid `state` from a real vehicle always parses. Optional fields
//! are left out of the JSON when they are `None`, since the schemas allow no `null` anywhere.
//!
//! This is 2.1.0 only: the schemas of the spec's development head (the 3.x drafts) rename
//! fields, restructure edges and add enumeration values (`SINGLE` blocking, `RETRIABLE`
//! actions), so speaking them would be another module, not a flag.

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::time::Timestamp;
use crate::topic::{Subtopic, VehicleId};

/// The protocol version written into every header this crate builds.
pub const PROTOCOL_VERSION: &str = "2.1.0";

/// A message that could not be read: not JSON, a required field missing, or a value of the wrong
/// type or outside an enumeration.
#[derive(Debug, thiserror::Error)]
#[error("invalid VDA 5050 {subtopic} message: {source}")]
pub struct MessageError {
    /// The topic whose message this was meant to be.
    pub subtopic: Subtopic,
    /// What serde found wrong, with the field's name.
    #[source]
    pub source: serde_json::Error,
}

fn parse<T: DeserializeOwned>(subtopic: Subtopic, json: &str) -> Result<T, MessageError> {
    serde_json::from_str(json).map_err(|source| MessageError { subtopic, source })
}

fn to_json<T: Serialize>(message: &T) -> String {
    // Our types hold only strings, numbers, booleans, sequences and string-keyed maps, which
    // serde_json always serialises; a failure here would be a bug in a derive, not bad input.
    serde_json::to_string(message).expect("VDA 5050 messages always serialise")
}

/// The header every VDA 5050 message starts with.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Header {
    /// Counts the messages sent on one topic, one more with each message (see
    /// [`HeaderCounter`](crate::HeaderCounter)).
    pub header_id: u32,
    /// When the message was sent, ISO 8601 / RFC 3339, e.g. `2026-12-15T22:50:46.123Z`. Kept as
    /// the sender wrote it: an incoming message is not refused over its clock format.
    pub timestamp: String,
    /// The protocol version, `major.minor.patch`.
    pub version: String,
    /// The vehicle's manufacturer, as in the topic.
    pub manufacturer: String,
    /// The vehicle's serial number, as in the topic.
    pub serial_number: String,
}

impl Header {
    /// A header of this crate's [`PROTOCOL_VERSION`] for a message to (or about) `vehicle`.
    pub fn new(vehicle: &VehicleId, header_id: u32, timestamp: &Timestamp) -> Self {
        Self {
            header_id,
            timestamp: timestamp.as_str().to_owned(),
            version: PROTOCOL_VERSION.to_owned(),
            manufacturer: vehicle.manufacturer().to_owned(),
            serial_number: vehicle.serial_number().to_owned(),
        }
    }
}

/// Whether an action may run while the vehicle drives or other actions run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "UPPERCASE")]
pub enum BlockingType {
    /// In parallel with other actions and with driving.
    None,
    /// In parallel with other actions, but not while driving.
    Soft,
    /// Alone: no other action and no driving while it runs.
    Hard,
}

/// The value of an action parameter: any JSON value but `null`, which the schema forbids.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ParameterValue {
    /// `true` or `false`.
    Bool(bool),
    /// A number (durations in seconds, heights in metres, ...).
    Number(f64),
    /// A string (a station type, a load id, ...).
    String(String),
    /// An array of any JSON values.
    Array(Vec<serde_json::Value>),
    /// An object.
    Object(serde_json::Map<String, serde_json::Value>),
}

/// One `key: value` parameter of an action.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActionParameter {
    /// The parameter's name, e.g. `duration` or `loadType`.
    pub key: String,
    /// Its value.
    pub value: ParameterValue,
}

impl ActionParameter {
    /// A numeric parameter.
    pub fn number(key: &str, value: f64) -> Self {
        Self { key: key.to_owned(), value: ParameterValue::Number(value) }
    }

    /// A string parameter.
    pub fn string(key: &str, value: &str) -> Self {
        Self { key: key.to_owned(), value: ParameterValue::String(value.to_owned()) }
    }
}

/// An action on a node, on an edge, or sent at once as an instant action.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Action {
    /// What to do: `pick`, `drop`, `cancelOrder`, ... (the spec's predefined names or the
    /// vehicle's own).
    pub action_type: String,
    /// Identifies the action in the vehicle's `actionStates`; unique.
    pub action_id: String,
    /// Whether it may run while driving or alongside other actions.
    pub blocking_type: BlockingType,
    /// Its parameters; left out of the JSON when empty.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub action_parameters: Vec<ActionParameter>,
}

/// Where a node is, in metres in the map's frame (see [`MapFrame`](crate::MapFrame)).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct NodePosition {
    /// x in metres.
    pub x: f64,
    /// y in metres.
    pub y: f64,
    /// The heading the vehicle must take on the node, radians in [-π, π], counter-clockwise
    /// from the x axis; `None` lets the vehicle choose.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub theta: Option<f64>,
    /// How far from the node, in metres, the vehicle may pass and still count it as traversed;
    /// `None` leaves the vehicle's own tolerance.
    #[serde(default, rename = "allowedDeviationXY", skip_serializing_if = "Option::is_none")]
    pub allowed_deviation_xy: Option<f64>,
    /// The map the position is on.
    pub map_id: String,
}

/// A node of an order: a place to pass or stop at, with the actions to run there.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Node {
    /// The node's name; the same node may appear more than once in an order.
    pub node_id: String,
    /// Its place in the order: nodes and edges share one count, nodes even, edges odd.
    pub sequence_id: u32,
    /// `true`: part of the base (the vehicle may drive there); `false`: horizon.
    pub released: bool,
    /// Where it is; optional in the spec (line-guided vehicles know their nodes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub node_position: Option<NodePosition>,
    /// The actions to run on the node, in order.
    pub actions: Vec<Action>,
}

/// An edge of an order: the way from one node to the next.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Edge {
    /// The edge's name.
    pub edge_id: String,
    /// Its place in the order: between its two nodes' sequence ids.
    pub sequence_id: u32,
    /// `true`: part of the base; `false`: horizon.
    pub released: bool,
    /// The node it leaves.
    pub start_node_id: String,
    /// The node it reaches.
    pub end_node_id: String,
    /// Its length in metres, when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub length: Option<f64>,
    /// The actions to run while on the edge.
    pub actions: Vec<Action>,
}

/// The `order` message: nodes to visit and edges between them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Order {
    /// The message header.
    #[serde(flatten)]
    pub header: Header,
    /// Names the order; the same for all its updates.
    pub order_id: String,
    /// Counts the updates of one order, from 0.
    pub order_update_id: u32,
    /// The zone set the vehicle must use, if zones are used.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub zone_set_id: Option<String>,
    /// The nodes, in sequence order.
    pub nodes: Vec<Node>,
    /// The edges, in sequence order; empty for a one-node order.
    pub edges: Vec<Edge>,
}

impl Order {
    /// Reads an order from JSON.
    pub fn from_json(json: &str) -> Result<Self, MessageError> {
        parse(Subtopic::Order, json)
    }

    /// The order as JSON, as sent on the `order` topic. (A number that is not finite would be
    /// written as `null`, which no schema accepts; orders from [`build_order`](crate::build_order)
    /// have none.)
    pub fn to_json(&self) -> String {
        to_json(self)
    }

    /// Every action of the order, nodes' and edges' alike, in sequence order.
    pub fn actions(&self) -> impl Iterator<Item = &Action> {
        let nodes = self.nodes.iter().map(|n| (n.sequence_id, n.actions.as_slice()));
        let edges = self.edges.iter().map(|e| (e.sequence_id, e.actions.as_slice()));
        let mut parts: Vec<(u32, &[Action])> = nodes.chain(edges).collect();
        parts.sort_by_key(|&(sequence_id, _)| sequence_id);
        parts.into_iter().flat_map(|(_, actions)| actions)
    }
}

/// The `instantActions` message: actions to run now, outside any order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct InstantActions {
    /// The message header.
    #[serde(flatten)]
    pub header: Header,
    /// The actions, in order.
    pub actions: Vec<Action>,
}

impl InstantActions {
    /// Instant actions for `vehicle`.
    pub fn new(
        vehicle: &VehicleId,
        header_id: u32,
        timestamp: &Timestamp,
        actions: Vec<Action>,
    ) -> Self {
        Self { header: Header::new(vehicle, header_id, timestamp), actions }
    }

    /// One `cancelOrder` action (HARD): the vehicle stops its order at the next node.
    pub fn cancel_order(
        vehicle: &VehicleId,
        header_id: u32,
        timestamp: &Timestamp,
        action_id: &str,
    ) -> Self {
        Self::new(vehicle, header_id, timestamp, vec![instant("cancelOrder", action_id)])
    }

    /// One `stateRequest` action (NONE): the vehicle sends a `state` at once.
    pub fn state_request(
        vehicle: &VehicleId,
        header_id: u32,
        timestamp: &Timestamp,
        action_id: &str,
    ) -> Self {
        let mut action = instant("stateRequest", action_id);
        action.blocking_type = BlockingType::None;
        Self::new(vehicle, header_id, timestamp, vec![action])
    }

    /// Reads instant actions from JSON.
    pub fn from_json(json: &str) -> Result<Self, MessageError> {
        parse(Subtopic::InstantActions, json)
    }

    /// The message as JSON, as sent on the `instantActions` topic.
    pub fn to_json(&self) -> String {
        to_json(self)
    }
}

fn instant(action_type: &str, action_id: &str) -> Action {
    Action {
        action_type: action_type.to_owned(),
        action_id: action_id.to_owned(),
        blocking_type: BlockingType::Hard,
        action_parameters: Vec::new(),
    }
}

/// How far an action has got, as the vehicle reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "UPPERCASE")]
pub enum ActionStatus {
    /// Received, not started (its node not reached yet).
    Waiting,
    /// Being prepared.
    Initializing,
    /// Running.
    Running,
    /// Paused by a `startPause` instant action or an external trigger. The 2.1.0 JSON schema
    /// omits this value although the spec's text has it (and the later schema lists it), so it
    /// is accepted on input; a state holding it does not validate against the 2.1.0 schema.
    Paused,
    /// Done.
    Finished,
    /// Could not be done, or was cancelled.
    Failed,
}

impl ActionStatus {
    /// Waiting, initialising, running or paused: not over yet.
    pub fn is_active(self) -> bool {
        !matches!(self, Self::Finished | Self::Failed)
    }
}

/// Who is in control of the vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "UPPERCASE")]
pub enum OperatingMode {
    /// Master control is in full control: the only mode in which the vehicle takes orders.
    Automatic,
    /// Master control drives, a person controls speed.
    SemiAutomatic,
    /// A person drives.
    Manual,
    /// Being serviced.
    Service,
    /// Being taught (e.g. mapping).
    TeachIn,
}

/// How bad a reported error is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "UPPERCASE")]
pub enum ErrorLevel {
    /// The vehicle goes on working.
    Warning,
    /// The vehicle cannot go on without help.
    Fatal,
}

/// An error the vehicle reports.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct VehicleError {
    /// What kind of error, in the vehicle's words.
    pub error_type: String,
    /// How bad it is.
    pub error_level: ErrorLevel,
    /// What the error is about (an order, a node, an action, ...); left out of the JSON when
    /// empty.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub error_references: Vec<ErrorReference>,
    /// A description for people, if given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error_description: Option<String>,
}

/// What an error refers to: a key such as `orderId`, `nodeId` or `actionId` and its value.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct ErrorReference {
    /// The kind of reference, e.g. `orderId`.
    pub reference_key: String,
    /// The referenced id.
    pub reference_value: String,
}

impl ErrorReference {
    /// A reference `key: value`.
    pub fn new(key: &str, value: &str) -> Self {
        Self { reference_key: key.to_owned(), reference_value: value.to_owned() }
    }
}

/// The vehicle's progress on one action.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct ActionState {
    /// The action's id, as sent.
    pub action_id: String,
    /// The action's type, if the vehicle repeats it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub action_type: Option<String>,
    /// How far it has got.
    pub action_status: ActionStatus,
    /// What came of it, if the vehicle says.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub result_description: Option<String>,
}

/// A node of the current order that the vehicle has not passed yet.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct NodeState {
    /// The node's id.
    pub node_id: String,
    /// Its sequence id in the order.
    pub sequence_id: u32,
    /// Base (`true`) or horizon (`false`).
    pub released: bool,
    /// Where it is, if the vehicle says.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub node_position: Option<NodePosition>,
}

/// An edge of the current order that the vehicle has not finished yet.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct EdgeState {
    /// The edge's id.
    pub edge_id: String,
    /// Its sequence id in the order.
    pub sequence_id: u32,
    /// Base (`true`) or horizon (`false`).
    pub released: bool,
}

/// The battery.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct BatteryState {
    /// State of charge in percent (0–100).
    pub battery_charge: f64,
    /// Whether it is charging.
    pub charging: bool,
}

/// What the vehicle's localisation says about where it is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct AgvPosition {
    /// x in metres.
    pub x: f64,
    /// y in metres.
    pub y: f64,
    /// Heading in radians, counter-clockwise from the x axis.
    pub theta: f64,
    /// The map the position is on.
    pub map_id: String,
    /// `false` until the vehicle has localised itself; the position means nothing before.
    pub position_initialized: bool,
}

/// The vehicle's velocity in its own frame: x forward, y to the left.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Velocity {
    /// Forward speed in m/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vx: Option<f64>,
    /// Sideways speed in m/s (to the left).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vy: Option<f64>,
    /// Turning rate in rad/s, counter-clockwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub omega: Option<f64>,
}

/// A load the vehicle carries. Every field is optional in the spec.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Load {
    /// The load's id (barcode, RFID), if known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub load_id: Option<String>,
    /// Its type, if known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub load_type: Option<String>,
    /// Which of the vehicle's load places holds it, for vehicles with more than one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub load_position: Option<String>,
}

/// Which emergency stop is pressed, if any.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "UPPERCASE")]
pub enum EStop {
    /// Acknowledged automatically (e.g. a bumper).
    AutoAck,
    /// Must be acknowledged by hand at the vehicle.
    Manual,
    /// Must be acknowledged remotely.
    Remote,
    /// No emergency stop.
    None,
}

/// The safety-related part of the state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct SafetyState {
    /// Which emergency stop is active.
    pub e_stop: EStop,
    /// Whether a protective field is violated.
    pub field_violation: bool,
}

/// The `state` message: what the vehicle is doing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct State {
    /// The message header.
    #[serde(flatten)]
    pub header: Header,
    /// The current or last order; empty if the vehicle has had none.
    pub order_id: String,
    /// The update of that order the vehicle knows.
    pub order_update_id: u32,
    /// The zone set in use, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub zone_set_id: Option<String>,
    /// The node last reached, or empty.
    pub last_node_id: String,
    /// That node's sequence id, or 0.
    pub last_node_sequence_id: u32,
    /// Nodes of the order still to pass; empty when the order is done.
    pub node_states: Vec<NodeState>,
    /// Edges of the order still to drive.
    pub edge_states: Vec<EdgeState>,
    /// Whether the vehicle is moving.
    pub driving: bool,
    /// Whether it is paused (by instant action or a button), if it says.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub paused: Option<bool>,
    /// Whether it asks for more base nodes, if it says.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub new_base_request: Option<bool>,
    /// Metres driven since the last node, if it says.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distance_since_last_node: Option<f64>,
    /// Where it is, if it knows.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub agv_position: Option<AgvPosition>,
    /// How fast it moves, if it says.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity: Option<Velocity>,
    /// What it carries: `None` if it cannot tell, empty if it carries nothing.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub loads: Option<Vec<Load>>,
    /// The state of the current order's actions and of instant actions.
    pub action_states: Vec<ActionState>,
    /// The battery.
    pub battery_state: BatteryState,
    /// Who is in control.
    pub operating_mode: OperatingMode,
    /// Errors, warnings and fatal ones.
    pub errors: Vec<VehicleError>,
    /// Emergency stops and protective fields.
    pub safety_state: SafetyState,
}

impl State {
    /// Reads a state from JSON; fields this type does not model are ignored.
    pub fn from_json(json: &str) -> Result<Self, MessageError> {
        parse(Subtopic::State, json)
    }

    /// The state as JSON (for simulated vehicles and tests).
    pub fn to_json(&self) -> String {
        to_json(self)
    }
}

/// Whether the vehicle is connected to the broker.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "UPPERCASE")]
pub enum ConnectionState {
    /// Connected.
    Online,
    /// Disconnected on purpose.
    Offline,
    /// The connection was lost (the broker's last will).
    ConnectionBroken,
}

impl ConnectionState {
    /// The spec's name, as in JSON: `ONLINE`, `OFFLINE`, `CONNECTIONBROKEN`.
    pub fn as_str(self) -> &'static str {
        match self {
            ConnectionState::Online => "ONLINE",
            ConnectionState::Offline => "OFFLINE",
            ConnectionState::ConnectionBroken => "CONNECTIONBROKEN",
        }
    }
}

/// The `connection` message.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Connection {
    /// The message header.
    #[serde(flatten)]
    pub header: Header,
    /// The connection's state.
    pub connection_state: ConnectionState,
}

impl Connection {
    /// A connection message about `vehicle` (as a vehicle, or its last will, sends it).
    pub fn new(
        vehicle: &VehicleId,
        header_id: u32,
        timestamp: &Timestamp,
        connection_state: ConnectionState,
    ) -> Self {
        Self { header: Header::new(vehicle, header_id, timestamp), connection_state }
    }

    /// Reads a connection message from JSON.
    pub fn from_json(json: &str) -> Result<Self, MessageError> {
        parse(Subtopic::Connection, json)
    }

    /// The message as JSON.
    pub fn to_json(&self) -> String {
        to_json(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::schema;

    /// A state as a real vehicle could send it: schema-valid, with fields this crate does not
    /// model (maps, loads, velocity, information, a vendor's extension, extra sub-fields).
    const VEHICLE_STATE: &str = r#"{
        "headerId": 4711,
        "timestamp": "2026-12-15T22:50:46.12+01:00",
        "version": "2.1.0",
        "manufacturer": "acme",
        "serialNumber": "agv-007",
        "maps": [{"mapId": "floor1", "mapVersion": "3", "mapStatus": "ENABLED"}],
        "orderId": "task-17",
        "orderUpdateId": 0,
        "zoneSetId": "default",
        "lastNodeId": "c3_4",
        "lastNodeSequenceId": 2,
        "driving": true,
        "paused": false,
        "newBaseRequest": false,
        "distanceSinceLastNode": 0.4,
        "operatingMode": "AUTOMATIC",
        "nodeStates": [
            {"nodeId": "c4_4", "sequenceId": 4, "released": true, "nodeDescription": "aisle",
             "nodePosition": {"x": 2.25, "y": 1.75, "mapId": "floor1"}}
        ],
        "edgeStates": [
            {"edgeId": "c3_4-c4_4", "sequenceId": 3, "released": true,
             "trajectory": {"degree": 1, "knotVector": [0, 1], "controlPoints": [{"x": 1, "y": 2}]}}
        ],
        "agvPosition": {"x": 1.9, "y": 1.75, "theta": 0.01, "mapId": "floor1",
                        "positionInitialized": true, "localizationScore": 0.9},
        "velocity": {"vx": 0.5, "vy": 0, "omega": 0},
        "loads": [{"loadId": "pallet-1", "weight": 120}],
        "actionStates": [
            {"actionId": "task-17-pick", "actionType": "pick", "actionStatus": "FINISHED",
             "resultDescription": "ok"},
            {"actionId": "task-17-drop", "actionStatus": "WAITING"}
        ],
        "batteryState": {"batteryCharge": 81.5, "batteryVoltage": 48.1, "charging": false},
        "errors": [
            {"errorType": "lowLocalization", "errorLevel": "WARNING",
             "errorReferences": [{"referenceKey": "nodeId", "referenceValue": "c3_4"}]}
        ],
        "information": [{"infoType": "debug", "infoLevel": "DEBUG"}],
        "safetyState": {"eStop": "NONE", "fieldViolation": false},
        "acmeVendorField": {"anything": [1, 2, 3]}
    }"#;

    #[test]
    fn a_vehicle_state_with_unmodelled_fields_parses() {
        schema::check("state", VEHICLE_STATE);
        let state = State::from_json(VEHICLE_STATE).unwrap();
        assert_eq!(state.header.header_id, 4711);
        assert_eq!(state.header.serial_number, "agv-007");
        assert_eq!(state.order_id, "task-17");
        assert_eq!((state.last_node_id.as_str(), state.last_node_sequence_id), ("c3_4", 2));
        assert_eq!(state.node_states.len(), 1);
        assert_eq!(state.node_states[0].node_position.as_ref().unwrap().x, 2.25);
        assert_eq!(state.edge_states[0].edge_id, "c3_4-c4_4");
        assert_eq!(state.operating_mode, OperatingMode::Automatic);
        assert_eq!(state.action_states[1].action_status, ActionStatus::Waiting);
        assert_eq!(state.errors[0].error_level, ErrorLevel::Warning);
        assert_eq!(state.battery_state.battery_charge, 81.5);
        assert_eq!(state.agv_position.as_ref().unwrap().map_id, "floor1");
        assert_eq!(state.safety_state.e_stop, EStop::None);
        assert_eq!(state.paused, Some(false));
        assert_eq!(state.distance_since_last_node, Some(0.4));
        assert_eq!(state.velocity.as_ref().unwrap().vx, Some(0.5));
        assert_eq!(state.loads.as_ref().unwrap()[0].load_id.as_deref(), Some("pallet-1"));
        assert_eq!(state.errors[0].error_references, [ErrorReference::new("nodeId", "c3_4")]);
    }

    #[test]
    fn a_state_we_serialise_validates_and_reads_back() {
        let state = State::from_json(VEHICLE_STATE).unwrap();
        let json = state.to_json();
        schema::check("state", &json);
        assert_eq!(State::from_json(&json).unwrap(), state);
    }

    #[test]
    fn a_state_missing_required_fields_is_refused_by_name() {
        let check = |field: &str| {
            let mut value: serde_json::Value = serde_json::from_str(VEHICLE_STATE).unwrap();
            value.as_object_mut().unwrap().remove(field);
            let err = State::from_json(&value.to_string()).unwrap_err();
            assert_eq!(err.subtopic, Subtopic::State);
            let message = err.to_string();
            assert!(message.contains(&format!("missing field `{field}`")), "{field}: {message}");
            assert!(message.starts_with("invalid VDA 5050 state message"), "{message}");
        };
        for field in ["headerId", "lastNodeId", "nodeStates", "actionStates", "safetyState"] {
            check(field);
        }
    }

    #[test]
    fn values_outside_the_spec_are_refused() {
        let check = |from: &str, to: &str| {
            assert!(VEHICLE_STATE.contains(from), "{from}");
            let json = VEHICLE_STATE.replacen(from, to, 1);
            let err = State::from_json(&json).unwrap_err();
            assert_eq!(err.subtopic, Subtopic::State, "{to}");
        };
        check(r#""operatingMode": "AUTOMATIC""#, r#""operatingMode": "AUTOPILOT""#);
        check(r#""actionStatus": "WAITING""#, r#""actionStatus": "waiting""#);
        check(r#""lastNodeSequenceId": 2"#, r#""lastNodeSequenceId": -1"#);
        check(r#""driving": true"#, r#""driving": "yes""#);
        assert!(State::from_json("not json").is_err());
    }

    #[test]
    fn paused_actions_are_read_although_the_2_1_0_schema_omits_them() {
        let json = VEHICLE_STATE.replacen(
            r#""actionStatus": "WAITING""#,
            r#""actionStatus": "PAUSED""#,
            1,
        );
        let state = State::from_json(&json).unwrap();
        assert_eq!(state.action_states[1].action_status, ActionStatus::Paused);
        if let Some(errors) = schema::violations("state", &json) {
            assert_eq!(errors.len(), 1, "{errors:?}");
        }
    }

    #[test]
    fn enumerations_use_the_spec_names() {
        let names = |value: serde_json::Value| value.as_str().unwrap().to_owned();
        let check = |value: serde_json::Value, expected: &str| assert_eq!(names(value), expected);
        check(serde_json::json!(ConnectionState::ConnectionBroken), "CONNECTIONBROKEN");
        for c in
            [ConnectionState::Online, ConnectionState::Offline, ConnectionState::ConnectionBroken]
        {
            assert_eq!(serde_json::json!(c), c.as_str());
        }
        check(serde_json::json!(OperatingMode::SemiAutomatic), "SEMIAUTOMATIC");
        check(serde_json::json!(OperatingMode::TeachIn), "TEACHIN");
        check(serde_json::json!(EStop::AutoAck), "AUTOACK");
        check(serde_json::json!(BlockingType::Hard), "HARD");
        check(serde_json::json!(ActionStatus::Initializing), "INITIALIZING");
    }

    #[test]
    fn instant_actions_validate() {
        let vehicle = VehicleId::new("acme", "agv-007").unwrap();
        let now = Timestamp::from_unix_millis(1_797_375_046_123);
        let mut with_parameters = InstantActions::cancel_order(&vehicle, 3, &now, "cancel-1");
        with_parameters.actions.push(Action {
            action_type: "vendorThing".into(),
            action_id: "thing-1".into(),
            blocking_type: BlockingType::Soft,
            action_parameters: vec![
                ActionParameter::number("duration", 1.5),
                ActionParameter::string("side", "left"),
                ActionParameter { key: "b".into(), value: ParameterValue::Bool(true) },
                ActionParameter {
                    key: "a".into(),
                    value: ParameterValue::Array(vec![
                        serde_json::json!(1),
                        serde_json::json!(null),
                    ]),
                },
                ActionParameter {
                    key: "o".into(),
                    value: ParameterValue::Object(serde_json::Map::new()),
                },
            ],
        });
        for message in [
            InstantActions::cancel_order(&vehicle, 0, &now, "cancel-1"),
            InstantActions::state_request(&vehicle, 1, &now, "state-1"),
            with_parameters,
        ] {
            let json = message.to_json();
            schema::check("instantActions", &json);
            assert_eq!(InstantActions::from_json(&json).unwrap(), message);
        }
        let cancel = InstantActions::cancel_order(&vehicle, 7, &now, "c");
        assert_eq!(cancel.header.header_id, 7);
        assert_eq!(cancel.header.version, PROTOCOL_VERSION);
        assert_eq!(cancel.header.timestamp, "2026-12-15T22:50:46.123Z");
        assert_eq!(cancel.actions[0].action_type, "cancelOrder");
    }

    #[test]
    fn a_null_parameter_value_is_refused() {
        let json = r#"{"headerId":0,"timestamp":"2026-01-01T00:00:00Z","version":"2.1.0",
            "manufacturer":"m","serialNumber":"s","actions":[{"actionType":"x","actionId":"1",
            "blockingType":"NONE","actionParameters":[{"key":"k","value":null}]}]}"#;
        let err = InstantActions::from_json(json).unwrap_err();
        assert_eq!(err.subtopic, Subtopic::InstantActions);
    }

    #[test]
    fn connection_messages_read_and_write() {
        let json = r#"{"headerId":9,"timestamp":"2026-01-01T00:00:00Z","version":"2.1.0",
            "manufacturer":"acme","serialNumber":"agv-007","connectionState":"CONNECTIONBROKEN"}"#;
        let connection = Connection::from_json(json).unwrap();
        assert_eq!(connection.connection_state, ConnectionState::ConnectionBroken);
        let vehicle = VehicleId::new("acme", "agv-007").unwrap();
        let built = Connection::new(
            &vehicle,
            9,
            &Timestamp::parse("2026-01-01T00:00:00Z").unwrap(),
            ConnectionState::ConnectionBroken,
        );
        assert_eq!(built, connection);
        assert_eq!(Connection::from_json(&connection.to_json()).unwrap(), connection);
        let err = Connection::from_json(&json.replace("CONNECTIONBROKEN", "BROKEN")).unwrap_err();
        assert_eq!(err.subtopic, Subtopic::Connection);
    }
}
