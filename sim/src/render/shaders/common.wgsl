// Shared by mesh.wgsl and semantic.wgsl (prepended at load).

struct Camera {
    view_proj: mat4x4<f32>,
    view: mat4x4<f32>,
    eye: vec3<f32>,
    // 0 = unlit; light = (1 - shading) + shading * |n . to_eye|
    shading: f32,
    // 1: render meshes write their vertex instance ids; 0: they write 0 (semantic meshes provide ids)
    vertex_ids: u32,
    // semantic vertices are pulled towards the eye by this factor (< 1) so coplanar surfaces pass the depth test
    semantic_scale: f32,
    _pad0: u32,
    _pad1: u32,
};

@group(0) @binding(0) var<uniform> cam: Camera;

