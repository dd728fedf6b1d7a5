//! Dataset readers on the real Habitat episode files in ../shared/data/habitat-episodes, round trips and errors.

use api::TaskKind;
use bench::task::{resolve_scene, Dataset, DistanceTo};
use std::path::{Path, PathBuf};

mod common;

fn shared(rel: &str) -> PathBuf {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/habitat-episodes").join(rel);
    assert!(p.exists(), "{} missing: the shared Habitat episode files sit beside the repository", p.display());
    p
}

#[test]
fn objectnav_v1_and_v2_val_mini_load() {
    for v in ["objectnav_hm3d_v1", "objectnav_hm3d_v2"] {
        let ds = Dataset::load(&shared(&format!("{v}/val_mini/val_mini.json.gz"))).unwrap();
        assert_eq!(ds.task, Some(TaskKind::On));
        assert_eq!(ds.episodes.len(), 30, "{v}: 15 + 15 episodes");
        let ids = ds.category_to_task_category_id.as_ref().unwrap();
        assert_eq!(ids.len(), 6);
        for e in &ds.episodes {
            assert!(!e.goals.is_empty(), "goals attached from goals_by_category");
            assert!(e.goals.iter().all(|g| g.object_category == e.object_category));
            assert!(!e.goal_targets(DistanceTo::ViewPoints).is_empty());
            assert!(e.start_rotation[0] == 0.0 && e.start_rotation[2] == 0.0, "yaw-only starts");
        }
        // habitat-lab replaces episode_id with the index within its content file.
        assert_eq!(ds.episodes[0].episode_id, "0");
    }
    // The bed of TEEsavR23oF from the reference: object 16 with 329 view points.
    let ds = Dataset::load(&shared("objectnav_hm3d_v1/val_mini")).unwrap();
    let bed = ds.episodes.iter().flat_map(|e| e.goals.iter()).find(|g| g.object_name.as_deref() == Some("bed_16"));
    if let Some(bed) = bed {
        assert_eq!(bed.view_points.len(), 329);
    }
}

#[test]
fn instance_imagenav_v3_val_mini_loads() {
    let ds = Dataset::load(&shared("instance_imagenav_hm3d_v3/val_mini")).unwrap();
    assert_eq!(ds.task, Some(TaskKind::Iin));
    assert_eq!(ds.episodes.len(), 48, "27 + 21 episodes");
    for e in &ds.episodes {
        assert_eq!(e.goals.len(), 1);
        let g = &e.goals[0];
        assert_eq!(e.goal_object_id.as_deref(), Some(g.object_id.to_string().as_str()));
        let ig = &g.image_goals[e.goal_image_id.unwrap()];
        assert_eq!(ig.image_dimensions, [512, 512]);
        assert!((60.0..=120.0).contains(&ig.hfov));
    }
    let tee: Vec<_> = ds.episodes.iter().filter(|e| e.scene_stem() == "TEEsavR23oF").collect();
    assert_eq!(tee.len(), 27);
    // IIN keeps the stored episode ids.
    assert!(tee.iter().any(|e| e.episode_id != "0"));
}

#[test]
fn write_read_round_trips_exactly() {
    for rel in ["objectnav_hm3d_v1/val_mini", "instance_imagenav_hm3d_v3/val_mini"] {
        let ds = Dataset::load(&shared(rel)).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("val_mini");
        ds.save(&out).unwrap();
        let back = Dataset::load(&out).unwrap();
        assert_eq!(back, ds, "{rel}");
        // Writing is deterministic: the same dataset gives the same bytes.
        let out2 = dir.path().join("again/val_mini");
        back.save(&out2).unwrap();
        for f in ["val_mini.json.gz", "content/TEEsavR23oF.json.gz"] {
            assert_eq!(std::fs::read(out.join(f)).unwrap(), std::fs::read(out2.join(f)).unwrap(), "{f}");
        }
    }
}

#[test]
fn hand_written_fixtures_in_habitat_layout_load() {
    let dir = tempfile::tempdir().unwrap();
    let split = dir.path().join("val");
    std::fs::create_dir_all(split.join("content")).unwrap();
    let gz = |p: PathBuf, s: &str| {
        let mut e = flate2::write::GzEncoder::new(std::fs::File::create(p).unwrap(), flate2::Compression::default());
        std::io::Write::write_all(&mut e, s.as_bytes()).unwrap();
        e.finish().unwrap();
    };
    gz(split.join("val.json.gz"), r#"{"episodes": []}"#);
    // InstanceImageNav-v1, v3 layout, from the reference's example.
    gz(
        split.join("content/TEEsavR23oF.json.gz"),
        r#"{"goals": {"TEEsavR23oF_10": {"position":[-0.15,4.30,-4.85], "object_id":10, "object_name":"tv_10",
            "object_category":"tv_monitor", "object_surface_area":2.31,
            "view_points":[{"agent_state":{"position":[-0.15,3.16,-5.55],"rotation":[0,1.0,0,0.001]},"iou":1.02}],
            "image_goals":[{"position":[-1.30,4.40,-5.82], "rotation":[-0.027,-0.915,-0.062,0.399], "hfov":65,
                            "image_dimensions":[512,512], "frame_coverage":0.252, "object_coverage":0.858}]}},
          "episodes": [{"episode_id":"331", "scene_id":"hm3d_v0.2/minival/00800-TEEsavR23oF/TEEsavR23oF.basis.glb",
            "scene_dataset_config":"./data/scene_datasets/hm3d_v0.2/hm3d_annotated_basis.scene_dataset_config.json",
            "additional_obj_config_paths":[], "start_position":[-5.97,3.16,-3.32], "start_rotation":[0,0.8907,0,0.4547],
            "info":{"geodesic_distance":5.67,"euclidean_distance":4.60},
            "goals":[], "object_category":"tv_monitor", "goal_object_id":"10", "goal_image_id":0}]}"#,
    );
    let ds = Dataset::load(&split).unwrap();
    assert_eq!(ds.episodes[0].episode_id, "331");
    assert_eq!(ds.episodes[0].goal_key().as_deref(), Some("TEEsavR23oF_10"));
    assert!((ds.episodes[0].start_yaw() - 2.0 * 0.8907f32.atan2(0.4547)).abs() < 1e-3);
    // Adding UniGoal's attribute file makes it a text-goal dataset.
    gz(
        split.join("val_text.json.gz"),
        r#"{"attribute_data": {"TEEsavR23oF_10": {"intrinsic_attributes": "a black flat tv", "extrinsic_attributes": "above a wooden cabinet"}}}"#,
    );
    let ds = Dataset::load(&split).unwrap();
    assert_eq!(ds.task, Some(TaskKind::Tn));
    assert_eq!(ds.text_goals["TEEsavR23oF_10"].description(), "a black flat tv above a wooden cabinet");
    // Errors name the file, the episode and the field.
    gz(split.join("val_text.json.gz"), r#"{"attribute_data": {}}"#);
    let e = Dataset::load(&split).unwrap_err().to_string();
    assert!(e.contains("val_text.json.gz") && e.contains("331") && e.contains("TEEsavR23oF_10"), "{e}");
    std::fs::remove_file(split.join("val_text.json.gz")).unwrap();
    gz(
        split.join("content/TEEsavR23oF.json.gz"),
        r#"{"goals": {}, "episodes": [{"episode_id":"7", "scene_id":"a/b.glb", "start_position":[0,0,0], "start_rotation":[0,0,0,1], "object_category":"tv", "goal_object_id":"3"}]}"#,
    );
    let e = Dataset::load(&split).unwrap_err().to_string();
    assert!(e.contains("TEEsavR23oF.json.gz") && e.contains("episode 7") && e.contains("b_3"), "{e}");
    gz(
        split.join("content/TEEsavR23oF.json.gz"),
        r#"{"goals_by_category": {}, "episodes": [{"episode_id":"7", "scene_id":"a/b.glb", "start_rotation":[0,0,0,1], "object_category":"tv"}]}"#,
    );
    let e = Dataset::load(&split).unwrap_err().to_string();
    assert!(e.contains("episode #0") && e.contains("start_position"), "{e}");
}

#[test]
fn scene_ids_resolve_under_the_root_only() {
    let root = Path::new("/data/scenes");
    assert_eq!(resolve_scene(root, "data/scene_datasets/hm3d/val/x/x.basis.glb").unwrap(), root.join("hm3d/val/x/x.basis.glb"));
    assert_eq!(resolve_scene(root, "Studio/Studio.glb").unwrap(), root.join("Studio/Studio.glb"));
    assert!(resolve_scene(root, "../etc/passwd").is_err());
    assert!(resolve_scene(root, "/etc/passwd").is_err());
    assert!(resolve_scene(root, "a/../../b.glb").is_err());
}

#[test]
fn episodes_share_their_goal_lists_instead_of_copying_them() {
    // The goals with their view points are most of an episode's size: one copy per scene and category keeps a
    // 100,000-episode split at about 3 KB an episode (BENCHMARKS.md) instead of about 116 KB.
    let ds = Dataset::load(&shared("objectnav_hm3d_v2/val_mini/val_mini.json.gz")).unwrap();
    let mut by_key: std::collections::BTreeMap<(String, String), Vec<&bench::task::Episode>> = Default::default();
    for e in &ds.episodes {
        by_key.entry((e.scene_stem(), e.object_category.clone())).or_default().push(e);
    }
    let multi = by_key.values().filter(|v| v.len() > 1).count();
    assert!(multi > 0, "val_mini has scene categories with several episodes");
    for v in by_key.values() {
        assert!(v.windows(2).all(|w| std::sync::Arc::ptr_eq(&w[0].goals, &w[1].goals)), "one goal list per scene and category");
    }
}

#[test]
fn loading_for_a_run_keeps_exactly_the_episodes_the_run_takes() {
    // The real Habitat files and the bundled sets; every limit and shard picks what a full load would.
    let bundled = Path::new(env!("CARGO_MANIFEST_DIR")).join("episodes");
    let splits = [
        shared("objectnav_hm3d_v1/val_mini"),
        shared("objectnav_hm3d_v2/val_mini"),
        shared("instance_imagenav_hm3d_v3/val_mini"),
        bundled.join("on/val_mini"),
        bundled.join("iin/val_mini"),
        bundled.join("tn/val_mini"),
    ];
    for split in &splits {
        let full = Dataset::load(split).unwrap();
        for limit in [None, Some(1), Some(7), Some(10_000)] {
            for shard in [None, Some([0, 1]), Some([0, 3]), Some([2, 3]), Some([4, 5])] {
                let want = bench::eval::select_episodes(&full, limit, shard);
                let got = Dataset::load_for_run(split, limit, shard).unwrap();
                assert_eq!(got.episodes, want, "{} limit {limit:?} shard {shard:?}", split.display());
                assert_eq!(got.task, full.task);
                assert_eq!(got.category_to_task_category_id, full.category_to_task_category_id);
                assert_eq!(got.text_goals, full.text_goals);
            }
        }
    }
}

#[test]
fn streamed_files_report_bad_episodes_and_bad_json_with_the_file() {
    use std::io::Write;
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, text: &str| {
        let p = dir.path().join(name);
        let mut gz = flate2::write::GzEncoder::new(std::fs::File::create(&p).unwrap(), flate2::Compression::fast());
        gz.write_all(text.as_bytes()).unwrap();
        gz.finish().unwrap();
        p
    };
    let ep = r#"{"episode_id": "0", "scene_id": "a/S.glb", "start_position": [0, 0, 0], "start_rotation": [0, 0, 0, 1], "object_category": "bed"}"#;
    let goals = r#""goals_by_category": {"S.glb_bed": [{"object_id": 1, "object_category": "bed", "position": [1, 0, 1], "view_points": []}]}"#;
    let ok = write("ok.json.gz", &format!(r#"{{"episodes": [{ep}, {ep}], {goals}}}"#));
    let ds = Dataset::load(&ok).unwrap();
    assert_eq!(ds.episodes.len(), 2, "goals after the episodes are attached too");
    assert_eq!((ds.episodes[0].episode_id.as_str(), ds.episodes[1].episode_id.as_str()), ("0", "1"));
    let cases = [
        ("bad-ep.json.gz", format!(r#"{{"episodes": [{ep}, {{"episode_id": "9"}}], {goals}}}"#), "episode #1: missing field"),
        ("trailing.json.gz", format!(r#"{{"episodes": [{ep}], {goals}}} x"#), "invalid JSON at line 1"),
        ("dup.json.gz", format!(r#"{{"episodes": [{ep}], "episodes": [], {goals}}}"#), "duplicate field `episodes`"),
        ("nan.json.gz", format!(r#"{{"episodes": [{}], {goals}}}"#, ep.replace("[0, 0, 0, 1]", "[0, 0, 0, 2]")), "not a unit [x,y,z,w] quaternion"),
        ("no-goal.json.gz", format!(r#"{{"episodes": [{}], {goals}}}"#, ep.replace("bed", "sofa")), "no goals_by_category entry 'S.glb_sofa'"),
        ("not-object.json.gz", "[1, 2]".to_string(), "a Habitat episode file"),
    ];
    for (name, text, want) in cases {
        let p = write(name, &text);
        let e = Dataset::load(&p).unwrap_err().to_string();
        assert!(e.contains(name) && e.contains(want), "{name}: {e}");
        let e = Dataset::load_for_run(&p, Some(1), None).unwrap_err().to_string();
        assert!(e.contains(name), "{name}: {e}");
    }
    // A gzip cut short.
    let bytes = std::fs::read(&ok).unwrap();
    let cut = dir.path().join("cut.json.gz");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let e = Dataset::load(&cut).unwrap_err().to_string();
    assert!(e.contains("cut.json.gz") && e.contains("not a valid gzip'd JSON file"), "{e}");
}

/// `mcnav episodes stats` on the bundled ObjectNav splits and HM3D's ObjectNav v1 / v2 val_mini: the medians the
/// issue quotes (3.0 m on val_mini against 6.5 and 4.2 m), the cross-floor episodes of v1, which v2 dropped, and
/// those of the 300-episode val (its two houses have two floors).
#[test]
fn episode_stats_put_the_bundled_split_beside_hm3d() {
    let tmp = tempfile::tempdir().unwrap();
    let json = tmp.path().join("stats.json");
    let (v1, v2) = (shared("objectnav_hm3d_v1/val_mini"), shared("objectnav_hm3d_v2/val_mini/val_mini.json.gz"));
    let o = common::mcnav(&[
        "episodes",
        "stats",
        "episodes/on/val_mini",
        v1.to_str().unwrap(),
        v2.to_str().unwrap(),
        "episodes/on/val",
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = String::from_utf8_lossy(&o.stdout);
    for needle in
        ["| on/val_mini | objectnav_hm3d_v1/val_mini | objectnav_hm3d_v2/val_mini | on/val |", "| geodesic m: median | 3.04 | 6.53 | 4.15 | 3.78 |", "| ≥ 15 |"]
    {
        assert!(md.contains(needle), "{needle} missing:\n{md}");
    }
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let n = |i: usize, k: &str| s[i][k].as_u64().unwrap();
    assert_eq!((n(0, "episodes"), n(1, "episodes"), n(2, "episodes"), n(3, "episodes")), (20, 30, 30, 300));
    assert!(n(3, "cross_floor") > 0, "val has episodes across the houses' floors");
    assert_eq!((n(0, "cross_floor"), n(2, "cross_floor")), (0, 0), "single-level homes; v2 has no multi-floor episodes");
    assert!(n(1, "cross_floor") > 0, "v1 val_mini has episodes whose goals are all on another floor");
    for i in 0..4 {
        let h: u64 = s[i]["histogram"].as_array().unwrap().iter().map(|x| x.as_u64().unwrap()).sum();
        assert_eq!(h, n(i, "episodes"), "every episode records its geodesic distance");
    }
    // A missing split is an error naming it.
    let o = common::mcnav(&["episodes", "stats", "episodes/on/nope"]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("episodes/on/nope"));
}

/// `episodes generate --target-distances`: the split's start distances follow a target split's (issue 15), and
/// `generation.json` says how the split was made and what it reached. The target here is the bundled ON split with
/// every start distance set to 2 m, so the effect is plain in one home.
#[test]
fn generated_start_distances_follow_a_target_split() {
    use std::io::{Read, Write};
    let tmp = tempfile::tempdir().unwrap();
    let scenes = tmp.path().join("scenes");
    common::copy_bundled_home("3BedroomApartment", &scenes);
    // The target: episodes/on/val_mini with every info.geodesic_distance = 2 m.
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("episodes/on/val_mini");
    let target = tmp.path().join("target/val_mini");
    std::fs::create_dir_all(target.join("content")).unwrap();
    std::fs::copy(src.join("val_mini.json.gz"), target.join("val_mini.json.gz")).unwrap();
    for f in std::fs::read_dir(src.join("content")).unwrap().flatten() {
        let mut text = String::new();
        flate2::read::GzDecoder::new(std::fs::File::open(f.path()).unwrap()).read_to_string(&mut text).unwrap();
        let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
        for e in v["episodes"].as_array_mut().unwrap() {
            e["info"]["geodesic_distance"] = serde_json::json!(2.0);
        }
        let mut gz = flate2::write::GzEncoder::new(std::fs::File::create(target.join("content").join(f.file_name())).unwrap(), flate2::Compression::fast());
        gz.write_all(v.to_string().as_bytes()).unwrap();
        gz.finish().unwrap();
    }
    let distances = |split: &Path| {
        let ds = Dataset::load(split).unwrap();
        let mut d: Vec<f64> = ds.episodes.iter().map(|e| e.info.geodesic_distance.unwrap()).collect();
        d.sort_by(f64::total_cmp);
        d
    };
    let mut runs = Vec::new();
    for (name, extra) in [("plain", vec![]), ("target", vec!["--target-distances", target.to_str().unwrap()])] {
        let out = tmp.path().join(name).join("val");
        let mut args = vec![
            "episodes",
            "generate",
            "--task",
            "on",
            "--scenes",
            scenes.to_str().unwrap(),
            "--per-scene",
            "16",
            "--seed",
            "4",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend(extra);
        let o = common::mcnav(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let rec: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("generation.json")).unwrap()).unwrap();
        assert_eq!(rec["episodes"], 16, "{rec}");
        assert_eq!(rec["options"]["easy_keep"], "habitat", "{rec}");
        if name == "target" {
            assert_eq!(rec["options"]["target"]["episodes"], 20, "{rec}");
            let reached = rec["reached"].as_array().unwrap();
            let share: f64 = reached.iter().map(|b| b[1].as_f64().unwrap()).sum();
            assert!((share - 1.0).abs() < 1e-9, "{rec}");
        } else {
            assert!(rec.get("reached").is_none(), "{rec}");
        }
        runs.push(distances(&out));
    }
    let (plain, targeted) = (&runs[0], &runs[1]);
    let near = targeted.iter().filter(|&&d| (1.0..3.5).contains(&d)).count();
    assert!(near >= 12, "{near} of 16 targeted episodes within 1–3.5 m: {targeted:?}");
    assert!(targeted[8] < plain[8], "median start distance without / with the target: {} / {}", plain[8], targeted[8]);

    let bad = common::mcnav(&[
        "episodes",
        "generate",
        "--task",
        "on",
        "--scenes",
        scenes.to_str().unwrap(),
        "--easy-keep",
        "2",
        "--out",
        tmp.path().join("x").to_str().unwrap(),
    ]);
    assert!(
        !bad.status.success() && String::from_utf8_lossy(&bad.stderr).contains("expected 'habitat' or a probability"),
        "{}",
        String::from_utf8_lossy(&bad.stderr)
    );
}
