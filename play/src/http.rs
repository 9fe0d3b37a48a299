//! The headless player's HTTP client: reqwest's blocking client over rustls. HTTPS with the
//! system's roots plus any given (`--cacert`), HTTP/2 where the server offers it by ALPN,
//! keep-alive (one pool of connections per session), redirects, chunked bodies, and gzip or
//! brotli where the server sends them.

use std::io::Read;
use std::path::PathBuf;
use std::time::Duration;

use thiserror::Error;

#[derive(Debug, Error, Clone, PartialEq)]
pub enum HttpError {
    #[error("{0}: not an http:// or https:// URL")]
    Url(String),
    #[error("{path}: {reason}")]
    Certificate { path: String, reason: String },
    #[error("{url}: {reason}")]
    Io { url: String, reason: String },
    #[error("{url}: HTTP {status}")]
    Status { url: String, status: u16 },
    #[error("{url}: malformed response ({reason})")]
    Malformed { url: String, reason: String },
}

/// A character's folder: an `http://` or `https://` URL, with a trailing `/`.
#[derive(Debug, Clone, PartialEq)]
pub struct BaseUrl(reqwest::Url);

impl BaseUrl {
    pub fn parse(url: &str) -> Result<Self, HttpError> {
        let bad = || HttpError::Url(url.into());
        let mut u = reqwest::Url::parse(url).map_err(|_| bad())?;
        if !matches!(u.scheme(), "http" | "https") || u.host_str().is_none_or(str::is_empty) {
            return Err(bad());
        }
        if !u.path().ends_with('/') {
            let path = format!("{}/", u.path());
            u.set_path(&path);
        }
        Ok(Self(u))
    }

    /// The URL of `rel` (a path relative to the folder).
    pub fn join(&self, rel: &str) -> String {
        self.0.join(rel).map_or_else(|_| format!("{}{rel}", self.0), String::from)
    }

    pub fn as_str(&self) -> &str {
        self.0.as_str()
    }
}

/// How the client connects.
#[derive(Debug, Clone)]
pub struct ClientOptions {
    /// Longest wait for a connection, and for a response (its head and body).
    pub timeout: Duration,
    /// PEM files of certificates to trust besides the system's roots (a test CA, a
    /// self-signed server).
    pub ca_certs: Vec<PathBuf>,
}

impl Default for ClientOptions {
    fn default() -> Self {
        Self { timeout: Duration::from_secs(10), ca_certs: Vec::new() }
    }
}

/// A blocking client with a connection pool; cheap to clone (the clones share the pool).
#[derive(Debug, Clone)]
pub struct Client {
    inner: reqwest::blocking::Client,
}

/// A response's body, read as it arrives.
#[derive(Debug)]
pub struct Body {
    url: String,
    inner: reqwest::blocking::Response,
    /// The bytes to skip and to keep, where the server answered a range with the whole file.
    skip: u64,
    left: Option<u64>,
    /// The protocol it came over: "HTTP/1.1" or "HTTP/2".
    pub version: &'static str,
}

impl Client {
    pub fn new(options: &ClientOptions) -> Result<Self, HttpError> {
        let mut b = reqwest::blocking::Client::builder()
            .connect_timeout(options.timeout)
            .timeout(options.timeout)
            .redirect(reqwest::redirect::Policy::limited(10))
            .user_agent(concat!("surfcast-play/", env!("CARGO_PKG_VERSION")));
        let mut extra = Vec::new();
        for path in &options.ca_certs {
            let cert_err = |reason: String| HttpError::Certificate { path: path.display().to_string(), reason };
            let pem = std::fs::read(path).map_err(|e| cert_err(e.to_string()))?;
            let certs = reqwest::Certificate::from_pem_bundle(&pem).map_err(|e| cert_err(e.to_string()))?;
            if certs.is_empty() {
                return Err(cert_err("no PEM certificate in it".into()));
            }
            extra.extend(certs);
        }
        if !extra.is_empty() {
            b = b.tls_certs_merge(extra);
        }
        let inner = b.build().map_err(|e| HttpError::Io { url: String::new(), reason: chain(&e) })?;
        Ok(Self { inner })
    }

    /// GET `url`, bytes `start..end` (the whole file when `end` is `u64::MAX`): the body to read.
    /// A server that ignores the range and sends the whole file is taken too (its bytes outside
    /// the range are skipped).
    pub fn get(&self, url: &str, start: u64, end: u64) -> Result<Body, HttpError> {
        let mut req = self.inner.get(url);
        let ranged = end != u64::MAX;
        if ranged {
            req = req.header(reqwest::header::RANGE, format!("bytes={start}-{}", end.saturating_sub(1)));
        }
        // The URL is named once, by the error; reqwest names it again in its message.
        let res = req.send().map_err(|e| HttpError::Io { url: url.into(), reason: chain(&e.without_url()) })?;
        let status = res.status().as_u16();
        let version = match res.version() {
            reqwest::Version::HTTP_2 => "HTTP/2",
            reqwest::Version::HTTP_3 => "HTTP/3",
            reqwest::Version::HTTP_10 => "HTTP/1.0",
            _ => "HTTP/1.1",
        };
        let (skip, left) = match (ranged, status) {
            (false, 200) => (0, None),
            (true, 206) => (0, Some(end - start)),
            (true, 200) => (start, Some(end - start)),
            _ => return Err(HttpError::Status { url: url.into(), status }),
        };
        if ranged && status == 206 {
            // The range answered must be the one asked for.
            let asked = format!("bytes {start}-{}/", end - 1);
            let got = res.headers().get(reqwest::header::CONTENT_RANGE).and_then(|v| v.to_str().ok()).unwrap_or("");
            if !got.starts_with(&asked) {
                return Err(HttpError::Malformed { url: url.into(), reason: format!("asked for {asked}..., got Content-Range {got:?}") });
            }
        }
        Ok(Body { url: url.into(), inner: res, skip, left, version })
    }
}

impl Body {
    /// The rest of the body, read whole.
    pub fn read_all(mut self) -> Result<Vec<u8>, HttpError> {
        let mut out = Vec::new();
        while let Some(part) = self.next_part()? {
            out.extend_from_slice(&part);
        }
        Ok(out)
    }

    /// The next bytes of the body as they arrive (None at its end). A body that ends before the
    /// range asked for is an error.
    pub fn next_part(&mut self) -> Result<Option<Vec<u8>>, HttpError> {
        let mut buf = vec![0u8; 64 << 10];
        loop {
            if self.left == Some(0) {
                return Ok(None);
            }
            let n = self.inner.read(&mut buf).map_err(|e| HttpError::Io { url: self.url.clone(), reason: e.to_string() })?;
            if n == 0 {
                return match self.left {
                    Some(left) => Err(HttpError::Malformed { url: self.url.clone(), reason: format!("the body ended {left} bytes short") }),
                    None => Ok(None),
                };
            }
            let mut part = &buf[..n];
            let skipped = self.skip.min(part.len() as u64) as usize;
            self.skip -= skipped as u64;
            part = &part[skipped..];
            if let Some(left) = &mut self.left {
                part = &part[..part.len().min(*left as usize)];
                *left -= part.len() as u64;
            }
            if !part.is_empty() {
                return Ok(Some(part.to_vec()));
            }
        }
    }
}

/// An error with its causes, on one line.
fn chain(e: &dyn std::error::Error) -> String {
    let mut out = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let s = c.to_string();
        if !out.contains(&s) {
            out += &format!(": {s}");
        }
        cause = c.source();
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base_urls_parse_and_join() {
        let b = BaseUrl::parse("http://127.0.0.1:8080/characters/dan").expect("valid");
        assert_eq!(b.as_str(), "http://127.0.0.1:8080/characters/dan/");
        assert_eq!(b.join("manifest.bin"), "http://127.0.0.1:8080/characters/dan/manifest.bin");
        assert_eq!(BaseUrl::parse("https://cdn.example.test/dan/").expect("valid").join("t.bin"), "https://cdn.example.test/dan/t.bin");
        assert_eq!(BaseUrl::parse("http://example.test").expect("valid").as_str(), "http://example.test/");
        for bad in ["ftp://x/", "http://:80/", "http://x:notaport/", "characters/dan/", ""] {
            assert!(BaseUrl::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn a_missing_or_empty_certificate_file_is_named() {
        let tmp = std::env::temp_dir().join(format!("surfcast-cacert-{}", std::process::id()));
        std::fs::write(&tmp, "not a certificate\n").expect("write");
        for path in [tmp.clone(), PathBuf::from("/nonexistent/ca.pem")] {
            let e = Client::new(&ClientOptions { ca_certs: vec![path.clone()], ..Default::default() }).expect_err("refused").to_string();
            assert!(e.contains(&path.display().to_string()), "{e}");
        }
        let _ = std::fs::remove_file(&tmp);
    }
}
