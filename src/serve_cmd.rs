//! `dcmrta serve`: configuration → database (migrated) → decision log → HTTP server, stopped
//! gracefully on SIGTERM or Ctrl-C (in-flight requests finish, the decision log is flushed).

use std::sync::Arc;
use std::time::Duration;

use crate::args::ServeArgs;
use crate::error::CliError;
use crate::service::db::Db;
use crate::service::decision_log::DecisionLog;
use crate::service::registry::Registry;
use crate::service::{AppState, Limits, app, openapi};

/// Runs the service until it is told to stop.
pub fn run(args: &ServeArgs) -> Result<(), CliError> {
    if args.print_openapi {
        print!("{}", openapi::json());
        return Ok(());
    }
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| CliError::Usage(format!("cannot start the async runtime: {e}")))?;
    runtime.block_on(serve(args))
}

async fn serve(args: &ServeArgs) -> Result<(), CliError> {
    let db = Db::connect(&args.database_url, args.db_connections.max(1))
        .await
        .map_err(|e| CliError::Usage(format!("database {}: {e}", redact(&args.database_url))))?;
    let (log, writer) = DecisionLog::start(db.clone(), args.log_capacity);
    let limits = Limits {
        max_body_bytes: args.max_body_bytes,
        max_layout_bytes: args.max_layout_bytes,
        max_robots: args.max_robots,
        max_tasks: args.max_tasks,
        ws_window: args.ws_window.max(1),
        ws_ping_interval: Duration::from_secs(args.ws_ping_secs.max(1)),
        max_in_flight: args.max_in_flight.max(1),
        decision_timeout: Duration::from_millis(args.decision_timeout_ms.max(1)),
    };
    let state = AppState::new(
        Arc::new(Registry::new(
            db.clone(),
            Duration::from_secs(args.layout_ttl_secs),
            args.nav_cache_mib.saturating_mul(1 << 20),
        )),
        log,
        args.admin_token.as_deref().filter(|t| !t.is_empty()).map(Arc::from),
        limits,
    );
    let listener = tokio::net::TcpListener::bind(&args.listen)
        .await
        .map_err(|e| CliError::Usage(format!("cannot listen on {}: {e}", args.listen)))?;
    let address = listener
        .local_addr()
        .map_err(|e| CliError::Usage(format!("cannot listen on {}: {e}", args.listen)))?;
    // Tests and scripts read this line to find a port chosen with `:0`.
    println!("dcmrta serve: listening on http://{address}");
    let served = axum::serve(listener, app(state)).with_graceful_shutdown(stop_signal()).await;
    eprintln!("dcmrta serve: stopping; flushing the decision log");
    writer.shutdown().await;
    db.close().await;
    served.map_err(|e| CliError::Usage(format!("server failed: {e}")))
}

/// Resolves on SIGTERM or Ctrl-C.
async fn stop_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        () = ctrl_c => {}
        () = term => {}
    }
}

/// The URL without its password, for messages.
fn redact(url: &str) -> String {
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
