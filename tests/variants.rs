//! Furnished variants (issue 15): `mcnav scenes variants` refurnishes an example home's goal furniture from Debian's
//! `sweethome3d-furniture` catalogs. The bundled variants are reproduced from the installed packages, every
//! replaced piece names its catalog model, creator and licence, and the variants give each goal category several
//! distinct models.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

mod common;
use common::mcnav;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn bundled_variants() -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(Path::new(ROOT).join("scenes"))
        .unwrap()
        .flatten()
        .filter_map(|e| e.file_name().to_str().map(String::from))
        .filter(|n| n.contains("_v") && Path::new(ROOT).join(format!("scenes/{n}/{n}.variant.json")).is_file())
        .collect();
    v.sort();
    v
}

#[test]
fn a_bundled_variant_is_reproduced_from_the_installed_catalogs() {
    let tmp = tempfile::tempdir().unwrap();
    let o = mcnav(&["scenes", "variants", "Studio", "--first", "2", "--seed", "1", "--out", tmp.path().to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let made = sim::scene::load(&tmp.path().join("Studio_v2/Studio_v2.glb")).unwrap();
    let committed = sim::scene::load(&Path::new(ROOT).join("scenes/Studio_v2/Studio_v2.glb")).unwrap();
    assert_eq!(made.geometry_hash(), committed.geometry_hash(), "re-run `mcnav scenes variants Studio --count 5 --seed 1 --out scenes --force`");
    assert_eq!(made.semantics, committed.semantics);
    let a = std::fs::read_to_string(tmp.path().join("Studio_v2/Studio_v2.variant.json")).unwrap();
    let b = std::fs::read_to_string(Path::new(ROOT).join("scenes/Studio_v2/Studio_v2.variant.json")).unwrap();
    assert_eq!(a, b);
    // An existing variant is not replaced without --force.
    let again = mcnav(&["scenes", "variants", "Studio", "--first", "2", "--seed", "1", "--out", tmp.path().to_str().unwrap()]);
    assert!(!again.status.success() && String::from_utf8_lossy(&again.stderr).contains("--force"));
    let bad = mcnav(&["scenes", "variants", "Studio", "--catalog", "/nonexistent.sh3f", "--out", tmp.path().to_str().unwrap()]);
    assert!(!bad.status.success() && String::from_utf8_lossy(&bad.stderr).contains("catalog /nonexistent.sh3f not found"));
}

#[test]
fn variants_name_their_models_licences_and_vary_the_goal_furniture() {
    let names = bundled_variants();
    assert!(names.len() >= 13, "{names:?}");
    let mut models: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for n in &names {
        let dir = Path::new(ROOT).join(format!("scenes/{n}"));
        let rec: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join(format!("{n}.variant.json"))).unwrap()).unwrap();
        let replaced = rec["replaced"].as_array().unwrap();
        assert!(!replaced.is_empty(), "{n}");
        let s = sim::scene::load(&dir.join(format!("{n}.glb"))).unwrap();
        for r in replaced {
            let lic = r["license"].as_str().unwrap();
            assert!(lic.contains("Creative Commons") || lic.contains("Public domain"), "{n}: {r}");
            assert!(!r["creator"].as_str().unwrap().is_empty(), "{n}: {r}");
            let id = r["id"].as_str().unwrap();
            let cat = r["category"].as_str().unwrap();
            models.entry(cat.to_string()).or_default().insert(id.to_string());
            // The scene's instances of that category carry the catalog model.
            assert!(
                s.semantics.instances.iter().any(|i| i.category == cat && i.attributes.get("catalog_id").map(String::as_str) == Some(id)),
                "{n}: no {cat} instance with catalog id {id}"
            );
        }
        // The home's walls are the example's: its rooms are all reachable.
        let rec: sim::authoring::sh3d::ImportRecord = sim::authoring::sh3d::read_record(&dir.join(format!("{n}.glb"))).unwrap().unwrap();
        assert!(rec.source.starts_with("variant "), "{n}: {}", rec.source);
        let nm = sim::nav::NavMesh::for_scene(&s, &sim::nav::NavMeshSettings::default(), None).unwrap();
        let off: Vec<String> =
            sim::authoring::sh3d::reach::room_reachability(&rec.rooms, &nm).into_iter().filter(|r| !r.on_main_island).map(|r| r.name).collect();
        assert!(off.is_empty(), "{n}: rooms off the main island: {off:?}");
    }
    for cat in ["chair", "sofa", "bed", "plant", "tv_monitor"] {
        let n = models.get(cat).map(|m| m.len()).unwrap_or(0);
        assert!(n >= 2, "{cat}: only {n} distinct catalog models across the variants: {models:?}");
    }
}
