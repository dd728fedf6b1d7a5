//! One MAP_READ staging buffer holding the three attachments (colour, planar depth, ids), rows padded to
//! [`wgpu::COPY_BYTES_PER_ROW_ALIGNMENT`], and the conversion into a [`Frame`].

use super::{RenderContext, RenderError};
use crate::sensor::Frame;
use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::Arc;

/// Map callback states.
const PENDING: u8 = 0;
const MAPPED: u8 = 1;
const FAILED: u8 = 2;

pub(crate) struct Readback {
    width: u32,
    height: u32,
    /// Bytes per padded row (all three planes are 4 bytes a texel).
    padded_row: u32,
    /// Bytes per plane (multiple of 256).
    plane: u64,
    buffer: wgpu::Buffer,
    state: Arc<AtomicU8>,
}

pub(crate) fn padded_bytes_per_row(width: u32, bytes_per_texel: u32) -> u32 {
    let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
    (width * bytes_per_texel).div_ceil(align) * align
}

impl Readback {
    pub fn new(ctx: &RenderContext, width: u32, height: u32) -> Result<Readback, RenderError> {
        let padded_row = padded_bytes_per_row(width, 4);
        let plane = padded_row as u64 * height as u64;
        let size = plane * 3;
        if size > ctx.max_buffer_size {
            return Err(RenderError::InvalidSensor(format!(
                "sensor size {width}x{height} needs a {size}-byte readback buffer, over the device limit {}",
                ctx.max_buffer_size
            )));
        }
        let buffer = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("frame readback"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Ok(Readback { width, height, padded_row, plane, buffer, state: Arc::new(AtomicU8::new(PENDING)) })
    }

    /// Record the copies of the attachments into the staging buffer: colour, planar depth and, when given,
    /// the instance ids (plane `i` of the buffer holds `textures[i]`).
    pub fn encode_copies(&self, encoder: &mut wgpu::CommandEncoder, textures: &[&wgpu::Texture]) {
        let size = wgpu::Extent3d { width: self.width, height: self.height, depth_or_array_layers: 1 };
        for (i, tex) in textures.iter().enumerate() {
            encoder.copy_texture_to_buffer(
                tex.as_image_copy(),
                wgpu::TexelCopyBufferInfo {
                    buffer: &self.buffer,
                    layout: wgpu::TexelCopyBufferLayout {
                        offset: self.plane * i as u64,
                        bytes_per_row: Some(self.padded_row),
                        rows_per_image: Some(self.height),
                    },
                },
                size,
            );
        }
    }

    /// The byte range of the planes read: colour and depth, plus the ids when `ids`.
    fn planes(&self, ids: bool) -> std::ops::Range<u64> {
        0..self.plane * if ids { 3 } else { 2 }
    }

    /// Ask for the mapping of the planes read (the callback fires during a later device poll).
    pub(crate) fn map(&self, ids: bool) {
        self.state.store(PENDING, Ordering::Release);
        let state = self.state.clone();
        let slice = self.buffer.slice(self.planes(ids));
        slice.map_async(wgpu::MapMode::Read, move |r| {
            state.store(if r.is_ok() { MAPPED } else { FAILED }, Ordering::Release);
        });
    }

    /// After [`map`](Self::map) and a device poll that covered its submission: convert into `frame`, unmap.
    pub(crate) fn finish(&self, ctx: &RenderContext, frame: &mut Frame, ids: bool) -> Result<(), RenderError> {
        let slice = self.buffer.slice(self.planes(ids));
        match self.state.load(Ordering::Acquire) {
            MAPPED => {}
            FAILED => return Err(RenderError::Readback("mapping the staging buffer failed".into())),
            _ => {
                // The callback can lag the poll on some backends; one more blocking poll settles it.
                ctx.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| RenderError::Readback(e.to_string()))?;
                if self.state.load(Ordering::Acquire) != MAPPED {
                    return Err(RenderError::Readback("staging buffer was not mapped after waiting".into()));
                }
            }
        }
        {
            let view = slice.get_mapped_range().map_err(|e| RenderError::Readback(e.to_string()))?;
            self.convert(&view, frame, ids);
        }
        self.buffer.unmap();
        Ok(())
    }

    fn convert(&self, bytes: &[u8], frame: &mut Frame, ids: bool) {
        let (w, h) = (self.width as usize, self.height as usize);
        let row = self.padded_row as usize;
        let plane = self.plane as usize;
        frame.width = self.width;
        frame.height = self.height;
        frame.rgb.resize(w * h * 3, 0);
        frame.depth.resize(w * h, 0.0);
        frame.instance.resize(if ids { w * h } else { 0 }, 0);
        let (color, rest) = bytes.split_at(plane);
        let (depth, id_plane) = rest.split_at(plane);
        for y in 0..h {
            let src = &color[y * row..y * row + w * 4];
            let dst = &mut frame.rgb[y * w * 3..(y + 1) * w * 3];
            for (d, s) in dst.chunks_exact_mut(3).zip(src.chunks_exact(4)) {
                d.copy_from_slice(&s[..3]);
            }
            copy_u32_row(&depth[y * row..y * row + w * 4], bytemuck::cast_slice_mut(&mut frame.depth[y * w..(y + 1) * w]));
            if ids {
                copy_u32_row(&id_plane[y * row..y * row + w * 4], &mut frame.instance[y * w..(y + 1) * w]);
            }
        }
    }
}

/// Copy 4-byte texels (native endian) into `dst`; a memcpy when the mapped bytes are 4-aligned.
fn copy_u32_row(src: &[u8], dst: &mut [u32]) {
    match bytemuck::try_cast_slice::<u8, u32>(src) {
        Ok(s) => dst.copy_from_slice(s),
        Err(_) => {
            for (d, s) in dst.iter_mut().zip(src.chunks_exact(4)) {
                *d = u32::from_ne_bytes([s[0], s[1], s[2], s[3]]);
            }
        }
    }
}
