//! surfcast server: hosts baked characters and the player over HTTP/1.1 and HTTP/2, in the
//! clear or over TLS. [`Site`] is the service as axum `Router`s (tested without a socket);
//! [`serve`] and [`run`] put it on sockets and shut down gracefully.
//!
//! - [`catalog`]: the characters under `SITE/characters/`, as `GET /api/characters` lists them,
//!   cached until the folder changes.
//! - [`path`]: request path to file, never outside the root, never anything but a regular file.
//! - [`range`]: the Range header (RFC 9110 section 14).
//! - [`embedded`]: the player carried in the binary, served where the site has no such file.
//! - [`files`]: validators, ranges, HEAD, content types and cache lifetimes for one file; bodies
//!   read from the file on the blocking pool as they are sent.
//! - [`metrics`]: the access log and `GET /metrics` (on its own listener).
//! - [`listen`]: connections: the caps, TLS, hyper's HTTP/1.1 and HTTP/2, progress timeouts and
//!   graceful shutdown.
//! - `spread`: the event loops sharing a listening socket take its connections in turn.
//! - [`tls`]: the certificate and key, and the protocols offered by ALPN.
//!
//! hyper parses and frames both protocols (Content-Length digits only, one framing per
//! message); tower-http answers CORS and the request deadline. Files are served by our own
//! [`files`], not tower-http's `ServeDir`: it answers several ranges with the whole file and
//! does not take `If-Range`, and the player asks for both.

pub mod catalog;
pub mod embedded;
pub mod files;
mod h1;
pub mod listen;
pub mod metrics;
pub mod path;
pub mod range;
mod spread;
pub mod tls;

pub use listen::{Bound, Listen, bind, run, run_bound, serve, serve_listener};

use std::path::PathBuf;
use std::sync::Arc;

use axum::Router;
use axum::body::Body;
use axum::extract::{Request, State};
use axum::http::{HeaderValue, Method, Response, StatusCode, Version, header};
use axum::routing::get;
use http_body_util::BodyExt as _;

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
    /// The player carried in the binary, served for any path the root does not have.
    pub player: Option<&'static embedded::Player>,
}

/// Connection limits: a slow or greedy client is dropped, the others are served meanwhile.
#[derive(Debug, Clone)]
pub struct ServerLimits {
    /// Longest wait for a request's head (HTTP/1.1), and for a TLS handshake: from the moment
    /// the server starts waiting for it, so an idle keep-alive connection closes after it too.
    pub header_timeout: std::time::Duration,
    /// Longest time from a request's head to its response's head (503 after it).
    pub request_timeout: std::time::Duration,
    /// Longest time a response may make no progress: a client that stops reading is dropped.
    pub write_timeout: std::time::Duration,
    /// Largest request head, in bytes (at least 8192): HTTP/1.1's read buffer and HTTP/2's
    /// header list.
    pub max_header_bytes: usize,
    /// Most connections served at once; more wait in the listen queue.
    pub max_connections: usize,
    /// Most connections from one client address; more are closed at once.
    pub max_connections_per_address: usize,
    /// Most requests in flight on one HTTP/2 connection.
    pub max_concurrent_streams: u32,
    /// After a shutdown begins, how long requests in flight may take before their connections
    /// are dropped.
    pub shutdown_timeout: std::time::Duration,
}

impl Default for ServerLimits {
    fn default() -> Self {
        Self {
            header_timeout: std::time::Duration::from_secs(10),
            request_timeout: std::time::Duration::from_secs(30),
            write_timeout: std::time::Duration::from_secs(30),
            max_header_bytes: 16 << 10,
            max_connections: 1024,
            max_connections_per_address: 256,
            max_concurrent_streams: 128,
            shutdown_timeout: std::time::Duration::from_secs(10),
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
            player: None,
        }
    }
}

/// Largest request body read (and thrown away): requests here are GET, HEAD and OPTIONS, and a
/// GET with a small body is odd, not an attack.
const MAX_REQUEST_BODY: usize = 64 << 10;

/// Shared by every request: the configuration, the counters and the catalog.
#[derive(Debug)]
struct Shared {
    config: Config,
    metrics: metrics::Metrics,
    /// The root, opened once.
    site: Arc<path::Root>,
    catalog: Arc<catalog::Cache>,
}

impl Shared {
    fn new(config: Config) -> Self {
        let root = Arc::new(path::Root::new(&config.root));
        let catalog = Arc::new(catalog::Cache::new(&config.root));
        Self { config, metrics: metrics::Metrics::default(), site: root, catalog }
    }
}

impl std::ops::Deref for Shared {
    type Target = Config;
    fn deref(&self) -> &Config {
        &self.config
    }
}

type AppState = Arc<Shared>;

/// One site: its configuration, counters and catalog, and the two services over them.
#[derive(Debug, Clone)]
pub struct Site {
    state: AppState,
}

impl Site {
    pub fn new(config: Config) -> Self {
        Self { state: Arc::new(Shared::new(config)) }
    }

    pub fn config(&self) -> &Config {
        &self.state.config
    }

    /// The public service: the catalog, then every file under the root.
    ///
    /// The layers wrap the router as a whole rather than each of its routes (as `Router::layer`
    /// does), so a request passes through each of them once, none of them boxed: the service is
    /// boxed once, outside.
    pub fn router(&self) -> Service {
        let cors = cors_layer(&self.state.cors);
        let deadline =
            tower_http::timeout::TimeoutLayer::with_status_code(StatusCode::SERVICE_UNAVAILABLE, self.state.limits.request_timeout);
        let router = Router::new().route("/api/characters", get(characters)).fallback(file).with_state(self.state.clone());
        let inner = tower::ServiceBuilder::new().layer(cors).layer(deadline).service(router);
        mended(Around { state: self.state.clone(), inner })
    }

    /// The operators' service, for a listener of its own: `GET /metrics`, no CORS.
    pub fn metrics_router(&self) -> Router {
        Router::new().route("/metrics", get(metrics_text)).with_state(self.state.clone())
    }

    /// Connections open now on the public service.
    pub fn open_connections(&self) -> i64 {
        self.state.metrics.open_connections()
    }

    pub(crate) fn metrics(&self) -> &metrics::Metrics {
        &self.state.metrics
    }
}

/// The public service of a site (see [`Site::router`]).
pub fn app(config: Config) -> Service {
    Site::new(config).router()
}

/// A service of the server: a router and its layers, with its answers' framing mended on the
/// way out.
pub type Service = tower::util::BoxCloneSyncService<Request, Response<Body>, std::convert::Infallible>;

pub(crate) fn mended<S>(service: S) -> Service
where
    S: tower::Service<Request, Response = Response<Body>, Error = std::convert::Infallible> + Clone + Send + Sync + 'static,
    S::Future: Send + 'static,
{
    Service::new(tower::util::MapResponse::new(service, bodiless_without_length as fn(Response<Body>) -> Response<Body>))
}

/// A 304, 204 or 1xx response carries no Content-Length (RFC 9110 sections 8.6 and 15.4.5: on a
/// 304 it would be taken for the representation's length). The router adds `content-length: 0`
/// to every empty body after the layers have run, and over HTTP/2 nothing removes it.
fn bodiless_without_length(mut res: Response<Body>) -> Response<Body> {
    let s = res.status();
    if s == StatusCode::NOT_MODIFIED || s == StatusCode::NO_CONTENT || s.is_informational() {
        res.headers_mut().remove(header::CONTENT_LENGTH);
    }
    res
}

async fn metrics_text(State(s): State<AppState>) -> Response<Body> {
    let mut r = Response::new(Body::from(s.metrics.render()));
    r.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static("text/plain; version=0.0.4; charset=utf-8"));
    r.headers_mut().insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    r
}

/// The outermost layer, around CORS, the request deadline and the router: admission (see
/// [`admit`]), the counters and the access log line.
#[derive(Clone)]
struct Around<S> {
    state: AppState,
    inner: S,
}

type Answer = std::pin::Pin<Box<dyn std::future::Future<Output = Result<Response<Body>, std::convert::Infallible>> + Send>>;

impl<S> tower::Service<Request> for Around<S>
where
    S: tower::Service<Request, Response = Response<Body>, Error = std::convert::Infallible> + Clone + Send + 'static,
    S::Future: Send + 'static,
{
    type Response = Response<Body>;
    type Error = std::convert::Infallible;
    type Future = Answer;

    fn poll_ready(&mut self, cx: &mut std::task::Context<'_>) -> std::task::Poll<Result<(), Self::Error>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, req: Request) -> Answer {
        let (state, started) = (self.state.clone(), std::time::Instant::now());
        if let Some(status) = refused(&req) {
            return Box::pin(std::future::ready(Ok(refuse(&state, status, started))));
        }
        if http_body::Body::size_hint(req.body()).exact() == Some(0) {
            // No body to read first: the inner service is called now, as readied.
            let taken = Taken::of(&req);
            let answer = self.inner.call(req);
            return Box::pin(async move { Ok(taken.record(&state, answer.await.unwrap_or_else(|never| match never {}), started)) });
        }
        // The body is read (and dropped) before the inner service sees the request: it goes
        // with the readied service, and a clone stays for the next request (tower's rule).
        let ready = self.inner.clone();
        let mut inner = std::mem::replace(&mut self.inner, ready);
        Box::pin(async move {
            let req = match admit(req).await {
                Ok(req) => req,
                Err(status) => return Ok(refuse(&state, status, started)),
            };
            let taken = Taken::of(&req);
            let res = inner.call(req).await.unwrap_or_else(|never| match never {});
            Ok(taken.record(&state, res, started))
        })
    }
}

/// What the counters and the access log keep of a request.
struct Taken {
    method: Method,
    is_range: bool,
    /// The log line's path and range, copied only when the access log is on.
    logged: Option<(String, Option<String>)>,
}

impl Taken {
    fn of(req: &Request) -> Self {
        let logged = tracing::enabled!(target: "surfcast::access", tracing::Level::INFO)
            .then(|| (req.uri().path().to_owned(), req.headers().get(header::RANGE).and_then(|v| v.to_str().ok()).map(str::to_owned)));
        Self { method: req.method().clone(), is_range: req.headers().contains_key(header::RANGE), logged }
    }

    /// Counts the answer `res` (and logs it), and hands it on.
    fn record(self, s: &Shared, res: Response<Body>, started: std::time::Instant) -> Response<Body> {
        let took = started.elapsed();
        let bytes = res
            .headers()
            .get(header::CONTENT_LENGTH)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.parse::<u64>().ok())
            .or_else(|| http_body::Body::size_hint(res.body()).exact())
            .unwrap_or(0);
        let (method, status) = (self.method, res.status().as_u16());
        s.metrics.record(status, if method == Method::HEAD { 0 } else { bytes }, self.is_range, took);
        if let Some((path, range)) = self.logged {
            tracing::info!(target: "surfcast::access", %method, path, range = range.as_deref().unwrap_or("-"), status, bytes, micros = took.as_micros() as u64);
        }
        res
    }
}

/// A refusal, counted.
fn refuse(s: &Shared, status: StatusCode, started: std::time::Instant) -> Response<Body> {
    s.metrics.record(status.as_u16(), 0, false, started.elapsed());
    files::plain(status, status.canonical_reason().unwrap_or("refused"))
}

/// The status that refuses `req` before its body is read: RFC 9112 section 3.2 wants exactly
/// one Host in an HTTP/1.1 request (HTTP/2 names the authority in its own way, and HTTP/1.0 may
/// leave it out, but none may send two), and a body announced longer than
/// [`MAX_REQUEST_BODY`] is not read.
fn refused(req: &Request) -> Option<StatusCode> {
    let hosts = req.headers().get_all(header::HOST).iter().count();
    if hosts > 1 || (hosts == 0 && req.version() == Version::HTTP_11) {
        return Some(StatusCode::BAD_REQUEST);
    }
    (http_body::Body::size_hint(req.body()).lower() > MAX_REQUEST_BODY as u64).then_some(StatusCode::PAYLOAD_TOO_LARGE)
}

/// A request whose body has been read (and dropped) up to [`MAX_REQUEST_BODY`], so the
/// connection can carry on with the next request, or the status that refuses it. Framing is
/// hyper's (RFC 9112 section 6: a message with both Transfer-Encoding and Content-Length is read
/// by the former and its connection closed after the response).
async fn admit(req: Request) -> Result<Request, StatusCode> {
    let (parts, body) = req.into_parts();
    match http_body_util::Limited::new(body, MAX_REQUEST_BODY).collect().await {
        Ok(_) => Ok(Request::from_parts(parts, Body::empty())),
        Err(_) => Err(StatusCode::PAYLOAD_TOO_LARGE),
    }
}

/// The catalog, from the cache: 304 for a tag the client has, gzip for a client that takes it,
/// each representation with its own strong tag.
async fn characters(State(cfg): State<AppState>, req: Request) -> Response<Body> {
    let served = match cfg.catalog.get().await {
        Ok(served) => served,
        Err(e) => {
            // The reason (with the site's path) goes to the operator's log, not to the client.
            tracing::error!(target: "surfcast::catalog", error = %e, "catalog unavailable");
            return files::plain(StatusCode::INTERNAL_SERVER_ERROR, "catalog unavailable");
        }
    };
    let gzip = served.gzip.as_ref().filter(|_| files::accepts(req.headers(), "gzip"));
    let tag = if gzip.is_some() { &served.gzip_tag } else { &served.tag };
    let mut r = if req.headers().get(header::IF_NONE_MATCH).and_then(|v| v.to_str().ok()).is_some_and(|v| files::weak_match(v, tag)) {
        let mut r = Response::new(Body::empty());
        *r.status_mut() = StatusCode::NOT_MODIFIED;
        r
    } else {
        let mut r = Response::new(Body::from(gzip.unwrap_or(&served.json).clone()));
        r.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static("application/json"));
        if gzip.is_some() {
            r.headers_mut().insert(header::CONTENT_ENCODING, HeaderValue::from_static("gzip"));
        }
        r
    };
    r.headers_mut().insert(header::VARY, HeaderValue::from_static("Accept-Encoding"));
    r.headers_mut().insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    if let Ok(v) = HeaderValue::from_str(tag) {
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
    match files::open(&cfg.site, req.uri().path(), req.headers()).await {
        Some((path, opened, coding)) => {
            let sends = req.extensions().get::<files::SendsFiles>().is_some();
            files::serve(&path, files::Entity::file(opened), coding, &method, req.headers(), &cfg.cache, sends)
        }
        None => match cfg.player.and_then(|p| p.find(req.uri().path())) {
            Some(embedded) => embedded::serve(embedded, &method, req.headers(), &cfg.cache),
            None => files::not_found(),
        },
    }
}

/// CORS (fetch standard): preflights answered, and every response readable by the allowed
/// origins, with the headers a range-requesting player needs exposed.
fn cors_layer(cors: &Cors) -> tower_http::cors::CorsLayer {
    use tower_http::cors::{AllowOrigin, CorsLayer};
    // Responses differ by Origin only when origins are listed: with `*`, a CDN keeps one copy.
    let (origins, vary) = match cors {
        Cors::Any => (AllowOrigin::any(), vec![]),
        Cors::Only(list) => (AllowOrigin::list(list.iter().filter_map(|o| HeaderValue::from_str(o).ok())), vec![header::ORIGIN]),
    };
    CorsLayer::new()
        .allow_origin(origins)
        .vary(vary)
        .allow_methods([Method::GET, Method::HEAD, Method::OPTIONS])
        .allow_headers([header::RANGE, header::IF_NONE_MATCH, header::IF_MODIFIED_SINCE, header::IF_RANGE])
        .expose_headers([header::CONTENT_RANGE, header::CONTENT_LENGTH, header::ETAG, header::ACCEPT_RANGES])
        .max_age(std::time::Duration::from_secs(86_400))
}
