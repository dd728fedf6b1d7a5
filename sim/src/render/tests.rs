//! Render tests on analytic scenes (camera at the origin looking down −Z unless stated).

use super::*;
use crate::scene::{IdTexture, Material, Mesh, Scene, SemanticMeshes, Texture};
use crate::sensor::{Frame, Pose, SensorSpec};
use glam::{Quat, Vec3};
use std::sync::OnceLock;

fn ctx_for(backend: Backend) -> &'static RenderContext {
    static AUTO: OnceLock<Result<RenderContext, String>> = OnceLock::new();
    static VULKAN: OnceLock<Result<RenderContext, String>> = OnceLock::new();
    static GL: OnceLock<Result<RenderContext, String>> = OnceLock::new();
    let cell = match backend {
        Backend::Auto => &AUTO,
        Backend::Vulkan => &VULKAN,
        Backend::Gl => &GL,
    };
    match cell.get_or_init(|| RenderContext::new(backend).map_err(|e| e.to_string())) {
        Ok(c) => c,
        Err(e) => panic!("render backend {backend} unavailable (both lavapipe and llvmpipe are expected): {e}"),
    }
}

fn ctx() -> &'static RenderContext {
    ctx_for(Backend::Auto)
}

fn spec(width: u32, height: u32, hfov_deg: f32) -> SensorSpec {
    SensorSpec { width, height, hfov_deg, ..Default::default() }
}

fn material(base_color: [f32; 4], texture: Option<usize>, double_sided: bool) -> Material {
    Material { name: "m".into(), base_color, base_color_texture: texture, double_sided }
}

/// A quad with corners counter-clockwise seen from its front: bottom-left, bottom-right, top-right, top-left.
/// UVs follow glTF (v down): top-left (0, 0).
fn quad(c: [Vec3; 4], id: u32, material: usize) -> Mesh {
    let n = (c[1] - c[0]).cross(c[2] - c[0]).normalize();
    Mesh {
        positions: c.iter().map(|p| p.to_array()).collect(),
        normals: vec![n.to_array(); 4],
        uvs: vec![[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]],
        colors: vec![[255; 4]; 4],
        instance_ids: vec![id; 4],
        indices: vec![0, 1, 2, 0, 2, 3],
        material,
    }
}

/// A quad in the plane z = `z` facing +Z, spanning x in `x`, y in `y`.
fn rect(x: [f32; 2], y: [f32; 2], z: f32, id: u32, material: usize) -> Mesh {
    quad([Vec3::new(x[0], y[0], z), Vec3::new(x[1], y[0], z), Vec3::new(x[1], y[1], z), Vec3::new(x[0], y[1], z)], id, material)
}

fn wall(z: f32, half: f32, id: u32, material: usize) -> Mesh {
    rect([-half, half], [-half, half], z, id, material)
}

/// An axis-aligned box with outward faces.
fn cuboid(min: Vec3, max: Vec3, id: u32, material: usize) -> Mesh {
    let c = |i: usize| Vec3::new(if i & 1 == 0 { min.x } else { max.x }, if i & 2 == 0 { min.y } else { max.y }, if i & 4 == 0 { min.z } else { max.z });
    let faces = [[4, 5, 7, 6], [1, 0, 2, 3], [5, 1, 3, 7], [0, 4, 6, 2], [6, 7, 3, 2], [0, 1, 5, 4]];
    let mut m = Mesh::default();
    for f in faces {
        m.append(&quad(f.map(c), id, material));
    }
    m.material = material;
    m
}

fn scene(meshes: Vec<Mesh>, materials: Vec<Material>) -> Scene {
    Scene { name: "test".into(), meshes, materials, ..Default::default() }
}

fn grey() -> Material {
    material([0.8, 0.8, 0.8, 1.0], None, false)
}

fn render(ctx: &RenderContext, scene: &Scene, spec: &SensorSpec, pose: Pose, shading: f32) -> Frame {
    let mut r = SceneRenderer::new(ctx, scene).expect("upload scene");
    r.shading = shading;
    let mut target = SensorTarget::new(ctx, spec).expect("sensor target");
    let f = r.render(ctx, &mut target, &pose).expect("render");
    assert_eq!((f.width, f.height), (spec.width, spec.height));
    assert_eq!(f.rgb.len(), (spec.width * spec.height * 3) as usize);
    assert_eq!(f.depth.len(), (spec.width * spec.height) as usize);
    assert_eq!(f.instance.len(), (spec.width * spec.height) as usize);
    f
}

fn origin() -> Pose {
    Pose::new(Vec3::ZERO, Quat::IDENTITY)
}

fn rgb(f: &Frame, x: u32, y: u32) -> [u8; 3] {
    let i = f.index(x, y) * 3;
    [f.rgb[i], f.rgb[i + 1], f.rgb[i + 2]]
}

fn box_scene() -> Scene {
    scene(vec![wall(-3.0, 50.0, 0, 0), cuboid(Vec3::new(-0.5, -0.5, -2.5), Vec3::new(0.5, 0.5, -1.5), 7, 0)], vec![grey()])
}

#[test]
fn backend_parses_and_serialises() {
    assert_eq!("auto".parse::<Backend>().unwrap(), Backend::Auto);
    assert_eq!("Vulkan".parse::<Backend>().unwrap(), Backend::Vulkan);
    assert_eq!("gl".parse::<Backend>().unwrap(), Backend::Gl);
    assert!("metal".parse::<Backend>().unwrap_err().contains("metal"));
    assert_eq!(serde_json::to_string(&Backend::Gl).unwrap(), "\"gl\"");
    assert_eq!(serde_json::from_str::<Backend>("\"vulkan\"").unwrap(), Backend::Vulkan);
    let e = RenderError::NoAdapter { backend: Backend::Vulkan, hint: Backend::Vulkan.install_hint() };
    assert_eq!(e.to_string(), "no wgpu adapter for backend vulkan: install libvulkan1 mesa-vulkan-drivers");
}

#[test]
fn context_describes_adapter() {
    let c = ctx();
    let d = c.describe();
    assert!(d.starts_with("vulkan: ") || d.starts_with("gl: "), "{d}");
    assert!(d.contains(&c.adapter_info().name), "{d}");
    assert_eq!(ctx_for(Backend::Gl).backend(), Backend::Gl);
    assert_eq!(ctx_for(Backend::Vulkan).backend(), Backend::Vulkan);
}

/// (a) Planar depth of a fronto-parallel wall is its distance at every pixel.
#[test]
fn wall_depth_is_planar_and_exact() {
    let s = spec(128, 96, 90.0);
    let f = render(ctx(), &scene(vec![wall(-3.0, 50.0, 0, 0)], vec![grey()]), &s, origin(), DEFAULT_SHADING);
    let c = f.depth[f.index(64, 48)];
    assert!((c - 3.0).abs() < 0.01, "centre depth {c}");
    let (lo, hi) = f.depth.iter().fold((f32::MAX, f32::MIN), |(a, b), &d| (a.min(d), b.max(d)));
    assert!((lo - 3.0).abs() < 0.01 && (hi - 3.0).abs() < 0.01, "depth range {lo}..{hi}");
    assert!(f.instance.iter().all(|&i| i == 0));
    assert!(f.rgb.iter().all(|&v| v > 0), "wall should be lit everywhere");
}

/// (b) Instance id at the box's projected pixels, 0 and wall depth on the background.
#[test]
fn box_instance_id_and_background() {
    let s = spec(128, 96, 90.0);
    let f = render(ctx(), &box_scene(), &s, origin(), DEFAULT_SHADING);
    let k = s.intrinsics();
    let (cx, cy) = (k.cx as u32, k.cy as u32);
    assert_eq!(f.instance[f.index(cx, cy)], 7);
    assert!((f.depth[f.index(cx, cy)] - 1.5).abs() < 0.01, "box depth {}", f.depth[f.index(cx, cy)]);
    for (x, y) in [(2, 2), (125, 2), (2, 93), (125, 93)] {
        assert_eq!(f.instance[f.index(x, y)], 0, "background at ({x},{y})");
        assert!((f.depth[f.index(x, y)] - 3.0).abs() < 0.01);
    }
    // The front face spans x in [-0.5, 0.5] at depth 1.5: fx * 1 / 1.5 pixels wide.
    let row: Vec<u32> = (0..s.width).map(|x| f.instance[f.index(x, cy)]).collect();
    let width = row.iter().filter(|&&i| i == 7).count() as f32;
    let expected = k.fx / 1.5;
    assert!((width - expected).abs() <= 2.0, "box {width} px wide, expected {expected}");
}

/// (c) A quad edge at x = 1 m, depth 3 m projects to u = cx + fx / 3 (640x480, default hfov).
#[test]
fn projection_matches_intrinsics_640x480() {
    let s = SensorSpec::default();
    assert_eq!((s.width, s.height), (640, 480));
    let sc = scene(vec![wall(-6.0, 100.0, 0, 0), rect([1.0, 2.0], [-0.5, 0.5], -3.0, 3, 0)], vec![grey()]);
    let f = render(ctx(), &sc, &s, origin(), DEFAULT_SHADING);
    let k = s.intrinsics();
    let v_mid = k.cy as u32;
    let first_u = (0..s.width).find(|&u| f.instance[f.index(u, v_mid)] == 3).expect("quad visible");
    let edge_u = k.cx + k.fx * 1.0 / 3.0;
    assert!((first_u as f32 + 0.5 - edge_u).abs() <= 1.0, "left edge at pixel {first_u}, expected {edge_u}");
    let last_u = (0..s.width).rev().find(|&u| f.instance[f.index(u, v_mid)] == 3).unwrap();
    let right_u = k.cx + k.fx * 2.0 / 3.0;
    assert!((last_u as f32 + 0.5 - right_u).abs() <= 1.0, "right edge at pixel {last_u}, expected {right_u}");
    let u_mid = (first_u + last_u) / 2;
    let top_v = (0..s.height).find(|&v| f.instance[f.index(u_mid, v)] == 3).unwrap();
    let edge_v = k.cy - k.fy * 0.5 / 3.0;
    assert!((top_v as f32 + 0.5 - edge_v).abs() <= 1.0, "top edge at row {top_v}, expected {edge_v}");
    // Unprojecting a quad pixel with its depth lands on the quad.
    let d = f.depth[f.index(u_mid, v_mid)];
    let p = k.unproject(u_mid as f32 + 0.5, v_mid as f32 + 0.5, d);
    assert!((p.z + 3.0).abs() < 0.01 && (1.0..=2.0).contains(&p.x) && p.y.abs() < 0.01, "{p}");
}

/// (d) Vulkan (lavapipe) and GL (llvmpipe) produce the same frame.
#[test]
fn vulkan_and_gl_agree() {
    let texture =
        Texture { width: 4, height: 4, rgba: (0..16).flat_map(|i| if (i % 4 < 2) ^ (i / 4 < 2) { [250, 200, 30, 255] } else { [20, 90, 200, 255] }).collect() };
    let mut sc = box_scene();
    sc.textures.push(texture);
    sc.materials.push(material([1.0, 1.0, 1.0, 1.0], Some(0), true));
    sc.meshes.push(rect([-1.2, -0.2], [0.2, 1.2], -2.0, 11, 1));
    let s = spec(128, 96, 90.0);
    let pose = Pose::from_yaw_pitch(Vec3::new(0.1, 0.05, 0.0), 0.1, -0.05);
    let vk = render(ctx_for(Backend::Vulkan), &sc, &s, pose, DEFAULT_SHADING);
    let gl = render(ctx_for(Backend::Gl), &sc, &s, pose, DEFAULT_SHADING);
    let rgb_diff: f64 = vk.rgb.iter().zip(&gl.rgb).map(|(&a, &b)| (a as f64 - b as f64).abs()).sum::<f64>() / vk.rgb.len() as f64;
    assert!(rgb_diff < 2.0, "mean abs RGB difference {rgb_diff}");
    let n = vk.depth.len();
    let depth_bad = vk.depth.iter().zip(&gl.depth).filter(|(a, b)| (*a - *b).abs() >= 0.01).count();
    assert!(depth_bad * 100 < n, "{depth_bad} of {n} depths differ by 1 cm or more");
    let id_same = vk.instance.iter().zip(&gl.instance).filter(|(a, b)| a == b).count();
    assert!(id_same as f64 >= 0.99 * n as f64, "only {id_same} of {n} ids agree");
    assert!(vk.instance.contains(&11) && vk.instance.contains(&7));
}

/// (e) Widths whose rows are not 256-byte aligned are read back unskewed.
#[test]
fn unaligned_width_reads_back_correctly() {
    let s = spec(100, 75, 90.0);
    let f = render(ctx(), &box_scene(), &s, origin(), DEFAULT_SHADING);
    let k = s.intrinsics();
    assert_eq!(f.instance[f.index(k.cx as u32, k.cy as u32)], 7);
    // The box's left edge is the same column in every row it covers.
    let mut lefts = Vec::new();
    for y in 0..s.height {
        if let Some(x) = (0..s.width).find(|&x| f.instance[f.index(x, y)] == 7) {
            lefts.push(x);
        }
    }
    let expected_rows = 2.0 * k.fy * 0.5 / 1.5;
    assert!((lefts.len() as f32 - expected_rows).abs() <= 2.0, "{} rows, expected {expected_rows}", lefts.len());
    assert!(lefts.iter().all(|&x| x == lefts[0]), "skewed rows: {lefts:?}");
    let expected_left = k.cx - k.fx * 0.5 / 1.5;
    assert!((lefts[0] as f32 + 0.5 - expected_left).abs() <= 1.0);
    for y in [0, s.height - 1] {
        for x in [0, s.width - 1] {
            assert!((f.depth[f.index(x, y)] - 3.0).abs() < 0.01);
        }
    }
}

/// (f) HM3D-style semantic meshes: ids from an id texture and from vertices; render-mesh ids ignored (both backends).
#[test]
fn semantic_meshes_provide_ids() {
    let mut sc = scene(
        vec![
            wall(-3.0, 4.0, 99, 0),
            cuboid(Vec3::new(-0.5, -0.5, -2.5), Vec3::new(0.5, 0.5, -1.5), 55, 0),
            // Render-only occluder with no semantic counterpart (upper left).
            rect([-2.6, -1.6], [0.9, 1.9], -2.0, 98, 0),
        ],
        vec![grey()],
    );
    // The wall again, tessellated differently (4x4 grid), uv over the whole wall.
    let mut sem_wall = Mesh { material: 0, ..Default::default() };
    let n = 4;
    for j in 0..n {
        for i in 0..n {
            let (x0, x1) = (-4.0 + 8.0 * i as f32 / n as f32, -4.0 + 8.0 * (i + 1) as f32 / n as f32);
            let (y0, y1) = (-4.0 + 8.0 * j as f32 / n as f32, -4.0 + 8.0 * (j + 1) as f32 / n as f32);
            let mut q = rect([x0, x1], [y0, y1], -3.0, 0, 0);
            q.uvs = [[x0, y0], [x1, y0], [x1, y1], [x0, y1]].map(|[x, y]| [(x + 4.0) / 8.0, (4.0 - y) / 8.0]).to_vec();
            q.indices = vec![0, 1, 3, 1, 2, 3];
            sem_wall.append(&q);
        }
    }
    let sem_box = cuboid(Vec3::new(-0.5, -0.5, -2.5), Vec3::new(0.5, 0.5, -1.5), 7, 5);
    sc.semantic_meshes = Some(SemanticMeshes { meshes: vec![sem_wall, sem_box], id_textures: vec![IdTexture { width: 2, height: 2, ids: vec![1, 2, 3, 4] }] });
    let s = spec(128, 96, 90.0);
    for backend in [Backend::Vulkan, Backend::Gl] {
        let f = render(ctx_for(backend), &sc, &s, origin(), DEFAULT_SHADING);
        let id = |x, y| f.instance[f.index(x, y)];
        assert_eq!(id(64, 48), 7, "box from vertex ids");
        assert_eq!(id(100, 15), 2, "top right of wall");
        assert_eq!(id(20, 80), 3, "bottom left of wall");
        assert_eq!(id(100, 80), 4, "bottom right of wall");
        assert_eq!(id(30, 30), 1, "top left of wall");
        // The render-only occluder hides the wall's semantic surface: no id there.
        let k = s.intrinsics();
        let (u, v) = (k.cx + k.fx * -2.1 / 2.0, k.cy - k.fy * 1.4 / 2.0);
        assert_eq!(id(u as u32, v as u32), 0, "render-only occluder");
        assert!(!f.instance.contains(&99) && !f.instance.contains(&55) && !f.instance.contains(&98));
        // Every wall pixel not covered by the box or the occluder got an id (coplanar tolerance works).
        let wall_px = (0..f.instance.len()).filter(|&i| (f.depth[i] - 3.0).abs() < 0.01).count();
        let with_id = (0..f.instance.len()).filter(|&i| (f.depth[i] - 3.0).abs() < 0.01 && f.instance[i] != 0).count();
        assert_eq!(with_id, wall_px, "wall pixels without a semantic id");
    }
}

/// (g) Unlit colours: the stored RGB is the sRGB base colour (times texture and vertex colour).
#[test]
fn unlit_colours_are_exact() {
    let s = spec(64, 48, 90.0);
    let red = scene(vec![wall(-3.0, 50.0, 0, 0)], vec![material([1.0, 0.0, 0.0, 1.0], None, false)]);
    let f = render(ctx(), &red, &s, origin(), 0.0);
    assert!(f.rgb.chunks_exact(3).all(|p| p == [255, 0, 0]), "red wall: {:?}", rgb(&f, 0, 0));

    let half = scene(vec![wall(-3.0, 50.0, 0, 0)], vec![material([0.5, 0.25, 1.0, 1.0], None, false)]);
    let f = render(ctx(), &half, &s, origin(), 0.0);
    let p = rgb(&f, 32, 24);
    for (got, want) in p.iter().zip([127.5f32, 63.75, 255.0]) {
        assert!((*got as f32 - want).abs() <= 1.0, "{p:?}");
    }

    let mut vc = wall(-3.0, 50.0, 0, 0);
    vc.colors = vec![[200, 100, 50, 255]; 4];
    let f = render(ctx(), &scene(vec![vc], vec![material([1.0; 4], None, false)]), &s, origin(), 0.0);
    let p = rgb(&f, 32, 24);
    assert!(p.iter().zip([200, 100, 50]).all(|(a, b)| (*a as i32 - b).abs() <= 1), "{p:?}");

    // A 4x4 texture of 2x2 blocks on a quad filling the view: block centres show the texel colours.
    let blocks = [[255u8, 0, 0, 255], [0, 255, 0, 255], [0, 0, 255, 255], [255, 255, 255, 255]];
    let rgba = (0..16).flat_map(|i| blocks[(i / 8) * 2 + (i % 4) / 2]).collect();
    let mut sc = scene(vec![rect([-1.0, 1.0], [-0.75, 0.75], -1.0, 0, 0)], vec![material([1.0; 4], Some(0), false)]);
    sc.textures.push(Texture { width: 4, height: 4, rgba });
    let f = render(ctx(), &sc, &s, origin(), 0.0);
    assert_eq!(rgb(&f, 16, 12), [255, 0, 0]);
    assert_eq!(rgb(&f, 48, 12), [0, 255, 0]);
    assert_eq!(rgb(&f, 16, 36), [0, 0, 255]);
    assert_eq!(rgb(&f, 48, 36), [255, 255, 255]);
}

/// Shading darkens surfaces seen obliquely; facing the camera they keep the unlit colour.
#[test]
fn headlight_shading() {
    let s = spec(128, 96, 90.0);
    let sc = scene(vec![wall(-3.0, 50.0, 0, 0)], vec![material([1.0; 4], None, false)]);
    let f = render(ctx(), &sc, &s, origin(), 1.0);
    let centre = rgb(&f, 64, 48)[0];
    let corner = rgb(&f, 0, 0)[0];
    assert!(centre >= 253, "centre {centre}");
    // At the corner cos = 3 / |(3, 3, 2.25)| ~ 0.6, so about sRGB(0.6) ~ 203.
    assert!((190..=215).contains(&corner), "corner {corner}");
}

#[test]
fn culling_and_double_sided() {
    let s = spec(64, 48, 90.0);
    // A wall facing away from the camera (-Z normal).
    let mut back = wall(-3.0, 50.0, 4, 0);
    back.indices = vec![0, 2, 1, 0, 3, 2];
    let single = render(ctx(), &scene(vec![back.clone()], vec![grey()]), &s, origin(), 0.0);
    assert!(single.instance.iter().all(|&i| i == 0) && single.depth.iter().all(|&d| d == 0.0));
    assert!(single.rgb.iter().all(|&v| v == 0), "background is black");
    let double = render(ctx(), &scene(vec![back], vec![material([0.8; 4], None, true)]), &s, origin(), 0.0);
    assert!(double.instance.iter().all(|&i| i == 4));
    // A single-sided box is visible from outside (faces wound outwards).
    let f = render(ctx(), &box_scene(), &s, origin(), 0.0);
    assert_eq!(f.instance[f.index(32, 24)], 7);
}

#[test]
fn nothing_beyond_far_plane() {
    let s = SensorSpec { far_m: 5.0, ..spec(64, 48, 90.0) };
    let f = render(ctx(), &scene(vec![wall(-8.0, 50.0, 3, 0)], vec![grey()]), &s, origin(), DEFAULT_SHADING);
    assert!(f.depth.iter().all(|&d| d == 0.0));
    assert!(f.instance.iter().all(|&i| i == 0));
    assert!(f.rgb.iter().all(|&v| v == 0));
}

/// The camera pose is honoured: yaw 90 degrees looks down -X.
#[test]
fn camera_pose_turns_the_view() {
    let sc = scene(vec![wall(-3.0, 50.0, 0, 0), cuboid(Vec3::new(-3.5, 0.5, -0.5), Vec3::new(-2.5, 1.5, 0.5), 9, 0)], vec![grey()]);
    let s = spec(64, 48, 90.0);
    let pose = Pose::from_yaw_pitch(Vec3::new(0.0, 1.0, 0.0), std::f32::consts::FRAC_PI_2, 0.0);
    let f = render(ctx(), &sc, &s, pose, DEFAULT_SHADING);
    assert_eq!(f.instance[f.index(32, 24)], 9);
    assert!((f.depth[f.index(32, 24)] - 2.5).abs() < 0.01);
}

/// One renderer, one target, many frames: `render_into` reuses the frame and stays consistent.
#[test]
fn repeated_frames_reuse_buffers() {
    let c = ctx();
    let sc = box_scene();
    let r = SceneRenderer::new(c, &sc).unwrap();
    let mut t = SensorTarget::new(c, &spec(96, 64, 90.0)).unwrap();
    let mut frame = Frame::default();
    let a = origin();
    let b = Pose::new(Vec3::new(2.0, 0.0, 0.0), Quat::IDENTITY);
    r.render_into(c, &mut t, &a, &mut frame).unwrap();
    let first = frame.clone();
    r.render_into(c, &mut t, &b, &mut frame).unwrap();
    assert_ne!(first.instance, frame.instance);
    r.render_into(c, &mut t, &a, &mut frame).unwrap();
    assert_eq!(first.rgb, frame.rgb);
    assert_eq!(first.depth, frame.depth);
    assert_eq!(first.instance, frame.instance);
}

#[test]
fn bad_inputs_are_errors() {
    let c = ctx();
    let mut m = wall(-3.0, 1.0, 0, 0);
    m.indices.push(17);
    m.indices.extend([0, 1]);
    let e = SceneRenderer::new(c, &scene(vec![m], vec![])).unwrap_err();
    assert!(e.to_string().contains("out of range"), "{e}");
    let e = SensorTarget::new(c, &spec(0, 10, 90.0)).unwrap_err();
    assert!(matches!(e, RenderError::InvalidSensor(_)), "{e}");
    // An empty scene and a missing material/texture render (black, default material).
    let f = render(c, &Scene::default(), &spec(16, 16, 90.0), origin(), DEFAULT_SHADING);
    assert!(f.rgb.iter().all(|&v| v == 0));
    let mut sc = scene(vec![wall(-3.0, 50.0, 0, 3)], vec![material([1.0; 4], Some(9), false)]);
    sc.meshes.push(wall(-4.0, 50.0, 0, 0));
    let f = render(c, &sc, &spec(16, 16, 90.0), origin(), 0.0);
    assert!((f.depth[0] - 3.0).abs() < 0.01);
    assert_eq!(rgb(&f, 8, 8), [204, 204, 204]);
}

#[test]
fn types_are_send_and_sync() {
    fn check<T: Send + Sync>() {}
    check::<RenderContext>();
    check::<SceneRenderer>();
    check::<SensorTarget>();
}

/// Minified textures use the mip chain (averaged in linear space); odd sizes upload.
#[test]
fn textures_are_mipmapped() {
    let s = spec(128, 96, 90.0);
    let checker = (0..64 * 64).flat_map(|i| if (i % 64 + i / 64) % 2 == 0 { [255u8; 4] } else { [0, 0, 0, 255] }).collect();
    let odd = (0..5 * 3).flat_map(|_| [10u8, 120, 240, 255]).collect();
    let mut sc = scene(
        vec![rect([-0.5, 0.5], [-0.5, 0.5], -20.0, 1, 0), rect([-3.0, -1.0], [-1.0, 1.0], -3.0, 2, 1)],
        vec![material([1.0; 4], Some(0), false), material([1.0; 4], Some(1), false)],
    );
    sc.textures = vec![Texture { width: 64, height: 64, rgba: checker }, Texture { width: 5, height: 3, rgba: odd }];
    let f = render(ctx(), &sc, &s, origin(), 0.0);
    let p = rgb(&f, 64, 48);
    assert!(p.iter().all(|&c| (186..=190).contains(&c)), "far checker should average to sRGB(0.5) ~ 188: {p:?}");
    let k = s.intrinsics();
    let q = rgb(&f, (k.cx - k.fx * 2.0 / 3.0) as u32, 48);
    assert_eq!(q, [10, 120, 240]);
}

/// Semantic geometry coplanar with an oblique render surface but triangulated differently still gets its id.
#[test]
fn semantic_ids_on_oblique_coplanar_surface() {
    // A floor at y = -1.3, seen from a camera pitched down and yawed.
    let floor = |n: usize, flip: bool, id: u32| {
        let mut m = Mesh::default();
        for j in 0..n {
            for i in 0..n {
                let x = |k: usize| -20.0 + 40.0 * k as f32 / n as f32;
                let z = |k: usize| 5.0 - 40.0 * k as f32 / n as f32;
                let c = [(x(i), z(j)), (x(i + 1), z(j)), (x(i + 1), z(j + 1)), (x(i), z(j + 1))].map(|(x, z)| Vec3::new(x, -1.3, z));
                let mut q = quad(c, id, 0);
                if flip {
                    q.indices = vec![0, 1, 3, 1, 2, 3];
                }
                m.append(&q);
            }
        }
        m
    };
    let mut sc = scene(vec![floor(1, false, 0)], vec![material([0.8; 4], None, true)]);
    sc.semantic_meshes = Some(SemanticMeshes { meshes: vec![floor(7, true, 5)], id_textures: vec![] });
    let s = spec(160, 120, 90.0);
    let pose = Pose::from_yaw_pitch(Vec3::ZERO, 0.4, -0.5);
    for backend in [Backend::Vulkan, Backend::Gl] {
        let f = render(ctx_for(backend), &sc, &s, pose, DEFAULT_SHADING);
        let hit = f.depth.iter().filter(|&&d| d > 0.0).count();
        let with_id = f.instance.iter().filter(|&&i| i == 5).count();
        assert!(hit > 1000, "floor visible");
        assert_eq!(with_id, hit, "{backend}: floor pixels without the semantic id");
    }
}

/// Throughput on a ~78k-triangle scene at 640x480 (timing only; run with `--ignored --nocapture`).
#[test]
#[ignore = "throughput benchmark, not a check: run with --ignored --nocapture to print frames per second"]
fn render_throughput_640x480() {
    use std::f32::consts::{FRAC_PI_2, PI};
    // A tessellated room (6 x 3200 triangles) and ~4900 boxes over 40 materials, 8 of them textured.
    let mut sc = Scene::default();
    for i in 0..40u32 {
        let tex = (i % 5 == 0).then(|| {
            let rgba = (0..512 * 512u32).flat_map(|k| [(k % 251) as u8, (k / 512 % 256) as u8, (i * 6) as u8, 255]).collect();
            sc.textures.push(Texture { width: 512, height: 512, rgba });
            sc.textures.len() - 1
        });
        sc.materials.push(material([0.3 + 0.017 * i as f32, 0.6, 0.4, 1.0], tex, i % 2 == 0));
    }
    let rotations = [
        Quat::IDENTITY,
        Quat::from_rotation_y(FRAC_PI_2),
        Quat::from_rotation_y(PI),
        Quat::from_rotation_y(-FRAC_PI_2),
        Quat::from_rotation_x(FRAC_PI_2),
        Quat::from_rotation_x(-FRAC_PI_2),
    ];
    for (face, rot) in rotations.into_iter().enumerate() {
        let mut m = Mesh { material: face, ..Default::default() };
        let n = 40;
        let at = |k: usize| -5.0 + 10.0 * k as f32 / n as f32;
        for j in 0..n {
            for i in 0..n {
                let mut q = rect([at(i), at(i + 1)], [at(j), at(j + 1)], -5.0, 0, face);
                for p in q.positions.iter_mut().chain(q.normals.iter_mut()) {
                    *p = (rot * Vec3::from(*p)).to_array();
                }
                m.append(&q);
            }
        }
        sc.meshes.push(m);
    }
    let mut state = 12345u32;
    let mut rnd = || {
        state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        (state >> 8) as f32 / (1 << 24) as f32
    };
    for k in 0..5000u32 {
        let c = Vec3::new(rnd() * 8.0 - 4.0, rnd() * 8.0 - 4.0, rnd() * 8.0 - 4.0);
        let h = 0.05 + rnd() * 0.3;
        if c.length() > 1.5 {
            sc.meshes.push(cuboid(c - h, c + h, k + 1, (k % 40) as usize));
        }
    }
    eprintln!("{} triangles", sc.triangle_count());
    for b in [Backend::Vulkan, Backend::Gl] {
        let c = ctx_for(b);
        let t0 = std::time::Instant::now();
        let r = SceneRenderer::new(c, &sc).unwrap();
        let mut t = SensorTarget::new(c, &SensorSpec::default()).unwrap();
        let mut f = Frame::default();
        r.render_into(c, &mut t, &origin(), &mut f).unwrap();
        eprintln!("{}: upload + first frame {:?}", c.describe(), t0.elapsed());
        let mut fps = Vec::new();
        for _ in 0..5 {
            let n = 60;
            let t0 = std::time::Instant::now();
            for i in 0..n {
                r.render_into(c, &mut t, &Pose::from_yaw_pitch(Vec3::ZERO, i as f32 * 0.1, 0.1), &mut f).unwrap();
            }
            fps.push((n as f64 / t0.elapsed().as_secs_f64()).round() as u32);
        }
        eprintln!("{b}: FPS per round of 60 frames {fps:?}");
    }
}

/// Frustum culling changes no pixel: a bundled home rendered from a grid of poses, with and without culling,
/// gives identical frames, and the culled frames draw well under all of the home. Drawing nearest first
/// changes no depth and at most 0.5 % of the ids (coplanar ties).
#[test]
fn frustum_culling_changes_no_pixel() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/2BedroomApartment/2BedroomApartment.glb");
    let scene = crate::scene::load(&path).expect("bundled home");
    let ctx = ctx();
    let mut r = SceneRenderer::new(ctx, &scene).expect("upload");
    let spec = spec(160, 120, 90.0);
    let mut target = SensorTarget::new(ctx, &spec).expect("target");
    let b = scene.bounds();
    let (lo, hi) = (b.min, b.max);
    let (mut drawn, mut all) = (0usize, 0usize);
    for i in 1..4 {
        for j in 1..4 {
            for k in 0..4 {
                let p = Vec3::new(lo[0] + (hi[0] - lo[0]) * i as f32 / 4.0, lo[1] + 1.25, lo[2] + (hi[2] - lo[2]) * j as f32 / 4.0);
                let pose = Pose::new(p, Quat::from_rotation_y(k as f32 * std::f32::consts::FRAC_PI_2 + 0.3));
                r.cull = true;
                let culled = r.render(ctx, &mut target, &pose).unwrap();
                drawn += r.drawn(&target, &pose).1;
                r.cull = false;
                let full = r.render(ctx, &mut target, &pose).unwrap();
                all += r.drawn(&target, &pose).1;
                assert_eq!(culled.rgb, full.rgb, "rgb at {p} turn {k}");
                assert_eq!(culled.depth, full.depth, "depth at {p} turn {k}");
                assert_eq!(culled.instance, full.instance, "ids at {p} turn {k}");
                // Build order instead of nearest first: only surfaces at exactly the same depth may swap.
                r.front_to_back = false;
                let unsorted = r.render(ctx, &mut target, &pose).unwrap();
                r.front_to_back = true;
                let differ = unsorted.depth.iter().zip(&full.depth).filter(|(a, b)| (*a - *b).abs() > 1e-4).count();
                assert_eq!(differ, 0, "depth changed with the draw order at {p} turn {k}");
                let ids = unsorted.instance.iter().zip(&full.instance).filter(|(a, b)| a != b).count();
                assert!(ids * 200 <= full.instance.len(), "{ids} ids changed with the draw order at {p} turn {k}");
            }
        }
    }
    assert!(all >= 36 * r.triangle_count(), "unculled frames draw every triangle");
    assert!(drawn * 2 < all, "culling drew {drawn} of {all} triangles");
}

#[test]
fn frustum_test_keeps_boxes_in_view_and_drops_those_behind() {
    let spec = spec(640, 480, 90.0);
    // Camera at the origin looking down -Z.
    let planes = super::renderer::frustum_planes(&(spec.projection() * origin().view()));
    let b = |lo: [f32; 3], hi: [f32; 3]| super::renderer::box_in_frustum(&planes, (lo, hi), 0.0);
    assert!(b([-0.5, -0.5, -3.0], [0.5, 0.5, -2.0]), "ahead");
    assert!(!b([-0.5, -0.5, 1.0], [0.5, 0.5, 2.0]), "behind");
    assert!(!b([5.0, -0.5, -3.0], [6.0, 0.5, -2.0]), "right of a 90° view at 3 m");
    assert!(b([2.5, -0.5, -3.0], [6.0, 0.5, -2.0]), "straddles the right plane");
    assert!(b([-100.0, -100.0, -100.0], [100.0, 100.0, 100.0]), "around the camera");
    assert!(!b([-0.5, -0.5, -2000.0], [0.5, 0.5, -1500.0]), "beyond the far plane");
}
