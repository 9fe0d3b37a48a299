//! Plain HTTP/1.1 connections, served here rather than by hyper so that a file's bytes go from
//! the page cache to the socket with sendfile(2), never copied through the process. Over TLS
//! the bytes must pass through rustls anyway, and hyper serves those connections.
//!
//! Only the plainest requests are answered here: GET or HEAD, HTTP/1.1, no body (neither
//! Content-Length nor Transfer-Encoding), no Expect or Upgrade, and `Connection` at most
//! `keep-alive` or `close`, which is every request a browser or a CDN sends for a site's files.
//! The first request that is anything else, a head that does not parse, or one that outgrows
//! the buffer, hands the connection to hyper with every byte read and not yet answered
//! ([`Rewind`]); hyper then serves it to its end and answers errors as it always has. So request
//! framing, HTTP/1.0 and HTTP/2 with prior knowledge stay hyper's, and the service (the router
//! and its layers) is the same on both ways.
//!
//! Responses are framed by hyper's rules: the handler's Content-Length, else the body's exact
//! size, else chunked; none for HEAD, 204 and 304; a Date from a once-a-second cache; and
//! `connection: close` where the connection ends after it.
//!
//! Requests taken here are marked [`files::SendsFiles`], so a file's response carries its parts
//! ([`files::Sendable`]). They go in steps of [`files::READ_STEP`]. A step goes by sendfile
//! where the page cache holds the byte [`probe_at`] names (a one-byte read with RWF_NOWAIT):
//! its last, or where its last page is shared with the bytes after it, the last of the page
//! before. Any other step is read on the blocking pool, as [`files`] reads it, then written. So
//! the event loop waits on the disk only where the page cache holds a step's end but not a page
//! before it: a page evicted from it, or a range read before that began inside it. One probe, not
//! one at each end: each is a system call, about 4% of the CPU a 64 KiB range costs (profiled
//! under `bench server`'s plain HTTP/1.1 load).
//! Steps under [`SMALL_STEP`] are read from the page cache and written with the head in one
//! call: for a small file, sendfile's extra calls cost more than the copy. Where a file system
//! refuses sendfile, that step's rest and every later step are read instead.
//!
//! Limits, as for hyper's connections ([`crate::listen`]): a head must arrive within
//! `header_timeout` of the wait for it starting, a write that makes no progress for
//! `write_timeout` drops the connection, and at shutdown an idle connection closes at once and
//! a busy one after its response.

use std::io;
use std::pin::Pin;
use std::sync::atomic::{AtomicBool, Ordering};
use std::task::{Context, Poll};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use axum::body::Body;
use axum::http::response::Parts;
use axum::http::{HeaderMap, HeaderName, HeaderValue, Method, Request, Response, StatusCode, Uri, Version, header};
use bytes::{Buf, Bytes, BytesMut};
use http_body::SizeHint;
use http_body_util::BodyExt as _;
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, Interest, ReadBuf};
use tokio::net::TcpStream;
use tokio::sync::watch;
use tower::{Service as _, ServiceExt as _};

use crate::ServerLimits;
use crate::files::{self, Part, READ_STEP, Sendable};

/// Most header fields in a request (hyper's limit).
const MAX_HEADERS: usize = 100;

/// File steps up to this size are copied and written with what precedes them in one call.
pub(crate) const SMALL_STEP: u64 = 16 << 10;

/// How a connection served here ended.
#[derive(Debug)]
pub(crate) enum Ended {
    /// Closed: by the client, after `connection: close`, at shutdown or a timeout.
    Closed,
    /// A request for hyper: the connection, with the bytes read from it and not yet answered.
    Hyper(Rewind<TcpStream>),
}

/// Serves `stream` until it closes or a request is hyper's ([`Ended::Hyper`]). An error is an
/// IO error of the connection, which is then dropped.
pub(crate) async fn serve(
    mut stream: TcpStream,
    mut service: crate::Service,
    limits: &ServerLimits,
    mut stop: watch::Receiver<bool>,
) -> io::Result<Ended> {
    let max_head = limits.max_header_bytes.max(8192);
    let mut buf = BytesMut::with_capacity(8192);
    if *stop.borrow() {
        return Ok(Ended::Closed);
    }
    // The shutdown's one change, waited for across requests: the wait is registered once per
    // connection, not once per request.
    let mut stopping = std::pin::pin!(stop.changed());
    loop {
        let deadline = tokio::time::Instant::now() + limits.header_timeout;
        // Bytes of the buffer searched for a head's end, and its length at the last parse.
        let (mut searched, mut parsed) = (0, 0);
        let (request, used, close) = loop {
            if !buf.is_empty() && worth_parsing(&buf, &mut searched, &mut parsed, max_head) {
                match parse(&buf) {
                    Parsed::Request(request, used, close) => break (request, used, close),
                    Parsed::Partial if buf.len() < max_head => {}
                    Parsed::Partial | Parsed::Hyper => return Ok(Ended::Hyper(Rewind::new(buf.freeze(), stream))),
                }
            }
            buf.reserve(4096);
            let read = tokio::select! {
                // Idle at shutdown (or the server gone): close, before reading another request.
                biased;
                _ = &mut stopping, if buf.is_empty() => return Ok(Ended::Closed),
                read = tokio::time::timeout_at(deadline, stream.read_buf(&mut buf)) => read,
            };
            match read {
                Err(_) | Ok(Ok(0)) => return Ok(Ended::Closed),
                Ok(Ok(_)) => {}
                Ok(Err(e)) => return Err(e),
            }
        };
        buf.advance(used);
        let method = request.method().clone();
        // The connection's own service, readied and called: no clone of it per request.
        let response = match service.ready().await {
            Ok(ready) => ready.call(*request).await,
            Err(never) => match never {},
        }
        .unwrap_or_else(|never| match never {});
        let keep = !close && !has_token(response.headers(), "close");
        respond(&stream, response, &method, keep, limits.write_timeout).await?;
        if !keep {
            return Ok(Ended::Closed);
        }
    }
}

/// Whether to parse the buffer now: where its new bytes end a head (an empty line), where it
/// has doubled since the last parse (so bytes that are no request are refused soon, as hyper
/// refuses them), or where it is full. A head that comes a byte at a time is then parsed a
/// logarithmic number of times, not once a byte.
fn worth_parsing(buf: &[u8], searched: &mut usize, parsed: &mut usize, max_head: usize) -> bool {
    let fresh = &buf[searched.saturating_sub(2)..];
    *searched = buf.len();
    let ends = fresh.windows(2).any(|w| w == b"\n\n") || fresh.windows(3).any(|w| w == b"\n\r\n");
    let worth = ends || buf.len() >= (*parsed * 2).max(1) || buf.len() >= max_head;
    if worth {
        *parsed = buf.len();
    }
    worth
}

/// What the buffer holds.
enum Parsed {
    /// A request answered here, the bytes its head took, and whether it asked to close.
    Request(Box<Request<Body>>, usize, bool),
    /// The start of a head.
    Partial,
    /// A request (or bytes) for hyper.
    Hyper,
}

fn parse(buf: &[u8]) -> Parsed {
    let mut fields = [httparse::EMPTY_HEADER; MAX_HEADERS];
    let mut head = httparse::Request::new(&mut fields);
    let used = match head.parse(buf) {
        Ok(httparse::Status::Complete(n)) => n,
        Ok(httparse::Status::Partial) => return Parsed::Partial,
        Err(_) => return Parsed::Hyper,
    };
    let method = match head.method {
        Some("GET") => Method::GET,
        Some("HEAD") => Method::HEAD,
        _ => return Parsed::Hyper,
    };
    let Some(Ok(uri)) = head.path.map(str::parse::<Uri>) else { return Parsed::Hyper };
    if head.version != Some(1) {
        return Parsed::Hyper;
    }
    let mut headers = HeaderMap::with_capacity(head.headers.len());
    let mut close = false;
    for field in head.headers.iter() {
        let (Ok(name), Ok(value)) = (HeaderName::from_bytes(field.name.as_bytes()), HeaderValue::from_bytes(field.value)) else {
            return Parsed::Hyper;
        };
        if [header::CONTENT_LENGTH, header::TRANSFER_ENCODING, header::EXPECT, header::UPGRADE].contains(&name) {
            return Parsed::Hyper;
        }
        if name == header::CONNECTION {
            let Some(tokens) = value.to_str().ok() else { return Parsed::Hyper };
            for token in tokens.split(',').map(str::trim).filter(|t| !t.is_empty()) {
                if token.eq_ignore_ascii_case("close") {
                    close = true;
                } else if !token.eq_ignore_ascii_case("keep-alive") {
                    return Parsed::Hyper;
                }
            }
        }
        headers.append(name, value);
    }
    let mut request = Request::new(Body::empty());
    *request.method_mut() = method;
    *request.uri_mut() = uri;
    *request.version_mut() = Version::HTTP_11;
    *request.headers_mut() = headers;
    request.extensions_mut().insert(files::SendsFiles);
    Parsed::Request(Box::new(request), used, close)
}

/// Whether a `Connection` field of `headers` holds `token`.
fn has_token(headers: &HeaderMap, token: &str) -> bool {
    headers
        .get_all(header::CONNECTION)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .any(|v| v.split(',').any(|t| t.trim().eq_ignore_ascii_case(token)))
}

/// How a response's body is delimited.
#[derive(Debug, PartialEq)]
enum Framing {
    None,
    Length(u64),
    Chunked,
}

/// The response's head as sent, and how its body goes.
fn encode_head(parts: &Parts, method: &Method, hint: &SizeHint, keep: bool) -> (Vec<u8>, Framing) {
    let status = parts.status;
    let mut out = Vec::with_capacity(96 + parts.headers.len() * 48);
    out.extend_from_slice(b"HTTP/1.1 ");
    out.extend_from_slice(status.as_str().as_bytes());
    out.push(b' ');
    out.extend_from_slice(status.canonical_reason().unwrap_or("").as_bytes());
    out.extend_from_slice(b"\r\n");
    let line = |out: &mut Vec<u8>, name: &str, value: &[u8]| {
        out.extend_from_slice(name.as_bytes());
        out.extend_from_slice(b": ");
        out.extend_from_slice(value);
        out.extend_from_slice(b"\r\n");
    };
    let (mut length, mut dated, mut connection) = (None, false, false);
    for (name, value) in &parts.headers {
        if name == header::CONTENT_LENGTH {
            length = value.to_str().ok().and_then(|v| v.parse::<u64>().ok());
        }
        dated |= name == header::DATE;
        connection |= name == header::CONNECTION;
        line(&mut out, name.as_str(), value.as_bytes());
    }
    // RFC 9110 sections 6.4.1 and 8.6: no body for HEAD, 1xx, 204 and 304, and no length for
    // the last three.
    let may_length = !(status.is_informational() || status == StatusCode::NO_CONTENT || status == StatusCode::NOT_MODIFIED);
    let may_body = may_length && method != Method::HEAD;
    let framing = match (length, hint.exact()) {
        (Some(n), _) => Framing::Length(n),
        (None, Some(n)) => {
            if may_length && (n > 0 || may_body) {
                line(&mut out, "content-length", n.to_string().as_bytes());
            }
            Framing::Length(n)
        }
        (None, None) if may_body => {
            line(&mut out, "transfer-encoding", b"chunked");
            Framing::Chunked
        }
        (None, None) => Framing::None,
    };
    if !keep && !connection {
        line(&mut out, "connection", b"close");
    }
    if !dated {
        DATE.with_borrow_mut(|(at, text)| {
            let now = SystemTime::now();
            let secs = now.duration_since(UNIX_EPOCH).map_or(0, |d| d.as_secs());
            if *at != secs || text.is_empty() {
                *at = secs;
                *text = httpdate::fmt_http_date(now);
            }
            line(&mut out, "date", text.as_bytes());
        });
    }
    out.extend_from_slice(b"\r\n");
    (out, if may_body { framing } else { Framing::None })
}

thread_local! {
    /// The Date header's value and the second it was made for (each loop is one thread).
    static DATE: std::cell::RefCell<(u64, String)> = const { std::cell::RefCell::new((0, String::new())) };
}

async fn respond(stream: &TcpStream, response: Response<Body>, method: &Method, keep: bool, limit: Duration) -> io::Result<()> {
    let (mut parts, body) = response.into_parts();
    let (head, framing) = encode_head(&parts, method, &http_body::Body::size_hint(&body), keep);
    match framing {
        Framing::None => write_all(stream, [&head], limit).await,
        Framing::Length(n) => match parts.extensions.remove::<Sendable>() {
            Some(sendable) => send_parts(stream, head, sendable, n, limit).await,
            None => copy_body(stream, head, body, Some(n), limit).await,
        },
        Framing::Chunked => copy_body(stream, head, body, None, limit).await,
    }
}

/// The head, then a file response's parts: file steps by sendfile where cached (see the module
/// doc), bytes in between written with what precedes the next step. The head goes in a call
/// of its own before sendfile: holding it back to go with the file's bytes (MSG_MORE, or
/// TCP_CORK as nginx's `tcp_nopush`) cost 1.7 times the CPU per 64 KiB range on loopback.
async fn send_parts(stream: &TcpStream, head: Vec<u8>, sendable: Sendable, len: u64, limit: Duration) -> io::Result<()> {
    let Sendable { file, parts } = sendable;
    if files::parts_len(&parts) != len {
        return Err(io::Error::other("a file body's parts differ from its Content-Length"));
    }
    let mut pending = head;
    for part in parts {
        let (mut at, end) = match part {
            Part::Bytes(b) => {
                pending.extend_from_slice(&b);
                continue;
            }
            Part::File { start, len } => (start, start + len),
        };
        while at < end {
            let n = (end - at).min(READ_STEP);
            if n <= SMALL_STEP
                && let Some(read) = files::read_cached(&file, at, n).filter(|r| r.as_ref().len() as u64 == n)
            {
                pending.extend_from_slice(read.as_ref());
            } else if SENDFILE.load(Ordering::Relaxed) && files::cached_at(&file, probe_at(at, n)) {
                write_all(stream, [&pending], limit).await?;
                pending.clear();
                let sent = send_file(stream, &file, at, n, limit).await?;
                if sent < n {
                    // Refused for this file system: this step's rest, and every later step, read.
                    SENDFILE.store(false, Ordering::Relaxed);
                    let (f, from) = (file.clone(), at + sent);
                    let read =
                        tokio::task::spawn_blocking(move || files::read_range(&f, from, n - sent)).await.map_err(io::Error::other)??;
                    write_all(stream, [read.as_ref()], limit).await?;
                }
            } else {
                let f = file.clone();
                let read = tokio::task::spawn_blocking(move || files::read_range(&f, at, n)).await.map_err(io::Error::other)??;
                write_all(stream, [&pending, read.as_ref()], limit).await?;
                pending.clear();
            }
            at += n;
        }
    }
    write_all(stream, [&pending], limit).await
}

/// The head and a body read frame by frame (bytes in memory, or a file read on the blocking
/// pool): `len` bytes exactly, or chunked where `len` is None.
async fn copy_body(stream: &TcpStream, head: Vec<u8>, mut body: Body, len: Option<u64>, limit: Duration) -> io::Result<()> {
    let mut pending = head;
    let mut sent = 0u64;
    while let Some(frame) = body.frame().await {
        let Ok(data) = frame.map_err(io::Error::other)?.into_data() else { continue };
        if data.is_empty() {
            continue;
        }
        sent += data.len() as u64;
        if len.is_some_and(|len| sent > len) {
            return Err(io::Error::other("a body longer than its Content-Length"));
        }
        if len.is_none() {
            pending.extend_from_slice(format!("{:x}\r\n", data.len()).as_bytes());
        }
        if data.len() as u64 <= SMALL_STEP {
            pending.extend_from_slice(&data);
        } else {
            write_all(stream, [&pending, &data], limit).await?;
            pending.clear();
        }
        if len.is_none() {
            pending.extend_from_slice(b"\r\n");
        }
    }
    match len {
        None => pending.extend_from_slice(b"0\r\n\r\n"),
        Some(len) if sent != len => return Err(io::Error::other("a body shorter than its Content-Length")),
        Some(_) => {}
    }
    write_all(stream, [&pending], limit).await
}

/// The byte of the step of `n` bytes from `at` whose residency in the page cache stands for
/// the step's (see the module doc): the step's last byte, or where the step ends inside a page,
/// the last byte of the page before that one, if it is in the step. Ranges are read forward (the
/// player's chunks in playing order, the kernel's readahead after them), so a step the cache
/// holds in part most often lacks its end; and a step's last page is also the first of what
/// follows it in the file, which may have been read on its own.
fn probe_at(at: u64, n: u64) -> u64 {
    let end = at + n;
    let last_page = end - end % PAGE;
    if last_page < end && last_page > at { last_page - 1 } else { end - 1 }
}

/// The page cache's unit, as far as [`probe_at`] is concerned (the smallest page Linux uses).
const PAGE: u64 = 4096;

/// Writes `pieces` in order, in one call where the socket takes them all.
async fn write_all<const N: usize>(stream: &TcpStream, pieces: [&[u8]; N], limit: Duration) -> io::Result<()> {
    let mut done = 0usize;
    let total: usize = pieces.iter().map(|p| p.len()).sum();
    while done < total {
        // The pieces' bytes from `done` on.
        let mut slices = [io::IoSlice::new(&[]); N];
        let (mut skip, mut k) = (done, 0);
        for p in pieces {
            let from = skip.min(p.len());
            skip -= from;
            if from < p.len() {
                slices[k] = io::IoSlice::new(&p[from..]);
                k += 1;
            }
        }
        match stream.try_write_vectored(&slices[..k]) {
            Ok(n) => done += n,
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => writable(stream, limit).await?,
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

/// Whether sendfile works here (cleared the first time a file system refuses it).
static SENDFILE: AtomicBool = AtomicBool::new(true);

/// `n` bytes of `file` from `at`, page cache to socket: the bytes sent, fewer than `n` where
/// the file's file system refuses sendfile (the caller sends the rest another way).
async fn send_file(stream: &TcpStream, file: &std::fs::File, mut at: u64, n: u64, limit: Duration) -> io::Result<u64> {
    use rustix::io::Errno;
    let (start, end) = (at, at + n);
    while at < end {
        let left = (end - at) as usize;
        let mut refused = false;
        let sent = stream.try_io(Interest::WRITABLE, || match rustix::fs::sendfile(stream, file, Some(&mut at), left) {
            // No splicing from this file system, or (ESPIPE) a file without positions.
            Err(e) if [Errno::INVAL, Errno::NOSYS, Errno::OPNOTSUPP, Errno::SPIPE].contains(&e) => {
                refused = true;
                Ok(0)
            }
            other => other.map_err(io::Error::from),
        });
        match sent {
            Ok(0) if refused => return Ok(at - start),
            Ok(0) => return Err(io::Error::new(io::ErrorKind::UnexpectedEof, "the file ended before its announced length")),
            Ok(_) => {}
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => writable(stream, limit).await?,
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

/// Waits until the socket takes more, for at most `limit`.
async fn writable(stream: &TcpStream, limit: Duration) -> io::Result<()> {
    tokio::time::timeout(limit, stream.writable()).await.map_err(|_| io::Error::from(io::ErrorKind::TimedOut))?
}

/// A connection whose first reads return bytes already read from it.
#[derive(Debug)]
pub(crate) struct Rewind<T> {
    prefix: Bytes,
    inner: T,
}

impl<T> Rewind<T> {
    pub(crate) fn new(prefix: Bytes, inner: T) -> Self {
        Self { prefix, inner }
    }
}

impl<T: AsyncRead + Unpin> AsyncRead for Rewind<T> {
    fn poll_read(self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &mut ReadBuf<'_>) -> Poll<io::Result<()>> {
        let this = self.get_mut();
        if this.prefix.is_empty() {
            return Pin::new(&mut this.inner).poll_read(cx, buf);
        }
        let n = this.prefix.len().min(buf.remaining());
        buf.put_slice(&this.prefix[..n]);
        this.prefix.advance(n);
        Poll::Ready(Ok(()))
    }
}

impl<T: AsyncWrite + Unpin> AsyncWrite for Rewind<T> {
    fn poll_write(self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &[u8]) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.get_mut().inner).poll_write(cx, buf)
    }

    fn poll_write_vectored(self: Pin<&mut Self>, cx: &mut Context<'_>, bufs: &[io::IoSlice<'_>]) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.get_mut().inner).poll_write_vectored(cx, bufs)
    }

    fn is_write_vectored(&self) -> bool {
        self.inner.is_write_vectored()
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.get_mut().inner).poll_flush(cx)
    }

    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.get_mut().inner).poll_shutdown(cx)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parsed(raw: &str) -> Parsed {
        parse(raw.as_bytes())
    }

    #[test]
    fn only_plain_requests_are_taken() {
        let Parsed::Request(req, used, close) = parsed("GET /a?b HTTP/1.1\r\nHost: t\r\nRange: bytes=0-1\r\n\r\nGET") else {
            panic!("a plain GET is answered here")
        };
        assert_eq!((req.uri().path(), req.uri().query(), used, close), ("/a", Some("b"), 48, false));
        assert_eq!(req.headers().get(header::RANGE).map(|v| v.as_bytes()), Some(&b"bytes=0-1"[..]));
        assert!(matches!(parsed("HEAD / HTTP/1.1\r\nHost: t\r\nConnection: Keep-Alive, close\r\n\r\n"), Parsed::Request(_, _, true)));
        assert!(matches!(parsed("GET / HTTP/1.1\r\nHost: t\r\n"), Parsed::Partial));
        for raw in [
            "GET / HTTP/1.0\r\n\r\n",
            "POST / HTTP/1.1\r\nHost: t\r\n\r\n",
            "GET / HTTP/1.1\r\nHost: t\r\nContent-Length: 0\r\n\r\n",
            "GET / HTTP/1.1\r\nHost: t\r\nTransfer-Encoding: chunked\r\n\r\n",
            "GET / HTTP/1.1\r\nHost: t\r\nConnection: upgrade\r\nUpgrade: h2c\r\n\r\n",
            "GET / HTTP/1.1\r\nHost: t\r\nExpect: 100-continue\r\n\r\n",
            "PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n",
            "GARBAGE\r\n\r\n",
        ] {
            assert!(matches!(parsed(raw), Parsed::Hyper), "{raw:?} goes to hyper");
        }
    }

    #[tokio::test]
    async fn a_file_that_refuses_sendfile_is_reported_not_failed() {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.expect("bind");
        let client = TcpStream::connect(listener.local_addr().expect("addr")).await.expect("connect");
        let (_server, _) = listener.accept().await.expect("accept");
        // A pipe has no positions to send from: the kernel refuses it (ESPIPE).
        let (reader, mut writer) = std::io::pipe().expect("pipe");
        std::io::Write::write_all(&mut writer, b"0123456789").expect("write");
        let pipe = std::fs::File::from(std::os::fd::OwnedFd::from(reader));
        let sent = send_file(&client, &pipe, 0, 10, Duration::from_secs(1)).await.expect("refusal is no error");
        assert_eq!(sent, 0);
        let dir = tempfile::tempdir().expect("tmp");
        std::fs::write(dir.path().join("f"), b"0123456789").expect("write");
        let file = std::fs::File::open(dir.path().join("f")).expect("open");
        assert_eq!(send_file(&client, &file, 2, 8, Duration::from_secs(1)).await.expect("sent"), 8);
    }

    #[test]
    fn a_step_is_judged_by_its_last_page_of_its_own() {
        // Ending on a page boundary: its last byte.
        assert_eq!(probe_at(4096, 8192), 12287);
        // Ending inside a page that what follows shares: the last byte of the page before.
        assert_eq!(probe_at(100, 65536), 65535);
        assert_eq!(probe_at(5000, 4000), 8191);
        // Inside one page, or ending just past its first page boundary: its last byte, or the
        // last of the page it starts in.
        assert_eq!(probe_at(10, 20), 29);
        assert_eq!(probe_at(4000, 200), 4095);
        assert_eq!(probe_at(4096, 100), 4195);
    }

    #[test]
    fn a_head_coming_a_byte_at_a_time_is_parsed_a_few_times() {
        let head = b"GET /a HTTP/1.1\r\nHost: t\r\nRange: bytes=0-1\r\n\r\n";
        let (mut searched, mut parsed, mut parses) = (0, 0, Vec::new());
        for n in 1..=head.len() {
            if worth_parsing(&head[..n], &mut searched, &mut parsed, 16384) {
                parses.push(n);
            }
        }
        // At 1, 2, 4, 8, 16 and 32 bytes, and where the head ends.
        assert_eq!(parses, [1, 2, 4, 8, 16, 32, head.len()]);
        assert!(matches!(parse(head), Parsed::Request(..)));
        let (mut searched, mut parsed) = (0, 0);
        assert!(worth_parsing(b"GET / HTTP/1.1\n\n", &mut searched, &mut parsed, 16384), "bare line feeds end a head too");
        assert!(worth_parsing(&[b'x'; 100], &mut 99, &mut 99, 100), "a full buffer is parsed");
    }

    fn head(status: StatusCode, headers: &[(&str, &str)], method: Method, hint: SizeHint, keep: bool) -> (String, Framing) {
        let mut r = Response::new(());
        *r.status_mut() = status;
        for (k, v) in headers {
            r.headers_mut().append(HeaderName::from_bytes(k.as_bytes()).expect("name"), HeaderValue::from_str(v).expect("value"));
        }
        let (parts, ()) = r.into_parts();
        let (bytes, framing) = encode_head(&parts, &method, &hint, keep);
        (String::from_utf8(bytes).expect("text"), framing)
    }

    #[test]
    fn responses_are_framed_as_hyper_frames_them() {
        let (text, framing) = head(StatusCode::PARTIAL_CONTENT, &[("content-length", "10")], Method::GET, SizeHint::with_exact(10), true);
        assert!(text.starts_with("HTTP/1.1 206 Partial Content\r\ncontent-length: 10\r\ndate: "), "{text}");
        assert!(text.ends_with(" GMT\r\n\r\n"), "{text}");
        assert_eq!(framing, Framing::Length(10));
        let (text, framing) = head(StatusCode::OK, &[], Method::GET, SizeHint::with_exact(3), false);
        assert!(text.contains("content-length: 3\r\nconnection: close\r\n"), "{text}");
        assert_eq!(framing, Framing::Length(3));
        let (text, framing) = head(StatusCode::OK, &[], Method::GET, SizeHint::new(), true);
        assert!(text.contains("transfer-encoding: chunked\r\n"), "{text}");
        assert_eq!(framing, Framing::Chunked);
        let (text, framing) = head(StatusCode::OK, &[("content-length", "5")], Method::HEAD, SizeHint::with_exact(0), true);
        assert!(text.contains("content-length: 5\r\n"), "HEAD announces the length: {text}");
        assert_eq!(framing, Framing::None);
        let (text, framing) = head(StatusCode::NOT_MODIFIED, &[], Method::GET, SizeHint::with_exact(0), true);
        assert!(!text.contains("content-length"), "{text}");
        assert_eq!(framing, Framing::None);
    }
}
