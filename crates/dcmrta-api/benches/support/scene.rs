//! The allocate request the service benches send: layout A, a 10-task queue and a fleet of
//! robots spread over its free rows, robot 1 free. Shared by `benches/messages.rs` of this
//! crate and the workspace's `benches/ws_roundtrip.rs` (as `benches/service_load.sh` sends it).

use dcmrta_api::{AllocateBody, Point, RobotBody, TaskBody};

/// Free rows of layout A (the shelves are rows 6–7, 14–15, …, 54–55), as in service_load.sh.
const ROWS: [u32; 10] = [1, 3, 10, 12, 18, 26, 34, 42, 50, 58];

/// The request for `policy` with `fleet` robots.
pub fn allocate_body(policy: &str, fleet: u32) -> AllocateBody {
    let at = |x: u32, y: u32| Point { x, y };
    let mut robots =
        vec![RobotBody { id: 1, position: at(1, 1), remaining_time: 0.0, destination: None }];
    for i in 2..=fleet {
        robots.push(RobotBody {
            id: u64::from(i),
            position: at(i % 64, ROWS[(i % 10) as usize]),
            remaining_time: f64::from(i % 17) + 0.5,
            destination: None,
        });
    }
    let mut queue = vec![TaskBody { id: 100, origin: at(5, 1), destination: at(20, 1) }];
    for i in 1..10u32 {
        queue.push(TaskBody {
            id: u64::from(100 + i),
            origin: at(i * 6 + 3, ROWS[i as usize]),
            destination: at(60 - i * 5, ROWS[(9 - i) as usize]),
        });
    }
    AllocateBody {
        layout: "A".to_owned(),
        width: None,
        height: None,
        robots,
        queue,
        free_robot: 1,
        policy: Some(policy.to_owned()),
        experiment: None,
        fleet: None,
        time_s: None,
        seed: None,
    }
}
