//! On-disk navmesh cache: a small versioned binary file keyed by scene geometry hash and bake settings.

use super::{NavMesh, NavMeshSettings};
use std::io::{Read, Write};
use std::path::Path;

const MAGIC: &[u8; 8] = b"MCNAVNM2";

pub(super) fn key(geometry_hash: &str, s: &NavMeshSettings) -> String {
    use sha2::{Digest, Sha256};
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
    // Write to a temporary name then rename, so a crash never leaves a truncated cache file.
    let tmp = dir.join(format!("{key}.navcache.tmp{}", std::process::id()));
    std::fs::File::create(&tmp)?.write_all(&w)?;
    std::fs::rename(&tmp, dir.join(format!("{key}.navcache")))
}

pub(super) fn load(path: &Path, expect: &NavMeshSettings) -> Option<NavMesh> {
    let mut buf = Vec::new();
    std::fs::File::open(path).ok()?.read_to_end(&mut buf).ok()?;
    let mut r = Reader { b: &buf, i: 0 };
    if r.take(8)? != MAGIC {
        return None;
    }
    let slen = r.u64()? as usize;
    let settings: NavMeshSettings = serde_json::from_slice(r.take(slen)?).ok()?;
    if &settings != expect {
        return None;
    }
    let origin = [f32::from_bits(r.u32()?), f32::from_bits(r.u32()?)];
    let dims = [r.u32()?, r.u32()?];
    let col_start = r.u32s()?;
    let node_y: Vec<f32> = r.u32s()?.into_iter().map(f32::from_bits).collect();
    let node_col = r.u32s()?;
    let flat = r.u32s()?;
    let node_clearance: Vec<f32> = r.u32s()?.into_iter().map(f32::from_bits).collect();
    let island = r.u32s()?;
    let island_sizes = r.u32s()?;
    let n = node_y.len();
    if col_start.len() != (dims[0] * dims[1]) as usize + 1 || node_col.len() != n || flat.len() != n * 8 || island.len() != n || node_clearance.len() != n {
        return None;
    }
    let links = flat.chunks_exact(8).map(|c| c.try_into().unwrap()).collect();
    Some(NavMesh { settings, origin, dims, col_start, node_y, node_col, links, node_clearance, island, island_sizes })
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
