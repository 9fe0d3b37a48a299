//! surfcast server: hosts baked characters and the player over HTTP. `app(state)` is the whole
//! service as an axum `Router` (tested without a socket); `run` binds it and shuts down
//! gracefully.
//!
//! - [`catalog`]: the characters under `SITE/characters/`, as `GET /api/characters` lists them.
//! - [`path`]: request path to file, never outside the root.
//! - [`range`]: the Range header (RFC 9110 section 14).
//! - [`files`]: validators, ranges, HEAD, content types and cache lifetimes for one file.
//! - [`metrics`]: the access log and `GET /metrics`.
//! - `conn`: one HTTP/1.1 connection; file bodies go out with sendfile(2).

pub mod catalog;
mod conn;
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
        Self {
            header_timeout: std::time::Duration::from_secs(10),
            request_timeout: std::time::Duration::from_secs(30),
            max_header_bytes: 16 << 10,
            max_connections: 1024,
        }
    }
}

impl Config {
    pub fn new(root: PathBuf) -> Self {
        Self {
            root,
            cors: Cors::Any,
            cache: CachePolicy { immutable_max_age: 31_536_000, other_max_age: 0 },
            limits: ServerLimits::default(),
        }
    }
}

/// Shared by every request: the configuration and the counters.
#[derive(Debug)]
struct Shared {
    config: Config,
    metrics: metrics::Metrics,
    /// The root, opened once.
    site: path::Root,
}

impl Shared {
    fn new(config: Config) -> Self {
        let root = path::Root::new(&config.root);
        Self { config, metrics: metrics::Metrics::default(), site: root }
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
        .layer(middleware::from_fn_with_state(state.clone(), around))
        .with_state(state)
}

async fn metrics_text(State(s): State<AppState>) -> Response<Body> {
    let mut r = Response::new(Body::from(s.metrics.render()));
    r.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static("text/plain; version=0.0.4; charset=utf-8"));
    r.headers_mut().insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    r
}

/// Around every request, in one layer: CORS, the request deadline, the access log line and
/// the counters.
async fn around(State(s): State<AppState>, req: Request, next: Next) -> Response<Body> {
    let started = std::time::Instant::now();
    let method = req.method().clone();
    let is_range = req.headers().contains_key(header::RANGE);
    // The line's fields are copied only when the access log is on.
    let logged = tracing::enabled!(target: "surfcast::access", tracing::Level::INFO)
        .then(|| (req.uri().path().to_owned(), req.headers().get(header::RANGE).and_then(|v| v.to_str().ok()).map(str::to_owned)));
    let res = cors(&s, req, |req| deadline(&s, req, next)).await;
    let took = started.elapsed();
    let bytes = res
        .headers()
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse::<u64>().ok())
        .or_else(|| http_body::Body::size_hint(res.body()).exact())
        .unwrap_or(0);
    let status = res.status().as_u16();
    s.metrics.record(status, if method == Method::HEAD { 0 } else { bytes }, is_range, took);
    if let Some((path, range)) = logged {
        tracing::info!(target: "surfcast::access", %method, path, range = range.as_deref().unwrap_or("-"), status, bytes, micros = took.as_micros() as u64);
    }
    res
}

/// A response head must be ready within the request timeout (503 otherwise, section 15.6.4).
async fn deadline(cfg: &Shared, req: Request, next: Next) -> Response<Body> {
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
    match path::open(&cfg.site, req.uri().path()) {
        Some(opened) => files::serve(opened, &cfg.site, &method, req.headers(), &cfg.cache).await,
        None => files::not_found(),
    }
}

/// CORS (fetch standard): answers preflights and marks every response readable by the allowed
/// origins, exposing the headers a range-requesting player needs.
async fn cors<F: std::future::Future<Output = Response<Body>>>(
    cfg: &Shared,
    req: Request,
    inner: impl FnOnce(Request) -> F,
) -> Response<Body> {
    let origin = req.headers().get(header::ORIGIN).and_then(|v| v.to_str().ok());
    let allowed: Option<HeaderValue> = match (&cfg.cors, origin) {
        (Cors::Any, _) => Some(HeaderValue::from_static("*")),
        (Cors::Only(list), Some(o)) if list.iter().any(|a| a == o) => HeaderValue::from_str(o).ok(),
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
        inner(req).await
    };
    let h = res.headers_mut();
    if let Some(a) = allowed {
        h.insert(header::ACCESS_CONTROL_ALLOW_ORIGIN, a);
        h.insert(header::ACCESS_CONTROL_EXPOSE_HEADERS, HeaderValue::from_static("Content-Range, Content-Length, ETag, Accept-Ranges"));
    }
    if matches!(cfg.cors, Cors::Only(_)) {
        h.append(header::VARY, HeaderValue::from_static("Origin"));
    }
    res
}

/// Serves `config` on `addr` until SIGINT or SIGTERM, finishing requests in flight. One
/// single-threaded event loop per thread (`threads`, at least 1), all accepting from the same
/// listening socket, as nginx runs a worker per core: a connection stays on the thread that
/// accepted it, so no request pays for waking another thread. Blocks until shut down.
pub fn run(addr: SocketAddr, config: Config, threads: usize) -> std::io::Result<()> {
    let listener = std::net::TcpListener::bind(addr)?;
    listener.set_nonblocking(true)?;
    let server = Server::new(config);
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    let mut workers = Vec::new();
    for i in 0..threads.max(1) {
        let (listener, server, stop) = (listener.try_clone()?, server.clone(), stop_rx.clone());
        let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
        workers.push(std::thread::Builder::new().name(format!("surfcast-http-{i}")).spawn(move || {
            runtime.block_on(async move {
                let listener = tokio::net::TcpListener::from_std(listener)?;
                server.accept_loop(listener, stop).await;
                Ok::<(), std::io::Error>(())
            })
        })?);
    }
    drop(listener);
    tokio::runtime::Builder::new_current_thread().enable_all().build()?.block_on(shutdown_signal());
    let _ = stop_tx.send(true);
    let mut result = Ok(());
    for w in workers {
        match w.join() {
            Ok(r) => result = result.and(r),
            Err(_) => result = Err(std::io::Error::other("a server thread panicked")),
        }
    }
    result
}

/// Serves on a bound listener, on the current runtime, until `shutdown` completes, then waits
/// for open connections to finish their requests.
pub async fn serve_listener(
    listener: tokio::net::TcpListener,
    config: Config,
    shutdown: impl std::future::Future<Output = ()>,
) -> std::io::Result<()> {
    let server = Server::new(config);
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    let serving = server.accept_loop(listener, stop_rx);
    let mut serving = std::pin::pin!(serving);
    tokio::select! {
        () = &mut serving => return Ok(()),
        () = shutdown => {}
    }
    let _ = stop_tx.send(true);
    serving.await;
    Ok(())
}

/// What every accepting thread shares: the state, the router and the connection slots.
#[derive(Clone)]
struct Server {
    state: AppState,
    router: Router,
    limits: ServerLimits,
    slots: Arc<tokio::sync::Semaphore>,
}

impl Server {
    fn new(config: Config) -> Self {
        let limits = config.limits.clone();
        let state: AppState = Arc::new(Shared::new(config));
        let slots = Arc::new(tokio::sync::Semaphore::new(limits.max_connections.clamp(1, tokio::sync::Semaphore::MAX_PERMITS)));
        Self { router: router(state.clone()), state, limits, slots }
    }

    /// Accepts connections (at most `max_connections` open at once across all threads; the
    /// rest wait in the listen queue) until `stop` turns true, then waits for the connections
    /// this loop accepted: idle ones close at once, busy ones after the response in flight.
    async fn accept_loop(&self, listener: tokio::net::TcpListener, mut stop: tokio::sync::watch::Receiver<bool>) {
        let tracker = tokio_util::task::TaskTracker::new();
        loop {
            if *stop.borrow() {
                break;
            }
            let permit = tokio::select! {
                p = self.slots.clone().acquire_owned() => match p { Ok(p) => p, Err(_) => break },
                _ = stop.changed() => continue,
            };
            let stream = tokio::select! {
                a = listener.accept() => match a {
                    Ok((stream, _peer)) => stream,
                    Err(_) => {
                        // Out of file descriptors and the like: wait a moment rather than spin.
                        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
                        continue;
                    }
                },
                _ = stop.changed() => continue,
            };
            let state = self.state.clone();
            state.metrics.connection(1);
            let (router, limits, stop) = (self.router.clone(), self.limits.clone(), stop.clone());
            tracker.spawn(async move {
                conn::serve(stream, router, limits, stop).await;
                state.metrics.connection(-1);
                drop(permit);
            });
        }
        drop(listener);
        tracker.close();
        tracker.wait().await;
    }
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
