//! End-to-end tests in rendered scenes (software Vulkan/GL renderer), through the one episode runner
//! ([`crate::testing::TestWorld`]), and detector tests on single rendered frames.

use super::*;
use crate::config::{AgentConfig, MatcherKind, PerceptionKind};
use crate::perception::nanodet::NanodetDetector;
use crate::testing::TestWorld;
use glam::Vec3;
use sim::scene::shapes::{box_mesh, floor_quad, scene_from};
use sim::scene::{Aabb, Scene};
use sim::scene::{Instance, SemanticScene};
use std::path::Path;

/// The recorded actions of an episode.
fn actions_of(rec: &bench::runner::EpisodeRecord) -> Vec<Action> {
    rec.actions.bytes().map(|b| Action::from_id(b - b'0').unwrap()).collect()
}

/// A 1.5 m wide, 10 m long corridor along −Z with a chair (instance 1) at its far end.
fn corridor() -> (Scene, Aabb) {
    let chair = Aabb { min: Vec3::new(-0.3, 0.0, -8.6), max: Vec3::new(0.3, 0.9, -8.0) };
    let meshes = vec![
        floor_quad(-1.0, -10.0, 1.0, 1.5, 0.0, 0),
        box_mesh(Vec3::new(-0.95, 0.0, -10.0), Vec3::new(-0.75, 2.5, 1.5), 1, 0),
        box_mesh(Vec3::new(0.75, 0.0, -10.0), Vec3::new(0.95, 2.5, 1.5), 1, 0),
        box_mesh(Vec3::new(-1.0, 0.0, -9.2), Vec3::new(1.0, 2.5, -9.0), 1, 0),
        box_mesh(Vec3::new(-1.0, 0.0, 1.0), Vec3::new(1.0, 2.5, 1.2), 1, 0),
        box_mesh(chair.min, chair.max, 2, 1),
    ];
    let mut s = scene_from(meshes, &[[0.6, 0.6, 0.6, 1.0], [0.85, 0.8, 0.7, 1.0], [0.7, 0.2, 0.2, 1.0]]);
    s.semantics = SemanticScene {
        instances: vec![Instance {
            id: 1,
            category: "chair".into(),
            raw_category: "chair".into(),
            name: "chair_1".into(),
            region: None,
            aabb: chair,
            attributes: Default::default(),
        }],
        regions: vec![],
    };
    (s, chair)
}

fn aabb_distance_2d(b: &Aabb, p: Vec3) -> f32 {
    let dx = (b.min.x - p.x).max(0.0).max(p.x - b.max.x);
    let dz = (b.min.z - p.z).max(0.0).max(p.z - b.max.z);
    (dx * dx + dz * dz).sqrt()
}

#[test]
fn policy_reaches_a_goal_in_a_corridor() {
    let (scene, chair) = corridor();
    let mut w = TestWorld::new(scene, 320, 240);
    let mut cfg = AgentConfig::default();
    cfg.perception.kind = PerceptionKind::Oracle;
    let ep = w.episode(TaskKind::On, Vec3::ZERO, 0.0, "chair", None, None);
    let (rec, agent) = w.run(McnavBase::new(cfg).unwrap(), &ep, TaskKind::On, 200, 0);
    let (actions, events) = (actions_of(&rec), rec.events.clone());
    let end = w.world.sim.state.position;
    let d = aabb_distance_2d(&chair, end);
    let stop = events.iter().find(|e| e["event"] == "stop").cloned();
    assert_eq!(actions.last(), Some(&Action::Stop), "never stopped; {} actions, end {end:?}", actions.len());
    assert!(d < 1.0, "stopped {d:.2} m from the chair at {end:?}; stop event {stop:?}");
    assert_eq!(stop.unwrap()["reason"], "goal_reached");
    assert!(events.iter().any(|e| e["event"] == "goal_seen"));
    // Spin (12) + about 7.5 m / 0.25 m of forward moves, with little waste.
    assert!(actions.len() < 80, "{} actions", actions.len());
    let t = agent.timings();
    let mut core: Vec<f64> = t.iter().map(|s| s.core_ms()).collect();
    core.sort_by(f64::total_cmp);
    eprintln!("corridor: {} steps, stop {d:.2} m from the chair, median core step {:.2} ms", actions.len(), core[core.len() / 2]);
}

#[test]
fn exploration_ends_when_no_frontier_is_left() {
    // The corridor without any chair: the agent explores it, finds no goal and stops for lack of frontiers.
    let (mut scene, _) = corridor();
    scene.meshes.pop();
    scene.semantics.instances.clear();
    // A goal the agent cannot see: a point behind the far wall's corner of the corridor (no chair instance).
    scene.semantics.instances.push(Instance {
        id: 9,
        category: "chair".into(),
        raw_category: "chair".into(),
        name: "hidden".into(),
        region: None,
        aabb: Aabb { min: Vec3::new(-0.1, 0.0, 0.9), max: Vec3::new(0.1, 0.1, 1.1) },
        attributes: Default::default(),
    });
    let mut w = TestWorld::new(scene, 320, 240);
    let ep = w.episode(TaskKind::On, Vec3::ZERO, 0.0, "chair", None, None);
    let (rec, _) = w.run(McnavBase::new(AgentConfig::default()).unwrap(), &ep, TaskKind::On, 300, 0);
    let (actions, events) = (actions_of(&rec), rec.events.clone());
    let stop = events.iter().find(|e| e["event"] == "stop").expect("stops");
    assert_eq!(stop["reason"], "exploration_done", "{stop}");
    assert!(!events.iter().any(|e| e["event"] == "goal_seen"));
    assert!(actions.len() < 300);
    // It went down the corridor before concluding.
    assert!(w.world.sim.state.position.z < -4.0, "{:?}", w.world.sim.state.position);
}

fn flat_path() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenes/synthetic_flat/synthetic_flat.obj"))
}

/// Render the bundled flat from a pose and run NanoDet on it: (category, score, box, instance at the box
/// centre, IoU of the box with that instance's pixel box).
fn nanodet_on_flat(det: &mut NanodetDetector, position: Vec3, yaw_deg: f32) -> Vec<(String, f32, [u32; 4], Option<u32>, f32)> {
    let mut w = TestWorld::new(sim::scene::load(flat_path()).unwrap(), 640, 480);
    let (rgb, depth, ids) = w.observe(position, yaw_deg.to_radians());
    let obs = Observation { step: 0, sensor: &w.profile.sensor, width: 640, height: 480, rgb: &rgb, depth: &depth, pose: Default::default(), collided: false };
    let vocab: Vec<String> = AgentConfig::default().map.semantic_categories;
    let dets = det.detect(&obs, None, &vocab).unwrap();
    dets.into_iter()
        .map(|d| {
            // The instance most of the box's centre region shows.
            let (cx, cy) = ((d.bbox[0] + d.bbox[2]) / 2, (d.bbox[1] + d.bbox[3]) / 2);
            let id = ids[(cy * obs.width + cx) as usize];
            let (mut x0, mut y0, mut x1, mut y1) = (u32::MAX, u32::MAX, 0, 0);
            for (i, &v) in ids.iter().enumerate() {
                if v == id {
                    let (x, y) = (i as u32 % obs.width, i as u32 / obs.width);
                    (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x + 1), y1.max(y + 1));
                }
            }
            let b = d.bbox;
            let iw = (b[2].min(x1) as f32 - b[0].max(x0) as f32).max(0.0);
            let ih = (b[3].min(y1) as f32 - b[1].max(y0) as f32).max(0.0);
            let area = |a: [u32; 4]| ((a[2] - a[0]) * (a[3] - a[1])) as f32;
            let iou = if id == 0 { 0.0 } else { iw * ih / (area(b) + area([x0, y0, x1, y1]) - iw * ih) };
            (d.category, d.score, d.bbox, (id != 0).then_some(id), iou)
        })
        .collect()
}

#[test]
fn nanodet_loads_quickly_and_finds_objects_in_the_bundled_flat() {
    let t = std::time::Instant::now();
    let mut det = NanodetDetector::load(&Default::default()).expect("vendored model");
    let load_s = t.elapsed().as_secs_f32();
    assert!(load_s < 10.0, "load took {load_s:.1} s");
    let scene = sim::scene::load(flat_path()).unwrap();
    let cat_of = |id: u32| scene.semantics.instance(id).map(|i| i.category.clone()).unwrap_or_default();
    let mut found = Vec::new();
    for (pos, yaw) in FLAT_VIEWS {
        let dets = nanodet_on_flat(&mut det, Vec3::from(*pos), *yaw);
        eprintln!("view {pos:?} yaw {yaw}: {dets:?}");
        for (cat, score, _, id, iou) in dets {
            if let Some(id) = id {
                if cat_of(id) == cat {
                    assert!(iou > 0.5, "{cat} box poorly aligned with the instance (IoU {iou:.2})");
                    found.push((cat, score));
                }
            }
        }
    }
    eprintln!("nanodet: load {load_s:.2} s; true detections {found:?}");
    assert!(found.iter().any(|(c, _)| c == "chair" || c == "bed" || c == "plant"), "no chair, bed or plant found: {found:?}");
}

/// rten (the default runtime) and tract run the same network: on real renders their raw outputs agree to
/// 1e-4 and they give the same detections.
#[test]
fn nanodet_runtimes_agree_on_the_bundled_flat() {
    use crate::config::{NanodetConfig, NanodetRuntime};
    let load = |runtime| NanodetDetector::load(&NanodetConfig { runtime, ..Default::default() }).expect("vendored model");
    let (mut rten, mut tract) = (load(NanodetRuntime::Rten), load(NanodetRuntime::Tract));
    assert_eq!((rten.runtime(), tract.runtime()), (NanodetRuntime::Rten, NanodetRuntime::Tract));
    let mut w = TestWorld::new(sim::scene::load(flat_path()).unwrap(), 640, 480);
    let mut detections = 0;
    for (pos, yaw) in FLAT_VIEWS {
        let (rgb, _, _) = w.observe(Vec3::from(*pos), yaw.to_radians());
        let ((xa, a), (xb, b)) = (rten.raw_outputs(&rgb, 640, 480).unwrap(), tract.raw_outputs(&rgb, 640, 480).unwrap());
        assert_eq!(xa, xb, "same input tensor");
        assert_eq!(a.len(), 6);
        for ((sa, va), (sb, vb)) in a.iter().zip(&b) {
            assert_eq!(sa, sb);
            let d = va.iter().zip(vb).map(|(x, y)| (x - y).abs()).fold(0f32, f32::max);
            assert!(d < 1e-4, "outputs {sa:?} differ by {d}");
        }
        let (da, db) = (nanodet_on_flat(&mut rten, Vec3::from(*pos), *yaw), nanodet_on_flat(&mut tract, Vec3::from(*pos), *yaw));
        assert_eq!(da.len(), db.len(), "{da:?} vs {db:?}");
        for (x, y) in da.iter().zip(&db) {
            assert_eq!((&x.0, x.2, x.3), (&y.0, y.2, y.3));
            assert!((x.1 - y.1).abs() < 1e-4);
        }
        detections += da.len();
    }
    assert!(detections > 0, "the views show detectable objects");
}

/// Views of the bundled flat (body position, yaw in degrees) facing its chairs, plant and bed.
const FLAT_VIEWS: &[([f32; 3], f32)] = &[([2.7, 0.0, 3.8], 0.0), ([3.0, 0.0, 2.5], 60.0), ([6.3, 0.0, 2.8], -130.0), ([6.2, 0.0, 2.5], 0.0)];

/// ObjectNav in the bundled flat for each goal category from two starts, oracle perception with its default
/// noise: prints each episode's outcome; asserts most succeed (stop within 1 m of an instance of the category).
#[test]
fn objectnav_in_the_bundled_flat() {
    let mut w = TestWorld::new(sim::scene::load(flat_path()).unwrap(), 320, 240);
    let mut ok = 0;
    let mut n = 0;
    for start in [Vec3::new(2.5, 0.0, 3.5), Vec3::new(7.0, 0.0, 2.0)] {
        for cat in ["chair", "sofa", "plant", "bed", "tv_monitor"] {
            let ep = w.episode(TaskKind::On, start, 1.0, cat, None, None);
            let (rec, _) = w.run(McnavBase::new(AgentConfig::default()).unwrap(), &ep, TaskKind::On, 500, n);
            let actions = actions_of(&rec);
            let dist = w.distance_to_nearest(cat);
            let stop = rec.events.iter().find(|e| e["event"] == "stop").map(|e| e["reason"].clone());
            let success = actions.last() == Some(&Action::Stop) && dist < 1.0;
            eprintln!("{cat:>10} from {start}: {} steps, {dist:.2} m, stop {stop:?}, success {success}, failure mode {:?}", actions.len(), rec.failure_mode);
            ok += success as u64;
            n += 1;
        }
    }
    eprintln!("flat ObjectNav: {ok}/{n}");
    assert!(ok * 10 >= n * 7, "{ok}/{n} succeeded");
}

/// Instance-image nav in the bundled flat: the goal is the bedroom chair (instance 9), shown by a render from
/// 1.6 m in front of it; two other chairs stand in the living room, where the agent starts. Prints the keypoint
/// inliers of every chair detection (the calibration data for `KeypointConfig`).
/// IIN in the bundled flat with each matcher: the goal image's features are extracted once (the reset event
/// records the matcher and their count), and DISK + LightGlue (seconds a view) scores only views within
/// `verify_distance_m` of a candidate, at most `max_views_per_candidate` per candidate, where the keypoint
/// matcher scores every goal-category detection.
#[test]
fn iin_in_the_bundled_flat_with_each_matcher() {
    let mut w = TestWorld::new(sim::scene::load(flat_path()).unwrap(), 320, 240);
    // Goal camera: 1.6 m in +z of chair 9's centre at the sensor's height, facing it (−Z).
    let eye = Vec3::new(6.22, 0.88, 0.73 + 1.6);
    let start = Vec3::new(2.5, 0.0, 3.5);
    for kind in [MatcherKind::Keypoints, MatcherKind::Lightglue] {
        let mut cfg = AgentConfig::default();
        cfg.goal.matcher.kind = kind;
        let ep = w.episode(TaskKind::Iin, start, 1.0, "chair", Some(9), Some((eye, 0.0)));
        let (rec, _) = w.run(McnavBase::new(cfg.clone()).unwrap(), &ep, TaskKind::Iin, 500, 0);
        let events = rec.events.clone();
        let reset = events.iter().find(|e| e["event"] == "reset").expect("a reset event");
        assert_eq!(reset["matcher"], kind.as_str(), "{reset}");
        assert!(reset["goal_image_keypoints"].as_u64().unwrap_or(0) > 20, "{reset}");
        let dets: Vec<&serde_json::Value> = events.iter().filter(|e| e["event"] == "goal_detection").collect();
        let scored: Vec<&&serde_json::Value> = dets.iter().filter(|e| !e["inliers"].is_null()).collect();
        let end = w.world.sim.state.position;
        let dist = aabb_distance_2d(&w.world.sim.scene.semantics.instance(9).unwrap().aabb, end);
        eprintln!(
            "IIN flat, {}: {} steps, {} goal detections, {} scored, {dist:.2} m from the goal chair",
            kind.as_str(),
            rec.actions.len(),
            dets.len(),
            scored.len()
        );
        assert!(!dets.is_empty(), "{}: the goal chair's category was never detected", kind.as_str());
        match kind {
            MatcherKind::Keypoints => assert_eq!(scored.len(), dets.len(), "the keypoint matcher scores every goal-category detection"),
            MatcherKind::Lightglue => {
                let l = &cfg.goal.matcher.lightglue;
                assert!(scored.iter().all(|e| e["distance_m"].as_f64().unwrap() <= l.verify_distance_m as f64 + 1e-6));
                let mut per: std::collections::BTreeMap<u64, u32> = Default::default();
                for e in &scored {
                    *per.entry(e["candidate"].as_u64().unwrap()).or_default() += 1;
                }
                assert!(per.values().all(|&n| n <= l.max_views_per_candidate), "views per candidate {per:?}");
                assert!(scored.len() < dets.len(), "{} of {} detections scored", scored.len(), dets.len());
            }
        }
    }
}

fn home_path() -> std::path::PathBuf {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenes/2BedroomApartment/2BedroomApartment.glb")).to_path_buf()
}

/// NanoDet on renders of a bundled Sweet Home 3D home (textured furniture from the catalogue): for each chair,
/// bed, plant and sofa, the first view 1.8 or 2.6 m away that shows it (≥ 1.5 % of the pixels); at least one must be detected with its category and a box
/// that overlaps its pixels (IoU > 0.5).
#[test]
fn nanodet_finds_objects_in_a_sweet_home_3d_home() {
    let path = home_path();
    if !path.is_file() {
        eprintln!("skipped: {} not present", path.display());
        return;
    }
    let scene = sim::scene::load(&path).unwrap();
    let targets: Vec<(u32, String, Vec3)> = scene
        .semantics
        .instances
        .iter()
        .filter(|i| ["chair", "bed", "plant", "sofa"].contains(&i.category.as_str()))
        .map(|i| (i.id, i.category.clone(), i.aabb.center()))
        .collect();
    let mut w = TestWorld::new(scene, 640, 480);
    let mut det = NanodetDetector::load(&Default::default()).unwrap();
    let vocab: Vec<String> = AgentConfig::default().map.semantic_categories;
    let (mut views, mut found) = (0, Vec::new());
    'targets: for (id, cat, c) in targets {
        for k in 0..16 {
            let th = (k % 8) as f32 * std::f32::consts::FRAC_PI_4;
            let r = if k < 8 { 1.8 } else { 2.6 };
            let p = Vec3::new(c.x + r * th.cos(), 0.0, c.z + r * th.sin());
            let yaw = crate::planning::yaw_of(c.x - p.x, c.z - p.z);
            let (rgb, depth, ids) = w.observe(p, yaw);
            let obs = Observation {
                step: 0,
                sensor: &w.profile.sensor,
                width: 640,
                height: 480,
                rgb: &rgb,
                depth: &depth,
                pose: Default::default(),
                collided: false,
            };
            let px = ids.iter().filter(|&&v| v == id).count();
            if (px as f32) > 0.015 * ids.len() as f32 {
                views += 1;
                let (mut x0, mut y0, mut x1, mut y1) = (u32::MAX, u32::MAX, 0, 0);
                for (i, _) in ids.iter().enumerate().filter(|(_, &v)| v == id) {
                    let (x, y) = (i as u32 % obs.width, i as u32 / obs.width);
                    (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x + 1), y1.max(y + 1));
                }
                for dd in det.detect(&obs, None, &vocab).unwrap() {
                    let b = dd.bbox;
                    let iw = (b[2].min(x1) as f32 - b[0].max(x0) as f32).max(0.0);
                    let ih = (b[3].min(y1) as f32 - b[1].max(y0) as f32).max(0.0);
                    let area = |a: [u32; 4]| ((a[2] - a[0]) * (a[3] - a[1])) as f32;
                    let iou = iw * ih / (area(b) + area([x0, y0, x1, y1]) - iw * ih);
                    if dd.category == cat && iou > 0.5 {
                        found.push((cat.clone(), id, dd.score, iou));
                    }
                }
                if views >= 12 {
                    break 'targets;
                }
                continue 'targets;
            }
        }
    }
    eprintln!("nanodet on {}: {views} views, true detections (category, instance, score, IoU): {found:?}", path.display());
    assert!(views >= 4, "too few usable views ({views})");
    assert!(!found.is_empty(), "NanoDet found none of the chairs, beds, plants or sofas in {views} views");
}

/// ObjectNav with oracle perception in a bundled Sweet Home 3D home, from two starts: prints each episode and
/// the success count (stop within 1 m of an instance of the category). Ignored by default (about a minute);
/// run with `cargo test -p agent objectnav_in_a_sweet_home -- --ignored --nocapture`.
#[test]
#[ignore = "slow (about a minute): a 12-episode ObjectNav run in a Sweet Home 3D home; run with --ignored"]
fn objectnav_in_a_sweet_home_3d_home() {
    let path = home_path();
    let mut w = TestWorld::new(sim::scene::load(&path).unwrap(), 320, 240);
    let (mut ok, mut n) = (0u32, 0u32);
    for start in [Vec3::new(8.5, 0.0, 3.0), Vec3::new(2.6, 0.0, 5.3)] {
        for cat in ["chair", "sofa", "plant", "bed", "tv_monitor", "toilet"] {
            let ep = w.episode(TaskKind::On, start, 0.5, cat, None, None);
            let (rec, _) = w.run(McnavBase::new(AgentConfig::default()).unwrap(), &ep, TaskKind::On, 500, n as u64);
            let actions = actions_of(&rec);
            let dist = w.distance_to_nearest(cat);
            let events = rec.events.clone();
            let stop = events.iter().find(|e| e["event"] == "stop").map(|e| (e["reason"].clone(), e["detail"]["candidate"].clone()));
            let seen = events.iter().any(|e| e["event"] == "goal_seen");
            let success = actions.last() == Some(&Action::Stop) && dist < 1.0;
            eprintln!("{cat:>10} from {start}: {} steps, {dist:.2} m, goal seen {seen}, stop {stop:?}, success {success}", actions.len());
            ok += success as u32;
            n += 1;
        }
    }
    eprintln!("home ObjectNav: {ok}/{n}");
}
