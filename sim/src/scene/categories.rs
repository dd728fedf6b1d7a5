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
    /// Sweet Home 3D catalog ids (`eTeks#chair`), matched exactly (case-sensitive, as the catalog writes them).
    #[serde(default)]
    sweethome3d: BTreeMap<String, String>,
}

fn map() -> &'static CategoryMap {
    static MAP: OnceLock<CategoryMap> = OnceLock::new();
    MAP.get_or_init(|| toml::from_str(include_str!("../../data/categories.toml")).expect("bundled categories.toml is valid"))
}

/// Map a raw name to a project category. Exact (case-insensitive) first, then the longest `contains` key.
pub fn project_category(raw: &str) -> String {
    project_category_with_catalog(raw, None)
}

/// Map a Sweet Home 3D piece: its name in `[exact]`, then its catalog id in `[sweethome3d]`, then its name in
/// `[contains]`, else the raw name.
pub fn project_category_with_catalog(name: &str, catalog_id: Option<&str>) -> String {
    let key = name.trim().to_lowercase();
    let m = map();
    if let Some(c) = m.exact.get(&key) {
        return c.clone();
    }
    if let Some(c) = catalog_id.and_then(|id| m.sweethome3d.get(id.trim())) {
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

    #[test]
    fn maps_sweet_home_3d_pieces() {
        use super::project_category_with_catalog as c;
        assert_eq!(c("Chaise", Some("eTeks#chair")), "chair", "catalog id when the name is unknown");
        assert_eq!(c("Table", Some("eTeks#bedsideTable")), "table", "a known name wins over the catalog id");
        assert_eq!(c("Carpet", Some("eTeks#texturableBox")), "rug");
        assert_eq!(c("TV table", Some("eTeks#roundTable")), "table");
        assert_eq!(c("Washbasin with cabinet", Some("eTeks#washbasinWithCabinet")), "sink");
        assert_eq!(c("Toilet unit", Some("eTeks#toiletUnit")), "toilet");
        assert_eq!(c("Flat TV", Some("eTeks#flatTV")), "tv_monitor");
        assert_eq!(c("Corner bunk bed", None), "bed");
        assert_eq!(c("Bedside table", Some("eTeks#bedsideTable")), "nightstand");
    }
}
