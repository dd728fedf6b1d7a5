use super::*;
use serde_json::json;
use glam::Vec3;
use std::collections::BTreeSet;

#[test]
fn config_defaults_round_trip_and_ablation_rows() {
    let c = McnavConfig::default();
    c.validate().unwrap();
    assert_eq!((c.tau_rev, c.tau_ree, c.tau_t), (0.7, 0.5, 0.7));
    let j = serde_json::to_string(&c).unwrap();
    assert_eq!(McnavConfig::from_json(&j).unwrap(), c);
    let p = McnavConfig::from_json(r#"{"bl": false, "tau_rev": 0.6, "base": {"turn_deg": 15}}"#).unwrap();
    assert!(!p.bl && p.gr && p.tau_rev == 0.6 && p.base.turn_deg == 15.0);
    assert!(McnavConfig::from_json(r#"{"tau_t": 1.5}"#).is_err());
    assert!(McnavConfig::from_json(r#"{"bogus": 1}"#).is_err());
    let rows: Vec<(bool, bool, bool, bool, bool)> = "abcdef".chars().map(|r| c.ablation_row(r).unwrap()).map(|x| (x.cmap, x.gr, x.mgr, x.bl, x.dc)).collect();
    assert_eq!(rows[0], (false, false, false, false, false));
    assert_eq!(rows[1], (true, true, false, true, false));
    assert_eq!(rows[3], (true, true, true, false, false));
    assert_eq!(rows[4], (true, false, false, false, true));
    assert_eq!(rows[5], (true, true, true, true, true));
    assert!(c.ablation_row('g').is_none());
}

#[test]
fn failure_reasons_from_events() {
    let det = |cand: u64, src: u64| json!({"event": "goal_detection", "candidate": cand, "source_instance": src, "step": 1});
    let g: &[u32] = &[7];
    assert_eq!(failure_reason(&[], true, Some(g)), None);
    assert_eq!(failure_reason(&[json!({"event": "stop", "reason": "exploration_done", "step": 9, "detail": {}})], false, Some(g)), Some("never_saw_goal"));
    let wrong = [det(0, 3), det(0, 3), json!({"event": "goal_detection", "candidate": 1, "source_instance": 7}), json!({"event": "stop", "step": 5, "reason": "goal_reached", "detail": {"candidate": 0}})];
    assert_eq!(failure_reason(&wrong, false, Some(g)), Some("matched_wrong_instance"));
    let dc = [det(1, 7), json!({"event": "candidate_rejected", "candidate": 1, "reason": "double_check_failed"})];
    assert_eq!(failure_reason(&dc, false, Some(g)), Some("rejected_by_double_check"));
    let kp = [det(1, 7), json!({"event": "candidate_rejected", "candidate": 1, "reason": "keypoints_below_threshold"})];
    assert_eq!(failure_reason(&kp, false, Some(g)), Some("saw_but_failed_to_match"));
    let rev = [det(1, 7), json!({"event": "temp_goal", "phase": "started", "kind": "revalidation", "node": 2})];
    assert_eq!(failure_reason(&rev, false, Some(g)), Some("timed_out_while_revalidating"));
    let overridden = [det(1, 7), json!({"event": "stop", "step": 4, "reason": "goal_reached", "detail": {"candidate": 0}}), json!({"event": "stop_overridden", "step": 4})];
    assert_eq!(failure_reason(&overridden, false, Some(g)), Some("timed_out_exploring"));
    // A real detector's detections carry no source instance: the agent's own view decides, so seeing the category
    // and being stopped by the keypoint check is not "never saw the goal".
    let nano = [json!({"event": "goal_detection", "candidate": 1, "source_instance": null}), json!({"event": "candidate_rejected", "candidate": 1, "reason": "keypoints_below_threshold"})];
    assert_eq!(failure_reason(&nano, false, Some(g)), Some("saw_but_failed_to_match"));
}

/// End to end in the bundled flat (software renderer, oracle perception, oracle VLM): the full agent runs ON and
/// TN episodes without errors, builds a cognitive map and records its decisions. Prints the outcomes.
#[test]
fn mcnav_runs_episodes_in_the_bundled_flat() {
    use crate::driver::EpisodeDriver;
    use sim::render::Backend;
    use sim::sensor::SensorSpec;
    use sim::simulator::{SimConfig, Simulator};
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/synthetic_flat/synthetic_flat.obj");
    let scene = sim::scene::load(&path).unwrap();
    let cfg = SimConfig { sensor: SensorSpec { width: 320, height: 240, ..SensorSpec::default() }, backend: Backend::Auto, ..SimConfig::default() };
    let mut sim = Some(Simulator::new(scene, cfg).unwrap());
    let vlm = crate::vlm::build(&crate::vlm::VlmConfig::default()).unwrap();
    for (task, cat, text) in [(TaskKind::On, "bed", None), (TaskKind::Tn, "sofa", Some("a grey sofa in the living room next to a table")), (TaskKind::On, "tv_monitor", None)] {
        let start = Vec3::new(2.5, 0.0, 3.5);
        let mut d = EpisodeDriver::new(sim.take().unwrap(), start, 1.0, cat, true);
        let mut agent = Mcnav::new(McnavConfig::default(), vlm.clone()).unwrap();
        let goal = GoalSpec { task: Some(task), category: cat.into(), text: text.map(str::to_string), seed: 3, ..Default::default() };
        let actions = d.run(&mut agent, &goal, 400).unwrap();
        let end = d.sim.state.position;
        let events = agent.drain_events();
        let kinds: BTreeSet<&str> = events.iter().filter_map(|e| e["event"].as_str()).collect();
        let dist = d.sim.scene.semantics.instances.iter().filter(|i| i.category == cat).map(|i| {
            let c = (i.aabb.min + i.aabb.max) * 0.5;
            ((c.x - end.x).powi(2) + (c.z - end.z).powi(2)).sqrt()
        }).fold(f32::INFINITY, f32::min);
        let mut ms = agent.memory_ms.clone();
        ms.sort_by(f64::total_cmp);
        eprintln!("{task:?} {cat}: {} steps, stop {:?}, {dist:.2} m from the nearest centre, nodes {}, events {kinds:?}, memory ms median {:.3}",
            actions.len(), actions.last(), agent.cognitive_map().nodes().count(), ms.get(ms.len() / 2).copied().unwrap_or(0.0));
        assert!(kinds.contains("memory_init"));
        assert!(agent.cognitive_map().nodes().count() > 0);
        sim = Some(d.sim);
    }
}
