//! Connections: accepted under a cap (in all and per client address), through TLS where it is
//! configured, served as HTTP/1.1 or HTTP/2 by hyper-util's automatic builder (plain HTTP/1.1
//! by [`crate::h1`] first, which hands hyper what it does not take), and shut down gracefully
//! within [`ServerLimits::shutdown_timeout`].
//!
//! Limits, and what enforces each:
//! - the TLS handshake and each HTTP/1.1 request head must arrive within `header_timeout` of the
//!   server starting to wait for them (hyper's header read timeout: slowloris clients and idle
//!   keep-alive connections are dropped); a head is at most `max_header_bytes` (hyper's read
//!   buffer; for HTTP/2 the header list size);
//! - a response that makes no progress for `write_timeout` (the client stopped reading) drops its
//!   connection ([`Progress`]); HTTP/2 peers that stop answering pings are dropped too;
//! - at most `max_connections` are open (the rest wait in the listen queue) and at most
//!   `max_connections_per_address` from one address (the rest are closed on accept), so one
//!   client cannot take every slot;
//! - at most `max_concurrent_streams` requests in flight on one HTTP/2 connection.
//!
//! The event loops that share the listening socket take its connections in turn
//! ([`crate::spread`]), so that a burst of them does not all land on the loop that woke first.

use std::collections::HashMap;
use std::future::Future;
use std::io;
use std::net::{IpAddr, SocketAddr};
use std::pin::Pin;
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll};
use std::time::Duration;

use hyper_util::rt::{TokioExecutor, TokioIo, TokioTimer};
use hyper_util::server::conn::auto;
use hyper_util::server::graceful::GracefulShutdown;
use hyper_util::service::TowerToHyperService;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::TcpListener;
use tokio::sync::{Semaphore, watch};

use crate::{Config, ServerLimits, Site};

/// Where and how [`run`] serves a site.
#[derive(Debug, Clone)]
pub struct Listen {
    pub addr: SocketAddr,
    /// `GET /metrics` on an address of its own (plain HTTP), or nowhere.
    pub metrics_addr: Option<SocketAddr>,
    /// When `metrics_addr` is taken (another server on this machine has the default), a free
    /// port on the same address instead of an error.
    pub metrics_fallback: bool,
    /// TLS on `addr` (HTTP/2 and HTTP/1.1 by ALPN), or plain HTTP.
    pub tls: Option<Arc<rustls::ServerConfig>>,
    /// Event-loop threads, at least 1.
    pub threads: usize,
}

/// The sockets of a [`Listen`], bound (and so known before serving starts).
#[derive(Debug)]
pub struct Bound {
    public: std::net::TcpListener,
    metrics: Option<std::net::TcpListener>,
    /// The metrics address asked for, when it was taken and a free port was bound instead.
    pub metrics_taken: Option<SocketAddr>,
}

impl Bound {
    /// The public address (with the port the system chose for port 0).
    pub fn addr(&self) -> io::Result<SocketAddr> {
        self.public.local_addr()
    }

    /// Where `GET /metrics` is served, if anywhere.
    pub fn metrics_addr(&self) -> Option<SocketAddr> {
        self.metrics.as_ref().and_then(|l| l.local_addr().ok())
    }
}

/// Binds the sockets [`Listen`] names; errors name the address.
pub fn bind(listen: &Listen) -> io::Result<Bound> {
    let bind = |addr: SocketAddr| -> io::Result<std::net::TcpListener> {
        let l = std::net::TcpListener::bind(addr).map_err(|e| io::Error::new(e.kind(), format!("listening on {addr}: {e}")))?;
        l.set_nonblocking(true)?;
        Ok(l)
    };
    let public = bind(listen.addr)?;
    let (metrics, metrics_taken) = match listen.metrics_addr {
        None => (None, None),
        Some(addr) => match bind(addr) {
            Ok(l) => (Some(l), None),
            Err(e) if e.kind() == io::ErrorKind::AddrInUse && listen.metrics_fallback => {
                (Some(bind(SocketAddr::new(addr.ip(), 0))?), Some(addr))
            }
            Err(e) => return Err(e),
        },
    };
    Ok(Bound { public, metrics, metrics_taken })
}

/// Serves `config` as [`Listen`] says until SIGINT or SIGTERM ([`bind`], then [`run_bound`]).
pub fn run(listen: Listen, config: Config) -> io::Result<()> {
    let bound = bind(&listen)?;
    run_bound(bound, &listen, config)
}

/// Serves `config` on sockets [`bind`] bound until SIGINT or SIGTERM, finishing requests in
/// flight for at most the shutdown timeout. One single-threaded event loop per thread, all
/// accepting from the same listening socket, as nginx runs a worker per core: a connection
/// stays on the thread that accepted it. File reads run on each loop's blocking pool. Blocks
/// until shut down.
pub fn run_bound(bound: Bound, listen: &Listen, config: Config) -> io::Result<()> {
    let Bound { public: listener, metrics: metrics_listener, .. } = bound;
    let site = Site::new(config);
    let limits = site.config().limits.clone();
    let public = Acceptor::new(site.router(), &limits, listen.tls.clone(), Some(site.clone()));
    let (stop_tx, stop_rx) = watch::channel(false);
    let mut workers = Vec::new();
    let loops = listen.threads.max(1);
    // Only loops that share the socket take turns.
    let spread = (loops > 1).then(|| crate::spread::Spread::new(loops));
    for i in 0..loops {
        let (listener, mut acceptor, stop) = (listener.try_clone()?, public.clone(), stop_rx.clone());
        acceptor.spread = spread.clone().map(|s| (s, i));
        let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
        let grace = limits.shutdown_timeout;
        workers.push(std::thread::Builder::new().name(format!("surfcast-http-{i}")).spawn(move || {
            let served = runtime.block_on(async move {
                let listener = TcpListener::from_std(listener)?;
                acceptor.accept_loop(listener, stop).await;
                Ok::<(), io::Error>(())
            });
            // A read stuck in the kernel must not keep the process alive past the grace time.
            runtime.shutdown_timeout(grace);
            served
        })?);
    }
    drop(listener);
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    runtime.block_on(async {
        if let Some(l) = metrics_listener {
            let metrics = Acceptor::new(crate::mended(site.metrics_router()), &limits, None, None);
            let l = TcpListener::from_std(l)?;
            tokio::spawn(async move { metrics.accept_loop(l, stop_rx).await });
        }
        shutdown_signal().await;
        Ok::<(), io::Error>(())
    })?;
    let _ = stop_tx.send(true);
    let mut result = Ok(());
    for w in workers {
        match w.join() {
            Ok(r) => result = result.and(r),
            Err(_) => result = Err(io::Error::other("a server thread panicked")),
        }
    }
    runtime.shutdown_timeout(Duration::from_millis(100));
    result
}

/// Serves `site` on a bound listener, on the current runtime, until `shutdown` completes, then
/// lets open connections finish their requests for at most the shutdown timeout.
pub async fn serve(
    listener: TcpListener,
    site: &Site,
    tls: Option<Arc<rustls::ServerConfig>>,
    shutdown: impl Future<Output = ()>,
) -> io::Result<()> {
    let acceptor = Acceptor::new(site.router(), &site.config().limits, tls, Some(site.clone()));
    let (stop_tx, stop_rx) = watch::channel(false);
    let serving = acceptor.accept_loop(listener, stop_rx);
    let mut serving = std::pin::pin!(serving);
    tokio::select! {
        () = &mut serving => return Ok(()),
        () = shutdown => {}
    }
    let _ = stop_tx.send(true);
    serving.await;
    Ok(())
}

/// [`serve`] of a new site over plain HTTP.
pub async fn serve_listener(listener: TcpListener, config: Config, shutdown: impl Future<Output = ()>) -> io::Result<()> {
    serve(listener, &Site::new(config), None, shutdown).await
}

/// Connections open per client address, shared by every accepting thread.
#[derive(Debug)]
struct Shares {
    open: Mutex<HashMap<IpAddr, usize>>,
    max: usize,
}

/// One connection's place in its address's share, given back when dropped.
#[derive(Debug)]
struct Share {
    shares: Arc<Shares>,
    ip: IpAddr,
}

impl Shares {
    fn take(self: &Arc<Self>, ip: IpAddr) -> Option<Share> {
        let mut open = self.open.lock().ok()?;
        let n = open.entry(ip).or_default();
        if *n >= self.max {
            return None;
        }
        *n += 1;
        Some(Share { shares: self.clone(), ip })
    }
}

impl Drop for Share {
    fn drop(&mut self) {
        if let Ok(mut open) = self.shares.open.lock()
            && let Some(n) = open.get_mut(&self.ip)
        {
            *n -= 1;
            if *n == 0 {
                open.remove(&self.ip);
            }
        }
    }
}

/// What every accepting thread of one listener shares.
#[derive(Clone)]
struct Acceptor {
    router: crate::Service,
    limits: ServerLimits,
    tls: Option<tokio_rustls::TlsAcceptor>,
    builder: Arc<auto::Builder<TokioExecutor>>,
    slots: Arc<Semaphore>,
    shares: Arc<Shares>,
    /// The site whose open connections are counted (the public listener).
    counted: Option<Site>,
    /// The loops sharing the listening socket, and which of them this one is.
    spread: Option<(Arc<crate::spread::Spread>, usize)>,
}

impl Acceptor {
    fn new(router: crate::Service, limits: &ServerLimits, tls: Option<Arc<rustls::ServerConfig>>, counted: Option<Site>) -> Self {
        let mut builder = auto::Builder::new(TokioExecutor::new());
        builder
            .http1()
            .timer(TokioTimer::new())
            .header_read_timeout(limits.header_timeout)
            .max_buf_size(limits.max_header_bytes.max(8192))
            .keep_alive(true);
        builder
            .http2()
            .timer(TokioTimer::new())
            .max_concurrent_streams(limits.max_concurrent_streams.max(1))
            .max_header_list_size(limits.max_header_bytes.max(8192) as u32)
            .keep_alive_interval(Duration::from_secs(20))
            .keep_alive_timeout(Duration::from_secs(20));
        Self {
            router,
            limits: limits.clone(),
            tls: tls.map(tokio_rustls::TlsAcceptor::from),
            builder: Arc::new(builder),
            slots: Arc::new(Semaphore::new(limits.max_connections.clamp(1, Semaphore::MAX_PERMITS))),
            shares: Arc::new(Shares { open: Mutex::new(HashMap::new()), max: limits.max_connections_per_address.max(1) }),
            counted,
            spread: None,
        }
    }

    /// Accepts connections until `stop` turns true, then stops accepting, asks each connection
    /// to finish (idle ones close at once, busy ones after their responses) and drops those
    /// still open after the shutdown timeout.
    async fn accept_loop(&self, listener: TcpListener, mut stop: watch::Receiver<bool>) {
        let graceful = GracefulShutdown::new();
        let mut tasks = tokio::task::JoinSet::new();
        loop {
            while tasks.try_join_next().is_some() {}
            if *stop.borrow() {
                break;
            }
            // Its turn first, then a slot: a loop waiting for its turn holds no slot.
            if let Some((spread, ring)) = &self.spread {
                tokio::select! {
                    () = spread.turn(*ring) => {}
                    _ = stop.changed() => continue,
                }
            }
            let permit = tokio::select! {
                p = self.slots.clone().acquire_owned() => match p { Ok(p) => p, Err(_) => break },
                _ = stop.changed() => continue,
            };
            let (stream, peer) = tokio::select! {
                a = listener.accept() => match a {
                    Ok(a) => a,
                    Err(_) => {
                        // Out of file descriptors and the like: wait a moment rather than spin.
                        tokio::time::sleep(Duration::from_millis(50)).await;
                        continue;
                    }
                },
                _ = stop.changed() => continue,
            };
            let ring = self.spread.as_ref().map(|(spread, ring)| spread.hold(*ring));
            let Some(share) = self.shares.take(peer.ip()) else {
                tracing::debug!(target: "surfcast::listen", %peer, "over the per-address share: closed");
                continue;
            };
            let _ = stream.set_nodelay(true);
            let (this, watcher, stop_conn) = (self.clone(), graceful.watcher(), stop.clone());
            let counted = Counted::new(this.counted.clone());
            tasks.spawn(async move {
                // Given back when the task ends or is dropped at shutdown.
                let _held = (permit, share, counted, ring);
                // The service for hyper's connections, its bodies as the service's: made where
                // hyper serves one.
                let hyper_service = || {
                    TowerToHyperService::new(tower::ServiceExt::map_request(
                        this.router.clone(),
                        |req: hyper::Request<hyper::body::Incoming>| req.map(axum::body::Body::new),
                    ))
                };
                let served = match &this.tls {
                    // Plain HTTP/1.1 is served here, and whatever it does not take by hyper.
                    None => match crate::h1::serve(stream, this.router.clone(), &this.limits, stop_conn).await {
                        Ok(crate::h1::Ended::Closed) => Ok(()),
                        Ok(crate::h1::Ended::Hyper(io)) => {
                            watcher
                                .watch(
                                    this.builder
                                        .serve_connection(TokioIo::new(Progress::new(io, this.limits.write_timeout)), hyper_service()),
                                )
                                .await
                        }
                        Err(e) => Err(e.into()),
                    },
                    Some(tls) => match tokio::time::timeout(this.limits.header_timeout, tls.accept(stream)).await {
                        Ok(Ok(stream)) => {
                            let io = TokioIo::new(Progress::new(stream, this.limits.write_timeout));
                            watcher.watch(this.builder.serve_connection(io, hyper_service())).await
                        }
                        Ok(Err(e)) => Err(e.into()),
                        Err(_) => Err("TLS handshake timed out".into()),
                    },
                };
                if let Err(e) = served {
                    tracing::debug!(target: "surfcast::listen", %peer, error = %e, "connection ended");
                }
            });
        }
        drop(listener);
        // hyper's connections finish as `graceful` tells them; plain HTTP/1.1 ones watch `stop`.
        let finished = async {
            graceful.shutdown().await;
            while tasks.join_next().await.is_some() {}
        };
        if tokio::time::timeout(self.limits.shutdown_timeout, finished).await.is_err() {
            tracing::warn!(target: "surfcast::listen", open = tasks.len(), "shutdown timeout: dropping the connections still open");
        }
        // Dropping the tasks closes their connections and gives back what they held.
        tasks.abort_all();
        while tasks.join_next().await.is_some() {}
    }
}

/// An open connection in the site's gauge, for as long as this lives.
struct Counted(Option<Site>);

impl Counted {
    fn new(site: Option<Site>) -> Self {
        if let Some(s) = &site {
            s.metrics().connection(1);
        }
        Self(site)
    }
}

impl Drop for Counted {
    fn drop(&mut self) {
        if let Some(s) = &self.0 {
            s.metrics().connection(-1);
        }
    }
}

/// A connection whose writes must make progress: a write (or flush) that stays blocked for
/// `limit`, because the client stopped reading, fails with `TimedOut` and hyper drops the
/// connection. Reads pass through (hyper times the wait for a request head).
#[derive(Debug)]
pub struct Progress<T> {
    inner: T,
    limit: Duration,
    /// The stall timer, made at the first stall and reset at each later one.
    timer: Option<Pin<Box<tokio::time::Sleep>>>,
    /// Whether a write is blocked now (the timer runs).
    stalled: bool,
}

impl<T> Progress<T> {
    pub fn new(inner: T, limit: Duration) -> Self {
        Self { inner, limit, timer: None, stalled: false }
    }

    /// Passes `poll` through, the stall timer running while it is pending.
    fn timed<R>(&mut self, cx: &mut Context<'_>, poll: Poll<io::Result<R>>) -> Poll<io::Result<R>> {
        match poll {
            Poll::Pending => {
                let deadline = tokio::time::Instant::now() + self.limit;
                let timer = self.timer.get_or_insert_with(|| Box::pin(tokio::time::sleep_until(deadline)));
                if !self.stalled {
                    self.stalled = true;
                    timer.as_mut().reset(deadline);
                }
                if timer.as_mut().poll(cx).is_ready() {
                    self.stalled = false;
                    return Poll::Ready(Err(io::ErrorKind::TimedOut.into()));
                }
                Poll::Pending
            }
            ready => {
                self.stalled = false;
                ready
            }
        }
    }
}

impl<T: AsyncRead + Unpin> AsyncRead for Progress<T> {
    fn poll_read(self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &mut ReadBuf<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.get_mut().inner).poll_read(cx, buf)
    }
}

impl<T: AsyncWrite + Unpin> AsyncWrite for Progress<T> {
    fn poll_write(self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &[u8]) -> Poll<io::Result<usize>> {
        let this = self.get_mut();
        let poll = Pin::new(&mut this.inner).poll_write(cx, buf);
        this.timed(cx, poll)
    }

    fn poll_write_vectored(self: Pin<&mut Self>, cx: &mut Context<'_>, bufs: &[io::IoSlice<'_>]) -> Poll<io::Result<usize>> {
        let this = self.get_mut();
        let poll = Pin::new(&mut this.inner).poll_write_vectored(cx, bufs);
        this.timed(cx, poll)
    }

    fn is_write_vectored(&self) -> bool {
        self.inner.is_write_vectored()
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        let this = self.get_mut();
        let poll = Pin::new(&mut this.inner).poll_flush(cx);
        this.timed(cx, poll)
    }

    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        let this = self.get_mut();
        let poll = Pin::new(&mut this.inner).poll_shutdown(cx);
        this.timed(cx, poll)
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
