// Semantic meshes: instance ids only, from an id texture or the vertices.

struct SemanticParams {
    use_texture: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
};

@group(1) @binding(0) var<uniform> sem: SemanticParams;
@group(1) @binding(1) var id_tex: texture_2d<u32>;

struct SemIn {
    @location(0) pos: vec3<f32>,
    @location(1) uv: vec2<f32>,
    @location(2) instance: u32,
};

struct SemOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) uv: vec2<f32>,
    @location(1) @interpolate(flat) instance: u32,
};

@vertex
fn vs_semantic(v: SemIn) -> SemOut {
    let p = cam.eye + (v.pos - cam.eye) * cam.semantic_scale;
    var o: SemOut;
    o.clip = cam.view_proj * vec4<f32>(p, 1.0);
    o.uv = v.uv;
    o.instance = v.instance;
    return o;
}

@fragment
fn fs_semantic(i: SemOut) -> @location(2) u32 {
    if (sem.use_texture != 0u) {
        let dims = textureDimensions(id_tex);
        let f = fract(i.uv);
        let c = min(vec2<u32>(f * vec2<f32>(dims)), dims - vec2<u32>(1u));
        return textureLoad(id_tex, c, 0).r;
    }
    return i.instance;
}
