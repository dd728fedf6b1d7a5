//! What an agent sees at one step.

use crate::sensor::SensorSpec;
use glam::Vec3;
use serde::{Deserialize, Serialize};

/// An RGB image (3 bytes a pixel, rows from the top).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RgbImage {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
}

/// The agent's pose in the episode frame: the start pose is the origin facing −Z (habitat's GPS + compass,
/// as a 3-D position: x right, y up, −z forward of the start).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AgentPose {
    pub position: Vec3,
    /// Heading relative to the start, counter-clockwise seen from above.
    pub yaw_rad: f32,
    /// Camera tilt (positive looks up).
    pub pitch_rad: f32,
}

/// Everything the agent sees at one step. It carries no ground truth: an oracle component gets its
/// [`OracleView`](crate::OracleView) from the harness separately, and only when the profile switches it on.
#[derive(Clone, Copy)]
pub struct Observation<'a> {
    /// Steps taken so far in this episode (0 at reset).
    pub step: u32,
    pub sensor: &'a SensorSpec,
    pub width: u32,
    pub height: u32,
    /// 8-bit RGB, 3 bytes a pixel.
    pub rgb: &'a [u8],
    /// Planar depth in metres, clipped to the sensor's `[min_depth_m, max_depth_m]` as habitat-lab does
    /// (a pixel that hit nothing reads `min_depth_m`).
    pub depth: &'a [f32],
    pub pose: AgentPose,
    /// Whether the previous action collided.
    pub collided: bool,
}

impl Observation<'_> {
    /// The RGB buffer as an owned image.
    pub fn rgb_image(&self) -> RgbImage {
        RgbImage { width: self.width, height: self.height, rgb: self.rgb.to_vec() }
    }
}
