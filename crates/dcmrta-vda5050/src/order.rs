//! Orders for one pickup-and-delivery task: drive the planned cells to the pickup, `pick`,
//! drive on to the drop, `drop`.
//!
//! Each cell of the path becomes a node at the cell's centre (consecutive repeats merged), and
//! each step between two nodes an edge. Sequence ids run 0, 1, 2, ... along the order, nodes
//! even and edges odd, as the spec has them. Everything is released: the whole path is base,
//! there is no horizon, and the order is never updated (`orderUpdateId` 0), so a new task is a
//! new order. Node ids name cells (`c{x}_{y}`, column then row, see [`node_id`]); a cell the
//! path passes twice is one node id under two sequence ids, as the spec allows.

use dcmrta_layout::Cell;

use crate::frame::{FrameError, MapFrame};
use crate::message::{Action, ActionParameter, BlockingType, Edge, Header, Node, Order};
use crate::time::Timestamp;
use crate::topic::VehicleId;

/// The action type of loading at the pickup node (predefined by the spec).
pub const PICK: &str = "pick";
/// The action type of unloading at the final node (predefined by the spec).
pub const DROP: &str = "drop";
/// The parameter that carries a pick's or drop's planned duration in seconds. Not one of the
/// spec's predefined parameters of `pick` and `drop`: vehicles that do not know it ignore it,
/// simulated ones can use it.
pub const DURATION_KEY: &str = "duration";

/// Which leg of a transport.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Leg {
    /// From where the vehicle is to the pickup.
    ToPickup,
    /// From the pickup to the drop.
    ToDrop,
}

/// A transport that cannot become an order.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OrderError {
    /// The order id is empty.
    #[error("the order id is empty")]
    EmptyOrderId,
    /// A leg has no cells; a leg of one cell (already there) is fine.
    #[error("the path {} has no cells", match .0 { Leg::ToPickup => "to the pickup", Leg::ToDrop => "to the drop" })]
    EmptyPath(Leg),
    /// A duration that is negative or not finite.
    #[error("a duration must be finite and non-negative, not {0} s")]
    Duration(f64),
    /// The path has more nodes than sequence ids can count.
    #[error("the path has {0} nodes, more than an order's sequence ids can count")]
    TooLong(usize),
    /// A cell of the path is off the map.
    #[error(transparent)]
    Frame(#[from] FrameError),
}

/// One pickup-and-delivery task, planned: what [`build_order`] turns into an order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transport<'a> {
    /// The order's id; the pick and drop action ids are made from it, so it should be unique
    /// per order.
    pub order_id: &'a str,
    /// The cells from the vehicle's cell to the pickup, both included; one cell if the vehicle
    /// is at the pickup already.
    pub path_to_pickup: &'a [Cell],
    /// The cells from the pickup to the drop, both included (a leading pickup cell is merged
    /// with the last cell of `path_to_pickup`).
    pub path_to_drop: &'a [Cell],
    /// The planned duration of the pick in seconds, sent as the `duration` parameter.
    pub pick_duration_s: Option<f64>,
    /// The planned duration of the drop in seconds, sent as the `duration` parameter.
    pub drop_duration_s: Option<f64>,
}

/// The node id of a cell: `c{x}_{y}`, e.g. `c12_5` for column 12, row 5.
pub fn node_id(cell: Cell) -> String {
    format!("c{}_{}", cell.x, cell.y)
}

/// The edge id from one cell to the next: `c{x}_{y}-c{x}_{y}`, e.g. `c12_5-c13_5`.
pub fn edge_id(from: Cell, to: Cell) -> String {
    format!("{}-{}", node_id(from), node_id(to))
}

/// The id of an order's pick action: `{order_id}-pick`.
pub fn pick_action_id(order_id: &str) -> String {
    format!("{order_id}-{PICK}")
}

/// The id of an order's drop action: `{order_id}-drop`.
pub fn drop_action_id(order_id: &str) -> String {
    format!("{order_id}-{DROP}")
}

/// The order that drives `vehicle` through `transport` on `frame`'s map, with `header_id`
/// (from the vehicle's `order` [`HeaderCounter`](crate::HeaderCounter)) and `timestamp`.
pub fn build_order(
    vehicle: &VehicleId,
    transport: &Transport<'_>,
    frame: &MapFrame,
    header_id: u32,
    timestamp: &Timestamp,
) -> Result<Order, OrderError> {
    let order_id = transport.order_id;
    if order_id.is_empty() {
        return Err(OrderError::EmptyOrderId);
    }
    if transport.path_to_pickup.is_empty() {
        return Err(OrderError::EmptyPath(Leg::ToPickup));
    }
    if transport.path_to_drop.is_empty() {
        return Err(OrderError::EmptyPath(Leg::ToDrop));
    }
    let pick = handling(PICK, pick_action_id(order_id), transport.pick_duration_s)?;
    let drop = handling(DROP, drop_action_id(order_id), transport.drop_duration_s)?;

    let mut cells = transport.path_to_pickup.to_vec();
    cells.dedup();
    // Merging repeats inside the drop leg, or of its first cell with the pickup, never moves
    // the pickup: it stays the last cell of the first leg.
    let pick_index = cells.len() - 1;
    cells.extend_from_slice(transport.path_to_drop);
    cells.dedup();
    let drop_index = cells.len() - 1;
    if u32::try_from(2 * drop_index).is_err() {
        return Err(OrderError::TooLong(cells.len()));
    }

    let mut nodes = Vec::with_capacity(cells.len());
    for (i, &cell) in cells.iter().enumerate() {
        let mut actions = Vec::new();
        if i == pick_index {
            actions.push(pick.clone());
        }
        if i == drop_index {
            actions.push(drop.clone());
        }
        nodes.push(Node {
            node_id: node_id(cell),
            sequence_id: sequence_id(2 * i),
            released: true,
            node_position: Some(frame.node_position(cell)?),
            actions,
        });
    }
    let edges = cells
        .windows(2)
        .enumerate()
        .map(|(i, step)| {
            let (from, to) = (step[0], step[1]);
            let length = distance_m(frame, from, to)?;
            Ok(Edge {
                edge_id: edge_id(from, to),
                sequence_id: sequence_id(2 * i + 1),
                released: true,
                start_node_id: node_id(from),
                end_node_id: node_id(to),
                length: Some(length),
                actions: Vec::new(),
            })
        })
        .collect::<Result<Vec<_>, FrameError>>()?;

    Ok(Order {
        header: Header::new(vehicle, header_id, timestamp),
        order_id: order_id.to_owned(),
        order_update_id: 0,
        zone_set_id: None,
        nodes,
        edges,
    })
}

fn handling(
    action_type: &str,
    action_id: String,
    duration_s: Option<f64>,
) -> Result<Action, OrderError> {
    let mut action_parameters = Vec::new();
    if let Some(duration) = duration_s {
        if !(duration.is_finite() && duration >= 0.0) {
            return Err(OrderError::Duration(duration));
        }
        action_parameters.push(ActionParameter::number(DURATION_KEY, duration));
    }
    Ok(Action {
        action_type: action_type.to_owned(),
        action_id,
        blocking_type: BlockingType::Hard,
        action_parameters,
    })
}

fn sequence_id(index: usize) -> u32 {
    // `build_order` checked that the last sequence id fits.
    index as u32
}

fn distance_m(frame: &MapFrame, from: Cell, to: Cell) -> Result<f64, FrameError> {
    let (x0, y0) = frame.centre(from)?;
    let (x1, y1) = frame.centre(to)?;
    Ok((x1 - x0).hypot(y1 - y0))
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    use super::*;
    use crate::schema;

    fn vehicle() -> VehicleId {
        VehicleId::new("acme", "agv-007").unwrap()
    }

    fn frame() -> MapFrame {
        MapFrame::new("floor1", 0.0, 0.0, 1.0, 64, 64).unwrap()
    }

    fn cells(list: &[(u32, u32)]) -> Vec<Cell> {
        list.iter().map(|&(x, y)| Cell::new(x, y)).collect()
    }

    fn build(to_pickup: &[(u32, u32)], to_drop: &[(u32, u32)]) -> Result<Order, OrderError> {
        let (to_pickup, to_drop) = (cells(to_pickup), cells(to_drop));
        let transport = Transport {
            order_id: "task-17",
            path_to_pickup: &to_pickup,
            path_to_drop: &to_drop,
            pick_duration_s: Some(2.0),
            drop_duration_s: None,
        };
        build_order(&vehicle(), &transport, &frame(), 5, &Timestamp::from_unix_millis(0))
    }

    /// Node ids with the action types on each node, in order.
    fn summary(order: &Order) -> Vec<(String, Vec<String>)> {
        let node = |n: &Node| {
            (n.node_id.clone(), n.actions.iter().map(|a| a.action_type.clone()).collect())
        };
        order.nodes.iter().map(node).collect()
    }

    fn plan(list: &[(&str, &[&str])]) -> Vec<(String, Vec<String>)> {
        list.iter()
            .map(|(n, a)| ((*n).to_owned(), a.iter().map(|s| (*s).to_owned()).collect()))
            .collect()
    }

    #[test]
    fn an_order_follows_the_cells_with_pick_and_drop() {
        let order = build(&[(1, 1), (2, 1), (2, 1), (3, 1)], &[(3, 1), (3, 2), (3, 3)]).unwrap();
        schema::check("order", &order.to_json());
        assert_eq!(
            summary(&order),
            plan(&[
                ("c1_1", &[]),
                ("c2_1", &[]),
                ("c3_1", &["pick"]),
                ("c3_2", &[]),
                ("c3_3", &["drop"]),
            ])
        );
        let seq: Vec<u32> = order.nodes.iter().map(|n| n.sequence_id).collect();
        assert_eq!(seq, [0, 2, 4, 6, 8]);
        let edges: Vec<(&str, u32, &str, &str)> = order
            .edges
            .iter()
            .map(|e| {
                (
                    e.edge_id.as_str(),
                    e.sequence_id,
                    e.start_node_id.as_str(),
                    e.end_node_id.as_str(),
                )
            })
            .collect();
        assert_eq!(edges[0], ("c1_1-c2_1", 1, "c1_1", "c2_1"));
        assert_eq!(edges[3], ("c3_2-c3_3", 7, "c3_2", "c3_3"));
        assert_eq!(edges.len(), 4);
        assert!(order.nodes.iter().all(|n| n.released) && order.edges.iter().all(|e| e.released));
        assert_eq!(
            (order.order_id.as_str(), order.order_update_id, order.header.header_id),
            ("task-17", 0, 5)
        );

        let pick = &order.nodes[2].actions[0];
        assert_eq!(
            (pick.action_id.as_str(), pick.blocking_type),
            ("task-17-pick", BlockingType::Hard)
        );
        assert_eq!(pick.action_parameters, [ActionParameter::number("duration", 2.0)]);
        let drop = &order.nodes[4].actions[0];
        assert_eq!(
            (drop.action_id.as_str(), drop.blocking_type),
            ("task-17-drop", BlockingType::Hard)
        );
        assert!(drop.action_parameters.is_empty());

        // Row 1 of a 64-row map with 1 m cells: 62.5 m up; the cell centre in x.
        let position = order.nodes[0].node_position.as_ref().unwrap();
        assert_eq!((position.x, position.y, position.map_id.as_str()), (1.5, 62.5, "floor1"));
        assert_eq!(order.edges[0].length, Some(1.0));
    }

    #[test]
    fn a_vehicle_at_the_pickup_still_gets_a_valid_order() {
        let order = build(&[(3, 1)], &[(3, 1), (4, 2)]).unwrap();
        schema::check("order", &order.to_json());
        assert_eq!(summary(&order), plan(&[("c3_1", &["pick"]), ("c4_2", &["drop"])]));
        assert_eq!(order.edges[0].length, Some(std::f64::consts::SQRT_2));

        // Pickup and drop on one cell: one node, no edges, pick then drop.
        let order = build(&[(3, 1)], &[(3, 1)]).unwrap();
        schema::check("order", &order.to_json());
        assert_eq!(summary(&order), plan(&[("c3_1", &["pick", "drop"])]));
        assert!(order.edges.is_empty());
        assert_eq!(order.actions().count(), 2);
    }

    #[test]
    fn a_cell_passed_twice_keeps_its_id_under_two_sequence_ids() {
        let order = build(&[(1, 1), (2, 1)], &[(2, 1), (1, 1), (1, 2)]).unwrap();
        schema::check("order", &order.to_json());
        let ids: Vec<(&str, u32)> =
            order.nodes.iter().map(|n| (n.node_id.as_str(), n.sequence_id)).collect();
        assert_eq!(ids, [("c1_1", 0), ("c2_1", 2), ("c1_1", 4), ("c1_2", 6)]);
    }

    #[test]
    fn transports_that_cannot_be_orders_are_refused() {
        assert_eq!(build(&[], &[(1, 1)]), Err(OrderError::EmptyPath(Leg::ToPickup)));
        assert_eq!(build(&[(1, 1)], &[]), Err(OrderError::EmptyPath(Leg::ToDrop)));
        assert_eq!(
            build(&[(1, 1), (64, 1)], &[(64, 1)]),
            Err(OrderError::Frame(FrameError::CellOffMap {
                cell: Cell::new(64, 1),
                width: 64,
                height: 64
            }))
        );
        let path = cells(&[(1, 1)]);
        let mut transport = Transport {
            order_id: "",
            path_to_pickup: &path,
            path_to_drop: &path,
            pick_duration_s: None,
            drop_duration_s: None,
        };
        let now = Timestamp::from_unix_millis(0);
        assert_eq!(
            build_order(&vehicle(), &transport, &frame(), 0, &now),
            Err(OrderError::EmptyOrderId)
        );
        transport.order_id = "t";
        for bad in [-1.0, f64::NAN, f64::INFINITY] {
            transport.drop_duration_s = Some(bad);
            let err = build_order(&vehicle(), &transport, &frame(), 0, &now).unwrap_err();
            assert!(matches!(err, OrderError::Duration(d) if d.to_bits() == bad.to_bits()));
        }
    }

    /// A path of `moves` 8-connected steps from `start`, kept on the 64x64 map.
    fn walk(start: (u32, u32), moves: &[(i8, i8)]) -> Vec<Cell> {
        let mut cell = start;
        let mut path = vec![Cell::new(cell.0, cell.1)];
        for &(dx, dy) in moves {
            let step = |v: u32, d: i8| v.saturating_add_signed(i32::from(d)).min(63);
            cell = (step(cell.0, dx), step(cell.1, dy));
            path.push(Cell::new(cell.0, cell.1));
        }
        path
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        #[test]
        fn any_adjacent_path_gives_a_linked_order(
            start in (0u32..64, 0u32..64),
            to_pickup in prop::collection::vec((-1i8..=1, -1i8..=1), 0..20),
            to_drop in prop::collection::vec((-1i8..=1, -1i8..=1), 0..20),
        ) {
            let path_to_pickup = walk(start, &to_pickup);
            let pickup = *path_to_pickup.last().unwrap();
            let path_to_drop = walk((pickup.x, pickup.y), &to_drop);
            let transport = Transport {
                order_id: "p",
                path_to_pickup: &path_to_pickup,
                path_to_drop: &path_to_drop,
                pick_duration_s: None,
                drop_duration_s: Some(1.0),
            };
            let order = build_order(&vehicle(), &transport, &frame(), 0, &Timestamp::from_unix_millis(0)).unwrap();

            // Nodes and edges alternate, node first and last, sequence ids 0, 1, 2, ...
            prop_assert_eq!(order.edges.len() + 1, order.nodes.len());
            for (i, node) in order.nodes.iter().enumerate() {
                prop_assert_eq!(node.sequence_id as usize, 2 * i);
            }
            for (i, edge) in order.edges.iter().enumerate() {
                prop_assert_eq!(edge.sequence_id as usize, 2 * i + 1);
                prop_assert_eq!(&edge.start_node_id, &order.nodes[i].node_id);
                prop_assert_eq!(&edge.end_node_id, &order.nodes[i + 1].node_id);
                prop_assert_ne!(&edge.start_node_id, &edge.end_node_id);
                let length = edge.length.unwrap();
                prop_assert!(length == 1.0 || length == std::f64::consts::SQRT_2, "{}", length);
            }
            // The nodes are the path's cells with consecutive repeats merged.
            let mut expected: Vec<String> = path_to_pickup.iter().chain(&path_to_drop).map(|&c| node_id(c)).collect();
            expected.dedup();
            let got: Vec<String> = order.nodes.iter().map(|n| n.node_id.clone()).collect();
            prop_assert_eq!(got, expected);
            // One pick and one drop, the drop on the last node, ids unique.
            let actions: Vec<&Action> = order.actions().collect();
            prop_assert_eq!(actions.len(), 2);
            prop_assert_eq!(actions[0].action_type.as_str(), PICK);
            prop_assert_eq!(actions[1].action_type.as_str(), DROP);
            prop_assert_ne!(&actions[0].action_id, &actions[1].action_id);
            prop_assert_eq!(order.nodes.last().unwrap().actions.last().unwrap().action_type.as_str(), DROP);
        }
    }

    #[test]
    fn random_paths_validate_against_the_schema() {
        // A few long walks through the schema (the property test above checks the structure
        // of many, without the comparatively slow validator).
        for (seed, start) in [(1u32, (0, 0)), (2, (63, 63)), (3, (31, 7))] {
            let moves: Vec<(i8, i8)> = (0..40u32)
                .map(|i| (((i * seed) % 3) as i8 - 1, (((i + seed) * 7) % 3) as i8 - 1))
                .collect();
            let path = walk(start, &moves);
            let (to_pickup, to_drop) = path.split_at(path.len() / 2);
            let transport = Transport {
                order_id: "walk",
                path_to_pickup: to_pickup,
                path_to_drop: to_drop,
                pick_duration_s: Some(0.0),
                drop_duration_s: Some(3.5),
            };
            let order = build_order(
                &vehicle(),
                &transport,
                &frame(),
                seed,
                &Timestamp::from_unix_millis(0),
            )
            .unwrap();
            schema::check("order", &order.to_json());
            assert_eq!(Order::from_json(&order.to_json()).unwrap(), order);
        }
    }
}
