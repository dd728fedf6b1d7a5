use super::*;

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

/// End to end in the bundled flat (software renderer, oracle perception, oracle VLM): the full agent runs ON and
/// TN episodes without errors, builds a cognitive map and records its decisions. Prints the outcomes.
#[test]
fn mcnav_runs_episodes_in_the_bundled_flat() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/synthetic_flat/synthetic_flat.obj");
    let mut w = crate::testing::TestWorld::new(sim::scene::load(&path).unwrap(), 320, 240);
    let vlm = crate::vlm::build(&crate::vlm::VlmConfig::default()).unwrap();
    for (task, cat, text) in
        [(TaskKind::On, "bed", None), (TaskKind::Tn, "sofa", Some("a grey sofa in the living room next to a table")), (TaskKind::On, "tv_monitor", None)]
    {
        let start = Vec3::new(2.5, 0.0, 3.5);
        let ep = w.episode(task, start, 1.0, cat, None, None);
        let (rec, agent) = w.run_text(Mcnav::new(McnavConfig::default(), vlm.clone()).unwrap(), &ep, task, 400, 3, text);
        let actions = rec.actions.clone();
        let end = w.world.sim.state.position;
        let events = rec.events.clone();
        let kinds: BTreeSet<&str> = events.iter().filter_map(|e| e["event"].as_str()).collect();
        let dist = w
            .world
            .sim
            .scene
            .semantics
            .instances
            .iter()
            .filter(|i| i.category == cat)
            .map(|i| {
                let c = (i.aabb.min + i.aabb.max) * 0.5;
                ((c.x - end.x).powi(2) + (c.z - end.z).powi(2)).sqrt()
            })
            .fold(f32::INFINITY, f32::min);
        let mut ms = agent.memory_ms.clone();
        ms.sort_by(f64::total_cmp);
        eprintln!(
            "{task:?} {cat}: {} steps, stop {:?}, {dist:.2} m from the nearest centre, nodes {}, events {kinds:?}, memory ms median {:.3}",
            actions.len(),
            actions.chars().last(),
            agent.cognitive_map().nodes().count(),
            ms.get(ms.len() / 2).copied().unwrap_or(0.0)
        );
        assert!(kinds.contains("memory_init"));
        assert!(agent.cognitive_map().nodes().count() > 0);
        assert!(rec.error.is_none(), "{:?}", rec.error);
    }
}
