//! Serving a file: validators (RFC 9110 section 13), ranges (section 14), HEAD, content types
//! and cache lifetimes.

use std::path::Path;
use std::time::{SystemTime, UNIX_EPOCH};

use axum::body::Body;
use axum::http::{HeaderMap, HeaderValue, Method, Response, StatusCode, header};
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};

use bytes::Bytes;
use http_body::{Frame, SizeHint};

use crate::path::{Lookup, Opened, Root, WouldBlock};

use crate::range::{self, Ranges};

/// A strong entity tag (section 8.8.3) from the file's identity: size, modification time and
/// inode change whenever bake replaces a file, and content-hashed files never change in place.
pub fn etag(meta: &std::fs::Metadata) -> String {
    let mtime = meta.modified().ok().and_then(|t| t.duration_since(UNIX_EPOCH).ok()).map_or(0, |d| d.as_nanos());
    #[cfg(unix)]
    let ino = std::os::unix::fs::MetadataExt::ino(meta);
    #[cfg(not(unix))]
    let ino = 0u64;
    format!("\"{:x}-{mtime:x}-{ino:x}\"", meta.len())
}

pub fn content_type(path: &Path) -> &'static str {
    match path.extension().and_then(|e| e.to_str()).unwrap_or("") {
        "html" => "text/html; charset=utf-8",
        "js" | "mjs" => "text/javascript; charset=utf-8",
        "css" => "text/css; charset=utf-8",
        "json" => "application/json",
        "wasm" => "application/wasm",
        "xml" => "application/xml",
        "png" => "image/png",
        "jpg" | "jpeg" => "image/jpeg",
        "svg" => "image/svg+xml",
        "txt" | "md" => "text/plain; charset=utf-8",
        _ => "application/octet-stream",
    }
}

/// True for `name.<16 hex digits>.ext`: content-addressed, so cacheable for ever.
pub fn is_content_addressed(path: &Path) -> bool {
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
    let parts: Vec<&str> = name.split('.').collect();
    parts.len() >= 3 && parts[parts.len() - 2].len() == 16 && parts[parts.len() - 2].bytes().all(|b| b.is_ascii_hexdigit())
}

#[derive(Debug, Clone)]
pub struct CachePolicy {
    /// max-age for content-addressed files (with `immutable`).
    pub immutable_max_age: u64,
    /// max-age for other files (0: revalidate every time).
    pub other_max_age: u64,
}

fn cache_control(path: &Path, policy: &CachePolicy) -> String {
    if is_content_addressed(path) {
        format!("public, max-age={}, immutable", policy.immutable_max_age)
    } else if policy.other_max_age == 0 {
        "no-cache".into()
    } else {
        format!("public, max-age={}", policy.other_max_age)
    }
}

/// Weak comparison of entity tags (section 8.8.3.2), for If-None-Match.
pub(crate) fn weak_match(list: &str, tag: &str) -> bool {
    let strip = |t: &str| t.trim().trim_start_matches("W/").to_string();
    list.split(',').any(|t| t.trim() == "*" || strip(t) == strip(tag))
}

fn header_str(h: &HeaderMap, name: header::HeaderName) -> Option<&str> {
    h.get(name).and_then(|v| v.to_str().ok())
}

/// A short plain-text answer: `message` and a newline.
pub(crate) fn plain(status: StatusCode, message: &str) -> Response<Body> {
    let mut r = Response::new(Body::from(format!("{message}\n")));
    *r.status_mut() = status;
    r.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static("text/plain; charset=utf-8"));
    r
}

pub fn not_found() -> Response<Body> {
    plain(StatusCode::NOT_FOUND, "not found")
}

/// Text-like types worth compressing; packs and JPEGs are compressed already.
fn compressible(path: &Path) -> bool {
    matches!(
        path.extension().and_then(|e| e.to_str()).unwrap_or(""),
        "html" | "js" | "mjs" | "css" | "json" | "wasm" | "xml" | "svg" | "txt" | "md"
    )
}

/// Whether Accept-Encoding (section 12.5.3) accepts `coding` (q > 0).
pub fn accepts(req: &HeaderMap, coding: &str) -> bool {
    header_str(req, header::ACCEPT_ENCODING).is_some_and(|v| {
        v.split(',').any(|item| {
            let mut parts = item.split(';');
            let name = parts.next().unwrap_or("").trim();
            let q = parts.find_map(|p| p.trim().strip_prefix("q=").and_then(|q| q.trim().parse::<f32>().ok())).unwrap_or(1.0);
            (name.eq_ignore_ascii_case(coding) || name == "*") && q > 0.0
        })
    })
}

/// The content codings to offer for `path`, most preferred first, each with its sibling's
/// extension: those the client accepts, for a compressible type, and none for a range request,
/// so that a range never addresses compressed bytes (section 14).
pub(crate) fn codings<'a>(path: &Path, req: &'a HeaderMap) -> impl Iterator<Item = (&'static str, &'static str)> + 'a {
    let offered = compressible(path) && !req.contains_key(header::RANGE);
    [("br", "br"), ("gzip", "gz")].into_iter().filter(move |(coding, _)| offered && accepts(req, coding))
}

/// The representation to send: a precompressed sibling (`file.br`, `file.gz`) of a coding
/// [`codings`] offers, or the file itself. Siblings open as `lookup` allows.
fn representation(opened: Opened, req: &HeaderMap, root: &Root, lookup: Lookup) -> Result<(Opened, Option<&'static str>), WouldBlock> {
    for (coding, ext) in codings(&opened.path, req) {
        let Ok(rel) = opened.path.strip_prefix(root.path()) else { continue };
        let mut name = rel.as_os_str().to_owned();
        name.push(format!(".{ext}"));
        if let Some(sibling) = root.open_beneath(Path::new(&name), lookup)?.filter(|o| o.meta.is_file()) {
            return Ok((sibling, Some(coding)));
        }
    }
    Ok((opened, None))
}

/// What [`open`] finds: the path asked for, the opened representation, its content coding.
pub type Found = (std::path::PathBuf, Opened, Option<&'static str>);

fn find(root: &Root, url_path: &str, req: &HeaderMap, lookup: Lookup) -> Result<Option<Found>, WouldBlock> {
    let Some(opened) = crate::path::open(root, url_path, lookup)? else { return Ok(None) };
    let path = opened.path.clone();
    let (opened, coding) = representation(opened, req, root, lookup)?;
    Ok(Some((path, opened, coding)))
}

/// The file a request path names and the representation to send. Opened here when the kernel
/// has every name cached (it cannot wait on the disk then), else on the blocking pool: a slow
/// disk or network filesystem never holds up the event loop. A FIFO, which could block for
/// ever, is refused by [`crate::path`] without blocking.
pub async fn open(root: &Arc<Root>, url_path: &str, req: &HeaderMap) -> Option<Found> {
    match find(root, url_path, req, Lookup::Cached) {
        Ok(found) => found,
        Err(WouldBlock) => {
            let (root, url_path, req) = (root.clone(), url_path.to_owned(), req.clone());
            tokio::task::spawn_blocking(move || find(&root, &url_path, &req, Lookup::Any).ok().flatten()).await.ok().flatten()
        }
    }
}

/// What a response is made of: the representation's length, validators and where its bytes
/// are read from.
#[derive(Debug)]
pub struct Entity {
    pub len: u64,
    /// Its strong entity tag, quoted.
    pub tag: String,
    /// Its modification time, where it has one (sent as Last-Modified).
    pub modified: Option<SystemTime>,
    pub source: Source,
}

/// Where a body's bytes come from.
#[derive(Debug)]
pub enum Source {
    /// A file of the site, read as the connection asks for it.
    File(std::fs::File),
    /// Bytes carried in the binary (the embedded player).
    Static(&'static [u8]),
}

impl Entity {
    /// A file opened by [`open`].
    pub fn file(opened: Opened) -> Self {
        let meta = &opened.meta;
        Self { len: meta.len(), tag: etag(meta), modified: meta.modified().ok(), source: Source::File(opened.file) }
    }
}

/// GET or HEAD of an entity: validators, ranges and the body, which for a file is read as it
/// is sent (never assembled in memory) and not at all for HEAD. `path` names the entity for its
/// content type and cache lifetime; `sends_files`: the request came on a connection that sends
/// a file's parts itself ([`SendsFiles`]), so the response carries them ([`Sendable`]).
pub fn serve(
    path: &Path,
    entity: Entity,
    coding: Option<&'static str>,
    method: &Method,
    req: &HeaderMap,
    policy: &CachePolicy,
    sends_files: bool,
) -> Response<Body> {
    let Entity { len, tag, modified, source } = entity;
    let last_modified = modified.map(httpdate::fmt_http_date);
    // Room for these fields and CORS's, so the map is not grown on the way.
    let mut headers = HeaderMap::with_capacity(16);
    // Values are moved into the map, not copied.
    let set = |h: &mut HeaderMap, k: header::HeaderName, v: String| {
        if let Ok(v) = HeaderValue::try_from(v) {
            h.insert(k, v);
        }
    };
    let fixed = |h: &mut HeaderMap, k: header::HeaderName, v: &'static str| {
        h.insert(k, HeaderValue::from_static(v));
    };
    set(&mut headers, header::ETAG, tag.clone());
    if let Some(lm) = &last_modified {
        set(&mut headers, header::LAST_MODIFIED, lm.clone());
    }
    set(&mut headers, header::CACHE_CONTROL, cache_control(path, policy));
    fixed(&mut headers, header::ACCEPT_RANGES, "bytes");
    if compressible(path) {
        fixed(&mut headers, header::VARY, "Accept-Encoding");
    }
    if let Some(c) = coding {
        fixed(&mut headers, header::CONTENT_ENCODING, c);
    }

    // Section 13.2.2: If-None-Match, else If-Modified-Since. A 304 carries the validators but
    // no Content-Length (section 8.6: it would be taken for the representation's length).
    if let Some(inm) = header_str(req, header::IF_NONE_MATCH) {
        if weak_match(inm, &tag) {
            return with(StatusCode::NOT_MODIFIED, headers, Body::empty());
        }
    } else if let Some(modified) = modified
        && let Some(ims) = header_str(req, header::IF_MODIFIED_SINCE).and_then(|v| httpdate::parse_http_date(v).ok())
    {
        // Dates have one-second resolution: compare at that resolution.
        let secs = |t: SystemTime| t.duration_since(UNIX_EPOCH).map_or(0, |d| d.as_secs());
        if secs(modified) <= secs(ims) {
            return with(StatusCode::NOT_MODIFIED, headers, Body::empty());
        }
    }

    // Section 13.1.5: If-Range with a strong match serves the range, otherwise the whole file.
    let range_header = header_str(req, header::RANGE).filter(|_| match header_str(req, header::IF_RANGE) {
        None => true,
        Some(v) if v.trim_start().starts_with('"') => v.trim() == tag,
        Some(v) => httpdate::parse_http_date(v).is_ok_and(|d| Some(httpdate::fmt_http_date(d)) == last_modified),
    });
    let ranges = range_header.map_or(Ranges::Full, |h| range::resolve(h, len));
    let head = method == Method::HEAD;
    let (status, parts) = match ranges {
        Ranges::Unsatisfiable => {
            set(&mut headers, header::CONTENT_RANGE, format!("bytes */{len}"));
            return with(StatusCode::RANGE_NOT_SATISFIABLE, headers, Body::empty());
        }
        Ranges::Partial(r) if r.len() == 1 => {
            let r = r[0].clone();
            fixed(&mut headers, header::CONTENT_TYPE, content_type(path));
            set(&mut headers, header::CONTENT_RANGE, format!("bytes {}-{}/{len}", r.start, r.end - 1));
            (StatusCode::PARTIAL_CONTENT, vec![Part::File { start: r.start, len: r.end - r.start }])
        }
        Ranges::Partial(r) => {
            // Section 14.6: multipart/byteranges, each part's header then its bytes. The
            // boundary comes from the entity tag, which is stable and is not the file's bytes.
            let boundary = format!("surfcast-{}", tag.trim_matches('"'));
            let ctype = content_type(path);
            let mut parts = Vec::with_capacity(r.len() * 2 + 1);
            for (i, x) in r.iter().enumerate() {
                let lead = if i == 0 { "" } else { "\r\n" };
                let head =
                    format!("{lead}--{boundary}\r\nContent-Type: {ctype}\r\nContent-Range: bytes {}-{}/{len}\r\n\r\n", x.start, x.end - 1);
                parts.push(Part::Bytes(Bytes::from(head)));
                parts.push(Part::File { start: x.start, len: x.end - x.start });
            }
            parts.push(Part::Bytes(Bytes::from(format!("\r\n--{boundary}--\r\n"))));
            set(&mut headers, header::CONTENT_TYPE, format!("multipart/byteranges; boundary={boundary}"));
            (StatusCode::PARTIAL_CONTENT, parts)
        }
        Ranges::Full => {
            fixed(&mut headers, header::CONTENT_TYPE, content_type(path));
            (StatusCode::OK, vec![Part::File { start: 0, len }])
        }
    };
    let body = FileBody::new(source, parts);
    set(&mut headers, header::CONTENT_LENGTH, body.left.to_string());
    if head {
        return with(status, headers, Body::empty());
    }
    let sendable = match &body.file {
        Held::File(file) if sends_files => Some(Sendable { file: file.clone(), parts: body.parts.iter().cloned().collect() }),
        _ => None,
    };
    let mut r = with(status, headers, Body::new(body));
    if let Some(sendable) = sendable {
        r.extensions_mut().insert(sendable);
    }
    r
}

/// Marks a request (in its extensions) that came on a connection that moves file bytes from the
/// page cache to its socket itself (plain HTTP/1.1, [`crate::h1`]): its file responses carry a
/// [`Sendable`]. Other connections' responses are spared making one.
#[derive(Debug, Clone, Copy)]
pub(crate) struct SendsFiles;

/// A file response's body as its parts, carried in the response's extensions beside the body
/// itself, for a request marked [`SendsFiles`]: the connection sends these and drops the body
/// unread.
#[derive(Debug, Clone)]
pub(crate) struct Sendable {
    pub file: Arc<std::fs::File>,
    pub parts: Vec<Part>,
}

fn with(status: StatusCode, headers: HeaderMap, body: Body) -> Response<Body> {
    let mut r = Response::new(body);
    *r.status_mut() = status;
    *r.headers_mut() = headers;
    r
}

/// Bytes read from a file per step of a body (and at most this much is held per response).
pub(crate) const READ_STEP: u64 = 64 << 10;

/// Most read buffers kept for reuse (32 MiB).
const POOL_MAX: usize = 512;

/// Read buffers of [`READ_STEP`] bytes, given back once the connection has sent them: under a
/// steady load nothing is allocated per request, and the resident size stays flat.
static POOL: std::sync::Mutex<Vec<Vec<u8>>> = std::sync::Mutex::new(Vec::new());

/// `len` bytes read into a pooled buffer, which goes back to the pool when dropped.
pub(crate) struct Pooled {
    buf: Vec<u8>,
    len: usize,
}

impl Pooled {
    fn take() -> Self {
        let buf = POOL.lock().ok().and_then(|mut p| p.pop()).unwrap_or_else(|| vec![0u8; READ_STEP as usize]);
        Self { buf, len: 0 }
    }
}

impl AsRef<[u8]> for Pooled {
    fn as_ref(&self) -> &[u8] {
        &self.buf[..self.len]
    }
}

impl Drop for Pooled {
    fn drop(&mut self) {
        let buf = std::mem::take(&mut self.buf);
        if let Ok(mut pool) = POOL.lock()
            && pool.len() < POOL_MAX
        {
            pool.push(buf);
        }
    }
}

/// What a body's file parts are read from.
enum Held {
    File(Arc<std::fs::File>),
    Static(&'static [u8]),
}

/// A piece of a response body: bytes made here, or a range of the file.
#[derive(Debug, Clone)]
pub(crate) enum Part {
    Bytes(Bytes),
    File { start: u64, len: u64 },
}

/// The bytes `parts` make together.
pub(crate) fn parts_len(parts: &[Part]) -> u64 {
    parts
        .iter()
        .map(|p| match p {
            Part::Bytes(b) => b.len() as u64,
            Part::File { len, .. } => *len,
        })
        .sum()
}

/// `count` bytes (at most [`READ_STEP`]) of `file` from `start` (positional read: the handle
/// may be shared). A file that shrank under us fails: its length was promised already.
pub(crate) fn read_range(file: &std::fs::File, start: u64, count: u64) -> std::io::Result<Pooled> {
    use std::os::unix::fs::FileExt;
    let mut p = Pooled::take();
    p.len = count as usize;
    file.read_exact_at(&mut p.buf[..p.len], start)?;
    Ok(p)
}

/// Whether preadv2's RWF_NOWAIT works here (cleared the first time it is refused).
static NOWAIT_READS: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(true);

/// A read of `buf.len()` bytes of `file` from `at` that does not wait on the disk (preadv2 with
/// RWF_NOWAIT): the bytes the page cache gave, None where it holds none of them now. Where such
/// reads are refused (this kernel or file system) it says None from then on.
fn nowait_read(file: &std::fs::File, buf: &mut [u8], at: u64) -> Option<usize> {
    use std::sync::atomic::Ordering;
    if !NOWAIT_READS.load(Ordering::Relaxed) {
        return None;
    }
    match rustix::io::preadv2(file, &mut [std::io::IoSliceMut::new(buf)], at, rustix::io::ReadWriteFlags::NOWAIT) {
        Ok(n) => Some(n),
        Err(e) if e == rustix::io::Errno::AGAIN => None,
        Err(_) => {
            // Not supported by this kernel or filesystem: every read goes to the pool.
            NOWAIT_READS.store(false, Ordering::Relaxed);
            None
        }
    }
}

/// Up to `count` bytes of `file` from `start` that the page cache holds now, read without
/// waiting on the disk; None when none are cached (or the file ends there) and the read belongs
/// on the blocking pool.
pub(crate) fn read_cached(file: &std::fs::File, start: u64, count: u64) -> Option<Pooled> {
    let mut p = Pooled::take();
    let want = count as usize;
    p.len = nowait_read(file, &mut p.buf[..want], start).filter(|&n| n > 0)?;
    Some(p)
}

/// Whether the page cache holds the byte of `file` at `at` now: a one-byte read without waiting
/// on the disk. False where it does not, past the end, and where such reads are refused.
pub(crate) fn cached_at(file: &std::fs::File, at: u64) -> bool {
    nowait_read(file, &mut [0u8; 1], at) == Some(1)
}

/// A response body of parts, the file's read [`READ_STEP`] at a time as the connection asks
/// for them: from the page cache where it holds them, else on the blocking pool, so the event
/// loop never waits on the disk; a client that reads slowly holds one step in memory, not the
/// response.
struct FileBody {
    file: Held,
    parts: std::collections::VecDeque<Part>,
    reading: Option<tokio::task::JoinHandle<std::io::Result<Pooled>>>,
    /// Bytes still to send.
    left: u64,
}

impl FileBody {
    fn new(source: Source, parts: Vec<Part>) -> Self {
        let file = match source {
            Source::File(f) => Held::File(Arc::new(f)),
            Source::Static(b) => Held::Static(b),
        };
        let left = parts_len(&parts);
        Self { file, parts: parts.into(), reading: None, left }
    }
}

impl http_body::Body for FileBody {
    type Data = Bytes;
    type Error = std::io::Error;

    fn poll_frame(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Option<Result<Frame<Bytes>, std::io::Error>>> {
        let this = self.get_mut();
        loop {
            if let Some(reading) = &mut this.reading {
                let read = std::task::ready!(Pin::new(reading).poll(cx));
                this.reading = None;
                let buf = read.map_err(std::io::Error::other).and_then(|r| r);
                return Poll::Ready(Some(buf.map(|buf| {
                    this.left -= buf.len as u64;
                    Frame::data(Bytes::from_owner(buf))
                })));
            }
            match this.parts.front_mut() {
                None => return Poll::Ready(None),
                Some(Part::Bytes(_)) => {
                    let Some(Part::Bytes(b)) = this.parts.pop_front() else { unreachable!("matched above") };
                    this.left -= b.len() as u64;
                    return Poll::Ready(Some(Ok(Frame::data(b))));
                }
                Some(Part::File { start, len }) => {
                    let file = match &this.file {
                        Held::File(file) => file,
                        Held::Static(bytes) => {
                            // Bytes in memory go in one frame: nothing waits on them.
                            let (at, n) = (*start as usize, *len as usize);
                            this.parts.pop_front();
                            this.left -= n as u64;
                            let Some(part) = bytes.get(at..at + n) else {
                                return Poll::Ready(Some(Err(std::io::Error::other("range past the embedded file"))));
                            };
                            return Poll::Ready(Some(Ok(Frame::data(Bytes::from_static(part)))));
                        }
                    };
                    let (at, n) = (*start, (*len).min(READ_STEP));
                    if n == 0 {
                        this.parts.pop_front();
                        continue;
                    }
                    let cached = read_cached(file, at, n);
                    let took = cached.as_ref().map_or(n, |b| b.len as u64);
                    *start += took;
                    *len -= took;
                    if *len == 0 {
                        this.parts.pop_front();
                    }
                    if let Some(buf) = cached {
                        this.left -= took;
                        return Poll::Ready(Some(Ok(Frame::data(Bytes::from_owner(buf)))));
                    }
                    let file = file.clone();
                    this.reading = Some(tokio::task::spawn_blocking(move || read_range(&file, at, n)));
                }
            }
        }
    }

    fn is_end_stream(&self) -> bool {
        self.left == 0 && self.reading.is_none()
    }

    fn size_hint(&self) -> SizeHint {
        SizeHint::with_exact(self.left)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_requests_that_send_files_get_their_parts() {
        let dir = tempfile::tempdir().expect("tmp");
        let path = dir.path().join("pack.0123456789abcdef.pack");
        std::fs::write(&path, [7u8; 1000]).expect("write");
        let policy = CachePolicy { immutable_max_age: 60, other_max_age: 0 };
        let mut range = HeaderMap::new();
        range.insert(header::RANGE, HeaderValue::from_static("bytes=10-19"));
        let respond = |method: Method, sends: bool| {
            let file = std::fs::File::open(&path).expect("open");
            let entity = Entity { len: 1000, tag: "\"t\"".into(), modified: None, source: Source::File(file) };
            serve(&path, entity, None, &method, &range, &policy, sends)
        };
        let sent = respond(Method::GET, true);
        let parts = &sent.extensions().get::<Sendable>().expect("the parts, for a connection that sends them").parts;
        assert!(matches!(parts[..], [Part::File { start: 10, len: 10 }]), "{parts:?}");
        assert!(respond(Method::GET, false).extensions().get::<Sendable>().is_none(), "read through the body elsewhere");
        assert!(respond(Method::HEAD, true).extensions().get::<Sendable>().is_none(), "HEAD sends no body");
    }
}
