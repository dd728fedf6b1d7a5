//! Camera sensors: their specification, intrinsics, poses and the frames they produce.

use glam::{Mat4, Quat, Vec3};
use serde::{Deserialize, Serialize};

pub use api::{Intrinsics, SensorSpec};

/// A rigid pose in world coordinates.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub position: Vec3,
    /// Rotation; serialised as `[x, y, z, w]` like Habitat.
    pub rotation: Quat,
}

impl Pose {
    pub fn new(position: Vec3, rotation: Quat) -> Self {
        Pose { position, rotation }
    }
    /// A camera at `position` with heading `yaw` (radians, counter-clockwise from −Z seen from above) and
    /// `pitch` (radians, positive looks up).
    pub fn from_yaw_pitch(position: Vec3, yaw: f32, pitch: f32) -> Self {
        Pose { position, rotation: Quat::from_rotation_y(yaw) * Quat::from_rotation_x(pitch) }
    }
    /// World-from-camera matrix.
    pub fn matrix(&self) -> Mat4 {
        Mat4::from_rotation_translation(self.rotation, self.position)
    }
    /// Camera-from-world (view) matrix.
    pub fn view(&self) -> Mat4 {
        self.matrix().inverse()
    }
    pub fn forward(&self) -> Vec3 {
        self.rotation * Vec3::NEG_Z
    }
}

/// One rendered observation: RGB, planar depth and instance ids, row-major from the top-left pixel.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Frame {
    pub width: u32,
    pub height: u32,
    /// 8-bit sRGB, 3 bytes a pixel.
    pub rgb: Vec<u8>,
    /// Planar depth in metres (camera-space −z); 0 where nothing was hit (not clipped yet).
    pub depth: Vec<f32>,
    /// Instance id per pixel; 0 = none.
    pub instance: Vec<u32>,
}

impl Frame {
    pub fn index(&self, x: u32, y: u32) -> usize {
        (y * self.width + x) as usize
    }
    /// habitat-lab's depth post-processing: clip to `[min, max]` (so "no hit" 0 becomes `min`).
    pub fn clipped_depth(&self, min_m: f32, max_m: f32) -> Vec<f32> {
        self.depth.iter().map(|d| d.clamp(min_m, max_m)).collect()
    }
}
