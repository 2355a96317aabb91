//! Command-line arguments.

use std::path::PathBuf;

use clap::builder::TypedValueParser;
use clap::{Args, Parser, Subcommand};
use dcmrta_sim::{NoiseModel, TaskMode};

use dcmrta_service::decision_log::LogMode;

/// Warehouse multi-robot task allocation (DC-MRTA): simulate policies, reproduce the paper's
/// tables, inspect layouts.
#[derive(Debug, Parser)]
#[command(name = "dcmrta", version, about, long_about = None)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run one lifelong simulation and print its report.
    Sim(SimArgs),
    /// Reproduce the paper's Table I: layouts × robot counts × policies over seeds.
    Table(TableArgs),
    /// List the built-in layouts or show one (or a layout file).
    Layout(LayoutArgs),
    /// The paper's Table III: robot collisions with A* paths, without and with ORCA.
    Collisions(CollisionArgs),
    /// Run an open-space ORCA scenario and dump positions (for checking against other
    /// implementations).
    Orca(OrcaArgs),
    /// Plot a learning-curve log.
    Plot(PlotArgs),
    /// Run the allocation service (HTTP and WebSocket; see the README).
    Serve(ServeArgs),
    /// Run a simulation under an A/B experiment of a running service, report every
    /// decision's outcome, and print the experiment's report.
    Ab(AbArgs),
    /// Run mock AGVs that speak VDA 5050 2.1.0 over MQTT (see the README).
    Agvs(AgvsArgs),
    /// Drive VDA 5050 vehicles over MQTT: transport orders in over REST, a policy picks each
    /// free vehicle's task, orders out to the vehicles (see the README).
    Fleet(FleetArgs),
}

/// `dcmrta ab`.
#[derive(Debug, Args)]
pub struct AbArgs {
    /// The service's WebSocket, e.g. `ws://127.0.0.1:8080/v1/ws` (the report is fetched from
    /// the same host over HTTP).
    #[arg(long, value_name = "URL")]
    pub server: String,
    /// Bearer token for a service started with `--client-token`.
    #[arg(long, env = "DCMRTA_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// The experiment every decision is routed by (create it first: POST /v1/experiments).
    #[arg(long)]
    pub experiment: String,
    /// The fleet id sent with every request (needed by experiments whose unit is `fleet`:
    /// the whole run then goes to one arm; a switchback gives every fleet its own order of
    /// arms and its own clock, so a second run of one switchback needs another fleet id).
    #[arg(long)]
    pub fleet: Option<String>,
    /// Built-in layout name or a layout file, as for `sim`.
    #[arg(long, default_value = "A")]
    pub layout: String,
    /// Navigation: direct, astar, orca or astar-continuous (what the service can serve).
    #[arg(long, default_value = "astar")]
    pub nav: String,
    /// Number of robots.
    #[arg(long, default_value_t = 10)]
    pub robots: usize,
    /// Run seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[command(flatten)]
    pub run: RunArgs,
    /// Print the run's summary and the report as one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// `dcmrta serve`. Every flag can also be set through the environment variable named.
#[derive(Debug, Args)]
pub struct ServeArgs {
    /// Address to listen on (port 0: any free port; the address is printed at start).
    #[arg(long, env = "DCMRTA_LISTEN", default_value = "127.0.0.1:8080")]
    pub listen: String,
    /// Database: `sqlite://FILE?mode=rwc` or `postgres://USER@HOST/DB`.
    #[arg(long, env = "DATABASE_URL", default_value = "sqlite://dcmrta.db?mode=rwc")]
    pub database_url: String,
    /// Most database connections.
    #[arg(long, env = "DCMRTA_DB_CONNECTIONS", default_value_t = 8)]
    pub db_connections: u32,
    /// Bearer token of the admin endpoints (layout writes); without it they are disabled.
    #[arg(long, env = "DCMRTA_ADMIN_TOKEN", hide_env_values = true)]
    pub admin_token: Option<String>,
    /// Bearer token that allocation (HTTP and WebSocket) and outcome reports must carry (the
    /// admin token is accepted too); without it they are open.
    #[arg(long, env = "DCMRTA_CLIENT_TOKEN", hide_env_values = true)]
    pub client_token: Option<String>,
    /// Largest JSON body and WebSocket message, in bytes.
    #[arg(long, env = "DCMRTA_MAX_BODY_BYTES", default_value_t = 1 << 20)]
    pub max_body_bytes: usize,
    /// Largest layout upload, in bytes.
    #[arg(long, env = "DCMRTA_MAX_LAYOUT_BYTES", default_value_t = 8 << 20)]
    pub max_layout_bytes: usize,
    /// Largest policy (ONNX model) upload, in bytes.
    #[arg(long, env = "DCMRTA_MAX_POLICY_BYTES", default_value_t = 16 << 20)]
    pub max_policy_bytes: usize,
    /// Directory of learned policies to serve besides the built-in ones (default: none):
    /// every `NAME.onnx` in it (with its `NAME.card.json`) is loaded at start as `dcmrta/NAME`,
    /// in place of the built-in policy of that name if there is one.
    #[arg(long, env = "DCMRTA_POLICIES_DIR")]
    pub policies_dir: Option<PathBuf>,
    /// Most robots in one request.
    #[arg(long, env = "DCMRTA_MAX_ROBOTS", default_value_t = 1000)]
    pub max_robots: usize,
    /// Most queued tasks in one request.
    #[arg(long, env = "DCMRTA_MAX_TASKS", default_value_t = 1000)]
    pub max_tasks: usize,
    /// Allocation requests worked on at once, over all connections, from parsing to the
    /// answer; beyond that requests are answered with 503 (`overloaded`) at once instead of
    /// queueing.
    #[arg(long, env = "DCMRTA_MAX_IN_FLIGHT", default_value_t = 64)]
    pub max_in_flight: usize,
    /// Longest a decision may take, in milliseconds, before the request gets 503 (`timeout`).
    #[arg(long, env = "DCMRTA_DECISION_TIMEOUT_MS", default_value_t = 5000)]
    pub decision_timeout_ms: u64,
    /// Longest a connection may take, in milliseconds, to send a complete request head,
    /// counted from the accept and, on a keep-alive connection, from the end of the previous
    /// response (so it is also how long an idle keep-alive connection stays open); a slower
    /// connection is closed without an answer.
    #[arg(long, env = "DCMRTA_HEADER_TIMEOUT_MS", default_value_t = 10_000,
          value_parser = clap::value_parser!(u64).range(1..))]
    pub header_timeout_ms: u64,
    /// Longest a request body may take to arrive in full, in milliseconds from the end of the
    /// request head; a slower one is answered 408 (`body-timeout`) and its connection closed.
    #[arg(long, env = "DCMRTA_BODY_TIMEOUT_MS", default_value_t = 10_000,
          value_parser = clap::value_parser!(u64).range(1..))]
    pub body_timeout_ms: u64,
    /// Most TCP connections open at once, WebSocket sessions included; one more is answered
    /// 503 (`too-many-connections`) and closed at once. Keep it below the process's file limit.
    #[arg(long, env = "DCMRTA_MAX_CONNECTIONS", default_value_t = 512,
          value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..))]
    pub max_connections: usize,
    /// Most WebSocket sessions open at once; one more upgrade is answered 503
    /// (`too-many-sessions`).
    #[arg(long, env = "DCMRTA_MAX_WS_SESSIONS", default_value_t = 256,
          value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..))]
    pub max_ws_sessions: usize,
    /// Requests worked on at once per WebSocket connection.
    #[arg(long, env = "DCMRTA_WS_WINDOW", default_value_t = 16)]
    pub ws_window: usize,
    /// Seconds between the server's WebSocket pings.
    #[arg(long, env = "DCMRTA_WS_PING_SECS", default_value_t = 30)]
    pub ws_ping_secs: u64,
    /// Seconds open WebSocket sessions get at shutdown to answer what they have read and
    /// close (1001, going away) before the decision log is flushed and the process exits.
    #[arg(long, env = "DCMRTA_DRAIN_SECS", default_value_t = 10)]
    pub drain_secs: u64,
    /// Seconds a replica trusts its copy of a registered layout before re-checking the
    /// database.
    #[arg(long, env = "DCMRTA_LAYOUT_TTL_SECS", default_value_t = 5)]
    pub layout_ttl_secs: u64,
    /// Distance-field cache budget per layout, in MiB.
    #[arg(long, env = "DCMRTA_NAV_CACHE_MIB", default_value_t = 64)]
    pub nav_cache_mib: usize,
    /// Most work one allocation request may ask for, in the policies' cost steps (a distance
    /// lookup, one cell update of a matching, 64 of a learned network's multiply-adds, 8 when
    /// tract runs it; summed over a batch); above it
    /// the request is refused with 422 `too-expensive` before any work starts. The default
    /// bounds the costliest accepted decision to a fraction of a second.
    #[arg(long, env = "DCMRTA_MAX_DECISION_COST", default_value_t = dcmrta_service::DEFAULT_MAX_DECISION_COST)]
    pub max_decision_cost: u64,
    /// Largest generated layout (`gen:WxH`) a request may name, in cells (W × H); built once
    /// off the request path and kept (at most 8).
    #[arg(long, env = "DCMRTA_MAX_GENERATED_CELLS", default_value_t = dcmrta_service::registry::DEFAULT_MAX_GENERATED_CELLS)]
    pub max_generated_cells: u64,
    /// Decision log buffer, in records.
    #[arg(long, env = "DCMRTA_LOG_CAPACITY", default_value_t = 10_000)]
    pub log_capacity: usize,
    /// When a decision is answered: `async` once its record is buffered (a crash of the
    /// process loses at most the buffer), `sync` once its record is committed to the database
    /// (group commit: a crash loses no answered decision).
    #[arg(long, env = "DCMRTA_LOG_MODE", default_value_t = LogMode::Async,
          value_parser = clap::builder::PossibleValuesParser::new(LogMode::NAMES)
              .try_map(|s| s.parse::<LogMode>()))]
    pub log_mode: LogMode,
    /// Longest a request waits, in milliseconds, for room in a full log buffer (async) or for
    /// its commit (sync) before it is refused with 503 (its decision not made).
    #[arg(long, env = "DCMRTA_LOG_WAIT_MS", default_value_t = 2000)]
    pub log_wait_ms: u64,
    /// Longest an outcome waits, in milliseconds, for its decision to reach the database
    /// (decisions are logged asynchronously) before it is answered 404.
    #[arg(long, env = "DCMRTA_OUTCOME_WAIT_MS", default_value_t = 2000)]
    pub outcome_wait_ms: u64,
    /// Log format on standard error: `text` or `json` (one object per line); the level is
    /// set by `RUST_LOG` (default `info`).
    #[arg(long, env = "DCMRTA_LOG_FORMAT", default_value = "text", value_parser = ["text", "json"])]
    pub log_format: String,
    /// Print the OpenAPI description and exit.
    #[arg(long)]
    pub print_openapi: bool,
}

/// `dcmrta collisions`.
#[derive(Debug, Args)]
pub struct CollisionArgs {
    /// Layouts (columns), comma-separated.
    #[arg(long, default_value = "A,B,C,D,E", value_delimiter = ',')]
    pub layouts: Vec<String>,
    /// Number of robots.
    #[arg(long, default_value_t = 10)]
    pub robots: usize,
    /// Policy: random, mpdm, rbts, lookahead, dcmrta/<name> (a learned policy: built in, or
    /// `<name>.onnx` of $DCMRTA_POLICIES_DIR, which comes first) or an ONNX file `*.onnx`.
    #[arg(long, default_value = "mpdm")]
    pub policy: String,
    /// Seeds: `A..B` (inclusive) or a comma list.
    #[arg(long, default_value = "1..10")]
    pub seeds: String,
    /// Tasks per run.
    #[arg(long, default_value_t = 10)]
    pub tasks: usize,
    /// Visible queue length.
    #[arg(long, default_value_t = 10)]
    pub queue: usize,
    /// Task generator: gaussian or regions.
    #[arg(long, default_value = "gaussian")]
    pub task_mode: TaskMode,
    /// Print CSV instead of markdown.
    #[arg(long)]
    pub csv: bool,
    /// Worker threads, 1 to 256 (default: the number of cores).
    #[arg(long, value_parser = thread_count)]
    pub jobs: Option<usize>,
}

/// `dcmrta plot`.
#[derive(Debug, Args)]
pub struct PlotArgs {
    /// What to plot.
    #[command(subcommand)]
    pub what: PlotWhat,
}

/// Things `dcmrta plot` draws.
#[derive(Debug, Subcommand)]
pub enum PlotWhat {
    /// A learning-curve CSV (first column the x axis, every other column a series) as one line
    /// chart per series.
    Curve(CurveArgs),
}

/// `dcmrta plot curve`.
#[derive(Debug, Args)]
pub struct CurveArgs {
    /// The CSV log, e.g. the trainer's.
    pub log: PathBuf,
    /// The picture: `.svg` or `.png`.
    #[arg(long)]
    pub out: PathBuf,
    /// Title (default: the log's file name).
    #[arg(long)]
    pub title: Option<String>,
}

/// `dcmrta orca`.
#[derive(Debug, Args)]
pub struct OrcaArgs {
    /// Scenario file (JSON; see `crates/dcmrta-orca/scenarios/`).
    #[arg(long)]
    pub scenario: PathBuf,
    /// Number of steps to simulate.
    #[arg(long, default_value_t = 1000)]
    pub steps: usize,
    /// Write `step,id,x,y` rows to this CSV file.
    #[arg(long)]
    pub dump: Option<PathBuf>,
    /// Dump every N-th step (step 0 and the last step are always written).
    #[arg(long, default_value_t = 1)]
    pub every: usize,
    /// Threads for the velocity computation, 1 to 256 (results are identical for any count).
    /// With more than one, each step runs on the pool or on this thread, whichever has lately
    /// been faster.
    #[arg(long, default_value_t = 1, value_parser = thread_count)]
    pub threads: usize,
    /// Distance at which an agent counts as at its goal (default: its radius, as RVO2's
    /// Circle example; its Blocks example uses 20).
    #[arg(long)]
    pub goal_tolerance: Option<f64>,
    /// Do not scale velocities that rounding makes a hair faster than the top speed back onto
    /// it: every step is then RVO2's arithmetic (built with `double`) bit for bit. Overrides
    /// the scenario's `speed_clamp`.
    #[arg(long)]
    pub no_speed_clamp: bool,
}

/// Arguments shared by `sim` and `table` that describe the runs.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// Tasks per run (the run ends when all are completed).
    #[arg(long, default_value_t = 500)]
    pub tasks: usize,
    /// Visible queue length.
    #[arg(long, default_value_t = 10)]
    pub queue: usize,
    /// Task generator: `gaussian` (the authors' five clusters) or `regions` (pickup and drop
    /// regions of the layout).
    #[arg(long, default_value = "gaussian")]
    pub task_mode: TaskMode,
    /// Execution-time model, how much longer than planned each task takes: `none`, `paper`
    /// (N(0.25, 0.25) s per task, clipped at 0, as in the authors' code; a bare `--noise`) or
    /// `exp:F` (an exponential delay of mean F·(TTD + task length), 0 < F <= 10). Policies see
    /// planned remaining times, never the delays to come.
    #[arg(
        long,
        value_name = "MODEL",
        default_value = "none",
        num_args = 0..=1,
        default_missing_value = "paper"
    )]
    pub noise: NoiseModel,
}

/// `dcmrta sim`.
#[derive(Debug, Args)]
pub struct SimArgs {
    /// Built-in layout name (A–E, open, A-256…E-256, direct, direct:WxH, gen:WxH) or a layout
    /// file (.cfg, .map, .lp, .json).
    #[arg(long, default_value = "A")]
    pub layout: String,
    /// Navigation: direct, astar (4-connected), astar8 (8-connected, no corner cutting), orca
    /// (continuous motion on A* paths with ORCA collision avoidance) or astar-continuous (the
    /// same motion without avoidance).
    #[arg(long, default_value = "astar")]
    pub nav: String,
    /// Threads for the ORCA velocity computation, 1 to 256 (results are identical for any
    /// count). With more than one and at least 512 robots, each step runs on the pool or on
    /// this thread, whichever has lately been faster; smaller crowds use this thread alone.
    #[arg(long, default_value_t = 1, value_parser = thread_count)]
    pub threads: usize,
    /// Simulated-time cap in seconds for the continuous modes (default: scaled to the run).
    #[arg(long)]
    pub max_time: Option<f64>,
    /// Robot radius in cells for the continuous modes, more than 0 and at most 0.75 (default
    /// 0.4). Above 0.5, up to the paper's 0.75, it is a sensitivity check: such robots overlap
    /// a shelf beside their cell's centre, cannot pass a 1-cell gap, and cannot pass each other
    /// in a 2-cell aisle.
    #[arg(long, value_name = "CELLS")]
    pub radius: Option<f64>,
    /// Continuous modes: ORCA keeps velocities that rounding makes a hair faster than the top
    /// speed as they are (RVO2's arithmetic) instead of scaling them back onto it.
    #[arg(long)]
    pub no_speed_clamp: bool,
    /// Number of robots.
    #[arg(long, default_value_t = 10)]
    pub robots: usize,
    /// Policy: random, mpdm, rbts, lookahead, dcmrta/<name> (a learned policy: built in, or
    /// `<name>.onnx` of $DCMRTA_POLICIES_DIR, which comes first) or an ONNX file `*.onnx`.
    /// Or a rollout reference (direct and A* modes, not with --server): each decision tries
    /// every queued task and rolls the simulation on for H decisions (default 30) with MPDM —
    /// `oracle-rollout[:H]` with the true future (clairvoyant), `sampled-rollout[:H[:S]]` with
    /// S futures (default 16) sampled from the tasks seen so far, knowing only the plan.
    #[arg(long, default_value = "mpdm")]
    pub policy: String,
    /// Run seed (tasks, robot starts, policy randomness, noise).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Read the tasks from a CSV or JSON file instead of generating them (`--tasks` is then
    /// ignored).
    #[arg(long)]
    pub task_file: Option<PathBuf>,
    #[command(flatten)]
    pub run: RunArgs,
    /// Print the report as one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Write every decision as a JSON line to this file.
    #[arg(long)]
    pub decisions: Option<PathBuf>,
    /// Ask a running `dcmrta serve` for every decision over its WebSocket (e.g.
    /// `ws://127.0.0.1:8080/v1/ws`) instead of deciding in-process.
    #[arg(long, value_name = "URL")]
    pub server: Option<String>,
    /// Bearer token for a service (`--server`) started with `--client-token`.
    #[arg(long, env = "DCMRTA_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// Write a replay of the run to this file: one self-contained HTML page (canvas and
    /// script, no network) with play/pause, speed and a timeline; `FILE#t=42.5&paused` opens
    /// it at a time.
    #[arg(long, value_name = "FILE")]
    pub replay: Option<PathBuf>,
    /// Seconds of simulated time between recorded frames (for --replay and --snapshot).
    /// Replays of long runs keep every k-th frame to stay a few MB.
    #[arg(long, value_name = "SECONDS", default_value_t = 0.5, allow_negative_numbers = true)]
    pub frame_interval: f64,
    /// Draw the frame nearest this simulated time (seconds, `42.5` or `t=42.5`) to --png
    /// and/or --svg (the paper's Fig. 3).
    #[arg(long, value_name = "SECONDS", allow_negative_numbers = true, value_parser = parse_time)]
    pub snapshot: Option<f64>,
    /// Write the --snapshot frame to this PNG file.
    #[arg(long, value_name = "FILE")]
    pub png: Option<PathBuf>,
    /// Write the --snapshot frame to this SVG file.
    #[arg(long, value_name = "FILE")]
    pub svg: Option<PathBuf>,
}

/// `dcmrta table`.
#[derive(Debug, Args)]
pub struct TableArgs {
    /// Navigation for the layout rows (the Direct row always uses `direct`): direct, astar,
    /// astar8, orca or astar-continuous.
    #[arg(long, default_value = "astar")]
    pub nav: String,
    /// Robot counts, comma-separated.
    #[arg(long, default_value = "10,100", value_delimiter = ',')]
    pub robots: Vec<usize>,
    /// Seeds: a range `A..B` (inclusive, so `1..10` is ten seeds) or a comma list.
    #[arg(long, default_value = "1..10")]
    pub seeds: String,
    /// Policies, comma-separated; one column each: random, mpdm, rbts, lookahead,
    /// dcmrta/<name> (built in, or `<name>.onnx` of $DCMRTA_POLICIES_DIR), `*.onnx` files,
    /// or `dcmrta`: each row's own shipped policy (`dcmrta/Direct`, `dcmrta/A`, ...). The
    /// rollout references `oracle-rollout[:H]` and `sampled-rollout[:H[:S]]` are columns too
    /// (direct and A* metrics).
    #[arg(long, default_value = "mpdm,rbts", value_delimiter = ',')]
    pub policies: Vec<String>,
    /// The policy whose % improvement over the others is reported (default: the last).
    #[arg(long)]
    pub candidate: Option<String>,
    /// Rows, comma-separated: `Direct` and/or layout names (built-in or files). Default:
    /// Direct,A,B,C,D,E, or A,B,C,D,E for the continuous modes (the paper's Table II).
    #[arg(long, value_delimiter = ',')]
    pub layouts: Option<Vec<String>>,
    #[command(flatten)]
    pub run: RunArgs,
    /// Print CSV instead of markdown.
    #[arg(long)]
    pub csv: bool,
    /// Also write the table as CSV to this file.
    #[arg(long)]
    pub csv_out: Option<PathBuf>,
    /// Also write every run's report as a JSON line to this file.
    #[arg(long)]
    pub runs_out: Option<PathBuf>,
    /// Worker threads, 1 to 256 (default: the number of cores).
    #[arg(long, value_parser = thread_count)]
    pub jobs: Option<usize>,
    /// Also draw the table as grouped bars (mean total TTD per row, robot count and policy,
    /// 95% CI whiskers, the candidate's % improvement) to this file: `.svg` or `.png`.
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
}

/// `dcmrta layout`.
#[derive(Debug, Args)]
pub struct LayoutArgs {
    /// A built-in name or a layout file; omit to list the built-in layouts.
    pub layout: Option<String>,
    /// Print the layout in the JSON grid format instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Most threads `--threads` and `--jobs` start: far more than any machine this runs on has
/// cores, and few enough that a typo cannot ask the system for a hundred thousand threads.
pub const MAX_THREADS: usize = 256;

/// A `--threads` or `--jobs` value: 1 to [`MAX_THREADS`].
fn thread_count(text: &str) -> Result<usize, String> {
    let n: usize = text.parse().map_err(|_| format!("'{text}' is not a whole number"))?;
    if (1..=MAX_THREADS).contains(&n) {
        Ok(n)
    } else {
        Err(format!("{n} threads: expected 1 to {MAX_THREADS}"))
    }
}

/// A time in seconds, written `42.5` or `t=42.5`.
fn parse_time(text: &str) -> Result<f64, String> {
    let number = text.strip_prefix("t=").unwrap_or(text);
    number
        .trim()
        .parse::<f64>()
        .map_err(|_| format!("expected seconds such as 42.5 or t=42.5, got '{text}'"))
}

/// `dcmrta agvs`: mock VDA 5050 vehicles on an MQTT broker.
#[derive(Debug, Args)]
#[command(after_help = "Faults (--fault, repeatable): KIND:SERIAL@AT[+FOR], times in simulated \
seconds. KIND is `disconnect` (the connection drops uncleanly, so the broker publishes the last \
will CONNECTIONBROKEN; the vehicle goes on unreachable and, after FOR, reconnects and is ONLINE \
again), `error` (a FATAL `injectedFault` error; the vehicle stands still until it clears after \
FOR) or `stall` (the vehicle stops but reports driving, with no error, until FOR has passed). \
Without +FOR a fault lasts to the end. Example: --fault disconnect:agv-3@30+20 --fault \
error:agv-2@20 --fault stall:agv-1@10+5")]
pub struct AgvsArgs {
    #[command(flatten)]
    pub mqtt: MqttArgs,
    #[command(flatten)]
    pub map: MapArgs,
    /// Number of vehicles, serial numbers agv-1 … agv-N.
    #[arg(long, default_value_t = 10)]
    pub count: usize,
    /// Seed of the start cells (the simulator's: `sim --seed` starts its robots alike).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Simulated seconds per wall-clock second (above 0, at most 1000).
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Seconds a pick or drop takes when the order's action has no `duration` parameter.
    #[arg(long, default_value_t = 1.0, value_name = "SECONDS")]
    pub action_duration_s: f64,
    /// Wall-clock milliseconds between the states every vehicle publishes unasked (10–1000);
    /// events publish at once besides.
    #[arg(long, default_value_t = 1000, value_name = "MS")]
    pub state_interval_ms: u64,
    /// A fault to inject (repeatable), e.g. `disconnect:agv-3@30+20`; see below.
    #[arg(long = "fault", value_name = "KIND:SERIAL@AT[+FOR]")]
    pub faults: Vec<dcmrta_agvs::Fault>,
    /// Stop after this many simulated seconds (default: run until Ctrl-C or SIGTERM).
    #[arg(long, value_name = "SECONDS")]
    pub duration_s: Option<f64>,
    /// Log format on standard error: text or json.
    #[arg(long, default_value = "text")]
    pub log_format: String,
}

/// Where a VDA 5050 fleet's messages go: the broker and the topic prefix
/// `{interface}/{major}/{manufacturer}/{serialNumber}/…`. Shared by `fleet` and `agvs`, so the
/// adapter and the mock vehicles agree by default.
#[derive(Debug, Args, Clone)]
pub struct MqttArgs {
    /// The MQTT broker, `mqtt://HOST:PORT`.
    #[arg(long, env = "DCMRTA_MQTT", default_value = "mqtt://127.0.0.1:1883", value_name = "URL")]
    pub mqtt: String,
    /// The topics' interface name.
    #[arg(long, default_value = "uagv")]
    pub interface: String,
    /// The vehicles' manufacturer: the topics' third level.
    #[arg(long, default_value = "dcmrta")]
    pub manufacturer: String,
}

/// How the layout's grid lies on the vehicles' VDA 5050 map: cell (x, y) of a W×H layout has
/// its centre at (origin_x + (x + ½)·s, origin_y + (H − y − ½)·s) metres, s the layout's cell
/// size (y up, the grid's bottom-left corner at the origin). Shared by `fleet` and `agvs`.
#[derive(Debug, Args, Clone)]
pub struct MapArgs {
    /// Built-in layout name (A–E, open, A-256…E-256, gen:WxH) or a layout file, as for `sim`.
    #[arg(long, default_value = "A")]
    pub layout: String,
    /// The map id vehicles report positions on (default: the layout's name).
    #[arg(long, value_name = "ID")]
    pub map_id: Option<String>,
    /// The map x of the grid's left edge, in metres.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true, value_name = "METRES")]
    pub origin_x_m: f64,
    /// The map y of the grid's bottom edge, in metres.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true, value_name = "METRES")]
    pub origin_y_m: f64,
}

/// `dcmrta fleet`. Every flag can also be set through the environment variable named.
#[derive(Debug, Args)]
pub struct FleetArgs {
    /// The broker and topics.
    #[command(flatten)]
    pub mqtt: MqttArgs,
    /// The layout and how it lies on the vehicles' map.
    #[command(flatten)]
    pub map: MapArgs,
    /// The policy that picks each free vehicle's task: a baseline or `dcmrta/NAME`, decided
    /// in-process; with `--server`, named to the service.
    #[arg(long, default_value = "dcmrta/general")]
    pub policy: String,
    /// Ask a running `dcmrta serve` over its WebSocket (e.g. `ws://127.0.0.1:8080/v1/ws`)
    /// instead of deciding in-process.
    #[arg(long, value_name = "URL")]
    pub server: Option<String>,
    /// Bearer token for a service started with `--client-token`.
    #[arg(long, env = "DCMRTA_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// Address of the adapter's REST API (port 0: any free port; the address is printed).
    #[arg(long, env = "DCMRTA_FLEET_LISTEN", default_value = "127.0.0.1:8090")]
    pub listen: String,
    /// The transport orders' database: `sqlite://FILE?mode=rwc` or `postgres://USER@HOST/DB`.
    #[arg(
        long,
        env = "DCMRTA_FLEET_DATABASE_URL",
        default_value = "sqlite://dcmrta-fleet.db?mode=rwc"
    )]
    pub database_url: String,
    /// The serial numbers of the fleet, comma-separated (default: every vehicle of the
    /// manufacturer, up to --max-vehicles).
    #[arg(long, value_delimiter = ',', value_name = "SERIALS")]
    pub vehicles: Option<Vec<String>>,
    /// Most vehicles tracked.
    #[arg(long, default_value_t = 2000)]
    pub max_vehicles: usize,
    /// Most transport orders not delivered or failed at once; beyond it posts get 503.
    #[arg(long, default_value_t = 100_000)]
    pub max_active_orders: usize,
    /// Tasks the policy sees at once: the oldest queued orders.
    #[arg(long, default_value_t = 100)]
    pub visible_queue: usize,
    /// Vehicle radius in cells for which order paths are smoothed: a node only where a
    /// vehicle this wide cannot go straight on (the simulator's rule, 0.4 as its robots);
    /// 0 sends a node for every cell of the A* path.
    #[arg(long, default_value_t = 0.4, value_name = "CELLS")]
    pub smooth_radius: f64,
    /// Fleet seconds per wall second: 1 for real vehicles, the `--speed` of `dcmrta agvs`.
    /// Travel delays and remaining times are in fleet seconds.
    #[arg(long, default_value_t = 1.0)]
    pub time_scale: f64,
    /// The vehicles' top speed in cells per fleet second (remaining times are A* distances
    /// over it).
    #[arg(long, default_value_t = 1.0)]
    pub vehicle_speed: f64,
    /// The pick's planned duration sent with each order, fleet seconds (default: none, the
    /// vehicle's own).
    #[arg(long, value_name = "SECONDS")]
    pub pick_duration_s: Option<f64>,
    /// The drop's planned duration sent with each order, fleet seconds.
    #[arg(long, value_name = "SECONDS")]
    pub drop_duration_s: Option<f64>,
    /// Attempts (vehicles) before a transport order fails.
    #[arg(long, default_value_t = 3)]
    pub max_attempts: u32,
    /// Wall milliseconds after which an order a vehicle has not shown in its state is sent
    /// again (three times, then taken back).
    #[arg(long, default_value_t = 5000)]
    pub resend_after_ms: u64,
    /// Fleet seconds a vehicle may report no new node and no finished action before its
    /// attempt is taken back and cancelled (it is stuck or stalled).
    #[arg(long, default_value_t = 300.0, value_name = "SECONDS")]
    pub stall_after_s: f64,
    /// Largest REST body, bytes.
    #[arg(long, default_value_t = 64 << 10)]
    pub max_body_bytes: usize,
    /// Seed of the policy's randomness (`random`, sampling policies).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Log format on standard error: `text` or `json` (one object per line); the level is
    /// set by `RUST_LOG` (default `info`).
    #[arg(long, env = "DCMRTA_LOG_FORMAT", default_value = "text", value_parser = ["text", "json"])]
    pub log_format: String,
}
