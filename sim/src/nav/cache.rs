//! On-disk navmesh cache: a small versioned binary file keyed by scene geometry hash and bake settings.
//!
//! Layout: magic, the settings (JSON), the grid, then a SHA-256 of everything before it. A file whose checksum,
//! settings or structure (lengths, node and island indices) does not hold is not trusted: the caller rebuilds
//! the navmesh and rewrites the file. Files are replaced atomically ([`api::fsutil::write_atomic`]), so many
//! evaluation tasks can share one cache folder on a cluster file system.

use super::{NavMesh, NavMeshSettings, NONE};
use sha2::{Digest, Sha256};
use std::path::Path;

const MAGIC: &[u8; 8] = b"MCNAVNM3";

pub(super) fn key(geometry_hash: &str, s: &NavMeshSettings) -> String {
    let mut h = Sha256::new();
    h.update(geometry_hash.as_bytes());
    h.update(serde_json::to_string(s).unwrap_or_default().as_bytes());
    h.finalize().iter().take(12).map(|b| format!("{b:02x}")).collect()
}

fn put_u32s(w: &mut Vec<u8>, v: &[u32]) {
    w.extend((v.len() as u64).to_le_bytes());
    for x in v {
        w.extend(x.to_le_bytes());
    }
}

pub(super) fn save(nm: &NavMesh, dir: &Path, key: &str) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    let mut w = Vec::new();
    w.extend_from_slice(MAGIC);
    let settings = serde_json::to_vec(&nm.settings).map_err(std::io::Error::other)?;
    w.extend((settings.len() as u64).to_le_bytes());
    w.extend(&settings);
    for v in [nm.origin[0].to_bits(), nm.origin[1].to_bits(), nm.dims[0], nm.dims[1]] {
        w.extend(v.to_le_bytes());
    }
    put_u32s(&mut w, &nm.col_start);
    put_u32s(&mut w, &nm.node_y.iter().map(|y| y.to_bits()).collect::<Vec<_>>());
    put_u32s(&mut w, &nm.node_col);
    put_u32s(&mut w, &nm.links.iter().flatten().copied().collect::<Vec<_>>());
    put_u32s(&mut w, &nm.node_clearance.iter().map(|y| y.to_bits()).collect::<Vec<_>>());
    put_u32s(&mut w, &nm.island);
    put_u32s(&mut w, &nm.island_sizes);
    let sum = Sha256::digest(&w);
    w.extend_from_slice(&sum);
    api::fsutil::write_atomic(&dir.join(format!("{key}.navcache")), &w)
}

/// The cached navmesh at `path`, or `None` when there is none, or it was baked with other settings, or it is
/// damaged (then with a warning naming the file; the caller rebuilds and overwrites it).
pub(super) fn load(path: &Path, expect: &NavMeshSettings) -> Option<NavMesh> {
    if !path.is_file() {
        return None;
    }
    match read(path, expect) {
        Ok(nm) => Some(nm),
        Err(Skip::OtherSettings) => None,
        Err(Skip::OtherVersion) => {
            log::info!("navmesh cache {} was written by another mcnav version; rebuilding it", path.display());
            None
        }
        Err(Skip::Damaged(why)) => {
            log::warn!("navmesh cache {} is damaged ({why}); rebuilding it", path.display());
            None
        }
        Err(Skip::Unreadable(why)) => {
            log::warn!("navmesh cache {} cannot be read ({why}); rebuilding it", path.display());
            None
        }
    }
}

/// Read and check a cache file (a regular file of at most [`api::fsutil::MAX_ASSET_BYTES`]).
pub(super) fn read(path: &Path, expect: &NavMeshSettings) -> Result<NavMesh, Skip> {
    let buf = api::fsutil::read_capped(path, api::fsutil::MAX_ASSET_BYTES).map_err(Skip::Unreadable)?;
    parse(&buf, expect)
}

pub(super) enum Skip {
    OtherSettings,
    OtherVersion,
    Damaged(&'static str),
    Unreadable(String),
}

impl std::fmt::Display for Skip {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Skip::OtherSettings => write!(f, "baked with other navmesh settings"),
            Skip::OtherVersion => write!(f, "written by another mcnav version"),
            Skip::Damaged(why) => write!(f, "damaged ({why})"),
            Skip::Unreadable(why) => write!(f, "{why}"),
        }
    }
}

fn parse(buf: &[u8], expect: &NavMeshSettings) -> Result<NavMesh, Skip> {
    if buf.len() >= 8 && buf[..7] == MAGIC[..7] && buf[7] != MAGIC[7] {
        return Err(Skip::OtherVersion);
    }
    let body_len = buf.len().checked_sub(32).ok_or(Skip::Damaged("shorter than its checksum"))?;
    let (body, sum) = buf.split_at(body_len);
    if body.get(..8) != Some(&MAGIC[..]) {
        return Err(Skip::Damaged("not a navmesh cache of this version"));
    }
    if Sha256::digest(body).as_slice() != sum {
        return Err(Skip::Damaged("checksum mismatch"));
    }
    parse_body(&body[8..], expect).map_err(|e| e.unwrap_or(Skip::Damaged("malformed")))
}

/// `Err(None)`: malformed (after a good checksum only a writer bug or a forged file gets here).
fn parse_body(buf: &[u8], expect: &NavMeshSettings) -> Result<NavMesh, Option<Skip>> {
    let mut r = Reader { b: buf, i: 0 };
    let slen = r.u64().ok_or(None)? as usize;
    let settings: NavMeshSettings = serde_json::from_slice(r.take(slen).ok_or(None)?).map_err(|_| None)?;
    if &settings != expect {
        return Err(Some(Skip::OtherSettings));
    }
    let mut next = || r.u32().ok_or(None);
    let origin = [f32::from_bits(next()?), f32::from_bits(next()?)];
    let dims = [next()?, next()?];
    let col_start = r.u32s().ok_or(None)?;
    let node_y: Vec<f32> = r.u32s().ok_or(None)?.into_iter().map(f32::from_bits).collect();
    let node_col = r.u32s().ok_or(None)?;
    let flat = r.u32s().ok_or(None)?;
    let node_clearance: Vec<f32> = r.u32s().ok_or(None)?.into_iter().map(f32::from_bits).collect();
    let island = r.u32s().ok_or(None)?;
    let island_sizes = r.u32s().ok_or(None)?;
    let n = node_y.len();
    let cells = (dims[0] as usize).checked_mul(dims[1] as usize).ok_or(None)?;
    if col_start.len() != cells + 1 || node_col.len() != n || flat.len() != n * 8 || island.len() != n || node_clearance.len() != n || r.i != buf.len() {
        return Err(None);
    }
    // Every index must point inside its table, so no query can index out of bounds.
    let in_range = col_start.first() == Some(&0)
        && col_start.windows(2).all(|w| w[0] <= w[1])
        && col_start.last().is_some_and(|&l| l as usize == n)
        && node_col.iter().all(|&c| (c as usize) < cells)
        && flat.iter().all(|&l| l == NONE || (l as usize) < n)
        && island.iter().all(|&i| (i as usize) < island_sizes.len())
        && origin.iter().chain(&node_y).all(|v| v.is_finite())
        && node_clearance.iter().all(|v| !v.is_nan()); // a node far from every edge has clearance ∞
    if !in_range {
        return Err(None);
    }
    let links = flat.chunks_exact(8).map(|c| c.try_into().unwrap()).collect();
    Ok(NavMesh { settings, origin, dims, col_start, node_y, node_col, links, node_clearance, island, island_sizes })
}

struct Reader<'a> {
    b: &'a [u8],
    i: usize,
}
impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let s = self.b.get(self.i..self.i.checked_add(n)?)?;
        self.i += n;
        Some(s)
    }
    fn u32(&mut self) -> Option<u32> {
        Some(u32::from_le_bytes(self.take(4)?.try_into().ok()?))
    }
    fn u64(&mut self) -> Option<u64> {
        Some(u64::from_le_bytes(self.take(8)?.try_into().ok()?))
    }
    fn u32s(&mut self) -> Option<Vec<u32>> {
        let n = self.u64()? as usize;
        let raw = self.take(n.checked_mul(4)?)?;
        Some(raw.chunks_exact(4).map(|c| u32::from_le_bytes(c.try_into().unwrap())).collect())
    }
}
