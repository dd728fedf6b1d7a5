//! Texture uploads: sRGB colour textures with CPU-built mip chains, R32Uint id textures.

use super::RenderContext;
use crate::scene::{IdTexture, Texture};
use std::sync::OnceLock;
use wgpu::util::DeviceExt;

pub(crate) fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

pub(crate) fn linear_to_srgb(c: f32) -> f32 {
    if c <= 0.003_130_8 {
        c * 12.92
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

fn decode_lut() -> &'static [f32; 256] {
    static LUT: OnceLock<[f32; 256]> = OnceLock::new();
    LUT.get_or_init(|| std::array::from_fn(|i| srgb_to_linear(i as f32 / 255.0)))
}

const ENCODE_STEPS: usize = 4096;

fn encode_lut() -> &'static [u8; ENCODE_STEPS + 1] {
    static LUT: OnceLock<[u8; ENCODE_STEPS + 1]> = OnceLock::new();
    LUT.get_or_init(|| std::array::from_fn(|i| (linear_to_srgb(i as f32 / ENCODE_STEPS as f32) * 255.0).round().clamp(0.0, 255.0) as u8))
}

/// Halve an sRGB RGBA8 image with a 2x2 box filter in linear space (alpha linear as is).
fn downsample(src: &[u8], w: u32, h: u32) -> (Vec<u8>, u32, u32) {
    let (nw, nh) = ((w / 2).max(1), (h / 2).max(1));
    let dec = decode_lut();
    let enc = encode_lut();
    let mut out = vec![0u8; (nw * nh * 4) as usize];
    for y in 0..nh {
        let (y0, y1) = ((2 * y).min(h - 1), (2 * y + 1).min(h - 1));
        for x in 0..nw {
            let (x0, x1) = ((2 * x).min(w - 1), (2 * x + 1).min(w - 1));
            let idx = [(y0, x0), (y0, x1), (y1, x0), (y1, x1)].map(|(yy, xx)| ((yy * w + xx) * 4) as usize);
            let o = ((y * nw + x) * 4) as usize;
            for c in 0..3 {
                let s: f32 = idx.iter().map(|&i| dec[src[i + c] as usize]).sum::<f32>() * 0.25;
                out[o + c] = enc[(s * ENCODE_STEPS as f32 + 0.5) as usize];
            }
            let a: u32 = idx.iter().map(|&i| src[i + 3] as u32).sum();
            out[o + 3] = ((a + 2) / 4) as u8;
        }
    }
    (out, nw, nh)
}

/// Upload an sRGB RGBA8 texture with a full mip chain, dropping leading levels larger than the device limit.
pub(crate) fn upload_color_texture(ctx: &RenderContext, tex: &Texture, label: &str) -> Option<wgpu::Texture> {
    let (mut w, mut h) = (tex.width, tex.height);
    if w == 0 || h == 0 || tex.rgba.len() != (w as usize) * (h as usize) * 4 {
        return None;
    }
    let max = ctx.max_texture_dim;
    let mut level = tex.rgba.clone();
    while w > max || h > max {
        (level, w, h) = downsample(&level, w, h);
    }
    let (base_w, base_h) = (w, h);
    let mut data = level.clone();
    let mut levels = 1;
    while w > 1 || h > 1 {
        (level, w, h) = downsample(&level, w, h);
        data.extend_from_slice(&level);
        levels += 1;
    }
    Some(ctx.device.create_texture_with_data(
        &ctx.queue,
        &wgpu::TextureDescriptor {
            label: Some(label),
            size: wgpu::Extent3d { width: base_w, height: base_h, depth_or_array_layers: 1 },
            mip_level_count: levels,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba8UnormSrgb,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        },
        wgpu::util::TextureDataOrder::LayerMajor,
        &data,
    ))
}

/// A 1x1 sRGB texture of one colour.
pub(crate) fn solid_color_texture(ctx: &RenderContext, rgba: [u8; 4]) -> wgpu::Texture {
    upload_color_texture(ctx, &Texture { width: 1, height: 1, rgba: rgba.to_vec() }, "solid").expect("1x1 texture")
}

/// Upload an id texture as R32Uint (nearest-subsampled when larger than the device limit).
pub(crate) fn upload_id_texture(ctx: &RenderContext, tex: &IdTexture, label: &str) -> Option<wgpu::Texture> {
    let (w, h) = (tex.width, tex.height);
    if w == 0 || h == 0 || tex.ids.len() != (w as usize) * (h as usize) {
        return None;
    }
    let max = ctx.max_texture_dim;
    let (nw, nh) = (w.min(max), h.min(max));
    let ids: Vec<u32> = if (nw, nh) == (w, h) {
        tex.ids.clone()
    } else {
        let mut v = Vec::with_capacity((nw * nh) as usize);
        for y in 0..nh {
            let sy = (y as u64 * h as u64 / nh as u64) as u32;
            for x in 0..nw {
                let sx = (x as u64 * w as u64 / nw as u64) as u32;
                v.push(tex.ids[(sy * w + sx) as usize]);
            }
        }
        v
    };
    Some(ctx.device.create_texture_with_data(
        &ctx.queue,
        &wgpu::TextureDescriptor {
            label: Some(label),
            size: wgpu::Extent3d { width: nw, height: nh, depth_or_array_layers: 1 },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::R32Uint,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        },
        wgpu::util::TextureDataOrder::LayerMajor,
        bytemuck::cast_slice(&ids),
    ))
}
