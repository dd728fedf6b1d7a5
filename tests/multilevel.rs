//! Multi-level homes (issue 15): the bundled 2BedroomHouseWithBasement and 3BedroomHouseWithMezzanine are imported
//! with all their levels at their elevations; each staircase cuts the floors and ceilings its flight passes
//! through and carries a walkable flight surface, so both floors form one navigable island on the Detour navmesh
//! the harness measures on, `scenes validate` reports reachability per level, the generator makes episodes that
//! cross floors, and the shortest-path follower climbs the stairs.

use std::io::Read;
use std::path::{Path, PathBuf};

mod common;
use common::mcnav;

use sim::authoring::sh3d;

const HOUSES: [(&str, &str, &str); 2] = [("2BedroomHouseWithBasement", "Basement", "1st floor"), ("3BedroomHouseWithMezzanine", "1st floor", "2nd floor")];

fn bundled(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("scenes/{name}/{name}.glb"))
}

fn geodesic(scene: &Path, from: [f32; 3], to: [f32; 3]) -> (f32, Vec<[f32; 3]>) {
    let p = |v: [f32; 3]| format!("{},{},{}", v[0], v[1], v[2]);
    let o = mcnav(&["geodesic", "--scene", scene.to_str().unwrap(), "--from", &p(from), "--to", &p(to), "--path"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    let mut lines = out.lines();
    let d: f32 = lines.next().unwrap().trim().parse().unwrap_or(f32::INFINITY);
    let path = lines.filter_map(|l| {
        let v: Vec<f32> = l.trim().split(',').filter_map(|x| x.parse().ok()).collect();
        (v.len() == 3).then(|| [v[0], v[1], v[2]])
    });
    (d, path.collect())
}

#[test]
fn both_floors_of_each_house_are_one_island_joined_by_its_stairs() {
    for (name, lower, upper) in HOUSES {
        let path = bundled(name);
        let rec = sh3d::read_record(&path).unwrap().unwrap();
        let levels: Vec<&str> = rec.levels.iter().map(|l| l.name.as_str()).collect();
        assert_eq!(levels, [lower, upper], "{name}: the roof level is left out, the two storeys kept");
        assert!((rec.levels[1].elevation_m - rec.levels[0].elevation_m - 2.62).abs() < 1e-3, "{name}: {:?}", rec.levels);
        assert!(rec.levels[0].stairs_up_to_here.is_empty() && !rec.levels[1].stairs_up_to_here.is_empty(), "{name}: {:?}", rec.levels);
        assert!(rec.warnings.iter().any(|w| w.contains("level 'Roof' left out")), "{name}: {:?}", rec.warnings);
        for r in &rec.rooms {
            let l = rec.levels.iter().find(|l| Some(&l.name) == r.level.as_ref()).unwrap_or_else(|| panic!("{name}: room '{}' names no level", r.name));
            assert!((r.floor_y - l.elevation_m).abs() < 1e-4, "{name}: room '{}' at {} m on level '{}'", r.name, r.floor_y, l.name);
        }

        // A room on each floor, joined on the Detour navmesh by a path that climbs through the stairwell.
        let s = sim::scene::load(&path).unwrap();
        let nm = sim::nav::NavMesh::for_scene(&s, &sim::nav::NavMeshSettings::default(), None).unwrap();
        let reach = sh3d::reach::room_reachability(&rec.rooms, &nm);
        let probe = |level: &str| {
            let r = reach
                .iter()
                .filter(|r| r.level.as_deref() == Some(level) && r.on_main_island)
                .max_by_key(|r| r.region)
                .unwrap_or_else(|| panic!("{name}: no reachable room on '{level}'"));
            r.probe.unwrap()
        };
        let (a, b) = (probe(lower), probe(upper));
        let (d, way) = geodesic(&path, a, b);
        assert!(d.is_finite(), "{name}: no path from '{lower}' {a:?} to '{upper}' {b:?}");
        let horizontal = ((a[0] - b[0]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
        assert!(d > horizontal && d < 60.0, "{name}: {d} m for {horizontal} m across");
        let (y0, y1) = (a[1].min(b[1]), a[1].max(b[1]));
        assert!(way.iter().any(|w| w[1] > y0 + 0.5 && w[1] < y1 - 0.5), "{name}: the path {way:?} has no point on the stairs");
        let stairs = s.semantics.instances.iter().find(|i| i.category == "stairs").unwrap_or_else(|| panic!("{name}: no staircase instance"));
        assert!(
            way.iter().any(|w| w[0] >= stairs.aabb.min.x - 0.6
                && w[0] <= stairs.aabb.max.x + 0.6
                && w[2] >= stairs.aabb.min.z - 0.6
                && w[2] <= stairs.aabb.max.z + 0.6),
            "{name}: the path {way:?} does not pass the staircase {:?}",
            stairs.aabb
        );
    }

    // `scenes validate` gives reachability per level.
    let tmp = tempfile::tempdir().unwrap();
    for (name, _, _) in HOUSES {
        common::copy_bundled_home(name, tmp.path());
    }
    let v = mcnav(&["scenes", "validate", tmp.path().to_str().unwrap()]);
    let out = String::from_utf8_lossy(&v.stdout);
    assert!(v.status.success(), "{out}{}", String::from_utf8_lossy(&v.stderr));
    for line in [
        "level 'Basement' rooms: 4/4 on the main island",
        "level '1st floor' rooms: 8/8 on the main island",
        "level '1st floor' rooms: 6/6 on the main island",
        "level '2nd floor' rooms: 8/11 on the main island; not reachable: 'Terrace', 'Roof', 'Balcony'",
    ] {
        assert!(out.contains(line), "missing '{line}' in:\n{out}");
    }
}

/// Start and view-point heights of each generated episode: (episode id, start y, lowest |start y − view point y|).
fn floor_gaps(eps: &Path, scene: &str) -> Vec<(String, f32)> {
    let mut text = String::new();
    flate2::read::GzDecoder::new(std::fs::File::open(eps.join(format!("content/{scene}.json.gz"))).unwrap()).read_to_string(&mut text).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let goals = v["goals_by_category"].as_object().unwrap();
    v["episodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| {
            let y = e["start_position"][1].as_f64().unwrap() as f32;
            let key = goals.keys().find(|k| k.ends_with(&format!("_{}", e["object_category"].as_str().unwrap()))).unwrap();
            let gap = goals[key]
                .as_array()
                .unwrap()
                .iter()
                .flat_map(|g| g["view_points"].as_array().unwrap().iter())
                .map(|vp| (vp["agent_state"]["position"][1].as_f64().unwrap() as f32 - y).abs())
                .fold(f32::INFINITY, f32::min);
            (e["episode_id"].as_str().unwrap().to_string(), gap)
        })
        .collect()
}

#[test]
fn the_follower_climbs_the_stairs_in_cross_floor_episodes() {
    let tmp = tempfile::tempdir().unwrap();
    let scenes = tmp.path().join("scenes");
    for (name, _, _) in HOUSES {
        common::copy_bundled_home(name, &scenes);
    }
    let eps = tmp.path().join("on");
    let g = mcnav(&[
        "episodes",
        "generate",
        "--task",
        "on",
        "--scenes",
        scenes.to_str().unwrap(),
        "--per-scene",
        "8",
        "--seed",
        "5",
        "--out",
        eps.to_str().unwrap(),
    ]);
    assert!(g.status.success(), "{}", String::from_utf8_lossy(&g.stderr));
    let mut cross = Vec::new();
    for (name, _, _) in HOUSES {
        for (id, gap) in floor_gaps(&eps, name) {
            if gap > 1.0 {
                cross.push(format!("{name}:{id}"));
            }
        }
    }
    assert!(cross.len() >= 4, "only {} cross-floor episodes of 16: {cross:?}", cross.len());
    for motion in ["navmesh", "physics"] {
        let run = tmp.path().join(format!("run-{motion}"));
        let e = mcnav(&[
            "eval",
            "--profile",
            "mcnav-on",
            "--episodes",
            eps.to_str().unwrap(),
            "--scenes",
            scenes.to_str().unwrap(),
            "--agent",
            "shortest-path",
            "--set",
            "oracle.follower=true",
            "--set",
            &format!("body.motion=\"{motion}\""),
            "-j",
            "2",
            "--quiet",
            "--out",
            run.to_str().unwrap(),
        ]);
        assert!(e.status.success(), "{}", String::from_utf8_lossy(&e.stderr));
        let recs: Vec<serde_json::Value> =
            std::fs::read_to_string(run.join("episodes.jsonl")).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
        assert_eq!(recs.len(), 16);
        let won: Vec<&serde_json::Value> =
            recs.iter().filter(|r| cross.contains(&r["key"].as_str().unwrap().to_string())).filter(|r| r["outcome"] == "success").collect();
        // The Basement's flight starts with a winder along a wall, a narrow way up for a 0.18 m body: allow one miss.
        assert!(won.len() + 1 >= cross.len(), "{motion}: {} of {} cross-floor episodes reached the goal: {recs:?}", won.len(), cross.len());
    }
}
