//! GPU copies of one scene and the per-frame render + readback.

use super::context::{mesh_pipeline_index, CameraUniform, MaterialUniform, SemanticUniform, SemanticVertex, Vertex};
use super::textures::{solid_color_texture, srgb_to_linear, upload_color_texture, upload_id_texture};
use super::{RenderContext, RenderError, SensorTarget};
use crate::scene::{Material, Mesh, Scene};
use crate::sensor::{Frame, Pose};
use std::ops::Range;
use wgpu::util::DeviceExt;

/// Default headlight strength: light = 0.65 + 0.35 * |n·v|.
pub const DEFAULT_SHADING: f32 = 0.35;

/// Semantic meshes are drawn as if this fraction of their distance closer to the camera, so that surfaces
/// coplanar with (or up to 0.5 % of the distance behind) the rendered surface still pass the depth test.
pub const SEMANTIC_DEPTH_TOLERANCE: f32 = 0.005;

/// Largest vertex span of one draw: GL adapters only guarantee 24-bit index values.
const MAX_DRAW_VERTICES: u32 = (1 << 24) - 1;

/// Size of the cells (x, y, z in metres) that draws are cut into for frustum culling: a triangle belongs to
/// the cell of its centroid, and a draw holds one material's triangles of one cell, with their bounding box.
/// A room or two per cell: small enough that the rooms behind the camera cost nothing, large enough that a
/// home needs only a few hundred draws.
pub const CULL_CELL_M: [f32; 3] = [2.0, 3.0, 2.0];

struct Draw {
    /// Index into `Pipelines::mesh` (render meshes; 0 for semantic meshes).
    pipeline: usize,
    /// Index into `material_groups` (render meshes) or `SemanticGpu::groups`.
    group: usize,
    indices: Range<u32>,
    base_vertex: i32,
    /// World-space bounding box of the draw's triangles (min, max).
    bounds: ([f32; 3], [f32; 3]),
}

struct Geometry {
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
}

struct SemanticGpu {
    geometry: Option<Geometry>,
    groups: Vec<wgpu::BindGroup>,
    draws: Vec<Draw>,
}

/// A scene uploaded once to the GPU: vertex/index buffers, textures and per-material bind groups.
pub struct SceneRenderer {
    /// Headlight strength in 0..=1; 0 = unlit (Habitat's flat HM3D shading). Default [`DEFAULT_SHADING`].
    pub shading: f32,
    geometry: Option<Geometry>,
    material_groups: Vec<wgpu::BindGroup>,
    draws: Vec<Draw>,
    semantic: Option<SemanticGpu>,
    triangles: usize,
    /// Skip draws whose bounding box lies outside the view frustum (default on). The frame is the same either
    /// way (culled draws have no triangle in view).
    pub cull: bool,
    /// Make the draws nearest the camera first (default on), so that hidden surfaces fail the early depth test
    /// instead of being shaded and overwritten. Only which of two surfaces at exactly the same depth wins can
    /// change. `mcnav bench sim --cull off` turns this and culling off (the renderer as it was).
    pub front_to_back: bool,
}

impl std::fmt::Debug for SceneRenderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SceneRenderer")
            .field("shading", &self.shading)
            .field("triangles", &self.triangles)
            .field("draws", &self.draws.len())
            .field("semantic_draws", &self.semantic.as_ref().map(|s| s.draws.len()))
            .finish()
    }
}

/// Validate a mesh's indices; returns the usable index count (whole triangles).
fn check_mesh(what: &str, i: usize, m: &Mesh) -> Result<usize, RenderError> {
    let n = m.positions.len();
    if let Some(bad) = m.indices.iter().find(|&&ix| ix as usize >= n) {
        return Err(RenderError::InvalidScene(format!("{what} {i}: index {bad} out of range for {n} vertices")));
    }
    Ok(m.indices.len() / 3 * 3)
}

/// Order meshes by key and cut them into draws (same key, vertex span below the GL index limit), then each
/// draw into one per culling cell ([`split_by_cell`]). `push` appends a mesh's vertices; returns vertex and
/// index arrays and the draws.
fn batch<V: Copy>(meshes: &[&Mesh], keys: &[(usize, usize)], base_vertex_ok: bool, mut push: impl FnMut(&Mesh, &mut Vec<V>)) -> (Vec<V>, Vec<u32>, Vec<Draw>) {
    let mut order: Vec<usize> = (0..meshes.len()).collect();
    order.sort_by_key(|&i| keys[i]);
    let mut vertices = Vec::new();
    let mut positions: Vec<[f32; 3]> = Vec::new();
    let mut indices: Vec<u32> = Vec::new();
    let mut draws: Vec<Draw> = Vec::new();
    let mut group_base = 0u32;
    for &i in &order {
        let m = meshes[i];
        let usable = m.indices.len() / 3 * 3;
        if usable == 0 {
            continue;
        }
        let (pipeline, group) = keys[i];
        let start = vertices.len() as u32;
        let end = start + m.positions.len() as u32;
        let same = draws.last().is_some_and(|d| d.group == group && d.pipeline == pipeline);
        let fits = !base_vertex_ok || end - group_base <= MAX_DRAW_VERTICES;
        if !(same && fits) {
            if base_vertex_ok {
                group_base = start;
            }
            let at = indices.len() as u32;
            draws.push(Draw { pipeline, group, indices: at..at, base_vertex: group_base as i32, bounds: ([0.0; 3], [0.0; 3]) });
        }
        push(m, &mut vertices);
        positions.extend_from_slice(&m.positions);
        let offset = start - group_base;
        indices.extend(m.indices[..usable].iter().map(|ix| ix + offset));
        draws.last_mut().expect("draw").indices.end = indices.len() as u32;
    }
    split_by_cell(&draws, &indices, &vertices, &positions, base_vertex_ok)
}

/// Cut each draw into one per [`CULL_CELL_M`] cell: its triangles are grouped (stably) by the cell of their
/// centroid, and each cell's triangles become a draw with its own compact run of vertices (a vertex shared by
/// two cells is copied) and its bounding box. Compact runs matter on llvmpipe, whose vertex stage works over a
/// draw's whole index range. Linear in the triangle count but for the sort within a draw (n log n).
fn split_by_cell<V: Copy>(draws: &[Draw], indices: &[u32], vertices: &[V], positions: &[[f32; 3]], base_vertex_ok: bool) -> (Vec<V>, Vec<u32>, Vec<Draw>) {
    let (mut out_v, mut out_i, mut out) = (Vec::with_capacity(vertices.len()), Vec::with_capacity(indices.len()), Vec::with_capacity(draws.len()));
    // Old vertex → new vertex within the current run (u32::MAX: not yet copied).
    let mut remap = vec![u32::MAX; vertices.len()];
    let mut touched: Vec<usize> = Vec::new();
    for d in draws {
        let base = d.base_vertex as usize;
        let mut tris: Vec<([i32; 3], [usize; 3])> = indices[d.indices.start as usize..d.indices.end as usize]
            .chunks_exact(3)
            .map(|t| {
                let v = [base + t[0] as usize, base + t[1] as usize, base + t[2] as usize];
                let (a, b, c) = (positions[v[0]], positions[v[1]], positions[v[2]]);
                let cell = std::array::from_fn(|k| ((a[k] + b[k] + c[k]) / 3.0 / CULL_CELL_M[k]).floor().clamp(-1e6, 1e6) as i32);
                (cell, v)
            })
            .collect();
        tris.sort_by_key(|t| t.0);
        let mut k = 0;
        while k < tris.len() {
            let cell = tris[k].0;
            let (v_start, i_start) = (out_v.len() as u32, out_i.len() as u32);
            let local_base = if base_vertex_ok { v_start } else { 0 };
            let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
            while k < tris.len() && tris[k].0 == cell {
                for &a in &tris[k].1 {
                    if remap[a] == u32::MAX {
                        remap[a] = out_v.len() as u32;
                        touched.push(a);
                        out_v.push(vertices[a]);
                        let p = positions[a];
                        for j in 0..3 {
                            lo[j] = lo[j].min(p[j]);
                            hi[j] = hi[j].max(p[j]);
                        }
                    }
                    out_i.push(remap[a] - local_base);
                }
                k += 1;
            }
            for a in touched.drain(..) {
                remap[a] = u32::MAX;
            }
            out.push(Draw { pipeline: d.pipeline, group: d.group, indices: i_start..out_i.len() as u32, base_vertex: local_base as i32, bounds: (lo, hi) });
        }
    }
    (out_v, out_i, out)
}

/// The six planes (a, b, c, d with a·x + b·y + c·z + d ≥ 0 inside) of a view-projection matrix with wgpu's
/// 0..1 depth range (Gribb and Hartmann's extraction).
pub(super) fn frustum_planes(view_proj: &glam::Mat4) -> [glam::Vec4; 6] {
    let r = |i: usize| view_proj.row(i);
    [r(3) + r(0), r(3) - r(0), r(3) + r(1), r(3) - r(1), r(2), r(3) - r(2)]
}

/// Whether any part of the box may be inside the frustum (conservative: a box that straddles two planes
/// outside a corner is kept). The box is grown by `margin` (metres) on every side.
pub(super) fn box_in_frustum(planes: &[glam::Vec4; 6], (lo, hi): ([f32; 3], [f32; 3]), margin: f32) -> bool {
    planes.iter().all(|p| {
        // The box corner furthest along the plane normal.
        let c = glam::Vec3::new(
            if p.x >= 0.0 { hi[0] + margin } else { lo[0] - margin },
            if p.y >= 0.0 { hi[1] + margin } else { lo[1] - margin },
            if p.z >= 0.0 { hi[2] + margin } else { lo[2] - margin },
        );
        p.truncate().dot(c) + p.w >= 0.0
    })
}

fn upload_geometry<V: bytemuck::Pod>(ctx: &RenderContext, v: &[V], ix: &[u32], label: &str) -> Option<Geometry> {
    if v.is_empty() || ix.is_empty() {
        return None;
    }
    let vertices = ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some(label),
        contents: bytemuck::cast_slice(v),
        usage: wgpu::BufferUsages::VERTEX,
    });
    let indices = ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some(label),
        contents: bytemuck::cast_slice(ix),
        usage: wgpu::BufferUsages::INDEX,
    });
    Some(Geometry { vertices, indices })
}

fn uniform_buffer(ctx: &RenderContext, bytes: &[u8], label: &str) -> wgpu::Buffer {
    ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some(label), contents: bytes, usage: wgpu::BufferUsages::UNIFORM })
}

impl SceneRenderer {
    /// Upload `scene` (render meshes, textures, materials and, when present, its semantic meshes).
    pub fn new(ctx: &RenderContext, scene: &Scene) -> Result<SceneRenderer, RenderError> {
        let scope = ctx.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let result = Self::build(ctx, scene);
        let error = pollster::block_on(scope.pop());
        let renderer = result?;
        if let Some(e) = error {
            return Err(RenderError::Gpu { stage: "uploading the scene", message: e.to_string() });
        }
        Ok(renderer)
    }

    fn build(ctx: &RenderContext, scene: &Scene) -> Result<SceneRenderer, RenderError> {
        let default_material = Material::default();
        let material_of = |i: usize| if i < scene.materials.len() { i } else { scene.materials.len() };
        let material = |i: usize| scene.materials.get(i).unwrap_or(&default_material);

        // Which materials are drawn, and their textures (uploaded once each, only when used).
        let mut mesh_material = Vec::with_capacity(scene.meshes.len());
        let mut used = vec![false; scene.materials.len() + 1];
        for (i, m) in scene.meshes.iter().enumerate() {
            let usable = check_mesh("mesh", i, m)?;
            let mat = material_of(m.material);
            used[mat] |= usable > 0;
            mesh_material.push(mat);
        }
        let mut texture_views: Vec<Option<Option<wgpu::TextureView>>> = vec![None; scene.textures.len()];
        let mut material_views: Vec<Option<wgpu::TextureView>> = Vec::with_capacity(used.len());
        for (mi, &is_used) in used.iter().enumerate() {
            let mut view = None;
            if let (true, Some(ti)) = (is_used, material(mi).base_color_texture) {
                if let Some(slot) = texture_views.get_mut(ti) {
                    view = slot
                        .get_or_insert_with(|| {
                            let t = upload_color_texture(ctx, &scene.textures[ti], &format!("texture {ti}"));
                            if t.is_none() {
                                log::warn!("scene {}: texture {ti} has inconsistent size; untextured", scene.name);
                            }
                            t.map(|t| t.create_view(&Default::default()))
                        })
                        .clone();
                } else {
                    log::warn!("scene {}: material {mi} names missing texture {ti}; untextured", scene.name);
                }
            }
            material_views.push(view);
        }
        drop(texture_views);

        // Render geometry, one draw per (pipeline, material).
        let meshes: Vec<&Mesh> = scene.meshes.iter().collect();
        let keys: Vec<(usize, usize)> =
            mesh_material.iter().map(|&mi| (mesh_pipeline_index(material(mi).double_sided, material_views[mi].is_some()), mi)).collect();
        let (vertices, indices, draws) = batch(&meshes, &keys, ctx.base_vertex, |m, out: &mut Vec<Vertex>| {
            for (i, p) in m.positions.iter().enumerate() {
                out.push(Vertex {
                    pos: *p,
                    normal: m.normals.get(i).copied().unwrap_or([0.0; 3]),
                    uv: m.uvs.get(i).copied().unwrap_or([0.0; 2]),
                    color: m.colors.get(i).copied().unwrap_or([255; 4]),
                    instance: m.instance_ids.get(i).copied().unwrap_or(0),
                });
            }
        });
        let triangles = indices.len() / 3;
        let geometry = upload_geometry(ctx, &vertices, &indices, "scene geometry");
        drop((vertices, indices));

        // Material bind groups (untextured ones bind a white texture the shader does not sample).
        let white = solid_color_texture(ctx, [255; 4]).create_view(&Default::default());
        let mut material_groups = Vec::with_capacity(used.len());
        for (mi, view) in material_views.iter().enumerate() {
            let mat = material(mi);
            let c = mat.base_color;
            let u = MaterialUniform { base_color: [srgb_to_linear(c[0]), srgb_to_linear(c[1]), srgb_to_linear(c[2]), c[3]] };
            let buf = uniform_buffer(ctx, bytemuck::bytes_of(&u), "material");
            material_groups.push(ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some(&mat.name),
                layout: &ctx.pipelines.material_layout,
                entries: &[
                    wgpu::BindGroupEntry { binding: 0, resource: buf.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::TextureView(view.as_ref().unwrap_or(&white)) },
                    wgpu::BindGroupEntry { binding: 2, resource: wgpu::BindingResource::Sampler(&ctx.pipelines.sampler) },
                ],
            }));
        }

        let semantic = match &scene.semantic_meshes {
            Some(sem) => Some(Self::build_semantic(ctx, scene, sem)?),
            None => None,
        };

        Ok(SceneRenderer { shading: DEFAULT_SHADING, geometry, material_groups, draws, semantic, triangles, cull: true, front_to_back: true })
    }

    fn build_semantic(ctx: &RenderContext, scene: &Scene, sem: &crate::scene::SemanticMeshes) -> Result<SemanticGpu, RenderError> {
        // Group 0: per-vertex ids; group 1 + k: id texture k.
        let mut textures: Vec<Option<wgpu::TextureView>> = Vec::with_capacity(sem.id_textures.len());
        for (k, t) in sem.id_textures.iter().enumerate() {
            let up = upload_id_texture(ctx, t, &format!("id texture {k}"));
            if up.is_none() {
                log::warn!("scene {}: id texture {k} has inconsistent size; using vertex ids", scene.name);
            }
            textures.push(up.map(|t| t.create_view(&Default::default())));
        }
        let meshes: Vec<&Mesh> = sem.meshes.iter().collect();
        let mut keys = Vec::with_capacity(meshes.len());
        for (i, m) in meshes.iter().enumerate() {
            check_mesh("semantic mesh", i, m)?;
            let group = match textures.get(m.material) {
                Some(Some(_)) => 1 + m.material,
                _ => 0,
            };
            keys.push((0, group));
        }
        let (vertices, indices, draws) = batch(&meshes, &keys, ctx.base_vertex, |m, out: &mut Vec<SemanticVertex>| {
            for (i, p) in m.positions.iter().enumerate() {
                out.push(SemanticVertex { pos: *p, uv: m.uvs.get(i).copied().unwrap_or([0.0; 2]), instance: m.instance_ids.get(i).copied().unwrap_or(0) });
            }
        });
        let geometry = upload_geometry(ctx, &vertices, &indices, "semantic geometry");

        let dummy = upload_id_texture(ctx, &crate::scene::IdTexture { width: 1, height: 1, ids: vec![0] }, "no ids")
            .expect("1x1 id texture")
            .create_view(&Default::default());
        let group = |view: Option<&wgpu::TextureView>| {
            let u = SemanticUniform { use_texture: view.is_some() as u32, _pad: [0; 3] };
            let buf = uniform_buffer(ctx, bytemuck::bytes_of(&u), "semantic params");
            ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("semantic"),
                layout: &ctx.pipelines.semantic_layout,
                entries: &[
                    wgpu::BindGroupEntry { binding: 0, resource: buf.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::TextureView(view.unwrap_or(&dummy)) },
                ],
            })
        };
        let mut groups = vec![group(None)];
        for t in &textures {
            // Unusable textures still get a slot so group numbers stay `1 + k`; they are never drawn.
            groups.push(group(t.as_ref()));
        }
        Ok(SemanticGpu { geometry, groups, draws })
    }

    /// Triangles drawn per frame (render meshes).
    pub fn triangle_count(&self) -> usize {
        self.triangles
    }

    /// Draw calls per frame without culling (render meshes + semantic meshes).
    pub fn draw_count(&self) -> usize {
        self.draws.len() + self.semantic.as_ref().map_or(0, |s| s.draws.len())
    }

    /// Draw calls a frame from `camera` makes (with [`cull`](Self::cull) as set) and the triangles they hold.
    pub fn drawn(&self, target: &SensorTarget, camera: &Pose) -> (usize, usize) {
        let visible = self.visibility(&(target.projection() * camera.view()));
        let sem = self.semantic.iter().flat_map(|s| s.draws.iter());
        self.draws.iter().chain(sem).filter(|d| visible(d)).fold((0, 0), |(n, t), d| (n + 1, t + d.indices.len() / 3))
    }

    /// The visible draws in drawing order: nearest box first when [`front_to_back`](Self::front_to_back) (ties
    /// in build order), else build order.
    fn ordered<'a>(&self, draws: &'a [Draw], visible: &impl Fn(&Draw) -> bool, eye: glam::Vec3) -> Vec<&'a Draw> {
        let mut v: Vec<(f32, &Draw)> = draws
            .iter()
            .filter(|d| visible(d))
            .map(|d| {
                let (lo, hi) = d.bounds;
                let gap = glam::Vec3::from(lo).max(glam::Vec3::from(hi).min(eye)) - eye;
                (if self.front_to_back { gap.length_squared() } else { 0.0 }, d)
            })
            .collect();
        // Stable: equal distances keep the build order.
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
        v.into_iter().map(|(_, d)| d).collect()
    }

    /// Whether a draw is made under this view-projection.
    fn visibility(&self, view_proj: &glam::Mat4) -> impl Fn(&Draw) -> bool {
        let planes = frustum_planes(view_proj);
        let cull = self.cull;
        // Semantic meshes are drawn pulled towards the camera by SEMANTIC_DEPTH_TOLERANCE; 5 cm covers that and
        // rounding for any box within 10 m.
        move |d: &Draw| !cull || box_in_frustum(&planes, d.bounds, 0.05)
    }

    /// Whether instance ids come from separate semantic meshes.
    pub fn has_semantic_meshes(&self) -> bool {
        self.semantic.is_some()
    }

    /// Render one frame from `camera` (the camera's world pose) and read it back.
    pub fn render(&self, ctx: &RenderContext, target: &mut SensorTarget, camera: &Pose) -> Result<Frame, RenderError> {
        let mut frame = Frame::default();
        self.render_into(ctx, target, camera, &mut frame)?;
        Ok(frame)
    }

    /// [`render`](Self::render) into an existing frame, reusing its allocations.
    pub fn render_into(&self, ctx: &RenderContext, target: &mut SensorTarget, camera: &Pose, frame: &mut Frame) -> Result<(), RenderError> {
        render_batch(ctx, &mut [BatchJob { renderer: self, target, camera: *camera, frame }])
    }

    /// Write `target`'s camera uniforms and record its render pass and readback copies into `encoder`.
    fn encode(&self, ctx: &RenderContext, target: &SensorTarget, camera: &Pose, encoder: &mut wgpu::CommandEncoder) {
        let view = camera.view();
        let view_proj = target.projection() * view;
        let visible = self.visibility(&view_proj);
        let uniforms = CameraUniform {
            view_proj: view_proj.to_cols_array_2d(),
            view: view.to_cols_array_2d(),
            eye: camera.position.to_array(),
            shading: self.shading.clamp(0.0, 1.0),
            vertex_ids: self.semantic.is_none() as u32,
            semantic_scale: 1.0 - SEMANTIC_DEPTH_TOLERANCE,
            _pad: [0; 2],
        };
        let p = &ctx.pipelines;
        ctx.queue.write_buffer(&target.uniforms, 0, bytemuck::bytes_of(&uniforms));
        {
            let clear = |color: wgpu::Color| wgpu::Operations { load: wgpu::LoadOp::Clear(color), store: wgpu::StoreOp::Store };
            let attachment = |view, color| Some(wgpu::RenderPassColorAttachment { view, depth_slice: None, resolve_target: None, ops: clear(color) });
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("scene"),
                color_attachments: &[
                    attachment(&target.color_view, wgpu::Color::BLACK),
                    attachment(&target.linear_depth_view, wgpu::Color::TRANSPARENT),
                    Some(wgpu::RenderPassColorAttachment {
                        view: &target.instance_view,
                        depth_slice: None,
                        resolve_target: None,
                        // Ids nobody reads back need not be stored.
                        ops: wgpu::Operations {
                            load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
                            store: if target.read_ids() { wgpu::StoreOp::Store } else { wgpu::StoreOp::Discard },
                        },
                    }),
                ],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &target.depth_view,
                    depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(1.0), store: wgpu::StoreOp::Discard }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_bind_group(0, &target.camera_group, &[]);
            if let Some(g) = &self.geometry {
                pass.set_vertex_buffer(0, g.vertices.slice(..));
                pass.set_index_buffer(g.indices.slice(..), wgpu::IndexFormat::Uint32);
                let (mut pipeline, mut group) = (usize::MAX, usize::MAX);
                for d in self.ordered(&self.draws, &visible, camera.position) {
                    if pipeline != d.pipeline {
                        pass.set_pipeline(&p.mesh[d.pipeline]);
                        pipeline = d.pipeline;
                    }
                    if group != d.group {
                        pass.set_bind_group(1, &self.material_groups[d.group], &[]);
                        group = d.group;
                    }
                    pass.draw_indexed(d.indices.clone(), d.base_vertex, 0..1);
                }
            }
            if let Some(sem) = &self.semantic {
                if let Some(g) = &sem.geometry {
                    pass.set_pipeline(&p.semantic);
                    pass.set_vertex_buffer(0, g.vertices.slice(..));
                    pass.set_index_buffer(g.indices.slice(..), wgpu::IndexFormat::Uint32);
                    let mut group = usize::MAX;
                    for d in self.ordered(&sem.draws, &visible, camera.position) {
                        if group != d.group {
                            pass.set_bind_group(1, &sem.groups[d.group], &[]);
                            group = d.group;
                        }
                        pass.draw_indexed(d.indices.clone(), d.base_vertex, 0..1);
                    }
                }
            }
        }
        target.encode_copies(encoder);
    }
}

/// One camera of a [`render_batch`]: the scene it sees, its target, its world pose and the frame to fill.
pub struct BatchJob<'a> {
    pub renderer: &'a SceneRenderer,
    pub target: &'a mut SensorTarget,
    pub camera: Pose,
    pub frame: &'a mut Frame,
}

/// Render several cameras (of one scene or of several scenes uploaded to the same device) in **one command
/// submission**, then wait once and read every frame back. Each job's frame is what
/// [`SceneRenderer::render_into`] would give it alone (which is this with one job). On a GPU this is how many
/// environments fill the device; on a CPU adapter it saves the per-submission overhead only.
pub fn render_batch(ctx: &RenderContext, jobs: &mut [BatchJob<'_>]) -> Result<(), RenderError> {
    if jobs.is_empty() {
        return Ok(());
    }
    let scope = ctx.device.push_error_scope(wgpu::ErrorFilter::Validation);
    let mut encoder = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("frames") });
    for j in jobs.iter() {
        j.renderer.encode(ctx, j.target, &j.camera, &mut encoder);
    }
    let submission = ctx.queue.submit([encoder.finish()]);
    if let Some(e) = pollster::block_on(scope.pop()) {
        return Err(RenderError::Gpu { stage: "rendering a frame", message: e.to_string() });
    }
    for j in jobs.iter() {
        j.target.readback.map(j.target.read_ids());
    }
    ctx.device.poll(wgpu::PollType::Wait { submission_index: Some(submission), timeout: None }).map_err(|e| RenderError::Readback(e.to_string()))?;
    let mut result = Ok(());
    for j in jobs.iter_mut() {
        // Finish (and so unmap) every buffer even after a failure, so that the targets stay usable.
        let r = j.target.readback.finish(ctx, j.frame, j.target.read_ids());
        if result.is_ok() {
            result = r;
        }
    }
    result
}
