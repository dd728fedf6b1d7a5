//! `agent`: the MCNav zero-shot navigation policy (perception, semantic occupancy map and frontiers,
//! fast-marching planner, cognitive map, memory-aware strategies, VLM layer).
//!
//! It sees the world only through `sim`'s observations. Nothing is implemented here yet: the base navigation
//! system, the VLM layer and the memory modules are issues 5, 6 and 7, and they plug into the harness's
//! `Agent` trait from issue 4.

pub mod config;
pub mod driver;
pub mod mapping;
pub mod perception;
pub mod planning;
pub mod policy;
pub mod bench;
pub mod vlm;
pub mod memory;
pub mod mcnav;
