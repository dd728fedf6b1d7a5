//! Commonsense priors for the oracle VLM, learned from *other* scenes: which categories share a room, and which
//! categories each kind of room holds. `mcnav vlm priors --scenes DIR --out priors.json` counts them over a scene
//! set (one entry per scene left out, plus all scenes together); the oracle answers an episode in scene S from
//! the statistics computed without S, so nothing it says comes from the layout it is asked about.

use super::prompts::norm_name;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// Room-level statistics of one set of scenes.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Priors {
    /// The scenes counted.
    pub scenes: Vec<String>,
    /// Rooms counted.
    pub rooms: u32,
    /// Category → rooms holding at least one instance of it.
    pub category_rooms: BTreeMap<String, u32>,
    /// Category a → category b → rooms holding both.
    pub pair_rooms: BTreeMap<String, BTreeMap<String, u32>>,
    /// Room name (normalised, e.g. `bedroom`) → rooms of that name.
    pub room_types: BTreeMap<String, u32>,
    /// Room name → category → rooms of that name holding the category.
    pub room_type_categories: BTreeMap<String, BTreeMap<String, u32>>,
}

/// A room's type from its name: normalised, numbering dropped (`Bedroom #2` → `bedroom`).
pub fn room_type(name: &str) -> String {
    let n = norm_name(name);
    n.split_whitespace().filter(|w| !w.trim_start_matches('#').chars().all(|c| c.is_ascii_digit())).collect::<Vec<_>>().join(" ")
}

/// One room of a scene, as the priors count it: its name and the categories of the instances in it.
pub struct RoomContents {
    pub scene: String,
    pub room: String,
    pub categories: Vec<String>,
}

impl Priors {
    /// Count `rooms` (only those whose scene is not `exclude`).
    pub fn count<'a>(rooms: impl IntoIterator<Item = &'a RoomContents>, exclude: Option<&str>) -> Priors {
        let mut p = Priors::default();
        let mut scenes = BTreeSet::new();
        for r in rooms {
            if exclude.is_some_and(|x| family(&r.scene) == family(x)) {
                continue;
            }
            scenes.insert(r.scene.clone());
            p.rooms += 1;
            let cats: BTreeSet<String> = r.categories.iter().map(|c| norm_name(c)).filter(|c| !c.is_empty()).collect();
            let room = room_type(&r.room);
            if !room.is_empty() {
                *p.room_types.entry(room.clone()).or_default() += 1;
            }
            for a in &cats {
                *p.category_rooms.entry(a.clone()).or_default() += 1;
                if !room.is_empty() {
                    *p.room_type_categories.entry(room.clone()).or_default().entry(a.clone()).or_default() += 1;
                }
                for b in &cats {
                    if a != b {
                        *p.pair_rooms.entry(a.clone()).or_default().entry(b.clone()).or_default() += 1;
                    }
                }
            }
        }
        p.scenes = scenes.into_iter().collect();
        p
    }

    /// P(`target` is in a room | `given` is in it), Laplace-smoothed; `None` when `given` was never counted.
    pub fn p_with(&self, target: &str, given: &str) -> Option<f64> {
        let (t, g) = (norm_name(target), norm_name(given));
        let n = *self.category_rooms.get(&g)? as f64;
        let both = if t == g { n } else { self.pair_rooms.get(&g).and_then(|m| m.get(&t)).copied().unwrap_or(0) as f64 };
        Some((both + 0.5) / (n + 1.0))
    }

    /// P(`target` is in a room of this name), Laplace-smoothed; `None` for a room name never counted.
    pub fn p_in_room(&self, target: &str, room: &str) -> Option<f64> {
        let r = room_type(room);
        let n = *self.room_types.get(&r)? as f64;
        let k = self.room_type_categories.get(&r).and_then(|m| m.get(&norm_name(target))).copied().unwrap_or(0) as f64;
        Some((k + 0.5) / (n + 1.0))
    }

    /// P(`target` is in a room), the base rate.
    pub fn p_any(&self, target: &str) -> f64 {
        let k = self.category_rooms.get(&norm_name(target)).copied().unwrap_or(0) as f64;
        (k + 0.5) / (self.rooms as f64 + 1.0)
    }

    /// The categories most often in a room with `category`, by P(x | category) (ties by name); `allowed` limits
    /// them to a vocabulary.
    pub fn cooccurring(&self, category: &str, allowed: Option<&[String]>) -> Vec<String> {
        let c = norm_name(category);
        let Some(m) = self.pair_rooms.get(&c) else { return Vec::new() };
        let mut v: Vec<(&String, u32)> =
            m.iter().map(|(k, n)| (k, *n)).filter(|(k, _)| allowed.is_none_or(|a| a.iter().any(|x| norm_name(x) == **k))).collect();
        v.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(b.0)));
        v.into_iter().map(|(k, _)| k.clone()).collect()
    }

    /// Every category counted.
    pub fn categories(&self) -> Vec<String> {
        self.category_rooms.keys().cloned().collect()
    }
}

/// The home a scene is a furnished variant of (`Studio_v3` → `Studio`; `mcnav scenes variants`), else the scene:
/// variants share their home's walls, rooms and furniture places, so leaving one scene out leaves its family out.
pub fn family(scene: &str) -> &str {
    match scene.rsplit_once("_v") {
        Some((home, k)) if !home.is_empty() && !k.is_empty() && k.bytes().all(|b| b.is_ascii_digit()) => home,
        _ => scene,
    }
}

/// A priors file: the statistics of all scenes, and of all scenes but one for each scene.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PriorSet {
    pub all: Priors,
    /// Scene name → the priors counted without it.
    pub leave_one_out: BTreeMap<String, Priors>,
}

impl PriorSet {
    /// Count every room, and every room but one scene's for each scene.
    pub fn from_rooms(rooms: &[RoomContents]) -> PriorSet {
        let scenes: BTreeSet<&str> = rooms.iter().map(|r| r.scene.as_str()).collect();
        PriorSet { all: Priors::count(rooms, None), leave_one_out: scenes.into_iter().map(|s| (s.to_string(), Priors::count(rooms, Some(s)))).collect() }
    }

    /// The priors to use in `scene`: those counted without it (and its family, see [`family`]) when the file has
    /// them; for a furnished variant the file never counted, those counted without the home it varies (its
    /// siblings share its layout); else all (a scene the file never counted learns nothing about itself).
    pub fn for_scene(&self, scene: &str) -> &Priors {
        self.leave_one_out.get(scene).or_else(|| self.leave_one_out.get(family(scene))).unwrap_or(&self.all)
    }

    pub fn load(path: &Path) -> Result<PriorSet, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        serde_json::from_str(&text).map_err(|e| format!("{}: not a priors file ({e}); make one with `mcnav vlm priors`", path.display()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_variant_is_left_out_with_its_family() {
        assert_eq!(family("Studio_v3"), "Studio");
        assert_eq!(family("Studio"), "Studio");
        assert_eq!(family("a_vb"), "a_vb");
        let rooms = vec![room("Studio", "Kitchen", &["stove"]), room("Studio_v1", "Kitchen", &["stove"]), room("Flat", "Bedroom", &["bed"])];
        let set = PriorSet::from_rooms(&rooms);
        // Without Studio, its variant (same layout) is left out too, and the other way round.
        assert_eq!(set.for_scene("Studio").scenes, vec!["Flat".to_string()]);
        assert_eq!(set.for_scene("Studio_v1").scenes, vec!["Flat".to_string()]);
        // A variant the file never counted gets the priors without its home.
        let bundled = PriorSet::from_rooms(&[room("Studio", "Kitchen", &["stove"]), room("Flat", "Bedroom", &["bed"])]);
        assert_eq!(bundled.for_scene("Studio_v9").scenes, vec!["Flat".to_string()]);
        assert_eq!(bundled.for_scene("Elsewhere").scenes, vec!["Flat".to_string(), "Studio".to_string()]);
    }

    fn room(scene: &str, room: &str, cats: &[&str]) -> RoomContents {
        RoomContents { scene: scene.into(), room: room.into(), categories: cats.iter().map(|c| c.to_string()).collect() }
    }

    #[test]
    fn leave_one_out_forgets_the_scene_it_is_used_in() {
        let rooms = vec![
            room("a", "bedroom", &["bed", "lamp"]),
            room("b", "bedroom", &["bed", "lamp"]),
            room("b", "living room", &["sofa", "tv_monitor"]),
            room("c", "kitchen", &["toilet"]), // only c pairs a toilet with a kitchen
        ];
        let set = PriorSet::from_rooms(&rooms);
        assert_eq!(set.all.rooms, 4);
        assert!(set.all.p_in_room("toilet", "kitchen").unwrap() > 0.5);
        let without_c = set.for_scene("c");
        assert_eq!(without_c.scenes, vec!["a".to_string(), "b".to_string()]);
        assert_eq!(without_c.p_in_room("toilet", "kitchen"), None, "kitchens were only in c");
        assert!(without_c.p_with("lamp", "bed").unwrap() > without_c.p_with("sofa", "bed").unwrap());
        assert_eq!(without_c.cooccurring("bed", None), vec!["lamp".to_string()]);
        assert_eq!(set.for_scene("unknown").rooms, 4);
        assert_eq!(room_type("Bedroom #2"), "bedroom");
        assert_eq!(room_type("living room"), "living room");
    }
}
