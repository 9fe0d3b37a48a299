//! The catalog of a site: every baked character under `SITE/characters/<name>/`. A folder whose
//! name starts with '.' (bake's temporary folders among them) is never listed, so a character
//! appears only once bake has renamed it into place.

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
    let bytes = std::fs::read(&mpath).map_err(|e| format!("{}: {e}", mpath.display()))?;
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
}
