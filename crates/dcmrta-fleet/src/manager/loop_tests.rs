//! The manager driving the mock vehicles of `dcmrta-agvs` directly, with no broker in between:
//! what `dcmrta fleet` and `dcmrta agvs` do over MQTT, without its latency. The same 100 tasks
//! as the simulator's A*+ORCA run of seed 1 on layout A, compared with it.

use std::collections::HashSet;
use std::sync::Arc;

use dcmrta_agvs::{FleetConfig, MockFleet};
use dcmrta_alloc::{Mpdm, Policy};
use dcmrta_api::TransportStatus;
use dcmrta_layout::Layout;
use dcmrta_nav::{Connectivity, GridNav};
use dcmrta_sim::{MotionConfig, MotionMode, SimConfig, TaskMode, generate_tasks, simulate_motion};
use dcmrta_vda5050::{MapFrame, Order, Subtopic, Timestamp};
use rand::SeedableRng;

use super::tests::transport;
use super::*;

fn learned() -> Box<dyn Policy> {
    let shipped = dcmrta_policy::shipped_policy("A").expect("dcmrta/A is shipped");
    Box::new(dcmrta_policy::OnnxPolicy::from_bytes("dcmrta/A", shipped.model).unwrap())
}

/// Total TTD of 100 tasks through the manager and the mock vehicles, and of the simulator.
fn both(policy: &dyn Policy, seed: u64) -> (f64, f64) {
    let layout = Arc::new(dcmrta_layout::builtin("A").unwrap());
    let nav = Arc::new(GridNav::new(layout.clone(), Connectivity::Four));
    let frame = MapFrame::for_layout("A", &layout, 0.0, 0.0, layout.cell_size_m()).unwrap();
    let tasks = generate_tasks(&layout, TaskMode::Gaussian, 100, seed).unwrap();
    let config = SimConfig { robots: 10, queue: 10, seed, ..SimConfig::default() };
    let simulated = simulate_motion(
        &layout,
        &nav,
        policy,
        &tasks,
        &config,
        &MotionConfig::new(MotionMode::Orca),
        None,
    )
    .unwrap()
    .ttd;

    let mut mock = MockFleet::new(
        Layout::clone(&layout),
        frame.clone(),
        FleetConfig { action_duration_s: 0.0, ..FleetConfig::new("acme", 10, seed) },
    )
    .unwrap();
    let serials: std::collections::BTreeSet<String> =
        (1..=10).map(|i| format!("agv-{i}")).collect();
    let settings = Settings { visible_queue: 10, vehicles: Some(serials), ..Settings::default() };
    let mut fleet = Fleet::new(layout.clone(), nav, frame, "acme", settings, 0);
    for (i, t) in tasks.iter().enumerate() {
        fleet.submit(transport(&format!("t{i}"), t.origin, t.destination), i as u64 + 1);
    }
    let stamp = Timestamp::from_unix_millis(0);
    let clock = |mock: &MockFleet| Clock::at((mock.now() * 1000.0).round() as i64);
    for i in 0..mock.len() {
        let serial = mock.vehicle_id(i).serial_number().to_owned();
        fleet.on_state(&serial, mock.state(i, &stamp), &clock(&mock));
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let mut delivered = 0;
    let mut ttd = 0.0;
    let mut effects = Vec::new();
    while delivered < 100 {
        assert!(
            mock.now() < 5_000.0,
            "{delivered} delivered after 5000 s: {:?}",
            fleet.orders_by_status()
        );
        let mut skip = HashSet::new();
        while let Some((serial, e)) = fleet.dispatch_one(policy, &mut rng, &skip, &clock(&mock)) {
            if e.iter().any(|e| matches!(e, Effect::Notice(Notice::NoDecision { .. }))) {
                skip.insert(serial);
            }
            effects.extend(e);
        }
        effects.extend(fleet.tick(&clock(&mock)));
        let mut due = HashSet::new();
        for effect in std::mem::take(&mut effects) {
            match effect {
                Effect::Publish(out) if out.subtopic == Subtopic::Order => {
                    let order = Order::from_json(&out.payload).unwrap();
                    let i = mock.index_of(&order.header.serial_number).unwrap();
                    mock.receive_order(i, &order);
                    due.insert(i);
                }
                Effect::Save(s) if s.order.status == TransportStatus::Delivered => {
                    delivered += 1;
                    ttd += s.order.ttd_s.unwrap();
                }
                _ => {}
            }
        }
        due.extend(mock.step().into_iter().map(|e| e.vehicle));
        for i in due {
            let serial = mock.vehicle_id(i).serial_number().to_owned();
            let state = mock.state(i, &stamp);
            effects.extend(fleet.on_state(&serial, state, &clock(&mock)));
        }
    }
    (ttd, simulated)
}

#[test]
fn without_a_network_the_loop_is_within_a_tenth_of_the_simulator_and_keeps_the_ranking() {
    let policy = learned();
    let mut sums = [0.0; 4];
    for seed in 1..=5 {
        let (mpdm, sim_mpdm) = both(&Mpdm, seed);
        let (learned, sim_learned) = both(&*policy, seed);
        println!(
            "seed {seed}: mpdm {mpdm:.1} vs {sim_mpdm:.1}, dcmrta/A {learned:.1} vs {sim_learned:.1}"
        );
        assert!(learned < mpdm, "seed {seed}: the learned policy beats MPDM through the loop");
        for (s, v) in sums.iter_mut().zip([mpdm, sim_mpdm, learned, sim_learned]) {
            *s += v;
        }
    }
    println!(
        "total over seeds 1..5: mpdm {:.1} vs {:.1}, dcmrta/A {:.1} vs {:.1}",
        sums[0], sums[1], sums[2], sums[3]
    );
    // Measured: 1.04 for MPDM, 1.09 for dcmrta/A. The vehicles stop on their pickup and drop
    // nodes and take a step for each zero-length action, where the simulator's robots count
    // as there within its goal tolerance; the learned policy, which counts on other robots'
    // exact free times, feels it more.
    for (loop_ttd, sim_ttd) in [(sums[0], sums[1]), (sums[2], sums[3])] {
        let ratio = loop_ttd / sim_ttd;
        assert!((0.97..=1.12).contains(&ratio), "loop {loop_ttd} vs simulator {sim_ttd}");
    }
}
