//! Memory-aware exploration (§4.4) and the stability mechanisms (§4.5) as pure functions and small state
//! machines, so each case of Algorithm 1 is testable without a simulator.
//!
//! * [`s_spa`]: Jaccard(categories of the nodes within r, C_LLM).
//! * [`l_rev`]: (s_int + s_ext + s_spa) / 3.
//! * [`select`]: Algorithm 1's strategy choice at a decision point.
//! * [`Blacklist`]: temporary after `bl_fail_limit` consecutive failed re-validations, lifted on significant new
//!   evidence, permanent when a node passed re-validation at a distance but failed verification on arrival.

use crate::vlm::norm_name;
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};

/// s_spa_j = |N_j ∩ C_LLM| / |N_j ∪ C_LLM| (0 when both are empty). Names are compared normalised.
pub fn s_spa(neighbours: &BTreeSet<String>, c_llm: &[String]) -> f64 {
    let a: BTreeSet<String> = neighbours.iter().map(|c| norm_name(c)).collect();
    let b: BTreeSet<String> = c_llm.iter().map(|c| norm_name(c)).collect();
    let union = a.union(&b).count();
    if union == 0 {
        return 0.0;
    }
    a.intersection(&b).count() as f64 / union as f64
}

/// ℓ_rev = (s_int + s_ext + s_spa) / 3.
pub fn l_rev(s_int: f64, s_ext: f64, s_spa: f64) -> f64 {
    (s_int + s_ext + s_spa) / 3.0
}

/// One scored node.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Scored {
    pub node: u32,
    pub score: f64,
}

/// Which strategy a decision point chose.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "strategy", rename_all = "snake_case")]
pub enum Strategy {
    /// Goal re-validation: go to node `node`, 360° scan, rematch.
    Revalidation { node: u32, l_rev: f64 },
    /// Missed-goal re-exploration: go near node `node` and scan.
    Reexploration { node: u32, l_ree: f64 },
    /// pos_fro: the base system's frontier.
    Default,
}

impl Strategy {
    pub fn name(&self) -> &'static str {
        match self {
            Strategy::Revalidation { .. } => "revalidation",
            Strategy::Reexploration { .. } => "reexploration",
            Strategy::Default => "default",
        }
    }
    pub fn node(&self) -> Option<u32> {
        match self {
            Strategy::Revalidation { node, .. } | Strategy::Reexploration { node, .. } => Some(*node),
            Strategy::Default => None,
        }
    }
}

/// Switches and thresholds the selection needs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SelectParams {
    pub gr: bool,
    pub mgr: bool,
    pub tau_rev: f64,
    pub tau_ree: f64,
}

/// Best entry (highest score; ties: the first).
fn best(v: &[Scored]) -> Option<&Scored> {
    v.iter().fold(None, |b: Option<&Scored>, s| if b.is_none_or(|b| s.score > b.score) { Some(s) } else { b })
}

/// Algorithm 1's choice: goal re-validation when goal-category nodes exist that the base failed to match (`rev`
/// lists them with ℓ_rev) and the best ℓ_rev > τ_rev; otherwise missed-goal re-exploration when related
/// nodes exist (`ree`, with ℓ_ree) and the best ℓ_ree > τ_ree; otherwise the default frontier. The scorers are
/// closures, called only when their branch is reached (so a re-validation trip asks no re-exploration
/// questions); the second value returns what was scored, for the episode record.
pub fn select(p: SelectParams, rev: impl FnOnce() -> Vec<Scored>, ree: impl FnOnce() -> Vec<Scored>) -> (Strategy, Vec<Scored>, Vec<Scored>) {
    let mut rev_scored = Vec::new();
    if p.gr {
        rev_scored = rev();
        if let Some(b) = best(&rev_scored) {
            if b.score > p.tau_rev {
                return (Strategy::Revalidation { node: b.node, l_rev: b.score }, rev_scored, Vec::new());
            }
        }
    }
    let mut ree_scored = Vec::new();
    if p.mgr {
        ree_scored = ree();
        if let Some(b) = best(&ree_scored) {
            if b.score > p.tau_ree {
                return (Strategy::Reexploration { node: b.node, l_ree: b.score }, rev_scored, ree_scored);
            }
        }
    }
    (Strategy::Default, rev_scored, ree_scored)
}

/// A node's blacklist state.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BlState {
    Clear,
    /// After `fail_limit` consecutive failed re-validations; `top_quality` is the node's best view quality then.
    Temporary {
        top_quality: f32,
    },
    Permanent,
}

#[derive(Clone, Debug, Serialize)]
struct Entry {
    state: BlState,
    consecutive_failures: u32,
}

/// One blacklist transition (for the episode record).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BlChange {
    pub node: u32,
    pub from: BlState,
    pub to: BlState,
    pub reason: &'static str,
}

/// The blacklist B inside the cognitive map.
///
/// *Significant new evidence* (what lifts a temporary entry): a new top-ranked view of the node whose quality
/// exceeds the best view it had when it was blacklisted by at least `lift_margin` (a clearly better look at it:
/// closer, larger in the frame, or a more confident detection). A lifted node starts again with no failures.
#[derive(Clone, Debug, Default)]
pub struct Blacklist {
    entries: BTreeMap<u32, Entry>,
    pub fail_limit: u32,
    pub lift_margin: f32,
}

impl Blacklist {
    pub fn new(fail_limit: u32, lift_margin: f32) -> Self {
        Blacklist { entries: BTreeMap::new(), fail_limit: fail_limit.max(1), lift_margin }
    }

    pub fn clear(&mut self) {
        self.entries.clear();
    }

    pub fn state(&self, node: u32) -> BlState {
        self.entries.get(&node).map_or(BlState::Clear, |e| e.state)
    }

    /// Blacklisted nodes are never goal candidates.
    pub fn blocked(&self, node: u32) -> bool {
        self.state(node) != BlState::Clear
    }

    pub fn consecutive_failures(&self, node: u32) -> u32 {
        self.entries.get(&node).map_or(0, |e| e.consecutive_failures)
    }

    fn entry(&mut self, node: u32) -> &mut Entry {
        self.entries.entry(node).or_insert(Entry { state: BlState::Clear, consecutive_failures: 0 })
    }

    /// Record one re-validation outcome (`passed`: ℓ_rev > τ_rev).
    pub fn record_revalidation(&mut self, node: u32, passed: bool, top_quality: f32) -> Option<BlChange> {
        let limit = self.fail_limit;
        let e = self.entry(node);
        if e.state != BlState::Clear {
            return None;
        }
        if passed {
            e.consecutive_failures = 0;
            return None;
        }
        e.consecutive_failures += 1;
        if e.consecutive_failures >= limit {
            e.state = BlState::Temporary { top_quality };
            return Some(BlChange { node, from: BlState::Clear, to: e.state, reason: "failed_revalidation_3x" });
        }
        None
    }

    /// The node has a new top-ranked view of quality `top_quality`: lift a temporary entry if it is significant.
    pub fn new_evidence(&mut self, node: u32, top_quality: f32) -> Option<BlChange> {
        let margin = self.lift_margin;
        let e = self.entries.get_mut(&node)?;
        match e.state {
            BlState::Temporary { top_quality: q0 } if top_quality >= q0 + margin => {
                let from = e.state;
                e.state = BlState::Clear;
                e.consecutive_failures = 0;
                Some(BlChange { node, from, to: BlState::Clear, reason: "significant_new_evidence" })
            }
            _ => None,
        }
    }

    /// Passed re-validation at a distance but failed verification on arrival.
    pub fn arrival_failed(&mut self, node: u32) -> Option<BlChange> {
        let e = self.entry(node);
        if e.state == BlState::Permanent {
            return None;
        }
        let from = e.state;
        e.state = BlState::Permanent;
        Some(BlChange { node, from, to: BlState::Permanent, reason: "failed_verification_on_arrival" })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sc(node: u32, score: f64) -> Scored {
        Scored { node, score }
    }
    const P: SelectParams = SelectParams { gr: true, mgr: true, tau_rev: 0.7, tau_ree: 0.5 };

    #[test]
    fn algorithm1_revalidation_when_goal_node_scores_above_tau_rev() {
        let mut asked_ree = false;
        let (s, rev, _) = select(
            P,
            || vec![sc(1, 0.6), sc(2, 0.8)],
            || {
                asked_ree = true;
                vec![sc(5, 0.9)]
            },
        );
        assert_eq!(s, Strategy::Revalidation { node: 2, l_rev: 0.8 });
        assert_eq!(rev.len(), 2);
        assert!(!asked_ree, "re-exploration is not scored when re-validation is chosen");
    }

    #[test]
    fn algorithm1_reexploration_when_revalidation_fails_or_no_goal_node() {
        // Goal node present but below τ_rev → continues with re-exploration.
        let (s, _, _) = select(P, || vec![sc(1, 0.7)], || vec![sc(5, 0.4), sc(6, 0.55)]);
        assert_eq!(s, Strategy::Reexploration { node: 6, l_ree: 0.55 });
        // No goal node at all.
        let (s, rev, ree) = select(P, Vec::new, || vec![sc(5, 0.51)]);
        assert_eq!(s, Strategy::Reexploration { node: 5, l_ree: 0.51 });
        assert!(rev.is_empty() && ree.len() == 1);
    }

    #[test]
    fn algorithm1_default_otherwise_and_switches() {
        // Nothing above the thresholds (strictly greater is needed).
        assert_eq!(select(P, || vec![sc(1, 0.7)], || vec![sc(5, 0.5)]).0, Strategy::Default);
        // Empty map.
        assert_eq!(select(P, Vec::new, Vec::new).0, Strategy::Default);
        // gr off: a strong goal node is ignored, re-exploration still runs.
        let p = SelectParams { gr: false, ..P };
        assert_eq!(select(p, || vec![sc(1, 0.99)], || vec![sc(5, 0.6)]).0, Strategy::Reexploration { node: 5, l_ree: 0.6 });
        // mgr off too: default.
        let p = SelectParams { gr: false, mgr: false, ..P };
        assert_eq!(select(p, || vec![sc(1, 0.99)], || vec![sc(5, 0.9)]).0, Strategy::Default);
    }

    #[test]
    fn s_spa_is_jaccard() {
        let n: BTreeSet<String> = ["sofa", "table", "lamp"].iter().map(|s| s.to_string()).collect();
        let c: Vec<String> = ["table", "tv_monitor", "lamp", "plant"].iter().map(|s| s.to_string()).collect();
        assert!((s_spa(&n, &c) - 2.0 / 5.0).abs() < 1e-12);
        assert_eq!(s_spa(&BTreeSet::new(), &[]), 0.0);
        assert_eq!(s_spa(&BTreeSet::new(), &c), 0.0);
        assert!((l_rev(0.9, 0.8, 0.4) - 0.7).abs() < 1e-12);
    }

    #[test]
    fn blacklist_transitions() {
        let mut b = Blacklist::new(3, 0.05);
        assert_eq!(b.record_revalidation(7, false, 0.4), None);
        assert_eq!(b.record_revalidation(7, false, 0.4), None);
        // A pass resets the count: failures must be consecutive.
        assert_eq!(b.record_revalidation(7, true, 0.4), None);
        assert_eq!(b.consecutive_failures(7), 0);
        b.record_revalidation(7, false, 0.4);
        b.record_revalidation(7, false, 0.4);
        let ch = b.record_revalidation(7, false, 0.42).unwrap();
        assert_eq!(ch.to, BlState::Temporary { top_quality: 0.42 });
        assert!(b.blocked(7));
        // Not significant: lift needs +0.05.
        assert_eq!(b.new_evidence(7, 0.45), None);
        assert!(b.blocked(7));
        let ch = b.new_evidence(7, 0.48).unwrap();
        assert_eq!((ch.from, ch.to), (BlState::Temporary { top_quality: 0.42 }, BlState::Clear));
        assert!(!b.blocked(7) && b.consecutive_failures(7) == 0);
        // Permanent: never lifted.
        let ch = b.arrival_failed(7).unwrap();
        assert_eq!(ch.to, BlState::Permanent);
        assert_eq!(b.new_evidence(7, 1.0), None);
        assert_eq!(b.record_revalidation(7, true, 1.0), None);
        assert!(b.blocked(7));
        assert_eq!(b.arrival_failed(7), None);
        // Temporary → permanent.
        for _ in 0..3 {
            b.record_revalidation(9, false, 0.3);
        }
        assert_eq!(b.arrival_failed(9).unwrap().from, BlState::Temporary { top_quality: 0.3 });
    }
}
