use super::*;
use crate::scene::shapes::{box_mesh, floor_quad, scene_from};
use crate::scene::Scene;
use glam::Vec3;
use rand_chacha::ChaCha8Rng;

fn blocks(floor: [f32; 4], solids: &[[f32; 4]]) -> Scene {
    let mut meshes = vec![floor_quad(floor[0], floor[1], floor[2], floor[3], 0.0, 0)];
    for b in solids {
        meshes.push(box_mesh(Vec3::new(b[0], 0.0, b[1]), Vec3::new(b[2], 2.5, b[3]), 0, 0));
    }
    scene_from(meshes, &[[0.8, 0.8, 0.8, 1.0]])
}

fn settings() -> RecastSettings {
    RecastSettings { agent_radius: 0.18, agent_height: 0.88, ..RecastSettings::default() }
}

fn bake(s: &Scene) -> PathFinder {
    let tris: Vec<_> = s.triangles().collect();
    PathFinder::build(&tris, &settings()).unwrap()
}

fn l_corridor() -> Scene {
    // Leg A: x∈[0,6], z∈[0,1]; leg B: x∈[5,6], z∈[-5,1]. Everything else in [-1,7]×[-6,2] is solid.
    blocks([-1.0, -6.0, 7.0, 2.0], &[[-1.0, 1.0, 7.0, 2.0], [-1.0, -6.0, 5.0, 0.0], [-1.0, 0.0, 0.0, 1.0], [6.0, -6.0, 7.0, 1.0], [5.0, -6.0, 6.0, -5.0]])
}

/// Two rooms 4 × 3 m with a wall between them (x = 4..4.2, z 0..3) that has a 1 m door at z = 1..2.
fn two_rooms() -> Scene {
    blocks([0.0, 0.0, 8.2, 3.0], &[[4.0, 0.0, 4.2, 1.0], [4.0, 2.0, 4.2, 3.0]])
}

/// Detour's own answer, called directly: findNearestPoly, findPath, findStraightPath, summed segment lengths.
fn raw_detour_length(pf: &PathFinder, a: Vec3, b: Vec3) -> f32 {
    let d = pf.lock();
    unsafe {
        let ext = [2.0f32, 4.0, 2.0];
        let (mut ar, mut br) = (0u32, 0u32);
        let (mut ap, mut bp) = ([0f32; 3], [0f32; 3]);
        (*d.query).findNearestPoly(a.as_ref().as_ptr(), ext.as_ptr(), &d.filter, &mut ar, ap.as_mut_ptr());
        (*d.query).findNearestPoly(b.as_ref().as_ptr(), ext.as_ptr(), &d.filter, &mut br, bp.as_mut_ptr());
        let mut polys = [0u32; 256];
        let mut n = 0;
        let st = (*d.query).findPath(ar, br, ap.as_ptr(), bp.as_ptr(), &d.filter, polys.as_mut_ptr(), &mut n, 256);
        assert_eq!(st, sys::DT_SUCCESS);
        let mut pts = [0f32; 3 * 256];
        let mut m = 0;
        (*d.query).findStraightPath(
            a.as_ref().as_ptr(),
            b.as_ref().as_ptr(),
            polys.as_ptr(),
            n,
            pts.as_mut_ptr(),
            std::ptr::null_mut(),
            std::ptr::null_mut(),
            &mut m,
            256,
            0,
        );
        (1..m as usize).map(|i| Vec3::from_slice(&pts[3 * i..]).distance(Vec3::from_slice(&pts[3 * (i - 1)..]))).sum()
    }
}

#[test]
fn geodesic_equals_detours_own_find_path_and_straight_path() {
    let pf = bake(&l_corridor());
    let (s, g) = (Vec3::new(0.5, 0.0, 0.5), Vec3::new(5.5, 0.0, -4.5));
    let d = pf.geodesic_distance(s, &[g]);
    assert_eq!(d, raw_detour_length(&pf, s, g));
    // Around the corner at (5, 0), kept one radius off it by erosion: more than the straight line, less than
    // the two legs of the L.
    let legs = (5.0 - 0.5) + (0.5 + 4.5);
    assert!(d > s.distance(g) + 0.5 && d < legs, "{d}");
    let path = pf.find_path(&mut MultiGoal::new(&[g]), s).unwrap();
    assert!(path.points.len() >= 3, "the path turns the corner: {:?}", path.points);
    assert_eq!(path.points.first().copied(), Some(s));
    assert!(path.points.last().unwrap().distance(g) < 1e-4);
}

#[test]
fn multi_goal_is_the_minimum_over_goals_and_keeps_it_while_moving() {
    let pf = bake(&two_rooms());
    let goals = [Vec3::new(7.5, 0.0, 0.5), Vec3::new(1.0, 0.0, 2.5), Vec3::new(6.0, 0.0, 2.0), Vec3::new(50.0, 0.0, 50.0)];
    let mut mg = MultiGoal::new(&goals);
    for (i, x) in [0.5f32, 1.5, 2.5, 3.5, 5.0, 6.5].iter().enumerate() {
        let p = Vec3::new(*x, 0.0, 1.5);
        let want = goals[..3].iter().map(|g| pf.geodesic_distance(p, &[*g])).fold(f32::INFINITY, f32::min);
        let got = pf.find_path(&mut mg, p).unwrap();
        assert!((got.length_m - want).abs() < 1e-5, "step {i}: cached {} vs fresh {want}", got.length_m);
        assert_eq!(pf.geodesic_distance(p, &goals), got.length_m);
    }
    assert!(pf.geodesic_distance(Vec3::new(1.0, 0.0, 1.0), &[Vec3::new(50.0, 0.0, 50.0)]).is_infinite(), "nothing projects");
}

#[test]
fn islands_snap_and_random_points() {
    // Two separate floors 3 m apart.
    let s = scene_from(vec![floor_quad(0.0, 0.0, 3.0, 3.0, 0.0, 0), floor_quad(6.0, 0.0, 8.0, 2.0, 0.0, 0)], &[[0.8, 0.8, 0.8, 1.0]]);
    let pf = bake(&s);
    assert_eq!(pf.island_count(), 2);
    let (a, b) = (pf.island_of(Vec3::new(1.5, 0.0, 1.5)).unwrap(), pf.island_of(Vec3::new(7.0, 0.0, 1.0)).unwrap());
    assert_ne!(a, b);
    assert_eq!(pf.largest_island(), Some(a));
    // Eroded by 0.18 m: Recast rounds up to 4 cells of 5 cm and removes one more boundary cell, 0.25 m per side.
    let (area_a, area_b) = (pf.navigable_area(Some(a)), pf.navigable_area(Some(b)));
    assert!((area_a - 2.5 * 2.5).abs() < 0.05 && (area_b - 1.5 * 1.5).abs() < 0.05, "{area_a} {area_b}");
    assert!((pf.navigable_area(None) - area_a - area_b).abs() < 1e-3);
    assert!(pf.geodesic_distance(Vec3::new(1.5, 0.0, 1.5), &[Vec3::new(7.0, 0.0, 1.0)]).is_infinite());
    // Snapping near the gap: unrestricted it goes to the nearer floor, restricted to the island asked for.
    let q = Vec3::new(4.4, 0.0, 1.0);
    assert_eq!(pf.island_of(pf.snap_point(q, None).unwrap()), Some(a));
    let on_b = pf.snap_point(q, Some(b)).unwrap();
    assert_eq!(pf.island_of(on_b), Some(b));
    assert!(pf.snap_point(Vec3::new(30.0, 0.0, 30.0), None).is_none());
    assert!(pf.is_navigable(Vec3::new(1.5, 0.0, 1.5), 0.5));
    assert!(!pf.is_navigable(Vec3::new(1.5, 0.0, 0.05), 0.5), "within the radius of the edge");
    assert!(!pf.is_navigable(Vec3::new(1.5, 0.8, 1.5), 0.5), "too far above");
    // Random points: on the island asked for, the same for the same seed.
    let draw = |seed| {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..20).map(|_| pf.random_navigable_point(&mut rng, Some(b), 10).unwrap()).collect::<Vec<_>>()
    };
    let pts = draw(7);
    assert_eq!(pts, draw(7));
    assert_ne!(pts, draw(8));
    assert!(pts.iter().all(|p| pf.island_of(*p) == Some(b) && pf.is_navigable(*p, 0.5)), "{pts:?}");
    // The filter is restored after an island-restricted query.
    assert_eq!(pf.island_of(pf.snap_point(q, None).unwrap()), Some(a));
}

#[test]
fn try_step_slides_or_stops_at_walls() {
    let pf = bake(&two_rooms());
    // A step of 0.5 m at 45° into the left room's outer wall (x = 0; walkable edge at x = 0.25).
    let start = Vec3::new(0.4, 0.0, 1.0);
    let end = start + Vec3::new(-1.0, 0.0, 1.0) * 0.5 * std::f32::consts::FRAC_1_SQRT_2;
    let slid = pf.try_step(start, end, true);
    let stopped = pf.try_step(start, end, false);
    assert!((slid.x - 0.25).abs() < 0.03 && (slid.z - end.z).abs() < 0.02, "sliding keeps the motion along the wall: {slid} vs {end}");
    assert!((stopped.x - 0.25).abs() < 0.03 && (stopped.z - 1.15).abs() < 0.03, "no sliding stops where the ray meets the edge: {stopped}");
    // The navmesh surface is the top of the floor's voxels (one cell height, 0.2 m, above the floor), as in
    // habitat-sim.
    assert!((0.0..=0.21).contains(&slid.y), "{slid}");
    // On the segment from start to end.
    let flat = |v: Vec3| Vec3::new(v.x, 0.0, v.z);
    let t = flat(stopped - start).dot(flat(end - start)) / flat(end - start).length_squared();
    assert!(flat(start.lerp(end, t) - stopped).length() < 1e-3, "{stopped}");
    // A free move ends where it was sent, and is not a collision by habitat's rule.
    let free_end = Vec3::new(2.0, 0.0, 1.5);
    let free = pf.try_step(Vec3::new(1.75, 0.0, 1.5), free_end, false);
    assert!(flat(free - free_end).length() < 1e-4, "{free}");
    // Through the door to the other room.
    let through = pf.try_step(Vec3::new(3.7, 0.0, 1.5), Vec3::new(4.4, 0.0, 1.5), false);
    assert!(flat(through - Vec3::new(4.4, 0.0, 1.5)).length() < 1e-4, "{through}");
}

#[test]
fn navmesh_file_round_trips_byte_for_byte() {
    let pf = bake(&two_rooms());
    let bytes = pf.to_navmesh_bytes();
    let back = PathFinder::from_navmesh_bytes(&bytes).unwrap();
    assert_eq!(back.to_navmesh_bytes(), bytes);
    assert_eq!(back.settings(), pf.settings());
    assert_eq!((back.polygon_count(), back.island_count()), (pf.polygon_count(), pf.island_count()));
    let (a, b) = (Vec3::new(0.5, 0.0, 0.5), Vec3::new(7.5, 0.0, 2.5));
    assert_eq!(back.geodesic_distance(a, &[b]), pf.geodesic_distance(a, &[b]));
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("two_rooms.navmesh");
    write_navmesh_file(&pf, &path).unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), bytes);
    assert_eq!(read_navmesh_file(&path).unwrap().geodesic_distance(a, &[b]), pf.geodesic_distance(a, &[b]));
    let cloned = pf.clone();
    assert_eq!(cloned.geodesic_distance(a, &[b]), pf.geodesic_distance(a, &[b]));
}

/// The tile blob and params of a baked navmesh, taken through Detour (not through the writer).
fn tile_of(pf: &PathFinder) -> (Vec<u8>, u32, sys::dtNavMeshParams) {
    let d = pf.lock();
    unsafe {
        let mesh = &*d.mesh;
        let t = mesh.getTile(0);
        let data = std::slice::from_raw_parts((*t).data, (*t).dataSize as usize).to_vec();
        (data, mesh.getTileRef(t), *mesh.getParams())
    }
}

#[test]
fn a_file_in_habitat_sims_layout_loads() {
    let pf = bake(&two_rooms());
    let (tile, tile_ref, p) = tile_of(&pf);
    // PathFinder.cpp: NavMeshSetHeader {int magic = 'MSET'; int version; int numTiles; dtNavMeshParams params},
    // then NavMeshSettings (13 floats, 4 bools), then {dtTileRef tileRef; int dataSize} and the data per tile.
    let mut f: Vec<u8> = Vec::new();
    f.extend(0x4d534554i32.to_le_bytes()); // 'M' << 24 | 'S' << 16 | 'E' << 8 | 'T'
    assert_eq!(&f[..4], b"TESM");
    f.extend(2i32.to_le_bytes());
    f.extend(1i32.to_le_bytes());
    for v in [p.orig[0], p.orig[1], p.orig[2], p.tileWidth, p.tileHeight] {
        f.extend(v.to_le_bytes());
    }
    f.extend(p.maxTiles.to_le_bytes());
    f.extend(p.maxPolys.to_le_bytes());
    assert_eq!(f.len(), 40);
    // Distinct values, so a field read from the wrong offset shows.
    let vals = [0.05f32, 0.2, 1.5, 0.1, 0.2, 45.0, 20.0, 21.0, 12.0, 1.3, 6.0, 6.0, 1.0];
    for v in vals {
        f.extend(v.to_le_bytes());
    }
    f.extend([1u8, 0, 1, 0]);
    assert_eq!(f.len(), 96);
    f.extend(tile_ref.to_le_bytes());
    f.extend((tile.len() as i32).to_le_bytes());
    f.extend(&tile);
    let loaded = PathFinder::from_navmesh_bytes(&f).unwrap();
    let s = loaded.settings();
    assert_eq!((s.cell_size, s.cell_height, s.agent_height, s.agent_radius, s.agent_max_climb, s.agent_max_slope), (0.05, 0.2, 1.5, 0.1, 0.2, 45.0));
    assert_eq!((s.region_min_size, s.region_merge_size, s.edge_max_len, s.edge_max_error, s.verts_per_poly), (20.0, 21.0, 12.0, 1.3, 6.0));
    assert_eq!((s.detail_sample_dist, s.detail_sample_max_error), (6.0, 1.0));
    assert_eq!(
        (s.filter_low_hanging_obstacles, s.filter_ledge_spans, s.filter_walkable_low_height_spans, s.include_static_objects),
        (true, false, true, false)
    );
    let (a, b) = (Vec3::new(0.5, 0.0, 0.5), Vec3::new(7.5, 0.0, 2.5));
    assert_eq!(loaded.geodesic_distance(a, &[b]), pf.geodesic_distance(a, &[b]));
    // Version 1: no settings record; habitat-sim assumes the defaults.
    let mut v1 = f[..40].to_vec();
    v1[4..8].copy_from_slice(&1i32.to_le_bytes());
    v1.extend(&f[96..]);
    let old = PathFinder::from_navmesh_bytes(&v1).unwrap();
    assert_eq!(old.settings(), &RecastSettings::default());
    assert_eq!(old.geodesic_distance(a, &[b]), pf.geodesic_distance(a, &[b]));
}

#[test]
fn damaged_navmesh_files_are_refused_with_the_reason() {
    let pf = bake(&two_rooms());
    let good = pf.to_navmesh_bytes();
    let err = |b: &[u8]| PathFinder::from_navmesh_bytes(b).unwrap_err();
    assert!(err(b"glTF....").contains("MSET"), "{}", err(b"glTF...."));
    let mut v = good.clone();
    v[4] = 9;
    assert!(err(&v).contains("version 9"), "{}", err(&v));
    assert!(err(&good[..good.len() - 10]).contains("truncated"), "{}", err(&good[..good.len() - 10]));
    // A polygon vertex index out of range, inside the tile (header 100 bytes, then the vertices, then polygons).
    let tile_at = 96 + 8;
    let vert_count = i32::from_le_bytes(good[tile_at + 28..tile_at + 32].try_into().unwrap()) as usize;
    let poly0 = tile_at + 100 + 12 * vert_count;
    let mut v = good.clone();
    v[poly0 + 4..poly0 + 6].copy_from_slice(&60000u16.to_le_bytes());
    let e = err(&v);
    assert!(e.contains("tile 0") && e.contains("polygon 0 vertex 0 = 60000"), "{e}");
    // A tile magic that is not Detour's.
    let mut v = good.clone();
    v[tile_at] ^= 0xff;
    assert!(err(&v).contains("tile magic"), "{}", err(&v));
    // A count larger than the data.
    let mut v = good.clone();
    v[tile_at + 24..tile_at + 28].copy_from_slice(&100000i32.to_le_bytes());
    assert!(err(&v).contains("bytes but its"), "{}", err(&v));
}

#[test]
fn settings_are_validated() {
    assert!(RecastSettings::default().validate().is_ok());
    let e = RecastSettings { verts_per_poly: 7.0, ..Default::default() }.validate().unwrap_err();
    assert!(e.contains("verts_per_poly"), "{e}");
    let e = RecastSettings { cell_size: 0.0, ..Default::default() }.validate().unwrap_err();
    assert!(e.contains("cell_size"), "{e}");
    assert!(PathFinder::build(&[], &RecastSettings::default()).unwrap_err().contains("no finite triangles"));
}

#[test]
fn a_sibling_navmesh_file_is_used_when_asked_and_bakes_are_cached_as_navmesh_files() {
    let dir = tempfile::tempdir().unwrap();
    let mut scene = two_rooms();
    scene.source = dir.path().join("home.basis.glb");
    assert_eq!(sibling_navmeshes(&scene.source), vec![dir.path().join("home.basis.navmesh"), dir.path().join("home.navmesh")]);
    // A navmesh for another body, saved beside the scene as HM3D ships them.
    let other = RecastSettings { agent_radius: 0.4, ..settings() };
    let file_pf = PathFinder::build(&scene.triangles().collect::<Vec<_>>(), &other).unwrap();
    write_navmesh_file(&file_pf, &dir.path().join("home.basis.navmesh")).unwrap();
    let cache = dir.path().join("cache");
    let file_cfg = NavmeshConfig { source: NavmeshSource::File, ..Default::default() };
    let (pf, origin) = PathFinder::for_scene(&scene, &file_cfg, &settings(), Some(&cache)).unwrap();
    assert_eq!(origin, NavmeshOrigin::File(dir.path().join("home.basis.navmesh")));
    assert_eq!(pf.settings().agent_radius, 0.4, "the file is used as it is");
    // Rebuild ignores the file, bakes for the body and caches the bake in the same format.
    let (pf, origin) = PathFinder::for_scene(&scene, &NavmeshConfig::default(), &settings(), Some(&cache)).unwrap();
    assert_eq!((origin, pf.settings().agent_radius), (NavmeshOrigin::Baked, 0.18));
    let cached: Vec<_> = std::fs::read_dir(&cache).unwrap().map(|e| e.unwrap().path()).collect();
    assert_eq!(cached.len(), 1);
    assert!(cached[0].extension().is_some_and(|e| e == "navmesh"));
    let (again, origin) = PathFinder::for_scene(&scene, &NavmeshConfig::default(), &settings(), Some(&cache)).unwrap();
    assert_eq!(origin, NavmeshOrigin::Cache(cached[0].clone()));
    assert_eq!(again.to_navmesh_bytes(), pf.to_navmesh_bytes());
    // A damaged cache file is rebaked and rewritten; a damaged sibling file is an error naming it.
    std::fs::write(&cached[0], b"MSET but not really").unwrap();
    let (_, origin) = PathFinder::for_scene(&scene, &NavmeshConfig::default(), &settings(), Some(&cache)).unwrap();
    assert_eq!(origin, NavmeshOrigin::Baked);
    assert_eq!(std::fs::read(&cached[0]).unwrap(), pf.to_navmesh_bytes());
    std::fs::write(dir.path().join("home.basis.navmesh"), b"garbage!").unwrap();
    let e = PathFinder::for_scene(&scene, &file_cfg, &settings(), None).unwrap_err();
    assert!(e.contains("home.basis.navmesh") && e.contains("MSET"), "{e}");
}

#[test]
fn the_body_moves_with_habitats_step_filter_and_collision_rule() {
    use crate::body::{Action, BodySpec, BodyState, Motion};
    let pf = bake(&two_rooms());
    let spec = BodySpec { motion: Motion::Navmesh, ..BodySpec::default() };
    // Facing the outer wall x = 0 (yaw +90° faces −X), 1.05 m from it: the walkable edge is at x = 0.25.
    let mut st = BodyState::new(Vec3::new(1.05, 0.0, 1.5), std::f32::consts::FRAC_PI_2);
    let outs: Vec<_> = (0..5).map(|_| st.step_on_navmesh(Action::MoveForward, &spec, &pf)).collect();
    assert!(outs[..3].iter().all(|o| !o.collided), "{outs:?}");
    assert!(outs[3..].iter().all(|o| o.collided), "{outs:?}");
    assert!((st.position.x - 0.25).abs() < 0.03, "{}", st.position);
    assert!(outs[4].moved_m < 1e-3, "{outs:?}");
    // Turns never collide and do not move the body.
    let before = st.position;
    assert!(!st.step_on_navmesh(Action::TurnLeft, &spec, &pf).collided);
    assert_eq!(st.position, before);
    // Stopped on the wall edge, the body can leave it: straight back, and at 60° from the wall.
    for _ in 0..5 {
        st.step_on_navmesh(Action::TurnLeft, &spec, &pf);
    }
    let back = st.step_on_navmesh(Action::MoveForward, &spec, &pf);
    assert!(!back.collided && (back.moved_m - 0.25).abs() < 1e-3, "{back:?} at {}", st.position);
    let mut st = BodyState::new(Vec3::new(1.05, 0.0, 1.5), std::f32::consts::FRAC_PI_2);
    for _ in 0..5 {
        st.step_on_navmesh(Action::MoveForward, &spec, &pf);
    }
    for _ in 0..4 {
        st.step_on_navmesh(Action::TurnLeft, &spec, &pf); // yaw 90° + 120° = 210°: away from the wall, 60° to it
    }
    let away = st.step_on_navmesh(Action::MoveForward, &spec, &pf);
    assert!(!away.collided && (away.moved_m - 0.25).abs() < 1e-3, "{away:?} at {}", st.position);
}
