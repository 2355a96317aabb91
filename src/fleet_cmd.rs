//! `dcmrta fleet`: the VDA 5050 fleet adapter ([`dcmrta_fleet`]) with its layout, navigation
//! and policy resolved from the command line, stopped on SIGTERM or Ctrl-C.

use std::collections::BTreeSet;
use std::sync::Arc;

use dcmrta_alloc::Policy;
use dcmrta_fleet::{Config, FleetError, Settings};
use dcmrta_nav::{Connectivity, GridNav};

use crate::args::FleetArgs;
use crate::error::CliError;
use crate::remote::RemotePolicy;
use crate::resolve;
use crate::serve_cmd::{init_logging, redact, stop_signal};

/// Runs the adapter until it is told to stop.
pub fn run(args: &FleetArgs) -> Result<(), CliError> {
    init_logging(&args.log_format);
    let settings = settings(args)?;
    let layout = Arc::new(resolve::layout(&args.map.layout)?);
    let frame = resolve::map_frame(&layout, &args.map)?;
    // 4-connected A*: the navigation of the simulator's continuous modes and of the service.
    let nav = Arc::new(GridNav::new(Arc::clone(&layout), Connectivity::Four));
    // Before the runtime: the remote policy runs its own, on the manager's thread.
    let policy: Box<dyn Policy> = match &args.server {
        Some(url) => Box::new(RemotePolicy::connect(
            url,
            args.token.as_deref(),
            &args.policy,
            &layout,
            "astar",
        )?),
        None => resolve::policy(&args.policy)?,
    };
    let config = Config {
        listen: args.listen.clone(),
        database_url: args.database_url.clone(),
        mqtt_url: args.mqtt.mqtt.clone(),
        manufacturer: args.mqtt.manufacturer.clone(),
        settings,
        max_body_bytes: args.max_body_bytes,
        max_active_orders: args.max_active_orders,
        seed: args.seed,
    };
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| CliError::Usage(format!("cannot start the async runtime: {e}")))?;
    let policy_name = args.policy.clone();
    let mqtt = redact(&args.mqtt.mqtt);
    let topics = format!("{}/v2/{}/+/…", args.mqtt.interface, args.mqtt.manufacturer);
    let map = frame.map_id().to_owned();
    runtime
        .block_on(async {
            // Registered inside the runtime and before the port is announced.
            let signal = stop_signal();
            dcmrta_fleet::run(
                config,
                layout,
                nav,
                frame,
                policy,
                move |address| {
                    // Tests and scripts wait for this line (and read the port from it).
                    println!(
                        "dcmrta fleet listening on http://{address} (policy {policy_name}, map {map}, broker {mqtt}, topics {topics})"
                    );
                },
                signal,
            )
            .await
        })
        .map_err(|e| match e {
            FleetError::Database(e) => {
                CliError::Usage(format!("database {}: {e}", redact(&args.database_url)))
            }
            FleetError::MqttUrl(e) => CliError::Usage(format!("--mqtt {}: {e}", redact(&args.mqtt.mqtt))),
            e => CliError::Usage(e.to_string()),
        })
}

/// The manager's settings from the flags, each checked.
fn settings(args: &FleetArgs) -> Result<Settings, CliError> {
    let positive = |name: &str, v: f64| {
        if v.is_finite() && v > 0.0 && v <= 1e6 {
            Ok(v)
        } else {
            Err(CliError::Usage(format!("{name} must be a positive number up to 1e6, not {v}")))
        }
    };
    let duration = |name: &str, v: Option<f64>| match v {
        Some(d) if !(d.is_finite() && (0.0..=3600.0).contains(&d)) => {
            Err(CliError::Usage(format!("{name} must be between 0 and 3600 seconds, not {d}")))
        }
        _ => Ok(v),
    };
    if args.max_attempts == 0 {
        return Err(CliError::Usage("--max-attempts must be at least 1".to_owned()));
    }
    if args.visible_queue == 0 || args.visible_queue > 10_000 {
        return Err(CliError::Usage("--visible-queue must be 1 to 10000".to_owned()));
    }
    let vehicles = match &args.vehicles {
        Some(list) => {
            let set: BTreeSet<String> = list.iter().map(|s| s.trim().to_owned()).collect();
            if let Some(bad) = set
                .iter()
                .find(|s| dcmrta_vda5050::VehicleId::new(&args.mqtt.manufacturer, s).is_err())
            {
                return Err(CliError::Usage(format!(
                    "--vehicles: '{bad}' is not a usable serial number (a topic level)"
                )));
            }
            Some(set)
        }
        None => None,
    };
    Ok(Settings {
        interface: args.mqtt.interface.clone(),
        major_version: "v2".to_owned(),
        time_scale: positive("--time-scale", args.time_scale)?,
        speed_cells_per_s: positive("--vehicle-speed", args.vehicle_speed)?,
        pick_duration_s: duration("--pick-duration-s", args.pick_duration_s)?,
        drop_duration_s: duration("--drop-duration-s", args.drop_duration_s)?,
        visible_queue: args.visible_queue,
        smooth_radius_cells: match args.smooth_radius {
            r if r.is_finite() && (0.0..0.5).contains(&r) => r,
            r => {
                return Err(CliError::Usage(format!(
                    "--smooth-radius must be at least 0 and below 0.5 cells, not {r}"
                )));
            }
        },
        max_attempts: args.max_attempts,
        resend_after_ms: i64::try_from(args.resend_after_ms.max(100)).unwrap_or(i64::MAX),
        max_resends: 3,
        stall_after_s: positive("--stall-after-s", args.stall_after_s)?,
        restore_grace_ms: 10_000,
        max_vehicles: args.max_vehicles.max(1),
        vehicles,
    })
}
