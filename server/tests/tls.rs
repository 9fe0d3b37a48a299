//! The server over TLS, with a certificate made in the test: HTTP/2 and HTTP/1.1 chosen by
//! ALPN, and ranges, validators, CORS, traversal and limits answered alike over both.

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use bytes::Bytes;
use http_body_util::{BodyExt, Empty};
use hyper::{HeaderMap, Request, StatusCode, Version, header};
use hyper_util::rt::{TokioExecutor, TokioIo};
use surfcast_server::{Config, ServerLimits, Site, serve, tls};
use tokio::net::{TcpListener, TcpStream};

const PACK: &str = "/characters/dan/geometry.0123456789abcdef.pack";

fn pack_bytes() -> Vec<u8> {
    (0..100_000u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 24) as u8).collect()
}

/// A self-signed certificate for `localhost`: the server's configuration, and a client's that
/// trusts it.
fn certificate() -> (Arc<rustls::ServerConfig>, rustls::ClientConfig) {
    let made = rcgen::generate_simple_self_signed(vec!["localhost".to_string()]).expect("certificate");
    let cert = made.cert.der().clone();
    let key = rustls_pki_types::PrivateKeyDer::Pkcs8(made.signing_key.serialize_der().into());
    let server = tls::from_der(vec![cert.clone()], key).expect("server configuration");
    let mut roots = rustls::RootCertStore::empty();
    roots.add(cert).expect("trust anchor");
    let client = rustls::ClientConfig::builder_with_provider(Arc::new(rustls::crypto::aws_lc_rs::default_provider()))
        .with_safe_default_protocol_versions()
        .expect("versions")
        .with_root_certificates(roots)
        .with_no_client_auth();
    (server, client)
}

struct Running {
    addr: SocketAddr,
    client: rustls::ClientConfig,
    stop: tokio::sync::oneshot::Sender<()>,
    task: tokio::task::JoinHandle<std::io::Result<()>>,
    _dir: tempfile::TempDir,
}

async fn start(limits: ServerLimits) -> Running {
    let dir = tempfile::tempdir().expect("tmp");
    std::fs::create_dir_all(dir.path().join("characters/dan")).expect("mkdir");
    std::fs::write(dir.path().join(&PACK[1..]), pack_bytes()).expect("write");
    std::fs::write(dir.path().join("index.html"), b"<!doctype html>").expect("write");
    std::fs::write(dir.path().join(".hidden"), b"secret").expect("write");
    let (server, client) = certificate();
    let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let addr = listener.local_addr().expect("addr");
    let site = Site::new(Config { limits, ..Config::new(dir.path().to_path_buf()) });
    let (stop, rx) = tokio::sync::oneshot::channel::<()>();
    let task = tokio::spawn(async move {
        serve(listener, &site, Some(server), async move {
            let _ = rx.await;
        })
        .await
    });
    Running { addr, client, stop, task, _dir: dir }
}

enum Sender {
    H1(hyper::client::conn::http1::SendRequest<Empty<Bytes>>),
    H2(hyper::client::conn::http2::SendRequest<Empty<Bytes>>),
}

/// A TLS connection offering only `alpn`, and the protocol the server chose.
async fn connect(r: &Running, alpn: &[u8]) -> (Sender, Option<Vec<u8>>) {
    let mut cfg = r.client.clone();
    cfg.alpn_protocols = vec![alpn.to_vec()];
    let tcp = TcpStream::connect(r.addr).await.expect("connect");
    let name = rustls_pki_types::ServerName::try_from("localhost").expect("name");
    let stream = tokio_rustls::TlsConnector::from(Arc::new(cfg)).connect(name, tcp).await.expect("TLS handshake");
    let chosen = stream.get_ref().1.alpn_protocol().map(<[u8]>::to_vec);
    let io = TokioIo::new(stream);
    let sender = if alpn == b"h2" {
        let (send, conn) = hyper::client::conn::http2::handshake(TokioExecutor::new(), io).await.expect("HTTP/2 handshake");
        tokio::spawn(conn);
        Sender::H2(send)
    } else {
        let (send, conn) = hyper::client::conn::http1::handshake(io).await.expect("HTTP/1.1 handshake");
        tokio::spawn(conn);
        Sender::H1(send)
    };
    (sender, chosen)
}

impl Sender {
    /// GET (or `method`) of `path` with `headers`: (status, version, headers, body).
    async fn send(
        &mut self,
        method: &str,
        path: &str,
        headers: &[(&str, &str)],
    ) -> Result<(StatusCode, Version, HeaderMap, Vec<u8>), String> {
        let mut b = Request::builder().method(method);
        b = match self {
            Sender::H1(_) => b.uri(path).header(header::HOST, "localhost"),
            Sender::H2(_) => b.uri(format!("https://localhost{path}")).version(Version::HTTP_2),
        };
        for (k, v) in headers {
            b = b.header(*k, *v);
        }
        let req = b.body(Empty::<Bytes>::new()).expect("request");
        let res = match self {
            Sender::H1(s) => s.send_request(req).await,
            Sender::H2(s) => s.send_request(req).await,
        }
        .map_err(|e| format!("{e:?}"))?;
        let (parts, body) = res.into_parts();
        let body = tokio::time::timeout(Duration::from_secs(10), body.collect())
            .await
            .map_err(|_| "body timed out".to_string())?
            .map_err(|e| e.to_string())?;
        Ok((parts.status, parts.version, parts.headers, body.to_bytes().to_vec()))
    }
}

fn h(headers: &HeaderMap, k: header::HeaderName) -> &str {
    headers.get(k).and_then(|v| v.to_str().ok()).unwrap_or("")
}

#[tokio::test]
async fn both_protocols_over_tls_serve_ranges_validators_and_cors_alike() {
    let r = start(ServerLimits::default()).await;
    let data = pack_bytes();
    for (alpn, version) in [(&b"h2"[..], Version::HTTP_2), (&b"http/1.1"[..], Version::HTTP_11)] {
        let (mut c, chosen) = connect(&r, alpn).await;
        assert_eq!(chosen.as_deref(), Some(alpn), "ALPN");
        let what = String::from_utf8_lossy(alpn).into_owned();
        let (s, v, hd, body) = c.send("GET", PACK, &[]).await.expect("whole file");
        assert_eq!((s, v), (StatusCode::OK, version), "{what}");
        assert_eq!(body, data, "{what}");
        assert_eq!(h(&hd, header::ACCEPT_RANGES), "bytes");
        let tag = h(&hd, header::ETAG).to_string();

        let (s, _, hd, body) = c.send("GET", PACK, &[("range", "bytes=1000-1999")]).await.expect("range");
        assert_eq!(s, StatusCode::PARTIAL_CONTENT, "{what}");
        assert_eq!(h(&hd, header::CONTENT_RANGE), "bytes 1000-1999/100000");
        assert_eq!(body, data[1000..2000]);

        // Two ranges: multipart/byteranges, streamed from the file.
        let (s, _, hd, body) = c.send("GET", PACK, &[("range", "bytes=0-9,50000-50009")]).await.expect("ranges");
        assert_eq!(s, StatusCode::PARTIAL_CONTENT, "{what}");
        assert!(h(&hd, header::CONTENT_TYPE).starts_with("multipart/byteranges; boundary="), "{what}");
        assert_eq!(h(&hd, header::CONTENT_LENGTH), body.len().to_string(), "{what}: the announced length is the body's");
        let text = String::from_utf8_lossy(&body);
        assert!(text.contains("Content-Range: bytes 0-9/100000") && text.contains("Content-Range: bytes 50000-50009/100000"), "{what}");
        let (_, _, head_hd, head_body) = c.send("HEAD", PACK, &[("range", "bytes=0-9,50000-50009")]).await.expect("HEAD of ranges");
        assert!(head_body.is_empty(), "{what}: HEAD has no body");
        assert_eq!(h(&head_hd, header::CONTENT_LENGTH), body.len().to_string(), "{what}: HEAD announces GET's length");

        let (s, _, hd, body) = c.send("GET", PACK, &[("if-none-match", &tag)]).await.expect("revalidation");
        assert_eq!(s, StatusCode::NOT_MODIFIED, "{what}");
        assert!(body.is_empty() && hd.get(header::CONTENT_LENGTH).is_none(), "{what}: a 304 with no length: {hd:?}");

        let (s, _, _, body) = c.send("GET", PACK, &[("range", "bytes=0-9"), ("if-range", "\"stale\"")]).await.expect("If-Range");
        assert_eq!((s, body.len()), (StatusCode::OK, data.len()), "{what}: a stale If-Range gets the whole file");

        let (_, _, hd, _) = c.send("GET", PACK, &[("origin", "https://elsewhere.example")]).await.expect("CORS");
        assert_eq!(h(&hd, header::ACCESS_CONTROL_ALLOW_ORIGIN), "*", "{what}");
        assert!(h(&hd, header::ACCESS_CONTROL_EXPOSE_HEADERS).to_ascii_lowercase().contains("content-range"), "{what}");

        for bad in ["/%2e%2e/etc/passwd", "/.hidden", "/characters%2f..%2f.hidden", "/metrics"] {
            let (s, _, _, body) = c.send("GET", bad, &[]).await.expect("refused path");
            assert_eq!(s, StatusCode::NOT_FOUND, "{what} {bad}");
            assert!(!body.starts_with(b"secret"), "{what} {bad}");
        }
    }
    r.stop.send(()).expect("stop");
    r.task.await.expect("join").expect("served");
}

#[tokio::test]
async fn http2_limits_hold_per_connection() {
    let limits = ServerLimits { max_concurrent_streams: 4, max_header_bytes: 8192, ..ServerLimits::default() };
    let r = start(limits).await;
    let (c, _) = connect(&r, b"h2").await;
    let Sender::H2(send) = c else { unreachable!("asked for h2") };
    // One request first: by its answer the client has the server's settings (a client that
    // opens streams before reading them has the excess refused, and may retry them).
    let (s, ..) = Sender::H2(send.clone()).send("GET", "/", &[]).await.expect("first request");
    assert_eq!(s, StatusCode::OK);
    // Forty requests at once on one connection with four streams allowed: all are answered
    // (the client waits for a free stream), each with the right bytes.
    let data = Arc::new(pack_bytes());
    let jobs: Vec<_> = (0..40u64)
        .map(|i| {
            let mut c = Sender::H2(send.clone());
            let data = data.clone();
            tokio::spawn(async move {
                let start = (i * 2000) as usize;
                let range = format!("bytes={start}-{}", start + 999);
                let (s, _, _, body) = c.send("GET", PACK, &[("range", &range)]).await.expect("answered");
                assert_eq!(s, StatusCode::PARTIAL_CONTENT);
                assert_eq!(body, data[start..start + 1000]);
            })
        })
        .collect();
    for j in jobs {
        tokio::time::timeout(Duration::from_secs(20), j).await.expect("in time").expect("request ok");
    }
    // A header list over the limit is refused, and the connection still serves others.
    let mut c = Sender::H2(send.clone());
    let big = "a".repeat(40_000);
    let refused = c.send("GET", PACK, &[("x-padding", &big)]).await;
    assert!(refused.as_ref().map_or(true, |(s, ..)| *s != StatusCode::OK), "a 40 KB header list was served");
    let (mut c, _) = connect(&r, b"h2").await;
    let (s, ..) = c.send("GET", "/", &[]).await.expect("a new connection is served");
    assert_eq!(s, StatusCode::OK);
    r.stop.send(()).expect("stop");
    r.task.await.expect("join").expect("served");
}

#[tokio::test]
async fn a_client_that_never_finishes_its_handshake_is_dropped() {
    let limits = ServerLimits { header_timeout: Duration::from_millis(300), ..ServerLimits::default() };
    let r = start(limits).await;
    let mut idle = TcpStream::connect(r.addr).await.expect("connect");
    let (mut c, _) = connect(&r, b"h2").await;
    let (s, ..) = c.send("GET", "/", &[]).await.expect("served meanwhile");
    assert_eq!(s, StatusCode::OK);
    let mut buf = Vec::new();
    let read = tokio::time::timeout(Duration::from_secs(5), tokio::io::AsyncReadExt::read_to_end(&mut idle, &mut buf)).await;
    assert!(read.is_ok(), "a connection without a handshake was still open after 5 s");
    r.stop.send(()).expect("stop");
    r.task.await.expect("join").expect("served");
}
