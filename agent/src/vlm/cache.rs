//! `--vlm-cache DIR`: the raw text of every answer that parsed, keyed by a SHA-256 of (backend, model, prompt
//! kind, rendered prompt, answer-size limit, every image's size and pixels). A rerun with the same cache answers
//! each repeated call from disk without touching the network, and parses the same text into the same answer.
//!
//! Layout: `DIR/ab/abcdef….json` (`{"version", "backend", "model", "kind", "response"}`), written to a temporary
//! file and renamed, so parallel episodes and interrupted runs never leave a torn entry.

use super::{PromptKind, VlmError, VlmImage};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

const VERSION: u32 = 1;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CacheEntry {
    pub version: u32,
    pub backend: String,
    pub model: String,
    pub kind: PromptKind,
    /// The model's answer text, exactly as received.
    pub response: String,
}

/// What the key is computed from.
pub struct KeyParts<'a> {
    pub backend: &'a str,
    pub model: &'a str,
    pub kind: PromptKind,
    pub prompt: &'a str,
    pub max_tokens: u32,
    pub images: &'a [&'a VlmImage],
}

/// Hex SHA-256 of the parts (length-prefixed, so no two part lists collide by concatenation). Instance-id
/// buffers are not part of the key: only what the model sees is.
pub fn key(p: &KeyParts) -> String {
    let mut h = Sha256::new();
    let mut put = |b: &[u8]| {
        h.update((b.len() as u64).to_le_bytes());
        h.update(b);
    };
    put(b"mcnav-vlm-cache-v1");
    put(p.backend.as_bytes());
    put(p.model.as_bytes());
    put(p.kind.as_str().as_bytes());
    put(p.prompt.as_bytes());
    put(&p.max_tokens.to_le_bytes());
    for img in p.images {
        put(&img.rgb.width.to_le_bytes());
        put(&img.rgb.height.to_le_bytes());
        put(&img.rgb.rgb);
    }
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

pub struct ResponseCache {
    dir: PathBuf,
}

impl ResponseCache {
    pub fn open(dir: &Path) -> Result<Self, VlmError> {
        std::fs::create_dir_all(dir).map_err(|e| VlmError::Config(format!("cannot create the VLM cache {}: {e}", dir.display())))?;
        Ok(ResponseCache { dir: dir.to_path_buf() })
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    fn path(&self, key: &str) -> PathBuf {
        self.dir.join(&key[..2]).join(format!("{key}.json"))
    }

    /// The cached entry, if present and readable (a corrupt entry reads as a miss, with a warning).
    pub fn get(&self, key: &str) -> Option<CacheEntry> {
        let p = self.path(key);
        let bytes = std::fs::read(&p).ok()?;
        match serde_json::from_slice::<CacheEntry>(&bytes) {
            Ok(e) if e.version == VERSION => Some(e),
            Ok(_) => None,
            Err(err) => {
                log::warn!("ignoring unreadable VLM cache entry {}: {err}", p.display());
                None
            }
        }
    }

    pub fn put(&self, key: &str, entry: &CacheEntry) -> std::io::Result<()> {
        let p = self.path(key);
        let parent = p.parent().expect("cache path has a parent");
        std::fs::create_dir_all(parent)?;
        api::fsutil::write_atomic(&p, &serde_json::to_vec_pretty(entry).map_err(std::io::Error::other)?)
    }

    pub fn entry(backend: &str, model: &str, kind: PromptKind, response: &str) -> CacheEntry {
        CacheEntry { version: VERSION, backend: backend.into(), model: model.into(), kind, response: response.into() }
    }
}
