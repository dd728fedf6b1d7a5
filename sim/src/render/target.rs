//! Per-sensor attachments, uniforms and the readback buffer.

use super::context::{CameraUniform, COLOR_FORMAT, DEPTH_FORMAT, INSTANCE_FORMAT, LINEAR_DEPTH_FORMAT};
use super::readback::Readback;
use super::{RenderContext, RenderError};
use crate::sensor::SensorSpec;
use glam::Mat4;

/// Everything one camera needs to render, allocated once: colour (sRGB), planar depth and instance
/// attachments, a depth buffer, the camera uniforms and a padded staging buffer.
pub struct SensorTarget {
    spec: SensorSpec,
    projection: Mat4,
    pub(crate) color_view: wgpu::TextureView,
    pub(crate) linear_depth_view: wgpu::TextureView,
    pub(crate) instance_view: wgpu::TextureView,
    pub(crate) depth_view: wgpu::TextureView,
    pub(crate) uniforms: wgpu::Buffer,
    pub(crate) camera_group: wgpu::BindGroup,
    pub(crate) readback: Readback,
    /// Whether frames read the instance-id attachment back (on by default; off leaves `Frame::instance` empty).
    read_ids: bool,
}

impl std::fmt::Debug for SensorTarget {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SensorTarget").field("width", &self.spec.width).field("height", &self.spec.height).finish()
    }
}

impl SensorTarget {
    pub fn new(ctx: &RenderContext, spec: &SensorSpec) -> Result<SensorTarget, RenderError> {
        spec.validate().map_err(RenderError::InvalidSensor)?;
        let (width, height) = (spec.width, spec.height);
        if width > ctx.max_texture_dim || height > ctx.max_texture_dim {
            return Err(RenderError::InvalidSensor(format!("sensor size {width}x{height} exceeds the adapter's texture limit {}", ctx.max_texture_dim)));
        }
        let device = &ctx.device;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let size = wgpu::Extent3d { width, height, depth_or_array_layers: 1 };
        let attachment = |format: wgpu::TextureFormat, label: &str, copy: bool| {
            let mut usage = wgpu::TextureUsages::RENDER_ATTACHMENT;
            if copy {
                usage |= wgpu::TextureUsages::COPY_SRC;
            }
            device
                .create_texture(&wgpu::TextureDescriptor {
                    label: Some(label),
                    size,
                    mip_level_count: 1,
                    sample_count: 1,
                    dimension: wgpu::TextureDimension::D2,
                    format,
                    usage,
                    view_formats: &[],
                })
                .create_view(&Default::default())
        };
        let color_view = attachment(COLOR_FORMAT, "colour", true);
        let linear_depth_view = attachment(LINEAR_DEPTH_FORMAT, "planar depth", true);
        let instance_view = attachment(INSTANCE_FORMAT, "instance ids", true);
        let depth_view = attachment(DEPTH_FORMAT, "depth buffer", false);
        let uniforms = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("camera uniforms"),
            size: std::mem::size_of::<CameraUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let camera_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("camera"),
            layout: &ctx.pipelines.camera_layout,
            entries: &[wgpu::BindGroupEntry { binding: 0, resource: uniforms.as_entire_binding() }],
        });
        let readback = Readback::new(ctx, width, height)?;
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(RenderError::Gpu { stage: "creating the sensor target", message: e.to_string() });
        }
        Ok(SensorTarget {
            spec: spec.clone(),
            projection: spec.projection(),
            color_view,
            linear_depth_view,
            instance_view,
            depth_view,
            uniforms,
            camera_group,
            readback,
            read_ids: true,
        })
    }

    /// Read the instance ids back with each frame (default) or not: a run that nobody consumes them in (no
    /// oracle, no video, no ground-truth diagnosis) skips their copy and conversion, and gets an empty
    /// `Frame::instance`.
    pub fn set_read_ids(&mut self, on: bool) {
        self.read_ids = on;
    }
    pub fn read_ids(&self) -> bool {
        self.read_ids
    }
    pub fn spec(&self) -> &SensorSpec {
        &self.spec
    }
    pub fn width(&self) -> u32 {
        self.spec.width
    }
    pub fn height(&self) -> u32 {
        self.spec.height
    }
    pub(crate) fn projection(&self) -> Mat4 {
        self.projection
    }
    pub(crate) fn color_texture(&self) -> &wgpu::Texture {
        self.color_view.texture()
    }
    pub(crate) fn linear_depth_texture(&self) -> &wgpu::Texture {
        self.linear_depth_view.texture()
    }
    pub(crate) fn instance_texture(&self) -> &wgpu::Texture {
        self.instance_view.texture()
    }
    /// Record the copies of what this target reads back into its staging buffer.
    pub(crate) fn encode_copies(&self, encoder: &mut wgpu::CommandEncoder) {
        let (c, d, i) = (self.color_texture(), self.linear_depth_texture(), self.instance_texture());
        let all = [c, d, i];
        self.readback.encode_copies(encoder, &all[..if self.read_ids { 3 } else { 2 }]);
    }
}
