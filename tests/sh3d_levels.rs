//! One level of a multi-level Sweet Home 3D home (issue 21): the 2nd floor of Debian's 3BedroomHouseWithAttic,
//! imported from the installed package at its elevation (2.62 m). Its WC door, opened, swings across the narrow
//! landing and cut Bedroom #2 off; the importer must leave that leaf out and say so, `scenes validate` must fail a
//! home whose goal rooms are cut off, and the shortest-path follower must finish every episode on this floor.

use std::path::Path;

mod common;
use common::mcnav;

const HOME: &str = "example:3BedroomHouseWithAttic";
const LEVEL: &str = "2nd floor";

fn import(out: &Path, extra: &[&str]) -> String {
    let mut args = vec!["scenes", "import-sh3d", HOME, "--level", LEVEL, "--out", out.to_str().unwrap()];
    args.extend_from_slice(extra);
    let o = mcnav(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned() + &String::from_utf8_lossy(&o.stderr)
}

#[test]
fn an_upper_floor_imports_with_every_room_reachable_and_the_follower_finishes_every_episode() {
    let tmp = tempfile::tempdir().unwrap();
    let scenes = tmp.path().join("scenes");
    let log = import(&scenes.join("Attic2"), &[]);
    assert!(log.contains("door 'Rounded door'") && log.contains("cut off 'Bedroom #2'") && log.contains("imported without its leaf"), "{log}");

    let rec: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(scenes.join("Attic2/Attic2.sh3d.json")).unwrap()).unwrap();
    // The level's rooms and stored cameras only, at its elevation: camera z is absolute (3.96 m, not 2.62 + 3.96).
    assert!(rec["rooms"].as_array().unwrap().iter().all(|r| (r["floor_y"].as_f64().unwrap() - 2.62).abs() < 1e-4), "{}", rec["rooms"]);
    let cams = rec["cameras"].as_array().unwrap();
    assert!(!cams.is_empty());
    for c in cams {
        let y = c["position"][1].as_f64().unwrap();
        assert!((2.62..5.12).contains(&y), "camera {} at {y} m", c["name"]);
    }

    let v = mcnav(&["scenes", "validate", scenes.to_str().unwrap()]);
    let out = String::from_utf8_lossy(&v.stdout);
    assert!(v.status.success(), "{out}{}", String::from_utf8_lossy(&v.stderr));
    assert!(out.contains("rooms: 6/6 on the main island"), "{out}");

    // ON and IIN episodes on this floor; the follower reaches every goal (3 of 48 per task stopped 1.1–2.4 m short
    // when the issue was filed).
    for (task, profile) in [("on", "mcnav-on"), ("iin", "mcnav-iin")] {
        let eps = tmp.path().join(format!("{task}/val"));
        let g = mcnav(&[
            "episodes",
            "generate",
            "--task",
            task,
            "--scenes",
            scenes.to_str().unwrap(),
            "--per-scene",
            "24",
            "--seed",
            "3",
            "--out",
            eps.to_str().unwrap(),
        ]);
        assert!(g.status.success(), "{}", String::from_utf8_lossy(&g.stderr));
        let run = tmp.path().join(format!("run-{task}"));
        let e = mcnav(&[
            "eval",
            "--profile",
            profile,
            "--episodes",
            eps.to_str().unwrap(),
            "--scenes",
            scenes.to_str().unwrap(),
            "--agent",
            "shortest-path",
            "-j",
            "2",
            "--quiet",
            "--out",
            run.to_str().unwrap(),
        ]);
        assert!(e.status.success(), "{}", String::from_utf8_lossy(&e.stderr));
        let recs = std::fs::read_to_string(run.join("episodes.jsonl")).unwrap();
        assert_eq!(recs.lines().count(), 24);
        for l in recs.lines() {
            let r: serde_json::Value = serde_json::from_str(l).unwrap();
            assert_eq!(r["outcome"], "success", "{task}: {} stopped {} m from the goal", r["key"], r["distance_to_goal"]);
        }
    }
}

#[test]
fn validate_fails_naming_the_goal_rooms_a_closed_door_cuts_off() {
    let tmp = tempfile::tempdir().unwrap();
    let scenes = tmp.path().join("scenes");
    import(&scenes.join("Attic2"), &["--closed-doors"]);
    let v = mcnav(&["scenes", "validate", scenes.to_str().unwrap()]);
    let out = String::from_utf8_lossy(&v.stdout).into_owned() + &String::from_utf8_lossy(&v.stderr);
    assert!(!v.status.success(), "{out}");
    assert!(out.contains("room 'Bedroom #2' holds goal objects (") && out.contains("off the main navigable island"), "{out}");
}

#[test]
fn a_level_that_does_not_exist_is_named_with_the_ones_that_do() {
    let tmp = tempfile::tempdir().unwrap();
    let o = mcnav(&["scenes", "import-sh3d", HOME, "--level", "Cellar", "--out", tmp.path().join("x").to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("no level named 'Cellar'") && err.contains("1st floor, 2nd floor, Attic, Roof"), "{err}");
}
