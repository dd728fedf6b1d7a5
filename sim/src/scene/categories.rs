//! Raw category names → project categories, from `sim/data/categories.toml` (data, not code).

use serde::Deserialize;
use std::collections::BTreeMap;
use std::sync::OnceLock;

/// The six ObjectNav goal categories of habitat-lab's HM3D ObjectNav dataset.
pub const OBJECTNAV_CATEGORIES: [&str; 6] = ["chair", "bed", "plant", "toilet", "tv_monitor", "sofa"];

#[derive(Debug, Deserialize)]
struct CategoryMap {
    exact: BTreeMap<String, String>,
    contains: BTreeMap<String, String>,
}

fn map() -> &'static CategoryMap {
    static MAP: OnceLock<CategoryMap> = OnceLock::new();
    MAP.get_or_init(|| toml::from_str(include_str!("../../data/categories.toml")).expect("bundled categories.toml is valid"))
}

/// Map a raw name to a project category. Exact (case-insensitive) first, then the longest `contains` key.
pub fn project_category(raw: &str) -> String {
    let key = raw.trim().to_lowercase();
    let m = map();
    if let Some(c) = m.exact.get(&key) {
        return c.clone();
    }
    if let Some((_, c)) = m.contains.iter().filter(|(k, _)| key.contains(k.as_str())).max_by_key(|(k, _)| k.len()) {
        return c.clone();
    }
    key.replace([' ', '-'], "_")
}

#[cfg(test)]
mod tests {
    #[test]
    fn maps_names() {
        assert_eq!(super::project_category("TV"), "tv_monitor");
        assert_eq!(super::project_category("kitchen chair"), "chair");
        assert_eq!(super::project_category("potted plant"), "plant");
        assert_eq!(super::project_category("wall clock"), "wall_clock");
    }
}
