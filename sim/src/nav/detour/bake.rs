//! The Recast bake, step for step as habitat-sim's `PathFinder::Impl::build` (`src/esp/nav/PathFinder.cpp`):
//! rasterise the walkable triangles, filter low-hanging obstacles, ledges and low spans, build the compact
//! heightfield, erode by the agent radius, watershed regions, contours, polygons, detail mesh, and one Detour tile.

use super::sys;
use super::RecastSettings;
use glam::Vec3;

/// habitat-sim's poly areas and flags (`PolyAreas`, `PolyFlags` in `PathFinder.cpp`).
pub(super) const POLYAREA_GROUND: u8 = 0;
pub(super) const POLYFLAGS_WALK: u16 = 0x01;
pub(super) const POLYFLAGS_DISABLED: u16 = 0x04;
pub(super) const POLYFLAGS_OFF_ISLAND: u16 = 0x08;

/// Frees everything the bake allocated, whatever step it stopped at (habitat-sim's `Workspace`).
struct Workspace {
    ctx: *mut sys::rcContext,
    solid: *mut sys::rcHeightfield,
    chf: *mut sys::rcCompactHeightfield,
    cset: *mut sys::rcContourSet,
    pmesh: *mut sys::rcPolyMesh,
    dmesh: *mut sys::rcPolyMeshDetail,
}

impl Drop for Workspace {
    fn drop(&mut self) {
        // SAFETY: each pointer is null or was returned by the matching Recast allocator and is freed once here.
        unsafe {
            sys::rcFreeHeightField(self.solid);
            sys::rcFreeCompactHeightfield(self.chf);
            sys::rcFreeContourSet(self.cset);
            sys::rcFreePolyMesh(self.pmesh);
            sys::rcFreePolyMeshDetail(self.dmesh);
            if !self.ctx.is_null() {
                sys::DeleteContext(self.ctx);
            }
        }
    }
}

/// One Detour tile's data (allocated with `dtAlloc`, so Detour may own and free it) and its size.
pub(super) struct TileData {
    pub data: *mut u8,
    pub size: i32,
}

/// Bake world-space triangles (Y up) into one Detour tile, or say which step failed.
pub(super) fn bake(tris: &[[Vec3; 3]], s: &RecastSettings) -> Result<TileData, String> {
    let tris: Vec<&[Vec3; 3]> = tris.iter().filter(|t| t.iter().all(|v| v.is_finite())).collect();
    if tris.is_empty() {
        return Err("no finite triangles to bake".into());
    }
    let verts: Vec<f32> = tris.iter().flat_map(|t| t.iter().flat_map(|v| [v.x, v.y, v.z])).collect();
    let nverts = (verts.len() / 3) as i32;
    let ntris = tris.len() as i32;
    let indices: Vec<i32> = (0..nverts).collect();
    let (mut bmin, mut bmax) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    for v in tris.iter().flat_map(|t| t.iter()) {
        bmin = bmin.min(*v);
        bmax = bmax.max(*v);
    }

    // Step 1: the build configuration (habitat-sim's conversions, `PathFinder.cpp` build()).
    // SAFETY: rcConfig is a plain C struct; all-zero is its documented initial state.
    let mut cfg: sys::rcConfig = unsafe { std::mem::zeroed() };
    cfg.cs = s.cell_size;
    cfg.ch = s.cell_height;
    cfg.walkableSlopeAngle = s.agent_max_slope;
    cfg.walkableHeight = (s.agent_height / cfg.ch).ceil() as i32;
    cfg.walkableClimb = (s.agent_max_climb / cfg.ch).floor() as i32;
    cfg.walkableRadius = (s.agent_radius / cfg.cs).ceil() as i32;
    cfg.maxEdgeLen = (s.edge_max_len / s.cell_size) as i32;
    cfg.maxSimplificationError = s.edge_max_error;
    cfg.minRegionArea = (s.region_min_size * s.region_min_size) as i32;
    cfg.mergeRegionArea = (s.region_merge_size * s.region_merge_size) as i32;
    cfg.maxVertsPerPoly = s.verts_per_poly as i32;
    cfg.detailSampleDist = if s.detail_sample_dist < 0.9 { 0.0 } else { s.cell_size * s.detail_sample_dist };
    cfg.detailSampleMaxError = s.cell_height * s.detail_sample_max_error;
    cfg.bmin = bmin.to_array();
    cfg.bmax = bmax.to_array();
    // SAFETY: bmin/bmax are 3 floats each; width/height are written.
    unsafe { sys::rcCalcGridSize(cfg.bmin.as_ptr(), cfg.bmax.as_ptr(), cfg.cs, &mut cfg.width, &mut cfg.height) };
    let cells = cfg.width as u64 * cfg.height as u64;
    if cells > crate::nav::MAX_CELLS {
        return Err(format!(
            "the scene spans {} x {} cells at {} m, more than {} (check for stray vertices)",
            cfg.width,
            cfg.height,
            cfg.cs,
            crate::nav::MAX_CELLS
        ));
    }
    if cfg.maxVertsPerPoly > sys::DT_VERTS_PER_POLYGON {
        return Err(format!("verts_per_poly {} > Detour's limit {}", cfg.maxVertsPerPoly, sys::DT_VERTS_PER_POLYGON));
    }

    // SAFETY: every Recast call below gets pointers to live, correctly sized buffers and the structures this
    // workspace owns; each return value is checked before the next step uses the result.
    unsafe {
        let mut ws = Workspace {
            ctx: sys::CreateContext(false),
            solid: std::ptr::null_mut(),
            chf: std::ptr::null_mut(),
            cset: std::ptr::null_mut(),
            pmesh: std::ptr::null_mut(),
            dmesh: std::ptr::null_mut(),
        };
        let ctx = ws.ctx;
        // Step 2: rasterise.
        ws.solid = sys::rcAllocHeightfield();
        if ws.solid.is_null() || !sys::rcCreateHeightfield(ctx, ws.solid, cfg.width, cfg.height, cfg.bmin.as_ptr(), cfg.bmax.as_ptr(), cfg.cs, cfg.ch) {
            return Err("could not create the solid heightfield (out of memory?)".into());
        }
        let mut areas = vec![0u8; ntris as usize];
        sys::rcMarkWalkableTriangles(ctx, cfg.walkableSlopeAngle, verts.as_ptr(), nverts, indices.as_ptr(), ntris, areas.as_mut_ptr());
        if !sys::rcRasterizeTriangles(ctx, verts.as_ptr(), nverts, indices.as_ptr(), areas.as_ptr(), ntris, ws.solid, cfg.walkableClimb) {
            return Err("could not rasterise the triangles".into());
        }
        // Step 3: filter walkable surfaces.
        if s.filter_low_hanging_obstacles {
            sys::rcFilterLowHangingWalkableObstacles(ctx, cfg.walkableClimb, ws.solid);
        }
        if s.filter_ledge_spans {
            sys::rcFilterLedgeSpans(ctx, cfg.walkableHeight, cfg.walkableClimb, ws.solid);
        }
        if s.filter_walkable_low_height_spans {
            sys::rcFilterWalkableLowHeightSpans(ctx, cfg.walkableHeight, ws.solid);
        }
        // Step 4: compact heightfield, erosion, watershed regions.
        ws.chf = sys::rcAllocCompactHeightfield();
        if ws.chf.is_null() || !sys::rcBuildCompactHeightfield(ctx, cfg.walkableHeight, cfg.walkableClimb, ws.solid, ws.chf) {
            return Err("could not build the compact heightfield".into());
        }
        if !sys::rcErodeWalkableArea(ctx, cfg.walkableRadius, ws.chf) {
            return Err("could not erode the walkable area".into());
        }
        if !sys::rcBuildDistanceField(ctx, ws.chf) {
            return Err("could not build the distance field".into());
        }
        if !sys::rcBuildRegions(ctx, ws.chf, 0, cfg.minRegionArea, cfg.mergeRegionArea) {
            return Err("could not build the watershed regions".into());
        }
        // Step 5: contours.
        ws.cset = sys::rcAllocContourSet();
        let wall_edges = sys::rcBuildContoursFlags_RC_CONTOUR_TESS_WALL_EDGES as i32;
        if ws.cset.is_null() || !sys::rcBuildContours(ctx, ws.chf, cfg.maxSimplificationError, cfg.maxEdgeLen, ws.cset, wall_edges) {
            return Err("could not build the contours".into());
        }
        // Step 6: polygons.
        ws.pmesh = sys::rcAllocPolyMesh();
        if ws.pmesh.is_null() || !sys::rcBuildPolyMesh(ctx, ws.cset, cfg.maxVertsPerPoly, ws.pmesh) {
            return Err("could not triangulate the contours".into());
        }
        // Step 7: detail mesh.
        ws.dmesh = sys::rcAllocPolyMeshDetail();
        if ws.dmesh.is_null() || !sys::rcBuildPolyMeshDetail(ctx, ws.pmesh, ws.chf, cfg.detailSampleDist, cfg.detailSampleMaxError, ws.dmesh) {
            return Err("could not build the detail mesh".into());
        }
        let pm = &mut *ws.pmesh;
        let dm = &*ws.dmesh;
        if pm.npolys == 0 {
            return Err("no walkable surface: the bake produced no polygons".into());
        }
        // Step 8: the Detour tile. Poly flags from areas as habitat-sim sets them.
        for i in 0..pm.npolys as usize {
            let a = pm.areas.add(i);
            if *a == sys::RC_WALKABLE_AREA {
                *a = POLYAREA_GROUND;
            }
            if *a == POLYAREA_GROUND {
                *pm.flags.add(i) = POLYFLAGS_WALK;
            }
        }
        let mut params: sys::dtNavMeshCreateParams = std::mem::zeroed();
        params.verts = pm.verts;
        params.vertCount = pm.nverts;
        params.polys = pm.polys;
        params.polyAreas = pm.areas;
        params.polyFlags = pm.flags;
        params.polyCount = pm.npolys;
        params.nvp = pm.nvp;
        params.detailMeshes = dm.meshes;
        params.detailVerts = dm.verts;
        params.detailVertsCount = dm.nverts;
        params.detailTris = dm.tris;
        params.detailTriCount = dm.ntris;
        params.walkableHeight = s.agent_height;
        params.walkableRadius = s.agent_radius;
        params.walkableClimb = s.agent_max_climb;
        params.bmin = pm.bmin;
        params.bmax = pm.bmax;
        params.cs = cfg.cs;
        params.ch = cfg.ch;
        params.buildBvTree = true;
        let mut data: *mut u8 = std::ptr::null_mut();
        let mut size = 0i32;
        if !sys::dtCreateNavMeshData(&mut params, &mut data, &mut size) || data.is_null() {
            return Err(format!("Detour could not make the tile ({} vertices, {} polygons; a single tile holds at most 65535 vertices)", pm.nverts, pm.npolys));
        }
        Ok(TileData { data, size })
    }
}
