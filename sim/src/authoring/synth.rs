//! A procedurally furnished two-room flat, for benchmarks and demos when no real scene is at hand.
//!
//! Deterministic for a seed. Furniture pieces are semantic instances (boxes and spheres stand in for chairs,
//! tables, beds, sofas, plants, TVs); `clutter` spheres on the shelves bring the triangle count to a target.

use crate::scene::shapes::{box_mesh, floor_quad};
use crate::scene::{Aabb, Instance, Material, Mesh, Scene, SemanticScene, NO_INSTANCE};
use glam::Vec3;
use rand::{Rng, SeedableRng};

/// Build the flat with roughly `target_triangles` triangles (at least the ~200 of the bare rooms).
pub fn furnished_flat(target_triangles: usize, seed: u64) -> Scene {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let colors: [(&str, [f32; 4]); 8] = [
        ("floor", [0.55, 0.42, 0.30, 1.0]),
        ("wall", [0.85, 0.83, 0.78, 1.0]),
        ("ceiling", [0.95, 0.95, 0.95, 1.0]),
        ("wood", [0.45, 0.28, 0.15, 1.0]),
        ("fabric_blue", [0.20, 0.30, 0.60, 1.0]),
        ("fabric_red", [0.65, 0.15, 0.15, 1.0]),
        ("green", [0.20, 0.55, 0.20, 1.0]),
        ("black", [0.05, 0.05, 0.05, 1.0]),
    ];
    let mut s = Scene { name: "synthetic_flat".into(), ..Default::default() };
    s.materials = colors.iter().map(|(n, c)| Material { name: n.to_string(), base_color: *c, base_color_texture: None, double_sided: false }).collect();
    let (w, d, h, t) = (10.0f32, 6.0f32, 2.6f32, 0.1f32);
    s.meshes.push(floor_quad(0.0, 0.0, w, d, 0.0, 0));
    // Ceiling: a downward-facing quad (not walkable from above).
    let mut ceil = floor_quad(0.0, 0.0, w, d, h, 2);
    for tri in ceil.indices.chunks_exact_mut(3) {
        tri.swap(1, 2);
    }
    ceil.normals.iter_mut().for_each(|n| *n = [0.0, -1.0, 0.0]);
    s.meshes.push(ceil);
    let wall = |a: [f32; 2], b: [f32; 2]| box_mesh(Vec3::new(a[0], 0.0, a[1]), Vec3::new(b[0], h, b[1]), 1, NO_INSTANCE);
    s.meshes.push(wall([-t, -t], [w + t, 0.0]));
    s.meshes.push(wall([-t, d], [w + t, d + t]));
    s.meshes.push(wall([-t, 0.0], [0.0, d]));
    s.meshes.push(wall([w, 0.0], [w + t, d]));
    // Partition at x = 5 with a 1 m door at z ∈ [2.5, 3.5].
    s.meshes.push(wall([5.0, 0.0], [5.0 + t, 2.5]));
    s.meshes.push(wall([5.0, 3.5], [5.0 + t, d]));

    let mut instances = Vec::new();
    let mut add = |s: &mut Scene, cat: &str, meshes: Vec<Mesh>, color: &str| {
        let id = instances.len() as u32 + 1;
        let mut aabb = Aabb::EMPTY;
        for mut m in meshes {
            m.instance_ids = vec![id; m.positions.len()];
            for p in &m.positions {
                aabb.extend(Vec3::from(*p));
            }
            s.meshes.push(m);
        }
        let mut attributes = std::collections::BTreeMap::new();
        attributes.insert("color".to_string(), color.to_string());
        instances.push(Instance {
            id,
            category: cat.into(),
            raw_category: cat.into(),
            name: format!("{cat}_{id}"),
            region: Some(if aabb.center().x < 5.0 { 0 } else { 1 }),
            aabb,
            attributes,
        });
        id
    };
    let bx = |x0: f32, y0: f32, z0: f32, x1: f32, y1: f32, z1: f32, m: usize| box_mesh(Vec3::new(x0, y0, z0), Vec3::new(x1, y1, z1), m, NO_INSTANCE);
    // Living room (x < 5): sofa, table with chairs, TV, plant, shelf.
    add(&mut s, "sofa", vec![bx(0.3, 0.0, 4.6, 2.5, 0.45, 5.6, 4), bx(0.3, 0.45, 5.3, 2.5, 0.9, 5.6, 4)], "blue");
    add(&mut s, "table", vec![bx(2.0, 0.72, 1.5, 3.2, 0.76, 2.3, 3), bx(2.05, 0.0, 1.55, 2.1, 0.72, 1.6, 3), bx(3.1, 0.0, 2.2, 3.15, 0.72, 2.25, 3)], "brown");
    for (i, x) in [1.5f32, 3.4].iter().enumerate() {
        let _ = i;
        add(&mut s, "chair", vec![bx(*x, 0.0, 1.7, x + 0.45, 0.45, 2.15, 3), bx(*x, 0.45, 1.7, x + 0.05, 0.95, 2.15, 3)], "brown");
    }
    add(&mut s, "tv_monitor", vec![bx(1.0, 0.8, 0.02, 2.2, 1.5, 0.08, 7)], "black");
    add(&mut s, "plant", vec![bx(4.4, 0.0, 0.2, 4.8, 0.4, 0.6, 3), sphere(Vec3::new(4.6, 0.8, 0.4), 0.35, 10, 6)], "green");
    // Bedroom (x > 5): bed, nightstand, chair.
    add(&mut s, "bed", vec![bx(7.5, 0.0, 3.8, 9.5, 0.55, 5.9, 5), bx(9.4, 0.0, 3.8, 9.5, 1.1, 5.9, 3)], "red");
    add(&mut s, "nightstand", vec![bx(7.0, 0.0, 5.4, 7.45, 0.5, 5.9, 3)], "brown");
    add(&mut s, "chair", vec![bx(6.0, 0.0, 0.5, 6.45, 0.45, 0.95, 4), bx(6.0, 0.45, 0.5, 6.45, 0.95, 0.55, 4)], "blue");
    // Shelves along the back walls, filled with clutter up to the triangle budget.
    let shelf_a = add(&mut s, "shelf", vec![bx(0.05, 0.0, 0.1, 0.45, 2.0, 1.6, 3)], "brown");
    let shelf_b = add(&mut s, "shelf", vec![bx(9.55, 0.0, 0.1, 9.95, 2.0, 1.6, 3)], "brown");
    let _ = (shelf_a, shelf_b);
    let sphere_tris = 2 * 16 * 8;
    let mut k = 0;
    while s.triangle_count() + sphere_tris <= target_triangles.max(1) {
        let (x, mat) = if k % 2 == 0 { (0.25, 5) } else { (9.75, 6) };
        let y = 2.0 + 0.06 + rng.random_range(0.0..0.4);
        let z = rng.random_range(0.2..1.5);
        let mut m = sphere(Vec3::new(x, y, z), 0.06, 16, 8);
        m.material = mat;
        s.meshes.push(m);
        k += 1;
    }
    s.semantics = SemanticScene {
        instances,
        regions: vec![
            crate::scene::Region { id: 0, name: "living room".into(), aabb: Some(Aabb { min: Vec3::ZERO, max: Vec3::new(5.0, h, d) }) },
            crate::scene::Region { id: 1, name: "bedroom".into(), aabb: Some(Aabb { min: Vec3::new(5.0, 0.0, 0.0), max: Vec3::new(w, h, d) }) },
        ],
    };
    s
}

/// A UV sphere with `seg` × `rings` quads.
pub fn sphere(c: Vec3, r: f32, seg: u32, rings: u32) -> Mesh {
    let mut m = Mesh { material: 6, ..Default::default() };
    for i in 0..=rings {
        let th = std::f32::consts::PI * i as f32 / rings as f32;
        for j in 0..=seg {
            let ph = std::f32::consts::TAU * j as f32 / seg as f32;
            let n = Vec3::new(th.sin() * ph.cos(), th.cos(), th.sin() * ph.sin());
            m.positions.push((c + n * r).into());
            m.normals.push(n.into());
            m.uvs.push([j as f32 / seg as f32, i as f32 / rings as f32]);
        }
    }
    for i in 0..rings {
        for j in 0..seg {
            let a = i * (seg + 1) + j;
            let b = a + seg + 1;
            m.indices.extend([a, a + 1, b, a + 1, b + 1, b]);
        }
    }
    m.complete(NO_INSTANCE);
    m
}
