//! The REST API of the fleet adapter (`dcmrta fleet`): transport orders a warehouse system
//! posts, their status, and the vehicles the adapter tracks.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::allocate::Point;

/// Where a transport order picks up or drops: a layout cell, or a position in metres on the
/// vehicles' map (the cell containing it is meant).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(untagged)]
pub enum Place {
    /// A layout cell: `x` the column, `y` the row (0 at the top).
    Cell(Point),
    /// A point on the vehicles' map, in metres (y up).
    Metres(MapPoint),
}

/// A point on the vehicles' VDA 5050 map.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MapPoint {
    /// Metres along the map's x axis.
    pub x_m: f64,
    /// Metres along the map's y axis (up).
    pub y_m: f64,
}

/// `POST /v1/transport-orders`: move a load from `pickup` to `drop`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NewTransportOrder {
    /// The caller's id for the order: 1 to 64 characters of A-Z a-z 0-9 _ - . ; posting the
    /// same id with the same body again is answered with the stored order, with another body
    /// 409.
    pub id: String,
    /// Where the load is picked up.
    pub pickup: Place,
    /// Where it is dropped.
    pub drop: Place,
}

/// Where a transport order is.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, ToSchema,
)]
#[serde(rename_all = "lowercase")]
pub enum TransportStatus {
    /// Waiting for a free vehicle.
    Queued,
    /// Sent to a vehicle, which has not picked the load yet.
    Assigned,
    /// The vehicle has picked the load and is on its way to the drop.
    Picked,
    /// Dropped: done.
    Delivered,
    /// Given up after the adapter's attempts (see `failure`).
    Failed,
}

impl TransportStatus {
    /// Every status, in lifecycle order.
    pub const ALL: [TransportStatus; 5] = [
        TransportStatus::Queued,
        TransportStatus::Assigned,
        TransportStatus::Picked,
        TransportStatus::Delivered,
        TransportStatus::Failed,
    ];

    /// The lowercase name, as in JSON and the database.
    pub fn as_str(self) -> &'static str {
        match self {
            TransportStatus::Queued => "queued",
            TransportStatus::Assigned => "assigned",
            TransportStatus::Picked => "picked",
            TransportStatus::Delivered => "delivered",
            TransportStatus::Failed => "failed",
        }
    }

    /// The status of a name written by [`TransportStatus::as_str`].
    pub fn parse(name: &str) -> Option<TransportStatus> {
        TransportStatus::ALL.into_iter().find(|s| s.as_str() == name)
    }

    /// Delivered or failed: nothing will happen to the order any more.
    pub fn is_final(self) -> bool {
        matches!(self, TransportStatus::Delivered | TransportStatus::Failed)
    }
}

/// A transport order and how far it has got.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct TransportOrder {
    /// The caller's id.
    pub id: String,
    /// The pickup cell.
    pub pickup: Point,
    /// The drop cell.
    pub drop: Point,
    /// Where it is.
    pub status: TransportStatus,
    /// The vehicle (serial number) it is assigned to, or was delivered by.
    pub vehicle: Option<String>,
    /// The VDA 5050 order id of its current (or last) attempt.
    pub vda_order_id: Option<String>,
    /// How many times it was sent to a vehicle.
    pub attempts: u32,
    /// Why it failed, or why its last attempt was taken back.
    pub failure: Option<String>,
    /// When it was accepted, Unix milliseconds.
    pub submitted_at_ms: i64,
    /// When its current attempt was sent, Unix milliseconds.
    pub assigned_at_ms: Option<i64>,
    /// When the vehicle reported the pick finished, Unix milliseconds.
    pub picked_at_ms: Option<i64>,
    /// When the vehicle reported the drop finished, Unix milliseconds.
    pub delivered_at_ms: Option<i64>,
    /// The travel delay of the delivering attempt: seconds of fleet time from sending the order
    /// to the vehicle until its pick finished (with `--time-scale`, wall seconds times the
    /// scale).
    pub ttd_s: Option<f64>,
}

impl TransportOrder {
    /// A new order from `pickup` to `drop`, queued at `submitted_at_ms`: nothing has happened
    /// to it yet.
    pub fn queued(id: &str, pickup: Point, drop: Point, submitted_at_ms: i64) -> Self {
        Self {
            id: id.to_owned(),
            pickup,
            drop,
            status: TransportStatus::Queued,
            vehicle: None,
            vda_order_id: None,
            attempts: 0,
            failure: None,
            submitted_at_ms,
            assigned_at_ms: None,
            picked_at_ms: None,
            delivered_at_ms: None,
            ttd_s: None,
        }
    }
}

/// What the adapter knows of one vehicle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct VehicleView {
    /// Its serial number (the topic's fourth level).
    pub serial_number: String,
    /// `free`, `busy`, `offline` (connection not online, or no state yet) or `error` (a fatal
    /// error, or not in automatic mode).
    pub condition: String,
    /// Its last `connection` state (`ONLINE`, `OFFLINE`, `CONNECTIONBROKEN`), if any.
    pub connection: Option<String>,
    /// The cell it is in, if it has reported a position on the map.
    pub cell: Option<Point>,
    /// Its position on the map, metres and radians, if it has reported one.
    pub position: Option<VehiclePosition>,
    /// The VDA 5050 order it reports.
    pub order_id: String,
    /// The transport order the adapter has assigned to it.
    pub transport_order: Option<String>,
    /// Battery charge in percent.
    pub battery_charge: Option<f64>,
    /// The types of the errors it reports.
    pub errors: Vec<String>,
    /// When its last state arrived, Unix milliseconds.
    pub last_state_ms: Option<i64>,
}

/// A vehicle's reported pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct VehiclePosition {
    /// The map the position is on.
    pub map_id: String,
    /// Metres.
    pub x: f64,
    /// Metres.
    pub y: f64,
    /// Heading, radians counter-clockwise from x.
    pub theta: f64,
}

/// `GET /v1/vehicles`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct VehicleList {
    /// Every vehicle seen, by serial number.
    pub vehicles: Vec<VehicleView>,
}

/// `GET /readyz` of the fleet adapter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct FleetReady {
    /// Connected to the MQTT broker and subscribed.
    pub mqtt: bool,
    /// The database answers.
    pub database: bool,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn places_parse_as_cells_or_metres_and_nothing_else() {
        let cell: Place = serde_json::from_str(r#"{"x": 3, "y": 4}"#).unwrap();
        assert_eq!(cell, Place::Cell(Point { x: 3, y: 4 }));
        let metres: Place = serde_json::from_str(r#"{"x_m": 3.5, "y_m": 4.25}"#).unwrap();
        assert_eq!(metres, Place::Metres(MapPoint { x_m: 3.5, y_m: 4.25 }));
        for bad in
            [r#"{"x": 3}"#, r#"{"x": -1, "y": 2}"#, r#"{"x_m": 1}"#, r#"{"x": 1, "y": 2, "z": 3}"#]
        {
            assert!(serde_json::from_str::<Place>(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn statuses_round_trip_through_their_names() {
        for s in TransportStatus::ALL {
            assert_eq!(TransportStatus::parse(s.as_str()), Some(s));
            assert_eq!(serde_json::to_string(&s).unwrap(), format!("\"{}\"", s.as_str()));
        }
        assert_eq!(TransportStatus::parse("lost"), None);
    }
}
