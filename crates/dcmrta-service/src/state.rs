//! What every handler shares: the [`AppState`] (registries, the decision log, tokens, limits,
//! counters) and the [`Drain`] of open WebSocket sessions.

use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

use crate::decision_log::DecisionLog;
use crate::experiments::ExperimentCache;
use crate::metrics::Metrics;
use crate::policies::{PolicyRegistry, Shipped};
use crate::registry::Registry;

/// Configurable limits.
#[derive(Debug, Clone)]
pub struct Limits {
    /// Largest JSON body (and WebSocket message), in bytes.
    pub max_body_bytes: usize,
    /// Largest layout upload, in bytes.
    pub max_layout_bytes: usize,
    /// Largest policy (ONNX model) upload, in bytes.
    pub max_policy_bytes: usize,
    /// Most robots in one request.
    pub max_robots: usize,
    /// Most queued tasks in one request.
    pub max_tasks: usize,
    /// Requests worked on at once per WebSocket connection.
    pub ws_window: usize,
    /// Interval between the server's WebSocket pings.
    pub ws_ping_interval: Duration,
    /// Decisions computed at once; a request beyond that is shed with 503 at once instead of
    /// waiting in an unbounded queue.
    pub max_in_flight: usize,
    /// Longest a decision may take before the request is answered with 503.
    pub decision_timeout: Duration,
    /// Longest an outcome waits for its decision to reach the database before it is answered
    /// 404 (decisions are logged asynchronously, by this replica or another).
    pub outcome_wait: Duration,
    /// Most work one request may ask for, in [`dcmrta_alloc::Policy::cost`] steps (summed
    /// over a batch's decisions); above it the request is refused with 422 before any work.
    pub max_decision_cost: u64,
    /// Longest a request body may take to arrive in full, from the end of the request head;
    /// a slower one is answered 408 (`body-timeout`).
    pub body_timeout: Duration,
    /// Most WebSocket sessions open at once; an upgrade beyond it is answered 503
    /// (`too-many-sessions`).
    pub max_ws_sessions: usize,
}

/// Default of `--max-decision-cost`.
pub const DEFAULT_MAX_DECISION_COST: u64 = 200_000_000;

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_body_bytes: 1 << 20,
            max_layout_bytes: 8 << 20,
            max_policy_bytes: 16 << 20,
            max_robots: 1000,
            max_tasks: 1000,
            ws_window: 16,
            ws_ping_interval: Duration::from_secs(30),
            max_in_flight: 64,
            decision_timeout: Duration::from_secs(5),
            outcome_wait: Duration::from_secs(2),
            max_decision_cost: DEFAULT_MAX_DECISION_COST,
            body_timeout: Duration::from_secs(10),
            max_ws_sessions: 256,
        }
    }
}

/// Everything a handler needs, behind one `Arc`: every request clones it (the router, the
/// route middleware and the handler each take a copy), and one reference count is cheaper
/// than a dozen.
#[derive(Clone)]
pub struct AppState(Arc<Shared>);

impl std::ops::Deref for AppState {
    type Target = Shared;

    fn deref(&self) -> &Shared {
        &self.0
    }
}

/// What an [`AppState`] shares.
#[derive(Clone)]
pub struct Shared {
    /// Layouts and their navigators.
    pub registry: Arc<Registry>,
    /// Where decisions are recorded.
    pub log: DecisionLog,
    /// The admin token; `None` disables layout writes.
    pub admin_token: Option<Arc<str>>,
    /// The client token; when set, allocation (HTTP and WebSocket) and outcomes require it
    /// (or the admin token).
    pub client_token: Option<Arc<str>>,
    /// Limits.
    pub limits: Arc<Limits>,
    /// Permits for decisions in flight (`limits.max_in_flight` of them).
    pub in_flight: Arc<tokio::sync::Semaphore>,
    /// Experiments looked up for routing requests.
    pub experiments: Arc<ExperimentCache>,
    /// Counters for `/metrics`.
    pub metrics: Arc<Metrics>,
    /// The policies requests may name (baselines, shipped and uploaded learned policies).
    pub policies: Arc<PolicyRegistry>,
    /// Open WebSocket sessions, asked to finish at shutdown.
    pub drain: Arc<Drain>,
    /// Permits for WebSocket sessions (`limits.max_ws_sessions` of them), each held by its
    /// session from the upgrade to the close.
    pub ws_sessions: Arc<tokio::sync::Semaphore>,
}

impl AppState {
    /// The state for `registry`, `log`, `admin_token` and `limits`.
    pub fn new(
        registry: Arc<Registry>,
        log: DecisionLog,
        admin_token: Option<Arc<str>>,
        limits: Limits,
    ) -> Self {
        let in_flight = Arc::new(tokio::sync::Semaphore::new(limits.max_in_flight));
        let ws_sessions = Arc::new(tokio::sync::Semaphore::new(
            limits.max_ws_sessions.min(tokio::sync::Semaphore::MAX_PERMITS),
        ));
        let experiments = Arc::new(ExperimentCache::new(registry.ttl()));
        let policies = Arc::new(PolicyRegistry::new(
            registry.db().clone(),
            registry.ttl(),
            Shipped::default(),
        ));
        AppState(Arc::new(Shared {
            registry,
            log,
            admin_token,
            client_token: None,
            limits: Arc::new(limits),
            in_flight,
            experiments,
            metrics: Arc::new(Metrics::default()),
            policies,
            drain: Arc::new(Drain::default()),
            ws_sessions,
        }))
    }

    /// This state requiring `token` (or the admin token) for allocation and outcomes.
    pub fn with_client_token(mut self, token: Option<Arc<str>>) -> Self {
        Arc::make_mut(&mut self.0).client_token = token;
        self
    }

    /// This state with `admin_token` (`None` disables layout writes).
    pub fn with_admin_token(mut self, token: Option<Arc<str>>) -> Self {
        Arc::make_mut(&mut self.0).admin_token = token;
        self
    }

    /// This state with `policies` instead of the baselines and uploads only.
    pub fn with_policies(mut self, policies: PolicyRegistry) -> Self {
        Arc::make_mut(&mut self.0).policies = Arc::new(policies);
        self
    }
}

/// The WebSocket sessions still open, and the signal asking them to finish.
///
/// axum's graceful shutdown waits for HTTP requests, but an upgraded connection lives in its
/// own task that the server no longer tracks. At shutdown [`Drain::stop`] tells every session
/// to stop reading, answer what it has read and close with 1001 (going away);
/// [`Drain::finish`] then waits for them before the decision log is flushed.
#[derive(Debug)]
pub struct Drain {
    stopping: tokio::sync::watch::Sender<bool>,
    open: AtomicUsize,
    idle: tokio::sync::Notify,
}

impl Default for Drain {
    fn default() -> Self {
        Drain {
            stopping: tokio::sync::watch::Sender::new(false),
            open: AtomicUsize::new(0),
            idle: tokio::sync::Notify::new(),
        }
    }
}

/// One open session, counted until dropped.
pub struct SessionGuard(Arc<Drain>);

impl Drop for SessionGuard {
    fn drop(&mut self) {
        if self.0.open.fetch_sub(1, Ordering::SeqCst) == 1 {
            self.0.idle.notify_waiters();
        }
    }
}

impl Drain {
    /// Counts a new session; its receiver turns `true` when the server stops.
    pub fn session(self: &Arc<Self>) -> (SessionGuard, tokio::sync::watch::Receiver<bool>) {
        self.open.fetch_add(1, Ordering::SeqCst);
        (SessionGuard(Arc::clone(self)), self.stopping.subscribe())
    }

    /// Asks every session (open now or opened later) to finish.
    pub fn stop(&self) {
        self.stopping.send_replace(true);
    }

    /// Sessions open now.
    pub fn open(&self) -> usize {
        self.open.load(Ordering::SeqCst)
    }

    /// Waits until no session is open or `timeout` has passed; returns the sessions still
    /// open.
    pub async fn finish(&self, timeout: Duration) -> usize {
        let deadline = tokio::time::Instant::now() + timeout;
        loop {
            // Created before the count is read, so a session ending in between still wakes us.
            let idle = self.idle.notified();
            let open = self.open();
            if open == 0 {
                return 0;
            }
            if tokio::time::timeout_at(deadline, idle).await.is_err() {
                return self.open();
            }
        }
    }
}
