//! The server on a real loopback socket over HTTP/1.1: range requests reassemble a file byte
//! for byte, request framing follows RFC 9112 strictly, and no client (slow, greedy, or asking
//! for a FIFO) holds up the others or the shutdown.

use std::time::Duration;

use surfcast_server::{Config, ServerLimits, Site, serve};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};

struct Running {
    addr: std::net::SocketAddr,
    site: Site,
    stop: tokio::sync::oneshot::Sender<()>,
    task: tokio::task::JoinHandle<std::io::Result<()>>,
}

async fn start_site(root: &std::path::Path, limits: ServerLimits) -> Running {
    let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind loopback");
    let addr = listener.local_addr().expect("addr");
    let (stop, rx) = tokio::sync::oneshot::channel::<()>();
    let site = Site::new(Config { limits, ..Config::new(root.to_path_buf()) });
    let served = site.clone();
    let task = tokio::spawn(async move {
        serve(listener, &served, None, async move {
            let _ = rx.await;
        })
        .await
    });
    Running { addr, site, stop, task }
}

async fn start(
    root: &std::path::Path,
    limits: ServerLimits,
) -> (std::net::SocketAddr, tokio::sync::oneshot::Sender<()>, tokio::task::JoinHandle<std::io::Result<()>>) {
    let r = start_site(root, limits).await;
    (r.addr, r.stop, r.task)
}

/// Waits (up to 6 s) until `site` counts `n` open connections; the count last seen.
async fn open_connections_settle(site: &Site, n: i64) -> i64 {
    let mut open = site.open_connections();
    for _ in 0..60 {
        if open == n {
            break;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
        open = site.open_connections();
    }
    open
}

/// Everything the server sends on one connection for `raw`, until it closes (5 s at most).
async fn exchange(addr: std::net::SocketAddr, raw: &str) -> String {
    let mut s = TcpStream::connect(addr).await.expect("connect");
    s.write_all(raw.as_bytes()).await.expect("write");
    let mut buf = Vec::new();
    let read = tokio::time::timeout(Duration::from_secs(5), s.read_to_end(&mut buf)).await;
    let text = String::from_utf8_lossy(&buf).into_owned();
    assert!(read.is_ok(), "the server did not close after {raw:?}; it sent {text:?}");
    text
}

/// One HTTP/1.1 request with `Connection: close`: (status line, body).
async fn request(addr: std::net::SocketAddr, path: &str, extra: &str) -> (String, Vec<u8>) {
    let mut s = TcpStream::connect(addr).await.expect("connect");
    s.write_all(format!("GET {path} HTTP/1.1\r\nHost: test\r\n{extra}Connection: close\r\n\r\n").as_bytes()).await.expect("write");
    let mut buf = Vec::new();
    tokio::time::timeout(Duration::from_secs(10), s.read_to_end(&mut buf)).await.expect("in time").expect("read");
    let split = buf.windows(4).position(|w| w == b"\r\n\r\n").expect("header end");
    let head = String::from_utf8_lossy(&buf[..split]).into_owned();
    (head.lines().next().unwrap_or_default().to_string(), buf[split + 4..].to_vec())
}

#[tokio::test]
async fn range_requests_over_a_socket_reassemble_the_file() {
    let tmp = tempfile::tempdir().expect("tmp");
    let data: Vec<u8> = (0..50_000u32).map(|i| (i * 7 % 256) as u8).collect();
    std::fs::write(tmp.path().join("pack.0123456789abcdef.pack"), &data).expect("write");
    let (addr, stop, task) = start(tmp.path(), ServerLimits::default()).await;
    let mut whole = Vec::new();
    for start in (0..data.len()).step_by(4096) {
        let end = (start + 4096).min(data.len()) - 1;
        let (status, body) = request(addr, "/pack.0123456789abcdef.pack", &format!("Range: bytes={start}-{end}\r\n")).await;
        assert!(status.contains("206"), "{status}");
        whole.extend(body);
    }
    assert_eq!(whole, data);
    stop.send(()).expect("stop");
    task.await.expect("join").expect("served");
}

#[tokio::test]
async fn slowloris_client_is_dropped_while_others_are_served() {
    let tmp = tempfile::tempdir().expect("tmp");
    std::fs::write(tmp.path().join("index.html"), b"<!doctype html>").expect("write");
    let limits = ServerLimits { header_timeout: Duration::from_millis(400), ..ServerLimits::default() };
    let (addr, stop, task) = start(tmp.path(), limits).await;
    let mut slow = TcpStream::connect(addr).await.expect("connect");
    slow.write_all(b"GET / HTTP/1.1\r\nHost: te").await.expect("write");
    // Another client is served while the slow one dawdles.
    let (status, body) = request(addr, "/", "").await;
    assert!(status.contains("200"), "{status}");
    assert_eq!(body, b"<!doctype html>");
    // The slow one is cut off after the header timeout: end of stream (or a 408 first).
    let mut buf = Vec::new();
    let started = std::time::Instant::now();
    let read = tokio::time::timeout(Duration::from_secs(5), slow.read_to_end(&mut buf)).await;
    assert!(read.is_ok(), "the slow connection was still open after 5 s");
    assert!(started.elapsed() < Duration::from_secs(3));
    assert!(buf.is_empty() || String::from_utf8_lossy(&buf).starts_with("HTTP/1.1 408"), "{:?}", String::from_utf8_lossy(&buf));
    stop.send(()).expect("stop");
    task.await.expect("join").expect("served");
}

#[tokio::test]
async fn an_oversized_header_is_refused() {
    let tmp = tempfile::tempdir().expect("tmp");
    std::fs::write(tmp.path().join("index.html"), b"x").expect("write");
    let (addr, stop, task) = start(tmp.path(), ServerLimits { max_header_bytes: 8192, ..ServerLimits::default() }).await;
    let big = format!("X-Padding: {}\r\n", "a".repeat(40_000));
    let mut s = TcpStream::connect(addr).await.expect("connect");
    let _ = s.write_all(format!("GET / HTTP/1.1\r\nHost: t\r\n{big}Connection: close\r\n\r\n").as_bytes()).await;
    let mut buf = Vec::new();
    let _ = tokio::time::timeout(Duration::from_secs(5), s.read_to_end(&mut buf)).await.expect("answered in time");
    let text = String::from_utf8_lossy(&buf);
    assert!(buf.is_empty() || text.starts_with("HTTP/1.1 431"), "{text}");
    stop.send(()).expect("stop");
    task.await.expect("join").expect("served");
}

/// Bounded load over loopback: 200 concurrent clients make 20,000 range requests (100 each,
/// a connection per request) while a slowloris client holds a half-sent header. Every request
/// must succeed with the right bytes, and no connection may be left open afterwards.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bounded_load_with_a_slowloris_alongside() {
    let tmp = tempfile::tempdir().expect("tmp");
    let data: Vec<u8> = (0..1_048_576u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 24) as u8).collect();
    std::fs::write(tmp.path().join("big.0123456789abcdef.pack"), &data).expect("write");
    let limits = ServerLimits { header_timeout: Duration::from_secs(1), ..ServerLimits::default() };
    let Running { addr, site, stop, task } = start_site(tmp.path(), limits).await;
    let mut slow = TcpStream::connect(addr).await.expect("connect");
    slow.write_all(b"GET /big.0123456789abcdef.pack HTTP/1.1\r\nHost: x\r\nRange: by").await.expect("write");
    let data = std::sync::Arc::new(data);
    let started = std::time::Instant::now();
    let clients: Vec<_> = (0..200u64)
        .map(|c| {
            let data = data.clone();
            tokio::spawn(async move {
                let mut latencies = Vec::with_capacity(100);
                let mut rng = surfcast_rng::Rng::new(c);
                for _ in 0..100 {
                    let start = rng.below(data.len() as u64 - 16_384) as usize;
                    let t = std::time::Instant::now();
                    let (status, body) =
                        request(addr, "/big.0123456789abcdef.pack", &format!("Range: bytes={start}-{}\r\n", start + 16_383)).await;
                    latencies.push(t.elapsed());
                    assert!(status.contains("206"), "{status}");
                    assert_eq!(body, data[start..start + 16_384]);
                }
                latencies
            })
        })
        .collect();
    let mut all = Vec::with_capacity(20_000);
    for c in clients {
        all.extend(tokio::time::timeout(Duration::from_secs(120), c).await.expect("load finished in time").expect("client ok"));
    }
    let wall = started.elapsed();
    all.sort();
    let p = |q: f64| all[((all.len() as f64 * q) as usize).min(all.len() - 1)];
    println!(
        "20000 range requests of 16 KiB, 200 clients: {:.0} requests/s, p50 {:?}, p99 {:?}",
        all.len() as f64 / wall.as_secs_f64(),
        p(0.5),
        p(0.99)
    );
    // The slowloris connection was dropped.
    let mut buf = Vec::new();
    assert!(tokio::time::timeout(Duration::from_secs(5), slow.read_to_end(&mut buf)).await.is_ok(), "slowloris still connected");
    // Nothing is left open (a closing connection may take a moment to be counted out).
    assert_eq!(open_connections_settle(&site, 0).await, 0, "connections left open");
    stop.send(()).expect("stop");
    task.await.expect("join").expect("served");
}

/// Reads one response (head and a Content-Length body) from `s`, leaving the rest.
async fn read_response(s: &mut TcpStream, pending: &mut Vec<u8>) -> (String, Vec<u8>) {
    loop {
        if let Some(split) = pending.windows(4).position(|w| w == b"\r\n\r\n") {
            let head = String::from_utf8_lossy(&pending[..split]).into_owned();
            let len: usize = head
                .lines()
                .find_map(|l| l.to_ascii_lowercase().strip_prefix("content-length:").map(|v| v.trim().parse().expect("length")))
                .unwrap_or(0);
            while pending.len() < split + 4 + len {
                let mut chunk = vec![0u8; 65536];
                let n = tokio::time::timeout(Duration::from_secs(10), s.read(&mut chunk)).await.expect("in time").expect("read");
                assert!(n > 0, "closed mid-body");
                pending.extend_from_slice(&chunk[..n]);
            }
            let body = pending[split + 4..split + 4 + len].to_vec();
            pending.drain(..split + 4 + len);
            return (head, body);
        }
        let mut chunk = vec![0u8; 65536];
        let n = tokio::time::timeout(Duration::from_secs(10), s.read(&mut chunk)).await.expect("in time").expect("read");
        assert!(n > 0, "closed before a response");
        pending.extend_from_slice(&chunk[..n]);
    }
}

#[tokio::test]
async fn keep_alive_and_pipelined_requests_are_answered_in_order() {
    let tmp = tempfile::tempdir().expect("tmp");
    let data: Vec<u8> = (0..200_000u32).map(|i| (i % 251) as u8).collect();
    std::fs::write(tmp.path().join("pack.0123456789abcdef.pack"), &data).expect("write");
    std::fs::write(tmp.path().join("index.html"), b"<!doctype html>").expect("write");
    let (addr, stop, task) = start(tmp.path(), ServerLimits::default()).await;
    let mut s = TcpStream::connect(addr).await.expect("connect");
    // Three requests in one write: a range, a whole small file, a range again; then a
    // request with a small body (read and discarded) and one more.
    s.write_all(b"GET /pack.0123456789abcdef.pack HTTP/1.1\r\nHost: t\r\nRange: bytes=10-19\r\n\r\nGET / HTTP/1.1\r\nHost: t\r\n\r\nGET /pack.0123456789abcdef.pack HTTP/1.1\r\nHost: t\r\nRange: bytes=-5\r\n\r\nGET / HTTP/1.1\r\nHost: t\r\nContent-Length: 5\r\n\r\nhelloGET /api/characters HTTP/1.1\r\nHost: t\r\n\r\n").await.expect("write");
    let mut pending = Vec::new();
    let (h1, b1) = read_response(&mut s, &mut pending).await;
    assert!(h1.starts_with("HTTP/1.1 206"), "{h1}");
    assert_eq!(b1, data[10..20]);
    let (h2, b2) = read_response(&mut s, &mut pending).await;
    assert!(h2.starts_with("HTTP/1.1 200"), "{h2}");
    assert!(h2.to_ascii_lowercase().contains("\r\ndate: "), "a Date header: {h2}");
    assert_eq!(b2, b"<!doctype html>");
    let (h3, b3) = read_response(&mut s, &mut pending).await;
    assert!(h3.starts_with("HTTP/1.1 206"), "{h3}");
    assert_eq!(b3, data[data.len() - 5..]);
    let (h4, b4) = read_response(&mut s, &mut pending).await;
    assert!(h4.starts_with("HTTP/1.1 200"), "{h4}");
    assert_eq!(b4, b"<!doctype html>");
    let (h5, b5) = read_response(&mut s, &mut pending).await;
    assert!(h5.starts_with("HTTP/1.1 200"), "{h5}");
    assert_eq!(b5, b"[]");
    // The whole file over the same connection, then a 304 (no body) and a HEAD (no body).
    let tag = h1.lines().find_map(|l| l.strip_prefix("etag: ")).expect("etag").to_string();
    s.write_all(format!("GET /pack.0123456789abcdef.pack HTTP/1.1\r\nHost: t\r\n\r\nGET /pack.0123456789abcdef.pack HTTP/1.1\r\nHost: t\r\nIf-None-Match: {tag}\r\n\r\nHEAD /pack.0123456789abcdef.pack HTTP/1.1\r\nHost: t\r\n\r\nGET / HTTP/1.1\r\nHost: t\r\n\r\n").as_bytes()).await.expect("write");
    let (h6, b6) = read_response(&mut s, &mut pending).await;
    assert!(h6.starts_with("HTTP/1.1 200"), "{h6}");
    assert_eq!(b6, data);
    let (h7, b7) = read_response(&mut s, &mut pending).await;
    assert!(h7.starts_with("HTTP/1.1 304"), "{h7}");
    assert!(b7.is_empty());
    // A HEAD response announces the length but sends no body: read only its head.
    let split = loop {
        if let Some(p) = pending.windows(4).position(|w| w == b"\r\n\r\n") {
            break p;
        }
        let mut chunk = vec![0u8; 4096];
        let n = s.read(&mut chunk).await.expect("read");
        assert!(n > 0);
        pending.extend_from_slice(&chunk[..n]);
    };
    let h8 = String::from_utf8_lossy(&pending[..split]).into_owned();
    assert!(h8.contains("content-length: 200000"), "{h8}");
    pending.drain(..split + 4);
    let (h9, b9) = read_response(&mut s, &mut pending).await;
    assert!(h9.starts_with("HTTP/1.1 200"), "the response after HEAD is intact: {h9}");
    assert_eq!(b9, b"<!doctype html>");
    stop.send(()).expect("stop");
    // Shutting down closes the idle keep-alive connection and the server returns.
    let mut rest = Vec::new();
    tokio::time::timeout(Duration::from_secs(5), s.read_to_end(&mut rest)).await.expect("closed on shutdown").expect("read");
    assert!(rest.is_empty());
    tokio::time::timeout(Duration::from_secs(5), task).await.expect("stopped").expect("join").expect("served");
}

#[tokio::test]
async fn request_framing_is_strict() {
    let tmp = tempfile::tempdir().expect("tmp");
    std::fs::write(tmp.path().join("index.html"), b"<!doctype html>").expect("write");
    let (addr, stop, task) = start(tmp.path(), ServerLimits::default()).await;
    for (request, status) in [
        ("GET / HTTP/1.0\r\n\r\n", "HTTP/1.0 200"),
        // A chunked body is decoded (and dropped); the method is what is refused.
        ("POST / HTTP/1.1\r\nHost: t\r\nTransfer-Encoding: chunked\r\nConnection: close\r\n\r\n5\r\nhello\r\n0\r\n\r\n", "HTTP/1.1 405"),
        ("GET / HTTP/1.1\r\nHost: t\r\nContent-Length: 999999999\r\n\r\n", "HTTP/1.1 413"),
        ("GARBAGE\r\n\r\n", "HTTP/1.1 400"),
        // RFC 9112 section 6.3: Content-Length is digits only; two different lengths are an error.
        ("GET / HTTP/1.1\r\nHost: t\r\nContent-Length: +5\r\n\r\nhello", "HTTP/1.1 400"),
        ("GET / HTTP/1.1\r\nHost: t\r\nContent-Length: 1\r\nContent-Length: 2\r\n\r\nxx", "HTTP/1.1 400"),
        ("POST / HTTP/1.0\r\nTransfer-Encoding: chunked\r\n\r\n0\r\n\r\n", "HTTP/1.1 400"),
        // Section 3.2: exactly one Host in an HTTP/1.1 request.
        ("GET / HTTP/1.1\r\nConnection: close\r\n\r\n", "HTTP/1.1 400"),
        ("GET / HTTP/1.1\r\nHost: a\r\nHost: b\r\nConnection: close\r\n\r\n", "HTTP/1.1 400"),
    ] {
        let text = exchange(addr, request).await;
        assert!(text.starts_with(status), "{request:?}: {text}");
    }
    // Section 6.1: a message framed both ways is read by Transfer-Encoding and its connection
    // closed after the response, so nothing after it (here a smuggled request) is answered.
    let text = exchange(
        addr,
        "GET / HTTP/1.1\r\nHost: t\r\nContent-Length: 40\r\nTransfer-Encoding: chunked\r\n\r\n0\r\n\r\nGET /smuggled HTTP/1.1\r\nHost: t\r\n\r\n",
    )
    .await;
    assert_eq!(text.matches("HTTP/1.1 ").count(), 1, "{text}");
    assert!(text.starts_with("HTTP/1.1 200"), "{text}");
    stop.send(()).expect("stop");
    task.await.expect("join").expect("served");
}

#[tokio::test]
async fn not_modified_carries_no_content_length() {
    let tmp = tempfile::tempdir().expect("tmp");
    std::fs::write(tmp.path().join("pack.0123456789abcdef.pack"), vec![1u8; 1000]).expect("write");
    let (addr, stop, task) = start(tmp.path(), ServerLimits::default()).await;
    let first = exchange(addr, "GET /pack.0123456789abcdef.pack HTTP/1.1\r\nHost: t\r\nConnection: close\r\n\r\n").await;
    let tag = first.lines().find_map(|l| l.strip_prefix("etag: ")).expect("etag").to_string();
    let again = exchange(
        addr,
        &format!("GET /pack.0123456789abcdef.pack HTTP/1.1\r\nHost: t\r\nIf-None-Match: {tag}\r\nConnection: close\r\n\r\n"),
    )
    .await;
    assert!(again.starts_with("HTTP/1.1 304"), "{again}");
    assert!(!again.to_ascii_lowercase().lines().any(|l| l.starts_with("content-length:")), "RFC 9110 section 8.6: {again}");
    assert!(again.contains(&format!("etag: {tag}")), "{again}");
    stop.send(()).expect("stop");
    task.await.expect("join").expect("served");
}

/// Two clients ask for a FIFO under the root (which would block an `open` for ever); the
/// others are answered meanwhile, and the server still shuts down.
#[tokio::test]
async fn a_fifo_under_the_root_blocks_nobody() {
    let tmp = tempfile::tempdir().expect("tmp");
    std::fs::write(tmp.path().join("index.html"), b"<!doctype html>").expect("write");
    rustix::fs::mknodat(rustix::fs::CWD, tmp.path().join("ff"), rustix::fs::FileType::Fifo, rustix::fs::Mode::from_raw_mode(0o644), 0)
        .expect("mkfifo");
    let limits = ServerLimits { shutdown_timeout: Duration::from_millis(500), ..ServerLimits::default() };
    let (addr, stop, task) = start(tmp.path(), limits).await;
    let mut fifo_clients = Vec::new();
    for _ in 0..2 {
        let mut s = TcpStream::connect(addr).await.expect("connect");
        s.write_all(b"GET /ff HTTP/1.1\r\nHost: t\r\n\r\n").await.expect("write");
        fifo_clients.push(s);
    }
    let mut worst = Duration::ZERO;
    for _ in 0..20 {
        let t = std::time::Instant::now();
        let (status, body) = request(addr, "/", "").await;
        worst = worst.max(t.elapsed());
        assert!(status.contains("200"), "{status}");
        assert_eq!(body, b"<!doctype html>");
    }
    // A generous bound for a noisy machine (the landed server never answered at all);
    // `cargo xtask bench server` measures the figure itself.
    assert!(worst < Duration::from_secs(2), "a request took {worst:?} while two waited on a FIFO");
    for s in &mut fifo_clients {
        let mut buf = vec![0u8; 4096];
        let n = tokio::time::timeout(Duration::from_secs(5), s.read(&mut buf)).await.expect("the FIFO request is answered").expect("read");
        assert!(String::from_utf8_lossy(&buf[..n]).starts_with("HTTP/1.1 404"), "{}", String::from_utf8_lossy(&buf[..n]));
    }
    stop.send(()).expect("stop");
    tokio::time::timeout(Duration::from_secs(3), task).await.expect("shut down in time").expect("join").expect("served");
}

/// A FIFO where a character's manifest should be: the catalog is listed without it, at once,
/// and the page is served meanwhile (the catalog was read on the event loop, and reading the
/// FIFO blocked it for ever).
#[tokio::test]
async fn a_fifo_for_a_manifest_blocks_neither_the_catalog_nor_the_rest() {
    let tmp = tempfile::tempdir().expect("tmp");
    std::fs::write(tmp.path().join("index.html"), b"<!doctype html>").expect("write");
    let evil = tmp.path().join("characters/evil");
    std::fs::create_dir_all(&evil).expect("mkdir");
    rustix::fs::mknodat(rustix::fs::CWD, evil.join("manifest.bin"), rustix::fs::FileType::Fifo, rustix::fs::Mode::from_raw_mode(0o644), 0)
        .expect("mkfifo");
    let (addr, stop, task) = start(tmp.path(), ServerLimits::default()).await;
    for _ in 0..3 {
        let t = std::time::Instant::now();
        let (status, body) = request(addr, "/api/characters", "").await;
        assert!(status.contains("200"), "{status}");
        assert_eq!(body, b"[]", "the FIFO is not a character");
        assert!(t.elapsed() < Duration::from_secs(2), "{:?}", t.elapsed());
        let (status, _) = request(addr, "/", "").await;
        assert!(status.contains("200"), "{status}");
    }
    stop.send(()).expect("stop");
    tokio::time::timeout(Duration::from_secs(5), task).await.expect("shut down").expect("join").expect("served");
}

/// One address may hold only its share of the connection slots: over it, a connection is
/// closed at once, and a slot given back can be taken again.
#[tokio::test]
async fn one_address_cannot_take_every_connection() {
    let tmp = tempfile::tempdir().expect("tmp");
    std::fs::write(tmp.path().join("index.html"), b"<!doctype html>").expect("write");
    let limits = ServerLimits { max_connections_per_address: 2, ..ServerLimits::default() };
    let Running { addr, site, stop, task } = start_site(tmp.path(), limits).await;
    let held: Vec<TcpStream> = futures_connect(addr, 2).await;
    assert_eq!(open_connections_settle(&site, 2).await, 2);
    let mut third = TcpStream::connect(addr).await.expect("connect");
    let _ = third.write_all(b"GET / HTTP/1.1\r\nHost: t\r\n\r\n").await;
    let mut buf = Vec::new();
    let read = tokio::time::timeout(Duration::from_secs(5), third.read_to_end(&mut buf)).await.expect("closed at once");
    assert!(read.is_err() || buf.is_empty(), "over the share, answered: {:?}", String::from_utf8_lossy(&buf));
    drop(held);
    assert_eq!(open_connections_settle(&site, 0).await, 0);
    let (status, _) = request(addr, "/", "").await;
    assert!(status.contains("200"), "{status}");
    stop.send(()).expect("stop");
    task.await.expect("join").expect("served");
}

async fn futures_connect(addr: std::net::SocketAddr, n: usize) -> Vec<TcpStream> {
    let mut v = Vec::new();
    for _ in 0..n {
        v.push(TcpStream::connect(addr).await.expect("connect"));
    }
    v
}

/// A client that stops reading a large response does not hold the shutdown past its timeout.
#[tokio::test]
async fn shutdown_drops_a_stalled_reader_after_the_shutdown_timeout() {
    let tmp = tempfile::tempdir().expect("tmp");
    std::fs::write(tmp.path().join("big.0123456789abcdef.pack"), vec![7u8; 32 << 20]).expect("write");
    let limits = ServerLimits { shutdown_timeout: Duration::from_millis(300), ..ServerLimits::default() };
    let (addr, stop, task) = start(tmp.path(), limits).await;
    let mut stuck = TcpStream::connect(addr).await.expect("connect");
    stuck.write_all(b"GET /big.0123456789abcdef.pack HTTP/1.1\r\nHost: t\r\n\r\n").await.expect("write");
    tokio::time::sleep(Duration::from_millis(300)).await;
    let t = std::time::Instant::now();
    stop.send(()).expect("stop");
    tokio::time::timeout(Duration::from_secs(5), task)
        .await
        .expect("the shutdown waited for the stalled reader")
        .expect("join")
        .expect("served");
    assert!(t.elapsed() < Duration::from_secs(3), "{:?}", t.elapsed());
    drop(stuck);
}

#[tokio::test]
async fn a_client_that_stops_reading_is_dropped_after_the_write_timeout() {
    let tmp = tempfile::tempdir().expect("tmp");
    std::fs::write(tmp.path().join("big.0123456789abcdef.pack"), vec![7u8; 64 << 20]).expect("write");
    let limits = ServerLimits { write_timeout: Duration::from_millis(500), ..ServerLimits::default() };
    let Running { addr, site, stop, task } = start_site(tmp.path(), limits).await;
    let mut stuck = TcpStream::connect(addr).await.expect("connect");
    stuck.write_all(b"GET /big.0123456789abcdef.pack HTTP/1.1\r\nHost: t\r\n\r\n").await.expect("write");
    // Never read: the socket buffers fill, the server waits 0.5 s for progress, then gives up.
    tokio::time::sleep(Duration::from_millis(200)).await;
    assert_eq!(site.open_connections(), 1, "the stuck client is being served");
    assert_eq!(open_connections_settle(&site, 0).await, 0, "the stuck client is still connected");
    drop(stuck);
    stop.send(()).expect("stop");
    task.await.expect("join").expect("served");
}

/// The response to `raw` (one request, `Connection: close`) over the socket, as (status line,
/// header lines but Date, lowercased and sorted, body).
async fn over_socket(addr: std::net::SocketAddr, raw: &str) -> (String, Vec<String>, Vec<u8>) {
    let text = {
        let mut s = TcpStream::connect(addr).await.expect("connect");
        s.write_all(raw.as_bytes()).await.expect("write");
        let mut buf = Vec::new();
        tokio::time::timeout(Duration::from_secs(10), s.read_to_end(&mut buf)).await.expect("in time").expect("read");
        buf
    };
    let split = text.windows(4).position(|w| w == b"\r\n\r\n").expect("header end");
    let head = String::from_utf8_lossy(&text[..split]).into_owned();
    let mut lines = head.lines();
    let status = lines.next().unwrap_or_default().to_string();
    let mut fields: Vec<String> =
        lines.map(str::to_ascii_lowercase).filter(|l| !l.starts_with("date:") && !l.starts_with("connection:")).collect();
    fields.sort();
    (status, fields, text[split + 4..].to_vec())
}

/// Plain HTTP/1.1 file responses go from the page cache by sendfile, not through the service's
/// body: each must carry exactly what the service's own response carries, header for header
/// and byte for byte (ranges across and inside read steps, several ranges, HEAD, validators,
/// small files, and a file evicted from the page cache, which is read on the blocking pool).
#[tokio::test]
async fn files_sent_from_the_page_cache_match_the_services_own_responses() {
    use http_body_util::BodyExt;
    use tower::ServiceExt;
    let tmp = tempfile::tempdir().expect("tmp");
    let data: Vec<u8> = (0..300_000u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8).collect();
    std::fs::write(tmp.path().join("pack.0123456789abcdef.pack"), &data).expect("write");
    std::fs::write(tmp.path().join("index.html"), b"<!doctype html><p>small</p>").expect("write");
    std::fs::write(tmp.path().join("cold.0123456789abcdef.pack"), &data).expect("write");
    let Running { addr, site, stop, task } = start_site(tmp.path(), ServerLimits::default()).await;
    let cold = std::fs::File::open(tmp.path().join("cold.0123456789abcdef.pack")).expect("open");
    cold.sync_all().expect("sync");
    let first = over_socket(addr, "GET /pack.0123456789abcdef.pack HTTP/1.1\r\nHost: t\r\nConnection: close\r\n\r\n").await;
    let tag = first.1.iter().find_map(|l| l.strip_prefix("etag: ")).expect("etag").to_string();
    let cases: Vec<(&str, &str, String)> = vec![
        ("GET", "/pack.0123456789abcdef.pack", String::new()),
        ("GET", "/pack.0123456789abcdef.pack", "Range: bytes=65000-200000\r\n".into()),
        ("GET", "/pack.0123456789abcdef.pack", "Range: bytes=10-19\r\n".into()),
        ("GET", "/pack.0123456789abcdef.pack", "Range: bytes=-70000\r\n".into()),
        ("GET", "/pack.0123456789abcdef.pack", "Range: bytes=0-9, 100000-170000, 299990-\r\n".into()),
        ("GET", "/pack.0123456789abcdef.pack", "Range: bytes=400000-\r\n".into()),
        ("GET", "/pack.0123456789abcdef.pack", format!("If-None-Match: {tag}\r\n")),
        ("GET", "/pack.0123456789abcdef.pack", format!("If-Range: {tag}\r\nRange: bytes=5-5\r\n")),
        ("HEAD", "/pack.0123456789abcdef.pack", String::new()),
        ("GET", "/index.html", String::new()),
        ("GET", "/index.html", "Range: bytes=2-5\r\n".into()),
        ("GET", "/missing", String::new()),
        ("GET", "/api/characters", String::new()),
        ("GET", "/cold.0123456789abcdef.pack", "Range: bytes=1000-250000\r\n".into()),
    ];
    for (method, path, extra) in cases {
        if path.starts_with("/cold") {
            // Out of the page cache (clean pages go at once), so its steps are read, not sent.
            rustix::fs::fadvise(&cold, 0, None, rustix::fs::Advice::DontNeed).expect("fadvise");
        }
        let (status, fields, body) =
            over_socket(addr, &format!("{method} {path} HTTP/1.1\r\nHost: t\r\n{extra}Connection: close\r\n\r\n")).await;
        let mut req = axum::http::Request::builder().method(method).uri(path).header("host", "t");
        for line in extra.lines().filter(|l| !l.is_empty()) {
            let (k, v) = line.split_once(": ").expect("field");
            req = req.header(k, v);
        }
        let res = site.router().oneshot(req.body(axum::body::Body::empty()).expect("request")).await.expect("infallible");
        let (parts, own) = res.into_parts();
        let own = if method == "HEAD" { Vec::new() } else { own.collect().await.expect("body").to_bytes().to_vec() };
        let mut own_fields: Vec<String> = parts
            .headers
            .iter()
            .map(|(k, v)| format!("{}: {}", k.as_str(), String::from_utf8_lossy(v.as_bytes())).to_ascii_lowercase())
            .collect();
        if !parts.headers.contains_key("content-length") && parts.status != 304 && method != "HEAD" {
            own_fields.push(format!("content-length: {}", own.len()));
        }
        own_fields.sort();
        let what = format!("{method} {path} {extra:?}");
        assert_eq!(status, format!("HTTP/1.1 {}", parts.status), "{what}");
        assert_eq!(fields, own_fields, "{what}");
        assert!(body == own, "{what}: {} bytes over the socket, {} from the service", body.len(), own.len());
    }
    stop.send(()).expect("stop");
    task.await.expect("join").expect("served");
}
