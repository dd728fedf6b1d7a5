//! The episode frame: where observations' poses are measured from.

use crate::math::wrap_angle;
use crate::observation::AgentPose;
use glam::{Quat, Vec3};

/// The episode frame ([`AgentPose`]) in the world: the start position (the body's placed start) is its origin
/// and the start heading its −z. Observations' poses and oracle boxes are given in it.
#[derive(Clone, Copy, Debug)]
pub struct EpisodeFrame {
    origin: Vec3,
    inv_rot: Quat,
    yaw0: f32,
}

impl EpisodeFrame {
    /// The frame of an episode starting at `origin` with heading `start_yaw` (radians, CCW from −Z).
    pub fn new(origin: Vec3, start_yaw: f32) -> EpisodeFrame {
        EpisodeFrame { origin, inv_rot: Quat::from_rotation_y(-start_yaw), yaw0: start_yaw }
    }
    /// A world point in the episode frame.
    pub fn point(&self, p: Vec3) -> Vec3 {
        self.inv_rot * (p - self.origin)
    }
    /// A world pose (position, heading, camera tilt) in the episode frame, as observations give it.
    pub fn pose(&self, position: Vec3, yaw_rad: f32, pitch_rad: f32) -> AgentPose {
        AgentPose { position: self.point(position), yaw_rad: wrap_angle(yaw_rad - self.yaw0), pitch_rad }
    }
    /// A world axis-aligned box as the axis-aligned box of its corners in the episode frame.
    pub fn aabb(&self, min: Vec3, max: Vec3) -> (Vec3, Vec3) {
        let mut lo = Vec3::splat(f32::INFINITY);
        let mut hi = Vec3::splat(f32::NEG_INFINITY);
        for k in 0..8 {
            let c = Vec3::new(if k & 1 == 0 { min.x } else { max.x }, if k & 2 == 0 { min.y } else { max.y }, if k & 4 == 0 { min.z } else { max.z });
            let p = self.point(c);
            lo = lo.min(p);
            hi = hi.max(p);
        }
        (lo, hi)
    }
}
