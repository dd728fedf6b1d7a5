//! Offscreen rendering with wgpu (see issue 2).
//!
//! One [`RenderContext`] per process (instance, adapter, device, shared pipelines), one [`SceneRenderer`] per
//! loaded scene (GPU copies of its geometry and textures), one [`SensorTarget`] per camera (attachments and
//! readback buffer). [`SceneRenderer::render`] draws RGB, planar depth and instance ids in one pass and reads
//! them back synchronously into a [`Frame`](crate::sensor::Frame).
//!
//! Colour math is linear: base colours, textures and vertex colours are sRGB-decoded, multiplied, lit by a
//! headlight `(1 - shading) + shading * |n·v|`, and sRGB-encoded by the colour attachment.

mod context;
mod readback;
mod renderer;
mod target;
mod textures;

#[cfg(test)]
mod tests;

pub use context::RenderContext;
pub use renderer::{render_batch, BatchJob, SceneRenderer, DEFAULT_SHADING, SEMANTIC_DEPTH_TOLERANCE};
pub use target::SensorTarget;

use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// Which wgpu backends to try.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    /// Vulkan or GL, preferring a hardware GPU, then Vulkan.
    #[default]
    Auto,
    Vulkan,
    Gl,
}

impl Backend {
    pub fn as_str(self) -> &'static str {
        match self {
            Backend::Auto => "auto",
            Backend::Vulkan => "vulkan",
            Backend::Gl => "gl",
        }
    }
    pub(crate) fn wgpu_backends(self) -> wgpu::Backends {
        match self {
            Backend::Auto => wgpu::Backends::VULKAN | wgpu::Backends::GL,
            Backend::Vulkan => wgpu::Backends::VULKAN,
            Backend::Gl => wgpu::Backends::GL,
        }
    }
    fn install_hint(self) -> &'static str {
        match self {
            Backend::Auto => "install libvulkan1 mesa-vulkan-drivers (Vulkan) or libegl1 libegl-mesa0 libgl1-mesa-dri (GL)",
            Backend::Vulkan => "install libvulkan1 mesa-vulkan-drivers",
            Backend::Gl => "install libegl1 libegl-mesa0 libgl1-mesa-dri",
        }
    }
}

impl fmt::Display for Backend {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Backend {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "auto" => Ok(Backend::Auto),
            "vulkan" | "vk" => Ok(Backend::Vulkan),
            "gl" | "gles" | "opengl" => Ok(Backend::Gl),
            other => Err(format!("unknown render backend '{other}' (expected auto, vulkan or gl)")),
        }
    }
}

/// Why rendering could not start or a frame failed.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error("no wgpu adapter for backend {backend}: {hint}")]
    NoAdapter { backend: Backend, hint: &'static str },
    #[error("could not open a wgpu device on {adapter}: {message}")]
    Device { adapter: String, message: String },
    #[error("{adapter} does not support {what}")]
    Unsupported { adapter: String, what: String },
    #[error("invalid sensor: {0}")]
    InvalidSensor(String),
    #[error("invalid scene: {0}")]
    InvalidScene(String),
    #[error("wgpu error while {stage}: {message}")]
    Gpu { stage: &'static str, message: String },
    #[error("frame readback failed: {0}")]
    Readback(String),
}
