use super::*;
use crate::scene::shapes::{box_mesh, floor_quad, scene_from};
use crate::scene::Scene;
use glam::{Vec2, Vec3};

fn blocks(floor: [f32; 4], solids: &[[f32; 4]]) -> Scene {
    let mut meshes = vec![floor_quad(floor[0], floor[1], floor[2], floor[3], 0.0, 0)];
    for b in solids {
        meshes.push(box_mesh(Vec3::new(b[0], 0.0, b[1]), Vec3::new(b[2], 2.5, b[3]), 0, 0));
    }
    scene_from(meshes, &[[0.8, 0.8, 0.8, 1.0]])
}

fn bake(s: &Scene) -> NavMesh {
    let tris: Vec<_> = s.triangles().collect();
    NavMesh::build(&tris, &NavMeshSettings::default()).unwrap()
}

/// Shortest path from s to g around a disk (radius r, centre c) that blocks the straight line; `free_angle` is the
/// angle at c between cs and cg measured on the side the path takes.
fn around_disk(s: Vec2, g: Vec2, c: Vec2, r: f32, free_angle: f32) -> f32 {
    let (ds, dg) = (s.distance(c), g.distance(c));
    let phi = free_angle - (r / ds).acos() - (r / dg).acos();
    (ds * ds - r * r).sqrt() + (dg * dg - r * r).sqrt() + r * phi
}

fn l_corridor() -> Scene {
    // Leg A: x∈[0,6], z∈[0,1]; leg B: x∈[5,6], z∈[-5,1]. Everything else in [-1,7]×[-6,2] is solid.
    blocks([-1.0, -6.0, 7.0, 2.0], &[[-1.0, 1.0, 7.0, 2.0], [-1.0, -6.0, 5.0, 0.0], [-1.0, 0.0, 0.0, 1.0], [6.0, -6.0, 7.0, 1.0], [5.0, -6.0, 6.0, -5.0]])
}

#[test]
fn l_corridor_geodesic_within_one_percent() {
    let nm = bake(&l_corridor());
    let (s, g) = (Vec3::new(0.5, 0.0, 0.5), Vec3::new(5.5, 0.0, -4.5));
    let d = nm.geodesic_distance(s, &[g]);
    let c = Vec2::new(5.0, 0.0);
    let (cs, cg) = (Vec2::new(s.x, s.z) - c, Vec2::new(g.x, g.z) - c);
    let short = cs.angle_to(cg).abs();
    let want = around_disk(Vec2::new(s.x, s.z), Vec2::new(g.x, g.z), c, 0.18, std::f32::consts::TAU - short);
    assert!((d - want).abs() / want <= 0.01, "geodesic {d} vs analytic {want}");
    // Same island, one main island in the corridor.
    assert_eq!(nm.island_of(s), nm.island_of(g));
}

#[test]
fn room_with_obstacle_geodesic_within_one_percent() {
    // 8×8 room, 2×2 pillar in the middle; start and goal on opposite sides of it.
    let walls = [[-1.0, -1.0, 9.0, 0.0], [-1.0, 8.0, 9.0, 9.0], [-1.0, 0.0, 0.0, 8.0], [8.0, 0.0, 9.0, 8.0], [3.0, 3.0, 5.0, 5.0]];
    let nm = bake(&blocks([-1.0, -1.0, 9.0, 9.0], &walls));
    let (s, g) = (Vec3::new(1.0, 0.0, 4.0), Vec3::new(7.0, 0.0, 4.2));
    let d = nm.geodesic_distance(s, &[g]);
    // Around the pillar: the eroded pillar is a rounded square; the path wraps the corners (3,3)…(5,3) or
    // (3,5)…(5,5). Analytic: tangent to the corner disk at (3,5), straight along z=5+r, tangent from (5,5).
    let r = 0.18;
    // Tangent from p to the corner disk (c, r), then the arc up to the disk's top point (angle +90°).
    let leg = |p: Vec2, c: Vec2| {
        let d = p.distance(c);
        let a = (p.y - c.y).atan2(p.x - c.x);
        let al = (r / d).acos();
        let wrap = |x: f32| (x + std::f32::consts::PI).rem_euclid(std::f32::consts::TAU) - std::f32::consts::PI;
        let half_pi = std::f32::consts::FRAC_PI_2;
        let tp = if wrap(a - al - half_pi).abs() < wrap(a + al - half_pi).abs() { a - al } else { a + al };
        (d * d - r * r).sqrt() + r * wrap(half_pi - tp).abs()
    };
    let want = leg(Vec2::new(1.0, 4.0), Vec2::new(3.0, 5.0)) + 2.0 + leg(Vec2::new(7.0, 4.2), Vec2::new(5.0, 5.0));
    assert!((want - 6.5569).abs() < 1e-3, "analytic {want}");
    assert!((d - want).abs() / want <= 0.01, "geodesic {d} vs analytic {want}");
}

#[test]
fn unreachable_is_infinite_and_path_none() {
    // Two rooms separated by a full wall.
    let nm = bake(&blocks(
        [-1.0, -1.0, 9.0, 5.0],
        &[[-1.0, -1.0, 9.0, 0.0], [-1.0, 4.0, 9.0, 5.0], [-1.0, 0.0, 0.0, 4.0], [8.0, 0.0, 9.0, 4.0], [3.9, 0.0, 4.1, 4.0]],
    ));
    let (a, b) = (Vec3::new(1.0, 0.0, 2.0), Vec3::new(7.0, 0.0, 2.0));
    assert!(nm.geodesic_distance(a, &[b]).is_infinite());
    assert!(nm.shortest_path(a, &[b]).is_none());
    assert_ne!(nm.island_of(a), nm.island_of(b));
    // Multi-goal: nearest reachable of several.
    let c = Vec3::new(2.0, 0.0, 2.0);
    let d = nm.geodesic_distance(a, &[b, c]);
    assert!((d - 1.0).abs() < 0.02, "{d}");
    // Nothing projects → ∞.
    assert!(nm.geodesic_distance(a, &[Vec3::new(100.0, 0.0, 100.0)]).is_infinite());
}

#[test]
fn path_stays_on_navmesh() {
    let nm = bake(&l_corridor());
    let path = nm.shortest_path(Vec3::new(0.5, 0.0, 0.5), &[Vec3::new(5.5, 0.0, -4.5)]).unwrap();
    assert!(path.len() >= 3);
    for w in path.windows(2) {
        for k in 0..=50 {
            let p = w[0].lerp(w[1], k as f32 / 50.0);
            // Every point along every segment projects onto the navmesh within half a cell.
            let q = nm.snap_point(p, nm.island_of(path[0])).unwrap();
            assert!(Vec2::new(q.x - p.x, q.z - p.z).length() < 0.026, "{p} off navmesh (snapped {q})");
        }
    }
}

#[test]
fn erosion_and_navigability() {
    let nm = bake(&l_corridor());
    assert!(nm.is_navigable(Vec3::new(0.5, 0.0, 0.5)));
    assert!(!nm.is_navigable(Vec3::new(0.5, 0.0, 0.1)), "within the radius of the wall");
    // The inside of a closed box is its own island (as in Recast); never the corridor's.
    assert_ne!(nm.island_of(Vec3::new(3.0, 0.0, -3.0)), nm.island_of(Vec3::new(0.5, 0.0, 0.5)), "inside a solid block");
    assert!(!nm.is_navigable(Vec3::new(0.5, 1.0, 0.5)), "too far above the floor");
    let isl = nm.island_of(Vec3::new(0.5, 0.0, 0.5));
    let snapped = nm.snap_point(Vec3::new(0.5, 0.0, 0.05), isl).unwrap();
    assert!((snapped.z - 0.18).abs() <= 0.031, "{snapped}: the walkable edge lies within one cell of the radius");
    // Area of the eroded L: cells are kept when their centre is at least r − cs/2 from a wall, so the walkable
    // edge sits 0.15 m from the walls: leg A 5.7 × 0.7 plus leg B below it 0.7 × 5.0.
    let want = 5.7 * 0.7 + 0.7 * 5.0;
    let a = nm.area_m2(isl);
    assert!((a - want).abs() / want < 0.03, "area {a} vs {want}");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    use rand::SeedableRng;
    for _ in 0..20 {
        let p = nm.random_point(&mut rng, isl).unwrap();
        assert!(nm.is_navigable(p));
    }
}

#[test]
fn steps_and_low_ceilings() {
    // A 0.15 m platform is reachable, a 0.3 m one is not; a 0.5 m high table top blocks the floor under it.
    let mut meshes = vec![floor_quad(-1.0, -1.0, 9.0, 3.0, 0.0, 0)];
    meshes.push(box_mesh(Vec3::new(2.0, 0.0, 0.0), Vec3::new(4.0, 0.15, 2.0), 0, 0));
    meshes.push(box_mesh(Vec3::new(5.0, 0.0, 0.0), Vec3::new(7.0, 0.3, 2.0), 0, 0));
    meshes.push(box_mesh(Vec3::new(0.0, 0.5, 0.0), Vec3::new(1.0, 0.55, 1.0), 0, 0));
    let nm = bake(&scene_from(meshes, &[[1.0; 4]]));
    let base = nm.island_of(Vec3::new(4.5, 0.0, 2.5)).unwrap();
    assert_eq!(nm.island_of(Vec3::new(3.0, 0.15, 1.0)), Some(base));
    assert_ne!(nm.island_of(Vec3::new(6.0, 0.3, 1.0)), Some(base));
    assert!(!nm.is_navigable(Vec3::new(0.5, 0.0, 0.5)), "under the table");
}

#[test]
fn cache_round_trip() {
    let s = l_corridor();
    let dir = tempfile::tempdir().unwrap();
    let a = NavMesh::for_scene(&s, &NavMeshSettings::default(), Some(dir.path())).unwrap();
    let files: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(files.len(), 1);
    let b = NavMesh::for_scene(&s, &NavMeshSettings::default(), Some(dir.path())).unwrap();
    assert_eq!(a.node_y, b.node_y);
    assert_eq!(a.links, b.links);
    let p = (Vec3::new(0.5, 0.0, 0.5), Vec3::new(5.5, 0.0, -4.5));
    assert_eq!(a.geodesic_distance(p.0, &[p.1]), b.geodesic_distance(p.0, &[p.1]));
}

#[test]
fn a_damaged_cache_file_is_rebuilt_never_trusted() {
    let s = l_corridor();
    let dir = tempfile::tempdir().unwrap();
    let settings = NavMeshSettings::default();
    let fresh = NavMesh::for_scene(&s, &settings, Some(dir.path())).unwrap();
    let path = std::fs::read_dir(dir.path()).unwrap().next().unwrap().unwrap().path();
    assert!(cache::load(&path, &settings).is_some(), "the file just written is read back");
    let good = std::fs::read(&path).unwrap();
    // Bit flips across the whole file (header, settings, grid, checksum) and truncations.
    let step = (good.len() / 97).max(1);
    let mut damaged: Vec<Vec<u8>> = (0..good.len())
        .step_by(step)
        .map(|i| {
            let mut b = good.clone();
            b[i] ^= 0x10;
            b
        })
        .collect();
    damaged.extend([0, 7, 40, good.len() / 2, good.len() - 1].map(|n| good[..n].to_vec()));
    for bytes in damaged {
        std::fs::write(&path, &bytes).unwrap();
        assert!(cache::load(&path, &settings).is_none(), "a damaged file is refused");
        let rebuilt = NavMesh::for_scene(&s, &settings, Some(dir.path())).unwrap();
        assert_eq!(rebuilt.node_y, fresh.node_y);
        assert_eq!(rebuilt.links, fresh.links);
        assert_eq!(std::fs::read(&path).unwrap(), good, "the rebuild rewrites the file");
    }
    let other = NavMeshSettings { agent_radius_m: settings.agent_radius_m + 0.05, ..settings.clone() };
    assert!(cache::load(&path, &other).is_none(), "a file baked with other settings is not used");
    // The public reader says why, naming the file.
    assert!(NavMesh::read_cache_file(&path, &settings).is_ok());
    let e = NavMesh::read_cache_file(&path, &other).unwrap_err();
    assert!(e.contains(&path.display().to_string()) && e.contains("other navmesh settings"), "{e}");
    std::fs::write(&path, &good[..good.len() - 1]).unwrap();
    let e = NavMesh::read_cache_file(&path, &settings).unwrap_err();
    assert!(e.contains("damaged (checksum mismatch)"), "{e}");
    // Not a regular file (a device that never ends): refused before reading, the bake goes on.
    let e = NavMesh::read_cache_file(std::path::Path::new("/dev/zero"), &settings).unwrap_err();
    assert!(e.contains("/dev/zero") && e.contains("regular file"), "{e}");
    assert!(cache::load(std::path::Path::new("/dev/zero"), &settings).is_none());
}

#[test]
fn one_far_off_vertex_is_refused_before_the_bake_allocates() {
    // A room, plus one vertex 200 km away (one flipped exponent bit in a real file did this).
    let mut s = l_corridor();
    let m = &mut s.meshes[0];
    let i = m.positions.len() as u32;
    m.positions.extend([[200_000.0, 0.0, 0.0], [200_000.0, 0.0, 0.1], [200_000.1, 0.0, 0.0]]);
    m.normals.extend([[0.0, 1.0, 0.0]; 3]);
    m.uvs.extend([[0.0, 0.0]; 3]);
    m.indices.extend([i, i + 1, i + 2]);
    let e = NavMesh::for_scene(&s, &NavMeshSettings::default(), None).unwrap_err();
    assert!(e.contains("navmesh cells") && e.contains("(200000.1, 0.0, 0.0)"), "{e}");
    // The room alone bakes.
    assert!(NavMesh::for_scene(&l_corridor(), &NavMeshSettings::default(), None).is_ok());
}
