//! Category conventions shared by the harness and the agents.

/// Building elements (walls, floors, doors, …): never a goal, a landmark, a context object or "the object an
/// agent stopped at".
pub fn is_structural(category: &str) -> bool {
    let c = category.to_ascii_lowercase();
    ["wall", "floor", "ceiling", "door", "window", "stair", "railing", "beam", "column"].iter().any(|s| c.contains(s))
}

#[cfg(test)]
mod tests {
    #[test]
    fn building_elements_are_structural() {
        assert!(super::is_structural("Wall") && super::is_structural("door_frame") && super::is_structural("stairs"));
        assert!(!super::is_structural("chair") && !super::is_structural("tv_monitor"));
    }
}
