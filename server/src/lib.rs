//! surfcast server: hosts baked characters and the player over HTTP. `app(state)` is the whole
//! service as an axum `Router` (tested without a socket); `run` binds it and shuts down
//! gracefully.
//!
//! - [`catalog`]: the characters under `SITE/characters/`, as `GET /api/characters` lists them.
//! - [`path`]: request path to file, never outside the root.
//! - [`range`]: the Range header (RFC 9110 section 14).
//! - [`files`]: validators, ranges, HEAD, content types and cache lifetimes for one file.
//! - [`metrics`]: the access log and `GET /metrics`.

pub mod catalog;
pub mod files;
pub mod metrics;
pub mod path;
pub mod range;

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;

use axum::Router;
use axum::body::Body;
use axum::extract::{Request, State};
use axum::http::{HeaderValue, Method, Response, StatusCode, header};
use axum::middleware::{self, Next};
use axum::routing::get;

pub use catalog::{CatalogEntry, CatalogError, scan};
pub use files::CachePolicy;


/// Which origins may read the site from another site's page (CORS, fetch standard).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Cors {
    /// Any origin: characters are public assets, as CDNs serve fonts.
    Any,
    /// Only these origins (e.g. `https://example.com`).
    Only(Vec<String>),
}

#[derive(Debug, Clone)]
pub struct Config {
    pub root: PathBuf,
    pub cors: Cors,
    pub cache: CachePolicy,
    pub limits: ServerLimits,
}

/// Connection limits: a slow or greedy client is dropped, the others are served meanwhile.
#[derive(Debug, Clone)]
pub struct ServerLimits {
    /// Longest wait for a request's header, from the first byte (slowloris).
    pub header_timeout: std::time::Duration,
    /// Longest time from a request's header to its response's header.
    pub request_timeout: std::time::Duration,
    /// Largest request header, in bytes (at least 8192).
    pub max_header_bytes: usize,
    /// Most connections served at once; more wait to be accepted.
    pub max_connections: usize,
}

impl Default for ServerLimits {
    fn default() -> Self {
        Self { header_timeout: std::time::Duration::from_secs(10), request_timeout: std::time::Duration::from_secs(30), max_header_bytes: 16 << 10, max_connections: 1024 }
    }
}

impl Config {
    pub fn new(root: PathBuf) -> Self {
        Self { root, cors: Cors::Any, cache: CachePolicy { immutable_max_age: 31_536_000, other_max_age: 0 }, limits: ServerLimits::default() }
    }
}

/// Shared by every request: the configuration and the counters.
#[derive(Debug)]
struct Shared {
    config: Config,
    metrics: metrics::Metrics,
    /// The root with symlinks resolved, once (a root that does not exist yet serves nothing).
    canonical_root: PathBuf,
}

impl Shared {
    fn new(config: Config) -> Self {
        let canonical_root = config.root.canonicalize().unwrap_or_else(|_| config.root.clone());
        Self { config, metrics: metrics::Metrics::default(), canonical_root }
    }
}

impl std::ops::Deref for Shared {
    type Target = Config;
    fn deref(&self) -> &Config {
        &self.config
    }
}

type AppState = Arc<Shared>;

/// The service: the catalog, the metrics, then every file under the root.
pub fn app(config: Config) -> Router {
    router(Arc::new(Shared::new(config)))
}

fn router(state: AppState) -> Router {
    Router::new()
        .route("/api/characters", get(characters))
        .route("/metrics", get(metrics_text))
        .fallback(file)
        .layer(middleware::from_fn_with_state(state.clone(), cors))
        .layer(middleware::from_fn_with_state(state.clone(), deadline))
        .layer(middleware::from_fn_with_state(state.clone(), observe))
        .with_state(state)
}

async fn metrics_text(State(s): State<AppState>) -> Response<Body> {
    let mut r = Response::new(Body::from(s.metrics.render()));
    r.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static("text/plain; version=0.0.4; charset=utf-8"));
    r.headers_mut().insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    r
}

/// The access log line and the counters, for every request.
async fn observe(State(s): State<AppState>, req: Request, next: Next) -> Response<Body> {
    let started = std::time::Instant::now();
    let method = req.method().clone();
    let path = req.uri().path().to_owned();
    let range = req.headers().get(header::RANGE).and_then(|v| v.to_str().ok()).map(str::to_owned);
    let res = next.run(req).await;
    let took = started.elapsed();
    let bytes = res.headers().get(header::CONTENT_LENGTH).and_then(|v| v.to_str().ok()).and_then(|v| v.parse::<u64>().ok()).unwrap_or(0);
    let status = res.status().as_u16();
    s.metrics.record(status, if method == Method::HEAD { 0 } else { bytes }, range.is_some(), took);
    tracing::info!(target: "surfcast::access", %method, path, range = range.as_deref().unwrap_or("-"), status, bytes, micros = took.as_micros() as u64);
    res
}

/// A response head must be ready within the request timeout (503 otherwise, section 15.6.4).
async fn deadline(State(cfg): State<AppState>, req: Request, next: Next) -> Response<Body> {
    match tokio::time::timeout(cfg.limits.request_timeout, next.run(req)).await {
        Ok(r) => r,
        Err(_) => {
            let mut r = Response::new(Body::from("request timed out\n"));
            *r.status_mut() = StatusCode::SERVICE_UNAVAILABLE;
            r
        }
    }
}

async fn characters(State(cfg): State<AppState>, req: Request) -> Response<Body> {
    let entries = match catalog::scan(&cfg.root) {
        Ok((entries, _skipped)) => entries,
        Err(e) => {
            let mut r = Response::new(Body::from(format!("catalog unavailable: {e}\n")));
            *r.status_mut() = StatusCode::INTERNAL_SERVER_ERROR;
            return r;
        }
    };
    let body = serde_json::to_vec(&entries).unwrap_or_default();
    let tag = format!("\"{}\"", &blake3::hash(&body).to_hex()[..20]);
    let mut r = if req.headers().get(header::IF_NONE_MATCH).and_then(|v| v.to_str().ok()).is_some_and(|v| files::weak_match(v, &tag)) {
        let mut r = Response::new(Body::empty());
        *r.status_mut() = StatusCode::NOT_MODIFIED;
        r
    } else if files::accepts(req.headers(), "gzip") && body.len() > 512 {
        // Compressed on the fly: the catalog changes whenever a character is published.
        use std::io::Write as _;
        let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        let _ = gz.write_all(&body);
        let mut r = Response::new(Body::from(gz.finish().unwrap_or_default()));
        r.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static("application/json"));
        r.headers_mut().insert(header::CONTENT_ENCODING, HeaderValue::from_static("gzip"));
        r
    } else {
        let mut r = Response::new(Body::from(body));
        r.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static("application/json"));
        r
    };
    r.headers_mut().insert(header::VARY, HeaderValue::from_static("Accept-Encoding"));
    r.headers_mut().insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    if let Ok(v) = HeaderValue::from_str(&tag) {
        r.headers_mut().insert(header::ETAG, v);
    }
    r
}

async fn file(State(cfg): State<AppState>, req: Request) -> Response<Body> {
    let method = req.method().clone();
    if method != Method::GET && method != Method::HEAD {
        let mut r = Response::new(Body::from("method not allowed\n"));
        *r.status_mut() = StatusCode::METHOD_NOT_ALLOWED;
        r.headers_mut().insert(header::ALLOW, HeaderValue::from_static("GET, HEAD, OPTIONS"));
        return r;
    }
    // The raw (still percent-encoded) path: decoding happens per segment in `path::resolve`.
    match path::resolve_in(&cfg.root, &cfg.canonical_root, req.uri().path()) {
        Some(p) => files::serve(&p, &method, req.headers(), &cfg.cache).await,
        None => files::not_found(),
    }
}

/// CORS (fetch standard): answers preflights and marks every response readable by the allowed
/// origins, exposing the headers a range-requesting player needs.
async fn cors(State(cfg): State<AppState>, req: Request, next: Next) -> Response<Body> {
    let origin = req.headers().get(header::ORIGIN).and_then(|v| v.to_str().ok()).map(str::to_owned);
    let allowed: Option<String> = match (&cfg.cors, &origin) {
        (Cors::Any, _) => Some("*".into()),
        (Cors::Only(list), Some(o)) if list.iter().any(|a| a == o) => Some(o.clone()),
        _ => None,
    };
    let preflight = req.method() == Method::OPTIONS && req.headers().contains_key(header::ACCESS_CONTROL_REQUEST_METHOD);
    let mut res = if preflight {
        let mut r = Response::new(Body::empty());
        *r.status_mut() = StatusCode::NO_CONTENT;
        let h = r.headers_mut();
        h.insert(header::ACCESS_CONTROL_ALLOW_METHODS, HeaderValue::from_static("GET, HEAD, OPTIONS"));
        h.insert(header::ACCESS_CONTROL_ALLOW_HEADERS, HeaderValue::from_static("Range, If-None-Match, If-Modified-Since, If-Range"));
        h.insert(header::ACCESS_CONTROL_MAX_AGE, HeaderValue::from_static("86400"));
        r
    } else {
        next.run(req).await
    };
    let h = res.headers_mut();
    if let Some(a) = allowed.and_then(|a| HeaderValue::from_str(&a).ok()) {
        h.insert(header::ACCESS_CONTROL_ALLOW_ORIGIN, a);
        h.insert(header::ACCESS_CONTROL_EXPOSE_HEADERS, HeaderValue::from_static("Content-Range, Content-Length, ETag, Accept-Ranges"));
    }
    if matches!(cfg.cors, Cors::Only(_)) {
        h.append(header::VARY, HeaderValue::from_static("Origin"));
    }
    res
}

/// Serves `config` on `addr` until SIGINT or SIGTERM, finishing requests in flight.
pub async fn run(addr: SocketAddr, config: Config) -> std::io::Result<()> {
    let listener = tokio::net::TcpListener::bind(addr).await?;
    serve_listener(listener, config, shutdown_signal()).await
}

/// Serves on a bound listener until `shutdown` completes, then waits for open connections to
/// finish their requests. HTTP/1.1 with the header timeout and size limit of `config.limits`;
/// at most `max_connections` at once (the rest wait in the listen queue).
pub async fn serve_listener(listener: tokio::net::TcpListener, config: Config, shutdown: impl std::future::Future<Output = ()>) -> std::io::Result<()> {
    let limits = config.limits.clone();
    let state: AppState = Arc::new(Shared::new(config));
    let router = router(state.clone());
    let graceful = hyper_util::server::graceful::GracefulShutdown::new();
    let slots = Arc::new(tokio::sync::Semaphore::new(limits.max_connections.max(1)));
    let mut shutdown = std::pin::pin!(shutdown);
    loop {
        let permit = tokio::select! {
            p = slots.clone().acquire_owned() => match p { Ok(p) => p, Err(_) => break },
            _ = &mut shutdown => break,
        };
        let (stream, _peer) = tokio::select! {
            a = listener.accept() => match a {
                Ok(a) => a,
                Err(_) => {
                    // Out of file descriptors and the like: wait a moment rather than spin.
                    tokio::time::sleep(std::time::Duration::from_millis(50)).await;
                    continue;
                }
            },
            _ = &mut shutdown => break,
        };
        let service = hyper_util::service::TowerToHyperService::new(router.clone());
        let mut builder = hyper::server::conn::http1::Builder::new();
        builder.timer(hyper_util::rt::TokioTimer::new()).header_read_timeout(limits.header_timeout).max_buf_size(limits.max_header_bytes.max(8192));
        let conn = builder.serve_connection(hyper_util::rt::TokioIo::new(stream), service);
        let conn = graceful.watch(conn);
        let counted = state.clone();
        counted.metrics.connection(1);
        tokio::spawn(async move {
            let _ = conn.await;
            counted.metrics.connection(-1);
            drop(permit);
        });
    }
    drop(listener);
    graceful.shutdown().await;
    Ok(())
}

async fn shutdown_signal() {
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
        _ = ctrl_c => {},
        _ = term => {},
    }
}
