//! Reading the Detour mesh: tiles, polygons and their detail triangles, and habitat-sim's island system.

use super::bake::{POLYFLAGS_DISABLED, POLYFLAGS_WALK};
use super::{sys, v3, Detour, Islands, PolyRef};
use glam::Vec3;

/// The tile and polygon of a reference known to be valid.
pub(super) fn tile_poly(d: &Detour, r: PolyRef) -> (&sys::dtMeshTile, &sys::dtPoly) {
    let mut tile: *const sys::dtMeshTile = std::ptr::null();
    let mut poly: *const sys::dtPoly = std::ptr::null();
    // SAFETY: callers pass references from this mesh (island system or Detour queries); both outputs are then
    // set to live objects owned by the mesh, which outlives the borrow of `d`.
    unsafe {
        (*d.mesh).getTileAndPolyByRefUnsafe(r, &mut tile, &mut poly);
        (&*tile, &*poly)
    }
}

pub(super) fn vert(tile: &sys::dtMeshTile, i: usize) -> Vec3 {
    // SAFETY: i < header.vertCount for every polygon vertex index Detour stores.
    unsafe { Vec3::new(*tile.verts.add(3 * i), *tile.verts.add(3 * i + 1), *tile.verts.add(3 * i + 2)) }
}

pub(super) fn poly_verts(d: &Detour, r: PolyRef) -> Vec<Vec3> {
    let (tile, poly) = tile_poly(d, r);
    (0..poly.vertCount as usize).map(|k| vert(tile, poly.verts[k] as usize)).collect()
}

/// The detail triangles of a polygon (habitat-sim's `getPolygonTriangles`).
pub(super) fn poly_triangles(d: &Detour, r: PolyRef) -> Vec<[Vec3; 3]> {
    let (tile, poly) = tile_poly(d, r);
    // SAFETY: the polygon lies in this tile, so its index is below polyCount, as are the detail mesh entries.
    unsafe {
        let ip = (poly as *const sys::dtPoly).offset_from(tile.polys) as usize;
        let pd = &*tile.detailMeshes.add(ip);
        (0..pd.triCount as usize)
            .map(|j| {
                let t = tile.detailTris.add(4 * (pd.triBase as usize + j));
                let mut tri = [Vec3::ZERO; 3];
                for (k, v) in tri.iter_mut().enumerate() {
                    let ti = *t.add(k) as usize;
                    *v = if ti < poly.vertCount as usize {
                        vert(tile, poly.verts[ti] as usize)
                    } else {
                        let b = 3 * (pd.vertBase as usize + ti - poly.vertCount as usize);
                        Vec3::new(*tile.detailVerts.add(b), *tile.detailVerts.add(b + 1), *tile.detailVerts.add(b + 2))
                    };
                }
                tri
            })
            .collect()
    }
}

pub(super) fn passes(d: &Detour, poly: &sys::dtPoly) -> bool {
    (poly.flags & d.filter.m_includeFlags) != 0 && (poly.flags & d.filter.m_excludeFlags) == 0
}

/// The island system, the tiles' bounds and the polygon count; disables zero-area polygons (habitat-sim's
/// `IslandSystem` constructor, then `removeZeroAreaPolys`).
pub(super) fn island_system(d: &Detour) -> (Islands, (Vec3, Vec3), usize) {
    let mut isl = Islands::default();
    let mut all = Vec::new();
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    // SAFETY: tiles and polygons are read through Detour's own accessors and counts.
    unsafe {
        let mesh = &*d.mesh;
        for it in 0..mesh.getMaxTiles() {
            let tile = mesh.getTile(it);
            if tile.is_null() || (*tile).header.is_null() {
                continue;
            }
            let h = &*(*tile).header;
            lo = lo.min(v3(h.bmin));
            hi = hi.max(v3(h.bmax));
            let base = mesh.getPolyRefBase(tile);
            for j in 0..h.polyCount as u32 {
                all.push(base | j);
            }
        }
        for &start in &all {
            if !mesh.isValidPolyRef(start) || isl.poly_island.contains_key(&start) {
                continue;
            }
            let id = isl.radius.len() as u32;
            let mut polys = vec![start];
            let mut verts = Vec::new();
            isl.poly_island.insert(start, id);
            let mut stack = vec![start];
            while let Some(r) = stack.pop() {
                let (tile, poly) = tile_poly(d, r);
                verts.extend((0..poly.vertCount as usize).map(|k| vert(tile, poly.verts[k] as usize)));
                let mut l = poly.firstLink;
                while l != sys::DT_NULL_LINK {
                    let link = &*tile.links.add(l as usize);
                    l = link.next;
                    let nr = link.ref_;
                    if nr == 0 || isl.poly_island.contains_key(&nr) {
                        continue;
                    }
                    let (_, np) = tile_poly(d, nr);
                    if !passes(d, np) {
                        continue;
                    }
                    isl.poly_island.insert(nr, id);
                    polys.push(nr);
                    stack.push(nr);
                }
            }
            let c = verts.iter().copied().sum::<Vec3>() / verts.len().max(1) as f32;
            isl.radius.push(verts.iter().map(|v| (*v - c).length()).fold(0.0, f32::max));
            isl.island_polys.push(polys);
        }
        isl.area = vec![0.0; isl.radius.len()];
        for &r in &all {
            let area: f32 = poly_triangles(d, r).iter().map(|t| 0.5 * (t[1] - t[0]).cross(t[2] - t[1]).length()).sum();
            let (_, poly) = tile_poly(d, r);
            if area < 1e-5 {
                (*d.mesh).setPolyFlags(r, POLYFLAGS_DISABLED);
            } else if poly.flags & POLYFLAGS_WALK != 0 {
                if let Some(&i) = isl.poly_island.get(&r) {
                    isl.area[i as usize] += area;
                }
            }
        }
    }
    (isl, (lo, hi), all.len())
}
