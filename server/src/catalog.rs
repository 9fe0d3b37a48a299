//! The catalog of a site: every baked character under `SITE/characters/<name>/`. A folder whose
//! name starts with '.' (bake's temporary folders among them) is never listed, so a character
//! appears only once bake has renamed it into place.
//!
//! [`Cache`] is what the server answers from: the listing made once, kept with the folder's
//! state (the characters folder and every manifest: size, time, inode), and made again only
//! when that state has changed. Looking at the state costs a folder listing and a `stat` per
//! character, on the blocking pool; reading and checking the manifests happens only on a change.

use std::path::{Path, PathBuf};

use serde::Serialize;
use surfcast_protocol::manifest::{MANIFEST_FILE, is_safe_file_name};
use surfcast_protocol::{Limits, Manifest};
use thiserror::Error;

/// Folder of a site that holds the characters.
pub const CHARACTERS_DIR: &str = "characters";

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CatalogEntry {
    pub name: String,
    pub motions: Vec<String>,
    pub frames: u64,
    /// Bytes of every file of the character (manifest, topology, packs).
    pub total_bytes: u64,
    /// URL path of the manifest, relative to the site root.
    pub manifest_url: String,
}

#[derive(Debug, Error)]
pub enum CatalogError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
}

/// A character folder that could not be listed, and why (the rest of the catalog still is).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Skipped {
    pub path: PathBuf,
    pub reason: String,
}

/// Lists the characters of a site, sorted by name. Folders that are not valid characters are
/// returned apart, with the reason.
pub fn scan(site: &Path) -> Result<(Vec<CatalogEntry>, Vec<Skipped>), CatalogError> {
    let dir = site.join(CHARACTERS_DIR);
    let mut entries = Vec::new();
    let mut skipped = Vec::new();
    let read = match std::fs::read_dir(&dir) {
        Ok(r) => r,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok((entries, skipped)),
        Err(source) => return Err(CatalogError::Io { path: dir, source }),
    };
    for item in read {
        let item = item.map_err(|source| CatalogError::Io { path: dir.clone(), source })?;
        let name = item.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') || !item.path().is_dir() {
            continue;
        }
        if !is_safe_file_name(&name) {
            skipped.push(Skipped { path: item.path(), reason: "folder name is not a safe character name".into() });
            continue;
        }
        match entry(&item.path(), &name) {
            Ok(e) => entries.push(e),
            Err(reason) => skipped.push(Skipped { path: item.path(), reason }),
        }
    }
    entries.sort_by(|a, b| a.name.cmp(&b.name));
    Ok((entries, skipped))
}

fn entry(dir: &Path, name: &str) -> Result<CatalogEntry, String> {
    let mpath = dir.join(MANIFEST_FILE);
    let bytes = crate::path::read_regular_file(&mpath).map_err(|e| format!("{}: {e}", mpath.display()))?;
    let m = Manifest::decode(&bytes, &Limits::default()).map_err(|e| format!("{}: {e}", mpath.display()))?;
    let total_bytes = bytes.len() as u64 + u64::from(m.topology.length) + m.packs.iter().map(|p| p.length).sum::<u64>();
    Ok(CatalogEntry {
        name: name.to_string(),
        motions: m.motions.iter().map(|mo| mo.name.clone()).collect(),
        frames: m.total_frames(),
        total_bytes,
        manifest_url: format!("/{CHARACTERS_DIR}/{name}/{MANIFEST_FILE}"),
    })
}

/// The catalog as the server sends it: the JSON listing, its gzip (for listings worth
/// compressing), and a strong tag for each representation (section 8.8.3 of RFC 9110: two
/// representations never share a strong tag).
#[derive(Debug)]
pub struct Served {
    pub json: bytes::Bytes,
    pub gzip: Option<bytes::Bytes>,
    pub tag: String,
    pub gzip_tag: String,
}

impl Served {
    fn new(entries: &[CatalogEntry]) -> Self {
        use std::io::Write as _;
        let json = serde_json::to_vec(entries).unwrap_or_default();
        let hash = blake3::hash(&json).to_hex();
        let gzip = (json.len() > 512).then(|| {
            let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
            let _ = gz.write_all(&json);
            bytes::Bytes::from(gz.finish().unwrap_or_default())
        });
        Self { tag: format!("\"{}\"", &hash[..20]), gzip_tag: format!("\"{}-gz\"", &hash[..20]), json: json.into(), gzip }
    }
}

/// What identifies the state of a site's characters: the folder and each manifest in it, by
/// name and entity tag (size, modification time, inode: what changes when bake replaces one).
type Stamp = Vec<(std::ffi::OsString, String)>;

/// The state of `site`'s characters now (empty when the folder is missing).
fn stamp(site: &Path) -> Stamp {
    let dir = site.join(CHARACTERS_DIR);
    let Ok(meta) = std::fs::metadata(&dir) else { return Vec::new() };
    let mut out = vec![(".".into(), crate::files::etag(&meta))];
    if let Ok(read) = std::fs::read_dir(&dir) {
        for item in read.flatten() {
            let m = item.path().join(MANIFEST_FILE);
            if let Ok(meta) = std::fs::metadata(&m) {
                out.push((item.file_name(), crate::files::etag(&meta)));
            }
        }
    }
    out.sort();
    out
}

#[derive(Debug, Default)]
struct Cached {
    stamp: Stamp,
    served: Option<std::sync::Arc<Served>>,
}

/// The catalog of one site, made when its characters change and answered from memory.
#[derive(Debug)]
pub struct Cache {
    site: PathBuf,
    state: std::sync::Mutex<Cached>,
}

impl Cache {
    pub fn new(site: &Path) -> Self {
        Self { site: site.to_path_buf(), state: Default::default() }
    }

    /// The listing as it is now: the folder's state looked at on the blocking pool, and the
    /// characters scanned again only when it changed.
    pub async fn get(self: &std::sync::Arc<Self>) -> Result<std::sync::Arc<Served>, CatalogError> {
        let this = self.clone();
        tokio::task::spawn_blocking(move || this.revalidate())
            .await
            .unwrap_or_else(|e| Err(CatalogError::Io { path: PathBuf::from(CHARACTERS_DIR), source: std::io::Error::other(e) }))
    }

    fn revalidate(&self) -> Result<std::sync::Arc<Served>, CatalogError> {
        let stamp = stamp(&self.site);
        if let Ok(state) = self.state.lock()
            && let Some(served) = state.served.clone().filter(|_| state.stamp == stamp)
        {
            return Ok(served);
        }
        let (entries, skipped) = scan(&self.site)?;
        for s in &skipped {
            tracing::warn!(target: "surfcast::catalog", path = %s.path.display(), reason = %s.reason, "character not listed");
        }
        let served = std::sync::Arc::new(Served::new(&entries));
        if let Ok(mut state) = self.state.lock() {
            *state = Cached { stamp, served: Some(served.clone()) };
        }
        Ok(served)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_characters_folder_is_an_empty_catalog() {
        let tmp = tempfile::tempdir().expect("tempdir");
        assert_eq!(scan(tmp.path()).expect("scan"), (vec![], vec![]));
    }

    #[test]
    fn broken_and_hidden_folders_are_not_listed() {
        let tmp = tempfile::tempdir().expect("tempdir");
        let chars = tmp.path().join(CHARACTERS_DIR);
        std::fs::create_dir_all(chars.join(".surfcast-tmp-dan-1")).expect("mkdir");
        std::fs::create_dir_all(chars.join("broken")).expect("mkdir");
        std::fs::write(chars.join("broken").join(MANIFEST_FILE), b"SCMF\x01\x00").expect("write");
        let (entries, skipped) = scan(tmp.path()).expect("scan");
        assert!(entries.is_empty());
        assert_eq!(skipped.len(), 1);
        assert!(skipped[0].reason.contains("truncated"), "{}", skipped[0].reason);
    }

    #[tokio::test]
    async fn the_cache_is_made_again_only_when_the_folder_changes() {
        let tmp = tempfile::tempdir().expect("tempdir");
        let chars = tmp.path().join(CHARACTERS_DIR);
        std::fs::create_dir_all(&chars).expect("mkdir");
        let cache = std::sync::Arc::new(Cache::new(tmp.path()));
        let first = cache.get().await.expect("listing");
        assert_eq!(&first.json[..], b"[]");
        let again = cache.get().await.expect("listing");
        assert!(std::sync::Arc::ptr_eq(&first, &again), "an unchanged folder is not scanned again");
        std::fs::create_dir_all(chars.join("broken")).expect("mkdir");
        std::fs::write(chars.join("broken").join(MANIFEST_FILE), b"SCMF").expect("write");
        let changed = cache.get().await.expect("listing");
        assert!(!std::sync::Arc::ptr_eq(&first, &changed), "a new manifest is seen");
        assert_ne!(first.tag, first.gzip_tag);
    }
}
