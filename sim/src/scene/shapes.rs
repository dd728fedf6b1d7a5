//! Analytic geometry for tests, fixtures and examples: boxes and quads as scene meshes.

use super::{Material, Mesh, Scene, NO_INSTANCE};
use glam::Vec3;

/// An axis-aligned box (12 triangles, outward faces) with flat normals.
pub fn box_mesh(min: Vec3, max: Vec3, material: usize, instance_id: u32) -> Mesh {
    let c = |x: bool, y: bool, z: bool| Vec3::new(if x { max.x } else { min.x }, if y { max.y } else { min.y }, if z { max.z } else { min.z });
    // Each face: 4 corners counter-clockwise seen from outside, and its normal.
    let faces: [([Vec3; 4], Vec3); 6] = [
        ([c(true, false, false), c(true, true, false), c(true, true, true), c(true, false, true)], Vec3::X),
        ([c(false, false, true), c(false, true, true), c(false, true, false), c(false, false, false)], Vec3::NEG_X),
        ([c(false, true, false), c(false, true, true), c(true, true, true), c(true, true, false)], Vec3::Y),
        ([c(false, false, true), c(false, false, false), c(true, false, false), c(true, false, true)], Vec3::NEG_Y),
        ([c(false, false, true), c(true, false, true), c(true, true, true), c(false, true, true)], Vec3::Z),
        ([c(true, false, false), c(false, false, false), c(false, true, false), c(true, true, false)], Vec3::NEG_Z),
    ];
    let mut m = Mesh { material, ..Default::default() };
    for (corners, n) in faces {
        let base = m.positions.len() as u32;
        for (i, p) in corners.iter().enumerate() {
            m.positions.push((*p).into());
            m.normals.push(n.into());
            m.uvs.push([[0.0, 1.0], [0.0, 0.0], [1.0, 0.0], [1.0, 1.0]][i]);
        }
        m.indices.extend([base, base + 1, base + 2, base, base + 2, base + 3]);
    }
    m.complete(instance_id);
    m
}

/// A horizontal quad at height `y` facing up, covering `[x0, x1] × [z0, z1]`.
pub fn floor_quad(x0: f32, z0: f32, x1: f32, z1: f32, y: f32, material: usize) -> Mesh {
    let mut m = Mesh {
        positions: vec![[x0, y, z0], [x0, y, z1], [x1, y, z1], [x1, y, z0]],
        normals: vec![[0.0, 1.0, 0.0]; 4],
        uvs: vec![[0.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, 0.0]],
        indices: vec![0, 1, 2, 0, 2, 3],
        material,
        ..Default::default()
    };
    m.complete(NO_INSTANCE);
    m
}

/// A scene from meshes with one default material per distinct colour index.
pub fn scene_from(meshes: Vec<Mesh>, colors: &[[f32; 4]]) -> Scene {
    let mut s = Scene { name: "analytic".into(), meshes, ..Default::default() };
    s.materials =
        colors.iter().enumerate().map(|(i, c)| Material { name: format!("m{i}"), base_color: *c, base_color_texture: None, double_sided: true }).collect();
    if s.materials.is_empty() {
        s.materials.push(Material::default());
    }
    s
}
