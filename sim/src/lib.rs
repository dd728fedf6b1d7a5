//! `sim`: the world for mcnav, and nothing else.
//!
//! Scene loading and semantics ([`scene`]), offscreen RGB-D + instance rendering ([`render`]), body collision
//! ([`physics`], [`body`]), navmesh and geodesics ([`nav`]), the [`simulator::Simulator`] that bundles them, and
//! [`batch::BatchSimulator`] for N environments rendered in one submission.
//! It knows nothing of tasks, measures or agents: those live in `bench` and `agent`, above it. Making scenes
//! (the Sweet Home 3D importer, synthetic scenes, GLB export) is [`authoring`], behind the `authoring` feature.

#[cfg(feature = "authoring")]
pub mod authoring;
pub mod batch;
pub mod body;
pub mod nav;
pub mod physics;
pub mod render;
pub mod scene;
pub mod sensor;
pub mod simulator;

/// Re-exports of the math and engine crates that appear in this crate's API.
pub mod external {
    pub use glam;
    pub use rapier3d;
    pub use wgpu;
}
