//! Analytic test scenes shared with the body tests.

use crate::scene::{Material, Mesh, Scene};
use glam::Vec3;

/// An axis-aligned closed box (12 triangles).
pub fn box_mesh(min: Vec3, max: Vec3) -> Mesh {
    let c = |x: bool, y: bool, z: bool| [if x { max.x } else { min.x }, if y { max.y } else { min.y }, if z { max.z } else { min.z }];
    let positions = vec![
        c(false, false, false),
        c(true, false, false),
        c(true, true, false),
        c(false, true, false),
        c(false, false, true),
        c(true, false, true),
        c(true, true, true),
        c(false, true, true),
    ];
    #[rustfmt::skip]
    let indices = vec![
        0, 2, 1, 0, 3, 2, // -z
        4, 5, 6, 4, 6, 7, // +z
        0, 4, 7, 0, 7, 3, // -x
        1, 2, 6, 1, 6, 5, // +x
        0, 1, 5, 0, 5, 4, // -y
        3, 7, 6, 3, 6, 2, // +y
    ];
    let mut m = Mesh { positions, indices, material: 0, ..Default::default() };
    m.complete(0);
    m
}

/// A horizontal quad at height `y` (two triangles, facing up).
pub fn floor_quad(min_x: f32, min_z: f32, max_x: f32, max_z: f32, y: f32) -> Mesh {
    let positions = vec![[min_x, y, min_z], [max_x, y, min_z], [max_x, y, max_z], [min_x, y, max_z]];
    let mut m = Mesh { positions, indices: vec![0, 2, 1, 0, 3, 2], material: 0, ..Default::default() };
    m.complete(0);
    m
}

pub fn scene(meshes: Vec<Mesh>) -> Scene {
    Scene { name: "test".into(), meshes, materials: vec![Material::default()], ..Default::default() }
}

/// A 20 m × 20 m floor at y = 0 plus the given boxes.
pub fn floor_with(boxes: &[(Vec3, Vec3)]) -> Scene {
    let mut meshes = vec![floor_quad(-10.0, -10.0, 10.0, 10.0, 0.0)];
    meshes.extend(boxes.iter().map(|&(a, b)| box_mesh(a, b)));
    scene(meshes)
}
