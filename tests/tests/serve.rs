//! Baked characters through the server: the catalog sees a new bake without a restart, and range
//! requests reassemble a pack byte for byte.

use axum::body::Body;
use axum::http::{Request, StatusCode, header};
use http_body_util::BodyExt;
use surfcast_bake::capture::LoadOptions;
use surfcast_bake::{BakeOptions, Capture, bake};
use surfcast_server::{Config, app};
use surfcast_tests::{tempdir, tiny_capture};
use tower::ServiceExt;

async fn get(router: &surfcast_server::Service, path: &str, range: Option<&str>) -> (StatusCode, Vec<u8>) {
    let mut req = Request::builder().uri(path).header(header::HOST, "test");
    if let Some(r) = range {
        req = req.header(header::RANGE, r);
    }
    let res = router.clone().oneshot(req.body(Body::empty()).expect("request")).await.expect("infallible");
    let status = res.status();
    (status, res.into_body().collect().await.expect("body").to_bytes().to_vec())
}

#[tokio::test]
async fn a_published_bake_appears_and_its_pack_reassembles_from_ranges() {
    let tmp = tempdir();
    let cap = tmp.path().join("tiny");
    tiny_capture(&cap);
    let site = tmp.path().join("site");
    std::fs::create_dir_all(site.join("characters")).expect("mkdir");
    let router = app(Config::new(site.clone()));
    let (s, body) = get(&router, "/api/characters", None).await;
    assert_eq!((s, body.as_slice()), (StatusCode::OK, &b"[]"[..]));

    let capture = Capture::load(&cap, &LoadOptions::default()).expect("loads");
    let report =
        bake(&capture, &site.join("characters/tiny"), &BakeOptions { texture_levels: vec![16], ..BakeOptions::default() }).expect("bakes");
    let (_, body) = get(&router, "/api/characters", None).await;
    let list: serde_json::Value = serde_json::from_slice(&body).expect("json");
    assert_eq!(list[0]["name"], "tiny", "{list}");

    let pack = &report.manifest.packs[0];
    let url = format!("/characters/tiny/{}", pack.path);
    let mut whole = Vec::new();
    let step = 37u64;
    let mut start = 0;
    while start < pack.length {
        let end = (start + step).min(pack.length) - 1;
        let (s, part) = get(&router, &url, Some(&format!("bytes={start}-{end}"))).await;
        assert_eq!(s, StatusCode::PARTIAL_CONTENT);
        whole.extend(part);
        start = end + 1;
    }
    assert_eq!(whole, std::fs::read(site.join("characters/tiny").join(&pack.path)).expect("pack"));
    // And each chunk the manifest names is its own range.
    for c in &report.manifest.motions[0].geometry {
        let (_, bytes) = get(&router, &url, Some(&format!("bytes={}-{}", c.offset, c.offset + u64::from(c.length) - 1))).await;
        assert_eq!(surfcast_protocol::bytes::crc32(&bytes), c.crc32);
    }
}

#[tokio::test]
async fn the_catalog_is_gzipped_for_clients_that_accept_it() {
    let tmp = tempdir();
    let cap = tmp.path().join("tiny");
    tiny_capture(&cap);
    let site = tmp.path().join("site");
    let capture = Capture::load(&cap, &LoadOptions::default()).expect("loads");
    for name in ["a", "b", "c", "d", "e"] {
        bake(&capture, &site.join("characters").join(name), &BakeOptions { texture_levels: vec![16], ..BakeOptions::default() })
            .expect("bakes");
    }
    let router = app(Config::new(site));
    let req = Request::builder()
        .uri("/api/characters")
        .header(header::HOST, "test")
        .header(header::ACCEPT_ENCODING, "gzip")
        .body(Body::empty())
        .expect("request");
    let res = router.clone().oneshot(req).await.expect("infallible");
    assert_eq!(res.headers().get(header::CONTENT_ENCODING).and_then(|v| v.to_str().ok()), Some("gzip"));
    let gzip_tag = res.headers().get(header::ETAG).cloned().expect("a tag");
    let zipped = res.into_body().collect().await.expect("body").to_bytes().to_vec();
    let (_, plain) = get(&router, "/api/characters", None).await;
    assert!(zipped.len() < plain.len(), "{} vs {}", zipped.len(), plain.len());
    // Two representations, two strong tags (RFC 9110 section 8.8.3).
    let req = Request::builder().uri("/api/characters").header(header::HOST, "test").body(Body::empty()).expect("request");
    let identity_tag = router.clone().oneshot(req).await.expect("infallible").headers().get(header::ETAG).cloned().expect("a tag");
    assert_ne!(gzip_tag, identity_tag);
    assert_eq!(&zipped[..2], &[0x1f, 0x8b]);
}
