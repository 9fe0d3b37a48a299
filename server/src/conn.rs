//! One HTTP/1.1 connection (RFC 9112): request heads parsed with `httparse`, each request
//! answered by the router, responses written back in order. A response that carries a
//! [`FileRegion`] is sent with sendfile(2), from the page cache to the socket without a copy
//! through user space; that is what lets one core keep up with nginx.
//!
//! Limits: the head of each request must arrive within `header_timeout` of the server starting
//! to wait for it (slowloris clients and idle keep-alive connections are dropped), and may be at
//! most `max_header_bytes` long (431 otherwise). A client that stops reading its response for
//! `request_timeout` is dropped too. Requests carry no bodies here (GET, HEAD, OPTIONS): a
//! small Content-Length body is read and discarded, anything else is refused and the
//! connection closed.

use std::io;
use std::os::fd::AsFd;
use std::time::{Duration, Instant};

use axum::Router;
use axum::body::Body;
use axum::http::{self, HeaderMap, HeaderValue, Request, Response, StatusCode, Version, header};
use bytes::{Buf, BytesMut};
use http_body_util::BodyExt;
use tokio::io::{AsyncReadExt, AsyncWriteExt, Interest};
use tokio::net::TcpStream;
use tokio::sync::watch;
use tower::Service;

use crate::ServerLimits;
use crate::files::FileRegion;

/// Most header fields in one request.
const MAX_HEADERS: usize = 100;
/// Largest request body read and thrown away (a GET with a body is odd, not an attack).
const MAX_DISCARDED_BODY: u64 = 64 << 10;

/// A parsed request head: the request (without body), its length in bytes, and its body length.
struct Head {
    request: Request<()>,
    len: usize,
    body_len: u64,
}

/// Why a head could not be read: answered with this status and the connection closed.
#[derive(Debug)]
enum Refusal {
    Status(StatusCode),
    /// Closed, timed out or shut down before a whole head arrived: close without an answer.
    Silent,
}

/// Serves requests on `stream` until the client closes, a limit is hit, or `shutdown` turns true
/// (the request in flight is answered first).
pub(crate) async fn serve(mut stream: TcpStream, router: Router, limits: ServerLimits, mut shutdown: watch::Receiver<bool>) {
    let _ = stream.set_nodelay(true);
    let mut buf = BytesMut::with_capacity(4096);
    loop {
        let head = match read_head(&mut stream, &mut buf, &limits, &mut shutdown).await {
            Ok(h) => h,
            Err(Refusal::Silent) => return,
            Err(Refusal::Status(status)) => {
                let _ = write_error(&mut stream, status).await;
                return;
            }
        };
        buf.advance(head.len);
        if head.body_len > MAX_DISCARDED_BODY {
            let _ = write_error(&mut stream, StatusCode::PAYLOAD_TOO_LARGE).await;
            return;
        }
        if discard_body(&mut stream, &mut buf, head.body_len, limits.header_timeout).await.is_err() {
            return;
        }
        let keep_alive = wants_keep_alive(&head.request) && !*shutdown.borrow();
        let method = head.request.method().clone();
        let version = head.request.version();
        let (parts, ()) = head.request.into_parts();
        let mut svc = router.clone();
        let response = match svc.call(Request::from_parts(parts, Body::empty())).await {
            Ok(r) => r,
            Err(never) => match never {},
        };
        let head_only = method == http::Method::HEAD;
        if write_response(&mut stream, response, version, keep_alive, head_only, limits.request_timeout).await.is_err() || !keep_alive {
            let _ = stream.shutdown().await;
            return;
        }
    }
}

/// Section 9.3 of RFC 9112: HTTP/1.1 persists unless "close"; HTTP/1.0 only with "keep-alive".
fn wants_keep_alive(req: &Request<()>) -> bool {
    let has = |token: &str| {
        req.headers()
            .get_all(header::CONNECTION)
            .iter()
            .filter_map(|v| v.to_str().ok())
            .any(|v| v.split(',').any(|t| t.trim().eq_ignore_ascii_case(token)))
    };
    match req.version() {
        Version::HTTP_11 => !has("close"),
        _ => has("keep-alive"),
    }
}

async fn read_head(
    stream: &mut TcpStream,
    buf: &mut BytesMut,
    limits: &ServerLimits,
    shutdown: &mut watch::Receiver<bool>,
) -> Result<Head, Refusal> {
    let deadline = tokio::time::Instant::now() + limits.header_timeout;
    let cap = limits.max_header_bytes.max(8192);
    loop {
        if !buf.is_empty() {
            if let Some(head) = parse(buf)? {
                return Ok(head);
            }
            if buf.len() >= cap {
                return Err(Refusal::Status(StatusCode::REQUEST_HEADER_FIELDS_TOO_LARGE));
            }
        }
        if buf.is_empty() && *shutdown.borrow() {
            return Err(Refusal::Silent);
        }
        buf.reserve(4096.min(cap + 1 - buf.len()).max(1));
        tokio::select! {
            read = stream.read_buf(buf) => match read {
                Ok(0) | Err(_) => return Err(Refusal::Silent),
                Ok(_) => {}
            },
            _ = tokio::time::sleep_until(deadline) => return Err(Refusal::Silent),
            // Shutting down: an idle connection closes now, a half-sent head gets its time.
            changed = shutdown.changed(), if buf.is_empty() && !*shutdown.borrow() => {
                if changed.is_err() || *shutdown.borrow() {
                    return Err(Refusal::Silent);
                }
            }
        }
    }
}

/// A complete head at the start of `buf`, None while it is incomplete.
fn parse(buf: &[u8]) -> Result<Option<Head>, Refusal> {
    let bad = || Refusal::Status(StatusCode::BAD_REQUEST);
    let mut fields = [httparse::EMPTY_HEADER; MAX_HEADERS];
    let mut req = httparse::Request::new(&mut fields);
    let len = match req.parse(buf) {
        Ok(httparse::Status::Complete(n)) => n,
        Ok(httparse::Status::Partial) => return Ok(None),
        Err(httparse::Error::TooManyHeaders) => return Err(Refusal::Status(StatusCode::REQUEST_HEADER_FIELDS_TOO_LARGE)),
        Err(_) => return Err(bad()),
    };
    let version = match req.version {
        Some(0) => Version::HTTP_10,
        Some(1) => Version::HTTP_11,
        _ => return Err(Refusal::Status(StatusCode::HTTP_VERSION_NOT_SUPPORTED)),
    };
    let method = http::Method::from_bytes(req.method.unwrap_or("").as_bytes()).map_err(|_| bad())?;
    let uri: http::Uri = req.path.unwrap_or("").parse().map_err(|_| bad())?;
    let mut headers = HeaderMap::with_capacity(req.headers.len());
    for f in req.headers.iter() {
        let name = header::HeaderName::from_bytes(f.name.as_bytes()).map_err(|_| bad())?;
        let value = HeaderValue::from_bytes(f.value).map_err(|_| bad())?;
        headers.append(name, value);
    }
    // Section 6.1 of RFC 9112: a body is framed by Transfer-Encoding or Content-Length; none is
    // expected here, so a transfer coding is refused rather than decoded.
    if headers.contains_key(header::TRANSFER_ENCODING) {
        return Err(Refusal::Status(StatusCode::NOT_IMPLEMENTED));
    }
    let mut lengths = headers.get_all(header::CONTENT_LENGTH).iter();
    let body_len = match (lengths.next(), lengths.next()) {
        (None, _) => 0,
        (Some(v), None) => v.to_str().ok().and_then(|v| v.trim().parse::<u64>().ok()).ok_or_else(bad)?,
        (Some(_), Some(_)) => return Err(bad()),
    };
    let mut request = Request::new(());
    *request.method_mut() = method;
    *request.uri_mut() = uri;
    *request.version_mut() = version;
    *request.headers_mut() = headers;
    Ok(Some(Head { request, len, body_len }))
}

async fn discard_body(stream: &mut TcpStream, buf: &mut BytesMut, len: u64, timeout: Duration) -> io::Result<()> {
    let mut left = len;
    let deadline = tokio::time::Instant::now() + timeout;
    loop {
        let take = left.min(buf.len() as u64) as usize;
        buf.advance(take);
        left -= take as u64;
        if left == 0 {
            return Ok(());
        }
        buf.reserve(4096);
        match tokio::time::timeout_at(deadline, stream.read_buf(buf)).await {
            Ok(Ok(n)) if n > 0 => {}
            _ => return Err(io::ErrorKind::UnexpectedEof.into()),
        }
    }
}

async fn write_error(stream: &mut TcpStream, status: StatusCode) -> io::Result<()> {
    let reason = status.canonical_reason().unwrap_or("");
    let text = format!(
        "HTTP/1.1 {} {reason}\r\ncontent-type: text/plain; charset=utf-8\r\ncontent-length: {}\r\nconnection: close\r\ndate: {}\r\n\r\n{reason}\n",
        status.as_u16(),
        reason.len() + 1,
        httpdate::fmt_http_date(std::time::SystemTime::now())
    );
    stream.write_all(text.as_bytes()).await?;
    stream.shutdown().await
}

/// The Date header's value (section 6.6.1 of RFC 9110), formatted once a second per thread.
fn with_date(f: impl FnOnce(&str)) {
    thread_local! {
        static DATE: std::cell::RefCell<(u64, String)> = const { std::cell::RefCell::new((u64::MAX, String::new())) };
    }
    let now = std::time::SystemTime::now();
    let secs = now.duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
    DATE.with_borrow_mut(|(at, text)| {
        if *at != secs {
            *at = secs;
            *text = httpdate::fmt_http_date(now);
        }
        f(text);
    });
}

/// Statuses whose responses never have a body (section 6.4.1 of RFC 9110).
fn bodiless(status: StatusCode) -> bool {
    status.is_informational() || status == StatusCode::NO_CONTENT || status == StatusCode::NOT_MODIFIED
}

async fn write_response(
    stream: &mut TcpStream,
    response: Response<Body>,
    version: Version,
    keep_alive: bool,
    head_only: bool,
    idle: Duration,
) -> io::Result<()> {
    let (parts, body) = response.into_parts();
    let region = parts.extensions.get::<FileRegion>().cloned();
    let no_body = head_only || bodiless(parts.status);
    let mut head = Vec::with_capacity(512);
    head.extend_from_slice(format!("HTTP/1.1 {} {}\r\n", parts.status.as_u16(), parts.status.canonical_reason().unwrap_or("")).as_bytes());
    for (name, value) in &parts.headers {
        if name == header::CONNECTION || name == header::TRANSFER_ENCODING {
            continue;
        }
        head.extend_from_slice(name.as_str().as_bytes());
        head.extend_from_slice(b": ");
        head.extend_from_slice(value.as_bytes());
        head.extend_from_slice(b"\r\n");
    }
    if !parts.headers.contains_key(header::DATE) {
        head.extend_from_slice(b"date: ");
        with_date(|d| head.extend_from_slice(d.as_bytes()));
        head.extend_from_slice(b"\r\n");
    }
    // How the body is framed (section 6 of RFC 9112): a known length, chunks (HTTP/1.1) or,
    // for an HTTP/1.0 client, the end of the connection.
    let exact = http_body::Body::size_hint(&body).exact();
    let mut keep_alive = keep_alive;
    let mut chunked = false;
    if !bodiless(parts.status) && !parts.headers.contains_key(header::CONTENT_LENGTH) {
        match exact {
            Some(n) => head.extend_from_slice(format!("content-length: {n}\r\n").as_bytes()),
            None if head_only => {}
            None if version == Version::HTTP_11 => {
                head.extend_from_slice(b"transfer-encoding: chunked\r\n");
                chunked = true;
            }
            None => keep_alive = false,
        }
    }
    if !keep_alive {
        head.extend_from_slice(b"connection: close\r\n");
    } else if version == Version::HTTP_10 {
        head.extend_from_slice(b"connection: keep-alive\r\n");
    }
    head.extend_from_slice(b"\r\n");

    if no_body {
        return timed(idle, stream.write_all(&head)).await;
    }
    if let Some(region) = region {
        // (Holding the head back with MSG_MORE to share a segment with the file measured
        // slower on loopback: pushes got delayed.)
        timed(idle, stream.write_all(&head)).await?;
        return send_file(stream, &region, idle).await;
    }
    let mut body = std::pin::pin!(body);
    let mut pending = head;
    while let Some(frame) = timed(idle, async { body.frame().await.transpose().map_err(io::Error::other) }).await? {
        let Ok(data) = frame.into_data() else { continue };
        if data.is_empty() {
            continue;
        }
        if chunked {
            pending.extend_from_slice(format!("{:x}\r\n", data.len()).as_bytes());
        }
        if pending.len() + data.len() <= 16 << 10 {
            pending.extend_from_slice(&data);
        } else {
            timed(idle, stream.write_all(&pending)).await?;
            pending.clear();
            timed(idle, stream.write_all(&data)).await?;
        }
        if chunked {
            pending.extend_from_slice(b"\r\n");
        }
    }
    if chunked {
        pending.extend_from_slice(b"0\r\n\r\n");
    }
    if !pending.is_empty() {
        timed(idle, stream.write_all(&pending)).await?;
    }
    if !keep_alive {
        let _ = stream.flush().await;
    }
    Ok(())
}

/// Fails with TimedOut when `f` takes longer than `limit`.
async fn timed<T>(limit: Duration, f: impl Future<Output = io::Result<T>>) -> io::Result<T> {
    tokio::time::timeout(limit, f).await.unwrap_or_else(|_| Err(io::ErrorKind::TimedOut.into()))
}

/// The region straight from the file to the socket with sendfile(2). A client that takes no
/// bytes for `idle` is dropped; a file that shrank under us ends the connection, since the
/// length was promised already.
async fn send_file(stream: &mut TcpStream, region: &FileRegion, idle: Duration) -> io::Result<()> {
    let file = &region.file;
    let mut offset = region.start;
    let end = region.start + region.len;
    let mut last_progress = Instant::now();
    while offset < end {
        let want = ((end - offset) as usize).min(1 << 30);
        let sent = stream.try_io(Interest::WRITABLE, || {
            rustix::fs::sendfile(stream.as_fd(), file.as_fd(), Some(&mut offset), want).map_err(io::Error::from)
        });
        match sent {
            Ok(0) => return Err(io::ErrorKind::UnexpectedEof.into()),
            Ok(_) => last_progress = Instant::now(),
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                let left = idle.saturating_sub(last_progress.elapsed());
                if tokio::time::timeout(left, stream.writable()).await.is_err() {
                    return Err(io::ErrorKind::TimedOut.into());
                }
            }
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn head(text: &str) -> Result<Option<Head>, Refusal> {
        parse(text.as_bytes())
    }

    #[test]
    fn heads_parse_or_are_refused_with_a_status() {
        let h = head("GET /a%20b?x=1 HTTP/1.1\r\nHost: x\r\nRange: bytes=0-1\r\n\r\nrest").expect("valid").expect("complete");
        assert_eq!(h.request.uri().path(), "/a%20b");
        assert_eq!(h.request.headers()[header::RANGE], "bytes=0-1");
        assert_eq!(h.len, "GET /a%20b?x=1 HTTP/1.1\r\nHost: x\r\nRange: bytes=0-1\r\n\r\n".len());
        assert!(wants_keep_alive(&h.request));
        assert!(head("GET / HTTP/1.1\r\nHost: x\r\n").expect("valid so far").is_none(), "incomplete");
        let close = head("GET / HTTP/1.1\r\nConnection: Close\r\n\r\n").expect("valid").expect("complete");
        assert!(!wants_keep_alive(&close.request));
        let old = head("GET / HTTP/1.0\r\n\r\n").expect("valid").expect("complete");
        assert!(!wants_keep_alive(&old.request));
        let kept = head("GET / HTTP/1.0\r\nConnection: keep-alive\r\n\r\n").expect("valid").expect("complete");
        assert!(wants_keep_alive(&kept.request));
        let status = |r: Result<Option<Head>, Refusal>| match r {
            Err(Refusal::Status(s)) => s,
            other => panic!("expected a refusal, got {:?}", other.map(|h| h.map(|h| h.len))),
        };
        assert_eq!(status(head("GET / HTTP/1.1\r\nTransfer-Encoding: chunked\r\n\r\n")), StatusCode::NOT_IMPLEMENTED);
        assert_eq!(status(head("GET / HTTP/1.1\r\nContent-Length: 1\r\nContent-Length: 2\r\n\r\n")), StatusCode::BAD_REQUEST);
        assert_eq!(status(head("GET / HTTP/1.1\r\nContent-Length: x\r\n\r\n")), StatusCode::BAD_REQUEST);
        assert_eq!(status(head("G\0T / HTTP/1.1\r\n\r\n")), StatusCode::BAD_REQUEST);
        let many: String = (0..MAX_HEADERS + 1).map(|i| format!("X-{i}: y\r\n")).collect();
        assert_eq!(status(head(&format!("GET / HTTP/1.1\r\n{many}\r\n"))), StatusCode::REQUEST_HEADER_FIELDS_TOO_LARGE);
        let with_body = head("GET / HTTP/1.1\r\nContent-Length: 5\r\n\r\nhello").expect("valid").expect("complete");
        assert_eq!(with_body.body_len, 5);
    }
}
