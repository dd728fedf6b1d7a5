//! `api`: the contract between the mcnav harness and the agents it measures.
//!
//! An agent sees the world only through [`Observation`]s (RGB, planar depth, pose in the episode frame) and is
//! told its goal by a [`GoalSpec`]; it answers with [`Action`]s. Nothing here carries ground truth except
//! [`OracleView`], which the harness hands to an agent's oracle components only when the run's profile switches
//! that oracle on (see [`Agent::oracle_needs`]), and which holds only what one image shows.
//!
//! This crate is small on purpose: it depends on `glam`, `serde`, `serde_json` and `thiserror`, so a policy
//! built on it compiles no renderer, physics or video code.

mod action;
mod agent;
mod category;
mod debug;
mod frame;
pub mod fsutil;
mod goal;
pub mod math;
mod observation;
mod oracle;
mod sensor;

pub use action::Action;
pub use agent::{Agent, AgentError, DebugViews};
pub use category::is_structural;
pub use debug::{DebugOverlay, MapFrame, MapLabel, OverlayBox};
pub use frame::EpisodeFrame;
pub use goal::{GoalSpec, MeasuredTo, SuccessSpec, TaskKind};
pub use observation::{AgentPose, Observation, RgbImage};
pub use oracle::{OracleImage, OracleNeeds, OracleView, VisibleInstance};
pub use sensor::{Intrinsics, SensorSpec};
