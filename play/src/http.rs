//! A small blocking HTTP/1.1 client for `http://` URLs: one GET (optionally of a byte range)
//! per connection. Enough for the headless player against a surfcast server or any static host.

use std::io::{Read, Write};
use std::net::{TcpStream, ToSocketAddrs};
use std::time::Duration;

use thiserror::Error;

#[derive(Debug, Error, Clone, PartialEq)]
pub enum HttpError {
    #[error("{0}: not an http:// URL")]
    Url(String),
    #[error("{url}: {reason}")]
    Io { url: String, reason: String },
    #[error("{url}: HTTP {status}")]
    Status { url: String, status: u16 },
    #[error("{url}: malformed response ({reason})")]
    Malformed { url: String, reason: String },
}

/// `http://host[:port]/base/` split into the address and the path.
#[derive(Debug, Clone, PartialEq)]
pub struct BaseUrl {
    pub host: String,
    pub port: u16,
    pub path: String,
}

impl BaseUrl {
    pub fn parse(url: &str) -> Result<Self, HttpError> {
        let rest = url.strip_prefix("http://").ok_or_else(|| HttpError::Url(url.into()))?;
        let (authority, path) = rest.split_once('/').map_or((rest, "/".to_string()), |(a, p)| (a, format!("/{p}")));
        let (host, port) = match authority.rsplit_once(':') {
            Some((h, p)) => (h.to_string(), p.parse().map_err(|_| HttpError::Url(url.into()))?),
            None => (authority.to_string(), 80),
        };
        if host.is_empty() {
            return Err(HttpError::Url(url.into()));
        }
        let path = if path.ends_with('/') { path } else { format!("{path}/") };
        Ok(Self { host, port, path })
    }

    pub fn join(&self, rel: &str) -> String {
        format!("http://{}:{}{}{rel}", self.host, self.port, self.path)
    }
}

/// GET `rel` under `base`, bytes `start..end` (the whole file when `end` is `u64::MAX`).
pub fn get(base: &BaseUrl, rel: &str, start: u64, end: u64, timeout: Duration) -> Result<Vec<u8>, HttpError> {
    let url = base.join(rel);
    let io = |e: std::io::Error| HttpError::Io { url: url.clone(), reason: e.to_string() };
    let addr = (base.host.as_str(), base.port)
        .to_socket_addrs()
        .map_err(io)?
        .next()
        .ok_or_else(|| HttpError::Io { url: url.clone(), reason: "no address".into() })?;
    let mut s = TcpStream::connect_timeout(&addr, timeout).map_err(io)?;
    s.set_read_timeout(Some(timeout)).map_err(io)?;
    s.set_write_timeout(Some(timeout)).map_err(io)?;
    let range = if end == u64::MAX { String::new() } else { format!("Range: bytes={start}-{}\r\n", end.saturating_sub(1)) };
    write!(s, "GET {}{rel} HTTP/1.1\r\nHost: {}:{}\r\n{range}Connection: close\r\n\r\n", base.path, base.host, base.port).map_err(io)?;
    let mut buf = Vec::new();
    s.read_to_end(&mut buf).map_err(io)?;
    let malformed = |reason: &str| HttpError::Malformed { url: url.clone(), reason: reason.into() };
    let split = buf.windows(4).position(|w| w == b"\r\n\r\n").ok_or_else(|| malformed("no end of header"))?;
    let head = std::str::from_utf8(&buf[..split]).map_err(|_| malformed("header is not UTF-8"))?;
    let status: u16 = head.split(' ').nth(1).and_then(|s| s.parse().ok()).ok_or_else(|| malformed("no status"))?;
    let expected = if end == u64::MAX { 200 } else { 206 };
    if status != expected {
        return Err(HttpError::Status { url, status });
    }
    let body = buf[split + 4..].to_vec();
    let length = head.lines().find_map(|l| {
        l.split_once(':').filter(|(k, _)| k.trim().eq_ignore_ascii_case("content-length")).and_then(|(_, v)| v.trim().parse::<usize>().ok())
    });
    if length.is_some_and(|n| n != body.len()) {
        return Err(malformed("body shorter than its Content-Length"));
    }
    if end != u64::MAX && body.len() as u64 != end - start {
        return Err(malformed("range of the wrong length"));
    }
    Ok(body)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base_urls_parse_and_join() {
        let b = BaseUrl::parse("http://127.0.0.1:8080/characters/dan").expect("valid");
        assert_eq!((b.host.as_str(), b.port, b.path.as_str()), ("127.0.0.1", 8080, "/characters/dan/"));
        assert_eq!(b.join("manifest.bin"), "http://127.0.0.1:8080/characters/dan/manifest.bin");
        assert_eq!(BaseUrl::parse("http://example.test").expect("valid").port, 80);
        assert!(BaseUrl::parse("https://x/").is_err());
        assert!(BaseUrl::parse("http://:80/").is_err());
        assert!(BaseUrl::parse("http://x:notaport/").is_err());
    }
}
