//! Issue 20's rule, asserted from the agents' events on a bundled home: no strategy ends an ObjectNav episode
//! while reachable frontiers remain, and missed-goal re-exploration takes turns with the frontiers instead of
//! chaining scans until the step budget is spent (nor scans again where an earlier scan already looked). The episode is 3BedroomApartment:0 of the bundled ObjectNav set, where the
//! full agent once gave up nine frontiers in three steps as "reached" (a path existed but no step from its cell
//! improved on it) and stopped with `exploration_done` and twelve frontier clusters left.

use bench::task::Dataset;
use std::collections::BTreeMap;
use std::path::Path;

mod common;
use common::mcnav;

/// The one episode, as its own split (its key and seed are those of the bundled set: ObjectNav episode ids are
/// indices within their scene's file, and it is the first).
fn split(dir: &Path) -> String {
    let mut ds = Dataset::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("episodes/on/val_mini")).unwrap();
    ds.episodes.retain(|e| e.key() == "3BedroomApartment:0");
    assert_eq!(ds.episodes.len(), 1);
    let out = dir.join("on/val");
    ds.save(&out).unwrap();
    out.display().to_string()
}

fn events(run: &Path) -> (String, Vec<serde_json::Value>) {
    let line = std::fs::read_to_string(run.join("episodes.jsonl")).unwrap();
    let r: serde_json::Value = serde_json::from_str(line.lines().next().unwrap()).unwrap();
    assert_eq!(r["key"], "3BedroomApartment:0");
    (r["outcome"].as_str().unwrap().to_string(), r["events"].as_array().unwrap().clone())
}

#[test]
fn no_agent_ends_an_objectnav_episode_while_reachable_frontiers_remain() {
    let tmp = tempfile::tempdir().unwrap();
    let eps = split(tmp.path());
    for (agent, extra) in [("mcnav", vec!["--set", "oracle.vlm=true"]), ("mcnav-base", vec![])] {
        let run = tmp.path().join(agent);
        let mut args = vec!["eval", "--profile", "mcnav-on", "--episodes", &eps, "--agent", agent, "--set", "oracle.perception=true", "--quiet"];
        args.extend(extra.iter().copied());
        args.extend(["--out", run.to_str().unwrap()]);
        let o = mcnav(&args);
        assert!(o.status.success(), "{agent}: {}", String::from_utf8_lossy(&o.stderr));
        let (outcome, ev) = events(&run);
        let kind = |e: &serde_json::Value| e["event"].as_str().unwrap_or("").to_string();
        // A frontier is "reached" only where the agent stands: never several in one step.
        let mut reached: BTreeMap<u64, usize> = BTreeMap::new();
        for e in ev.iter().filter(|e| kind(e) == "frontier_blacklisted" && e["reason"].as_str().is_some_and(|r| r.starts_with("reached"))) {
            *reached.entry(e["step"].as_u64().unwrap()).or_default() += 1;
        }
        assert!(reached.values().all(|&n| n <= 1), "{agent}: several frontiers 'reached' in one step: {reached:?}");
        // Exploration ends only when no frontier is left, or after the ones without a path were retried.
        for (i, e) in ev.iter().enumerate().filter(|(_, e)| kind(e) == "stop" && e["reason"] == "exploration_done") {
            let left = e["frontiers"].as_u64().unwrap_or(0);
            let retried = ev[..i].iter().any(|x| kind(x) == "exploration_reopened");
            assert!(left == 0 || retried, "{agent} ({outcome}): exploration_done at step {} with {left} frontier clusters left and none retried", e["step"]);
        }
        // Missed-goal re-exploration takes turns with the frontiers: a re-exploration temporary goal starts no
        // sooner than 20 steps (`decision_interval_steps`) after the previous temporary goal ended, unless the base
        // had no frontier left.
        let mut ended: Option<u64> = None;
        let mut reexplorations = 0;
        let mut covered: std::collections::BTreeSet<u64> = Default::default();
        for (i, e) in ev.iter().enumerate().filter(|(_, e)| kind(e) == "temp_goal") {
            let step = e["step"].as_u64().unwrap();
            match e["phase"].as_str().unwrap_or("") {
                "started" if e["kind"] == "reexploration" => {
                    reexplorations += 1;
                    // A node whose vicinity an earlier scan covered is not scanned again.
                    let node = e["node"].as_u64().unwrap();
                    assert!(!covered.contains(&node), "{agent}: re-exploration of node {node} at step {step}, covered by an earlier scan");
                    let why = ev[..i].iter().rev().find(|x| kind(x) == "decision").map(|x| x["why"].as_str().unwrap_or("").to_string());
                    let exhausted = why.as_deref() == Some("exploration_exhausted");
                    if let (Some(end), false) = (ended, exhausted) {
                        assert!(
                            step >= end + 20,
                            "{agent} ({outcome}): re-exploration at step {step}, {} steps after a temporary goal ended ({why:?})",
                            step - end
                        );
                    }
                }
                "done" | "abandoned" | "handed_over" => {
                    ended = Some(step);
                    covered.extend(e["detail"]["covered"].as_array().into_iter().flatten().filter_map(|n| n.as_u64()));
                }
                _ => {}
            }
        }
        if agent == "mcnav" {
            assert!(reexplorations > 0, "the full agent re-explores in this home");
        }
        eprintln!("{agent}: {outcome}, {} events, {reexplorations} re-explorations", ev.len());
    }
}

/// Issue 20's ObjectNav double check, asserted from the full agent's events with the real NanoDet detector on
/// three bundled episodes where the base stops at a goal candidate the cognitive map has not confirmed yet
/// (NanoDet sees it in two frames; the map confirms a node after four): the map-consistency check first looks at
/// the candidate (only turns, at most `dc_look_steps` = 8 steps) and answers only then, so a candidate is never
/// rejected on the strength of frames the agent did not take. Before, the check rejected it at once and the agent
/// walked away from a true chair (`2BedroomApartmentWithBowWindow:1`, where mcnav-base succeeds in 22 steps).
#[test]
fn the_objectnav_double_check_looks_at_a_candidate_before_it_rejects_it() {
    let keys = ["2BedroomApartmentWithBowWindow:1", "Studio:0", "1BedroomApartmentWithRoundWall:1"];
    let tmp = tempfile::tempdir().unwrap();
    let mut ds = Dataset::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("episodes/on/val_mini")).unwrap();
    ds.episodes.retain(|e| keys.contains(&e.key().as_str()));
    assert_eq!(ds.episodes.len(), keys.len());
    let eps = tmp.path().join("on/val");
    ds.save(&eps).unwrap();
    let run = tmp.path().join("mcnav");
    let args = [
        "eval",
        "--profile",
        "mcnav-on",
        "--episodes",
        eps.to_str().unwrap(),
        "--agent",
        "mcnav",
        "--set",
        "agent.base.perception.kind=\"nanodet\"",
        "--set",
        "oracle.vlm=true",
        "--quiet",
        "--out",
        run.to_str().unwrap(),
    ];
    let o = mcnav(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut looks = 0;
    for line in std::fs::read_to_string(run.join("episodes.jsonl")).unwrap().lines() {
        let r: serde_json::Value = serde_json::from_str(line).unwrap();
        let key = r["key"].as_str().unwrap().to_string();
        let actions: Vec<char> = r["actions"].as_str().unwrap().chars().collect();
        let ev = r["events"].as_array().unwrap();
        let kind = |e: &serde_json::Value| e["event"].as_str().unwrap_or("").to_string();
        let mut looked: BTreeMap<u64, u64> = BTreeMap::new(); // candidate → step the look began
        for e in ev {
            let step = e["step"].as_u64().unwrap_or(0);
            match kind(e).as_str() {
                "double_check_looking" => {
                    let c = e["candidate"].as_u64().unwrap();
                    assert!(!looked.contains_key(&c), "{key}: candidate {c} looked at twice");
                    looked.insert(c, step);
                    looks += 1;
                }
                "double_check" if e["kind"] == "map_consistency" && e["passed"] == false => {
                    let c = e["target"]["candidate"].as_u64().unwrap();
                    let began = *looked.get(&c).unwrap_or_else(|| panic!("{key}: candidate {c} rejected at step {step} without a look"));
                    let n = e["looked_steps"].as_u64().unwrap();
                    assert!(n <= 8, "{key}: a look of {n} steps");
                    if n > 0 {
                        assert_eq!(began + n, step, "{key}: the look at {c} began at {began} and lasted {n} steps, answered at {step}");
                        // Action k is taken after the observation of step k: the look's actions are turns.
                        let taken: String = actions[began as usize..step as usize].iter().collect();
                        assert!(taken.chars().all(|a| a == '2' || a == '3'), "{key}: look actions {taken:?} (1 = forward, 0 = stop)");
                    }
                }
                _ => {}
            }
        }
    }
    assert!(looks > 0, "no look in {keys:?}: the base never stopped at an unconfirmed candidate here");
}
