//! `agent`: the MCNav zero-shot navigation policy (perception, semantic occupancy map and frontiers,
//! fast-marching planner, cognitive map, memory-aware strategies, VLM layer).
//!
//! It depends on `api` alone for its contract with the harness (`sim` and `bench` are dev-dependencies, for its
//! end-to-end tests): it sees the world only through [`api::Observation`]s, and ground truth reaches its oracle
//! components (the oracle detector, the oracle VLM) only through the [`api::OracleView`] the runner hands over
//! when the profile grants them. [`policy::McnavBase`] is the base navigation system (`mcnav-base`),
//! [`mcnav::Mcnav`] the full agent with memory and the VLM (`mcnav`); [`registry`] builds either from a profile's
//! `[agent]` table.

pub mod bench;
pub mod calibrate;
pub mod config;
pub mod mapping;
pub mod mcnav;
pub mod memory;
pub mod perception;
pub mod planning;
pub mod policy;
pub mod reason;
pub mod registry;
#[cfg(test)]
pub(crate) mod testing;
pub mod vlm;
