//! `agent`: the MCNav zero-shot navigation policy (perception, semantic occupancy map and frontiers,
//! fast-marching planner, cognitive map, memory-aware strategies, VLM layer).
//!
//! It sees the world only through `sim`'s observations ([`sim::harness::Observation`]); ground truth reaches it
//! only through the harness's oracle view when a profile enables it. `policy::McnavBase` is the base navigation
//! system (`mcnav-base`), `mcnav::Mcnav` the full agent with memory and the VLM (`mcnav`).

pub mod config;
pub mod driver;
pub mod mapping;
pub mod perception;
pub mod planning;
pub mod policy;
pub mod bench;
pub mod calibrate;
pub mod vlm;
pub mod memory;
pub mod mcnav;
