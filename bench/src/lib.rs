//! `bench`: the benchmark layer between the world (`sim`) and the agents it measures (`api::Agent`).
//!
//! - [`task`]: Habitat episodes and datasets (ObjectNav-v1, InstanceImageNav-v1, text goals), profiles, the
//!   episode generator and the measures (habitat-lab's, in order).
//! - [`runner`]: **the one episode runner**: reset, observe → act → step, measures, ground-truth oracle views
//!   for the components a profile grants them to, frame sinks (videos), and the episode record.
//! - [`diagnosis`]: why a failed episode failed, from ground truth, the same way for every agent.
//! - [`eval`]: parallel, resumable evaluation runs and their records; [`run_config`] (`config.toml`),
//!   [`summary`] (`summary.json`/`.md`, with 95 % [`intervals`]), [`merge`] (shards into one run, checked
//!   complete).
//! - [`compare`]: two runs on the same episodes, paired (McNemar's exact test, paired bootstrap).
//! - [`calibration`]: labelled view pairs for calibrating an IIN matcher, rendered from ground truth.
//! - [`agents`]: the harness's own agents (`shortest-path`, `random`, `forward`); [`follower`]: the
//!   shortest-path follower's action choice.
//! - [`validate`]: scene checks (`mcnav scenes validate`).
//!
//! It never names the MCNav agent: agents come in through `api::Agent`, built by a factory the caller passes.

pub mod agents;
pub mod calibration;
pub mod compare;
pub mod diagnosis;
pub mod eval;
pub mod follower;
pub mod intervals;
pub mod merge;
pub mod run_config;
pub mod run_lock;
pub mod runner;
pub mod summary;
pub mod task;
pub mod validate;
