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

use crate::path::{Opened, Root};

use crate::range::{self, Ranges};

/// Largest multipart/byteranges body assembled in memory; over it the whole file is sent.
const MAX_MULTIPART_BYTES: u64 = 64 << 20;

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

fn plain(status: StatusCode, text: &'static str) -> Response<Body> {
    let mut r = Response::new(Body::from(text));
    *r.status_mut() = status;
    r.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static("text/plain; charset=utf-8"));
    r
}

pub fn not_found() -> Response<Body> {
    plain(StatusCode::NOT_FOUND, "not found\n")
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

/// The representation to send: a precompressed sibling (`file.br`, `file.gz`) the client
/// accepts, or the file itself. A range request always gets the identity representation, so a
/// range never addresses compressed bytes (section 14).
fn representation(opened: Opened, req: &HeaderMap, root: &Root) -> (Opened, Option<&'static str>) {
    if compressible(&opened.path) && !req.contains_key(header::RANGE) {
        for (coding, ext) in [("br", "br"), ("gzip", "gz")] {
            if !accepts(req, coding) {
                continue;
            }
            let Ok(rel) = opened.path.strip_prefix(root.path()) else { continue };
            let mut name = rel.as_os_str().to_owned();
            name.push(format!(".{ext}"));
            if let Some(sibling) = root.open_beneath(Path::new(&name)).filter(|o| o.meta.is_file()) {
                return (sibling, Some(coding));
            }
        }
    }
    (opened, None)
}

/// GET or HEAD of an opened file (its precompressed siblings are opened beneath `root` too).
pub async fn serve(opened: Opened, root: &Root, method: &Method, req: &HeaderMap, policy: &CachePolicy) -> Response<Body> {
    let path = opened.path.clone();
    let path = path.as_path();
    let (opened, coding) = representation(opened, req, root);
    let meta = &opened.meta;
    let len = meta.len();
    let tag = etag(meta);
    let modified = meta.modified().unwrap_or(SystemTime::UNIX_EPOCH);
    let last_modified = httpdate::fmt_http_date(modified);
    let mut headers = HeaderMap::new();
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
    set(&mut headers, header::LAST_MODIFIED, last_modified.clone());
    set(&mut headers, header::CACHE_CONTROL, cache_control(path, policy));
    fixed(&mut headers, header::ACCEPT_RANGES, "bytes");
    if compressible(path) {
        fixed(&mut headers, header::VARY, "Accept-Encoding");
    }
    if let Some(c) = coding {
        fixed(&mut headers, header::CONTENT_ENCODING, c);
    }

    // Section 13.2.2: If-None-Match, else If-Modified-Since.
    if let Some(inm) = header_str(req, header::IF_NONE_MATCH) {
        if weak_match(inm, &tag) {
            return with(StatusCode::NOT_MODIFIED, headers, Body::empty());
        }
    } else if let Some(ims) = header_str(req, header::IF_MODIFIED_SINCE).and_then(|v| httpdate::parse_http_date(v).ok()) {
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
        Some(v) => httpdate::parse_http_date(v).is_ok_and(|d| httpdate::fmt_http_date(d) == last_modified),
    });
    let ranges = range_header.map_or(Ranges::Full, |h| range::resolve(h, len));
    let head = method == Method::HEAD;
    match ranges {
        Ranges::Unsatisfiable => {
            set(&mut headers, header::CONTENT_RANGE, format!("bytes */{len}"));
            with(StatusCode::RANGE_NOT_SATISFIABLE, headers, Body::empty())
        }
        Ranges::Partial(r) if r.len() == 1 => {
            let r = r[0].clone();
            fixed(&mut headers, header::CONTENT_TYPE, content_type(path));
            set(&mut headers, header::CONTENT_RANGE, format!("bytes {}-{}/{len}", r.start, r.end - 1));
            set(&mut headers, header::CONTENT_LENGTH, (r.end - r.start).to_string());
            if head {
                return with(StatusCode::PARTIAL_CONTENT, headers, Body::empty());
            }
            file_response(StatusCode::PARTIAL_CONTENT, headers, opened.file, r.start, r.end - r.start)
        }
        Ranges::Partial(r) if r.iter().map(|x| x.end - x.start).sum::<u64>() <= MAX_MULTIPART_BYTES => {
            // Section 14.6: multipart/byteranges.
            // The entity tag never occurs inside the file's bytes' part headers, and is stable.
            let boundary = format!("surfcast-{}", tag.trim_matches('"'));
            let ctype = content_type(path);
            let parts: Vec<(String, std::ops::Range<u64>)> = r
                .iter()
                .map(|x| {
                    (
                        format!("--{boundary}\r\nContent-Type: {ctype}\r\nContent-Range: bytes {}-{}/{len}\r\n\r\n", x.start, x.end - 1),
                        x.clone(),
                    )
                })
                .collect();
            let file = opened.file;
            let assembled = tokio::task::spawn_blocking(move || -> std::io::Result<Vec<u8>> {
                let mut body = Vec::new();
                for (head, x) in parts {
                    body.extend_from_slice(head.as_bytes());
                    body.extend_from_slice(&read_range(&file, x.start, x.end - x.start)?);
                    body.extend_from_slice(b"\r\n");
                }
                Ok(body)
            })
            .await;
            let Ok(Ok(mut body)) = assembled else { return plain(StatusCode::INTERNAL_SERVER_ERROR, "read error\n") };
            body.extend_from_slice(format!("--{boundary}--\r\n").as_bytes());
            set(&mut headers, header::CONTENT_TYPE, format!("multipart/byteranges; boundary={boundary}"));
            set(&mut headers, header::CONTENT_LENGTH, body.len().to_string());
            with(StatusCode::PARTIAL_CONTENT, headers, if head { Body::empty() } else { Body::from(body) })
        }
        _ => {
            fixed(&mut headers, header::CONTENT_TYPE, content_type(path));
            set(&mut headers, header::CONTENT_LENGTH, len.to_string());
            if head {
                return with(StatusCode::OK, headers, Body::empty());
            }
            file_response(StatusCode::OK, headers, opened.file, 0, len)
        }
    }
}

fn with(status: StatusCode, headers: HeaderMap, body: Body) -> Response<Body> {
    let mut r = Response::new(body);
    *r.status_mut() = status;
    *r.headers_mut() = headers;
    r
}

/// A byte range of an open file, carried by a file response. The connection sends it with
/// sendfile(2), straight from the page cache to the socket, as nginx does; anything else that
/// consumes the response (the router tests, a middleware) reads it as an ordinary body.
#[derive(Debug, Clone)]
pub struct FileRegion {
    pub file: Arc<std::fs::File>,
    pub start: u64,
    pub len: u64,
}

/// `count` bytes of `file` from `start` (positional read: the handle may be shared).
fn read_range(file: &std::fs::File, start: u64, count: u64) -> std::io::Result<Vec<u8>> {
    use std::os::unix::fs::FileExt;
    let mut buf = vec![0u8; count as usize];
    file.read_exact_at(&mut buf, start)?;
    Ok(buf)
}

/// The body of a [`FileRegion`] read 64 KiB at a time. Reads happen where the body is polled:
/// from the page cache they take microseconds, less than a trip to a thread pool.
struct FileBody {
    region: FileRegion,
    sent: u64,
}

impl http_body::Body for FileBody {
    type Data = Bytes;
    type Error = std::io::Error;

    fn poll_frame(self: Pin<&mut Self>, _cx: &mut Context<'_>) -> Poll<Option<Result<Frame<Bytes>, std::io::Error>>> {
        let this = self.get_mut();
        let left = this.region.len - this.sent;
        if left == 0 {
            return Poll::Ready(None);
        }
        let n = left.min(64 << 10);
        Poll::Ready(Some(read_range(&this.region.file, this.region.start + this.sent, n).map(|buf| {
            this.sent += n;
            Frame::data(Bytes::from(buf))
        })))
    }

    fn is_end_stream(&self) -> bool {
        self.sent == self.region.len
    }

    fn size_hint(&self) -> SizeHint {
        SizeHint::with_exact(self.region.len - self.sent)
    }
}

/// A response whose body is `count` bytes of `file` from `start`, marked with its region.
fn file_response(status: StatusCode, headers: HeaderMap, file: std::fs::File, start: u64, count: u64) -> Response<Body> {
    let region = FileRegion { file: Arc::new(file), start, len: count };
    let mut r = with(status, headers, Body::new(FileBody { region: region.clone(), sent: 0 }));
    r.extensions_mut().insert(region);
    r
}
