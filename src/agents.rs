//! The MCNav agents from the `agent` crate, by name, for `mcnav eval`.

use sim::harness::Agent;
use sim::task::Profile;
use std::collections::BTreeMap;

/// Agent names served by the `agent` crate.
pub const NAMES: [&str; 0] = [];

/// Build an MCNav agent; `None` for an unknown name.
pub fn make(_name: &str, _profile: &Profile) -> Option<Result<Box<dyn Agent>, String>> {
    None
}

/// What backends an agent will use (perception, VLM), for the run's record.
pub fn backends(name: &str, _profile: &Profile) -> BTreeMap<String, String> {
    let mut m = BTreeMap::new();
    m.insert("agent".to_string(), name.to_string());
    m
}
