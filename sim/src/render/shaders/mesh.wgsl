// Render meshes: colour, planar depth and (optionally) vertex instance ids.

struct Material {
    // linear RGBA
    base_color: vec4<f32>,
};

@group(1) @binding(0) var<uniform> material: Material;
@group(1) @binding(1) var base_tex: texture_2d<f32>;
@group(1) @binding(2) var base_sampler: sampler;

struct VsIn {
    @location(0) pos: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) uv: vec2<f32>,
    @location(3) color: vec4<f32>,
    @location(4) instance: u32,
};

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    // eye - world position; planar depth and the headlight both derive from it
    @location(0) to_eye: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) uv: vec2<f32>,
    // linear vertex colour x base colour
    @location(3) color: vec3<f32>,
    @location(4) @interpolate(flat) instance: u32,
};

struct FsOut {
    @location(0) color: vec4<f32>,
    @location(1) depth: u32,
    @location(2) instance: u32,
};

fn srgb_to_linear(c: vec3<f32>) -> vec3<f32> {
    let lo = c / 12.92;
    let hi = pow((c + vec3<f32>(0.055)) / 1.055, vec3<f32>(2.4));
    return select(hi, lo, c <= vec3<f32>(0.04045));
}

@vertex
fn vs_main(v: VsIn) -> VsOut {
    var o: VsOut;
    o.clip = cam.view_proj * vec4<f32>(v.pos, 1.0);
    o.to_eye = cam.eye - v.pos;
    o.normal = v.normal;
    o.uv = v.uv;
    o.color = srgb_to_linear(v.color.rgb) * material.base_color.rgb;
    o.instance = select(0u, v.instance, cam.vertex_ids != 0u);
    return o;
}

fn shade(i: VsOut, albedo: vec3<f32>) -> FsOut {
    let n2 = dot(i.normal, i.normal);
    let e2 = dot(i.to_eye, i.to_eye);
    var ndv = 1.0;
    if (n2 > 1e-12 && e2 > 1e-12) {
        ndv = min(abs(dot(i.normal, i.to_eye)) * inverseSqrt(n2 * e2), 1.0);
    }
    let light = (1.0 - cam.shading) + cam.shading * ndv;
    // planar depth = -(view * p).z = (row 2 of the view rotation) . (eye - p)
    let view_z = vec3<f32>(cam.view[0].z, cam.view[1].z, cam.view[2].z);
    var o: FsOut;
    o.color = vec4<f32>(albedo * light, 1.0);
    o.depth = bitcast<u32>(dot(view_z, i.to_eye));
    o.instance = i.instance;
    return o;
}

@fragment
fn fs_textured(i: VsOut) -> FsOut {
    let tex = textureSample(base_tex, base_sampler, i.uv);
    return shade(i, i.color * tex.rgb);
}

@fragment
fn fs_untextured(i: VsOut) -> FsOut {
    return shade(i, i.color);
}
