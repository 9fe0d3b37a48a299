//! The player carried in the binary: the page, its modules and both wasm builds, each with its
//! gzip and brotli siblings, as `cargo xtask dist` built them. A site serves these for any path
//! its own folder does not have (its own files win), and `surfcast site init` writes them out
//! for a static host. The table itself is made by the `surfcast` command's build script; this
//! crate only serves whatever table it is given.

use std::path::Path;

use axum::body::Body;
use axum::http::{HeaderMap, Method, Response};

use crate::files::{self, CachePolicy, Entity, Source};

/// One file of the player and its precompressed siblings.
#[derive(Debug)]
pub struct EmbeddedFile {
    /// Its path in the site, `/`-separated, no leading `/` (`index.html`, `pkg/core/...`).
    pub path: &'static str,
    pub bytes: &'static [u8],
    pub gzip: Option<&'static [u8]>,
    pub brotli: Option<&'static [u8]>,
    /// Its entity tag, quoted (a hash of its bytes, made with the table).
    pub tag: &'static str,
}

/// A built player: its files and the build's name (a hash of every file).
#[derive(Debug)]
pub struct Player {
    pub build: &'static str,
    pub files: &'static [EmbeddedFile],
}

impl Player {
    /// The file a URL path names (a folder's `index.html` for a folder), or None. Paths are
    /// read as [`crate::path`] reads them: percent-decoded plain names only.
    pub fn find(&self, url_path: &str) -> Option<&EmbeddedFile> {
        let rel = crate::path::relative(url_path)?;
        let rel = rel.to_str()?;
        let wanted = |name: &str| self.files.iter().find(|f| f.path == name);
        if rel == "." {
            return wanted("index.html");
        }
        wanted(rel).or_else(|| wanted(&format!("{rel}/index.html")))
    }

    /// Bytes of every file and sibling.
    pub fn total_bytes(&self) -> u64 {
        self.files.iter().map(|f| (f.bytes.len() + f.gzip.map_or(0, <[u8]>::len) + f.brotli.map_or(0, <[u8]>::len)) as u64).sum()
    }
}

/// GET or HEAD of an embedded file: the sibling the client accepts unless it asks for a range,
/// with the same validators, ranges and cache lifetimes as a file of the site.
pub fn serve(file: &EmbeddedFile, method: &Method, req: &HeaderMap, policy: &CachePolicy) -> Response<Body> {
    let path = Path::new(file.path);
    let sibling = files::codings(path, req).find_map(|(coding, _)| {
        let bytes = if coding == "br" { file.brotli } else { file.gzip };
        // Each representation its own strong tag (RFC 9110 section 8.8.3).
        bytes.map(|b| (b, Some(coding), format!("{}-{coding}\"", file.tag.trim_end_matches('"'))))
    });
    let (bytes, coding, tag) = sibling.unwrap_or((file.bytes, None, file.tag.to_owned()));
    let entity = Entity { len: bytes.len() as u64, tag, modified: None, source: Source::Static(bytes) };
    // Bytes in memory: nothing to send from the page cache.
    files::serve(path, entity, coding, method, req, policy, false)
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::http::{HeaderValue, StatusCode, header};
    use http_body_util::BodyExt as _;

    static FILES: [EmbeddedFile; 2] = [
        EmbeddedFile { path: "index.html", bytes: b"<!doctype html>page", gzip: None, brotli: Some(b"BR"), tag: "\"aa\"" },
        EmbeddedFile { path: "pkg/core/x.wasm", bytes: b"0123456789", gzip: None, brotli: None, tag: "\"bb\"" },
    ];
    static PLAYER: Player = Player { build: "test", files: &FILES };

    async fn body(r: Response<Body>) -> Vec<u8> {
        r.into_body().collect().await.expect("body").to_bytes().to_vec()
    }

    #[test]
    fn paths_name_files_as_the_site_does() {
        assert_eq!(PLAYER.find("/").map(|f| f.path), Some("index.html"));
        assert_eq!(PLAYER.find("/pkg/core/x.wasm").map(|f| f.path), Some("pkg/core/x.wasm"));
        assert_eq!(PLAYER.find("/pkg/%63ore/x.wasm").map(|f| f.path), Some("pkg/core/x.wasm"));
        for bad in ["/pkg/../index.html", "/nope", "index.html", "/.index.html", "/pkg"] {
            assert!(PLAYER.find(bad).is_none(), "{bad}");
        }
        assert_eq!(PLAYER.total_bytes(), 19 + 2 + 10);
    }

    #[tokio::test]
    async fn siblings_ranges_and_validators() {
        let policy = CachePolicy { immutable_max_age: 100, other_max_age: 0 };
        let mut h = HeaderMap::new();
        h.insert(header::ACCEPT_ENCODING, HeaderValue::from_static("br, gzip"));
        let r = serve(&FILES[0], &Method::GET, &h, &policy);
        assert_eq!(r.headers()[header::CONTENT_ENCODING], "br");
        assert_eq!(r.headers()[header::CONTENT_TYPE], "text/html; charset=utf-8");
        let tag = r.headers()[header::ETAG].to_str().expect("tag").to_owned();
        assert_ne!(tag, "\"aa\"", "the brotli representation has a tag of its own");
        assert_eq!(body(r).await, b"BR");
        h.insert(header::IF_NONE_MATCH, HeaderValue::from_str(&tag).expect("tag"));
        assert_eq!(serve(&FILES[0], &Method::GET, &h, &policy).status(), StatusCode::NOT_MODIFIED);

        let mut h = HeaderMap::new();
        h.insert(header::RANGE, HeaderValue::from_static("bytes=2-4"));
        let r = serve(&FILES[1], &Method::GET, &h, &policy);
        assert_eq!(r.status(), StatusCode::PARTIAL_CONTENT);
        assert_eq!(r.headers()[header::CONTENT_RANGE], "bytes 2-4/10");
        assert_eq!(body(r).await, b"234");
        let r = serve(&FILES[1], &Method::HEAD, &HeaderMap::new(), &policy);
        assert_eq!(r.headers()[header::CONTENT_LENGTH], "10");
        assert!(body(r).await.is_empty());
    }
}
