//! `surfcast serve` and `surfcast site init`.

use std::path::PathBuf;

use anyhow::{Context, Result};

#[derive(clap::Args)]
pub(crate) struct ServeArgs {
    /// Site folder: characters/<name>/ and the player's files.
    #[arg(long, env = "SURFCAST_ROOT")]
    root: PathBuf,
    /// Address to listen on.
    #[arg(long, env = "SURFCAST_ADDR", default_value = "127.0.0.1:8080")]
    addr: std::net::SocketAddr,
    /// Origins allowed to read the site from their pages (CORS), comma-separated; default any.
    #[arg(long, env = "SURFCAST_CORS_ORIGINS", value_delimiter = ',')]
    cors_origin: Vec<String>,
    /// Cache lifetime of content-addressed files, in seconds (sent with `immutable`).
    #[arg(long, default_value_t = 31_536_000)]
    immutable_max_age: u64,
    /// Cache lifetime of other files (manifests, pages), in seconds; 0 makes clients revalidate.
    #[arg(long, default_value_t = 0)]
    max_age: u64,
    /// Seconds a client may take to send a request header (slow clients are dropped).
    #[arg(long, default_value_t = 10)]
    header_timeout: u64,
    /// Seconds from a request header to the response header.
    #[arg(long, default_value_t = 30)]
    request_timeout: u64,
    /// Largest request header in bytes (at least 8192).
    #[arg(long, default_value_t = 16384)]
    max_header_bytes: usize,
    /// Most connections served at once (more wait to be accepted).
    #[arg(long, env = "SURFCAST_MAX_CONNECTIONS", default_value_t = 1024)]
    max_connections: usize,
    /// Most connections from one client address (more are closed at once).
    #[arg(long, default_value_t = 256)]
    max_connections_per_address: usize,
    /// Seconds a response may make no progress before its client is dropped.
    #[arg(long, default_value_t = 30)]
    write_timeout: u64,
    /// Seconds requests in flight may take after SIGTERM or Ctrl-C before their connections
    /// are dropped.
    #[arg(long, default_value_t = 10)]
    shutdown_timeout: u64,
    /// Serve HTTPS (HTTP/2 and HTTP/1.1) with this certificate chain (PEM, leaf first); needs
    /// --tls-key.
    #[arg(long, env = "SURFCAST_TLS_CERT", requires = "tls_key")]
    tls_cert: Option<PathBuf>,
    /// The private key of --tls-cert (PEM: PKCS #8, PKCS #1 or SEC1).
    #[arg(long, env = "SURFCAST_TLS_KEY", requires = "tls_cert")]
    tls_key: Option<PathBuf>,
    /// Address of the operators' `GET /metrics` (plain HTTP, no CORS), or `off`. By default
    /// 127.0.0.1:9464, or a free port when another server has that one.
    #[arg(long, env = "SURFCAST_METRICS_ADDR", value_parser = parse_metrics_addr)]
    metrics_addr: Option<MetricsAddr>,
    /// Threads serving connections, each with its own event loop; default one per core.
    #[arg(long, env = "SURFCAST_THREADS")]
    threads: Option<usize>,
}

/// Where metrics are served unless `--metrics-addr` says otherwise.
const DEFAULT_METRICS: std::net::SocketAddr = std::net::SocketAddr::new(std::net::IpAddr::V4(std::net::Ipv4Addr::LOCALHOST), 9464);

/// `--metrics-addr`: an address, or `off`.
#[derive(Debug, Clone, Copy)]
struct MetricsAddr(Option<std::net::SocketAddr>);

fn parse_metrics_addr(s: &str) -> Result<MetricsAddr, String> {
    if s.eq_ignore_ascii_case("off") {
        return Ok(MetricsAddr(None));
    }
    s.parse().map(|a| MetricsAddr(Some(a))).map_err(|e| format!("{e} (an address such as 127.0.0.1:9464, or off)"))
}

/// `surfcast serve`.
pub(crate) fn serve(a: ServeArgs) -> Result<()> {
    if !a.root.is_dir() {
        anyhow::bail!("--root {}: not a folder", a.root.display());
    }
    let mut config = surfcast_server::Config::new(a.root.clone());
    if !a.cors_origin.is_empty() {
        config.cors = surfcast_server::Cors::Only(a.cors_origin.clone());
    }
    config.cache = surfcast_server::CachePolicy { immutable_max_age: a.immutable_max_age, other_max_age: a.max_age };
    config.limits = surfcast_server::ServerLimits {
        header_timeout: std::time::Duration::from_secs(a.header_timeout.max(1)),
        request_timeout: std::time::Duration::from_secs(a.request_timeout.max(1)),
        write_timeout: std::time::Duration::from_secs(a.write_timeout.max(1)),
        max_header_bytes: a.max_header_bytes.max(8192),
        max_connections: a.max_connections.max(1),
        max_connections_per_address: a.max_connections_per_address.max(1),
        shutdown_timeout: std::time::Duration::from_secs(a.shutdown_timeout),
        ..surfcast_server::ServerLimits::default()
    };
    let tls = match (&a.tls_cert, &a.tls_key) {
        (Some(cert), Some(key)) => Some(surfcast_server::tls::server_config(cert, key)?),
        _ => None,
    };
    let (entries, skipped) = surfcast_server::scan(&a.root).with_context(|| format!("reading {}", a.root.display()))?;
    for s in &skipped {
        eprintln!("warning: not serving {}: {}", s.path.display(), s.reason);
    }
    // The access log: RUST_LOG=surfcast::access=info (on by default), off with RUST_LOG=warn.
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
    let listen = surfcast_server::Listen {
        addr: a.addr,
        metrics_addr: a.metrics_addr.map_or(Some(DEFAULT_METRICS), |m| m.0),
        metrics_fallback: a.metrics_addr.is_none(),
        tls,
        threads: a.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())),
    };
    let bound = surfcast_server::bind(&listen)?;
    let scheme = if listen.tls.is_some() { "https" } else { "http" };
    let addr = bound.addr()?;
    eprintln!("serving {} ({} characters) on {scheme}://{addr} (Ctrl-C stops)", a.root.display(), entries.len());
    match crate::player::PLAYER.as_ref() {
        _ if a.root.join("index.html").is_file() => eprintln!("the page: {}'s own index.html", a.root.display()),
        Some(p) => eprintln!("the player: built in (build {}), for every path {} does not have", p.build, a.root.display()),
        None => eprintln!(
            "warning: no player to serve: {} has no index.html and this surfcast was built without the player \
             (cargo xtask dist builds it); only the characters are served",
            a.root.display()
        ),
    }
    if let Some(m) = bound.metrics_addr() {
        match bound.metrics_taken {
            Some(taken) => eprintln!("metrics on http://{m}/metrics ({taken} is in use, by another server?)"),
            None => eprintln!("metrics on http://{m}/metrics"),
        }
    }
    config.player = crate::player::PLAYER.as_ref();
    surfcast_server::run_bound(bound, &listen, config).context("serving")?;
    eprintln!("stopped");
    Ok(())
}

#[derive(clap::Subcommand)]
pub(crate) enum SiteCommand {
    /// Write the player (the page, its modules, both wasm builds and their gzip and brotli
    /// siblings) into DIR, with an empty DIR/characters/ to bake into.
    Init(SiteInitArgs),
}

#[derive(clap::Args)]
pub(crate) struct SiteInitArgs {
    /// The site folder (made if missing).
    dir: PathBuf,
    /// Replace player files that differ from this binary's (by default nothing is written then).
    #[arg(long)]
    force: bool,
}

/// `surfcast site init`: every file of the built-in player written into the folder, each through
/// a temporary file renamed into place. Files that differ are reported before anything is
/// written, and kept unless `--force`.
pub(crate) fn site_init(a: SiteInitArgs) -> Result<()> {
    let Some(player) = crate::player::PLAYER.as_ref() else {
        anyhow::bail!("this surfcast was built without the player: build it with cargo xtask dist, then build surfcast again");
    };
    let mut writes: Vec<(PathBuf, &'static [u8])> = Vec::new();
    for f in player.files {
        let path = a.dir.join(f.path);
        let sibling = |ext: &str| {
            let mut name = path.clone().into_os_string();
            name.push(ext);
            PathBuf::from(name)
        };
        writes.push((path.clone(), f.bytes));
        writes.extend(f.gzip.map(|b| (sibling(".gz"), b)));
        writes.extend(f.brotli.map(|b| (sibling(".br"), b)));
    }
    let mut differing = Vec::new();
    writes.retain(|(path, bytes)| match std::fs::read(path) {
        Ok(have) if have == *bytes => false,
        Ok(_) => {
            differing.push(path.display().to_string());
            true
        }
        Err(_) => true,
    });
    if !differing.is_empty() && !a.force {
        anyhow::bail!(
            "{} player files in {} differ from this surfcast's (player build {}), nothing written: {}{} (--force replaces them)",
            differing.len(),
            a.dir.display(),
            player.build,
            differing.iter().take(3).cloned().collect::<Vec<_>>().join(", "),
            if differing.len() > 3 { ", ..." } else { "" }
        );
    }
    let mut bytes = 0;
    for (path, data) in &writes {
        write_new(path, data).with_context(|| format!("writing {}", path.display()))?;
        bytes += data.len();
    }
    let characters = a.dir.join("characters");
    std::fs::create_dir_all(&characters).with_context(|| format!("making {}", characters.display()))?;
    eprintln!(
        "wrote {} files ({bytes} bytes) of player build {} into {}{}",
        writes.len(),
        player.build,
        a.dir.display(),
        if writes.is_empty() { " (all were current)" } else { "" }
    );
    eprintln!("next: surfcast bake CAPTURE --out {}/NAME, then surfcast serve --root {}", characters.display(), a.dir.display());
    Ok(())
}

/// `data` written to `path` through a temporary file beside it, renamed into place.
fn write_new(path: &std::path::Path, data: &[u8]) -> std::io::Result<()> {
    let parent = path.parent().unwrap_or(std::path::Path::new("."));
    std::fs::create_dir_all(parent)?;
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(format!(".tmp-{}", std::process::id()));
    std::fs::write(&tmp, data)?;
    std::fs::rename(&tmp, path)
}
