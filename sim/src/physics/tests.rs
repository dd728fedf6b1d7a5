//! Body moves against analytic scenes: steps, slopes, walls with and without sliding, ledges and holes.

use super::test_scenes::*;
use super::*;

const FWD: Vec3 = Vec3::new(0.0, 0.0, -0.25);

fn body() -> BodyShape {
    BodyShape::default()
}

/// A wall whose face towards the origin is the plane z = -2.
fn wall_scene() -> CollisionWorld {
    CollisionWorld::new(&floor_with(&[(Vec3::new(-9.0, 0.0, -2.2), Vec3::new(9.0, 2.5, -2.0))])).unwrap()
}

fn walk(w: &CollisionWorld, start: Vec3, delta: Vec3, sliding: bool, n: usize) -> Vec<MoveResult> {
    let mut p = start;
    (0..n)
        .map(|_| {
            let r = w.move_body(&body(), p, delta, sliding);
            p = r.end;
            r
        })
        .collect()
}

#[test]
fn free_move_is_exact_and_not_collided() {
    let w = wall_scene();
    let r = w.move_body(&body(), Vec3::ZERO, FWD, false);
    assert!(!r.collided, "{r:?}");
    assert!((r.end - Vec3::new(0.0, 0.0, -0.25)).length() < 1e-4, "{r:?}");
    assert!(r.end.y.abs() < 1e-4);
}

#[test]
fn wall_stops_body_and_it_never_crosses() {
    let w = wall_scene();
    for sliding in [false, true] {
        let rs = walk(&w, Vec3::ZERO, FWD, sliding, 30);
        for r in &rs {
            assert!(r.end.z - 0.18 >= -2.0 - 1e-4, "crossed the wall: {r:?}");
            assert!(r.end.y.abs() < 1e-3, "{r:?}");
        }
        // 2 - 0.18 - skin = 1.815 m reachable: 7 free steps, then collisions.
        assert!(rs[..7].iter().all(|r| !r.collided), "{rs:?}");
        assert!(rs[7].collided && rs[8..].iter().all(|r| r.collided), "{rs:?}");
        let gap = rs.last().unwrap().end.z - 0.18 - (-2.0);
        assert!(gap > SKIN_M - 1e-4 && gap < 2.0 * SKIN_M + 2e-3, "gap {gap}");
    }
}

#[test]
fn sliding_along_wall_at_45_degrees() {
    let w = wall_scene();
    let d = Vec3::new(-1.0, 0.0, -1.0).normalize() * 0.25;
    let rs = walk(&w, Vec3::ZERO, d, true, 30);
    let hit = rs.iter().position(|r| r.collided).expect("never hit the wall");
    // After contact every step slides along −X by ~0.25·cos45.
    for pair in rs[hit + 1..].windows(2) {
        let (a, b) = (pair[0].end, pair[1].end);
        let dx = a.x - b.x;
        assert!(dx > 0.15 && dx < 0.19, "slide dx {dx}");
        let gap = b.z - 0.18 - (-2.0);
        assert!(gap > SKIN_M - 1e-4 && gap < 2.0 * SKIN_M + 2e-3, "gap {gap}: {b:?}");
    }
    assert!(rs[hit + 1..].iter().all(|r| r.collided));
}

#[test]
fn no_sliding_stops_at_contact_but_moves_parallel() {
    let w = wall_scene();
    let d = Vec3::new(-1.0, 0.0, -1.0).normalize() * 0.25;
    let rs = walk(&w, Vec3::ZERO, d, false, 20);
    let hit = rs.iter().position(|r| r.collided).expect("never hit the wall");
    // The first contact may stop a little short (GJK tolerance); later pushes creep < 1 mm, then nothing.
    for r in &rs[hit + 1..] {
        assert!(r.collided);
    }
    for w in rs[hit..].windows(2) {
        assert!((w[1].end - w[0].end).length() < 1e-3, "moved while touching: {w:?}");
    }
    let at = rs.last().unwrap().end;
    assert!((rs[rs.len() - 2].end - at).length() < 1e-5);
    // Touching the wall, a move exactly along it is free.
    let r = w.move_body(&body(), at, Vec3::new(-0.25, 0.0, 0.0), false);
    assert!(!r.collided, "{r:?}");
    assert!((r.end.x - (at.x - 0.25)).abs() < 1e-4);
    // And away from it too.
    let r = w.move_body(&body(), at, Vec3::new(0.0, 0.0, 0.25), false);
    assert!(!r.collided, "{r:?}");
}

#[test]
fn head_on_then_parallel_many_times() {
    // The common pattern: bump into a wall, turn 90°, walk along it.
    let w = wall_scene();
    let rs = walk(&w, Vec3::ZERO, FWD, false, 12);
    let at = rs.last().unwrap().end;
    let rs = walk(&w, at, Vec3::new(0.25, 0.0, 0.0), false, 15);
    assert!(rs.iter().all(|r| !r.collided), "{rs:?}");
    assert!((rs.last().unwrap().end.x - (at.x + 15.0 * 0.25)).abs() < 1e-3);
}

#[test]
fn steps_up_and_down() {
    for (h, climbs) in [(0.15f32, true), (0.3, false)] {
        // A platform from z = -1 to z = -4.
        let w = CollisionWorld::new(&floor_with(&[(Vec3::new(-3.0, 0.0, -4.0), Vec3::new(3.0, h, -1.0))])).unwrap();
        let rs = walk(&w, Vec3::ZERO, FWD, false, 10);
        let last = rs.last().unwrap().end;
        if climbs {
            assert!((last.y - h).abs() < 1e-3, "not on the step: {last:?}");
            assert!(last.z < -2.0, "{last:?}");
            assert!(rs.iter().all(|r| !r.collided), "{rs:?}");
            for r in &rs {
                assert!(r.end.y.abs() < 1e-3 || (r.end.y - h).abs() < 1e-3, "{r:?}");
            }
            // Walk back down.
            let back = walk(&w, last, -FWD, false, 12);
            let end = back.last().unwrap().end;
            assert!(end.y.abs() < 1e-3 && end.z > -0.5, "{end:?}");
            assert!(back.iter().all(|r| !r.collided), "{back:?}");
        } else {
            assert!(last.y.abs() < 1e-3, "climbed a {h} m step: {last:?}");
            assert!(last.z - 0.18 >= -1.0 - 1e-4, "{last:?}");
            assert!(rs.last().unwrap().collided);
        }
    }
}

#[test]
fn follows_floor_down_a_step() {
    // Start on a 0.15 m platform and walk off its edge at z = -1.
    let w = CollisionWorld::new(&floor_with(&[(Vec3::new(-3.0, 0.0, -1.0), Vec3::new(3.0, 0.15, 3.0))])).unwrap();
    let start = w.place_body(&body(), Vec3::new(0.0, 0.5, 0.0)).unwrap();
    assert!((start.y - 0.15).abs() < 1e-3, "{start:?}");
    let rs = walk(&w, start, FWD, false, 10);
    assert!(rs.iter().all(|r| !r.collided), "{rs:?}");
    let end = rs.last().unwrap().end;
    assert!(end.y.abs() < 1e-3, "{end:?}");
}

#[test]
fn stops_at_a_ledge() {
    // A 1 m high platform; walking off its edge is refused.
    let w = CollisionWorld::new(&floor_with(&[(Vec3::new(-3.0, 0.0, -1.0), Vec3::new(3.0, 1.0, 3.0))])).unwrap();
    let start = w.place_body(&body(), Vec3::new(0.0, 1.0, 0.0)).unwrap();
    let rs = walk(&w, start, FWD, false, 10);
    let end = rs.last().unwrap().end;
    assert!((end.y - 1.0).abs() < 1e-3, "fell: {end:?}");
    assert!(end.z < -0.9 && end.z > -1.1, "{end:?}");
    assert!(rs.last().unwrap().collided);
}

#[test]
fn climbs_a_ramp() {
    // A 30° ramp rising towards −Z from z = -1, up to 1 m high, then a platform.
    let t = 30f32.to_radians().tan();
    let run = 1.0 / t;
    let z1 = -1.0 - run;
    let ramp = crate::scene::Mesh {
        positions: vec![[-2.0, 0.0, -1.0], [2.0, 0.0, -1.0], [2.0, 1.0, z1], [-2.0, 1.0, z1]],
        indices: vec![0, 1, 2, 0, 2, 3],
        ..Default::default()
    };
    let mut meshes = vec![floor_quad(-10.0, -10.0, 10.0, 10.0, 0.0), ramp, floor_quad(-2.0, -6.0, 2.0, z1, 1.0)];
    for m in &mut meshes {
        m.complete(0);
    }
    let w = CollisionWorld::new(&scene(meshes)).unwrap();
    let rs = walk(&w, Vec3::ZERO, FWD, false, 24);
    let end = rs.last().unwrap().end;
    assert!((end.y - 1.0).abs() < 1e-3 && end.z < z1 - 0.5, "{end:?}");
    let collisions = rs.iter().filter(|r| r.collided).count();
    assert_eq!(collisions, 0, "{rs:?}");
}

#[test]
fn low_ceiling_blocks() {
    // A slab from 0.7 m to 0.8 m: lower than the 0.88 m body.
    let w = wall_scene_with(&[(Vec3::new(-3.0, 0.7, -4.0), Vec3::new(3.0, 0.8, -1.0))]);
    let rs = walk(&w, Vec3::ZERO, FWD, true, 10);
    let end = rs.last().unwrap().end;
    assert!(end.z - 0.18 >= -1.0 - 1e-4, "{end:?}");
}

fn wall_scene_with(boxes: &[(Vec3, Vec3)]) -> CollisionWorld {
    CollisionWorld::new(&floor_with(boxes)).unwrap()
}

#[test]
fn corner_stops_sliding() {
    // Walls at z = -2 and x = -1; slide into the corner.
    let w = wall_scene_with(&[(Vec3::new(-9.0, 0.0, -2.2), Vec3::new(9.0, 2.5, -2.0)), (Vec3::new(-1.2, 0.0, -5.0), Vec3::new(-1.0, 2.5, 5.0))]);
    let d = Vec3::new(-1.0, 0.0, -1.0).normalize() * 0.25;
    let rs = walk(&w, Vec3::ZERO, d, true, 30);
    let end = rs.last().unwrap().end;
    assert!(end.x - 0.18 >= -1.0 - 1e-4 && end.z - 0.18 >= -2.0 - 1e-4, "{end:?}");
    let (gx, gz) = (end.x - 0.18 + 1.0, end.z - 0.18 + 2.0);
    assert!(gx < 3.0 * SKIN_M && gz < 3.0 * SKIN_M, "not in the corner: {end:?}");
}

#[test]
fn ground_height_overlaps_and_place() {
    let w = wall_scene_with(&[(Vec3::new(-9.0, 0.0, -2.2), Vec3::new(9.0, 2.5, -2.0)), (Vec3::new(1.0, 0.0, 1.0), Vec3::new(2.0, 0.1, 2.0))]);
    assert!((w.ground_height(0.0, 0.0, 0.0).unwrap()).abs() < 1e-5);
    assert!((w.ground_height(1.5, 1.5, 0.0).unwrap() - 0.1).abs() < 1e-5);
    assert!(w.ground_height(50.0, 0.0, 0.0).is_none());
    assert!(!w.overlaps(&body(), Vec3::ZERO));
    assert!(w.overlaps(&body(), Vec3::new(0.0, 0.0, -2.1)));
    assert!(w.overlaps(&body(), Vec3::new(0.0, 0.0, -1.9)));
    assert!(!w.overlaps(&body(), Vec3::new(0.0, 0.0, -1.8)));
    // The 0.1 m box is a step, not an obstacle.
    assert!(!w.overlaps(&body(), Vec3::new(1.5, 0.0, 1.5)));
    let p = w.place_body(&body(), Vec3::new(1.5, 0.05, 1.5)).unwrap();
    assert!((p.y - 0.1).abs() < 1e-4, "{p:?}");
}

#[test]
fn degenerate_triangles_do_not_panic() {
    let mut s = wall_scene_scene();
    let bad = crate::scene::Mesh {
        positions: vec![[0.0, 0.0, -1.0], [0.0, 0.0, -1.0], [0.0, 0.0, -1.0], [1.0, 0.0, -1.0], [f32::NAN, 0.0, 0.0], [2.0, 0.0, -1.0]],
        // zero-area, collinear (needle), NaN, and out-of-range indices.
        indices: vec![0, 1, 2, 0, 3, 5, 0, 4, 3, 0, 3, 99],
        ..Default::default()
    };
    s.meshes.push(bad);
    let w = CollisionWorld::new(&s).unwrap();
    assert_eq!(w.dropped_triangles(), 4);
    let rs = walk(&w, Vec3::ZERO, FWD, true, 12);
    assert!(rs.last().unwrap().collided);
    // Only degenerate geometry: an error, not a panic.
    let only_bad = scene(vec![crate::scene::Mesh { positions: vec![[0.0; 3], [0.0; 3], [0.0; 3]], indices: vec![0, 1, 2], ..Default::default() }]);
    assert!(matches!(CollisionWorld::new(&only_bad), Err(PhysicsError::NoGeometry { .. })));
    assert!(CollisionWorld::new(&scene(vec![])).is_err());
    // Nonsense input to the move.
    let r = w.move_body(&body(), Vec3::new(f32::NAN, 0.0, 0.0), FWD, true);
    assert!(!r.collided);
    let r = w.move_body(&BodyShape { radius_m: -1.0, height_m: f32::NAN, max_climb_m: 5.0 }, Vec3::ZERO, FWD, true);
    assert!(r.end.is_finite());
}

fn wall_scene_scene() -> Scene {
    floor_with(&[(Vec3::new(-9.0, 0.0, -2.2), Vec3::new(9.0, 2.5, -2.0))])
}

use crate::scene::Scene;

/// A vertical single quad (zero thickness) from (x0, z0) to (x1, z1), 0..2.5 m high.
fn thin_wall(x0: f32, z0: f32, x1: f32, z1: f32) -> crate::scene::Mesh {
    let mut m = crate::scene::Mesh {
        positions: vec![[x0, 0.0, z0], [x1, 0.0, z1], [x1, 2.5, z1], [x0, 2.5, z0]],
        indices: vec![0, 1, 2, 0, 2, 3],
        ..Default::default()
    };
    m.complete(0);
    m
}

#[test]
fn thin_walls_contain_a_random_walk() {
    // A 4 m × 4 m room of zero-thickness walls; random turns, both sliding modes.
    let meshes = vec![
        floor_quad(-10.0, -10.0, 10.0, 10.0, 0.0),
        thin_wall(-2.0, -2.0, 2.0, -2.0),
        thin_wall(2.0, -2.0, 2.0, 2.0),
        thin_wall(2.0, 2.0, -2.0, 2.0),
        thin_wall(-2.0, 2.0, -2.0, -2.0),
        thin_wall(-0.5, 0.3, 1.1, 1.7), // a diagonal panel inside
    ];
    let w = CollisionWorld::new(&scene(meshes)).unwrap();
    let mut rng = 7u32;
    let mut rnd = || {
        rng = rng.wrapping_mul(1664525).wrapping_add(1013904223);
        (rng >> 8) as f32 / (1u32 << 24) as f32
    };
    for sliding in [false, true] {
        let mut p = Vec3::new(-1.0, 0.0, 0.0);
        let mut yaw = 0.3f32;
        for k in 0..3000 {
            if rnd() < 0.3 {
                yaw += if rnd() < 0.5 { 30f32.to_radians() } else { -30f32.to_radians() };
            }
            let r = w.move_body(&body(), p, Vec3::new(-yaw.sin(), 0.0, -yaw.cos()) * 0.25, sliding);
            assert!(r.end.x.abs() <= 2.0 - 0.18 + 1e-4 && r.end.z.abs() <= 2.0 - 0.18 + 1e-4, "left the room at {k}: {r:?}");
            assert!(!w.overlaps(&body(), r.end), "inside a wall at {k}: {r:?}");
            assert!(r.end.y.abs() < 1e-3);
            p = r.end;
        }
    }
}

#[test]
fn shallow_slide_never_crosses() {
    let w = CollisionWorld::new(&scene(vec![floor_quad(-20.0, -20.0, 20.0, 20.0, 0.0), thin_wall(-20.0, -1.0, 20.0, -1.0)])).unwrap();
    for deg in [1f32, 5.0, 10.0, 30.0, 60.0, 85.0, 89.9] {
        let a = deg.to_radians();
        let d = Vec3::new(-a.cos(), 0.0, -a.sin()) * 0.25;
        let mut p = Vec3::new(15.0, 0.0, -0.5);
        for _ in 0..100 {
            let r = w.move_body(&body(), p, d, true);
            assert!(r.end.z - 0.18 >= -1.0, "crossed at {deg}°: {r:?}");
            p = r.end;
        }
    }
}

#[test]
fn starting_inside_a_wall_can_only_leave() {
    let w = wall_scene();
    let start = Vec3::new(0.0, 0.0, -1.9); // front 0.08 m inside the wall
    assert!(w.overlaps(&body(), start));
    // It is pushed out first, so a move into the wall goes backwards and one along it is free.
    let r = w.move_body(&body(), start, FWD, false);
    assert!(r.collided && r.end.z >= start.z - 1e-4 && !w.overlaps(&body(), r.end), "{r:?}");
    let r = w.move_body(&body(), start, -FWD, false);
    assert!(!r.collided, "{r:?}");
    let r = w.move_body(&body(), start, Vec3::new(0.25, 0.0, 0.0), false);
    assert!(!r.collided && r.end.z >= start.z - 1e-4, "{r:?}");
    let placed = w.place_body(&body(), start + Vec3::Y * 0.1).unwrap();
    assert!(!w.overlaps(&body(), placed) && placed.y.abs() < 1e-4, "{placed:?}");
    assert!(placed.z > -1.82 && placed.z < -1.76, "{placed:?}");
}

/// A vertical wall in the plane z = `z`, x ∈ [-5, 5], tessellated into 0.1 m squares.
fn fine_wall(z: f32) -> crate::scene::Mesh {
    let (nx, ny) = (100u32, 25u32);
    let mut positions = Vec::new();
    for j in 0..=ny {
        for i in 0..=nx {
            positions.push([-5.0 + 0.1 * i as f32, 0.1 * j as f32, z]);
        }
    }
    let mut indices = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            let a = j * (nx + 1) + i;
            indices.extend([a, a + 1, a + nx + 2, a, a + nx + 2, a + nx + 1]);
        }
    }
    let mut m = crate::scene::Mesh { positions, indices, ..Default::default() };
    m.complete(0);
    m
}

#[test]
fn starting_inside_a_tessellated_wall() {
    let w = CollisionWorld::new(&scene(vec![floor_quad(-10.0, -10.0, 10.0, 10.0, 0.0), fine_wall(-2.0)])).unwrap();
    let start = Vec3::new(0.0, 0.0, -1.9);
    assert!(w.overlaps(&body(), start));
    let r = w.move_body(&body(), start, Vec3::new(0.25, 0.0, 0.0), false);
    assert!(!r.collided && r.end.z >= start.z - 1e-4, "{r:?}");
    let r = w.move_body(&body(), start, Vec3::new(0.0, 0.0, 0.25), false);
    assert!(!r.collided, "{r:?}");
    // Touching, not overlapping: a move along the wall is free, one into it does not move.
    let rs = walk(&w, Vec3::new(0.0, 0.0, 0.0), FWD, false, 10);
    let at = rs.last().unwrap().end;
    let r = w.move_body(&body(), at, Vec3::new(0.25, 0.0, 0.0), false);
    assert!(!r.collided, "{r:?}");
    let r = w.move_body(&body(), at, Vec3::new(0.1, 0.0, -0.2), false);
    assert!(r.collided && (r.end - at).length() < 1e-3, "{r:?}");
}

#[test]
fn climbs_and_descends_stairs() {
    // 8 steps of 0.17 m rise and 0.28 m run going towards −Z from z = -1, then a landing.
    let mut boxes = Vec::new();
    for i in 0..8 {
        let z0 = -1.0 - 0.28 * i as f32;
        boxes.push((Vec3::new(-1.0, 0.0, -6.0), Vec3::new(1.0, 0.17 * (i + 1) as f32, z0)));
    }
    let w = CollisionWorld::new(&floor_with(&boxes)).unwrap();
    let rs = walk(&w, Vec3::ZERO, FWD, false, 20);
    let top = rs.last().unwrap().end;
    assert!((top.y - 8.0 * 0.17).abs() < 1e-3, "{top:?}");
    let up_collisions = rs.iter().filter(|r| r.collided).count();
    let back = walk(&w, top, -FWD, false, 20);
    let bottom = back.last().unwrap().end;
    assert!(bottom.y.abs() < 1e-3, "{bottom:?}");
    let down_collisions = back.iter().filter(|r| r.collided).count();
    eprintln!("stairs: {up_collisions} collisions up, {down_collisions} down");
    assert_eq!(down_collisions, 0);
    assert!(up_collisions <= 2, "{rs:?}");
}

/// ~70k triangles: a finely tessellated, slightly bumpy floor plus many boxes. Reports the time per move.
#[test]
fn move_body_is_fast_on_a_big_scene() {
    let n = 180; // 2·180² = 64.8k floor triangles over 18 m × 18 m
    let mut positions = Vec::new();
    for j in 0..=n {
        for i in 0..=n {
            let (x, z) = (-9.0 + 18.0 * i as f32 / n as f32, -9.0 + 18.0 * j as f32 / n as f32);
            let y = 0.01 * ((x * 7.0).sin() * (z * 5.0).cos());
            positions.push([x, y, z]);
        }
    }
    let mut indices = Vec::new();
    for j in 0..n as u32 {
        for i in 0..n as u32 {
            let a = j * (n as u32 + 1) + i;
            let (b, c, d) = (a + 1, a + n as u32 + 1, a + n as u32 + 2);
            indices.extend([a, c, b, b, c, d]);
        }
    }
    let mut floor = crate::scene::Mesh { positions, indices, ..Default::default() };
    floor.complete(0);
    let mut meshes = vec![floor];
    let mut rng = 12345u32;
    let mut rnd = || {
        rng = rng.wrapping_mul(1664525).wrapping_add(1013904223);
        (rng >> 8) as f32 / (1u32 << 24) as f32
    };
    for _ in 0..400 {
        let (x, z) = (-8.0 + 16.0 * rnd(), -8.0 + 16.0 * rnd());
        let (sx, sz, h) = (0.1 + 0.5 * rnd(), 0.1 + 0.5 * rnd(), 0.05 + 1.5 * rnd());
        meshes.push(box_mesh(Vec3::new(x, 0.0, z), Vec3::new(x + sx, h, z + sz)));
    }
    let s = scene(meshes);
    let w = CollisionWorld::new(&s).unwrap();
    assert!(w.triangle_count() > 65_000);
    let mut p = w.place_body(&body(), Vec3::new(0.0, 0.5, 0.0)).unwrap();
    let mut yaw = 0.0f32;
    let steps = 2000;
    let t0 = std::time::Instant::now();
    let mut collisions = 0;
    for k in 0..steps {
        let d = Vec3::new(-yaw.sin(), 0.0, -yaw.cos()) * 0.25;
        let r = w.move_body(&body(), p, d, k % 2 == 0);
        if r.collided {
            collisions += 1;
            yaw += 1.3;
        }
        assert!(!w.overlaps(&body(), r.end) || w.overlaps(&body(), p), "moved into geometry at step {k}: {r:?}");
        p = r.end;
    }
    let per = t0.elapsed().as_secs_f64() * 1e3 / steps as f64;
    eprintln!("move_body: {per:.3} ms per move (incl. overlap check), {collisions} collisions, {} tris", w.triangle_count());
    assert!(per < 5.0, "{per} ms per move");
}
