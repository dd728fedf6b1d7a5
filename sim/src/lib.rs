//! `sim`: the world and the benchmark for mcnav.
//!
//! Scene loading and semantics ([`scene`]), offscreen RGB-D + instance rendering ([`render`]), body collision
//! ([`physics`], [`body`]), navmesh and geodesics ([`nav`]). It never names the agent.

pub mod body;
pub mod harness;
pub mod nav;
pub mod physics;
pub mod render;
pub mod scene;
pub mod sensor;
pub mod simulator;
pub mod task;
pub mod video;

/// Re-exports of the math and engine crates that appear in this crate's API.
pub mod external {
    pub use glam;
    pub use rapier3d;
    pub use wgpu;
}
