//! habitat-sim's `.navmesh` container (`PathFinder::Impl::loadNavMesh` / `saveNavMesh`), little-endian as the
//! structs are written on x86:
//!
//! | bytes | field |
//! |---|---|
//! | 0..4 | `magic` = `'M'<<24 \| 'S'<<16 \| 'E'<<8 \| 'T'` (the bytes `TESM`) |
//! | 4..8 | `version`, 1 or 2 |
//! | 8..12 | `numTiles` |
//! | 12..40 | `dtNavMeshParams`: `orig[3]`, `tileWidth`, `tileHeight` (f32), `maxTiles`, `maxPolys` (i32) |
//! | 40..96 | version 2 only: `NavMeshSettings`, 13 f32 then 4 bools (habitat-sim before 2023 had 3 bools and one padding byte) |
//! | then, per tile | `tileRef` (u32), `dataSize` (i32), then `dataSize` bytes of Detour tile data |
//!
//! Tile data is checked before Detour sees it (magic, version, section sizes against `dataSize`, every vertex,
//! neighbour, detail and BV-tree index in range), so a damaged file is an error naming the file and the field,
//! never a crash.

use super::{sys, PathFinder, RecastSettings};
use std::path::Path;

const MAGIC: i32 = (b'M' as i32) << 24 | (b'S' as i32) << 16 | (b'E' as i32) << 8 | b'T' as i32;
const VERSION: i32 = 2;
/// Size of the version-2 settings record.
const SETTINGS_BYTES: usize = 56;

/// Read a `.navmesh` file (habitat-sim's layout, versions 1 and 2). Version 1 carries no settings; habitat-sim
/// then assumes the defaults, and so does this.
pub fn read_navmesh_file(path: &Path) -> Result<PathFinder, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    PathFinder::from_navmesh_bytes(&bytes).map_err(|e| format!("{}: {e}", path.display()))
}

/// Write `pf` as a version-2 `.navmesh` file (atomically).
pub fn write_navmesh_file(pf: &PathFinder, path: &Path) -> Result<(), String> {
    api::fsutil::write_atomic(path, &pf.to_navmesh_bytes()).map_err(|e| format!("{}: {e}", path.display()))
}

struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], String> {
        if self.b.len() - self.at < n {
            return Err(format!("truncated at byte {}: {what} needs {n} bytes, {} left", self.at, self.b.len() - self.at));
        }
        let s = &self.b[self.at..self.at + n];
        self.at += n;
        Ok(s)
    }
    fn i32(&mut self, what: &str) -> Result<i32, String> {
        Ok(i32::from_le_bytes(self.take(4, what)?.try_into().unwrap()))
    }
    fn f32(&mut self, what: &str) -> Result<f32, String> {
        Ok(f32::from_le_bytes(self.take(4, what)?.try_into().unwrap()))
    }
}

fn settings_from(b: &[u8]) -> RecastSettings {
    let f = |i: usize| f32::from_le_bytes(b[4 * i..4 * i + 4].try_into().unwrap());
    let flag = |i: usize| b[52 + i] != 0;
    RecastSettings {
        cell_size: f(0),
        cell_height: f(1),
        agent_height: f(2),
        agent_radius: f(3),
        agent_max_climb: f(4),
        agent_max_slope: f(5),
        region_min_size: f(6),
        region_merge_size: f(7),
        edge_max_len: f(8),
        edge_max_error: f(9),
        verts_per_poly: f(10),
        detail_sample_dist: f(11),
        detail_sample_max_error: f(12),
        filter_low_hanging_obstacles: flag(0),
        filter_ledge_spans: flag(1),
        filter_walkable_low_height_spans: flag(2),
        include_static_objects: flag(3),
    }
}

fn settings_bytes(s: &RecastSettings) -> Vec<u8> {
    let mut w = Vec::with_capacity(SETTINGS_BYTES);
    for v in [
        s.cell_size,
        s.cell_height,
        s.agent_height,
        s.agent_radius,
        s.agent_max_climb,
        s.agent_max_slope,
        s.region_min_size,
        s.region_merge_size,
        s.edge_max_len,
        s.edge_max_error,
        s.verts_per_poly,
        s.detail_sample_dist,
        s.detail_sample_max_error,
    ] {
        w.extend(v.to_le_bytes());
    }
    w.extend([s.filter_low_hanging_obstacles as u8, s.filter_ledge_spans as u8, s.filter_walkable_low_height_spans as u8, s.include_static_objects as u8]);
    w
}

fn align4(n: usize) -> usize {
    (n + 3) & !3
}

fn rd_i32(b: &[u8], at: usize) -> i32 {
    i32::from_le_bytes(b[at..at + 4].try_into().unwrap())
}
fn rd_u32(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().unwrap())
}
fn rd_u16(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes(b[at..at + 2].try_into().unwrap())
}

/// Check one tile's data as `dtNavMesh::addTile` will read it (layout of `dtCreateNavMeshData`).
fn check_tile(b: &[u8]) -> Result<(), String> {
    use std::mem::size_of;
    let hdr = size_of::<sys::dtMeshHeader>();
    if b.len() < hdr {
        return Err(format!("tile data is {} bytes, shorter than its {hdr}-byte header", b.len()));
    }
    let (magic, version) = (rd_i32(b, 0), rd_i32(b, 4));
    if magic != sys::DT_NAVMESH_MAGIC {
        return Err(format!("tile magic {magic:#x}, expected Detour's 'DNAV' ({:#x})", sys::DT_NAVMESH_MAGIC));
    }
    if version != sys::DT_NAVMESH_VERSION {
        return Err(format!("tile version {version}, expected Detour's {}", sys::DT_NAVMESH_VERSION));
    }
    // polyCount, vertCount, maxLinkCount, detailMeshCount, detailVertCount, detailTriCount, bvNodeCount,
    // offMeshConCount, offMeshBase (after magic, version, x, y, layer, userId).
    let counts: Vec<i32> = (0..9).map(|k| rd_i32(b, 24 + 4 * k)).collect();
    let names =
        ["polyCount", "vertCount", "maxLinkCount", "detailMeshCount", "detailVertCount", "detailTriCount", "bvNodeCount", "offMeshConCount", "offMeshBase"];
    if let Some(k) = counts.iter().position(|&c| !(0..=1 << 24).contains(&c)) {
        return Err(format!("tile header {} = {} is out of range", names[k], counts[k]));
    }
    let c: Vec<usize> = counts.iter().map(|&v| v as usize).collect();
    let (polys, verts, links, dmeshes, dverts, dtris, bvnodes, offmesh) = (c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]);
    let sizes = [
        ("vertices", 12 * verts),
        ("polygons", size_of::<sys::dtPoly>() * polys),
        ("links", size_of::<sys::dtLink>() * links),
        ("detail meshes", size_of::<sys::dtPolyDetail>() * dmeshes),
        ("detail vertices", 12 * dverts),
        ("detail triangles", 4 * dtris),
        ("BV tree", size_of::<sys::dtBVNode>() * bvnodes),
        ("off-mesh connections", size_of::<sys::dtOffMeshConnection>() * offmesh),
    ];
    let mut at = align4(hdr);
    let mut start = [0usize; 8];
    for (k, (what, n)) in sizes.iter().enumerate() {
        start[k] = at;
        at += align4(*n);
        if at > b.len() {
            return Err(format!("tile data is {} bytes but its {what} end at byte {at}", b.len()));
        }
    }
    if c[8] > polys || dmeshes < c[8] {
        return Err(format!("tile offMeshBase {} exceeds polyCount {polys} or detailMeshCount {dmeshes}", c[8]));
    }
    let psz = size_of::<sys::dtPoly>();
    for p in 0..polys {
        let o = start[1] + p * psz;
        let nv = b[o + 28 + 2] as usize; // after firstLink (4), verts (12), neis (12), flags (2)
        if nv > sys::DT_VERTS_PER_POLYGON as usize {
            return Err(format!("polygon {p} has {nv} vertices, more than {}", sys::DT_VERTS_PER_POLYGON));
        }
        for k in 0..nv {
            let v = rd_u16(b, o + 4 + 2 * k) as usize;
            if v >= verts {
                return Err(format!("polygon {p} vertex {k} = {v}, but the tile has {verts} vertices"));
            }
            let nei = rd_u16(b, o + 16 + 2 * k);
            if nei != 0 && nei & sys::DT_EXT_LINK == 0 && nei as usize > polys {
                return Err(format!("polygon {p} neighbour {k} = {nei}, but the tile has {polys} polygons"));
            }
        }
        if p < dmeshes {
            let d = start[3] + p * size_of::<sys::dtPolyDetail>();
            let (vb, tb, vc, tc) = (rd_u32(b, d) as usize, rd_u32(b, d + 4) as usize, b[d + 8] as usize, b[d + 9] as usize);
            if vb + vc > dverts || tb + tc > dtris {
                return Err(format!(
                    "polygon {p}'s detail mesh (vertices {vb}+{vc}, triangles {tb}+{tc}) exceeds the tile's {dverts} detail vertices or {dtris} triangles"
                ));
            }
            for t in tb..tb + tc {
                for k in 0..3 {
                    let i = b[start[5] + 4 * t + k] as usize;
                    if i >= nv + vc {
                        return Err(format!("detail triangle {t} of polygon {p} indexes vertex {i} of {}", nv + vc));
                    }
                }
            }
        }
    }
    let bsz = size_of::<sys::dtBVNode>();
    for n in 0..bvnodes {
        let i = rd_i32(b, start[6] + n * bsz + 12);
        let leaf_ok = i >= 0 && (i as usize) < polys;
        let escape_ok = i < 0 && n + ((-i) as usize) <= bvnodes;
        if !(leaf_ok || escape_ok) {
            return Err(format!("BV-tree node {n} index {i} is out of range ({polys} polygons, {bvnodes} nodes)"));
        }
    }
    for k in 0..offmesh {
        let o = start[7] + k * size_of::<sys::dtOffMeshConnection>();
        let poly = rd_u16(b, o + 28) as usize;
        if poly >= polys {
            return Err(format!("off-mesh connection {k} names polygon {poly} of {polys}"));
        }
    }
    Ok(())
}

impl PathFinder {
    /// Parse habitat-sim's `.navmesh` bytes.
    pub fn from_navmesh_bytes(bytes: &[u8]) -> Result<PathFinder, String> {
        let mut r = Reader { b: bytes, at: 0 };
        let magic = r.i32("magic")?;
        if magic != MAGIC {
            return Err(format!("not a habitat-sim navmesh: magic {:?}, expected 'MSET' (bytes \"TESM\")", String::from_utf8_lossy(&bytes[..4])));
        }
        let version = r.i32("version")?;
        if !(1..=VERSION).contains(&version) {
            return Err(format!("navmesh version {version}: expected 1 or 2"));
        }
        let num_tiles = r.i32("numTiles")?;
        if !(0..=1 << 22).contains(&num_tiles) {
            return Err(format!("numTiles {num_tiles} is out of range"));
        }
        // SAFETY: dtNavMeshParams is plain data.
        let mut params: sys::dtNavMeshParams = unsafe { std::mem::zeroed() };
        for k in 0..3 {
            params.orig[k] = r.f32("params.orig")?;
        }
        params.tileWidth = r.f32("params.tileWidth")?;
        params.tileHeight = r.f32("params.tileHeight")?;
        params.maxTiles = r.i32("params.maxTiles")?;
        params.maxPolys = r.i32("params.maxPolys")?;
        if !(params.maxTiles >= 1 && params.maxPolys >= 1 && params.maxTiles <= 1 << 22 && params.maxPolys <= 1 << 22) {
            return Err(format!("params.maxTiles {} / maxPolys {} out of range", params.maxTiles, params.maxPolys));
        }
        let settings = if version >= 2 { settings_from(r.take(SETTINGS_BYTES, "the NavMeshSettings record")?) } else { RecastSettings::default() };
        let mut tiles = Vec::new();
        for i in 0..num_tiles {
            let tile_ref = r.i32(&format!("tile {i} tileRef"))? as u32;
            let size = r.i32(&format!("tile {i} dataSize"))?;
            if tile_ref == 0 || size == 0 {
                break; // habitat-sim stops reading here
            }
            if size < 0 {
                return Err(format!("tile {i} dataSize {size} is negative"));
            }
            let data = r.take(size as usize, &format!("tile {i} data"))?;
            check_tile(data).map_err(|e| format!("tile {i}: {e}"))?;
            tiles.push((tile_ref, data));
        }
        // SAFETY: the mesh is initialised from checked parameters; each tile's data was checked above and is
        // copied into a dtAlloc buffer the mesh then owns (DT_TILE_FREE_DATA) or that is freed on refusal.
        unsafe {
            let mesh = sys::dtAllocNavMesh();
            if mesh.is_null() {
                return Err("could not allocate the Detour navmesh".into());
            }
            let status = (*mesh).init(&params);
            if status & sys::DT_FAILURE != 0 {
                sys::dtFreeNavMesh(mesh);
                return Err(format!("Detour refused the navmesh parameters (status {status:#x})"));
            }
            for (i, (tile_ref, data)) in tiles.iter().enumerate() {
                let buf = sys::dtAlloc(data.len(), sys::dtAllocHint_DT_ALLOC_PERM) as *mut u8;
                if buf.is_null() {
                    sys::dtFreeNavMesh(mesh);
                    return Err("out of memory for a navmesh tile".into());
                }
                std::ptr::copy_nonoverlapping(data.as_ptr(), buf, data.len());
                let status = (*mesh).addTile(buf, data.len() as i32, sys::dtTileFlags_DT_TILE_FREE_DATA as i32, *tile_ref, std::ptr::null_mut());
                if status & sys::DT_FAILURE != 0 {
                    sys::dtFree(buf as *mut _);
                    sys::dtFreeNavMesh(mesh);
                    return Err(format!("tile {i}: Detour refused it (status {status:#x}: wrong tile reference {tile_ref:#x} or slot taken)"));
                }
            }
            PathFinder::with_mesh(mesh, settings)
        }
    }

    /// habitat-sim's version-2 `.navmesh` bytes.
    pub fn to_navmesh_bytes(&self) -> Vec<u8> {
        let d = self.lock();
        let mut w = Vec::new();
        // SAFETY: tiles are read through Detour's accessors; each tile's data is `dataSize` bytes it owns.
        unsafe {
            let mesh = &*d.mesh;
            let tiles: Vec<*const sys::dtMeshTile> =
                (0..mesh.getMaxTiles()).map(|i| mesh.getTile(i)).filter(|t| !t.is_null() && !(**t).header.is_null() && (**t).dataSize > 0).collect();
            let p = &*mesh.getParams();
            w.extend(MAGIC.to_le_bytes());
            w.extend(VERSION.to_le_bytes());
            w.extend((tiles.len() as i32).to_le_bytes());
            for v in p.orig {
                w.extend(v.to_le_bytes());
            }
            w.extend(p.tileWidth.to_le_bytes());
            w.extend(p.tileHeight.to_le_bytes());
            w.extend(p.maxTiles.to_le_bytes());
            w.extend(p.maxPolys.to_le_bytes());
            w.extend(settings_bytes(&self.settings));
            for t in tiles {
                w.extend(mesh.getTileRef(t).to_le_bytes());
                w.extend((*t).dataSize.to_le_bytes());
                w.extend_from_slice(std::slice::from_raw_parts((*t).data, (*t).dataSize as usize));
            }
        }
        w
    }
}
