//! The service through `Router::oneshot`, no socket: one test per behaviour of RFC 9110 that the
//! server implements, named after it.

use axum::body::Body;
use axum::http::{Request, StatusCode, header};
use http_body_util::BodyExt;
use surfcast_server::{Config, Cors, Site, app};
use tower::ServiceExt;

const PACK: &str = "characters/dan/geometry.0123456789abcdef.pack";

fn site() -> tempfile::TempDir {
    let tmp = tempfile::tempdir().expect("tmp");
    let dir = tmp.path().join("characters/dan");
    std::fs::create_dir_all(&dir).expect("mkdir");
    let bytes: Vec<u8> = (0..10_000u32).map(|i| (i % 251) as u8).collect();
    std::fs::write(tmp.path().join(PACK), &bytes).expect("write pack");
    std::fs::write(dir.join("manifest.bin"), b"not really a manifest").expect("write");
    std::fs::write(tmp.path().join(".hidden"), b"secret").expect("write");
    std::fs::write(tmp.path().join("index.html"), b"<!doctype html>").expect("write");
    tmp
}

fn pack_bytes() -> Vec<u8> {
    (0..10_000u32).map(|i| (i % 251) as u8).collect()
}

async fn send(tmp: &tempfile::TempDir, req: Request<Body>) -> (StatusCode, axum::http::HeaderMap, Vec<u8>) {
    send_with(Config::new(tmp.path().to_path_buf()), req).await
}

async fn send_with(cfg: Config, req: Request<Body>) -> (StatusCode, axum::http::HeaderMap, Vec<u8>) {
    let res = app(cfg).oneshot(req).await.expect("infallible");
    let (parts, body) = res.into_parts();
    let bytes = body.collect().await.expect("body").to_bytes().to_vec();
    (parts.status, parts.headers, bytes)
}

fn get(path: &str) -> axum::http::request::Builder {
    Request::builder().uri(path).header(header::HOST, "test")
}

fn h(headers: &axum::http::HeaderMap, k: header::HeaderName) -> &str {
    headers.get(k).and_then(|v| v.to_str().ok()).unwrap_or("")
}

#[tokio::test]
async fn full_get_returns_200_with_validators_and_accept_ranges() {
    let t = site();
    let (s, hd, body) = send(&t, get(&format!("/{PACK}")).body(Body::empty()).unwrap()).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(body, pack_bytes());
    assert_eq!(h(&hd, header::ACCEPT_RANGES), "bytes");
    assert!(h(&hd, header::ETAG).starts_with('"'), "strong ETag");
    assert!(!h(&hd, header::LAST_MODIFIED).is_empty());
    assert_eq!(h(&hd, header::CONTENT_LENGTH), "10000");
}

#[tokio::test]
async fn single_range_returns_206_with_content_range() {
    let t = site();
    let (s, hd, body) = send(&t, get(&format!("/{PACK}")).header(header::RANGE, "bytes=100-199").body(Body::empty()).unwrap()).await;
    assert_eq!(s, StatusCode::PARTIAL_CONTENT);
    assert_eq!(h(&hd, header::CONTENT_RANGE), "bytes 100-199/10000");
    assert_eq!(body, pack_bytes()[100..200]);
}

#[tokio::test]
async fn suffix_range_returns_last_bytes() {
    let t = site();
    let (s, hd, body) = send(&t, get(&format!("/{PACK}")).header(header::RANGE, "bytes=-500").body(Body::empty()).unwrap()).await;
    assert_eq!(s, StatusCode::PARTIAL_CONTENT);
    assert_eq!(h(&hd, header::CONTENT_RANGE), "bytes 9500-9999/10000");
    assert_eq!(body, pack_bytes()[9500..]);
}

#[tokio::test]
async fn open_ended_range_runs_to_the_end() {
    let t = site();
    let (s, _, body) = send(&t, get(&format!("/{PACK}")).header(header::RANGE, "bytes=9500-").body(Body::empty()).unwrap()).await;
    assert_eq!(s, StatusCode::PARTIAL_CONTENT);
    assert_eq!(body, pack_bytes()[9500..]);
}

#[tokio::test]
async fn range_past_the_end_is_clipped() {
    let t = site();
    let (s, hd, body) = send(&t, get(&format!("/{PACK}")).header(header::RANGE, "bytes=9990-20000").body(Body::empty()).unwrap()).await;
    assert_eq!(s, StatusCode::PARTIAL_CONTENT);
    assert_eq!(h(&hd, header::CONTENT_RANGE), "bytes 9990-9999/10000");
    assert_eq!(body.len(), 10);
}

#[tokio::test]
async fn several_ranges_return_multipart_byteranges_coalesced() {
    let t = site();
    let (s, hd, body) =
        send(&t, get(&format!("/{PACK}")).header(header::RANGE, "bytes=0-9,10-19,500-509").body(Body::empty()).unwrap()).await;
    assert_eq!(s, StatusCode::PARTIAL_CONTENT);
    let ct = h(&hd, header::CONTENT_TYPE);
    assert!(ct.starts_with("multipart/byteranges; boundary="), "{ct}");
    let text = String::from_utf8_lossy(&body);
    assert_eq!(text.matches("Content-Range: bytes 0-19/10000").count(), 1, "adjacent ranges coalesce");
    assert_eq!(text.matches("Content-Range: bytes 500-509/10000").count(), 1);
    assert_eq!(h(&hd, header::CONTENT_LENGTH), body.len().to_string());
}

#[tokio::test]
async fn overlapping_range_flood_returns_the_whole_file_cve_2011_3192() {
    let t = site();
    let flood = format!("bytes={}", ["0-"; 12].join(","));
    let (s, _, body) = send(&t, get(&format!("/{PACK}")).header(header::RANGE, flood).body(Body::empty()).unwrap()).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(body.len(), 10_000);
}

#[tokio::test]
async fn unsatisfiable_range_returns_416_with_content_range_star() {
    let t = site();
    let (s, hd, _) = send(&t, get(&format!("/{PACK}")).header(header::RANGE, "bytes=20000-").body(Body::empty()).unwrap()).await;
    assert_eq!(s, StatusCode::RANGE_NOT_SATISFIABLE);
    assert_eq!(h(&hd, header::CONTENT_RANGE), "bytes */10000");
}

#[tokio::test]
async fn malformed_range_is_ignored_with_200() {
    let t = site();
    let (s, _, body) = send(&t, get(&format!("/{PACK}")).header(header::RANGE, "bytes=zz-1").body(Body::empty()).unwrap()).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(body.len(), 10_000);
}

#[tokio::test]
async fn if_none_match_returns_304_and_wildcard_too() {
    let t = site();
    let (_, hd, _) = send(&t, get(&format!("/{PACK}")).body(Body::empty()).unwrap()).await;
    let tag = h(&hd, header::ETAG).to_string();
    for v in [tag.as_str(), "*", &format!("\"other\", {tag}")] {
        let (s, _, body) = send(&t, get(&format!("/{PACK}")).header(header::IF_NONE_MATCH, v).body(Body::empty()).unwrap()).await;
        assert_eq!(s, StatusCode::NOT_MODIFIED, "{v}");
        assert!(body.is_empty());
    }
    let (s, _, _) = send(&t, get(&format!("/{PACK}")).header(header::IF_NONE_MATCH, "\"stale\"").body(Body::empty()).unwrap()).await;
    assert_eq!(s, StatusCode::OK);
}

#[tokio::test]
async fn if_modified_since_returns_304_when_not_newer() {
    let t = site();
    let (_, hd, _) = send(&t, get(&format!("/{PACK}")).body(Body::empty()).unwrap()).await;
    let lm = h(&hd, header::LAST_MODIFIED).to_string();
    let (s, _, _) = send(&t, get(&format!("/{PACK}")).header(header::IF_MODIFIED_SINCE, &lm).body(Body::empty()).unwrap()).await;
    assert_eq!(s, StatusCode::NOT_MODIFIED);
    let (s, _, _) =
        send(&t, get(&format!("/{PACK}")).header(header::IF_MODIFIED_SINCE, "Thu, 01 Jan 1970 00:00:00 GMT").body(Body::empty()).unwrap())
            .await;
    assert_eq!(s, StatusCode::OK);
}

#[tokio::test]
async fn if_range_with_matching_etag_serves_the_range() {
    let t = site();
    let (_, hd, _) = send(&t, get(&format!("/{PACK}")).body(Body::empty()).unwrap()).await;
    let tag = h(&hd, header::ETAG).to_string();
    let (s, _, body) =
        send(&t, get(&format!("/{PACK}")).header(header::RANGE, "bytes=0-9").header(header::IF_RANGE, tag).body(Body::empty()).unwrap())
            .await;
    assert_eq!((s, body.len()), (StatusCode::PARTIAL_CONTENT, 10));
}

#[tokio::test]
async fn if_range_with_stale_etag_returns_full_body() {
    let t = site();
    let (s, _, body) = send(
        &t,
        get(&format!("/{PACK}")).header(header::RANGE, "bytes=0-9").header(header::IF_RANGE, "\"stale\"").body(Body::empty()).unwrap(),
    )
    .await;
    assert_eq!((s, body.len()), (StatusCode::OK, 10_000));
}

#[tokio::test]
async fn head_gives_the_headers_of_get_and_no_body() {
    let t = site();
    let (_, g, _) = send(&t, get(&format!("/{PACK}")).body(Body::empty()).unwrap()).await;
    let (s, hd, body) = send(&t, get(&format!("/{PACK}")).method("HEAD").body(Body::empty()).unwrap()).await;
    assert_eq!(s, StatusCode::OK);
    assert!(body.is_empty());
    for k in
        [header::ETAG, header::CONTENT_LENGTH, header::CONTENT_TYPE, header::ACCEPT_RANGES, header::CACHE_CONTROL, header::LAST_MODIFIED]
    {
        assert_eq!(h(&hd, k.clone()), h(&g, k.clone()), "{k}");
    }
}

#[tokio::test]
async fn content_addressed_files_are_immutable_and_manifests_revalidate() {
    let t = site();
    let (_, hd, _) = send(&t, get(&format!("/{PACK}")).body(Body::empty()).unwrap()).await;
    assert!(h(&hd, header::CACHE_CONTROL).contains("immutable"));
    let (_, hd, _) = send(&t, get("/characters/dan/manifest.bin").body(Body::empty()).unwrap()).await;
    assert_eq!(h(&hd, header::CACHE_CONTROL), "no-cache");
}

#[tokio::test]
async fn any_origin_may_read_and_sees_the_range_headers() {
    let t = site();
    let (_, hd, _) =
        send(&t, get(&format!("/{PACK}")).header(header::ORIGIN, "https://elsewhere.example").body(Body::empty()).unwrap()).await;
    assert_eq!(h(&hd, header::ACCESS_CONTROL_ALLOW_ORIGIN), "*");
    // Header names are case-insensitive (RFC 9110 section 5.1).
    let exposed = h(&hd, header::ACCESS_CONTROL_EXPOSE_HEADERS).to_ascii_lowercase();
    for k in ["content-range", "content-length", "etag", "accept-ranges"] {
        assert!(exposed.split(',').any(|e| e.trim() == k), "{exposed}");
    }
    let (s, hd, _) = send(
        &t,
        get(&format!("/{PACK}"))
            .method("OPTIONS")
            .header(header::ORIGIN, "https://a.example")
            .header(header::ACCESS_CONTROL_REQUEST_METHOD, "GET")
            .body(Body::empty())
            .unwrap(),
    )
    .await;
    // The fetch standard asks a preflight for an ok status (200-299).
    assert!(s.is_success(), "{s}");
    assert!(h(&hd, header::ACCESS_CONTROL_ALLOW_HEADERS).to_ascii_lowercase().contains("range"));
}

#[tokio::test]
async fn restricted_cors_names_only_listed_origins() {
    let t = site();
    let cfg = || Config { cors: Cors::Only(vec!["https://ok.example".into()]), ..Config::new(t.path().to_path_buf()) };
    let (_, hd, _) =
        send_with(cfg(), get(&format!("/{PACK}")).header(header::ORIGIN, "https://ok.example").body(Body::empty()).unwrap()).await;
    assert_eq!(h(&hd, header::ACCESS_CONTROL_ALLOW_ORIGIN), "https://ok.example");
    let (_, hd, _) =
        send_with(cfg(), get(&format!("/{PACK}")).header(header::ORIGIN, "https://evil.example").body(Body::empty()).unwrap()).await;
    assert!(hd.get(header::ACCESS_CONTROL_ALLOW_ORIGIN).is_none());
}

#[tokio::test]
async fn no_path_leaves_the_root_and_dotfiles_are_not_served() {
    let t = site();
    std::fs::write(t.path().parent().expect("parent").join("surfcast-outside.txt"), b"outside").ok();
    for p in [
        "/../surfcast-outside.txt",
        "/%2e%2e/surfcast-outside.txt",
        "/characters%2f..%2f..%2fsurfcast-outside.txt",
        "/.hidden",
        "/characters/dan/",
        "/characters\\..\\.hidden",
    ] {
        let (s, _, body) = send(&t, get(p).body(Body::empty()).unwrap()).await;
        assert_eq!(s, StatusCode::NOT_FOUND, "{p}");
        assert!(!body.starts_with(b"outside") && !body.starts_with(b"secret"), "{p}");
    }
}

#[tokio::test]
async fn the_site_index_is_served_at_the_root() {
    let t = site();
    let (s, hd, body) = send(&t, get("/").body(Body::empty()).unwrap()).await;
    assert_eq!((s, body.as_slice()), (StatusCode::OK, &b"<!doctype html>"[..]));
    assert!(h(&hd, header::CONTENT_TYPE).starts_with("text/html"));
}

#[tokio::test]
async fn other_methods_are_not_allowed() {
    let t = site();
    let (s, hd, _) = send(&t, get(&format!("/{PACK}")).method("POST").body(Body::empty()).unwrap()).await;
    assert_eq!(s, StatusCode::METHOD_NOT_ALLOWED);
    assert!(h(&hd, header::ALLOW).contains("GET"));
}

#[tokio::test]
async fn metrics_count_requests_by_status_ranges_and_bytes() {
    let t = site();
    let site = Site::new(Config::new(t.path().to_path_buf()));
    let router = site.router();
    let call = |req: Request<Body>| {
        let r = router.clone();
        async move { r.oneshot(req).await.expect("infallible") }
    };
    call(get(&format!("/{PACK}")).header(header::RANGE, "bytes=0-99").body(Body::empty()).unwrap()).await;
    call(get(&format!("/{PACK}")).body(Body::empty()).unwrap()).await;
    call(get("/nope").body(Body::empty()).unwrap()).await;
    // The figures are for operators, on their own listener: not on the public one.
    let public = call(get("/metrics").header(header::ORIGIN, "https://elsewhere.example").body(Body::empty()).unwrap()).await;
    assert_eq!(public.status(), StatusCode::NOT_FOUND);
    let res = site.metrics_router().oneshot(get("/metrics").body(Body::empty()).unwrap()).await.expect("infallible");
    assert!(res.headers().get(header::ACCESS_CONTROL_ALLOW_ORIGIN).is_none(), "no CORS on the metrics");
    assert!(h(res.headers(), header::CONTENT_TYPE).starts_with("text/plain; version=0.0.4"));
    let text = String::from_utf8(res.into_body().collect().await.expect("body").to_bytes().to_vec()).expect("utf-8");
    for line in [
        "surfcast_http_requests_total{status=\"206\"} 1",
        "surfcast_http_requests_total{status=\"200\"} 1",
        "surfcast_http_requests_total{status=\"404\"} 2",
        "surfcast_http_range_requests_total 1",
        "surfcast_http_request_duration_seconds_count 4",
    ] {
        assert!(text.lines().any(|l| l == line), "missing {line:?} in\n{text}");
    }
    let bytes: u64 =
        text.lines().find_map(|l| l.strip_prefix("surfcast_http_response_bytes_total ")).and_then(|v| v.parse().ok()).expect("bytes line");
    assert!(bytes >= 10_100, "{bytes}");
}

#[tokio::test]
async fn a_precompressed_sibling_is_sent_to_clients_that_accept_it() {
    let t = site();
    std::fs::write(t.path().join("app.js"), b"console.log('identity')").expect("write");
    std::fs::write(t.path().join("app.js.gz"), b"\x1f\x8bpretend-gzip").expect("write");
    std::fs::write(t.path().join("app.js.br"), b"pretend-brotli").expect("write");
    let (s, hd, body) = send(&t, get("/app.js").header(header::ACCEPT_ENCODING, "gzip, deflate").body(Body::empty()).unwrap()).await;
    assert_eq!((s, h(&hd, header::CONTENT_ENCODING), body.as_slice()), (StatusCode::OK, "gzip", &b"\x1f\x8bpretend-gzip"[..]));
    assert_eq!(h(&hd, header::VARY), "Accept-Encoding");
    assert!(h(&hd, header::CONTENT_TYPE).starts_with("text/javascript"));
    let (_, hd, body) = send(&t, get("/app.js").header(header::ACCEPT_ENCODING, "gzip;q=0.5, br").body(Body::empty()).unwrap()).await;
    assert_eq!((h(&hd, header::CONTENT_ENCODING), body.as_slice()), ("br", &b"pretend-brotli"[..]));
    let (_, hd, body) = send(&t, get("/app.js").header(header::ACCEPT_ENCODING, "br;q=0, gzip;q=0").body(Body::empty()).unwrap()).await;
    assert_eq!((h(&hd, header::CONTENT_ENCODING), body.as_slice()), ("", &b"console.log('identity')"[..]));
    let (_, hd, _) = send(&t, get("/app.js").body(Body::empty()).unwrap()).await;
    let (_, hd_gz, _) = send(&t, get("/app.js").header(header::ACCEPT_ENCODING, "gzip").body(Body::empty()).unwrap()).await;
    assert_ne!(h(&hd, header::ETAG), h(&hd_gz, header::ETAG), "each representation has its own tag");
}

#[tokio::test]
async fn a_range_is_never_of_a_compressed_representation() {
    let t = site();
    std::fs::write(t.path().join("app.js"), b"console.log('identity')").expect("write");
    std::fs::write(t.path().join("app.js.gz"), b"\x1f\x8bpretend-gzip").expect("write");
    let (s, hd, body) =
        send(&t, get("/app.js").header(header::ACCEPT_ENCODING, "gzip").header(header::RANGE, "bytes=0-6").body(Body::empty()).unwrap())
            .await;
    assert_eq!((s, h(&hd, header::CONTENT_ENCODING), body.as_slice()), (StatusCode::PARTIAL_CONTENT, "", &b"console"[..]));
}

#[tokio::test]
async fn head_of_several_ranges_announces_the_length_of_get_and_sends_nothing() {
    let t = site();
    let ranges = "bytes=0-9,5000-5099,9990-";
    let (s, hd, body) = send(&t, get(&format!("/{PACK}")).header(header::RANGE, ranges).body(Body::empty()).unwrap()).await;
    assert_eq!(s, StatusCode::PARTIAL_CONTENT);
    assert_eq!(h(&hd, header::CONTENT_LENGTH), body.len().to_string());
    let (s, hd_head, body_head) =
        send(&t, get(&format!("/{PACK}")).method("HEAD").header(header::RANGE, ranges).body(Body::empty()).unwrap()).await;
    assert_eq!(s, StatusCode::PARTIAL_CONTENT);
    assert!(body_head.is_empty());
    assert_eq!(h(&hd_head, header::CONTENT_LENGTH), body.len().to_string());
    assert_eq!(h(&hd_head, header::CONTENT_TYPE), h(&hd, header::CONTENT_TYPE));
}

#[tokio::test]
async fn an_error_names_no_server_path() {
    let t = site();
    // A file where the characters folder should be: the catalog cannot be listed.
    let bad = tempfile::tempdir().expect("tmp");
    std::fs::write(bad.path().join("characters"), b"not a folder").expect("write");
    let (s, _, body) = send_with(Config::new(bad.path().to_path_buf()), get("/api/characters").body(Body::empty()).unwrap()).await;
    assert_eq!(s, StatusCode::INTERNAL_SERVER_ERROR);
    let text = String::from_utf8_lossy(&body);
    assert!(!text.contains(&*bad.path().to_string_lossy()) && !text.contains("/tmp"), "{text}");
    drop(t);
}

static EMBEDDED: [surfcast_server::embedded::EmbeddedFile; 2] = [
    surfcast_server::embedded::EmbeddedFile { path: "index.html", bytes: b"<p>built in", gzip: None, brotli: None, tag: "\"e1\"" },
    surfcast_server::embedded::EmbeddedFile { path: "player.css", bytes: b"p {}", gzip: Some(b"GZ"), brotli: None, tag: "\"e2\"" },
];
static PLAYER: surfcast_server::embedded::Player = surfcast_server::embedded::Player { build: "t", files: &EMBEDDED };

#[tokio::test]
async fn the_embedded_player_answers_what_the_site_lacks_and_the_site_wins() {
    let t = site();
    let mut cfg = Config::new(t.path().to_path_buf());
    cfg.player = Some(&PLAYER);
    // The site has its own index.html: it wins.
    let (s, _, body) = send_with(cfg.clone(), get("/").body(Body::empty()).unwrap()).await;
    assert_eq!((s, body.as_slice()), (StatusCode::OK, b"<!doctype html>".as_slice()));
    // It has no player.css: the embedded one, its gzip sibling where accepted.
    let (s, hd, body) =
        send_with(cfg.clone(), get("/player.css").header(header::ACCEPT_ENCODING, "gzip").body(Body::empty()).unwrap()).await;
    assert_eq!((s, body.as_slice()), (StatusCode::OK, b"GZ".as_slice()));
    assert_eq!(h(&hd, header::CONTENT_ENCODING), "gzip");
    assert_eq!(h(&hd, header::CONTENT_TYPE), "text/css; charset=utf-8");
    assert!(h(&hd, header::LAST_MODIFIED).is_empty(), "no modification time to give");
    // A site without an index.html gets the embedded page; a character's file is still the site's.
    std::fs::remove_file(t.path().join("index.html")).expect("rm");
    let (s, _, body) = send_with(cfg.clone(), get("/").body(Body::empty()).unwrap()).await;
    assert_eq!((s, body.as_slice()), (StatusCode::OK, b"<p>built in".as_slice()));
    let (s, _, _) = send_with(cfg.clone(), get("/characters/dan/manifest.bin").body(Body::empty()).unwrap()).await;
    assert_eq!(s, StatusCode::OK);
    let (s, _, _) = send_with(cfg, get("/nothing.js").body(Body::empty()).unwrap()).await;
    assert_eq!(s, StatusCode::NOT_FOUND);
}
