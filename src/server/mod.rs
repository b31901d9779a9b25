//! The HTTP and WebSocket service (INTERFACES §4): `glovetrack serve`.
//!
//! [`app`] builds the router from an [`AppState`] (tests drive it without a
//! socket); [`serve`] runs it on a listener through hyper with a header read
//! timeout, a connection cap and graceful shutdown; [`run`] is the command.

use std::future::Future;
use std::sync::Arc;
use std::time::Duration;

use axum::Router;
use axum::http::{HeaderName, StatusCode};
use hyper::body::Incoming;
use hyper_util::rt::{TokioIo, TokioTimer};
use metrics_exporter_prometheus::PrometheusHandle;
use tokio::net::TcpListener;
use tokio::sync::Semaphore;
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;
use tower::{Service, ServiceBuilder};
use tower_http::catch_panic::CatchPanicLayer;
use tower_http::compression::CompressionLayer;
use tower_http::limit::RequestBodyLimitLayer;
use tower_http::request_id::{MakeRequestUuid, PropagateRequestIdLayer, SetRequestIdLayer};
use tower_http::timeout::{RequestBodyTimeoutLayer, TimeoutLayer};
use tower_http::trace::TraceLayer;
use utoipa_swagger_ui::SwaggerUi;

pub mod access;
pub mod configuration;
pub mod demo;
pub mod error;
pub mod extract;
pub mod images;
pub mod intake;
pub mod jobs;
pub mod openapi;
pub mod queue;
mod routes;
pub mod schemas;
pub mod sessions;
pub mod shares;
pub mod spool;
pub mod store;
pub mod stream;
pub mod telemetry;
pub mod workers;

pub use configuration::ServerConfig;

use access::{TokenFileError, Tokens};
use jobs::JobRegistry;
use sessions::Session;
use sessions::SessionRegistry;
use shares::Shares;
use store::Store;
use workers::WorkerPool;

/// Everything the handlers share.
pub struct App {
    pub config: ServerConfig,
    /// The tokens of `--token-file`; without it the API is open.
    pub tokens: Option<Tokens>,
    pub sessions: SessionRegistry,
    /// Jobs run here: all of them, or with a store those taken from the queue.
    pub jobs: JobRegistry,
    /// The shared job queue, with a store.
    pub queue: Option<queue::JobQueue>,
    pub pool: Arc<WorkerPool>,
    pub metrics: PrometheusHandle,
    /// Cancelled when the service begins to shut down.
    pub shutdown: CancellationToken,
    /// The WebSocket streams, waited for on shutdown.
    pub tasks: TaskTracker,
    /// One permit per stream that may still open.
    pub stream_slots: Arc<Semaphore>,
    /// One permit per sequence upload that may be read and prepared now.
    pub upload_slots: Arc<Semaphore>,
    /// What each client holds of the sessions, streams and jobs.
    pub shares: ClientShares,
}

/// Each client's share of the places (see [`shares`]).
pub struct ClientShares {
    pub sessions: Arc<Shares>,
    pub streams: Arc<Shares>,
    pub jobs: Arc<Shares>,
}

/// The shared state of the routes.
pub type AppState = Arc<App>;

impl App {
    /// State for `config` without a shared store: reads the token file,
    /// starts the fitting threads.
    pub fn new(config: ServerConfig) -> Result<AppState, TokenFileError> {
        App::with_store(config, None)
    }

    /// State for `config` whose sessions snapshot into `store`.
    pub fn with_store(
        config: ServerConfig,
        store: Option<Arc<Store>>,
    ) -> Result<AppState, TokenFileError> {
        let tokens = config.token_file.as_deref().map(Tokens::load).transpose()?;
        if let Some(n) = tokens.as_ref().map(Tokens::not_for_subprotocols)
            && n > 0
        {
            tracing::warn!(
                tokens = n,
                "tokens with / or = work in Authorization headers only: browsers cannot offer them as a WebSocket subprotocol"
            );
        }
        let pool = WorkerPool::start(config.worker_threads(), config.worker_queue_depth);
        let queue = store.clone().map(|s| {
            queue::JobQueue::new(
                s,
                config.job_retention(),
                config.max_jobs,
                config.max_jobs_per_client,
                config.job_limits().dir,
            )
        });
        Ok(Arc::new(App {
            tokens,
            queue,
            sessions: SessionRegistry::new(
                config.max_sessions,
                config.session_queue_depth,
                config.session_tracker(),
                store.map(|s| (s, config.snapshot_every)),
            ),
            jobs: JobRegistry::new(config.job_limits()),
            pool,
            metrics: telemetry::metrics_handle(),
            shutdown: CancellationToken::new(),
            tasks: TaskTracker::new(),
            stream_slots: Arc::new(Semaphore::new(config.max_streams)),
            upload_slots: Arc::new(Semaphore::new(config.max_concurrent_uploads)),
            shares: ClientShares {
                sessions: Shares::new(
                    "sessions",
                    "--max-sessions-per-client",
                    config.max_sessions_per_client,
                ),
                streams: Shares::new(
                    "streams",
                    "--max-streams-per-client",
                    config.max_streams_per_client,
                ),
                jobs: Shares::new("jobs", "--max-jobs-per-client", config.max_jobs_per_client),
            },
            config,
        }))
    }

    /// Sets the gauges that are cheaper to read than to keep current.
    pub fn refresh_gauges(&self) {
        metrics::gauge!("glovetrack_sessions").set(self.sessions.len() as f64);
        metrics::gauge!("glovetrack_queue_depth").set(self.pool.pending() as f64);
    }

    /// Removes idle sessions (here and in the store) and expired jobs.
    async fn expire(&self) {
        let sessions = self.sessions.expire(self.config.session_idle());
        let jobs = self.jobs.expire(self.config.job_retention());
        if !sessions.is_empty() || jobs > 0 {
            tracing::info!(sessions = sessions.len(), jobs, "expired");
        }
        if let Some(store) = self.sessions.store() {
            for id in &sessions {
                let _ = store.delete(id).await;
            }
        }
        self.metrics.run_upkeep();
    }

    /// The session `id`, held here or taken over from the store; a session
    /// taken over counts in `client`'s share.
    pub async fn find_session(
        &self,
        id: &str,
        client: &shares::Client,
    ) -> Result<Arc<Session>, error::ApiError> {
        self.sessions
            .find(id, &self.pool, || self.shares.sessions.take(client))
            .await
    }
}

/// Writes staged snapshots as they come, renews the leases (dropping the
/// sessions another replica took) and hands sessions over when asked.
async fn keep_store(state: AppState, store: Arc<Store>) {
    let writes = async {
        loop {
            let written = store.write_pending().await;
            state.sessions.moved(&written.lost);
            state.sessions.snapshot_again(&written.taken_back);
        }
    };
    let renewals = async {
        let mut tick = tokio::time::interval(store.renewal_interval());
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        loop {
            tick.tick().await;
            match store.renew(&state.sessions.ids()).await {
                Ok(renewed) => {
                    state.sessions.moved(&renewed.lost);
                    state.sessions.snapshot_again(&renewed.taken_back);
                }
                Err(e) => tracing::warn!(error = %e, "the leases were not renewed"),
            }
        }
    };
    let handovers = store.serve_handovers(|id| {
        let state = state.clone();
        let store = store.clone();
        async move {
            // Its streams close (1012) and its clients reconnect to the asker.
            state.sessions.moved(std::slice::from_ref(&id));
            store.hand_over(&id).await;
        }
    });
    let jobs = async {
        let Some(queue) = &state.queue else { return };
        // At most as many jobs at once as the pool runs in the background.
        let cap = state.pool.background_capacity();
        let mut tick = tokio::time::interval(JOB_POLL);
        loop {
            tick.tick().await;
            let running = state.jobs.running_taken();
            let lost = queue.renew(&running).await.unwrap_or_default();
            state.jobs.cancel(&lost);
            let _ = queue.requeue_orphans().await;
            for _ in running.len().saturating_sub(lost.len())..cap {
                match queue.take().await {
                    Ok(Some((id, input))) => {
                        let results = queue.results(&id);
                        if let Err(e) =
                            state
                                .jobs
                                .run_taken(id.clone(), input, &state.pool, results)
                        {
                            tracing::warn!(job = %id, error = %e, "a job taken from the queue did not start");
                        }
                    }
                    Ok(None) => break,
                    Err(e) => {
                        tracing::debug!(error = %e, "no job taken");
                        break;
                    }
                }
            }
        }
    };
    tokio::join!(writes, renewals, handovers, jobs);
}

/// How often a replica looks for queued jobs and renews its jobs' leases.
const JOB_POLL: Duration = Duration::from_millis(200);

/// On shutdown with a store: writes the last snapshots and lets go of the
/// leases, so other replicas take the sessions over at once.
async fn hand_over(state: &AppState, store: &Store) {
    let written = store.flush().await;
    state.sessions.moved(&written.lost);
    if !written.taken_back.is_empty() {
        state.sessions.snapshot_again(&written.taken_back);
        store.flush().await;
    }
    let ids = state.sessions.ids();
    for id in &ids {
        let _ = store.release(id).await;
    }
    store.stop_heartbeat().await;
    tracing::info!(sessions = ids.len(), "handed the sessions over");
}

/// The router with every route, the docs and the tower layers (tracing,
/// request ids, origin rule and CORS, tokens, compression, problem
/// documents, panics as 500, timeouts, body limit).
pub fn app(state: AppState) -> Router {
    let config = &state.config;
    let (router, _) = routes::router(config).split_for_parts();
    let request_id = HeaderName::from_static("x-request-id");
    router
        .merge(SwaggerUi::new("/docs").url("/openapi.json", openapi::document()))
        .fallback(error::route_not_found)
        .layer(
            ServiceBuilder::new()
                .layer(TraceLayer::new_for_http())
                .layer(SetRequestIdLayer::new(request_id.clone(), MakeRequestUuid))
                .layer(PropagateRequestIdLayer::new(request_id))
                .layer(axum::middleware::from_fn_with_state(
                    state.clone(),
                    access::guard_origin,
                ))
                .layer(access::cors(&config.allowed_origins))
                .layer(axum::middleware::from_fn_with_state(
                    state.clone(),
                    access::require_token,
                ))
                .layer(CompressionLayer::new())
                .layer(axum::middleware::from_fn(error::problem_for_bare_errors))
                // A bug in a handler answers 500 (made a problem document above)
                // instead of dropping the connection.
                .layer(CatchPanicLayer::new())
                .layer(TimeoutLayer::with_status_code(
                    StatusCode::REQUEST_TIMEOUT,
                    config.request_timeout(),
                ))
                .layer(RequestBodyTimeoutLayer::new(config.body_idle_timeout()))
                .layer(RequestBodyLimitLayer::new(config.upload_body_limit)),
        )
        .with_state(state)
}

/// Serves `state` on `listener` until `shutdown` resolves, then stops
/// accepting, lets requests and in-flight frames finish (streams close with
/// 1001) within the grace time, and stops the fitting threads.
pub async fn serve(
    listener: TcpListener,
    state: AppState,
    shutdown: impl Future<Output = ()> + Send,
) {
    let router = app(state.clone());
    let mut http = hyper::server::conn::http1::Builder::new();
    http.timer(TokioTimer::new())
        .header_read_timeout(state.config.header_timeout())
        .keep_alive(true);
    let connections = Arc::new(Semaphore::new(state.config.max_connections.max(1)));
    let per_client = Shares::new(
        "connections",
        "--max-connections-per-client",
        state.config.max_connections_per_client,
    );
    let http_tasks = TaskTracker::new();
    let janitor = tokio::spawn(expire_regularly(state.clone()));
    let keeper = state
        .sessions
        .store()
        .map(|store| tokio::spawn(keep_store(state.clone(), store.clone())));
    tokio::pin!(shutdown);
    loop {
        let permit = tokio::select! {
            permit = connections.clone().acquire_owned() => permit,
            _ = &mut shutdown => break,
        };
        let Ok(permit) = permit else { break };
        let (stream, peer) = tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok(a) => a,
                Err(e) => {
                    // Out of file descriptors and the like: wait instead of spinning.
                    tracing::warn!(error = %e, "accept failed");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                    continue;
                }
            },
            _ = &mut shutdown => break,
        };
        let proxied = state.config.trusted_proxies.contains(&peer.ip());
        // One address may not hold every connection (a proxy's are its own to limit).
        let share = if proxied {
            None
        } else {
            match per_client.take(&shares::Client::at(Some(peer))) {
                Ok(share) => Some(share),
                Err(_) => {
                    metrics::counter!("glovetrack_connections_refused_total").increment(1);
                    drop(stream);
                    continue;
                }
            }
        };
        let _ = stream.set_nodelay(true);
        let router = router.clone();
        let service =
            hyper::service::service_fn(move |mut request: axum::http::Request<Incoming>| {
                // Where the request came from: the client of the fair shares.
                request
                    .extensions_mut()
                    .insert(axum::extract::ConnectInfo(peer));
                if proxied && let Some(client) = shares::Client::forwarded(request.headers()) {
                    request.extensions_mut().insert(client);
                }
                router.clone().call(request)
            });
        let connection = http
            .serve_connection(TokioIo::new(stream), service)
            .with_upgrades();
        let stop = state.shutdown.clone();
        http_tasks.spawn(async move {
            tokio::pin!(connection);
            tokio::select! {
                _ = connection.as_mut() => {}
                _ = stop.cancelled() => {
                    connection.as_mut().graceful_shutdown();
                    let _ = connection.await;
                }
            }
            drop((permit, share));
        });
    }
    drop(listener);
    tracing::info!("shutting down");
    state.shutdown.cancel();
    let grace = state.config.shutdown_grace();
    http_tasks.close();
    state.tasks.close();
    let _ = tokio::time::timeout(grace + Duration::from_secs(1), async {
        tokio::join!(http_tasks.wait(), state.tasks.wait())
    })
    .await;
    janitor.abort();
    if let Some(keeper) = keeper {
        keeper.abort();
    }
    if let Some(store) = state.sessions.store() {
        hand_over(&state, store).await;
    }
    let pool = state.pool.clone();
    let _ = tokio::task::spawn_blocking(move || pool.shutdown()).await;
}

async fn expire_regularly(state: AppState) {
    let mut tick = tokio::time::interval(Duration::from_secs(1));
    loop {
        tick.tick().await;
        state.expire().await;
    }
}

/// Why `glovetrack serve` could not start.
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    #[error(transparent)]
    Tokens(#[from] TokenFileError),
    #[error("--store: {0}")]
    Store(#[from] store::StoreError),
    #[error("cannot serve on {addr}: {source}")]
    Bind {
        addr: std::net::SocketAddr,
        source: std::io::Error,
    },
}

/// `glovetrack serve`: logs, reads the token file, binds, serves until
/// SIGTERM or SIGINT.
pub async fn run(config: ServerConfig) -> Result<(), StartError> {
    telemetry::init_logging(config.log_json);
    let addr = config.addr;
    let store = match config.store_config() {
        Some(store) => Some(Store::connect(store).await?),
        None => None,
    };
    let state = App::with_store(config, store)?;
    let bind = |source| StartError::Bind { addr, source };
    let listener = TcpListener::bind(addr).await.map_err(bind)?;
    let local = listener.local_addr().map_err(bind)?;
    tracing::info!(addr = %local, workers = state.config.worker_threads(), tokens = state.tokens.is_some(),
        replica = state.sessions.store().map(|s| s.config.replica.as_str()), "listening");
    serve(listener, state, shutdown_signal()).await;
    Ok(())
}

/// Resolves on SIGINT (Ctrl-C) or SIGTERM.
pub async fn shutdown_signal() {
    let interrupt = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let terminate = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let terminate = std::future::pending::<()>();
    tokio::select! { _ = interrupt => {}, _ = terminate => {} }
}
