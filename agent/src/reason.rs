//! The agent's own account of why an episode failed ([`api::Agent::agent_reason`]), from its events alone: what
//! it believed, not the ground truth (the harness diagnoses failures from ground truth separately). Shared by
//! `mcnav-base` and `mcnav`, which emit the same detection, rejection and stop events.

use serde_json::Value;

/// The agent's reason for a failed episode (`None` on success).
///
/// Reasons: `never_detected_goal` (no detection of the goal category), `stopped_at_candidate` (it stopped at a
/// candidate it had matched), `exploration_exhausted`, `rejected_by_double_check`, `candidates_rejected`,
/// `timed_out_while_revalidating`, `timed_out_while_reexploring`, `timed_out_exploring`, `stopped_otherwise`.
pub fn agent_reason(events: &[Value], success: bool) -> Option<&'static str> {
    if success {
        return None;
    }
    let stop = events.iter().rev().find(|e| e["event"] == "stop");
    let overridden_after = |s: &Value| events.iter().any(|e| e["event"] == "stop_overridden" && e["step"].as_u64() >= s["step"].as_u64());
    let stop = stop.filter(|s| !overridden_after(s));
    if !events.iter().any(|e| e["event"] == "goal_detection") {
        return Some("never_detected_goal");
    }
    if let Some(s) = stop {
        if s["detail"]["candidate"].as_u64().is_some() {
            return Some("stopped_at_candidate");
        }
        if s["reason"] == "exploration_done" {
            return Some("exploration_exhausted");
        }
    }
    if stop.is_none() {
        // Timed out: what was the agent doing at the end?
        let last_temp = events.iter().rev().find(|e| e["event"] == "temp_goal");
        if let Some(t) = last_temp.filter(|t| t["phase"] == "started" || t["phase"] == "arrived") {
            return Some(if t["kind"] == "revalidation" { "timed_out_while_revalidating" } else { "timed_out_while_reexploring" });
        }
    }
    let rejected: Vec<&Value> = events.iter().filter(|e| e["event"] == "candidate_rejected").collect();
    if rejected.iter().any(|e| e["reason"] == "double_check_failed") {
        return Some("rejected_by_double_check");
    }
    if !rejected.is_empty() {
        return Some("candidates_rejected");
    }
    Some(if stop.is_none() { "timed_out_exploring" } else { "stopped_otherwise" })
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn reasons_from_the_agents_own_events() {
        assert_eq!(agent_reason(&[], true), None);
        assert_eq!(agent_reason(&[json!({"event": "stop", "step": 3, "reason": "exploration_done"})], false), Some("never_detected_goal"));
        let det = json!({"event": "goal_detection", "candidate": 0, "step": 1});
        let at = [det.clone(), json!({"event": "stop", "step": 5, "reason": "goal_reached", "detail": {"candidate": 0}})];
        assert_eq!(agent_reason(&at, false), Some("stopped_at_candidate"));
        let overridden = [at[0].clone(), at[1].clone(), json!({"event": "stop_overridden", "step": 5})];
        assert_eq!(agent_reason(&overridden, false), Some("timed_out_exploring"));
        let dc = [det.clone(), json!({"event": "candidate_rejected", "candidate": 0, "reason": "double_check_failed"})];
        assert_eq!(agent_reason(&dc, false), Some("rejected_by_double_check"));
        let temp = [det, json!({"event": "temp_goal", "kind": "reexploration", "phase": "started"})];
        assert_eq!(agent_reason(&temp, false), Some("timed_out_while_reexploring"));
    }
}
