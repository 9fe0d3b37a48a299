//! The server on a real loopback socket: range requests reassemble a file byte for byte, and a
//! slowloris client is dropped while others are served.

use std::time::Duration;

use surfcast_server::{Config, ServerLimits, serve_listener};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};

async fn start(root: &std::path::Path, limits: ServerLimits) -> (std::net::SocketAddr, tokio::sync::oneshot::Sender<()>, tokio::task::JoinHandle<std::io::Result<()>>) {
    let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind loopback");
    let addr = listener.local_addr().expect("addr");
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let cfg = Config { limits, ..Config::new(root.to_path_buf()) };
    let task = tokio::spawn(serve_listener(listener, cfg, async move {
        let _ = rx.await;
    }));
    (addr, tx, task)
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
    // The slow one is cut off after the header timeout: end of stream (hyper may send a 408 first).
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
    let (addr, stop, task) = start(tmp.path(), limits).await;
    let mut slow = TcpStream::connect(addr).await.expect("connect");
    slow.write_all(b"GET /big.0123456789abcdef.pack HTTP/1.1\r\nHost: x\r\nRange: by").await.expect("write");
    let data = std::sync::Arc::new(data);
    let started = std::time::Instant::now();
    let clients: Vec<_> = (0..200u64)
        .map(|c| {
            let data = data.clone();
            tokio::spawn(async move {
                let mut latencies = Vec::with_capacity(100);
                let mut state = c.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
                for _ in 0..100 {
                    state ^= state << 13;
                    state ^= state >> 7;
                    state ^= state << 17;
                    let start = (state % (data.len() as u64 - 16_384)) as usize;
                    let t = std::time::Instant::now();
                    let (status, body) = request(addr, "/big.0123456789abcdef.pack", &format!("Range: bytes={start}-{}\r\n", start + 16_383)).await;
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
    println!("20000 range requests of 16 KiB, 200 clients: {:.0} requests/s, p50 {:?}, p99 {:?}", all.len() as f64 / wall.as_secs_f64(), p(0.5), p(0.99));
    // The slowloris connection was dropped.
    let mut buf = Vec::new();
    assert!(tokio::time::timeout(Duration::from_secs(5), slow.read_to_end(&mut buf)).await.is_ok(), "slowloris still connected");
    // Nothing is left open but the connection asking (a closing connection may take a moment
    // to be counted out).
    let mut open = i64::MAX;
    for _ in 0..50 {
        let (_, metrics) = request(addr, "/metrics", "").await;
        let text = String::from_utf8_lossy(&metrics);
        open = text.lines().find_map(|l| l.strip_prefix("surfcast_http_open_connections ")).and_then(|v| v.parse().ok()).expect("gauge");
        if open == 1 {
            break;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    assert_eq!(open, 1, "connections left open");
    stop.send(()).expect("stop");
    task.await.expect("join").expect("served");
}
