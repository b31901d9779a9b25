//! Every limit of the service in one place, with its default. `glovetrack
//! serve` fills it from flags and `GLOVETRACK_*` environment variables.

use std::net::SocketAddr;
use std::time::Duration;

/// Configuration of the service. Sizes are bytes, times milliseconds or
/// seconds as the name says.
#[derive(Clone, Debug, clap::Args)]
pub struct ServerConfig {
    /// Address to listen on.
    #[arg(long, env = "GLOVETRACK_ADDR", default_value = "127.0.0.1:8080")]
    pub addr: SocketAddr,
    /// Largest JSON body on the small routes (sessions, frames).
    #[arg(long, env = "GLOVETRACK_JSON_BODY_LIMIT", default_value_t = 64 * 1024)]
    pub json_body_limit: usize,
    /// Largest upload: a sequence (JSON or multipart) or an image frame.
    #[arg(long, env = "GLOVETRACK_UPLOAD_BODY_LIMIT", default_value_t = 16 * 1024 * 1024)]
    pub upload_body_limit: usize,
    /// Largest WebSocket message (and frame); bigger ones close the socket with 1009.
    #[arg(long, env = "GLOVETRACK_WS_MESSAGE_LIMIT", default_value_t = 4 * 1024 * 1024)]
    pub ws_message_limit: usize,
    /// Cap on bytes waiting to be written to one WebSocket (a native
    /// descriptor is about 9 KiB, a webxr or openxr one about 12 KiB).
    #[arg(long, env = "GLOVETRACK_WS_WRITE_BUFFER_LIMIT", default_value_t = 256 * 1024)]
    pub ws_write_buffer_limit: usize,
    /// Largest number of pixels an image frame may claim (checked before decoding).
    #[arg(long, env = "GLOVETRACK_MAX_IMAGE_PIXELS", default_value_t = 4096 * 4096)]
    pub max_image_pixels: u64,
    /// Most live sessions; creating one more answers 503 with Retry-After.
    #[arg(long, env = "GLOVETRACK_MAX_SESSIONS", default_value_t = 1024)]
    pub max_sessions: usize,
    /// A session unused for this long (and with no stream attached) is removed.
    #[arg(long, env = "GLOVETRACK_SESSION_IDLE_SECS", default_value_t = 600)]
    pub session_idle_secs: u64,
    /// Frames of one session waiting to be fitted. Past it a WebSocket drops its
    /// oldest pending frame, REST answers 429 with Retry-After.
    #[arg(long, env = "GLOVETRACK_SESSION_QUEUE_DEPTH", default_value_t = 8)]
    pub session_queue_depth: usize,
    /// Frames of all sessions and jobs waiting for a worker. Past it REST answers
    /// 503 with Retry-After and a WebSocket drops frames.
    #[arg(long, env = "GLOVETRACK_WORKER_QUEUE_DEPTH", default_value_t = 512)]
    pub worker_queue_depth: usize,
    /// Descriptors waiting to be written to one WebSocket; past it the oldest is dropped.
    #[arg(long, env = "GLOVETRACK_STREAM_OUTBOX_DEPTH", default_value_t = 16)]
    pub stream_outbox_depth: usize,
    /// Levenberg–Marquardt iterations one frame of a live session may take
    /// in all (fits, tentative fits, searches); a search that needs more
    /// goes on over the next frames. 0 means no limit. Sequence jobs are
    /// not limited.
    #[arg(long, env = "GLOVETRACK_FRAME_ITERATION_BUDGET", default_value_t = 150)]
    pub frame_iteration_budget: u32,
    /// Fitting threads; 0 means one per core.
    #[arg(long, env = "GLOVETRACK_WORKERS", default_value_t = 0)]
    pub workers: usize,
    /// Most live sessions one client may hold (a client is its token, or
    /// without tokens its address); one more answers 429.
    #[arg(
        long,
        env = "GLOVETRACK_MAX_SESSIONS_PER_CLIENT",
        default_value_t = 256
    )]
    pub max_sessions_per_client: usize,
    /// Most open streams one client may hold; one more answers 429.
    #[arg(long, env = "GLOVETRACK_MAX_STREAMS_PER_CLIENT", default_value_t = 256)]
    pub max_streams_per_client: usize,
    /// Most jobs one client may hold (queued, running or kept); one more answers 429.
    #[arg(long, env = "GLOVETRACK_MAX_JOBS_PER_CLIENT", default_value_t = 16)]
    pub max_jobs_per_client: usize,
    /// Most sequence jobs kept at once (queued, running or finished).
    #[arg(long, env = "GLOVETRACK_MAX_JOBS", default_value_t = 64)]
    pub max_jobs: usize,
    /// How long a finished job and its descriptors are kept.
    #[arg(long, env = "GLOVETRACK_JOB_RETENTION_SECS", default_value_t = 600)]
    pub job_retention_secs: u64,
    /// Most frames in one job's sequence (an hour at 30 Hz); more is 413.
    #[arg(long, env = "GLOVETRACK_MAX_JOB_FRAMES", default_value_t = 108_000)]
    pub max_job_frames: usize,
    /// Most bytes of one job's descriptors; a job that passes it fails.
    /// Native descriptors are about 9 KiB a frame.
    #[arg(long, env = "GLOVETRACK_MAX_JOB_RESULT_BYTES", default_value_t = 1 << 30)]
    pub max_job_result_bytes: u64,
    /// Folder of the jobs' result files (default: the system's temporary
    /// folder). Results are streamed from there, never held in memory.
    #[arg(long, env = "GLOVETRACK_JOB_DIR")]
    pub job_dir: Option<std::path::PathBuf>,
    /// Origins whose pages may use the service, comma-separated (`*` for
    /// any): CORS for REST, and who may open a WebSocket. A preflight or a
    /// POST, PUT, PATCH or DELETE from another origin is refused (403). A
    /// request without `Origin` (not a browser) and a same-origin page are
    /// always allowed.
    #[arg(long, env = "GLOVETRACK_ALLOWED_ORIGINS", value_delimiter = ',')]
    pub allowed_origins: Vec<String>,
    /// File of bearer tokens, one a line (`#` starts a comment). When given,
    /// every `/v1/...` route needs `Authorization: Bearer TOKEN`; a stream
    /// may offer the subprotocol `bearer.TOKEN` instead.
    #[arg(long, env = "GLOVETRACK_TOKEN_FILE", value_name = "FILE")]
    pub token_file: Option<std::path::PathBuf>,
    /// Interval of server pings on a WebSocket.
    #[arg(long, env = "GLOVETRACK_PING_INTERVAL_MS", default_value_t = 10_000)]
    pub ping_interval_ms: u64,
    /// Pings without any answer after which a WebSocket peer counts as dead.
    #[arg(long, env = "GLOVETRACK_MISSED_PINGS", default_value_t = 3)]
    pub missed_pings: u32,
    /// Longest wait for one WebSocket write before the peer counts as stuck.
    #[arg(long, env = "GLOVETRACK_WS_WRITE_TIMEOUT_MS", default_value_t = 10_000)]
    pub ws_write_timeout_ms: u64,
    /// Time a client has to send the request headers; also how long a
    /// kept-alive connection may sit idle between requests.
    #[arg(long, env = "GLOVETRACK_HEADER_TIMEOUT_MS", default_value_t = 10_000)]
    pub header_timeout_ms: u64,
    /// Longest pause while a request body arrives (408 after it).
    #[arg(
        long,
        env = "GLOVETRACK_BODY_IDLE_TIMEOUT_MS",
        default_value_t = 10_000
    )]
    pub body_idle_timeout_ms: u64,
    /// Longest time for a whole request, body and answer (408 after it).
    #[arg(long, env = "GLOVETRACK_REQUEST_TIMEOUT_MS", default_value_t = 30_000)]
    pub request_timeout_ms: u64,
    /// Most open WebSocket streams; one more answers 503 with Retry-After.
    #[arg(long, env = "GLOVETRACK_MAX_STREAMS", default_value_t = 1024)]
    pub max_streams: usize,
    /// Most sequence uploads read and prepared at once. Each holds its body
    /// and parsed frames (up to about twice `--upload-body-limit`) until its
    /// frames are spooled; one more waits, its body unread, for
    /// `--upload-wait-ms`, then answers 503 with Retry-After.
    #[arg(long, env = "GLOVETRACK_MAX_CONCURRENT_UPLOADS", default_value_t = 4)]
    pub max_concurrent_uploads: usize,
    /// Longest wait of an upload for its turn (see `--max-concurrent-uploads`).
    #[arg(long, env = "GLOVETRACK_UPLOAD_WAIT_MS", default_value_t = 5_000)]
    pub upload_wait_ms: u64,
    /// Most open connections from one address; further ones are closed at once.
    #[arg(
        long,
        env = "GLOVETRACK_MAX_CONNECTIONS_PER_CLIENT",
        default_value_t = 512
    )]
    pub max_connections_per_client: usize,
    /// Most open HTTP connections (streams not counted); further ones wait to be accepted.
    #[arg(long, env = "GLOVETRACK_MAX_CONNECTIONS", default_value_t = 4096)]
    pub max_connections: usize,
    /// Time given on shutdown to finish in-flight frames and close sockets.
    #[arg(long, env = "GLOVETRACK_SHUTDOWN_GRACE_MS", default_value_t = 5_000)]
    pub shutdown_grace_ms: u64,
    /// Addresses of proxies in front of the service (nginx), comma-separated.
    /// A request from one counts against the client its last
    /// `X-Forwarded-For` entry names, and its connections are not capped
    /// per client (the proxy's own limits apply).
    #[arg(long, env = "GLOVETRACK_TRUSTED_PROXIES", value_delimiter = ',')]
    pub trusted_proxies: Vec<std::net::IpAddr>,
    /// A shared store, `redis://host:port/db`: sessions snapshot into it
    /// and any replica with the same store can take them over. Without it
    /// everything lives in this process.
    #[arg(long, env = "GLOVETRACK_STORE", value_name = "URL")]
    pub store: Option<String>,
    /// This replica's name in the store's leases (default: host name,
    /// process id and a random suffix). Must differ between replicas.
    #[arg(long, env = "GLOVETRACK_REPLICA")]
    pub replica: Option<String>,
    /// Lifetime of a session's lease in the store: how long a replica that
    /// died keeps its sessions before another may take them. Renewed every
    /// third of it.
    #[arg(long, env = "GLOVETRACK_LEASE_MS", default_value_t = 3_000)]
    pub lease_ms: u64,
    /// A session's snapshot is written after every this many frames; a
    /// replica that dies loses at most these frames of each session, plus
    /// the writes in flight.
    #[arg(long, env = "GLOVETRACK_SNAPSHOT_EVERY", default_value_t = 1)]
    pub snapshot_every: u64,
    /// Longest wait for one answer from the store.
    #[arg(long, env = "GLOVETRACK_STORE_TIMEOUT_MS", default_value_t = 1_000)]
    pub store_timeout_ms: u64,
    /// Log as JSON lines instead of text.
    #[arg(long, env = "GLOVETRACK_LOG_JSON")]
    pub log_json: bool,
}

impl Default for ServerConfig {
    /// The documented defaults (the flags' defaults), ignoring the environment.
    fn default() -> Self {
        #[derive(clap::Parser)]
        struct Defaults {
            #[command(flatten)]
            config: ServerConfig,
        }
        // Parsing no arguments yields the declared defaults; clearing the
        // `env` lookups keeps the process environment out of it.
        let command = <Defaults as clap::CommandFactory>::command();
        let command = command.mut_args(|a| a.env(None::<&str>));
        let matches = command
            .no_binary_name(true)
            .get_matches_from(Vec::<String>::new());
        <Defaults as clap::FromArgMatches>::from_arg_matches(&matches)
            .map(|d| d.config)
            .unwrap_or_else(|e| unreachable!("the declared defaults parse: {e}"))
    }
}

impl ServerConfig {
    /// The tracker tuning of a live session: the default, within the frame budget.
    pub fn session_tracker(&self) -> glovetrack_core::TrackerConfig {
        let mut config = glovetrack_core::TrackerConfig::default();
        config.budget.iterations_per_frame =
            (self.frame_iteration_budget > 0).then_some(self.frame_iteration_budget);
        config
    }

    /// Number of fitting threads to start.
    pub fn worker_threads(&self) -> usize {
        match self.workers {
            0 => std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1),
            n => n,
        }
    }

    /// What one job may take.
    pub fn job_limits(&self) -> crate::server::jobs::JobLimits {
        crate::server::jobs::JobLimits {
            max_jobs: self.max_jobs,
            max_frames: self.max_job_frames,
            max_result_bytes: self.max_job_result_bytes,
            dir: self.job_dir.clone().unwrap_or_else(std::env::temp_dir),
            max_image_pixels: self.max_image_pixels,
        }
    }

    /// How to reach the shared store, if one is configured.
    pub fn store_config(&self) -> Option<crate::server::store::StoreConfig> {
        let url = self.store.clone()?;
        let replica = self.replica.clone().unwrap_or_else(|| {
            let host = std::fs::read_to_string("/etc/hostname")
                .map(|h| h.trim().to_string())
                .unwrap_or_else(|_| "replica".into());
            let suffix = uuid::Uuid::new_v4().simple().to_string();
            format!("{host}-{}-{}", std::process::id(), &suffix[..8])
        });
        Some(crate::server::store::StoreConfig {
            url,
            replica,
            lease: Duration::from_millis(self.lease_ms.max(30)),
            idle: self.session_idle(),
            timeout: Duration::from_millis(self.store_timeout_ms.max(1)),
        })
    }

    pub fn session_idle(&self) -> Duration {
        Duration::from_secs(self.session_idle_secs)
    }

    pub fn job_retention(&self) -> Duration {
        Duration::from_secs(self.job_retention_secs)
    }

    pub fn ping_interval(&self) -> Duration {
        Duration::from_millis(self.ping_interval_ms.max(1))
    }

    pub fn ws_write_timeout(&self) -> Duration {
        Duration::from_millis(self.ws_write_timeout_ms)
    }

    pub fn header_timeout(&self) -> Duration {
        Duration::from_millis(self.header_timeout_ms)
    }

    pub fn body_idle_timeout(&self) -> Duration {
        Duration::from_millis(self.body_idle_timeout_ms)
    }

    pub fn request_timeout(&self) -> Duration {
        Duration::from_millis(self.request_timeout_ms)
    }

    pub fn shutdown_grace(&self) -> Duration {
        Duration::from_millis(self.shutdown_grace_ms)
    }
}
