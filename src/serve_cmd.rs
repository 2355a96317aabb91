//! `dcmrta serve`: configuration → database (migrated) → decision log → HTTP server, stopped
//! gracefully on SIGTERM or Ctrl-C (in-flight requests finish, open WebSocket sessions answer
//! what they have read and close, the decision log is flushed).

use std::sync::Arc;
use std::time::Duration;

use crate::args::ServeArgs;
use crate::error::CliError;
use dcmrta_service::db::Db;
use dcmrta_service::decision_log::{DecisionLog, LogConfig};
use dcmrta_service::policies::{PolicyRegistry, Shipped};
use dcmrta_service::registry::Registry;
use dcmrta_service::server::{self, ConnectionLimits};
use dcmrta_service::{AppState, Limits, app, openapi};

/// Runs the service until it is told to stop.
pub fn run(args: &ServeArgs) -> Result<(), CliError> {
    if args.print_openapi {
        print!("{}", openapi::json());
        return Ok(());
    }
    init_logging(&args.log_format);
    // Before the runtime starts: loading validates and optimises every model, and an unusable
    // file must stop the start, naming it, before anything listens.
    let dir = args.policies_dir.as_deref().filter(|d| !d.as_os_str().is_empty());
    let shipped = Shipped::builtin_and_dir(dir).map_err(CliError::Usage)?;
    tracing::info!(
        dir = %dir.map_or_else(|| "none (built-in only)".to_owned(), |d| d.display().to_string()),
        policies = %shipped.describe().join(", "),
        "loaded the shipped policies"
    );
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| CliError::Usage(format!("cannot start the async runtime: {e}")))?;
    runtime.block_on(serve(args, shipped))
}

async fn serve(args: &ServeArgs, shipped: Shipped) -> Result<(), CliError> {
    let db = Db::connect(&args.database_url, args.db_connections.max(1))
        .await
        .map_err(|e| CliError::Usage(format!("database {}: {e}", redact(&args.database_url))))?;
    let (log, writer) = DecisionLog::start(
        db.clone(),
        LogConfig {
            capacity: args.log_capacity,
            mode: args.log_mode,
            wait: Duration::from_millis(args.log_wait_ms),
        },
    );
    let limits = Limits {
        max_body_bytes: args.max_body_bytes,
        max_layout_bytes: args.max_layout_bytes,
        max_policy_bytes: args.max_policy_bytes,
        max_robots: args.max_robots,
        max_tasks: args.max_tasks,
        ws_window: args.ws_window.max(1),
        ws_ping_interval: Duration::from_secs(args.ws_ping_secs.max(1)),
        // Above tokio's largest semaphore the limit is no limit; clamped rather than a panic.
        max_in_flight: args.max_in_flight.clamp(1, tokio::sync::Semaphore::MAX_PERMITS),
        decision_timeout: Duration::from_millis(args.decision_timeout_ms.max(1)),
        outcome_wait: Duration::from_millis(args.outcome_wait_ms),
        max_decision_cost: args.max_decision_cost,
        body_timeout: Duration::from_millis(args.body_timeout_ms),
        max_ws_sessions: args.max_ws_sessions,
    };
    let state = AppState::new(
        Arc::new(
            Registry::new(
                db.clone(),
                Duration::from_secs(args.layout_ttl_secs),
                args.nav_cache_mib.saturating_mul(1 << 20),
            )
            .with_max_generated_cells(args.max_generated_cells),
        ),
        log,
        args.admin_token.as_deref().filter(|t| !t.is_empty()).map(Arc::from),
        limits,
    )
    .with_policies(PolicyRegistry::new(
        db.clone(),
        Duration::from_secs(args.layout_ttl_secs),
        shipped,
    ))
    .with_client_token(args.client_token.as_deref().filter(|t| !t.is_empty()).map(Arc::from));
    let drain = Arc::clone(&state.drain);
    let listener = tokio::net::TcpListener::bind(&args.listen)
        .await
        .map_err(|e| CliError::Usage(format!("cannot listen on {}: {e}", args.listen)))?;
    let address = listener
        .local_addr()
        .map_err(|e| CliError::Usage(format!("cannot listen on {}: {e}", args.listen)))?;
    // Registered before the port is announced: a SIGTERM from then on stops gracefully.
    let signal = stop_signal();
    // Tests and scripts read this line to find a port chosen with `:0`.
    println!("dcmrta serve: listening on http://{address}");
    let stop = {
        let drain = Arc::clone(&drain);
        async move {
            signal.await;
            tracing::info!(
                websocket_sessions = drain.open(),
                "stopping: finishing requests and WebSocket sessions"
            );
            drain.stop();
        }
    };
    let connections = ConnectionLimits {
        header_timeout: Duration::from_millis(args.header_timeout_ms),
        max_connections: args.max_connections,
    };
    server::serve(listener, app(state), connections, stop).await;
    let still_open = drain.finish(Duration::from_secs(args.drain_secs)).await;
    if still_open > 0 {
        tracing::warn!(
            websocket_sessions = still_open,
            "WebSocket sessions still open after --drain-secs; closing them"
        );
    }
    tracing::info!("flushing the decision log");
    writer.shutdown().await;
    db.close().await;
    Ok(())
}

/// Structured logs on standard error: `RUST_LOG` filters (default `info`), `format` is `text`
/// or `json`. Secrets never reach the logs: the admin token is only compared, and database
/// URLs are logged through [`redact`].
pub(crate) fn init_logging(format: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false);
    // A second initialisation (never in the binary) is harmless.
    let _ = if format == "json" {
        builder.json().flatten_event(true).try_init()
    } else {
        builder.with_ansi(false).try_init()
    };
}

/// A future that resolves on SIGTERM or Ctrl-C (SIGINT). The handlers are registered when
/// this is called, not when the future is first polled, so a signal that arrives while the
/// caller is still starting (after it announced its port, before it waits) is kept rather than
/// killing the process by the default action. Call it inside the runtime, before announcing.
pub(crate) fn stop_signal() -> impl std::future::Future<Output = ()> + Send + 'static {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        let mut term = signal(SignalKind::terminate()).ok();
        let mut interrupt = signal(SignalKind::interrupt()).ok();
        async move {
            tokio::select! {
                () = received(term.as_mut()) => {}
                () = received(interrupt.as_mut()) => {}
            }
        }
    }
    #[cfg(not(unix))]
    async {
        let _ = tokio::signal::ctrl_c().await;
    }
}

/// Resolves when `signal` is received; never without a handler.
#[cfg(unix)]
async fn received(signal: Option<&mut tokio::signal::unix::Signal>) {
    match signal {
        Some(s) => {
            s.recv().await;
        }
        None => std::future::pending::<()>().await,
    }
}

/// The URL without its password, for messages.
pub(crate) fn redact(url: &str) -> String {
    match (url.find("://"), url.rfind('@')) {
        (Some(scheme), Some(at)) if at > scheme => {
            let userinfo = &url[scheme + 3..at];
            match userinfo.split_once(':') {
                Some((user, _)) => format!("{}{user}:***{}", &url[..scheme + 3], &url[at..]),
                None => url.to_owned(),
            }
        }
        _ => url.to_owned(),
    }
}
