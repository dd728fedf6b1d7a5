//! The camera an agent is given: its specification and pinhole intrinsics.

use glam::{Mat4, Vec3};
use serde::{Deserialize, Serialize};

/// A pinhole RGB-D + instance-id camera mounted on the body.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorSpec {
    pub width: u32,
    pub height: u32,
    /// Horizontal field of view in degrees (Habitat's `hfov`).
    pub hfov_deg: f32,
    /// Position relative to the body's base (floor contact point), body frame (Y up, −Z forward).
    pub position: [f32; 3],
    /// Projection near plane, metres (habitat-sim default 0.01).
    pub near_m: f32,
    /// Projection far plane, metres (habitat-sim default 1000); nothing beyond it is hit.
    pub far_m: f32,
    /// Depth clipping as habitat-lab's depth sensor does: values are clipped to `[min_depth_m, max_depth_m]`.
    pub min_depth_m: f32,
    pub max_depth_m: f32,
}

impl Default for SensorSpec {
    fn default() -> Self {
        SensorSpec { width: 640, height: 480, hfov_deg: 79.0, position: [0.0, 0.88, 0.0], near_m: 0.01, far_m: 1000.0, min_depth_m: 0.5, max_depth_m: 5.0 }
    }
}

impl SensorSpec {
    pub fn validate(&self) -> Result<(), String> {
        if self.width == 0 || self.height == 0 || self.width > 8192 || self.height > 8192 {
            return Err(format!("sensor size {}x{} must be within 1..=8192", self.width, self.height));
        }
        if !(self.hfov_deg > 0.0 && self.hfov_deg < 180.0) {
            return Err(format!("hfov_deg {} must be in (0, 180)", self.hfov_deg));
        }
        if !(self.near_m > 0.0 && self.far_m > self.near_m) {
            return Err(format!("need 0 < near_m ({}) < far_m ({})", self.near_m, self.far_m));
        }
        if !(self.min_depth_m >= 0.0 && self.max_depth_m > self.min_depth_m) {
            return Err(format!("need 0 <= min_depth_m ({}) < max_depth_m ({})", self.min_depth_m, self.max_depth_m));
        }
        Ok(())
    }
    pub fn intrinsics(&self) -> Intrinsics {
        Intrinsics::from_hfov(self.width, self.height, self.hfov_deg.to_radians())
    }
    /// Right-handed OpenGL-style perspective with wgpu's [0, 1] depth range.
    pub fn projection(&self) -> Mat4 {
        let aspect = self.width as f32 / self.height as f32;
        let tan_half_h = (self.hfov_deg.to_radians() * 0.5).tan();
        let vfov = 2.0 * (tan_half_h / aspect).atan();
        #[allow(deprecated)]
        Mat4::perspective_rh(vfov, aspect, self.near_m, self.far_m)
    }
}

/// Pinhole intrinsics in pixels; square pixels, principal point at the image centre (habitat-sim's model).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
}

impl Intrinsics {
    /// `f = (W/2) / tan(hfov/2)`.
    pub fn from_hfov(width: u32, height: u32, hfov_rad: f32) -> Self {
        let f = (width as f32 * 0.5) / (hfov_rad * 0.5).tan();
        Intrinsics { fx: f, fy: f, cx: width as f32 * 0.5, cy: height as f32 * 0.5 }
    }
    /// Camera-frame point (X right, Y up, −Z forward) of pixel (u, v) (pixel centres at +0.5) at planar depth `d`.
    pub fn unproject(&self, u: f32, v: f32, d: f32) -> Vec3 {
        Vec3::new((u - self.cx) / self.fx * d, -(v - self.cy) / self.fy * d, -d)
    }
}
